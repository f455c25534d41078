//! The stability study: every method against every $(D, \lambda)$, and where each fails.
//!
//! A method *fails* at a point when it breaks down (`normal`'s Cholesky), uses a rank below
//! $D^2 - D$, leaves a normal-equation residual far above rounding, or returns an error
//! more than 1 % above the reference at that point.
//!
//! The reference is the exact optimum of the dense methods' own truncated problem: the
//! spectral solve ([`crate::problem::spectral`]) of the same modal block (same $M$, same target
//! coefficients), so the excess error and the amplitude deviation
//! $\\|a - a_{\text{ref}}\\|/\\|a_{\text{ref}}\\|$ measure the solver alone. The `spectral` row
//! itself is the default design, with its own (larger) automatic mode count and its error
//! evaluated over all of its modes; its excess against the reference is reported but not
//! counted as a failure, since the dense route's far-block error leaves out the design's
//! aliased deformation beyond the far block (for the smooth bump at $D \ge 24$ that makes
//! the dense figure 2–9 % lower than the same amplitudes' error over the spectral modes).

use crate::stopwatch::Stopwatch;
use rayon::prelude::*;
use serde::Serialize;

use crate::design::{design, evaluate, setup, DesignSettings, Modes};
use crate::error::{invalid, Result};
use crate::model::patches::PatchGrid;
use crate::solvers::methods::{residual_lost, solve_design};
use crate::solvers::solve::Method;
use crate::target::Target;

/// What to study.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct StabilitySettings {
    /// Resolutions D to run.
    pub resolutions: Vec<usize>,
    /// $\lambda$ values to run.
    pub lambdas: Vec<f64>,
    /// Methods to compare.
    pub methods: Vec<Method>,
    /// Excess error over the best method that counts as a failure (0.01 = 1 %).
    pub excess_threshold: f64,
}

impl Default for StabilitySettings {
    fn default() -> Self {
        StabilitySettings {
            resolutions: (4..=48).step_by(4).collect(),
            lambdas: vec![0.0, 1e-3, 1.0, 10.0],
            methods: Method::ALL.to_vec(),
            excess_threshold: 0.01,
        }
    }
}

impl StabilitySettings {
    /// Checks the lists are non-empty and each value is usable.
    pub fn validate(&self) -> Result<()> {
        if self.resolutions.is_empty() || self.lambdas.is_empty() || self.methods.is_empty() {
            return Err(invalid(
                "the study needs at least one resolution, lambda and method",
            ));
        }
        for &d in &self.resolutions {
            PatchGrid::square(d).validate()?;
        }
        for &l in &self.lambdas {
            crate::model::basis::validate_lambda_time(l, None)?;
        }
        Ok(())
    }
}

/// One (method, lambda, D) point of the study.
#[derive(Clone, Debug, Serialize)]
pub struct StabilityRow {
    /// The method (its CLI name).
    pub method: &'static str,
    /// $\lambda$.
    pub lambda: f64,
    /// D.
    pub resolution: usize,
    /// Modes of the problem.
    pub modes: usize,
    /// Rank the solve used.
    pub rank: usize,
    /// $D^2 - D$: the directions a design can use.
    pub gauge_free_dim: usize,
    /// $\\|d - t\\| / \\|t\\|$.
    pub rel_l2_error: f64,
    /// The reference error at this (D, lambda): the exact optimum of the dense route's
    /// truncated problem, or the best of the methods when that could not be formed.
    pub best_rel_l2_error: f64,
    /// rel_l2_error / best - 1.
    pub excess_error: f64,
    /// $\\|a - a_{\text{ref}}\\|/\\|a_{\text{ref}}\\|$ against the reference amplitudes (NaN
    /// without a reference or a design).
    pub amplitude_deviation: f64,
    /// $\\|a\\|\_2$.
    pub amplitude_norm: f64,
    /// The solve's condition estimate.
    pub condition_estimate: f64,
    /// The solve's relative residual.
    pub residual_check: f64,
    /// Wall time of the design (ms).
    pub time_ms: f64,
    /// How the method fared.
    pub status: StabilityStatus,
}

