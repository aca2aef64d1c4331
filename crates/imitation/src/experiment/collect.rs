//! One iteration's data collection, in the thesis's two phases.
//!
//! - Phase one: the model fails a training track. It drives the failing training tracks
//!   under the supervisor (or the configured safety criterion); the expert takes over
//!   where it fails, and those frames (each takeover's trigger frame included) are kept.
//! - Phase two: it finishes both training tracks but not the test track. The curves of
//!   the training tracks most like the test-track failure (same turn direction, nearest
//!   radius) are driven from a little before to a little after, with seeded steering
//!   pulses on the policy's commands so that the expert has to step in. The test track's
//!   geometry is looked at; it is never driven for data.
//!
//! DAgger collects the same way but drives a beta-mixture of expert and policy (the
//! safety rule still steps in, so runs cover whole tracks) and keeps frames at a stride
//! that spreads its budget over the route, whoever steered.

use lanekeep_policy::{EpochPool, PilotNet};
use lanekeep_seed as seed;
use lanekeep_sim::{Driver, Expert, Mixture};

use super::config::{Algorithm, ExperimentConfig};
use super::results::{Phase, RunResult};
use super::workers::{NamedTrack, with_renderer};
use crate::budget::Budget;
use crate::buffered::BufferedRun;
use crate::classifier::SafetyClassifier;
use crate::dataset::{Controller, DatasetWriter};
use crate::error::{ImitationError, Result};
use crate::phase2::{Perturbed, similar_stretches};
use crate::safety::InControl;
use crate::supervise::{
    CollectPlan, PolicyDriver, Watch, collect_supervised, drive_supervised_from,
};
use crate::turns::in_turn;

/// How an iteration's collection went.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Collected {
    /// Which phase.
    pub phase: Phase,
    /// Samples written.
    pub samples: u64,
    /// Runs driven.
    pub runs: u32,
    /// Simulated seconds driven.
    pub simulated_s: f64,
}

/// Where one collection run drives.
#[derive(Debug, Clone, Copy)]
struct Leg {
    track: usize,
    start_s: f64,
    stop_s: Option<f64>,
    perturb: bool,
}

/// The phase the previous evaluation calls for, and its legs; `None` when everything
/// finished (nothing left to learn).
fn plan_legs(
    cfg: &ExperimentConfig,
    tracks: &[NamedTrack],
    previous: &[RunResult],
) -> Option<(Phase, Vec<Leg>)> {
    let failing: Vec<usize> = tracks
        .iter()
        .enumerate()
        .filter(|(_, t)| t.is_training())
        .filter(|(_, t)| previous.iter().any(|r| r.track == t.stem && !r.finished))
        .map(|(i, _)| i)
        .collect();
    if !failing.is_empty() {
        let legs = failing
            .into_iter()
            .map(|track| Leg {
                track,
                start_s: 0.0,
                stop_s: None,
                perturb: false,
            })
            .collect();
        return Some((Phase::FailingTrainingTracks, legs));
    }
    let test = tracks.iter().find(|t| t.test)?;
    let fail_s = previous
        .iter()
        .filter(|r| r.test_track && !r.finished)
        .map(|r| r.end_s_m)
        .min_by(f64::total_cmp)?;
    let train: Vec<(usize, &NamedTrack)> = tracks
        .iter()
        .enumerate()
        .filter(|(_, t)| t.is_training())
        .collect();
    let refs: Vec<&lanekeep_track::Track> = train.iter().map(|(_, t)| &t.track).collect();
    let c = &cfg.collection;
    let mut legs: Vec<Leg> = similar_stretches(&test.track, fail_s, &refs, c.lead_m)
        .into_iter()
        .take(c.stretches)
        .map(|s| Leg {
            track: train[s.track].0,
            start_s: s.start_s,
            stop_s: Some(s.apex_s + c.after_m),
            perturb: true,
        })
        .collect();
    if legs.is_empty() {
        // The failure is on a straight, or no training curve turns that way: disturb the
        // policy along whole training tracks instead.
        legs = train
            .iter()
            .map(|&(track, _)| Leg {
                track,
                start_s: 0.0,
                stop_s: None,
                perturb: true,
            })
            .collect();
    }
    Some((Phase::SimilarStretches, legs))
}

