//! The experiment runner on the tiny preset (short fixture tracks): every algorithm runs,
//! the test track never reaches a dataset, and a killed-and-resumed run ends exactly like
//! an uninterrupted one. Needs a graphics adapter (Mesa's lavapipe or llvmpipe).

use std::path::{Path, PathBuf};

use lanekeep_imitation::Dataset;
use lanekeep_imitation::experiment::collect::collect;
use lanekeep_imitation::experiment::workers::{NamedTrack, SupervisedRuns, evaluate_with};
use lanekeep_imitation::experiment::{
    Algorithm, ExperimentConfig, ExperimentDir, Mode, Part, Phase, Results, RunOptions, RunResult,
    run_experiment,
};
use lanekeep_imitation::{DatasetWriter, FrameShape};
use lanekeep_policy::{Architecture, CallersPool, PilotNet};
use lanekeep_track::Track;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tmp(name: &str) -> PathBuf {
    let d = tmp_path(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// results.json as JSON with the wall-clock figures (the only machine-dependent ones)
/// removed.
fn without_timing(r: &Results) -> serde_json::Value {
    let mut v = serde_json::to_value(r).unwrap();
    for it in v["iterations"].as_array_mut().unwrap() {
        it.as_object_mut().unwrap().remove("timing");
    }
    let base = v["base"].as_object_mut().unwrap();
    for k in ["train_s", "record_s", "fisher_s", "eval_s"] {
        base.remove(k);
    }
    v
}

/// The folder `tmp(name)` uses, without clearing it.
fn tmp_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("lanekeep-exp-{}-{name}", std::process::id()))
}

fn quiet() -> RunOptions<'static> {
    RunOptions {
        progress: &|_| {},
        stop_after: None,
        part: Part::All,
    }
}

