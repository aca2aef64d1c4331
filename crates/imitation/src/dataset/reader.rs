//! Opening and verifying a dataset.

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use super::{
    Controller, HEADER, LABELS, Manifest, SampleMeta, bad, crc_of, hex, io_err, read_manifest,
};
use crate::error::Result;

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
        for c in &manifest.chunks {
            let p = dir.join(&c.file);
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
            if !(-1.0..=1.0).contains(&meta.steering) {
                return Err(bad(
                    &lp,
                    format!(
                        "line {ln}: steering {} is outside [-1, 1] (a label is a steering command)",
                        meta.steering
                    ),
                ));
            }
            for (name, v) in [
                ("s_m", meta.s_m),
                ("lateral_m", meta.lateral_m),
                ("heading_error_rad", meta.heading_error_rad),
            ] {
                if !v.is_finite() {
                    return Err(bad(&lp, format!("line {ln}: {name} {v} is not finite")));
                }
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
