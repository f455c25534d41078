//! Chebyshev collocation for even functions of $r$ on $[0, R]$.
//!
//! The Chebyshev points $x_j = \cos(\pi j/N)$, $j = 0..N$, with $N$ odd, are symmetric
//! about 0 and miss it; an axisymmetric field is even in $r$ (its derivative odd), so it
//! is held by its values at the $n = (N+1)/2$ points $r_j = R x_j > 0$ and its mirror
//! values are the same (or opposite, for an odd field). The differentiation matrices of
//! the full grid fold onto these points:
//! $$D^{e}\_{ij} = D_{ij} + D_{i,N-j}$$
//! for an even function (the pressure, the tension and the flux $q = r(\dots)$ are even
//! too). Regularity at $r = 0$ ($\partial_r d = \partial_r T_r = 0$)
//! holds by construction, and $1/r$ is never evaluated at 0.

use faer::Mat;
use std::f64::consts::PI;

/// The folded grid and its operators.
#[derive(Clone, Debug)]
pub(crate) struct EvenGrid {
    /// $n$ points $r_0 = R > r_1 > \dots > r_{n-1} > 0$.
    pub r: Vec<f64>,
    pub radius: f64,
    /// $\partial_r$ of an even function (values are of an odd one).
    pub de: Mat<f64>,
    /// $\partial_r^2$ of an even function.
    pub de2: Mat<f64>,
    /// The full grid's size $N + 1$.
    full: usize,
}

/// Trefethen's `cheb`: the $(N+1)\times(N+1)$ differentiation matrix on $x_j = \cos(\pi j/N)$,
/// diagonal by the negative-sum trick.
fn cheb(nn: usize) -> (Vec<f64>, Mat<f64>) {
    let x: Vec<f64> = (0..=nn)
        .map(|j| (PI * j as f64 / nn as f64).cos())
        .collect();
    let c = |j: usize| {
        let s = if j % 2 == 0 { 1.0 } else { -1.0 };
        if j == 0 || j == nn {
            2.0 * s
        } else {
            s
        }
    };
    let mut d = Mat::<f64>::zeros(nn + 1, nn + 1);
    for i in 0..=nn {
        let mut sum = 0.0;
        for j in 0..=nn {
            if i != j {
                // x_i - x_j as a product of sines (no cancellation)
                let diff = -2.0
                    * (PI * (i + j) as f64 / (2.0 * nn as f64)).sin()
                    * (PI * (i as f64 - j as f64) / (2.0 * nn as f64)).sin();
                let v = c(i) / c(j) / diff;
                d[(i, j)] = v;
                sum += v;
            }
        }
        d[(i, i)] = -sum;
    }
    (x, d)
}

impl EvenGrid {
    /// The grid of `n` positive points on $[0, R]$ ($N = 2n - 1$).
    pub fn new(n: usize, radius: f64) -> EvenGrid {
        let nn = 2 * n - 1;
        let (x, d) = cheb(nn);
        let d2 = &d * &d;
        let s = 1.0 / radius;
        let fold = |m: &Mat<f64>, sign: f64, scale: f64| {
            Mat::from_fn(n, n, |i, j| scale * (m[(i, j)] + sign * m[(i, nn - j)]))
        };
        EvenGrid {
            r: x[..n].iter().map(|v| radius * v).collect(),
            radius,
            de: fold(&d, 1.0, s),
            de2: fold(&d2, 1.0, s * s),
            full: nn + 1,
        }
    }

    pub fn len(&self) -> usize {
        self.r.len()
    }

    /// The even interpolant of `values` at `rr` (barycentric formula on the full grid).
    pub fn eval_even(&self, values: &[f64], rr: f64) -> f64 {
        self.eval(values, rr, 1.0)
    }

    fn eval(&self, values: &[f64], rr: f64, sign: f64) -> f64 {
        let nn = self.full - 1;
        let x = rr / self.radius;
        let n = self.len();
        let (mut num, mut den) = (0.0, 0.0);
        for j in 0..=nn {
            let xj = (PI * j as f64 / nn as f64).cos();
            let v = if j < n {
                values[j]
            } else {
                sign * values[nn - j]
            };
            if (x - xj).abs() < 1e-15 {
                return v;
            }
            let mut w = if j % 2 == 0 { 1.0 } else { -1.0 };
            if j == 0 || j == nn {
                w *= 0.5;
            }
            let t = w / (x - xj);
            num += t * v;
            den += t;
        }
        num / den
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folded_derivatives_of_even_functions_are_spectrally_accurate() {
        let g = EvenGrid::new(9, 2.0);
        // even: cos(r) ~ entire; odd: sin(r)
        let e: Vec<f64> = g.r.iter().map(|r| (1.3 * r).cos()).collect();
        for (i, r) in g.r.iter().enumerate() {
            let de: f64 = (0..9).map(|j| g.de[(i, j)] * e[j]).sum();
            let de2: f64 = (0..9).map(|j| g.de2[(i, j)] * e[j]).sum();
            assert!((de + 1.3 * (1.3 * r).sin()).abs() < 1e-10, "{de}");
            assert!((de2 + 1.69 * (1.3 * r).cos()).abs() < 1e-9, "{de2}");
        }
        assert!((g.eval_even(&e, 0.0) - 1.0).abs() < 1e-12);
        assert!((g.eval_even(&e, 0.37) - (1.3f64 * 0.37).cos()).abs() < 1e-12);
    }
}
