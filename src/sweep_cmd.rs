//! `lanekeep sweep`: plan, run (here or on Slurm), watch and report a sweep.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result, bail};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use lanekeep_imitation::experiment::Progress;
use lanekeep_sweep::{JobState, LocalEvent, Plan, SlurmOptions, SweepSpec};

use crate::experiment_cmd::repo_root;
use crate::output::print_out;

/// `lanekeep sweep` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum SweepCommand {
    /// Resolve a sweep file into DIR: one experiment folder per cell (variant x seed),
    /// the jobs (one per shared base model, one per cell and algorithm) and sweep.json.
    Plan(PlanArgs),
    /// Run the sweep's jobs on this machine, N at a time, in dependency order, resuming
    /// where a previous run stopped; then write its report.
    Run(RunArgs),
    /// Run one job of a planned sweep (what each Slurm array task runs).
    Job(JobArgs),
    /// Write sbatch job-array scripts for the jobs not yet done into DIR/slurm/ and
    /// submit them (the algorithm array after the base array). DIR must be on a
    /// filesystem every node sees; submitting again resumes what is left.
    Submit(SubmitArgs),
    /// Each job's state (done, running, failed, waiting), from the folder and, where
    /// Slurm is there, from squeue.
    Status(StatusArgs),
    /// Statistics over the finished cells: figure 4.1 with intervals over seeds, the
    /// iterations each algorithm needs, the thesis's claims with verdicts, and a
    /// sensitivity table per swept axis, into DIR/report/.
    Report(DirArg),
}

/// `sweep plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// The sweep file (TOML; see assets/sweeps/), or the name of a shipped one (tiny,
    /// quick-5-seeds, paper-5-seeds, ewc-sensitivity).
    file: PathBuf,
    /// The sweep folder; must be new or empty.
    #[arg(long, short)]
    out: PathBuf,
}

/// `sweep run`.
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The sweep folder.
    dir: PathBuf,
    /// Jobs at a time (they share this machine's worker threads). Results do not depend
    /// on it.
    #[arg(long, default_value_t = 2)]
    jobs: usize,
}

/// `sweep job`.
#[derive(Debug, clap::Args)]
pub struct JobArgs {
    /// The sweep folder.
    dir: PathBuf,
    /// The job's number (see `sweep status`).
    #[arg(long)]
    job: usize,
}

/// `sweep submit`.
#[derive(Debug, clap::Args)]
pub struct SubmitArgs {
    /// The sweep folder.
    dir: PathBuf,
    /// Submit to Slurm (the one scheduler supported).
    #[arg(long, required = true)]
    slurm: bool,
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Time limit per task (Slurm's formats: 90, 4:00:00, 1-00:00:00).
    #[arg(long)]
    time: Option<String>,
    /// Cores per task (its worker threads).
    #[arg(long, default_value_t = 2)]
    cpus_per_task: u32,
    /// Write the scripts and print them; submit nothing.
    #[arg(long)]
    dry_run: bool,
}

/// `sweep status`.
#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// The sweep folder.
    dir: PathBuf,
    /// List every job, done ones included.
    #[arg(long)]
    all: bool,
}

/// A sweep folder.
#[derive(Debug, clap::Args)]
pub struct DirArg {
    /// The sweep folder.
    dir: PathBuf,
}

pub fn run(cmd: &SweepCommand) -> Result<()> {
    match cmd {
        SweepCommand::Plan(a) => plan(a),
        SweepCommand::Run(a) => run_local(a),
        SweepCommand::Job(a) => job(a),
        SweepCommand::Submit(a) => submit(a),
        SweepCommand::Status(a) => status(a),
        SweepCommand::Report(a) => report(&a.dir),
    }
}

fn sweep_file(file: &Path) -> PathBuf {
    let shipped = repo_root()
        .join("assets/sweeps")
        .join(format!("{}.toml", file.display()));
    if !file.exists() && file.components().count() == 1 && shipped.is_file() {
        shipped
    } else {
        file.to_path_buf()
    }
}

