//! Bounded design of a physical scene: the least squares of §5 in its Gram form, with the
//! hardware's limits as linear constraints, solved with clarabel.
//!
//! With $s_i = \zeta_iE_i$ the deformation is $\tilde d = -K\sum_i s_i d_i$
//! ([`crate::design::scene`]); for a target of height $h$, $a_i = -K s_i/h$ are the dimensionless
//! amplitudes of the core pipeline and the relative error is
//! $f(a) = (a^\top A a - 2a^\top b + c)/c$. Scaling $s = \sigma x$ by the largest
//! admissible $|s|$ gives the QP
//! $$\min_x \tfrac12 x^\top P x + q^\top x,\quad P = \frac{2\kappa^2}{c}A,\quad
//!   q = -\frac{2\kappa}{c} b,\quad \kappa = -\frac{K\sigma}{h},$$
//! subject to
//! - field hardware: $-1 \le x_i \le 1$ ($|E_i|\le E_{max}$ at fixed $\zeta$);
//! - zeta hardware, field $E$ given: $\zeta_{min}E \le s_i \le \zeta_{max}E$;
//! - zeta hardware, field free: $\zeta_{min}E \le s_i \le \zeta_{max}E$, $0 \le E \le E_{max}$,
//!   linear in $(s, E)$;
//! - dead patches fixed at zero (removed from the problem).
//!
//! The gauge is not removed: $A$ is singular along one constant per x-row, and the solver
//! is free to shift a min-norm design row by row into the bounds at no cost. Where the
//! minimum-norm design fits the box once its rows are shifted, that is the answer (gap 0);
//! every other route's answer is moved to the least-norm member of its gauge family
//! ([`crate::solvers::gauge`]), so no row carries an offset the sheet does not feel. The QP is
//! solved by `crate::solvers::qp` ([`BoundedSettings`]): a primal active-set predictor proposes
//! which patches sit at a bound, clarabel solves the QP over the others, and a Frank–Wolfe
//! certificate on the full problem accepts the answer or frees more patches (clarabel gets
//! the full QP when the bounds are loose, or with [`BoundedSettings::active_set`] off). The
//! solution is finally projected onto the bounds (an interior-point iterate may sit a hair
//! outside).

use crate::stopwatch::Stopwatch;
use serde::Serialize;
use std::f64::consts::PI;

use crate::design::scene::{Hardware, Scaling, Scene};
use crate::design::{DesignSettings, Modes, Resolution};
use crate::error::{ensure_finite, invalid, Error, Result};
use crate::model::aliasing::{analyse, synthesise};
use crate::model::basis::ModalBasis;
use crate::model::field::{GridField, ModalField};
use crate::model::patches::PatchGrid;
use crate::problem::constraints::Limits;
use crate::problem::operator::SpectralQuadratic;
use crate::problem::spectral::auto_problem;
use crate::problem::weights::{Weight, WeightedObjective, WeightedReport};
use crate::solvers::constrained::{BoundedSettings, ConstraintReport, QpStatus, SolveOptions};
use crate::target::{CoefficientTable, Target};

/// Validity of the linear model for this design (paper §2, eq. 2.1 and Fig. 3e).
#[derive(Clone, Debug, Serialize)]
pub struct Validity {
    /// $\alpha = (\tilde d^\*/l^\*)^2 E_Y h_m/T$ with $(\tilde d^\*/l^\*)^2$ the largest squared slope.
    pub alpha: f64,
    /// Largest $|\tilde\nabla\tilde d|^2$ on the render grid.
    pub slope_sq_max: f64,
    /// Root mean square slope $\langle|\tilde\nabla\tilde d|^2\rangle^{1/2}$ on the render grid.
    pub slope_rms: f64,
    /// $\max|\tilde d|/h_0$.
    pub deflection_to_gap: f64,
    /// $\epsilon = h_0/l^\*$.
    pub epsilon: f64,
    /// When $\alpha$ or $\max|d|/h_0$ passes 0.1: the nonlinear correction predicted by
    /// the axisymmetric model of §6 (an estimate, see [`NonlinearEstimate`]).
    pub nonlinear_estimate: Option<NonlinearEstimate>,
    /// Where the linear model is in doubt, in words.
    pub warnings: Vec<String>,
}

