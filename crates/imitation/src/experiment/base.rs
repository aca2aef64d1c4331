//! The base model: the expert's demonstrations, behaviour cloning, the base task's Fisher
//! and the evaluation of iteration 0, shared by every algorithm.

use std::time::Instant;

use candle_core::Device;
use lanekeep_policy::{
    Architecture, Ewc, EwcMode, Examples, PilotNet, diagonal_fisher, save_checkpoint,
};
use lanekeep_seed as seed;

use super::config::Coverage;
use super::iteration::{examples_of, select};
use super::layout::{ExperimentDir, StageDir};
use super::results::{BaseResult, RunResult};
use super::runner::{Ctx, Progress, Stage, finished_summary, io, read_json, remove_dir};
use super::split::Split;
use super::workers::{evaluate, with_renderer, write_trajectories};
use crate::dataset::{Dataset, DatasetWriter, FrameShape};
use crate::error::Result;
use crate::fsutil::write_json_atomic;
use crate::record::{RecordPlan, record_expert};

/// The base model's saved state.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct BaseState {
    pub(super) result: BaseResult,
    pub(super) runs: Vec<RunResult>,
}

/// Loads the base model's state, or builds it: records, trains, consolidates, evaluates.
pub(super) fn ensure_base(ctx: &Ctx<'_>) -> Result<BaseState> {
    let cfg = ctx.cfg;
    let layout = ExperimentDir(ctx.dir);
    let bdir = layout.base();
    let stage = StageDir(bdir.clone());
    let state_path = layout.base_state();
    if state_path.is_file() {
        return read_json(&state_path);
    }
    remove_dir(&bdir)?;
    std::fs::create_dir_all(&bdir).map_err(io(&bdir))?;
    let data_dir = stage.data();
    let t0 = Instant::now();
    let bt = ctx
        .train_tracks()
        .nth(cfg.base.track)
        .expect("validated index");
    let mut writer = DatasetWriter::create(&data_dir, FrameShape::MODEL_INPUT)?;
    let plan = RecordPlan {
        samples: cfg.base.samples,
        seed: seed::derive(cfg.seed, seed::names::BASE_RECORD),
        iteration: 0,
        track_name: bt.stem.clone(),
        max_runs: 50,
        every: match cfg.base.coverage {
            Coverage::Lap => RecordPlan::lap_stride(&bt.track, &cfg.sim, cfg.base.samples),
            Coverage::Start => 1.0,
        },
        expert: cfg.expert,
    };
    with_renderer(&bt.track, cfg.sight(), |r| {
        record_expert(&bt.track, &cfg.sim, r, &mut writer, &plan, |n| {
            ctx.stage(None, 0, Stage::Record, n, cfg.base.samples)
        })
    })?;
    drop(writer);
    let record_s = t0.elapsed().as_secs_f64();

    let ds = Dataset::open(&data_dir)?;
    // The Fisher examples are held out whether or not an EWC algorithm runs, so that one
    // base model serves every configuration.
    let split = Split::new(
        ds.len(),
        cfg.ewc.fisher_samples,
        cfg.train.validation_fraction,
        seed::derive(cfg.seed, seed::names::BASE_SPLIT),
    );
    split.save(&stage.split())?;
    let (all_frames, all_labels) = examples_of(&ds, None)?;
    let (frames, labels) = select(&all_frames, &all_labels, &split.train);
    let (vframes, vlabels) = select(&all_frames, &all_labels, &split.validation);
    let net = PilotNet::new(
        Architecture::default(),
        seed::derive(cfg.seed, seed::names::BASE_INIT),
        &Device::Cpu,
    )?;
    let epochs = cfg.base.epochs.unwrap_or(cfg.train.epochs);
    let report = ctx.train(
        &net,
        &Examples {
            frames: &frames,
            labels: &labels,
        },
        &Examples {
            frames: &vframes,
            labels: &vlabels,
        },
        epochs,
        seed::names::BASE_TRAIN,
        None,
        (None, 0),
        // The base model trains alone, with every thread of the caller's pool.
        &lanekeep_policy::CallersPool,
    )?;
    write_json_atomic(&stage.train_report(), &report)?;
    // SafeDAgger's safety classifier for the base model, when the config uses one.
    ctx.train_classifier(
        &net,
        &Examples {
            frames: &frames,
            labels: &labels,
        },
        None,
        "base/safety",
        &stage.classifier(),
        (None, 0),
    )?;
    let mut fisher_s = 0.0;
    let ewc = if cfg.algorithms.iter().any(|a| a.uses_ewc()) {
        let t = Instant::now();
        let (f, l) = select(&all_frames, &all_labels, &split.fisher);
        ctx.stage(None, 0, Stage::Fisher, 0, 1);
        let fisher = diagonal_fisher(&net, &f, &l, cfg.ewc.fisher)?;
        let mut e = Ewc::new(cfg.ewc.lambda, EwcMode::PerTask)?;
        e.consolidate(&net, fisher)?;
        fisher_s = t.elapsed().as_secs_f64();
        Some(e)
    } else {
        None
    };
    drop(all_frames);
    let anchors: Vec<serde_json::Value> = ewc
        .iter()
        .map(|_| serde_json::json!({"dataset": "base/data", "indices": split.fisher}))
        .collect();
    save_checkpoint(
        &stage.model(),
        &net,
        ewc.as_ref(),
        serde_json::json!({"experiment": cfg.name, "iteration": 0, "samples": ds.len(),
            "train_examples": split.train.len(), "epochs": epochs, "seed": cfg.seed,
            "fisher_kind": cfg.ewc.fisher, "ewc_anchors": anchors}),
    )?;
    let t = Instant::now();
    let evals = evaluate(cfg, &ctx.tracks, &net, cfg.algorithms[0], 0, &|d, n| {
        ctx.stage(None, 0, Stage::Evaluate, d, n)
    })?;
    write_trajectories(&stage.eval(), &evals)?;
    let eval_s = t.elapsed().as_secs_f64();
    let state = BaseState {
        result: BaseResult {
            samples: ds.len() as u64,
            epochs,
            validation_mse: report.validation_mse.last().copied().unwrap_or(f64::NAN),
            train_s: report.seconds,
            record_s,
            fisher_s,
            eval_s,
        },
        runs: evals.into_iter().map(|e| e.result).collect(),
    };
    write_json_atomic(&state_path, &state)?;
    let summary = finished_summary(&ctx.tracks, &state.runs);
    ctx.log(&format!(
        "base: {} samples, {epochs} epochs, val MSE {:.5}; record {record_s:.1} s, train {:.1} s, \
         Fisher {fisher_s:.1} s, eval {eval_s:.1} s; {summary}",
        state.result.samples, state.result.validation_mse, state.result.train_s
    ));
    ctx.progress(Progress::Done {
        algorithm: None,
        iteration: 0,
        summary,
        stopped: false,
    });
    Ok(state)
}
