//! The built scene: one mesh cut into chunks and groups along the route for view culling,
//! the ground plane under everything, and the relief the camera stands on.

use lanekeep_track::Track;

use std::sync::Arc;

use crate::camera::CameraPose;
use crate::frustum::Frustum;
use crate::mesh::{GRASS, Mesh, UP};
use crate::relief::Relief;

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
    /// groups that reach into the view volume, ranges of one chunk at most `JOIN_GAP`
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
