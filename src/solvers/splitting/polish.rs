//! The polish after each ADMM accuracy: the hold predicted from the ADMM's state, the
//! dense polish of the free components and the Schur polish on a weighted objective.

#![allow(clippy::needless_range_loop)]

use super::admm::out_of_time;
use super::certificate::{best_multipliers, certificate, shares, Item};
use super::components::Hold;
use super::problem::Problem;
use super::reduced::{reduced, solve_reduced};
use super::repair::{repair, working};
use super::report::SplittingReport;
use crate::solvers::kernels::AdmmState;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::problem::constraints::Reduction;
use crate::solvers::kernels::{dot, ROUNDINGS};

/// Polish rounds per ADMM accuracy.
const MAX_ROUNDS: usize = 150;

/// Polish rounds without the best gap halving after which the dense polish leaves this
/// ADMM accuracy for the next, where there is one (its working sets cycle rather than
/// converge).
const STALL_ROUNDS: usize = 10;

/// What a polish gave.
pub(super) enum Polished {
    Certified(Vec<f64>, f64),
    /// Not certified: the smallest gap reached and its design.
    Short(f64, Option<Vec<f64>>),
    /// Past the deadline: the best design so far and its gap.
    OutOfTime(Vec<f64>, f64),
    /// Not tried: the dense solve would cost more than the allowance.
    Deferred,
}

