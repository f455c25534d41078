//! Solvers for the normal equations $A a = b$ (eq. 5.3).
//!
//! **Gauge** (default). $A$ has rank $(D_x-1)D_y$: adding a constant to every patch of an
//! x-row changes no deformation, so $\mathbf 1_{D_x}\otimes e_q$ spans the null space. Let
//! $Q\in\mathbb R^{D_x\times(D_x-1)}$ be the orthonormal Helmert basis of
//! $\mathbf 1^\perp$; with $a = (I_{D_y}\otimes Q)\\,\hat a$ the reduced Gram matrix
//! $\hat A$ (assembled from $\hat X = XQ$, see [`crate::problem::gram`]) is positive definite and
//! $\hat A\hat a = \hat b$ is solved by Cholesky ([`cholesky_solve`]). The result is the minimum-norm solution:
//! it is orthogonal to the null space, i.e. it sums to zero along every x-row.
//!
//! **Eigenvalue threshold** (the paper's route). $A = V\Lambda V^\top$; eigenvalues at or
//! below MATLAB `lsqminnorm`'s default tolerance $\max(\text{size}(A))\\,\epsilon\\,\\|A\\|\_2$
//! are dropped and $a = \sum_{\lambda_k>\text{tol}} v_k v_k^\top b/\lambda_k$.
//!
//! The other methods of [`Method`] (normal, orthogonal, Tikhonov) are in
//! [`crate::solvers::methods`].

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    cholesky_in_place, cholesky_in_place_scratch, LltRegularization,
};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{Mat, Par, Side, Spec};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// How the least-squares system is solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Cholesky of the full, singular $A$ without gauge removal: expected to break down.
    Normal,
    /// The paper's route: eigen-decomposition, drop eigenvalues under lsqminnorm's tolerance.
    EigThreshold,
    /// Exact gauge removal and Cholesky of the reduced system.
    Gauge,
    /// Exact gauge removal solved without forming $A$: a QR of the square-root factor.
    Orthogonal,
    /// Ridge-regularised least squares, weight from the L-curve or given.
    Tikhonov,
    /// The exact decoupling of a uniform grid in a DCT-II x DST-II basis
    /// ([`crate::problem::spectral`]): $D_xD_y$ scalar problems, $O(M^2 + D^2\log D)$.
    #[default]
    Spectral,
}

impl Method {
    /// Every method, in the order reports list them.
    pub const ALL: [Method; 6] = [
        Method::Spectral,
        Method::Normal,
        Method::EigThreshold,
        Method::Gauge,
        Method::Orthogonal,
        Method::Tikhonov,
    ];

    /// The CLI / report name.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Normal => "normal",
            Method::EigThreshold => "eig-threshold",
            Method::Gauge => "gauge",
            Method::Orthogonal => "orthogonal",
            Method::Tikhonov => "tikhonov",
            Method::Spectral => "spectral",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = Error;
    fn from_str(s: &str) -> Result<Method> {
        if s == "bounded" {
            return Err(Error::Invalid(
                "a bounded design is a scene's: run `eoshape design --scene SCENE.toml` (no --method)"
                    .into(),
            ));
        }
        Method::ALL
            .iter()
            .find(|m| m.name() == s)
            .copied()
            .ok_or_else(|| {
                Error::Invalid(format!(
                    "unknown method '{s}' (expected spectral, normal, eig-threshold, gauge, orthogonal or tikhonov)"
                ))
            })
    }
}

/// The orthonormal Helmert basis of the complement of $\mathbf 1$ in $\mathbb R^n$:
/// column $k$ is $(e_1+\dots+e_{k+1} - (k+1)e_{k+2})/\sqrt{(k+1)(k+2)}$.
pub(crate) fn helmert(n: usize) -> Mat<f64> {
    Mat::from_fn(n, n.saturating_sub(1), |p, k| {
        let kk = (k + 1) as f64;
        let norm = (kk * (kk + 1.0)).sqrt();
        if p <= k {
            1.0 / norm
        } else if p == k + 1 {
            -kk / norm
        } else {
            0.0
        }
    })
}

/// Output of a solve: the unknowns, the rank used and anything the user must know.
pub(crate) struct Solution {
    pub x: Vec<f64>,
    pub rank: usize,
    pub warnings: Vec<String>,
    /// An estimate of the condition number of the system solved.
    pub condition: Option<f64>,
}

