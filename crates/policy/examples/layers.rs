//! Where a training step goes, layer by layer: each PilotNet convolution's forward and
//! backward at batch 50, timed alone (median of repeats) with its GFLOP/s, next to a
//! whole training step through candle and through the fused step (step.rs).
//! `cargo run --release -p lanekeep-policy --example layers [threads]`; with
//! `LAYERS_FUSED_ONLY=1` it times only the fused step (31 repeats), for `perf record`.
//! Three more tables compare, for one image, each layer's forward product, weight
//! gradient and input gradient through im2col (or col2im) and gemm with the direct
//! kernels (`direct.rs`, `wgrad.rs`, `dgrad.rs`), and one times the ELU of conv1's
//! outputs.

use std::time::Instant;

use candle_core::{Device, Tensor};
use candle_nn::optim::ParamsAdamW;
use lanekeep_policy::kernels::{
    ConvShape, ForwardFilters, conv_backward_flat, conv_forward, conv_forward_image,
    flat_backward_len,
};
use lanekeep_policy::step::FusedTrainer;
use lanekeep_policy::{Architecture, Dropout, FRAME_BYTES, PilotNet, images_to_tensor};
use lanekeep_policy::{dgrad, direct, wgrad};
use rand::SeedableRng;

fn median_ms(repeat: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..repeat)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn data(len: usize) -> Vec<f32> {
    (0..len)
        .map(|i| ((i * 7919) % 1000) as f32 / 1000.0 - 0.5)
        .collect()
}

fn main() {
    let threads: usize = std::env::args()
        .nth(1)
        .map_or(2, |a| a.parse().expect("threads: a number"));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    pool.install(|| {
        let n = 50;
        let arch = Architecture::default();
        if std::env::var_os("LAYERS_FUSED_ONLY").is_some() {
            let net = PilotNet::new(arch, 1, &Device::Cpu).expect("net");
            let frames: Vec<u8> = (0..n * FRAME_BYTES).map(|i| (i % 251) as u8).collect();
            let mut ft = FusedTrainer::new(&net, ParamsAdamW::default(), 1e-4, None)
                .expect("trainer")
                .expect("the CPU has the fused step");
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
            let ms = median_ms(31, || {
                std::hint::black_box(ft.step(&frames, &[0.1; 50], 0.8, &mut rng).expect("step"));
            });
            println!("fused step {ms:.2} ms");
            return;
        }
        let (mut h, mut w, mut c) = (66, 200, 3);
        let mut total = 0.0;
        println!("{threads} thread(s), batch {n}");
        println!("layer      shape                 fwd ms  GFLOP/s   bwd ms  GFLOP/s");
        for (i, conv) in arch.convs.iter().enumerate() {
            let s = ConvShape {
                n,
                h,
                w,
                c,
                k: conv.filters,
                kh: conv.kernel,
                kw: conv.kernel,
                stride: conv.stride,
            };
            let (x, wt, b) = (data(s.x_len()), data(s.w_len()), data(s.k));
            let dy = data(s.y_len());
            let macs = (s.n * s.positions() * s.k * s.kdim()) as f64;
            let fwd = median_ms(7, || {
                std::hint::black_box(conv_forward(&x, &wt, &b, &s, true));
            });
            let need_dx = i > 0;
            let mut flat = vec![0.0f32; flat_backward_len(&s, need_dx)];
            let bwd = median_ms(7, || {
                flat.fill(0.0);
                conv_backward_flat(&x, &wt, &dy, &s, need_dx, &mut flat);
            });
            let bwd_macs = macs * if need_dx { 2.0 } else { 1.0 };
            println!(
                "conv{}  {:>3}x{:<3}x{:<2} -> {:>2}x{:<3}x{:<2} {fwd:7.2} {:8.1} {bwd:8.2} {:8.1}",
                i + 1,
                h,
                w,
                c,
                s.oh(),
                s.ow(),
                s.k,
                2.0 * macs / fwd / 1e6,
                2.0 * bwd_macs / bwd / 1e6
            );
            total += fwd + bwd;
            (h, w, c) = (s.oh(), s.ow(), s.k);
        }
        forward_paths(&arch);
        weight_grad_paths(&arch);
        input_grad_paths(&arch);
        elu_time(&arch);
        let dev = Device::Cpu;
        let net = PilotNet::new(arch, 1, &dev).expect("net");
        let frames: Vec<u8> = (0..n * FRAME_BYTES).map(|i| (i % 251) as u8).collect();
        let x = images_to_tensor(&frames, &dev).expect("input");
        let y = Tensor::zeros(n, candle_core::DType::F32, &dev).expect("labels");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let step = median_ms(7, || {
            let p = net
                .forward(
                    &x,
                    Some(Dropout {
                        keep: 0.8,
                        rng: &mut rng,
                    }),
                )
                .expect("forward");
            let loss = (p - &y)
                .and_then(|d| d.sqr())
                .and_then(|d| d.mean_all())
                .expect("loss");
            std::hint::black_box(loss.backward().expect("backward"));
        });
        let labels = vec![0.1f32; n];
        let mut ft = FusedTrainer::new(&net, ParamsAdamW::default(), 1e-4, None)
            .expect("trainer")
            .expect("the CPU has the fused step");
        let fused = median_ms(7, || {
            std::hint::black_box(ft.step(&frames, &labels, 0.8, &mut rng).expect("step"));
        });
        println!(
            "convolutions alone {total:.2} ms; forward + backward step {step:.2} ms through candle, \
             {fused:.2} ms fused (Adam included)"
        );
        // The convolutions are timed apart from the step, so in a noisy window they
        // can add up to more than the whole step: no difference to print then.
        let rest = step - total;
        if rest >= 0.0 {
            println!(
                "the rest (dense layers, dropout, loss, candle's graph and gradient sums) \
                 {rest:.2} ms"
            );
        } else {
            println!(
                "the rest: not measured (the convolutions timed alone took {:.2} ms more than \
                 the whole step through candle: a noisy window; run it again)",
                -rest
            );
        }
    });
}

