//! A design in time for a device: frame times in seconds, the drive per electrode in the
//! hardware's unit (V/m or V) frame by frame, within the hardware's bounds.
//!
//! The scene's scaling (§2.1) makes the problem the dimensionless sequence design of
//! [`crate::design::sequence`]: frame times $t_f/t^\*$, the targets in units of
//! `target.height`, and per patch and interval the scaled slip $x^k_i = s^k_i/\sigma$ with
//! the amplitude $a^k_i = \kappa x^k_i$, $\kappa = -K\sigma/h$, as in the steady scene
//! ([`crate::design::bounded`]).
//!
//! **Bounds.** The hardware's box $\ell \le x^k_i \le u$ holds for every patch over every
//! interval. When the least-squares drive lies inside it, that drive is the answer. Otherwise
//! the bounded drive minimises the same weighted objective (the squared relative error, eq.
//! of [`crate::design::sequence`]) as a box QP in the $KD_xD_y$ unknowns. Its Hessian is
//! block diagonal over the alias classes: with $A$ the DCT-II × DST-II analysis
//! ($\hat a = Aa$, [`crate::problem::spectral`]) and $N_c$, $r_c$ the class systems,
//! $$P = \frac{2w\kappa^2}{W}(I_K\otimes A)^\top\operatorname{blockdiag}(N_c)(I_K\otimes A),
//!   \qquad q = -\frac{2w\kappa}{W}(I_K\otimes A)^\top r,$$
//! with $w = l_xl_y/4$ (Parseval) and $W = \sum_f w_f\\|t^f\\|^2$, and the constant 1. As
//! $AA^\top = \operatorname{diag}(c_js_l)$, $A^\top y = A^{-1}(c s\odot y)$: each column of
//! $P$ costs $K$ inverse transforms. The dense QP is solved by the scene's active-set
//! reduction with clarabel and certified by its Frank–Wolfe gap ([`crate::solvers::qp`])
//! up to $KD_xD_y \le 6400$ unknowns; a larger bounded request is refused in one line.
//!
//! **The gauge.** A constant along an x-row is the gauge at full fill (the sheet does not
//! feel it) and is held out of the model at any fill, as in the unbounded sequence design.
//! Each row of each interval is shifted to the least-norm member of its family within the
//! box: $c = \operatorname{clamp}(\bar x, \max_i x_i - u, \min_i x_i - \ell)$. With gaps
//! along x a row whose mean the bounds force off zero drives pitch-scale ripples the
//! sequence's error does not count; a warning says so.

use crate::stopwatch::Stopwatch;
use faer::Mat;
use rayon::prelude::*;
use serde::Serialize;

use crate::design::bounded::{validity, SceneTimeScales, SlipBox, Validity};
use crate::design::electrodes::{electrodes, electrodes_csv, number, Potentials};
use crate::design::scene::{Hardware, Scaling, Scene};
use crate::design::sequence::{
    sequence_of_drive, sequence_with_systems, SequenceDesign, SequenceReport, SequenceSettings,
};
use crate::design::{Modes, Resolution};
use crate::error::{invalid, Result};
use crate::model::aliasing::{analyse, class_norms, synthesise};
use crate::model::field::ModalField;
use crate::model::patches::PatchGrid;
use crate::problem::constraints::PatchStatus;
use crate::solvers::constrained::BoundedSettings;
use crate::solvers::constrained::DENSE_MAX;
use crate::solvers::kernels::QpStatus;
use crate::solvers::qp::{solve_bounded, ActiveSetReport, Bounds, Qp};
use crate::target::Target;
use std::fmt::Write;

/// The frames of a device's design in time.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct SceneSequenceSettings {
    /// s: the frame times $t_1 < \dots < t_K$, all positive.
    pub frame_times_s: Vec<f64>,
    /// One weight per frame (all 1 when `None`).
    pub weights: Option<Vec<f64>>,
    /// The drive repeats with period $t_K$; frames are read in the periodic steady state.
    pub periodic: bool,
}

impl Default for SceneSequenceSettings {
    fn default() -> Self {
        SceneSequenceSettings {
            frame_times_s: vec![1.0],
            weights: None,
            periodic: false,
        }
    }
}

