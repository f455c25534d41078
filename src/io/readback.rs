//! Reading a design back: its amplitudes and the settings its report records, so that
//! `forward --design DIR` re-simulates exactly what the design evaluated.
//!
//! A design's deformation, error and extremes were evaluated with `evaluation_modes` modes
//! on a `render_points`² grid; the forward run of the same amplitudes (steps at $t = 0$ on
//! the uniform grid, by the spectral recursion) with those modes, that grid, $\lambda$, $t$
//! and the membrane gives the same field.

use std::path::Path;

use crate::error::{invalid, io_err, Result};
use crate::model::actuators::DriveGrid;
use crate::model::basis::Membrane;
use crate::model::forward::ForwardSettings;
use crate::model::patches::PatchGrid;
use crate::target::arrays::{read_array, Array2};

/// Amplitudes on a patch grid with the settings to simulate them.
#[derive(Clone, Debug, PartialEq)]
pub struct SavedDesign {
    /// The patch grid of the saved design.
    pub grid: PatchGrid,
    /// Index $qD_x + p$, $q = 0$ the bottom row.
    pub amplitudes: Vec<f64>,
    /// λ, t, membrane, modes and grid of the design (defaults when read from a bare file).
    pub settings: ForwardSettings,
    /// A scene's folder: the amplitudes carry its deformation factor ($a_i = -K\zeta_iE_i$,
    /// the deformation in metres) and this is $T/l^{\*2}$, the pascals of a unit of
    /// pressure ([`crate::model::forward::Forward::in_si`]); `None` for a dimensionless design.
    pub pressure_pa: Option<f64>,
}

impl SavedDesign {
    /// The steady (or switched-on at $t = 0$) drive of these amplitudes.
    pub fn drive(&self) -> Result<DriveGrid> {
        DriveGrid::new(self.grid, vec![0.0], vec![self.amplitudes.clone()])
    }

    /// The amplitudes a design folder holds: `amplitudes.npy`, or `amplitudes.csv` when
    /// there is no NPY.
    pub fn amplitudes_file(dir: &Path) -> std::path::PathBuf {
        let npy = dir.join("amplitudes.npy");
        if npy.exists() {
            npy
        } else {
            dir.join("amplitudes.csv")
        }
    }

    /// Reads a design's output folder: `report.json` and `amplitudes.npy` (or
    /// `amplitudes.csv` when there is no NPY; a scene's `field.npy` or `zeta.npy`), all of
    /// one version: when another run republishes the folder meanwhile, the files are
    /// checked against the folder's manifest and read again.
    pub fn from_folder(dir: &Path) -> Result<SavedDesign> {
        crate::io::folder::read_consistent(
            dir,
            &[
                "report.json",
                "amplitudes.npy",
                "amplitudes.csv",
                "field.npy",
                "zeta.npy",
            ],
            || SavedDesign::from_folder_once(dir),
        )
    }

