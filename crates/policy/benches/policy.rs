//! PilotNet speed: one training step at batch 50 and inference at batch 1 and 16.
//! `lanekeep bench policy` reports the same as images/s and ms.

use candle_core::{Device, Tensor};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lanekeep_policy::{Architecture, Dropout, FRAME_BYTES, PilotNet, images_to_tensor};
use rand::SeedableRng;

fn bench(c: &mut Criterion) {
    let dev = Device::Cpu;
    let net = PilotNet::new(Architecture::default(), 1, &dev).unwrap();
    let frames: Vec<u8> = (0..50 * FRAME_BYTES).map(|i| (i % 251) as u8).collect();
    let x = images_to_tensor(&frames, &dev).unwrap();
    let y = Tensor::zeros(50, candle_core::DType::F32, &dev).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut g = c.benchmark_group("pilotnet");
    g.sample_size(10);
    g.throughput(Throughput::Elements(50));
    g.bench_function("train_step_forward_backward_b50", |b| {
        b.iter(|| {
            let p = net
                .forward(
                    &x,
                    Some(Dropout {
                        keep: 0.8,
                        rng: &mut rng,
                    }),
                )
                .unwrap();
            let loss = (p - &y).unwrap().sqr().unwrap().mean_all().unwrap();
            loss.backward().unwrap()
        })
    });
    g.throughput(Throughput::Elements(1));
    g.bench_function("infer_b1", |b| {
        b.iter(|| net.predict(&frames[..FRAME_BYTES]).unwrap())
    });
    g.throughput(Throughput::Elements(16));
    g.bench_function("infer_b16", |b| {
        b.iter(|| net.predict(&frames[..16 * FRAME_BYTES]).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
