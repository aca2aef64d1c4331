//! The shadows of the roadside objects on the road and its verges, cut to the surfaces they
//! fall on (see [`crate::shadow`]).

use super::lay::{
    ASPHALT, ASPHALT_NOISE, GRASS_NOISE, GRAVEL, Lay, PAINT_MATERIAL, VERGE_M, lifted, raised,
    scale,
};
use crate::mesh::{GRASS, Mesh, PAINT};
use crate::pavement::Pavement;
use crate::shadow::clip_box;

/// Lays shadows on the varied world's flat surfaces (see [`crate::shadow`]).
pub(super) struct Shade<'a> {
    pub(super) lay: Lay<'a>,
    pub(super) pave: &'a Pavement,
    pub(super) half: f64,
    /// Edge-line offset and half width of a line, metres.
    pub(super) edge: f64,
    pub(super) line: f64,
    /// Dash length and period of the centre line, metres.
    pub(super) dash: [f64; 2],
}

/// A normal facing away from any sun above the horizon: the shader lights a surface with
/// it by the ambient light alone.
pub(super) const SHADED: [f32; 3] = [0.0, 0.0, -1.0];
/// Heights of the shadow pieces, each just above the surface it darkens and below the one
/// above that.
pub(super) const SHADE_GRASS_Z: f32 = 0.006;
pub(super) const SHADE_GRAVEL_Z: f32 = 0.008;
pub(super) const SHADE_ASPHALT_Z: f32 = 0.018;
pub(super) const SHADE_PAINT_Z: f32 = 0.022;

/// Where a shadow piece goes: the arc lengths and lateral offsets it is cut to, its
/// height and the material of the surface beneath.
#[derive(Clone, Copy)]
struct Piece {
    s: [f64; 2],
    lat: [f64; 2],
    z: f32,
    material: f32,
}

impl Shade<'_> {
    /// The shadow `outline` (x, y) of an object beside the road at arc length `s`, as
    /// pieces on each surface it falls on. An outline that does not project onto one
    /// stretch of road (it lies where two stretches pass each other) is left out.
    pub(super) fn cast(&self, m: &mut Mesh, outline: &[[f64; 2]], s: f64) {
        let mut proj = lanekeep_track::Projector::new();
        let road: Vec<[f64; 2]> = outline
            .iter()
            .map(|p| {
                let f = proj.project(self.lay.track, p[0], p[1], 0.0);
                [f.s, f.lateral_from_centre]
            })
            .collect();
        let (lo, hi) = road.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
            (lo.min(p[0]), hi.max(p[0]))
        });
        if outline.len() < 3 || hi - lo > 30.0 || (lo - s).abs() > 30.0 {
            return;
        }
        let all = [f64::MIN, f64::MAX];
        let pave = self.pave;
        // Grass: the verge's colour near the road, the ground's beyond (the road and the
        // shoulder, above it, cover what lies under them).
        let grass = |s: f64, l: f64| {
            let side = l.signum();
            let t = ((l.abs() - self.half) / VERGE_M).clamp(0.0, 1.0) as f32;
            let v = pave.verge(side, s);
            scale(GRASS, [0, 1, 2].map(|k| v[k] + (1.0 - v[k]) * t))
        };
        // On a relief the terrain beyond the verge is sunk below it: a shadow there would
        // hang above the grass, so grass shadows stop at the verge's edge (the drape's).
        self.piece(
            m,
            &road,
            Piece {
                s: all,
                lat: all,
                z: SHADE_GRASS_Z,
                material: GRASS_NOISE,
            },
            &grass,
        );
        for side in [1.0, -1.0] {
            let w = self.half + pave.shoulder(side, s);
            let lat = if side > 0.0 { [0.0, w] } else { [-w, 0.0] };
            let gravel = |s: f64, _: f64| GRAVEL.map(|c| c * pave.gravel(side, s));
            self.piece(
                m,
                &road,
                Piece {
                    s: all,
                    lat,
                    z: SHADE_GRAVEL_Z,
                    material: ASPHALT_NOISE,
                },
                &gravel,
            );
        }
        let asphalt = |s: f64, _: f64| ASPHALT.map(|c| c * pave.asphalt(s));
        let paved = [-self.half, self.half];
        self.piece(
            m,
            &road,
            Piece {
                s: all,
                lat: paved,
                z: SHADE_ASPHALT_Z,
                material: ASPHALT_NOISE,
            },
            &asphalt,
        );
        let paint = |s: f64, _: f64| PAINT.map(|c| c * pave.paint(s));
        let (e, lw) = (self.edge, self.line);
        for lat in [[e - lw, e + lw], [-e - lw, -e + lw]] {
            self.piece(
                m,
                &road,
                Piece {
                    s: all,
                    lat,
                    z: SHADE_PAINT_Z,
                    material: PAINT_MATERIAL,
                },
                &paint,
            );
        }
        let [dash, period] = self.dash;
        let mut k = (lo / period).floor() * period;
        while k < hi {
            let at = Piece {
                s: [k, k + dash],
                lat: [-lw, lw],
                z: SHADE_PAINT_Z,
                material: PAINT_MATERIAL,
            };
            self.piece(m, &road, at, &paint);
            k += period;
        }
    }

    /// The part of the outline `road` (arc length, lateral offset) within `at`'s arc
    /// lengths and lateral offsets, at its height, shaded.
    fn piece(
        &self,
        m: &mut Mesh,
        road: &[[f64; 2]],
        at: Piece,
        color: &dyn Fn(f64, f64) -> [f32; 3],
    ) {
        let Piece {
            s,
            lat,
            z,
            material,
        } = at;
        let part = clip_box(road, s, lat);
        if let Some(drape) = self.lay.drape {
            drape.lay(&part, &mut |placed, cut| {
                let colors: Vec<[f32; 3]> = cut.iter().map(|p| color(p[0], p[1])).collect();
                m.polygon(&raised(placed, z), &colors, SHADED, material);
            });
            return;
        }
        if part.len() < 3 {
            return;
        }
        let points: Vec<[f32; 3]> = part
            .iter()
            .map(|p| {
                let (x, y) = self.lay.track.offset_point(p[0], p[1]);
                lifted(x, y, z, self.lay.lift)
            })
            .collect();
        let colors: Vec<[f32; 3]> = part.iter().map(|p| color(p[0], p[1])).collect();
        m.polygon(&points, &colors, SHADED, material);
    }
}
