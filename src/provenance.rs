//! Where a result came from: the eoshape version, the command line and every input file
//! with its SHA-256, written at the head of each `report.json`.

use serde::Serialize;
use sha2::{Digest, Sha256};
use std::fmt::Write as _;
use std::io::Read;
use std::path::Path;

use crate::error::{io_err, Result};

/// One input file of a run.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct InputFile {
    /// What the file is to the run (`target`, `weight`, `scene`, `patches`, ...).
    pub role: String,
    /// The path as given.
    pub path: String,
    /// Hex SHA-256 of the file's bytes.
    pub sha256: String,
}

impl InputFile {
    /// Hashes the file at `path` (streamed, never held whole).
    pub fn new(role: &str, path: &Path) -> Result<InputFile> {
        let sha256 =
            file_sha256(path).map_err(|e| io_err(format!("cannot read {}", path.display()), e))?;
        Ok(InputFile {
            role: role.to_string(),
            path: path.display().to_string(),
            sha256,
        })
    }
}

/// Hex SHA-256 of the file at `path`, streamed (never held whole).
pub(crate) fn file_sha256(path: &Path) -> std::io::Result<String> {
    let mut file = std::fs::File::open(path)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            return Ok(hex(&hasher.finalize()));
        }
        hasher.update(&buf[..n]);
    }
}

/// Lower-case hex of a digest.
pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .fold(String::with_capacity(2 * bytes.len()), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// The provenance keys of a report.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Provenance {
    /// The eoshape version that wrote the file.
    pub eoshape_version: &'static str,
    /// The command line (empty when the library was called directly).
    pub command: Vec<String>,
    /// The input files, each with its SHA-256.
    pub inputs: Vec<InputFile>,
}

impl Default for Provenance {
    fn default() -> Self {
        Provenance {
            eoshape_version: env!("CARGO_PKG_VERSION"),
            command: Vec::new(),
            inputs: Vec::new(),
        }
    }
}

impl Provenance {
    /// The provenance of a run of `command` reading `inputs` (role, path); an input that is
    /// not a file (`bump`) is skipped.
    pub fn new(command: Vec<String>, inputs: &[(&str, &Path)]) -> Result<Provenance> {
        let inputs = inputs
            .iter()
            .filter(|(_, p)| p.is_file())
            .map(|(role, p)| InputFile::new(role, p))
            .collect::<Result<_>>()?;
        Ok(Provenance {
            command,
            inputs,
            ..Provenance::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sha256_of_known_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("abc");
        std::fs::write(&p, b"abc").unwrap();
        // FIPS 180-2, appendix B.1
        assert_eq!(
            InputFile::new("t", &p).unwrap().sha256,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
        std::fs::write(&p, b"").unwrap();
        assert_eq!(
            InputFile::new("t", &p).unwrap().sha256,
            "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"
        );
    }
}
