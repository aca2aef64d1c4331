//! Slurm: a sweep's jobs as two sbatch job arrays on a shared filesystem. The base jobs
//! are one array; the algorithm jobs are another that starts once every base task has
//! succeeded (`--dependency=afterok`). Each array task runs `lanekeep sweep job DIR --job
//! $SLURM_ARRAY_TASK_ID`, so a task id is a job id. Only jobs not yet done, and not
//! pending or running from an earlier submission (squeue says), are submitted: submitting
//! again after a failure (or a timeout, or a preempted node) resumes the rest. A failed
//! base task cancels the algorithm array waiting for it (`--kill-on-invalid-dep=yes`).

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::error::{Result, SweepError};
use crate::plan::{JobKind, Plan};
use crate::status::is_done;

/// sbatch settings.
#[derive(Debug, Clone, Default)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` (Slurm's formats: `90`, `4:00:00`, `1-00:00:00`).
    pub time: Option<String>,
    /// `--cpus-per-task` (default 2): each task's worker threads.
    pub cpus_per_task: Option<u32>,
    /// The lanekeep binary the tasks run (default: this one).
    pub exe: PathBuf,
}

/// One array script, written and (unless a dry run) submitted.
#[derive(Debug, Clone)]
pub struct ArrayScript {
    /// `base` or `algorithms`.
    pub name: &'static str,
    /// The script's file.
    pub path: PathBuf,
    /// Its text.
    pub text: String,
    /// The job ids it runs.
    pub jobs: Vec<usize>,
    /// Slurm's job id, once submitted.
    pub slurm_id: Option<String>,
}

/// `DIR/slurm/`.
pub fn slurm_dir(dir: &Path) -> PathBuf {
    dir.join("slurm")
}

/// `0-3,7,9-10`: Slurm's array index list.
pub fn ranges(ids: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut i = 0;
    while i < ids.len() {
        let mut j = i;
        while j + 1 < ids.len() && ids[j + 1] == ids[j] + 1 {
            j += 1;
        }
        out.push(if i == j {
            ids[i].to_string()
        } else {
            format!("{}-{}", ids[i], ids[j])
        });
        i = j + 1;
    }
    out.join(",")
}

/// A shell word: single-quoted.
fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// Slurm option values must not break the `#SBATCH` line.
fn check_value(what: &str, v: &str) -> Result<()> {
    if v.is_empty()
        || v.chars()
            .any(|c| c.is_whitespace() || c.is_control() || c == '\'' || c == '"')
    {
        return Err(SweepError::Slurm {
            command: "sbatch".into(),
            reason: format!("{what} {v:?}: must be one word"),
        });
    }
    Ok(())
}

fn script(
    plan: &Plan,
    dir: &Path,
    name: &str,
    jobs: &[usize],
    opts: &SlurmOptions,
) -> Result<String> {
    let logs = slurm_dir(dir);
    let mut s = String::from("#!/bin/bash\n");
    s.push_str(&format!(
        "#SBATCH --job-name=lanekeep-{}-{name}\n",
        sanitize(&plan.name)
    ));
    s.push_str(&format!("#SBATCH --array={}\n", ranges(jobs)));
    s.push_str(&format!("#SBATCH --chdir={}\n", dir.display()));
    s.push_str(&format!(
        "#SBATCH --output={}/{name}-%A_%a.out\n",
        logs.display()
    ));
    s.push_str("#SBATCH --ntasks=1\n");
    s.push_str(&format!(
        "#SBATCH --cpus-per-task={}\n",
        opts.cpus_per_task.unwrap_or(2)
    ));
    if let Some(p) = &opts.partition {
        check_value("--partition", p)?;
        s.push_str(&format!("#SBATCH --partition={p}\n"));
    }
    if let Some(t) = &opts.time {
        check_value("--time", t)?;
        s.push_str(&format!("#SBATCH --time={t}\n"));
    }
    s.push_str(&format!(
        "# The {name} jobs of sweep {:?}: each array task runs the job whose id is its index.\n\
         # Resubmit with `lanekeep sweep submit {} --slurm`: jobs already done are left out.\n\
         set -euo pipefail\n\
         export RAYON_NUM_THREADS=\"${{SLURM_CPUS_PER_TASK:-1}}\"\n\
         exec {} sweep job {} --job \"$SLURM_ARRAY_TASK_ID\"\n",
        plan.name,
        dir.display(),
        quote(&opts.exe.display().to_string()),
        quote(&dir.display().to_string()),
    ));
    Ok(s)
}

