//! Who drives: the safety strategy that stands in for the thesis's human supervisor.
//!
//! While the learned policy drives, the expert takes over when
//!
//! - the car's centre is more than `max_lateral_m` from the right-lane centre (default
//!   0.9 m: with a 3.5 m lane and a 1.8 m car that is where a wheel reaches a line, and it
//!   leaves 0.85 m before the centre crosses into the oncoming lane), or
//! - the heading error exceeds `max_heading_error_deg` (default 12 degrees: at 20 km/h
//!   that drifts across half a lane in about 1.6 s), or
//! - the [`Criterion`] fires:
//!   - [`Criterion::Supervisor`] (the default, the thesis's human, who stepped in when
//!     "the control model is failing"): judged from what a person in the seat sees, the
//!     car's predicted time to line crossing ([`time_to_line_crossing`]: the current
//!     offset, heading error, speed and the car's own turning against the road's) is
//!     below `ttc_s` (1 s) for `ttc_decisions` decisions in a row (2: 0.4 s, a person's
//!     reaction time). A policy that steers a curve a little wide or a little tight but
//!     would stay in its lane is left alone.
//!   - [`Criterion::Disagreement`] (the original SafeDAgger's safety policy, asking the
//!     expert): the policy's command differs from the expert's by more than `tau`
//!     (default 0.1 of full lock, 3 degrees of wheel angle) for `k` decisions in a row
//!     (default 3, 0.6 s at 5 Hz).
//!   - [`Criterion::Classifier`]: SafeDAgger's learned safety classifier predicts that
//!     disagreement from the frame alone, for `k` decisions in a row.
//!
//! It hands control back once the car has been within `handback_lateral_m` (0.3 m) of the
//! lane centre with a heading error under `handback_heading_deg` (3 degrees) for
//! `handback_decisions` decisions in a row (10, 2 s).
//!
//! Frames where the expert is in control, and the frame that triggered each takeover, are
//! the iteration's new data (SafeDAgger's selection of difficult states).

use lanekeep_sim::Observation;
use lanekeep_track::Frenet;
use serde::{Deserialize, Serialize};

/// What, besides the lane and heading limits, makes the expert take over.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Criterion {
    /// A human-like supervisor: the predicted time to line crossing is short.
    #[default]
    Supervisor,
    /// SafeDAgger's: the policy disagrees with the expert by more than `tau`.
    Disagreement,
    /// SafeDAgger's learned classifier predicts that disagreement.
    Classifier,
}

/// What the supervisor sees at one decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Situation {
    /// The car relative to the route.
    pub frenet: Frenet,
    /// Forward speed, m/s.
    pub speed_mps: f64,
    /// Curvature of the car's own path from its front-wheel angle, 1/m (positive = left).
    pub path_curvature: f64,
}

impl Situation {
    /// The situation at `obs`.
    pub fn of(obs: &Observation<'_>) -> Self {
        Self {
            frenet: obs.frenet,
            speed_mps: obs.speed_mps,
            path_curvature: obs.wheel_angle.tan() / obs.wheelbase_m,
        }
    }

    /// A car on a straight path at `speed_mps` (tests, and callers without a car).
    pub fn straight(frenet: Frenet, speed_mps: f64) -> Self {
        Self {
            frenet,
            speed_mps,
            path_curvature: 0.0,
        }
    }
}