/// An axisymmetric estimate of how far the nonlinear sheet departs from the linear design.
///
/// The design's peak deflection $\tilde d_{\max}$ and its energy-weighted wavenumber
/// $\tilde k = (\sum k^2d_{mn}^2/\sum d_{mn}^2)^{1/2}$ pose a circular membrane of radius
/// $\tilde R = \chi_1/\tilde k$ (its first Bessel mode has that wavenumber) driven by the
/// Bessel actuation (eq. 6.11) whose linear peak is $\tilde d_{\max}$; with
/// $\tilde l^\* = \tilde R/2$, $\alpha = (\tilde d_{\max}/\tilde l^\*)^2E_Yh_m/T$ and
/// $\beta = \tilde d_{\max}/h_0$, the steady nonlinear solution gives the ratios.
#[derive(Clone, Debug, Serialize)]
pub struct NonlinearEstimate {
    /// Always "axisymmetric estimate": one circular bump of the design's scale, not the
    /// design itself.
    pub kind: &'static str,
    /// $\alpha$ of the estimate's circular membrane.
    pub alpha: f64,
    /// $\beta$ of the estimate's circular membrane.
    pub beta: f64,
    /// $\tilde R$ (m).
    pub radius_m: f64,
    /// Nonlinear over linear peak deflection.
    pub deflection_ratio: f64,
    /// Peak tension over the pre-tension.
    pub tension_ratio: f64,
}

/// The numbers a user needs from a bounded design (`report.json`).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct SceneReport {
    /// Version, command line and input files (SHA-256) of the run.
    #[serde(flatten)]
    pub provenance: crate::provenance::Provenance,
    /// The patch grid designed.
    pub resolution: Resolution,
    /// The electrodes' width over their pitch, when they do not tile edge to edge.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fill: Option<crate::model::patches::Fill>,
    /// An array smaller than the sheet: where it sits in the designed tiling (`resolution`,
    /// whose files list every tile, the floor outside the array `dead`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub array: Option<ArrayInGrid>,
    /// What the hardware drives per patch (field or zeta) and its limits.
    pub hardware: Hardware,
    /// Modes of the problem.
    pub modes: usize,
    /// Modes the error is evaluated over.
    pub evaluation_modes: usize,
    /// The scene's scales ($\lambda$, $t^\*$, the deformation factor).
    pub scaling: Scaling,
    /// The dimensionless membrane $\pi\times\pi w/l$ (read back by `forward --design`).
    pub membrane: crate::model::basis::Membrane,
    /// Render grid points per side.
    pub render_points: usize,
    /// Dimensionless time $t/t^\*$, null at steady state.
    pub time: Option<f64>,
    /// s.
    pub time_s: Option<f64>,
    /// m.
    pub target_height: f64,
    /// $\\|d - t\\| / \\|t\\|$ of the bounded design.
    pub rel_l2_error: f64,
    /// The error of the unbounded (minimum-norm) design of the same scene.
    pub unbounded_rel_l2_error: f64,
    /// Patches at a bound.
    pub bounds_active: usize,
    /// Patches in the grid.
    pub patches: usize,
    /// Patches held at zero (`dead`).
    pub dead_patches: usize,
    /// m: the largest deformation of the bounded design, on its modal series.
    pub deformation_max: f64,
    /// m: the smallest deformation, on its modal series.
    pub deformation_min: f64,
    /// m: where the deformation is largest, $[x, y]$ from the sheet's corner.
    pub deformation_max_at_m: [f64; 2],
    /// m: where the deformation is smallest.
    pub deformation_min_at_m: [f64; 2],
    /// V/m: the shared field (zeta hardware).
    pub shared_field: Option<f64>,
    /// V/m (field hardware) or V (zeta hardware): per-patch extremes.
    pub per_patch_min: f64,
    /// V/m (field hardware) or V (zeta hardware): the largest per-patch value.
    pub per_patch_max: f64,
    /// V/m (field hardware) or V (zeta hardware) the unbounded design would need at most.
    pub unbounded_per_patch_max_abs: f64,
    /// V: the largest |V| against ground over the x-row chains' nodes, each row's ground
    /// offset chosen to make it least (field hardware; `potentials.csv`).
    pub voltage_peak_v: Option<f64>,
    /// V: the largest max − min of the node potentials within one x-row chain.
    pub voltage_span_v: Option<f64>,
    /// Zeta hardware with a gate calibration: the calibration used.
    pub gate: Option<crate::design::gate::Calibration>,
    /// V: the largest |gate voltage| the design needs (zeta hardware with a calibration).
    pub gate_peak_v: Option<f64>,
    /// How the peak and the shape move for ±10 % in what the user knows only roughly
    /// (the module docs of `design::sensitivity`).
    pub sensitivity: crate::design::sensitivity::Sensitivity,
    /// The constrained solve: route, status, iterations, what binds, the certificate.
    pub solver: ConstraintReport,
    /// With a weight (`[target] weight`): the weighted error of the bounded design and of
    /// the unbounded one.
    pub weighted: Option<WeightedReport>,
    /// Where the linear model is in doubt (slopes, film thinning, the nonlinear estimate).
    pub validity: Validity,
    /// How fast the device can move (paper §4), in seconds.
    pub time_scales_s: SceneTimeScales,
    /// What the design noticed.
    pub warnings: Vec<String>,
    /// Wall time of the design (ms).
    pub total_ms: f64,
}

