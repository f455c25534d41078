//! The forward model in time: the deformation of driven patches at any times, exactly.
//!
//! Every mode answers its drive on its own ([`crate::model::drive`]): with $d^{s}\_{mn}$ the
//! steady coefficients of a unit drive on a patch (eq. 3.2 at $t\to\infty$),
//! $$d_{mn}(t) = \sum_i d^{s,i}\_{mn}\\,r_i\big(F(m,n), t\big).$$
//! For any patch set the sum runs over patches, each with its drive's closed form.
//!
//! A uniform $D_x\times D_y$ grid driven piecewise constant with common breakpoints
//! ([`DriveGrid`](crate::model::actuators::DriveGrid), `drive.csv`) has, by the aliasing of [`crate::model::aliasing`], the steady
//! coefficients $\kappa_{mn}\hat a^{k}\_{j(m)l(n)}$ of its $k$-th set of values, so one
//! transform per breakpoint and the exact per-mode recursion
//! $$c_{mn} \leftarrow e^{-F\Delta}c_{mn} + \big(1 - e^{-F\Delta}\big)\kappa_{mn}\hat a^{k}\_{j(m)l(n)}$$
//! between events give every output time at $O(M^2)$ per event, with no patch sum.
//!
//! **Time scales** (paper §4). A mode of wavenumber $k$ relaxes in $1/F = 1/(k^4(\lambda
//! k^2 + 1))$ — like $k^{-4}$ for a tension-dominated sheet and $k^{-6}$ for a
//! bending-dominated one — while its steady amplitude per unit slip falls like $k/F$,
//! $k^{-3}$ or $k^{-5}$. The broad part of a shape is the slow part; a patch-sized
//! feature follows fast but weakly. [`TimeScales`] states both ends for a layout.

use crate::stopwatch::Stopwatch;
use rayon::prelude::*;
use serde::Serialize;
use std::f64::consts::PI;

use crate::error::{invalid, Result};
use crate::model::actuators::Actuators;
use crate::model::basis::Membrane;
use crate::model::drive::validate_times;
use crate::model::field::{GridField, ModalField};
use crate::model::forward::{coefficients, frames_bytes, steady_basis, ForwardSettings};
use crate::model::patches::PatchGrid;

/// The two ends of the modal time scales of a layout (dimensionless; paper §4).
#[derive(Clone, Copy, Debug, Serialize)]
pub struct TimeScales {
    /// $1/F(1,1)$: how long the broadest mode takes to settle.
    pub slowest: f64,
    /// $1/F(k_p)$ at the wavenumber $k_p = \pi/(2L)$ of a feature one patch wide ($L$ the
    /// smallest half-width).
    pub patch_scale: f64,
    /// $\pi$ over the patch width: the wavenumber of a patch-sized feature.
    pub patch_wavenumber: f64,
    /// The steady amplitude per unit slip of that feature over that of the broadest
    /// mode, $(k_p/F(k_p)) / (k_1/F(k_1))$.
    pub amplitude_ratio: f64,
}

impl TimeScales {
    /// The time scales for patches whose smallest half-width is `half_width`.
    pub fn new(membrane: &Membrane, lambda: f64, half_width: f64) -> TimeScales {
        let rate = |k2: f64| k2 * k2 * (lambda * k2 + 1.0);
        let k1 = ((PI / membrane.length).powi(2) + (PI / membrane.width).powi(2)).sqrt();
        let kp = PI / (2.0 * half_width);
        let (f1, fp) = (rate(k1 * k1), rate(kp * kp));
        TimeScales {
            slowest: 1.0 / f1,
            patch_scale: 1.0 / fp,
            patch_wavenumber: kp,
            amplitude_ratio: (kp / fp) / (k1 / f1),
        }
    }

    /// For a uniform grid.
    pub fn of_grid(membrane: &Membrane, lambda: f64, grid: &PatchGrid) -> TimeScales {
        TimeScales::new(membrane, lambda, grid_half_width(membrane, grid))
    }
}

/// The smaller half-width of a grid's patches.
fn grid_half_width(membrane: &Membrane, grid: &PatchGrid) -> f64 {
    (membrane.length / (2.0 * grid.nx as f64)).min(membrane.width / (2.0 * grid.ny as f64))
}

/// Extremes at one output time.
#[derive(Clone, Debug, Serialize)]
pub struct SeriesRow {
    /// The time.
    pub time: f64,
    /// Largest deformation at that time, on its modal series.
    pub d_max: f64,
    /// Smallest deformation at that time, on its modal series.
    pub d_min: f64,
    /// Largest pressure at that time (on the grid's nodes).
    pub p_max: f64,
    /// Smallest pressure at that time.
    pub p_min: f64,
}

