//! Recomputes the paper's Figs. 7–9 (§6, the nonlinear axisymmetric membrane) into
//! `docs/figures/fig7-*.png`, `fig8-*.png` and `fig9-*.png`, and prints the numbers the
//! README quotes. All runs use the paper's V_r = -2, nu = 0.5, R_m = 2.
//!
//! Run: `cargo run --release --example nonlinear_figures [-- OUT_DIR]` (default
//! `docs/figures`).

use eoshape::axisym::asymptotic::Asymptotics;
use eoshape::{
    chart_png, solve_steady, solve_transient, sweep_alpha, AxisymSettings, FigureData, Panel,
    Series,
};
use std::path::Path;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// A series; markers only (`line` false) show at most about 30 points, every k-th of a
/// reference curve sampled on the solver's fine grid, so that they stay apart and the
/// numerical line under them shows.
fn line(name: &str, points: Vec<(f64, f64)>, line: bool) -> Series {
    let points: Vec<(f64, f64)> = if line {
        points
    } else {
        let every = points.len().div_ceil(30).max(1);
        points.into_iter().step_by(every).collect()
    };
    Series {
        name: name.into(),
        failed: vec![false; points.len()],
        points,
        line,
    }
}

fn panel(title: &str, x: &str, y: &str, series: Vec<Series>, log: bool) -> Panel {
    Panel {
        title: title.into(),
        x_label: x.into(),
        y_label: y.into(),
        series,
        log_x: log,
        log_y: log,
    }
}

/// Writes a figure and prints the digest of the data it was drawn from
/// (`figure-data NAME DIGEST`, what `scripts/figures --check` compares).
fn save(dir: &Path, name: &str, bytes: Vec<u8>) -> Res<()> {
    std::fs::write(dir.join(name), bytes)?;
    let digest = FigureData::take().unwrap_or_default();
    println!("figure-data {name} {digest}");
    Ok(())
}