/// Hager's (Higham's LAPACK `xLACON`, two sweeps) estimate of $\\|M^{-1}\\|\_1$ from solves with $M$ and
/// $M^\top$: a lower bound, usually within a small factor.
pub(crate) fn inverse_norm1_estimate(
    n: usize,
    solve: impl Fn(&mut Mat<f64>),
    solve_transpose: impl Fn(&mut Mat<f64>),
) -> f64 {
    if n == 0 {
        return 0.0;
    }
    let mut x = Mat::from_fn(n, 1, |_, _| 1.0 / n as f64);
    let mut est = 0.0;
    for _ in 0..2 {
        let mut y = x.clone();
        solve(&mut y);
        est = (0..n).map(|i| y[(i, 0)].abs()).sum::<f64>();
        let mut z = Mat::from_fn(n, 1, |i, _| if y[(i, 0)] >= 0.0 { 1.0 } else { -1.0 });
        solve_transpose(&mut z);
        let (j, zmax) = (0..n).fold((0, 0.0f64), |(j, m), i| {
            if z[(i, 0)].abs() > m {
                (i, z[(i, 0)].abs())
            } else {
                (j, m)
            }
        });
        let ztx: f64 = (0..n).map(|i| z[(i, 0)] * x[(i, 0)]).sum();
        if zmax <= ztx {
            break;
        }
        x = Mat::from_fn(n, 1, |i, _| if i == j { 1.0 } else { 0.0 });
    }
    est
}

/// $\\|A\\|\_1$, the largest column sum.
pub(crate) fn norm1(a: &Mat<f64>) -> f64 {
    (0..a.ncols())
        .map(|j| a.col_as_slice(j).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
}

/// Cholesky factorisation and solve in place; `Err(())` on breakdown. Returns the
/// solution and the 1-norm condition estimate $\\|A\\|\_1\\,\mathrm{est}\\|A^{-1}\\|\_1$.
pub(crate) fn cholesky_solve(
    mut a: Mat<f64>,
    b: &[f64],
) -> std::result::Result<(Vec<f64>, f64), ()> {
    let n = a.nrows();
    let anorm = norm1_lower_symmetric(&a);
    let par = crate::resources::par_for(n);
    let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(n, par, Spec::default()));
    cholesky_in_place(
        a.as_mut(),
        LltRegularization::default(),
        par,
        MemStack::new(&mut mem),
        Spec::default(),
    )
    .map_err(|_| ())?;
    let l = a.as_ref();
    let chol = |v: &mut Mat<f64>| {
        solve_lower_triangular_in_place(l, v.as_mut(), par);
        solve_upper_triangular_in_place(l.transpose(), v.as_mut(), par);
    };
    let mut x = Mat::from_fn(n, 1, |i, _| b[i]);
    chol(&mut x);
    let cond = anorm * inverse_norm1_estimate(n, chol, chol);
    Ok(((0..n).map(|i| x[(i, 0)]).collect(), cond))
}

/// $\\|A\\|\_1$ of a symmetric matrix of which only the lower triangle is trusted.
fn norm1_lower_symmetric(a: &Mat<f64>) -> f64 {
    let n = a.nrows();
    let mut sums = vec![0.0; n];
    for j in 0..n {
        let col = &a.col_as_slice(j)[j..];
        sums[j] += col[0].abs();
        for (s, v) in sums[j + 1..].iter_mut().zip(&col[1..]) {
            *s += v.abs();
        }
        sums[j] += col[1..].iter().map(|v| v.abs()).sum::<f64>();
    }
    sums.into_iter().fold(0.0, f64::max)
}

/// [`relative_residual`] of a dense symmetric positive semi-definite system.
pub(crate) fn residual_check(a: &Mat<f64>, x: &[f64], b: &[f64]) -> f64 {
    let norm = spd_norm2(a.nrows(), &|v| matvec(a, v));
    relative_residual(&matvec(a, x), x, b, norm)
}

/// $\\|A\\|\_2$ of a symmetric positive semi-definite operator of order `n`: 30 power
/// steps from a fixed start, the last Rayleigh quotient. It converges from below (a
/// lower estimate makes [`relative_residual`] err high, never low); the exact norm when
/// the top eigenvalue is well separated, within a few per cent otherwise.
pub(crate) fn spd_norm2(n: usize, apply: &dyn Fn(&[f64]) -> Vec<f64>) -> f64 {
    if n == 0 {
        return 0.0;
    }
    // a start no eigenvector of a patch problem is orthogonal to in practice
    let mut v: Vec<f64> = (0..n)
        .map(|i| 1.0 + 0.25 * (i as f64 * 0.7).sin())
        .collect();
    let mut lambda = 0.0;
    for _ in 0..30 {
        let nv = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if !(nv > 0.0 && nv.is_finite()) {
            break;
        }
        for x in &mut v {
            *x /= nv;
        }
        let w = apply(&v);
        lambda = v.iter().zip(&w).map(|(a, b)| a * b).sum::<f64>();
        v = w;
    }
    lambda.max(0.0)
}

