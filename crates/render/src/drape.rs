//! On a relief, one surface under every layer along the road.
//!
//! The road's layers (the verge, the shoulder, the asphalt, its wear, cracks and patches,
//! the markings and the shadows on all of them) lie a few millimetres above one another.
//! On flat ground each is a plane at its own height, so they keep their order whatever
//! their triangles. Over a relief they do not: a triangle interpolates the field between
//! its own corners, so two layers drawn from different corners depart from each other by
//! the field's curvature over their triangles (centimetres on a short relief), and a dash
//! or a patch sinks under the asphalt in places.
//!
//! The drape is the mechanism that rules this out: a lattice over the road's arc length
//! (its stations) and lateral offset (a few columns from verge to verge), its nodes lifted
//! by the field, each cell cut into two triangles. Every layer's outline (a convex polygon
//! in arc length and lateral offset) is cut to the lattice's triangles, and each piece is
//! laid on its triangle's plane by the triangle's own affine map. So every layer is the same
//! piecewise-planar surface raised by its own height, exactly, and no two can cross.

use lanekeep_track::Track;

use crate::shadow::clip;

/// Columns of the lattice across the road, from the right verge's outer edge to the left's.
pub(crate) const COLUMNS: usize = 6;

/// A polygon in (arc length, lateral offset), metres.
pub(crate) type Outline = [[f64; 2]];

/// The lattice the road's layers are laid on.
#[derive(Debug, Clone)]
pub(crate) struct Drape {
    /// Arc lengths of the lattice's rows, ascending.
    stations: Vec<f64>,
    /// Per row: the columns' lateral offsets, ascending.
    columns: Vec<[f64; COLUMNS]>,
    /// Per row and column: the node's position, lifted by the field.
    nodes: Vec<[[f64; 3]; COLUMNS]>,
}

/// Pieces smaller than this (square metres) are dropped: a layer that only touches a
/// triangle's edge leaves a sliver of no area there.
const SLIVER_M2: f64 = 1e-6;
/// A corner whose edges span less than this (twice a triangle's area, square metres)
/// is taken as straight.
const CORNER_M2: f64 = 1e-6;

impl Drape {
    /// The lattice over `track` at `stations` (ascending, distinct), with the columns
    /// `columns(s)` (ascending) and nodes lifted by `lift(x, y)`.
    pub(crate) fn new(
        track: &Track,
        stations: Vec<f64>,
        columns: impl Fn(f64) -> [f64; COLUMNS],
        lift: &dyn Fn(f64, f64) -> f64,
    ) -> Self {
        let columns: Vec<[f64; COLUMNS]> = stations.iter().map(|&s| columns(s)).collect();
        let nodes = stations
            .iter()
            .zip(&columns)
            .map(|(&s, cols)| {
                cols.map(|l| {
                    let (x, y) = track.offset_point(s, l);
                    [x, y, lift(x, y)]
                })
            })
            .collect();
        Self {
            stations,
            columns,
            nodes,
        }
    }

