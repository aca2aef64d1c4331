//! Recording expert demonstrations: the expert drives, the camera sees, each decision
//! becomes a (frame, steering label, provenance) sample.

use lanekeep_render::Renderer;
use lanekeep_sim::{Driver, PurePursuit, SimConfig, seed};
use lanekeep_track::Track;

use crate::camera_loop::drive_with_camera;
use crate::dataset::{Controller, DatasetWriter, SampleMeta};
use crate::error::{ImitationError, Result};

/// What to record.
#[derive(Debug, Clone)]
pub struct RecordPlan {
    /// Samples to collect.
    pub samples: u64,
    /// Experiment seed; run `k` on the track uses `seed::run_seed(seed, track, k)`.
    pub seed: u64,
    /// Iteration number written into the provenance.
    pub iteration: u32,
    /// Track name in the provenance and seed derivation (the file stem).
    pub track_name: String,
    /// Runs to try at most before giving up (a run that ends early is followed by the
    /// next run's seed).
    pub max_runs: u32,
}

/// How a recording went.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSummary {
    /// Samples written.
    pub samples: u64,
    /// Runs driven.
    pub runs: u32,
    /// Simulated seconds driven.
    pub simulated_s: f64,
}

/// Records `plan.samples` expert samples on `track` into `writer`, committing at the end
/// of every run (so a crash loses at most the run in progress).
pub fn record_expert(
    track: &Track,
    cfg: &SimConfig,
    renderer: &mut Renderer,
    writer: &mut DatasetWriter,
    plan: &RecordPlan,
    mut progress: impl FnMut(u64),
) -> Result<RecordSummary> {
    if plan.samples == 0 {
        return Err(ImitationError::Config("samples must be at least 1".into()));
    }
    let mut written = 0u64;
    let mut runs = 0;
    let mut simulated = 0.0;
    let mut expert = PurePursuit::default();
    while written < plan.samples {
        if runs >= plan.max_runs {
            return Err(ImitationError::Config(format!(
                "only {written} of {} samples after {runs} runs on {}",
                plan.samples, plan.track_name
            )));
        }
        runs += 1;
        let run_seed = seed::run_seed(plan.seed, &plan.track_name, runs);
        expert.reset();
        let rec = drive_with_camera(track, cfg, run_seed, renderer, |obs, input| {
            if written >= plan.samples {
                return Ok(None);
            }
            let steer = expert.command(obs);
            let f = &obs.frenet;
            writer.push(
                &input.rgb,
                &SampleMeta {
                    steering: steer,
                    iteration: plan.iteration,
                    track: plan.track_name.clone(),
                    run: runs,
                    decision: obs.decision,
                    s_m: f.s,
                    lateral_m: f.lateral_offset,
                    heading_error_rad: f.heading_error,
                    driver: Controller::Expert,
                    safe: true,
                    seed: run_seed,
                },
            )?;
            written += 1;
            progress(written);
            Ok(Some(steer))
        })?;
        simulated += rec.duration_s;
        writer.commit()?;
    }
    Ok(RecordSummary {
        samples: written,
        runs,
        simulated_s: simulated,
    })
}
