//! The table and figure writers on hand-made results: an algorithm that stops early, one
//! with a missing iteration, and one with no iterations at all.

use lanekeep_imitation::experiment::{
    Algorithm, IterationResult, Phase, Results, RunResult, Timing,
};
use lanekeep_report::experiment::{figure_panels, first_all_finished, summary_md};
use lanekeep_report::figures::write_chart;
use lanekeep_report::tables::{
    completion, completion_table, cost_table, distance_table, mse_table, samples_table,
    takeover_table,
};

const TRACKS: [(&str, f64); 2] = [("train1", 1000.0), ("test", 500.0)];

fn run(a: Algorithm, it: u32, track: usize, r: u32, dist: f64) -> RunResult {
    let (name, len) = TRACKS[track];
    RunResult {
        algorithm: a,
        iteration: it,
        track: name.into(),
        test_track: track == 1,
        extra_track: false,
        run: r,
        seed: 1,
        distance_m: dist,
        progress_m: dist.min(len),
        track_length_m: len,
        finished: dist >= len,
        end: if dist >= len { "finished" } else { "off_road" }.into(),
        end_s_m: dist.min(len),
        end_x_m: 0.0,
        end_y_m: 0.0,
        duration_s: dist / 5.5,
        max_abs_lateral_m: 0.5,
        mean_abs_lateral_m: 0.1,
        takeovers: Some(it),
        takeover_s_m: Vec::new(),
    }
}

fn iteration(a: Algorithm, it: u32, samples: u64) -> IterationResult {
    IterationResult {
        algorithm: a,
        iteration: it,
        phase: Phase::FailingTrainingTracks,
        samples,
        collection_runs: 2,
        collection_simulated_s: 100.0,
        train_examples: 400,
        validation_examples: 40,
        epochs: 28,
        validation_mse: 0.001 * f64::from(it),
        ewc_penalty: Vec::new(),
        ewc_penalty_share: Vec::new(),
        current_data_mse: 0.002,
        previous_data_mse: 0.01 * f64::from(it),
        kept_examples: 100 * u64::from(it),
        kept_bytes: 100 * u64::from(it) * 39_604,
        ewc_bytes: 0,
        beta: None,
        classifier_unsafe_share: None,
        finished: Vec::new(),
        all_finished: false,
        timing: Timing {
            collect_s: 1.0,
            train_s: 10.0 * f64::from(it),
            fisher_s: 0.5,
            eval_s: 2.0,
            collect_shared: false,
        },
    }
}

/// SafeDAGGER: iterations 1-3, finishing everything at 3 (it stops there). EWC-SD:
/// iterations 1 and 3 only (2 missing, as in a partial or hand-edited file). Naive: in
/// the list of algorithms but without a single iteration.
fn results() -> Results {
    let sd = Algorithm::Safedagger;
    let ewc = Algorithm::EwcSd;
    let mut runs = Vec::new();
    for a in [sd, ewc, Algorithm::Naive] {
        for r in 1..=2 {
            runs.push(run(a, 0, 0, r, 300.0));
            runs.push(run(a, 0, 1, r, 100.0));
        }
    }
    for (it, d_train, d_test) in [(1, 1000.0, 200.0), (2, 1000.0, 400.0), (3, 1000.0, 500.0)] {
        for r in 1..=2 {
            runs.push(run(sd, it, 0, r, d_train));
            runs.push(run(sd, it, 1, r, d_test));
        }
    }
    for it in [1, 3] {
        for r in 1..=2 {
            runs.push(run(ewc, it, 0, r, 700.0));
            runs.push(run(ewc, it, 1, r, 250.0 * f64::from(r)));
        }
    }
    Results {
        format: "lanekeep-experiment-results/1".into(),
        name: "hand-made".into(),
        seed: 9,
        adapter: "test".into(),
        algorithms: vec![sd, ewc, Algorithm::Naive],
        tracks: vec!["train1".into(), "test".into()],
        extra_tracks: Vec::new(),
        base: None,
        runs,
        iterations: vec![
            iteration(sd, 1, 450),
            iteration(sd, 2, 430),
            iteration(sd, 3, 410),
            iteration(ewc, 1, 440),
            iteration(ewc, 3, 460),
        ],
        stopped: vec![(sd, "all_finished".into())],
    }
}

