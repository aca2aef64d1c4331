//! Track files, lengths, Frenet projection against analytic values, validation errors.

use std::path::{Path, PathBuf};

use lanekeep_track::{Limits, Projector, Track, TrackError};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn parse(text: &str) -> Result<Track, TrackError> {
    Track::from_toml_str(text, Path::new("mem/fixture.toml"), &Limits::default())
}

fn err(text: &str) -> String {
    parse(text)
        .expect_err("track should be rejected")
        .to_string()
}

#[test]
fn thesis_track_lengths_within_half_a_percent() {
    for dir in ["tracks", "tracks/extrapolation"] {
        for (name, want) in [("train1", 1925.0), ("train2", 1448.0), ("test", 1939.0)] {
            let t = Track::load(repo().join(format!("{dir}/{name}.toml"))).unwrap();
            let rel = (t.length() - want).abs() / want;
            assert!(rel < 0.005, "{dir}/{name}: {} m vs {want} m", t.length());
            assert_eq!(t.name(), name);
        }
    }
}

fn load_set(dir: &str) -> (Track, Track, Track) {
    let load = |n: &str| Track::load(repo().join(format!("{dir}/{n}.toml"))).unwrap();
    (load("train1"), load("train2"), load("test"))
}

#[test]
fn test_track_is_harder_with_a_sharp_right_near_204m() {
    for dir in ["tracks", "tracks/extrapolation"] {
        let (t1, t2, te) = load_set(dir);
        // Sharpest curvature between 180 m and 230 m is a right turn (negative) under 25 m.
        let k = te
            .samples()
            .iter()
            .filter(|p| (180.0..230.0).contains(&p.s))
            .map(|p| p.point.curvature)
            .fold(0.0_f64, f64::min);
        assert!(k < -1.0 / 25.0, "{dir}: curvature near 204 m is {k}");
        let at_204 = te.point_at(204.0).curvature;
        assert!(
            at_204 < -1.0 / 25.0,
            "{dir}: not turning right at 204 m: {at_204}"
        );
        assert!(te.min_radius() < t1.min_radius() && te.min_radius() < t2.min_radius());
        // More turning per metre than either training track.
        let per_m = |t: &Track| t.total_turning_deg() / t.length();
        assert!(per_m(&te) > 1.5 * per_m(&t1) && per_m(&te) > per_m(&t2));
        // Both directions on every track.
        for t in [&t1, &t2, &te] {
            let left = t.elements().iter().any(|e| e.spec.curvature_start > 0.0);
            let right = t.elements().iter().any(|e| e.spec.curvature_start < 0.0);
            assert!(left && right, "{dir}/{}", t.name());
        }
    }
}

/// The curves of `test` that no curve of `train` resembles (same direction, radius within
/// 15 %).
fn without_counterpart(test: &Track, train: &[&Track]) -> Vec<lanekeep_track::Curve> {
    test.curves()
        .into_iter()
        .filter(|c| {
            !train
                .iter()
                .any(|t| t.curves().iter().any(|o| c.resembles(o, 0.15)))
        })
        .collect()
}

#[test]
fn every_test_curve_has_a_training_counterpart_and_the_test_track_stays_harder() {
    let (t1, t2, te) = load_set("tracks");
    let missing = without_counterpart(&te, &[&t1, &t2]);
    assert!(
        missing.is_empty(),
        "test curves without a counterpart: {missing:?}"
    );
    // The earlier tracks, kept as the extrapolation variant, break the rule (that is their
    // point): their test curves are up to twice as sharp as any training curve.
    let (o1, o2, oe) = load_set("tracks/extrapolation");
    assert!(without_counterpart(&oe, &[&o1, &o2]).len() >= 5);

    let curves = te.curves();
    assert!(curves.len() >= 14, "{} curves", curves.len());
    // Difficult parts over the whole route: a curve tighter than 45 m in every 400 m
    // stretch, the last 700 m included.
    for from in (0..1600).step_by(100).map(f64::from) {
        assert!(
            curves
                .iter()
                .any(|c| c.min_radius_m < 45.0 && c.end_s > from && c.start_s < from + 400.0),
            "no tight curve in [{from}, {}) m",
            from + 400.0
        );
    }
    assert!(
        curves
            .iter()
            .filter(|c| c.start_s > te.length() - 700.0 && c.min_radius_m < 45.0)
            .count()
            >= 4
    );
    // Tighter sequences: the test track has S-bends and a three-curve chain, and no
    // training track has a pair of consecutive curves like one of the test track's.
    let seq = lanekeep_track::sequences(&curves, 40.0);
    assert!(seq.len() >= 5, "{} sequences", seq.len());
    assert!(
        seq.iter()
            .filter(|(a, b)| a.direction != b.direction)
            .count()
            >= 4
    );
    for t in [&t1, &t2] {
        for (a, b) in lanekeep_track::sequences(&t.curves(), 40.0) {
            assert!(
                !seq.iter()
                    .any(|(x, y)| x.resembles(&a, 0.15) && y.resembles(&b, 0.15)),
                "{} repeats the test track's sequence {a:?} -> {b:?}",
                t.name()
            );
        }
    }
}

