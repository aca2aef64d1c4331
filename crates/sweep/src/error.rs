//! The one error type of the sweep crate.

use std::path::PathBuf;

/// Everything that can go wrong planning, running, submitting or reading a sweep. Every
/// variant names the file or folder, and the field where there is one.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A sweep file or plan is not what it should be.
    #[error("{path}: {field}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The dotted key (`grid.ewc.lambda`), or what part of the file.
        field: String,
        /// What is wrong.
        reason: String,
    },
    /// A job cannot start, or the sweep folder is not one this command may use.
    #[error("{path}: {reason}")]
    Refused {
        /// The folder or file.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A job failed.
    #[error("job {job} ({what}) failed: {source}")]
    Job {
        /// The job's number in the plan.
        job: usize,
        /// What it runs.
        what: String,
        /// Why.
        source: Box<SweepError>,
    },
    /// The experiment underneath (a cell's config, run or results).
    #[error(transparent)]
    Experiment(#[from] lanekeep_imitation::ImitationError),
    /// Slurm (`sbatch`, `squeue`) failed or is missing.
    #[error("{command}: {reason}")]
    Slurm {
        /// The command line.
        command: String,
        /// What it said.
        reason: String,
    },
}

impl SweepError {
    /// An [`SweepError::Io`] for `path`.
    pub fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
        move |source| SweepError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// The sweep crate's result.
pub type Result<T> = std::result::Result<T, SweepError>;
