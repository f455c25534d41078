//! Design in time: the drive whose deformation at $K$ frame times best fits $K$ targets.
//!
//! Frames at $0 < t_1 < \dots < t_K$; the drive is piecewise constant per patch, $a^{k}$
//! on $[t_{k-1}, t_k)$ with $t_0 = 0$ and the last value held — or, `periodic`, repeated
//! with the period $P = t_K$ and read in its periodic steady state. With the aliasing of
//! [`crate::problem::spectral`], mode $(m,n)$ at frame $f$ is
//! $$d_{mn}(t_f) = \kappa_{mn}\sum_k G_{fk}(F_{mn})\\,\hat a^{k}\_{j(m)l(n)},\qquad
//!   G_{fk} = g_k\prod_{i=k+1}^{f}q_i\ (k\le f),\quad 0\ (k > f),$$
//! where $q_i = e^{-F\Delta_i}$, $g_k = 1 - q_k$, $\Delta_i = t_i - t_{i-1}$ and $\kappa$ is
//! the steady response (the transient of [`crate::model::drive`] summed over the intervals). In
//! the periodic steady state every earlier period adds a geometric series:
//! $$H_{fk} = \frac{g_k}{1 - e^{-FP}}\begin{cases}\prod_{i=k+1}^{f}q_i & k\le f,\\\\
//!   \prod_{i=k+1}^{K}q_i\prod_{i=1}^{f}q_i & k > f.\end{cases}$$
//! The weighted objective $\sum_f w_f\\|d(t_f) - t^{f}\\|^2$ (Parseval) splits over the alias
//! classes, as the steady design does, into $D_xD_y$ least-squares problems of $K$ unknowns
//! each,
//! $$\Big(\sum_{\text{class}}\kappa^2 G^\top W G\Big)\hat a_{jl} =
//!   \sum_{\text{class}}\kappa\\,G^\top W t_{mn},$$
//! solved by Cholesky (an eigen-decomposition with a threshold where a class is singular,
//! e.g. behind a frame of weight 0). The gauge class $j = 0$ stays 0.
//!
//! Each frame's error is reported beside the *static* error: that of the best steady
//! design of the same shape, what an instantly following sheet would reach. A frame far
//! above its static error is one the sheet cannot follow at that frame rate.

use crate::stopwatch::Stopwatch;
use faer::linalg::solvers::Solve;
use faer::{Mat, Side};
use rayon::prelude::*;
use serde::Serialize;

use crate::design::{Modes, Resolution};
use crate::error::{invalid, Error, Result};
use crate::model::actuators::DriveGrid;
use crate::model::aliasing::{synthesise, Kappa};
use crate::model::basis::{validate_lambda_time, Membrane, ModalBasis};
use crate::model::drive::validate_times;
use crate::model::field::{GridField, ModalField};
use crate::model::patches::PatchGrid;
use crate::model::timeline::TimeScales;
use crate::target::{CoefficientTable, ColumnReader, Target};

/// Settings of a sequence design.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct SequenceSettings {
    /// The patch grid.
    pub grid: PatchGrid,
    /// How many modes the problem keeps.
    pub modes: Modes,
    /// $\lambda$, the bending-to-tension ratio.
    pub lambda: f64,
    /// The membrane's sides.
    pub membrane: Membrane,
    /// $t_1 < \dots < t_K$, all positive.
    pub frame_times: Vec<f64>,
    /// One weight per frame (all 1 when `None`).
    pub weights: Option<Vec<f64>>,
    /// The drive repeats with period $t_K$; frames are read in the periodic steady state.
    pub periodic: bool,
    /// Render-grid nodes per side; `None` picks $\max(257, 4D+1)$.
    pub render_points: Option<usize>,
}

impl Default for SequenceSettings {
    fn default() -> Self {
        SequenceSettings {
            grid: PatchGrid::square(28),
            modes: Modes::default(),
            lambda: 0.0,
            membrane: Membrane::default(),
            frame_times: vec![1.0],
            weights: None,
            periodic: false,
            render_points: None,
        }
    }
}

/// Most frames a sequence design takes.
pub const MAX_FRAMES: usize = 1024;

impl SequenceSettings {
    /// Checks every setting; each failure is one clear message.
    pub fn validate(&self) -> Result<()> {
        self.grid.validate()?;
        self.membrane.validate()?;
        validate_lambda_time(self.lambda, None)?;
        validate_times(&self.frame_times, "frame times")?;
        if self.frame_times[0] <= 0.0 {
            return Err(invalid(
                "frame times must be positive: at t = 0 no patch has moved the sheet",
            ));
        }
        let k = self.frame_times.len();
        if k > MAX_FRAMES {
            return Err(invalid(format!("{k} frames; at most {MAX_FRAMES}")));
        }
        if let Some(w) = &self.weights {
            if w.len() != k {
                return Err(invalid(format!("{} frame weights for {k} frames", w.len())));
            }
            if w.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err(invalid("frame weights must be finite and non-negative"));
            }
            if !w.iter().any(|v| *v > 0.0) {
                return Err(invalid("at least one frame weight must be positive"));
            }
        }
        let dmax = self.grid.nx.max(self.grid.ny);
        match self.modes {
            Modes::Fixed(m) if m < dmax => {
                return Err(invalid(format!(
                    "modes ({m}) must be at least the resolution ({dmax})"
                )))
            }
            Modes::Auto { tolerance } if !(tolerance > 0.0 && tolerance < 1.0) => {
                return Err(invalid(format!(
                    "mode tolerance must lie in (0, 1) (got {tolerance})"
                )))
            }
            _ => {}
        }
        if self.render_points.is_some_and(|n| n < 2) {
            return Err(invalid("the render grid needs at least 2 points per side"));
        }
        Ok(())
    }

    fn render_nodes(&self) -> usize {
        self.render_points
            .unwrap_or_else(|| crate::design::default_render_nodes(self.grid))
    }

    fn weight(&self, f: usize) -> f64 {
        self.weights.as_ref().map_or(1.0, |w| w[f])
    }
}

