//! The working set of a polish, and the repair steps that take a polished point back
//! into the box and the neighbour limits.

#![allow(clippy::needless_range_loop)]

use super::components::{Components, Hold};
use super::problem::Problem;
use super::reduced::{exact_solve, reduced};
use crate::error::Result;

/// The components of the working set (`hold`, `act`), dropping what contradicts it; the
/// pairs that joined components (a spanning forest).
pub(super) fn working(
    prob: &Problem,
    hold: &mut [Hold],
    act: &mut [i8],
    tol: f64,
) -> (Components, Vec<usize>) {
    let n = prob.n();
    let mut comp = Components::new(n);
    let mut edges: Vec<usize> = Vec::new();
    // ties and stuck patches first: they always hold
    for (k, p) in prob.pairs.iter().enumerate() {
        if p.tie {
            if let Some(true) = comp.join(p.i, p.j, 0.0, tol) {
                edges.push(k);
            }
        }
    }
    for i in 0..n {
        if prob.is_fixed(i) {
            comp.fix(i, prob.lo[i], tol);
        }
    }
    for i in 0..n {
        let v = match hold[i] {
            Hold::Free => continue,
            Hold::Lower => prob.lo[i],
            Hold::Upper => prob.hi[i],
            Hold::Zero => 0.0,
        };
        if !comp.fix(i, v, tol) && !prob.is_fixed(i) {
            hold[i] = Hold::Free;
        }
    }
    for (k, p) in prob.pairs.iter().enumerate() {
        if !p.tie && act[k] != 0 {
            match comp.join(p.i, p.j, f64::from(act[k]) * p.d, tol) {
                Some(true) => edges.push(k),
                Some(false) => {}
                None => act[k] = 0,
            }
        }
    }
    (comp, edges)
}

/// A point of [`repair`], the pairs joining its working set's components, and the
/// components.
type Face = (Vec<f64>, Vec<usize>, Components);

/// A limit that stops a step of [`repair`]: a patch at one of its bounds, or a pair at
/// $\pm\delta$.
#[derive(Clone, Copy)]
enum Blocking {
    Patch(usize, Hold),
    Pair(usize, i8),
}

/// Steps of [`repair`] at most.
const REPAIR_STEPS: usize = 30;

/// The face of the working set (`hold`, `act`) from clarabel's interior point `x_ip`, by
/// primal active-set steps: the face's exact optimum, where it is feasible; else the step
/// from the current point towards it as far as the limits allow, the limits that stop it
/// joining the working set, and again (the objective falls at every step, by convexity,
/// as the face's optimum is below its current point). `None` where no step leaves `x_ip`
/// (the working set contradicts itself); else the point, the pairs joining its components
/// and the components. An interior point is only near its face, and its stationarity
/// residual on the free patches, of the order of clarabel's tolerance, would stand in
/// the certificate (the step channel at D = 40 with $|a_i|\le30$ and $\delta = 5$: a gap
/// of $3\cdot10^{-8}$ that no round lowered, the face's optimum being a step outside).
pub(super) fn repair(
    prob: &Problem,
    x_ip: &[f64],
    hold: &mut [Hold],
    act: &mut [i8],
    feas: f64,
) -> Result<Option<Face>> {
    let span = prob.span;
    let mut xc: Vec<f64> = x_ip
        .iter()
        .zip(prob.lo.iter().zip(&prob.hi))
        .map(|(v, (l, h))| v.clamp(*l, *h))
        .collect();
    let mut stepped = false;
    for _ in 0..REPAIR_STEPS {
        let (mut comp, edges) = working(prob, hold, act, 1e-12 * span);
        let Ok(r) = reduced(prob, &mut comp, feas) else {
            break;
        };
        let xe = exact_solve(prob, &r, &xc)?;
        // (with the L1 penalty the face's optimum holds only within the free patches' signs)
        let signs_kept = prob.l1 <= 0.0
            || (0..prob.n()).all(|i| hold[i] != Hold::Free || xe[i] * xc[i].signum() >= -feas);
        if signs_kept && feasible(prob, &xe, feas) {
            return Ok(Some((xe, edges, comp)));
        }
        // the ratio test along xe - xc, over the limits outside the working set
        let mut t = 1.0f64;
        let mut blocking: Vec<(f64, Blocking)> = Vec::new();
        for i in 0..prob.n() {
            if hold[i] != Hold::Free || prob.is_fixed(i) {
                continue;
            }
            let step = xe[i] - xc[i];
            let ti = if xe[i] < prob.lo[i] - feas && step < 0.0 {
                Some(((prob.lo[i] - xc[i]) / step, Hold::Lower))
            } else if xe[i] > prob.hi[i] + feas && step > 0.0 {
                Some(((prob.hi[i] - xc[i]) / step, Hold::Upper))
            } else if prob.l1 > 0.0 && xe[i] * xc[i].signum() < -feas {
                // (the face's penalty is linear within the patches' signs)
                Some((xc[i] / (xc[i] - xe[i]), Hold::Zero))
            } else {
                None
            };
            if let Some((ti, side)) = ti {
                let ti = ti.clamp(0.0, 1.0);
                t = t.min(ti);
                blocking.push((ti, Blocking::Patch(i, side)));
            }
        }
        for (k, p) in prob.pairs.iter().enumerate() {
            if p.tie || act[k] != 0 {
                continue;
            }
            let (dc, de) = (xc[p.i] - xc[p.j], xe[p.i] - xe[p.j]);
            let step = de - dc;
            let tk = if de > p.d + feas && step > 0.0 {
                Some(((p.d - dc) / step, 1))
            } else if de < -p.d - feas && step < 0.0 {
                Some(((-p.d - dc) / step, -1))
            } else {
                None
            };
            if let Some((tk, side)) = tk {
                let tk = tk.clamp(0.0, 1.0);
                t = t.min(tk);
                blocking.push((tk, Blocking::Pair(k, side)));
            }
        }
        if blocking.is_empty() {
            break;
        }
        for (v, e) in xc.iter_mut().zip(&xe) {
            *v += t * (e - *v);
        }
        for (tb, b) in blocking {
            if tb > t + 1e-12 {
                continue;
            }
            match b {
                Blocking::Patch(i, side) => {
                    hold[i] = side;
                    xc[i] = match side {
                        Hold::Lower => prob.lo[i],
                        Hold::Upper => prob.hi[i],
                        _ => 0.0,
                    };
                }
                Blocking::Pair(k, side) => act[k] = side,
            }
        }
        stepped = true;
    }
    // the last point of the steps, with its working set's components
    Ok(stepped.then(|| {
        let (comp, edges) = working(prob, hold, act, 1e-12 * span);
        (xc, edges, comp)
    }))
}

/// Whether `x` meets every bound and pair to `feas`.
pub(super) fn feasible(prob: &Problem, x: &[f64], feas: f64) -> bool {
    (0..prob.n()).all(|i| x[i] >= prob.lo[i] - feas && x[i] <= prob.hi[i] + feas)
        && prob
            .pairs
            .iter()
            .all(|p| (x[p.i] - x[p.j]).abs() <= p.d + feas)
}
