//! The one error type of the policy crate.

use std::path::PathBuf;

/// Failures of the learner.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// candle reported an error.
    #[error("tensor: {0}")]
    Candle(#[from] candle_core::Error),
    /// Inputs or parameters of the wrong shape.
    #[error("shape: {0}")]
    Shape(String),
    /// Training produced a non-finite loss.
    #[error(
        "training diverged: the loss became {value} at epoch {epoch}, batch {batch} (lower the learning rate or check the data)"
    )]
    Diverged {
        /// 1-based epoch.
        epoch: usize,
        /// 1-based batch.
        batch: usize,
        /// The loss value.
        value: f32,
    },
    /// A setting (training config, architecture, EWC) is out of range.
    #[error("{field}: {reason}")]
    Invalid {
        /// The setting, dotted (`batch_size`, `architecture.convs[2].stride`).
        field: String,
        /// What is wrong, with the limit where there is one.
        reason: String,
    },
    /// The examples given cannot be trained on (none left, mismatched sizes).
    #[error("training data: {0}")]
    Data(String),
    /// A checkpoint could not be read or written, or does not fit the model.
    #[error("{path}: {reason}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Result alias of the policy crate.
pub type Result<T, E = PolicyError> = std::result::Result<T, E>;
