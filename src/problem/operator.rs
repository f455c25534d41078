//! The spectral design's objective as an operator on patch amplitudes: exact, with no Gram
//! matrix.
//!
//! With $\hat a = \Phi a = C^\top a S$ the DCT-II × DST-II of the amplitudes and $N$, $K$ the
//! class sums of [`crate::problem::spectral`], the squared relative error over the solve's modes is
//! (Parseval, eq. 5.1, with $w = l_xl_y/4$ and $c = \\|t\\|^2$)
//! $$E(a) = 1 + \frac{w}{c}\sum_{jl}\big(K_{jl}\hat a_{jl}^2 - 2N_{jl}\hat a_{jl}\big)
//!   = \tfrac12 a^\top P a + q^\top a + 1,\qquad
//!   P = \Phi^\top\operatorname{diag}(h)\\,\Phi,\quad h = \frac{2w}{c}K,\quad
//!   q = -\frac{2w}{c}\Phi^\top N.$$
//! The rows of $\Phi$ are orthogonal, $\Phi\Phi^\top = \operatorname{diag}(c_js_l)$, so
//! $\Phi^\top v = \Phi^{-1}[c_js_lv_{jl}]$ and every product with $P$ is two transforms.
//!
//! **Dense $P$ in $O(D^4)$.** With $\theta_p = (2p+1)\pi/(2D_x)$ (0-based $p$),
//! $\cos j\theta_p\cos j\theta_{p'} = \tfrac12[\cos\tfrac{j(p-p')\pi}{D_x} + \cos\tfrac{j(p+p'+1)\pi}{D_x}]$
//! and $\sin l\varphi_q\sin l\varphi_{q'} = \tfrac12[\cos\tfrac{l(q-q')\pi}{D_y} - \cos\tfrac{l(q+q'+1)\pi}{D_y}]$,
//! so every entry of $P$ is a sum of four values of
//! $G_{qq'}(k) = \sum_j m_j(q,q')\cos\tfrac{jk\pi}{D_x}$, $m_j(q,q') = \tfrac12[H_j(|q-q'|) - H_j(q+q'+1)]$,
//! $H_j(k) = \sum_l h_{jl}\cos\tfrac{lk\pi}{D_y}$: no $n^3$ product.

use faer::Mat;
use std::f64::consts::PI;

use crate::model::aliasing::{analyse, class_norms, synthesise};
use crate::model::patches::PatchGrid;
use crate::problem::spectral::Sums;

/// $E(a) = \tfrac12a^\top Pa + q^\top a + 1$ of the module docs, for amplitudes scaled by
/// `scale` ($a = \kappa x$: the operator acts on $x$).
#[derive(Clone, Debug)]
pub(crate) struct SpectralQuadratic {
    pub grid: PatchGrid,
    /// $\kappa^2 h_{jl}$ at `(l-1) D_x + j` (0 on the gauge class).
    h: Vec<f64>,
    /// $\kappa\\,\tfrac{2w}{c}N_{jl}$.
    g: Vec<f64>,
    /// $q = -\Phi^\top g$ in patch space.
    pub q: Vec<f64>,
    /// The eigenvalues $\mu_{jl} = h_{jl}c_js_l$ of $P$ (module docs of
    /// [`crate::solvers::splitting`]).
    mu: Vec<f64>,
    /// $\sqrt{c_js_l}$: $Ux = \operatorname{diag}(c_js_l)^{-1/2}\Phi x$ is orthogonal.
    cs_sqrt: Vec<f64>,
}

impl SpectralQuadratic {
    /// The operator of the class sums `sums` with Parseval weight `w` and $c = \\|t\\|^2$, in
    /// the unknowns $x = a/\kappa$.
    pub fn new(grid: &PatchGrid, sums: &Sums, w: f64, c: f64, kappa: f64) -> SpectralQuadratic {
        let dx = grid.nx;
        let f = 2.0 * w / c;
        let h = sums.denom_scaled(dx, f * kappa * kappa);
        let g: Vec<f64> = sums
            .numer
            .iter()
            .enumerate()
            .map(|(i, n)| if i % dx == 0 { 0.0 } else { f * n * kappa })
            .collect();
        let cs = class_norms(grid);
        let q: Vec<f64> = adjoint(grid, &g, &cs).iter().map(|v| -v).collect();
        let mu = h.iter().zip(&cs).map(|(a, b)| a * b).collect();
        let cs_sqrt = cs.iter().map(|v| v.sqrt()).collect();
        SpectralQuadratic {
            grid: *grid,
            h,
            g,
            q,
            mu,
            cs_sqrt,
        }
    }

