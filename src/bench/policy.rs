//! `lanekeep bench policy`: PilotNet's training and inference speed, EWC's Fisher, and the
//! two-lane scaling the experiment relies on.

use std::time::Instant;

use anyhow::Result;
use clap::Args;
use serde::Serialize;

use super::median;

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
        // Images per second of one batch of `batch` frames, `times` times.
        let rates = |batch: usize, times: usize| -> Result<Vec<f64>> {
            let frames = &frames[..batch * FRAME_BYTES];
            (0..times)
                .map(|_| {
                    let t0 = Instant::now();
                    net.predict(frames)?;
                    Ok(batch as f64 / t0.elapsed().as_secs_f64())
                })
                .collect()
        };
        let b16 = rates(16, args.repeat.max(1) * 3)?;
        let b50 = rates(50, args.repeat.max(1) * 2)?;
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
