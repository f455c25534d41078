//! What a design gives back: the amplitudes, the deformation and the report
//! (`report.json`).

use super::electrodes;
use serde::{Serialize, Serializer};

use crate::model::basis::{Membrane, ModalBasis};
use crate::model::field::{GridField, ModalField};
use crate::model::patches::PatchGrid;
use crate::solvers::constrained::ConstraintReport;

/// $D$ for a square grid, $[D_x, D_y]$ otherwise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Resolution(pub PatchGrid);

impl Serialize for Resolution {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        if self.0.nx == self.0.ny {
            s.serialize_u64(self.0.nx as u64)
        } else {
            [self.0.nx, self.0.ny].serialize(s)
        }
    }
}

/// Wall-clock milliseconds per stage.
#[derive(Clone, Debug, Default, Serialize)]
#[non_exhaustive]
pub struct Timings {
    /// Target coefficients and the choice of modes.
    pub target: f64,
    /// Gram matrix and right side.
    pub gram: f64,
    /// The solve of the normal equations (ms).
    pub solve: f64,
    /// Deformation, error and render grid.
    pub evaluate: f64,
    /// The whole design (ms).
    pub total: f64,
}

/// The numbers a user needs from one design (written as `report.json`).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct DesignReport {
    /// Version, command line and input files (SHA-256) of the run.
    #[serde(flatten)]
    pub provenance: crate::provenance::Provenance,
    /// The patch grid designed.
    pub resolution: Resolution,
    /// The electrodes' width over the pitch, per axis (absent at full fill).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fill: Option<crate::model::patches::Fill>,
    /// With gaps along x: the row-constant classes, held at zero or shrunk to the least
    /// within $10^{-3}$ of the optimum, their relative eigenvalue and what fitting them
    /// fully would gain (spectral route).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub near_gauge: Option<crate::problem::spectral::NearGauge>,
    /// Modes of the Gram matrix and right side.
    pub modes: usize,
    /// Modes the deformation, error and extremes were evaluated with (>= `modes`).
    pub evaluation_modes: usize,
    /// Whether the mode count was chosen automatically.
    pub modes_auto: bool,
    /// Relative tolerance of `auto` (null for fixed modes).
    pub mode_tolerance: Option<f64>,
    /// Bound on the relative trace-norm truncation error of the Gram matrix.
    pub gram_tail: Option<f64>,
    /// Bound on the relative truncation error of the right side.
    pub rhs_tail: Option<f64>,
    /// Spectral `auto` only: the relative change of `rel_l2_error` from $M/2$ to $M$ modes
    /// (the a-posteriori check; above the tolerance only with a warning).
    pub error_change: Option<f64>,
    /// $\lambda$ of the design.
    pub lambda: f64,
    /// Dimensionless time of the design; null at steady state.
    pub time: Option<f64>,
    /// The membrane's side lengths (read back by `forward --design`).
    pub membrane: Membrane,
    /// The solver that ran (its CLI name).
    pub method: &'static str,
    /// What was designed for (`image WxH` or `bump`).
    pub target: String,
    /// $\\|\sum a_i d_i - d\\| / \\|d\\|$.
    pub rel_l2_error: f64,
    /// Max and min of the reconstructed deformation on its modal series, refined from the
    /// best nodes of a grid of 4 a patch (fewer past D = 1024, with a warning; the keys `deformation_max`/`deformation_min`, as in the
    /// scene and forward reports).
    #[serde(rename = "deformation_max")]
    pub max: f64,
    #[serde(rename = "deformation_min")]
    /// Smallest deformation on the modal series.
    pub min: f64,
    /// Where the deformation is largest, $[x, y]$ on the membrane.
    pub deformation_max_at: [f64; 2],
    /// Where the deformation is smallest.
    pub deformation_min_at: [f64; 2],
    /// Render grid points per side.
    pub render_points: usize,
    /// $\\|d - d_M\\|/\\|t\\|$: the part of the design's deformation in the evaluation modes
    /// beyond the $M$ the solve used (0 for fixed modes, where the two are the same).
    pub unseen_deformation: f64,
    /// Smallest patch amplitude.
    pub amplitude_min: f64,
    /// Largest patch amplitude.
    pub amplitude_max: f64,
    /// $\\|a\\|\_2$ over the patches.
    pub amplitude_norm: f64,
    /// Numerical rank the solver used; the exact rank is `gauge_free_dim`.
    pub rank: usize,
    /// $D_xD_y - D_x$: the directions the design can use (one gauge direction per x-row).
    pub gauge_free_dim: usize,
    /// An estimate of the condition number of the system the method solved.
    pub condition_estimate: Option<f64>,
    /// $\\|Ax-b\\|/(\\|A\\|\\|x\\|+\\|b\\|)$ of the solved system: rounding-sized when all is well.
    pub residual_check: Option<f64>,
    /// The ridge weight $\mu$ (tikhonov).
    pub ridge: Option<f64>,
    /// The constrained solve, when the design has constraints: route, status, what binds.
    pub constraints: Option<ConstraintReport>,
    /// The error of the same design without its constraints and weight.
    pub unconstrained_rel_l2_error: Option<f64>,
    /// The weighted objective, when the design has a weight.
    pub weighted: Option<crate::problem::weights::WeightedReport>,
    /// The method broke down and produced no design (the amplitudes are zero).
    pub failed: bool,
    /// What the design noticed: fallbacks, lost accuracy, unsettled modes.
    pub warnings: Vec<String>,
    /// Where the time went (ms).
    pub timings_ms: Timings,
    /// What the run was estimated to need before it started (peak bytes, seconds), to
    /// set beside `timings_ms`.
    #[serde(default)]
    pub estimate: crate::resources::Estimate,
}

