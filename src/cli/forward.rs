//! `eoshape forward`.

use crate::cli::prelude::*;

/// The flags of `eoshape forward`.
#[derive(clap::Args)]
pub(crate) struct ForwardArgs {
    /// JSON: {"patches": [{"cx", "cy", "half_width", and "amplitude", "drive": {"times",
    /// "values"} or "sine": {"amplitude", "omega", "phase"}}, ...]}.
    patches: Option<PathBuf>,
    /// A grid drive instead of PATCHES.json: drive.csv (time, then the patch values in
    /// amplitudes.csv order, one row per breakpoint).
    #[arg(long)]
    drive: Option<PathBuf>,
    /// A design's output folder: its amplitudes with the lambda, time, membrane, modes
    /// and render grid of its report.json (a flag given overrides each).
    #[arg(long)]
    design: Option<PathBuf>,
    /// Amplitudes of a uniform grid: amplitudes.npy (row 0 at y = 0) or amplitudes.csv
    /// (its first line the top row).
    #[arg(long)]
    amplitudes: Option<PathBuf>,
    /// A scene (TOML) whose electrodes.csv (`--electrodes`) to replay in SI.
    #[arg(long, requires = "electrodes")]
    scene: Option<PathBuf>,
    /// electrodes.csv of the `--scene`'s grid (as a design writes it, perhaps edited): the
    /// field (V/m) or zeta potential (V) of every electrode.
    #[arg(long, requires = "scene", conflicts_with_all = ["design", "amplitudes", "drive", "patches"])]
    electrodes: Option<PathBuf>,
    /// D or DXxDY of the --drive or --amplitudes grid (taken from the file's shape when
    /// absent).
    #[arg(long)]
    resolution: Option<PatchGrid>,
    /// Electrode width over pitch of the --drive or --amplitudes grid, F or FX,FY in
    /// (0, 1] [default: 1] (a --design's is read from its report).
    #[arg(long, allow_negative_numbers = true)]
    fill: Option<eoshape::Fill>,
    /// Bending ratio (0 unless a --design says otherwise).
    #[arg(long, allow_negative_numbers = true)]
    lambda: Option<f64>,
    /// Dimensionless time since switch-on, t/t* (the steady state when absent, or a
    /// --design's own time).
    #[arg(long, allow_negative_numbers = true)]
    time: Option<f64>,
    /// Output times `t1,t2,...` or `start..end:step`: extremes against time, frames,
    /// an animation and cross-sections.
    #[arg(long)]
    times: Option<String>,
    /// Modes per direction, or `auto` for grid - 1 (the default, unless a --design says
    /// otherwise).
    #[arg(long)]
    modes: Option<eoshape::ModesSpec>,
    /// Grid nodes per side (257 unless a --design says otherwise).
    #[arg(long)]
    grid: Option<usize>,
    /// Output folder: report.json, deformation.npy and pressure.npy with their pictures
    /// (with --times: timeseries.csv, frames, animation.gif and cross-sections).
    #[arg(long)]
    out: PathBuf,
}

