//! `lanekeep train`: behaviour cloning on recorded datasets.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use lanekeep_imitation::Dataset;
use lanekeep_policy::{Architecture, Examples, PilotNet, TrainConfig, save_checkpoint, train};

use crate::output::{print_out, write_json};

/// Arguments of `lanekeep train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Dataset folders to train on (repeat the flag to aggregate several).
    #[arg(long = "dataset", required = true)]
    pub datasets: Vec<PathBuf>,
    /// Passes over the data (the thesis: 75 for SafeDAGGER, 28 otherwise).
    #[arg(long, default_value_t = 28)]
    pub epochs: usize,
    /// Seed of the initial weights, the validation split, shuffling and dropout.
    #[arg(long, default_value_t = lanekeep_seed::THESIS_SEED)]
    pub seed: u64,
    /// Fraction held out for validation MSE.
    #[arg(long, default_value_t = 0.1)]
    pub validation: f64,
    /// Output checkpoint path without extension: writes PATH.safetensors, PATH.json and
    /// PATH.train.json (per-epoch MSE).
    #[arg(long, short)]
    pub out: PathBuf,
}

/// `lanekeep train`.
pub fn run(args: &TrainArgs) -> Result<()> {
    let inputs: Vec<&std::path::Path> = args.datasets.iter().map(|d| d.as_path()).collect();
    for ext in ["safetensors", "json", "train.json", "lock"] {
        lanekeep_imitation::check_apart(&args.out.with_extension(ext), &inputs, "model")?;
    }
    // A model is replaced only where one of ours is: never someone's file of that name.
    let is_checkpoint = |head: &str| head.contains("\"format\": \"lanekeep-policy\"");
    let meta = args.out.with_extension("json");
    lanekeep_imitation::check_replaceable(&meta, "checkpoint", is_checkpoint)?;
    for ext in ["safetensors", "train.json"] {
        let p = args.out.with_extension(ext);
        if p.exists() && !meta.exists() {
            lanekeep_imitation::check_replaceable(&p, "checkpoint", |_| false)?;
        }
    }
    lanekeep_imitation::check_replaceable(
        &args.out.with_extension("train.json"),
        "training report",
        |head| head.contains("\"train_mse\""),
    )?;
    if let Some(dir) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        crate::output::ensure_dir(dir)?;
    }
    let _lock = lanekeep_imitation::OutputLock::beside(&args.out, "lanekeep train")?;
    let mut frames = Vec::new();
    let mut labels = Vec::new();
    let mut sources = Vec::new();
    for d in &args.datasets {
        let ds = Dataset::open(d)?;
        let m = ds.manifest();
        lanekeep_policy::check_input_size(m.frame.width, m.frame.height)
            .map_err(|e| anyhow::anyhow!("{}: {e}", d.display()))?;
        frames.extend_from_slice(&ds.all_frames()?);
        labels.extend(ds.samples().iter().map(|s| s.steering as f32));
        sources.push(serde_json::json!({"dir": d.display().to_string(), "samples": ds.len()}));
    }
    let cfg = TrainConfig {
        epochs: args.epochs,
        seed: args.seed,
        validation_fraction: args.validation,
        ..TrainConfig::default()
    };
    cfg.validate()?;
    let device = candle_core::Device::Cpu;
    let net = PilotNet::new(Architecture::default(), args.seed, &device)?;
    let bar = ProgressBar::new(1).with_style(
        ProgressStyle::with_template(
            "training [{bar:30}] step {pos}/{len}, {per_sec}, ~{eta} left",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let report = train(
        &net,
        &Examples {
            frames: &frames,
            labels: &labels,
        },
        &cfg,
        None,
        |s, total| {
            bar.set_length(total as u64);
            bar.set_position(s as u64);
        },
    )?;
    bar.finish_and_clear();
    if let Some(dir) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        crate::output::ensure_dir(dir)?;
    }
    let info = serde_json::json!({"train": cfg, "data": sources, "examples": labels.len()});
    save_checkpoint(&args.out, &net, None, info).context("cannot save the checkpoint")?;
    write_json(&args.out.with_extension("train.json"), &report)?;
    let last = |v: &[f64]| v.last().copied().unwrap_or(f64::NAN);
    print_out(&format!(
        "trained on {} examples ({} held out) for {} epochs in {:.1} s: train MSE {:.5}, validation MSE {:.5}\nwrote {}.safetensors and .json\n",
        report.train_examples,
        report.validation_examples,
        cfg.epochs,
        report.seconds,
        last(&report.train_mse),
        last(&report.validation_mse),
        args.out.display()
    ))
}
