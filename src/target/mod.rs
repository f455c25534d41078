//! Desired deformations and their exact sine coefficients.
//!
//! An image covers the whole membrane: pixel column $j$ spans
//! $x\in[j\\,\Delta x, (j+1)\Delta x]$ left to right and pixel row $r$ (from the top) spans
//! $y\in[l_y - (r+1)\Delta y, l_y - r\Delta y]$. A pixel's value is $1 - Y$ with $Y$ its
//! luminance in $[0, 1]$ (Rec. 709 weights, alpha composited onto white), so black is 1.
//! Taken as piecewise constant, the image has the exact coefficients
//! $$t_{mn} = \frac{4}{l_x l_y}\sum_{r,j} v_{rj}\\,S^x_j(m)\\,S^y_r(n),\qquad
//!   S^x_j(m) = \int_{x_j}^{x_{j+1}}\sin(k_x x)\\,dx = \frac{\cos k_x x_j - \cos k_x x_{j+1}}{k_x},$$
//! a product $S^{x\top} V S^y$ of three small matrices, and the exact norm
//! $\\|t\\|^2 = \Delta x\\,\Delta y \sum v_{rj}^2$.
//!
//! The paper's analytic bump (eq. 5.4), $t = (2/\pi)^{12} x^3(\pi-x)^3 y^3(\pi-y)^3$,
//! generalised to $(2/l_x)^6(2/l_y)^6 x^3(l_x-x)^3 y^3(l_y-y)^3$, is separable; its 1-D sine
//! integrals follow in closed form from repeated integration by parts,
//! $\int_0^l P\sin(kx)\\,dx = [P(0) - P(l)\cos kl]/k - k^{-2}\int_0^l P''\sin(kx)\\,dx$.

pub(crate) mod arrays;

use faer::Mat;
use std::path::Path;

use crate::error::{invalid, Error, Result};
use crate::model::basis::{periodic_sine_table, Membrane};
use std::f64::consts::PI;

/// A desired deformation $d(x, y)$ (1 = the full raised height).
#[derive(Clone, Debug, PartialEq)]
pub enum Target {
    /// A piecewise-constant image, row-major with the top row (largest y) first.
    Image {
        width: usize,
        height: usize,
        values: Vec<f64>,
    },
    /// The paper's analytic bump (eq. 5.4), peak 1 at the centre.
    Bump,
}

/// The value of the pixel of a `width` x `height` image (row-major, top row first) that
/// contains the membrane point `(x, y)`.
pub(crate) fn pixel_at(
    width: usize,
    height: usize,
    values: &[f64],
    membrane: &Membrane,
    x: f64,
    y: f64,
) -> f64 {
    let j = ((x / membrane.length * width as f64).floor().max(0.0) as usize).min(width - 1);
    let from_bottom =
        ((y / membrane.width * height as f64).floor().max(0.0) as usize).min(height - 1);
    values[(height - 1 - from_bottom) * width + j]
}

/// How to read a target named on the command line, in a scene or from Python.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TargetOptions {
    /// Images only: target = luminance instead of $1 - Y$.
    pub invert: bool,
    /// Arrays only: row 0 is the top ($y = l_y$) edge, as in an image, instead of $y = 0$.
    pub flip_y: bool,
}

impl Target {
    /// Opens a target by name: `bump`, an array file (`.npy`, `.npz`, `.npz:NAME`, `.csv`:
    /// signed values, the deformation wanted, row 0 at $y = 0$) or any image.
    pub fn open(spec: &str, options: TargetOptions) -> Result<Target> {
        if spec == "bump" {
            if options.invert || options.flip_y {
                return Err(invalid(
                    "the bump is analytic: --invert and --flip-y do not apply to it",
                ));
            }
            return Ok(Target::Bump);
        }
        if crate::target::arrays::is_array_path(spec) {
            if options.invert {
                return Err(invalid(format!(
                    "--invert applies to images; {spec} is an array of heights (negate it instead)"
                )));
            }
            let a = crate::target::arrays::read_array(spec)?;
            let a = if options.flip_y { a.flipped_rows() } else { a };
            return Target::from_array(&a);
        }
        if options.flip_y {
            return Err(invalid(format!(
                "--flip-y applies to arrays (.npy, .npz, .csv); an image such as {spec} is read top row first"
            )));
        }
        Target::from_image_path(Path::new(spec), options.invert)
    }

