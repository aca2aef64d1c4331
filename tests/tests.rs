//! The binary's end-to-end tests: careless input, the command line, the golden tables and the
//! sweeps. One test binary, since each links the whole stack.

mod bad_input;
mod cli;
mod common;
mod regression;
mod sweep;
