//! The nonlinear regime of §6: a circular membrane on a film whose thickness $h = 1 + \beta d$
//! is not small against the deflection, with the tension the deflection induces.
//!
//! **Model** (membrane regime, $\lambda \ll 1$; eqs. 6.3–6.5 with $p_e = 0$). With
//! $p = -\frac1r\partial_r(rT_r\partial_rd)$ and the flux $q = r(-h^3\partial_rp + hf_F)$,
//! $$\partial_td = -\frac1r\partial_rq,\qquad
//!   \frac1r\partial_r\big(r^3\partial_rT_r\big) = -\frac\alpha2(\partial_rd)^2,$$
//! with regularity and zero flux at $r = 0$ (eqs. 6.6–6.7) and, at $r = R_m$ (eq. 6.8),
//! $d = 0$, $r\partial_rT_r + (1-\nu)(T_r - 1) = 0$ and $\partial_r(rT_r\partial_rd) = 0$, i.e.
//! $p = 0$. The forcing is the Bessel actuation (eq. 6.11), $f_F = V_rJ_1(\chi_1r/R_m)H(t)$,
//! or any axisymmetric slip profile given as samples.
//!
//! **Steady state.** Zero flux at the centre and $\partial_rq = 0$ give $q \equiv 0$, so
//! $\partial_rp = f_F/h^2$: with $p(R_m) = 0$, the $p$-definition and the tension equation
//! this is a boundary-value problem in $(d, p, T_r)$ with five conditions (the sixth, zero
//! flux, was used to integrate once). It is solved by Newton with the exact Jacobian on an
//! even Chebyshev grid ([`cheb`]): the fields are even in $r$, so regularity holds by
//! construction and $r = 0$ is not a node. Far from the linear solution (large $\alpha$ or
//! $\beta$) the parameters are continued from $(0, 0)$ with adaptive steps. The grid is
//! refined ($n = 12, 16, 24, \dots$) until $d_{\max}$ and $T_{r,\max}$ move by less than the
//! tolerance; the report gives the Newton residual and that change.
//!
//! **Transient.** The same collocation in flux form, $\partial_td_i = -(D^{e}q)\_i/r_i$ at
//! the interior points (but the one next to the edge, which carries $p(R_m) = 0$), with $p$, $T_r$ and the boundary rows algebraic, integrated from
//! rest by a 3-stage Radau IIA ([`radau`]). At $\alpha = 0$ ($T_r = 1$, as the paper's
//! transient) the tension rows are left out. The report gives the film volume balance
//! $\int_0^{R_m}r\\,d\\,dr$ against $-\int_0^t q(R_m)\\,dt$.

pub mod asymptotic;
pub mod cheb;
pub mod radau;

use crate::stopwatch::Stopwatch;
use faer::linalg::solvers::Solve;
use faer::Mat;
use serde::Serialize;

use crate::error::{invalid, Error, Result};
use asymptotic::{Asymptotics, CHI1};
use cheb::EvenGrid;

/// The slip forcing $f_F(r)$ (radial, odd in $r$).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Forcing {
    /// $V_rJ_1(\chi_1 r/R_m)$ (eq. 6.11).
    Bessel {
        /// The amplitude $V_r$.
        vr: f64,
    },
    /// Samples $(r_k, f_k)$ on $[0, R_m]$, linearly interpolated ($f(0) = 0$).
    Samples {
        /// Radii $r_k$, increasing, on $[0, R_m]$.
        r: Vec<f64>,
        /// The slip $f_k$ at each radius.
        slip: Vec<f64>,
    },
}

impl Forcing {
    fn at(&self, r: f64, radius: f64) -> f64 {
        match self {
            Forcing::Bessel { vr } => vr * asymptotic::j1(CHI1 * r / radius),
            Forcing::Samples { r: rs, slip } => {
                let k = rs.partition_point(|x| *x <= r).clamp(1, rs.len() - 1);
                let (a, b) = (rs[k - 1], rs[k]);
                let w = if b > a { (r - a) / (b - a) } else { 0.0 };
                slip[k - 1] + w.clamp(0.0, 1.0) * (slip[k] - slip[k - 1])
            }
        }
    }
}

/// Settings of an axisymmetric run.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct AxisymSettings {
    /// $\alpha = \tilde T_{in}/\tilde T$ (eq. 2.5).
    pub alpha: f64,
    /// $\beta = \tilde d^\*/\tilde h_0$.
    pub beta: f64,
    /// Poisson's ratio, in $(-1, 0.5]$.
    pub nu: f64,
    /// $R_m$.
    pub radius: f64,
    /// The slip forcing $f_F(r)$.
    pub forcing: Forcing,
    /// Time since switch-on; `None` is the steady state.
    pub time: Option<f64>,
    /// Relative change of $d_{\max}$ and $T_{r,\max}$ under refinement to stop at.
    pub tolerance: f64,
}

impl Default for AxisymSettings {
    fn default() -> Self {
        AxisymSettings {
            alpha: 0.0,
            beta: 0.0,
            nu: 0.5,
            radius: 2.0,
            forcing: Forcing::Bessel { vr: -2.0 },
            time: None,
            tolerance: 1e-10,
        }
    }
}

