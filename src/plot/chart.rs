//! Charts with plotters and an embedded font (DejaVu Sans, no system font library):
//! drawn into an RGB buffer and encoded with `image`, or into an SVG string.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::sync::Once;

use crate::error::{Error, Result};

/// One series: a name, its points and which of them are failures (marked with a cross).
pub struct Series {
    /// The legend's name.
    pub name: String,
    /// $(x, y)$ points in order.
    pub points: Vec<(f64, f64)>,
    /// Per point: whether that run failed (drawn hollow).
    pub failed: Vec<bool>,
    /// Join the points with a line (else markers only).
    pub line: bool,
}

/// A panel: title, axis labels and series; each axis linear or logarithmic.
pub struct Panel {
    /// The panel's title.
    pub title: String,
    /// The x axis label.
    pub x_label: String,
    /// The y axis label.
    pub y_label: String,
    /// The curves.
    pub series: Vec<Series>,
    /// A logarithmic x axis.
    pub log_x: bool,
    /// A logarithmic y axis.
    pub log_y: bool,
}

/// `n` in superscript digits (`⁻³`).
fn superscript(n: i32) -> String {
    n.to_string()
        .chars()
        .map(|c| match c {
            '-' => '⁻',
            '0' => '⁰',
            '1' => '¹',
            '2' => '²',
            '3' => '³',
            '4' => '⁴',
            '5' => '⁵',
            '6' => '⁶',
            '7' => '⁷',
            '8' => '⁸',
            _ => '⁹',
        })
        .collect()
}

/// A log axis' tick: `10ⁿ` on a decade, `m·10ⁿ` between (`2·10⁻³`).
fn log_tick(v: f64) -> String {
    if !(v > 0.0 && v.is_finite()) {
        return String::new();
    }
    let e = (v.log10() + 1e-9).floor() as i32;
    let m = v / 10f64.powi(e);
    if (m - 1.0).abs() < 1e-6 {
        format!("10{}", superscript(e))
    } else {
        let m = format!("{m:.1}");
        let m = m.trim_end_matches('0').trim_end_matches('.');
        format!("{m}·10{}", superscript(e))
    }
}

/// A linear axis' tick labeller over `range`: as many decimals as the tick spacing needs
/// (about a tenth of the range), so neighbouring ticks never read alike; magnitudes outside
/// $[10^{-3}, 10^5)$ as `m·10ⁿ` with one exponent for the whole axis; within rounding of
/// zero, `0`.
fn linear_ticks(range: std::ops::Range<f64>) -> impl Fn(&f64) -> String {
    let span = (range.end - range.start).abs();
    let mag = range.start.abs().max(range.end.abs());
    let step = if span > 0.0 && span.is_finite() {
        span / 10.0
    } else {
        1.0
    };
    let step_e = step.log10().floor() as i32;
    let mag_e = if mag > 0.0 && mag.is_finite() {
        mag.log10().floor() as i32
    } else {
        0
    };
    let scientific = !(-3..5).contains(&mag_e);
    move |v: &f64| {
        if v.abs() <= 1e-9 * span {
            return "0".into();
        }
        let trim = |t: String| {
            if t.contains('.') {
                t.trim_end_matches('0').trim_end_matches('.').to_string()
            } else {
                t
            }
        };
        if scientific {
            let digits = (mag_e - step_e).clamp(0, 12) as usize;
            let m = trim(format!("{:.digits$}", v / 10f64.powi(mag_e)));
            format!("{m}·10{}", superscript(mag_e))
        } else {
            let digits = (-step_e).clamp(0, 12) as usize;
            trim(format!("{v:.digits$}"))
        }
    }
}

/// The colours of a chart's series in order: dark enough on white to read as thin lines
/// (Tableau 10, its cyan and olive darkened).
const PALETTE: [(u8, u8, u8); 10] = [
    (31, 119, 180),
    (214, 39, 40),
    (44, 160, 44),
    (255, 127, 14),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (0, 139, 159),
    (110, 110, 110),
    (150, 150, 0),
];

/// A line series with more points than this is drawn without markers (they would hide the
/// line).
const MARKED_LINE_POINTS: usize = 40;

