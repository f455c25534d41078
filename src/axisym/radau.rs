//! A 3-stage Radau IIA integrator (order 5, L-stable, stiffly accurate) for
//! $M\\,y' = f(y)$ with a diagonal 0/1 mass matrix (an index-1 DAE: the pressure, the
//! tension and the boundary rows are algebraic), on faer's dense LU.
//!
//! Why our own and not a crate's: the systems are $3m$ with $m \le 3n \approx 100$ dense
//! unknowns from spectral collocation, where a sparse or general-purpose solver buys
//! nothing, and the spectral operator's stiffness ($\sim N^8$) wants an L-stable method
//! with the algebraic rows treated exactly. The step is chosen by step doubling: one step
//! of $h$ against two of $h/2$, whose difference is $(1 - 2^{-5})$ of the local error.
//! The simplified Newton iteration of the stages uses $I\otimes M - hA\otimes J$ with $J$
//! at the start of the step.

use faer::linalg::solvers::Solve;
use faer::Mat;

use crate::error::{Error, Result};

/// The problem: $f(y)$ and its Jacobian, and which rows are differential.
pub(crate) trait Dae {
    fn dim(&self) -> usize;
    fn differential(&self, i: usize) -> bool;
    fn rhs(&self, y: &[f64]) -> Vec<f64>;
    fn jacobian(&self, y: &[f64]) -> Mat<f64>;
}

const S6: f64 = 2.449_489_742_783_178;

fn tableau() -> [[f64; 3]; 3] {
    [
        [
            (88.0 - 7.0 * S6) / 360.0,
            (296.0 - 169.0 * S6) / 1800.0,
            (-2.0 + 3.0 * S6) / 225.0,
        ],
        [
            (296.0 + 169.0 * S6) / 1800.0,
            (88.0 + 7.0 * S6) / 360.0,
            (-2.0 - 3.0 * S6) / 225.0,
        ],
        [(16.0 - S6) / 36.0, (16.0 + S6) / 36.0, 1.0 / 9.0],
    ]
}

/// Tolerances and budgets.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Control {
    pub rtol: f64,
    pub atol: f64,
    pub max_steps: usize,
}

/// What the run did.
#[derive(Clone, Debug, Default)]
pub(crate) struct Stats {
    pub steps: usize,
    pub rejected: usize,
    pub newton_failures: usize,
}

/// One Radau step of size `h` from `y`, or `None` when the Newton iteration does not
/// converge.
fn step(dae: &dyn Dae, y: &[f64], jac: &Mat<f64>, h: f64, sc: &[f64]) -> Option<Vec<f64>> {
    let m = dae.dim();
    let a = tableau();
    let mass: Vec<f64> = (0..m)
        .map(|i| if dae.differential(i) { 1.0 } else { 0.0 })
        .collect();
    let big = Mat::from_fn(3 * m, 3 * m, |r, c| {
        let (bi, i) = (r / m, r % m);
        let (bj, j) = (c / m, c % m);
        let mm = if bi == bj && i == j { mass[i] } else { 0.0 };
        mm - h * a[bi][bj] * jac[(i, j)]
    });
    let lu = big.partial_piv_lu();
    let mut z = vec![0.0; 3 * m];
    let mut prev = f64::INFINITY;
    for it in 0..12 {
        let fs: Vec<Vec<f64>> = (0..3)
            .map(|s| {
                let ys: Vec<f64> = (0..m).map(|i| y[i] + z[s * m + i]).collect();
                dae.rhs(&ys)
            })
            .collect();
        if fs.iter().flatten().any(|v| !v.is_finite()) {
            return None;
        }
        let g = Mat::from_fn(3 * m, 1, |r, _| {
            let (s, i) = (r / m, r % m);
            let sum: f64 = (0..3).map(|t| a[s][t] * fs[t][i]).sum();
            -(mass[i] * z[r] - h * sum)
        });
        let dz = lu.solve(&g);
        let mut norm = 0.0f64;
        for r in 0..3 * m {
            z[r] += dz[(r, 0)];
            norm = norm.max((dz[(r, 0)] / sc[r % m]).abs());
        }
        if !norm.is_finite() || (it >= 2 && norm > prev && norm >= 1.0) {
            return None;
        }
        // converged: well below the tolerance, or stalled at the rounding floor of the
        // stage solve while already within it
        let stalled = it >= 1 && norm >= 0.5 * prev && norm < 1.0;
        if norm < 1e-3 || stalled {
            return Some((0..m).map(|i| y[i] + z[2 * m + i]).collect());
        }
        prev = norm;
    }
    None
}

