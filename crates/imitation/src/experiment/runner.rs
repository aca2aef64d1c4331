//! The experiment runner: the base model, then every algorithm's iterations (collect,
//! train, consolidate, evaluate), with state written atomically after each so that a
//! killed run resumes where it stopped and ends exactly as an uninterrupted one.
//!
//! Layout of an experiment folder:
//!
//! ```text
//! config.toml                  the resolved config (track paths absolute)
//! results.json                 every run and iteration so far (rewritten after each)
//! log.txt                      one line per stage, with wall times
//! base/data/                   the expert's demonstrations (a dataset)
//! base/model.{safetensors,json}  the base model (with the base task's Fisher)
//! base/eval/*.csv              its evaluation trajectories
//! base/state.json              written last: the base is complete
//! algorithms/<name>/iter-NN/{data/, model.*, eval/}   one folder per iteration
//! algorithms/<name>/state.json what the algorithm needs to continue
//! ```
//!
//! An iteration is built in `iter-NN.partial/` and renamed when complete; on resume,
//! partial folders and iterations beyond the state are removed and redone. Every random
//! stream is derived from the seed and a label naming the algorithm, the iteration and
//! the purpose, never carried over in memory, so resumed and uninterrupted runs draw the
//! same numbers.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use candle_core::Device;
use lanekeep_policy::{
    Architecture, Ewc, EwcMode, Examples, FRAME_BYTES, PilotNet, Reservoir, TrainConfig,
    diagonal_fisher, evaluate_mse, load_checkpoint, save_checkpoint, train,
};
use lanekeep_sim::seed;
use lanekeep_track::Track;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rayon::prelude::*;

use super::collect::{collect, needs_data};
use super::config::{Algorithm, ExperimentConfig, stem};
use super::results::{AlgorithmState, BaseResult, IterationResult, Results, RunResult, Timing};
use super::workers::{NamedTrack, adapter_name, evaluate, with_renderer, write_trajectories};
use crate::dataset::{Dataset, DatasetWriter, FrameShape};
use crate::error::{ImitationError, Result};
use crate::fsutil::{write_atomic, write_json_atomic};
use crate::record::{RecordPlan, record_expert};

/// `results.json`'s format tag.
pub const RESULTS_FORMAT: &str = "lanekeep-experiment-results/1";

/// A stage of the work, for progress reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Recording the expert's demonstrations.
    Record,
    /// Collecting an iteration's data.
    Collect,
    /// Training.
    Train,
    /// Computing the Fisher.
    Fisher,
    /// The evaluation round.
    Evaluate,
}

impl Stage {
    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            Stage::Record => "record",
            Stage::Collect => "collect",
            Stage::Train => "train",
            Stage::Fisher => "fisher",
            Stage::Evaluate => "evaluate",
        }
    }
}

/// A progress report.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress {
    /// Work within a stage: `done` of `total` units (samples, steps, runs).
    Stage {
        /// `None` for the base model.
        algorithm: Option<Algorithm>,
        /// Iteration (0: the base model).
        iteration: u32,
        /// Which stage.
        stage: Stage,
        /// Units done.
        done: u64,
        /// Units in all.
        total: u64,
    },
    /// An iteration (or the base model) is complete and saved.
    Done {
        /// `None` for the base model.
        algorithm: Option<Algorithm>,
        /// Iteration (0: the base model).
        iteration: u32,
        /// A one-line summary.
        summary: String,
        /// Whether the algorithm has stopped.
        stopped: bool,
    },
}

/// How to run.
pub struct RunOptions<'a> {
    /// Called from any thread.
    pub progress: &'a (dyn Fn(&Progress) + Sync),
    /// Return after this many iterations per algorithm in this call (to test resuming:
    /// the state on disk is then exactly that of a run killed between iterations).
    pub stop_after: Option<u32>,
}

/// Whether to start afresh or continue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// A new experiment into an empty (or missing) folder.
    Fresh,
    /// Continue the experiment in the folder.
    Resume,
}

