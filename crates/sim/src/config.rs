//! Simulator configuration: rates, speed, the car, noise. Serde structs with defaults.

use serde::{Deserialize, Serialize};

use crate::error::{Result, SimError};

/// Geometry, mass and actuators of the car (defaults: a mid-size saloon).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleConfig {
    /// Body length, metres.
    pub length_m: f64,
    /// Body width, metres.
    pub width_m: f64,
    /// Distance between the axles, metres.
    pub wheelbase_m: f64,
    /// Distance between the left and right wheels, metres.
    pub track_width_m: f64,
    /// Mass, kilograms.
    pub mass_kg: f64,
    /// Wheel radius, metres.
    pub wheel_radius_m: f64,
    /// Largest front-wheel angle, degrees (steering command 1.0 = full left).
    pub max_wheel_angle_deg: f64,
    /// Fastest change of the front-wheel angle, degrees per second.
    pub max_steer_rate_deg_s: f64,
    /// Time constant of the steering actuator's first-order lag, seconds: the wheels
    /// follow the command through it, then the rate limit (0: no lag, the wheels head for
    /// the command at once).
    pub steer_lag_s: f64,
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self {
            length_m: 4.5,
            width_m: 1.8,
            wheelbase_m: 2.7,
            track_width_m: 1.55,
            mass_kg: 1300.0,
            wheel_radius_m: 0.32,
            max_wheel_angle_deg: 30.0,
            max_steer_rate_deg_s: 90.0,
            steer_lag_s: 0.0,
        }
    }
}

/// Seeded randomness that makes runs differ slightly, as the thesis's three runs did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Standard deviation of the start position across the lane, metres.
    pub start_lateral_sd_m: f64,
    /// Largest start offset across the lane, metres (the normal draw is clamped).
    pub start_lateral_max_m: f64,
    /// Standard deviation of the start heading, degrees.
    pub start_heading_sd_deg: f64,
    /// Largest start heading error, degrees.
    pub start_heading_max_deg: f64,
    /// Standard deviation of the noise added to each steering command (command units,
    /// 1.0 = full lock), drawn once per driver decision.
    pub steering_sd: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            start_lateral_sd_m: 0.1,
            start_lateral_max_m: 0.3,
            start_heading_sd_deg: 1.0,
            start_heading_max_deg: 3.0,
            steering_sd: 0.01,
        }
    }
}

impl NoiseConfig {
    /// No randomness at all: every seed gives the same run.
    pub fn none() -> Self {
        Self {
            start_lateral_sd_m: 0.0,
            start_lateral_max_m: 0.0,
            start_heading_sd_deg: 0.0,
            start_heading_max_deg: 0.0,
            steering_sd: 0.0,
        }
    }
}

/// Everything that defines a simulated episode apart from the track, driver and seed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Physics steps per simulated second.
    pub physics_hz: u32,
    /// Driver decisions (camera frames) per simulated second; must divide `physics_hz`.
    pub decision_hz: u32,
    /// Speed the speed controller holds, km/h.
    pub speed_kmh: f64,
    /// An episode times out after `timeout_factor` times the time the route takes at
    /// speed, plus 10 s.
    pub timeout_factor: f64,
    /// Record a trajectory point every this many physics steps (0: only at decisions).
    pub trajectory_every: u32,
    /// The car.
    pub vehicle: VehicleConfig,
    /// Randomness.
    pub noise: NoiseConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            physics_hz: 60,
            decision_hz: 5,
            speed_kmh: 20.0,
            timeout_factor: 2.0,
            trajectory_every: 0,
            vehicle: VehicleConfig::default(),
            noise: NoiseConfig::default(),
        }
    }
}

fn bad(field: &str, reason: impl Into<String>) -> SimError {
    SimError::Config {
        field: field.to_string(),
        reason: reason.into(),
    }
}

/// Largest sim config file read, bytes.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;

