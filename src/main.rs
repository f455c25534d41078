//! `eoshape`: the command line over the library.

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

use eoshape::{
    DesignSettings, ForwardSettings, Hardware, Method, Modes, PatchGrid, PatchSet, ResolutionSpec,
    Scene, StabilitySettings, SweepSettings, Target, TargetOptions,
};
use std::io::IsTerminal;

/// Large arrays on transparent huge pages: far fewer page faults (see `eoshape::HugePages`).
#[global_allocator]
static ALLOC: eoshape::HugePages = eoshape::HugePages;

#[derive(Parser)]
#[command(
    name = "eoshape",
    version,
    about = "Inverse design of electro-osmotic actuation of a pre-stretched elastic sheet"
)]
struct Cli {
    /// Print the run's report (JSON, the keys of report.json) on stdout instead of the
    /// summary line.
    #[arg(long, global = true)]
    json: bool,
    /// Print nothing on success (warnings still go to stderr).
    #[arg(long, global = true, conflicts_with = "json")]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

/// What goes to stdout: the summary line, the report as JSON, or nothing.
#[derive(Clone, Copy, Default)]
struct Stdout {
    json: bool,
    quiet: bool,
}

static STDOUT: std::sync::OnceLock<Stdout> = std::sync::OnceLock::new();

fn stdout_mode() -> Stdout {
    STDOUT.get().copied().unwrap_or_default()
}

/// A summary line for a person at a terminal (not with --json or --quiet).
macro_rules! summary {
    ($($t:tt)*) => {
        if !stdout_mode().json && !stdout_mode().quiet {
            println!($($t)*);
        }
    };
}

/// The report on stdout with --json.
fn emit_json(report: &impl serde::Serialize) -> Result<()> {
    if stdout_mode().json {
        println!("{}", eoshape::report_json(report)?);
    }
    Ok(())
}

/// The provenance of this run: the command line and the input files given.
fn provenance(inputs: &[(&str, &std::path::Path)]) -> eoshape::Result<eoshape::Provenance> {
    eoshape::Provenance::new(std::env::args().collect(), inputs)
}

#[derive(Subcommand)]
enum Command {
    /// Design patch amplitudes for a target image (black = raised) or `bump`; with
    /// `--scene`, the bounded design of a physical device in SI units.
    Design {
        /// Image path, or `bump` for the paper's analytic target (eq. 5.4); overrides the
        /// scene's target when `--scene` is given.
        target: Option<String>,
        /// A device description (TOML, SI units): design zeta potentials or fields within
        /// the hardware's bounds.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// D: patches per side (D x D grid); 28 unless a scene says otherwise.
        #[arg(long)]
        resolution: Option<usize>,
        /// Modes per direction, or `auto` to converge the Gram matrix and right side.
        #[arg(long, default_value = "auto")]
        modes: String,
        /// Bending-to-stretching ratio lambda.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        lambda: f64,
        /// Dimensionless time since switch-on (steady state when absent).
        #[arg(long, allow_negative_numbers = true)]
        time: Option<f64>,
        /// spectral (exact decoupling on the uniform grid, the default), normal,
        /// eig-threshold (the paper's route), gauge (exact gauge removal), orthogonal (QR of
        /// the gauge-free responses) or tikhonov (ridge).
        #[arg(long, default_value = "spectral")]
        method: String,
        /// Ridge weight for `--method tikhonov` (chosen from the L-curve when absent).
        #[arg(long)]
        ridge: Option<f64>,
        #[command(flatten)]
        read: ReadArgs,
        /// Relative tolerance of `--modes auto`.
        #[arg(long, default_value_t = 1e-6)]
        tolerance: f64,
        /// Output folder (for a scene, `out/<scene name>-scene` when absent).
        #[arg(long)]
        out: Option<PathBuf>,
        /// With `--scene`: hand clarabel the full QP (no active-set reduction, no splitting).
        #[arg(long)]
        full_qp: bool,
        /// With `--scene`: which routes may answer the bounded design (`auto`: the dense ones
        /// at small sizes, the splitting route where it is faster or the only one that fits).
        #[arg(long, value_parser = ["auto", "dense", "splitting"], requires = "scene", conflicts_with = "full_qp")]
        qp_route: Option<String>,
        /// With `--scene`: wall-clock seconds the splitting route may take [default: 600].
        #[arg(long, requires = "scene", allow_negative_numbers = true)]
        time_budget: Option<f64>,
        #[command(flatten)]
        in_time: TimeDesign,
        #[command(flatten)]
        limits: Box<LimitArgs>,
    },
    /// Compare D x D resolutions: every combination in parallel, `sweep.csv` and charts.
    Sweep {
        /// Image path or `bump`.
        target: String,
        /// Resolutions: `4,6,8`, `2..32` or `2..32:2`.
        #[arg(long)]
        resolutions: String,
        /// `auto` or a comma list of mode counts (`auto,64,128` mixes both).
        #[arg(long, default_value = "auto")]
        modes: String,
        /// Bending ratios, comma separated.
        #[arg(long, default_value = "0")]
        lambda: String,
        /// Methods, comma separated.
        #[arg(long, default_value = "spectral")]
        method: String,
        /// Dimensionless time (steady state when absent).
        #[arg(long)]
        time: Option<f64>,
        /// A scene: its lambda, membrane and time replace --lambda and --time.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Relative tolerance of every `auto` modes setting.
        #[arg(long, default_value_t = 1e-6)]
        tolerance: f64,
        /// Name the coarsest D whose error is at most this.
        #[arg(long)]
        max_error: Option<f64>,
        #[command(flatten)]
        read: ReadArgs,
        /// Run only the I-th of N deterministic slices (`1/4` ... `4/4`) and write
        /// OUT/sweep-part.json for `eoshape merge`; taken from SLURM_ARRAY_TASK_ID and
        /// SLURM_ARRAY_TASK_COUNT inside a Slurm job array.
        #[arg(long)]
        shard: Option<String>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Combine the parts of a sharded sweep (folders with sweep-part.json) into sweep.csv
    /// and its charts.
    Merge {
        /// The shards' output folders (or their sweep-part.json files).
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        /// Name the coarsest D whose error is at most this.
        #[arg(long)]
        max_error: Option<f64>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions { shell: clap_complete::Shell },
    /// Print the manual page (roff) on stdout.
    Man,
    /// Every method against every (D, lambda): where each breaks down, loses rank or falls
    /// behind the best.
    Stability {
        /// Image path or `bump` (the default).
        target: Option<String>,
        /// Resolutions: `4,6,8`, `4..48` or `4..48:4`.
        #[arg(long, default_value = "4..48:4")]
        resolutions: String,
        /// Bending ratios, comma separated.
        #[arg(long, default_value = "0,1e-3,1,10")]
        lambda: String,
        /// Methods, comma separated.
        #[arg(
            long,
            default_value = "spectral,normal,eig-threshold,gauge,orthogonal,tikhonov"
        )]
        methods: String,
        #[command(flatten)]
        read: ReadArgs,
        #[arg(long)]
        out: PathBuf,
    },
    /// The nonlinear axisymmetric membrane of §6 (finite alpha and beta): steady state, or
    /// the transient from rest with --time.
    Axisym {
        /// alpha = T_in / T: tension the deflection induces over the pre-tension.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        alpha: f64,
        /// beta = d* / h0: deflection over the film thickness.
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        beta: f64,
        /// V_r of the Bessel actuation f_F = V_r J1(chi1 r / R_m) (eq. 6.11).
        #[arg(long, allow_negative_numbers = true, conflicts_with = "slip")]
        vr: Option<f64>,
        /// A slip profile instead: CSV of `r,f` rows from r = 0 (f = 0) to the radius.
        #[arg(long)]
        slip: Option<PathBuf>,
        /// Poisson's ratio.
        #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
        nu: f64,
        /// R_m, the membrane's radius.
        #[arg(long, default_value_t = 2.0, allow_negative_numbers = true)]
        radius: f64,
        /// Time since switch-on (the steady state when absent).
        #[arg(long, allow_negative_numbers = true)]
        time: Option<f64>,
        /// Relative change of d_max and T_max under grid refinement to stop at.
        #[arg(long, default_value_t = 1e-10)]
        tolerance: f64,
        #[arg(long)]
        out: PathBuf,
    },
    /// Deformation and pressure of given patches, at one time, at many or at steady state.
    Forward {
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
        /// D of the --drive or --amplitudes grid (taken from the file's shape when absent).
        #[arg(long)]
        resolution: Option<usize>,
        /// Bending ratio (0 unless a --design says otherwise).
        #[arg(long, allow_negative_numbers = true)]
        lambda: Option<f64>,
        #[arg(long, allow_negative_numbers = true)]
        time: Option<f64>,
        /// Output times `t1,t2,...` or `start..end:step`: extremes against time, frames,
        /// an animation and cross-sections.
        #[arg(long)]
        times: Option<String>,
        /// Modes per direction (default: grid - 1).
        #[arg(long)]
        modes: Option<usize>,
        /// Grid nodes per side (257 unless a --design says otherwise).
        #[arg(long)]
        grid: Option<usize>,
        #[arg(long)]
        out: PathBuf,
    },
}

/// How a target file is read.
#[derive(clap::Args, Clone, Copy)]
struct ReadArgs {
    /// Image targets: target = luminance instead of 1 - luminance.
    #[arg(long)]
    invert: bool,
    /// Array targets (.npy, .npz, .csv): row 0 is the top edge, as in an image (arrays are
    /// read with row 0 at y = 0).
    #[arg(long)]
    flip_y: bool,
}

impl ReadArgs {
    fn options(self) -> TargetOptions {
        TargetOptions {
            invert: self.invert,
            flip_y: self.flip_y,
        }
    }
}

/// The hardware's limits on a plain (dimensionless) design.
#[derive(clap::Args)]
struct LimitArgs {
    /// Lower bound on every amplitude.
    #[arg(long, allow_negative_numbers = true)]
    amplitude_min: Option<f64>,
    /// Upper bound on every amplitude; alone, |a_i| <= A.
    #[arg(long, allow_negative_numbers = true)]
    amplitude_max: Option<f64>,
    /// |a_i - a_j| <= this over edge-adjacent patches (in x and in y).
    #[arg(long, allow_negative_numbers = true)]
    neighbour_max: Option<f64>,
    /// The neighbour limit also binds diagonal pairs.
    #[arg(long)]
    neighbour_diagonal: bool,
    /// sum |a_i| <= P.
    #[arg(long, allow_negative_numbers = true)]
    budget_l1: Option<f64>,
    /// sum a_i^2 <= P.
    #[arg(long, allow_negative_numbers = true)]
    budget_l2: Option<f64>,
    /// A patch stuck at a value: `row,col,value` (amplitudes.csv layout, row 0 at the top);
    /// repeatable.
    #[arg(long, allow_hyphen_values = true)]
    stuck: Vec<String>,
    /// Patches wired together: `row,col:row,col:...`; repeatable.
    #[arg(long)]
    tie: Vec<String>,
    /// A weight image read like targets: black = weight 1, white = weight 0 (don't care).
    #[arg(long)]
    weight: Option<PathBuf>,
}

impl LimitArgs {
    fn constraints(&self) -> eoshape::Result<eoshape::Constraints> {
        Ok(eoshape::Constraints {
            amplitude_min: self.amplitude_min,
            amplitude_max: self.amplitude_max,
            neighbour_max: self.neighbour_max,
            neighbour_diagonal: self.neighbour_diagonal,
            budget_l1: self.budget_l1,
            budget_l2: self.budget_l2,
            stuck: self
                .stuck
                .iter()
                .map(|s| eoshape::parse_stuck(s))
                .collect::<eoshape::Result<_>>()?,
            tied: self
                .tie
                .iter()
                .map(|s| eoshape::parse_tie(s))
                .collect::<eoshape::Result<_>>()?,
        })
    }
}

/// The flags of a design in time (`design --frames` / `--velocity`).
#[derive(clap::Args)]
struct TimeDesign {
    /// Design in time: one target per frame (a comma list of images or arrays, or a folder
    /// whose PNG or NPY files are taken in name order); writes drive.csv.
    #[arg(long)]
    frames: Option<String>,
    /// Design in time of TARGET moving at `vx,vy` (membrane units per unit time), with
    /// --frame-count frames.
    #[arg(long, allow_hyphen_values = true)]
    velocity: Option<String>,
    /// Number of frames of a moving target.
    #[arg(long)]
    frame_count: Option<usize>,
    /// Frames at dt, 2 dt, ... (or give --frame-times).
    #[arg(long)]
    frame_interval: Option<f64>,
    /// Frame times `t1,t2,...` (increasing, positive).
    #[arg(long)]
    frame_times: Option<String>,
    /// One weight per frame, comma separated.
    #[arg(long)]
    frame_weights: Option<String>,
    /// The drive repeats with the period of the last frame time; frames are read in
    /// the periodic steady state.
    #[arg(long)]
    periodic: bool,
}

impl TimeDesign {
    /// A design in time was asked for.
    fn starts(&self) -> bool {
        self.frames.is_some() || self.velocity.is_some()
    }

