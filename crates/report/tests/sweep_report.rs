//! The sweep report on hand-made cells with known answers: one variant where every claim
//! of the thesis holds in every seed (supported), one where claim 1 is reversed in every
//! seed (contradicted) and claim 2 goes either way (not resolved); one cell unfinished.

use std::path::{Path, PathBuf};

use lanekeep_imitation::experiment::{
    Algorithm, BaseResult, ExperimentConfig, ExperimentDir, IterationResult, Phase, Results,
    RunResult, Timing,
};
use lanekeep_sweep::{BaseGroup, Cell, Job, JobKind, Plan, Variant};

const TRACKS: [(&str, f64); 3] = [("train1", 1000.0), ("train2", 800.0), ("test", 500.0)];
const ALGOS: [Algorithm; 4] = [
    Algorithm::Naive,
    Algorithm::Safedagger,
    Algorithm::EwcSd,
    Algorithm::EwcSdRehearsal,
];
const SEEDS: [u64; 6] = [1, 2, 3, 4, 5, 6];

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run(a: Algorithm, it: u32, track: usize, dist: f64, finished: bool) -> RunResult {
    let (name, len) = TRACKS[track];
    RunResult {
        algorithm: a,
        iteration: it,
        track: name.into(),
        test_track: track == 2,
        extra_track: false,
        run: 1,
        seed: 1,
        distance_m: dist,
        progress_m: if finished { len } else { dist.min(len) / 2.0 },
        track_length_m: len,
        finished,
        end: if finished { "finished" } else { "off_road" }.into(),
        end_s_m: 0.0,
        end_x_m: 0.0,
        end_y_m: 0.0,
        duration_s: 1.0,
        max_abs_lateral_m: 0.5,
        mean_abs_lateral_m: 0.1,
        takeovers: None,
        takeover_s_m: Vec::new(),
    }
}

/// How one algorithm goes in one cell: the last iteration, the first iteration whose
/// training-track runs and whose test-track run finish, and per-iteration numbers.
struct Script {
    last: u32,
    train_from: u32,
    test_from: u32,
    train_distance: fn(u32) -> f64,
    train_s: fn(u32) -> f64,
    kept: fn(u32) -> u64,
    previous_mse: f64,
}

fn script(a: Algorithm, variant: usize, seed: u64) -> Script {
    let flat = |_: u32| 5.0;
    let grows = |i: u32| 10.0 * f64::from(i);
    match (a, variant) {
        // Forgets: 500 m at iteration 1, about 55 m later; its previous-data MSE 0.1
        // against a validation MSE of 0.02.
        (Algorithm::Naive, _) => Script {
            last: 4,
            train_from: 99,
            test_from: 99,
            train_distance: |i| [100.0, 500.0, 50.0, 60.0, 55.0][i as usize],
            train_s: flat,
            kept: |_| 450,
            previous_mse: 0.1,
        },
        // Variant 0: everything at 4. Variant 1: everything at 2.
        (Algorithm::Safedagger, v) => Script {
            last: if v == 0 { 4 } else { 2 },
            train_from: if v == 0 { 4 } else { 2 },
            test_from: if v == 0 { 4 } else { 2 },
            train_distance: |_| 900.0,
            train_s: grows,
            kept: |i| 450 * u64::from(i),
            previous_mse: 0.02,
        },
        // Variant 0: the test track at 6 (two later than SafeDAGGER). Variant 1: at 1
        // or 3 by seed (one earlier or later than SafeDAGGER's 2).
        (Algorithm::EwcSd, v) => {
            let test_from = if v == 0 {
                6
            } else if seed.is_multiple_of(2) {
                1
            } else {
                3
            };
            Script {
                last: test_from,
                train_from: 1,
                test_from,
                train_distance: |_| 900.0,
                train_s: flat,
                kept: |_| 450,
                previous_mse: 0.02,
            }
        }
        // Variant 0: everything at 2 (two sooner than SafeDAGGER). Variant 1: at 6.
        (Algorithm::EwcSdRehearsal, v) => {
            let at = if v == 0 { 2 } else { 6 };
            Script {
                last: at,
                train_from: at,
                test_from: at,
                train_distance: |_| 900.0,
                train_s: flat,
                kept: |_| 473,
                previous_mse: 0.02,
            }
        }
        _ => unreachable!(),
    }
}

