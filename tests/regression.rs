//! Regression: the tiny experiment (assets/experiments/tiny.toml, every algorithm on the
//! short fixture tracks) against its committed distance-driven tables in
//! tests/golden/tiny/.
//!
//! Exact when the platform (CPU vector extensions and L1 data cache, render adapter and
//! its driver's release) is the one recorded in tests/golden/tiny/platform.txt: same
//! config, same seed, same bits. On another platform the frames and candle's kernels
//! differ in their last bits, and the closed loop amplifies that into different data,
//! models and runs: measured on this preset, GL llvmpipe instead of Vulkan lavapipe
//! changed 48 of 54 distance cells, by up to 110 m on 120-210 m tracks, and flipped 4
//! finished cells. No numeric tolerance separates that from a real regression, so on a
//! foreign platform the test checks the tables' shape (iterations, runs, tracks) and
//! that every distance lies within the track, and says that it did so.
//!
//! Re-bless deliberately, after a change that is meant to move the results:
//! `LANEKEEP_BLESS=1 cargo test --test regression` (review the diff of tests/golden/).

use std::path::PathBuf;
use std::process::Command;

use lanekeep_report::golden::{Tolerance, compare_csv, platform};

/// The tracks' lengths bound a distance: a run stops at its target, and the odometer
/// exceeds the route only by the car's weaving (a few per cent; 10 % allowed).
fn max_distance(track_length_m: f64) -> f64 {
    1.1 * track_length_m + 5.0
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn tiny_experiment_distance_tables_match_the_goldens() {
    let out = std::env::temp_dir().join(format!("lanekeep-golden-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let run = Command::new(env!("CARGO_BIN_EXE_lanekeep"))
        .args(["experiment", "--preset", "tiny", "--out"])
        .arg(&out)
        .current_dir(repo())
        .output()
        .expect("run lanekeep");
    assert!(
        run.status.success(),
        "lanekeep experiment failed:\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let results = lanekeep_report::load_results(&out).unwrap();
    let here = platform(&lanekeep_policy::numerics::describe(), &results.adapter);
    let golden = repo().join("tests/golden/tiny");
    let names: Vec<String> = results
        .algorithms
        .iter()
        .map(|a| format!("distance-{}.csv", a.as_str()))
        .collect();
    if std::env::var_os("LANEKEEP_BLESS").is_some() {
        std::fs::create_dir_all(&golden).unwrap();
        for n in &names {
            std::fs::copy(out.join("report").join(n), golden.join(n)).unwrap();
        }
        std::fs::write(golden.join("platform.txt"), format!("{here}\n")).unwrap();
        eprintln!("blessed {} tables into {}", names.len(), golden.display());
        let _ = std::fs::remove_dir_all(&out);
        return;
    }
    let recorded = std::fs::read_to_string(golden.join("platform.txt"))
        .expect("tests/golden/tiny/platform.txt (bless with LANEKEEP_BLESS=1)");
    let tol = if recorded.trim() == here {
        Tolerance::Exact
    } else {
        eprintln!(
            "platform differs from the goldens' ({} vs {here}): comparing the tables' shape only",
            recorded.trim()
        );
        Tolerance::Loose {
            distance_m: f64::INFINITY,
        }
    };
    for r in &results.runs {
        assert!(
            r.distance_m >= 0.0 && r.distance_m <= max_distance(r.track_length_m),
            "{:?} iteration {} {} run {}: {} m on a {} m track",
            r.algorithm,
            r.iteration,
            r.track,
            r.run,
            r.distance_m,
            r.track_length_m
        );
    }
    let mut report = String::new();
    for n in &names {
        let want = std::fs::read_to_string(golden.join(n))
            .unwrap_or_else(|e| panic!("tests/golden/tiny/{n}: {e} (bless with LANEKEEP_BLESS=1)"));
        let got = std::fs::read_to_string(out.join("report").join(n)).unwrap();
        for d in compare_csv(&want, &got, tol) {
            report.push_str(&format!("{n}: {d}\n"));
        }
    }
    assert!(
        report.is_empty(),
        "distance tables differ from tests/golden/tiny ({tol:?}):\n{report}\
         If the change is intended, re-bless with LANEKEEP_BLESS=1 cargo test --test regression"
    );
    let _ = std::fs::remove_dir_all(&out);
}