    fn from_folder_once(dir: &Path) -> Result<SavedDesign> {
        let report_path = dir.join("report.json");
        let text = std::fs::read_to_string(&report_path)
            .map_err(|e| io_err(format!("cannot read {}", report_path.display()), e))?;
        let parse_err = |reason: String| crate::error::parse_error(&report_path, reason);
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| crate::error::parse_error(&report_path, e))?;
        let get = |key: &str| {
            v.get(key).ok_or_else(|| {
                parse_err(format!(
                    "no '{key}': forward --design reads the folder of a design (eoshape design TARGET|--scene S --out DIR)"
                ))
            })
        };
        if v.get("frame_times_s").is_some() || v.get("frame_errors").is_some() {
            return Err(parse_err(
                "a design in time: forward --design replays a steady design; replay a dimensionless drive.csv with forward --drive (a device's drive in seconds and V/m cannot be replayed yet)".into(),
            ));
        }
        let scene = v.get("scaling").is_some() && v.get("hardware").is_some();
        let count = |key: &str| -> Result<usize> {
            get(key)?
                .as_u64()
                .and_then(|n| usize::try_from(n).ok())
                .ok_or_else(|| parse_err(format!("'{key}' is not a count")))
        };
        // D for a square grid, [D_x, D_y] otherwise
        let resolution: [usize; 2] = match get("resolution")? {
            serde_json::Value::Array(_) => serde_json::from_value(get("resolution")?.clone())
                .map_err(|e| parse_err(format!("'resolution': {e}")))?,
            d => {
                let d = count("resolution")
                    .map_err(|_| parse_err(format!("'resolution' is not a count ({d})")))?;
                [d, d]
            }
        };
        let membrane: Membrane = serde_json::from_value(get("membrane")?.clone())
            .map_err(|e| parse_err(format!("'membrane': {e}")))?;
        let number = |value: &serde_json::Value, key: &str| {
            value
                .get(key)
                .and_then(serde_json::Value::as_f64)
                .ok_or_else(|| parse_err(format!("'{key}' is missing or not a number")))
        };
        let lambda = if scene {
            number(get("scaling")?, "lambda")?
        } else {
            get("lambda")?
                .as_f64()
                .ok_or_else(|| parse_err("'lambda' is not a number".into()))?
        };
        let time = match get("time")? {
            serde_json::Value::Null => None,
            t => Some(
                t.as_f64()
                    .ok_or_else(|| parse_err("'time' is not a number".into()))?,
            ),
        };
        let grid = PatchGrid::new(resolution[0], resolution[1]).with_fill(match v.get("fill") {
            None | Some(serde_json::Value::Null) => crate::model::patches::Fill::FULL,
            Some(f) => serde_json::from_value(f.clone())
                .map_err(|e| parse_err(format!("'fill' is not a fill factor: {e}")))?,
        });
        grid.validate()?;
        let settings = ForwardSettings {
            lambda,
            time,
            modes: Some(count("evaluation_modes")?),
            grid: count("render_points")?,
            membrane,
        };
        let (amplitudes, pressure_pa) = if scene {
            scene_amplitudes(dir, &v, grid, &number, &parse_err)?
        } else {
            let a = read_amplitudes(
                &SavedDesign::amplitudes_file(dir).to_string_lossy(),
                Some(grid),
            )?
            .1;
            (a, None)
        };
        settings.validate()?;
        Ok(SavedDesign {
            grid,
            amplitudes,
            settings,
            pressure_pa,
        })
    }
}

impl SavedDesign {
    /// A voltage table a user may have edited by hand (`electrodes.csv`: the header
    /// `id,col,row,x,y,value,unit,status`, one line per electrode of the scene's grid, the
    /// value in the hardware's unit) replayed on `scene` in SI: $a_i = -K\zeta E_i$ for field
    /// hardware, $-K\zeta_iE$ for zeta hardware with its `field` given. Every electrode must
    /// appear once; `x`, `y` and `status` are not read (the grid places the electrodes).
    pub fn from_electrodes(
        scene: &crate::design::scene::Scene,
        path: &Path,
    ) -> Result<SavedDesign> {
        use crate::design::scene::Hardware;
        scene.validate()?;
        let grid = scene.grid()?;
        let bad = |reason: String| crate::error::parse_error(path, reason);
        let hardware = scene.actuation.hardware;
        let factor = match hardware {
            Hardware::Field { zeta, .. } => zeta,
            Hardware::Zeta { field: Some(e), .. } => e,
            Hardware::Zeta { field: None, .. } => {
                return Err(invalid(
                    "a zeta scene's electrodes.csv holds zeta potentials; the shared field is the design's choice: give actuation.field in the scene to replay it",
                ))
            }
        };
        let file = std::fs::File::open(path)
            .map_err(|e| io_err(format!("cannot read {}", path.display()), e))?;
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(file);
        let header = reader.headers().map_err(|e| bad(e.to_string()))?.clone();
        let column = |name: &str| {
            header.iter().position(|h| h == name).ok_or_else(|| {
                bad(format!(
                    "no '{name}' column: the header is id,col,row,x,y,value,unit,status"
                ))
            })
        };
        let (ic, ir, iv, iu) = (
            column("col")?,
            column("row")?,
            column("value")?,
            column("unit")?,
        );
        let mut values: Vec<Option<f64>> = vec![None; grid.len()];
        for (line, record) in reader.records().enumerate() {
            let record = record.map_err(|e| bad(e.to_string()))?;
            let at = |i: usize| record.get(i).unwrap_or("");
            let line = line + 2;
            let index = |i: usize, n: usize, what: &str| -> Result<usize> {
                at(i)
                    .parse::<usize>()
                    .ok()
                    .filter(|v| (1..=n).contains(v))
                    .ok_or_else(|| {
                        bad(format!(
                            "line {line}: {what} '{}' is not in 1..={n} (the scene's grid is {} x {})",
                            at(i),
                            grid.nx,
                            grid.ny
                        ))
                    })
            };
            let (col, row) = (index(ic, grid.nx, "col")?, index(ir, grid.ny, "row")?);
            let value: f64 = at(iv)
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    bad(format!(
                        "line {line}: value '{}' is not a finite number",
                        at(iv)
                    ))
                })?;
            if at(iu) != hardware.unit() {
                return Err(bad(format!(
                    "line {line}: unit '{}' where the scene's hardware drives {}",
                    at(iu),
                    hardware.unit()
                )));
            }
            let slot = &mut values[(row - 1) * grid.nx + col - 1];
            if slot.is_some() {
                return Err(bad(format!(
                    "line {line}: electrode col {col}, row {row} is given twice"
                )));
            }
            *slot = Some(value);
        }
        let missing = values.iter().filter(|v| v.is_none()).count();
        if missing > 0 {
            return Err(bad(format!(
                "{missing} of the {} electrodes of the scene's grid are missing",
                grid.len()
            )));
        }
        // gate volts through the calibration, where the scene has one
        let gate = scene.gate_calibration()?;
        let values: Vec<f64> = match &gate {
            Some(cal) => values
                .iter()
                .map(|v| cal.zeta(v.unwrap_or(0.0)))
                .collect::<Result<_>>()?,
            None => values.iter().map(|v| v.unwrap_or(0.0)).collect(),
        };
        let scaling = scene.scaling();
        let k = scaling.deformation_factor;
        let amplitudes = values.iter().map(|v| -k * factor * v).collect();
        let settings = ForwardSettings {
            lambda: scaling.lambda,
            time: scene.target.time.map(|t| t / scaling.t_star),
            modes: None,
            grid: (4 * grid.nx.max(grid.ny) + 1).max(257),
            membrane: scaling.membrane,
        };
        settings.validate()?;
        Ok(SavedDesign {
            grid,
            amplitudes,
            settings,
            pressure_pa: Some(scaling.tension / (scaling.l_star * scaling.l_star)),
        })
    }
}