/// The base model's saved state.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct BaseState {
    result: BaseResult,
    runs: Vec<RunResult>,
}

struct Ctx<'a> {
    dir: &'a Path,
    cfg: &'a ExperimentConfig,
    tracks: Vec<NamedTrack>,
    opts: &'a RunOptions<'a>,
    adapter: String,
    base: BaseState,
    states: Mutex<BTreeMap<Algorithm, AlgorithmState>>,
    log: Mutex<()>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ImitationError + '_ {
    move |source| ImitationError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    serde_json::from_str(&text).map_err(|e| ImitationError::Dataset {
        path: path.to_path_buf(),
        reason: format!("corrupt experiment state: {e}"),
    })
}

fn remove_dir(path: &Path) -> Result<()> {
    if path.exists() {
        std::fs::remove_dir_all(path).map_err(io(path))?;
    }
    Ok(())
}

/// The folder of `algorithm`'s iteration `i` (`iter-01`, ...).
pub fn iteration_dir(dir: &Path, algorithm: Algorithm, i: u32) -> PathBuf {
    dir.join("algorithms")
        .join(algorithm.as_str())
        .join(format!("iter-{i:02}"))
}

/// The dataset of `algorithm`'s iteration `i` (0: the base data).
pub fn dataset_dir(dir: &Path, algorithm: Algorithm, i: u32) -> PathBuf {
    if i == 0 {
        dir.join("base/data")
    } else {
        iteration_dir(dir, algorithm, i).join("data")
    }
}

fn model_path(dir: &Path, algorithm: Algorithm, i: u32) -> PathBuf {
    if i == 0 {
        dir.join("base/model")
    } else {
        iteration_dir(dir, algorithm, i).join("model")
    }
}

/// Frames and labels of `ds` at `idx` (all when `None`).
fn examples_of(ds: &Dataset, idx: Option<&[usize]>) -> Result<(Vec<u8>, Vec<f32>)> {
    let labels_all: Vec<f32> = ds.samples().iter().map(|s| s.steering as f32).collect();
    match idx {
        None => Ok((ds.all_frames()?, labels_all)),
        Some(idx) => {
            let mut f = Vec::with_capacity(idx.len() * FRAME_BYTES);
            let mut l = Vec::with_capacity(idx.len());
            for &i in idx {
                f.extend_from_slice(&ds.frame(i)?);
                l.push(labels_all[i]);
            }
            Ok((f, l))
        }
    }
}

fn mse_on(net: &PilotNet, ds: &Dataset) -> Result<f64> {
    let (f, l) = examples_of(ds, None)?;
    Ok(evaluate_mse(
        net,
        &Examples {
            frames: &f,
            labels: &l,
        },
        100,
    )?)
}

/// Indices of `n` examples chosen for the Fisher out of `len`, sorted; the rest.
fn fisher_split(len: usize, n: usize, stream_seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut order: Vec<usize> = (0..len).collect();
    order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(stream_seed));
    let (a, b) = order.split_at(n.min(len));
    let (mut a, mut b) = (a.to_vec(), b.to_vec());
    a.sort_unstable();
    b.sort_unstable();
    (a, b)
}

impl Ctx<'_> {
    fn progress(&self, p: Progress) {
        (self.opts.progress)(&p);
    }

    fn stage(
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

    fn log(&self, line: &str) {
        let _g = self.log.lock();
        let path = self.dir.join("log.txt");
        if let Ok(mut f) = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
        {
            let _ = writeln!(f, "{line}");
        }
    }

    fn train_tracks(&self) -> impl Iterator<Item = &NamedTrack> {
        self.tracks.iter().filter(|t| !t.test)
    }

    /// Rewrites results.json from the states so far.
    fn write_results(&self) -> Result<Results> {
        let states = self.states.lock().expect("state lock");
        let r = assemble(
            self.cfg,
            &self.adapter,
            &self.tracks,
            Some(&self.base),
            &states,
        );
        write_json_atomic(&self.dir.join("results.json"), &r)?;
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
        tracks: tracks.iter().map(|t| t.stem.clone()).collect(),
        base: base.map(|b| b.result.clone()),
        runs,
        iterations,
        stopped,
    }
}

