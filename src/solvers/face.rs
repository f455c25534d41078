//! Bounds on a weighted objective at any size: ADMM whose $x$-step is conjugate gradients
//! preconditioned by the exact unweighted solve, a polish on the free patches from columns
//! of the Hessian, and a Frank–Wolfe certificate on the whole problem.
//!
//! **Problem.** $\min_x f(x) = \tfrac12x^\top Px + q^\top x + 1$ over $\ell_i\le x_i\le u_i$
//! (stuck patches $\ell_i = u_i$), $P = 2\kappa^2H/c_w$ the weighted Hessian of
//! [`crate::problem::weights`] (its quadrature over the solve's modes): not diagonal in any
//! basis, but each product $Px$ is two transforms on the quadrature's nodes, and
//! $\epsilon P_1\preceq P\preceq w_{\max}P_1$ for the unweighted $P_1$, diagonal in the
//! eigenbasis ($\epsilon$ the weight's floor). No dense $P$ is formed: the dense route
//! builds one from $n$ products, which at D = 64 is 8 of its 9 seconds.
//!
//! **ADMM** (the OSQP iteration, as [`crate::solvers::splitting`]) on $x = z$, $z$ in the
//! box, with $\tilde P = P/\max\mu_1$. The $x$-step
//! $(\tilde P + (\sigma + \rho)I)\tilde x = \sigma x - \tilde q + \rho z - y$ is solved by
//! conjugate gradients from the last step's answer, preconditioned by
//! $(\tilde P_1 + (\sigma + \rho)I)^{-1}$ (two transforms): on the modes stiffer than
//! $\sigma + \rho$ the preconditioned spectrum lies in $[\epsilon, w_{\max}]$, on the rest
//! near 1, so a few iterations suffice (on the step channel with the shipped weight, 2.8
//! per ADMM iteration).
//!
//! **Polish.** A patch is predicted free where the ADMM's $z$ lies inside its box by more
//! than [`MARGIN`] of it (OSQP's slack-below-multiplier test keeps thirty times the final
//! free count free at the first tolerance on the step channel; a patch held wrongly only
//! costs a round). With the held values $v_H$, the problem in the free patches $F$,
//! $$\min_{\ell\le x_F\le u}\ \tfrac12x_F^\top P_{FF}x_F + (q + Pv_H)\_F^\top x_F + c_H,\qquad
//!   c_H = 1 + \tfrac12v_H^\top(Pv_H)\_H + q_H^\top v_H,$$
//! is solved exactly by the dense active-set route ([`crate::solvers::qp`]), $P_{FF}$ from the
//! columns $Pe_i$ ($i\in F$, one product each, kept across rounds). The certificate then
//! either holds or names the held patches with the largest shares of the gap, which join
//! $F$; each round lowers $f$, as the last answer is feasible for the next. After
//! [`POLISH_ROUNDS`] a tighter ADMM predicts again; after the last (or at the deadline),
//! the best design comes back with its gap, stopped at the limit
//! ([`QpStatus::StoppedAtLimit`]); without one, the solve fails, naming the gap. The free set is limited to [`POLISH_MAX`] patches; looser bounds are refused,
//! naming the count. Within the dense route's size (the route chosen for speed), a polish
//! that would free more than a quarter of the patches hands the problem to the dense route
//! instead, which builds $P$ from $n$ products but solves loose bounds faster: on the step
//! channel at D = 64 with $|a_i|\le1000$, 10.2 s against this route's 27 s (3119 patches
//! free, its sub-problem 21 s of it). So does an ADMM that has taken more products than the
//! dense route's $n$ columns, which bounds what the attempt wastes by that cost (the
//! thin-lines target at D = 40 under the shipped weight and $|a_i|\le3$: 1300 ADMM
//! iterations, 4.5 s, against the dense route's 2.2 s).
//!
//! **Certificate.** By convexity, for every feasible $x'$, $f(x')\ge f(x) + g^\top(x' - x)$
//! with $g = Px + q$, and minimising over the box,
//! $$f(x) - f^\* \le G = \sum_i\big(g_ix_i - \min(g_i\ell_i, g_iu_i)\big),$$
//! the Frank–Wolfe gap of the route's own objective (the same quadrature the dense route
//! solves). The route stops when $G\le\varepsilon f(x)$, or at $8R$, the gap's rounding
//! floor, where that is larger: $R = \sum_i r_i(u_i - \ell_i)$ over the patches inside
//! their bounds, with
//! $r_i = \varepsilon_{\text{mach}}\big(|q_i| + |(Px)\_i| + \sqrt{\log_2 N/n}\\,\\|Px\\|\_2\big)$
//! the rounding of a transform-based gradient ($N$ nodes), as
//! [`crate::solvers::active_set`]'s floor is of a dense one.
//!
//! On the step channel with the shipped weight and $|a_i|\le30$ (release build, this 2-core
//! machine, criterion in one run): at D = 64 the route takes 1.7 s against the dense
//! route's 7.2 s, with the same objective to $4\cdot10^{-15}$; at D = 128, 7.2 s with a gap
//! of $2\cdot10^{-17}$ (the dense route does not take 16 384 unknowns).