/// $Ax$, sequentially.
pub(crate) fn matvec(a: &Mat<f64>, x: &[f64]) -> Vec<f64> {
    let mut y = faer::Col::<f64>::zeros(a.nrows());
    faer::linalg::matmul::matmul(
        y.as_mut(),
        faer::Accum::Replace,
        a.as_ref(),
        faer::ColRef::from_slice(x),
        1.0,
        Par::Seq,
    );
    y.iter().copied().collect()
}

/// The one residual every dense route reports: the normwise backward error
/// $$\eta = \frac{\\|Ax - b\\|\_2}{\\|A\\|\_2\\,\\|x\\|\_2 + \\|b\\|\_2}$$
/// for a given $Ax$ and $\\|A\\|\_2$ ([`spd_norm2`]; the spectral route's diagonal system
/// has it exactly). Of order $\epsilon$ for a backward-stable solve; a route warns above
/// [`crate::solvers::methods::RESIDUAL_WARNING`].
pub(crate) fn relative_residual(ax: &[f64], x: &[f64], b: &[f64], anorm: f64) -> f64 {
    let r = ax
        .iter()
        .zip(b)
        .map(|(l, r)| (l - r).powi(2))
        .sum::<f64>()
        .sqrt();
    let nx = x.iter().map(|v| v * v).sum::<f64>().sqrt();
    let nb = b.iter().map(|v| v * v).sum::<f64>().sqrt();
    r / (anorm * nx + nb).max(f64::MIN_POSITIVE)
}

/// The paper's minimum-norm solve by eigenvalue thresholding.
pub(crate) fn solve_eig_threshold(a: &Mat<f64>, b: &[f64]) -> Result<Solution> {
    let n = a.nrows();
    let (s, u) = eigen(a)?;
    let lmax = (0..n).map(|k| s[k].abs()).fold(0.0, f64::max);
    let tol = n as f64 * f64::EPSILON * lmax;
    let mut x = vec![0.0; n];
    let mut rank = 0;
    let mut smallest_kept = f64::INFINITY;
    for k in 0..n {
        if s[k] > tol {
            rank += 1;
            smallest_kept = smallest_kept.min(s[k]);
            let proj: f64 = (0..n).map(|i| u[(i, k)] * b[i]).sum::<f64>() / s[k];
            for (i, xi) in x.iter_mut().enumerate() {
                *xi += u[(i, k)] * proj;
            }
        }
    }
    Ok(Solution {
        x,
        rank,
        warnings: vec![],
        condition: (rank > 0).then(|| lmax / smallest_kept),
    })
}

