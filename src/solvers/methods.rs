//! The family of solvers behind `--method`, one interface.
//!
//! Forming $A = C^\top C$ squares the conditioning of the patch responses $C$ (in modal
//! space). The methods differ in how they meet that:
//!
//! - `normal`: Cholesky of the full $A$, gauge and all. $A$ is singular (rank $D^2 - D$),
//!   so this is expected to break down; the breakdown is reported, the design is empty.
//! - `eig-threshold`: the paper's route ([`crate::solvers::solve`]); it drops every eigenvalue under
//!   $n\epsilon\lambda_{max}$, which at large $\lambda$ removes directions that matter.
//! - `gauge`: exact gauge removal and Cholesky of $\hat A$ (condition $\kappa(C)^2$); when
//!   the Cholesky breaks down it says so and solves by `orthogonal` instead.
//! - `orthogonal`: exact gauge removal without forming $A$: the gauge-free responses
//!   $\hat C_{(m,n),(k,q)} = \sqrt{l_xl_y/4}\\; s(m,n)\hat X_k(m)Y_q(n)$ ($M^2$ rows for the
//!   $M$ modes of the solve, $(D_x-1)D_y$ columns) are factored by a column-pivoted QR and
//!   $\min\\|\hat C\hat a - \hat t\\|$ solved from it, so only $\kappa(\hat C)$ enters.
//! - `tikhonov`: $\min\\|C a - t\\|^2 + \mu\\|a\\|^2$, solved in the gauge-free space (the ridge
//!   kills the gauge components, so the two are the same problem). With no `--ridge`,
//!   $\mu$ is the corner of the L-curve $(\log\\|r(\mu)\\|, \log\\|a(\mu)\\|)$, both known in
//!   closed form from the eigen-decomposition $\hat A = V\Lambda V^\top$, $\beta = V^\top\hat b$:
//!   $\\|a\\|^2 = \sum\beta_k^2/(\lambda_k+\mu)^2$,
//!   $\\|r\\|^2 = \\|t\\|^2 - \sum\beta_k^2(\lambda_k+2\mu)/(\lambda_k+\mu)^2$.
//!
//! Every solve reports the rank it used, a condition estimate and the normal-equation
//! residual $\\|\hat A\hat a - \hat b\\|/(\\|\hat A\\|\_F\\|\hat a\\| + \\|\hat b\\|)$; a solve that
//! lost accuracy says so in its warnings.

use faer::linalg::solvers::SolveLstsqCore;
use faer::Mat;

use crate::error::{invalid, Result};
use crate::model::aliasing::synthesise;
use crate::problem::gram::Setup;
use crate::problem::gram::{gram, gram_apply, rhs};
use crate::problem::spectral::SpectralProblem;
use crate::solvers::solve::{
    cholesky_solve, eigen, helmert, inverse_norm1_estimate, norm1, relative_residual,
    residual_check, solve_eig_threshold, Method,
};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};

/// A normal-equation residual above this is far above rounding.
pub(crate) const RESIDUAL_WARNING: f64 = 1e-9;

/// $\kappa\,\epsilon$ past which a solve's amplitudes may be wrong in their third digit:
/// the condition estimate times the unit roundoff bounds the relative forward error of a
/// backward-stable solve. The gauge route falls back to the orthogonal method past it;
/// every other route warns.
pub(crate) const CONDITION_LOST: f64 = 1e-3;

/// True when a condition estimate says accuracy is lost ([`CONDITION_LOST`]).
pub(crate) fn condition_lost(cond: f64) -> bool {
    cond.is_nan() || cond * f64::EPSILON > CONDITION_LOST
}

/// True for a residual far above rounding (or not a number).
pub(crate) fn residual_lost(r: f64) -> bool {
    r.is_nan() || r > RESIDUAL_WARNING
}

