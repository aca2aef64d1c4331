//! The one error type of the imitation crate.

use std::path::PathBuf;

/// Failures of datasets, recording and the loop.
#[derive(Debug, thiserror::Error)]
pub enum ImitationError {
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A dataset is malformed, truncated or corrupt.
    #[error("{path}: {reason}")]
    Dataset {
        /// The file (or folder) at fault.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The simulator refused its configuration.
    #[error(transparent)]
    Sim(#[from] lanekeep_sim::SimError),
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] lanekeep_render::RenderError),
    /// A track file is invalid.
    #[error(transparent)]
    Track(#[from] lanekeep_track::TrackError),
    /// The policy failed (training diverged, a checkpoint is corrupt, ...).
    #[error(transparent)]
    Policy(#[from] lanekeep_policy::PolicyError),
    /// A setting is out of range.
    #[error("{0}")]
    Config(String),
}

/// Result alias of the imitation crate.
pub type Result<T, E = ImitationError> = std::result::Result<T, E>;
