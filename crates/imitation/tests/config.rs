//! Experiment configs at load: every count and size has a limit named in its error, and
//! no value at all makes loading panic.

use std::path::Path;

use lanekeep_imitation::experiment::ExperimentConfig;
use proptest::strategy::Strategy;

fn tiny_text() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/experiments/tiny.toml"),
    )
    .unwrap()
}

fn load(text: &str) -> Result<ExperimentConfig, String> {
    ExperimentConfig::from_toml_str(text, Path::new("mem/exp.toml"), Path::new("/nowhere"))
        .map_err(|e| e.to_string())
}

/// `tiny.toml` with `key = value` set in `[table]` (added as the table's first key).
fn with(table: &str, key: &str, value: &str) -> String {
    let text = tiny_text();
    let head = format!("[{table}]\n");
    let cleaned: String = {
        // Drop the key if the table already sets it, so the result has no duplicate.
        let mut out = String::new();
        let mut inside = table.is_empty();
        for line in text.lines() {
            if line.starts_with('[') {
                inside = line == head.trim_end();
            }
            if inside && line.split('=').next().map(str::trim) == Some(key) {
                continue;
            }
            out.push_str(line);
            out.push('\n');
        }
        out
    };
    if cleaned.contains(&head) {
        cleaned.replacen(&head, &format!("{head}{key} = {value}\n"), 1)
    } else if table.is_empty() {
        format!("{key} = {value}\n{cleaned}")
    } else {
        format!("{cleaned}\n{head}{key} = {value}\n")
    }
}

/// Loads `tiny.toml` with `key = value` set in `[table]` and checks that it is refused
/// with an error naming the file, `field` and `why`.
fn refused(table: &str, key: &str, value: &str, field: &str, why: &str) {
    let e = load(&with(table, key, value)).unwrap_err();
    assert!(
        e.contains("mem/exp.toml") && e.contains(field) && e.contains(why),
        "{field}: {e}"
    );
}

#[test]
fn absurd_counts_are_refused_with_the_field_and_the_limit() {
    load(&tiny_text()).unwrap();
    for (table, key, value, field) in [
        ("", "iterations", "1000000", "iterations"),
        ("base", "samples", "1000000000", "base.samples"),
        ("collection", "budget", "1000000000000", "collection.budget"),
        ("evaluation", "runs", "100000", "evaluation.runs"),
        ("aggregate", "epochs", "100000000", "aggregate.epochs"),
        ("rehearsal", "capacity", "1000000000", "rehearsal.capacity"),
        ("ewc", "lambda", "1e300", "ewc.lambda"),
        ("train", "batch_size", "100000000", "batch_size"),
    ] {
        refused(table, key, value, field, "limit");
    }
}

