//! One iteration of one algorithm: collect with the previous model, assemble the training
//! set (new data, all data, or new data plus the reservoir), train under EWC where the
//! algorithm uses it, consolidate, measure forgetting, evaluate, and rename the finished
//! folder into place.

use std::collections::BTreeMap;
use std::time::Instant;

use candle_core::Device;
use lanekeep_policy::{
    Ewc, EwcMode, Examples, FRAME_BYTES, PilotNet, Reservoir, diagonal_fisher, evaluate_mse,
    load_checkpoint, save_checkpoint,
};
use lanekeep_seed as seed;

use super::collect::collect;
use super::config::Algorithm;
use super::layout::{ExperimentDir, StageDir};
use super::results::{AlgorithmState, IterationResult, RunResult, Timing};
use super::runner::{Ctx, Stage, finished_counts, io, relative, remove_dir};
use super::split::Split;
use super::workers::{evaluate, write_trajectories};
use crate::dataset::{Dataset, DatasetWriter, FrameShape};
use crate::error::{ImitationError, Result};
use crate::lanes::Share;

/// Frames and labels of `ds` at `idx` (all when `None`).
pub(super) fn examples_of(ds: &Dataset, idx: Option<&[usize]>) -> Result<(Vec<u8>, Vec<f32>)> {
    let labels_all: Vec<f32> = ds.samples().iter().map(|s| s.steering as f32).collect();
    match idx {
        None => Ok((ds.all_frames()?, labels_all)),
        Some(idx) => {
            let mut f = Vec::with_capacity(idx.len() * FRAME_BYTES);
            let mut l = Vec::with_capacity(idx.len());
            for &i in idx {
                f.extend_from_slice(&ds.frame(i)?);
                l.push(labels_all[i]);
            }
            Ok((f, l))
        }
    }
}

/// The examples at `idx` of frames and labels already in memory.
pub(super) fn select(frames: &[u8], labels: &[f32], idx: &[usize]) -> (Vec<u8>, Vec<f32>) {
    let mut f = Vec::with_capacity(idx.len() * FRAME_BYTES);
    for &i in idx {
        f.extend_from_slice(&frames[i * FRAME_BYTES..(i + 1) * FRAME_BYTES]);
    }
    (f, idx.iter().map(|&i| labels[i]).collect())
}

fn mse_on(net: &PilotNet, frames: &[u8], labels: &[f32]) -> Result<f64> {
    Ok(evaluate_mse(net, &Examples { frames, labels }, 100)?)
}

