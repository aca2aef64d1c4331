//! Episodes: start, step by decisions, end conditions, metrics, trajectory.

use std::sync::Arc;

use lanekeep_track::{Frenet, Projector, Track};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::config::SimConfig;
use crate::driver::{CameraFrame, Driver, Observation};
use crate::error::Result;
use crate::vehicle::{CarWorld, Pose2};
use lanekeep_seed as seed;

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// The car's centre reached the target (arc length >= route length).
    Finished,
    /// The car's centre went past a road edge.
    OffRoad,
    /// The car's centre crossed the centre line into the oncoming lane.
    OppositeLane,
    /// The time limit ran out.
    Timeout,
}

impl EndReason {
    /// The name used in tables and JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            EndReason::Finished => "finished",
            EndReason::OffRoad => "off_road",
            EndReason::OppositeLane => "opposite_lane",
            EndReason::Timeout => "timeout",
        }
    }
}

/// One trajectory sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPoint {
    /// Simulated time, seconds.
    pub t: f64,
    /// Car centre x, metres.
    pub x: f64,
    /// Car centre y, metres.
    pub y: f64,
    /// Heading, radians.
    pub yaw: f64,
    /// Forward speed, m/s.
    pub speed: f64,
    /// Route arc length of the car's centre, metres.
    pub s: f64,
    /// Offset from the right-lane centre, metres (positive = left).
    pub lateral: f64,
    /// Heading error, radians.
    pub heading_error: f64,
    /// Steering command in force (after noise, clamped), [-1, 1].
    pub steer: f64,
    /// Front-wheel angle, radians.
    pub wheel_angle: f64,
    /// Odometer, metres.
    pub odometer: f64,
}

/// What a finished episode reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Track name.
    pub track: String,
    /// The run's seed (all its random streams derive from it).
    pub seed: u64,
    /// Odometer distance until the end, metres (the thesis's "distance driven").
    pub distance_m: f64,
    /// Route progress (arc length of the end point, clamped to the route), metres.
    pub progress_m: f64,
    /// Whether the target was reached.
    pub finished: bool,
    /// Why the episode ended.
    pub end: EndReason,
    /// Where it ended: arc length, metres.
    pub end_s: f64,
    /// Where it ended: x, metres.
    pub end_x: f64,
    /// Where it ended: y, metres.
    pub end_y: f64,
    /// Simulated duration, seconds.
    pub duration_s: f64,
    /// Largest |offset from the right-lane centre| over the run, metres.
    pub max_abs_lateral_m: f64,
    /// Mean |offset from the right-lane centre| over physics steps, metres.
    pub mean_abs_lateral_m: f64,
    /// Physics steps simulated.
    pub physics_steps: u64,
    /// Trajectory points (every decision, or as configured).
    pub trajectory: Vec<TrajectoryPoint>,
}

/// The track an episode drives: borrowed (the runner's loops) or shared, so that an
/// episode can outlive the caller's stack frame (an environment object that a scripting
/// language holds).
enum TrackRef<'t> {
    Borrowed(&'t Track),
    Shared(Arc<Track>),
}

impl TrackRef<'_> {
    fn get(&self) -> &Track {
        match self {
            TrackRef::Borrowed(t) => t,
            TrackRef::Shared(t) => t,
        }
    }
}

/// A running episode, stepped one driver decision at a time, so that callers can render
/// frames, consult several drivers and record data between decisions.
pub struct Simulation<'t> {
    track: TrackRef<'t>,
    cfg: SimConfig,
    seed: u64,
    car: CarWorld,
    projector: Projector,
    noise_rng: ChaCha8Rng,
    steering_noise: Option<Normal<f64>>,
    frenet: Frenet,
    time_s: f64,
    steps: u64,
    decisions: u64,
    odometer: f64,
    max_abs_lat: f64,
    sum_abs_lat: f64,
    end: Option<EndReason>,
    steer: f64,
    timeout_s: f64,
    trajectory: Vec<TrajectoryPoint>,
}

fn clamped_normal(rng: &mut ChaCha8Rng, sd: f64, max: f64) -> f64 {
    if sd <= 0.0 || max <= 0.0 {
        return 0.0;
    }
    // Box-Muller from two uniforms keeps the draw count fixed per call.
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
    (z * sd).clamp(-max, max)
}

