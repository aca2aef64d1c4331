//! One round of runs: every track driven `runs` times (and each run in `variants` ways),
//! in parallel on the current rayon pool. Each run has its own seed, derived from the
//! round's seed, the track's name and the run number (so the same for every variant,
//! algorithm and iteration), and, when the camera is on, this thread's cached renderer.
//! Results come back in (track, run, variant) order, whatever the thread count. The
//! experiment's evaluation round and `lanekeep drive` both go through here.

use lanekeep_render::{Backend, CameraConfig, Renderer};
use lanekeep_seed as seed;
use lanekeep_track::Track;
use rayon::prelude::*;

use crate::error::Result;
use crate::renderers::with_renderer;

/// One run of a round.
#[derive(Debug, Clone, Copy)]
pub struct RoundRun<'a> {
    /// Index of the track in the round's list.
    pub track_index: usize,
    /// The track.
    pub track: &'a Track,
    /// Its name in results (the file stem).
    pub stem: &'a str,
    /// Run number, from 1.
    pub run: u32,
    /// Which way of driving this run (0..variants): same seed, another driver or rule.
    pub variant: u32,
    /// The run's seed: `seed::run_seed(round seed, stem, run)`.
    pub seed: u64,
}

/// Runs `run` for every (track, run, variant) of the round; `camera` attaches this
/// thread's renderer for the run's track (`None`: no camera, no renderer).
/// `progress(done, total)` is called after each run.
pub fn run_round<T: Send>(
    tracks: &[(&str, &Track)],
    runs: u32,
    variants: u32,
    round_seed: u64,
    camera: Option<(&CameraConfig, Backend)>,
    progress: &(dyn Fn(u64, u64) + Sync),
    run: impl Fn(&RoundRun<'_>, Option<&mut Renderer>) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    let jobs: Vec<RoundRun<'_>> = tracks
        .iter()
        .enumerate()
        .flat_map(|(k, &(stem, track))| {
            (1..=runs).flat_map(move |r| {
                (0..variants).map(move |variant| RoundRun {
                    track_index: k,
                    track,
                    stem,
                    run: r,
                    variant,
                    seed: seed::run_seed(round_seed, stem, r),
                })
            })
        })
        .collect();
    let total = jobs.len() as u64;
    let done = std::sync::atomic::AtomicU64::new(0);
    jobs.par_iter()
        .map(|job| {
            let out = match camera {
                Some((cam, backend)) => {
                    with_renderer(job.track, cam, backend, |r| run(job, Some(r)))
                }
                None => run(job, None),
            }?;
            let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(n, total);
            Ok(out)
        })
        .collect()
}