/// One frame's numbers.
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct FrameReport {
    /// The frame's time.
    pub time: f64,
    /// The frame's weight in the objective.
    pub weight: f64,
    /// $\\|d(t_f) - t^f\\|$.
    pub l2_error: f64,
    /// $\\|d(t_f) - t^f\\|/\\|t^f\\|$ (null for a blank frame).
    pub rel_l2_error: Option<f64>,
    /// The same for the best steady design of this frame's shape (what a sheet that
    /// followed instantly would reach).
    pub static_rel_l2_error: Option<f64>,
    /// The same when each frame's steady design is held over its interval.
    pub held_rel_l2_error: Option<f64>,
    /// Largest achieved deformation of the frame, on its modal series.
    pub max: f64,
    /// Smallest deformation of the frame, on its modal series.
    pub min: f64,
}

/// Wall-clock milliseconds per stage.
#[derive(Clone, Debug, Default, Serialize)]
#[non_exhaustive]
pub struct SequenceTimings {
    /// Target transforms.
    pub targets: f64,
    /// Class sums, solves and errors (all mode counts tried).
    pub solve: f64,
    /// Amplitudes (inverse transforms) and render grids.
    pub evaluate: f64,
    /// The whole design (ms).
    pub total: f64,
}

/// The numbers a user needs from a sequence design (`report.json`).
#[derive(Clone, Debug, Serialize)]
#[non_exhaustive]
pub struct SequenceReport {
    /// Version, command line and input files (SHA-256) of the run.
    #[serde(flatten)]
    pub provenance: crate::provenance::Provenance,
    /// The patch grid designed.
    pub resolution: Resolution,
    /// Frames designed.
    pub frames: usize,
    /// Whether the drive repeats (the last frame leads back to the first).
    pub periodic: bool,
    /// $\lambda$ of the design.
    pub lambda: f64,
    /// Modes of the problem.
    pub modes: usize,
    /// Whether the mode count was chosen automatically.
    pub modes_auto: bool,
    /// The tolerance of the automatic mode choice.
    pub mode_tolerance: Option<f64>,
    /// `auto`: relative change of `rel_l2_error` from $M/2$ to $M$.
    pub error_change: Option<f64>,
    /// $\big(\sum_f w_f\\|d(t_f) - t^f\\|^2 / \sum_f w_f\\|t^f\\|^2\big)^{1/2}$.
    pub rel_l2_error: f64,
    /// The same for per-frame steady designs (the floor a following sheet would reach).
    pub static_rel_l2_error: f64,
    /// Per frame: its error and extremes.
    pub frame_errors: Vec<FrameReport>,
    /// Smallest drive value over all frames.
    pub amplitude_min: f64,
    /// Largest drive value over all frames.
    pub amplitude_max: f64,
    /// The error when each frame's steady design is simply held over its interval (the
    /// naive drive): how far the sheet lags a drive that does not anticipate.
    pub held_rel_l2_error: f64,
    /// Largest $|a|$ of the per-frame steady designs.
    pub static_amplitude_max: f64,
    /// How much harder the drive pushes than holding the shapes needs: the largest, over
    /// the alias classes that carry at least $10^{-6}$ of the held drive's energy, of
    /// $\max_k|\hat a^k| / \max_f|\hat a^f_{\text{static}}|$. A sheet that follows a sequence
    /// only by overshooting is one that bounded hardware will slow down.
    pub drive_overshoot: f64,
    /// Unknowns determined, of `unknowns` = $K(D_x - 1)D_y$.
    pub rank: usize,
    /// Unknowns of the least-squares problem (patches times frames).
    pub unknowns: usize,
    /// Ratio of the largest to the smallest Cholesky pivot squared over all classes (in
    /// the orthonormal amplitude basis): an estimate of the condition.
    pub condition_estimate: Option<f64>,
    /// How fast the sheet follows (paper §4), in model time.
    pub time_scales: TimeScales,
    /// The shortest time between frames.
    pub shortest_interval: f64,
    /// What the design noticed.
    pub warnings: Vec<String>,
    /// Where the time went (ms).
    pub timings_ms: SequenceTimings,
}

/// A finished sequence design.
#[derive(Clone, Debug)]
pub struct SequenceDesign {
    /// Each patch's drive over time (`drive.csv`).
    pub drive: DriveGrid,
    /// The achieved deformation at each frame.
    pub frames: Vec<ModalField>,
    /// The same on the render grid.
    pub rendered: Vec<GridField>,
    /// The numbers of the design (`report.json`).
    pub report: SequenceReport,
}

