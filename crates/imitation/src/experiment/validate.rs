//! Checking an experiment config: every count and size against its limit, every value
//! against its range, and the settings against each other. Errors name the dotted field.

use std::path::Path;

use super::config::{Algorithm, ExperimentConfig, stem};
use crate::error::ImitationError;

/// A setting out of range or contradicting another: the dotted field and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigIssue {
    /// The dotted key (`base.samples`), or several joined by commas.
    pub field: String,
    /// What is wrong, with the limit where there is one.
    pub reason: String,
}

impl std::fmt::Display for ConfigIssue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl ConfigIssue {
    /// The issue as an error about the config file `path`.
    pub fn at(self, path: &Path) -> ImitationError {
        ImitationError::Invalid {
            path: path.to_path_buf(),
            field: self.field,
            reason: self.reason,
        }
    }
}

/// A [`ConfigIssue`] for `field`.
pub(crate) fn issue(field: &str, reason: impl Into<String>) -> ConfigIssue {
    ConfigIssue {
        field: field.to_string(),
        reason: reason.into(),
    }
}

/// Fields a config may not set because the experiment derives them: (section, key, why).
/// A value there could only be ignored, so it is refused by name before the config is read.
const DERIVED: [(&str, &str, &str); 1] = [(
    "train",
    "seed",
    "is not a setting: every training's seed (its split, shuffling and dropout masks) \
     derives from the experiment's `seed` and the training's name, so a value here would be \
     ignored; set `seed` at the top level (a sweep varies it with `seeds`)",
)];

/// Refuses the fields of [`DERIVED`] in a config's TOML `table`.
pub(crate) fn refuse_derived(table: &toml::Table) -> std::result::Result<(), ConfigIssue> {
    for (section, key, why) in DERIVED {
        if table
            .get(section)
            .and_then(toml::Value::as_table)
            .is_some_and(|t| t.contains_key(key))
        {
            return Err(issue(&format!("{section}.{key}"), why));
        }
    }
    Ok(())
}

/// Drops the fields of [`DERIVED`] from the TOML `table` of a config that an experiment
/// folder saved, where they are no user's setting: lanekeep wrote a `[train] seed` into
/// every saved config of earlier versions and never read it. Says whether one was there.
pub(crate) fn drop_derived(table: &mut toml::Table) -> bool {
    let mut dropped = false;
    for (section, key, _) in DERIVED {
        if let Some(t) = table.get_mut(section).and_then(toml::Value::as_table_mut) {
            dropped |= t.remove(key).is_some();
        }
    }
    dropped
}

/// [`drop_derived`] for the config inside a folder's identity (JSON), so that a folder an
/// earlier lanekeep wrote still resumes: its results cannot depend on a field never read.
pub(crate) fn drop_derived_json(config: &mut serde_json::Value) {
    for (section, key, _) in DERIVED {
        if let Some(t) = config
            .get_mut(section)
            .and_then(serde_json::Value::as_object_mut)
        {
            t.remove(key);
        }
    }
}

/// Gives the config `table` an experiment folder saved the settings it was run with where
/// it predates them: a config saved without an `[expert]` section was driven by the bare
/// pure-pursuit expert, lanekeep's only one then (the default is now the human model),
/// and one without a `[world]` section saw the clean world (the default is now the varied
/// one), and a `[world]` without `relief_m` saw flat ground (written in, so that a default
/// with a relief never changes what such a folder resumes with). Says whether anything was
/// added.
pub(crate) fn fill_legacy(table: &mut toml::Table) -> bool {
    let mut added = false;
    for (section, kind) in [("expert", "pure_pursuit"), ("world", "clean")] {
        if table.contains_key(section) {
            continue;
        }
        let mut t = toml::Table::new();
        t.insert("kind".into(), toml::Value::String(kind.into()));
        table.insert(section.into(), toml::Value::Table(t));
        added = true;
    }
    if let Some(world) = table.get_mut("world").and_then(toml::Value::as_table_mut)
        && !world.contains_key(RELIEF)
    {
        world.insert(RELIEF.into(), toml::Value::Float(0.0));
        added = true;
    }
    added
}

/// The world's field that earlier folders lack (see [`fill_legacy`]).
const RELIEF: &str = "relief_m";

/// [`fill_legacy`] for the config inside a folder's identity (JSON).
pub(crate) fn fill_legacy_json(config: &mut serde_json::Value) {
    let Some(o) = config.as_object_mut() else {
        return;
    };
    if !o.contains_key("expert") {
        o.insert(
            "expert".into(),
            serde_json::to_value(lanekeep_sim::ExpertConfig::pure_pursuit())
                .unwrap_or(serde_json::Value::Null),
        );
    }
    if !o.contains_key("world") {
        o.insert(
            "world".into(),
            serde_json::to_value(lanekeep_render::SceneConfig::clean())
                .unwrap_or(serde_json::Value::Null),
        );
    }
    if let Some(world) = o
        .get_mut("world")
        .and_then(serde_json::Value::as_object_mut)
        && !world.contains_key(RELIEF)
    {
        world.insert(RELIEF.into(), serde_json::json!(0.0));
    }
}