    /// The operator $U^\top\operatorname{diag}(\mu)U$ of the eigenvalues `mu` alone (layout of
    /// [`SpectralQuadratic::eigenvalues`]), with no linear term: the unweighted part of a
    /// weighted objective, whose shifted inverse preconditions it.
    pub fn from_eigenvalues(grid: &PatchGrid, mu: &[f64]) -> SpectralQuadratic {
        let cs = class_norms(grid);
        let h = mu
            .iter()
            .zip(&cs)
            .map(|(m, c)| if *c > 0.0 { m / c } else { 0.0 })
            .collect();
        SpectralQuadratic {
            grid: *grid,
            h,
            g: vec![0.0; mu.len()],
            q: vec![0.0; mu.len()],
            mu: mu.to_vec(),
            cs_sqrt: cs.iter().map(|v| v.sqrt()).collect(),
        }
    }

    /// The operator of $E(x) + \nu\\|x\\|^2$: $P + 2\nu I$, the same eigenbasis, every
    /// eigenvalue raised by $2\nu$ (in the transform $\\|x\\|^2 = \sum_{jl}\hat x_{jl}^2/(c_js_l)$,
    /// so $h_{jl}$ gains $2\nu/(c_js_l)$, the gauge class too).
    pub fn shifted(&self, nu: f64) -> SpectralQuadratic {
        let cs = class_norms(&self.grid);
        SpectralQuadratic {
            h: self
                .h
                .iter()
                .zip(&cs)
                .map(|(h, c)| h + 2.0 * nu / c)
                .collect(),
            mu: self.mu.iter().map(|m| m + 2.0 * nu).collect(),
            ..self.clone()
        }
    }

    /// The operator whose matrix is the pseudo-inverse $P^+ = U^\top\operatorname{diag}(\mu^+)U$
    /// ($\mu^+ = 1/\mu$ where $\mu > 0$, else 0): in the transform
    /// $P^+ = \Phi^\top\operatorname{diag}(1/(h_{jl}c_j^2s_l^2))\\,\Phi$, so its
    /// [`SpectralQuadratic::table`] gives every entry of $P^+$. Its linear term is not
    /// meaningful.
    pub fn pseudo_inverse(&self) -> SpectralQuadratic {
        let cs = class_norms(&self.grid);
        let h: Vec<f64> = self
            .h
            .iter()
            .zip(&cs)
            .map(|(h, c)| if *h > 0.0 { 1.0 / (h * c * c) } else { 0.0 })
            .collect();
        let mu = self
            .mu
            .iter()
            .map(|m| if *m > 0.0 { 1.0 / m } else { 0.0 })
            .collect();
        SpectralQuadratic {
            h,
            mu,
            ..self.clone()
        }
    }

    /// The diagonal of $P^+$ ($P^{-1}$ when every eigenvalue is positive, a shifted
    /// operator), read off the table of [`SpectralQuadratic::pseudo_inverse`].
    pub fn inverse_diagonal(&self) -> Vec<f64> {
        let t = self.pseudo_inverse().table();
        (0..self.len()).map(|i| t.entry(i, i)).collect()
    }

    /// Number of unknowns.
    pub fn len(&self) -> usize {
        self.q.len()
    }

    /// $Px = \Phi^{-1}[\mu\\,\Phi x]$: two transforms.
    pub fn apply(&self, x: &[f64]) -> Vec<f64> {
        let xh = analyse(&self.grid, x);
        let v: Vec<f64> = xh.iter().zip(&self.mu).map(|(a, m)| a * m).collect();
        synthesise(&self.grid, &v)
    }

    /// $P^+x$ in the eigenbasis, $U^\top\operatorname{diag}(\mu^+)Ux$: two transforms
    /// ($P^{-1}x$ when every eigenvalue is positive; the null space of an unshifted
    /// operator, its gauge, is sent to zero).
    pub fn apply_inverse(&self, x: &[f64]) -> Vec<f64> {
        let mut w = self.modes_of(x);
        for (a, m) in w.iter_mut().zip(&self.mu) {
            *a = if *m > 0.0 { *a / m } else { 0.0 };
        }
        self.patches_of(&w)
    }

