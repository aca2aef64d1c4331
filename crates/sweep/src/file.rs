//! The sweep file (TOML): which experiment, which seeds, which settings.
//!
//! ```toml
//! name = "ewc-sensitivity"
//! preset = "quick"                 # a shipped experiment preset, or
//! # config = "my-experiment.toml"  # an experiment config (relative to this file)
//! seeds = [20180423, 1, 2]
//! algorithms = ["safedagger", "ewc_sd", "ewc_sd_rehearsal"]   # optional
//! report = "full"                  # or "training": the training side only (calibration)
//!
//! [set]                            # optional: the same overrides in every cell
//! evaluation.runs = 3
//!
//! [grid]                           # axes: every combination of their values
//! ewc.lambda = [500, 5000, 50000]
//! ewc.fisher = ["output", "empirical"]
//!
//! # or, instead of [grid], an explicit list of variants:
//! # [[variants]]
//! # ewc.lambda = 500
//! # rehearsal.capacity = 46
//! ```
//!
//! Every key below `[set]`, `[grid]` and `[[variants]]` is a field of the experiment
//! config, dotted as in its TOML. Unknown fields, empty axes, a field set twice, and
//! variants whose experiment is invalid (a test track among the training tracks
//! included) are errors naming the file and the field.

use std::path::{Path, PathBuf};

use lanekeep_imitation::experiment::{Algorithm, ExperimentConfig, load_tracks};

use crate::error::{Result, SweepError};

/// Largest sweep file read, bytes.
pub const MAX_SWEEP_BYTES: u64 = 1 << 20;
/// Most seeds in one sweep.
pub const MAX_SEEDS: usize = 1000;
/// Most cells (variants x seeds) in one sweep.
pub const MAX_CELLS: usize = 10_000;

/// The keys a sweep file may have at its top level.
const TOP_LEVEL: [&str; 9] = [
    "name",
    "report",
    "preset",
    "config",
    "seeds",
    "algorithms",
    "set",
    "grid",
    "variants",
];

/// Fields a sweep sets itself, never through `[set]`, `[grid]` or `[[variants]]`.
const OWN_FIELDS: [(&str, &str); 3] = [
    ("seed", "list the seeds in `seeds`"),
    ("algorithms", "list them in the top-level `algorithms`"),
    ("name", "the sweep names its cells"),
];

/// One swept field and its values.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Axis {
    /// The dotted field (`ewc.lambda`).
    pub field: String,
    /// Its values, in the file's order.
    pub values: Vec<serde_json::Value>,
}

/// What a sweep's report shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReportScope {
    /// Everything: the claims, figure 4.1, the iterations, the sensitivity.
    #[default]
    Full,
    /// The training side alone (the base model's training-track runs, iteration 1's
    /// training-track runs and validation MSE), for a calibration that must not see the
    /// test track or any later iteration: the calibration table and nothing else.
    Training,
}

/// One setting of the swept fields: a variant of the experiment.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Variant {
    /// `ewc.lambda=500,ewc.fisher=output`, or `default` when nothing is swept.
    pub label: String,
    /// (field, value) pairs, in axis order.
    pub overrides: Vec<(String, serde_json::Value)>,
}

/// A sweep file, read, checked and expanded.
#[derive(Debug, Clone)]
pub struct SweepSpec {
    /// The file it came from.
    pub path: PathBuf,
    /// Its text, kept beside the plan.
    pub text: String,
    /// The sweep's name.
    pub name: String,
    /// Seeds, in the file's order.
    pub seeds: Vec<u64>,
    /// The axes of `[grid]` (empty for `[[variants]]` or no sweep).
    pub axes: Vec<Axis>,
    /// Every variant, in order.
    pub variants: Vec<Variant>,
    /// The resolved config of every (variant, seed) cell: `configs[v][s]`.
    pub configs: Vec<Vec<ExperimentConfig>>,
    /// What its report shows.
    pub report: ReportScope,
}

fn invalid(path: &Path, field: impl Into<String>, reason: impl Into<String>) -> SweepError {
    SweepError::Invalid {
        path: path.to_path_buf(),
        field: field.into(),
        reason: reason.into(),
    }
}

/// Leaves of `table` as (dotted key, value); a leaf is a non-table value, or, with
/// `arrays_are_leaves` false, anything but a table.
fn flatten(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
    for (k, v) in table {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(t) => flatten(&key, t, out),
            other => out.push((key, other.clone())),
        }
    }
}

