//! The learned policy at the wheel with the expert watching: the closed loop of
//! SafeDAgger's collection and of the evaluation's intervention count.

use lanekeep_policy::PilotNet;
use lanekeep_render::{Image, Renderer};
use lanekeep_sim::{Driver, Expert, ExpertConfig, Observation, RunRecord, SimConfig, Simulation};
use lanekeep_track::Track;

use crate::budget::Budget;
use crate::buffered::BufferedRun;
use crate::camera_loop::{continue_with_camera, drive_with_camera_from, replay};
use crate::classifier::SafetyClassifier;
use crate::error::Result;
use crate::safety::{Criterion, InControl, SafetyConfig, SafetyRule, Situation, Verdict};

/// A [`Driver`] that steers with a PilotNet from the camera frame.
pub struct PolicyDriver<'a> {
    net: &'a PilotNet,
}

impl<'a> PolicyDriver<'a> {
    /// Drives with `net`.
    pub fn new(net: &'a PilotNet) -> Self {
        Self { net }
    }
}

impl Driver for PolicyDriver<'_> {
    fn name(&self) -> &str {
        "policy"
    }

    /// The network's output for the frame; NaN when there is no frame or inference
    /// fails, which the camera loop turns into an error (never into steering straight).
    fn steer(&mut self, obs: &Observation<'_>) -> f64 {
        let Some(frame) = obs.camera else {
            tracing::error!("policy driver without a camera frame");
            return f64::NAN;
        };
        match self.net.predict(frame.rgb) {
            Ok(v) => f64::from(v[0]),
            Err(e) => {
                tracing::error!(error = %e, "policy inference failed");
                f64::NAN
            }
        }
    }
}

/// One supervised decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Supervised {
    /// The policy's command.
    pub policy_cmd: f64,
    /// The expert's command (the label).
    pub expert_cmd: f64,
    /// What the safety rule decided.
    pub verdict: Verdict,
}

/// A supervised run's record and its takeover count.
#[derive(Debug, Clone)]
pub struct SupervisedRun {
    /// The episode.
    pub record: RunRecord,
    /// Expert takeovers (interventions) during it.
    pub takeovers: u32,
    /// Decisions with the expert in control.
    pub expert_decisions: u64,
}

/// Drives `policy` on `track` from the route start with `watch`'s expert taking over by
/// its limits and criterion, calling `on_decision(obs, input, supervised)` at every
/// decision (return `false` to stop).
pub fn drive_supervised(
    track: &Track,
    cfg: &SimConfig,
    seed: u64,
    renderer: &mut Renderer,
    policy: &mut dyn Driver,
    watch: Watch<'_>,
    on_decision: impl FnMut(&Observation<'_>, &Image, &Supervised) -> Result<bool>,
) -> Result<SupervisedRun> {
    drive_supervised_from(track, cfg, seed, 0.0, renderer, policy, watch, on_decision)
}

/// [`drive_supervised`] starting at arc length `start_s`, watched by `watch` (with
/// [`Criterion::Classifier`], SafeDAgger's learned safety classifier must be given).
#[expect(
    clippy::too_many_arguments,
    reason = "the closed loop's parts, each distinct"
)]
pub fn drive_supervised_from(
    track: &Track,
    cfg: &SimConfig,
    seed: u64,
    start_s: f64,
    renderer: &mut Renderer,
    policy: &mut dyn Driver,
    watch: Watch<'_>,
    on_decision: impl FnMut(&Observation<'_>, &Image, &Supervised) -> Result<bool>,
) -> Result<SupervisedRun> {
    // The rule first: its error (no classifier) comes before the episode's.
    let rule = watch.rule()?;
    let at = Resumed {
        sim: Simulation::new_at(track, cfg, seed, start_s)?,
        rule,
        expert: watch.expert.build(cfg, seed),
    };
    supervise(at, renderer, policy, watch, on_decision)
}

/// A supervised run's state at a decision: the episode, the rule and the expert.
struct Resumed<'t> {
    sim: Simulation<'t>,
    rule: SafetyRule,
    expert: Expert,
}

