//! Pictures of a design: colour maps with a colour bar, axes in membrane coordinates and a
//! title; cross-sections of target and achieved deformation; the amplitudes as a map.
//! Drawn with plotters (embedded font) into a buffer, encoded with `image`.

use plotters::prelude::*;

use crate::error::{Error, Result};
use crate::model::field::{nodes, GridField};
use crate::model::patches::PatchGrid;
use crate::plot::chart::{chart_err, register_font};
use crate::plot::render::{png_bytes, ColourScale, ColourTable};
use crate::problem::constraints::PatchStatus;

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

/// How a map's or a cross-section's axes are drawn: the unit of their coordinates and the
/// sides they span in it.
#[derive(Clone, Debug, PartialEq)]
pub struct Axes {
    /// The unit of x and y as labelled (`"mm"`, `"µm"`), empty for membrane coordinates.
    pub unit: String,
    /// The sides drawn, $[0, l_x] \times [0, l_y]$ in `unit`; a map keeps their aspect.
    pub extent: (f64, f64),
}

impl Axes {
    /// Membrane coordinates: dimensionless x and y over `extent`.
    pub fn membrane(extent: (f64, f64)) -> Axes {
        Axes {
            unit: String::new(),
            extent,
        }
    }

    /// A sheet of `extent` metres, drawn in millimetres (micrometres when its longer side
    /// is under a millimetre).
    pub fn metres(extent: (f64, f64)) -> Axes {
        let (f, unit) = length_unit(extent.0.max(extent.1));
        Axes {
            unit: unit.into(),
            extent: (extent.0 * f, extent.1 * f),
        }
    }

    /// `x`, or `x [mm]`.
    fn label(&self, axis: &str) -> String {
        if self.unit.is_empty() {
            axis.into()
        } else {
            format!("{axis} [{}]", self.unit)
        }
    }

    /// A coordinate with its unit: `1.57`, `12.3 mm`.
    fn at(&self, v: f64) -> String {
        if self.unit.is_empty() {
            format!("{v:.3}")
        } else {
            format!("{} {}", bar_label(v), self.unit)
        }
    }
}

/// The factor and name of the unit a length of `l` metres is drawn in: mm from 1 mm up,
/// µm below.
pub(crate) fn length_unit(l: f64) -> (f64, &'static str) {
    if l >= 1e-3 {
        (1e3, "mm")
    } else {
        (1e6, "µm")
    }
}

/// The factor and label of a deformation of largest magnitude `d` metres: µm from 0.1 µm
/// up, nm below.
pub(crate) fn height_unit(d: f64) -> (f64, &'static str) {
    if d >= 1e-7 || !d.is_finite() {
        (1e6, "µm")
    } else {
        (1e9, "nm")
    }
}

/// What a map's plotting area shows: a continuous field over [`Axes`], or a patch grid with
/// its columns and rows numbered (row 0 at the top) and the patches' statuses marked.
enum Frame<'a> {
    Field(&'a Axes),
    Cells {
        /// The sheet's aspect, length over width.
        aspect: f64,
        /// Per patch (index $qD_x + p$), empty when nothing is marked.
        status: &'a [PatchStatus],
    },
}

/// The largest plotting area of a map (pixels), kept at the drawn aspect.
const MAP_SIDE: f64 = 560.0;

/// A map of `values` (row-major, top row first, `nx` x `ny` cells) over `axes`, with a
/// colour bar.
pub(crate) fn map_png(
    values: &[f64],
    nx: usize,
    ny: usize,
    axes: &Axes,
    title: &str,
    unit: &str,
) -> Result<Vec<u8>> {
    map_png_in(values, nx, ny, axes, title, unit, ColourScale::of(values))
}

/// As [`map_png`] on a given colour range (one scale for the frames of an animation).
pub(crate) fn map_png_in(
    values: &[f64],
    nx: usize,
    ny: usize,
    axes: &Axes,
    title: &str,
    unit: &str,
    scale: ColourScale,
) -> Result<Vec<u8>> {
    let bar = ValueAxis {
        label: unit.into(),
        factor: 1.0,
    };
    draw_map(values, nx, ny, &Frame::Field(axes), title, &bar, scale)
}

