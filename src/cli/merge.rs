//! `eoshape merge`.

use crate::cli::prelude::*;

/// The flags of `eoshape merge`.
#[derive(clap::Args)]
pub(crate) struct MergeArgs {
    /// The shards' output folders (or their sweep-part.json files).
    #[arg(required = true)]
    parts: Vec<PathBuf>,
    /// Name the coarsest D whose error is at most this.
    #[arg(long)]
    max_error: Option<f64>,
    /// Output folder: the merged sweep.csv and its charts.
    #[arg(long)]
    out: PathBuf,
}

pub(crate) fn run(a: MergeArgs) -> Result<ExitCode> {
    let MergeArgs {
        parts,
        max_error,
        out,
        ..
    } = a;
    check_max_error(max_error)?;
    let inputs: Vec<(&str, &std::path::Path)> =
        parts.iter().map(|p| ("part", p.as_path())).collect();
    check_out(&out, &inputs)?;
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
    Ok(ExitCode::SUCCESS)
}
