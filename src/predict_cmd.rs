//! `lanekeep predict`: a checkpoint's steering output for every frame of a dataset, as
//! CSV beside the labels and provenance, for outside checks of a trained network.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use lanekeep_imitation::Dataset;
use lanekeep_policy::{FRAME_BYTES, load_checkpoint};

use crate::output::print_out;

/// Arguments of `lanekeep predict`.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// Checkpoint path without extension (as `lanekeep train --out` or an experiment's
    /// `.../model`).
    #[arg(long)]
    pub model: PathBuf,
    /// Dataset folder whose frames are fed to the network.
    #[arg(long)]
    pub dataset: PathBuf,
    /// Output CSV: index, label, prediction and each sample's provenance.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Frames per network call. 1 (the default) gives exactly what the closed loop's
    /// one-frame calls give; larger batches are faster but can differ in the last bits
    /// (the convolution kernels block differently).
    #[arg(long, default_value_t = 1)]
    pub batch: usize,
}

/// The prediction CSV's header row.
const PREDICT_HEADER: &str = "index,label,prediction,iteration,track,run,decision,s_m,lateral_m,heading_error_rad,driver,safe\n";

/// `lanekeep predict`.
pub fn run(args: &PredictArgs) -> Result<()> {
    let (weights, meta) = (
        args.model.with_extension("safetensors"),
        args.model.with_extension("json"),
    );
    lanekeep_imitation::check_apart(
        &args.out,
        &[args.dataset.as_path(), &weights, &meta],
        "output",
    )?;
    lanekeep_imitation::check_replaceable(&args.out, "prediction CSV", |head| {
        head.starts_with(PREDICT_HEADER)
    })?;
    if args.batch == 0 {
        anyhow::bail!("--batch must be at least 1");
    }
    let ck = load_checkpoint(&args.model, &candle_core::Device::Cpu)?;
    let ds = Dataset::open(&args.dataset)?;
    let m = ds.manifest();
    lanekeep_policy::check_input_size(m.frame.width, m.frame.height)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.dataset.display()))?;
    let frames = ds.all_frames()?;
    let mut text = String::from(PREDICT_HEADER);
    let samples = ds.samples();
    for (b, chunk) in frames.chunks(args.batch * FRAME_BYTES).enumerate() {
        let pred = ck.net.predict(chunk)?;
        for (k, p) in pred.iter().enumerate() {
            let i = b * args.batch + k;
            if !p.is_finite() {
                anyhow::bail!(
                    "{}: the network's output for frame {i} of {} is {p}",
                    args.model.display(),
                    args.dataset.display()
                );
            }
            let s = &samples[i];
            let driver = serde_json::to_value(s.driver)?;
            writeln!(
                text,
                "{i},{},{p:e},{},{},{},{},{:.3},{:.4},{:.5},{},{}",
                s.steering as f32,
                s.iteration,
                s.track,
                s.run,
                s.decision,
                s.s_m,
                s.lateral_m,
                s.heading_error_rad,
                driver.as_str().unwrap_or_default(),
                s.safe
            )?;
        }
    }
    if let Some(dir) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        crate::output::ensure_dir(dir)?;
    }
    lanekeep_report::write_atomic(&args.out, text.as_bytes())
        .with_context(|| format!("{}: cannot write", args.out.display()))?;
    print_out(&format!(
        "predicted {} frames of {} with {}; wrote {}\n",
        ds.len(),
        args.dataset.display(),
        args.model.display(),
        args.out.display()
    ))
}
