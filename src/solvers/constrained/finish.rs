//! From a route's answer to the design: the closed forms where nothing binds but the
//! reduction, zero limits put exactly, the projection onto the box, what binds and how
//! far anything is violated, and the report.

use super::objective::Objective;
use super::report::{ActiveConstraints, Constrained, ConstraintReport, Route, RouteDetail};
use crate::stopwatch::Stopwatch;

use crate::error::{Error, Result};
use crate::problem::constraints::{Limits, PatchStatus, Reduction};
use crate::solvers::kernels::QpStatus;
use crate::solvers::qp::ActiveSetReport;

/// [`finish`] for the closed forms (nothing binds but the reduction).
pub(super) fn spectral_finish(
    op: Objective<'_, '_, '_>,
    limits: &Limits,
    red: &Reduction,
    x: Vec<f64>,
    clock: Stopwatch,
) -> Result<Constrained> {
    let solved = QpStatus::Solved;
    finish(
        op,
        limits,
        red,
        x,
        1.0,
        Route::Spectral,
        solved,
        0,
        0.0,
        None,
        clock,
    )
}

/// A limit of exactly zero has one feasible answer, which an interior-point solve only
/// approaches: a zero budget makes every free patch 0, a zero neighbour limit makes the
/// patches its pairs join equal (the value of a fixed patch among them, else their mean).
/// The answer is put there exactly, so that its violation is 0, not a residue over a zero
/// scale.
fn project_zero_limits(x: &mut [f64], limits: &Limits, red: &Reduction) {
    let zero = |v: Option<f64>| v.is_some_and(|v| v == 0.0);
    if zero(limits.l1) || zero(limits.l2) {
        for (v, k) in x.iter_mut().zip(&red.unknown) {
            if k.is_some() {
                *v = 0.0;
            }
        }
    }
    if zero(limits.neighbour) {
        let mut parent: Vec<usize> = (0..x.len()).collect();
        for (i, j) in limits.pairs() {
            let (a, b) = (
                crate::problem::constraints::find_root(&mut parent, i),
                crate::problem::constraints::find_root(&mut parent, j),
            );
            if a != b {
                parent[a.max(b)] = a.min(b);
            }
        }
        // per component: (sum, count) of the free patches, and a fixed patch's value
        let mut sums = vec![(0.0, 0usize, None::<f64>); x.len()];
        for (i, (v, k)) in x.iter().zip(&red.unknown).enumerate() {
            let r = crate::problem::constraints::find_root(&mut parent, i);
            if k.is_some() {
                sums[r].0 += v;
                sums[r].1 += 1;
            } else {
                sums[r].2.get_or_insert(*v);
            }
        }
        for (i, (v, k)) in x.iter_mut().zip(&red.unknown).enumerate() {
            if k.is_some() {
                let r = crate::problem::constraints::find_root(&mut parent, i);
                let (sum, n, fixed) = sums[r];
                *v = fixed.unwrap_or(sum / n.max(1) as f64);
            }
        }
    }
}

