//! The constrained design at any size: ADMM on the spectral operator, an equality polish on
//! the active set it finds, and a Lagrangian certificate on the full problem.
//!
//! With $U = \operatorname{diag}(c_js_l)^{-1/2}\Phi$ orthogonal ([`crate::problem::operator`]), the
//! objective's matrix is $P = U^\top\operatorname{diag}(\mu)U$ with $\mu_{jl} = h_{jl}c_js_l$:
//! diagonal in the eigenbasis $v = Ux$, one transform away. No Gram matrix is formed for the
//! splitting.
//!
//! **Problem.** $\min_x f(x) = \tfrac12x^\top Px + q^\top x + 1$ over patches $x$ with
//! $\ell_i\le x_i\le u_i$ (stuck patches $\ell_i = u_i$), $|(Dx)\_k|\le\delta$ over neighbour
//! pairs and $(Dx)\_k = 0$ along tied groups, $D$ the pair-difference matrix.
//!
//! **ADMM** (the OSQP iteration, Stellato et al. 2020) on $Ax = z$, $A = [I; D]$,
//! $z\in[\ell,u]\times[-\delta,\delta]$: the $x$-step solves
//! $(\tilde P + \sigma I + \rho(I + D^\top D))\tilde x = \sigma x - \tilde q + A^\top(\rho z - y)$
//! by conjugate gradients in the eigenbasis (two transforms per iteration, for $D^\top D$),
//! preconditioned with the diagonal $\tilde\mu + \sigma + \rho + \rho m$ ($m$ the largest pair
//! degree; the preconditioned
//! spectrum lies in $[s/(s + \rho m),\ (s + 2\rho m)/(s + \rho m)]$, $s = \sigma + \rho$, a
//! condition number at most $1 + 2m/(1 + \sigma/\rho)$), with $\tilde P = P/\max\mu$;
//! $\rho$ adapts to the ratio of primal and dual residuals.
//!
//! **Polish.** The bounds and pairs ADMM finds active (slack below multiplier, as OSQP) form
//! a working set: active pairs join patches into components with offsets, a held patch
//! fixes its component. clarabel solves the problem in the free components $u$ alone
//! ($x = x_0 + Bu$, the Hessian $B^\top PB$ from the entries of
//! [`crate::problem::operator::GramTable`]) with every bound and pair that touches them as an
//! inequality; the active set of its answer is then solved exactly,
//! $B^\top PBu = -B^\top(Px_0 + q)$, an interior point being only near its face (its
//! stationarity residual would stand in the certificate). Where that face's optimum
//! breaks a limit, primal active-set steps follow ([`repair`]): from the interior point
//! towards the face's optimum as far as the limits allow, the limits that stop the step
//! joining the face, and again; the objective falls at every step. Where a round leaves
//! the objective unchanged, the pairs it blames free their components as well (releasing a
//! pair whose two ends are pinned elsewhere moves nothing). Before these two, the step
//! channel at D = 40 with $|a_i|\le30$ and $\delta = 5$ stopped at a gap of $3\cdot10^{-8}$
//! after four ADMM accuracies and 8 s (the dense route certifies $10^{-11}$); now 2.8 s,
//! certified to $6\cdot10^{-12}$ after six rounds. Where
//! clarabel's solve is estimated to cost more than the ADMM has so far (both by the cost
//! model of [`crate::resources::cost`], not by clocks), the polish waits
//! for the next, tighter ADMM, whose working set is nearer the answer (the last accuracy
//! always polishes): a ski-rental rule, losing at most that time either way. Likewise,
//! after ten rounds without the gap halving (working sets that cycle) the polish leaves
//! for the next ADMM where one follows. For bounds alone within the dense routes' size
//! (the route chosen for speed), a polish that would leave more than a quarter of the
//! unknowns free hands the problem to the dense active-set route: its one predictor run
//! costs about what one such round does (loose boxes; on the step channel at D = 72 with
//! $|a_i|\le1000$, 26 s against 152 s for the eleven rounds).
//!
//! **Certificate.** For any pair multipliers $y$ and feasible $x'$, by convexity and
//! $y^\top Dx'\le\delta\\|y\\|\_1$,
//! $$f(x')\ge f(x) + g^\top(x' - x) + y^\top Dx' - \delta\\|y\\|\_1,\qquad g = Px + q,$$
//! and minimising the right side over the box (and the tied groups) alone gives
//! $$f(x) - f^\* \le G = \sum_k\big(C_ku_k - \min(C_k\ell, C_kh)\big) +
//!   \sum_{\text{pairs}}\big(\delta|y_k| - y_k(Dx)\_k\big),$$
//! $C_k$ the sum of $c = g + D^\top y$ over group $k$: valid for every $y$. The multipliers
//! are first clarabel's and the ADMM's, corrected by flows along a spanning forest of the
//! active pairs that cancel $g$ on every patch off its bounds; where that $G$ is too large,
//! the $y$ that makes $G$ smallest, a linear program ([`best_multipliers`]). While
//! $G > \varepsilon f(x)$, the components of the items with the largest shares leave the
//! working set and the polish repeats; after the rounds, a tighter ADMM predicts again;
//! after the last, the solve fails, naming the gap.
//!
//! **L1.** An L1 budget goes by its multiplier ([`crate::solvers::constrained`]): the route
//! then minimises $f(x) + \nu\\|x\\|\_1$. The ADMM's $z$-step becomes the penalty's prox
//! within the box, the soft threshold by $\nu/\rho$ clipped to it (exact for a convex
//! function of one variable); a patch the threshold leaves at zero, where zero is inside
//! its box, is held there (`Zero`, the penalty's kink) as one at a bound is. On a face the
//! penalty is linear, $\nu s^\top x$ with the free patches' signs $s$, so the face's optimum
//! gains $\nu s$ in its linear term and [`repair`]'s steps stop where a patch would change
//! sign; clarabel's reduced problem takes it with one auxiliary $t_j\ge|x_j|$ per free patch.
//! The certificate is the same bound for $F = f + \nu\\|\cdot\\|\_1$: by convexity
//! $F(x')\ge f(x) + g^\top(x' - x) + \nu\\|x'\\|\_1 + y^\top Dx' - \delta\\|y\\|\_1$, and
//! minimising over the box and the ties,
//! $$F(x) - F^\* \le \sum_k\Big(C_ku_k + \nu m_k|u_k| - \min_{w\in\\{\ell, h, 0\\}}(C_kw +
//!   \nu m_k|w|)\Big) + \sum_{\text{pairs}}\big(\delta|y_k| - y_k(Dx)\_k\big),$$
//! ($m_k$ the patches of group $k$, $w = 0$ where the box holds it); the flows leave each
//! free patch the residual $-\nu s_i$ its stationarity asks, and the multipliers' linear
//! program takes the three pieces per group.
//!
//! **Weighted.** A weighted objective ([`crate::problem::weights`]) has no eigenbasis, but
//! its products $Px$ are two transforms on its quadrature's nodes, and
//! $\epsilon P_1\preceq P\preceq w_{\max}P_1$ for the unweighted $P_1$ over the same modes.
//! The route then runs on $P$ by products ([`Weighted`]) and keeps $P_1$ as `op`: the
//! $x$-step is conjugate gradients in patch space preconditioned by
//! $U^\top(\tilde\mu_1 + \sigma + \rho + \rho m)^{-1}U$ (as above, with $P_1$'s eigenvalues),
//! the ADMM starts from zero (as [`crate::solvers::face`]'s), the polish's $B^\top PB$ comes
//! from one product $Pb_c$ per free component (its patches' indicator, kept while the
//! component is unchanged), and the certificate is asked no lower than 8 times its
//! rounding, that of a transform-based gradient ([`crate::solvers::face`]). The rest,
//! neighbour limits, ties, stuck patches and an L2 budget's multiplier search
//! ($P + 2\nu I$ by products), is as above. On the step channel with the shipped weight,
//! $|a_i|\le30$ and $\delta = 5$: D = 64 in 7.6 s against the dense conic route's 55 s
//! (which first builds $P$ from 4096 products), the same objective to $6\cdot10^{-13}$;
//! D = 128 in 15 s (the dense routes do not take 16 384 unknowns), 450 ADMM iterations
//! and 1157 conjugate-gradient ones (11 s, nearly all in the products' transforms), a
//! polish of 71 components (3.5 s), gap $2\cdot10^{-13}$.

