//! Gram matrix and right side of the least-squares design, by Parseval.
//!
//! With $c_{i,mn} = s(m,n) X_{p}(m) Y_{q}(n)$ the coefficients of patch $i = (p, q)$
//! (see [`crate::model::patches`]), eq. (5.2) becomes exact sums over modes,
//! $$A_{ij} = \frac{l_x l_y}{4}\sum_{m,n} c_{i,mn}c_{j,mn}, \qquad
//!   b_i = \frac{l_x l_y}{4}\sum_{m,n} c_{i,mn}t_{mn}.$$
//! Writing $g(m,n) = \tfrac{l_x l_y}{4}s(m,n)^2$,
//! $$A_{(p,q),(p',q')} = \sum_m X_p(m)X_{p'}(m)\\,H_m(q,q'),\qquad
//!   H_m(q,q') = \sum_n Y_q(n)Y_{q'}(n)\\,g(m,n),$$
//! two dense products: $H = Z g^\top$ with $Z_{(q,q'),n} = Y_q(n)Y_{q'}(n)$, then
//! $R = P H^\top$ with $P_{(p,p'),m} = X_p(m)X_{p'}(m)$, over the unordered pairs only
//! (both factors are symmetric). The right side is $B = X^\top (g_b \circ t)\\, Y$ with
//! $g_b = \tfrac{l_xl_y}{4}s$. Passing the gauge-reduced $\hat X = XQ$ instead of $X$
//! assembles the reduced system directly.
//!
//! **Mode selection** (`--modes auto`). Every mode adds a positive semi-definite rank-one
//! term to $A$, so the truncation error in trace (nuclear) norm is the trace of the tail,
//! bounded with $|X|,|Y|\le 1$, $k^2\ge\pi^2(m^2+n^2)/\ell^2$ ($\ell = \max(l_x,l_y)$) by
//! $$\operatorname{tr}(A_\infty - A_M) \le D_xD_y\frac{64\\,l_y\ell^8}{l_x\pi^{10}}
//!   \frac{\pi^2/(42M^7) + 1/(9M^8)}{(1+\lambda\pi^2M^2/\ell^2)^2}.$$
//! $M$ is the least with this below `tol`$\cdot\operatorname{tr}(A_M)$, and at least $2D$
//! (the patch factors alias with period $2D$ in the mode index). For the right side,
//! Cauchy–Schwarz gives $\\|b_\infty - b_M\\|\_2 \le \sqrt{\operatorname{tr}(A_\infty-A_M)}\\,
//! \\|t - t_M\\|$, where the target's tail norm is exact (pixel norm minus Parseval sum);
//! $M$ grows until this is below `tol`$\cdot\\|b_M\\|$.

use faer::{Mat, MatRef};
use std::f64::consts::PI;

use crate::error::{Error, Result};
use crate::model::basis::ModalBasis;
use crate::model::patches::PatchGrid;
use crate::target::Target;

/// Largest mode count `auto` will try before giving up.
pub(crate) const MAX_AUTO_MODES: usize = 4096;