/// Sets the dotted `field` of `root` to `value`, creating missing tables on the way.
fn set_field(
    root: &mut toml::Table,
    field: &str,
    value: toml::Value,
) -> std::result::Result<(), String> {
    let parts: Vec<&str> = field.split('.').collect();
    let mut t = root;
    for (i, part) in parts.iter().enumerate() {
        if i + 1 == parts.len() {
            t.insert((*part).to_string(), value);
            return Ok(());
        }
        let entry = t
            .entry((*part).to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| format!("`{}` is a value, not a section", parts[..=i].join(".")))?;
    }
    Ok(())
}

/// The experiment `base` with `overrides` applied and named `name`, parsed and validated
/// as a config file would be (relative paths against the sweep file's folder).
fn apply(
    base: &toml::Table,
    overrides: &[(String, toml::Value)],
    name: &str,
    seed: u64,
    path: &Path,
) -> std::result::Result<ExperimentConfig, String> {
    let mut t = base.clone();
    for (field, value) in overrides {
        set_field(&mut t, field, value.clone())?;
    }
    t.insert("name".into(), toml::Value::String(name.into()));
    t.insert(
        "seed".into(),
        toml::Value::Integer(i64::try_from(seed).map_err(|_| "seed too large".to_string())?),
    );
    let text = toml::to_string(&t).map_err(|e| e.to_string())?;
    let dir = path.parent().unwrap_or(Path::new("."));
    ExperimentConfig::from_toml_str(&text, path, dir).map_err(|e| {
        // The file is named by the caller; keep what the experiment's reader said.
        let msg = e.to_string();
        let prefix = format!("{}: ", path.display());
        msg.strip_prefix(&prefix).unwrap_or(&msg).to_string()
    })
}

/// A value shown in a label: strings bare, numbers and booleans as TOML writes them.
fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

fn to_json(v: &toml::Value) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or(serde_json::Value::Null)
}

impl SweepSpec {
    /// Reads, checks and expands the sweep file `path`; `repo` is the folder holding
    /// `assets/` (for presets).
    pub fn load(path: &Path, repo: &Path) -> Result<Self> {
        let text = lanekeep_imitation::fsutil::read_text(path, MAX_SWEEP_BYTES)?;
        Self::parse(&text, path, repo)
    }

    /// [`SweepSpec::load`] of `text`, which came from `path`.
    pub fn parse(text: &str, path: &Path, repo: &Path) -> Result<Self> {
        let root: toml::Table = text
            .parse()
            .map_err(|e| invalid(path, "(file)", format!("not valid TOML: {e}")))?;
        for k in root.keys() {
            if !TOP_LEVEL.contains(&k.as_str()) {
                return Err(invalid(
                    path,
                    k,
                    format!("unknown field (a sweep file has: {})", TOP_LEVEL.join(", ")),
                ));
            }
        }
        let name = match root.get("name") {
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "sweep".into()),
            Some(toml::Value::String(s)) if !s.trim().is_empty() && s.len() <= 200 => s.clone(),
            Some(_) => {
                return Err(invalid(
                    path,
                    "name",
                    "must be a non-empty string (at most 200 characters)",
                ));
            }
        };
        let report = match root.get("report") {
            None => ReportScope::Full,
            Some(toml::Value::String(s)) if s == "full" => ReportScope::Full,
            Some(toml::Value::String(s)) if s == "training" => ReportScope::Training,
            Some(_) => {
                return Err(invalid(
                    path,
                    "report",
                    "must be \"full\" (everything) or \"training\" (the training side only)",
                ));
            }
        };
        let dir = path.parent().unwrap_or(Path::new("."));
        let base = match (root.get("preset"), root.get("config")) {
            (Some(_), Some(_)) => {
                return Err(invalid(
                    path,
                    "config",
                    "give `preset` or `config`, not both",
                ));
            }
            (None, None) => {
                return Err(invalid(
                    path,
                    "preset",
                    "missing: say which experiment the sweep starts from (`preset = \"quick\"` \
                     or `config = \"file.toml\"`)",
                ));
            }
            (Some(toml::Value::String(p)), None) => ExperimentConfig::preset(p, repo)
                .map_err(|e| invalid(path, "preset", e.to_string()))?,
            (None, Some(toml::Value::String(c))) => {
                let file = dir.join(c);
                ExperimentConfig::load(&file).map_err(|e| invalid(path, "config", e.to_string()))?
            }
            (Some(_), None) => return Err(invalid(path, "preset", "must be a string")),
            (None, Some(_)) => return Err(invalid(path, "config", "must be a string (a path)")),
        };
        let seeds: Vec<u64> = match root.get("seeds") {
            Some(toml::Value::Array(a)) if !a.is_empty() => a
                .iter()
                .enumerate()
                .map(|(i, v)| match v {
                    toml::Value::Integer(n) if *n >= 0 => Ok(*n as u64),
                    _ => Err(invalid(
                        path,
                        format!("seeds[{i}]"),
                        "must be a non-negative integer",
                    )),
                })
                .collect::<Result<_>>()?,
            Some(toml::Value::Array(_)) => {
                return Err(invalid(path, "seeds", "is empty: list at least one seed"));
            }
            Some(_) => return Err(invalid(path, "seeds", "must be a list of integers")),
            None => {
                return Err(invalid(
                    path,
                    "seeds",
                    "missing: list the seeds, e.g. seeds = [1, 2, 3]",
                ));
            }
        };
        if seeds.len() > MAX_SEEDS {
            return Err(invalid(
                path,
                "seeds",
                format!("{} seeds: at most {MAX_SEEDS}", seeds.len()),
            ));
        }
        for (i, s) in seeds.iter().enumerate() {
            if seeds[..i].contains(s) {
                return Err(invalid(
                    path,
                    format!("seeds[{i}]"),
                    format!("{s} is listed twice"),
                ));
            }
        }
        let mut base = base;
        if let Some(v) = root.get("algorithms") {
            let list: Vec<String> = v
                .clone()
                .try_into()
                .map_err(|_| invalid(path, "algorithms", "must be a list of algorithm names"))?;
            base.algorithms = list
                .iter()
                .map(|s| {
                    Algorithm::ALL
                        .into_iter()
                        .find(|a| a.as_str() == s)
                        .ok_or_else(|| {
                            invalid(
                                path,
                                "algorithms",
                                format!(
                                    "unknown algorithm {s:?} (have: {})",
                                    Algorithm::ALL.map(|a| a.as_str()).join(", ")
                                ),
                            )
                        })
                })
                .collect::<Result<_>>()?;
        }
        let base_table: toml::Table = toml::Table::try_from(&base)
            .map_err(|e| invalid(path, "(experiment)", format!("cannot represent it: {e}")))?;

