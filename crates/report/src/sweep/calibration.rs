//! The calibration table: per variant, the four targets the task is calibrated against,
//! read from the training side alone (the base model's training-track runs, iteration 1's
//! training-track runs and its validation MSE) and never from the test track or a later
//! iteration, with the thesis's own figures beside them.
//!
//! - T1: the base model drives `base_distance_m` (200-800 m) on each training track
//!   (section 4.2): the median over seeds of each track's mean distance;
//! - T2: iteration 1's validation MSE within 1.5x of table 4.5's, per algorithm, median
//!   over seeds;
//! - T3: after iteration 1, tables 4.1-4.4's training-track pattern in most seeds:
//!   SafeDAGGER finishes both training tracks in every run; naive, EWC-SD and rehearsal
//!   fail a training track in most runs;
//! - T4: run-to-run spread: the share of (model, training track) run sets whose distances
//!   agree within 5 % of their largest, against the thesis's iteration-1 share; most agree
//!   and some do not.

use std::collections::BTreeMap;

use lanekeep_imitation::experiment::{Algorithm, RunResult};
use lanekeep_sweep::Plan;

use super::outcome::{Outcome, by_seed};
use super::text::{csv_row, md_head, md_row, num};
use crate::stats::median;
use crate::thesis::Thesis;

/// Largest ratio of iteration 1's MSE to the thesis's, either way, that T2 accepts.
const MSE_FACTOR: f64 = 1.5;
/// Run sets whose distances differ by at most this share of their largest agree (T4).
const AGREE: f64 = 0.05;

/// Whether the distances of one run set agree within [`AGREE`].
fn agree(distances: &[f64]) -> bool {
    let hi = distances.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let lo = distances.iter().copied().fold(f64::INFINITY, f64::min);
    hi - lo <= AGREE * hi
}

/// The thesis's share of agreeing run sets on the training tracks at iteration 1, over
/// its four algorithms.
fn thesis_agreement(thesis: &Thesis) -> f64 {
    let mut sets = Vec::new();
    for a in &thesis.algorithm {
        for track in 0..2 {
            let d: Vec<f64> = a
                .runs
                .iter()
                .filter(|r| r.iteration == 1)
                .map(|r| r.distance_m[track])
                .collect();
            if !d.is_empty() {
                sets.push(agree(&d));
            }
        }
    }
    share(&sets)
}

fn share(v: &[bool]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().filter(|&&b| b).count() as f64 / v.len() as f64
    }
}

/// Training-track runs of `o` at `iteration`, by track (in name order).
fn by_track(o: &Outcome, iteration: u32) -> BTreeMap<&str, Vec<&RunResult>> {
    let mut m: BTreeMap<&str, Vec<&RunResult>> = BTreeMap::new();
    for r in o
        .early_train_runs
        .iter()
        .filter(|r| r.iteration == iteration)
    {
        m.entry(r.track.as_str()).or_default().push(r);
    }
    m
}