impl AxisymSettings {
    /// Checks every parameter; each failure is one clear message.
    pub fn validate(&self) -> Result<()> {
        if !(self.alpha.is_finite() && self.alpha >= 0.0) {
            return Err(invalid(format!(
                "alpha must be finite and non-negative (got {})",
                self.alpha
            )));
        }
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            return Err(invalid(format!(
                "beta must be finite and non-negative (got {})",
                self.beta
            )));
        }
        if !(self.nu > -1.0 && self.nu <= 0.5) {
            return Err(invalid(format!(
                "Poisson's ratio nu must lie in (-1, 0.5] (got {})",
                self.nu
            )));
        }
        if !(self.radius.is_finite() && self.radius > 0.0) {
            return Err(invalid(format!(
                "the radius must be finite and positive (got {})",
                self.radius
            )));
        }
        if let Some(t) = self.time {
            if !(t.is_finite() && t >= 0.0) {
                return Err(invalid(format!(
                    "time must be finite and non-negative (got {t})"
                )));
            }
            if t > 0.0 && t < MIN_TIME {
                return Err(invalid(format!(
                    "time {t} is below the smallest the transient resolves ({MIN_TIME:e}); from rest d grows as t there (d = t times its initial rate, the linear answer), so scale a run at {MIN_TIME:e}"
                )));
            }
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1e-2) {
            return Err(invalid(format!(
                "the refinement tolerance must lie in (0, 0.01) (got {})",
                self.tolerance
            )));
        }
        match &self.forcing {
            Forcing::Bessel { vr } if !vr.is_finite() => {
                return Err(invalid(format!("V_r must be finite (got {vr})")))
            }
            Forcing::Samples { r, slip } => {
                if r.len() < 2 || r.len() != slip.len() {
                    return Err(invalid(
                        "a slip profile needs at least two samples, one value per radius",
                    ));
                }
                if r[0] != 0.0 || slip[0] != 0.0 {
                    return Err(invalid(
                        "a slip profile must start at r = 0 with slip 0 (an axisymmetric slip vanishes at the centre)",
                    ));
                }
                if r.windows(2)
                    .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
                    || r.iter().chain(slip.iter()).any(|v| !v.is_finite())
                {
                    return Err(invalid(
                        "slip-profile radii must increase strictly and every value be finite",
                    ));
                }
                if (r[r.len() - 1] - self.radius).abs() > 1e-12 * self.radius {
                    return Err(invalid(format!(
                        "the slip profile must end at the radius {} (it ends at {})",
                        self.radius,
                        r[r.len() - 1]
                    )));
                }
            }
            Forcing::Bessel { .. } => {}
        }
        Ok(())
    }

    fn asymptotics(&self) -> Option<Asymptotics> {
        match self.forcing {
            Forcing::Bessel { vr } => Some(Asymptotics {
                vr,
                nu: self.nu,
                radius: self.radius,
            }),
            Forcing::Samples { .. } => None,
        }
    }
}

/// The problem on one grid.
struct Model<'a> {
    g: &'a EvenGrid,
    alpha: f64,
    beta: f64,
    nu: f64,
    f: Vec<f64>,
    /// Tension unknowns present (else $T_r = 1$).
    tension: bool,
}

/// Matrix-vector product of a folded operator.
fn apply(m: &Mat<f64>, v: &[f64]) -> Vec<f64> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)] * v[j]).sum())
        .collect()
}

impl Model<'_> {
    fn n(&self) -> usize {
        self.g.len()
    }

    fn blocks(&self) -> usize {
        if self.tension {
            3
        } else {
            2
        }
    }

    fn split<'b>(&self, u: &'b [f64]) -> (&'b [f64], &'b [f64], Vec<f64>) {
        let n = self.n();
        let t = if self.tension {
            u[2 * n..3 * n].to_vec()
        } else {
            vec![1.0; n]
        };
        (&u[..n], &u[n..2 * n], t)
    }

    /// The rows shared by both problems: the $p$-definition (block 1) and the tension
    /// equation (block 2), with their boundary rows, into `res` and `jac`.
    fn elastic_rows(&self, u: &[f64], res: &mut [f64], jac: &mut Mat<f64>) {
        let n = self.n();
        let g = self.g;
        let (d, p, t) = self.split(u);
        let dd = apply(&g.de, d);
        let d2 = apply(&g.de2, d);
        let dt = apply(&g.de, &t);
        let d2t = apply(&g.de2, &t);
        let (bd, bp, bt) = (0, n, 2 * n);
        // p + T d'' + T d'/r + T' d' = 0; at r = R: d = 0
        res[bp] = d[0];
        jac[(bp, bd)] = 1.0;
        for i in 1..n {
            let r = g.r[i];
            let row = bp + i;
            res[row] = p[i] + t[i] * (d2[i] + dd[i] / r) + dt[i] * dd[i];
            jac[(row, bp + i)] += 1.0;
            for j in 0..n {
                jac[(row, bd + j)] +=
                    t[i] * (g.de2[(i, j)] + g.de[(i, j)] / r) + dt[i] * g.de[(i, j)];
                if self.tension {
                    jac[(row, bt + j)] += dd[i] * g.de[(i, j)];
                }
            }
            if self.tension {
                jac[(row, bt + i)] += d2[i] + dd[i] / r;
            }
        }
        if !self.tension {
            return;
        }
        // T'' + 3 T'/r + (alpha/2)(d'/r)^2 = 0; at r = R: R T' + (1 - nu)(T - 1) = 0
        res[bt] = g.radius * dt[0] + (1.0 - self.nu) * (t[0] - 1.0);
        for j in 0..n {
            jac[(bt, bt + j)] += g.radius * g.de[(0, j)];
        }
        jac[(bt, bt)] += 1.0 - self.nu;
        for i in 1..n {
            let r = g.r[i];
            let row = bt + i;
            res[row] = d2t[i] + 3.0 * dt[i] / r + 0.5 * self.alpha * (dd[i] / r).powi(2);
            for j in 0..n {
                jac[(row, bt + j)] += g.de2[(i, j)] + 3.0 * g.de[(i, j)] / r;
                jac[(row, bd + j)] += self.alpha * dd[i] / (r * r) * g.de[(i, j)];
            }
        }
    }

    /// The steady residual and Jacobian: block 0 is $\partial_rp - f/h^2$ ($p(R) = 0$).
    fn steady(&self, u: &[f64]) -> (Vec<f64>, Mat<f64>) {
        let n = self.n();
        let m = self.blocks() * n;
        let mut res = vec![0.0; m];
        let mut jac = Mat::<f64>::zeros(m, m);
        let (d, p, _) = self.split(u);
        let dp = apply(&self.g.de, p);
        // rows 0..n hold the p equations, rows n..2n the p-definition (see elastic_rows)
        res[0] = p[0];
        jac[(0, n)] = 1.0;
        for i in 1..n {
            let h = 1.0 + self.beta * d[i];
            res[i] = dp[i] - self.f[i] / (h * h);
            for j in 0..n {
                jac[(i, n + j)] += self.g.de[(i, j)];
            }
            jac[(i, i)] += 2.0 * self.beta * self.f[i] / (h * h * h);
        }
        self.elastic_rows(u, &mut res, &mut jac);
        (res, jac)
    }

    /// The flux $q_j = r_j(-h_j^3(D^ep)\_j + h_jf_j)$ at every point.
    fn flux(&self, d: &[f64], p: &[f64]) -> Vec<f64> {
        let dp = apply(&self.g.de, p);
        (0..self.n())
            .map(|j| {
                let h = 1.0 + self.beta * d[j];
                self.g.r[j] * (-h * h * h * dp[j] + h * self.f[j])
            })
            .collect()
    }
}

