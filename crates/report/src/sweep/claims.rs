//! The thesis's claims, each measured per seed and decided from the interval of its
//! effect over seeds.

use std::collections::BTreeMap;

use lanekeep_imitation::experiment::{Algorithm, IterationResult};
use lanekeep_sweep::Plan;

use super::outcome::{Outcome, by_seed};
use super::text::{csv_row, md_head, md_row, num};
use crate::stats::{Verdict, mean, mean_interval, slope, verdict};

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

pub(super) fn claims_section(
    plan: &Plan,
    all: &BTreeMap<Algorithm, Vec<Outcome>>,
) -> (String, String) {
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
