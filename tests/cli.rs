//! End-to-end tests of the `lanekeep` binary.

use std::path::Path;
use std::process::Output;

use crate::common::{lanekeep, ok, spawn, tmp};

fn drive(out: &Path, jobs: &str) -> serde_json::Value {
    let o = out.to_str().unwrap();
    let stdout = ok(&[
        "drive",
        "--driver",
        "expert",
        "--track",
        "tests/fixtures/short_curves.toml",
        "--track",
        "tests/fixtures/short_straight.toml",
        "--runs",
        "2",
        "--seed",
        "20180423",
        "--jobs",
        jobs,
        "--out",
        o,
    ]);
    assert!(
        stdout.contains("| Run 1 |") && stdout.contains("short_curves distance driven (m)"),
        "{stdout}"
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("runs.json")).unwrap()).unwrap()
}

#[test]
fn drive_writes_runs_json_trajectories_and_maps() {
    let out = tmp("drive");
    let runs = drive(&out, "1");
    let runs = runs.as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for (i, r) in runs.iter().enumerate() {
        let track = if i < 2 {
            "short_curves"
        } else {
            "short_straight"
        };
        assert_eq!(r["track"], track);
        assert_eq!(r["run"], (i % 2 + 1) as u64);
        assert!(r["seed"].as_u64().is_some());
        assert_eq!(r["finished"], true);
        assert_eq!(r["end"], "finished");
        for key in ["distance_m", "progress_m", "max_abs_lateral_m"] {
            assert!(r[key].as_f64().unwrap() >= 0.0, "{key}");
        }
        // The human-like expert (the default) wanders, but its body stays in its lane.
        assert!(r["max_abs_lateral_m"].as_f64().unwrap() < 0.85);
        let csv =
            std::fs::read_to_string(out.join(format!("trajectories/{track}-run{}.csv", i % 2 + 1)))
                .unwrap();
        assert!(csv.starts_with("t_s,x_m,y_m,"));
        assert!(csv.lines().count() > 100);
    }
    // Different runs got different seeds.
    assert_ne!(runs[0]["seed"], runs[1]["seed"]);
    for t in ["short_curves", "short_straight"] {
        let png = std::fs::read(out.join(format!("map-{t}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    }
    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("config.json")).unwrap()).unwrap();
    assert_eq!(cfg["seed"], 20180423);
    assert_eq!(cfg["sim"]["speed_kmh"], 20.0);
    assert_eq!(cfg["expert"]["kind"], "human");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn parallel_and_serial_runs_give_identical_results() {
    let (a, b) = (tmp("serial"), tmp("parallel"));
    drive(&a, "1");
    drive(&b, "2");
    for f in [
        "runs.json",
        "trajectories/short_curves-run2.csv",
        "trajectories/short_straight-run1.csv",
    ] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn track_info_json_has_length_and_min_radius() {
    let v: serde_json::Value =
        serde_json::from_str(&ok(&["track", "info", "tracks/test.toml", "--json"])).unwrap();
    assert!((v["length_m"].as_f64().unwrap() - 1939.0).abs() < 1.0);
    assert!((v["min_radius_m"].as_f64().unwrap() - 22.0).abs() < 1e-9);
    let v: serde_json::Value = serde_json::from_str(&ok(&[
        "track",
        "info",
        "tracks/train1.toml",
        "tracks/train2.toml",
        "--json",
    ]))
    .unwrap();
    assert_eq!(v.as_array().unwrap().len(), 2);
    let text = ok(&["track", "info", "tracks/train2.toml"]);
    assert!(text.contains("length            1448.0 m"), "{text}");
}

#[test]
fn track_map_writes_an_image_of_the_right_shape() {
    let out = tmp("map");
    let png = out.join("map.png");
    ok(&[
        "track",
        "map",
        "tracks/train1.toml",
        "--out",
        png.to_str().unwrap(),
        "--width",
        "800",
    ]);
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // IHDR width is bytes 16..20.
    assert_eq!(u32::from_be_bytes(bytes[16..20].try_into().unwrap()), 800);
    let svg = out.join("map.svg");
    ok(&[
        "track",
        "map",
        "tracks/train1.toml",
        "--out",
        svg.to_str().unwrap(),
    ]);
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    let bad = lanekeep(&[
        "track",
        "map",
        "tracks/train1.toml",
        "--out",
        out.join("m.gif").to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("use .png or .svg"));
    let _ = std::fs::remove_dir_all(&out);
}

fn drive_with_sim_config(cfg: &Path, out: &Path) -> Output {
    lanekeep(&[
        "drive",
        "--track",
        "tests/fixtures/short_straight.toml",
        "--sim-config",
        cfg.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

#[test]
fn bad_input_fails_with_a_message_naming_the_file() {
    let dir = tmp("bad");
    let bad = dir.join("broken.toml");
    std::fs::write(&bad, "[[element]]\ntype = \"straight\"\nlength_m = -1.0\n").unwrap();
    let out = lanekeep(&["track", "info", bad.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("broken.toml") && err.contains("element #1") && err.contains("positive"),
        "{err}"
    );

    let out = lanekeep(&[
        "drive",
        "--track",
        "tracks/nope.toml",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("tracks/nope.toml"));

    let cfg = dir.join("sim.toml");
    std::fs::write(&cfg, "decision_hz = 7\n").unwrap();
    let out = drive_with_sim_config(&cfg, &dir.join("o"));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("sim.toml") && err.contains("decision_hz"),
        "{err}"
    );
    std::fs::write(&cfg, "speed_kmh = 20.0\ncolour = 1\n").unwrap();
    let out = drive_with_sim_config(&cfg, &dir.join("o"));
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("colour"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn help_explains_the_commands() {
    let h = ok(&["--help"]);
    for cmd in ["track", "drive", "bench", "experiment"] {
        assert!(h.contains(cmd), "{h}");
    }
    let h = ok(&["drive", "--help"]);
    assert!(
        h.contains("--seed") && h.contains("--runs") && h.contains("--jobs"),
        "{h}"
    );
    let h = ok(&["experiment", "--help"]);
    for flag in ["--preset", "--config", "--resume", "--out", "--jobs"] {
        assert!(h.contains(flag), "{h}");
    }
}

#[test]
fn record_then_inspect_and_export_a_dataset() {
    let dir = tmp("record");
    let ds = dir.join("ds");
    let d = ds.to_str().unwrap();
    let out = ok(&[
        "record",
        "--track",
        "tests/fixtures/short_straight.toml",
        "--samples",
        "30",
        "--seed",
        "3",
        "--out",
        d,
    ]);
    assert!(out.contains("recorded 30 samples"), "{out}");
    ok(&[
        "record",
        "--track",
        "tests/fixtures/short_curves.toml",
        "--samples",
        "12",
        "--iteration",
        "1",
        "--out",
        d,
    ]);
    let info: serde_json::Value =
        serde_json::from_str(&ok(&["dataset", "info", d, "--json"])).unwrap();
    assert_eq!(info["samples"], 42);
    assert_eq!(info["per_track"]["short_straight"], 30);
    assert_eq!(info["per_track"]["short_curves"], 12);
    let png_dir = dir.join("png");
    ok(&[
        "dataset",
        "export",
        d,
        "--out",
        png_dir.to_str().unwrap(),
        "--every",
        "10",
    ]);
    let pngs = std::fs::read_dir(&png_dir)
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".png")
        })
        .count();
    assert_eq!(pngs, 5);
    assert!(png_dir.join("labels.csv").exists());
    // A corrupt dataset is refused with the file named.
    let chunk = ds.join("frames-00000.bin");
    let mut bytes = std::fs::read(&chunk).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&chunk, bytes).unwrap();
    let bad = lanekeep(&["dataset", "info", d]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("frames-00000.bin") && err.contains("truncated"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn render_and_drive_frames_write_pngs() {
    let dir = tmp("render");
    let o = dir.join("r");
    let out = ok(&[
        "render",
        "--track",
        "tracks/test.toml",
        "--at",
        "204",
        "--offset",
        "-0.3",
        "--heading",
        "2",
        "--out",
        o.to_str().unwrap(),
    ]);
    assert!(out.contains("mean abs difference"), "{out}");
    let size = |p: &Path| {
        let b = std::fs::read(p).unwrap();
        (
            u32::from_be_bytes(b[16..20].try_into().unwrap()),
            u32::from_be_bytes(b[20..24].try_into().unwrap()),
        )
    };
    assert_eq!(size(&o.join("frame.png")), (800, 600));
    assert_eq!(size(&o.join("input.png")), (200, 66));
    let bad = lanekeep(&[
        "render",
        "--track",
        "tracks/test.toml",
        "--at",
        "5000",
        "--out",
        o.to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("outside the route"));

    let frames = dir.join("frames");
    ok(&[
        "drive",
        "--track",
        "tests/fixtures/short_straight.toml",
        "--runs",
        "1",
        "--out",
        dir.join("d").to_str().unwrap(),
        "--frames",
        frames.to_str().unwrap(),
        "--full-frames-every",
        "50",
    ]);
    let run = frames.join("short_straight-run1");
    assert_eq!(size(&run.join("input-00000.png")), (200, 66));
    assert_eq!(size(&run.join("frame-00050.png")), (800, 600));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn train_a_policy_on_a_recorded_dataset() {
    let dir = tmp("train");
    let ds = dir.join("ds");
    ok(&[
        "record",
        "--track",
        "tests/fixtures/short_curves.toml",
        "--samples",
        "60",
        "--out",
        ds.to_str().unwrap(),
    ]);
    let model = dir.join("models/base");
    let out = ok(&[
        "train",
        "--dataset",
        ds.to_str().unwrap(),
        "--epochs",
        "2",
        "--seed",
        "5",
        "--out",
        model.to_str().unwrap(),
    ]);
    assert!(
        out.contains("trained on 54 examples (6 held out) for 2 epochs"),
        "{out}"
    );
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("models/base.json")).unwrap())
            .unwrap();
    assert_eq!(meta["parameter_count"], 484_091);
    assert_eq!(meta["info"]["examples"], 60);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("models/base.train.json")).unwrap())
            .unwrap();
    assert_eq!(report["validation_mse"].as_array().unwrap().len(), 2);
    assert!(dir.join("models/base.safetensors").exists());
    // The trained policy drives from the camera.
    let drive_out = dir.join("eval");
    ok(&[
        "drive",
        "--driver",
        "policy",
        "--model",
        model.to_str().unwrap(),
        "--track",
        "tests/fixtures/short_straight.toml",
        "--runs",
        "1",
        "--out",
        drive_out.to_str().unwrap(),
    ]);
    let runs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(drive_out.join("runs.json")).unwrap())
            .unwrap();
    assert_eq!(runs[0]["driver"], "policy");
    assert!(runs[0]["distance_m"].as_f64().unwrap() > 1.0);
    let no_model = lanekeep(&[
        "drive",
        "--driver",
        "policy",
        "--out",
        drive_out.to_str().unwrap(),
    ]);
    assert!(!no_model.status.success());
    assert!(String::from_utf8_lossy(&no_model.stderr).contains("--model"));
    // The network's output for every frame: one frame per call, as the closed loop sees
    // it, repeatably; batched calls agree to float32 round-off.
    let pred = dir.join("pred.csv");
    let m = model.to_str().unwrap();
    let predict = |out: &Path, batch: &str| {
        ok(&[
            "predict",
            "--model",
            m,
            "--dataset",
            ds.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--batch",
            batch,
        ]);
        let text = std::fs::read_to_string(out).unwrap();
        let lines: Vec<String> = text.lines().map(String::from).collect();
        assert_eq!(lines.len(), 61);
        assert!(
            lines[0].starts_with("index,label,prediction,"),
            "{}",
            lines[0]
        );
        let p: Vec<f64> = lines[1..]
            .iter()
            .map(|l| l.split(',').nth(2).unwrap().parse().unwrap())
            .collect();
        (text, p)
    };
    let (text, preds) = predict(&pred, "1");
    assert_eq!(predict(&dir.join("again.csv"), "1").0, text);
    let (_, batched) = predict(&dir.join("pred7.csv"), "7");
    assert!(
        preds
            .iter()
            .zip(&batched)
            .all(|(a, b)| (a - b).abs() < 1e-5)
    );
    assert!(preds.iter().all(|p| p.is_finite() && p.abs() < 5.0));
    assert!(
        preds.iter().any(|p| (p - preds[0]).abs() > 1e-6),
        "one output for all frames"
    );
    // Its output never lands inside the dataset it reads.
    let inside = lanekeep(&[
        "predict",
        "--model",
        m,
        "--dataset",
        ds.to_str().unwrap(),
        "--out",
        ds.join("p.csv").to_str().unwrap(),
    ]);
    assert!(!inside.status.success());
    assert!(String::from_utf8_lossy(&inside.stderr).contains("lies inside the input"));
    assert!(!ds.join("p.csv").exists());
    // A damaged dataset stops training before anything is written.
    std::fs::write(ds.join("labels.csv"), "index\n").unwrap();
    let bad = lanekeep(&[
        "train",
        "--dataset",
        ds.to_str().unwrap(),
        "--out",
        dir.join("m2").to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("labels.csv"));
    assert!(!dir.join("m2.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_camera_config_changes_the_view_and_bad_ones_are_refused() {
    let dir = tmp("camera");
    let cam = dir.join("cam.toml");
    std::fs::write(&cam, "pitch_deg = 12.0\nheight_m = 1.2\n").unwrap();
    let (a, b) = (dir.join("a"), dir.join("b"));
    ok(&[
        "render",
        "--track",
        "tracks/test.toml",
        "--at",
        "100",
        "--out",
        a.to_str().unwrap(),
    ]);
    ok(&[
        "render",
        "--track",
        "tracks/test.toml",
        "--at",
        "100",
        "--camera",
        cam.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
    ]);
    assert_ne!(
        std::fs::read(a.join("input.png")).unwrap(),
        std::fs::read(b.join("input.png")).unwrap()
    );
    std::fs::write(&cam, "pich = 3\n").unwrap();
    let bad = lanekeep(&[
        "render",
        "--track",
        "tracks/test.toml",
        "--at",
        "100",
        "--camera",
        cam.to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("cam.toml") && err.contains("pich"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// results.json without the wall-clock figures.
fn results_without_timing(dir: &Path) -> serde_json::Value {
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    for it in v["iterations"].as_array_mut().unwrap() {
        it.as_object_mut().unwrap().remove("timing");
    }
    for k in ["train_s", "record_s", "fisher_s", "eval_s"] {
        v["base"].as_object_mut().unwrap().remove(k);
    }
    v
}

#[test]
fn experiment_results_do_not_depend_on_the_thread_count() {
    let dir = tmp("experiment");
    let run = |name: &str, jobs: &str| {
        let out = dir.join(name);
        let stdout = ok(&[
            "experiment",
            "--preset",
            "tiny",
            "--algorithms",
            "naive,ewc_sd_rehearsal",
            "--jobs",
            jobs,
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(stdout.contains("| EWC-SD + rehearsal |"), "{stdout}");
        for f in [
            "config.toml",
            "log.txt",
            "base/model.safetensors",
            "base/data/manifest.json",
        ] {
            assert!(out.join(f).is_file(), "{f} missing");
        }
        results_without_timing(&out)
    };
    let one = run("j1", "1");
    let two = run("j2", "2");
    assert_eq!(one, two);
    assert_eq!(
        one["algorithms"],
        serde_json::json!(["naive", "ewc_sd_rehearsal"])
    );

    // A used folder is refused; resuming a folder without an experiment is an error.
    let again = lanekeep(&[
        "experiment",
        "--preset",
        "tiny",
        "--out",
        dir.join("j1").to_str().unwrap(),
    ]);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));
    let none = lanekeep(&["experiment", "--resume", dir.to_str().unwrap()]);
    assert!(!none.status.success());
    assert!(String::from_utf8_lossy(&none.stderr).contains("config.toml"));
    let bad = lanekeep(&["experiment", "--preset", "tiny", "--algorithms", "nave"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown algorithm"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn report_of_a_folder_without_results_says_so() {
    let dir = tmp("no-results");
    let out = lanekeep(&["report", dir.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("results.json") && err.contains("cannot read"),
        "{err}"
    );
    std::fs::write(dir.join("results.json"), "{\"not\": \"results\"}").unwrap();
    let out = lanekeep(&["report", dir.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("not an experiment's results.json"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn two_writers_on_one_dataset_never_both_write() {
    let dir = tmp("two-writers");
    for round in 0..8 {
        let ds = dir.join(format!("ds{round}"));
        let args = [
            "record",
            "--track",
            "tests/fixtures/short_straight.toml",
            "--samples",
            "40",
            "--out",
            ds.to_str().unwrap(),
        ];
        let (a, b) = (spawn(&args), spawn(&args));
        let outs = [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()];
        let wrote = outs.iter().filter(|o| o.status.success()).count();
        assert!(wrote >= 1, "round {round}: neither wrote");
        for o in outs.iter().filter(|o| !o.status.success()) {
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(
                err.contains("in use by another writer (process ")
                    && err.contains("lanekeep record"),
                "round {round}: {err}"
            );
        }
        // Whatever happened, the dataset is whole: every writer that ran appended its
        // 40 samples, one after the other.
        let info: serde_json::Value =
            serde_json::from_str(&ok(&["dataset", "info", ds.to_str().unwrap(), "--json"]))
                .unwrap();
        assert_eq!(info["samples"], 40 * wrote, "round {round}: {info}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_resume_while_the_run_goes_on_is_refused_and_a_killed_runs_lock_is_no_obstacle() {
    let dir = tmp("locked-experiment");
    let out = dir.join("run");
    let o = out.to_str().unwrap();
    let args = [
        "experiment",
        "--preset",
        "tiny",
        "--algorithms",
        "naive",
        "--iterations",
        "1",
        "--out",
        o,
    ];
    let first = spawn(&args);
    // Wait until it holds the folder (config.toml is written under the lock).
    let t0 = std::time::Instant::now();
    while !out.join("config.toml").is_file() {
        assert!(t0.elapsed().as_secs() < 60, "the experiment never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let pid = first.id();
    let second = lanekeep(&["experiment", "--resume", o]);
    assert!(!second.status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(
        err.contains(&format!("in use by another writer (process {pid} ")),
        "{err}"
    );
    let done = first.wait_with_output().unwrap();
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    // The folder is whole: its report can be rewritten from it.
    ok(&["report", o]);

    // Killed with -9 mid-run, its lock goes with it: a resume takes the folder and ends.
    let out2 = dir.join("killed");
    let o2 = out2.to_str().unwrap();
    let mut args2 = args;
    args2[8] = o2;
    let mut victim = spawn(&args2);
    let t0 = std::time::Instant::now();
    while !out2.join("base").is_dir() {
        assert!(t0.elapsed().as_secs() < 60, "the experiment never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    victim.kill().unwrap();
    victim.wait().unwrap();
    assert!(out2.join(lanekeep_imitation::LOCK_FILE).is_file());
    ok(&["experiment", "--resume", o2]);
    assert!(out2.join("report/summary.md").is_file());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `lanekeep bench ... --json` on a small workload: its JSON, parsed.
fn bench_json(args: &[&str]) -> serde_json::Value {
    let stdout = ok(args);
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{args:?}: {e}\n{stdout}"))
}

fn positive(v: &serde_json::Value, key: &str) -> f64 {
    let x = v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is missing or not a number: {v}"));
    assert!(x.is_finite() && x > 0.0, "{key} = {x}");
    x
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-9 * a.abs().max(b.abs()),
        "{what}: {a} != {b}"
    );
}

#[test]
fn bench_json_reports_every_documented_field_consistently() {
    // The fields that notes, the README and scripts compare across machines and binaries.
    let p = bench_json(&[
        "bench",
        "policy",
        "--steps",
        "1",
        "--repeat",
        "1",
        "--threads",
        "2",
        "--json",
    ]);
    assert_eq!(p["threads"], 2);
    assert_eq!(p["parameters"], 484_091);
    for key in [
        "train_img_per_s",
        "train_img_per_s_experiment",
        "train_img_per_s_one_thread",
        "train_img_per_s_two_lanes",
        "infer_b1_ms",
        "infer_b16_img_per_s",
        "infer_b50_img_per_s",
        "fisher_80_s",
    ] {
        positive(&p, key);
    }
    close(
        positive(&p, "train_step_ms"),
        50e3 / positive(&p, "train_img_per_s"),
        "train_step_ms",
    );
    // `lanekeep_policy::roofline::step_flops` of PilotNet.
    assert_eq!(p["train_flop_per_image"], 147_952_740.0);
    // The peak is measured only where AVX2 and FMA are (CI's machines have them); where
    // it is, the fractions are the rates times the arithmetic over it.
    if let Some(peak) = p["fma_peak_gflop_per_s"].as_f64() {
        let one = positive(&p, "fma_peak_gflop_per_s_one_thread");
        let flop = 147_952_740.0;
        close(
            positive(&p, "train_fraction_of_peak"),
            positive(&p, "train_img_per_s") * flop / (peak * 1e9),
            "train_fraction_of_peak",
        );
        close(
            positive(&p, "train_fraction_of_peak_one_thread"),
            positive(&p, "train_img_per_s_one_thread") * flop / (one * 1e9),
            "train_fraction_of_peak_one_thread",
        );
    } else {
        assert!(p["train_fraction_of_peak"].is_null(), "{p}");
    }

    let l = bench_json(&[
        "bench",
        "loop",
        "--track",
        "tests/fixtures/short_straight.toml",
        "--track",
        "tests/fixtures/short_curves.toml",
        "--runs",
        "1",
        "--repeat",
        "1",
        "--threads",
        "2",
        "--json",
    ]);
    assert_eq!(l["threads"], 2);
    assert_eq!(l["runs"], 2);
    let decisions = positive(&l, "decisions");
    let wall = positive(&l, "median_wall_s");
    let simulated = positive(&l, "simulated_s");
    close(
        positive(&l, "real_time_factor"),
        simulated / wall,
        "real_time_factor",
    );
    close(
        positive(&l, "real_time_factor_batched"),
        simulated / positive(&l, "median_wall_s_batched"),
        "real_time_factor_batched",
    );
    let per_decision = positive(&l, "ms_per_decision");
    close(
        per_decision,
        wall * 1e3 * 2.0 / decisions,
        "ms_per_decision",
    );
    // With one repeat the three parts of a decision's thread time add up to it.
    let parts = positive(&l, "infer_ms_per_decision")
        + positive(&l, "rest_ms_per_decision")
        + l["idle_ms_per_decision"].as_f64().unwrap();
    assert!(
        (parts - per_decision).abs() < 1e-6 * per_decision,
        "{parts} != {per_decision}"
    );
    assert_eq!(l["infer_flop_per_frame"], 52_963_180.0);
    assert!(!l["adapter"].as_str().unwrap_or_default().is_empty(), "{l}");

    let r = bench_json(&[
        "bench",
        "render",
        "--track",
        "tests/fixtures/short_curves.toml",
        "--frames",
        "16",
        "--repeat",
        "1",
        "--batch",
        "4",
        "--json",
    ]);
    assert_eq!(r["batch"], 4);
    assert_eq!(r["shading"], "uniform");
    assert_eq!(r["fragment_entry_point"], "fs_main");
    for key in ["input_single_fps", "input_batched_fps", "full_frame_fps"] {
        positive(&r, key);
    }
    positive(&r, "triangles");
    // The reference shading, to measure the default against.
    let reference = bench_json(&[
        "bench",
        "render",
        "--track",
        "tests/fixtures/short_curves.toml",
        "--frames",
        "4",
        "--repeat",
        "1",
        "--shading",
        "reference",
        "--json",
    ]);
    assert_eq!(reference["shading"], "reference");
    assert_eq!(reference["fragment_entry_point"], "fs_reference");
    positive(&reference, "input_single_fps");
}

#[test]
fn a_drive_into_an_earlier_drives_folder_leaves_only_its_own_output() {
    // Two tracks first, then one: the folder ends up holding the second drive's output
    // alone (no trajectories or map of the track it did not drive), and a file of the
    // user's stays.
    let out = tmp("drive-again");
    drive(&out, "1");
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    let o = out.to_str().unwrap();
    ok(&[
        "drive",
        "--driver",
        "expert",
        "--track",
        "tests/fixtures/short_straight.toml",
        "--runs",
        "1",
        "--out",
        o,
    ]);
    let mut files: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .chain(std::fs::read_dir(out.join("trajectories")).unwrap())
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != ".lanekeep.lock")
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "config.json",
            "map-short_straight.png",
            "notes.txt",
            "runs.json",
            "short_straight-run1.csv",
            "table.md",
            "trajectories"
        ]
    );
    let _ = std::fs::remove_dir_all(&out);
}