#[test]
fn every_algorithm_iterates_never_on_the_test_track_and_resume_equals_uninterrupted() {
    let cfg = ExperimentConfig::preset("tiny", &repo()).unwrap();
    assert_eq!(cfg.algorithms.len(), 6);
    let whole = tmp("whole");
    let a = run_experiment(&whole, &cfg, Mode::Fresh, &quiet()).unwrap();

    // Every algorithm ran at least one iteration, with a full evaluation round each.
    for &alg in &cfg.algorithms {
        let its: Vec<_> = a.iterations.iter().filter(|i| i.algorithm == alg).collect();
        assert!(!its.is_empty(), "{alg:?} ran no iteration");
        for it in &its {
            assert!(it.samples > 0 && it.samples <= cfg.collection.budget);
            assert!(it.validation_mse.is_finite() && it.previous_data_mse.is_finite());
            let runs: Vec<&RunResult> = a
                .runs
                .iter()
                .filter(|r| r.algorithm == alg && r.iteration == it.iteration)
                .collect();
            assert_eq!(runs.len(), 3 * cfg.evaluation.runs as usize);
            assert!(runs.iter().all(|r| r.takeovers.is_some()));
        }
        // Iteration 0 is the shared base model.
        assert!(
            a.runs
                .iter()
                .any(|r| r.algorithm == alg && r.iteration == 0)
        );
    }
    // What each algorithm keeps: aggregation grows, EWC-SD keeps no examples, rehearsal
    // keeps its reservoir.
    let kept = |alg: Algorithm| -> Vec<u64> {
        a.iterations
            .iter()
            .filter(|i| i.algorithm == alg)
            .map(|i| i.kept_examples)
            .collect()
    };
    let sd = kept(Algorithm::Safedagger);
    assert!(sd[0] > 60 && sd.windows(2).all(|w| w[1] > w[0]), "{sd:?}");
    assert!(kept(Algorithm::EwcSd).iter().all(|&k| k == 0));
    assert!(kept(Algorithm::EwcSdRehearsal).iter().all(|&k| k == 5));
    let ewc_bytes: Vec<u64> = a
        .iterations
        .iter()
        .filter(|i| i.algorithm == Algorithm::EwcSdOnline)
        .map(|i| i.ewc_bytes)
        .collect();
    assert!(
        ewc_bytes.windows(2).all(|w| w[0] == w[1]),
        "online EWC grows: {ewc_bytes:?}"
    );

    // No frame from the test track in any dataset, and the provenance is consistent.
    let test = "short_sharp";
    for &alg in &cfg.algorithms {
        for it in a.iterations.iter().filter(|i| i.algorithm == alg) {
            let ds = Dataset::open(&ExperimentDir(&whole).stage(alg, it.iteration).data()).unwrap();
            assert_eq!(ds.len() as u64, it.samples);
            for s in ds.samples() {
                assert_ne!(s.track, test, "{alg:?} iteration {}", it.iteration);
                assert!(["short_curves", "short_straight"].contains(&s.track.as_str()));
                assert_eq!(s.iteration, it.iteration);
            }
        }
    }
    // Iteration 1 starts from the one base model: the SafeDAgger family shares its data.
    let first = |alg| {
        let ds = Dataset::open(&ExperimentDir(&whole).stage(alg, 1).data()).unwrap();
        (ds.samples().to_vec(), ds.all_frames().unwrap())
    };
    assert_eq!(first(Algorithm::Naive), first(Algorithm::EwcSdRehearsal));
    assert_ne!(first(Algorithm::Naive).0, first(Algorithm::Dagger).0);
    // That data is collected once: every sharer's iteration 1 is a copy of the shared
    // folder's, and quotes its one collection.
    let shared = files(&ExperimentDir(&whole).shared_collection_data());
    assert!(shared.iter().any(|(name, _)| name == "labels.csv"));
    let firsts: Vec<_> = a.iterations.iter().filter(|i| i.iteration == 1).collect();
    for it in &firsts {
        let alg = it.algorithm;
        assert_eq!(
            it.timing.collect_shared,
            alg.shares_first_collection(),
            "{alg:?}"
        );
        if alg.shares_first_collection() {
            assert_eq!(files(&ExperimentDir(&whole).stage(alg, 1).data()), shared);
            assert_eq!(it.timing.collect_s, firsts[0].timing.collect_s, "{alg:?}");
        }
    }
    // DAgger keeps frames at a stride that spreads its budget over the failing tracks.
    let dagger = Dataset::open(&ExperimentDir(&whole).stage(Algorithm::Dagger, 1).data()).unwrap();
    let first_run: Vec<u64> = dagger
        .samples()
        .iter()
        .filter(|s| s.run == 1)
        .map(|s| s.decision)
        .collect();
    let gaps: Vec<u64> = first_run.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(
        gaps[0] > 1 && gaps.iter().all(|&g| g == gaps[0]),
        "{first_run:?}"
    );
    let (lo, hi) = dagger
        .samples()
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), s| {
            (a.min(s.s_m), b.max(s.s_m))
        });
    assert!(
        hi - lo > 100.0,
        "DAgger's data spans only {lo:.0}-{hi:.0} m"
    );
    let base = Dataset::open(&ExperimentDir(&whole).stage(Algorithm::Naive, 0).data()).unwrap();
    assert_eq!(base.len(), 60);
    assert!(base.samples().iter().all(|s| s.track == "short_curves"));
    held_out_is_held_out(&whole, &cfg, &a);

    // Killed while collecting iteration 1's shared data (its folder left without its
    // state), after one iteration, and mid-way through the second (a partial folder left
    // behind), then resumed: the same results, bit for bit.
    let killed = tmp("killed");
    let none = RunOptions {
        progress: &|_| {},
        stop_after: Some(0),
        part: Part::All,
    };
    let start = run_experiment(&killed, &cfg, Mode::Fresh, &none).unwrap();
    assert!(start.iterations.is_empty());
    let layout = ExperimentDir(&killed);
    // A state that does not match the data is refused, named.
    let state = layout.shared_collection_state();
    let text = std::fs::read_to_string(&state).unwrap();
    let samples = firsts[0].samples;
    assert!(text.contains(&format!("\"samples\": {samples}")), "{text}");
    std::fs::write(
        &state,
        text.replace(&format!("\"samples\": {samples}"), "\"samples\": 999"),
    )
    .unwrap();
    let err = run_experiment(&killed, &cfg, Mode::Resume, &none)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("shared-iter-01/state.json") && err.contains("says 999 samples"),
        "{err}"
    );
    std::fs::remove_file(&state).unwrap();
    std::fs::write(
        layout.shared_collection_data().join("labels.csv"),
        "half a file",
    )
    .unwrap();
    let once = RunOptions {
        progress: &|_| {},
        stop_after: Some(1),
        part: Part::All,
    };
    let partial = run_experiment(&killed, &cfg, Mode::Resume, &once).unwrap();
    assert!(partial.iterations.iter().all(|i| i.iteration == 1));
    let junk = killed.join("algorithms/naive/iter-02.partial/data");
    std::fs::create_dir_all(&junk).unwrap();
    std::fs::write(junk.join("labels.csv"), "half a file").unwrap();
    let resumed = run_experiment(&killed, &cfg, Mode::Resume, &quiet()).unwrap();
    assert_eq!(without_timing(&resumed), without_timing(&a));
    assert!(!killed.join("algorithms/naive/iter-02.partial").exists());
    // The file on disk says the same.
    let on_disk: Results =
        serde_json::from_str(&std::fs::read_to_string(killed.join("results.json")).unwrap())
            .unwrap();
    assert_eq!(without_timing(&on_disk), without_timing(&a));

    // A fresh run never writes into a used folder.
    let err = run_experiment(&whole, &cfg, Mode::Fresh, &quiet()).unwrap_err();
    assert!(err.to_string().contains("not empty"), "{err}");
    // A resume with another config than the one that produced the data is refused, the
    // differing fields named, and nothing is touched.
    let before = std::fs::read(whole.join("results.json")).unwrap();
    let mut edited = cfg.clone();
    edited.ewc.lambda = 500.0;
    edited.train.epochs = 3;
    let err = run_experiment(&whole, &edited, Mode::Resume, &quiet())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("ewc.lambda: 5000.0 -> 500.0") && err.contains("train.epochs: 2 -> 3"),
        "{err}"
    );
    assert_eq!(std::fs::read(whole.join("results.json")).unwrap(), before);
    std::fs::remove_file(whole.join("identity.json")).unwrap();
    let err = run_experiment(&whole, &cfg, Mode::Resume, &quiet())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("identity.json") && err.contains("missing"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&killed);
}