    /// A target from a numeric array: row 0 at $y = 0$, column 0 at $x = 0$, each value the
    /// deformation wanted over its cell (any sign).
    pub fn from_array(array: &crate::target::arrays::Array2) -> Result<Target> {
        let top_first = array.flipped_rows();
        Target::from_pixels(top_first.cols, top_first.rows, top_first.values)
    }

    /// Reads an image file (any bit depth, grey or colour, with or without alpha).
    ///
    /// The header is read first: an image whose decoded pixels and target values would
    /// not fit in the memory available is refused before it is decoded, and the decoder's
    /// own allocation limit is set from the same budget (a decompression bomb cannot pass
    /// it).
    pub fn from_image_path(path: &Path, invert: bool) -> Result<Target> {
        use image::ImageDecoder;
        let fail = |reason: String| Error::Image {
            path: path.to_path_buf(),
            reason,
        };
        let mut decoder = image::ImageReader::open(path)
            .map_err(|e| fail(e.to_string()))?
            .with_guessed_format()
            .map_err(|e| fail(e.to_string()))?
            .into_decoder()
            .map_err(|e| fail(e.to_string()))?;
        let (w, h) = decoder.dimensions();
        let pixels = u64::from(w) * u64::from(h);
        let decoded = decoder.total_bytes();
        // decoded pixels, the target's values and one strip of conversion
        let need = |px: usize| decoded as f64 / pixels.max(1) as f64 * px as f64 + 8.0 * px as f64;
        crate::resources::ensure_fits(
            "pixels",
            usize::try_from(pixels).unwrap_or(usize::MAX),
            &need,
            &format!("reading the {w} x {h} image {}", path.display()),
        )?;
        let mut limits = image::Limits::default();
        limits.max_alloc = Some(decoded.saturating_add(decoded / 4).max(1 << 20));
        decoder
            .set_limits(limits)
            .map_err(|e| fail(e.to_string()))?;
        let img = image::DynamicImage::from_decoder(decoder).map_err(|e| fail(e.to_string()))?;
        Target::from_image(&img, invert)
    }

    /// Converts a decoded image: value $= 1 - Y$ (or $Y$ when `invert`), converted in
    /// strips of rows so no full-size float copy of the image is made.
    pub fn from_image(img: &image::DynamicImage, invert: bool) -> Result<Target> {
        let (w, h) = (img.width(), img.height());
        let mut values = Vec::with_capacity(w as usize * h as usize);
        const STRIP: u32 = 64;
        let mut y0 = 0;
        while y0 < h {
            let rows = STRIP.min(h - y0);
            let strip = img.crop_imm(0, y0, w, rows).to_rgba32f();
            values.extend(strip.pixels().map(|px| {
                let [r, g, b, a] = px.0.map(|c| f64::from(c).clamp(0.0, 1.0));
                let white = 1.0 - a;
                let lum =
                    0.2126 * (a * r + white) + 0.7152 * (a * g + white) + 0.0722 * (a * b + white);
                let lum = lum.clamp(0.0, 1.0);
                if invert {
                    lum
                } else {
                    1.0 - lum
                }
            }));
            y0 += rows;
        }
        Target::from_pixels(w as usize, h as usize, values)
    }

    /// A target from raw pixel values (row-major, top row first).
    pub fn from_pixels(width: usize, height: usize, values: Vec<f64>) -> Result<Target> {
        let t = Target::Image {
            width,
            height,
            values,
        };
        t.validate()?;
        Ok(t)
    }