/// The modal time scales of a device in seconds: the broad part of a shape is the slow
/// part; a patch-sized feature follows fast but weakly.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct SceneTimeScales {
    /// $t^\*/F(1,1)$: how long the broadest mode takes to settle (s).
    pub slowest_s: f64,
    /// $t^\*/F(k_p)$ for a feature one patch wide (s).
    pub patch_scale_s: f64,
    /// That feature's steady amplitude per unit slip over the broadest mode's.
    pub amplitude_ratio: f64,
    /// The drive frequency (rad/s) above which the broadest mode falls behind (gain
    /// $1/\sqrt2$, lag 45°): $F(1,1)/t^\*$.
    pub slowest_corner_rad_s: f64,
}

impl SceneTimeScales {
    /// The time scales of a device's tiling, in seconds.
    pub(crate) fn of(scaling: &Scaling, grid: &PatchGrid) -> SceneTimeScales {
        let ts =
            crate::model::timeline::TimeScales::of_grid(&scaling.membrane, scaling.lambda, grid);
        SceneTimeScales {
            slowest_s: ts.slowest * scaling.t_star,
            patch_scale_s: ts.patch_scale * scaling.t_star,
            amplitude_ratio: ts.amplitude_ratio,
            slowest_corner_rad_s: 1.0 / (ts.slowest * scaling.t_star),
        }
    }
}

/// A bounded design of a scene.
#[derive(Clone, Debug)]
pub struct SceneDesign {
    /// The patch grid.
    pub grid: PatchGrid,
    /// What the hardware drives per patch.
    pub hardware: Hardware,
    /// Per patch $\zeta_iE_i$ (V²/m), index $qD_x + p$.
    pub slip_products: Vec<f64>,
    /// Per patch field (V/m, field hardware) or zeta potential (V, zeta hardware).
    pub per_patch: Vec<f64>,
    /// The deformation in metres.
    pub deformation: ModalField,
    /// The deformation in metres on the render grid.
    pub rendered: GridField,
    /// The node potentials of every x-row chain (field hardware).
    pub potentials: Option<crate::design::electrodes::Potentials>,
    /// The gate voltage of every patch (V, index $qD_x + p$; zeta hardware with a gate
    /// calibration): what `electrodes.csv` holds then.
    pub gate_voltages: Option<Vec<f64>>,
    /// The sheet's length and width (m).
    pub extent: (f64, f64),
    /// The numbers of the design (`report.json`).
    pub report: SceneReport,
}

impl SceneDesign {
    /// `field.csv` or `zeta.csv`.
    pub fn per_patch_file(&self) -> &'static str {
        self.hardware.per_patch_file()
    }

    /// The per-patch values in the amplitudes.csv layout (top row first).
    pub fn per_patch_csv(&self) -> String {
        crate::design::grid_csv(&self.grid, &self.per_patch)
    }

    /// Every electrode (`electrodes.csv`): centres in metres, the field (V/m), the zeta
    /// potential (V) or, with a gate calibration, the gate voltage (V), and the limit that
    /// holds each.
    pub fn electrodes(&self) -> Vec<crate::design::electrodes::Electrode> {
        crate::design::electrodes::electrodes(
            &self.grid,
            self.extent,
            self.gate_voltages.as_deref().unwrap_or(&self.per_patch),
            self.hardware.unit(),
            &self.report.solver.patch_status,
        )
    }

    /// `electrodes.csv` of [`SceneDesign::electrodes`], built without the list.
    pub fn electrodes_csv(&self) -> String {
        use crate::design::electrodes::{each_electrode, electrodes_csv_of};
        electrodes_csv_of(
            each_electrode(
                &self.grid,
                self.extent,
                self.gate_voltages.as_deref().unwrap_or(&self.per_patch),
                self.hardware.unit(),
                &self.report.solver.patch_status,
            ),
            self.grid.len(),
        )
    }
}

