//! The budget search: an L1 or L2 budget taken by its multiplier $\nu$, a bracketed
//! search on $\nu$ whose every step is a splitting solve, its gap bounded by weak duality.

use super::policy::BUDGET_SOLVES_MAX;

use crate::error::{Error, Result};
use crate::problem::constraints::{Limits, Reduction};
use crate::problem::operator::SpectralQuadratic;
use crate::solvers::kernels::QpStatus;

/// A budget the splitting route takes by its multiplier: $\sum x_i^2\le P$ or
/// $\sum|x_i|\le P$.
#[derive(Clone, Copy, Debug)]
pub(super) enum Budget {
    L1(f64),
    L2(f64),
}

impl Budget {
    /// The budget of `limits` (the splitting route takes one at a time).
    pub(super) fn of(limits: &Limits) -> Option<Budget> {
        match (limits.l1, limits.l2) {
            (_, Some(p)) => Some(Budget::L2(p)),
            (Some(p), None) => Some(Budget::L1(p)),
            (None, None) => None,
        }
    }

    pub(super) fn name(self) -> &'static str {
        match self {
            Budget::L1(_) => "L1",
            Budget::L2(_) => "L2",
        }
    }

    /// What it counts of `x`: $\\|x\\|^2$ or $\\|x\\|_1$.
    pub(super) fn norm(self, x: &[f64]) -> f64 {
        match self {
            Budget::L1(_) => x.iter().map(|v| v.abs()).sum(),
            Budget::L2(_) => x.iter().map(|v| v * v).sum(),
        }
    }
}

