//! The spectral design: on a uniform patch grid the least squares of §5 decouples exactly.
//!
//! By the aliasing of the grid (`model::aliasing`) the deformation of amplitudes
//! $a_{pq}$ has the modal coefficients $d_{mn} = \kappa_{mn}\,\hat a_{j(m)\,l(n)}$ with
//! $\hat a = C^\top a\,S$ (a DCT-II along x, a DST-II along y).
//!
//! **Decoupling.** The alias classes $\\{(m,n): j(m) = j,\ l(n) = l\\}$ are disjoint, so the
//! Parseval objective (eq. 5.1) is a sum of $D_xD_y$ independent scalar problems,
//! $$\hat a_{jl} = \frac{N_{jl}}{K_{jl}},\qquad N_{jl} = \sum_{\text{class}}\kappa_{mn}t_{mn},
//!   \qquad K_{jl} = \sum_{\text{class}}\kappa_{mn}^2,$$
//! and in this basis the Gram matrix is the diagonal $\tfrac{l_xl_y}{4}K$. The class
//! $j = 0$ holds only $m\equiv 0 \bmod 2D_x$, where at full fill $\sin(m\pi/2D_x) = 0$: it
//! drives nothing. That is the gauge of §5, exactly; $\hat a_{0l} = 0$ gives the
//! minimum-norm design (every x-row sums to zero). With gaps ($F_x < 1$) the class drives
//! pitch-scale ripples with tiny eigenvalues; the design holds it at zero all the same and
//! reports what that costs ([`NearGauge`]). The amplitudes are
//! $a = C\operatorname{diag}(1/c)\\,\hat a\\,\operatorname{diag}(1/s)\\,S^\top$, a DCT-III
//! and a DST-III. The eigenvalues of the gauge-reduced Gram matrix in the orthonormal
//! amplitude basis are $\tfrac{l_xl_y}{4}K_{jl}c_js_l$, so its condition is known exactly.
//!
//! The same holds for every $\lambda$, for the transient factor $1 - e^{-Ft}$ inside
//! $s(m,n)$, for rectangular membranes and for $D_x\ne D_y$; it does not hold for arbitrary
//! patch layouts.
//!
//! **Error.** With $r_{mn} = d_{mn} - t_{mn}$ over the $M\times M$ modes of the solve,
//! $$\\|d - t\\|^2 = \tfrac{l_xl_y}{4}\Big(\sum_{jl}\big(T_{jl} - N_{jl}^2/K_{jl}\big) +
//!   \sum_{\text{unreachable}}t_{mn}^2\Big) + \Big(\\|t\\|^2 - \tfrac{l_xl_y}{4}\sum_{m,n\le M}t_{mn}^2\Big),$$
//! $T_{jl}$ the class sums of $t^2$: the error is the sum of the per-class residuals plus
//! what no patch can reach, and the code computes it directly as $\sum r^2$.
//!
//! **Modes** (`auto`). The solve costs $O(M^2)$, so the evaluation modes are the solve's
//! modes. $M$ starts at $2\max(D_x, D_y)$ (two members of every class) and grows until two
//! rigorous bounds meet the tolerance: the tail $G(M)$ of
//! $\tfrac{l_xl_y}{4}\sum\kappa^2$ beyond $M$ (bounded as the Gram trace tail of
//! the dense route per patch, since $|\kappa|\le|s|$) relative to
//! $\tfrac{l_xl_y}{4}\sum_{m,n\le M}\kappa^2$, and, by Cauchy–Schwarz per class,
//! $\\|N_\infty - N_M\\|\tfrac{l_xl_y}{4} \le \sqrt{G(M)\\,\\|t - t_M\\|^2}$ relative to
//! $\tfrac{l_xl_y}{4}\\|N_M\\|$, with the target's tail norm exact.

use faer::reborrow::ReborrowMut;
use faer::Mat;
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::model::aliasing::{
    analyse, col_norm, col_norm_x, col_norm_y, spread_held, spread_row, Kappa, Run,
};
use crate::model::basis::ModalBasis;
use crate::model::patches::PatchGrid;
use crate::problem::gram::gram_tail_bound;
use crate::target::{CoefficientTable, ColumnReader};

/// Mode counts $M^2$ from which the build runs in two parallel chunks.
const PARALLEL_MODES: usize = 1 << 17;

/// The class sums over the leading $M\times M$ modes.
#[derive(Clone, Debug)]
pub(crate) struct Sums {
    /// $M$.
    pub modes: usize,
    /// $N_{jl}$ at `(l-1) D_x + j`.
    pub numer: Vec<f64>,
    /// $K_{jl}$.
    pub denom: Vec<f64>,
    /// $\sum_{m,n\le M}\kappa^2$ and $\sum_{m,n\le M} t^2$.
    pub kappa_sq: f64,
    pub t_sq: f64,
    /// $N_{0l}$ and $K_{0l}$ of the held row-constant classes (index $l - 1$): zero at full
    /// fill, where the class is the exact gauge.
    pub held_numer: Vec<f64>,
    pub held_denom: Vec<f64>,
}

impl Sums {
    /// `scale` $K_{jl}$ of every class, 0 on the gauge classes ($j = 0$).
    pub(crate) fn denom_scaled(&self, dx: usize, scale: f64) -> Vec<f64> {
        self.denom
            .iter()
            .enumerate()
            .map(|(i, k)| if i % dx == 0 { 0.0 } else { scale * k })
            .collect()
    }

    /// Adds another block's sums (same modes and classes).
    fn add(&mut self, other: &Sums) {
        for (a, b) in self.numer.iter_mut().zip(&other.numer) {
            *a += b;
        }
        for (a, b) in self.denom.iter_mut().zip(&other.denom) {
            *a += b;
        }
        self.kappa_sq += other.kappa_sq;
        self.t_sq += other.t_sq;
    }

    fn zeros(modes: usize, classes: usize) -> Sums {
        Sums {
            modes,
            numer: vec![0.0; classes],
            denom: vec![0.0; classes],
            kappa_sq: 0.0,
            t_sq: 0.0,
            held_numer: vec![],
            held_denom: vec![],
        }
    }
}