impl SceneSequenceSettings {
    /// Frames at these times (s).
    #[must_use]
    pub fn frame_times_s(mut self, t: Vec<f64>) -> Self {
        self.frame_times_s = t;
        self
    }

    /// One weight per frame.
    #[must_use]
    pub fn weights(mut self, w: Option<Vec<f64>>) -> Self {
        self.weights = w;
        self
    }

    /// A periodic drive.
    #[must_use]
    pub fn periodic(mut self, p: bool) -> Self {
        self.periodic = p;
        self
    }
}

/// How the hardware's bounds were met.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum SequenceBounds {
    /// The least-squares drive lies inside the bounds: it is the answer.
    Inactive,
    /// The least-squares drive passes a bound: the bounded QP was solved.
    Enforced,
}

/// One frame of a device's design in time.
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct SceneFrame {
    /// s.
    pub time_s: f64,
    /// The frame's weight.
    pub weight: f64,
    /// $\\|d(t_f) - t^f\\|/\\|t^f\\|$ (null for a blank frame).
    pub rel_l2_error: Option<f64>,
    /// The same for the best steady design of this shape, unbounded: the floor a sheet
    /// that followed instantly would reach.
    pub static_rel_l2_error: Option<f64>,
    /// m: the largest deformation at the frame on the render grid.
    pub deformation_max: f64,
    /// m: the smallest.
    pub deformation_min: f64,
    /// V/m or V: the interval's (ending at this frame) extremes of the per-patch drive.
    pub per_patch_min: f64,
    /// V/m or V.
    pub per_patch_max: f64,
    /// V: the largest |V| against ground of the interval's node potentials (field hardware).
    pub voltage_peak_v: Option<f64>,
}

/// The bounded QP of a design in time (when the bounds were enforced).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct SequenceQpReport {
    /// How clarabel ended.
    pub status: QpStatus,
    /// clarabel's iterations over the rounds.
    pub iterations: u32,
    /// Unknowns (frames times patches).
    pub unknowns: usize,
    /// The active-set reduction and its certificate.
    pub active_set: ActiveSetReport,
    /// ms: building the dense Hessian.
    pub assembly_ms: f64,
    /// ms: the QP.
    pub solve_ms: f64,
}

/// The numbers a user needs from a device's design in time (`report.json`).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct SceneSequenceReport {
    /// Version, command line and input files (SHA-256) of the run.
    #[serde(flatten)]
    pub provenance: crate::provenance::Provenance,
    /// The patch grid designed.
    pub resolution: Resolution,
    /// The electrodes' width over their pitch, when they do not tile edge to edge.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fill: Option<crate::model::patches::Fill>,
    /// What the hardware drives per patch and its limits.
    pub hardware: Hardware,
    /// `V/m` or `V`: the unit of the drive.
    pub unit: &'static str,
    /// The scene's scales ($\lambda$, $t^\*$, the deformation factor).
    pub scaling: Scaling,
    /// m.
    pub target_height: f64,
    /// Frames designed.
    pub frames: usize,
    /// Whether the drive repeats.
    pub periodic: bool,
    /// s: the frame times.
    pub frame_times_s: Vec<f64>,
    /// The weighted relative L2 error over the frames of the drive written.
    pub rel_l2_error: f64,
    /// The same for the least-squares drive, which may pass the bounds.
    pub unbounded_rel_l2_error: f64,
    /// The same for per-frame steady designs (unbounded): the floor.
    pub static_rel_l2_error: f64,
    /// Whether the bounds were enforced.
    pub bounds: SequenceBounds,
    /// Patch-intervals at a bound.
    pub bounds_active: usize,
    /// Patch-intervals in the drive (patches times frames).
    pub patch_intervals: usize,
    /// V/m or V: the drive's extremes over every interval.
    pub per_patch_min: f64,
    /// V/m or V.
    pub per_patch_max: f64,
    /// V/m or V: what the least-squares drive would need at most.
    pub unbounded_per_patch_max_abs: f64,
    /// V: the largest |V| against ground of the node potentials over every interval
    /// (field hardware; each row's ground offset chosen to make it least).
    pub voltage_peak_v: Option<f64>,
    /// V: the largest max − min within one chain over every interval.
    pub voltage_span_v: Option<f64>,
    /// Zeta hardware with a gate calibration: the calibration used.
    pub gate: Option<crate::design::gate::Calibration>,
    /// V: the largest |gate voltage| over every interval.
    pub gate_peak_v: Option<f64>,
    /// The bounded QP, when it ran.
    pub qp: Option<SequenceQpReport>,
    /// Per frame: errors, deformation extremes (m), drive extremes.
    pub frame_errors: Vec<SceneFrame>,
    /// The linear model's validity at the frame of the largest deformation.
    pub validity: Validity,
    /// How fast the device can move (paper §4), in seconds.
    pub time_scales_s: SceneTimeScales,
    /// The dimensionless sequence design of the drive written (times in $t^\*$, the
    /// deformation in `target_height`).
    pub sequence: SequenceReport,
    /// What the design noticed.
    pub warnings: Vec<String>,
    /// Wall time of the design (ms).
    pub total_ms: f64,
}