/// Polish rounds from the ADMM state (module docs). The working set starts at the ADMM's
/// active set: held patches fix their components, active pairs join patches into
/// components. Each round hands clarabel the problem in the free components alone, every
/// bound and pair that touches them an inequality; the certificate then either holds or
/// names the held patches and active pairs that leave the working set.
#[expect(
    clippy::too_many_lines,
    reason = "one polish round over one working set: reduced solve, repair, certificate, and the freeing of what the certificate names"
)]
#[allow(clippy::too_many_arguments)]
pub(super) fn polish(
    prob: &Problem,
    s: &AdmmState,
    mut hold: Vec<Hold>,
    red: &Reduction,
    gap_rel: f64,
    allowance: Option<f64>,
    report: &mut SplittingReport,
    deadline: Instant,
) -> Result<Polished> {
    let n = prob.n();
    let span = prob.span;
    // pair activity: 0 inactive, +1 at +d, -1 at -d (ties always +1 with d = 0)
    let mut act: Vec<i8> = prob
        .pairs
        .iter()
        .enumerate()
        .map(|(k, p)| {
            if p.tie {
                1
            } else if s.zp[k] + p.d < -s.yp[k] {
                -1
            } else {
                i8::from(p.d - s.zp[k] < s.yp[k])
            }
        })
        .collect();
    let mut incident: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (k, p) in prob.pairs.iter().enumerate() {
        incident[p.i].push(k);
        incident[p.j].push(k);
    }
    let feas = 1e-9 * span;
    let mut best = f64::INFINITY;
    let mut best_x: Option<Vec<f64>> = None;
    let mut last_halving = 0;
    // the objective of the last round: where a round leaves it unchanged, releasing the
    // blamed pairs alone moved nothing (both ends pinned through their components), so
    // their components go free too
    let mut last_f = f64::INFINITY;
    for round in 0..MAX_ROUNDS {
        if Instant::now() > deadline {
            return match best_x {
                Some(x) => Ok(Polished::OutOfTime(x, best)),
                None => Err(out_of_time(s.iterations, best)),
            };
        }
        let (mut comp, edges) = working(prob, &mut hold, &mut act, 1e-12 * span);
        let red_qp = match reduced(prob, &mut comp, feas) {
            Ok(r) => r,
            Err(bad) => {
                report.polish_rounds += 1;
                // the working set forces these patches out of their limits: what holds
                // them goes
                for i in bad {
                    if !prob.is_fixed(i) {
                        hold[i] = Hold::Free;
                    }
                    for &k in &incident[i] {
                        if !prob.pairs[k].tie {
                            act[k] = 0;
                        }
                    }
                }
                continue;
            }
        };
        if round == 0
            && allowance
                .is_some_and(|a| crate::resources::cost::dense_qp(red_qp.columns as f64) > a)
        {
            return Ok(Polished::Deferred);
        }
        if prob.handover && prob.pairs.is_empty() && 4 * red_qp.columns > n {
            return Err(Error::StoppedShort(format!(
                "its polish would leave {} of the {n} unknowns free, more than a quarter: one dense active-set solve of the whole problem costs about what one such round does",
                red_qp.columns
            )));
        }
        report.polish_rounds += 1;
        report.polish_unknowns = red_qp.columns;
        let (x_ip, y_rows) = solve_reduced(prob, &red_qp, &s.x)?;
        // the active set clarabel found, solved exactly (an interior point is only near it)
        let snap = 1e-8 * span;
        let (mut hold2, mut act2) = (hold.clone(), act.clone());
        for i in 0..n {
            if hold2[i] == Hold::Free {
                if x_ip[i] - prob.lo[i] <= snap {
                    hold2[i] = Hold::Lower;
                } else if prob.hi[i] - x_ip[i] <= snap {
                    hold2[i] = Hold::Upper;
                } else if prob.kinked(i) && x_ip[i].abs() <= snap {
                    hold2[i] = Hold::Zero;
                }
            }
        }
        for (k, p) in prob.pairs.iter().enumerate() {
            let dv = x_ip[p.i] - x_ip[p.j];
            if act2[k] == 0 && p.d - dv.abs() <= snap {
                act2[k] = if dv >= 0.0 { 1 } else { -1 };
            }
        }
        let (x, edges, mut comp) = match repair(prob, &x_ip, &mut hold2, &mut act2, feas)? {
            Some((xe, edges2, comp2)) => {
                hold = hold2;
                act = act2;
                (xe, edges2, comp2)
            }
            None => (x_ip, edges, comp),
        };
        // multipliers: clarabel's on the inequality pairs, the ADMM's on the active ones
        // (a pair clarabel had as a row keeps its multiplier where the face's steps made
        // it active: the ADMM's, from a looser accuracy, may have the wrong sign)
        let mut y0 = y_rows;
        let mut row = vec![false; prob.pairs.len()];
        for &k in &red_qp.rows {
            row[k] = true;
        }
        for (k, a) in act.iter().enumerate() {
            if *a != 0 && !row[k] {
                y0[k] = s.yp[k] / prob.scale;
            }
        }
        let x: Vec<f64> = x
            .iter()
            .zip(prob.lo.iter().zip(&prob.hi))
            .map(|(v, (l, h))| v.clamp(*l, *h))
            .collect();
        let (gap, items, g) = certificate(prob, &x, &edges, red, &y0);
        let f = (prob.value(&x, &g) + prob.penalty(&x)).max(0.0);
        let target = (gap_rel * f).max(ROUNDINGS * prob.rounding(&x, &g));
        let (gap, items) = if gap <= target {
            (gap, items)
        } else {
            match best_multipliers(prob, &x, &g, red, target) {
                Some(y) => {
                    let (g2, i2) = shares(prob, &x, &g, red, &y);
                    if g2 < gap {
                        (g2, i2)
                    } else {
                        (gap, items)
                    }
                }
                None => (gap, items),
            }
        };
        if gap <= 0.5 * best {
            last_halving = round;
        }
        if gap < best {
            best_x = Some(x.clone());
        }
        best = best.min(gap);
        // (a tighter ADMM follows where there is an allowance)
        if allowance.is_some() && round >= last_halving + STALL_ROUNDS && gap > target {
            return Ok(Polished::Short(best, best_x));
        }
        report.active_pairs = prob
            .pairs
            .iter()
            .filter(|p| !p.tie && ((x[p.i] - x[p.j]).abs() - p.d).abs() <= feas)
            .count();
        report.held_patches = (0..n)
            .filter(|&i| !prob.is_fixed(i) && prob.at_bound(i, &x))
            .count();
        if gap <= target {
            return Ok(Polished::Certified(x, gap));
        }
        // the items with the largest shares leave the working set
        let unmoved = (f - last_f).abs() <= 1e-14 * f;
        last_f = f;
        let top = items.iter().map(|(c, _)| *c).fold(0.0, f64::max);
        let mut released = false;
        let mut blamed_roots: Vec<usize> = Vec::new();
        for (c, item) in items {
            if c < 0.1 * top || c <= 0.0 {
                continue;
            }
            let members = match item {
                Item::Patch(i) => vec![i],
                Item::Group(m) => m,
                Item::Pair(k) => {
                    if act[k] != 0 {
                        act[k] = 0;
                        released = true;
                    }
                    if !unmoved {
                        continue;
                    }
                    let p = prob.pairs[k];
                    vec![p.i, p.j]
                }
            };
            // a blamed patch may only be pinned through its component (a chain of active
            // pairs to a held patch elsewhere): the whole component goes free
            for i in members {
                let (r, _) = comp.find(i);
                blamed_roots.push(r);
            }
        }
        if !blamed_roots.is_empty() {
            blamed_roots.sort_unstable();
            blamed_roots.dedup();
            for i in 0..n {
                let (r, _) = comp.find(i);
                if blamed_roots.binary_search(&r).is_err() {
                    continue;
                }
                if hold[i] != Hold::Free && !prob.is_fixed(i) {
                    hold[i] = Hold::Free;
                    released = true;
                }
                for &k in &incident[i] {
                    if !prob.pairs[k].tie && act[k] != 0 {
                        act[k] = 0;
                        released = true;
                    }
                }
            }
        }
        if !released {
            break;
        }
    }
    Ok(Polished::Short(best, best_x))
}

