//! Issue 10's classes of careless input, end to end through the binary: an output that
//! overlaps an input, a folder of someone else's files, and finite but absurd sizes. Each
//! is refused with the file, the field and the reason named, and nothing already there is
//! touched.

use std::path::Path;

use crate::common::{self, fails, ok, tmp};

const TRACK: &str = "tests/fixtures/short_straight.toml";

fn record(out: &Path, samples: &str) {
    ok(&[
        "record",
        "--track",
        TRACK,
        "--samples",
        samples,
        "--out",
        out.to_str().unwrap(),
    ]);
}

/// Every file under `dir` with its bytes, to show that a refused command changed nothing.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((p.display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn no_command_writes_into_its_own_inputs() {
    let dir = tmp("apart");
    let ds = dir.join("ds");
    record(&ds, "12");
    let d = ds.to_str().unwrap();
    let before = snapshot(&ds);
    // Export into the dataset it reads (it used to copy labels.csv onto itself, emptying
    // it), into a folder inside it, and through another spelling of the same folder.
    let odd = format!("{}/../ds/.", d);
    for out in [d.to_string(), format!("{d}/png"), odd] {
        let e = fails(&["dataset", "export", d, "--out", &out]);
        assert!(
            e.contains("the input") && e.contains("nothing was written"),
            "{e}"
        );
    }
    // A model saved inside its training data; predictions written into the dataset.
    let e = fails(&[
        "train",
        "--dataset",
        d,
        "--epochs",
        "1",
        "--out",
        &format!("{d}/model"),
    ]);
    assert!(e.contains("lies inside the input"), "{e}");
    // A map drawn over its own track file (a copy, so the repository is never at risk).
    let track = dir.join("track.toml");
    std::fs::copy(common::repo().join(TRACK), &track).unwrap();
    let t = track.to_str().unwrap();
    let e = fails(&["track", "map", t, "--out", t]);
    assert!(e.contains("the map is the input"), "{e}");
    assert_eq!(
        std::fs::read(&track).unwrap(),
        std::fs::read(common::repo().join(TRACK)).unwrap()
    );
    // An experiment folder that holds its own config file.
    let cfg = dir.join("exp/my.toml");
    std::fs::create_dir_all(cfg.parent().unwrap()).unwrap();
    std::fs::copy(common::repo().join("assets/experiments/tiny.toml"), &cfg).unwrap();
    let e = fails(&[
        "experiment",
        "--config",
        cfg.to_str().unwrap(),
        "--out",
        dir.join("exp").to_str().unwrap(),
    ]);
    assert!(e.contains("contains the input"), "{e}");
    assert_eq!(snapshot(&ds), before, "the dataset is untouched");
    ok(&["dataset", "info", d]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn no_command_overwrites_files_it_did_not_write() {
    let dir = tmp("foreign");
    // Someone's folder with files of the names a dataset uses.
    let mine = dir.join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("labels.csv"), "my labels").unwrap();
    std::fs::write(mine.join("runs.json"), "my runs").unwrap();
    let before = snapshot(&mine);
    let m = mine.to_str().unwrap();
    let e = fails(&["record", "--track", TRACK, "--samples", "3", "--out", m]);
    assert!(e.contains("did not write"), "{e}");
    let e = fails(&["drive", "--track", TRACK, "--runs", "1", "--out", m]);
    assert!(e.contains("did not write"), "{e}");
    let e = fails(&["render", "--track", TRACK, "--at", "10", "--out", m]);
    assert!(e.contains("did not write"), "{e}");
    // Commands that start something new refuse a used folder after locking it, and
    // take their lock file with them.
    let e = fails(&["experiment", "--preset", "tiny", "--out", m]);
    assert!(e.contains("is not empty"), "{e}");
    let e = fails(&["sweep", "plan", "tiny", "--out", m]);
    assert!(e.contains("is not empty"), "{e}");
    assert_eq!(snapshot(&mine), before, "not even a lock file was left");
    // A command's own folder is its to rewrite; another command's is not.
    let drive = dir.join("drive");
    let dr = drive.to_str().unwrap();
    ok(&["drive", "--track", TRACK, "--runs", "1", "--out", dr]);
    ok(&["drive", "--track", TRACK, "--runs", "1", "--out", dr]);
    let e = fails(&["render", "--track", TRACK, "--at", "10", "--out", dr]);
    assert!(e.contains("lanekeep drive"), "{e}");
    let ds = dir.join("ds");
    record(&ds, "4");
    let d = ds.to_str().unwrap();
    let e = fails(&["dataset", "export", d, "--out", dr]);
    assert!(e.contains("did not write"), "{e}");
    // Single files: a model or a prediction CSV replaces only one of lanekeep's own.
    std::fs::write(dir.join("notes.json"), "{\"my\": \"notes\"}").unwrap();
    let notes = dir.join("notes");
    let e = fails(&[
        "train",
        "--dataset",
        d,
        "--epochs",
        "1",
        "--out",
        notes.to_str().unwrap(),
    ]);
    assert!(
        e.contains("notes.json") && e.contains("not a checkpoint that lanekeep wrote"),
        "{e}"
    );
    assert_eq!(
        std::fs::read(dir.join("notes.json")).unwrap(),
        b"{\"my\": \"notes\"}"
    );
    assert!(!dir.join("notes.safetensors").exists());
    let model = dir.join("model");
    let m = model.to_str().unwrap();
    ok(&["train", "--dataset", d, "--epochs", "1", "--out", m]);
    ok(&["train", "--dataset", d, "--epochs", "1", "--out", m]);
    let csv = dir.join("mine.csv");
    std::fs::write(&csv, "a,b\n1,2\n").unwrap();
    let c = csv.to_str().unwrap();
    let e = fails(&["predict", "--model", m, "--dataset", d, "--out", c]);
    assert!(
        e.contains("not a prediction CSV that lanekeep wrote"),
        "{e}"
    );
    assert_eq!(std::fs::read(&csv).unwrap(), b"a,b\n1,2\n");
    let p = dir.join("p.csv");
    ok(&[
        "predict",
        "--model",
        m,
        "--dataset",
        d,
        "--out",
        p.to_str().unwrap(),
    ]);
    ok(&[
        "predict",
        "--model",
        m,
        "--dataset",
        d,
        "--out",
        p.to_str().unwrap(),
    ]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn finite_but_absurd_sizes_are_refused_at_load() {
    let dir = tmp("absurd");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    // A route of a billion kilometres.
    let track = dir.join("long.toml");
    std::fs::write(
        &track,
        "[[element]]\ntype = \"straight\"\nlength_m = 1e12\n",
    )
    .unwrap();
    let e = fails(&["drive", "--track", track.to_str().unwrap(), "--out", o]);
    assert!(
        e.contains("long.toml") && e.contains("length_m") && e.contains("limit"),
        "{e}"
    );
    // A sim config whose episode would never end.
    let sim = dir.join("sim.toml");
    std::fs::write(&sim, "timeout_factor = 1e9\n").unwrap();
    let e = fails(&[
        "drive",
        "--track",
        TRACK,
        "--sim-config",
        sim.to_str().unwrap(),
        "--out",
        o,
    ]);
    assert!(
        e.contains("sim.toml") && e.contains("timeout_factor") && e.contains("limits"),
        "{e}"
    );
    // A camera that renders 16384-pixel tiles.
    let cam = dir.join("cam.toml");
    std::fs::write(&cam, "input_width = 4096\nsupersample = 4\n").unwrap();
    let e = fails(&[
        "render",
        "--track",
        TRACK,
        "--at",
        "1",
        "--camera",
        cam.to_str().unwrap(),
        "--out",
        o,
    ]);
    assert!(
        e.contains("cam.toml") && e.contains("input_width") && e.contains("limit"),
        "{e}"
    );
    // A map a billion pixels wide.
    let e = fails(&[
        "track",
        "map",
        TRACK,
        "--width",
        "1000000000",
        "--out",
        &format!("{o}.png"),
    ]);
    assert!(e.contains("width") && e.contains("limit"), "{e}");
    // An experiment config asking for a billion base frames.
    let cfg = dir.join("exp.toml");
    let tiny =
        std::fs::read_to_string(common::repo().join("assets/experiments/tiny.toml")).unwrap();
    let tiny = tiny.replace(
        "../../tests/fixtures",
        &common::repo().join("tests/fixtures").display().to_string(),
    );
    std::fs::write(&cfg, format!("{tiny}\n")).unwrap();
    let text = std::fs::read_to_string(&cfg).unwrap();
    let edited = text.replacen("\nsamples = 60\n", "\nsamples = 1000000000\n", 1);
    assert_ne!(edited, text, "tiny.toml's [base] has samples = 60");
    std::fs::write(&cfg, edited).unwrap();
    let e = fails(&["experiment", "--config", cfg.to_str().unwrap(), "--out", o]);
    assert!(e.contains("base.samples") && e.contains("limit"), "{e}");
    // A checkpoint whose architecture divides by zero.
    let ds = dir.join("ds");
    record(&ds, "10");
    let model = dir.join("m");
    ok(&[
        "train",
        "--dataset",
        ds.to_str().unwrap(),
        "--epochs",
        "1",
        "--out",
        model.to_str().unwrap(),
    ]);
    let mp = dir.join("m.json");
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&mp).unwrap()).unwrap();
    meta["architecture"]["convs"][2]["stride"] = 0.into();
    std::fs::write(&mp, meta.to_string()).unwrap();
    let e = fails(&[
        "drive",
        "--driver",
        "policy",
        "--model",
        model.to_str().unwrap(),
        "--track",
        TRACK,
        "--out",
        o,
    ]);
    assert!(e.contains("m.json") && e.contains("convs[2].stride"), "{e}");
    assert!(!out.exists(), "a refused start writes nothing");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_error_inside_a_run_names_the_config_it_came_from() {
    // A learning rate no training survives: the base model's training diverges inside the
    // run, long after the config was read, and the error still says which config.
    let dir = tmp("diverged");
    let repo = common::repo();
    let text = std::fs::read_to_string(repo.join("assets/experiments/tiny.toml"))
        .unwrap()
        .replace("\"../../", &format!("\"{}/", repo.display()))
        .replace("[train]\n", "[train]\nlearning_rate = 1e30\n");
    let config = dir.join("wild.toml");
    std::fs::write(&config, text).unwrap();
    let out = dir.join("exp");
    let e = fails(&[
        "experiment",
        "--config",
        config.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(e.contains("diverged"), "{e}");
    assert!(e.contains(&format!("config {}", config.display())), "{e}");
}