// the iterations index several arrays of one patch or pair at once
#![allow(clippy::needless_range_loop)]

use crate::stopwatch::Stopwatch;
use faer::Mat;
use serde::Serialize;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::problem::constraints::{Limits, Reduction};
use crate::problem::operator::SpectralQuadratic;
use crate::solvers::kernels::{
    dot, inf_norm, preconditioned_cg, QpStatus, ALPHA, EPS, MAX_ADMM, POLISH_MAX, ROUNDINGS, SIGMA,
};

/// Polish rounds per ADMM accuracy.
const MAX_ROUNDS: usize = 150;
/// Polish rounds without the best gap halving after which the dense polish leaves this
/// ADMM accuracy for the next, where there is one (its working sets cycle rather than
/// converge).
const STALL_ROUNDS: usize = 10;

/// How the splitting route ran (`report.json`, `constraints.splitting`).
#[derive(Clone, Debug, Serialize, PartialEq)]
#[non_exhaustive]
pub struct SplittingReport {
    /// ADMM iterations (all accuracies).
    pub admm_iterations: usize,
    /// Conjugate-gradient iterations inside them.
    pub cg_iterations: usize,
    /// The ADMM's last relative primal and dual residuals.
    pub primal_residual: f64,
    /// The ADMM's final dual residual.
    pub dual_residual: f64,
    /// The final penalty $\rho$ (scaled problem).
    pub rho: f64,
    /// Time in the ADMM (ms).
    pub admm_ms: f64,
    /// Polish rounds (all accuracies).
    pub polish_rounds: usize,
    /// ADMM accuracies whose dense polish was left to a tighter ADMM: its clarabel solve
    /// was estimated to cost more than the ADMM had so far (module docs, **Polish**).
    pub polish_deferred: usize,
    /// Free components of the last polish (the dense solve's size).
    pub polish_unknowns: usize,
    /// Time in the polish (ms).
    pub polish_ms: f64,
    /// Active pairs and held patches at the answer.
    pub active_pairs: usize,
    /// Patches the polish held at a bound or a neighbour limit.
    pub held_patches: usize,
    /// With an L2 budget: the multiplier $\nu$ of the answer (scaled unknowns; 0 when the
    /// budget is slack) and the splitting solves its search took.
    pub budget_multiplier: Option<f64>,
    /// The splitting solves of the multiplier search (1 without a budget).
    pub solves: usize,
    /// Products with the weighted Hessian (ADMM, residuals, columns, gradients; module
    /// docs, **Weighted**); 0 on the unweighted objective, whose products are transforms
    /// in its eigenbasis.
    pub weighted_products: usize,
}

/// A weighted objective (module docs, **Weighted**): $P$ by its products, with `op` of
/// [`solve`] the unweighted $P_1$ over the same modes (its eigenbasis the preconditioner's).
#[derive(Clone, Copy)]
pub(crate) struct Weighted<'w> {
    /// $x\mapsto Px$.
    pub product: &'w dyn Fn(&[f64]) -> Vec<f64>,
    /// $q$.
    pub q: &'w [f64],
    /// $2\nu$ added to $P$ (an L2 budget's multiplier), as `op` is shifted by $\nu$.
    pub shift: f64,
    /// $\sqrt{\log_2 N/n}$ of the gap's rounding floor ([`crate::solvers::face`]).
    pub transform_rounding: f64,
    /// The columns $Pb_c$ computed for the polish (unshifted), by the patches of the
    /// component $c$, kept across rounds and solves.
    pub columns: &'w std::cell::RefCell<std::collections::HashMap<Vec<usize>, Vec<f64>>>,
    /// Products taken.
    pub products: &'w std::cell::Cell<usize>,
}

/// The answer of [`solve`].
pub(crate) struct Split {
    pub x: Vec<f64>,
    /// $G\ge f(x) - f^\*$ (module docs).
    pub gap: f64,
    pub report: SplittingReport,
    /// The ADMM's last state, a start for a nearby problem.
    pub warm: Warm,
}

/// An ADMM state to start from (a budget's multiplier search: the last solve's, at a
/// nearby multiplier), with the scaling its multipliers are in.
#[derive(Clone)]
pub(crate) struct Warm {
    admm: Admm,
    scale: f64,
}

/// One difference row $x_i - x_j\in[-d, d]$ ($d = 0$: a tie).
#[derive(Clone, Copy, Debug)]
struct Pair {
    i: usize,
    j: usize,
    d: f64,
    tie: bool,
}

/// The problem in patch space.
struct Problem<'a> {
    /// The objective's operator, or with `weighted` the unweighted $P_1$ (module docs,
    /// **Weighted**).
    op: &'a SpectralQuadratic,
    weighted: Option<Weighted<'a>>,
    /// $\nu$ of the penalty $\nu\\|x\\|\_1$ (an L1 budget's multiplier; 0 for none: module
    /// docs, **L1**).
    l1: f64,
    lo: Vec<f64>,
    hi: Vec<f64>,
    pairs: Vec<Pair>,
    /// $1/\max\mu$.
    scale: f64,
    degree: f64,
    /// The widest box, the scale of the feasibility and activity tolerances.
    span: f64,
    /// The unconstrained optimum, a lower bound on every constrained one.
    floor: f64,
    /// Entries of $P$ for the polish, built once.
    table: std::cell::OnceCell<crate::problem::operator::GramTable>,
    /// Bounds alone within the dense routes' size, chosen for speed: a polish that would
    /// leave more than a quarter of the unknowns free hands the problem to the dense
    /// active-set route instead (an error its caller takes up), whose one predictor run
    /// costs about what one such polish round does, and the polish may take several.
    handover: bool,
}