        let section = |key: &str| -> Result<Option<toml::Table>> {
            match root.get(key) {
                None => Ok(None),
                Some(toml::Value::Table(t)) => Ok(Some(t.clone())),
                Some(_) => Err(invalid(path, key, "must be a section of fields")),
            }
        };
        let check_field = |section: &str, field: &str| -> Result<()> {
            let top = field.split('.').next().unwrap_or(field);
            if let Some((_, why)) = OWN_FIELDS.iter().find(|(f, _)| *f == top) {
                return Err(invalid(
                    path,
                    format!("{section}.{field}"),
                    format!("cannot be swept: {why}"),
                ));
            }
            Ok(())
        };
        // Each override alone must make a valid experiment, so that an error names it.
        let check_value = |key: String, field: &str, value: &toml::Value| -> Result<()> {
            apply(
                &base_table,
                &[(field.to_string(), value.clone())],
                &name,
                seeds[0],
                path,
            )
            .map(|_| ())
            .map_err(|reason| invalid(path, key, reason))
        };

        let mut fixed = Vec::new();
        if let Some(t) = section("set")? {
            flatten("", &t, &mut fixed);
            for (f, v) in &fixed {
                check_field("set", f)?;
                check_value(format!("set.{f}"), f, v)?;
            }
        }

