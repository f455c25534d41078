//! Resolution sweeps: every combination of D, modes, lambda and method, run in parallel,
//! with the charts that tell a user which D is good enough and what each millisecond buys.

use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

use crate::basis::Membrane;
use crate::chart::{png, svg, Panel, Series};
use crate::design::{design, DesignSettings, Modes};
use crate::error::{invalid, Result};
use crate::patches::PatchGrid;
use crate::solve::Method;
use crate::target::Target;

/// What to sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSettings {
    pub resolutions: Vec<usize>,
    pub modes: Vec<Modes>,
    pub lambdas: Vec<f64>,
    pub methods: Vec<Method>,
    pub time: Option<f64>,
    pub membrane: Membrane,
}

impl Default for SweepSettings {
    fn default() -> Self {
        SweepSettings {
            resolutions: (2..=32).collect(),
            modes: vec![Modes::default()],
            lambdas: vec![0.0],
            methods: vec![Method::Spectral],
            time: None,
            membrane: Membrane::default(),
        }
    }
}

impl SweepSettings {
    /// Checks every list is non-empty and every combination is a valid design.
    pub fn validate(&self) -> Result<()> {
        if self.resolutions.is_empty()
            || self.modes.is_empty()
            || self.lambdas.is_empty()
            || self.methods.is_empty()
        {
            return Err(invalid(
                "the sweep needs at least one resolution, modes setting, lambda and method",
            ));
        }
        for c in self.combinations() {
            c.validate()?;
        }
        Ok(())
    }

    fn combinations(&self) -> Vec<DesignSettings> {
        let mut out = Vec::new();
        for &d in &self.resolutions {
            for &modes in &self.modes {
                for &lambda in &self.lambdas {
                    for &method in &self.methods {
                        out.push(DesignSettings {
                            grid: PatchGrid::square(d),
                            modes,
                            lambda,
                            time: self.time,
                            method,
                            membrane: self.membrane,
                            ..DesignSettings::default()
                        });
                    }
                }
            }
        }
        out
    }
}

fn modes_name(m: &Modes) -> String {
    match m {
        Modes::Auto { .. } => "auto".into(),
        Modes::Fixed(m) => m.to_string(),
    }
}

/// One run of the sweep (a row of `sweep.csv`).
#[derive(Clone, Debug, Serialize)]
pub struct SweepRow {
    pub resolution: usize,
    /// The modes setting (`auto` or M) and the M used.
    pub modes_setting: String,
    pub modes: usize,
    pub lambda: f64,
    pub method: &'static str,
    pub rel_l2_error: f64,
    pub max: f64,
    pub min: f64,
    pub amplitude_min: f64,
    pub amplitude_max: f64,
    pub compute_ms: f64,
}

/// The sweep's rows and the error-against-modes study at one D.
#[derive(Clone, Debug, Serialize)]
pub struct Sweep {
    pub rows: Vec<SweepRow>,
    /// D of the modes study (the largest swept).
    pub modes_study_resolution: usize,
    /// (lambda, M, rel_l2_error) at that D with the first method.
    pub modes_study: Vec<(f64, usize, f64)>,
}

/// Runs the sweep; `tick` is called after each run (for a progress bar).
pub fn sweep(target: &Target, settings: &SweepSettings, tick: &(dyn Fn() + Sync)) -> Result<Sweep> {
    settings.validate()?;
    let combos = settings.combinations();
    let rows: Vec<SweepRow> = combos
        .par_iter()
        .map(|s| {
            let t = Instant::now();
            let d = design(target, s);
            let ms = t.elapsed().as_secs_f64() * 1e3;
            tick();
            d.map(|d| {
                let r = d.report;
                SweepRow {
                    resolution: s.grid.nx,
                    modes_setting: modes_name(&s.modes),
                    modes: r.modes,
                    lambda: s.lambda,
                    method: s.method.name(),
                    rel_l2_error: r.rel_l2_error,
                    max: r.max,
                    min: r.min,
                    amplitude_min: r.amplitude_min,
                    amplitude_max: r.amplitude_max,
                    compute_ms: ms,
                }
            })
        })
        .collect::<Result<_>>()?;
    let d = settings.resolutions.iter().copied().max().unwrap_or(2);
    let method = settings.methods[0];
    let ms: Vec<usize> = [1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0]
        .iter()
        .map(|f| ((d as f64) * f).round() as usize)
        .collect();
    let study: Vec<(f64, usize, f64)> = settings
        .lambdas
        .par_iter()
        .flat_map(|&lambda| {
            ms.par_iter()
                .map(move |&m| {
                    let s = DesignSettings {
                        grid: PatchGrid::square(d),
                        modes: Modes::Fixed(m),
                        lambda,
                        time: settings.time,
                        method,
                        membrane: settings.membrane,
                        ..DesignSettings::default()
                    };
                    design(target, &s).map(|r| (lambda, m, r.report.rel_l2_error))
                })
                .collect::<Vec<_>>()
        })
        .collect::<Result<_>>()?;
    Ok(Sweep {
        rows,
        modes_study_resolution: d,
        modes_study: study,
    })
}

impl Sweep {
    /// `sweep.csv`.
    pub fn csv(&self) -> String {
        let mut out = String::from(
            "resolution,modes,modes_setting,lambda,method,rel_l2_error,max,min,amplitude_min,amplitude_max,compute_ms\n",
        );
        for r in &self.rows {
            out.push_str(&format!(
                "{},{},{},{},{},{:e},{:e},{:e},{:e},{:e},{:.3}\n",
                r.resolution,
                r.modes,
                r.modes_setting,
                r.lambda,
                r.method,
                r.rel_l2_error,
                r.max,
                r.min,
                r.amplitude_min,
                r.amplitude_max,
                r.compute_ms
            ));
        }
        out
    }

