//! Rendering on worker threads and the evaluation round.
//!
//! Every thread keeps the renderers it has made (one per track and camera), so a rayon
//! pool renders in parallel with one wgpu device per thread. A renderer is taken out of
//! the cache while it is in use: a thread that steals another job while waiting (rayon
//! does, inside candle's and the kernels' parallel loops) makes its own rather than
//! sharing one. Frames do not depend on which renderer drew them.

use std::cell::RefCell;
use std::mem::ManuallyDrop;
use std::path::Path;

use lanekeep_policy::PilotNet;
use lanekeep_render::{Backend, CameraConfig, Renderer, SceneConfig};
use lanekeep_seed as seed;
use lanekeep_sim::{RunRecord, SimConfig};
use lanekeep_track::Track;
use rayon::prelude::*;

use super::config::{Algorithm, ExperimentConfig};
use super::results::RunResult;
use crate::camera_loop::drive_with_camera;
use crate::error::{ImitationError, Result};
use crate::supervise::{PolicyDriver, drive_supervised};

struct Cached {
    backend: Backend,
    renderer: Renderer,
}

thread_local! {
    // Never dropped: wgpu's device teardown touches its own thread-locals, which may
    // already be gone when a thread exits (a panic in debug builds). A pool thread lives
    // as long as the process; a short-lived thread leaks at most CACHE renderers.
    static RENDERERS: ManuallyDrop<RefCell<Vec<Cached>>> =
        const { ManuallyDrop::new(RefCell::new(Vec::new())) };
}

/// Most renderers a thread keeps.
const CACHE: usize = 4;

/// Calls `f` with this thread's renderer for `track` (made on first use).
pub fn with_renderer<T>(
    track: &Track,
    camera: &CameraConfig,
    backend: Backend,
    f: impl FnOnce(&mut Renderer) -> Result<T>,
) -> Result<T> {
    let taken = RENDERERS.with(|c| {
        let mut v = c.borrow_mut();
        v.iter()
            .position(|r| {
                r.backend == backend
                    && r.renderer.track_source() == track.source()
                    && r.renderer.camera() == camera
            })
            .map(|i| v.remove(i))
    });
    let mut cached = match taken {
        Some(c) => c,
        None => Cached {
            backend,
            renderer: Renderer::new(track, camera, &SceneConfig::default(), backend)?,
        },
    };
    let out = f(&mut cached.renderer);
    RENDERERS.with(|c| {
        let mut v = c.borrow_mut();
        if v.len() >= CACHE {
            v.remove(0);
        }
        v.push(cached);
    });
    out
}

/// The adapter this process renders with under `backend`.
pub fn adapter_name(track: &Track, camera: &CameraConfig, backend: Backend) -> Result<String> {
    with_renderer(track, camera, backend, |r| Ok(r.adapter().to_string()))
}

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

/// The evaluation round: `net` drives every track `evaluation.runs` times alone (distance
/// driven) and, with `evaluation.takeovers`, once more per run under the collection's
/// safety criterion (takeovers needed). Runs go in parallel; each has its own seed, the same for every
/// algorithm and iteration, so results do not depend on the thread count.
pub fn evaluate(
    cfg: &ExperimentConfig,
    tracks: &[NamedTrack],
    net: &PilotNet,
    algorithm: Algorithm,
    iteration: u32,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<Evaluated>> {
    let runs = cfg.evaluation.runs;
    let jobs: Vec<(usize, u32, bool)> = (0..tracks.len())
        .flat_map(|t| {
            (1..=runs).flat_map(move |r| {
                std::iter::once((t, r, false))
                    .chain(cfg.evaluation.takeovers.then_some((t, r, true)))
            })
        })
        .collect();
    let total = jobs.len() as u64;
    let done = std::sync::atomic::AtomicU64::new(0);
    let outcomes: Vec<(RunRecord, Option<Takeovers>)> = jobs
        .par_iter()
        .map(|&(t, r, supervised)| {
            let nt = &tracks[t];
            let run_seed = seed::run_seed(cfg.seed, &nt.stem, r);
            let out = with_renderer(&nt.track, &cfg.camera, cfg.backend, |renderer| {
                if supervised {
                    let mut at = Vec::new();
                    let run = drive_supervised(
                        &nt.track,
                        &cfg.sim,
                        run_seed,
                        renderer,
                        &mut PolicyDriver::new(net),
                        &cfg.safety,
                        cfg.collection.safety.evaluation_criterion(),
                        |obs, _, s| {
                            if s.verdict.takeover.is_some() {
                                at.push(obs.frenet.s);
                            }
                            Ok(true)
                        },
                    )?;
                    Ok((run.record, Some((run.takeovers, at))))
                } else {
                    let rec = drive_policy(&nt.track, &cfg.sim, run_seed, renderer, net)?;
                    Ok((rec, None))
                }
            })?;
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(n, total);
            Ok(out)
        })
        .collect::<Result<_>>()?;
    let mut out = Vec::new();
    let mut it = jobs.iter().zip(outcomes);
    while let Some((&(t, r, _), (record, _))) = it.next() {
        let takeovers = if cfg.evaluation.takeovers {
            it.next().and_then(|(_, (_, k))| k)
        } else {
            None
        };
        let nt = &tracks[t];
        out.push(Evaluated {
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
        });
    }
    Ok(out)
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
