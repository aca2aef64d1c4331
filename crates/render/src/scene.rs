//! Scene meshes built from a track: grass, asphalt, white markings, roadside objects.

use lanekeep_track::Track;
use serde::{Deserialize, Serialize};

use std::sync::Arc;

use crate::camera::CameraPose;
use crate::frustum::Frustum;
use crate::relief::Relief;
use crate::run_out::{run_out_length, run_out_points};
use crate::world::{World, build_varied};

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

/// The varied world's relief amplitude by default, metres.
pub const DEFAULT_RELIEF_M: f64 = 0.0;
/// The largest relief amplitude accepted, metres.
pub const MAX_RELIEF_M: f64 = 10.0;
/// The relief's shortest wavelength by default, metres.
pub const DEFAULT_RELIEF_WAVELENGTH_M: f64 = 190.0;

/// Scene dressing and light (defaults: the thesis's sunny, unobstructed view, in the
/// varied world).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Which world: `varied` (VBS3-like country) or `clean` (one asphalt, one grass, flat).
    pub kind: World,
    /// Seed of the roadside objects' placement.
    pub seed: u64,
    /// Average spacing of roadside trees along each side, metres (0: none).
    pub tree_spacing_m: f64,
    /// Spacing of white delineator posts along each side, metres (0: none).
    pub post_spacing_m: f64,
    /// Sun elevation above the horizon, degrees.
    pub sun_elevation_deg: f64,
    /// Sun azimuth, degrees counter-clockwise from east.
    pub sun_azimuth_deg: f64,
    /// Distance at which haze hides about 63 % of a colour, metres.
    pub haze_m: f64,
    /// Amplitude of the varied world's relief, metres (0: flat ground under the road; see
    /// the varied world's documentation). The clean world is flat whatever this says.
    pub relief_m: f64,
    /// Length of the relief's shortest wave, metres (the others are 1.42 and 2 times as
    /// long): shorter waves dip and crest more often, and more steeply for one amplitude.
    pub relief_wavelength_m: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            kind: World::Varied,
            seed: 7,
            tree_spacing_m: 35.0,
            post_spacing_m: 50.0,
            sun_elevation_deg: 55.0,
            sun_azimuth_deg: 200.0,
            haze_m: 900.0,
            relief_m: DEFAULT_RELIEF_M,
            relief_wavelength_m: DEFAULT_RELIEF_WAVELENGTH_M,
        }
    }
}

impl SceneConfig {
    /// Checks ranges; the error names the field (`world.haze_m`). Renderers are built
    /// from a checked config only: a spacing near zero would place objects by the million.
    pub fn validate(&self) -> crate::error::Result<()> {
        let bad = |field: &str, reason: String| crate::error::RenderError::Invalid {
            field: format!("world.{field}"),
            reason,
        };
        let spacing = |name: &str, v: f64, lo: f64| {
            if v.is_finite() && (v == 0.0 || (lo..=10_000.0).contains(&v)) {
                Ok(())
            } else {
                Err(bad(
                    name,
                    format!("{v} must be 0 (none) or within {lo}..=10000"),
                ))
            }
        };
        spacing("tree_spacing_m", self.tree_spacing_m, 2.0)?;
        spacing("post_spacing_m", self.post_spacing_m, 1.0)?;
        let within = |name: &str, v: f64, lo: f64, hi: f64| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(bad(name, format!("{v} is outside {lo}..={hi}")))
            }
        };
        within("sun_elevation_deg", self.sun_elevation_deg, 5.0, 90.0)?;
        within("sun_azimuth_deg", self.sun_azimuth_deg, -360.0, 360.0)?;
        within("haze_m", self.haze_m, 10.0, 1.0e6)?;
        within("relief_m", self.relief_m, 0.0, MAX_RELIEF_M)?;
        within(
            "relief_wavelength_m",
            self.relief_wavelength_m,
            40.0,
            5000.0,
        )?;
        Ok(())
    }

    /// The clean world with the default dressing and light: the scene as lanekeep drew
    /// it before the varied world, pixel for pixel.
    pub fn clean() -> Self {
        Self {
            kind: World::Clean,
            relief_m: 0.0,
            ..Self::default()
        }
    }
}

