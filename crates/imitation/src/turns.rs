//! Numbered runs that share one budget (a collection's samples), driven side by side
//! ahead of their turn and taken in turn, so that the outcome is that of one run after
//! the other whatever the threads.
//!
//! Run `n` is driven with the budget still open when it starts, which is never less than
//! the budget its turn leaves it (runs before it only use budget up). When its turn
//! comes, `take` gets it with that budget and cuts it to it (see
//! [`crate::buffered::BufferedRun`]); a run that failed with more budget than its turn
//! leaves is driven again with the budget of its turn (with less, it may have stopped
//! before it failed). While a run drives, the budget it sees shrinks as the runs before
//! it are taken ([`Budget::now`]): once the budget is full, the runs still in flight stop
//! at their next decision, and are dropped.
//!
//! As many runs are in flight as the pool has threads; while they run, the pool is not
//! re-sized, so when [`EpochPool::threads`] grows (another lane finished), no new run
//! starts until those in flight are done, and the next ones go in the larger pool.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

use lanekeep_policy::EpochPool;

use crate::budget::Budget;
use crate::error::{ImitationError, Result};

/// Drives run `number` (from 1) with the budget left open for it.
pub type Drive<'a, R> = dyn Fn(u32, Budget) -> Result<R> + Sync + 'a;

/// Takes run `number` in its turn with `left` budget: returns the budget it used (at
/// most `left`).
pub type Take<'a, R> = dyn FnMut(u32, u64, R) -> Result<u64> + Send + 'a;

/// Where the runs stand.
struct State<'t, R> {
    /// The next run to start.
    next: u32,
    /// Runs taken.
    taken: u32,
    /// Budget used by the runs taken.
    used: u64,
    in_flight: usize,
    /// Runs done and not yet taken, with the budget each was driven with.
    ready: BTreeMap<u32, (u64, Result<R>)>,
    failed: Option<ImitationError>,
    take: &'t mut Take<'t, R>,
}

/// What every run of one call shares.
struct Shared<'a, 't, R> {
    state: Mutex<State<'t, R>>,
    runs: u32,
    budget: u64,
    /// The budget open to the next run in turn (`budget` less what the runs taken used;
    /// 0 once a run failed): what the runs in flight see shrink.
    open_now: Arc<AtomicU64>,
    drive: &'a Drive<'a, R>,
    pool: &'a (dyn EpochPool + Sync),
}

impl<'t, R> Shared<'_, 't, R> {
    fn lock(&self) -> MutexGuard<'_, State<'t, R>> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Whether another run may start at all.
    fn open(&self, s: &State<'t, R>) -> bool {
        s.failed.is_none() && s.used < self.budget && s.next <= self.runs
    }

    /// Takes the runs whose turn has come, in order, and tells the runs in flight what
    /// is open now.
    fn take_ready(&self, s: &mut State<'t, R>) {
        self.take_in_turn(s);
        let open = match s.failed {
            Some(_) => 0,
            None => self.budget.saturating_sub(s.used),
        };
        self.open_now.store(open, Ordering::Relaxed);
    }

    fn take_in_turn(&self, s: &mut State<'t, R>) {
        loop {
            if s.failed.is_some() || s.used >= self.budget {
                s.ready.clear();
                return;
            }
            let number = s.taken + 1;
            let Some((driven_with, run)) = s.ready.remove(&number) else {
                return;
            };
            let left = self.budget - s.used;
            let run = match run {
                Err(_) if left < driven_with => (self.drive)(number, Budget::fixed(left)),
                run => run,
            };
            match run.and_then(|r| (s.take)(number, left, r)) {
                Ok(used) => {
                    s.used += used.min(left);
                    s.taken = number;
                }
                Err(e) => s.failed = Some(e),
            }
        }
    }
}

