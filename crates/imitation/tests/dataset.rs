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
            .contains("outside [-1, 1]")
    );
    m.steering = 1.5;
    assert!(w.push(&frame(0), &m).is_err(), "a label beyond full lock");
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

/// Rewrites `dir/manifest.json` through `edit`.
fn edit_manifest(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let p = dir.join("manifest.json");
    let mut m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    edit(&mut m);
    std::fs::write(&p, m.to_string()).unwrap();
}

#[test]
fn absurd_manifests_and_labels_are_refused_before_anything_is_allocated() {
    let dir = tmp("limits");
    write(&dir, 0..6, "train1");
    let m0 = std::fs::read(dir.join("manifest.json")).unwrap();
    type Edit = Box<dyn FnOnce(&mut serde_json::Value)>;
    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|m| {
                m["samples"] = u64::MAX.into();
                m["labels"]["samples"] = u64::MAX.into();
            }),
            "samples",
        ),
        (
            Box::new(|m| m["frame"]["width"] = 4_000_000_000u64.into()),
            "frame",
        ),
        (Box::new(|m| m["frame"]["channels"] = 4.into()), "frame"),
        (
            Box::new(|m| m["chunks"][0]["file"] = "../frames-00000.bin".into()),
            "chunks[0]: file",
        ),
        (
            Box::new(|m| m["chunks"][0]["samples"] = (u64::MAX / 2).into()),
            "chunks[0]: samples",
        ),
        (
            Box::new(|m| m["chunks"][0]["bytes"] = 1.into()),
            "cannot hold",
        ),
        (Box::new(|m| m["labels"]["bytes"] = 10.into()), "labels"),
        (
            Box::new(|m| m["labels"]["bytes"] = (1u64 << 40).into()),
            "labels",
        ),
    ];
    for (edit, want) in cases {
        std::fs::write(dir.join("manifest.json"), &m0).unwrap();
        edit_manifest(&dir, edit);
        let e = err(&dir);
        assert!(
            e.contains("manifest.json") && e.contains(want),
            "{want}: {e}"
        );
    }
    std::fs::write(dir.join("manifest.json"), &m0).unwrap();
    Dataset::open(&dir).unwrap();

    // A label outside [-1, 1], with checksums that agree: refused, naming the line.
    let lp = dir.join("labels.csv");
    let labels = std::fs::read_to_string(&lp).unwrap();
    let mut rows: Vec<String> = labels.lines().map(str::to_string).collect();
    let mut f: Vec<String> = rows[2].split(',').map(str::to_string).collect();
    f[2] = "5".into();
    rows[2] = f.join(",");
    let text = rows.join("\n") + "\n";
    std::fs::write(&lp, &text).unwrap();
    edit_manifest(&dir, |m| {
        m["labels"]["bytes"] = (text.len() as u64).into();
        m["labels"]["crc32"] = format!("{:08x}", crc32fast::hash(text.as_bytes())).into();
    });
    let e = err(&dir);
    assert!(
        e.contains("labels.csv") && e.contains("line 3") && e.contains("outside [-1, 1]"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_new_dataset_never_overwrites_files_it_did_not_write() {
    let dir = tmp("foreign");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("labels.csv"), "my own labels").unwrap();
    let e = DatasetWriter::create(&dir, SHAPE).unwrap_err().to_string();
    assert!(e.contains("not empty"), "{e}");
    assert_eq!(
        std::fs::read(dir.join("labels.csv")).unwrap(),
        b"my own labels"
    );
    assert!(DatasetWriter::create_or_append(&dir, SHAPE).is_err());
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        1,
        "nothing was added"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(128))]

    /// Any numbers and names in a manifest: opening the dataset returns it or an error,
    /// never panics, aborts or allocates from an unchecked count.
    #[test]
    fn any_manifest_opens_or_fails_cleanly(
        samples in proptest::prelude::any::<u64>(),
        width in proptest::prelude::any::<u32>(),
        height in proptest::prelude::any::<u32>(),
        channels in 0u32..5,
        chunk_samples in proptest::prelude::any::<u64>(),
        chunk_bytes in proptest::prelude::any::<u64>(),
        labels_bytes in proptest::prelude::any::<u64>(),
        labels_samples in proptest::prelude::any::<u64>(),
        chunks in 0usize..3,
        name in "[a-z./-]{0,20}",
    ) {
        let dir = tmp("prop");
        write(&dir, 0..3, "t");
        let entry = serde_json::json!({
            "file": if name.is_empty() { "frames-00000.bin".to_string() } else { name },
            "samples": chunk_samples, "bytes": chunk_bytes, "crc32": "00000000"
        });
        edit_manifest(&dir, |m| {
            m["samples"] = samples.into();
            m["frame"] = serde_json::json!({"width": width, "height": height, "channels": channels});
            m["chunks"] = serde_json::Value::Array(vec![entry; chunks]);
            m["labels"]["bytes"] = labels_bytes.into();
            m["labels"]["samples"] = labels_samples.into();
        });
        let _ = Dataset::open(&dir);
        let _ = DatasetWriter::append(&dir);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

#[test]
fn the_fuzzers_manifest_seed_is_a_valid_dataset() {
    // fuzz/seeds/manifest/small: manifest.json, one 0xff byte, labels.csv, beside the
    // 2-frame chunk the fuzz target writes. Regenerate it if the format changes.
    let seed = std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/seeds/manifest/small"),
    )
    .unwrap();
    let cut = seed.iter().position(|&b| b == 0xff).unwrap();
    let dir = tmp("fuzz-seed");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("manifest.json"), &seed[..cut]).unwrap();
    std::fs::write(dir.join("labels.csv"), &seed[cut + 1..]).unwrap();
    std::fs::write(dir.join("frames-00000.bin"), [7u8; 2 * 8 * 4 * 3]).unwrap();
    assert_eq!(Dataset::open(&dir).unwrap().len(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}