/// The Gram matrix for factor matrices `xf` ($M_x\times P$), `yf` ($M_y\times Q$) and modal
/// weight `g` ($M_x\times M_y$). Unknown $(p, q)$ has index $qP + p$.
///
/// $H^\top = g\\,Z^\top$ first ($Z_{(q',q),n} = Y_{q'}(n)Y_q(n)$); then each block column
/// $q'$ of $A$ is one product written in place,
/// $A_{(\cdot,\cdot),(q',\cdot)} = L_{q'}\\,\hat X$ with $L_{q'}[(q,p), m] = X_p(m)\\,H_m(q,q')$,
/// so no intermediate of the size of $A$ is formed.
pub(crate) fn gram(xf: &Mat<f64>, yf: &Mat<f64>, g: &Mat<f64>) -> Mat<f64> {
    let (np, nq) = (xf.ncols(), yf.ncols());
    let (mx, my) = (xf.nrows(), yf.nrows());
    let mut zt = Mat::<f64>::zeros(my, nq * nq);
    for q2 in 0..nq {
        for q in 0..nq {
            let col = zt.col_as_slice_mut(q2 * nq + q);
            for (n, z) in col.iter_mut().enumerate() {
                *z = yf[(n, q2)] * yf[(n, q)];
            }
        }
    }
    let par = crate::resources::par_for(np * nq);
    let mut ht = Mat::<f64>::zeros(mx, nq * nq); // H^T: mx x (q', q)
    faer::linalg::matmul::matmul(
        ht.as_mut(),
        faer::Accum::Replace,
        g.as_ref(),
        zt.as_ref(),
        1.0,
        par,
    );
    let n = np * nq;
    let mut a = Mat::<f64>::zeros(n, n);
    let mut l = Mat::<f64>::zeros(n, mx);
    let xt = xf.transpose().to_owned(); // np x mx, a column per mode
    for q2 in 0..nq {
        for m in 0..mx {
            let xm = xt.col_as_slice(m);
            let col = l.col_as_slice_mut(m);
            for q in 0..nq {
                let h = ht[(m, q2 * nq + q)];
                for (c, x) in col[q * np..(q + 1) * np].iter_mut().zip(xm) {
                    *c = x * h;
                }
            }
        }
        faer::linalg::matmul::matmul(
            a.as_mut().submatrix_mut(0, q2 * np, n, np),
            faer::Accum::Replace,
            l.as_ref(),
            xf.as_ref(),
            1.0,
            par,
        );
    }
    a
}

/// $A x$ from the factors, without the assembled Gram matrix:
/// $A x = X^\top\big(g\circ (X\\,x\\,Y^\top)\big)Y$ with $x$ laid out $P\times Q$ (index $qP+p$).
pub(crate) fn gram_apply(xf: &Mat<f64>, yf: &Mat<f64>, g: &Mat<f64>, x: &[f64]) -> Vec<f64> {
    let (np, nq) = (xf.ncols(), yf.ncols());
    let xm = Mat::from_fn(np, nq, |p, q| x[q * np + p]);
    let mut d = xf * &xm * yf.transpose();
    for j in 0..d.ncols() {
        for i in 0..d.nrows() {
            d[(i, j)] *= g[(i, j)];
        }
    }
    rhs(xf.as_ref(), yf.as_ref(), d.as_ref())
}

/// The right side $b_{(p,q)} = \sum_{m,n} X_p(m)\\,w(m,n)\\,Y_q(n)$, as a vector indexed $qP+p$.
pub(crate) fn rhs(xf: MatRef<'_, f64>, yf: MatRef<'_, f64>, w: MatRef<'_, f64>) -> Vec<f64> {
    let wy = w * yf; // Mx x Q
    let b = xf.transpose() * wy; // P x Q
    let (np, nq) = (b.nrows(), b.ncols());
    let mut out = vec![0.0; np * nq];
    for q in 0..nq {
        for p in 0..np {
            out[q * np + p] = b[(p, q)];
        }
    }
    out
}

/// What `auto` settled on and why.
#[derive(Clone, Debug)]
pub(crate) struct ModeChoice {
    pub modes: usize,
    /// Bound on $\operatorname{tr}(A_\infty - A_M)/\operatorname{tr}(A_M)$.
    pub gram_tail: f64,
    /// Bound on $\\|b_\infty - b_M\\|/\\|b_M\\|$.
    pub rhs_tail: f64,
}

/// Bound on the trace of the Gram tail beyond `m` modes (see the module docs).
pub(crate) fn gram_tail_bound(grid: &PatchGrid, basis: &ModalBasis, m: usize) -> f64 {
    let (lx, ly) = (basis.membrane.length, basis.membrane.width);
    let ell = lx.max(ly);
    let mf = m as f64;
    let base = PI * PI / (42.0 * mf.powi(7)) + 1.0 / (9.0 * mf.powi(8));
    let stiff = 1.0 + basis.lambda * PI * PI * mf * mf / (ell * ell);
    (grid.nx * grid.ny) as f64 * 64.0 * ly * ell.powi(8) / (lx * PI.powi(10)) * base
        / (stiff * stiff)
}