/// The decoupled problem at $M$ modes: $\kappa$, $t$ and the class sums, optionally also
/// over a leading block of fewer modes (the a-posteriori check of `auto`).
pub(crate) struct SpectralProblem<'a> {
    pub grid: PatchGrid,
    pub basis: ModalBasis,
    /// $\kappa_{mn}$ ($M\times M$; 0 where the mode is unreachable or in the gauge class).
    pub kappa: Mat<f64>,
    /// $t_{mn}$, column by column.
    t: ColumnReader<'a>,
    /// Class of each $m = 1..M$ (index $m-1$): `Some((j, sign))`.
    #[cfg_attr(not(test), allow(dead_code))]
    class_x: Vec<Option<(usize, f64)>>,
    class_y: Vec<Option<(usize, f64)>>,
    /// The runs of modes with $j(m)\ge1$ (everywhere else $\kappa = 0$).
    runs: Vec<Run>,
    /// Sums over all $M\times M$ modes.
    pub sums: Sums,
    /// Sums over the leading block, when asked for.
    pub inner: Option<Sums>,
}

/// Bytes a spectral problem and its evaluation need at $M$ modes (with the render grid
/// counted separately).
pub(crate) fn bytes_for(grid: &PatchGrid, m: usize) -> f64 {
    8.0 * (4.0 * (m as f64).powi(2) + 8.0 * grid.len() as f64)
}

impl<'a> SpectralProblem<'a> {
    /// Builds $\kappa$, $t$ and the class sums at the modes of `basis`.
    pub fn new(grid: &PatchGrid, basis: &ModalBasis, t: ColumnReader<'a>) -> SpectralProblem<'a> {
        Self::nested(grid, basis, t, None)
    }

    /// As [`SpectralProblem::new`], with the sums over the leading `inner` x `inner` block too.
    pub fn nested(
        grid: &PatchGrid,
        basis: &ModalBasis,
        t: ColumnReader<'a>,
        inner: Option<usize>,
    ) -> SpectralProblem<'a> {
        let (mx, my) = (basis.modes_x, basis.modes_y);
        debug_assert_eq!(t.shape(), (mx, my));
        let (dx, dy) = (grid.nx, grid.ny);
        let kap = Kappa::new(grid, basis);
        let gauge_exact = grid.gauge_exact();
        let xruns = kap.runs.clone();
        let class_x = kap.class_x.clone();
        let class_y = kap.class_y.clone();
        let mut kappa = Mat::<f64>::zeros(mx, my);
        let inner_m = inner.filter(|&m| m < mx.min(my));
        // one column: kappa into `kcol`, its sums into (full, part)
        let column = |n: usize,
                      kcol: &mut [f64],
                      tbuf: &mut [f64],
                      full: &mut Sums,
                      part: &mut Option<Sums>| {
            t.column(n, tbuf);
            let tcol = &tbuf[..];
            full.t_sq += sum_sq(tcol);
            if let Some(p) = part.as_mut().filter(|p| n < p.modes) {
                p.t_sq += sum_sq(&tcol[..p.modes]);
            }
            let Some(l) = kap.column(n, kcol) else {
                return;
            };
            let base = (l - 1) * dx;
            let kcol = &kcol[..];
            let accumulate = |sums: &mut Sums, upto: usize| {
                let num = &mut sums.numer[base..base + dx];
                let den = &mut sums.denom[base..base + dx];
                for r in xruns.iter().take_while(|r| r.m0 < upto) {
                    let len = r.len.min(upto - r.m0);
                    let (ks, ts) = (&kcol[r.m0..r.m0 + len], &tcol[r.m0..r.m0 + len]);
                    if r.ascending {
                        let (nu, de) = (&mut num[r.j0..r.j0 + len], &mut den[r.j0..r.j0 + len]);
                        for (((n, d), k), t) in nu.iter_mut().zip(de.iter_mut()).zip(ks).zip(ts) {
                            *n += k * t;
                            *d += k * k;
                        }
                    } else {
                        let lo = r.j0 + 1 - len;
                        let (nu, de) = (&mut num[lo..=r.j0], &mut den[lo..=r.j0]);
                        for (((n, d), k), t) in
                            nu.iter_mut().rev().zip(de.iter_mut().rev()).zip(ks).zip(ts)
                        {
                            *n += k * t;
                            *d += k * k;
                        }
                    }
                }
                if !gauge_exact {
                    // the row-constant class: m = 2D_x, 4D_x, ... (0-based 2D_x - 1, ...)
                    for m in (2 * dx - 1..upto).step_by(2 * dx) {
                        num[0] += kcol[m] * tcol[m];
                        den[0] += kcol[m] * kcol[m];
                    }
                }
                sums.kappa_sq += sum_sq(&kcol[..upto]);
            };
            accumulate(full, mx);
            if let Some(p) = part.as_mut().filter(|p| n < p.modes) {
                let upto = p.modes;
                accumulate(p, upto);
            }
        };
        // columns in a fixed number of chunks (independent of the thread count, so the
        // sums are added in the same order on every machine), the chunks in parallel
        let chunks = if mx * my >= PARALLEL_MODES { 2 } else { 1 };
        let width = my.div_ceil(chunks).max(1);
        let locals: Vec<(Sums, Option<Sums>)> = kappa
            .par_col_chunks_mut(width)
            .enumerate()
            .map(|(ci, chunk)| {
                let mut full = Sums::zeros(mx, dx * dy);
                let mut part = inner_m.map(|m| Sums::zeros(m, dx * dy));
                let mut tbuf = vec![0.0; mx];
                let mut scratch = vec![0.0; mx];
                for (jj, mut col) in chunk.col_iter_mut().enumerate() {
                    let n = ci * width + jj;
                    if let Some(c) = col.rb_mut().try_as_col_major_mut() {
                        column(n, c.as_slice_mut(), &mut tbuf, &mut full, &mut part);
                    } else {
                        // an owned matrix's columns are contiguous; were they not, the
                        // column is computed aside and copied in
                        scratch.fill(0.0);
                        column(n, &mut scratch, &mut tbuf, &mut full, &mut part);
                        for (dst, v) in col.iter_mut().zip(&scratch) {
                            *dst = *v;
                        }
                    }
                }
                (full, part)
            })
            .collect();
        let mut full = Sums::zeros(mx, dx * dy);
        let mut part = inner_m.map(|m| Sums::zeros(m, dx * dy));
        for (f, p) in locals {
            full.add(&f);
            if let (Some(acc), Some(p)) = (part.as_mut(), p.as_ref()) {
                acc.add(p);
            }
        }
        // the class j = 0 is the gauge at full fill (exact zeros) and held at zero with
        // gaps: its sums go aside, for the report of what holding it costs
        for sums in std::iter::once(&mut full).chain(part.as_mut()) {
            sums.held_numer = (0..dy).map(|l| sums.numer[l * dx]).collect();
            sums.held_denom = (0..dy).map(|l| sums.denom[l * dx]).collect();
            for l in 0..dy {
                sums.numer[l * dx] = 0.0;
                sums.denom[l * dx] = 0.0;
            }
        }
        SpectralProblem {
            grid: *grid,
            basis: *basis,
            kappa,
            t,
            class_x,
            class_y,
            runs: xruns,
            sums: full,
            inner: part,
        }
    }

