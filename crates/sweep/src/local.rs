//! Running a sweep's jobs on this machine: in dependency order, `jobs` at a time, each
//! resumed from what is on disk, so a killed sweep run again loses at most the iterations
//! that were in flight. A failed job does not stop the others; the jobs waiting for it
//! are skipped and named.

use std::collections::BTreeSet;
use std::path::Path;
use std::sync::{Condvar, Mutex};

use lanekeep_imitation::experiment::Progress;

use crate::error::{Result, SweepError};
use crate::job::run_job;
use crate::plan::{JobKind, Plan};
use crate::status::is_done;

/// What happened to the jobs of one local run.
#[derive(Debug, Default)]
pub struct LocalOutcome {
    /// Jobs that ran to their end in this call.
    pub ran: Vec<usize>,
    /// Jobs that were already done.
    pub already_done: Vec<usize>,
    /// Jobs that failed, with their errors.
    pub failed: Vec<(usize, SweepError)>,
    /// Jobs not run because the job they wait for failed.
    pub skipped: Vec<usize>,
}

/// A progress report of a local run.
#[derive(Debug, Clone)]
pub enum LocalEvent {
    /// Job `job` started.
    Started(usize),
    /// Progress within job `job`.
    Progress(usize, Progress),
    /// Job `job` ended (`true`: done; `false`: failed).
    Ended(usize, bool),
}

struct Queue {
    pending: BTreeSet<usize>,
    running: BTreeSet<usize>,
    done: BTreeSet<usize>,
    failed: BTreeSet<usize>,
}

impl Queue {
    /// The first pending job whose base job is done; `None` when none is ready now.
    fn next(&self, plan: &Plan) -> Option<usize> {
        self.pending
            .iter()
            .copied()
            .find(|&j| match plan.jobs[j].kind {
                JobKind::Base { .. } => true,
                JobKind::Algorithm { after, .. } => self.done.contains(&after),
            })
    }

    /// Pending jobs whose base job failed: they can never run in this call.
    fn orphans(&self, plan: &Plan) -> Vec<usize> {
        self.pending
            .iter()
            .copied()
            .filter(|&j| match plan.jobs[j].kind {
                JobKind::Base { .. } => false,
                JobKind::Algorithm { after, .. } => self.failed.contains(&after),
            })
            .collect()
    }
}

/// Runs every job of the sweep in `dir` that is not done, `jobs` at a time (at least 1).
/// Each job runs in a pool of its own with its share of this process's threads; results
/// do not depend on `jobs`.
pub fn run_local(
    dir: &Path,
    plan: &Plan,
    jobs: usize,
    events: &(dyn Fn(&LocalEvent) + Sync),
) -> Result<LocalOutcome> {
    // One local runner per sweep folder (each job also holds its own part's lock).
    let _lock = lanekeep_imitation::OutputLock::folder(dir, "lanekeep sweep run")?;
    let mut outcome = LocalOutcome::default();
    let mut queue = Queue {
        pending: BTreeSet::new(),
        running: BTreeSet::new(),
        done: BTreeSet::new(),
        failed: BTreeSet::new(),
    };
    for job in &plan.jobs {
        if is_done(dir, plan, job) {
            queue.done.insert(job.id);
            outcome.already_done.push(job.id);
        } else {
            queue.pending.insert(job.id);
        }
    }
    // Each job gets its share of this process's threads, in a pool of its own.
    let (_, per_job) =
        lanekeep_imitation::lanes::split(lanekeep_imitation::lanes::threads(), jobs.max(1));
    let state = Mutex::new((queue, outcome));
    let wake = Condvar::new();
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                loop {
                    let id = {
                        let mut g = state.lock().expect("queue lock");
                        loop {
                            let (q, out) = &mut *g;
                            for j in q.orphans(plan) {
                                q.pending.remove(&j);
                                out.skipped.push(j);
                            }
                            if let Some(j) = q.next(plan) {
                                q.pending.remove(&j);
                                q.running.insert(j);
                                break Some(j);
                            }
                            if q.running.is_empty() {
                                break None;
                            }
                            g = wake.wait(g).expect("queue lock");
                        }
                    };
                    let Some(id) = id else {
                        wake.notify_all();
                        return;
                    };
                    events(&LocalEvent::Started(id));
                    // A panic (a bug, never bad input) fails its job, not the others.
                    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        lanekeep_imitation::lanes::in_pool(per_job, || {
                            run_job(dir, plan, id, &|p| {
                                events(&LocalEvent::Progress(id, p.clone()))
                            })
                        })
                    }))
                    .unwrap_or_else(|panic| {
                        let what = panic
                            .downcast_ref::<String>()
                            .map(String::as_str)
                            .or_else(|| panic.downcast_ref::<&str>().copied())
                            .unwrap_or("a panic");
                        Err(SweepError::Job {
                            job: id,
                            what: plan.describe(&plan.jobs[id]),
                            source: Box::new(SweepError::Refused {
                                path: dir.to_path_buf(),
                                reason: format!("panicked: {what}"),
                            }),
                        })
                    });
                    events(&LocalEvent::Ended(id, result.is_ok()));
                    let mut g = state.lock().expect("queue lock");
                    let (q, out) = &mut *g;
                    q.running.remove(&id);
                    match result {
                        Ok(()) => {
                            q.done.insert(id);
                            out.ran.push(id);
                        }
                        Err(e) => {
                            q.failed.insert(id);
                            out.failed.push((id, e));
                        }
                    }
                    drop(g);
                    wake.notify_all();
                }
            });
        }
    });
    let (_, mut outcome) = state.into_inner().expect("queue lock");
    outcome.ran.sort_unstable();
    outcome.failed.sort_by_key(|(j, _)| *j);
    outcome.skipped.sort_unstable();
    Ok(outcome)
}
