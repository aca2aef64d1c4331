//! `lanekeep drive`: runs a driver over tracks, writes the thesis-style table, `runs.json`,
//! trajectories and maps.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use lanekeep_imitation::renderers::Sight;
use lanekeep_imitation::{
    PolicyDriver, SafetyConfig, Watch, camera_pose, drive_supervised, drive_with_camera, run_round,
};
use lanekeep_policy::{PilotNet, load_checkpoint};
use lanekeep_render::{CameraConfig, Renderer, SceneConfig};
use lanekeep_report::{MapOptions, MapPath, write_atomic, write_map};
use lanekeep_sim::{
    Driver, EndReason, ExpertConfig, ExpertKind, RunRecord, SimConfig, run_episode,
};
use serde::Serialize;

use crate::DriverKind;
use crate::output::{NamedTrack, ensure_dir, load_sim_config, load_tracks, write_json};

/// Arguments of `lanekeep drive`.
#[derive(Debug, Args)]
pub struct DriveArgs {
    /// Who steers.
    #[arg(long, value_enum, default_value_t = DriverKind::Expert)]
    pub driver: DriverKind,
    /// Track files to drive, in table order (repeat the flag); the thesis's three by default.
    #[arg(long = "track", default_values = ["tracks/train1.toml", "tracks/train2.toml", "tracks/test.toml"])]
    pub tracks: Vec<PathBuf>,
    /// Runs per track (each with its own seed stream).
    #[arg(long, default_value_t = 3)]
    pub runs: u32,
    /// Experiment seed; each run's seed derives from it, the track's name and the run number.
    #[arg(long, default_value_t = lanekeep_seed::THESIS_SEED)]
    pub seed: u64,
    /// Output folder (created if missing; files in it are replaced atomically).
    #[arg(long, short)]
    pub out: PathBuf,
    /// Simulator config (TOML: rates, speed, vehicle, noise); defaults otherwise.
    #[arg(long)]
    pub sim_config: Option<PathBuf>,
    /// Parallel runs (0: one per core). Results do not depend on it.
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// Save the camera's model input (200x66 PNG) at every decision under
    /// DIR/<track>-run<k>/ (rendering makes the drive slower).
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// With --frames, also save the full 800x600 frame every this many decisions (0: never).
    #[arg(long, default_value_t = 0)]
    pub full_frames_every: u64,
    /// Graphics backend for --frames.
    #[arg(long, value_enum, default_value_t = crate::render_cmd::BackendArg::Auto)]
    pub backend: crate::render_cmd::BackendArg,
    /// The world the camera sees (the policy and --frames).
    #[command(flatten)]
    pub world: crate::render_cmd::WorldArgs,
    /// Camera config for the policy and --frames (TOML: height_m, forward_m, pitch_deg, fov_y_deg, width, height,
    /// supersample, ...); the defaults otherwise.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// With `--driver policy`: the expert takes over when the policy drifts (the safety
    /// rule of the imitation loop) and hands back; runs.json then counts the takeovers
    /// needed to get through each track (the thesis's proposed metric).
    #[arg(long)]
    pub supervised: bool,
    /// With --supervised: what makes the expert take over, besides the lane and heading
    /// limits: `supervisor` (the car is about to cross a lane line, as a person in the seat
    /// would judge) or `rule` (SafeDAgger's: the policy disagrees with the expert).
    #[arg(long, value_enum, default_value_t = TakeoverArg::Supervisor)]
    pub takeover: TakeoverArg,
    /// Checkpoint for `--driver policy` (path without extension, as `lanekeep train --out`).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Pure-pursuit look-ahead, metres.
    #[arg(long, default_value_t = 6.0)]
    pub lookahead: f64,
    /// Which expert drives (`--driver expert`) and supervises (`--supervised`).
    #[arg(long, value_enum, default_value_t = ExpertArg::Human)]
    pub expert: ExpertArg,
    /// The expert's settings (TOML: an experiment's `[expert]` table, e.g. `kind`,
    /// `lookahead_m`, `[human] reaction_s`); replaces --expert and --lookahead.
    #[arg(long, conflicts_with_all = ["expert", "lookahead"])]
    pub expert_config: Option<PathBuf>,
}

