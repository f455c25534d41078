//! The one ADMM engine of the matrix-free routes (the OSQP iteration, Stellato et al.
//! 2020), parameterised by its $x$-step.
//!
//! **Problem** (scaled, $\tilde P = P/\max\mu$):
//! $\min_x \tfrac12x^\top\tilde Px + \tilde q^\top x + \tilde\nu\\|x\\|\_1$ over
//! $\ell\le x\le u$ and $|(Dx)\_k|\le\delta_k$, $D$ the pair-difference matrix (no pairs:
//! $D$ empty; no L1 budget: $\tilde\nu = 0$). With $A = [I; D]$ and $z = (z_b, z_p)$ in
//! the box,
//!
//! - the $x$-step solves
//!   $(\tilde P + \sigma I + \rho(I + D^\top D))\tilde x = \sigma x - \tilde q + A^\top(\rho z - y)$
//!   by whatever the route's [`XStep`] is: exact in the eigenbasis (the splitting route
//!   without pairs), or conjugate gradients preconditioned by the exact unweighted solve
//!   (pairs, or a weighted objective);
//! - the relaxed $z$- and $y$-steps, with $w = \alpha\tilde x + (1-\alpha)z$:
//!   $z_b = \Pi_{[\ell,u]}\big(\mathcal S_{\tilde\nu/\rho}(w_b + y_b/\rho)\big)$ (the soft
//!   threshold, the identity at $\tilde\nu = 0$, clipped: the prox of the penalty within the
//!   box), $z_p = \Pi_{[-\delta,\delta]}(w_p + y_p/\rho)$, $y \mathrel{+}= \rho(w - z)$, and
//!   $x \leftarrow \alpha\tilde x + (1-\alpha)x$;
//! - every ten iterations the relative residuals
//!   $r_p = \\|Ax - z\\|\_\infty/\max(\\|Ax\\|\_\infty, \\|z\\|\_\infty)$ and
//!   $r_d = \\|\tilde Px + \tilde q + A^\top y\\|\_\infty/\max(\\|\tilde Px\\|\_\infty,
//!   \\|A^\top y\\|\_\infty, \\|\tilde q\\|\_\infty)$; every fifty, $\rho$ follows
//!   $\sqrt{r_p/r_d}$ where that is outside $[0.2, 5]$.
//!
//! The engine ends with an [`AdmmStop`] and leaves its iterate in the [`AdmmState`]: the
//! route decides what a stop at a limit means (a polish may still certify the iterate).

use std::time::Instant;

use crate::error::{Error, Result};
use crate::vector::inf_norm;

/// ADMM tolerances tried in turn (relative, on the scaled problem): the polish tries after
/// each, and a tighter ADMM predicts a better active set.
pub(crate) const EPS: [f64; 4] = [1e-3, 1e-4, 1e-5, 1e-6];
/// ADMM iterations before a route gives up (all tolerances).
pub(crate) const MAX_ADMM: usize = 20_000;
/// The ADMM's proximal weight $\sigma$ on $x$.
pub(crate) const SIGMA: f64 = 1e-6;
/// The ADMM's over-relaxation $\alpha$.
pub(crate) const ALPHA: f64 = 1.6;

/// The scaled problem an ADMM runs on (module docs).
pub(crate) trait Splitting {
    /// The lower bounds $\ell$.
    fn lo(&self) -> &[f64];
    /// The upper bounds $u$.
    fn hi(&self) -> &[f64];
    /// The pairs' limits $\delta_k$ (empty without pairs).
    fn pair_limit(&self, k: usize) -> f64;
    /// $Dx$.
    fn diff(&self, x: &[f64]) -> Vec<f64>;
    /// `out` $\mathrel{+}= D^\top w$.
    fn add_diff_t(&self, w: &[f64], out: &mut [f64]);
    /// $\tilde Px$.
    fn hessian(&self, x: &[f64]) -> Vec<f64>;
    /// $\tilde q$.
    fn linear(&self) -> Vec<f64>;
    /// $\tilde\nu$, the scaled L1 penalty (0 without a budget).
    fn l1(&self) -> f64;
}