/// Designs the bounded actuation of `scene` for `target` with the default
/// [`BoundedSettings`].
///
/// ```
/// use eoshape::{design_scene, ResolutionSpec, Scene, Target};
/// let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel.toml");
/// let mut scene = Scene::from_path(&path).unwrap();
/// scene.actuation.resolution = ResolutionSpec::Square(8);
/// let d = design_scene(&scene, &Target::Bump).unwrap();
/// let r = &d.report;
/// // every patch within the hardware's field bound, and no better than the unbounded design
/// let bound = scene.actuation.hardware.field_max() * (1.0 + 1e-9);
/// assert!(r.per_patch_min >= -bound && r.per_patch_max <= bound);
/// assert!(r.rel_l2_error >= r.unbounded_rel_l2_error * (1.0 - 1e-9));
/// ```
pub fn design_scene(scene: &Scene, target: &Target) -> Result<SceneDesign> {
    design_scene_with(scene, target, &BoundedSettings::default())
}

/// Designs the bounded actuation of `scene` for `target`.
#[expect(
    clippy::too_many_lines,
    reason = "the scene pipeline in report order (scaling, objective, limits, QP, validity, sensitivity, electrodes), which the report mirrors"
)]
pub fn design_scene_with(
    scene: &Scene,
    target: &Target,
    qp_settings: &BoundedSettings,
) -> Result<SceneDesign> {
    scene.validate()?;
    target.validate()?;
    qp_settings.validate()?;
    let start = Stopwatch::start();
    let scaling = scene.scaling();
    let layout = scene.layout()?;
    let grid = layout.grid;
    let time = scene.target.time.map(|t| t / scaling.t_star);
    let settings = DesignSettings {
        grid,
        modes: Modes::default(),
        lambda: scaling.lambda,
        time,
        membrane: scaling.membrane,
        ..DesignSettings::default()
    };
    // the unbounded (minimum-norm) spectral design and its automatic modes: the same
    // problem then carries the bounded one
    settings.validate()?;
    let membrane = scaling.membrane;
    let norm_sq = crate::design::target_norm_sq(target, &membrane)?;
    let table = CoefficientTable::new(
        target,
        &membrane,
        crate::problem::spectral::max_auto_modes(&grid),
    );
    let tolerance = match settings.modes {
        Modes::Auto { tolerance } => tolerance,
        Modes::Fixed(_) => 1e-6,
    };
    let basis = ModalBasis {
        membrane,
        modes_x: 2 * grid.nx.max(grid.ny),
        modes_y: 2 * grid.nx.max(grid.ny),
        lambda: scaling.lambda,
        time,
    };
    let check = |m: usize| {
        crate::resources::ensure_fits(
            "modes",
            m,
            &|mm| crate::problem::spectral::bytes_for(&grid, mm),
            "the bounded design",
        )
    };
    let choice = auto_problem(&grid, &basis, &table, norm_sq, tolerance, &check)?;
    let mut warnings = scene.deprecations.clone();
    if choice.error_change > tolerance {
        warnings.push(format!(
            "spectral: the error moved by {:.1e} (relative) over the last doubling of the modes, more than the tolerance {tolerance:.0e}",
            choice.error_change
        ));
    }
    let unbounded = synthesise(&grid, &choice.ahat);
    let unbounded_rel_l2_error = (choice.error_sq / norm_sq).sqrt();
    let problem = choice.problem;
    let m = problem.basis.modes_x;
    let problem_basis = problem.basis;

    let act = &scene.actuation;
    let k = scaling.deformation_factor;
    let h = scene.target.height;
    let SlipBox {
        sigma,
        lo,
        hi,
        alpha,
        homogeneous,
    } = SlipBox::of(&act.hardware)?;
    let unit = match act.hardware {
        Hardware::Field { .. } => " V/m",
        Hardware::Zeta { .. } => " V",
    };
    let kappa = -k * sigma / h;
    // the design works in x = s / sigma with deformations kappa * (response): a ratio
    // beyond double precision's range cannot be designed, only refused
    if !(kappa.is_finite() && (1e-150..=1e150).contains(&kappa.abs())) {
        return Err(Error::NonFinite(format!(
            "the hardware's largest slip moves the sheet by {:.3e} m per unit of response against target.height = {h:.3e} m, a ratio of {:.3e} outside [1e-150, 1e150] that double precision cannot design; check fluid.permittivity, fluid.film_thickness, sheet.tension, the field or zeta bounds and target.height",
            (k * sigma).abs(),
            kappa.abs()
        )));
    }
    let dead: Vec<usize> = scene
        .dead_patches()?
        .iter()
        .map(|(p, q)| q * grid.nx + p)
        .collect();
    let constraints = scene.constraints()?;
    let limits = Limits::new(&grid, &constraints, alpha, unit, lo, hi, &dead, homogeneous)?;
    let opts = SolveOptions {
        gap_rel: qp_settings.gap_rel,
        active_set: qp_settings.active_set,
        choice: qp_settings.route,
        time_budget: std::time::Duration::from_secs_f64(qp_settings.time_budget_s),
    };
    let (sol, weighted) = match scene.weight_path() {
        None => {
            let op =
                SpectralQuadratic::new(&grid, &problem.sums, membrane.parseval(), norm_sq, kappa);
            (
                crate::solvers::constrained::solve(&op, &limits, opts)?,
                None,
            )
        }
        Some(path) => {
            // the weighted objective in the scaled slips, solved over at most 4 D modes as
            // the plain design's (each product is two G x G transforms, G > M: at D = 64
            // 36 ms over all the scene's modes, 2.5 ms over 4 D); the errors over all
            let weight = Weight::open(&path.to_string_lossy())?;
            let weight = match scene.target.weight_outside {
                Some(v) => weight.outside(v)?,
                None => weight,
            };
            let mut op = WeightedObjective::new(&problem, target, &weight, &membrane)?;
            op.kappa = kappa;
            let (m_w, small) = crate::problem::weights::model_problem(&problem, &table)?;
            let model = match &small {
                Some(sp) => {
                    let mut md = op.model(sp)?;
                    md.kappa = kappa;
                    Some(md)
                }
                None => None,
            };
            let sol =
                crate::solvers::constrained::solve(model.as_ref().unwrap_or(&op), &limits, opts)?;
            let amp: Vec<f64> = sol.x.iter().map(|v| kappa * v).collect();
            let error_sq = op.weighted_error_sq(&amp);
            let report = WeightedReport {
                weighted_rel_l2_error: error_sq.max(0.0).sqrt(),
                weighted_error_uncertainty: op.error_uncertainty(&amp, error_sq),
                unweighted_design_weighted_error: op.weighted_error_sq(&unbounded).max(0.0).sqrt(),
                iterations: None,
                refinements: None,
                relative_residual: None,
                gap_estimate: None,
                solve_modes: m_w,
                quadrature_nodes: [op.nodes.0, op.nodes.1],
            };
            (sol, Some(report))
        }
    };
    if sol.report.status == QpStatus::AlmostSolved {
        warnings.push("the QP was solved only to clarabel's reduced tolerances".into());
    }
    warnings.extend(
        sol.report
            .status
            .limit_warning(sol.report.optimality_gap, sol.report.objective),
    );
    warnings.extend(sol.report.fallback_warning());
    if let Some(a) = sol.report.detail.active_set() {
        let certified = qp_settings.gap_rel * a.objective;
        let worth = crate::solvers::constrained::GAP_WORTH_A_LINE * a.objective;
        if !a.full_qp && a.optimality_gap > certified.max(worth) {
            warnings.push(format!(
                "the bounded design is certified optimal only to {:.1e} in the squared relative error (asked {certified:.1e})",
                a.optimality_gap
            ));
        }
    }
    let mut sol = sol;
    if act.potentials == crate::design::scene::ChainChoice::LeastPeak
        && matches!(act.hardware, Hardware::Field { .. })
    {
        let kept = least_peak_rows(scene, &grid, &dead, &constraints, &mut sol, (lo, hi));
        if kept > 0 {
            warnings.push(format!(
                "potentials = \"least-peak\": {kept} of the {} rows keep their least-norm chain (a dead, stuck or cross-row tied patch, a neighbour limit or a budget holds them, or the electrodes do not tile x)",
                grid.ny
            ));
        }
    }
    let (x, e) = (&sol.x, sol.e);
    let slip: Vec<f64> = x.iter().map(|v| sigma * v).collect();
    let amp: Vec<f64> = x.iter().map(|v| kappa * v).collect();
    let ahat = analyse(&grid, &amp);
    let error_sq = problem.error_sq(&ahat, norm_sq);
    let coeffs = problem.into_deformation(&ahat);

    let shared_field = match act.hardware {
        Hardware::Zeta { field_max, .. } if homogeneous => Some(e * field_max),
        Hardware::Zeta { field, .. } => field,
        Hardware::Field { .. } => None,
    };
    let scale_e = if homogeneous { e } else { 1.0 };
    let (lo_b, hi_b) = (lo * scale_e, hi * scale_e);
    let span = (hi_b - lo_b).abs();
    let dead_set: std::collections::BTreeSet<usize> = dead.iter().copied().collect();
    let bounds_active = (0..grid.len())
        .filter(|i| !dead_set.contains(i))
        .filter(|&i| {
            let tol = 1e-6 * span.max(f64::MIN_POSITIVE);
            (x[i] - lo_b).abs() <= tol || (hi_b - x[i]).abs() <= tol
        })
        .count();
    let per_patch: Vec<f64> = match act.hardware {
        Hardware::Field { zeta, .. } => slip.iter().map(|s| s / zeta).collect(),
        Hardware::Zeta { field_max, .. } => {
            let field = shared_field.unwrap_or(field_max);
            if field > 0.0 {
                slip.iter().map(|s| s / field).collect()
            } else {
                warnings.push("the design chose a zero shared field: nothing moves".into());
                vec![0.0; slip.len()]
            }
        }
    };
    let unbounded_divisor = match act.hardware {
        Hardware::Field { zeta, .. } => zeta,
        Hardware::Zeta { field_max, .. } => shared_field.unwrap_or(field_max),
    };
    let unbounded_per_patch_max_abs = unbounded
        .iter()
        .map(|a| (-h * a / k / unbounded_divisor).abs())
        .fold(0.0, f64::max);

    // metres
    let deformation = ModalField {
        membrane,
        coeffs: {
            let mut c = coeffs;
            c *= faer::Scale(h);
            c
        },
    };
    let n_render = settings.render_nodes();
    let rendered = deformation.evaluate(n_render, n_render);
    let first_bad = |v: &[f64]| v.iter().copied().find(|x| !x.is_finite()).unwrap_or(0.0);
    let rel_l2_error = (error_sq / norm_sq).sqrt();
    ensure_finite(
        "the scene design",
        "the device's scales are beyond double precision",
        &[
            ("rel_l2_error", rel_l2_error),
            ("a per-patch value", first_bad(&per_patch)),
            ("the deformation", first_bad(&rendered.values)),
        ],
    )?;
    let (extremes, coarse) = crate::design::design_extremes(&deformation, &rendered, grid);
    warnings.extend(coarse);
    let peak = extremes.max.value.abs().max(extremes.min.value.abs());
    let validity = validity(&scaling, &deformation, peak, n_render);
    warnings.extend(validity.warnings.iter().cloned());
    let thin = scene.sheet.thickness / scene.sheet.length.min(scene.sheet.width);
    if thin > 0.1 {
        warnings.push(format!(
            "the sheet is {thin:.2} of its length thick, not thin: plate theory (2.2) does not hold"
        ));
    }
    warnings.extend(target.stretch_warning(&membrane));
    if rel_l2_error >= 0.9 {
        warnings.push(format!(
            "rel_l2_error = {rel_l2_error:.3}: the target is essentially out of reach of this device within its bounds (the sheet barely follows it)"
        ));
    }
    let time_scales_s = SceneTimeScales::of(&scaling, &grid);
    let sensitivity = crate::design::sensitivity::sensitivity(
        scene,
        &scaling,
        &problem_basis,
        &deformation.coeffs,
        (extremes.max.value, extremes.min.value),
        // the perturbed peaks sought from the same seed as the design's
        n_render.max(crate::design::seed_nodes(grid)),
    );
    let gate = scene.gate_calibration()?;
    let gate_voltages = match &gate {
        Some(cal) => Some(
            per_patch
                .iter()
                .map(|z| cal.gate(*z))
                .collect::<Result<Vec<f64>>>()?,
        ),
        None => None,
    };
    let extent = (scene.sheet.length, scene.sheet.width);
    let potentials = match act.hardware {
        Hardware::Field { .. } => Some(crate::design::electrodes::Potentials::new(
            &grid,
            extent.0 / grid.nx as f64,
            &per_patch,
        )),
        Hardware::Zeta { .. } => None,
    };
    let report = SceneReport {
        array: scene.actuation.array.map(|placed| ArrayInGrid {
            pitch_m: placed.pitch,
            offset: layout.offset,
            size: layout.array,
        }),
        fill: (!grid.fill.is_full()).then_some(grid.fill),
        provenance: crate::provenance::Provenance::default(),
        voltage_peak_v: potentials.as_ref().map(|p| p.peak),
        voltage_span_v: potentials.as_ref().map(|p| p.span),
        sensitivity,
        gate_peak_v: gate_voltages
            .as_ref()
            .map(|g| g.iter().fold(0.0, |a: f64, v| a.max(v.abs()))),
        gate,
        time_scales_s,
        resolution: Resolution(grid),
        hardware: act.hardware,
        modes: m,
        evaluation_modes: m,
        membrane,
        render_points: n_render,
        scaling,
        time,
        time_s: scene.target.time,
        target_height: h,
        rel_l2_error,
        unbounded_rel_l2_error,
        bounds_active,
        patches: grid.len(),
        dead_patches: dead_set.len(),
        deformation_max: extremes.max.value,
        deformation_min: extremes.min.value,
        deformation_max_at_m: [
            extremes.max.x / membrane.length * scene.sheet.length,
            extremes.max.y / membrane.width * scene.sheet.width,
        ],
        deformation_min_at_m: [
            extremes.min.x / membrane.length * scene.sheet.length,
            extremes.min.y / membrane.width * scene.sheet.width,
        ],
        shared_field,
        per_patch_min: per_patch.iter().copied().fold(f64::INFINITY, f64::min),
        per_patch_max: per_patch.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        unbounded_per_patch_max_abs,
        solver: sol.report,
        weighted,
        validity,
        warnings,
        total_ms: start.ms(),
    };
    Ok(SceneDesign {
        grid,
        hardware: act.hardware,
        slip_products: slip,
        per_patch,
        deformation,
        rendered,
        potentials,
        gate_voltages,
        extent,
        report,
    })
}