impl radau::Dae for Model<'_> {
    fn dim(&self) -> usize {
        self.tblocks() * self.n()
    }

    fn differential(&self, i: usize) -> bool {
        // the d rows at the interior points but the one next to the edge, whose row holds
        // the condition p(R) = 0
        i >= 2 && i < self.n()
    }

    fn rhs(&self, u: &[f64]) -> Vec<f64> {
        self.rhs_jac(u, false).0
    }

    fn jacobian(&self, u: &[f64]) -> Mat<f64> {
        self.rhs_jac(u, true).1
    }
}

impl Model<'_> {
    /// Blocks of the transient's unknowns: $d$, and $T_r$ when there is tension.
    fn tblocks(&self) -> usize {
        if self.tension {
            2
        } else {
            1
        }
    }

    /// The transient's unknowns $(d[, T_r])$ as the steady layout $(d, p, T_r)$, with
    /// $p = -(T_rd'' + T_rd'/r + T_r'd')$ at every point.
    fn full_fields(&self, y: &[f64]) -> Vec<f64> {
        let n = self.n();
        let d = &y[..n];
        let t = if self.tension {
            y[n..2 * n].to_vec()
        } else {
            vec![1.0; n]
        };
        let p = self.pressure(d, &t);
        let mut u = d.to_vec();
        u.extend(p);
        u.extend(t);
        u
    }

    fn pressure(&self, d: &[f64], t: &[f64]) -> Vec<f64> {
        let g = self.g;
        let dd = apply(&g.de, d);
        let d2 = apply(&g.de2, d);
        let dt = apply(&g.de, t);
        (0..self.n())
            .map(|j| -(t[j] * (d2[j] + dd[j] / g.r[j]) + dt[j] * dd[j]))
            .collect()
    }

    /// $f(y)$ of $M y' = f(y)$ with $y = (d[, T_r])$: row 0 $d(R) = 0$, row 1 $p(R) = 0$,
    /// rows $2..n$ $-(D^{e}q)\_i/r_i$, then the tension rows.
    fn rhs_jac(&self, y: &[f64], want_jac: bool) -> (Vec<f64>, Mat<f64>) {
        let n = self.n();
        let g = self.g;
        let m = self.tblocks() * n;
        let d = &y[..n];
        let t = if self.tension {
            y[n..2 * n].to_vec()
        } else {
            vec![1.0; n]
        };
        let p = self.pressure(d, &t);
        let q = self.flux(d, &p);
        let dq = apply(&g.de, &q);
        let mut res = vec![0.0; m];
        res[0] = -d[0];
        res[1] = p[0];
        for i in 2..n {
            res[i] = -dq[i] / g.r[i];
        }
        // the tension rows, from the steady layout (this model has tension when they exist)
        let mut sjac = Mat::<f64>::zeros(0, 0);
        if self.tension {
            let mut u = d.to_vec();
            u.extend(p.iter().copied());
            u.extend(t.iter().copied());
            let mut sres = vec![0.0; 3 * n];
            sjac = Mat::<f64>::zeros(3 * n, 3 * n);
            self.elastic_rows(&u, &mut sres, &mut sjac);
            res[n..2 * n].copy_from_slice(&sres[2 * n..3 * n]);
        }
        if !want_jac {
            return (res, Mat::zeros(0, 0));
        }
        let mut jac = Mat::<f64>::zeros(m, m);
        // dp/dd and dp/dT (n x n each)
        let dd = apply(&g.de, d);
        let d2 = apply(&g.de2, d);
        let dt = apply(&g.de, &t);
        let dp_dd = Mat::from_fn(n, n, |j, k| {
            -(t[j] * (g.de2[(j, k)] + g.de[(j, k)] / g.r[j]) + dt[j] * g.de[(j, k)])
        });
        let dp_dt = Mat::from_fn(n, n, |j, k| {
            let diag = if j == k { d2[j] + dd[j] / g.r[j] } else { 0.0 };
            -(diag + dd[j] * g.de[(j, k)])
        });
        let dpp = apply(&g.de, &p);
        // dq/dx = diag(-r h^3) De dp/dx + diag(r beta (-3 h^2 p' + f)) [for d]
        let wq: Vec<f64> = (0..n)
            .map(|j| {
                let h = 1.0 + self.beta * d[j];
                -g.r[j] * h * h * h
            })
            .collect();
        let local: Vec<f64> = (0..n)
            .map(|j| {
                let h = 1.0 + self.beta * d[j];
                g.r[j] * self.beta * (-3.0 * h * h * dpp[j] + self.f[j])
            })
            .collect();
        let de_dp_dd = &g.de * &dp_dd;
        let dq_dd = Mat::from_fn(n, n, |j, k| {
            wq[j] * de_dp_dd[(j, k)] + if j == k { local[j] } else { 0.0 }
        });
        let rows_dd = &g.de * &dq_dd;
        jac[(0, 0)] = -1.0;
        for k in 0..n {
            jac[(1, k)] = dp_dd[(0, k)];
        }
        for i in 2..n {
            for k in 0..n {
                jac[(i, k)] = -rows_dd[(i, k)] / g.r[i];
            }
        }
        if self.tension {
            let de_dp_dt = &g.de * &dp_dt;
            let dq_dt = Mat::from_fn(n, n, |j, k| wq[j] * de_dp_dt[(j, k)]);
            let rows_dt = &g.de * &dq_dt;
            for k in 0..n {
                jac[(1, n + k)] = dp_dt[(0, k)];
            }
            for i in 2..n {
                for k in 0..n {
                    jac[(i, n + k)] = -rows_dt[(i, k)] / g.r[i];
                }
            }
            // tension rows: d enters directly (block 0 of the steady layout) and through
            // nothing else; T enters as block 2
            for i in 0..n {
                for k in 0..n {
                    jac[(n + i, k)] = sjac[(2 * n + i, k)];
                    jac[(n + i, n + k)] = sjac[(2 * n + i, 2 * n + k)];
                }
            }
        }
        (res, jac)
    }
}

