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

/// (dotted field, value) pairs: a variant's, in axis order, or a section's leaves.
type Overrides = Vec<(String, toml::Value)>;

fn invalid(path: &Path, field: impl Into<String>, reason: impl Into<String>) -> SweepError {
    SweepError::Invalid {
        path: path.to_path_buf(),
        field: field.into(),
        reason: reason.into(),
    }
}

/// Leaves of `table` as (dotted key, value); a leaf is a non-table value, or, with
/// `arrays_are_leaves` false, anything but a table.
fn flatten(prefix: &str, table: &toml::Table, out: &mut Overrides) {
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

/// Reads the top-level `key` of `root` into `T` with serde; a value that does not read is
/// refused, naming the field and saying what it `must` be.
fn field<T: serde::de::DeserializeOwned>(
    root: &toml::Table,
    key: &str,
    path: &Path,
    must: &str,
) -> Result<Option<T>> {
    root.get(key)
        .map(|v| v.clone().try_into().map_err(|_| invalid(path, key, must)))
        .transpose()
}

/// Reads each element of the list `values` (the field `key`) into `T`, naming the element
/// that does not read.
fn elements<T: serde::de::DeserializeOwned>(
    values: Vec<toml::Value>,
    key: &str,
    path: &Path,
    must: &str,
) -> Result<Vec<T>> {
    values
        .into_iter()
        .enumerate()
        .map(|(i, v)| {
            v.try_into()
                .map_err(|_| invalid(path, format!("{key}[{i}]"), must))
        })
        .collect()
}

/// The top level of a sweep file, read and checked: everything but the expansion of its
/// sections into cells.
struct Header {
    name: String,
    report: ReportScope,
    /// The experiment the sweep starts from, its `algorithms` applied.
    base: ExperimentConfig,
    seeds: Vec<u64>,
    set: Option<toml::Table>,
    grid: Option<toml::Table>,
    variants: Option<Vec<toml::Table>>,
}

impl Header {
    fn read(root: &toml::Table, path: &Path, repo: &Path) -> Result<Self> {
        if let Some(k) = root.keys().find(|k| !TOP_LEVEL.contains(&k.as_str())) {
            return Err(invalid(
                path,
                k,
                format!("unknown field (a sweep file has: {})", TOP_LEVEL.join(", ")),
            ));
        }
        let must_name = "must be a non-empty string (at most 200 characters)";
        let name = match field::<String>(root, "name", path, must_name)? {
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "sweep".into()),
            Some(s) if !s.trim().is_empty() && s.len() <= 200 => s,
            Some(_) => return Err(invalid(path, "name", must_name)),
        };
        let report = field(
            root,
            "report",
            path,
            "must be \"full\" (everything) or \"training\" (the training side only)",
        )?
        .unwrap_or_default();
        let preset = field::<String>(root, "preset", path, "must be a string")?;
        let config = field::<String>(root, "config", path, "must be a string (a path)")?;
        let mut base = match (preset, config) {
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
            (Some(p), None) => ExperimentConfig::preset(&p, repo)
                .map_err(|e| invalid(path, "preset", e.to_string()))?,
            (None, Some(c)) => {
                let file = path.parent().unwrap_or(Path::new(".")).join(c);
                ExperimentConfig::load(&file).map_err(|e| invalid(path, "config", e.to_string()))?
            }
        };
        let Some(seeds) =
            field::<Vec<toml::Value>>(root, "seeds", path, "must be a list of integers")?
        else {
            return Err(invalid(
                path,
                "seeds",
                "missing: list the seeds, e.g. seeds = [1, 2, 3]",
            ));
        };
        let seeds: Vec<u64> = elements(seeds, "seeds", path, "must be a non-negative integer")?;
        if seeds.is_empty() {
            return Err(invalid(path, "seeds", "is empty: list at least one seed"));
        }
        if seeds.len() > MAX_SEEDS {
            return Err(invalid(
                path,
                "seeds",
                format!("{} seeds: at most {MAX_SEEDS}", seeds.len()),
            ));
        }
        if let Some(i) = (0..seeds.len()).find(|&i| seeds[..i].contains(&seeds[i])) {
            return Err(invalid(
                path,
                format!("seeds[{i}]"),
                format!("{} is listed twice", seeds[i]),
            ));
        }
        let must_algorithms = "must be a list of algorithm names";
        if let Some(list) = field::<Vec<String>>(root, "algorithms", path, must_algorithms)? {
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
        let section =
            |key: &str| field::<toml::Table>(root, key, path, "must be a section of fields");
        let (set, grid) = (section("set")?, section("grid")?);
        let variants = match field::<Vec<toml::Value>>(
            root,
            "variants",
            path,
            "must be a list of tables ([[variants]])",
        )? {
            Some(list) => Some(elements(
                list,
                "variants",
                path,
                "must be a table of fields",
            )?),
            None => None,
        };
        Ok(Self {
            name,
            report,
            base,
            seeds,
            set,
            grid,
            variants,
        })
    }
}

/// Checks one swept or set field and its values against the experiment they change.
struct Fields<'a> {
    path: &'a Path,
    base: &'a toml::Table,
    name: &'a str,
    seed: u64,
}