    /// Cuts the convex, counter-clockwise polygon `outline` (arc length, lateral offset)
    /// to the lattice's triangles and calls `emit` with each piece: its corners laid on
    /// the lattice (x, y, height) and the same corners in arc length and lateral offset.
    /// What lies outside the lattice is left out.
    pub(crate) fn lay(&self, outline: &Outline, emit: &mut dyn FnMut(&[[f64; 3]], &Outline)) {
        if outline.len() < 3 {
            return;
        }
        let (lo, hi) = outline.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
            (lo.min(p[0]), hi.max(p[0]))
        });
        let (lat_lo, lat_hi) = outline.iter().fold((f64::MAX, f64::MIN), |(lo, hi), p| {
            (lo.min(p[1]), hi.max(p[1]))
        });
        // The rows whose intervals overlap [lo, hi].
        let first = self
            .stations
            .partition_point(|&s| s <= lo)
            .saturating_sub(1);
        let last = self.stations.partition_point(|&s| s < hi);
        for i in first..last.min(self.stations.len().saturating_sub(1)) {
            let (a, b) = (self.stations[i], self.stations[i + 1]);
            if b <= lo || a >= hi {
                continue;
            }
            for j in 0..COLUMNS - 1 {
                let cols = [self.columns[i], self.columns[i + 1]];
                let bottom = cols[0][j].min(cols[1][j]);
                let top = cols[0][j + 1].max(cols[1][j + 1]);
                if top <= lat_lo || bottom >= lat_hi {
                    continue;
                }
                // The cell's corners, counter-clockwise with arc length as x and lateral
                // offset as y, and its two triangles.
                let corner =
                    |r: usize, c: usize| ([self.stations[i + r], cols[r][c]], self.nodes[i + r][c]);
                let cell = [
                    corner(0, j),
                    corner(1, j),
                    corner(1, j + 1),
                    corner(0, j + 1),
                ];
                for tri in [[cell[0], cell[1], cell[2]], [cell[0], cell[2], cell[3]]] {
                    let param = tri.map(|c| c.0);
                    let area = cross(param[0], param[1], param[2]);
                    if area <= 0.0 {
                        continue; // a column pinched to nothing on the inside of a bend
                    }
                    let mut cut = outline.to_vec();
                    for e in 0..3 {
                        let (a, b) = (param[e], param[(e + 1) % 3]);
                        cut = clip(&cut, |q| cross(a, b, q));
                    }
                    convex(&mut cut);
                    if cut.len() < 3 || polygon_area(&cut) < SLIVER_M2 {
                        continue;
                    }
                    let placed: Vec<[f64; 3]> = cut
                        .iter()
                        .map(|&q| {
                            let u = cross(q, param[1], param[2]) / area;
                            let v = cross(param[0], q, param[2]) / area;
                            let w = 1.0 - u - v;
                            let n = tri.map(|c| c.1);
                            [0, 1, 2].map(|k| u * n[0][k] + v * n[1][k] + w * n[2][k])
                        })
                        .collect();
                    emit(&placed, &cut);
                }
            }
        }
    }
}