/// Key points of a log axis over `[lo, hi]`: 1-2-5 (or finer) within a few decades, whole
/// decades (thinned to at most eight) over more, so that a narrow range still gets labels.
fn log_keys(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo > 0.0 && hi > lo && lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    let decades = (hi / lo).log10();
    let mantissas: &[f64] = if decades <= 1.2 {
        &[1.0, 1.5, 2.0, 3.0, 5.0, 7.0]
    } else if decades <= 3.0 {
        &[1.0, 2.0, 5.0]
    } else {
        &[1.0]
    };
    let (first, last) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let step = ((last - first) as usize).div_ceil(8).max(1);
    let mut out = Vec::new();
    for e in (first..=last).step_by(step) {
        for m in mantissas {
            let v = m * 10f64.powi(e);
            if v >= lo && v <= hi {
                out.push(v);
            }
        }
    }
    out
}

/// The corner of the plot with the fewest points under a legend of `rows` entries (points in
/// axis fractions, log axes taken in logarithms).
fn legend_corner(points: &[(f64, f64)], rows: usize) -> (usize, SeriesLabelPosition) {
    let h = legend_height(rows);
    let w = 0.45;
    let corners = [
        (SeriesLabelPosition::UpperRight, 1.0 - w, 1.0 - h),
        (SeriesLabelPosition::UpperLeft, 0.0, 1.0 - h),
        (SeriesLabelPosition::LowerRight, 1.0 - w, 0.0),
        (SeriesLabelPosition::LowerLeft, 0.0, 0.0),
    ];
    let mut best = (usize::MAX, SeriesLabelPosition::UpperRight);
    for (pos, x0, y0) in corners {
        let n = points
            .iter()
            .filter(|(x, y)| *x >= x0 && *x <= x0 + w && *y >= y0 && *y <= y0 + h)
            .count();
        if n < best.0 {
            best = (n, pos);
        }
    }
    best
}

/// The height of a legend of `rows` entries, in axis fractions.
fn legend_height(rows: usize) -> f64 {
    (0.07 * rows as f64 + 0.04).min(0.6)
}

/// The panel's points and its lines sampled along each segment, in axis fractions of the
/// ranges `xr`, `yr` (log axes in logarithms): what a legend would cover.
fn placed_points(
    panel: &Panel,
    xr: &std::ops::Range<f64>,
    yr: &std::ops::Range<f64>,
) -> Vec<(f64, f64)> {
    let frac = |v: f64, r: &std::ops::Range<f64>, log: bool| {
        if log {
            (v.ln() - r.start.ln()) / (r.end.ln() - r.start.ln())
        } else {
            (v - r.start) / (r.end - r.start)
        }
    };
    let mut placed: Vec<(f64, f64)> = Vec::new();
    for s in &panel.series {
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|&(x, y)| {
                x.is_finite()
                    && y.is_finite()
                    && (!panel.log_x || x > 0.0)
                    && (!panel.log_y || y > 0.0)
            })
            .map(|(x, y)| (frac(x, xr, panel.log_x), frac(y, yr, panel.log_y)))
            .collect();
        placed.extend(&pts);
        if s.line {
            for w in pts.windows(2) {
                for k in 1..8 {
                    let t = f64::from(k) / 8.0;
                    placed.push((
                        w[0].0 + t * (w[1].0 - w[0].0),
                        w[0].1 + t * (w[1].1 - w[0].1),
                    ));
                }
            }
        }
    }
    placed
}

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // a shipped, valid TTF: registration cannot fail on it
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

