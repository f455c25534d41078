//! # eoshape
//!
//! Inverse design of electro-osmotic actuation of a pre-stretched elastic sheet lying on a
//! thin liquid film (Boyko et al., JFM, "Elastohydrodynamics of a pre-stretched finite
//! elastic sheet lubricated by a thin viscous film …").
//!
//! The linearised sheet obeys (paper eq. 2.13)
//! $$\partial_t d - \lambda\nabla^6 d + \nabla^4 d = -\partial_x f_{Fx}$$
//! on $[0,\pi]^2$ with simply supported, zero-pressure edges. A $D\times D$ grid of patches
//! each drives a uniform slip $f_{Fx} = a_i$; the closed-form double sine series (eq. 3.2)
//! is the forward model and the least-squares fit (eqs. 5.1–5.3) the inverse design, all
//! in modal-coefficient space:
//!
//! - [`basis`](ModalBasis): modes, rates $F(m,n)$, Parseval;
//! - patches: [`PatchGrid`], [`Fill`], [`Patch`], [`patch_response`];
//! - [`Target`]: images and the paper's bump with exact sine coefficients;
//! - Gram assembly by dense products, with the mode count chosen to a tolerance;
//! - [`spectral`]: the default solver — on a uniform patch grid the Gram matrix is exactly
//!   diagonal in a DCT-II × DST-II basis, so the design is $D_xD_y$ scalar problems;
//! - dense solvers for comparison: exact gauge removal ([`Method::Gauge`]), QR, ridge and
//!   the paper's eigenvalue threshold;
//! - [`design()`] and [`forward()`], rendering and all-or-nothing output folders;
//! - drives in time ([`Drive`]: steps, sinusoids, sums) with the exact modal response,
//!   the forward model at many times ([`forward_series`], grid drives by the spectral
//!   recursion) and the design of shape sequences ([`design_sequence`]);
//! - physical [`Scene`]s in SI units and their bounded design ([`design_scene`]: an
//!   active-set reduction, clarabel on the free patches, a certificate on the full QP).
//!
//! The source is laid out by the paper's layers, each using only those before it:
//! `model` (§2–3: basis, patches, fields, the aliasing of a uniform grid, the forward map,
//! drives) → `target` (images, arrays, exact sine coefficients) → `problem` (§5: Gram
//! matrices, the spectral decoupling, the spectral and weighted quadratic forms, the
//! constraints) → `solvers` (the dense family, the shared kernels, the active-set, conic,
//! face and splitting routes) → `axisym` (§6, the nonlinear axisymmetric regime) →
//! `design` (the design, scenes and their bounded design, designs in time) → `studies`
//! (sweeps, stability) → `spec` (a request in the command line's terms, which the CLI and
//! the Python module both map to settings) → `plot` (charts and pictures, the studies'
//! charts among them) → `io` (output folders, reading designs back). Below them all, `error`, `stopwatch`,
//! `vector` (slice kernels), `huge_pages`, `transform` (fast trigonometric transforms),
//! `resources` (the memory model, thread choices) and `provenance` serve every layer;
//! above them, this root re-exports the API, `settings` adds its builders, and the binary
//! (`main`, `cli`) uses only the root. No file imports a file that imports it back.
//!
//! Layers, lowest first (`<` between layers; the test `house` holds `src/` to it):
//! `error stopwatch vector huge_pages transform < resources provenance < model < target < problem < solvers < axisym < design < studies < spec < plot < io < lib < settings < main cli`
//!
//! Cargo features (all on by default through `cli`): `plot` — charts and pictures
//! (plotters, an embedded font, colour maps); `io` — the all-or-nothing output folders
//! (`write_*`), with `plot` for their pictures; `cli` — the `eoshape` binary (clap,
//! indicatif, anyhow). With `default-features = false` the library designs, reads targets,
//! arrays and design folders, and gives its reports as JSON ([`report_json`]); the Python
//! package is built that way.

#![warn(missing_docs)]
pub mod axisym;
mod design;
mod error;
mod huge_pages;
mod io;
mod model;
#[cfg(feature = "plot")]
mod plot;
mod problem;
mod provenance;
mod resources;
mod settings;
mod solvers;
mod spec;
mod stopwatch;
mod studies;
mod target;
mod transform;
mod vector;

/// What most programs need, in one `use eoshape::prelude::*;` (as Clarabel's prelude): a
/// design and its settings, targets and limits, scenes, the forward map, the error.
///
/// ```
/// use eoshape::prelude::*;
/// let d = design(&Target::Bump, &DesignSettings::default().grid(PatchGrid::square(6)))?;
/// // the paper's bump at D = 6: about 1.2 % relative L2 error
/// assert!((d.report.rel_l2_error - 1.1896e-2).abs() < 1e-5);
/// # Ok::<(), eoshape::Error>(())
/// ```
pub mod prelude {
    pub use crate::{
        design, design_scene, design_sequence, forward, forward_driven, Constraints, Design,
        DesignSettings, DesignSpec, Error, Fill, ForwardMap, ForwardSettings, Membrane, Method,
        Modes, PatchGrid, Result, Scene, SequenceSettings, SequenceSpec, Target, TargetOptions,
        Weight,
    };
}