    /// Any of its flags was given.
    fn any(&self) -> bool {
        self.starts()
            || self.frame_count.is_some()
            || self.frame_interval.is_some()
            || self.frame_times.is_some()
            || self.frame_weights.is_some()
            || self.periodic
    }
}

/// The flags given on the command line (not defaulted) among `ids`, as `--flag` names.
fn given(matches: &clap::ArgMatches, ids: &[&str]) -> Vec<String> {
    ids.iter()
        .filter(|id| {
            matches.try_get_raw(id).ok().flatten().is_some()
                && matches.value_source(id) == Some(clap::parser::ValueSource::CommandLine)
        })
        .map(|id| format!("--{}", id.replace('_', "-")))
        .collect()
}

/// Refuses flags a scene run would otherwise ignore: the scene file sets these.
fn refuse_with_scene(matches: &clap::ArgMatches) -> Result<()> {
    let Some((name, sub)) = matches.subcommand() else {
        return Ok(());
    };
    let ignored: &[&str] = match name {
        "design" => &["modes", "lambda", "time", "method", "ridge", "tolerance"],
        "sweep" => &["lambda", "time"],
        _ => &[],
    };
    if sub.value_source("scene") != Some(clap::parser::ValueSource::CommandLine) {
        return Ok(());
    }
    let flags = given(sub, ignored);
    if !flags.is_empty() {
        anyhow::bail!(
            "{} {} not apply with --scene: the scene file sets {} (edit the scene, or drop --scene)",
            flags.join(", "),
            if flags.len() == 1 { "does" } else { "do" },
            if name == "design" {
                "the physics, and a scene design is the spectral bounded design"
            } else {
                "lambda and time"
            }
        );
    }
    Ok(())
}

/// Refuses a design flag that its other settings would ignore: `--ridge` without
/// `--method tikhonov`, `--tolerance` with a fixed `--modes`.
fn refuse_ignored(matches: &clap::ArgMatches) -> Result<()> {
    let Some(("design", sub)) = matches.subcommand() else {
        return Ok(());
    };
    let value = |id: &str| sub.get_one::<String>(id).map(String::as_str);
    if !given(sub, &["ridge"]).is_empty() && value("method") != Some("tikhonov") {
        anyhow::bail!(
            "--ridge is the weight of --method tikhonov: give --method tikhonov, or drop --ridge"
        );
    }
    if !given(sub, &["tolerance"]).is_empty() && value("modes") != Some("auto") {
        anyhow::bail!("--tolerance is the tolerance of --modes auto: drop it with a fixed --modes");
    }
    Ok(())
}

fn run() -> Result<ExitCode> {
    use clap::{CommandFactory, FromArgMatches};
    let matches = match Cli::command().try_get_matches() {
        Ok(m) => m,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(
                e.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                e.exit();
            }
            // one line: clap's first, with the accepted values when it lists them
            let text = e.render().to_string();
            let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
            let first = lines.next().unwrap_or("invalid arguments");
            if first.ends_with(':') {
                // a list follows (missing arguments): it goes on the same line
                let items: Vec<&str> = lines
                    .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more"))
                    .collect();
                eprintln!("{first} {}", items.join(", "));
                return Ok(ExitCode::from(2));
            }
            let values = lines.find(|l| l.starts_with("[possible values"));
            match values {
                Some(v) => eprintln!("{first} {v}"),
                None => eprintln!("{first}"),
            }
            return Ok(ExitCode::from(2));
        }
    };
    refuse_with_scene(&matches)?;
    refuse_ignored(&matches)?;
    let cli = Cli::from_arg_matches(&matches)?;
    let _ = STDOUT.set(Stdout {
        json: cli.json,
        quiet: cli.quiet,
    });
    match cli.command {
        Command::Design {
            target,
            scene: Some(scene_path),
            resolution,
            read,
            out,
            full_qp,
            qp_route,
            time_budget,
            in_time,
            limits,
            ..
        } => {
            if !limits.constraints()?.is_empty() || limits.weight.is_some() {
                anyhow::bail!(
                    "--amplitude-*, --neighbour-*, --budget-*, --stuck, --tie and --weight belong to a dimensionless design; a scene's limits go in its [actuation] table and its weight in [target]"
                );
            }
            if in_time.any() {
                anyhow::bail!(
                    "a design in time (--frames, --velocity, --frame-*, --periodic) is dimensionless for now: drop --scene"
                );
            }
            let mut scene = Scene::from_path(&scene_path)?;
            if let Some(d) = resolution {
                scene.actuation.resolution = ResolutionSpec::Square(d);
            }
            if let Some(t) = target {
                scene.target.image = if t == "bump" {
                    t
                } else {
                    std::path::absolute(&t)?.display().to_string()
                };
                scene.target.invert = read.invert;
                scene.target.flip_y = read.flip_y;
            }
            scene.validate()?;
            let target = scene.open_target()?;
            let out = out.unwrap_or_else(|| {
                let stem = scene_path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "scene".into());
                PathBuf::from("out").join(format!("{stem}-scene"))
            });
            let qp = eoshape::BoundedSettings {
                active_set: !full_qp,
                route: match (full_qp, qp_route.as_deref()) {
                    (true, _) => eoshape::RouteChoice::Dense,
                    (false, Some(r)) => r.parse()?,
                    (false, None) => eoshape::RouteChoice::Auto,
                },
                time_budget_s: time_budget
                    .unwrap_or(eoshape::BoundedSettings::default().time_budget_s),
                ..Default::default()
            };
            let mut d = eoshape::design_scene_with(&scene, &target, &qp)?;
            let (tp, wp) = (scene.target_path(), scene.weight_path());
            let mut inputs: Vec<(&str, &std::path::Path)> = vec![("scene", &scene_path)];
            inputs.extend(tp.as_deref().map(|p| ("target", p)));
            inputs.extend(wp.as_deref().map(|p| ("weight", p)));
            d.report.provenance = provenance(&inputs)?;
            eoshape::write_scene_design(&out, &d)?;
            emit_json(&d.report)?;
            for w in &d.report.warnings {
                eprintln!("warning: {}", eoshape::tidy_numbers(w));
            }
            let r = &d.report;
            let unit = match d.hardware {
                Hardware::Field => "V/m",
                Hardware::Zeta => "V",
            };
            summary!(
                "bounded rel_l2_error = {:.4e} (unbounded {:.4e}), {} of {} patches at a bound, {} in [{:.4e}, {:.4e}] {unit}, deformation in [{:.4e}, {:.4e}] m, {:?} route {:?} in {} iterations on {} unknowns -> {}",
                r.rel_l2_error,
                r.unbounded_rel_l2_error,
                r.bounds_active,
                r.patches,
                d.per_patch_file(),
                r.per_patch_min,
                r.per_patch_max,
                r.deformation_min,
                r.deformation_max,
                r.solver.route,
                r.solver.status,
                r.solver.iterations,
                r.solver.unknowns,
                out.display()
            );
        }
        Command::Design {
            target,
            scene: None,
            resolution,
            modes,
            lambda,
            time,
            method,
            ridge,
            read,
            tolerance,
            out,
            full_qp,
            // clap lets these through only with --scene
            qp_route: _,
            time_budget: _,
            in_time,
            limits,
        } => {
            let constraints = limits.constraints()?;
            if in_time.starts() {
                if !constraints.is_empty() || limits.weight.is_some() {
                    anyhow::bail!("a design in time takes no hardware limits or weight yet: drop --amplitude-*, --neighbour-*, --budget-*, --stuck, --tie and --weight");
                }
                let seq = SequenceArgs {
                    target,
                    resolution,
                    modes,
                    lambda,
                    time,
                    method,
                    ridge,
                    read,
                    tolerance,
                    out,
                    full_qp,
                    in_time,
                };
                return sequence(seq);
            }
            if in_time.any() {
                anyhow::bail!(
                    "--frame-count, --frame-interval, --frame-times, --frame-weights and --periodic belong to a design in time: give --frames or --velocity"
                );
            }
            if full_qp {
                anyhow::bail!("--full-qp applies to a bounded design: give a --scene");
            }
            let target = target.ok_or_else(|| {
                anyhow::anyhow!("give a TARGET (an image or `bump`) or a --scene")
            })?;
            let out = out.ok_or_else(|| anyhow::anyhow!("--out DIR is required"))?;
            let resolution = resolution.unwrap_or(28);
            let mut modes: Modes = modes.parse()?;
            if let Modes::Auto { tolerance: t } = &mut modes {
                *t = tolerance;
            }
            let settings = DesignSettings {
                grid: PatchGrid::square(resolution),
                modes,
                lambda,
                time,
                method: method.parse::<Method>()?,
                ridge,
                constraints,
                weight: limits
                    .weight
                    .as_deref()
                    .map(|p| eoshape::Weight::open(&p.to_string_lossy()))
                    .transpose()?,
                ..DesignSettings::default()
            };
            settings.validate()?;
            let target_path = PathBuf::from(&target);
            let target = Target::open(&target, read.options())?;
            let mut d = eoshape::design(&target, &settings)?;
            let mut inputs: Vec<(&str, &std::path::Path)> = vec![("target", &target_path)];
            inputs.extend(limits.weight.as_deref().map(|p| ("weight", p)));
            d.report.provenance = provenance(&inputs)?;
            eoshape::write_design(&out, &d, &target)?;
            emit_json(&d.report)?;
            for w in &d.report.warnings {
                eprintln!("warning: {}", eoshape::tidy_numbers(w));
            }
            let r = &d.report;
            summary!(
                "D = {}, M = {}, rel_l2_error = {:.6e}, max = {:.6}, min = {:.6}, amplitudes in [{:.4e}, {:.4e}], {:.1} ms -> {}",
                resolution,
                r.modes,
                r.rel_l2_error,
                r.max,
                r.min,
                r.amplitude_min,
                r.amplitude_max,
                r.timings_ms.total,
                out.display()
            );
            if let Some(w) = &r.weighted {
                let how = match (w.iterations, w.relative_residual) {
                    (Some(i), Some(res)) => {
                        format!("{i} CG iterations to a relative residual of {res:.1e}")
                    }
                    _ => "by the constrained route".to_string(),
                };
                summary!(
                    "weighted: weighted_rel_l2_error = {:.6e} (the unweighted design's {:.6e}), {how}",
                    w.weighted_rel_l2_error,
                    w.unweighted_design_weighted_error,
                );
            }
            if let Some(c) = &r.constraints {
                let a = &c.active;
                summary!(
                    "constrained ({:?} route, {:?}): unconstrained rel_l2_error = {:.6e}; at a bound {} lower / {} upper, {} neighbour pairs at the limit, budget_l1 {}, budget_l2 {}, {} stuck, {} tied groups; gap {:.1e}, max violation {:.1e}",
                    c.route,
                    c.status,
                    r.unconstrained_rel_l2_error.unwrap_or(f64::NAN),
                    a.lower,
                    a.upper,
                    a.neighbour,
                    if a.budget_l1 { "active" } else { "slack" },
                    if a.budget_l2 { "active" } else { "slack" },
                    a.stuck,
                    a.tied_groups,
                    c.optimality_gap,
                    c.max_violation
                );
            }
            if r.failed {
                return Ok(ExitCode::from(2));
            }
        }
        Command::Sweep {
            target,
            resolutions,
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
        } => {
            check_max_error(max_error)?;
            let mut settings = SweepSettings {
                resolutions: eoshape::parse_resolutions(&resolutions)?,
                modes: modes
                    .split(',')
                    .map(|s| {
                        s.trim().parse::<Modes>().map(|m| match m {
                            Modes::Auto { .. } => Modes::Auto { tolerance },
                            fixed => fixed,
                        })
                    })
                    .collect::<eoshape::Result<_>>()?,
                lambdas: eoshape::parse_numbers(&lambda, "lambda")?,
                methods: method
                    .split(',')
                    .map(|s| s.trim().parse::<Method>())
                    .collect::<eoshape::Result<_>>()?,
                time,
                ..SweepSettings::default()
            };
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
                    anyhow::bail!(
                        "--max-error applies to the whole sweep: give it to `eoshape merge`"
                    );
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
        }
        Command::Completions { shell } => {
            let mut cmd = Cli::command();
            clap_complete::generate(shell, &mut cmd, "eoshape", &mut std::io::stdout());
        }
        Command::Man => {
            let mut page = Vec::new();
            clap_mangen::Man::new(Cli::command()).render(&mut page)?;
            use std::io::Write;
            std::io::stdout().write_all(&page)?;
        }
        Command::Merge {
            parts,
            max_error,
            out,
        } => {
            check_max_error(max_error)?;
            let parts = parts
                .iter()
                .map(|p| {
                    let file = if p.is_dir() {
                        p.join("sweep-part.json")
                    } else {
                        p.clone()
                    };
                    eoshape::SweepPart::from_path(&file)
                })
                .collect::<eoshape::Result<Vec<_>>>()?;
            let result = eoshape::merge_parts(&parts)?;
            eoshape::write_sweep(&out, &result)?;
            emit_json(&result.rows)?;
            summary!(
                "{} parts, {} runs -> {}",
                parts.len(),
                result.rows.len(),
                out.display()
            );
            print_coarsest(&result, max_error);
        }
        Command::Stability {
            target,
            resolutions,
            lambda,
            methods,
            read,
            out,
        } => {
            let settings = StabilitySettings {
                resolutions: eoshape::parse_resolutions(&resolutions)?,
                lambdas: eoshape::parse_numbers(&lambda, "lambda")?,
                methods: methods
                    .split(',')
                    .map(|s| s.trim().parse::<Method>())
                    .collect::<eoshape::Result<_>>()?,
                ..StabilitySettings::default()
            };
            settings.validate()?;
            let target = Target::open(target.as_deref().unwrap_or("bump"), read.options())?;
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
        }
        Command::Axisym {
            alpha,
            beta,
            vr,
            slip,
            nu,
            radius,
            time,
            tolerance,
            out,
        } => {
            let slip_path = slip.clone();
            let forcing = match slip {
                None => eoshape::Forcing::Bessel {
                    vr: vr.unwrap_or(-2.0),
                },
                Some(path) => {
                    let text = std::fs::read_to_string(&path)
                        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
                    let (mut r, mut f) = (vec![], vec![]);
                    for (i, line) in text.lines().enumerate() {
                        let line = line.trim();
                        if line.is_empty()
                            || (i == 0 && line.starts_with(|c: char| c.is_ascii_alphabetic()))
                        {
                            continue;
                        }
                        let v: Vec<&str> = line.split(',').collect();
                        let [a, b] = v[..] else {
                            anyhow::bail!("{} line {}: give `r,f`", path.display(), i + 1);
                        };
                        let parse = |s: &str| {
                            s.trim().parse::<f64>().map_err(|e| {
                                anyhow::anyhow!("{} line {}: {e}", path.display(), i + 1)
                            })
                        };
                        r.push(parse(a)?);
                        f.push(parse(b)?);
                    }
                    eoshape::Forcing::Samples { r, slip: f }
                }
            };
            let settings = eoshape::AxisymSettings {
                alpha,
                beta,
                nu,
                radius,
                forcing,
                time,
                tolerance,
            };
            settings.validate()?;
            let mut sol = match time {
                None => eoshape::solve_steady(&settings)?,
                Some(_) => eoshape::solve_transient(&settings, &[])?.0,
            };
            let inputs: Vec<(&str, &std::path::Path)> =
                slip_path.iter().map(|p| ("slip", p.as_path())).collect();
            sol.report.provenance = provenance(&inputs)?;
            eoshape::write_axisym(&out, &sol)?;
            emit_json(&sol.report)?;
            for w in &sol.report.warnings {
                eprintln!("warning: {}", eoshape::tidy_numbers(w));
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
        }
        Command::Forward {
            patches,
            drive,
            design: design_dir,
            amplitudes,
            resolution,
            lambda,
            time,
            times,
            modes,
            grid,
            out,
        } => {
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
            let saved = match (&design_dir, &amplitudes) {
                (Some(_), Some(_)) => {
                    anyhow::bail!("give --design DIR or --amplitudes FILE, not both")
                }
                (Some(dir), None) => Some(eoshape::SavedDesign::from_folder(dir)?),
                (None, Some(file)) => {
                    let g = resolution.map(PatchGrid::square);
                    let (grid, amplitudes) = eoshape::read_amplitudes(&file.to_string_lossy(), g)?;
                    Some(eoshape::SavedDesign {
                        grid,
                        amplitudes,
                        settings: ForwardSettings::default(),
                    })
                }
                (None, None) => None,
            };
            // a saved design's settings, each overridden by a flag given
            let base = saved
                .as_ref()
                .map(|s| s.settings.clone())
                .unwrap_or_default();
            let settings = ForwardSettings {
                lambda: lambda.unwrap_or(base.lambda),
                time: time.or(base.time),
                modes: modes.or(base.modes),
                grid: grid.unwrap_or(base.grid),
                ..base
            };
            settings.validate()?;
            let (set, grid_drive) = match (patches.clone(), drive.clone(), saved) {
                (Some(p), None, None) => {
                    if resolution.is_some() {
                        anyhow::bail!(
                            "--resolution applies to a --drive grid or --amplitudes, not to PATCHES.json"
                        );
                    }
                    (Some(PatchSet::from_path(&p)?), None)
                }
                (None, Some(d), None) => {
                    let text = std::fs::read_to_string(&d)
                        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", d.display()))?;
                    let g = resolution.map(PatchGrid::square);
                    (None, Some(eoshape::DriveGrid::from_csv(&text, &d, g)?))
                }
                (None, None, Some(saved)) => {
                    if design_dir.is_some() && resolution.is_some() {
                        anyhow::bail!("--resolution is read from the design's report: drop it");
                    }
                    (None, Some(saved.drive()?))
                }
                (None, None, None) => anyhow::bail!(
                    "give PATCHES.json, --drive drive.csv, --design DIR or --amplitudes FILE"
                ),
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
                let mut run = eoshape::forward_series(act, &settings, &times)?;
                run.report.provenance = provenance(&inputs)?;
                eoshape::write_series(&out, &run)?;
                emit_json(&run.report)?;
                for n in &run.report.notes {
                    eprintln!("note: {n}");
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
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// A progress bar on a terminal, shown once a run has taken a second.
struct Progress {
    total: usize,
    started: std::time::Instant,
    done: std::sync::atomic::AtomicUsize,
    bar: std::sync::OnceLock<indicatif::ProgressBar>,
    tty: bool,
}

impl Progress {
    fn new(total: usize) -> Progress {
        Progress {
            total,
            started: std::time::Instant::now(),
            done: std::sync::atomic::AtomicUsize::new(0),
            bar: std::sync::OnceLock::new(),
            tty: std::io::stderr().is_terminal() && !stdout_mode().quiet,
        }
    }

    /// One more step done.
    fn tick(&self) {
        let n = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        if self.tty && self.started.elapsed().as_secs_f64() > 1.0 {
            self.bar
                .get_or_init(|| indicatif::ProgressBar::new(self.total as u64))
                .set_position(n as u64);
        }
    }

    fn finish(&self) {
        if let Some(b) = self.bar.get() {
            b.finish_and_clear();
        }
    }
}

/// The coarsest D of each (method, lambda, modes) whose error is at most `max_error`.
/// `--max-error` must be a positive number.
fn check_max_error(max_error: Option<f64>) -> Result<()> {
    if let Some(e) = max_error {
        if !(e.is_finite() && e > 0.0) {
            anyhow::bail!("--max-error must be a positive number (got {e})");
        }
    }
    Ok(())
}

fn print_coarsest(result: &eoshape::Sweep, max_error: Option<f64>) {
    let Some(e) = max_error else { return };
    for (l, m, s, d) in result.coarsest(e) {
        match d {
            Some(d) => {
                summary!("  {m} lambda={l} modes={s}: coarsest D with rel_l2_error <= {e}: {d}")
            }
            None => {
                summary!("  {m} lambda={l} modes={s}: no swept D reaches rel_l2_error <= {e}")
            }
        }
    }
}

/// The flags of a design in time.
struct SequenceArgs {
    target: Option<String>,
    resolution: Option<usize>,
    modes: String,
    lambda: f64,
    time: Option<f64>,
    method: String,
    ridge: Option<f64>,
    read: ReadArgs,
    tolerance: f64,
    out: Option<PathBuf>,
    full_qp: bool,
    in_time: TimeDesign,
}

/// `design --frames` / `--velocity`: the drive of a sequence of shapes.
fn sequence(a: SequenceArgs) -> Result<ExitCode> {
    if a.time.is_some() {
        anyhow::bail!(
            "--time does not apply to a design in time: give --frame-times or --frame-interval"
        );
    }
    if a.method != "spectral" || a.ridge.is_some() || a.full_qp {
        anyhow::bail!("a design in time is spectral: --method, --ridge and --full-qp do not apply");
    }
    let out = a
        .out
        .ok_or_else(|| anyhow::anyhow!("--out DIR is required"))?;
    let input_paths: Vec<PathBuf>;
    let (targets_in, moving) = match (&a.in_time.frames, &a.in_time.velocity) {
        (Some(_), Some(_)) => anyhow::bail!("give --frames or --velocity, not both"),
        (Some(list), None) => {
            if a.target.is_some() || a.in_time.frame_count.is_some() {
                anyhow::bail!(
                    "with --frames the targets are the frames: drop TARGET and --frame-count"
                );
            }
            let p = std::path::Path::new(list);
            let paths: Vec<PathBuf> = if p.is_dir() {
                let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                    .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", p.display()))?
                    .filter_map(|e| e.ok().map(|e| e.path()))
                    .filter(|x| {
                        x.extension().is_some_and(|e| {
                            e.eq_ignore_ascii_case("png") || e.eq_ignore_ascii_case("npy")
                        })
                    })
                    .collect();
                v.sort();
                if v.is_empty() {
                    anyhow::bail!("{} holds no PNG or NPY frames", p.display());
                }
                v
            } else {
                list.split(',').map(|s| PathBuf::from(s.trim())).collect()
            };
            let targets = paths
                .iter()
                .map(|p| Target::open(&p.to_string_lossy(), a.read.options()))
                .collect::<eoshape::Result<Vec<_>>>()?;
            input_paths = paths;
            (targets, None)
        }
        (None, Some(v)) => {
            let t = a
                .target
                .as_deref()
                .ok_or_else(|| anyhow::anyhow!("--velocity moves TARGET: give one"))?;
            let vel = eoshape::parse_numbers(v, "velocity")?;
            let [vx, vy] = vel[..] else {
                anyhow::bail!("--velocity takes two numbers vx,vy");
            };
            input_paths = vec![PathBuf::from(t)];
            (vec![Target::open(t, a.read.options())?], Some((vx, vy)))
        }
        (None, None) => anyhow::bail!("give --frames or --velocity"),
    };
    let count = match (moving, a.in_time.frame_count) {
        (Some(_), Some(k)) => k,
        (Some(_), None) => a
            .in_time
            .frame_times
            .as_deref()
            .map(|s| s.split(',').count())
            .ok_or_else(|| {
                anyhow::anyhow!("a moving target needs --frame-count (or --frame-times)")
            })?,
        (None, _) => targets_in.len(),
    };
    let frame_times = match (a.in_time.frame_interval, &a.in_time.frame_times) {
        (Some(_), Some(_)) => anyhow::bail!("give --frame-interval or --frame-times, not both"),
        (Some(dt), None) => {
            if !(dt.is_finite() && dt > 0.0) {
                anyhow::bail!("--frame-interval must be finite and positive (got {dt})");
            }
            (1..=count).map(|k| k as f64 * dt).collect()
        }
        (None, Some(s)) => eoshape::parse_numbers(s, "frame times")?,
        (None, None) => anyhow::bail!("give --frame-interval or --frame-times"),
    };
    if frame_times.len() != count {
        anyhow::bail!("{} frame times for {count} frames", frame_times.len());
    }
    let mut modes: Modes = a.modes.parse()?;
    if let Modes::Auto { tolerance: t } = &mut modes {
        *t = a.tolerance;
    }
    let settings = eoshape::SequenceSettings {
        grid: PatchGrid::square(a.resolution.unwrap_or(28)),
        modes,
        lambda: a.lambda,
        frame_times,
        weights: a
            .in_time
            .frame_weights
            .as_deref()
            .map(|w| eoshape::parse_numbers(w, "frame weights"))
            .transpose()?,
        periodic: a.in_time.periodic,
        ..eoshape::SequenceSettings::default()
    };
    settings.validate()?;
    let targets = match moving {
        Some(v) => eoshape::travelling_targets(
            &targets_in[0],
            &settings.membrane,
            v,
            &settings.frame_times,
        )?,
        None => targets_in,
    };
    let mut d = eoshape::design_sequence(&targets, &settings)?;
    let inputs: Vec<(&str, &std::path::Path)> = input_paths
        .iter()
        .map(|p| ("target", p.as_path()))
        .collect();
    d.report.provenance = provenance(&inputs)?;
    eoshape::write_sequence(&out, &d, &targets)?;
    emit_json(&d.report)?;
    for w in &d.report.warnings {
        eprintln!("warning: {}", eoshape::tidy_numbers(w));
    }
    let r = &d.report;
    summary!(
        "D = {}, K = {} frames{}, M = {}, rel_l2_error = {:.6e} (static floor {:.6e}), drive in [{:.4e}, {:.4e}], {:.1} ms -> {}",
        settings.grid.nx,
        r.frames,
        if r.periodic { " (periodic)" } else { "" },
        r.modes,
        r.rel_l2_error,
        r.static_rel_l2_error,
        r.amplitude_min,
        r.amplitude_max,
        r.timings_ms.total,
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            // one line, whatever a file name or a parser quoted into the message
            let line: String = eoshape::tidy_numbers(&e.to_string())
                .chars()
                .flat_map(|c| {
                    let esc: Vec<char> = if c.is_control() {
                        c.escape_default().collect()
                    } else {
                        vec![c]
                    };
                    esc
                })
                .collect();
            eprintln!("error: {line}");
            ExitCode::from(1)
        }
    }
}
