//! Named, independent random streams split from one `u64` seed: the one place where
//! lanekeep turns a seed into randomness, shared by the simulator, the learner and the loop.
//!
//! Every source of randomness (a run's start pose and actuator noise, a dataset split, the
//! shuffling and dropout of a training, a reservoir) draws from its own [`ChaCha8Rng`]
//! whose seed is a hash of the parent seed and the stream's name, so adding a draw to one
//! stream never shifts another, and runs executed in any order or in parallel give the
//! same numbers. Names are paths (`"base/record"`, `"train/shuffle"`); a name's meaning is
//! fixed once results have been published with it.

pub mod names;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The thesis's seed (its date, 2018-04-23): the default of every command and preset.
pub const THESIS_SEED: u64 = 20_180_423;

/// SplitMix64 finaliser: a bijective 64-bit mixer.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Derives a child seed from a parent seed and a label (stable across platforms and
/// releases: FNV-1a over the label's bytes, mixed with SplitMix64).
pub fn derive(seed: u64, label: &str) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for b in label.as_bytes() {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    mix(seed ^ mix(h))
}

/// The seed of run `run` (1-based) on track `track` under experiment seed `seed`.
pub fn run_seed(seed: u64, track: &str, run: u32) -> u64 {
    derive(derive(seed, track), &format!("run{run}"))
}

/// A random stream named `label` under `seed`.
pub fn stream(seed: u64, label: &str) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(derive(seed, label))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_differ_by_label_and_seed() {
        let a: u64 = stream(1, "start").random();
        let b: u64 = stream(1, "noise").random();
        let c: u64 = stream(2, "start").random();
        let a2: u64 = stream(1, "start").random();
        assert_eq!(a, a2);
        assert_ne!(a, b);
        assert_ne!(a, c);
        assert_ne!(run_seed(7, "train1", 1), run_seed(7, "train1", 2));
        assert_ne!(run_seed(7, "train1", 1), run_seed(7, "train2", 1));
    }

    #[test]
    fn derived_values_are_pinned() {
        // A changed hash would silently change every published result: these are the
        // real values (checked against an independent implementation of FNV-1a and
        // SplitMix64), not the function compared with itself.
        assert_eq!(mix(0), 0xE220_A839_7B1D_CDAF);
        assert_eq!(derive(THESIS_SEED, "base/record"), 0x0CE8_FD20_90D4_0B25);
        assert_eq!(derive(THESIS_SEED, "train/shuffle"), 0x5D95_930E_8227_A038);
        assert_eq!(derive(THESIS_SEED, "train/dropout"), 0x9F85_1A58_97F0_380B);
        assert_eq!(derive(THESIS_SEED, "train/split"), 0x8CE7_84C4_BABA_38A8);
        assert_eq!(run_seed(THESIS_SEED, "train1", 1), 0xEF5D_B7C8_C1B9_1844);
    }
}
