//! The scene's geometry: vertices, the triangle list and the shapes it is built from, the
//! palette, and the small seeded generator objects are placed with.

use lanekeep_track::Track;

/// One vertex: position, normal, colour, material (see `shaders/scene.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Vertex {
    /// Track coordinates, z up.
    pub position: [f32; 3],
    /// Unit normal.
    pub normal: [f32; 3],
    /// Linear RGB albedo.
    pub color: [f32; 3],
    /// 0 plain, 1 grass, 2 asphalt, 3 paint.
    pub material: f32,
}

/// Sky colour (linear RGB) behind everything.
pub const SKY: [f32; 3] = [0.53, 0.72, 0.92];
pub(crate) const GRASS: [f32; 3] = [0.30, 0.52, 0.20];
pub(crate) const ASPHALT: [f32; 3] = [0.26, 0.26, 0.27];
pub(crate) const PAINT: [f32; 3] = [0.93, 0.93, 0.90];
pub(crate) const TRUNK: [f32; 3] = [0.36, 0.25, 0.15];
pub(crate) const CROWN: [f32; 3] = [0.16, 0.38, 0.13];
pub(crate) const POST: [f32; 3] = [0.90, 0.90, 0.88];

pub(crate) const UP: [f32; 3] = [0.0, 0.0, 1.0];

/// A flat surface drawn on the ground: height (small offsets keep paint above asphalt above
/// grass without z-fighting), colour and material.
#[derive(Clone, Copy)]
pub(crate) struct Surface {
    z: f32,
    color: [f32; 3],
    material: f32,
}

pub(crate) const ROAD: Surface = Surface {
    z: 0.01,
    color: ASPHALT,
    material: 2.0,
};
/// Height of painted markings above the ground plane, metres.
pub const PAINT_HEIGHT_M: f32 = 0.02;

pub(crate) const LINE: Surface = Surface {
    z: PAINT_HEIGHT_M,
    color: PAINT,
    material: 3.0,
};

/// Triangle list of the whole scene.
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    /// Vertices.
    pub vertices: Vec<Vertex>,
    /// Triangle indices.
    pub indices: Vec<u32>,
}

impl Mesh {
    pub(crate) fn quad(&mut self, p: [[f32; 3]; 4], n: [f32; 3], color: [f32; 3], material: f32) {
        self.quad_colors(p, n, [color; 4], material);
    }

    /// A quad with a colour per vertex.
    pub(crate) fn quad_colors(
        &mut self,
        p: [[f32; 3]; 4],
        n: [f32; 3],
        colors: [[f32; 3]; 4],
        material: f32,
    ) {
        let base = self.vertices.len() as u32;
        for (position, color) in p.into_iter().zip(colors) {
            self.vertices.push(Vertex {
                position,
                normal: n,
                color,
                material,
            });
        }
        self.indices
            .extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
    }

    /// An upright prism over the counter-clockwise footprint `corners` from height `z[0]`
    /// to `z[1]` above the ground's `lift` at each corner: its top and four sides (the
    /// bottom is never seen). A top above `eye_m`, which no camera looks down on, is left
    /// out.
    pub(crate) fn prism(
        &mut self,
        corners: [[f64; 2]; 4],
        z: [f64; 2],
        lift: [f64; 4],
        color: [f32; 3],
        eye_m: f64,
    ) {
        let c = corners.map(|p| [p[0] as f32, p[1] as f32]);
        let top = z[1] <= eye_m;
        let at = |k: usize, h: f64| (h + lift[k]) as f32;
        if top {
            let p = [0, 1, 2, 3].map(|k| [c[k][0], c[k][1], at(k, z[1])]);
            self.quad(p, UP, color, 0.0);
        }
        for i in 0..4 {
            let j = (i + 1) % 4;
            let (a, b) = (c[i], c[j]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l = dx.hypot(dy).max(1e-9);
            self.quad(
                [
                    [a[0], a[1], at(i, z[0])],
                    [b[0], b[1], at(j, z[0])],
                    [b[0], b[1], at(j, z[1])],
                    [a[0], a[1], at(i, z[1])],
                ],
                [dy / l, -dx / l, 0.0],
                color,
                0.0,
            );
        }
    }

    /// A flat convex polygon (counter-clockwise seen from above), a colour per vertex, as
    /// a fan.
    pub(crate) fn polygon(
        &mut self,
        points: &[[f32; 3]],
        colors: &[[f32; 3]],
        normal: [f32; 3],
        material: f32,
    ) {
        if points.len() < 3 {
            return;
        }
        let base = self.vertices.len() as u32;
        for (&position, &color) in points.iter().zip(colors) {
            self.vertices.push(Vertex {
                position,
                normal,
                color,
                material,
            });
        }
        for k in 1..points.len() as u32 - 1 {
            self.indices
                .extend_from_slice(&[base, base + k, base + k + 1]);
        }
    }

    /// An axis-aligned box on the ground at (x, y) (five faces; the bottom is never seen).
    pub(crate) fn ground_box(
        &mut self,
        centre: [f32; 2],
        half: [f32; 2],
        z: [f32; 2],
        color: [f32; 3],
    ) {
        let (x0, x1, y0, y1) = (
            centre[0] - half[0],
            centre[0] + half[0],
            centre[1] - half[1],
            centre[1] + half[1],
        );
        let [z0, z1] = z;
        self.quad(
            [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]],
            UP,
            color,
            0.0,
        );
        self.quad(
            [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]],
            [0.0, -1.0, 0.0],
            color,
            0.0,
        );
        self.quad(
            [[x1, y1, z0], [x0, y1, z0], [x0, y1, z1], [x1, y1, z1]],
            [0.0, 1.0, 0.0],
            color,
            0.0,
        );
        self.quad(
            [[x0, y1, z0], [x0, y0, z0], [x0, y0, z1], [x0, y1, z1]],
            [-1.0, 0.0, 0.0],
            color,
            0.0,
        );
        self.quad(
            [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]],
            [1.0, 0.0, 0.0],
            color,
            0.0,
        );
    }

    /// A strip between lateral offsets `lat[0]` and `lat[1]` along arc lengths `ss`.
    pub(crate) fn strip(&mut self, track: &Track, ss: &[f64], lat: [f64; 2], surface: Surface) {
        let [a, b] = lat;
        for w in ss.windows(2) {
            let p = |s: f64, l: f64| {
                let (x, y) = track.offset_point(s, l);
                [x as f32, y as f32, surface.z]
            };
            self.quad(
                [p(w[0], b), p(w[0], a), p(w[1], a), p(w[1], b)],
                UP,
                surface.color,
                surface.material,
            );
        }
    }
}

/// Arc lengths for the road mesh: dense where the road bends (a station every
/// `turn_deg` of heading), sparse on straights (every `step_m`, at most 8 m).
pub(crate) fn road_stations(track: &Track, turn_deg: f64, step_m: f64) -> Vec<f64> {
    let step_m = step_m.min(8.0);
    let mut out = vec![0.0];
    let mut last_heading = track.point_at(0.0).heading;
    let mut last_s = 0.0;
    for p in track.samples().iter().skip(1) {
        let bent = (p.point.heading - last_heading).abs() > turn_deg.to_radians();
        if bent || p.s - last_s >= step_m || p.s >= track.length() {
            out.push(p.s);
            last_heading = p.point.heading;
            last_s = p.s;
        }
    }
    if *out.last().unwrap_or(&0.0) < track.length() {
        out.push(track.length());
    }
    out
}

/// SplitMix64: a tiny seeded generator for object placement.
pub(crate) struct Mix(pub(crate) u64);

impl Mix {
    pub(crate) fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}
