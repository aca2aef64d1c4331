//! `report/fidelity.md`: an experiment read against the thesis's own tables, algorithm by
//! algorithm: the first iteration with every run finished, test-track completion per
//! iteration, where the test runs failed, the MSEs and the samples, side by side, with the
//! settings that decide the comparison (tracks, expert, supervisor, Fisher kind) stated.

use std::fmt::Write as _;

use lanekeep_imitation::experiment::{Algorithm, ExperimentConfig, Results, RunResult};

use crate::experiment::{first_all_finished, last_iteration};
use crate::tables::completion;
use crate::thesis::{Thesis, ThesisAlgorithm};

fn or_na(v: Option<String>) -> String {
    v.unwrap_or_else(|| "N/A".into())
}

fn list(v: &[f64]) -> String {
    if v.is_empty() {
        "-".into()
    } else {
        v.iter()
            .map(|d| format!("{d:.1}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

fn ours_failures(r: &Results, a: Algorithm, i: u32, test: &str) -> Option<Vec<f64>> {
    let runs: Vec<&RunResult> = r
        .runs
        .iter()
        .filter(|x| x.algorithm == a && x.iteration == i && x.track == test)
        .collect();
    (!runs.is_empty()).then(|| {
        runs.iter()
            .filter(|x| !x.finished)
            .map(|x| x.distance_m)
            .collect()
    })
}

fn settings(r: &Results, cfg: Option<&ExperimentConfig>) -> String {
    let mut s = String::new();
    let Some(c) = cfg else {
        s.push_str(
            "The experiment's config.toml could not be read: its settings are not stated.\n\n",
        );
        return s;
    };
    let safety = match c.collection.safety {
        lanekeep_imitation::experiment::SafetyMode::Supervisor => format!(
            "the supervisor (the expert takes over when the time to line crossing is under {} s \
             for {} decisions, or beyond {} m or {} degrees): the thesis's human stand-in",
            c.safety.ttc_s,
            c.safety.ttc_decisions,
            c.safety.max_lateral_m,
            c.safety.max_heading_error_deg
        ),
        lanekeep_imitation::experiment::SafetyMode::Rule => format!(
            "SafeDAgger's rule (the policy off the expert by more than tau = {} for {} decisions), \
             not the thesis's human",
            c.safety.tau, c.safety.k
        ),
        lanekeep_imitation::experiment::SafetyMode::Classifier => {
            "SafeDAgger's learned safety classifier, not the thesis's human".into()
        }
    };
    let kind = serde_json::to_value(c.expert.kind).ok();
    let expert = match kind.as_ref().and_then(|v| v.as_str()) {
        Some("human") => {
            let h = &c.expert.human;
            format!(
                "the human-like joystick driver (reaction {} s, arm lag {} s, correction gain                  {}, remnant {} of full lock, a line wandering {} m inside the lane) on pure                  pursuit, the thesis's person at a joystick",
                h.reaction_s, h.neuromuscular_s, h.gain, h.remnant_sd, h.wander_sd_m
            )
        }
        _ => "the bare pure-pursuit controller (noise-free labels, not the thesis's human)".into(),
    };
    let fisher = match serde_json::to_value(c.ewc.fisher)
        .ok()
        .as_ref()
        .and_then(|v| v.as_str())
    {
        Some("output") => "output-gradient (Gaussian-likelihood)",
        Some("empirical") => "empirical (squared loss gradients)",
        _ => "unnamed",
    };
    let coverage = match c.base.coverage {
        lanekeep_imitation::experiment::Coverage::Lap => "spread over one whole lap",
        lanekeep_imitation::experiment::Coverage::Start => "from the start of the track on",
    };
    let _ = writeln!(
        s,
        "Settings that decide the comparison:\n\n\
         - Tracks: {} (test: `{}`).\n\
         - The expert who drives the takeovers and labels the data: {expert}; steering \
         actuator lag {} s.\n\
         - Who takes over while collecting: {safety}.\n\
         - EWC: lambda {} with the {fisher} Fisher from {} held-out examples per task. The \
         thesis does not say which Fisher it used; with lambda fixed, the kind sets how stiff \
         the penalty is.\n\
         - Base data: {} expert frames of `{}`, {coverage}.\n\
         - Protocol: up to {} iterations of {} samples, {} / {} epochs, {} runs per track \
         (the thesis: 10, ~450, 28 / 75, 3).\n",
        r.tracks
            .iter()
            .map(|t| format!("`{t}`"))
            .collect::<Vec<_>>()
            .join(", "),
        c.tracks.test.display(),
        c.sim.vehicle.steer_lag_s,
        c.ewc.lambda,
        c.ewc.fisher_samples,
        c.base.samples,
        r.tracks.first().cloned().unwrap_or_default(),
        c.iterations,
        c.collection.budget,
        c.train.epochs,
        c.aggregate.epochs,
        c.evaluation.runs,
    );
    s
}

fn algorithm_section(r: &Results, a: Algorithm, t: &ThesisAlgorithm, test_len: f64) -> String {
    let test = r.tracks.last().cloned().unwrap_or_default();
    let ours_completion: Vec<(u32, f64)> = completion(r)
        .into_iter()
        .find(|(x, _)| *x == a)
        .map(|(_, p)| p)
        .unwrap_or_default();
    let last = last_iteration(r, a).max(t.iterations_run);
    let mut s = format!("## {} (thesis table {})\n\n", a.label(), t.table);
    let _ = writeln!(
        s,
        "First iteration with every run on every track finished: thesis {}, lanekeep {}.\n",
        or_na(t.first_all_finished().map(|i| i.to_string())),
        or_na(first_all_finished(r, a).map(|i| i.to_string()))
    );
    s.push_str(
        "| Iteration | test completion, thesis | lanekeep | failed test runs ended at (m), thesis | lanekeep | validation MSE / previous data, thesis | lanekeep | samples, thesis | lanekeep |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for i in 0..=last {
        let it = r
            .iterations
            .iter()
            .find(|x| x.algorithm == a && x.iteration == i);
        let th_c = (i > 0)
            .then(|| t.test_completion(i, test_len))
            .flatten()
            .map(|v| format!("{v:.0} %"));
        let our_c = ours_completion
            .iter()
            .find(|p| p.0 == i)
            .map(|p| format!("{:.0} %", p.1));
        let th_f = (i > 0 && i <= t.iterations_run).then(|| list(&t.test_failures(i)));
        let our_f = ours_failures(r, a, i, &test).map(|v| list(&v));
        let th_m = (i > 0)
            .then(|| t.mse.get(i as usize - 1))
            .flatten()
            .map(|v| {
                v.iter()
                    .map(|m| format!("{m:.5}"))
                    .collect::<Vec<_>>()
                    .join(" / ")
            });
        let our_m = match (i, &r.base) {
            (0, Some(b)) => Some(format!("{:.5}", b.validation_mse)),
            _ => it.map(|x| format!("{:.5} / {:.5}", x.validation_mse, x.previous_data_mse)),
        };
        // The base data: the thesis's 901 examples.
        let th_s = if i == 0 {
            Some("901".to_string())
        } else {
            t.samples.get(i as usize - 1).map(|v| v.to_string())
        };
        let our_s = match (i, &r.base) {
            (0, Some(b)) => Some(b.samples.to_string()),
            _ => it.map(|x| x.samples.to_string()),
        };
        let label = if i == 0 {
            "0 (base)".to_string()
        } else {
            i.to_string()
        };
        let _ = writeln!(
            s,
            "| {label} | {} | {} | {} | {} | {} | {} | {} | {} |",
            or_na(th_c),
            or_na(our_c),
            or_na(th_f),
            or_na(our_f),
            or_na(th_m),
            or_na(our_m),
            or_na(th_s),
            or_na(our_s)
        );
    }
    if a.uses_ewc() {
        let shares: Vec<String> = r
            .iterations
            .iter()
            .filter(|x| x.algorithm == a)
            .map(|x| {
                x.ewc_penalty_share
                    .last()
                    .map_or("N/A".into(), |v| format!("{:.1} %", 100.0 * v))
            })
            .collect();
        let _ = writeln!(
            s,
            "\nThe EWC penalty's share of the training loss in the last epoch, iteration 1 on: {}.",
            shares.join(", ")
        );
    }
    s.push('\n');
    s
}

/// The fidelity report of `r` (run with `cfg`) against the thesis.
pub fn fidelity_md(r: &Results, cfg: Option<&ExperimentConfig>) -> String {
    let th = Thesis::reference();
    let test_len = th.track_lengths_m[2];
    let mut s = format!("# Experiment `{}` against the thesis\n\n", r.name);
    s.push_str(
        "The thesis's tables 4.1-4.6 (from `assets/reference/thesis.toml`) beside this \
         experiment's. Test completion is the mean over runs of the share of the test track \
         driven; a failed run's position is its distance driven.\n\n",
    );
    s.push_str(&settings(r, cfg));
    s.push_str("\n| Algorithm | first iteration with every run finished, thesis | lanekeep |\n|---|---|---|\n");
    for t in &th.algorithm {
        if !r.algorithms.contains(&t.name) {
            continue;
        }
        let _ = writeln!(
            s,
            "| {} | {} | {} |",
            t.name.label(),
            or_na(t.first_all_finished().map(|i| i.to_string())),
            or_na(first_all_finished(r, t.name).map(|i| i.to_string()))
        );
    }
    // The base model: the thesis says it drives 200 to 800 m depending on the track.
    let base: Vec<String> = r
        .tracks
        .iter()
        .map(|tr| {
            let d: Vec<f64> = r
                .runs
                .iter()
                .filter(|x| {
                    x.iteration == 0 && &x.track == tr && Some(&x.algorithm) == r.algorithms.first()
                })
                .map(|x| x.distance_m)
                .collect();
            format!("`{tr}` {}", list(&d))
        })
        .collect();
    let _ = writeln!(
        s,
        "\nThe base model drove {} m (the thesis: \"{:.0} to {:.0} meters depending on the track\").\n",
        base.join("; "),
        th.base_distance_m[0],
        th.base_distance_m[1]
    );
    for t in &th.algorithm {
        if r.algorithms.contains(&t.name) {
            s.push_str(&algorithm_section(r, t.name, t, test_len));
        }
    }
    let others: Vec<&str> = r
        .algorithms
        .iter()
        .filter(|a| th.get(**a).is_none())
        .map(|a| a.label())
        .collect();
    if !others.is_empty() {
        let _ = writeln!(
            s,
            "Not in the thesis, so not compared here: {}.",
            others.join(", ")
        );
    }
    s
}
