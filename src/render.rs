//! Colour maps of grid fields, encoded as PNG with `image`.
//!
//! A field of one sign uses viridis (perceptual, sequential); a field that changes sign
//! uses a diverging blue–white–red map symmetric about zero.

use image::{ImageFormat, Rgb, RgbImage};
use std::io::Cursor;

use crate::error::{Error, Result};
use crate::field::GridField;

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

/// The colour map of `field`, one pixel per node, top row = largest y.
pub fn colour_map(field: &GridField) -> RgbImage {
    let (lo, hi) = (field.min(), field.max());
    let diverging = lo < 0.0 && hi > 0.0;
    let scale = lo.abs().max(hi.abs());
    RgbImage::from_fn(field.nx as u32, field.ny as u32, |x, y| {
        let v = field.values[y as usize * field.nx + x as usize];
        if diverging {
            lerp(&DIVERGING, 0.5 + 0.5 * v / scale)
        } else if hi > lo {
            lerp(&VIRIDIS, (v - lo) / (hi - lo))
        } else {
            lerp(&VIRIDIS, 0.5)
        }
    })
}

/// PNG bytes of an RGB image.
pub(crate) fn png_bytes(img: &RgbImage) -> Result<Vec<u8>> {
    let mut buf = Cursor::new(Vec::new());
    img.write_to(&mut buf, ImageFormat::Png)
        .map_err(|e| Error::Invalid(format!("PNG encoding failed: {e}")))?;
    Ok(buf.into_inner())
}