fn sanitize(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Writes the array scripts for the jobs of `dir` not yet done into `DIR/slurm/`, and
/// unless `dry_run`, submits them with `sbatch`. The sweep folder must be on a
/// filesystem every node sees.
pub fn submit(
    dir: &Path,
    plan: &Plan,
    opts: &SlurmOptions,
    dry_run: bool,
) -> Result<Vec<ArrayScript>> {
    let dir = std::path::absolute(dir).map_err(SweepError::io(dir))?;
    check_value("the sweep folder", &dir.display().to_string())?;
    let sdir = slurm_dir(&dir);
    std::fs::create_dir_all(&sdir).map_err(SweepError::io(&sdir))?;
    // Tasks of earlier submissions still pending or running are not submitted twice.
    let in_queue: Vec<usize> = if dry_run {
        Vec::new()
    } else {
        queued(&dir)
            .unwrap_or_default()
            .into_iter()
            .map(|(j, _)| j)
            .collect()
    };
    let todo = |base: bool| -> Vec<usize> {
        plan.jobs
            .iter()
            .filter(|j| {
                matches!(j.kind, JobKind::Base { .. }) == base
                    && !is_done(&dir, plan, j)
                    && !in_queue.contains(&j.id)
            })
            .map(|j| j.id)
            .collect()
    };
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let mut arrays = Vec::new();
    let mut base_id: Option<String> = None;
    for (name, jobs) in [("base", todo(true)), ("algorithms", todo(false))] {
        if jobs.is_empty() {
            continue;
        }
        let text = script(plan, &dir, name, &jobs, opts)?;
        let path = sdir.join(format!("{name}-{stamp}.sbatch"));
        lanekeep_imitation::fsutil::write_atomic(&path, text.as_bytes())?;
        let mut a = ArrayScript {
            name,
            path,
            text,
            jobs,
            slurm_id: None,
        };
        if !dry_run {
            let mut cmd = Command::new("sbatch");
            cmd.arg("--parsable");
            if let (Some(id), "algorithms") = (&base_id, name) {
                // A failed base task cancels the array waiting for it (instead of leaving
                // it pending forever), so that submitting again starts clean.
                cmd.arg(format!("--dependency=afterok:{id}"));
                cmd.arg("--kill-on-invalid-dep=yes");
            }
            cmd.arg(&a.path);
            let id = run(&mut cmd)?;
            // `--parsable` prints `id` or `id;cluster`.
            let id = id.split(';').next().unwrap_or("").trim().to_string();
            if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
                return Err(SweepError::Slurm {
                    command: format!("sbatch --parsable {}", a.path.display()),
                    reason: format!("printed {id:?}, not a job id"),
                });
            }
            if name == "base" {
                base_id = Some(id.clone());
            }
            a.slurm_id = Some(id);
        }
        arrays.push(a);
    }
    if !dry_run && !arrays.is_empty() {
        let record: Vec<serde_json::Value> = arrays
            .iter()
            .map(|a| serde_json::json!({"array": a.name, "slurm_id": a.slurm_id, "jobs": a.jobs, "script": a.path}))
            .collect();
        let path = sdir.join("submitted.json");
        let mut all: Vec<serde_json::Value> = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default();
        all.extend(record);
        lanekeep_imitation::fsutil::write_json_atomic(&path, &all)?;
    }
    Ok(arrays)
}

fn run(cmd: &mut Command) -> Result<String> {
    let line = format!("{cmd:?}");
    let out = cmd.output().map_err(|e| SweepError::Slurm {
        command: line.clone(),
        reason: if e.kind() == std::io::ErrorKind::NotFound {
            "not found: is Slurm installed on this machine (its client commands on PATH)?".into()
        } else {
            e.to_string()
        },
    })?;
    if !out.status.success() {
        return Err(SweepError::Slurm {
            command: line,
            reason: format!(
                "exited with {}: {}",
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            ),
        });
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The sweep's array tasks Slurm still knows (pending or running), as (job id, Slurm
/// state), from `squeue`; `None` when Slurm is not there or nothing was submitted.
pub fn queued(dir: &Path) -> Option<Vec<(usize, String)>> {
    let text = std::fs::read_to_string(slurm_dir(dir).join("submitted.json")).ok()?;
    let all: Vec<serde_json::Value> = serde_json::from_str(&text).ok()?;
    let ids: Vec<String> = all
        .iter()
        .filter_map(|a| a.get("slurm_id").and_then(|v| v.as_str()).map(String::from))
        .collect();
    if ids.is_empty() {
        return None;
    }
    let out = run(Command::new("squeue").args([
        "--noheader",
        "--array",
        "--format=%i %T",
        &format!("--jobs={}", ids.join(",")),
    ]))
    .ok()?;
    let mut tasks = Vec::new();
    for line in out.lines() {
        let mut parts = line.split_whitespace();
        let (Some(id), Some(state)) = (parts.next(), parts.next()) else {
            continue;
        };
        // `123_4` is task 4 of array 123; `123_[5-9]` are pending tasks not yet split.
        if let Some((_, task)) = id.split_once('_') {
            let task = task.trim_matches(|c| c == '[' || c == ']');
            for piece in task.split(',') {
                let piece = piece.split('%').next().unwrap_or(piece);
                match piece.split_once('-') {
                    Some((a, b)) => {
                        if let (Ok(a), Ok(b)) = (a.parse::<usize>(), b.parse::<usize>()) {
                            tasks.extend((a..=b).map(|t| (t, state.to_string())));
                        }
                    }
                    None => {
                        if let Ok(t) = piece.parse() {
                            tasks.push((t, state.to_string()));
                        }
                    }
                }
            }
        }
    }
    Some(tasks)
}
