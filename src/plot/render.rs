//! Colour maps of grid fields, encoded as PNG with `image`.
//!
//! A field of one sign uses viridis (perceptual, sequential); a field that changes sign
//! uses ColorBrewer's diverging red–blue map (blue below zero, white at zero, red above),
//! symmetric about zero. Both come from the `colorous` crate.

use image::{ImageFormat, Rgb, RgbImage};
use std::io::Cursor;

use crate::error::Result;
use crate::model::field::GridField;

/// The colour of `u` in `[0, 1]` on `gradient` (colorous' tabulation of the matplotlib
/// and ColorBrewer maps); a non-finite `u` takes the low end.
fn lerp(gradient: colorous::Gradient, u: f64) -> Rgb<u8> {
    let u = if u.is_finite() {
        u.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let c = gradient.eval_continuous(u);
    Rgb([c.r, c.g, c.b])
}

/// A colour scale over `[lo, hi]`: viridis, or the diverging map (symmetric about zero)
/// when the values change sign.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ColourScale {
    pub lo: f64,
    pub hi: f64,
}

impl ColourScale {
    /// The scale of a set of values.
    pub fn of(values: &[f64]) -> ColourScale {
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        ColourScale { lo, hi }
    }

    fn diverging(&self) -> bool {
        self.lo < 0.0 && self.hi > 0.0
    }

    /// The drawn range: symmetric about zero when diverging.
    pub fn range(&self) -> (f64, f64) {
        if self.diverging() {
            let s = self.lo.abs().max(self.hi.abs());
            (-s, s)
        } else {
            (self.lo, self.hi)
        }
    }

    /// The colour of a value.
    pub fn colour(&self, v: f64) -> Rgb<u8> {
        let (lo, hi) = self.range();
        if self.diverging() {
            // ColorBrewer's RdBu runs red to blue: negative values blue, positive red
            lerp(colorous::RED_BLUE, 1.0 - (v - lo) / (hi - lo))
        } else if hi > lo {
            lerp(colorous::VIRIDIS, (v - lo) / (hi - lo))
        } else {
            lerp(colorous::VIRIDIS, 0.5)
        }
    }
}

/// A colour scale tabulated at 1024 levels over its drawn range (finer than the 8-bit
/// channels it produces), for colouring many values.
pub(crate) struct ColourTable {
    lo: f64,
    step: f64,
    table: Vec<[u8; 3]>,
}

impl ColourTable {
    const LEVELS: usize = 1024;

    /// Tabulates `scale`.
    pub fn new(scale: &ColourScale) -> ColourTable {
        let (lo, hi) = scale.range();
        let span = if hi > lo { hi - lo } else { 1.0 };
        let step = span / (Self::LEVELS - 1) as f64;
        let table = (0..Self::LEVELS)
            .map(|i| scale.colour(lo + i as f64 * step).0)
            .collect();
        ColourTable { lo, step, table }
    }

    /// The colour of a value (the nearest tabulated level; non-finite values as the low end).
    #[inline]
    pub fn colour(&self, v: f64) -> [u8; 3] {
        let u = (v - self.lo) / self.step + 0.5;
        let i = if u.is_finite() && u > 0.0 {
            (u as usize).min(Self::LEVELS - 1)
        } else {
            0
        };
        self.table[i]
    }
}

/// The colour map of `field`, one pixel per node, top row = largest y.
pub fn colour_map(field: &GridField) -> RgbImage {
    let scale = ColourScale::of(&field.values);
    RgbImage::from_fn(field.nx as u32, field.ny as u32, |x, y| {
        scale.colour(field.values[y as usize * field.nx + x as usize])
    })
}

/// PNG bytes of an RGB image.
pub(crate) fn png_bytes(img: &RgbImage) -> Result<Vec<u8>> {
    let mut buf = Cursor::new(Vec::new());
    img.write_to(&mut buf, ImageFormat::Png)
        .map_err(|e| crate::error::encode_error("a PNG picture", e))?;
    Ok(buf.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn luminance(c: Rgb<u8>) -> f64 {
        0.2126 * f64::from(c.0[0]) + 0.7152 * f64::from(c.0[1]) + 0.0722 * f64::from(c.0[2])
    }

    #[test]
    fn one_sign_is_viridis_and_two_signs_diverge_about_white_at_zero() {
        // one sign: viridis from its dark violet end to its yellow end, lighter throughout
        let s = ColourScale { lo: 0.0, hi: 2.0 };
        assert_eq!(s.colour(0.0), Rgb([68, 1, 84]));
        assert_eq!(s.colour(2.0), Rgb([253, 231, 37]));
        let lum: Vec<f64> = (0..=20)
            .map(|k| luminance(s.colour(0.1 * k as f64)))
            .collect();
        assert!(lum.windows(2).all(|w| w[1] > w[0]), "{lum:?}");
        // two signs: symmetric range, blue below zero, near white at zero, red above
        let d = ColourScale { lo: -1.0, hi: 3.0 };
        assert_eq!(d.range(), (-3.0, 3.0));
        let (neg, zero, pos) = (d.colour(-3.0), d.colour(0.0), d.colour(3.0));
        assert!(neg.0[2] > neg.0[0], "{neg:?}");
        assert!(pos.0[0] > pos.0[2], "{pos:?}");
        assert!(zero.0.iter().all(|&c| c >= 230), "{zero:?}");
        // equal magnitudes are equally light on either side
        for v in [0.5, 1.5, 2.5] {
            let (a, b) = (luminance(d.colour(-v)), luminance(d.colour(v)));
            assert!((a - b).abs() < 40.0, "{v}: {a} against {b}");
        }
        // a constant field and non-finite values still get a colour
        let c = ColourScale { lo: 1.0, hi: 1.0 };
        assert_eq!(c.colour(1.0), c.colour(1.0));
        let _ = s.colour(f64::NAN);
    }
}