/// Sky colour (linear RGB) behind everything.
pub const SKY: [f32; 3] = [0.53, 0.72, 0.92];
pub(crate) const GRASS: [f32; 3] = [0.30, 0.52, 0.20];
const ASPHALT: [f32; 3] = [0.26, 0.26, 0.27];
pub(crate) const PAINT: [f32; 3] = [0.93, 0.93, 0.90];
const TRUNK: [f32; 3] = [0.36, 0.25, 0.15];
const CROWN: [f32; 3] = [0.16, 0.38, 0.13];
const POST: [f32; 3] = [0.90, 0.90, 0.88];

pub(crate) const UP: [f32; 3] = [0.0, 0.0, 1.0];

/// A flat surface drawn on the ground: height (small offsets keep paint above asphalt above
/// grass without z-fighting), colour and material.
#[derive(Clone, Copy)]
struct Surface {
    z: f32,
    color: [f32; 3],
    material: f32,
}

const ROAD: Surface = Surface {
    z: 0.01,
    color: ASPHALT,
    material: 2.0,
};
/// Height of painted markings above the ground plane, metres.
pub const PAINT_HEIGHT_M: f32 = 0.02;

const LINE: Surface = Surface {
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
    fn quad(&mut self, p: [[f32; 3]; 4], n: [f32; 3], color: [f32; 3], material: f32) {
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
    fn ground_box(&mut self, centre: [f32; 2], half: [f32; 2], z: [f32; 2], color: [f32; 3]) {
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
    fn strip(&mut self, track: &Track, ss: &[f64], lat: [f64; 2], surface: Surface) {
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

/// A stretch of the scene, skipped as a whole when it lies behind the camera, beyond its
/// far distance or outside its view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chunk {
    /// First index in [`Scene::mesh`]'s index list.
    pub first_index: u32,
    /// Number of indices.
    pub index_count: u32,
    /// Centre of the bounding circle (x, y).
    pub centre: [f64; 2],
    /// Radius of the bounding circle, with heights added, so that it also bounds a ball
    /// around the centre on the ground: a vertex's planar distance plus its height is at
    /// least its distance.
    pub radius: f64,
    /// Drawn whatever the camera (the ground plane).
    pub always: bool,
    /// Its triangles' groups: `Scene::groups[first_group..first_group + group_count]`.
    pub first_group: u32,
    /// Number of groups.
    pub group_count: u32,
}

/// A run of at most [`GROUP_TRIANGLES`] consecutive triangles of one chunk, with a ball
/// that bounds them: the unit of culling against the view volume.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Group {
    /// First index in [`Scene::mesh`]'s index list.
    pub first_index: u32,
    /// Number of indices.
    pub index_count: u32,
    /// Centre of the bounding ball.
    pub centre: [f64; 3],
    /// Its radius.
    pub radius: f64,
}

/// Triangles per [`Group`]. A chunk's triangles come in build order, a strip's quads
/// along the route and each object's faces together, so a run of consecutive triangles is
/// compact in space. Small groups fit the view closely; adjacent kept groups are drawn in
/// one call, so their number costs little.
pub const GROUP_TRIANGLES: usize = 16;

/// Kept ranges of one chunk this few indices apart (two groups) are drawn as one: a
/// software rasterizer spends more on a draw call than on clipping away the few triangles
/// between. Ranges of two chunks are never joined: lavapipe was seen to draw a sub-pixel
/// sliver at a crest differently when one draw spanned several chunks than when each
/// chunk was drawn alone (apparently its vertex stage rounds otherwise over a wide index
/// range), so a view's draws stay within the chunks that [`Drawing::AllAhead`] draws
/// whole.
///
/// [`Drawing::AllAhead`]: crate::Drawing::AllAhead
const JOIN_GAP: u32 = 6 * GROUP_TRIANGLES as u32;

/// The scene: one mesh, cut into chunks along the route for view culling.
#[derive(Debug, Clone, Default)]
pub struct Scene {
    /// All geometry.
    pub mesh: Mesh,
    /// Chunks in route order; the first is the ground.
    pub chunks: Vec<Chunk>,
    /// The chunks' triangle groups, in index order.
    pub groups: Vec<Group>,
    /// The ground's relief, which the camera follows (none: flat).
    pub(crate) relief: Option<Arc<Relief>>,
}

/// Length of route per chunk, metres.
const CHUNK_M: f64 = 40.0;

impl Scene {
    /// `pose`, given as if the ground were flat (a car's camera at its height above z = 0,
    /// level or tilted with the body), on this scene's ground: lifted by the relief under
    /// the eye and turned to the slope there. Unchanged where the ground is flat.
    pub fn on_ground(&self, pose: &CameraPose) -> CameraPose {
        match &self.relief {
            Some(r) => r.pose(pose),
            None => *pose,
        }
    }

    /// The ground's height at (x, y), metres (0 where it is flat).
    pub fn ground_height(&self, x: f64, y: f64) -> f64 {
        self.relief.as_ref().map_or(0.0, |r| r.lift(x, y))
    }

    pub(crate) fn close_chunk(&mut self, first: usize, always: bool) {
        let count = self.mesh.indices.len() - first;
        if count == 0 {
            return;
        }
        let verts: Vec<[f32; 3]> = self.mesh.indices[first..]
            .iter()
            .map(|&i| self.mesh.vertices[i as usize].position)
            .collect();
        let n = verts.len() as f64;
        let cx = verts.iter().map(|p| f64::from(p[0])).sum::<f64>() / n;
        let cy = verts.iter().map(|p| f64::from(p[1])).sum::<f64>() / n;
        let radius = verts
            .iter()
            .map(|p| (f64::from(p[0]) - cx).hypot(f64::from(p[1]) - cy) + f64::from(p[2]).abs())
            .fold(0.0, f64::max);
        let first_group = self.groups.len();
        let mut start = first;
        while start < self.mesh.indices.len() {
            let end = (start + 3 * GROUP_TRIANGLES).min(self.mesh.indices.len());
            let pts: Vec<[f64; 3]> = self.mesh.indices[start..end]
                .iter()
                .map(|&i| self.mesh.vertices[i as usize].position.map(f64::from))
                .collect();
            let m = pts.len() as f64;
            let centre = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).sum::<f64>() / m);
            let radius = pts
                .iter()
                .map(|p| {
                    let d = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
                    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
                })
                .fold(0.0, f64::max);
            self.groups.push(Group {
                first_index: start as u32,
                index_count: (end - start) as u32,
                centre,
                radius,
            });
            start = end;
        }
        self.chunks.push(Chunk {
            first_index: first as u32,
            index_count: count as u32,
            centre: [cx, cy],
            radius,
            always,
            first_group: first_group as u32,
            group_count: (self.groups.len() - first_group) as u32,
        });
    }

    /// Chunks worth drawing from `eye` looking along `forward` (x, y), within `far` metres:
    /// those ahead of the camera's vertical plane, and of those, with `view`, only the ones
    /// that reach into the view volume (which leaves the image bit-identical; see
    /// [`Frustum`]).
    pub fn visible<'a>(
        &'a self,
        eye: [f64; 3],
        forward: [f64; 3],
        far: f64,
        view: Option<&'a Frustum>,
    ) -> impl Iterator<Item = &'a Chunk> {
        let fl = forward[0].hypot(forward[1]).max(1e-9);
        let (fx, fy) = (forward[0] / fl, forward[1] / fl);
        self.chunks.iter().filter(move |c| {
            if c.always {
                return true;
            }
            let (dx, dy) = (c.centre[0] - eye[0], c.centre[1] - eye[1]);
            let d = dx.hypot(dy);
            let ahead = d - c.radius < far && dx * fx + dy * fy > -c.radius;
            ahead && !view.is_some_and(|f| f.excludes([c.centre[0], c.centre[1], 0.0], c.radius))
        })
    }

    /// The index ranges to draw for one view, in order, into `out` (cleared first):
    /// without `view`, every chunk [`Scene::visible`] gives, whole; with it, only their
    /// groups that reach into the view volume, ranges of one chunk at most [`JOIN_GAP`]
    /// indices apart joined into one (with the triangles between, which the view clips
    /// away). Either way
    /// the triangles that can reach the image are drawn, in the same order.
    pub fn draws(
        &self,
        eye: [f64; 3],
        forward: [f64; 3],
        far: f64,
        view: Option<&Frustum>,
        out: &mut Vec<std::ops::Range<u32>>,
    ) {
        out.clear();
        for c in self.visible(eye, forward, far, view) {
            let Some(f) = view else {
                out.push(c.first_index..c.first_index + c.index_count);
                continue;
            };
            let groups = &self.groups[c.first_group as usize..][..c.group_count as usize];
            let first = out.len();
            for g in groups.iter().filter(|g| !f.excludes(g.centre, g.radius)) {
                let r = g.first_index..g.first_index + g.index_count;
                let open = out.len() > first;
                match out.last_mut() {
                    Some(last) if open && r.start >= last.end && r.start - last.end <= JOIN_GAP => {
                        last.end = r.end
                    }
                    _ => out.push(r),
                }
            }
        }
    }
}