/// Every dataset's Fisher and validation examples stay out of training (the base data's
/// included), the reservoir holds training examples only, and the checkpoints say which
/// examples each Fisher came from.
fn held_out_is_held_out(dir: &Path, cfg: &ExperimentConfig, r: &Results) {
    use lanekeep_imitation::experiment::Split;
    let split = |alg, i| {
        let n = Dataset::open(&ExperimentDir(dir).stage(alg, i).data())
            .unwrap()
            .len();
        Split::load(&ExperimentDir(dir).stage(alg, i).split(), n).unwrap()
    };
    let info = |rel: &str| -> serde_json::Value {
        serde_json::from_str::<serde_json::Value>(
            &std::fs::read_to_string(dir.join(format!("{rel}.json"))).unwrap(),
        )
        .unwrap()["info"]
            .clone()
    };
    // The base model trained on its split's training examples only; its Fisher on the
    // held-out ones.
    let b = split(Algorithm::Naive, 0);
    assert_eq!(b.fisher.len(), cfg.ewc.fisher_samples);
    assert!(!b.validation.is_empty());
    let base_info = info("base/model");
    assert_eq!(base_info["train_examples"], b.train.len());
    assert_eq!(base_info["fisher_kind"], "empirical");
    assert_eq!(base_info["ewc_anchors"][0]["dataset"], "base/data");
    assert_eq!(
        base_info["ewc_anchors"][0]["indices"],
        serde_json::json!(b.fisher)
    );
    for it in &r.iterations {
        let (alg, i) = (it.algorithm, it.iteration);
        let s = split(alg, i);
        let mut want_train = s.train.len();
        let mut want_val = s.validation.len();
        if alg.aggregates() {
            for k in 0..i {
                want_train += split(alg, k).train.len();
                want_val += split(alg, k).validation.len();
            }
        }
        if alg == Algorithm::EwcSdRehearsal {
            want_train += cfg.rehearsal.capacity;
        }
        assert_eq!(it.train_examples, want_train, "{alg:?} iteration {i}");
        assert_eq!(it.validation_examples, want_val, "{alg:?} iteration {i}");
        assert_eq!(
            s.fisher.len(),
            if alg.uses_ewc() {
                cfg.ewc.fisher_samples
            } else {
                0
            }
        );
        let inf = info(&format!("algorithms/{}/iter-{i:02}/model", alg.as_str()));
        if alg.uses_ewc() {
            // One anchor per task so far (online EWC: one per task merged into its one).
            let anchors = inf["ewc_anchors"].as_array().unwrap();
            assert_eq!(anchors.len() as u32, i + 1, "{alg:?} iteration {i}");
            let last = &anchors[i as usize];
            assert_eq!(
                last["dataset"],
                format!("algorithms/{}/iter-{i:02}/data", alg.as_str())
            );
            assert_eq!(last["indices"], serde_json::json!(s.fisher));
            // The penalty is recorded per epoch, and it acts once the weights move.
            assert_eq!(it.ewc_penalty.len(), it.epochs);
            assert_eq!(it.ewc_penalty_share.len(), it.epochs);
            assert!(it.ewc_penalty.iter().all(|p| *p >= 0.0));
            assert!(*it.ewc_penalty.last().unwrap() > 0.0);
        } else {
            assert!(it.ewc_penalty.is_empty());
        }
    }
    // The reservoir references training examples only.
    let state: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("algorithms/ewc_sd_rehearsal/state.json")).unwrap(),
    )
    .unwrap();
    let items = state["reservoir"]["items"].as_array().unwrap();
    assert_eq!(items.len(), cfg.rehearsal.capacity);
    for item in items {
        let (i, k) = (
            item[0].as_u64().unwrap() as u32,
            item[1].as_u64().unwrap() as usize,
        );
        assert!(
            split(Algorithm::EwcSdRehearsal, i).train.contains(&k),
            "the reservoir holds held-out example {k} of iteration {i}"
        );
    }
}

