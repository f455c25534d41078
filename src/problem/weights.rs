//! Weighted and masked targets: regions that matter more, less, or not at all.
//!
//! A weight image $w\ge0$ (read like a target: black = 1, white = 0 = don't care) turns the
//! objective of §5 into
//! $$E_w(a) = \frac{\int w\\,(d - t)^2}{\int w\\,t^2}
//!   = 1 + \frac{1}{c_w}\Big(\underbrace{\int w\\,d^2}\_{a^\top Ha} - 2\underbrace{\int (wt)\\,d}\_{b^\top a}\Big),
//!   \qquad c_w = \int w\\,t^2,$$
//! which is not diagonal in any basis. Its two parts are computed so that the weight is
//! the only approximation:
//! - $\int (wt)\\,d = \tfrac{l_xl_y}{4}\sum_{mn}(wt)\_{mn}d_{mn}$ with the exact sine
//!   coefficients of the pixel image $wt$ (the weight resampled onto the target's pixels):
//!   what the target does where $w = 0$ does not enter at all;
//! - $\int w\\,d^2$ by the midpoint rule on a $G_x\times G_y$ grid whose cells are whole
//!   fractions of the weight's pixels ($G_x = k_xP_x$, [`aligned_nodes`]) and $G > M$. The
//!   weight is then constant on every cell, so the only error is that of the rule on $d^2$
//!   within a cell, $O(h^2)$; and for the $M$-mode deformation
//!   $\sum_i\sin\frac{m\pi(i+\frac12)}{G}\sin\frac{m'\pi(i+\frac12)}{G} = \frac G2\delta_{mm'}$
//!   ($1\le m,m' < G$), so with $w\equiv 1$ the rule is exact and $E_w$ is the unweighted
//!   objective. $d$ on the grid is one 2-D DST-III of its coefficients, and the adjoint one
//!   DST-II.
//!
//! Nodes that do not respect the pixels cost accuracy at every edge of the weight: on the
//! shipped step channel at D = 128 ($M = 2108$, a 280² weight with a don't-care third) the
//! least 7-smooth $G > M$, 2160, put $\int wd^2$ off by $2\cdot10^{-4}$ of itself and the
//! squared weighted error by 1 %; 2240 = 8·280 agrees with 4480 to $10^{-6}$ of $\int wd^2$.
//! The reported `weighted_error_uncertainty` is this rule's error estimated from the next
//! coarser aligned grid: $|E_G - E_{G'}|\\,h_G^2/(h_{G'}^2 - h_G^2)$.
//!
//! **Folding.** Modes beyond $G$ are exact too, folded onto the grid: at the midpoints
//! $\sin\frac{m\pi(i+\frac12)}{G} = \sigma\sin\frac{r\pi(i+\frac12)}{G}$ with $r\in[1, G]$,
//! $m \equiv \pm r \pmod{2G}$, $\sigma = (-1)^{\lfloor m/2G\rfloor}$. The coarser grid of the
//! uncertainty uses it.
//!
//! **Don't-care regions.** Where $w = 0$ nothing bounds the deformation, and patches whose
//! response falls mostly there are nearly free: the problem is ill-posed. So the quadratic
//! part uses $\max(w, \epsilon w_{\max})$ ([`Weight::floor`], $\epsilon = 10^{-3}$ by default):
//! the deformation's own size costs a little everywhere, while the target still enters only
//! through $wt$, so what it does where $w = 0$ still does not matter. With $w\equiv1$ nothing
//! changes. The report gives the weighted error with the true $w$.
//!
//! **Solve** ([`crate::solvers::weighted`]). $Ha = b$ is solved by conjugate gradients preconditioned by the exact
//! unweighted solve $H_1^+$ ($H_1 = \tfrac{l_xl_y}{4}\Phi^\top\operatorname{diag}(K)\Phi$, two
//! transforms, [`crate::problem::spectral`]): $\epsilon H_1\preceq H\preceq H_1$, so CG converges in
//! $O(\epsilon^{-1/2})$ steps whatever the weight. Starting from zero in the range of
//! $H_1^+$, the iterates never enter the gauge.
//!
//! Each CG step on all $M$ modes costs two $G\times G$ transforms with $G > M$ (at D = 128,
//! 2240² nodes). So CG runs on a model $H_s$: the quadrature over $M_s = \min(M, 4D)$ modes
//! (a grid of $G_s > M_s$ aligned nodes), the modes beyond entering unweighted (their own
//! part of $\int d^2$, diagonal in the class basis); $b$ and $c_w$ are exact. The model's
//! answer is then corrected by iterative refinement on the full objective,
//! $$a_{k+1} = a_k + H_s^{-1}(b - Ha_k),$$
//! one product with $H$ per step, and $r_k^\top H_s^{-1}r_k/c_w$ (exactly the decrease of
//! $E_w$ the step brings when $H_s = H$) estimates the gap of $a_k$. The loop stops at the
//! first $a_k$ whose estimated gap is below $10^{-6}$ of $E_w$. At D = 128 on the shipped
//! step channel the model's answer is $1.4\cdot10^{-4}$ above the optimum, one correction
//! brings it to $7\cdot10^{-7}$, and full-M CG from the model's answer needed 29 products
//! for the same. The report gives the CG iterations, corrections, the estimated gap and the
//! relative residual of the full system at the answer.

use faer::Mat;
use serde::Serialize;

use crate::error::{invalid, Result};
use crate::model::aliasing::{analyse, class_norms, col_norm, synthesise};
use crate::model::basis::Membrane;
use crate::model::patches::PatchGrid;
use crate::problem::spectral::SpectralProblem;
use crate::target::{CoefficientTable, Target};
use crate::transform::{rows, Kind};

/// A weight image: row-major, top row first, values $\ge 0$ (1 = counts fully, 0 = don't
/// care).
#[derive(Clone, Debug, PartialEq)]
pub struct Weight {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Weights, row-major with the top row first (finite, non-negative).
    pub values: Vec<f64>,
    /// The least weight the deformation's own size gets, relative to the largest weight
    /// (module docs): $\int\max(w, \epsilon w_{\max})d^2$ in place of $\int wd^2$. Without it a
    /// zero region leaves patches free to grow without bound (at D = 64 with a zero block of
    /// 7 % of the sheet, amplitudes of 10^11 and an objective lost to rounding).
    pub floor: f64,
}

