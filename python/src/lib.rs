//! `eoshape._core`: the Python binding of the eoshape library.
//!
//! Conversion only: arrays in and out (row 0 at $y = 0$ everywhere), settings from keyword
//! arguments, reports as JSON text (the `eoshape` package turns them into dicts), errors as
//! `eoshape.EoshapeError` (a `ValueError`). Every solve runs with the GIL released. The
//! Python package in `python/eoshape` normalises arguments; the work is the library's.

#![allow(
    clippy::needless_pass_by_value,
    reason = "pyo3 hands the arguments of a Python call over by value"
)]

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyTuple};

use eoshape::{
    Fill, ForwardSettings, Membrane, Method, ModalField, Modes, PatchGrid, Target, TargetOptions,
};

pyo3::create_exception!(
    eoshape,
    EoshapeError,
    PyValueError,
    "An input eoshape refused or a solve that failed; the message is the library's."
);

/// The thread pool of the calling Python thread. Each thread that solves has its own, so
/// two threads' designs never queue for one pool's workers; and a pool's threads do not
/// survive `fork` (Python's multiprocessing on Linux), so a forked child builds a new one
/// on first use instead of waiting on its parent's forever.
fn pool() -> PyResult<std::sync::Arc<rayon::ThreadPool>> {
    use std::cell::RefCell;
    use std::sync::Arc;
    thread_local! {
        static POOL: RefCell<Option<(u32, Arc<rayon::ThreadPool>)>> = const { RefCell::new(None) };
    }
    let pid = std::process::id();
    POOL.with(|slot| {
        let mut slot = slot.borrow_mut();
        if let Some((owner, pool)) = slot.as_ref() {
            if *owner == pid {
                return Ok(pool.clone());
            }
        }
        let pool = Arc::new(
            rayon::ThreadPoolBuilder::new()
                .build()
                .map_err(|e| EoshapeError::new_err(format!("cannot start threads: {e}")))?,
        );
        // a pool inherited through fork has no threads here: never drop (join) it
        if let Some(old) = slot.replace((pid, pool.clone())) {
            std::mem::forget(old);
        }
        Ok(pool)
    })
}

/// Runs `f` without the GIL on this process's pool.
fn solve<T: Send>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> PyResult<T> {
    let pool = pool()?;
    Ok(py.detach(|| pool.install(f)))
}

fn err(e: eoshape::Error) -> PyErr {
    EoshapeError::new_err(eoshape::tidy_numbers(&e.to_string()))
}

fn report_json(r: &impl serde::Serialize) -> PyResult<String> {
    eoshape::report_json(r).map_err(err)
}

/// Row-major values, row 0 at y = 0, as a (rows, cols) array.
fn to_array(
    py: Python<'_>,
    rows: usize,
    cols: usize,
    values: Vec<f64>,
) -> PyResult<Bound<'_, PyArray2<f64>>> {
    Array2::from_shape_vec((rows, cols), values)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| EoshapeError::new_err(format!("array shape: {e}")))
}

/// A (rows, cols) float array in logical order, row 0 first.
fn from_array(a: &PyReadonlyArray2<'_, f64>) -> PyResult<eoshape::Array2> {
    let view = a.as_array();
    let (rows, cols) = view.dim();
    eoshape::Array2::new(rows, cols, view.iter().copied().collect()).map_err(err)
}

/// A target: an array (row 0 at y = 0) or a name (`bump`, an image or an array file).
fn target_from(
    array: Option<PyReadonlyArray2<'_, f64>>,
    spec: Option<&str>,
    options: TargetOptions,
) -> PyResult<Target> {
    match (array, spec) {
        (Some(a), None) => {
            let a = from_array(&a)?;
            let a = if options.flip_y { a.flipped_rows() } else { a };
            Target::from_array(&a).map_err(err)
        }
        (None, Some(s)) => Target::open(s, options).map_err(err),
        _ => Err(EoshapeError::new_err(
            "give a target: a 2-D array, a path, or 'bump'",
        )),
    }
}

