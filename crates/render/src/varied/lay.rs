//! The varied world's palette and materials, and how a band is laid along the road: on
//! flat ground as quads between stations, on a relief draped on the road's lattice.

use lanekeep_track::Track;

use crate::drape::Drape;
use crate::mesh::{Mesh, UP};

pub(super) const ASPHALT: [f32; 3] = [0.26, 0.26, 0.27];
pub(super) const GRAVEL: [f32; 3] = [0.43, 0.41, 0.37];
/// Material ids (see `shaders/scene.wgsl`).
pub(super) const PLAIN: f32 = 0.0;
pub(super) const GRASS_NOISE: f32 = 1.0;
pub(super) const ASPHALT_NOISE: f32 = 2.0;
pub(super) const PAINT_MATERIAL: f32 = 3.0;

/// Outer edge of the verge band beyond the paved edge, metres.
pub(super) const VERGE_M: f64 = 6.5;

/// The height `f(x, y)` added to a vertex at (x, y) (0 on flat ground).
pub(super) type Lift<'a> = &'a dyn Fn(f64, f64) -> f64;

/// `z` lifted by `lift` at (x, y), as a vertex position.
pub(super) fn lifted(x: f64, y: f64, z: f32, lift: Lift) -> [f32; 3] {
    [x as f32, y as f32, (f64::from(z) + lift(x, y)) as f32]
}

/// Corners laid on the drape, raised by `z`, as vertex positions.
pub(super) fn raised(placed: &[[f64; 3]], z: f32) -> Vec<[f32; 3]> {
    placed
        .iter()
        .map(|p| [p[0] as f32, p[1] as f32, (p[2] + f64::from(z)) as f32])
        .collect()
}

/// The colour `t` of the way from `a` to `b`.
pub(super) fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [0, 1, 2].map(|k| a[k] + t * (b[k] - a[k]))
}

pub(super) fn scale(c: [f32; 3], k: [f32; 3]) -> [f32; 3] {
    [c[0] * k[0], c[1] * k[1], c[2] * k[2]]
}

/// Where the road's bands are laid: the track, and the ground's lift under them (on a
/// relief, the lattice they are all draped on).
#[derive(Clone, Copy)]
pub(super) struct Lay<'a> {
    pub(super) track: &'a Track,
    pub(super) lift: Lift<'a>,
    pub(super) drape: Option<&'a Drape>,
}

impl Lay<'_> {
    /// A band along the road between lateral offsets `lat(s)` (ascending), `z` above the
    /// ground, coloured per vertex by `color(s, outer)`; a vertex at a station takes the colour
    /// of the quad's side of it, so a change of stretch at a station is sharp.
    pub(super) fn band(
        self,
        m: &mut Mesh,
        ss: &[f64],
        lat: impl Fn(f64) -> [f64; 2],
        z: f32,
        color: impl Fn(f64, bool) -> [f32; 3],
        material: f32,
    ) {
        let (track, lift) = (self.track, self.lift);
        for w in ss.windows(2) {
            if w[1] <= w[0] {
                continue;
            }
            let (a, b) = (w[0], w[1]);
            let eps = 1e-6 * (b - a);
            let (la, lb) = (lat(a), lat(b));
            if let Some(drape) = self.drape {
                // The quad's corner colours, interpolated as the rasterizer would.
                let at_a = [color(a + eps, false), color(a + eps, true)];
                let at_b = [color(b - eps, false), color(b - eps, true)];
                let outline = [[a, la[0]], [b, lb[0]], [b, lb[1]], [a, la[1]]];
                drape.lay(&outline, &mut |placed, cut| {
                    let colors: Vec<[f32; 3]> = cut
                        .iter()
                        .map(|q| {
                            let t = ((q[0] - a) / (b - a)).clamp(0.0, 1.0);
                            let lo = la[0] + t * (lb[0] - la[0]);
                            let hi = la[1] + t * (lb[1] - la[1]);
                            let f = if hi > lo {
                                ((q[1] - lo) / (hi - lo)).clamp(0.0, 1.0)
                            } else {
                                0.0
                            };
                            let side = |k: usize| mix(at_a[k], at_b[k], t as f32);
                            mix(side(0), side(1), f as f32)
                        })
                        .collect();
                    m.polygon(&raised(placed, z), &colors, UP, material);
                });
                continue;
            }
            let p = |s: f64, l: f64| {
                let (x, y) = track.offset_point(s, l);
                lifted(x, y, z, lift)
            };
            m.quad_colors(
                [p(a, la[1]), p(a, la[0]), p(b, lb[0]), p(b, lb[1])],
                UP,
                [
                    color(a + eps, true),
                    color(a + eps, false),
                    color(b - eps, false),
                    color(b - eps, true),
                ],
                material,
            );
        }
    }
}
