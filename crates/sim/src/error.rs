//! The one error type of the sim crate.

/// Invalid simulator configuration.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A config file cannot be read, is not valid TOML, or holds a value out of range.
    #[error("{path}: {reason}")]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong (the field named where one is at fault).
        reason: String,
    },
    /// A configuration value is out of range.
    #[error("sim config: {field}: {reason}")]
    Config {
        /// The dotted key, e.g. `vehicle.wheelbase_m`.
        field: String,
        /// What is wrong.
        reason: String,
    },
}

/// Result alias of the sim crate.
pub type Result<T, E = SimError> = std::result::Result<T, E>;
