//! The route policy: which route answers which problem at which size, and the time
//! model that the CLI's `--time-limit` and the route choice read.

use crate::problem::constraints::Limits;

/// Largest number of unknowns the dense routes take (their matrix is $n^2$ doubles).
pub(crate) const DENSE_MAX: usize = 6400;
/// Unknowns from which the splitting route answers a problem with neighbour limits or
/// ties (measured on the step channel: 0.08 s against clarabel's 0.12 s at D = 16, 0.16 s
/// against 0.89 s at D = 28, 0.8 s against 50 s at D = 64).
pub(super) const SPLIT_CONIC_MIN: usize = 256;
/// Unknowns above which it answers bounds alone (0.22 s against the active-set route's
/// 0.28 s at D = 64, 0.12 s against 0.10 s at D = 48).
pub(super) const SPLIT_BOX_MIN: usize = 4096;
/// Unknowns from which the weighted active-set route answers a weighted objective with
/// bounds (the step channel with the shipped weight and |a| <= 30: 0.70 s against the
/// dense route's 0.23 s at D = 16, 0.82 s against 0.98 s at D = 32, 0.97 s against 2.6 s
/// at D = 48).
pub(super) const FACE_MIN: usize = 1024;
/// Whether a budget's multiplier search on `nu` unknowns is reckoned faster than the
/// dense conic route.
pub(super) fn budget_search_faster(nu: usize) -> bool {
    let n = nu as f64;
    BUDGET_SOLVES * crate::resources::cost::splitting(n) < crate::resources::cost::dense_qp(n)
}

/// Splitting solves a budget's multiplier search is reckoned to take (the time model;
/// 10 to 12 in the tests and at D = 40 and 64; the search itself stops at
/// [`BUDGET_SOLVES_MAX`]).
pub(super) const BUDGET_SOLVES: f64 = 20.0;
/// Splitting solves the multiplier search may take.
pub(super) const BUDGET_SOLVES_MAX: usize = 80;

/// Why the splitting route does not take the problem, or `None` when it does (the
/// unweighted or weighted objective, a fixed field, finite bounds or an L2 budget, at most
/// one budget).
pub(super) fn splitting_refusal(limits: &Limits) -> Option<&'static str> {
    if limits.at_full_field().is_none() && limits.homogeneous {
        Some("needs a fixed field, or a free one whose limits admit a uniform value (here stuck patches hold two different values, or the budgets cannot pay for one)")
    } else if !limits.bounded() && limits.l2.is_none() {
        Some("needs finite bounds on every patch (amplitude_min and amplitude_max, or amplitude_max alone, or an L2 budget)")
    } else if limits.l1.is_some() && limits.l2.is_some() {
        Some("takes one budget at a time (here an L1 and an L2 budget)")
    } else {
        None
    }
}

/// Unknowns from which the splitting route answers a weighted objective with neighbour
/// limits, ties or an L2 budget (the dense routes first build the weighted Hessian from
/// one product per unknown; the step channel with the shipped weight, $|a_i|\le30$ and
/// $\delta = 5$: 15 s against the dense conic route's 6.5 s at D = 40, 5.0 s against
/// 14 s at D = 48, 3.8 s against 26 s at D = 56, 7.6 s against 55 s at D = 64).
pub(super) const WEIGHTED_SPLIT_MIN: usize = 2048;
/// Products the splitting route takes on a weighted objective, about.
pub(super) const SPLIT_PRODUCTS: f64 = 3000.0;

/// Products the weighted active-set route takes, about (the step channel with the shipped
/// weight: 871 at D = 64, 1214 at D = 128; smooth dimples at D = 64, 1303).
pub(super) const FACE_PRODUCTS: f64 = 1500.0;

/// Seconds [`solve`](super::solve) is estimated to take on a weighted objective of `nu` unknowns whose
/// product costs `product` seconds: the weighted active-set route for bounds alone from
/// [`FACE_MIN`]; for other limits the smaller of the splitting route's (a budget's
/// search a multiple of it; chosen from [`WEIGHTED_SPLIT_MIN`]) and the dense routes',
/// which first build $P$ from `nu` products.
pub(crate) fn weighted_route_seconds(nu: usize, box_only: bool, budget: bool, product: f64) -> f64 {
    if box_only && nu >= FACE_MIN {
        FACE_PRODUCTS * product
    } else {
        let dense = nu as f64 * product + route_seconds(nu, box_only, false, false);
        if box_only {
            dense
        } else {
            // the smaller of two growing costs, so the estimate grows too (the route
            // switches near where they cross)
            let split = SPLIT_PRODUCTS * product * if budget { BUDGET_SOLVES } else { 1.0 };
            dense.min(split)
        }
    }
}

/// Seconds [`solve`](super::solve)'s route is estimated to take on `nu` unknowns
/// ([`crate::resources::cost`]): the splitting route where it answers, else the
/// active-set route for bounds alone or clarabel's dense conic QP.
pub(crate) fn route_seconds(nu: usize, box_only: bool, takes_splitting: bool, budget: bool) -> f64 {
    use crate::resources::cost;
    let n = nu as f64;
    if budget {
        // the dense conic route or the multiplier search, whichever is the faster: the
        // smaller of two growing costs, so the estimate grows too
        return if takes_splitting {
            cost::dense_qp(n).min(BUDGET_SOLVES * cost::splitting(n))
        } else {
            cost::dense_qp(n)
        };
    }
    // (past DENSE_MAX a problem the splitting route does not take is refused; its
    // estimate stays the dense route's, which keeps the estimate growing with nu)
    let split = takes_splitting
        && (nu > SPLIT_BOX_MIN || (!box_only && nu >= SPLIT_CONIC_MIN) || nu > DENSE_MAX);
    if split {
        cost::splitting(n)
    } else if box_only {
        cost::cholesky(n)
    } else {
        cost::dense_qp(n)
    }
}
