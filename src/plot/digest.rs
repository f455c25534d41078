//! The data a picture is drawn from, as a digest: what `scripts/figures --check` compares
//! between the committed figures and a fresh run, since two PNGs of the same numbers may
//! differ in bytes.
//!
//! While a recording runs ([`FigureData::start`]), every chart, map, cross-section and
//! animation drawn adds one digest of the numbers it draws. Each number is quantised to
//! $10^{-6}$ of the largest magnitude among its own drawing's numbers, so that rounding-level
//! differences (a parallel sum's last bit, $10^{-17}$ where the value is zero) do not change
//! it, while any change a reader could see does (a log axis' numbers are recorded as their
//! logarithms, and the texts drawn, titles, labels and legend names, are recorded too). The
//! digests of a recording are combined in sorted order: pictures drawn in parallel give the
//! same result in any order.

use sha2::{Digest, Sha256};
use std::sync::Mutex;

/// The digests of the drawings since the recording started; `None` when none runs.
static RECORDING: Mutex<Option<Vec<[u8; 32]>>> = Mutex::new(None);

/// Adds a digest to the recording, if one runs (`make` is called only then).
fn push(make: impl FnOnce() -> [u8; 32]) {
    let Ok(mut guard) = RECORDING.lock() else {
        return;
    };
    if let Some(digests) = guard.as_mut() {
        digests.push(make());
    }
}

/// Adds the digest of one drawing's numbers to the recording, if one runs.
pub(crate) fn record(values: &mut dyn Iterator<Item = f64>) {
    push(|| digest_of(&values.collect::<Vec<f64>>()));
}

/// Adds the digest of a drawing's text (titles, labels, legend names) to the recording.
pub(crate) fn record_text(texts: &[&str]) {
    push(|| {
        let mut h = Sha256::new();
        for t in texts {
            h.update((t.len() as u64).to_le_bytes());
            h.update(t.as_bytes());
        }
        h.finalize().into()
    });
}

/// The digest of one drawing's numbers, quantised as the module docs say.
fn digest_of(values: &[f64]) -> [u8; 32] {
    let scale = values
        .iter()
        .filter(|v| v.is_finite())
        .fold(0.0_f64, |m, v| m.max(v.abs()));
    let mut h = Sha256::new();
    h.update((values.len() as u64).to_le_bytes());
    for v in values {
        let q: i64 = if v.is_nan() {
            i64::MIN
        } else if v.is_infinite() {
            if *v > 0.0 {
                i64::MAX
            } else {
                i64::MIN + 1
            }
        } else if scale > 0.0 {
            (v / scale * 1e6).round() as i64
        } else {
            0
        };
        h.update(q.to_le_bytes());
    }
    // the scale itself, to 6 significant digits
    h.update(format!("{scale:.5e}").as_bytes());
    h.finalize().into()
}

/// One digest of a recording's drawings, in sorted order; `None` for none.
fn combine(mut digests: Vec<[u8; 32]>) -> Option<String> {
    if digests.is_empty() {
        return None;
    }
    digests.sort_unstable();
    let mut h = Sha256::new();
    for d in &digests {
        h.update(d);
    }
    Some(crate::provenance::hex(&h.finalize()))
}

/// A recording of the figure data drawn in this process (on any thread).
#[derive(Debug)]
pub struct FigureData;

impl FigureData {
    /// Starts a recording, dropping any drawings recorded so far.
    pub fn start() {
        if let Ok(mut g) = RECORDING.lock() {
            *g = Some(Vec::new());
        }
    }

    /// The digest (64 hex digits) of everything drawn since [`FigureData::start`] or the
    /// last `take`, and a new recording started; `None` when no recording ran or nothing
    /// was drawn.
    pub fn take() -> Option<String> {
        let mut g = RECORDING.lock().ok()?;
        combine(g.replace(Vec::new())?)
    }

    /// Ends the recording.
    pub fn stop() {
        if let Ok(mut g) = RECORDING.lock() {
            *g = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_digest_ignores_rounding_and_order_but_not_a_visible_change() {
        let base: Vec<f64> = (0..100).map(|i| (f64::from(i) * 0.1).sin()).collect();
        let a = digest_of(&base);
        // last-bit and zero-level noise
        let noisy: Vec<f64> = base
            .iter()
            .map(|v| if *v == 0.0 { 1e-17 } else { v * (1.0 + 1e-15) })
            .collect();
        assert_eq!(digest_of(&noisy), a);
        // a change of 1e-4 in one value
        let mut moved = base.clone();
        moved[40] += 1e-4;
        assert_ne!(digest_of(&moved), a);
        // a reordering of the drawings combines to the same recording (the global
        // recording is not used here: other tests draw in parallel)
        let one = combine(vec![digest_of(&base), digest_of(&moved)]);
        let two = combine(vec![digest_of(&moved), digest_of(&base)]);
        assert!(one.is_some());
        assert_eq!(one, two);
        assert_ne!(one, combine(vec![digest_of(&base), digest_of(&base)]));
        assert_eq!(combine(vec![]), None);
    }
}