use faer::Mat;
use serde::Serialize;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::problem::constraints::{Limits, Reduction};
use crate::problem::operator::SpectralQuadratic;
use crate::problem::weights::WeightedObjective;
use crate::solvers::kernels::{
    dot, gradient_rounding, iterate, preconditioned_cg, AdmmState, AdmmStop, QpStatus, Splitting,
    XStep, EPS, POLISH_MAX, ROUNDINGS, SIGMA,
};
use crate::solvers::qp::{solve_bounded, Bounds, Qp};
use crate::stopwatch::Stopwatch;

/// How the weighted active-set route ran (`report.json`, `constraints.weighted_active_set`).
#[derive(Clone, Debug, Serialize, PartialEq)]
#[non_exhaustive]
pub struct FaceReport {
    /// Polish rounds (all ADMM tolerances).
    pub rounds: usize,
    /// Conjugate-gradient iterations of the ADMM's $x$-steps (one product each).
    pub cg_iterations: usize,
    /// Products with the weighted Hessian in all (CG, residuals, columns, gradients).
    pub products: usize,
    /// Free patches of the last polish.
    pub free: usize,
    /// The most free patches of any polish.
    pub largest_polish: usize,
    /// Columns $Pe_i$ computed for the polish (one product each).
    pub columns: usize,
    /// Time computing them (ms).
    pub columns_ms: f64,
    /// Time in the polish's dense solves (ms).
    pub subproblem_ms: f64,
    /// The gap's rounding floor $R$ (module docs).
    pub gap_rounding: f64,
    /// ADMM iterations (all tolerances).
    pub admm_iterations: usize,
    /// The ADMM's last relative primal and dual residuals.
    pub primal_residual: f64,
    /// See `primal_residual`.
    pub dual_residual: f64,
    /// Time in the ADMM (ms).
    pub admm_ms: f64,
}

/// The answer of [`solve`].
pub(crate) struct Faced {
    pub x: Vec<f64>,
    /// $G\ge f(x) - f^\*$.
    pub gap: f64,
    /// Solved (certified to the asked gap), or stopped at a limit with the gap above it.
    pub status: QpStatus,
    pub report: FaceReport,
}

/// Why [`solve`] does not take a problem, or `None`.
pub(crate) fn refusal(limits: &Limits, red: &Reduction) -> Option<&'static str> {
    if limits.homogeneous {
        Some("does not take a free field")
    } else if !limits.box_only() {
        Some("takes bounds and stuck patches only")
    } else if !(limits.lo.is_finite() && limits.hi.is_finite()) {
        Some("needs finite bounds")
    } else if red.groups.iter().any(|g| g.len() > 1) {
        Some("does not take tied patches")
    } else {
        None
    }
}

/// $Px$ in the unknowns $x$ ($P = 2\kappa^2H/c_w$).
pub(crate) fn product(op: &WeightedObjective, x: &[f64]) -> Vec<f64> {
    let s = 2.0 * op.kappa * op.kappa / op.c;
    op.apply(x).iter().map(|v| s * v).collect()
}

/// What the matrix-free routes take from a weighted objective.
pub(crate) struct Parts {
    /// $q$ in the unknowns.
    pub q: Vec<f64>,
    /// $P_1$, the unweighted Hessian over the same modes (no linear term).
    pub unweighted: SpectralQuadratic,
    /// $\sqrt{\log_2 N/n}$ of the gap's rounding floor (module docs).
    pub transform_rounding: f64,
}

