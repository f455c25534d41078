//! The paper's route, kept as a reference and a benchmark baseline: every patch response
//! $d_i$ evaluated on an $N\times N$ grid of nodes, and $A_{ij} = \int\\!\\!\int d_i d_j$,
//! $b_i = \int\\!\\!\int d_i\\, t$ by the 2-D trapezoid rule (the target sampled at the nodes).
//!
//! For fields truncated at $M < N - 1$ modes the trapezoid rule integrates every product
//! $\sin(mx)\sin(m'x)$ exactly, so on such a case it must agree with the Parseval
//! assembly to rounding; for the image target it does not (the rule samples the jumps).

use faer::Mat;

use crate::model::basis::ModalBasis;
use crate::model::field::{nodes, ModalField};
use crate::model::patches::{patch_response, PatchGrid};
use crate::target::Target;

/// $(A, b)$ of the full (not gauge-reduced) system by trapezoid quadrature on `n` nodes.
/// Unknown $(p, q)$ has index $qD_x + p$, as in the Parseval assembly.
pub fn quadrature_gram(
    grid: &PatchGrid,
    basis: &ModalBasis,
    target: &Target,
    n: usize,
) -> (Mat<f64>, Vec<f64>) {
    let m = &basis.membrane;
    let xs = nodes(n, m.length);
    let ys = nodes(n, m.width);
    let wx = trapezoid_weights(n, m.length);
    let wy = trapezoid_weights(n, m.width);
    let npatch = grid.len();
    // Phi: patch x node, each row one patch response sampled on the grid.
    let mut phi = Mat::<f64>::zeros(npatch, n * n);
    for q in 0..grid.ny {
        for p in 0..grid.nx {
            let patch = grid.patch(m, p, q);
            let field = ModalField {
                membrane: *m,
                coeffs: patch_response(basis, &[patch], &[1.0]),
            };
            let g = field.evaluate(n, n);
            let i = q * grid.nx + p;
            for iy in 0..n {
                for ix in 0..n {
                    phi[(i, iy * n + ix)] = g.at(ix, iy);
                }
            }
        }
    }
    let w: Vec<f64> = (0..n * n).map(|k| wx[k % n] * wy[k / n]).collect();
    let phiw = Mat::from_fn(npatch, n * n, |i, k| phi[(i, k)] * w[k]);
    let a = &phiw * phi.transpose();
    let t: Vec<f64> = (0..n * n)
        .map(|k| target.value_at(m, xs[k % n], ys[k / n]))
        .collect();
    let b = (0..npatch)
        .map(|i| (0..n * n).map(|k| phiw[(i, k)] * t[k]).sum())
        .collect();
    (a, b)
}

fn trapezoid_weights(n: usize, l: f64) -> Vec<f64> {
    let h = l / (n - 1) as f64;
    (0..n)
        .map(|i| if i == 0 || i == n - 1 { 0.5 * h } else { h })
        .collect()
}