#[test]
fn frenet_on_an_arc_matches_the_circle() {
    // Start at the origin heading +x, left arc of radius 50: the centre is at (0, 50).
    let t = parse(
        "[[element]]\ntype = \"arc\"\nradius_m = 50.0\ndirection = \"left\"\nangle_deg = 120.0\n",
    )
    .unwrap();
    assert!((t.length() - 50.0 * 120f64.to_radians()).abs() < 1e-9);
    let mut pr = Projector::new();
    for (phi_deg, r) in [(10.0, 50.0), (37.0, 48.3), (64.5, 52.2), (100.0, 46.0)] {
        let phi: f64 = f64::to_radians(phi_deg);
        let (x, y) = (r * phi.sin(), 50.0 - r * phi.cos());
        let yaw = phi + 0.05;
        let f = pr.project(&t, x, y, yaw);
        assert!(
            (f.s - 50.0 * phi).abs() < 1e-9,
            "s {} vs {}",
            f.s,
            50.0 * phi
        );
        // Inside the circle is left of the route.
        assert!((f.lateral_from_centre - (50.0 - r)).abs() < 1e-9);
        assert!((f.lateral_offset - (50.0 - r + 1.75)).abs() < 1e-9);
        assert!((f.heading_error - 0.05).abs() < 1e-9);
        assert!((f.curvature - 0.02).abs() < 1e-12);
    }
}

/// Standard clothoid from the origin, heading 0, curvature s / A^2, by its Fresnel series
/// (independent of the crate's quadrature), in powers of the heading theta = s^2 / (2 A^2)
/// so that no term overflows: x = s sum (-1)^n theta^(2n) / ((4n+1) (2n)!), y = s sum
/// (-1)^n theta^(2n+1) / ((4n+3) (2n+1)!).
fn fresnel(a2: f64, s: f64) -> (f64, f64) {
    let theta = s * s / (2.0 * a2);
    let (mut x, mut y) = (0.0, 0.0);
    let mut term = 1.0_f64; // theta^k / k!
    for k in 0..60 {
        if k > 0 {
            term *= theta / f64::from(k);
        }
        let sign = if k % 4 < 2 { 1.0 } else { -1.0 };
        if k % 2 == 0 {
            x += sign * term / f64::from(2 * k + 1);
        } else {
            y += sign * term / f64::from(2 * k + 1);
        }
    }
    (s * x, s * y)
}