/// [`Parts`] of `op`.
pub(crate) fn parts(op: &WeightedObjective) -> Parts {
    let n = op.patches();
    let s = 2.0 * op.kappa * op.kappa / op.c;
    let nodes = (op.nodes.0 * op.nodes.1) as f64;
    Parts {
        q: op.linear_term().iter().map(|v| op.kappa * v).collect(),
        unweighted: SpectralQuadratic::from_eigenvalues(
            op.grid(),
            &op.unweighted_eigenvalues()
                .iter()
                .map(|v| s * v)
                .collect::<Vec<_>>(),
        ),
        transform_rounding: nodes.log2().max(1.0).sqrt() / (n as f64).sqrt(),
    }
}

/// Solves the weighted problem of `limits` (which [`refusal`] takes; `red` its reduction)
/// to the relative gap `gap_rel` (module docs); with `handover`, a polish of more than a
/// quarter of the patches is left to the dense route.
pub(crate) fn solve(
    op: &WeightedObjective,
    limits: &Limits,
    red: &Reduction,
    gap_rel: f64,
    deadline: Instant,
    handover: bool,
) -> Result<Faced> {
    let (lo, hi) = red.patch_bounds(limits.lo, limits.hi);
    let Parts {
        q,
        unweighted,
        transform_rounding,
    } = parts(op);
    let mut report = FaceReport {
        rounds: 0,
        cg_iterations: 0,
        products: 0,
        free: 0,
        largest_polish: 0,
        columns: 0,
        columns_ms: 0.0,
        subproblem_ms: 0.0,
        gap_rounding: 0.0,
        admm_iterations: 0,
        primal_residual: 0.0,
        dual_residual: 0.0,
        admm_ms: 0.0,
    };
    let mu_max = unweighted
        .eigenvalues()
        .iter()
        .fold(0.0f64, |m, v| m.max(*v));
    if !(mu_max.is_finite() && mu_max > 0.0) {
        return Err(Error::LinearAlgebra(
            "the weighted constrained design's objective has no curvature".into(),
        ));
    }
    let prob = Face {
        op,
        q,
        lo,
        hi,
        stuck: red.unknown.iter().map(Option::is_none).collect(),
        unweighted,
        box_lo: limits.lo,
        box_hi: limits.hi,
        scale: 1.0 / mu_max,
        transform_rounding,
        handover,
    };
    let n = prob.n();
    let x: Vec<f64> = (0..n)
        .map(|i| 0.0f64.clamp(prob.lo[i], prob.hi[i]))
        .collect();
    let mut admm = AdmmState::start(x.clone(), Vec::new());
    let mut step = Step::new(&prob, x, admm.rho);
    let mut columns = std::collections::HashMap::new();
    let mut best = f64::INFINITY;
    let mut best_x: Option<Vec<f64>> = None;
    for eps in EPS {
        let t = Stopwatch::start();
        // the polish's products count against the handover's budget of n
        let outside = report.products - admm.products;
        let budget = handover.then(|| n.saturating_sub(outside));
        let stop = iterate(&prob, &mut step, &mut admm, eps, deadline, budget)?;
        report.products = outside + admm.products;
        report.cg_iterations = admm.inner;
        report.admm_iterations = admm.iterations;
        report.primal_residual = admm.primal;
        report.dual_residual = admm.dual;
        report.admm_ms += t.ms();
        match stop {
            AdmmStop::Converged | AdmmStop::IterationLimit => {}
            AdmmStop::ProductBudget => {
                return Err(Error::StoppedShort(format!(
                    "its ADMM took {} products without reaching {eps:.0e}, more than the dense route's {n} columns",
                    report.products
                )))
            }
            AdmmStop::Deadline => {
                return Err(Error::StoppedShort(format!(
                    "the weighted constrained design ran past its time budget after {} ADMM iterations (residual {:.1e}); nothing was written",
                    admm.iterations,
                    admm.residual()
                )))
            }
        }
        match polish(&prob, &admm, gap_rel, deadline, &mut columns, &mut report)? {
            Polish::Done(f) => return Ok(f),
            Polish::Short(gap, x) => {
                if gap < best {
                    best_x = x.or(best_x);
                }
                best = best.min(gap);
            }
        }
    }
    // every tolerance polished without a certificate: the best design found, stopped at
    // the route's limit
    match best_x {
        Some(x) => Ok(Faced {
            x,
            gap: best,
            status: QpStatus::StoppedAtLimit,
            report,
        }),
        None => Err(Error::StoppedShort(format!(
            "the weighted constrained design could not certify its answer (optimality gap {best:.2e} above {gap_rel:.0e} of the objective after {} ADMM iterations and {} active-set rounds); nothing was written",
            report.admm_iterations, report.rounds
        ))),
    }
}

