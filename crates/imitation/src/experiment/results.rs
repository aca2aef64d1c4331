//! What an experiment produces: `results.json` and each algorithm's persisted state.

use serde::{Deserialize, Serialize};

use super::config::Algorithm;

/// One evaluation run: the fields of `lanekeep drive`'s `runs.json` plus the algorithm
/// and the iteration (0 is the base model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// Algorithm.
    pub algorithm: Algorithm,
    /// Iteration (0: the base model).
    pub iteration: u32,
    /// Track file stem.
    pub track: String,
    /// Whether it is the test track.
    pub test_track: bool,
    /// Whether it is an extra evaluation track (never collected on, not in the stopping
    /// rule or the headline).
    #[serde(default)]
    pub extra_track: bool,
    /// Run number, 1-based.
    pub run: u32,
    /// The run's seed.
    pub seed: u64,
    /// Odometer metres until the run ended (the thesis's metric).
    pub distance_m: f64,
    /// Route progress, metres of arc length.
    pub progress_m: f64,
    /// The track's length.
    pub track_length_m: f64,
    /// Reached the target.
    pub finished: bool,
    /// `finished`, `off_road`, `opposite_lane` or `timeout`.
    pub end: String,
    /// Arc length where it ended.
    pub end_s_m: f64,
    /// World x where it ended.
    pub end_x_m: f64,
    /// World y where it ended.
    pub end_y_m: f64,
    /// Simulated seconds.
    pub duration_s: f64,
    /// Largest |lateral offset| from the right-lane centre.
    pub max_abs_lateral_m: f64,
    /// Mean |lateral offset|.
    pub mean_abs_lateral_m: f64,
    /// Expert takeovers needed to get through the whole track under the safety rule
    /// (`None` when `evaluation.takeovers` is off).
    pub takeovers: Option<u32>,
    /// Arc lengths where those takeovers happened.
    #[serde(default)]
    pub takeover_s_m: Vec<f64>,
}

/// Which collection phase gathered an iteration's data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    /// The model failed a training track: the expert took over where it failed.
    FailingTrainingTracks,
    /// It finished the training tracks but not the test track: training-track curves
    /// like the failure, with steering perturbations.
    SimilarStretches,
}

/// Wall-clock seconds of one iteration's stages (the only machine-dependent figures).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Collecting the new data.
    pub collect_s: f64,
    /// Training.
    pub train_s: f64,
    /// Computing the Fisher (EWC algorithms).
    pub fisher_s: f64,
    /// The evaluation round.
    pub eval_s: f64,
    /// Whether the data is iteration 1's shared collection (see
    /// [`super::Algorithm::shares_first_collection`]): it was collected once, and
    /// `collect_s` is that one collection's time, quoted by every algorithm that shares
    /// it (count it once in a sum of wall times).
    #[serde(default)]
    pub collect_shared: bool,
}

/// One algorithm's iteration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationResult {
    /// Algorithm.
    pub algorithm: Algorithm,
    /// Iteration, 1-based.
    pub iteration: u32,
    /// Where the data came from.
    pub phase: Phase,
    /// New samples collected (the thesis's table 4.6).
    pub samples: u64,
    /// Runs driven to collect them.
    pub collection_runs: u32,
    /// Simulated seconds driven to collect them.
    pub collection_simulated_s: f64,
    /// Examples trained on (after the validation split and the Fisher set).
    pub train_examples: usize,
    /// Examples of the training set's validation split.
    pub validation_examples: usize,
    /// Epochs trained.
    pub epochs: usize,
    /// Validation MSE after the last epoch (the thesis's table 4.5, left), on held-out
    /// examples never trained on.
    pub validation_mse: f64,
    /// Mean EWC penalty per epoch (EWC algorithms; empty otherwise).
    #[serde(default)]
    pub ewc_penalty: Vec<f64>,
    /// The penalty's share of the mean training loss per epoch.
    #[serde(default)]
    pub ewc_penalty_share: Vec<f64>,
    /// MSE on all of this iteration's new data.
    pub current_data_mse: f64,
    /// MSE on the previous iteration's held-out validation examples (the base data's for
    /// iteration 1; table 4.5, right): how much was forgotten.
    pub previous_data_mse: f64,
    /// Examples the algorithm must keep for its next iterations.
    pub kept_examples: u64,
    /// Bytes of those examples (frames and labels).
    pub kept_bytes: u64,
    /// Bytes of EWC state (Fishers and anchors).
    pub ewc_bytes: u64,
    /// Expert share of DAgger's mixture this iteration.
    pub beta: Option<f64>,
    /// With `collection.safety = "classifier"`: the share of training frames on which the
    /// new policy was more than `tau` off (the classifier's positive class).
    #[serde(default)]
    pub classifier_unsafe_share: Option<f64>,
    /// Evaluation: runs finished / runs, per track, training tracks first.
    pub finished: Vec<(String, u32, u32)>,
    /// Whether every run on every training track and the test track finished (extra
    /// tracks do not count).
    pub all_finished: bool,
    /// Wall-clock time per stage.
    pub timing: Timing,
}

/// The base model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaseResult {
    /// Expert samples it learnt from.
    pub samples: u64,
    /// Epochs.
    pub epochs: usize,
    /// Validation MSE after the last epoch.
    pub validation_mse: f64,
    /// Training seconds.
    pub train_s: f64,
    /// Recording seconds.
    pub record_s: f64,
    /// Fisher seconds (when an EWC algorithm runs).
    pub fisher_s: f64,
    /// Evaluation seconds.
    pub eval_s: f64,
}

/// `results.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Results {
    /// Format tag.
    pub format: String,
    /// The experiment's name.
    pub name: String,
    /// The seed.
    pub seed: u64,
    /// The render adapter the evaluation ran on (frames, and so runs, depend on it).
    pub adapter: String,
    /// Algorithms in report order.
    pub algorithms: Vec<Algorithm>,
    /// Training track stems, then the test track's.
    pub tracks: Vec<String>,
    /// Extra evaluation tracks' stems (evaluated only).
    #[serde(default)]
    pub extra_tracks: Vec<String>,
    /// The base model.
    pub base: Option<BaseResult>,
    /// Every evaluation run (iteration 0 once per algorithm: the shared base model).
    pub runs: Vec<RunResult>,
    /// Every algorithm's iterations.
    pub iterations: Vec<IterationResult>,
    /// Algorithms that stopped, and why (`all_finished` or `max_iterations`).
    pub stopped: Vec<(Algorithm, String)>,
}

/// What an algorithm needs to continue: written atomically after each iteration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlgorithmState {
    /// Algorithm.
    pub algorithm: Algorithm,
    /// Iterations completed.
    pub iteration: u32,
    /// Stopped (all finished or out of iterations).
    pub stopped: Option<String>,
    /// Its iterations so far.
    pub iterations: Vec<IterationResult>,
    /// Its evaluation runs so far (iteration 1 onwards).
    pub runs: Vec<RunResult>,
    /// Rehearsal reservoir of (iteration, index) references into the datasets.
    pub reservoir: Option<lanekeep_policy::Reservoir<(u32, u32)>>,
}
