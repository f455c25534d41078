//! The ADMM of the splitting route: the $x$-step (exact in the eigenbasis without pairs,
//! else preconditioned conjugate gradients), the relaxed $z$- and $y$-steps, the residuals
//! and the $\rho$ update.

#![allow(clippy::needless_range_loop)]

use super::problem::Problem;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::solvers::kernels::{inf_norm, preconditioned_cg, ALPHA, MAX_ADMM, SIGMA};

/// The ADMM state.
#[derive(Clone)]
pub(super) struct Admm {
    pub(super) x: Vec<f64>,
    pub(super) zb: Vec<f64>,
    pub(super) zp: Vec<f64>,
    pub(super) yb: Vec<f64>,
    pub(super) yp: Vec<f64>,
    pub(super) rho: f64,
    pub(super) iterations: usize,
    pub(super) cg: usize,
    pub(super) primal: f64,
    pub(super) dual: f64,
}

/// The starting point: the unconstrained minimiser projected, zero multipliers.
pub(super) fn start(prob: &Problem) -> Admm {
    // (on a weighted objective from zero: its unweighted minimiser clipped, tried, took
    // the weighted active-set route's ADMM on the step channel from 210 iterations to 3970)
    let x0 = match prob.weighted {
        Some(_) => vec![0.0; prob.n()],
        None => prob.op.minimiser(),
    };
    let x: Vec<f64> = x0
        .iter()
        .zip(prob.lo.iter().zip(&prob.hi))
        .map(|(v, (l, h))| v.clamp(*l, *h))
        .collect();
    let zp: Vec<f64> = prob
        .diff(&x)
        .iter()
        .zip(&prob.pairs)
        .map(|(v, p)| v.clamp(-p.d, p.d))
        .collect();
    Admm {
        zb: x.clone(),
        yb: vec![0.0; x.len()],
        yp: vec![0.0; zp.len()],
        zp,
        x,
        rho: 0.1,
        iterations: 0,
        cg: 0,
        primal: f64::INFINITY,
        dual: f64::INFINITY,
    }
}

/// The $x$-step's matrix in the eigenbasis, $U(\tilde P + \sigma I + \rho(I + D^\top D))U^\top$,
/// applied to `v`: the diagonal, and $D^\top D$ through one transform each way.
fn system(prob: &Problem, rho: f64, v: &[f64]) -> Vec<f64> {
    let x = prob.op.patches_of(v);
    let dx: Vec<f64> = prob.diff(&x).iter().map(|a| rho * a).collect();
    let mut ddx = vec![0.0; x.len()];
    prob.add_diff_t(&dx, &mut ddx);
    let mut out = prob.op.modes_of(&ddx);
    for ((o, a), m) in out.iter_mut().zip(v).zip(prob.op.eigenvalues()) {
        *o += (prob.scale * m + SIGMA + rho) * a;
    }
    out
}

/// The $x$-step's preconditioner in the eigenbasis, $(\tilde\mu + \sigma + \rho + \rho m)^{-1}$
/// (module docs).
pub(super) fn preconditioner(prob: &Problem, rho: f64) -> Vec<f64> {
    let shift = SIGMA + rho + rho * prob.degree;
    prob.op
        .eigenvalues()
        .iter()
        .map(|m| 1.0 / (prob.scale * m + shift))
        .collect()
}

/// Conjugate gradients on [`system`] in the eigenbasis, preconditioned by its diagonal
/// with $D^\top D$ taken as $mI$ (module docs), from `v` to relative residual `tol`.
fn pcg(prob: &Problem, rho: f64, b: &[f64], v: &mut [f64], tol: f64) -> usize {
    let diag = preconditioner(prob, rho);
    let precond = |r: &[f64]| -> Vec<f64> { r.iter().zip(&diag).map(|(a, d)| a * d).collect() };
    preconditioned_cg(|p| system(prob, rho, p), precond, b, v, tol)
}

/// On a weighted objective: conjugate gradients in patch space on
/// $(\tilde P + \sigma I + \rho(I + D^\top D))x = b$ from `x`, preconditioned by
/// $U^\top(\tilde\mu_1 + \sigma + \rho + \rho m)^{-1}U$ (module docs, **Weighted**).
fn weighted_pcg(prob: &Problem, rho: f64, b: &[f64], x: &mut [f64], tol: f64) -> usize {
    let diag = preconditioner(prob, rho);
    let precond = |r: &[f64]| -> Vec<f64> {
        let mut v = prob.op.modes_of(r);
        for (a, d) in v.iter_mut().zip(&diag) {
            *a *= d;
        }
        prob.op.patches_of(&v)
    };
    let apply = |p: &[f64]| -> Vec<f64> {
        let dx: Vec<f64> = prob.diff(p).iter().map(|a| rho * a).collect();
        let mut out = prob.apply(p);
        for (o, a) in out.iter_mut().zip(p) {
            *o = prob.scale * *o + (SIGMA + rho) * a;
        }
        prob.add_diff_t(&dx, &mut out);
        out
    };
    preconditioned_cg(apply, precond, b, x, tol)
}