#[test]
fn frenet_on_a_clothoid_matches_the_fresnel_integrals() {
    // 60 m clothoid from straight to radius 40: A^2 = 60 * 40.
    let t = parse(
        "[[element]]\ntype = \"clothoid\"\nlength_m = 60.0\ndirection = \"left\"\nto_radius_m = 40.0\n\
         [[element]]\ntype = \"arc\"\nradius_m = 40.0\ndirection = \"left\"\nlength_m = 20.0\n",
    )
    .unwrap();
    let a2 = 60.0 * 40.0;
    let mut pr = Projector::new();
    for (s0, d) in [
        (5.0, 0.0),
        (17.3, -1.75),
        (33.3, 2.5),
        (48.0, -3.0),
        (59.5, 1.0),
    ] {
        let (cx, cy) = fresnel(a2, s0);
        let th = s0 * s0 / (2.0 * a2);
        let (x, y) = (cx - d * th.sin(), cy + d * th.cos());
        let f = pr.project(&t, x, y, th);
        assert!((f.s - s0).abs() < 1e-7, "s {} vs {s0}", f.s);
        assert!(
            (f.lateral_from_centre - d).abs() < 1e-7,
            "lat {} vs {d}",
            f.lateral_from_centre
        );
        assert!(f.heading_error.abs() < 1e-9);
        assert!((f.curvature - s0 / a2).abs() < 1e-9);
        // point_at agrees with the series too.
        let p = t.point_at(s0);
        assert!((p.x - cx).abs() < 1e-8 && (p.y - cy).abs() < 1e-8);
    }
    // The arc continues where the clothoid ends, with continuous heading.
    let end = t.point_at(60.0);
    assert!((end.heading - 60.0 / 80.0).abs() < 1e-12);
}

#[test]
fn projection_round_trips_on_the_thesis_tracks_and_walks_locally() {
    for name in ["train1", "train2", "test"] {
        let t = Track::load(repo().join(format!("tracks/{name}.toml"))).unwrap();
        let mut walking = Projector::new();
        let mut s = 0.0;
        let mut k = 0u32;
        while s < t.length() {
            // A wavy path across the lanes.
            let lat = -1.75 + 1.5 * (f64::from(k) * 0.37).sin();
            let (x, y) = t.offset_point(s, lat);
            let f = walking.project(&t, x, y, 0.0);
            assert!((f.s - s).abs() < 1e-6, "{name}: s {} vs {s}", f.s);
            assert!((f.lateral_from_centre - lat).abs() < 1e-6);
            // A fresh projector (grid search) agrees with the local walk.
            let g = Projector::new().project(&t, x, y, 0.0);
            assert!((g.s - f.s).abs() < 1e-9);
            s += 0.93;
            k += 1;
        }
    }
}

#[test]
fn beyond_the_ends_projection_extends_straight() {
    let t = parse("[[element]]\ntype = \"straight\"\nlength_m = 100.0\n").unwrap();
    let mut pr = Projector::new();
    assert!((pr.project(&t, -5.0, -1.0, 0.0).s + 5.0).abs() < 1e-12);
    let f = pr.project(&t, 104.0, -1.75, 0.0);
    assert!((f.s - 104.0).abs() < 1e-12 && f.lateral_offset.abs() < 1e-12);
}

#[test]
fn a_missing_file_names_it() {
    let e = Track::load("no/such/track.toml").unwrap_err().to_string();
    assert!(
        e.contains("no/such/track.toml") && e.contains("cannot read"),
        "{e}"
    );
}

