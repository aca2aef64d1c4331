//! The report of an experiment folder: `DIR/report/` with the thesis's tables, figure 4.1,
//! the cost table and plot, maps of the evaluation runs, and `summary.md` to open first.

use std::path::Path;

use lanekeep_imitation::experiment::layout::read_trajectory;
use lanekeep_imitation::experiment::{
    Algorithm, ExperimentConfig, ExperimentDir, Results, RunResult,
};
use lanekeep_track::Track;

use crate::error::{ReportError, Result};
use crate::figures::{Panel, Series, write_chart};
use crate::fsutil::write_atomic;
use crate::map::{MapOptions, MapPath, write_map};
use crate::tables::{
    Table, completion, completion_table, cost_table, distance_table, mse_table, samples_table,
    takeover_table,
};

/// What the thesis reported, for the summary's comparison.
const THESIS: [(Algorithm, &str); 4] = [
    (
        Algorithm::Naive,
        "improves at iteration 1, then collapses (8-16 m on the training tracks at iterations 2 and 4)",
    ),
    (
        Algorithm::Safedagger,
        "test track 1/3 at iteration 2, fails at 204 m at iteration 3, 3/3 at iteration 4",
    ),
    (
        Algorithm::EwcSd,
        "needs 10 iterations, then finishes the test track in 2 of 3 runs (87 %)",
    ),
    (
        Algorithm::EwcSdRehearsal,
        "3/3 on every track at iteration 2",
    ),
];

fn write_table(dir: &Path, name: &str, t: &Table) -> Result<()> {
    write_atomic(&dir.join(format!("{name}.md")), t.markdown.as_bytes())?;
    write_atomic(&dir.join(format!("{name}.csv")), t.csv.as_bytes())
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn cannot_read(path: &Path, e: std::io::Error) -> ReportError {
    ReportError::Input {
        path: path.to_path_buf(),
        reason: format!("cannot read: {e}"),
    }
}

/// Loads `DIR/results.json`.
pub fn load_results(dir: &Path) -> Result<Results> {
    let path = ExperimentDir(dir).results();
    let text = lanekeep_track::read_capped(&path, lanekeep_imitation::MAX_STATE_BYTES)
        .map_err(|e| cannot_read(&path, e))?;
    serde_json::from_str(&text).map_err(|e| ReportError::Input {
        path,
        reason: format!("not an experiment's results.json: {e}"),
    })
}

/// The last iteration `a` ran (0 when it ran none: only the base model).
pub fn last_iteration(r: &Results, a: Algorithm) -> u32 {
    r.iterations
        .iter()
        .filter(|x| x.algorithm == a)
        .map(|x| x.iteration)
        .max()
        .unwrap_or(0)
}

/// The first iteration at which `a` finished every run on every track (the training
/// tracks and the test track; extra evaluation tracks do not count).
pub fn first_all_finished(r: &Results, a: Algorithm) -> Option<u32> {
    let mut its: Vec<u32> = r
        .runs
        .iter()
        .filter(|x| x.algorithm == a)
        .map(|x| x.iteration)
        .collect();
    its.sort_unstable();
    its.dedup();
    its.into_iter().find(|&i| {
        r.runs
            .iter()
            .filter(|x| x.algorithm == a && x.iteration == i && !x.extra_track)
            .all(|x| x.finished)
    })
}

/// Figure 4.1 (completion) and the cost plot as chart panels.
pub fn figure_panels(r: &Results) -> (Panel, Vec<Panel>) {
    let fig = Panel {
        title: "Mean test-track completion per iteration".into(),
        x_label: "iteration (0: base model)".into(),
        y_label: "test track completed (%), mean of runs".into(),
        y_range: Some((0.0, 105.0)),
        legend_upper_left: true,
        series: completion(r)
            .into_iter()
            .map(|(a, pts)| Series {
                band: Vec::new(),
                label: a.label().into(),
                points: pts.into_iter().map(|(i, v)| (f64::from(i), v)).collect(),
            })
            .collect(),
    };
    let per_algo = |f: &dyn Fn(&lanekeep_imitation::experiment::IterationResult) -> f64| {
        r.algorithms
            .iter()
            .map(|&a| Series {
                band: Vec::new(),
                label: a.label().into(),
                points: r
                    .iterations
                    .iter()
                    .filter(|x| x.algorithm == a)
                    .map(|x| (f64::from(x.iteration), f(x)))
                    .collect(),
            })
            .collect::<Vec<_>>()
    };
    let cost = vec![
        Panel {
            title: "Training time per iteration (incl. Fisher)".into(),
            x_label: "iteration".into(),
            y_label: "seconds".into(),
            y_range: None,
            legend_upper_left: true,
            series: per_algo(&|x| x.timing.train_s + x.timing.fisher_s),
        },
        Panel {
            title: "Data kept for the next iteration".into(),
            x_label: "iteration".into(),
            y_label: "MiB (examples + EWC state)".into(),
            y_range: None,
            legend_upper_left: true,
            series: per_algo(&|x| (x.kept_bytes + x.ewc_bytes) as f64 / (1024.0 * 1024.0)),
        },
    ];
    (fig, cost)
}

fn read_xy(path: &Path) -> Result<Vec<(f64, f64)>> {
    Ok(read_trajectory(path)?.iter().map(|p| (p.x, p.y)).collect())
}

fn map_of(dir: &Path, track: &Track, runs: &[&RunResult], title: String, out: &Path) -> Result<()> {
    let mut paths = Vec::new();
    for r in runs {
        let csv = ExperimentDir(dir)
            .stage(r.algorithm, r.iteration)
            .trajectory(&r.track, r.run);
        let points = if csv.is_file() {
            read_xy(&csv)?
        } else {
            Vec::new()
        };
        let lane = track.right_lane_offset();
        let takeovers = r
            .takeover_s_m
            .iter()
            .map(|&s| track.offset_point(s.clamp(0.0, track.length()), lane))
            .collect();
        let k = r
            .takeovers
            .map(|k| format!(", {k} takeovers"))
            .unwrap_or_default();
        paths.push(MapPath {
            label: format!(
                "run {}: {} at {:.0} m{k}",
                r.run,
                r.end.replace('_', " "),
                r.distance_m
            ),
            points,
            failed: !r.finished,
            takeovers,
        });
    }
    write_map(
        track,
        &paths,
        &MapOptions {
            title: Some(title),
            width_px: 1200,
            ..MapOptions::default()
        },
        out,
    )
}

/// Everything `write_report` wrote, relative to the report folder.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Written {
    /// File names.
    pub files: Vec<String>,
}

