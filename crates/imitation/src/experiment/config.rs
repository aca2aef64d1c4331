//! The experiment configuration: a TOML file (presets in `assets/experiments/`), every
//! section optional but `[tracks]`, with the thesis's numbers as defaults.
//!
//! ```toml
//! name = "paper"
//! seed = 20180423
//! iterations = 10                # at most; an algorithm stops early once it finishes all
//! stop_when_all_finished = true  # tracks in all runs
//! algorithms = ["naive", "safedagger", "ewc_sd", "ewc_sd_rehearsal", "dagger", "ewc_sd_online"]
//!
//! [tracks]                       # paths relative to this file
//! train = ["../../tracks/train1.toml", "../../tracks/train2.toml"]
//! test = "../../tracks/test.toml"  # evaluated on, never collected on
//!
//! [base]        samples = 901, track = 0 (index into train), coverage = "lap" | "start"
//! [collection]  budget = 450 new samples per iteration, max_runs, phase-two settings,
//!               safety = "supervisor" (time to line crossing) | "rule" (SafeDAgger's
//!               tau rule) | "classifier" (SafeDAgger's learned safety policy)
//! [evaluation]  runs = 3 per track, takeovers = true (a supervised run per run),
//!               extra_tracks = [] (evaluated only: own columns, no stopping rule)
//! [train]       the policy's TrainConfig (epochs 28, batch 50, lr 1e-4, l2 1e-4, ...); no
//!               seed: each training's derives from `seed` (a `train.seed` is refused)
//! [aggregate]   epochs = 75 for SafeDAGGER and DAgger (they retrain on all data)
//! [ewc]         lambda 5000, fisher_samples 80, fisher "empirical" | "output", online_gamma 0.9
//! [rehearsal]   capacity 23
//! [dagger]      beta_decay 0.5 (beta_i = beta_decay^i: expert share of iteration i)
//! [safety]      the takeover rule (see `safety`)
//! [expert]      kind = "human" (the joystick driver, lanekeep_sim::Human) | "pure_pursuit"
//! [world]       kind = "varied" (VBS3-like country, lanekeep_render::World) | "clean"
//! [sim] [camera] backend = "auto"
//! ```

use std::path::{Path, PathBuf};

use lanekeep_policy::{
    DEFAULT_CAPACITY, DEFAULT_FISHER_SAMPLES, DEFAULT_LAMBDA, FisherKind, TrainConfig,
};
use lanekeep_render::{Backend, CameraConfig, SceneConfig, World};
use lanekeep_sim::{ExpertConfig, SimConfig};
use serde::{Deserialize, Serialize};

use crate::error::{ImitationError, Result};
use crate::safety::{Criterion, SafetyConfig};

/// The algorithms compared, all starting from one base model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// Fine-tunes on the new data only, unprotected.
    Naive,
    /// Aggregates all data and retrains (the thesis's baseline).
    Safedagger,
    /// New data only, protected by EWC (the thesis's contribution).
    EwcSd,
    /// EWC-SD plus a reservoir of earlier examples.
    EwcSdRehearsal,
    /// EWC-SD with one running Fisher (online EWC).
    EwcSdOnline,
    /// DAgger: a beta-mixture of expert and policy drives, every frame labelled, all data
    /// aggregated.
    Dagger,
}

impl Algorithm {
    /// All algorithms, in report order.
    pub const ALL: [Algorithm; 6] = [
        Algorithm::Naive,
        Algorithm::Safedagger,
        Algorithm::EwcSd,
        Algorithm::EwcSdRehearsal,
        Algorithm::Dagger,
        Algorithm::EwcSdOnline,
    ];