    /// The image moved by whole pixels, `right` along x and `up` along y; what leaves the
    /// membrane is lost and what enters is 0. A travelling target (the bump has no pixels
    /// to move: an error).
    pub fn shifted(&self, right: i64, up: i64) -> Result<Target> {
        let Target::Image {
            width,
            height,
            values,
        } = self
        else {
            return Err(invalid(
                "only an image target can be moved (draw the bump as an image)",
            ));
        };
        let (w, h) = (*width as i64, *height as i64);
        let mut out = vec![0.0; values.len()];
        for r in 0..h {
            // rows run from the top: moving up lowers the row index
            let src_r = r + up;
            if !(0..h).contains(&src_r) {
                continue;
            }
            for c in 0..w {
                let src_c = c - right;
                if (0..w).contains(&src_c) {
                    out[(r * w + c) as usize] = values[(src_r * w + src_c) as usize];
                }
            }
        }
        Target::from_pixels(*width, *height, out)
    }

    /// Checks an image's values match its size and are finite (a `Target::Image` built by
    /// hand may not); every design entry point calls this first.
    pub fn validate(&self) -> Result<()> {
        match self {
            Target::Bump => Ok(()),
            Target::Image {
                width,
                height,
                values,
            } => {
                if *width == 0 || *height == 0 || width.checked_mul(*height) != Some(values.len()) {
                    return Err(invalid(format!(
                        "target image must be non-empty with width*height values (got {width} x {height}, {} values)",
                        values.len()
                    )));
                }
                if values.iter().any(|v| !v.is_finite()) {
                    return Err(invalid("target image has non-finite pixel values"));
                }
                Ok(())
            }
        }
    }

    /// A short human-readable name.
    pub fn describe(&self) -> String {
        match self {
            Target::Image { width, height, .. } => format!("image {width}x{height}"),
            Target::Bump => "bump".into(),
        }
    }

    /// The exact squared $L^2$ norm over the membrane.
    pub fn norm_sq(&self, membrane: &Membrane) -> f64 {
        match self {
            Target::Image {
                width,
                height,
                values,
            } => {
                let cell = membrane.length / *width as f64 * membrane.width / *height as f64;
                cell * values.iter().map(|v| v * v).sum::<f64>()
            }
            Target::Bump => bump_norm_sq_1d(membrane.length) * bump_norm_sq_1d(membrane.width),
        }
    }

    /// The value at a point of the membrane.
    pub fn value_at(&self, membrane: &Membrane, x: f64, y: f64) -> f64 {
        match self {
            Target::Image {
                width,
                height,
                values,
            } => pixel_at(*width, *height, values, membrane, x, y),
            Target::Bump => bump_1d(membrane.length, x) * bump_1d(membrane.width, y),
        }
    }

    /// The sine coefficients $t_{mn}$, $m = 1..M_x$, $n = 1..M_y$, exactly.
    pub(crate) fn coefficients(&self, membrane: &Membrane, mx: usize, my: usize) -> Mat<f64> {
        let c = 4.0 / (membrane.length * membrane.width);
        match self {
            Target::Image {
                width,
                height,
                values,
            } => {
                // S^x: width x Mx; S^y: height x My (rows ordered top to bottom).
                let sx = cell_sine_integrals(*width, membrane.length, mx, false);
                let sy = cell_sine_integrals(*height, membrane.width, my, true);
                let v = Mat::from_fn(*height, *width, |r, j| values[r * width + j]);
                let vsx = &v * &sx; // height x Mx
                let mut t = vsx.transpose() * &sy; // Mx x My
                t *= faer::Scale(c);
                t
            }
            Target::Bump => {
                let ix: Vec<f64> = (1..=mx)
                    .map(|m| bump_sine_integral(membrane.length, m))
                    .collect();
                let iy: Vec<f64> = (1..=my)
                    .map(|n| bump_sine_integral(membrane.width, n))
                    .collect();
                Mat::from_fn(mx, my, |i, j| c * ix[i] * iy[j])
            }
        }
    }
}

