//! The resolved sweep: cells, shared base models and jobs, written into the sweep folder.
//!
//! ```text
//! DIR/sweep.toml                 the sweep file, as it was planned
//! DIR/sweep.json                 this plan (written last: the plan is complete)
//! DIR/cells/<variant>/seed-<n>/  one ordinary experiment folder per cell (config.toml,
//!                                identity.json; `lanekeep experiment --resume` runs it)
//! DIR/jobs/<id>.failed           the error of a job's last failed attempt
//! DIR/slurm/                     sbatch scripts, submissions and task logs
//! DIR/report/                    what `lanekeep sweep report` writes
//! ```
//!
//! Jobs: one per base model (cells whose configs have equal
//! [`ExperimentConfig::base_key`]s share one; it is built in the group's first cell and
//! linked into the others), then one per (cell, algorithm), each after its base job.

use std::path::{Path, PathBuf};

use lanekeep_imitation::experiment::{Algorithm, ExperimentConfig, plan_experiment};
use lanekeep_imitation::fsutil::write_atomic;
use serde::{Deserialize, Serialize};

use crate::error::{Result, SweepError};
use crate::file::{Axis, SweepSpec, Variant};

/// `sweep.json`'s format tag.
pub const PLAN_FORMAT: &str = "lanekeep-sweep-plan/1";

/// One cell: a variant at a seed, an experiment folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Its number.
    pub id: usize,
    /// Index into [`Plan::variants`].
    pub variant: usize,
    /// The seed.
    pub seed: u64,
    /// The folder, relative to the sweep folder, `/`-separated.
    pub dir: String,
    /// Index into [`Plan::bases`].
    pub base: usize,
}

/// A base model shared by cells.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaseGroup {
    /// Its number.
    pub id: usize,
    /// The cell it is built in.
    pub owner: usize,
    /// Every cell that starts from it (the owner first).
    pub cells: Vec<usize>,
}

/// What a job runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum JobKind {
    /// Builds base model `base` in its owner cell.
    Base {
        /// Index into [`Plan::bases`].
        base: usize,
    },
    /// Runs `algorithm` in `cell`, after job `after` (its base model).
    Algorithm {
        /// Index into [`Plan::cells`].
        cell: usize,
        /// The algorithm.
        algorithm: Algorithm,
        /// The base job it waits for.
        after: usize,
    },
}

/// One job.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Job {
    /// Its number (what `lanekeep sweep job --job N` and a Slurm array task take).
    pub id: usize,
    /// What it runs.
    #[serde(flatten)]
    pub kind: JobKind,
}

/// A planned sweep (`sweep.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// [`PLAN_FORMAT`].
    pub format: String,
    /// The lanekeep version that planned it.
    pub version: String,
    /// The sweep's name.
    pub name: String,
    /// The sweep file it was planned from.
    pub source: PathBuf,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// The algorithms of every cell.
    pub algorithms: Vec<Algorithm>,
    /// The grid's axes (empty for explicit variants).
    pub axes: Vec<Axis>,
    /// Every variant.
    pub variants: Vec<Variant>,
    /// Every cell, variant-major.
    pub cells: Vec<Cell>,
    /// The base models.
    pub bases: Vec<BaseGroup>,
    /// Every job: the base jobs first.
    pub jobs: Vec<Job>,
    /// What the report shows (plans written before it existed: everything).
    #[serde(default)]
    pub report: crate::file::ReportScope,
}

/// `DIR/sweep.json`.
pub fn plan_path(dir: &Path) -> PathBuf {
    dir.join("sweep.json")
}

/// A folder name from a variant label: letters, digits and `.=,_-` kept, the rest `_`,
/// at most 80 characters.
fn folder_name(index: usize, label: &str) -> String {
    let clean: String = label
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || ".=,_-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .take(80)
        .collect();
    format!("v{index:02}-{clean}")
}

