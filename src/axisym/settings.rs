//! The settings of an axisymmetric run: the forcing, alpha, beta, nu, the radius, the time
//! and the refinement tolerance, with their validation and cost.

use serde::Serialize;

use super::asymptotic::{Asymptotics, CHI1};
use crate::error::{invalid, Result};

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
    pub(super) fn at(&self, r: f64, radius: f64) -> f64 {
        match self {
            Forcing::Bessel { vr } => vr * super::asymptotic::j1(CHI1 * r / radius),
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

    pub(super) fn asymptotics(&self) -> Option<Asymptotics> {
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

/// The smallest time a transient is run to: its Radau steps resolve $d \sim t$ down to
/// here (measured: $d_{\max}$ within $10^{-12}$ of the leading order at $10^{-100}$; the
/// Newton iteration fails at $10^{-150}$).
pub const MIN_TIME: f64 = 1e-100;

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