/// The report of a forward run at many times (`report.json`).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct TimeSeriesReport {
    /// Version, command line and input files (SHA-256) of the run.
    #[serde(flatten)]
    pub provenance: crate::provenance::Provenance,
    /// One row per time.
    pub rows: Vec<SeriesRow>,
    /// Modes per direction.
    pub modes: usize,
    /// Grid points per side.
    pub grid: usize,
    /// $\lambda$ of the run.
    pub lambda: f64,
    /// Patches.
    pub patches: usize,
    /// How fast the sheet follows (paper §4).
    pub time_scales: TimeScales,
    /// Shortest interval between the drive's breakpoints (null without breakpoints).
    pub shortest_step: Option<f64>,
    /// Highest sinusoid frequency (null without sinusoids).
    pub highest_omega: Option<f64>,
    /// The wavenumber $k_c$ whose rate $F(k_c)$ equals the drive's fastest rate of change
    /// ($\max(\omega, 1/\Delta t_{\min})$): features finer than $\pi/k_c$ follow the drive,
    /// broader ones lag it (null when the drive never changes).
    pub following_wavenumber: Option<f64>,
    /// What the time scales mean for this drive, in words.
    pub notes: Vec<String>,
    /// Wall time of the run (ms).
    pub total_ms: f64,
}

