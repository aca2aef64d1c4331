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

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{ImitationError, Result};

/// The format name in every manifest.
pub const FORMAT: &str = "lanekeep-dataset";
/// The format version this code writes and reads.
pub const VERSION: u32 = 1;
/// Most frames in one chunk file.
pub const MAX_CHUNK_SAMPLES: u64 = 4096;
const LABELS: &str = "labels.csv";
const MANIFEST: &str = "manifest.json";
const HEADER: &str = "index,chunk,steering,iteration,track,run,decision,s_m,lateral_m,heading_error_rad,driver,safe,seed\n";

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

fn io_err(path: &Path, source: std::io::Error) -> ImitationError {
    ImitationError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn bad(path: &Path, reason: impl Into<String>) -> ImitationError {
    ImitationError::Dataset {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn hex(crc: u32) -> String {
    format!("{crc:08x}")
}

/// CRC-32 and length of a file's first `limit` bytes, streamed.
fn crc_of(path: &Path, limit: u64) -> Result<(u32, u64)> {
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

fn write_manifest(dir: &Path, m: &Manifest) -> Result<()> {
    let path = dir.join(MANIFEST);
    let tmp = dir.join(format!(".{MANIFEST}.{}.tmp", std::process::id()));
    let mut text = serde_json::to_string_pretty(m).expect("manifest serialises");
    text.push('\n');
    let res = (|| {
        let mut f = File::create(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&tmp, &path)
    })();
    res.map_err(|e| io_err(&path, e))
}

fn read_manifest(dir: &Path) -> Result<Manifest> {
    let path = dir.join(MANIFEST);
    let text = std::fs::read_to_string(&path).map_err(|e| io_err(&path, e))?;
    let m: Manifest = serde_json::from_str(&text)
        .map_err(|e| bad(&path, format!("not a dataset manifest: {e}")))?;
    if m.format != FORMAT {
        return Err(bad(
            &path,
            format!("format is \"{}\", expected \"{FORMAT}\"", m.format),
        ));
    }
    if m.version != VERSION {
        return Err(bad(
            &path,
            format!(
                "version {} is not supported (this build reads {VERSION})",
                m.version
            ),
        ));
    }
    if m.frame.channels != 3 || m.frame.width == 0 || m.frame.height == 0 {
        return Err(bad(&path, "frame must be RGB with a positive size"));
    }
    let chunk_total: u64 = m.chunks.iter().map(|c| c.samples).sum();
    if chunk_total != m.samples || m.labels.samples != m.samples {
        return Err(bad(
            &path,
            format!(
                "inconsistent counts: samples {}, in chunks {chunk_total}, in labels {}",
                m.samples, m.labels.samples
            ),
        ));
    }
    Ok(m)
}

/// Appends samples to a dataset; [`DatasetWriter::commit`] makes them part of it.
#[derive(Debug)]
pub struct DatasetWriter {
    dir: PathBuf,
    manifest: Manifest,
    labels: File,
    labels_crc: crc32fast::Hasher,
    labels_bytes: u64,
    chunk: Option<(File, FileEntry, crc32fast::Hasher)>,
    pending: u64,
}

impl DatasetWriter {
    /// Creates a new, empty dataset in `dir` (created if missing; must not hold one).
    pub fn create(dir: &Path, frame: FrameShape) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        if dir.join(MANIFEST).exists() {
            return Err(bad(
                dir,
                "already holds a dataset (append to it, or choose another folder)",
            ));
        }
        let labels_path = dir.join(LABELS);
        let mut labels = File::create(&labels_path).map_err(|e| io_err(&labels_path, e))?;
        labels
            .write_all(HEADER.as_bytes())
            .map_err(|e| io_err(&labels_path, e))?;
        let mut h = crc32fast::Hasher::new();
        h.update(HEADER.as_bytes());
        let manifest = Manifest {
            format: FORMAT.into(),
            version: VERSION,
            frame,
            samples: 0,
            chunks: Vec::new(),
            labels: FileEntry {
                file: LABELS.into(),
                samples: 0,
                bytes: HEADER.len() as u64,
                crc32: hex(h.clone().finalize()),
            },
        };
        write_manifest(dir, &manifest)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest,
            labels,
            labels_crc: h,
            labels_bytes: HEADER.len() as u64,
            chunk: None,
            pending: 0,
        })
    }

    /// Opens an existing dataset to add samples, without reading its frames: only the
    /// labels' committed bytes are checksummed (to resume the CRC). An uncommitted tail
    /// left by a crash is cut off.
    pub fn append(dir: &Path) -> Result<Self> {
        let manifest = read_manifest(dir)?;
        let labels_path = dir.join(LABELS);
        let (crc, n) = crc_of(&labels_path, manifest.labels.bytes)?;
        if n != manifest.labels.bytes || hex(crc) != manifest.labels.crc32 {
            return Err(bad(
                &labels_path,
                "labels do not match the manifest (truncated or modified)",
            ));
        }
        for c in &manifest.chunks {
            let p = dir.join(&c.file);
            let len = std::fs::metadata(&p).map_err(|e| io_err(&p, e))?.len();
            if len < c.bytes {
                return Err(bad(
                    &p,
                    format!("truncated: {len} bytes, manifest says {}", c.bytes),
                ));
            }
        }
        let mut labels = OpenOptions::new()
            .write(true)
            .open(&labels_path)
            .map_err(|e| io_err(&labels_path, e))?;
        labels
            .set_len(manifest.labels.bytes)
            .map_err(|e| io_err(&labels_path, e))?;
        labels
            .seek(SeekFrom::End(0))
            .map_err(|e| io_err(&labels_path, e))?;
        let labels_crc = crc32fast::Hasher::new_with_initial_len(crc, n);
        Ok(Self {
            dir: dir.to_path_buf(),
            labels_bytes: manifest.labels.bytes,
            manifest,
            labels,
            labels_crc,
            chunk: None,
            pending: 0,
        })
    }

    /// Creates the dataset, or appends to the one already in `dir`. A frame size that
    /// differs from the existing dataset's is an error.
    pub fn create_or_append(dir: &Path, frame: FrameShape) -> Result<Self> {
        if dir.join(MANIFEST).exists() {
            let w = Self::append(dir)?;
            if w.manifest.frame != frame {
                return Err(bad(
                    &dir.join(MANIFEST),
                    format!(
                        "frames are {}x{}, new samples are {}x{}",
                        w.manifest.frame.width, w.manifest.frame.height, frame.width, frame.height
                    ),
                ));
            }
            Ok(w)
        } else {
            Self::create(dir, frame)
        }
    }

    /// Samples committed before this writer plus those pushed since.
    pub fn len(&self) -> u64 {
        self.manifest.samples + self.pending
    }

    /// Whether there are no samples at all.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Adds one sample (not visible to readers until [`Self::commit`]).
    pub fn push(&mut self, frame: &[u8], meta: &SampleMeta) -> Result<()> {
        let fb = self.manifest.frame.bytes();
        if frame.len() != fb {
            return Err(bad(
                &self.dir,
                format!(
                    "frame has {} bytes, the dataset's frames have {fb}",
                    frame.len()
                ),
            ));
        }
        if !meta.steering.is_finite() || !meta.s_m.is_finite() || !meta.lateral_m.is_finite() {
            return Err(bad(
                &self.dir,
                "a sample's label or provenance is not finite",
            ));
        }
        if meta.track.contains([',', '"', '\n']) {
            return Err(bad(
                &self.dir,
                format!("track name {:?} cannot go in a CSV field", meta.track),
            ));
        }
        let full = self
            .chunk
            .as_ref()
            .is_some_and(|(_, e, _)| e.samples >= MAX_CHUNK_SAMPLES);
        if self.chunk.is_none() || full {
            self.close_chunk()?;
            let name = format!("frames-{:05}.bin", self.manifest.chunks.len());
            let p = self.dir.join(&name);
            let f = File::create(&p).map_err(|e| io_err(&p, e))?;
            self.chunk = Some((
                f,
                FileEntry {
                    file: name,
                    samples: 0,
                    bytes: 0,
                    crc32: String::new(),
                },
                crc32fast::Hasher::new(),
            ));
        }
        let chunk_index = self.manifest.chunks.len();
        let index = self.len();
        let (f, entry, h) = self.chunk.as_mut().expect("chunk just opened");
        let p = self.dir.join(&entry.file);
        f.write_all(frame).map_err(|e| io_err(&p, e))?;
        h.update(frame);
        entry.samples += 1;
        entry.bytes += frame.len() as u64;
        let row = format!(
            "{index},{chunk_index},{},{},{},{},{},{},{},{},{},{},{}\n",
            meta.steering,
            meta.iteration,
            meta.track,
            meta.run,
            meta.decision,
            meta.s_m,
            meta.lateral_m,
            meta.heading_error_rad,
            meta.driver.as_str(),
            meta.safe,
            meta.seed
        );
        let lp = self.dir.join(LABELS);
        self.labels
            .write_all(row.as_bytes())
            .map_err(|e| io_err(&lp, e))?;
        self.labels_crc.update(row.as_bytes());
        self.labels_bytes += row.len() as u64;
        self.pending += 1;
        Ok(())
    }

    fn close_chunk(&mut self) -> Result<()> {
        if let Some((f, mut entry, h)) = self.chunk.take() {
            let p = self.dir.join(&entry.file);
            f.sync_all().map_err(|e| io_err(&p, e))?;
            entry.crc32 = hex(h.finalize());
            self.manifest.chunks.push(entry);
        }
        Ok(())
    }

    /// Makes every pushed sample part of the dataset: flushes the files, then replaces
    /// the manifest atomically.
    pub fn commit(&mut self) -> Result<()> {
        self.close_chunk()?;
        let lp = self.dir.join(LABELS);
        self.labels.sync_all().map_err(|e| io_err(&lp, e))?;
        self.manifest.samples += self.pending;
        self.pending = 0;
        self.manifest.labels = FileEntry {
            file: LABELS.into(),
            samples: self.manifest.samples,
            bytes: self.labels_bytes,
            crc32: hex(self.labels_crc.clone().finalize()),
        };
        write_manifest(&self.dir, &self.manifest)
    }
}

/// A verified dataset: labels and provenance in memory, frames read on demand.
#[derive(Debug, Clone)]
pub struct Dataset {
    dir: PathBuf,
    manifest: Manifest,
    samples: Vec<SampleMeta>,
    /// (chunk index, index within chunk) of each sample.
    location: Vec<(usize, u64)>,
}

fn field<'a>(path: &Path, line: usize, fields: &[&'a str], i: usize) -> Result<&'a str> {
    fields
        .get(i)
        .copied()
        .ok_or_else(|| bad(path, format!("line {line}: missing column {}", i + 1)))
}

