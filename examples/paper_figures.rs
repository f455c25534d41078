//! The paper's figures 3–6, recomputed with eoshape, as PNGs in an output folder.
//!
//! Run: `cargo run --release --example paper_figures [-- OUT_DIR]` (default `docs/figures`).

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use eoshape::{
    chart_png, cross_sections_png, design, field_png, forward, Axes, DesignSettings, FigureData,
    ForwardSettings, GridField, Membrane, Panel, Patch, PatchGrid, PatchSet, Scaling, Series,
    Target, ValueAxis,
};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

fn series(name: &str, points: Vec<(f64, f64)>) -> Series {
    Series {
        name: name.into(),
        failed: vec![false; points.len()],
        points,
        line: true,
    }
}

fn panel(title: &str, x: &str, y: &str, series: Vec<Series>, log_x: bool, log_y: bool) -> Panel {
    Panel {
        title: title.into(),
        x_label: x.into(),
        y_label: y.into(),
        series,
        log_x,
        log_y,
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

fn fig3_pair() -> PatchSet {
    let patches = vec![
        Patch::square(2.0 * PI / 5.0, PI / 2.0, PI / 10.0),
        Patch::square(3.0 * PI / 5.0, PI / 2.0, PI / 10.0),
    ];
    // two finite amplitudes for two patches: cannot fail
    PatchSet::steps(patches, &[1.0, -1.0]).expect("the Fig. 3 pair")
}

fn run(lambda: f64, time: Option<f64>, modes: usize, grid: usize) -> Res<eoshape::Forward> {
    let s = ForwardSettings::default()
        .lambda(lambda)
        .time(time)
        .modes(Some(modes))
        .grid(grid);
    Ok(forward(&fig3_pair(), &s)?)
}

fn fig3(dir: &Path) -> Res<()> {
    let m = Membrane::default();
    let at = run(1e-3, Some(0.1), 128, 257)?;
    save(
        dir,
        "fig3a-deformation-t0.1.png",
        field_png(
            &at.deformation_grid,
            &Axes::membrane((m.length, m.width)),
            "Fig. 3a: two squares, lambda = 1e-3, t = 0.1",
            "d",
        )?,
    )?;
    let mut cuts = Vec::new();
    for lambda in [1e-3, 10.0] {
        let r = run(lambda, None, 128, 257)?;
        let g = &r.deformation_grid;
        let dmax = r.report.d_max;
        let pts = (0..g.nx)
            .map(|i| (PI * i as f64 / (g.nx - 1) as f64, g.at(i, g.ny / 2) / dmax))
            .collect();
        cuts.push(series(
            &format!("lambda = {lambda} (d_max = {dmax:.2e})"),
            pts,
        ));
    }
    save(
        dir,
        "fig3b-cross-sections.png",
        chart_png(
            &[panel(
                "Fig. 3b: steady d / d_max along x at y = pi/2",
                "x",
                "d / d_max",
                cuts,
                false,
                false,
            )],
            1,
            900,
            500,
        )?,
    )?;
    let times: Vec<f64> = (0..40)
        .map(|i| 10f64.powf(-5.0 + 5.0 * i as f64 / 39.0))
        .collect();
    let mut dmax = Vec::new();
    let mut pmax = Vec::new();
    for &t in &times {
        let r = run(1e-3, Some(t), 128, 129)?.report;
        dmax.push((t, r.d_max));
        pmax.push((t, r.p_max));
    }
    save(
        dir,
        "fig3cd-maxima-against-time.png",
        chart_png(
            &[
                panel(
                    "Fig. 3c: d_max against t (lambda = 1e-3)",
                    "t",
                    "d_max",
                    vec![series("d_max", dmax)],
                    true,
                    false,
                ),
                panel(
                    "Fig. 3d: p_max against t (lambda = 1e-3)",
                    "t",
                    "p_max",
                    vec![series("p_max", pmax)],
                    true,
                    false,
                ),
            ],
            2,
            1200,
            500,
        )?,
    )?;
    Ok(())
}

fn fig4(dir: &Path) -> Res<()> {
    let ks: Vec<f64> = (0..60).map(|i| 10f64.powf(2.0 * i as f64 / 59.0)).collect();
    let (mut amp, mut tau) = (Vec::new(), Vec::new());
    for h in [10e-6, 100e-6, 1e-3] {
        let sheet = eoshape::Sheet {
            length: 0.04,
            width: 0.04,
            thickness: h,
            youngs_modulus: 0.3e9,
            poisson_ratio: 0.5,
            tension: 15.0,
        };
        let fluid = eoshape::Fluid {
            film_thickness: 100e-6,
            viscosity: 1e-3,
            permittivity: 7.08e-10,
        };
        let sc = Scaling::new(&sheet, &fluid);
        amp.push(series(
            &format!("h_m = {} µm", h * 1e6),
            ks.iter()
                .map(|&k| (k, sc.sine_amplitude(k, 1.0, -0.07, 1e4).abs()))
                .collect(),
        ));
        tau.push(series(
            &format!("h_m = {} µm", h * 1e6),
            ks.iter().map(|&k| (k, sc.sine_timescale(k, 1.0))).collect(),
        ));
    }
    let slope = |name: &str, p: f64, k0: f64, v0: f64| {
        series(
            name,
            [k0, 100.0]
                .iter()
                .map(|&k| (k, v0 * (k / k0).powf(p)))
                .collect(),
        )
    };
    let (a10, t10) = (amp[0].points[30].1, tau[0].points[30].1);
    let (a1m, t1m) = (amp[2].points[30].1, tau[2].points[30].1);
    amp.push(slope("k^-3", -3.0, ks[30], a10 * 2.0));
    amp.push(slope("k^-5", -5.0, ks[30], a1m / 2.0));
    tau.push(slope("k^-4", -4.0, ks[30], t10 * 2.0));
    tau.push(slope("k^-6", -6.0, ks[30], t1m / 2.0));
    save(
        dir,
        "fig4-amplitude-and-timescale.png",
        chart_png(
            &[
                panel(
                    "Fig. 4b: |d0| against k_x",
                    "k_x",
                    "|d0| [m]",
                    amp,
                    true,
                    true,
                ),
                panel(
                    "Fig. 4c: tau0 against k_x",
                    "k_x",
                    "tau0 [s]",
                    tau,
                    true,
                    true,
                ),
            ],
            2,
            1300,
            550,
        )?,
    )?;
    Ok(())
}

fn fig5(dir: &Path) -> Res<()> {
    let m = Membrane::default();
    let n = 257;
    let target = Target::Bump;
    let values: Vec<f64> = (0..n * n)
        .map(|k| {
            let (r, c) = (k / n, k % n);
            target.value_at(
                &m,
                PI * c as f64 / (n - 1) as f64,
                PI * (n - 1 - r) as f64 / (n - 1) as f64,
            )
        })
        .collect();
    save(
        dir,
        "fig5a-target.png",
        field_png(
            &GridField {
                nx: n,
                ny: n,
                values,
            },
            &Axes::membrane((PI, PI)),
            "Fig. 5a: the bump (eq. 5.4)",
            "d",
        )?,
    )?;
    // the target goes last, drawn over the designs that agree with it
    let target_series = series(
        "target",
        (0..n)
            .map(|i| {
                let x = PI * i as f64 / (n - 1) as f64;
                (x, target.value_at(&m, x, PI / 2.0))
            })
            .collect(),
    );
    let mut along = vec![];
    for d in [4, 6, 8] {
        let des = design(
            &target,
            &DesignSettings::default().grid(PatchGrid::square(d)),
        )?;
        if d == 4 {
            save(
                dir,
                "fig5b-design-d4.png",
                field_png(
                    &des.rendered,
                    &Axes::membrane((PI, PI)),
                    &format!("Fig. 5b: D = 4 design, max {:.4}", des.report.max),
                    "d",
                )?,
            )?;
        }
        let g = &des.rendered;
        along.push(series(
            &format!("D = {d} (max {:.4})", des.report.max),
            (0..g.nx)
                .map(|i| (PI * i as f64 / (g.nx - 1) as f64, g.at(i, g.ny / 2)))
                .collect(),
        ));
    }
    along.push(target_series);
    save(
        dir,
        "fig5ef-cross-sections.png",
        chart_png(
            &[panel(
                "Fig. 5e-f: through the centre (x; y is the same by symmetry)",
                "x",
                "d",
                along,
                false,
                false,
            )],
            1,
            900,
            500,
        )?,
    )?;
    Ok(())
}

fn fig6(dir: &Path) -> Res<()> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel.png");
    let target = Target::from_image_path(&path, false)?;
    let des = design(&target, &DesignSettings::default())?;
    let m = Membrane::default();
    save(
        dir,
        "fig6b-step-channel-d28.png",
        field_png(
            &des.rendered,
            &Axes::membrane((PI, PI)),
            &format!(
                "Fig. 6b: step channel, D = 28, max {:.3}, min {:.3}",
                des.report.max, des.report.min
            ),
            "d",
        )?,
    )?;
    save(
        dir,
        "fig6c-cross-sections.png",
        cross_sections_png(
            &des.rendered,
            &|x, y| target.value_at(&m, x, y),
            &Axes::membrane((PI, PI)),
            &ValueAxis::plain(),
        )?,
    )?;
    Ok(())
}

fn main() -> Res<()> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "docs/figures".into()),
    );
    std::fs::create_dir_all(&dir)?;
    FigureData::start();
    fig3(&dir)?;
    fig4(&dir)?;
    fig5(&dir)?;
    fig6(&dir)?;
    Ok(())
}
