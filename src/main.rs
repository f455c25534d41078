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
    /// Refuse, before it starts, a run estimated to need more memory than this (bytes, or
    /// with a suffix K, M, G or T, powers of 1024); default: the memory available now.
    #[arg(long, global = true, value_parser = parse_bytes)]
    memory_limit: Option<f64>,
    /// Refuse, before it starts, a run estimated to take longer than this many seconds
    /// on this machine; default: no limit.
    #[arg(long, global = true, value_parser = parse_seconds)]
    time_limit: Option<f64>,
    #[command(subcommand)]
    command: Command,
}

/// `4096`, `1.5e9`, `512M`, `8G`: bytes, with an optional power-of-1024 suffix.
fn parse_bytes(s: &str) -> std::result::Result<f64, String> {
    let t = s.trim();
    let (num, scale) = match t.char_indices().last() {
        Some((i, c)) if c.is_ascii_alphabetic() => {
            let power = match c.to_ascii_uppercase() {
                'K' => 1,
                'M' => 2,
                'G' => 3,
                'T' => 4,
                _ => return Err(format!("unknown size suffix '{c}' (use K, M, G or T)")),
            };
            (&t[..i], 1024f64.powi(power))
        }
        _ => (t, 1.0),
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("'{s}' is not a size in bytes (e.g. 4G)"))?;
    let bytes = v * scale;
    if bytes.is_finite() && bytes > 0.0 {
        Ok(bytes)
    } else {
        Err(format!(
            "the memory limit must be finite and positive (got {s})"
        ))
    }
}

fn parse_seconds(s: &str) -> std::result::Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!(
            "the time limit must be a finite positive number of seconds (got {s})"
        )),
    }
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
    Design(cli::design::DesignArgs),
    /// Compare D x D resolutions: every combination in parallel, `sweep.csv` and charts.
    Sweep(cli::sweep::SweepArgs),
    /// Combine the parts of a sharded sweep (folders with sweep-part.json) into sweep.csv
    /// and its charts.
    Merge(cli::merge::MergeArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions { shell: clap_complete::Shell },
    /// Print the manual page (roff) on stdout.
    Man,
    /// Every method against every (D, lambda): where each breaks down, loses rank or falls
    /// behind the best.
    Stability(cli::stability::StabilityArgs),
    /// The nonlinear axisymmetric membrane of §6 (finite alpha and beta): steady state, or
    /// the transient from rest with --time.
    Axisym(cli::axisym::AxisymArgs),
    /// Deformation and pressure of given patches, at one time, at many or at steady state.
    Forward(cli::forward::ForwardArgs),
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
    eoshape::set_limits(eoshape::Limits {
        memory_bytes: cli.memory_limit,
        seconds: cli.time_limit,
    })?;
    match cli.command {
        Command::Design(mut a) => match a.scene.take() {
            Some(scene_path) => cli::design::scene(a, scene_path),
            None => cli::design::plain(a),
        },
        Command::Sweep(a) => cli::sweep::run(a),
        Command::Completions { shell } => {
            let mut cmd = Cli::command();
            clap_complete::generate(shell, &mut cmd, "eoshape", &mut std::io::stdout());
            Ok(ExitCode::SUCCESS)
        }
        Command::Man => {
            let mut page = Vec::new();
            clap_mangen::Man::new(Cli::command()).render(&mut page)?;
            use std::io::Write;
            std::io::stdout().write_all(&page)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Merge(a) => cli::merge::run(a),
        Command::Stability(a) => cli::stability::run(a),
        Command::Axisym(a) => cli::axisym::run(a),
        Command::Forward(a) => cli::forward::run(a),
    }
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

mod cli;
