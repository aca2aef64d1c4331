//! `lanekeep experiment`: the thesis's study end to end, with progress bars.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result, bail};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use lanekeep_imitation::experiment::{
    Algorithm, ExperimentConfig, Mode, Progress, Results, RunOptions, Stage, run_experiment,
};

use crate::output::print_out;

/// Arguments of `lanekeep experiment` (its help text is on the subcommand in main.rs).
#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    /// A shipped preset: quick (minutes), paper (the thesis's protocol and four
    /// algorithms), paper-plus (the same with DAgger and online EWC), extrapolation (the
    /// paper protocol on tracks/extrapolation/), tiny (seconds, on the fixture tracks;
    /// what the tests run).
    #[arg(long, conflicts_with_all = ["config", "resume"])]
    preset: Option<String>,
    /// An experiment config file (TOML; see assets/experiments/paper.toml). Track paths
    /// are relative to the file.
    #[arg(long, conflicts_with = "resume")]
    config: Option<PathBuf>,
    /// Output folder; must be empty or missing (default: runs/<preset>-N, the first free N).
    #[arg(long, short, conflicts_with = "resume")]
    out: Option<PathBuf>,
    /// Continue the experiment in this folder from its last completed iteration.
    #[arg(long, value_name = "DIR")]
    resume: Option<PathBuf>,
    /// Override the config's maximum iterations.
    #[arg(long, conflicts_with = "resume")]
    iterations: Option<u32>,
    /// Override the config's algorithms (comma-separated: naive, safedagger, ewc_sd,
    /// ewc_sd_rehearsal, dagger, ewc_sd_online).
    #[arg(long, value_delimiter = ',', conflicts_with = "resume")]
    algorithms: Vec<String>,
    /// The clean variant: the task before the human-like expert and the steering lag
    /// (the bare pure-pursuit expert, instant wheels), to rerun earlier figures.
    #[arg(long, conflicts_with = "resume")]
    clean: bool,
    /// Worker threads (0: one per core). Results do not depend on it.
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Stop after this many iterations per algorithm, as if killed (to try --resume); 0
    /// stops after the base model and iteration 1's shared collection.
    #[arg(long, hide = true)]
    stop_after: Option<u32>,
}

/// The folder holding assets/ and tracks/: the source tree this binary was built from,
/// or the working directory.
pub fn repo_root() -> PathBuf {
    let built = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    if built.join("assets/experiments").is_dir() {
        built
    } else {
        PathBuf::from(".")
    }
}

fn fresh_dir(name: &str) -> PathBuf {
    (1..)
        .map(|n| PathBuf::from(format!("runs/{name}-{n}")))
        .find(|p| !p.exists())
        .expect("a free folder name")
}

fn parse_algorithm(s: &str) -> Result<Algorithm> {
    Algorithm::ALL
        .into_iter()
        .find(|a| a.as_str() == s.trim())
        .with_context(|| {
            format!(
                "unknown algorithm {s:?} (have: {})",
                Algorithm::ALL.map(|a| a.as_str()).join(", ")
            )
        })
}

pub fn run(args: &ExperimentArgs) -> Result<()> {
    if args.jobs > 0 {
        rayon::ThreadPoolBuilder::new()
            .num_threads(args.jobs)
            .build_global()
            .context("cannot start worker threads")?;
    }
    // Where the config came from, named by every error of the run.
    let (cfg, dir, mode, source) = if let Some(dir) = &args.resume {
        let path = lanekeep_imitation::experiment::ExperimentDir(dir).config();
        let cfg = ExperimentConfig::load_saved(&path)
            .with_context(|| format!("cannot resume {}", dir.display()))?;
        let source = path.display().to_string();
        (cfg, dir.clone(), Mode::Resume, source)
    } else {
        let (mut cfg, source) = match (&args.config, &args.preset) {
            (Some(path), _) => (ExperimentConfig::load(path)?, path.display().to_string()),
            (None, preset) => {
                let name = preset.as_deref().unwrap_or("quick");
                let source = format!("preset {name}");
                (ExperimentConfig::preset(name, &repo_root())?, source)
            }
        };
        if args.clean {
            cfg = cfg.clean();
        }
        if let Some(n) = args.iterations {
            cfg.iterations = n;
        }
        if !args.algorithms.is_empty() {
            cfg.algorithms = args
                .algorithms
                .iter()
                .map(|s| parse_algorithm(s))
                .collect::<Result<_>>()?;
        }
        if let Err(e) = cfg.validate() {
            bail!("invalid experiment ({source}): {e}");
        }
        let dir = args.out.clone().unwrap_or_else(|| fresh_dir(&cfg.name));
        if let Some(config) = &args.config {
            lanekeep_imitation::check_apart(&dir, &[config], "experiment folder")?;
        }
        (cfg, dir, Mode::Fresh, source)
    };
    eprintln!(
        "experiment {:?} (seed {}) into {}: {} algorithms x up to {} iterations, {} runs per track",
        cfg.name,
        cfg.seed,
        dir.display(),
        cfg.algorithms.len(),
        cfg.iterations,
        cfg.evaluation.runs
    );
    let bars = Bars::new(&cfg);
    let progress = |p: &Progress| bars.update(p);
    let opts = RunOptions {
        progress: &progress,
        stop_after: args.stop_after,
        part: lanekeep_imitation::experiment::Part::All,
    };
    let t0 = std::time::Instant::now();
    let results = run_experiment(&dir, &cfg, mode, &opts)
        .with_context(|| format!("experiment in {} (config {source})", dir.display()))?;
    bars.finish();
    let written = lanekeep_report::write_report(&dir)
        .with_context(|| format!("report of {}", dir.display()))?;
    print_out(&summary(&results, &dir, t0.elapsed().as_secs_f64()))?;
    print_out(&format!(
        "Report: {}/report/summary.md ({} files)\n",
        dir.display(),
        written.files.len()
    ))?;
    Ok(())
}

