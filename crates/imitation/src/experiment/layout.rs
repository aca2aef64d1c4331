//! The layout of an experiment folder, in one place: the runner writes through
//! [`ExperimentDir`], the report reads through it, and nothing else spells a path.
//!
//! ```text
//! .lanekeep.lock               held by the one process writing the folder, or shared by
//!                              a sweep's jobs, each running one part under its own lock:
//! base.lock                    the job building the base model
//! algorithms/<name>.lock       the job running that algorithm
//! results.json.lock            writers of results.json take turns through it
//! config.toml                  the resolved config (track paths absolute)
//! identity.json                that config and the program's version, checked on resume
//! results.json                 every run and iteration so far (rewritten after each)
//! log.txt                      one line per stage, with wall times
//! base/                        a stage folder (below) for the base model, and state.json,
//!                              written last: the base is complete
//! shared-iter-01/              iteration 1's collection, made once for every SafeDAgger-
//!                              style algorithm (they collect the same data with the one
//!                              base model): data/ and state.json, written last; each
//!                              algorithm's iter-01/data/ is a copy
//! shared-iter-01.lock          the process collecting it, while the others wait
//! algorithms/<name>/iter-NN/   a stage folder per iteration (built as iter-NN.partial/)
//! algorithms/<name>/state.json what the algorithm needs to continue
//! report/                      what `lanekeep report` writes
//! ```
//!
//! A stage folder holds `data/` (its dataset), `split.json`, `model.{safetensors,json}`,
//! `train.json`, `safety.*` (the classifier, when one is used) and `eval/<track>-run<r>.csv`
//! (the evaluation trajectories, in [`lanekeep_sim::trajectory_csv`]'s format).

use std::path::{Path, PathBuf};

use super::config::Algorithm;

/// The identity file's name.
pub const IDENTITY: &str = "identity.json";

/// An experiment folder.
#[derive(Debug, Clone, Copy)]
pub struct ExperimentDir<'a>(pub &'a Path);

impl<'a> ExperimentDir<'a> {
    /// The folder itself.
    pub fn root(self) -> &'a Path {
        self.0
    }

    /// `config.toml`.
    pub fn config(self) -> PathBuf {
        self.0.join("config.toml")
    }

    /// `identity.json`.
    pub fn identity(self) -> PathBuf {
        self.0.join(IDENTITY)
    }

    /// `results.json`.
    pub fn results(self) -> PathBuf {
        self.0.join("results.json")
    }

    /// `results.json.lock`: writers of results.json take turns through it.
    pub fn results_lock(self) -> PathBuf {
        self.0.join("results.json.lock")
    }

    /// `base.lock`: held by the process building the base model as a part of its own.
    pub fn base_lock(self) -> PathBuf {
        self.0.join("base.lock")
    }

    /// `algorithms/<name>.lock`: held by the process running algorithm `a` as a part
    /// of its own.
    pub fn algorithm_lock(self, a: Algorithm) -> PathBuf {
        self.0
            .join("algorithms")
            .join(format!("{}.lock", a.as_str()))
    }

    /// `log.txt`.
    pub fn log(self) -> PathBuf {
        self.0.join("log.txt")
    }

    /// `report/`.
    pub fn report(self) -> PathBuf {
        self.0.join("report")
    }

    /// `base/`.
    pub fn base(self) -> PathBuf {
        self.0.join("base")
    }

    /// `base/state.json`.
    pub fn base_state(self) -> PathBuf {
        self.base().join("state.json")
    }

    /// `shared-iter-01/`: iteration 1's collection, shared by the algorithms for which
    /// [`Algorithm::shares_first_collection`].
    pub fn shared_collection(self) -> PathBuf {
        self.0.join("shared-iter-01")
    }

    /// `shared-iter-01/data/`.
    pub fn shared_collection_data(self) -> PathBuf {
        self.shared_collection().join("data")
    }

    /// `shared-iter-01/state.json`, written last: the shared collection is complete.
    pub fn shared_collection_state(self) -> PathBuf {
        self.shared_collection().join("state.json")
    }

    /// `shared-iter-01.lock`: the process collecting the shared data holds it; the
    /// others wait for it.
    pub fn shared_collection_lock(self) -> PathBuf {
        self.0.join("shared-iter-01.lock")
    }

    /// `algorithms/<name>/`.
    pub fn algorithm(self, a: Algorithm) -> PathBuf {
        self.0.join("algorithms").join(a.as_str())
    }

    /// `algorithms/<name>/state.json`.
    pub fn algorithm_state(self, a: Algorithm) -> PathBuf {
        self.algorithm(a).join("state.json")
    }

    /// `algorithms/<name>/iter-NN/` (complete iterations only).
    pub fn iteration(self, a: Algorithm, i: u32) -> PathBuf {
        self.algorithm(a).join(format!("iter-{i:02}"))
    }

    /// `algorithms/<name>/iter-NN.partial/`, where iteration `i` is built.
    pub fn partial(self, a: Algorithm, i: u32) -> PathBuf {
        self.algorithm(a).join(format!("iter-{i:02}.partial"))
    }

    /// The stage folder of `a`'s iteration `i`: `base/` for 0 (every algorithm starts
    /// from the one base model), the iteration's folder otherwise.
    pub fn stage(self, a: Algorithm, i: u32) -> StageDir {
        StageDir(if i == 0 {
            self.base()
        } else {
            self.iteration(a, i)
        })
    }
}

