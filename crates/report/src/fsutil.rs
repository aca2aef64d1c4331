//! Atomic file output for reports: the imitation crate's writer, with this crate's error.

use std::path::Path;

use crate::error::{ReportError, Result};

/// Writes `bytes` to `path` through a temporary file and a rename, so a crash never leaves
/// a half-written file in place of a good one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    lanekeep_imitation::fsutil::write_atomic(path, bytes).map_err(|e| match e {
        lanekeep_imitation::ImitationError::Io { path, source } => ReportError::Io { path, source },
        other => ReportError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::other(other.to_string()),
        },
    })
}