    /// The snake_case name used in configs, folders and results.
    pub fn as_str(self) -> &'static str {
        match self {
            Algorithm::Naive => "naive",
            Algorithm::Safedagger => "safedagger",
            Algorithm::EwcSd => "ewc_sd",
            Algorithm::EwcSdRehearsal => "ewc_sd_rehearsal",
            Algorithm::EwcSdOnline => "ewc_sd_online",
            Algorithm::Dagger => "dagger",
        }
    }

    /// The name the thesis uses.
    pub fn label(self) -> &'static str {
        match self {
            Algorithm::Naive => "Naive",
            Algorithm::Safedagger => "SafeDAGGER",
            Algorithm::EwcSd => "EWC-SD",
            Algorithm::EwcSdRehearsal => "EWC-SD + rehearsal",
            Algorithm::EwcSdOnline => "EWC-SD (online EWC)",
            Algorithm::Dagger => "DAgger",
        }
    }

    /// Whether it trains on all data gathered so far.
    pub fn aggregates(self) -> bool {
        matches!(self, Algorithm::Safedagger | Algorithm::Dagger)
    }

    /// Whether its iteration 1 collects the data every SafeDAgger-style algorithm
    /// collects then: the one base model under the supervisor, as in the thesis (DAgger
    /// drives its own beta-mixture). The experiment collects that data once and gives
    /// each of them a copy.
    pub fn shares_first_collection(self) -> bool {
        self != Algorithm::Dagger
    }

    /// Whether it trains with an EWC penalty.
    pub fn uses_ewc(self) -> bool {
        matches!(
            self,
            Algorithm::EwcSd | Algorithm::EwcSdRehearsal | Algorithm::EwcSdOnline
        )
    }
}

/// Which tracks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TracksConfig {
    /// Training tracks: data is collected here.
    pub train: Vec<PathBuf>,
    /// The test track: evaluated on, never collected on.
    pub test: PathBuf,
}

/// Where along the base track the expert's demonstrations are kept.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coverage {
    /// Evenly spread over one whole lap (one decision in about 1.9 for 901 samples on
    /// train1): the thesis's expert drove "around the first training track".
    #[default]
    Lap,
    /// Every decision from the start until there are enough (901 samples: the first
    /// ~1,000 m of train1's 1,925).
    Start,
}

/// The base model's data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaseConfig {
    /// Expert samples recorded (the thesis's 901).
    pub samples: u64,
    /// Index into `tracks.train` of the track they come from.
    pub track: usize,
    /// Epochs of the base model's behaviour cloning (default: `train.epochs`).
    pub epochs: Option<usize>,
    /// Where along the track the samples are kept.
    pub coverage: Coverage,
}

impl Default for BaseConfig {
    fn default() -> Self {
        Self {
            samples: 901,
            track: 0,
            epochs: None,
            coverage: Coverage::Lap,
        }
    }
}

/// Who decides, while collecting, that the policy is about to go wrong (the lane and
/// heading limits of `[safety]` apply in every mode).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SafetyMode {
    /// The thesis's stand-in for its human: the expert takes over when the car is about
    /// to cross a lane line (time to line crossing under `safety.ttc_s`).
    #[default]
    Supervisor,
    /// The original SafeDAgger's safety policy, asking the expert: the policy disagreeing
    /// with the expert by more than `safety.tau` for `safety.k` decisions.
    Rule,
    /// The original SafeDAgger's learned safety classifier predicts that disagreement
    /// from the frame alone. One is trained after every policy.
    Classifier,
}

impl SafetyMode {
    /// The criterion collection runs use.
    pub fn criterion(self) -> Criterion {
        match self {
            SafetyMode::Supervisor => Criterion::Supervisor,
            SafetyMode::Rule => Criterion::Disagreement,
            SafetyMode::Classifier => Criterion::Classifier,
        }
    }

    /// The criterion the evaluation's takeover counts use: the collection's, with the
    /// classifier's mode counted by the rule it learns.
    pub fn evaluation_criterion(self) -> Criterion {
        match self {
            SafetyMode::Classifier => Criterion::Disagreement,
            m => m.criterion(),
        }
    }
}

/// How each iteration's data is gathered.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CollectionConfig {
    /// The supervisor, SafeDAgger's rule or its learned classifier (evaluation's
    /// takeover counts use the supervisor or the rule, see
    /// [`SafetyMode::evaluation_criterion`]).
    pub safety: SafetyMode,
    /// The classifier's output above which it calls the policy unsafe.
    pub classifier_threshold: f64,
    /// New samples per iteration (the thesis had 418-491).
    pub budget: u64,
    /// Runs tried at most per iteration before training on what there is.
    pub max_runs: u32,
    /// Phase two: start this far before a chosen curve's apex, metres.
    pub lead_m: f64,
    /// Phase two: stop this far past the apex, metres.
    pub after_m: f64,
    /// Phase two: how many of the most similar curves to cycle through.
    pub stretches: usize,
    /// Phase two: chance per decision that a steering pulse starts.
    pub perturb_rate: f64,
    /// Phase two: pulse size, command units.
    pub perturb_amplitude: f64,
    /// Phase two: pulse length, decisions.
    pub perturb_length: u32,
}