/// A budget by its multiplier: for $\nu\ge0$ the splitting route solves
/// $\min_{x\in S}E(x) + \nu N(x)$ ($S$ the box, neighbour limits, stuck and tied patches)
/// to a certified gap $G_\nu$, with $N(x) = \\|x\\|^2$ (an L2 budget: the operator shifted
/// by $2\nu$, still diagonal in the eigenbasis) or $N(x) = \\|x\\|\_1$ (an L1 budget: the
/// route's penalty, [`crate::solvers::splitting`], **L1**). Weak duality,
/// $f^\*\ge\min_{S}E + \nu(N(x) - P)$, bounds the answer's gap by
/// $G_\nu + \nu(P - N(x_\nu))$ once $N(x_\nu)\le P$; $N(x_\nu)$ falls as $\nu$ grows, so
/// a bracketed search (regula falsi, Illinois) on $\nu$ drives that below the tolerance.
/// The box is kept within what the budget implies ($|x_i|\le\sqrt P$ or $|x_i|\le P$), so
/// a budget alone takes the route too.
pub(super) fn budget_search(
    spec: &SpectralQuadratic,
    weighted: Option<crate::solvers::splitting::Weighted>,
    limits: &Limits,
    red: &Reduction,
    budget: Budget,
    gap_rel: f64,
    deadline: std::time::Instant,
) -> Result<crate::solvers::splitting::Split> {
    let (p, r) = match budget {
        Budget::L1(p) => (p, p),
        Budget::L2(p) => (p, p.sqrt()),
    };
    let inner = Limits {
        l1: None,
        l2: None,
        lo: limits.lo.max(-r),
        hi: limits.hi.min(r),
        ..limits.clone()
    };
    let solves = std::cell::Cell::new(0usize);
    // each solve starts from the last one's ADMM state, at a nearby multiplier
    let warm: std::cell::RefCell<Option<crate::solvers::splitting::Warm>> =
        std::cell::RefCell::new(None);
    // E(x), the objective without the multiplier's term
    let energy = |x: &[f64]| -> f64 {
        match weighted {
            Some(w) => {
                let px = (w.product)(x);
                w.products.set(w.products.get() + 1);
                1.0 + x
                    .iter()
                    .zip(px.iter().zip(w.q))
                    .map(|(xi, (pi, qi))| xi * (0.5 * pi + qi))
                    .sum::<f64>()
            }
            None => spec.objective(x),
        }
    };
    // the inner tolerance is relative to E + nu |x|^2; half the outer one relative to E
    // (the ratio of the two from the latest solve)
    let ratio = std::cell::Cell::new(1.0_f64);
    let at = |nu: f64| -> Result<(crate::solvers::splitting::Split, f64)> {
        solves.set(solves.get() + 1);
        let (op, w, l1) = match budget {
            Budget::L2(_) if nu > 0.0 => (
                spec.shifted(nu),
                weighted.map(|w| crate::solvers::splitting::Weighted {
                    shift: 2.0 * nu,
                    ..w
                }),
                0.0,
            ),
            Budget::L2(_) => (spec.clone(), weighted, 0.0),
            Budget::L1(_) => (spec.clone(), weighted, nu),
        };
        let inner_gap = if nu > 0.0 {
            0.5 * gap_rel * ratio.get()
        } else {
            gap_rel
        };
        let last = warm.take();
        let s = crate::solvers::splitting::solve(
            &op,
            w,
            l1,
            &inner,
            red,
            inner_gap,
            deadline,
            false,
            last.as_ref(),
        )?;
        if s.status != QpStatus::Solved {
            // an inner solve the search cannot build on: as one that stopped short
            return Err(Error::StoppedShort(format!(
                "a splitting solve of the {} budget's multiplier search stopped at its limit (gap {:.2e}); nothing was written",
                budget.name(),
                s.gap
            )));
        }
        warm.replace(Some(s.warm.clone()));
        let norm = budget.norm(&s.x);
        let e = energy(&s.x);
        let f = e + nu * norm;
        if e > 0.0 && f > 0.0 {
            ratio.set((e / f).min(1.0));
        }
        Ok((s, norm))
    };
    let done = |mut s: crate::solvers::splitting::Split, nu: f64, slack: f64| {
        s.gap += slack;
        if let Some(w) = weighted {
            s.report.weighted_products = w.products.get();
        }
        s.report.budget_multiplier = Some(nu);
        s.report.solves = solves.get();
        s
    };
    // without the multiplier the problem may be the harder one (a loose box with no
    // penalty to steady it): where that solve stops short, the search goes on as if the
    // budget binds, its excess at zero unknown (bisection until the secant has two ends)
    let f_lo0 = match at(0.0) {
        Ok((s0, n0)) if n0 <= p => return Ok(done(s0, 0.0, 0.0)),
        Ok((_, n0)) => n0 - p,
        Err(Error::StoppedShort(_)) => f64::INFINITY,
        Err(e) => return Err(e),
    };
    // a bracket: the norm's excess f > 0 at lo, f <= 0 at hi
    // the multiplier's scale: the curvature for an L2 budget; for an L1 budget the
    // gradient at zero, past which zero is optimal wherever the box holds it
    let scale = match budget {
        Budget::L2(_) => spec.eigenvalues().iter().fold(0.0_f64, |m, v| m.max(*v)),
        Budget::L1(_) => weighted
            .map_or(&spec.q[..], |w| w.q)
            .iter()
            .fold(0.0_f64, |m, v| m.max(v.abs())),
    };
    let (mut lo, mut f_lo) = (0.0, f_lo0);
    let mut nu = 1e-3 * scale.max(f64::MIN_POSITIVE);
    // (f_hi, the secant's value at hi, may be halved; excess_hi is the true one)
    let (mut hi, mut f_hi, mut s_hi) = loop {
        let (s, n) = at(nu)?;
        if n <= p {
            break (nu, n - p, s);
        }
        (lo, f_lo) = (nu, n - p);
        nu *= 10.0;
        if !(nu.is_finite() && nu <= 1e12 * scale.max(1.0)) || solves.get() >= BUDGET_SOLVES_MAX {
            return Err(Error::StoppedShort(format!(
                "the {} budget's multiplier search found no multiplier that meets the budget {p:.3e} (in the solver's units); nothing was written",
                budget.name()
            )));
        }
    };
    let objective = |s: &crate::solvers::splitting::Split| energy(&s.x).max(0.0);
    // which end the last step replaced (+1 hi, -1 lo): a second in a row halves the other's
    // excess (Illinois), so a stale end cannot stall the search
    let mut last = 0i8;
    let mut excess_hi = f_hi;
    loop {
        // the answer at hi is feasible; its gap is the inner one plus nu (P - |x|^2)
        let slack = hi * (-excess_hi);
        if s_hi.gap + slack <= gap_rel * objective(&s_hi) {
            return Ok(done(s_hi, hi, slack));
        }
        if solves.get() >= BUDGET_SOLVES_MAX || std::time::Instant::now() >= deadline {
            // the answer at hi meets the budget: the best so far, stopped at the limit
            let mut s = done(s_hi, hi, slack);
            s.status = QpStatus::StoppedAtLimit;
            return Ok(s);
        }
        let mut nu = lo + (hi - lo) * f_lo / (f_lo - f_hi);
        if !(nu > lo && nu < hi) {
            nu = 0.5 * (lo + hi);
        }
        let (s, n) = at(nu)?;
        if n <= p {
            (hi, f_hi, s_hi) = (nu, n - p, s);
            excess_hi = f_hi;
            if last == 1 {
                f_lo *= 0.5;
            }
            last = 1;
        } else {
            (lo, f_lo) = (nu, n - p);
            if last == -1 {
                f_hi *= 0.5;
            }
            last = -1;
        }
    }
}