#[test]
fn validation_errors_name_file_element_and_reason() {
    let s = "[[element]]\ntype = \"straight\"\nlength_m = 10.0\n";
    // Unknown keys: top level, in a table, in an element.
    let e = err(&format!("colour = \"red\"\n{s}"));
    assert!(
        e.contains("mem/fixture.toml") && e.contains("unknown field") && e.contains("colour"),
        "{e}"
    );
    let e = err(&format!("[road]\nlane_wdth_m = 3.0\n{s}"));
    assert!(e.contains("lane_wdth_m"), "{e}");
    let e = err(&format!(
        "{s}[[element]]\ntype = \"arc\"\nradius_m = 50.0\ndirection = \"left\"\nangle_deg = 10.0\nradus = 3\n"
    ));
    assert!(e.contains("element #2 (arc)") && e.contains("radus"), "{e}");
    // Non-finite, negative, zero.
    let e = err("[[element]]\ntype = \"straight\"\nlength_m = nan\n");
    assert!(
        e.contains("element #1 (straight)") && e.contains("finite"),
        "{e}"
    );
    let e = err("[[element]]\ntype = \"straight\"\nlength_m = inf\n");
    assert!(e.contains("finite"), "{e}");
    let e = err(&format!(
        "{s}[[element]]\ntype = \"straight\"\nlength_m = -4.0\n"
    ));
    assert!(e.contains("element #2") && e.contains("positive"), "{e}");
    let e = err("[[element]]\ntype = \"straight\"\nlength_m = 0.0\n");
    assert!(e.contains("positive"), "{e}");
    let e = err(&format!("[road]\nlane_width_m = -3.5\n{s}"));
    assert!(
        e.contains("road.lane_width_m") && e.contains("positive"),
        "{e}"
    );
    let e = err(&format!("[start]\nheading_deg = nan\n{s}"));
    assert!(e.contains("start.heading_deg"), "{e}");
    let e = err(&format!(
        "[road]\nlane_width_m = 4.0\nroad_width_m = 7.0\n{s}"
    ));
    assert!(
        e.contains("road.road_width_m") && e.contains("narrower"),
        "{e}"
    );
    // A radius the car cannot turn.
    let e = err(
        "[[element]]\ntype = \"arc\"\nradius_m = 6.0\ndirection = \"right\"\nangle_deg = 45.0\n",
    );
    assert!(
        e.contains("element #1 (arc)") && e.contains("too tight"),
        "{e}"
    );
    let e = err(&format!(
        "{s}[[element]]\ntype = \"clothoid\"\nlength_m = 10.0\ndirection = \"left\"\nto_radius_m = 5.0\n"
    ));
    assert!(
        e.contains("element #2 (clothoid)") && e.contains("too tight"),
        "{e}"
    );
    // Malformed elements.
    let e = err("[[element]]\nlength_m = 10.0\n");
    assert!(
        e.contains("element #1") && e.contains("missing `type`"),
        "{e}"
    );
    let e = err("[[element]]\ntype = \"spiral\"\nlength_m = 10.0\n");
    assert!(e.contains("unknown type \"spiral\""), "{e}");
    let e = err(
        "[[element]]\ntype = \"arc\"\nradius_m = 50.0\ndirection = \"left\"\nangle_deg = 10.0\nlength_m = 5.0\n",
    );
    assert!(e.contains("not both"), "{e}");
    let e =
        err("[[element]]\ntype = \"arc\"\nradius_m = 50.0\ndirection = \"up\"\nangle_deg = 10.0\n");
    assert!(e.contains("element #1 (arc)") && e.contains("up"), "{e}");
    let e = err("[[element]]\ntype = \"clothoid\"\nlength_m = 10.0\ndirection = \"left\"\n");
    assert!(e.contains("use an arc or a straight"), "{e}");
    let e = err("name = \"empty\"\n");
    assert!(e.contains("no [[element]]"), "{e}");
    let e = err("[[element]\n");
    assert!(
        e.contains("mem/fixture.toml") && e.contains("line 1"),
        "{e}"
    );
}

#[test]
fn a_route_that_crosses_itself_is_rejected() {
    // Straight, a 270-degree left loop, and back across the first straight.
    let text = "[[element]]\ntype = \"straight\"\nlength_m = 100.0\n\
                [[element]]\ntype = \"arc\"\nradius_m = 30.0\ndirection = \"left\"\nangle_deg = 270.0\n\
                [[element]]\ntype = \"straight\"\nlength_m = 100.0\n";
    let e = err(text);
    assert!(
        e.contains("crosses or overlaps itself")
            && e.contains("element #1")
            && e.contains("element #3"),
        "{e}"
    );
    // A hairpin whose return leg bends back alongside the first straight (overlap
    // without crossing: it comes within 2.4 m but never reaches y = 0).
    let text = "[[element]]\ntype = \"straight\"\nlength_m = 100.0\n\
                [[element]]\ntype = \"arc\"\nradius_m = 10.0\ndirection = \"left\"\nangle_deg = 180.0\n\
                [[element]]\ntype = \"arc\"\nradius_m = 60.0\ndirection = \"left\"\nangle_deg = 45.0\n";
    let e = err(text);
    assert!(e.contains("overlaps"), "{e}");
    // The same hairpin with room between the legs is fine.
    let ok = "[[element]]\ntype = \"straight\"\nlength_m = 100.0\n\
              [[element]]\ntype = \"arc\"\nradius_m = 20.0\ndirection = \"left\"\nangle_deg = 180.0\n\
              [[element]]\ntype = \"straight\"\nlength_m = 100.0\n";
    parse(ok).unwrap();
}

