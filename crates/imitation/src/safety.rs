//! Who drives: the safety strategy that stands in for the thesis's human supervisor.
//!
//! While the learned policy drives, the expert takes over when
//!
//! - the car's centre is more than `max_lateral_m` from the right-lane centre (default
//!   0.9 m: with a 3.5 m lane and a 1.8 m car that is where a wheel reaches a line, and it
//!   leaves 0.85 m before the centre crosses into the oncoming lane), or
//! - the heading error exceeds `max_heading_error_deg` (default 12 degrees: at 20 km/h
//!   that drifts across half a lane in about 1.6 s), or
//! - SafeDAgger's own criterion: the policy's command differs from the expert's by more
//!   than `tau` (default 0.1 of full lock, 3 degrees of wheel angle) for `k` decisions in a
//!   row (default 3, 0.6 s at 5 Hz).
//!
//! It hands control back once the car has been within `handback_lateral_m` (0.3 m) of the
//! lane centre with a heading error under `handback_heading_deg` (3 degrees) for
//! `handback_decisions` decisions in a row (10, 2 s).
//!
//! Frames where the expert is in control, and the frame that triggered each takeover, are
//! the iteration's new data (SafeDAgger's selection of difficult states).

use lanekeep_track::Frenet;
use serde::{Deserialize, Serialize};

/// Thresholds of the rule (defaults fit a 3.5 m lane; see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Take over beyond this distance from the right-lane centre, metres.
    pub max_lateral_m: f64,
    /// Take over beyond this heading error, degrees.
    pub max_heading_error_deg: f64,
    /// SafeDAgger's steering disagreement threshold, command units.
    pub tau: f64,
    /// Consecutive disagreeing decisions that trigger a takeover.
    pub k: u32,
    /// Hand back only within this distance of the lane centre, metres.
    pub handback_lateral_m: f64,
    /// ... and under this heading error, degrees.
    pub handback_heading_deg: f64,
    /// ... for this many consecutive decisions.
    pub handback_decisions: u32,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            max_lateral_m: 0.9,
            max_heading_error_deg: 12.0,
            tau: 0.1,
            k: 3,
            handback_lateral_m: 0.3,
            handback_heading_deg: 3.0,
            handback_decisions: 10,
        }
    }
}

impl SafetyConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("safety.{name} must be positive, got {v}"))
            }
        };
        pos("max_lateral_m", self.max_lateral_m)?;
        pos("max_heading_error_deg", self.max_heading_error_deg)?;
        pos("tau", self.tau)?;
        pos("handback_lateral_m", self.handback_lateral_m)?;
        pos("handback_heading_deg", self.handback_heading_deg)?;
        if self.handback_lateral_m >= self.max_lateral_m {
            return Err("safety.handback_lateral_m must be below max_lateral_m".into());
        }
        if self.k == 0 {
            return Err("safety.k must be at least 1".into());
        }
        Ok(())
    }
}

/// Who is steering.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InControl {
    /// The learned policy.
    Policy,
    /// The expert.
    Expert,
}

/// Why the expert took over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Trigger {
    /// Too far from the lane centre.
    Lateral,
    /// Heading error too large.
    Heading,
    /// The policy disagreed with the expert for `k` decisions.
    Disagreement,
    /// The safety classifier predicted disagreement for `k` decisions (SafeDAgger's
    /// learned safety policy, instead of asking the expert).
    Classifier,
}

/// The outcome of one decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verdict {
    /// Who steers this decision.
    pub control: InControl,
    /// Set on the decision where the expert takes over.
    pub takeover: Option<Trigger>,
    /// Whether the policy's command was within `tau` of the expert's (SafeDAgger's
    /// "safe" label).
    pub safe: bool,
}

/// The rule's state across the decisions of one run.
#[derive(Debug, Clone)]
pub struct SafetyRule {
    cfg: SafetyConfig,
    control: InControl,
    disagreeing: u32,
    calm: u32,
    takeovers: u32,
}

impl SafetyRule {
    /// A rule with the policy in control.
    pub fn new(cfg: SafetyConfig) -> Self {
        Self {
            cfg,
            control: InControl::Policy,
            disagreeing: 0,
            calm: 0,
            takeovers: 0,
        }
    }

    /// Takeovers so far (the thesis's proposed intervention count).
    pub fn takeovers(&self) -> u32 {
        self.takeovers
    }

    /// Who is in control now.
    pub fn control(&self) -> InControl {
        self.control
    }

    /// Decides who steers at this decision, given where the car is and both commands.
    pub fn decide(&mut self, f: &Frenet, policy_cmd: f64, expert_cmd: f64) -> Verdict {
        self.decide_with(f, policy_cmd, expert_cmd, None)
    }

