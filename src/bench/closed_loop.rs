//! `lanekeep bench loop`: one evaluation round of the closed loop (camera, network,
//! physics), its real-time factor and where a decision's time goes.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use lanekeep_seed as seed;
use lanekeep_sim::{PurePursuit, SimConfig};
use serde::Serialize;

use super::median;
use crate::output::load_tracks;

/// Arguments of `lanekeep bench loop`.
#[derive(Debug, Args)]
pub struct LoopBenchArgs {
    /// Tracks of the evaluation round.
    #[arg(long = "track", default_values = ["tracks/train1.toml", "tracks/train2.toml", "tracks/test.toml"])]
    pub tracks: Vec<PathBuf>,
    /// Runs per track (the thesis's 3: 9 runs, 2,868 s of driving on the default tracks).
    #[arg(long, default_value_t = 3)]
    pub runs: u32,
    /// A checkpoint to run (default: an untrained PilotNet; the speed is the same).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Apply the policy's steering (default: the expert's, so that every run covers the
    /// whole track whatever the weights; the policy still runs at every decision).
    #[arg(long)]
    pub policy_steers: bool,
    /// Repeats (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct LoopBench {
    threads: usize,
    repeats: usize,
    runs: usize,
    decisions: u64,
    simulated_s: f64,
    median_wall_s: f64,
    real_time_factor: f64,
    ms_per_decision: f64,
    /// The same round with the runs in lockstep and their frames in one batch per
    /// decision (`lanekeep_imitation::lockstep`; the experiment's evaluation drives one
    /// run per worker instead, as the unbatched round does, because that is faster on
    /// the CPU).
    median_wall_s_batched: f64,
    real_time_factor_batched: f64,
    /// Where a decision's thread time goes in the (unbatched) round: inside the
    /// network's batch-1 call; in the runs outside it (camera, physics, expert); and
    /// idle (threads with no run left while the round's last runs finish; this
    /// includes the halves of those runs' convolutions such a thread takes over, see
    /// `lanekeep_policy`'s `infer.rs`). Each is
    /// summed over the round's threads per decision, the median of repeats (in each
    /// repeat the three add up to its `ms_per_decision`; their medians nearly do).
    infer_ms_per_decision: f64,
    rest_ms_per_decision: f64,
    idle_ms_per_decision: f64,
    /// One frame's inference arithmetic (`lanekeep_policy::roofline::forward_flops`).
    infer_flop_per_frame: f64,
    /// The FMA peak of one thread (a batch-1 call runs on its worker's thread), and the
    /// share of it that inference reaches inside the round; absent without AVX2 and FMA.
    fma_peak_gflop_per_s_one_thread: Option<f64>,
    infer_fraction_of_peak: Option<f64>,
    adapter: String,
}