fn num<T: std::str::FromStr>(path: &Path, line: usize, name: &str, s: &str) -> Result<T> {
    s.parse().map_err(|_| {
        bad(
            path,
            format!("line {line}: {name} {s:?} is not a valid number"),
        )
    })
}

impl Dataset {
    /// Opens `dir`, checking sizes and CRC-32 of every file against the manifest.
    pub fn open(dir: &Path) -> Result<Self> {
        let manifest = read_manifest(dir)?;
        let fb = manifest.frame.bytes() as u64;
        for c in &manifest.chunks {
            let p = dir.join(&c.file);
            if c.bytes != c.samples * fb {
                return Err(bad(
                    &dir.join(MANIFEST),
                    format!(
                        "{}: {} bytes cannot hold {} frames",
                        c.file, c.bytes, c.samples
                    ),
                ));
            }
            let len = std::fs::metadata(&p).map_err(|e| io_err(&p, e))?.len();
            if len < c.bytes {
                return Err(bad(
                    &p,
                    format!("truncated: {len} bytes, manifest says {}", c.bytes),
                ));
            }
            let (crc, _) = crc_of(&p, c.bytes)?;
            if hex(crc) != c.crc32 {
                return Err(bad(
                    &p,
                    format!(
                        "checksum mismatch (crc32 {} , manifest says {}): corrupt",
                        hex(crc),
                        c.crc32
                    ),
                ));
            }
            if len > c.bytes {
                tracing::warn!(file = %p.display(), "ignoring uncommitted bytes after the last committed frame");
            }
        }
        let lp = dir.join(LABELS);
        let len = std::fs::metadata(&lp).map_err(|e| io_err(&lp, e))?.len();
        if len < manifest.labels.bytes {
            return Err(bad(
                &lp,
                format!(
                    "truncated: {len} bytes, manifest says {}",
                    manifest.labels.bytes
                ),
            ));
        }
        let (crc, _) = crc_of(&lp, manifest.labels.bytes)?;
        if hex(crc) != manifest.labels.crc32 {
            return Err(bad(&lp, "checksum mismatch: corrupt or edited"));
        }
        let reader = BufReader::new(
            File::open(&lp)
                .map_err(|e| io_err(&lp, e))?
                .take(manifest.labels.bytes),
        );
        let mut samples = Vec::with_capacity(manifest.samples as usize);
        let mut location = Vec::with_capacity(manifest.samples as usize);
        let mut within = vec![0u64; manifest.chunks.len()];
        for (n, line) in reader.lines().enumerate() {
            let line = line.map_err(|e| io_err(&lp, e))?;
            let ln = n + 1;
            if n == 0 {
                if format!("{line}\n") != HEADER {
                    return Err(bad(&lp, "line 1: unexpected header"));
                }
                continue;
            }
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != 13 {
                return Err(bad(
                    &lp,
                    format!("line {ln}: {} columns, expected 13", f.len()),
                ));
            }
            let index: u64 = num(&lp, ln, "index", field(&lp, ln, &f, 0)?)?;
            if index != samples.len() as u64 {
                return Err(bad(
                    &lp,
                    format!("line {ln}: index {index}, expected {}", samples.len()),
                ));
            }
            let chunk: usize = num(&lp, ln, "chunk", f[1])?;
            if chunk >= manifest.chunks.len() {
                return Err(bad(&lp, format!("line {ln}: chunk {chunk} does not exist")));
            }
            let driver = match f[10] {
                "expert" => Controller::Expert,
                "policy" => Controller::Policy,
                other => return Err(bad(&lp, format!("line {ln}: driver {other:?}"))),
            };
            let safe = match f[11] {
                "true" => true,
                "false" => false,
                other => return Err(bad(&lp, format!("line {ln}: safe {other:?}"))),
            };
            let meta = SampleMeta {
                steering: num(&lp, ln, "steering", f[2])?,
                iteration: num(&lp, ln, "iteration", f[3])?,
                track: f[4].to_string(),
                run: num(&lp, ln, "run", f[5])?,
                decision: num(&lp, ln, "decision", f[6])?,
                s_m: num(&lp, ln, "s_m", f[7])?,
                lateral_m: num(&lp, ln, "lateral_m", f[8])?,
                heading_error_rad: num(&lp, ln, "heading_error_rad", f[9])?,
                driver,
                safe,
                seed: num(&lp, ln, "seed", f[12])?,
            };
            if !meta.steering.is_finite() {
                return Err(bad(&lp, format!("line {ln}: steering is not finite")));
            }
            location.push((chunk, within[chunk]));
            within[chunk] += 1;
            samples.push(meta);
        }
        if samples.len() as u64 != manifest.samples {
            return Err(bad(
                &lp,
                format!("{} rows, manifest says {}", samples.len(), manifest.samples),
            ));
        }
        for (i, c) in manifest.chunks.iter().enumerate() {
            if within[i] != c.samples {
                return Err(bad(
                    &lp,
                    format!(
                        "{} rows point into {}, which holds {}",
                        within[i], c.file, c.samples
                    ),
                ));
            }
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest,
            samples,
            location,
        })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether it holds no samples.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Labels and provenance of every sample.
    pub fn samples(&self) -> &[SampleMeta] {
        &self.samples
    }