/// `--expert`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExpertArg {
    /// The human-like joystick driver on the pure-pursuit controller (the experiments'
    /// default): reaction delay, arm lag, correlated noise, a wandering line.
    Human,
    /// The pure-pursuit controller alone.
    PurePursuit,
}

impl ExpertArg {
    /// The expert's config with look-ahead `lookahead_m` and the human model's defaults.
    pub fn config(self, lookahead_m: f64) -> ExpertConfig {
        ExpertConfig {
            kind: match self {
                ExpertArg::Human => ExpertKind::Human,
                ExpertArg::PurePursuit => ExpertKind::PurePursuit,
            },
            lookahead_m,
            ..ExpertConfig::default()
        }
    }
}

/// `--takeover`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TakeoverArg {
    /// Time to line crossing under a second.
    Supervisor,
    /// SafeDAgger's disagreement rule.
    Rule,
}

/// One line of `runs.json`.
#[derive(Debug, Serialize)]
struct RunRow<'a> {
    track: &'a str,
    run: u32,
    seed: u64,
    driver: &'a str,
    distance_m: f64,
    progress_m: f64,
    track_length_m: f64,
    finished: bool,
    end: EndReason,
    end_s_m: f64,
    end_x_m: f64,
    end_y_m: f64,
    duration_s: f64,
    max_abs_lateral_m: f64,
    mean_abs_lateral_m: f64,
    /// With --supervised: expert takeovers needed to get through (the thesis's proposed metric).
    #[serde(skip_serializing_if = "Option::is_none")]
    takeovers: Option<u32>,
}

#[derive(Debug, Serialize)]
struct Resolved<'a> {
    driver: &'a str,
    tracks: Vec<String>,
    runs: u32,
    seed: u64,
    lookahead_m: f64,
    /// The expert who drives or supervises.
    expert: ExpertConfig,
    /// Checkpoint of `--driver policy`.
    model: Option<String>,
    /// Graphics backend asked for when the camera is on: GL llvmpipe and Vulkan lavapipe
    /// round a few pixels differently, and a policy's runs follow its frames.
    backend: Option<String>,
    /// The world the camera saw, when it was on.
    world: Option<SceneConfig>,
    sim: &'a SimConfig,
    camera: &'a CameraConfig,
}

/// The driver of the run with seed `seed`.
fn make_driver<'a>(
    args: &DriveArgs,
    net: Option<&'a PilotNet>,
    (cfg, expert): (&SimConfig, &ExpertConfig),
    seed: u64,
) -> Box<dyn Driver + Send + 'a> {
    match (args.driver, net) {
        (DriverKind::Policy, Some(net)) => Box::new(PolicyDriver::new(net)),
        _ => Box::new(expert.build(cfg, seed)),
    }
}

