//! Rehearsal buffers: a fixed-size sample of earlier examples replayed with new data.
//!
//! [`Reservoir`] is Vitter's algorithm R: after `t` offers every offered item is in the
//! buffer with probability `capacity / t`, exactly, whatever order they came in.
//! [`Fifo`] keeps the most recent items instead. Both hold item identifiers (the caller's
//! dataset indices) and serialise to JSON with their random stream's position, so a
//! buffer persisted between iterations continues exactly where it stopped.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The thesis's rehearsal buffer size.
pub const DEFAULT_CAPACITY: usize = 23;

/// Vitter's algorithm R over items of type `T`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reservoir<T> {
    capacity: usize,
    seen: u64,
    items: Vec<T>,
    seed: u64,
    /// ChaCha word position of the stream (u128 as a string: JSON numbers are f64).
    word_pos: String,
}

impl<T: Clone> Reservoir<T> {
    /// An empty reservoir of `capacity` drawing from its own stream seeded with `seed`.
    pub fn new(capacity: usize, seed: u64) -> Self {
        Self {
            capacity,
            seen: 0,
            items: Vec::with_capacity(capacity),
            seed,
            word_pos: "0".into(),
        }
    }

    fn rng(&self) -> ChaCha8Rng {
        let mut r = ChaCha8Rng::seed_from_u64(self.seed);
        r.set_word_pos(self.word_pos.parse().unwrap_or(0));
        r
    }

    /// Offers one item.
    pub fn offer(&mut self, item: T) {
        self.seen += 1;
        if self.items.len() < self.capacity {
            self.items.push(item);
            return;
        }
        let mut rng = self.rng();
        let j = rng.random_range(0..self.seen);
        self.word_pos = rng.get_word_pos().to_string();
        if (j as usize) < self.capacity {
            self.items[j as usize] = item;
        }
    }

    /// Offers every item of `items` in order.
    pub fn extend(&mut self, items: impl IntoIterator<Item = T>) {
        for i in items {
            self.offer(i);
        }
    }

    /// The buffer's contents.
    pub fn items(&self) -> &[T] {
        &self.items
    }

    /// Items offered so far.
    pub fn seen(&self) -> u64 {
        self.seen
    }

    /// Capacity.
    pub fn capacity(&self) -> usize {
        self.capacity
    }
}

/// First in, first out: the most recent `capacity` items.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Fifo<T> {
    capacity: usize,
    items: std::collections::VecDeque<T>,
}

impl<T: Clone> Fifo<T> {
    /// An empty buffer.
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            items: Default::default(),
        }
    }

    /// Offers one item, evicting the oldest when full.
    pub fn offer(&mut self, item: T) {
        if self.capacity == 0 {
            return;
        }
        if self.items.len() == self.capacity {
            self.items.pop_front();
        }
        self.items.push_back(item);
    }

    /// The buffer's contents, oldest first.
    pub fn items(&self) -> Vec<T> {
        self.items.iter().cloned().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reservoir_inclusion_is_uniform() {
        // 100 items into a 23-slot reservoir, 4000 seeded trials: each item's inclusion
        // frequency should be 0.23; the binomial standard deviation is about 0.0067, so
        // 5 sigma is 0.033.
        let trials = 4000;
        let mut counts = [0u32; 100];
        for t in 0..trials {
            let mut r = Reservoir::new(23, 1000 + t);
            r.extend(0..100usize);
            assert_eq!(r.items().len(), 23);
            for &i in r.items() {
                counts[i] += 1;
            }
        }
        for (i, &c) in counts.iter().enumerate() {
            let p = f64::from(c) / trials as f64;
            assert!((p - 0.23).abs() < 0.034, "item {i}: inclusion {p}");
        }
        // Early and late items alike (no order bias on average).
        let early: u32 = counts[..50].iter().sum();
        let late: u32 = counts[50..].iter().sum();
        assert!((f64::from(early) / f64::from(late) - 1.0).abs() < 0.05);
    }

    #[test]
    fn a_persisted_reservoir_continues_exactly() {
        let mut a = Reservoir::new(5, 9);
        a.extend(0..40u32);
        let json = serde_json::to_string(&a).unwrap();
        let mut b: Reservoir<u32> = serde_json::from_str(&json).unwrap();
        a.extend(40..90);
        b.extend(40..90);
        assert_eq!(a.items(), b.items());
        assert_eq!(a.seen(), 90);
    }

    #[test]
    fn fifo_keeps_the_newest() {
        let mut f = Fifo::new(3);
        for i in 0..7 {
            f.offer(i);
        }
        assert_eq!(f.items(), vec![4, 5, 6]);
    }
}
