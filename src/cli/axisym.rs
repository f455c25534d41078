//! `eoshape axisym`.

use crate::cli::prelude::*;

/// The flags of `eoshape axisym`.
#[derive(clap::Args)]
pub(crate) struct AxisymArgs {
    /// alpha = T_in / T: tension the deflection induces over the pre-tension [default: 0].
    #[arg(long, allow_negative_numbers = true)]
    alpha: Option<f64>,
    /// beta = d* / h0: deflection over the film thickness [default: 0].
    #[arg(long, allow_negative_numbers = true)]
    beta: Option<f64>,
    /// V_r of the Bessel actuation f_F = V_r J1(chi1 r / R_m) (eq. 6.11) [default: -2].
    #[arg(long, allow_negative_numbers = true, conflicts_with = "slip")]
    vr: Option<f64>,
    /// A slip profile instead: CSV of `r,f` rows from r = 0 (f = 0) to the radius.
    #[arg(long)]
    slip: Option<PathBuf>,
    /// Poisson's ratio [default: 0.5].
    #[arg(long, allow_negative_numbers = true)]
    nu: Option<f64>,
    /// R_m, the membrane's radius [default: 2].
    #[arg(long, allow_negative_numbers = true)]
    radius: Option<f64>,
    /// Time since switch-on (the steady state when absent).
    #[arg(long, allow_negative_numbers = true)]
    time: Option<f64>,
    /// Relative change of d_max and T_max under grid refinement to stop at [default: 1e-10].
    #[arg(long)]
    tolerance: Option<f64>,
    /// Output folder: report.json, profiles.csv and profiles.png (a transient adds
    /// history.csv and history.png).
    #[arg(long)]
    out: PathBuf,
}

pub(crate) fn run(a: AxisymArgs) -> Result<ExitCode> {
    let AxisymArgs {
        alpha,
        beta,
        vr,
        slip,
        nu,
        radius,
        time,
        tolerance,
        out,
        ..
    } = a;
    let slip_path = slip.clone();
    if let Some(p) = &slip_path {
        check_out(&out, &[("slip", p.as_path())])?;
    }
    let mut spec = eoshape::AxisymSpec::default();
    spec.alpha = alpha;
    spec.beta = beta;
    spec.vr = vr;
    spec.nu = nu;
    spec.radius = radius;
    spec.time = time;
    spec.tolerance = tolerance;
    if let Some(path) = slip {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
        let (mut r, mut f) = (vec![], vec![]);
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || (i == 0 && line.starts_with(|c: char| c.is_ascii_alphabetic())) {
                continue;
            }
            let v: Vec<&str> = line.split(',').collect();
            let [a, b] = v[..] else {
                anyhow::bail!("{} line {}: give `r,f`", path.display(), i + 1);
            };
            let parse = |s: &str| {
                s.trim()
                    .parse::<f64>()
                    .map_err(|e| anyhow::anyhow!("{} line {}: {e}", path.display(), i + 1))
            };
            r.push(parse(a)?);
            f.push(parse(b)?);
        }
        spec.slip = Some((r, f));
    }
    let settings = spec.settings()?;
    let mut sol = eoshape::solve_axisym(&settings)?;
    let inputs: Vec<(&str, &std::path::Path)> =
        slip_path.iter().map(|p| ("slip", p.as_path())).collect();
    sol.report.provenance = provenance(&inputs)?;
    eoshape::write_axisym(&out, &sol)?;
    emit_json(&sol.report)?;
    for w in &sol.report.warnings {
        warn(w);
    }
    let r = &sol.report;
    summary!(
        "d_max = {:.10e} (leading order {}), T_max = {:.10e} (first order {}), residual {:.1e}, refinement change {:.1e} at {} points, {:.1} ms -> {}",
        r.d_max,
        r.d0_max.map_or("-".into(), |v| format!("{v:.6e}")),
        r.tension_max,
        r.tension_first_order.map_or("-".into(), |v| format!("{v:.6e}")),
        r.residual,
        r.refinement_change,
        r.nodes,
        r.total_ms,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
