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

/// Largest checkpoint JSON read, bytes (PilotNet's is a few KiB plus the caller's info).
pub const MAX_META_BYTES: u64 = 64 << 20;
/// Most EWC anchors in one checkpoint (one is added per iteration).
pub const MAX_ANCHORS: usize = 1_000;
/// Bytes a safetensors file may hold beyond its tensors' data (the JSON header).
const HEADER_ALLOWANCE: u64 = 16 << 20;

fn read_capped(path: &Path, max: u64) -> Result<Vec<u8>> {
    use std::io::Read;
    let f = std::fs::File::open(path).map_err(|e| ck(path, format!("cannot read: {e}")))?;
    let mut bytes = Vec::new();
    f.take(max + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| ck(path, format!("cannot read: {e}")))?;
    if bytes.len() as u64 > max {
        return Err(ck(path, format!("larger than the limit of {max} bytes")));
    }
    Ok(bytes)
}

/// Loads a checkpoint saved by [`save_checkpoint`] onto `device`. Missing, corrupt,
/// mismatched, oversized or wrongly shaped files, an architecture outside
/// [`crate::model::limits`] and non-finite weights are errors naming the file; nothing is
/// allocated from a size before it has been checked.
pub fn load_checkpoint(path: &Path, device: &Device) -> Result<Checkpoint> {
    let (wpath, jpath) = paths(path);
    let text = read_capped(&jpath, MAX_META_BYTES)?;
    let text = String::from_utf8(text).map_err(|_| ck(&jpath, "not UTF-8 text"))?;
    let meta = parse_meta(&text).map_err(|r| ck(&jpath, r))?;
    let weights = read_capped(&wpath, weights_limit(&meta))?;
    from_checked_parts(meta, &weights, &jpath, &wpath, device)
}

/// [`load_checkpoint`] from the two files' contents, `json_path` and `weights_path` naming
/// them in errors: what a fuzzer or a caller holding the bytes in memory uses.
pub fn checkpoint_from_bytes(
    json: &str,
    weights: &[u8],
    json_path: &Path,
    weights_path: &Path,
    device: &Device,
) -> Result<Checkpoint> {
    let meta = parse_meta(json).map_err(|r| ck(json_path, r))?;
    let limit = weights_limit(&meta);
    if weights.len() as u64 > limit {
        return Err(ck(
            weights_path,
            format!("larger than the limit of {limit} bytes for this architecture"),
        ));
    }
    from_checked_parts(meta, weights, json_path, weights_path, device)
}

/// The JSON half parsed and every field checked against its limits.
fn parse_meta(text: &str) -> std::result::Result<Meta, String> {
    let meta: Meta =
        serde_json::from_str(text).map_err(|e| format!("not a lanekeep checkpoint: {e}"))?;
    if meta.format != FORMAT || meta.version != VERSION {
        return Err(format!(
            "format {} v{} is not {FORMAT} v{VERSION}",
            meta.format, meta.version
        ));
    }
    meta.architecture.validate().map_err(|e| e.to_string())?;
    let count = meta.architecture.parameter_count();
    if meta.parameter_count != count {
        return Err(format!(
            "parameter_count {} does not match the architecture's {count}",
            meta.parameter_count
        ));
    }
    if let Some(e) = &meta.ewc {
        if e.anchors > MAX_ANCHORS {
            return Err(format!(
                "ewc.anchors: {} is above the limit of {MAX_ANCHORS}",
                e.anchors
            ));
        }
        Ewc::new(e.lambda, e.mode).map_err(|err| format!("ewc: {err}"))?;
    }
    Ok(meta)
}

/// Most bytes the weights file of `meta` can need: every tensor as float32, plus a header.
fn weights_limit(meta: &Meta) -> u64 {
    let copies = 1 + 2 * meta.ewc.as_ref().map_or(0, |e| e.anchors) as u64;
    4 * meta.parameter_count as u64 * copies + HEADER_ALLOWANCE
}

fn from_checked_parts(
    meta: Meta,
    weights: &[u8],
    jpath: &Path,
    wpath: &Path,
    device: &Device,
) -> Result<Checkpoint> {
    let crc = format!("{:08x}", crc32fast::hash(weights));
    if crc != meta.weights_crc32 {
        return Err(ck(
            wpath,
            format!(
                "checksum {crc} does not match {} in {}: corrupt, or not the weights saved with it",
                meta.weights_crc32,
                jpath.display()
            ),
        ));
    }
    let tensors = candle_core::safetensors::load_buffer(weights, device)
        .map_err(|e| ck(wpath, format!("not readable as safetensors: {e}")))?;
    let net = PilotNet::new(meta.architecture.clone(), 0, device)
        .map_err(|e| ck(jpath, e.to_string()))?;
    // Every tensor taken is float32, of the architecture's shape, and finite (a Fisher
    // also non-negative): a network of NaNs is refused here, not driven.
    let take = |name: &str, shape: &[usize], non_negative: bool| -> Result<Tensor> {
        let t = tensors
            .get(name)
            .ok_or_else(|| ck(wpath, format!("tensor {name} is missing")))?;
        if t.dims() != shape {
            return Err(ck(
                wpath,
                format!(
                    "tensor {name} has shape {:?}, the architecture needs {shape:?}",
                    t.dims()
                ),
            ));
        }
        if t.dtype() != candle_core::DType::F32 {
            return Err(ck(
                wpath,
                format!("tensor {name} is {:?}, not float32", t.dtype()),
            ));
        }
        let values = t.flatten_all()?.to_vec1::<f32>()?;
        if let Some((i, v)) = values
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite() || (non_negative && **v < 0.0))
        {
            return Err(ck(
                wpath,
                format!(
                    "tensor {name} holds {v} at element {i}: weights must be finite{}",
                    if non_negative {
                        " and a Fisher non-negative"
                    } else {
                        ""
                    }
                ),
            ));
        }
        Ok(t.clone())
    };
    let mut values = BTreeMap::new();
    for (n, v) in net.params() {
        values.insert(n.clone(), take(n, v.dims(), false)?);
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
                    a.fisher.insert(
                        n.clone(),
                        take(&format!("ewc.{k}.fisher.{n}"), v.dims(), true)?,
                    );
                    a.params.insert(
                        n.clone(),
                        take(&format!("ewc.{k}.anchor.{n}"), v.dims(), false)?,
                    );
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