/// A map of one value per patch (`values` top row first, as amplitudes.csv) with the
/// columns and rows numbered (row 0 at the top), the sheet's aspect `extent`, and a mark
/// on every patch that a bound, a neighbour limit, a tie, a stuck value or death holds
/// (`status` per patch, index $qD_x + p$; empty for none). Marks are left out, and the
/// title says so, where a patch is under 6 pixels.
pub fn electrodes_png(
    values: &[f64],
    grid: &PatchGrid,
    extent: (f64, f64),
    status: &[PatchStatus],
    title: &str,
    unit: &str,
) -> Result<Vec<u8>> {
    let aspect = if extent.0 > 0.0 && extent.1 > 0.0 && (extent.0 / extent.1).is_finite() {
        extent.0 / extent.1
    } else {
        1.0
    };
    let bar = ValueAxis {
        label: unit.into(),
        factor: 1.0,
    };
    draw_map(
        values,
        grid.nx,
        grid.ny,
        &Frame::Cells { aspect, status },
        title,
        &bar,
        ColourScale::of(values),
    )
}

/// The marks of [`electrodes_png`]: (legend text, statuses it marks).
const MARKS: [(&str, &[PatchStatus]); 5] = [
    ("at a bound", &[PatchStatus::Lower, PatchStatus::Upper]),
    ("dead", &[PatchStatus::Dead]),
    ("stuck", &[PatchStatus::Stuck]),
    ("tied", &[PatchStatus::Tied]),
    ("at a neighbour limit", &[PatchStatus::Neighbour]),
];

/// Draws mark `k` of [`MARKS`] of half-size `r` pixels centred at `(x, y)`.
fn mark<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    k: usize,
    (x, y): (i32, i32),
    r: i32,
) -> Result<()> {
    let ink = BLACK.stroke_width(if r >= 5 { 2 } else { 1 });
    match k {
        0 => area.draw(&Rectangle::new([(x - r, y - r), (x + r, y + r)], ink)),
        1 => {
            area.draw(&PathElement::new(vec![(x - r, y - r), (x + r, y + r)], ink))
                .map_err(chart_err)?;
            area.draw(&PathElement::new(vec![(x - r, y + r), (x + r, y - r)], ink))
        }
        2 => area.draw(&Circle::new((x, y), r, BLACK.filled())),
        3 => area.draw(&Circle::new((x, y), r, ink)),
        _ => area.draw(&Polygon::new(
            vec![(x, y - r), (x + r, y + r), (x - r, y + r)],
            BLACK.filled(),
        )),
    }
    .map_err(chart_err)
}

/// `true` for a whole number (a tick a patch index sits on).
fn whole(v: f64) -> Option<i64> {
    let r = v.round();
    ((v - r).abs() < 1e-6).then_some(r as i64)
}

/// The frame of a map's chart: margins, caption and label areas.
fn map_chart<'a, 'b, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, plotters::coord::Shift>,
    title: &'b str,
    left: u32,
    bottom: u32,
) -> ChartBuilder<'a, 'b, DB> {
    let mut b = ChartBuilder::on(area);
    b.caption(title, ("sans-serif", 18))
        .margin_top(10)
        .margin_left(10)
        .margin_right(10)
        .margin_bottom(10)
        .x_label_area_size(bottom - 10)
        .y_label_area_size(left - 10);
    b
}

/// The plotting area (pixels) of a `w` x `h` map laid out as [`draw_map`] lays it out.
fn plot_area(
    w: u32,
    h: u32,
    legend_h: u32,
    title: &str,
    left: u32,
    bottom: u32,
) -> Result<(u32, u32)> {
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
    let (upper, _) = root.split_vertically(h - legend_h);
    let (main, _) = upper.split_horizontally(w - 130);
    let chart = map_chart(&main, title, left, bottom)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)
        .map_err(chart_err)?;
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    Ok((
        u32::try_from(xr.end - xr.start).unwrap_or(0),
        u32::try_from(yr.end - yr.start).unwrap_or(0),
    ))
}