fn field_grid<'py>(
    py: Python<'py>,
    field: &ModalField,
    n: usize,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    if n < 2 {
        return Err(EoshapeError::new_err(format!(
            "the grid needs at least 2 nodes per side (got {n})"
        )));
    }
    let g = solve(py, || field.evaluate(n, n))?;
    to_array(py, g.ny, g.nx, bottom_first(&g))
}

fn f64_bytes(v: &[f64]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn bytes_f64(b: &[u8]) -> PyResult<Vec<f64>> {
    if b.len() % 8 != 0 {
        return Err(EoshapeError::new_err("corrupt pickled state"));
    }
    Ok(b.chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
        .collect())
}

/// The pickled state of a [`Solved`]: (D_x, D_y, values, (length, width), rows, cols,
/// coefficients column-major, render points, report).
type StateTuple = (
    usize,
    usize,
    Vec<u8>,
    (f64, f64),
    usize,
    usize,
    Vec<u8>,
    usize,
    String,
);

/// A finished design, plain (`eoshape.design`) or of a device (`Scene.design`): its
/// per-patch values (amplitudes, or V/m or V), its modal deformation and its report.
#[pyclass(module = "eoshape._core", frozen)]
struct Solved {
    grid: PatchGrid,
    values: Vec<f64>,
    field: ModalField,
    render_points: usize,
    report: String,
}

impl Solved {
    fn new(
        grid: PatchGrid,
        values: Vec<f64>,
        field: ModalField,
        render_points: usize,
        report: &impl serde::Serialize,
    ) -> PyResult<Solved> {
        Ok(Solved {
            grid,
            values,
            field,
            render_points,
            report: report_json(report)?,
        })
    }
}

#[pymethods]
impl Solved {
    /// The per-patch values, shape (D_y, D_x), row 0 at y = 0.
    #[getter]
    fn values<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        to_array(py, self.grid.ny, self.grid.nx, self.values.clone())
    }

    /// The report as JSON text (the same keys as report.json).
    #[getter]
    fn report_json(&self) -> String {
        self.report.clone()
    }

    /// The deformation on `grid` x `grid` nodes (edges included; the design's render grid
    /// when None), row 0 at y = 0.
    #[pyo3(signature = (grid=None))]
    fn deformation<'py>(
        &self,
        py: Python<'py>,
        grid: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        field_grid(py, &self.field, grid.unwrap_or(self.render_points))
    }

    fn _state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let c = &self.field.coeffs;
        let coeffs: Vec<f64> = (0..c.ncols())
            .flat_map(|j| (0..c.nrows()).map(move |i| c[(i, j)]))
            .collect();
        let m = self.field.membrane;
        (
            self.grid.nx,
            self.grid.ny,
            PyBytes::new(py, &f64_bytes(&self.values)),
            (m.length, m.width),
            c.nrows(),
            c.ncols(),
            PyBytes::new(py, &f64_bytes(&coeffs)),
            self.render_points,
            self.report.clone(),
        )
            .into_pyobject(py)
    }

    #[staticmethod]
    fn _from_state(state: StateTuple) -> PyResult<Solved> {
        let (nx, ny, values, (length, width), rows, cols, coeffs, render_points, report) = state;
        let (values, coeffs) = (bytes_f64(&values)?, bytes_f64(&coeffs)?);
        if nx.checked_mul(ny) != Some(values.len()) || rows.checked_mul(cols) != Some(coeffs.len())
        {
            return Err(EoshapeError::new_err("corrupt pickled state"));
        }
        Ok(Solved {
            grid: PatchGrid::new(nx, ny),
            values,
            field: ModalField {
                membrane: Membrane { length, width },
                coeffs: faer::Mat::from_fn(rows, cols, |i, j| coeffs[j * rows + i]),
            },
            render_points,
            report,
        })
    }
}

/// A device read from its TOML description.
#[pyclass(module = "eoshape._core", frozen)]
#[expect(clippy::struct_field_names, reason = "the wrapped library scene")]
struct Scene {
    scene: eoshape::Scene,
    text: String,
    origin: String,
}