#[expect(
    clippy::too_many_lines,
    reason = "an example: the figures of the nonlinear regime drawn one after another"
)]
fn main() -> Res<()> {
    let figs = std::env::args().nth(1).map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/figures"),
        std::path::PathBuf::from,
    );
    std::fs::create_dir_all(&figs)?;
    FigureData::start();
    let a = Asymptotics {
        vr: -2.0,
        nu: 0.5,
        radius: 2.0,
    };
    let base = AxisymSettings::default();

    // Fig. 7: beta = 0, weak nonlinearity of the induced tension
    let alphas: Vec<f64> = (0..=20).map(|k| k as f64 * 0.1).collect();
    let rows = sweep_alpha(&base, &alphas)?;
    let d0 = a.d0(0.0, None);
    let d1 = a.d1_steady(0.0);
    let t1 = a.t1_max(None);
    let fig7a = panel(
        "Fig. 7a: steady d_max against alpha (beta = 0)",
        "alpha",
        "d_max",
        vec![
            line(
                "numerical",
                rows.iter().map(|r| (r.alpha, r.d_max)).collect(),
                false,
            ),
            line(
                "leading order",
                alphas.iter().map(|x| (*x, d0)).collect(),
                true,
            ),
            line(
                "first order",
                alphas.iter().map(|x| (*x, d0 + x * d1)).collect(),
                true,
            ),
        ],
        false,
    );
    let fig7b = panel(
        "Fig. 7b: steady T_max against alpha (beta = 0)",
        "alpha",
        "T_max",
        vec![
            line(
                "numerical",
                rows.iter().map(|r| (r.alpha, r.tension_max)).collect(),
                false,
            ),
            line(
                "leading order",
                alphas.iter().map(|x| (*x, 1.0)).collect(),
                true,
            ),
            line(
                "first order",
                alphas.iter().map(|x| (*x, 1.0 + x * t1)).collect(),
                true,
            ),
        ],
        false,
    );
    let mut prof_d = vec![];
    let mut prof_t = vec![];
    for alpha in [0.0, 0.5, 1.0] {
        let s = solve_steady(&base.clone().alpha(alpha))?;
        let p = &s.profiles;
        prof_d.push(line(
            &format!("alpha = {alpha}"),
            p.r.iter().copied().zip(p.d.iter().copied()).collect(),
            true,
        ));
        prof_d.push(line(
            "",
            p.r.iter()
                .map(|r| (*r, a.d0(*r, None) + alpha * a.d1_steady(*r)))
                .collect(),
            false,
        ));
        prof_t.push(line(
            &format!("alpha = {alpha}"),
            p.r.iter().copied().zip(p.tension.iter().copied()).collect(),
            true,
        ));
        prof_t.push(line(
            "",
            p.r.iter()
                .map(|r| (*r, 1.0 + alpha * a.t1(*r, None)))
                .collect(),
            false,
        ));
    }
    let fig7c = panel(
        "Fig. 7c: steady deflection (markers: first order)",
        "r",
        "d",
        prof_d,
        false,
    );
    let fig7d = panel(
        "Fig. 7d: steady tension (markers: first order)",
        "r",
        "T_r",
        prof_t,
        false,
    );
    save(
        &figs,
        "fig7-weak-nonlinearity.png",
        chart_png(&[fig7a, fig7b, fig7c, fig7d], 2, 1400, 1000)?,
    )?;
    for r in rows.iter().filter(|r| [0.5, 1.0, 2.0].contains(&r.alpha)) {
        println!(
            "Fig. 7: alpha {}: d_max {:.5} (first order {:.5}), T_max {:.5} (first order {:.5})",
            r.alpha,
            r.d_max,
            d0 + r.alpha * d1,
            r.tension_max,
            1.0 + r.alpha * t1
        );
    }

    // Fig. 8: alpha = 0, the film's nonlinearity in time
    let times = [0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 4.0];
    let mut fig8 = vec![];
    for beta in [0.0, 0.1] {
        let s = base.clone().beta(beta).time(Some(4.0));
        let (_, profiles) = solve_transient(&s, &times)?;
        let mut series = vec![];
        for (t, p) in times.iter().zip(&profiles) {
            series.push(line(
                &format!("t = {t}"),
                p.r.iter().copied().zip(p.d.iter().copied()).collect(),
                true,
            ));
            if let Some(d0) = &p.d0 {
                series.push(line(
                    "",
                    p.r.iter().copied().zip(d0.iter().copied()).collect(),
                    false,
                ));
            }
        }
        fig8.push(panel(
            &format!(
                "Fig. 8{}: d(r, t), beta = {beta} (markers: eq. 6.12)",
                if beta == 0.0 { "a" } else { "b" }
            ),
            "r",
            "d",
            series,
            false,
        ));
    }
    let mut hist = vec![];
    for beta in [0.0, 0.1, 0.2, 0.5] {
        let (sol, _) = solve_transient(&base.clone().beta(beta).time(Some(4.0)), &[])?;
        println!(
            "Fig. 8c: beta {beta}: d_max(4) = {:.5} ({} steps, volume balance {:.1e})",
            sol.report.d_max,
            sol.report.time_steps.unwrap_or(0),
            sol.report.volume_balance.unwrap_or(f64::NAN)
        );
        hist.push(line(&format!("beta = {beta}"), sol.history.clone(), true));
    }
    hist.push(line(
        "eq. 6.12",
        (0..=80)
            .map(|k| {
                let t = 0.05 * k as f64;
                (t, a.d0(0.0, Some(t)))
            })
            .collect(),
        false,
    ));
    fig8.push(panel(
        "Fig. 8c: d_max(t), alpha = 0",
        "t",
        "d_max",
        hist,
        false,
    ));
    let betas: Vec<f64> = (0..=10).map(|k| 0.1 * k as f64).collect();
    let mut bd = vec![];
    for alpha in [0.0, 2.0, 8.0] {
        let mut pts = vec![];
        for &beta in &betas {
            let r = solve_steady(&base.clone().alpha(alpha).beta(beta))?.report;
            pts.push((beta, r.beta_d_max));
            if (beta - 0.1).abs() < 1e-12 {
                println!(
                    "Fig. 8d: alpha {alpha}, beta 0.1: |d_num - d0| / d_num = {:.4}",
                    (r.d_max - d0).abs() / r.d_max
                );
            }
        }
        bd.push(line(&format!("alpha = {alpha}"), pts, false));
    }
    bd.push(line(
        "eq. 6.12",
        betas.iter().map(|b| (*b, b * d0)).collect(),
        true,
    ));
    fig8.push(panel(
        "Fig. 8d: beta d_max against beta",
        "beta",
        "beta d_max",
        bd,
        false,
    ));
    save(
        &figs,
        "fig8-film-nonlinearity.png",
        chart_png(&fig8, 2, 1400, 1000)?,
    )?;

    // Fig. 9: large alpha
    let alphas: Vec<f64> = (0..=30)
        .map(|k| 10f64.powf(-2.0 + 7.0 * k as f64 / 30.0))
        .collect();
    let (mut fd, mut ft) = (vec![], vec![]);
    for beta in [0.1, 0.5, 1.0] {
        let t0 = std::time::Instant::now();
        let rows = sweep_alpha(&base.clone().beta(beta), &alphas)?;
        println!(
            "Fig. 9 sweep, beta {beta}: {} alphas in {:.1} ms",
            rows.len(),
            t0.elapsed().as_secs_f64() * 1e3
        );
        for target in [10.0, 100.0, 1e3, 1e4, 1e5] {
            if let Some(k) = rows.iter().position(|r| r.alpha >= target * 0.999) {
                if k > 0 {
                    let (p, q) = (&rows[k - 1], &rows[k]);
                    let l = (q.alpha / p.alpha).ln();
                    println!(
                        "  alpha {:.0e}: slope of beta d_max {:.4}, of T_max {:.4}",
                        q.alpha,
                        (q.beta_d_max / p.beta_d_max).ln() / l,
                        (q.tension_max / p.tension_max).ln() / l
                    );
                }
            }
        }
        fd.push(line(
            &format!("beta = {beta}"),
            rows.iter().map(|r| (r.alpha, r.beta_d_max)).collect(),
            true,
        ));
        ft.push(line(
            &format!("beta = {beta}"),
            rows.iter().map(|r| (r.alpha, r.tension_max)).collect(),
            true,
        ));
    }
    save(
        &figs,
        "fig9-large-alpha.png",
        chart_png(
            &[
                panel(
                    "Fig. 9a: beta d_max against alpha",
                    "alpha",
                    "beta d_max",
                    fd,
                    true,
                ),
                panel("Fig. 9b: T_max against alpha", "alpha", "T_max", ft, true),
            ],
            2,
            1400,
            560,
        )?,
    )?;
    Ok(())
}
