//! The constrained design: the spectral objective ([`crate::problem::operator`]) under the hardware's
//! limits ([`crate::problem::constraints`]), solved as what each constraint is.
//!
//! In the unknowns $u$ left after stuck and tied patches are taken out, $x = Bu + x_0$ ($B$
//! the 0/1 group matrix, $x_0$ the stuck values; with a free shared field $x = Bu + x_0e$),
//! the problem is
//! $$\min_u\ \tfrac12 u^\top B^\top PBu + (B^\top(Px_0 + q))^\top u + \text{const}$$
//! subject to
//! - bounds $\ell\le u_k\le h$ (times $e$ when homogeneous): nonnegative-cone rows;
//! - neighbour limits $\pm(x_i - x_j)\le\delta$: two linear rows per pair;
//! - $\sum|x_i|\le P_1$: auxiliaries $t_k\ge|u_k|$ and $\sum_k|G_k|t_k\le P_1 - \sum_{\text{stuck}}|x_{0i}|$;
//! - $\sum x_i^2\le P_2$: the second-order cone $\big\\|(\sqrt{|G_k|}u_k,\ \\|x_0\\|)\big\\|\le\sqrt{P_2}$;
//!
//! with $B^\top PB$ assembled in $O(D^4)$ from the spectral operator
//! ([`SpectralQuadratic::dense`](crate::problem::operator::SpectralQuadratic::dense)), never from a quadrature. Routes ([`Route`]):
//! - `spectral`: nothing binds but stuck or tied patches, or nothing at all: the closed
//!   form of [`crate::problem::spectral`] (nothing stuck or tied) or the least-norm solve of the
//!   reduced normal equations;
//! - `active_set`: bounds only: the active-set reduction and Frank–Wolfe certificate of
//!   [`crate::solvers::qp`];
//! - `conic`: anything else: clarabel on the reduced problem with every cone above; its
//!   certificate is clarabel's primal–dual gap;
//! - `splitting`: above [`DENSE_MAX`] unknowns (or when asked), bounds, neighbour limits,
//!   stuck and tied patches and an L2 budget: [`crate::solvers::splitting`], certified by
//!   its Lagrangian gap on the full problem; on a weighted objective by its products,
//!   preconditioned by the unweighted operator (from [`WEIGHTED_SPLIT_MIN`] unknowns);
//! - `weighted_active_set`: bounds and stuck patches on a weighted objective from
//!   [`FACE_MIN`] unknowns: [`crate::solvers::face`].
//!
//! **A free shared field.** At field fraction $e\in[0, 1]$ every limit scales with it: the
//! feasible set is $eC$, $C$ the set at the full field. A uniform amplitude $c\mathbf 1$
//! moves nothing (it is constant along every x-row, the gauge). When $c\mathbf 1\in C$ for
//! some $c$ (in the box, equal to every stuck value, within the budgets; neighbour limits
//! and ties always admit it), convexity puts $ey + (1 - e)c\mathbf 1$ in $C$ for every
//! $y\in C$, and it deforms the sheet exactly as $ey$ does: the full field reaches every
//! shape a weaker one does, so the problem is solved with $e = 1$ fixed, by any route, the
//! splitting route included. Only patches stuck at two different values (or a uniform value
//! the budgets cannot pay for) keep $e$ an unknown, on the dense routes.

use self::finish::spectral_finish;
pub(crate) use self::objective::Objective;
use self::policy::{
    budget_search_faster, splitting_refusal, FACE_MIN, SPLIT_BOX_MIN, SPLIT_CONIC_MIN,
    WEIGHTED_SPLIT_MIN,
};
pub(crate) use self::policy::{route_seconds, weighted_route_seconds, DENSE_MAX};
pub use self::report::{ActiveConstraints, ConstraintReport, Route, RouteDetail};
pub(crate) use self::report::{Constrained, GAP_WORTH_A_LINE};
use self::routes::{dense_routes, splitting, weighted_active_set};
pub(crate) use self::settings::SolveOptions;
pub use self::settings::{BoundedSettings, RouteChoice};
use crate::stopwatch::Stopwatch;

use crate::error::{Error, Result};
use crate::problem::constraints::Limits;
pub(crate) use crate::solvers::kernels::QpStatus;

mod budget;
mod conic;
mod finish;
mod objective;
mod policy;
mod report;
mod routes;
mod settings;

/// Solves the constrained design of `op` under `limits` (module docs): a free shared field
/// whose limits admit zero is fixed at its bound first ([`Limits::at_full_field`]).
pub(crate) fn solve<'o, 'p, 'a>(
    op: impl Into<Objective<'o, 'p, 'a>>,
    limits: &Limits,
    opts: SolveOptions,
) -> Result<Constrained>
where
    'a: 'p,
    'p: 'o,
{
    let op = op.into();
    match limits.at_full_field() {
        Some(full) => solve_as_given(op, &full, opts),
        None => solve_as_given(op, limits, opts),
    }
}

