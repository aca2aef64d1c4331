//! Regression: the tiny experiment (assets/experiments/tiny.toml, every algorithm on the
//! short fixture tracks) against its committed distance-driven tables in
//! tests/golden/tiny/, one folder per platform it was blessed on.
//!
//! Exact when the platform (CPU vector extensions and L1 data cache, render adapter and
//! its driver's release) has a set there (its `platform.txt`): same config, same seed,
//! same bits. On another platform the frames and candle's kernels differ in their last
//! bits, and the closed loop amplifies that into different data, models and runs:
//! measured on this preset, GL llvmpipe instead of Vulkan lavapipe changed 48 of 54
//! distance cells, by up to 110 m on 120-210 m tracks, and flipped 4 finished cells; AVX-512
//! kernels instead of AVX2 changed every table. No numeric tolerance separates that from
//! a real regression, so on a platform with no set the test checks the tables' shape
//! (iterations, runs, tracks) against any set and that every distance lies within the
//! track, and says that it did so.
//!
//! Re-bless deliberately, after a change that is meant to move the results:
//! `LANEKEEP_BLESS=1 cargo test --test tests regression::` (review the diff of tests/golden/).
//! Where this platform's tables moved, that removes the other platforms' sets, which
//! are stale and cannot be re-blessed from here. `LANEKEEP_BLESS=add` adds this
//! platform's set to a tree whose results did not move and keeps the others
//! (`lanekeep_report::golden_set`).

use std::path::PathBuf;
use std::process::Command;

use lanekeep_report::golden::{Tolerance, compare_csv, platform};
use lanekeep_report::golden_set::{Bless, GoldenSets};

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
    let sets = GoldenSets::new(repo().join("tests/golden/tiny"));
    let names: Vec<String> = results
        .algorithms
        .iter()
        .map(|a| format!("distance-{}.csv", a.as_str()))
        .collect();
    if let Some(value) = std::env::var_os("LANEKEEP_BLESS") {
        let mode = Bless::from_env_value(&value.to_string_lossy());
        let tables: Vec<(String, String)> = names
            .iter()
            .map(|n| {
                (
                    n.clone(),
                    std::fs::read_to_string(out.join("report").join(n)).unwrap(),
                )
            })
            .collect();
        let blessed = sets.bless(&here, &tables, mode).unwrap();
        eprintln!(
            "blessed {} tables into {} ({})",
            names.len(),
            blessed.set.dir.display(),
            if blessed.moved { "moved" } else { "unchanged" }
        );
        for gone in &blessed.removed {
            eprintln!(
                "removed the stale set of platform {} ({}): this platform's results moved",
                gone.platform,
                gone.dir.display()
            );
        }
        let _ = std::fs::remove_dir_all(&out);
        return;
    }
    let (set, tol) = match sets.find(&here).unwrap() {
        Some(set) => (set, Tolerance::Exact),
        None => {
            let all = sets.list().unwrap();
            eprintln!(
                "no golden set for this platform ({here}; sets: {}): comparing the tables' shape only",
                all.iter()
                    .map(|s| s.platform.as_str())
                    .collect::<Vec<_>>()
                    .join(" | ")
            );
            let set = all
                .into_iter()
                .next()
                .expect("tests/golden/tiny/ has no golden set (bless with LANEKEEP_BLESS=1)");
            (
                set,
                Tolerance::Loose {
                    distance_m: f64::INFINITY,
                },
            )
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
        let want = set.table(n).unwrap_or_else(|e| panic!("{e}"));
        let got = std::fs::read_to_string(out.join("report").join(n)).unwrap();
        for d in compare_csv(&want, &got, tol) {
            report.push_str(&format!("{n}: {d}\n"));
        }
    }
    assert!(
        report.is_empty(),
        "distance tables differ from {} ({tol:?}):\n{report}\
         If the change is intended, re-bless with LANEKEEP_BLESS=1 cargo test --test tests regression::",
        set.dir.display()
    );
    let _ = std::fs::remove_dir_all(&out);
}