/// A device's design in time.
#[derive(Clone, Debug)]
pub struct SceneSequenceDesign {
    /// The patch grid.
    pub grid: PatchGrid,
    /// What the hardware drives.
    pub hardware: Hardware,
    /// The sheet's length and width (m).
    pub extent: (f64, f64),
    /// s: when each interval's drive starts ($0, t_1, \dots, t_{K-1}$).
    pub drive_times_s: Vec<f64>,
    /// Per interval, per patch (index $qD_x + p$): the field (V/m) or zeta potential (V).
    pub per_patch: Vec<Vec<f64>>,
    /// Per interval, per patch: the bound that holds it.
    pub status: Vec<Vec<PatchStatus>>,
    /// Per interval: the node potentials (field hardware).
    pub potentials: Option<Vec<Potentials>>,
    /// Per interval, per patch: the gate voltages (V; zeta hardware with a calibration).
    pub gate_voltages: Option<Vec<Vec<f64>>>,
    /// The dimensionless design of the drive written: its frames and pictures.
    pub sequence: SequenceDesign,
    /// The numbers of the design (`report.json`).
    pub report: SceneSequenceReport,
}

impl SceneSequenceDesign {
    /// The unit of `per_patch` and `drive.csv`.
    pub fn unit(&self) -> &'static str {
        self.hardware.unit()
    }

    /// When interval $k$ (from 0) ends: frame $k + 1$'s time (s).
    fn end_s(&self, k: usize) -> f64 {
        self.report.frame_times_s[k]
    }

    /// `drive.csv`: the header `time [s],r0c0 [V/m],…` (or `[V]`), then one line per
    /// interval: its start time (s) and the per-patch drive in the amplitudes.csv layout
    /// (`r0` the top row), held until the next line's time (the last until the last frame,
    /// or repeated when periodic).
    pub fn drive_csv(&self) -> String {
        let (nx, ny) = (self.grid.nx, self.grid.ny);
        let unit = self.unit();
        let mut out = String::from("time [s]");
        for r in 0..ny {
            for c in 0..nx {
                let _ = write!(out, ",r{r}c{c} [{unit}]");
            }
        }
        out.push('\n');
        let mut buf = ryu::Buffer::new();
        for (t, v) in self.drive_times_s.iter().zip(&self.per_patch) {
            out.push_str(number(&mut buf, *t));
            for q in (0..ny).rev() {
                for p in 0..nx {
                    out.push(',');
                    out.push_str(number(&mut buf, v[q * nx + p]));
                }
            }
            out.push('\n');
        }
        out
    }

    /// `electrodes.csv`: the header `frame,t_start,t_end,id,col,row,x,y,value,unit,status`
    /// and one line per electrode and interval: the interval that ends at frame `frame`
    /// (from 1), its times (s), the electrode as in a steady design's `electrodes.csv`
    /// (centres in metres, row 1 at y = 0) and its value: the field (V/m), the zeta
    /// potential (V) or, with a gate calibration, the gate voltage (V).
    pub fn electrodes_csv(&self) -> String {
        let mut out = String::from("frame,t_start,t_end,id,col,row,x,y,value,unit,status\n");
        let mut buf = ryu::Buffer::new();
        for k in 0..self.per_patch.len() {
            let values = self
                .gate_voltages
                .as_ref()
                .map_or(&self.per_patch[k], |g| &g[k]);
            let list = electrodes(
                &self.grid,
                self.extent,
                values,
                self.unit(),
                &self.status[k],
            );
            let head = format!(
                "{},{},{},",
                k + 1,
                number(&mut buf, self.drive_times_s[k]).to_owned(),
                number(&mut buf, self.end_s(k))
            );
            for line in electrodes_csv(&list).lines().skip(1) {
                out.push_str(&head);
                out.push_str(line);
                out.push('\n');
            }
        }
        out
    }

    /// `potentials.csv` (field hardware): the header `frame,t_start,t_end,row,node,x,volts`
    /// and every interval's node potentials as in a steady design's `potentials.csv`.
    pub fn potentials_csv(&self) -> Option<String> {
        let pots = self.potentials.as_ref()?;
        let mut out = String::from("frame,t_start,t_end,row,node,x,volts\n");
        let mut buf = ryu::Buffer::new();
        for (k, p) in pots.iter().enumerate() {
            let head = format!(
                "{},{},{},",
                k + 1,
                number(&mut buf, self.drive_times_s[k]).to_owned(),
                number(&mut buf, self.end_s(k))
            );
            for line in p.csv().lines().skip(1) {
                out.push_str(&head);
                out.push_str(line);
                out.push('\n');
            }
        }
        Some(out)
    }
}