/// How a method fared at one point of the study.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum StabilityStatus {
    /// Within its error of the best method, full rank, residual sound.
    Ok,
    /// The method reported a breakdown (no usable answer).
    Breakdown,
    /// Fewer gauge-free directions than the grid has.
    RankLoss,
    /// The residual check says accuracy was lost.
    Residual,
    /// More error than the best method by more than the study's tolerance.
    ExcessError,
    /// The design failed with this error.
    Error(String),
}

impl std::fmt::Display for StabilityStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StabilityStatus::Ok => f.write_str("ok"),
            StabilityStatus::Breakdown => f.write_str("breakdown"),
            StabilityStatus::RankLoss => f.write_str("rank loss"),
            StabilityStatus::Residual => f.write_str("residual"),
            StabilityStatus::ExcessError => f.write_str("excess error"),
            StabilityStatus::Error(e) => write!(f, "error: {e}"),
        }
    }
}

impl StabilityRow {
    /// True when the method failed at this point.
    pub fn failed(&self) -> bool {
        self.status != StabilityStatus::Ok
    }
}

/// The study's rows.
#[derive(Clone, Debug, Serialize)]
pub struct StabilityStudy {
    /// What was designed for.
    pub target: String,
    /// One row per method, D and $\lambda$.
    pub rows: Vec<StabilityRow>,
}

/// Runs every method at every (D, lambda); (D, lambda) pairs run in parallel, the methods
/// of one pair one after another, so times include the other core's load.
///
/// ```
/// use eoshape::{stability, Method, StabilitySettings, Target};
/// let settings = StabilitySettings::default()
///     .resolutions(vec![6])
///     .lambdas(vec![0.0])
///     .methods(vec![Method::Gauge, Method::Orthogonal]);
/// let study = stability(&Target::Bump, &settings).unwrap();
/// assert_eq!(study.rows.len(), 2);
/// // two exact routes to the same least-squares optimum
/// let (g, o) = (study.rows[0].rel_l2_error, study.rows[1].rel_l2_error);
/// assert!((g - o).abs() <= 1e-9 * o);
/// ```
pub fn stability(target: &Target, settings: &StabilitySettings) -> Result<StabilityStudy> {
    stability_with(target, settings, &|| {})
}

