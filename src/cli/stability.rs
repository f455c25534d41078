//! `eoshape stability`.

use crate::cli::prelude::*;

/// The flags of `eoshape stability`.
#[derive(clap::Args)]
pub(crate) struct StabilityArgs {
    /// An image (black = raised), an array (.npy, .npz, .csv) or `bump` (the default).
    target: Option<String>,
    /// Resolutions: `4,6,8`, `4..48` or `4..48:4`.
    #[arg(long, default_value = "4..48:4")]
    resolutions: Resolutions,
    /// Bending ratios, comma separated.
    #[arg(long, default_value = "0,1e-3,1,10", allow_hyphen_values = true)]
    lambda: Numbers,
    /// Methods, comma separated (`--methods` is the old spelling).
    #[arg(
        long = "method",
        alias = "methods",
        default_value = "spectral,normal,eig-threshold,gauge,orthogonal,tikhonov",
        value_delimiter = ',',
        value_parser = method_parser()
    )]
    methods: Vec<Method>,
    #[command(flatten)]
    read: ReadArgs,
    /// Output folder: stability.csv and stability.png/.svg.
    #[arg(long)]
    out: PathBuf,
}

pub(crate) fn run(a: StabilityArgs) -> Result<ExitCode> {
    let StabilityArgs {
        target,
        resolutions,
        lambda,
        methods,
        read,
        out,
        ..
    } = a;
    let settings = StabilitySettings::default()
        .resolutions(resolutions.0)
        .lambdas(lambda.0)
        .methods(methods);
    settings.validate()?;
    let target_name = target.as_deref().unwrap_or("bump");
    check_out(&out, &[("target", std::path::Path::new(target_name))])?;
    let target = Target::open(target_name, read.options())?;
    let progress = Progress::new(settings.resolutions.len() * settings.lambdas.len());
    let study = eoshape::stability_with(&target, &settings, &|| progress.tick())?;
    progress.finish();
    eoshape::write_stability(&out, &study)?;
    emit_json(&study.rows)?;
    let failures = study.rows.iter().filter(|r| r.failed()).count();
    summary!(
        "{} runs, {failures} failures (breakdown, rank loss, residual or >1% excess error) -> {}",
        study.rows.len(),
        out.display()
    );
    for m in &settings.methods {
        let fails: Vec<String> = study
            .rows
            .iter()
            .filter(|r| r.method == m.name() && r.failed())
            .map(|r| format!("D={} lambda={} ({})", r.resolution, r.lambda, r.status))
            .collect();
        if !fails.is_empty() {
            summary!("  {}: fails at {}", m.name(), fails.join(", "));
        }
    }
    Ok(ExitCode::SUCCESS)
}