/// What a solve produced.
pub(crate) struct Outcome {
    /// Amplitudes, index $qD_x + p$.
    pub amplitudes: Vec<f64>,
    pub rank: usize,
    pub condition: Option<f64>,
    pub residual: Option<f64>,
    pub ridge: Option<f64>,
    pub warnings: Vec<String>,
    /// The method broke down and produced no design.
    pub failed: bool,
    /// Milliseconds spent assembling the system (Gram matrix or square-root factor).
    pub assembly_ms: f64,
}

/// $a = (I_{D_y}\otimes Q)\hat a$.
fn expand(su: &Setup, q: &Mat<f64>, reduced: &[f64]) -> Vec<f64> {
    let grid = &su.grid;
    let nk = grid.nx - 1;
    let mut amp = vec![0.0; grid.len()];
    for qq in 0..grid.ny {
        for p in 0..grid.nx {
            amp[qq * grid.nx + p] = (0..nk).map(|k| q[(p, k)] * reduced[qq * nk + k]).sum();
        }
    }
    amp
}

/// The gauge-reduced system $(\hat A, \hat b)$ and the Helmert basis.
/// The gauge-reduced system: $\hat A$, $\hat b$, the Helmert basis $Q$, $\hat X = XQ$ and
/// the Gram weight $g$ (kept for applying $\hat A$ from its factors).
struct Reduced {
    a: Mat<f64>,
    b: Vec<f64>,
    q: Mat<f64>,
    xf: Mat<f64>,
    gw: Mat<f64>,
}

fn reduced_system(su: &Setup) -> Reduced {
    let block = &su.block;
    let q = helmert(su.grid.nx);
    let xf = &block.x * &q;
    let gw = block.gram_weight();
    let a = gram(&xf, &block.y, &gw);
    let b = rhs(xf.as_ref(), block.y.as_ref(), block.rhs_weight().as_ref());
    Reduced { a, b, q, xf, gw }
}

/// The full, gauge-singular system $(A, b)$ of eq. (5.3).
pub(crate) fn full_system(su: &Setup) -> (Mat<f64>, Vec<f64>) {
    let block = &su.block;
    let a = gram(&block.x, &block.y, &block.gram_weight());
    let b = rhs(
        block.x.as_ref(),
        block.y.as_ref(),
        block.rhs_weight().as_ref(),
    );
    (a, b)
}