/// Refuses, in one line, what a scene asks that a design in time does not honour yet.
fn refuse_unsupported(scene: &Scene) -> Result<()> {
    let act = &scene.actuation;
    if scene.target.time.is_some() {
        return Err(invalid(
            "[target] time is a steady design's; a design in time takes --frame-times or --frame-interval (seconds)",
        ));
    }
    if scene.weight_path().is_some() {
        return Err(invalid("a design in time takes no [target] weight yet"));
    }
    if !scene.constraints()?.is_empty() {
        return Err(invalid(
            "a design in time honours the hardware's bounds only: drop the scene's neighbour_max, budgets, stuck and tied patches",
        ));
    }
    if !scene.dead_patches()?.is_empty() {
        return Err(invalid(
            "a design in time takes no dead patches yet (nor an array smaller than the sheet, whose floor outside is dead)",
        ));
    }
    if let Hardware::Zeta { field: None, .. } = act.hardware {
        return Err(invalid(
            "a design in time on zeta hardware needs the field fixed: give [actuation] field",
        ));
    }
    if act.potentials == crate::design::scene::ChainChoice::LeastPeak {
        return Err(invalid(
            "potentials = \"least-peak\" applies to a steady design; a design in time writes the least-norm chains",
        ));
    }
    Ok(())
}

/// Dimensionless velocity (membrane units per $t^\*$) of `v` m/s on `scene`.
pub fn scene_velocity(scene: &Scene, v: (f64, f64)) -> (f64, f64) {
    let s = scene.scaling();
    let k = s.t_star / s.l_star;
    (v.0 * k, v.1 * k)
}

/// The sequence design settings of `scene` for frames at `times_s`.
fn sequence_settings(scene: &Scene, settings: &SceneSequenceSettings) -> Result<SequenceSettings> {
    let scaling = scene.scaling();
    let grid = scene.layout()?.grid;
    let s = SequenceSettings {
        grid,
        modes: Modes::default(),
        lambda: scaling.lambda,
        membrane: scaling.membrane,
        frame_times: settings
            .frame_times_s
            .iter()
            .map(|t| t / scaling.t_star)
            .collect(),
        weights: settings.weights.clone(),
        periodic: settings.periodic,
        render_points: None,
    };
    s.validate()?;
    Ok(s)
}

/// The frame times (dimensionless, in $t^\*$) of `settings` on `scene`: what
/// [`crate::travelling_targets`] takes.
pub fn scene_frame_times(scene: &Scene, settings: &SceneSequenceSettings) -> Result<Vec<f64>> {
    scene.validate()?;
    Ok(sequence_settings(scene, settings)?.frame_times)
}