impl Plan {
    /// Expands `spec` into cells, bases and jobs.
    pub fn new(spec: &SweepSpec) -> Self {
        let mut cells = Vec::new();
        let mut bases: Vec<BaseGroup> = Vec::new();
        let mut keys: Vec<serde_json::Value> = Vec::new();
        for (v, row) in spec.configs.iter().enumerate() {
            for (s, cfg) in row.iter().enumerate() {
                let id = cells.len();
                let key = cfg.base_key();
                let base = match keys.iter().position(|k| *k == key) {
                    Some(b) => {
                        bases[b].cells.push(id);
                        b
                    }
                    None => {
                        keys.push(key);
                        bases.push(BaseGroup {
                            id: bases.len(),
                            owner: id,
                            cells: vec![id],
                        });
                        bases.len() - 1
                    }
                };
                cells.push(Cell {
                    id,
                    variant: v,
                    seed: spec.seeds[s],
                    dir: format!(
                        "cells/{}/seed-{}",
                        folder_name(v, &spec.variants[v].label),
                        spec.seeds[s]
                    ),
                    base,
                });
            }
        }
        let algorithms = spec.configs[0][0].algorithms.clone();
        let mut jobs: Vec<Job> = bases
            .iter()
            .map(|b| Job {
                id: b.id,
                kind: JobKind::Base { base: b.id },
            })
            .collect();
        for c in &cells {
            for &a in &algorithms {
                jobs.push(Job {
                    id: jobs.len(),
                    kind: JobKind::Algorithm {
                        cell: c.id,
                        algorithm: a,
                        after: c.base,
                    },
                });
            }
        }
        Self {
            format: PLAN_FORMAT.into(),
            version: env!("CARGO_PKG_VERSION").into(),
            name: spec.name.clone(),
            source: std::path::absolute(&spec.path).unwrap_or_else(|_| spec.path.clone()),
            seeds: spec.seeds.clone(),
            algorithms,
            axes: spec.axes.clone(),
            variants: spec.variants.clone(),
            cells,
            bases,
            jobs,
            report: spec.report,
        }
    }

    /// Cell `id`'s folder inside the sweep folder `dir`.
    pub fn cell_dir(&self, dir: &Path, id: usize) -> PathBuf {
        dir.join(&self.cells[id].dir)
    }

    /// The job `id`, or an error naming the plan.
    pub fn job(&self, dir: &Path, id: usize) -> Result<Job> {
        self.jobs
            .get(id)
            .copied()
            .ok_or_else(|| SweepError::Invalid {
                path: plan_path(dir),
                field: "jobs".into(),
                reason: format!(
                    "has no job {id} (jobs are 0-{})",
                    self.jobs.len().saturating_sub(1)
                ),
            })
    }

    /// One line saying what job `job` runs: `base model 0 (cells/v00-.../seed-7)`.
    pub fn describe(&self, job: &Job) -> String {
        match job.kind {
            JobKind::Base { base } => {
                let b = &self.bases[base];
                format!(
                    "base model {base} in {} (shared by {} cell{})",
                    self.cells[b.owner].dir,
                    b.cells.len(),
                    if b.cells.len() == 1 { "" } else { "s" }
                )
            }
            JobKind::Algorithm {
                cell, algorithm, ..
            } => {
                format!("{} in {}", algorithm.as_str(), self.cells[cell].dir)
            }
        }
    }

    /// Writes the plan into the new (or empty) folder `dir`: every cell's experiment
    /// folder, the sweep file and `sweep.json`, last. Everything is checked before the
    /// first file is written.
    pub fn write(&self, spec: &SweepSpec, dir: &Path) -> Result<()> {
        // Until the first file is written, a refusal leaves the folder as it was found.
        let mut lock = lanekeep_imitation::OutputLock::fresh_folder(dir, "lanekeep sweep plan")?;
        if !lanekeep_imitation::is_empty_folder(dir)? {
            return Err(SweepError::Refused {
                path: dir.to_path_buf(),
                reason: "is not empty: a sweep is planned into a new folder (to continue a \
                         planned sweep, `lanekeep sweep run` it)"
                    .into(),
            });
        }
        let inputs: Vec<PathBuf> = spec
            .configs
            .iter()
            .flatten()
            .flat_map(|c| c.track_paths())
            .chain([spec.path.clone()])
            .collect();
        let inputs: Vec<&Path> = inputs.iter().map(|p| p.as_path()).collect();
        lanekeep_imitation::check_apart(dir, &inputs, "sweep folder")?;
        lock.keep();
        for c in &self.cells {
            plan_experiment(
                &self.cell_dir(dir, c.id),
                &spec.configs[c.variant][spec.seeds.iter().position(|s| *s == c.seed).unwrap_or(0)],
            )?;
        }
        write_atomic(&dir.join("sweep.toml"), spec.text.as_bytes())?;
        lanekeep_imitation::fsutil::write_json_atomic(&plan_path(dir), self)?;
        Ok(())
    }

