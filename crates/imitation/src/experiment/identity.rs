//! An experiment folder's identity: the resolved config and the program's version that
//! produced its data, written with the first file and compared on every resume, so that
//! results never mix two configs or two programs.

use std::path::Path;

use super::config::ExperimentConfig;
use super::layout::{ExperimentDir, IDENTITY};
use super::runner::read_json;
use crate::error::{ImitationError, Result};

/// What produced an experiment folder's data: the resolved config and the program's
/// version, written with the first file and compared on every resume.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct Identity {
    format: String,
    version: String,
    config: serde_json::Value,
}

impl Identity {
    pub(super) fn of(cfg: &ExperimentConfig) -> Self {
        Self {
            format: "lanekeep-experiment-identity/1".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            config: serde_json::to_value(cfg).unwrap_or(serde_json::Value::Null),
        }
    }
}

/// Leaf paths where `a` and `b` differ (`ewc.lambda: 5000.0 -> 500.0`).
fn differences(prefix: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
    use serde_json::Value;
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                differences(
                    &p,
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                    out,
                );
            }
        }
        _ if a == b => {}
        _ => out.push(format!("{prefix}: {a} -> {b}")),
    }
}

/// Refuses to resume `dir` with `cfg` unless `cfg` and this program are what produced it.
pub(super) fn check_identity(dir: &Path, cfg: &ExperimentConfig) -> Result<()> {
    let path = ExperimentDir(dir).identity();
    if !path.is_file() {
        return Err(ImitationError::Refused {
            path,
            reason: "missing: the folder does not say what produced its data (an older \
                     lanekeep, or not an experiment), so it cannot be resumed safely"
                .into(),
        });
    }
    let mut saved: Identity = read_json(&path)?;
    super::validate::drop_derived_json(&mut saved.config);
    super::validate::fill_legacy_json(&mut saved.config);
    let now = Identity::of(cfg);
    if saved.version != now.version {
        return Err(ImitationError::Refused {
            path,
            reason: format!(
                "written by lanekeep {}, this is {}: results would mix two programs",
                saved.version, now.version
            ),
        });
    }
    let mut diff = Vec::new();
    differences("", &saved.config, &now.config, &mut diff);
    if !diff.is_empty() {
        return Err(ImitationError::Refused {
            path: ExperimentDir(dir).config(),
            reason: format!(
                "differs from the config that produced this folder's data ({}): {}; \
                 restore it, or start a new experiment",
                IDENTITY,
                diff.join("; ")
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A folder whose identity an earlier lanekeep wrote, with the `train.seed` it saved
    /// and never read, resumes; any other difference is still refused, naming the field.
    #[test]
    fn an_earlier_identity_resumes_without_its_training_seed_and_nothing_else_differs() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let cfg = ExperimentConfig::preset("tiny", &repo).unwrap();
        let dir = std::env::temp_dir().join(format!("lanekeep-identity-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let write = |edit: &dyn Fn(&mut serde_json::Value)| {
            let mut id = Identity::of(&cfg);
            edit(&mut id.config);
            let text = serde_json::to_string(&id).unwrap();
            std::fs::write(ExperimentDir(&dir).identity(), text).unwrap();
        };
        write(&|_| {});
        check_identity(&dir, &cfg).unwrap();
        assert!(Identity::of(&cfg).config["train"].get("seed").is_none());
        write(&|c| c["train"]["seed"] = 20180423.into());
        check_identity(&dir, &cfg).unwrap();
        write(&|c| {
            c["train"]["seed"] = 20180423.into();
            c["train"]["epochs"] = 3.into();
        });
        let e = check_identity(&dir, &cfg).unwrap_err().to_string();
        assert!(
            e.contains("train.epochs") && !e.contains("train.seed"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
