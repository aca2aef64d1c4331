//! The on-disk dataset: camera frames, steering labels and per-sample provenance.
//!
//! A dataset is a folder:
//!
//! | file | content |
//! |---|---|
//! | `manifest.json` | format name and version, frame size, sample count, and for every other file its size and CRC-32; the only file that says what the dataset holds |
//! | `labels.csv` | one row per sample: `index,chunk,steering,iteration,track,run,decision,s_m,lateral_m,heading_error_rad,driver,safe,seed` |
//! | `frames-NNNNN.bin` | raw frames, one after another, each `height * width * 3` bytes of RGB, rows top first |
//!
//! Appending streams: a writer adds a new frames chunk and appends rows to `labels.csv`,
//! then commits by rewriting `manifest.json` atomically. Nothing already written is read
//! back or rewritten. A crash before the commit leaves the previous dataset intact (the
//! next writer truncates the uncommitted tail). A reader checks every size and checksum
//! against the manifest and refuses a truncated or corrupt dataset with an error naming
//! the file, so a dataset is never silently read short.
//!
//! Everything opens without this program: the labels are plain CSV and a frame `i` of a
//! chunk is the bytes at `i * frame_bytes`.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{ImitationError, Result};

/// The format name in every manifest.
pub const FORMAT: &str = "lanekeep-dataset";
/// The format version this code writes and reads.
pub const VERSION: u32 = 1;
/// Most frames in one chunk file.
pub const MAX_CHUNK_SAMPLES: u64 = 4096;
/// Most samples in one dataset (the thesis's largest aggregate is ~5,000).
pub const MAX_SAMPLES: u64 = 10_000_000;
/// Largest frame side, pixels.
pub const MAX_FRAME_SIDE: u32 = 4096;
/// Largest `manifest.json`, bytes.
pub const MAX_MANIFEST_BYTES: u64 = 64 << 20;
/// Longest `labels.csv` row, bytes (a real row is ~100).
pub const MAX_LABEL_ROW_BYTES: u64 = 1024;
/// Shortest possible `labels.csv` row, bytes: 13 columns, the shortest values.
const MIN_LABEL_ROW_BYTES: u64 = 32;
pub(crate) const LABELS: &str = "labels.csv";
pub(crate) const MANIFEST: &str = "manifest.json";
pub(crate) const HEADER: &str = "index,chunk,steering,iteration,track,run,decision,s_m,lateral_m,heading_error_rad,driver,safe,seed\n";

/// Who was in control when a sample was recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Controller {
    /// The scripted expert.
    Expert,
    /// The learned policy.
    Policy,
}

impl Controller {
    fn as_str(self) -> &'static str {
        match self {
            Controller::Expert => "expert",
            Controller::Policy => "policy",
        }
    }
}

/// Provenance and label of one sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleMeta {
    /// The expert's steering command for this frame: the imitation label, [-1, 1].
    pub steering: f64,
    /// Imitation iteration that collected it (0: initial data).
    pub iteration: u32,
    /// Track (file stem).
    pub track: String,
    /// Run number on that track within the iteration, from 1.
    pub run: u32,
    /// Decision index within the run.
    pub decision: u64,
    /// Arc length of the car, metres.
    pub s_m: f64,
    /// Offset from the right-lane centre, metres.
    pub lateral_m: f64,
    /// Heading error, radians.
    pub heading_error_rad: f64,
    /// Who was driving.
    pub driver: Controller,
    /// Whether the policy's command was within the safety margin of the expert's.
    pub safe: bool,
    /// Seed of the run.
    pub seed: u64,
}

/// Size of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FrameShape {
    /// Pixels.
    pub width: u32,
    /// Pixels.
    pub height: u32,
    /// Always 3 (RGB).
    pub channels: u32,
}

impl FrameShape {
    /// The policy's 200x66 RGB input.
    pub const MODEL_INPUT: FrameShape = FrameShape {
        width: lanekeep_policy::INPUT_W as u32,
        height: lanekeep_policy::INPUT_H as u32,
        channels: 3,
    };

    /// Bytes per frame.
    pub fn bytes(&self) -> usize {
        (self.width * self.height * self.channels) as usize
    }
}

/// A file listed in the manifest.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileEntry {
    /// File name inside the dataset folder.
    pub file: String,
    /// Samples it holds.
    pub samples: u64,
    /// Size in bytes.
    pub bytes: u64,
    /// CRC-32 (IEEE) of its bytes, as 8 hex digits.
    pub crc32: String,
}

/// `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// Format version.
    pub version: u32,
    /// Frame size.
    pub frame: FrameShape,
    /// Total samples.
    pub samples: u64,
    /// Frames chunks in order.
    pub chunks: Vec<FileEntry>,
    /// The labels file.
    pub labels: FileEntry,
}

