//! Running one job of a planned sweep, wherever it runs (this machine or a Slurm task):
//! a base model in its group's first cell, or one algorithm of one cell, resumed from
//! what is on disk. A failed attempt leaves `jobs/<id>.failed` with its error, removed
//! when the job next starts.

use std::path::{Path, PathBuf};

use lanekeep_imitation::experiment::{
    ExperimentDir, Mode, Part, Progress, RunOptions, run_experiment,
};

use crate::error::{Result, SweepError};
use crate::plan::{JobKind, Plan, plan_path};

/// `DIR/jobs/<id>.failed`.
pub fn failed_marker(dir: &Path, id: usize) -> PathBuf {
    dir.join("jobs").join(format!("{id}.failed"))
}

/// Runs job `id` of the sweep in `dir` to its end, reporting progress through
/// `progress`. A job already done returns at once.
pub fn run_job(
    dir: &Path,
    plan: &Plan,
    id: usize,
    progress: &(dyn Fn(&Progress) + Sync),
) -> Result<()> {
    let job = plan.job(dir, id)?;
    // A job running elsewhere (another machine's task, another `sweep run`) is left to
    // it: refused without a failure marker, which would misreport it.
    if crate::status::lock_of(dir, plan, &job).is_some_and(|l| lanekeep_imitation::is_held(&l)) {
        return Err(SweepError::Refused {
            path: plan_path(dir),
            reason: format!(
                "job {id} ({}) is running already elsewhere",
                plan.describe(&job)
            ),
        });
    }
    let marker = failed_marker(dir, id);
    if marker.is_file() {
        std::fs::remove_file(&marker).map_err(SweepError::io(&marker))?;
    }
    let outcome = attempt(dir, plan, job.kind, progress);
    if let Err(e) = &outcome {
        let jobs = dir.join("jobs");
        if std::fs::create_dir_all(&jobs).is_ok() {
            let _ = lanekeep_imitation::fsutil::write_atomic(&marker, format!("{e}\n").as_bytes());
        }
    }
    outcome.map_err(|source| SweepError::Job {
        job: id,
        what: plan.describe(&job),
        source: Box::new(source),
    })
}

fn attempt(
    dir: &Path,
    plan: &Plan,
    kind: JobKind,
    progress: &(dyn Fn(&Progress) + Sync),
) -> Result<()> {
    let (cell, part) = match kind {
        JobKind::Base { base } => (plan.bases[base].owner, Part::Base),
        JobKind::Algorithm {
            cell, algorithm, ..
        } => (cell, Part::Algorithm(algorithm)),
    };
    let cdir = plan.cell_dir(dir, cell);
    let cfg = plan.cell_config(dir, cell)?;
    if let JobKind::Algorithm { .. } = kind {
        let owner = plan.bases[plan.cells[cell].base].owner;
        if owner != cell {
            share_base(&plan.cell_dir(dir, owner), &cdir)?;
        }
    }
    let opts = RunOptions {
        progress,
        stop_after: None,
        part,
    };
    run_experiment(&cdir, &cfg, Mode::Resume, &opts)?;
    Ok(())
}

/// Gives the cell `to` the complete base model of the cell `from` (hard links where the
/// filesystem allows, copies otherwise), built aside and renamed into place, so `to`'s
/// `base/` is whole or absent. Cells that share a base have equal base keys, so the
/// folder is exactly what `to` would have built itself.
fn share_base(from: &Path, to: &Path) -> Result<()> {
    let src = ExperimentDir(from);
    let dst = ExperimentDir(to);
    // Shared with the cell's other jobs, never under a whole-experiment writer; and the
    // cell's own base.lock: the jobs of one cell take turns sharing the base.
    let _folder = lanekeep_imitation::OutputLock::folder_shared(
        to,
        "lanekeep sweep job: sharing the base model",
    )?;
    let _turn = lanekeep_imitation::wait_turn(&dst.base_lock())?;
    if dst.base_state().is_file() {
        return Ok(());
    }
    if !src.base_state().is_file() {
        return Err(SweepError::Refused {
            path: src.base(),
            reason: "the shared base model is not complete yet: its base job must finish first"
                .into(),
        });
    }
    let partial = to.join("base.partial");
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(SweepError::io(&partial))?;
    }
    link_tree(&src.base(), &partial)?;
    if dst.base().exists() {
        std::fs::remove_dir_all(dst.base()).map_err(SweepError::io(&dst.base()))?;
    }
    std::fs::rename(&partial, dst.base()).map_err(SweepError::io(&dst.base()))?;
    Ok(())
}

/// Recreates the tree `from` at `to`: folders made, files hard-linked (or copied where
/// links are refused), lock files left out.
fn link_tree(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).map_err(SweepError::io(to))?;
    for entry in std::fs::read_dir(from).map_err(SweepError::io(from))? {
        let entry = entry.map_err(SweepError::io(from))?;
        let name = entry.file_name();
        if name == lanekeep_imitation::LOCK_FILE {
            continue;
        }
        let (src, dst) = (entry.path(), to.join(&name));
        let ty = entry.file_type().map_err(SweepError::io(&src))?;
        if ty.is_dir() {
            link_tree(&src, &dst)?;
        } else if ty.is_file() && std::fs::hard_link(&src, &dst).is_err() {
            std::fs::copy(&src, &dst).map_err(SweepError::io(&src))?;
        }
    }
    Ok(())
}
