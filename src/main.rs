//! `eoshape`: the command line over the library. The top-level flags and the dispatch to
//! one file per subcommand (`cli/`).

use anyhow::Result;
use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cli;

/// Large arrays on transparent huge pages: far fewer page faults (see `eoshape::HugePages`).
#[global_allocator]
static ALLOC: eoshape::HugePages = eoshape::HugePages;

#[derive(Parser)]
#[command(
    name = "eoshape",
    version,
    about = "Inverse design of electro-osmotic actuation of a pre-stretched elastic sheet"
)]
#[expect(
    clippy::struct_excessive_bools,
    reason = "the global flags of a command line"
)]
struct Cli {
    /// Print the run's report (JSON, the keys of report.json) on stdout instead of the
    /// summary line.
    #[arg(long, global = true, help_heading = "Global options")]
    json: bool,
    /// Print nothing on success (warnings still go to stderr).
    #[arg(
        long,
        global = true,
        help_heading = "Global options",
        conflicts_with = "json"
    )]
    quiet: bool,
    /// Refuse, before it starts, a run estimated to need more memory than this (bytes, or
    /// with a suffix K, M, G or T, powers of 1024); default: the memory available now.
    #[arg(long, global = true, help_heading = "Global options", value_parser = cli::args::parse_bytes)]
    memory_limit: Option<f64>,
    /// Refuse, before it starts, a run estimated to take longer than this many seconds
    /// on this machine; default: no limit.
    #[arg(long, global = true, help_heading = "Global options", value_parser = cli::args::parse_seconds)]
    time_limit: Option<f64>,
    /// Exit with status 3 when the run gave any warning (its results are still written):
    /// for scripts, where a warning on stderr would go unread.
    #[arg(long, global = true, help_heading = "Global options")]
    strict: bool,
    /// On exit, print to stderr the run's memory estimate (the largest any stage checked
    /// before allocating) beside the peak resident memory it reached.
    #[arg(long, global = true, help_heading = "Global options")]
    resources: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Design patch amplitudes for a target (an image, an array or `bump`); with
    /// `--scene`, the bounded design of a physical device in SI units.
    Design(cli::design::DesignArgs),
    /// Compare D x D resolutions: every combination in parallel, `sweep.csv` and charts.
    Sweep(cli::sweep::SweepArgs),
    /// Combine the parts of a sharded sweep (folders with sweep-part.json) into sweep.csv
    /// and its charts.
    Merge(cli::merge::MergeArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions {
        /// The shell to complete for.
        shell: clap_complete::Shell,
    },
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

fn run() -> Result<ExitCode> {
    use clap::CommandFactory;
    let cli: Cli = match cli::checks::parse()? {
        Ok(cli) => cli,
        Err(code) => return Ok(code),
    };
    cli::output::set_stdout(cli.json, cli.quiet);
    // a bad EOSHAPE_MEMORY_LIMIT or EOSHAPE_TIME_LIMIT is refused, never ignored
    eoshape::Limits::from_env()?;
    eoshape::set_limits(
        eoshape::Limits::default()
            .memory_bytes(cli.memory_limit)
            .seconds(cli.time_limit),
    )?;
    let strict = cli.strict;
    let resources = cli.resources;
    let code = match cli.command {
        Command::Design(a) => cli::design::run(a),
        Command::Sweep(a) => cli::sweep::run(a),
        Command::Completions { shell } => {
            use std::io::Write;
            let mut cmd = Cli::command();
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut cmd, "eoshape", &mut script);
            std::io::stdout().write_all(&script)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Man => {
            use std::io::Write;
            let mut page = Vec::new();
            clap_mangen::Man::new(Cli::command()).render(&mut page)?;
            std::io::stdout().write_all(&page)?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Merge(a) => cli::merge::run(a),
        Command::Stability(a) => cli::stability::run(a),
        Command::Axisym(a) => cli::axisym::run(a),
        Command::Forward(a) => cli::forward::run(&a),
    }?;
    if resources {
        cli::output::tell(format_args!(
            "resources: estimated peak {:.0} bytes, measured peak {} bytes",
            eoshape::largest_estimate_bytes(),
            eoshape::peak_resident_bytes().map_or("unknown".to_string(), |b| format!("{b:.0}"))
        ));
    }
    let warned = cli::output::warnings_given();
    if strict && warned > 0 && code == ExitCode::SUCCESS {
        cli::output::tell(format_args!(
            "error: --strict: the run gave {warned} warning{} (its results are written)",
            if warned == 1 { "" } else { "s" }
        ));
        return Ok(ExitCode::from(3));
    }
    Ok(code)
}

fn main() -> ExitCode {
    // a file-size limit (RLIMIT_FSIZE) makes a write fail with EFBIG, which ends the run in
    // one line and removes its staging folder, instead of killing it by SIGXFSZ
    #[cfg(target_os = "linux")]
    // SAFETY: setting a signal's disposition to "ignore" before any thread starts
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    let code = run().unwrap_or_else(|e| cli::output::fail(&e));
    match cli::output::stream_failure() {
        Some(failure) => {
            use std::io::Write;
            // stderr may be what failed: then the exit code alone tells
            let _ = writeln!(std::io::stderr(), "error: {failure}");
            ExitCode::from(1)
        }
        None => code,
    }
}