    /// $g = Px + q$, the gradient of $E$ at $x$.
    pub fn gradient(&self, x: &[f64]) -> Vec<f64> {
        let mut g = self.apply(x);
        for (a, b) in g.iter_mut().zip(&self.q) {
            *a += b;
        }
        g
    }

    /// $Ux$, the coordinates of $x$ in the orthonormal eigenbasis of $P$.
    pub fn modes_of(&self, x: &[f64]) -> Vec<f64> {
        let mut v = analyse(&self.grid, x);
        for (a, c) in v.iter_mut().zip(&self.cs_sqrt) {
            *a /= c;
        }
        v
    }

    /// $U^\top w$, the inverse of [`SpectralQuadratic::modes_of`].
    pub fn patches_of(&self, w: &[f64]) -> Vec<f64> {
        let v: Vec<f64> = w.iter().zip(&self.cs_sqrt).map(|(a, c)| a * c).collect();
        synthesise(&self.grid, &v)
    }

    /// The eigenvalues of $P$, one per class (0 on the gauge class).
    pub fn eigenvalues(&self) -> &[f64] {
        &self.mu
    }

    /// $E(x)$, from the transform of $x$ alone.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let xh = analyse(&self.grid, x);
        1.0 + xh
            .iter()
            .zip(&self.h)
            .zip(&self.g)
            .map(|((a, h), g)| 0.5 * h * a * a - g * a)
            .sum::<f64>()
    }

    /// The unconstrained minimiser of least norm, $P^+(-q)$.
    pub fn minimiser(&self) -> Vec<f64> {
        let v: Vec<f64> = self
            .g
            .iter()
            .zip(&self.h)
            .map(|(g, h)| if *h > 0.0 { g / h } else { 0.0 })
            .collect();
        synthesise(&self.grid, &v)
    }

    /// The table of [`GramTable`]: every entry of $P$ in $O(1)$ after $O(D^3)$ work.
    pub fn table(&self) -> GramTable {
        let (dx, dy) = (self.grid.nx, self.grid.ny);
        let cos_y: Vec<f64> = (0..2 * dy)
            .map(|i| (PI * i as f64 / dy as f64).cos())
            .collect();
        let cos_x: Vec<f64> = (0..2 * dx)
            .map(|i| (PI * i as f64 / dx as f64).cos())
            .collect();
        // H_j(k) for k in 0..2 D_y, at [j][k]
        let mut hj = vec![0.0; dx * 2 * dy];
        for j in 0..dx {
            for k in 0..2 * dy {
                let mut s = 0.0;
                for l in 1..=dy {
                    s += self.h[(l - 1) * dx + j] * cos_y[(l * k) % (2 * dy)];
                }
                hj[j * 2 * dy + k] = s;
            }
        }
        // m_j(q, q') for every pair q <= q' (rows) and j (columns), then all G_{qq'}(k) at
        // once as one product with the table cos(j k pi / D_x)
        let pairs: Vec<(usize, usize)> = (0..dy)
            .flat_map(|q| (q..dy).map(move |q2| (q, q2)))
            .collect();
        let mq = Mat::from_fn(pairs.len(), dx, |r, j| {
            let (q, q2) = pairs[r];
            let row = &hj[j * 2 * dy..(j + 1) * 2 * dy];
            0.5 * (row[q2 - q] - row[q + q2 + 1])
        });
        let table = Mat::from_fn(dx, 2 * dx, |j, k| cos_x[(j * k) % (2 * dx)]);
        let g = &mq * &table;
        // rows of G contiguous: [pair][k]
        let mut rows = vec![0.0; pairs.len() * 2 * dx];
        for (r, chunk) in rows.chunks_mut(2 * dx).enumerate() {
            for (k, v) in chunk.iter_mut().enumerate() {
                *v = g[(r, k)];
            }
        }
        GramTable { dx, dy, rows }
    }

    /// The bytes [`SpectralQuadratic::table`] holds.
    pub fn table_bytes(grid: &PatchGrid) -> f64 {
        let (dx, dy) = (grid.nx as f64, grid.ny as f64);
        8.0 * (dy * (dy + 1.0) / 2.0) * 2.0 * dx * 2.0
    }

    /// The dense $P$ (module docs), $n\times n$ in patch order $qD_x + p$.
    pub fn dense(&self) -> Mat<f64> {
        let (dx, dy) = (self.grid.nx, self.grid.ny);
        let t = self.table();
        let n = dx * dy;
        let mut p = Mat::<f64>::zeros(n, n);
        for q in 0..dy {
            for q2 in q..dy {
                let gk = t.row(q, q2);
                // column q2 D_x + p2 of rows q D_x + pp, and its mirror, each written down a
                // column (contiguous)
                for p2 in 0..dx {
                    let col = p.col_as_slice_mut(q2 * dx + p2);
                    for (pp, v) in col[q * dx..(q + 1) * dx].iter_mut().enumerate() {
                        *v = 0.5 * (gk[pp.abs_diff(p2)] + gk[pp + p2 + 1]);
                    }
                }
                if q2 != q {
                    for pp in 0..dx {
                        let col = p.col_as_slice_mut(q * dx + pp);
                        for (p2, v) in col[q2 * dx..(q2 + 1) * dx].iter_mut().enumerate() {
                            *v = 0.5 * (gk[pp.abs_diff(p2)] + gk[pp + p2 + 1]);
                        }
                    }
                }
            }
        }
        p
    }
}

