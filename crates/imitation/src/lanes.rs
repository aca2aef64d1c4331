//! Lanes: work items (an experiment's algorithms, a sweep's jobs), each inside its own
//! rayon pool with its own thread budget (for an experiment's algorithms, re-sized to the
//! lanes still busy at every iteration, evaluation and training epoch: [`run_shared`]
//! and [`Share`]'s [`lanekeep_policy::EpochPool`]), so two trainings side by
//! side never compete for one pool's threads (with one shared pool, a thread waiting
//! inside one training steals the other's work, and neither gets a core of its own).
//!
//! Pools are kept for the life of the process and reused: their threads keep their
//! renderers (see [`crate::renderers`]), which are never dropped. Results never depend on
//! the budgets: every kernel splits work so that each value is reduced in one fixed order.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use rayon::ThreadPool;

/// Idle pools, by thread count.
static POOLS: Mutex<Vec<(usize, Arc<ThreadPool>)>> = Mutex::new(Vec::new());

/// A pool of `threads` threads from the cache (or a new one), returned on drop.
struct Borrowed(Option<(usize, Arc<ThreadPool>)>);

impl Borrowed {
    fn take(threads: usize) -> Self {
        let mut idle = POOLS.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(i) = idle.iter().position(|(n, _)| *n == threads) {
            return Self(Some(idle.swap_remove(i)));
        }
        drop(idle);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("lanekeep-lane-{i}"))
            .build()
            .map(Arc::new)
            // Cannot start threads: run in the caller's pool instead (same results).
            .ok();
        Self(pool.map(|p| (threads, p)))
    }

    fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        match &self.0 {
            Some((_, pool)) => pool.install(f),
            None => f(),
        }
    }
}

impl Drop for Borrowed {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            POOLS.lock().unwrap_or_else(|e| e.into_inner()).push(p);
        }
    }
}

/// The threads the caller may use: its rayon pool's (the global pool's, or the one it
/// runs in).
pub fn threads() -> usize {
    rayon::current_num_threads()
}

/// Runs `f` inside a pool of `threads` threads (kept and reused, as lanes' are).
pub fn in_pool<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    if threads == rayon::current_num_threads() {
        return f();
    }
    Borrowed::take(threads).install(f)
}

/// How `threads` threads are split over `items` work items: (lanes, threads per lane).
pub fn split(threads: usize, items: usize) -> (usize, usize) {
    let lanes = threads.min(items).max(1);
    (lanes, (threads / lanes).max(1))
}

/// A lane's share of the threads, taken afresh at each call: all of them divided by the
/// lanes busy now, so that when the others have finished, the last lane gets every
/// thread for its next piece of work.
#[derive(Debug)]
pub struct Share<'a> {
    busy: &'a AtomicUsize,
    threads: usize,
}

impl Share<'_> {
    /// The threads this lane would get now.
    pub fn threads(&self) -> usize {
        (self.threads / self.busy.load(Ordering::SeqCst).max(1)).max(1)
    }

    /// Runs `f` in a pool of [`Share::threads`] threads.
    pub fn install<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        in_pool(self.threads(), f)
    }
}

/// A training's epochs, each in the lane's share of the threads when it begins: a
/// training that outlasts the other lanes' work gets their threads for the rest.
impl lanekeep_policy::EpochPool for Share<'_> {
    fn run(&self, epoch: &mut (dyn FnMut() + Send)) {
        self.install(epoch);
    }

    fn threads(&self) -> usize {
        Share::threads(self)
    }
}