/// Arguments of `lanekeep report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// The experiment folder (holds results.json).
    dir: PathBuf,
}

pub fn report(args: &ReportArgs) -> Result<()> {
    let written = lanekeep_report::write_report(&args.dir)
        .with_context(|| format!("report of {}", args.dir.display()))?;
    let summary = args.dir.join("report/summary.md");
    let text = std::fs::read_to_string(&summary)
        .with_context(|| format!("cannot read {}", summary.display()))?;
    print_out(&format!(
        "{text}\nwrote {} files into {}/report/\n",
        written.files.len(),
        args.dir.display()
    ))
}

/// One progress bar for the base model and one per algorithm (iterations done of the
/// maximum, with the current stage as the message).
struct Bars {
    multi: MultiProgress,
    base: ProgressBar,
    algos: HashMap<Algorithm, ProgressBar>,
    last: Mutex<HashMap<Option<Algorithm>, (u32, Stage)>>,
}

impl Bars {
    fn new(cfg: &ExperimentConfig) -> Self {
        let multi = MultiProgress::new();
        let style = ProgressStyle::with_template(
            "{prefix:>20} [{bar:24}] {pos}/{len} {elapsed:>5} ~{eta:>4} left  {msg}",
        )
        .expect("valid template")
        .progress_chars("=> ");
        let base = multi.add(ProgressBar::new(1).with_style(style.clone()));
        base.set_prefix("base model");
        let algos = cfg
            .algorithms
            .iter()
            .map(|&a| {
                let b = multi
                    .add(ProgressBar::new(u64::from(cfg.iterations)).with_style(style.clone()));
                b.set_prefix(a.label());
                b.set_message("waiting for the base model");
                (a, b)
            })
            .collect();
        Self {
            multi,
            base,
            algos,
            last: Mutex::new(HashMap::new()),
        }
    }

    fn bar(&self, a: Option<Algorithm>) -> &ProgressBar {
        a.and_then(|a| self.algos.get(&a)).unwrap_or(&self.base)
    }

    fn update(&self, p: &Progress) {
        match p {
            Progress::Stage {
                algorithm,
                iteration,
                stage,
                done,
                total,
            } => {
                let pct = if *total > 0 { 100 * done / total } else { 0 };
                let msg = if *iteration == 0 {
                    format!("{} {pct}%", stage.as_str())
                } else {
                    format!("iteration {iteration}: {} {pct}%", stage.as_str())
                };
                // Throttle: only when the stage or the percentage changes.
                let mut last = self.last.lock().expect("bars lock");
                let key = (*iteration, *stage);
                if last.get(algorithm) != Some(&key) || done == total || pct % 5 == 0 {
                    last.insert(*algorithm, key);
                    self.bar(*algorithm).set_message(msg);
                }
            }
            Progress::Done {
                algorithm,
                iteration,
                summary,
                stopped,
            } => {
                let bar = self.bar(*algorithm);
                if algorithm.is_none() {
                    bar.set_position(1);
                    bar.finish_with_message(format!("done: {summary}"));
                    for b in self.algos.values() {
                        b.set_message("starting");
                        b.reset_eta();
                    }
                    return;
                }
                bar.set_position(u64::from(*iteration));
                if *stopped {
                    bar.set_length(u64::from(*iteration).max(1));
                    bar.finish_with_message(format!("stopped: {summary}"));
                } else {
                    bar.set_message(format!("iteration {iteration}: {summary}"));
                }
            }
        }
    }

    fn finish(&self) {
        let _ = self.multi.clear();
    }
}

/// The headline: test-track completion per algorithm and iteration, and where things are.
fn summary(r: &Results, dir: &Path, wall_s: f64) -> String {
    let test = r.tracks.last().cloned().unwrap_or_default();
    let max_iter = r.iterations.iter().map(|i| i.iteration).max().unwrap_or(0);
    let mut s = format!(
        "\nTest track ({test}) runs finished per iteration (0: the base model):\n\n| algorithm |"
    );
    for i in 0..=max_iter {
        s.push_str(&format!(" {i} |"));
    }
    s.push_str("\n|---|");
    for _ in 0..=max_iter {
        s.push_str("---|");
    }
    s.push('\n');
    for &a in &r.algorithms {
        s.push_str(&format!("| {} |", a.label()));
        for i in 0..=max_iter {
            let runs: Vec<_> = r
                .runs
                .iter()
                .filter(|x| x.algorithm == a && x.iteration == i && x.track == test)
                .collect();
            if runs.is_empty() {
                s.push_str("  |");
            } else {
                let f = runs.iter().filter(|x| x.finished).count();
                s.push_str(&format!(" {f}/{} |", runs.len()));
            }
        }
        s.push('\n');
    }
    s.push_str(&format!(
        "\n{:.0} s wall time. Wrote {}/ (results.json, config.toml, log.txt, base/, algorithms/)\n",
        wall_s,
        dir.display()
    ));
    s
}