    /// [`SafetyRule::decide`] with the disagreement criterion taken from a safety
    /// classifier's prediction when `predicted_unsafe` is given (the lane and heading
    /// limits apply either way; `safe` in the verdict is still the true agreement).
    pub fn decide_with(
        &mut self,
        f: &Frenet,
        policy_cmd: f64,
        expert_cmd: f64,
        predicted_unsafe: Option<bool>,
    ) -> Verdict {
        let c = &self.cfg;
        let safe = (policy_cmd - expert_cmd).abs() <= c.tau;
        let flagged = predicted_unsafe.unwrap_or(!safe);
        let heading_deg = f.heading_error.to_degrees().abs();
        match self.control {
            InControl::Policy => {
                self.disagreeing = if flagged { self.disagreeing + 1 } else { 0 };
                let trigger = if f.lateral_offset.abs() > c.max_lateral_m {
                    Some(Trigger::Lateral)
                } else if heading_deg > c.max_heading_error_deg {
                    Some(Trigger::Heading)
                } else if self.disagreeing >= c.k {
                    Some(if predicted_unsafe.is_some() {
                        Trigger::Classifier
                    } else {
                        Trigger::Disagreement
                    })
                } else {
                    None
                };
                if trigger.is_some() {
                    self.control = InControl::Expert;
                    self.takeovers += 1;
                    self.calm = 0;
                    self.disagreeing = 0;
                }
                Verdict {
                    control: self.control,
                    takeover: trigger,
                    safe,
                }
            }
            InControl::Expert => {
                let calm = f.lateral_offset.abs() <= c.handback_lateral_m
                    && heading_deg <= c.handback_heading_deg;
                self.calm = if calm { self.calm + 1 } else { 0 };
                if self.calm >= c.handback_decisions {
                    self.control = InControl::Policy;
                    self.calm = 0;
                }
                Verdict {
                    control: InControl::Expert,
                    takeover: None,
                    safe,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(lateral: f64, heading_deg: f64) -> Frenet {
        Frenet {
            s: 10.0,
            lateral_from_centre: lateral - 1.75,
            lateral_offset: lateral,
            heading_error: heading_deg.to_radians(),
            curvature: 0.0,
        }
    }

    #[test]
    fn drifting_out_of_the_lane_hands_control_to_the_expert_and_back() {
        let mut r = SafetyRule::new(SafetyConfig::default());
        assert_eq!(r.decide(&at(0.5, 0.0), 0.0, 0.0).control, InControl::Policy);
        let v = r.decide(&at(0.95, 0.0), 0.0, 0.0);
        assert_eq!(
            (v.control, v.takeover),
            (InControl::Expert, Some(Trigger::Lateral))
        );
        // Not calm yet: stays with the expert.
        for _ in 0..20 {
            assert_eq!(r.decide(&at(0.5, 0.0), 0.0, 0.0).control, InControl::Expert);
        }
        // Calm for 10 decisions: the 10th hands back.
        for i in 0..10 {
            let v = r.decide(&at(0.1, 1.0), 0.0, 0.0);
            assert_eq!(v.control, InControl::Expert, "decision {i}");
        }
        assert_eq!(r.control(), InControl::Policy);
        assert_eq!(r.takeovers(), 1);
    }

    #[test]
    fn heading_and_persistent_disagreement_trigger_takeovers() {
        let mut r = SafetyRule::new(SafetyConfig::default());
        assert_eq!(
            r.decide(&at(0.0, 13.0), 0.0, 0.0).takeover,
            Some(Trigger::Heading)
        );
        let mut r = SafetyRule::new(SafetyConfig::default());
        // Two disagreements, one agreement: the count restarts.
        assert!(!r.decide(&at(0.0, 0.0), 0.3, 0.0).safe);
        r.decide(&at(0.0, 0.0), 0.3, 0.0);
        assert!(r.decide(&at(0.0, 0.0), 0.05, 0.0).safe);
        r.decide(&at(0.0, 0.0), 0.3, 0.0);
        r.decide(&at(0.0, 0.0), 0.3, 0.0);
        assert_eq!(r.control(), InControl::Policy);
        assert_eq!(
            r.decide(&at(0.0, 0.0), -0.2, 0.0).takeover,
            Some(Trigger::Disagreement)
        );
        assert!(
            SafetyConfig {
                k: 0,
                ..SafetyConfig::default()
            }
            .validate()
            .is_err()
        );
        SafetyConfig::default().validate().unwrap();
    }
}
