//! The varied world's ground: seeded value noise, distances to the road, and a height
//! field that is flat beside every stretch of road and rolls gently away from it.
//!
//! Heights are a function of the position alone, so that two stretches of road that pass
//! near each other see the same hills, and the relief is exactly flat within
//! [`FLAT_M`] of any road's centre line: the terrain's cells are small enough
//! ([`CELL_M`]) that no cell with a vertex raised can reach a road, so a hill never covers
//! asphalt whatever the route's shape.

use std::collections::HashMap;

use lanekeep_track::Track;

/// Height of terrain left flat: just above the ground plane, below every road layer.
pub(crate) const FLOOR_M: f64 = 0.002;
/// Side of one terrain cell, metres.
pub(crate) const CELL_M: f64 = 20.0;
/// Beyond the road's half width, the ground stays flat for this far (more than a cell's
/// diagonal, so that a cell touching the road has every vertex flat).
pub(crate) const FLAT_M: f64 = 28.5;
/// The relief reaches its full amplitude this far beyond the road's half width.
const RISE_M: f64 = 45.0;
/// The relief fades back to flat between these distances from the road (the ground plane
/// beyond is flat), metres.
pub(crate) const FADE_M: [f64; 2] = [60.0, 85.0];
/// Tallest hill, metres.
const AMPLITUDE_M: f64 = 4.5;
/// Side of the buckets that index the road's centre-line points, metres.
const BUCKET_M: f64 = 40.0;
/// Farthest distance to the road that [`RoadIndex::distance`] tells exactly, metres
/// (beyond every use: the relief has faded out by [`FADE_M`]'s end).
pub(crate) const REACH_M: f64 = 160.0;
/// Spacing of the indexed centre-line points, metres.
const ROUTE_STEP_M: f64 = 2.0;

/// A hash of one integer lattice point to [0, 1).
fn lattice(seed: u64, i: i64, j: i64) -> f64 {
    let mut z = seed
        ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
}

