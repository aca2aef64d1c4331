//! Streaming appends to a dataset.

use std::fs::{File, OpenOptions};
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use super::{
    FORMAT, FileEntry, FrameShape, HEADER, LABELS, MANIFEST, MAX_CHUNK_SAMPLES, Manifest,
    SampleMeta, VERSION, bad, crc_of, hex, io_err, read_manifest, write_manifest,
};
use crate::error::Result;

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
        if dir.join(MANIFEST).exists() {
            return Err(bad(
                dir,
                "already holds a dataset (append to it, or choose another folder)",
            ));
        }
        // A new dataset goes into a new or empty folder only: files of the same names
        // (labels.csv, frames-00000.bin) that something else wrote are never overwritten.
        if !crate::paths::is_empty_folder(dir)? {
            return Err(bad(
                dir,
                "is not empty and holds no dataset: a new dataset needs a new or empty folder \
                 (nothing was written)",
            ));
        }
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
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
        if !(-1.0..=1.0).contains(&meta.steering) {
            return Err(bad(
                &self.dir,
                format!("a sample's label {} is outside [-1, 1]", meta.steering),
            ));
        }
        if !meta.s_m.is_finite()
            || !meta.lateral_m.is_finite()
            || !meta.heading_error_rad.is_finite()
        {
            return Err(bad(&self.dir, "a sample's provenance is not finite"));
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
