//! The varied world's roadside: several kinds of trees and bushes at varying distances,
//! stretches of forest, utility poles, signs, guard rails on the outside of bends and
//! delineator posts, all seeded, each a stack of upright prisms.

use lanekeep_track::Track;

use crate::mesh::Mix;
use crate::terrain::{FLOOR_M, RoadIndex, Terrain, noise1};

/// Objects this near the paved edge cast shadows (the ones that can reach the road and
/// its verges; farther ones are not drawn with theirs, to keep the shadow pass small).
const SHADOWS_M: f64 = 16.0;

/// An upright prism: a footprint of four corners (counter-clockwise) extruded between two
/// heights.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Prism {
    /// Arc length of the road it stands beside (which chunk it goes in).
    pub s: f64,
    pub corners: [[f64; 2]; 4],
    pub z: [f64; 2],
    pub color: [f32; 3],
    /// Whether it casts a shadow (it stands on the flat ground beside the road).
    pub shadow: bool,
    /// The object it belongs to (the index of the object's first prism): an object casts
    /// one shadow, the hull of all its prisms'.
    pub object: usize,
}

const TRUNK: [f32; 3] = [0.36, 0.25, 0.15];
const BROADLEAF: [f32; 3] = [0.17, 0.39, 0.13];
const CONIFER: [f32; 3] = [0.09, 0.26, 0.12];
const BUSH: [f32; 3] = [0.23, 0.41, 0.15];
const FOREST: [f32; 3] = [0.10, 0.27, 0.10];
const POLE: [f32; 3] = [0.38, 0.30, 0.22];
const METAL: [f32; 3] = [0.62, 0.63, 0.66];
const POST: [f32; 3] = [0.90, 0.90, 0.88];
const SIGNS: [[f32; 3]; 3] = [[0.92, 0.92, 0.90], [0.12, 0.26, 0.62], [0.88, 0.72, 0.12]];

/// A square footprint of half side `h` around `c`, turned by `angle`.
fn square(c: [f64; 2], h: f64, angle: f64) -> [[f64; 2]; 4] {
    let (sn, cs) = angle.sin_cos();
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .map(|(u, v)| [c[0] + h * (u * cs - v * sn), c[1] + h * (u * sn + v * cs)])
}

/// A footprint along the road: arc lengths `s` by lateral offsets `lat` (ascending).
fn along(track: &Track, s: [f64; 2], lat: [f64; 2]) -> [[f64; 2]; 4] {
    let p = |s, l| {
        let (x, y) = track.offset_point(s, l);
        [x, y]
    };
    [
        p(s[0], lat[0]),
        p(s[1], lat[0]),
        p(s[1], lat[1]),
        p(s[0], lat[1]),
    ]
}

/// Multiplies a colour by a factor near 1, per channel.
fn tone(c: [f32; 3], rng: &mut Mix, spread: f64) -> [f32; 3] {
    let k = 1.0 + spread * (2.0 * rng.next() - 1.0);
    let hue = 0.5 * spread * (2.0 * rng.next() - 1.0);
    [
        (f64::from(c[0]) * k * (1.0 + hue)) as f32,
        (f64::from(c[1]) * k) as f32,
        (f64::from(c[2]) * k * (1.0 - hue)) as f32,
    ]
}

/// What the placement reads of the world.
pub(crate) struct Site<'a> {
    pub track: &'a Track,
    pub index: &'a RoadIndex,
    pub terrain: &'a Terrain,
    /// Half the paved width, metres.
    pub half: f64,
    /// Where the scenery ends (the target plus the run-out).
    pub end: f64,
    /// The track's own seed.
    pub seed: u64,
    /// Average spacing of the nearest trees, metres (0: no trees).
    pub tree_spacing_m: f64,
    /// Spacing of the delineator posts, metres (0: none).
    pub post_spacing_m: f64,
}

