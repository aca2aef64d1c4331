//! Simulator behaviour: determinism, vehicle physics, end conditions, the expert.

use std::path::{Path, PathBuf};

use lanekeep_seed as seed;
use lanekeep_sim::{
    CarWorld, Constant, Driver, EndReason, ExpertConfig, Mixture, NoiseConfig, Observation, Pose2,
    PurePursuit, RunRecord, SimConfig, run_episode,
};
use lanekeep_track::Track;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn fixture(name: &str) -> Track {
    Track::load(repo().join(format!("tests/fixtures/{name}.toml"))).unwrap()
}

fn expert_run(track: &Track, cfg: &SimConfig, seed: u64) -> RunRecord {
    run_episode(track, cfg, &mut PurePursuit::default(), seed).unwrap()
}

fn bits(r: &RunRecord) -> Vec<u64> {
    r.trajectory
        .iter()
        .flat_map(|p| {
            [
                p.t,
                p.x,
                p.y,
                p.yaw,
                p.speed,
                p.s,
                p.lateral,
                p.heading_error,
                p.steer,
                p.wheel_angle,
                p.odometer,
            ]
        })
        .map(f64::to_bits)
        .chain([r.distance_m.to_bits(), r.max_abs_lateral_m.to_bits()])
        .collect()
}

/// Asserts that run `r` (named `what`) finished with the car's centre always within
/// `lateral_m` of the lane centre.
fn finished_within(r: &RunRecord, lateral_m: f64, what: &str) {
    assert!(r.finished, "{what}: {:?} at s = {}", r.end, r.end_s);
    assert!(
        r.max_abs_lateral_m < lateral_m,
        "{what}: {}",
        r.max_abs_lateral_m
    );
}

#[test]
fn same_seed_is_bit_identical_and_another_seed_differs() {
    let t = fixture("short_curves");
    let cfg = SimConfig::default();
    let a = expert_run(&t, &cfg, 42);
    let b = expert_run(&t, &cfg, 42);
    assert_eq!(bits(&a), bits(&b));
    assert!(a.trajectory.len() > 100);
    let c = expert_run(&t, &cfg, 43);
    assert_ne!(bits(&a), bits(&c));
    // Determinism does not depend on threads: the same run on another thread.
    let t2 = t.clone();
    let d = std::thread::spawn(move || expert_run(&t2, &SimConfig::default(), 42))
        .join()
        .unwrap();
    assert_eq!(bits(&a), bits(&d));
}

#[test]
fn without_noise_every_seed_gives_the_same_run() {
    let t = fixture("short_curves");
    let cfg = SimConfig {
        noise: NoiseConfig::none(),
        ..SimConfig::default()
    };
    assert_eq!(
        bits(&expert_run(&t, &cfg, 1)),
        bits(&expert_run(&t, &cfg, 2))
    );
}

#[test]
fn seeded_start_perturbation_stays_within_its_bounds() {
    let t = fixture("short_straight");
    let cfg = SimConfig::default();
    let mut offsets = Vec::new();
    for s in 0..20 {
        let r = expert_run(&t, &cfg, seed::run_seed(7, "short_straight", s));
        let p0 = r.trajectory[0];
        assert!(p0.lateral.abs() <= cfg.noise.start_lateral_max_m + 1e-9);
        assert!(p0.heading_error.abs() <= cfg.noise.start_heading_max_deg.to_radians() + 1e-9);
        offsets.push(p0.lateral);
    }
    let spread = offsets.iter().cloned().fold(f64::MIN, f64::max)
        - offsets.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 0.1, "start offsets barely vary: {offsets:?}");
}

#[test]
fn speed_is_held_and_yaw_rate_matches_the_bicycle_model() {
    let cfg = SimConfig::default();
    let mut car = CarWorld::new(
        &cfg,
        Pose2 {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        },
        (-200.0, -200.0, 200.0, 200.0),
    );
    let steer = 0.25;
    for _ in 0..600 {
        car.step(steer);
    }
    let v = car.forward_speed();
    assert!(
        (v - cfg.speed_mps()).abs() < 0.03 * cfg.speed_mps(),
        "speed {v}"
    );
    let delta = car.wheel_angle();
    assert!((delta - steer * 30f64.to_radians()).abs() < 1e-9);
    let expect = v * delta.tan() / cfg.vehicle.wheelbase_m;
    let got = car.yaw_rate();
    assert!(
        (got - expect).abs() < 0.05 * expect,
        "yaw rate {got} vs {expect}"
    );
    // Positive steering turns left (counter-clockwise).
    assert!(car.pose().yaw > 0.5);
}