/// Solves the least-squares design of `su` by `method`.
pub(crate) fn solve_design(su: &Setup, method: Method, ridge: Option<f64>) -> Result<Outcome> {
    let block = &su.block;
    let clock = crate::stopwatch::Stopwatch::start();
    let lap = || clock.ms();
    let dim = su.grid.gauge_free_dim();
    let mut out = match method {
        Method::Gauge => {
            let Reduced { a, b, q, xf, gw } = reduced_system(su);
            let assembly_ms = lap();
            // the factorisation is in place: the residual check applies A from its factors
            // (which also checks the assembly)
            let apply = |v: &[f64]| gram_apply(&xf, &block.y, &gw, v);
            let norm = crate::solvers::solve::spd_norm2(a.nrows(), &apply);
            match cholesky_solve(a, &b) {
                Ok((_, cond)) if condition_lost(cond) => {
                    // Cholesky ran, but on a system too ill-conditioned for its answer
                    let mut o = orthogonal(su);
                    o.warnings.push(format!(
                        "gauge: the gauge-reduced Gram matrix has condition estimate {cond:.1e} (kappa eps = {:.1e} > {CONDITION_LOST:e}: its amplitudes could be wrong in their leading digits); solved by the orthogonal method instead, on the responses themselves (condition {:.1e})",
                        cond * f64::EPSILON,
                        o.condition.unwrap_or(f64::NAN)
                    ));
                    o
                }
                Ok((x, cond)) => Outcome {
                    residual: Some(relative_residual(&apply(&x), &x, &b, norm)),
                    amplitudes: expand(su, &q, &x),
                    rank: x.len(),
                    condition: Some(cond),
                    ridge: None,
                    warnings: vec![],
                    failed: false,
                    assembly_ms,
                },
                Err(()) => {
                    // the squared conditioning defeated Cholesky: use the square-root factor
                    let mut o = orthogonal(su);
                    o.warnings.push(format!(
                        "gauge: Cholesky of the gauge-reduced Gram matrix broke down (its condition is the square of the responses', here ~{:.0e}); solved by the orthogonal method instead",
                        o.condition.unwrap_or(f64::NAN).powi(2)
                    ));
                    o
                }
            }
        }
        Method::Normal => {
            let (a, b) = full_system(su);
            let assembly_ms = lap();
            match cholesky_solve(a.clone(), &b) {
                Ok((x, cond)) => Outcome {
                    residual: Some(residual_check(&a, &x, &b)),
                    amplitudes: x,
                    rank: su.grid.len(),
                    condition: Some(cond),
                    ridge: None,
                    warnings: vec![format!(
                        "normal: Cholesky of the singular full Gram matrix (rank {dim} of {}) did not break down; its amplitudes carry an arbitrary gauge",
                        su.grid.len()
                    )],
                    failed: false,
                    assembly_ms,
                },
                Err(()) => Outcome {
                    amplitudes: vec![0.0; su.grid.len()],
                    rank: 0,
                    condition: None,
                    residual: None,
                    ridge: None,
                    warnings: vec![format!(
                        "normal: Cholesky of the full Gram matrix broke down: it is singular (rank {dim} of {}, one gauge direction per x-row); no design",
                        su.grid.len()
                    )],
                    failed: true,
                    assembly_ms,
                },
            }
        }
        Method::EigThreshold => {
            let (a, b) = full_system(su);
            let assembly_ms = lap();
            let sol = solve_eig_threshold(&a, &b)?;
            Outcome {
                residual: Some(residual_check(&a, &sol.x, &b)),
                amplitudes: sol.x,
                rank: sol.rank,
                condition: sol.condition,
                ridge: None,
                warnings: sol.warnings,
                failed: false,
                assembly_ms,
            }
        }
        Method::Spectral => {
            let p = SpectralProblem::new(
                &su.grid,
                &block.basis,
                crate::target::ColumnReader::dense(&block.t),
            );
            let assembly_ms = lap();
            let amplitudes = synthesise(&su.grid, &p.solve());
            Outcome {
                residual: Some(p.residual_check(&amplitudes)),
                amplitudes,
                rank: p.rank(),
                condition: p.condition(),
                ridge: None,
                warnings: vec![],
                failed: false,
                assembly_ms,
            }
        }
        Method::Orthogonal => orthogonal(su),
        Method::Tikhonov => tikhonov(su, ridge)?,
    };
    if !out.failed {
        if out.rank < dim {
            out.warnings.push(format!(
                "{}: the solve used rank {} of the {dim} gauge-free directions; the design may be far from the best achievable",
                method.name(),
                out.rank
            ));
        }
        if let Some(c) = out.condition {
            if condition_lost(c) && !out.warnings.iter().any(|w| w.contains("kappa eps")) {
                out.warnings.push(format!(
                    "{}: condition estimate {c:.1e} (kappa eps = {:.1e} > {CONDITION_LOST:e}): the amplitudes may be wrong in their leading digits",
                    method.name(),
                    c * f64::EPSILON
                ));
            }
        }
        if let Some(r) = out.residual {
            if residual_lost(r) {
                out.warnings.push(format!(
                    "{}: normal-equation residual {r:.1e} is far above rounding: the amplitudes do not solve A a = b",
                    method.name()
                ));
            }
        }
    }
    Ok(out)
}

