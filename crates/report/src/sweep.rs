//! The report of a sweep: `DIR/report/` from whatever cells have finished.
//!
//! - `summary.md`: what finished and what is missing, the thesis's claims with verdicts,
//!   the iterations each algorithm needs, figure 4.1 over seeds, the best variants;
//! - `claims.{md,csv}`, `iterations.{md,csv}`, `completion.{md,csv}` and
//!   `completion-vNN.{png,svg}` (one figure per variant), `sensitivity-<field>.{md,csv,png,svg}`
//!   per swept axis, `cells.csv` (one row per cell and algorithm).
//!
//! An algorithm's run in a cell counts once it has stopped (every run finished, or its
//! iteration limit); an unfinished one is left out and counted as missing. Intervals are
//! 95 % percentile-bootstrap intervals over seeds ([`crate::stats`]); comparisons between
//! two algorithms pair the cells of one seed.

use std::collections::BTreeMap;
use std::path::Path;

use lanekeep_imitation::experiment::{Algorithm, ExperimentDir, IterationResult, Results};
use lanekeep_sweep::Plan;

use crate::error::Result;
use crate::experiment::{last_iteration, load_results};
use crate::figures::{Panel, Series, write_chart};
use crate::fsutil::write_atomic;
use crate::stats::{Interval, Verdict, mean, mean_interval, median_interval, slope, verdict};

/// What [`write_sweep_report`] wrote.
#[derive(Debug, Clone, Default)]
pub struct SweepWritten {
    /// Files under `DIR/report/`.
    pub files: Vec<String>,
    /// (cell, algorithm) runs that have finished and are in the report.
    pub finished: usize,
    /// (cell, algorithm) runs the plan has.
    pub expected: usize,
}

/// One algorithm's finished run in one cell, reduced to what the statistics read.
#[derive(Debug, Clone)]
struct Outcome {
    variant: usize,
    seed: u64,
    /// The cell's iteration limit (a "never" counts as one more, in paired differences).
    max_iterations: u32,
    /// Mean test-track completion (%) per iteration from 0, carried to the limit once
    /// the algorithm stopped with everything finished (its model no longer changes).
    completion: Vec<f64>,
    /// First iteration with every run on every track finished.
    first_all: Option<u32>,
    /// First iteration with every test-track run finished.
    first_test: Option<u32>,
    /// First iteration with every training-track run finished.
    first_train: Option<u32>,
    /// Mean training-track distance driven (m) per iteration from 0.
    train_distance: Vec<f64>,
    /// Mean training-track completion (%) at the last iteration.
    final_train_completion: f64,
    /// The base model's validation MSE.
    base_validation_mse: f64,
    /// The algorithm's iterations.
    iterations: Vec<IterationResult>,
}

impl Outcome {
    fn censored(v: Option<u32>, max: u32) -> f64 {
        f64::from(v.unwrap_or(max + 1))
    }

    fn final_completion(&self) -> f64 {
        self.completion.last().copied().unwrap_or(f64::NAN)
    }
}

fn pct(progress: f64, length: f64) -> f64 {
    (100.0 * progress / length).clamp(0.0, 100.0)
}

fn outcome(r: &Results, a: Algorithm, variant: usize, seed: u64, max_iterations: u32) -> Outcome {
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
    }
}

