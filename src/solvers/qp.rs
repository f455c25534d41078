//! The bounded least squares of a scene as a QP: clarabel solves it on the patches that a
//! primal active-set predictor leaves free, and a Frank–Wolfe gap on the full problem
//! certifies the result.
//!
//! The QP of [`crate::design::bounded`] is
//! $$\min_x f(x) = \tfrac12 x^\top P x + q^\top x,\qquad \ell \le x_i \le u
//!   \quad(\text{or } \ell e \le x_i \le u e,\ 0 \le e \le 1),$$
//! with $P$ the dense, gauge-singular Gram matrix of the live patches. An interior-point
//! method refactors a dense KKT matrix at every iteration, yet at the optimum of a sharp
//! target nearly every patch sits at a bound (746 of 784 for the shipped step channel). So:
//!
//! 1. **Predictor** ([`crate::solvers::active_set`]): the primal active-set method for
//!    bounded-variable least squares (Stark & Parker 1995) in Gram form proposes which
//!    patches are held at which bound and which are free ($F$). It stops when no held
//!    patch has a wrong-signed multiplier (a patch whose column would make $P_{FF}$
//!    singular to rounding is followed along its direction of no curvature to a bound
//!    while $f$ falls along it, and otherwise, such as a whole gauge row, stays where it
//!    is), or over its
//!    budget, the work the full QP would cost (loose bounds: the full QP goes to
//!    clarabel). Stopped with every multiplier right, its point is certified on the full
//!    problem (step 3) and, when that holds, is the answer with no clarabel solve.
//! 2. **clarabel** solves the QP over $F$ (and $e$) with every other patch held at its
//!    bound: $x_j = \ell$ or $u$ (box), $x_j = \ell e$ or $u e$ (shared field free), which
//!    keeps the reduced problem a convex QP in the remaining unknowns.
//! 3. **Certificate.** At clarabel's solution $x$, with $g = Px + q$, the Frank–Wolfe gap
//!    $$G(x) = g^\top x - \min_{y\ \text{admissible}} g^\top y
//!    = \sum_i \big(g_ix_i - \min(g_i\ell, g_iu)\big)$$
//!    (cone: $g^\top x - \min(0, \sum_i\min(g_i\ell, g_iu))$, as $f$ does not depend on $e$)
//!    bounds $f(x) - f^\*$ from above by convexity; with $f$ carrying its constant it is in
//!    the units of the squared relative error. A held patch whose multiplier has the wrong
//!    sign adds $|g_j|(u-\ell)$ to $G$. While $G > \varepsilon f(x)$, the held patches that
//!    add more than $\varepsilon f(x)/n$ join $F$ and clarabel solves again. After six
//!    rounds, or when $F$ would hold more than half the patches, clarabel solves the full
//!    QP, the plain route. No gap is asked below 8 times its own rounding $R$
//!    ([`gap_rounding`]: the gradient's rounding times the box over the patches inside
//!    it), which the report gives. $G$ is reported either way; with many patches free it is loose
//!    (free patches add $|g_i|$ times their distance to a bound), so for the full QP it can
//!    stand well above clarabel's own $10^{-8}$ duality gap.

use crate::stopwatch::Stopwatch;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use faer::Mat;
use serde::Serialize;

use crate::error::{invalid, Error, Result};
use crate::solvers::active_set::{predict, rounding, Hold};
use crate::solvers::solve::matvec;
use crate::vector::dot;

/// Reduced solves before the full QP is solved instead.
pub(crate) const MAX_ROUNDS: usize = 6;

/// The box (or cone) the scaled unknowns live in.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Bounds {
    /// lo <= x_i <= hi for every live patch.
    Box { lo: f64, hi: f64 },
    /// lo e <= x_i <= hi e, 0 <= e <= 1 (the shared field free).
    Cone { lo: f64, hi: f64 },
}

impl Bounds {
    fn lo_hi(&self) -> (f64, f64) {
        match *self {
            Bounds::Box { lo, hi } | Bounds::Cone { lo, hi } => (lo, hi),
        }
    }
}