/// `stop_when_all_finished = false` would have been read and then ignored: once every run
/// finishes there is nothing to collect, and the algorithm stopped at that iteration all
/// the same (logging its last line twice). It is refused at load, naming the file and the
/// field; true, or leaving it out, loads.
#[test]
fn a_stopping_rule_that_cannot_be_turned_off_is_refused_when_turned_off() {
    refused(
        "",
        "stop_when_all_finished",
        "false",
        "stop_when_all_finished",
        "anything left to collect",
    );
    assert!(
        load(&with("", "stop_when_all_finished", "true"))
            .unwrap()
            .stop_when_all_finished
    );
    let without: String = tiny_text()
        .lines()
        .filter(|l| !l.starts_with("stop_when_all_finished"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_ne!(without, tiny_text());
    assert!(load(&without).unwrap().stop_when_all_finished);
}

/// `[train] seed = N` was read and then ignored: every training draws its seed from the
/// experiment's `seed` and its own name, so two configs that differed only there ran the
/// same experiment, and a sweep over it trained the same cells again and again. It is
/// refused at load, naming the file and the field and saying where the seed comes from;
/// the config saved beside the results no longer writes one, and loads back as it was.
#[test]
fn a_training_seed_which_the_experiment_derives_is_refused_not_ignored() {
    refused(
        "train",
        "seed",
        "7",
        "train.seed",
        "derives from the experiment's `seed`",
    );
    let cfg = load(&tiny_text()).unwrap();
    let saved = cfg.to_toml();
    let table: toml::Table = saved.parse().unwrap();
    let train = table["train"].as_table().unwrap();
    assert!(
        train.contains_key("epochs") && !train.contains_key("seed"),
        "{saved}"
    );
    assert_eq!(load(&saved).unwrap(), cfg);
}

/// The config an experiment folder saved: lanekeep wrote a `[train] seed` into every one
/// before the field was refused, so a folder from then (a finished sweep's cells, an
/// experiment to resume) still loads, without it, as the same config; a user's config
/// with the same text is refused.
#[test]
fn a_saved_config_from_an_earlier_lanekeep_still_loads_without_its_training_seed() {
    let dir = std::env::temp_dir().join(format!("lanekeep-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (old, new) = (dir.join("old.toml"), dir.join("new.toml"));
    std::fs::write(&old, with("train", "seed", "20180423")).unwrap();
    std::fs::write(&new, tiny_text()).unwrap();
    let saved = ExperimentConfig::load_saved(&old).unwrap();
    assert_eq!(saved, ExperimentConfig::load_saved(&new).unwrap());
    assert_eq!(saved, ExperimentConfig::load(&new).unwrap());
    let e = ExperimentConfig::load(&old).unwrap_err().to_string();
    assert!(e.contains("old.toml") && e.contains("train.seed"), "{e}");
    // Anything else wrong in a saved config is refused as in a user's.
    std::fs::write(&old, with("train", "epochs", "0")).unwrap();
    let e = ExperimentConfig::load_saved(&old).unwrap_err().to_string();
    assert!(e.contains("old.toml") && e.contains("epochs"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The expert's settings are checked at load like every other: the field and its limit.
#[test]
fn the_experts_settings_out_of_range_are_refused_with_the_field() {
    for (table, key, value, field) in [
        (
            "expert.human",
            "reaction_s",
            "-0.1",
            "expert.human.reaction_s",
        ),
        (
            "expert.human",
            "remnant_sd",
            "3.0",
            "expert.human.remnant_sd",
        ),
        ("expert", "lookahead_m", "0.0", "expert.lookahead_m"),
    ] {
        refused(table, key, value, field, "limits");
    }
    refused(
        "expert",
        "kind",
        "\"robot\"",
        "mem/exp.toml",
        "unknown variant",
    );
    refused(
        "expert.human",
        "reaction",
        "0.3",
        "mem/exp.toml",
        "unknown field",
    );
}

/// A config saved before the human expert existed has no `[expert]`: it ran with pure
/// pursuit and loads (to report, to resume) as that, while a user's config without the
/// section gets the human-like default.
#[test]
fn a_saved_config_without_an_expert_section_reads_as_the_pure_pursuit_it_ran_with() {
    use lanekeep_sim::ExpertKind;
    let dir = std::env::temp_dir().join(format!("lanekeep-cfg-expert-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let without: String = tiny_text()
        .lines()
        .filter(|l| {
            !(l.starts_with("[expert]") || l.starts_with("[world]") || l.starts_with("kind = "))
        })
        .map(|l| format!("{l}\n"))
        .collect();
    let old = dir.join("config.toml");
    std::fs::write(&old, &without).unwrap();
    let saved = ExperimentConfig::load_saved(&old).unwrap();
    assert_eq!(saved.expert.kind, ExpertKind::PurePursuit);
    assert_eq!(saved.expert, lanekeep_sim::ExpertConfig::pure_pursuit());
    // Saved before the varied world too (tiny names no world): the clean one, exactly.
    assert_eq!(saved.world, lanekeep_render::SceneConfig::clean());
    let user = ExperimentConfig::load(&old).unwrap();
    assert_eq!(user.expert.kind, ExpertKind::Human);
    assert_eq!(user.world.kind, lanekeep_render::World::Varied);
    // The shipped preset names the human expert; its clean variant is pure pursuit.
    let tiny = load(&tiny_text()).unwrap();
    assert_eq!(tiny.expert.kind, ExpertKind::Human);
    assert_eq!(tiny.world.kind, lanekeep_render::World::Varied);
    let clean = tiny.clone().clean();
    assert_eq!(clean.expert.kind, ExpertKind::PurePursuit);
    assert_eq!(clean.world.kind, lanekeep_render::World::Clean);
    assert_eq!(clean.name, "tiny-clean");
    assert_eq!(clean.clone().clean(), clean);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A config saved before the relief existed names the varied world without `relief_m`: it
/// saw flat ground and loads (to report, to resume) as that, while a user's config without
/// the field gets the varied world's default.
#[test]
fn a_saved_varied_world_without_a_relief_reads_as_the_flat_ground_it_ran_on() {
    let dir = std::env::temp_dir().join(format!("lanekeep-cfg-relief-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text: String = tiny_text()
        .lines()
        .filter(|l| !l.starts_with("relief_m"))
        .map(|l| format!("{l}\n"))
        .collect();
    assert!(text.contains("[world]\nkind = \"varied\"\n"));
    let old = dir.join("config.toml");
    std::fs::write(&old, &text).unwrap();
    let saved = ExperimentConfig::load_saved(&old).unwrap();
    assert_eq!(saved.world.kind, lanekeep_render::World::Varied);
    assert_eq!(saved.world.relief_m, 0.0);
    let user = ExperimentConfig::load(&old).unwrap();
    assert_eq!(user.world.relief_m, lanekeep_render::DEFAULT_RELIEF_M);
    // A saved relief is kept.
    std::fs::write(&old, text.replace("[world]\n", "[world]\nrelief_m = 2.5\n")).unwrap();
    assert_eq!(
        ExperimentConfig::load_saved(&old).unwrap().world.relief_m,
        2.5
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]

    /// Any value, of any type, for any of the numeric fields: a config or an error
    /// naming the file; never a panic.
    #[test]
    fn any_value_for_any_field_loads_or_fails_cleanly(
        field in 0usize..18,
        value in proptest::prop_oneof![
            proptest::prelude::any::<i64>().prop_map(|v| v.to_string()),
            proptest::prelude::any::<f64>().prop_map(|v| format!("{v:?}")),
            proptest::prelude::Just("\"text\"".to_string()),
            proptest::prelude::Just("[]".to_string()),
            proptest::prelude::Just("nan".to_string()),
            proptest::prelude::Just("-inf".to_string()),
        ],
    ) {
        let (table, key) = [
            ("", "iterations"),
            ("", "seed"),
            ("base", "samples"),
            ("base", "track"),
            ("base", "epochs"),
            ("collection", "budget"),
            ("collection", "max_runs"),
            ("collection", "lead_m"),
            ("collection", "perturb_rate"),
            ("evaluation", "runs"),
            ("aggregate", "epochs"),
            ("ewc", "fisher_samples"),
            ("rehearsal", "capacity"),
            ("train", "learning_rate"),
            ("world", "haze_m"),
            ("world", "tree_spacing_m"),
            ("world", "sun_elevation_deg"),
            ("world", "relief_m"),
        ][field];
        if let Err(e) = load(&with(table, key, &value)) {
            proptest::prop_assert!(e.contains("mem/exp.toml"), "{}", e);
        }
    }
}
