//! The least-squares inverse design of §5: patch amplitudes that best reproduce a target.
//!
//! Minimise $\\|\sum_i a_i d_i - d\\|^2 = a^\top A a - 2a^\top b + c$ (eqs. 5.1–5.2) over the
//! $D_xD_y$ amplitudes; $A a = b$ (eq. 5.3) is assembled in modal space
//! ([`crate::problem::gram`]) and solved with the gauge removed exactly ([`crate::solvers::solve`]).
//!
//! The reported error is exact up to the mode truncation: with $r_{mn}$ the modal
//! residual of the design over the evaluation modes ($M_e \ge M$, the block the
//! convergence bounds were taken on) and $t$ the target,
//! $$\\|\textstyle\sum_i a_i d_i - t\\|^2 = \tfrac{l_xl_y}{4}\sum_{m,n\le M_e} r_{mn}^2 + \big(\\|t\\|^2 - \tfrac{l_xl_y}{4}\sum_{m,n\le M_e}t_{mn}^2\big),$$
//! where $\\|t\\|^2$ is the target's own (pixel or closed-form) norm, so no quadrature and no
//! cancellation between $a^\top A a$ and $c$.

pub(crate) mod bounded;
pub(crate) mod electrodes;
pub(crate) mod gate;
pub(crate) mod scene;
pub(crate) mod scene_sequence;
pub(crate) mod sensitivity;
pub(crate) mod sequence;

use crate::stopwatch::Stopwatch;
use faer::Mat;
use serde::{Serialize, Serializer};

use crate::error::{invalid, Result};
use crate::model::basis::{validate_lambda_time, Membrane, ModalBasis};
use crate::model::field::{GridField, ModalField};
use crate::model::patches::PatchGrid;
use crate::problem::constraints::Constraints;
use crate::problem::gram::{auto_modes, target_tail_sq, ModalBlock, Setup};
use crate::solvers::constrained::{BoundedSettings, ConstraintReport};
use crate::solvers::methods::solve_design;
use crate::solvers::solve::Method;
use crate::target::Target;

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

/// Nodes a side of the grid that seeds [`design_extremes`]: 4 a patch, 257 to
/// [`SEED_NODES_MAX`].
pub(crate) fn seed_nodes(grid: PatchGrid) -> usize {
    (4 * grid.nx.max(grid.ny) + 1).clamp(257, SEED_NODES_MAX)
}

/// The extremes of a design's deformation on its modal series
/// ([`ModalField::extremes`]), seeded from `rendered` when it has 4 nodes a patch, else
/// from a grid that has (evaluated for the search and dropped). Past D = 1024 the seed
/// is coarser, and the warning says so: seeded from 2 nodes a patch, the step channel's
/// maxima came out up to 1.6 % low for D up to 512 (from 4, 8 and 16 they agree to 9
/// digits); at D = 4000 seeds of 0.5 and 1 node a patch gave 1.03 and 1.24.
pub(crate) fn design_extremes(
    field: &ModalField,
    rendered: &GridField,
    grid: PatchGrid,
) -> (crate::model::field::Extremes, Option<String>) {
    let n = seed_nodes(grid);
    let extremes = if n > rendered.nx.min(rendered.ny) {
        field.extremes(&field.evaluate(n, n))
    } else {
        field.extremes(rendered)
    };
    let dmax = grid.nx.max(grid.ny);
    let per_patch = (rendered.nx.max(n) - 1) as f64 / dmax as f64;
    let warning = (per_patch < 4.0).then(|| {
        format!(
            "the extremes were sought from {per_patch:.1} grid nodes a patch (fewer than 4): a higher maximum between them may be missed (the step channel's at D = 4000 came out 1.03 from 0.5 nodes a patch and 1.24 from 1)"
        )
    });
    (extremes, warning)
}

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

/// Picks the modes and computes the target's coefficients (stage 1 of a design).
pub(crate) fn setup(target: &Target, settings: &DesignSettings) -> Result<Setup> {
    settings.validate()?;
    let grid = settings.grid;
    let membrane = settings.membrane;
    let norm_sq = target_norm_sq(target, &membrane)?;
    let basis_for = |m: usize| ModalBasis::square(membrane, m, settings.lambda, settings.time);
    let (far, mode_tol, gram_tail, rhs_tail, m) = match settings.modes {
        Modes::Fixed(m) => (
            ModalBlock::new(&grid, basis_for(m), target),
            None,
            None,
            None,
            m,
        ),
        Modes::Auto { tolerance } => {
            let (choice, far) =
                auto_modes(&grid, &basis_for(grid.nx.max(grid.ny)), target, tolerance)?;
            (
                far,
                Some(tolerance),
                Some(choice.gram_tail),
                Some(choice.rhs_tail),
                choice.modes,
            )
        }
    };
    let block = if far.basis.modes_x == m {
        far.clone()
    } else {
        far.restrict(m)
    };
    Ok(Setup {
        grid,
        membrane,
        far,
        block,
        norm_sq,
        mode_tol,
        gram_tail,
        rhs_tail,
    })
}

