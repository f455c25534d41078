//! The routes behind the dispatcher: the dense ones (active set, conic), the splitting
//! route, the weighted active set, and the certificate of a handed-over answer.

use super::budget::{budget_search, Budget};
use super::conic::{conic, reduce};
use super::finish::{finish, spectral_finish};
use super::objective::Objective;
use super::policy::{
    route_seconds, splitting_refusal, BUDGET_SOLVES, DENSE_MAX, FACE_PRODUCTS, SPLIT_PRODUCTS,
};
use super::report::{Constrained, Route, RouteDetail};
use super::settings::SolveOptions;
use crate::stopwatch::Stopwatch;

use crate::error::{Error, Result};
use crate::problem::constraints::{Limits, Reduction};
use crate::problem::operator::SpectralQuadratic;
use crate::solvers::kernels::QpStatus;
use crate::solvers::kernels::POLISH_MAX;
use crate::solvers::qp::{solve_bounded, Bounds, Qp};

/// The dense routes of [`solve_as_given`](super::solve_as_given): the active-set reduction for bounds alone,
/// clarabel's conic QP otherwise.
pub(super) fn dense_routes(
    op: Objective<'_, '_, '_>,
    limits: &Limits,
    red: &Reduction,
    opts: SolveOptions,
    clock: Stopwatch,
) -> Result<Constrained> {
    let n = op.len();
    let nu = red.len();
    let unbounded = !(limits.lo.is_finite() || limits.hi.is_finite());
    if nu > DENSE_MAX {
        return Err(Error::TooLarge(format!(
            "the constrained design has {nu} unknowns and its dense routes take at most {DENSE_MAX}: lower the resolution or let the splitting route answer"
        )));
    }
    let box_only = limits.box_only();
    crate::resources::ensure_within(
        "unknowns",
        n,
        &|m| crate::resources::Estimate {
            bytes: 8.0 * 3.0 * (m as f64).powi(2),
            seconds: route_seconds(m, box_only, false, false),
        },
        "the constrained design",
    )?;
    // the unconstrained optimum bounds every constrained objective from below
    let minimiser = op.minimiser()?;
    let floor = op.objective(&minimiser).max(0.0);
    let p = op.dense();
    let sys = reduce(p, &op.linear(), red, limits.homogeneous);
    let simple_cone = !limits.homogeneous || red.constant.iter().all(|c| *c == 0.0);
    if unbounded && limits.box_only() {
        // stuck or tied only: the least-norm solution of the reduced normal equations
        let minus_q: Vec<f64> = sys.q.iter().map(|v| -v).collect();
        let u = crate::solvers::solve::solve_eig_threshold(&sys.p, &minus_q)?.x;
        return spectral_finish(op, limits, red, red.expand(&u, 1.0), clock);
    }
    if limits.box_only() && limits.bounded() && simple_cone && opts.active_set {
        let bounds = if limits.homogeneous {
            Bounds::Cone {
                lo: limits.lo,
                hi: limits.hi,
            }
        } else {
            Bounds::Box {
                lo: limits.lo,
                hi: limits.hi,
            }
        };
        let start = red.restrict(&minimiser);
        let qp = Qp {
            p: &sys.p,
            q: &sys.q,
            constant: sys.constant,
            bounds,
            gap_rel: opts.gap_rel,
            floor,
            start: Some(&start),
        };
        let s = solve_bounded(&qp, true)?;
        let status = QpStatus::from_clarabel(s.status)?;
        let x = red.expand(&s.x, s.e);
        let gap = s.active_set.optimality_gap;
        return finish(
            op,
            limits,
            red,
            x,
            s.e,
            Route::ActiveSet,
            status,
            s.iterations,
            gap,
            Some(s.active_set),
            clock,
        );
    }
    let tol_abs = (opts.gap_rel * floor).max(1e-15);
    let (u, e, status, iterations, gap) = conic(&sys, limits, red, tol_abs)?;
    let x = red.expand(&u, e);
    finish(
        op,
        limits,
        red,
        x,
        e,
        Route::Conic,
        status,
        iterations,
        gap,
        None,
        clock,
    )
}