pub(crate) fn chart_err<E: std::fmt::Debug>(e: E) -> Error {
    Error::Render {
        what: "a chart".into(),
        reason: format!("{e:?}"),
    }
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let usable = |x: f64, y: f64| {
        x.is_finite() && y.is_finite() && (!panel.log_x || x > 0.0) && (!panel.log_y || y > 0.0)
    };
    let finite: Vec<(f64, f64)> = panel
        .series
        .iter()
        .flat_map(|s| s.points.iter().copied())
        .filter(|&(x, y)| usable(x, y))
        .collect();
    let span = |v: &mut dyn Iterator<Item = f64>| {
        v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p), b.max(p))
        })
    };
    let (mut x0, mut x1) = span(&mut finite.iter().map(|p| p.0));
    let (mut y0, mut y1) = span(&mut finite.iter().map(|p| p.1));
    if !x0.is_finite() || !x1.is_finite() || x0 >= x1 {
        (x0, x1) = if panel.log_x {
            (1e-3, 1.0)
        } else {
            (x0.min(0.0) - 1.0, x1.max(0.0) + 1.0)
        };
    }
    if !y0.is_finite() || !y1.is_finite() || y0 >= y1 {
        (y0, y1) = if panel.log_y {
            (1e-3, 1.0)
        } else {
            (y0.min(0.0) - 1.0, y1.max(0.0) + 1.0)
        };
    }
    let (x0, x1) = if panel.log_x {
        (x0 / 1.2, x1 * 1.2)
    } else {
        (x0, x1)
    };
    let (y0, y1) = if panel.log_y {
        (y0 / 2.0, y1 * 2.0)
    } else {
        let pad = 0.05 * (y1 - y0);
        (y0 - pad, y1 + pad)
    };
    // no corner free for the legend: it goes beside the plot, outside the data
    let entries = panel.series.iter().filter(|s| !s.name.is_empty()).count();
    let outside =
        entries > 0 && legend_corner(&placed_points(panel, &(x0..x1), &(y0..y1)), entries).0 > 0;
    let (area, side) = if outside {
        let longest = panel
            .series
            .iter()
            .map(|s| s.name.chars().count())
            .max()
            .unwrap_or(0);
        let width = area.dim_in_pixel().0;
        let strip = (44 + 7 * longest as u32).min(width / 3);
        let (a, b) = area.split_horizontally(width - strip);
        (a, Some(b))
    } else {
        (area.clone(), None)
    };
    if let Some(side) = &side {
        draw_side_legend(side, panel)?;
    }
    let area = &area;
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(crate::error::tidy_numbers(&panel.title), ("sans-serif", 18))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(64);
    match (panel.log_x, panel.log_y) {
        (true, true) => draw_series(
            builder
                .build_cartesian_2d(
                    (x0..x1).log_scale().with_key_points(log_keys(x0, x1)),
                    (y0..y1).log_scale().with_key_points(log_keys(y0, y1)),
                )
                .map_err(chart_err)?,
            panel,
            !outside,
        ),
        (false, true) => draw_series(
            builder
                .build_cartesian_2d(
                    x0..x1,
                    (y0..y1).log_scale().with_key_points(log_keys(y0, y1)),
                )
                .map_err(chart_err)?,
            panel,
            !outside,
        ),
        (true, false) => draw_series(
            builder
                .build_cartesian_2d(
                    (x0..x1).log_scale().with_key_points(log_keys(x0, x1)),
                    y0..y1,
                )
                .map_err(chart_err)?,
            panel,
            !outside,
        ),
        (false, false) => draw_series(
            builder
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(chart_err)?,
            panel,
            !outside,
        ),
    }
}

/// The colour of each series: a series without a name takes the colour of the named one
/// before it (a model and its reference, say) and has no legend entry of its own.
fn series_colours(panel: &Panel) -> Vec<RGBColor> {
    let mut named = 0usize;
    panel
        .series
        .iter()
        .map(|s| {
            if !s.name.is_empty() || named == 0 {
                named += 1;
            }
            let (r, g, b) = PALETTE[(named - 1) % PALETTE.len()];
            RGBColor(r, g, b)
        })
        .collect()
}

/// The legend of `panel`'s named series in a strip of its own beside the plot.
fn draw_side_legend<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let colours = series_colours(panel);
    let mut y = 48;
    for (s, c) in panel.series.iter().zip(colours) {
        if s.name.is_empty() {
            continue;
        }
        if s.line {
            area.draw(&PathElement::new(vec![(4, y), (20, y)], c.stroke_width(2)))
                .map_err(chart_err)?;
        } else {
            area.draw(&Circle::new((12, y), 4, c.stroke_width(2)))
                .map_err(chart_err)?;
        }
        area.draw(&Text::new(
            s.name.clone(),
            (26, y - 7),
            ("sans-serif", 12).into_font(),
        ))
        .map_err(chart_err)?;
        y += 18;
    }
    Ok(())
}