/// A roadside object: (s, x, y, tree, height, radius).
type Object = (f64, f64, f64, bool, f64, f64);

/// Builds the scene of `track`, seen by a camera whose far plane is `far_m` away: the road
/// goes on past the target for that far where it can ([`run_out_length`]), so that no view
/// from the route sees it end.
pub fn build_scene(track: &Track, cfg: &SceneConfig, far_m: f64) -> Scene {
    build_scene_seen_from(track, cfg, far_m, f64::INFINITY)
}

/// [`build_scene`] for cameras no higher than `eye_m` above the road: the tops of the
/// varied world's objects above that are left out, since no such camera sees them (it
/// stands on the road, which is flat).
pub fn build_scene_seen_from(track: &Track, cfg: &SceneConfig, far_m: f64, eye_m: f64) -> Scene {
    match cfg.kind {
        World::Clean => build_clean(track, cfg, far_m),
        World::Varied => build_varied(track, cfg, far_m, eye_m),
    }
}

/// The ground plane as the first chunk, drawn whatever the camera: the route's bounds,
/// padded by 1,500 m or, for a longer run-out, enough to hold it. Whenever the pad holds
/// the run-out (a far plane under ~1.4 km) its corners stay where they were, and with them
/// the grass's pixels along the route.
pub(crate) fn ground(sc: &mut Scene, track: &Track, run_out: f64) {
    let (x0, y0, x1, y1) = track.bounds();
    let pad = (run_out + 100.0).max(1500.0);
    let g = |x: f64, y: f64| [x as f32, y as f32, 0.0];
    sc.mesh.quad(
        [
            g(x0 - pad, y0 - pad),
            g(x1 + pad, y0 - pad),
            g(x1 + pad, y1 + pad),
            g(x0 - pad, y1 + pad),
        ],
        UP,
        GRASS,
        1.0,
    );
    sc.close_chunk(0, true);
}