/// How the QP was solved (`report.json`, `solver.active_set`).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct ActiveSetReport {
    /// Newton steps of the predictor.
    pub predictor_steps: usize,
    /// Whether the predictor ran out of budget (loose bounds: the full QP is solved).
    pub predictor_abandoned: bool,
    /// Time in the unconstrained predictor (ms).
    pub predictor_ms: f64,
    /// Patches the predictor left free.
    pub predicted_free: usize,
    /// clarabel solves (the last is the answer; 0 when the predictor's own point was
    /// certified).
    pub rounds: usize,
    /// Unknowns of the last clarabel problem.
    pub reduced_unknowns: usize,
    /// Patches held at a bound in it.
    pub held: usize,
    /// Whether the last clarabel problem was the full QP.
    pub full_qp: bool,
    /// The Frank–Wolfe gap $G \ge f(x) - f^\*$ at the answer, in units of the squared
    /// relative error.
    pub optimality_gap: f64,
    /// The rounding of that gap at the answer (the gradient's rounding times the box
    /// width, over the patches inside their bounds): the gap is asked to be at most the
    /// larger of its tolerance and 8 times this, as no solve can certify a point below it.
    pub gap_rounding: f64,
    /// $f(x)$ at the answer (the squared relative error on the QP's modes).
    pub objective: f64,
}

/// The solution of the QP.
pub(crate) struct QpSolution {
    /// Projected onto the bounds.
    pub x: Vec<f64>,
    /// Shared-field fraction (1 for a box).
    pub e: f64,
    pub status: SolverStatus,
    /// clarabel's iterations summed over the rounds.
    pub iterations: u32,
    pub active_set: ActiveSetReport,
}

/// $\min_x \tfrac12 x^\top Px + q^\top x + c_0$ over `bounds`, with $c_0$ such that the
/// objective is nonnegative (the squared relative error for a design).
pub(crate) struct Qp<'a> {
    pub p: &'a Mat<f64>,
    pub q: &'a [f64],
    pub constant: f64,
    pub bounds: Bounds,
    /// $\varepsilon$: the certificate asks $G \le \varepsilon f$.
    pub gap_rel: f64,
    /// A lower bound on the optimum (the unconstrained objective): clarabel's absolute
    /// gap tolerance is $\varepsilon$ times it, as its objective omits the constant.
    pub floor: f64,
    /// Where the predictor starts (projected onto the bounds), e.g. the unconstrained
    /// minimiser; `None` starts every patch at the bound $-q$ points to.
    pub start: Option<&'a [f64]>,
}

/// Solves `qp`: by the active-set reduction (module docs) or, with `active_set` false, as
/// one full QP.
pub(crate) fn solve_bounded(qp: &Qp, active_set: bool) -> Result<QpSolution> {
    let n = qp.q.len();
    if !active_set {
        return solve_from(qp, vec![Hold::Free; n], &Predicted::default());
    }
    let (lo, hi) = qp.bounds.lo_hi();
    let clock = Stopwatch::start();
    let proposal = predict(qp.p, qp.q, lo, hi, qp.start);
    let mut hold = proposal.hold;
    let predicted = Predicted {
        steps: proposal.steps,
        abandoned: proposal.abandoned,
        ms: clock.ms(),
        free: hold.iter().filter(|h| **h == Hold::Free).count(),
    };
    if predicted.abandoned {
        hold.fill(Hold::Free);
    }
    if let Some(x) = proposal.x {
        // every multiplier of the right sign: the predictor's point is the optimum up to
        // rounding, and when the certificate says so no clarabel solve is needed
        let (f, gap, _, rounding) = gap_at(qp, &x);
        if gap <= target(qp, f, rounding) {
            return Ok(QpSolution {
                x,
                e: 1.0,
                status: SolverStatus::Solved,
                iterations: 0,
                active_set: ActiveSetReport {
                    predictor_steps: predicted.steps,
                    predictor_abandoned: false,
                    predictor_ms: predicted.ms,
                    predicted_free: predicted.free,
                    rounds: 0,
                    reduced_unknowns: 0,
                    held: n - predicted.free,
                    full_qp: false,
                    optimality_gap: gap.max(0.0),
                    gap_rounding: rounding,
                    objective: f,
                },
            });
        }
    }
    solve_from(qp, hold, &predicted)
}

