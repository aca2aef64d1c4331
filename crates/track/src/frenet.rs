//! Frenet projection: a pose in the plane to (arc length, lateral offset, heading error).
//!
//! The nearest centre-line sample is found by a local walk from the previous answer (the
//! car moves a few centimetres between queries), falling back to the sample grid when
//! there is no previous answer or the walk ends far from the road. The sample is then
//! refined by Newton's method on the exact curve of the adjoining segments (arc, straight
//! or clothoid, evaluated by [`advance`]), so the result is exact to rounding, not to the
//! sample spacing.

use crate::geometry::{CurvePoint, advance, wrap_angle};
use crate::track::Track;

/// A pose expressed relative to the route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frenet {
    /// Arc length of the foot point, metres (below 0 before the start, above the length
    /// past the target).
    pub s: f64,
    /// Signed distance from the centre line, metres, positive = left.
    pub lateral_from_centre: f64,
    /// Signed distance from the right-lane centre, metres, positive = left (towards the
    /// centre line). The expert keeps this near zero.
    pub lateral_offset: f64,
    /// Heading minus the route's tangent direction, radians in (-pi, pi].
    pub heading_error: f64,
    /// Centre-line curvature at the foot point, 1/m, positive = left.
    pub curvature: f64,
}

/// Stateful projector: remembers the last foot point to search locally next time.
#[derive(Debug, Clone, Default)]
pub struct Projector {
    hint: Option<usize>,
}

/// Beyond this distance from the last answer's sample the local walk is not trusted.
const LOCAL_TRUST_M: f64 = 15.0;

impl Projector {
    /// A projector with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the history (next query searches the grid).
    pub fn reset(&mut self) {
        self.hint = None;
    }

    /// Projects position (x, y) with heading `yaw` (radians) onto `track`.
    pub fn project(&mut self, track: &Track, x: f64, y: f64, yaw: f64) -> Frenet {
        let samples = track.samples();
        let d2 = |i: usize| {
            let p = &samples[i].point;
            (p.x - x).powi(2) + (p.y - y).powi(2)
        };
        let mut nearest = match self.hint {
            Some(h) => {
                let mut i = h;
                while i + 1 < samples.len() && d2(i + 1) < d2(i) {
                    i += 1;
                }
                while i > 0 && d2(i - 1) < d2(i) {
                    i -= 1;
                }
                Some(i).filter(|&i| d2(i) < LOCAL_TRUST_M * LOCAL_TRUST_M)
            }
            None => None,
        };
        if nearest.is_none() {
            nearest = track.grid().nearest(samples, x, y, 200.0);
        }
        let nearest = nearest.unwrap_or_else(|| {
            (0..samples.len())
                .min_by(|&a, &b| d2(a).total_cmp(&d2(b)))
                .unwrap_or(0)
        });
        self.hint = Some(nearest);

        // Refine on the segments either side of the nearest sample.
        let last_seg = samples.len() - 2;
        let mut best: Option<(f64, f64, CurvePoint)> = None; // (dist2, s, point)
        for seg in [nearest.saturating_sub(1), nearest.min(last_seg)] {
            let a = &samples[seg];
            let h = samples[seg + 1].s - a.s;
            // Extrapolate beyond the route's ends, clamp inside it.
            let lo = if seg == 0 { f64::NEG_INFINITY } else { 0.0 };
            let hi = if seg == last_seg { f64::INFINITY } else { h };
            let (sigma, base) = (a.sigma, a.point);
            let mut u = ((x - base.x) * base.heading.cos() + (y - base.y) * base.heading.sin())
                .clamp(lo, hi);
            for _ in 0..6 {
                let c = eval(base, sigma, u, h);
                let (dx, dy) = (x - c.x, y - c.y);
                let (t_x, t_y) = (c.heading.cos(), c.heading.sin());
                let g = dx * t_x + dy * t_y;
                let dg = -1.0 + (dx * -t_y + dy * t_x) * c.curvature;
                let step = if dg.abs() > 1e-9 { -g / dg } else { g };
                let nu = (u + step).clamp(lo, hi);
                let done = (nu - u).abs() < 1e-10;
                u = nu;
                if done {
                    break;
                }
            }
            let c = eval(base, sigma, u, h);
            let dist2 = (x - c.x).powi(2) + (y - c.y).powi(2);
            if best.is_none_or(|(b, _, _)| dist2 < b) {
                best = Some((dist2, a.s + u, c));
            }
        }
        let (_, s, c) = best.expect("two candidate segments");
        let lateral = -(x - c.x) * c.heading.sin() + (y - c.y) * c.heading.cos();
        Frenet {
            s,
            lateral_from_centre: lateral,
            lateral_offset: lateral - track.right_lane_offset(),
            heading_error: wrap_angle(yaw - c.heading),
            curvature: c.curvature,
        }
    }
}

/// Evaluates the segment starting at `base`; outside [0, h] (only at the route's ends) it
/// continues straight along the end tangent, matching [`Track::point_at`].
fn eval(base: CurvePoint, sigma: f64, u: f64, h: f64) -> CurvePoint {
    if u < 0.0 {
        let b = CurvePoint {
            curvature: 0.0,
            ..base
        };
        advance(b, 0.0, u)
    } else if u > h {
        let end = advance(base, sigma, h);
        advance(
            CurvePoint {
                curvature: 0.0,
                ..end
            },
            0.0,
            u - h,
        )
    } else {
        advance(base, sigma, u)
    }
}