#[pymethods]
impl Scene {
    /// Reads and validates a scene file (target and weight paths resolve against its folder).
    #[staticmethod]
    fn from_toml(py: Python<'_>, path: &str) -> PyResult<Scene> {
        let p = std::path::Path::new(path);
        let text = std::fs::read_to_string(p)
            .map_err(|e| EoshapeError::new_err(format!("cannot read {path}: {e}")))?;
        Scene::parse(py, text, path.to_string())
    }

    /// A scene from TOML text; relative paths resolve against `origin`'s folder.
    #[staticmethod]
    fn parse(py: Python<'_>, text: String, origin: String) -> PyResult<Scene> {
        let scene = solve(py, || {
            let s = eoshape::Scene::from_toml(&text, std::path::Path::new(&origin))?;
            s.validate()?;
            Ok::<_, eoshape::Error>(s)
        })?;
        Ok(Scene {
            scene: scene.map_err(err)?,
            text,
            origin,
        })
    }

    /// The bounded design of this device: `full_qp` hands clarabel the whole QP; `qp_route`
    /// (`auto`, `dense` or `splitting`) picks the routes that may answer; `time_budget` the
    /// matrix-free routes' wall-clock seconds.
    #[pyo3(signature = (full_qp=false, qp_route=None, time_budget=None))]
    fn design(
        &self,
        py: Python<'_>,
        full_qp: bool,
        qp_route: Option<String>,
        time_budget: Option<f64>,
    ) -> PyResult<Solved> {
        let scene = &self.scene;
        let d = solve(py, || {
            let qp = eoshape::BoundedSettings::from_choices(
                full_qp,
                qp_route.as_deref().map(str::parse).transpose()?,
                time_budget,
            )?;
            let target = scene.open_target()?;
            eoshape::design_scene_with(scene, &target, &qp)
        })?
        .map_err(err)?;
        Solved::new(
            d.grid,
            d.per_patch.clone(),
            d.deformation,
            d.rendered.nx,
            &d.report,
        )
    }

    /// (TOML text, origin): what `parse` rebuilds the scene from.
    fn _state(&self) -> (String, String) {
        (self.text.clone(), self.origin.clone())
    }
}

/// `4,6,8`, `2..32` or `2..32:2`, as on the command line.
#[pyfunction]
fn parse_resolutions(spec: &str) -> PyResult<Vec<usize>> {
    eoshape::parse_resolutions(spec).map_err(err)
}

/// A request's JSON (the keys of the library's spec) as the spec, or one line naming the
/// key or value refused.
fn spec_from<T: serde::de::DeserializeOwned>(json: &str) -> PyResult<T> {
    serde_json::from_str(json).map_err(|e| EoshapeError::new_err(e.to_string()))
}

/// A weight: an array (row 0 at y = 0) or a path.
fn weight_from(
    array: Option<PyReadonlyArray2<'_, f64>>,
    spec: Option<String>,
) -> PyResult<Option<eoshape::Weight>> {
    match (array, spec) {
        (Some(w), None) => {
            let w = from_array(&w)?.flipped_rows();
            Ok(Some(
                eoshape::Weight::from_pixels(w.cols, w.rows, w.values).map_err(err)?,
            ))
        }
        (None, Some(s)) => Ok(Some(eoshape::Weight::open(&s).map_err(err)?)),
        _ => Ok(None),
    }
}

/// The design of one target from its request (`spec_json`, the keys of
/// `eoshape::DesignSpec`); see `eoshape.design` for the arguments.
#[pyfunction]
#[pyo3(signature = (target_array, target_spec, weight_array, weight_spec, spec_json, invert, flip_y))]
#[allow(
    clippy::too_many_arguments,
    reason = "the target and the weight each as an array or a path, the request, and how the target is read"
)]
fn design(
    py: Python<'_>,
    target_array: Option<PyReadonlyArray2<'_, f64>>,
    target_spec: Option<String>,
    weight_array: Option<PyReadonlyArray2<'_, f64>>,
    weight_spec: Option<String>,
    spec_json: &str,
    invert: bool,
    flip_y: bool,
) -> PyResult<Solved> {
    let spec: eoshape::DesignSpec = spec_from(spec_json)?;
    let target = target_from(
        target_array,
        target_spec.as_deref(),
        TargetOptions::default().invert(invert).flip_y(flip_y),
    )?;
    let weight = weight_from(weight_array, weight_spec)?;
    let d = solve(py, || {
        let settings = spec.settings(weight)?;
        eoshape::design(&target, &settings)
    })?
    .map_err(err)?;
    Solved::new(
        d.grid,
        d.amplitudes.clone(),
        d.deformation,
        d.report.render_points,
        &d.report,
    )
}