/// A design's deformation, evaluated on the far block.
pub(crate) struct Evaluation {
    pub deformation: ModalField,
    pub rel_l2_error: f64,
    pub unseen_deformation: f64,
    pub rendered: GridField,
}

/// The deformation of amplitudes `amp` (index $qD_x+p$), its exact error against the
/// target and its values on an `n` x `n` render grid.
///
/// The deformation is evaluated on the (larger) block the convergence bounds used, so
/// the error and extremes include the design's own modal tail beyond the solve's M.
pub(crate) fn evaluate(setup: &Setup, amp: &[f64], n: usize) -> Evaluation {
    let (grid, far, m) = (&setup.grid, &setup.far, setup.block.basis.modes_x);
    let parseval = setup.membrane.parseval();
    let amat = Mat::from_fn(grid.nx, grid.ny, |p, qq| amp[qq * grid.nx + p]);
    let mut dcoef = &far.x * &amat * far.y.transpose();
    let (mut resid, mut unseen) = (0.0, 0.0);
    for j in 0..dcoef.ncols() {
        for i in 0..dcoef.nrows() {
            dcoef[(i, j)] *= far.s[(i, j)];
            resid += (dcoef[(i, j)] - far.t[(i, j)]).powi(2);
            if i >= m || j >= m {
                unseen += dcoef[(i, j)].powi(2);
            }
        }
    }
    let tail = target_tail_sq(&far.t, parseval, setup.norm_sq, far.basis.modes_x);
    let deformation = ModalField {
        membrane: setup.membrane,
        coeffs: dcoef,
    };
    let rendered = deformation.evaluate(n, n);
    Evaluation {
        rel_l2_error: ((parseval * resid + tail) / setup.norm_sq).sqrt(),
        unseen_deformation: (parseval * unseen / setup.norm_sq).sqrt(),
        deformation,
        rendered,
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

/// What either route (dense or spectral) hands to the report.
struct Core {
    setup_modes: usize,
    evaluation_modes: usize,
    mode_tol: Option<f64>,
    gram_tail: Option<f64>,
    rhs_tail: Option<f64>,
    error_change: Option<f64>,
    amplitudes: Vec<f64>,
    ev: Evaluation,
    basis: ModalBasis,
    rank: usize,
    condition: Option<f64>,
    residual: Option<f64>,
    ridge: Option<f64>,
    constraints: Option<ConstraintReport>,
    unconstrained_rel_l2_error: Option<f64>,
    weighted: Option<crate::problem::weights::WeightedReport>,
    near_gauge: Option<crate::problem::spectral::NearGauge>,
    failed: bool,
    warnings: Vec<String>,
    timings: Timings,
}

/// Peak bytes a design of `target` needs at grid `grid` (an estimate that errs high):
/// the modal arrays, the route's matrices, the image transform and the render grid.
pub(crate) fn design_bytes(target: &Target, settings: &DesignSettings, grid: PatchGrid) -> f64 {
    let dmax = grid.nx.max(grid.ny);
    let m = match settings.modes {
        Modes::Fixed(m) => m,
        Modes::Auto { .. } => 2 * dmax,
    } as f64;
    let render = {
        let mut s = settings.clone();
        s.grid = grid;
        let n = s.render_nodes().max(seed_nodes(grid)) as f64;
        8.0 * 3.0 * n * n
    };
    let (w, h) = match target {
        Target::Image(img) => (img.width() as f64, img.height() as f64),
        Target::Bump => (0.0, 0.0),
    };
    // the target's pixels stay held the whole design (and while its folder is written)
    let held = target_bytes(target);
    let n = grid.len() as f64;
    let nr = grid.gauge_free_dim() as f64;
    let (dx, dy) = (grid.nx as f64, grid.ny as f64);
    let modal = 8.0 * (4.0 * m * m + 2.0 * m * (dx + dy));
    match settings.method {
        Method::Spectral => {
            let table = if w > 0.0 {
                let cap = table_modes(&grid, settings.modes);
                crate::target::CoefficientTable::bytes_for(w as usize, h as usize, cap)
            } else {
                0.0
            };
            // a weighted design transforms w t once more, on the target's pixels (the
            // weight's for the bump); its node buffers are checked where they are made
            let weighted = match &settings.weight {
                None => 0.0,
                Some(wt) => {
                    let (pw, ph) = if w > 0.0 {
                        (w as usize, h as usize)
                    } else {
                        (wt.width, wt.height)
                    };
                    let cap = table_modes(&grid, settings.modes);
                    crate::target::CoefficientTable::bytes_for(pw, ph, cap)
                }
            };
            crate::problem::spectral::bytes_for(&grid, m as usize)
                + table
                + weighted
                + render
                + held
        }
        method => {
            // the dense image coefficients: V S^x (h x M) from strips of V
            let pixels = 8.0 * ((w * h).min(f64::from(1u32 << 18)) + h * m + w * m);
            // measured peaks (getrusage, D = 32 and 48): the eigen-decomposition of the
            // threshold and ridge routes holds about seven n x n arrays at once (A, its
            // eigenvectors and faer's workspace), the QR of the orthogonal route 2.3 times
            // its M^2 x n responses (2.7 taken: two of them side by side in a study)
            let system = match method {
                Method::Gauge => 8.0 * (nr * nr + 2.0 * m * dy * dy + m * m * nr / dy.max(1.0)),
                Method::Orthogonal => 8.0 * 2.7 * m * m * nr,
                Method::EigThreshold | Method::Tikhonov => 8.0 * 7.0 * n * n,
                _ => 8.0 * 3.0 * n * n,
            };
            modal + pixels + system + render + held
        }
    }
}

/// Bytes the target's pixels are held in (0 for the bump).
pub(crate) fn target_bytes(target: &Target) -> f64 {
    match target {
        Target::Image(img) => img.bytes() as f64,
        Target::Bump => 0.0,
    }
}

/// Seconds a design of `target` at grid `grid` is estimated to take
/// ([`crate::resources::cost`]): the target's transforms, the route's assembly and
/// factorisation, the weighted iterations and the constrained route.
pub(crate) fn design_seconds(target: &Target, settings: &DesignSettings, grid: PatchGrid) -> f64 {
    use crate::resources::cost;
    let dmax = grid.nx.max(grid.ny) as f64;
    let m = match settings.modes {
        Modes::Fixed(m) => m as f64,
        Modes::Auto { .. } => 2.0 * dmax,
    };
    let n = grid.len() as f64;
    let nr = grid.gauge_free_dim() as f64;
    let (w, h) = match target {
        Target::Image(img) => (img.width() as f64, img.height() as f64),
        Target::Bump => (0.0, 0.0),
    };
    let core = match settings.method {
        Method::Spectral => {
            let cap = table_modes(&grid, settings.modes) as f64;
            let table = if w > 0.0 {
                cost::transforms(w, h) + cost::transforms(h, w.min(cap) + 1.0)
            } else {
                0.0
            };
            // the mode choice's problems: a few passes over at most (32 D)^2 modes
            let modes = match settings.modes {
                Modes::Fixed(m) => m as f64,
                Modes::Auto { .. } => (32.0 * dmax).min(cap),
            };
            let weighted = if settings.weight.is_none() {
                0.0
            } else {
                // CG on the 4 D-mode model, two products on all modes (about 16 D of
                // them for an image): four passes of row transforms on nodes about 1.1
                // times the modes, per product
                let gm = 1.1 * modes.min(4.0 * dmax);
                let gf = 1.1 * modes.min(16.0 * dmax);
                60.0 * cost::transforms(gm, 4.0 * gm) + 2.0 * cost::transforms(gf, 4.0 * gf)
            };
            table + 8e-9 * modes * modes + weighted
        }
        method => {
            let coefficients = (h * w * m + h * m * m) / 8e9;
            coefficients
                + match method {
                    Method::Gauge => cost::gram(nr, m) + cost::cholesky(nr),
                    Method::Normal => cost::gram(n, m) + cost::cholesky(n),
                    Method::Orthogonal => cost::qr(m * m, nr),
                    _ => cost::gram(n, m) + cost::eigen(n),
                }
        }
    };
    let box_only = settings.constraints.neighbour_max.is_none()
        && settings.constraints.budget_l1.is_none()
        && settings.constraints.budget_l2.is_none();
    let constrained = if settings.constraints.is_empty() {
        0.0
    } else if settings.weight.is_some() {
        // one product on the model: four passes of row transforms on its nodes, as above
        let modes = match settings.modes {
            Modes::Fixed(m) => m as f64,
            Modes::Auto { .. } => (32.0 * dmax).min(table_modes(&grid, settings.modes) as f64),
        };
        let gm = 1.1 * modes.min(4.0 * dmax);
        let product = cost::transforms(gm, 4.0 * gm);
        crate::solvers::constrained::weighted_route_seconds(
            grid.len(),
            box_only,
            settings.constraints.budget_l1.is_some() || settings.constraints.budget_l2.is_some(),
            product,
        )
    } else {
        crate::solvers::constrained::route_seconds(
            grid.len(),
            box_only,
            settings.constraints.budget_l1.is_none() || settings.constraints.budget_l2.is_none(),
            settings.constraints.budget_l1.is_some() || settings.constraints.budget_l2.is_some(),
        )
    };
    core + constrained
}

/// The estimate of a design: [`design_bytes`] and [`design_seconds`].
pub(crate) fn design_estimate(
    target: &Target,
    settings: &DesignSettings,
    grid: PatchGrid,
) -> crate::resources::Estimate {
    crate::resources::Estimate {
        bytes: design_bytes(target, settings, grid),
        seconds: design_seconds(target, settings, grid),
    }
}

/// The most modes a spectral design with this mode choice reads of its target: what its
/// coefficient table is built for.
pub(crate) fn table_modes(grid: &PatchGrid, modes: Modes) -> usize {
    match modes {
        Modes::Fixed(m) => m,
        Modes::Auto { .. } => crate::problem::spectral::max_auto_modes(grid),
    }
}

/// Refuses a design whose memory or time estimate passes what the machine has or the
/// time limit allows; returns the estimate.
pub(crate) fn check_resources(
    target: &Target,
    settings: &DesignSettings,
) -> Result<crate::resources::Estimate> {
    let route = format!("a {} design", settings.method.name());
    if let Modes::Fixed(m) = settings.modes {
        // the mode count alone may be what does not fit: name it
        crate::resources::ensure_within(
            "modes",
            m,
            &|mm| {
                let mut s = settings.clone();
                s.modes = Modes::Fixed(mm);
                design_estimate(target, &s, settings.grid)
            },
            &route,
        )?;
    }
    let (nx, ny) = (settings.grid.nx, settings.grid.ny);
    let scaled =
        |d: usize| PatchGrid::new(d, (d * ny).div_ceil(nx).max(1)).with_fill(settings.grid.fill);
    crate::resources::ensure_within(
        "resolution",
        nx,
        &|d| design_estimate(target, settings, scaled(d)),
        &route,
    )?;
    Ok(design_estimate(target, settings, settings.grid))
}

/// $\\|t\\|^2$, refusing a blank target.
pub(crate) fn target_norm_sq(target: &Target, membrane: &Membrane) -> Result<f64> {
    let norm_sq = target.norm_sq(membrane);
    if norm_sq.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return Err(invalid(
            "the target is blank (zero everywhere): nothing to design",
        ));
    }
    Ok(norm_sq)
}

/// The dense route: modes, Gram matrix (or square-root factor), solve, far-block evaluation.
fn dense_core(target: &Target, settings: &DesignSettings) -> Result<Core> {
    let t0 = Stopwatch::start();
    let su = setup(target, settings)?;
    let t_target = t0.ms();
    let t1 = Stopwatch::start();
    let out = solve_design(&su, settings.method, settings.ridge)?;
    let t_gram = out.assembly_ms;
    let t_solve = t1.ms() - t_gram;
    let t3 = Stopwatch::start();
    let ev = evaluate(&su, &out.amplitudes, settings.render_nodes());
    let t_eval = t3.ms();
    Ok(Core {
        setup_modes: su.block.basis.modes_x,
        evaluation_modes: su.far.basis.modes_x,
        mode_tol: su.mode_tol,
        gram_tail: su.gram_tail,
        rhs_tail: su.rhs_tail,
        error_change: None,
        amplitudes: out.amplitudes,
        ev,
        basis: su.far.basis,
        rank: out.rank,
        condition: out.condition,
        residual: out.residual,
        ridge: out.ridge,
        constraints: None,
        unconstrained_rel_l2_error: None,
        weighted: None,
        near_gauge: None,
        failed: out.failed,
        warnings: out.warnings,
        timings: Timings {
            target: t_target,
            gram: t_gram,
            solve: t_solve,
            evaluate: t_eval,
            total: 0.0,
        },
    })
}

/// The spectral problem at the modes `settings` asks (fixed, or chosen to the tolerance
/// by [`crate::problem::spectral::auto_problem`]) and its unconstrained solve.
struct Chosen<'t> {
    problem: crate::problem::spectral::SpectralProblem<'t>,
    ahat: Vec<f64>,
    error_sq: f64,
    mode_tol: Option<f64>,
    gram_tail: Option<f64>,
    rhs_tail: Option<f64>,
    error_change: Option<f64>,
}