/// The response matrix $G$ (or $H$, periodic) of one mode into `g` ($K\times K$,
/// row-major, `g[f * K + k]`), from $q_i$ and $g_i$ per interval.
fn response_matrix(q: &[f64], gk: &[f64], periodic: bool, one_minus_qp: f64, g: &mut [f64]) {
    let k = q.len();
    g.fill(0.0);
    for c in 0..k {
        let mut e = gk[c];
        for f in c..k {
            g[f * k + c] = e;
            if f + 1 < k {
                e *= q[f + 1];
            }
        }
        if periodic {
            // e now holds g_c prod_{i=c+1}^{K} q_i (after the last multiply was skipped)
            let mut wrap = gk[c] * q[c + 1..].iter().product::<f64>();
            for f in 0..c {
                wrap *= q[f];
                g[f * k + c] = wrap;
            }
        }
    }
    if periodic {
        let s = 1.0 / one_minus_qp;
        for v in g.iter_mut() {
            *v *= s;
        }
    }
}

/// What one solve at $M$ modes gives.
struct Solved {
    modes: usize,
    /// $\hat a^k$, $K$ vectors over the classes.
    ahat: Vec<Vec<f64>>,
    /// Per frame: $\sum r^2$ over the modes, $\sum t^2$ over the modes, the static $\sum r^2$.
    resid: Vec<f64>,
    t_sq: Vec<f64>,
    static_resid: Vec<f64>,
    frames: Vec<Mat<f64>>,
    rank: usize,
    pivots: (f64, f64),
    /// Per frame, the static design's $\hat a$.
    static_ahat: Vec<Vec<f64>>,
    /// Per frame: $\sum r^2$ of the static designs held frame by frame.
    held_resid: Vec<f64>,
    /// The largest per-class overshoot (report docs).
    overshoot: f64,
    /// The class systems, when asked for ([`ClassSystems`]).
    systems: Option<ClassSystems>,
}

/// The normal equations of every alias class, $N_{jl} = \sum_{\text{class}}\kappa^2
/// G^\top WG$ ($K\times K$, both triangles, row-major) and $r_{jl} = \sum_{\text{class}}
/// \kappa\,G^\top Wt$, at class index $(l-1)D_x + j$, over the $M$ modes of the solve:
/// the weighted squared error over those modes is
/// $\sum_{jl}(\hat a^\top N\hat a - 2r^\top\hat a) + \sum_f w_f\sum t_f^2$. The class
/// $j = 0$ holds zeros (it is held at zero: the gauge at full fill).
#[derive(Clone, Debug, Default)]
pub(crate) struct ClassSystems {
    /// Frames $K$.
    pub frames: usize,
    /// $N$ of every class, `n[c * K * K + a * K + b]`.
    pub n: Vec<f64>,
    /// $r$ of every class, `r[c * K + a]`.
    pub r: Vec<f64>,
}

/// Per alias row $l$ of classes: the sums, the solves and the errors.
struct RowOut {
    l: usize,
    ahat: Vec<f64>, // dx * K, [j][k]
    resid: Vec<f64>,
    t_sq: Vec<f64>,
    static_resid: Vec<f64>,
    cols: Vec<(usize, Vec<f64>)>, // (n, K * M)
    rank: usize,
    pivots: (f64, f64),
    static_ahat: Vec<f64>, // dx * K, [j][f]
    held_resid: Vec<f64>,
    /// Per class: $c_js_l\max_f|\hat a_s^f|^2$ and $\max_k|\hat a^k| / \max_f|\hat a_s^f|$.
    overshoot: Vec<(f64, f64)>,
    /// With `keep_systems`: this row's $N$ (`dx * K * K`) and $r$ (`dx * K`).
    systems: Option<(Vec<f64>, Vec<f64>)>,
}

/// How [`solve_at`] is run: the least-squares drive, or a given one evaluated (`fixed`:
/// $\hat a^k$ per frame, at `(l - 1) D_x + j`); `keep_systems` keeps the class systems.
#[derive(Clone, Copy, Default)]
struct SolveMode<'a> {
    fixed: Option<&'a [Vec<f64>]>,
    keep_systems: bool,
}