/// Seconds until the car's centre is `limit_m` from the right-lane centre on either side,
/// if it keeps its speed, heading and turning: the lateral offset is extrapolated as
/// `d + v sin(psi) t + v^2 (k_car cos(psi) - k_road) t^2 / 2`. Zero when it is there
/// already; infinite when it never gets there.
pub fn time_to_line_crossing(s: &Situation, limit_m: f64) -> f64 {
    let f = &s.frenet;
    let d = f.lateral_offset;
    if d.abs() >= limit_m {
        return 0.0;
    }
    let v = s.speed_mps;
    let a = 0.5 * v * v * (s.path_curvature * f.heading_error.cos() - f.curvature);
    let b = v * f.heading_error.sin();
    // The first positive root of a t^2 + b t + (d - edge) = 0 for either edge.
    let first = |c: f64| -> f64 {
        if a.abs() < 1e-12 {
            return if b.abs() > 1e-12 && -c / b > 0.0 {
                -c / b
            } else {
                f64::INFINITY
            };
        }
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return f64::INFINITY;
        }
        let q = disc.sqrt();
        [(-b - q) / (2.0 * a), (-b + q) / (2.0 * a)]
            .into_iter()
            .filter(|t| *t > 0.0)
            .fold(f64::INFINITY, f64::min)
    };
    first(d - limit_m).min(first(d + limit_m))
}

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
    /// The supervisor takes over when the time to line crossing is below this, seconds.
    pub ttc_s: f64,
    /// ... for this many consecutive decisions.
    pub ttc_decisions: u32,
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
            ttc_s: 1.0,
            ttc_decisions: 2,
            handback_lateral_m: 0.3,
            handback_heading_deg: 3.0,
            handback_decisions: 10,
        }
    }
}

impl SafetyConfig {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), crate::experiment::validate::ConfigIssue> {
        use crate::experiment::validate::issue;
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(issue(
                    &format!("safety.{name}"),
                    format!("must be positive, got {v}"),
                ))
            }
        };
        pos("max_lateral_m", self.max_lateral_m)?;
        pos("max_heading_error_deg", self.max_heading_error_deg)?;
        pos("tau", self.tau)?;
        pos("ttc_s", self.ttc_s)?;
        pos("handback_lateral_m", self.handback_lateral_m)?;
        pos("handback_heading_deg", self.handback_heading_deg)?;
        if self.handback_lateral_m >= self.max_lateral_m {
            return Err(issue(
                "safety.handback_lateral_m",
                "must be below max_lateral_m",
            ));
        }
        if self.k == 0 || self.ttc_decisions == 0 {
            return Err(issue(
                "safety.k, safety.ttc_decisions",
                "must be at least 1",
            ));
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
    /// The supervisor saw the car about to cross a lane line.
    TimeToCrossing,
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
    criterion: Criterion,
    control: InControl,
    disagreeing: u32,
    calm: u32,
    takeovers: u32,
}

