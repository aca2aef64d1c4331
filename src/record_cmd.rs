//! `lanekeep record` and `lanekeep dataset`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use lanekeep_imitation::{Dataset, DatasetWriter, FrameShape, RecordPlan, record_expert};
use lanekeep_render::{Image, Renderer};
use lanekeep_report::write_atomic;

use crate::DriverKind;
use crate::output::{load_sim_config, load_tracks, print_out};
use crate::render_cmd::BackendArg;

/// Arguments of `lanekeep record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// Track to drive (data is labelled with its file stem).
    #[arg(long)]
    pub track: PathBuf,
    /// Who drives (and labels).
    #[arg(long, value_enum, default_value_t = DriverKind::Expert)]
    pub driver: DriverKind,
    /// Samples to record (5 per simulated second).
    #[arg(long, default_value_t = 901)]
    pub samples: u64,
    /// Experiment seed; run k uses a seed derived from it, the track and k.
    #[arg(long, default_value_t = lanekeep_seed::THESIS_SEED)]
    pub seed: u64,
    /// Iteration number written into each sample's provenance.
    #[arg(long, default_value_t = 0)]
    pub iteration: u32,
    /// Dataset folder: created, or appended to when it already holds a dataset.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Simulator config (TOML); defaults otherwise.
    #[arg(long)]
    pub sim_config: Option<PathBuf>,
    /// Graphics backend.
    #[arg(long, value_enum, default_value_t = BackendArg::Auto)]
    pub backend: BackendArg,
    /// The world the camera sees.
    #[command(flatten)]
    pub world: crate::render_cmd::WorldArgs,
    /// Camera config (TOML: height_m, forward_m, pitch_deg, fov_y_deg, width, height,
    /// supersample, ...); the defaults otherwise.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Which expert drives and labels.
    #[arg(long, value_enum, default_value_t = crate::drive::ExpertArg::Human)]
    pub expert: crate::drive::ExpertArg,
}

