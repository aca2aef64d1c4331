//! The sweep report's other sections: iterations until every run finished, figure 4.1
//! over seeds, sensitivity per swept axis, and the best variant on the training tracks.

use std::collections::BTreeMap;

use lanekeep_imitation::experiment::Algorithm;
use lanekeep_sweep::Plan;

use super::outcome::Outcome;
use super::text::{csv_row, md_head, md_row, num};
use crate::figures::Series;
use crate::stats::{Interval, mean, mean_interval, median_interval};

pub(super) fn iterations_section(
    plan: &Plan,
    all: &BTreeMap<Algorithm, Vec<Outcome>>,
) -> (String, String) {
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
pub(super) fn completion_over_seeds(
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
pub(super) fn sensitivity(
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
pub(super) fn best_section(plan: &Plan, all: &BTreeMap<Algorithm, Vec<Outcome>>) -> String {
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