/// [`Chosen`] for `settings` from the image's `table`; a warning when the error had not
/// settled to the tolerance goes to `early_warnings`.
fn choose_modes<'t>(
    settings: &DesignSettings,
    table: &'t crate::target::CoefficientTable,
    norm_sq: f64,
    early_warnings: &mut Vec<String>,
) -> Result<Chosen<'t>> {
    use crate::problem::spectral::{auto_problem, bytes_for, SpectralProblem};
    let grid = settings.grid;
    let membrane = settings.membrane;
    let basis_for = |m: usize| ModalBasis::square(membrane, m, settings.lambda, settings.time);
    let check = |m: usize| {
        crate::resources::ensure_fits(
            "modes",
            m,
            &|mm| bytes_for(&grid, mm),
            "the spectral design",
        )
    };
    Ok(match settings.modes {
        Modes::Fixed(m) => {
            check(m)?;
            let p = SpectralProblem::new(&grid, &basis_for(m), table.reader(m, m)?);
            let ahat = p.solve();
            let e = p.error_sq(&ahat, norm_sq);
            Chosen {
                problem: p,
                ahat,
                error_sq: e,
                mode_tol: None,
                gram_tail: None,
                rhs_tail: None,
                error_change: None,
            }
        }
        Modes::Auto { tolerance } => {
            let c = auto_problem(
                &grid,
                &basis_for(2 * grid.nx.max(grid.ny)),
                table,
                norm_sq,
                tolerance,
                &check,
            )?;
            if c.error_change > tolerance {
                early_warnings.push(format!(
                        "spectral: the error moved by {:.1e} (relative) from M = {} to {} modes, more than the tolerance {tolerance:.0e}; the reported error (at M = {}) is settled to about that or better (tail bounds first held at M = {}); pass a larger --modes to check",
                        c.error_change,
                        c.problem.basis.modes_x / 2,
                        c.problem.basis.modes_x,
                        c.problem.basis.modes_x,
                        c.bound_modes
                    ));
            }
            Chosen {
                problem: c.problem,
                ahat: c.ahat,
                error_sq: c.error_sq,
                mode_tol: Some(tolerance),
                gram_tail: Some(c.gram_tail),
                rhs_tail: Some(c.rhs_tail),
                error_change: Some(c.error_change),
            }
        }
    })
}

