//! Shared helpers for the integration tests.
#![allow(dead_code)]

use std::f64::consts::PI;
use std::path::PathBuf;

use eoshape::{Patch, PatchSet};

/// The paper's Fig. 3 pair: squares of half-width pi/10 at (2pi/5, pi/2) and (3pi/5, pi/2),
/// amplitudes +1 and -1.
pub fn fig3_pair() -> PatchSet {
    PatchSet {
        patches: vec![
            Patch::square(2.0 * PI / 5.0, PI / 2.0, PI / 10.0),
            Patch::square(3.0 * PI / 5.0, PI / 2.0, PI / 10.0),
        ],
        amplitudes: vec![1.0, -1.0],
    }
}

pub fn repo_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// Relative difference |a - b| / |b|.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}