#[expect(
    clippy::too_many_lines,
    reason = "the per-class solve of a sequence: its systems, their solve or a given drive's evaluation, and the overshoot, over one class loop"
)]
fn solve_at(
    settings: &SequenceSettings,
    readers: &[ColumnReader<'_>],
    m: usize,
    how: SolveMode<'_>,
) -> Solved {
    let grid = settings.grid;
    let (dx, dy) = (grid.nx, grid.ny);
    let kf = settings.frame_times.len();
    let basis = ModalBasis::square(settings.membrane, m, settings.lambda, None);
    let kap = Kappa::new(&grid, &basis);
    let w: Vec<f64> = (0..kf).map(|f| settings.weight(f)).collect();
    let deltas: Vec<f64> = (0..kf)
        .map(|k| {
            settings.frame_times[k]
                - if k == 0 {
                    0.0
                } else {
                    settings.frame_times[k - 1]
                }
        })
        .collect();
    // distinct intervals (within the rounding of the times), so a uniform sequence costs
    // one exponential per mode
    let tmax = settings.frame_times[kf - 1];
    let mut distinct: Vec<f64> = vec![];
    let which: Vec<usize> = deltas
        .iter()
        .map(|d| {
            if let Some(i) = distinct
                .iter()
                .position(|e| (e - d).abs() <= 8.0 * f64::EPSILON * tmax)
            {
                i
            } else {
                distinct.push(*d);
                distinct.len() - 1
            }
        })
        .collect();
    let periodic = settings.periodic;
    let shortest = deltas.iter().copied().fold(f64::INFINITY, f64::min);
    // the columns of each alias row l, and those no patch reaches
    let mut by_row: Vec<Vec<usize>> = vec![vec![]; dy + 1];
    for n in 0..m {
        match kap.class_y[n] {
            Some((l, _)) => by_row[l].push(n),
            None => by_row[0].push(n),
        }
    }
    let out: Vec<RowOut> = (0..=dy)
        .into_par_iter()
        .map(|l| {
            let cols = &by_row[l];
            let mut ro = RowOut {
                l,
                ahat: vec![0.0; dx * kf],
                resid: vec![0.0; kf],
                t_sq: vec![0.0; kf],
                static_resid: vec![0.0; kf],
                cols: vec![],
                rank: 0,
                pivots: (f64::INFINITY, 0.0),
                static_ahat: vec![0.0; dx * kf],
                held_resid: vec![0.0; kf],
                overshoot: vec![],
                systems: None,
            };
            // the targets of these columns, frame by frame: [c][f][m]
            let mut tcols = vec![0.0; cols.len() * kf * m];
            for (ci, &n) in cols.iter().enumerate() {
                for (f, r) in readers.iter().enumerate() {
                    let dst = &mut tcols[(ci * kf + f) * m..(ci * kf + f + 1) * m];
                    r.column(n, dst);
                    ro.t_sq[f] += crate::problem::spectral::sum_sq(dst);
                }
            }
            let mut kcols = vec![0.0; cols.len() * m];
            let mut live = vec![false; cols.len()];
            for (ci, &n) in cols.iter().enumerate() {
                live[ci] = kap.column(n, &mut kcols[ci * m..(ci + 1) * m]).is_some();
            }
            let mut rcols = vec![0.0; cols.len() * m];
            for (ci, &n) in cols.iter().enumerate() {
                kap.rates(n, &mut rcols[ci * m..(ci + 1) * m]);
            }
            let reachable = |ci: usize, mi: usize| -> Option<usize> {
                if l == 0 || !live[ci] {
                    return None;
                }
                match kap.class_x[mi] {
                    Some((j, _)) if j > 0 && kcols[ci * m + mi] != 0.0 => Some(j),
                    _ => None,
                }
            };
            let mut q = vec![0.0; kf];
            let mut gk = vec![0.0; kf];
            let mut gmat = vec![0.0; kf * kf];
            let mut ex = vec![0.0; distinct.len()];
            let mut fill = |rate: f64, q: &mut [f64], gk: &mut [f64], gmat: &mut [f64]| {
                for (e, d) in ex.iter_mut().zip(&distinct) {
                    *e = (-rate * d).exp_m1();
                }
                for i in 0..kf {
                    q[i] = 1.0 + ex[which[i]];
                    gk[i] = -ex[which[i]];
                }
                let one_minus_qp = -(-rate * tmax).exp_m1();
                response_matrix(q, gk, periodic, one_minus_qp, gmat);
            };
            // a mode that settles within every interval ($e^{-F\Delta} < 10^{-24}$) has
            // $G = I$ to rounding: O(K) instead of O(K^3)
            let settles = |rate: f64| rate * shortest > 55.3;
            // pass 1: the class sums
            let mut nmat = vec![0.0; dx * kf * kf];
            let mut rhs = vec![0.0; dx * kf];
            let mut ks = vec![0.0; dx];
            let mut ns = vec![0.0; dx * kf];
            let mut ts = vec![0.0; dx * kf];
            let mut unreachable = vec![0.0; kf];
            for ci in 0..cols.len() {
                for mi in 0..m {
                    let tv = |f: usize| tcols[(ci * kf + f) * m + mi];
                    let Some(j) = reachable(ci, mi) else {
                        for (f, u) in unreachable.iter_mut().enumerate() {
                            *u += tv(f) * tv(f);
                        }
                        continue;
                    };
                    let kv = kcols[ci * m + mi];
                    let k2 = kv * kv;
                    if settles(rcols[ci * m + mi]) {
                        let nj = &mut nmat[j * kf * kf..(j + 1) * kf * kf];
                        for f in 0..kf {
                            let t = tv(f);
                            nj[f * kf + f] += k2 * w[f];
                            rhs[j * kf + f] += kv * w[f] * t;
                            ns[j * kf + f] += kv * t;
                            ts[j * kf + f] += t * t;
                        }
                        ks[j] += k2;
                        continue;
                    }
                    fill(rcols[ci * m + mi], &mut q, &mut gk, &mut gmat);
                    let nj = &mut nmat[j * kf * kf..(j + 1) * kf * kf];
                    for f in 0..kf {
                        let wf = w[f];
                        if wf == 0.0 {
                            continue;
                        }
                        let row = &gmat[f * kf..(f + 1) * kf];
                        let top = if periodic { kf } else { f + 1 };
                        let c = k2 * wf;
                        for a in 0..top {
                            let ra = c * row[a];
                            if ra == 0.0 {
                                continue;
                            }
                            for b in 0..=a {
                                nj[a * kf + b] += ra * row[b];
                            }
                        }
                        let ct = kv * wf * tv(f);
                        for a in 0..top {
                            rhs[j * kf + a] += ct * row[a];
                        }
                    }
                    ks[j] += k2;
                    for f in 0..kf {
                        ns[j * kf + f] += kv * tv(f);
                        ts[j * kf + f] += tv(f) * tv(f);
                    }
                }
            }
            // the solves, class by class
            for j in 1..dx {
                if ks[j] <= 0.0 {
                    for f in 0..kf {
                        ro.static_resid[f] += ts[j * kf + f];
                    }
                    continue;
                }
                for f in 0..kf {
                    ro.static_resid[f] +=
                        (ts[j * kf + f] - ns[j * kf + f].powi(2) / ks[j]).max(0.0);
                    ro.static_ahat[j * kf + f] = ns[j * kf + f] / ks[j];
                }
                let nj = &nmat[j * kf * kf..(j + 1) * kf * kf];
                let a = Mat::from_fn(kf, kf, |r, c| {
                    if r >= c {
                        nj[r * kf + c]
                    } else {
                        nj[c * kf + r]
                    }
                });
                let b = Mat::from_fn(kf, 1, |r, _| rhs[j * kf + r]);
                let scale = crate::model::aliasing::col_norm(j, dx, l, dy);
                let (x, rank, piv) = class_solve(&a, &b);
                let x = match how.fixed {
                    Some(given) if l > 0 => (0..kf).map(|k| given[k][(l - 1) * dx + j]).collect(),
                    _ => x,
                };
                ro.rank += rank;
                if let Some((lo, hi)) = piv {
                    ro.pivots.0 = ro.pivots.0.min(lo * scale);
                    ro.pivots.1 = ro.pivots.1.max(hi * scale);
                }
                ro.ahat[j * kf..(j + 1) * kf].copy_from_slice(&x);
                let held = ro.static_ahat[j * kf..(j + 1) * kf]
                    .iter()
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                let drive = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                if held > 0.0 {
                    ro.overshoot.push((scale * held * held, drive / held));
                }
            }
            for (s, u) in ro.static_resid.iter_mut().zip(&unreachable) {
                *s += u;
            }
            if how.keep_systems && l > 0 {
                // both triangles of each class's N
                for nj in nmat.chunks_mut(kf * kf) {
                    for a in 0..kf {
                        for b in 0..a {
                            nj[b * kf + a] = nj[a * kf + b];
                        }
                    }
                }
                ro.systems = Some((nmat, rhs));
            }
            // pass 2: the deformation at every frame and its residual
            for (ci, &n) in cols.iter().enumerate() {
                let mut d = vec![0.0; kf * m];
                for mi in 0..m {
                    let tv = |f: usize| tcols[(ci * kf + f) * m + mi];
                    let Some(j) = reachable(ci, mi) else {
                        for f in 0..kf {
                            ro.resid[f] += tv(f) * tv(f);
                            ro.held_resid[f] += tv(f) * tv(f);
                        }
                        continue;
                    };
                    let kv = kcols[ci * m + mi];
                    let x = &ro.ahat[j * kf..(j + 1) * kf];
                    let xs = &ro.static_ahat[j * kf..(j + 1) * kf];
                    if settles(rcols[ci * m + mi]) {
                        for f in 0..kf {
                            let v = kv * x[f];
                            d[f * m + mi] = v;
                            ro.resid[f] += (v - tv(f)).powi(2);
                            ro.held_resid[f] += (kv * xs[f] - tv(f)).powi(2);
                        }
                        continue;
                    }
                    fill(rcols[ci * m + mi], &mut q, &mut gk, &mut gmat);
                    for f in 0..kf {
                        let row = &gmat[f * kf..(f + 1) * kf];
                        let v = kv * row.iter().zip(x).map(|(g, a)| g * a).sum::<f64>();
                        d[f * m + mi] = v;
                        ro.resid[f] += (v - tv(f)).powi(2);
                        let h = kv * row.iter().zip(xs).map(|(g, a)| g * a).sum::<f64>();
                        ro.held_resid[f] += (h - tv(f)).powi(2);
                    }
                }
                ro.cols.push((n, d));
            }
            ro
        })
        .collect();
    let mut ahat = vec![vec![0.0; dx * dy]; kf];
    let mut static_ahat = vec![vec![0.0; dx * dy]; kf];
    let mut frames = vec![Mat::<f64>::zeros(m, m); kf];
    let (mut resid, mut t_sq, mut static_resid) = (vec![0.0; kf], vec![0.0; kf], vec![0.0; kf]);
    let (mut rank, mut pivots) = (0, (f64::INFINITY, 0.0f64));
    let mut held_resid = vec![0.0; kf];
    let mut overshoot: Vec<(f64, f64)> = vec![];
    let mut systems = how.keep_systems.then(|| ClassSystems {
        frames: kf,
        n: vec![0.0; dx * dy * kf * kf],
        r: vec![0.0; dx * dy * kf],
    });
    for ro in out {
        overshoot.extend_from_slice(&ro.overshoot);
        if let (Some(sys), Some((n, r))) = (systems.as_mut(), &ro.systems) {
            let c0 = (ro.l - 1) * dx;
            sys.n[c0 * kf * kf..(c0 + dx) * kf * kf].copy_from_slice(n);
            sys.r[c0 * kf..(c0 + dx) * kf].copy_from_slice(r);
        }
        for f in 0..kf {
            held_resid[f] += ro.held_resid[f];
            resid[f] += ro.resid[f];
            t_sq[f] += ro.t_sq[f];
            static_resid[f] += ro.static_resid[f];
        }
        if ro.l > 0 {
            for j in 0..dx {
                for (k, a) in ahat.iter_mut().enumerate() {
                    a[(ro.l - 1) * dx + j] = ro.ahat[j * kf + k];
                }
                for (f, a) in static_ahat.iter_mut().enumerate() {
                    a[(ro.l - 1) * dx + j] = ro.static_ahat[j * kf + f];
                }
            }
        }
        for (n, d) in ro.cols {
            for (f, frame) in frames.iter_mut().enumerate() {
                frame
                    .col_as_slice_mut(n)
                    .copy_from_slice(&d[f * m..(f + 1) * m]);
            }
        }
        rank += ro.rank;
        pivots.0 = pivots.0.min(ro.pivots.0);
        pivots.1 = pivots.1.max(ro.pivots.1);
    }
    Solved {
        modes: m,
        ahat,
        resid,
        t_sq,
        static_resid,
        frames,
        rank,
        pivots,
        static_ahat,
        held_resid,
        overshoot: {
            // over the classes that carry at least 1e-6 of the largest held energy
            let top = overshoot.iter().map(|o| o.0).fold(0.0, f64::max);
            overshoot
                .iter()
                .filter(|o| o.0 >= 1e-6 * top)
                .map(|o| o.1)
                .fold(0.0, f64::max)
        },
        systems,
    }
}

/// One class: Cholesky, or (singular or nearly) the eigen-decomposition with the
/// eigenvalues under $10^{-13}$ of the largest dropped. Returns the solution, its rank and
/// the smallest and largest squared pivot.
fn class_solve(a: &Mat<f64>, b: &Mat<f64>) -> (Vec<f64>, usize, Option<(f64, f64)>) {
    let k = a.nrows();
    if let Ok(llt) = a.llt(Side::Lower) {
        let l = llt.L();
        let d: Vec<f64> = (0..k).map(|i| l[(i, i)].powi(2)).collect();
        let lo = d.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = d.iter().copied().fold(0.0, f64::max);
        if lo > 1e-13 * hi {
            let x = llt.solve(b);
            return ((0..k).map(|i| x[(i, 0)]).collect(), k, Some((lo, hi)));
        }
    }
    let Ok(evd) = a.self_adjoint_eigen(Side::Lower) else {
        return (vec![0.0; k], 0, None);
    };
    let s = evd.S().column_vector();
    let u = evd.U();
    let top = (0..k).map(|i| s[i]).fold(0.0, f64::max);
    let mut x = vec![0.0; k];
    let mut rank = 0;
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for i in 0..k {
        if s[i] > 1e-13 * top && s[i] > 0.0 {
            rank += 1;
            lo = lo.min(s[i]);
            hi = hi.max(s[i]);
            let c: f64 = (0..k).map(|r| u[(r, i)] * b[(r, 0)]).sum::<f64>() / s[i];
            for (r, xr) in x.iter_mut().enumerate() {
                *xr += c * u[(r, i)];
            }
        }
    }
    (x, rank, (rank > 0).then_some((lo, hi)))
}

/// Bytes a sequence solve at $M$ modes needs.
fn bytes_for(settings: &SequenceSettings, m: usize) -> f64 {
    let k = settings.frame_times.len() as f64;
    let classes = settings.grid.len() as f64;
    let mm = (m as f64).powi(2);
    8.0 * (3.0 * k * mm + 2.0 * mm + classes * (k * k + 4.0 * k))
}

/// Designs the drive of a sequence of targets, one per frame time.
///
/// ```
/// use eoshape::{design_sequence, PatchGrid, SequenceSettings, Target};
/// let settings = SequenceSettings::default()
///     .grid(PatchGrid::square(6))
///     .frame_times(vec![1.0, 2.0]);
/// let d = design_sequence(&[Target::Bump, Target::Bump], &settings).unwrap();
/// assert_eq!(d.report.frames, 2);
/// assert_eq!(d.report.frame_errors.len(), 2);
/// assert!(d.report.frame_errors.iter().all(|f| f.rel_l2_error.is_some_and(|e| e < 1.0)));
/// ```
pub fn design_sequence(targets: &[Target], settings: &SequenceSettings) -> Result<SequenceDesign> {
    Ok(sequence_parts(targets, settings, SolveMode::default())?.design)
}

/// A sequence design with what a bounded design in time builds on.
pub(crate) struct SequenceParts {
    pub design: SequenceDesign,
    /// The class systems at the final mode count (with `keep_systems`).
    pub systems: Option<ClassSystems>,
    /// $\sum_f w_f\|t^f\|^2$.
    pub total_norm: f64,
}

/// The least-squares drive of a sequence with its class systems (for a bounded design).
pub(crate) fn sequence_with_systems(
    targets: &[Target],
    settings: &SequenceSettings,
) -> Result<SequenceParts> {
    sequence_parts(
        targets,
        settings,
        SolveMode {
            fixed: None,
            keep_systems: true,
        },
    )
}

/// The sequence design of a given drive ($\hat a^k$ per frame, [`analyse`d](crate::model::aliasing::analyse)):
/// its frames, errors and report, evaluated as [`design_sequence`] evaluates its own.
pub(crate) fn sequence_of_drive(
    targets: &[Target],
    settings: &SequenceSettings,
    ahat: &[Vec<f64>],
) -> Result<SequenceDesign> {
    Ok(sequence_parts(
        targets,
        settings,
        SolveMode {
            fixed: Some(ahat),
            keep_systems: false,
        },
    )?
    .design)
}

#[expect(
    clippy::too_many_lines,
    reason = "the sequence design's stages in report order (targets, class systems, frames, errors, report), sharing the per-class tables"
)]
fn sequence_parts(
    targets: &[Target],
    settings: &SequenceSettings,
    how: SolveMode<'_>,
) -> Result<SequenceParts> {
    for t in targets {
        t.validate()?;
    }
    let start = Stopwatch::start();
    settings.validate()?;
    let kf = settings.frame_times.len();
    if targets.len() != kf {
        return Err(invalid(format!(
            "{} targets for {kf} frame times; give one target per frame",
            targets.len()
        )));
    }
    let membrane = settings.membrane;
    let grid = settings.grid;
    let norms: Vec<f64> = targets.iter().map(|t| t.norm_sq(&membrane)).collect();
    let total_norm: f64 = norms
        .iter()
        .enumerate()
        .map(|(f, n)| settings.weight(f) * n)
        .sum();
    if total_norm.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return Err(invalid(
            "every weighted frame is blank (zero everywhere): nothing to design",
        ));
    }
    let render_nodes = settings.render_nodes();
    crate::resources::ensure_within(
        "frames",
        kf,
        &|k| {
            let mut s = settings.clone();
            s.frame_times = (1..=k).map(|v| v as f64).collect();
            let (kk, dmax) = (k as f64, grid.nx.max(grid.ny) as f64);
            crate::resources::Estimate {
                bytes: bytes_for(&s, 2 * grid.nx.max(grid.ny)) * 2.0
                    + 8.0 * 2.0 * kk * (render_nodes as f64).powi(2),
                // per frame: the mode choice's passes over about (32 D)^2 modes and the
                // frame drawn twice; per patch class: a k x k system (24 frames of the
                // travelling bump at D = 32, M = 1024: 1.08 s against 1.12 s measured)
                seconds: kk
                    * (3.0 * 8e-9 * (32.0 * dmax).powi(2)
                        + 2.0
                            * crate::resources::cost::field_on_grid(0.0, render_nodes as f64, 0.0))
                    + grid.len() as f64 * kk.powi(3) / 1e9,
            }
        },
        "a sequence design",
    )?;
    let t0 = Stopwatch::start();
    let tables: Vec<CoefficientTable> = targets
        .par_iter()
        .map(|t| {
            let cap = crate::design::table_modes(&grid, settings.modes);
            CoefficientTable::new(t, &membrane, cap)
        })
        .collect();
    let t_targets = t0.ms();
    let t1 = Stopwatch::start();
    let error_of = |s: &Solved| {
        error_of_parts(
            &s.resid,
            &s.t_sq,
            &norms,
            settings,
            total_norm,
            membrane.parseval(),
        )
    };
    let run = |m: usize| -> Result<Solved> {
        crate::resources::ensure_fits(
            "modes",
            m,
            &|mm| bytes_for(settings, mm),
            "a sequence design",
        )?;
        let readers: Vec<ColumnReader<'_>> = tables
            .iter()
            .map(|t| t.reader(m, m))
            .collect::<Result<_>>()?;
        Ok(solve_at(settings, &readers, m, how))
    };
    let (solved, error_change) = match settings.modes {
        Modes::Fixed(m) => (run(m)?, None),
        Modes::Auto { tolerance } => {
            let cap = crate::problem::spectral::max_auto_modes(&grid)
                .min(crate::problem::spectral::DOUBLING_MODES);
            let mut m = 2 * grid.nx.max(grid.ny);
            let mut prev = run(m)?;
            loop {
                let next = 2 * m;
                if next > cap {
                    return Err(Error::NotConverged(format!(
                        "the sequence design needs more than {cap} modes for a relative tolerance of {tolerance:e}"
                    )));
                }
                let cur = run(next)?;
                let (e0, e1) = (error_of(&prev), error_of(&cur));
                let change = (e1 - e0).abs() / e1.max(f64::MIN_POSITIVE);
                m = next;
                if change <= tolerance || e1 <= f64::MIN_POSITIVE {
                    break (cur, Some(change));
                }
                prev = cur;
            }
        }
    };
    let t_solve = t1.ms();
    let t2 = Stopwatch::start();
    let amplitudes: Vec<Vec<f64>> = solved.ahat.iter().map(|a| synthesise(&grid, a)).collect();
    let mut drive_times = vec![0.0];
    drive_times.extend_from_slice(&settings.frame_times[..kf - 1]);
    let drive = DriveGrid::new(grid, drive_times, amplitudes)?;
    let n = render_nodes;
    let frames: Vec<ModalField> = solved
        .frames
        .into_iter()
        .map(|coeffs| ModalField { membrane, coeffs })
        .collect();
    let rendered: Vec<GridField> = frames.par_iter().map(|f| f.evaluate(n, n)).collect();
    let extremes: Vec<crate::model::field::Extremes> = frames
        .par_iter()
        .zip(&rendered)
        .map(|(f, r)| crate::design::design_extremes(f, r, grid).0)
        .collect();
    let t_eval = t2.ms();
    let w = membrane.parseval();
    let mut frame_errors = vec![];
    let (mut static_total, mut held_total) = (0.0, 0.0);
    for f in 0..kf {
        let tail = (norms[f] - w * solved.t_sq[f]).max(0.0);
        let e2 = w * solved.resid[f] + tail;
        let s2 = w * solved.static_resid[f] + tail;
        let h2 = w * solved.held_resid[f] + tail;
        static_total += settings.weight(f) * s2;
        held_total += settings.weight(f) * h2;
        let rel = |v: f64| (norms[f] > 0.0).then(|| (v / norms[f]).sqrt());
        frame_errors.push(FrameReport {
            time: settings.frame_times[f],
            weight: settings.weight(f),
            l2_error: e2.sqrt(),
            rel_l2_error: rel(e2),
            static_rel_l2_error: rel(s2),
            held_rel_l2_error: rel(h2),
            max: extremes[f].max.value,
            min: extremes[f].min.value,
        });
    }
    let all: Vec<f64> = drive.values_flat();
    let static_max = solved
        .static_ahat
        .iter()
        .flat_map(|a| synthesise(&grid, a))
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let overshoot = solved.overshoot;
    let time_scales = TimeScales::of_grid(&membrane, settings.lambda, &grid);
    let shortest_interval = settings
        .frame_times
        .iter()
        .scan(0.0, |prev, t| {
            let d = t - *prev;
            *prev = *t;
            Some(d)
        })
        .fold(f64::INFINITY, f64::min);
    let rel = error_of_parts(&solved.resid, &solved.t_sq, &norms, settings, total_norm, w);
    let mut warnings = vec![];
    let held_rel = (held_total / total_norm).sqrt();
    let static_rel = (static_total / total_norm).sqrt();
    if held_rel > 1.5 * static_rel && held_rel > static_rel + 0.02 {
        warnings.push(format!(
            "at this frame rate the sheet lags: holding each frame's steady design over its interval would miss by {held_rel:.3} (the static floor is {static_rel:.3}); the designed drive anticipates and reaches {rel:.3} by pushing some shapes up to {overshoot:.1} times harder than holding them needs. The broadest mode settles in {:.3e} and frames are {:.3e} apart: bounded hardware will lag",
            time_scales.slowest, shortest_interval
        ));
    } else if overshoot > 3.0 {
        warnings.push(format!(
            "the drive pushes some shapes up to {overshoot:.1} times harder than holding them needs (the broadest mode settles in {:.3e}, frames are {:.3e} apart): bounded hardware will lag",
            time_scales.slowest, shortest_interval
        ));
    }
    let unknowns = kf * grid.gauge_free_dim();
    if solved.rank < unknowns {
        warnings.push(format!(
            "{} of the {unknowns} drive unknowns are not determined by the weighted frames (left at 0)",
            unknowns - solved.rank
        ));
    }
    if all.iter().any(|v| !v.is_finite()) || !rel.is_finite() {
        return Err(invalid(
            "the sequence design is not finite at these settings",
        ));
    }
    let report = SequenceReport {
        provenance: crate::provenance::Provenance::default(),
        resolution: Resolution(grid),
        frames: kf,
        periodic: settings.periodic,
        lambda: settings.lambda,
        modes: solved.modes,
        modes_auto: matches!(settings.modes, Modes::Auto { .. }),
        mode_tolerance: match settings.modes {
            Modes::Auto { tolerance } => Some(tolerance),
            Modes::Fixed(_) => None,
        },
        error_change,
        rel_l2_error: rel,
        static_rel_l2_error: static_rel,
        held_rel_l2_error: held_rel,
        frame_errors,
        amplitude_min: all.iter().copied().fold(f64::INFINITY, f64::min),
        amplitude_max: all.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        static_amplitude_max: static_max,
        drive_overshoot: overshoot,
        rank: solved.rank,
        unknowns,
        condition_estimate: (solved.pivots.1 > 0.0).then(|| solved.pivots.1 / solved.pivots.0),
        time_scales,
        shortest_interval,
        warnings,
        timings_ms: SequenceTimings {
            targets: t_targets,
            solve: t_solve,
            evaluate: t_eval,
            total: start.ms(),
        },
    };
    Ok(SequenceParts {
        design: SequenceDesign {
            drive,
            frames,
            rendered,
            report,
        },
        systems: solved.systems,
        total_norm,
    })
}