/// Whether iteration 1 of `o` shows the thesis's pattern for its algorithm: SafeDAGGER
/// (and DAgger, which aggregates as it does) finishes every training-track run; the others
/// fail a training track in most runs. `None` without iteration-1 runs.
fn thesis_pattern(a: Algorithm, o: &Outcome) -> Option<bool> {
    let tracks = by_track(o, 1);
    if tracks.is_empty() {
        return None;
    }
    if a.aggregates() {
        return Some(tracks.values().flatten().all(|r| r.finished));
    }
    let runs: Vec<u32> = {
        let mut v: Vec<u32> = tracks.values().flatten().map(|r| r.run).collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    let failing = runs
        .iter()
        .filter(|&&k| tracks.values().flatten().any(|r| r.run == k && !r.finished))
        .count();
    Some(2 * failing > runs.len())
}

/// `calibration.md` and `calibration.csv`.
pub(super) fn calibration_section(
    plan: &Plan,
    all: &BTreeMap<Algorithm, Vec<Outcome>>,
) -> (String, String) {
    let thesis = Thesis::reference();
    let [lo_m, hi_m] = thesis.base_distance_m;
    let thesis_share = thesis_agreement(&thesis);
    let mut md = format!(
        "## Calibration: the training side at iteration 1\n\n\
         Read from the base model's and iteration 1's training-track runs and iteration 1's \
         validation MSE only; the test track and later iterations are the prediction and are \
         not shown. Medians over the seeds that have finished.\n\n\
         - **T1** the base model's distance on each training track, median over seeds of \
         each track's mean (thesis: {lo_m:.0}-{hi_m:.0} m);\n\
         - **T2** iteration 1's validation MSE against table 4.5 (holds within \
         {MSE_FACTOR}x);\n\
         - **T3** seeds showing tables 4.1-4.4's iteration-1 pattern: SafeDAGGER (and \
         DAgger) finish every training-track run, the others fail a training track in most \
         runs (holds in most seeds);\n\
         - **T4** share of run sets (one model, one training track) whose distances agree \
         within {:.0} % (thesis, iteration 1: {:.0} %; holds when most agree and not all).\n\n",
        100.0 * AGREE,
        100.0 * thesis_share
    );
    let mut csv =
        csv_row(&["variant", "target", "subject", "value", "thesis", "holds"].map(String::from));
    let yes = |b: bool| if b { "yes" } else { "no" }.to_string();
    let mut summary = md_head(&["Variant", "Seeds", "T1", "T2", "T3", "T4", "All"]);
    let mut details = String::new();
    for (v, var) in plan.variants.iter().enumerate() {
        let seeds = by_seed(all, v);
        if seeds.is_empty() {
            summary.push_str(&md_row(&[
                format!("`{}`", var.label),
                "0".into(),
                "N/A".into(),
                "N/A".into(),
                "N/A".into(),
                "N/A".into(),
                "N/A".into(),
            ]));
            continue;
        }
        details.push_str(&format!(
            "### Variant `{}` ({} seeds)\n\n",
            var.label,
            seeds.len()
        ));
        let mut row = |target: &str, subject: &str, value: f64, reference: String, ok: bool| {
            csv.push_str(&csv_row(&[
                var.label.clone(),
                target.into(),
                subject.into(),
                num(value),
                reference,
                yes(ok),
            ]));
        };

        // T1: every seed's base model is the same in each of its algorithms: read one.
        let mut base: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
        for per_algo in seeds.values() {
            if let Some(o) = per_algo.values().next() {
                for (track, runs) in by_track(o, 0) {
                    let d: Vec<f64> = runs.iter().map(|r| r.distance_m).collect();
                    base.entry(track)
                        .or_default()
                        .push(d.iter().sum::<f64>() / d.len() as f64);
                }
            }
        }
        let mut t1 = !base.is_empty();
        let mut t1_text = Vec::new();
        details.push_str(&md_head(&[
            "T1: base model",
            "median (m)",
            "seeds' range (m)",
        ]));
        for (track, d) in &base {
            let m = median(d);
            let ok = (lo_m..=hi_m).contains(&m);
            t1 &= ok;
            let (lo, hi) = (
                d.iter().copied().fold(f64::INFINITY, f64::min),
                d.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            );
            details.push_str(&md_row(&[
                (*track).into(),
                format!("{m:.0}"),
                format!("{lo:.0}-{hi:.0}"),
            ]));
            t1_text.push(format!("{m:.0}"));
            row("T1", track, m, format!("{lo_m}-{hi_m}"), ok);
        }
        details.push('\n');

        // T2 and T3 per algorithm.
        let (mut t2, mut t3) = (true, true);
        let (mut t2_text, mut t3_text) = (Vec::new(), Vec::new());
        details.push_str(&md_head(&[
            "Algorithm",
            "T2: iteration-1 MSE, median",
            "thesis",
            "ratio",
            "T3: seeds with the pattern",
        ]));
        for &a in &plan.algorithms {
            let mse: Vec<f64> = seeds
                .values()
                .filter_map(|m| m.get(&a))
                .filter_map(|o| o.iterations.iter().find(|it| it.iteration == 1))
                .map(|it| it.validation_mse)
                .collect();
            let reference = thesis
                .get(a)
                .and_then(|t| t.mse.first())
                .and_then(|m| m.first())
                .copied();
            let m = if mse.is_empty() {
                f64::NAN
            } else {
                median(&mse)
            };
            let ratio = reference.map_or(f64::NAN, |r| m / r);
            let mse_ok = ratio.is_finite() && (1.0 / MSE_FACTOR..=MSE_FACTOR).contains(&ratio);
            if reference.is_some() {
                t2 &= mse_ok;
                t2_text.push(if ratio.is_finite() {
                    format!("{ratio:.2}x")
                } else {
                    "N/A".into()
                });
                row(
                    "T2",
                    a.as_str(),
                    m,
                    reference.map_or(String::new(), num),
                    mse_ok,
                );
            }
            let pattern: Vec<bool> = seeds
                .values()
                .filter_map(|m| m.get(&a))
                .filter_map(|o| thesis_pattern(a, o))
                .collect();
            let held = pattern.iter().filter(|&&b| b).count();
            let pattern_ok = 2 * held > pattern.len();
            if thesis.get(a).is_some() {
                t3 &= pattern_ok;
                t3_text.push(format!("{held}/{}", pattern.len()));
                row(
                    "T3",
                    a.as_str(),
                    held as f64,
                    "most seeds".into(),
                    pattern_ok,
                );
            }
            details.push_str(&md_row(&[
                a.label().into(),
                format!("{m:.4}"),
                reference.map_or("N/A".into(), |r| format!("{r:.4}")),
                if ratio.is_finite() {
                    format!("{ratio:.2}x")
                } else {
                    "N/A".into()
                },
                format!("{held}/{}", pattern.len()),
            ]));
        }
        details.push('\n');

        // T4: the base model's run sets once per seed, iteration 1's per algorithm.
        let mut sets = Vec::new();
        for per_algo in seeds.values() {
            for (k, o) in per_algo.values().enumerate() {
                let iterations: &[u32] = if k == 0 { &[0, 1] } else { &[1] };
                for &i in iterations {
                    for runs in by_track(o, i).values() {
                        let d: Vec<f64> = runs.iter().map(|r| r.distance_m).collect();
                        if d.len() > 1 {
                            sets.push(agree(&d));
                        }
                    }
                }
            }
        }
        let agreeing = share(&sets);
        let t4 = (0.5..1.0).contains(&agreeing);
        row("T4", "run sets", agreeing, num(thesis_share), t4);
        details.push_str(&format!(
            "T4: {} of {} run sets agree within {:.0} % ({:.0} %; the thesis {:.0} %).\n\n",
            sets.iter().filter(|&&b| b).count(),
            sets.len(),
            100.0 * AGREE,
            100.0 * agreeing,
            100.0 * thesis_share
        ));
        let mark = |ok: bool, text: String| format!("{} ({text})", yes(ok));
        summary.push_str(&md_row(&[
            format!("`{}`", var.label),
            seeds.len().to_string(),
            mark(t1, format!("{} m", t1_text.join(" / "))),
            mark(t2, t2_text.join(" / ")),
            mark(t3, t3_text.join(" / ")),
            mark(t4, format!("{:.0} %", 100.0 * agreeing)),
            yes(t1 && t2 && t3 && t4),
        ]));
    }
    md.push_str(&format!(
        "T1 lists the training tracks, T2 and T3 the algorithms, in the order of the \
         tables below ({}).\n\n",
        plan.algorithms
            .iter()
            .map(|a| a.label())
            .collect::<Vec<_>>()
            .join(", ")
    ));
    md.push_str(&summary);
    md.push('\n');
    md.push_str(&details);
    (md, csv)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_sets_agree_within_five_per_cent_of_their_largest() {
        assert!(agree(&[1927.0, 1926.0, 1929.1]));
        assert!(!agree(&[849.8, 384.3, 834.0]));
        assert!(agree(&[100.0, 95.0]));
        assert!(!agree(&[100.0, 94.0]));
    }

    /// The thesis's iteration-1 training-track run sets: naive's track 2 (849.8 / 384.3 /
    /// 834.0) and others disagree, most agree.
    #[test]
    fn the_thesis_agreement_share_is_read_from_its_tables() {
        let s = thesis_agreement(&Thesis::reference());
        assert!(s > 0.5 && s < 1.0, "{s}");
    }
}
