//! The one error type of the sim crate.

/// Invalid simulator configuration.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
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
