//! `lanekeep experiment`: the thesis's whole study, run by itself.
//!
//! One base model (behaviour cloning on the expert's demonstrations from training track
//! 1), then for every algorithm up to N iterations of: collect new data with the previous
//! model at the wheel ([`collect`]), train (naive fine-tuning on the new data, SafeDAGGER's
//! and DAgger's retraining on all data, EWC-SD's penalty on the new data, rehearsal with a
//! reservoir; see [`config::Algorithm`]), and the evaluation round
//! ([`workers::evaluate`]: each track driven `runs` times, plus the takeovers needed).
//! Results land in `results.json` ([`results`]); the folder's layout is [`layout`] and how
//! resuming works is described in [`runner`].

mod base;
pub mod collect;
pub mod config;
mod identity;
mod iteration;
mod kept;
pub mod layout;
mod options;
pub mod results;
pub mod runner;
mod shared;
pub mod split;
pub mod validate;
pub mod workers;

pub use config::{Algorithm, Coverage, ExperimentConfig, PRESETS, SafetyMode};
pub use layout::{ExperimentDir, StageDir};
pub use results::{AlgorithmState, BaseResult, IterationResult, Phase, Results, RunResult, Timing};
pub use runner::{
    Mode, Part, Progress, RESULTS_FORMAT, RunOptions, Stage, load_tracks, plan_experiment,
    run_experiment,
};
pub use split::Split;
pub use validate::ConfigIssue;
