//! Shadows of the roadside objects on the flat ground and the road, from a fixed sun.
//!
//! An object is a stack of upright prisms; the shadow of a convex solid on a plane is the
//! convex hull of its corners projected along the sun's rays, and an object casts the hull
//! of its prisms' shadows. The outline is taken into the road's own coordinates (arc
//! length, lateral offset) and cut by each surface it falls on (grass, gravel shoulder,
//! asphalt, paint); each piece is drawn just above its surface, with that surface's
//! material and colour and a normal that faces away from the sun, so the scene's own
//! shader lights it with the ambient light alone: a shadow in the same pass, keeping the
//! texture beneath, with no second pipeline or blending.

/// Projects the point (x, y, z) along the sun's rays (`sun`, a unit vector towards the
/// sun, above the horizon) onto the ground.
fn project(p: [f64; 3], sun: [f64; 3]) -> [f64; 2] {
    let k = p[2] / sun[2];
    [p[0] - k * sun[0], p[1] - k * sun[1]]
}

/// The part of the polygon `poly` where `f(p) >= 0`, for `f` linear (Sutherland-Hodgman
/// against one half-plane).
pub(crate) fn clip(poly: &[[f64; 2]], f: impl Fn([f64; 2]) -> f64) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(poly.len() + 2);
    for (i, &a) in poly.iter().enumerate() {
        let b = poly[(i + 1) % poly.len()];
        let (fa, fb) = (f(a), f(b));
        if fa >= 0.0 {
            out.push(a);
        }
        if (fa >= 0.0) != (fb >= 0.0) {
            let t = fa / (fa - fb);
            out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
        }
    }
    out
}

/// The part of `poly` (in arc length and lateral offset) within lateral offsets `lat` and
/// arc lengths `s`.
pub(crate) fn clip_box(poly: &[[f64; 2]], s: [f64; 2], lat: [f64; 2]) -> Vec<[f64; 2]> {
    let p = clip(poly, |q| q[1] - lat[0]);
    let p = clip(&p, |q| lat[1] - q[1]);
    let p = clip(&p, |q| q[0] - s[0]);
    clip(&p, |q| s[1] - q[0])
}

/// The convex hull of `points`, counter-clockwise, without collinear points (Andrew's
/// monotone chain).
pub(crate) fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// The shadow outline of a stack of upright prisms, each over `corners` from height
/// `z[0]` to `z[1]`: the hull of all their shadows (one polygon an object, which fills
/// the gaps between a trunk's shadow and its crown's, too small to show in a model input).
pub(crate) fn prism_shadow<'a>(
    prisms: impl IntoIterator<Item = (&'a [[f64; 2]; 4], [f64; 2])>,
    sun: [f64; 3],
) -> Vec<[f64; 2]> {
    let pts: Vec<[f64; 2]> = prisms
        .into_iter()
        .flat_map(|(corners, z)| {
            corners
                .iter()
                .flat_map(move |c| z.map(|h| project([c[0], c[1], h], sun)))
        })
        .collect();
    convex_hull(&pts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(poly: &[[f64; 2]]) -> f64 {
        let n = poly.len();
        0.5 * (0..n)
            .map(|i| {
                let (a, b) = (poly[i], poly[(i + 1) % n]);
                a[0] * b[1] - a[1] * b[0]
            })
            .sum::<f64>()
    }

    #[test]
    fn the_hull_is_counter_clockwise_and_drops_inner_points() {
        let pts = [
            [0.0, 0.0],
            [2.0, 0.0],
            [2.0, 2.0],
            [0.0, 2.0],
            [1.0, 1.0],
            [1.0, 0.0],
        ];
        let h = convex_hull(&pts);
        assert_eq!(h.len(), 4, "{h:?}");
        assert!((area(&h) - 4.0).abs() < 1e-12);
    }

    #[test]
    fn clipping_keeps_the_part_inside() {
        let square = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
        let half = clip(&square, |p| 1.0 - p[0]);
        assert!((area(&half) - 2.0).abs() < 1e-12, "{half:?}");
        let corner = clip_box(&square, [1.0, 5.0], [-1.0, 0.5]);
        assert!((area(&corner) - 0.5).abs() < 1e-12, "{corner:?}");
        assert!(clip_box(&square, [3.0, 4.0], [0.0, 2.0]).len() < 3);
    }

    #[test]
    fn a_pole_casts_a_shadow_as_long_as_the_sun_is_low() {
        // Sun due east at 45 degrees: a 0.2 m square pole 5 m tall casts a shadow 5 m long
        // to the west of it.
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let c = [[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]];
        let h = prism_shadow([(&c, [0.0, 5.0])], [s, 0.0, s]);
        let west = h.iter().map(|p| p[0]).fold(f64::MAX, f64::min);
        assert!((west + 5.1).abs() < 1e-9, "{h:?}");
        assert!((area(&h) - 0.2 * 5.2).abs() < 1e-9, "{}", area(&h));
    }
}