/// Newton on the steady problem from `u`; `Err` when it does not converge.
fn newton(model: &Model<'_>, mut u: Vec<f64>) -> Result<(Vec<f64>, f64, usize)> {
    let norm = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let (mut res, mut jac) = model.steady(&u);
    let mut rn = norm(&res);
    for it in 1..=40 {
        let rhs = Mat::from_fn(res.len(), 1, |i, _| -res[i]);
        let du = jac.partial_piv_lu().solve(&rhs);
        let du: Vec<f64> = (0..res.len()).map(|i| du[(i, 0)]).collect();
        if du.iter().any(|v| !v.is_finite()) {
            break;
        }
        let size = 1.0 + norm(&u);
        if norm(&du) <= 1e-13 * size {
            return Ok((u, rn, it));
        }
        // backtrack on the residual
        let mut lam = 1.0;
        let mut accepted = false;
        for _ in 0..12 {
            let trial: Vec<f64> = u.iter().zip(&du).map(|(a, b)| a + lam * b).collect();
            let h_ok = trial[..model.n()]
                .iter()
                .all(|d| 1.0 + model.beta * d > 0.0);
            if h_ok {
                let (r2, j2) = model.steady(&trial);
                let n2 = norm(&r2);
                if n2.is_finite() && (n2 < rn || n2 < 1e-13) {
                    u = trial;
                    res = r2;
                    jac = j2;
                    rn = n2;
                    accepted = true;
                    break;
                }
            }
            lam *= 0.5;
        }
        if !accepted {
            // no step lowers the residual: converged at the rounding floor if the step is
            // tiny or the residual already at the 1e-10 the answer is held to
            if norm(&du) <= 1e-9 * size || rn <= 1e-10 {
                return Ok((u, rn, it));
            }
            break;
        }
        let step = lam * norm(&du);
        if step <= 1e-13 * size || rn <= 1e-12 * size {
            return Ok((u, rn, it));
        }
    }
    Err(Error::NotConverged(format!(
        "the steady Newton iteration did not converge (alpha = {}, beta = {}; residual {rn:.1e})",
        model.alpha, model.beta
    )))
}

/// The linear ($\alpha = \beta = 0$) solution on a grid: one Newton step from zero.
fn linear_guess(g: &EvenGrid, f: &[f64]) -> Result<Vec<f64>> {
    let n = g.len();
    let model = Model {
        g,
        alpha: 0.0,
        beta: 0.0,
        nu: 0.5,
        f: f.to_vec(),
        tension: true,
    };
    let mut u = vec![0.0; 3 * n];
    for v in &mut u[2 * n..] {
        *v = 1.0;
    }
    Ok(newton(&model, u)?.0)
}

/// What continuation did.
struct Continued {
    u: Vec<f64>,
    residual: f64,
    newton: usize,
    steps: usize,
}

/// Continues from `(0, 0)` (with `u0` its solution) to the model's $(\alpha, \beta)$.
fn continuation(model: &Model<'_>, u0: Vec<f64>) -> Result<Continued> {
    let target = (model.alpha, model.beta);
    let at = |s: f64| (((1.0 + target.0).ln() * s).exp() - 1.0, target.1 * s);
    let mut s: f64 = 0.0;
    let mut ds: f64 = 1.0;
    let mut u = u0;
    let mut steps = 0;
    let mut total_newton = 0;
    let mut last_res = 0.0;
    while s < 1.0 {
        let next = (s + ds).min(1.0);
        let (a, b) = at(next);
        let trial = Model {
            g: model.g,
            alpha: a,
            beta: b,
            nu: model.nu,
            f: model.f.clone(),
            tension: true,
        };
        match newton(&trial, u.clone()) {
            Ok((v, r, it)) => {
                u = v;
                s = next;
                last_res = r;
                total_newton += it;
                steps += 1;
                ds *= 1.6;
            }
            Err(e) => {
                ds *= 0.5;
                if ds < 1e-6 {
                    return Err(Error::NotConverged(format!(
                        "continuation to alpha = {}, beta = {} stalled at alpha = {a:.4e}, beta = {b:.4e}: {e}",
                        target.0, target.1
                    )));
                }
            }
        }
    }
    Ok(Continued {
        u,
        residual: last_res,
        newton: total_newton,
        steps,
    })
}

/// Values of the fields at radius `r`.
fn fields_at(g: &EvenGrid, u: &[f64], tension: bool, r: f64) -> (f64, f64, f64) {
    let n = g.len();
    let d = g.eval_even(&u[..n], r);
    let p = g.eval_even(&u[n..2 * n], r);
    let t = if tension {
        g.eval_even(&u[2 * n..3 * n], r)
    } else {
        1.0
    };
    (d, p, t)
}

/// The profiles on `points` evenly spaced radii.
#[derive(Clone, Debug, Serialize)]
pub struct Profiles {
    /// Radii $r$ on $[0, R_m]$.
    pub r: Vec<f64>,
    /// Deflection $d(r)$.
    pub d: Vec<f64>,
    /// $h = 1 + \beta d$.
    pub h: Vec<f64>,
    /// Radial tension $T_r(r)$ (1 = the pre-tension).
    pub tension: Vec<f64>,
    /// Pressure $p(r)$.
    pub p: Vec<f64>,
    /// $d^{(0)}$ (eq. 6.12) at the same time (Bessel actuation only).
    pub d0: Option<Vec<f64>>,
}