/// $f(x)$, the Frank–Wolfe gap $G(x)$ of `qp` at `x`, each patch's share of it and the
/// gap's rounding ([`gap_rounding`]), all from one product $Px$.
fn gap_at(qp: &Qp, x: &[f64]) -> (f64, f64, Vec<f64>, f64) {
    let g: Vec<f64> = matvec(qp.p, x)
        .iter()
        .zip(qp.q)
        .map(|(a, b)| a + b)
        .collect();
    let f = 0.5 * dot(x, &g) + 0.5 * dot(x, qp.q) + qp.constant;
    let (gap, share) = frank_wolfe_gap(&g, x, qp.bounds);
    (f, gap, share, gap_rounding(qp, x, &g))
}

/// What the predictor did, for the report.
#[derive(Default)]
struct Predicted {
    steps: usize,
    abandoned: bool,
    ms: f64,
    free: usize,
}

/// Steps 2 and 3 of the module docs from the proposal `hold`.
fn solve_from(qp: &Qp, mut hold: Vec<Hold>, predicted: &Predicted) -> Result<QpSolution> {
    let n = qp.q.len();
    let cone = matches!(qp.bounds, Bounds::Cone { .. });
    let mut iterations = 0;
    let mut rounds = 0;
    loop {
        let free = hold.iter().filter(|h| **h == Hold::Free).count();
        let full = rounds >= MAX_ROUNDS || 2 * free > n;
        if full {
            hold.fill(Hold::Free);
        }
        rounds += 1;
        let (x, e, status, it) = solve_reduced(qp.p, qp.q, qp.bounds, &hold, gap_tolerance(qp))?;
        iterations += it;
        let (f, gap, share, rounding) = gap_at(qp, &x);
        let target = target(qp, f, rounding);
        let mut joined = 0;
        if gap > target && !full {
            for (h, s) in hold.iter_mut().zip(&share) {
                if *h != Hold::Free && *s > target / n as f64 {
                    *h = Hold::Free;
                    joined += 1;
                }
            }
        }
        if joined == 0 {
            let free = hold.iter().filter(|h| **h == Hold::Free).count();
            return Ok(QpSolution {
                x,
                e,
                status,
                iterations,
                active_set: ActiveSetReport {
                    predictor_steps: predicted.steps,
                    predictor_abandoned: predicted.abandoned,
                    predictor_ms: predicted.ms,
                    predicted_free: predicted.free,
                    rounds,
                    reduced_unknowns: free + usize::from(cone),
                    held: n - free,
                    full_qp: full,
                    optimality_gap: gap.max(0.0),
                    gap_rounding: rounding,
                    objective: f,
                },
            });
        }
    }
}

/// Roundings of the gap ([`gap_rounding`]) within which a certificate is taken as met:
/// another solve cannot bring a point's gap below its own rounding.
const ROUNDINGS: f64 = 8.0;

/// The gap a point of objective `f` must reach: $\varepsilon f$, or [`ROUNDINGS`] times
/// the rounding of its gap where that is larger.
fn target(qp: &Qp, f: f64, rounding: f64) -> f64 {
    (qp.gap_rel * f.max(qp.gap_rel)).max(ROUNDINGS * rounding)
}

/// The rounding of the Frank–Wolfe gap at `x`: $R = \sum_i\delta_i(u - \ell)$ over the
/// patches inside their bounds or with $|g_i|\le\delta_i$, with
/// $\delta_i = \varepsilon\big(\sum_j|P_{ij}x_j| + |q_i|\big)$ the rounding of
/// $g_i = (Px + q)_i$. A held patch with $|g_i| > \delta_i$ adds nothing to $G$ whatever
/// its rounding; any other adds up to $|g_i|(u - \ell)$, and $g_i$ is known only to
/// $\delta_i$. At large amplitudes on an ill-conditioned $P$ ($|P||x|\gg|Px|$) it can stand
/// above what is asked: on the step channel at D = 72 with $|x_i|\le1000$,
/// $R = 9\cdot10^{-11}$ at the optimum, below the $3\cdot10^{-10}$ a plain design asks of
/// an objective of 0.30 but far above the $10^{-12}$ the splitting route's polish asks of
/// its reduced problems.
fn gap_rounding(qp: &Qp, x: &[f64], g: &[f64]) -> f64 {
    let (lo, hi) = qp.bounds.lo_hi();
    let width = hi - lo;
    let mut r = 0.0;
    for (i, (xi, gi)) in x.iter().zip(g).enumerate() {
        let delta = rounding(qp.p, x, qp.q, i);
        if (*xi > lo && *xi < hi) || gi.abs() <= delta {
            r += delta * width;
        }
    }
    r
}

