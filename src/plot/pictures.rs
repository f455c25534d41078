//! Pictures of a design: colour maps with a colour bar, axes in membrane coordinates and a
//! title; cross-sections of target and achieved deformation; the amplitudes as a map.
//! Drawn with plotters (embedded font) into a buffer, encoded with `image`.

use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::model::field::{nodes, GridField};
use crate::plot::chart::{chart_err, register_font};
use crate::plot::render::{png_bytes, ColourScale, ColourTable};

/// A value axis plotters can tick. Its tick search does not return on non-finite ends, on
/// magnitudes near the ends of the floating-point range or on spans at rounding level, so
/// the range is divided by $10^e$ to an $O(1)$ magnitude (`e` is 0 for magnitudes in
/// $[10^{-3}, 10^5)$), non-finite ends become $[0, 1]$, and a span below $10^{-6}$ of the
/// magnitude is widened to that. Returns the scaled range and $10^e$ (plot `v / scale`).
pub(crate) fn tickable(lo: f64, hi: f64) -> (f64, f64, f64, i32) {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() && lo <= hi {
        (lo, hi)
    } else {
        (0.0, 1.0)
    };
    let mag = lo.abs().max(hi.abs());
    let e = if mag > 0.0 {
        mag.log10().floor() as i32
    } else {
        0
    };
    let e = if (-3..5).contains(&e) { 0 } else { e };
    // 10^e in two halves: powi(-322) alone is 1/10^322 = 0
    let scale = 10f64.powi(e / 2) * 10f64.powi(e - e / 2);
    let (scale, e) = if scale > 0.0 && scale.is_finite() {
        (scale, e)
    } else {
        (1.0, 0)
    };
    let (mut a, mut b) = (lo / scale, hi / scale);
    let min_span = 1e-6 * a.abs().max(b.abs()).max(1.0);
    if (b - a).is_nan() || b - a < min_span {
        let mid = 0.5 * (a + b);
        a = mid - 0.5 * min_span;
        b = mid + 0.5 * min_span;
    }
    (a, b, scale, e)
}

/// A colour-bar label on a [`tickable`] axis (magnitudes in $[10^{-3}, 10^5)$ or 0):
/// three decimals with the trailing zeros dropped.
fn bar_label(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" || s.is_empty() {
        "0".into()
    } else {
        s.to_string()
    }
}

/// " [x1e{e}]" for a scaled axis, nothing otherwise.
fn scale_note(e: i32) -> String {
    if e == 0 {
        String::new()
    } else {
        format!(" [x1e{e}]")
    }
}

fn rgb(c: image::Rgb<u8>) -> RGBColor {
    RGBColor(c.0[0], c.0[1], c.0[2])
}

/// A map of `values` (row-major, top row first, `nx` x `ny` cells) over `[0, lx] x [0, ly]`,
/// with a colour bar.
pub(crate) fn map_png(
    values: &[f64],
    nx: usize,
    ny: usize,
    extent: (f64, f64),
    title: &str,
    unit: &str,
) -> Result<Vec<u8>> {
    map_png_in(values, nx, ny, extent, title, unit, ColourScale::of(values))
}

/// As [`map_png`] on a given colour range (one scale for the frames of an animation).
pub(crate) fn map_png_in(
    values: &[f64],
    nx: usize,
    ny: usize,
    extent: (f64, f64),
    title: &str,
    unit: &str,
    scale: ColourScale,
) -> Result<Vec<u8>> {
    register_font();
    let (w, h) = (760u32, 640u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let area;
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(chart_err)?;
        let (main, bar) = root.split_horizontally(w - 130);
        let (lx, ly) = extent;
        let mut chart = ChartBuilder::on(&main)
            .caption(title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..lx, 0.0..ly)
            .map_err(chart_err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("x")
            .y_desc("y")
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(chart_err)?;
        // the cells are painted straight into the plotting area's pixels below (one
        // look-up per pixel, whatever the number of cells)
        area = chart.plotting_area().get_pixel_range();
        let (lo, hi) = scale.range();
        let (lo, hi, f, e) = tickable(lo, hi);
        let caption = format!("{unit}{}", scale_note(e));
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(40)
            .margin_bottom(50)
            .margin_right(10)
            .y_label_area_size(70)
            .caption(&caption, ("sans-serif", 14))
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(chart_err)?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .label_style(("sans-serif", 12))
            .y_label_formatter(&|v| bar_label(*v))
            .draw()
            .map_err(chart_err)?;
        let steps = 200;
        cb.draw_series((0..steps).map(|i| {
            let a = lo + (hi - lo) * i as f64 / steps as f64;
            let b = lo + (hi - lo) * (i + 1) as f64 / steps as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                rgb(scale.colour(0.5 * (a + b) * f)).filled(),
            )
        }))
        .map_err(chart_err)?;
        root.present().map_err(chart_err)?;
    }
    {
        let (xr, yr) = area;
        let (x0, x1) = (
            xr.start.max(0) as usize,
            (xr.end.max(0) as usize).min(w as usize),
        );
        let (y0, y1) = (
            yr.start.max(0) as usize,
            (yr.end.max(0) as usize).min(h as usize),
        );
        let (pw, ph) = ((x1 - x0).max(1), (y1 - y0).max(1));
        let table = ColourTable::new(&scale);
        // cell of each pixel column / row (rows of `values` run from the top)
        let cols: Vec<usize> = (0..pw)
            .map(|i| ((2 * i + 1) * nx / (2 * pw)).min(nx - 1))
            .collect();
        for (py, y) in (y0..y1).enumerate() {
            let r = ((2 * py + 1) * ny / (2 * ph)).min(ny - 1);
            let line = &values[r * nx..(r + 1) * nx];
            let row = &mut buf[(y * w as usize + x0) * 3..(y * w as usize + x1) * 3];
            for (px, c) in row.chunks_exact_mut(3).zip(&cols) {
                px.copy_from_slice(&table.colour(line[*c]));
            }
        }
    }
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| Error::Invalid("picture buffer has the wrong size".into()))?;
    png_bytes(&img)
}