/// The amplitudes of a spectral design from its unconstrained solve `ahat`: that solve (its
/// row constants fitted where that lowers the error), or with constraints or a weight the
/// constrained or weighted route's.
struct Solved {
    amplitudes: Vec<f64>,
    ahat: Vec<f64>,
    error_sq: f64,
    constraints: Option<ConstraintReport>,
    /// The unconstrained design's relative error, when constraints or a weight changed it.
    unconstrained: Option<f64>,
    weighted: Option<crate::problem::weights::WeightedReport>,
    /// The row constants were fitted (the near-gauge report says so).
    fitted_rows: bool,
}

/// [`Solved`] for `settings` from the unconstrained solve in `chosen` (its `ahat` is
/// taken); the solver's warnings go to `early_warnings`.
fn spectral_solve(
    target: &Target,
    settings: &DesignSettings,
    table: &crate::target::CoefficientTable,
    norm_sq: f64,
    chosen: &mut Chosen,
    early_warnings: &mut Vec<String>,
) -> Result<Solved> {
    use crate::model::aliasing::synthesise;
    let problem = &chosen.problem;
    let ahat = std::mem::take(&mut chosen.ahat);
    let error_sq = chosen.error_sq;
    let grid = settings.grid;
    let membrane = settings.membrane;
    Ok(
        if settings.constraints.is_empty() && settings.weight.is_none() {
            let mut ahat = ahat;
            let mut error_sq = error_sq;
            let mut fitted_rows = false;
            if problem.fit_row_constants(
                &mut ahat,
                error_sq,
                crate::problem::spectral::ROW_CONSTANT_TOLERANCE,
            ) {
                fitted_rows = true;
                error_sq = problem.error_sq(&ahat, norm_sq);
            }
            Solved {
                amplitudes: synthesise(&grid, &ahat),
                ahat,
                error_sq,
                constraints: None,
                unconstrained: None,
                weighted: None,
                fitted_rows,
            }
        } else {
            let free = synthesise(&grid, &ahat);
            let (x, report, weighted) = match &settings.weight {
                None => {
                    let op = crate::problem::operator::SpectralQuadratic::new(
                        &grid,
                        &problem.sums,
                        membrane.parseval(),
                        norm_sq,
                        1.0,
                    );
                    let (x, r) = constrained_solve((&op).into(), settings)?;
                    (x, r, None)
                }
                Some(w) => {
                    // the solve over at most 4 D modes (each CG step is two G x G transforms,
                    // G > M); the errors over all M
                    let (m_w, small) = crate::problem::weights::model_problem(problem, table)?;
                    let full = crate::problem::weights::WeightedObjective::new(
                        problem, target, w, &membrane,
                    )?;
                    let model = match &small {
                        Some(sp) => Some(full.model(sp)?),
                        None => None,
                    };
                    let op = model.as_ref().unwrap_or(&full);
                    let (x, r, solved) = if settings.constraints.is_empty() {
                        let mut s = crate::solvers::weighted::solve(&full, model.as_ref())?;
                        (std::mem::take(&mut s.x), None, Some(s))
                    } else {
                        // the constrained route on the solve's modes; errors over all M
                        let (x, r) = constrained_solve(op.into(), settings)?;
                        (x, r, None)
                    };
                    let error_sq = solved
                        .as_ref()
                        .map_or_else(|| full.weighted_error_sq(&x), |s| s.error_sq);
                    let wr = crate::problem::weights::WeightedReport {
                        weighted_rel_l2_error: error_sq.max(0.0).sqrt(),
                        weighted_error_uncertainty: full.error_uncertainty(&x, error_sq),
                        unweighted_design_weighted_error: full
                            .weighted_error_sq(&free)
                            .max(0.0)
                            .sqrt(),
                        iterations: solved.as_ref().map(|s| s.iterations),
                        refinements: solved.as_ref().map(|s| s.refinements),
                        relative_residual: solved.as_ref().map(|s| s.relative_residual),
                        gap_estimate: solved.as_ref().map(|s| s.gap_estimate),
                        solve_modes: m_w,
                        quadrature_nodes: [full.nodes.0, full.nodes.1],
                    };
                    (x, r, Some(wr))
                }
            };
            if report
                .as_ref()
                .is_some_and(|r| r.status == crate::solvers::constrained::QpStatus::AlmostSolved)
            {
                early_warnings.push(
                    "the constrained QP was solved only to clarabel's reduced tolerances".into(),
                );
            }
            early_warnings.extend(
                report
                    .as_ref()
                    .and_then(|r| r.status.limit_warning(r.optimality_gap, r.objective)),
            );
            if let Some(r) = report.as_ref() {
                let asked = settings.qp.gap_rel * r.objective;
                if r.optimality_gap
                    > asked.max(crate::solvers::constrained::GAP_WORTH_A_LINE * r.objective)
                {
                    early_warnings.push(format!(
                    "the constrained design is certified optimal only to {:.1e} in the squared relative error (asked {asked:.1e})",
                    r.optimality_gap
                ));
                }
            }
            early_warnings.extend(report.as_ref().and_then(ConstraintReport::fallback_warning));
            let ahat_c = crate::model::aliasing::analyse(&grid, &x);
            let e = problem.error_sq(&ahat_c, norm_sq);
            let unconstrained = (error_sq / norm_sq).sqrt();
            Solved {
                amplitudes: x,
                ahat: ahat_c,
                error_sq: e,
                constraints: report,
                unconstrained: Some(unconstrained),
                weighted,
                fitted_rows: false,
            }
        },
    )
}