/// A stage folder (`base/` or an iteration's): what one round of train-and-evaluate wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StageDir(pub PathBuf);

impl StageDir {
    /// The folder.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// `data/`: the dataset collected (or recorded) for this stage.
    pub fn data(&self) -> PathBuf {
        self.0.join("data")
    }

    /// `split.json`: the dataset's Fisher, validation and training examples.
    pub fn split(&self) -> PathBuf {
        self.0.join("split.json")
    }

    /// `model` (the checkpoint's path stem: `model.safetensors`, `model.json`).
    pub fn model(&self) -> PathBuf {
        self.0.join("model")
    }

    /// `safety` (the safety classifier's checkpoint stem).
    pub fn classifier(&self) -> PathBuf {
        self.0.join("safety")
    }

    /// `train.json`: the training report.
    pub fn train_report(&self) -> PathBuf {
        self.0.join("train.json")
    }

    /// `eval/`: the evaluation trajectories.
    pub fn eval(&self) -> PathBuf {
        self.0.join("eval")
    }

    /// `eval/<track>-run<r>.csv`.
    pub fn trajectory(&self, track: &str, run: u32) -> PathBuf {
        trajectory_file(&self.eval(), track, run)
    }
}

/// Reads a trajectory CSV ([`lanekeep_sim::trajectory_csv`]'s format, columns by name);
/// errors name the file and the line.
pub fn read_trajectory(path: &Path) -> crate::error::Result<Vec<lanekeep_sim::TrajectoryPoint>> {
    let text = crate::fsutil::read_text(path, crate::fsutil::MAX_STATE_BYTES)?;
    lanekeep_sim::parse_trajectory_csv(&text).map_err(|reason| {
        crate::error::ImitationError::Parse {
            path: path.to_path_buf(),
            reason,
        }
    })
}

/// `<eval>/<track>-run<r>.csv`.
pub(crate) fn trajectory_file(eval: &Path, track: &str, run: u32) -> PathBuf {
    eval.join(format!("{track}-run{run}.csv"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_base_is_every_algorithms_stage_zero() {
        let d = ExperimentDir(Path::new("/x"));
        assert_eq!(d.stage(Algorithm::Naive, 0), d.stage(Algorithm::EwcSd, 0));
        assert_eq!(
            d.stage(Algorithm::Naive, 0).data(),
            Path::new("/x/base/data")
        );
        assert_eq!(
            d.stage(Algorithm::EwcSd, 3).trajectory("test", 2),
            Path::new("/x/algorithms/ewc_sd/iter-03/eval/test-run2.csv")
        );
        assert_eq!(
            d.partial(Algorithm::Naive, 1),
            Path::new("/x/algorithms/naive/iter-01.partial")
        );
    }
}
