//! The library's one error type.

use std::path::PathBuf;

/// Everything that can go wrong in eoshape, each with a one-line message for the user.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A setting or input value is out of its domain.
    #[error("invalid input: {0}")]
    Invalid(String),
    /// An image could not be read or decoded.
    #[error("cannot read image {path}: {reason}")]
    Image { path: PathBuf, reason: String },
    /// A JSON input is malformed.
    #[error("cannot parse {path}: {reason}")]
    Parse { path: PathBuf, reason: String },
    /// File-system failure.
    #[error("{context}: {source}")]
    Io {
        context: String,
        #[source]
        source: std::io::Error,
    },
    /// The mode count needed to meet the convergence tolerance exceeds the cap.
    #[error("modal series did not converge: {0}")]
    NotConverged(String),
    /// An iterative solver (a QP, the splitting route) stopped before its answer was
    /// certified; nothing was written.
    #[error("solver stopped short: {0}")]
    StoppedShort(String),
    /// The request needs more memory than the machine has; nothing was allocated.
    #[error("request too large for this machine: {0}")]
    TooLarge(String),
    /// A result came out infinite or NaN: the settings are beyond double precision.
    #[error("numerical range exceeded: {0}")]
    NonFinite(String),
    /// A linear-algebra routine failed.
    #[error("linear algebra failure: {0}")]
    LinearAlgebra(String),
}

/// Result alias used throughout the library.
pub type Result<T> = std::result::Result<T, Error>;

pub(crate) fn invalid(msg: impl Into<String>) -> Error {
    Error::Invalid(msg.into())
}

pub(crate) fn io_err(context: impl Into<String>, source: std::io::Error) -> Error {
    Error::Io {
        context: context.into(),
        source,
    }
}

/// Refuses a result whose named numbers are not all finite.
pub(crate) fn ensure_finite(what: &str, hint: &str, values: &[(&str, f64)]) -> Result<()> {
    let bad: Vec<String> = values
        .iter()
        .filter(|(_, v)| !v.is_finite())
        .map(|(name, v)| format!("{name} = {v}"))
        .collect();
    if bad.is_empty() {
        return Ok(());
    }
    Err(Error::NonFinite(format!(
        "{what} came out non-finite ({}); {hint}",
        bad.join(", ")
    )))
}