/// The exact sine coefficients of a target for *any* mode, each in $O(1)$ after one
/// transform of the image.
///
/// With $x_j = j\\,l_x/W$ and $\cos a - \cos b = 2\sin\frac{a+b}{2}\sin\frac{b-a}{2}$,
/// $$\sum_j v_j\int_{x_j}^{x_{j+1}}\sin(k_x x)\\,dx = \frac{G(m)}{k_x},\qquad
///   G(m) = 2\sin\frac{\pi m}{2W}\sum_{j=0}^{W-1} v_j\sin\frac{\pi m(2j+1)}{2W},$$
/// and $G$ is even and $2W$-periodic in $m$: $G(m) = G(\bar m)$ with
/// $\bar m = m \bmod 2W$ folded onto $[0, W]$, $G(0) = 0$. The sums for $\bar m = 1..W$
/// are one DST-II of each row. Doing the same along y (rows counted from the bottom) gives
/// the table $T(\bar m, \bar n)$ from which
/// $$t_{mn} = \frac{4}{l_xl_y}\\,\frac{T(\bar m, \bar n)}{k_xk_y}$$
/// exactly, in $O(WH\log(WH))$ for the table and $O(1)$ per mode.
pub(crate) struct CoefficientTable {
    membrane: Membrane,
    kind: TableKind,
}

enum TableKind {
    /// `table[nbar * (w + 1) + mbar]`.
    Image {
        w: usize,
        h: usize,
        table: Vec<f64>,
    },
    Bump,
}

/// The target's coefficients column by column, without an $M_x\times M_y$ array: from the
/// transform table of an image, the separable closed form of the bump, or a given matrix.
pub(crate) struct ColumnReader<'a> {
    mx: usize,
    my: usize,
    kind: ReaderKind<'a>,
}

enum ReaderKind<'a> {
    Image {
        table: &'a [f64],
        w: usize,
        h: usize,
        /// $(\bar m, l_x/(m\pi))$ per $m$.
        xs: Vec<(usize, f64)>,
        /// $\tfrac{4}{l_xl_y}\\,l_y/\pi$.
        scale: f64,
    },
    Separable {
        cx: Vec<f64>,
        cy: Vec<f64>,
    },
    Dense(&'a Mat<f64>),
}

