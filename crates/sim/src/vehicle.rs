//! The rapier3d world: flat ground and one car on rapier's ray-cast vehicle controller.
//!
//! rapier works in `f32` with glam types, y up; this module is the only place they appear.
//! The track's plane (x east, y north) maps to rapier's (x, -z), so a yaw about rapier's
//! +y is the track's heading, and the car's local +x is forward, +z to its right.

use rapier3d::control::{DynamicRayCastVehicleController, WheelTuning};
use rapier3d::prelude::*;

use crate::config::SimConfig;

/// A planar pose of the car's centre in track coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose2 {
    /// x, metres (east).
    pub x: f64,
    /// y, metres (north).
    pub y: f64,
    /// Heading, radians counter-clockwise from +x.
    pub yaw: f64,
}

/// Full 3D pose of the chassis, for cameras: position (track x, y and height z) and the
/// body's forward, left and up unit vectors in track coordinates (x east, y north, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPose {
    /// Chassis centre (x, y, height).
    pub position: [f64; 3],
    /// Forward unit vector.
    pub forward: [f64; 3],
    /// Left unit vector.
    pub left: [f64; 3],
    /// Up unit vector.
    pub up: [f64; 3],
}

const CHASSIS_HALF_HEIGHT: f32 = 0.35;
const SUSPENSION_REST: f32 = 0.30;
const SUSPENSION_STIFFNESS: f32 = 50.0;

fn to_track(v: Vector) -> [f64; 3] {
    [f64::from(v.x), -f64::from(v.z), f64::from(v.y)]
}

/// The physics world with one car.
pub struct CarWorld {
    world: PhysicsWorld,
    chassis: RigidBodyHandle,
    vehicle: DynamicRayCastVehicleController,
    mass: f32,
    wheel_angle: f64,
    max_angle: f64,
    max_rate_per_step: f64,
    /// The steering lag's share of the gap closed per physics step (`None`: no lag).
    lag_follow: Option<f64>,
    /// The lagged steering target, radians.
    lagged: f64,
    dt: f64,
    target_speed: f64,
}

impl CarWorld {
    /// Builds the world with the car's centre at `start` (track coordinates), moving
    /// forward at the configured speed, suspension at rest. `ground_bounds` is
    /// `(min_x, min_y, max_x, max_y)` of the area the car can reach.
    pub fn new(cfg: &SimConfig, start: Pose2, ground_bounds: (f64, f64, f64, f64)) -> Self {
        let v = &cfg.vehicle;
        let mut world = PhysicsWorld::new();
        world.integration_parameters.dt = 1.0 / cfg.physics_hz as f32;

        // A thick slab a little larger than the route: the road itself is only geometry,
        // judged by the Frenet projection, so the ground is flat everywhere.
        let margin = 200.0;
        let (x0, y0, x1, y1) = ground_bounds;
        let hx = ((x1 - x0) * 0.5 + margin) as f32;
        let hz = ((y1 - y0) * 0.5 + margin) as f32;
        let (cx, cz) = (((x0 + x1) * 0.5) as f32, (-(y0 + y1) * 0.5) as f32);
        let ground = ColliderBuilder::cuboid(hx, 1.0, hz)
            .translation(Vector::new(cx, -1.0, cz))
            .friction(1.0);
        world.insert_collider(ground, None);

        let mass = v.mass_kg as f32;
        let (hl, hw) = ((v.length_m * 0.5) as f32, (v.width_m * 0.5) as f32);
        // Sag at rest: four springs of stiffness k per kg carry m g.
        let sag = 9.81 / (4.0 * SUSPENSION_STIFFNESS);
        let radius = v.wheel_radius_m as f32;
        let height = radius + SUSPENSION_REST - sag + CHASSIS_HALF_HEIGHT;
        let yaw = start.yaw as f32;
        let speed = cfg.speed_mps() as f32;
        let forward = Vector::new(yaw.cos(), 0.0, -yaw.sin());
        let body = RigidBodyBuilder::dynamic()
            .translation(Vector::new(start.x as f32, height, -(start.y as f32)))
            .rotation(Vector::new(0.0, yaw, 0.0))
            .linvel(forward * speed)
            .can_sleep(false);
        let volume = 8.0 * hl * CHASSIS_HALF_HEIGHT * hw;
        let collider = ColliderBuilder::cuboid(hl, CHASSIS_HALF_HEIGHT, hw).density(mass / volume);
        let (chassis, _) = world.insert(body, collider);

        let tuning = WheelTuning {
            suspension_stiffness: SUSPENSION_STIFFNESS,
            suspension_compression: 4.0,
            suspension_damping: 5.0,
            max_suspension_force: 30_000.0,
            friction_slip: 10.5,
            side_friction_stiffness: 1.0,
            max_suspension_travel: 0.25,
        };
        let mut vehicle = DynamicRayCastVehicleController::new(chassis);
        let (ax, tz) = ((v.wheelbase_m * 0.5) as f32, (v.track_width_m * 0.5) as f32);
        // Front left, front right, rear left, rear right (+z is the car's right).
        for (x, z) in [(ax, -tz), (ax, tz), (-ax, -tz), (-ax, tz)] {
            vehicle.add_wheel(
                Vector::new(x, -CHASSIS_HALF_HEIGHT, z),
                -Vector::Y,
                Vector::Z,
                SUSPENSION_REST,
                radius,
                &tuning,
            );
        }
        let dt = 1.0 / f64::from(cfg.physics_hz);
        Self {
            world,
            chassis,
            vehicle,
            mass,
            wheel_angle: 0.0,
            max_angle: v.max_wheel_angle_deg.to_radians(),
            max_rate_per_step: v.max_steer_rate_deg_s.to_radians() * dt,
            lag_follow: (v.steer_lag_s > 0.0).then(|| 1.0 - (-dt / v.steer_lag_s).exp()),
            lagged: 0.0,
            dt,
            target_speed: cfg.speed_mps(),
        }
    }