    /// $\hat a = N/K$ on every class that drives the sheet, 0 on the gauge class and on any
    /// class no mode of the truncation reaches.
    pub fn solve(&self) -> Vec<f64> {
        Self::solve_sums(&self.sums, self.grid.nx)
    }

    fn solve_sums(sums: &Sums, dx: usize) -> Vec<f64> {
        sums.numer
            .iter()
            .zip(&sums.denom)
            .enumerate()
            .map(
                |(i, (n, k))| {
                    if i % dx == 0 || *k <= 0.0 {
                        0.0
                    } else {
                        n / k
                    }
                },
            )
            .collect()
    }

    /// The design of the leading block and its $\\|d - t\\|^2$, when there is one.
    pub fn inner_design(&self, norm_sq: f64) -> Option<(Vec<f64>, f64)> {
        let p = self.inner.as_ref()?;
        let ahat = Self::solve_sums(p, self.grid.nx);
        let e = self.error_sq_over(&ahat, norm_sq, p.modes, p.t_sq);
        Some((ahat, e))
    }

    /// Number of classes the solve determined (the rank it used).
    pub fn rank(&self) -> usize {
        let dx = self.grid.nx;
        self.sums
            .denom
            .iter()
            .enumerate()
            .filter(|(i, k)| i % dx != 0 && **k > 0.0)
            .count()
    }

    /// The exact condition of the gauge-reduced Gram matrix: the ratio of the largest to
    /// the smallest of its eigenvalues $\tfrac{l_xl_y}{4}K_{jl}c_js_l$.
    pub fn condition(&self) -> Option<f64> {
        let (dx, dy) = (self.grid.nx, self.grid.ny);
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for (i, k) in self.sums.denom.iter().enumerate() {
            let j = i % dx;
            if j == 0 || *k <= 0.0 {
                continue;
            }
            let ev = k * col_norm_x(j, dx) * col_norm_y(i / dx + 1, dy);
            lo = lo.min(ev);
            hi = hi.max(ev);
        }
        (hi > 0.0).then(|| hi / lo)
    }

    /// What holding the row-constant classes at zero costs, with gaps along x (`None` at
    /// full fill, where they are the exact gauge): see [`NearGauge`]. `fitted` is the
    /// unconstrained design's $(\\|d - t\\|^2, \\|t\\|^2)$, from which the error with the
    /// classes fitted follows exactly.
    pub fn near_gauge(&self, fitted: Option<(f64, f64)>) -> Option<NearGauge> {
        if self.grid.gauge_exact() {
            return None;
        }
        let (dx, dy) = (self.grid.nx, self.grid.ny);
        let w = self.basis.membrane.parseval();
        let mut top = 0.0f64;
        for (i, k) in self.sums.denom.iter().enumerate() {
            if i % dx != 0 {
                top = top.max(k * col_norm(i % dx, dx, i / dx + 1, dy));
            }
        }
        let (mut held, mut gain, mut amp) = (0.0f64, 0.0, 0.0f64);
        for (l, (n, k)) in self
            .sums
            .held_numer
            .iter()
            .zip(&self.sums.held_denom)
            .enumerate()
        {
            if *k > 0.0 {
                held = held.max(k * col_norm(0, dx, l + 1, dy));
                gain += n * n / k;
                // the class's amplitudes, â C_{p0} S_{ql} / (c_0 s_l) with |C|, |S| <= 1
                amp += (n / k / col_norm(0, dx, l + 1, dy)).abs();
            }
        }
        Some(NearGauge {
            classes: dy,
            relative_eigenvalue: if top > 0.0 { held / top } else { 0.0 },
            fitted_rel_l2_error: fitted.map(|(e, n)| ((e - w * gain).max(0.0) / n).sqrt()),
            fitted_amplitude: amp,
            held_rel_l2_error: fitted.map(|(e, n)| (e.max(0.0) / n).sqrt()),
            row_constants: RowConstants::Held,
            row_constant_max: 0.0,
        })
    }

    /// With gaps along x: puts on the row-constant classes of `ahat` the least row
    /// constants that bring $\\|d - t\\|$ within `tol` (relative) of the full optimum, when
    /// holding them at zero (as `ahat` does, with $\\|d - t\\|^2$ = `error_sq`) misses by
    /// more ([`NearGauge`]). Returns whether it did.
    pub(crate) fn fit_row_constants(&self, ahat: &mut [f64], error_sq: f64, tol: f64) -> bool {
        if self.grid.gauge_exact() {
            return false;
        }
        let (dx, dy) = (self.grid.nx, self.grid.ny);
        let w = self.basis.membrane.parseval();
        let g: Vec<f64> = self.sums.held_denom.iter().map(|k| w * k).collect();
        let b: Vec<f64> = self.sums.held_numer.iter().map(|n| w * n).collect();
        let norms: Vec<f64> = (0..dy).map(|l| 1.0 / col_norm(0, dx, l + 1, dy)).collect();
        match least_row_constants(&g, &b, &norms, error_sq, tol) {
            Some(alpha) => {
                for (l, a) in alpha.into_iter().enumerate() {
                    ahat[l * dx] = a;
                }
                true
            }
            None => false,
        }
    }

