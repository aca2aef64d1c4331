//! `lanekeep sweep` end to end: a tiny sweep (2 seeds x 2 algorithms x 2 EWC strengths on
//! the tiny preset, so that base models are shared) gives the same cells, bit for bit but
//! for wall times, run alone, run here with two jobs at a time, killed and run again, and
//! submitted to a real Slurm as job arrays.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::common::{fails, lanekeep, ok, spawn, tmp};

const SWEEP: &str = r#"
name = "tiny-lambda"
preset = "tiny"
seeds = [7, 8]
algorithms = ["naive", "ewc_sd"]

[grid]
ewc.lambda = [5000, 500]
"#;

/// A cell's results.json without what depends on the clock.
fn results(cell: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(cell.join("results.json"))
        .unwrap_or_else(|e| panic!("{}: {e}", cell.display()));
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for it in v["iterations"].as_array_mut().unwrap() {
        it.as_object_mut().unwrap().remove("timing");
    }
    let base = v["base"].as_object_mut().unwrap();
    for k in ["train_s", "record_s", "fisher_s", "eval_s"] {
        base.remove(k);
    }
    v
}

fn cells(sweep: &Path) -> Vec<PathBuf> {
    let plan: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sweep.join("sweep.json")).unwrap()).unwrap();
    plan["cells"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| sweep.join(c["dir"].as_str().unwrap()))
        .collect()
}

fn same_cells(a: &Path, b: &Path, how: &str) {
    let (ca, cb) = (cells(a), cells(b));
    assert_eq!(ca.len(), cb.len());
    for (x, y) in ca.iter().zip(&cb) {
        assert_eq!(results(x), results(y), "{} differs {how}", y.display());
    }
}

fn plan(root: &Path, name: &str) -> PathBuf {
    let file = root.join("tiny-lambda.toml");
    if !file.is_file() {
        std::fs::write(&file, SWEEP).unwrap();
    }
    let dir = root.join(name);
    let out = ok(&[
        "sweep",
        "plan",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.contains("4 cells, 2 base model(s), 10 jobs"), "{out}");
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn a_sweep_gives_the_same_cells_alone_here_killed_and_on_slurm() {
    let root = tmp("sweep");

    // Here, two jobs at a time.
    let local = plan(&root, "local");
    let out = ok(&["sweep", "run", s(&local), "--jobs", "2"]);
    assert!(
        out.contains("10 jobs ran") && out.contains("0 failed"),
        "{out}"
    );
    let status = ok(&["sweep", "status", s(&local)]);
    assert!(status.contains("10 jobs: 10 done"), "{status}");
    let summary = std::fs::read_to_string(local.join("report/summary.md")).unwrap();
    assert!(
        summary.contains("All 8 cell-algorithm runs have finished"),
        "{summary}"
    );
    assert!(summary.contains("Sensitivity to `ewc.lambda`"), "{summary}");
    // Running it again finds nothing to do and changes nothing.
    let again = ok(&["sweep", "run", s(&local)]);
    assert!(
        again.contains("0 jobs ran, 10 were already done"),
        "{again}"
    );

    // Each cell is the experiment its config.toml describes, run alone: the cell that
    // built its base model and one that was given it by another cell alike.
    let cs = cells(&local);
    assert!(cs[2].to_string_lossy().contains("ewc.lambda=500"));
    for k in [0, 2] {
        let alone = root.join(format!("alone-{k}"));
        let config = cs[k].join("config.toml");
        ok(&["experiment", "--config", s(&config), "--out", s(&alone)]);
        assert_eq!(
            results(&alone),
            results(&cs[k]),
            "cell {k} differs from its experiment run alone"
        );
    }
    // The two EWC strengths did drive differently (or the axis would test nothing).
    assert_ne!(results(&cs[0])["runs"], results(&cs[2])["runs"]);

    // Killed in the middle, then run again.
    let killed = plan(&root, "killed");
    // An algorithm job before its base model: a clear refusal, shown as failed.
    let e = fails(&["sweep", "job", s(&killed), "--job", "5"]);
    assert!(e.contains("not complete") && e.contains("base"), "{e}");
    let status = ok(&["sweep", "status", s(&killed)]);
    assert!(status.contains("1 failed"), "{status}");
    let mut child = spawn(&["sweep", "run", s(&killed), "--jobs", "2"]);
    let t0 = Instant::now();
    loop {
        let saved = cells(&killed)
            .iter()
            .filter(|c| c.join("algorithms/ewc_sd/state.json").is_file())
            .count();
        if saved >= 1 {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(600),
            "the sweep saved nothing in 10 min"
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "the sweep ended before it was killed"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let status = ok(&["sweep", "status", s(&killed)]);
    assert!(
        !status.contains("10 done"),
        "killed too late to test anything: {status}"
    );
    let out = ok(&["sweep", "run", s(&killed), "--jobs", "1"]);
    assert!(out.contains("0 failed"), "{out}");
    same_cells(&local, &killed, "after a kill and a rerun");

    // A real Slurm: two job arrays, the algorithms after the base models. It needs
    // sbatch and a controller that answers (sinfo fails without one).
    let runs = |program: &str, arg: &str| {
        std::process::Command::new(program)
            .arg(arg)
            .output()
            .is_ok_and(|o| o.status.success())
    };
    let missing = if !runs("sbatch", "--version") {
        Some(
            "sbatch is not installed (.ci/run installs Slurm and starts a one-node cluster with .ci/slurm.sh)",
        )
    } else if !runs("sinfo", "-h") {
        Some(
            "no Slurm controller answers (sinfo failed; `.ci/slurm.sh start` starts a one-node cluster, as root)",
        )
    } else {
        None
    };
    if let Some(why) = missing {
        assert!(
            std::env::var_os("LANEKEEP_REQUIRE_SLURM").is_none(),
            "LANEKEEP_REQUIRE_SLURM is set but {why}"
        );
        eprintln!("SKIPPED the Slurm part of this test: {why}");
        let _ = std::fs::remove_dir_all(&root);
        return;
    }
    let slurm = plan(&root, "slurm");
    let dry = ok(&["sweep", "submit", s(&slurm), "--slurm", "--dry-run"]);
    assert!(
        dry.contains("#SBATCH --array=0-1") && dry.contains("#SBATCH --array=2-9"),
        "{dry}"
    );
    assert!(
        !slurm.join("slurm/submitted.json").exists(),
        "a dry run submits nothing"
    );
    let out = ok(&[
        "sweep",
        "submit",
        s(&slurm),
        "--slurm",
        "--cpus-per-task",
        "1",
        "--time",
        "20",
    ]);
    assert!(
        out.contains("submitted base array") && out.contains("submitted algorithms array"),
        "{out}"
    );
    let t0 = Instant::now();
    loop {
        let status = ok(&["sweep", "status", s(&slurm)]);
        if status.contains("10 jobs: 10 done") {
            break;
        }
        assert!(!status.contains("failed"), "a Slurm task failed: {status}");
        assert!(
            t0.elapsed() < Duration::from_secs(900),
            "the Slurm sweep did not finish in 15 min: {status}\n{}",
            String::from_utf8_lossy(&lanekeep(&["sweep", "status", s(&slurm), "--all"]).stdout)
        );
        std::thread::sleep(Duration::from_secs(2));
    }
    same_cells(&local, &slurm, "on Slurm");
    // Everything done: a resubmission submits nothing.
    let out = ok(&["sweep", "submit", s(&slurm), "--slurm"]);
    assert!(out.contains("nothing to submit"), "{out}");
    // Four sweeps and two experiments: about 0.5 GB.
    let _ = std::fs::remove_dir_all(&root);
}