/// The least $M$ for which the Gram trace tail is within `tol`, searched shell by shell.
pub(crate) fn modes_for_gram(
    grid: &PatchGrid,
    basis: &ModalBasis,
    tol: f64,
) -> Result<(usize, f64)> {
    // At least two modes per patch: X_p(m) repeats with period 2D_x in m (up to the decay
    // of s), so modes up to 2D are needed to see every direction that tells neighbouring
    // patches apart, however fast the trace converges (it converges at M ~ D when lambda
    // is large, and the design then misses the small-eigenvalue directions it relies on).
    let start = 2 * grid.nx.max(grid.ny);
    let mut probe = *basis;
    probe.modes_x = MAX_AUTO_MODES;
    probe.modes_y = MAX_AUTO_MODES;
    let parseval = basis.membrane.parseval();
    let xs: Vec<_> = (0..grid.nx)
        .map(|p| grid.patch(&basis.membrane, p, 0))
        .collect();
    let ys: Vec<_> = (0..grid.ny)
        .map(|q| grid.patch(&basis.membrane, 0, q))
        .collect();
    let xnorm = |m: usize| -> f64 {
        let k = probe.kx(m);
        xs.iter()
            .map(|pa| ((k * pa.cx).cos() * (k * pa.half_width_x).sin()).powi(2))
            .sum()
    };
    let ynorm = |n: usize| -> f64 {
        let k = probe.ky(n);
        ys.iter()
            .map(|pa| ((k * pa.cy).sin() * (k * pa.half_width_y).sin()).powi(2))
            .sum()
    };
    let c = 16.0 / (basis.membrane.length * basis.membrane.width);
    let g = |m: usize, n: usize| -> f64 {
        let f = probe.rate(m, n);
        let s = c / (probe.ky(n) * f) * probe.growth(f);
        parseval * s * s
    };
    let mut xn = vec![0.0; 1];
    let mut yn = vec![0.0; 1];
    let mut trace = 0.0;
    for m in 1..=MAX_AUTO_MODES {
        xn.push(xnorm(m));
        yn.push(ynorm(m));
        // the new shell max(i, j) = m
        trace += (1..=m)
            .zip(&yn[1..=m])
            .map(|(j, y)| g(m, j) * xn[m] * y)
            .sum::<f64>();
        trace += (1..m)
            .zip(&xn[1..m])
            .map(|(i, x)| g(i, m) * x * yn[m])
            .sum::<f64>();
        if m >= start {
            let tail = gram_tail_bound(grid, basis, m);
            if trace > 0.0 && tail <= tol * trace {
                return Ok((m, tail / trace));
            }
        }
    }
    Err(Error::NotConverged(format!(
        "the Gram matrix needs more than {MAX_AUTO_MODES} modes for a relative tolerance of {tol:e}"
    )))
}

/// Squared norm of the target's tail beyond the leading `m x m` block of `t`.
pub(crate) fn target_tail_sq(t: &Mat<f64>, parseval: f64, norm_sq: f64, m: usize) -> f64 {
    let mut s = 0.0;
    for j in 0..m {
        for i in 0..m {
            s += t[(i, j)] * t[(i, j)];
        }
    }
    (norm_sq - parseval * s).max(0.0)
}

/// Everything modal a design needs, at one mode count $M$ (both directions):
/// the response scale $s$, the factors $X$, $Y$ and the target coefficients $t$.
#[derive(Clone, Debug)]
pub(crate) struct ModalBlock {
    pub basis: ModalBasis,
    pub s: Mat<f64>,
    pub x: Mat<f64>,
    pub y: Mat<f64>,
    pub t: Mat<f64>,
}

