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
//! the $y$ that makes $G$ smallest, a linear program ([`best_multipliers`](certificate::best_multipliers)). While
//! $G > \varepsilon f(x)$, the components of the items with the largest shares leave the
//! working set and the polish repeats; after the rounds, a tighter ADMM predicts again;
//! after the last (or at the deadline, once a polish has a design), the best design found
//! comes back with its gap and the status
//! [`StoppedAtLimit`](crate::solvers::kernels::QpStatus::StoppedAtLimit), which the
//! dispatcher hands to the dense route where it may and the design reports as a warning;
//! without a design, the solve fails, naming the gap.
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

mod admm;
mod certificate;
mod components;
mod polish;
mod problem;
mod reduced;
mod repair;
mod report;
#[cfg(test)]
mod tests;

pub(crate) use self::admm::Warm;
pub(crate) use self::problem::Weighted;
pub(crate) use self::report::Split;
pub use self::report::SplittingReport;

use self::admm::{iterate, start};
use self::components::predicted_hold;
use self::polish::{polish, schur_polish, schur_polishes, Polished};
use self::problem::Problem;
use crate::stopwatch::Stopwatch;
use std::time::Instant;

use crate::error::{Error, Result};
use crate::problem::constraints::{Limits, Reduction};
use crate::problem::operator::SpectralQuadratic;
use crate::solvers::kernels::{QpStatus, EPS};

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
    let prob = Problem::new(op, weighted, l1, limits, red, handover)?;
    let products0 = weighted.map_or(0, |w| w.products.get());
    let mut admm = match warm {
        // the same patches and pairs; the multipliers rescaled to this problem's scaling
        Some(w) if w.admm.x.len() == n && w.admm.zp.len() == prob.pairs.len() => {
            let mut a = w.admm.clone();
            let r = prob.scale / w.scale;
            for y in a.yb.iter_mut().chain(a.yp.iter_mut()) {
                *y *= r;
            }
            a.iterations = 0;
            a.inner = 0;
            a.products = 0;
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
    let mut last_x: Option<Vec<f64>> = None;
    for eps in EPS {
        let t = Stopwatch::start();
        iterate(&prob, &mut admm, eps, deadline)?;
        report.admm_ms += t.ms();
        report.admm_iterations = admm.iterations;
        report.cg_iterations = admm.inner;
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
            crate::resources::cost::transforms(
                n as f64,
                2.0 * (admm.iterations + admm.inner) as f64,
            )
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
        let (x, gap, status) = match out? {
            Polished::Certified(x, gap) => (x, gap, QpStatus::Solved),
            Polished::OutOfTime(x, gap) => (x, gap, QpStatus::StoppedAtLimit),
            Polished::Short(gap, x) => {
                if gap < last_gap {
                    last_x = x.or(last_x);
                }
                last_gap = last_gap.min(gap);
                continue;
            }
            Polished::Deferred => {
                report.polish_deferred += 1;
                continue;
            }
        };
        return Ok(finished(x, gap, status, report, admm, &prob));
    }
    // every accuracy polished without a certificate: the best design found, stopped at
    // the route's limit
    match last_x {
        Some(x) => Ok(finished(x, last_gap, QpStatus::StoppedAtLimit, report, admm, &prob)),
        None => Err(Error::StoppedShort(format!(
            "the constrained design's splitting route could not certify its answer (optimality gap {last_gap:.2e} above {gap_rel:.0e} of the objective after {} ADMM iterations); nothing was written",
            admm.iterations
        ))),
    }
}

/// The route's answer `x` with its gap and status, and the ADMM state to start a nearby
/// problem from.
fn finished(
    x: Vec<f64>,
    gap: f64,
    status: QpStatus,
    report: SplittingReport,
    admm: crate::solvers::kernels::AdmmState,
    prob: &Problem,
) -> Split {
    let warm = Warm {
        admm,
        scale: prob.scale,
    };
    Split {
        x,
        gap,
        status,
        report,
        warm,
    }
}