/// The spectral route ([`crate::problem::spectral`]): exact coefficients from one transform of the
/// image, the decoupled solve on the evaluation modes, the error from the same modes.
fn spectral_core(target: &Target, settings: &DesignSettings) -> Result<Core> {
    let grid = settings.grid;
    let membrane = settings.membrane;
    let t0 = Stopwatch::start();
    let norm_sq = target_norm_sq(target, &membrane)?;
    let cap = table_modes(&grid, settings.modes);
    let table = crate::target::CoefficientTable::new(target, &membrane, cap);
    let t_target = t0.ms();
    let t1 = Stopwatch::start();
    let mut early_warnings = vec![];
    let mut chosen = choose_modes(settings, &table, norm_sq, &mut early_warnings)?;
    // the decoupled solve itself ran inside the mode choice; what remains is synthesis
    let t_gram = t1.ms();
    let t2 = Stopwatch::start();
    // the error with the row constants held (gaps: what the near-gauge report prices)
    let held_error_sq = chosen.error_sq;
    let Solved {
        amplitudes,
        ahat,
        error_sq,
        constraints,
        unconstrained,
        weighted,
        fitted_rows,
    } = spectral_solve(
        target,
        settings,
        &table,
        norm_sq,
        &mut chosen,
        &mut early_warnings,
    )?;
    let Chosen {
        problem,
        mode_tol,
        gram_tail,
        rhs_tail,
        error_change,
        ..
    } = chosen;
    let t_solve = t2.ms();
    let t3 = Stopwatch::start();
    let residual = if constraints.is_none() && weighted.is_none() {
        Some(problem.residual_check_with(&amplitudes, Some(&ahat)))
    } else {
        None
    };
    let condition = problem.condition();
    let rank = problem.rank();
    let near_gauge = problem
        .near_gauge(
            (constraints.is_none() && weighted.is_none()).then_some((held_error_sq, norm_sq)),
        )
        .map(|mut ng| {
            if fitted_rows {
                ng.row_constants = crate::problem::spectral::RowConstants::Least;
            }
            ng.row_constant_max = amplitudes
                .chunks(grid.nx)
                .map(|row| (row.iter().sum::<f64>() / grid.nx as f64).abs())
                .fold(0.0, f64::max);
            ng
        });
    let m = problem.basis.modes_x;
    let basis = problem.basis;
    let coeffs = problem.into_deformation(&ahat);
    let deformation = ModalField { membrane, coeffs };
    let n = settings.render_nodes();
    let rendered = deformation.evaluate(n, n);
    let t_eval = t3.ms();
    let mut warnings = early_warnings;
    let dim = grid.gauge_free_dim();
    if rank < dim {
        // a class with a member among the modes but no response has underflowed
        let reachable = grid.nx.saturating_sub(1).min(m) * grid.ny.min(m);
        if rank < reachable {
            warnings.push(format!(
                "spectral: the responses of {} of the {dim} gauge-free directions underflow to zero (lambda = {:e}, time = {}): the sheet cannot be driven there at these settings",
                reachable - rank,
                settings.lambda,
                settings.time.map_or("steady".to_string(), |t| format!("{t:e}"))
            ));
        }
        if reachable < dim {
            warnings.push(format!(
                "spectral: {} of the {dim} gauge-free directions are driven by none of the {m} modes; raise --modes",
                dim - reachable
            ));
        }
    }
    // with gaps the row constants held or shrunk stay within ROW_CONSTANT_TOLERANCE of the
    // optimum: no warning, the near-gauge report says what was done
    if let Some(residual) = residual.filter(|r| crate::solvers::methods::residual_lost(*r)) {
        warnings.push(format!(
            "spectral: the round trip through the patch basis misses by {residual:.1e}: the amplitudes do not reproduce the design"
        ));
    }
    Ok(Core {
        setup_modes: m,
        evaluation_modes: m,
        mode_tol,
        gram_tail,
        rhs_tail,
        error_change,
        amplitudes,
        ev: Evaluation {
            deformation,
            rel_l2_error: (error_sq / norm_sq).sqrt(),
            unseen_deformation: 0.0,
            rendered,
        },
        basis,
        rank,
        condition,
        residual,
        ridge: None,
        constraints,
        unconstrained_rel_l2_error: unconstrained,
        weighted,
        near_gauge,
        failed: false,
        warnings,
        timings: Timings {
            target: t_target,
            gram: t_gram,
            solve: t_solve,
            evaluate: t_eval,
            total: 0.0,
        },
    })
}

