//! The examples an aggregating algorithm keeps: every earlier stage's training and
//! validation examples, read from disk once per experiment run and held in memory for the
//! iterations after (SafeDAGGER and DAgger retrain on all of them every iteration). The
//! base model's examples are one entry shared by every algorithm. At the paper's scale an
//! aggregating algorithm holds its 901 base examples and up to 10 x 450 more, 39,600 bytes
//! each: about 214 MB at its tenth iteration (the base's 36 MB counted once for all).
//!
//! A resumed run reads them again: the cache only saves reading, never changes a byte.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

use super::iteration::{examples_of, select};
use super::layout::StageDir;
use super::split::Split;
use crate::dataset::Dataset;
use crate::error::Result;

/// One stage's kept examples.
#[derive(Debug)]
pub(super) struct Kept {
    /// Training frames (model inputs, back to back) and labels.
    pub(super) frames: Vec<u8>,
    pub(super) labels: Vec<f32>,
    /// Validation frames and labels.
    pub(super) vframes: Vec<u8>,
    pub(super) vlabels: Vec<f32>,
}

/// The stages read so far, by folder.
#[derive(Debug, Default)]
pub(super) struct KeptCache(Mutex<BTreeMap<PathBuf, Arc<Kept>>>);

impl KeptCache {
    /// The kept examples of `stage` (read on first use).
    pub(super) fn get(&self, stage: &StageDir) -> Result<Arc<Kept>> {
        let key = stage.path().to_path_buf();
        if let Some(k) = self.0.lock().expect("kept lock").get(&key) {
            return Ok(Arc::clone(k));
        }
        let ds = Dataset::open(&stage.data())?;
        let split = Split::load(&stage.split(), ds.len())?;
        let (f, l) = examples_of(&ds, None)?;
        let (frames, labels) = select(&f, &l, &split.train);
        let (vframes, vlabels) = select(&f, &l, &split.validation);
        let kept = Arc::new(Kept {
            frames,
            labels,
            vframes,
            vlabels,
        });
        self.0
            .lock()
            .expect("kept lock")
            .insert(key, Arc::clone(&kept));
        Ok(kept)
    }
}
