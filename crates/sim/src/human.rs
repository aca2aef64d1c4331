//! A human-like joystick driver on top of the pure-pursuit controller: the thesis's
//! expert was a person steering with a joystick, not a controller.
//!
//! The model is the quasi-linear human operator of manual-control research (McRuer and
//! Jex 1967, "A review of quasi-linear pilot models"): an effective time delay, a
//! neuromuscular first-order lag, and a remnant, the part of the operator's output that
//! no linear response to the task explains, modelled as band-limited (correlated) noise at
//! the output. Its parts, each a field of [`HumanConfig`]:
//!
//! - **what is wanted**: the pure-pursuit command towards a line that wanders inside the
//!   lane (a seeded Ornstein-Uhlenbeck offset from the lane centre): people hold no exact
//!   line, their standard deviation of lateral position on straight roads is about
//!   0.2-0.3 m (the SDLP of driving studies; Verster and Roth 2011 review it);
//! - **corrections that overshoot**: the part of the command beyond the road's curvature
//!   feed-forward (Salvucci and Gray's 2004 two-point split into an anticipatory and a
//!   compensatory part) is scaled by `gain`; above 1 it over-corrects, as operators do who
//!   trade phase margin for a quick response (the crossover model's gain);
//! - **a reaction delay**: what is wanted now acts `reaction_s` later (linearly
//!   interpolated between decisions, so a delay need not be a whole number of them);
//! - **the arm and the stick**: the delayed command passes a first-order low-pass of time
//!   constant `neuromuscular_s`;
//! - **the remnant**: Ornstein-Uhlenbeck noise of standard deviation `remnant_sd` and
//!   correlation time `remnant_tau_s` added to the stick's position.
//!
//! The command the model outputs is the one applied and the one recorded as the label, as
//! the thesis recorded its joystick. The model watches every decision, whoever drives (it
//! shadows the policy with the stick), so a takeover starts from where its hand already is.
//! Every random draw comes from its own stream of the run's seed: one run's human is the
//! same on every replay.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::driver::{Driver, Observation};
use crate::error::{Result, SimError};
use crate::expert::PurePursuit;

/// The human model's settings (defaults: the calibrated driver, see
/// docs/calibration.md).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HumanConfig {
    /// Time from seeing to the stick moving, seconds.
    pub reaction_s: f64,
    /// Time constant of the arm-and-stick low-pass, seconds (0: none).
    pub neuromuscular_s: f64,
    /// Scale of the correction beyond the curvature feed-forward (1: the controller's).
    pub gain: f64,
    /// Standard deviation of the stick's remnant noise, command units (1.0 = full lock).
    pub remnant_sd: f64,
    /// Correlation time of the remnant, seconds.
    pub remnant_tau_s: f64,
    /// Standard deviation of the aimed line's offset from the lane centre, metres.
    pub wander_sd_m: f64,
    /// Largest offset of the aimed line from the lane centre, metres.
    pub wander_max_m: f64,
    /// Correlation time of the aimed line's offset, seconds.
    pub wander_tau_s: f64,
}

impl Default for HumanConfig {
    fn default() -> Self {
        Self {
            reaction_s: 0.15,
            neuromuscular_s: 0.1,
            gain: 1.2,
            remnant_sd: 0.04,
            remnant_tau_s: 0.6,
            wander_sd_m: 0.15,
            wander_max_m: 0.35,
            wander_tau_s: 6.0,
        }
    }
}

impl HumanConfig {
    /// Checks ranges; every error names the field (`expert.human.<field>`).
    pub fn validate(&self) -> Result<()> {
        let check = |field: &str, v: f64, lo: f64, hi: f64| -> Result<()> {
            if v.is_finite() && v >= lo && v <= hi {
                Ok(())
            } else {
                Err(SimError::Config {
                    field: format!("expert.human.{field}"),
                    reason: format!("{v} is outside the limits {lo}..={hi}"),
                })
            }
        };
        check("reaction_s", self.reaction_s, 0.0, 2.0)?;
        check("neuromuscular_s", self.neuromuscular_s, 0.0, 2.0)?;
        check("gain", self.gain, 0.1, 5.0)?;
        check("remnant_sd", self.remnant_sd, 0.0, 0.5)?;
        check("remnant_tau_s", self.remnant_tau_s, 0.01, 60.0)?;
        check("wander_sd_m", self.wander_sd_m, 0.0, 2.0)?;
        check("wander_max_m", self.wander_max_m, 0.0, 2.0)?;
        check("wander_tau_s", self.wander_tau_s, 0.01, 600.0)?;
        Ok(())
    }
}