/// The weighted solve keeps at most this many modes per patch and direction (the reported
/// errors use all the design's modes).
pub const WEIGHTED_MODES_PER_PATCH: usize = 4;

/// The problem of the weighted solve's model ([`WeightedObjective::model`]): the modes of
/// `problem` cut to [`WEIGHTED_MODES_PER_PATCH`] per patch and direction, with their count;
/// `None` where that keeps them all (the solve is then on `problem` itself).
pub(crate) fn model_problem<'a>(
    problem: &SpectralProblem<'_>,
    table: &'a CoefficientTable,
) -> Result<(usize, Option<SpectralProblem<'a>>)> {
    let grid = problem.grid;
    let m = problem.kappa.nrows();
    let m_w = m.min(WEIGHTED_MODES_PER_PATCH * grid.nx.max(grid.ny));
    if m_w >= m {
        return Ok((m, None));
    }
    let basis = crate::model::basis::ModalBasis {
        modes_x: m_w,
        modes_y: m_w,
        ..problem.basis
    };
    Ok((
        m_w,
        Some(SpectralProblem::new(&grid, &basis, table.reader(m_w, m_w)?)),
    ))
}

/// The default [`Weight::floor`].
pub const WEIGHT_FLOOR: f64 = 1e-3;

impl Weight {
    /// Reads a weight: an image like a target (black = weight 1, white = weight 0), or an
    /// array file (`.npy`, `.npz`, `.csv`; row 0 at $y = 0$) of non-negative weights.
    pub fn open(spec: &str) -> Result<Weight> {
        if crate::target::arrays::is_array_path(spec) {
            let a = crate::target::arrays::read_array(spec)?.flipped_rows();
            return Weight::from_pixels(a.cols, a.rows, a.values);
        }
        Weight::from_image_path(std::path::Path::new(spec))
    }

    /// Reads an image like a target: black = weight 1, white = weight 0.
    pub fn from_image_path(path: &std::path::Path) -> Result<Weight> {
        match Target::from_image_path(path, false)? {
            Target::Image(img) => Weight::from_pixels(img.width(), img.height(), img.values()),
            Target::Bump => Err(invalid("a weight must be an image")),
        }
    }

    /// The weight with `value` outside its mask: every pixel of weight 0 (white in an
    /// image, the don't-care region) weighs `value` instead, the rest keep theirs (a scalar
    /// weight outside a mask image).
    pub fn outside(self, value: f64) -> Result<Weight> {
        if !(value.is_finite() && value >= 0.0) {
            return Err(invalid(format!(
                "the weight outside the mask must be finite and non-negative, got {value}"
            )));
        }
        let values = self
            .values
            .iter()
            .map(|v| if *v > 0.0 { *v } else { value })
            .collect();
        Ok(Weight { values, ..self })
    }

    /// A weight from raw values (row-major, top row first).
    pub fn from_pixels(width: usize, height: usize, values: Vec<f64>) -> Result<Weight> {
        if width == 0 || height == 0 || values.len() != width * height {
            return Err(invalid(format!(
                "a weight image needs width*height values (got {width} x {height}, {} values)",
                values.len()
            )));
        }
        if values.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(invalid("weights must be finite and non-negative"));
        }
        if values.iter().all(|v| *v == 0.0) {
            return Err(invalid(
                "the weight is zero everywhere: nothing would count",
            ));
        }
        Ok(Weight {
            width,
            height,
            values,
            floor: WEIGHT_FLOOR,
        })
    }

    /// Checks the floor.
    pub fn validate(&self) -> Result<()> {
        if !(self.floor.is_finite() && (1e-8..=1.0).contains(&self.floor)) {
            return Err(invalid(format!(
                "the weight floor must lie in [1e-8, 1] (got {})",
                self.floor
            )));
        }
        Ok(())
    }

    /// The weight over its largest value (the same objective, every value in $[0, 1]$);
    /// no copy when the largest is 1 already (a mask image).
    pub fn normalised(&self) -> std::borrow::Cow<'_, Weight> {
        let max = self.values.iter().copied().fold(0.0, f64::max);
        if !(max.is_finite() && max > 0.0) || max.to_bits() == 1f64.to_bits() {
            return std::borrow::Cow::Borrowed(self);
        }
        std::borrow::Cow::Owned(Weight {
            values: self.values.iter().map(|v| v / max).collect(),
            width: self.width,
            height: self.height,
            floor: self.floor,
        })
    }

    /// The weight at a point of the membrane (the pixel containing it).
    pub fn value_at(&self, membrane: &Membrane, x: f64, y: f64) -> f64 {
        self.values[crate::target::pixel_index(self.width, self.height, membrane, x, y)]
    }
}

/// How the weighted solve went (`report.json`, `weighted`).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct WeightedReport {
    /// $\big(\int w(d-t)^2/\int wt^2\big)^{1/2}$ at the answer.
    pub weighted_rel_l2_error: f64,
    /// The estimated quadrature error of `weighted_rel_l2_error`: the change of the error from
    /// the next coarser pixel-aligned node grid, scaled for the rule's $O(h^2)$ convergence
    /// (`None` when the nodes are the weight's own pixels and no coarser aligned grid exists).
    pub weighted_error_uncertainty: Option<f64>,
    /// The same for the unweighted design (what the weight changed).
    pub unweighted_design_weighted_error: f64,
    /// Conjugate-gradient iterations on the solve's objective, over the first solve and every
    /// correction; `None` when a constrained route answered instead (its account is
    /// `constraints`).
    pub iterations: Option<usize>,
    /// Corrections of the solve's answer by the objective over all $M$ modes (module docs).
    pub refinements: Option<usize>,
    /// $\\|Ha - b\\|/\\|b\\|$ of the objective over all $M$ modes at the answer.
    pub relative_residual: Option<f64>,
    /// The estimated optimality gap of the answer relative to the objective,
    /// $r^\top H_s^{-1}r/(c_wE)$ (the decrease one more correction would bring); the solve stops
    /// once it is below $10^{-6}$.
    pub gap_estimate: Option<f64>,
    /// Modes per direction of the solve ($\min(M, 4D)$; the corrections use all $M$).
    pub solve_modes: usize,
    /// Quadrature nodes $(G_x, G_y)$ of $\int w d^2$ over all $M$ modes, whole multiples of
    /// the weight's pixels.
    pub quadrature_nodes: [usize; 2],
}

