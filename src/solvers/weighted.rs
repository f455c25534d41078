//! The weighted design's solve: conjugate gradients on $Ha = b$ preconditioned by the exact
//! unweighted solve $H_1^+$, on a model over fewer modes, then iterative refinement on the
//! full objective ([`crate::problem::weights`], **Solve**).

use crate::error::{Error, Result};
use crate::problem::weights::WeightedObjective;
use crate::vector::{dot, norm};

/// When a conjugate-gradient solve stops.
#[derive(Clone, Copy, Debug)]
struct Stop {
    /// $\\|r\\|/\\|\text{rhs}\\|$ reached.
    residual: f64,
    /// The objective's decrease moved by at most this share of itself over `window`
    /// iterations.
    settle: f64,
    window: usize,
    max_iter: usize,
}

/// The first solve: the objective to $10^{-8}$ of itself.
const FIRST: Stop = Stop {
    residual: 1e-12,
    settle: 1e-8,
    window: 3,
    max_iter: 3000,
};

/// A correction: its decrease to a percent (the correction only needs to be about right;
/// the next one fixes what it missed).
const CORRECTION: Stop = Stop {
    residual: 1e-3,
    settle: 1e-2,
    window: 3,
    max_iter: 3000,
};

/// The solve stops when one more correction would lower the objective by less than this
/// share of it.
pub(crate) const WEIGHTED_GAP_REL: f64 = 1e-6;

/// At most this many corrections.
const MAX_REFINEMENTS: usize = 8;

/// The answer of [`solve`].
pub(crate) struct WeightedSolve {
    pub x: Vec<f64>,
    pub iterations: usize,
    pub refinements: usize,
    pub relative_residual: f64,
    pub gap_estimate: f64,
    /// $E_w$ with the true weight at `x`.
    pub error_sq: f64,
}

/// Minimises $E_w$ over all of this objective's modes.
///
/// `model` (the same objective with the quadrature over fewer modes, the rest
/// unweighted; this objective itself when `None`) is solved by conjugate gradients
/// preconditioned by $H_1^+$. The answer is then corrected by iterative refinement:
/// with $r = b - Ha$ of this objective, the model solves $H_s\delta = r$ and $a + \delta$
/// is the next answer. $r^\top\delta/c_w$ is the decrease the correction brings (exactly
/// so when $H_s = H$), an estimate of the gap; the loop stops at the answer where it is
/// below [`WEIGHTED_GAP_REL`] of $E_w$, without the correction. Each correction costs
/// one product with this objective, the first solve none.
pub(crate) fn solve(
    op: &WeightedObjective,
    model: Option<&WeightedObjective>,
) -> Result<WeightedSolve> {
    let n = op.grid().len();
    let model = model.unwrap_or(op);
    let bn = norm(&op.b);
    if bn == 0.0 {
        return Ok(WeightedSolve {
            x: vec![0.0; n],
            iterations: 0,
            refinements: 0,
            relative_residual: 0.0,
            gap_estimate: 0.0,
            error_sq: 1.0,
        });
    }
    let (mut x, mut iterations, _) = cg(model, &op.b, 1.0, FIRST)?;
    let mut refinements = 0;
    loop {
        let (hx, error_sq) = op.apply_and_error(&x);
        let r: Vec<f64> = op.b.iter().zip(&hx).map(|(b, h)| b - h).collect();
        let e = 1.0 - (dot(&op.b, &x) + dot(&r, &x)) / op.c;
        let (delta, it, _) = cg(model, &r, 0.0, CORRECTION)?;
        iterations += it;
        let gap = dot(&r, &delta) / op.c / e.abs().max(f64::MIN_POSITIVE);
        if gap <= WEIGHTED_GAP_REL {
            return Ok(WeightedSolve {
                x,
                iterations,
                refinements,
                relative_residual: norm(&r) / bn,
                gap_estimate: gap,
                error_sq,
            });
        }
        if refinements == MAX_REFINEMENTS {
            return Err(Error::NotConverged(format!(
                "the weighted design's refinement did not settle in {MAX_REFINEMENTS} corrections (estimated gap {gap:.1e} of the objective)"
            )));
        }
        for (a, d) in x.iter_mut().zip(&delta) {
            *a += d;
        }
        refinements += 1;
    }
}

/// Conjugate gradients on $H\delta = \text{rhs}$ from zero, preconditioned by $H_1^+$:
/// (δ, iterations, achieved relative residual).
///
/// CG lowers $\phi(\delta) = \delta^\top H\delta - 2\\,\text{rhs}^\top\delta$ at every step,
/// $-\phi(\delta_k) = \text{rhs}^\top\delta_k + r_k^\top\delta_k$ with no extra product;
/// `offset` + $\phi/c_w$ is the objective followed (1 for the first solve, where it is
/// $E_w$; 0 for a correction, its decrease). The solve stops when the residual reaches
/// `stop.residual` or that objective moved by at most `stop.settle` of itself over
/// `stop.window` iterations (a zero-weight region leaves nearly free directions, where
/// the residual falls slowly while the objective has long settled); past
/// `stop.max_iter` it is an error. Starting from zero in the range of $H_1^+$, the
/// iterates never enter the gauge.
fn cg(
    op: &WeightedObjective,
    rhs: &[f64],
    offset: f64,
    stop: Stop,
) -> Result<(Vec<f64>, usize, f64)> {
    let n = op.grid().len();
    let bn = norm(rhs);
    let mut x = vec![0.0; n];
    if bn == 0.0 {
        return Ok((x, 0, 0.0));
    }
    let mut r = rhs.to_vec();
    let mut z = op.precondition(&r);
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut history: Vec<f64> = vec![offset];
    let mut rel = 1.0;
    for it in 1..=stop.max_iter {
        let hp = op.apply(&p);
        let php = dot(&p, &hp);
        if php.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Ok((x, it, rel));
        }
        let alpha = rz / php;
        for ((xi, pi), (ri, hi)) in x.iter_mut().zip(&p).zip(r.iter_mut().zip(&hp)) {
            *xi += alpha * pi;
            *ri -= alpha * hi;
        }
        rel = norm(&r) / bn;
        let e = offset - (dot(rhs, &x) + dot(&r, &x)) / op.c;
        history.push(e);
        let settled = history.len() > stop.window && {
            let old = history[history.len() - 1 - stop.window];
            (old - e).abs() <= stop.settle * e.abs().max(f64::MIN_POSITIVE)
        };
        if rel <= stop.residual || settled {
            return Ok((x, it, rel));
        }
        z = op.precondition(&r);
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for (pi, zi) in p.iter_mut().zip(&z) {
            *pi = zi + beta * *pi;
        }
    }
    Err(Error::NotConverged(format!(
        "the weighted design's conjugate gradients did not settle in {} iterations (relative residual {rel:.1e})",
        stop.max_iter
    )))
}
