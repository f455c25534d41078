//! The library's one error type.

use std::fmt::Write as _;
use std::path::PathBuf;

/// Everything that can go wrong in eoshape, each with a one-line message for the user.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A setting or input value is out of its domain.
    #[error("invalid input: {0}")]
    Invalid(String),
    /// An image could not be read or decoded.
    #[error("cannot read image {path}: {source}")]
    Image {
        /// The file.
        path: PathBuf,
        /// What the image crate or the file system said.
        #[source]
        source: Cause,
    },
    /// An input file (JSON, TOML, CSV, NPY) is malformed.
    #[error("cannot parse {path}: {source}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said, or what eoshape found wrong.
        #[source]
        source: Cause,
    },
    /// An output (a PNG, a GIF, an NPY array, a JSON report) could not be encoded.
    #[error("cannot encode {what}: {source}")]
    Encode {
        /// What was being encoded.
        what: String,
        /// What the encoder said.
        #[source]
        source: Cause,
    },
    /// A chart could not be drawn.
    #[error("cannot draw {what}: {reason}")]
    Render {
        /// The chart.
        what: String,
        /// What plotters said.
        reason: String,
    },
    /// File-system failure.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: String,
        #[source]
        /// What the system said.
        source: std::io::Error,
    },
    /// The mode count needed to meet the convergence tolerance exceeds the cap.
    #[error("modal series did not converge: {0}")]
    NotConverged(String),
    /// An iterative solver (a QP, the splitting route) stopped before its answer was
    /// certified; nothing was written.
    #[error("solver stopped short: {0}")]
    StoppedShort(String),
    /// A folder eoshape would replace or read holds what it cannot prove it wrote, or
    /// holds the run's own input; nothing was changed.
    #[error("{0}")]
    NotOwned(String),
    /// The request needs more memory than the machine has; nothing was allocated.
    #[error("request too large for this machine: {0}")]
    TooLarge(String),
    /// A result came out infinite or NaN: the settings are beyond double precision.
    #[error("numerical range exceeded: {0}")]
    NonFinite(String),
    /// A broken internal invariant: a bug of eoshape, not of the input.
    #[error("internal error (please report): {0}")]
    Internal(String),
    /// A linear-algebra routine failed.
    #[error("linear algebra failure: {0}")]
    LinearAlgebra(String),
}

/// The underlying error of a variant that wraps another library's (or a message).
pub type Cause = Box<dyn std::error::Error + Send + Sync>;

/// A malformed input file.
pub(crate) fn parse_error(path: &std::path::Path, cause: impl Into<Cause>) -> Error {
    Error::Parse {
        path: path.to_path_buf(),
        source: cause.into(),
    }
}

/// An output that could not be encoded.
pub(crate) fn encode_error(what: impl Into<String>, cause: impl Into<Cause>) -> Error {
    Error::Encode {
        what: what.into(),
        source: cause.into(),
    }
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

/// `s` with every decimal number of more than 21 digits (only magnitudes beyond
/// $10^{21}$ or far below 1 print so long) rewritten in the shortest
/// scientific form that reads back as the same double (`1e300` for the 301 digits Rust's
/// `{}` prints for it, `5e-324` for its 324 decimals): messages stay one readable line
/// whatever magnitudes a user gave. Digit runs inside words (hashes, names) are left alone.
pub fn tidy_numbers(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = String::with_capacity(s.len());
    let mut i = 0;
    while i < b.len() {
        let word_before = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if b[i].is_ascii_digit() && !word_before {
            let start = i;
            while i < b.len() && b[i].is_ascii_digit() {
                i += 1;
            }
            if i + 1 < b.len() && b[i] == b'.' && b[i + 1].is_ascii_digit() {
                i += 1;
                while i < b.len() && b[i].is_ascii_digit() {
                    i += 1;
                }
            }
            let token = &s[start..i];
            let word_after = i < b.len() && (b[i].is_ascii_alphabetic() || b[i] == b'_');
            let digits = token.bytes().filter(u8::is_ascii_digit).count();
            match token.parse::<f64>() {
                Ok(v) if digits > 21 && !word_after && v.is_finite() => {
                    let _ = write!(out, "{v:e}");
                }
                _ => out.push_str(token),
            }
        } else {
            let ch = s[i..].chars().next().unwrap_or(' ');
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[expect(
        clippy::float_cmp,
        reason = "the tidied number must parse back to the very same double"
    )]
    fn long_numbers_are_shortened_and_the_rest_kept() {
        let big = format!("amplitude_min ({}) exceeds ({})", 2e300, -1.5e200);
        assert_eq!(
            tidy_numbers(&big),
            "amplitude_min (2e300) exceeds (-1.5e200)"
        );
        let tiny = format!("height = {} m", 5e-324);
        assert_eq!(tidy_numbers(&tiny), "height = 5e-324 m");
        // every shortened number reads back as the same double
        for v in [1.7976931348623157e308, 1e-300, 1.2345678901234567e-7, 4e21] {
            let t = tidy_numbers(&format!("{v}"));
            assert_eq!(t.parse::<f64>().unwrap(), v, "{t}");
        }
        // short numbers, hashes and names stay
        let keep = "D = 128, 0.30000000000000004 x, sha256 ab1234567890123456789c, file_12345678901234567890.npy, 1.5e-3";
        let t = tidy_numbers(keep);
        assert!(t.contains("D = 128") && t.contains("ab1234567890123456789c"));
        assert!(t.contains("file_12345678901234567890.npy") && t.contains("1.5e-3"));
        assert!(t.contains("0.30000000000000004"), "{t}");
        assert_eq!(
            tidy_numbers(&format!("{}", 123456789012345680.0)),
            "123456789012345680"
        );
        assert_eq!(tidy_numbers("é 1 ü"), "é 1 ü");
    }
}