/// The wavenumber whose rate $k^4(\lambda k^2 + 1)$ is `rate`.
fn wavenumber_of_rate(rate: f64, lambda: f64) -> f64 {
    // k^4 (lambda k^2 + 1) is increasing in k: bisect on a bracket
    let f = |k: f64| k.powi(4) * (lambda * k * k + 1.0) - rate;
    let (mut lo, mut hi) = (0.0f64, rate.powf(0.25).max(1.0));
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The deformation of a driven layout at many times, with its extremes.
#[derive(Clone, Debug)]
pub struct TimeSeries {
    /// The membrane's sides.
    pub membrane: Membrane,
    /// The deformation on the render grid at each time.
    pub frames: Vec<GridField>,
    /// The numbers of the run (`report.json`).
    pub report: TimeSeriesReport,
}

/// What [`forward_series`] at `outputs` output times needs: peak bytes and seconds by the
/// time model (for a time estimate before the run).
pub fn series_estimate(
    act: Actuators<'_>,
    settings: &ForwardSettings,
    outputs: usize,
) -> crate::resources::Estimate {
    let n = settings.grid as f64;
    let npatch = match act {
        Actuators::Patches(s) => s.patches.len(),
        Actuators::Grid(g) => g.grid.len(),
    } as f64;
    let m = settings.modes_used() as f64;
    let drive_seconds = match act {
        Actuators::Grid(g) => g.seconds(settings.modes_used()),
        Actuators::Patches(_) => 0.0,
    };
    crate::resources::Estimate {
        bytes: 8.0 * outputs as f64 * n.powi(2) + frames_bytes(settings.modes_used(), outputs, 0),
        // every output time: the modal coefficients of every patch's drive, and its
        // deformation and pressure on the grid
        seconds: outputs as f64 * 2.0 * crate::resources::cost::field_on_grid(m, n, npatch)
            + drive_seconds,
    }
}

/// Runs the forward model at sorted, strictly increasing `times`.
pub fn forward_series(
    act: Actuators<'_>,
    settings: &ForwardSettings,
    times: &[f64],
) -> Result<TimeSeries> {
    forward_series_with(act, settings, times, &|| {})
}

/// As [`forward_series`], calling `tick` once per output time as it is rendered (from
/// any thread: a progress bar's step).
pub fn forward_series_with(
    act: Actuators<'_>,
    settings: &ForwardSettings,
    times: &[f64],
    tick: &(dyn Fn() + Sync),
) -> Result<TimeSeries> {
    let start = Stopwatch::start();
    let n = settings.grid;
    crate::resources::ensure_within(
        "output times",
        times.len(),
        &|k| series_estimate(act, settings, k),
        "a forward run in time",
    )?;
    let coeffs = coefficients(act, settings, Some(times))?;
    let basis = steady_basis(settings);
    let membrane = settings.membrane;
    let results: Vec<(GridField, SeriesRow)> = coeffs
        .into_par_iter()
        .zip(times.par_iter())
        .map(|(c, t)| {
            let d = ModalField {
                membrane,
                coeffs: c,
            };
            let p = d.pressure(&basis).evaluate(n, n);
            let dg = d.evaluate(n, n);
            let e = d.extremes(&dg);
            let row = SeriesRow {
                time: *t,
                d_max: e.max.value,
                d_min: e.min.value,
                p_max: p.max(),
                p_min: p.min(),
            };
            tick();
            (dg, row)
        })
        .collect();
    let (frames, rows): (Vec<GridField>, Vec<SeriesRow>) = results.into_iter().unzip();
    let (patches, half, shortest, omega) = match act {
        Actuators::Patches(s) => {
            let half = s
                .patches
                .iter()
                .map(|p| p.half_width_x.min(p.half_width_y))
                .fold(f64::INFINITY, f64::min);
            let mut shortest: Option<f64> = None;
            let mut omega: Option<f64> = None;
            for d in &s.drives {
                for st in d.steps() {
                    for w in st.times().windows(2) {
                        shortest = Some(shortest.map_or(w[1] - w[0], |v| v.min(w[1] - w[0])));
                    }
                }
                for sn in d.sines() {
                    omega = Some(omega.map_or(sn.omega(), |v| v.max(sn.omega())));
                }
            }
            (s.patches.len(), half, shortest, omega)
        }
        Actuators::Grid(g) => {
            let half = grid_half_width(&membrane, &g.grid);
            let shortest = g.times.windows(2).map(|w| w[1] - w[0]).reduce(f64::min);
            (g.grid.len(), half, shortest, None)
        }
    };
    if rows
        .iter()
        .any(|r| !(r.d_max.is_finite() && r.d_min.is_finite()))
    {
        return Err(invalid(
            "the deformation is not finite at these settings (amplitudes or times out of range)",
        ));
    }
    let time_scales = TimeScales::new(&membrane, settings.lambda, half);
    let fastest = match (shortest, omega) {
        (Some(d), Some(w)) => Some((1.0 / d).max(w)),
        (Some(d), None) => Some(1.0 / d),
        (None, Some(w)) if w > 0.0 => Some(w),
        _ => None,
    };
    let following = fastest.map(|r| wavenumber_of_rate(r, settings.lambda));
    let mut notes = vec![];
    if let (Some(r), Some(kc)) = (fastest, following) {
        if 1.0 / r < time_scales.slowest {
            notes.push(format!(
                "the drive changes on a time scale of {:.3e}, faster than the broadest mode settles ({:.3e}): the broad part of the shape lags the drive; features finer than about {:.3} (k > {kc:.3}) follow it",
                1.0 / r,
                time_scales.slowest,
                PI / kc
            ));
        } else {
            notes.push(format!(
                "the drive changes on a time scale of {:.3e}, slower than the broadest mode settles ({:.3e}): the sheet follows it closely",
                1.0 / r,
                time_scales.slowest
            ));
        }
    }
    let report = TimeSeriesReport {
        provenance: crate::provenance::Provenance::default(),
        rows,
        modes: basis.modes_x,
        grid: n,
        lambda: settings.lambda,
        patches,
        time_scales,
        shortest_step: shortest,
        highest_omega: omega,
        following_wavenumber: following,
        notes,
        total_ms: start.ms(),
    };
    Ok(TimeSeries {
        membrane,
        frames,
        report,
    })
}

/// Parses output times: `t1,t2,...` or `start..end:step` (end included when it falls on a
/// step).
pub fn parse_times(s: &str) -> Result<Vec<f64>> {
    let bad = || {
        invalid(format!(
            "times must be a comma list `0.1,0.2` or a range `0..2:0.1` (got '{s}')"
        ))
    };
    let times = if let Some((range, step)) = s.split_once(':') {
        let (a, b) = range.split_once("..").ok_or_else(bad)?;
        let (a, b, h): (f64, f64, f64) = (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
            step.trim().parse().map_err(|_| bad())?,
        );
        if !(a.is_finite() && b.is_finite() && h.is_finite() && h > 0.0 && b >= a) {
            return Err(bad());
        }
        // counted in floating point first: a tiny step must not overflow the count
        let steps = ((b - a) / h * (1.0 + 1e-12)).floor();
        if steps.is_nan() || steps >= 100_000.0 {
            return Err(invalid(format!(
                "'{s}' asks for {:e} output times; at most 100000 (give a larger step)",
                steps + 1.0
            )));
        }
        let count = steps as usize + 1;
        (0..count).map(|i| a + h * i as f64).collect()
    } else {
        s.split(',')
            .map(|v| v.trim().parse::<f64>().map_err(|_| bad()))
            .collect::<Result<Vec<f64>>>()?
    };
    validate_times(&times, "output times")?;
    Ok(times)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_following_wavenumber_has_the_drive_rate() {
        for lambda in [0.0, 1e-3, 10.0] {
            for rate in [0.5, 40.0, 1e6] {
                let k = wavenumber_of_rate(rate, lambda);
                let f = k.powi(4) * (lambda * k * k + 1.0);
                assert!(
                    (f - rate).abs() < 1e-12 * rate,
                    "lambda {lambda} rate {rate}"
                );
            }
        }
    }

    #[test]
    fn time_scales_follow_the_paper_s_power_laws() {
        // tension-dominated: 1/F ~ k^-4 and k/F ~ k^-3; bending-dominated: k^-6 and k^-5
        let m = Membrane::default();
        let (a, b) = (
            TimeScales::new(&m, 0.0, 0.01),
            TimeScales::new(&m, 0.0, 0.02),
        );
        let slope = (a.patch_scale / b.patch_scale).ln() / 2f64.ln();
        assert!((slope + 4.0).abs() < 1e-12, "{slope}");
        let amp = (a.amplitude_ratio / b.amplitude_ratio).ln() / 2f64.ln();
        assert!((amp + 3.0).abs() < 1e-12, "{amp}");
        let (a, b) = (
            TimeScales::new(&m, 1e6, 1e-4),
            TimeScales::new(&m, 1e6, 2e-4),
        );
        let slope = (a.patch_scale / b.patch_scale).ln() / 2f64.ln();
        assert!((slope + 6.0).abs() < 1e-6, "{slope}");
    }
}