/// The $x$-step of a route (module docs).
pub(crate) trait XStep {
    /// Called as a run of [`iterate`] begins, with the state's $x$ (a step that warm-starts
    /// from $x$ takes it here; one that keeps its own last answer ignores it).
    fn begin(&mut self, x: &[f64]);
    /// Solves $(\tilde P + \sigma I + \rho(I + D^\top D))\tilde x = b$ to an accuracy suited to
    /// the run's tolerance `eps`: $\tilde x$, the inner iterations and the products with
    /// $\tilde P$ taken.
    fn solve(&mut self, rho: f64, b: &[f64], eps: f64) -> (Vec<f64>, usize, usize);
}

/// The ADMM's iterate and what it has cost.
#[derive(Clone)]
pub(crate) struct AdmmState {
    pub(crate) x: Vec<f64>,
    /// $z_b$, the box's copy of $x$.
    pub(crate) zb: Vec<f64>,
    /// $z_p$, the pairs' copy of $Dx$.
    pub(crate) zp: Vec<f64>,
    pub(crate) yb: Vec<f64>,
    pub(crate) yp: Vec<f64>,
    pub(crate) rho: f64,
    /// ADMM iterations (all runs since the start).
    pub(crate) iterations: usize,
    /// Inner iterations of the $x$-steps.
    pub(crate) inner: usize,
    /// Products with $\tilde P$ (the $x$-steps' and the residuals').
    pub(crate) products: usize,
    /// The last relative primal and dual residuals.
    pub(crate) primal: f64,
    pub(crate) dual: f64,
}

impl AdmmState {
    /// The start at `x` (already in the box) and `zp` (already within the limits), zero
    /// multipliers, $\rho = 0.1$.
    pub(crate) fn start(x: Vec<f64>, zp: Vec<f64>) -> AdmmState {
        AdmmState {
            zb: x.clone(),
            yb: vec![0.0; x.len()],
            yp: vec![0.0; zp.len()],
            zp,
            x,
            rho: 0.1,
            iterations: 0,
            inner: 0,
            products: 0,
            primal: f64::INFINITY,
            dual: f64::INFINITY,
        }
    }

    /// The larger of the last residuals.
    pub(crate) fn residual(&self) -> f64 {
        self.primal.max(self.dual)
    }
}

/// How a run of [`iterate`] ended; the iterate is in the state either way.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum AdmmStop {
    /// Both residuals at or below the tolerance.
    Converged,
    /// [`MAX_ADMM`] iterations in all.
    IterationLimit,
    /// More products than the caller's budget.
    ProductBudget,
    /// Past the deadline.
    Deadline,
}