/// The splitting route ([`crate::solvers::splitting`]): what it takes, or one line saying why not;
/// with `handover`, a polish too large for it is left to the dense route (an error the caller
/// takes up).
pub(super) fn splitting(
    op: Objective<'_, '_, '_>,
    limits: &Limits,
    red: &Reduction,
    opts: SolveOptions,
    clock: Stopwatch,
    handover: bool,
) -> Result<Constrained> {
    let nu = red.len();
    if let Some(why) = splitting_refusal(limits) {
        return Err(Error::TooLarge(format!(
            "the constrained design has {nu} unknowns, more than the {DENSE_MAX} of its dense route, and the splitting route that takes larger ones {why}: lower the resolution"
        )));
    }
    let solves = if limits.l1.is_some() || limits.l2.is_some() {
        BUDGET_SOLVES
    } else {
        1.0
    };
    let deadline = clock.started() + opts.time_budget;
    let run = |base: &SpectralQuadratic,
               weighted: Option<crate::solvers::splitting::Weighted>|
     -> Result<crate::solvers::splitting::Split> {
        match Budget::of(limits) {
            Some(b) => budget_search(base, weighted, limits, red, b, opts.gap_rel, deadline),
            None => crate::solvers::splitting::solve(
                base,
                weighted,
                0.0,
                limits,
                red,
                opts.gap_rel,
                deadline,
                handover,
                None,
            ),
        }
    };
    let s = if let Objective::Weighted(w) = op {
        let nodes = (w.nodes.0 * w.nodes.1) as f64;
        crate::resources::ensure_within(
            "unknowns",
            op.len(),
            &|m| {
                // the polish's columns and dense solve, the ADMM's vectors; its products,
                // two transforms on the nodes each
                let cols = POLISH_MAX as f64;
                crate::resources::Estimate {
                    bytes: 8.0 * cols * (m as f64 + 3.0 * cols) + 8.0 * 40.0 * m as f64,
                    seconds: solves
                        * crate::resources::cost::transforms(nodes, 2.0 * SPLIT_PRODUCTS),
                }
            },
            "the weighted constrained design's splitting route",
        )?;
        let parts = crate::solvers::face::parts(w);
        let product = |x: &[f64]| crate::solvers::face::product(w, x);
        let columns = std::cell::RefCell::new(std::collections::HashMap::new());
        let products = std::cell::Cell::new(0);
        let weighted = crate::solvers::splitting::Weighted {
            product: &product,
            q: &parts.q,
            shift: 0.0,
            transform_rounding: parts.transform_rounding,
            columns: &columns,
            products: &products,
        };
        run(&parts.unweighted, Some(weighted))?
    } else {
        let Objective::Spectral(spec) = op else {
            return Err(Error::LinearAlgebra(
                "the splitting route was handed an objective with no spectral operator".into(),
            ));
        };
        crate::resources::ensure_within(
            "unknowns",
            op.len(),
            &|m| {
                let side = (m as f64).sqrt().ceil() as usize;
                crate::resources::Estimate {
                    bytes: SpectralQuadratic::table_bytes(
                        &crate::model::patches::PatchGrid::square(side),
                    ) + 8.0 * (POLISH_MAX as f64).powi(2) * 2.0
                        + 8.0 * 40.0 * m as f64,
                    seconds: crate::resources::cost::splitting(m as f64) * solves,
                }
            },
            "the constrained design's splitting route",
        )?;
        run(spec, None)?
    };
    certified(
        op,
        limits,
        red,
        s.x,
        (Route::Splitting, s.report.admm_iterations),
        (s.status, s.gap),
        RouteDetail::Splitting(s.report),
        clock,
    )
}

/// The weighted active-set route ([`crate::solvers::face`]) on a problem its
/// [`crate::solvers::face::refusal`] takes (the caller checks; what it does not take goes to
/// the splitting route, which names why); with `handover`, a polish too large for it is left
/// to the dense route (an error the caller takes up).
pub(super) fn weighted_active_set(
    w: &crate::problem::weights::WeightedObjective,
    limits: &Limits,
    red: &Reduction,
    opts: SolveOptions,
    clock: Stopwatch,
    handover: bool,
) -> Result<Constrained> {
    let n = w.patches();
    let nodes = (w.nodes.0 * w.nodes.1) as f64;
    crate::resources::ensure_within(
        "unknowns",
        n,
        &|m| {
            // the polish's columns and dense solve, the ADMM's vectors; its products, two
            // transforms on the nodes each
            let cols = POLISH_MAX as f64;
            crate::resources::Estimate {
                bytes: 8.0 * cols * (m as f64 + 3.0 * cols) + 8.0 * 20.0 * m as f64,
                seconds: crate::resources::cost::transforms(nodes, 2.0 * FACE_PRODUCTS),
            }
        },
        "the weighted constrained design",
    )?;
    let deadline = clock.started() + opts.time_budget;
    let s = crate::solvers::face::solve(w, limits, red, opts.gap_rel, deadline, handover)?;
    certified(
        Objective::Weighted(w),
        limits,
        red,
        s.x,
        (Route::WeightedActiveSet, s.report.rounds),
        (s.status, s.gap),
        RouteDetail::WeightedActiveSet(s.report),
        clock,
    )
}

/// [`finish`] for a matrix-free route's answer `x` at a fixed field: the route and its
/// iteration count, its status (certified, or stopped at a limit) and gap, its account.
#[allow(clippy::too_many_arguments)]
pub(super) fn certified(
    op: Objective<'_, '_, '_>,
    limits: &Limits,
    red: &Reduction,
    x: Vec<f64>,
    (route, iterations): (Route, usize),
    (status, gap): (QpStatus, f64),
    detail: RouteDetail,
    clock: Stopwatch,
) -> Result<Constrained> {
    let iterations = u32::try_from(iterations).unwrap_or(u32::MAX);
    let mut c = finish(
        op, limits, red, x, 1.0, route, status, iterations, gap, None, clock,
    )?;
    c.report.detail = detail;
    Ok(c)
}