/// The hardware's slips in the scaled unknowns $x = s/\sigma$ of a scene's QP.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SlipBox {
    /// V²/m: the slip scale $\sigma$ (the largest $|\zeta|$ times the field).
    pub sigma: f64,
    /// The box $[\ell, u]$ of $x$.
    pub lo: f64,
    /// The box's upper end.
    pub hi: f64,
    /// V/m or V per unit of $x$: the per-patch value.
    pub alpha: f64,
    /// Zeta hardware with the shared field free: the box scales with it (a cone).
    pub homogeneous: bool,
}

impl SlipBox {
    pub(crate) fn of(hardware: &Hardware) -> Result<SlipBox> {
        Ok(match *hardware {
            Hardware::Field { zeta, field_max } => {
                let sigma = zeta.abs() * field_max;
                SlipBox {
                    sigma,
                    lo: -1.0,
                    hi: 1.0,
                    alpha: sigma / zeta,
                    homogeneous: false,
                }
            }
            Hardware::Zeta {
                zeta_min: zmin,
                zeta_max: zmax,
                field_max,
                field,
            } => {
                let zabs = zmin.abs().max(zmax.abs());
                if zabs == 0.0 {
                    return Err(invalid(
                        "zeta_min = zeta_max = 0: no patch can drive a slip",
                    ));
                }
                SlipBox {
                    sigma: zabs * field.unwrap_or(field_max),
                    lo: zmin / zabs,
                    hi: zmax / zabs,
                    alpha: zabs,
                    homogeneous: field.is_none(),
                }
            }
        })
    }
}