/// The supervised loop of [`drive_supervised_from`] from `at` on.
fn supervise(
    at: Resumed<'_>,
    renderer: &mut Renderer,
    policy: &mut dyn Driver,
    watch: Watch<'_>,
    mut on_decision: impl FnMut(&Observation<'_>, &Image, &Supervised) -> Result<bool>,
) -> Result<SupervisedRun> {
    let Resumed {
        sim,
        mut rule,
        mut expert,
    } = at;
    policy.reset();
    let mut expert_decisions = 0;
    let record = continue_with_camera(sim, renderer, |obs, input| {
        let policy_cmd = policy.steer(obs);
        if !policy_cmd.is_finite() {
            // Even while the expert steers: the model is broken, not merely wrong.
            return Err(crate::error::ImitationError::Failed {
                what: format!(
                    "{} at decision {} (s = {:.1} m)",
                    obs.track.source().display(),
                    obs.decision,
                    obs.frenet.s
                ),
                reason: format!("the policy's steering command is {policy_cmd}"),
            });
        }
        let expert_cmd = expert.command(obs);
        let verdict = watch.decide(&mut rule, obs, input, policy_cmd, expert_cmd)?;
        let s = Supervised {
            policy_cmd,
            expert_cmd,
            verdict,
        };
        if !on_decision(obs, input, &s)? {
            return Ok(None);
        }
        Ok(Some(match verdict.control {
            InControl::Expert => {
                expert_decisions += 1;
                expert_cmd
            }
            InControl::Policy => policy_cmd,
        }))
    })?;
    Ok(SupervisedRun {
        record,
        takeovers: rule.takeovers(),
        expert_decisions,
    })
}

/// Where a watched run's rule would first have taken over ([`drive_watched`]): what the
/// supervised run of the same seed needs to start there ([`resume_supervised`]) instead
/// of driving again the decisions before it, which it shares with the watched run.
#[derive(Debug, Clone)]
pub struct FirstTakeover {
    seed: u64,
    /// The policy's commands at the decisions before it, as applied.
    commands: Vec<f64>,
    /// The rule and the expert just before its decision.
    rule: SafetyRule,
    expert: Expert,
}

impl FirstTakeover {
    /// The decision at which the rule takes over (0: the first).
    pub fn decision(&self) -> u64 {
        self.commands.len() as u64
    }
}

/// `policy` alone at the wheel on `track`, with the expert and `watch` looking on but
/// never taking over: the unsupervised run, and where the supervised run of the same
/// seed ([`drive_supervised`]) would first have had a takeover (`None`: never). Up to a
/// first takeover both apply the policy's command from the same states and give the
/// expert and the rule the same inputs in the same order (one verdict function serves
/// both), so where there is none the supervised run is this one, bit for bit, with no
/// takeovers, and where there is one it can start there ([`resume_supervised`]). After
/// it the two part, and only the first is watched.
pub fn drive_watched(
    track: &Track,
    cfg: &SimConfig,
    seed: u64,
    renderer: &mut Renderer,
    policy: &mut dyn Driver,
    watch: Watch<'_>,
) -> Result<(RunRecord, Option<FirstTakeover>)> {
    let mut rule = watch.rule()?;
    let mut expert = watch.expert.build(cfg, seed);
    policy.reset();
    let mut commands = Vec::new();
    let mut first = None;
    let record = drive_with_camera_from(track, cfg, seed, 0.0, renderer, |obs, input| {
        let policy_cmd = policy.steer(obs);
        if first.is_none() && policy_cmd.is_finite() {
            let before = (rule.clone(), expert.clone());
            let expert_cmd = expert.command(obs);
            let verdict = watch.decide(&mut rule, obs, input, policy_cmd, expert_cmd)?;
            if verdict.control == InControl::Expert {
                first = Some(FirstTakeover {
                    seed,
                    commands: std::mem::take(&mut commands),
                    rule: before.0,
                    expert: before.1,
                });
            } else {
                commands.push(policy_cmd);
            }
        }
        // A non-finite command fails the run in the camera loop, as it fails the
        // supervised run.
        Ok(Some(policy_cmd))
    })?;
    Ok((record, first))
}

/// The supervised run of [`drive_watched`]'s run on `track` with `cfg`, watched by the
/// same `watch`, from its first takeover `from` on: the decisions before it are replayed
/// by the physics alone ([`replay`]), with no camera, network, expert or rule, and the
/// expert and the rule resume as they were there. The result, and `on_decision`'s calls
/// from that decision on, are [`drive_supervised_from`]'s from the route start, bit for
/// bit, for a `policy` whose command depends on the frame alone (a [`PolicyDriver`]'s):
/// it is asked only from the takeover on.
pub fn resume_supervised(
    track: &Track,
    cfg: &SimConfig,
    renderer: &mut Renderer,
    policy: &mut dyn Driver,
    watch: Watch<'_>,
    from: &FirstTakeover,
    on_decision: impl FnMut(&Observation<'_>, &Image, &Supervised) -> Result<bool>,
) -> Result<SupervisedRun> {
    let at = Resumed {
        sim: replay(track, cfg, from.seed, &from.commands)?,
        rule: from.rule.clone(),
        expert: from.expert.clone(),
    };
    supervise(at, renderer, policy, watch, on_decision)
}

/// What to collect in one supervised run.
#[derive(Debug, Clone)]
pub struct CollectPlan {
    /// Track name for provenance (the file stem).
    pub track_name: String,
    /// Iteration number for provenance.
    pub iteration: u32,
    /// Run number for provenance.
    pub run: u32,
    /// Stop once this run has kept as many samples as this leaves open.
    pub budget: Budget,
    /// Start at this arc length (0: the route start).
    pub start_s: f64,
    /// End the run once the car passes this arc length (`None`: drive to the end).
    pub stop_s: Option<f64>,
}

/// Who decides that the policy is about to go wrong: the limits of `safety` and the
/// `criterion` (with its classifier, for [`Criterion::Classifier`]).
#[derive(Clone, Copy)]
pub struct Watch<'a> {
    /// Limits and thresholds.
    pub safety: &'a SafetyConfig,
    /// What else makes the expert take over.
    pub criterion: Criterion,
    /// SafeDAgger's learned safety classifier, for [`Criterion::Classifier`].
    pub classifier: Option<&'a SafetyClassifier>,
    /// Who watches and takes over: each run's expert is built from it and the run's seed.
    pub expert: ExpertConfig,
}

impl Watch<'_> {
    /// A fresh rule for one run; an error where the classifier criterion has no
    /// classifier.
    fn rule(&self) -> Result<SafetyRule> {
        if self.criterion == Criterion::Classifier && self.classifier.is_none() {
            return Err(crate::error::ImitationError::setting(
                "collection.safety",
                "the classifier criterion needs a safety classifier",
            ));
        }
        Ok(SafetyRule::new(*self.safety, self.criterion))
    }

    /// The rule's verdict at one decision (the classifier, where it is the criterion,
    /// reading the model input).
    fn decide(
        &self,
        rule: &mut SafetyRule,
        obs: &Observation<'_>,
        input: &Image,
        policy_cmd: f64,
        expert_cmd: f64,
    ) -> Result<Verdict> {
        let predicted = match self.criterion {
            Criterion::Classifier => self
                .classifier
                .map(|c| c.predicts_unsafe(&input.rgb))
                .transpose()?,
            _ => None,
        };
        Ok(rule.decide_with(&Situation::of(obs), policy_cmd, expert_cmd, predicted))
    }
}

