//! Writing files so that a crash never leaves one half-written, and reading them with a
//! size limit checked before anything is allocated.

use std::io::Write;
use std::path::Path;

use crate::error::{ImitationError, Result};

/// Largest config file read (experiment and sweep configs, TOML), bytes.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// Largest state file read (results.json, split.json, identity.json, train.json), bytes.
pub const MAX_STATE_BYTES: u64 = 256 << 20;

/// Reads a text file of at most `max_bytes`; errors name the file.
pub fn read_text(path: &Path, max_bytes: u64) -> Result<String> {
    lanekeep_track::read_capped(path, max_bytes).map_err(|source| ImitationError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `bytes` to `path` through a temporary file in the same folder, synced and
/// then renamed over `path`: readers see the old file or the new one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(|source| ImitationError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// [`write_atomic`] of `value` as pretty JSON with a final newline.
pub fn write_json_atomic<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| ImitationError::Dataset {
        path: path.to_path_buf(),
        reason: format!("cannot serialise: {e}"),
    })?;
    text.push('\n');
    write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_whole_file_and_leaves_no_temp() {
        let dir = std::env::temp_dir().join(format!("lanekeep-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.txt");
        write_atomic(&p, b"first version, longer").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty());
        // A folder that does not exist is an error naming the file.
        let err = write_atomic(&dir.join("missing/x.txt"), b"x").unwrap_err();
        assert!(err.to_string().contains("missing/x.txt"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