impl Problem<'_> {
    fn n(&self) -> usize {
        self.lo.len()
    }

    fn q(&self) -> &[f64] {
        match &self.weighted {
            Some(w) => w.q,
            None => &self.op.q,
        }
    }

    /// $Px$.
    fn apply(&self, x: &[f64]) -> Vec<f64> {
        match &self.weighted {
            Some(w) => {
                w.products.set(w.products.get() + 1);
                let mut p = (w.product)(x);
                if w.shift != 0.0 {
                    for (pi, xi) in p.iter_mut().zip(x) {
                        *pi += w.shift * xi;
                    }
                }
                p
            }
            None => self.op.apply(x),
        }
    }

    /// $g = Px + q$.
    fn gradient(&self, x: &[f64]) -> Vec<f64> {
        match &self.weighted {
            Some(_) => {
                let mut g = self.apply(x);
                for (gi, qi) in g.iter_mut().zip(self.q()) {
                    *gi += qi;
                }
                g
            }
            None => self.op.gradient(x),
        }
    }

    /// $f(x)$, given its gradient `g`.
    fn value(&self, x: &[f64], g: &[f64]) -> f64 {
        match &self.weighted {
            Some(_) => 1.0 + 0.5 * (dot(x, g) + dot(x, self.q())),
            None => self.op.objective(x),
        }
    }

    fn objective(&self, x: &[f64]) -> f64 {
        match &self.weighted {
            Some(_) => self.value(x, &self.gradient(x)),
            None => self.op.objective(x),
        }
    }

    /// The certificate's rounding floor at `x` (gradient `g`): none on the unweighted
    /// objective, whose gradient is exact in its eigenbasis; on a weighted one
    /// $R = \sum_i r_i(u_i - \ell_i)$ over the patches inside their bounds, as
    /// [`crate::solvers::face`]'s.
    fn rounding(&self, x: &[f64], g: &[f64]) -> f64 {
        let Some(w) = &self.weighted else {
            return 0.0;
        };
        let q = w.q;
        let gn = g
            .iter()
            .zip(q)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        (0..self.n())
            .filter(|&i| x[i] > self.lo[i] && x[i] < self.hi[i])
            .map(|i| {
                crate::solvers::kernels::gradient_rounding(g[i], q[i], gn, w.transform_rounding)
                    * (self.hi[i] - self.lo[i])
            })
            .sum()
    }

    fn diff(&self, x: &[f64]) -> Vec<f64> {
        self.pairs.iter().map(|p| x[p.i] - x[p.j]).collect()
    }

    /// $out \mathrel{+}= D^\top w$.
    fn add_diff_t(&self, w: &[f64], out: &mut [f64]) {
        for (p, v) in self.pairs.iter().zip(w) {
            out[p.i] += v;
            out[p.j] -= v;
        }
    }
}

/// The ADMM state.
#[derive(Clone)]
struct Admm {
    x: Vec<f64>,
    zb: Vec<f64>,
    zp: Vec<f64>,
    yb: Vec<f64>,
    yp: Vec<f64>,
    rho: f64,
    iterations: usize,
    cg: usize,
    primal: f64,
    dual: f64,
}

/// Solves the problem of `limits` on `op` (module docs); `red` is its reduction. The
/// caller has checked that the box is finite, the field fixed and no budget set.
#[allow(clippy::too_many_arguments)]
pub(crate) fn solve(
    op: &SpectralQuadratic,
    weighted: Option<Weighted>,
    l1: f64,
    limits: &Limits,
    red: &Reduction,
    gap_rel: f64,
    deadline: Instant,
    handover: bool,
    warm: Option<&Warm>,
) -> Result<Split> {
    let n = op.len();
    let (lo, hi) = red.patch_bounds(limits.lo, limits.hi);
    let mut pairs = Vec::new();
    for g in &red.groups {
        for w in g.windows(2) {
            pairs.push(Pair {
                i: w[0],
                j: w[1],
                d: 0.0,
                tie: true,
            });
        }
    }
    if let Some(d) = limits.neighbour {
        for (i, j) in limits.pairs() {
            let same = red.unknown[i].is_some() && red.unknown[i] == red.unknown[j];
            let fixed = red.unknown[i].is_none() && red.unknown[j].is_none();
            if !same && !fixed {
                pairs.push(Pair {
                    i,
                    j,
                    d,
                    tie: false,
                });
            }
        }
    }
    let mu_max = op.eigenvalues().iter().fold(0.0, |m: f64, v| m.max(*v));
    if !(mu_max.is_finite() && mu_max > 0.0) {
        return Err(Error::LinearAlgebra(
            "the constrained design's objective has no curvature (no mode responds)".into(),
        ));
    }
    let mut deg = vec![0usize; n];
    for p in &pairs {
        deg[p.i] += 1;
        deg[p.j] += 1;
    }
    let span = lo
        .iter()
        .zip(&hi)
        .map(|(l, h)| h - l)
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let products0 = weighted.map_or(0, |w| w.products.get());
    let prob = Problem {
        op,
        weighted,
        l1,
        lo,
        hi,
        pairs,
        scale: 1.0 / mu_max,
        degree: deg.iter().copied().max().unwrap_or(0) as f64,
        span,
        table: std::cell::OnceCell::new(),
        // (a weighted objective is a relative squared error, not below zero)
        floor: if weighted.is_some() {
            0.0
        } else {
            op.objective(&op.minimiser()).max(0.0)
        },
        handover,
    };
    let mut admm = match warm {
        // the same patches and pairs; the multipliers rescaled to this problem's scaling
        Some(w) if w.admm.x.len() == n && w.admm.zp.len() == prob.pairs.len() => {
            let mut a = w.admm.clone();
            let r = prob.scale / w.scale;
            for y in a.yb.iter_mut().chain(a.yp.iter_mut()) {
                *y *= r;
            }
            a.iterations = 0;
            a.cg = 0;
            a
        }
        _ => start(&prob),
    };
    let mut report = SplittingReport {
        admm_iterations: 0,
        cg_iterations: 0,
        primal_residual: 0.0,
        dual_residual: 0.0,
        rho: 0.0,
        admm_ms: 0.0,
        polish_rounds: 0,
        polish_deferred: 0,
        polish_unknowns: 0,
        polish_ms: 0.0,
        active_pairs: 0,
        held_patches: 0,
        budget_multiplier: None,
        solves: 1,
        weighted_products: 0,
    };
    let mut last_gap = f64::INFINITY;
    for eps in EPS {
        let t = Stopwatch::start();
        iterate(&prob, &mut admm, eps, deadline)?;
        report.admm_ms += t.ms();
        report.admm_iterations = admm.iterations;
        report.cg_iterations = admm.cg;
        report.primal_residual = admm.primal;
        report.dual_residual = admm.dual;
        report.rho = admm.rho;
        let t = Stopwatch::start();
        let hold = predicted_hold(&prob, &admm);
        // a dense polish from a rough prediction may cost more than a tighter ADMM: past
        // what the ADMM has cost so far, it waits for the next accuracy (the last always
        // polishes), which bounds the time lost either way by that cost. Both are the
        // cost model's (two transforms per ADMM and CG iteration), not clocks, so that
        // the route taken does not depend on the machine's load
        let allowance = (eps > EPS[EPS.len() - 1]).then(|| {
            crate::resources::cost::transforms(n as f64, 2.0 * (admm.iterations + admm.cg) as f64)
        });
        let out = if schur_polishes(&prob, &hold) {
            schur_polish(&prob, &admm, hold, red, gap_rel, &mut report, deadline)
        } else {
            polish(
                &prob,
                &admm,
                hold,
                red,
                gap_rel,
                allowance,
                &mut report,
                deadline,
            )
        };
        report.polish_ms += t.ms();
        if let Some(w) = &prob.weighted {
            report.weighted_products = w.products.get() - products0;
        }
        match out? {
            Polished::Certified(x, gap) => {
                let warm = Warm {
                    admm,
                    scale: prob.scale,
                };
                return Ok(Split {
                    x,
                    gap,
                    report,
                    warm,
                });
            }
            Polished::Short(gap) => last_gap = last_gap.min(gap),
            Polished::Deferred => report.polish_deferred += 1,
        }
    }
    Err(Error::StoppedShort(format!(
        "the constrained design's splitting route could not certify its answer (optimality gap {last_gap:.2e} above {gap_rel:.0e} of the objective after {} ADMM iterations); nothing was written",
        admm.iterations
    )))
}

