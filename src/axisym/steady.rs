//! The steady state (the module docs, **Steady state**): solved on one grid, refined until
//! it settles, reported; and the sweep in alpha.

use super::model::{continuation, fields_at, forcing_on, linear_guess, newton, Model};
use super::report::{AxisymReport, AxisymSolution, Profiles};
use super::settings::AxisymSettings;
use crate::stopwatch::Stopwatch;

use super::cheb::EvenGrid;
use crate::error::{Error, Result};

/// Grid sizes tried, in order.
pub(super) const NODES: [usize; 9] = [12, 16, 20, 24, 32, 40, 48, 64, 96];

/// The steady solution on one grid from a guess (or from the linear solution by
/// continuation).
pub(super) fn steady_on(
    g: &EvenGrid,
    s: &AxisymSettings,
    guess: Option<Vec<f64>>,
) -> Result<OnGrid> {
    let f = forcing_on(g, s);
    let on = |(u, residual, newton): (Vec<f64>, f64, usize), continuation| OnGrid {
        u,
        residual,
        newton,
        continuation,
    };
    let model = Model {
        g,
        alpha: s.alpha,
        beta: s.beta,
        nu: s.nu,
        f: f.clone(),
        tension: true,
    };
    if let Some(u) = guess {
        if let Ok(n) = newton(&model, u) {
            return Ok(on(n, 0));
        }
    }
    let lin = linear_guess(g, &f)?;
    if s.alpha == 0.0 && s.beta == 0.0 {
        return Ok(on(newton(&model, lin)?, 0));
    }
    if let Ok(n) = newton(&model, lin.clone()) {
        return Ok(on(n, 1));
    }
    let c = continuation(&model, lin)?;
    Ok(on((c.u, c.residual, c.newton), c.steps))
}

/// Re-samples a solution onto another grid (the guess there).
pub(super) fn resample(from: &EvenGrid, u: &[f64], to: &EvenGrid) -> Vec<f64> {
    let n = to.len();
    let mut out = vec![0.0; 3 * n];
    for (i, r) in to.r.iter().enumerate() {
        let (d, p, t) = fields_at(from, u, true, *r);
        out[i] = d;
        out[n + i] = p;
        out[2 * n + i] = t;
    }
    out
}

/// The steady solution refined ([`refine_steady`]).
pub(super) struct Refined {
    /// The grid it settled on.
    pub(super) grid: EvenGrid,
    /// The unknowns $(d, p, T)$ on it.
    pub(super) u: Vec<f64>,
    /// The residual's largest entry.
    pub(super) residual: f64,
    /// The relative change of $d_{\max}$ or $T_{r,\max}$ from the grid before.
    pub(super) change: f64,
    /// Newton iterations over every grid.
    pub(super) newton: usize,
    /// Continuation steps over every grid.
    pub(super) continuation: usize,
}

/// A steady solve on one grid ([`steady_on`]).
pub(super) struct OnGrid {
    pub(super) u: Vec<f64>,
    pub(super) residual: f64,
    pub(super) newton: usize,
    pub(super) continuation: usize,
}

/// The steady solution on the grids of `NODES` in turn until $d_{\max}$ and $T_{r,\max}$
/// settle to the tolerance; `start` seeds the first grid.
pub(super) fn refine_steady(
    s: &AxisymSettings,
    start: Option<(&EvenGrid, &[f64])>,
) -> Result<Refined> {
    let mut prev: Option<(EvenGrid, Vec<f64>, f64, f64)> = None;
    let (mut its, mut cont) = (0, 0);
    let mut change = f64::INFINITY;
    let mut settled = None;
    for &n in &NODES {
        let g = EvenGrid::new(n, s.radius);
        let guess = match (&prev, start) {
            (Some((pg, pu, _, _)), _) => Some(resample(pg, pu, &g)),
            (None, Some((sg, su))) => Some(resample(sg, su, &g)),
            (None, None) => None,
        };
        let OnGrid {
            u,
            residual: r,
            newton: it,
            continuation: c,
        } = steady_on(&g, s, guess)?;
        its += it;
        cont += c;
        let (dm, _, tm) = fields_at(&g, &u, true, 0.0);
        if let Some((_, _, pd, pt)) = &prev {
            change = ((dm - pd).abs() / dm.abs().max(f64::MIN_POSITIVE))
                .max((tm - pt).abs() / tm.abs().max(f64::MIN_POSITIVE));
            if change <= s.tolerance {
                settled = Some((g, u, r));
                break;
            }
        }
        prev = Some((g, u, dm, tm));
    }
    let (grid, u, residual) = match (settled, prev) {
        (Some(done), _) => done,
        (None, None) => return Err(Error::NotConverged("no grid was tried".into())),
        (None, Some((g, u, _, _))) if change <= 100.0 * s.tolerance => {
            let model = Model::of(&g, s, true);
            let r = model
                .steady(&u)
                .0
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            (g, u, r)
        }
        (None, Some(_)) => {
            return Err(Error::NotConverged(format!(
                "the steady solution still moves by {change:.1e} (relative) at {} points; the tolerance is {:e}",
                NODES[NODES.len() - 1],
                s.tolerance
            )))
        }
    };
    Ok(Refined {
        grid,
        u,
        residual,
        change,
        newton: its,
        continuation: cont,
    })
}