impl Default for CollectionConfig {
    fn default() -> Self {
        Self {
            safety: SafetyMode::Supervisor,
            classifier_threshold: 0.5,
            budget: 450,
            max_runs: 30,
            lead_m: 40.0,
            after_m: 60.0,
            stretches: 3,
            perturb_rate: 0.15,
            perturb_amplitude: 0.35,
            perturb_length: 3,
        }
    }
}

/// The evaluation protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Runs per track per iteration (seeded perturbations differ per run).
    pub runs: u32,
    /// Also drive each run under the supervisor (or SafeDAgger's rule, see
    /// [`SafetyMode::evaluation_criterion`]) and count the expert's takeovers needed
    /// to get through the whole track.
    pub takeovers: bool,
    /// More tracks driven in every evaluation round and reported in their own columns,
    /// but never collected on and never part of the stopping rule or the headline (held-out
    /// generalisation tracks; paths relative to the config file).
    pub extra_tracks: Vec<PathBuf>,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            runs: 3,
            takeovers: true,
            extra_tracks: Vec::new(),
        }
    }
}

/// Retraining on aggregated data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AggregateConfig {
    /// Epochs for SafeDAGGER and DAgger (the thesis's 75).
    pub epochs: usize,
}

impl Default for AggregateConfig {
    fn default() -> Self {
        Self { epochs: 75 }
    }
}

/// EWC settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EwcConfig {
    /// Strength.
    pub lambda: f64,
    /// Examples set aside per iteration for its Fisher (never trained on).
    pub fisher_samples: usize,
    /// Which diagonal Fisher. The thesis does not say; with its lambda = 5000 the
    /// empirical Fisher (squared loss gradients of labelled held-out examples, which the
    /// thesis keeps) is the default: with the output-gradient one the penalty was 15-34 %
    /// of the loss on the training tracks, blocking the new data's fit and the
    /// training-track finishes (docs/protocol.md, issue 9).
    pub fisher: FisherKind,
    /// Online EWC's decay of the old Fisher.
    pub online_gamma: f64,
}

impl Default for EwcConfig {
    fn default() -> Self {
        Self {
            lambda: DEFAULT_LAMBDA,
            fisher_samples: DEFAULT_FISHER_SAMPLES,
            // The thesis's protocol (see `EwcConfig::fisher`).
            fisher: FisherKind::Empirical,
            online_gamma: 0.9,
        }
    }
}

/// Rehearsal settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RehearsalConfig {
    /// Reservoir size (the thesis's 23).
    pub capacity: usize,
}

impl Default for RehearsalConfig {
    fn default() -> Self {
        Self {
            capacity: DEFAULT_CAPACITY,
        }
    }
}

/// DAgger's mixture schedule.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaggerConfig {
    /// Iteration `i` lets the expert steer each decision with probability
    /// `beta_decay^i` (Ross et al.'s `beta_i = p^(i-1)`, the base model being `i = 1`).
    pub beta_decay: f64,
}

impl Default for DaggerConfig {
    fn default() -> Self {
        Self { beta_decay: 0.5 }
    }
}

fn default_seed() -> u64 {
    lanekeep_seed::THESIS_SEED
}
fn default_iterations() -> u32 {
    10
}
fn yes() -> bool {
    true
}
fn default_algorithms() -> Vec<Algorithm> {
    Algorithm::ALL.to_vec()
}