fn results(variant: usize, seed: u64, unfinished: Option<Algorithm>) -> Results {
    let mut runs = Vec::new();
    let mut iterations = Vec::new();
    let mut stopped = Vec::new();
    for a in ALGOS {
        let s = script(a, variant, seed);
        for i in 0..=s.last {
            let d = (s.train_distance)(i);
            runs.push(run(a, i, 0, d, i >= s.train_from));
            runs.push(run(a, i, 1, d, i >= s.train_from));
            runs.push(run(a, i, 2, 100.0, i >= s.test_from));
            if i == 0 {
                continue;
            }
            iterations.push(IterationResult {
                algorithm: a,
                iteration: i,
                phase: Phase::FailingTrainingTracks,
                samples: 450,
                collection_runs: 1,
                collection_simulated_s: 1.0,
                train_examples: 400,
                validation_examples: 40,
                epochs: 28,
                validation_mse: 0.02,
                ewc_penalty: Vec::new(),
                ewc_penalty_share: Vec::new(),
                current_data_mse: 0.02,
                previous_data_mse: s.previous_mse,
                kept_examples: (s.kept)(i),
                kept_bytes: 0,
                ewc_bytes: 0,
                beta: None,
                classifier_unsafe_share: None,
                finished: Vec::new(),
                all_finished: i >= s.train_from.max(s.test_from),
                timing: Timing {
                    collect_s: 1.0,
                    train_s: (s.train_s)(i),
                    fisher_s: 0.0,
                    eval_s: 1.0,
                    collect_shared: false,
                },
            });
        }
        if unfinished != Some(a) {
            let all = s.last >= s.train_from.max(s.test_from);
            stopped.push((
                a,
                if all {
                    "all_finished"
                } else {
                    "max_iterations"
                }
                .to_string(),
            ));
        }
    }
    Results {
        format: "lanekeep-experiment-results/1".into(),
        name: "made".into(),
        seed,
        adapter: "test".into(),
        algorithms: ALGOS.to_vec(),
        tracks: TRACKS.iter().map(|t| t.0.to_string()).collect(),
        extra_tracks: Vec::new(),
        base: Some(BaseResult {
            samples: 901,
            epochs: 28,
            validation_mse: 0.02,
            train_s: 1.0,
            record_s: 1.0,
            fisher_s: 0.0,
            eval_s: 1.0,
        }),
        runs,
        iterations,
        stopped,
    }
}

/// A sweep folder of 2 variants x 6 seeds with hand-made results; the last cell's naive
/// run has not finished.
fn made_sweep(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "lanekeep-sweep-report-{tag}-{}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let mut cfg = ExperimentConfig::preset("tiny", &repo()).unwrap();
    cfg.iterations = 10;
    cfg.algorithms = ALGOS.to_vec();
    let variants = ["first", "flipped"];
    let mut cells = Vec::new();
    for (v, _) in variants.iter().enumerate() {
        for &seed in &SEEDS {
            let id = cells.len();
            cells.push(Cell {
                id,
                variant: v,
                seed,
                dir: format!("cells/v{v:02}/seed-{seed}"),
                base: id,
            });
        }
    }
    let n = cells.len();
    let mut jobs: Vec<Job> = (0..n)
        .map(|b| Job {
            id: b,
            kind: JobKind::Base { base: b },
        })
        .collect();
    for c in 0..n {
        for a in ALGOS {
            jobs.push(Job {
                id: jobs.len(),
                kind: JobKind::Algorithm {
                    cell: c,
                    algorithm: a,
                    after: c,
                },
            });
        }
    }
    let plan = Plan {
        format: lanekeep_sweep::plan::PLAN_FORMAT.into(),
        version: env!("CARGO_PKG_VERSION").into(),
        name: "made".into(),
        source: dir.join("made.toml"),
        seeds: SEEDS.to_vec(),
        algorithms: ALGOS.to_vec(),
        axes: vec![lanekeep_sweep::Axis {
            field: "ewc.lambda".into(),
            values: vec![serde_json::json!(1), serde_json::json!(2)],
        }],
        variants: variants
            .iter()
            .enumerate()
            .map(|(i, l)| Variant {
                label: (*l).into(),
                overrides: vec![("ewc.lambda".into(), serde_json::json!(i + 1))],
            })
            .collect(),
        bases: (0..n)
            .map(|b| BaseGroup {
                id: b,
                owner: b,
                cells: vec![b],
            })
            .collect(),
        cells: cells.clone(),
        jobs,
        report: lanekeep_sweep::ReportScope::Full,
    };
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("sweep.json"),
        serde_json::to_string(&plan).unwrap(),
    )
    .unwrap();
    for c in &cells {
        let cdir = dir.join(&c.dir);
        std::fs::create_dir_all(&cdir).unwrap();
        let mut cfg = cfg.clone();
        cfg.seed = c.seed;
        std::fs::write(ExperimentDir(&cdir).config(), cfg.to_toml()).unwrap();
        let unfinished = (c.id == n - 1).then_some(Algorithm::Naive);
        let r = results(c.variant, c.seed, unfinished);
        std::fs::write(
            ExperimentDir(&cdir).results(),
            serde_json::to_string(&r).unwrap(),
        )
        .unwrap();
    }
    dir
}