#[expect(
    clippy::too_many_lines,
    reason = "the forward subcommand's input forms (patches, amplitudes, drive, design, scene) read in one place until the CLI's modes become types"
)]
pub(crate) fn run(a: ForwardArgs) -> Result<ExitCode> {
    let ForwardArgs {
        patches,
        drive,
        design: design_dir,
        amplitudes,
        scene,
        electrodes,
        resolution,
        fill,
        lambda,
        time,
        times,
        modes,
        grid,
        out,
        ..
    } = a;
    let report_file = design_dir.as_ref().map(|d| d.join("report.json"));
    let amplitude_file = design_dir
        .as_deref()
        .map(eoshape::SavedDesign::amplitudes_file)
        .or_else(|| amplitudes.clone());
    let mut inputs: Vec<(&str, &std::path::Path)> = Vec::new();
    inputs.extend(patches.as_deref().map(|p| ("patches", p)));
    inputs.extend(drive.as_deref().map(|p| ("drive", p)));
    inputs.extend(report_file.as_deref().map(|p| ("design_report", p)));
    inputs.extend(amplitude_file.as_deref().map(|p| ("amplitudes", p)));
    inputs.extend(scene.as_deref().map(|p| ("scene", p)));
    inputs.extend(electrodes.as_deref().map(|p| ("electrodes", p)));
    {
        let mut all = inputs.clone();
        all.extend(design_dir.as_deref().map(|p| ("design", p)));
        check_out(&out, &all)?;
    }
    let saved = match (&design_dir, &amplitudes) {
        _ if electrodes.is_some() && resolution.is_some() => {
            anyhow::bail!("--resolution is the scene's: drop it")
        }
        _ if electrodes.is_some() => match (&scene, &electrodes) {
            (Some(s), Some(e)) => Some(eoshape::SavedDesign::from_electrodes(
                &eoshape::Scene::from_path(s)?,
                e,
            )?),
            _ => anyhow::bail!("--electrodes and --scene go together"),
        },
        (Some(_), Some(_)) => {
            anyhow::bail!("give --design DIR or --amplitudes FILE, not both")
        }
        (Some(dir), None) => Some(eoshape::SavedDesign::from_folder(dir)?),
        (None, Some(file)) => {
            let g = resolution;
            let (grid, amplitudes) = eoshape::read_amplitudes(&file.to_string_lossy(), g)?;
            Some(eoshape::SavedDesign {
                grid: grid.with_fill(fill.unwrap_or_default()),
                amplitudes,
                settings: ForwardSettings::default(),
                pressure_pa: None,
            })
        }
        (None, None) => None,
    };
    let pressure_pa = saved.as_ref().and_then(|s| s.pressure_pa);
    if pressure_pa.is_some() && times.is_some() {
        anyhow::bail!(
            "a scene's folder replays in SI at its own time: drop --times (or replay it with --time)"
        );
    }
    // a saved design's settings, each overridden by a flag given
    let base = saved
        .as_ref()
        .map(|s| s.settings.clone())
        .unwrap_or_default();
    let settings = base
        .clone()
        .lambda(lambda.unwrap_or(base.lambda))
        .time(time.or(base.time))
        .modes(modes.map_or(base.modes, eoshape::ModesSpec::count))
        .grid(grid.unwrap_or(base.grid));
    settings.validate()?;
    let (set, grid_drive) = match (patches.clone(), drive.clone(), saved) {
        (Some(p), None, None) => {
            if resolution.is_some() || fill.is_some() {
                anyhow::bail!(
                    "--resolution and --fill apply to a --drive grid or --amplitudes, not to PATCHES.json (whose patches give their half-widths)"
                );
            }
            (Some(PatchSet::from_path(&p)?), None)
        }
        (None, Some(d), None) => {
            let text = std::fs::read_to_string(&d)
                .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", d.display()))?;
            let g = resolution;
            let drive = eoshape::DriveGrid::from_csv(&text, &d, g)?;
            (None, Some(drive.with_fill(fill.unwrap_or_default())?))
        }
        (None, None, Some(saved)) => {
            if design_dir.is_some() && (resolution.is_some() || fill.is_some()) {
                anyhow::bail!(
                    "--resolution and --fill are read from the design's report: drop them"
                );
            }
            (None, Some(saved.drive()?))
        }
        (None, None, None) => {
            anyhow::bail!("give PATCHES.json, --drive drive.csv, --design DIR or --amplitudes FILE")
        }
        _ => anyhow::bail!("give one of PATCHES.json, --drive, --design and --amplitudes"),
    };
    let act = match (&set, &grid_drive) {
        (Some(s), _) => eoshape::Actuators::Patches(s),
        (None, Some(g)) => eoshape::Actuators::Grid(g),
        (None, None) => anyhow::bail!("nothing to drive"),
    };
    if let Some(times) = times {
        if time.is_some() {
            anyhow::bail!("give --time or --times, not both");
        }
        let times = eoshape::parse_times(&times)?;
        // a long run says up front what it will take, and shows a bar on a terminal
        let estimate = eoshape::series_estimate(act, &settings, times.len());
        let progress = Progress::new(times.len());
        if progress.tty && estimate.seconds > 2.0 {
            tell(format_args!(
                "{} output times: about {:.0} s to compute by the time model, then a frame each to draw",
                times.len(),
                estimate.seconds
            ));
        }
        let run = eoshape::forward_series_with(act, &settings, &times, &|| progress.tick());
        progress.finish();
        let mut run = run?;
        run.report.provenance = provenance(&inputs)?;
        // drawing a frame per time is most of a long run: its own bar
        let drawing = Progress::new(run.frames.len());
        let written = eoshape::write_series_with(&out, &run, &|| drawing.tick());
        drawing.finish();
        written?;
        emit_json(&run.report)?;
        for n in &run.report.notes {
            tell(format_args!("note: {n}"));
        }
        let r = &run.report;
        let dmax = r
            .rows
            .iter()
            .map(|x| x.d_max)
            .fold(f64::NEG_INFINITY, f64::max);
        let dmin = r.rows.iter().map(|x| x.d_min).fold(f64::INFINITY, f64::min);
        summary!(
            "{} times in [{}, {}]: d in [{:.6e}, {:.6e}] (M = {}, grid {}); slowest mode settles in {:.3e}, a patch-sized feature in {:.3e} -> {}",
            r.rows.len(),
            times[0],
            times[times.len() - 1],
            dmin,
            dmax,
            r.modes,
            r.grid,
            r.time_scales.slowest,
            r.time_scales.patch_scale,
            out.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let mut run = eoshape::forward_driven(act, &settings)?;
    if let Some(pa) = pressure_pa {
        run = run.in_si(pa);
    }
    run.report.provenance = provenance(&inputs)?;
    eoshape::write_forward(&out, &run)?;
    emit_json(&run.report)?;
    let r = &run.report;
    summary!(
        "d in [{:.6e}, {:.6e}], p in [{:.6e}, {:.6e}] (M = {}, grid {}) -> {}",
        r.d_min,
        r.d_max,
        r.p_min,
        r.p_max,
        r.modes,
        r.grid,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}
