//! Frames per second, render + readback: 200x66 model inputs one at a time and eight per
//! submission, and full 800x600 frames. `lanekeep bench render` reports the same figures.

use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use lanekeep_render::{Backend, CameraConfig, CameraPose, Renderer, SceneConfig};
use lanekeep_track::Track;

fn bench(c: &mut Criterion) {
    let t =
        Track::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tracks/test.toml")).unwrap();
    let cam = CameraConfig::default();
    let mut r = Renderer::new(&t, &cam, &SceneConfig::default(), Backend::Auto).unwrap();
    let poses: Vec<CameraPose> = (0..64)
        .map(|i| {
            let s = t.length() * (f64::from(i) + 0.5) / 64.0;
            let (x, y) = t.offset_point(s, t.right_lane_offset());
            CameraPose::on_car(&cam, x, y, t.point_at(s).heading)
        })
        .collect();
    let mut g = c.benchmark_group("render");
    g.sample_size(20);
    g.throughput(Throughput::Elements(1));
    let mut i = 0;
    g.bench_function("input_200x66_single", |b| {
        b.iter(|| {
            i = (i + 1) % poses.len();
            r.render_input(&poses[i]).unwrap()
        })
    });
    g.throughput(Throughput::Elements(8));
    let mut k = 0;
    g.bench_function("input_200x66_batch8", |b| {
        b.iter(|| {
            k = (k + 8) % poses.len();
            r.render_inputs(&poses[k..k + 8]).unwrap()
        })
    });
    g.throughput(Throughput::Elements(1));
    g.bench_function("frame_800x600", |b| {
        b.iter(|| {
            i = (i + 1) % poses.len();
            r.render_frame(&poses[i]).unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
