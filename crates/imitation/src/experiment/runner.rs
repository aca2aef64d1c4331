//! The experiment runner: the base model, then every algorithm's iterations (collect,
//! train, consolidate, evaluate), with state written atomically after each so that a
//! killed run resumes where it stopped and ends exactly as an uninterrupted one.
//!
//! The folder's layout is [`super::layout`].
//!
//! An iteration is built in `iter-NN.partial/` and renamed when complete; on resume,
//! partial folders and iterations beyond the state are removed and redone. Every random
//! stream is derived from the seed and a label naming the algorithm, the iteration and
//! the purpose, never carried over in memory, so resumed and uninterrupted runs draw the
//! same numbers.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;
use std::sync::Mutex;

use lanekeep_track::Track;

use super::base::{BaseState, ensure_base};
use super::collect::needs_data;
use super::config::{Algorithm, ExperimentConfig, stem};
use super::identity::{Identity, check_identity};
use super::iteration::run_iteration;
use super::layout::{ExperimentDir, IDENTITY};
pub use super::options::{Mode, Part, Progress, RunOptions, Stage};
use super::results::{AlgorithmState, BaseResult, Results, RunResult};
use super::workers::{NamedTrack, adapter_name};
use crate::error::{ImitationError, Result};
use crate::fsutil::{write_atomic, write_json_atomic};
use crate::lock::{LOCK_FILE, OutputLock};

/// `results.json`'s format tag.
pub const RESULTS_FORMAT: &str = "lanekeep-experiment-results/1";

/// What every stage needs: the folder, the config, the tracks, the base model's state.
pub(super) struct Ctx<'a> {
    pub(super) dir: &'a Path,
    pub(super) cfg: &'a ExperimentConfig,
    pub(super) tracks: Vec<NamedTrack>,
    pub(super) opts: &'a RunOptions<'a>,
    pub(super) adapter: String,
    pub(super) base: BaseState,
    pub(super) states: Mutex<BTreeMap<Algorithm, AlgorithmState>>,
    pub(super) log: Mutex<()>,
    /// Earlier stages' examples, for the aggregating algorithms.
    pub(super) kept: super::kept::KeptCache,
    /// Iteration 1's shared collection, when an algorithm of this call still needs it.
    pub(super) shared: Option<super::shared::SharedCollection>,
}

pub(super) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ImitationError + '_ {
    move |source| ImitationError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub(super) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = crate::fsutil::read_text(path, crate::fsutil::MAX_STATE_BYTES)?;
    serde_json::from_str(&text).map_err(|e| ImitationError::Parse {
        path: path.to_path_buf(),
        reason: format!("corrupt experiment state: {e}"),
    })
}

pub(super) fn remove_dir(path: &Path) -> Result<()> {
    if path.exists() {
        std::fs::remove_dir_all(path).map_err(io(path))?;
    }
    Ok(())
}

/// `path` relative to the experiment folder `dir`, with `/` separators (for provenance
/// that survives moving the folder).
pub(super) fn relative(dir: &Path, path: &Path) -> String {
    let p = path.strip_prefix(dir).unwrap_or(path);
    p.components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join("/")
}

