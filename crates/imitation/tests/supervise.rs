//! The policy at the wheel with the expert taking over (needs a graphics adapter).

use std::path::Path;

use candle_core::Device;
use lanekeep_imitation::{
    Criterion, InControl, PolicyDriver, SafetyConfig, Supervised, Watch, drive_supervised,
    drive_watched, resume_supervised,
};
use lanekeep_policy::{Architecture, PilotNet};
use lanekeep_render::{Backend, CameraConfig, Image, Renderer, SceneConfig};
use lanekeep_sim::{Constant, Driver, EndReason, ExpertConfig, Observation, SimConfig};
use lanekeep_track::Track;

fn fixture(name: &str) -> Track {
    Track::load(
        Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../tests/fixtures/{name}.toml")),
    )
    .unwrap()
}

/// The watch of `criterion` under `safety`, with the default (human-like) expert.
fn watching(safety: &SafetyConfig, criterion: Criterion) -> Watch<'_> {
    Watch {
        safety,
        criterion,
        classifier: None,
        expert: ExpertConfig::default(),
    }
}

fn renderer(t: &Track) -> Renderer {
    Renderer::new(
        t,
        &CameraConfig::default(),
        &SceneConfig::default(),
        Backend::Auto,
    )
    .unwrap()
}

#[test]
fn the_expert_rescues_a_bad_policy_and_the_takeovers_are_counted() {
    let t = fixture("short_curves");
    let mut r = renderer(&t);
    let cfg = SimConfig::default();
    // Alone, a policy that always steers left ends in the oncoming lane...
    let alone = lanekeep_sim::run_episode(&t, &cfg, &mut Constant(0.15), 3).unwrap();
    assert_eq!(alone.end, EndReason::OppositeLane);
    // ...supervised, the expert takes over again and again and the run finishes.
    let mut expert_frames = 0u64;
    let mut triggers = 0u32;
    let mut max_lat: f64 = 0.0;
    let run = drive_supervised(
        &t,
        &cfg,
        3,
        &mut r,
        &mut Constant(0.15),
        watching(&SafetyConfig::default(), Criterion::Supervisor),
        |obs, input, s| {
            assert_eq!(input.rgb.len(), 200 * 66 * 3);
            expert_frames += u64::from(s.verdict.control == InControl::Expert);
            triggers += u32::from(s.verdict.takeover.is_some());
            max_lat = max_lat.max(obs.frenet.lateral_offset.abs());
            Ok(true)
        },
    )
    .unwrap();
    assert!(run.record.finished, "{:?}", run.record.end);
    assert!(run.takeovers >= 2, "takeovers {}", run.takeovers);
    assert_eq!(run.takeovers, triggers);
    assert_eq!(run.expert_decisions, expert_frames);
    assert!(
        max_lat < 1.75 - 0.2,
        "came within {max_lat} m of the centre line"
    );
}

#[test]
fn a_pilotnet_drives_from_camera_frames() {
    let t = fixture("short_straight");
    let mut r = renderer(&t);
    let net = PilotNet::new(Architecture::default(), 1, &Device::Cpu).unwrap();
    let mut seen = Vec::new();
    let run = drive_supervised(
        &t,
        &SimConfig::default(),
        9,
        &mut r,
        &mut PolicyDriver::new(&net),
        watching(&SafetyConfig::default(), Criterion::Supervisor),
        |_, input, s| {
            // The command comes from this very frame.
            let p = f64::from(net.predict(&input.rgb).unwrap()[0]);
            assert_eq!(p, s.policy_cmd);
            seen.push(s.policy_cmd);
            Ok(seen.len() < 40)
        },
    )
    .unwrap();
    assert_eq!(seen.len(), 40);
    assert!(run.record.duration_s > 7.0);
    // Different frames give different commands: the network looks at the camera.
    assert!(seen.iter().any(|v| (v - seen[0]).abs() > 1e-7));
}