/// The steering actuator's lag: the wheels follow a step command more slowly than the
/// rate limit alone lets them, and with no lag they move exactly as before.
#[test]
fn a_steering_lag_slows_the_wheels_and_none_leaves_them_as_they_were() {
    let start = Pose2 {
        x: 0.0,
        y: 0.0,
        yaw: 0.0,
    };
    let bounds = (-50.0, -50.0, 50.0, 50.0);
    let angles = |lag: f64| {
        let mut cfg = SimConfig::default();
        cfg.vehicle.steer_lag_s = lag;
        let mut car = CarWorld::new(&cfg, start, bounds);
        (0..60)
            .map(|_| {
                car.step(0.3);
                car.wheel_angle()
            })
            .collect::<Vec<f64>>()
    };
    let (none, lagged) = (angles(0.0), angles(0.3));
    let target = 0.3 * 30f64.to_radians();
    // Without lag the rate limit alone: at the target within 0.1 s.
    assert!((none[6] - target).abs() < 1e-9, "{:?}", &none[..8]);
    // With 0.3 s of lag, after one time constant about 63 % of the way (the rate limit
    // never binds at this size of step).
    let at_tau = lagged[17];
    assert!(
        (at_tau / target - (1.0 - (-1.0f64).exp())).abs() < 0.05,
        "{at_tau} of {target}"
    );
    assert!(lagged.windows(2).all(|w| w[1] >= w[0]));
    assert!(lagged[59] < target && lagged[59] > 0.95 * target);
}

#[test]
fn steering_is_rate_limited() {
    let cfg = SimConfig::default();
    let mut car = CarWorld::new(
        &cfg,
        Pose2 {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        },
        (-50.0, -50.0, 50.0, 50.0),
    );
    car.step(1.0);
    let per_step = cfg.vehicle.max_steer_rate_deg_s.to_radians() / f64::from(cfg.physics_hz);
    assert!((car.wheel_angle() - per_step).abs() < 1e-12);
}

#[test]
fn steering_left_ends_in_the_opposite_lane_right_goes_off_road() {
    let t = fixture("short_straight");
    let cfg = SimConfig::default();
    let r = run_episode(&t, &cfg, &mut Constant(0.3), 1).unwrap();
    assert_eq!(r.end, EndReason::OppositeLane);
    assert!(!r.finished && r.distance_m < 40.0);
    let last = r.trajectory.last().unwrap();
    assert!(last.lateral > 1.75, "ended at lateral {}", last.lateral);
    let r = run_episode(&t, &cfg, &mut Constant(-0.3), 1).unwrap();
    assert_eq!(r.end, EndReason::OffRoad);
    assert!((r.end_s - r.trajectory.last().unwrap().s).abs() < 1e-12);
}

#[test]
fn a_run_out_of_time_is_a_timeout() {
    let t = fixture("short_straight");
    let cfg = SimConfig {
        timeout_factor: 0.01,
        ..SimConfig::default()
    };
    let r = expert_run(&t, &cfg, 1);
    assert_eq!(r.end, EndReason::Timeout);
    // 0.01 * 120 m / 5.56 m/s + 10 s.
    assert!((r.duration_s - 10.216).abs() < 0.2, "{}", r.duration_s);
}

#[test]
fn odometer_counts_zigzag_progress_does_not() {
    let t = fixture("short_straight");
    let cfg = SimConfig::default();
    let straight = expert_run(&t, &cfg, 1);
    assert!(straight.finished);
    assert!((straight.progress_m - t.length()).abs() < 1e-9);
    assert!(
        (straight.distance_m - t.length()).abs() < 1.0,
        "{}",
        straight.distance_m
    );
    // A weaving driver covers more ground for the same progress.
    struct Weave(PurePursuit);
    impl Driver for Weave {
        fn name(&self) -> &str {
            "weave"
        }
        fn steer(&mut self, obs: &Observation<'_>) -> f64 {
            self.0.command(obs) + 0.15 * (obs.time_s * 1.5).sin()
        }
    }
    let w = run_episode(&t, &cfg, &mut Weave(PurePursuit::default()), 1).unwrap();
    assert!(w.finished, "{:?}", w.end);
    assert!(
        w.distance_m > straight.distance_m + 0.05,
        "{} vs {}",
        w.distance_m,
        straight.distance_m
    );
    assert!(w.max_abs_lateral_m > straight.max_abs_lateral_m);
}

