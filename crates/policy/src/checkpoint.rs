//! Checkpoints: `NAME.safetensors` (weights, and EWC Fishers and anchors) beside
//! `NAME.json` (format, architecture, EWC settings, the caller's training config and data
//! provenance, and the CRC-32 of the weights file, so a pair that does not belong together
//! is refused). Both are written to temporary names and renamed.

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::error::{PolicyError, Result};
use crate::ewc::{Anchor, Ewc, EwcMode};
use crate::model::{Architecture, PilotNet};

const FORMAT: &str = "lanekeep-policy";
const VERSION: u32 = 1;

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Meta {
    format: String,
    version: u32,
    architecture: Architecture,
    parameter_count: usize,
    weights_file: String,
    weights_crc32: String,
    ewc: Option<EwcMeta>,
    info: serde_json::Value,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct EwcMeta {
    lambda: f64,
    mode: EwcMode,
    anchors: usize,
}

/// A loaded checkpoint.
#[derive(Debug)]
pub struct Checkpoint {
    /// The network.
    pub net: PilotNet,
    /// Its EWC state, if it was saved with one.
    pub ewc: Option<Ewc>,
    /// What the saver recorded (training config, data provenance, ...).
    pub info: serde_json::Value,
}

fn ck(path: &Path, reason: impl Into<String>) -> PolicyError {
    PolicyError::Checkpoint {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn paths(path: &Path) -> (PathBuf, PathBuf) {
    (
        path.with_extension("safetensors"),
        path.with_extension("json"),
    )
}

fn tmp_of(p: &Path) -> PathBuf {
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    p.with_file_name(format!(".{name}.{}.tmp", std::process::id()))
}

fn crc_file(p: &Path) -> Result<String> {
    let bytes = std::fs::read(p).map_err(|e| ck(p, format!("cannot read: {e}")))?;
    Ok(format!("{:08x}", crc32fast::hash(&bytes)))
}

/// Saves `net` (and `ewc`) as `path` with extensions `.safetensors` and `.json`.
pub fn save_checkpoint(
    path: &Path,
    net: &PilotNet,
    ewc: Option<&Ewc>,
    info: serde_json::Value,
) -> Result<()> {
    let (wpath, jpath) = paths(path);
    let mut tensors: HashMap<String, Tensor> = HashMap::new();
    for (n, v) in net.params() {
        tensors.insert(n.clone(), v.as_tensor().copy()?);
    }
    if let Some(e) = ewc {
        for (k, a) in e.anchors.iter().enumerate() {
            for (n, t) in &a.fisher {
                tensors.insert(format!("ewc.{k}.fisher.{n}"), t.clone());
            }
            for (n, t) in &a.params {
                tensors.insert(format!("ewc.{k}.anchor.{n}"), t.clone());
            }
        }
    }
    let wtmp = tmp_of(&wpath);
    candle_core::safetensors::save(&tensors, &wtmp)
        .map_err(|e| ck(&wpath, format!("cannot write: {e}")))?;
    let meta = Meta {
        format: FORMAT.into(),
        version: VERSION,
        architecture: net.architecture().clone(),
        parameter_count: net.architecture().parameter_count(),
        weights_file: wpath
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        weights_crc32: crc_file(&wtmp)?,
        ewc: ewc.map(|e| EwcMeta {
            lambda: e.lambda,
            mode: e.mode,
            anchors: e.anchors.len(),
        }),
        info,
    };
    let jtmp = tmp_of(&jpath);
    let text = serde_json::to_string_pretty(&meta).map_err(|e| ck(&jpath, e.to_string()))? + "\n";
    (|| {
        let mut f = std::fs::File::create(&jtmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()?;
        std::fs::rename(&wtmp, &wpath)?;
        std::fs::rename(&jtmp, &jpath)
    })()
    .map_err(|e| ck(&jpath, format!("cannot write: {e}")))
}

/// Loads a checkpoint saved by [`save_checkpoint`] onto `device`. Missing, corrupt,
/// mismatched or wrongly shaped files are errors naming the file.
pub fn load_checkpoint(path: &Path, device: &Device) -> Result<Checkpoint> {
    let (wpath, jpath) = paths(path);
    let text =
        std::fs::read_to_string(&jpath).map_err(|e| ck(&jpath, format!("cannot read: {e}")))?;
    let meta: Meta = serde_json::from_str(&text)
        .map_err(|e| ck(&jpath, format!("not a lanekeep checkpoint: {e}")))?;
    if meta.format != FORMAT || meta.version != VERSION {
        return Err(ck(
            &jpath,
            format!(
                "format {} v{} is not {FORMAT} v{VERSION}",
                meta.format, meta.version
            ),
        ));
    }
    let crc = crc_file(&wpath)?;
    if crc != meta.weights_crc32 {
        return Err(ck(
            &wpath,
            format!(
                "checksum {crc} does not match {} in {}: corrupt, or not the weights saved with it",
                meta.weights_crc32,
                jpath.display()
            ),
        ));
    }
    let tensors = candle_core::safetensors::load(&wpath, device)
        .map_err(|e| ck(&wpath, format!("not readable as safetensors: {e}")))?;
    let net = PilotNet::new(meta.architecture.clone(), 0, device)?;
    let take = |name: &str, shape: &[usize]| -> Result<Tensor> {
        let t = tensors
            .get(name)
            .ok_or_else(|| ck(&wpath, format!("tensor {name} is missing")))?;
        if t.dims() != shape {
            return Err(ck(
                &wpath,
                format!(
                    "tensor {name} has shape {:?}, the architecture needs {shape:?}",
                    t.dims()
                ),
            ));
        }
        Ok(t.clone())
    };
    let mut values = BTreeMap::new();
    for (n, v) in net.params() {
        values.insert(n.clone(), take(n, v.dims())?);
    }
    net.assign(&values)?;
    let ewc = match &meta.ewc {
        None => None,
        Some(m) => {
            let mut e = Ewc::new(m.lambda, m.mode)?;
            for k in 0..m.anchors {
                let mut a = Anchor {
                    fisher: BTreeMap::new(),
                    params: BTreeMap::new(),
                };
                for (n, v) in net.params() {
                    a.fisher
                        .insert(n.clone(), take(&format!("ewc.{k}.fisher.{n}"), v.dims())?);
                    a.params
                        .insert(n.clone(), take(&format!("ewc.{k}.anchor.{n}"), v.dims())?);
                }
                e.anchors.push(a);
            }
            Some(e)
        }
    };
    Ok(Checkpoint {
        net,
        ewc,
        info: meta.info,
    })
}