/// The eigen-decomposition of a symmetric matrix: (values ascending, vectors).
pub(crate) fn eigen(a: &Mat<f64>) -> Result<(Vec<f64>, Mat<f64>)> {
    let evd = a
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| Error::LinearAlgebra(format!("eigen-decomposition failed: {e:?}")))?;
    let s = evd.S().column_vector();
    Ok(((0..a.nrows()).map(|k| s[k]).collect(), evd.U().to_owned()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded stream of values in [-1, 1).
    fn lcg(seed: u64) -> impl FnMut() -> f64 {
        let mut rng = crate::vector::Lcg(seed);
        rng.next();
        move || rng.next()
    }

    #[test]
    #[expect(
        clippy::float_cmp,
        reason = "the 2-norm of an empty matrix is exactly zero"
    )]
    fn the_power_estimate_of_the_2_norm_is_a_lower_bound_near_the_top_eigenvalue() {
        // seeded SPD matrices B B^T + shift of several sizes and spreads, against the exact
        // largest eigenvalue
        for seed in 0..8u64 {
            let n = [4usize, 17, 40, 90][seed as usize % 4];
            let mut r = lcg(seed + 100);
            let b = Mat::from_fn(n, n, |_, _| r());
            let mut a = &b * b.transpose();
            for i in 0..n {
                a[(i, i)] += 1e-3 * seed as f64;
            }
            let exact = a
                .self_adjoint_eigenvalues(faer::Side::Lower)
                .expect("eigenvalues")
                .into_iter()
                .fold(0.0, f64::max);
            let est = spd_norm2(n, &|v| matvec(&a, v));
            assert!(est <= exact * (1.0 + 1e-12), "seed {seed}: {est} > {exact}");
            assert!(est >= 0.95 * exact, "seed {seed}: {est} against {exact}");
        }
        assert_eq!(spd_norm2(0, &|v| v.to_vec()), 0.0);
    }

    #[test]
    fn the_condition_estimate_is_a_lower_bound_within_a_small_factor_of_the_exact_one() {
        // exact |R^-1|_1 from R X = I, against Hager's estimate, on seeded upper-triangular
        // matrices graded to condition numbers up to ~1e12 (a constant scaling of the
        // estimate, up or down, fails one of the two bounds); then the SPD route's
        // |A|_1 est|A^-1|_1 against the exact kappa_1
        let mut worst = f64::INFINITY;
        for seed in 0..12u64 {
            let n = [5usize, 20, 60][seed as usize % 3];
            let mut r = lcg(seed);
            let grade = (seed % 4) as f64 * 4.0;
            // R = U D: U unit-diagonal-ish with small random entries, D graded to 10^-grade
            let d = |j: usize| 10f64.powf(-grade * j as f64 / n as f64);
            let rm = Mat::from_fn(n, n, |i, j| match i.cmp(&j) {
                std::cmp::Ordering::Equal => (1.0 + 0.5 * r()) * d(j),
                std::cmp::Ordering::Less => r() * 2.0 / n as f64 * d(j),
                std::cmp::Ordering::Greater => 0.0,
            });
            let mut inv = Mat::<f64>::identity(n, n);
            solve_upper_triangular_in_place(rm.as_ref(), inv.as_mut(), faer::Par::Seq);
            let exact = norm1(&inv);
            let est = inverse_norm1_estimate(
                n,
                |v| solve_upper_triangular_in_place(rm.as_ref(), v.as_mut(), faer::Par::Seq),
                |v| solve_lower_triangular_in_place(rm.transpose(), v.as_mut(), faer::Par::Seq),
            );
            assert!(est <= exact * (1.0 + 1e-9), "seed {seed}: {est} > {exact}");
            eprintln!(
                "n = {n}, grade {grade}: |R^-1|_1 = {exact:.3e}, estimate {:.4} of it",
                est / exact
            );
            worst = worst.min(est / exact);
        }
        assert!(worst >= 0.3, "estimate fell to {worst} of the exact norm");
        for seed in 0..6u64 {
            let n = 30;
            let mut r = lcg(100 + seed);
            let b = Mat::from_fn(n, n, |_, _| r());
            let scale = 10f64.powi(-(seed as i32));
            let a = &b * b.transpose() + Mat::<f64>::identity(n, n) * faer::Scale(scale);
            let rhs = vec![1.0; n];
            let (_, cond) = cholesky_solve(a.clone(), &rhs).expect("positive definite");
            let mut inv = Mat::<f64>::zeros(n, n);
            for j in 0..n {
                let mut e = vec![0.0; n];
                e[j] = 1.0;
                let (col, _) = cholesky_solve(a.clone(), &e).expect("positive definite");
                for i in 0..n {
                    inv[(i, j)] = col[i];
                }
            }
            let exact = norm1(&a) * norm1(&inv);
            assert!(
                cond <= exact * (1.0 + 1e-6) && cond >= 0.3 * exact,
                "seed {seed}: {cond:e} vs exact {exact:e}"
            );
        }
    }

    #[test]
    fn helmert_is_an_orthonormal_basis_of_the_complement_of_ones() {
        for n in [2usize, 3, 7, 28] {
            let q = helmert(n);
            let qtq = q.transpose() * &q;
            for i in 0..n - 1 {
                let col_sum: f64 = (0..n).map(|p| q[(p, i)]).sum();
                assert!(col_sum.abs() < 1e-13);
                for j in 0..n - 1 {
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((qtq[(i, j)] - want).abs() < 1e-13);
                }
            }
        }
    }

    #[test]
    fn eig_threshold_is_minimum_norm_on_a_singular_system() {
        // A = v v^T + w w^T in R^3 (rank 2), b in its range: the min-norm solution is
        // orthogonal to the null space.
        let a = Mat::from_fn(3, 3, |i, j| {
            let v = [1.0, 2.0, 0.0];
            let w = [0.0, 1.0, 1.0];
            v[i] * v[j] + w[i] * w[j]
        });
        let b = [1.0, 3.0, 1.0];
        let s = solve_eig_threshold(&a, &b).expect("evd");
        assert_eq!(s.rank, 2);
        // null vector of A: orthogonal to v and w
        let null = [2.0, -1.0, 1.0];
        let dot: f64 = s.x.iter().zip(null).map(|(x, n)| x * n).sum();
        assert!(dot.abs() < 1e-12);
        let ax: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a[(i, j)] * s.x[j]).sum())
            .collect();
        for (l, r) in ax.iter().zip(b) {
            assert!((l - r).abs() < 1e-12);
        }
    }
}