/// Writes `DIR/report/` from `DIR/results.json` (and, for the maps, `DIR/config.toml` and
/// the evaluation trajectories). Maps are skipped when the tracks cannot be found.
pub fn write_report(dir: &Path) -> Result<Written> {
    let r = load_results(dir)?;
    let cfg = ExperimentConfig::load_saved(&ExperimentDir(dir).config()).ok();
    let out = ExperimentDir(dir).report();
    std::fs::create_dir_all(&out).map_err(io(&out))?;
    let mut w = Written::default();
    let mut table = |name: &str, t: &Table| -> Result<()> {
        write_table(&out, name, t)?;
        w.files.push(format!("{name}.md"));
        w.files.push(format!("{name}.csv"));
        Ok(())
    };
    for &a in &r.algorithms {
        table(&format!("distance-{}", a.as_str()), &distance_table(&r, a))?;
    }
    table("mse", &mse_table(&r))?;
    table("samples", &samples_table(&r))?;
    table("cost", &cost_table(&r))?;
    table("completion", &completion_table(&r))?;
    let takeovers = takeover_table(&r);
    if let Some(t) = &takeovers {
        table("takeovers", t)?;
    }
    let (fig, cost) = figure_panels(&r);
    for ext in ["png", "svg"] {
        write_chart(
            std::slice::from_ref(&fig),
            900,
            560,
            &out.join(format!("completion.{ext}")),
        )?;
        write_chart(&cost, 700, 480, &out.join(format!("cost.{ext}")))?;
        w.files.push(format!("completion.{ext}"));
        w.files.push(format!("cost.{ext}"));
    }

    // Maps: the base model and each algorithm's last iteration, per track.
    let mut maps = Vec::new();
    if let Some(cfg) = &cfg {
        let mdir = out.join("maps");
        std::fs::create_dir_all(&mdir).map_err(io(&mdir))?;
        let tracks: Vec<(String, Track)> = cfg
            .track_paths()
            .iter()
            .filter_map(|p| {
                Some((
                    lanekeep_imitation::experiment::config::stem(p),
                    Track::load(p).ok()?,
                ))
            })
            .collect();
        let mut want: Vec<(Option<Algorithm>, u32)> = vec![(None, 0)];
        for &a in &r.algorithms {
            if let Some(last) = r
                .iterations
                .iter()
                .filter(|x| x.algorithm == a)
                .map(|x| x.iteration)
                .max()
            {
                want.push((Some(a), last));
            }
        }
        for (a, i) in want {
            let alg = a.unwrap_or(r.algorithms[0]);
            for (stem, track) in &tracks {
                let runs: Vec<&RunResult> = r
                    .runs
                    .iter()
                    .filter(|x| x.algorithm == alg && x.iteration == i && &x.track == stem)
                    .collect();
                if runs.is_empty() {
                    continue;
                }
                let (name, who) = match a {
                    None => (format!("base-{stem}.png"), "base model".to_string()),
                    Some(a) => (
                        format!("{}-iter-{i:02}-{stem}.png", a.as_str()),
                        format!("{} iteration {i}", a.label()),
                    ),
                };
                map_of(
                    dir,
                    track,
                    &runs,
                    format!("{stem}: {who}"),
                    &mdir.join(&name),
                )?;
                maps.push((name.clone(), stem.clone(), who));
                w.files.push(format!("maps/{name}"));
            }
        }
    }

    write_atomic(
        &out.join("fidelity.md"),
        crate::fidelity::fidelity_md(&r, cfg.as_ref()).as_bytes(),
    )?;
    w.files.push("fidelity.md".into());
    let summary = summary_md(&r, cfg.as_ref(), takeovers.is_some(), &maps);
    write_atomic(&out.join("summary.md"), summary.as_bytes())?;
    w.files.push("summary.md".into());
    Ok(w)
}

