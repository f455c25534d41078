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
pub(crate) mod raster;

pub use raster::PixelImage;

use faer::Mat;
use std::path::Path;

use crate::error::{invalid, Error, Result};
use crate::model::basis::{periodic_sine_table, Membrane};
use std::f64::consts::PI;

/// A desired deformation $d(x, y)$ (1 = the full raised height).
#[derive(Clone, Debug, PartialEq)]
pub enum Target {
    /// A piecewise-constant image, row-major with the top row (largest y) first.
    Image(PixelImage),
    /// The paper's analytic bump (eq. 5.4), peak 1 at the centre.
    Bump,
}

/// The index (row-major, top row first) of the pixel of a `width` x `height` image that
/// contains the membrane point `(x, y)`; both sizes at least 1.
pub(crate) fn pixel_index(
    width: usize,
    height: usize,
    membrane: &Membrane,
    x: f64,
    y: f64,
) -> usize {
    let j = ((x / membrane.length * width as f64).floor().max(0.0) as usize).min(width - 1);
    let from_bottom =
        ((y / membrane.width * height as f64).floor().max(0.0) as usize).min(height - 1);
    (height - 1 - from_bottom) * width + j
}

/// The target value $1 - Y$ (or $Y$ when `invert`) of an RGBA pixel with channels in
/// $[0, 1]$, alpha composited onto white.
fn luminance_value(px: [f32; 4], invert: bool) -> f64 {
    let [r, g, b, a] = px.map(|c| f64::from(c).clamp(0.0, 1.0));
    let white = 1.0 - a;
    let lum = 0.2126 * (a * r + white) + 0.7152 * (a * g + white) + 0.0722 * (a * b + white);
    let lum = lum.clamp(0.0, 1.0);
    if invert {
        lum
    } else {
        1.0 - lum
    }
}

/// The target value of every pixel of `img`, in order (through the image crate's own
/// conversion to RGBA floats, as every image is read).
fn converted(img: &image::DynamicImage, invert: bool) -> Vec<f64> {
    img.to_rgba32f()
        .pixels()
        .map(|px| luminance_value(px.0, invert))
        .collect()
}

/// Values converted or transformed at a time when an image is streamed in strips of rows.
const STRIP_VALUES: usize = 1 << 18;

/// An image other than 8/16-bit grey (with or without alpha), converted a strip of rows at
/// a time and held by a table of its distinct values while there are at most 65 536 of
/// them (one `f64` per pixel beyond that).
fn by_palette(img: &image::DynamicImage, invert: bool) -> Result<PixelImage> {
    use std::collections::HashMap;
    let (w, h) = (img.width(), img.height());
    let strip = u32::try_from((STRIP_VALUES / w as usize).max(1)).unwrap_or(u32::MAX);
    let mut levels: Vec<f64> = vec![];
    let mut lookup: HashMap<u64, u16> = HashMap::new();
    let mut index: Vec<u16> = Vec::with_capacity(w as usize * h as usize);
    let mut values: Option<Vec<f64>> = None;
    let mut y0 = 0;
    while y0 < h {
        let rows = strip.min(h - y0);
        let part = converted(&img.crop_imm(0, y0, w, rows), invert);
        if let Some(v) = &mut values {
            v.extend_from_slice(&part);
        } else {
            let mut last: Option<(u64, u16)> = None;
            for v in &part {
                let bits = v.to_bits();
                let k = match last {
                    Some((b, k)) if b == bits => k,
                    _ => match lookup.get(&bits) {
                        Some(&k) => k,
                        None if levels.len() < 65_536 => {
                            let k = levels.len() as u16;
                            levels.push(*v);
                            lookup.insert(bits, k);
                            k
                        }
                        None => break,
                    },
                };
                last = Some((bits, k));
                index.push(k);
            }
            if index.len() < (y0 as usize + rows as usize) * w as usize {
                // more distinct values than a 16-bit index holds: one f64 each
                let mut v: Vec<f64> = index.iter().map(|&k| levels[usize::from(k)]).collect();
                index = vec![];
                v.extend_from_slice(&part[v.len() - y0 as usize * w as usize..]);
                values = Some(v);
            }
        }
        y0 += rows;
    }
    let (w, h) = (w as usize, h as usize);
    match values {
        Some(v) => PixelImage::new(w, h, v),
        None => PixelImage::from_levels16(w, h, levels, index),
    }
}