impl SimConfig {
    /// Reads a TOML file of these fields (absent keys take their defaults) and validates
    /// it; every error names the file.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let file = |reason: String| SimError::File {
            path: path.to_path_buf(),
            reason,
        };
        let cfg: SimConfig =
            lanekeep_track::read_toml(path, MAX_CONFIG_BYTES, "sim config").map_err(file)?;
        cfg.validate().map_err(|e| file(e.to_string()))?;
        Ok(cfg)
    }

    /// Speed in metres per second.
    pub fn speed_mps(&self) -> f64 {
        self.speed_kmh / 3.6
    }

    /// Physics steps per driver decision.
    pub fn steps_per_decision(&self) -> u32 {
        self.physics_hz / self.decision_hz
    }

    /// Checks ranges; every error names the field.
    pub fn validate(&self) -> Result<()> {
        if self.physics_hz < 10 || self.physics_hz > 2000 {
            return Err(bad(
                "physics_hz",
                format!("{} is outside 10..=2000", self.physics_hz),
            ));
        }
        if self.decision_hz == 0 || !self.physics_hz.is_multiple_of(self.decision_hz) {
            return Err(bad(
                "decision_hz",
                format!(
                    "{} must be positive and divide physics_hz ({})",
                    self.decision_hz, self.physics_hz
                ),
            ));
        }
        // Every number has a range, so a finite but absurd value (a 1 km car, a timeout
        // of a year, a crawl at 1e-9 km/h that never ends) is refused here, not met as an
        // endless episode or an allocation that cannot be made.
        let range = |field: &str, v: f64, lo: f64, hi: f64| -> Result<()> {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(bad(field, format!("{v} is outside the limits {lo}..={hi}")))
            }
        };
        let positive = |field: &str, v: f64, hi: f64| -> Result<()> {
            if v.is_finite() && v > 0.0 && v <= hi {
                Ok(())
            } else {
                Err(bad(field, format!("{v} is outside the limits (0, {hi}]")))
            }
        };
        range("speed_kmh", self.speed_kmh, 1.0, 120.0)?;
        positive("timeout_factor", self.timeout_factor, 20.0)?;
        if self.trajectory_every > self.physics_hz * 60 {
            return Err(bad(
                "trajectory_every",
                format!(
                    "{} is above the limit of one point a minute ({})",
                    self.trajectory_every,
                    self.physics_hz * 60
                ),
            ));
        }
        let v = &self.vehicle;
        positive("vehicle.length_m", v.length_m, 20.0)?;
        positive("vehicle.width_m", v.width_m, 5.0)?;
        positive("vehicle.wheelbase_m", v.wheelbase_m, 20.0)?;
        positive("vehicle.track_width_m", v.track_width_m, 5.0)?;
        range("vehicle.mass_kg", v.mass_kg, 50.0, 50_000.0)?;
        positive("vehicle.wheel_radius_m", v.wheel_radius_m, 2.0)?;
        positive("vehicle.max_wheel_angle_deg", v.max_wheel_angle_deg, 60.0)?;
        positive(
            "vehicle.max_steer_rate_deg_s",
            v.max_steer_rate_deg_s,
            3600.0,
        )?;
        range("vehicle.steer_lag_s", v.steer_lag_s, 0.0, 2.0)?;
        if v.wheelbase_m >= v.length_m {
            return Err(bad("vehicle.wheelbase_m", "must be shorter than the body"));
        }
        if v.track_width_m > v.width_m {
            return Err(bad(
                "vehicle.track_width_m",
                "must not be wider than the body",
            ));
        }
        if v.max_wheel_angle_deg >= 60.0 {
            return Err(bad(
                "vehicle.max_wheel_angle_deg",
                "must be below 60 degrees",
            ));
        }
        let n = &self.noise;
        range("noise.start_lateral_sd_m", n.start_lateral_sd_m, 0.0, 5.0)?;
        range("noise.start_lateral_max_m", n.start_lateral_max_m, 0.0, 5.0)?;
        range(
            "noise.start_heading_sd_deg",
            n.start_heading_sd_deg,
            0.0,
            90.0,
        )?;
        range(
            "noise.start_heading_max_deg",
            n.start_heading_max_deg,
            0.0,
            90.0,
        )?;
        range("noise.steering_sd", n.steering_sd, 0.0, 2.0)?;
        Ok(())
    }

    /// Smallest turning radius of the car's centre line at full lock, metres.
    pub fn min_turn_radius_m(&self) -> f64 {
        self.vehicle.wheelbase_m / self.vehicle.max_wheel_angle_deg.to_radians().tan()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_and_rates_divide() {
        let c = SimConfig::default();
        c.validate().unwrap();
        assert_eq!(c.steps_per_decision(), 12);
        assert!((c.min_turn_radius_m() - 4.676).abs() < 0.01);
    }

    #[test]
    fn finite_but_absurd_values_are_refused_with_the_limit() {
        for (cfg, field) in [
            (
                SimConfig {
                    speed_kmh: 1e-9,
                    ..SimConfig::default()
                },
                "speed_kmh",
            ),
            (
                SimConfig {
                    timeout_factor: 1e9,
                    ..SimConfig::default()
                },
                "timeout_factor",
            ),
            (
                SimConfig {
                    vehicle: VehicleConfig {
                        length_m: 1e6,
                        ..VehicleConfig::default()
                    },
                    ..SimConfig::default()
                },
                "vehicle.length_m",
            ),
            (
                SimConfig {
                    noise: NoiseConfig {
                        start_lateral_max_m: 1e12,
                        ..NoiseConfig::default()
                    },
                    ..SimConfig::default()
                },
                "noise.start_lateral_max_m",
            ),
        ] {
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains(field) && e.contains("limits"), "{e}");
        }
    }

    #[test]
    fn bad_values_name_the_field() {
        let mut c = SimConfig {
            decision_hz: 7,
            ..SimConfig::default()
        };
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("decision_hz")
        );
        c.decision_hz = 5;
        c.vehicle.mass_kg = f64::NAN;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("vehicle.mass_kg")
        );
        c.vehicle.mass_kg = 1300.0;
        c.noise.steering_sd = -1.0;
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("noise.steering_sd")
        );
    }
}
