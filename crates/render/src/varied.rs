//! The varied world's assembly (see [`World::Varied`]): VBS3's kind of country within the
//! thesis's conditions (sunny, paved roads with white markings, an unobstructed view):
//! asphalt that changes along the route, shoulders and verges that vary, gently rolling
//! terrain away from the road, several kinds of vegetation at several distances, forest
//! edges, poles, signs and guard rails, and their shadows on the road. It is seeded per
//! track (the scene's seed mixed with the track's name), so a track looks the same on every
//! run and two tracks do not look alike.
//!
//! [`World::Varied`]: crate::World::Varied

mod lay;
mod shade;

use std::sync::Arc;

use lanekeep_track::Track;

use crate::config::{SceneConfig, sun_direction};
use crate::drape::{COLUMNS, Drape};
use crate::mesh::{GRASS, PAINT, road_stations};
use crate::pavement::Pavement;
use crate::props::{Prism, Site};
use crate::relief::Relief;
use crate::run_out::run_out_length;
use crate::scene::{Scene, chunk_bounds};
use crate::shadow::prism_shadow;
use crate::terrain::{CELL_M, FADE_M, FLOOR_M, RoadIndex, Terrain};
use lay::{
    ASPHALT, ASPHALT_NOISE, GRASS_NOISE, GRAVEL, Lay, PAINT_MATERIAL, PLAIN, VERGE_M, scale,
};
use shade::Shade;

/// Layer heights, bottom up: each surface lies above the one it covers.
const VERGE_Z: f32 = 0.005;
const SHOULDER_Z: f32 = 0.007;
const ROAD_Z: f32 = 0.01;
const WEAR_Z: f32 = 0.012;
const CRACK_Z: f32 = 0.014;
const PATCH_Z: f32 = 0.016;
const PAINT_Z: f32 = crate::mesh::PAINT_HEIGHT_M;
/// Heading change between road stations in bends, degrees (the clean world takes 1.5):
/// the chords sag under 2 cm even at a 30 m radius, which no 200x66 input resolves.
const TURN_DEG: f64 = 4.0;

/// Mixed into the world's seed for the relief's field.
const RELIEF_SALT: u64 = 0x7E11_EF00;

/// FNV-1a of a track's name: mixed into the scene's seed so that each track has its own
/// world.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xCBF2_9CE4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01B3)
    })
}

/// The largest lateral offset that stays clear of the centre of curvature on the inside
/// of a bend at `s` on side `side`, so that bands do not fold over themselves.
fn inner_limit(track: &Track, side: f64, s: f64) -> f64 {
    let kappa = track.point_at(s).curvature;
    if side * kappa > 0.0 {
        0.9 / kappa.abs()
    } else {
        f64::INFINITY
    }
}

/// The lateral offset (from the centre line, on side `side`) of the verge's outer edge at
/// `s`: `VERGE_M` beyond the paved edge, less on the inside of a tight bend.
fn verge_outer(track: &Track, half: f64, side: f64, s: f64) -> f64 {
    (half + VERGE_M).min(inner_limit(track, side, s)).max(half)
}