/// What [`polish`] gave.
enum Polish {
    /// Certified, or past the deadline with the best design so far.
    Done(Faced),
    /// Not certified within [`POLISH_ROUNDS`]: the smallest gap reached and its design.
    Short(f64, Option<Vec<f64>>),
}

/// The problem and what its solves share.
struct Face<'o, 'p, 'a> {
    op: &'o WeightedObjective<'p, 'a>,
    q: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Patches at one value ($\ell_i = u_i$).
    stuck: Vec<bool>,
    /// $P_1$ (no linear term).
    unweighted: SpectralQuadratic,
    /// The box of every patch not stuck.
    box_lo: f64,
    box_hi: f64,
    /// $1/\max\mu_1$, the ADMM's scaling.
    scale: f64,
    /// $\sqrt{\log_2 N/n}$ of the rounding floor.
    transform_rounding: f64,
    /// Within the dense route's size, chosen for speed: an ADMM past n products, or a polish
    /// that would leave more than a quarter of the patches free, hands the problem to the
    /// dense route (an error its caller takes up).
    handover: bool,
}

impl Face<'_, '_, '_> {
    fn n(&self) -> usize {
        self.q.len()
    }

    fn fixed(&self, i: usize) -> bool {
        self.stuck[i]
    }

    fn gradient(&self, x: &[f64]) -> Vec<f64> {
        let mut g = product(self.op, x);
        for (gi, qi) in g.iter_mut().zip(&self.q) {
            *gi += qi;
        }
        g
    }

    fn value(&self, x: &[f64], g: &[f64]) -> f64 {
        1.0 + 0.5 * (dot(x, g) + dot(x, &self.q))
    }

    /// The certificate $G$ at `x` (gradient `g`) and its rounding floor $R$.
    fn gap(&self, x: &[f64], g: &[f64]) -> (f64, f64) {
        let gn = g
            .iter()
            .zip(&self.q)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let (mut gap, mut rounding) = (0.0, 0.0);
        for i in 0..self.n() {
            if self.fixed(i) {
                continue;
            }
            let (l, h) = (self.lo[i], self.hi[i]);
            gap += (g[i] * x[i] - (g[i] * l).min(g[i] * h)).max(0.0);
            if x[i] > l && x[i] < h {
                let ri = gradient_rounding(g[i], self.q[i], gn, self.transform_rounding);
                rounding += ri * (h - l);
            }
        }
        (gap, rounding)
    }
}

/// Polish rounds per ADMM tolerance.
const POLISH_ROUNDS: usize = 30;
/// The share of its box inside which the ADMM's $z$ predicts a patch free (module docs).
pub(crate) const MARGIN: f64 = 0.05;

/// The route's problem as the ADMM engine's (scaled, $\tilde P = P/\max\mu_1$; no pairs, no
/// L1 penalty).
impl Splitting for Face<'_, '_, '_> {
    fn lo(&self) -> &[f64] {
        &self.lo
    }
    fn hi(&self) -> &[f64] {
        &self.hi
    }
    fn pair_limit(&self, _: usize) -> f64 {
        0.0
    }
    fn diff(&self, _: &[f64]) -> Vec<f64> {
        Vec::new()
    }
    fn add_diff_t(&self, _: &[f64], _: &mut [f64]) {}
    fn hessian(&self, x: &[f64]) -> Vec<f64> {
        product(self.op, x).iter().map(|v| self.scale * v).collect()
    }
    fn linear(&self) -> Vec<f64> {
        self.q.iter().map(|v| self.scale * v).collect()
    }
    fn l1(&self) -> f64 {
        0.0
    }
}

