//! Expert recording with the camera in the loop (needs a graphics adapter; Mesa's
//! software rasterizers do).

use std::path::{Path, PathBuf};

use lanekeep_imitation::{
    Controller, Dataset, DatasetWriter, FrameShape, RecordPlan, record_expert,
};
use lanekeep_render::{Backend, CameraConfig, Renderer, SceneConfig};
use lanekeep_sim::SimConfig;
use lanekeep_track::Track;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lanekeep-rec-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn record(dir: &Path, samples: u64) -> Track {
    let t = Track::load(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/short_straight.toml"),
    )
    .unwrap();
    let cam = CameraConfig::default();
    let mut r = Renderer::new(&t, &cam, &SceneConfig::default(), Backend::Auto).unwrap();
    let shape = FrameShape {
        width: cam.input_width,
        height: cam.input_height,
        channels: 3,
    };
    let mut w = DatasetWriter::create(dir, shape).unwrap();
    let plan = RecordPlan {
        samples,
        seed: 11,
        iteration: 0,
        track_name: "short_straight".into(),
        max_runs: 10,
        every: 1.0,
        expert: lanekeep_sim::ExpertConfig::default(),
    };
    let mut ticks = 0;
    let s = record_expert(&t, &SimConfig::default(), &mut r, &mut w, &plan, |_| {
        ticks += 1
    })
    .unwrap();
    assert_eq!(s.samples, samples);
    assert_eq!(ticks, samples);
    t
}

#[test]
fn records_labelled_frames_with_provenance_across_runs() {
    // 120 m at 20 km/h is about 108 decisions: 150 samples need a second run.
    let dir = tmp("a");
    let t = record(&dir, 150);
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.len(), 150);
    let runs: Vec<u32> = ds.samples().iter().map(|s| s.run).collect();
    assert_eq!(runs[0], 1);
    assert_eq!(*runs.last().unwrap(), 2);
    for w in ds.samples().windows(2) {
        if w[0].run == w[1].run {
            assert!(w[1].s_m > w[0].s_m, "arc length must grow within a run");
            assert_eq!(w[1].decision, w[0].decision + 1);
        } else {
            assert_ne!(w[0].seed, w[1].seed);
        }
    }
    for s in ds.samples() {
        assert_eq!(s.track, "short_straight");
        assert_eq!(s.driver, Controller::Expert);
        // The human-like expert wanders inside its lane and steers gently on a straight.
        assert!(s.safe && s.steering.abs() < 0.35 && s.lateral_m.abs() < 0.85);
        assert!(s.s_m <= t.length());
    }
    // Frames are real images: a road below, not a blank buffer, and they change as the
    // car moves.
    let (a, b) = (ds.frame(0).unwrap(), ds.frame(60).unwrap());
    assert_eq!(a.len(), 200 * 66 * 3);
    assert!(a.iter().any(|&v| v > 150) && a.iter().any(|&v| v < 100));
    assert_ne!(a, b);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn recording_is_deterministic() {
    let (a, b) = (tmp("d1"), tmp("d2"));
    record(&a, 40);
    record(&b, 40);
    for f in ["labels.csv", "frames-00000.bin", "manifest.json"] {
        assert_eq!(
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}