/// The varied world's scene (see [`crate::World::Varied`]).
pub(crate) fn build_varied(track: &Track, cfg: &SceneConfig, far_m: f64, eye_m: f64) -> Scene {
    let mut sc = Scene::default();
    let seed = cfg.seed ^ name_hash(track.name());
    let run_out = run_out_length(track, far_m);
    let scene_end = track.length() + run_out;
    crate::scene::ground(&mut sc, track, run_out);

    let road = track.road();
    let half = 0.5 * road.road_width_m;
    let index = RoadIndex::new(track, scene_end);
    let relief = (cfg.relief_m > 0.0).then(|| {
        Arc::new(Relief::new(
            seed ^ RELIEF_SALT,
            cfg.relief_m,
            cfg.relief_wavelength_m,
            index.clone(),
        ))
    });
    // Everything but the terrain lies within the relief's unfaded reach of the road.
    let near = |x: f64, y: f64| relief.as_ref().map_or(0.0, |r| r.near(x, y));
    let sink = relief.as_ref().map_or(0.0, |r| r.sink());
    // A camera may stand as high above an object's foot as the relief rises.
    let eye_m = eye_m + relief.as_ref().map_or(0.0, |r| r.highest());
    let terrain = Terrain::new(seed, half);
    let pave = Pavement::new(seed, half, scene_end);
    let props = Site {
        track,
        index: &index,
        terrain: &terrain,
        half,
        end: scene_end,
        seed,
        tree_spacing_m: cfg.tree_spacing_m,
        post_spacing_m: cfg.post_spacing_m,
    }
    .place();

    let bounds = chunk_bounds(track, scene_end);
    let cells = terrain_cells(
        track,
        &index,
        &terrain,
        relief.is_some(),
        &bounds,
        scene_end,
    );
    // On a relief the road's chords between stations must follow the field too.
    let step = relief.as_ref().map_or(8.0, |r| r.station_step());
    let mut stations = road_stations(track, TURN_DEG, step);
    stations.extend(pave.joints());
    if relief.is_some() {
        // The run-out's road follows the field as closely as the route's.
        let n = (run_out / step).ceil();
        stations.extend((1..n as usize).map(|k| track.length() + k as f64 * run_out / n));
    }
    stations.sort_by(f64::total_cmp);
    stations.dedup();
    let mk = track.markings();
    let e = track.edge_line_offset();
    let lw = 0.5 * mk.line_width_m;
    let lane = track.right_lane_offset().abs();
    // On a relief every layer along the road is draped on one lattice (see
    // `crate::drape`), whose rows are every station and every chunk's ends.
    let drape = relief.is_some().then(|| {
        let mut rows = stations.clone();
        rows.extend(bounds.iter().flat_map(|&(a, b)| [a, b]));
        rows.sort_by(f64::total_cmp);
        rows.dedup();
        // The edge lines' inner edges are columns too, so that each line is a cell of its
        // own rather than cut by the paved cell's diagonal.
        let line = (e - lw).clamp(0.1 * half, 0.9 * half);
        let columns = |s: f64| -> [f64; COLUMNS] {
            [
                -verge_outer(track, half, -1.0, s),
                -half,
                -line,
                line,
                half,
                verge_outer(track, half, 1.0, s),
            ]
        };
        Drape::new(track, rows, columns, &near)
    });
    let lay = Lay {
        track,
        lift: &near,
        drape: drape.as_ref(),
    };
    let sun = sun_direction(cfg).map(f64::from);
    let shade = Shade {
        lay,
        pave: &pave,
        half,
        edge: e,
        line: lw,
        dash: [mk.dash_m, mk.dash_m + mk.gap_m],
    };
    // The flat ground beside the road is sunk under the road's layers on a relief.
    let grass_at = |x: f64, y: f64| {
        let d = index.distance(x, y);
        let h = terrain.height(x, y, d);
        let ground = relief.as_ref().map_or(0.0, |r| {
            r.lift(x, y) - if h <= FLOOR_M { sink } else { 0.0 }
        });
        (h + ground, scale(GRASS, terrain.tint(x, y, d)))
    };

    for (k, &(a, b)) in bounds.iter().enumerate() {
        let first = sc.mesh.indices.len();
        let mut ss: Vec<f64> = vec![a];
        ss.extend(stations.iter().copied().filter(|&s| s > a && s < b));
        ss.push(b);
        let m = &mut sc.mesh;
        // Bottom up, so that the reversed draw meets the top layers first.
        for &(i, j) in &cells[k] {
            let (x0, y0) = (i as f64 * CELL_M, j as f64 * CELL_M);
            let corners =
                [(0.0, 0.0), (CELL_M, 0.0), (CELL_M, CELL_M), (0.0, CELL_M)].map(|(dx, dy)| {
                    let (x, y) = (x0 + dx, y0 + dy);
                    let (h, c) = grass_at(x, y);
                    ([x as f32, y as f32, h as f32], c)
                });
            let p = corners.map(|c| c.0);
            // The normal of the quad's mean plane (the cross product of its diagonals).
            let (d1, d2) = (
                [p[2][0] - p[0][0], p[2][1] - p[0][1], p[2][2] - p[0][2]],
                [p[3][0] - p[1][0], p[3][1] - p[1][1], p[3][2] - p[1][2]],
            );
            let n = [
                d1[1] * d2[2] - d1[2] * d2[1],
                d1[2] * d2[0] - d1[0] * d2[2],
                d1[0] * d2[1] - d1[1] * d2[0],
            ];
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            m.quad_colors(p, n.map(|v| v / l), corners.map(|c| c.1), GRASS_NOISE);
        }
        // The bands off the paved width and on it take every second or fourth station on
        // flat ground: they lie on or under the road's own edges, so their chords do not
        // show, and triangles are most of a frame's cost on a software rasterizer. On a
        // relief every band is cut at each of the drape's rows whatever its own stations,
        // so each takes every station.
        let (ss2, ss3) = if relief.is_some() {
            (ss.clone(), ss.clone())
        } else {
            (every(&ss, 2), every(&ss, 4))
        };
        for side in [1.0, -1.0] {
            // Verge: the grass's own colour at its outer edge, where it meets the ground;
            // its inner edge lies under the shoulder.
            let lat = |s: f64| {
                let outer = verge_outer(track, half, side, s);
                if side > 0.0 {
                    [half, outer]
                } else {
                    [-outer, -half]
                }
            };
            let verge = |s: f64, outer_edge: bool| {
                // `band`'s `outer` is the larger lateral offset.
                let far = outer_edge == (side > 0.0);
                if far {
                    GRASS
                } else {
                    scale(GRASS, pave.verge(side, s))
                }
            };
            lay.band(m, &ss3, lat, VERGE_Z, verge, GRASS_NOISE);
            // The shoulder reaches under the road's edge on flat ground, so that no gap
            // opens between them; on the drape they share the paved edge's nodes.
            let under = if relief.is_some() { 0.0 } else { 0.05 };
            let lat = |s: f64| {
                let w = half + pave.shoulder(side, s);
                if side > 0.0 {
                    [half - under, w]
                } else {
                    [-w, -half + under]
                }
            };
            let gravel = |s: f64, _| GRAVEL.map(|c| c * pave.gravel(side, s));
            lay.band(m, &ss2, lat, SHOULDER_Z, gravel, ASPHALT_NOISE);
        }
        let asphalt = |s: f64, _| ASPHALT.map(|c| c * pave.asphalt(s));
        lay.band(m, &ss, |_| [-half, half], ROAD_Z, asphalt, ASPHALT_NOISE);
        for run in runs(&ss2, |s| pave.worn(s)) {
            for centre in [-lane, lane] {
                for wheel in [-0.8, 0.8] {
                    let l = centre + wheel;
                    let dark = |s: f64, _| ASPHALT.map(|c| c * 0.91 * pave.asphalt(s));
                    lay.band(m, &run, |_| [l - 0.2, l + 0.2], WEAR_Z, dark, ASPHALT_NOISE);
                }
            }
        }
        for (list, z, material) in [
            (&pave.cracks, CRACK_Z, PLAIN),
            (&pave.patches, PATCH_Z, ASPHALT_NOISE),
        ] {
            for p in list.iter().filter(|p| p.s[0] >= a && p.s[0] < b) {
                let tone = |s: f64, _| ASPHALT.map(|c| c * p.tone * pave.asphalt(s));
                let mid = 0.5 * (p.s[0] + p.s[1]);
                lay.band(m, &[p.s[0], mid, p.s[1]], |_| p.lat, z, tone, material);
            }
        }
        let paint = |s: f64, _| PAINT.map(|c| c * pave.paint(s));
        lay.band(m, &ss, |_| [e - lw, e + lw], PAINT_Z, paint, PAINT_MATERIAL);
        lay.band(
            m,
            &ss,
            |_| [-e - lw, -e + lw],
            PAINT_Z,
            paint,
            PAINT_MATERIAL,
        );
        let period = mk.dash_m + mk.gap_m;
        let mut s = (a / period).ceil() * period;
        while s < b {
            let end = (s + mk.dash_m).min(scene_end);
            lay.band(m, &[s, end], |_| [-lw, lw], PAINT_Z, paint, PAINT_MATERIAL);
            s += period;
        }
        let here: Vec<&Prism> = props.iter().filter(|p| p.s >= a && p.s < b).collect();
        let casting: Vec<&&Prism> = here.iter().filter(|p| p.shadow).collect();
        for object in casting.chunk_by(|a, b| a.object == b.object) {
            let outline = prism_shadow(object.iter().map(|p| (&p.corners, p.z)), sun);
            shade.cast(m, &outline, object[0].s);
        }
        for p in &here {
            // On a relief, an object standing on the flat ground reaches below the sunk
            // terrain, and each corner follows the ground under it.
            let z = if relief.is_some() && p.z[0] <= FLOOR_M {
                [p.z[0] - sink - 0.1, p.z[1]]
            } else {
                p.z
            };
            let lift = p.corners.map(|c| near(c[0], c[1]));
            m.prism(p.corners, z, lift, p.color, eye_m);
        }
        sc.close_chunk(first, false);
    }
    sc.relief = relief;
    sc
}