    /// Reads and checks `DIR/sweep.json`: its format, its version, and that its cells,
    /// bases and jobs refer to each other consistently.
    pub fn load(dir: &Path) -> Result<Self> {
        let path = plan_path(dir);
        if !path.is_file() {
            return Err(SweepError::Refused {
                path: dir.to_path_buf(),
                reason: "is not a planned sweep (no sweep.json): run `lanekeep sweep plan FILE \
                         --out DIR` first"
                    .into(),
            });
        }
        let text = lanekeep_imitation::read_text(&path, lanekeep_imitation::MAX_STATE_BYTES)?;
        let plan: Plan = serde_json::from_str(&text).map_err(|e| SweepError::Invalid {
            path: path.clone(),
            field: "(file)".into(),
            reason: format!("not a sweep plan: {e}"),
        })?;
        let bad = |field: &str, reason: String| SweepError::Invalid {
            path: path.clone(),
            field: field.into(),
            reason,
        };
        if plan.format != PLAN_FORMAT {
            return Err(bad(
                "format",
                format!("is {:?}, this lanekeep reads {PLAN_FORMAT:?}", plan.format),
            ));
        }
        if plan.version != env!("CARGO_PKG_VERSION") {
            return Err(bad(
                "version",
                format!(
                    "planned by lanekeep {}, this is {}: results would mix two programs",
                    plan.version,
                    env!("CARGO_PKG_VERSION")
                ),
            ));
        }
        for (i, c) in plan.cells.iter().enumerate() {
            let safe = c.dir.starts_with("cells/")
                && !c
                    .dir
                    .split('/')
                    .any(|p| p.is_empty() || p == "." || p == "..");
            if c.id != i || c.variant >= plan.variants.len() || c.base >= plan.bases.len() || !safe
            {
                return Err(bad("cells", format!("cell {i} is inconsistent ({c:?})")));
            }
        }
        for (i, b) in plan.bases.iter().enumerate() {
            if b.id != i
                || b.cells.first() != Some(&b.owner)
                || b.cells
                    .iter()
                    .any(|&c| c >= plan.cells.len() || plan.cells[c].base != i)
            {
                return Err(bad("bases", format!("base {i} is inconsistent")));
            }
        }
        for (i, j) in plan.jobs.iter().enumerate() {
            let ok = j.id == i
                && match j.kind {
                    JobKind::Base { base } => base < plan.bases.len(),
                    JobKind::Algorithm {
                        cell,
                        algorithm,
                        after,
                    } => {
                        cell < plan.cells.len()
                            && plan.algorithms.contains(&algorithm)
                            && plan.jobs.get(after).map(|a| a.kind)
                                == Some(JobKind::Base {
                                    base: plan.cells[cell].base,
                                })
                    }
                };
            if !ok {
                return Err(bad("jobs", format!("job {i} is inconsistent")));
            }
        }
        Ok(plan)
    }

    /// The resolved config of cell `id` (its config.toml).
    pub fn cell_config(&self, dir: &Path, id: usize) -> Result<ExperimentConfig> {
        let cdir = self.cell_dir(dir, id);
        Ok(ExperimentConfig::load_saved(
            &lanekeep_imitation::experiment::ExperimentDir(&cdir).config(),
        )?)
    }
}