/// [`solve`] with the shared field left as `limits` has it.
fn solve_as_given(
    op: Objective<'_, '_, '_>,
    limits: &Limits,
    opts: SolveOptions,
) -> Result<Constrained> {
    let clock = Stopwatch::start();
    let red = limits.reduce()?;
    let n = op.len();
    let nothing_reduced = red.len() == n;
    let unbounded = !(limits.lo.is_finite() || limits.hi.is_finite());
    if unbounded && limits.box_only() && nothing_reduced {
        let x = op.minimiser()?;
        return spectral_finish(op, limits, &red, x, clock);
    }
    if matches!(op, Objective::Spectral(_))
        && limits.box_only()
        && nothing_reduced
        && !limits.homogeneous
    {
        // bounds the minimum-norm design fits within once its rows are shifted: that is
        // the optimum, exactly (the closed form costs one pass over the spectral sums)
        if let Some(x) = crate::solvers::gauge::shift_into_box(op.minimiser()?, limits) {
            return spectral_finish(op, limits, &red, x, clock);
        }
    }
    let nu = red.len();
    let mut fallback = None;
    if let Objective::Weighted(w) = op {
        let takes = crate::solvers::face::refusal(limits, &red).is_none();
        // (a problem it does not take goes to the splitting route, which names why)
        if takes && matrix_free(opts.choice, takes, nu >= FACE_MIN, nu) {
            // within the dense routes' size, chosen for speed: where it stops short (bounds
            // too loose for its polish, an ADMM past the dense route's cost, or no
            // certificate), the dense route answers
            let handover = opts.choice == RouteChoice::Auto && nu <= DENSE_MAX;
            let answer = weighted_active_set(w, limits, &red, opts, clock, handover);
            if let Some(answer) = handed_over(answer, handover, clock, opts, &mut fallback) {
                return answer;
            }
        } else if !takes {
            // neighbour limits, ties or an L2 budget: the splitting route on the weighted
            // objective (refusing, naming why, what it does not take above the dense size)
            let takes = splitting_refusal(limits).is_none();
            if matrix_free(opts.choice, takes, nu >= WEIGHTED_SPLIT_MIN, nu) {
                let handover = opts.choice == RouteChoice::Auto && nu <= DENSE_MAX;
                let answer = splitting(op, limits, &red, opts, clock, handover);
                if let Some(answer) = handed_over(answer, handover, clock, opts, &mut fallback) {
                    return answer;
                }
            }
        }
        let mut c = dense_routes(op, limits, &red, opts, clock)?;
        c.report.splitting_fallback = fallback;
        return Ok(c);
    }
    let takes = splitting_refusal(limits).is_none();
    let conic_like = !limits.box_only();
    let faster = if limits.l1.is_some() || limits.l2.is_some() {
        // a budget's multiplier search where the time model puts it ahead of the dense
        // conic route (from about D = 37; measured on the step-channel scene with a
        // binding L2 budget: 2.3 s against 9.4 s at D = 40, 4.2 s against 82 s at D = 64)
        budget_search_faster(nu)
    } else {
        nu > SPLIT_BOX_MIN || (conic_like && nu >= SPLIT_CONIC_MIN)
    };
    if matrix_free(opts.choice, takes, faster, nu) {
        // refuses, naming why, what it does not take above the dense routes' size.
        // Chosen for speed and within the dense routes' size: where the splitting stops
        // short (bounds alone: loose bounds whose polish is too large or would free more
        // than a quarter of the unknowns; or no certificate), the dense route answers
        // instead, unless the time budget is spent
        let handover = opts.choice == RouteChoice::Auto
            && nu <= DENSE_MAX
            && (opts.active_set || !limits.box_only());
        let answer = splitting(op, limits, &red, opts, clock, handover);
        if let Some(answer) = handed_over(answer, handover, clock, opts, &mut fallback) {
            return answer;
        }
    }
    let mut c = dense_routes(op, limits, &red, opts, clock)?;
    c.report.splitting_fallback = fallback;
    Ok(c)
}

/// Whether a matrix-free route is tried, by `choice`: under auto where it `takes` the
/// problem and is reckoned `faster`, as asked, and always above [`DENSE_MAX`] unknowns
/// (where it refuses, naming why, what it does not take).
fn matrix_free(choice: RouteChoice, takes: bool, faster: bool, nu: usize) -> bool {
    match choice {
        RouteChoice::Auto => (takes && faster) || nu > DENSE_MAX,
        RouteChoice::Splitting => takes || nu > DENSE_MAX,
        RouteChoice::Dense => false,
    }
}

/// Whether a matrix-free route's `answer` goes to the dense route (with `handover`, where
/// it stopped short, stopped at a limit uncertified, or found its polish too large, and the
/// time budget is not spent): `None`, the reason in `fallback`; else the answer to return.
fn handed_over(
    answer: Result<Constrained>,
    handover: bool,
    clock: Stopwatch,
    opts: SolveOptions,
    fallback: &mut Option<String>,
) -> Option<Result<Constrained>> {
    let in_time = std::time::Instant::now() < clock.started() + opts.time_budget;
    match answer {
        Err(Error::StoppedShort(why) | Error::TooLarge(why)) if handover && in_time => {
            // (the dense route writes what the matrix-free one did not)
            *fallback = Some(why.trim_end_matches("; nothing was written").to_string());
            None
        }
        Ok(c) if handover && in_time && c.report.status == QpStatus::StoppedAtLimit => {
            *fallback = Some(format!(
                "the {:?} route could not certify its answer (optimality gap {:.2e} above {:.0e} of the objective)",
                c.report.route, c.report.optimality_gap, opts.gap_rel
            ));
            None
        }
        other => Some(other),
    }
}

#[cfg(test)]
pub(crate) mod tests;