#[test]
fn mixture_with_beta_one_or_zero_is_one_driver() {
    let t = fixture("short_curves");
    let cfg = SimConfig::default();
    let pure = expert_run(&t, &cfg, 5);
    let mut m = Mixture::new(
        PurePursuit::default(),
        Constant(0.4),
        1.0,
        seed::stream(5, "beta"),
    );
    assert_eq!(
        bits(&run_episode(&t, &cfg, &mut m, 5).unwrap()),
        bits(&pure)
    );
    let mut m = Mixture::new(
        Constant(0.4),
        PurePursuit::default(),
        0.0,
        seed::stream(5, "beta"),
    );
    assert_eq!(
        bits(&run_episode(&t, &cfg, &mut m, 5).unwrap()),
        bits(&pure)
    );
    let mut m = Mixture::new(
        PurePursuit::default(),
        Constant(0.4),
        0.5,
        seed::stream(5, "beta"),
    );
    assert_ne!(
        bits(&run_episode(&t, &cfg, &mut m, 5).unwrap()),
        bits(&pure)
    );
}

#[test]
fn expert_finishes_the_fixtures_close_to_the_lane_centre() {
    let cfg = SimConfig::default();
    for name in ["short_curves", "short_straight"] {
        let t = fixture(name);
        for run in 1..=3 {
            let r = expert_run(&t, &cfg, seed::run_seed(seed::THESIS_SEED, name, run));
            assert!(r.finished, "{name} run {run}: {:?} at {}", r.end, r.end_s);
            assert!(
                r.max_abs_lateral_m < 0.5,
                "{name} run {run}: {}",
                r.max_abs_lateral_m
            );
        }
    }
}

/// The three thesis tracks, three seeded runs each: the expert finishes all of them
/// within half a metre of the lane centre.
#[test]
fn expert_finishes_the_thesis_tracks_in_every_run() {
    let cfg = SimConfig::default();
    for name in ["train1", "train2", "test"] {
        let t = Track::load(repo().join(format!("tracks/{name}.toml"))).unwrap();
        for run in 1..=3 {
            let r = expert_run(&t, &cfg, seed::run_seed(seed::THESIS_SEED, name, run));
            finished_within(&r, 0.5, &format!("{name} run {run}"));
            // Distance driven is within 1 % of the route (the car cuts or widens curves a
            // little, as a human would).
            assert!((r.distance_m - t.length()).abs() < 0.01 * t.length());
        }
    }
}

#[test]
fn an_episode_can_start_part_way_along_the_route() {
    let t = fixture("short_curves");
    let cfg = SimConfig::default();
    let mut sim = lanekeep_sim::Simulation::new_at(&t, &cfg, 5, 120.0).unwrap();
    let f0 = sim.frenet();
    assert!(
        (f0.s - 120.0).abs() < 0.5 && f0.lateral_offset.abs() < 0.31,
        "{f0:?}"
    );
    let mut e = PurePursuit::default();
    while sim.step_decision(e.command(&sim.observe(None))).is_none() {}
    let r = sim.into_record();
    assert!(r.finished);
    assert!(
        (r.distance_m - (t.length() - 120.0)).abs() < 2.0,
        "{}",
        r.distance_m
    );
    // Starting at 0 is exactly `new`.
    let a = lanekeep_sim::Simulation::new_at(&t, &cfg, 5, 0.0)
        .unwrap()
        .observe(None)
        .pose;
    let b = lanekeep_sim::Simulation::new(&t, &cfg, 5)
        .unwrap()
        .observe(None)
        .pose;
    assert_eq!(a, b);
}

fn human_run(track: &Track, cfg: &SimConfig, seed: u64) -> RunRecord {
    run_episode(
        track,
        cfg,
        &mut ExpertConfig::default().build(cfg, seed),
        seed,
    )
    .unwrap()
}