/// Designs the drive of `scene` in time: one target per frame (in units of
/// `target.height`), within the hardware's bounds (module docs).
#[expect(
    clippy::too_many_lines,
    reason = "the scene-in-time pipeline in report order (frames in SI, bounds, the box QP, validity, electrodes), which the report mirrors"
)]
pub fn design_scene_sequence(
    scene: &Scene,
    targets: &[Target],
    settings: &SceneSequenceSettings,
    qp_settings: &BoundedSettings,
) -> Result<SceneSequenceDesign> {
    let start = Stopwatch::start();
    scene.validate()?;
    qp_settings.validate()?;
    refuse_unsupported(scene)?;
    let scaling = scene.scaling();
    let seq = sequence_settings(scene, settings)?;
    let grid = seq.grid;
    let n = grid.len();
    let kf = seq.frame_times.len();
    let hw = SlipBox::of(&scene.actuation.hardware)?;
    let h = scene.target.height;
    let kappa = -scaling.deformation_factor * hw.sigma / h;
    if !(kappa.is_finite() && (1e-150..=1e150).contains(&kappa.abs())) {
        return Err(invalid(format!(
            "the hardware's largest slip moves the sheet by {:.3e} m per unit of response against target.height = {h:.3e} m, beyond what double precision can design",
            (scaling.deformation_factor * hw.sigma).abs()
        )));
    }
    let parts = sequence_with_systems(targets, &seq)?;
    let unbounded = parts.design;
    let unbounded_rel = unbounded.report.rel_l2_error;
    let x_unb: Vec<Vec<f64>> = (0..kf)
        .map(|k| {
            unbounded
                .drive
                .values(k)
                .iter()
                .map(|a| a / kappa)
                .collect()
        })
        .collect();
    let span = hw.hi - hw.lo;
    let slack = 1e-12 * span;
    let inside = x_unb
        .iter()
        .flatten()
        .all(|v| *v >= hw.lo - slack && *v <= hw.hi + slack);
    let unbounded_per_patch_max_abs = x_unb
        .iter()
        .flatten()
        .fold(0.0_f64, |m, v| m.max((hw.alpha * v).abs()));
    let unit = scene.actuation.hardware.unit();
    let mut warnings: Vec<String> = scene.deprecations.clone();
    let (x, qp, sequence) = if inside {
        (x_unb, None, unbounded)
    } else {
        let unknowns = kf * n;
        if unknowns > DENSE_MAX {
            return Err(invalid(format!(
                "the least-squares drive needs up to {unbounded_per_patch_max_abs:.4e} {unit} against the hardware's bounds, and a bounded design in time of {kf} frames x {n} electrodes = {unknowns} unknowns is past the dense route's {DENSE_MAX}: use fewer frames or a coarser grid"
            )));
        }
        let systems = parts.systems.ok_or_else(|| {
            invalid("the sequence design kept no class systems (an internal inconsistency)")
        })?;
        let w = seq.membrane.parseval();
        let clock = Stopwatch::start();
        let (p, q) = assemble(
            &grid,
            &systems,
            2.0 * w * kappa * kappa / parts.total_norm,
            -2.0 * w * kappa / parts.total_norm,
        );
        let assembly_ms = clock.ms();
        let start_x: Vec<f64> = x_unb
            .iter()
            .flatten()
            .map(|v| v.clamp(hw.lo, hw.hi))
            .collect();
        let clock = Stopwatch::start();
        let sol = solve_bounded(
            &Qp {
                p: &p,
                q: &q,
                constant: 1.0,
                bounds: Bounds::Box {
                    lo: hw.lo,
                    hi: hw.hi,
                },
                gap_rel: qp_settings.gap_rel,
                floor: unbounded_rel * unbounded_rel,
                start: Some(&start_x),
            },
            qp_settings.active_set,
        )?;
        let solve_ms = clock.ms();
        drop(p);
        let status = QpStatus::from_clarabel(sol.status)?;
        if status == QpStatus::AlmostSolved {
            warnings.push("the QP was solved only to clarabel's reduced tolerances".into());
        }
        let certified = qp_settings.gap_rel * sol.active_set.objective;
        let worth = crate::solvers::constrained::GAP_WORTH_A_LINE * sol.active_set.objective;
        if sol.active_set.optimality_gap > certified.max(worth) {
            warnings.push(format!(
                "the bounded drive is certified optimal only to {:.1e} in the squared relative error (asked {certified:.1e})",
                sol.active_set.optimality_gap
            ));
        }
        let mut x: Vec<Vec<f64>> = sol.x.chunks(n).map(<[f64]>::to_vec).collect();
        let off = least_norm_rows(&grid, &mut x, (hw.lo, hw.hi));
        if !grid.gauge_exact() && off > 1e-9 * span {
            warnings.push(format!(
                "the bounds hold some x-rows off zero mean (up to {:.3e} {unit}): with gaps along x such a row drives pitch-scale ripples the sequence's error does not count",
                off * hw.alpha.abs()
            ));
        }
        let ahat: Vec<Vec<f64>> = x
            .iter()
            .map(|xk| {
                let a: Vec<f64> = xk.iter().map(|v| kappa * v).collect();
                analyse(&grid, &a)
            })
            .collect();
        let fixed = SequenceSettings {
            modes: Modes::Fixed(unbounded.report.modes),
            ..seq.clone()
        };
        let bounded = sequence_of_drive(targets, &fixed, &ahat)?;
        let report = SequenceQpReport {
            status,
            iterations: sol.iterations,
            unknowns,
            active_set: sol.active_set,
            assembly_ms,
            solve_ms,
        };
        (x, Some(report), bounded)
    };
    let tol = 1e-6 * span;
    let status: Vec<Vec<PatchStatus>> = x
        .iter()
        .map(|xk| {
            xk.iter()
                .map(|v| {
                    if qp.is_some() && (v - hw.lo).abs() <= tol {
                        PatchStatus::Lower
                    } else if qp.is_some() && (hw.hi - v).abs() <= tol {
                        PatchStatus::Upper
                    } else {
                        PatchStatus::Free
                    }
                })
                .collect()
        })
        .collect();
    let bounds_active = status
        .iter()
        .flatten()
        .filter(|s| **s != PatchStatus::Free)
        .count();
    let per_patch: Vec<Vec<f64>> = x
        .iter()
        .map(|xk| xk.iter().map(|v| hw.alpha * v).collect())
        .collect();
    let extent = (scene.sheet.length, scene.sheet.width);
    let potentials = match scene.actuation.hardware {
        Hardware::Field { .. } => Some(
            per_patch
                .iter()
                .map(|f| Potentials::new(&grid, extent.0 / grid.nx as f64, f))
                .collect::<Vec<_>>(),
        ),
        Hardware::Zeta { .. } => None,
    };
    let gate = scene.gate_calibration()?;
    let gate_voltages = match &gate {
        Some(cal) => Some(
            per_patch
                .iter()
                .map(|zk| {
                    zk.iter()
                        .map(|z| cal.gate(*z))
                        .collect::<Result<Vec<f64>>>()
                })
                .collect::<Result<Vec<_>>>()?,
        ),
        None => None,
    };
    let extremes = |v: &[f64]| {
        v.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                (a.min(*x), b.max(*x))
            })
    };
    let r = &sequence.report;
    let frame_errors: Vec<SceneFrame> = r
        .frame_errors
        .iter()
        .enumerate()
        .map(|(f, fr)| {
            let (lo, hi) = extremes(&per_patch[f]);
            // the deformation in metres is h times the dimensionless one
            let (dmin, dmax) = if h > 0.0 {
                (h * fr.min, h * fr.max)
            } else {
                (h * fr.max, h * fr.min)
            };
            SceneFrame {
                time_s: settings.frame_times_s[f],
                weight: fr.weight,
                rel_l2_error: fr.rel_l2_error,
                static_rel_l2_error: fr.static_rel_l2_error,
                deformation_max: dmax,
                deformation_min: dmin,
                per_patch_min: lo,
                per_patch_max: hi,
                voltage_peak_v: potentials.as_ref().map(|p| p[f].peak),
            }
        })
        .collect();
    // the linear model's validity where the sheet moves most
    let m = |f: usize| {
        let fe = &frame_errors[f];
        fe.deformation_max.abs().max(fe.deformation_min.abs())
    };
    let widest = (0..kf).max_by(|a, b| m(*a).total_cmp(&m(*b))).unwrap_or(0);
    let frame = &sequence.frames[widest];
    let metres = ModalField {
        membrane: frame.membrane,
        coeffs: {
            let mut c = frame.coeffs.clone();
            c *= faer::Scale(h);
            c
        },
    };
    let validity = validity(&scaling, &metres, m(widest), sequence.rendered[widest].nx);
    warnings.extend(validity.warnings.iter().map(|w| {
        format!(
            "at t = {:.4e} s (the frame that moves most): {w}",
            settings.frame_times_s[widest]
        )
    }));
    // the dimensionless design's warnings speak in t*: say the lag in seconds
    let time_scales_s = SceneTimeScales::of(&scaling, &grid);
    let shortest_s = r.shortest_interval * scaling.t_star;
    if r.held_rel_l2_error > 1.5 * r.static_rel_l2_error
        && r.held_rel_l2_error > r.static_rel_l2_error + 0.02
    {
        warnings.push(format!(
            "at this frame rate the sheet lags: holding each frame's steady design over its interval would miss by {:.3} (the static floor is {:.3}); the drive written reaches {:.3}. The broadest mode settles in {:.3e} s and frames are {shortest_s:.3e} s apart",
            r.held_rel_l2_error, r.static_rel_l2_error, r.rel_l2_error, time_scales_s.slowest_s
        ));
    }
    warnings.extend(
        r.warnings
            .iter()
            .filter(|w| w.contains("not determined"))
            .cloned(),
    );
    if r.rel_l2_error >= 0.9 {
        warnings.push(format!(
            "rel_l2_error = {:.3}: the frames are essentially out of reach of this device within its bounds at this frame rate",
            r.rel_l2_error
        ));
    }
    let (lo_all, hi_all) = extremes(&per_patch.concat());
    let fold_max = |it: &mut dyn Iterator<Item = f64>| it.fold(0.0_f64, f64::max);
    let report = SceneSequenceReport {
        provenance: crate::provenance::Provenance::default(),
        resolution: Resolution(grid),
        fill: (!grid.fill.is_full()).then_some(grid.fill),
        hardware: scene.actuation.hardware,
        unit,
        scaling,
        target_height: h,
        frames: kf,
        periodic: settings.periodic,
        frame_times_s: settings.frame_times_s.clone(),
        rel_l2_error: r.rel_l2_error,
        unbounded_rel_l2_error: unbounded_rel,
        static_rel_l2_error: r.static_rel_l2_error,
        bounds: if qp.is_some() {
            SequenceBounds::Enforced
        } else {
            SequenceBounds::Inactive
        },
        bounds_active,
        patch_intervals: kf * n,
        per_patch_min: lo_all,
        per_patch_max: hi_all,
        unbounded_per_patch_max_abs,
        voltage_peak_v: potentials
            .as_ref()
            .map(|p| fold_max(&mut p.iter().map(|c| c.peak))),
        voltage_span_v: potentials
            .as_ref()
            .map(|p| fold_max(&mut p.iter().map(|c| c.span))),
        gate_peak_v: gate_voltages
            .as_ref()
            .map(|g| fold_max(&mut g.iter().flatten().map(|v| v.abs()))),
        gate,
        qp,
        frame_errors,
        validity,
        time_scales_s,
        sequence: r.clone(),
        warnings,
        total_ms: start.ms(),
    };
    let mut drive_times_s = vec![0.0];
    drive_times_s.extend_from_slice(&settings.frame_times_s[..kf - 1]);
    Ok(SceneSequenceDesign {
        grid,
        hardware: scene.actuation.hardware,
        extent,
        drive_times_s,
        per_patch,
        status,
        potentials,
        gate_voltages,
        sequence,
        report,
    })
}

