//! The command line: the flag groups several subcommands share (`args`), the flag
//! combinations it refuses (`checks`), what goes to stdout and stderr (`output`), and the
//! subcommands, one file each. `main.rs` holds the top-level flags and dispatches.

/// A summary line for a person at a terminal (not with --json or --quiet).
macro_rules! summary {
    ($($t:tt)*) => {
        if !stdout_mode().json && !stdout_mode().quiet {
            $crate::cli::output::say(format_args!($($t)*));
        }
    };
}

pub(crate) mod args;
pub(crate) mod checks;
pub(crate) mod output;
pub(crate) mod prelude;

pub(crate) mod axisym;
pub(crate) mod design;
pub(crate) mod forward;
pub(crate) mod merge;
pub(crate) mod stability;
pub(crate) mod sweep;
