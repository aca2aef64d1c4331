//! Pictures and tables for lanekeep.
//!
//! - [`map`]: bird's-eye maps of a track with driven paths, failures and takeovers.
//! - [`tables`]: the thesis's tables 4.1-4.6 from an experiment's results, as Markdown
//!   and CSV, plus the cost and takeover tables.
//! - [`figures`]: line charts (figure 4.1, the cost plot), PNG or SVG.
//! - [`experiment`]: `lanekeep report DIR`: all of the above into `DIR/report/`, with
//!   `summary.md` to open first.
//! - [`stats`] and [`sweep`]: intervals over seeds, claim verdicts, and `lanekeep sweep
//!   report DIR`'s statistics over a sweep's cells.
//! - [`golden`]: comparing distance tables with committed golden files, and
//!   [`golden_set`]: one set of them per platform.
//! - [`thesis`] and [`fidelity`]: the thesis's tables as data, and `fidelity.md`, an
//!   experiment read against them.
//!
//! Every file is written atomically ([`write_atomic`]), so a crash never leaves a
//! half-written file in place of a good one.

#[macro_use]
mod canvas;
pub mod error;
pub mod experiment;
pub mod fidelity;
pub mod figures;
pub mod fsutil;
pub mod golden;
pub mod golden_set;
pub mod map;
pub mod stats;
pub mod sweep;
pub mod tables;
pub mod thesis;

pub use error::{ReportError, Result};
pub use experiment::{load_results, write_report};
pub use fsutil::write_atomic;
pub use map::{MapOptions, MapPath, write_map};
pub use sweep::{SweepWritten, write_sweep_report};
