//! The one error type of the report crate.

use std::path::PathBuf;

/// Failures writing reports.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Writing or renaming an output file failed.
    #[error("{path}: cannot write: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Drawing failed (plotters or the PNG encoder).
    #[error("{path}: cannot draw: {message}")]
    Draw {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// An input file (results, a trajectory) is missing or malformed.
    #[error("{path}: {reason}")]
    Input {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An experiment file (a trajectory, the config) is missing or malformed.
    #[error(transparent)]
    Experiment(#[from] lanekeep_imitation::ImitationError),
    /// A sweep's plan is missing or malformed.
    #[error(transparent)]
    Sweep(#[from] lanekeep_sweep::SweepError),
    /// The output name has an extension we cannot write.
    #[error("{path}: unsupported image format (use .png or .svg)")]
    Format {
        /// The file.
        path: PathBuf,
    },
}

/// Result alias of the report crate.
pub type Result<T, E = ReportError> = std::result::Result<T, E>;