#[test]
fn extra_tracks_are_evaluated_in_their_own_columns_and_never_collected_on() {
    let mut cfg = ExperimentConfig::preset("tiny", &repo()).unwrap();
    cfg.algorithms = vec![Algorithm::Naive];
    cfg.iterations = 1;
    cfg.evaluation.takeovers = false;
    cfg.evaluation.extra_tracks = vec![repo().join("tests/fixtures/short_left.toml")];
    let dir = tmp("extra");
    let r = run_experiment(&dir, &cfg, Mode::Fresh, &quiet()).unwrap();
    assert_eq!(r.extra_tracks, vec!["short_left".to_string()]);
    assert!(!r.tracks.contains(&"short_left".to_string()));
    for i in [0, 1] {
        let extra: Vec<&RunResult> = r
            .runs
            .iter()
            .filter(|x| x.iteration == i && x.track == "short_left")
            .collect();
        assert_eq!(extra.len(), cfg.evaluation.runs as usize, "iteration {i}");
        assert!(extra.iter().all(|x| x.extra_track && !x.test_track));
    }
    let it = &r.iterations[0];
    let main_finished = r
        .runs
        .iter()
        .filter(|x| x.iteration == 1 && !x.extra_track)
        .all(|x| x.finished);
    assert_eq!(
        it.all_finished, main_finished,
        "extra tracks decide nothing"
    );
    let ds = Dataset::open(&ExperimentDir(&dir).stage(Algorithm::Naive, 1).data()).unwrap();
    assert!(ds.samples().iter().all(|s| s.track != "short_left"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_learned_safety_classifier_can_stand_in_for_the_rule() {
    use lanekeep_imitation::experiment::SafetyMode;
    let mut cfg = ExperimentConfig::preset("tiny", &repo()).unwrap();
    cfg.algorithms = vec![Algorithm::Safedagger];
    cfg.iterations = 1;
    cfg.collection.safety = SafetyMode::Classifier;
    // A threshold no output reaches: the classifier never calls the expert, only the lane
    // and heading limits do. The tiny base model disagrees with the expert from the first
    // decisions, so the rule calls it at once: the frames collected must differ if the
    // classifier is really used.
    cfg.collection.classifier_threshold = 1e9;
    let dir = tmp("classifier");
    let r = run_experiment(&dir, &cfg, Mode::Fresh, &quiet()).unwrap();
    // A classifier beside the base model and beside each iteration's model.
    assert!(dir.join("base/safety.safetensors").is_file());
    assert!(
        dir.join("algorithms/safedagger/iter-01/safety.safetensors")
            .is_file()
    );
    let it = &r.iterations[0];
    let share = it.classifier_unsafe_share.expect("recorded");
    assert!((0.0..=1.0).contains(&share), "{share}");
    assert!(it.samples > 0);
    // With the rule there is none.
    let plain = run_experiment(
        &tmp("rule"),
        &ExperimentConfig {
            collection: lanekeep_imitation::experiment::config::CollectionConfig {
                safety: SafetyMode::Rule,
                ..cfg.collection
            },
            ..cfg.clone()
        },
        Mode::Fresh,
        &quiet(),
    )
    .unwrap();
    assert_eq!(plain.iterations[0].classifier_unsafe_share, None);
    // The classifier, not the disagreement rule, chose which frames were collected.
    // (The rule run below keeps the same threshold field, unused in rule mode.)
    let kept = |d: &Path| {
        Dataset::open(&ExperimentDir(d).stage(Algorithm::Safedagger, 1).data())
            .unwrap()
            .samples()
            .iter()
            .map(|s| (s.track.clone(), s.run, s.decision))
            .collect::<Vec<_>>()
    };
    assert_ne!(kept(&dir), kept(&tmp_path("rule")));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(tmp("rule"));
}

/// The tiny preset's tracks, as the experiment names them.
fn named_tracks(cfg: &ExperimentConfig) -> Vec<NamedTrack> {
    cfg.track_paths()
        .iter()
        .map(|p| NamedTrack {
            stem: lanekeep_imitation::experiment::config::stem(p),
            track: Track::load(p).unwrap(),
            test: *p == cfg.tracks.test,
            extra: false,
        })
        .collect()
}

/// An evaluation row of `t` for `collect`'s phase choice.
fn eval_row(t: &NamedTrack, finished: bool, end_s: f64) -> RunResult {
    RunResult {
        algorithm: Algorithm::EwcSd,
        iteration: 1,
        track: t.stem.clone(),
        test_track: t.test,
        extra_track: false,
        run: 1,
        seed: 1,
        distance_m: end_s,
        progress_m: end_s,
        track_length_m: t.track.length(),
        finished,
        end: if finished { "finished" } else { "off_road" }.into(),
        end_s_m: end_s,
        end_x_m: 0.0,
        end_y_m: 0.0,
        duration_s: 1.0,
        max_abs_lateral_m: 0.0,
        mean_abs_lateral_m: 0.0,
        takeovers: None,
        takeover_s_m: Vec::new(),
    }
}

/// Every file of a dataset folder, by name.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&p).unwrap())
        })
        .collect();
    out.sort();
    out
}