    /// $\\|d - t\\|^2$ of the design $\hat a$ over these modes, plus the target's exact tail.
    pub fn error_sq(&self, ahat: &[f64], norm_sq: f64) -> f64 {
        self.error_sq_over(ahat, norm_sq, self.kappa.nrows(), self.sums.t_sq)
    }

    /// As [`SpectralProblem::error_sq`] over the leading `upto` x `upto` block, whose
    /// $\sum t^2$ is `t_sq`.
    fn error_sq_over(&self, ahat: &[f64], norm_sq: f64, upto: usize, t_sq: f64) -> f64 {
        let dx = self.grid.nx;
        let w = self.basis.membrane.parseval();
        let cols = upto.min(self.kappa.ncols());
        // a fixed number of chunks, added in order: the same sum on every machine
        let chunks = if upto * cols >= PARALLEL_MODES { 2 } else { 1 };
        let width = cols.div_ceil(chunks).max(1);
        let partial = |range: std::ops::Range<usize>| -> f64 {
            let mut resid = 0.0;
            let mut buf = vec![0.0; upto];
            let mut arow = vec![0.0; upto];
            let mut last_l = usize::MAX;
            for n in range {
                self.t.column(n, &mut buf);
                match self.class_y[n] {
                    None => resid += sum_sq(&buf),
                    Some((l, _)) => {
                        // d = kappa a-hat, with kappa = 0 off the runs (residual t there)
                        if l != last_l {
                            spread_row(&ahat[(l - 1) * dx..l * dx], &self.runs, &mut arow);
                            spread_held(ahat[(l - 1) * dx], dx, &mut arow);
                            last_l = l;
                        }
                        resid += sum_sq_diff(&self.kappa.col_as_slice(n)[..upto], &arow, &buf);
                    }
                }
            }
            resid
        };
        let parts: Vec<f64> = (0..chunks)
            .into_par_iter()
            .map(|c| partial(c * width..((c + 1) * width).min(cols)))
            .collect();
        // the target's energy outside the block: summed directly where its factors are
        // known there (the bump: a subtraction from its norm would leave a rounding of
        // ~1e-16 |t|^2, 1e-4 of the error of a smooth design), else the exact norm minus
        // the block's sum
        let tail = self
            .t
            .tail_sq(upto, upto)
            .map_or((norm_sq - w * t_sq).max(0.0), |t| w * t);
        w * parts.iter().sum::<f64>() + tail
    }

    /// The deformation's coefficients $d_{mn} = \kappa_{mn}\hat a_{j(m)l(n)}$, written over
    /// $\kappa$ (no second $M\times M$ array).
    pub fn into_deformation(self, ahat: &[f64]) -> Mat<f64> {
        let dx = self.grid.nx;
        let mut d = self.kappa;
        let mut arow = vec![0.0; d.nrows()];
        for n in 0..d.ncols() {
            let col = d.col_as_slice_mut(n);
            let Some((l, _)) = self.class_y[n] else {
                col.fill(0.0);
                continue;
            };
            spread_row(&ahat[(l - 1) * dx..l * dx], &self.runs, &mut arow);
            spread_held(ahat[(l - 1) * dx], dx, &mut arow);
            for (v, a) in col.iter_mut().zip(&arow) {
                *v *= a;
            }
        }
        d
    }

    /// Column $n$ of $d_{mn} = \kappa_{mn}\hat a_{j(m)l(n)}$ into `out` ($M_x$ values) without forming
    /// the matrix; false (and `out` untouched) for a column of no class. `row` caches the
    /// class's spread row between calls (start it as `(vec![], usize::MAX)`).
    pub(crate) fn spread_column(
        &self,
        ahat: &[f64],
        n: usize,
        row: &mut (Vec<f64>, usize),
        out: &mut [f64],
    ) -> bool {
        let dx = self.grid.nx;
        let Some((l, _)) = self.class_y[n] else {
            return false;
        };
        let mx = self.kappa.nrows();
        if row.1 != l || row.0.len() != mx {
            row.0.clear();
            row.0.resize(mx, 0.0);
            spread_row(&ahat[(l - 1) * dx..l * dx], &self.runs, &mut row.0);
            row.1 = l;
        }
        for ((v, a), k) in out.iter_mut().zip(&row.0).zip(self.kappa.col_as_slice(n)) {
            *v = a * k;
        }
        true
    }

    /// The adjoint of [`SpectralProblem::spread_column`], a column at a time: adds
    /// $\sum_{m\in\text{class}}\kappa_{mn}c_m$ for column $n$ of an $M_x\times M_y$ array (`col`,
    /// $M_x$ values) to its classes in `out`; [`SpectralProblem::gather_gauge`] finishes the
    /// sum.
    pub(crate) fn gather_column(&self, n: usize, col: &[f64], out: &mut [f64]) {
        let dx = self.grid.nx;
        let Some((l, _)) = self.class_y[n] else {
            return;
        };
        let row = &mut out[(l - 1) * dx..l * dx];
        let k = self.kappa.col_as_slice(n);
        for r in &self.runs {
            for t in 0..r.len {
                let j = if r.ascending { r.j0 + t } else { r.j0 - t };
                let m = r.m0 + t;
                if m < col.len() {
                    row[j] += k[m] * col[m];
                }
            }
        }
    }

    /// Zeroes the gauge classes ($j = 0$) of a gathered vector.
    pub(crate) fn gather_gauge(&self, out: &mut [f64]) {
        let dx = self.grid.nx;
        for l in 0..self.grid.ny {
            out[l * dx] = 0.0;
        }
    }