impl<'t> Simulation<'t> {
    /// Places the car in the right lane at the route start, perturbed by the `start`
    /// stream of `seed`.
    pub fn new(track: &'t Track, cfg: &SimConfig, seed: u64) -> Result<Self> {
        Self::new_at(track, cfg, seed, 0.0)
    }

    /// Like [`Simulation::new`], holding a share of the track instead of borrowing it, so
    /// the episode can be kept in an object of its own (the Python environment's).
    pub fn new_shared(
        track: Arc<Track>,
        cfg: &SimConfig,
        seed: u64,
    ) -> Result<Simulation<'static>> {
        Simulation::start(TrackRef::Shared(track), cfg, seed, 0.0)
    }

    /// Like [`Simulation::new`] but starting at arc length `start_s` (clamped to the
    /// route), e.g. just before a curve chosen for collection. The odometer starts at 0
    /// and the time limit covers the rest of the route.
    pub fn new_at(track: &'t Track, cfg: &SimConfig, seed: u64, start_s: f64) -> Result<Self> {
        Self::start(TrackRef::Borrowed(track), cfg, seed, start_s)
    }

    fn start(track_ref: TrackRef<'t>, cfg: &SimConfig, seed: u64, start_s: f64) -> Result<Self> {
        cfg.validate()?;
        let track = track_ref.get();
        let start_s = if start_s.is_finite() {
            start_s.clamp(0.0, (track.length() - 1.0).max(0.0))
        } else {
            0.0
        };
        let mut start_rng = seed::stream(seed, seed::names::START);
        let n = &cfg.noise;
        let dl = clamped_normal(&mut start_rng, n.start_lateral_sd_m, n.start_lateral_max_m);
        let dh = clamped_normal(
            &mut start_rng,
            n.start_heading_sd_deg,
            n.start_heading_max_deg,
        )
        .to_radians();
        let c = track.point_at(start_s);
        let (x, y) = track.offset_point(start_s, track.right_lane_offset() + dl);
        let start = Pose2 {
            x,
            y,
            yaw: c.heading + dh,
        };
        let (bx0, by0, bx1, by1) = track.bounds();
        let car = CarWorld::new(cfg, start, (bx0, by0, bx1, by1));
        let mut projector = Projector::new();
        let frenet = projector.project(track, start.x, start.y, start.yaw);
        let steering_noise =
            (n.steering_sd > 0.0).then(|| Normal::new(0.0, n.steering_sd).expect("validated sd"));
        let timeout_s = cfg.timeout_factor * (track.length() - start_s) / cfg.speed_mps() + 10.0;
        let mut sim = Self {
            track: track_ref,
            cfg: *cfg,
            seed,
            car,
            projector,
            noise_rng: seed::stream(seed, seed::names::STEERING_NOISE),
            steering_noise,
            frenet,
            time_s: 0.0,
            steps: 0,
            decisions: 0,
            odometer: 0.0,
            max_abs_lat: frenet.lateral_offset.abs(),
            sum_abs_lat: 0.0,
            end: None,
            steer: 0.0,
            timeout_s,
            trajectory: Vec::new(),
        };
        sim.push_point();
        Ok(sim)
    }

    /// The observation for the next decision (`camera` is attached by the caller).
    pub fn observe<'a>(&'a self, camera: Option<CameraFrame<'a>>) -> Observation<'a> {
        let v = &self.cfg.vehicle;
        Observation {
            time_s: self.time_s,
            decision: self.decisions,
            pose: self.car.pose(),
            body: self.car.body_pose(),
            speed_mps: self.car.forward_speed(),
            wheel_angle: self.car.wheel_angle(),
            rear_axle_offset_m: 0.5 * v.wheelbase_m,
            wheelbase_m: v.wheelbase_m,
            max_wheel_angle: v.max_wheel_angle_deg.to_radians(),
            frenet: self.frenet,
            track: self.track.get(),
            camera,
        }
    }

    /// Applies `steer` (plus actuator noise) for one decision period, checking the end
    /// conditions every physics step. Returns the end reason once the episode is over.
    pub fn step_decision(&mut self, steer: f64) -> Option<EndReason> {
        if self.end.is_some() {
            return self.end;
        }
        let noise = self
            .steering_noise
            .map_or(0.0, |d| d.sample(&mut self.noise_rng));
        let steer = if steer.is_finite() { steer } else { 0.0 };
        self.steer = (steer + noise).clamp(-1.0, 1.0);
        self.decisions += 1;
        let every = self.cfg.trajectory_every;
        for _ in 0..self.cfg.steps_per_decision() {
            let before = self.car.pose();
            self.car.step(self.steer);
            self.steps += 1;
            self.time_s = self.steps as f64 / f64::from(self.cfg.physics_hz);
            let p = self.car.pose();
            self.odometer += (p.x - before.x).hypot(p.y - before.y);
            self.frenet = self.projector.project(self.track.get(), p.x, p.y, p.yaw);
            let lat = self.frenet.lateral_offset.abs();
            self.max_abs_lat = self.max_abs_lat.max(lat);
            self.sum_abs_lat += lat;
            self.end = self.check_end();
            if self.end.is_some() {
                self.push_point();
                return self.end;
            }
            if every > 0 && self.steps.is_multiple_of(u64::from(every)) {
                self.push_point();
            }
        }
        if every == 0 {
            self.push_point();
        }
        None
    }

    fn check_end(&self) -> Option<EndReason> {
        let f = &self.frenet;
        let half_road = 0.5 * self.track.get().road().road_width_m;
        if f.s >= self.track.get().length() {
            Some(EndReason::Finished)
        } else if f.lateral_from_centre.abs() > half_road {
            Some(EndReason::OffRoad)
        } else if f.lateral_from_centre > 0.0 {
            Some(EndReason::OppositeLane)
        } else if self.time_s >= self.timeout_s {
            Some(EndReason::Timeout)
        } else {
            None
        }
    }

    fn push_point(&mut self) {
        let p = self.car.pose();
        self.trajectory.push(TrajectoryPoint {
            t: self.time_s,
            x: p.x,
            y: p.y,
            yaw: p.yaw,
            speed: self.car.forward_speed(),
            s: self.frenet.s,
            lateral: self.frenet.lateral_offset,
            heading_error: self.frenet.heading_error,
            steer: self.steer,
            wheel_angle: self.car.wheel_angle(),
            odometer: self.odometer,
        });
    }

    /// The end reason, once the episode is over.
    pub fn end(&self) -> Option<EndReason> {
        self.end
    }

    /// The car's current Frenet coordinates.
    pub fn frenet(&self) -> Frenet {
        self.frenet
    }

    /// Odometer so far, metres.
    pub fn odometer(&self) -> f64 {
        self.odometer
    }

    /// Simulated time so far, seconds.
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The track being driven.
    pub fn track(&self) -> &Track {
        self.track.get()
    }

    /// Finishes the record (call after the episode ended, or to cut it short: an episode
    /// still running is reported as a timeout).
    pub fn into_record(self) -> RunRecord {
        let p = self.car.pose();
        let end = self.end.unwrap_or(EndReason::Timeout);
        let track = self.track.get();
        RunRecord {
            track: track.name().to_string(),
            seed: self.seed,
            distance_m: self.odometer,
            progress_m: self.frenet.s.clamp(0.0, track.length()),
            finished: end == EndReason::Finished,
            end,
            end_s: self.frenet.s,
            end_x: p.x,
            end_y: p.y,
            duration_s: self.time_s,
            max_abs_lateral_m: self.max_abs_lat,
            mean_abs_lateral_m: if self.steps > 0 {
                self.sum_abs_lat / self.steps as f64
            } else {
                0.0
            },
            physics_steps: self.steps,
            trajectory: self.trajectory,
        }
    }
}

/// Drives `driver` on `track` until the episode ends.
pub fn run_episode(
    track: &Track,
    cfg: &SimConfig,
    driver: &mut dyn Driver,
    seed: u64,
) -> Result<RunRecord> {
    driver.reset();
    let mut sim = Simulation::new(track, cfg, seed)?;
    loop {
        let steer = driver.steer(&sim.observe(None));
        if sim.step_decision(steer).is_some() {
            break;
        }
    }
    Ok(sim.into_record())
}