/// Runs (or, with [`Mode::Resume`], continues) the experiment `cfg` in `dir`.
pub fn run_experiment(
    dir: &Path,
    cfg: &ExperimentConfig,
    mode: Mode,
    opts: &RunOptions<'_>,
) -> Result<Results> {
    cfg.validate().map_err(ImitationError::Config)?;
    match mode {
        Mode::Fresh => {
            if dir.exists() && std::fs::read_dir(dir).map_err(io(dir))?.next().is_some() {
                return Err(ImitationError::Config(format!(
                    "{} is not empty: continue it with --resume {0}, or choose another folder",
                    dir.display()
                )));
            }
            std::fs::create_dir_all(dir).map_err(io(dir))?;
            write_atomic(&dir.join("config.toml"), cfg.to_toml().as_bytes())?;
        }
        Mode::Resume => {
            if !dir.join("config.toml").is_file() {
                return Err(ImitationError::Config(format!(
                    "{} holds no experiment (no config.toml) to resume",
                    dir.display()
                )));
            }
        }
    }
    let test_path = cfg.tracks.test.clone();
    let tracks = cfg
        .track_paths()
        .into_iter()
        .map(|p| {
            Ok(NamedTrack {
                stem: stem(&p),
                track: Track::load(&p)?,
                test: p == test_path,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    let adapter = adapter_name(&tracks[0].track, &cfg.camera, cfg.backend)?;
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
    };
    ctx.base = ensure_base(&ctx)?;
    ctx.write_results()?;
    let outcomes: Vec<Result<()>> = cfg
        .algorithms
        .par_iter()
        .map(|&a| run_algorithm(&ctx, a))
        .collect();
    let results = ctx.write_results()?;
    outcomes.into_iter().collect::<Result<Vec<()>>>()?;
    Ok(results)
}

fn ensure_base(ctx: &Ctx<'_>) -> Result<BaseState> {
    let cfg = ctx.cfg;
    let bdir = ctx.dir.join("base");
    let state_path = bdir.join("state.json");
    if state_path.is_file() {
        return read_json(&state_path);
    }
    remove_dir(&bdir)?;
    std::fs::create_dir_all(&bdir).map_err(io(&bdir))?;
    let data_dir = bdir.join("data");
    let t0 = Instant::now();
    let bt = ctx
        .train_tracks()
        .nth(cfg.base.track)
        .expect("validated index");
    let mut writer = DatasetWriter::create(
        &data_dir,
        FrameShape {
            width: 200,
            height: 66,
            channels: 3,
        },
    )?;
    let plan = RecordPlan {
        samples: cfg.base.samples,
        seed: seed::derive(cfg.seed, "base/record"),
        iteration: 0,
        track_name: bt.stem.clone(),
        max_runs: 50,
    };
    with_renderer(&bt.track, &cfg.camera, cfg.backend, |r| {
        record_expert(&bt.track, &cfg.sim, r, &mut writer, &plan, |n| {
            ctx.stage(None, 0, Stage::Record, n, cfg.base.samples)
        })
    })?;
    drop(writer);
    let record_s = t0.elapsed().as_secs_f64();

    let ds = Dataset::open(&data_dir)?;
    let (frames, labels) = examples_of(&ds, None)?;
    let net = PilotNet::new(
        Architecture::default(),
        seed::derive(cfg.seed, "base/init"),
        &Device::Cpu,
    )?;
    let epochs = cfg.base.epochs.unwrap_or(cfg.train.epochs);
    let tcfg = TrainConfig {
        epochs,
        seed: seed::derive(cfg.seed, "base/train"),
        ..cfg.train
    };
    let report = train(
        &net,
        &Examples {
            frames: &frames,
            labels: &labels,
        },
        &tcfg,
        None,
        |s, n| ctx.stage(None, 0, Stage::Train, s as u64, n as u64),
    )?;
    let mut fisher_s = 0.0;
    let ewc = if cfg.algorithms.iter().any(|a| a.uses_ewc()) {
        let t = Instant::now();
        let (idx, _) = fisher_split(
            ds.len(),
            cfg.ewc.fisher_samples,
            seed::derive(cfg.seed, "base/fisher"),
        );
        let (f, l) = examples_of(&ds, Some(&idx))?;
        ctx.stage(None, 0, Stage::Fisher, 0, 1);
        let fisher = diagonal_fisher(&net, &f, &l, cfg.ewc.fisher)?;
        let mut e = Ewc::new(cfg.ewc.lambda, EwcMode::PerTask)?;
        e.consolidate(&net, fisher)?;
        fisher_s = t.elapsed().as_secs_f64();
        Some(e)
    } else {
        None
    };
    save_checkpoint(
        &bdir.join("model"),
        &net,
        ewc.as_ref(),
        serde_json::json!({"experiment": cfg.name, "iteration": 0, "samples": ds.len(),
            "epochs": epochs, "seed": cfg.seed}),
    )?;
    let t = Instant::now();
    let evals = evaluate(cfg, &ctx.tracks, &net, cfg.algorithms[0], 0, &|d, n| {
        ctx.stage(None, 0, Stage::Evaluate, d, n)
    })?;
    write_trajectories(&bdir.join("eval"), &evals)?;
    let eval_s = t.elapsed().as_secs_f64();
    let state = BaseState {
        result: BaseResult {
            samples: ds.len() as u64,
            epochs,
            validation_mse: report.validation_mse.last().copied().unwrap_or(f64::NAN),
            train_s: report.seconds,
            record_s,
            fisher_s,
            eval_s,
        },
        runs: evals.into_iter().map(|e| e.result).collect(),
    };
    write_json_atomic(&state_path, &state)?;
    let summary = finished_summary(&ctx.tracks, &state.runs);
    ctx.log(&format!(
        "base: {} samples, {epochs} epochs, val MSE {:.5}; record {record_s:.1} s, train {:.1} s, \
         Fisher {fisher_s:.1} s, eval {eval_s:.1} s; {summary}",
        state.result.samples, state.result.validation_mse, state.result.train_s
    ));
    ctx.progress(Progress::Done {
        algorithm: None,
        iteration: 0,
        summary,
        stopped: false,
    });
    Ok(state)
}

/// "train1 3/3, train2 1/3, test 0/3".
fn finished_counts(tracks: &[NamedTrack], runs: &[RunResult]) -> Vec<(String, u32, u32)> {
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

fn finished_summary(tracks: &[NamedTrack], runs: &[RunResult]) -> String {
    finished_counts(tracks, runs)
        .iter()
        .map(|(t, f, n)| format!("{t} {f}/{n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn load_state(ctx: &Ctx<'_>, a: Algorithm) -> Result<AlgorithmState> {
    let adir = ctx.dir.join("algorithms").join(a.as_str());
    let path = adir.join("state.json");
    let state = if path.is_file() {
        let s: AlgorithmState = read_json(&path)?;
        if s.algorithm != a {
            return Err(ImitationError::Dataset {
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

fn run_algorithm(ctx: &Ctx<'_>, a: Algorithm) -> Result<()> {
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
            run_iteration(ctx, a, i, &previous, &mut state)?;
            done_here += 1;
            let last = state.iterations.last().expect("just pushed");
            if ctx.cfg.stop_when_all_finished && last.all_finished {
                state.stopped = Some("all_finished".into());
            } else if i >= ctx.cfg.iterations {
                state.stopped = Some("max_iterations".into());
            }
        }
        let adir = ctx.dir.join("algorithms").join(a.as_str());
        std::fs::create_dir_all(&adir).map_err(io(&adir))?;
        write_json_atomic(&adir.join("state.json"), &state)?;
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

fn run_iteration(
    ctx: &Ctx<'_>,
    a: Algorithm,
    i: u32,
    previous: &[RunResult],
    state: &mut AlgorithmState,
) -> Result<()> {
    let cfg = ctx.cfg;
    let dir = ctx.dir;
    let final_dir = iteration_dir(dir, a, i);
    let work = final_dir.with_file_name(format!("iter-{i:02}.partial"));
    remove_dir(&work)?;
    std::fs::create_dir_all(&work).map_err(io(&work))?;
    let label = |what: &str| format!("{what}/{}/{i}", a.as_str());

    // The previous model, from disk (as a resumed run would have it).
    let ck = load_checkpoint(&model_path(dir, a, i - 1), &Device::Cpu)?;
    let net = ck.net;
    let beta = (a == Algorithm::Dagger).then(|| cfg.dagger.beta_decay.powi(i as i32));

    // Collect.
    let t = Instant::now();
    let data_dir = work.join("data");
    let mut writer = DatasetWriter::create(
        &data_dir,
        FrameShape {
            width: 200,
            height: 66,
            channels: 3,
        },
    )?;
    let collected = collect(
        cfg,
        &ctx.tracks,
        a,
        i,
        &net,
        beta.unwrap_or(0.0),
        previous,
        &mut writer,
        &|d, n| ctx.stage(Some(a), i, Stage::Collect, d, n),
    )?;
    drop(writer);
    let collect_s = t.elapsed().as_secs_f64();
    let new = Dataset::open(&data_dir)?;
    if let Some(s) = new
        .samples()
        .iter()
        .find(|s| !ctx.train_tracks().any(|t| t.stem == s.track))
    {
        return Err(ImitationError::Config(format!(
            "internal error: a sample from {} in {}",
            s.track,
            data_dir.display()
        )));
    }

    // The training set.
    let uses_ewc = a.uses_ewc();
    let (fisher_idx, train_idx) = if uses_ewc {
        fisher_split(
            new.len(),
            cfg.ewc.fisher_samples,
            seed::derive(cfg.seed, &label("fisher")),
        )
    } else {
        (Vec::new(), (0..new.len()).collect())
    };
    let (mut frames, mut labels) = examples_of(&new, Some(&train_idx))?;
    let mut kept_examples = 0u64;
    if a.aggregates() {
        for k in 0..i {
            let ds = Dataset::open(&dataset_dir(dir, a, k))?;
            let (f, l) = examples_of(&ds, None)?;
            frames.extend_from_slice(&f);
            labels.extend_from_slice(&l);
        }
        kept_examples = labels.len() as u64;
    }
    if a == Algorithm::EwcSdRehearsal {
        let res = state.reservoir.get_or_insert_with(|| {
            let mut r = Reservoir::new(cfg.rehearsal.capacity, seed::derive(cfg.seed, "rehearsal"));
            r.extend((0..ctx.base.result.samples as u32).map(|k| (0u32, k)));
            r
        });
        let mut by_iter: BTreeMap<u32, Vec<usize>> = BTreeMap::new();
        for &(it, k) in res.items() {
            by_iter.entry(it).or_default().push(k as usize);
        }
        for (it, idx) in by_iter {
            let ds = Dataset::open(&dataset_dir(dir, a, it))?;
            let (f, l) = examples_of(&ds, Some(&idx))?;
            frames.extend_from_slice(&f);
            labels.extend_from_slice(&l);
        }
    }

    // The EWC state to train under.
    let mut ewc = if uses_ewc {
        let mut e = ck.ewc.ok_or_else(|| ImitationError::Dataset {
            path: model_path(dir, a, i - 1),
            reason: "checkpoint has no EWC state".into(),
        })?;
        e.lambda = cfg.ewc.lambda;
        if a == Algorithm::EwcSdOnline && i == 1 {
            // The base checkpoint holds the base task's Fisher as a per-task anchor.
            let mut online = Ewc::new(
                cfg.ewc.lambda,
                EwcMode::Online {
                    gamma: cfg.ewc.online_gamma,
                },
            )?;
            for anchor in e.anchors {
                online.consolidate(&net, anchor.fisher)?;
            }
            e = online;
        }
        Some(e)
    } else {
        None
    };

    // Train.
    let epochs = if a.aggregates() {
        cfg.aggregate.epochs
    } else {
        cfg.train.epochs
    };
    let tcfg = TrainConfig {
        epochs,
        seed: seed::derive(cfg.seed, &label("train")),
        ..cfg.train
    };
    let report = train(
        &net,
        &Examples {
            frames: &frames,
            labels: &labels,
        },
        &tcfg,
        ewc.as_ref(),
        |s, n| ctx.stage(Some(a), i, Stage::Train, s as u64, n as u64),
    )?;
    drop(frames);

    // Consolidate.
    let mut fisher_s = 0.0;
    if let Some(e) = ewc.as_mut() {
        let t = Instant::now();
        ctx.stage(Some(a), i, Stage::Fisher, 0, 1);
        let (f, l) = examples_of(&new, Some(&fisher_idx))?;
        let fisher = diagonal_fisher(&net, &f, &l, cfg.ewc.fisher)?;
        e.consolidate(&net, fisher)?;
        fisher_s = t.elapsed().as_secs_f64();
    }
    if let Some(res) = state.reservoir.as_mut() {
        res.extend((0..new.len() as u32).map(|k| (i, k)));
        kept_examples = res.items().len() as u64;
    }

    // Forgetting: MSE on this iteration's data and on the previous one's.
    let current_data_mse = mse_on(&net, &new)?;
    let previous_data_mse = mse_on(&net, &Dataset::open(&dataset_dir(dir, a, i - 1))?)?;
    save_checkpoint(
        &work.join("model"),
        &net,
        ewc.as_ref(),
        serde_json::json!({"experiment": cfg.name, "algorithm": a.as_str(), "iteration": i,
            "epochs": epochs, "train_examples": report.train_examples, "seed": cfg.seed}),
    )?;

    // Evaluate.
    let t = Instant::now();
    let evals = evaluate(cfg, &ctx.tracks, &net, a, i, &|d, n| {
        ctx.stage(Some(a), i, Stage::Evaluate, d, n)
    })?;
    write_trajectories(&work.join("eval"), &evals)?;
    let eval_s = t.elapsed().as_secs_f64();
    let runs: Vec<RunResult> = evals.into_iter().map(|e| e.result).collect();
    let finished = finished_counts(&ctx.tracks, &runs);
    let all_finished = runs.iter().all(|r| r.finished);

    remove_dir(&final_dir)?;
    std::fs::rename(&work, &final_dir).map_err(io(&final_dir))?;
    let frame_bytes = (FRAME_BYTES + 4) as u64;
    state.iterations.push(IterationResult {
        algorithm: a,
        iteration: i,
        phase: collected.phase,
        samples: collected.samples,
        collection_runs: collected.runs,
        collection_simulated_s: collected.simulated_s,
        train_examples: report.train_examples,
        validation_examples: report.validation_examples,
        epochs,
        validation_mse: report.validation_mse.last().copied().unwrap_or(f64::NAN),
        current_data_mse,
        previous_data_mse,
        kept_examples,
        kept_bytes: kept_examples * frame_bytes,
        ewc_bytes: ewc.as_ref().map_or(0, |e| e.bytes() as u64),
        beta,
        finished,
        all_finished,
        timing: Timing {
            collect_s,
            train_s: report.seconds,
            fisher_s,
            eval_s,
        },
    });
    state.runs.extend(runs);
    state.iteration = i;
    Ok(())
}
