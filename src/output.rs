//! Shared helpers of the subcommands: loading inputs with errors that name the file,
//! writing outputs atomically.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use lanekeep_sim::SimConfig;
use lanekeep_track::Track;
use serde::Serialize;

/// A track with the name runs are filed under: the file stem.
pub struct NamedTrack {
    /// File stem (`train1` for `tracks/train1.toml`).
    pub stem: String,
    /// The loaded track.
    pub track: Track,
}

/// Loads and validates track files.
pub fn load_tracks(paths: &[PathBuf]) -> Result<Vec<NamedTrack>> {
    let mut out: Vec<NamedTrack> = Vec::with_capacity(paths.len());
    for p in paths {
        let track = Track::load(p)?;
        let stem = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| track.name().to_string());
        if out.iter().any(|t| t.stem == stem) {
            anyhow::bail!(
                "{}: a track named `{stem}` is already in the list (file stems must differ)",
                p.display()
            );
        }
        out.push(NamedTrack { stem, track });
    }
    Ok(out)
}

/// Reads a simulator config (TOML; absent keys take defaults) or the defaults.
pub fn load_sim_config(path: Option<&Path>) -> Result<SimConfig> {
    Ok(match path {
        None => SimConfig::default(),
        Some(p) => SimConfig::load(p)?,
    })
}

/// Reads a camera config (TOML fields of `lanekeep_render::CameraConfig`; absent keys take
/// defaults) or the defaults.
pub fn load_camera_config(path: Option<&Path>) -> Result<lanekeep_render::CameraConfig> {
    Ok(match path {
        None => lanekeep_render::CameraConfig::default(),
        Some(p) => lanekeep_render::CameraConfig::load(p)?,
    })
}

/// Writes pretty JSON atomically.
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    lanekeep_report::write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// Creates an output folder (and parents).
pub fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{}: cannot create output folder", dir.display()))
}

/// Prints to stdout; a closed pipe (`lanekeep ... | head`) ends output quietly instead
/// of panicking.
pub fn print_out(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}