/// Runs iteration `i` of `a` and appends its results to `state`.
pub(super) fn run_iteration(
    ctx: &Ctx<'_>,
    a: Algorithm,
    i: u32,
    previous: &[RunResult],
    state: &mut AlgorithmState,
    share: &Share<'_>,
) -> Result<()> {
    let cfg = ctx.cfg;
    let dir = ctx.dir;
    let layout = ExperimentDir(dir);
    let final_dir = layout.iteration(a, i);
    let work = layout.partial(a, i);
    let stage = StageDir(work.clone());
    remove_dir(&work)?;
    std::fs::create_dir_all(&work).map_err(io(&work))?;
    let label = |stage: &str| seed::names::iteration(stage, a.as_str(), i);

    // The previous model, from disk (as a resumed run would have it).
    let ck = load_checkpoint(&layout.stage(a, i - 1).model(), &Device::Cpu)?;
    let net = ck.net;
    let beta = (a == Algorithm::Dagger).then(|| cfg.dagger.beta_decay.powi(i as i32));
    let classifier = ctx.load_classifier(a, i - 1)?;

    // Collect, or copy iteration 1's shared collection (the same data, made once).
    let data_dir = stage.data();
    let collect_shared = i == 1 && a.shares_first_collection();
    let (collected, collect_s) = if collect_shared {
        let shared = ctx.shared.as_ref().ok_or_else(|| ImitationError::Failed {
            what: format!("{} iteration 1: collection", a.as_str()),
            reason: "internal error: iteration 1's shared collection was not made".into(),
        })?;
        shared.copy_to(dir, &data_dir)?;
        (shared.collected.clone(), shared.collect_s)
    } else {
        let t = Instant::now();
        let mut writer = DatasetWriter::create(&data_dir, FrameShape::MODEL_INPUT)?;
        let collected = collect(
            cfg,
            &ctx.tracks,
            Some(a),
            i,
            &net,
            beta.unwrap_or(0.0),
            classifier.as_ref(),
            previous,
            &mut writer,
            &|d, n| ctx.stage(Some(a), i, Stage::Collect, d, n),
            share,
        )?;
        drop(writer);
        (collected, t.elapsed().as_secs_f64())
    };
    let new = Dataset::open(&data_dir)?;
    if new.len() as u64 != collected.samples {
        return Err(ImitationError::Dataset {
            path: data_dir.clone(),
            reason: format!(
                "holds {} samples, and the collection reported {}",
                new.len(),
                collected.samples
            ),
        });
    }
    if let Some(s) = new
        .samples()
        .iter()
        .find(|s| !ctx.train_tracks().any(|t| t.stem == s.track))
    {
        return Err(ImitationError::Dataset {
            path: data_dir.clone(),
            reason: format!("internal error: a sample from {}", s.track),
        });
    }

    // The split: this iteration's Fisher examples (EWC algorithms) and validation
    // examples are held out of all training, now and later.
    let uses_ewc = a.uses_ewc();
    let n_fisher = if uses_ewc {
        // A short collection (max_runs spent before the budget) still leaves half to train on.
        let n = cfg.ewc.fisher_samples.min(new.len() / 2).max(1);
        if n < cfg.ewc.fisher_samples {
            tracing::warn!(
                algorithm = a.as_str(),
                iteration = i,
                samples = new.len(),
                "only {n} examples set aside for the Fisher"
            );
        }
        n
    } else {
        0
    };
    let split = Split::new(
        new.len(),
        n_fisher,
        cfg.train.validation_fraction,
        seed::derive(cfg.seed, &label(seed::names::SPLIT)),
    );
    split.save(&stage.split())?;
    // The new data is read once; the training, validation and Fisher sets are taken from
    // memory.
    let (new_frames, new_labels) = examples_of(&new, None)?;
    let (mut frames, mut labels) = select(&new_frames, &new_labels, &split.train);
    let (mut vframes, mut vlabels) = select(&new_frames, &new_labels, &split.validation);
    let mut kept_examples = 0u64;
    if a.aggregates() {
        // Earlier stages from memory (read from disk once per run, see `kept`).
        for k in 0..i {
            let kept = ctx.kept.get(&layout.stage(a, k))?;
            frames.extend_from_slice(&kept.frames);
            labels.extend_from_slice(&kept.labels);
            vframes.extend_from_slice(&kept.vframes);
            vlabels.extend_from_slice(&kept.vlabels);
        }
        kept_examples = (labels.len() + vlabels.len()) as u64;
    }
    if a == Algorithm::EwcSdRehearsal {
        if state.reservoir.is_none() {
            // The reservoir starts from the base data's training examples.
            let base_ds = Dataset::open(&layout.stage(a, 0).data())?;
            let base_split = Split::load(&layout.stage(a, 0).split(), base_ds.len())?;
            let mut r = Reservoir::new(
                cfg.rehearsal.capacity,
                seed::derive(cfg.seed, seed::names::REHEARSAL),
            );
            r.extend(base_split.train.iter().map(|&k| (0u32, k as u32)));
            state.reservoir = Some(r);
        }
        let res = state.reservoir.as_ref().expect("just made");
        let mut by_iter: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        for &(it, k) in res.items() {
            by_iter.entry(it).or_default().push(k as usize);
        }
        for (it, idx) in by_iter {
            let ds = Dataset::open(&layout.stage(a, it).data())?;
            let sk = Split::load(&layout.stage(a, it).split(), ds.len())?;
            if let Some(k) = idx.iter().find(|k| sk.train.binary_search(k).is_err()) {
                return Err(ImitationError::Dataset {
                    path: layout.stage(a, it).split(),
                    reason: format!("the reservoir holds example {k}, which is held out"),
                });
            }
            let (f, l) = examples_of(&ds, Some(&idx))?;
            frames.extend_from_slice(&f);
            labels.extend_from_slice(&l);
        }
    }

    // The EWC state to train under.
    let mut ewc = if uses_ewc {
        let mut e = ck.ewc.ok_or_else(|| ImitationError::Dataset {
            path: layout.stage(a, i - 1).model(),
            reason: "checkpoint has no EWC state".into(),
        })?;
        e.lambda = cfg.ewc.lambda;
        if a == Algorithm::EwcSdOnline && i == 1 {
            // The base checkpoint holds the base task's Fisher as a per-task anchor.
            let mut online = Ewc::new(
                cfg.ewc.lambda,
                EwcMode::Online {
                    gamma: cfg.ewc.online_gamma,
                },
            )?;
            for anchor in e.anchors {
                online.consolidate(&net, anchor.fisher)?;
            }
            e = online;
        }
        Some(e)
    } else {
        None
    };

    // Train.
    let epochs = if a.aggregates() {
        cfg.aggregate.epochs
    } else {
        cfg.train.epochs
    };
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
        &label(seed::names::TRAIN),
        ewc.as_ref(),
        (Some(a), i),
        share,
    )?;
    drop(vframes);
    crate::fsutil::write_json_atomic(&stage.train_report(), &report)?;
    let classifier_unsafe_share = ctx.train_classifier(
        &net,
        &Examples {
            frames: &frames,
            labels: &labels,
        },
        classifier.map(|c| c.net),
        &label(seed::names::SAFETY),
        &stage.classifier(),
        (Some(a), i),
    )?;
    drop(frames);

    // Consolidate.
    let mut fisher_s = 0.0;
    if let Some(e) = ewc.as_mut() {
        let t = Instant::now();
        ctx.stage(Some(a), i, Stage::Fisher, 0, 1);
        let (f, l) = select(&new_frames, &new_labels, &split.fisher);
        let fisher = diagonal_fisher(&net, &f, &l, cfg.ewc.fisher)?;
        e.consolidate(&net, fisher)?;
        fisher_s = t.elapsed().as_secs_f64();
    }
    if let Some(res) = state.reservoir.as_mut() {
        // Only examples that may be trained on are offered to the reservoir.
        res.extend(split.train.iter().map(|&k| (i, k as u32)));
        kept_examples = res.items().len() as u64;
    }

    // Forgetting: MSE on all of this iteration's data, and on the previous dataset's
    // held-out validation examples (all of it when it has none).
    let current_data_mse = mse_on(&net, &new_frames, &new_labels)?;
    drop(new_frames);
    let prev_ds = Dataset::open(&layout.stage(a, i - 1).data())?;
    let prev_split = Split::load(&layout.stage(a, i - 1).split(), prev_ds.len())?;
    let held_out = (!prev_split.validation.is_empty()).then_some(&prev_split.validation[..]);
    let (prev_frames, prev_labels) = examples_of(&prev_ds, held_out)?;
    let previous_data_mse = mse_on(&net, &prev_frames, &prev_labels)?;
    drop(prev_frames);
    let validation_mse = report.validation_mse.last().copied().unwrap_or(f64::NAN);
    // A metric that is not a number stops the iteration here, with its name, instead of
    // reaching results.json as null.
    for (name, v) in [
        ("validation MSE", validation_mse),
        ("MSE on the new data", current_data_mse),
        ("MSE on the previous data", previous_data_mse),
    ] {
        if !v.is_finite() {
            return Err(ImitationError::Failed {
                what: format!("{} iteration {i}: training", a.as_str()),
                reason: format!("the {name} is {v} (nothing was saved for this iteration)"),
            });
        }
    }
    // Where each anchor's Fisher came from, for outside checks: the previous model's
    // anchors, then this iteration's.
    let mut anchors: Vec<serde_json::Value> = ck
        .info
        .get("ewc_anchors")
        .and_then(|v| v.as_array())
        .cloned()
        .unwrap_or_default();
    if ewc.is_some() {
        anchors.push(serde_json::json!({
            "dataset": relative(dir, &layout.stage(a, i).data()),
            "indices": split.fisher,
        }));
    }
    save_checkpoint(
        &stage.model(),
        &net,
        ewc.as_ref(),
        serde_json::json!({"experiment": cfg.name, "algorithm": a.as_str(), "iteration": i,
            "epochs": epochs, "train_examples": report.train_examples, "seed": cfg.seed,
            "fisher_kind": cfg.ewc.fisher,
            "ewc_anchors": if ewc.is_some() { anchors } else { Vec::new() }}),
    )?;

    // Evaluate.
    let t = Instant::now();
    // In the lane's share of the threads as it is now (trainings of other lanes may
    // have ended since the iteration began).
    let evals = share.install(|| {
        evaluate(cfg, &ctx.tracks, &net, a, i, &|d, n| {
            ctx.stage(Some(a), i, Stage::Evaluate, d, n)
        })
    })?;
    write_trajectories(&stage.eval(), &evals)?;
    let eval_s = t.elapsed().as_secs_f64();
    let runs: Vec<RunResult> = evals.into_iter().map(|e| e.result).collect();
    let finished = finished_counts(&ctx.tracks, &runs);
    let all_finished = runs.iter().filter(|r| !r.extra_track).all(|r| r.finished);

    remove_dir(&final_dir)?;
    std::fs::rename(&work, &final_dir).map_err(io(&final_dir))?;
    let frame_bytes = (FRAME_BYTES + 4) as u64;
    state.iterations.push(IterationResult {
        algorithm: a,
        iteration: i,
        phase: collected.phase,
        samples: collected.samples,
        collection_runs: collected.runs,
        collection_simulated_s: collected.simulated_s,
        train_examples: report.train_examples,
        validation_examples: report.validation_examples,
        epochs,
        validation_mse,
        ewc_penalty: report.ewc_penalty.clone(),
        ewc_penalty_share: report.ewc_penalty_share.clone(),
        current_data_mse,
        previous_data_mse,
        kept_examples,
        kept_bytes: kept_examples * frame_bytes,
        ewc_bytes: ewc.as_ref().map_or(0, |e| e.bytes() as u64),
        beta,
        classifier_unsafe_share,
        finished,
        all_finished,
        timing: Timing {
            collect_s,
            train_s: report.seconds,
            fisher_s,
            eval_s,
            collect_shared,
        },
    });
    state.runs.extend(runs);
    state.iteration = i;
    Ok(())
}