impl ExperimentConfig {
    /// Checks ranges and consistency; the message names the field.
    pub fn validate(&self) -> std::result::Result<(), ConfigIssue> {
        if self.iterations == 0 {
            return Err(issue("iterations", "must be at least 1"));
        }
        if !self.stop_when_all_finished {
            // Once every run finishes, no training track fails and the test track has no
            // failure to find similar stretches for: neither collection phase has anything
            // to collect, so the algorithm would stop there whatever this said.
            return Err(issue(
                "stop_when_all_finished",
                "cannot be false: once every run of an iteration finishes, neither collection \
                 phase has anything left to collect, so an algorithm stops there anyway; set it \
                 to true or leave it out",
            ));
        }
        self.check_limits()?;
        if self.algorithms.is_empty() {
            return Err(issue("algorithms", "must name at least one algorithm"));
        }
        let mut seen = self.algorithms.clone();
        seen.sort();
        seen.dedup();
        if seen.len() != self.algorithms.len() {
            return Err(issue("algorithms", "lists an algorithm twice"));
        }
        if self.tracks.train.is_empty() {
            return Err(issue(
                "tracks.train",
                "must list at least one training track",
            ));
        }
        let stems: Vec<String> = self.track_paths().iter().map(|p| stem(p)).collect();
        for (i, s) in stems.iter().enumerate() {
            if stems[..i].contains(s) {
                return Err(issue(
                    "tracks",
                    format!(
                        "two tracks share the file name {s:?} (names identify tracks in results)"
                    ),
                ));
            }
        }
        if self.base.track >= self.tracks.train.len() {
            return Err(issue(
                "base.track",
                format!(
                    "is {} but there are {} training tracks",
                    self.base.track,
                    self.tracks.train.len()
                ),
            ));
        }
        if self.base.samples == 0 {
            return Err(issue("base.samples", "must be at least 1"));
        }
        if self.collection.budget == 0 || self.collection.max_runs == 0 {
            return Err(issue(
                "collection.budget, collection.max_runs",
                "must be at least 1",
            ));
        }
        let c = &self.collection;
        for (name, v) in [
            ("collection.lead_m", c.lead_m),
            ("collection.after_m", c.after_m),
            ("collection.perturb_amplitude", c.perturb_amplitude),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(issue(name, format!("must be finite and >= 0, got {v}")));
            }
        }
        if !(0.0..=1.0).contains(&c.perturb_rate) {
            return Err(issue(
                "collection.perturb_rate",
                format!("must be in [0, 1], got {}", c.perturb_rate),
            ));
        }
        if !c.classifier_threshold.is_finite() {
            return Err(issue("collection.classifier_threshold", "must be finite"));
        }
        if c.stretches == 0 {
            return Err(issue("collection.stretches", "must be at least 1"));
        }
        if self.evaluation.runs == 0 {
            return Err(issue("evaluation.runs", "must be at least 1"));
        }
        self.train
            .validate()
            .map_err(|e| issue("train", e.to_string()))?;
        if self.train.validation_fraction <= 0.0 {
            return Err(issue(
                "train.validation_fraction",
                "must be above 0: the experiment reports validation and previous-data MSE on \
                 held-out examples",
            ));
        }
        if self.aggregate.epochs == 0 || self.base.epochs == Some(0) {
            return Err(issue("aggregate.epochs, base.epochs", "must be at least 1"));
        }
        let e = &self.ewc;
        if !(e.lambda.is_finite() && e.lambda >= 0.0) {
            return Err(issue(
                "ewc.lambda",
                format!("must be finite and >= 0, got {}", e.lambda),
            ));
        }
        if !(0.0..=1.0).contains(&e.online_gamma) {
            return Err(issue(
                "ewc.online_gamma",
                format!("must be in [0, 1], got {}", e.online_gamma),
            ));
        }
        let ewc_used = self.algorithms.iter().any(|a| a.uses_ewc());
        if ewc_used && (e.fisher_samples == 0 || e.fisher_samples as u64 >= c.budget) {
            return Err(issue(
                "ewc.fisher_samples",
                format!(
                    "({}) must be at least 1 and below collection.budget ({})",
                    e.fisher_samples, c.budget
                ),
            ));
        }
        // The base data's Fisher examples are always held out (one base model serves
        // every algorithm): at least half of it must be left to train on.
        if 2 * e.fisher_samples as u64 > self.base.samples {
            return Err(issue(
                "ewc.fisher_samples",
                format!(
                    "({}) is more than half of base.samples ({}): the base \
                 data's Fisher examples are held out of its training",
                    e.fisher_samples, self.base.samples
                ),
            ));
        }
        if self.rehearsal.capacity == 0 && self.algorithms.contains(&Algorithm::EwcSdRehearsal) {
            return Err(issue("rehearsal.capacity", "must be at least 1"));
        }
        if !(0.0..=1.0).contains(&self.dagger.beta_decay) {
            return Err(issue(
                "dagger.beta_decay",
                format!("must be in [0, 1], got {}", self.dagger.beta_decay),
            ));
        }
        self.safety.validate()?;
        self.sim.validate().map_err(|e| match e {
            lanekeep_sim::SimError::Config { field, reason } => {
                issue(&format!("sim.{field}"), reason)
            }
            other => issue("sim", other.to_string()),
        })?;
        self.expert.validate().map_err(|e| match e {
            // The expert's fields already carry their `expert.` prefix.
            lanekeep_sim::SimError::Config { field, reason } => issue(&field, reason),
            other => issue("expert", other.to_string()),
        })?;
        self.camera.validate().map_err(|e| match e {
            lanekeep_render::RenderError::Invalid { field, reason } => issue(&field, reason),
            other => issue("camera", other.to_string()),
        })?;
        self.world.validate().map_err(|e| match e {
            lanekeep_render::RenderError::Invalid { field, reason } => issue(&field, reason),
            other => issue("world", other.to_string()),
        })?;
        let (w, h) = (self.camera.input_width, self.camera.input_height);
        lanekeep_policy::check_input_size(w, h)
            .map_err(|e| issue("camera.input_width, camera.input_height", e))?;
        Ok(())
    }

    /// Upper limits on every count and size, so that a finite but absurd value (a billion
    /// samples, a 10^6-example batch) is refused at load with the field and the limit named,
    /// not met as an out-of-memory abort hours later. Frames are held in memory (~40 KB
    /// each): the sample limits keep one aggregate under ~8 GB.
    fn check_limits(&self) -> std::result::Result<(), ConfigIssue> {
        let c = &self.collection;
        let counts: [(&str, u64, u64); 14] = [
            ("name (characters)", self.name.chars().count() as u64, 200),
            ("iterations", u64::from(self.iterations), 100),
            ("tracks.train", self.tracks.train.len() as u64, 16),
            (
                "evaluation.extra_tracks",
                self.evaluation.extra_tracks.len() as u64,
                16,
            ),
            ("base.samples", self.base.samples, 100_000),
            ("base.epochs", self.base.epochs.unwrap_or(1) as u64, 10_000),
            ("collection.budget", c.budget, 100_000),
            ("collection.max_runs", u64::from(c.max_runs), 1_000),
            ("collection.stretches", c.stretches as u64, 1_000),
            (
                "collection.perturb_length",
                u64::from(c.perturb_length),
                1_000,
            ),
            ("evaluation.runs", u64::from(self.evaluation.runs), 100),
            ("aggregate.epochs", self.aggregate.epochs as u64, 10_000),
            (
                "ewc.fisher_samples",
                self.ewc.fisher_samples as u64,
                100_000,
            ),
            (
                "rehearsal.capacity",
                self.rehearsal.capacity as u64,
                100_000,
            ),
        ];
        for (field, v, max) in counts {
            if v > max {
                return Err(issue(field, format!("{v} is above the limit of {max}")));
            }
        }
        let reals: [(&str, f64, f64); 4] = [
            ("collection.lead_m", c.lead_m, 10_000.0),
            ("collection.after_m", c.after_m, 10_000.0),
            ("collection.perturb_amplitude", c.perturb_amplitude, 2.0),
            ("ewc.lambda", self.ewc.lambda, 1e12),
        ];
        for (field, v, max) in reals {
            if v > max {
                return Err(issue(field, format!("{v} is above the limit of {max}")));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_earlier_world_without_a_relief_is_given_flat_ground_and_a_later_one_kept() {
        let mut old: toml::Table =
            toml::from_str("[expert]\nkind = \"human\"\n[world]\nkind = \"varied\"\n").unwrap();
        assert!(fill_legacy(&mut old));
        assert_eq!(old["world"]["relief_m"].as_float(), Some(0.0));
        let mut new: toml::Table = toml::from_str(
            "[expert]\nkind = \"human\"\n[world]\nkind = \"varied\"\nrelief_m = 1.5\n",
        )
        .unwrap();
        assert!(!fill_legacy(&mut new));
        assert_eq!(new["world"]["relief_m"].as_float(), Some(1.5));
        let mut json = serde_json::json!({"expert": {}, "world": {"kind": "varied"}});
        fill_legacy_json(&mut json);
        assert_eq!(json["world"]["relief_m"], serde_json::json!(0.0));
    }
}
