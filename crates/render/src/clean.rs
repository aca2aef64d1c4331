//! The clean world: the scene as lanekeep drew it first (see [`World::Clean`]).
//!
//! [`World::Clean`]: crate::World::Clean

use lanekeep_track::Track;

use crate::config::SceneConfig;
use crate::mesh::{CROWN, LINE, Mix, POST, ROAD, TRUNK, road_stations};
use crate::run_out::{run_out_length, run_out_points};
use crate::scene::{Scene, chunk_bounds, ground};

/// A roadside object: (s, x, y, tree, height, radius).
type Object = (f64, f64, f64, bool, f64, f64);

/// The clean world (see [`crate::World::Clean`]).
pub(crate) fn build_clean(track: &Track, cfg: &SceneConfig, far_m: f64) -> Scene {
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
