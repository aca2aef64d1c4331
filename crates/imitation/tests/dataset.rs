//! The dataset format: round trips, streamed appends, and refusal of damaged data.

use std::path::{Path, PathBuf};

use lanekeep_imitation::{Controller, Dataset, DatasetWriter, FrameShape, SampleMeta};

const SHAPE: FrameShape = FrameShape {
    width: 8,
    height: 4,
    channels: 3,
};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lanekeep-ds-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn frame(i: u64) -> Vec<u8> {
    (0..SHAPE.bytes())
        .map(|k| ((i * 31 + k as u64 * 7) % 251) as u8)
        .collect()
}

fn meta(i: u64, track: &str) -> SampleMeta {
    SampleMeta {
        steering: (i as f64 * 0.123).sin() * 0.3,
        iteration: (i / 10) as u32,
        track: track.to_string(),
        run: 1 + (i % 3) as u32,
        decision: i,
        s_m: i as f64 * 1.1111,
        lateral_m: -0.1 + 1e-17 * i as f64,
        heading_error_rad: 0.001 * i as f64,
        driver: if i.is_multiple_of(2) {
            Controller::Expert
        } else {
            Controller::Policy
        },
        safe: !i.is_multiple_of(3),
        seed: u64::MAX - i,
    }
}

fn write(dir: &Path, range: std::ops::Range<u64>, track: &str) {
    let mut w = DatasetWriter::create_or_append(dir, SHAPE).unwrap();
    for i in range {
        w.push(&frame(i), &meta(i, track)).unwrap();
    }
    w.commit().unwrap();
}

fn err(dir: &Path) -> String {
    Dataset::open(dir)
        .expect_err("damaged dataset must be refused")
        .to_string()
}