#[test]
fn distance_tables_have_a_row_per_iteration_and_run() {
    let r = results();
    let t = distance_table(&r, Algorithm::Safedagger);
    let lines: Vec<&str> = t.csv.lines().collect();
    assert_eq!(
        lines[0],
        "iteration,run,train1_distance_m,train1_finished,test_distance_m,test_finished"
    );
    // Base (2 runs) + 3 iterations x 2 runs.
    assert_eq!(lines.len(), 1 + 8);
    assert_eq!(lines[1], "0,1,300.0,no,100.0,no");
    assert_eq!(lines[8], "3,2,1000.0,yes,500.0,yes");
    assert!(
        t.markdown
            .contains("| 0 (base) | 1 | 300.0 | no | 100.0 | no |")
    );
    assert!(t.markdown.starts_with("## SafeDAGGER"));
    // The missing iteration 2 of EWC-SD has no rows.
    let e = distance_table(&r, Algorithm::EwcSd);
    assert!(!e.csv.lines().any(|l| l.starts_with("2,")));
    assert!(e.csv.contains("3,2,700.0,no,500.0,yes"));
    // An algorithm with no iterations still has its base rows.
    assert_eq!(distance_table(&r, Algorithm::Naive).csv.lines().count(), 3);
}

#[test]
fn mse_and_samples_tables_mark_what_was_not_run() {
    let r = results();
    let m = mse_table(&r);
    assert!(
        m.markdown.contains("| 2 | 0.00200 / 0.02000 | N/A | N/A |"),
        "{}",
        m.markdown
    );
    assert!(
        m.markdown
            .contains("| 3 | 0.00300 / 0.03000 | 0.00300 / 0.03000 | N/A |")
    );
    let header = m.csv.lines().next().unwrap();
    assert!(header.starts_with("iteration,safedagger_validation_mse,safedagger_previous_data_mse"));
    assert!(
        m.csv
            .lines()
            .nth(2)
            .unwrap()
            .starts_with("2,0.002000,0.020000,")
    );
    let s = samples_table(&r);
    assert!(s.markdown.contains("| 1 | 450 | 440 | N/A |"));
    assert!(s.markdown.contains("| 2 | 430 | N/A | N/A |"));
    // Means over the iterations each algorithm ran.
    assert!(
        s.markdown.contains("| Mean | 430.0 | 450.0 | N/A |"),
        "{}",
        s.markdown
    );
    assert!(s.csv.contains("\nMean,430.0,450.0,\n"));
}

#[test]
fn cost_and_takeover_tables() {
    let r = results();
    let c = cost_table(&r);
    assert_eq!(c.csv.lines().count(), 1 + 5);
    assert!(
        c.csv
            .contains("safedagger,3,400,28,30.000,0.500,1.000,2.000,300,11881200,0,false")
    );
    assert!(
        c.markdown
            .contains("| SafeDAGGER | 3 | 400 | 28 | 30.0 | 0.50 |")
    );
    assert!(!c.markdown.contains("(shared)"), "{}", c.markdown);
    // Iteration 1's shared collection is marked, and the note says it ran once.
    let mut shared = r.clone();
    for x in shared.iterations.iter_mut().filter(|x| x.iteration == 1) {
        x.timing.collect_shared = true;
    }
    let c = cost_table(&shared);
    assert!(
        c.markdown
            .contains("| SafeDAGGER | 1 | 400 | 28 | 10.0 | 0.50 | 1.0 (shared) |"),
        "{}",
        c.markdown
    );
    assert!(c.markdown.contains("collected once"), "{}", c.markdown);
    assert!(
        c.csv
            .contains("safedagger,1,400,28,10.000,0.500,1.000,2.000,")
    );
    assert!(
        c.csv.lines().nth(1).unwrap().ends_with(",true"),
        "{}",
        c.csv
    );
    let t = takeover_table(&r).unwrap();
    assert!(
        t.markdown.contains("| EWC-SD | 3 | 3 / 3 | 3 / 3 |"),
        "{}",
        t.markdown
    );
    let mut none = r.clone();
    for x in &mut none.runs {
        x.takeovers = None;
    }
    assert!(takeover_table(&none).is_none());
}

#[test]
fn completion_is_the_mean_test_progress_per_iteration() {
    let r = results();
    let c = completion(&r);
    assert_eq!(c[0].0, Algorithm::Safedagger);
    assert_eq!(c[0].1, vec![(0, 20.0), (1, 40.0), (2, 80.0), (3, 100.0)]);
    // EWC-SD: runs at 250 m and 500 m of 500 m.
    assert_eq!(c[1].1, vec![(0, 20.0), (1, 75.0), (3, 75.0)]);
    assert_eq!(c[2].1, vec![(0, 20.0)]);
    let t = completion_table(&r);
    assert!(
        t.markdown.contains("| 2 | 80 % | N/A | N/A |"),
        "{}",
        t.markdown
    );
    assert_eq!(first_all_finished(&r, Algorithm::Safedagger), Some(3));
    assert_eq!(first_all_finished(&r, Algorithm::EwcSd), None);
    let s = summary_md(&r, None, true, &[]);
    assert!(s.contains("| SafeDAGGER | 3 | 3 | 2/2 finished |"), "{s}");
    assert!(s.contains("| EWC-SD | none | 3 | 1/2 finished |"), "{s}");
    assert!(s.contains("](completion.png)") && s.contains("takeovers.md"));
}

