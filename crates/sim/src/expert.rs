//! The pure-pursuit expert that stands in for the thesis's human driver.

use lanekeep_track::Projector;

use crate::driver::{Driver, Observation};

/// Pure pursuit on the right-lane centre line with privileged state.
///
/// The look-ahead point is on the right-lane centre `lookahead_m` ahead (along the
/// route) of the rear axle's foot point; the front-wheel angle that puts the rear axle on
/// the circle through it is `atan(2 L sin(alpha) / d)`, with `alpha` the bearing of the
/// point from the car's heading and `d` its distance. Because the command is held for a
/// whole decision period (0.2 s at 5 Hz), the pose is first predicted `lead_s` ahead
/// along the current arc: the expert aims where the car will be while its command acts.
#[derive(Debug, Clone)]
pub struct PurePursuit {
    /// Look-ahead distance along the route, metres.
    pub lookahead_m: f64,
    /// Prediction horizon, seconds.
    pub lead_s: f64,
    projector: Projector,
}

impl Default for PurePursuit {
    fn default() -> Self {
        Self::new(6.0, 0.1)
    }
}

impl PurePursuit {
    /// Tuned for 20 km/h by default: look-ahead 6 m (about 1.1 s), lead 0.1 s.
    pub fn new(lookahead_m: f64, lead_s: f64) -> Self {
        Self {
            lookahead_m,
            lead_s,
            projector: Projector::new(),
        }
    }

    /// The expert's command for `obs` (also its imitation label).
    pub fn command(&mut self, obs: &Observation<'_>) -> f64 {
        self.aim(obs, 0.0).command
    }

    /// Pure pursuit towards a line `offset_m` left of the right-lane centre (negative:
    /// right of it): the command, and the route's arc length at the predicted rear
    /// axle's foot point.
    pub fn aim(&mut self, obs: &Observation<'_>, offset_m: f64) -> Aim {
        let p = obs.pose;
        // Predict the pose `lead_s` ahead on the current arc (bicycle model).
        let ds = obs.speed_mps * self.lead_s;
        let k = obs.wheel_angle.tan() / obs.wheelbase_m;
        let yaw = p.yaw + k * ds;
        let mid = p.yaw + 0.5 * k * ds;
        let (cx, cy) = (p.x + ds * mid.cos(), p.y + ds * mid.sin());
        let rx = cx - obs.rear_axle_offset_m * yaw.cos();
        let ry = cy - obs.rear_axle_offset_m * yaw.sin();
        let f = self.projector.project(obs.track, rx, ry, yaw);
        let lane = obs.track.right_lane_offset() + offset_m;
        let (tx, ty) = obs.track.offset_point(f.s + self.lookahead_m, lane);
        let (dx, dy) = (tx - rx, ty - ry);
        let d = dx.hypot(dy).max(1e-6);
        let alpha = dy.atan2(dx) - yaw;
        let delta = (2.0 * obs.wheelbase_m * alpha.sin() / d).atan();
        Aim {
            command: (delta / obs.max_wheel_angle).clamp(-1.0, 1.0),
            foot_s: f.s,
        }
    }
}

/// What [`PurePursuit::aim`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aim {
    /// The steering command, in [-1, 1].
    pub command: f64,
    /// Arc length of the predicted rear axle's foot point on the route, metres.
    pub foot_s: f64,
}

impl Driver for PurePursuit {
    fn name(&self) -> &str {
        "expert"
    }
    fn reset(&mut self) {
        self.projector.reset();
    }
    fn steer(&mut self, obs: &Observation<'_>) -> f64 {
        self.command(obs)
    }
}
