//! What each job of a sweep is doing, read from the folder alone: its part's saved state
//! (done), its part's lock (running, wherever it runs: the lock is the kernel's, on the
//! shared filesystem), its failure marker (failed); anything else waits.

use std::path::Path;

use lanekeep_imitation::experiment::{AlgorithmState, ExperimentDir};

use crate::job::failed_marker;
use crate::plan::{Job, JobKind, Plan};

/// A job's state.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum JobState {
    /// Complete.
    Done,
    /// A process holds its lock now.
    Running,
    /// Its last attempt failed with this error.
    Failed(String),
    /// Not started, or stopped between iterations; ready when `ready`.
    Waiting {
        /// Whether the job it waits for is done.
        ready: bool,
    },
}

impl JobState {
    /// One word: done, running, failed, waiting.
    pub fn word(&self) -> &'static str {
        match self {
            JobState::Done => "done",
            JobState::Running => "running",
            JobState::Failed(_) => "failed",
            JobState::Waiting { .. } => "waiting",
        }
    }
}

/// A job and what it is doing.
#[derive(Debug, Clone, PartialEq)]
pub struct JobStatus {
    /// The job.
    pub job: Job,
    /// Its state.
    pub state: JobState,
    /// Iterations saved so far, for an algorithm job.
    pub iterations: Option<u32>,
}

fn read_state(path: &Path) -> Option<AlgorithmState> {
    let text = lanekeep_imitation::read_text(path, lanekeep_imitation::MAX_STATE_BYTES).ok()?;
    serde_json::from_str(&text).ok()
}

/// Whether job `job` is complete.
pub fn is_done(dir: &Path, plan: &Plan, job: &Job) -> bool {
    match job.kind {
        JobKind::Base { base } => ExperimentDir(&plan.cell_dir(dir, plan.bases[base].owner))
            .base_state()
            .is_file(),
        JobKind::Algorithm {
            cell, algorithm, ..
        } => read_state(&ExperimentDir(&plan.cell_dir(dir, cell)).algorithm_state(algorithm))
            .is_some_and(|s| s.stopped.is_some()),
    }
}

/// The lock file job `job` holds while it runs.
pub fn lock_of(dir: &Path, plan: &Plan, job: &Job) -> Option<std::path::PathBuf> {
    Some(match job.kind {
        JobKind::Base { base } => {
            ExperimentDir(&plan.cell_dir(dir, plan.bases.get(base)?.owner)).base_lock()
        }
        JobKind::Algorithm {
            cell, algorithm, ..
        } => ExperimentDir(&plan.cell_dir(dir, cell)).algorithm_lock(algorithm),
    })
}

/// Every job's status.
pub fn status(dir: &Path, plan: &Plan) -> Vec<JobStatus> {
    plan.jobs
        .iter()
        .map(|job| {
            let (lock, iterations, after) = match job.kind {
                JobKind::Base { base } => (
                    ExperimentDir(&plan.cell_dir(dir, plan.bases[base].owner)).base_lock(),
                    None,
                    None,
                ),
                JobKind::Algorithm {
                    cell,
                    algorithm,
                    after,
                } => {
                    let layout = ExperimentDir(&plan.cell_dir(dir, cell));
                    (
                        layout.algorithm_lock(algorithm),
                        Some(
                            read_state(&layout.algorithm_state(algorithm))
                                .map_or(0, |s| s.iteration),
                        ),
                        Some(after),
                    )
                }
            };
            let state = if is_done(dir, plan, job) {
                JobState::Done
            } else if lanekeep_imitation::is_held(&lock) {
                JobState::Running
            } else if let Ok(text) = std::fs::read_to_string(failed_marker(dir, job.id)) {
                JobState::Failed(text.trim().to_string())
            } else {
                JobState::Waiting {
                    ready: after.is_none_or(|a| is_done(dir, plan, &plan.jobs[a])),
                }
            };
            JobStatus {
                job: *job,
                state,
                iterations,
            }
        })
        .collect()
}
