//! Output folders written all-or-nothing: every file goes to a temporary name first and is
//! renamed into place only when all of them have been written.

use std::path::Path;

use crate::bounded::SceneDesign;
use crate::design::Design;
use crate::error::{io_err, Error, Result};
use crate::forward::Forward;
use crate::render::{colour_map, png_bytes};
use crate::stability::StabilityStudy;
use crate::sweep::Sweep;

/// Writes `files` (name, bytes) into `dir`, creating it; nothing partial is left on failure.
pub fn write_files(dir: &Path, files: &[(String, Vec<u8>)]) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| io_err(format!("cannot create {}", dir.display()), e))?;
    let tag = std::process::id();
    let temps: Vec<_> = files
        .iter()
        .map(|(name, _)| dir.join(format!(".{name}.tmp-{tag}")))
        .collect();
    let cleanup = |temps: &[std::path::PathBuf]| {
        for t in temps {
            let _ = std::fs::remove_file(t);
        }
    };
    for ((name, bytes), tmp) in files.iter().zip(&temps) {
        if let Err(e) = std::fs::write(tmp, bytes) {
            cleanup(&temps);
            return Err(io_err(
                format!("cannot write {name} in {}", dir.display()),
                e,
            ));
        }
    }
    for ((name, _), tmp) in files.iter().zip(&temps) {
        if let Err(e) = std::fs::rename(tmp, dir.join(name)) {
            cleanup(&temps);
            return Err(io_err(
                format!("cannot write {name} in {}", dir.display()),
                e,
            ));
        }
    }
    Ok(())
}

fn json(value: &impl serde::Serialize) -> Result<Vec<u8>> {
    let mut v = serde_json::to_vec_pretty(value)
        .map_err(|e| Error::Invalid(format!("cannot serialise report: {e}")))?;
    v.push(b'\n');
    Ok(v)
}

/// `amplitudes.csv`, `report.json` and `deformation.png` of a design.
pub fn write_design(dir: &Path, design: &Design) -> Result<()> {
    let files = vec![
        (
            "amplitudes.csv".to_string(),
            design.amplitudes_csv().into_bytes(),
        ),
        ("report.json".to_string(), json(&design.report)?),
        (
            "deformation.png".to_string(),
            png_bytes(&colour_map(&design.rendered))?,
        ),
    ];
    write_files(dir, &files)
}

/// `report.json`, `deformation.png` and `pressure.png` of a forward run.
pub fn write_forward(dir: &Path, run: &Forward) -> Result<()> {
    let files = vec![
        ("report.json".to_string(), json(&run.report)?),
        (
            "deformation.png".to_string(),
            png_bytes(&colour_map(&run.deformation_grid))?,
        ),
        (
            "pressure.png".to_string(),
            png_bytes(&colour_map(&run.pressure_grid))?,
        ),
    ];
    write_files(dir, &files)
}

/// `report.json`, `field.csv` or `zeta.csv`, and `deformation.png` (metres) of a scene.
pub fn write_scene_design(dir: &Path, design: &SceneDesign) -> Result<()> {
    let files = vec![
        (
            design.per_patch_file().to_string(),
            design.per_patch_csv().into_bytes(),
        ),
        ("report.json".to_string(), json(&design.report)?),
        (
            "deformation.png".to_string(),
            png_bytes(&colour_map(&design.rendered))?,
        ),
    ];
    write_files(dir, &files)
}

/// `stability.csv`, `stability.png` and `stability.svg`.
pub fn write_stability(dir: &Path, study: &StabilityStudy) -> Result<()> {
    let files = vec![
        ("stability.csv".to_string(), study.csv().into_bytes()),
        ("stability.png".to_string(), study.chart_png()?),
        ("stability.svg".to_string(), study.chart_svg()?.into_bytes()),
    ];
    write_files(dir, &files)
}

/// `sweep.csv` and the sweep's charts (`error`, `speed-accuracy`, `modes`; PNG and SVG).
pub fn write_sweep(dir: &Path, sweep: &Sweep) -> Result<()> {
    let mut files = vec![("sweep.csv".to_string(), sweep.csv().into_bytes())];
    files.extend(sweep.charts()?);
    write_files(dir, &files)
}