/// One image's forward product per layer (bias, no activation): im2col + gemm against
/// the direct kernel where the CPU has it, best of 40 interleaved rounds of 5 (the
/// minimum, the least disturbed by a shared machine), and the direct filters'
/// transposition, paid once per batch.
fn forward_paths(arch: &Architecture) {
    println!(
        "\none image's forward product   im2col+gemm us   direct us   filters us   block   plan"
    );
    for (i, s) in one_image_shapes(arch).iter().enumerate() {
        let s = *s;
        let (x, wt, b) = (data(s.x_len()), data(s.w_len()), data(s.k));
        let mut y = vec![0.0f32; s.y_len()];
        let mut cols = Vec::new();
        let gemm = ForwardFilters::Gemm(&wt);
        let Some(kc) = direct::gemm_block_len(&s) else {
            println!("conv{}: no direct kernel on this CPU", i + 1);
            continue;
        };
        let fast = ForwardFilters::Direct(direct::Filters::new(&wt, &s, kc));
        let (mut tg, mut td, mut tf) = (f64::MAX, f64::MAX, f64::MAX);
        for _ in 0..40 {
            tg = tg.min(best_us(&mut || {
                conv_forward_image(&x, &gemm, &b, &s, false, &mut y, &mut cols);
            }));
            td = td.min(best_us(&mut || {
                conv_forward_image(&x, &fast, &b, &s, false, &mut y, &mut cols);
            }));
            tf = tf.min(best_us(&mut || {
                std::hint::black_box(direct::Filters::new(&wt, &s, kc));
            }));
        }
        let plan = if direct::plan(&s).is_some() {
            "direct"
        } else {
            "gemm"
        };
        println!(
            "conv{} ({:>4} positions, {:>2} filters) {tg:14.1} {td:11.1} {tf:12.1} {kc:7}   {plan}",
            i + 1,
            s.positions(),
            s.k
        );
    }
    println!();
}

/// One image's weight gradient per layer: im2col + gemm against the direct kernel,
/// best of 40 interleaved rounds of 5, and whether their bits agree.
fn weight_grad_paths(arch: &Architecture) {
    println!("one image's weight gradient   im2col+gemm us   direct us   same bits   block   plan");
    for (i, s) in one_image_shapes(arch).iter().enumerate() {
        let (x, dy) = (data(s.x_len()), data(s.y_len()));
        let Some(kc) = wgrad::gemm_block_len(s) else {
            println!("conv{}: no direct weight gradient on this CPU", i + 1);
            continue;
        };
        let mut cols = Vec::new();
        path_row(
            i,
            s,
            (s.w_len(), kc, wgrad::plan(s).is_some()),
            &mut |dw| {
                lanekeep_policy::kernels::weight_grad_image_gemm(&x, &dy, s, dw, &mut cols);
            },
            &mut |dw| wgrad::weight_grad_image(&x, &dy, s, kc, dw),
        );
    }
    println!();
}