impl CollectPlan {
    /// Called first at every decision of a collection run: whether the run stops here,
    /// what its budget leaves open now kept, or past `stop_s`. It is the only place the
    /// budget acts, which is what lets a run driven with more budget be cut to less
    /// ([`BufferedRun::cut_to`]).
    pub fn stops_at(&self, obs: &Observation<'_>, kept: &mut BufferedRun) -> bool {
        kept.decision(obs.time_s);
        kept.len() >= self.budget.now() || self.stop_s.is_some_and(|stop| obs.frenet.s > stop)
    }

    /// The provenance of a sample kept at `obs`, labelled with the expert's command.
    pub fn sample(
        &self,
        obs: &Observation<'_>,
        s: &Supervised,
        driver: crate::dataset::Controller,
        seed: u64,
    ) -> crate::dataset::SampleMeta {
        let f = &obs.frenet;
        crate::dataset::SampleMeta {
            steering: s.expert_cmd,
            iteration: self.iteration,
            track: self.track_name.clone(),
            run: self.run,
            decision: obs.decision,
            s_m: f.s,
            lateral_m: f.lateral_offset,
            heading_error_rad: f.heading_error,
            driver,
            safe: s.verdict.safe,
            seed,
        }
    }
}

/// SafeDAgger's collection: drives `policy` under the safety rule and keeps the frames
/// where the expert is in control (each takeover's trigger frame included: the expert's
/// command is applied there), labelled with the expert's command, until it has kept
/// the samples `plan.budget` leaves open. Returns the run and its samples, held in memory
/// for the caller to write ([`BufferedRun::write`]); the [`BufferedRun`] can also give the
/// run a smaller budget would have (a run driven ahead of its turn, with the budget still
/// open then).
pub fn collect_supervised(
    track: &Track,
    cfg: &SimConfig,
    seed: u64,
    renderer: &mut Renderer,
    policy: &mut dyn Driver,
    watch: Watch<'_>,
    plan: &CollectPlan,
) -> Result<(SupervisedRun, BufferedRun)> {
    use crate::dataset::Controller;
    let mut kept = BufferedRun::default();
    let run = drive_supervised_from(
        track,
        cfg,
        seed,
        plan.start_s,
        renderer,
        policy,
        watch,
        |obs, input, s| {
            if plan.stops_at(obs, &mut kept) {
                return Ok(false);
            }
            if s.verdict.control == InControl::Expert {
                // The expert's command is applied from the trigger frame on: it is the
                // expert's frame.
                kept.push(&input.rgb, plan.sample(obs, s, Controller::Expert, seed));
            }
            Ok(true)
        },
    )?;
    kept.end(run.record.duration_s);
    Ok((run, kept))
}