/// `lanekeep drive`.
pub fn run(args: &DriveArgs) -> Result<()> {
    if args.runs == 0 {
        anyhow::bail!("--runs must be at least 1");
    }
    if !(args.lookahead.is_finite() && args.lookahead > 0.5) {
        anyhow::bail!(
            "--lookahead must be a number above 0.5 m, got {}",
            args.lookahead
        );
    }
    let net = match (args.driver, &args.model) {
        (DriverKind::Policy, Some(m)) => Some(load_checkpoint(m, &candle_core::Device::Cpu)?.net),
        (DriverKind::Policy, None) => {
            anyhow::bail!("--driver policy needs --model PATH (a checkpoint from lanekeep train)")
        }
        (DriverKind::Expert, _) => None,
    };
    if args.supervised && args.driver != DriverKind::Policy {
        anyhow::bail!("--supervised needs --driver policy (the expert supervises the policy)");
    }
    let model_files: Vec<PathBuf> = args
        .model
        .iter()
        .flat_map(|m| [m.with_extension("json"), m.with_extension("safetensors")])
        .collect();
    let mut inputs: Vec<&std::path::Path> = args.tracks.iter().map(|t| t.as_path()).collect();
    inputs.extend(model_files.iter().map(|m| m.as_path()));
    inputs.extend(args.sim_config.as_deref());
    inputs.extend(args.expert_config.as_deref());
    inputs.extend(args.camera.as_deref());
    lanekeep_imitation::check_apart(&args.out, &inputs, "output folder")?;
    if let Some(frames) = &args.frames {
        lanekeep_imitation::check_apart(frames, &inputs, "frames folder")?;
    }
    let tracks = load_tracks(&args.tracks)?;
    let cfg = load_sim_config(args.sim_config.as_deref())?;
    let expert = match &args.expert_config {
        Some(p) => ExpertConfig::load(p)?,
        None => args.expert.config(args.lookahead),
    };
    let cam = crate::output::load_camera_config(args.camera.as_deref())?;
    let world = args.world.scene();
    if net.is_some() {
        lanekeep_policy::check_input_size(cam.input_width, cam.input_height)
            .map_err(|e| anyhow::anyhow!("camera.input_width, input_height: {e}"))?;
    }
    let _lock = lanekeep_imitation::OutputLock::claim_folder(
        &args.out,
        "lanekeep drive",
        "lanekeep drive",
    )?;
    let traj_dir = args.out.join("trajectories");
    ensure_dir(&traj_dir)?;
    let driver_name = make_driver(args, net.as_ref(), (&cfg, &expert), args.seed)
        .name()
        .to_string();
    write_json(
        &args.out.join("config.json"),
        &Resolved {
            driver: &driver_name,
            tracks: args
                .tracks
                .iter()
                .map(|p| p.display().to_string())
                .collect(),
            runs: args.runs,
            seed: args.seed,
            lookahead_m: expert.lookahead_m,
            expert,
            model: args.model.as_ref().map(|m| m.display().to_string()),
            backend: (net.is_some() || args.frames.is_some())
                .then(|| format!("{:?}", args.backend).to_lowercase()),
            world: (net.is_some() || args.frames.is_some()).then_some(world),
            sim: &cfg,
            camera: &cam,
        },
    )?;

    let jobs: Vec<(usize, u32)> = (0..tracks.len())
        .flat_map(|t| (1..=args.runs).map(move |r| (t, r)))
        .collect();
    let bar = ProgressBar::new(jobs.len() as u64).with_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} runs, {elapsed} elapsed, ~{eta} left",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix("driving");
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.jobs)
        .build()
        .context("cannot start worker threads")?;
    // The experiment's round: the same seeds, order and renderer cache. The policy sees
    // only the camera; the expert needs it only for --frames.
    let names: Vec<(&str, &lanekeep_track::Track)> = tracks
        .iter()
        .map(|nt| (nt.stem.as_str(), &nt.track))
        .collect();
    let camera = (args.frames.is_some() || net.is_some()).then_some(Sight {
        camera: &cam,
        world: &world,
        backend: args.backend.into(),
    });
    let results: Vec<(RunRecord, Option<u32>)> = pool.install(|| {
        run_round(
            &names,
            args.runs,
            1,
            args.seed,
            camera,
            &|done, _| bar.set_position(done),
            |job, renderer| {
                let nt = &tracks[job.track_index];
                let mut d = make_driver(args, net.as_ref(), (&cfg, &expert), job.seed);
                match renderer {
                    None => Ok((run_episode(&nt.track, &cfg, &mut *d, job.seed)?, None)),
                    Some(r) => drive_with_camera_saving(
                        args,
                        r,
                        nt,
                        job.run,
                        (&cfg, &cam, &expert),
                        &mut *d,
                        job.seed,
                    ),
                }
            },
        )
    })?;
    bar.finish_and_clear();
    let (records, takeovers): (Vec<RunRecord>, Vec<Option<u32>>) = results.into_iter().unzip();

    let rows: Vec<RunRow> = jobs
        .iter()
        .zip(&records)
        .zip(&takeovers)
        .map(|((&(t, r), rec), &takeovers)| RunRow {
            track: &tracks[t].stem,
            run: r,
            seed: rec.seed,
            driver: &driver_name,
            distance_m: rec.distance_m,
            progress_m: rec.progress_m,
            track_length_m: tracks[t].track.length(),
            finished: rec.finished,
            end: rec.end,
            end_s_m: rec.end_s,
            end_x_m: rec.end_x,
            end_y_m: rec.end_y,
            duration_s: rec.duration_s,
            max_abs_lateral_m: rec.max_abs_lateral_m,
            mean_abs_lateral_m: rec.mean_abs_lateral_m,
            takeovers,
        })
        .collect();
    write_json(&args.out.join("runs.json"), &rows)?;
    let mut written = Vec::new();
    for (&(t, r), rec) in jobs.iter().zip(&records) {
        let path = traj_dir.join(format!("{}-run{r}.csv", tracks[t].stem));
        write_atomic(
            &path,
            lanekeep_sim::trajectory_csv(&rec.trajectory).as_bytes(),
        )?;
        written.push(path);
    }
    for (t, nt) in tracks.iter().enumerate() {
        let paths: Vec<MapPath> = jobs
            .iter()
            .zip(&records)
            .filter(|((tt, _), _)| *tt == t)
            .map(|(&(_, r), rec)| MapPath {
                label: format!("run {r}: {}, {:.0} m", rec.end.as_str(), rec.distance_m),
                points: rec.trajectory.iter().map(|p| (p.x, p.y)).collect(),
                failed: !rec.finished,
                takeovers: Vec::new(),
            })
            .collect();
        let opts = MapOptions {
            title: Some(format!(
                "{}: {} x{}, seed {}, {:.0} m",
                nt.stem,
                driver_name,
                args.runs,
                args.seed,
                nt.track.length()
            )),
            ..MapOptions::default()
        };
        let map = args.out.join(format!("map-{}.png", nt.stem));
        write_map(&nt.track, &paths, &opts, &map)?;
        written.push(map);
    }
    let table = table_markdown(&tracks, args.runs, &rows);
    write_atomic(&args.out.join("table.md"), table.as_bytes())?;
    remove_stale_output(&args.out, &written)?;
    crate::output::print_out(&format!(
        "{table}\nwrote {}/ (runs.json, table.md, config.json, trajectories/, map-*.png)\n",
        args.out.display()
    ))?;
    Ok(())
}

