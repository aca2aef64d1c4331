//! Exact evaluation of constant-curvature-rate curves (straights, arcs, clothoids).
//!
//! Along an element the heading is quadratic in arc length, `theta(u) = theta0 + k0 u +
//! sigma u^2 / 2`, and the position is the integral of `(cos theta, sin theta)`. Arcs and
//! straights have closed forms; clothoids (Fresnel integrals) are integrated with 8-point
//! Gauss-Legendre quadrature over pieces of at most [`MAX_PIECE_M`], which is exact to
//! rounding for the curvatures a road has (the integrand is analytic and the phase change
//! over a piece is far below one radian).

/// A point on a curve with its tangent direction and curvature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurvePoint {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Tangent direction, radians counter-clockwise from +x.
    pub heading: f64,
    /// Signed curvature, 1/m (positive = turning left).
    pub curvature: f64,
}

/// Longest piece integrated with one Gauss-Legendre rule.
pub const MAX_PIECE_M: f64 = 1.0;

const GL_NODES: [f64; 4] = [
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
const GL_WEIGHTS: [f64; 4] = [
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];

/// Advances `p` by arc length `u` (may be negative) along a curve whose curvature changes
/// at `sigma` (1/m^2) per metre.
pub fn advance(p: CurvePoint, sigma: f64, u: f64) -> CurvePoint {
    let k = p.curvature;
    let heading = p.heading + k * u + 0.5 * sigma * u * u;
    let curvature = k + sigma * u;
    if sigma == 0.0 {
        let (x, y) = if k.abs() < 1e-12 {
            (p.x + u * p.heading.cos(), p.y + u * p.heading.sin())
        } else {
            (
                p.x + (heading.sin() - p.heading.sin()) / k,
                p.y - (heading.cos() - p.heading.cos()) / k,
            )
        };
        return CurvePoint {
            x,
            y,
            heading,
            curvature,
        };
    }
    let pieces = (u.abs() / MAX_PIECE_M).ceil().max(1.0) as usize;
    let h = u / pieces as f64;
    let (mut x, mut y) = (p.x, p.y);
    for i in 0..pieces {
        let a = i as f64 * h;
        let mid = a + 0.5 * h;
        let half = 0.5 * h;
        let (mut sx, mut sy) = (0.0, 0.0);
        for (node, w) in GL_NODES.iter().zip(GL_WEIGHTS) {
            for t in [mid - half * node, mid + half * node] {
                let th = p.heading + k * t + 0.5 * sigma * t * t;
                sx += w * th.cos();
                sy += w * th.sin();
            }
        }
        x += half * sx;
        y += half * sy;
    }
    CurvePoint {
        x,
        y,
        heading,
        curvature,
    }
}

/// Longest stretch of a clothoid integrated from one exact anchor when sampling it (see
/// [`sample`]). Longer than any transition a road has (the repository's are 10-25 m), so
/// those are sampled straight from their start.
pub const ANCHOR_SPAN_M: f64 = 32.0;

/// Samples an element starting at `start` (whose curvature is the element's start
/// curvature) with curvature rate `sigma`: calls `emit(j, point)` for the points at arc
/// length `j * h`, `j` in `0..n`, and returns the point at `length`.
///
/// Each point is advanced from an anchor at most [`ANCHOR_SPAN_M`] before it, so the
/// quadrature work grows linearly with the element's length: advancing every sample of a
/// 10 km clothoid from its start took 10 s, so a 100 km one some 17 minutes. The first
/// anchor is `start` and each next one is advanced from the last, so an element no longer
/// than the span (and every straight and arc, whose closed forms cost nothing) is sampled
/// exactly as `advance(start, sigma, j * h)`; beyond it the anchors carry a rounding error
/// of about one unit in the last place per anchor.
pub fn sample(
    start: CurvePoint,
    sigma: f64,
    length: f64,
    n: usize,
    h: f64,
    mut emit: impl FnMut(usize, CurvePoint),
) -> CurvePoint {
    let span = if sigma == 0.0 {
        usize::MAX
    } else {
        ((ANCHOR_SPAN_M / h).floor() as usize).max(1)
    };
    let (mut anchor, mut anchor_j) = (start, 0);
    for j in 0..n {
        if j - anchor_j == span {
            anchor = advance(anchor, sigma, h * span as f64);
            anchor_j = j;
        }
        let p = if j == anchor_j {
            anchor
        } else {
            advance(anchor, sigma, h * (j - anchor_j) as f64)
        };
        emit(j, p);
    }
    if anchor_j == 0 {
        advance(start, sigma, length)
    } else {
        advance(anchor, sigma, length - h * anchor_j as f64)
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a.rem_euclid(two_pi);
    if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_closed_form_matches_quadrature() {
        // A clothoid with a vanishing sigma goes through the quadrature path and must agree
        // with the closed-form arc.
        let p = CurvePoint {
            x: 1.0,
            y: -2.0,
            heading: 0.3,
            curvature: 1.0 / 40.0,
        };
        let a = advance(p, 0.0, 30.0);
        let b = advance(p, 1e-300, 30.0);
        assert!((a.x - b.x).abs() < 1e-10 && (a.y - b.y).abs() < 1e-10);
    }

    #[test]
    fn clothoid_matches_fresnel_series() {
        // Standard clothoid from the origin: theta = s^2 / (2 A^2). Compare with the
        // Fresnel power series x = sum (-1)^n s^(4n+1) / ((4n+1) (2A^2)^(2n) (2n)!).
        let a2 = 50.0_f64 * 50.0;
        let s = 40.0_f64;
        let p0 = CurvePoint {
            x: 0.0,
            y: 0.0,
            heading: 0.0,
            curvature: 0.0,
        };
        let end = advance(p0, 1.0 / a2, s);
        let (mut x, mut y) = (0.0, 0.0);
        let mut fact = 1.0_f64;
        for n in 0..20 {
            let nn = n as f64;
            if n > 0 {
                fact *= (2.0 * nn - 1.0) * (2.0 * nn);
            }
            let c = (2.0 * a2).powi(2 * n);
            let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
            x += sign * s.powi(4 * n + 1) / ((4.0 * nn + 1.0) * c * fact);
            y += sign * s.powi(4 * n + 3)
                / ((4.0 * nn + 3.0) * c * fact * (2.0 * nn + 1.0) * (2.0 * a2));
        }
        assert!((end.x - x).abs() < 1e-9, "{} vs {}", end.x, x);
        assert!((end.y - y).abs() < 1e-9, "{} vs {}", end.y, y);
        assert!((end.heading - s * s / (2.0 * a2)).abs() < 1e-12);
    }

    fn sampled(
        start: CurvePoint,
        sigma: f64,
        length: f64,
        h: f64,
    ) -> (Vec<CurvePoint>, CurvePoint) {
        let n = (length / h).round() as usize;
        let mut points = Vec::new();
        let end = sample(start, sigma, length, n, h, |j, p| {
            assert_eq!(j, points.len());
            points.push(p);
        });
        (points, end)
    }

    #[test]
    fn sampling_within_one_anchor_span_is_advancing_from_the_start() {
        let start = CurvePoint {
            x: 3.0,
            y: -1.0,
            heading: 0.7,
            curvature: -1.0 / 90.0,
        };
        // A clothoid exactly one span long, an arc and a straight far longer: the same bits
        // as advancing each sample from the start.
        for (sigma, length) in [(1e-4, ANCHOR_SPAN_M), (0.0, 500.0)] {
            let (points, end) = sampled(start, sigma, length, 0.5);
            for (j, p) in points.iter().enumerate() {
                assert_eq!(*p, advance(start, sigma, 0.5 * j as f64), "sample {j}");
            }
            assert_eq!(end, advance(start, sigma, length));
        }
    }

    #[test]
    fn long_clothoids_are_sampled_from_chained_anchors_to_rounding() {
        let start = CurvePoint {
            x: 1_000.0,
            y: 2_000.0,
            heading: -0.4,
            curvature: 0.0,
        };
        let (sigma, length, h) = (1.0 / (2_000.0 * 50.0), 2_000.0, 0.4);
        let (points, end) = sampled(start, sigma, length, h);
        assert_eq!(points.len(), 5_000);
        let mut worst = 0.0_f64;
        for (j, p) in points
            .iter()
            .enumerate()
            .step_by(37)
            .chain([(4_999, &points[4_999])])
        {
            let exact = advance(start, sigma, h * j as f64);
            worst = worst.max((p.x - exact.x).abs().max((p.y - exact.y).abs()));
            assert!((p.heading - exact.heading).abs() < 1e-12, "sample {j}");
            assert!((p.curvature - exact.curvature).abs() < 1e-15, "sample {j}");
        }
        let exact = advance(start, sigma, length);
        worst = worst.max((end.x - exact.x).abs().max((end.y - exact.y).abs()));
        // 62 anchors of rounding on coordinates of about 2 km.
        assert!(worst < 1e-9, "{worst} m");
        // Beyond the first span the anchors take over, so the bits are not the start's.
        assert!(
            points[200..]
                .iter()
                .enumerate()
                .any(|(j, p)| *p != advance(start, sigma, h * (j + 200) as f64))
        );
    }

    #[test]
    fn wrap_angle_range() {
        assert!((wrap_angle(3.0 * std::f64::consts::PI) - std::f64::consts::PI).abs() < 1e-12);
        assert!((wrap_angle(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap_angle(7.0) - (7.0 - std::f64::consts::TAU)).abs() < 1e-12);
    }
}
