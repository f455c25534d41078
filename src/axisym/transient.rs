//! The transient from rest (the module docs, **Transient**): Radau IIA on the finest
//! settled grid, the volume balance and the refinement check.

use super::model::{fields_at, Model};
use super::report::{AxisymSolution, Profiles};
use super::settings::AxisymSettings;
use super::steady::{refine_steady, report_solution};
use crate::stopwatch::Stopwatch;

/// A transient whose refinement check changes $d_{\max}$ or $T_{r,\max}$ by more than
/// this is refused, not reported.
pub(super) const TRANSIENT_CHANGE_MAX: f64 = 1e-3;

use super::cheb::EvenGrid;
use super::radau;
use crate::error::{invalid, Error, Result};

/// The volume $\int_0^{R_m} r\\,d\\,dr$ of a deflection on a grid.
pub(super) fn volume(g: &EvenGrid, d: &[f64]) -> f64 {
    let (x, w) = super::asymptotic::gauss_legendre(48);
    let half = 0.5 * g.radius;
    x.iter()
        .zip(&w)
        .map(|(xi, wi)| {
            let r = half * (xi + 1.0);
            wi * half * r * g.eval_even(d, r)
        })
        .sum()
}

/// One transient run: grid, states at the outputs (steady layout), statistics, volume
/// balance and $d_{\max}(t)$.
pub(super) type Run = (EvenGrid, Vec<Vec<f64>>, radau::Stats, f64, Vec<(f64, f64)>);

/// The transient from rest to `settings.time`, on the grid the steady state settles on,
/// with the change against a coarser grid as its refinement check; `outputs` (sorted, at
/// most the final time) are extra times whose $d$ profiles are returned.
pub fn solve_transient(
    settings: &AxisymSettings,
    outputs: &[f64],
) -> Result<(AxisymSolution, Vec<Profiles>)> {
    settings.validate()?;
    crate::resources::ensure_estimate("an axisymmetric transient", settings.estimate())?;
    let start = Stopwatch::start();
    let Some(t_end) = settings.time else {
        return Err(invalid("a transient needs a time (--time)"));
    };
    if outputs.iter().any(|t| !(*t > 0.0 && *t <= t_end))
        || outputs.windows(2).any(|w| w[1] <= w[0])
    {
        return Err(invalid("output times must increase and lie in (0, time]"));
    }
    // the grid: what the steady state at these parameters needs
    let mut steady = settings.clone();
    steady.time = None;
    let gs = refine_steady(&steady, None)?.grid;
    let n = gs.len();
    let tension = settings.alpha > 0.0;
    let run = |n: usize, outs: &[f64]| -> Result<Run> {
        let g = EvenGrid::new(n, settings.radius);
        let model = Model::of(&g, settings, tension);
        let m = model.tblocks() * n;
        let mut y0 = vec![0.0; m];
        if tension {
            for v in &mut y0[n..] {
                *v = 1.0;
            }
        }
        // from rest d grows as t (the slip's flux at d = 0): an absolute tolerance on the
        // scale of d at t_end, so that a run to a tiny time is resolved, not accepted on
        // its first guess (at t = 1e-20 a fixed 1e-12 gave d 2.5 times too small)
        let control = radau::Control {
            rtol: 1e-10,
            atol: 1e-12 * t_end.min(1.0),
            max_steps: 20_000,
        };
        let mut hist = vec![];
        let mut outflow = 0.0;
        let edge_flux = |y: &[f64]| {
            let u = model.full_fields(y);
            model.flux(&u[..n], &u[n..2 * n])[0]
        };
        // the slip drives a flux through the edge from the first instant
        let mut prev_q = edge_flux(&y0);
        let mut on_step = |t: f64, y: &[f64], h: f64, mid: &[f64]| {
            let q = edge_flux(y);
            // Simpson on each accepted step with its half-step state (a check, not part
            // of the scheme)
            outflow += h / 6.0 * (prev_q + 4.0 * edge_flux(mid) + q);
            prev_q = q;
            hist.push((t, g.eval_even(&y[..n], 0.0)));
        };
        let (ys, stats) = radau::integrate(&model, &y0, outs, control, &mut on_step)?;
        let v = volume(&g, &ys[ys.len() - 1][..n]);
        let scale = v.abs().max(outflow.abs()).max(f64::MIN_POSITIVE);
        let balance = (v + outflow).abs() / scale;
        let ys = ys.iter().map(|y| model.full_fields(y)).collect();
        Ok((g, ys, stats, balance, hist))
    };
    let mut outs: Vec<f64> = outputs.to_vec();
    if outs.last() != Some(&t_end) {
        outs.push(t_end);
    }
    let (g, ys, stats, balance, hist) = run(n, &outs)?;
    let coarse = (2 * n).div_ceil(3).max(8);
    let (gc, yc, _, _, _) = run(coarse, &[t_end])?;
    let y = &ys[ys.len() - 1];
    let (dm, _, tm) = fields_at(&g, y, true, 0.0);
    let (dc, _, tc) = fields_at(&gc, &yc[0], true, 0.0);
    let change = ((dm - dc).abs() / dm.abs().max(f64::MIN_POSITIVE))
        .max((tm - tc).abs() / tm.abs().max(f64::MIN_POSITIVE));
    if change.is_nan() || change > TRANSIENT_CHANGE_MAX || !balance.is_finite() {
        return Err(Error::NotConverged(format!(
            "the transient to t = {t_end} changes by {change:.1e} (relative) between {coarse} and {n} points (volume balance {balance:.1e}): it is not resolved"
        )));
    }
    let mut warnings = vec![];
    if change > 100.0 * settings.tolerance {
        warnings.push(format!(
            "the transient changes by {change:.1e} (relative) between {coarse} and {n} points, more than 100 times the tolerance {:e}",
            settings.tolerance
        ));
    }
    if balance > 1e-6 {
        warnings.push(format!(
            "the volume balance is off by {balance:.1e} (relative): the edge flux and the volume disagree"
        ));
    }
    let model = Model::of(&g, settings, tension);
    // the algebraic rows' residual at the end (the differential rows are the integrator's)
    let yt: Vec<f64> = if tension {
        y[..n].iter().chain(&y[2 * n..]).copied().collect()
    } else {
        y[..n].to_vec()
    };
    let f = radau::Dae::rhs(&model, &yt);
    let residual = (0..f.len())
        .filter(|i| !radau::Dae::differential(&model, *i))
        .map(|i| f[i].abs())
        .fold(0.0f64, f64::max);
    let mut profiles = vec![];
    for (k, t) in outs.iter().enumerate().take(outputs.len()) {
        let mut s = settings.clone();
        s.time = Some(*t);
        let sol = report_solution(&s, &g, &ys[k], true, 0.0, 0.0, 0, 0, start, None, vec![])?;
        profiles.push(sol.profiles);
    }
    let sol = report_solution(
        settings,
        &g,
        y,
        true,
        residual,
        change,
        0,
        0,
        start,
        Some((stats.steps, stats.rejected, balance)),
        hist,
    )?;
    let mut sol = sol;
    sol.report.warnings.extend(warnings);
    Ok((sol, profiles))
}
