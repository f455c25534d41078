//! The README's device pictures: the shipped scene (`targets/step-channel.toml`) designed
//! and written as `eoshape design --scene` writes it, its electrode map and deformation
//! copied to `docs/figures/device-electrodes.png` and `device-deformation.png`.
//!
//! Run: `cargo run --release --example device_figures [-- OUT_DIR]` (default
//! `docs/figures`).

use std::path::{Path, PathBuf};

use eoshape::{design_scene, write_scene_design, FigureData, Scene};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let figs = std::env::args()
        .nth(1)
        .map_or_else(|| root.join("docs/figures"), PathBuf::from);
    let scene = Scene::from_path(&root.join("targets/step-channel.toml"))?;
    let target = scene.open_target()?;
    let design = design_scene(&scene, &target)?;
    let out = tempfile::tempdir()?;
    let folder = out.path().join("device");
    FigureData::start();
    write_scene_design(&folder, &design, &target)?;
    // one digest for the folder's pictures
    let digest = FigureData::take().unwrap_or_default();
    FigureData::stop();
    std::fs::create_dir_all(&figs)?;
    for (from, to) in [
        ("electrodes.png", "device-electrodes.png"),
        ("deformation.png", "device-deformation.png"),
    ] {
        std::fs::copy(folder.join(from), figs.join(to))?;
    }
    println!("figure-data device-electrodes.png+device-deformation.png {digest}");
    println!(
        "rel_l2_error {:.4} (unbounded {:.4}), {} of {} electrodes at a bound, peak {:.3e} m",
        design.report.rel_l2_error,
        design.report.unbounded_rel_l2_error,
        design.report.bounds_active,
        design.report.patches,
        design.report.deformation_max
    );
    Ok(())
}
