//! Weighted and masked targets: regions that matter more, less, or not at all.
//!
//! A weight image $w\ge0$ (read like a target: black = 1, white = 0 = don't care) turns the
//! objective of §5 into
//! $$E_w(a) = \frac{\int w\,(d - t)^2}{\int w\,t^2}
//!   = 1 + \frac{1}{c_w}\Big(\underbrace{\int w\,d^2}_{a^\top Ha} - 2\underbrace{\int (wt)\,d}_{b^\top a}\Big),
//!   \qquad c_w = \int w\,t^2,$$
//! which is not diagonal in any basis. Its two parts are computed so that the weight is
//! the only approximation:
//! - $\int (wt)\,d = \tfrac{l_xl_y}{4}\sum_{mn}(wt)_{mn}d_{mn}$ with the exact sine
//!   coefficients of the pixel image $wt$ (the weight resampled onto the target's pixels):
//!   what the target does where $w = 0$ does not enter at all;
//! - $\int w\,d^2$ by the midpoint rule on a $G\times G$ grid, $G > M$: for the $M$-mode
//!   deformation $d$, $\sum_i\sin\frac{m\pi(i+\frac12)}{G}\sin\frac{m'\pi(i+\frac12)}{G} = \frac G2\delta_{mm'}$
//!   ($1\le m,m' < G$), so with $w\equiv 1$ the rule is exact and $E_w$ is the unweighted
//!   objective. $d$ on the grid is one 2-D DST-III of its coefficients, and the adjoint one
//!   DST-II.
//!
//!
//! **Don't-care regions.** Where $w = 0$ nothing bounds the deformation, and patches whose
//! response falls mostly there are nearly free: the problem is ill-posed. So the quadratic
//! part uses $\max(w, \epsilon w_{\max})$ ([`Weight::floor`], $\epsilon = 10^{-3}$ by default):
//! the deformation's own size costs a little everywhere, while the target still enters only
//! through $wt$, so what it does where $w = 0$ still does not matter. With $w\equiv1$ nothing
//! changes. The report gives the weighted error with the true $w$.
//!
//! **Modes.** Each CG step costs two $G\times G$ transforms with $G > M$, so the quadrature
//! keeps $M_w = \min(M, 4D)$ modes; the modes beyond enter as if unweighted (their own
//! part of $\int d^2$, diagonal in the class basis), and $b$ and the reported errors use
//! all $M$.
//!
//! $Ha = b$ is solved by conjugate gradients preconditioned by the exact unweighted solve
//! $H_1^+$ ($H_1 = \tfrac{l_xl_y}{4}\Phi^\top\operatorname{diag}(K)\Phi$, two transforms,
//! [`crate::spectral`]); the iteration count and the achieved relative residual are reported.
//! Starting from zero in the range of $H_1^+$, the iterates never enter the gauge.

use faer::Mat;
use serde::Serialize;

use crate::basis::Membrane;
use crate::error::{invalid, Error, Result};
use crate::patches::PatchGrid;
use crate::spectral::{analyse, col_norm, synthesise, SpectralProblem};
use crate::target::{CoefficientTable, Target};
use crate::transform::{rows, transposed, Kind};

/// A weight image: row-major, top row first, values $\ge 0$ (1 = counts fully, 0 = don't
/// care).
#[derive(Clone, Debug, PartialEq)]
pub struct Weight {
    pub width: usize,
    pub height: usize,
    pub values: Vec<f64>,
    /// The least weight the deformation's own size gets, relative to the largest weight
    /// (module docs): $\int\max(w, \epsilon w_{\max})d^2$ in place of $\int wd^2$. Without it a
    /// zero region leaves patches free to grow without bound (at D = 64 with a zero block of
    /// 7 % of the sheet, amplitudes of 10^11 and an objective lost to rounding).
    pub floor: f64,
}

/// The weighted solve keeps at most this many modes per patch and direction (the reported
/// errors use all the design's modes).
pub const WEIGHTED_MODES_PER_PATCH: usize = 4;

/// The default [`Weight::floor`].
pub const WEIGHT_FLOOR: f64 = 1e-3;