/// $E_w$ of the module docs over the modes of a spectral problem.
pub(crate) struct WeightedObjective<'p, 'a> {
    problem: &'p SpectralProblem<'a>,
    grid: PatchGrid,
    /// $(G_x, G_y)$.
    pub nodes: (usize, usize),
    /// $\max(w, \epsilon w_{\max})$ at the nodes times the cell area.
    w: NodeWeight,
    /// $w$ itself there (for the reported error).
    w_true: NodeWeight,
    /// The weight, for the error on another node grid.
    weight: Weight,
    scratch: std::cell::RefCell<Scratch>,
    membrane: Membrane,
    /// $b$ in patch space.
    pub(crate) b: Vec<f64>,
    /// $c_w$.
    pub c: f64,
    /// $\tfrac{l_xl_y}{4}K_{jl}c_js_l$ (the unweighted Hessian's eigenvalues, over all modes).
    h1: Vec<f64>,
    /// The part of `h1` from the modes beyond the quadrature's, when there are any.
    tail: Option<Vec<f64>>,
    /// $\kappa$: as a [`crate::solvers::constrained::Objective`] the unknowns are $x = a/\kappa$
    /// (a scene's scaled slips); 1 for a plain design.
    pub kappa: f64,
}

/// Whether `n` has no prime factor above 7 (fast transforms).
fn smooth(n: usize) -> bool {
    let mut r = n;
    for p in [2, 3, 5, 7] {
        while r % p == 0 {
            r /= p;
        }
    }
    r == 1
}

/// The node count along a side of `pixels` weight pixels for `modes` modes: the least
/// $G = k\cdot\text{pixels} > \text{modes}$ with $k$ free of prime factors above 7 (the
/// weight is then constant on every node's cell, and $G > M$ makes the rule exact for a
/// constant weight); the pixels themselves when there are more of them than modes.
pub(crate) fn aligned_nodes(modes: usize, pixels: usize) -> usize {
    let pixels = pixels.max(1);
    if pixels > modes {
        return pixels;
    }
    // a power of two lies in [lo, 2 lo], so the search ends there
    let lo = modes / pixels + 1;
    let k = (lo..=2 * lo)
        .find(|&k| smooth(k))
        .unwrap_or_else(|| lo.next_power_of_two());
    k * pixels
}

/// Where mode $m\ge1$ lands among $G$ midpoint nodes: $\sin\frac{m\pi(i+\frac12)}{G} =
/// \sigma\sin\frac{r\pi(i+\frac12)}{G}$ with $r\in[1, G]$ and $\sigma = (-1)^{\lfloor m/2G\rfloor}$
/// (none when $m$ is a multiple of $2G$): `(r - 1, sigma)`.
fn fold(m: usize, g: usize) -> Option<(usize, f64)> {
    let (q, s) = (m / (2 * g), m % (2 * g));
    let sign = if q % 2 == 0 { 1.0 } else { -1.0 };
    match s {
        0 => None,
        s if s <= g => Some((s - 1, sign)),
        s => Some((2 * g - s - 1, sign)),
    }
}

/// Folds the coefficients of modes $1..M$ onto the $G$ inputs of a DST-III (rustdct's
/// convention halves its last input, which is mode $G$: doubled here); writes all of `dst`.
fn fold_into(src: &[f64], dst: &mut [f64]) {
    let g = dst.len();
    if src.len() < g {
        dst[..src.len()].copy_from_slice(src);
        dst[src.len()..].fill(0.0);
        return;
    }
    dst.fill(0.0);
    for (mm, v) in src.iter().enumerate() {
        if let Some((r, s)) = fold(mm + 1, g) {
            dst[r] += if r == g - 1 { 2.0 * s } else { s } * v;
        }
    }
}

/// The adjoint of [`fold_into`] after a DST-II.
fn unfold_from(src: &[f64], dst: &mut [f64]) {
    let g = src.len();
    if dst.len() < g {
        dst.copy_from_slice(&src[..dst.len()]);
        return;
    }
    for (mm, v) in dst.iter_mut().enumerate() {
        *v = fold(mm + 1, g).map_or(0.0, |(r, s)| s * src[r]);
    }
}

/// Buffers of the node transforms, reused from product to product (a product at
/// $G = 2240$ would otherwise fault in and zero some 80 MB of fresh pages).
#[derive(Default)]
pub(crate) struct Scratch {
    a: Vec<f64>,
    b: Vec<f64>,
    col: Vec<f64>,
}

/// `n` values whatever they hold.
fn sized(v: &mut Vec<f64>, n: usize) {
    v.resize(n, 0.0);
}

/// $d$ at the $G_x\times G_y$ midpoint nodes into `s.a`, laid out `[i][k]` (x column $i$,
/// then y row $k$), exact for any $G$ (modes beyond $G$ folded, [`fold`]), from the
/// coefficient columns: `column(n, out)` writes $d_{\cdot,n+1}$ ($M_x$ values, mode $m$ at
/// $m - 1$, into `out`, at least $M_x$ long, zeroing nothing beyond) and says whether it is
/// non-zero.
fn nodes_into(
    (mx, my): (usize, usize),
    (gx, gy): (usize, usize),
    s: &mut Scratch,
    mut column: impl FnMut(usize, &mut [f64]) -> bool,
) {
    sized(&mut s.a, my * gx);
    sized(&mut s.col, mx);
    for n in 0..my {
        let row = &mut s.a[n * gx..(n + 1) * gx];
        if mx < gx {
            // no folding: straight into the row
            if column(n, &mut row[..mx]) {
                row[mx..].fill(0.0);
            } else {
                row.fill(0.0);
            }
        } else if column(n, &mut s.col) {
            fold_into(&s.col, row);
        } else {
            row.fill(0.0);
        }
    }
    rows(&mut s.a, gx, Kind::Dst3); // [n][i]
    sized(&mut s.b, gx * my);
    transpose::transpose(&s.a, &mut s.b, gx, my); // [i][n]
    sized(&mut s.a, gx * gy);
    for i in 0..gx {
        fold_into(&s.b[i * my..(i + 1) * my], &mut s.a[i * gy..(i + 1) * gy]);
    }
    rows(&mut s.a, gy, Kind::Dst3); // [i][k]
}

