//! Sweeps: an experiment over seeds and settings, expanded into cells (each an ordinary
//! experiment folder) and fine-grained jobs (one per shared base model, one per cell and
//! algorithm), run on this machine or submitted to Slurm as job arrays. A cell's results
//! are the same bit for bit (but for wall times) whichever way its jobs ran.
//!
//! - [`file`]: the sweep file (TOML) and its checks.
//! - [`plan`]: cells, base groups and jobs; the sweep folder's layout.
//! - [`job`]: one job, wherever it runs.
//! - [`local`]: the jobs on this machine, N at a time.
//! - [`slurm`]: the jobs as sbatch arrays.
//! - [`status`]: what each job is doing, from the folder.
//!
//! The statistics over a sweep's cells live in the report crate.

pub mod error;
pub mod file;
pub mod job;
pub mod local;
pub mod plan;
pub mod slurm;
pub mod status;

pub use error::{Result, SweepError};
pub use file::{Axis, ReportScope, SweepSpec, Variant};
pub use job::run_job;
pub use local::{LocalEvent, LocalOutcome, run_local};
pub use plan::{BaseGroup, Cell, Job, JobKind, Plan};
pub use slurm::{ArrayScript, SlurmOptions, submit};
pub use status::{JobState, JobStatus, status};