/// `collect` for iteration 2 of `a` into a new dataset at `dir`, in a pool of `threads`.
#[expect(clippy::too_many_arguments, reason = "collect's inputs, each distinct")]
fn collect_into(
    cfg: &ExperimentConfig,
    tracks: &[NamedTrack],
    a: Algorithm,
    net: &PilotNet,
    beta: f64,
    previous: &[RunResult],
    dir: &Path,
    threads: usize,
) -> lanekeep_imitation::experiment::collect::Collected {
    let mut w = DatasetWriter::create(dir, FrameShape::MODEL_INPUT).unwrap();
    lanekeep_imitation::lanes::in_pool(threads, || {
        collect(
            cfg,
            tracks,
            Some(a),
            2,
            net,
            beta,
            None,
            previous,
            &mut w,
            &|_, _| {},
            &CallersPool,
        )
    })
    .unwrap()
}

/// Runs driven side by side, ahead of their turn, with the budget still open then, are
/// cut to the budget their turn leaves: the dataset, runs and simulated time are those
/// of one run after the other, bit for bit, for SafeDAgger's collection and DAgger's.
#[test]
fn collecting_several_runs_at_once_gives_one_run_after_the_others_data() {
    let mut cfg = ExperimentConfig::preset("tiny", &repo()).unwrap();
    let tracks = named_tracks(&cfg);
    // Both training tracks failed: phase one drives them in turn.
    let previous: Vec<RunResult> = tracks.iter().map(|t| eval_row(t, false, 20.0)).collect();
    let net = PilotNet::new(Architecture::default(), 5, &candle_core::Device::Cpu).unwrap();
    let dir = tmp("ahead");
    let run = |cfg: &ExperimentConfig, a: Algorithm, threads: usize, name: &str| {
        let d = dir.join(name);
        let got = collect_into(cfg, &tracks, a, &net, 0.5, &previous, &d, threads);
        (got, d)
    };
    for a in [Algorithm::EwcSd, Algorithm::Dagger] {
        // Each run's samples with an open budget.
        cfg.collection.budget = 1_000_000;
        cfg.collection.max_runs = 2;
        let (open, d) = run(&cfg, a, 1, &format!("{}-open", a.as_str()));
        let per_run = |run: u32| {
            Dataset::open(&d)
                .unwrap()
                .samples()
                .iter()
                .filter(|s| s.run == run)
                .count() as u64
        };
        let (first, second) = (per_run(1), per_run(2));
        assert!(
            first > 0 && second > 1,
            "{a:?}: {first} and {second} samples"
        );
        assert_eq!(open.samples, first + second);
        // A budget that the second run fills half-way: with three threads, runs 1-3 are
        // driven at once with the whole budget open, the second is cut, the third dropped.
        cfg.collection.budget = first + second / 2;
        cfg.collection.max_runs = 6;
        let (one, d1) = run(&cfg, a, 1, &format!("{}-1", a.as_str()));
        let (three, d3) = run(&cfg, a, 3, &format!("{}-3", a.as_str()));
        assert_eq!((one.runs, one.samples), (2, cfg.collection.budget), "{a:?}");
        assert!(
            one.simulated_s < open.simulated_s,
            "{a:?}: the cut run is shorter"
        );
        assert_eq!(one, three, "{a:?}");
        assert_eq!(files(&d1), files(&d3), "{a:?}: the datasets differ");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn phase_two_collects_on_training_curves_like_the_test_failure() {
    let cfg = ExperimentConfig::preset("tiny", &repo()).unwrap();
    let tracks = named_tracks(&cfg);
    // The model finished both training tracks and failed in the test track's sharp right.
    let previous: Vec<RunResult> = tracks
        .iter()
        .map(|t| {
            if t.test {
                eval_row(t, false, 70.0)
            } else {
                eval_row(t, true, t.track.length())
            }
        })
        .collect();
    let dir = tmp("phase2");
    let net = PilotNet::new(Architecture::default(), 3, &candle_core::Device::Cpu).unwrap();
    let got = collect_into(
        &cfg,
        &tracks,
        Algorithm::EwcSd,
        &net,
        0.0,
        &previous,
        &dir,
        1,
    );
    assert_eq!(got.phase, Phase::SimilarStretches);
    assert!(got.samples > 0);
    let ds = Dataset::open(&dir).unwrap();
    // short_curves has the only right curve of the training tracks (radius 30 m, apex
    // region s = 90-140 m); a leg starts lead_m before its apex and stops after_m past it.
    for s in ds.samples() {
        assert_eq!(s.track, "short_curves");
        assert!(s.s_m > 90.0 - cfg.collection.lead_m - 1.0, "{}", s.s_m);
        assert!(s.s_m < 150.0 + cfg.collection.after_m + 1.0, "{}", s.s_m);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn configs_name_the_file_and_the_field() {
    let dir = tmp("cfg");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bad.toml");
    std::fs::write(&p, "[tracks]\ntrain = []\ntest = \"x.toml\"\n").unwrap();
    let e = ExperimentConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("bad.toml") && e.contains("tracks.train"), "{e}");
    std::fs::write(
        &p,
        "[tracks]\ntrain = [\"a.toml\"]\ntest = \"b.toml\"\n[ewc]\nlamda = 1\n",
    )
    .unwrap();
    let e = ExperimentConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("bad.toml") && e.contains("lamda"), "{e}");
    std::fs::write(&p, "[tracks]\ntrain = [\"a.toml\"]\ntest = \"a.toml\"\n").unwrap();
    let e = ExperimentConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("share the file name"), "{e}");
    // Zero epochs train nothing; no validation fraction leaves no MSE to report.
    for (bad, field) in [
        ("[train]\nepochs = 0\n", "epochs"),
        (
            "[train]\nvalidation_fraction = 0.0\n",
            "validation_fraction",
        ),
    ] {
        std::fs::write(
            &p,
            format!("[tracks]\ntrain = [\"a.toml\"]\ntest = \"b.toml\"\n{bad}"),
        )
        .unwrap();
        let e = ExperimentConfig::load(&p).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains(field), "{e}");
    }
    let e = ExperimentConfig::preset("nope", &repo())
        .unwrap_err()
        .to_string();
    assert!(e.contains("quick") && e.contains("paper"), "{e}");
    // Relative track paths become absolute, so the saved config resumes from anywhere.
    let c = ExperimentConfig::from_toml_str(
        "[tracks]\ntrain = [\"a.toml\"]\ntest = \"../b.toml\"\n",
        Path::new("x.toml"),
        Path::new("some/dir"),
    )
    .unwrap();
    assert!(c.tracks.test.is_absolute(), "{}", c.tracks.test.display());
    assert!(c.tracks.train[0].ends_with("some/dir/a.toml"));
    // The shipped presets are valid.
    for (name, _) in lanekeep_imitation::experiment::PRESETS {
        ExperimentConfig::preset(name, &repo()).unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_test_track_under_another_name_is_no_training_track() {
    let mut cfg = ExperimentConfig::preset("tiny", &repo()).unwrap();
    let dir = tmp("renamed-test");
    std::fs::create_dir_all(&dir).unwrap();
    let copy = dir.join("harmless_looking.toml");
    let text = std::fs::read_to_string(&cfg.tracks.test)
        .unwrap()
        .replace("name = \"short_sharp\"", "name = \"harmless_looking\"");
    std::fs::write(&copy, text).unwrap();
    cfg.tracks.train[1] = copy;
    let out = dir.join("run");
    let err = run_experiment(&out, &cfg, Mode::Fresh, &quiet())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("tracks.train[1]") && err.contains("is the test track"),
        "{err}"
    );
    // The failed start leaves no trace: the folder it created for its lock is gone again.
    assert!(!out.exists(), "{} is left behind", out.display());
    // Into a folder that was there: it stays, empty, so a corrected retry is not refused.
    std::fs::create_dir_all(&out).unwrap();
    assert!(run_experiment(&out, &cfg, Mode::Fresh, &quiet()).is_err());
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The evaluation drives a supervised run only where the watching rule would take over.
/// Its results (and trajectories) must equal those of driving every supervised run after
/// its unsupervised one, and its progress must still reach its total. The untrained
/// model here needs most of its supervised runs; where the rule never acts, see
/// `supervise.rs`'s `a_watched_run_is_the_supervised_run_wherever_the_rule_never_takes_over`.
#[test]
fn the_evaluation_drives_only_the_supervised_runs_that_differ_and_gives_the_same_results() {
    let mut cfg = ExperimentConfig::preset("tiny", &repo()).unwrap();
    cfg.evaluation.runs = 2;
    assert!(cfg.evaluation.takeovers);
    let tracks = named_tracks(&cfg);
    let net = PilotNet::new(Architecture::default(), 5, &candle_core::Device::Cpu).unwrap();
    let eval = |supervised| {
        let last = std::sync::Mutex::new((0, 0));
        let e = evaluate_with(
            &cfg,
            &tracks,
            &net,
            Algorithm::Naive,
            1,
            &|d, n| {
                let mut l = last.lock().unwrap();
                *l = (*l).max((d, n));
            },
            supervised,
        )
        .unwrap();
        (e, last.into_inner().unwrap())
    };
    let (every, every_progress) = eval(SupervisedRuns::Every);
    let (fewer, fewer_progress) = eval(SupervisedRuns::WhereTheRuleActs);
    assert_eq!(every.len(), 6);
    assert_eq!(every_progress, (12, 12));
    assert_eq!(fewer_progress, (12, 12));
    let takeovers: Vec<Option<u32>> = every.iter().map(|e| e.result.takeovers).collect();
    assert!(takeovers.iter().any(|k| *k > Some(0)), "{takeovers:?}");
    for (a, b) in every.iter().zip(&fewer) {
        assert_eq!(a.result, b.result);
        assert_eq!(a.record, b.record);
    }
}