/// The adjoint of [`nodes_into`]: from values at the nodes in `s.a` (`[i][k]`), hands every
/// coefficient column $n$ ($M_x$ values) to `column(n, values)`.
fn adjoint_from(
    (mx, my): (usize, usize),
    (gx, gy): (usize, usize),
    s: &mut Scratch,
    mut column: impl FnMut(usize, &[f64]),
) {
    rows(&mut s.a[..gx * gy], gy, Kind::Dst2); // [i][n folded]
    sized(&mut s.b, gx * my);
    for i in 0..gx {
        unfold_from(&s.a[i * gy..(i + 1) * gy], &mut s.b[i * my..(i + 1) * my]);
    }
    sized(&mut s.a, my * gx);
    transpose::transpose(&s.b, &mut s.a, my, gx); // [n][i]
    rows(&mut s.a, gx, Kind::Dst2); // [n][m folded]
    sized(&mut s.col, mx);
    for n in 0..my {
        let row = &s.a[n * gx..(n + 1) * gx];
        if mx < gx {
            column(n, &row[..mx]);
        } else {
            unfold_from(row, &mut s.col);
            column(n, &s.col);
        }
    }
}

/// $d$ at the nodes, `[i][k]`, from its coefficients (`d[(m - 1, n - 1)]` for mode
/// $(m, n)$).
#[cfg(test)]
fn to_nodes(d: &Mat<f64>, gx: usize, gy: usize) -> Vec<f64> {
    let mut s = Scratch::default();
    nodes_into((d.nrows(), d.ncols()), (gx, gy), &mut s, |n, out| {
        out[..d.nrows()].copy_from_slice(d.col_as_slice(n));
        true
    });
    s.a.truncate(gx * gy);
    s.a
}

/// The adjoint of [`to_nodes`].
#[cfg(test)]
fn adjoint_nodes(v: &[f64], gx: usize, gy: usize, mx: usize, my: usize) -> Mat<f64> {
    let mut s = Scratch {
        a: v.to_vec(),
        ..Scratch::default()
    };
    let mut out = Mat::<f64>::zeros(mx, my);
    adjoint_from((mx, my), (gx, gy), &mut s, |n, col| {
        out.col_as_slice_mut(n).copy_from_slice(col);
    });
    out
}

/// A weight on the nodes of a $G_x\times G_y$ grid without an array of that size: the pixel
/// of every node column and row, and per-pixel values (times the cell area) laid out
/// `[column][row]` for the `[i][k]` order of the nodes.
struct NodeWeight {
    /// Pixel column of node column $i$.
    cols: Vec<usize>,
    /// Pixel row (of the transposed image, from the top) of node row $k$.
    rows: Vec<usize>,
    /// Pixel rows of the image.
    ph: usize,
    /// $w$ times the cell area, `[pixel column][pixel row from the top]`.
    values: Vec<f64>,
}

impl NodeWeight {
    /// The weight at the midpoints (the pixel holding $(i + \frac12)/G_x$:
    /// $\lfloor(2i + 1)P/2G\rfloor$), floored at `floor` times the largest weight.
    fn new(weight: &Weight, membrane: &Membrane, (gx, gy): (usize, usize), floor: f64) -> Self {
        let cell = membrane.length * membrane.width / (gx * gy) as f64;
        let (pw, ph) = (weight.width, weight.height);
        let wmax = weight.values.iter().copied().fold(0.0, f64::max);
        let cols = (0..gx)
            .map(|i| ((2 * i + 1) * pw / (2 * gx)).min(pw - 1))
            .collect();
        let rows = (0..gy)
            .map(|k| ph - 1 - ((2 * k + 1) * ph / (2 * gy)).min(ph - 1))
            .collect();
        let mut values = vec![0.0; pw * ph];
        for r in 0..ph {
            for c in 0..pw {
                values[c * ph + r] = weight.values[r * pw + c].max(floor * wmax) * cell;
            }
        }
        NodeWeight {
            cols,
            rows,
            ph,
            values,
        }
    }

    /// Multiplies node values `[i][k]` by the weight.
    fn scale(&self, v: &mut [f64]) {
        let gy = self.rows.len();
        for (i, c) in self.cols.iter().enumerate() {
            let col = &self.values[c * self.ph..(c + 1) * self.ph];
            for (x, r) in v[i * gy..(i + 1) * gy].iter_mut().zip(&self.rows) {
                *x *= col[*r];
            }
        }
    }

    /// $\sum w d^2$ over node values `[i][k]`.
    fn weighted_square_sum(&self, v: &[f64]) -> f64 {
        let gy = self.rows.len();
        let mut sum = 0.0;
        for (i, c) in self.cols.iter().enumerate() {
            let col = &self.values[c * self.ph..(c + 1) * self.ph];
            sum += v[i * gy..(i + 1) * gy]
                .iter()
                .zip(&self.rows)
                .map(|(d, r)| col[*r] * d * d)
                .sum::<f64>();
        }
        sum
    }
}

/// $\tfrac{l_xl_y}{4}K_{jl}c_js_l$ over the modes of `problem`, 0 in the gauge.
fn eigenvalues(problem: &SpectralProblem, parseval: f64) -> Vec<f64> {
    let h = problem.sums.denom_scaled(problem.grid.nx, parseval);
    let cs = class_norms(&problem.grid);
    h.iter().zip(&cs).map(|(a, b)| a * b).collect()
}