/// The slip of the broadest actuation, $f_{Fx} = a\cos(k_xx)\sin(k_yy)$ with $(k_x, k_y)$ the
/// (1, 1) mode, that raises the sheet to the target's peak: $a = \max|t|\,F(1,1)/k_x$ at
/// steady state (eq. 4.3 in the dimensionless form), divided by the mode's switch-on
/// fraction $1 - e^{-F t}$ in time. The natural scale of a design's amplitudes.
pub(crate) fn natural_amplitude(
    peak: f64,
    membrane: &Membrane,
    lambda: f64,
    time: Option<f64>,
) -> f64 {
    let kx = std::f64::consts::PI / membrane.length;
    let ky = std::f64::consts::PI / membrane.width;
    let k2 = kx * kx + ky * ky;
    let rate = k2 * k2 * (lambda * k2 + 1.0);
    let on = time.map_or(1.0, |t| -(-rate * t).exp_m1());
    peak * rate / kx / on.max(f64::MIN_POSITIVE)
}

/// The warnings a careful user wants whatever the route: a target out of reach, and an
/// unconstrained design whose amplitudes dwarf the target's natural scale.
fn plausibility(target: &Target, settings: &DesignSettings, report: &DesignReport) -> Vec<String> {
    let mut w = Vec::new();
    if report.rel_l2_error >= 0.9 {
        w.push(format!(
            "rel_l2_error = {:.3}: the target is essentially out of reach of this design (the sheet barely follows it)",
            report.rel_l2_error
        ));
    }
    // the slip per unit of target height, and the peak below which the amplitudes pass 10^3
    // times the natural scale (a scan that stops at the first pixel above it)
    let per_height = natural_amplitude(1.0, &settings.membrane, settings.lambda, settings.time);
    let largest = report.amplitude_min.abs().max(report.amplitude_max.abs());
    let level = largest / (1e3 * per_height);
    let natural = (settings.constraints.is_empty() && level.is_finite() && !target.exceeds(level))
        .then(|| target.peak_abs() * per_height)
        .filter(|n| *n > 0.0);
    if let Some(natural) = natural {
        w.push(format!(
            "the design asks amplitudes in [{:.3e}, {:.3e}], {:.1e} times the {natural:.3} that the broadest mode needs for the target's peak: a large, nearly cancelling pattern; --amplitude-max bounds it (the report's error then says what the bound costs)",
            report.amplitude_min,
            report.amplitude_max,
            largest / natural
        ));
    }
    w.extend(target.stretch_warning(&settings.membrane));
    w
}