        let mut axes = Vec::new();
        let mut variants: Vec<Vec<(String, toml::Value)>> = Vec::new();
        match (section("grid")?, root.get("variants")) {
            (Some(_), Some(_)) => {
                return Err(invalid(
                    path,
                    "variants",
                    "give `[grid]` or `[[variants]]`, not both",
                ));
            }
            (Some(grid), None) => {
                let mut leaves = Vec::new();
                flatten("", &grid, &mut leaves);
                if leaves.is_empty() {
                    return Err(invalid(path, "grid", "is empty: give at least one axis"));
                }
                let mut tomls = Vec::new();
                for (f, v) in leaves {
                    check_field("grid", &f)?;
                    if fixed.iter().any(|(g, _)| *g == f) {
                        return Err(invalid(path, format!("grid.{f}"), "is also in [set]"));
                    }
                    let toml::Value::Array(values) = v else {
                        return Err(invalid(
                            path,
                            format!("grid.{f}"),
                            "must be a list of the values to try",
                        ));
                    };
                    if values.is_empty() {
                        return Err(invalid(
                            path,
                            format!("grid.{f}"),
                            "is an empty axis: give at least one value",
                        ));
                    }
                    for (i, x) in values.iter().enumerate() {
                        if values[..i].contains(x) {
                            return Err(invalid(
                                path,
                                format!("grid.{f}"),
                                format!("lists {} twice", show(x)),
                            ));
                        }
                        check_value(format!("grid.{f}[{i}]"), &f, x)?;
                    }
                    axes.push(Axis {
                        field: f.clone(),
                        values: values.iter().map(to_json).collect(),
                    });
                    tomls.push((f, values));
                }
                // Every combination, the last axis fastest.
                variants.push(Vec::new());
                for (f, values) in &tomls {
                    variants = variants
                        .into_iter()
                        .flat_map(|v| {
                            values.iter().map(move |x| {
                                let mut v = v.clone();
                                v.push((f.clone(), x.clone()));
                                v
                            })
                        })
                        .collect();
                    if variants.len() * seeds.len() > MAX_CELLS {
                        return Err(invalid(
                            path,
                            "grid",
                            format!("more than {MAX_CELLS} cells"),
                        ));
                    }
                }
            }
            (None, Some(toml::Value::Array(list))) => {
                if list.is_empty() {
                    return Err(invalid(
                        path,
                        "variants",
                        "is empty: give at least one variant",
                    ));
                }
                for (i, v) in list.iter().enumerate() {
                    let toml::Value::Table(t) = v else {
                        return Err(invalid(
                            path,
                            format!("variants[{i}]"),
                            "must be a table of fields",
                        ));
                    };
                    let mut leaves = Vec::new();
                    flatten("", t, &mut leaves);
                    for (f, x) in &leaves {
                        check_field(&format!("variants[{i}]"), f)?;
                        if fixed.iter().any(|(g, _)| g == f) {
                            return Err(invalid(
                                path,
                                format!("variants[{i}].{f}"),
                                "is also in [set]",
                            ));
                        }
                        check_value(format!("variants[{i}].{f}"), f, x)?;
                    }
                    if variants.contains(&leaves) {
                        return Err(invalid(
                            path,
                            format!("variants[{i}]"),
                            "repeats an earlier variant",
                        ));
                    }
                    variants.push(leaves);
                }
                if variants.len() * seeds.len() > MAX_CELLS {
                    return Err(invalid(
                        path,
                        "variants",
                        format!("more than {MAX_CELLS} cells"),
                    ));
                }
            }
            (None, Some(_)) => {
                return Err(invalid(
                    path,
                    "variants",
                    "must be a list of tables ([[variants]])",
                ));
            }
            (None, None) => variants.push(Vec::new()),
        }

        let mut labels = Vec::new();
        let mut configs = Vec::new();
        let mut checked: Vec<Vec<PathBuf>> = Vec::new();
        for v in &variants {
            let label = if v.is_empty() {
                "default".to_string()
            } else {
                v.iter()
                    .map(|(f, x)| format!("{f}={}", show(x)))
                    .collect::<Vec<_>>()
                    .join(",")
            };
            let mut all = fixed.clone();
            all.extend(v.iter().cloned());
            let mut row = Vec::new();
            for &seed in &seeds {
                let cell_name = format!("{name}/{label}/seed-{seed}");
                let cfg = apply(&base_table, &all, &cell_name, seed, path).map_err(|reason| {
                    invalid(
                        path,
                        if v.is_empty() {
                            "set".to_string()
                        } else {
                            format!("variant {label}")
                        },
                        reason,
                    )
                })?;
                row.push(cfg);
            }
            // The tracks (and the rule that data never comes from the test track) once per
            // set of tracks: the seed does not change them, and most axes do not either.
            let paths = row[0].track_paths();
            if !checked.contains(&paths) {
                checked.push(paths);
                load_tracks(&row[0]).map_err(|e| {
                    let sets_tracks = v.iter().chain(&fixed).any(|(f, _)| f.starts_with("tracks"));
                    invalid(
                        path,
                        if sets_tracks {
                            format!("variant {label}: tracks")
                        } else {
                            "tracks".to_string()
                        },
                        e.to_string(),
                    )
                })?;
            }
            configs.push(row);
            labels.push((
                label,
                v.iter()
                    .map(|(f, x)| (f.clone(), to_json(x)))
                    .collect::<Vec<_>>(),
            ));
        }
        Ok(Self {
            path: path.to_path_buf(),
            text: text.to_string(),
            name,
            seeds,
            axes,
            variants: labels
                .into_iter()
                .map(|(label, overrides)| Variant { label, overrides })
                .collect(),
            configs,
            report,
        })
    }
}
