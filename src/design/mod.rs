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
mod core;
mod cost;
pub(crate) mod electrodes;
pub(crate) mod gate;
mod report;
pub(crate) mod scene;
pub(crate) mod scene_sequence;
pub(crate) mod sensitivity;
pub(crate) mod sequence;
mod settings;

pub(crate) use self::core::{design_extremes, evaluate, setup, target_norm_sq};
#[cfg(feature = "io")]
pub(crate) use self::cost::target_bytes;
pub(crate) use self::cost::{check_resources, table_modes};
pub(crate) use self::report::grid_csv;
pub use self::report::{Design, DesignReport, Resolution, Timings};
pub(crate) use self::settings::{default_render_nodes, seed_nodes};
pub use self::settings::{DesignSettings, Modes, RENDER_NODES_MAX};

use self::core::{dense_core, plausibility, spectral_core};
use crate::stopwatch::Stopwatch;

use crate::error::Result;
use crate::solvers::solve::Method;
use crate::target::Target;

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