/// A whole experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// A name for reports.
    #[serde(default)]
    pub name: String,
    /// The one seed every stream derives from.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Iterations at most.
    #[serde(default = "default_iterations")]
    pub iterations: u32,
    /// Stop an algorithm once its model finishes every track in every run. Always true:
    /// then neither collection phase has anything to collect, so validation refuses false
    /// rather than let it look as if the iterations went on.
    #[serde(default = "yes")]
    pub stop_when_all_finished: bool,
    /// The algorithms, in this order in reports.
    #[serde(default = "default_algorithms")]
    pub algorithms: Vec<Algorithm>,
    /// Tracks.
    pub tracks: TracksConfig,
    /// The base model's data.
    #[serde(default)]
    pub base: BaseConfig,
    /// Collection.
    #[serde(default)]
    pub collection: CollectionConfig,
    /// Evaluation.
    #[serde(default)]
    pub evaluation: EvalConfig,
    /// Training (the base model and the new-data algorithms).
    #[serde(default)]
    pub train: TrainConfig,
    /// Retraining on aggregated data.
    #[serde(default)]
    pub aggregate: AggregateConfig,
    /// EWC.
    #[serde(default)]
    pub ewc: EwcConfig,
    /// Rehearsal.
    #[serde(default)]
    pub rehearsal: RehearsalConfig,
    /// DAgger.
    #[serde(default)]
    pub dagger: DaggerConfig,
    /// The expert's takeover rule.
    #[serde(default)]
    pub safety: SafetyConfig,
    /// The expert who takes over and labels the data: the human-like joystick driver by
    /// default, or the bare pure-pursuit controller (a saved config without this section
    /// was written before the human model and reads as pure pursuit, see
    /// [`Self::load_saved`]).
    #[serde(default)]
    pub expert: ExpertConfig,
    /// Simulator.
    #[serde(default)]
    pub sim: SimConfig,
    /// Camera.
    #[serde(default)]
    pub camera: CameraConfig,
    /// The world the camera sees: the varied, VBS3-like one by default, or the clean one
    /// (a saved config without this section was written before the varied world and
    /// reads as clean, see [`Self::load_saved`]).
    #[serde(default)]
    pub world: SceneConfig,
    /// Graphics backend (frames, and so policy runs, differ slightly between them).
    #[serde(default)]
    pub backend: Backend,
}

/// The presets shipped in `assets/experiments/`.
pub const PRESETS: [(&str, &str); 5] = [
    (
        "quick",
        include_str!("../../../../assets/experiments/quick.toml"),
    ),
    (
        "paper",
        include_str!("../../../../assets/experiments/paper.toml"),
    ),
    (
        "paper-plus",
        include_str!("../../../../assets/experiments/paper-plus.toml"),
    ),
    (
        "extrapolation",
        include_str!("../../../../assets/experiments/extrapolation.toml"),
    ),
    (
        "tiny",
        include_str!("../../../../assets/experiments/tiny.toml"),
    ),
];

impl ExperimentConfig {
    /// Parses `text` (from `path`, which names errors), resolves the track paths against
    /// `base_dir`, and validates.
    pub fn from_toml_str(text: &str, path: &Path, base_dir: &Path) -> Result<Self> {
        // Fields the experiment derives are refused by name, not ignored; text that is no
        // TOML table gets the typed parse's error below.
        if let Ok(table) = toml::from_str::<toml::Table>(text) {
            super::validate::refuse_derived(&table).map_err(|issue| issue.at(path))?;
        }
        let mut cfg: ExperimentConfig =
            toml::from_str(text).map_err(|e| ImitationError::Parse {
                path: path.to_path_buf(),
                reason: format!("not a valid experiment config: {e}"),
            })?;
        // Absolute, so that the config saved beside the results resolves the same tracks
        // when the experiment is resumed from another folder.
        let resolve = |p: &PathBuf| {
            let joined = if p.is_absolute() {
                p.clone()
            } else {
                base_dir.join(p)
            };
            lexically_normal(&std::path::absolute(&joined).unwrap_or(joined))
        };
        cfg.tracks.train = cfg.tracks.train.iter().map(resolve).collect();
        cfg.tracks.test = resolve(&cfg.tracks.test);
        cfg.evaluation.extra_tracks = cfg.evaluation.extra_tracks.iter().map(resolve).collect();
        cfg.validate().map_err(|issue| issue.at(path))?;
        Ok(cfg)
    }