/// A design in time from its request (`spec_json`, the keys of `eoshape::SequenceSpec`):
/// the frames as arrays or paths (one, moved, with a velocity). Returns (drive values
/// (K, D_y * D_x), drive times, (D_x, D_y), the achieved frames on the render grid (row 0
/// at y = 0), report JSON).
#[pyfunction]
#[pyo3(signature = (frame_arrays, frame_specs, spec_json, invert, flip_y))]
#[allow(clippy::type_complexity)]
fn design_sequence<'py>(
    py: Python<'py>,
    frame_arrays: Vec<PyReadonlyArray2<'_, f64>>,
    frame_specs: Vec<String>,
    spec_json: &str,
    invert: bool,
    flip_y: bool,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Vec<f64>,
    (usize, usize),
    Vec<Bound<'py, PyArray2<f64>>>,
    String,
)> {
    let spec: eoshape::SequenceSpec = spec_from(spec_json)?;
    let options = TargetOptions::default().invert(invert).flip_y(flip_y);
    let mut given = Vec::new();
    for a in frame_arrays {
        given.push(target_from(Some(a), None, options)?);
    }
    for s in &frame_specs {
        given.push(target_from(None, Some(s), options)?);
    }
    let d = solve(py, || {
        let settings = spec.settings(given.len())?;
        let targets = spec.targets(given, &settings)?;
        eoshape::design_sequence(&targets, &settings)
    })?
    .map_err(err)?;
    let g = d.drive.grid();
    let k = d.drive.times().len();
    let values = d.drive.values_flat();
    let frames = d
        .rendered
        .iter()
        .map(|f| to_array(py, f.ny, f.nx, bottom_first(f)))
        .collect::<PyResult<Vec<_>>>()?;
    Ok((
        to_array(py, k, g.len(), values)?,
        d.drive.times().to_vec(),
        (g.nx, g.ny),
        frames,
        report_json(&d.report)?,
    ))
}

/// A grid field's values, row 0 at y = 0 (the library's fields list the top row first).
fn bottom_first(g: &eoshape::GridField) -> Vec<f64> {
    g.values.chunks(g.nx).rev().flatten().copied().collect()
}

/// A drive from Python: breakpoint times, one row of values per breakpoint, `(D_x, D_y)`.
type PyDrive<'a> = (Vec<f64>, PyReadonlyArray2<'a, f64>, (usize, usize));

/// What a forward run drives: a grid (one set of amplitudes, or a drive in time) or
/// patches given as PATCHES.json.
enum Driven {
    Grid(eoshape::DriveGrid),
    Patches(eoshape::PatchSet),
}

impl Driven {
    /// From amplitudes (a 2-D grid, row 0 at y = 0), a drive (breakpoint times and one row
    /// of values per breakpoint, in the amplitudes' order, on a `(D_x, D_y)` grid) or
    /// PATCHES.json text; `fill` the grid's electrode width over pitch.
    fn from_python(
        amplitudes: Option<PyReadonlyArray2<'_, f64>>,
        drive: Option<PyDrive<'_>>,
        patches_json: Option<String>,
        fill: Option<(f64, f64)>,
    ) -> PyResult<Driven> {
        let fill = fill.map_or(Fill::FULL, |(x, y)| Fill { x, y });
        match (amplitudes, drive, patches_json) {
            (Some(a), None, None) => {
                let a = from_array(&a)?;
                let g = PatchGrid::new(a.cols, a.rows).with_fill(fill);
                eoshape::DriveGrid::new(g, vec![0.0], vec![a.values])
                    .map(Driven::Grid)
                    .map_err(err)
            }
            (None, Some((times, values, (nx, ny))), None) => {
                let v = from_array(&values)?;
                let rows: Vec<Vec<f64>> = v
                    .values
                    .chunks(v.cols.max(1))
                    .map(<[f64]>::to_vec)
                    .collect();
                eoshape::DriveGrid::new(PatchGrid::new(nx, ny).with_fill(fill), times, rows)
                    .map(Driven::Grid)
                    .map_err(err)
            }
            (None, None, Some(text)) => {
                eoshape::PatchSet::from_json(&text, std::path::Path::new("patches"))
                    .map(Driven::Patches)
                    .map_err(err)
            }
            _ => Err(EoshapeError::new_err(
                "give one of amplitudes (a 2-D array), a drive or patches",
            )),
        }
    }