fn error_of_parts(
    resid: &[f64],
    t_sq: &[f64],
    norms: &[f64],
    settings: &SequenceSettings,
    total_norm: f64,
    w: f64,
) -> f64 {
    let e: f64 = (0..norms.len())
        .map(|f| settings.weight(f) * (w * resid[f] + (norms[f] - w * t_sq[f]).max(0.0)))
        .sum();
    (e / total_norm).sqrt()
}

/// Targets of a shape moving at `velocity` (membrane units per unit time): frame $f$ is the
/// image moved by the whole number of pixels nearest to $v\\,t_f$.
pub fn travelling_targets(
    target: &Target,
    membrane: &Membrane,
    velocity: (f64, f64),
    times: &[f64],
) -> Result<Vec<Target>> {
    let Target::Image(img) = target else {
        return Err(invalid(
            "a travelling target must be an image (the bump has no pixels to move)",
        ));
    };
    if !(velocity.0.is_finite() && velocity.1.is_finite()) {
        return Err(invalid("the velocity must be finite"));
    }
    let (px, py) = (
        img.width() as f64 / membrane.length,
        img.height() as f64 / membrane.width,
    );
    times
        .iter()
        .map(|t| {
            let (sx, sy) = ((velocity.0 * t * px).round(), (velocity.1 * t * py).round());
            if sx.abs() > 1e9 || sy.abs() > 1e9 {
                return Err(invalid("the shape moves out of the membrane"));
            }
            target.shifted(sx as i64, sy as i64)
        })
        .collect()
}