/// Twice the signed area of the triangle (a, b, c): positive when counter-clockwise.
fn cross(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

fn polygon_area(p: &[[f64; 2]]) -> f64 {
    (1..p.len() - 1)
        .map(|k| cross(p[0], p[k], p[k + 1]))
        .sum::<f64>()
        * 0.5
}

/// Drops the corners of `poly` where it does not turn left (within `CORNER_M2`): a
/// repeated point, a point on a straight edge, a reflex corner of an outline that the
/// road's curve bent a little. What is left is convex, so each fan triangle of it faces up.
fn convex(poly: &mut Vec<[f64; 2]>) {
    while poly.len() >= 3 {
        let n = poly.len();
        match (0..n)
            .find(|&i| cross(poly[(i + n - 1) % n], poly[i], poly[(i + 1) % n]) <= CORNER_M2)
        {
            Some(i) => {
                poly.remove(i);
            }
            None => return,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track() -> Track {
        let text = "name = \"bend\"\n[[element]]\ntype = \"straight\"\nlength_m = 50.0\n\
                    [[element]]\ntype = \"arc\"\nradius_m = 40.0\nangle_deg = 90.0\ndirection = \"left\"\n";
        Track::from_toml_str(
            text,
            std::path::Path::new("bend.toml"),
            &lanekeep_track::Limits::default(),
        )
        .unwrap()
    }

    fn field(x: f64, y: f64) -> f64 {
        1.5 * (0.11 * x + 0.3).sin() * (0.07 * y + 0.9).cos()
    }

    fn drape(t: &Track) -> Drape {
        let stations: Vec<f64> = (0..=40).map(|k| f64::from(k) * t.length() / 40.0).collect();
        Drape::new(t, stations, |_| [-8.0, -3.5, -1.7, 1.7, 3.5, 8.0], &field)
    }

    /// The lattice's own height at `q` (arc length, lateral offset): the plane of the
    /// piece of a tiny square around it.
    fn height_at(d: &Drape, q: [f64; 2]) -> f64 {
        let e = 0.01;
        let square = [
            [q[0] - e, q[1] - e],
            [q[0] + e, q[1] - e],
            [q[0] + e, q[1] + e],
            [q[0] - e, q[1] + e],
        ];
        let mut z = None;
        d.lay(&square, &mut |p, c| {
            if z.is_none() && contains(c, q) {
                z = Some(plane(p, c, q));
            }
        });
        z.expect("q lies on the lattice")
    }

    /// Whether the convex polygon `c` holds `q`.
    fn contains(c: &Outline, q: [f64; 2]) -> bool {
        (0..c.len()).all(|k| cross(c[k], c[(k + 1) % c.len()], q) >= -1e-12)
    }

    /// The height at `q` of the plane of the piece `p` laid from `c`, through its first
    /// three corners.
    fn plane(p: &[[f64; 3]], c: &Outline, q: [f64; 2]) -> f64 {
        let area = cross(c[0], c[1], c[2]);
        let u = cross(q, c[1], c[2]) / area;
        let v = cross(c[0], q, c[2]) / area;
        u * p[0][2] + v * p[1][2] + (1.0 - u - v) * p[2][2]
    }

    #[test]
    fn pieces_cover_the_outline_and_lie_on_the_lattice() {
        let t = track();
        let d = drape(&t);
        // A patch across several rows and columns, at an angle.
        let outline = [[12.3, -2.9], [31.0, -2.0], [29.5, 2.4], [14.0, 1.1]];
        let (mut area, mut pieces) = (0.0, 0);
        d.lay(&outline, &mut |placed, cut| {
            pieces += 1;
            area += polygon_area(cut);
            assert_eq!(placed.len(), cut.len());
            for (p, q) in placed.iter().zip(cut) {
                // On the plane of the lattice, within the chord of the field.
                assert!((p[2] - height_at(&d, *q)).abs() < 1e-9, "{p:?} at {q:?}");
                assert!((p[2] - field(p[0], p[1])).abs() < 0.2);
                // Near where the track puts the point (the lattice's chords sag).
                let (x, y) = t.offset_point(q[0], q[1]);
                assert!((p[0] - x).hypot(p[1] - y) < 0.05);
            }
            assert!(polygon_area(cut) > 0.0, "counter-clockwise");
        });
        assert!(pieces > 10, "{pieces} pieces");
        assert!((area - polygon_area(&outline)).abs() < 1e-9, "{area}");
        // Beyond the columns nothing is laid.
        let mut n = 0;
        d.lay(&[[10.0, 9.0], [12.0, 9.0], [12.0, 10.0]], &mut |_, _| {
            n += 1
        });
        assert_eq!(n, 0);
    }

    #[test]
    fn two_outlines_laid_on_one_place_get_one_height() {
        // Layers drawn from different corners meet the same surface wherever they overlap:
        // a long band and a short dash agree at every corner of the dash's pieces, which
        // the band's own triangles do not have.
        let t = track();
        let d = drape(&t);
        let mut corners: Vec<([f64; 2], f64)> = Vec::new();
        let dash = [[60.3, -0.1], [63.3, -0.1], [63.3, 0.1], [60.3, 0.1]];
        d.lay(&dash, &mut |p, q| {
            corners.extend(q.iter().zip(p).map(|(q, p)| (*q, p[2])));
        });
        assert!(corners.len() >= 8, "{corners:?}");
        let band = [[40.0, -1.0], [80.0, -1.0], [80.0, 1.0], [40.0, 1.0]];
        let mut checked = 0;
        d.lay(&band, &mut |p, c| {
            for &(q, z) in &corners {
                if contains(c, q) {
                    let at = plane(p, c, q);
                    assert!((at - z).abs() < 1e-9, "{q:?}: {at} vs {z}");
                    checked += 1;
                }
            }
        });
        assert!(checked >= corners.len(), "{checked}");
    }
}