/// Projects onto the box, measures what binds and how far anything is violated, reports.
#[allow(clippy::too_many_arguments)]
pub(super) fn finish(
    op: Objective<'_, '_, '_>,
    limits: &Limits,
    red: &Reduction,
    mut x: Vec<f64>,
    e: f64,
    route: Route,
    status: QpStatus,
    iterations: u32,
    gap: f64,
    active_set: Option<ActiveSetReport>,
    clock: Stopwatch,
) -> Result<Constrained> {
    let s = if limits.homogeneous { e } else { 1.0 };
    let (lo, hi) = (
        (limits.lo * s).min(limits.hi * s),
        (limits.lo * s).max(limits.hi * s),
    );
    for (v, k) in x.iter_mut().zip(&red.unknown) {
        if k.is_some() {
            *v = v.clamp(lo, hi);
        }
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(Error::LinearAlgebra(
            "the constrained design produced non-finite amplitudes".into(),
        ));
    }
    project_zero_limits(&mut x, limits, red);
    let gauge = crate::solvers::gauge::least_norm(&mut x, e, limits, red);
    let span = if limits.bounded() {
        (hi - lo).abs()
    } else {
        0.0
    };
    let near = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-7 * scale.max(f64::MIN_POSITIVE);
    let mut active = ActiveConstraints {
        stuck: red.stuck(),
        tied_groups: red.groups.iter().filter(|g| g.len() > 1).count(),
        ..ActiveConstraints::default()
    };
    let mut viol: f64 = 0.0;
    let mut patch_status = vec![PatchStatus::Free; x.len()];
    // lower and upper in the user's values v = alpha x (a negative zeta flips them)
    let flip = limits.alpha < 0.0;
    for g in &red.groups {
        let v = x[g[0]];
        let scale = span.max(v.abs()).max(lo.abs()).max(hi.abs());
        let at = if lo.is_finite() && near(v, lo, scale) {
            if flip {
                active.upper += 1;
                PatchStatus::Upper
            } else {
                active.lower += 1;
                PatchStatus::Lower
            }
        } else if hi.is_finite() && near(v, hi, scale) {
            if flip {
                active.lower += 1;
                PatchStatus::Lower
            } else {
                active.upper += 1;
                PatchStatus::Upper
            }
        } else if g.len() > 1 {
            PatchStatus::Tied
        } else {
            PatchStatus::Free
        };
        for &i in g {
            patch_status[i] = at;
        }
    }
    for (i, k) in red.unknown.iter().enumerate() {
        if k.is_none() {
            patch_status[i] = if limits.dead.binary_search(&i).is_ok() {
                PatchStatus::Dead
            } else {
                PatchStatus::Stuck
            };
        }
    }
    if let Some(d) = limits.neighbour {
        let d = d * s;
        for (i, j) in limits.pairs() {
            let diff = (x[i] - x[j]).abs();
            viol = viol.max((diff - d) / d.max(f64::MIN_POSITIVE));
            let both_fixed = red.unknown[i].is_none() && red.unknown[j].is_none();
            let same = red.unknown[i].is_some() && red.unknown[i] == red.unknown[j];
            if !both_fixed && !same && near(diff, d, d) {
                active.neighbour += 1;
                for k in [i, j] {
                    if matches!(patch_status[k], PatchStatus::Free | PatchStatus::Tied) {
                        patch_status[k] = PatchStatus::Neighbour;
                    }
                }
            }
        }
    }
    if let Some(p) = limits.l1 {
        let p = p * s;
        let used: f64 = x.iter().map(|v| v.abs()).sum();
        viol = viol.max((used - p) / p.max(f64::MIN_POSITIVE));
        active.budget_l1 = near(used, p, p);
    }
    if let Some(p) = limits.l2 {
        let p = p * s * s;
        let used: f64 = x.iter().map(|v| v * v).sum();
        viol = viol.max((used - p) / p.max(f64::MIN_POSITIVE));
        active.budget_l2 = near(used, p, p);
    }
    if active.budget_l1 || active.budget_l2 {
        for st in &mut patch_status {
            if *st == PatchStatus::Free {
                *st = PatchStatus::Budget;
            }
        }
    }
    if !viol.is_finite() {
        return Err(Error::NonFinite(format!(
            "the constrained design's largest violation is {viol}: its limits are beyond double precision"
        )));
    }
    let objective = op.objective(&x);
    Ok(Constrained {
        report: ConstraintReport {
            route,
            status,
            unknowns: red.len() + usize::from(limits.homogeneous),
            iterations,
            objective,
            optimality_gap: gap.max(0.0),
            max_violation: viol.max(0.0),
            active,
            detail: active_set.map_or(RouteDetail::None, RouteDetail::ActiveSet),
            splitting_fallback: None,
            gauge: Some(gauge),
            solve_ms: clock.ms(),
            patch_status,
        },
        x,
        e,
    })
}
