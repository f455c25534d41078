//! Output folders written all-or-nothing: every file of a run goes into a fresh staging
//! folder, published whole by one rename that replaces an earlier result (see
//! [`write_files`]).

use std::path::Path;

use crate::design::bounded::SceneDesign;
use crate::design::scene::Hardware;
use crate::design::sequence::SequenceDesign;
use crate::design::Design;
use crate::error::{io_err, Error, Result};
use crate::io::folder::{
    check_owned, plain_name, remove_leftovers, staging_prefix, Manifest, Owned, MANIFEST,
};
use crate::io::report_json;
use crate::model::basis::Membrane;
use crate::model::field::GridField;
use crate::model::forward::Forward;
use crate::model::timeline::TimeSeries;
use crate::plot::chart::{Panel, Series};
use crate::plot::pictures::{
    animation_gif, cross_sections_png, electrodes_png, field_png, field_png_scaled, map_png_in,
    side_by_side, Axes, ValueAxis,
};
use crate::plot::render::ColourScale;
use crate::studies::stability::StabilityStudy;
use crate::studies::sweep::Sweep;
use crate::target::arrays::{grid_npy, npy_rows};
use crate::target::Target;
use rayon::prelude::*;

/// Writes `files` (name, bytes) as the whole content of the folder `dir`, all or nothing,
/// with their manifest ([`MANIFEST`]).
///
/// `dir` must be absent, empty or a folder eoshape wrote and nobody changed since
/// (its manifest's files, unchanged); anything else is refused before anything is written, naming the
/// first foreign entry. Everything goes into a fresh staging folder beside `dir` (named
/// after `dir` and this process, mode 0700 until complete; files created with `O_EXCL`, so
/// no planted link is followed), which is then published by one rename. An earlier result
/// at `dir` is swapped out in the same step (`renameat2(RENAME_EXCHANGE)` on Linux) and
/// checked once more: if a file appeared in it while this run wrote, the swap is undone
/// and the run refused; otherwise its files, and only those, are removed. So `dir` is
/// always the old folder or the new one, never a mix, and no file eoshape did not write is
/// ever removed. The new folder takes the old one's mode. A failed run removes its staging
/// folder; one killed outright leaves it, and the next run of the same `dir` removes it
/// once its writer is gone and it holds only what its manifest lists.
pub fn write_files(dir: &Path, files: &[(String, Vec<u8>)]) -> Result<()> {
    for (name, _) in files {
        if !plain_name(name) {
            return Err(Error::Invalid(format!("bad output file name '{name}'")));
        }
    }
    let fail = |what: String| move |e: std::io::Error| io_err(what, e);
    let name = dir
        .file_name()
        .filter(|n| *n != "." && *n != "..")
        .ok_or_else(|| {
            Error::Invalid(format!(
                "--out {} must name a folder (not . or ..)",
                dir.display()
            ))
        })?;
    let name = name.to_string_lossy().into_owned();
    let parent = match dir.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let before = check_owned(dir)?;
    std::fs::create_dir_all(&parent)
        .map_err(fail(format!("cannot create {}", parent.display())))?;
    remove_leftovers(&parent, &name);
    let manifest = Manifest::of(files);
    let staging = tempfile::Builder::new()
        .prefix(&staging_prefix(&name, std::process::id()))
        .tempdir_in(&parent)
        .map_err(fail(format!(
            "cannot create a folder in {}",
            parent.display()
        )))?
        .keep();
    // removes, on every way out, the files named and then the folder (never recursively)
    let mut guard = Staging {
        path: staging,
        names: files.iter().map(|(n, _)| n.clone()).collect(),
    };
    // the manifest first: a killed run's staging folder is recognised by it
    let manifest_bytes = manifest.to_bytes()?;
    // by reference: no file is copied on its way to the disk
    let written = std::iter::once((MANIFEST, &manifest_bytes[..]))
        .chain(files.iter().map(|(n, b)| (n.as_str(), &b[..])));
    for (file, bytes) in written {
        use std::io::Write;
        let path = guard.path.join(file);
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(fail(format!("cannot write {file} for {}", dir.display())))?;
        f.write_all(bytes)
            .map_err(fail(format!("cannot write {file} for {}", dir.display())))?;
    }
    set_folder_mode(&guard.path, before.mode());
    let swapped = publish(&guard.path, dir)?;
    if swapped {
        // the staging path now holds the earlier result: it must still be only ours
        match check_owned(&guard.path) {
            Ok(Owned::Result { manifest, .. }) => {
                guard.names = manifest.files.into_iter().map(|e| e.name).collect();
            }
            Ok(Owned::Absent | Owned::Empty { .. }) => guard.names.clear(),
            Err(e) => {
                // a file appeared in the old folder while this run wrote: put it back
                if let Err(x) =
                    exchange(&guard.path, dir).or_else(|_| swap_by_renames(&guard.path, dir))
                {
                    let kept = guard.path.clone();
                    // the old folder stays where it is, untouched
                    std::mem::forget(guard);
                    return Err(io_err(
                        format!(
                            "--out {} changed during the run and could not be put back: the earlier folder, with what appeared in it, is at {}",
                            dir.display(),
                            kept.display()
                        ),
                        x,
                    ));
                }
                return Err(Error::NotOwned(format!(
                    "--out {} changed while this run was writing ({e}); it was left as it was",
                    dir.display()
                )));
            }
        }
    }
    Ok(())
}