/// The error of a run past its time budget.
fn out_of_time(iterations: usize, reached: f64) -> Error {
    Error::StoppedShort(format!(
        "the constrained design's splitting route ran past its time budget after {iterations} ADMM iterations (residual or gap {reached:.1e}); nothing was written"
    ))
}

/// The starting point: the unconstrained minimiser projected, zero multipliers.
fn start(prob: &Problem) -> Admm {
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
    Admm {
        zb: x.clone(),
        yb: vec![0.0; x.len()],
        yp: vec![0.0; zp.len()],
        zp,
        x,
        rho: 0.1,
        iterations: 0,
        cg: 0,
        primal: f64::INFINITY,
        dual: f64::INFINITY,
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
fn preconditioner(prob: &Problem, rho: f64) -> Vec<f64> {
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

/// ADMM iterations until the relative residuals fall below `eps` (module docs).
fn iterate(prob: &Problem, s: &mut Admm, eps: f64, deadline: Instant) -> Result<()> {
    let n = prob.n();
    let qs: Vec<f64> = prob.q().iter().map(|v| prob.scale * v).collect();
    let qn = inf_norm(&qs);
    let weighted = prob.weighted.is_some();
    // the last x-step's answer, the next one's start: in the eigenbasis, or on a weighted
    // objective in patch space
    let mut vt = if weighted {
        s.x.clone()
    } else {
        prob.op.modes_of(&s.x)
    };
    let mut since_rho = 0;
    loop {
        // x-step
        let mut rhs: Vec<f64> = (0..n)
            .map(|i| SIGMA * s.x[i] - qs[i] + s.rho * s.zb[i] - s.yb[i])
            .collect();
        let w: Vec<f64> = s.zp.iter().zip(&s.yp).map(|(z, y)| s.rho * z - y).collect();
        prob.add_diff_t(&w, &mut rhs);
        let xt = if weighted {
            let tol = (0.1 * eps).clamp(1e-10, 1e-4);
            s.cg += weighted_pcg(prob, s.rho, &rhs, &mut vt, tol);
            vt.clone()
        } else {
            let bm = prob.op.modes_of(&rhs);
            if prob.pairs.is_empty() {
                // the system is diagonal in the eigenbasis
                for ((v, b), m) in vt.iter_mut().zip(&bm).zip(prob.op.eigenvalues()) {
                    *v = b / (prob.scale * m + SIGMA + s.rho);
                }
                s.cg += 1;
            } else {
                let tol = (0.1 * eps).clamp(1e-12, 1e-6);
                s.cg += pcg(prob, s.rho, &bm, &mut vt, tol);
            }
            prob.op.patches_of(&vt)
        };
        let dxt = prob.diff(&xt);
        // relaxed z- and y-steps
        // the prox of the L1 penalty within the box: the soft threshold, clipped
        let kink = prob.scale * prob.l1 / s.rho;
        for i in 0..n {
            let w = ALPHA * xt[i] + (1.0 - ALPHA) * s.zb[i];
            let v = w + s.yb[i] / s.rho;
            let v = v.signum() * (v.abs() - kink).max(0.0);
            let z = v.clamp(prob.lo[i], prob.hi[i]);
            s.yb[i] += s.rho * (w - z);
            s.zb[i] = z;
            s.x[i] = ALPHA * xt[i] + (1.0 - ALPHA) * s.x[i];
        }
        for (k, p) in prob.pairs.iter().enumerate() {
            let w = ALPHA * dxt[k] + (1.0 - ALPHA) * s.zp[k];
            let z = (w + s.yp[k] / s.rho).clamp(-p.d, p.d);
            s.yp[k] += s.rho * (w - z);
            s.zp[k] = z;
        }
        s.iterations += 1;
        since_rho += 1;
        if s.iterations % 10 != 0 {
            continue;
        }
        // residuals
        let dx = prob.diff(&s.x);
        let rp =
            s.x.iter()
                .zip(&s.zb)
                .map(|(a, b)| (a - b).abs())
                .chain(dx.iter().zip(&s.zp).map(|(a, b)| (a - b).abs()))
                .fold(0.0, f64::max);
        let px: Vec<f64> = prob.apply(&s.x).iter().map(|v| prob.scale * v).collect();
        let mut aty = s.yb.clone();
        prob.add_diff_t(&s.yp, &mut aty);
        let rd = (0..n)
            .map(|i| (px[i] + qs[i] + aty[i]).abs())
            .fold(0.0, f64::max);
        let pscale = inf_norm(&s.x)
            .max(inf_norm(&dx))
            .max(inf_norm(&s.zb))
            .max(inf_norm(&s.zp))
            .max(f64::MIN_POSITIVE);
        let dscale = inf_norm(&px)
            .max(inf_norm(&aty))
            .max(qn)
            .max(f64::MIN_POSITIVE);
        s.primal = rp / pscale;
        s.dual = rd / dscale;
        if !(s.primal.is_finite() && s.dual.is_finite()) {
            return Err(Error::LinearAlgebra(
                "the constrained design's ADMM produced non-finite residuals".into(),
            ));
        }
        if s.primal <= eps && s.dual <= eps {
            return Ok(());
        }
        if Instant::now() > deadline {
            return Err(out_of_time(s.iterations, s.primal.max(s.dual)));
        }
        if s.iterations >= MAX_ADMM {
            // the polish may still certify an answer from here
            return Ok(());
        }
        if since_rho >= 50 {
            let ratio = (s.primal / s.dual.max(1e-300)).sqrt();
            if !(0.2..=5.0).contains(&ratio) {
                s.rho = (s.rho * ratio).clamp(1e-6, 1e6);
                since_rho = 0;
            }
        }
    }
}

/// What a polish gave.
enum Polished {
    Certified(Vec<f64>, f64),
    /// Not certified: the smallest gap reached.
    Short(f64),
    /// Not tried: the dense solve would cost more than the allowance.
    Deferred,
}

/// Union-find with offsets: $x_i = x_{\text{root}} + o_i$, roots possibly fixed.
struct Components {
    parent: Vec<usize>,
    off: Vec<f64>,
    size: Vec<usize>,
    fixed: Vec<Option<f64>>,
}

impl Components {
    fn new(n: usize) -> Components {
        Components {
            parent: (0..n).collect(),
            off: vec![0.0; n],
            size: vec![1; n],
            fixed: vec![None; n],
        }
    }

    fn find(&mut self, i: usize) -> (usize, f64) {
        let mut path = Vec::new();
        let mut r = i;
        while self.parent[r] != r {
            path.push(r);
            r = self.parent[r];
        }
        // compress from the top down: offsets accumulate towards the root
        for &v in path.iter().rev() {
            let p = self.parent[v];
            if p != r {
                self.off[v] += self.off[p];
                self.parent[v] = r;
            }
        }
        (r, if i == r { 0.0 } else { self.off[i] })
    }

    /// Asks $x_i - x_j = d$; false (and nothing changed) when it contradicts the set.
    fn join(&mut self, i: usize, j: usize, d: f64, tol: f64) -> Option<bool> {
        let (ri, oi) = self.find(i);
        let (rj, oj) = self.find(j);
        if ri == rj {
            return if (oi - oj - d).abs() <= tol {
                Some(false)
            } else {
                None
            };
        }
        // x_rj = x_ri + (oi - oj - d)
        let rel = oi - oj - d;
        let (fi, fj) = (self.fixed[ri], self.fixed[rj]);
        if let (Some(a), Some(b)) = (fi, fj) {
            if (b - (a + rel)).abs() > tol {
                return None;
            }
        }
        let (root, child, off) = if self.size[ri] >= self.size[rj] {
            (ri, rj, rel)
        } else {
            (rj, ri, -rel)
        };
        self.parent[child] = root;
        self.off[child] = off;
        self.size[root] += self.size[child];
        if self.fixed[root].is_none() {
            self.fixed[root] = self.fixed[child].map(|v| v - off);
        }
        Some(true)
    }

    /// Asks $x_i = v$.
    fn fix(&mut self, i: usize, v: f64, tol: f64) -> bool {
        let (r, o) = self.find(i);
        if let Some(w) = self.fixed[r] {
            (w - (v - o)).abs() <= tol
        } else {
            self.fixed[r] = Some(v - o);
            true
        }
    }
}

/// Which bound holds a patch.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Hold {
    Free,
    Lower,
    Upper,
    /// At zero, the kink of the L1 penalty.
    Zero,
}

/// The bounds the ADMM finds active (slack below multiplier, as OSQP); fixed patches at
/// their one value.
fn predicted_hold(prob: &Problem, s: &Admm) -> Vec<Hold> {
    (0..prob.n())
        .map(|i| {
            if prob.is_fixed(i) || s.zb[i] - prob.lo[i] < -s.yb[i] {
                Hold::Lower
            } else if prob.hi[i] - s.zb[i] < s.yb[i] {
                Hold::Upper
            } else if prob.kinked(i) && s.zb[i].abs() < f64::MIN_POSITIVE {
                // (the z-step's soft threshold puts a patch at its kink exactly)
                Hold::Zero
            } else {
                Hold::Free
            }
        })
        .collect()
}

/// Polish rounds from the ADMM state (module docs). The working set starts at the ADMM's
/// active set: held patches fix their components, active pairs join patches into
/// components. Each round hands clarabel the problem in the free components alone, every
/// bound and pair that touches them an inequality; the certificate then either holds or
/// names the held patches and active pairs that leave the working set.
#[allow(clippy::too_many_arguments)]
fn polish(
    prob: &Problem,
    s: &Admm,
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
    let mut last_halving = 0;
    // the objective of the last round: where a round leaves it unchanged, releasing the
    // blamed pairs alone moved nothing (both ends pinned through their components), so
    // their components go free too
    let mut last_f = f64::INFINITY;
    for round in 0..MAX_ROUNDS {
        if Instant::now() > deadline {
            return Err(out_of_time(s.iterations, best));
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
        best = best.min(gap);
        // (a tighter ADMM follows where there is an allowance)
        if allowance.is_some() && round >= last_halving + STALL_ROUNDS && gap > target {
            return Ok(Polished::Short(best));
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
    Ok(Polished::Short(best))
}

/// Whether the Schur polish takes the problem: no pairs (bounds, stuck patches), a
/// positive-definite objective (an L2 budget's shifted operator), and more of the patches
/// free than held in the ADMM's prediction `hold` (the dense polish is the cheaper the
/// other way).
fn schur_polishes(prob: &Problem, hold: &[Hold]) -> bool {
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
fn schur_polish(
    prob: &Problem,
    s: &Admm,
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
    let mut lambda_prev: Vec<f64> = vec![0.0; n];
    for _ in 0..MAX_ROUNDS {
        if Instant::now() > deadline {
            return Err(out_of_time(s.iterations, best));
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
    Ok(Polished::Short(best))
}

/// The components of the working set (`hold`, `act`), dropping what contradicts it; the
/// pairs that joined components (a spanning forest).
fn working(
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
fn repair(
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
fn feasible(prob: &Problem, x: &[f64], feas: f64) -> bool {
    (0..prob.n()).all(|i| x[i] >= prob.lo[i] - feas && x[i] <= prob.hi[i] + feas)
        && prob
            .pairs
            .iter()
            .all(|p| (x[p.i] - x[p.j]).abs() <= p.d + feas)
}

/// $B^\top PB$, $B^\top(Px_0 + q)$ and the (patch, column) list of a [`ReducedQp`].
type Hessian = (Mat<f64>, Vec<f64>, Vec<(usize, usize)>);

/// [`Hessian`] of `r`; refused
/// past [`POLISH_MAX`] columns.
fn hessian(prob: &Problem, r: &ReducedQp) -> Result<Hessian> {
    let n = prob.n();
    let nc = r.columns;
    if nc > POLISH_MAX {
        return Err(Error::TooLarge(format!(
            "the constrained design's polish has {nc} free unknowns, more than the {POLISH_MAX} its dense solve takes: tighten the bounds or lower the resolution"
        )));
    }
    let free: Vec<(usize, usize)> = (0..n).filter_map(|i| r.col[i].map(|c| (i, c))).collect();
    let mut h = Mat::<f64>::zeros(nc, nc);
    if let Some(w) = &prob.weighted {
        weighted_columns(prob, w, &free, &mut h)?;
    } else {
        let table = prob.table.get_or_init(|| prob.op.table());
        for (a, &(i, ca)) in free.iter().enumerate() {
            for &(j, cb) in &free[..a] {
                let v = table.entry(i, j);
                h[(ca, cb)] += v;
                h[(cb, ca)] += v;
            }
            h[(ca, ca)] += table.entry(i, i);
        }
    }
    let g0 = prob.gradient(&r.x0);
    let mut lin = vec![0.0; nc];
    for &(i, c) in &free {
        lin[c] += g0[i];
    }
    Ok((h, lin, free))
}

/// $B^\top PB$ of a weighted objective into `h`: the column $Pb_c$ of each free component
/// $c$ (its patches' indicator $b_c$; `free` lists (patch, column)) by one product, kept
/// across rounds while the component is unchanged (the face steps of [`repair`] rebuild
/// this for nearly the same components); refused past [`POLISH_MAX`] free patches.
fn weighted_columns(
    prob: &Problem,
    w: &Weighted,
    free: &[(usize, usize)],
    h: &mut Mat<f64>,
) -> Result<()> {
    let n = prob.n();
    let nc = h.nrows();
    if free.len() > POLISH_MAX {
        return Err(Error::TooLarge(format!(
            "the weighted constrained design's polish has {} free patches, more than the {POLISH_MAX} it takes: tighten the limits or lower the resolution",
            free.len()
        )));
    }
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); nc];
    for &(i, c) in free {
        members[c].push(i);
    }
    let mut cache = w.columns.borrow_mut();
    if cache.len() + nc > 2 * POLISH_MAX {
        // (each column is a vector over all patches)
        cache.clear();
    }
    let mut b = vec![0.0; n];
    for m in &members {
        if !cache.contains_key(m) {
            for &i in m {
                b[i] = 1.0;
            }
            let col = (w.product)(&b);
            for &i in m {
                b[i] = 0.0;
            }
            w.products.set(w.products.get() + 1);
            cache.insert(m.clone(), col);
        }
    }
    for (cb, m) in members.iter().enumerate() {
        let col = &cache[m];
        for &(i, ca) in free {
            h[(ca, cb)] += col[i];
        }
        h[(cb, cb)] += w.shift * m.len() as f64;
    }
    // the columns' rounding makes the sum slightly unsymmetric
    for b in 0..nc {
        for a in 0..b {
            let v = 0.5 * (h[(a, b)] + h[(b, a)]);
            h[(a, b)] = v;
            h[(b, a)] = v;
        }
    }
    Ok(())
}

/// The equality problem of [`ReducedQp`] without its inequalities:
/// $B^\top PBu = -B^\top(Px_0 + q + \nu s)$, $s$ the signs of the free patches at `near`
/// (the L1 penalty, linear within them).
fn exact_solve(prob: &Problem, r: &ReducedQp, near: &[f64]) -> Result<Vec<f64>> {
    let nc = r.columns;
    if nc == 0 {
        return Ok(r.x0.clone());
    }
    let (h, mut lin, free) = hessian(prob, r)?;
    if prob.l1 > 0.0 {
        for &(i, c) in &free {
            lin[c] += prob.l1 * near[i].signum();
        }
    }
    let rhs: Vec<f64> = lin.iter().map(|v| -v).collect();
    let u = match crate::solvers::solve::cholesky_solve(h.clone(), &rhs) {
        Ok((u, cond)) if cond * f64::EPSILON < 1e-6 => u,
        _ => crate::solvers::solve::solve_eig_threshold(&h, &rhs)?.x,
    };
    let mut x = r.x0.clone();
    for &(i, c) in &free {
        x[i] += u[c];
    }
    Ok(x)
}

/// The problem in the free components: $x = x_0 + Bu$.
struct ReducedQp {
    /// Free components.
    columns: usize,
    x0: Vec<f64>,
    /// The column of each patch of a free component.
    col: Vec<Option<usize>>,
    /// Bounds on each column (the tightest over its patches).
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Pairs between two free components (a pair from one to a fixed patch is in the
    /// column's bounds).
    rows: Vec<usize>,
}

/// Builds [`ReducedQp`]; the patches the working set forces out of their limits when it
/// cannot.
fn reduced(
    prob: &Problem,
    comp: &mut Components,
    feas: f64,
) -> std::result::Result<ReducedQp, Vec<usize>> {
    let n = prob.n();
    let mut x0 = vec![0.0; n];
    let mut col: Vec<Option<usize>> = vec![None; n];
    let mut col_of_root: Vec<Option<usize>> = vec![None; n];
    let (mut lo, mut hi) = (Vec::new(), Vec::new());
    let mut bad = Vec::new();
    for i in 0..n {
        let (r, o) = comp.find(i);
        if let Some(v) = comp.fixed[r] {
            x0[i] = v + o;
            if x0[i] < prob.lo[i] - feas || x0[i] > prob.hi[i] + feas {
                bad.push(i);
            }
        } else {
            x0[i] = o;
            let c = *col_of_root[r].get_or_insert_with(|| {
                lo.push(f64::NEG_INFINITY);
                hi.push(f64::INFINITY);
                lo.len() - 1
            });
            col[i] = Some(c);
            lo[c] = lo[c].max(prob.lo[i] - o);
            hi[c] = hi[c].min(prob.hi[i] - o);
        }
    }
    // a pair from a free component to a fixed patch bounds the component's unknown: it
    // tightens the column's box instead of adding a row
    let mut fixed_ends: Vec<Vec<usize>> = vec![Vec::new(); lo.len()];
    let mut rows = Vec::new();
    for (k, p) in prob.pairs.iter().enumerate() {
        match (col[p.i], col[p.j]) {
            (Some(a), Some(b)) if a != b => rows.push(k),
            (Some(a), None) => {
                // u_a + x0_i - x0_j in [-d, d]
                let c = x0[p.j] - x0[p.i];
                lo[a] = lo[a].max(c - p.d);
                hi[a] = hi[a].min(c + p.d);
                fixed_ends[a].push(p.j);
            }
            (None, Some(b)) => {
                // x0_i - u_b - x0_j in [-d, d]
                let c = x0[p.i] - x0[p.j];
                lo[b] = lo[b].max(c - p.d);
                hi[b] = hi[b].min(c + p.d);
                fixed_ends[b].push(p.i);
            }
            _ => {
                if (x0[p.i] - x0[p.j]).abs() > p.d + feas {
                    bad.extend([p.i, p.j]);
                }
            }
        }
    }
    let mut empty = vec![false; lo.len()];
    for c in 0..lo.len() {
        if lo[c] > hi[c] + feas {
            empty[c] = true;
            bad.extend(&fixed_ends[c]);
        }
    }
    for i in 0..n {
        if col[i].is_some_and(|c| empty[c]) {
            bad.push(i);
        }
    }
    if !bad.is_empty() {
        return Err(bad);
    }
    for c in 0..lo.len() {
        if lo[c] > hi[c] {
            let m = 0.5 * (lo[c] + hi[c]);
            lo[c] = m;
            hi[c] = m;
        }
    }
    Ok(ReducedQp {
        columns: lo.len(),
        x0,
        col,
        lo,
        hi,
        rows,
    })
}

/// clarabel on [`ReducedQp`]: the patches' values and, per pair, the multiplier of its
/// difference rows (0 where it has none).
fn solve_reduced(prob: &Problem, r: &ReducedQp, near: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::SupportedConeT;
    let nc = r.columns;
    let mut y = vec![0.0; prob.pairs.len()];
    if nc == 0 {
        return Ok((r.x0.clone(), y));
    }
    let (h, lin, free) = hessian(prob, r)?;
    // the objective scaled to order one for clarabel
    let hs = (0..nc).map(|c| h[(c, c)].abs()).fold(0.0, f64::max);
    let sc = if hs > 0.0 { 1.0 / hs } else { 1.0 };
    let (lo0, hi0) = (r.lo[0], r.hi[0]);
    // one box for every patch (the bounds are copies of one pair of values)
    let uniform = |v: &[f64], first: f64| v.iter().all(|x| x.to_bits() == first.to_bits());
    if r.rows.is_empty() && uniform(&r.lo, lo0) && uniform(&r.hi, hi0) && prob.l1 <= 0.0 {
        // bounds alone: the active-set route of the dense design on the free patches
        let mut hsc = h;
        hsc *= faer::Scale(sc);
        let q: Vec<f64> = lin.iter().map(|v| sc * v).collect();
        // the predictor starts from the ADMM's point (each column's last patch)
        let mut start = vec![0.0; nc];
        for &(i, c) in &free {
            start[c] = near[i] - r.x0[i];
        }
        let qp = crate::solvers::qp::Qp {
            p: &hsc,
            q: &q,
            constant: sc * prob.objective(&r.x0),
            bounds: crate::solvers::qp::Bounds::Box { lo: lo0, hi: hi0 },
            gap_rel: 1e-12,
            floor: sc * prob.floor,
            start: Some(&start),
        };
        let sol = crate::solvers::qp::solve_bounded(&qp, true)?;
        QpStatus::from_clarabel(sol.status)?;
        let mut x = r.x0.clone();
        for &(i, c) in &free {
            x[i] += sol.x[c];
        }
        return Ok((x, y));
    }
    let (mut colptr, mut rowval, mut nzval) = (vec![0usize], Vec::new(), Vec::new());
    for b in 0..nc {
        for a in 0..=b {
            rowval.push(a);
            nzval.push(sc * h[(a, b)]);
        }
        colptr.push(rowval.len());
    }
    // with the L1 penalty, an auxiliary t_j >= |x_j| per free patch, nu t_j in the objective
    let nt = if prob.l1 > 0.0 { free.len() } else { 0 };
    for _ in 0..nt {
        colptr.push(rowval.len());
    }
    let nv = nc + nt;
    let pm = CscMatrix::new(nv, nv, colptr, rowval, nzval);
    let mut q: Vec<f64> = lin.iter().map(|v| sc * v).collect();
    q.extend(std::iter::repeat_n(sc * prob.l1, nt));
    let (mut ti, mut tj, mut tv, mut bv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0usize;
    for c in 0..nc {
        for (sgn, bound) in [(1.0, r.hi[c]), (-1.0, -r.lo[c])] {
            if bound.is_finite() {
                ti.push(row);
                tj.push(c);
                tv.push(sgn);
                bv.push(bound);
                row += 1;
            }
        }
    }
    let mut pair_rows = Vec::with_capacity(r.rows.len());
    for &k in &r.rows {
        let p = prob.pairs[k];
        let konst = r.x0[p.i] - r.x0[p.j];
        let first = row;
        for sgn in [1.0, -1.0] {
            // sgn (x_i - x_j) <= d
            if let Some(a) = r.col[p.i] {
                ti.push(row);
                tj.push(a);
                tv.push(sgn);
            }
            if let Some(b) = r.col[p.j] {
                ti.push(row);
                tj.push(b);
                tv.push(-sgn);
            }
            bv.push(p.d - sgn * konst);
            row += 1;
        }
        pair_rows.push((k, first));
    }
    if nt > 0 {
        // +-(x0_j + u_c) - t_j <= 0
        for (a, &(i, c)) in free.iter().enumerate() {
            for sgn in [1.0, -1.0] {
                ti.extend([row, row]);
                tj.extend([c, nc + a]);
                tv.extend([sgn, -1.0]);
                bv.push(-sgn * r.x0[i]);
                row += 1;
            }
        }
    }
    let am = CscMatrix::new_from_triplets(row, nv, ti, tj, tv);
    let f0 = prob.objective(&r.x0).abs().max(1e-300);
    let sol = crate::solvers::qp::clarabel_solve(
        &pm,
        &q,
        &am,
        &bv,
        &[SupportedConeT::NonnegativeConeT(row)],
        crate::solvers::qp::Attempt {
            gap_abs: (1e-12 * sc * f0).max(1e-15),
            feas: Some(1e-10),
            refine: true,
            max_iter: 400,
        },
    )?;
    QpStatus::from_clarabel(sol.status)?;
    let mut x = r.x0.clone();
    for &(i, c) in &free {
        x[i] += sol.x[c].clamp(r.lo[c], r.hi[c]);
    }
    for (k, first) in pair_rows {
        y[k] = (sol.z[first] - sol.z[first + 1]) / sc;
    }
    Ok((x, y))
}

/// One share of the certificate.
enum Item {
    Patch(usize),
    Group(Vec<usize>),
    Pair(usize),
}

/// The gap $G$ of the module docs at `x`, with multipliers from flows along `edges`, and
/// each item's share.
fn certificate(
    prob: &Problem,
    x: &[f64],
    edges: &[usize],
    red: &Reduction,
    y0: &[f64],
) -> (f64, Vec<(f64, Item)>, Vec<f64>) {
    let n = prob.n();
    let g = prob.gradient(x);
    // the ADMM's multipliers on the active pairs, corrected by flows: in reverse
    // breadth-first order from a root per component (a held patch where there is one),
    // each free patch passes what is left of its stationarity residual to its parent;
    // held patches keep theirs (their bound's multiplier)
    let mut adj: Vec<Vec<usize>> = vec![Vec::new(); n];
    for &k in edges {
        let p = prob.pairs[k];
        adj[p.i].push(k);
        adj[p.j].push(k);
    }
    let mut y = y0.to_vec();
    let mut r = g.clone();
    prob.add_diff_t(&y, &mut r);
    let mut seen = vec![false; n];
    // (a patch at the L1 penalty's kink keeps its residual, as one at a bound does; a free
    // one passes on what is left beyond its penalty's slope)
    let held: Vec<bool> = (0..n)
        .map(|i| prob.at_bound(i, x) || (prob.kinked(i) && x[i].abs() < f64::MIN_POSITIVE))
        .collect();
    let mut roots: Vec<usize> = (0..n).filter(|&i| held[i]).collect();
    roots.extend(0..n);
    for root in roots {
        if seen[root] {
            continue;
        }
        seen[root] = true;
        let mut order = vec![(root, usize::MAX)];
        let mut head = 0;
        while head < order.len() {
            let (v, _) = order[head];
            head += 1;
            for &k in &adj[v] {
                let p = prob.pairs[k];
                let w = if p.i == v { p.j } else { p.i };
                if !seen[w] {
                    seen[w] = true;
                    order.push((w, k));
                }
            }
        }
        for &(v, k) in order.iter().skip(1).rev() {
            if held[v] {
                continue;
            }
            let p = prob.pairs[k];
            let parent = if p.i == v { p.j } else { p.i };
            let pass = r[v] + prob.l1 * x[v].signum();
            y[k] += if p.i == v { -pass } else { pass };
            r[parent] += pass;
            r[v] -= pass;
        }
    }
    let (gap, items) = shares(prob, x, &g, red, &y);
    (gap, items, g)
}

/// $G$ and each item's share for the multipliers `y` at `x` ($g = Px + q$).
fn shares(
    prob: &Problem,
    x: &[f64],
    g: &[f64],
    red: &Reduction,
    y: &[f64],
) -> (f64, Vec<(f64, Item)>) {
    let mut c = g.to_vec();
    for (k, p) in prob.pairs.iter().enumerate() {
        if !p.tie {
            c[p.i] += y[k];
            c[p.j] -= y[k];
        }
    }
    let mut items = Vec::new();
    let mut gap = 0.0;
    for grp in &red.groups {
        let ck: f64 = grp.iter().map(|&i| c[i]).sum();
        let u = x[grp[0]];
        let (l, h) = (prob.lo[grp[0]], prob.hi[grp[0]]);
        // with the L1 penalty, the group's part c u + nu m |u| against its least over the
        // box: at an end, or at the kink
        let nm = prob.l1 * grp.len() as f64;
        let part = |w: f64| ck * w + nm * w.abs();
        let mut least = part(l).min(part(h));
        if prob.kinked(grp[0]) {
            least = least.min(0.0);
        }
        let share = (part(u) - least).max(0.0);
        gap += share;
        if grp.len() == 1 {
            items.push((share, Item::Patch(grp[0])));
        } else {
            items.push((share, Item::Group(grp.clone())));
        }
    }
    for (k, p) in prob.pairs.iter().enumerate() {
        if !p.tie {
            let share = (p.d * y[k].abs() - y[k] * (x[p.i] - x[p.j])).max(0.0);
            gap += share;
            items.push((share, Item::Pair(k)));
        }
    }
    (gap, items)
}

/// The multipliers that make $G$ smallest at `x`, over the pairs at their limit: $G$ is
/// convex and piecewise linear in $y$, so this is a linear program,
/// $$\min_{y^\pm,t\ge0}\ \sum_k t_k + \sum_{\text{pairs}}\big((\delta - (Dx)\_k)y^+\_k +
///   (\delta + (Dx)\_k)y^-\_k\big),\quad t_k\ge(u_k - \ell)C_k,\ t_k\ge-(h - u_k)C_k,$$
/// over the groups $k$ the pairs touch ($C_k$ affine in $y = y^+ - y^-$). `None` when
/// clarabel does not solve it (the flows' multipliers stand).
fn best_multipliers(
    prob: &Problem,
    x: &[f64],
    g: &[f64],
    red: &Reduction,
    tol: f64,
) -> Option<Vec<f64>> {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{SolverStatus, SupportedConeT};
    let near = 1e-7 * prob.span;
    let vars: Vec<usize> = prob
        .pairs
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.tie && p.d - (x[p.i] - x[p.j]).abs() <= near)
        .map(|(k, _)| k)
        .collect();
    if vars.is_empty() {
        return None;
    }
    // the groups the pairs touch, numbered
    let mut slot: Vec<Option<usize>> = vec![None; red.groups.len()];
    let mut touched: Vec<usize> = Vec::new();
    let mut ends: Vec<[Option<usize>; 2]> = Vec::with_capacity(vars.len());
    for &k in &vars {
        let p = prob.pairs[k];
        let mut e = [None, None];
        for (m, i) in [p.i, p.j].into_iter().enumerate() {
            if let Some(grp) = red.unknown[i] {
                e[m] = Some(*slot[grp].get_or_insert_with(|| {
                    touched.push(grp);
                    touched.len() - 1
                }));
            }
        }
        ends.push(e);
    }
    let (nv, nt) = (vars.len(), touched.len());
    // columns: y+ (nv), y- (nv), t (nt)
    let ncol = 2 * nv + nt;
    let mut cost = vec![0.0; ncol];
    for (m, &k) in vars.iter().enumerate() {
        let p = prob.pairs[k];
        let dx = x[p.i] - x[p.j];
        cost[m] = (p.d - dx).max(0.0);
        cost[nv + m] = (p.d + dx).max(0.0);
    }
    for c in &mut cost[2 * nv..] {
        *c = 1.0;
    }
    // C_k = G_k + sum over its pairs of +-(y+ - y-)
    let gk: Vec<f64> = touched
        .iter()
        .map(|&grp| red.groups[grp].iter().map(|&i| g[i]).sum())
        .collect();
    // in units of the largest residual, for clarabel's tolerances
    let unit = gk.iter().fold(0.0, |m: f64, v| m.max(v.abs()));
    if unit == 0.0 {
        return None;
    }
    let gk: Vec<f64> = gk.iter().map(|v| v / unit).collect();
    let mut coef: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nt];
    for (m, e) in ends.iter().enumerate() {
        for (side, sgn) in [(0usize, 1.0), (1, -1.0)] {
            if let Some(t) = e[side] {
                coef[t].push((m, sgn));
            }
        }
    }
    let (mut ti, mut tj, mut tv, mut bv) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut row = 0usize;
    for (t, &grp) in touched.iter().enumerate() {
        let i0 = red.groups[grp][0];
        let u = x[i0];
        // t >= (u - e) C + nu m (|u| - |e|) for each end e of the box, and the L1 kink
        // e = 0 where it is inside (module docs, **L1**)
        let nm = prob.l1 * red.groups[grp].len() as f64 / unit;
        let mut ends = vec![
            ((u - prob.lo[i0]).max(0.0), prob.lo[i0]),
            (-(prob.hi[i0] - u).max(0.0), prob.hi[i0]),
        ];
        if prob.kinked(i0) {
            ends.push((u, 0.0));
        }
        for (a, e) in ends {
            for &(m, c) in &coef[t] {
                ti.extend([row, row]);
                tj.extend([m, nv + m]);
                tv.extend([a * c, -a * c]);
            }
            ti.push(row);
            tj.push(2 * nv + t);
            tv.push(-1.0);
            bv.push(-a * gk[t] - nm * (u.abs() - e.abs()));
            row += 1;
        }
    }
    for col in 0..ncol {
        ti.push(row);
        tj.push(col);
        tv.push(-1.0);
        bv.push(0.0);
        row += 1;
    }
    let am = CscMatrix::new_from_triplets(row, ncol, ti, tj, tv);
    let pm = CscMatrix::zeros((ncol, ncol));
    let sol = crate::solvers::qp::clarabel_solve(
        &pm,
        &cost,
        &am,
        &bv,
        &[SupportedConeT::NonnegativeConeT(row)],
        crate::solvers::qp::Attempt {
            gap_abs: (0.01 * tol / unit).max(1e-14),
            feas: Some(1e-12),
            refine: true,
            max_iter: 200,
        },
    )
    .ok()?;
    if !matches!(
        sol.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return None;
    }
    let mut y = vec![0.0; prob.pairs.len()];
    for (m, &k) in vars.iter().enumerate() {
        y[k] = unit * (sol.x[m] - sol.x[nv + m]);
    }
    Some(y)
}

impl Problem<'_> {
    /// A patch whose box has zero width (stuck, dead, or tied to one): its bounds were set
    /// to one value, so they compare exactly.
    #[expect(
        clippy::float_cmp,
        reason = "lo and hi are set from one value for a fixed patch"
    )]
    fn is_fixed(&self, i: usize) -> bool {
        self.lo[i] == self.hi[i]
    }

    /// Whether patch `i` has the L1 penalty's kink inside its box.
    fn kinked(&self, i: usize) -> bool {
        self.l1 > 0.0 && self.lo[i] < 0.0 && self.hi[i] > 0.0
    }

    /// $\nu\\|x\\|_1$.
    fn penalty(&self, x: &[f64]) -> f64 {
        if self.l1 > 0.0 {
            self.l1 * x.iter().map(|v| v.abs()).sum::<f64>()
        } else {
            0.0
        }
    }

    fn at_bound(&self, i: usize, x: &[f64]) -> bool {
        let tol = 1e-12 * (self.hi[i] - self.lo[i]).abs().max(x[i].abs());
        (x[i] - self.lo[i]).abs() <= tol || (x[i] - self.hi[i]).abs() <= tol
    }
}