/// The human-like expert on the three thesis tracks and the extrapolation tracks, five
/// seeded runs each: it finishes every one, inside its lane (the car's centre within
/// 0.85 m of the lane centre, so its body never crosses a line), wandering more than pure
/// pursuit does.
#[test]
fn the_human_expert_finishes_every_shipped_track_in_every_run() {
    let cfg = SimConfig::default();
    for name in [
        "train1",
        "train2",
        "test",
        "extrapolation/train1",
        "extrapolation/train2",
        "extrapolation/test",
    ] {
        let t = Track::load(repo().join(format!("tracks/{name}.toml"))).unwrap();
        for run in 1..=5 {
            let run_seed = seed::run_seed(seed::THESIS_SEED, name, run);
            let r = human_run(&t, &cfg, run_seed);
            finished_within(&r, 0.85, &format!("{name} run {run}"));
            let pp = expert_run(&t, &cfg, run_seed);
            assert!(
                r.mean_abs_lateral_m > pp.mean_abs_lateral_m,
                "{name} run {run}: the human {} against pure pursuit {}",
                r.mean_abs_lateral_m,
                pp.mean_abs_lateral_m
            );
        }
    }
}

/// The human expert is seeded: the same run seed gives the same run to the last bit (on
/// any thread), another seed another run; `reset` starts the same run again.
#[test]
fn the_human_expert_is_deterministic_per_seed() {
    let t = fixture("short_curves");
    let cfg = SimConfig::default();
    let a = human_run(&t, &cfg, 42);
    assert_eq!(bits(&a), bits(&human_run(&t, &cfg, 42)));
    let t2 = t.clone();
    let other_thread = std::thread::spawn(move || human_run(&t2, &SimConfig::default(), 42))
        .join()
        .unwrap();
    assert_eq!(bits(&a), bits(&other_thread));
    assert_ne!(bits(&a), bits(&human_run(&t, &cfg, 43)));
    // The actuator noise alone off: the human's own noise still makes seeds differ.
    let quiet = SimConfig {
        noise: NoiseConfig::none(),
        ..SimConfig::default()
    };
    assert_ne!(
        bits(&human_run(&t, &quiet, 1)),
        bits(&human_run(&t, &quiet, 2))
    );
    // One expert driven twice, reset between: the same run.
    let mut e = ExpertConfig::default().build(&cfg, 42);
    let first = run_episode(&t, &cfg, &mut e, 42).unwrap();
    let again = run_episode(&t, &cfg, &mut e, 42).unwrap();
    assert_eq!(bits(&first), bits(&again));
    assert_eq!(bits(&first), bits(&a));
}

/// `kind = "pure_pursuit"` is the pure-pursuit expert lanekeep had before the human
/// model, bit for bit: every earlier figure can be rerun.
#[test]
fn the_pure_pursuit_kind_is_the_old_expert_bit_for_bit() {
    let t = fixture("short_curves");
    let cfg = SimConfig::default();
    let old = expert_run(&t, &cfg, 9);
    let mut e = ExpertConfig::pure_pursuit().build(&cfg, 9);
    assert_eq!(bits(&run_episode(&t, &cfg, &mut e, 9).unwrap()), bits(&old));
}

/// The human's command is not a function of the pose alone: two runs through nearly the
/// same states label them differently (the remnant), unlike pure pursuit's.
#[test]
fn the_human_expert_labels_the_same_state_differently_from_run_to_run() {
    let t = fixture("short_straight");
    let cfg = SimConfig {
        noise: NoiseConfig::none(),
        ..SimConfig::default()
    };
    let commands = |seed: u64| {
        let mut e = ExpertConfig::default().build(&cfg, seed);
        let mut sim = lanekeep_sim::Simulation::new(&t, &cfg, seed).unwrap();
        let mut out = Vec::new();
        loop {
            let c = e.command(&sim.observe(None));
            out.push(c);
            if sim.step_decision(c).is_some() {
                break out;
            }
        }
    };
    let (a, b) = (commands(1), commands(2));
    let n = a.len().min(b.len());
    let rms = (a[..n]
        .iter()
        .zip(&b[..n])
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        / n as f64)
        .sqrt();
    // On a straight, pure pursuit with no noise steers (nearly) the same every run; the
    // human differs by about its remnant and wander.
    assert!(rms > 0.02, "rms difference {rms}");
}
