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

/// What `eoshape forward` replays, chosen once from its flags.
enum Input {
    /// PATCHES.json: patches with their own drives.
    Patches(PathBuf),
    /// drive.csv of a grid.
    Drive(PathBuf),
    /// A design's output folder.
    Design(PathBuf),
    /// amplitudes.npy or amplitudes.csv of a grid.
    Amplitudes(PathBuf),
    /// A scene's electrodes.csv, in SI.
    Electrodes { scene: PathBuf, electrodes: PathBuf },
}

impl ForwardArgs {
    /// The one input given, or one line naming what is missing or too much; the grid flags
    /// (`--resolution`, `--fill`) are refused where the input sets its own grid.
    fn input(&self) -> Result<Input> {
        let grid_flags = self.resolution.is_some() || self.fill.is_some();
        if let Some(e) = &self.electrodes {
            if self.resolution.is_some() {
                anyhow::bail!("--resolution is the scene's: drop it");
            }
            let Some(scene) = &self.scene else {
                anyhow::bail!("--electrodes and --scene go together");
            };
            return Ok(Input::Electrodes {
                scene: scene.clone(),
                electrodes: e.clone(),
            });
        }
        if self.design.is_some() && self.amplitudes.is_some() {
            anyhow::bail!("give --design DIR or --amplitudes FILE, not both");
        }
        let saved = self.design.is_some() || self.amplitudes.is_some();
        match (&self.patches, &self.drive, saved) {
            (Some(p), None, false) => {
                if grid_flags {
                    anyhow::bail!(
                        "--resolution and --fill apply to a --drive grid or --amplitudes, not to PATCHES.json (whose patches give their half-widths)"
                    );
                }
                Ok(Input::Patches(p.clone()))
            }
            (None, Some(d), false) => Ok(Input::Drive(d.clone())),
            (None, None, true) => match (&self.design, &self.amplitudes) {
                (Some(dir), _) => {
                    if grid_flags {
                        anyhow::bail!(
                            "--resolution and --fill are read from the design's report: drop them"
                        );
                    }
                    Ok(Input::Design(dir.clone()))
                }
                (None, Some(file)) => Ok(Input::Amplitudes(file.clone())),
                (None, None) => anyhow::bail!("nothing to drive"),
            },
            (None, None, false) => {
                anyhow::bail!(
                    "give PATCHES.json, --drive drive.csv, --design DIR or --amplitudes FILE"
                )
            }
            _ => anyhow::bail!("give one of PATCHES.json, --drive, --design and --amplitudes"),
        }
    }
}

/// What an input drives, the settings it carries (a saved design's) and, for a scene's
/// folder, the pressure scale of its SI replay.
struct Driven {
    patches: Option<PatchSet>,
    grid: Option<eoshape::DriveGrid>,
    base: ForwardSettings,
    pressure_pa: Option<f64>,
}

impl Driven {
    fn read(input: &Input, a: &ForwardArgs) -> Result<Driven> {
        let fill = a.fill.unwrap_or_default();
        let from_saved = |saved: eoshape::SavedDesign| -> Result<Driven> {
            Ok(Driven {
                grid: Some(saved.drive()?),
                base: saved.settings.clone(),
                pressure_pa: saved.pressure_pa,
                patches: None,
            })
        };
        match input {
            Input::Patches(p) => Ok(Driven {
                patches: Some(PatchSet::from_path(p)?),
                grid: None,
                base: ForwardSettings::default(),
                pressure_pa: None,
            }),
            Input::Drive(d) => {
                let text = std::fs::read_to_string(d)
                    .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", d.display()))?;
                let drive = eoshape::DriveGrid::from_csv(&text, d, a.resolution)?;
                Ok(Driven {
                    patches: None,
                    grid: Some(drive.with_fill(fill)?),
                    base: ForwardSettings::default(),
                    pressure_pa: None,
                })
            }
            Input::Design(dir) => from_saved(eoshape::SavedDesign::from_folder(dir)?),
            Input::Amplitudes(file) => {
                let (grid, amplitudes) =
                    eoshape::read_amplitudes(&file.to_string_lossy(), a.resolution)?;
                from_saved(eoshape::SavedDesign {
                    grid: grid.with_fill(fill),
                    amplitudes,
                    settings: ForwardSettings::default(),
                    pressure_pa: None,
                })
            }
            Input::Electrodes { scene, electrodes } => from_saved(
                eoshape::SavedDesign::from_electrodes(&Scene::from_path(scene)?, electrodes)?,
            ),
        }
    }