    #[cfg(test)]
    /// Per-class residuals $T_{jl} - N_{jl}^2/K_{jl}$ of the optimum and the energy of the
    /// unreachable modes (both without the Parseval weight).
    pub fn class_residuals(&self) -> (Vec<f64>, f64) {
        let dx = self.grid.nx;
        let mut t2 = vec![0.0; self.sums.numer.len()];
        let mut unreachable = 0.0;
        let mut buf = vec![0.0; self.kappa.nrows()];
        for n in 0..self.kappa.ncols() {
            self.t.column(n, &mut buf);
            let tcol = &buf[..];
            for (m, tv) in tcol.iter().enumerate() {
                match (self.class_x[m], self.class_y[n]) {
                    (Some((j, _)), Some((l, _))) if j > 0 => t2[(l - 1) * dx + j] += tv * tv,
                    _ => unreachable += tv * tv,
                }
            }
        }
        let per_class = t2
            .iter()
            .zip(&self.sums.numer)
            .zip(&self.sums.denom)
            .map(|((t, n), k)| if *k > 0.0 { t - n * n / k } else { *t })
            .collect();
        (per_class, unreachable)
    }

    /// $\\|K\hat a' - N\\|/(\max K\\,\\|\hat a'\\| + \\|N\\|)$ with $\hat a'$ the transform of the
    /// synthesised amplitudes: checks the round trip through the patch basis.
    pub fn residual_check(&self, amplitudes: &[f64]) -> f64 {
        self.residual_check_with(amplitudes, None)
    }

    /// As [`SpectralProblem::residual_check`], with the row-constant classes $\hat a_{0l}$
    /// as `ahat` holds them (fitted with gaps: [`SpectralProblem::fit_row_constants`]).
    pub(crate) fn residual_check_with(&self, amplitudes: &[f64], ahat: Option<&[f64]>) -> f64 {
        let back = analyse(&self.grid, amplitudes);
        let dx = self.grid.nx;
        let (numer, denom) = (&self.sums.numer, &self.sums.denom);
        let kmax = denom.iter().copied().fold(0.0, f64::max);
        let (mut r, mut xn, mut nn) = (0.0, 0.0, 0.0);
        for (i, ((b, n), k)) in back.iter().zip(numer).zip(denom).enumerate() {
            // the gauge class must come back as what was put there (zero unless fitted):
            // weigh it like the largest class
            let (kk, n) = if i % dx == 0 {
                (kmax, kmax * ahat.map_or(0.0, |a| a[i]))
            } else {
                (*k, *n)
            };
            r += (kk * b - n).powi(2);
            xn += b * b;
            nn += n * n;
        }
        r.sqrt() / (kmax * xn.sqrt() + nn.sqrt()).max(f64::MIN_POSITIVE)
    }
}

