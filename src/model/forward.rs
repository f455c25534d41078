//! The forward model: the deformation and pressure of given patches (eq. 3.2 superposed),
//! at the steady state or at given times. The modal coefficients in time (per patch, each
//! drive's closed form; on a grid drive, the aliasing and the per-mode recursion) are those
//! of [`crate::model::timeline`]'s formulas; this module computes them, that one adds the
//! time series and its time scales.

use crate::stopwatch::Stopwatch;
use faer::Mat;
use rayon::prelude::*;
use serde::Serialize;

use crate::error::{invalid, Result};
use crate::model::actuators::{Actuators, DriveGrid, PatchSet};
use crate::model::aliasing::{analyse, Kappa};
use crate::model::basis::{validate_lambda_time, Membrane, ModalBasis};
use crate::model::drive::{events, steps_responses, validate_times, Event, StepFactors};
use crate::model::field::{GridField, ModalField};
use crate::model::patches::patch_response;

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
        let mut frames = coefficients(act, settings, times.as_deref())?;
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

pub(super) fn steady_basis(settings: &ForwardSettings) -> ModalBasis {
    let m = settings.modes_used();
    ModalBasis::square(settings.membrane, m, settings.lambda, None)
}

/// Bytes of `outputs` modal frames of $M^2$ coefficients and their work arrays.
pub(super) fn frames_bytes(m: usize, outputs: usize, patches: usize) -> f64 {
    8.0 * (m as f64).powi(2) * (outputs as f64 + 3.0) + 8.0 * patches as f64 * m as f64 * 2.0
}

/// The deformation's coefficients at each of `times` (sorted, strictly increasing), or at
/// the steady state when `times` is `None`.
pub(crate) fn coefficients(
    act: Actuators<'_>,
    settings: &ForwardSettings,
    times: Option<&[f64]>,
) -> Result<Vec<Mat<f64>>> {
    settings.validate()?;
    if let Some(t) = times {
        validate_times(t, "output times")?;
    }
    let basis = steady_basis(settings);
    let m = basis.modes_x;
    let outputs = times.map_or(1, <[f64]>::len);
    let npatch = match act {
        Actuators::Patches(s) => s.patches.len(),
        Actuators::Grid(g) => g.grid.len(),
    };
    crate::resources::ensure_fits(
        "modes",
        m,
        &|mm| frames_bytes(mm, outputs, npatch),
        "a forward run in time",
    )?;
    match act {
        Actuators::Patches(set) => {
            set.validate(&settings.membrane)?;
            patches_coefficients(set, &basis, times)
        }
        Actuators::Grid(g) => Ok(grid_coefficients(g, &basis, times)),
    }
}

fn patches_coefficients(
    set: &PatchSet,
    basis: &ModalBasis,
    times: Option<&[f64]>,
) -> Result<Vec<Mat<f64>>> {
    let (mx, my) = (basis.modes_x, basis.modes_y);
    let outputs = times.map_or(1, <[f64]>::len);
    let mut frames = vec![Mat::<f64>::zeros(mx, my); outputs];
    let rates: Vec<f64> = (0..my)
        .flat_map(|j| (0..mx).map(move |i| (i, j)))
        .map(|(i, j)| basis.rate(i + 1, j + 1))
        .collect();
    let n = mx * my;
    for (patch, drive) in set.patches.iter().zip(&set.drives) {
        let unit = patch_response(basis, std::slice::from_ref(patch), &[1.0]);
        let ucol = |j: usize| unit.col_as_slice(j);
        let Some(times) = times else {
            let v = drive.steady_value()?;
            for j in 0..my {
                for (d, u) in frames[0].col_as_slice_mut(j).iter_mut().zip(ucol(j)) {
                    *d += v * u;
                }
            }
            continue;
        };
        let mut r = vec![0.0; n * outputs];
        for s in drive.steps() {
            for (a, b) in r.iter_mut().zip(steps_responses(s, &rates, times)) {
                *a += b;
            }
        }
        for sine in drive.sines() {
            for (f, t) in times.iter().enumerate() {
                for (a, rate) in r[f * n..(f + 1) * n].iter_mut().zip(&rates) {
                    *a += sine.response(*rate, *t);
                }
            }
        }
        for (f, frame) in frames.iter_mut().enumerate() {
            for j in 0..my {
                let rf = &r[f * n + j * mx..f * n + (j + 1) * mx];
                for ((d, u), g) in frame.col_as_slice_mut(j).iter_mut().zip(ucol(j)).zip(rf) {
                    *d += u * g;
                }
            }
        }
    }
    Ok(frames)
}

fn grid_coefficients(g: &DriveGrid, basis: &ModalBasis, times: Option<&[f64]>) -> Vec<Mat<f64>> {
    let grid = g.grid;
    let (mx, my) = (basis.modes_x, basis.modes_y);
    let dx = grid.nx;
    let kap = Kappa::new(&grid, basis);
    // the transform of each set of values
    let ahat: Vec<Vec<f64>> = g.values.iter().map(|v| analyse(&grid, v)).collect();
    let steady_times = [f64::INFINITY];
    let outputs: &[f64] = times.unwrap_or(&steady_times);
    let nout = outputs.len();
    let ev = events(&g.times, outputs);
    let columns: Vec<Vec<f64>> = (0..my)
        .into_par_iter()
        .map(|n| {
            let mut out = vec![0.0; nout * mx];
            let mut kcol = vec![0.0; mx];
            let Some(l) = kap.column(n, &mut kcol) else {
                return out;
            };
            let mut rates = vec![0.0; mx];
            kap.rates(n, &mut rates);
            let mut c = vec![0.0; mx];
            let mut target = vec![0.0; mx];
            let mut factors = StepFactors::new(mx);
            let mut now = 0.0f64;
            for (t, e) in &ev {
                if *t > now {
                    if t.is_infinite() {
                        c.copy_from_slice(&target);
                    } else {
                        factors.set(&rates, t - now, *t);
                        for (((ci, k), gn), v) in c
                            .iter_mut()
                            .zip(&factors.keep)
                            .zip(&factors.gain)
                            .zip(&target)
                        {
                            *ci = k * *ci + gn * v;
                        }
                    }
                    now = *t;
                }
                match e {
                    Event::Break(k) => {
                        let row = &ahat[*k][(l - 1) * dx..l * dx];
                        crate::model::aliasing::spread_row(row, &kap.runs, &mut target);
                        crate::model::aliasing::spread_held(row[0], dx, &mut target);
                        for (v, k) in target.iter_mut().zip(&kcol) {
                            *v *= k;
                        }
                    }
                    Event::Output(f) => out[f * mx..(f + 1) * mx].copy_from_slice(&c),
                }
            }
            out
        })
        .collect();
    let mut frames = vec![Mat::<f64>::zeros(mx, my); nout];
    for (n, col) in columns.iter().enumerate() {
        for (f, frame) in frames.iter_mut().enumerate() {
            frame
                .col_as_slice_mut(n)
                .copy_from_slice(&col[f * mx..(f + 1) * mx]);
        }
    }
    frames
}