#[test]
fn the_documented_example_parses() {
    // The format's documentation (crates/track/src/format.rs) must stay a valid track.
    let src = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("src/format.rs"))
        .unwrap();
    let doc: String = src
        .lines()
        .filter_map(|l| l.strip_prefix("//!"))
        .map(|l| l.strip_prefix(' ').unwrap_or(l))
        .collect::<Vec<_>>()
        .join("\n");
    let start = doc.find("```toml\n").expect("a toml block") + 8;
    let end = start + doc[start..].find("```").unwrap();
    let t = parse(&doc[start..end]).unwrap();
    assert_eq!(t.name(), "train1");
    assert_eq!(t.elements().len(), 3);
    assert!((t.min_radius() - 60.0).abs() < 1e-12);
}

#[test]
fn the_same_road_is_recognised_under_another_name_and_start() {
    let te = Track::load(repo().join("tracks/test.toml")).unwrap();
    let text = std::fs::read_to_string(repo().join("tracks/test.toml"))
        .unwrap()
        .replace("name = \"test\"", "name = \"my_training_track\"")
        .replace("x_m = 0.0", "x_m = 500.0")
        .replace("heading_deg = 0.0", "heading_deg = 90.0");
    let copy =
        Track::from_toml_str(&text, Path::new("mem/renamed.toml"), &Limits::default()).unwrap();
    assert_eq!(copy.name(), "my_training_track");
    assert!(te.same_road_as(&copy) && copy.same_road_as(&te));
    for other in ["train1", "train2"] {
        let t = Track::load(repo().join(format!("tracks/{other}.toml"))).unwrap();
        assert!(!te.same_road_as(&t), "{other}");
    }
    // Mirrored (every turn the other way) is another road.
    let mirrored = std::fs::read_to_string(repo().join("tracks/test.toml"))
        .unwrap()
        .replace("\"right\"", "\"tmp\"")
        .replace("\"left\"", "\"right\"")
        .replace("\"tmp\"", "\"left\"");
    if let Ok(m) = Track::from_toml_str(&mirrored, Path::new("mem/mirror.toml"), &Limits::default())
    {
        assert!(!te.same_road_as(&m));
    }
}

#[test]
fn a_clothoid_as_long_as_the_route_limit_loads_and_stays_on_the_fresnel_curve() {
    // Sampling once advanced every sample from its element's start, so the quadrature
    // grew with the square of a clothoid's length: 10 s for 10 km, so some 17 minutes
    // for this one (CI's track fuzzer timed out, likely on such an input). Now each
    // sample is at most ANCHOR_SPAN_M of quadrature from a chained anchor.
    let (len, radius) = (lanekeep_track::format::MAX_ROUTE_M, 20_000.0);
    let t = parse(&format!(
        "[[element]]\ntype = \"clothoid\"\nlength_m = {len}\ndirection = \"left\"\nto_radius_m = {radius}\n"
    ))
    .unwrap();
    assert_eq!(t.length(), len);
    let a2 = len * radius;
    for s in [0.5, 31.9, 32.1, 1_000.0, 33_333.3, 77_777.7, len] {
        let (x, y) = fresnel(a2, s);
        let p = t.point_at(s);
        assert!(
            (p.x - x).abs() < 1e-6 && (p.y - y).abs() < 1e-6,
            "at {s} m: ({}, {}) vs ({x}, {y})",
            p.x,
            p.y
        );
        assert!((p.heading - s * s / (2.0 * a2)).abs() < 1e-12);
    }
}

