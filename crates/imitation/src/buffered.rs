//! A collection run's samples, held in memory until it is the run's turn to be written,
//! with what the run would have given under any smaller budget.
//!
//! A run stops at the first decision after its budget is full; nothing else it does
//! depends on the budget. So a run driven with more budget than it turns out to have
//! (driven ahead of its turn, before the runs before it have said how many samples they
//! kept) is, cut to its first `b` samples and to the time of the decision after the
//! `b`-th, the run the budget `b` would have given, bit for bit. The same holds for a run
//! whose budget shrank while it drove ([`crate::budget`]): it never shrinks below `b`, so
//! the run drove at least as far.

use crate::dataset::{DatasetWriter, SampleMeta};
use crate::error::Result;

/// One run's kept samples, in order.
#[derive(Debug, Default)]
pub struct BufferedRun {
    frames: Vec<Vec<u8>>,
    metas: Vec<SampleMeta>,
    /// `ends_s[m]`: the simulated time at which the run stops with a budget of `m + 1`
    /// samples (that of the next decision after sample `m`, or the run's own end).
    ends_s: Vec<f64>,
    /// The run's simulated duration, once it has ended.
    duration_s: f64,
}

impl BufferedRun {
    /// Called at every decision, before its budget check: the decision after a kept
    /// sample is where a budget full with that sample stops the run.
    pub fn decision(&mut self, time_s: f64) {
        if self.ends_s.len() < self.metas.len() {
            self.ends_s.push(time_s);
        }
    }

    /// Keeps a sample.
    pub fn push(&mut self, frame: &[u8], meta: SampleMeta) {
        self.frames.push(frame.to_vec());
        self.metas.push(meta);
    }

    /// The run ended after `duration_s` simulated seconds.
    pub fn end(&mut self, duration_s: f64) {
        if self.ends_s.len() < self.metas.len() {
            self.ends_s.push(duration_s);
        }
        self.duration_s = duration_s;
    }

    /// Samples kept.
    pub fn len(&self) -> u64 {
        self.metas.len() as u64
    }

    /// Whether it kept none.
    pub fn is_empty(&self) -> bool {
        self.metas.is_empty()
    }

    /// The run's simulated duration.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    /// Makes this the run a budget of `budget` samples would have given (no more than the
    /// budget it was driven with): its first `budget` samples, and the time of the
    /// decision at which that budget stops it.
    pub fn cut_to(&mut self, budget: u64) {
        assert!(
            budget > 0,
            "a collection run is never driven without a budget"
        );
        let keep = usize::try_from(budget).unwrap_or(usize::MAX);
        if keep <= self.metas.len() {
            self.duration_s = self.ends_s[keep - 1];
            self.frames.truncate(keep);
            self.metas.truncate(keep);
            self.ends_s.truncate(keep);
        }
    }

    /// Writes the samples to `writer`, in order, and commits them.
    pub fn write(&self, writer: &mut DatasetWriter) -> Result<()> {
        for (frame, meta) in self.frames.iter().zip(&self.metas) {
            writer.push(frame, meta)?;
        }
        writer.commit()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Controller;

    fn meta(decision: u64) -> SampleMeta {
        SampleMeta {
            steering: 0.0,
            iteration: 1,
            track: "t".into(),
            run: 1,
            decision,
            s_m: 0.0,
            lateral_m: 0.0,
            heading_error_rad: 0.0,
            driver: Controller::Expert,
            safe: true,
            seed: 0,
        }
    }

    /// Decisions at 0.2 s; samples kept at decisions 1, 2 and 5; the run ends at 1.3 s.
    fn run() -> BufferedRun {
        let mut r = BufferedRun::default();
        for d in 0..6u64 {
            r.decision(d as f64 / 5.0);
            if [1, 2, 5].contains(&d) {
                r.push(&[d as u8], meta(d));
            }
        }
        r.end(1.3);
        r
    }

    #[test]
    fn a_smaller_budget_stops_at_the_decision_after_its_last_sample() {
        let full = run();
        assert_eq!((full.len(), full.duration_s()), (3, 1.3));
        assert_eq!(full.ends_s, [0.4, 0.6, 1.3]);
        for (budget, len, end) in [(1, 1, 0.4), (2, 2, 0.6), (3, 3, 1.3), (9, 3, 1.3)] {
            let mut r = run();
            r.cut_to(budget);
            assert_eq!((r.len(), r.duration_s()), (len, end), "budget {budget}");
            let kept: Vec<u64> = r.metas.iter().map(|m| m.decision).collect();
            assert_eq!(kept, [1, 2, 5][..len as usize], "budget {budget}");
            assert_eq!(r.frames.len(), r.metas.len());
        }
    }

    #[test]
    fn a_run_that_kept_nothing_keeps_its_own_end() {
        let mut r = BufferedRun::default();
        r.decision(0.0);
        r.end(0.8);
        r.cut_to(5);
        assert!(r.is_empty());
        assert_eq!(r.duration_s(), 0.8);
    }
}
