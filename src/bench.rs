//! `lanekeep bench sim`: simulator throughput, as medians over repeats.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use lanekeep_seed as seed;
use lanekeep_sim::{CarWorld, Pose2, PurePursuit, SimConfig, run_episode};
use serde::Serialize;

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

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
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

/// Arguments of `lanekeep bench render`.
#[derive(Debug, Args)]
pub struct RenderBenchArgs {
    /// Track whose scene is rendered.
    #[arg(long, default_value = "tracks/test.toml")]
    pub track: PathBuf,
    /// Graphics backend.
    #[arg(long, value_enum, default_value_t = crate::render_cmd::BackendArg::Auto)]
    pub backend: crate::render_cmd::BackendArg,
    /// Frames per repeat.
    #[arg(long, default_value_t = 200)]
    pub frames: usize,
    /// Repeats (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Cameras per submission in the batched measurement.
    #[arg(long, default_value_t = 8)]
    pub batch: usize,
    /// Supersampling factor of the direct model-input path.
    #[arg(long, default_value_t = CameraConfigDefaults::SUPERSAMPLE)]
    pub supersample: u32,
    /// Far clip distance, metres (geometry beyond it is not drawn).
    #[arg(long, default_value_t = CameraConfigDefaults::FAR_M)]
    pub far: f64,
    /// Fragment shader: the default, or the reference it is tested against (the same
    /// pixels), to measure one against the other.
    #[arg(long, value_enum, default_value_t = ShadingArg::Uniform)]
    pub shading: ShadingArg,
    /// The world rendered: the varied one (the default of every experiment) or the clean
    /// one, to measure one against the other.
    #[arg(long, value_enum, default_value_t = crate::render_cmd::WorldArg::Varied)]
    pub world: crate::render_cmd::WorldArg,
    /// Also measure this world, alternately with `--world` repeat by repeat in the same
    /// process, and report the paired ratios (the side-by-side comparison of two worlds).
    #[arg(long, value_enum)]
    pub against: Option<crate::render_cmd::WorldArg>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `lanekeep bench render --shading`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ShadingArg {
    /// Two noise lookups a pixel, weighted by its material (what every command draws).
    Uniform,
    /// A branch per material, as the shader was.
    Reference,
}

impl From<ShadingArg> for lanekeep_render::Shading {
    fn from(s: ShadingArg) -> Self {
        match s {
            ShadingArg::Uniform => Self::Uniform,
            ShadingArg::Reference => Self::Reference,
        }
    }
}

/// Defaults shown in `--help`, taken from the camera's own defaults.
struct CameraConfigDefaults;
impl CameraConfigDefaults {
    const SUPERSAMPLE: u32 = 1;
    const FAR_M: f64 = 300.0;
}

/// One world's figures in `bench render`.
#[derive(Serialize)]
struct WorldBench {
    world: crate::render_cmd::WorldArg,
    triangles: usize,
    input_single_fps: f64,
    input_batched_fps: f64,
    full_frame_fps: f64,
}

#[derive(Serialize)]
struct RenderBench {
    adapter: String,
    shading: ShadingArg,
    /// The fragment entry point the renderer ran (`fs_main` or `fs_reference`), so the
    /// report shows what was drawn, not only what was asked for.
    fragment_entry_point: &'static str,
    repeats: usize,
    batch: usize,
    #[serde(flatten)]
    measured: WorldBench,
    /// With `--against`: the other world, measured repeat by repeat alternately with the
    /// first in the same process, and the medians of the paired ratios (first / other).
    #[serde(skip_serializing_if = "Option::is_none")]
    against: Option<WorldBench>,
    #[serde(skip_serializing_if = "Option::is_none")]
    paired_ratio: Option<[f64; 3]>,
}

/// `lanekeep bench render`.
pub fn render(args: &RenderBenchArgs) -> Result<()> {
    use lanekeep_render::{CameraConfig, CameraPose, Renderer};
    let track = lanekeep_track::Track::load(&args.track)?;
    let cam = CameraConfig {
        supersample: args.supersample,
        far_m: args.far,
        ..CameraConfig::default()
    };
    let make = |world: crate::render_cmd::WorldArg| -> Result<Renderer> {
        let mut r = Renderer::new(&track, &cam, &world.scene(), args.backend.into())?;
        r.set_shading(args.shading.into());
        Ok(r)
    };
    let mut renderers = vec![(args.world, make(args.world)?)];
    if let Some(other) = args.against {
        renderers.push((other, make(other)?));
    }
    let n = args.frames.max(args.batch.max(1));
    // Poses spread along the route, as a drive would visit them.
    let poses: Vec<CameraPose> = (0..n)
        .map(|i| {
            let s = track.length() * (i as f64 + 0.5) / n as f64;
            let (x, y) = track.offset_point(s, track.right_lane_offset());
            CameraPose::on_car(&cam, x, y, track.point_at(s).heading)
        })
        .collect();
    let batch = args.batch.max(1);
    for (_, r) in &mut renderers {
        // Warm-up: pipeline and target creation.
        r.render_input(&poses[0])?;
        r.render_inputs(&poses[..batch])?;
        r.render_frame(&poses[0])?;
    }
    // Frames a second of each measurement, per renderer and repeat; the renderers take
    // turns within every repeat, so that both see the same machine, first one then the
    // other leading (the one measured first came out about 6 % faster, same world or not).
    let mut fps = vec![[Vec::new(), Vec::new(), Vec::new()]; renderers.len()];
    for rep in 0..args.repeat.max(1) {
        let mut order: Vec<usize> = (0..renderers.len()).collect();
        if rep % 2 == 1 {
            order.reverse();
        }
        for k in order {
            let r = &mut renderers[k].1;
            let t0 = Instant::now();
            for p in &poses {
                r.render_input(p)?;
            }
            fps[k][0].push(n as f64 / t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            for chunk in poses.chunks(batch) {
                r.render_inputs(chunk)?;
            }
            fps[k][1].push(n as f64 / t0.elapsed().as_secs_f64());
            let t0 = Instant::now();
            for p in &poses {
                r.render_frame(p)?;
            }
            fps[k][2].push(n as f64 / t0.elapsed().as_secs_f64());
        }
    }
    let figures = |k: usize| {
        let (world, r) = &renderers[k];
        WorldBench {
            world: *world,
            triangles: r.triangles(),
            input_single_fps: median(fps[k][0].clone()),
            input_batched_fps: median(fps[k][1].clone()),
            full_frame_fps: median(fps[k][2].clone()),
        }
    };
    let paired = (renderers.len() > 1).then(|| {
        [0, 1, 2].map(|m| {
            median(
                fps[0][m]
                    .iter()
                    .zip(&fps[1][m])
                    .map(|(a, b)| a / b)
                    .collect(),
            )
        })
    });
    let report = RenderBench {
        adapter: renderers[0].1.adapter().to_string(),
        shading: args.shading,
        fragment_entry_point: renderers[0].1.fragment_entry_point().unwrap_or("none"),
        repeats: args.repeat.max(1),
        batch,
        measured: figures(0),
        against: (renderers.len() > 1).then(|| figures(1)),
        paired_ratio: paired,
    };
    if args.json {
        return crate::output::print_out(&format!("{}\n", serde_json::to_string_pretty(&report)?));
    }
    let mut text = format!(
        "adapter: {}\nshading: {:?} ({})\nmedians of {} repeats of {n} frames\n",
        report.adapter, report.shading, report.fragment_entry_point, report.repeats,
    );
    for w in std::iter::once(&report.measured).chain(report.against.as_ref()) {
        text.push_str(&format!(
            "world {:?}: {} triangles\n\
             \x20 model input {}x{} (direct, {}x supersampled), one per submission: {:>7.0} frames/s\n\
             \x20 model input, {batch} cameras per submission:                  {:>7.0} frames/s\n\
             \x20 full frame {}x{}:                                          {:>7.0} frames/s\n",
            w.world,
            w.triangles,
            cam.input_width,
            cam.input_height,
            cam.supersample,
            w.input_single_fps,
            w.input_batched_fps,
            cam.width,
            cam.height,
            w.full_frame_fps,
        ));
    }
    if let (Some(o), Some(p)) = (&report.against, report.paired_ratio) {
        text.push_str(&format!(
            "{:?} / {:?}, medians of the paired ratios: {:.3} one per submission, {:.3} batched, \
             {:.3} full frames\n",
            report.measured.world, o.world, p[0], p[1], p[2]
        ));
    }
    crate::output::print_out(&text)
}

/// Arguments of `lanekeep bench policy`.
#[derive(Debug, Args)]
pub struct PolicyBenchArgs {
    /// Training steps per repeat.
    #[arg(long, default_value_t = 8)]
    pub steps: usize,
    /// Repeats (the median is reported).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct PolicyBench {
    threads: usize,
    repeats: usize,
    parameters: usize,
    train_img_per_s: f64,
    train_step_ms: f64,
    /// The experiment's own training call (`train_split`: a held-out validation set
    /// scored after every epoch, and one EWC anchor, as EWC-SD's first iteration).
    train_img_per_s_experiment: f64,
    /// One training in a one-thread pool.
    train_img_per_s_one_thread: f64,
    /// Two trainings side by side, each in its own one-thread pool (the experiment's two
    /// lanes): their total.
    train_img_per_s_two_lanes: f64,
    infer_b1_ms: f64,
    infer_b16_img_per_s: f64,
    infer_b50_img_per_s: f64,
    fisher_80_s: f64,
    /// Floating-point operations of one image's training step (its products:
    /// `lanekeep_policy::roofline::step_flops`).
    train_flop_per_image: f64,
    /// This CPU's float32 FMA peak on the pool's threads at once, GFLOP/s, on the
    /// widest vectors the kernels run on here (AVX-512 where the CPU has it, else AVX2;
    /// none without AVX2 and FMA).
    fma_peak_gflop_per_s: Option<f64>,
    /// The same on one thread.
    fma_peak_gflop_per_s_one_thread: Option<f64>,
    /// `train_img_per_s` times the step's arithmetic over the peak: how close training
    /// is to what any float32 kernel doing this arithmetic could reach here.
    train_fraction_of_peak: Option<f64>,
    /// `train_img_per_s_one_thread` over the one-thread peak.
    train_fraction_of_peak_one_thread: Option<f64>,
}

/// Median seconds of `repeat` trainings of `data` by a fresh network in each of `lanes`
/// threads side by side, each with its own one-thread pool, started together after one
/// warm-up step each: per repeat, the slowest lane's time.
fn lanes_seconds(
    lanes: usize,
    repeat: usize,
    data: &lanekeep_policy::Examples<'_>,
    cfg: &lanekeep_policy::TrainConfig,
) -> Result<Vec<f64>> {
    use lanekeep_policy::{Architecture, FRAME_BYTES, PilotNet, train};
    let barrier = std::sync::Barrier::new(lanes);
    let per_lane: Vec<Vec<f64>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..lanes)
            .map(|k| {
                let barrier = &barrier;
                s.spawn(move || -> Result<Vec<f64>> {
                    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
                    pool.install(|| {
                        let net = PilotNet::new(
                            Architecture::default(),
                            1 + k as u64,
                            &candle_core::Device::Cpu,
                        )?;
                        let warm = lanekeep_policy::Examples {
                            frames: &data.frames[..50 * FRAME_BYTES],
                            labels: &data.labels[..50],
                        };
                        train(&net, &warm, cfg, None, |_, _| {})?;
                        let mut secs = Vec::new();
                        for _ in 0..repeat {
                            barrier.wait();
                            secs.push(train(&net, data, cfg, None, |_, _| {})?.seconds);
                        }
                        Ok(secs)
                    })
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a training lane panicked"))
            .collect::<Result<Vec<_>>>()
    })?;
    Ok((0..repeat)
        .map(|r| per_lane.iter().map(|l| l[r]).fold(0.0, f64::max))
        .collect())
}

/// `lanekeep bench policy`.
pub fn policy(args: &PolicyBenchArgs) -> Result<()> {
    use lanekeep_policy::{
        Architecture, Examples, FRAME_BYTES, FisherKind, PilotNet, TrainConfig, diagonal_fisher,
        train,
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()?;
    let threads = pool.current_num_threads();
    pool.install(|| -> Result<()> {
        let dev = candle_core::Device::Cpu;
        let net = PilotNet::new(Architecture::default(), 1, &dev)?;
        let n = (50 * args.steps.max(1)).max(100);
        // Deterministic pseudo-images: a gradient plus a per-image stripe.
        let frames: Vec<u8> = (0..n * FRAME_BYTES)
            .map(|i| ((i * 7 + i / FRAME_BYTES * 13) % 251) as u8)
            .collect();
        let labels: Vec<f32> = (0..n).map(|i| ((i % 17) as f32 - 8.0) / 40.0).collect();
        let data = Examples {
            frames: &frames,
            labels: &labels,
        };
        let cfg = TrainConfig {
            epochs: 1,
            validation_fraction: 0.0,
            ..TrainConfig::default()
        };
        train(
            &net,
            &Examples {
                frames: &frames[..50 * FRAME_BYTES],
                labels: &labels[..50],
            },
            &cfg,
            None,
            |_, _| {},
        )?;
        let mut rates = Vec::new();
        for _ in 0..args.repeat.max(1) {
            let r = train(&net, &data, &cfg, None, |_, _| {})?;
            rates.push(n as f64 / r.seconds);
        }
        let train_rate = median(rates);
        // The experiment's call: a validation set and an EWC anchor (Fisher of 80).
        let n_val = n / 10;
        let fisher = diagonal_fisher(
            &net,
            &frames[..80 * FRAME_BYTES],
            &labels[..80],
            FisherKind::Empirical,
        )?;
        let mut ewc = lanekeep_policy::Ewc::new(5000.0, lanekeep_policy::EwcMode::PerTask)?;
        ewc.consolidate(&net, fisher)?;
        let (train_part, val_part) = (
            Examples {
                frames: &frames[n_val * FRAME_BYTES..],
                labels: &labels[n_val..],
            },
            Examples {
                frames: &frames[..n_val * FRAME_BYTES],
                labels: &labels[..n_val],
            },
        );
        let mut exp_rates = Vec::new();
        for _ in 0..args.repeat.max(1) {
            let r = lanekeep_policy::train_split(
                &net,
                &train_part,
                &val_part,
                &cfg,
                Some(&ewc),
                |_, _| {},
            )?;
            exp_rates.push((n - n_val) as f64 / r.seconds);
        }
        let repeat = args.repeat.max(1);
        let one_thread = median(
            lanes_seconds(1, repeat, &data, &cfg)?
                .into_iter()
                .map(|s| n as f64 / s)
                .collect(),
        );
        let two_lanes = median(
            lanes_seconds(2, repeat, &data, &cfg)?
                .into_iter()
                .map(|s| 2.0 * n as f64 / s)
                .collect(),
        );
        let one = &frames[..FRAME_BYTES];
        net.predict(one)?;
        let mut b1 = Vec::new();
        for _ in 0..args.repeat.max(1) * 10 {
            let t0 = Instant::now();
            net.predict(one)?;
            b1.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let sixteen = &frames[..16 * FRAME_BYTES];
        let mut b16 = Vec::new();
        for _ in 0..args.repeat.max(1) * 3 {
            let t0 = Instant::now();
            net.predict(sixteen)?;
            b16.push(16.0 / t0.elapsed().as_secs_f64());
        }
        let fifty = &frames[..50 * FRAME_BYTES];
        let mut b50 = Vec::new();
        for _ in 0..args.repeat.max(1) * 2 {
            let t0 = Instant::now();
            net.predict(fifty)?;
            b50.push(50.0 / t0.elapsed().as_secs_f64());
        }
        let t0 = Instant::now();
        diagonal_fisher(
            &net,
            &frames[..80 * FRAME_BYTES.min(frames.len() / 80)],
            &labels[..80.min(n)],
            FisherKind::Output,
        )?;
        let fisher_s = t0.elapsed().as_secs_f64();
        let flop = lanekeep_policy::roofline::step_flops(net.architecture());
        let peak = lanekeep_policy::roofline::fma_peak_gflops();
        let peak_one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()?
            .install(lanekeep_policy::roofline::fma_peak_gflops);
        let fraction = |rate: f64, peak: Option<f64>| peak.map(|p| rate * flop / (p * 1e9));
        let report = PolicyBench {
            threads,
            repeats: args.repeat.max(1),
            parameters: net.architecture().parameter_count(),
            train_img_per_s: train_rate,
            train_step_ms: 50.0 / train_rate * 1e3,
            train_img_per_s_experiment: median(exp_rates),
            train_img_per_s_one_thread: one_thread,
            train_img_per_s_two_lanes: two_lanes,
            infer_b1_ms: median(b1),
            infer_b16_img_per_s: median(b16),
            infer_b50_img_per_s: median(b50),
            fisher_80_s: fisher_s,
            train_flop_per_image: flop,
            fma_peak_gflop_per_s: peak,
            fma_peak_gflop_per_s_one_thread: peak_one,
            train_fraction_of_peak: fraction(train_rate, peak),
            train_fraction_of_peak_one_thread: fraction(one_thread, peak_one),
        };
        if args.json {
            return crate::output::print_out(&format!(
                "{}\n",
                serde_json::to_string_pretty(&report)?
            ));
        }
        let roofline = match (report.fma_peak_gflop_per_s, report.train_fraction_of_peak) {
            (Some(peak), Some(f)) => format!(
                "training at {:.0} % of this CPU's FMA peak ({peak:.1} GFLOP/s on {threads} \
                 thread(s); {:.1} MFLOP per image: at most {:.0} images/s)\n",
                100.0 * f,
                flop / 1e6,
                peak * 1e9 / flop
            ),
            _ => "no FMA peak: this CPU has no AVX2 and FMA\n".to_string(),
        };
        crate::output::print_out(&format!(
            "PilotNet ({} parameters), {threads} thread(s), medians of {} repeats\n\
             training, batch 50:   {:>8.1} images/s ({:.0} ms per step)\n\
             the experiment's call: {:>7.1} images/s (validation set, one EWC anchor)\n\
             one thread:           {:>8.1} images/s\n\
             two lanes, 1 thread each: {:>4.1} images/s together ({:.2}x one thread)\n\
             inference, batch 1:   {:>8.2} ms\n\
             inference, batch 16:  {:>8.0} images/s\n\
             inference, batch 50:  {:>8.0} images/s\n\
             Fisher, 80 examples:  {:>8.2} s\n\
             {roofline}",
            report.parameters,
            report.repeats,
            report.train_img_per_s,
            report.train_step_ms,
            report.train_img_per_s_experiment,
            report.train_img_per_s_one_thread,
            report.train_img_per_s_two_lanes,
            report.train_img_per_s_two_lanes / report.train_img_per_s_one_thread,
            report.infer_b1_ms,
            report.infer_b16_img_per_s,
            report.infer_b50_img_per_s,
            report.fisher_80_s
        ))
    })
}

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