/// Whether the previous evaluation leaves anything to collect for.
pub fn needs_data(cfg: &ExperimentConfig, tracks: &[NamedTrack], previous: &[RunResult]) -> bool {
    plan_legs(cfg, tracks, previous).is_some()
}

/// Collects iteration `iteration`'s data for `algorithm` with `net` (the previous
/// iteration's model) into `writer`, given that model's evaluation `previous`.
/// `algorithm` `None` is iteration 1's collection that every SafeDAgger-style algorithm
/// shares ([`Algorithm::shares_first_collection`]); `Some` of one of them at iteration 1
/// collects the same data.
/// `beta` is DAgger's expert share; `classifier` is the learned safety classifier of
/// `collection.safety = "classifier"`. `progress(samples, budget)` after every run.
/// Runs go side by side in `pool`, as many as its threads; the result does not depend
/// on them.
#[expect(
    clippy::too_many_arguments,
    reason = "the closed loop's parts, each distinct"
)]
pub fn collect(
    cfg: &ExperimentConfig,
    tracks: &[NamedTrack],
    algorithm: Option<Algorithm>,
    iteration: u32,
    net: &PilotNet,
    beta: f64,
    classifier: Option<&SafetyClassifier>,
    previous: &[RunResult],
    writer: &mut DatasetWriter,
    progress: &(dyn Fn(u64, u64) + Sync),
    pool: &(dyn EpochPool + Sync),
) -> Result<Collected> {
    let watch = Watch {
        safety: &cfg.safety,
        criterion: cfg.collection.safety.criterion(),
        classifier,
        expert: cfg.expert,
    };
    let what = match algorithm {
        Some(a) => format!("{} iteration {iteration}: collection", a.as_str()),
        None => format!("iteration {iteration}'s shared collection"),
    };
    // Iteration 1 starts from the one base model: as in the thesis, every
    // SafeDAgger-style algorithm gets the same first data (DAgger drives a mixture).
    let who = match algorithm {
        None if iteration == 1 => "shared",
        Some(a) if iteration == 1 && a.shares_first_collection() => "shared",
        Some(a) => a.as_str(),
        None => {
            return Err(ImitationError::Failed {
                what,
                reason: "internal error: only iteration 1's collection is shared".into(),
            });
        }
    };
    let dagger = algorithm == Some(Algorithm::Dagger);
    let (phase, legs) = plan_legs(cfg, tracks, previous).ok_or_else(|| ImitationError::Failed {
        what: what.clone(),
        reason: "nothing to collect: every run finished".into(),
    })?;
    let c = &cfg.collection;
    // DAgger keeps every k-th frame, k chosen so that the budget spreads over one pass of
    // all legs (keeping every frame would spend it on the first few hundred metres).
    let stride = {
        let metres: f64 = legs
            .iter()
            .map(|l| l.stop_s.unwrap_or(tracks[l.track].track.length()) - l.start_s)
            .sum();
        let decisions = metres / (cfg.sim.speed_mps() / f64::from(cfg.sim.decision_hz));
        ((decisions / c.budget as f64).floor() as u64).max(1)
    };
    let mut out = Collected {
        phase,
        samples: 0,
        runs: 0,
        simulated_s: 0.0,
    };
    // Run `number` (from 1) of the collection, driven with the samples `budget` leaves
    // open.
    let drive = |number: u32, budget: Budget| -> Result<BufferedRun> {
        let leg = legs[(number - 1) as usize % legs.len()];
        let nt = &tracks[leg.track];
        if !nt.is_training() {
            return Err(ImitationError::Failed {
                what: what.clone(),
                reason: "internal error: a collection leg on the test track or an extra track"
                    .into(),
            });
        }
        let run_seed = seed::derive(
            cfg.seed,
            &seed::names::collect_run(who, iteration, &nt.stem, number),
        );
        let plan = CollectPlan {
            track_name: nt.stem.clone(),
            iteration,
            run: number,
            budget,
            start_s: leg.start_s,
            stop_s: leg.stop_s,
        };
        with_renderer(&nt.track, cfg.sight(), |r| {
            if dagger {
                // The mixture's expert is the supervisor's: built alike from the run's
                // seed and asked at every decision, it gives the same commands.
                let mix = Mixture::new(
                    cfg.expert.build(&cfg.sim, run_seed),
                    PolicyDriver::new(net),
                    beta,
                    seed::stream(run_seed, seed::names::MIXTURE),
                );
                collect_mixture(
                    cfg,
                    nt,
                    run_seed,
                    r,
                    perturbed(mix, &leg, cfg, run_seed),
                    watch,
                    &plan,
                    stride,
                )
            } else {
                let mut driver = perturbed(PolicyDriver::new(net), &leg, cfg, run_seed);
                let (_, kept) = collect_supervised(
                    &nt.track,
                    &cfg.sim,
                    run_seed,
                    r,
                    &mut driver,
                    watch,
                    &plan,
                )?;
                Ok(kept)
            }
        })
    };
    // Runs are driven as many at a time as the pool has threads (one at a time while
    // other lanes are busy), ahead of their turn, stopped once the runs before them fill
    // the budget, and each is cut to the budget its turn leaves (see [`crate::turns`]):
    // the samples, runs and simulated time of one run after the other, whatever the
    // threads.
    in_turn(
        c.max_runs,
        c.budget,
        pool,
        &drive,
        &mut |number, left, mut kept: BufferedRun| {
            kept.cut_to(left);
            kept.write(writer)?;
            out.runs = number;
            out.samples += kept.len();
            out.simulated_s += kept.duration_s();
            progress(out.samples, c.budget);
            Ok(kept.len())
        },
    )?;
    if out.samples == 0 {
        return Err(ImitationError::Failed {
            what,
            reason: format!("{} collection runs gave no samples", out.runs),
        });
    }
    Ok(out)
}