impl<'a> ColumnReader<'a> {
    /// Reads the columns of a given coefficient matrix.
    pub fn dense(t: &'a Mat<f64>) -> ColumnReader<'a> {
        ColumnReader {
            mx: t.nrows(),
            my: t.ncols(),
            kind: ReaderKind::Dense(t),
        }
    }

    /// $(M_x, M_y)$.
    pub fn shape(&self) -> (usize, usize) {
        (self.mx, self.my)
    }

    /// Writes $t_{m,n+1}$, $m = 1..$`out.len()` ($\le M_x$), into `out` (`n` from 0).
    pub fn column(&self, n: usize, out: &mut [f64]) {
        match &self.kind {
            ReaderKind::Image {
                table,
                w,
                h,
                xs,
                scale,
            } => {
                let row = &table[fold_even(n + 1, *h) * (w + 1)..][..w + 1];
                let cy = scale / (n + 1) as f64;
                for (v, (mb, ix)) in out.iter_mut().zip(xs) {
                    *v = cy * ix * row[*mb];
                }
            }
            ReaderKind::Separable { cx, cy } => {
                for (v, x) in out.iter_mut().zip(cx) {
                    *v = x * cy[n];
                }
            }
            ReaderKind::Dense(t) => {
                let k = out.len();
                out.copy_from_slice(&t.col_as_slice(n)[..k]);
            }
        }
    }
}

/// $m \bmod 2W$ folded onto $[0, W]$.
fn fold_even(m: usize, w: usize) -> usize {
    let r = m % (2 * w);
    if r > w {
        2 * w - r
    } else {
        r
    }
}

/// $G(\bar m)$, $\bar m = 0..len$, of each row (`rows` rows of `len` values), into rows of
/// `len + 1`: a DST-II per row scaled by $2\sin(\pi\bar m/2\\,len)$.
fn folded_sums(data: &[f64], len: usize, rows: usize) -> Vec<f64> {
    let mut buf = data.to_vec();
    crate::transform::rows(&mut buf, len, crate::transform::Kind::Dst2);
    let scale: Vec<f64> = (1..=len)
        .map(|m| 2.0 * (PI * m as f64 / (2.0 * len as f64)).sin())
        .collect();
    let mut out = vec![0.0; rows * (len + 1)];
    for (src, dst) in buf.chunks(len).zip(out.chunks_mut(len + 1)) {
        for ((d, v), s) in dst[1..].iter_mut().zip(src).zip(&scale) {
            *d = v * s;
        }
    }
    out
}

impl CoefficientTable {
    /// Transforms the target once.
    pub fn new(target: &Target, membrane: &Membrane) -> CoefficientTable {
        let kind = match target {
            Target::Bump => TableKind::Bump,
            Target::Image {
                width,
                height,
                values,
            } => {
                let (w, h) = (*width, *height);
                // rows from the bottom (y = 0) up
                let mut bottom_first = Vec::with_capacity(w * h);
                for r in (0..h).rev() {
                    bottom_first.extend_from_slice(&values[r * w..(r + 1) * w]);
                }
                let gx = folded_sums(&bottom_first, w, h); // h rows of w + 1
                drop(bottom_first);
                let gt = crate::transform::transposed(&gx, w + 1, h); // w + 1 rows of h
                drop(gx);
                let t = folded_sums(&gt, h, w + 1); // w + 1 rows of h + 1
                drop(gt);
                let table = crate::transform::transposed(&t, h + 1, w + 1); // h + 1 rows of w + 1
                TableKind::Image { w, h, table }
            }
        };
        CoefficientTable {
            membrane: *membrane,
            kind,
        }
    }

    /// The coefficients $t_{mn}$, $m = 1..M_x$, $n = 1..M_y$, as an $M_x\times M_y$ matrix.
    #[cfg(test)]
    pub fn block(&self, mx: usize, my: usize) -> Mat<f64> {
        let r = self.reader(mx, my);
        let mut out = Mat::<f64>::zeros(mx, my);
        for n in 0..my {
            r.column(n, out.col_as_slice_mut(n));
        }
        out
    }

    /// A reader of the columns $t_{\cdot n}$ ($m = 1..M_x$) for $n = 1..M_y$.
    pub fn reader(&self, mx: usize, my: usize) -> ColumnReader<'_> {
        let (lx, ly) = (self.membrane.length, self.membrane.width);
        let c = 4.0 / (lx * ly);
        let kind = match &self.kind {
            TableKind::Bump => ReaderKind::Separable {
                cx: (1..=mx).map(|m| c * bump_sine_integral(lx, m)).collect(),
                cy: (1..=my).map(|n| bump_sine_integral(ly, n)).collect(),
            },
            TableKind::Image { w, h, table } => ReaderKind::Image {
                table,
                w: *w,
                h: *h,
                xs: (1..=mx)
                    .map(|m| (fold_even(m, *w), lx / (m as f64 * PI)))
                    .collect(),
                scale: c * ly / PI,
            },
        };
        ColumnReader { mx, my, kind }
    }

    /// Bytes the table of an image of `pixels` pixels needs while it is built.
    pub fn bytes_for(pixels_w: usize, pixels_h: usize) -> f64 {
        3.0 * 8.0 * (pixels_w as f64 + 1.0) * (pixels_h as f64 + 1.0)
    }
}

