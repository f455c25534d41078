//! Colour maps of grid fields, encoded as PNG with `image`.
//!
//! A field of one sign uses viridis (perceptual, sequential); a field that changes sign
//! uses a diverging blue–white–red map symmetric about zero.

use image::{ImageFormat, Rgb, RgbImage};
use std::io::Cursor;

use crate::error::{Error, Result};
use crate::model::field::GridField;

const VIRIDIS: [[u8; 3]; 9] = [
    [68, 1, 84],
    [71, 44, 122],
    [59, 81, 139],
    [44, 113, 142],
    [33, 144, 141],
    [39, 173, 129],
    [92, 200, 99],
    [170, 220, 50],
    [253, 231, 37],
];

const DIVERGING: [[u8; 3]; 11] = [
    [5, 48, 97],
    [33, 102, 172],
    [67, 147, 195],
    [146, 197, 222],
    [209, 229, 240],
    [247, 247, 247],
    [253, 219, 199],
    [244, 165, 130],
    [214, 96, 77],
    [178, 24, 43],
    [103, 0, 31],
];

fn lerp(table: &[[u8; 3]], u: f64) -> Rgb<u8> {
    let u = if u.is_finite() {
        u.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let pos = u * (table.len() - 1) as f64;
    let i = (pos.floor() as usize).min(table.len() - 2);
    let f = pos - i as f64;
    let c = |k: usize| (table[i][k] as f64 * (1.0 - f) + table[i + 1][k] as f64 * f).round() as u8;
    Rgb([c(0), c(1), c(2)])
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
            lerp(&DIVERGING, (v - lo) / (hi - lo))
        } else if hi > lo {
            lerp(&VIRIDIS, (v - lo) / (hi - lo))
        } else {
            lerp(&VIRIDIS, 0.5)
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
        .map_err(|e| Error::Invalid(format!("PNG encoding failed: {e}")))?;
    Ok(buf.into_inner())
}