fn plan(a: &PlanArgs) -> Result<()> {
    let file = sweep_file(&a.file);
    let spec = SweepSpec::load(&file, &repo_root())?;
    let plan = Plan::new(&spec);
    plan.write(&spec, &a.out)?;
    print_out(&format!(
        "sweep {:?} planned into {}: {} variant(s) x {} seed(s) = {} cells, {} base model(s), {} jobs \
         ({} algorithm(s) per cell)\nrun it here:   lanekeep sweep run {}\nor on Slurm:   lanekeep sweep submit {} --slurm\n",
        plan.name,
        a.out.display(),
        plan.variants.len(),
        plan.seeds.len(),
        plan.cells.len(),
        plan.bases.len(),
        plan.jobs.len(),
        plan.algorithms.len(),
        a.out.display(),
        a.out.display(),
    ))
}

fn run_local(a: &RunArgs) -> Result<()> {
    let plan = Plan::load(&a.dir)?;
    let bars = Bars::new(&plan);
    let done = plan
        .jobs
        .iter()
        .filter(|j| lanekeep_sweep::status::is_done(&a.dir, &plan, j))
        .count();
    bars.total.set_position(done as u64);
    let t0 = std::time::Instant::now();
    let outcome = lanekeep_sweep::run_local(&a.dir, &plan, a.jobs, &|e| bars.update(&plan, e))?;
    bars.finish();
    let mut s = format!(
        "{} jobs ran, {} were already done, {} failed, {} skipped (waiting for a failed job) in {:.0} s\n",
        outcome.ran.len(),
        outcome.already_done.len(),
        outcome.failed.len(),
        outcome.skipped.len(),
        t0.elapsed().as_secs_f64()
    );
    for (_, e) in &outcome.failed {
        s.push_str(&format!("error: {e}\n"));
    }
    print_out(&s)?;
    report(&a.dir)?;
    if !outcome.failed.is_empty() {
        bail!(
            "{} job(s) failed (their errors are above and in {}/jobs/); run `lanekeep sweep run {}` again to retry them",
            outcome.failed.len(),
            a.dir.display(),
            a.dir.display()
        );
    }
    Ok(())
}

fn job(a: &JobArgs) -> Result<()> {
    let plan = Plan::load(&a.dir)?;
    let job = plan.job(&a.dir, a.job)?;
    let what = plan.describe(&job);
    eprintln!("job {}: {what}", a.job);
    let t0 = std::time::Instant::now();
    let progress = |p: &Progress| {
        if let Progress::Done {
            algorithm,
            iteration,
            summary,
            ..
        } = p
        {
            eprintln!(
                "  {} iteration {iteration}: {summary} ({:.0} s)",
                algorithm.map_or("base", |a| a.as_str()),
                t0.elapsed().as_secs_f64()
            );
        }
    };
    lanekeep_sweep::run_job(&a.dir, &plan, a.job, &progress)?;
    eprintln!("job {} done in {:.0} s", a.job, t0.elapsed().as_secs_f64());
    Ok(())
}

fn submit(a: &SubmitArgs) -> Result<()> {
    let plan = Plan::load(&a.dir)?;
    let opts = SlurmOptions {
        partition: a.partition.clone(),
        time: a.time.clone(),
        cpus_per_task: Some(a.cpus_per_task),
        exe: std::env::current_exe().context("cannot find this program's path")?,
    };
    let arrays = lanekeep_sweep::submit(&a.dir, &plan, &opts, a.dry_run)?;
    if arrays.is_empty() {
        return print_out(
            "nothing to submit: every job is done, or pending or running in Slurm already\n",
        );
    }
    let mut s = String::new();
    for arr in &arrays {
        if a.dry_run {
            s.push_str(&format!(
                "# {} ({} jobs)\n{}\n",
                arr.path.display(),
                arr.jobs.len(),
                arr.text
            ));
        } else {
            s.push_str(&format!(
                "submitted {} array {} ({} jobs): {}\n",
                arr.name,
                arr.slurm_id.as_deref().unwrap_or("?"),
                arr.jobs.len(),
                arr.path.display()
            ));
        }
    }
    if !a.dry_run {
        s.push_str(&format!(
            "watch it: lanekeep sweep status {}\n",
            a.dir.display()
        ));
    }
    print_out(&s)
}

