//! The report of a sweep: `DIR/report/` from whatever cells have finished.
//!
//! - `summary.md`: what finished and what is missing, the thesis's claims with verdicts,
//!   the iterations each algorithm needs, figure 4.1 over seeds, the best variants;
//! - `calibration.{md,csv}`: the training side at iteration 1 against the thesis's (all a
//!   sweep with `report = "training"` shows, so that a calibration never sees the test
//!   track or a later iteration);
//! - `claims.{md,csv}`, `iterations.{md,csv}`, `completion.{md,csv}` and
//!   `completion-vNN.{png,svg}` (one figure per variant), `sensitivity-<field>.{md,csv,png,svg}`
//!   per swept axis, `cells.csv` (one row per cell and algorithm).
//!
//! An algorithm's run in a cell counts once it has stopped (every run finished, or its
//! iteration limit); an unfinished one is left out and counted as missing. Intervals are
//! 95 % percentile-bootstrap intervals over seeds ([`crate::stats`]); comparisons between
//! two algorithms pair the cells of one seed.

mod calibration;
mod claims;
mod outcome;
mod sections;
mod text;

use std::path::Path;

use lanekeep_sweep::Plan;

use crate::error::Result;
use crate::figures::{Panel, Series, write_chart};
use crate::fsutil::write_atomic;
use calibration::calibration_section;
use claims::claims_section;
use outcome::collect;
use sections::{best_section, completion_over_seeds, iterations_section, sensitivity};
use text::{csv_row, md_head, md_row, num};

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

    let (cal_md, cal_csv) = calibration_section(&plan, &all);
    put("calibration.md".into(), cal_md.as_bytes(), &mut w)?;
    put("calibration.csv".into(), cal_csv.as_bytes(), &mut w)?;
    let head = summary_head(&plan, &w, missing);
    if plan.report == lanekeep_sweep::ReportScope::Training {
        let s = format!(
            "{head}This sweep reports the training side only (`report = \"training\"`): the test track and the iterations after the first are not shown.\n\n{cal_md}"
        );
        put("summary.md".into(), s.as_bytes(), &mut w)?;
        return Ok(w);
    }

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

    let mut s = head;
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
    s.push_str("The training side at iteration 1 against the thesis's (calibration targets T1-T4): `calibration.md`.\n\n");
    s.push_str("Per cell: `cells.csv`; each cell is an experiment folder with its own report (`lanekeep report CELL`).\n");
    put("summary.md".into(), s.as_bytes(), &mut w)?;
    Ok(w)
}

/// The summary's opening: what the sweep is and how much of it has finished.
fn summary_head(plan: &Plan, w: &SweepWritten, missing: usize) -> String {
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
    s
}