/// A staging folder: on drop, its files named and the manifest are removed, then the
/// folder if that left it empty. A file anyone else put there stays, and so does the folder.
struct Staging {
    path: std::path::PathBuf,
    names: Vec<String>,
}

impl Drop for Staging {
    fn drop(&mut self) {
        for n in self.names.iter().map(String::as_str).chain([MANIFEST]) {
            let _ = std::fs::remove_file(self.path.join(n));
        }
        let _ = std::fs::remove_dir(&self.path);
    }
}

/// The staging folder gets the mode of the folder it replaces, or the one a new folder
/// would have (0777 less the umask).
fn set_folder_mode(path: &Path, mode: Option<u32>) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = mode.unwrap_or_else(|| {
            let umask = std::fs::read_to_string("/proc/self/status")
                .ok()
                .and_then(|s| {
                    s.lines()
                        .find_map(|l| l.strip_prefix("Umask:"))
                        .and_then(|v| u32::from_str_radix(v.trim(), 8).ok())
                })
                .unwrap_or(0o022);
            0o777 & !umask
        });
        let _ = std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode));
    }
    #[cfg(not(unix))]
    let _ = (path, mode);
}

/// Moves the complete `staging` folder to `dir`, swapping out what is there; whether it
/// swapped (the staging path then holds what was at `dir`).
fn publish(staging: &Path, dir: &Path) -> Result<bool> {
    let fail = |e: std::io::Error| io_err(format!("cannot publish {}", dir.display()), e);
    loop {
        match std::fs::rename(staging, dir) {
            Ok(()) => return Ok(false),
            // an earlier result (or a concurrent writer's) is there: swap it out
            Err(e) if dir.is_dir() => match exchange(staging, dir) {
                Ok(()) => return Ok(true),
                // it vanished between the two calls: try the plain rename again
                Err(x) if x.kind() == std::io::ErrorKind::NotFound => {}
                // no renameat2 (ENOSYS, which std reports as Unsupported) or a file
                // system without the exchange
                Err(x) if x.kind() == std::io::ErrorKind::Unsupported => {
                    return swap_by_renames(staging, dir).map(|()| true).map_err(fail)
                }
                Err(_) => return Err(fail(e)),
            },
            Err(e) => return Err(fail(e)),
        }
    }
}

