//! `lanekeep bench sim`: simulator throughput (physics steps and the expert's runs), as
//! medians over repeats.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use lanekeep_seed as seed;
use lanekeep_sim::{CarWorld, Pose2, PurePursuit, SimConfig, run_episode};
use serde::Serialize;

use super::median;
use crate::output::load_tracks;

/// Arguments of `lanekeep bench sim`.
#[derive(Debug, Args)]
pub struct SimBenchArgs {
    /// Tracks for the expert runs.
    #[arg(long = "track", default_values = ["tracks/train1.toml", "tracks/train2.toml", "tracks/test.toml"])]
    pub tracks: Vec<PathBuf>,
    /// Repeats of each measurement (the median is reported).
    #[arg(long, default_value_t = 7)]
    pub repeat: usize,
    /// Physics steps per repeat of the steps/s measurement.
    #[arg(long, default_value_t = 30_000)]
    pub steps: u32,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct TrackBench {
    track: String,
    simulated_s: f64,
    median_wall_s: f64,
    real_time_factor: f64,
}

#[derive(Serialize)]
struct SimBench {
    repeats: usize,
    physics_steps_per_s: f64,
    physics_real_time_factor: f64,
    expert_real_time_factor: f64,
    expert_all_tracks_wall_s: f64,
    tracks: Vec<TrackBench>,
}

/// `lanekeep bench sim`.
pub fn sim(args: &SimBenchArgs) -> Result<()> {
    let repeat = args.repeat.max(1);
    let tracks = load_tracks(&args.tracks)?;
    let cfg = SimConfig::default();

    let mut rates = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let start = Pose2 {
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
        };
        let mut car = CarWorld::new(&cfg, start, (-100.0, -100.0, 100.0, 100.0));
        let t0 = Instant::now();
        for i in 0..args.steps {
            // A gentle slalom so the tyres and suspension do real work.
            let steer = 0.1 * (f64::from(i) * 0.01).sin();
            car.step(steer);
        }
        rates.push(f64::from(args.steps) / t0.elapsed().as_secs_f64());
    }
    let steps_per_s = median(rates);

    let mut per_track = Vec::new();
    let (mut sim_total, mut wall_total) = (0.0, 0.0);
    for nt in &tracks {
        let mut walls = Vec::with_capacity(repeat);
        let mut simulated = 0.0;
        for _ in 0..repeat {
            let mut expert = PurePursuit::default();
            let t0 = Instant::now();
            let rec = run_episode(
                &nt.track,
                &cfg,
                &mut expert,
                seed::run_seed(seed::THESIS_SEED, &nt.stem, 1),
            )?;
            walls.push(t0.elapsed().as_secs_f64());
            simulated = rec.duration_s;
        }
        let wall = median(walls);
        sim_total += simulated;
        wall_total += wall;
        per_track.push(TrackBench {
            track: nt.stem.clone(),
            simulated_s: simulated,
            median_wall_s: wall,
            real_time_factor: simulated / wall,
        });
    }
    let report = SimBench {
        repeats: repeat,
        physics_steps_per_s: steps_per_s,
        physics_real_time_factor: steps_per_s / f64::from(cfg.physics_hz),
        expert_real_time_factor: sim_total / wall_total,
        expert_all_tracks_wall_s: wall_total,
        tracks: per_track,
    };
    if args.json {
        crate::output::print_out(&format!("{}\n", serde_json::to_string_pretty(&report)?))?;
    } else {
        let mut o = String::new();
        let _ = writeln!(o, "medians of {repeat} repeats");
        let _ = writeln!(
            o,
            "physics, one car:      {:>10.0} steps/s ({:.0}x real time at {} Hz)",
            report.physics_steps_per_s, report.physics_real_time_factor, cfg.physics_hz
        );
        for t in &report.tracks {
            let _ = writeln!(
                o,
                "expert on {:<12} {:>7.1} s simulated in {:.4} s: {:.0}x real time",
                t.track, t.simulated_s, t.median_wall_s, t.real_time_factor
            );
        }
        let _ = writeln!(
            o,
            "expert, all tracks:    {:.0}x real time ({:.3} s wall)",
            report.expert_real_time_factor, report.expert_all_tracks_wall_s
        );
        crate::output::print_out(&o)?;
    }
    Ok(())
}
