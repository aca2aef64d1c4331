//! Frenet projection cost: the local walk used every physics step, and a cold query
//! that has to search the grid.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use lanekeep_track::{Projector, Track};

fn bench(c: &mut Criterion) {
    let t =
        Track::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tracks/test.toml")).unwrap();
    // Points along the route every 9.3 cm (one physics step at 20 km/h), across the lane.
    let pts: Vec<(f64, f64)> = (0..20_000)
        .map(|i| {
            let s = f64::from(i) * 0.0926;
            t.offset_point(s, -1.75 + 0.3 * (s * 0.1).sin())
        })
        .collect();
    c.bench_function("project_local_walk_20k", |b| {
        b.iter(|| {
            let mut pr = Projector::new();
            let mut acc = 0.0;
            for &(x, y) in &pts {
                acc += pr.project(&t, x, y, 0.0).lateral_offset;
            }
            std::hint::black_box(acc)
        })
    });
    c.bench_function("project_cold_grid_1k", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for &(x, y) in pts.iter().step_by(20) {
                acc += Projector::new().project(&t, x, y, 0.0).s;
            }
            std::hint::black_box(acc)
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