    fn actuators(&self) -> Result<eoshape::Actuators<'_>> {
        match (&self.patches, &self.grid) {
            (Some(s), _) => Ok(eoshape::Actuators::Patches(s)),
            (None, Some(g)) => Ok(eoshape::Actuators::Grid(g)),
            (None, None) => anyhow::bail!("nothing to drive"),
        }
    }
}

pub(crate) fn run(a: &ForwardArgs) -> Result<ExitCode> {
    let input = a.input()?;
    let report_file = a.design.as_ref().map(|d| d.join("report.json"));
    let amplitude_file = a
        .design
        .as_deref()
        .map(eoshape::SavedDesign::amplitudes_file)
        .or_else(|| a.amplitudes.clone());
    let mut inputs: Vec<(&str, &std::path::Path)> = Vec::new();
    inputs.extend(a.patches.as_deref().map(|p| ("patches", p)));
    inputs.extend(a.drive.as_deref().map(|p| ("drive", p)));
    inputs.extend(report_file.as_deref().map(|p| ("design_report", p)));
    inputs.extend(amplitude_file.as_deref().map(|p| ("amplitudes", p)));
    inputs.extend(a.scene.as_deref().map(|p| ("scene", p)));
    inputs.extend(a.electrodes.as_deref().map(|p| ("electrodes", p)));
    {
        let mut all = inputs.clone();
        all.extend(a.design.as_deref().map(|p| ("design", p)));
        check_out(&a.out, &all)?;
    }
    let driven = Driven::read(&input, a)?;
    if driven.pressure_pa.is_some() && a.times.is_some() {
        anyhow::bail!(
            "a scene's folder replays in SI at its own time: drop --times (or replay it with --time)"
        );
    }
    // a saved design's settings, each overridden by a flag given
    let base = &driven.base;
    let settings = base
        .clone()
        .lambda(a.lambda.unwrap_or(base.lambda))
        .time(a.time.or(base.time))
        .modes(a.modes.map_or(base.modes, eoshape::ModesSpec::count))
        .grid(a.grid.unwrap_or(base.grid));
    settings.validate()?;
    let act = driven.actuators()?;
    match &a.times {
        Some(times) => {
            if a.time.is_some() {
                anyhow::bail!("give --time or --times, not both");
            }
            series(
                act,
                &settings,
                &eoshape::parse_times(times)?,
                &inputs,
                &a.out,
            )
        }
        None => steady(act, &settings, driven.pressure_pa, &inputs, &a.out),
    }
}

/// `forward --times`: the run at every output time, its frames and time series.
fn series(
    act: eoshape::Actuators<'_>,
    settings: &ForwardSettings,
    times: &[f64],
    inputs: &[(&str, &std::path::Path)],
    out: &Path,
) -> Result<ExitCode> {
    // a long run says up front what it will take, and shows a bar on a terminal
    let estimate = eoshape::series_estimate(act, settings, times.len());
    let progress = Progress::new(times.len());
    if progress.tty && estimate.seconds > 2.0 {
        tell(format_args!(
            "{} output times: about {:.0} s to compute by the time model, then a frame each to draw",
            times.len(),
            estimate.seconds
        ));
    }
    let run = eoshape::forward_series_with(act, settings, times, &|| progress.tick());
    progress.finish();
    let mut run = run?;
    run.report.provenance = provenance(inputs)?;
    // drawing a frame per time is most of a long run: its own bar
    let drawing = Progress::new(run.frames.len());
    let written = eoshape::write_series_with(out, &run, &|| drawing.tick());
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
    Ok(ExitCode::SUCCESS)
}

/// `forward` at one time or the steady state (in SI for a scene's folder).
fn steady(
    act: eoshape::Actuators<'_>,
    settings: &ForwardSettings,
    pressure_pa: Option<f64>,
    inputs: &[(&str, &std::path::Path)],
    out: &Path,
) -> Result<ExitCode> {
    let mut run = eoshape::forward_driven(act, settings)?;
    if let Some(pa) = pressure_pa {
        run = run.in_si(pa);
    }
    run.report.provenance = provenance(inputs)?;
    eoshape::write_forward(out, &run)?;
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
