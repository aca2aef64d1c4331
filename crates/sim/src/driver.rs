//! Who steers: the [`Driver`] trait and what a driver sees.

use lanekeep_track::{Frenet, Track};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::vehicle::{BodyPose, Pose2};

/// A camera image handed to a driver, borrowed from whoever rendered it (the render
/// crate's `Image` in the closed loop): tightly packed RGB rows, top row first. A view,
/// so that no decision copies its frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CameraFrame<'a> {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 3` bytes.
    pub rgb: &'a [u8],
}

/// What a driver sees at a decision.
///
/// The privileged part (pose, Frenet coordinates, the track) is what the scripted expert
/// uses; a learned policy should look only at `camera`.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// Simulated time, seconds.
    pub time_s: f64,
    /// 0-based index of this decision in the episode.
    pub decision: u64,
    /// Planar pose of the car's centre.
    pub pose: Pose2,
    /// 3D pose of the chassis (for cameras).
    pub body: BodyPose,
    /// Forward speed, m/s.
    pub speed_mps: f64,
    /// Current front-wheel angle, radians (positive = left).
    pub wheel_angle: f64,
    /// Distance from the rear axle to the car's centre, metres (half the wheelbase).
    pub rear_axle_offset_m: f64,
    /// Wheelbase, metres.
    pub wheelbase_m: f64,
    /// Largest front-wheel angle, radians (steering 1.0).
    pub max_wheel_angle: f64,
    /// The car's centre relative to the route.
    pub frenet: Frenet,
    /// The route.
    pub track: &'a Track,
    /// The camera frame, when a renderer is attached.
    pub camera: Option<CameraFrame<'a>>,
}

/// Anything that turns an observation into a steering command.
pub trait Driver {
    /// Short name for logs and provenance (`expert`, `policy`, ...).
    fn name(&self) -> &str;

    /// Called at the start of every episode.
    fn reset(&mut self) {}

    /// Steering command in [-1, 1], positive = left; held until the next decision.
    /// Values outside the range are clamped by the simulator.
    fn steer(&mut self, obs: &Observation<'_>) -> f64;
}

impl<D: Driver + ?Sized> Driver for Box<D> {
    fn name(&self) -> &str {
        (**self).name()
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn steer(&mut self, obs: &Observation<'_>) -> f64 {
        (**self).steer(obs)
    }
}

/// DAgger's mixture: at each decision the `first` driver steers with probability `beta`,
/// the `second` otherwise. Both are consulted every decision so stateful drivers stay
/// in step; the choice comes from its own seeded stream.
pub struct Mixture<A, B> {
    /// Chosen with probability `beta`.
    pub first: A,
    /// Chosen otherwise.
    pub second: B,
    /// Probability of `first`, in [0, 1].
    pub beta: f64,
    rng: ChaCha8Rng,
    name: String,
    last_first: bool,
}

impl<A: Driver, B: Driver> Mixture<A, B> {
    /// A mixture drawing its choices from `rng`.
    pub fn new(first: A, second: B, beta: f64, rng: ChaCha8Rng) -> Self {
        let name = format!("mix({},{},{beta})", first.name(), second.name());
        Self {
            first,
            second,
            beta: beta.clamp(0.0, 1.0),
            rng,
            name,
            last_first: false,
        }
    }

    /// Whether the last decision used `first`.
    pub fn last_was_first(&self) -> bool {
        self.last_first
    }
}

impl<A: Driver, B: Driver> Driver for Mixture<A, B> {
    fn name(&self) -> &str {
        &self.name
    }
    fn reset(&mut self) {
        self.first.reset();
        self.second.reset();
    }
    fn steer(&mut self, obs: &Observation<'_>) -> f64 {
        let a = self.first.steer(obs);
        let b = self.second.steer(obs);
        self.last_first = self.rng.random::<f64>() < self.beta;
        if self.last_first { a } else { b }
    }
}

/// A driver that always returns the same command (tests, open-loop probes).
#[derive(Debug, Clone, Copy)]
pub struct Constant(pub f64);

impl Driver for Constant {
    fn name(&self) -> &str {
        "constant"
    }
    fn steer(&mut self, _obs: &Observation<'_>) -> f64 {
        self.0
    }
}