fn draw_series<'a, DB, X, Y>(
    mut chart: ChartContext<'a, DB, Cartesian2d<X, Y>>,
    panel: &Panel,
    legend: bool,
) -> Result<()>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let labeller = |r: std::ops::Range<f64>, log: bool| -> Box<dyn Fn(&f64) -> String> {
        if log {
            Box::new(|v: &f64| log_tick(*v))
        } else {
            Box::new(linear_ticks(r))
        }
    };
    let (xt, yt) = (labeller(xr, panel.log_x), labeller(yr, panel.log_y));
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .x_label_formatter(&xt)
        .y_label_formatter(&yt)
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(chart_err)?;
    let colours = series_colours(panel);
    let mut entries = 0usize;
    for (s, c) in panel.series.iter().zip(colours) {
        let colour = c.to_rgba();
        let usable = |x: f64, y: f64| {
            x.is_finite() && y.is_finite() && (!panel.log_x || x > 0.0) && (!panel.log_y || y > 0.0)
        };
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .copied()
            .filter(|&(x, y)| usable(x, y))
            .collect();
        let drawn = chart
            .draw_series(LineSeries::new(
                if s.line { pts.clone() } else { Vec::new() },
                colour.stroke_width(2),
            ))
            .map_err(chart_err)?;
        let marked = !s.line || pts.len() <= MARKED_LINE_POINTS;
        if legend && !s.name.is_empty() {
            entries += 1;
            let line = s.line;
            drawn
                .label(&s.name)
                .legend(move |(x, y)| -> DynElement<'static, DB, (i32, i32)> {
                    if line {
                        PathElement::new(vec![(x, y), (x + 16, y)], colour.stroke_width(2))
                            .into_dyn()
                    } else {
                        Circle::new((x + 8, y), 4, colour.stroke_width(2)).into_dyn()
                    }
                });
        }
        if marked {
            // a line's points as dots on it, a marker series' as rings around where a line
            // of the same values would put its dots (both show where they agree)
            let style = if s.line {
                colour.filled()
            } else {
                colour.stroke_width(2)
            };
            let r = if s.line { 3 } else { 4 };
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, r, style)))
                .map_err(chart_err)?;
        }
        let fails: Vec<(f64, f64)> = s
            .points
            .iter()
            .zip(&s.failed)
            .filter(|(p, f)| **f && usable(p.0, p.1))
            .map(|(p, _)| *p)
            .collect();
        chart
            .draw_series(
                fails
                    .iter()
                    .map(|&p| Cross::new(p, 7, BLACK.stroke_width(2))),
            )
            .map_err(chart_err)?;
    }
    // the legend goes where it covers the fewest points
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let placed = placed_points(panel, &xr, &yr);
    if entries == 0 {
        return Ok(());
    }
    chart
        .configure_series_labels()
        .position(legend_corner(&placed, entries).1)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()
        .map_err(chart_err)?;
    Ok(())
}

fn draw_all<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    panels: &[Panel],
    cols: usize,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(chart_err)?;
    let rows = panels.len().div_ceil(cols.max(1)).max(1);
    let areas = root.split_evenly((rows, cols.max(1)));
    for (area, panel) in areas.iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    root.present().map_err(chart_err)?;
    Ok(())
}

/// Records the panels' data for [`crate::FigureData`]: each series' x and y (as
/// logarithms on a log axis) and the texts.
fn record(panels: &[Panel]) {
    use crate::plot::digest::{record, record_text};
    for p in panels {
        let mut texts = vec![p.title.as_str(), p.x_label.as_str(), p.y_label.as_str()];
        texts.extend(p.series.iter().map(|s| s.name.as_str()));
        record_text(&texts);
        for s in &p.series {
            let axis = |log: bool, v: f64| if log { v.log10() } else { v };
            record(&mut s.points.iter().map(|pt| axis(p.log_x, pt.0)));
            record(&mut s.points.iter().map(|pt| axis(p.log_y, pt.1)));
        }
    }
}

