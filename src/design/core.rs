//! The two cores of a design (the spectral decoupling and the dense family), the choice
//! of modes, the evaluation of a design and its plausibility checks, and the constrained
//! solve.

use super::cost::table_modes;
use super::report::{DesignReport, Timings};
use super::settings::{seed_nodes, DesignSettings, Modes};
use crate::stopwatch::Stopwatch;
use faer::Mat;

use crate::error::{invalid, Result};
use crate::model::basis::{Membrane, ModalBasis};
use crate::model::field::{GridField, ModalField};
use crate::model::patches::PatchGrid;
use crate::problem::gram::{auto_modes, target_tail_sq, ModalBlock, Setup};
use crate::solvers::constrained::ConstraintReport;
use crate::solvers::methods::solve_design;
use crate::target::Target;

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

/// What either route (dense or spectral) hands to the report.
pub(super) struct Core {
    pub(super) setup_modes: usize,
    pub(super) evaluation_modes: usize,
    pub(super) mode_tol: Option<f64>,
    pub(super) gram_tail: Option<f64>,
    pub(super) rhs_tail: Option<f64>,
    pub(super) error_change: Option<f64>,
    pub(super) amplitudes: Vec<f64>,
    pub(super) ev: Evaluation,
    pub(super) basis: ModalBasis,
    pub(super) rank: usize,
    pub(super) condition: Option<f64>,
    pub(super) residual: Option<f64>,
    pub(super) ridge: Option<f64>,
    pub(super) constraints: Option<ConstraintReport>,
    pub(super) unconstrained_rel_l2_error: Option<f64>,
    pub(super) weighted: Option<crate::problem::weights::WeightedReport>,
    pub(super) near_gauge: Option<crate::problem::spectral::NearGauge>,
    pub(super) failed: bool,
    pub(super) warnings: Vec<String>,
    pub(super) timings: Timings,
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
pub(super) fn dense_core(target: &Target, settings: &DesignSettings) -> Result<Core> {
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
pub(super) fn spectral_core(target: &Target, settings: &DesignSettings) -> Result<Core> {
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
pub(super) fn plausibility(
    target: &Target,
    settings: &DesignSettings,
    report: &DesignReport,
) -> Vec<String> {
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

/// The constrained solve of a plain design (unknowns = amplitudes).
pub(super) fn constrained_solve(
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