impl ModalBlock {
    pub fn new(grid: &PatchGrid, basis: ModalBasis, target: &Target) -> ModalBlock {
        ModalBlock {
            s: basis.response_scale(),
            x: grid.x_factors(&basis),
            y: grid.y_factors(&basis),
            t: target.coefficients(&basis.membrane, basis.modes_x, basis.modes_y),
            basis,
        }
    }

    /// The leading $m\times m$ modes.
    pub fn restrict(&self, m: usize) -> ModalBlock {
        let mut basis = self.basis;
        basis.modes_x = m;
        basis.modes_y = m;
        let sub = |a: &Mat<f64>, r: usize, c: usize| a.as_ref().submatrix(0, 0, r, c).to_owned();
        ModalBlock {
            basis,
            s: sub(&self.s, m, m),
            x: sub(&self.x, m, self.x.ncols()),
            y: sub(&self.y, m, self.y.ncols()),
            t: sub(&self.t, m, m),
        }
    }

    /// $\tfrac{l_xl_y}{4}\\,s\circ t$, the modal weight of the right side.
    pub fn rhs_weight(&self) -> Mat<f64> {
        let c = self.basis.membrane.parseval();
        Mat::from_fn(self.s.nrows(), self.s.ncols(), |i, j| {
            c * self.s[(i, j)] * self.t[(i, j)]
        })
    }

    /// $\tfrac{l_xl_y}{4}\\,s^2$, the modal weight of the Gram matrix.
    pub fn gram_weight(&self) -> Mat<f64> {
        let c = self.basis.membrane.parseval();
        Mat::from_fn(self.s.nrows(), self.s.ncols(), |i, j| {
            c * self.s[(i, j)].powi(2)
        })
    }
}

/// Picks $M$ for both $A$ and $b$; returns it with the far block the bounds were taken at.
///
/// The right-side error is bounded in two parts: for some $M' \ge M$,
/// $\\|b_\infty - b_M\\| \le \\|b_{M'} - b_M\\| + \sqrt{\operatorname{tr}(A_\infty - A_{M'})}\\,
/// \\|t - t_{M'}\\|$; the first term is computed exactly, the second (Cauchy–Schwarz) is only
/// needed far out. $M'$ is first guessed from the target's tail at the Gram's $M$ (taken to
/// fall at least like $1/M$), then checked with the exact tail at $M'$ and grown by 25 %
/// until the bound holds; $M$ is the least mode count (by bisection) whose total bound
/// meets the tolerance.
pub(crate) fn auto_modes(
    grid: &PatchGrid,
    basis: &ModalBasis,
    target: &Target,
    tol: f64,
) -> Result<(ModeChoice, ModalBlock)> {
    let (m_gram, gram_rel) = modes_for_gram(grid, basis, tol)?;
    // trace(A_M) >= trace(A_{m_gram}) for M >= m_gram
    let trace_lower = gram_tail_bound(grid, basis, m_gram) / gram_rel;
    let parseval = basis.membrane.parseval();
    let norm_sq = target.norm_sq(&basis.membrane);
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let with_modes = |m: usize| {
        let mut b = *basis;
        b.modes_x = m;
        b.modes_y = m;
        b
    };
    let not_converged = || {
        Error::NotConverged(format!(
            "the right side needs more than {MAX_AUTO_MODES} modes for a relative tolerance of {tol:e}"
        ))
    };
    let first = ModalBlock::new(grid, with_modes(m_gram), target);
    let tail0 = target_tail_sq(&first.t, parseval, norm_sq, m_gram);
    let b0 = norm(&rhs(
        first.x.as_ref(),
        first.y.as_ref(),
        first.rhs_weight().as_ref(),
    ));
    // First guess for M': the target's tail energy decays at least like 1/M for an image
    // with jumps; the guess is verified below with the exact tail and grown if short.
    let mut far = (m_gram..=MAX_AUTO_MODES)
        .find(|&m| {
            let predicted_tail = tail0 * m_gram as f64 / m as f64;
            gram_tail_bound(grid, basis, m) * predicted_tail <= (0.5 * tol * b0).powi(2)
        })
        .ok_or_else(not_converged)?;
    loop {
        let block = if far > m_gram {
            ModalBlock::new(grid, with_modes(far), target)
        } else {
            first.clone()
        };
        let w = block.rhs_weight();
        let rhs_at = |m: usize| {
            rhs(
                block.x.as_ref().submatrix(0, 0, m, block.x.ncols()),
                block.y.as_ref().submatrix(0, 0, m, block.y.ncols()),
                w.as_ref().submatrix(0, 0, m, m),
            )
        };
        let b_far = rhs_at(far);
        let far_bound = (gram_tail_bound(grid, basis, far)
            * target_tail_sq(&block.t, parseval, norm_sq, far))
        .sqrt();
        // relative right-side bound at m (<= far)
        let bound_at = |m: usize| -> f64 {
            let bm = rhs_at(m);
            let diff: f64 = bm
                .iter()
                .zip(&b_far)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            let bn = norm(&bm);
            if bn > 0.0 {
                (diff + far_bound) / bn
            } else {
                f64::INFINITY
            }
        };
        let far_rel = bound_at(far);
        if far_rel <= tol {
            // bisection for the least m in [m_gram, far] meeting the tolerance
            let (mut lo, mut hi, mut hi_rel) = (m_gram, far, far_rel);
            let lo_rel = bound_at(lo);
            if lo_rel <= tol {
                hi = lo;
                hi_rel = lo_rel;
            }
            while hi - lo > 1 {
                let mid = usize::midpoint(lo, hi);
                let r = bound_at(mid);
                if r <= tol {
                    hi = mid;
                    hi_rel = r;
                } else {
                    lo = mid;
                }
            }
            return Ok((
                ModeChoice {
                    modes: hi,
                    gram_tail: gram_tail_bound(grid, basis, hi) / trace_lower,
                    rhs_tail: hi_rel,
                },
                block,
            ));
        }
        if far >= MAX_AUTO_MODES {
            return Err(not_converged());
        }
        far = ((far as f64 * 1.25).ceil() as usize).min(MAX_AUTO_MODES);
    }
}