/// A seeded Ornstein-Uhlenbeck process sampled every `dt`: exact discretisation, started
/// from its stationary distribution.
#[derive(Debug, Clone)]
struct Ou {
    value: f64,
    keep: f64,
    kick: f64,
    rng: ChaCha8Rng,
}

impl Ou {
    fn new(sd: f64, tau_s: f64, dt: f64, mut rng: ChaCha8Rng) -> Self {
        let keep = (-dt / tau_s).exp();
        let first: f64 = StandardNormal.sample(&mut rng);
        Self {
            value: sd * first,
            keep,
            kick: sd * (1.0 - keep * keep).sqrt(),
            rng,
        }
    }

    /// The next value (the first call returns the start value).
    fn next(&mut self, first: bool) -> f64 {
        if !first {
            let z: f64 = StandardNormal.sample(&mut self.rng);
            self.value = self.keep * self.value + self.kick * z;
        }
        self.value
    }
}

/// The reaction delay and the arm-and-stick low-pass: what was wanted at each decision in,
/// the stick's position out.
#[derive(Debug, Clone)]
struct Stick {
    /// The delay in decisions (fractional).
    delay: f64,
    /// The low-pass's share of the gap closed per decision (`None`: no low-pass).
    follow: Option<f64>,
    /// What was wanted at the last decisions, newest last (as many as the delay needs).
    wanted: Vec<f64>,
    position: f64,
}

impl Stick {
    fn new(cfg: &HumanConfig, dt: f64) -> Self {
        // Rounded so that a delay of whole decisions (0.4 s at 0.2 s) is exactly that.
        let delay = (cfg.reaction_s / dt * 1e9).round() / 1e9;
        Self {
            delay,
            follow: (cfg.neuromuscular_s > 0.0).then(|| 1.0 - (-dt / cfg.neuromuscular_s).exp()),
            wanted: Vec::new(),
            position: 0.0,
        }
    }

    /// The stick's position at the decision where `wanted` is wanted.
    fn next(&mut self, wanted: f64) -> f64 {
        let first = self.wanted.is_empty();
        let whole = self.delay.floor() as usize;
        let frac = self.delay - self.delay.floor();
        self.wanted.push(wanted);
        let keep = whole + 2;
        if self.wanted.len() > keep {
            self.wanted.drain(..self.wanted.len() - keep);
        }
        // Before the run has lasted the delay, the oldest command stands in for the
        // earlier ones (the driver held that line before the run began).
        let back = |k: usize| self.wanted[self.wanted.len().saturating_sub(1 + k)];
        let delayed = (1.0 - frac) * back(whole) + frac * back(whole + 1);
        self.position = match self.follow {
            Some(follow) if !first => self.position + follow * (delayed - self.position),
            _ => delayed,
        };
        self.position
    }
}

/// The human-like joystick driver (see the module docs).
#[derive(Debug, Clone)]
pub struct Human {
    cfg: HumanConfig,
    controller: PurePursuit,
    wander: Ou,
    remnant: Ou,
    stick: Stick,
    /// The model as a run starts (for [`Driver::reset`]).
    start: (Ou, Ou, Stick),
    started: bool,
}

impl Human {
    /// A driver deciding every `decision_period_s`, its noise drawn from `rng`.
    pub fn new(
        cfg: HumanConfig,
        controller: PurePursuit,
        decision_period_s: f64,
        mut rng: ChaCha8Rng,
    ) -> Self {
        let dt = decision_period_s;
        let wander = Ou::new(cfg.wander_sd_m, cfg.wander_tau_s, dt, seeded(&mut rng));
        let remnant = Ou::new(cfg.remnant_sd, cfg.remnant_tau_s, dt, seeded(&mut rng));
        let stick = Stick::new(&cfg, dt);
        Self {
            cfg,
            controller,
            start: (wander.clone(), remnant.clone(), stick.clone()),
            wander,
            remnant,
            stick,
            started: false,
        }
    }

