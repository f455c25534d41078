//! The charts of the studies: a sweep's error, speed-accuracy and modes charts, the
//! stability study's chart (the studies compute, this draws).

use crate::error::Result;
use crate::plot::chart::{png, svg, Panel, Series};
use crate::studies::stability::{StabilityRow, StabilityStudy};
use crate::studies::sweep::{Sweep, SweepRow};

impl Sweep {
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
                        .filter(|s| s.0.to_bits() == l.to_bits())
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

impl StabilityStudy {
    fn panels(&self) -> Vec<Panel> {
        let mut lambdas: Vec<f64> = self.rows.iter().map(|r| r.lambda).collect();
        lambdas.sort_by(f64::total_cmp);
        lambdas.dedup();
        let mut methods: Vec<&'static str> = Vec::new();
        for r in &self.rows {
            if !methods.contains(&r.method) {
                methods.push(r.method);
            }
        }
        lambdas
            .iter()
            .map(|&l| Panel {
                title: format!("lambda = {l}: error vs D (x = failure)"),
                x_label: "D".into(),
                y_label: "relative L2 error".into(),
                log_x: false,
                log_y: true,
                series: methods
                    .iter()
                    .map(|&m| {
                        let mut rows: Vec<&StabilityRow> = self
                            .rows
                            .iter()
                            .filter(|r| r.method == m && r.lambda.to_bits() == l.to_bits())
                            .collect();
                        rows.sort_by_key(|r| r.resolution);
                        Series {
                            name: m.to_string(),
                            points: rows
                                .iter()
                                .map(|r| (r.resolution as f64, r.rel_l2_error))
                                .collect(),
                            failed: rows.iter().map(|r| r.failed()).collect(),
                            line: true,
                        }
                    })
                    .collect(),
            })
            .collect()
    }

    /// `stability.png`: one panel per lambda, failures crossed.
    pub fn chart_png(&self) -> Result<Vec<u8>> {
        png(&self.panels(), 2, 1200, 900)
    }

    /// `stability.svg`.
    pub fn chart_svg(&self) -> Result<String> {
        svg(&self.panels(), 2, 1200, 900)
    }
}