    fn actuators(&self) -> eoshape::Actuators<'_> {
        match self {
            Driven::Grid(g) => eoshape::Actuators::Grid(g),
            Driven::Patches(p) => eoshape::Actuators::Patches(p),
        }
    }
}

/// The forward settings of Python's keywords.
fn forward_settings(
    lam: f64,
    time: Option<f64>,
    modes: Option<usize>,
    grid: usize,
    membrane: (f64, f64),
) -> ForwardSettings {
    ForwardSettings::default()
        .lambda(lam)
        .time(time)
        .modes(modes)
        .grid(grid)
        .membrane(Membrane {
            length: membrane.0,
            width: membrane.1,
        })
}

/// The forward run of amplitudes, a drive or patches (see [`Driven::from_python`]) at one
/// time or the steady state; returns (deformation, pressure, report JSON).
#[pyfunction]
#[pyo3(signature = (amplitudes, drive, patches_json, fill, lam, time, modes, grid, membrane))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn forward<'py>(
    py: Python<'py>,
    amplitudes: Option<PyReadonlyArray2<'_, f64>>,
    drive: Option<PyDrive<'_>>,
    patches_json: Option<String>,
    fill: Option<(f64, f64)>,
    lam: f64,
    time: Option<f64>,
    modes: Option<usize>,
    grid: usize,
    membrane: (f64, f64),
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, String)> {
    let settings = forward_settings(lam, time, modes, grid, membrane);
    let driven = Driven::from_python(amplitudes, drive, patches_json, fill)?;
    let run = solve(py, || {
        eoshape::forward_driven(driven.actuators(), &settings)
    })?
    .map_err(err)?;
    let n = run.deformation_grid.nx;
    Ok((
        to_array(py, n, n, bottom_first(&run.deformation_grid))?,
        to_array(py, n, n, bottom_first(&run.pressure_grid))?,
        report_json(&run.report)?,
    ))
}

/// The forward run at many output `times` (`eoshape forward --times`); returns (the
/// deformation at each time on the grid, row 0 at y = 0, report JSON with one row per time).
#[pyfunction]
#[pyo3(signature = (amplitudes, drive, patches_json, fill, lam, times, modes, grid, membrane))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
fn forward_series<'py>(
    py: Python<'py>,
    amplitudes: Option<PyReadonlyArray2<'_, f64>>,
    drive: Option<PyDrive<'_>>,
    patches_json: Option<String>,
    fill: Option<(f64, f64)>,
    lam: f64,
    times: Vec<f64>,
    modes: Option<usize>,
    grid: usize,
    membrane: (f64, f64),
) -> PyResult<(Vec<Bound<'py, PyArray2<f64>>>, String)> {
    let settings = forward_settings(lam, None, modes, grid, membrane);
    let driven = Driven::from_python(amplitudes, drive, patches_json, fill)?;
    let series = solve(py, || {
        eoshape::forward_series(driven.actuators(), &settings, &times)
    })?
    .map_err(err)?;
    let frames = series
        .frames
        .iter()
        .map(|f| to_array(py, f.ny, f.nx, bottom_first(f)))
        .collect::<PyResult<Vec<_>>>()?;
    Ok((frames, report_json(&series.report)?))
}