impl Fields<'_> {
    /// `field` (under `section`) is one a sweep may change.
    fn sweepable(&self, section: &str, field: &str) -> Result<()> {
        let top = field.split('.').next().unwrap_or(field);
        match OWN_FIELDS.iter().find(|(f, _)| *f == top) {
            Some((_, why)) => Err(invalid(
                self.path,
                format!("{section}.{field}"),
                format!("cannot be swept: {why}"),
            )),
            None => Ok(()),
        }
    }

    /// `field = value` alone makes a valid experiment (so that an error names it, as `key`).
    fn valid(&self, key: String, field: &str, value: &toml::Value) -> Result<()> {
        apply(
            self.base,
            &[(field.to_string(), value.clone())],
            self.name,
            self.seed,
            self.path,
        )
        .map(|_| ())
        .map_err(|reason| invalid(self.path, key, reason))
    }
}

/// The variants of a `[grid]`: every combination of its axes' values, the last axis
/// fastest; and the axes.
fn expand_grid(
    grid: &toml::Table,
    fixed: &[(String, toml::Value)],
    cells_per_variant: usize,
    check: &Fields,
) -> Result<(Vec<Axis>, Vec<Overrides>)> {
    let path = check.path;
    let mut leaves = Vec::new();
    flatten("", grid, &mut leaves);
    if leaves.is_empty() {
        return Err(invalid(path, "grid", "is empty: give at least one axis"));
    }
    let mut axes = Vec::new();
    let mut variants: Vec<Overrides> = vec![Vec::new()];
    for (f, v) in leaves {
        check.sweepable("grid", &f)?;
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
            check.valid(format!("grid.{f}[{i}]"), &f, x)?;
        }
        axes.push(Axis {
            field: f.clone(),
            values: values.iter().map(to_json).collect(),
        });
        let f = &f;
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
        if variants.len() * cells_per_variant > MAX_CELLS {
            return Err(invalid(
                path,
                "grid",
                format!("more than {MAX_CELLS} cells"),
            ));
        }
    }
    Ok((axes, variants))
}

/// The variants of a `[[variants]]` list, each checked.
fn expand_variants(
    list: &[toml::Table],
    fixed: &[(String, toml::Value)],
    cells_per_variant: usize,
    check: &Fields,
) -> Result<Vec<Overrides>> {
    let path = check.path;
    if list.is_empty() {
        return Err(invalid(
            path,
            "variants",
            "is empty: give at least one variant",
        ));
    }
    let mut variants: Vec<Overrides> = Vec::new();
    for (i, t) in list.iter().enumerate() {
        let mut leaves = Vec::new();
        flatten("", t, &mut leaves);
        for (f, x) in &leaves {
            check.sweepable(&format!("variants[{i}]"), f)?;
            if fixed.iter().any(|(g, _)| g == f) {
                return Err(invalid(
                    path,
                    format!("variants[{i}].{f}"),
                    "is also in [set]",
                ));
            }
            check.valid(format!("variants[{i}].{f}"), f, x)?;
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
    if variants.len() * cells_per_variant > MAX_CELLS {
        return Err(invalid(
            path,
            "variants",
            format!("more than {MAX_CELLS} cells"),
        ));
    }
    Ok(variants)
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
        let Header {
            name,
            report,
            base,
            seeds,
            set,
            grid,
            variants,
        } = Header::read(&root, path, repo)?;
        let base_table: toml::Table = toml::Table::try_from(&base)
            .map_err(|e| invalid(path, "(experiment)", format!("cannot represent it: {e}")))?;
        let check = Fields {
            path,
            base: &base_table,
            name: &name,
            seed: seeds[0],
        };

        let mut fixed = Vec::new();
        if let Some(t) = &set {
            flatten("", t, &mut fixed);
            for (f, v) in &fixed {
                check.sweepable("set", f)?;
                check.valid(format!("set.{f}"), f, v)?;
            }
        }
        let (axes, variants) = match (&grid, &variants) {
            (Some(_), Some(_)) => {
                return Err(invalid(
                    path,
                    "variants",
                    "give `[grid]` or `[[variants]]`, not both",
                ));
            }
            (Some(grid), None) => expand_grid(grid, &fixed, seeds.len(), &check)?,
            (None, Some(list)) => (
                Vec::new(),
                expand_variants(list, &fixed, seeds.len(), &check)?,
            ),
            (None, None) => (Vec::new(), vec![Vec::new()]),
        };

        let mut out = Vec::new();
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
            out.push(Variant {
                label,
                overrides: v.iter().map(|(f, x)| (f.clone(), to_json(x))).collect(),
            });
        }
        Ok(Self {
            path: path.to_path_buf(),
            text: text.to_string(),
            name,
            seeds,
            axes,
            variants: out,
            configs,
            report,
        })
    }
}