/// `lanekeep bench loop`: the real-time factor of one evaluation round (every run with
/// the camera rendering and the CNN inferring at every decision), run as the experiment
/// runs it: in parallel, one renderer per worker thread.
pub fn closed_loop(args: &LoopBenchArgs) -> Result<()> {
    use lanekeep_imitation::drive_with_camera;
    use lanekeep_imitation::experiment::workers::adapter_name;
    use lanekeep_policy::{Architecture, PilotNet, load_checkpoint};
    let tracks = load_tracks(&args.tracks)?;
    let dev = candle_core::Device::Cpu;
    let net = match &args.model {
        Some(p) => load_checkpoint(p, &dev)?.net,
        None => PilotNet::new(Architecture::default(), 1, &dev)?,
    };
    let cfg = SimConfig::default();
    let cam = lanekeep_render::CameraConfig::default();
    // The experiments' world, as a drive in them sees it.
    let world = lanekeep_render::SceneConfig::default();
    let backend = lanekeep_render::Backend::Auto;
    let sight = lanekeep_imitation::renderers::Sight {
        camera: &cam,
        world: &world,
        backend,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()?;
    let threads = pool.current_num_threads();
    let jobs: Vec<(usize, u32)> = (0..tracks.len())
        .flat_map(|t| (1..=args.runs).map(move |r| (t, r)))
        .collect();
    // Simulated seconds, decisions, wall seconds, seconds inside the network, seconds
    // inside the runs.
    let round = || -> Result<(f64, u64, f64, f64, f64)> {
        let t0 = Instant::now();
        // Through the experiment's own round: the same schedule and renderers.
        let names: Vec<(&str, &lanekeep_track::Track)> = tracks
            .iter()
            .map(|nt| (nt.stem.as_str(), &nt.track))
            .collect();
        let out: Vec<(f64, u64, f64, f64)> = lanekeep_imitation::run_round(
            &names,
            args.runs,
            1,
            seed::THESIS_SEED,
            Some(sight),
            &|_, _| {},
            |job, renderer| {
                let renderer = renderer.expect("the camera is on");
                let t_run = Instant::now();
                let mut expert = PurePursuit::default();
                let (mut decisions, mut infer_s) = (0u64, 0.0f64);
                let rec = drive_with_camera(job.track, &cfg, job.seed, renderer, |obs, input| {
                    decisions += 1;
                    let t_infer = Instant::now();
                    let p = f64::from(net.predict(&input.rgb)?[0]);
                    infer_s += t_infer.elapsed().as_secs_f64();
                    let e = expert.command(obs);
                    Ok(Some(if args.policy_steers { p } else { e }))
                })?;
                Ok((
                    rec.duration_s,
                    decisions,
                    infer_s,
                    t_run.elapsed().as_secs_f64(),
                ))
            },
        )?;
        let wall = t0.elapsed().as_secs_f64();
        Ok((
            out.iter().map(|o| o.0).sum(),
            out.iter().map(|o| o.1).sum(),
            wall,
            out.iter().map(|o| o.2).sum(),
            out.iter().map(|o| o.3).sum(),
        ))
    };
    // The same runs in lockstep, the network seeing every running car's frame at once.
    let batched = || -> Result<f64> {
        let t0 = Instant::now();
        let runs: Vec<(&lanekeep_track::Track, u64)> = jobs
            .iter()
            .map(|&(t, r)| {
                let nt = &tracks[t];
                (&nt.track, seed::run_seed(seed::THESIS_SEED, &nt.stem, r))
            })
            .collect();
        let deciders: Vec<_> = runs
            .iter()
            .map(|_| {
                let mut expert = PurePursuit::default();
                let policy_steers = args.policy_steers;
                move |obs: &lanekeep_sim::Observation<'_>, out: f32| {
                    let e = expert.command(obs);
                    if policy_steers { f64::from(out) } else { e }
                }
            })
            .collect();
        lanekeep_imitation::lockstep::drive_lockstep(
            &runs,
            &cfg,
            sight,
            &net,
            deciders,
            &|_, _| {},
        )?;
        Ok(t0.elapsed().as_secs_f64())
    };
    let (adapter, measured, measured_batched) = pool.install(|| -> Result<_> {
        let adapter = adapter_name(&tracks[0].track, sight)?;
        // Warm up: every worker makes its renderers once.
        round()?;
        batched()?;
        // Alternating, so that both see the same machine.
        let (mut m, mut b) = (Vec::new(), Vec::new());
        for _ in 0..args.repeat.max(1) {
            m.push(round()?);
            b.push(batched()?);
        }
        Ok((adapter, m, b))
    })?;
    let (simulated, decisions) = (measured[0].0, measured[0].1);
    let wall = median(measured.iter().map(|m| m.2).collect());
    let per_decision = |s: f64| s * 1e3 / decisions as f64;
    let infer_ms = median(measured.iter().map(|m| per_decision(m.3)).collect());
    let rest_ms = median(measured.iter().map(|m| per_decision(m.4 - m.3)).collect());
    let idle_ms = median(
        measured
            .iter()
            .map(|m| per_decision(m.2 * threads as f64 - m.4))
            .collect(),
    );
    let flop = lanekeep_policy::roofline::forward_flops(net.architecture());
    let peak_one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()?
        .install(lanekeep_policy::roofline::fma_peak_gflops);
    let report = LoopBench {
        threads,
        repeats: measured.len(),
        runs: jobs.len(),
        decisions,
        simulated_s: simulated,
        median_wall_s: wall,
        real_time_factor: simulated / wall,
        ms_per_decision: wall * 1e3 * threads as f64 / decisions as f64,
        median_wall_s_batched: median(measured_batched.clone()),
        real_time_factor_batched: simulated / median(measured_batched),
        infer_ms_per_decision: infer_ms,
        rest_ms_per_decision: rest_ms,
        idle_ms_per_decision: idle_ms,
        infer_flop_per_frame: flop,
        fma_peak_gflop_per_s_one_thread: peak_one,
        infer_fraction_of_peak: peak_one.map(|p| flop / (infer_ms * 1e-3) / (p * 1e9)),
        adapter,
    };
    if args.json {
        return crate::output::print_out(&format!("{}\n", serde_json::to_string_pretty(&report)?));
    }
    crate::output::print_out(&format!(
        "evaluation round: {} runs, {:.0} s of driving, {} decisions, {threads} thread(s), {}\n\
         median wall time of {} repeats: {:.2} s = {:.0}x real time \
         ({:.2} ms of one thread per decision: render + CNN + physics)\n\
         in lockstep, one batch per decision: {:.2} s = {:.0}x real time\n\
         per decision, summed over threads: {:.2} ms in the network ({:.1} MFLOP{}), \
         {:.2} ms outside it (camera, physics, expert), {:.2} ms idle (threads \
         with no run left)\n",
        report.runs,
        report.simulated_s,
        report.decisions,
        report.adapter,
        report.repeats,
        report.median_wall_s,
        report.real_time_factor,
        report.ms_per_decision,
        report.median_wall_s_batched,
        report.real_time_factor_batched,
        report.infer_ms_per_decision,
        report.infer_flop_per_frame / 1e6,
        report
            .infer_fraction_of_peak
            .map_or(String::new(), |f| format!(
                ", {:.0} % of one thread's FMA peak",
                100.0 * f
            )),
        report.rest_ms_per_decision,
        report.idle_ms_per_decision
    ))
}
