//! What a run gives back: the profiles, the report and the solution.

use super::settings::Forcing;
use serde::Serialize;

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