/// ADMM iterations on `prob` with the $x$-step `step` from `s`, until the relative residuals
/// fall to `eps` or a limit stops it (module docs). Non-finite residuals are an error.
pub(crate) fn iterate(
    prob: &impl Splitting,
    step: &mut impl XStep,
    s: &mut AdmmState,
    eps: f64,
    deadline: Instant,
    products: Option<usize>,
) -> Result<AdmmStop> {
    let n = s.x.len();
    let (lo, hi) = (prob.lo(), prob.hi());
    let qs = prob.linear();
    let qn = inf_norm(&qs);
    let l1 = prob.l1();
    step.begin(&s.x);
    let mut since_rho = 0;
    loop {
        let mut rhs: Vec<f64> = (0..n)
            .map(|i| SIGMA * s.x[i] - qs[i] + s.rho * s.zb[i] - s.yb[i])
            .collect();
        let w: Vec<f64> = s.zp.iter().zip(&s.yp).map(|(z, y)| s.rho * z - y).collect();
        prob.add_diff_t(&w, &mut rhs);
        let (xt, inner, taken) = step.solve(s.rho, &rhs, eps);
        s.inner += inner;
        s.products += taken;
        let dxt = prob.diff(&xt);
        let kink = l1 / s.rho;
        for i in 0..n {
            let w = ALPHA * xt[i] + (1.0 - ALPHA) * s.zb[i];
            let v = w + s.yb[i] / s.rho;
            let v = v.signum() * (v.abs() - kink).max(0.0);
            let z = v.clamp(lo[i], hi[i]);
            s.yb[i] += s.rho * (w - z);
            s.zb[i] = z;
            s.x[i] = ALPHA * xt[i] + (1.0 - ALPHA) * s.x[i];
        }
        for (k, (zp, yp)) in s.zp.iter_mut().zip(s.yp.iter_mut()).enumerate() {
            let d = prob.pair_limit(k);
            let w = ALPHA * dxt[k] + (1.0 - ALPHA) * *zp;
            let z = (w + *yp / s.rho).clamp(-d, d);
            *yp += s.rho * (w - z);
            *zp = z;
        }
        s.iterations += 1;
        since_rho += 1;
        if s.iterations % 10 != 0 {
            continue;
        }
        residuals(prob, s, &qs, qn);
        if !(s.primal.is_finite() && s.dual.is_finite()) {
            return Err(Error::LinearAlgebra(
                "the constrained design's ADMM produced non-finite residuals".into(),
            ));
        }
        if s.primal <= eps && s.dual <= eps {
            return Ok(AdmmStop::Converged);
        }
        if s.iterations >= MAX_ADMM {
            return Ok(AdmmStop::IterationLimit);
        }
        if products.is_some_and(|p| s.products > p) {
            return Ok(AdmmStop::ProductBudget);
        }
        if Instant::now() > deadline {
            return Ok(AdmmStop::Deadline);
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

/// The relative residuals of `s` into it (module docs); one product.
fn residuals(prob: &impl Splitting, s: &mut AdmmState, qs: &[f64], qn: f64) {
    let dx = prob.diff(&s.x);
    let rp =
        s.x.iter()
            .zip(&s.zb)
            .map(|(a, b)| (a - b).abs())
            .chain(dx.iter().zip(&s.zp).map(|(a, b)| (a - b).abs()))
            .fold(0.0, f64::max);
    let px = prob.hessian(&s.x);
    s.products += 1;
    let mut aty = s.yb.clone();
    prob.add_diff_t(&s.yp, &mut aty);
    let rd = px
        .iter()
        .zip(qs)
        .zip(&aty)
        .map(|((p, q), y)| (p + q + y).abs())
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
}

#[cfg(test)]
mod tests {
    use super::*;

    /// $\tilde P = \operatorname{diag}(p)$, one pair $x_0 - x_1$, a box: small enough to
    /// check by hand.
    struct Diagonal {
        p: Vec<f64>,
        q: Vec<f64>,
        lo: Vec<f64>,
        hi: Vec<f64>,
        delta: Option<f64>,
        l1: f64,
    }

    impl Splitting for Diagonal {
        fn lo(&self) -> &[f64] {
            &self.lo
        }
        fn hi(&self) -> &[f64] {
            &self.hi
        }
        fn pair_limit(&self, _: usize) -> f64 {
            self.delta.unwrap_or(f64::INFINITY)
        }
        fn diff(&self, x: &[f64]) -> Vec<f64> {
            self.delta.map(|_| vec![x[0] - x[1]]).unwrap_or_default()
        }
        fn add_diff_t(&self, w: &[f64], out: &mut [f64]) {
            if let Some(w0) = w.first() {
                out[0] += w0;
                out[1] -= w0;
            }
        }
        fn hessian(&self, x: &[f64]) -> Vec<f64> {
            x.iter().zip(&self.p).map(|(a, b)| a * b).collect()
        }
        fn linear(&self) -> Vec<f64> {
            self.q.clone()
        }
        fn l1(&self) -> f64 {
            self.l1
        }
    }

    /// The exact $x$-step of [`Diagonal`] (a 2×2 solve with the pair's $\rho D^\top D$).
    struct Exact<'a>(&'a Diagonal);

    impl XStep for Exact<'_> {
        fn begin(&mut self, _: &[f64]) {}
        fn solve(&mut self, rho: f64, b: &[f64], _: f64) -> (Vec<f64>, usize, usize) {
            let d: Vec<f64> = self.0.p.iter().map(|p| p + SIGMA + rho).collect();
            let x = if self.0.delta.is_some() {
                // [[d0 + rho, -rho], [-rho, d1 + rho]] x = b
                let (a, c, e) = (d[0] + rho, -rho, d[1] + rho);
                let det = a * e - c * c;
                vec![(e * b[0] - c * b[1]) / det, (a * b[1] - c * b[0]) / det]
            } else {
                b.iter().zip(&d).map(|(b, d)| b / d).collect()
            };
            (x, 1, 0)
        }
    }

    fn run(prob: &Diagonal, eps: f64) -> (AdmmState, AdmmStop) {
        let x: Vec<f64> = prob.lo.iter().map(|l| l.max(0.0)).collect();
        let zp = prob.diff(&x);
        let mut s = AdmmState::start(x, zp);
        let far = Instant::now() + std::time::Duration::from_secs(60);
        let stop = iterate(prob, &mut Exact(prob), &mut s, eps, far, None);
        (s, stop.ok().unwrap_or(AdmmStop::Deadline))
    }

    #[test]
    fn the_engine_finds_the_clipped_minimiser_of_a_separable_problem() {
        // min x0^2 - 4 x0 + x1^2 + 2 x1 over [0, 1]^2: x = (1, 0)
        let prob = Diagonal {
            p: vec![2.0, 2.0],
            q: vec![-4.0, 2.0],
            lo: vec![0.0, 0.0],
            hi: vec![1.0, 1.0],
            delta: None,
            l1: 0.0,
        };
        let (s, stop) = run(&prob, 1e-9);
        assert_eq!(stop, AdmmStop::Converged);
        assert!(
            (s.zb[0] - 1.0).abs() < 1e-8 && s.zb[1].abs() < 1e-8,
            "{:?}",
            s.zb
        );
        // the multipliers are the gradient's at the bounds: y = -(Px + q)
        assert!((s.yb[0] - 2.0).abs() < 1e-6 && (s.yb[1] + 2.0).abs() < 1e-6);
        assert!(s.residual() <= 1e-9);
    }

    #[test]
    fn the_engine_honours_a_pair_limit_and_the_l1_threshold() {
        // min (x0 - 3)^2 + (x1 + 3)^2 with |x0 - x1| <= 2 in a wide box: x = (1, -1)
        let prob = Diagonal {
            p: vec![2.0, 2.0],
            q: vec![-6.0, 6.0],
            lo: vec![-10.0, -10.0],
            hi: vec![10.0, 10.0],
            delta: Some(2.0),
            l1: 0.0,
        };
        let (s, stop) = run(&prob, 1e-10);
        assert_eq!(stop, AdmmStop::Converged);
        assert!(
            (s.x[0] - 1.0).abs() < 1e-7 && (s.x[1] + 1.0).abs() < 1e-7,
            "{:?}",
            s.x
        );
        // min x^2 - x + 2|x|: the soft threshold keeps x = 0 (|q| = 1 < 2)
        let prob = Diagonal {
            p: vec![2.0],
            q: vec![-1.0],
            lo: vec![-5.0],
            hi: vec![5.0],
            delta: None,
            l1: 2.0,
        };
        let (s, _) = run(&prob, 1e-10);
        assert!(s.zb[0].abs() < 1e-12, "{:?}", s.zb);
        // and with a penalty 0.5 < |q|: x = (1 - 0.5) / 2
        let prob = Diagonal { l1: 0.5, ..prob };
        let (s, _) = run(&prob, 1e-12);
        assert!((s.zb[0] - 0.25).abs() < 1e-9, "{:?}", s.zb);
    }

    #[test]
    fn the_engine_stops_at_its_limits_with_the_iterate_in_hand() {
        let prob = Diagonal {
            p: vec![2.0, 1e-9],
            q: vec![-4.0, 1.0],
            lo: vec![0.0, -1e6],
            hi: vec![1.0, 1e6],
            delta: None,
            l1: 0.0,
        };
        let x = vec![0.0, 0.0];
        let mut s = AdmmState::start(x, vec![]);
        let past = Instant::now();
        let stop = iterate(&prob, &mut Exact(&prob), &mut s, 1e-14, past, None);
        assert_eq!(stop.ok(), Some(AdmmStop::Deadline));
        assert_eq!(s.iterations, 10);
        assert!(s.residual().is_finite());
        let mut s = AdmmState::start(vec![0.0, 0.0], vec![]);
        let far = Instant::now() + std::time::Duration::from_secs(60);
        let stop = iterate(&prob, &mut Exact(&prob), &mut s, 1e-14, far, Some(5));
        assert_eq!(stop.ok(), Some(AdmmStop::ProductBudget));
        assert_eq!(s.products, 6);
    }
}