/// Runs `f` on every item, all at once (a lane each), each lane re-sizing its pool
/// whenever it calls [`Share::install`] to the threads divided by the lanes busy then (at
/// least one); the results in the items' order. With more items than threads the lanes
/// start one-thread pools that the system time-slices: starting every algorithm at once
/// is what keeps the longest one off the end of the critical path (the quick preset:
/// 374 s, against 400 s with at most one lane per thread, and 372 s for the one shared
/// pool this replaced).
pub fn run_shared<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(&T, &Share<'_>) -> R + Sync,
) -> Vec<R> {
    let threads = threads.max(1);
    let lanes = items.len().max(1);
    let busy = AtomicUsize::new(0);
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<R>>> = Mutex::new(items.iter().map(|_| None).collect());
    std::thread::scope(|s| {
        for _ in 0..lanes {
            s.spawn(|| {
                let share = Share {
                    busy: &busy,
                    threads,
                };
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(item) = items.get(i) else {
                        return;
                    };
                    busy.fetch_add(1, Ordering::SeqCst);
                    let r = f(item, &share);
                    busy.fetch_sub(1, Ordering::SeqCst);
                    results.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
                }
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .map(|r| r.expect("every item ran"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn items_run_in_their_own_pools_and_the_last_busy_lane_gets_every_thread() {
        assert_eq!(split(2, 6), (2, 1));
        assert_eq!(split(2, 1), (1, 2));
        assert_eq!(split(8, 3), (3, 2));
        assert_eq!(split(1, 4), (1, 1));
        let items: Vec<u32> = (0..7).collect();
        // Seven lanes busy on two threads: a one-thread pool each, results in order.
        let all_busy = std::sync::Barrier::new(items.len());
        let out = run_shared(&items, 2, |&i, share| {
            all_busy.wait();
            let r = share.install(|| (i * 10, rayon::current_num_threads()));
            all_busy.wait();
            r
        });
        assert_eq!(
            out.iter().map(|o| o.0).collect::<Vec<_>>(),
            [0, 10, 20, 30, 40, 50, 60]
        );
        assert!(out.iter().all(|o| o.1 == 1), "{out:?}");
        let out = in_pool(3, rayon::current_num_threads);
        assert_eq!(out, 3);
        // Pools are reused, not made per call: never more one-thread pools than lanes
        // ran at once.
        for _ in 0..5 {
            run_shared(&items, 2, |_, share| share.install(|| ()));
        }
        let ones = POOLS
            .lock()
            .unwrap()
            .iter()
            .filter(|(n, _)| *n == 1)
            .count();
        assert!((1..=items.len()).contains(&ones), "{ones} one-thread pools");

        // The last busy lane gets every thread.
        // Item 0 is short, item 1 long: once item 0 is done, item 1's next piece of
        // work runs with both threads.
        let items = [0u32, 1];
        let out = run_shared(&items, 2, |&i, share| {
            let first = share.install(rayon::current_num_threads);
            if i == 1 {
                while share.threads() != 2 {
                    std::thread::yield_now();
                }
            }
            (first, share.install(rayon::current_num_threads))
        });
        assert_eq!(out[1].1, 2, "{out:?}");
        assert!(out[0].0 <= 2 && out[1].0 <= 2, "{out:?}");
    }

    /// A training that outlasts the other lane gets both threads from its next epoch on,
    /// not only from its next iteration.
    #[test]
    fn a_training_that_outlasts_the_other_lanes_gets_their_threads_at_its_next_epoch() {
        use lanekeep_policy::model::ConvSpec;
        use lanekeep_policy::{Architecture, Examples, FRAME_BYTES, PilotNet, TrainConfig};
        use std::sync::atomic::AtomicBool;
        let arch = Architecture {
            name: "tiny".into(),
            convs: vec![ConvSpec {
                filters: 2,
                kernel: 6,
                stride: 6,
            }],
            hidden: vec![3],
            normalisation: "x / 127.5 - 1".into(),
        };
        let net = PilotNet::new(arch, 3, &candle_core::Device::Cpu).unwrap();
        let frames: Vec<u8> = (0..4 * FRAME_BYTES).map(|i| (i % 251) as u8).collect();
        let labels = [0.1f32, -0.2, 0.3, 0.0];
        let data = Examples {
            frames: &frames,
            labels: &labels,
        };
        let none = Examples {
            frames: &[],
            labels: &[],
        };
        let cfg = TrainConfig {
            epochs: 3,
            batch_size: 2,
            ..TrainConfig::default()
        };
        let both_busy = std::sync::Barrier::new(2);
        let training = AtomicBool::new(false);
        let out = run_shared(&[0u32, 1], 2, |&i, share| {
            both_busy.wait();
            if i == 0 {
                // The other lane's short work ends once the training has begun.
                while !training.load(Ordering::SeqCst) {
                    std::thread::yield_now();
                }
                return Vec::new();
            }
            let mut threads = Vec::new();
            lanekeep_policy::train_split_in(
                &net,
                &data,
                &none,
                &cfg,
                None,
                |step, _| {
                    threads.push(rayon::current_num_threads());
                    training.store(true, Ordering::SeqCst);
                    // The end of epoch 1 (two steps an epoch): wait for the other lane.
                    if step == 2 {
                        while share.threads() != 2 {
                            std::thread::yield_now();
                        }
                    }
                },
                share,
            )
            .unwrap();
            threads
        });
        assert_eq!(out[1], [1, 1, 2, 2, 2, 2]);
    }
}
