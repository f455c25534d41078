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
//! - patches: [`PatchGrid`], [`Patch`], [`patch_response`];
//! - [`Target`]: images and the paper's bump with exact sine coefficients;
//! - Gram assembly by dense products, with the mode count chosen to a tolerance;
//! - [`spectral`]: the default solver — on a uniform patch grid the Gram matrix is exactly
//!   diagonal in a DCT-II × DST-II basis, so the design is $D_xD_y$ scalar problems;
//! - dense solvers for comparison: exact gauge removal ([`Method::Gauge`]), QR, ridge and
//!   the paper's eigenvalue threshold;
//! - [`design`] and [`forward`], rendering and all-or-nothing output folders;
//! - drives in time ([`Drive`]: steps, sinusoids, sums) with the exact modal response,
//!   the forward model at many times ([`forward_series`], grid drives by the spectral
//!   recursion) and the design of shape sequences ([`design_sequence`]);
//! - physical [`Scene`]s in SI units and their bounded design ([`design_scene`]: an
//!   active-set reduction, clarabel on the free patches, a certificate on the full QP).

mod active_set;
mod arrays;
pub mod axisym;
mod basis;
mod bounded;
mod chart;
mod constrained;
mod constraints;
mod design;
mod drive;
mod error;
mod field;
mod forward;
mod gram;
mod huge_pages;
mod methods;
mod operator;
mod output;
mod patches;
mod pictures;
mod provenance;
mod qp;
mod quadrature;
mod readback;
mod render;
mod resources;
mod scene;
mod sequence;
mod solve;
mod spec;
pub mod spectral;
mod splitting;
mod stability;
mod sweep;
mod target;
mod timeline;
mod transform;
mod weights;

pub use arrays::{is_array_path, read_array, Array2};
pub use axisym::{
    solve_steady, solve_transient, sweep_alpha, AxisymReport, AxisymSettings, AxisymSolution,
    Forcing, Profiles,
};
pub use basis::{Membrane, ModalBasis};
pub use bounded::{
    design_scene, design_scene_with, BoundedSettings, NonlinearEstimate, SceneDesign, SceneReport,
    SceneTimeScales, Validity,
};
pub use chart::{png as chart_png, svg as chart_svg, Panel, Series};
pub use constrained::{ActiveConstraints, ConstraintReport, QpStatus, Route, RouteChoice};
pub use constraints::{parse_stuck, parse_tie, Constraints};
pub use design::{design, Design, DesignReport, DesignSettings, Modes, Resolution, Timings};
pub use drive::{Drive, Sine, Steps};
pub use error::{tidy_numbers, Error, Result};
pub use field::{GridField, ModalField};
pub use forward::{forward, forward_driven, Forward, ForwardReport, ForwardSettings, PatchSet};
pub use huge_pages::HugePages;
pub use output::{
    write_axisym, write_design, write_files, write_forward, write_scene_design, write_sequence,
    write_series, write_stability, write_sweep, write_sweep_part,
};
pub use patches::{patch_response, Patch, PatchGrid};
pub use pictures::{cross_sections_png, field_png};
pub use provenance::{InputFile, Provenance};
pub use qp::ActiveSetReport;
pub use quadrature::quadrature_gram;
pub use readback::{read_amplitudes, SavedDesign};
pub use render::colour_map;
pub use scene::{Actuation, Fluid, Hardware, ResolutionSpec, Scaling, Scene, SceneTarget, Sheet};
pub use sequence::{
    design_sequence, travelling_targets, FrameReport, SequenceDesign, SequenceReport,
    SequenceSettings, SequenceTimings,
};
pub use solve::Method;
pub use spec::{parse_numbers, parse_resolutions};
pub use splitting::SplittingReport;
pub use stability::{stability, stability_with, StabilityRow, StabilitySettings, StabilityStudy};
pub use sweep::{
    merge_parts, sweep, sweep_shard, Shard, Sweep, SweepPart, SweepRow, SweepSettings,
};
pub use target::{Target, TargetOptions};
pub use timeline::{
    forward_series, parse_times, Actuators, DriveGrid, SeriesRow, TimeScales, TimeSeries,
    TimeSeriesReport,
};
pub use weights::{Weight, WeightedReport};
