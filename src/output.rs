//! Output folders written all-or-nothing: every file goes to a temporary name first and is
//! renamed into place only when all of them have been written.

use std::path::Path;

use crate::bounded::SceneDesign;
use crate::design::Design;
use crate::error::{io_err, Error, Result};
use crate::forward::Forward;
use crate::pictures::{cross_sections_png, field_png, map_png};
use crate::stability::StabilityStudy;
use crate::sweep::Sweep;
use crate::target::Target;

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

/// `amplitudes.csv`, `report.json`, `deformation.png` (colour bar, axes, title),
/// `cross-sections.png` (target and achieved through the target's peak) and
/// `amplitudes.png` of a design of `target`.
pub fn write_design(dir: &Path, design: &Design, target: &Target) -> Result<()> {
    let m = design.deformation.membrane;
    let extent = (m.length, m.width);
    let r = &design.report;
    let title = format!(
        "deformation, D = {}, lambda = {}, rel. L2 error {:.3e}",
        design.grid.nx, r.lambda, r.rel_l2_error
    );
    let (nx, ny) = (design.grid.nx, design.grid.ny);
    let amps: Vec<f64> = (0..ny)
        .rev()
        .flat_map(|q| (0..nx).map(move |p| (p, q)))
        .map(|(p, q)| design.amplitude(p, q))
        .collect();
    let files = vec![
        (
            "amplitudes.csv".to_string(),
            design.amplitudes_csv().into_bytes(),
        ),
        ("report.json".to_string(), json(&design.report)?),
        (
            "deformation.png".to_string(),
            field_png(&design.rendered, extent, &title, "d")?,
        ),
        (
            "cross-sections.png".to_string(),
            cross_sections_png(&design.rendered, &|x, y| target.value_at(&m, x, y), extent)?,
        ),
        (
            "amplitudes.png".to_string(),
            map_png(
                &amps,
                nx,
                ny,
                extent,
                &format!("patch amplitudes, {nx} x {ny}"),
                "a",
            )?,
        ),
    ];
    write_files(dir, &files)
}

/// `report.json`, `deformation.png` and `pressure.png` of a forward run.
pub fn write_forward(dir: &Path, run: &Forward) -> Result<()> {
    let m = run.deformation.membrane;
    let extent = (m.length, m.width);
    let files = vec![
        ("report.json".to_string(), json(&run.report)?),
        (
            "deformation.png".to_string(),
            field_png(&run.deformation_grid, extent, "deformation", "d")?,
        ),
        (
            "pressure.png".to_string(),
            field_png(&run.pressure_grid, extent, "pressure", "p")?,
        ),
    ];
    write_files(dir, &files)
}

/// `report.json`, `field.csv` or `zeta.csv`, and `deformation.png` (metres) of a scene.
pub fn write_scene_design(dir: &Path, design: &SceneDesign) -> Result<()> {
    let m = design.deformation.membrane;
    let title = format!(
        "bounded design, rel. L2 error {:.3e}",
        design.report.rel_l2_error
    );
    let files = vec![
        (
            design.per_patch_file().to_string(),
            design.per_patch_csv().into_bytes(),
        ),
        ("report.json".to_string(), json(&design.report)?),
        (
            "deformation.png".to_string(),
            field_png(&design.rendered, (m.length, m.width), &title, "d [m]")?,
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
