//! The report crate's integration tests: the sweep report and the table and figure
//! writers. One test binary, since each links the whole stack.

mod sweep_report;
mod tables;