/// Atomically exchanges two paths (Linux `renameat2(RENAME_EXCHANGE)`).
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
    use std::ffi::CString;
    use std::os::unix::ffi::OsStrExt;
    let c = |p: &Path| {
        CString::new(p.as_os_str().as_bytes())
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidInput, "NUL in path"))
    };
    let (ca, cb) = (c(a)?, c(b)?);
    // SAFETY: both are valid NUL-terminated paths that outlive the call
    let r = unsafe {
        libc::syscall(
            libc::SYS_renameat2,
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if r == 0 {
        Ok(())
    } else {
        let e = std::io::Error::last_os_error();
        if e.raw_os_error() == Some(libc::EINVAL) {
            // a file system without the exchange
            return Err(std::io::Error::new(std::io::ErrorKind::Unsupported, e));
        }
        Err(e)
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_: &Path, _: &Path) -> std::io::Result<()> {
    Err(std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        "no atomic exchange here",
    ))
}

/// Where there is no exchange: move the old folder aside, the new one in, then the old one
/// to the staging path (removed by the caller). Between the first two renames `dir` is
/// briefly absent, never mixed.
fn swap_by_renames(staging: &Path, dir: &Path) -> std::io::Result<()> {
    let mut aside = staging.as_os_str().to_owned();
    aside.push("-aside");
    let aside = std::path::PathBuf::from(aside);
    std::fs::rename(dir, &aside)?;
    std::fs::rename(staging, dir)?;
    std::fs::rename(&aside, staging)
}

/// A render grid as NPY, shape (rows, columns), row 0 at $y = 0$ (the grid itself is held
/// top row first).
fn field_npy(f: &GridField) -> Result<Vec<u8>> {
    npy_rows(f.ny, f.nx, f.values.chunks(f.nx.max(1)).rev())
}

fn json(value: &impl serde::Serialize) -> Result<Vec<u8>> {
    let mut v = report_json(value)?.into_bytes();
    v.push(b'\n');
    Ok(v)
}

/// Bytes the picture being drawn takes (a 760 x 640 RGB buffer, the chart's own buffers and
/// the encoder's), with room; pictures are drawn one at a time.
const PICTURE_WORK_BYTES: f64 = 8.0 * 1024.0 * 1024.0;

/// Bytes a finished picture holds until the folder is written (an encoded PNG of at most
/// two 760 x 640 panels, uncompressed at worst).
const PICTURE_BYTES: f64 = 3.0 * 1024.0 * 1024.0;

/// Bytes of these grids' values.
fn grids_bytes(grids: &[GridField]) -> f64 {
    grids.iter().map(|g| 8.0 * (g.nx * g.ny) as f64).sum()
}

/// Bytes the pictures of `frames` frames of `panels` panels each take: the frames drawn side
/// by side on the worker threads, each finished one held (encoded, at worst as large as its
/// pixels), and the GIF animation's frames (RGBA, at most 400 x 400 a panel) and its bytes.
fn frame_pictures_bytes(frames: usize, panels: usize) -> f64 {
    let (k, p) = (frames as f64, panels as f64);
    let panel_png = 760.0 * 640.0 * 3.0;
    let gif_frame = (400.0 * p + 8.0) * 400.0 * 4.0;
    rayon::current_num_threads() as f64 * PICTURE_WORK_BYTES + k * (p * panel_png + 2.0 * gif_frame)
}

/// Bytes writing a design's folder holds at once: the design alive (its modal coefficients,
/// its render grid, its per-patch values) and every file built before any is written
/// (`deformation.npy`, the per-patch `.npy` and `.csv` files, `electrodes.csv`,
/// `per_patch_files` of them, and `pictures` pictures).
fn design_files_bytes(
    coeffs: &faer::Mat<f64>,
    rendered: &GridField,
    patches: usize,
    per_patch_files: usize,
    pictures: usize,
) -> f64 {
    let n = patches as f64;
    let grid = (rendered.nx * rendered.ny) as f64;
    let alive = 8.0 * (coeffs.nrows() * coeffs.ncols()) as f64 + 8.0 * grid + 8.0 * n;
    let per_patch = (8.0 + 25.0) * n * per_patch_files as f64;
    let files = 8.0 * grid
        + per_patch
        + crate::design::electrodes::ELECTRODE_LINE_MAX as f64 * n
        + 64.0 * 1024.0;
    alive + files + PICTURE_WORK_BYTES + pictures as f64 * PICTURE_BYTES
}

/// `amplitudes.csv`, `report.json`, `deformation.png` (colour bar, axes, title),
/// `cross-sections.png` (target and achieved through the target's peak) and
/// `amplitudes.png` of a design of `target`.
pub fn write_design(dir: &Path, design: &Design, target: &Target) -> Result<()> {
    crate::resources::ensure_bytes(
        "writing the design's files",
        design_files_bytes(
            &design.deformation.coeffs,
            &design.rendered,
            design.grid.len(),
            1,
            3,
        ) + crate::design::target_bytes(target),
    )?;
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
    let axes = Axes::membrane(extent);
    let files = vec![
        (
            "amplitudes.csv".to_string(),
            design.amplitudes_csv().into_bytes(),
        ),
        (
            "amplitudes.npy".to_string(),
            grid_npy(nx, ny, &design.amplitudes)?,
        ),
        ("deformation.npy".to_string(), field_npy(&design.rendered)?),
        ("report.json".to_string(), json(&design.report)?),
        (
            "electrodes.csv".to_string(),
            design.electrodes_csv().into_bytes(),
        ),
        (
            "deformation.png".to_string(),
            field_png(&design.rendered, &axes, &title, "d")?,
        ),
        (
            "cross-sections.png".to_string(),
            cross_sections_png(
                &design.rendered,
                &|x, y| target.value_at(&m, x, y),
                &axes,
                &ValueAxis::plain(),
            )?,
        ),
        (
            "amplitudes.png".to_string(),
            electrodes_png(
                &amps,
                &design.grid,
                extent,
                design.patch_status(),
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
    let axes = Axes::membrane((m.length, m.width));
    let files = vec![
        ("report.json".to_string(), json(&run.report)?),
        (
            "deformation.npy".to_string(),
            field_npy(&run.deformation_grid)?,
        ),
        ("pressure.npy".to_string(), field_npy(&run.pressure_grid)?),
        (
            "deformation.png".to_string(),
            field_png(&run.deformation_grid, &axes, "deformation", "d")?,
        ),
        (
            "pressure.png".to_string(),
            field_png(&run.pressure_grid, &axes, "pressure", "p")?,
        ),
    ];
    write_files(dir, &files)
}

/// The files of a scene design of `target`: `field.csv`/`zeta.csv` and `.npy`,
/// `electrodes.csv`, `potentials.csv` (field hardware), `deformation.npy`, `report.json`, and
/// the pictures in SI units at the sheet's aspect: `deformation.png` (mm and m),
/// `electrodes.png` (every electrode's value by row and column, with the ones a limit holds
/// marked), `cross-sections.png` (target and achieved through the target's peak, in µm over
/// mm) and, for field hardware, `potentials.png` (the node voltages along the chain of the
/// largest |V|).
pub fn write_scene_design(dir: &Path, design: &SceneDesign, target: &Target) -> Result<()> {
    // potentials.csv: D_x + 1 nodes a row, two counts and two numbers a line
    let nodes = ((design.grid.nx + 1) * design.grid.ny) as f64;
    crate::resources::ensure_bytes(
        "writing the scene design's files",
        design_files_bytes(
            &design.deformation.coeffs,
            &design.rendered,
            design.grid.len(),
            2,
            4,
        ) + 80.0 * nodes
            + crate::design::target_bytes(target),
    )?;
    let m = design.deformation.membrane;
    let r = &design.report;
    let title = format!("bounded design, rel. L2 error {:.3e}", r.rel_l2_error);
    let axes = Axes::metres(design.extent);
    let (nx, ny) = (design.grid.nx, design.grid.ny);
    let shown = design.gate_voltages.as_deref().unwrap_or(&design.per_patch);
    let top_first: Vec<f64> = (0..ny)
        .rev()
        .flat_map(|q| shown[q * nx..(q + 1) * nx].iter().copied())
        .collect();
    let (what, unit) = match (&design.gate_voltages, design.hardware) {
        (Some(_), _) => ("gate voltage", "V"),
        (None, Hardware::Field { .. }) => ("field", "V/m"),
        (None, Hardware::Zeta { .. }) => ("zeta potential", "V"),
    };
    // axes' coordinates to the membrane's, for the target
    let (sx, sy) = (
        m.length / axes.extent.0.max(f64::MIN_POSITIVE),
        m.width / axes.extent.1.max(f64::MIN_POSITIVE),
    );
    let height = r.target_height;
    let peak = r
        .deformation_max
        .abs()
        .max(r.deformation_min.abs())
        .max(height);
    let mut files = vec![
        (
            design.per_patch_file().to_string(),
            design.per_patch_csv().into_bytes(),
        ),
        (
            "electrodes.csv".to_string(),
            design.electrodes_csv().into_bytes(),
        ),
        (
            design.per_patch_file().replace(".csv", ".npy"),
            grid_npy(design.grid.nx, design.grid.ny, &design.per_patch)?,
        ),
        ("deformation.npy".to_string(), field_npy(&design.rendered)?),
        ("report.json".to_string(), json(&design.report)?),
    ];
    // the four pictures on both cores
    let ((deformation, electrodes), (sections, potentials)) = rayon::join(
        || {
            rayon::join(
                || field_png_scaled(&design.rendered, &axes, &title, &ValueAxis::metres(peak)),
                || {
                    electrodes_png(
                        &top_first,
                        &design.grid,
                        design.extent,
                        &r.solver.patch_status,
                        &format!("{what} per electrode, {nx} x {ny}"),
                        unit,
                    )
                },
            )
        },
        || {
            rayon::join(
                || {
                    cross_sections_png(
                        &design.rendered,
                        &|x, y| height * target.value_at(&m, x * sx, y * sy),
                        &axes,
                        &ValueAxis::metres(peak),
                    )
                },
                || design.potentials.as_ref().map(potentials_png).transpose(),
            )
        },
    );
    files.push(("deformation.png".to_string(), deformation?));
    files.push(("electrodes.png".to_string(), electrodes?));
    files.push(("cross-sections.png".to_string(), sections?));
    if let (Some(p), Some(png)) = (&design.potentials, potentials?) {
        files.push(("potentials.csv".to_string(), p.csv().into_bytes()));
        files.push(("potentials.png".to_string(), png));
    }
    write_files(dir, &files)
}

/// The node voltages along the x-row chain whose largest |V| is the design's peak.
fn potentials_png(p: &crate::design::electrodes::Potentials) -> Result<Vec<u8>> {
    let nodes = p.grid.nx + 1;
    let (worst, _) = p
        .volts
        .chunks(nodes)
        .enumerate()
        .map(|(q, c)| (q, c.iter().fold(0.0_f64, |a, v| a.max(v.abs()))))
        .fold(
            (0, -1.0),
            |best, cur| if cur.1 > best.1 { cur } else { best },
        );
    let (f, unit) = crate::plot::pictures::length_unit(p.pitch * p.grid.nx as f64);
    let chain = p.volts.chunks(nodes).nth(worst).unwrap_or(&[]);
    let points: Vec<(f64, f64)> = chain
        .iter()
        .enumerate()
        .map(|(k, v)| (k as f64 * p.pitch * f, *v))
        .collect();
    let panel = Panel {
        title: format!(
            "node potentials along the chain of the largest |V|: electrode row {} (chain {} of potentials.csv)",
            p.grid.ny - 1 - worst,
            worst + 1
        ),
        x_label: format!("x [{unit}]"),
        y_label: "V [V]".into(),
        series: vec![Series {
            name: format!("peak |V| = {:.1} V", p.peak),
            failed: vec![false; points.len()],
            points,
            line: true,
        }],
        log_x: false,
        log_y: false,
    };
    crate::plot::chart::png(&[panel], 1, 1000, 420)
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

/// `sweep-part.json`: one shard of a sweep, for `eoshape merge`.
pub fn write_sweep_part(dir: &Path, part: &crate::studies::sweep::SweepPart) -> Result<()> {
    write_files(dir, &[("sweep-part.json".to_string(), json(part)?)])
}

/// The common colour scale of several grid fields.
fn common_scale(fields: &[&GridField]) -> ColourScale {
    let (lo, hi) = fields
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), f| {
            (a.min(f.min()), b.max(f.max()))
        });
    ColourScale { lo, hi }
}

/// Up to `count` indices spread evenly over `0..n` (first and last included).
fn spread(n: usize, count: usize) -> Vec<usize> {
    if n <= count {
        return (0..n).collect();
    }
    let mut v: Vec<usize> = (0..count)
        .map(|i| i * (n - 1) / (count - 1).max(1))
        .collect();
    v.dedup();
    v
}

/// Deformation along x at the row `iy`, for the frames `which`.
fn sections_chart(
    frames: &[&GridField],
    times: &[f64],
    which: &[usize],
    iy: usize,
    extent: (f64, f64),
    title: &str,
) -> Result<Vec<u8>> {
    let series = which
        .iter()
        .map(|&f| {
            let g = frames[f];
            let xs = crate::model::field::nodes(g.nx, extent.0);
            Series {
                name: format!("t = {}", short(times[f])),
                points: xs
                    .iter()
                    .enumerate()
                    .map(|(ix, x)| (*x, g.at(ix, iy)))
                    .collect(),
                failed: vec![],
                line: true,
            }
        })
        .collect();
    let panel = Panel {
        title: title.to_string(),
        x_label: "x".into(),
        y_label: "d".into(),
        series,
        log_x: false,
        log_y: false,
    };
    crate::plot::chart::png(&[panel], 1, 1000, 560)
}

/// A number in at most 4 significant digits.
fn short(v: f64) -> String {
    let s = format!("{v:.4}");
    if v != 0.0 && (v.abs() < 1e-3 || v.abs() >= 1e5) {
        format!("{v:.3e}")
    } else {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// The row through the largest value of any frame.
fn peak_row(frames: &[&GridField]) -> usize {
    let mut best = (f64::NEG_INFINITY, 0);
    for g in frames {
        for iy in 0..g.ny {
            for ix in 0..g.nx {
                let v = g.at(ix, iy).abs();
                if v > best.0 {
                    best = (v, iy);
                }
            }
        }
    }
    best.1
}

/// A forward run in time: `report.json`, `timeseries.csv` and `timeseries.png` (extremes
/// against time), `frame-NNNN.png` (the deformation at each time on one colour scale),
/// `animation.gif` and `cross-sections.png` (along x through the peak, against time).
pub fn write_series(dir: &Path, run: &TimeSeries) -> Result<()> {
    write_series_with(dir, run, &|| {})
}

/// As [`write_series`], calling `tick` once per frame drawn (from any thread: a progress
/// bar's step).
pub fn write_series_with(dir: &Path, run: &TimeSeries, tick: &(dyn Fn() + Sync)) -> Result<()> {
    let grid_bytes = grids_bytes(&run.frames);
    crate::resources::ensure_bytes(
        "drawing the series' frames",
        grid_bytes + frame_pictures_bytes(run.frames.len(), 1),
    )?;
    let m = run.membrane;
    let extent = (m.length, m.width);
    let rows = &run.report.rows;
    let mut csv = String::from("time,d_max,d_min,p_max,p_min\n");
    let mut buf = ryu::Buffer::new();
    for r in rows {
        for (i, v) in [r.time, r.d_max, r.d_min, r.p_max, r.p_min]
            .iter()
            .enumerate()
        {
            if i > 0 {
                csv.push(',');
            }
            csv.push_str(buf.format(*v));
        }
        csv.push('\n');
    }
    let line = |name: &str, pick: &dyn Fn(&crate::model::timeline::SeriesRow) -> f64| Series {
        name: name.to_string(),
        points: rows.iter().map(|r| (r.time, pick(r))).collect(),
        failed: vec![],
        line: true,
    };
    let panels = [
        Panel {
            title: "deformation extremes".into(),
            x_label: "t".into(),
            y_label: "d".into(),
            series: vec![line("d_max", &|r| r.d_max), line("d_min", &|r| r.d_min)],
            log_x: false,
            log_y: false,
        },
        Panel {
            title: "pressure extremes".into(),
            x_label: "t".into(),
            y_label: "p".into(),
            series: vec![line("p_max", &|r| r.p_max), line("p_min", &|r| r.p_min)],
            log_x: false,
            log_y: false,
        },
    ];
    let frames: Vec<&GridField> = run.frames.iter().collect();
    let scale = common_scale(&frames);
    let times: Vec<f64> = rows.iter().map(|r| r.time).collect();
    let digits = rows.len().to_string().len().max(4);
    let mut files = vec![
        ("report.json".to_string(), json(&run.report)?),
        ("timeseries.csv".to_string(), csv.into_bytes()),
        (
            "timeseries.png".to_string(),
            crate::plot::chart::png(&panels, 2, 1200, 480)?,
        ),
    ];
    let pictures: Vec<(String, Vec<u8>)> = frames
        .par_iter()
        .enumerate()
        .map(|(f, g)| {
            map_png_in(
                &g.values,
                g.nx,
                g.ny,
                &Axes::membrane(extent),
                &format!("deformation at t = {}", short(times[f])),
                "d",
                scale,
            )
            .map(|png| {
                tick();
                (format!("frame-{f:0digits$}.png"), png)
            })
        })
        .collect::<Result<_>>()?;
    files.extend(pictures);
    let gif_frames: Vec<Vec<&GridField>> = frames.iter().map(|g| vec![*g]).collect();
    files.push((
        "animation.gif".to_string(),
        animation_gif(&gif_frames, scale, 120)?,
    ));
    let iy = peak_row(&frames);
    let ys = crate::model::field::nodes(frames.first().map_or(2, |g| g.ny), m.width);
    files.push((
        "cross-sections.png".to_string(),
        sections_chart(
            &frames,
            &times,
            &spread(frames.len(), 8),
            iy,
            extent,
            &format!(
                "deformation along x at y = {} (through the peak)",
                short(ys[iy])
            ),
        )?,
    ));
    write_files(dir, &files)
}

/// A sequence design: `drive.csv`, `report.json`, `frame-NN.png` (target and achieved side
/// by side on one colour scale), `errors.png` (error against time, with the static floor)
/// and `animation.gif` (target | achieved).
pub fn write_sequence(dir: &Path, design: &SequenceDesign, targets: &[Target]) -> Result<()> {
    let m = design
        .frames
        .first()
        .map_or_else(Membrane::default, |f| f.membrane);
    let mut files = vec![
        ("drive.csv".to_string(), design.drive.to_csv().into_bytes()),
        ("report.json".to_string(), json(&design.report)?),
    ];
    files.extend(sequence_pictures(
        design,
        targets,
        &SequenceUnits {
            axes: Axes::membrane((m.length, m.width)),
            time_factor: 1.0,
            time_unit: "",
            value_factor: 1.0,
            value_label: "d".into(),
        },
    )?);
    write_files(dir, &files)
}

/// How a sequence's pictures are labelled: membrane units, or a device's metres and seconds.
struct SequenceUnits {
    /// The sheet's axes as drawn.
    axes: Axes,
    /// Times drawn are the design's times times this.
    time_factor: f64,
    /// `""` or `" s"`.
    time_unit: &'static str,
    /// Deformations drawn are the design's times this.
    value_factor: f64,
    /// The colour bar's label.
    value_label: String,
}

/// `frame-NN.png`, `errors.png` and `animation.gif` of a sequence design.
fn sequence_pictures(
    design: &SequenceDesign,
    targets: &[Target],
    units: &SequenceUnits,
) -> Result<Vec<(String, Vec<u8>)>> {
    let m = design
        .frames
        .first()
        .map_or_else(Membrane::default, |f| f.membrane);
    let axes = &units.axes;
    let r = &design.report;
    if targets.len() != r.frames {
        return Err(Error::Invalid(format!(
            "{} targets for a design of {} frames",
            targets.len(),
            r.frames
        )));
    }
    // the design alive (frames and render grids), the targets' and the drawn grids, and
    // the pictures
    let grid_bytes = grids_bytes(&design.rendered);
    let coeff_bytes: f64 = design
        .frames
        .iter()
        .map(|f| 8.0 * (f.coeffs.nrows() * f.coeffs.ncols()) as f64)
        .sum();
    crate::resources::ensure_bytes(
        "drawing the sequence's frames",
        coeff_bytes + 3.0 * grid_bytes + frame_pictures_bytes(r.frames, 2),
    )?;
    let vf = units.value_factor;
    // the targets on the render grid, for the pictures
    let target_grids: Vec<GridField> = targets
        .par_iter()
        .zip(&design.rendered)
        .map(|(t, a)| {
            let (nx, ny) = (a.nx, a.ny);
            let xs = crate::model::field::nodes(nx, m.length);
            let ys = crate::model::field::nodes(ny, m.width);
            GridField {
                nx,
                ny,
                values: (0..ny)
                    .rev()
                    .flat_map(|iy| xs.iter().map(move |x| (*x, iy)))
                    .map(|(x, iy)| vf * t.value_at(&m, x, ys[iy]))
                    .collect(),
            }
        })
        .collect();
    let achieved: Vec<GridField> = design
        .rendered
        .iter()
        .map(|a| GridField {
            nx: a.nx,
            ny: a.ny,
            values: a.values.iter().map(|v| vf * v).collect(),
        })
        .collect();
    let all: Vec<&GridField> = target_grids.iter().chain(&achieved).collect();
    let scale = common_scale(&all);
    let digits = r.frames.to_string().len().max(2);
    let tu = units.time_unit;
    let mut files: Vec<(String, Vec<u8>)> = (0..r.frames)
        .into_par_iter()
        .map(|f| {
            let fr = &r.frame_errors[f];
            let (t, a) = (&target_grids[f], &achieved[f]);
            let left = map_png_in(
                &t.values,
                t.nx,
                t.ny,
                axes,
                &format!("target, t = {}{tu}", short(fr.time * units.time_factor)),
                &units.value_label,
                scale,
            )?;
            let right = map_png_in(
                &a.values,
                a.nx,
                a.ny,
                axes,
                &format!(
                    "achieved, rel. L2 error {}",
                    fr.rel_l2_error.map_or("-".into(), short)
                ),
                &units.value_label,
                scale,
            )?;
            Ok((
                format!("frame-{f:0digits$}.png"),
                side_by_side(&[left, right])?,
            ))
        })
        .collect::<Result<_>>()?;
    let pts =
        |pick: &dyn Fn(&crate::design::sequence::FrameReport) -> Option<f64>| -> Vec<(f64, f64)> {
            r.frame_errors
                .iter()
                .filter_map(|fr| pick(fr).map(|e| (fr.time * units.time_factor, e)))
                .collect()
        };
    let panel = Panel {
        title: format!(
            "error per frame (overall {}, static floor {})",
            short(r.rel_l2_error),
            short(r.static_rel_l2_error)
        ),
        x_label: if tu.is_empty() {
            "t".into()
        } else {
            format!("t [{}]", tu.trim())
        },
        y_label: "rel. L2 error".into(),
        // the static floor as markers under the design's line: where they agree, both show
        series: vec![
            Series {
                name: "static (sheet following instantly)".into(),
                points: pts(&|fr| fr.static_rel_l2_error),
                failed: vec![],
                line: false,
            },
            Series {
                name: "sequence design".into(),
                points: pts(&|fr| fr.rel_l2_error),
                failed: vec![],
                line: true,
            },
        ],
        log_x: false,
        log_y: false,
    };
    files.push((
        "errors.png".to_string(),
        crate::plot::chart::png(&[panel], 1, 1000, 520)?,
    ));
    let gif_frames: Vec<Vec<&GridField>> = target_grids
        .iter()
        .zip(&achieved)
        .map(|(t, a)| vec![t, a])
        .collect();
    files.push((
        "animation.gif".to_string(),
        animation_gif(&gif_frames, scale, 150)?,
    ));
    Ok(files)
}

/// A device's design in time: `drive.csv` (a header with the unit, times in seconds, the
/// amplitudes.csv layout per line), `electrodes.csv` (long format with the frame and its
/// time), for field hardware `potentials.csv` (every interval's node potentials),
/// `report.json` and the pictures of [`write_sequence`] in metres and seconds.
pub fn write_scene_sequence(
    dir: &Path,
    design: &crate::design::scene_sequence::SceneSequenceDesign,
    targets: &[Target],
) -> Result<()> {
    let r = &design.report;
    let mut files = vec![
        ("drive.csv".to_string(), design.drive_csv().into_bytes()),
        (
            "electrodes.csv".to_string(),
            design.electrodes_csv().into_bytes(),
        ),
        ("report.json".to_string(), json(r)?),
    ];
    if let Some(p) = design.potentials_csv() {
        files.push(("potentials.csv".to_string(), p.into_bytes()));
    }
    files.extend(sequence_pictures(
        &design.sequence,
        targets,
        &SequenceUnits {
            axes: Axes::metres(design.extent),
            time_factor: r.scaling.t_star,
            time_unit: " s",
            value_factor: r.target_height * ValueAxis::metres(r.target_height).factor,
            value_label: ValueAxis::metres(r.target_height).label,
        },
    )?);
    write_files(dir, &files)
}

/// An axisymmetric run: `report.json`, `profiles.csv` (r, d, h, T_r, p and the leading
/// order d0 when there is one), `profiles.png`, and for a transient `history.csv` and
/// `history.png` ($d_{\max}$ against time).
pub fn write_axisym(dir: &Path, sol: &crate::axisym::AxisymSolution) -> Result<()> {
    let p = &sol.profiles;
    let mut csv = String::from(if p.d0.is_some() {
        "r,d,h,tension,p,d0\n"
    } else {
        "r,d,h,tension,p\n"
    });
    let mut buf = ryu::Buffer::new();
    for i in 0..p.r.len() {
        let mut vals = vec![p.r[i], p.d[i], p.h[i], p.tension[i], p.p[i]];
        if let Some(d0) = &p.d0 {
            vals.push(d0[i]);
        }
        for (k, v) in vals.iter().enumerate() {
            if k > 0 {
                csv.push(',');
            }
            csv.push_str(buf.format(*v));
        }
        csv.push('\n');
    }
    let series = |name: &str, ys: &[f64]| Series {
        name: name.to_string(),
        points: p.r.iter().copied().zip(ys.iter().copied()).collect(),
        failed: vec![],
        line: true,
    };
    let r = &sol.report;
    let when = r
        .time
        .map_or("steady".to_string(), |t| format!("t = {}", short(t)));
    let mut d_series = vec![series("d (numerical)", &p.d)];
    if let Some(d0) = &p.d0 {
        d_series.push(series("d0 (eq. 6.12)", d0));
    }
    let panel = |title: String, y: &str, series: Vec<Series>| Panel {
        title,
        x_label: "r".into(),
        y_label: y.into(),
        series,
        log_x: false,
        log_y: false,
    };
    let panels = [
        panel(
            format!(
                "deflection, alpha = {}, beta = {}, {when}",
                short(r.alpha),
                short(r.beta)
            ),
            "d",
            d_series,
        ),
        panel(
            "film thickness h = 1 + beta d".into(),
            "h",
            vec![series("h", &p.h)],
        ),
        panel(
            "radial tension".into(),
            "T_r",
            vec![series("T_r", &p.tension)],
        ),
        panel("pressure".into(), "p", vec![series("p", &p.p)]),
    ];
    let mut files = vec![
        ("report.json".to_string(), json(r)?),
        ("profiles.csv".to_string(), csv.into_bytes()),
        (
            "profiles.png".to_string(),
            crate::plot::chart::png(&panels, 2, 1200, 900)?,
        ),
    ];
    if !sol.history.is_empty() {
        let mut h = String::from("time,d_max\n");
        for (t, d) in &sol.history {
            h.push_str(buf.format(*t));
            h.push(',');
            h.push_str(buf.format(*d));
            h.push('\n');
        }
        files.push(("history.csv".to_string(), h.into_bytes()));
        let chart = Panel {
            title: "deflection at the centre against time".into(),
            x_label: "t".into(),
            y_label: "d_max".into(),
            series: vec![Series {
                name: "d(0, t)".into(),
                points: sol.history.clone(),
                failed: vec![],
                line: true,
            }],
            log_x: false,
            log_y: false,
        };
        files.push((
            "history.png".to_string(),
            crate::plot::chart::png(&[chart], 1, 1000, 520)?,
        ));
    }
    write_files(dir, &files)
}