#[test]
fn finite_but_absurd_sizes_are_refused_naming_the_field_and_the_limit() {
    let straight = |len: &str| format!("[[element]]\ntype = \"straight\"\nlength_m = {len}\n");
    for (text, want) in [
        (
            straight("1e12"),
            "element #1 (straight): length_m 1000000000000 is above the limit",
        ),
        (
            format!(
                "[road]\nlane_width_m = 3.5\nroad_width_m = 1e6\n{}",
                straight("10")
            ),
            "road.road_width_m: 1000000 is above the limit",
        ),
        (
            format!("[markings]\ndash_m = 1e-6\n{}", straight("10")),
            "markings.dash_m: 0.000001 is below the limit",
        ),
        (
            format!("[start]\nx_m = 1e300\n{}", straight("10")),
            "start.x_m",
        ),
        (
            straight("60000").repeat(2),
            "the route is 120000 m long, above the limit",
        ),
        (
            straight("1").repeat(10_001),
            "10001 entries are above the limit",
        ),
        (
            "[[element]]\ntype = \"arc\"\nradius_m = 1e9\ndirection = \"left\"\nlength_m = 10\n"
                .to_string(),
            "radius_m 1000000000 is above the limit",
        ),
    ] {
        let e = err(&text);
        assert!(
            e.contains("mem/fixture.toml") && e.contains(want),
            "{want}: {e}"
        );
    }
    // A caller's own limits are checked too: a sampling so fine it could not fit memory.
    let e = Track::from_toml_str(
        &straight("10"),
        Path::new("mem/fixture.toml"),
        &Limits {
            sample_spacing_m: 1e-12,
            ..Limits::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("limits.sample_spacing_m"), "{e}");
    // A file too large to be a track is not read.
    let dir = std::env::temp_dir().join(format!("lanekeep-track-big-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let big = dir.join("big.toml");
    std::fs::write(&big, "#".repeat(2 << 20)).unwrap();
    let e = Track::load(&big).unwrap_err().to_string();
    assert!(e.contains("big.toml") && e.contains("limit"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// One `[[element]]` with any numbers (including absurd ones) in its fields.
fn element() -> impl proptest::strategy::Strategy<Value = String> {
    use proptest::prelude::*;
    let num = prop_oneof![
        -1e3f64..1e6,
        Just(0.0),
        Just(1e300),
        Just(f64::MIN_POSITIVE),
        any::<f64>(),
    ];
    (0usize..4, num.clone(), num.clone(), num, any::<bool>()).prop_map(|(kind, a, b, c, left)| {
        let dir = if left { "left" } else { "right" };
        match kind {
            0 => format!("[[element]]\ntype = \"straight\"\nlength_m = {a:?}\n"),
            1 => format!(
                "[[element]]\ntype = \"arc\"\nradius_m = {a:?}\ndirection = \"{dir}\"\nangle_deg = {b:?}\n"
            ),
            2 => format!(
                "[[element]]\ntype = \"clothoid\"\nlength_m = {a:?}\ndirection = \"{dir}\"\nfrom_radius_m = {b:?}\nto_radius_m = {c:?}\n"
            ),
            _ => format!("[[element]]\ntype = \"arc\"\nradius_m = {a:?}\ndirection = \"{dir}\"\nlength_m = {b:?}\n"),
        }
    })
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]

    /// Any route of up to 12 elements with any numbers, under any road and markings:
    /// a track or an error naming the file, never a panic or an unbounded allocation.
    #[test]
    fn any_track_file_parses_or_fails_cleanly(
        elements in proptest::collection::vec(element(), 0..12),
        lane in proptest::prelude::any::<f64>(),
        road in -1.0f64..1e7,
        dash in proptest::prelude::any::<f64>(),
        x in proptest::prelude::any::<f64>(),
    ) {
        let text = format!(
            "[road]\nlane_width_m = {lane:?}\nroad_width_m = {road:?}\n[markings]\ndash_m = {dash:?}\n[start]\nx_m = {x:?}\n{}",
            elements.concat()
        );
        match parse(&text) {
            Ok(t) => proptest::prop_assert!(t.length() <= lanekeep_track::format::MAX_ROUTE_M),
            Err(e) => proptest::prop_assert!(e.to_string().contains("mem/fixture.toml"), "{}", e),
        }
    }

    /// Arbitrary bytes as a track file.
    #[test]
    fn any_bytes_parse_or_fail_cleanly(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..512)) {
        let _ = parse(&String::from_utf8_lossy(&bytes));
    }
}
