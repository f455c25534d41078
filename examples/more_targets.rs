//! Draws two more shipped targets for the regression suite:
//! - `targets/smooth-dimples.png`: a smooth 16-bit grey field, three Gaussian dimples of
//!   different widths and heights (no jumps anywhere);
//! - `targets/thin-lines.png`: thin features, black lines one and two pixels wide on white
//!   (far below the patch size at any practical D).
//!
//! Run: `cargo run --release --example more_targets`.

use image::{GrayImage, ImageBuffer, Luma};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let n = 256u32;
    // value = 1 - luminance, so luminance = 1 - height
    let dimples = [
        (0.30, 0.35, 0.08, 1.0),
        (0.68, 0.62, 0.12, 0.7),
        (0.55, 0.22, 0.05, 0.5),
    ];
    let smooth: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_fn(n, n, |x, y| {
        let (u, v) = (
            (x as f64 + 0.5) / n as f64,
            1.0 - (y as f64 + 0.5) / n as f64,
        );
        let h: f64 = dimples
            .iter()
            .map(|(cx, cy, w, a)| {
                a * (-((u - cx).powi(2) + (v - cy).powi(2)) / (2.0 * w * w)).exp()
            })
            .sum::<f64>()
            .min(1.0);
        Luma([((1.0 - h) * 65535.0).round() as u16])
    });
    smooth.save("targets/smooth-dimples.png")?;
    let lines = GrayImage::from_fn(n, n, |x, y| {
        let horizontal = (y == 64 || y == 128 || y == 129) && (32..224).contains(&x);
        let vertical = (x == 96 || x == 160 || x == 161) && (32..224).contains(&y);
        let diagonal = x == y && (40..216).contains(&x);
        Luma([if horizontal || vertical || diagonal {
            0
        } else {
            255
        }])
    });
    lines.save("targets/thin-lines.png")?;
    println!("wrote targets/smooth-dimples.png and targets/thin-lines.png");
    Ok(())
}
