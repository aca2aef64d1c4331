//! The road past the target: a straight run-out along the route's last tangent, so that the
//! camera never sees the world end in front of the car.
//!
//! The route ends at its target, but the road it stands for goes on (the thesis drives to a
//! target on roads that continue). A scene that stopped at the target showed, in the last
//! few metres, the asphalt ending at a wall of grass, and trained policies steered away from
//! it: takeovers the study would count against the model though their cause was the world.
//! The run-out is scenery only: the route, its finish line and the Frenet frame stay the
//! route's.

use lanekeep_track::Track;

/// Spacing of the points along the run-out that are checked against the route, metres.
pub const RUN_OUT_STEP_M: f64 = 1.0;

/// Clearance kept between the two roads' edges where the run-out passes the route's own
/// road, metres.
pub const RUN_OUT_CLEARANCE_M: f64 = 2.0;

/// How far past the target the run-out may go, up to `max_m` (none where `max_m` is not
/// finite and positive): it stops at the last checked point (every [`RUN_OUT_STEP_M`])
/// before its centre line would come within a road width plus [`RUN_OUT_CLEARANCE_M`] of
/// the route's centre line. The route's last two such widths are the road the run-out
/// continues (it leaves their end along their tangent, so it only moves away from them)
/// and are not checked. A route whose end points back at its earlier road gets a shorter
/// run-out, or none, rather than a road drawn across its own.
pub fn run_out_length(track: &Track, max_m: f64) -> f64 {
    if !max_m.is_finite() || max_m <= 0.0 {
        return 0.0;
    }
    let keep = track.road().road_width_m + RUN_OUT_CLEARANCE_M;
    let end = track.length();
    let earlier: Vec<(f64, f64)> = track
        .samples()
        .iter()
        .filter(|q| q.s < end - 2.0 * keep)
        .map(|q| (q.point.x, q.point.y))
        .collect();
    let steps = (max_m / RUN_OUT_STEP_M).ceil() as usize;
    let mut clear = 0.0;
    for k in 1..=steps {
        let along = (k as f64 * RUN_OUT_STEP_M).min(max_m);
        let p = track.point_at(end + along);
        if earlier
            .iter()
            .any(|&(x, y)| (x - p.x).hypot(y - p.y) < keep)
        {
            break;
        }
        clear = along;
    }
    clear
}

/// Points along the run-out's centre line, every [`RUN_OUT_STEP_M`] and at its end, for
/// keeping roadside objects off it.
pub fn run_out_points(track: &Track, length_m: f64) -> Vec<(f64, f64)> {
    let end = track.length();
    let steps = (length_m / RUN_OUT_STEP_M).ceil() as usize;
    (0..=steps)
        .map(|k| {
            let p = track.point_at(end + (k as f64 * RUN_OUT_STEP_M).min(length_m));
            (p.x, p.y)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use lanekeep_track::{Limits, Track};

    use super::*;

    fn track(elements: &str) -> Track {
        let text = format!("name = \"t\"\n{elements}");
        Track::from_toml_str(&text, Path::new("t.toml"), &Limits::default()).unwrap()
    }

    fn straight(m: f64) -> String {
        format!("[[element]]\ntype = \"straight\"\nlength_m = {m}\n")
    }

    fn arc(radius: f64, deg: f64) -> String {
        format!(
            "[[element]]\ntype = \"arc\"\nradius_m = {radius}\ndirection = \"left\"\nangle_deg = {deg}\n"
        )
    }

    #[test]
    fn a_route_that_ends_in_open_country_runs_out_as_far_as_asked() {
        assert_eq!(run_out_length(&track(&straight(100.0)), 300.0), 300.0);
        assert_eq!(run_out_length(&track(&straight(100.0)), 12.5), 12.5);
        // A curve at the very end: the run-out leaves it along its tangent.
        let t = track(&(straight(100.0) + &arc(25.0, 60.0)));
        assert_eq!(run_out_length(&t, 300.0), 300.0);
        assert_eq!(run_out_length(&t, 0.0), 0.0);
        assert_eq!(run_out_length(&t, f64::NAN), 0.0);
        assert_eq!(run_out_length(&t, f64::INFINITY), 0.0);
    }

    #[test]
    fn a_run_out_stops_before_it_reaches_the_routes_own_road() {
        // Start east along y = 0, turn 225 degrees left (radius 30): the end, at about
        // (78.8, 51.2), heads south-west, back at the first straight. The run-out's centre
        // line comes within a road width plus the clearance (9.6 m) of y = 0 after
        // (51.2 - 9.6) / sin 45 = 58.8 m.
        let t = track(&(straight(100.0) + &arc(30.0, 225.0)));
        let end = t.point_at(t.length());
        assert!(
            (end.x - 78.79).abs() < 0.01 && (end.y - 51.21).abs() < 0.01,
            "{end:?}"
        );
        assert_eq!(run_out_length(&t, 300.0), 58.0);
        // Turned back onto the road it came from: no run-out at all.
        let t = track(&(straight(50.0) + &arc(20.0, 270.0) + &straight(10.0)));
        assert_eq!(run_out_length(&t, 300.0), 0.0);
    }

    #[test]
    fn run_out_points_follow_the_last_tangent_to_the_run_outs_end() {
        let t = track(&straight(100.0));
        let pts = run_out_points(&t, 2.5);
        assert_eq!(pts.len(), 4);
        for (p, x) in pts.iter().zip([100.0, 101.0, 102.0, 102.5]) {
            assert!((p.0 - x).abs() < 1e-9 && p.1.abs() < 1e-9, "{p:?}");
        }
    }
}