/// The route's $x$-step: $(\tilde P + (\sigma + \rho)I)\tilde x = b$ by conjugate gradients
/// from the last step's answer, preconditioned by $(\tilde P_1 + (\sigma + \rho)I)^{-1}$, exact
/// in the eigenbasis: its preconditioned spectrum lies in $[\epsilon, w_{\max}]$ on the modes
/// stiffer than $\sigma + \rho$ and near 1 on the rest.
struct Step<'f, 'o, 'p, 'a> {
    prob: &'f Face<'o, 'p, 'a>,
    /// The last $x$-step's solution, the next one's start (kept across tolerances).
    xt: Vec<f64>,
    /// The preconditioner, $\tilde P_1 + \tfrac12(\sigma + \rho)I$ unscaled, and the bits of
    /// the $\rho$ it was made for.
    pre: SpectralQuadratic,
    pre_rho: u64,
}

impl<'f, 'o, 'p, 'a> Step<'f, 'o, 'p, 'a> {
    fn new(prob: &'f Face<'o, 'p, 'a>, xt: Vec<f64>, rho: f64) -> Self {
        Step {
            prob,
            xt,
            pre: prob.unweighted.shifted(0.5 * (SIGMA + rho) / prob.scale),
            pre_rho: rho.to_bits(),
        }
    }
}

impl XStep for Step<'_, '_, '_, '_> {
    fn begin(&mut self, _: &[f64]) {}

    fn solve(&mut self, rho: f64, b: &[f64], eps: f64) -> (Vec<f64>, usize, usize) {
        let prob = self.prob;
        if rho.to_bits() != self.pre_rho {
            self.pre = prob.unweighted.shifted(0.5 * (SIGMA + rho) / prob.scale);
            self.pre_rho = rho.to_bits();
        }
        let tol = (0.1 * eps).clamp(1e-10, 1e-4);
        let its = shifted_cg(prob, &self.pre, SIGMA + rho, b, &mut self.xt, tol);
        (self.xt.clone(), its, its + 1)
    }
}

/// Conjugate gradients on $(\tilde P + sI)v = b$ from `v`, preconditioned by `pre`
/// ($P_1 + (s/\text{scale})I$, so $\text{scale}^{-1}$ times its inverse is the preconditioner);
/// the iterations taken.
fn shifted_cg(
    prob: &Face,
    pre: &SpectralQuadratic,
    shift: f64,
    b: &[f64],
    v: &mut [f64],
    tol: f64,
) -> usize {
    let sc = prob.scale;
    let apply = |p: &[f64]| -> Vec<f64> {
        product(prob.op, p)
            .iter()
            .zip(p)
            .map(|(a, x)| sc * a + shift * x)
            .collect()
    };
    let precond = |r: &[f64]| -> Vec<f64> { pre.apply_inverse(r).iter().map(|a| a / sc).collect() };
    preconditioned_cg(apply, precond, b, v, tol)
}

