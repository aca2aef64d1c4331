//! The names of lanekeep's random streams, all in one place.
//!
//! A stream's seed is [`crate::derive`] of its parent seed and its name, so a name is part
//! of every published result: renaming one changes the numbers it draws. Each name is
//! written once, here; the code that draws from a stream refers to it by constant (or, for
//! the names built per algorithm, iteration, track and run, by the function that builds
//! it), and the tests below pin the strings.

/// The base model's demonstrations: which start poses, which expert noise (under the
/// experiment seed).
pub const BASE_RECORD: &str = "base/record";
/// The base data's training / validation / Fisher split.
pub const BASE_SPLIT: &str = "base/split";
/// The base model's initial weights.
pub const BASE_INIT: &str = "base/init";
/// The base model's training (shuffling and dropout: [`TRAIN_SHUFFLE`], [`TRAIN_DROPOUT`]
/// under it).
pub const BASE_TRAIN: &str = "base/train";
/// The rehearsal buffer's reservoir (Vitter's algorithm R).
pub const REHEARSAL: &str = "rehearsal";

/// One stage of an algorithm's iteration: [`iteration`]'s first part.
pub const SPLIT: &str = "split";
/// ... the training of the policy.
pub const TRAIN: &str = "train";
/// ... the training of SafeDAgger's safety classifier (with [`TRAIN`] and [`INIT`] under it).
pub const SAFETY: &str = "safety";
/// A network's initial weights, under the name of what it is trained for.
pub const INIT: &str = "init";

/// A training's validation split (under the training's seed).
pub const TRAIN_SPLIT: &str = "train/split";
/// A training's batch order.
pub const TRAIN_SHUFFLE: &str = "train/shuffle";
/// A training's dropout masks.
pub const TRAIN_DROPOUT: &str = "train/dropout";

/// An episode's start pose (under the run's seed).
pub const START: &str = "start";
/// An episode's actuator noise.
pub const STEERING_NOISE: &str = "steering-noise";
/// The human-like expert's reaction, noise and wander.
pub const EXPERT_HUMAN: &str = "expert/human";
/// DAgger's choice of who steers, decision by decision (under a collection run's seed).
pub const MIXTURE: &str = "mixture";
/// Phase two's steering pulses on the policy's commands.
pub const PERTURB: &str = "perturb";

/// Stage `stage` ([`SPLIT`], [`TRAIN`], [`SAFETY`]) of `algorithm`'s iteration
/// `iteration`.
pub fn iteration(stage: &str, algorithm: &str, iteration: u32) -> String {
    format!("{stage}/{algorithm}/{iteration}")
}

/// `name` under the stream named `parent` (a classifier's [`TRAIN`] and [`INIT`] under its
/// [`SAFETY`] stage).
pub fn under(parent: &str, name: &str) -> String {
    format!("{parent}/{name}")
}

/// Collection run `run` (from 1) on `track` at iteration `iteration`, by `who` (an
/// algorithm's name, or `shared` for iteration 1's shared collection).
pub fn collect_run(who: &str, iteration: u32, track: &str, run: u32) -> String {
    format!("collect/{who}/{iteration}/{track}/{run}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_names_are_the_published_strings_and_distinct() {
        let fixed = [
            (BASE_RECORD, "base/record"),
            (BASE_SPLIT, "base/split"),
            (BASE_INIT, "base/init"),
            (BASE_TRAIN, "base/train"),
            (REHEARSAL, "rehearsal"),
            (TRAIN_SPLIT, "train/split"),
            (TRAIN_SHUFFLE, "train/shuffle"),
            (TRAIN_DROPOUT, "train/dropout"),
            (START, "start"),
            (STEERING_NOISE, "steering-noise"),
            (EXPERT_HUMAN, "expert/human"),
            (MIXTURE, "mixture"),
            (PERTURB, "perturb"),
        ];
        for (name, published) in fixed {
            assert_eq!(name, published);
        }
        let mut all: Vec<&str> = fixed.iter().map(|f| f.0).collect();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), fixed.len(), "two streams share a name");
        assert_eq!(iteration(SPLIT, "naive", 3), "split/naive/3");
        assert_eq!(iteration(TRAIN, "ewc_sd", 10), "train/ewc_sd/10");
        assert_eq!(
            under(&iteration(SAFETY, "safedagger", 1), INIT),
            "safety/safedagger/1/init"
        );
        assert_eq!(
            collect_run("shared", 1, "train2", 4),
            "collect/shared/1/train2/4"
        );
    }
}