/// A finished design: amplitudes, deformation and report.
#[derive(Clone, Debug)]
pub struct Design {
    /// The patch grid.
    pub grid: PatchGrid,
    /// Amplitude of patch $(p, q)$ at index $qD_x + p$ ($q = 0$ the bottom row).
    pub amplitudes: Vec<f64>,
    /// The reconstructed deformation $\sum_i a_i d_i$.
    pub deformation: ModalField,
    /// The basis of `deformation` (its `evaluation_modes`).
    pub basis: ModalBasis,
    /// The deformation on the render grid.
    pub rendered: GridField,
    /// The numbers of the design (`report.json`).
    pub report: DesignReport,
}

impl Design {
    /// Amplitude of the patch in column `p` (x) and row `q` (y, from the bottom).
    pub fn amplitude(&self, p: usize, q: usize) -> f64 {
        self.amplitudes[q * self.grid.nx + p]
    }

    /// `amplitudes.csv`: one line per patch row, top row first, smallest x first.
    pub fn amplitudes_csv(&self) -> String {
        grid_csv(&self.grid, &self.amplitudes)
    }

    /// Every electrode (`electrodes.csv`): centres in membrane units, amplitudes (unit `1`)
    /// and the limit that holds each.
    pub fn electrodes(&self) -> Vec<electrodes::Electrode> {
        let m = self.deformation.membrane;
        electrodes::electrodes(
            &self.grid,
            (m.length, m.width),
            &self.amplitudes,
            "1",
            self.patch_status(),
        )
    }

    /// `electrodes.csv` of [`Design::electrodes`], built without the list.
    pub fn electrodes_csv(&self) -> String {
        let m = self.deformation.membrane;
        electrodes::electrodes_csv_of(
            electrodes::each_electrode(
                &self.grid,
                (m.length, m.width),
                &self.amplitudes,
                "1",
                self.patch_status(),
            ),
            self.grid.len(),
        )
    }

    pub(crate) fn patch_status(&self) -> &[crate::problem::constraints::PatchStatus] {
        self.report
            .constraints
            .as_ref()
            .map_or(&[][..], |c| &c.patch_status[..])
    }
}

/// Values per patch (index $qD_x+p$) as CSV laid out like the image: top row first.
pub(crate) fn grid_csv(grid: &PatchGrid, values: &[f64]) -> String {
    // shortest representation that reads back to the same double (ryu)
    // up to 24 characters a number, and its comma or newline
    let mut out = String::with_capacity(grid.len() * 25);
    let mut buf = ryu::Buffer::new();
    for q in (0..grid.ny).rev() {
        for p in 0..grid.nx {
            if p > 0 {
                out.push(',');
            }
            out.push_str(electrodes::number(&mut buf, values[q * grid.nx + p]));
        }
        out.push('\n');
    }
    out
}