impl Ctx<'_> {
    /// With `collection.safety = "classifier"`: trains the safety classifier for `policy`
    /// on its training data (continuing from `previous`) and saves it as `path`. Returns
    /// the share of frames labelled unsafe.
    pub(super) fn train_classifier(
        &self,
        policy: &lanekeep_policy::PilotNet,
        data: &lanekeep_policy::Examples<'_>,
        previous: Option<lanekeep_policy::PilotNet>,
        label: &str,
        path: &Path,
        (algorithm, iteration): (Option<Algorithm>, u32),
    ) -> Result<Option<f64>> {
        if self.cfg.collection.safety != super::config::SafetyMode::Classifier {
            return Ok(None);
        }
        let tcfg = lanekeep_policy::TrainConfig {
            seed: lanekeep_seed::derive(
                self.cfg.seed,
                &lanekeep_seed::names::under(label, lanekeep_seed::names::TRAIN),
            ),
            ..self.cfg.train
        };
        let (c, report) = crate::classifier::train_classifier(
            policy,
            data,
            (
                self.cfg.safety.tau,
                self.cfg.collection.classifier_threshold,
            ),
            previous,
            lanekeep_seed::derive(
                self.cfg.seed,
                &lanekeep_seed::names::under(label, lanekeep_seed::names::INIT),
            ),
            &tcfg,
            |s, n| self.stage(algorithm, iteration, Stage::Train, s as u64, n as u64),
        )?;
        lanekeep_policy::save_checkpoint(
            path,
            &c.net,
            None,
            serde_json::json!({"role": "safety classifier", "threshold": c.threshold,
                "tau": self.cfg.safety.tau, "unsafe_share": report.unsafe_share}),
        )?;
        Ok(Some(report.unsafe_share))
    }

    /// The safety classifier saved beside `algorithm`'s model of iteration `i`, when the
    /// config uses one.
    pub(super) fn load_classifier(
        &self,
        algorithm: Algorithm,
        i: u32,
    ) -> Result<Option<crate::classifier::SafetyClassifier>> {
        if self.cfg.collection.safety != super::config::SafetyMode::Classifier {
            return Ok(None);
        }
        let ck = lanekeep_policy::load_checkpoint(
            &ExperimentDir(self.dir).stage(algorithm, i).classifier(),
            &candle_core::Device::Cpu,
        )?;
        Ok(Some(crate::classifier::SafetyClassifier {
            net: ck.net,
            threshold: self.cfg.collection.classifier_threshold,
        }))
    }

    pub(super) fn progress(&self, p: Progress) {
        (self.opts.progress)(&p);
    }

    pub(super) fn stage(
        &self,
        algorithm: Option<Algorithm>,
        iteration: u32,
        stage: Stage,
        done: u64,
        total: u64,
    ) {
        self.progress(Progress::Stage {
            algorithm,
            iteration,
            stage,
            done,
            total,
        });
    }

    pub(super) fn log(&self, line: &str) {
        let _g = self.log.lock();
        let path = ExperimentDir(self.dir).log();
        if let Ok(mut f) = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
        {
            let _ = writeln!(f, "{line}");
        }
    }

    /// Trains `net` on `data` for `epochs` under `ewc`, validating on `validation`, with
    /// the config's other training settings and a seed drawn from the stream `label`,
    /// reporting progress for (`algorithm`, `iteration`), each epoch run by `pool`.
    #[expect(
        clippy::too_many_arguments,
        reason = "one training call's distinct parts"
    )]
    pub(super) fn train(
        &self,
        net: &lanekeep_policy::PilotNet,
        data: &lanekeep_policy::Examples<'_>,
        validation: &lanekeep_policy::Examples<'_>,
        epochs: usize,
        label: &str,
        ewc: Option<&lanekeep_policy::Ewc>,
        (algorithm, iteration): (Option<Algorithm>, u32),
        pool: &dyn lanekeep_policy::EpochPool,
    ) -> Result<lanekeep_policy::TrainReport> {
        let tcfg = lanekeep_policy::TrainConfig {
            epochs,
            seed: lanekeep_seed::derive(self.cfg.seed, label),
            ..self.cfg.train
        };
        Ok(lanekeep_policy::train_split_in(
            net,
            data,
            validation,
            &tcfg,
            ewc,
            |s, n| self.stage(algorithm, iteration, Stage::Train, s as u64, n as u64),
            pool,
        )?)
    }

    pub(super) fn train_tracks(&self) -> impl Iterator<Item = &NamedTrack> {
        self.tracks.iter().filter(|t| t.is_training())
    }

    /// Rewrites results.json from the states so far: this process's, and the saved
    /// state of every algorithm another process runs (a sweep's jobs share the folder).
    /// Writers take turns through `results.json.lock`, each assembling from what is on
    /// disk, so the last one leaves every algorithm's latest state.
    fn write_results(&self) -> Result<Results> {
        let states = self.states.lock().expect("state lock");
        let layout = ExperimentDir(self.dir);
        let _turn = crate::lock::wait_turn(&layout.results_lock())?;
        let mut all = states.clone();
        for &a in &self.cfg.algorithms {
            let path = layout.algorithm_state(a);
            if !all.contains_key(&a) && path.is_file() {
                all.insert(a, read_json(&path)?);
            }
        }
        let r = assemble(
            self.cfg,
            &self.adapter,
            &self.tracks,
            Some(&self.base),
            &all,
        );
        write_json_atomic(&layout.results(), &r)?;
        Ok(r)
    }
}

