//! One round of runs: every track driven `runs` times (and each run in `variants` ways),
//! in parallel on the current rayon pool. Each run has its own seed, derived from the
//! round's seed, the track's name and the run number (so the same for every variant,
//! algorithm and iteration), and, when the camera is on, this thread's cached renderer.
//! Results come back in (track, run, variant) order, whatever the thread count. The
//! experiment's evaluation round and `lanekeep drive` both go through here.

use lanekeep_render::Renderer;
use lanekeep_seed as seed;
use lanekeep_track::Track;
use rayon::prelude::*;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crate::error::Result;
use crate::renderers::{Sight, with_renderer};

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
    camera: Option<Sight<'_>>,
    progress: &(dyn Fn(u64, u64) + Sync),
    run: impl Fn(&RoundRun<'_>, Option<&mut Renderer>) -> Result<T> + Sync,
) -> Result<Vec<T>> {
    let jobs = round_jobs(tracks, runs, variants, round_seed);
    let total = jobs.len() as u64;
    let done = AtomicU64::new(0);
    jobs.par_iter()
        .map(|job| {
            let out = drive(job, camera, &run)?;
            let n = done.fetch_add(1, Ordering::Relaxed) + 1;
            progress(n, total);
            Ok(out)
        })
        .collect()
}

/// A round whose runs may each need a second drive (variant 1, same seed) that depends
/// on the first (variant 0): `first` drives every (track, run) and says whether `then`
/// must drive it again. A second drive starts as soon as its first ends, beside the
/// other runs' first drives, so the threads stay as busy as when every run is driven
/// twice ([`run_round`] with two variants). Results in (track, run) order, whatever the
/// thread count; `progress(done, total)` counts a second drive not needed as done.
pub fn run_round_then<T: Send, U: Send>(
    tracks: &[(&str, &Track)],
    runs: u32,
    round_seed: u64,
    camera: Option<Sight<'_>>,
    progress: &(dyn Fn(u64, u64) + Sync),
    first: impl Fn(&RoundRun<'_>, Option<&mut Renderer>) -> Result<(T, bool)> + Sync,
    then: impl Fn(&RoundRun<'_>, Option<&mut Renderer>, &T) -> Result<U> + Sync,
) -> Result<Vec<(T, Option<U>)>> {
    let jobs = round_jobs(tracks, runs, 1, round_seed);
    let total = 2 * jobs.len() as u64;
    let done = AtomicU64::new(0);
    let failed = AtomicBool::new(false);
    let count = |k: u64| progress(done.fetch_add(k, Ordering::Relaxed) + k, total);
    // Each run's result, once driven (none where it was skipped after an error).
    type Slot<T, U> = Mutex<Option<Result<(T, Option<U>)>>>;
    let slots: Vec<Slot<T, U>> = jobs.iter().map(|_| Mutex::new(None)).collect();
    let put = |i: usize, r: Result<(T, Option<U>)>| {
        failed.fetch_or(r.is_err(), Ordering::Relaxed);
        *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
    };
    rayon::scope(|s| {
        for (i, job) in jobs.iter().enumerate() {
            let (first, then, count, put, failed) = (&first, &then, &count, &put, &failed);
            s.spawn(move |s| {
                if failed.load(Ordering::Relaxed) {
                    return;
                }
                match drive(job, camera, first) {
                    Ok((t, true)) => {
                        count(1);
                        s.spawn(move |_| {
                            let again = RoundRun { variant: 1, ..*job };
                            let r = drive(&again, camera, |j, r| then(j, r, &t));
                            count(1);
                            put(i, r.map(|u| (t, Some(u))));
                        });
                    }
                    Ok((t, false)) => {
                        count(2);
                        put(i, Ok((t, None)));
                    }
                    Err(e) => put(i, Err(e)),
                }
            });
        }
    });
    // The first error in the runs' order. A run skipped after an error has no result,
    // and that error is in another slot.
    let mut out = Vec::with_capacity(slots.len());
    for m in slots {
        match m.into_inner().unwrap_or_else(|e| e.into_inner()) {
            Some(Ok(v)) => out.push(v),
            Some(Err(e)) => return Err(e),
            None => {}
        }
    }
    assert_eq!(out.len(), jobs.len(), "every run is driven when none fails");
    Ok(out)
}

/// The round's (track, run, variant) jobs, in that order.
fn round_jobs<'a>(
    tracks: &[(&'a str, &'a Track)],
    runs: u32,
    variants: u32,
    round_seed: u64,
) -> Vec<RoundRun<'a>> {
    tracks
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
        .collect()
}

