//! The varied world's relief: gentle grades that the road, everything beside it and the
//! camera follow.
//!
//! VBS3's roads run over terrain; a car on them pitches and rolls with the ground, and
//! what lies ahead rises into the view or drops out of it as the grade changes. The
//! relief is a seeded height field of the position (so that two stretches of road that
//! pass near each other agree, and the same place looks the same on every run): three
//! plane waves in seeded directions and phases, the shortest of a given wavelength and the
//! others 1.42 and 2 times as long (190, 270 and 380 m by default, as a road over rolling
//! country climbs and descends over a few hundred metres; shorter waves make a road that
//! dips and crests every few dozen metres, as a road draped over a coarse height map does).
//! Its grade is at most about 2.5 / wavelength per metre of amplitude (1.3 % per metre at
//! 190 m). It fades to nothing where the terrain's own relief does ([`crate::terrain`]), so
//! that the flat ground plane beyond meets it.
//!
//! Every vertex of the road's layers, the shadows and the terrain is lifted by the field
//! at its own position; a prism by the field at each corner; the camera by the field under
//! it, tilted to the surface's normal there ([`Relief::pose`]). The vehicle's dynamics stay
//! planar: at the thesis's fixed 20 km/h, grades of a few per cent change the lateral
//! dynamics by far less than the expert's own spread.
//!
//! Triangles interpolate the field linearly between their corners, so layers drawn from
//! different vertices would cross where the field curves: every layer along the road is
//! laid on one lattice lifted by the field ([`crate::drape`]), and the terrain beside it is
//! sunk below the road by more than its cells' chords can rise ([`Relief::sink`]).

use std::f64::consts::TAU;
use std::fmt;

use crate::camera::CameraPose;
use crate::mesh::Mix;
use crate::terrain::{CELL_M, FADE_M, RoadIndex, smooth};

/// The field's waves: (weight, wavelength as a multiple of the shortest); the weights sum
/// to 1.
const WAVES: [(f64, f64); 3] = [(0.4, 1.0), (0.35, 1.42), (0.25, 2.0)];
/// Height of the lowest ground above the terrain sunk under it, metres: the sunk terrain
/// stays above the ground plane (which would otherwise show through it).
const CLEARANCE_M: f64 = 0.05;
/// How far the road's chords may lie from the field, metres: the layers are draped on
/// the road's own lattice, so this is only how far the road may lie from the ground the
/// camera and the objects stand on.
const CHORD_M: f64 = 0.05;
/// Spacing of the camera's slope estimate (a central difference), metres.
const SLOPE_STEP_M: f64 = 0.5;

/// The relief of one track's world.
pub(crate) struct Relief {
    seed: u64,
    amplitude_m: f64,
    /// Height of the field's lowest ground, metres.
    base_m: f64,
    /// Per wave: weight, wave vector (x, y, radians per metre) and phase.
    waves: [(f64, [f64; 2], f64); 3],
    /// Per wave: weight and wavenumber (radians per metre).
    spectrum: [(f64, f64); 3],
    index: RoadIndex,
}

impl fmt::Debug for Relief {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Relief")
            .field("seed", &self.seed)
            .field("amplitude_m", &self.amplitude_m)
            .finish_non_exhaustive()
    }
}

impl Relief {
    /// The relief of amplitude `amplitude_m` (> 0) whose shortest wave is `wavelength_m`
    /// long, around the road `index`.
    pub(crate) fn new(seed: u64, amplitude_m: f64, wavelength_m: f64, index: RoadIndex) -> Self {
        let mut rng = Mix(seed);
        let spectrum = WAVES.map(|(w, f)| (w, TAU / (f * wavelength_m)));
        let waves = spectrum.map(|(w, k)| {
            let angle = TAU * rng.next();
            (w, [k * angle.cos(), k * angle.sin()], TAU * rng.next())
        });
        let mut relief = Self {
            seed,
            amplitude_m,
            base_m: 0.0,
            waves,
            spectrum,
            index,
        };
        relief.base_m = relief.sink() + CLEARANCE_M;
        relief
    }