/// $\int_{\text{cell}}\sin(k x)\\,dx$ for `cells` equal cells on $[0, l]$; with `top_first`
/// the cell index runs from the top ($x = l$) down, as image rows do.
///
/// $\cos k a - \cos k b = 2\sin(k\tfrac{a+b}{2})\sin(k\tfrac{h}{2})$, free of cancellation,
/// and with $a = ch$, $h = l/W$, $k = \pi j/l$ both sines are exact table look-ups of
/// multiples of $\pi/(2W)$.
fn cell_sine_integrals(cells: usize, side: f64, modes: usize, top_first: bool) -> Mat<f64> {
    let p = 2 * cells;
    let centre = periodic_sine_table(cells, modes, p, |c| {
        let lo = if top_first { cells - 1 - c } else { c };
        2 * lo + 1
    });
    let half = periodic_sine_table(1, modes, p, |_| 1);
    let scale: Vec<f64> = (0..modes)
        .map(|j| 2.0 * half[(0, j)] * side / ((j + 1) as f64 * std::f64::consts::PI))
        .collect();
    let mut out = centre;
    for (j, sc) in scale.iter().enumerate() {
        for v in out.col_as_slice_mut(j) {
            *v *= sc;
        }
    }
    out
}

/// $(2/l)^6 x^3 (l - x)^3$, peak 1 at $x = l/2$.
fn bump_1d(l: f64, x: f64) -> f64 {
    if !(0.0..=l).contains(&x) {
        return 0.0;
    }
    (2.0 / l).powi(6) * x.powi(3) * (l - x).powi(3)
}

/// $\int_0^l [(2/l)^6 x^3(l-x)^3]^2 dx = (2/l)^{12}\\, l^{13}\\,(6!)^2/13!$.
fn bump_norm_sq_1d(l: f64) -> f64 {
    let beta = 518_400.0 / 6_227_020_800.0; // (6!)^2 / 13!
    (2.0 / l).powi(12) * l.powi(13) * beta
}

/// $\int_0^l (2/l)^6 x^3(l-x)^3 \sin(m\pi x/l)\\,dx$ in closed form.
fn bump_sine_integral(l: f64, m: usize) -> f64 {
    // P(x) = x^3 (l - x)^3 = l^3 x^3 - 3 l^2 x^4 + 3 l x^5 - x^6, as coefficients c[i] x^i.
    let mut p = vec![0.0, 0.0, 0.0, l.powi(3), -3.0 * l * l, 3.0 * l, -1.0];
    let k = m as f64 * std::f64::consts::PI / l;
    let cos_kl = if m % 2 == 0 { 1.0 } else { -1.0 };
    // I(P) = [P(0) - P(l) cos kl]/k - I(P'')/k^2, unrolled.
    let mut total = 0.0;
    let mut factor = 1.0 / k;
    while p.iter().any(|c| *c != 0.0) {
        let p0 = p[0];
        let pl = p.iter().rev().fold(0.0, |acc, c| acc * l + c);
        total += factor * (p0 - pl * cos_kl);
        factor *= -1.0 / (k * k);
        p = second_derivative(&p);
    }
    (2.0 / l).powi(6) * total
}

