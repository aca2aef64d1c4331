//! Iteration 1's collection, made once for every SafeDAgger-style algorithm.
//!
//! As in the thesis, every algorithm but DAgger starts iteration 1 from the one base
//! model, driven under the same supervisor with the same seeds (`collect`'s "shared"
//! streams), so they all collect the same data. The experiment collects it once, into
//! `shared-iter-01/` (see [`super::layout`]), with every thread, before the algorithms'
//! lanes start; each algorithm's iteration 1 then copies it into its own `data/` and goes
//! on as if it had collected it. Nothing that reaches `results.json` changes but the
//! wall times (and [`super::Timing::collect_shared`]).
//!
//! The folder is complete once its `state.json` is written, last. A run killed before
//! that leaves an incomplete folder, which the next run removes and collects again.
//! Sweep jobs that run the algorithms of one folder side by side take turns through
//! `shared-iter-01.lock`: the first collects, the others wait and use its data.

use std::path::Path;
use std::time::Instant;

use candle_core::Device;
use lanekeep_policy::{CallersPool, load_checkpoint};

use super::collect::{Collected, collect, needs_data};
use super::config::Algorithm;
use super::layout::ExperimentDir;
use super::results::AlgorithmState;
use super::runner::{Ctx, Stage, io, read_json, remove_dir};
use crate::dataset::{Dataset, DatasetWriter, FrameShape};
use crate::error::{ImitationError, Result};
use crate::fsutil::write_json_atomic;

/// The shared collection's `state.json`: how it went and how long it took.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct SharedCollection {
    /// Phase, samples, runs and simulated time, as each algorithm's iteration reports them.
    pub(super) collected: Collected,
    /// Wall-clock seconds the collection took.
    pub(super) collect_s: f64,
}

impl SharedCollection {
    /// Copies the shared data into `data_dir` (new), for an algorithm's iteration 1. A
    /// copy, not a link: an algorithm's dataset stays its own, whatever is later done to
    /// it. The caller opens it, which checks every file against the manifest.
    pub(super) fn copy_to(&self, dir: &Path, data_dir: &Path) -> Result<()> {
        let from = ExperimentDir(dir).shared_collection_data();
        std::fs::create_dir_all(data_dir).map_err(io(data_dir))?;
        for entry in std::fs::read_dir(&from).map_err(io(&from))? {
            let entry = entry.map_err(io(&from))?;
            let src = entry.path();
            if !entry.file_type().map_err(io(&src))?.is_file() {
                return Err(ImitationError::Dataset {
                    path: src,
                    reason: "is not a plain file: a dataset folder holds files only".into(),
                });
            }
            let dst = data_dir.join(entry.file_name());
            std::fs::copy(&src, &dst).map_err(io(&src))?;
        }
        Ok(())
    }
}

/// Whether `a` has iteration 1 still to run: no saved state, or one at iteration 0 that
/// has not stopped.
fn needs_first_iteration(ctx: &Ctx<'_>, a: Algorithm) -> Result<bool> {
    let path = ExperimentDir(ctx.dir).algorithm_state(a);
    if !path.is_file() {
        return Ok(true);
    }
    let s: AlgorithmState = read_json(&path)?;
    Ok(s.iteration == 0 && s.stopped.is_none())
}

/// The shared collection for the `algorithms` this call runs, loaded or collected; `None`
/// when none of them shares it or still needs it, or the base model left nothing to
/// collect for. Call it after the base model, before the algorithms run.
pub(super) fn ensure_shared(
    ctx: &Ctx<'_>,
    algorithms: &[Algorithm],
) -> Result<Option<SharedCollection>> {
    let mut sharers = Vec::new();
    for &a in algorithms.iter().filter(|a| a.shares_first_collection()) {
        if needs_first_iteration(ctx, a)? {
            sharers.push(a);
        }
    }
    if sharers.is_empty() || !needs_data(ctx.cfg, &ctx.tracks, &ctx.base.runs) {
        return Ok(None);
    }
    let layout = ExperimentDir(ctx.dir);
    let _turn = crate::lock::wait_turn(&layout.shared_collection_lock())?;
    let state_path = layout.shared_collection_state();
    if state_path.is_file() {
        let s: SharedCollection = read_json(&state_path)?;
        let data = layout.shared_collection_data();
        let n = Dataset::open(&data)?.len() as u64;
        if n != s.collected.samples {
            return Err(ImitationError::Parse {
                path: state_path,
                reason: format!(
                    "says {} samples, and {} holds {n}",
                    s.collected.samples,
                    data.display()
                ),
            });
        }
        return Ok(Some(s));
    }
    // The remains of a run killed while collecting: collect again.
    let sdir = layout.shared_collection();
    remove_dir(&sdir)?;
    std::fs::create_dir_all(&sdir).map_err(io(&sdir))?;
    let net = load_checkpoint(&layout.stage(sharers[0], 0).model(), &Device::Cpu)?.net;
    let classifier = ctx.load_classifier(sharers[0], 0)?;
    let t = Instant::now();
    let data_dir = layout.shared_collection_data();
    let mut writer = DatasetWriter::create(&data_dir, FrameShape::MODEL_INPUT)?;
    // Every sharer's bar shows the collection: it is each one's iteration 1.
    let progress = |done, total| {
        for &a in &sharers {
            ctx.stage(Some(a), 1, Stage::Collect, done, total);
        }
    };
    let collected = collect(
        ctx.cfg,
        &ctx.tracks,
        None,
        1,
        &net,
        0.0,
        classifier.as_ref(),
        &ctx.base.runs,
        &mut writer,
        &progress,
        &CallersPool,
    )?;
    drop(writer);
    let s = SharedCollection {
        collected,
        collect_s: t.elapsed().as_secs_f64(),
    };
    write_json_atomic(&state_path, &s)?;
    ctx.log(&format!(
        "shared iteration 1 ({}): {} samples in {} runs, collect {:.1} s",
        sharers
            .iter()
            .map(|a| a.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        s.collected.samples,
        s.collected.runs,
        s.collect_s
    ));
    Ok(Some(s))
}