/// Whether the Schur polish takes the problem: no pairs (bounds, stuck patches), a
/// positive-definite objective (an L2 budget's shifted operator), and more of the patches
/// free than held in the ADMM's prediction `hold` (the dense polish is the cheaper the
/// other way).
pub(super) fn schur_polishes(prob: &Problem, hold: &[Hold]) -> bool {
    if prob.weighted.is_some() || prob.l1 > 0.0 {
        // (its face solves are by the unweighted operator's inverse, and hold patches at
        // their bounds only)
        return false;
    }
    let definite = prob.op.eigenvalues().iter().all(|m| *m > 0.0);
    let held = hold.iter().filter(|h| **h != Hold::Free).count();
    prob.pairs.is_empty() && definite && 2 * held < prob.n()
}

/// The polish of a bound-constrained problem with a positive-definite $P$ and few patches
/// held, with no dense matrix: for the held set $H$ (values $v_H$) the optimum on its face
/// is $x = -P^{-1}(q + E_H\lambda)$ with $S\lambda = -(v_H + (P^{-1}q)_H)$,
/// $S = E_H^\top P^{-1}E_H$ (symmetric positive definite; $P^{-1}$ is diagonal in the
/// eigenbasis, so each product with $S$ is two transforms), solved by conjugate gradients
/// preconditioned with $\operatorname{diag}(P^{-1})$; $\lambda$ are the bounds' multipliers.
/// Free patches past a bound join $H$, held ones whose multiplier has the wrong sign leave
/// it, until the certificate of the module docs holds.
pub(super) fn schur_polish(
    prob: &Problem,
    s: &AdmmState,
    mut hold: Vec<Hold>,
    red: &Reduction,
    gap_rel: f64,
    report: &mut SplittingReport,
    deadline: Instant,
) -> Result<Polished> {
    let n = prob.n();
    let op = prob.op;
    let diag = op.inverse_diagonal();
    let pq = op.apply_inverse(&op.q);
    let mut best = f64::INFINITY;
    let mut best_x: Option<Vec<f64>> = None;
    let mut lambda_prev: Vec<f64> = vec![0.0; n];
    for _ in 0..MAX_ROUNDS {
        if Instant::now() > deadline {
            return match best_x {
                Some(x) => Ok(Polished::OutOfTime(x, best)),
                None => Err(out_of_time(s.iterations, best)),
            };
        }
        report.polish_rounds += 1;
        let held: Vec<usize> = (0..n).filter(|&i| hold[i] != Hold::Free).collect();
        let value = |i: usize| match hold[i] {
            Hold::Upper => prob.hi[i],
            _ => prob.lo[i],
        };
        report.polish_unknowns = n - held.len();
        // S lambda = rhs by preconditioned conjugate gradients, from the last multipliers
        let rhs: Vec<f64> = held.iter().map(|&i| -(value(i) + pq[i])).collect();
        let apply_s = |l: &[f64]| -> Vec<f64> {
            let mut e = vec![0.0; n];
            for (k, &i) in held.iter().enumerate() {
                e[i] = l[k];
            }
            let w = op.apply_inverse(&e);
            held.iter().map(|&i| w[i]).collect()
        };
        let mut lam: Vec<f64> = held.iter().map(|&i| lambda_prev[i]).collect();
        if !held.is_empty() {
            let sl = apply_s(&lam);
            let mut r: Vec<f64> = rhs.iter().zip(&sl).map(|(b, a)| b - a).collect();
            let mut z: Vec<f64> = r.iter().zip(&held).map(|(a, &i)| a / diag[i]).collect();
            let mut d = z.clone();
            let mut rz = dot(&r, &z);
            let b_norm = rhs
                .iter()
                .map(|v| v * v)
                .sum::<f64>()
                .sqrt()
                .max(f64::MIN_POSITIVE);
            for _ in 0..(10 * held.len()).max(100) {
                if r.iter().map(|v| v * v).sum::<f64>().sqrt() <= 1e-13 * b_norm {
                    break;
                }
                let sd = apply_s(&d);
                let alpha = rz / dot(&d, &sd);
                if !alpha.is_finite() {
                    break;
                }
                for k in 0..lam.len() {
                    lam[k] += alpha * d[k];
                    r[k] -= alpha * sd[k];
                }
                z = r.iter().zip(&held).map(|(a, &i)| a / diag[i]).collect();
                let rz2 = dot(&r, &z);
                let beta = rz2 / rz;
                rz = rz2;
                for k in 0..d.len() {
                    d[k] = z[k] + beta * d[k];
                }
            }
        }
        let mut full = op.q.clone();
        for (k, &i) in held.iter().enumerate() {
            full[i] += lam[k];
            lambda_prev[i] = lam[k];
        }
        let mut x: Vec<f64> = op.apply_inverse(&full).iter().map(|v| -v).collect();
        for &i in &held {
            x[i] = value(i);
        }
        let x: Vec<f64> = x
            .iter()
            .zip(prob.lo.iter().zip(&prob.hi))
            .map(|(v, (l, h))| v.clamp(*l, *h))
            .collect();
        let (gap, _, g) = certificate(prob, &x, &[], red, &[]);
        let f = op.objective(&x).max(0.0);
        if gap < best {
            best_x = Some(x.clone());
        }
        best = best.min(gap);
        report.held_patches = (0..n)
            .filter(|&i| !prob.is_fixed(i) && prob.at_bound(i, &x))
            .count();
        if gap <= gap_rel * f {
            return Ok(Polished::Certified(x, gap));
        }
        // free patches that reached a bound join the held set; held ones pulled inward
        // (the gradient points into the box) leave it
        let mut changed = false;
        for i in 0..n {
            if prob.is_fixed(i) {
                continue;
            }
            let next = match hold[i] {
                Hold::Free if prob.at_bound(i, &x) => {
                    if (x[i] - prob.lo[i]).abs() <= (x[i] - prob.hi[i]).abs() {
                        Hold::Lower
                    } else {
                        Hold::Upper
                    }
                }
                Hold::Lower if g[i] < 0.0 => Hold::Free,
                Hold::Upper if g[i] > 0.0 => Hold::Free,
                h => h,
            };
            if next != hold[i] {
                hold[i] = next;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    Ok(Polished::Short(best, best_x))
}