impl Site<'_> {
    /// Whether an object of radius `r` at (x, y) keeps clear of every stretch of road.
    fn clear(&self, x: f64, y: f64, r: f64) -> bool {
        self.index.distance(x, y) > self.half + r + 2.0
    }

    /// Whether a roadside fixture at (x, y), `lat` metres off its own stretch's centre
    /// line, stands off the paved width with no other stretch nearer than its own.
    fn beside(&self, x: f64, y: f64, lat: f64) -> bool {
        let d = self.index.distance(x, y);
        d > self.half + 0.3 && d > lat.abs() - 0.2
    }

    /// The height an object at (x, y) stands on (sunk a little into a slope), and whether
    /// it stands on the flat ground beside the road (and so casts a shadow there).
    fn base(&self, x: f64, y: f64) -> (f64, bool) {
        let d = self.index.distance(x, y);
        let h = self.terrain.height(x, y, d);
        if h <= FLOOR_M {
            (0.0, d < self.half + SHADOWS_M)
        } else {
            (h - 0.6, false)
        }
    }

    /// How wooded the side `side` is at `s`, in [0, 1).
    fn woods(&self, side: f64, s: f64) -> f64 {
        noise1(self.seed ^ if side > 0.0 { 0xA1 } else { 0xA2 }, s / 220.0)
    }

    fn tree(&self, rng: &mut Mix, s: f64, lat: f64, out: &mut Vec<Prism>) {
        let (x, y) = self.track.offset_point(s, lat);
        let kind = rng.next();
        let angle = rng.next() * std::f64::consts::FRAC_PI_2;
        let (h, r) = if kind < 0.2 {
            (0.7 + 0.7 * rng.next(), 0.8 + 0.8 * rng.next())
        } else {
            (4.0 + 5.0 * rng.next(), 1.1 + 1.3 * rng.next())
        };
        if !self.clear(x, y, r) {
            return;
        }
        let (z0, shadow) = self.base(x, y);
        let object = out.len();
        let mut put = |half: f64, z: [f64; 2], color: [f32; 3], turn: f64| {
            out.push(Prism {
                s,
                corners: square([x, y], half, angle + turn),
                z: [z0 + z[0], z0 + z[1]],
                color,
                shadow,
                object,
            });
        };
        if kind < 0.2 {
            // A bush: one or two low clumps.
            let c = tone(BUSH, rng, 0.2);
            put(r, [0.0, h], c, 0.0);
            if rng.next() < 0.5 {
                put(0.7 * r, [0.0, 1.3 * h], c, 0.6);
            }
        } else if kind < 0.55 {
            // A conifer: two narrowing tiers, branches down to the ground.
            let c = tone(CONIFER, rng, 0.15);
            put(r, [0.0, 0.6 * h], c, 0.0);
            put(0.55 * r, [0.55 * h, h], c, 0.4);
        } else {
            // A broadleaf tree: a trunk under a crown, some with a second, offset clump.
            let c = tone(BROADLEAF, rng, 0.2);
            put(0.12 + 0.1 * rng.next(), [0.0, 0.45 * h], TRUNK, 0.0);
            if rng.next() < 0.25 {
                put(r, [0.35 * h, 0.82 * h], c, 0.0);
                put(0.72 * r, [0.55 * h, h], tone(c, rng, 0.08), 0.78);
            } else {
                put(r, [0.35 * h, h], c, 0.0);
            }
        }
    }

    /// Trees and bushes: a row near the road (from 3.5 m off the paved edge, where their
    /// shadows reach across it) and a scattering farther off, thicker where
    /// the side is wooded.
    fn trees(&self, out: &mut Vec<Prism>) {
        if self.tree_spacing_m <= 0.0 {
            return;
        }
        for (k, side) in [1.0, -1.0].into_iter().enumerate() {
            let mut rng = Mix(self.seed ^ 0x7472_6565 ^ k as u64);
            let mut s = self.tree_spacing_m * rng.next();
            while s < self.end {
                let w = self.woods(side, s);
                if rng.next() < 0.2 + 0.8 * w {
                    let lat = side * (self.half + 3.5 + 12.0 * rng.next());
                    self.tree(&mut rng, s, lat, out);
                }
                s += self.tree_spacing_m * (0.4 + rng.next()) * (1.5 - w);
            }
            let mut rng = Mix(self.seed ^ 0x6661_7200 ^ k as u64);
            let mut s = 10.0 * rng.next();
            while s < self.end {
                if rng.next() < self.woods(side, s) - 0.4 {
                    let lat = side * (self.half + 17.0 + 22.0 * rng.next());
                    self.tree(&mut rng, s, lat, out);
                }
                s += 18.0 + 20.0 * rng.next();
            }
        }
    }

    /// Forest edges: a jagged wall of canopy 34-44 m off the road where a side is wooded.
    fn forest(&self, out: &mut Vec<Prism>) {
        for (k, side) in [1.0, -1.0].into_iter().enumerate() {
            let mut rng = Mix(self.seed ^ 0x666F_7265 ^ k as u64);
            let mut s = 0.0;
            while s < self.end {
                let len = 14.0 + 8.0 * rng.next();
                let near = self.half + 34.0 + 10.0 * rng.next();
                let h = 8.0 + 7.0 * rng.next();
                let c = tone(FOREST, &mut rng, 0.18);
                // Not on the inside of a bend too tight for it (the footprint would fold).
                let tight = [s, s + len].iter().any(|&q| {
                    let kappa = self.track.point_at(q).curvature;
                    side * kappa > 0.0 && (near + 7.0) * kappa.abs() > 0.8
                });
                if self.woods(side, s) > 0.6 && !tight {
                    let lat = if side > 0.0 {
                        [near, near + 7.0]
                    } else {
                        [-near - 7.0, -near]
                    };
                    let corners = along(self.track, [s, s + len], lat);
                    if corners.iter().all(|p| self.clear(p[0], p[1], 2.0)) {
                        let (cx, cy) = (
                            corners.iter().map(|p| p[0]).sum::<f64>() / 4.0,
                            corners.iter().map(|p| p[1]).sum::<f64>() / 4.0,
                        );
                        let (z0, _) = self.base(cx, cy);
                        out.push(Prism {
                            s,
                            corners,
                            z: [z0 - 1.0, z0 + h],
                            color: c,
                            shadow: false,
                            object: out.len(),
                        });
                    }
                }
                s += len;
            }
        }
    }

    /// Wooden utility poles with a cross-arm, every 50 m along seeded stretches on one side.
    fn poles(&self, out: &mut Vec<Prism>) {
        let side = if self.seed & 1 == 0 { 1.0 } else { -1.0 };
        let lat = side * (self.half + 3.0);
        let mut s = 20.0;
        while s < self.end {
            let (x, y) = self.track.offset_point(s, lat);
            if noise1(self.seed ^ 0x90, s / 500.0) > 0.5 && self.clear(x, y, 0.9) {
                let (z0, shadow) = self.base(x, y);
                let heading = self.track.point_at(s).heading;
                let object = out.len();
                out.push(Prism {
                    s,
                    corners: square([x, y], 0.12, heading),
                    z: [z0, z0 + 8.5],
                    color: POLE,
                    shadow,
                    object,
                });
                out.push(Prism {
                    s,
                    corners: along(self.track, [s - 0.06, s + 0.06], [lat - 0.9, lat + 0.9]),
                    z: [z0 + 7.7, z0 + 7.86],
                    color: POLE,
                    shadow,
                    object,
                });
            }
            s += 50.0;
        }
    }

    /// Road signs on posts, boards facing the traffic, every 150-350 m.
    fn signs(&self, out: &mut Vec<Prism>) {
        let mut rng = Mix(self.seed ^ 0x7369_676E);
        let mut s = 60.0 + 100.0 * rng.next();
        while s < self.end {
            let side = if rng.next() < 0.5 { 1.0 } else { -1.0 };
            let color = SIGNS[((rng.next() * 3.0) as usize).min(2)];
            let lat = side * (self.half + 1.8);
            let (x, y) = self.track.offset_point(s, lat);
            if self.beside(x, y, lat) {
                let (z0, shadow) = self.base(x, y);
                let object = out.len();
                out.push(Prism {
                    s,
                    corners: square([x, y], 0.04, 0.0),
                    z: [z0, z0 + 2.0],
                    color: METAL,
                    shadow,
                    object,
                });
                out.push(Prism {
                    s,
                    corners: along(self.track, [s - 0.03, s + 0.03], [lat - 0.4, lat + 0.4]),
                    z: [z0 + 1.45, z0 + 2.2],
                    color,
                    shadow,
                    object,
                });
            }
            s += 150.0 + 200.0 * rng.next();
        }
    }

    /// Guard rails on the outside of bends tighter than 100 m (the beam only: its posts are
    /// narrower than a pixel of the model input at all but the nearest few metres).
    fn rails(&self, out: &mut Vec<Prism>) {
        const STEP: f64 = 8.0;
        let mut s = 0.0;
        while s + STEP <= self.end {
            let kappa = self.track.point_at(s + 0.5 * STEP).curvature;
            if kappa.abs() > 1.0 / 100.0 {
                let lat = -kappa.signum() * (self.half + 0.9);
                let (x, y) = self.track.offset_point(s, lat);
                let (x1, y1) = self.track.offset_point(s + STEP, lat);
                if self.beside(x, y, lat) && self.beside(x1, y1, lat) {
                    // Its shadow is a thin strip beside its own foot, left out.
                    let (z0, _) = self.base(x, y);
                    let object = out.len();
                    out.push(Prism {
                        s,
                        corners: along(self.track, [s, s + STEP], [lat - 0.04, lat + 0.04]),
                        z: [z0 + 0.45, z0 + 0.75],
                        color: METAL,
                        shadow: false,
                        object,
                    });
                }
            }
            s += STEP;
        }
    }

    /// White delineator posts on both sides.
    fn posts(&self, out: &mut Vec<Prism>) {
        if self.post_spacing_m <= 0.0 {
            return;
        }
        for side in [1.0, -1.0] {
            let mut s = 0.5 * self.post_spacing_m;
            while s < self.end {
                let (x, y) = self.track.offset_point(s, side * (self.half + 1.2));
                let (z0, _) = self.base(x, y);
                // Too thin for its shadow to show in a 200x66 input.
                out.push(Prism {
                    s,
                    corners: square([x, y], 0.06, self.track.point_at(s).heading),
                    z: [z0, z0 + 1.0],
                    color: POST,
                    shadow: false,
                    object: out.len(),
                });
                s += self.post_spacing_m;
            }
        }
    }

    /// Everything, each kind from its own seeded stream (so that one kind's count does not
    /// move another's).
    pub(crate) fn place(&self) -> Vec<Prism> {
        let mut out = Vec::new();
        self.posts(&mut out);
        self.rails(&mut out);
        self.signs(&mut out);
        self.poles(&mut out);
        self.trees(&mut out);
        self.forest(&mut out);
        out
    }
}