/// The dense $P$ and $q$ of the bounded design in time (module docs): $P$ scaled by `sp`,
/// $q$ by `sq`, over the unknowns $x^k_i$ at $kD_xD_y + i$.
fn assemble(
    grid: &PatchGrid,
    sys: &crate::design::sequence::ClassSystems,
    sp: f64,
    sq: f64,
) -> (Mat<f64>, Vec<f64>) {
    let n = grid.len();
    let kf = sys.frames;
    let norms = class_norms(grid);
    // A^T y = synthesise(c s (.) y)
    let at = |y: &[f64]| -> Vec<f64> {
        let z: Vec<f64> = y.iter().zip(&norms).map(|(a, b)| a * b).collect();
        synthesise(grid, &z)
    };
    let a_cols: Vec<Vec<f64>> = (0..n)
        .into_par_iter()
        .map(|p| {
            let mut e = vec![0.0; n];
            e[p] = 1.0;
            analyse(grid, &e)
        })
        .collect();
    let cols: Vec<Vec<f64>> = (0..kf * n)
        .into_par_iter()
        .map(|col| {
            let (kk, p) = (col / n, col % n);
            let ap = &a_cols[p];
            let mut out = Vec::with_capacity(kf * n);
            let mut z = vec![0.0; n];
            for k in 0..kf {
                for (c, zc) in z.iter_mut().enumerate() {
                    *zc = sys.n[c * kf * kf + k * kf + kk] * ap[c];
                }
                out.extend(at(&z).into_iter().map(|v| sp * v));
            }
            out
        })
        .collect();
    let p = Mat::from_fn(kf * n, kf * n, |r, c| cols[c][r]);
    let mut q = Vec::with_capacity(kf * n);
    for k in 0..kf {
        let rk: Vec<f64> = (0..n).map(|c| sys.r[c * kf + k]).collect();
        q.extend(at(&rk).into_iter().map(|v| sq * v));
    }
    (p, q)
}