/// Polish rounds from the ADMM state (module docs). `columns` keeps the products $Pe_i$
/// across rounds and tolerances.
fn polish(
    prob: &Face,
    s: &AdmmState,
    gap_rel: f64,
    deadline: Instant,
    columns: &mut std::collections::HashMap<usize, Vec<f64>>,
    report: &mut FaceReport,
) -> Result<Polish> {
    let n = prob.n();
    let (lo, hi) = (&prob.lo, &prob.hi);
    let mut free: Vec<bool> = (0..n)
        .map(|i| {
            !prob.fixed(i)
                && s.zb[i] > lo[i] + MARGIN * (hi[i] - lo[i])
                && s.zb[i] < hi[i] - MARGIN * (hi[i] - lo[i])
        })
        .collect();
    let mut x: Vec<f64> = (0..n)
        .map(|i| {
            if free[i] {
                s.zb[i].clamp(lo[i], hi[i])
            } else if prob.fixed(i) || s.zb[i] - lo[i] < hi[i] - s.zb[i] {
                lo[i]
            } else {
                hi[i]
            }
        })
        .collect();
    // f - G at the ADMM's point bounds the optimum from below (the sub-problems' floor)
    let g0 = prob.gradient(&x);
    report.products += 1;
    let mut floor = (prob.value(&x, &g0) - prob.gap(&x, &g0).0).max(0.0);
    let mut best = f64::INFINITY;
    let mut best_x: Option<Vec<f64>> = None;
    for _ in 0..POLISH_ROUNDS {
        if Instant::now() > deadline {
            return match best_x {
                Some(x) => Ok(Polish::Done(Faced {
                    x,
                    gap: best,
                    status: QpStatus::StoppedAtLimit,
                    report: report.clone(),
                })),
                None => Err(Error::StoppedShort(format!(
                    "the weighted constrained design ran past its time budget after {} polish rounds (gap {best:.1e}); nothing was written",
                    report.rounds
                ))),
            };
        }
        report.rounds += 1;
        let idx: Vec<usize> = (0..n).filter(|&i| free[i]).collect();
        let nf = idx.len();
        report.free = nf;
        if prob.handover && 4 * nf > n {
            return Err(Error::StoppedShort(format!(
                "its polish would leave {nf} of the {n} unknowns free, more than a quarter: the dense route's {n} columns cost about what these do, and its solve is the faster"
            )));
        }
        if nf > POLISH_MAX {
            return Err(Error::TooLarge(format!(
                "the weighted constrained design's polish has {nf} free patches, more than the {POLISH_MAX} its dense solve takes: tighten the bounds or lower the resolution"
            )));
        }
        report.largest_polish = report.largest_polish.max(nf);
        // the held patches' part: P v_H, and the constant 1 + v_H' P v_H / 2 + q_H' v_H
        let held: Vec<f64> = (0..n).map(|i| if free[i] { 0.0 } else { x[i] }).collect();
        let ph = product(prob.op, &held);
        report.products += 1;
        if nf > 0 {
            let t = Stopwatch::start();
            let mut e = vec![0.0; n];
            for &i in &idx {
                if let std::collections::hash_map::Entry::Vacant(v) = columns.entry(i) {
                    e[i] = 1.0;
                    v.insert(product(prob.op, &e));
                    e[i] = 0.0;
                    report.products += 1;
                    report.columns += 1;
                }
            }
            let mut p = Mat::from_fn(nf, nf, |a, b| columns[&idx[b]][idx[a]]);
            for b in 0..nf {
                for a in 0..b {
                    let v = 0.5 * (p[(a, b)] + p[(b, a)]);
                    p[(a, b)] = v;
                    p[(b, a)] = v;
                }
            }
            report.columns_ms += t.ms();
            let qf: Vec<f64> = idx.iter().map(|&i| prob.q[i] + ph[i]).collect();
            let constant = 1.0 + 0.5 * dot(&held, &ph) + dot(&held, &prob.q);
            let start: Vec<f64> = idx.iter().map(|&i| x[i]).collect();
            let qp = Qp {
                p: &p,
                q: &qf,
                constant,
                bounds: Bounds::Box {
                    lo: prob.box_lo,
                    hi: prob.box_hi,
                },
                gap_rel: 1e-3 * gap_rel,
                floor,
                start: Some(&start),
            };
            let t = Stopwatch::start();
            let sol = solve_bounded(&qp, true)?;
            report.subproblem_ms += t.ms();
            for (k, &i) in idx.iter().enumerate() {
                x[i] = sol.x[k].clamp(lo[i], hi[i]);
            }
        }
        let g = prob.gradient(&x);
        report.products += 1;
        let f = prob.value(&x, &g);
        let (gap, rounding) = prob.gap(&x, &g);
        report.gap_rounding = rounding;
        floor = floor.max(f - gap);
        if gap <= (gap_rel * f.max(0.0)).max(ROUNDINGS * rounding) {
            return Ok(Polish::Done(Faced {
                x,
                gap,
                status: QpStatus::Solved,
                report: report.clone(),
            }));
        }
        if gap < best {
            best_x = Some(x.clone());
        }
        best = best.min(gap);
        // the held patches with the largest shares of the gap join the free ones
        let share = |i: usize| (g[i] * x[i] - (g[i] * lo[i]).min(g[i] * hi[i])).max(0.0);
        let top = (0..n)
            .filter(|&i| !free[i] && !prob.fixed(i))
            .map(share)
            .fold(0.0, f64::max);
        if top <= 0.0 {
            break;
        }
        for (i, f) in free.iter_mut().enumerate() {
            if !*f && !prob.fixed(i) && share(i) >= 0.1 * top {
                *f = true;
            }
        }
    }
    Ok(Polish::Short(best, best_x))
}