/// `d` with the leg's steering pulses (none off phase two; the stream is drawn either way).
fn perturbed<D: Driver>(d: D, leg: &Leg, cfg: &ExperimentConfig, run_seed: u64) -> Perturbed<D> {
    let c = &cfg.collection;
    Perturbed::new(
        d,
        if leg.perturb { c.perturb_rate } else { 0.0 },
        c.perturb_amplitude,
        c.perturb_length,
        seed::stream(run_seed, seed::names::PERTURB),
    )
}

/// DAgger's collection run: the beta-mixture of expert and policy drives, under the same
/// safety rule as the others (so a run covers the whole track instead of ending at the
/// first mistake), and every `stride`-th frame is kept with the expert's label, whoever
/// steered.
#[expect(
    clippy::too_many_arguments,
    reason = "the closed loop's parts, each distinct"
)]
fn collect_mixture(
    cfg: &ExperimentConfig,
    nt: &NamedTrack,
    run_seed: u64,
    renderer: &mut lanekeep_render::Renderer,
    mut driver: Perturbed<Mixture<Expert, PolicyDriver<'_>>>,
    watch: Watch<'_>,
    plan: &CollectPlan,
    stride: u64,
) -> Result<BufferedRun> {
    let mut kept = BufferedRun::default();
    let run = drive_supervised_from(
        &nt.track,
        &cfg.sim,
        run_seed,
        plan.start_s,
        renderer,
        &mut driver,
        watch,
        |obs, input, s| {
            if plan.stops_at(obs, &mut kept) {
                return Ok(false);
            }
            if obs.decision % stride != 0 {
                return Ok(true);
            }
            // The mixture's expert and the supervisor's compute the same command.
            let expert_steered =
                s.verdict.control == InControl::Expert || s.policy_cmd == s.expert_cmd;
            let driver = if expert_steered {
                Controller::Expert
            } else {
                Controller::Policy
            };
            kept.push(&input.rgb, plan.sample(obs, s, driver, run_seed));
            Ok(true)
        },
    )?;
    kept.end(run.record.duration_s);
    Ok(kept)
}