/// The numbers a user needs from an axisymmetric run (`report.json`).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct AxisymReport {
    /// Version, command line and input files (SHA-256) of the run.
    #[serde(flatten)]
    pub provenance: crate::provenance::Provenance,
    /// $\alpha$ of the run (eq. 2.5).
    pub alpha: f64,
    /// $\beta$ of the run.
    pub beta: f64,
    /// Poisson's ratio.
    pub nu: f64,
    /// $R_m$.
    pub radius: f64,
    /// The slip forcing.
    pub forcing: Forcing,
    /// Null at steady state.
    pub time: Option<f64>,
    /// $d(0)$, where the deflection peaks.
    pub d_max: f64,
    /// $\beta d_{\max} = \tilde d_{\max}/\tilde h_0$.
    pub beta_d_max: f64,
    /// $T_r(0)$.
    pub tension_max: f64,
    /// $T_r(R_m)$ (above 1 too).
    pub tension_edge: f64,
    /// $\min h = \min(1 + \beta d)$: the thinnest film (must stay positive).
    pub h_min: f64,
    /// Leading order $d^{(0)}(0)$ (eq. 6.12; Bessel actuation only).
    pub d0_max: Option<f64>,
    /// First order $d^{(0)}(0) + \alpha d^{(1)}\_s(0)$ (eq. 6.15; steady only).
    pub d1_max: Option<f64>,
    /// First order $1 + \alpha T^{(1)}\_{r,\max}$ (eq. 6.14).
    pub tension_first_order: Option<f64>,
    /// Largest residual of the discrete equations at the answer.
    pub residual: f64,
    /// Relative change of $d_{\max}$ and $T_{r,\max}$ from the previous grid.
    pub refinement_change: f64,
    /// Points on $(0, R_m]$.
    pub nodes: usize,
    /// Newton iterations, summed over the continuation.
    pub newton_iterations: usize,
    /// Steps of the continuation in $\alpha$ and $\beta$ from the linear solution.
    pub continuation_steps: usize,
    /// Transient only: accepted and rejected Radau steps.
    pub time_steps: Option<usize>,
    /// Transient only: Radau steps rejected by the error control.
    pub rejected_steps: Option<usize>,
    /// Transient only: $|V(t) + \int_0^t q(R_m)\\,dt| / \max|V|$, $V = \int_0^{R_m}r\\,d\\,dr$.
    pub volume_balance: Option<f64>,
    /// What the run noticed: refinement not settled, thin film, continuation trouble.
    pub warnings: Vec<String>,
    /// Wall time of the run (ms).
    pub total_ms: f64,
}

/// An axisymmetric solution: report, profiles and, for a transient, $d_{\max}(t)$.
#[derive(Clone, Debug)]
pub struct AxisymSolution {
    /// The numbers of the run.
    pub report: AxisymReport,
    /// The profiles at the final time (or steady state).
    pub profiles: Profiles,
    /// $(t, d_{\max})$ at every accepted step (transient).
    pub history: Vec<(f64, f64)>,
}

/// Grid sizes tried, in order.
const NODES: [usize; 9] = [12, 16, 20, 24, 32, 40, 48, 64, 96];

fn forcing_on(g: &EvenGrid, s: &AxisymSettings) -> Vec<f64> {
    g.r.iter().map(|r| s.forcing.at(*r, s.radius)).collect()
}

/// The steady solution on one grid from a guess (or from the linear solution by
/// continuation).
fn steady_on(g: &EvenGrid, s: &AxisymSettings, guess: Option<Vec<f64>>) -> Result<OnGrid> {
    let f = forcing_on(g, s);
    let on = |(u, residual, newton): (Vec<f64>, f64, usize), continuation| OnGrid {
        u,
        residual,
        newton,
        continuation,
    };
    let model = Model {
        g,
        alpha: s.alpha,
        beta: s.beta,
        nu: s.nu,
        f: f.clone(),
        tension: true,
    };
    if let Some(u) = guess {
        if let Ok(n) = newton(&model, u) {
            return Ok(on(n, 0));
        }
    }
    let lin = linear_guess(g, &f)?;
    if s.alpha == 0.0 && s.beta == 0.0 {
        return Ok(on(newton(&model, lin)?, 0));
    }
    if let Ok(n) = newton(&model, lin.clone()) {
        return Ok(on(n, 1));
    }
    let c = continuation(&model, lin)?;
    Ok(on((c.u, c.residual, c.newton), c.steps))
}

/// Re-samples a solution onto another grid (the guess there).
fn resample(from: &EvenGrid, u: &[f64], to: &EvenGrid) -> Vec<f64> {
    let n = to.len();
    let mut out = vec![0.0; 3 * n];
    for (i, r) in to.r.iter().enumerate() {
        let (d, p, t) = fields_at(from, u, true, *r);
        out[i] = d;
        out[n + i] = p;
        out[2 * n + i] = t;
    }
    out
}

impl AxisymSettings {
    /// What a run needs: its dense Jacobians on the finest grid tried (96 points) stay
    /// within a few MB (measured peaks 12.7–13.4 MB for the whole process), a steady state
    /// takes milliseconds (3.4–3.5 ms measured) and a transient a few hundred (150–374 ms at
    /// t = 1..25, 47–77 Radau steps); the estimate is those measurements with a margin.
    pub fn estimate(&self) -> crate::resources::Estimate {
        crate::resources::Estimate {
            bytes: 24.0 * 1024.0 * 1024.0,
            seconds: if self.time.is_some() { 0.5 } else { 0.01 },
        }
    }
}

/// The smallest time a transient is run to: its Radau steps resolve $d \sim t$ down to
/// here (measured: $d_{\max}$ within $10^{-12}$ of the leading order at $10^{-100}$; the
/// Newton iteration fails at $10^{-150}$).
pub const MIN_TIME: f64 = 1e-100;

/// A transient whose refinement check changes $d_{\max}$ or $T_{r,\max}$ by more than
/// this is refused, not reported.
const TRANSIENT_CHANGE_MAX: f64 = 1e-3;

/// The steady solution refined ([`refine_steady`]).
struct Refined {
    /// The grid it settled on.
    grid: EvenGrid,
    /// The unknowns $(d, p, T)$ on it.
    u: Vec<f64>,
    /// The residual's largest entry.
    residual: f64,
    /// The relative change of $d_{\max}$ or $T_{r,\max}$ from the grid before.
    change: f64,
    /// Newton iterations over every grid.
    newton: usize,
    /// Continuation steps over every grid.
    continuation: usize,
}

/// A steady solve on one grid ([`steady_on`]).
struct OnGrid {
    u: Vec<f64>,
    residual: f64,
    newton: usize,
    continuation: usize,
}

