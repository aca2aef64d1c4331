//! Which expert drives the takeovers and labels the data: the configurable choice
//! between the human-like joystick driver and the bare pure-pursuit controller.

use serde::{Deserialize, Serialize};

use crate::config::SimConfig;
use crate::driver::{Driver, Observation};
use crate::error::{Result, SimError};
use crate::expert::PurePursuit;
use crate::human::{Human, HumanConfig};

/// The expert's kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExpertKind {
    /// The human-like joystick driver ([`Human`]) on the pure-pursuit controller.
    #[default]
    Human,
    /// The pure-pursuit controller alone: a noise-free function of the pose.
    PurePursuit,
}

/// The expert's settings (TOML `[expert]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExpertConfig {
    /// Which expert.
    pub kind: ExpertKind,
    /// The pure-pursuit controller's look-ahead, metres (both kinds).
    pub lookahead_m: f64,
    /// The human model (read for `kind = "human"` only).
    pub human: HumanConfig,
}

impl Default for ExpertConfig {
    fn default() -> Self {
        Self {
            kind: ExpertKind::Human,
            lookahead_m: 6.0,
            human: HumanConfig::default(),
        }
    }
}

impl ExpertConfig {
    /// The bare pure-pursuit expert (lanekeep's only expert before the human model).
    pub fn pure_pursuit() -> Self {
        Self {
            kind: ExpertKind::PurePursuit,
            ..Self::default()
        }
    }

    /// Reads a TOML file of these fields (an experiment's `[expert]` table; absent keys
    /// take their defaults) and validates it; every error names the file.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let file = |reason: String| SimError::File {
            path: path.to_path_buf(),
            reason,
        };
        let cfg: ExpertConfig =
            lanekeep_track::read_toml(path, crate::config::MAX_CONFIG_BYTES, "expert config")
                .map_err(file)?;
        cfg.validate().map_err(|e| file(e.to_string()))?;
        Ok(cfg)
    }

    /// Checks ranges; every error names the field.
    pub fn validate(&self) -> Result<()> {
        if !(self.lookahead_m.is_finite() && self.lookahead_m >= 0.5 && self.lookahead_m <= 100.0) {
            return Err(SimError::Config {
                field: "expert.lookahead_m".into(),
                reason: format!("{} is outside the limits 0.5..=100", self.lookahead_m),
            });
        }
        self.human.validate()
    }

    /// The expert of one run under `sim`, its randomness drawn from `seed` (the run's).
    pub fn build(&self, sim: &SimConfig, seed: u64) -> Expert {
        let controller = PurePursuit::new(self.lookahead_m, 0.1);
        match self.kind {
            ExpertKind::PurePursuit => Expert::PurePursuit(controller),
            ExpertKind::Human => Expert::Human(Box::new(Human::new(
                self.human,
                controller,
                1.0 / f64::from(sim.decision_hz),
                lanekeep_seed::stream(seed, lanekeep_seed::names::EXPERT_HUMAN),
            ))),
        }
    }
}

/// One run's expert, as [`ExpertConfig::build`] makes it.
#[derive(Debug, Clone)]
pub enum Expert {
    /// The bare controller.
    PurePursuit(PurePursuit),
    /// The human-like driver.
    Human(Box<Human>),
}

impl Expert {
    /// The expert's command for `obs`: the one it applies, and its label. Call it once a
    /// decision, in order (the human model advances by a decision each call).
    pub fn command(&mut self, obs: &Observation<'_>) -> f64 {
        match self {
            Expert::PurePursuit(p) => p.command(obs),
            Expert::Human(h) => h.command(obs),
        }
    }
}

impl Driver for Expert {
    fn name(&self) -> &str {
        "expert"
    }
    fn reset(&mut self) {
        match self {
            Expert::PurePursuit(p) => p.reset(),
            Expert::Human(h) => h.reset(),
        }
    }
    fn steer(&mut self, obs: &Observation<'_>) -> f64 {
        self.command(obs)
    }
}