pub use axisym::{
    solve_axisym, solve_steady, solve_transient, sweep_alpha, AxisymReport, AxisymSettings,
    AxisymSolution, Forcing, Profiles,
};
pub use design::bounded::{
    design_scene, design_scene_with, ArrayInGrid, NonlinearEstimate, SceneDesign, SceneReport,
    SceneTimeScales, Validity,
};
pub use design::electrodes::{electrodes, electrodes_csv, Electrode, Potentials};
pub use design::gate::{Calibration, GateSpec};
pub use design::scene::{
    Actuation, ArrayPlacement, ChainChoice, ElectrodeWidth, Fluid, Hardware, Layout,
    ResolutionSpec, Scaling, Scene, SceneTarget, Sheet,
};
pub use design::scene_sequence::{
    design_scene_sequence, scene_frame_times, scene_velocity, SceneFrame, SceneSequenceDesign,
    SceneSequenceReport, SceneSequenceSettings, SequenceBounds, SequenceQpReport,
};
pub use design::sensitivity::{Change, Parameter, ParameterSensitivity, Sensitivity};
pub use design::sequence::{
    design_sequence, travelling_targets, FrameReport, SequenceDesign, SequenceReport,
    SequenceSettings, SequenceTimings, MAX_FRAMES,
};
pub use design::{
    design, Design, DesignReport, DesignSettings, Modes, Resolution, Timings, RENDER_NODES_MAX,
};
/// The binary's allocator and the one-line message formatting the binary and the Python
/// module share: not library API (hidden from the docs; they may change without notice).
#[doc(hidden)]
pub use error::tidy_numbers;
pub use error::{Error, Result};
#[doc(hidden)]
pub use huge_pages::HugePages;
pub use io::folder::{refuse_inputs_inside, MANIFEST};
#[cfg(feature = "io")]
pub use io::output::{
    write_axisym, write_design, write_files, write_forward, write_scene_design,
    write_scene_sequence, write_sequence, write_series, write_series_with, write_stability,
    write_sweep, write_sweep_part,
};
pub use io::readback::{read_amplitudes, SavedDesign};
pub use io::report_json;
pub use model::actuators::{Actuators, DriveGrid, PatchSet};
pub use model::basis::{Membrane, ModalBasis};
pub use model::drive::{Drive, Sine, Steps};
pub use model::field::{Extreme, Extremes, GridField, ModalField};
pub use model::forward::{forward, forward_driven, Forward, ForwardReport, ForwardSettings, Units};
pub use model::map::ForwardMap;
pub use model::patches::{patch_response, Fill, Patch, PatchGrid};
pub use model::timeline::{
    forward_series, forward_series_with, parse_times, series_estimate, SeriesRow, TimeScales,
    TimeSeries, TimeSeriesReport,
};
#[cfg(feature = "plot")]
pub use plot::chart::{png as chart_png, svg as chart_svg, Panel, Series};
#[cfg(feature = "plot")]
pub use plot::digest::FigureData;
#[cfg(feature = "plot")]
pub use plot::pictures::{
    cross_sections_png, electrodes_png, field_png, field_png_scaled, Axes, ValueAxis,
};
#[cfg(feature = "plot")]
pub use plot::render::colour_map;
pub use problem::constraints::{parse_stuck, parse_tie, Constraints, PatchStatus};
pub use problem::quadrature::quadrature_gram;
pub use problem::spectral;
pub use problem::weights::{Weight, WeightedReport};
pub use provenance::{InputFile, Provenance};
pub use resources::{
    largest_estimate_bytes, limits, parse_bytes, parse_seconds, peak_resident_bytes, set_limits,
    Estimate, Limits,
};
pub use solvers::constrained::{
    ActiveConstraints, BoundedSettings, ConstraintReport, Route, RouteChoice, RouteDetail,
};
pub use solvers::face::FaceReport;
pub use solvers::gauge::{GaugeReport, GaugeRoute};
pub use solvers::kernels::QpStatus;
pub use solvers::qp::ActiveSetReport;
pub use solvers::solve::Method;
pub use solvers::splitting::SplittingReport;
pub use spec::{AxisymSpec, DesignSpec, ModesSpec, SequenceSpec};
pub use studies::spec::{parse_numbers, parse_resolutions, MAX_LIST};
pub use studies::stability::{
    stability, stability_with, StabilityRow, StabilitySettings, StabilityStatus, StabilityStudy,
};
pub use studies::sweep::{
    merge_parts, sweep, sweep_shard, Shard, Sweep, SweepPart, SweepRow, SweepSettings,
};
pub use target::arrays::{is_array_path, read_array, Array2};
pub use target::{PixelImage, Target, TargetOptions};