/// The forward map of a uniform patch grid as a linear operator, amplitudes (row-major,
/// row 0 at y = 0) to the deformation on the nodes (the same order), and its adjoint.
#[pyclass(module = "eoshape._core", frozen)]
struct ForwardMap {
    map: eoshape::ForwardMap,
}

#[pymethods]
impl ForwardMap {
    #[new]
    #[pyo3(signature = (resolution, fill, lam, time, modes, grid, membrane))]
    fn new(
        resolution: (usize, usize),
        fill: Option<(f64, f64)>,
        lam: f64,
        time: Option<f64>,
        modes: Option<usize>,
        grid: usize,
        membrane: (f64, f64),
    ) -> PyResult<ForwardMap> {
        let g = PatchGrid::new(resolution.0, resolution.1)
            .with_fill(fill.map_or(Fill::FULL, |(x, y)| Fill { x, y }));
        let settings = forward_settings(lam, time, modes, grid, membrane);
        Ok(ForwardMap {
            map: eoshape::ForwardMap::new(g, &settings).map_err(err)?,
        })
    }

    /// (node values, amplitudes): the operator's shape.
    #[getter]
    fn shape(&self) -> (usize, usize) {
        let n = self.map.nodes();
        (n * n, self.map.grid().len())
    }

    /// Nodes per side.
    #[getter]
    fn nodes(&self) -> usize {
        self.map.nodes()
    }

    /// The deformation of `amplitudes` (flat).
    fn apply<'py>(
        &self,
        py: Python<'py>,
        amplitudes: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let a = amplitudes.as_array().to_vec();
        let v = solve(py, || self.map.apply(&a))?.map_err(err)?;
        Ok(v.into_pyarray(py))
    }

    /// The adjoint of [`ForwardMap::apply`] on node `values` (flat).
    fn adjoint<'py>(
        &self,
        py: Python<'py>,
        values: PyReadonlyArray1<'_, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let g = values.as_array().to_vec();
        let v = solve(py, || self.map.adjoint(&g))?.map_err(err)?;
        Ok(v.into_pyarray(py))
    }
}

/// The nonlinear axisymmetric membrane of §6 (`eoshape axisym`) from its request
/// (`spec_json`, the keys of `eoshape::AxisymSpec`). Returns (profiles as (name, values)
/// pairs, history (t, d_max), report JSON).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn axisym(
    py: Python<'_>,
    spec_json: &str,
) -> PyResult<(Vec<(String, Vec<f64>)>, Vec<(f64, f64)>, String)> {
    let spec: eoshape::AxisymSpec = spec_from(spec_json)?;
    let sol = solve(py, || eoshape::solve_axisym(&spec.settings()?))?.map_err(err)?;
    let p = sol.profiles;
    let mut profiles = vec![
        ("r".to_string(), p.r),
        ("d".to_string(), p.d),
        ("h".to_string(), p.h),
        ("tension".to_string(), p.tension),
        ("p".to_string(), p.p),
    ];
    if let Some(d0) = p.d0 {
        profiles.push(("d0".to_string(), d0));
    }
    Ok((profiles, sol.history, report_json(&sol.report)?))
}

/// The stability study (`eoshape stability`); returns its rows as JSON text.
#[pyfunction]
#[pyo3(signature = (target_array, target_spec, resolutions, lams, methods, invert, flip_y))]
#[allow(clippy::too_many_arguments)]
fn stability(
    py: Python<'_>,
    target_array: Option<PyReadonlyArray2<'_, f64>>,
    target_spec: Option<String>,
    resolutions: Vec<usize>,
    lams: Vec<f64>,
    methods: Vec<String>,
    invert: bool,
    flip_y: bool,
) -> PyResult<String> {
    let target = target_from(
        target_array,
        target_spec.as_deref(),
        TargetOptions::default().invert(invert).flip_y(flip_y),
    )?;
    let settings = eoshape::StabilitySettings::default()
        .resolutions(resolutions)
        .lambdas(lams)
        .methods(
            methods
                .iter()
                .map(|s| s.parse::<Method>())
                .collect::<eoshape::Result<_>>()
                .map_err(err)?,
        );
    let study = solve(py, || {
        settings.validate()?;
        eoshape::stability(&target, &settings)
    })?
    .map_err(err)?;
    report_json(&study.rows)
}