/// Starts runs while the budget is open, up to `width` in flight, and none once the
/// caller's pool would have more threads than `width` (if `may_grow`): those in flight
/// finish, and the caller goes on in the larger pool.
fn start<'scope, 't, R: Send>(
    scope: &rayon::Scope<'scope>,
    shared: &'scope Shared<'_, 't, R>,
    s: &mut State<'t, R>,
    width: usize,
    may_grow: bool,
) {
    loop {
        let threads = shared.pool.threads();
        if !shared.open(s)
            || s.in_flight >= width.min(threads).max(1)
            || (may_grow && threads > width)
        {
            return;
        }
        let (number, open) = (s.next, shared.budget - s.used);
        s.next += 1;
        s.in_flight += 1;
        scope.spawn(move |scope| {
            let run = (shared.drive)(number, Budget::shared(open, &shared.open_now));
            let mut s = shared.lock();
            s.in_flight -= 1;
            s.ready.insert(number, (open, run));
            shared.take_ready(&mut s);
            start(scope, shared, &mut s, width, may_grow);
        });
    }
}

/// Drives runs `1..=runs` until `budget` is used up, as many at a time as `pool` has
/// threads, and gives each to `take` in turn (see the module's documentation). Returns
/// the runs taken; the first run that fails in its turn is the error.
pub fn in_turn<R: Send>(
    runs: u32,
    budget: u64,
    pool: &(dyn EpochPool + Sync),
    drive: &Drive<'_, R>,
    take: &mut Take<'_, R>,
) -> Result<u32> {
    let shared = Shared {
        state: Mutex::new(State {
            next: 1,
            taken: 0,
            used: 0,
            in_flight: 0,
            ready: BTreeMap::new(),
            failed: None,
            take,
        }),
        runs,
        budget,
        open_now: Arc::new(AtomicU64::new(budget)),
        drive,
        pool,
    };
    let mut last_width = 0;
    while shared.open(&shared.lock()) {
        pool.run(&mut || {
            let width = rayon::current_num_threads().max(1);
            // A pool that did not grow when asked to (it could not start threads) is
            // used as it is, not asked again.
            let may_grow = width != last_width;
            last_width = width;
            rayon::scope(|scope| {
                let mut s = shared.lock();
                start(scope, &shared, &mut s, width, may_grow);
            });
        });
    }
    let s = shared
        .state
        .into_inner()
        .unwrap_or_else(PoisonError::into_inner);
    match s.failed {
        Some(e) => Err(e),
        None => Ok(s.taken),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use lanekeep_policy::CallersPool;

    /// A made-up run `n`: with no budget limit it would use `n % 4 + 1`; with `open`
    /// budget it uses at most what is open when it ends. Run 5 fails unless its budget
    /// stops it first.
    fn drive(n: u32, open: Budget) -> Result<(u32, u64)> {
        let wants = u64::from(n % 4 + 1);
        if n == 5 && open.now() > 1 {
            return Err(ImitationError::setting("run", "five failed"));
        }
        Ok((n, wants.min(open.now())))
    }

    fn one_after_the_other(runs: u32, budget: u64) -> (Result<u32>, Vec<(u32, u64)>) {
        let mut out = Vec::new();
        let mut used = 0;
        for n in 1..=runs {
            if used >= budget {
                break;
            }
            match drive(n, Budget::fixed(budget - used)) {
                Ok(r) => {
                    used += r.1;
                    out.push(r);
                }
                Err(e) => return (Err(e), out),
            }
        }
        (Ok(out.len() as u32), out)
    }

    fn side_by_side(threads: usize, runs: u32, budget: u64) -> (Result<u32>, Vec<(u32, u64)>) {
        let mut out = Vec::new();
        let taken = crate::lanes::in_pool(threads, || {
            in_turn(
                runs,
                budget,
                &CallersPool,
                &drive,
                &mut |n, left, (m, used)| {
                    assert_eq!(n, m, "runs are taken in turn");
                    // Cut to the budget the turn leaves, as a collection run is.
                    let used = used.min(left);
                    out.push((n, used));
                    Ok(used)
                },
            )
        });
        (taken, out)
    }

    #[test]
    fn runs_driven_side_by_side_are_taken_as_one_after_the_other() {
        for runs in [1, 3, 4, 8] {
            for budget in [1, 2, 5, 7, 9, 10, 11, 30] {
                let (want, want_runs) = one_after_the_other(runs, budget);
                for threads in [1, 2, 3, 5] {
                    let (got, got_runs) = side_by_side(threads, runs, budget);
                    let what = format!("{runs} runs, budget {budget}, {threads} threads");
                    assert_eq!(got_runs, want_runs, "{what}");
                    match (&got, &want) {
                        (Ok(a), Ok(b)) => assert_eq!(a, b, "{what}"),
                        (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{what}"),
                        _ => panic!("{what}: {got:?} against {want:?}"),
                    }
                }
            }
        }
    }

    /// Run 1 waits (up to 10 s) for run 2 to start: one run after the other it never
    /// would, so the test fails unless the runs are driven side by side.
    #[test]
    fn runs_are_driven_side_by_side_on_the_pools_threads() {
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::time::{Duration, Instant};
        let second_started = AtomicBool::new(false);
        let saw_second = AtomicBool::new(false);
        let drive = |n: u32, open: Budget| -> Result<u64> {
            if n == 2 {
                second_started.store(true, Ordering::SeqCst);
            }
            if n == 1 {
                let t0 = Instant::now();
                while !second_started.load(Ordering::SeqCst)
                    && t0.elapsed() < Duration::from_secs(10)
                {
                    std::thread::yield_now();
                }
                saw_second.store(second_started.load(Ordering::SeqCst), Ordering::SeqCst);
            }
            Ok(open.now().min(1))
        };
        let taken = crate::lanes::in_pool(2, || {
            in_turn(4, 10, &CallersPool, &drive, &mut |_, _, used| Ok(used))
        });
        assert_eq!(taken.unwrap(), 4);
        assert!(
            saw_second.load(Ordering::SeqCst),
            "run 2 did not start while run 1 ran"
        );
    }

    /// Run 2 is driven beside run 1, which fills the budget: run 2 sees nothing left
    /// open while it is still driving (it waits up to 10 s for that), so it stops instead
    /// of driving on to be dropped; one run is taken.
    #[test]
    fn a_run_in_flight_sees_the_budget_close_when_the_runs_before_it_fill_it() {
        use std::sync::atomic::AtomicBool;
        use std::time::{Duration, Instant};
        let second_started = AtomicBool::new(false);
        let saw_closed = AtomicBool::new(false);
        let wait = |done: &dyn Fn() -> bool| {
            let t0 = Instant::now();
            while !done() && t0.elapsed() < Duration::from_secs(10) {
                std::thread::yield_now();
            }
            done()
        };
        let drive = |n: u32, open: Budget| -> Result<u64> {
            match n {
                1 => {
                    wait(&|| second_started.load(Ordering::SeqCst));
                    Ok(open.now())
                }
                _ => {
                    assert_eq!(open.at_start(), 3, "run {n} starts with the whole budget");
                    second_started.store(true, Ordering::SeqCst);
                    saw_closed.store(wait(&|| open.now() == 0), Ordering::SeqCst);
                    Ok(open.now().min(1))
                }
            }
        };
        let mut taken = Vec::new();
        let runs = crate::lanes::in_pool(2, || {
            in_turn(3, 3, &CallersPool, &drive, &mut |n, left, used| {
                taken.push((n, left, used));
                Ok(used)
            })
        });
        assert_eq!(runs.unwrap(), 1);
        assert_eq!(taken, [(1, 3, 3)]);
        assert!(
            saw_closed.load(Ordering::SeqCst),
            "run 2 drove on after run 1 had filled the budget"
        );
    }
}