#[expect(
    clippy::too_many_lines,
    reason = "one picture: layout, axes, colour bar, cells and marks in drawing order"
)]
fn draw_map(
    values: &[f64],
    nx: usize,
    ny: usize,
    frame: &Frame,
    title: &str,
    bar: &ValueAxis,
    scale: ColourScale,
) -> Result<Vec<u8>> {
    register_font();
    crate::plot::digest::record_text(&[title, &bar.label]);
    crate::plot::digest::record(&mut values.iter().map(|v| v * bar.factor));
    if let Frame::Cells { status, .. } = frame {
        crate::plot::digest::record(&mut status.iter().map(|s| f64::from(*s as u8)));
    }
    let (nx, ny) = (nx.max(1), ny.max(1));
    let aspect = match frame {
        Frame::Field(a) if a.extent.0 > 0.0 && a.extent.1 > 0.0 => a.extent.0 / a.extent.1,
        Frame::Cells { aspect, .. } => *aspect,
        Frame::Field(_) => 1.0,
    };
    let aspect = if aspect.is_finite() && aspect > 0.0 {
        aspect.clamp(0.1, 10.0)
    } else {
        1.0
    };
    // the plotting area at the drawn aspect, and the picture around it: margins, labels,
    // caption and the colour bar's 130 pixels (a legend strip of marks below a patch map)
    let (pw, ph) = if aspect >= 1.0 {
        (MAP_SIDE, MAP_SIDE / aspect)
    } else {
        (MAP_SIDE * aspect, MAP_SIDE)
    };
    let marks = match frame {
        Frame::Cells { status, .. } if !status.is_empty() => {
            let present: Vec<usize> = (0..MARKS.len())
                .filter(|k| status.iter().any(|s| MARKS[*k].1.contains(s)))
                .collect();
            present
        }
        _ => Vec::new(),
    };
    let cell_px = (pw / nx as f64).min(ph / ny as f64);
    let draw_marks = !marks.is_empty() && cell_px >= 6.0;
    let legend_h = if draw_marks { 30u32 } else { 0 };
    let (left, bottom, top) = (70u32, 50u32, 45u32);
    let title = if !marks.is_empty() && !draw_marks {
        format!("{title} (patches too small to mark)")
    } else {
        title.to_string()
    };
    // the picture's size from the plotting area's: plotters' layout is a fixed frame
    // around it, measured once on a blank picture of a first guess
    let (want_w, want_h) = ((pw.round() as u32).max(120), (ph.round() as u32).max(120));
    let (gw, gh) = (want_w + left + 20 + 130, want_h + bottom + top + legend_h);
    let (got_w, got_h) = plot_area(gw, gh, legend_h, &title, left, bottom)?;
    let w = (gw + want_w).saturating_sub(got_w).max(200);
    let h = (gh + want_h).saturating_sub(got_h).max(200);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    let area;
    let mut centres = Vec::new();
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(chart_err)?;
        let (upper, strip) = root.split_vertically(h - legend_h);
        let (main, bar_area) = upper.split_horizontally(w - 130);
        let (x_desc, y_desc, xr, yr) = match frame {
            Frame::Field(a) => (a.label("x"), a.label("y"), 0.0..a.extent.0, 0.0..a.extent.1),
            Frame::Cells { .. } => (
                "column".to_string(),
                "row".to_string(),
                -0.5..nx as f64 - 0.5,
                -(ny as f64) + 0.5..0.5,
            ),
        };
        let mut chart = map_chart(&main, &title, left, bottom)
            .build_cartesian_2d(xr, yr)
            .map_err(chart_err)?;
        let index = |v: &f64| whole(*v).map_or(String::new(), |i| i.abs().to_string());
        let value = |v: &f64| bar_label(*v);
        let cells = matches!(frame, Frame::Cells { .. });
        let mut mesh = chart.configure_mesh();
        mesh.disable_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .label_style(("sans-serif", 14));
        if cells {
            mesh.x_labels(nx.min(12))
                .y_labels(ny.min(12))
                .x_label_formatter(&index)
                .y_label_formatter(&index);
        } else {
            mesh.x_label_formatter(&value).y_label_formatter(&value);
        }
        mesh.draw().map_err(chart_err)?;
        // the cells are painted straight into the plotting area's pixels below (one
        // look-up per pixel, whatever the number of cells)
        area = chart.plotting_area().get_pixel_range();
        if draw_marks {
            if let Frame::Cells { status, .. } = frame {
                for (i, s) in status.iter().enumerate() {
                    if let Some(k) = marks.iter().position(|k| MARKS[*k].1.contains(s)) {
                        let (p, q) = (i % nx, i / nx);
                        let row = ny - 1 - q;
                        let at = chart.backend_coord(&(p as f64, -(row as f64)));
                        centres.push((marks[k], at));
                    }
                }
            }
        }
        let (lo, hi) = scale.range();
        let (lo, hi, f, e) = tickable(lo * bar.factor, hi * bar.factor);
        let f = f / bar.factor;
        let caption = format!("{}{}", bar.label, scale_note(e));
        // the bar's unit above it, clear of its top tick label
        bar_area
            .draw(&Text::new(
                caption,
                (50, top as i32 - 30),
                ("sans-serif", 14).into_font(),
            ))
            .map_err(chart_err)?;
        let mut cb = ChartBuilder::on(&bar_area)
            .margin_top(top)
            .margin_bottom(bottom)
            .margin_right(10)
            .y_label_area_size(70)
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
        if draw_marks {
            let mut x = left as i32;
            for &k in &marks {
                mark(&strip, k, (x + 7, 14), 6)?;
                strip
                    .draw(&Text::new(
                        MARKS[k].0,
                        (x + 20, 7),
                        ("sans-serif", 14).into_font(),
                    ))
                    .map_err(chart_err)?;
                x += 40 + 8 * MARKS[k].0.len() as i32;
            }
        }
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
            let Some(line) = values.get(r * nx..(r + 1) * nx) else {
                break;
            };
            let row = &mut buf[(y * w as usize + x0) * 3..(y * w as usize + x1) * 3];
            for (px, c) in row.chunks_exact_mut(3).zip(&cols) {
                px.copy_from_slice(&table.colour(line[*c]));
            }
        }
    }
    if !centres.is_empty() {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        let r = ((0.3 * cell_px) as i32).clamp(2, 8);
        for (k, at) in centres {
            mark(&root, k, at, r)?;
        }
        root.present().map_err(chart_err)?;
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
    for fields in frames {
        for f in fields {
            crate::plot::digest::record(&mut f.values.iter().copied());
        }
    }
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

/// A map of a grid field (nodes on the edges) over `axes`, with a colour bar.
pub fn field_png(field: &GridField, axes: &Axes, title: &str, unit: &str) -> Result<Vec<u8>> {
    map_png(&field.values, field.nx, field.ny, axes, title, unit)
}

/// As [`field_png`] with the colour bar drawn as `bar` says (a field in metres in µm).
pub fn field_png_scaled(
    field: &GridField,
    axes: &Axes,
    title: &str,
    bar: &ValueAxis,
) -> Result<Vec<u8>> {
    draw_map(
        &field.values,
        field.nx,
        field.ny,
        &Frame::Field(axes),
        title,
        bar,
        ColourScale::of(&field.values),
    )
}

/// How the values of a cross-section are drawn: `label` on the axis, values times
/// `factor` (`d [µm]` and $10^6$ for metres).
#[derive(Clone, Debug, PartialEq)]
pub struct ValueAxis {
    /// The axis label.
    pub label: String,
    /// Drawn values are the values times this.
    pub factor: f64,
}

impl ValueAxis {
    /// A dimensionless deformation `d`.
    pub fn plain() -> ValueAxis {
        ValueAxis {
            label: "d".into(),
            factor: 1.0,
        }
    }

    /// A deformation in metres of largest magnitude `peak`, drawn in µm (nm below 0.1 µm).
    pub fn metres(peak: f64) -> ValueAxis {
        let (factor, unit) = height_unit(peak);
        ValueAxis {
            label: format!("d [{unit}]"),
            factor,
        }
    }
}

/// Target and achieved deformation along x through the target's peak and along y, over
/// `axes` (`target` takes the axes' coordinates), values as `value` says.
pub fn cross_sections_png(
    achieved: &GridField,
    target: &dyn Fn(f64, f64) -> f64,
    axes: &Axes,
    value: &ValueAxis,
) -> Result<Vec<u8>> {
    register_font();
    let extent = axes.extent;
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
            if target(xs[ix], ys[iy]) >= peak - 1e-12 * peak.abs().max(f64::MIN_POSITIVE)
                && achieved.at(ix, iy) > best
            {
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
                format!("along x at y = {}", axes.at(ys[py])),
                axes.label("x"),
                xs.iter()
                    .enumerate()
                    .map(|(i, &x)| (x, target(x, ys[py]), achieved.at(i, py)))
                    .collect::<Vec<_>>(),
            ),
            (
                format!("along y at x = {}", axes.at(xs[px])),
                axes.label("y"),
                ys.iter()
                    .enumerate()
                    .map(|(j, &y)| (y, target(xs[px], y), achieved.at(px, j)))
                    .collect::<Vec<_>>(),
            ),
        ];
        for (area, (title, axis, pts)) in halves.iter().zip(cuts) {
            crate::plot::digest::record_text(&[&title, &axis, &value.label]);
            crate::plot::digest::record(&mut pts.iter().map(|p| p.0));
            crate::plot::digest::record(&mut pts.iter().flat_map(|p| [p.1, p.2]));
            let lo = pts
                .iter()
                .map(|p| p.1.min(p.2))
                .fold(f64::INFINITY, f64::min);
            let hi = pts
                .iter()
                .map(|p| p.1.max(p.2))
                .fold(f64::NEG_INFINITY, f64::max);
            let (lo, hi, f, e) = tickable(lo * value.factor, hi * value.factor);
            let f = f / value.factor;
            let pad = 0.05 * (hi - lo);
            let x1 = pts.last().map_or(1.0, |p| p.0);
            // non-finite samples are left out of the lines
            let pts: Vec<(f64, f64, f64)> = pts.iter().map(|p| (p.0, p.1 / f, p.2 / f)).collect();
            let y_desc = format!("{}{}", value.label, scale_note(e));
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

    /// The bounding box (x0, y0, x1, y1) of the pixels left of the colour bar with the
    /// colour of a constant field.
    fn painted(png: &[u8]) -> (image::RgbImage, [u32; 4]) {
        let img = image::load_from_memory(png).expect("a PNG").to_rgb8();
        let teal = ColourScale { lo: 1.0, hi: 1.0 }.colour(1.0);
        let mut b = [u32::MAX, u32::MAX, 0, 0];
        for (x, y, p) in img.enumerate_pixels() {
            if x + 130 < img.width() && *p == teal {
                b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
            }
        }
        (img, b)
    }

    #[test]
    fn maps_keep_the_sheets_aspect_and_mark_held_patches() {
        for (lx, ly) in [(2.0, 1.0), (1.0, 3.0), (1.0, 1.0)] {
            let values = vec![1.0; 12];
            let png = map_png(&values, 4, 3, &Axes::metres((lx, ly)), "t", "d").unwrap();
            let (_, [x0, y0, x1, y1]) = painted(&png);
            let aspect = f64::from(x1 - x0 + 1) / f64::from(y1 - y0 + 1);
            assert!(
                (aspect / (lx / ly) - 1.0).abs() < 0.02,
                "{lx}x{ly}: {aspect}"
            );
        }
        // a 4 x 2 grid, patch 0 (row 1 at the bottom, column 0) dead, patch 7 (row 0,
        // column 3) at its upper bound
        let grid = PatchGrid::new(4, 2);
        let mut status = vec![PatchStatus::Free; 8];
        status[0] = PatchStatus::Dead;
        status[7] = PatchStatus::Upper;
        let png = electrodes_png(&[1.0; 8], &grid, (4.0, 2.0), &status, "t", "V").unwrap();
        let (img, [x0, y0, x1, y1]) = painted(&png);
        let (cw, ch) = ((x1 - x0 + 1) / 4, (y1 + 1 - y0) / 2);
        let dark_in = |c: u32, r: u32| {
            (x0 + c * cw + 2..x0 + (c + 1) * cw - 2)
                .flat_map(|x| (y0 + r * ch + 2..y0 + (r + 1) * ch - 2).map(move |y| (x, y)))
                .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|v| *v < 60))
                .count()
        };
        assert!(dark_in(0, 1) > 20, "the dead patch is marked");
        assert!(dark_in(3, 0) > 20, "the bound patch is marked");
        for (c, r) in [(1, 0), (2, 1), (0, 0), (3, 1)] {
            assert_eq!(dark_in(c, r), 0, "patch at column {c}, row {r} is free");
        }
    }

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
            let png =
                map_png(&values, 2, 2, &Axes::membrane((1.0, 1.0)), "t", "d").expect("picture");
            assert!(image::load_from_memory(&png).is_ok());
            let field = GridField {
                nx: 2,
                ny: 2,
                values: values.clone(),
            };
            let png = cross_sections_png(
                &field,
                &|_, _| 1.0,
                &Axes::membrane((1.0, 1.0)),
                &ValueAxis::plain(),
            )
            .expect("sections");
            assert!(image::load_from_memory(&png).is_ok());
            let (a, b, f, _) = tickable(
                values.iter().copied().fold(f64::INFINITY, f64::min),
                values.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            );
            assert!(a.is_finite() && b.is_finite() && b > a && f.is_finite() && f > 0.0);
        }
    }
}