fn second_derivative(p: &[f64]) -> Vec<f64> {
    (2..p.len()).map(|i| p[i] * (i * (i - 1)) as f64).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bump_sine_integral_matches_quadrature() {
        let l = std::f64::consts::PI;
        for m in [1usize, 2, 3, 7, 20] {
            let n = 20_000;
            let h = l / n as f64;
            // composite Simpson
            let f = |x: f64| bump_1d(l, x) * (m as f64 * x).sin();
            let mut s = f(0.0) + f(l);
            for i in 1..n {
                s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * h);
            }
            s *= h / 3.0;
            let exact = bump_sine_integral(l, m);
            assert!((s - exact).abs() < 1e-12, "m={m}: {s} vs {exact}");
        }
    }

    #[test]
    fn image_coefficients_are_the_exact_integrals_over_pixels() {
        // A 3 x 2 image (width 3, height 2) on a 2.0 x 1.5 membrane; the top row is y in
        // [0.75, 1.5]. t_mn = 4/(lx ly) * sum_pixels v * int sin(kx x) dx * int sin(ky y) dy.
        let m = Membrane {
            length: 2.0,
            width: 1.5,
        };
        let values = vec![0.1, 0.7, -0.3, 1.0, 0.0, 0.5];
        let t = Target::from_pixels(3, 2, values.clone()).expect("image");
        let c = t.coefficients(&m, 5, 4);
        let int_sin = |k: f64, a: f64, b: f64| ((k * a).cos() - (k * b).cos()) / k;
        for mi in 1..=5 {
            for ni in 1..=4 {
                let kx = mi as f64 * std::f64::consts::PI / m.length;
                let ky = ni as f64 * std::f64::consts::PI / m.width;
                let mut s = 0.0;
                for r in 0..2 {
                    for j in 0..3 {
                        let (x0, x1) = (j as f64 * 2.0 / 3.0, (j + 1) as f64 * 2.0 / 3.0);
                        let (y0, y1) = (1.5 - (r + 1) as f64 * 0.75, 1.5 - r as f64 * 0.75);
                        s += values[r * 3 + j] * int_sin(kx, x0, x1) * int_sin(ky, y0, y1);
                    }
                }
                let want = 4.0 / (m.length * m.width) * s;
                assert!((c[(mi - 1, ni - 1)] - want).abs() < 1e-14, "({mi},{ni})");
            }
        }
        let norm: f64 = values.iter().map(|v| v * v).sum::<f64>() * (2.0 / 3.0) * 0.75;
        assert!((t.norm_sq(&m) - norm).abs() < 1e-14);
        // top-left pixel is (x in [0, 2/3], y in [0.75, 1.5])
        assert_eq!(t.value_at(&m, 0.1, 1.4), 0.1);
        assert_eq!(t.value_at(&m, 1.9, 0.1), 0.5);
    }

    #[test]
    fn coefficient_table_equals_the_pixel_integrals_for_every_mode() {
        // Modes far beyond the image's own period (m > 2W) included: the table is exact.
        let m = Membrane {
            length: 2.0,
            width: 1.5,
        };
        for (w, h) in [(3usize, 2usize), (7, 5), (16, 16)] {
            let values: Vec<f64> = (0..w * h)
                .map(|i| ((i * 7919 + 13) % 101) as f64 / 50.0 - 1.0)
                .collect();
            let t = Target::from_pixels(w, h, values).expect("image");
            let (mx, my) = (5 * w + 3, 4 * h + 1);
            let dense = t.coefficients(&m, mx, my);
            let fast = CoefficientTable::new(&t, &m).block(mx, my);
            let scale = dense.norm_max();
            for j in 0..my {
                for i in 0..mx {
                    let d = (dense[(i, j)] - fast[(i, j)]).abs();
                    assert!(d <= 1e-13 * scale, "{w}x{h} ({i},{j}): {d:e}");
                }
            }
        }
        let dense = Target::Bump.coefficients(&m, 9, 7);
        let fast = CoefficientTable::new(&Target::Bump, &m).block(9, 7);
        assert!((&dense - &fast).norm_max() <= 1e-15 * dense.norm_max());
    }

    #[test]
    fn bump_norm_matches_quadrature() {
        let l = 2.5;
        let n = 20_000;
        let h = l / n as f64;
        let f = |x: f64| bump_1d(l, x).powi(2);
        let mut s = f(0.0) + f(l);
        for i in 1..n {
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * h);
        }
        s *= h / 3.0;
        assert!((s - bump_norm_sq_1d(l)).abs() < 1e-12);
    }
}
