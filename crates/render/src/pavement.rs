//! The varied world's road surface along the route: stretches resurfaced at different
//! times (darker new asphalt with fresh paint, paler old asphalt with worn paint),
//! patches and sealed cracks, polished wheel tracks, and gravel shoulders and verges that
//! change in width and colour. All seeded, all functions of the arc length.

use crate::mesh::Mix;
use crate::terrain::noise1;

/// One patch of the road surface: arc lengths, lateral offsets (ascending), colour factor.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Patch {
    pub s: [f64; 2],
    pub lat: [f64; 2],
    pub tone: f32,
}

/// The road's surface plan.
pub(crate) struct Pavement {
    seed: u64,
    /// Where each resurfaced stretch starts, with its asphalt and paint factors.
    stretches: Vec<(f64, f32, f32)>,
    /// Repairs: rectangles of newer or older asphalt.
    pub patches: Vec<Patch>,
    /// Sealed cracks: thin strips of dark bitumen, along and across the lanes.
    pub cracks: Vec<Patch>,
}

/// Asphalt factors of resurfaced stretches, newest (darkest) first.
const AGES: [f32; 5] = [0.78, 0.9, 1.0, 1.1, 1.2];

impl Pavement {
    /// The plan for a road `half` metres either side of its centre line, up to `end`.
    pub(crate) fn new(seed: u64, half: f64, end: f64) -> Self {
        let mut rng = Mix(seed ^ 0x7061_7665);
        let mut stretches = Vec::new();
        let mut s = 0.0;
        while s < end {
            let age = ((rng.next() * AGES.len() as f64) as usize).min(AGES.len() - 1);
            let paint = 1.0 - 0.045 * age as f32;
            stretches.push((s, AGES[age], paint));
            s += 80.0 + 240.0 * rng.next();
        }
        let mut patches = Vec::new();
        let mut s = 15.0 * rng.next();
        while s < end {
            let len = 1.2 + 3.8 * rng.next();
            let width = 0.8 + 1.8 * rng.next();
            let from = -half + 0.2 + (2.0 * half - 0.4 - width) * rng.next();
            let tone = if rng.next() < 0.6 { 0.72 } else { 1.25 };
            patches.push(Patch {
                s: [s, s + len],
                lat: [from, from + width],
                tone: tone * (0.95 + 0.1 * rng.next() as f32),
            });
            s += 20.0 + 55.0 * rng.next();
        }
        let mut cracks = Vec::new();
        let mut s = 8.0 * rng.next();
        while s < end {
            if rng.next() < 0.6 {
                let len = 2.0 + 7.0 * rng.next();
                let width = 0.05 + 0.05 * rng.next();
                let at = -half + 0.3 + (2.0 * half - 0.6) * rng.next();
                cracks.push(Patch {
                    s: [s, s + len],
                    lat: [at, at + width],
                    tone: 0.5,
                });
            } else {
                let from = -half + (half - 0.5) * rng.next();
                cracks.push(Patch {
                    s: [s, s + 0.05 + 0.04 * rng.next()],
                    lat: [from, from + 1.5 + 2.0 * rng.next()],
                    tone: 0.5,
                });
            }
            s += 12.0 + 45.0 * rng.next();
        }
        Self {
            seed,
            stretches,
            patches,
            cracks,
        }
    }

    /// Arc lengths where a resurfaced stretch begins (the road mesh needs a station there).
    pub(crate) fn joints(&self) -> impl Iterator<Item = f64> + '_ {
        self.stretches.iter().map(|t| t.0).skip(1)
    }

    fn stretch(&self, s: f64) -> (f32, f32) {
        let i = self
            .stretches
            .partition_point(|t| t.0 <= s)
            .saturating_sub(1);
        let t = self.stretches.get(i).copied().unwrap_or((0.0, 1.0, 1.0));
        (t.1, t.2)
    }

    /// The asphalt's colour factor at `s`: its stretch's, with a slow wobble.
    pub(crate) fn asphalt(&self, s: f64) -> f32 {
        let wobble = 1.0 + 0.1 * (noise1(self.seed ^ 0xA5, s / 35.0) - 0.5);
        self.stretch(s).0 * wobble as f32
    }

    /// The paint's colour factor at `s` (fresh on new asphalt, worn on old).
    pub(crate) fn paint(&self, s: f64) -> f32 {
        self.stretch(s).1
    }

    /// Whether the wheel tracks at `s` are polished darker than the rest of the lane.
    pub(crate) fn worn(&self, s: f64) -> bool {
        noise1(self.seed ^ 0xEA, s / 150.0) > 0.62
    }

    /// Width of the gravel shoulder on side `side` (+1 left, -1 right) at `s`, metres.
    pub(crate) fn shoulder(&self, side: f64, s: f64) -> f64 {
        let k = if side > 0.0 { 0x51 } else { 0x52 };
        0.2 + 1.0 * noise1(self.seed ^ k, s / 70.0)
    }

    /// The shoulder's gravel colour factor on side `side` at `s`.
    pub(crate) fn gravel(&self, side: f64, s: f64) -> f32 {
        let k = if side > 0.0 { 0x61 } else { 0x62 };
        (0.85 + 0.3 * noise1(self.seed ^ k, s / 25.0)) as f32
    }

    /// The verge's grass colour factor on side `side` at `s`: mown, lush or dry.
    pub(crate) fn verge(&self, side: f64, s: f64) -> [f32; 3] {
        let k = if side > 0.0 { 0x71 } else { 0x72 };
        let dry = noise1(self.seed ^ k, s / 60.0);
        let shade = 0.9 + 0.25 * noise1(self.seed ^ (k + 2), s / 18.0);
        [
            shade * (0.9 + 0.5 * dry),
            shade * (0.95 + 0.15 * dry),
            shade * (1.0 - 0.4 * dry),
        ]
        .map(|c| c as f32)
    }
}
