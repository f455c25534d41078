//! The splitting route's ADMM: its problem as the engine's [`Splitting`] and its $x$-step
//! (exact in the eigenbasis without pairs, else preconditioned conjugate gradients), on
//! the one engine of [`crate::solvers::kernels`].

use super::problem::Problem;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::solvers::kernels::{
    self, preconditioned_cg, AdmmState, AdmmStop, Splitting, XStep, SIGMA,
};

/// The starting point: the unconstrained minimiser projected, zero multipliers.
pub(super) fn start(prob: &Problem) -> AdmmState {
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
    AdmmState::start(x, zp)
}

impl Splitting for Problem<'_> {
    fn lo(&self) -> &[f64] {
        &self.lo
    }
    fn hi(&self) -> &[f64] {
        &self.hi
    }
    fn pair_limit(&self, k: usize) -> f64 {
        self.pairs[k].d
    }
    fn diff(&self, x: &[f64]) -> Vec<f64> {
        Problem::diff(self, x)
    }
    fn add_diff_t(&self, w: &[f64], out: &mut [f64]) {
        Problem::add_diff_t(self, w, out);
    }
    fn hessian(&self, x: &[f64]) -> Vec<f64> {
        self.apply(x).iter().map(|v| self.scale * v).collect()
    }
    fn linear(&self) -> Vec<f64> {
        self.q().iter().map(|v| self.scale * v).collect()
    }
    fn l1(&self) -> f64 {
        self.scale * self.l1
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

/// The route's $x$-step: the last answer is the next one's start, in the eigenbasis, or on
/// a weighted objective in patch space.
struct Step<'p, 'a> {
    prob: &'p Problem<'a>,
    vt: Vec<f64>,
}

impl XStep for Step<'_, '_> {
    fn begin(&mut self, x: &[f64]) {
        self.vt = if self.prob.weighted.is_some() {
            x.to_vec()
        } else {
            self.prob.op.modes_of(x)
        };
    }

    fn solve(&mut self, rho: f64, b: &[f64], eps: f64) -> (Vec<f64>, usize, usize) {
        let prob = self.prob;
        if prob.weighted.is_some() {
            let tol = (0.1 * eps).clamp(1e-10, 1e-4);
            let its = weighted_pcg(prob, rho, b, &mut self.vt, tol);
            return (self.vt.clone(), its, its + 1);
        }
        let bm = prob.op.modes_of(b);
        let its = if prob.pairs.is_empty() {
            // the system is diagonal in the eigenbasis
            for ((v, b), m) in self.vt.iter_mut().zip(&bm).zip(prob.op.eigenvalues()) {
                *v = b / (prob.scale * m + SIGMA + rho);
            }
            1
        } else {
            let tol = (0.1 * eps).clamp(1e-12, 1e-6);
            pcg(prob, rho, &bm, &mut self.vt, tol)
        };
        (prob.op.patches_of(&self.vt), its, 0)
    }
}

/// ADMM iterations until the relative residuals fall below `eps` (the engine of
/// [`crate::solvers::kernels`]); past [`MAX_ADMM`](crate::solvers::kernels::admm::MAX_ADMM)
/// iterations the polish may still certify the iterate, past the deadline the route stops.
pub(super) fn iterate(
    prob: &Problem,
    s: &mut AdmmState,
    eps: f64,
    deadline: Instant,
) -> Result<()> {
    let mut step = Step {
        prob,
        vt: Vec::new(),
    };
    match kernels::iterate(prob, &mut step, s, eps, deadline, None)? {
        AdmmStop::Converged | AdmmStop::IterationLimit => Ok(()),
        AdmmStop::Deadline | AdmmStop::ProductBudget => {
            Err(out_of_time(s.iterations, s.residual()))
        }
    }
}

/// An ADMM state to start from (a budget's multiplier search: the last solve's, at a
/// nearby multiplier), with the scaling its multipliers are in.
#[derive(Clone)]
pub(crate) struct Warm {
    pub(super) admm: AdmmState,
    pub(super) scale: f64,
}

/// The error of a run past its time budget.
pub(super) fn out_of_time(iterations: usize, reached: f64) -> Error {
    Error::StoppedShort(format!(
        "the constrained design's splitting route ran past its time budget after {iterations} ADMM iterations (residual or gap {reached:.1e}); nothing was written"
    ))
}