/// $\alpha$, slopes, deflection and $\epsilon$ of a deformation in metres, whose largest
/// magnitude is `peak` (m).
pub(crate) fn validity(scaling: &Scaling, d: &ModalField, peak: f64, n: usize) -> Validity {
    // |grad d~|^2 = |grad_x d~|^2 / l*^2 in the dimensionless coordinates
    let g2 = d.gradient_sq(n, n);
    let inv = 1.0 / (scaling.l_star * scaling.l_star);
    let slope_sq_max = g2.max() * inv;
    let slope_rms = (g2.values.iter().sum::<f64>() / g2.values.len() as f64 * inv).sqrt();
    let alpha = slope_sq_max * scaling.stretching_modulus / scaling.tension;
    let deflection_to_gap = peak / scaling.gap;
    let mut warnings = Vec::new();
    if alpha > 0.1 {
        warnings.push(format!(
            "alpha = {alpha:.3} > 0.1: the tension this deformation induces is not small against the pre-tension, so the linear model (2.13) does not hold"
        ));
    }
    if deflection_to_gap > 0.1 {
        warnings.push(format!(
            "max |d| / h0 = {deflection_to_gap:.3} > 0.1: the deformation is not small against the film, so the linearised Reynolds equation does not hold"
        ));
    }
    if scaling.epsilon > 0.1 {
        warnings.push(format!(
            "epsilon = h0 / l* = {:.3} > 0.1: the film is not thin against the sheet, so lubrication theory does not hold",
            scaling.epsilon
        ));
    }
    let nonlinear_estimate = if alpha > 0.1 || deflection_to_gap > 0.1 {
        match nonlinear_estimate(scaling, d, peak) {
            Ok(e) => {
                warnings.push(format!(
                    "axisymmetric estimate of the nonlinear sheet (alpha = {:.3e}, beta = {:.3}): the peak deflection would be {:.3} of the linear design's and the peak tension {:.3} times the pre-tension",
                    e.alpha, e.beta, e.deflection_ratio, e.tension_ratio
                ));
                Some(e)
            }
            Err(e) => {
                warnings.push(format!(
                    "the axisymmetric estimate of the nonlinear sheet did not solve: {e}"
                ));
                None
            }
        }
    } else {
        None
    };
    Validity {
        alpha,
        slope_sq_max,
        slope_rms,
        deflection_to_gap,
        epsilon: scaling.epsilon,
        nonlinear_estimate,
        warnings,
    }
}

