//! What goes to stdout and stderr: the summary line, the report as JSON, progress, and
//! a failed run's one-line error.

use anyhow::Result;
use std::io::IsTerminal;
use std::process::ExitCode;

/// What goes to stdout: the summary line, the report as JSON, or nothing.
#[derive(Clone, Copy, Default)]
pub(crate) struct Stdout {
    pub(crate) json: bool,
    pub(crate) quiet: bool,
}

pub(crate) static STDOUT: std::sync::OnceLock<Stdout> = std::sync::OnceLock::new();

pub(crate) fn stdout_mode() -> Stdout {
    STDOUT.get().copied().unwrap_or_default()
}

/// The report on stdout with --json.
pub(crate) fn emit_json(report: &impl serde::Serialize) -> Result<()> {
    if stdout_mode().json {
        say(format_args!("{}", eoshape::report_json(report)?));
    }
    Ok(())
}

/// The first failure to write to stdout or stderr (a closed pipe, a full device): the run
/// ends in an error instead of a panic, after its folder is complete.
static STREAM_FAILURE: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// How many warnings the run gave (`--strict` makes any of them a non-zero exit).
static WARNINGS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// A warning of the run's report, one line on stderr.
pub(crate) fn warn(w: &str) {
    WARNINGS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    tell(format_args!("warning: {}", eoshape::tidy_numbers(w)));
}

/// How many warnings [`warn`] gave.
pub(crate) fn warnings_given() -> usize {
    WARNINGS.load(std::sync::atomic::Ordering::Relaxed)
}

/// One line on stdout.
pub(crate) fn say(line: std::fmt::Arguments<'_>) {
    write_line(&mut std::io::stdout().lock(), "stdout", line);
}

/// One line on stderr.
pub(crate) fn tell(line: std::fmt::Arguments<'_>) {
    write_line(&mut std::io::stderr().lock(), "stderr", line);
}

fn write_line(w: &mut dyn std::io::Write, name: &str, line: std::fmt::Arguments<'_>) {
    if let Err(e) = w.write_fmt(line).and_then(|()| w.write_all(b"\n")) {
        let _ = STREAM_FAILURE.set(format!("cannot write to {name}: {e}"));
    }
}

/// Flushes stdout and gives the first failure to write to stdout or stderr, if any.
pub(crate) fn stream_failure() -> Option<&'static str> {
    use std::io::Write;
    if let Err(e) = std::io::stdout().flush() {
        let _ = STREAM_FAILURE.set(format!("cannot write to stdout: {e}"));
    }
    STREAM_FAILURE.get().map(String::as_str)
}

/// The provenance of this run: the command line and the input files given.
pub(crate) fn provenance(
    inputs: &[(&str, &std::path::Path)],
) -> eoshape::Result<eoshape::Provenance> {
    // a path that is not UTF-8 is recorded with its bad bytes replaced
    eoshape::Provenance::new(
        std::env::args_os()
            .map(|a| a.to_string_lossy().into_owned())
            .collect(),
        inputs,
    )
}

/// Refuses, before the run starts, an `--out` that holds one of the run's inputs.
pub(crate) fn check_out(out: &std::path::Path, inputs: &[(&str, &std::path::Path)]) -> Result<()> {
    let paths: Vec<&std::path::Path> = inputs.iter().map(|(_, p)| *p).collect();
    eoshape::refuse_inputs_inside(out, &paths)?;
    Ok(())
}

/// Sets what goes to stdout for the rest of the run.
pub(crate) fn set_stdout(json: bool, quiet: bool) {
    let _ = STDOUT.set(Stdout { json, quiet });
}

/// A progress bar on a terminal, shown once a run has taken a second.
pub(crate) struct Progress {
    pub(crate) total: usize,
    pub(crate) started: std::time::Instant,
    pub(crate) done: std::sync::atomic::AtomicUsize,
    pub(crate) bar: std::sync::OnceLock<indicatif::ProgressBar>,
    pub(crate) tty: bool,
}

impl Progress {
    pub(crate) fn new(total: usize) -> Progress {
        Progress {
            total,
            started: std::time::Instant::now(),
            done: std::sync::atomic::AtomicUsize::new(0),
            bar: std::sync::OnceLock::new(),
            tty: std::io::stderr().is_terminal() && !stdout_mode().quiet,
        }
    }

    /// One more step done.
    pub(crate) fn tick(&self) {
        let n = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        if self.tty && self.started.elapsed().as_secs_f64() > 1.0 {
            self.bar
                .get_or_init(|| {
                    let style = indicatif::ProgressStyle::with_template(
                        "{bar:40} {pos}/{len}, {elapsed} so far, about {eta} left",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar());
                    indicatif::ProgressBar::new(self.total as u64).with_style(style)
                })
                .set_position(n as u64);
        }
    }

    pub(crate) fn finish(&self) {
        if let Some(b) = self.bar.get() {
            b.finish_and_clear();
        }
    }
}

/// The coarsest D of each (method, lambda, modes) whose error is at most `max_error`.
/// `--max-error` must be a positive number.
pub(crate) fn check_max_error(max_error: Option<f64>) -> Result<()> {
    if let Some(e) = max_error {
        if !(e.is_finite() && e > 0.0) {
            anyhow::bail!("--max-error must be a positive number (got {e})");
        }
    }
    Ok(())
}

pub(crate) fn print_coarsest(result: &eoshape::Sweep, max_error: Option<f64>) {
    let Some(e) = max_error else { return };
    for (l, m, s, d) in result.coarsest(e) {
        match d {
            Some(d) => {
                summary!("  {m} lambda={l} modes={s}: coarsest D with rel_l2_error <= {e}: {d}");
            }
            None => {
                summary!("  {m} lambda={l} modes={s}: no swept D reaches rel_l2_error <= {e}");
            }
        }
    }
}

/// Prints a failed run's error on one line (control characters escaped, numbers tidied)
/// and gives the exit code 1.
pub(crate) fn fail(e: &anyhow::Error) -> ExitCode {
    {
        {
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
            tell(format_args!("error: {line}"));
            ExitCode::from(1)
        }
    }
}
