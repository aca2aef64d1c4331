//! The experiment's evaluation round (through [`crate::round`]) and its trajectories.

use std::path::Path;

use lanekeep_policy::PilotNet;
use lanekeep_render::{Image, Renderer};
use lanekeep_sim::{Observation, RunRecord, SimConfig};
use lanekeep_track::Track;

pub use crate::renderers::{adapter_name, with_renderer};

use super::config::{Algorithm, ExperimentConfig};
use super::results::RunResult;
use crate::camera_loop::drive_with_camera;
use crate::error::{ImitationError, Result};
use crate::round::run_round_then;
use crate::supervise::{
    PolicyDriver, Supervised, Watch, drive_supervised_from, drive_watched, resume_supervised,
};

/// A loaded track and its name in results.
pub struct NamedTrack {
    /// File stem.
    pub stem: String,
    /// Geometry.
    pub track: Track,
    /// Whether it is the test track.
    pub test: bool,
    /// Whether it is an extra evaluation track (evaluated only).
    pub extra: bool,
}

impl NamedTrack {
    /// Whether data may be collected on it.
    pub fn is_training(&self) -> bool {
        !self.test && !self.extra
    }
}

/// A supervised run's takeover count and where they happened (arc lengths).
type Takeovers = (u32, Vec<f64>);

/// One evaluation run's result with its trajectory.
pub struct Evaluated {
    /// The result row.
    pub result: RunResult,
    /// The unsupervised run.
    pub record: RunRecord,
}

/// Which of the evaluation's supervised runs (`evaluation.takeovers`) are driven. Both
/// give the same results, bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SupervisedRuns {
    /// Only those the rule would interrupt, and only from the first takeover: each
    /// unsupervised run is driven with the rule watching ([`drive_watched`]). Where it
    /// would never have taken over, the supervised run of the same seed is that run, with
    /// no takeovers; where it would, the supervised run starts at that takeover
    /// ([`resume_supervised`]: the decisions before it are the unsupervised run's,
    /// replayed by the physics alone). A model that finishes cleanly is evaluated in half
    /// the drives.
    #[default]
    WhereTheRuleActs,
    /// Every one, from the route start, after the unsupervised run: the evaluation as it
    /// was, kept to test and measure the default against.
    Every,
}