pub(crate) fn io_err(path: &Path, source: std::io::Error) -> ImitationError {
    ImitationError::Io {
        path: path.to_path_buf(),
        source,
    }
}

pub(crate) fn bad(path: &Path, reason: impl Into<String>) -> ImitationError {
    ImitationError::Dataset {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

pub(crate) fn hex(crc: u32) -> String {
    format!("{crc:08x}")
}

/// CRC-32 and length of a file's first `limit` bytes, streamed.
pub(crate) fn crc_of(path: &Path, limit: u64) -> Result<(u32, u64)> {
    let f = File::open(path).map_err(|e| io_err(path, e))?;
    let mut r = BufReader::with_capacity(1 << 20, f.take(limit));
    let mut h = crc32fast::Hasher::new();
    let mut n = 0u64;
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let k = r.read(&mut buf).map_err(|e| io_err(path, e))?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((h.finalize(), n))
}

pub(crate) fn write_manifest(dir: &Path, m: &Manifest) -> Result<()> {
    crate::fsutil::write_json_atomic(&dir.join(MANIFEST), m)
}

pub(crate) fn read_manifest(dir: &Path) -> Result<Manifest> {
    let path = dir.join(MANIFEST);
    let text =
        lanekeep_track::read_capped(&path, MAX_MANIFEST_BYTES).map_err(|e| io_err(&path, e))?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| bad(&path, format!("not a dataset manifest: {e}")))?;
    check_manifest(&m).map_err(|reason| bad(&path, reason))?;
    Ok(m)
}

/// Every count, size and name in a manifest within its limit, before anything is
/// allocated or opened from it.
pub(crate) fn check_manifest(m: &Manifest) -> std::result::Result<(), String> {
    if m.format != FORMAT {
        return Err(format!("format is \"{}\", expected \"{FORMAT}\"", m.format));
    }
    if m.version != VERSION {
        return Err(format!(
            "version {} is not supported (this build reads {VERSION})",
            m.version
        ));
    }
    let f = m.frame;
    if f.channels != 3
        || !(1..=MAX_FRAME_SIDE).contains(&f.width)
        || !(1..=MAX_FRAME_SIDE).contains(&f.height)
    {
        return Err(format!(
            "frame: {}x{}x{} must be RGB (3 channels) with sides of 1..={MAX_FRAME_SIDE} pixels",
            f.width, f.height, f.channels
        ));
    }
    if m.samples > MAX_SAMPLES {
        return Err(format!(
            "samples: {} is above the limit of {MAX_SAMPLES}",
            m.samples
        ));
    }
    let fb = f.bytes() as u64;
    let mut chunk_total = 0u64;
    for (i, c) in m.chunks.iter().enumerate() {
        let name = format!("frames-{i:05}.bin");
        if c.file != name {
            return Err(format!(
                "chunks[{i}]: file {:?} is not {name:?} (chunk files are named by position, inside the folder)",
                c.file
            ));
        }
        if c.samples == 0 || c.samples > MAX_CHUNK_SAMPLES {
            return Err(format!(
                "chunks[{i}]: samples {} is outside the limits 1..={MAX_CHUNK_SAMPLES}",
                c.samples
            ));
        }
        if c.bytes != c.samples * fb {
            return Err(format!(
                "chunks[{i}]: {} bytes cannot hold {} frames of {fb} bytes",
                c.bytes, c.samples
            ));
        }
        chunk_total += c.samples;
        if chunk_total > MAX_SAMPLES {
            return Err(format!(
                "chunks: more than the limit of {MAX_SAMPLES} samples"
            ));
        }
    }
    if chunk_total != m.samples || m.labels.samples != m.samples {
        return Err(format!(
            "inconsistent counts: samples {}, in chunks {chunk_total}, in labels {}",
            m.samples, m.labels.samples
        ));
    }
    if m.labels.file != LABELS {
        return Err(format!(
            "labels: file {:?} is not {LABELS:?}",
            m.labels.file
        ));
    }
    // The rows' size bounds the sample count by what is really on disk (the file's
    // length is checked before a row is read).
    let most = HEADER.len() as u64 + m.samples * MAX_LABEL_ROW_BYTES;
    let least = HEADER.len() as u64 + m.samples * MIN_LABEL_ROW_BYTES;
    if !(least..=most).contains(&m.labels.bytes) {
        return Err(format!(
            "labels: {} bytes is outside the limits {least}..={most} for {} rows",
            m.labels.bytes, m.samples
        ));
    }
    Ok(())
}

mod reader;
mod writer;

pub use reader::Dataset;
pub use writer::DatasetWriter;