/// Drives one job, with this thread's renderer for its track when the camera is on.
fn drive<T>(
    job: &RoundRun<'_>,
    camera: Option<Sight<'_>>,
    run: impl FnOnce(&RoundRun<'_>, Option<&mut Renderer>) -> Result<T>,
) -> Result<T> {
    match camera {
        Some(sight) => with_renderer(job.track, sight, |r| run(job, Some(r))),
        None => run(job, None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    /// Second drives run exactly where the first asked for one, with the first's result
    /// and the same seed; results come back in (track, run) order whatever the thread
    /// count, and progress counts a second drive not needed as done.
    #[test]
    fn a_second_drive_runs_only_where_the_first_asks_for_it() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures");
        let a = Track::load(dir.join("short_straight.toml")).unwrap();
        let b = Track::load(dir.join("short_curves.toml")).unwrap();
        let tracks = [("a", &a), ("b", &b)];
        for threads in [1, 2, 3] {
            let seconds = AtomicUsize::new(0);
            let last = Mutex::new((0, 0));
            let out = crate::lanes::in_pool(threads, || {
                run_round_then(
                    &tracks,
                    3,
                    11,
                    None,
                    &|d, n| {
                        let mut l = last.lock().unwrap();
                        *l = (*l).max((d, n));
                    },
                    |job, r| {
                        assert!(r.is_none() && job.variant == 0);
                        Ok(((job.track_index, job.run, job.seed), job.run != 2))
                    },
                    |job, _, first: &(usize, u32, u64)| {
                        seconds.fetch_add(1, Ordering::SeqCst);
                        assert_eq!(job.variant, 1);
                        assert_eq!((job.track_index, job.run, job.seed), *first);
                        Ok(job.run * 10)
                    },
                )
                .unwrap()
            });
            let got: Vec<(usize, u32, Option<u32>)> =
                out.iter().map(|((t, r, _), u)| (*t, *r, *u)).collect();
            assert_eq!(
                got,
                [
                    (0, 1, Some(10)),
                    (0, 2, None),
                    (0, 3, Some(30)),
                    (1, 1, Some(10)),
                    (1, 2, None),
                    (1, 3, Some(30)),
                ],
                "{threads} threads"
            );
            assert_eq!(seconds.load(Ordering::SeqCst), 4, "{threads} threads");
            assert_eq!(last.into_inner().unwrap(), (12, 12));
            // The seeds are the round's, as run_round gives them.
            let seeds = run_round(&tracks, 3, 1, 11, None, &|_, _| {}, |job, _| Ok(job.seed));
            let firsts: Vec<u64> = out.iter().map(|((_, _, s), _)| *s).collect();
            assert_eq!(firsts, seeds.unwrap());
        }
    }

    /// An error ends the round with that error, whichever drive it came from.
    #[test]
    fn an_error_in_either_drive_is_the_rounds_error() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures");
        let a = Track::load(dir.join("short_straight.toml")).unwrap();
        let tracks = [("a", &a)];
        let fail = |what: &str| crate::error::ImitationError::setting("test", what);
        for second in [false, true] {
            let e = run_round_then(
                &tracks,
                4,
                1,
                None,
                &|_, _| {},
                |job, _| {
                    if !second && job.run == 3 {
                        return Err(fail("first"));
                    }
                    Ok(((), true))
                },
                |job, _, _| {
                    if second && job.run == 2 {
                        return Err(fail("second"));
                    }
                    Ok(())
                },
            )
            .unwrap_err()
            .to_string();
            assert!(e.contains(if second { "second" } else { "first" }), "{e}");
        }
    }
}
