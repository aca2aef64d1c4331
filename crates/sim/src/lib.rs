//! The lanekeep vehicle simulator.
//!
//! A rapier3d world with flat ground and one mid-size car (4.5 m x 1.8 m, 2.7 m wheelbase)
//! on rapier's ray-cast vehicle controller, held at 20 km/h by a speed controller, steered
//! by a command in [-1, 1] that maps to a front-wheel angle (30 degrees at full lock) with
//! a rate limit. Physics runs at 60 Hz and the driver decides at 5 Hz (both configurable,
//! [`SimConfig`]).
//!
//! An episode ([`Simulation`], or [`run_episode`] for the whole loop) starts in the right
//! lane at the route start with a seeded perturbation, adds seeded actuator noise, and ends
//! when the car's centre reaches the target ([`EndReason::Finished`]), passes a road edge
//! ([`EndReason::OffRoad`]), crosses the centre line ([`EndReason::OppositeLane`]) or runs
//! out of time. The same seed reproduces a run bit for bit; every random stream is derived
//! from it by name ([`lanekeep_seed`]).
//!
//! Drivers implement [`Driver`]; the scripted expert is [`PurePursuit`], and the
//! thesis's human at a joystick is [`Human`] on top of it (chosen by [`ExpertConfig`]).
//!
//! ```
//! use std::path::Path;
//! use lanekeep_seed as seed;
//! use lanekeep_sim::{PurePursuit, SimConfig, run_episode};
//! use lanekeep_track::{Limits, Track};
//!
//! let text = "[[element]]\ntype = \"straight\"\nlength_m = 60.0\n";
//! let track = Track::from_toml_str(text, Path::new("straight.toml"), &Limits::default()).unwrap();
//! let run = run_episode(&track, &SimConfig::default(), &mut PurePursuit::default(),
//!                       seed::run_seed(seed::THESIS_SEED, "straight", 1)).unwrap();
//! assert!(run.finished);
//! assert!(run.max_abs_lateral_m < 0.5);
//! ```

pub mod config;
pub mod driver;
pub mod episode;
pub mod error;
pub mod expert;
pub mod expert_config;
pub mod human;
pub mod trajectory;
pub mod vehicle;

pub use config::{NoiseConfig, SimConfig, VehicleConfig};
pub use driver::{CameraFrame, Constant, Driver, Mixture, Observation};
pub use episode::{EndReason, RunRecord, Simulation, TrajectoryPoint, run_episode};
pub use error::{Result, SimError};
pub use expert::{Aim, PurePursuit};
pub use expert_config::{Expert, ExpertConfig, ExpertKind};
pub use human::{Human, HumanConfig};
pub use trajectory::{TRAJECTORY_HEADER, parse_trajectory_csv, trajectory_csv};
pub use vehicle::{BodyPose, CarWorld, Pose2};
