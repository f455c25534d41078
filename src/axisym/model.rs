//! The discrete model (the module docs, **Model**): the collocation residual and its exact
//! Jacobian, the DAE of the transient, Newton and the continuation in alpha and beta.

use faer::linalg::solvers::Solve;
use faer::Mat;

use super::cheb::EvenGrid;
use super::radau;
use super::settings::AxisymSettings;
use crate::error::{Error, Result};

/// The problem on one grid.
pub(super) struct Model<'a> {
    pub(super) g: &'a EvenGrid,
    pub(super) alpha: f64,
    pub(super) beta: f64,
    pub(super) nu: f64,
    pub(super) f: Vec<f64>,
    /// Tension unknowns present (else $T_r = 1$).
    pub(super) tension: bool,
}

/// The forcing $f_F$ at the grid's points.
pub(super) fn forcing_on(g: &EvenGrid, s: &AxisymSettings) -> Vec<f64> {
    g.r.iter().map(|r| s.forcing.at(*r, s.radius)).collect()
}

impl<'a> Model<'a> {
    /// The model of `settings` on `g` (with the tension rows when `tension`).
    pub(super) fn of(g: &'a EvenGrid, settings: &AxisymSettings, tension: bool) -> Model<'a> {
        Model {
            g,
            alpha: settings.alpha,
            beta: settings.beta,
            nu: settings.nu,
            f: forcing_on(g, settings),
            tension,
        }
    }

    /// $d$ and $T_r$ of a transient state `y` ($T_r = 1$ without the tension rows).
    fn deflection_tension<'y>(&self, y: &'y [f64]) -> (&'y [f64], Vec<f64>) {
        let n = self.n();
        let t = if self.tension {
            y[n..2 * n].to_vec()
        } else {
            vec![1.0; n]
        };
        (&y[..n], t)
    }
}

/// Matrix-vector product of a folded operator.
pub(super) fn apply(m: &Mat<f64>, v: &[f64]) -> Vec<f64> {
    (0..m.nrows())
        .map(|i| (0..m.ncols()).map(|j| m[(i, j)] * v[j]).sum())
        .collect()
}

impl Model<'_> {
    pub(super) fn n(&self) -> usize {
        self.g.len()
    }

    pub(super) fn blocks(&self) -> usize {
        if self.tension {
            3
        } else {
            2
        }
    }

    pub(super) fn split<'b>(&self, u: &'b [f64]) -> (&'b [f64], &'b [f64], Vec<f64>) {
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
    pub(super) fn elastic_rows(&self, u: &[f64], res: &mut [f64], jac: &mut Mat<f64>) {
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
    pub(super) fn steady(&self, u: &[f64]) -> (Vec<f64>, Mat<f64>) {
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
    pub(super) fn flux(&self, d: &[f64], p: &[f64]) -> Vec<f64> {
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
    pub(super) fn tblocks(&self) -> usize {
        if self.tension {
            2
        } else {
            1
        }
    }

    /// The transient's unknowns $(d[, T_r])$ as the steady layout $(d, p, T_r)$, with
    /// $p = -(T_rd'' + T_rd'/r + T_r'd')$ at every point.
    pub(super) fn full_fields(&self, y: &[f64]) -> Vec<f64> {
        let (d, t) = self.deflection_tension(y);
        let p = self.pressure(d, &t);
        let mut u = d.to_vec();
        u.extend(p);
        u.extend(t);
        u
    }

    pub(super) fn pressure(&self, d: &[f64], t: &[f64]) -> Vec<f64> {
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
    pub(super) fn rhs_jac(&self, y: &[f64], want_jac: bool) -> (Vec<f64>, Mat<f64>) {
        let n = self.n();
        let g = self.g;
        let m = self.tblocks() * n;
        let (d, t) = self.deflection_tension(y);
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
pub(super) fn newton(model: &Model<'_>, mut u: Vec<f64>) -> Result<(Vec<f64>, f64, usize)> {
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
pub(super) fn linear_guess(g: &EvenGrid, f: &[f64]) -> Result<Vec<f64>> {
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
pub(super) struct Continued {
    pub(super) u: Vec<f64>,
    pub(super) residual: f64,
    pub(super) newton: usize,
    pub(super) steps: usize,
}

/// Continues from `(0, 0)` (with `u0` its solution) to the model's $(\alpha, \beta)$.
pub(super) fn continuation(model: &Model<'_>, u0: Vec<f64>) -> Result<Continued> {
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
pub(super) fn fields_at(g: &EvenGrid, u: &[f64], tension: bool, r: f64) -> (f64, f64, f64) {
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
