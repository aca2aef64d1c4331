//! Held out means held out: every dataset of an experiment (the base demonstrations and
//! each iteration's new data) is split once, by a seeded shuffle, into the examples set
//! aside for its Fisher, its validation examples and the examples that may be trained on.
//! Only the last ever enter training (the rehearsal reservoir included); the split is
//! saved beside the dataset as `split.json` and read back by every later iteration.

use std::path::Path;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::error::{ImitationError, Result};
use crate::fsutil::write_json_atomic;

/// A dataset's split into disjoint, sorted index sets covering `0..len`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Split {
    /// Examples set aside for the Fisher (thesis: 80, "not used in training").
    pub fisher: Vec<usize>,
    /// Validation examples.
    pub validation: Vec<usize>,
    /// Examples that may be trained on.
    pub train: Vec<usize>,
}

impl Split {
    /// Splits `len` examples: `fisher` of them for the Fisher, then `validation_fraction`
    /// of the rest for validation, by a shuffle drawn from `stream_seed`.
    pub fn new(len: usize, fisher: usize, validation_fraction: f64, stream_seed: u64) -> Self {
        let mut order: Vec<usize> = (0..len).collect();
        order.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(stream_seed));
        let n_f = fisher.min(len);
        // At least one validation example whenever there is a fraction and two to split,
        // so that the validation MSE is a number.
        let rest = len - n_f;
        let mut n_v = (rest as f64 * validation_fraction).round() as usize;
        if validation_fraction > 0.0 && rest >= 2 {
            n_v = n_v.clamp(1, rest - 1);
        }
        let sorted = |s: &[usize]| {
            let mut v = s.to_vec();
            v.sort_unstable();
            v
        };
        Self {
            fisher: sorted(&order[..n_f]),
            validation: sorted(&order[n_f..n_f + n_v]),
            train: sorted(&order[n_f + n_v..]),
        }
    }

    /// Examples in all.
    pub fn len(&self) -> usize {
        self.fisher.len() + self.validation.len() + self.train.len()
    }

    /// Whether it splits nothing.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Saves it as `path`.
    pub fn save(&self, path: &Path) -> Result<()> {
        write_json_atomic(path, self)
    }

    /// Reads `path` and checks that it splits a dataset of `len` examples.
    pub fn load(path: &Path, len: usize) -> Result<Self> {
        let text = crate::fsutil::read_text(path, crate::fsutil::MAX_STATE_BYTES)?;
        let bad = |reason: String| ImitationError::Parse {
            path: path.to_path_buf(),
            reason,
        };
        let s: Split =
            serde_json::from_str(&text).map_err(|e| bad(format!("not a dataset split: {e}")))?;
        let mut all: Vec<usize> = s
            .fisher
            .iter()
            .chain(&s.validation)
            .chain(&s.train)
            .copied()
            .collect();
        all.sort_unstable();
        if all != (0..len).collect::<Vec<_>>() {
            return Err(bad(format!(
                "does not split the dataset's {len} examples into disjoint sets"
            )));
        }
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_three_sets_are_disjoint_cover_everything_and_repeat() {
        let s = Split::new(901, 80, 0.1, 7);
        assert_eq!(
            (s.fisher.len(), s.validation.len(), s.train.len()),
            (80, 82, 739)
        );
        let mut all: Vec<usize> = [&s.fisher, &s.validation, &s.train]
            .into_iter()
            .flatten()
            .copied()
            .collect();
        all.sort_unstable();
        assert_eq!(all, (0..901).collect::<Vec<_>>());
        assert_eq!(s, Split::new(901, 80, 0.1, 7));
        assert_ne!(s, Split::new(901, 80, 0.1, 8));
        let none = Split::new(10, 0, 0.0, 1);
        assert_eq!(none.train.len(), 10);
        // A small dataset still gets one validation example (and keeps one to train on).
        let small = Split::new(8, 3, 0.1, 1);
        assert_eq!((small.validation.len(), small.train.len()), (1, 4));
    }

    #[test]
    fn a_split_that_does_not_fit_its_dataset_is_refused() {
        let dir = std::env::temp_dir().join(format!("lanekeep-split-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("split.json");
        Split::new(20, 3, 0.1, 1).save(&p).unwrap();
        assert_eq!(Split::load(&p, 20).unwrap(), Split::new(20, 3, 0.1, 1));
        let e = Split::load(&p, 21).unwrap_err().to_string();
        assert!(e.contains("split.json") && e.contains("21 examples"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