#[allow(clippy::too_many_arguments)]
pub(super) fn report_solution(
    s: &AxisymSettings,
    g: &EvenGrid,
    u: &[f64],
    tension: bool,
    residual: f64,
    change: f64,
    newton_iterations: usize,
    continuation_steps: usize,
    start: Stopwatch,
    transient: Option<(usize, usize, f64)>,
    history: Vec<(f64, f64)>,
) -> Result<AxisymSolution> {
    let points = 201;
    let rs: Vec<f64> = (0..points)
        .map(|i| s.radius * i as f64 / (points - 1) as f64)
        .collect();
    let mut prof = Profiles {
        r: rs.clone(),
        d: vec![],
        h: vec![],
        tension: vec![],
        p: vec![],
        d0: s
            .asymptotics()
            .map(|a| rs.iter().map(|r| a.d0(*r, s.time)).collect()),
    };
    for r in &rs {
        let (d, p, t) = fields_at(g, u, tension, *r);
        prof.d.push(d);
        prof.h.push(1.0 + s.beta * d);
        prof.tension.push(t);
        prof.p.push(p);
    }
    let (d_max, _, t_max) = fields_at(g, u, tension, 0.0);
    let (_, _, t_edge) = fields_at(g, u, tension, s.radius);
    let h_min = prof.h.iter().copied().fold(f64::INFINITY, f64::min);
    let asym = s.asymptotics();
    let mut warnings = vec![];
    if h_min <= 0.05 {
        warnings.push(format!(
            "the film nearly closes (h_min = {h_min:.3}): lubrication theory is at its limit"
        ));
    }
    if !d_max.is_finite() || !t_max.is_finite() {
        return Err(Error::NotConverged(
            "the axisymmetric solution is not finite".into(),
        ));
    }
    let report = AxisymReport {
        provenance: crate::provenance::Provenance::default(),
        alpha: s.alpha,
        beta: s.beta,
        nu: s.nu,
        radius: s.radius,
        forcing: s.forcing.clone(),
        time: s.time,
        d_max,
        beta_d_max: s.beta * d_max,
        tension_max: t_max,
        tension_edge: t_edge,
        h_min,
        d0_max: asym.map(|a| a.d0(0.0, s.time)),
        d1_max: match (asym, s.time) {
            (Some(a), None) => Some(a.d0(0.0, None) + s.alpha * a.d1_steady(0.0)),
            _ => None,
        },
        tension_first_order: asym.map(|a| 1.0 + s.alpha * a.t1_max(s.time)),
        residual,
        refinement_change: change,
        nodes: g.len(),
        newton_iterations,
        continuation_steps,
        time_steps: transient.map(|t| t.0),
        rejected_steps: transient.map(|t| t.1),
        volume_balance: transient.map(|t| t.2),
        warnings,
        total_ms: start.ms(),
    };
    Ok(AxisymSolution {
        report,
        profiles: prof,
        history,
    })
}

/// The steady solution of `s` (its time ignored), refined, from an optional seed; returns
/// the grid and unknowns too, to seed the next solve of a sweep.
pub(super) fn steady_solution(
    s: &AxisymSettings,
    seed: Option<(&EvenGrid, &[f64])>,
) -> Result<(AxisymSolution, EvenGrid, Vec<f64>)> {
    let start = Stopwatch::start();
    let mut s = s.clone();
    s.time = None;
    s.validate()?;
    let Refined {
        grid: g,
        u,
        residual,
        change,
        newton: its,
        continuation: cont,
    } = refine_steady(&s, seed)?;
    let sol = report_solution(
        &s,
        &g,
        &u,
        true,
        residual,
        change,
        its,
        cont,
        start,
        None,
        vec![],
    )?;
    Ok((sol, g, u))
}

/// Solves the steady state, refining the grid until the peak values settle.
///
/// ```
/// use eoshape::{solve_steady, AxisymSettings};
/// // alpha = beta = 0: the linear membrane, whose peak is the closed form of eq. 6.12
/// let sol = solve_steady(&AxisymSettings::default()).unwrap();
/// let (d, d0) = (sol.report.d_max, sol.report.d0_max.unwrap());
/// assert!((d - d0).abs() <= 1e-8 * d0.abs());
/// ```
pub fn solve_steady(settings: &AxisymSettings) -> Result<AxisymSolution> {
    settings.validate()?;
    crate::resources::ensure_estimate("an axisymmetric steady state", settings.estimate())?;
    Ok(steady_solution(settings, None)?.0)
}

/// Steady states along `alphas` (increasing) at one $\beta$, each continued from the last
/// (the sweep of Fig. 9).
pub fn sweep_alpha(settings: &AxisymSettings, alphas: &[f64]) -> Result<Vec<AxisymReport>> {
    settings.validate()?;
    let one = settings.estimate();
    crate::resources::ensure_estimate(
        "an axisymmetric sweep in alpha",
        crate::resources::Estimate {
            bytes: one.bytes,
            seconds: one.seconds * alphas.len() as f64,
        },
    )?;
    let mut out = vec![];
    let mut last: Option<(EvenGrid, Vec<f64>)> = None;
    for &a in alphas {
        let s = AxisymSettings {
            alpha: a,
            ..settings.clone()
        };
        let seed = last.as_ref().map(|(g, u)| (g, u.as_slice()));
        let (sol, g, u) = steady_solution(&s, seed)?;
        out.push(sol.report);
        last = Some((g, u));
    }
    Ok(out)
}