/// The page to open first.
pub fn summary_md(
    r: &Results,
    cfg: Option<&ExperimentConfig>,
    takeovers: bool,
    maps: &[(String, String, String)],
) -> String {
    let mut s = format!("# Experiment `{}`: summary\n\n", r.name);
    s.push_str(&format!(
        "Seed {}; rendered on {}; config: [`../config.toml`](../config.toml); \
         all numbers from [`../results.json`](../results.json).\n\n",
        r.seed, r.adapter
    ));
    if let Some(c) = cfg {
        s.push_str(&format!(
            "Protocol: base model from {} expert frames of `{}`; up to {} iterations of {} new \
             samples; {} evaluation runs per track; {} epochs ({} when aggregating); EWC lambda \
             {} with {} Fisher examples; reservoir of {}.\n\n",
            c.base.samples,
            r.tracks.first().cloned().unwrap_or_default(),
            c.iterations,
            c.collection.budget,
            c.evaluation.runs,
            c.train.epochs,
            c.aggregate.epochs,
            c.ewc.lambda,
            c.ewc.fisher_samples,
            c.rehearsal.capacity
        ));
    }
    s.push_str("## Headline\n\n");
    s.push_str("| Algorithm | first iteration with every run finished | last iteration run | test track at the last iteration | the thesis |\n|---|---|---|---|---|\n");
    let test = r.tracks.last().cloned().unwrap_or_default();
    for &a in &r.algorithms {
        let last = last_iteration(r, a);
        let runs: Vec<&RunResult> = r
            .runs
            .iter()
            .filter(|x| x.algorithm == a && x.iteration == last && x.track == test)
            .collect();
        let fin = runs.iter().filter(|x| x.finished).count();
        let thesis = THESIS
            .iter()
            .find(|(t, _)| *t == a)
            .map_or("not in the thesis", |(_, t)| t);
        s.push_str(&format!(
            "| {} | {} | {last} | {fin}/{} finished | {thesis} |\n",
            a.label(),
            first_all_finished(r, a).map_or("none".into(), |i| i.to_string()),
            runs.len()
        ));
    }
    s.push('\n');
    s.push_str(&completion_table(r).markdown);
    s.push_str("\n![Mean test-track completion per iteration](completion.png)\n\n");
    s.push_str("## Tables\n\n");
    s.push_str("- Against the thesis, algorithm by algorithm: [fidelity.md](fidelity.md)\n");
    for &a in &r.algorithms {
        s.push_str(&format!(
            "- {}: distance driven per run: [distance-{n}.md](distance-{n}.md) ([CSV](distance-{n}.csv))\n",
            a.label(),
            n = a.as_str()
        ));
    }
    s.push_str("- Mean squared error, validation / previous data (table 4.5): [mse.md](mse.md) ([CSV](mse.csv))\n");
    s.push_str("- Samples collected per iteration (table 4.6): [samples.md](samples.md) ([CSV](samples.csv))\n");
    s.push_str("- Cost: time and data kept per iteration: [cost.md](cost.md) ([CSV](cost.csv)), [cost.png](cost.png)\n");
    if takeovers {
        s.push_str("- Expert takeovers needed per track: [takeovers.md](takeovers.md) ([CSV](takeovers.csv))\n");
    }
    s.push_str("\n## Cost\n\n![Training time and data kept per iteration](cost.png)\n\n");
    if !maps.is_empty() {
        s.push_str("## Maps of the evaluation runs\n\nA red cross marks where a run failed; diamonds where the expert took over in the supervised run.\n\n");
        for (name, stem, who) in maps {
            s.push_str(&format!("- [{stem}, {who}](maps/{name})\n"));
        }
    }
    s
}