    /// Reads frame `i`.
    pub fn frame(&self, i: usize) -> Result<Vec<u8>> {
        let (chunk, k) = *self.location.get(i).ok_or_else(|| {
            bad(
                &self.dir,
                format!("sample {i} out of range (0..{})", self.len()),
            )
        })?;
        let fb = self.manifest.frame.bytes();
        let p = self.dir.join(&self.manifest.chunks[chunk].file);
        let mut f = File::open(&p).map_err(|e| io_err(&p, e))?;
        f.seek(SeekFrom::Start(k * fb as u64))
            .map_err(|e| io_err(&p, e))?;
        let mut buf = vec![0u8; fb];
        f.read_exact(&mut buf).map_err(|e| io_err(&p, e))?;
        Ok(buf)
    }

    /// Reads every frame, in sample order, streaming chunk by chunk.
    pub fn all_frames(&self) -> Result<Vec<u8>> {
        let fb = self.manifest.frame.bytes();
        let mut out = Vec::with_capacity(fb * self.len());
        for c in &self.manifest.chunks {
            let p = self.dir.join(&c.file);
            let mut f = File::open(&p).map_err(|e| io_err(&p, e))?.take(c.bytes);
            f.read_to_end(&mut out).map_err(|e| io_err(&p, e))?;
        }
        // Samples are stored chunk by chunk in index order, so this is sample order.
        Ok(out)
    }
}
