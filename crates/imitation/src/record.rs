//! Recording expert demonstrations: the expert drives, the camera sees, each decision
//! becomes a (frame, steering label, provenance) sample.

use lanekeep_render::Renderer;
use lanekeep_seed as seed;
use lanekeep_sim::{ExpertConfig, SimConfig};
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
    /// Keep one decision in this many (1.0: every decision; fractional strides keep
    /// decisions `floor(j * every)`, spreading the samples evenly along the route).
    pub every: f64,
    /// The expert who drives (built anew for every run from its seed).
    pub expert: ExpertConfig,
}

impl RecordPlan {
    /// The stride that spreads `samples` evenly over one lap of `track` (at least 1): the
    /// base demonstrations then cover the whole track, as a person driving "around the
    /// first training track" would give.
    pub fn lap_stride(track: &Track, cfg: &SimConfig, samples: u64) -> f64 {
        let metres_per_decision = cfg.speed_mps() / f64::from(cfg.decision_hz);
        // 1 % short of the lap, so that one run holds them all.
        let decisions = 0.99 * track.length() / metres_per_decision;
        (decisions / samples.max(1) as f64).max(1.0)
    }

    /// Whether decision `d` of a run is kept.
    pub fn keeps(&self, d: u64) -> bool {
        if self.every <= 1.0 {
            return true;
        }
        // Is there a j with floor(j * every) == d?
        let j = (d as f64 / self.every).ceil();
        j * self.every < (d + 1) as f64
    }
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
        return Err(ImitationError::setting("samples", "must be at least 1"));
    }
    if !(plan.every.is_finite() && plan.every > 0.0) {
        return Err(ImitationError::setting(
            "every",
            format!("the recording stride must be positive, got {}", plan.every),
        ));
    }
    let mut written = 0u64;
    let mut runs = 0;
    let mut simulated = 0.0;
    while written < plan.samples {
        if runs >= plan.max_runs {
            return Err(ImitationError::Failed {
                what: format!("recording on {}", plan.track_name),
                reason: format!(
                    "only {written} of {} samples after {runs} runs",
                    plan.samples
                ),
            });
        }
        runs += 1;
        let run_seed = seed::run_seed(plan.seed, &plan.track_name, runs);
        let mut expert = plan.expert.build(cfg, run_seed);
        let rec = drive_with_camera(track, cfg, run_seed, renderer, |obs, input| {
            if written >= plan.samples {
                return Ok(None);
            }
            let steer = expert.command(obs);
            if !plan.keeps(obs.decision) {
                return Ok(Some(steer));
            }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(every: f64) -> RecordPlan {
        RecordPlan {
            samples: 901,
            seed: 1,
            iteration: 0,
            track_name: "t".into(),
            max_runs: 1,
            every,
            expert: ExpertConfig::default(),
        }
    }

    #[test]
    fn a_fractional_stride_keeps_evenly_spread_decisions() {
        let p = plan(1.9);
        let kept: Vec<u64> = (0..20).filter(|&d| p.keeps(d)).collect();
        // floor(j * 1.9) for j = 0, 1, ...
        let want: Vec<u64> = (0..11)
            .map(|j| (f64::from(j) * 1.9).floor() as u64)
            .filter(|&d| d < 20)
            .collect();
        assert_eq!(kept, want);
        assert!((0..50).all(|d| plan(1.0).keeps(d)));
        assert_eq!((0..100).filter(|&d| plan(2.0).keeps(d)).count(), 50);
    }

    #[test]
    fn the_lap_stride_spreads_901_samples_over_train1() {
        let t = Track::load(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tracks/train1.toml"),
        )
        .unwrap();
        let cfg = SimConfig::default();
        let every = RecordPlan::lap_stride(&t, &cfg, 901);
        // 1925 m at 1.11 m per decision: about 1,733 decisions, one in 1.9 kept.
        assert!((1.85..1.95).contains(&every), "{every}");
        let p = plan(every);
        let last = (0..2000u64).filter(|&d| p.keeps(d)).nth(900).unwrap();
        let metres = last as f64 * cfg.speed_mps() / f64::from(cfg.decision_hz);
        assert!(
            metres > 0.97 * t.length() && metres < t.length(),
            "{metres}"
        );
    }
}