/// Everything modal a design needs before its solve.
pub(crate) struct Setup {
    pub grid: PatchGrid,
    pub membrane: crate::model::basis::Membrane,
    /// The block the convergence bounds were taken on (evaluation modes $M_e$).
    pub far: ModalBlock,
    /// The solve's block ($M$ modes).
    pub block: ModalBlock,
    /// $\\|t\\|^2$.
    pub norm_sq: f64,
    pub mode_tol: Option<f64>,
    pub gram_tail: Option<f64>,
    pub rhs_tail: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::basis::Membrane;
    use crate::problem::quadrature::quadrature_gram;
    use crate::solvers::solve::helmert;

    fn basis(m: usize, lambda: f64, time: Option<f64>) -> ModalBasis {
        ModalBasis::square(Membrane::default(), m, lambda, time)
    }

    fn full_gram(grid: &PatchGrid, b: &ModalBasis) -> Mat<f64> {
        let block = ModalBlock::new(grid, *b, &Target::Bump);
        gram(&block.x, &block.y, &block.gram_weight())
    }

    fn max_abs(a: &Mat<f64>) -> f64 {
        let mut m = 0.0f64;
        for j in 0..a.ncols() {
            for i in 0..a.nrows() {
                m = m.max(a[(i, j)].abs());
            }
        }
        m
    }

    #[test]
    fn parseval_gram_equals_fine_quadrature() {
        // Fields truncated at M = 8 modes: the trapezoid rule on 33 nodes integrates every
        // product sin(mx) sin(m'x) with m, m' <= 8 exactly, so the two must agree to rounding.
        for (lambda, time) in [(0.0, None), (0.3, Some(0.05))] {
            let grid = PatchGrid::new(3, 2);
            let b = basis(8, lambda, time);
            let parseval = full_gram(&grid, &b);
            let (quad, _) = quadrature_gram(&grid, &b, &Target::Bump, 33);
            let diff = &parseval - &quad;
            let rel = max_abs(&diff) / max_abs(&parseval);
            assert!(rel < 1e-10, "relative difference {rel:e}");
        }
    }