fn assemble(
    cfg: &ExperimentConfig,
    adapter: &str,
    tracks: &[NamedTrack],
    base: Option<&BaseState>,
    states: &BTreeMap<Algorithm, AlgorithmState>,
) -> Results {
    let mut runs = Vec::new();
    let mut iterations = Vec::new();
    let mut stopped = Vec::new();
    for &a in &cfg.algorithms {
        if let Some(b) = base {
            runs.extend(b.runs.iter().cloned().map(|mut r| {
                r.algorithm = a;
                r
            }));
        }
        if let Some(s) = states.get(&a) {
            runs.extend(s.runs.iter().cloned());
            iterations.extend(s.iterations.iter().cloned());
            if let Some(why) = &s.stopped {
                stopped.push((a, why.clone()));
            }
        }
    }
    Results {
        format: RESULTS_FORMAT.into(),
        name: cfg.name.clone(),
        seed: cfg.seed,
        adapter: adapter.to_string(),
        algorithms: cfg.algorithms.clone(),
        tracks: tracks
            .iter()
            .filter(|t| !t.extra)
            .map(|t| t.stem.clone())
            .collect(),
        extra_tracks: tracks
            .iter()
            .filter(|t| t.extra)
            .map(|t| t.stem.clone())
            .collect(),
        base: base.map(|b| b.result.clone()),
        runs,
        iterations,
        stopped,
    }
}

