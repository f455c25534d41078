//! Preconditioned conjugate gradients, the inner solve of the matrix-free routes.

use crate::vector::dot;

/// Conjugate gradients on $Av = b$ from `v` (`apply` the product with the symmetric
/// positive-definite $A$, `precond` with the preconditioner), to relative residual `tol` or
/// 200 iterations, stopping early where the curvature is not positive: the iterations
/// taken.
pub(crate) fn preconditioned_cg(
    apply: impl Fn(&[f64]) -> Vec<f64>,
    precond: impl Fn(&[f64]) -> Vec<f64>,
    b: &[f64],
    v: &mut [f64],
    tol: f64,
) -> usize {
    let av = apply(v);
    let mut r: Vec<f64> = b.iter().zip(&av).map(|(a, c)| a - c).collect();
    let bn = dot(b, b).sqrt().max(f64::MIN_POSITIVE);
    let mut z = precond(&r);
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    for it in 0..200 {
        if dot(&r, &r).sqrt() <= tol * bn {
            return it;
        }
        let ap = apply(&p);
        let pap = dot(&p, &ap);
        if !(pap > 0.0 && pap.is_finite()) {
            return it;
        }
        let a = rz / pap;
        for ((xi, pi), (ri, api)) in v.iter_mut().zip(&p).zip(r.iter_mut().zip(&ap)) {
            *xi += a * pi;
            *ri -= a * api;
        }
        z = precond(&r);
        let rz2 = dot(&r, &z);
        let beta = rz2 / rz;
        rz = rz2;
        for (pi, zi) in p.iter_mut().zip(&z) {
            *pi = zi + beta * *pi;
        }
    }
    200
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded SPD matrix $A = B^\top B + I$ of size `n`.
    fn spd(n: usize, seed: u64) -> Vec<Vec<f64>> {
        let mut rng = crate::vector::Lcg(seed);
        let b: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..n).map(|_| rng.next()).collect())
            .collect();
        (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        (0..n).map(|k| b[k][i] * b[k][j]).sum::<f64>() + f64::from(u8::from(i == j))
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn conjugate_gradients_solve_an_spd_system_to_the_asked_residual() {
        let n = 30;
        let a = spd(n, 7);
        let apply = |v: &[f64]| -> Vec<f64> { a.iter().map(|row| dot(row, v)).collect() };
        let diag: Vec<f64> = (0..n).map(|i| 1.0 / a[i][i]).collect();
        let precond = |r: &[f64]| -> Vec<f64> { r.iter().zip(&diag).map(|(x, d)| x * d).collect() };
        let b: Vec<f64> = (0..n).map(|i| (i as f64).sin()).collect();
        let mut v = vec![0.0; n];
        let its = preconditioned_cg(apply, precond, &b, &mut v, 1e-12);
        assert!(its > 0 && its < 200, "{its} iterations");
        let r: Vec<f64> = apply(&v).iter().zip(&b).map(|(x, y)| x - y).collect();
        assert!(dot(&r, &r).sqrt() <= 1e-12 * dot(&b, &b).sqrt());
        // from the answer, no iteration is taken
        let mut w = v.clone();
        let apply = |v: &[f64]| -> Vec<f64> { a.iter().map(|row| dot(row, v)).collect() };
        let precond = |r: &[f64]| -> Vec<f64> { r.to_vec() };
        assert_eq!(preconditioned_cg(apply, precond, &b, &mut w, 1e-10), 0);
    }

    #[test]
    fn conjugate_gradients_stop_on_non_positive_curvature() {
        // A = -I: the first direction has negative curvature, and v is left where it was
        let apply = |v: &[f64]| -> Vec<f64> { v.iter().map(|x| -x).collect() };
        let precond = |r: &[f64]| -> Vec<f64> { r.to_vec() };
        let mut v = vec![0.0; 3];
        assert_eq!(
            preconditioned_cg(apply, precond, &[1.0, 2.0, 3.0], &mut v, 1e-12),
            0
        );
        assert!(v.iter().all(|x| *x == 0.0));
    }
}