impl Weight {
    /// Reads a weight: an image like a target (black = weight 1, white = weight 0), or an
    /// array file (`.npy`, `.npz`, `.csv`; row 0 at $y = 0$) of non-negative weights.
    pub fn open(spec: &str) -> Result<Weight> {
        if crate::arrays::is_array_path(spec) {
            let a = crate::arrays::read_array(spec)?.flipped_rows();
            return Weight::from_pixels(a.cols, a.rows, a.values);
        }
        Weight::from_image_path(std::path::Path::new(spec))
    }

    /// Reads an image like a target: black = weight 1, white = weight 0.
    pub fn from_image_path(path: &std::path::Path) -> Result<Weight> {
        match Target::from_image_path(path, false)? {
            Target::Image {
                width,
                height,
                values,
            } => Weight::from_pixels(width, height, values),
            Target::Bump => Err(invalid("a weight must be an image")),
        }
    }

    /// A weight from raw values (row-major, top row first).
    pub fn from_pixels(width: usize, height: usize, values: Vec<f64>) -> Result<Weight> {
        if width == 0 || height == 0 || values.len() != width * height {
            return Err(invalid(format!(
                "a weight image needs width*height values (got {width} x {height}, {} values)",
                values.len()
            )));
        }
        if values.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(invalid("weights must be finite and non-negative"));
        }
        if values.iter().all(|v| *v == 0.0) {
            return Err(invalid(
                "the weight is zero everywhere: nothing would count",
            ));
        }
        Ok(Weight {
            width,
            height,
            values,
            floor: WEIGHT_FLOOR,
        })
    }

    /// Checks the floor.
    pub fn validate(&self) -> Result<()> {
        if !(self.floor.is_finite() && (1e-8..=1.0).contains(&self.floor)) {
            return Err(invalid(format!(
                "the weight floor must lie in [1e-8, 1] (got {})",
                self.floor
            )));
        }
        Ok(())
    }

    /// The weight at a point of the membrane (the pixel containing it).
    pub fn value_at(&self, membrane: &Membrane, x: f64, y: f64) -> f64 {
        crate::target::pixel_at(self.width, self.height, &self.values, membrane, x, y)
    }
}

/// How the weighted solve went (`report.json`, `weighted`).
#[derive(Clone, Debug, Serialize)]
pub struct WeightedReport {
    /// $\big(\int w(d-t)^2/\int wt^2\big)^{1/2}$ at the answer.
    pub weighted_rel_l2_error: f64,
    /// The same for the unweighted design (what the weight changed).
    pub unweighted_design_weighted_error: f64,
    /// Conjugate-gradient iterations and the achieved $\|Ha - b\|/\|b\|$ (CG stops when
    /// this reaches $10^{-12}$ or $E_w$ settles to $10^{-10}$ of itself over ten iterations);
    /// `None` when a constrained route answered instead (its account is `constraints`).
    pub iterations: Option<usize>,
    pub relative_residual: Option<f64>,
    /// Modes per direction of the weighted solve ($\min(M, 4D)$).
    pub solve_modes: usize,
    /// Quadrature nodes per side for $\int w d^2$ in the reported errors.
    pub quadrature_nodes: usize,
}

/// $E_w$ of the module docs over the modes of a spectral problem.
pub(crate) struct WeightedObjective<'p, 'a> {
    problem: &'p SpectralProblem<'a>,
    grid: PatchGrid,
    /// $G$.
    pub nodes: usize,
    /// $\max(w, \epsilon w_{\max})$ at the nodes times the cell area, `[k][i]` (y row k, x
    /// column i).
    w: Vec<f64>,
    /// $w$ itself there (for the reported error).
    w_true: Vec<f64>,
    /// $b$ in patch space.
    b: Vec<f64>,
    /// $c_w$.
    pub c: f64,
    /// $\tfrac{l_xl_y}{4}K_{jl}c_js_l$ (the unweighted Hessian's eigenvalues, over all modes).
    h1: Vec<f64>,
    /// The part of `h1` from the modes beyond the quadrature's, when there are any.
    tail: Option<Vec<f64>>,
    /// $\kappa$: as a [`crate::constrained::Quadratic`] the unknowns are $x = a/\kappa$
    /// (a scene's scaled slips); 1 for a plain design.
    pub kappa: f64,
}

/// Least $G > M$ with no prime factor above 7 (fast transforms).
fn nodes_for(m: usize) -> usize {
    (m + 1..)
        .find(|&g| {
            let mut r = g;
            for p in [2, 3, 5, 7] {
                while r % p == 0 {
                    r /= p;
                }
            }
            r == 1
        })
        .unwrap_or(m + 1)
}

