//! The settings of one design: the grid, the modes, the physics, the method, the limits
//! and the render grid, with their validation.

use crate::error::{invalid, Result};
use crate::model::basis::{validate_lambda_time, Membrane};
use crate::model::patches::PatchGrid;
use crate::problem::constraints::Constraints;
use crate::solvers::constrained::BoundedSettings;
use crate::solvers::solve::Method;

/// The certificate a plain (dimensionless) constrained design asks by default
/// ([`DesignSettings::qp`]): its optimality gap at most this fraction of its squared
/// relative error (a warning says when it is not).
pub(super) const PLAIN_GAP_REL: f64 = 1e-9;

/// How many modes to keep.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Modes {
    /// Converge the Gram matrix and right side to this relative tolerance.
    Auto {
        /// The relative tolerance.
        tolerance: f64,
    },
    /// Exactly $M$ modes in each direction.
    Fixed(usize),
}

impl Default for Modes {
    fn default() -> Self {
        Modes::Auto { tolerance: 1e-6 }
    }
}

impl std::str::FromStr for Modes {
    type Err = crate::error::Error;
    fn from_str(s: &str) -> Result<Modes> {
        if s == "auto" {
            return Ok(Modes::default());
        }
        s.parse::<usize>().map(Modes::Fixed).map_err(|_| {
            invalid(format!(
                "modes must be 'auto' or a positive integer (got '{s}')"
            ))
        })
    }
}

/// Settings of one design.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct DesignSettings {
    /// The patch grid ($D_x \times D_y$).
    pub grid: PatchGrid,
    /// How many modes the problem keeps.
    pub modes: Modes,
    /// $\lambda$, the bending-to-tension ratio (eq. 2.5).
    pub lambda: f64,
    /// Dimensionless time since switch-on; `None` is the steady state.
    pub time: Option<f64>,
    /// The solver (the spectral route by default).
    pub method: Method,
    /// The membrane's sides.
    pub membrane: Membrane,
    /// Render-grid nodes per side; `None` picks $\max(257, 4D+1)$.
    pub render_points: Option<usize>,
    /// Ridge weight for `tikhonov`; `None` picks it from the L-curve.
    pub ridge: Option<f64>,
    /// The hardware's limits (spectral method only); the default constrains nothing.
    pub constraints: Constraints,
    /// Where the target matters (spectral method only); `None` weighs it evenly.
    pub weight: Option<crate::problem::weights::Weight>,
    /// How a constrained design is solved: which routes may answer, the active-set
    /// reduction, the splitting route's time budget and the certificate asked (here its
    /// `gap_rel` is $10^{-9}$ by default: the gap at most that share of the squared relative
    /// error; a warning says when it is not met).
    pub qp: BoundedSettings,
}

impl Default for DesignSettings {
    fn default() -> Self {
        DesignSettings {
            grid: PatchGrid::square(28),
            modes: Modes::default(),
            lambda: 0.0,
            time: None,
            method: Method::Spectral,
            membrane: Membrane::default(),
            render_points: None,
            ridge: None,
            constraints: Constraints::default(),
            weight: None,
            qp: BoundedSettings::default().gap_rel(PLAIN_GAP_REL),
        }
    }
}

impl DesignSettings {
    /// Checks every setting; each failure is one clear message.
    pub fn validate(&self) -> Result<()> {
        self.grid.validate()?;
        self.membrane.validate()?;
        self.qp.validate()?;
        if self.constraints.is_empty() && self.qp != DesignSettings::default().qp {
            return Err(invalid(
                "the QP settings (full_qp, qp_route, time_budget) apply to a constrained design: give a limit (amplitude_max, neighbour_max, ...)",
            ));
        }
        validate_lambda_time(self.lambda, self.time)?;
        if self.time == Some(0.0) {
            return Err(invalid(
                "time must be positive for a design: at t = 0 no patch has moved the sheet",
            ));
        }
        let dmax = self.grid.nx.max(self.grid.ny);
        match self.modes {
            Modes::Fixed(m) if m < dmax => {
                return Err(invalid(format!(
                    "modes ({m}) must be at least the resolution ({dmax}): fewer modes cannot tell the patches apart"
                )))
            }
            Modes::Auto { tolerance } if !(tolerance > 0.0 && tolerance < 1.0) => {
                return Err(invalid(format!(
                    "mode tolerance must lie in (0, 1) (got {tolerance})"
                )))
            }
            _ => {}
        }
        if let Some(mu) = self.ridge {
            if !(mu.is_finite() && mu > 0.0) {
                return Err(invalid(format!(
                    "ridge must be finite and positive (got {mu})"
                )));
            }
            if self.method != Method::Tikhonov {
                return Err(invalid(format!(
                    "a ridge is the weight of the tikhonov method; method {} would ignore it",
                    self.method.name()
                )));
            }
        }
        self.constraints.validate(&self.grid)?;
        if (!self.constraints.is_empty() || self.weight.is_some())
            && self.method != Method::Spectral
        {
            return Err(invalid(format!(
                "constraints and weights are solved on the spectral operator: drop --method {} (or use spectral)",
                self.method.name()
            )));
        }
        if let Some(n) = self.render_points {
            if n < 2 {
                return Err(invalid("the render grid needs at least 2 points per side"));
            }
        }
        Ok(())
    }

    /// The render grid: `render_points` when given, else 4 points per patch, at least 257
    /// and at most [`RENDER_NODES_MAX`] per side (nodes on the edges). The pictures need no
    /// more, and the extremes are found on the modal series, not on the nodes.
    pub fn render_nodes(&self) -> usize {
        self.render_points
            .unwrap_or_else(|| default_render_nodes(self.grid))
    }
}

/// The largest default render grid per side: a picture a screen shows whole, and a
/// `deformation.npy` of 34 MB. A finer grid is asked for with `render_points`
/// (`--render N`).
pub const RENDER_NODES_MAX: usize = 2049;

/// The default render grid of a patch grid (see [`DesignSettings::render_nodes`]).
pub(crate) fn default_render_nodes(grid: PatchGrid) -> usize {
    (4 * grid.nx.max(grid.ny) + 1).clamp(257, RENDER_NODES_MAX)
}

/// The largest grid that seeds the search for the extremes: 4 nodes a patch up to
/// D = 1024 (134 MB while it lives), so that the search starts in the right basins.
pub const SEED_NODES_MAX: usize = 4097;

/// Nodes a side of the grid that seeds
/// [`design_extremes`](super::core::design_extremes): 4 a patch, 257 to
/// [`SEED_NODES_MAX`].
pub(crate) fn seed_nodes(grid: PatchGrid) -> usize {
    (4 * grid.nx.max(grid.ny) + 1).clamp(257, SEED_NODES_MAX)
}
