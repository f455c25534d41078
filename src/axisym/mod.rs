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
mod model;
pub mod radau;
mod report;
mod settings;
mod steady;
mod transient;

pub use self::report::{AxisymReport, AxisymSolution, Profiles};
pub use self::settings::MIN_TIME;
pub use self::settings::{AxisymSettings, Forcing};
pub use self::steady::{solve_steady, sweep_alpha};
pub use self::transient::solve_transient;

/// The steady state, or the transient from rest to `settings.time` when it has one (what
/// `eoshape axisym` and `eoshape.axisym` run).
pub fn solve_axisym(settings: &AxisymSettings) -> crate::error::Result<AxisymSolution> {
    match settings.time {
        None => solve_steady(settings),
        Some(_) => solve_transient(settings, &[]).map(|(s, _)| s),
    }
}

#[cfg(test)]
mod tests {
    use super::cheb::EvenGrid;
    use super::model::forcing_on;
    use super::model::Model;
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
    use super::cheb::EvenGrid;
    use super::model::forcing_on;
    use super::model::Model;
    use super::radau::Dae;
    use super::*;
    use faer::linalg::solvers::Solve;
    use faer::Mat;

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