/// [`stability`], calling `tick` after each (D, lambda) (for a progress bar).
pub fn stability_with(
    target: &Target,
    settings: &StabilitySettings,
    tick: &(dyn Fn() + Sync),
) -> Result<StabilityStudy> {
    target.validate()?;
    settings.validate()?;
    // a blank target fails every row the same way: refuse it once, up front
    crate::design::target_norm_sq(target, &crate::model::basis::Membrane::default())?;
    let pairs: Vec<(usize, f64)> = settings
        .resolutions
        .iter()
        .flat_map(|&d| settings.lambdas.iter().map(move |&l| (d, l)))
        .collect();
    // every run must fit the memory before any starts: a study whose runs cannot even
    // allocate is refused whole, not reported as a table of failures
    let mut seconds = Vec::with_capacity(pairs.len());
    let mut bytes = Vec::with_capacity(pairs.len());
    for &(d, lambda) in &pairs {
        let mut total = 0.0;
        // a pair's peak: its reference (a gauge setup), then its methods one at a time
        let reference = DesignSettings {
            grid: PatchGrid::square(d),
            lambda,
            method: Method::Gauge,
            ..DesignSettings::default()
        };
        let mut most = crate::design::check_resources(target, &reference)?.bytes;
        for &method in &settings.methods {
            let s = DesignSettings {
                grid: PatchGrid::square(d),
                lambda,
                method,
                ..DesignSettings::default()
            };
            let e = crate::design::check_resources(target, &s)?;
            total += e.seconds;
            most = most.max(e.bytes);
        }
        seconds.push(total);
        bytes.push(most);
    }
    crate::resources::ensure_total_time("the stability study", &seconds)?;
    // the pairs run side by side, one per worker thread: the largest of them at once
    bytes.sort_by(|a, b| b.total_cmp(a));
    let together: f64 = bytes.iter().take(rayon::current_num_threads()).sum();
    crate::resources::ensure_bytes("the stability study's pairs running side by side", together)?;
    let groups: Vec<Vec<StabilityRow>> = pairs
        .par_iter()
        .map(|&(d, lambda)| {
            let reference = reference(target, d, lambda);
            let (mut rows, amps): (Vec<StabilityRow>, Vec<Option<Vec<f64>>>) = settings
                .methods
                .iter()
                .map(|&m| run_one(target, d, lambda, m))
                .unzip();
            let best = reference.as_ref().map_or_else(
                || {
                    rows.iter()
                        .filter(|r| {
                            r.status != StabilityStatus::Breakdown && r.rel_l2_error.is_finite()
                        })
                        .map(|r| r.rel_l2_error)
                        .fold(f64::INFINITY, f64::min)
                },
                |(e, _)| *e,
            );
            for (r, a) in rows.iter_mut().zip(&amps) {
                r.best_rel_l2_error = best;
                r.excess_error = r.rel_l2_error / best - 1.0;
                r.amplitude_deviation = match (&reference, a) {
                    (Some((_, ar)), Some(a)) => {
                        let nr = ar.iter().map(|v| v * v).sum::<f64>().sqrt();
                        let diff = a
                            .iter()
                            .zip(ar)
                            .map(|(x, y)| (x - y).powi(2))
                            .sum::<f64>()
                            .sqrt();
                        diff / nr
                    }
                    _ => f64::NAN,
                };
                // the spectral row has its own modes and evaluates its error over all of them;
                // the reference is the dense route's far-block figure, which leaves out the
                // design's aliased deformation (optimistic by up to ~9 % for the smooth bump),
                // so the spectral row's excess is reported, not judged
                if r.status == StabilityStatus::Ok
                    && r.method != Method::Spectral.name()
                    && r.excess_error > settings.excess_threshold
                {
                    r.status = StabilityStatus::ExcessError;
                }
            }
            tick();
            rows
        })
        .collect();
    Ok(StabilityStudy {
        target: target.describe(),
        rows: groups.into_iter().flatten().collect(),
    })
}

/// The exact optimum of the dense route's truncated problem at (D, lambda): its error and
/// amplitudes.
fn reference(target: &Target, d: usize, lambda: f64) -> Option<(f64, Vec<f64>)> {
    let s = DesignSettings {
        grid: PatchGrid::square(d),
        modes: Modes::default(),
        lambda,
        method: Method::Gauge,
        ..DesignSettings::default()
    };
    let su = setup(target, &s).ok()?;
    let out = solve_design(&su, Method::Spectral, None).ok()?;
    let ev = evaluate(&su, &out.amplitudes, 3);
    Some((ev.rel_l2_error, out.amplitudes))
}