/// Bytes per pixel that reading an image of this colour type holds beside the decoded
/// pixels: 0 when the decoded grey levels are themselves the index, 2 for a built 16-bit
/// index, 8 at worst (more distinct values than a 16-bit index holds).
fn held_bytes_per_pixel(colour: image::ColorType) -> f64 {
    match colour {
        image::ColorType::L8 | image::ColorType::L16 => 0.0,
        image::ColorType::La8 => 2.0,
        _ => 10.0,
    }
}

/// How to read a target named on the command line, in a scene or from Python.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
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
    /// The header is read first: an image whose decoded pixels and held values would
    /// not fit in the memory available is refused before it is decoded, and the decoder's
    /// own allocation limit is set from the same budget (a decompression bomb cannot pass
    /// it). An 8- or 16-bit grey image is held as its decoded levels, nothing more.
    pub fn from_image_path(path: &Path, invert: bool) -> Result<Target> {
        use image::ImageDecoder;
        let fail = |source: crate::error::Cause| Error::Image {
            path: path.to_path_buf(),
            source,
        };
        let reader = image::ImageReader::open(path)
            .map_err(|e| fail(e.into()))?
            .with_guessed_format()
            .map_err(|e| fail(e.into()))?;
        let format = reader.format();
        let mut decoder = reader.into_decoder().map_err(|e| fail(e.into()))?;
        let (w, h) = decoder.dimensions();
        let pixels = u64::from(w) * u64::from(h);
        let decoded = decoder.total_bytes();
        // a header cannot declare more pixels than its file can hold: raw formats at most
        // 8 pixels a byte (1-bit PBM), compressed ones well under 8192 bytes a byte
        let file_len = std::fs::metadata(path).map_or(0, |m| m.len());
        let raw = matches!(format, Some(image::ImageFormat::Pnm));
        let ratio: u64 = if raw { 8 } else { 8192 };
        if decoded > file_len.saturating_mul(ratio).saturating_add(1 << 20) {
            return Err(fail(crate::error::Cause::from(format!(
                "its header declares {w} x {h} pixels, more than its {file_len} bytes can hold"
            ))));
        }
        let held = held_bytes_per_pixel(decoder.color_type());
        // decoded pixels, what is held beside them and one strip of conversion
        let need = |px: usize| {
            (decoded as f64 / pixels.max(1) as f64 + held) * px as f64 + 8.0 * STRIP_VALUES as f64
        };
        crate::resources::ensure_fits(
            "pixels",
            usize::try_from(pixels).unwrap_or(usize::MAX),
            &need,
            &format!("reading the {w} x {h} image {}", path.display()),
        )?;
        let mut limits = image::Limits::default();
        limits.max_alloc = Some(decoded.saturating_add(decoded / 4).max(1 << 20));
        decoder.set_limits(limits).map_err(|e| fail(e.into()))?;
        let img = image::DynamicImage::from_decoder(decoder).map_err(|e| fail(e.into()))?;
        Target::from_decoded(img, invert)
    }

    /// Converts a decoded image: value $= 1 - Y$ (or $Y$ when `invert`). Grey images are
    /// held as their levels (one byte or two per pixel), others by a table of their
    /// distinct values while there are at most 65 536 of them; no full-size float copy of
    /// the image is made on the way.
    pub fn from_image(img: &image::DynamicImage, invert: bool) -> Result<Target> {
        Target::from_decoded(img.clone(), invert)
    }

    /// [`from_image`](Self::from_image) taking the decoded image, whose grey levels then
    /// become the index without a copy.
    pub fn from_decoded(img: image::DynamicImage, invert: bool) -> Result<Target> {
        use image::{DynamicImage as D, ImageBuffer, Luma, LumaA};
        let (w, h) = (img.width() as usize, img.height() as usize);
        let image = match img {
            D::ImageLuma8(buf) => {
                let all = ImageBuffer::from_fn(256, 1, |x, _| Luma([x as u8]));
                let levels = converted(&D::ImageLuma8(all), invert);
                PixelImage::from_levels8(w, h, levels, buf.into_raw())?
            }
            D::ImageLuma16(buf) => {
                let all = ImageBuffer::from_fn(65_536, 1, |x, _| Luma([x as u16]));
                let levels = converted(&D::ImageLuma16(all), invert);
                PixelImage::from_levels16(w, h, levels, buf.into_raw())?
            }
            D::ImageLumaA8(buf) => {
                // index = grey + 256 * alpha
                let all = ImageBuffer::from_fn(256, 256, |x, y| LumaA([x as u8, y as u8]));
                let levels = converted(&D::ImageLumaA8(all), invert);
                let index: Vec<u16> = buf
                    .as_raw()
                    .chunks_exact(2)
                    .map(|p| u16::from(p[0]) | (u16::from(p[1]) << 8))
                    .collect();
                drop(buf);
                PixelImage::from_levels16(w, h, levels, index)?
            }
            other => by_palette(&other, invert)?,
        };
        Ok(Target::Image(image))
    }

    /// A target from raw pixel values (row-major, top row first).
    pub fn from_pixels(width: usize, height: usize, values: Vec<f64>) -> Result<Target> {
        Ok(Target::Image(PixelImage::new(width, height, values)?))
    }

    /// The image moved by whole pixels, `right` along x and `up` along y; what leaves the
    /// membrane is lost and what enters is 0. A travelling target (the bump has no pixels
    /// to move: an error).
    pub fn shifted(&self, right: i64, up: i64) -> Result<Target> {
        match self {
            Target::Image(img) => Ok(Target::Image(img.shifted(right, up))),
            Target::Bump => Err(invalid(
                "only an image target can be moved (draw the bump as an image)",
            )),
        }
    }

    /// Kept for callers that check a target before a design: an image's size and values
    /// are checked when it is built, so this always holds.
    pub fn validate(&self) -> Result<()> {
        Ok(())
    }

    /// A short human-readable name.
    pub fn describe(&self) -> String {
        match self {
            Target::Image(img) => format!("image {}x{}", img.width(), img.height()),
            Target::Bump => "bump".into(),
        }
    }

    /// The largest |value| of the target (the bump's peak is 1).
    pub fn peak_abs(&self) -> f64 {
        match self {
            Target::Image(img) => img.iter().fold(0.0, |a, v| a.max(v.abs())),
            Target::Bump => 1.0,
        }
    }

    /// Whether some |value| passes `level` (a scan that stops at the first such pixel).
    pub fn exceeds(&self, level: f64) -> bool {
        match self {
            Target::Image(img) => img.iter().any(|v| v.abs() > level),
            Target::Bump => 1.0 > level,
        }
    }

    /// Width over height of an image target (`None` for the bump, drawn on any membrane).
    pub fn aspect(&self) -> Option<f64> {
        match self {
            Target::Image(img) => Some(img.width() as f64 / img.height() as f64),
            Target::Bump => None,
        }
    }

    /// A warning when an image's aspect differs from the membrane's by more than 1 %: it is
    /// stretched to cover the sheet.
    pub fn stretch_warning(&self, membrane: &Membrane) -> Option<String> {
        let a = self.aspect()?;
        let m = membrane.length / membrane.width;
        ((a / m - 1.0).abs() > 0.01).then(|| {
            format!(
                "the target's aspect (width / height {a:.4}) differs from the sheet's ({m:.4}) by {:.1} %: it is stretched to cover the sheet",
                100.0 * (a / m - 1.0).abs()
            )
        })
    }

    /// The exact squared $L^2$ norm over the membrane.
    pub fn norm_sq(&self, membrane: &Membrane) -> f64 {
        match self {
            Target::Image(img) => {
                let cell =
                    membrane.length / img.width() as f64 * membrane.width / img.height() as f64;
                cell * img.sum_sq()
            }
            Target::Bump => bump_norm_sq_1d(membrane.length) * bump_norm_sq_1d(membrane.width),
        }
    }

    /// The value at a point of the membrane.
    pub fn value_at(&self, membrane: &Membrane, x: f64, y: f64) -> f64 {
        match self {
            Target::Image(img) => img.value(pixel_index(img.width(), img.height(), membrane, x, y)),
            Target::Bump => bump_1d(membrane.length, x) * bump_1d(membrane.width, y),
        }
    }

    /// The sine coefficients $t_{mn}$, $m = 1..M_x$, $n = 1..M_y$, exactly.
    pub(crate) fn coefficients(&self, membrane: &Membrane, mx: usize, my: usize) -> Mat<f64> {
        let c = 4.0 / (membrane.length * membrane.width);
        match self {
            Target::Image(img) => {
                let (width, height) = (img.width(), img.height());
                // S^x: width x Mx; S^y: height x My (rows ordered top to bottom).
                let sx = cell_sine_integrals(width, membrane.length, mx, false);
                let sy = cell_sine_integrals(height, membrane.width, my, true);
                // V S^x (height x Mx) a strip of rows at a time: no dense V
                let mut vsx = Mat::<f64>::zeros(height, mx);
                let strip = (STRIP_VALUES / width).clamp(1, height);
                let mut buf = vec![0.0; strip * width];
                for r0 in (0..height).step_by(strip) {
                    let rows = strip.min(height - r0);
                    for r in 0..rows {
                        img.row_into(r0 + r, &mut buf[r * width..(r + 1) * width]);
                    }
                    let v = faer::MatRef::from_row_major_slice(&buf[..rows * width], rows, width);
                    vsx.as_mut().subrows_mut(r0, rows).copy_from(v * &sx);
                }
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
///
/// A design reads no mode past a known count $M$: the table keeps
/// $\bar m \le \min(W, M)$, $\bar n \le \min(H, M)$ only. It is built a strip of rows at
/// a time from the image's own storage, so a large image never has a float copy: the
/// row transforms keep $\min(W, M) + 1$ values of each row, and only those columns are
/// transformed along y.
pub(crate) struct CoefficientTable {
    membrane: Membrane,
    kind: TableKind,
}

enum TableKind {
    /// `table[nbar * (kx + 1) + mbar]`, `mbar <= kx`, `nbar <= ky`.
    Image {
        w: usize,
        h: usize,
        kx: usize,
        ky: usize,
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
        /// Entries per row of `table`.
        stride: usize,
        h: usize,
        /// $(\bar m, l_x/(m\pi))$ per $m$.
        xs: Vec<(usize, f64)>,
        /// $\tfrac{4}{l_xl_y}\\,l_y/\pi$.
        scale: f64,
    },
    /// The bump: $t_{mn} = c_x(m)\,c_y(n)$, with the sides to extend the factors beyond
    /// the block.
    Separable {
        cx: Vec<f64>,
        cy: Vec<f64>,
        lx: f64,
        ly: f64,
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
                stride,
                h,
                xs,
                scale,
            } => {
                let row = &table[fold_even(n + 1, *h) * stride..][..*stride];
                let cy = scale / (n + 1) as f64;
                for (v, (mb, ix)) in out.iter_mut().zip(xs) {
                    *v = cy * ix * row[*mb];
                }
            }
            ReaderKind::Separable { cx, cy, .. } => {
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

impl ColumnReader<'_> {
    /// $\sum t_{mn}^2$ over the modes outside the leading `ux` x `uy` block, summed
    /// directly (no subtraction from $\|t\|^2$) where the target's factors are known beyond
    /// the block (the bump); `None` otherwise.
    ///
    /// With $t_{mn} = c_x(m)c_y(n)$ it is
    /// $\sum_{m\le u_x}c_x^2\sum_{n>u_y}c_y^2 + \sum_{m>u_x}c_x^2\sum_{n}c_y^2$: each
    /// one-axis tail summed term by term until what is left is below $10^{-20}$ of the
    /// axis' energy (the terms decay like $m^{-10}$), and $\sum_n c_y^2 =
    /// \tfrac{l_y}{2}\int b^2$ by Parseval.
    pub fn tail_sq(&self, ux: usize, uy: usize) -> Option<f64> {
        let ReaderKind::Separable { lx, ly, .. } = &self.kind else {
            return None;
        };
        let c = 4.0 / (lx * ly);
        let head = |l: f64, f: f64, upto: usize| -> f64 {
            (1..=upto)
                .map(|m| (f * bump_sine_integral(l, m)).powi(2))
                .sum()
        };
        // a one-axis tail, stopped where what is left (about m v / 9 for terms falling like
        // m^-10) is below 1e-20 of the axis' whole energy: far below any error it is added
        // to, in a few terms past the block
        let tail = |l: f64, f: f64, from: usize| -> f64 {
            let all = f * f * 0.5 * l * bump_norm_sq_1d(l);
            let mut s = 0.0;
            for m in from + 1..from + 1 + (64 * from).max(1 << 16) {
                let v = (f * bump_sine_integral(l, m)).powi(2);
                s += v;
                // (the even terms vanish by the bump's symmetry: judge at the odd ones)
                if m % 2 == 1 && (m as f64) * v <= 1e-20 * all {
                    break;
                }
            }
            s
        };
        let y_all = 0.5 * ly * bump_norm_sq_1d(*ly);
        Some(head(*lx, c, ux) * tail(*ly, 1.0, uy) + tail(*lx, c, ux) * y_all)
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

/// $G(\bar m)$, $\bar m = 0..$`keep`, of each row of `data` (rows of `len` values), into
/// `out` (rows of `keep + 1`): a DST-II per row scaled by $2\sin(\pi\bar m/2\\,len)$.
fn folded_sums(data: &mut [f64], len: usize, keep: usize, out: &mut [f64]) {
    crate::transform::rows(data, len, crate::transform::Kind::Dst2);
    let scale: Vec<f64> = (1..=keep)
        .map(|m| 2.0 * (PI * m as f64 / (2.0 * len as f64)).sin())
        .collect();
    for (src, dst) in data.chunks(len).zip(out.chunks_mut(keep + 1)) {
        dst[0] = 0.0;
        for ((d, v), s) in dst[1..].iter_mut().zip(src).zip(&scale) {
            *d = v * s;
        }
    }
}

impl CoefficientTable {
    /// Transforms the target once, for designs that read no mode past `modes`.
    pub fn new(target: &Target, membrane: &Membrane, modes: usize) -> CoefficientTable {
        match target {
            Target::Bump => CoefficientTable {
                membrane: *membrane,
                kind: TableKind::Bump,
            },
            Target::Image(img) => {
                Self::from_rows(img.width(), img.height(), membrane, modes, &|r, out| {
                    img.row_into(r, out);
                })
            }
        }
    }

    /// The table of a `w` x `h` image whose row `r` (from the top) `fill_row(r, out)`
    /// writes: the image need never be held whole.
    pub fn from_rows(
        w: usize,
        h: usize,
        membrane: &Membrane,
        modes: usize,
        fill_row: &dyn Fn(usize, &mut [f64]),
    ) -> CoefficientTable {
        let (kx, ky) = (w.min(modes.max(1)), h.min(modes.max(1)));
        // x: the rows from the bottom (y = 0) up, a strip at a time
        let strip = (STRIP_VALUES / w).clamp(1, h);
        let mut buf = vec![0.0; strip * w];
        let mut gx = vec![0.0; h * (kx + 1)]; // h rows of kx + 1
        for b0 in (0..h).step_by(strip) {
            let rows = strip.min(h - b0);
            for b in 0..rows {
                fill_row(h - 1 - (b0 + b), &mut buf[b * w..(b + 1) * w]);
            }
            let out = &mut gx[b0 * (kx + 1)..(b0 + rows) * (kx + 1)];
            folded_sums(&mut buf[..rows * w], w, kx, out);
        }
        drop(buf);
        // y: the kept columns only
        let mut gt = crate::transform::transposed(&gx, kx + 1, h); // kx + 1 rows of h
        drop(gx);
        let mut t = vec![0.0; (kx + 1) * (ky + 1)];
        folded_sums(&mut gt, h, ky, &mut t); // kx + 1 rows of ky + 1
        drop(gt);
        let table = crate::transform::transposed(&t, ky + 1, kx + 1); // ky + 1 rows of kx + 1
        let kind = TableKind::Image {
            w,
            h,
            kx,
            ky,
            table,
        };
        CoefficientTable {
            membrane: *membrane,
            kind,
        }
    }

    /// The coefficients $t_{mn}$, $m = 1..M_x$, $n = 1..M_y$, as an $M_x\times M_y$ matrix.
    #[cfg(test)]
    pub fn block(&self, mx: usize, my: usize) -> Mat<f64> {
        let r = self.reader(mx, my).expect("a test table holds every mode");
        let mut out = Mat::<f64>::zeros(mx, my);
        for n in 0..my {
            r.column(n, out.col_as_slice_mut(n));
        }
        out
    }

    /// A reader of the columns $t_{\cdot n}$ ($m = 1..M_x$) for $n = 1..M_y$; refused
    /// past the modes the table was built for.
    pub fn reader(&self, mx: usize, my: usize) -> Result<ColumnReader<'_>> {
        let (lx, ly) = (self.membrane.length, self.membrane.width);
        let c = 4.0 / (lx * ly);
        let kind = match &self.kind {
            TableKind::Bump => ReaderKind::Separable {
                cx: (1..=mx).map(|m| c * bump_sine_integral(lx, m)).collect(),
                cy: (1..=my).map(|n| bump_sine_integral(ly, n)).collect(),
                lx,
                ly,
            },
            TableKind::Image {
                w,
                h,
                kx,
                ky,
                table,
            } => {
                if mx.min(*w) > *kx || my.min(*h) > *ky {
                    return Err(Error::Internal(format!(
                        "the target's coefficient table holds {kx} x {ky} modes; {mx} x {my} were asked"
                    )));
                }
                ReaderKind::Image {
                    table,
                    stride: kx + 1,
                    h: *h,
                    xs: (1..=mx)
                        .map(|m| (fold_even(m, *w), lx / (m as f64 * PI)))
                        .collect(),
                    scale: c * ly / PI,
                }
            }
        };
        Ok(ColumnReader { mx, my, kind })
    }

    /// Bytes the table of a `pixels_w` x `pixels_h` image for `modes` modes needs while it
    /// is built: one strip, the row sums kept and their transpose.
    pub fn bytes_for(pixels_w: usize, pixels_h: usize, modes: usize) -> f64 {
        let kx = pixels_w.min(modes.max(1)) as f64 + 1.0;
        8.0 * (STRIP_VALUES.max(pixels_w) as f64 + 2.0 * kx * (pixels_h as f64 + 1.0))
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
    fn the_bumps_tail_and_its_block_add_up_to_its_norm() {
        // on a rectangle, from a one-mode block up: the block's sum plus the tail summed
        // beyond it is Parseval's |t|^2 / (l_x l_y / 4), to the rounding of the closed-form
        // coefficients themselves (the first, (2/l)^6 l^7/pi^5 (1440/pi^2 - 144), loses two
        // digits to its cancellation: summed to 2e5 terms, one axis' squares differ from
        // Parseval by 2e-14 to 5e-14)
        let m = Membrane {
            length: 2.0,
            width: 1.3,
        };
        let table = CoefficientTable::new(&Target::Bump, &m, 64);
        let whole = Target::Bump.norm_sq(&m) / m.parseval();
        for u in [1usize, 2, 3, 8, 64] {
            let r = table.reader(u, u).unwrap();
            let mut col = vec![0.0; u];
            let mut block = 0.0;
            for n in 0..u {
                r.column(n, &mut col);
                block += col.iter().map(|v| v * v).sum::<f64>();
            }
            let tail = r.tail_sq(u, u).unwrap();
            assert!(tail > 0.0, "u = {u}");
            assert!(
                ((block + tail) / whole - 1.0).abs() < 2e-13,
                "u = {u}: {block} + {tail} against {whole}"
            );
        }
        // an image has no such tail
        let img = Target::from_pixels(2, 2, vec![1.0, 0.0, 0.0, 1.0]).unwrap();
        let t = CoefficientTable::new(&img, &m, 8);
        assert!(t.reader(8, 8).unwrap().tail_sq(8, 8).is_none());
    }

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
    #[expect(
        clippy::float_cmp,
        reason = "a pixel's value is read back, not computed"
    )]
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
            let fast = CoefficientTable::new(&t, &m, usize::MAX).block(mx, my);
            let scale = dense.norm_max();
            for j in 0..my {
                for i in 0..mx {
                    let d = (dense[(i, j)] - fast[(i, j)]).abs();
                    assert!(d <= 1e-13 * scale, "{w}x{h} ({i},{j}): {d:e}");
                }
            }
        }
        let dense = Target::Bump.coefficients(&m, 9, 7);
        let fast = CoefficientTable::new(&Target::Bump, &m, usize::MAX).block(9, 7);
        assert!((&dense - &fast).norm_max() <= 1e-15 * dense.norm_max());
    }

    #[test]
    fn a_table_for_fewer_modes_than_pixels_is_the_full_table_cut() {
        let m = Membrane {
            length: 2.0,
            width: 1.5,
        };
        for (w, h, cap) in [
            (40usize, 30usize, 7usize),
            (33, 17, 16),
            (16, 64, 16),
            (9, 9, 100),
        ] {
            let values: Vec<f64> = (0..w * h)
                .map(|i| ((i * 7919 + 13) % 101) as f64 / 50.0 - 1.0)
                .collect();
            let t = Target::from_pixels(w, h, values).expect("image");
            let full = CoefficientTable::new(&t, &m, usize::MAX).block(cap, cap);
            let cut = CoefficientTable::new(&t, &m, cap);
            let got = cut.block(cap, cap);
            assert!(
                (&full - &got).norm_max() <= 1e-14 * full.norm_max(),
                "{w}x{h} cap {cap}"
            );
            // past the cut the table refuses instead of reading wrong entries
            if cap < w.max(h) {
                assert!(cut.reader(cap + 1, cap + 1).is_err());
            }
        }
    }

    /// The old conversion: every pixel through the image crate's RGBA floats.
    fn per_pixel(img: &image::DynamicImage, invert: bool) -> Vec<f64> {
        converted(img, invert)
    }

    #[test]
    fn every_colour_type_is_held_compactly_with_the_same_values() {
        use image::{DynamicImage as D, ImageBuffer, Luma, LumaA, Rgb, Rgba};
        let (w, h) = (37u32, 23u32);
        let g = |x: u32, y: u32| ((x * 31 + y * 17) % 256) as u8;
        let images = [
            D::ImageLuma8(ImageBuffer::from_fn(w, h, |x, y| Luma([g(x, y)]))),
            D::ImageLuma16(ImageBuffer::from_fn(w, h, |x, y| {
                Luma([u16::from(g(x, y)) * 257 + 3])
            })),
            D::ImageLumaA8(ImageBuffer::from_fn(w, h, |x, y| LumaA([g(x, y), g(y, x)]))),
            D::ImageRgb8(ImageBuffer::from_fn(w, h, |x, y| {
                Rgb([g(x, y), g(y, x), 7])
            })),
            D::ImageRgba8(ImageBuffer::from_fn(w, h, |x, y| {
                Rgba([g(x, y), 9, g(y, x), g(x + 1, y)])
            })),
        ];
        for invert in [false, true] {
            for img in &images {
                let want = per_pixel(img, invert);
                let Target::Image(got) = Target::from_image(img, invert).expect("image") else {
                    unreachable!()
                };
                assert_eq!(got.values(), want, "{:?}", img.color());
                assert!(
                    got.bytes() <= 2 * got.len() + 8 * 65_536,
                    "{:?}",
                    img.color()
                );
            }
        }
        // more distinct values than a 16-bit index holds: held as values, still exact
        let many = D::ImageRgb8(ImageBuffer::from_fn(300, 300, |x, y| {
            Rgb([
                (x % 256) as u8,
                (y % 256) as u8,
                ((x / 256) * 2 + y / 256) as u8,
            ])
        }));
        let Target::Image(got) = Target::from_image(&many, false).expect("image") else {
            unreachable!()
        };
        assert_eq!(got.values(), per_pixel(&many, false));
        assert_eq!(got.bytes(), 8 * got.len());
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