impl<'p, 'a> WeightedObjective<'p, 'a> {
    /// $E_w$ with the quadrature over the modes of `problem`; with `full` (the same problem
    /// over more modes) the modes beyond `problem`'s enter unweighted (module docs).
    pub fn new(
        problem: &'p SpectralProblem<'a>,
        full: Option<&SpectralProblem<'_>>,
        target: &Target,
        weight: &Weight,
        membrane: &Membrane,
    ) -> Result<WeightedObjective<'p, 'a>> {
        let grid = problem.grid;
        let m = problem.kappa.nrows();
        let g = nodes_for(m);
        crate::resources::ensure_fits(
            "modes",
            m,
            &|mm| 8.0 * 4.0 * ((nodes_for(mm) as f64).powi(2) + (mm as f64).powi(2)),
            "the weighted design",
        )?;
        weight.validate()?;
        let cell = membrane.length * membrane.width / (g * g) as f64;
        let wmax = weight.values.iter().copied().fold(0.0, f64::max);
        let mut w_true = vec![0.0; g * g];
        for k in 0..g {
            let y = membrane.width * (k as f64 + 0.5) / g as f64;
            for i in 0..g {
                let x = membrane.length * (i as f64 + 0.5) / g as f64;
                w_true[k * g + i] = weight.value_at(membrane, x, y) * cell;
            }
        }
        let w: Vec<f64> = w_true
            .iter()
            .map(|v| v.max(weight.floor * wmax * cell))
            .collect();
        // wt on the target's pixels (the bump sampled on the weight's)
        let (pw, ph, t_pixels) = match target {
            Target::Image {
                width,
                height,
                values,
            } => (*width, *height, values.clone()),
            Target::Bump => {
                let (ww, hh) = (weight.width, weight.height);
                let t = pixel_centres(ww, hh, membrane, |x, y| target.value_at(membrane, x, y));
                (ww, hh, t)
            }
        };
        let wpix = pixel_centres(pw, ph, membrane, |x, y| weight.value_at(membrane, x, y));
        let wt: Vec<f64> = wpix.iter().zip(&t_pixels).map(|(a, b)| a * b).collect();
        let pcell = membrane.length * membrane.width / (pw * ph) as f64;
        let c: f64 = pcell
            * wpix
                .iter()
                .zip(&t_pixels)
                .map(|(a, t)| a * t * t)
                .sum::<f64>();
        if c.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(invalid(
                "the target is zero wherever the weight is not: nothing to design",
            ));
        }
        let wt_target = Target::from_pixels(pw, ph, wt)?;
        let table = CoefficientTable::new(&wt_target, membrane);
        let big = full.map_or(m, |f| f.kappa.nrows());
        let reader = table.reader(big, big);
        let mut coef = Mat::<f64>::zeros(big, big);
        for n in 0..big {
            reader.column(n, coef.col_as_slice_mut(n));
        }
        let wp = membrane.parseval();
        let gathered = match full {
            Some(f) => f.gather(&coef),
            None => problem.gather(&coef),
        };
        let (dx, dy) = (grid.nx, grid.ny);
        let cs: Vec<f64> = (0..dx * dy)
            .map(|i| col_norm(i % dx, dx, i / dx + 1, dy))
            .collect();
        let bhat: Vec<f64> = gathered.iter().zip(&cs).map(|(v, s)| wp * v * s).collect();
        let b = synthesise(&grid, &bhat); // Phi^T v = synthesise(cs v)
        let eig = |denom: &[f64]| -> Vec<f64> {
            denom
                .iter()
                .zip(&cs)
                .enumerate()
                .map(|(i, (k, s))| if i % dx == 0 { 0.0 } else { wp * k * s })
                .collect()
        };
        let h1 = eig(&full.map_or(&problem.sums, |f| &f.sums).denom);
        let low = eig(&problem.sums.denom);
        let tail: Vec<f64> = h1.iter().zip(&low).map(|(a, b)| (a - b).max(0.0)).collect();
        Ok(WeightedObjective {
            kappa: 1.0,
            tail: full.map(|_| tail),
            problem,
            grid,
            nodes: g,
            w,
            w_true,
            b,
            c,
            h1,
        })
    }

    /// Number of patches.
    pub fn patches(&self) -> usize {
        self.grid.len()
    }

    /// $q = -2b/c_w$.
    pub fn linear_term(&self) -> Vec<f64> {
        self.b.iter().map(|v| -2.0 * v / self.c).collect()
    }

    /// $d$ at the nodes, `[k][i]`, from its $M\times M$ coefficients.
    fn to_nodes(&self, d: &Mat<f64>) -> Vec<f64> {
        let (m, g) = (d.nrows(), self.nodes);
        // [n][m] rows padded to G, DST-III along x, then along y
        let mut buf = vec![0.0; g * g];
        for n in 0..m {
            buf[n * g..n * g + m].copy_from_slice(d.col_as_slice(n));
        }
        rows(&mut buf, g, Kind::Dst3); // [n][i]
        let mut t = transposed(&buf, g, g); // [i][n]
        rows(&mut t, g, Kind::Dst3); // [i][k]
        transposed(&t, g, g) // [k][i]
    }

    /// The adjoint of [`Self::to_nodes`], truncated to $M\times M$.
    fn adjoint_nodes(&self, v: &[f64], m: usize) -> Mat<f64> {
        let g = self.nodes;
        let mut t = transposed(v, g, g); // [i][k]
        rows(&mut t, g, Kind::Dst2); // [i][n]
        let mut buf = transposed(&t, g, g); // [n][i]
        rows(&mut buf, g, Kind::Dst2); // [n][m]
        Mat::from_fn(m, m, |mm, n| buf[n * g + mm])
    }

    /// $Ha$: the Hessian of $\int\max(w,\epsilon w_{\max})d(a)^2$ times $a$.
    pub fn apply(&self, a: &[f64]) -> Vec<f64> {
        self.apply_with(a, &self.w)
    }

    fn apply_with(&self, a: &[f64], weights: &[f64]) -> Vec<f64> {
        let m = self.problem.kappa.nrows();
        let ahat = analyse(&self.grid, a);
        let d = self.problem.spread(&ahat);
        let mut v = self.to_nodes(&d);
        for (x, w) in v.iter_mut().zip(weights) {
            *x *= w;
        }
        let back = self.adjoint_nodes(&v, m);
        let ghat = self.problem.gather(&back);
        let (dx, dy) = (self.grid.nx, self.grid.ny);
        let scaled: Vec<f64> = ghat
            .iter()
            .enumerate()
            .map(|(i, v)| v * col_norm(i % dx, dx, i / dx + 1, dy))
            .zip(&ahat)
            .zip(self.tail.iter().flatten().chain(std::iter::repeat(&0.0)))
            .map(|((v, a), t)| v + t * a)
            .collect();
        synthesise(&self.grid, &scaled)
    }

    /// $H_1^+r$: the unweighted solve.
    fn precondition(&self, r: &[f64]) -> Vec<f64> {
        let rh = analyse(&self.grid, r);
        let v: Vec<f64> = rh
            .iter()
            .zip(&self.h1)
            .map(|(x, h)| if *h > 0.0 { x / h } else { 0.0 })
            .collect();
        synthesise(&self.grid, &v)
    }

    /// $E_w(a)$ with the true weight (what the report gives): one transform to the nodes.
    pub fn weighted_error_sq(&self, a: &[f64]) -> f64 {
        let ahat = analyse(&self.grid, a);
        let v = self.to_nodes(&self.problem.spread(&ahat));
        let wdd: f64 = v.iter().zip(&self.w_true).map(|(d, w)| w * d * d).sum();
        let ba: f64 = a.iter().zip(&self.b).map(|(x, y)| x * y).sum();
        1.0 + (wdd - 2.0 * ba) / self.c
    }

    /// The solved objective (the floored weight in the quadratic part).
    pub fn objective(&self, a: &[f64]) -> f64 {
        let ha = self.apply(a);
        let aha: f64 = a.iter().zip(&ha).map(|(x, y)| x * y).sum();
        let ba: f64 = a.iter().zip(&self.b).map(|(x, y)| x * y).sum();
        1.0 + (aha - 2.0 * ba) / self.c
    }

    /// The dense $P = 2H/c_w$, column by column.
    pub fn dense(&self) -> Mat<f64> {
        let n = self.grid.len();
        let mut p = Mat::<f64>::zeros(n, n);
        let mut e = vec![0.0; n];
        for j in 0..n {
            e[j] = 1.0;
            let col = self.apply(&e);
            e[j] = 0.0;
            for (i, v) in col.iter().enumerate() {
                p[(i, j)] = 2.0 * v / self.c;
            }
        }
        // symmetric to rounding: take the mean
        for j in 0..n {
            for i in 0..j {
                let v = 0.5 * (p[(i, j)] + p[(j, i)]);
                p[(i, j)] = v;
                p[(j, i)] = v;
            }
        }
        p
    }

    /// Solves $Ha = b$ by preconditioned conjugate gradients: (a, iterations, achieved
    /// relative residual).
    ///
    /// A zero-weight region leaves directions that barely change $E_w$ (patches whose
    /// response falls mostly where nothing counts): $H$ is then nearly singular and the
    /// residual falls slowly while $E_w$ has long settled. CG lowers $E_w$ at every step
    /// ($E_w(a_k) = 1 - (b^\top a_k + r_k^\top a_k)/c_w$, no extra product), so it stops when
    /// the residual reaches `tol` or $E_w$ moved by less than `tol_objective` of itself over
    /// the last ten iterations; past `max_iter` it is an error.
    pub fn solve(
        &self,
        tol: f64,
        tol_objective: f64,
        max_iter: usize,
    ) -> Result<(Vec<f64>, usize, f64)> {
        self.solve_from(vec![0.0; self.grid.len()], tol, tol_objective, max_iter)
    }

    /// As [`Self::solve`], from `x0`.
    pub fn solve_from(
        &self,
        x0: Vec<f64>,
        tol: f64,
        tol_objective: f64,
        max_iter: usize,
    ) -> Result<(Vec<f64>, usize, f64)> {
        let n = self.grid.len();
        let bn = norm(&self.b);
        if bn == 0.0 {
            return Ok((vec![0.0; n], 0, 0.0));
        }
        let mut x = x0;
        let hx = self.apply(&x);
        let mut r: Vec<f64> = self.b.iter().zip(&hx).map(|(b, h)| b - h).collect();
        let mut z = self.precondition(&r);
        let mut p = z.clone();
        let mut rz = dot(&r, &z);
        let mut history: Vec<f64> = vec![1.0];
        let mut rel = 1.0;
        for it in 1..=max_iter {
            let hp = self.apply(&p);
            let php = dot(&p, &hp);
            if php.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                return Ok((x, it, rel));
            }
            let alpha = rz / php;
            for ((xi, pi), (ri, hi)) in x.iter_mut().zip(&p).zip(r.iter_mut().zip(&hp)) {
                *xi += alpha * pi;
                *ri -= alpha * hi;
            }
            rel = norm(&r) / bn;
            let e = 1.0 - (dot(&self.b, &x) + dot(&r, &x)) / self.c;
            history.push(e);
            let settled = history.len() > 10 && {
                let old = history[history.len() - 11];
                (old - e).abs() <= tol_objective * e.abs().max(f64::MIN_POSITIVE)
            };
            if rel <= tol || settled {
                return Ok((x, it, rel));
            }
            z = self.precondition(&r);
            let rz_new = dot(&r, &z);
            let beta = rz_new / rz;
            rz = rz_new;
            for (pi, zi) in p.iter_mut().zip(&z) {
                *pi = zi + beta * *pi;
            }
        }
        Err(Error::NotConverged(format!(
            "the weighted design's conjugate gradients did not settle in {max_iter} iterations (relative residual {rel:.1e})"
        )))
    }
}