    /// Advances one physics step with steering command `steer` in [-1, 1] (positive =
    /// left). The front-wheel angle moves towards `steer * max_angle` through the
    /// actuator's lag, at the rate limit; the speed controller holds the target speed.
    pub fn step(&mut self, steer: f64) {
        let mut target = steer.clamp(-1.0, 1.0) * self.max_angle;
        if let Some(follow) = self.lag_follow {
            self.lagged += follow * (target - self.lagged);
            target = self.lagged;
        }
        let delta =
            (target - self.wheel_angle).clamp(-self.max_rate_per_step, self.max_rate_per_step);
        self.wheel_angle += delta;

        let speed = self.forward_speed();
        // Proportional speed control: a 1 m/s error commands 1.5 m/s^2, split over the
        // rear (driven) wheels; braking on all four wheels when far too fast.
        let accel = 1.5 * (self.target_speed - speed);
        let force = (accel as f32) * self.mass;
        let wheels = self.vehicle.wheels_mut();
        for (i, w) in wheels.iter_mut().enumerate() {
            if i < 2 {
                w.steering = self.wheel_angle as f32;
                w.engine_force = 0.0;
            } else {
                w.engine_force = 0.5 * force;
            }
            w.brake = 0.0;
        }
        let world = &mut self.world;
        let q = world.broad_phase.as_query_pipeline_mut(
            world.narrow_phase.query_dispatcher(),
            &mut world.bodies,
            &mut world.colliders,
            QueryFilter::exclude_dynamic().exclude_rigid_body(self.chassis),
        );
        self.vehicle.update_vehicle(self.dt as f32, q);
        world.step();
    }

    fn body(&self) -> &RigidBody {
        &self.world.bodies[self.chassis]
    }

    /// Speed along the car's forward axis, m/s.
    pub fn forward_speed(&self) -> f64 {
        let b = self.body();
        let f = *b.rotation() * Vector::X;
        f64::from(b.linvel().dot(f))
    }

    /// Planar pose of the chassis centre.
    pub fn pose(&self) -> Pose2 {
        let b = self.body();
        let p = b.translation();
        let f = *b.rotation() * Vector::X;
        Pose2 {
            x: f64::from(p.x),
            y: -f64::from(p.z),
            yaw: f64::from(-f.z).atan2(f64::from(f.x)),
        }
    }

    /// Full pose of the chassis for mounting a camera.
    pub fn body_pose(&self) -> BodyPose {
        let b = self.body();
        let r = *b.rotation();
        BodyPose {
            position: to_track(b.translation()),
            forward: to_track(r * Vector::X),
            left: to_track(r * -Vector::Z),
            up: to_track(r * Vector::Y),
        }
    }

    /// Current front-wheel angle, radians (positive = left).
    pub fn wheel_angle(&self) -> f64 {
        self.wheel_angle
    }

    /// Yaw rate about the vertical, rad/s (positive = turning left).
    pub fn yaw_rate(&self) -> f64 {
        f64::from(self.body().angvel().y)
    }
}
