//! The one error type of the imitation crate. Every variant says where (a file or folder,
//! or the run that failed) and what is wrong.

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
    /// A config file is not valid TOML or has an unknown key, or a state file an
    /// experiment wrote (results, splits, identity) does not parse or disagrees with its folder.
    #[error("{path}: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the reader said.
        reason: String,
    },
    /// A setting is out of range or contradicts another.
    #[error("{path}: {field}: {reason}")]
    Invalid {
        /// The config file, or `<config>` for one built in code.
        path: PathBuf,
        /// The dotted key, e.g. `base.samples`.
        field: String,
        /// What is wrong, with the limit where there is one.
        reason: String,
    },
    /// An output was refused before anything was written: in use by another writer,
    /// overlapping an input, holding files another program wrote, or not resumable.
    #[error("{path}: {reason}")]
    Refused {
        /// The output.
        path: PathBuf,
        /// Why, and what to do instead.
        reason: String,
    },
    /// A run or stage cannot go on: a non-finite steering command, a failed inference,
    /// nothing left to collect.
    #[error("{what}: {reason}")]
    Failed {
        /// The run or stage (a track file and decision, an algorithm and iteration).
        what: String,
        /// What went wrong.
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
}

impl ImitationError {
    /// A setting of a config built in code (no file behind it).
    pub fn setting(field: &str, reason: impl Into<String>) -> Self {
        ImitationError::Invalid {
            path: PathBuf::from("<config>"),
            field: field.to_string(),
            reason: reason.into(),
        }
    }
}

/// Result alias of the imitation crate.
pub type Result<T, E = ImitationError> = std::result::Result<T, E>;