/// Every `k`-th of the stations `ss`, the first and the last always.
fn every(ss: &[f64], k: usize) -> Vec<f64> {
    let mut out: Vec<f64> = ss.iter().copied().step_by(k).collect();
    if let (Some(&last), Some(&kept)) = (ss.last(), out.last())
        && kept != last
    {
        out.push(last);
    }
    out
}

/// The maximal runs of consecutive stations where `keep` holds, each at least two long.
fn runs(ss: &[f64], keep: impl Fn(f64) -> bool) -> Vec<Vec<f64>> {
    let mut out: Vec<Vec<f64>> = Vec::new();
    let mut cur: Vec<f64> = Vec::new();
    for &s in ss {
        if keep(s) {
            cur.push(s);
        } else {
            if cur.len() >= 2 {
                out.push(std::mem::take(&mut cur));
            }
            cur.clear();
        }
    }
    if cur.len() >= 2 {
        out.push(cur);
    }
    out
}

/// The terrain's cells, as lattice coordinates, for each chunk of `bounds`: a cell goes
/// with the chunk of the road nearest its centre, and only cells with a vertex off the flat
/// ground plane are kept (raised by a hill, or within the reach of a `relief`).
fn terrain_cells(
    track: &Track,
    index: &RoadIndex,
    terrain: &Terrain,
    relief: bool,
    bounds: &[(f64, f64)],
    end: f64,
) -> Vec<Vec<(i64, i64)>> {
    let mut out = vec![Vec::new(); bounds.len()];
    let reach = terrain.reach() + CELL_M;
    let (mut x0, mut y0, mut x1, mut y1) = track.bounds();
    let (ex, ey) = track.offset_point(end, 0.0);
    x0 = x0.min(ex) - reach;
    y0 = y0.min(ey) - reach;
    x1 = x1.max(ex) + reach;
    y1 = y1.max(ey) + reach;
    let (i0, i1) = ((x0 / CELL_M).floor() as i64, (x1 / CELL_M).ceil() as i64);
    let (j0, j1) = ((y0 / CELL_M).floor() as i64, (y1 / CELL_M).ceil() as i64);
    let width = (i1 - i0 + 1) as usize;
    let raised: Vec<bool> = (j0..=j1)
        .flat_map(|j| (i0..=i1).map(move |i| (i, j)))
        .map(|(i, j)| {
            let (x, y) = (i as f64 * CELL_M, j as f64 * CELL_M);
            let d = index.distance(x, y);
            terrain.height(x, y, d) > FLOOR_M || (relief && d < FADE_M[1])
        })
        .collect();
    let at = |i: i64, j: i64| raised[(j - j0) as usize * width + (i - i0) as usize];
    for j in j0..j1 {
        for i in i0..i1 {
            if !(at(i, j) || at(i + 1, j) || at(i, j + 1) || at(i + 1, j + 1)) {
                continue;
            }
            let (cx, cy) = ((i as f64 + 0.5) * CELL_M, (j as f64 + 0.5) * CELL_M);
            let Some((_, s)) = index.nearest(cx, cy, reach + CELL_M) else {
                continue;
            };
            let k = bounds
                .partition_point(|&(_, b)| b <= s)
                .min(bounds.len() - 1);
            out[k].push((i, j));
        }
    }
    // In Morton order within a chunk, so that a run of consecutive cells (a culling
    // group) is a compact block, not a row across both sides of the road.
    for cells in &mut out {
        cells.sort_by_key(|&(i, j)| morton(i - i0, j - j0));
    }
    out
}