/// PNG pictures side by side (decoded and laid out left to right on white).
#[cfg(feature = "io")]
pub(crate) fn side_by_side(pngs: &[Vec<u8>]) -> Result<Vec<u8>> {
    let imgs = pngs
        .iter()
        .map(|p| {
            image::load_from_memory(p)
                .map(|i| i.to_rgb8())
                .map_err(|e| crate::error::encode_error("a side-by-side picture", e))
        })
        .collect::<Result<Vec<_>>>()?;
    let w: u32 = imgs.iter().map(image::ImageBuffer::width).sum();
    let h = imgs
        .iter()
        .map(image::ImageBuffer::height)
        .max()
        .unwrap_or(1);
    let mut out = image::RgbImage::from_pixel(w.max(1), h, image::Rgb([255, 255, 255]));
    let mut x0 = 0;
    for i in &imgs {
        image::imageops::replace(&mut out, i, i64::from(x0), 0);
        x0 += i.width();
    }
    png_bytes(&out)
}

/// An animated GIF of grid fields on one colour scale, each frame the fields of one time
/// laid out left to right (one pixel per node, at most 400 per side), `delay_ms` apart.
#[cfg(feature = "io")]
pub(crate) fn animation_gif(
    frames: &[Vec<&GridField>],
    scale: ColourScale,
    delay_ms: u32,
) -> Result<Vec<u8>> {
    use image::codecs::gif::{GifEncoder, Repeat};
    let table = crate::plot::render::ColourTable::new(&scale);
    let mut bytes = vec![];
    {
        let mut enc = GifEncoder::new_with_speed(&mut bytes, 30);
        enc.set_repeat(Repeat::Infinite)
            .map_err(|e| crate::error::encode_error("a GIF animation", e))?;
        for fields in frames {
            let side = |f: &GridField| (f.nx.min(400), f.ny.min(400));
            let gap = 8usize;
            let w: usize = fields.iter().map(|f| side(f).0).sum::<usize>()
                + gap * fields.len().saturating_sub(1);
            let h = fields.iter().map(|f| side(f).1).max().unwrap_or(1);
            let mut img = image::RgbaImage::from_pixel(
                w.max(1) as u32,
                h.max(1) as u32,
                image::Rgba([255, 255, 255, 255]),
            );
            let mut x0 = 0;
            for f in fields {
                let (pw, ph) = side(f);
                for py in 0..ph {
                    let r = (py * f.ny / ph).min(f.ny - 1);
                    for px in 0..pw {
                        let c = (px * f.nx / pw).min(f.nx - 1);
                        let [a, b, cc] = table.colour(f.values[r * f.nx + c]);
                        img.put_pixel((x0 + px) as u32, py as u32, image::Rgba([a, b, cc, 255]));
                    }
                }
                x0 += pw + gap;
            }
            let frame =
                image::Frame::from_parts(img, 0, 0, image::Delay::from_numer_denom_ms(delay_ms, 1));
            enc.encode_frame(frame)
                .map_err(|e| crate::error::encode_error("a GIF animation", e))?;
        }
    }
    Ok(bytes)
}

/// A map of a grid field (nodes on the edges) over the membrane, with a colour bar.
pub fn field_png(
    field: &GridField,
    extent: (f64, f64),
    title: &str,
    unit: &str,
) -> Result<Vec<u8>> {
    map_png(&field.values, field.nx, field.ny, extent, title, unit)
}