    /// The field at (x, y) before its fade: valid for points within `FADE_M[0]` of the
    /// road, where the fade is 1 (the road's layers, its verges, props and shadows).
    pub(crate) fn near(&self, x: f64, y: f64) -> f64 {
        let waves: f64 = self
            .waves
            .iter()
            .map(|&(w, k, phase)| w * 0.5 * (1.0 + (k[0] * x + k[1] * y + phase).sin()))
            .sum();
        self.base_m + self.amplitude_m * waves
    }

    /// The ground's lift at (x, y), anywhere: [`Self::near`] faded out between
    /// `FADE_M`'s distances from the road.
    pub(crate) fn lift(&self, x: f64, y: f64) -> f64 {
        let d = self.index.distance(x, y);
        if d <= FADE_M[0] {
            return self.near(x, y);
        }
        self.near(x, y) * (1.0 - smooth((d - FADE_M[0]) / (FADE_M[1] - FADE_M[0])))
    }

    /// The steepest grade the field has anywhere (rise per metre).
    #[cfg(test)]
    pub(crate) fn steepest(&self) -> f64 {
        self.amplitude_m * self.spectrum.iter().map(|&(w, k)| w * 0.5 * k).sum::<f64>()
    }

    /// The highest the field reaches above the ground plane, metres.
    pub(crate) fn highest(&self) -> f64 {
        self.base_m + self.amplitude_m
    }

    /// How far the flat terrain beside the road is sunk below the field, metres: more than
    /// a terrain cell's triangle can rise above the field it interpolates (its diagonal's
    /// chord over the field's largest curvature), plus a margin.
    pub(crate) fn sink(&self) -> f64 {
        let diagonal = CELL_M * std::f64::consts::SQRT_2;
        self.curvature() * diagonal * diagonal / 8.0 + 0.03
    }

    /// The field's largest curvature (second derivative along any line), per metre: a
    /// wave w (1 + sin(k.x)) / 2 curves by at most w k^2 / 2.
    fn curvature(&self) -> f64 {
        self.amplitude_m
            * self
                .spectrum
                .iter()
                .map(|&(w, k)| w * 0.5 * k * k)
                .sum::<f64>()
    }

    /// The spacing of the road's stations on this relief, metres: the chord between two
    /// stations lies within `CHORD_M` of the field (at most 8 m, the flat road's).
    pub(crate) fn station_step(&self) -> f64 {
        (8.0 * CHORD_M / self.curvature()).sqrt().clamp(1.0, 8.0)
    }

    /// `pose` on the relief: its whole rig turned about the ground point under the eye
    /// from level to the surface's normal there, and lifted by the ground's height.
    pub(crate) fn pose(&self, pose: &CameraPose) -> CameraPose {
        let (x, y) = (pose.eye[0], pose.eye[1]);
        let h = SLOPE_STEP_M;
        // One road lookup per pose: within the unfaded reach, the field is the lift.
        let unfaded = self.index.distance(x, y) + h < FADE_M[0];
        let at = |x: f64, y: f64| {
            if unfaded {
                self.near(x, y)
            } else {
                self.lift(x, y)
            }
        };
        let gx = (at(x + h, y) - at(x - h, y)) / (2.0 * h);
        let gy = (at(x, y + h) - at(x, y - h)) / (2.0 * h);
        let l = (gx * gx + gy * gy + 1.0).sqrt();
        let n = [-gx / l, -gy / l, 1.0 / l];
        // The rotation taking up (0, 0, 1) to n, about the horizontal axis up x n.
        let (sin, cos) = ((n[0] * n[0] + n[1] * n[1]).sqrt(), n[2]);
        let turn = |v: [f64; 3]| -> [f64; 3] {
            if sin == 0.0 {
                return v;
            }
            let k = [-n[1] / sin, n[0] / sin, 0.0];
            let kxv = [
                k[1] * v[2] - k[2] * v[1],
                k[2] * v[0] - k[0] * v[2],
                k[0] * v[1] - k[1] * v[0],
            ];
            let kv = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
            [0, 1, 2].map(|i| v[i] * cos + kxv[i] * sin + k[i] * kv * (1.0 - cos))
        };
        let up = turn([0.0, 0.0, pose.eye[2]]);
        let z = at(x, y);
        CameraPose {
            eye: [x + up[0], y + up[1], z + up[2]],
            forward: turn(pose.forward),
            up: turn(pose.up),
        }
    }
}

#[cfg(test)]
mod tests {
    use lanekeep_track::Track;

    use super::*;
    use crate::camera::CameraConfig;

