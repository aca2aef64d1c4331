//! One algorithm's finished run in one cell, reduced to what the statistics read, and
//! the collection of every finished one from a sweep folder.

use std::collections::BTreeMap;
use std::path::Path;

use lanekeep_imitation::experiment::{
    Algorithm, ExperimentDir, IterationResult, Results, RunResult,
};
use lanekeep_sweep::Plan;

use crate::error::Result;
use crate::experiment::{last_iteration, load_results};
use crate::stats::mean;

/// One algorithm's finished run in one cell, reduced to what the statistics read.
#[derive(Debug, Clone)]
pub(super) struct Outcome {
    pub(super) variant: usize,
    pub(super) seed: u64,
    /// The cell's iteration limit (a "never" counts as one more, in paired differences).
    pub(super) max_iterations: u32,
    /// Mean test-track completion (%) per iteration from 0, carried to the limit once
    /// the algorithm stopped with everything finished (its model no longer changes).
    pub(super) completion: Vec<f64>,
    /// First iteration with every run on every track finished.
    pub(super) first_all: Option<u32>,
    /// First iteration with every test-track run finished.
    pub(super) first_test: Option<u32>,
    /// First iteration with every training-track run finished.
    pub(super) first_train: Option<u32>,
    /// Mean training-track distance driven (m) per iteration from 0.
    pub(super) train_distance: Vec<f64>,
    /// Mean training-track completion (%) at the last iteration.
    pub(super) final_train_completion: f64,
    /// The base model's validation MSE.
    pub(super) base_validation_mse: f64,
    /// The algorithm's iterations.
    pub(super) iterations: Vec<IterationResult>,
    /// Its evaluation runs on the training tracks at the base model (iteration 0) and
    /// iteration 1: all the calibration reads of the runs.
    pub(super) early_train_runs: Vec<RunResult>,
}

impl Outcome {
    pub(super) fn censored(v: Option<u32>, max: u32) -> f64 {
        f64::from(v.unwrap_or(max + 1))
    }

    pub(super) fn final_completion(&self) -> f64 {
        self.completion.last().copied().unwrap_or(f64::NAN)
    }
}

pub(super) fn pct(progress: f64, length: f64) -> f64 {
    (100.0 * progress / length).clamp(0.0, 100.0)
}

pub(super) fn outcome(
    r: &Results,
    a: Algorithm,
    variant: usize,
    seed: u64,
    max_iterations: u32,
) -> Outcome {
    let last = last_iteration(r, a);
    let runs = |i: u32| {
        r.runs
            .iter()
            .filter(move |x| x.algorithm == a && x.iteration == i && !x.extra_track)
    };
    let all_done = |v: Vec<bool>| !v.is_empty() && v.iter().all(|&f| f);
    let first = |pick: &dyn Fn(&lanekeep_imitation::experiment::RunResult) -> bool| {
        (0..=last).find(|&i| all_done(runs(i).filter(|x| pick(x)).map(|x| x.finished).collect()))
    };
    let mean_of = |v: Vec<f64>| if v.is_empty() { f64::NAN } else { mean(&v) };
    let mut completion: Vec<f64> = (0..=last)
        .map(|i| {
            mean_of(
                runs(i)
                    .filter(|x| x.test_track)
                    .map(|x| pct(x.progress_m, x.track_length_m))
                    .collect(),
            )
        })
        .collect();
    let stopped_finished = r
        .stopped
        .iter()
        .any(|(s, why)| *s == a && why == "all_finished");
    if stopped_finished {
        let v = completion.last().copied().unwrap_or(f64::NAN);
        while completion.len() < max_iterations as usize + 1 {
            completion.push(v);
        }
    }
    let train_distance = (0..=last)
        .map(|i| {
            mean_of(
                runs(i)
                    .filter(|x| !x.test_track)
                    .map(|x| x.distance_m)
                    .collect(),
            )
        })
        .collect();
    Outcome {
        variant,
        seed,
        max_iterations,
        completion,
        first_all: first(&|_| true),
        first_test: first(&|x| x.test_track),
        first_train: first(&|x| !x.test_track),
        train_distance,
        final_train_completion: mean_of(
            runs(last)
                .filter(|x| !x.test_track)
                .map(|x| pct(x.progress_m, x.track_length_m))
                .collect(),
        ),
        base_validation_mse: r.base.as_ref().map_or(f64::NAN, |b| b.validation_mse),
        iterations: r
            .iterations
            .iter()
            .filter(|x| x.algorithm == a)
            .cloned()
            .collect(),
        early_train_runs: (0..=last.min(1))
            .flat_map(|i| runs(i).filter(|x| !x.test_track).cloned())
            .collect(),
    }
}

/// Every finished outcome of the sweep, by algorithm; and how many are missing.
pub(super) fn collect(
    dir: &Path,
    plan: &Plan,
) -> Result<(BTreeMap<Algorithm, Vec<Outcome>>, usize)> {
    let mut by_algo: BTreeMap<Algorithm, Vec<Outcome>> = BTreeMap::new();
    let mut missing = 0;
    for c in &plan.cells {
        let cdir = plan.cell_dir(dir, c.id);
        if !ExperimentDir(&cdir).results().is_file() {
            missing += plan.algorithms.len();
            continue;
        }
        let r = load_results(&cdir)?;
        let cfg = plan.cell_config(dir, c.id)?;
        for &a in &plan.algorithms {
            if r.stopped.iter().any(|(s, _)| *s == a) {
                by_algo.entry(a).or_default().push(outcome(
                    &r,
                    a,
                    c.variant,
                    c.seed,
                    cfg.iterations,
                ));
            } else {
                missing += 1;
            }
        }
    }
    Ok((by_algo, missing))
}

/// The outcomes of `variant`, by seed then algorithm.
pub(super) fn by_seed(
    all: &BTreeMap<Algorithm, Vec<Outcome>>,
    variant: usize,
) -> BTreeMap<u64, BTreeMap<Algorithm, &Outcome>> {
    let mut m: BTreeMap<u64, BTreeMap<Algorithm, &Outcome>> = BTreeMap::new();
    for (a, v) in all {
        for o in v.iter().filter(|o| o.variant == variant) {
            m.entry(o.seed).or_default().insert(*a, o);
        }
    }
    m
}