/// Shifts each x-row of each interval to the least-norm member of its gauge family within
/// `[lo, hi]` (module docs); returns the largest |row mean| left.
fn least_norm_rows(grid: &PatchGrid, x: &mut [Vec<f64>], (lo, hi): (f64, f64)) -> f64 {
    let mut off = 0.0_f64;
    for xk in x.iter_mut() {
        for row in xk.chunks_mut(grid.nx) {
            let mean = row.iter().sum::<f64>() / row.len() as f64;
            let (min, max) = row
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(*v), b.max(*v))
                });
            let c = mean.clamp(max - hi, (min - lo).max(max - hi));
            for v in row.iter_mut() {
                *v = (*v - c).clamp(lo, hi);
            }
            off = off.max((mean - c).abs());
        }
    }
    off
}

#[cfg(test)]
mod tests {
    use super::*;

    /// $A^\top y$ from the inverse transform equals the dense transpose of the analysis.
    #[test]
    fn the_transpose_of_the_analysis_is_the_scaled_inverse() {
        for grid in [PatchGrid::square(4), PatchGrid::new(5, 3)] {
            let n = grid.len();
            let a: Vec<Vec<f64>> = (0..n)
                .map(|p| {
                    let mut e = vec![0.0; n];
                    e[p] = 1.0;
                    analyse(&grid, &e)
                })
                .collect();
            let norms = class_norms(&grid);
            let y: Vec<f64> = (0..n).map(|i| ((i * 7 + 3) % 11) as f64 - 5.0).collect();
            let z: Vec<f64> = y.iter().zip(&norms).map(|(a, b)| a * b).collect();
            let fast = synthesise(&grid, &z);
            for (p, ap) in a.iter().enumerate() {
                let dense: f64 = ap.iter().zip(&y).map(|(u, v)| u * v).sum();
                assert!(
                    (dense - fast[p]).abs() <= 1e-12 * (1.0 + dense.abs()),
                    "{p}: {dense} vs {}",
                    fast[p]
                );
            }
        }
    }

    #[test]
    fn the_row_shift_is_least_norm_within_the_box() {
        let grid = PatchGrid::new(4, 1);
        // mean 0.5; the box [-1, 1] allows c in [0.9 - 1, -0.1 + 1] = [-0.1, 0.9]
        let mut x = vec![vec![0.9, 0.6, 0.6, -0.1]];
        let off = least_norm_rows(&grid, &mut x, (-1.0, 1.0));
        let mean: f64 = x[0].iter().sum::<f64>() / 4.0;
        assert!(mean.abs() < 1e-15 && off < 1e-15);
        // a row spanning the whole box: no shift is admissible, the mean 0.5 stays
        let mut x = vec![vec![1.0, 1.0, 1.0, -1.0]];
        let off = least_norm_rows(&grid, &mut x, (-1.0, 1.0));
        assert_eq!(x[0], vec![1.0, 1.0, 1.0, -1.0]);
        assert!((off - 0.5).abs() < 1e-15);
    }
}