/// The route's chunks, then the run-out's, each at most [`CHUNK_M`] long (one, the whole
/// route, for a route of length zero).
pub(crate) fn chunk_bounds(track: &Track, scene_end: f64) -> Vec<(f64, f64)> {
    let mut bounds = Vec::new();
    for (from, to) in [(0.0, track.length()), (track.length(), scene_end)] {
        let n = ((to - from) / CHUNK_M).ceil() as usize;
        bounds.extend((0..n).map(|k| {
            (
                from + k as f64 * CHUNK_M,
                (from + (k + 1) as f64 * CHUNK_M).min(to),
            )
        }));
    }
    if bounds.is_empty() {
        bounds.push((0.0, track.length()));
    }
    bounds
}

/// The clean world (see [`World::Clean`]).
fn build_clean(track: &Track, cfg: &SceneConfig, far_m: f64) -> Scene {
    let mut sc = Scene::default();
    let run_out = run_out_length(track, far_m);
    let scene_end = track.length() + run_out;
    let beyond = run_out_points(track, run_out);
    ground(&mut sc, track, run_out);

    let road = track.road();
    let half = 0.5 * road.road_width_m;
    let stations = road_stations(track, 1.5, 8.0);
    let mk = track.markings();
    let e = track.edge_line_offset();
    let lw = 0.5 * mk.line_width_m;
    // Keeps a tree of crown radius `r` at (x, y) off the road: the route's (tight bends
    // bring other stretches near) and the run-out's.
    let clear = |x: f64, y: f64, r: f64| {
        let keep = half + r + 2.0;
        track
            .samples()
            .iter()
            .all(|p| (p.point.x - x).hypot(p.point.y - y) > keep)
            && beyond.iter().all(|&(bx, by)| (bx - x).hypot(by - y) > keep)
    };
    // Objects are placed for the whole route first (so chunking does not change them),
    // then for the run-out from a stream of their own (so the route's stay where they were).
    let mut objects: Vec<Object> = Vec::new();
    let trees = |rng: &mut Mix, side: f64, from: f64, to: f64, objects: &mut Vec<Object>| {
        if cfg.tree_spacing_m <= 0.0 {
            return;
        }
        let mut s = from + cfg.tree_spacing_m * rng.next();
        while s < to {
            let lat = side * (half + 5.0 + 12.0 * rng.next());
            let (x, y) = track.offset_point(s, lat);
            let h = 4.0 + 3.0 * rng.next();
            let r = 1.2 + 1.0 * rng.next();
            if clear(x, y, r) {
                objects.push((s, x, y, true, h, r));
            }
            s += cfg.tree_spacing_m * (0.5 + rng.next());
        }
    };
    let mut rng = Mix(cfg.seed ^ 0x6C61_6E65_6B65_6570);
    for side in [1.0, -1.0] {
        if cfg.post_spacing_m > 0.0 {
            let mut s = 0.5 * cfg.post_spacing_m;
            while s < scene_end {
                let (x, y) = track.offset_point(s, side * (half + 1.2));
                objects.push((s, x, y, false, 1.0, 0.06));
                s += cfg.post_spacing_m;
            }
        }
        trees(&mut rng, side, 0.0, track.length(), &mut objects);
    }
    let mut rng = Mix(cfg.seed ^ 0x7275_6E2D_6F75_7421);
    for side in [1.0, -1.0] {
        trees(&mut rng, side, track.length(), scene_end, &mut objects);
    }

    for (a, b) in chunk_bounds(track, scene_end) {
        let first = sc.mesh.indices.len();
        let mut ss: Vec<f64> = vec![a];
        ss.extend(stations.iter().copied().filter(|&s| s > a && s < b));
        ss.push(b);
        let m = &mut sc.mesh;
        m.strip(track, &ss, [-half, half], ROAD);
        m.strip(track, &ss, [e - lw, e + lw], LINE);
        m.strip(track, &ss, [-e - lw, -e + lw], LINE);
        let period = mk.dash_m + mk.gap_m;
        let mut s = (a / period).ceil() * period;
        while s < b {
            let end = (s + mk.dash_m).min(scene_end);
            m.strip(track, &[s, 0.5 * (s + end), end], [-lw, lw], LINE);
            s += period;
        }
        for &(_, x, y, tree, h, r) in objects.iter().filter(|o| o.0 >= a && o.0 < b) {
            let (c, h, r) = ([x as f32, y as f32], h as f32, r as f32);
            if tree {
                m.ground_box(c, [0.18, 0.18], [0.0, 0.45 * h], TRUNK);
                m.ground_box(c, [r, r], [0.35 * h, h], CROWN);
            } else {
                m.ground_box(c, [r, r], [0.0, h], POST);
            }
        }
        sc.close_chunk(first, false);
    }
    sc
}

/// Unit vector towards the sun.
pub fn sun_direction(cfg: &SceneConfig) -> [f32; 3] {
    let (el, az) = (
        cfg.sun_elevation_deg.to_radians(),
        cfg.sun_azimuth_deg.to_radians(),
    );
    [
        (el.cos() * az.cos()) as f32,
        (el.cos() * az.sin()) as f32,
        el.sin() as f32,
    ]
}