/// ADMM iterations until the relative residuals fall below `eps` (module docs).
pub(super) fn iterate(prob: &Problem, s: &mut Admm, eps: f64, deadline: Instant) -> Result<()> {
    let n = prob.n();
    let qs: Vec<f64> = prob.q().iter().map(|v| prob.scale * v).collect();
    let qn = inf_norm(&qs);
    let weighted = prob.weighted.is_some();
    // the last x-step's answer, the next one's start: in the eigenbasis, or on a weighted
    // objective in patch space
    let mut vt = if weighted {
        s.x.clone()
    } else {
        prob.op.modes_of(&s.x)
    };
    let mut since_rho = 0;
    loop {
        // x-step
        let mut rhs: Vec<f64> = (0..n)
            .map(|i| SIGMA * s.x[i] - qs[i] + s.rho * s.zb[i] - s.yb[i])
            .collect();
        let w: Vec<f64> = s.zp.iter().zip(&s.yp).map(|(z, y)| s.rho * z - y).collect();
        prob.add_diff_t(&w, &mut rhs);
        let xt = if weighted {
            let tol = (0.1 * eps).clamp(1e-10, 1e-4);
            s.cg += weighted_pcg(prob, s.rho, &rhs, &mut vt, tol);
            vt.clone()
        } else {
            let bm = prob.op.modes_of(&rhs);
            if prob.pairs.is_empty() {
                // the system is diagonal in the eigenbasis
                for ((v, b), m) in vt.iter_mut().zip(&bm).zip(prob.op.eigenvalues()) {
                    *v = b / (prob.scale * m + SIGMA + s.rho);
                }
                s.cg += 1;
            } else {
                let tol = (0.1 * eps).clamp(1e-12, 1e-6);
                s.cg += pcg(prob, s.rho, &bm, &mut vt, tol);
            }
            prob.op.patches_of(&vt)
        };
        let dxt = prob.diff(&xt);
        // relaxed z- and y-steps
        // the prox of the L1 penalty within the box: the soft threshold, clipped
        let kink = prob.scale * prob.l1 / s.rho;
        for i in 0..n {
            let w = ALPHA * xt[i] + (1.0 - ALPHA) * s.zb[i];
            let v = w + s.yb[i] / s.rho;
            let v = v.signum() * (v.abs() - kink).max(0.0);
            let z = v.clamp(prob.lo[i], prob.hi[i]);
            s.yb[i] += s.rho * (w - z);
            s.zb[i] = z;
            s.x[i] = ALPHA * xt[i] + (1.0 - ALPHA) * s.x[i];
        }
        for (k, p) in prob.pairs.iter().enumerate() {
            let w = ALPHA * dxt[k] + (1.0 - ALPHA) * s.zp[k];
            let z = (w + s.yp[k] / s.rho).clamp(-p.d, p.d);
            s.yp[k] += s.rho * (w - z);
            s.zp[k] = z;
        }
        s.iterations += 1;
        since_rho += 1;
        if s.iterations % 10 != 0 {
            continue;
        }
        // residuals
        let dx = prob.diff(&s.x);
        let rp =
            s.x.iter()
                .zip(&s.zb)
                .map(|(a, b)| (a - b).abs())
                .chain(dx.iter().zip(&s.zp).map(|(a, b)| (a - b).abs()))
                .fold(0.0, f64::max);
        let px: Vec<f64> = prob.apply(&s.x).iter().map(|v| prob.scale * v).collect();
        let mut aty = s.yb.clone();
        prob.add_diff_t(&s.yp, &mut aty);
        let rd = (0..n)
            .map(|i| (px[i] + qs[i] + aty[i]).abs())
            .fold(0.0, f64::max);
        let pscale = inf_norm(&s.x)
            .max(inf_norm(&dx))
            .max(inf_norm(&s.zb))
            .max(inf_norm(&s.zp))
            .max(f64::MIN_POSITIVE);
        let dscale = inf_norm(&px)
            .max(inf_norm(&aty))
            .max(qn)
            .max(f64::MIN_POSITIVE);
        s.primal = rp / pscale;
        s.dual = rd / dscale;
        if !(s.primal.is_finite() && s.dual.is_finite()) {
            return Err(Error::LinearAlgebra(
                "the constrained design's ADMM produced non-finite residuals".into(),
            ));
        }
        if s.primal <= eps && s.dual <= eps {
            return Ok(());
        }
        if Instant::now() > deadline {
            return Err(out_of_time(s.iterations, s.primal.max(s.dual)));
        }
        if s.iterations >= MAX_ADMM {
            // the polish may still certify an answer from here
            return Ok(());
        }
        if since_rho >= 50 {
            let ratio = (s.primal / s.dual.max(1e-300)).sqrt();
            if !(0.2..=5.0).contains(&ratio) {
                s.rho = (s.rho * ratio).clamp(1e-6, 1e6);
                since_rho = 0;
            }
        }
    }
}

/// An ADMM state to start from (a budget's multiplier search: the last solve's, at a
/// nearby multiplier), with the scaling its multipliers are in.
#[derive(Clone)]
pub(crate) struct Warm {
    pub(super) admm: Admm,
    pub(super) scale: f64,
}

/// The error of a run past its time budget.
pub(super) fn out_of_time(iterations: usize, reached: f64) -> Error {
    Error::StoppedShort(format!(
        "the constrained design's splitting route ran past its time budget after {iterations} ADMM iterations (residual or gap {reached:.1e}); nothing was written"
    ))
}
