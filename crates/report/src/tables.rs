//! The thesis's tables from an experiment's `results.json`, as Markdown and CSV text.
//!
//! - [`distance_table`]: tables 4.1-4.4, one per algorithm: rows iteration x run, per track
//!   the distance driven and whether it finished.
//! - [`mse_table`]: table 4.5, validation MSE / the previous data's MSE.
//! - [`samples_table`]: table 4.6, samples collected per iteration, with the mean.
//! - [`cost_table`]: what the thesis argued but never measured: training and Fisher time,
//!   and the data each algorithm must keep, per iteration.
//! - [`takeover_table`]: expert takeovers needed to get through each track.
//! - [`completion`]: figure 4.1's numbers, mean test-track completion per iteration.
//!
//! Iterations an algorithm never ran (it stopped early, or the results are partial) are
//! `N/A`, as in the thesis.

use std::collections::BTreeSet;

use lanekeep_imitation::experiment::{Algorithm, IterationResult, Results, RunResult};

/// A table as Markdown and as CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// GitHub-flavoured Markdown, with a title line.
    pub markdown: String,
    /// Comma-separated values with one header row.
    pub csv: String,
}

fn md_row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

fn md_table(title: &str, header: &[String], rows: &[Vec<String>]) -> String {
    let mut s = format!("{title}\n\n");
    s.push_str(&md_row(header));
    s.push_str(&md_row(&vec!["---".to_string(); header.len()]));
    for r in rows {
        s.push_str(&md_row(r));
    }
    s
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn csv_table(header: &[String], rows: &[Vec<String>]) -> String {
    let line = |r: &[String]| r.iter().map(|c| csv_field(c)).collect::<Vec<_>>().join(",") + "\n";
    let mut s = line(header);
    for r in rows {
        s.push_str(&line(r));
    }
    s
}

/// Iterations present for `a` in the runs (0 is the base model), ascending.
fn run_iterations(r: &Results, a: Algorithm) -> Vec<u32> {
    r.runs
        .iter()
        .filter(|x| x.algorithm == a)
        .map(|x| x.iteration)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect()
}

fn runs_of(r: &Results, a: Algorithm, it: u32) -> impl Iterator<Item = &RunResult> {
    r.runs
        .iter()
        .filter(move |x| x.algorithm == a && x.iteration == it)
}

fn yes_no(b: bool) -> String {
    if b { "yes" } else { "no" }.into()
}

/// Every track with its own columns: training tracks, the test track, then the extra
/// evaluation tracks (marked "extra:" in Markdown headers).
fn all_tracks(r: &Results) -> impl Iterator<Item = &String> {
    r.tracks.iter().chain(&r.extra_tracks)
}

fn column(r: &Results, t: &str) -> String {
    if r.extra_tracks.iter().any(|e| e == t) {
        format!("extra: {t}")
    } else {
        t.to_string()
    }
}

/// Tables 4.1-4.4: `a`'s distance driven and finished, per iteration, run and track
/// (extra evaluation tracks in their own columns after the test track).
pub fn distance_table(r: &Results, a: Algorithm) -> Table {
    let mut header = vec!["Iteration".to_string(), "Run".to_string()];
    let mut csv_header = vec!["iteration".to_string(), "run".to_string()];
    for t in all_tracks(r) {
        let t = &column(r, t);
        let c = t.replace("extra: ", "extra_");
        header.push(format!("{t} distance (m)"));
        header.push(format!("{t} finished"));
        csv_header.push(format!("{c}_distance_m"));
        csv_header.push(format!("{c}_finished"));
    }
    let mut rows = Vec::new();
    let mut csv_rows = Vec::new();
    for it in run_iterations(r, a) {
        let runs: BTreeSet<u32> = runs_of(r, a, it).map(|x| x.run).collect();
        for run in runs {
            let label = if it == 0 {
                "0 (base)".to_string()
            } else {
                it.to_string()
            };
            let mut row = vec![label, run.to_string()];
            let mut crow = vec![it.to_string(), run.to_string()];
            for t in all_tracks(r) {
                match runs_of(r, a, it).find(|x| x.run == run && &x.track == t) {
                    Some(x) => {
                        row.push(format!("{:.1}", x.distance_m));
                        row.push(yes_no(x.finished));
                        crow.push(format!("{:.1}", x.distance_m));
                        crow.push(yes_no(x.finished));
                    }
                    None => {
                        row.extend(["N/A".to_string(), "N/A".to_string()]);
                        crow.extend([String::new(), String::new()]);
                    }
                }
            }
            rows.push(row);
            csv_rows.push(crow);
        }
    }
    Table {
        markdown: md_table(
            &format!("## {}: distance driven per run", a.label()),
            &header,
            &rows,
        ),
        csv: csv_table(&csv_header, &csv_rows),
    }
}

fn iteration_of(r: &Results, a: Algorithm, i: u32) -> Option<&IterationResult> {
    r.iterations
        .iter()
        .find(|x| x.algorithm == a && x.iteration == i)
}

fn max_iteration(r: &Results) -> u32 {
    r.iterations.iter().map(|x| x.iteration).max().unwrap_or(0)
}

/// A per-iteration table with one column per algorithm, cells from `cell` (`N/A` where
/// an algorithm has no such iteration), plus optional extra rows.
fn per_iteration(
    r: &Results,
    title: &str,
    cell: impl Fn(&IterationResult) -> String,
    extra: Vec<Vec<String>>,
) -> Table {
    let mut header = vec!["Iteration".to_string()];
    header.extend(r.algorithms.iter().map(|a| a.label().to_string()));
    let mut csv_header = vec!["iteration".to_string()];
    csv_header.extend(r.algorithms.iter().map(|a| a.as_str().to_string()));
    let mut rows = Vec::new();
    for i in 1..=max_iteration(r) {
        let mut row = vec![i.to_string()];
        for &a in &r.algorithms {
            row.push(iteration_of(r, a, i).map_or_else(|| "N/A".into(), &cell));
        }
        rows.push(row);
    }
    rows.extend(extra);
    let csv_rows: Vec<Vec<String>> = rows
        .iter()
        .map(|row| {
            row.iter()
                .map(|c| if c == "N/A" { String::new() } else { c.clone() })
                .collect()
        })
        .collect();
    Table {
        markdown: md_table(title, &header, &rows),
        csv: csv_table(&csv_header, &csv_rows),
    }
}

/// Table 4.5: validation MSE after training / MSE on the previous iteration's data.
pub fn mse_table(r: &Results) -> Table {
    let mut t = per_iteration(
        r,
        "## Mean squared error per iteration (validation / previous data)",
        |x| format!("{:.5} / {:.5}", x.validation_mse, x.previous_data_mse),
        Vec::new(),
    );
    // The CSV splits the pair into two columns per algorithm.
    let mut header = vec!["iteration".to_string()];
    for a in &r.algorithms {
        header.push(format!("{}_validation_mse", a.as_str()));
        header.push(format!("{}_previous_data_mse", a.as_str()));
        header.push(format!("{}_current_data_mse", a.as_str()));
    }
    let rows: Vec<Vec<String>> = (1..=max_iteration(r))
        .map(|i| {
            let mut row = vec![i.to_string()];
            for &a in &r.algorithms {
                match iteration_of(r, a, i) {
                    Some(x) => row.extend([
                        format!("{:.6}", x.validation_mse),
                        format!("{:.6}", x.previous_data_mse),
                        format!("{:.6}", x.current_data_mse),
                    ]),
                    None => row.extend([String::new(), String::new(), String::new()]),
                }
            }
            row
        })
        .collect();
    t.csv = csv_table(&header, &rows);
    t
}

/// Table 4.6: samples collected per iteration, with each algorithm's mean.
pub fn samples_table(r: &Results) -> Table {
    let mut mean = vec!["Mean".to_string()];
    for &a in &r.algorithms {
        let v: Vec<u64> = r
            .iterations
            .iter()
            .filter(|x| x.algorithm == a)
            .map(|x| x.samples)
            .collect();
        mean.push(if v.is_empty() {
            "N/A".into()
        } else {
            format!("{:.1}", v.iter().sum::<u64>() as f64 / v.len() as f64)
        });
    }
    per_iteration(
        r,
        "## Samples collected per iteration",
        |x| x.samples.to_string(),
        vec![mean],
    )
}

fn mib(bytes: u64) -> String {
    format!("{:.1}", bytes as f64 / (1024.0 * 1024.0))
}

/// The cost of each iteration: training and Fisher seconds, examples trained on, and
/// the data kept for later iterations (examples, MiB, EWC MiB).
pub fn cost_table(r: &Results) -> Table {
    let header: Vec<String> = [
        "Algorithm",
        "Iteration",
        "Train examples",
        "Epochs",
        "Train (s)",
        "Fisher (s)",
        "Collect (s)",
        "Evaluate (s)",
        "Kept examples",
        "Kept data (MiB)",
        "EWC state (MiB)",
    ]
    .map(String::from)
    .to_vec();
    let csv_header: Vec<String> = [
        "algorithm",
        "iteration",
        "train_examples",
        "epochs",
        "train_s",
        "fisher_s",
        "collect_s",
        "eval_s",
        "kept_examples",
        "kept_bytes",
        "ewc_bytes",
        "collect_shared",
    ]
    .map(String::from)
    .to_vec();
    let mut rows = Vec::new();
    let mut csv_rows = Vec::new();
    for &a in &r.algorithms {
        for x in r.iterations.iter().filter(|x| x.algorithm == a) {
            let t = &x.timing;
            rows.push(vec![
                a.label().to_string(),
                x.iteration.to_string(),
                x.train_examples.to_string(),
                x.epochs.to_string(),
                format!("{:.1}", t.train_s),
                format!("{:.2}", t.fisher_s),
                format!(
                    "{:.1}{}",
                    t.collect_s,
                    if t.collect_shared { " (shared)" } else { "" }
                ),
                format!("{:.1}", t.eval_s),
                x.kept_examples.to_string(),
                mib(x.kept_bytes),
                mib(x.ewc_bytes),
            ]);
            csv_rows.push(vec![
                a.as_str().to_string(),
                x.iteration.to_string(),
                x.train_examples.to_string(),
                x.epochs.to_string(),
                format!("{:.3}", t.train_s),
                format!("{:.3}", t.fisher_s),
                format!("{:.3}", t.collect_s),
                format!("{:.3}", t.eval_s),
                x.kept_examples.to_string(),
                x.kept_bytes.to_string(),
                x.ewc_bytes.to_string(),
                t.collect_shared.to_string(),
            ]);
        }
    }
    let mut markdown = md_table(
        "## Cost per iteration: time, and the data kept for the next iterations",
        &header,
        &rows,
    );
    if r.iterations.iter().any(|x| x.timing.collect_shared) {
        markdown.push_str(
            "\nCollect (s) \"(shared)\": iteration 1's data, the same for every SafeDAgger-style \
             algorithm, collected once; each quotes that one collection's time.\n",
        );
    }
    Table {
        markdown,
        csv: csv_table(&csv_header, &csv_rows),
    }
}

/// Expert takeovers needed to get through each track (the metric the thesis proposed),
/// per algorithm and iteration: the runs' counts separated by `/`. `None` when the
/// experiment did not count them.
pub fn takeover_table(r: &Results) -> Option<Table> {
    if r.runs.iter().all(|x| x.takeovers.is_none()) {
        return None;
    }
    let mut header = vec!["Algorithm".to_string(), "Iteration".to_string()];
    header.extend(all_tracks(r).map(|t| column(r, t)));
    let mut csv_header = vec!["algorithm".into(), "iteration".into(), "run".into()];
    csv_header.extend(
        all_tracks(r).map(|t| format!("{}_takeovers", column(r, t).replace("extra: ", "extra_"))),
    );
    let mut rows = Vec::new();
    let mut csv_rows = Vec::new();
    for &a in &r.algorithms {
        for it in run_iterations(r, a) {
            let mut row = vec![a.label().to_string(), it.to_string()];
            for t in all_tracks(r) {
                let v: Vec<String> = runs_of(r, a, it)
                    .filter(|x| &x.track == t)
                    .map(|x| x.takeovers.map_or("N/A".into(), |k| k.to_string()))
                    .collect();
                row.push(v.join(" / "));
            }
            rows.push(row);
            let runs: BTreeSet<u32> = runs_of(r, a, it).map(|x| x.run).collect();
            for run in runs {
                let mut c = vec![a.as_str().to_string(), it.to_string(), run.to_string()];
                for t in all_tracks(r) {
                    c.push(
                        runs_of(r, a, it)
                            .find(|x| x.run == run && &x.track == t)
                            .and_then(|x| x.takeovers)
                            .map_or(String::new(), |k| k.to_string()),
                    );
                }
                csv_rows.push(c);
            }
        }
    }
    Some(Table {
        markdown: md_table(
            "## Expert takeovers needed to get through each track (per run)",
            &header,
            &rows,
        ),
        csv: csv_table(&csv_header, &csv_rows),
    })
}

/// Figure 4.1's numbers: for each algorithm, (iteration, mean test-track completion in
/// percent over its runs), iteration 0 being the base model. Completion is route
/// progress over the track's length.
pub fn completion(r: &Results) -> Vec<(Algorithm, Vec<(u32, f64)>)> {
    let test = r.tracks.last().cloned().unwrap_or_default();
    r.algorithms
        .iter()
        .map(|&a| {
            let pts = run_iterations(r, a)
                .into_iter()
                .filter_map(|it| {
                    let v: Vec<f64> = runs_of(r, a, it)
                        .filter(|x| x.track == test)
                        .map(|x| (100.0 * x.progress_m / x.track_length_m).clamp(0.0, 100.0))
                        .collect();
                    (!v.is_empty()).then(|| (it, v.iter().sum::<f64>() / v.len() as f64))
                })
                .collect();
            (a, pts)
        })
        .collect()
}

/// Figure 4.1's numbers as a table.
pub fn completion_table(r: &Results) -> Table {
    let c = completion(r);
    let last = c
        .iter()
        .flat_map(|(_, p)| p.iter().map(|q| q.0))
        .max()
        .unwrap_or(0);
    let mut header = vec!["Iteration".to_string()];
    header.extend(r.algorithms.iter().map(|a| a.label().to_string()));
    let mut csv_header = vec!["iteration".to_string()];
    csv_header.extend(r.algorithms.iter().map(|a| a.as_str().to_string()));
    let mut rows = Vec::new();
    let mut csv_rows = Vec::new();
    for i in 0..=last {
        let mut row = vec![i.to_string()];
        let mut crow = vec![i.to_string()];
        for (_, pts) in &c {
            match pts.iter().find(|p| p.0 == i) {
                Some(p) => {
                    row.push(format!("{:.0} %", p.1));
                    crow.push(format!("{:.2}", p.1));
                }
                None => {
                    row.push("N/A".into());
                    crow.push(String::new());
                }
            }
        }
        rows.push(row);
        csv_rows.push(crow);
    }
    Table {
        markdown: md_table(
            "## Mean test-track completion per iteration (figure 4.1)",
            &header,
            &rows,
        ),
        csv: csv_table(&csv_header, &csv_rows),
    }
}
