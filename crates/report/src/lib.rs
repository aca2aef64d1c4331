//! Pictures and tables for lanekeep.
//!
//! For now: bird's-eye maps of a track with driven paths ([`write_map`]) and atomic file
//! output ([`write_atomic`]) that every writer of results uses, so that a crash never
//! leaves a half-written file in place of a good one.

pub mod error;
pub mod fsutil;
pub mod map;

pub use error::{ReportError, Result};
pub use fsutil::write_atomic;
pub use map::{MapOptions, MapPath, write_map};