/// One run with the camera on, writing PNGs as it goes when `--frames` is given.
fn drive_with_camera_saving(
    args: &DriveArgs,
    r: &mut Renderer,
    nt: &NamedTrack,
    run: u32,
    (cfg, cam, expert): (&SimConfig, &CameraConfig, &ExpertConfig),
    driver: &mut dyn Driver,
    run_seed: u64,
) -> lanekeep_imitation::Result<(RunRecord, Option<u32>)> {
    let saving = |e: lanekeep_report::ReportError| lanekeep_imitation::ImitationError::Failed {
        what: format!("saving the frames of {} run {run}", nt.stem),
        reason: e.to_string(),
    };
    let dir = args.frames.as_deref();
    let out = dir.map(|d| d.join(format!("{}-run{run}", nt.stem)));
    if let Some(out) = &out {
        std::fs::create_dir_all(out).map_err(|source| lanekeep_imitation::ImitationError::Io {
            path: out.clone(),
            source,
        })?;
    }
    let mut full = Vec::new();
    let mut save = |obs: &lanekeep_sim::Observation<'_>,
                    input: &lanekeep_render::Image|
     -> Result<(), lanekeep_imitation::ImitationError> {
        let (Some(out), k) = (&out, obs.decision) else {
            return Ok(());
        };
        write_atomic(&out.join(format!("input-{k:05}.png")), &input.to_png()?).map_err(saving)?;
        if args.full_frames_every > 0 && k % args.full_frames_every == 0 {
            full.push((k, camera_pose(cam, &obs.body)));
        }
        Ok(())
    };
    let (rec, takeovers) = if args.supervised {
        let run = drive_supervised(
            &nt.track,
            cfg,
            run_seed,
            r,
            driver,
            Watch {
                safety: &SafetyConfig::default(),
                criterion: match args.takeover {
                    TakeoverArg::Supervisor => lanekeep_imitation::Criterion::Supervisor,
                    TakeoverArg::Rule => lanekeep_imitation::Criterion::Disagreement,
                },
                classifier: None,
                expert: *expert,
            },
            |obs, input, _| {
                save(obs, input)?;
                Ok(true)
            },
        )?;
        (run.record, Some(run.takeovers))
    } else {
        driver.reset();
        let rec = drive_with_camera(&nt.track, cfg, run_seed, r, |obs, input| {
            save(obs, input)?;
            Ok(Some(driver.steer(obs)))
        })?;
        (rec, None)
    };
    if let Some(out) = &out {
        for (k, pose) in full {
            let frame = r.render_frame(&pose)?;
            write_atomic(&out.join(format!("frame-{k:05}.png")), &frame.to_png()?)
                .map_err(saving)?;
        }
    }
    Ok((rec, takeovers))
}

