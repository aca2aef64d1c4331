//! The one error type of the render crate.

/// Rendering failures.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No adapter on the requested backend (with what to install).
    #[error("render backend `{backend}`: {detail}")]
    NoAdapter {
        /// The backend asked for.
        backend: String,
        /// What wgpu said and what to install.
        detail: String,
    },
    /// The device could not be created or failed.
    #[error("graphics device: {0}")]
    Device(String),
    /// A camera setting is out of range, or a request exceeds the adapter's limits.
    #[error("{field}: {reason}")]
    Invalid {
        /// The setting, dotted (`camera.input_width`).
        field: String,
        /// What is wrong, with the limit.
        reason: String,
    },
    /// A camera config file cannot be read, is not valid TOML, or holds a value out of range.
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong (the field named where one is at fault).
        reason: String,
    },
    /// Encoding or decoding an image failed.
    #[error("image: {0}")]
    Image(String),
}

/// Result alias of the render crate.
pub type Result<T, E = RenderError> = std::result::Result<T, E>;