/// `lanekeep record`.
pub fn record(args: &RecordArgs) -> Result<()> {
    if args.driver != DriverKind::Expert {
        anyhow::bail!(
            "record drives with --driver expert only: the expert's commands are the labels"
        );
    }
    let mut inputs = vec![args.track.as_path()];
    inputs.extend(args.sim_config.as_deref());
    inputs.extend(args.camera.as_deref());
    lanekeep_imitation::check_apart(&args.out, &inputs, "dataset folder")?;
    let tracks = load_tracks(std::slice::from_ref(&args.track))?;
    let nt = &tracks[0];
    let cfg = load_sim_config(args.sim_config.as_deref())?;
    let cam = crate::output::load_camera_config(args.camera.as_deref())?;
    let mut renderer = Renderer::new(&nt.track, &cam, &args.world.scene(), args.backend.into())
        .context("cannot start the renderer")?;
    let shape = FrameShape {
        width: cam.input_width,
        height: cam.input_height,
        channels: 3,
    };
    // Appending to a dataset, wherever it came from, or starting one in a new or empty
    // folder; never writing into a folder of other files.
    let _lock = if args.out.join("manifest.json").is_file() {
        lanekeep_imitation::OutputLock::folder(&args.out, "lanekeep record")?
    } else {
        lanekeep_imitation::OutputLock::claim_folder(
            &args.out,
            "lanekeep record",
            "lanekeep record",
        )?
    };
    let mut writer = DatasetWriter::create_or_append(&args.out, shape)?;
    let before = writer.len();
    let bar = ProgressBar::new(args.samples).with_style(
        ProgressStyle::with_template(
            "recording [{bar:30}] {pos}/{len} samples, {per_sec}, ~{eta} left",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let plan = RecordPlan {
        samples: args.samples,
        seed: args.seed,
        iteration: args.iteration,
        track_name: nt.stem.clone(),
        max_runs: 1000,
        every: 1.0,
        expert: args.expert.config(6.0),
    };
    let summary = record_expert(&nt.track, &cfg, &mut renderer, &mut writer, &plan, |n| {
        bar.set_position(n)
    })?;
    bar.finish_and_clear();
    print_out(&format!(
        "recorded {} samples on {} in {} run(s) ({:.0} s driven) with {}; {} now holds {} samples\n",
        summary.samples,
        nt.stem,
        summary.runs,
        summary.simulated_s,
        renderer.adapter(),
        args.out.display(),
        before + summary.samples
    ))
}

/// `lanekeep dataset ...`.
#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Verify sizes and checksums and summarise a dataset (samples per track, driver, label range).
    Info {
        /// Dataset folder.
        dir: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Write frames as PNG files (frame-000000.png, ...) next to a copy of the labels.
    Export {
        /// Dataset folder.
        dir: PathBuf,
        /// Output folder.
        #[arg(long, short)]
        out: PathBuf,
        /// Export every k-th sample only.
        #[arg(long, default_value_t = 1)]
        every: usize,
    },
}

/// Runs a `lanekeep dataset` subcommand.
pub fn dataset(cmd: &DatasetCommand) -> Result<()> {
    match cmd {
        DatasetCommand::Info { dir, json } => info(dir, *json),
        DatasetCommand::Export { dir, out, every } => export(dir, out, *every),
    }
}

fn info(dir: &Path, json: bool) -> Result<()> {
    let ds = Dataset::open(dir)?;
    let mut per_track: std::collections::BTreeMap<String, usize> = Default::default();
    let mut expert = 0;
    for s in ds.samples() {
        *per_track.entry(s.track.clone()).or_default() += 1;
        expert += usize::from(s.driver == lanekeep_imitation::Controller::Expert);
    }
    let (lo, hi) = ds
        .samples()
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
            (a.min(s.steering), b.max(s.steering))
        });
    let m = ds.manifest();
    if json {
        let v = serde_json::json!({
            "dir": dir.display().to_string(),
            "samples": ds.len(),
            "frame": m.frame,
            "chunks": m.chunks.len(),
            "per_track": per_track,
            "expert_driven": expert,
            "steering_min": if ds.is_empty() { None } else { Some(lo) },
            "steering_max": if ds.is_empty() { None } else { Some(hi) },
        });
        return print_out(&format!("{}\n", serde_json::to_string_pretty(&v)?));
    }
    let mut o = format!(
        "{}: {} samples of {}x{} RGB in {} chunk(s); checksums ok\n",
        dir.display(),
        ds.len(),
        m.frame.width,
        m.frame.height,
        m.chunks.len()
    );
    for (t, n) in &per_track {
        o.push_str(&format!("  {t}: {n}\n"));
    }
    if !ds.is_empty() {
        o.push_str(&format!(
            "  expert-driven: {expert}; steering labels from {lo:.3} to {hi:.3}\n"
        ));
    }
    print_out(&o)
}

fn export(dir: &Path, out: &Path, every: usize) -> Result<()> {
    if every == 0 {
        anyhow::bail!("--every must be at least 1");
    }
    lanekeep_imitation::check_apart(out, &[dir], "export folder")?;
    let ds = Dataset::open(dir)?;
    let _lock = lanekeep_imitation::OutputLock::claim_folder(
        out,
        "lanekeep dataset export",
        "lanekeep dataset export",
    )?;
    let m = ds.manifest();
    let bar = ProgressBar::new(ds.len().div_ceil(every) as u64);
    let mut n = 0;
    for i in (0..ds.len()).step_by(every) {
        let img = Image {
            width: m.frame.width,
            height: m.frame.height,
            rgb: ds.frame(i)?,
        };
        write_atomic(&out.join(format!("frame-{i:06}.png")), &img.to_png()?)?;
        n += 1;
        bar.inc(1);
    }
    bar.finish_and_clear();
    std::fs::copy(dir.join("labels.csv"), out.join("labels.csv"))
        .with_context(|| format!("{}: cannot copy labels.csv", out.display()))?;
    print_out(&format!(
        "exported {n} frames and labels.csv to {}\n",
        out.display()
    ))
}