/// The steady solution on the grids of `NODES` in turn until $d_{\max}$ and $T_{r,\max}$
/// settle to the tolerance; `start` seeds the first grid.
fn refine_steady(s: &AxisymSettings, start: Option<(&EvenGrid, &[f64])>) -> Result<Refined> {
    let mut prev: Option<(EvenGrid, Vec<f64>, f64, f64)> = None;
    let (mut its, mut cont) = (0, 0);
    let mut change = f64::INFINITY;
    let mut settled = None;
    for &n in &NODES {
        let g = EvenGrid::new(n, s.radius);
        let guess = match (&prev, start) {
            (Some((pg, pu, _, _)), _) => Some(resample(pg, pu, &g)),
            (None, Some((sg, su))) => Some(resample(sg, su, &g)),
            (None, None) => None,
        };
        let OnGrid {
            u,
            residual: r,
            newton: it,
            continuation: c,
        } = steady_on(&g, s, guess)?;
        its += it;
        cont += c;
        let (dm, _, tm) = fields_at(&g, &u, true, 0.0);
        if let Some((_, _, pd, pt)) = &prev {
            change = ((dm - pd).abs() / dm.abs().max(f64::MIN_POSITIVE))
                .max((tm - pt).abs() / tm.abs().max(f64::MIN_POSITIVE));
            if change <= s.tolerance {
                settled = Some((g, u, r));
                break;
            }
        }
        prev = Some((g, u, dm, tm));
    }
    let (grid, u, residual) = match (settled, prev) {
        (Some(done), _) => done,
        (None, None) => return Err(Error::NotConverged("no grid was tried".into())),
        (None, Some((g, u, _, _))) if change <= 100.0 * s.tolerance => {
            let model = Model {
                g: &g,
                alpha: s.alpha,
                beta: s.beta,
                nu: s.nu,
                f: forcing_on(&g, s),
                tension: true,
            };
            let r = model
                .steady(&u)
                .0
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            (g, u, r)
        }
        (None, Some(_)) => {
            return Err(Error::NotConverged(format!(
                "the steady solution still moves by {change:.1e} (relative) at {} points; the tolerance is {:e}",
                NODES[NODES.len() - 1],
                s.tolerance
            )))
        }
    };
    Ok(Refined {
        grid,
        u,
        residual,
        change,
        newton: its,
        continuation: cont,
    })
}

#[allow(clippy::too_many_arguments)]
fn report_solution(
    s: &AxisymSettings,
    g: &EvenGrid,
    u: &[f64],
    tension: bool,
    residual: f64,
    change: f64,
    newton_iterations: usize,
    continuation_steps: usize,
    start: Stopwatch,
    transient: Option<(usize, usize, f64)>,
    history: Vec<(f64, f64)>,
) -> Result<AxisymSolution> {
    let points = 201;
    let rs: Vec<f64> = (0..points)
        .map(|i| s.radius * i as f64 / (points - 1) as f64)
        .collect();
    let mut prof = Profiles {
        r: rs.clone(),
        d: vec![],
        h: vec![],
        tension: vec![],
        p: vec![],
        d0: s
            .asymptotics()
            .map(|a| rs.iter().map(|r| a.d0(*r, s.time)).collect()),
    };
    for r in &rs {
        let (d, p, t) = fields_at(g, u, tension, *r);
        prof.d.push(d);
        prof.h.push(1.0 + s.beta * d);
        prof.tension.push(t);
        prof.p.push(p);
    }
    let (d_max, _, t_max) = fields_at(g, u, tension, 0.0);
    let (_, _, t_edge) = fields_at(g, u, tension, s.radius);
    let h_min = prof.h.iter().copied().fold(f64::INFINITY, f64::min);
    let asym = s.asymptotics();
    let mut warnings = vec![];
    if h_min <= 0.05 {
        warnings.push(format!(
            "the film nearly closes (h_min = {h_min:.3}): lubrication theory is at its limit"
        ));
    }
    if !d_max.is_finite() || !t_max.is_finite() {
        return Err(Error::NotConverged(
            "the axisymmetric solution is not finite".into(),
        ));
    }
    let report = AxisymReport {
        provenance: crate::provenance::Provenance::default(),
        alpha: s.alpha,
        beta: s.beta,
        nu: s.nu,
        radius: s.radius,
        forcing: s.forcing.clone(),
        time: s.time,
        d_max,
        beta_d_max: s.beta * d_max,
        tension_max: t_max,
        tension_edge: t_edge,
        h_min,
        d0_max: asym.map(|a| a.d0(0.0, s.time)),
        d1_max: match (asym, s.time) {
            (Some(a), None) => Some(a.d0(0.0, None) + s.alpha * a.d1_steady(0.0)),
            _ => None,
        },
        tension_first_order: asym.map(|a| 1.0 + s.alpha * a.t1_max(s.time)),
        residual,
        refinement_change: change,
        nodes: g.len(),
        newton_iterations,
        continuation_steps,
        time_steps: transient.map(|t| t.0),
        rejected_steps: transient.map(|t| t.1),
        volume_balance: transient.map(|t| t.2),
        warnings,
        total_ms: start.ms(),
    };
    Ok(AxisymSolution {
        report,
        profiles: prof,
        history,
    })
}

/// The steady solution of `s` (its time ignored), refined, from an optional seed; returns
/// the grid and unknowns too, to seed the next solve of a sweep.
fn steady_solution(
    s: &AxisymSettings,
    seed: Option<(&EvenGrid, &[f64])>,
) -> Result<(AxisymSolution, EvenGrid, Vec<f64>)> {
    let start = Stopwatch::start();
    let mut s = s.clone();
    s.time = None;
    s.validate()?;
    let Refined {
        grid: g,
        u,
        residual,
        change,
        newton: its,
        continuation: cont,
    } = refine_steady(&s, seed)?;
    let sol = report_solution(
        &s,
        &g,
        &u,
        true,
        residual,
        change,
        its,
        cont,
        start,
        None,
        vec![],
    )?;
    Ok((sol, g, u))
}