/// The settings a design folder records, and its amplitudes: (amplitudes, lambda, time,
/// evaluation modes, render points, (length, width)).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn read_design<'py>(
    py: Python<'py>,
    folder: &str,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    f64,
    Option<f64>,
    Option<usize>,
    usize,
    (f64, f64),
)> {
    let saved = eoshape::SavedDesign::from_folder(std::path::Path::new(folder)).map_err(err)?;
    let s = &saved.settings;
    Ok((
        to_array(py, saved.grid.ny, saved.grid.nx, saved.amplitudes.clone())?,
        s.lambda,
        s.time,
        s.modes,
        s.grid,
        (s.membrane.length, s.membrane.width),
    ))
}

/// A resolution sweep; returns the rows as JSON text.
#[pyfunction]
#[pyo3(signature = (target_array, target_spec, resolutions, modes, lams, methods, time, tolerance, invert, flip_y))]
#[allow(clippy::too_many_arguments)]
fn sweep(
    py: Python<'_>,
    target_array: Option<PyReadonlyArray2<'_, f64>>,
    target_spec: Option<String>,
    resolutions: Vec<usize>,
    modes: Vec<String>,
    lams: Vec<f64>,
    methods: Vec<String>,
    time: Option<f64>,
    tolerance: f64,
    invert: bool,
    flip_y: bool,
) -> PyResult<String> {
    let target = target_from(
        target_array,
        target_spec.as_deref(),
        TargetOptions::default().invert(invert).flip_y(flip_y),
    )?;
    let settings = eoshape::SweepSettings::default()
        .resolutions(resolutions)
        .modes(
            modes
                .iter()
                .map(|s| {
                    s.parse::<Modes>().map(|m| match m {
                        Modes::Auto { .. } => Modes::Auto { tolerance },
                        fixed @ Modes::Fixed(_) => fixed,
                    })
                })
                .collect::<eoshape::Result<_>>()
                .map_err(err)?,
        )
        .lambdas(lams)
        .methods(
            methods
                .iter()
                .map(|s| s.parse::<Method>())
                .collect::<eoshape::Result<_>>()
                .map_err(err)?,
        )
        .time(time);
    let result = solve(py, || {
        settings.validate()?;
        eoshape::sweep(&target, &settings, &|| {})
    })?
    .map_err(err)?;
    report_json(&result.rows)
}

/// Sets the process-wide memory (bytes) and time (seconds) limits every later request is
/// checked against before it starts; `None` leaves each to the machine (memory) or
/// unlimited (time).
#[pyfunction]
#[pyo3(signature = (memory_bytes=None, seconds=None))]
fn set_limits(memory_bytes: Option<f64>, seconds: Option<f64>) -> PyResult<()> {
    eoshape::set_limits(
        eoshape::Limits::default()
            .memory_bytes(memory_bytes)
            .seconds(seconds),
    )
    .map_err(err)
}

/// The limits set: `(memory_bytes, seconds)`.
#[pyfunction]
fn limits() -> (Option<f64>, Option<f64>) {
    let l = eoshape::limits();
    (l.memory_bytes, l.seconds)
}

/// `eoshape._core`.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("EoshapeError", m.py().get_type::<EoshapeError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<Solved>()?;
    m.add_class::<Scene>()?;
    m.add_class::<ForwardMap>()?;
    m.add_function(wrap_pyfunction!(design, m)?)?;
    m.add_function(wrap_pyfunction!(design_sequence, m)?)?;
    m.add_function(wrap_pyfunction!(forward, m)?)?;
    m.add_function(wrap_pyfunction!(forward_series, m)?)?;
    m.add_function(wrap_pyfunction!(axisym, m)?)?;
    m.add_function(wrap_pyfunction!(stability, m)?)?;
    m.add_function(wrap_pyfunction!(read_design, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(parse_resolutions, m)?)?;
    m.add_function(wrap_pyfunction!(set_limits, m)?)?;
    m.add_function(wrap_pyfunction!(limits, m)?)?;
    Ok(())
}