    fn straight() -> Track {
        let text = "name = \"straight\"\n[[element]]\ntype = \"straight\"\nlength_m = 2000.0\n";
        Track::from_toml_str(
            text,
            std::path::Path::new("straight.toml"),
            &lanekeep_track::Limits::default(),
        )
        .unwrap()
    }

    #[test]
    fn the_field_is_seeded_smooth_and_fades_away_from_the_road() {
        let t = straight();
        let r = Relief::new(5, 4.0, 190.0, RoadIndex::new(&t, t.length()));
        let mut lo = f64::MAX;
        let mut hi = f64::MIN;
        for k in 0..400 {
            let x = k as f64 * 5.0;
            let z = r.lift(x, 0.0);
            lo = lo.min(z);
            hi = hi.max(z);
            assert!((r.base_m..=r.highest()).contains(&z), "{z} at {x}");
            // The terrain sunk under the road stays above the ground plane.
            assert!(z - r.sink() > 0.0);
            let grade = (r.lift(x + 1.0, 0.0) - z).abs();
            assert!(grade <= r.steepest(), "a grade of {grade} at {x}");
            // Beyond the fade the ground is the flat plane's.
            assert_eq!(r.lift(x, FADE_M[1] + 1.0), 0.0);
            assert_eq!(r.lift(x, 30.0), r.near(x, 30.0));
        }
        assert!(hi - lo > 1.0, "the road rises and falls: {lo}..{hi}");
        let other = Relief::new(6, 4.0, 190.0, RoadIndex::new(&t, t.length()));
        assert_ne!(r.near(100.0, 0.0), other.near(100.0, 0.0));
    }

    #[test]
    fn the_camera_stands_on_the_ground_and_tilts_with_its_grade() {
        let t = straight();
        let r = Relief::new(5, 4.0, 190.0, RoadIndex::new(&t, t.length()));
        let cam = CameraConfig::default();
        let (mut up_hill, mut down_hill) = (0, 0);
        for k in 0..200 {
            let x = 10.0 + k as f64 * 9.0;
            let level = CameraPose::on_car(&cam, x, 0.0, 0.0);
            let p = r.pose(&level);
            let grade = (r.lift(x + 0.5, 0.0) - r.lift(x - 0.5, 0.0)) / 1.0;
            // Looking along +x, the view pitches with the grade, by its angle.
            let pitch = p.forward[2].asin() - level.forward[2].asin();
            assert!(
                (pitch - grade.atan()).abs() < 2e-3,
                "{pitch} vs {grade} at {x}"
            );
            if grade > 0.005 {
                up_hill += 1;
            } else if grade < -0.005 {
                down_hill += 1;
            }
            // The eye stays the camera's height above the ground, along the normal.
            let ground = r.lift(p.eye[0], p.eye[1]);
            assert!((p.eye[2] - ground - cam.height_m).abs() < 0.01);
            let n = p.forward.iter().map(|v| v * v).sum::<f64>();
            assert!((n - 1.0).abs() < 1e-9);
        }
        assert!(
            up_hill > 20 && down_hill > 20,
            "{up_hill} up, {down_hill} down"
        );
    }

    #[test]
    fn the_sunk_terrain_stays_below_the_field_between_its_cell_corners() {
        // Sample triangles of a terrain cell's size over the field: the plane through the
        // corners, sunk, never rises above the field inside them.
        let t = straight();
        let r = Relief::new(11, 6.0, 60.0, RoadIndex::new(&t, t.length()));
        let sink = r.sink();
        for i in 0..60 {
            for j in -2..2 {
                let (x0, y0) = (i as f64 * CELL_M, j as f64 * CELL_M);
                let z = |x: f64, y: f64| r.near(x, y);
                let (a, b, c) = (z(x0, y0), z(x0 + CELL_M, y0), z(x0 + CELL_M, y0 + CELL_M));
                for u in 0..=10 {
                    for v in 0..=u {
                        let (fu, fv) = (u as f64 / 10.0, v as f64 / 10.0);
                        let plane = a + (b - a) * (fu - fv) + (c - a) * fv;
                        let (x, y) = (x0 + fu * CELL_M, y0 + fv * CELL_M);
                        assert!(plane - sink < z(x, y) - 0.02, "at ({x}, {y})");
                    }
                }
            }
        }
    }
}