/// The amplitudes $a_i = -K\zeta_iE_i$ of a scene's folder (its `field.npy` or `zeta.npy`,
/// with the fixed zeta or the shared field of its report) and $T/l^{\*2}$.
fn scene_amplitudes(
    dir: &Path,
    v: &serde_json::Value,
    grid: PatchGrid,
    number: &dyn Fn(&serde_json::Value, &str) -> Result<f64>,
    parse_err: &dyn Fn(String) -> crate::error::Error,
) -> Result<(Vec<f64>, Option<f64>)> {
    let scaling = v
        .get("scaling")
        .ok_or_else(|| parse_err("no 'scaling'".into()))?;
    let hardware = v
        .get("hardware")
        .ok_or_else(|| parse_err("no 'hardware'".into()))?;
    let k = number(scaling, "deformation_factor")?;
    let (tension, l_star) = (number(scaling, "tension")?, number(scaling, "l_star")?);
    let (file, factor) = match hardware.get("kind").and_then(serde_json::Value::as_str) {
        Some("field") => ("field.npy", number(hardware, "zeta")?),
        Some("zeta") => ("zeta.npy", number(v, "shared_field")?),
        other => {
            return Err(parse_err(format!(
                "'hardware.kind' is {other:?}, not \"field\" or \"zeta\""
            )))
        }
    };
    let path = dir.join(file);
    let values = read_amplitudes(&path.to_string_lossy(), Some(grid))?.1;
    let amplitudes = values.iter().map(|x| -k * factor * x).collect();
    Ok((amplitudes, Some(tension / (l_star * l_star))))
}

/// Reads amplitudes from `amplitudes.npy` (shape $(D_y, D_x)$, row 0 at $y = 0$) or
/// `amplitudes.csv` (eoshape's picture layout: first line the top row); checks the shape
/// against `grid` when given. Returns the grid and the values, index $qD_x + p$.
pub fn read_amplitudes(spec: &str, grid: Option<PatchGrid>) -> Result<(PatchGrid, Vec<f64>)> {
    let a: Array2 = read_array(spec)?;
    // CSV is eoshape's picture layout (top row first); NPY is row 0 at y = 0
    let a = if spec.to_ascii_lowercase().ends_with(".csv") {
        a.flipped_rows()
    } else {
        a
    };
    let mut found = PatchGrid::new(a.cols, a.rows);
    if let Some(g) = grid {
        found.fill = g.fill;
        if (g.nx, g.ny) != (found.nx, found.ny) {
            return Err(invalid(format!(
                "{spec} holds a {} x {} grid of amplitudes but the design is {} x {}",
                found.nx, found.ny, g.nx, g.ny
            )));
        }
    }
    found.validate()?;
    Ok((found, a.values))
}
