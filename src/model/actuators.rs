//! What drives the sheet: patches of their own shapes with their own drives
//! ([`PatchSet`], `PATCHES.json`), or a uniform patch grid driven piecewise constant with
//! common breakpoints ([`DriveGrid`], `drive.csv`).

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

use crate::error::{invalid, io_err, Result};
use crate::model::basis::Membrane;
use crate::model::drive::{drive_from_spec, validate_times, Drive, OneOrMany, SineSpec, StepsSpec};
use crate::model::patches::{Patch, PatchGrid};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PatchSpec {
    cx: f64,
    cy: f64,
    half_width: Option<f64>,
    half_width_x: Option<f64>,
    half_width_y: Option<f64>,
    /// A step of this value switched on at $t = 0$.
    amplitude: Option<f64>,
    /// Piecewise constant: `values[k]` from `times[k]` on.
    drive: Option<StepsSpec>,
    /// One sinusoid or a list.
    sine: Option<OneOrMany<SineSpec>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PatchFile {
    patches: Vec<PatchSpec>,
}

/// Patches with their drives, as read from `PATCHES.json`.
#[derive(Clone, Debug, PartialEq)]
pub struct PatchSet {
    /// The patches.
    pub patches: Vec<Patch>,
    /// One drive per patch ([`PatchSet::validate`] checks the counts match).
    pub drives: Vec<Drive>,
}

impl PatchSet {
    /// Patches each driven by a step of its amplitude at $t = 0$.
    pub fn steps(patches: Vec<Patch>, amplitudes: &[f64]) -> Result<PatchSet> {
        if patches.len() != amplitudes.len() {
            return Err(invalid(format!(
                "{} patches but {} amplitudes",
                patches.len(),
                amplitudes.len()
            )));
        }
        let drives = amplitudes
            .iter()
            .map(|a| Drive::step(*a))
            .collect::<Result<_>>()?;
        Ok(PatchSet { patches, drives })
    }

    /// The amplitudes when every drive is a step at $t = 0$.
    pub fn step_amplitudes(&self) -> Option<Vec<f64>> {
        self.drives.iter().map(Drive::as_step).collect()
    }

    /// Parses `{"patches": [{"cx", "cy", "half_width" (or "half_width_x"/"half_width_y"),
    /// and "amplitude", "drive": {"times", "values"} or "sine": {"amplitude", "omega",
    /// "phase"} (a list of sines too; the parts given are summed)}]}`.
    pub fn from_json(text: &str, origin: &Path) -> Result<PatchSet> {
        let parse_err = |reason: String| crate::error::parse_error(origin, reason);
        let file: PatchFile =
            serde_json::from_str(text).map_err(|e| crate::error::parse_error(origin, e))?;
        let mut set = PatchSet {
            patches: Vec::new(),
            drives: Vec::new(),
        };
        for (i, p) in file.patches.into_iter().enumerate() {
            let (hx, hy) = match (p.half_width, p.half_width_x, p.half_width_y) {
                (Some(h), None, None) => (h, h),
                (None, Some(hx), Some(hy)) => (hx, hy),
                _ => {
                    return Err(parse_err(format!(
                        "patch {i}: give either half_width or both half_width_x and half_width_y"
                    )))
                }
            };
            set.patches.push(Patch {
                cx: p.cx,
                cy: p.cy,
                half_width_x: hx,
                half_width_y: hy,
            });
            let drive = drive_from_spec(p.amplitude, p.drive, p.sine)
                .map_err(|e| parse_err(format!("patch {i}: {e}")))?;
            set.drives.push(drive);
        }
        Ok(set)
    }

    /// Reads and parses a patch file.
    pub fn from_path(path: &Path) -> Result<PatchSet> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| io_err(format!("cannot read {}", path.display()), e))?;
        PatchSet::from_json(&text, path)
    }

    /// Checks every patch lies in the membrane and every amplitude is finite.
    pub fn validate(&self, membrane: &Membrane) -> Result<()> {
        if self.patches.is_empty() {
            return Err(invalid("the patch list is empty"));
        }
        if self.patches.len() != self.drives.len() {
            return Err(invalid(format!(
                "{} patches but {} drives; give one drive per patch",
                self.patches.len(),
                self.drives.len()
            )));
        }
        for (p, d) in self.patches.iter().zip(&self.drives) {
            p.validate(membrane)?;
            if d.is_empty() {
                return Err(invalid(format!(
                    "patch at ({}, {}) has an empty drive",
                    p.cx, p.cy
                )));
            }
        }
        Ok(())
    }
}

/// A patch grid driven piecewise constant with common breakpoints: `values[k]` (one value
/// per patch, index $qD_x + p$, $q = 0$ the bottom row) from `times[k]` on, the last held.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DriveGrid {
    pub(super) grid: PatchGrid,
    pub(super) times: Vec<f64>,
    pub(super) values: Vec<Vec<f64>>,
}

impl DriveGrid {
    /// Seconds the drive's modal coefficients take on this machine with $M$ modes a
    /// direction: every breakpoint's values transformed, then every mode stepped through
    /// every breakpoint (an exponential and a multiply-add, about 5 ns, measured at 20 000
    /// breakpoints on an 8 x 8 grid, M = 64: 0.4 s of a 0.72 s run).
    pub(crate) fn seconds(&self, modes: usize) -> f64 {
        let breaks = self.times.len() as f64;
        let m = modes as f64;
        crate::resources::cost::transforms(self.grid.len() as f64, breaks) + 5e-9 * breaks * m * m
    }