fn status(a: &StatusArgs) -> Result<()> {
    let plan = Plan::load(&a.dir)?;
    let all = lanekeep_sweep::status(&a.dir, &plan);
    let queued: HashMap<usize, String> = lanekeep_sweep::slurm::queued(&a.dir)
        .unwrap_or_default()
        .into_iter()
        .collect();
    let mut counts: Vec<(&str, usize)> = Vec::new();
    let mut lines = String::new();
    for st in &all {
        let mut word = st.state.word().to_string();
        if let (JobState::Waiting { .. }, Some(q)) = (&st.state, queued.get(&st.job.id)) {
            word = format!("queued ({})", q.to_lowercase());
        }
        let key = match st.state {
            JobState::Done => "done",
            JobState::Running => "running",
            JobState::Failed(_) => "failed",
            JobState::Waiting { .. } => "waiting",
        };
        match counts.iter_mut().find(|(k, _)| *k == key) {
            Some((_, n)) => *n += 1,
            None => counts.push((key, 1)),
        }
        if a.all || st.state != JobState::Done {
            let detail = match (&st.state, st.iterations) {
                (JobState::Failed(e), _) => format!(": {}", e.lines().next().unwrap_or("")),
                (JobState::Waiting { ready: false }, _) => ": for its base model".into(),
                (_, Some(i)) if i > 0 => format!(": {i} iteration(s) saved"),
                _ => String::new(),
            };
            lines.push_str(&format!(
                "  {:>4}  {:<16} {}{detail}\n",
                st.job.id,
                word,
                plan.describe(&st.job)
            ));
        }
    }
    let summary = counts
        .iter()
        .map(|(k, n)| format!("{n} {k}"))
        .collect::<Vec<_>>()
        .join(", ");
    print_out(&format!(
        "sweep {:?}: {} jobs: {summary}\n{lines}",
        plan.name,
        all.len()
    ))
}

fn report(dir: &Path) -> Result<()> {
    let written = lanekeep_report::write_sweep_report(dir)
        .with_context(|| format!("report of sweep {}", dir.display()))?;
    print_out(&format!(
        "Report: {}/report/summary.md ({} files; {} of {} cell-algorithm runs finished)\n",
        dir.display(),
        written.files.len(),
        written.finished,
        written.expected
    ))
}

/// An overall bar (jobs done of all) and a line per running job.
struct Bars {
    multi: MultiProgress,
    total: ProgressBar,
    running: Mutex<HashMap<usize, ProgressBar>>,
}

impl Bars {
    fn new(plan: &Plan) -> Self {
        let multi = MultiProgress::new();
        let style = ProgressStyle::with_template(
            "{prefix:>12} [{bar:24}] {pos}/{len} jobs {elapsed:>5} ~{eta:>4} left  {msg}",
        )
        .expect("valid template")
        .progress_chars("=> ");
        let total = multi.add(ProgressBar::new(plan.jobs.len() as u64).with_style(style));
        total.set_prefix("sweep");
        Self {
            multi,
            total,
            running: Mutex::new(HashMap::new()),
        }
    }

    fn update(&self, plan: &Plan, e: &LocalEvent) {
        let mut running = self.running.lock().expect("bars lock");
        match e {
            LocalEvent::Started(id) => {
                let bar = self.multi.add(
                    ProgressBar::new_spinner().with_style(
                        ProgressStyle::with_template("{prefix:>12} {elapsed:>5}  {msg}")
                            .expect("valid template"),
                    ),
                );
                bar.set_prefix(format!("job {id}"));
                bar.set_message(plan.describe(&plan.jobs[*id]));
                running.insert(*id, bar);
            }
            LocalEvent::Progress(id, p) => {
                if let (
                    Some(bar),
                    Progress::Done {
                        algorithm,
                        iteration,
                        summary,
                        ..
                    },
                ) = (running.get(id), p)
                {
                    bar.set_message(format!(
                        "{}: {} iteration {iteration}: {summary}",
                        plan.describe(&plan.jobs[*id]),
                        algorithm.map_or("base", |a| a.as_str())
                    ));
                }
            }
            LocalEvent::Ended(id, ok) => {
                if let Some(bar) = running.remove(id) {
                    bar.finish_and_clear();
                    self.multi.remove(&bar);
                }
                self.total.inc(1);
                if !ok {
                    self.total.set_message(format!("job {id} failed"));
                }
            }
        }
    }

    fn finish(&self) {
        let _ = self.multi.clear();
    }
}
