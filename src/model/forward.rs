//! The forward model: the deformation and pressure of given patches (eq. 3.2 superposed).

use crate::stopwatch::Stopwatch;
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::{invalid, io_err, Result};
use crate::model::basis::{validate_lambda_time, Membrane, ModalBasis};
use crate::model::drive::{drive_from_spec, Drive, OneOrMany, SineSpec, StepsSpec};
use crate::model::field::{GridField, ModalField};
use crate::model::patches::{patch_response, Patch};
use crate::model::timeline::Actuators;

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

/// Settings of a forward run.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct ForwardSettings {
    /// $\lambda$, the bending-to-tension ratio.
    pub lambda: f64,
    /// Dimensionless time; `None` is the steady state.
    pub time: Option<f64>,
    /// Modes per direction; `None` takes one per grid interval ($N - 1$).
    pub modes: Option<usize>,
    /// Grid nodes per side (edges included).
    pub grid: usize,
    /// The membrane's sides.
    pub membrane: Membrane,
}

impl Default for ForwardSettings {
    fn default() -> Self {
        ForwardSettings {
            lambda: 0.0,
            time: None,
            modes: None,
            grid: 257,
            membrane: Membrane::default(),
        }
    }
}

impl ForwardSettings {
    /// Checks λ, t, the modes and the grid.
    pub fn validate(&self) -> Result<()> {
        self.membrane.validate()?;
        validate_lambda_time(self.lambda, self.time)?;
        if self.grid < 2 {
            return Err(invalid("the grid needs at least 2 points per side"));
        }
        if self.modes == Some(0) {
            return Err(invalid("modes must be at least 1"));
        }
        Ok(())
    }

    /// The mode count used.
    pub fn modes_used(&self) -> usize {
        self.modes.unwrap_or(self.grid - 1).max(1)
    }
}

/// Extremes of a forward run (written as `report.json`).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct ForwardReport {
    /// Version, command line and input files (SHA-256) of the run.
    #[serde(flatten)]
    pub provenance: crate::provenance::Provenance,
    #[serde(rename = "deformation_max")]
    /// Largest deformation, on its modal series (refined from the grid's best nodes).
    pub d_max: f64,
    #[serde(rename = "deformation_min")]
    /// Smallest deformation, on its modal series.
    pub d_min: f64,
    #[serde(rename = "pressure_max")]
    /// Largest pressure on the grid (the pressure of stepped patches jumps at their edges,
    /// where a truncated series rings: its extremes off the nodes would be the ringing's).
    pub p_max: f64,
    #[serde(rename = "pressure_min")]
    /// Smallest pressure on the grid.
    pub p_min: f64,
    /// Modes per direction.
    pub modes: usize,
    /// Grid points per side.
    pub grid: usize,
    /// $\lambda$ of the run.
    pub lambda: f64,
    /// Dimensionless time of the run; null at steady state.
    pub time: Option<f64>,
    /// Patches.
    pub patches: usize,
    /// What the deformation and pressure are measured in.
    pub units: Units,
    /// Wall time of the run (ms).
    pub total_ms: f64,
}

/// The units of a forward run's fields.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
#[non_exhaustive]
pub enum Units {
    /// The paper's scaling (§2.1).
    #[default]
    Dimensionless,
    /// A scene's replay: the deformation in metres, the pressure in pascals.
    Si,
}

impl Forward {
    /// The run of amplitudes that carry a scene's deformation factor (the deformation
    /// already in metres, [`crate::io::readback::SavedDesign::pressure_pa`]) with its
    /// pressure scaled by `pressure_pa` $= T/l^{\*2}$ into pascals:
    /// $\tilde p = (T/l^{\*2})(\lambda\nabla^4 - \nabla^2)\tilde d$ (eq. 2.8).
    #[must_use]
    pub fn in_si(mut self, pressure_pa: f64) -> Forward {
        self.pressure.coeffs *= faer::Scale(pressure_pa);
        for v in &mut self.pressure_grid.values {
            *v *= pressure_pa;
        }
        self.report.p_max = self.pressure_grid.max();
        self.report.p_min = self.pressure_grid.min();
        self.report.units = Units::Si;
        self
    }
}

/// Deformation and pressure of a patch set.
#[derive(Clone, Debug)]
pub struct Forward {
    /// The deformation, in modes.
    pub deformation: ModalField,
    /// The pressure, in modes.
    pub pressure: ModalField,
    /// The deformation on the grid.
    pub deformation_grid: GridField,
    /// The pressure on the grid.
    pub pressure_grid: GridField,
    /// The numbers of the run (`report.json`).
    pub report: ForwardReport,
}