/// Solves the steady state, refining the grid until the peak values settle.
///
/// ```
/// use eoshape::{solve_steady, AxisymSettings};
/// // alpha = beta = 0: the linear membrane, whose peak is the closed form of eq. 6.12
/// let sol = solve_steady(&AxisymSettings::default()).unwrap();
/// let (d, d0) = (sol.report.d_max, sol.report.d0_max.unwrap());
/// assert!((d - d0).abs() <= 1e-8 * d0.abs());
/// ```
pub fn solve_steady(settings: &AxisymSettings) -> Result<AxisymSolution> {
    settings.validate()?;
    crate::resources::ensure_estimate("an axisymmetric steady state", settings.estimate())?;
    Ok(steady_solution(settings, None)?.0)
}

/// Steady states along `alphas` (increasing) at one $\beta$, each continued from the last
/// (the sweep of Fig. 9).
pub fn sweep_alpha(settings: &AxisymSettings, alphas: &[f64]) -> Result<Vec<AxisymReport>> {
    settings.validate()?;
    let one = settings.estimate();
    crate::resources::ensure_estimate(
        "an axisymmetric sweep in alpha",
        crate::resources::Estimate {
            bytes: one.bytes,
            seconds: one.seconds * alphas.len() as f64,
        },
    )?;
    let mut out = vec![];
    let mut last: Option<(EvenGrid, Vec<f64>)> = None;
    for &a in alphas {
        let s = AxisymSettings {
            alpha: a,
            ..settings.clone()
        };
        let seed = last.as_ref().map(|(g, u)| (g, u.as_slice()));
        let (sol, g, u) = steady_solution(&s, seed)?;
        out.push(sol.report);
        last = Some((g, u));
    }
    Ok(out)
}

/// The volume $\int_0^{R_m} r\\,d\\,dr$ of a deflection on a grid.
fn volume(g: &EvenGrid, d: &[f64]) -> f64 {
    let (x, w) = asymptotic::gauss_legendre(48);
    let half = 0.5 * g.radius;
    x.iter()
        .zip(&w)
        .map(|(xi, wi)| {
            let r = half * (xi + 1.0);
            wi * half * r * g.eval_even(d, r)
        })
        .sum()
}

/// One transient run: grid, states at the outputs (steady layout), statistics, volume
/// balance and $d_{\max}(t)$.
type Run = (EvenGrid, Vec<Vec<f64>>, radau::Stats, f64, Vec<(f64, f64)>);

/// The transient from rest to `settings.time`, on the grid the steady state settles on,
/// with the change against a coarser grid as its refinement check; `outputs` (sorted, at
/// most the final time) are extra times whose $d$ profiles are returned.
pub fn solve_transient(
    settings: &AxisymSettings,
    outputs: &[f64],
) -> Result<(AxisymSolution, Vec<Profiles>)> {
    settings.validate()?;
    crate::resources::ensure_estimate("an axisymmetric transient", settings.estimate())?;
    let start = Stopwatch::start();
    let Some(t_end) = settings.time else {
        return Err(invalid("a transient needs a time (--time)"));
    };
    if outputs.iter().any(|t| !(*t > 0.0 && *t <= t_end))
        || outputs.windows(2).any(|w| w[1] <= w[0])
    {
        return Err(invalid("output times must increase and lie in (0, time]"));
    }
    // the grid: what the steady state at these parameters needs
    let mut steady = settings.clone();
    steady.time = None;
    let gs = refine_steady(&steady, None)?.grid;
    let n = gs.len();
    let tension = settings.alpha > 0.0;
    let run = |n: usize, outs: &[f64]| -> Result<Run> {
        let g = EvenGrid::new(n, settings.radius);
        let model = Model {
            g: &g,
            alpha: settings.alpha,
            beta: settings.beta,
            nu: settings.nu,
            f: forcing_on(&g, settings),
            tension,
        };
        let m = model.tblocks() * n;
        let mut y0 = vec![0.0; m];
        if tension {
            for v in &mut y0[n..] {
                *v = 1.0;
            }
        }
        // from rest d grows as t (the slip's flux at d = 0): an absolute tolerance on the
        // scale of d at t_end, so that a run to a tiny time is resolved, not accepted on
        // its first guess (at t = 1e-20 a fixed 1e-12 gave d 2.5 times too small)
        let control = radau::Control {
            rtol: 1e-10,
            atol: 1e-12 * t_end.min(1.0),
            max_steps: 20_000,
        };
        let mut hist = vec![];
        let mut outflow = 0.0;
        let edge_flux = |y: &[f64]| {
            let u = model.full_fields(y);
            model.flux(&u[..n], &u[n..2 * n])[0]
        };
        // the slip drives a flux through the edge from the first instant
        let mut prev_q = edge_flux(&y0);
        let mut on_step = |t: f64, y: &[f64], h: f64, mid: &[f64]| {
            let q = edge_flux(y);
            // Simpson on each accepted step with its half-step state (a check, not part
            // of the scheme)
            outflow += h / 6.0 * (prev_q + 4.0 * edge_flux(mid) + q);
            prev_q = q;
            hist.push((t, g.eval_even(&y[..n], 0.0)));
        };
        let (ys, stats) = radau::integrate(&model, &y0, outs, control, &mut on_step)?;
        let v = volume(&g, &ys[ys.len() - 1][..n]);
        let scale = v.abs().max(outflow.abs()).max(f64::MIN_POSITIVE);
        let balance = (v + outflow).abs() / scale;
        let ys = ys.iter().map(|y| model.full_fields(y)).collect();
        Ok((g, ys, stats, balance, hist))
    };
    let mut outs: Vec<f64> = outputs.to_vec();
    if outs.last() != Some(&t_end) {
        outs.push(t_end);
    }
    let (g, ys, stats, balance, hist) = run(n, &outs)?;
    let coarse = (2 * n).div_ceil(3).max(8);
    let (gc, yc, _, _, _) = run(coarse, &[t_end])?;
    let y = &ys[ys.len() - 1];
    let (dm, _, tm) = fields_at(&g, y, true, 0.0);
    let (dc, _, tc) = fields_at(&gc, &yc[0], true, 0.0);
    let change = ((dm - dc).abs() / dm.abs().max(f64::MIN_POSITIVE))
        .max((tm - tc).abs() / tm.abs().max(f64::MIN_POSITIVE));
    if change.is_nan() || change > TRANSIENT_CHANGE_MAX || !balance.is_finite() {
        return Err(Error::NotConverged(format!(
            "the transient to t = {t_end} changes by {change:.1e} (relative) between {coarse} and {n} points (volume balance {balance:.1e}): it is not resolved"
        )));
    }
    let mut warnings = vec![];
    if change > 100.0 * settings.tolerance {
        warnings.push(format!(
            "the transient changes by {change:.1e} (relative) between {coarse} and {n} points, more than 100 times the tolerance {:e}",
            settings.tolerance
        ));
    }
    if balance > 1e-6 {
        warnings.push(format!(
            "the volume balance is off by {balance:.1e} (relative): the edge flux and the volume disagree"
        ));
    }
    let model = Model {
        g: &g,
        alpha: settings.alpha,
        beta: settings.beta,
        nu: settings.nu,
        f: forcing_on(&g, settings),
        tension,
    };
    // the algebraic rows' residual at the end (the differential rows are the integrator's)
    let yt: Vec<f64> = if tension {
        y[..n].iter().chain(&y[2 * n..]).copied().collect()
    } else {
        y[..n].to_vec()
    };
    let f = radau::Dae::rhs(&model, &yt);
    let residual = (0..f.len())
        .filter(|i| !radau::Dae::differential(&model, *i))
        .map(|i| f[i].abs())
        .fold(0.0f64, f64::max);
    let mut profiles = vec![];
    for (k, t) in outs.iter().enumerate().take(outputs.len()) {
        let mut s = settings.clone();
        s.time = Some(*t);
        let sol = report_solution(&s, &g, &ys[k], true, 0.0, 0.0, 0, 0, start, None, vec![])?;
        profiles.push(sol.profiles);
    }
    let sol = report_solution(
        settings,
        &g,
        y,
        true,
        residual,
        change,
        0,
        0,
        start,
        Some((stats.steps, stats.rejected, balance)),
        hist,
    )?;
    let mut sol = sol;
    sol.report.warnings.extend(warnings);
    Ok((sol, profiles))
}

