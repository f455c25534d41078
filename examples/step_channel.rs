//! Draws `targets/step-channel.png`: a step microchannel like the paper's Fig. 6a.
//!
//! Black confining walls (target value 1) on white; the channel runs along x and its width
//! steps down at mid-length. The image is 280 x 280 pixels, 10 pixels per patch at D = 28,
//! so the walls (20 px) are two patches thick.
//!
//! Run: `cargo run --release --example step_channel [-- OUT.png]`.

use image::{GrayImage, Luma};

/// A filled rectangle in pixel coordinates: columns [x0, x1), rows [y0, y1), rows from the top.
struct Rect {
    x0: u32,
    x1: u32,
    y0: u32,
    y1: u32,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "targets/step-channel.png".to_string());
    let size = 280;
    let wall = 20;
    let (start, mid, end) = (20, 140, 260);
    // Wide section (left): channel rows 90..190; narrow section (right): rows 115..165.
    let walls = [
        // upper and lower walls of the wide section
        Rect {
            x0: start,
            x1: mid + wall / 2,
            y0: 90 - wall,
            y1: 90,
        },
        Rect {
            x0: start,
            x1: mid + wall / 2,
            y0: 190,
            y1: 190 + wall,
        },
        // upper and lower walls of the narrow section
        Rect {
            x0: mid - wall / 2,
            x1: end,
            y0: 115 - wall,
            y1: 115,
        },
        Rect {
            x0: mid - wall / 2,
            x1: end,
            y0: 165,
            y1: 165 + wall,
        },
        // the step: vertical wall segments joining the two sections
        Rect {
            x0: mid - wall / 2,
            x1: mid + wall / 2,
            y0: 90 - wall,
            y1: 115,
        },
        Rect {
            x0: mid - wall / 2,
            x1: mid + wall / 2,
            y0: 165,
            y1: 190 + wall,
        },
    ];
    let img = GrayImage::from_fn(size, size, |x, y| {
        let black = walls
            .iter()
            .any(|r| (r.x0..r.x1).contains(&x) && (r.y0..r.y1).contains(&y));
        Luma([if black { 0 } else { 255 }])
    });
    img.save(&out)?;
    println!("wrote {out}");
    Ok(())
}