    /// The stick's position for `obs` (the command applied and the label). Call it once a
    /// decision, in order: it advances the model by one decision period.
    pub fn command(&mut self, obs: &Observation<'_>) -> f64 {
        let c = &self.cfg;
        let first = !self.started;
        self.started = true;
        let offset = self
            .wander
            .next(first)
            .clamp(-c.wander_max_m, c.wander_max_m);
        let aim = self.controller.aim(obs, offset);
        // The road's own curvature under the look-ahead: the anticipatory part.
        let ahead = obs
            .track
            .point_at(aim.foot_s + 0.5 * self.controller.lookahead_m);
        let feed = (obs.wheelbase_m * ahead.curvature).atan() / obs.max_wheel_angle;
        let wanted = feed + c.gain * (aim.command - feed);
        let stick = self.stick.next(wanted);
        (stick + self.remnant.next(first)).clamp(-1.0, 1.0)
    }
}

/// An independent generator for one of the model's processes, drawn from `rng`.
fn seeded(rng: &mut ChaCha8Rng) -> ChaCha8Rng {
    use rand::SeedableRng;
    ChaCha8Rng::seed_from_u64(rng.random())
}

impl Driver for Human {
    fn name(&self) -> &str {
        "expert"
    }
    /// Back to the start of a run: the same draws again.
    fn reset(&mut self) {
        self.controller.reset();
        (self.wander, self.remnant, self.stick) = self.start.clone();
        self.started = false;
    }
    fn steer(&mut self, obs: &Observation<'_>) -> f64 {
        self.command(obs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stick(reaction_s: f64, neuromuscular_s: f64) -> Stick {
        let cfg = HumanConfig {
            reaction_s,
            neuromuscular_s,
            ..HumanConfig::default()
        };
        Stick::new(&cfg, 0.2)
    }

    /// A step in what is wanted reaches the stick after the delay (interpolated between
    /// decisions), then through the low-pass.
    #[test]
    fn the_stick_follows_a_step_after_the_delay_through_the_low_pass() {
        let wanted = [0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0];
        let out = |mut s: Stick| wanted.map(|w| s.next(w));
        // No delay, no lag: the stick is what is wanted.
        assert_eq!(out(stick(0.0, 0.0)), wanted);
        // Two decisions of delay: the step arrives two decisions late.
        assert_eq!(
            out(stick(0.4, 0.0)),
            [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
        );
        // Half a decision: half the step one decision, the rest the next.
        let half = out(stick(0.1, 0.0));
        assert!((half[2] - 0.5).abs() < 1e-12 && half[3] == 1.0, "{half:?}");
        // The low-pass closes 1 - exp(-dt / T) of the gap each decision.
        let lag = out(stick(0.0, 0.2));
        let f = 1.0 - (-1.0f64).exp();
        assert!((lag[2] - f).abs() < 1e-12, "{lag:?}");
        assert!((lag[3] - (f + (1.0 - f) * f)).abs() < 1e-12, "{lag:?}");
        assert!(lag.windows(2).all(|w| w[1] >= w[0]) && lag[7] < 1.0);
    }

    /// The remnant and the wander are Ornstein-Uhlenbeck processes: the standard deviation
    /// and the correlation from one decision to the next that they are given.
    #[test]
    fn the_noise_processes_have_the_given_spread_and_correlation() {
        use rand::SeedableRng;
        let (sd, tau, dt) = (0.05, 0.6, 0.2);
        let mut ou = Ou::new(sd, tau, dt, ChaCha8Rng::seed_from_u64(3));
        let xs: Vec<f64> = (0..40_000).map(|i| ou.next(i == 0)).collect();
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let lag1 = xs
            .windows(2)
            .map(|w| (w[0] - mean) * (w[1] - mean))
            .sum::<f64>()
            / (n - 1.0)
            / var;
        assert!((var.sqrt() / sd - 1.0).abs() < 0.05, "sd {}", var.sqrt());
        let want = (-dt / tau).exp();
        assert!((lag1 - want).abs() < 0.03, "lag-1 {lag1} against {want}");
        assert!(mean.abs() < 0.01, "mean {mean}");
    }

    #[test]
    fn out_of_range_settings_name_the_field() {
        for (cfg, field) in [
            (
                HumanConfig {
                    reaction_s: -0.1,
                    ..HumanConfig::default()
                },
                "expert.human.reaction_s",
            ),
            (
                HumanConfig {
                    remnant_sd: f64::NAN,
                    ..HumanConfig::default()
                },
                "expert.human.remnant_sd",
            ),
            (
                HumanConfig {
                    wander_tau_s: 0.0,
                    ..HumanConfig::default()
                },
                "expert.human.wander_tau_s",
            ),
        ] {
            let e = cfg.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
        HumanConfig::default().validate().unwrap();
    }
}
