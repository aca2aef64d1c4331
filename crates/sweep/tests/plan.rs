//! Planning: sweep files expand into the expected cells, base models are shared exactly
//! when the base would be the same, and bad sweep files are refused naming the file and
//! the field.

use std::path::{Path, PathBuf};

use lanekeep_imitation::experiment::{Algorithm, ExperimentConfig, ExperimentDir};
use lanekeep_sweep::{JobKind, Plan, SweepSpec};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// An empty scratch folder, removed with everything in it when dropped (a test that
/// passes leaves nothing in the temporary folder; one that panics still removes it).
struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;

    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn tmp(name: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("lanekeep-sweep-plan-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Scratch(d)
}

/// Parses `text` as the sweep file `DIR/name.toml` (written there, for `config = ...`);
/// the folder is gone once it returns.
fn parse(name: &str, text: &str) -> lanekeep_sweep::Result<SweepSpec> {
    let dir = tmp(name);
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    SweepSpec::load(&path, &repo())
}

fn refused(name: &str, text: &str, field: &str, why: &str) {
    let e = parse(name, text).expect_err(text).to_string();
    assert!(
        e.contains(&format!("{name}.toml")),
        "the file is not named: {e}"
    );
    assert!(e.contains(field), "the field {field:?} is not named: {e}");
    assert!(e.contains(why), "{why:?} is not said: {e}");
}

#[test]
fn a_grid_expands_to_every_combination_times_every_seed() {
    let spec = parse(
        "grid",
        r#"
preset = "tiny"
seeds = [7, 8, 9]
algorithms = ["naive", "ewc_sd", "ewc_sd_rehearsal"]
[set]
iterations = 1
[grid]
ewc.lambda = [500, 5000]
rehearsal.capacity = [5, 10, 20]
"#,
    )
    .unwrap();
    assert_eq!(spec.name, "grid");
    assert_eq!(spec.variants.len(), 6);
    // The last axis runs fastest.
    let labels: Vec<&str> = spec.variants.iter().map(|v| v.label.as_str()).collect();
    assert_eq!(labels[0], "ewc.lambda=500,rehearsal.capacity=5");
    assert_eq!(labels[1], "ewc.lambda=500,rehearsal.capacity=10");
    assert_eq!(labels[5], "ewc.lambda=5000,rehearsal.capacity=20");
    let plan = Plan::new(&spec);
    assert_eq!(plan.cells.len(), 18);
    for c in &plan.cells {
        let cfg = &spec.configs[c.variant][spec.seeds.iter().position(|s| *s == c.seed).unwrap()];
        assert_eq!(cfg.seed, c.seed);
        assert_eq!(cfg.iterations, 1, "[set] applies to every cell");
        assert_eq!(
            cfg.algorithms,
            [
                Algorithm::Naive,
                Algorithm::EwcSd,
                Algorithm::EwcSdRehearsal
            ]
        );
        let lambda = [500.0, 5000.0][c.variant / 3];
        let capacity = [5, 10, 20][c.variant % 3];
        assert_eq!((cfg.ewc.lambda, cfg.rehearsal.capacity), (lambda, capacity));
        // Everything else is the preset's.
        let tiny = ExperimentConfig::preset("tiny", &repo()).unwrap();
        assert_eq!(cfg.train, tiny.train);
        assert_eq!(cfg.base, tiny.base);
        assert_eq!(cfg.tracks, tiny.tracks);
    }
    // Neither lambda nor the reservoir touches the base model: one per seed.
    assert_eq!(plan.bases.len(), 3);
    for b in &plan.bases {
        let seed = plan.cells[b.owner].seed;
        assert_eq!(b.cells.len(), 6);
        assert!(b.cells.iter().all(|&c| plan.cells[c].seed == seed));
    }
    // Jobs: the bases, then one per cell and algorithm after its cell's base.
    assert_eq!(plan.jobs.len(), 3 + 18 * 3);
    for j in &plan.jobs[3..] {
        let JobKind::Algorithm { cell, after, .. } = j.kind else {
            panic!("{j:?} is not an algorithm job")
        };
        assert_eq!(
            plan.jobs[after].kind,
            JobKind::Base {
                base: plan.cells[cell].base
            }
        );
    }
}

#[test]
fn base_models_are_shared_exactly_when_their_inputs_are_equal() {
    // Axes the base reads: a base model per variant and seed.
    for (field, values) in [
        ("train.epochs", "[1, 2]"),
        ("ewc.fisher", r#"["output", "empirical"]"#),
        ("base.samples", "[40, 60]"),
        ("ewc.fisher_samples", "[4, 6]"),
        ("evaluation.runs", "[1, 2]"),
        ("sim.speed_kmh", "[15.0, 20.0]"),
    ] {
        let spec = parse(
            "own",
            &format!("preset = \"tiny\"\nseeds = [1, 2]\n[grid]\n{field} = {values}\n"),
        )
        .unwrap();
        let plan = Plan::new(&spec);
        assert_eq!(plan.bases.len(), 4, "{field} changes the base model");
    }
    // Axes only the iterations read: one base model per seed, shared.
    for (field, values) in [
        ("ewc.lambda", "[1, 2]"),
        ("rehearsal.capacity", "[3, 4]"),
        ("aggregate.epochs", "[1, 3]"),
        ("collection.budget", "[20, 30]"),
        ("iterations", "[1, 2]"),
        ("dagger.beta_decay", "[0.3, 0.6]"),
    ] {
        let spec = parse(
            "shared",
            &format!("preset = \"tiny\"\nseeds = [1, 2]\n[grid]\n{field} = {values}\n"),
        )
        .unwrap();
        let plan = Plan::new(&spec);
        assert_eq!(
            plan.bases.len(),
            2,
            "{field} does not change the base model"
        );
        assert!(plan.bases.iter().all(|b| b.cells.len() == 2));
    }
}

#[test]
fn explicit_variants_and_a_plain_seed_list() {
    let spec = parse(
        "variants",
        r#"
preset = "tiny"
seeds = [3]
[[variants]]
ewc.lambda = 500
[[variants]]
ewc.lambda = 50
rehearsal.capacity = 2
"#,
    )
    .unwrap();
    assert_eq!(spec.variants.len(), 2);
    assert_eq!(spec.variants[1].label, "ewc.lambda=50,rehearsal.capacity=2");
    assert!(spec.axes.is_empty());
    let plain = parse("plain", "preset = \"tiny\"\nseeds = [1, 2, 3]\n").unwrap();
    assert_eq!(plain.variants.len(), 1);
    assert_eq!(plain.variants[0].label, "default");
    assert_eq!(Plan::new(&plain).cells.len(), 3);
    // Every shipped sweep parses.
    for name in ["tiny", "quick-5-seeds", "paper-5-seeds", "ewc-sensitivity"] {
        let spec =
            SweepSpec::load(&repo().join(format!("assets/sweeps/{name}.toml")), &repo()).unwrap();
        let plan = Plan::new(&spec);
        assert!(plan.cells.len() >= 2, "{name}");
        if name == "ewc-sensitivity" {
            assert_eq!(plan.cells.len(), 54);
            assert_eq!(plan.bases.len(), 6, "3 seeds x 2 Fisher kinds");
        }
    }
}

#[test]
fn bad_sweep_files_are_refused_naming_the_file_and_the_field() {
    let ok = "preset = \"tiny\"\nseeds = [1]\n";
    assert!(parse("fine", ok).is_ok());
    refused(
        "top",
        "preset = \"tiny\"\nseeds = [1]\nsede = 3\n",
        "sede",
        "unknown field",
    );
    refused("noseeds", "preset = \"tiny\"\n", "seeds", "missing");
    refused(
        "report",
        "preset = \"tiny\"\nseeds = [1]\nreport = \"test\"\n",
        "report",
        "\"training\"",
    );
    let training = parse("training", &format!("{ok}report = \"training\"\n")).unwrap();
    assert_eq!(
        Plan::new(&training).report,
        lanekeep_sweep::ReportScope::Training
    );
    assert_eq!(
        Plan::new(&parse("full", ok).unwrap()).report,
        lanekeep_sweep::ReportScope::Full
    );
    refused(
        "emptyseeds",
        "preset = \"tiny\"\nseeds = []\n",
        "seeds",
        "empty",
    );
    refused(
        "twice",
        "preset = \"tiny\"\nseeds = [1, 1]\n",
        "seeds[1]",
        "twice",
    );
    refused("nobase", "seeds = [1]\n", "preset", "missing");
    // Each top-level field is read into its type, and a value that does not read is named.
    refused(
        "negseed",
        "preset = \"tiny\"\nseeds = [1, -2]\n",
        "seeds[1]",
        "non-negative integer",
    );
    refused(
        "seedlist",
        "preset = \"tiny\"\nseeds = 3\n",
        "seeds",
        "list of integers",
    );
    refused(
        "noname",
        &format!("{ok}name = 5\n"),
        "name",
        "non-empty string",
    );
    refused(
        "presetint",
        "preset = 5\nseeds = [1]\n",
        "preset",
        "must be a string",
    );
    refused(
        "variantint",
        &format!("{ok}variants = [1]\n"),
        "variants[0]",
        "table of fields",
    );
    refused(
        "algolist",
        &format!("{ok}algorithms = \"naive\"\n"),
        "algorithms",
        "list of algorithm names",
    );
    refused(
        "setvalue",
        &format!("{ok}set = 3\n"),
        "set",
        "section of fields",
    );
    refused(
        "nopreset",
        "preset = \"huge\"\nseeds = [1]\n",
        "preset",
        "no preset named",
    );
    refused(
        "noconfig",
        "config = \"missing.toml\"\nseeds = [1]\n",
        "config",
        "missing.toml",
    );
    refused(
        "unknown",
        &format!("{ok}[grid]\newc.lambdaa = [1, 2]\n"),
        "grid.ewc.lambdaa",
        "unknown field",
    );
    refused(
        "unknownsection",
        &format!("{ok}[grid]\newk.lambda = [1, 2]\n"),
        "grid.ewk.lambda",
        "unknown field",
    );
    refused(
        "emptyaxis",
        &format!("{ok}[grid]\newc.lambda = []\n"),
        "grid.ewc.lambda",
        "empty axis",
    );
    refused(
        "notalist",
        &format!("{ok}[grid]\newc.lambda = 5\n"),
        "grid.ewc.lambda",
        "list",
    );
    refused("emptygrid", &format!("{ok}[grid]\n"), "grid", "empty");
    refused(
        "badvalue",
        &format!("{ok}[grid]\ntrain.batch_size = [20, 0]\n"),
        "grid.train.batch_size[1]",
        "batch",
    );
    refused(
        "badtype",
        &format!("{ok}[grid]\newc.fisher = [\"output\", \"sideways\"]\n"),
        "grid.ewc.fisher[1]",
        "sideways",
    );
    refused(
        "seedaxis",
        &format!("{ok}[grid]\nseed = [1, 2]\n"),
        "grid.seed",
        "seeds",
    );
    refused(
        "trainseedaxis",
        &format!("{ok}[grid]\ntrain.seed = [1, 2]\n"),
        "train.seed",
        "derives from the experiment's `seed`",
    );
    refused(
        "trainseedset",
        &format!("{ok}[set]\ntrain.seed = 3\n"),
        "train.seed",
        "derives from the experiment's `seed`",
    );
    refused(
        "both",
        &format!("{ok}[grid]\newc.lambda = [1]\n[[variants]]\newc.lambda = 2\n"),
        "variants",
        "not both",
    );
    refused(
        "setandgrid",
        &format!("{ok}[set]\newc.lambda = 1\n[grid]\newc.lambda = [2, 3]\n"),
        "grid.ewc.lambda",
        "also in [set]",
    );
    refused(
        "algos",
        "preset = \"tiny\"\nseeds = [1]\nalgorithms = [\"naif\"]\n",
        "algorithms",
        "unknown algorithm",
    );
    // The test track among the training tracks, by path (its name then appears twice) or
    // by road (a copy under another name).
    let sharp = repo().join("tests/fixtures/short_sharp.toml");
    refused(
        "testtrain",
        &format!(
            "{ok}[set]\ntracks.train = [\"{}\", \"{}\"]\n",
            repo().join("tests/fixtures/short_curves.toml").display(),
            sharp.display()
        ),
        "tracks",
        "share the file name",
    );
    let dir = tmp("copy");
    std::fs::copy(&sharp, dir.join("renamed.toml")).unwrap();
    let e = SweepSpec::parse(
        &format!(
            "{ok}[grid]\ntracks.train = [[\"renamed.toml\"], [\"{}\"]]\n",
            repo().join("tests/fixtures/short_curves.toml").display()
        ),
        &dir.join("s.toml"),
        &repo(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("s.toml") && e.contains("tracks") && e.contains("test track"),
        "{e}"
    );
}

#[test]
fn a_plan_is_written_as_experiment_folders_and_read_back_checked() {
    let spec = parse("write", "preset = \"tiny\"\nseeds = [1, 2]\nalgorithms = [\"naive\"]\n[grid]\newc.lambda = [1, 2]\n").unwrap();
    let plan = Plan::new(&spec);
    let dir = tmp("written");
    plan.write(&spec, &dir).unwrap();
    assert_eq!(Plan::load(&dir).unwrap(), plan);
    for c in &plan.cells {
        let cdir = plan.cell_dir(&dir, c.id);
        assert!(ExperimentDir(&cdir).identity().is_file());
        let cfg = ExperimentConfig::load(&ExperimentDir(&cdir).config()).unwrap();
        assert_eq!(
            cfg,
            spec.configs[c.variant][spec.seeds.iter().position(|s| *s == c.seed).unwrap()]
        );
    }
    assert_eq!(
        std::fs::read_to_string(dir.join("sweep.toml")).unwrap(),
        spec.text
    );
    // A second plan into the same folder is refused, and changes nothing.
    let before = std::fs::read(dir.join("sweep.json")).unwrap();
    let e = plan.write(&spec, &dir).unwrap_err().to_string();
    assert!(e.contains("not empty"), "{e}");
    assert_eq!(std::fs::read(dir.join("sweep.json")).unwrap(), before);
    // A damaged plan is refused naming the file.
    let text = String::from_utf8(before).unwrap();
    std::fs::write(
        dir.join("sweep.json"),
        text.replace("cells/v00", "cells/../../v00"),
    )
    .unwrap();
    let e = Plan::load(&dir).unwrap_err().to_string();
    assert!(e.contains("sweep.json") && e.contains("cells"), "{e}");
    std::fs::write(dir.join("sweep.json"), "{").unwrap();
    assert!(
        Plan::load(&dir)
            .unwrap_err()
            .to_string()
            .contains("sweep.json")
    );
    let e = Plan::load(&tmp("empty")).unwrap_err().to_string();
    assert!(e.contains("no sweep.json"), "{e}");
}