/// Column-pivoted QR of the gauge-free responses.
fn orthogonal(su: &Setup) -> Outcome {
    let clock = crate::stopwatch::Stopwatch::start();
    let block = &su.block;
    let q = helmert(su.grid.nx);
    let xf = &block.x * &q; // M x nk
    let (m, nk, ny) = (block.basis.modes_x, xf.ncols(), su.grid.ny);
    let w = su.membrane.parseval().sqrt();
    // rows (m, n) -> n*M + m ; columns (k, q) -> q*nk + k
    let mut c = Mat::<f64>::zeros(m * m, nk * ny);
    for qq in 0..ny {
        for k in 0..nk {
            let col = c.col_as_slice_mut(qq * nk + k);
            for n in 0..m {
                let yv = w * block.y[(n, qq)];
                for mi in 0..m {
                    col[n * m + mi] = block.s[(mi, n)] * xf[(mi, k)] * yv;
                }
            }
        }
    }
    let mut t = Mat::from_fn(m * m, 1, |r, _| w * block.t[(r % m, r / m)]);
    let tvec: Vec<f64> = (0..m * m).map(|r| t[(r, 0)]).collect();
    let assembly_ms = clock.ms();
    let qr = c.col_piv_qr();
    let r = qr.R();
    let nd = r.nrows().min(r.ncols());
    let diag: Vec<f64> = (0..nd).map(|i| r[(i, i)].abs()).collect();
    let top = diag.iter().copied().fold(0.0, f64::max);
    let tol = (m * m).max(nk * ny) as f64 * f64::EPSILON * top;
    let rank = diag.iter().filter(|d| **d > tol).count();
    // cond_1(R) = |R|_1 est|R^-1|_1: the conditioning of the responses themselves
    let rsq = r.submatrix(0, 0, nd, nd);
    let rinv = inverse_norm1_estimate(
        nd,
        |v| solve_upper_triangular_in_place(rsq, v.as_mut(), faer::Par::Seq),
        |v| solve_lower_triangular_in_place(rsq.transpose(), v.as_mut(), faer::Par::Seq),
    );
    let condition = norm1(&rsq.to_owned()) * rinv;
    qr.solve_lstsq_in_place_with_conj(faer::Conj::No, t.as_mut());
    let x: Vec<f64> = (0..nk * ny).map(|i| t[(i, 0)]).collect();
    // normal-equation residual from the factor: C^T (C x - t)
    let xm = Mat::from_fn(x.len(), 1, |i, _| x[i]);
    let cx = &c * &xm;
    let res = Mat::from_fn(m * m, 1, |i, _| cx[(i, 0)] - tvec[i]);
    let g = c.transpose() * &res;
    let ctt = c.transpose() * Mat::from_fn(m * m, 1, |i, _| tvec[i]);
    // the backward error of the normal equations C^T C x = C^T t, as every route reports
    let ctc = |v: &[f64]| {
        let cv = &c * Mat::from_fn(v.len(), 1, |i, _| v[i]);
        let back = c.transpose() * cv;
        (0..v.len()).map(|i| back[(i, 0)]).collect::<Vec<f64>>()
    };
    let ax: Vec<f64> = (0..x.len()).map(|i| g[(i, 0)] + ctt[(i, 0)]).collect();
    let rhs: Vec<f64> = (0..x.len()).map(|i| ctt[(i, 0)]).collect();
    let residual = relative_residual(
        &ax,
        &x,
        &rhs,
        crate::solvers::solve::spd_norm2(x.len(), &ctc),
    );
    let mut warnings = vec![];
    if rank < nd {
        warnings.push(format!(
            "orthogonal: R's diagonal falls below {tol:.1e} after {rank} of {nd} columns (numerical rank {rank}); the least-squares solve used all {nd}, so the directions below rounding carry noise"
        ));
    }
    Outcome {
        amplitudes: expand(su, &q, &x),
        // the solve used every column of R: that is the rank it reports
        rank: nd,
        condition: Some(condition),
        residual: Some(residual),
        ridge: None,
        warnings,
        failed: false,
        assembly_ms,
    }
}

