//! Image conventions: luminance from any bit depth, alpha onto white, orientation.

use eoshape::{design, DesignSettings, Membrane, Modes, PatchGrid, Target};
use image::{DynamicImage, ImageBuffer, Luma, Rgb, Rgba};

fn value(img: &DynamicImage) -> f64 {
    match Target::from_image(img, false).expect("image") {
        Target::Image(img) => img.value(0),
        Target::Bump => unreachable!(),
    }
}

#[test]
#[expect(clippy::float_cmp, reason = "black and white are exactly 1 and 0")]
fn pixel_value_is_one_minus_luminance() {
    let grey16 = ImageBuffer::from_pixel(1, 1, Luma([32768u16]));
    assert!((value(&DynamicImage::ImageLuma16(grey16)) - (1.0 - 32768.0 / 65535.0)).abs() < 1e-6);
    let black = ImageBuffer::from_pixel(1, 1, Rgb([0u8, 0, 0]));
    assert_eq!(value(&DynamicImage::ImageRgb8(black)), 1.0);
    let red = ImageBuffer::from_pixel(1, 1, Rgb([255u8, 0, 0]));
    assert!((value(&DynamicImage::ImageRgb8(red)) - (1.0 - 0.2126)).abs() < 1e-6);
    // fully transparent black is white: nothing raised
    let clear = ImageBuffer::from_pixel(1, 1, Rgba([0u8, 0, 0, 0]));
    assert!(value(&DynamicImage::ImageRgba8(clear)).abs() < 1e-6);
    // half-transparent black over white is mid grey
    let half = ImageBuffer::from_pixel(1, 1, Rgba([0u8, 0, 0, 128]));
    assert!((value(&DynamicImage::ImageRgba8(half)) - 128.0 / 255.0).abs() < 1e-6);
    let inv = Target::from_image(
        &DynamicImage::ImageRgb8(ImageBuffer::from_pixel(1, 1, Rgb([0u8, 0, 0]))),
        true,
    )
    .expect("image");
    assert_eq!(inv.value_at(&Membrane::default(), 1.0, 1.0), 0.0);
}

#[test]
#[expect(clippy::float_cmp, reason = "black and white are exactly 1 and 0")]
fn image_top_left_is_small_x_and_large_y() {
    // black square in the top-left quadrant of a non-square (64 x 32) image
    let img = ImageBuffer::from_fn(64, 32, |x, y| {
        if x < 32 && y < 16 {
            Luma([0u8])
        } else {
            Luma([255u8])
        }
    });
    let t = Target::from_image(&DynamicImage::ImageLuma8(img), false).expect("image");
    let m = Membrane::default();
    let pi = std::f64::consts::PI;
    assert_eq!(t.value_at(&m, 0.25 * pi, 0.75 * pi), 1.0);
    assert_eq!(t.value_at(&m, 0.75 * pi, 0.25 * pi), 0.0);
    let s = DesignSettings::default()
        .grid(PatchGrid::square(8))
        .modes(Modes::Fixed(48));
    let d = design(&t, &s).expect("design");
    let hi = d.deformation.value_at(0.25 * pi, 0.75 * pi);
    let lo = d.deformation.value_at(0.75 * pi, 0.25 * pi);
    assert!(hi > 0.5 && lo.abs() < 0.2, "{hi} {lo}");
    // the render grid's first row is the top edge
    let g = &d.rendered;
    let n = g.nx;
    let top_left = g.values[(n / 4) * n + n / 4];
    let bottom_right = g.values[(3 * n / 4) * n + 3 * n / 4];
    assert!(top_left > 0.5 && bottom_right.abs() < 0.2);
}

#[test]
fn blank_target_is_an_error() {
    let img = ImageBuffer::from_pixel(4, 4, Luma([255u8]));
    let t = Target::from_image(&DynamicImage::ImageLuma8(img), false).expect("image");
    let e = design(&t, &DesignSettings::default()).unwrap_err();
    assert!(e.to_string().contains("blank"));
}
