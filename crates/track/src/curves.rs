//! Curves as a driver sees them: maximal runs of elements that turn one way (a clothoid
//! in, an arc, a clothoid out), and the rule that compares curves across tracks.

use crate::format::Direction;
use crate::track::Track;

/// One curve of a route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Curve {
    /// Which way it turns.
    pub direction: Direction,
    /// Arc length where it begins (its entry transition included), metres.
    pub start_s: f64,
    /// Arc length where it ends, metres.
    pub end_s: f64,
    /// Smallest radius along it, metres.
    pub min_radius_m: f64,
    /// Heading change, degrees (positive).
    pub turning_deg: f64,
}

impl Curve {
    /// Whether `other` turns the same way with a smallest radius within `rel` (a fraction)
    /// of this curve's.
    pub fn resembles(&self, other: &Curve, rel: f64) -> bool {
        self.direction == other.direction
            && (other.min_radius_m - self.min_radius_m).abs() <= rel * self.min_radius_m
    }
}

impl Track {
    /// Whether `other` is the same road as this one whatever its file, name or start pose:
    /// the same length (within 0.5 m), lane layout and curvature at every metre of arc
    /// length (within 1e-6 per metre, a radius of 1,000 km).
    pub fn same_road_as(&self, other: &Track) -> bool {
        if (self.length() - other.length()).abs() > 0.5
            || self.road().lane_width_m != other.road().lane_width_m
        {
            return false;
        }
        let n = self.length().min(other.length()).floor() as usize;
        (0..=n).all(|k| {
            let s = k as f64;
            (self.point_at(s).curvature - other.point_at(s).curvature).abs() < 1e-6
        })
    }

    /// The route's curves in order. A curve is a maximal run of curved elements whose
    /// curvature keeps one sign; an S-bend is two curves with no straight between them.
    pub fn curves(&self) -> Vec<Curve> {
        let mut out: Vec<Curve> = Vec::new();
        let mut open: Option<Curve> = None;
        for e in self.elements() {
            let (k0, k1) = (e.spec.curvature_start, e.spec.curvature_end);
            let peak = if k0.abs() >= k1.abs() { k0 } else { k1 };
            let end_s = e.start_s + e.spec.length_m;
            let turning = (0.5 * (k0 + k1) * e.spec.length_m).abs().to_degrees();
            if peak == 0.0 {
                out.extend(open.take());
                continue;
            }
            let direction = if peak > 0.0 {
                Direction::Left
            } else {
                Direction::Right
            };
            match open.as_mut() {
                Some(c) if c.direction == direction => {
                    c.end_s = end_s;
                    c.min_radius_m = c.min_radius_m.min(1.0 / peak.abs());
                    c.turning_deg += turning;
                }
                _ => {
                    out.extend(open.take());
                    open = Some(Curve {
                        direction,
                        start_s: e.start_s,
                        end_s,
                        min_radius_m: 1.0 / peak.abs(),
                        turning_deg: turning,
                    });
                }
            }
        }
        out.extend(open);
        out
    }
}

/// Pairs of consecutive curves less than `gap_m` apart (the sequences a driver meets one
/// right after the other: S-bends and tight chains).
pub fn sequences(curves: &[Curve], gap_m: f64) -> Vec<(Curve, Curve)> {
    curves
        .windows(2)
        .filter(|w| w[1].start_s - w[0].end_s < gap_m)
        .map(|w| (w[0], w[1]))
        .collect()
}