/// Ridge regression in the gauge-free space; $\mu$ from the L-curve unless given.
fn tikhonov(su: &Setup, ridge: Option<f64>) -> Result<Outcome> {
    let clock = crate::stopwatch::Stopwatch::start();
    let Reduced { a, b, q, .. } = reduced_system(su);
    let assembly_ms = clock.ms();
    let n = a.nrows();
    if let Some(mu) = ridge {
        let mut am = a.clone();
        for i in 0..n {
            am[(i, i)] += mu;
        }
        let (x, cond) = cholesky_solve(am.clone(), &b)
            .map_err(|()| invalid(format!("tikhonov: A + {mu:e} I is not positive definite")))?;
        return Ok(Outcome {
            amplitudes: expand(su, &q, &x),
            rank: n,
            condition: Some(cond),
            residual: Some(residual_check(&am, &x, &b)),
            ridge: Some(mu),
            warnings: vec![],
            failed: false,
            assembly_ms,
        });
    }
    let (lam, v) = eigen(&a)?;
    let beta: Vec<f64> = (0..n)
        .map(|k| (0..n).map(|i| v[(i, k)] * b[i]).sum())
        .collect();
    let lmax = lam.iter().copied().fold(0.0, f64::max);
    let c = su.norm_sq;
    let curve = |mu: f64| -> (f64, f64) {
        let (mut an, mut fit) = (0.0, 0.0);
        for k in 0..n {
            let d = lam[k].max(0.0) + mu;
            an += beta[k].powi(2) / (d * d);
            fit += beta[k].powi(2) * (lam[k].max(0.0) + 2.0 * mu) / (d * d);
        }
        (((c - fit).max(c * 1e-300)).sqrt().ln(), an.sqrt().ln())
    };
    // log-spaced scan over 16 decades below lambda_max; corner = largest curvature
    let steps = 161;
    let mus: Vec<f64> = (0..steps)
        .map(|i| lmax * 10f64.powf(-16.0 + 16.0 * i as f64 / (steps - 1) as f64))
        .collect();
    let pts: Vec<(f64, f64)> = mus.iter().map(|&mu| curve(mu)).collect();
    let mut best = (f64::NEG_INFINITY, mus[steps / 2]);
    for i in 1..steps - 1 {
        let (x0, y0) = pts[i - 1];
        let (x1, y1) = pts[i];
        let (x2, y2) = pts[i + 1];
        // curvature of the polyline through three points (Menger curvature), signed so the
        // L's corner (turning from the vertical to the horizontal branch) is positive
        let area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0);
        let d = ((x1 - x0).hypot(y1 - y0) * (x2 - x1).hypot(y2 - y1) * (x2 - x0).hypot(y2 - y0))
            .max(1e-300);
        let kappa = 2.0 * area / d;
        if kappa > best.0 {
            best = (kappa, mus[i]);
        }
    }
    let mu = best.1;
    let mut warnings = Vec::new();
    if best.0 <= 0.0 {
        // the curve never turns towards the horizontal branch: no corner to pick
        warnings.push(format!(
            "the L-curve has no corner over the 16 decades below the largest eigenvalue: the ridge {mu:.3e} is the middle of the scan, not a corner; give --ridge"
        ));
    }
    let mut x = vec![0.0; n];
    for k in 0..n {
        let coef = beta[k] / (lam[k].max(0.0) + mu);
        for (i, xi) in x.iter_mut().enumerate() {
            *xi += v[(i, k)] * coef;
        }
    }
    let mut am = a;
    for i in 0..n {
        am[(i, i)] += mu;
    }
    let lmin = lam.iter().copied().fold(f64::INFINITY, f64::min).max(0.0);
    Ok(Outcome {
        amplitudes: expand(su, &q, &x),
        rank: n,
        condition: Some((lmax + mu) / (lmin + mu)),
        residual: Some(residual_check(&am, &x, &b)),
        ridge: Some(mu),
        warnings,
        failed: false,
        assembly_ms,
    })
}