/// Called with each accepted step: its end time, state, size and half-step state.
pub(crate) type OnStep<'a> = dyn FnMut(f64, &[f64], f64, &[f64]) + 'a;

/// Integrates from `y0` at $t = 0$ to each of the sorted `outputs`, returning the state at
/// each; `on_step(t, y)` sees every accepted step.
pub(crate) fn integrate(
    dae: &dyn Dae,
    y0: &[f64],
    outputs: &[f64],
    control: Control,
    on_step: &mut OnStep<'_>,
) -> Result<(Vec<Vec<f64>>, Stats)> {
    let mut stats = Stats::default();
    let mut y = y0.to_vec();
    let mut t = 0.0f64;
    let mut h: f64 = 1e-7;
    let mut out = Vec::with_capacity(outputs.len());
    for &target in outputs {
        while t < target {
            if stats.steps + stats.rejected > control.max_steps {
                return Err(Error::NotConverged(format!(
                    "the transient took more than {} steps before t = {target}",
                    control.max_steps
                )));
            }
            let hh = h.min(target - t);
            let sc: Vec<f64> = y
                .iter()
                .map(|v| control.atol + control.rtol * v.abs())
                .collect();
            let jac = dae.jacobian(&y);
            let full = step(dae, &y, &jac, hh, &sc);
            let mid = step(dae, &y, &jac, 0.5 * hh, &sc);
            let half = mid.as_ref().and_then(|y1| {
                let jac1 = dae.jacobian(y1);
                step(dae, y1, &jac1, 0.5 * hh, &sc)
            });
            let (Some(full), Some(half), Some(mid)) = (full, half, mid) else {
                stats.newton_failures += 1;
                h = 0.25 * hh;
                if h < 1e-14 * target.max(1e-300) {
                    return Err(Error::NotConverged(format!(
                        "the transient's Newton iteration fails at t = {t:e} even for tiny steps"
                    )));
                }
                continue;
            };
            let err = full
                .iter()
                .zip(&half)
                .zip(&sc)
                .map(|((a, b), s)| ((a - b) / s).abs())
                .fold(0.0f64, f64::max)
                / 31.0;
            if err <= 1.0 {
                t += hh;
                if target - t <= 1e-14 * target {
                    t = target;
                }
                y = half;
                stats.steps += 1;
                on_step(t, &y, hh, &mid);
                let grow = if err > 0.0 {
                    (0.9 * err.powf(-1.0 / 6.0)).clamp(0.2, 4.0)
                } else {
                    4.0
                };
                // a step clipped to reach an output time leaves the step size as it was
                h = if hh < h { h } else { hh * grow };
            } else {
                stats.rejected += 1;
                h = hh * (0.9 * err.powf(-1.0 / 6.0)).clamp(0.1, 0.9);
            }
        }
        out.push(y.clone());
    }
    Ok((out, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y1' = -1000 (y1 - cos t) - sin t ... kept autonomous: a stiff linear pair and an
    /// algebraic row z = y1 + y2.
    struct Stiff;
    impl Dae for Stiff {
        fn dim(&self) -> usize {
            3
        }
        fn differential(&self, i: usize) -> bool {
            i < 2
        }
        fn rhs(&self, y: &[f64]) -> Vec<f64> {
            vec![-1000.0 * (y[0] - 1.0), -0.5 * y[1], y[0] + y[1] - y[2]]
        }
        fn jacobian(&self, _y: &[f64]) -> Mat<f64> {
            let mut j = Mat::zeros(3, 3);
            j[(0, 0)] = -1000.0;
            j[(1, 1)] = -0.5;
            j[(2, 0)] = 1.0;
            j[(2, 1)] = 1.0;
            j[(2, 2)] = -1.0;
            j
        }
    }

    #[test]
    fn radau_solves_a_stiff_dae_to_its_tolerance() {
        let control = Control {
            rtol: 1e-10,
            atol: 1e-12,
            max_steps: 10_000,
        };
        let (out, stats) = integrate(
            &Stiff,
            &[0.0, 1.0, 1.0],
            &[0.01, 1.0, 3.0],
            control,
            &mut |_, _, _, _| {},
        )
        .expect("integrates");
        for (y, t) in out.iter().zip([0.01f64, 1.0, 3.0]) {
            let y1 = 1.0 - (-1000.0 * t).exp();
            let y2 = (-0.5 * t).exp();
            assert!((y[0] - y1).abs() < 1e-9, "{} vs {y1}", y[0]);
            assert!((y[1] - y2).abs() < 1e-9);
            assert!((y[2] - y1 - y2).abs() < 1e-9);
        }
        assert!(stats.steps < 400, "{} steps", stats.steps);
    }
}
