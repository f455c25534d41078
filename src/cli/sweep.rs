//! `eoshape sweep`.

use crate::cli::prelude::*;

/// The flags of `eoshape sweep`.
#[derive(clap::Args)]
pub(crate) struct SweepArgs {
    /// An image (black = raised), an array (.npy, .npz, .csv) or `bump`.
    target: String,
    /// Resolutions: `4,6,8`, `2..32` or `2..32:2`.
    #[arg(long)]
    resolutions: Resolutions,
    /// Electrode width over pitch at every resolution, F or FX,FY in (0, 1] [default: 1].
    #[arg(long, allow_negative_numbers = true)]
    fill: Option<eoshape::Fill>,
    /// `auto` or a comma list of mode counts (`auto,64,128` mixes both).
    #[arg(long, default_value = "auto", value_delimiter = ',')]
    modes: Vec<eoshape::ModesSpec>,
    /// Bending ratios, comma separated [default: 0].
    #[arg(long, allow_hyphen_values = true)]
    lambda: Option<Numbers>,
    /// Methods, comma separated.
    #[arg(long, default_value = "spectral", value_delimiter = ',', value_parser = method_parser())]
    method: Vec<Method>,
    /// Dimensionless time (steady state when absent).
    #[arg(long, allow_negative_numbers = true)]
    time: Option<f64>,
    /// A scene: its lambda, membrane and time (refused with --lambda and --time).
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Relative tolerance of every `auto` modes setting.
    #[arg(long, default_value_t = 1e-6)]
    tolerance: f64,
    /// Name the coarsest D whose error is at most this.
    #[arg(long, allow_negative_numbers = true)]
    max_error: Option<f64>,
    #[command(flatten)]
    read: ReadArgs,
    /// Run only the I-th of N deterministic slices (`1/4` ... `4/4`) and write
    /// OUT/sweep-part.json for `eoshape merge`; taken from SLURM_ARRAY_TASK_ID and
    /// SLURM_ARRAY_TASK_COUNT inside a Slurm job array.
    #[arg(long)]
    shard: Option<String>,
    /// Output folder: sweep.csv and its charts as PNG and SVG (or sweep-part.json with
    /// --shard).
    #[arg(long)]
    out: PathBuf,
}

pub(crate) fn run(a: SweepArgs) -> Result<ExitCode> {
    let SweepArgs {
        target,
        resolutions,
        fill,
        modes,
        lambda,
        method,
        time,
        scene,
        tolerance,
        max_error,
        read,
        shard,
        out,
        ..
    } = a;
    check_max_error(max_error)?;
    let given: Vec<&str> = [("--lambda", lambda.is_some()), ("--time", time.is_some())]
        .into_iter()
        .filter_map(|(flag, on)| on.then_some(flag))
        .collect();
    if scene.is_some() && !given.is_empty() {
        anyhow::bail!(
            "{} {} not apply with --scene: the scene file sets lambda and time (edit the scene, or drop --scene)",
            given.join(", "),
            if given.len() == 1 { "does" } else { "do" }
        );
    }
    {
        let target_path = PathBuf::from(&target);
        let mut inputs: Vec<(&str, &std::path::Path)> = vec![("target", &target_path)];
        inputs.extend(scene.as_deref().map(|p| ("scene", p)));
        check_out(&out, &inputs)?;
    }
    let mut settings = SweepSettings::default()
        .resolutions(resolutions.0)
        .modes(modes.iter().map(|m| m.modes(tolerance)).collect())
        .lambdas(lambda.map_or_else(|| vec![0.0], |l| l.0))
        .methods(method)
        .time(time)
        .fill(fill.unwrap_or_default());
    if let Some(path) = scene {
        let scene = Scene::from_path(&path)?;
        scene.validate()?;
        let sc = scene.scaling();
        settings.lambdas = vec![sc.lambda];
        settings.membrane = sc.membrane;
        settings.time = scene.target.time.map(|t| t / sc.t_star);
    }
    settings.validate()?;
    let target = Target::open(&target, read.options())?;
    let started = std::time::Instant::now();
    let shard = match shard {
        Some(s) => Some(s.parse::<eoshape::Shard>()?),
        None => eoshape::Shard::from_slurm(&|k| std::env::var(k).ok())?,
    };
    let jobs = settings.job_count();
    let progress = Progress::new(shard.map_or(jobs, |s| s.share(jobs)));
    let tick = || progress.tick();
    if let Some(shard) = shard {
        if max_error.is_some() {
            anyhow::bail!("--max-error applies to the whole sweep: give it to `eoshape merge`");
        }
        let part = eoshape::sweep_shard(&target, &settings, shard, &tick)?;
        progress.finish();
        eoshape::write_sweep_part(&out, &part)?;
        emit_json(&part)?;
        summary!(
            "shard {}/{}: {} of the sweep's {} runs in {:.2} s -> {}",
            shard.index,
            shard.count,
            part.len(),
            part.jobs,
            started.elapsed().as_secs_f64(),
            out.join("sweep-part.json").display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let result = eoshape::sweep(&target, &settings, &tick)?;
    progress.finish();
    eoshape::write_sweep(&out, &result)?;
    emit_json(&result.rows)?;
    summary!(
        "{} runs in {:.2} s -> {}",
        result.rows.len(),
        started.elapsed().as_secs_f64(),
        out.display()
    );
    print_coarsest(&result, max_error);
    Ok(ExitCode::SUCCESS)
}