#[test]
fn round_trip_is_exact() {
    let dir = tmp("roundtrip");
    write(&dir, 0..25, "train1");
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.len(), 25);
    assert_eq!(ds.manifest().samples, 25);
    for i in 0..25 {
        assert_eq!(ds.frame(i as usize).unwrap(), frame(i));
        assert_eq!(ds.samples()[i as usize], meta(i, "train1"), "sample {i}");
    }
    let all = ds.all_frames().unwrap();
    assert_eq!(&all[3 * SHAPE.bytes()..4 * SHAPE.bytes()], &frame(3)[..]);
    // Labels open as plain CSV.
    let csv = std::fs::read_to_string(dir.join("labels.csv")).unwrap();
    assert!(csv.starts_with("index,chunk,steering,"));
    assert_eq!(csv.lines().count(), 26);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn appends_stream_into_new_chunks_without_reading_frames() {
    let dir = tmp("append");
    write(&dir, 0..10, "train1");
    let first = std::fs::read(dir.join("frames-00000.bin")).unwrap();
    // Damage a frame's contents (not its size): appending must not notice, because it
    // never reads the frames it is not changing...
    let mut damaged = first.clone();
    damaged[5] ^= 0xFF;
    std::fs::write(dir.join("frames-00000.bin"), &damaged).unwrap();
    write(&dir, 10..16, "train2");
    // ...and it left the old chunk untouched and wrote a new one.
    assert_eq!(
        std::fs::read(dir.join("frames-00000.bin")).unwrap(),
        damaged
    );
    assert!(dir.join("frames-00001.bin").exists());
    // A reader checks everything and refuses the damage.
    let e = err(&dir);
    assert!(
        e.contains("frames-00000.bin") && e.contains("checksum"),
        "{e}"
    );
    std::fs::write(dir.join("frames-00000.bin"), &first).unwrap();
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.len(), 16);
    assert_eq!(ds.manifest().chunks.len(), 2);
    assert_eq!(ds.samples()[12], meta(12, "train2"));
    assert_eq!(ds.frame(12).unwrap(), frame(12));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_uncommitted_append_is_invisible_and_cut_off_next_time() {
    let dir = tmp("crash");
    write(&dir, 0..5, "train1");
    {
        let mut w = DatasetWriter::append(&dir).unwrap();
        for i in 5..9 {
            w.push(&frame(i), &meta(i, "train1")).unwrap();
        }
        // Dropped without commit: as if the process died here.
    }
    assert_eq!(Dataset::open(&dir).unwrap().len(), 5);
    write(&dir, 5..7, "train2");
    let ds = Dataset::open(&dir).unwrap();
    assert_eq!(ds.len(), 7);
    assert_eq!(ds.samples()[6], meta(6, "train2"));
    assert_eq!(ds.frame(6).unwrap(), frame(6));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn truncated_or_corrupt_files_are_refused_by_name() {
    let dir = tmp("damage");
    write(&dir, 0..6, "train1");
    let chunk = dir.join("frames-00000.bin");
    let labels = dir.join("labels.csv");
    let manifest = dir.join("manifest.json");
    let (c0, l0, m0) = (
        std::fs::read(&chunk).unwrap(),
        std::fs::read(&labels).unwrap(),
        std::fs::read(&manifest).unwrap(),
    );

    std::fs::write(&chunk, &c0[..c0.len() - 10]).unwrap();
    let e = err(&dir);
    assert!(
        e.contains("frames-00000.bin") && e.contains("truncated"),
        "{e}"
    );
    std::fs::write(&chunk, &c0).unwrap();

    std::fs::write(&labels, &l0[..l0.len() - 3]).unwrap();
    let e = err(&dir);
    assert!(e.contains("labels.csv") && e.contains("truncated"), "{e}");
    let mut edited = l0.clone();
    let k = edited.len() - 20;
    edited[k] = if edited[k] == b'1' { b'2' } else { b'1' };
    std::fs::write(&labels, &edited).unwrap();
    let e = err(&dir);
    assert!(e.contains("labels.csv") && e.contains("checksum"), "{e}");
    std::fs::write(&labels, &l0).unwrap();

    std::fs::write(&manifest, b"{ not json").unwrap();
    let e = err(&dir);
    assert!(
        e.contains("manifest.json") && e.contains("not a dataset manifest"),
        "{e}"
    );
    let text = String::from_utf8(m0.clone()).unwrap();
    std::fs::write(&manifest, text.replace("\"version\": 1", "\"version\": 9")).unwrap();
    let e = err(&dir);
    assert!(e.contains("version 9"), "{e}");
    std::fs::write(
        &manifest,
        text.replacen("\"samples\": 6,", "\"samples\": 7,", 1),
    )
    .unwrap();
    assert!(err(&dir).contains("inconsistent counts"));
    std::fs::write(&manifest, &m0).unwrap();

    std::fs::remove_file(&chunk).unwrap();
    let e = err(&dir);
    assert!(e.contains("frames-00000.bin"), "{e}");
    std::fs::write(&chunk, &c0).unwrap();
    Dataset::open(&dir).unwrap();
    // Appending to a damaged dataset is refused too.
    std::fs::write(&labels, &l0[..l0.len() - 3]).unwrap();
    assert!(DatasetWriter::append(&dir).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_samples_and_existing_datasets_are_errors() {
    let dir = tmp("bad");
    let mut w = DatasetWriter::create(&dir, SHAPE).unwrap();
    let e = w.push(&[0u8; 5], &meta(0, "t")).unwrap_err().to_string();
    assert!(e.contains("5 bytes"), "{e}");
    let mut m = meta(0, "t");
    m.steering = f64::NAN;
    assert!(
        w.push(&frame(0), &m)
            .unwrap_err()
            .to_string()
            .contains("not finite")
    );
    assert!(w.push(&frame(0), &meta(0, "a,b")).is_err());
    w.commit().unwrap();
    assert!(
        DatasetWriter::create(&dir, SHAPE)
            .unwrap_err()
            .to_string()
            .contains("already holds")
    );
    let other = FrameShape {
        width: 200,
        height: 66,
        channels: 3,
    };
    assert!(DatasetWriter::create_or_append(&dir, other).is_err());
    assert_eq!(Dataset::open(&dir).unwrap().len(), 0);
    let _ = std::fs::remove_dir_all(&dir);
}