/// Runs the forward model.
///
/// ```
/// use eoshape::{forward, Drive, ForwardSettings, Patch, PatchSet};
/// use std::f64::consts::FRAC_PI_2 as C;
/// // one square patch at the centre of the default π x π membrane, a unit step
/// let set = PatchSet {
///     patches: vec![Patch::square(C, C, 0.3)],
///     drives: vec![Drive::step(1.0).unwrap()],
/// };
/// let run = forward(&set, &ForwardSettings::default()).unwrap();
/// // the slip runs along x: the film's pressure rises on one side of the patch and falls
/// // on the other, so the sheet's response is odd in x about the patch and even in y
/// let d = &run.deformation;
/// let (a, b) = (d.value_at(C - 0.5, C), d.value_at(C + 0.5, C));
/// assert!(a != 0.0 && (a + b).abs() <= 1e-9 * a.abs());
/// let (u, v) = (d.value_at(C + 0.5, C - 0.4), d.value_at(C + 0.5, C + 0.4));
/// assert!((u - v).abs() <= 1e-9 * u.abs());
/// assert!((run.report.d_max + run.report.d_min).abs() <= 1e-9 * run.report.d_max);
/// ```
pub fn forward(set: &PatchSet, settings: &ForwardSettings) -> Result<Forward> {
    forward_driven(Actuators::Patches(set), settings)
}

/// Runs the forward model of patches with their drives or of a grid drive, at
/// `settings.time` (the steady state when `None`).
pub fn forward_driven(act: Actuators<'_>, settings: &ForwardSettings) -> Result<Forward> {
    settings.validate()?;
    let start = Stopwatch::start();
    let m = settings.modes_used();
    let basis = ModalBasis::square(settings.membrane, m, settings.lambda, settings.time);
    let steps = match act {
        Actuators::Patches(set) => {
            set.validate(&settings.membrane)?;
            set.step_amplitudes().map(|a| (set, a))
        }
        Actuators::Grid(_) => None,
    };
    let patches = match act {
        Actuators::Patches(set) => set.patches.len(),
        Actuators::Grid(g) => g.grid().len(),
    };
    // every route ends in the deformation and the pressure on the grid (8 bytes a point
    // each) and the evaluation's sine tables
    let p = patches as f64;
    // a grid drive's coefficients step every mode through every breakpoint
    let drive_seconds = match act {
        Actuators::Grid(g) => g.seconds(m),
        Actuators::Patches(_) => 0.0,
    };
    crate::resources::ensure_within(
        "grid",
        settings.grid,
        &|g| crate::resources::Estimate {
            bytes: 16.0 * (g as f64).powi(2) + 16.0 * (m as f64) * g as f64,
            seconds: crate::resources::cost::field_on_grid(m as f64, g as f64, p) + drive_seconds,
        },
        "a forward run",
    )?;
    if let Some((set, _)) = &steps {
        // the step route's response (M x M), its sine integrals (M x patches, twice) and
        // the pressure, plus the two grids
        let (p, n) = (set.patches.len() as f64, settings.grid as f64);
        crate::resources::ensure_within(
            "modes",
            m,
            &|mm| crate::resources::Estimate {
                bytes: 8.0 * (3.0 * (mm as f64).powi(2) + 2.0 * mm as f64 * p) + 16.0 * n * n,
                seconds: crate::resources::cost::field_on_grid(mm as f64, n, p),
            },
            "a forward run",
        )?;
    }
    let coeffs = if let Some((set, a)) = steps {
        patch_response(&basis, &set.patches, &a)
    } else {
        let times = settings.time.map(|t| vec![t]);
        let mut frames = crate::model::timeline::coefficients(act, settings, times.as_deref())?;
        frames.pop().ok_or_else(|| invalid("no output time"))?
    };
    let deformation = ModalField {
        membrane: settings.membrane,
        coeffs,
    };
    let pressure = deformation.pressure(&basis);
    let n = settings.grid;
    let deformation_grid = deformation.evaluate(n, n);
    let pressure_grid = pressure.evaluate(n, n);
    let first_bad = |v: &[f64]| v.iter().copied().find(|x| !x.is_finite()).unwrap_or(0.0);
    crate::error::ensure_finite(
        "the forward run",
        "the amplitudes or lambda are beyond double precision",
        &[
            ("the deformation", first_bad(&deformation_grid.values)),
            ("the pressure", first_bad(&pressure_grid.values)),
        ],
    )?;
    let extremes = deformation.extremes(&deformation_grid);
    let report = ForwardReport {
        provenance: crate::provenance::Provenance::default(),
        d_max: extremes.max.value,
        d_min: extremes.min.value,
        p_max: pressure_grid.max(),
        p_min: pressure_grid.min(),
        modes: m,
        grid: n,
        lambda: settings.lambda,
        time: settings.time,
        patches,
        units: Units::Dimensionless,
        total_ms: start.ms(),
    };
    Ok(Forward {
        deformation,
        pressure,
        deformation_grid,
        pressure_grid,
        report,
    })
}