/// The Morton (Z-order) code of non-negative lattice coordinates.
fn morton(i: i64, j: i64) -> u64 {
    let spread = |v: i64| {
        let mut x = (v.max(0) as u64) & 0xFFFF_FFFF;
        x = (x | (x << 16)) & 0x0000_FFFF_0000_FFFF;
        x = (x | (x << 8)) & 0x00FF_00FF_00FF_00FF;
        x = (x | (x << 4)) & 0x0F0F_0F0F_0F0F_0F0F;
        x = (x | (x << 2)) & 0x3333_3333_3333_3333;
        (x | (x << 1)) & 0x5555_5555_5555_5555
    };
    spread(i) | (spread(j) << 1)
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;
    use std::path::Path;

    use super::shade::{SHADE_ASPHALT_Z, SHADE_GRASS_Z, SHADE_GRAVEL_Z, SHADE_PAINT_Z, SHADED};
    use super::*;
    use crate::mesh::{UP, Vertex};
    use crate::world::build_scene;

    fn track(name: &str) -> Track {
        Track::load(Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../tracks/{name}.toml")))
            .unwrap()
    }

    fn triangles(sc: &Scene) -> impl Iterator<Item = [&Vertex; 3]> {
        sc.mesh
            .indices
            .chunks_exact(3)
            .map(|t| [0, 1, 2].map(|k| &sc.mesh.vertices[t[k] as usize]))
    }

    fn geometric_normal(t: [&Vertex; 3]) -> [f32; 3] {
        let [a, b, c] = t.map(|v| v.position);
        let (u, w) = (
            [b[0] - a[0], b[1] - a[1], b[2] - a[2]],
            [c[0] - a[0], c[1] - a[1], c[2] - a[2]],
        );
        [
            u[1] * w[2] - u[2] * w[1],
            u[2] * w[0] - u[0] * w[2],
            u[0] * w[1] - u[1] * w[0],
        ]
    }

    #[test]
    fn a_track_looks_the_same_every_time_and_unlike_another_or_the_clean_world() {
        let t = track("test");
        let cfg = SceneConfig::default();
        let a = build_scene(&t, &cfg, 300.0);
        let b = build_scene(&t, &cfg, 300.0);
        assert_eq!(a.mesh.vertices, b.mesh.vertices);
        assert_eq!(a.mesh.indices, b.mesh.indices);
        let clean = build_scene(&t, &SceneConfig::clean(), 300.0);
        assert_ne!(a.mesh.vertices.len(), clean.mesh.vertices.len());
        // Another seed, another world; another track, another world.
        let reseeded = build_scene(&t, &SceneConfig { seed: 8, ..cfg }, 300.0);
        assert_ne!(a.mesh.vertices, reseeded.mesh.vertices);
        assert_ne!(name_hash("train1"), name_hash("train2"));
    }

    #[test]
    fn every_face_is_wound_to_face_its_viewer_so_culling_drops_only_hidden_ones() {
        // Back-face culling keeps a triangle whose corners run counter-clockwise as the
        // camera sees them: for the flat surfaces (shadow pieces included, whatever their
        // normal says to the shader) that is from above, for objects' sides from outside.
        let relief = SceneConfig {
            relief_m: 1.5,
            relief_wavelength_m: 60.0,
            ..SceneConfig::default()
        };
        for (name, cfg) in [
            ("train1", SceneConfig::default()),
            ("test", SceneConfig::default()),
            ("train1", relief),
            ("test", relief),
        ] {
            let sc = build_scene(&track(name), &cfg, 300.0);
            let mut shaded = 0;
            for t in triangles(&sc) {
                let g = geometric_normal(t);
                let n = t[0].normal;
                if n == SHADED {
                    shaded += 1;
                    assert!(g[2] > 0.0, "{name}: a shadow piece faces down");
                } else {
                    let dot = g[0] * n[0] + g[1] * n[1] + g[2] * n[2];
                    assert!(dot > 0.0, "{name}: a face wound against its normal {n:?}");
                }
            }
            assert!(shaded > 50, "{name}: {shaded} shadow triangles");
        }
    }

    #[test]
    fn nothing_raised_stands_on_any_road() {
        // Hills and objects keep off the paved width of every stretch of road (tracks
        // pass near themselves): every point of every triangle raised above the road's
        // layers (above the ground's relief, where there is one) lies farther than the half
        // width from every centre line.
        for name in ["train1", "train2", "test"] {
            let t = track(name);
            let half = 0.5 * t.road().road_width_m;
            let end = t.length() + run_out_length(&t, 300.0);
            let index = RoadIndex::new(&t, end);
            let sc = build_scene(&t, &SceneConfig::default(), 300.0);
            let mut raised = 0;
            for tri in triangles(&sc) {
                let p = tri.map(|v| v.position.map(f64::from));
                let mid = |a: [f64; 3], b: [f64; 3]| [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
                let c = [
                    (p[0][0] + p[1][0] + p[2][0]) / 3.0,
                    (p[0][1] + p[1][1] + p[2][1]) / 3.0,
                ];
                let points = [
                    [p[0][0], p[0][1]],
                    [p[1][0], p[1][1]],
                    [p[2][0], p[2][1]],
                    mid(p[0], p[1]),
                    mid(p[1], p[2]),
                    mid(p[2], p[0]),
                    c,
                ];
                if p.iter().any(|q| q[2] > sc.ground_height(q[0], q[1]) + 0.05) {
                    raised += 1;
                    for q in points {
                        let d = index.distance(q[0], q[1]);
                        assert!(
                            d > half + 0.3,
                            "{name}: raised geometry {d:.2} m from a road"
                        );
                    }
                }
            }
            assert!(raised > 1000, "{name}: {raised} raised triangles");
        }
    }

    /// The flat-lying triangles of a scene (no object's side), indexed by 2 m cells of
    /// their footprints, for asking what lies on top at a point.
    struct Surfaces<'a> {
        cells: HashMap<(i64, i64), Vec<[&'a Vertex; 3]>>,
    }

    const SURFACE_CELL_M: f64 = 2.0;

    impl<'a> Surfaces<'a> {
        fn of(sc: &'a Scene) -> Self {
            let mut cells: HashMap<(i64, i64), Vec<[&Vertex; 3]>> = HashMap::new();
            for t in triangles(sc) {
                let g = geometric_normal(t);
                let l = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
                if l == 0.0 || g[2] / l < 0.5 {
                    continue;
                }
                let xs = t.map(|v| f64::from(v.position[0]));
                let ys = t.map(|v| f64::from(v.position[1]));
                let c = |v: f64| (v / SURFACE_CELL_M).floor() as i64;
                let (x0, x1) = (
                    c(xs.iter().copied().fold(f64::MAX, f64::min)),
                    c(xs.iter().copied().fold(f64::MIN, f64::max)),
                );
                let (y0, y1) = (
                    c(ys.iter().copied().fold(f64::MAX, f64::min)),
                    c(ys.iter().copied().fold(f64::MIN, f64::max)),
                );
                if (x1 - x0 + 1) * (y1 - y0 + 1) > 10_000 {
                    continue; // the ground plane, under everything
                }
                for i in x0..=x1 {
                    for j in y0..=y1 {
                        cells.entry((i, j)).or_default().push(t);
                    }
                }
            }
            Self { cells }
        }

        /// The topmost triangle over (x, y) and its height there.
        fn top(&self, x: f64, y: f64) -> Option<(f64, &'a Vertex)> {
            self.over(x, y)
                .into_iter()
                .max_by(|a, b| a.0.total_cmp(&b.0))
        }

        /// Every triangle over (x, y), with its height there.
        fn over(&self, x: f64, y: f64) -> Vec<(f64, &'a Vertex)> {
            let key = (
                (x / SURFACE_CELL_M).floor() as i64,
                (y / SURFACE_CELL_M).floor() as i64,
            );
            let mut all = Vec::new();
            for t in self.cells.get(&key).into_iter().flatten() {
                let p = t.map(|v| v.position.map(f64::from));
                let d = (p[1][1] - p[2][1]) * (p[0][0] - p[2][0])
                    + (p[2][0] - p[1][0]) * (p[0][1] - p[2][1]);
                if d == 0.0 {
                    continue;
                }
                let a =
                    ((p[1][1] - p[2][1]) * (x - p[2][0]) + (p[2][0] - p[1][0]) * (y - p[2][1])) / d;
                let b =
                    ((p[2][1] - p[0][1]) * (x - p[2][0]) + (p[0][0] - p[2][0]) * (y - p[2][1])) / d;
                let c = 1.0 - a - b;
                if a < 0.0 || b < 0.0 || c < 0.0 {
                    continue;
                }
                all.push((a * p[0][2] + b * p[1][2] + c * p[2][2], t[0]));
            }
            all
        }
    }

    /// Every layer's height above the ground, bottom up.
    const LAYERS: [f32; 11] = [
        VERGE_Z,
        SHADE_GRASS_Z,
        SHOULDER_Z,
        SHADE_GRAVEL_Z,
        ROAD_Z,
        WEAR_Z,
        CRACK_Z,
        PATCH_Z,
        SHADE_ASPHALT_Z,
        PAINT_Z,
        SHADE_PAINT_Z,
    ];

    #[test]
    fn on_a_relief_the_layers_keep_their_order_and_the_terrain_stays_under_the_road() {
        // Seen from above at points across the road and its verges, the topmost surface is
        // the one that belongs there: asphalt (or a patch, a crack, paint or a shadow on
        // them) on the paved width, never the shoulder's gravel or grass, and every layer
        // there exactly its own height above the one beneath; the markings on top of the
        // asphalt wherever they are; the verge's own flat band beside it, never the
        // terrain under it; beyond the verge, no shadow hangs above the lower terrain.
        // Long waves of a large amplitude, and short steep ones.
        let reliefs = [(8.0, 190.0), (2.0, 60.0)];
        for (name, (relief_m, relief_wavelength_m)) in
            [("train1", reliefs[0]), ("test", reliefs[1])]
        {
            let t = track(name);
            let cfg = SceneConfig {
                relief_m,
                relief_wavelength_m,
                ..SceneConfig::default()
            };
            let sc = build_scene(&t, &cfg, 300.0);
            assert!(sc.relief.is_some());
            let surfaces = Surfaces::of(&sc);
            let index = RoadIndex::new(&t, t.length());
            let half = 0.5 * t.road().road_width_m;
            let (mut paved, mut verge, mut beyond) = (0, 0, 0);
            let mut s = 1.0;
            while s < t.length() - 1.0 {
                for k in 0..=16 {
                    let lat = -half + 0.1 + (2.0 * half - 0.2) * f64::from(k) / 16.0;
                    let (x, y) = t.offset_point(s, lat);
                    let (z, v) = surfaces.top(x, y).expect("a surface over the road");
                    // The drape's chords lie within centimetres of the field.
                    let ground = sc.ground_height(x, y);
                    assert!(
                        (z - ground).abs() < 0.1,
                        "{name} at {s:.1}/{lat:.2}: {z} over {ground}"
                    );
                    // Every surface there lies its own height above the one beneath
                    // it: all are the same surface, raised by their layers' heights.
                    let stack: Vec<f64> = surfaces
                        .over(x, y)
                        .into_iter()
                        .map(|(h, _)| h)
                        .filter(|&h| h > z - 0.1)
                        .collect();
                    let low = stack.iter().copied().fold(f64::MAX, f64::min);
                    let fits = LAYERS.iter().any(|&base| {
                        stack.iter().all(|&h| {
                            LAYERS
                                .iter()
                                .any(|&l| (h - low - f64::from(l - base)).abs() < 1e-4)
                        })
                    });
                    assert!(fits, "{name} at {s:.1}/{lat:.2}: layers at {stack:?}");
                    let asphalt_like = v.color[2] >= 0.99 * v.color[0];
                    let ok =
                        v.material == PAINT_MATERIAL || (v.material != GRASS_NOISE && asphalt_like);
                    assert!(
                        ok,
                        "{name} at s {s:.1}, lateral {lat:.2}: {v:?} on top of the road"
                    );
                    paved += 1;
                }
                for side in [1.0, -1.0] {
                    for k in 0..4 {
                        let lat = side * (half + 0.4 + 0.5 * f64::from(k));
                        let (x, y) = t.offset_point(s, lat);
                        if index
                            .nearest(x, y, 20.0)
                            .is_none_or(|(_, at)| (at - s).abs() > 2.0)
                        {
                            continue; // another stretch of road is nearer
                        }
                        let (_, v) = surfaces.top(x, y).expect("a surface beside the road");
                        let ok = v.normal == UP || v.normal == SHADED;
                        assert!(
                            ok,
                            "{name} at s {s:.1}, lateral {lat:.2}: the terrain {v:?} over the verge"
                        );
                        verge += 1;
                    }
                    // Beyond the verge the terrain lies lower: no shadow hangs above it.
                    for k in 0..5 {
                        let lat = side * (half + VERGE_M + 0.3 + 2.0 * f64::from(k));
                        let (x, y) = t.offset_point(s, lat);
                        if index
                            .nearest(x, y, 40.0)
                            .is_none_or(|(_, at)| (at - s).abs() > 2.0)
                        {
                            continue;
                        }
                        if let Some((_, v)) = surfaces.top(x, y) {
                            assert!(
                                v.normal != SHADED,
                                "{name} at s {s:.1}, lateral {lat:.2}: a shadow above the terrain"
                            );
                            beyond += 1;
                        }
                    }
                }
                s += 1.3;
            }
            // The markings are on top wherever they are: nothing covers the middle of
            // any of their triangles.
            let mut painted = 0;
            for tri in triangles(&sc).filter(|t| t[0].material == PAINT_MATERIAL) {
                let c =
                    [0, 1].map(|k| tri.iter().map(|v| f64::from(v.position[k])).sum::<f64>() / 3.0);
                let (_, v) = surfaces.top(c[0], c[1]).expect("a surface under the paint");
                assert_eq!(
                    v.material, PAINT_MATERIAL,
                    "{name}: {v:?} over the marking's triangle {tri:?}"
                );
                painted += 1;
            }
            assert!(
                paved > 5000 && verge > 2000 && beyond > 2000 && painted > 1000,
                "{name}: {paved} paved, {verge} verge, {beyond} beyond, {painted} painted points"
            );
        }
    }
}