impl<'p, 'a> WeightedObjective<'p, 'a> {
    /// $E_w$ over the modes of `problem`, with the quadrature over all of them.
    pub fn new(
        problem: &'p SpectralProblem<'a>,
        target: &Target,
        weight: &Weight,
        membrane: &Membrane,
    ) -> Result<WeightedObjective<'p, 'a>> {
        let grid = problem.grid;
        weight.validate()?;
        // the objective is the same for every multiple of the weight: it is solved for the
        // weight over its largest value, so that no absolute tolerance sees the scale
        let weight = &*weight.normalised();
        // wt on the target's pixels (the bump sampled on the weight's)
        // rows of the target's pixels (the bump sampled on the weight's) and of the weight
        // at their centres: w t is transformed a strip of rows at a time, never held whole
        let (pw, ph) = match target {
            Target::Image(img) => (img.width(), img.height()),
            Target::Bump => (weight.width, weight.height),
        };
        let x_of = |c: usize| membrane.length * (c as f64 + 0.5) / pw as f64;
        let y_of = |r: usize| membrane.width * (ph as f64 - r as f64 - 0.5) / ph as f64;
        let target_row = |r: usize, out: &mut [f64]| match target {
            Target::Image(img) => img.row_into(r, out),
            Target::Bump => {
                for (c, v) in out.iter_mut().enumerate() {
                    *v = target.value_at(membrane, x_of(c), y_of(r));
                }
            }
        };
        let weight_row = |r: usize, out: &mut [f64]| {
            for (c, v) in out.iter_mut().enumerate() {
                *v = weight.value_at(membrane, x_of(c), y_of(r));
            }
        };
        let pcell = membrane.length * membrane.width / (pw * ph) as f64;
        let (mut trow, mut wrow) = (vec![0.0; pw], vec![0.0; pw]);
        let mut c = 0.0;
        for r in 0..ph {
            target_row(r, &mut trow);
            weight_row(r, &mut wrow);
            c += wrow.iter().zip(&trow).map(|(a, t)| a * t * t).sum::<f64>();
        }
        let c = pcell * c;
        if c.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(invalid(
                "the target is zero wherever the weight is not: nothing to design",
            ));
        }
        let (mx, my) = (problem.kappa.nrows(), problem.kappa.ncols());
        let table = CoefficientTable::from_rows(pw, ph, membrane, mx.max(my), &|r, out| {
            target_row(r, out);
            let mut wr = vec![0.0; out.len()];
            weight_row(r, &mut wr);
            for (v, w) in out.iter_mut().zip(&wr) {
                *v *= w;
            }
        });
        let reader = table.reader(mx, my)?;
        let wp = membrane.parseval();
        let mut gathered = vec![0.0; grid.len()];
        let mut col = vec![0.0; mx];
        for n in 0..my {
            reader.column(n, &mut col);
            problem.gather_column(n, &col, &mut gathered);
        }
        problem.gather_gauge(&mut gathered);
        let cs = class_norms(&grid);
        let bhat: Vec<f64> = gathered.iter().zip(&cs).map(|(v, s)| wp * v * s).collect();
        let b = synthesise(&grid, &bhat); // Phi^T v = synthesise(cs v)
        let h1 = eigenvalues(problem, wp);
        WeightedObjective::over(problem, weight, membrane, b, c, h1, None)
    }

    /// The same objective with the quadrature over the modes of `small` only (a problem of
    /// the same grid over fewer modes); the modes beyond enter unweighted (module docs).
    pub fn model<'q, 'b>(
        &self,
        small: &'q SpectralProblem<'b>,
    ) -> Result<WeightedObjective<'q, 'b>> {
        let low = eigenvalues(small, self.membrane.parseval());
        let tail: Vec<f64> = self
            .h1
            .iter()
            .zip(&low)
            .map(|(a, b)| (a - b).max(0.0))
            .collect();
        WeightedObjective::over(
            small,
            &self.weight,
            &self.membrane,
            self.b.clone(),
            self.c,
            self.h1.clone(),
            Some(tail),
        )
    }

    fn over<'q, 'b>(
        problem: &'q SpectralProblem<'b>,
        weight: &Weight,
        membrane: &Membrane,
        b: Vec<f64>,
        c: f64,
        h1: Vec<f64>,
        tail: Option<Vec<f64>>,
    ) -> Result<WeightedObjective<'q, 'b>> {
        let (mx, my) = (problem.kappa.nrows(), problem.kappa.ncols());
        let (gx, gy) = (
            aligned_nodes(mx, weight.width),
            aligned_nodes(my, weight.height),
        );
        let per = |mm: usize| {
            let s = mm as f64 / mx.max(my).max(1) as f64;
            // two transform buffers of G_x G_y values
            8.0 * 2.0 * gx as f64 * gy as f64 * s * s
        };
        crate::resources::ensure_fits("modes", mx.max(my), &per, "the weighted design")?;
        let w_true = NodeWeight::new(weight, membrane, (gx, gy), 0.0);
        let w = NodeWeight::new(weight, membrane, (gx, gy), weight.floor);
        let n = gx * gy;
        let big = n.max(my * gx).max(gx * my);
        let scratch = Scratch {
            a: Vec::with_capacity(big),
            b: Vec::with_capacity(big),
            col: Vec::with_capacity(mx),
        };
        Ok(WeightedObjective {
            kappa: 1.0,
            tail,
            problem,
            grid: problem.grid,
            nodes: (gx, gy),
            w,
            w_true,
            weight: weight.clone(),
            scratch: std::cell::RefCell::new(scratch),
            membrane: *membrane,
            b,
            c,
            h1,
        })
    }

    /// The patch grid.
    pub fn grid(&self) -> &PatchGrid {
        &self.grid
    }

    /// The eigenvalues of the unweighted Hessian $H_1$ over all modes (the
    /// [`crate::problem::operator`] layout).
    pub fn unweighted_eigenvalues(&self) -> &[f64] {
        &self.h1
    }

    /// Number of patches.
    pub fn patches(&self) -> usize {
        self.grid.len()
    }

    /// $q = -2b/c_w$.
    pub fn linear_term(&self) -> Vec<f64> {
        self.b.iter().map(|v| -2.0 * v / self.c).collect()
    }

    /// $d(a)$ at `nodes` into `s.a`; returns $\hat a$.
    fn deformation_into(&self, a: &[f64], nodes: (usize, usize), s: &mut Scratch) -> Vec<f64> {
        let ahat = analyse(&self.grid, a);
        let mut row = (Vec::new(), usize::MAX);
        let modes = (self.problem.kappa.nrows(), self.problem.kappa.ncols());
        nodes_into(modes, nodes, s, |n, out| {
            self.problem.spread_column(&ahat, n, &mut row, out)
        });
        ahat
    }

    /// $Ha$ from $d(a)$ at the nodes in `s.a` (and $\hat a$).
    fn apply_nodes(&self, s: &mut Scratch, ahat: &[f64]) -> Vec<f64> {
        self.w.scale(&mut s.a[..self.nodes.0 * self.nodes.1]);
        let modes = (self.problem.kappa.nrows(), self.problem.kappa.ncols());
        let mut ghat = vec![0.0; self.grid.len()];
        adjoint_from(modes, self.nodes, s, |n, col| {
            self.problem.gather_column(n, col, &mut ghat);
        });
        self.problem.gather_gauge(&mut ghat);
        let (dx, dy) = (self.grid.nx, self.grid.ny);
        let scaled: Vec<f64> = ghat
            .iter()
            .enumerate()
            .map(|(i, v)| v * col_norm(i % dx, dx, i / dx + 1, dy))
            .zip(ahat)
            .zip(self.tail.iter().flatten().chain(std::iter::repeat(&0.0)))
            .map(|((v, a), t)| v + t * a)
            .collect();
        synthesise(&self.grid, &scaled)
    }

    /// $Ha$: the Hessian of $\int\max(w,\epsilon w_{\max})d(a)^2$ times $a$.
    pub fn apply(&self, a: &[f64]) -> Vec<f64> {
        let mut s = self.scratch.borrow_mut();
        let ahat = self.deformation_into(a, self.nodes, &mut s);
        self.apply_nodes(&mut s, &ahat)
    }

    /// $Ha$ and $E_w(a)$ with the true weight, from one evaluation at the nodes.
    pub(crate) fn apply_and_error(&self, a: &[f64]) -> (Vec<f64>, f64) {
        let mut s = self.scratch.borrow_mut();
        let ahat = self.deformation_into(a, self.nodes, &mut s);
        let e = self.error_from_nodes(a, &s.a, &self.w_true);
        (self.apply_nodes(&mut s, &ahat), e)
    }

    fn error_from_nodes(&self, a: &[f64], v: &[f64], w: &NodeWeight) -> f64 {
        let wdd = w.weighted_square_sum(v);
        let ba: f64 = a.iter().zip(&self.b).map(|(x, y)| x * y).sum();
        1.0 + (wdd - 2.0 * ba) / self.c
    }

    /// $H_1^+r$: the unweighted solve.
    pub(crate) fn precondition(&self, r: &[f64]) -> Vec<f64> {
        let rh = analyse(&self.grid, r);
        let v: Vec<f64> = rh
            .iter()
            .zip(&self.h1)
            .map(|(x, h)| if *h > 0.0 { x / h } else { 0.0 })
            .collect();
        synthesise(&self.grid, &v)
    }

    /// $E_w(a)$ with the true weight (what the report gives): one transform to the nodes.
    pub fn weighted_error_sq(&self, a: &[f64]) -> f64 {
        let mut s = self.scratch.borrow_mut();
        self.deformation_into(a, self.nodes, &mut s);
        self.error_from_nodes(a, &s.a, &self.w_true)
    }

    /// $E_w(a)$ with the true weight on the next coarser pixel-aligned node grid (half the
    /// nodes per pixel, or fewer), with its node counts; `None` with one node per pixel.
    fn weighted_error_sq_coarser(&self, a: &[f64]) -> Option<(f64, (usize, usize))> {
        let (gx, gy) = self.nodes;
        let (kx, ky) = (gx / self.weight.width, gy / self.weight.height);
        if kx < 2 || ky < 2 {
            return None;
        }
        let coarse = (self.weight.width * (kx / 2), self.weight.height * (ky / 2));
        let mut s = self.scratch.borrow_mut();
        self.deformation_into(a, coarse, &mut s);
        let w = NodeWeight::new(&self.weight, &self.membrane, coarse, 0.0);
        Some((self.error_from_nodes(a, &s.a, &w), coarse))
    }

    /// The estimated quadrature error of $\sqrt{E_w}$ at `a` given $E_w(a)$ on this
    /// objective's nodes: $|E_G - E_{G'}|\\,h_G^2/(h_{G'}^2 - h_G^2)$, halved for the root.
    pub fn error_uncertainty(&self, a: &[f64], error_sq: f64) -> Option<f64> {
        let (coarse, (cx, cy)) = self.weighted_error_sq_coarser(a)?;
        let (gx, gy) = self.nodes;
        // h^2 of the finer over the difference of the squares, per direction averaged
        let h2 = |g: usize| 1.0 / (g as f64).powi(2);
        let ratio = (h2(gx) + h2(gy)) / ((h2(cx) + h2(cy)) - (h2(gx) + h2(gy)));
        let de = (error_sq - coarse).abs() * ratio;
        Some(de / (2.0 * error_sq.max(f64::MIN_POSITIVE).sqrt()))
    }

    /// The solved objective (the floored weight in the quadratic part).
    pub fn objective(&self, a: &[f64]) -> f64 {
        let ha = self.apply(a);
        let aha: f64 = a.iter().zip(&ha).map(|(x, y)| x * y).sum();
        let ba: f64 = a.iter().zip(&self.b).map(|(x, y)| x * y).sum();
        1.0 + (aha - 2.0 * ba) / self.c
    }

    /// The dense $P = 2H/c_w$, column by column.
    pub fn dense(&self) -> Mat<f64> {
        let n = self.grid.len();
        let mut p = Mat::<f64>::zeros(n, n);
        let mut e = vec![0.0; n];
        for j in 0..n {
            e[j] = 1.0;
            let col = self.apply(&e);
            e[j] = 0.0;
            for (i, v) in col.iter().enumerate() {
                p[(i, j)] = 2.0 * v / self.c;
            }
        }
        // symmetric to rounding: take the mean
        for j in 0..n {
            for i in 0..j {
                let v = 0.5 * (p[(i, j)] + p[(j, i)]);
                p[(i, j)] = v;
                p[(j, i)] = v;
            }
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{design, DesignSettings, Modes};
    use crate::model::basis::ModalBasis;

    fn step_channel() -> Target {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel.png");
        Target::from_image_path(&p, false).unwrap()
    }

    /// A w x h weight: 1, with `zero` (x0, x1, y0, y1 in pixel columns / rows from the top)
    /// set to 0 and everything left of column `lo_col` set to 0.25.
    fn mask(w: usize, h: usize, zero: (usize, usize, usize, usize)) -> Weight {
        let v = (0..w * h)
            .map(|i| {
                let (r, c) = (i / w, i % w);
                if (zero.0..zero.1).contains(&c) && (zero.2..zero.3).contains(&r) {
                    0.0
                } else if c < w / 5 {
                    0.25
                } else {
                    1.0
                }
            })
            .collect();
        Weight::from_pixels(w, h, v).unwrap()
    }

    /// $d$ at the midpoints by its sine series, `[i][k]`.
    fn direct_nodes(d: &Mat<f64>, gx: usize, gy: usize) -> Vec<f64> {
        let pi = std::f64::consts::PI;
        let mut out = vec![0.0; gx * gy];
        for k in 0..gy {
            let y = (k as f64 + 0.5) / gy as f64;
            for i in 0..gx {
                let x = (i as f64 + 0.5) / gx as f64;
                let mut v = 0.0;
                for n in 0..d.ncols() {
                    for m in 0..d.nrows() {
                        v += d[(m, n)]
                            * ((m + 1) as f64 * pi * x).sin()
                            * ((n + 1) as f64 * pi * y).sin();
                    }
                }
                out[i * gy + k] = v;
            }
        }
        out
    }

    #[test]
    fn nodes_are_the_sine_series_at_the_midpoints_with_modes_beyond_the_grid_folded() {
        // more modes than nodes (folded, including mode G and multiples of 2G), fewer, equal,
        // and unequal sides; and the adjoint is the transpose
        for (mx, my, gx, gy) in [(23, 17, 7, 5), (6, 4, 9, 11), (8, 8, 8, 8), (40, 9, 12, 20)] {
            let d = Mat::from_fn(mx, my, |m, n| {
                (((m * 31 + n * 17) % 13) as f64 - 6.0) / (1.0 + (m + n) as f64)
            });
            let (got, want) = (to_nodes(&d, gx, gy), direct_nodes(&d, gx, gy));
            let scale = want.iter().map(|v| v.abs()).fold(0.0, f64::max);
            for (a, b) in got.iter().zip(&want) {
                assert!(
                    (a - b).abs() < 1e-12 * scale,
                    "{mx}x{my} on {gx}x{gy}: {a} vs {b}"
                );
            }
            let v: Vec<f64> = (0..gx * gy).map(|i| ((i * 7) % 11) as f64 - 5.0).collect();
            let back = adjoint_nodes(&v, gx, gy, mx, my);
            let lhs: f64 = got.iter().zip(&v).map(|(a, b)| a * b).sum();
            let rhs: f64 = (0..my)
                .flat_map(|n| (0..mx).map(move |m| (m, n)))
                .map(|(m, n)| d[(m, n)] * back[(m, n)])
                .sum();
            assert!(
                (lhs - rhs).abs() < 1e-11 * lhs.abs().max(1.0),
                "{lhs} vs {rhs}"
            );
        }
    }

    #[test]
    #[expect(
        clippy::float_cmp,
        reason = "the node values are copies of the pixel values times one cell"
    )]
    fn nodes_are_whole_multiples_of_the_pixels_and_exceed_the_modes() {
        for (m, p, want) in [
            (2108, 280, 2240),
            (512, 280, 560),
            (40, 1, 42),
            (100, 300, 300),
        ] {
            assert_eq!(aligned_nodes(m, p), want, "{m} modes, {p} pixels");
        }
        for m in 1..300 {
            for p in [1usize, 3, 7, 11, 64, 280] {
                let g = aligned_nodes(m, p);
                assert!(g % p == 0 && (g > m || g == p), "{m} {p} -> {g}");
            }
        }
        // every node's cell lies in one pixel: the weight is exact on the cells
        let w = Weight::from_pixels(3, 2, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        let membrane = Membrane::default();
        let (gx, gy) = (aligned_nodes(10, 3), aligned_nodes(10, 2));
        let at = NodeWeight::new(&w, &membrane, (gx, gy), 0.0);
        let cell = membrane.length * membrane.width / (gx * gy) as f64;
        let (kx, ky) = (gx / 3, gy / 2);
        let mut ones = vec![0.0; gx * gy];
        for i in 0..gx {
            for k in 0..gy {
                // rows of the image from the top, nodes from y = 0
                let px = w.values[(1 - k / ky) * 3 + i / kx];
                let mut v = vec![0.0; gx * gy];
                v[i * gy + k] = 1.0;
                at.scale(&mut v);
                assert_eq!(v[i * gy + k], px * cell);
                ones[i * gy + k] = 1.0;
            }
        }
        let total: f64 = w.values.iter().sum::<f64>() * (kx * ky) as f64 * cell;
        assert!((at.weighted_square_sum(&ones) - total).abs() < 1e-12 * total);
        // the floor: at least that share of the largest weight
        let floored = NodeWeight::new(&w, &membrane, (gx, gy), 0.1);
        let mut v = vec![1.0; gx * gy];
        floored.scale(&mut v);
        assert!(v.iter().all(|x| *x >= 0.5 * cell - 1e-15));
    }

    #[test]
    fn midpoint_rule_is_exact_for_the_m_mode_deformation() {
        // with w = 1 the weighted objective is the unweighted one: the quadratic parts agree
        let t = step_channel();
        let grid = PatchGrid::square(6);
        let membrane = Membrane::default();
        let m = 40;
        let basis = ModalBasis::square(membrane, m, 0.0, None);
        let table = CoefficientTable::new(&t, &membrane, usize::MAX);
        let p = SpectralProblem::new(&grid, &basis, table.reader(m, m).unwrap());
        let ones = Weight::from_pixels(3, 2, vec![1.0; 6]).unwrap();
        let wo = WeightedObjective::new(&p, &t, &ones, &membrane).unwrap();
        let op = crate::problem::operator::SpectralQuadratic::new(
            &grid,
            &p.sums,
            membrane.parseval(),
            t.norm_sq(&membrane),
            1.0,
        );
        assert!((wo.c - t.norm_sq(&membrane)).abs() < 1e-12 * wo.c);
        for seed in 0..4usize {
            let a: Vec<f64> = (0..36)
                .map(|i| (((i + 7 * seed) * 37 % 23) as f64 / 11.0) - 1.0)
                .collect();
            let (e1, e2) = (wo.objective(&a), op.objective(&a));
            assert!((e1 - e2).abs() < 1e-11 * e2.abs().max(1.0), "{e1} vs {e2}");
        }
    }

    #[test]
    fn all_ones_is_the_unweighted_design_and_a_zero_region_ignores_the_target() {
        let t = step_channel();
        // fixed modes: auto would choose them from the target, which changes below
        let base = DesignSettings {
            grid: PatchGrid::square(16),
            modes: Modes::Fixed(128),
            ..DesignSettings::default()
        };
        let plain = design(&t, &base).unwrap();
        let ones = DesignSettings {
            weight: Some(Weight::from_pixels(1, 1, vec![1.0]).unwrap()),
            ..base.clone()
        };
        let w1 = design(&t, &ones).unwrap();
        let scale = plain.amplitudes.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for (a, b) in w1.amplitudes.iter().zip(&plain.amplitudes) {
            assert!((a - b).abs() <= 1e-9 * scale, "{a} vs {b}");
        }
        let wr = w1.report.weighted.as_ref().unwrap();
        assert!((wr.weighted_rel_l2_error - plain.report.rel_l2_error).abs() < 1e-8);
        // a zero region: what the target does there does not move the design
        let Target::Image(img) = &t else {
            unreachable!()
        };
        let (w, h) = (img.width(), img.height());
        let values = img.values();
        let zero = (w / 2, w / 2 + w / 4, h / 4, h / 2);
        let masked = DesignSettings {
            weight: Some(mask(w, h, zero)),
            ..base.clone()
        };
        let a = design(&t, &masked).unwrap();
        let mut changed = values.clone();
        for r in zero.2..zero.3 {
            for c in zero.0..zero.1 {
                changed[r * w + c] = 1.0 - changed[r * w + c] + 0.3;
            }
        }
        let t2 = Target::from_pixels(w, h, changed).unwrap();
        let b = design(&t2, &masked).unwrap();
        let scale = a.amplitudes.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let diff = a
            .amplitudes
            .iter()
            .zip(&b.amplitudes)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(diff <= 1e-8 * scale, "moved by {diff:e} of {scale:e}");
        // and the weight pays off where it counts
        let wa = a.report.weighted.as_ref().unwrap();
        assert!(wa.weighted_rel_l2_error < wa.unweighted_design_weighted_error);
        assert!(wa.iterations.is_some_and(|i| i > 0), "{wa:?}");
    }

    #[test]
    fn a_weighted_design_at_d64_agrees_with_a_dense_weighted_solve() {
        use faer::linalg::solvers::Solve;
        let t = step_channel();
        let Target::Image(img) = &t else {
            unreachable!()
        };
        let (w, h) = (img.width(), img.height());
        let weight = mask(w, h, (w / 2, w / 2 + w / 5, h / 3, h / 2));
        let d = 64;
        let m = 2 * d;
        let s = DesignSettings {
            grid: PatchGrid::square(d),
            modes: Modes::Fixed(m),
            weight: Some(weight.clone()),
            ..DesignSettings::default()
        };
        let got = design(&t, &s).unwrap();
        let wr = got.report.weighted.clone().unwrap();
        // the same objective, dense: P = 2H/c from the operator column by column, the gauge
        // (one constant per x-row) filled with the identity so Cholesky applies
        let membrane = Membrane::default();
        let basis = ModalBasis::square(membrane, m, 0.0, None);
        let table = CoefficientTable::new(&t, &membrane, usize::MAX);
        let p = SpectralProblem::new(&s.grid, &basis, table.reader(m, m).unwrap());
        let wo = WeightedObjective::new(&p, &t, &weight, &membrane).unwrap();
        // P is numerically singular at D = 64 (the unweighted condition alone is ~1e15), so
        // the dense matrix is formed in the basis that whitens the unweighted Hessian:
        // y = diag(sqrt h1) U a with U the orthonormal DCT-II x DST-II, gauge left out;
        // M = diag(h1^-1/2) U H U^T diag(h1^-1/2) column by column, then Cholesky.
        let n = d * d;
        let cs: Vec<f64> = (0..n).map(|i| col_norm(i % d, d, i / d + 1, d)).collect();
        let keep: Vec<usize> = (0..n).filter(|&i| wo.h1[i] > 0.0).collect();
        let nk = keep.len();
        let from_y = |k: usize| {
            let mut e = vec![0.0; n];
            e[keep[k]] = cs[keep[k]].sqrt() / wo.h1[keep[k]].sqrt();
            synthesise(&s.grid, &e) // U^T e / sqrt(h1) = Phi^T D^-1/2 e / sqrt(h1)
        };
        let to_y = |v: &[f64]| -> Vec<f64> {
            let vh = analyse(&s.grid, v);
            keep.iter()
                .map(|&i| vh[i] / (cs[i].sqrt() * wo.h1[i].sqrt()))
                .collect()
        };
        let mut dense = Mat::<f64>::zeros(nk, nk);
        for k in 0..nk {
            let col = to_y(&wo.apply(&from_y(k)));
            for (i, v) in col.iter().enumerate() {
                dense[(i, k)] = *v;
            }
        }
        for j in 0..nk {
            for i in 0..j {
                let v = 0.5 * (dense[(i, j)] + dense[(j, i)]);
                dense[(i, j)] = v;
                dense[(j, i)] = v;
            }
        }
        let bt = to_y(&wo.b);
        let rhs = Mat::from_fn(nk, 1, |i, _| bt[i]);
        let llt = dense.llt(faer::Side::Lower).expect("positive definite");
        let y = llt.solve(&rhs);
        let mut xs = vec![0.0; n];
        for k in 0..nk {
            let col = from_y(k);
            for (a, c) in xs.iter_mut().zip(&col) {
                *a += y[(k, 0)] * c;
            }
        }
        let (fd, fc) = (wo.objective(&xs), wo.objective(&got.amplitudes));
        eprintln!("D=64 weighted: CG {:?} iterations, residual {:?}; objective CG {fc:.12e} dense {fd:.12e}", wr.iterations, wr.relative_residual);
        assert!(((fc - fd) / fd).abs() < 1e-6, "{fc} vs {fd}");
        // the dense answer is the minimiser: E(a) - E(a*) = (a - a*)^T H (a - a*)/c, the
        // deformations' weighted distance; the solve stops at an estimated gap of 1e-6 of E
        // (amplitudes along the nearly free directions move by sqrt(gap / their eigenvalue):
        // at D = 64 by ~0.2 % of the largest, so amplitudes are not what agrees)
        let diff: Vec<f64> = got.amplitudes.iter().zip(&xs).map(|(a, b)| a - b).collect();
        let hd = wo.apply(&diff);
        let dist = diff.iter().zip(&hd).map(|(a, b)| a * b).sum::<f64>() / wo.c;
        eprintln!(
            "energy distance {dist:.3e}, objective difference {:.3e}",
            fc - fd
        );
        assert!(
            ((fc - fd) - dist).abs() <= 1e-9 * fd,
            "{} vs {dist}",
            fc - fd
        );
        assert!(dist <= 1e-6 * fd && dist >= 0.0, "{dist}");
        assert!(wr
            .gap_estimate
            .is_some_and(|g| g <= crate::solvers::weighted::WEIGHTED_GAP_REL));
        // the reported error uses the true weight, and is at most the floored objective's
        assert!(wr.weighted_rel_l2_error.powi(2) <= fc * (1.0 + 1e-9));
    }
}