#[cfg(test)]
mod tests {
    use super::radau::Dae;
    use super::*;

    fn model_on(g: &EvenGrid, alpha: f64, beta: f64, tension: bool) -> Model<'_> {
        let s = AxisymSettings::default();
        Model {
            g,
            alpha,
            beta,
            nu: 0.5,
            f: forcing_on(g, &s),
            tension,
        }
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let g = EvenGrid::new(10, 2.0);
        for tension in [false, true] {
            let m = model_on(&g, 3.0, 0.4, tension);
            let k = m.tblocks() * 10;
            let u: Vec<f64> = (0..k)
                .map(|i| 0.3 + 0.1 * ((i * 7) % 5) as f64 + if i >= 20 { 1.0 } else { 0.0 })
                .collect();
            let (r0, j) = m.rhs_jac(&u, true);
            let m3 = model_on(&g, 3.0, 0.4, true);
            let (s0, js) = m3.steady(&{
                let mut v = u.clone();
                v.resize(30, 1.0);
                v
            });
            for c in 0..k {
                let h = 1e-6;
                let mut up = u.clone();
                up[c] += h;
                let (r1, _) = m.rhs_jac(&up, false);
                for r in 0..k {
                    let fd = (r1[r] - r0[r]) / h;
                    let scale = 1.0 + j[(r, c)].abs() + fd.abs();
                    assert!(
                        (fd - j[(r, c)]).abs() < 1e-4 * scale,
                        "transient tension={tension} ({r},{c}): {fd} vs {}",
                        j[(r, c)]
                    );
                }
            }
            let mut us = u.clone();
            us.resize(30, 1.0);
            for c in 0..30 {
                let h = 1e-6;
                let mut up = us.clone();
                up[c] += h;
                let (s1, _) = m3.steady(&up);
                for r in 0..30 {
                    let fd = (s1[r] - s0[r]) / h;
                    let scale = 1.0 + js[(r, c)].abs() + fd.abs();
                    assert!(
                        (fd - js[(r, c)]).abs() < 1e-4 * scale,
                        "steady ({r},{c}): {fd} vs {}",
                        js[(r, c)]
                    );
                }
            }
            let _ = m.dim();
        }
    }
}

#[cfg(test)]
mod spectrum {
    use super::radau::Dae;
    use super::*;

    /// The semi-discrete transient at alpha = beta = 0 is linear; with the algebraic rows
    /// (d(R) = 0, p(R) = 0) eliminated, its slowest eigenvalues must be those of
    /// $-\nabla^4$ with these conditions, $-(\chi_k/R)^4$, $J_0(\chi_k) = 0$.
    #[test]
    fn the_transient_operator_has_the_bessel_spectrum() {
        let n = 16;
        let g = EvenGrid::new(n, 2.0);
        let s = AxisymSettings::default();
        let m = Model {
            g: &g,
            alpha: 0.0,
            beta: 0.0,
            nu: 0.5,
            f: forcing_on(&g, &s),
            tension: false,
        };
        let j = m.jacobian(&vec![0.0; n]);
        let r = n - 2;
        let jaa = Mat::from_fn(2, 2, |a, b| j[(a, b)]);
        let jar = Mat::from_fn(2, r, |a, b| j[(a, b + 2)]);
        let jra = Mat::from_fn(r, 2, |a, b| j[(a + 2, b)]);
        let jrr = Mat::from_fn(r, r, |a, b| j[(a + 2, b + 2)]);
        let x = jaa.partial_piv_lu().solve(&jar);
        let schur = &jrr - &jra * &x;
        let mut ev: Vec<f64> = schur
            .eigenvalues_from_real()
            .expect("eigenvalues")
            .iter()
            .filter(|c| c.im.abs() < 1e-6 * c.re.abs())
            .map(|c| c.re)
            .collect();
        ev.sort_by(|a, b| b.total_cmp(a));
        let _ = &ev;
        for (k, chi) in [
            2.404_825_557_695_773f64,
            5.520_078_110_286_311,
            8.653_727_912_911_013,
        ]
        .iter()
        .enumerate()
        {
            let exact = -(chi / 2.0).powi(4);
            assert!(
                (ev[k] - exact).abs() < 1e-9 * exact.abs(),
                "mode {k}: {} vs {exact}",
                ev[k]
            );
        }
    }
}