#[test]
fn charts_are_written_as_png_and_svg() {
    let r = results();
    let dir = std::env::temp_dir().join(format!("lanekeep-charts-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (fig, cost) = figure_panels(&r);
    assert_eq!(fig.series.len(), 3);
    assert_eq!(cost.len(), 2);
    let png = dir.join("completion.png");
    write_chart(std::slice::from_ref(&fig), 900, 560, &png).unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 900);
    let img = image::load_from_memory(&bytes).unwrap().to_rgb8();
    // Not a blank canvas: the lines put colour on it.
    let coloured = img
        .pixels()
        .filter(|p| {
            let [r, g, b] = p.0;
            r.max(g).max(b) - r.min(g).min(b) > 60
        })
        .count();
    assert!(coloured > 500, "{coloured} coloured pixels");
    let svg = dir.join("cost.svg");
    write_chart(&cost, 700, 480, &svg).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg") && text.contains("Training time per iteration"));
    assert!(text.contains("SafeDAGGER") && text.contains("iteration"));
    let bad = write_chart(&cost, 700, 480, &dir.join("x.gif")).unwrap_err();
    assert!(bad.to_string().contains("x.gif"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn extra_tracks_get_their_own_columns_and_do_not_decide_finishing() {
    let mut r = results();
    r.extra_tracks = vec!["bonus".into()];
    // SafeDAGGER fails the extra track at iteration 3, where it finished everything else.
    for run_no in 1..=2 {
        let mut x = run(Algorithm::Safedagger, 3, 0, run_no, 10.0);
        x.track = "bonus".into();
        x.extra_track = true;
        r.runs.push(x);
    }
    let t = distance_table(&r, Algorithm::Safedagger);
    assert!(
        t.csv
            .lines()
            .next()
            .unwrap()
            .ends_with("test_distance_m,test_finished,extra_bonus_distance_m,extra_bonus_finished"),
        "{}",
        t.csv
    );
    assert!(
        t.csv.contains("3,1,1000.0,yes,500.0,yes,10.0,no"),
        "{}",
        t.csv
    );
    assert!(t.markdown.contains("extra: bonus distance (m)"));
    assert_eq!(
        lanekeep_report::experiment::first_all_finished(&r, Algorithm::Safedagger),
        Some(3)
    );
}

#[test]
fn the_fidelity_report_puts_the_thesis_beside_the_experiment() {
    let r = results();
    let md = lanekeep_report::fidelity::fidelity_md(&r, None);
    // SafeDAGGER: the thesis finished everything at iteration 4, this one at 3.
    assert!(md.contains("| SafeDAGGER | 4 | 3 |"), "{md}");
    // Iteration 3 side by side: the thesis's failures at 204 m, its MSE and samples, and
    // ours (no failure, 100 %).
    assert!(
        md.contains("| 3 | 11 % | 100 % | 204.4, 204.5, 204.4 | - | 0.00247 | 0.00300 / 0.03000 | 430 | 410 |"),
        "{md}"
    );
    // EWC-SD's ten iterations are listed although this experiment ran three.
    assert!(md.contains("| 10 | 87 % | N/A |"), "{md}");
    // Naive is in the list but ran nothing: its thesis rows are there, ours N/A.
    assert!(md.contains("## Naive (thesis table 4.1)"));
    assert!(md.contains("config.toml could not be read"));
    // With its config, the report says who the expert was: the human-like driver of the
    // presets, or pure pursuit in the clean variant.
    let tiny = lanekeep_imitation::experiment::ExperimentConfig::preset(
        "tiny",
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."),
    )
    .unwrap();
    let md = lanekeep_report::fidelity::fidelity_md(&r, Some(&tiny));
    assert!(
        md.contains("the human-like joystick driver (reaction 0.15 s"),
        "{md}"
    );
    let md = lanekeep_report::fidelity::fidelity_md(&r, Some(&tiny.clean()));
    assert!(md.contains("the bare pure-pursuit controller"), "{md}");
}