fn run_one(
    target: &Target,
    d: usize,
    lambda: f64,
    method: Method,
) -> (StabilityRow, Option<Vec<f64>>) {
    let s = DesignSettings {
        grid: PatchGrid::square(d),
        modes: Modes::default(),
        lambda,
        method,
        ..DesignSettings::default()
    };
    let t = Stopwatch::start();
    let result = design(target, &s);
    let time_ms = t.ms();
    let dim = d * (d - 1);
    match result {
        Ok(des) => {
            let amplitudes = (!des.report.failed).then(|| des.amplitudes.clone());
            let r = des.report;
            let status = if r.failed {
                StabilityStatus::Breakdown
            } else if r.rank < dim {
                StabilityStatus::RankLoss
            } else if r.residual_check.is_some_and(residual_lost) {
                StabilityStatus::Residual
            } else {
                StabilityStatus::Ok
            };
            let row = StabilityRow {
                method: method.name(),
                lambda,
                resolution: d,
                modes: r.modes,
                rank: r.rank,
                gauge_free_dim: dim,
                rel_l2_error: r.rel_l2_error,
                best_rel_l2_error: f64::NAN,
                excess_error: f64::NAN,
                amplitude_deviation: f64::NAN,
                amplitude_norm: r.amplitude_norm,
                condition_estimate: r.condition_estimate.unwrap_or(f64::NAN),
                residual_check: r.residual_check.unwrap_or(f64::NAN),
                time_ms,
                status,
            };
            (row, amplitudes)
        }
        Err(e) => (
            StabilityRow {
                method: method.name(),
                lambda,
                resolution: d,
                modes: 0,
                rank: 0,
                gauge_free_dim: dim,
                rel_l2_error: f64::NAN,
                best_rel_l2_error: f64::NAN,
                excess_error: f64::NAN,
                amplitude_deviation: f64::NAN,
                amplitude_norm: f64::NAN,
                condition_estimate: f64::NAN,
                residual_check: f64::NAN,
                time_ms,
                status: StabilityStatus::Error(e.to_string()),
            },
            None,
        ),
    }
}

impl StabilityStudy {
    /// `stability.csv` (RFC 4180: a field with a comma or quote is quoted).
    pub fn csv(&self) -> String {
        let head = [
            "method",
            "lambda",
            "resolution",
            "modes",
            "rank",
            "gauge_free_dim",
            "rel_l2_error",
            "best_rel_l2_error",
            "excess_error",
            "amplitude_deviation",
            "amplitude_norm",
            "condition_estimate",
            "residual_check",
            "time_ms",
            "status",
        ];
        super::csv_text(
            &head,
            self.rows.iter().map(|r| {
                vec![
                    r.method.to_string(),
                    r.lambda.to_string(),
                    r.resolution.to_string(),
                    r.modes.to_string(),
                    r.rank.to_string(),
                    r.gauge_free_dim.to_string(),
                    format!("{:e}", r.rel_l2_error),
                    format!("{:e}", r.best_rel_l2_error),
                    format!("{:e}", r.excess_error),
                    format!("{:e}", r.amplitude_deviation),
                    format!("{:e}", r.amplitude_norm),
                    format!("{:e}", r.condition_estimate),
                    format!("{:e}", r.residual_check),
                    format!("{:.3}", r.time_ms),
                    r.status.to_string(),
                ]
            }),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_error_with_commas_and_quotes_stays_one_field_of_the_csv() {
        let e = "cannot read \"a,b.png\": no such file, or directory";
        let row = StabilityRow {
            method: "gauge",
            lambda: 0.0,
            resolution: 4,
            modes: 0,
            rank: 0,
            gauge_free_dim: 12,
            rel_l2_error: f64::NAN,
            best_rel_l2_error: f64::NAN,
            excess_error: f64::NAN,
            amplitude_deviation: f64::NAN,
            amplitude_norm: f64::NAN,
            condition_estimate: f64::NAN,
            residual_check: f64::NAN,
            time_ms: 1.0,
            status: StabilityStatus::Error(e.into()),
        };
        let study = StabilityStudy {
            target: "bump".into(),
            rows: vec![row],
        };
        let text = study.csv();
        let mut r = csv::Reader::from_reader(text.as_bytes());
        let head = r.headers().unwrap().clone();
        let recs: Vec<csv::StringRecord> = r.records().map(|x| x.unwrap()).collect();
        assert_eq!(recs.len(), 1);
        assert_eq!(recs[0].len(), head.len());
        assert_eq!(&recs[0][head.len() - 1], format!("error: {e}"));
        assert_eq!(&recs[0][0], "gauge");
        // statuses serialise as snake_case names
        let ok = serde_json::to_string(&StabilityStatus::RankLoss).unwrap();
        assert_eq!(ok, "\"rank_loss\"");
    }
}