    /// Loads a config file; track paths are relative to its folder.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::fsutil::read_text(path, crate::fsutil::MAX_CONFIG_BYTES)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_toml_str(&text, path, dir)
    }

    /// Loads the config an experiment folder saved beside its results
    /// ([`ExperimentDir::config`](super::ExperimentDir::config)), as [`Self::load`] does a
    /// user's, except that the fields the experiment derives are dropped, not refused
    /// (earlier lanekeeps wrote a `[train] seed` there that they never read), and a config
    /// saved before the human expert existed reads as the pure-pursuit expert it ran with.
    pub fn load_saved(path: &Path) -> Result<Self> {
        let text = crate::fsutil::read_text(path, crate::fsutil::MAX_CONFIG_BYTES)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut table = toml::from_str::<toml::Table>(&text).ok();
        // Both run (`|`, not `||`): a folder may need either or both.
        let dropped = table
            .as_mut()
            .is_some_and(|t| super::validate::drop_derived(t) | super::validate::fill_legacy(t));
        let text = match table {
            Some(t) if dropped => toml::to_string(&t).map_err(|e| ImitationError::Parse {
                path: path.to_path_buf(),
                reason: format!("cannot rewrite the saved config: {e}"),
            })?,
            _ => text,
        };
        Self::from_toml_str(&text, path, dir)
    }

    /// A preset by name, its tracks resolved inside `repo` (the folder holding `assets/`).
    pub fn preset(name: &str, repo: &Path) -> Result<Self> {
        let (_, text) = PRESETS.iter().find(|(n, _)| *n == name).ok_or_else(|| {
            ImitationError::setting(
                "preset",
                format!(
                    "no preset named {name:?} (have: {})",
                    PRESETS.map(|(n, _)| n).join(", ")
                ),
            )
        })?;
        let dir = repo.join("assets/experiments");
        Self::from_toml_str(text, &dir.join(format!("{name}.toml")), &dir)
    }

    /// What the experiment's camera sees, and how.
    pub fn sight(&self) -> crate::renderers::Sight<'_> {
        crate::renderers::Sight {
            camera: &self.camera,
            world: &self.world,
            backend: self.backend,
        }
    }

    /// The `clean` variant of this experiment: the task as lanekeep had it before the
    /// human-like expert, the steering lag and the varied world (the bare pure-pursuit
    /// expert, wheels that head for the command at once, one asphalt and one grass on flat
    /// ground), so that every figure taken then can be rerun.
    pub fn clean(mut self) -> Self {
        self.world.kind = World::Clean;
        self.world.relief_m = 0.0;
        self.expert = ExpertConfig {
            kind: lanekeep_sim::ExpertKind::PurePursuit,
            ..self.expert
        };
        self.sim.vehicle.steer_lag_s = 0.0;
        if !self.name.ends_with("-clean") {
            self.name.push_str("-clean");
        }
        self
    }

    /// Training tracks, the test track, then the extra evaluation tracks.
    pub fn track_paths(&self) -> Vec<PathBuf> {
        let mut v = self.tracks.train.clone();
        v.push(self.tracks.test.clone());
        v.extend(self.evaluation.extra_tracks.iter().cloned());
        v
    }

    /// What the base model depends on: the config without the fields that only the
    /// algorithms' iterations read (the name, the iteration limit and stopping rule,
    /// collection's budget and phase two, aggregation, EWC's lambda and online decay,
    /// rehearsal, DAgger). Experiments with equal keys build the same base model, bit for
    /// bit, so a sweep builds it once for all of them. `base.rs` is what this must match:
    /// a field it reads must stay in the key.
    pub fn base_key(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or(serde_json::Value::Null);
        if let Some(o) = v.as_object_mut() {
            for k in [
                "name",
                "iterations",
                "stop_when_all_finished",
                "aggregate",
                "rehearsal",
                "dagger",
            ] {
                o.remove(k);
            }
            if let Some(c) = o.get_mut("collection").and_then(|c| c.as_object_mut()) {
                c.retain(|k, _| k == "safety" || k == "classifier_threshold");
            }
            if let Some(e) = o.get_mut("ewc").and_then(|e| e.as_object_mut()) {
                e.retain(|k, _| k == "fisher" || k == "fisher_samples");
            }
        }
        v
    }

    /// The resolved config as TOML (what is saved beside the results).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot serialise the config: {e}\n"))
    }
}

/// `p` with `.` and `..` components resolved lexically (`/a/b/../c` is `/a/c`), so that
/// saved configs and reports show plain paths.
fn lexically_normal(p: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    out.push(c);
                }
            }
            other => out.push(other),
        }
    }
    out
}

/// A track's name in results: its file stem.
pub fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| p.display().to_string())
}