/// Target and achieved deformation along x through the target's peak and along y.
pub fn cross_sections_png(
    achieved: &GridField,
    target: &dyn Fn(f64, f64) -> f64,
    extent: (f64, f64),
) -> Result<Vec<u8>> {
    register_font();
    let (n, m) = (achieved.nx, achieved.ny);
    let xs = nodes(n, extent.0);
    let ys = nodes(m, extent.1);
    // the target's peak on the render nodes (every `step`-th, at most 1025 per side: the
    // picture is 1200 pixels wide); on a plateau, where the achieved deformation is highest
    // (away from the plateau's edges)
    let step = n.max(m).div_ceil(1024).max(1);
    let sx: Vec<usize> = (0..n).step_by(step).collect();
    let sy: Vec<usize> = (0..m).step_by(step).collect();
    let (xr, yr) = (&xs, &ys);
    let peak = sy
        .iter()
        .flat_map(|&iy| sx.iter().map(move |&ix| target(xr[ix], yr[iy])))
        .fold(f64::NEG_INFINITY, f64::max);
    let (mut px, mut py, mut best) = (0, 0, f64::NEG_INFINITY);
    for &iy in &sy {
        for &ix in &sx {
            if target(xs[ix], ys[iy]) >= peak - 1e-12 && achieved.at(ix, iy) > best {
                (px, py, best) = (ix, iy, achieved.at(ix, iy));
            }
        }
    }
    let (w, h) = (1200u32, 500u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(chart_err)?;
        let halves = root.split_evenly((1, 2));
        let cuts = [
            (
                format!("along x at y = {:.3}", ys[py]),
                "x",
                xs.iter()
                    .enumerate()
                    .map(|(i, &x)| (x, target(x, ys[py]), achieved.at(i, py)))
                    .collect::<Vec<_>>(),
            ),
            (
                format!("along y at x = {:.3}", xs[px]),
                "y",
                ys.iter()
                    .enumerate()
                    .map(|(j, &y)| (y, target(xs[px], y), achieved.at(px, j)))
                    .collect::<Vec<_>>(),
            ),
        ];
        for (area, (title, axis, pts)) in halves.iter().zip(cuts) {
            let lo = pts
                .iter()
                .map(|p| p.1.min(p.2))
                .fold(f64::INFINITY, f64::min);
            let hi = pts
                .iter()
                .map(|p| p.1.max(p.2))
                .fold(f64::NEG_INFINITY, f64::max);
            let (lo, hi, f, e) = tickable(lo, hi);
            let pad = 0.05 * (hi - lo);
            let x1 = pts.last().map_or(1.0, |p| p.0);
            // non-finite samples are left out of the lines
            let pts: Vec<(f64, f64, f64)> = pts.iter().map(|p| (p.0, p.1 / f, p.2 / f)).collect();
            let y_desc = format!("d{}", scale_note(e));
            let mut chart = ChartBuilder::on(area)
                .caption(&title, ("sans-serif", 18))
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(60)
                .build_cartesian_2d(0.0..x1, (lo - pad)..(hi + pad))
                .map_err(chart_err)?;
            chart
                .configure_mesh()
                .x_desc(axis)
                .y_desc(&y_desc)
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(chart_err)?;
            chart
                .draw_series(LineSeries::new(
                    pts.iter().filter(|p| p.1.is_finite()).map(|p| (p.0, p.1)),
                    BLACK.stroke_width(2),
                ))
                .map_err(chart_err)?
                .label("target")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], BLACK.stroke_width(2))
                });
            chart
                .draw_series(LineSeries::new(
                    pts.iter().filter(|p| p.2.is_finite()).map(|p| (p.0, p.2)),
                    RED.stroke_width(2),
                ))
                .map_err(chart_err)?
                .label("achieved")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED.stroke_width(2)));
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(chart_err)?;
        }
        root.present().map_err(chart_err)?;
    }
    let img = image::RgbImage::from_raw(w, h, buf)
        .ok_or_else(|| Error::Invalid("picture buffer has the wrong size".into()))?;
    png_bytes(&img)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extreme_and_non_finite_fields_draw_without_hanging() {
        // ranges whose ticks plotters never finds: near the top of the float range, at the
        // bottom of the subnormals, at rounding-level spans, and non-finite values
        let cases: Vec<Vec<f64>> = vec![
            vec![1.7e308, 1.0e308, 1.2e308, 1.69e308],
            vec![5e-324, 1e-322, 0.0, 2e-323],
            vec![1.0, 1.0 + 1e-15, 1.0, 1.0],
            vec![f64::NAN, 1.0, f64::INFINITY, -2.0],
            vec![f64::NAN; 4],
            vec![-3e-200, 2e-200, 0.0, 1e-201],
        ];
        for values in cases {
            let png = map_png(&values, 2, 2, (1.0, 1.0), "t", "d").expect("picture");
            assert!(image::load_from_memory(&png).is_ok());
            let field = GridField {
                nx: 2,
                ny: 2,
                values: values.clone(),
            };
            let png = cross_sections_png(&field, &|_, _| 1.0, (1.0, 1.0)).expect("sections");
            assert!(image::load_from_memory(&png).is_ok());
            let (a, b, f, _) = tickable(
                values.iter().copied().fold(f64::INFINITY, f64::min),
                values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            );
            assert!(a.is_finite() && b.is_finite() && b > a && f.is_finite() && f > 0.0);
        }
    }
}