/// `f` at the centres of a `w` x `h` pixel grid over the membrane, row-major, top row first.
fn pixel_centres(w: usize, h: usize, membrane: &Membrane, f: impl Fn(f64, f64) -> f64) -> Vec<f64> {
    (0..w * h)
        .map(|idx| {
            let (r, c) = (idx / w, idx % w);
            let x = membrane.length * (c as f64 + 0.5) / w as f64;
            let y = membrane.width * (h as f64 - r as f64 - 0.5) / h as f64;
            f(x, y)
        })
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::basis::ModalBasis;
    use crate::design::{design, DesignSettings, Modes};

    fn step_channel() -> Target {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("targets/step-channel.png");
        Target::from_image_path(&p, false).unwrap()
    }

    /// A w x h weight: 1, with `zero` (x0, x1, y0, y1 in pixel columns / rows from the top)
    /// set to 0 and everything left of column `lo_col` set to 0.25.
    fn mask(w: usize, h: usize, zero: (usize, usize, usize, usize)) -> Weight {
        let v = (0..w * h)
            .map(|i| {
                let (r, c) = (i / w, i % w);
                if (zero.0..zero.1).contains(&c) && (zero.2..zero.3).contains(&r) {
                    0.0
                } else if c < w / 5 {
                    0.25
                } else {
                    1.0
                }
            })
            .collect();
        Weight::from_pixels(w, h, v).unwrap()
    }

    #[test]
    fn midpoint_rule_is_exact_for_the_m_mode_deformation() {
        // with w = 1 the weighted objective is the unweighted one: the quadratic parts agree
        let t = step_channel();
        let grid = PatchGrid::square(6);
        let membrane = Membrane::default();
        let m = 40;
        let basis = ModalBasis::square(membrane, m, 0.0, None);
        let table = CoefficientTable::new(&t, &membrane);
        let p = SpectralProblem::new(&grid, &basis, table.reader(m, m));
        let ones = Weight::from_pixels(3, 2, vec![1.0; 6]).unwrap();
        let wo = WeightedObjective::new(&p, None, &t, &ones, &membrane).unwrap();
        let op = crate::operator::SpectralQuadratic::new(
            &grid,
            &p.sums,
            membrane.parseval(),
            t.norm_sq(&membrane),
            1.0,
        );
        assert!((wo.c - t.norm_sq(&membrane)).abs() < 1e-12 * wo.c);
        for seed in 0..4usize {
            let a: Vec<f64> = (0..36)
                .map(|i| (((i + 7 * seed) * 37 % 23) as f64 / 11.0) - 1.0)
                .collect();
            let (e1, e2) = (wo.objective(&a), op.objective(&a));
            assert!((e1 - e2).abs() < 1e-11 * e2.abs().max(1.0), "{e1} vs {e2}");
        }
    }

    #[test]
    fn all_ones_is_the_unweighted_design_and_a_zero_region_ignores_the_target() {
        let t = step_channel();
        // fixed modes: auto would choose them from the target, which changes below
        let base = DesignSettings {
            grid: PatchGrid::square(16),
            modes: Modes::Fixed(128),
            ..DesignSettings::default()
        };
        let plain = design(&t, &base).unwrap();
        let ones = DesignSettings {
            weight: Some(Weight::from_pixels(1, 1, vec![1.0]).unwrap()),
            ..base.clone()
        };
        let w1 = design(&t, &ones).unwrap();
        let scale = plain.amplitudes.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for (a, b) in w1.amplitudes.iter().zip(&plain.amplitudes) {
            assert!((a - b).abs() <= 1e-9 * scale, "{a} vs {b}");
        }
        let wr = w1.report.weighted.as_ref().unwrap();
        assert!((wr.weighted_rel_l2_error - plain.report.rel_l2_error).abs() < 1e-8);
        // a zero region: what the target does there does not move the design
        let Target::Image {
            width,
            height,
            values,
        } = &t
        else {
            unreachable!()
        };
        let (w, h) = (*width, *height);
        let zero = (w / 2, w / 2 + w / 4, h / 4, h / 2);
        let masked = DesignSettings {
            weight: Some(mask(w, h, zero)),
            ..base.clone()
        };
        let a = design(&t, &masked).unwrap();
        let mut changed = values.clone();
        for r in zero.2..zero.3 {
            for c in zero.0..zero.1 {
                changed[r * w + c] = 1.0 - changed[r * w + c] + 0.3;
            }
        }
        let t2 = Target::from_pixels(w, h, changed).unwrap();
        let b = design(&t2, &masked).unwrap();
        let scale = a.amplitudes.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let diff = a
            .amplitudes
            .iter()
            .zip(&b.amplitudes)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max);
        assert!(diff <= 1e-8 * scale, "moved by {diff:e} of {scale:e}");
        // and the weight pays off where it counts
        let wa = a.report.weighted.as_ref().unwrap();
        assert!(wa.weighted_rel_l2_error < wa.unweighted_design_weighted_error);
        assert!(wa.iterations.is_some_and(|i| i > 0), "{wa:?}");
    }

    #[test]
    fn a_weighted_design_at_d64_agrees_with_a_dense_weighted_solve() {
        let t = step_channel();
        let Target::Image { width, height, .. } = &t else {
            unreachable!()
        };
        let (w, h) = (*width, *height);
        let weight = mask(w, h, (w / 2, w / 2 + w / 5, h / 3, h / 2));
        let d = 64;
        let m = 2 * d;
        let s = DesignSettings {
            grid: PatchGrid::square(d),
            modes: Modes::Fixed(m),
            weight: Some(weight.clone()),
            ..DesignSettings::default()
        };
        let got = design(&t, &s).unwrap();
        let wr = got.report.weighted.clone().unwrap();
        // the same objective, dense: P = 2H/c from the operator column by column, the gauge
        // (one constant per x-row) filled with the identity so Cholesky applies
        let membrane = Membrane::default();
        let basis = ModalBasis::square(membrane, m, 0.0, None);
        let table = CoefficientTable::new(&t, &membrane);
        let p = SpectralProblem::new(&s.grid, &basis, table.reader(m, m));
        let wo = WeightedObjective::new(&p, None, &t, &weight, &membrane).unwrap();
        // P is numerically singular at D = 64 (the unweighted condition alone is ~1e15), so
        // the dense matrix is formed in the basis that whitens the unweighted Hessian:
        // y = diag(sqrt h1) U a with U the orthonormal DCT-II x DST-II, gauge left out;
        // M = diag(h1^-1/2) U H U^T diag(h1^-1/2) column by column, then Cholesky.
        let n = d * d;
        let cs: Vec<f64> = (0..n).map(|i| col_norm(i % d, d, i / d + 1, d)).collect();
        let keep: Vec<usize> = (0..n).filter(|&i| wo.h1[i] > 0.0).collect();
        let nk = keep.len();
        let from_y = |k: usize| {
            let mut e = vec![0.0; n];
            e[keep[k]] = cs[keep[k]].sqrt() / wo.h1[keep[k]].sqrt();
            synthesise(&s.grid, &e) // U^T e / sqrt(h1) = Phi^T D^-1/2 e / sqrt(h1)
        };
        let to_y = |v: &[f64]| -> Vec<f64> {
            let vh = analyse(&s.grid, v);
            keep.iter()
                .map(|&i| vh[i] / (cs[i].sqrt() * wo.h1[i].sqrt()))
                .collect()
        };
        let mut dense = Mat::<f64>::zeros(nk, nk);
        for k in 0..nk {
            let col = to_y(&wo.apply(&from_y(k)));
            for (i, v) in col.iter().enumerate() {
                dense[(i, k)] = *v;
            }
        }
        for j in 0..nk {
            for i in 0..j {
                let v = 0.5 * (dense[(i, j)] + dense[(j, i)]);
                dense[(i, j)] = v;
                dense[(j, i)] = v;
            }
        }
        let bt = to_y(&wo.b);
        let rhs = Mat::from_fn(nk, 1, |i, _| bt[i]);
        let llt = dense.llt(faer::Side::Lower).expect("positive definite");
        use faer::linalg::solvers::Solve;
        let y = llt.solve(&rhs);
        let mut xs = vec![0.0; n];
        for k in 0..nk {
            let col = from_y(k);
            for (a, c) in xs.iter_mut().zip(&col) {
                *a += y[(k, 0)] * c;
            }
        }
        let (fd, fc) = (wo.objective(&xs), wo.objective(&got.amplitudes));
        eprintln!("D=64 weighted: CG {:?} iterations, residual {:?}; objective CG {fc:.12e} dense {fd:.12e}", wr.iterations, wr.relative_residual);
        assert!(((fc - fd) / fd).abs() < 1e-6, "{fc} vs {fd}");
        // with the floor the problem is well posed: the amplitudes agree too
        let scale = xs.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let dev = xs
            .iter()
            .zip(&got.amplitudes)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        eprintln!("max amplitude difference {dev:.2e} of {scale:.2e}");
        assert!(dev <= 1e-4 * scale, "{dev:e} of {scale:e}");
        // the reported error uses the true weight, and is at most the floored objective's
        assert!(wr.weighted_rel_l2_error.powi(2) <= fc * (1.0 + 1e-9));
    }
}