/// One image's input gradient per layer with one (conv1 has none): gemm + col2im
/// against the direct kernel, best of 40 interleaved rounds of 5, and whether their
/// bits agree.
fn input_grad_paths(arch: &Architecture) {
    println!("one image's input gradient    gemm+col2im us   direct us   same bits   block   plan");
    for (i, s) in one_image_shapes(arch).iter().enumerate().skip(1) {
        let (dy, wt) = (data(s.y_len()), data(s.w_len()));
        let Some(kc) = dgrad::gemm_block_len(s) else {
            println!("conv{}: no direct input gradient on this CPU", i + 1);
            continue;
        };
        let (mut cols, mut rows) = (Vec::new(), Vec::new());
        path_row(
            i,
            s,
            (s.x_len(), kc, dgrad::plan(s).is_some()),
            &mut |dx| {
                lanekeep_policy::kernels::input_grad_image_gemm(&dy, &wt, s, dx, &mut cols);
            },
            &mut |dx| dgrad::input_grad_image(&dy, &wt, s, kc, dx, &mut rows),
        );
    }
    println!();
}

/// One row of a gradient table for layer `i`: `gemm` and `direct`, each writing an
/// output of `len` values, best of 40 interleaved rounds of 5; whether their bits
/// agree, the block length `kc`, and which path the plan takes.
fn path_row(
    i: usize,
    s: &ConvShape,
    (len, kc, direct_plan): (usize, usize, bool),
    gemm: &mut dyn FnMut(&mut [f32]),
    direct: &mut dyn FnMut(&mut [f32]),
) {
    let (mut a, mut b) = (vec![0.0f32; len], vec![0.0f32; len]);
    let (mut tg, mut td) = (f64::MAX, f64::MAX);
    for _ in 0..40 {
        tg = tg.min(best_us(&mut || gemm(&mut a)));
        td = td.min(best_us(&mut || direct(&mut b)));
    }
    let same = a.iter().zip(&b).all(|(a, b)| a.to_bits() == b.to_bits());
    let plan = if direct_plan { "direct" } else { "gemm" };
    println!(
        "conv{} ({:>4} positions, {:>2} filters) {tg:14.1} {td:11.1} {same:>11} {kc:7}   {plan}",
        i + 1,
        s.positions(),
        s.k
    );
}

/// The ELU of conv1's outputs for one image, best of 200 runs of 5.
fn elu_time(arch: &Architecture) {
    let s = one_image_shapes(arch)[0];
    let base: Vec<f32> = data(s.y_len()).iter().map(|v| 3.0 * v).collect();
    let mut v = base.clone();
    let mut best = f64::MAX;
    for _ in 0..200 {
        v.copy_from_slice(&base);
        best = best.min(best_us(&mut || {
            lanekeep_policy::kernels::elu_in_place(&mut v)
        }));
    }
    println!(
        "the ELU of conv1's {} outputs, one image: {best:.1} us\n",
        s.y_len()
    );
}

/// PilotNet's convolutions at batch 1, layer by layer.
fn one_image_shapes(arch: &Architecture) -> Vec<ConvShape> {
    let (mut h, mut w, mut c) = (66, 200, 3);
    arch.convs
        .iter()
        .map(|conv| {
            let s = ConvShape {
                n: 1,
                h,
                w,
                c,
                k: conv.filters,
                kh: conv.kernel,
                kw: conv.kernel,
                stride: conv.stride,
            };
            (h, w, c) = (s.oh(), s.ow(), s.k);
            s
        })
        .collect()
}

/// Microseconds per call of `f`, over 5 calls.
fn best_us(f: &mut dyn FnMut()) -> f64 {
    let t0 = Instant::now();
    for _ in 0..5 {
        f();
    }
    t0.elapsed().as_secs_f64() * 1e6 / 5.0
}