/// The claims.csv row of `variant` and `claim`: (estimate, lo, hi, seeds, verdict).
fn claim(csv: &str, variant: &str, claim: &str) -> (f64, f64, f64, usize, String) {
    let row = csv
        .lines()
        .find(|l| l.starts_with(&format!("{variant},{claim},")))
        .unwrap_or_else(|| panic!("no row for {variant} {claim}:\n{csv}"));
    let f: Vec<&str> = row.split(',').collect();
    (
        f[2].parse().unwrap(),
        f[3].parse().unwrap(),
        f[4].parse().unwrap(),
        f[5].parse().unwrap(),
        f[6].to_string(),
    )
}

#[test]
fn claims_get_the_verdicts_their_hand_made_results_call_for() {
    let dir = made_sweep("claims");
    let w = lanekeep_report::write_sweep_report(&dir).unwrap();
    assert_eq!((w.finished, w.expected), (47, 48));
    let csv = std::fs::read_to_string(dir.join("report/claims.csv")).unwrap();

    // Variant "first": every claim holds in every seed, by a known amount.
    assert_eq!(
        claim(&csv, "first", "1"),
        (2.0, 2.0, 2.0, 6, "supported".into())
    );
    assert_eq!(
        claim(&csv, "first", "2"),
        (2.0, 2.0, 2.0, 6, "supported".into())
    );
    let (e, _, _, n, v) = claim(&csv, "first", "3a");
    assert_eq!((e, n, v.as_str()), (500.0 - 55.0, 6, "supported"));
    let (e, _, _, n, v) = claim(&csv, "first", "3b");
    assert!((e - 0.08).abs() < 1e-12, "{e}");
    assert_eq!((n, v.as_str()), (6, "supported"));
    // SafeDAGGER's training time grows 10 s per iteration and its data 450 examples.
    let (e, _, _, _, v) = claim(&csv, "first", "4a");
    assert!((e - 10.0).abs() < 1e-9 && v == "supported", "{e} {v}");
    let (e, _, _, _, v) = claim(&csv, "first", "4b");
    assert!((e - 450.0).abs() < 1e-9 && v == "supported", "{e} {v}");

    // Variant "flipped": rehearsal takes 6 iterations, SafeDAGGER 2: contradicted.
    assert_eq!(
        claim(&csv, "flipped", "1"),
        (-4.0, -4.0, -4.0, 6, "contradicted".into())
    );
    // EWC-SD one iteration sooner or later than SafeDAGGER by seed: the interval spans 0.
    let (e, lo, hi, n, v) = claim(&csv, "flipped", "2");
    assert_eq!((e, n), (0.0, 6));
    assert!(
        lo < 0.0 && hi > 0.0 && v.starts_with("not resolved"),
        "{lo} {hi} {v}"
    );
    // The unfinished naive run of the last cell is left out: five seeds answer.
    assert_eq!(claim(&csv, "flipped", "3a").3, 5);
    // SafeDAGGER stops at 2 in this variant (two points: still a slope), but EWC-SD stops
    // at 1 in the even seeds: one point has no slope, and those seeds cannot answer.
    assert_eq!(claim(&csv, "flipped", "4a").3, 3);

    let summary = std::fs::read_to_string(dir.join("report/summary.md")).unwrap();
    assert!(summary.contains("**Partial:** 47 of 48"), "{summary}");
    assert!(summary.contains("training tracks only"), "{summary}");
    // Iterations to finish: SafeDAGGER's median is 4 in "first" with no "never".
    let it = std::fs::read_to_string(dir.join("report/iterations.csv")).unwrap();
    assert!(
        it.lines()
            .any(|l| l.starts_with("first,safedagger,6,4,4,4,0,")),
        "{it}"
    );
    assert!(
        it.lines()
            .any(|l| l.starts_with("first,naive,6,never,never,never,6,")),
        "{it}"
    );
    // Figure 4.1 over seeds: rehearsal's test completion is 100 % from iteration 2 on,
    // carried to the limit once it stopped.
    let comp = std::fs::read_to_string(dir.join("report/completion.csv")).unwrap();
    assert!(
        comp.lines()
            .any(|l| l == "first,ewc_sd_rehearsal,10,100,100,100,6"),
        "{comp}"
    );
    assert!(dir.join("report/completion-v00.png").is_file());
    assert!(dir.join("report/sensitivity-ewc.lambda.svg").is_file());
    // The best variant is picked on the training tracks: rehearsal finishes them at 2
    // in "first", at 6 in "flipped".
    assert!(
        summary.contains("| EWC-SD + rehearsal | `first` | 2.0 |"),
        "{summary}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A sweep with `report = "training"` (a calibration) shows the training side at
/// iteration 1 and nothing of the test track; its T1-T4 come out as the hand-made results
/// call for: the base model drives 100 m (below the thesis's 200-800), every MSE is 0.02
/// (4x table 4.5's naive), naive and rehearsal fail the training tracks at iteration 1
/// (the thesis's pattern) while SafeDAGGER does not finish them and EWC-SD does not fail.
#[test]
fn a_training_side_report_shows_the_calibration_targets_and_no_test_track() {
    let dir = made_sweep("training");
    let path = dir.join("sweep.json");
    let mut plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    plan["report"] = serde_json::json!("training");
    std::fs::write(&path, plan.to_string()).unwrap();
    let w = lanekeep_report::write_sweep_report(&dir).unwrap();
    assert!(
        w.files
            .iter()
            .all(|f| f.starts_with("calibration") || f == "summary.md"),
        "{:?}",
        w.files
    );
    let summary = std::fs::read_to_string(dir.join("report/summary.md")).unwrap();
    assert!(summary.contains("training side only"), "{summary}");
    for hidden in ["test-track", "Test-track", "claim", "figure 4.1"] {
        assert!(!summary.contains(hidden), "{hidden}: {summary}");
    }
    let csv = std::fs::read_to_string(dir.join("report/calibration.csv")).unwrap();
    for row in [
        "first,T1,train1,100,200-800,no",
        "first,T1,train2,100,200-800,no",
        "first,T2,naive,0.02,0.00496,no",
        "first,T3,naive,6,most seeds,yes",
        "first,T3,safedagger,0,most seeds,no",
        "first,T3,ewc_sd,0,most seeds,no",
        "first,T3,ewc_sd_rehearsal,6,most seeds,yes",
        // The last cell's naive run has not finished: five seeds answer.
        "flipped,T3,naive,5,most seeds,yes",
    ] {
        assert!(csv.lines().any(|l| l == row), "{row}:\n{csv}");
    }
    // One run per track: no run set to compare, so T4 cannot hold.
    assert!(
        csv.lines().any(|l| l.starts_with("first,T4,run sets,,")),
        "{csv}"
    );
    // A full report writes the same table beside the rest.
    plan["report"] = serde_json::json!("full");
    std::fs::write(&path, plan.to_string()).unwrap();
    lanekeep_report::write_sweep_report(&dir).unwrap();
    assert_eq!(
        std::fs::read_to_string(dir.join("report/calibration.csv")).unwrap(),
        csv
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
