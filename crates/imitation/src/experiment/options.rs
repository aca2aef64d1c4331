//! How an experiment runs: whole or by parts, fresh or resumed, and the progress it
//! reports.

use super::config::Algorithm;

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
    /// the state on disk is then exactly that of a run killed between iterations). With
    /// 0 the call still makes what comes before the algorithms' iterations: the base
    /// model and iteration 1's shared collection.
    pub stop_after: Option<u32>,
    /// Which part of the experiment this call runs.
    pub part: Part,
}

/// A part of an experiment, run on its own (a sweep's job): several processes may run
/// different parts of one folder at the same time, each holding its part's lock, and
/// the folder ends exactly as if one process had run it all.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Part {
    /// The base model, then every algorithm: the whole experiment, one writer.
    #[default]
    All,
    /// The base model only.
    Base,
    /// One algorithm's iterations; the base model must be complete.
    Algorithm(Algorithm),
}

impl Part {
    /// `"the base model"`, `"algorithm ewc_sd"`.
    pub fn describe(self) -> String {
        match self {
            Part::All => "the whole experiment".into(),
            Part::Base => "the base model".into(),
            Part::Algorithm(a) => format!("algorithm {}", a.as_str()),
        }
    }
}

/// Whether to start afresh or continue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// A new experiment into an empty (or missing) folder.
    Fresh,
    /// Continue the experiment in the folder.
    Resume,
}
