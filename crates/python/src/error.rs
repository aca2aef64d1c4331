//! The one error type of the Python bindings: every failure of the crates below, sorted
//! into the Python exception a user catches, with the crates' message (file and field
//! named) kept word for word.

use pyo3::PyErr;
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};

use lanekeep_imitation::ImitationError;
use lanekeep_render::RenderError;
use lanekeep_report::ReportError;
use lanekeep_sim::SimError;
use lanekeep_track::TrackError;

/// What can go wrong in a binding call.
#[derive(Debug, thiserror::Error)]
pub enum BindingError {
    /// An input (a track, config, dataset, results file or argument) is missing.
    #[error("{0}")]
    NotFound(String),
    /// An input is malformed or out of range: Python's `ValueError`.
    #[error("{0}")]
    Input(String),
    /// Rendering or the graphics device failed, or a call came out of order (a step
    /// before `reset`): Python's `RuntimeError`.
    #[error("{0}")]
    Runtime(String),
}

/// Result alias of the bindings.
pub type Result<T, E = BindingError> = std::result::Result<T, E>;

impl From<BindingError> for PyErr {
    fn from(e: BindingError) -> Self {
        match e {
            BindingError::NotFound(m) => PyFileNotFoundError::new_err(m),
            BindingError::Input(m) => PyValueError::new_err(m),
            BindingError::Runtime(m) => PyRuntimeError::new_err(m),
        }
    }
}

fn io_kind(e: &std::io::Error, message: String) -> BindingError {
    if e.kind() == std::io::ErrorKind::NotFound {
        BindingError::NotFound(message)
    } else {
        BindingError::Input(message)
    }
}

impl From<TrackError> for BindingError {
    fn from(e: TrackError) -> Self {
        match &e {
            TrackError::Io { source, .. } => io_kind(source, e.to_string()),
            _ => BindingError::Input(e.to_string()),
        }
    }
}

impl From<SimError> for BindingError {
    fn from(e: SimError) -> Self {
        BindingError::Input(e.to_string())
    }
}

impl From<RenderError> for BindingError {
    fn from(e: RenderError) -> Self {
        match e {
            RenderError::Invalid { .. } | RenderError::File { .. } => {
                BindingError::Input(e.to_string())
            }
            RenderError::NoAdapter { .. } | RenderError::Device(_) | RenderError::Image(_) => {
                BindingError::Runtime(e.to_string())
            }
        }
    }
}

impl From<ImitationError> for BindingError {
    fn from(e: ImitationError) -> Self {
        match e {
            ImitationError::Io { ref source, .. } => io_kind(source, e.to_string()),
            ImitationError::Render(r) => r.into(),
            ImitationError::Track(t) => t.into(),
            ImitationError::Failed { .. } => BindingError::Runtime(e.to_string()),
            _ => BindingError::Input(e.to_string()),
        }
    }
}

impl From<ReportError> for BindingError {
    fn from(e: ReportError) -> Self {
        match e {
            ReportError::Io { ref source, .. } => io_kind(source, e.to_string()),
            ReportError::Experiment(x) => x.into(),
            _ => BindingError::Input(e.to_string()),
        }
    }
}