/// clarabel's absolute gap tolerance for `qp` (see [`Qp::floor`]); rounding of an objective
/// of order `constant` sets the least.
pub(crate) fn gap_tolerance(qp: &Qp) -> f64 {
    (qp.gap_rel * qp.floor).max(1e-15 * qp.constant.abs().max(1.0))
}

/// The Frank–Wolfe gap $G(x) \ge f(x) - f^\*$ (module docs) and each patch's share
/// $g_ix_i - \min(g_i\ell, g_iu) \ge 0$ of it.
fn frank_wolfe_gap(g: &[f64], x: &[f64], bounds: Bounds) -> (f64, Vec<f64>) {
    let (lo, hi) = bounds.lo_hi();
    let share: Vec<f64> = g
        .iter()
        .zip(x)
        .map(|(gi, xi)| gi * xi - (gi * lo).min(gi * hi))
        .collect();
    let gx = dot(g, x);
    let lin_min = gx - share.iter().sum::<f64>();
    let gap = match bounds {
        Bounds::Box { .. } => gx - lin_min,
        // g_e = 0: e enters only through the constraints, and min over e in [0, 1]
        Bounds::Cone { .. } => gx - lin_min.min(0.0),
    };
    (gap, share)
}

/// clarabel on the free patches (and $e$), the others held (module docs, step 2). Returns the
/// full `x`, projected onto the bounds, and `e`.
fn solve_reduced(
    p: &Mat<f64>,
    q: &[f64],
    bounds: Bounds,
    hold: &[Hold],
    tol_abs: f64,
) -> Result<(Vec<f64>, f64, SolverStatus, u32)> {
    let n = q.len();
    let (lo, hi) = bounds.lo_hi();
    let cone = matches!(bounds, Bounds::Cone { .. });
    let free: Vec<usize> = (0..n).filter(|&i| hold[i] == Hold::Free).collect();
    let nf = free.len();
    let nv = nf + usize::from(cone);
    // held values (box) or coefficients of e (cone)
    let held: Vec<f64> = hold
        .iter()
        .map(|h| match h {
            Hold::Lo => lo,
            Hold::Hi => hi,
            Hold::Free => 0.0,
        })
        .collect();
    let ph = matvec(p, &held);
    // P_red, upper triangle by columns
    let mut colptr = Vec::with_capacity(nv + 1);
    let mut rowval = Vec::with_capacity(nv * (nv + 1) / 2);
    let mut nzval = Vec::with_capacity(nv * (nv + 1) / 2);
    colptr.push(0);
    for (b, &j) in free.iter().enumerate() {
        let col = p.col_as_slice(j);
        for (a, &i) in free.iter().enumerate().take(b + 1) {
            rowval.push(a);
            nzval.push(col[i]);
        }
        colptr.push(rowval.len());
    }
    let mut qr: Vec<f64> = free.iter().map(|&i| q[i]).collect();
    if cone {
        for (a, &i) in free.iter().enumerate() {
            rowval.push(a);
            nzval.push(ph[i]);
        }
        rowval.push(nf);
        nzval.push(dot(&held, &ph));
        colptr.push(rowval.len());
        qr.push(dot(&held, q));
    } else {
        for (v, &i) in qr.iter_mut().zip(&free) {
            *v += ph[i];
        }
    }
    let pr = CscMatrix::new(nv, nv, colptr, rowval, nzval);
    // G z <= h as G z + s = h, s >= 0
    let (mut ti, mut tj, mut tv, mut hv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0;
    for j in 0..nf {
        if cone {
            // x_j - hi e <= 0, lo e - x_j <= 0
            ti.extend([row, row, row + 1, row + 1]);
            tj.extend([j, nf, j, nf]);
            tv.extend([1.0, -hi, -1.0, lo]);
            hv.extend([0.0, 0.0]);
        } else {
            ti.extend([row, row + 1]);
            tj.extend([j, j]);
            tv.extend([1.0, -1.0]);
            hv.extend([hi, -lo]);
        }
        row += 2;
    }
    if cone {
        ti.extend([row, row + 1]);
        tj.extend([nf, nf]);
        tv.extend([1.0, -1.0]);
        hv.extend([1.0, 0.0]);
        row += 2;
    }
    let g = CscMatrix::new_from_triplets(row, nv, ti, tj, tv);
    let (z, status, iterations) = if nv == 0 {
        (Vec::new(), SolverStatus::Solved, 0)
    } else {
        run_clarabel(&pr, &qr, &g, &hv, tol_abs)?
    };
    let e = if cone { z[nf].clamp(0.0, 1.0) } else { 1.0 };
    let mut x: Vec<f64> = held.iter().map(|c| c * e).collect();
    let (a, b) = ((lo * e).min(hi * e), (lo * e).max(hi * e));
    for (&i, v) in free.iter().zip(&z) {
        x[i] = v.clamp(a, b);
    }
    Ok((x, e, status, iterations))
}

/// Runs clarabel on $\min \tfrac12 z^\top P z + q^\top z$, $Gz \le h$.
fn run_clarabel(
    p: &CscMatrix<f64>,
    q: &[f64],
    g: &CscMatrix<f64>,
    h: &[f64],
    tol_abs: f64,
) -> Result<(Vec<f64>, SolverStatus, u32)> {
    // faer's supernodal LDL^T for the KKT system: the Hessian block is dense. Measured on
    // the shipped scene (D = 28, full QP): iterative refinement cost a third of the time
    // and moved the objective by ~1e-9 relative, so the first attempt goes without it;
    // one thread beats two here.
    let first = Attempt {
        gap_abs: tol_abs,
        feas: None,
        refine: false,
        max_iter: 200,
    };
    let sol = clarabel_solve(
        p,
        q,
        g,
        h,
        &[SupportedConeT::NonnegativeConeT(h.len())],
        first,
    )?;
    if matches!(
        sol.status,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible
    ) {
        return Err(invalid(
            "the hardware bounds admit no design (the QP is infeasible)",
        ));
    }
    Ok((sol.x, sol.status, sol.iterations))
}

/// The tolerances of clarabel's first attempt (see [`clarabel_solve`]).
#[derive(Clone, Copy)]
pub(crate) struct Attempt {
    /// Absolute duality-gap tolerance (the relative one is left out of the way).
    pub gap_abs: f64,
    /// Feasibility tolerance (clarabel's default when `None`).
    pub feas: Option<f64>,
    pub refine: bool,
    pub max_iter: u32,
}

/// clarabel on $\min\tfrac12z^\top Pz + q^\top z$, $Az + s = b$, $s\in$ `cones`: first at
/// `first`'s tolerances; where clarabel cannot reach them (an ill-conditioned $P$), again at
/// its default tolerances ($10^{-8}$) with iterative refinement, the status saying how it
/// ended.
pub(crate) fn clarabel_solve(
    p: &CscMatrix<f64>,
    q: &[f64],
    a: &CscMatrix<f64>,
    b: &[f64],
    cones: &[SupportedConeT<f64>],
    first: Attempt,
) -> Result<clarabel::solver::DefaultSolution<f64>> {
    let fallback = Attempt {
        gap_abs: 1e-8,
        feas: Some(1e-8),
        refine: true,
        max_iter: first.max_iter,
    };
    let mut last = None;
    for (k, at) in [first, fallback].into_iter().enumerate() {
        let mut builder = DefaultSettingsBuilder::default();
        builder
            .verbose(false)
            .direct_solve_method("faer".to_owned())
            .iterative_refinement_enable(at.refine)
            .max_threads(1)
            .max_iter(at.max_iter)
            .tol_gap_abs(at.gap_abs)
            .tol_gap_rel(if k == 0 { 1e-14 } else { 1e-8 });
        if let Some(f) = at.feas {
            builder.tol_feas(f);
        }
        let settings = builder
            .build()
            .map_err(|e| Error::LinearAlgebra(format!("QP settings: {e:?}")))?;
        let mut s = DefaultSolver::new(p, q, a, b, cones, settings)
            .map_err(|e| Error::LinearAlgebra(format!("QP setup failed: {e:?}")))?;
        s.solve();
        let done = matches!(
            s.solution.status,
            SolverStatus::Solved | SolverStatus::PrimalInfeasible
        );
        last = Some(s.solution);
        if done {
            break;
        }
    }
    last.ok_or_else(|| Error::LinearAlgebra("no QP solve ran".into()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// $P = R^\top R$ with $R$ of rank `rank` < n (a null space like the gauge's), $q = -R^\top t$,
    /// $c_0 = \tfrac12|t|^2$: the objective is $\tfrac12|Rx - t|^2 \ge 0$.
    /// A xorshift stream from `state` (uniform in $[-\tfrac12, \tfrac12)$).
    fn stream(mut s: u64) -> impl FnMut() -> f64 {
        move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        }
    }

    /// $m$ smooth-ish responses of $n$ patches with decaying singular values, like patch
    /// responses.
    fn responses(m: usize, n: usize, rnd: &mut impl FnMut() -> f64) -> Mat<f64> {
        Mat::from_fn(m, n, |i, j| {
            rnd() / (1.0 + i as f64) + 0.3 * ((i * j) as f64).cos() / (1.0 + i as f64)
        })
    }

    /// $\tfrac12\\|Ra - t\\|^2$ as $(P, q, c)$.
    fn normal_equations(r: &Mat<f64>, t: &[f64]) -> (Mat<f64>, Vec<f64>, f64) {
        let p = r.transpose() * r;
        let q: Vec<f64> = (0..r.ncols())
            .map(|j| -(0..r.nrows()).map(|i| r[(i, j)] * t[i]).sum::<f64>())
            .collect();
        (p, q, 0.5 * dot(t, t))
    }

    fn least_squares(n: usize, rank: usize, seed: u64, scale: f64) -> (Mat<f64>, Vec<f64>, f64) {
        let mut rnd = stream(
            seed.wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407),
        );
        let r = responses(rank, n, &mut rnd);
        let t: Vec<f64> = (0..rank).map(|_| scale * rnd()).collect();
        normal_equations(&r, &t)
    }

    fn with_bounds<'a>(p: &'a Mat<f64>, q: &'a [f64], constant: f64, bounds: Bounds) -> Qp<'a> {
        Qp {
            p,
            q,
            constant,
            bounds,
            gap_rel: 1e-8,
            floor: 0.0,
            start: None,
        }
    }

    fn objective(qp: &Qp, x: &[f64]) -> f64 {
        0.5 * dot(x, &matvec(qp.p, x)) + dot(x, qp.q) + qp.constant
    }

    fn check_feasible(qp: &Qp, s: &QpSolution) {
        let (lo, hi) = qp.bounds.lo_hi();
        let (a, b) = match qp.bounds {
            Bounds::Box { .. } => (lo, hi),
            Bounds::Cone { .. } => (lo * s.e, hi * s.e),
        };
        assert!((0.0..=1.0).contains(&s.e));
        for v in &s.x {
            assert!(*v >= a && *v <= b, "{v} outside [{a}, {b}]");
        }
    }

    /// The active-set answer against the full QP, both from clarabel: objectives within
    /// the certificate, and the certificate itself at most gap_rel f.
    fn agrees_with_full_qp(qp: &Qp) -> (QpSolution, QpSolution) {
        let fast = solve_bounded(qp, true).unwrap();
        let full = solve_bounded(qp, false).unwrap();
        check_feasible(qp, &fast);
        check_feasible(qp, &full);
        let (ff, fu) = (objective(qp, &fast.x), objective(qp, &full.x));
        // each is within its own gap of the optimum
        assert!(
            ff - fu <= fast.active_set.optimality_gap + 1e-12 * fu.abs(),
            "{ff} vs {fu}"
        );
        assert!(
            fu - ff <= full.active_set.optimality_gap + 1e-12 * fu.abs(),
            "{ff} vs {fu}"
        );
        assert!(
            ((ff - fu) / fu).abs() < 1e-7,
            "active set {ff} vs full QP {fu}"
        );
        // and the reduction's certificate holds what it promises (the full QP is
        // certified only as far as clarabel's own tolerances carry the Frank–Wolfe gap)
        assert!(
            fast.active_set.full_qp || fast.active_set.optimality_gap <= qp.gap_rel * ff,
            "gap {:e} for f = {ff}",
            fast.active_set.optimality_gap
        );
        (fast, full)
    }

    #[test]
    fn binding_box_matches_the_full_qp_and_is_certified() {
        let (p, q, c) = least_squares(60, 50, 1, 40.0);
        let qp = with_bounds(&p, &q, c, Bounds::Box { lo: -1.0, hi: 1.0 });
        let (fast, _) = agrees_with_full_qp(&qp);
        assert!(!fast.active_set.full_qp, "{:?}", fast.active_set);
    }

    #[test]
    fn a_started_predictor_reaches_the_same_optimum() {
        let (p, q, c) = least_squares(60, 50, 3, 40.0);
        let minus_q: Vec<f64> = q.iter().map(|v| -v).collect();
        let minimiser = crate::solvers::solve::solve_eig_threshold(&p, &minus_q)
            .unwrap()
            .x;
        // seeded starts: inside, outside and at the bounds
        let mut s = 0x2545_f491_4f6c_dd1d_u64;
        let random: Vec<f64> = (0..q.len())
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                4.0 * ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5)
            })
            .collect();
        let plain = solve_bounded(
            &with_bounds(&p, &q, c, Bounds::Box { lo: -1.0, hi: 1.0 }),
            true,
        )
        .unwrap();
        for start in [
            &minimiser,
            &random,
            &vec![0.0; q.len()],
            &vec![-1.0; q.len()],
        ] {
            for bounds in [
                Bounds::Box { lo: -1.0, hi: 1.0 },
                Bounds::Box { lo: -0.2, hi: 1.5 },
                Bounds::Cone { lo: -1.0, hi: 0.5 },
            ] {
                let mut qp = with_bounds(&p, &q, c, bounds);
                qp.start = Some(start);
                agrees_with_full_qp(&qp);
            }
        }
        // and the same optimum as the predictor started from the signs of q
        let mut qp = with_bounds(&p, &q, c, Bounds::Box { lo: -1.0, hi: 1.0 });
        qp.start = Some(&minimiser);
        let started = solve_bounded(&qp, true).unwrap();
        let (a, b) = (objective(&qp, &started.x), objective(&qp, &plain.x));
        assert!(((a - b) / b).abs() < 1e-7, "{a} vs {b}");
    }

    #[test]
    fn a_wrong_proposal_is_corrected_by_the_certificate_rounds() {
        let (p, q, c) = least_squares(60, 50, 2, 40.0);
        let qp = with_bounds(&p, &q, c, Bounds::Box { lo: -1.0, hi: 1.0 });
        let right = solve_bounded(&qp, true).unwrap();
        assert!(!right.active_set.full_qp);
        // the optimum's own active set with three held patches put at the other bound
        let mut hold: Vec<Hold> = right
            .x
            .iter()
            .map(|v| match *v {
                -1.0 => Hold::Lo,
                1.0 => Hold::Hi,
                _ => Hold::Free,
            })
            .collect();
        let mut flipped = 0;
        for h in hold.iter_mut().step_by(7) {
            if flipped < 3 && *h != Hold::Free {
                *h = if *h == Hold::Lo { Hold::Hi } else { Hold::Lo };
                flipped += 1;
            }
        }
        assert_eq!(flipped, 3);
        let wrong = solve_from(&qp, hold, &Predicted::default()).unwrap();
        let a = &wrong.active_set;
        assert!(a.rounds > 1 && !a.full_qp, "{a:?}");
        check_feasible(&qp, &wrong);
        let (fw, fu) = (objective(&qp, &wrong.x), objective(&qp, &right.x));
        assert!(((fw - fu) / fu).abs() < 1e-7, "{fw} vs {fu}");
    }

    /// Loose bounds (from a third to two thirds of the patches free, past the quarter at
    /// which the predictor used to give up, with a singular $P$): the predictor's own point
    /// is certified, agrees with the full QP, and no clarabel solve runs.
    #[test]
    fn loose_bounds_are_certified_at_the_predictors_point() {
        for (scale, hi) in [(0.2, 1.0), (0.3, 1.0), (0.5, 1.0), (0.5, 0.6)] {
            let (p, q, c) = least_squares(80, 70, 3, scale);
            let qp = with_bounds(&p, &q, c, Bounds::Box { lo: -1.0, hi });
            let (fast, _) = agrees_with_full_qp(&qp);
            let a = &fast.active_set;
            assert!(
                !a.predictor_abandoned && a.rounds == 0 && 4 * a.predicted_free > 80,
                "{a:?}"
            );
        }
    }

    /// Columns that nearly repeat others (a patch whose response is another's to
    /// $5\cdot10^{-9}$): pushed into the factor after their twins they would make $P_{FF}$
    /// singular to rounding, so they are parked, yet $f$ falls along their direction of
    /// (almost) no curvature. The predictor follows it to a bound and its point is then
    /// certified with no clarabel solve; before, the parked patches kept their gradient
    /// and the certificate failed.
    #[test]
    fn a_direction_of_no_curvature_is_followed_to_a_bound() {
        let (n, m) = (80, 70);
        let mut rnd = stream(7);
        let mut r = responses(m, n, &mut rnd);
        for k in 0..6 {
            for i in 0..m {
                r[(i, 40 + k)] = r[(i, k)] + 5e-9 * rnd();
            }
        }
        let t: Vec<f64> = (0..m).map(|_| 0.5 * rnd()).collect();
        let (p, q, c) = normal_equations(&r, &t);
        let mut qp = with_bounds(&p, &q, c, Bounds::Box { lo: -1.0, hi: 1.0 });
        // as the splitting route's polish asks: the parked patch's 1e-10 tells here
        qp.gap_rel = 1e-12;
        let (fast, _) = agrees_with_full_qp(&qp);
        let a = &fast.active_set;
        assert!(
            !a.predictor_abandoned && a.rounds == 0 && 4 * a.predicted_free > 80,
            "{a:?}"
        );
    }

    #[test]
    fn the_free_shared_field_cone_matches_the_full_qp() {
        let (p, q, c) = least_squares(50, 40, 4, 40.0);
        for (lo, hi) in [(-1.0, 1.0), (-0.3, 1.0), (0.2, 1.0)] {
            agrees_with_full_qp(&with_bounds(&p, &q, c, Bounds::Cone { lo, hi }));
        }
    }

    #[test]
    #[expect(
        clippy::float_cmp,
        reason = "a box of zero width pins every patch to its one value"
    )]
    fn a_degenerate_box_holds_every_patch() {
        let (p, q, c) = least_squares(20, 15, 5, 10.0);
        let qp = with_bounds(&p, &q, c, Bounds::Box { lo: 0.5, hi: 0.5 });
        let s = solve_bounded(&qp, true).unwrap();
        assert!(s.x.iter().all(|v| *v == 0.5));
        assert_eq!(s.iterations, 0);
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 96, rng_seed: proptest::test_runner::RngSeed::Fixed(11), ..ProptestConfig::default() })]
        /// Whatever the bounds and the target's strength, the reduction answers the full QP.
        #[test]
        fn the_reduction_answers_the_full_qp(seed in 0u64..1000, n in 8usize..48, deficit in 0usize..6, scale in 0.01f64..100.0, lo in -1.0f64..0.5, width in 0.1f64..2.0, cone in any::<bool>()) {
            let (p, q, c) = least_squares(n, n - deficit.min(n - 2), seed, scale);
            let hi = lo + width;
            let bounds = if cone { Bounds::Cone { lo, hi } } else { Bounds::Box { lo, hi } };
            agrees_with_full_qp(&with_bounds(&p, &q, c, bounds));
        }
    }
}