/// The evaluation round: `net` drives every track `evaluation.runs` times alone (distance
/// driven) and, with `evaluation.takeovers`, once more per run under the collection's
/// safety criterion (takeovers needed), where that run differs from the first
/// ([`SupervisedRuns::WhereTheRuleActs`]). Runs go in parallel; each has its own seed, the
/// same for every algorithm and iteration, so results do not depend on the thread count.
pub fn evaluate(
    cfg: &ExperimentConfig,
    tracks: &[NamedTrack],
    net: &PilotNet,
    algorithm: Algorithm,
    iteration: u32,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<Evaluated>> {
    evaluate_with(
        cfg,
        tracks,
        net,
        algorithm,
        iteration,
        progress,
        SupervisedRuns::default(),
    )
}

/// [`evaluate`], driving the supervised runs that `supervised` says.
pub fn evaluate_with(
    cfg: &ExperimentConfig,
    tracks: &[NamedTrack],
    net: &PilotNet,
    algorithm: Algorithm,
    iteration: u32,
    progress: &(dyn Fn(u64, u64) + Sync),
    supervised: SupervisedRuns,
) -> Result<Vec<Evaluated>> {
    let names: Vec<(&str, &Track)> = tracks.iter().map(|t| (t.stem.as_str(), &t.track)).collect();
    let camera = Some(cfg.sight());
    let watch = Watch {
        safety: &cfg.safety,
        criterion: cfg.collection.safety.evaluation_criterion(),
        classifier: None,
        expert: cfg.expert,
    };
    let takeovers = cfg.evaluation.takeovers;
    // Each run alone, and whether (and where: its first takeover) its supervised run must
    // be driven too.
    let outcomes: Vec<(RunRecord, Option<Takeovers>)> = run_round_then(
        &names,
        cfg.evaluation.runs,
        cfg.seed,
        camera,
        progress,
        |job, renderer| {
            let renderer = renderer.expect("the camera is on");
            let alone = |renderer| drive_policy(job.track, &cfg.sim, job.seed, renderer, net);
            match (takeovers, supervised) {
                (false, _) => Ok(((alone(renderer)?, None), false)),
                (true, SupervisedRuns::Every) => Ok(((alone(renderer)?, None), true)),
                (true, SupervisedRuns::WhereTheRuleActs) => {
                    let (record, first) = drive_watched(
                        job.track,
                        &cfg.sim,
                        job.seed,
                        renderer,
                        &mut PolicyDriver::new(net),
                        watch,
                    )?;
                    let again = first.is_some();
                    Ok(((record, first), again))
                }
            }
        },
        |job, renderer, (_, first)| {
            let renderer = renderer.expect("the camera is on");
            let mut at = Vec::new();
            let on_decision = |obs: &Observation<'_>, _: &Image, s: &Supervised| {
                if s.verdict.takeover.is_some() {
                    at.push(obs.frenet.s);
                }
                Ok(true)
            };
            let policy = &mut PolicyDriver::new(net);
            let run = match first {
                // A PilotNet's command depends on the frame alone, as resuming needs.
                Some(first) => resume_supervised(
                    job.track,
                    &cfg.sim,
                    renderer,
                    policy,
                    watch,
                    first,
                    on_decision,
                )?,
                None => drive_supervised_from(
                    job.track,
                    &cfg.sim,
                    job.seed,
                    0.0,
                    renderer,
                    policy,
                    watch,
                    on_decision,
                )?,
            };
            Ok((run.takeovers, at))
        },
    )?
    .into_iter()
    // With takeovers counted, no second drive means the rule never acted: none.
    .map(|((record, _), k)| (record, takeovers.then(|| k.unwrap_or_default())))
    .collect();
    let jobs = (0..tracks.len()).flat_map(|t| (1..=cfg.evaluation.runs).map(move |r| (t, r)));
    Ok(jobs
        .zip(outcomes)
        .map(|((t, r), (record, takeovers))| {
            let nt = &tracks[t];
            Evaluated {
                result: RunResult {
                    algorithm,
                    iteration,
                    track: nt.stem.clone(),
                    test_track: nt.test,
                    extra_track: nt.extra,
                    run: r,
                    seed: record.seed,
                    distance_m: record.distance_m,
                    progress_m: record.progress_m,
                    track_length_m: nt.track.length(),
                    finished: record.finished,
                    end: record.end.as_str().to_string(),
                    end_s_m: record.end_s,
                    end_x_m: record.end_x,
                    end_y_m: record.end_y,
                    duration_s: record.duration_s,
                    max_abs_lateral_m: record.max_abs_lateral_m,
                    mean_abs_lateral_m: record.mean_abs_lateral_m,
                    takeovers: takeovers.as_ref().map(|k| k.0),
                    takeover_s_m: takeovers.map(|k| k.1).unwrap_or_default(),
                },
                record,
            }
        })
        .collect())
}

/// The policy alone at the wheel, seeing the camera.
pub fn drive_policy(
    track: &Track,
    sim: &SimConfig,
    seed: u64,
    renderer: &mut Renderer,
    net: &PilotNet,
) -> Result<RunRecord> {
    drive_with_camera(track, sim, seed, renderer, |_, input| {
        let v = net.predict(&input.rgb)?;
        Ok(Some(f64::from(v[0])))
    })
}

/// Writes the evaluation runs' trajectories into `dir` (`<track>-run<r>.csv`), in the
/// one trajectory format ([`lanekeep_sim::trajectory_csv`]) that `lanekeep drive` writes too.
pub fn write_trajectories(dir: &Path, runs: &[Evaluated]) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|source| ImitationError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    for e in runs {
        let p = super::layout::trajectory_file(dir, &e.result.track, e.result.run);
        crate::fsutil::write_atomic(
            &p,
            lanekeep_sim::trajectory_csv(&e.record.trajectory).as_bytes(),
        )?;
    }
    Ok(())
}