/// $\sum_i (a_i b_i - c_i)^2$ with four partial sums (no serial dependency chain).
#[inline]
fn sum_sq_diff(a: &[f64], b: &[f64], c: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let n = a.len().min(b.len()).min(c.len());
    let (a4, b4, c4) = (
        a[..n].chunks_exact(4),
        b[..n].chunks_exact(4),
        c[..n].chunks_exact(4),
    );
    let tail: f64 = a4
        .remainder()
        .iter()
        .zip(b4.remainder())
        .zip(c4.remainder())
        .map(|((x, y), z)| (x * y - z) * (x * y - z))
        .sum();
    for ((x, y), z) in a4.zip(b4).zip(c4) {
        for k in 0..4 {
            let r = x[k] * y[k] - z[k];
            acc[k] += r * r;
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// $\sum_i a_i^2$ with four partial sums.
#[inline]
pub(crate) fn sum_sq(a: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let a4 = a.chunks_exact(4);
    let tail: f64 = a4.remainder().iter().map(|x| x * x).sum();
    for x in a4 {
        for k in 0..4 {
            acc[k] += x[k] * x[k];
        }
    }
    acc.iter().sum::<f64>() + tail
}

/// How a design with gaps along x treats the row-constant classes $j = 0$.
///
/// With fill $F_x < 1$ a constant slip along an x-row is no longer a gauge: through the modes
/// $m \equiv 0 \pmod{2D_x}$, where $\sin(m F_x\pi/2D_x) \ne 0$, it drives ripples of the
/// pitch's wavelength. The Gram matrix keeps its diagonal form (the factors still alias
/// exactly, their half-sines only change) and its rank is $D_xD_y$, but these $D_y$
/// eigenvalues are tiny against the rest (measured: $3.5\cdot10^{-4}$ of the largest at
/// $4\times4$ and $F_x = 0.5$, $10^{-8}$ on the step channel at $D = 12$, falling as the
/// grid refines and the gaps narrow): fitting them
/// means row constants of huge amplitude to shave pitch-scale ripple off the residual. The
/// design holds them at zero, as the gauge at full fill (every x-row sums to zero), unless
/// that leaves the error more than [`ROW_CONSTANT_TOLERANCE`] (relative) above the full
/// optimum: then the unconstrained spectral design puts on them the least row constants
/// that come within it ([`RowConstants::Least`]). The error is exact for the amplitudes
/// returned either way (the row-constant modes are in the residual). Since the classes
/// decouple, the full least-squares optimum (the classes fitted) is exactly the held
/// design's $\\|d - t\\|^2$ less $\tfrac{l_xl_y}{4}\sum_l N_{0l}^2/K_{0l}$. Constrained,
/// weighted and scene designs, and the dense routes but `normal` (which fits them), hold
/// them.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NearGauge {
    /// The classes held at zero: one per x-row, $D_y$.
    pub classes: usize,
    /// Their largest eigenvalue over the largest of the design's classes (the condition
    /// fitting them would add is its inverse).
    pub relative_eigenvalue: f64,
    /// The relative L2 error of the full least-squares optimum, the classes fitted
    /// (unconstrained designs).
    pub fitted_rel_l2_error: Option<f64>,
    /// A bound on the row constant fitting them would put on a patch.
    pub fitted_amplitude: f64,
    /// The relative L2 error with the classes held at zero (unconstrained designs).
    pub held_rel_l2_error: Option<f64>,
    /// What the design did with them.
    pub row_constants: RowConstants,
    /// The largest |x-row mean| of the amplitudes returned: the row constant the hardware
    /// pays for.
    pub row_constant_max: f64,
}

/// What a design does with the near-gauge row constants ([`NearGauge`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RowConstants {
    /// Held at zero: every x-row sums to zero.
    #[default]
    Held,
    /// The least row constants (in $\\|a\\|$) that bring the error within $10^{-3}$
    /// (relative) of the full least-squares optimum: holding them missed by more.
    Least,
}

/// How far above the full least-squares optimum (relative, in the L2 error) a design with
/// gaps may stay by holding or shrinking its row constants.
pub const ROW_CONSTANT_TOLERANCE: f64 = 1e-3;

/// The least row constants within `tol` of the optimum: classes $l$ that decouple, each
/// lowering $\\|d - t\\|^2$ from the held `e_held` by $2\alpha_lb_l - g_l\alpha_l^2$ and
/// costing the hardware $n_l\alpha_l^2$ in $\\|a\\|^2$. The full optimum
/// $E^\* = E_h - \sum_l b_l^2/g_l$ is at $\alpha_l^\* = b_l/g_l$; the least
/// $\sum_l n_l\alpha_l^2$ subject to $E \le (1 + \text{tol})^2E^\*$ is, by its Lagrange
/// condition, $\alpha_l = b_l/(g_l + n_l/\nu)$ with the one $\nu > 0$ at which the
/// constraint holds with equality ($E$ falls as $\nu$ grows; bisection in $\log\nu$).
/// `None` when holding ($\alpha = 0$) is already within `tol`.
pub(crate) fn least_row_constants(
    g: &[f64],
    b: &[f64],
    n: &[f64],
    e_held: f64,
    tol: f64,
) -> Option<Vec<f64>> {
    let live = |l: usize| g[l] > 0.0 && n[l] > 0.0;
    let gain: f64 = (0..g.len())
        .filter(|&l| live(l))
        .map(|l| b[l] * b[l] / g[l])
        .sum();
    let e_opt = (e_held - gain).max(0.0);
    let e_tol = (1.0 + tol).powi(2) * e_opt;
    if !(e_held > e_tol && gain > 0.0) {
        return None;
    }
    let alpha = |nu: f64| -> Vec<f64> {
        (0..g.len())
            .map(|l| {
                if live(l) {
                    b[l] / (g[l] + n[l] / nu)
                } else {
                    0.0
                }
            })
            .collect()
    };
    let excess = |a: &[f64]| -> f64 {
        // E - E*: sum of g (alpha - alpha*)^2, written so that no large numbers cancel
        (0..g.len())
            .filter(|&l| live(l))
            .map(|l| {
                let d = a[l] - b[l] / g[l];
                g[l] * d * d
            })
            .sum()
    };
    let room = e_tol - e_opt;
    // nu in [lo, hi]: at lo the constants are too small, at hi small enough in error
    let (mut lo, mut hi) = (f64::MIN_POSITIVE.ln(), f64::MAX.ln());
    if excess(&alpha(hi.exp())) > room {
        // the full fit itself (rounding) misses: fit fully
        return Some(alpha(f64::INFINITY));
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if excess(&alpha(mid.exp())) > room {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(alpha(hi.exp()))
}

/// Largest mode count `auto` may reach for a grid.
pub(crate) fn max_auto_modes(grid: &PatchGrid) -> usize {
    crate::problem::gram::MAX_AUTO_MODES.max(8 * grid.nx.max(grid.ny))
}

/// The bound $G(M)$ on $\tfrac{l_xl_y}{4}\sum_{\max(m,n)>M}\kappa^2$.
pub(crate) fn kappa_tail_bound(grid: &PatchGrid, basis: &ModalBasis, m: usize) -> f64 {
    gram_tail_bound(grid, basis, m) / grid.len() as f64
}

/// The relative bounds of the module docs for the sums over $M$ modes:
/// (Gram-diagonal tail, class-numerator tail).
pub(crate) fn tail_bounds(
    grid: &PatchGrid,
    basis: &ModalBasis,
    sums: &Sums,
    norm_sq: f64,
) -> (f64, f64) {
    let w = basis.membrane.parseval();
    let g = kappa_tail_bound(grid, basis, sums.modes);
    let tail_t = (norm_sq - w * sums.t_sq).max(0.0);
    let nn = w * sums.numer.iter().map(|v| v * v).sum::<f64>().sqrt();
    let gram = if sums.kappa_sq > 0.0 {
        g / (w * sums.kappa_sq)
    } else {
        f64::INFINITY
    };
    let rhs = if nn > 0.0 {
        (g * tail_t).sqrt() / nn
    } else {
        f64::INFINITY
    };
    (gram, rhs)
}

/// What `auto` settled on.
pub(crate) struct AutoChoice<'a> {
    pub problem: SpectralProblem<'a>,
    /// The design $\hat a$ at the chosen modes.
    pub ahat: Vec<f64>,
    /// $\\|d - t\\|^2$ of that design.
    pub error_sq: f64,
    /// The two tail bounds at the chosen modes.
    pub gram_tail: f64,
    pub rhs_tail: f64,
    /// Relative change of the error from $M/2$ modes to the chosen $M$.
    pub error_change: f64,
    /// $M_b$, where the tail bounds first held.
    pub bound_modes: usize,
}

/// Largest $M$ the a-posteriori doubling of `auto` goes to beyond one doubling.
pub(crate) const DOUBLING_MODES: usize = 4096;

/// Chooses $M$ (`auto`).
///
/// 1. $M_b$: the least $M\ge 2\max(D_x, D_y)$ where both tail bounds of the module docs
///    hold. They control the Gram diagonal and the class numerators in norm, not every
///    class: at large $\lambda$ they hold at $M = 2D$ while the error there is still
///    $4\cdot10^{-5}$ off its limit (the step channel at $D = 28$, $\lambda = 10$).
/// 2. A-posteriori: the design is solved again at $2M$ and its error compared with the one
///    at $M$; while the relative change exceeds `tol` the modes double again, up to
///    [`DOUBLING_MODES`] (one doubling always). The answer is the one at the largest $M$,
///    and [`AutoChoice::error_change`] is the last change (a warning says when it is
///    above `tol`: the error of a pixel image at $D = 512$ oscillates by $10^{-5}$ with $M$
///    against the pixel period $2W$ until $M\approx 6000$).
///
/// Each round is one build at $2M$ with the sums over the leading $M\times M$ block kept on
/// the side. `check` is called with each $M$ before its arrays are allocated (a memory
/// guard).
pub(crate) fn auto_problem<'a>(
    grid: &PatchGrid,
    basis: &ModalBasis,
    table: &'a CoefficientTable,
    norm_sq: f64,
    tol: f64,
    check: &dyn Fn(usize) -> Result<()>,
) -> Result<AutoChoice<'a>> {
    let cap = max_auto_modes(grid);
    let with = |m: usize| {
        let mut b = *basis;
        b.modes_x = m;
        b.modes_y = m;
        b
    };
    let w = basis.membrane.parseval();
    let mut m = 2 * grid.nx.max(grid.ny);
    let mut bounds_at: Option<usize> = None;
    loop {
        let m2 = 2 * m;
        if m2 > cap {
            return Err(Error::NotConverged(format!(
                "the spectral design needs more than {cap} modes for a relative tolerance of {tol:e}"
            )));
        }
        check(m2)?;
        let p = SpectralProblem::nested(grid, &with(m2), table.reader(m2, m2)?, Some(m));
        let Some(inner) = p.inner.as_ref() else {
            return Err(Error::NotConverged("no inner block".into()));
        };
        if bounds_at.is_none() {
            let (g, r) = tail_bounds(grid, &with(m), inner, norm_sq);
            if g > tol || r > tol {
                // next M from the analytic tail: the target's tail can only shrink, so this
                // M meets both bounds unless the sums themselves move
                let tail_t = (norm_sq - w * inner.t_sq).max(0.0);
                let nn = w * inner.numer.iter().map(|v| v * v).sum::<f64>().sqrt();
                let target_g = 0.9 * tol * w * inner.kappa_sq;
                let target_r = (0.9 * tol * nn).powi(2);
                let grow = ((m as f64) * 1.1).ceil() as usize;
                m = (grow..=cap / 2)
                    .find(|&mm| {
                        let gt = kappa_tail_bound(grid, basis, mm);
                        gt <= target_g && gt * tail_t <= target_r
                    })
                    .unwrap_or(cap);
                continue;
            }
            bounds_at = Some(m);
        }
        let Some((_, e_in)) = p.inner_design(norm_sq) else {
            return Err(Error::NotConverged("no inner block".into()));
        };
        let ahat = p.solve();
        let e = p.error_sq(&ahat, norm_sq);
        let change = (e.sqrt() - e_in.sqrt()).abs() / e.sqrt().max(f64::MIN_POSITIVE);
        let next = 2 * m2;
        let may_double = next <= DOUBLING_MODES && next <= cap && check(next).is_ok();
        if change <= tol || e <= f64::MIN_POSITIVE || !may_double {
            let (g, r) = tail_bounds(grid, &p.basis, &p.sums, norm_sq);
            return Ok(AutoChoice {
                problem: p,
                ahat,
                error_sq: e,
                gram_tail: g,
                rhs_tail: r,
                error_change: change,
                bound_modes: bounds_at.unwrap_or(m),
            });
        }
        m = m2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::aliasing::cosine_alias;

    /// The least row constants: on the tolerance, and no admissible choice sampled around
    /// them (random directions, scaled onto the tolerance's ellipsoid) has a smaller norm.
    #[test]
    fn the_least_row_constants_sit_on_the_tolerance_with_the_least_norm() {
        let mut seed = 0x2545_f491_4f6c_dd1d_u64;
        let mut rand = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..20 {
            let k = 2 + (rand() * 6.0) as usize;
            let g: Vec<f64> = (0..k).map(|_| 10f64.powf(-6.0 + 4.0 * rand())).collect();
            let b: Vec<f64> = (0..k).map(|_| rand() - 0.5).collect();
            let n: Vec<f64> = (0..k).map(|_| 0.5 + rand()).collect();
            let gain: f64 = (0..k).map(|l| b[l] * b[l] / g[l]).sum();
            let e_opt = gain * (0.5 + rand());
            let e_held = e_opt + gain;
            let tol = 1e-3;
            let a = least_row_constants(&g, &b, &n, e_held, tol).expect("holding misses");
            let excess =
                |a: &[f64]| -> f64 { (0..k).map(|l| g[l] * (a[l] - b[l] / g[l]).powi(2)).sum() };
            let room = ((1.0 + tol).powi(2) - 1.0) * e_opt;
            assert!(
                (excess(&a) - room).abs() <= 1e-9 * room,
                "{} vs {room}",
                excess(&a)
            );
            let norm = |a: &[f64]| -> f64 { (0..k).map(|l| n[l] * a[l] * a[l]).sum() };
            let best = norm(&a);
            for _ in 0..200 {
                // a point of the ellipsoid excess = room: alpha* + t u, t from the quadratic
                let u: Vec<f64> = (0..k).map(|_| rand() - 0.5).collect();
                let q: f64 = (0..k).map(|l| g[l] * u[l] * u[l]).sum();
                let t = (room / q).sqrt();
                let p: Vec<f64> = (0..k).map(|l| b[l] / g[l] + t * u[l]).collect();
                assert!(norm(&p) >= best * (1.0 - 1e-9), "{} below {best}", norm(&p));
            }
        }
        // holding within the tolerance: nothing to fit
        assert!(least_row_constants(&[1.0], &[1e-3], &[1.0], 1.0, 1e-3).is_none());
    }

    #[test]
    #[expect(
        clippy::float_cmp,
        reason = "the gauge class must be exactly zero, not small"
    )]
    fn the_gauge_class_drives_nothing_exactly() {
        use crate::model::basis::Membrane;
        for (dx, dy) in [(2usize, 3usize), (5, 4), (8, 8)] {
            let grid = PatchGrid::new(dx, dy);
            let basis = ModalBasis {
                membrane: Membrane::default(),
                modes_x: 7 * dx,
                modes_y: 7 * dy,
                lambda: 0.1,
                time: None,
            };
            let t = Mat::from_fn(7 * dx, 7 * dy, |i, j| 1.0 / (1 + i + 2 * j) as f64);
            let p = SpectralProblem::new(&grid, &basis, ColumnReader::dense(&t));
            let xf = grid.x_factors(&basis);
            let xmax = xf.norm_max();
            for m in 1..=7 * dx {
                if cosine_alias(m, dx).is_some_and(|(j, _)| j == 0) {
                    assert_eq!(m % (2 * dx), 0);
                    // exactly zero in the spectral operator; rounding-sized in the dense one
                    assert!((0..7 * dy).all(|n| p.kappa[(m - 1, n)] == 0.0));
                    for q in 0..dx {
                        assert!(xf[(m - 1, q)].abs() <= 1e-14 * xmax);
                    }
                }
            }
            // no class j = 0 gets a numerator or a denominator
            for l in 0..dy {
                assert_eq!(p.sums.numer[l * dx], 0.0);
                assert_eq!(p.sums.denom[l * dx], 0.0);
            }
        }
    }

    #[test]
    fn at_d512_the_error_is_the_sum_of_the_per_class_residuals() {
        use crate::design::{design, DesignSettings};
        use crate::target::{CoefficientTable, Target};
        // a generated 768 x 768 image: a disc, a ring and a bar
        let n = 768usize;
        let values: Vec<f64> = (0..n * n)
            .map(|i| {
                let (x, y) = ((i % n) as f64 / n as f64, (i / n) as f64 / n as f64);
                let r = ((x - 0.4).powi(2) + (y - 0.55).powi(2)).sqrt();
                let disc = if r < 0.15 { 1.0 } else { 0.0 };
                let ring = if (r - 0.3).abs() < 0.02 { -0.5 } else { 0.0 };
                let bar = if (0.7..0.8).contains(&x) && y > 0.2 {
                    0.8
                } else {
                    0.0
                };
                disc + ring + bar
            })
            .collect();
        let target = Target::from_pixels(n, n, values).expect("image");
        let settings = DesignSettings {
            grid: PatchGrid::square(512),
            ..DesignSettings::default()
        };
        let d = design(&target, &settings).expect("design");
        let r = &d.report;
        assert_eq!(r.rank, 512 * 511);
        // the only warnings a pixel image may get here say how far the error is settled and
        // that its amplitudes dwarf the target's natural scale (a sharp image at D = 512)
        assert!(
            r.warnings
                .iter()
                .all(|w| w.contains("settled") || w.contains("nearly cancelling")),
            "{:?}",
            r.warnings
        );
        // the same problem, its residuals summed class by class
        let membrane = settings.membrane;
        let basis = ModalBasis {
            membrane,
            modes_x: r.modes,
            modes_y: r.modes,
            lambda: 0.0,
            time: None,
        };
        let table = CoefficientTable::new(&target, &membrane, usize::MAX);
        let p = SpectralProblem::new(
            &settings.grid,
            &basis,
            table.reader(r.modes, r.modes).unwrap(),
        );
        let (per_class, unreachable) = p.class_residuals();
        let w = membrane.parseval();
        let norm_sq = target.norm_sq(&membrane);
        let tail = (norm_sq - w * p.sums.t_sq).max(0.0);
        let summed = w * (per_class.iter().sum::<f64>() + unreachable) + tail;
        let err = (summed / norm_sq).sqrt();
        assert!(
            (err - r.rel_l2_error).abs() <= 1e-9 * r.rel_l2_error,
            "{err} vs {}",
            r.rel_l2_error
        );
        assert!(per_class.iter().all(|v| *v >= -1e-12 * norm_sq));
    }

    #[test]
    fn the_dense_routes_far_block_error_misses_the_designs_aliased_deformation() {
        // The bump at D = 28: the gauge design (solved at its auto M, evaluated on its far
        // block) reports an error below the spectral optimum's; evaluated over M = 896 modes
        // it is above it, as an optimum requires.
        use crate::design::{design, DesignSettings};
        use crate::solvers::solve::Method;
        use crate::target::{CoefficientTable, Target};
        let grid = PatchGrid::square(28);
        let g = design(
            &Target::Bump,
            &DesignSettings {
                grid,
                method: Method::Gauge,
                ..DesignSettings::default()
            },
        )
        .expect("gauge");
        let sp = design(
            &Target::Bump,
            &DesignSettings {
                grid,
                ..DesignSettings::default()
            },
        )
        .expect("spectral");
        let m = sp.report.modes;
        let membrane = crate::model::basis::Membrane::default();
        let table = CoefficientTable::new(&Target::Bump, &membrane, usize::MAX);
        let basis = ModalBasis::square(membrane, m, 0.0, None);
        let p = SpectralProblem::new(&grid, &basis, table.reader(m, m).unwrap());
        let norm = Target::Bump.norm_sq(&membrane);
        let at_m = |a: &[f64]| (p.error_sq(&analyse(&grid, a), norm) / norm).sqrt();
        let (eg, es) = (at_m(&g.amplitudes), at_m(&sp.amplitudes));
        eprintln!(
            "gauge reported {:.6e}, over {m} modes {eg:.6e}; spectral {:.6e} (recomputed {es:.6e})",
            g.report.rel_l2_error, sp.report.rel_l2_error
        );
        // The target's tail is |t|^2 minus its Parseval sum, a cancellation: an ulp of |t|^2
        // (the two code paths compute it an ulp apart) moves the error by ~eps/err^2
        // relative, 2e-6 here where err = 1.4e-5.
        let rounding = 16.0 * f64::EPSILON / (es * es);
        assert!((es - sp.report.rel_l2_error).abs() <= rounding * es);
        assert!(
            g.report.rel_l2_error < es,
            "the far-block figure is optimistic"
        );
        assert!(
            eg > es,
            "over the same modes the optimum is the spectral design"
        );
    }
}