    #[test]
    fn parseval_rhs_matches_quadrature_of_the_bump() {
        // The bump is not a finite sine series: the trapezoid rule converges like h^6 here.
        let grid = PatchGrid::square(3);
        let b = basis(12, 0.0, None);
        let block = ModalBlock::new(&grid, b, &Target::Bump);
        let exact = rhs(
            block.x.as_ref(),
            block.y.as_ref(),
            block.rhs_weight().as_ref(),
        );
        let (_, quad) = quadrature_gram(&grid, &b, &Target::Bump, 513);
        let scale = exact.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (e, q) in exact.iter().zip(&quad) {
            assert!((e - q).abs() < 1e-8 * scale, "{e} vs {q}");
        }
    }

    #[test]
    fn gram_has_rank_d2_minus_d_and_the_reduced_gram_is_definite() {
        let grid = PatchGrid::square(5);
        let b = basis(40, 0.0, None);
        let a = full_gram(&grid, &b);
        let ev = a.self_adjoint_eigenvalues(faer::Side::Lower).expect("evd");
        let top = ev.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let tol = a.nrows() as f64 * f64::EPSILON * top;
        assert_eq!(ev.iter().filter(|v| **v > tol).count(), 20);
        let block = ModalBlock::new(&grid, b, &Target::Bump);
        let xr = &block.x * helmert(5);
        let ar = gram(&xr, &block.y, &block.gram_weight());
        assert!(ar.llt(faer::Side::Lower).is_ok());
    }

    #[test]
    fn gram_tail_bound_holds_against_many_more_modes() {
        for (d, lambda) in [(4usize, 0.0), (8, 1e-3), (6, 10.0)] {
            let grid = PatchGrid::square(d);
            for m in [d, 2 * d, 5 * d] {
                let a_m = full_gram(&grid, &basis(m, lambda, None));
                let a_big = full_gram(&grid, &basis(12 * m, lambda, None));
                let tr = |a: &Mat<f64>| (0..a.nrows()).map(|i| a[(i, i)]).sum::<f64>();
                let tail = tr(&a_big) - tr(&a_m);
                let bound = gram_tail_bound(&grid, &basis(m, lambda, None), m);
                assert!(
                    tail <= bound,
                    "D={d} M={m}: tail {tail:e} > bound {bound:e}"
                );
            }
        }
    }

    #[test]
    fn auto_modes_meet_their_tolerance() {
        let grid = PatchGrid::square(6);
        for tol in [1e-4, 1e-6] {
            let (choice, far) =
                auto_modes(&grid, &basis(6, 0.0, None), &Target::Bump, tol).expect("converges");
            assert!(choice.gram_tail <= tol && choice.rhs_tail <= tol);
            let m = choice.modes;
            let tr = |a: &Mat<f64>| (0..a.nrows()).map(|i| a[(i, i)]).sum::<f64>();
            let a_m = full_gram(&grid, &basis(m, 0.0, None));
            let a_big = full_gram(&grid, &basis(6 * m, 0.0, None));
            assert!((tr(&a_big) - tr(&a_m)) / tr(&a_m) <= tol);
            let big = ModalBlock::new(&grid, basis(6 * m, 0.0, None), &Target::Bump);
            let b_big = rhs(big.x.as_ref(), big.y.as_ref(), big.rhs_weight().as_ref());
            let small = far.restrict(m);
            let b_m = rhs(
                small.x.as_ref(),
                small.y.as_ref(),
                small.rhs_weight().as_ref(),
            );
            let diff: f64 = b_big
                .iter()
                .zip(&b_m)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            let norm: f64 = b_m.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!(diff / norm <= tol, "rhs moved by {:e}", diff / norm);
        }
    }
}
