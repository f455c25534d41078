//! The parse of the command line, its errors on one line. (The flag combinations a run
//! refuses are checked on typed fields: by each design mode in `design.rs`, and by the
//! library's `DesignSpec` and `SequenceSpec`.)

use crate::cli::prelude::*;

/// Parses the command line into `C`; a parse error is printed on one line (with the accepted values when clap lists them) and becomes the
/// exit code 2.
pub(crate) fn parse<C: clap::Parser>() -> Result<std::result::Result<C, ExitCode>> {
    let matches = match C::command().try_get_matches() {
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
                tell(format_args!("{first} {}", items.join(", ")));
                return Ok(Err(ExitCode::from(2)));
            }
            let values = lines.find(|l| l.starts_with("[possible values"));
            match values {
                Some(v) => tell(format_args!("{first} {v}")),
                None => tell(format_args!("{first}")),
            }
            return Ok(Err(ExitCode::from(2)));
        }
    };
    Ok(Ok(C::from_arg_matches(&matches)?))
}