/// Removes the trajectories and maps an earlier `lanekeep drive` into `dir` wrote that
/// this one did not rewrite (`written`): a drive of other tracks or fewer runs would
/// otherwise leave them beside its own, and the folder would hold two drives' output under
/// one runs.json. The folder lock claimed `dir` as that command's, so these names are its
/// outputs; anything else stays. Called once this drive's own output is all written, so a
/// drive that fails leaves the earlier one's files in place.
fn remove_stale_output(dir: &std::path::Path, written: &[PathBuf]) -> Result<()> {
    let io = |path: &std::path::Path, source| lanekeep_imitation::ImitationError::Io {
        path: path.to_path_buf(),
        source,
    };
    for (folder, prefix, ext) in [
        (dir.join("trajectories"), "", "csv"),
        (dir.to_path_buf(), "map-", "png"),
    ] {
        if !folder.is_dir() {
            continue;
        }
        for e in std::fs::read_dir(&folder).map_err(|e| io(&folder, e))? {
            let p = e.map_err(|e| io(&folder, e))?.path();
            let ours = p.is_file()
                && p.extension().is_some_and(|e| e == ext)
                && p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with(prefix));
            if ours && !written.contains(&p) {
                std::fs::remove_file(&p).map_err(|e| io(&p, e))?;
            }
        }
    }
    Ok(())
}

/// The thesis's table 3.1 layout: one row per run, distance driven and finished per track.
fn table_markdown(tracks: &[NamedTrack], runs: u32, rows: &[RunRow]) -> String {
    // Supervised runs add the takeovers each needed (the thesis's proposed metric).
    let supervised = rows.iter().any(|r| r.takeovers.is_some());
    let mut s = String::from("| Run |");
    let mut sep = String::from("|---|");
    for t in tracks {
        let _ = write!(s, " {} distance driven (m) | {} finished |", t.stem, t.stem);
        sep.push_str("---:|:---:|");
        if supervised {
            let _ = write!(s, " {} takeovers |", t.stem);
            sep.push_str("---:|");
        }
    }
    s.push('\n');
    s.push_str(&sep);
    s.push('\n');
    for r in 1..=runs {
        let _ = write!(s, "| Run {r} |");
        for t in tracks {
            match rows.iter().find(|row| row.track == t.stem && row.run == r) {
                Some(row) => {
                    let fin = if row.finished {
                        "yes".to_string()
                    } else {
                        format!("no ({})", row.end.as_str())
                    };
                    let _ = write!(s, " {:.1} | {fin} |", row.distance_m);
                    if let Some(k) = row.takeovers {
                        let _ = write!(s, " {k} |");
                    }
                }
                None if supervised => s.push_str(" - | - | - |"),
                None => s.push_str(" - | - |"),
            }
        }
        s.push('\n');
    }
    s
}