/// Every finished outcome of the sweep, by algorithm; and how many are missing.
fn collect(dir: &Path, plan: &Plan) -> Result<(BTreeMap<Algorithm, Vec<Outcome>>, usize)> {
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

fn md_row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

fn md_head(cells: &[&str]) -> String {
    format!(
        "| {} |\n|{}\n",
        cells.join(" | "),
        cells.iter().map(|_| "---|").collect::<String>()
    )
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn csv_row(cells: &[String]) -> String {
    let mut s = cells
        .iter()
        .map(|c| csv_field(c))
        .collect::<Vec<_>>()
        .join(",");
    s.push('\n');
    s
}

fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else if v.is_infinite() {
        "never".into()
    } else {
        String::new()
    }
}

/// A claim about two algorithms (or one), answered per variant.
struct Claim {
    number: &'static str,
    text: &'static str,
    /// What the effect measures (positive: as the thesis says).
    effect: &'static str,
    /// Per-seed effects, given each algorithm's outcomes by seed; `None` where a seed
    /// cannot answer (a run that did not get that far).
    measure: fn(&BTreeMap<Algorithm, &Outcome>) -> Option<f64>,
    needs: &'static [Algorithm],
    digits: usize,
}

fn it_all(o: &Outcome) -> f64 {
    Outcome::censored(o.first_all, o.max_iterations)
}

fn it_test(o: &Outcome) -> f64 {
    Outcome::censored(o.first_test, o.max_iterations)
}

/// (iteration, value) of `f` over iterations >= 1.
fn per_iteration(o: &Outcome, f: fn(&IterationResult) -> f64) -> Vec<(f64, f64)> {
    o.iterations
        .iter()
        .map(|x| (f64::from(x.iteration), f(x)))
        .collect()
}

fn claims() -> Vec<Claim> {
    use Algorithm::*;
    vec![
        Claim {
            number: "1",
            text: "EWC-SD with rehearsal finishes every track in fewer iterations than SafeDAGGER",
            effect: "iterations to every run finished, SafeDAGGER minus EWC-SD + rehearsal (never: the limit + 1)",
            measure: |m| Some(it_all(m[&Safedagger]) - it_all(m[&EwcSdRehearsal])),
            needs: &[Safedagger, EwcSdRehearsal],
            digits: 2,
        },
        Claim {
            number: "2",
            text: "EWC-SD eventually finishes the test track, slower than SafeDAGGER",
            effect: "iterations to every test run finished, EWC-SD minus SafeDAGGER (never: the limit + 1)",
            measure: |m| Some(it_test(m[&EwcSd]) - it_test(m[&Safedagger])),
            needs: &[EwcSd, Safedagger],
            digits: 2,
        },
        Claim {
            number: "3a",
            text: "Naive fine-tuning forgets: its training-track distance falls after iteration 1",
            effect: "naive's mean training-track distance (m) at iterations 0-1 (the better) minus its mean over iterations 2 and later",
            measure: |m| {
                let o = m[&Naive];
                let early = o
                    .train_distance
                    .iter()
                    .take(2)
                    .copied()
                    .fold(f64::NAN, f64::max);
                let later: Vec<f64> = o.train_distance.iter().skip(2).copied().collect();
                (!later.is_empty()).then(|| early - mean(&later))
            },
            needs: &[Naive],
            digits: 1,
        },
        Claim {
            number: "3b",
            text: "Naive fine-tuning forgets: its error on the previous data rises after iteration 1",
            effect: "naive's previous-data MSE minus the previous model's validation MSE on that data, mean over iterations 2 and later",
            measure: |m| {
                let o = m[&Naive];
                let rises: Vec<f64> = o
                    .iterations
                    .iter()
                    .filter(|x| x.iteration >= 2)
                    .map(|x| {
                        let before = o
                            .iterations
                            .iter()
                            .find(|p| p.iteration + 1 == x.iteration)
                            .map_or(o.base_validation_mse, |p| p.validation_mse);
                        x.previous_data_mse - before
                    })
                    .collect();
                (!rises.is_empty()).then(|| mean(&rises))
            },
            needs: &[Naive],
            digits: 5,
        },
        Claim {
            number: "4a",
            text: "EWC-SD's training time per iteration stays flat while SafeDAGGER's grows",
            effect: "slope of training seconds per iteration, SafeDAGGER minus EWC-SD",
            measure: |m| {
                let f = |x: &IterationResult| x.timing.train_s + x.timing.fisher_s;
                Some(
                    slope(&per_iteration(m[&Safedagger], f))?
                        - slope(&per_iteration(m[&EwcSd], f))?,
                )
            },
            needs: &[Safedagger, EwcSd],
            digits: 2,
        },
        Claim {
            number: "4b",
            text: "EWC-SD's data kept per iteration stays flat while SafeDAGGER's grows",
            effect: "slope of examples kept per iteration, SafeDAGGER minus EWC-SD",
            measure: |m| {
                let f = |x: &IterationResult| x.kept_examples as f64;
                Some(
                    slope(&per_iteration(m[&Safedagger], f))?
                        - slope(&per_iteration(m[&EwcSd], f))?,
                )
            },
            needs: &[Safedagger, EwcSd],
            digits: 1,
        },
    ]
}

/// The outcomes of `variant`, by seed then algorithm.
fn by_seed(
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

fn claims_section(plan: &Plan, all: &BTreeMap<Algorithm, Vec<Outcome>>) -> (String, String) {
    let mut md = String::from(
        "## The thesis's claims\n\nEach effect is positive where the thesis is right. Paired by seed: a seed counts when \
         both algorithms' runs of that cell have finished and it can answer (a run that stopped before iteration 2 \
         cannot show forgetting after iteration 1; a slope needs two iterations). Verdicts: *supported* when the \
         effect's 95 % interval lies above zero, *contradicted* when none of it does (an effect of zero in every \
         seed included), *not resolved* otherwise or with fewer than two seeds. Claim 2 is also contradicted when EWC-SD never finishes the test track in five or more \
         seeds (if it did in half of all seeds, that would happen less than 5 % of the time).\n\n",
    );
    let mut csv = csv_row(
        &[
            "variant", "claim", "estimate", "lo", "hi", "seeds", "verdict",
        ]
        .map(String::from),
    );
    for (v, var) in plan.variants.iter().enumerate() {
        let seeds = by_seed(all, v);
        if plan.variants.len() > 1 {
            md.push_str(&format!("### Variant `{}`\n\n", var.label));
        }
        md.push_str(&md_head(&[
            "Claim",
            "lanekeep's answer",
            "Effect",
            "Estimate [95 % interval]",
            "Seeds",
            "Verdict",
        ]));
        for c in claims() {
            if !c.needs.iter().all(|a| plan.algorithms.contains(a)) {
                md.push_str(&md_row(&[
                    format!("({}) {}", c.number, c.text),
                    format!(
                        "not measured: the sweep does not run {}",
                        c.needs
                            .iter()
                            .map(|a| a.label())
                            .collect::<Vec<_>>()
                            .join(" and ")
                    ),
                    c.effect.into(),
                    String::new(),
                    "0".into(),
                    Verdict::NotResolved.as_str().into(),
                ]));
                continue;
            }
            let effects: Vec<f64> = seeds
                .values()
                .filter(|m| c.needs.iter().all(|a| m.contains_key(a)))
                .filter_map(|m| (c.measure)(m))
                .filter(|e| e.is_finite())
                .collect();
            let iv = mean_interval(&effects);
            let mut verdict = verdict(iv.as_ref());
            let mut answer = match (iv, verdict) {
                (None, _) => "no seed can answer yet".to_string(),
                (Some(i), Verdict::Supported) => {
                    format!("yes, by {:.*} on average", c.digits, i.estimate)
                }
                (Some(i), Verdict::Contradicted) if i.lo == 0.0 && i.hi == 0.0 => {
                    "no: no difference in any seed".to_string()
                }
                (Some(i), Verdict::Contradicted) => format!(
                    "no: the opposite, by {:.*} on average",
                    c.digits, -i.estimate
                ),
                (Some(i), Verdict::NotResolved) => format!(
                    "unclear: {:.*} on average, the interval spans zero or one seed",
                    c.digits, i.estimate
                ),
            };
            if c.number == "2" {
                let ewc: Vec<&Outcome> = seeds
                    .values()
                    .filter_map(|m| m.get(&Algorithm::EwcSd).copied())
                    .collect();
                let finished = ewc.iter().filter(|o| o.first_test.is_some()).count();
                answer.push_str(&format!(
                    "; EWC-SD finished the test track in {finished} of {} seeds",
                    ewc.len()
                ));
                if ewc.len() >= 5 && finished == 0 {
                    verdict = Verdict::Contradicted;
                } else if verdict == Verdict::Supported && 2 * finished < ewc.len() {
                    verdict = Verdict::NotResolved;
                }
            }
            let est = iv.map_or(String::new(), |i| i.show(c.digits));
            md.push_str(&md_row(&[
                format!("({}) {}", c.number, c.text),
                answer,
                c.effect.into(),
                est,
                effects.len().to_string(),
                verdict.as_str().into(),
            ]));
            csv.push_str(&csv_row(&[
                var.label.clone(),
                c.number.into(),
                iv.map_or(String::new(), |i| num(i.estimate)),
                iv.map_or(String::new(), |i| num(i.lo)),
                iv.map_or(String::new(), |i| num(i.hi)),
                effects.len().to_string(),
                verdict.as_str().into(),
            ]));
        }
        md.push('\n');
    }
    (md, csv)
}

fn iterations_section(plan: &Plan, all: &BTreeMap<Algorithm, Vec<Outcome>>) -> (String, String) {
    let mut md = String::from(
        "## Iterations until every run finished\n\nPer variant and algorithm over seeds: the median first iteration \
         at which every run on every track finished (0: the base model already did), its 95 % interval, and how many \
         seeds never got there within the iteration limit; then the same on the training tracks alone.\n\n",
    );
    md.push_str(&md_head(&[
        "Variant",
        "Algorithm",
        "Seeds",
        "Every track: median [95 %]",
        "Never",
        "Training tracks: median [95 %]",
        "Never",
    ]));
    let mut csv = csv_row(
        &[
            "variant",
            "algorithm",
            "seeds",
            "median_all",
            "lo_all",
            "hi_all",
            "never_all",
            "median_train",
            "lo_train",
            "hi_train",
            "never_train",
        ]
        .map(String::from),
    );
    for (v, var) in plan.variants.iter().enumerate() {
        for &a in &plan.algorithms {
            let os: Vec<&Outcome> = all
                .get(&a)
                .map(|v2| v2.iter().filter(|o| o.variant == v).collect())
                .unwrap_or_default();
            if os.is_empty() {
                continue;
            }
            let f = |pick: fn(&Outcome) -> Option<u32>| {
                let vals: Vec<f64> = os
                    .iter()
                    .map(|o| pick(o).map_or(f64::INFINITY, f64::from))
                    .collect();
                (
                    median_interval(&vals),
                    os.iter().filter(|o| pick(o).is_none()).count(),
                )
            };
            let (ia, na) = f(|o| o.first_all);
            let (it, nt) = f(|o| o.first_train);
            let show = |i: Option<Interval>| i.map_or(String::new(), |i| i.show(1));
            md.push_str(&md_row(&[
                format!("`{}`", var.label),
                a.label().into(),
                os.len().to_string(),
                show(ia),
                na.to_string(),
                show(it),
                nt.to_string(),
            ]));
            let parts = |i: Option<Interval>| {
                i.map_or([String::new(), String::new(), String::new()], |i| {
                    [num(i.estimate), num(i.lo), num(i.hi)]
                })
            };
            let mut row = vec![var.label.clone(), a.as_str().into(), os.len().to_string()];
            row.extend(parts(ia));
            row.push(na.to_string());
            row.extend(parts(it));
            row.push(nt.to_string());
            csv.push_str(&csv_row(&row));
        }
    }
    md.push('\n');
    (md, csv)
}

/// Figure 4.1 over seeds for one variant: per algorithm, (iteration, interval) points.
fn completion_over_seeds(
    all: &BTreeMap<Algorithm, Vec<Outcome>>,
    algorithms: &[Algorithm],
    variant: usize,
) -> Vec<(Algorithm, Vec<(u32, Interval)>)> {
    algorithms
        .iter()
        .map(|&a| {
            let os: Vec<&Outcome> = all
                .get(&a)
                .map(|v| v.iter().filter(|o| o.variant == variant).collect())
                .unwrap_or_default();
            let last = os.iter().map(|o| o.completion.len()).max().unwrap_or(0);
            let pts = (0..last)
                .filter_map(|i| {
                    let vals: Vec<f64> = os
                        .iter()
                        .filter_map(|o| o.completion.get(i).copied())
                        .filter(|v| v.is_finite())
                        .collect();
                    mean_interval(&vals).map(|iv| (i as u32, iv))
                })
                .collect();
            (a, pts)
        })
        .collect()
}

/// Sensitivity of one axis: rows per (value, algorithm) over every cell with that value.
fn sensitivity(
    plan: &Plan,
    all: &BTreeMap<Algorithm, Vec<Outcome>>,
    axis: usize,
) -> (String, String, Vec<Series>) {
    let field = &plan.axes[axis].field;
    let mut md = format!(
        "## Sensitivity to `{field}`\n\nOver every cell with that value (other axes pooled): mean test-track completion of \
         the final model with its 95 % interval over cells, and the median iterations until every run finished. \
         Read it to see how the setting moves the outcome, not to pick the setting: the best variant is chosen on \
         the training tracks only (see the summary).\n\n"
    );
    md.push_str(&md_head(&[
        field.as_str(),
        "Algorithm",
        "Cells",
        "Final test completion % [95 %]",
        "Iterations to finish: median [95 %]",
        "Never",
    ]));
    let mut csv = csv_row(&[
        field.clone(),
        "algorithm".into(),
        "cells".into(),
        "completion".into(),
        "lo".into(),
        "hi".into(),
        "median_iterations".into(),
        "never".into(),
    ]);
    let mut series: Vec<Series> = Vec::new();
    for &a in &plan.algorithms {
        let mut s = Series {
            label: a.label().into(),
            points: Vec::new(),
            band: Vec::new(),
        };
        for (k, value) in plan.axes[axis].values.iter().enumerate() {
            let vs: Vec<usize> = plan
                .variants
                .iter()
                .enumerate()
                .filter(|(_, var)| var.overrides.iter().any(|(f, x)| f == field && x == value))
                .map(|(i, _)| i)
                .collect();
            let os: Vec<&Outcome> = all
                .get(&a)
                .map(|v| v.iter().filter(|o| vs.contains(&o.variant)).collect())
                .unwrap_or_default();
            if os.is_empty() {
                continue;
            }
            let comp: Vec<f64> = os
                .iter()
                .map(|o| o.final_completion())
                .filter(|v| v.is_finite())
                .collect();
            let ic = mean_interval(&comp);
            let its: Vec<f64> = os
                .iter()
                .map(|o| o.first_all.map_or(f64::INFINITY, f64::from))
                .collect();
            let ii = median_interval(&its);
            let never = os.iter().filter(|o| o.first_all.is_none()).count();
            let shown = match value {
                serde_json::Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            md.push_str(&md_row(&[
                format!("`{shown}`"),
                a.label().into(),
                os.len().to_string(),
                ic.map_or(String::new(), |i| i.show(0)),
                ii.map_or(String::new(), |i| i.show(1)),
                never.to_string(),
            ]));
            csv.push_str(&csv_row(&[
                shown,
                a.as_str().into(),
                os.len().to_string(),
                ic.map_or(String::new(), |i| num(i.estimate)),
                ic.map_or(String::new(), |i| num(i.lo)),
                ic.map_or(String::new(), |i| num(i.hi)),
                ii.map_or(String::new(), |i| num(i.estimate)),
                never.to_string(),
            ]));
            if let Some(i) = ic {
                s.points.push((k as f64, i.estimate));
                s.band.push((k as f64, i.lo, i.hi));
            }
        }
        series.push(s);
    }
    md.push('\n');
    (md, csv, series)
}

/// The best variant per algorithm, chosen on the training tracks alone: fewest median
/// iterations until every training-track run finished, then the highest mean
/// training-track completion of the final model.
fn best_section(plan: &Plan, all: &BTreeMap<Algorithm, Vec<Outcome>>) -> String {
    if plan.variants.len() < 2 {
        return String::new();
    }
    let mut md = String::from(
        "## Best variant per algorithm (training tracks only)\n\nChosen on the training tracks alone, never on the \
         test track: the fewest median iterations until every training-track run finished (never counts as the \
         limit + 1), then the highest mean training-track completion of the final model.\n\n",
    );
    md.push_str(&md_head(&[
        "Algorithm",
        "Best variant",
        "Median iterations (training tracks)",
        "Training completion %",
        "Seeds",
    ]));
    for &a in &plan.algorithms {
        let mut best: Option<(usize, f64, f64, usize)> = None;
        for v in 0..plan.variants.len() {
            let os: Vec<&Outcome> = all
                .get(&a)
                .map(|x| x.iter().filter(|o| o.variant == v).collect())
                .unwrap_or_default();
            if os.is_empty() {
                continue;
            }
            let its: Vec<f64> = os
                .iter()
                .map(|o| Outcome::censored(o.first_train, o.max_iterations))
                .collect();
            let m = crate::stats::median(&its);
            let comp: Vec<f64> = os
                .iter()
                .map(|o| o.final_train_completion)
                .filter(|c| c.is_finite())
                .collect();
            let c = if comp.is_empty() {
                f64::NAN
            } else {
                mean(&comp)
            };
            let better = match best {
                None => true,
                Some((_, bm, bc, _)) => m < bm || (m == bm && c > bc),
            };
            if better {
                best = Some((v, m, c, os.len()));
            }
        }
        if let Some((v, m, c, n)) = best {
            md.push_str(&md_row(&[
                a.label().into(),
                format!("`{}`", plan.variants[v].label),
                format!("{m:.1}"),
                format!("{c:.0}"),
                n.to_string(),
            ]));
        }
    }
    md.push('\n');
    md
}

/// Writes `DIR/report/` for the sweep in `dir` from the cells finished so far.
pub fn write_sweep_report(dir: &Path) -> Result<SweepWritten> {
    let plan = Plan::load(dir)?;
    let (all, missing) = collect(dir, &plan)?;
    let out = dir.join("report");
    std::fs::create_dir_all(&out).map_err(|source| crate::error::ReportError::Io {
        path: out.clone(),
        source,
    })?;
    let mut w = SweepWritten {
        expected: plan.cells.len() * plan.algorithms.len(),
        ..SweepWritten::default()
    };
    w.finished = w.expected - missing;
    let put = |name: String, bytes: &[u8], w: &mut SweepWritten| -> Result<()> {
        write_atomic(&out.join(&name), bytes)?;
        w.files.push(name);
        Ok(())
    };

    let (claims_md, claims_csv) = claims_section(&plan, &all);
    put("claims.md".into(), claims_md.as_bytes(), &mut w)?;
    put("claims.csv".into(), claims_csv.as_bytes(), &mut w)?;
    let (it_md, it_csv) = iterations_section(&plan, &all);
    put("iterations.md".into(), it_md.as_bytes(), &mut w)?;
    put("iterations.csv".into(), it_csv.as_bytes(), &mut w)?;

    let mut comp_md = String::from(
        "## Mean test-track completion per iteration over seeds (figure 4.1)\n\nMean over seeds of each seed's mean \
         test-track completion, with its 95 % interval and the number of seeds behind each point. An algorithm that \
         stopped because every run finished keeps its last value up to the iteration limit (its model no longer \
         changes).\n\n",
    );
    let mut comp_csv = csv_row(
        &[
            "variant",
            "algorithm",
            "iteration",
            "mean",
            "lo",
            "hi",
            "seeds",
        ]
        .map(String::from),
    );
    let mut figures = Vec::new();
    for (v, var) in plan.variants.iter().enumerate() {
        let c = completion_over_seeds(&all, &plan.algorithms, v);
        let last = c
            .iter()
            .flat_map(|(_, p)| p.iter().map(|q| q.0))
            .max()
            .unwrap_or(0);
        if plan.variants.len() > 1 {
            comp_md.push_str(&format!("### Variant `{}`\n\n", var.label));
        }
        let mut head = vec!["Iteration".to_string()];
        head.extend(plan.algorithms.iter().map(|a| a.label().to_string()));
        comp_md.push_str(&md_head(
            &head.iter().map(String::as_str).collect::<Vec<_>>(),
        ));
        for i in 0..=last {
            let mut row = vec![i.to_string()];
            for (a, pts) in &c {
                match pts.iter().find(|p| p.0 == i) {
                    Some((_, iv)) => {
                        row.push(format!("{} (n={})", iv.show(0), iv.n));
                        comp_csv.push_str(&csv_row(&[
                            var.label.clone(),
                            a.as_str().into(),
                            i.to_string(),
                            num(iv.estimate),
                            num(iv.lo),
                            num(iv.hi),
                            iv.n.to_string(),
                        ]));
                    }
                    None => row.push("N/A".into()),
                }
            }
            comp_md.push_str(&md_row(&row));
        }
        comp_md.push('\n');
        let panel = Panel {
            title: {
                let ns: Vec<usize> = c
                    .iter()
                    .flat_map(|(_, p)| p.iter().map(|q| q.1.n))
                    .collect();
                let (lo, hi) = (
                    ns.iter().copied().min().unwrap_or(0),
                    ns.iter().copied().max().unwrap_or(0),
                );
                let seeds = if lo == hi {
                    format!("{hi} seeds")
                } else {
                    format!("{lo}-{hi} seeds")
                };
                if plan.variants.len() > 1 {
                    format!(
                        "Test-track completion, {}: mean, 95 % interval, {seeds}",
                        var.label
                    )
                } else {
                    format!("Mean test-track completion, 95 % interval over {seeds}")
                }
            },
            x_label: "iteration (0: base model)".into(),
            y_label: "test track completed (%), mean over seeds".into(),
            y_range: Some((0.0, 105.0)),
            legend_upper_left: true,
            series: c
                .iter()
                .map(|(a, pts)| Series {
                    label: a.label().into(),
                    points: pts
                        .iter()
                        .map(|(i, iv)| (f64::from(*i), iv.estimate))
                        .collect(),
                    band: pts
                        .iter()
                        .map(|(i, iv)| (f64::from(*i), iv.lo, iv.hi))
                        .collect(),
                })
                .collect(),
        };
        for ext in ["png", "svg"] {
            let name = format!("completion-v{v:02}.{ext}");
            write_chart(std::slice::from_ref(&panel), 900, 520, &out.join(&name))?;
            w.files.push(name.clone());
            if ext == "png" {
                figures.push((var.label.clone(), name));
            }
        }
    }
    put("completion.md".into(), comp_md.as_bytes(), &mut w)?;
    put("completion.csv".into(), comp_csv.as_bytes(), &mut w)?;

    let mut sens_md = String::new();
    for (k, axis) in plan.axes.iter().enumerate() {
        let (md, csv, series) = sensitivity(&plan, &all, k);
        let stem = format!(
            "sensitivity-{}",
            axis.field.replace(
                |c: char| !c.is_ascii_alphanumeric() && c != '.' && c != '_',
                "_"
            )
        );
        put(format!("{stem}.md"), md.as_bytes(), &mut w)?;
        put(format!("{stem}.csv"), csv.as_bytes(), &mut w)?;
        let panel = Panel {
            title: format!("Final test completion against {}", axis.field),
            x_label: format!(
                "{} ({})",
                axis.field,
                axis.values
                    .iter()
                    .enumerate()
                    .map(|(i, v)| format!(
                        "{i}: {}",
                        match v {
                            serde_json::Value::String(s) => s.clone(),
                            other => other.to_string(),
                        }
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            y_label: "test track completed (%), mean over cells".into(),
            y_range: Some((0.0, 105.0)),
            legend_upper_left: true,
            series,
        };
        for ext in ["png", "svg"] {
            let name = format!("{stem}.{ext}");
            write_chart(std::slice::from_ref(&panel), 900, 520, &out.join(&name))?;
            w.files.push(name);
        }
        sens_md.push_str(&md);
        sens_md.push_str(&format!("![{}]({stem}.png)\n\n", axis.field));
    }

    let mut cells = csv_row(
        &[
            "cell",
            "variant",
            "seed",
            "algorithm",
            "finished",
            "first_all",
            "first_test",
            "first_train",
            "final_test_completion",
        ]
        .map(String::from),
    );
    for c in &plan.cells {
        for &a in &plan.algorithms {
            let o = all.get(&a).and_then(|v| {
                v.iter()
                    .find(|o| o.variant == c.variant && o.seed == c.seed)
            });
            let opt = |x: Option<u32>| x.map_or("never".to_string(), |i| i.to_string());
            cells.push_str(&csv_row(&[
                c.dir.clone(),
                plan.variants[c.variant].label.clone(),
                c.seed.to_string(),
                a.as_str().into(),
                o.is_some().to_string(),
                o.map_or(String::new(), |o| opt(o.first_all)),
                o.map_or(String::new(), |o| opt(o.first_test)),
                o.map_or(String::new(), |o| opt(o.first_train)),
                o.map_or(String::new(), |o| num(o.final_completion())),
            ]));
        }
    }
    put("cells.csv".into(), cells.as_bytes(), &mut w)?;

    let mut s = format!(
        "# Sweep `{}`\n\n{} variant(s) x {} seed(s) ({}) = {} cells; algorithms: {}.\n\n",
        plan.name,
        plan.variants.len(),
        plan.seeds.len(),
        plan.seeds
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        plan.cells.len(),
        plan.algorithms
            .iter()
            .map(|a| a.label())
            .collect::<Vec<_>>()
            .join(", "),
    );
    if missing == 0 {
        s.push_str(&format!(
            "All {} cell-algorithm runs have finished.\n\n",
            w.expected
        ));
    } else {
        s.push_str(&format!(
            "**Partial:** {} of {} cell-algorithm runs have finished; {missing} are missing and left out of every \
             number below (`lanekeep sweep status` says which).\n\n",
            w.finished, w.expected
        ));
    }
    s.push_str(&claims_md);
    s.push_str(&it_md);
    s.push_str(&comp_md);
    for (label, name) in &figures {
        s.push_str(&format!(
            "![Test-track completion over seeds, {label}]({name})\n\n"
        ));
    }
    s.push_str(&sens_md);
    s.push_str(&best_section(&plan, &all));
    s.push_str("Per cell: `cells.csv`; each cell is an experiment folder with its own report (`lanekeep report CELL`).\n");
    put("summary.md".into(), s.as_bytes(), &mut w)?;
    Ok(w)
}