/// PNG bytes of the panels laid out in `cols` columns.
pub fn png(panels: &[Panel], cols: usize, width: u32, height: u32) -> Result<Vec<u8>> {
    register_font();
    record(panels);
    let mut buf = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        draw_all(&root, panels, cols)?;
    }
    let img = image::RgbImage::from_raw(width, height, buf)
        .ok_or_else(|| Error::Invalid("chart buffer has the wrong size".into()))?;
    crate::plot::render::png_bytes(&img)
}

/// SVG text of the panels.
pub fn svg(panels: &[Panel], cols: usize, width: u32, height: u32) -> Result<String> {
    register_font();
    record(panels);
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (width, height)).into_drawing_area();
        draw_all(&root, panels, cols)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_axes_get_labels_over_narrow_and_wide_ranges() {
        // under a decade: the 1-1.5-2-3-5-7 mantissas
        let k = log_keys(0.3 * (1.0 - 1e-12), 1.0);
        let want = [0.3, 0.5, 0.7, 1.0];
        assert_eq!(k.len(), want.len(), "{k:?}");
        assert!(
            k.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-12),
            "{k:?}"
        );
        // three decades: 1-2-5
        let k = log_keys(2e-3, 1.3);
        let has = |v: f64| k.iter().any(|a| (a - v).abs() < 1e-12 * v);
        assert!(has(0.005) && has(0.2) && k.len() >= 8, "{k:?}");
        // twenty decades: whole decades, at most nine labels
        let k = log_keys(1e-10, 1e10);
        assert!(k.len() <= 9 && k.len() >= 5, "{k:?}");
        assert!(k
            .iter()
            .all(|v| (v.log10() - v.log10().round()).abs() < 1e-12));
        // nothing to label on a broken range
        assert!(log_keys(0.0, 1.0).is_empty() && log_keys(2.0, 1.0).is_empty());
    }

    #[test]
    fn the_legend_goes_to_the_emptiest_corner() {
        // points along the top edge: the legend goes below
        let top: Vec<(f64, f64)> = (0..20).map(|i| (f64::from(i) / 19.0, 0.95)).collect();
        let (n, c) = legend_corner(&top, 2);
        assert_eq!(n, 0);
        assert!(
            matches!(
                c,
                SeriesLabelPosition::LowerLeft | SeriesLabelPosition::LowerRight
            ),
            "{c:?}"
        );
        // a diagonal from lower left to upper right: the other two corners
        let diag: Vec<(f64, f64)> = (0..20)
            .map(|i| (f64::from(i) / 19.0, f64::from(i) / 19.0))
            .collect();
        let (n, c) = legend_corner(&diag, 1);
        assert_eq!(n, 0);
        assert!(
            matches!(
                c,
                SeriesLabelPosition::UpperLeft | SeriesLabelPosition::LowerRight
            ),
            "{c:?}"
        );
        // points everywhere: no corner is free (the legend then goes beside the plot)
        let all: Vec<(f64, f64)> = (0..400)
            .map(|i| (f64::from(i % 20) / 19.0, f64::from(i / 20) / 19.0))
            .collect();
        assert!(legend_corner(&all, 3).0 > 0);
    }

    #[test]
    fn ticks_read_apart_and_log_ticks_are_powers_of_ten() {
        let f = linear_ticks(0.3245..0.3262);
        let labels: Vec<String> = [0.3250, 0.3255, 0.3260].iter().map(&f).collect();
        assert_eq!(labels, ["0.325", "0.3255", "0.326"]);
        let f = linear_ticks(0.0..30000.0);
        assert_eq!(f(&25000.0), "25000");
        let f = linear_ticks(0.0..3e-6);
        assert_eq!(f(&2.5e-6), "2.5·10⁻⁶");
        assert_eq!(f(&1e-22), "0");
        assert_eq!(log_tick(1e-4), "10⁻⁴");
        assert_eq!(log_tick(1e4), "10⁴");
        assert_eq!(log_tick(0.002), "2·10⁻³");
        assert_eq!(log_tick(1.0), "10⁰");
    }
}