/// Loads the config's tracks (training, test, extra) and refuses a training track that
/// is the test track's road under another name: data is never collected on it.
pub fn load_tracks(cfg: &ExperimentConfig) -> Result<Vec<NamedTrack>> {
    let test_path = cfg.tracks.test.clone();
    let n_main = cfg.tracks.train.len() + 1;
    let tracks = cfg
        .track_paths()
        .into_iter()
        .enumerate()
        .map(|(k, p)| {
            Ok(NamedTrack {
                stem: stem(&p),
                track: Track::load(&p)?,
                test: p == test_path,
                extra: k >= n_main,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    // The test track is recognised by its road, not its file name: data must never come
    // from it.
    let test = tracks
        .iter()
        .find(|t| t.test)
        .expect("the test track is listed");
    for (k, t) in tracks.iter().enumerate().filter(|(_, t)| t.is_training()) {
        if t.track.same_road_as(&test.track) {
            return Err(ImitationError::Invalid {
                path: cfg.tracks.train[k].clone(),
                field: format!("tracks.train[{k}]"),
                reason: format!(
                    "is the test track ({}) under another name: the same road, and data is \
                     never collected on the test track",
                    cfg.tracks.test.display()
                ),
            });
        }
    }
    Ok(tracks)
}

/// Writes a new experiment folder `dir` for `cfg` without running anything: its
/// config.toml and identity.json, checked as `run_experiment` checks a fresh start. The
/// folder is then an experiment to resume, whole or by parts (a sweep's cells).
pub fn plan_experiment(dir: &Path, cfg: &ExperimentConfig) -> Result<()> {
    cfg.validate()
        .map_err(|issue| issue.at(&ExperimentDir(dir).config()))?;
    let tracks = cfg.track_paths();
    let inputs: Vec<&Path> = tracks.iter().map(|p| p.as_path()).collect();
    crate::paths::check_apart(dir, &inputs, "experiment folder")?;
    let mut lock = OutputLock::fresh_folder(dir, "lanekeep sweep plan")?;
    if !crate::paths::is_empty_folder(dir)? {
        return Err(ImitationError::Refused {
            path: dir.to_path_buf(),
            reason: "is not empty: an experiment is planned into a new folder".into(),
        });
    }
    load_tracks(cfg)?;
    lock.keep();
    write_atomic(&ExperimentDir(dir).config(), cfg.to_toml().as_bytes())?;
    write_json_atomic(&ExperimentDir(dir).identity(), &Identity::of(cfg))?;
    Ok(())
}

/// Runs (or, with [`Mode::Resume`], continues) the experiment `cfg` in `dir`.
pub fn run_experiment(
    dir: &Path,
    cfg: &ExperimentConfig,
    mode: Mode,
    opts: &RunOptions<'_>,
) -> Result<Results> {
    cfg.validate()
        .map_err(|issue| issue.at(&ExperimentDir(dir).config()))?;
    if mode == Mode::Fresh {
        let tracks = cfg.track_paths();
        let inputs: Vec<&Path> = tracks.iter().map(|p| p.as_path()).collect();
        crate::paths::check_apart(dir, &inputs, "experiment folder")?;
    }
    // One writer per folder, from before anything in it is read or removed to the end;
    // or one writer per part, the folder shared by the parts' writers.
    let part = opts.part;
    if part != Part::All && mode == Mode::Fresh {
        return Err(ImitationError::Refused {
            path: dir.to_path_buf(),
            reason: format!(
                "{} can only run in a folder planned for it (config.toml and {IDENTITY} \
                 written first)",
                part.describe()
            ),
        });
    }
    let layout = ExperimentDir(dir);
    // A fresh start's lock leaves no trace if the start is refused or fails before its
    // first file (`keep` below).
    let (mut folder, _part) = match part {
        Part::All => (
            match mode {
                Mode::Fresh => OutputLock::fresh_folder(dir, "lanekeep experiment")?,
                Mode::Resume => OutputLock::folder(dir, "lanekeep experiment --resume")?,
            },
            None,
        ),
        Part::Base | Part::Algorithm(_) => {
            let what = format!("lanekeep sweep job: {}", part.describe());
            let folder = OutputLock::folder_shared(dir, &what)?;
            let target = match part {
                Part::Algorithm(a) => layout.algorithm(a),
                _ => layout.base(),
            };
            if let Some(parent) = target.parent() {
                std::fs::create_dir_all(parent).map_err(io(parent))?;
            }
            (folder, Some(OutputLock::beside(&target, &what)?))
        }
    };
    // Everything that can refuse the start is checked before anything is written, so a
    // failed start leaves the folder as it was.
    match mode {
        Mode::Fresh => {
            let used = std::fs::read_dir(dir)
                .map_err(io(dir))?
                .filter_map(|e| e.ok())
                .any(|e| e.file_name() != LOCK_FILE);
            if used {
                return Err(ImitationError::Refused {
                    path: dir.to_path_buf(),
                    reason: format!(
                        "is not empty: continue it with --resume {}, or choose another folder",
                        dir.display()
                    ),
                });
            }
        }
        Mode::Resume => {
            if !ExperimentDir(dir).config().is_file() {
                return Err(ImitationError::Refused {
                    path: dir.to_path_buf(),
                    reason: "holds no experiment (no config.toml) to resume".into(),
                });
            }
            check_identity(dir, cfg)?;
        }
    }
    if let Part::Algorithm(a) = part
        && !cfg.algorithms.contains(&a)
    {
        return Err(ImitationError::Invalid {
            path: layout.config(),
            field: "algorithms".into(),
            reason: format!(
                "does not list {}, which this job was asked to run",
                a.as_str()
            ),
        });
    }
    if let Part::Algorithm(a) = part
        && !layout.base_state().is_file()
    {
        return Err(ImitationError::Refused {
            path: layout.base(),
            reason: format!(
                "is not complete, and {} starts from it: build the base model first",
                a.as_str()
            ),
        });
    }
    let tracks = load_tracks(cfg)?;
    let adapter = adapter_name(&tracks[0].track, cfg.sight())?;
    if mode == Mode::Fresh {
        folder.keep();
        write_atomic(&ExperimentDir(dir).config(), cfg.to_toml().as_bytes())?;
        write_json_atomic(&ExperimentDir(dir).identity(), &Identity::of(cfg))?;
    }
    let mut ctx = Ctx {
        dir,
        cfg,
        tracks,
        opts,
        adapter,
        base: BaseState {
            result: BaseResult {
                samples: 0,
                epochs: 0,
                validation_mse: f64::NAN,
                train_s: 0.0,
                record_s: 0.0,
                fisher_s: 0.0,
                eval_s: 0.0,
            },
            runs: Vec::new(),
        },
        states: Mutex::new(BTreeMap::new()),
        log: Mutex::new(()),
        kept: super::kept::KeptCache::default(),
        shared: None,
    };
    ctx.base = ensure_base(&ctx)?;
    ctx.write_results()?;
    let algorithms: Vec<Algorithm> = match part {
        Part::All => cfg.algorithms.clone(),
        Part::Base => Vec::new(),
        Part::Algorithm(a) => vec![a],
    };
    // Iteration 1's data, the same for every SafeDAgger-style algorithm, collected once
    // and with every thread, before the lanes start.
    ctx.shared = super::shared::ensure_shared(&ctx, &algorithms)?;
    // A lane per algorithm, each iteration with the lane's share of the threads then (the
    // base model above had them all): trainings side by side each get their own pool, and
    // the last algorithm still running gets every thread.
    let outcomes: Vec<Result<()>> =
        crate::lanes::run_shared(&algorithms, rayon::current_num_threads(), |&a, share| {
            run_algorithm(&ctx, a, share)
        });
    let results = ctx.write_results()?;
    outcomes.into_iter().collect::<Result<Vec<()>>>()?;
    Ok(results)
}

/// "train1 3/3, train2 1/3, test 0/3".
pub(super) fn finished_counts(
    tracks: &[NamedTrack],
    runs: &[RunResult],
) -> Vec<(String, u32, u32)> {
    tracks
        .iter()
        .map(|t| {
            let mine: Vec<&RunResult> = runs.iter().filter(|r| r.track == t.stem).collect();
            (
                t.stem.clone(),
                mine.iter().filter(|r| r.finished).count() as u32,
                mine.len() as u32,
            )
        })
        .collect()
}

pub(super) fn finished_summary(tracks: &[NamedTrack], runs: &[RunResult]) -> String {
    finished_counts(tracks, runs)
        .iter()
        .map(|(t, f, n)| format!("{t} {f}/{n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn load_state(ctx: &Ctx<'_>, a: Algorithm) -> Result<AlgorithmState> {
    let adir = ExperimentDir(ctx.dir).algorithm(a);
    let path = ExperimentDir(ctx.dir).algorithm_state(a);
    let state = if path.is_file() {
        let s: AlgorithmState = read_json(&path)?;
        if s.algorithm != a {
            return Err(ImitationError::Parse {
                path,
                reason: format!(
                    "holds the state of {}, not {}",
                    s.algorithm.as_str(),
                    a.as_str()
                ),
            });
        }
        s
    } else {
        AlgorithmState {
            algorithm: a,
            iteration: 0,
            stopped: None,
            iterations: Vec::new(),
            runs: Vec::new(),
            reservoir: None,
        }
    };
    // Anything beyond the saved state is the remains of a killed run: redo it.
    if adir.is_dir() {
        for entry in std::fs::read_dir(&adir).map_err(io(&adir))? {
            let entry = entry.map_err(io(&adir))?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let beyond = name
                .strip_prefix("iter-")
                .map(|n| {
                    n.ends_with(".partial")
                        || n.parse::<u32>().map_or(true, |k| k > state.iteration)
                })
                .unwrap_or(false);
            if beyond {
                remove_dir(&entry.path())?;
            }
        }
    }
    Ok(state)
}

fn run_algorithm(ctx: &Ctx<'_>, a: Algorithm, share: &crate::lanes::Share<'_>) -> Result<()> {
    let mut state = load_state(ctx, a)?;
    ctx.states
        .lock()
        .expect("state lock")
        .insert(a, state.clone());
    let mut done_here = 0;
    while state.stopped.is_none() {
        if ctx.opts.stop_after.is_some_and(|n| done_here >= n) {
            return Ok(());
        }
        let i = state.iteration + 1;
        let previous: Vec<RunResult> = if i == 1 {
            ctx.base.runs.clone()
        } else {
            state
                .runs
                .iter()
                .filter(|r| r.iteration == i - 1)
                .cloned()
                .collect()
        };
        if !needs_data(ctx.cfg, &ctx.tracks, &previous) {
            state.stopped = Some("all_finished".into());
        } else {
            // Each iteration in this lane's share of the threads as it is now.
            share.install(|| run_iteration(ctx, a, i, &previous, &mut state, share))?;
            done_here += 1;
            let last = state.iterations.last().expect("just pushed");
            // `stop_when_all_finished` is always true (validation refuses false): with
            // every run finished there is nothing left to collect.
            if last.all_finished {
                state.stopped = Some("all_finished".into());
            } else if i >= ctx.cfg.iterations {
                state.stopped = Some("max_iterations".into());
            }
        }
        let adir = ExperimentDir(ctx.dir).algorithm(a);
        std::fs::create_dir_all(&adir).map_err(io(&adir))?;
        write_json_atomic(&ExperimentDir(ctx.dir).algorithm_state(a), &state)?;
        ctx.states
            .lock()
            .expect("state lock")
            .insert(a, state.clone());
        ctx.write_results()?;
        let summary = match state.iterations.last() {
            Some(it) if it.iteration == state.iteration => format!(
                "{} samples, val MSE {:.4}; {}",
                it.samples,
                it.validation_mse,
                it.finished
                    .iter()
                    .map(|(t, f, n)| format!("{t} {f}/{n}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
            _ => "nothing left to learn".into(),
        };
        ctx.log(&format!(
            "{} iteration {}: {summary}",
            a.as_str(),
            state.iteration
        ));
        ctx.progress(Progress::Done {
            algorithm: Some(a),
            iteration: state.iteration,
            summary,
            stopped: state.stopped.is_some(),
        });
    }
    Ok(())
}