/// $G_{qq'}(k)$ of the module docs for every $q\le q'$ and $k < 2D_x$: any entry of $P$ is
/// $P_{qD_x+p,\\,q'D_x+p'} = \tfrac12[G_{qq'}(|p-p'|) + G_{qq'}(p+p'+1)]$.
pub(crate) struct GramTable {
    dx: usize,
    dy: usize,
    rows: Vec<f64>,
}

impl GramTable {
    fn row(&self, q: usize, q2: usize) -> &[f64] {
        // pairs (q, q2 >= q) in order: rows q' < q hold D_y - q' pairs each
        let r = q * self.dy - q * q.saturating_sub(1) / 2 + (q2 - q);
        let w = 2 * self.dx;
        &self.rows[r * w..(r + 1) * w]
    }

    /// $P_{ij}$.
    pub fn entry(&self, i: usize, j: usize) -> f64 {
        let (q, p) = (i / self.dx, i % self.dx);
        let (q2, p2) = (j / self.dx, j % self.dx);
        let (q, q2) = if q <= q2 { (q, q2) } else { (q2, q) };
        let g = self.row(q, q2);
        0.5 * (g[p.abs_diff(p2)] + g[p + p2 + 1])
    }
}

/// $\Phi^\top v = C v S^\top$, the adjoint of [`analyse`], from [`synthesise`]
/// ($\Phi^{-1} = \Phi^\top\operatorname{diag}(c_js_l)^{-1}$).
pub(crate) fn adjoint(grid: &PatchGrid, v: &[f64], cs: &[f64]) -> Vec<f64> {
    let scaled: Vec<f64> = v.iter().zip(cs).map(|(a, b)| a * b).collect();
    synthesise(grid, &scaled)
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::vector::dot;

    /// An orthonormal basis of the null space of $P$: $U^\top e_k$ for every class $k$
    /// whose eigenvalue is not positive (the gauge classes $j = 0$ of an unshifted
    /// operator, each constant along $x$).
    fn null_space(op: &SpectralQuadratic) -> Vec<Vec<f64>> {
        let n = op.len();
        (0..n)
            .filter(|&k| op.eigenvalues()[k] <= 0.0)
            .map(|k| {
                let mut e = vec![0.0; n];
                e[k] = 1.0;
                op.patches_of(&e)
            })
            .collect()
    }

    fn operator(dx: usize, dy: usize) -> SpectralQuadratic {
        let grid = PatchGrid::new(dx, dy);
        let classes = dx * dy;
        let sums = Sums {
            modes: 0,
            numer: (0..classes)
                .map(|i| ((i * 7 + 3) % 11) as f64 - 5.0)
                .collect(),
            denom: (0..classes)
                .map(|i| {
                    if i % dx == 0 {
                        0.0
                    } else {
                        1.0 / (1 + i) as f64
                    }
                })
                .collect(),
            kappa_sq: 0.0,
            t_sq: 0.0,
            held_numer: vec![],
            held_denom: vec![],
        };
        SpectralQuadratic::new(&grid, &sums, 0.7, 3.0, 1.3)
    }

    /// The shifted operator is $E(x) + \nu\|x\|^2$ exactly: its objective, its product
    /// ($Px + 2\nu x$), its eigenvalues and its table's entries ($P_{ij} + 2\nu\delta_{ij}$).
    #[test]
    fn the_shifted_operator_adds_nu_times_the_squared_norm() {
        for (dx, dy) in [(4, 4), (5, 3), (6, 7)] {
            let op = operator(dx, dy);
            let nu = 0.37;
            let sh = op.shifted(nu);
            let n = dx * dy;
            let x: Vec<f64> = (0..n)
                .map(|i| ((i * 13 + 5) % 17) as f64 / 8.0 - 1.0)
                .collect();
            let norm_sq: f64 = x.iter().map(|v| v * v).sum();
            let want = op.objective(&x) + nu * norm_sq;
            assert!((sh.objective(&x) - want).abs() <= 1e-12 * want.abs().max(1.0));
            let (px, sx) = (op.apply(&x), sh.apply(&x));
            for i in 0..n {
                assert!((sx[i] - px[i] - 2.0 * nu * x[i]).abs() <= 1e-12 * (1.0 + px[i].abs()));
            }
            for (a, b) in sh.eigenvalues().iter().zip(op.eigenvalues()) {
                assert!((a - b - 2.0 * nu).abs() <= 1e-14 * (1.0 + b));
            }
            let (t, ts) = (op.table(), sh.table());
            for i in 0..n {
                for j in 0..n {
                    let d = if i == j { 2.0 * nu } else { 0.0 };
                    assert!((ts.entry(i, j) - t.entry(i, j) - d).abs() <= 1e-12);
                }
            }
            // its inverse undoes its product
            let back = sh.apply_inverse(&sx);
            for i in 0..n {
                assert!((back[i] - x[i]).abs() <= 1e-10 * (1.0 + x[i].abs()), "{i}");
            }
            // the diagonal of its inverse, against the dense inverse
            let dense = sh.dense();
            let inv = {
                use faer::linalg::solvers::DenseSolveCore;
                dense
                    .llt(faer::Side::Lower)
                    .expect("positive definite")
                    .inverse()
            };
            let diag = sh.inverse_diagonal();
            for i in 0..n {
                assert!(
                    (diag[i] - inv[(i, i)]).abs() <= 1e-10 * inv[(i, i)].abs(),
                    "{i}"
                );
            }
            // its minimiser solves (P + 2 nu I) x = -q, the gauge class included
            let m = sh.minimiser();
            let r = sh.gradient(&m);
            assert!(r.iter().all(|v| v.abs() <= 1e-10), "{r:?}");
        }
    }

    /// The unshifted operator is singular along its gauge: the null space is one vector per
    /// row of patches, constant along it; $P$ sends it to zero and $q$ is orthogonal to it;
    /// $PP^+ = I - NN^\top$, and the pseudo-inverse's table is $(P + NN^\top)^{-1} - NN^\top$.
    #[test]
    fn the_null_space_is_the_gauge_and_the_pseudo_inverse_inverts_the_rest() {
        use faer::linalg::solvers::DenseSolveCore;
        for (dx, dy) in [(4, 4), (5, 3), (6, 7)] {
            let op = operator(dx, dy);
            let n = dx * dy;
            let null = null_space(&op);
            assert_eq!(null.len(), dy, "{dx}x{dy}");
            for (a, u) in null.iter().enumerate() {
                for (b, v) in null.iter().enumerate() {
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!((dot(u, v) - want).abs() <= 1e-12);
                }
                for row in u.chunks(dx) {
                    assert!(row.iter().all(|v| (v - row[0]).abs() <= 1e-12), "{row:?}");
                }
                let pu = op.apply(u);
                assert!(pu.iter().all(|v| v.abs() <= 1e-12), "{pu:?}");
                assert!(dot(u, &op.q).abs() <= 1e-12 * dot(&op.q, &op.q).sqrt());
            }
            let x: Vec<f64> = (0..n)
                .map(|i| ((i * 11 + 2) % 13) as f64 / 6.0 - 1.0)
                .collect();
            let back = op.apply(&op.apply_inverse(&x));
            let mut want = x.clone();
            for u in &null {
                let c = dot(u, &x);
                for (w, v) in want.iter_mut().zip(u) {
                    *w -= c * v;
                }
            }
            for (a, b) in back.iter().zip(&want) {
                assert!((a - b).abs() <= 1e-10, "{a} {b}");
            }
            let nnt = Mat::from_fn(n, n, |i, j| null.iter().map(|u| u[i] * u[j]).sum::<f64>());
            let lifted = op.dense() + &nnt;
            let inv = lifted.llt(faer::Side::Lower).expect("definite").inverse() - &nnt;
            let t = op.pseudo_inverse().table();
            let scale = (0..n).map(|i| inv[(i, i)].abs()).fold(0.0, f64::max);
            for i in 0..n {
                for j in 0..n {
                    assert!(
                        (t.entry(i, j) - inv[(i, j)]).abs() <= 1e-10 * scale,
                        "({i},{j})"
                    );
                }
            }
            let diag = op.inverse_diagonal();
            for i in 0..n {
                assert!((diag[i] - inv[(i, i)]).abs() <= 1e-10 * scale);
            }
        }
    }

    #[test]
    #[expect(
        clippy::float_cmp,
        reason = "the table and the matrix are filled by the same arithmetic"
    )]
    fn the_eigenbasis_is_orthonormal_and_diagonalises_the_operator() {
        for (dx, dy) in [(1usize, 1usize), (3, 2), (5, 4), (6, 9)] {
            let op = operator(dx, dy);
            let n = dx * dy;
            let x: Vec<f64> = (0..n)
                .map(|i| ((i * 7 + 3) % 13) as f64 / 6.0 - 1.0)
                .collect();
            let v = op.modes_of(&x);
            // |Ux| = |x| and U^T U x = x
            let (nx, nv): (f64, f64) =
                (x.iter().map(|a| a * a).sum(), v.iter().map(|a| a * a).sum());
            assert!((nx - nv).abs() <= 1e-12 * nx, "{dx}x{dy}");
            for (a, b) in op.patches_of(&v).iter().zip(&x) {
                assert!((a - b).abs() < 1e-12);
            }
            // P x = U^T diag(mu) U x
            let w: Vec<f64> = v.iter().zip(op.eigenvalues()).map(|(a, m)| a * m).collect();
            let px = op.apply(&x);
            let scale = px.iter().fold(1e-300, |m: f64, a| m.max(a.abs()));
            for (a, b) in op.patches_of(&w).iter().zip(&px) {
                assert!((a - b).abs() <= 1e-12 * scale);
            }
            // every entry of the table is the dense matrix's
            let (t, p) = (op.table(), op.dense());
            for i in 0..n {
                for j in 0..n {
                    assert_eq!(t.entry(i, j), p[(i, j)], "{dx}x{dy} ({i},{j})");
                }
            }
        }
    }

    #[test]
    fn the_dense_matrix_is_the_operator_and_the_minimiser_zeroes_the_gradient() {
        // odd, even and unequal sides
        for (dx, dy) in [(1usize, 1usize), (2, 3), (5, 4), (7, 7), (6, 9)] {
            let op = operator(dx, dy);
            let p = op.dense();
            let n = dx * dy;
            let scale = (0..n)
                .map(|i| p[(i, i)].abs())
                .fold(0.0, f64::max)
                .max(1e-300);
            for i in 0..n {
                let mut e = vec![0.0; n];
                e[i] = 1.0;
                let col = op.apply(&e);
                for (k, v) in col.iter().enumerate() {
                    assert!(
                        (p[(k, i)] - v).abs() <= 1e-12 * scale,
                        "{dx}x{dy} ({k},{i})"
                    );
                }
            }
            let x: Vec<f64> = (0..n)
                .map(|i| ((i * 13 + 5) % 17) as f64 / 8.0 - 1.0)
                .collect();
            // objective = 1/2 x'Px + q'x + 1
            let quad: f64 = 0.5 * x.iter().zip(op.apply(&x)).map(|(a, b)| a * b).sum::<f64>()
                + x.iter().zip(&op.q).map(|(a, b)| a * b).sum::<f64>()
                + 1.0;
            assert!((op.objective(&x) - quad).abs() < 1e-10 * quad.abs().max(1.0));
            // the minimiser zeroes the gradient
            let g = op.gradient(&op.minimiser());
            let gn = g.iter().map(|v| v * v).sum::<f64>().sqrt();
            let qn = op.q.iter().map(|v| v * v).sum::<f64>().sqrt();
            assert!(gn <= 1e-12 * qn.max(1.0), "{dx}x{dy}: |g| = {gn}");
        }
    }
}
