//! Flag combinations the command line refuses rather than ignores, and the parse itself.

use crate::cli::prelude::*;

/// Parses the command line into `C` and refuses ignored flag combinations; a parse error
/// is printed on one line (with the accepted values when clap lists them) and becomes the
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
    refuse_with_scene(&matches)?;
    refuse_ignored(&matches)?;
    Ok(Ok(C::from_arg_matches(&matches)?))
}

/// The flags given on the command line (not defaulted) among `ids`, as `--flag` names.
pub(crate) fn given(matches: &clap::ArgMatches, ids: &[&str]) -> Vec<String> {
    ids.iter()
        .filter(|id| {
            matches.try_get_raw(id).ok().flatten().is_some()
                && matches.value_source(id) == Some(clap::parser::ValueSource::CommandLine)
        })
        .map(|id| format!("--{}", id.replace('_', "-")))
        .collect()
}

/// Refuses flags a scene run would otherwise ignore: the scene file sets these.
pub(crate) fn refuse_with_scene(matches: &clap::ArgMatches) -> Result<()> {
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
pub(crate) fn refuse_ignored(matches: &clap::ArgMatches) -> Result<()> {
    let Some(("design", sub)) = matches.subcommand() else {
        return Ok(());
    };
    let value = |id: &str| sub.get_one::<String>(id).map(String::as_str);
    if !given(sub, &["ridge"]).is_empty()
        && sub.get_one::<Method>("method") != Some(&Method::Tikhonov)
    {
        anyhow::bail!(
            "--ridge is the weight of --method tikhonov: give --method tikhonov, or drop --ridge"
        );
    }
    if !given(sub, &["tolerance"]).is_empty() && value("modes") != Some("auto") {
        anyhow::bail!("--tolerance is the tolerance of --modes auto: drop it with a fixed --modes");
    }
    Ok(())
}