/// The certificate a plain (dimensionless) constrained design asks by default
/// ([`DesignSettings::qp`]): its optimality gap at most this fraction of its squared
/// relative error (a warning says when it is not).
const PLAIN_GAP_REL: f64 = 1e-9;

/// The constrained solve of a plain design (unknowns = amplitudes).
fn constrained_solve(
    op: crate::solvers::constrained::Objective<'_, '_, '_>,
    settings: &DesignSettings,
) -> Result<(Vec<f64>, Option<ConstraintReport>)> {
    let grid = settings.grid;
    let (lo, hi) = settings.constraints.bounds();
    let limits = crate::problem::constraints::Limits::new(
        &grid,
        &settings.constraints,
        1.0,
        "",
        lo,
        hi,
        &[],
        false,
    )?;
    let sol = crate::solvers::constrained::solve(
        op,
        &limits,
        crate::solvers::constrained::SolveOptions {
            gap_rel: settings.qp.gap_rel,
            active_set: settings.qp.active_set,
            choice: settings.qp.route,
            time_budget: std::time::Duration::from_secs_f64(settings.qp.time_budget_s),
        },
    )?;
    Ok((sol.x, Some(sol.report)))
}

/// Designs patch amplitudes for `target`.
///
/// ```
/// use eoshape::{design, DesignSettings, PatchGrid, Target};
/// let settings = DesignSettings::default().grid(PatchGrid::square(8));
/// let d = design(&Target::Bump, &settings).unwrap();
/// assert!(d.report.rel_l2_error < 0.1);
/// ```
pub fn design(target: &Target, settings: &DesignSettings) -> Result<Design> {
    target.validate()?;
    let start = Stopwatch::start();
    settings.validate()?;
    let estimate = check_resources(target, settings)?;
    let grid = settings.grid;
    let mut core = match settings.method {
        Method::Spectral => spectral_core(target, settings)?,
        _ => dense_core(target, settings)?,
    };
    let amp = core.amplitudes;
    let ev = core.ev;
    let worst = amp.iter().copied().find(|v| !v.is_finite()).unwrap_or(0.0);
    let worst_d = (ev.rendered.values.iter().copied())
        .find(|v| !v.is_finite())
        .unwrap_or(0.0);
    crate::error::ensure_finite(
        "the design",
        &format!(
            "lambda = {:e} and time = {} put the modal rates or the amplitudes beyond double precision",
            settings.lambda,
            settings
                .time
                .map_or("steady".to_string(), |t| format!("{t:e}"))
        ),
        &[
            ("an amplitude", worst),
            ("rel_l2_error", ev.rel_l2_error),
            ("the deformation", worst_d),
        ],
    )?;
    let t_extremes = Stopwatch::start();
    let (extremes, coarse) = design_extremes(&ev.deformation, &ev.rendered, grid);
    core.warnings.extend(coarse);
    core.timings.evaluate += t_extremes.ms();
    core.timings.total = start.ms();
    let mut report = DesignReport {
        provenance: crate::provenance::Provenance::default(),
        resolution: Resolution(grid),
        fill: (!grid.fill.is_full()).then_some(grid.fill),
        near_gauge: core.near_gauge,
        modes: core.setup_modes,
        evaluation_modes: core.evaluation_modes,
        modes_auto: matches!(settings.modes, Modes::Auto { .. }),
        mode_tolerance: core.mode_tol,
        gram_tail: core.gram_tail,
        rhs_tail: core.rhs_tail,
        error_change: core.error_change,
        lambda: settings.lambda,
        time: settings.time,
        membrane: settings.membrane,
        method: settings.method.name(),
        target: target.describe(),
        rel_l2_error: ev.rel_l2_error,
        max: extremes.max.value,
        min: extremes.min.value,
        deformation_max_at: [extremes.max.x, extremes.max.y],
        deformation_min_at: [extremes.min.x, extremes.min.y],
        render_points: settings.render_nodes(),
        unseen_deformation: ev.unseen_deformation,
        amplitude_min: amp.iter().copied().fold(f64::INFINITY, f64::min),
        amplitude_max: amp.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        amplitude_norm: amp.iter().map(|v| v * v).sum::<f64>().sqrt(),
        rank: core.rank,
        gauge_free_dim: grid.gauge_free_dim(),
        condition_estimate: core.condition,
        residual_check: core.residual,
        ridge: core.ridge,
        constraints: core.constraints,
        unconstrained_rel_l2_error: core.unconstrained_rel_l2_error,
        weighted: core.weighted,
        failed: core.failed,
        warnings: core.warnings,
        timings_ms: core.timings,
        estimate,
    };
    if !report.failed {
        let more = plausibility(target, settings, &report);
        report.warnings.extend(more);
    }
    Ok(Design {
        grid,
        amplitudes: amp,
        deformation: ev.deformation,
        basis: core.basis,
        rendered: ev.rendered,
        report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The refusals bisect on the estimates for the largest resolution that fits: each
    /// must grow with the resolution, for every method and target kind.
    #[test]
    fn estimates_grow_with_the_resolution() {
        let image = Target::from_pixels(
            300,
            200,
            (0..60_000).map(|i| (i % 7) as f64 / 7.0).collect(),
        )
        .unwrap();
        for target in [Target::Bump, image] {
            for method in Method::ALL {
                for (weighted, budget) in [(false, false), (true, false), (false, true)] {
                    let settings = DesignSettings {
                        method,
                        weight: weighted.then(|| {
                            crate::problem::weights::Weight::from_pixels(4, 4, vec![1.0; 16])
                                .unwrap()
                        }),
                        constraints: Constraints {
                            neighbour_max: weighted.then_some(1.0),
                            budget_l2: budget.then_some(10.0),
                            ..Constraints::default()
                        },
                        ..DesignSettings::default()
                    };
                    let mut last = crate::resources::Estimate::default();
                    for d in 2..160 {
                        let e = design_estimate(&target, &settings, PatchGrid::square(d));
                        assert!(e.bytes.is_finite() && e.seconds.is_finite());
                        assert!(
                            e.bytes >= last.bytes && e.seconds >= last.seconds,
                            "{method:?} weighted {weighted} at D = {d}: {e:?} after {last:?}"
                        );
                        last = e;
                    }
                }
            }
        }
    }
}
