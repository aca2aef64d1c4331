//! Physics steps per second for one car, and a whole expert run (projection, control and
//! physics; no rendering) over training track 1. `lanekeep bench sim` reports the same
//! figures as real-time factors.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use lanekeep_sim::{CarWorld, Pose2, PurePursuit, SimConfig, run_episode};
use lanekeep_track::Track;

fn bench(c: &mut Criterion) {
    let cfg = SimConfig::default();
    c.bench_function("physics_1000_steps", |b| {
        let mut car = CarWorld::new(
            &cfg,
            Pose2 {
                x: 0.0,
                y: 0.0,
                yaw: 0.0,
            },
            (-500.0, -500.0, 500.0, 500.0),
        );
        let mut i = 0u32;
        b.iter(|| {
            for _ in 0..1000 {
                car.step(0.1 * (f64::from(i) * 0.01).sin());
                i = i.wrapping_add(1);
            }
        })
    });
    let t = Track::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tracks/train1.toml"))
        .unwrap();
    let mut g = c.benchmark_group("expert");
    g.sample_size(20);
    g.bench_function("train1_full_run", |b| {
        b.iter(|| {
            let r = run_episode(&t, &cfg, &mut PurePursuit::default(), 20180423).unwrap();
            std::hint::black_box(r.distance_m)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