/// See [`NonlinearEstimate`].
fn nonlinear_estimate(scaling: &Scaling, d: &ModalField, dmax: f64) -> Result<NonlinearEstimate> {
    use crate::axisym::{asymptotic::CHI1, solve_steady, AxisymSettings, Forcing};
    let (mx, my) = (d.coeffs.nrows(), d.coeffs.ncols());
    let m = d.membrane;
    let (mut num, mut den) = (0.0, 0.0);
    for j in 0..my {
        for i in 0..mx {
            let k2 =
                (PI * (i + 1) as f64 / m.length).powi(2) + (PI * (j + 1) as f64 / m.width).powi(2);
            let c2 = d.coeffs[(i, j)].powi(2);
            num += k2 * c2;
            den += c2;
        }
    }
    if !(den > 0.0 && dmax > 0.0) {
        return Err(invalid("the design does not deflect the sheet"));
    }
    let k = (num / den).sqrt() / scaling.l_star;
    let radius_m = CHI1 / k;
    let l = radius_m / 2.0;
    let alpha = (dmax / l).powi(2) * scaling.stretching_modulus / scaling.tension;
    let beta = dmax / scaling.gap;
    let settings = AxisymSettings {
        alpha,
        beta,
        forcing: Forcing::Bessel {
            vr: -(CHI1 / 2.0).powi(3),
        },
        tolerance: 1e-8,
        ..AxisymSettings::default()
    };
    let sol = solve_steady(&settings)?;
    Ok(NonlinearEstimate {
        kind: "axisymmetric estimate",
        alpha,
        beta,
        radius_m,
        deflection_ratio: sol.report.d_max / sol.report.d0_max.unwrap_or(1.0),
        tension_ratio: sol.report.tension_max,
    })
}