pub(crate) fn smooth(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Smooth value noise in [0, 1) at (x, y), one lattice cell per unit.
pub(crate) fn noise2(seed: u64, x: f64, y: f64) -> f64 {
    let (i, j) = (x.floor(), y.floor());
    let (u, v) = (smooth(x - i), smooth(y - j));
    let (i, j) = (i as i64, j as i64);
    let a = lattice(seed, i, j);
    let b = lattice(seed, i + 1, j);
    let c = lattice(seed, i, j + 1);
    let d = lattice(seed, i + 1, j + 1);
    let top = a + (b - a) * u;
    let bottom = c + (d - c) * u;
    top + (bottom - top) * v
}

/// Smooth value noise in [0, 1) along one axis.
pub(crate) fn noise1(seed: u64, x: f64) -> f64 {
    noise2(seed, x, 0.5)
}

/// Where the road is: its centre line (the route and the run-out past the target),
/// indexed for nearest-point queries.
#[derive(Clone)]
pub(crate) struct RoadIndex {
    buckets: HashMap<(i64, i64), Bucket>,
}

/// The centre-line points in one bucket: (x, y, arc length).
type Bucket = Vec<(f64, f64, f64)>;

fn bucket(x: f64, y: f64) -> (i64, i64) {
    ((x / BUCKET_M).floor() as i64, (y / BUCKET_M).floor() as i64)
}

impl RoadIndex {
    /// The centre line of `track` from the start to `end` (past the target: the run-out).
    pub(crate) fn new(track: &Track, end: f64) -> Self {
        let mut buckets: HashMap<(i64, i64), Bucket> = HashMap::new();
        let n = (end / ROUTE_STEP_M).ceil().max(1.0) as usize;
        for k in 0..=n {
            let s = (k as f64 * ROUTE_STEP_M).min(end);
            let (x, y) = track.offset_point(s, 0.0);
            buckets.entry(bucket(x, y)).or_default().push((x, y, s));
        }
        Self { buckets }
    }

    /// The nearest indexed centre-line point to (x, y) if one is within `max_m`: its
    /// distance and arc length. Searches ring by ring of buckets outwards, and stops once
    /// no unsearched bucket can hold a nearer point.
    pub(crate) fn nearest(&self, x: f64, y: f64, max_m: f64) -> Option<(f64, f64)> {
        let (bi, bj) = bucket(x, y);
        let mut best: Option<(f64, f64)> = None;
        let mut r: i64 = 0;
        loop {
            for di in -r..=r {
                for dj in -r..=r {
                    if di.abs() != r && dj.abs() != r {
                        continue;
                    }
                    let Some(pts) = self.buckets.get(&(bi + di, bj + dj)) else {
                        continue;
                    };
                    for &(px, py, s) in pts {
                        let d = (px - x).hypot(py - y);
                        if best.is_none_or(|(bd, _)| d < bd) {
                            best = Some((d, s));
                        }
                    }
                }
            }
            // Every point outside the searched block is at least r buckets away.
            let reach = r as f64 * BUCKET_M;
            if best.is_some_and(|(d, _)| d <= reach) || reach >= max_m {
                return best.filter(|&(d, _)| d <= max_m);
            }
            r += 1;
        }
    }

    /// Distance from (x, y) to the centre line, exact up to [`REACH_M`] and that beyond
    /// (the point spacing makes it at most a few centimetres long near the road).
    pub(crate) fn distance(&self, x: f64, y: f64) -> f64 {
        self.nearest(x, y, REACH_M).map_or(REACH_M, |(d, _)| d)
    }
}

/// The height field and the grass's tint.
pub(crate) struct Terrain {
    seed: u64,
    /// Half the road's paved width, metres.
    half: f64,
}

impl Terrain {
    pub(crate) fn new(seed: u64, half: f64) -> Self {
        Self { seed, half }
    }

    /// How much of the relief shows at `d` metres from the road's centre line: 0 where
    /// the ground is flat, up to 1.
    fn weight(&self, d: f64) -> f64 {
        let rise = smooth((d - self.half - FLAT_M) / (RISE_M - FLAT_M));
        let fade = 1.0 - smooth((d - FADE_M[0]) / (FADE_M[1] - FADE_M[0]));
        rise * fade
    }

    /// The ground's height at (x, y), `d` metres from the road ([`RoadIndex::distance`],
    /// or farther for points beyond its reach).
    pub(crate) fn height(&self, x: f64, y: f64, d: f64) -> f64 {
        let relief = 0.65 * noise2(self.seed, x / 170.0, y / 170.0)
            + 0.35 * noise2(self.seed ^ 0x51, x / 55.0, y / 55.0);
        (AMPLITUDE_M * relief * self.weight(d)).max(FLOOR_M)
    }

    /// The grass's colour factor at (x, y), `d` metres from the road: 1 where the ground
    /// is flat (so that the terrain meets the plain ground plane without a seam), a
    /// seeded mix of lush and dry grass where it rolls.
    pub(crate) fn tint(&self, x: f64, y: f64, d: f64) -> [f32; 3] {
        let w = self.weight(d).min(1.0);
        let dry = noise2(self.seed ^ 0xD7, x / 90.0, y / 90.0);
        let shade = 0.85 + 0.3 * noise2(self.seed ^ 0x5A, x / 40.0, y / 40.0);
        let t = [
            shade * (0.9 + 0.45 * dry),
            shade * (0.95 + 0.12 * dry),
            shade * (1.0 - 0.35 * dry),
        ];
        t.map(|c| (1.0 + (c - 1.0) * w) as f32)
    }

    /// The farthest the relief reaches from the road, metres.
    pub(crate) fn reach(&self) -> f64 {
        FADE_M[1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_smooth_seeded_and_in_range() {
        let mut lo = f64::MAX;
        let mut hi = f64::MIN;
        for k in 0..2000 {
            let (x, y) = (k as f64 * 0.37, k as f64 * 0.11);
            let n = noise2(3, x, y);
            lo = lo.min(n);
            hi = hi.max(n);
            assert!((0.0..1.0).contains(&n));
            assert!(
                (noise2(3, x + 1e-4, y) - n).abs() < 1e-3,
                "continuous at {x}"
            );
        }
        assert!(hi - lo > 0.5, "varies: {lo}..{hi}");
        assert_ne!(noise2(3, 0.5, 0.5), noise2(4, 0.5, 0.5));
    }

    #[test]
    fn the_ground_is_flat_near_the_road_and_rolls_away_from_it() {
        let t = Terrain::new(9, 3.8);
        for k in 0..500 {
            let (x, y) = (k as f64 * 3.1, k as f64 * -1.7);
            assert_eq!(t.height(x, y, 3.8 + FLAT_M), FLOOR_M);
            assert_eq!(t.tint(x, y, 3.8 + FLAT_M), [1.0; 3]);
            assert_eq!(t.height(x, y, t.reach()), FLOOR_M);
        }
        let raised = (0..500)
            .filter(|&k| t.height(k as f64 * 7.0, 0.0, 60.0) > 1.0)
            .count();
        assert!(raised > 100, "{raised} of 500 points raised over a metre");
    }
}