impl SafetyRule {
    /// A rule with the policy in control. With [`Criterion::Classifier`] the prediction
    /// is passed to [`SafetyRule::decide_with`] at every decision.
    pub fn new(cfg: SafetyConfig, criterion: Criterion) -> Self {
        Self {
            cfg,
            criterion,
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

    /// Decides who steers at this decision, given the situation and both commands.
    pub fn decide(&mut self, s: &Situation, policy_cmd: f64, expert_cmd: f64) -> Verdict {
        self.decide_with(s, policy_cmd, expert_cmd, None)
    }

    /// [`SafetyRule::decide`] with the safety classifier's prediction (used by
    /// [`Criterion::Classifier`] only; `safe` in the verdict is always the true agreement
    /// within `tau`).
    pub fn decide_with(
        &mut self,
        s: &Situation,
        policy_cmd: f64,
        expert_cmd: f64,
        predicted_unsafe: Option<bool>,
    ) -> Verdict {
        let c = &self.cfg;
        let f = &s.frenet;
        let safe = (policy_cmd - expert_cmd).abs() <= c.tau;
        let (flagged, needed, why) = match self.criterion {
            Criterion::Supervisor => (
                time_to_line_crossing(s, c.max_lateral_m) < c.ttc_s,
                c.ttc_decisions,
                Trigger::TimeToCrossing,
            ),
            Criterion::Disagreement => (!safe, c.k, Trigger::Disagreement),
            Criterion::Classifier => (predicted_unsafe.unwrap_or(!safe), c.k, Trigger::Classifier),
        };
        let heading_deg = f.heading_error.to_degrees().abs();
        match self.control {
            InControl::Policy => {
                self.disagreeing = if flagged { self.disagreeing + 1 } else { 0 };
                let trigger = if f.lateral_offset.abs() > c.max_lateral_m {
                    Some(Trigger::Lateral)
                } else if heading_deg > c.max_heading_error_deg {
                    Some(Trigger::Heading)
                } else if self.disagreeing >= needed {
                    Some(why)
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

    const V: f64 = 20.0 / 3.6;

    fn frenet(lateral: f64, heading_deg: f64, road_curvature: f64) -> Frenet {
        Frenet {
            s: 10.0,
            lateral_from_centre: lateral - 1.75,
            lateral_offset: lateral,
            heading_error: heading_deg.to_radians(),
            curvature: road_curvature,
        }
    }

    fn at(lateral: f64, heading_deg: f64) -> Situation {
        Situation::straight(frenet(lateral, heading_deg, 0.0), V)
    }

    fn rule() -> SafetyRule {
        SafetyRule::new(SafetyConfig::default(), Criterion::Disagreement)
    }

    #[test]
    fn drifting_out_of_the_lane_hands_control_to_the_expert_and_back() {
        let mut r = rule();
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
        let mut r = rule();
        assert_eq!(
            r.decide(&at(0.0, 13.0), 0.0, 0.0).takeover,
            Some(Trigger::Heading)
        );
        let mut r = rule();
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

    #[test]
    fn time_to_line_crossing_matches_the_kinematics() {
        // Straight road, 10 degrees off: 0.9 m at v sin(10 deg) per second.
        let ttc = time_to_line_crossing(&at(0.0, 10.0), 0.9);
        let want = 0.9 / (V * 10f64.to_radians().sin());
        assert!((ttc - want).abs() < 1e-9, "{ttc} vs {want}");
        // Pointing right: the edge line side, the same time.
        assert!((time_to_line_crossing(&at(0.0, -10.0), 0.9) - want).abs() < 1e-9);
        // Parallel on a straight: never; beyond the line: now.
        assert_eq!(time_to_line_crossing(&at(0.3, 0.0), 0.9), f64::INFINITY);
        assert_eq!(time_to_line_crossing(&at(0.95, 0.0), 0.9), 0.0);
        // Holding straight into a 22 m right turn drifts left: d = v^2 / (2 R) t^2.
        let s = Situation::straight(frenet(0.0, 0.0, -1.0 / 22.0), V);
        let want = (0.9 * 2.0 * 22.0 / (V * V)).sqrt();
        assert!((time_to_line_crossing(&s, 0.9) - want).abs() < 1e-9);
        // Turning with the road: never.
        let s = Situation {
            path_curvature: -1.0 / 22.0,
            ..s
        };
        assert_eq!(time_to_line_crossing(&s, 0.9), f64::INFINITY);
    }

    #[test]
    fn the_supervisor_leaves_a_disagreeing_policy_alone_until_it_is_failing() {
        let cfg = SafetyConfig::default();
        // Centred and parallel, steering 0.3 off the expert's command: SafeDAgger's rule
        // takes over after k decisions, the supervisor does not.
        let mut sd = SafetyRule::new(cfg, Criterion::Disagreement);
        let mut sup = SafetyRule::new(cfg, Criterion::Supervisor);
        for _ in 0..cfg.k {
            sd.decide(&at(0.1, 0.5), 0.3, 0.0);
            assert_eq!(
                sup.decide(&at(0.1, 0.5), 0.3, 0.0).control,
                InControl::Policy
            );
        }
        assert_eq!((sd.control(), sd.takeovers()), (InControl::Expert, 1));
        // Heading for the centre line, 0.8 s from it: the supervisor waits one decision
        // (its reaction time), then takes over, well before the lane limit.
        let failing = at(0.2, 9.5);
        assert!(time_to_line_crossing(&failing, cfg.max_lateral_m) < cfg.ttc_s);
        assert_eq!(sup.decide(&failing, 0.0, -0.2).control, InControl::Policy);
        let v = sup.decide(&failing, 0.0, -0.2);
        assert_eq!(
            (v.control, v.takeover),
            (InControl::Expert, Some(Trigger::TimeToCrossing))
        );
        // One decision of it then a recovery restarts the count.
        let mut sup = SafetyRule::new(cfg, Criterion::Supervisor);
        sup.decide(&failing, 0.0, -0.2);
        sup.decide(&at(0.1, 0.0), 0.0, 0.0);
        sup.decide(&failing, 0.0, -0.2);
        assert_eq!(sup.control(), InControl::Policy);
        assert!(SafetyConfig { ttc_s: 0.0, ..cfg }.validate().is_err());
    }
}