    /// The coarsest D whose error is at most `max_error`, for each (lambda, method, modes).
    pub fn coarsest(&self, max_error: f64) -> Vec<(f64, &'static str, String, Option<usize>)> {
        let mut keys: Vec<(f64, &'static str, String)> = Vec::new();
        for r in &self.rows {
            let k = (r.lambda, r.method, r.modes_setting.clone());
            if !keys.contains(&k) {
                keys.push(k);
            }
        }
        keys.into_iter()
            .map(|(l, m, s)| {
                let d = self
                    .rows
                    .iter()
                    .filter(|r| {
                        r.lambda == l
                            && r.method == m
                            && r.modes_setting == s
                            && r.rel_l2_error <= max_error
                    })
                    .map(|r| r.resolution)
                    .min();
                (l, m, s, d)
            })
            .collect()
    }

    fn groups(&self) -> Vec<(String, Vec<&SweepRow>)> {
        let mut out: Vec<(String, Vec<&SweepRow>)> = Vec::new();
        for r in &self.rows {
            let name = format!("{} lambda={} modes={}", r.method, r.lambda, r.modes_setting);
            match out.iter_mut().find(|(n, _)| *n == name) {
                Some((_, v)) => v.push(r),
                None => out.push((name, vec![r])),
            }
        }
        for (_, v) in &mut out {
            v.sort_by_key(|r| r.resolution);
        }
        out
    }

    fn error_panels(&self) -> Vec<Panel> {
        let groups = self.groups();
        let series = |f: &dyn Fn(&SweepRow) -> f64, suffix: &str| -> Vec<Series> {
            groups
                .iter()
                .map(|(n, rows)| Series {
                    name: format!("{n}{suffix}"),
                    points: rows.iter().map(|r| (r.resolution as f64, f(r))).collect(),
                    failed: vec![false; rows.len()],
                    line: true,
                })
                .collect()
        };
        let mut extremes = series(&|r| (r.max - 1.0).abs(), " |max-1|");
        extremes.extend(series(&|r| r.min.abs(), " |min|"));
        vec![
            Panel {
                title: "relative L2 error against D".into(),
                x_label: "D".into(),
                y_label: "relative L2 error".into(),
                series: series(&|r| r.rel_l2_error, ""),
                log_x: true,
                log_y: true,
            },
            Panel {
                title: "overshoot |max - 1| and undershoot |min|".into(),
                x_label: "D".into(),
                y_label: "deviation".into(),
                series: extremes,
                log_x: true,
                log_y: true,
            },
        ]
    }

    fn speed_panels(&self) -> Vec<Panel> {
        let mut series: Vec<Series> = Vec::new();
        for (name, rows) in self.groups() {
            series.push(Series {
                name,
                points: rows
                    .iter()
                    .map(|r| (r.rel_l2_error, r.compute_ms))
                    .collect(),
                failed: vec![false; rows.len()],
                line: false,
            });
        }
        // Pareto front: no other run is both faster and more accurate
        let mut pts: Vec<(f64, f64)> = self
            .rows
            .iter()
            .map(|r| (r.rel_l2_error, r.compute_ms))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut front = Vec::new();
        let mut best_time = f64::INFINITY;
        for p in pts {
            if p.1 < best_time {
                best_time = p.1;
                front.push(p);
            }
        }
        series.push(Series {
            name: "Pareto front".into(),
            failed: vec![false; front.len()],
            points: front,
            line: true,
        });
        vec![Panel {
            title: "compute time against accuracy".into(),
            x_label: "relative L2 error".into(),
            y_label: "compute ms".into(),
            series,
            log_x: true,
            log_y: true,
        }]
    }

    fn modes_panels(&self) -> Vec<Panel> {
        let mut lambdas: Vec<f64> = self.modes_study.iter().map(|s| s.0).collect();
        lambdas.dedup();
        vec![Panel {
            title: format!(
                "error against modes M at D = {}",
                self.modes_study_resolution
            ),
            x_label: "M".into(),
            y_label: "relative L2 error".into(),
            series: lambdas
                .iter()
                .map(|&l| {
                    let pts: Vec<(f64, f64)> = self
                        .modes_study
                        .iter()
                        .filter(|s| s.0 == l)
                        .map(|s| (s.1 as f64, s.2))
                        .collect();
                    Series {
                        name: format!("lambda={l}"),
                        failed: vec![false; pts.len()],
                        points: pts,
                        line: true,
                    }
                })
                .collect(),
            log_x: true,
            log_y: true,
        }]
    }

    /// The charts as (file name, bytes): `error`, `speed-accuracy` and `modes`, PNG and SVG.
    pub fn charts(&self) -> Result<Vec<(String, Vec<u8>)>> {
        let mut out = Vec::new();
        for (name, panels, cols, w, h) in [
            ("error", self.error_panels(), 2, 1400, 600),
            ("speed-accuracy", self.speed_panels(), 1, 900, 650),
            ("modes", self.modes_panels(), 1, 900, 650),
        ] {
            out.push((format!("{name}.png"), png(&panels, cols, w, h)?));
            out.push((
                format!("{name}.svg"),
                svg(&panels, cols, w, h)?.into_bytes(),
            ));
        }
        Ok(out)
    }
}