    /// A validated grid drive.
    pub fn new(grid: PatchGrid, times: Vec<f64>, values: Vec<Vec<f64>>) -> Result<DriveGrid> {
        grid.validate()?;
        validate_times(&times, "drive")?;
        if values.len() != times.len() {
            return Err(invalid(format!(
                "drive: {} times but {} sets of values",
                times.len(),
                values.len()
            )));
        }
        for (k, v) in values.iter().enumerate() {
            if v.len() != grid.len() {
                return Err(invalid(format!(
                    "drive: row {k} has {} values for {} patches ({} x {})",
                    v.len(),
                    grid.len(),
                    grid.nx,
                    grid.ny
                )));
            }
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                return Err(invalid(format!(
                    "drive: row {k}, value {i} is {}; values must be finite",
                    v[i]
                )));
            }
        }
        Ok(DriveGrid {
            grid,
            times,
            values,
        })
    }

    /// The patch grid.
    pub fn grid(&self) -> PatchGrid {
        self.grid
    }

    /// The same drives on electrodes of fill `fill` (validated).
    pub fn with_fill(mut self, fill: crate::model::patches::Fill) -> Result<DriveGrid> {
        fill.validate()?;
        self.grid.fill = fill;
        Ok(self)
    }

    /// The times at which the drives change, increasing from 0.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The values from `times[k]` on.
    pub fn values(&self, k: usize) -> &[f64] {
        &self.values[k]
    }

    /// Every value of every breakpoint, in order.
    pub fn values_flat(&self) -> Vec<f64> {
        self.values.iter().flatten().copied().collect()
    }

    /// `drive.csv`: a header, then one row per breakpoint: its time and the patch values in
    /// `amplitudes.csv` order (top row first, smallest x first).
    pub fn to_csv(&self) -> String {
        let (nx, ny) = (self.grid.nx, self.grid.ny);
        let mut out = String::from("time");
        for r in 0..ny {
            for c in 0..nx {
                let _ = write!(out, ",r{r}c{c}");
            }
        }
        out.push('\n');
        let mut buf = ryu::Buffer::new();
        for (t, v) in self.times.iter().zip(&self.values) {
            out.push_str(buf.format(*t));
            for q in (0..ny).rev() {
                for p in 0..nx {
                    out.push(',');
                    out.push_str(buf.format(v[q * nx + p]));
                }
            }
            out.push('\n');
        }
        out
    }

    /// Reads `drive.csv` (the header line is optional). The grid is `grid` when given, else
    /// the square one the column count implies.
    pub fn from_csv(text: &str, origin: &Path, grid: Option<PatchGrid>) -> Result<DriveGrid> {
        let parse_err = |reason: String| crate::error::parse_error(origin, reason);
        let mut rows: Vec<Vec<f64>> = vec![];
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            if i == 0 && line.starts_with(|c: char| c.is_ascii_alphabetic()) {
                if line.contains('[') {
                    // a device's drive.csv: seconds and V/m (or V), not model units
                    return Err(parse_err(format!(
                        "its header gives units ({}): a device's drive in time, not a dimensionless drive; it cannot be replayed yet",
                        line.split(',').take(2).collect::<Vec<_>>().join(", ")
                    )));
                }
                continue; // the header
            }
            let row = line
                .split(',')
                .map(|f| f.trim().parse::<f64>())
                .collect::<std::result::Result<Vec<f64>, _>>()
                .map_err(|e| parse_err(format!("line {}: {e}", i + 1)))?;
            rows.push(row);
        }
        let Some(first) = rows.first() else {
            return Err(parse_err("no drive rows".into()));
        };
        let width = first.len();
        if let Some(r) = rows.iter().position(|r| r.len() != width) {
            return Err(parse_err(format!(
                "row {} has {} fields, the first row {width}",
                r + 1,
                rows[r].len()
            )));
        }
        let patches = width.saturating_sub(1);
        let grid = if let Some(g) = grid {
            g
        } else {
            let d = (patches as f64).sqrt().round() as usize;
            if d * d != patches || d == 0 {
                return Err(parse_err(format!(
                    "{patches} patch columns are not a square grid; give --resolution"
                )));
            }
            PatchGrid::square(d)
        };
        if grid.len() != patches {
            return Err(parse_err(format!(
                "{patches} patch columns for a {} x {} grid ({} patches)",
                grid.nx,
                grid.ny,
                grid.len()
            )));
        }
        let (nx, ny) = (grid.nx, grid.ny);
        let mut times = Vec::with_capacity(rows.len());
        let mut values = Vec::with_capacity(rows.len());
        for r in rows {
            times.push(r[0]);
            let mut v = vec![0.0; grid.len()];
            for (i, x) in r[1..].iter().enumerate() {
                let (row_from_top, p) = (i / nx, i % nx);
                v[(ny - 1 - row_from_top) * nx + p] = *x;
            }
            values.push(v);
        }
        DriveGrid::new(grid, times, values).map_err(|e| parse_err(e.to_string()))
    }

    /// The same drive as a patch set (each patch its own piecewise drive), for checks.
    pub fn patch_set(&self, membrane: &Membrane) -> Result<PatchSet> {
        let (nx, ny) = (self.grid.nx, self.grid.ny);
        let mut patches = vec![];
        let mut drives = vec![];
        for q in 0..ny {
            for p in 0..nx {
                patches.push(self.grid.patch(membrane, p, q));
                let vals = self.values.iter().map(|v| v[q * nx + p]).collect();
                drives.push(crate::model::drive::Steps::new(self.times.clone(), vals)?.into());
            }
        }
        Ok(PatchSet { patches, drives })
    }
}

/// What drives the sheet: patches with their own drives, or a grid drive.
#[derive(Clone, Copy, Debug)]
pub enum Actuators<'a> {
    /// Patches of their own shapes and drives.
    Patches(&'a PatchSet),
    /// A patch grid with one drive per patch.
    Grid(&'a DriveGrid),
}