#[test]
fn collection_keeps_expert_frames_and_takeover_triggers_as_the_experts() {
    use lanekeep_imitation::{
        Budget, CollectPlan, Controller, Dataset, DatasetWriter, FrameShape, collect_supervised,
    };
    let safety = SafetyConfig::default();
    let watch = watching(&safety, Criterion::Supervisor);
    let t = fixture("short_curves");
    let mut r = renderer(&t);
    let dir = std::env::temp_dir().join(format!("lanekeep-collect-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut w = DatasetWriter::create(
        &dir,
        FrameShape {
            width: 200,
            height: 66,
            channels: 3,
        },
    )
    .unwrap();
    let plan = CollectPlan {
        track_name: "short_curves".into(),
        iteration: 2,
        run: 1,
        budget: Budget::fixed(1000),
        start_s: 0.0,
        stop_s: None,
    };
    let cfg = SimConfig::default();
    let (run, kept) =
        collect_supervised(&t, &cfg, 3, &mut r, &mut Constant(0.15), watch, &plan).unwrap();
    kept.write(&mut w).unwrap();
    let added = kept.len();
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.len() as u64, added);
    assert_eq!(
        run.expert_decisions, added,
        "every expert-controlled decision is kept"
    );
    // The expert's command is applied from each takeover's trigger frame on: every kept
    // frame is the expert's.
    assert!(run.takeovers >= 2, "takeovers {}", run.takeovers);
    assert!(
        ds.samples().iter().all(|s| s.driver == Controller::Expert),
        "a kept frame is labelled as the policy's"
    );
    for s in ds.samples() {
        assert_eq!(
            (s.track.as_str(), s.iteration, s.run),
            ("short_curves", 2, 1)
        );
        // Labels are the expert's corrections, not the policy's constant command.
        assert!((s.steering - 0.15).abs() > 1e-9);
    }
    // With a budget the run stops early.
    let dir2 = dir.join("small");
    let mut w2 = DatasetWriter::create(
        &dir2,
        FrameShape {
            width: 200,
            height: 66,
            channels: 3,
        },
    )
    .unwrap();
    let small = CollectPlan {
        budget: Budget::fixed(5),
        ..plan
    };
    let (_, kept) =
        collect_supervised(&t, &cfg, 3, &mut r, &mut Constant(0.15), watch, &small).unwrap();
    kept.write(&mut w2).unwrap();
    assert_eq!(kept.len(), 5);
    assert_eq!(Dataset::open(&dir2).unwrap().len(), 5);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_safety_classifier_replaces_the_disagreement_criterion() {
    use lanekeep_imitation::{SafetyClassifier, Trigger, drive_supervised_from, supervise::Watch};
    let t = fixture("short_straight");
    let mut r = renderer(&t);
    let cfg = SimConfig::default();
    let safety = SafetyConfig::default();
    let mut count = |classifier: Option<&SafetyClassifier>| {
        let mut triggers = Vec::new();
        // The expert as the "policy", built as the watch builds its own: it never
        // disagrees with itself.
        let expert = ExpertConfig::default();
        let run = drive_supervised_from(
            &t,
            &cfg,
            5,
            0.0,
            &mut r,
            &mut expert.build(&cfg, 5),
            Watch {
                safety: &safety,
                criterion: if classifier.is_some() {
                    Criterion::Classifier
                } else {
                    Criterion::Disagreement
                },
                classifier,
                expert,
            },
            |_, _, s| {
                triggers.extend(s.verdict.takeover);
                Ok(true)
            },
        )
        .unwrap();
        (run.takeovers, triggers)
    };
    // The rule alone never takes over from a perfect driver...
    assert_eq!(count(None), (0, vec![]));
    // ... nor does a classifier that always says "safe" ...
    let never = SafetyClassifier::constant(false).unwrap();
    assert_eq!(count(Some(&never)), (0, vec![]));
    // ... while one that always says "unsafe" takes over after k decisions, again after
    // each handback.
    let always = SafetyClassifier::constant(true).unwrap();
    let (n, triggers) = count(Some(&always));
    assert!(n >= 2, "{n} takeovers");
    assert!(
        triggers.iter().all(|t| *t == Trigger::Classifier),
        "{triggers:?}"
    );
}

#[test]
fn a_model_that_outputs_nan_fails_the_run_instead_of_steering_straight() {
    let t = fixture("short_straight");
    let mut r = renderer(&t);
    let net = PilotNet::new(Architecture::default(), 1, &Device::Cpu).unwrap();
    for (name, var) in net.params() {
        let nan =
            candle_core::Tensor::full(f32::NAN, var.as_tensor().shape(), &Device::Cpu).unwrap();
        var.set(&nan).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    let err = drive_supervised(
        &t,
        &SimConfig::default(),
        9,
        &mut r,
        &mut PolicyDriver::new(&net),
        watching(&SafetyConfig::default(), Criterion::Supervisor),
        |_, _, _| Ok(true),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("short_straight.toml") && err.contains("NaN"),
        "{err}"
    );
    // Alone at the wheel (the evaluation's drive), the same.
    let err = lanekeep_imitation::experiment::workers::drive_policy(
        &t,
        &SimConfig::default(),
        9,
        &mut r,
        &net,
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("decision 0") && err.contains("NaN"), "{err}");
}

/// Calls `case` for each criterion the evaluation watches with (under the default limits),
/// each expert (the human-like one, whose state a resumed run must carry, and pure pursuit)
/// and each curved fixture, with the track and its renderer.
fn each_watch_and_track(mut case: impl FnMut(&str, Criterion, Watch<'_>, &Track, &mut Renderer)) {
    let safety = SafetyConfig::default();
    for criterion in [Criterion::Supervisor, Criterion::Disagreement] {
        for expert in [ExpertConfig::default(), ExpertConfig::pure_pursuit()] {
            let watch = Watch {
                expert,
                ..watching(&safety, criterion)
            };
            for name in ["short_curves", "short_sharp"] {
                let t = fixture(name);
                let mut r = renderer(&t);
                let case_name = format!("{name} {:?}", expert.kind);
                case(&case_name, criterion, watch, &t, &mut r);
            }
        }
    }
}

/// The evaluation skips a supervised run where the watched unsupervised run says the rule
/// never acted: that run must then be the supervised run, bit for bit, with no takeovers.
/// And where the rule acts, the watched run must say so (the supervised run is driven).
#[test]
fn a_watched_run_is_the_supervised_run_wherever_the_rule_never_takes_over() {
    let cfg = SimConfig::default();
    each_watch_and_track(|name, criterion, watch, t, r| {
        // The expert at the wheel: the rule never acts.
        let supervised = |driver: &mut dyn Driver, r: &mut Renderer| {
            drive_supervised(t, &cfg, 4, r, driver, watch, |_, _, _| Ok(true)).unwrap()
        };
        // A driver the rule never acts on: under the supervisor, pure pursuit (the
        // human-like expert's own wander can near a line); under the disagreement rule,
        // the watch's own expert, built alike.
        let expert = || match criterion {
            Criterion::Supervisor => ExpertConfig::pure_pursuit().build(&cfg, 4),
            _ => watch.expert.build(&cfg, 4),
        };
        let (watched, first) = drive_watched(t, &cfg, 4, r, &mut expert(), watch).unwrap();
        let full = supervised(&mut expert(), r);
        assert!(first.is_none(), "{name} {criterion:?}");
        assert_eq!(full.takeovers, 0, "{name} {criterion:?}");
        assert!(watched.finished, "{name}: {:?}", watched.end);
        assert_eq!(watched, full.record, "{name} {criterion:?}");
        // A policy that always steers left: the rule acts, and the runs part.
        let (alone, first) = drive_watched(t, &cfg, 4, r, &mut Constant(0.15), watch).unwrap();
        let full = supervised(&mut Constant(0.15), r);
        assert!(first.is_some(), "{name} {criterion:?}");
        assert!(full.takeovers > 0);
        assert_ne!(alone, full.record);
        // Watching never steers: the watched run is the policy's run alone.
        let plain =
            lanekeep_imitation::drive_with_camera(t, &cfg, 4, r, |_, _| Ok(Some(0.15))).unwrap();
        assert_eq!(alone, plain, "{name} {criterion:?}");
    });
}

/// A lane keeper that steers from where the car is alone (no state between calls, as
/// resuming needs), too weakly for curves and with a bias: it drifts, and the rule takes
/// over late in the run rather than at once.
struct Drifting(f64);

impl Driver for Drifting {
    fn name(&self) -> &str {
        "drifting"
    }
    fn steer(&mut self, obs: &Observation<'_>) -> f64 {
        let f = &obs.frenet;
        (self.0 - 0.3 * f.lateral_offset - 0.8 * f.heading_error).clamp(-1.0, 1.0)
    }
}

/// A fresh policy for each drive of a case.
type NewPolicy = fn() -> Box<dyn Driver>;

/// Every decision a supervised run reports: its number, where, and what was decided.
type Calls = Vec<(u64, f64, Supervised)>;

/// An `on_decision` that logs into `calls` and goes on.
fn log(
    calls: &mut Calls,
) -> impl FnMut(&Observation<'_>, &Image, &Supervised) -> lanekeep_imitation::Result<bool> + '_ {
    move |obs, _, s| {
        calls.push((obs.decision, obs.frenet.s, *s));
        Ok(true)
    }
}

/// Where the rule acts, the evaluation starts the supervised run at the watched run's
/// first takeover, the decisions before it replayed by the physics alone: the result must
/// be the supervised run from the route start, bit for bit, and so must every decision it
/// reports from there on (the takeovers' places come from those).
#[test]
fn a_supervised_run_resumed_at_its_first_takeover_is_the_run_from_the_start() {
    let cfg = SimConfig::default();
    let mut prefixes = Vec::new();
    each_watch_and_track(|name, criterion, watch, t, r| {
        let policies: [(&str, NewPolicy); 3] = [
            ("left", || Box::new(Constant(0.15))),
            ("drift left", || Box::new(Drifting(0.04))),
            ("drift right", || Box::new(Drifting(-0.06))),
        ];
        for (what, policy) in policies {
            let case = format!("{name} {criterion:?} {what}");
            let (_, first) = drive_watched(t, &cfg, 7, r, &mut policy(), watch).unwrap();
            let Some(first) = first else {
                continue;
            };
            let k = usize::try_from(first.decision()).unwrap();
            let (mut all, mut resumed_calls) = (Calls::new(), Calls::new());
            let full =
                drive_supervised(t, &cfg, 7, r, &mut policy(), watch, log(&mut all)).unwrap();
            let resumed = resume_supervised(
                t,
                &cfg,
                r,
                &mut policy(),
                watch,
                &first,
                log(&mut resumed_calls),
            )
            .unwrap();
            assert_eq!(resumed.record, full.record, "{case}");
            assert_eq!(resumed.takeovers, full.takeovers, "{case}");
            assert_eq!(resumed.expert_decisions, full.expert_decisions, "{case}");
            // The same decisions from the takeover on, and before it none taken over.
            assert_eq!(resumed_calls, all[k..], "{case}");
            assert!(
                all[..k]
                    .iter()
                    .all(|c| c.2.verdict.control == InControl::Policy),
                "{case}"
            );
            assert_eq!(
                resumed_calls[0].2.verdict.control,
                InControl::Expert,
                "{case}"
            );
            assert!(resumed_calls[0].2.verdict.takeover.is_some(), "{case}");
            prefixes.push((case, k));
        }
    });
    // Takeovers at once and late in the run: the replay is tested over a long prefix too.
    assert!(prefixes.iter().any(|(_, k)| *k < 5), "{prefixes:?}");
    assert!(prefixes.iter().any(|(_, k)| *k >= 25), "{prefixes:?}");
}

/// A replay whose commands the episode could not have taken (it ends before the last)
/// is an error naming the track, never a state no run reached.
#[test]
fn a_replay_past_the_end_of_its_episode_is_an_error() {
    let t = fixture("short_curves");
    let cfg = SimConfig::default();
    let alone = lanekeep_sim::run_episode(&t, &cfg, &mut Constant(0.15), 3).unwrap();
    let decisions = alone.trajectory.len();
    let commands = vec![0.15; decisions + 3];
    let err = lanekeep_imitation::replay(&t, &cfg, 3, &commands)
        .err()
        .expect("the episode ends before the last command")
        .to_string();
    assert!(
        err.contains("short_curves.toml") && err.contains("opposite_lane"),
        "{err}"
    );
    // The commands it did take replay fine, to the same place.
    let n = decisions.saturating_sub(5);
    let sim = lanekeep_imitation::replay(&t, &cfg, 3, &commands[..n]).unwrap();
    assert_eq!(sim.end(), None);
    assert_eq!(sim.into_record().trajectory[..], alone.trajectory[..=n]);
}