/// Where a placed array sits in the sheet's tiling (`report.json`'s `array`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ArrayInGrid {
    /// m: the pitch along x and y.
    pub pitch_m: [f64; 2],
    /// The array's first column and first row (row 0 at y = 0) in the tiling.
    pub offset: [usize; 2],
    /// The array's columns and rows.
    pub size: [usize; 2],
}

/// `potentials = "least-peak"` on field hardware: each x-row that only the field bounds
/// hold is shifted by the constant (in $x$, the field over `field_max`) that makes its
/// chain's largest |V| least ([`crate::design::electrodes`]); at full fill along x that
/// constant is the gauge, so the deformation, the error and the objective stay. The
/// statuses of shifted rows are read again at the bounds. Returns how many rows keep
/// their least-norm chain.
fn least_peak_rows(
    scene: &Scene,
    grid: &PatchGrid,
    dead: &[usize],
    constraints: &crate::problem::constraints::Constraints,
    sol: &mut crate::solvers::constrained::Constrained,
    (lo, hi): (f64, f64),
) -> usize {
    use crate::problem::constraints::PatchStatus;
    let act = &scene.actuation;
    let (dx, dy) = (grid.nx, grid.ny);
    if !grid.gauge_exact()
        || act.neighbour_max.is_some()
        || act.budget_l1.is_some()
        || act.budget_l2.is_some()
    {
        return dy;
    }
    // rows (q = 0 at y = 0) a patch of their own pins (dead includes the floor outside an
    // array smaller than the sheet)
    let mut held = vec![false; dy];
    for i in dead {
        held[i / dx] = true;
    }
    for (row, _, _) in &constraints.stuck {
        held[dy - 1 - row] = true;
    }
    for group in &constraints.tied {
        let first = group.first().map(|[row, _]| *row);
        if group.iter().any(|[row, _]| Some(*row) != first) {
            for [row, _] in group {
                held[dy - 1 - row] = true;
            }
        }
    }
    let tol = 1e-9 * (hi - lo).abs();
    for (q, row) in sol.x.chunks_mut(dx).enumerate() {
        if held[q] {
            continue;
        }
        let (min, max) = row
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let c = crate::design::electrodes::least_span_shift(row, lo - min, hi - max);
        if c == 0.0 {
            continue;
        }
        for (p, v) in row.iter_mut().enumerate() {
            *v = (*v + c).clamp(lo, hi);
            let status = &mut sol.report.patch_status[q * dx + p];
            if matches!(
                status,
                PatchStatus::Free | PatchStatus::Lower | PatchStatus::Upper
            ) {
                *status = if *v <= lo + tol {
                    PatchStatus::Lower
                } else if *v >= hi - tol {
                    PatchStatus::Upper
                } else {
                    PatchStatus::Free
                };
            }
        }
    }
    held.iter().filter(|h| **h).count()
}
