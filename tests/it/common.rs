//! Shared helpers for the integration tests.
#![allow(dead_code)]

use std::f64::consts::PI;
use std::path::PathBuf;

use eoshape::{Patch, PatchSet};

/// The paper's Fig. 3 pair: squares of half-width pi/10 at (2pi/5, pi/2) and (3pi/5, pi/2),
/// amplitudes +1 and -1.
pub fn fig3_pair() -> PatchSet {
    let patches = vec![
        Patch::square(2.0 * PI / 5.0, PI / 2.0, PI / 10.0),
        Patch::square(3.0 * PI / 5.0, PI / 2.0, PI / 10.0),
    ];
    // two finite amplitudes for two patches: cannot fail
    PatchSet::steps(patches, &[1.0, -1.0]).expect("the Fig. 3 pair")
}

pub fn repo_path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The largest |a_i - b_i|.
pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// A plain CSV matrix (`field.csv`, `zeta.csv`, `amplitudes.csv`), its lines as written.
pub fn read_matrix(path: &std::path::Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .expect("matrix file")
        .lines()
        .map(|l| l.split(',').map(|v| v.parse().expect("number")).collect())
        .collect()
}

/// The shipped step-channel target image.
pub fn step_channel() -> eoshape::Target {
    eoshape::Target::from_image_path(&repo_path("targets/step-channel.png"), false)
        .expect("shipped target")
}

/// Relative difference |a - b| / |b|.
pub fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// A `w` x `h` image of the bump $(1-u^2)^3(1-v^2)^3$ of half-width `half` centred at
/// `(cx, cy)` on the $\pi\times\pi$ membrane, sampled at pixel centres (row 0 at the top).
pub fn bump_image(w: usize, h: usize, cx: f64, cy: f64, half: f64) -> eoshape::Target {
    let b = |s: f64| {
        let u = s / half;
        if u.abs() < 1.0 {
            (1.0 - u * u).powi(3)
        } else {
            0.0
        }
    };
    let mut v = Vec::with_capacity(w * h);
    for r in 0..h {
        let y = PI * (h as f64 - r as f64 - 0.5) / h as f64;
        for c in 0..w {
            let x = PI * (c as f64 + 0.5) / w as f64;
            v.push(b(x - cx) * b(y - cy));
        }
    }
    eoshape::Target::from_pixels(w, h, v).expect("a bump image")
}

/// A CSV file's header line and its other lines split at commas.
pub fn read_csv(path: &std::path::Path) -> (String, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).expect("csv");
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default().to_string();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}
