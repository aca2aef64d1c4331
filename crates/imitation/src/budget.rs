//! A collection run's sample budget as the run sees it while it drives: all that was open
//! when it started, and less as the runs before it are taken (see [`crate::turns`]).
//!
//! A run stops at the first decision at which it has kept what is open then. What is open
//! only shrinks, and never below what the run's turn will leave it (the runs taken before
//! it are runs before it, and the runs before it that are not taken yet can only use
//! more), so the run is driven at least as far as the budget of its turn would drive it,
//! and cut to that budget it is that run, bit for bit ([`crate::BufferedRun::cut_to`]).
//! Once the budget is full (or a run before it failed), nothing is open: a run ahead of
//! its turn stops at its next decision instead of driving on to be thrown away.

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// The samples a collection run may still keep.
#[derive(Debug, Clone)]
pub struct Budget {
    /// Open when the run started.
    at_start: u64,
    /// Open now, over all the runs of the collection (`None`: the run is alone).
    open: Option<Arc<AtomicU64>>,
}

impl Budget {
    /// A budget of `samples` that does not change while the run drives (a run alone, or
    /// in its turn).
    pub fn fixed(samples: u64) -> Self {
        Self {
            at_start: samples,
            open: None,
        }
    }

    /// `at_start` now, then at most what `open` says (which only ever shrinks).
    pub(crate) fn shared(at_start: u64, open: &Arc<AtomicU64>) -> Self {
        Self {
            at_start,
            open: Some(Arc::clone(open)),
        }
    }

    /// What was open when the run started.
    pub fn at_start(&self) -> u64 {
        self.at_start
    }

    /// What is open now: never more than at the start; 0 once nothing is wanted of the
    /// run any more.
    pub fn now(&self) -> u64 {
        // Relaxed: a stale value is a larger one, which only lets the run drive on a
        // decision or two longer than it had to.
        self.open.as_ref().map_or(self.at_start, |o| {
            o.load(Ordering::Relaxed).min(self.at_start)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shared_budget_shrinks_with_what_is_open_and_never_grows_past_its_start() {
        let open = Arc::new(AtomicU64::new(10));
        let b = Budget::shared(7, &open);
        assert_eq!((b.at_start(), b.now()), (7, 7));
        open.store(4, Ordering::Relaxed);
        assert_eq!((b.at_start(), b.now()), (7, 4));
        open.store(0, Ordering::Relaxed);
        assert_eq!(b.now(), 0);
        let f = Budget::fixed(5);
        assert_eq!((f.at_start(), f.now()), (5, 5));
    }
}
