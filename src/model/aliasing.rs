//! The aliasing of a uniform patch grid: what amplitudes on a $D_x\times D_y$ grid do to
//! the modal coefficients, exactly, by a DCT-II along x and a DST-II along y.
//!
//! **Aliasing of the patch factors.** Patch $(p, q)$ of a $D_x\times D_y$ grid (1-based)
//! has its centre at $c_p = (2p-1)\\,l_x/(2D_x)$; with $\theta_p = (2p-1)\pi/(2D_x)$ and
//! $\varphi_q = (2q-1)\pi/(2D_y)$ its factors (see [`crate::patch_response`]) are
//! $$X_p(m) = \cos(m\theta_p)\\,\sin\frac{mF_x\pi}{2D_x},\qquad
//!   Y_q(n) = \sin(n\varphi_q)\\,\sin\frac{nF_y\pi}{2D_y},$$
//! with $F_x, F_y\in(0,1]$ the fill factors (electrode width over pitch; 1 in the paper).
//! The fill enters only the half-sines, never the $\theta_p$, $\varphi_q$ that alias: all
//! that follows holds at every fill.
//! $\cos(m\theta_p)$ is even in $m$ and changes sign under $m \to m + 2D_x$, with
//! $\cos((2D_x - j)\theta_p) = -\cos(j\theta_p)$ and $\cos(D_x\theta_p) = 0$: every mode
//! $m$ maps to one DCT-II index $j(m)\in\\{0,\dots,D_x-1\\}$ with a sign $\sigma_x(m)$, or to
//! nothing ($m \equiv D_x \bmod 2D_x$). Likewise $\sin(n\varphi_q)$ changes sign under
//! $n\to n+2D_y$, $\sin((2D_y - l)\varphi_q) = \sin(l\varphi_q)$ and $\sin(2D_y\varphi_q) = 0$:
//! every $n$ maps to one DST-II index $l(n)\in\\{1,\dots,D_y\\}$ with a sign $\sigma_y(n)$, or
//! to nothing ($n\equiv 0 \bmod 2D_y$). Hence the deformation of amplitudes $a_{pq}$ has the
//! modal coefficients
//! $$d_{mn} = \kappa_{mn}\\,\hat a_{j(m)\\,l(n)},\qquad
//!   \kappa_{mn} = s(m,n)\\,\sigma_x(m)\sin\frac{m\pi}{2D_x}\\,\sigma_y(n)\sin\frac{n\pi}{2D_y},
//!   \qquad \hat a = C^\top a\\,S,$$
//! with $C_{pj} = \cos(j\theta_p)$ (DCT-II) and $S_{ql} = \sin(l\varphi_q)$ (DST-II), both
//! with orthogonal columns: $C^\top C = \operatorname{diag}(c_j)$, $c_0 = D_x$,
//! $c_{j>0} = D_x/2$, and $S^\top S = \operatorname{diag}(s_l)$, $s_{D_y} = D_y$,
//! $s_{l<D_y} = D_y/2$.
//!
//! The spectral design ([`crate::problem::spectral`]) decouples the least squares by these
//! classes; the forward model in time ([`crate::model::timeline`]) spreads a grid drive over
//! the modes through them.

use std::f64::consts::PI;

use crate::model::basis::ModalBasis;
use crate::model::patches::PatchGrid;
use crate::transform::{rows, transposed, Kind};

/// Where mode `m` ($\ge 1$) lands among the DCT-II indices $j\in 0..d$: `Some((j, sign))`,
/// or `None` where $\cos(m\theta_p) = 0$ for every patch.
pub(crate) fn cosine_alias(m: usize, d: usize) -> Option<(usize, f64)> {
    let period = 2 * d;
    let r = m % period;
    let sign = if (m / period) % 2 == 0 { 1.0 } else { -1.0 };
    match r.cmp(&d) {
        std::cmp::Ordering::Less => Some((r, sign)),
        std::cmp::Ordering::Equal => None,
        std::cmp::Ordering::Greater => Some((period - r, -sign)),
    }
}

/// Where mode `n` ($\ge 1$) lands among the DST-II indices $l\in 1..=d$: `Some((l, sign))`,
/// or `None` where $\sin(n\varphi_q) = 0$ for every patch.
pub(crate) fn sine_alias(n: usize, d: usize) -> Option<(usize, f64)> {
    let period = 2 * d;
    let r = n % period;
    let sign = if (n / period) % 2 == 0 { 1.0 } else { -1.0 };
    if r == 0 {
        None
    } else if r <= d {
        Some((r, sign))
    } else {
        Some((period - r, sign))
    }
}

/// $\hat a = C^\top a\\,S$: a DCT-II along x and a DST-II along y. `a[q D_x + p]` in,
/// `â[(l-1) D_x + j]` out.
pub(crate) fn analyse(grid: &PatchGrid, a: &[f64]) -> Vec<f64> {
    let (dx, dy) = (grid.nx, grid.ny);
    let mut buf = a.to_vec();
    rows(&mut buf, dx, Kind::Dct2); // [q][j]
    let mut t = transposed(&buf, dx, dy); // [j][q]
    rows(&mut t, dy, Kind::Dst2); // [j][l-1]
    transposed(&t, dy, dx) // [l-1][j]
}

/// The column norms $c_j = \\|C_{\cdot j}\\|^2$ and $s_l = \\|S_{\cdot l}\\|^2$.
pub(crate) fn col_norm_x(j: usize, dx: usize) -> f64 {
    if j == 0 {
        dx as f64
    } else {
        0.5 * dx as f64
    }
}

pub(crate) fn col_norm_y(l: usize, dy: usize) -> f64 {
    if l == dy {
        dy as f64
    } else {
        0.5 * dy as f64
    }
}

/// $c_j s_l$: the squared norm of the amplitude pattern of class $(j, l)$.
pub(crate) fn col_norm(j: usize, dx: usize, l: usize, dy: usize) -> f64 {
    col_norm_x(j, dx) * col_norm_y(l, dy)
}

/// $c_js_l$ of every class, at `(l - 1) D_x + j` ([`col_norm`]).
pub(crate) fn class_norms(grid: &PatchGrid) -> Vec<f64> {
    let (dx, dy) = (grid.nx, grid.ny);
    (0..dx * dy)
        .map(|i| col_norm(i % dx, dx, i / dx + 1, dy))
        .collect()
}

/// The inverse of [`analyse`]: $a = C\operatorname{diag}(1/c)\\,\hat a\\,\operatorname{diag}(1/s)\\,S^\top$.
pub(crate) fn synthesise(grid: &PatchGrid, ahat: &[f64]) -> Vec<f64> {
    let (dx, dy) = (grid.nx, grid.ny);
    let buf: Vec<f64> = ahat
        .iter()
        .enumerate()
        .map(|(i, v)| v / (col_norm_x(i % dx, dx) * col_norm_y(i / dx + 1, dy)))
        .collect();
    let mut t = transposed(&buf, dx, dy); // [j][l-1]
    for row in t.chunks_mut(dy) {
        row[dy - 1] *= 2.0; // DST-III halves the last input
    }
    rows(&mut t, dy, Kind::Dst3); // [j][q]
    let mut b = transposed(&t, dy, dx); // [q][j]
    for row in b.chunks_mut(dx) {
        row[0] *= 2.0; // DCT-III halves the first input
    }
    rows(&mut b, dx, Kind::Dct3); // [q][p]
    b
}

/// A run of modes $m_0+1, \dots, m_0+\ell$ (0-based indices $m_0..m_0+\ell$) whose DCT-II
/// indices are $j_0, j_0+1, \dots$ (ascending) or $j_0, j_0-1, \dots$ (descending).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Run {
    pub m0: usize,
    pub len: usize,
    pub j0: usize,
    pub ascending: bool,
}

/// The runs covering every mode $m = 1..M$ with $j(m)\ge 1$: per period $2D$, $j = 1..D-1$
/// up and $D-1..1$ down (the modes between, $j = 0$ and $m\equiv D$, drive nothing).
pub(crate) fn runs(modes: usize, d: usize) -> Vec<Run> {
    let mut out = vec![];
    if d < 2 {
        return out;
    }
    let mut start = 0;
    while start < modes {
        // m = start + 1 .. start + d - 1: j = 1..d-1 (0-based index start..)
        let len = (d - 1).min(modes - start);
        out.push(Run {
            m0: start,
            len,
            j0: 1,
            ascending: true,
        });
        let down = start + d; // m = start + d + 1: j = d - 1
        if down < modes {
            out.push(Run {
                m0: down,
                len: (d - 1).min(modes - down),
                j0: d - 1,
                ascending: false,
            });
        }
        start += 2 * d;
    }
    out
}

/// The (j, mode index) pairs of one run, in order.
#[cfg(test)]
fn run_pairs(run: &Run) -> impl Iterator<Item = (usize, usize)> {
    let r = *run;
    (0..r.len).map(move |k| {
        let j = if r.ascending { r.j0 + k } else { r.j0 - k };
        (j, r.m0 + k)
    })
}

/// $\kappa_{mn}$ column by column, from per-axis tables: the aliasing of each mode, the
/// half-sine factors and the rates.
pub(crate) struct Kappa {
    pub class_x: Vec<Option<(usize, f64)>>,
    pub class_y: Vec<Option<(usize, f64)>>,
    /// The runs of modes with $j(m)\ge1$ (everywhere else $\kappa = 0$).
    pub runs: Vec<Run>,
    fx: Vec<f64>,
    fy: Vec<f64>,
    kx2: Vec<f64>,
    basis: ModalBasis,
}

impl Kappa {
    pub fn new(grid: &PatchGrid, basis: &ModalBasis) -> Kappa {
        let (mx, my) = (basis.modes_x, basis.modes_y);
        let (dx, dy) = (grid.nx, grid.ny);
        let class_x: Vec<_> = (1..=mx).map(|m| cosine_alias(m, dx)).collect();
        let class_y: Vec<_> = (1..=my).map(|n| sine_alias(n, dy)).collect();
        // sin(m F pi / 2D): at full fill from one exact period of 4D values
        let half_sine = |m: usize, d: usize, fill: f64| {
            if fill >= 1.0 {
                (PI * (m % (4 * d)) as f64 / (2.0 * d as f64)).sin()
            } else {
                (PI * fill * m as f64 / (2.0 * d as f64)).sin()
            }
        };
        let fx: Vec<f64> = (1..=mx)
            .zip(&class_x)
            .map(|(m, c)| match c {
                Some((j, s)) if *j > 0 || !grid.gauge_exact() => s * half_sine(m, dx, grid.fill.x),
                _ => 0.0,
            })
            .collect();
        let fy: Vec<f64> = (1..=my)
            .zip(&class_y)
            .map(|(n, c)| match c {
                Some((_, s)) => s * half_sine(n, dy, grid.fill.y),
                None => 0.0,
            })
            .collect();
        Kappa {
            kx2: (1..=mx).map(|m| basis.kx(m).powi(2)).collect(),
            runs: runs(mx, dx),
            class_x,
            class_y,
            fx,
            fy,
            basis: *basis,
        }
    }

    /// Column $n$ (0-based) of $\kappa$ into `out` ($M_x$ values), returning its DST-II
    /// index $l(n)$; `None` (and `out` untouched) where the column drives nothing.
    ///
    /// $s(m, n) = \frac{16}{l_xl_yk_yF}(1 - e^{-Ft})$ with $F = k^4(\lambda k^2 + 1)$;
    /// $\kappa = s f_x f_y$ is 0 wherever $f_x$ or $f_y$ is.
    pub fn column(&self, n: usize, out: &mut [f64]) -> Option<usize> {
        let (l, _) = self.class_y[n]?;
        if self.fy[n] == 0.0 {
            return None;
        }
        let b = &self.basis;
        let c = 16.0 / (b.membrane.length * b.membrane.width);
        let ky = b.ky(n + 1);
        let ky2 = ky * ky;
        let pre = c / ky * self.fy[n];
        let lambda = b.lambda;
        for ((k, k2x), f) in out.iter_mut().zip(&self.kx2).zip(&self.fx) {
            let k2 = k2x + ky2;
            *k = pre * f / (k2 * k2 * (lambda * k2 + 1.0));
        }
        if b.time.is_some() {
            for (k, k2x) in out.iter_mut().zip(&self.kx2) {
                let k2 = k2x + ky2;
                *k *= b.growth(k2 * k2 * (lambda * k2 + 1.0));
            }
        }
        Some(l)
    }

    /// The rates $F(m, n)$ of column $n$ (0-based).
    pub fn rates(&self, n: usize, out: &mut [f64]) {
        let ky2 = self.basis.ky(n + 1).powi(2);
        let lambda = self.basis.lambda;
        for (f, k2x) in out.iter_mut().zip(&self.kx2) {
            let k2 = k2x + ky2;
            *f = k2 * k2 * (lambda * k2 + 1.0);
        }
    }
}

/// The class row $\hat a_{l,\cdot}$ spread over the modes: `out[m] = â[l, j(m)]` on the runs
/// (the rest is left 0, where $\kappa = 0$).
pub(crate) fn spread_row(row: &[f64], runs: &[Run], out: &mut [f64]) {
    let upto = out.len();
    for r in runs.iter().take_while(|r| r.m0 < upto) {
        let len = r.len.min(upto - r.m0);
        let dst = &mut out[r.m0..r.m0 + len];
        if r.ascending {
            dst.copy_from_slice(&row[r.j0..r.j0 + len]);
        } else {
            for (d, a) in dst.iter_mut().zip(row[r.j0 + 1 - len..=r.j0].iter().rev()) {
                *d = *a;
            }
        }
    }
}

/// The row-constant class $\hat a_{0l}$ spread over its modes $m = 2D_x, 4D_x, \dots$
/// (`out[2iD_x - 1] = a0`). Where $\kappa$ is 0 there (full fill) this changes nothing; with
/// gaps it makes a deformation exact for amplitudes whose x-rows do not sum to zero.
pub(crate) fn spread_held(a0: f64, dx: usize, out: &mut [f64]) {
    let upto = out.len();
    if dx == 0 {
        return;
    }
    for m in (2 * dx - 1..upto).step_by(2 * dx) {
        out[m] = a0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aliases_reproduce_the_patch_factors() {
        for d in [1usize, 2, 3, 5, 8] {
            for m in 1..=9 * d {
                for p in 0..d {
                    let theta = (2 * p + 1) as f64 * PI / (2.0 * d as f64);
                    let c = (m as f64 * theta).cos();
                    let want = match cosine_alias(m, d) {
                        Some((j, s)) => s * (j as f64 * theta).cos(),
                        None => 0.0,
                    };
                    assert!((c - want).abs() < 1e-12, "cos d={d} m={m} p={p}");
                    let s = (m as f64 * theta).sin();
                    let want = match sine_alias(m, d) {
                        Some((l, sg)) => sg * (l as f64 * theta).sin(),
                        None => 0.0,
                    };
                    assert!((s - want).abs() < 1e-12, "sin d={d} m={m} p={p}");
                }
            }
        }
    }

    #[test]
    #[expect(
        clippy::float_cmp,
        reason = "the runs copy values, they compute nothing"
    )]
    fn runs_cover_exactly_the_modes_with_a_class() {
        for d in [1usize, 2, 3, 5, 8] {
            for modes in [1usize, d, 2 * d, 2 * d + 1, 7 * d + 3] {
                let mut seen = vec![None; modes];
                for r in runs(modes, d) {
                    for (j, i) in run_pairs(&r) {
                        assert!(seen[i].is_none(), "mode {} twice", i + 1);
                        seen[i] = Some(j);
                    }
                }
                for (i, s) in seen.iter().enumerate() {
                    let want = cosine_alias(i + 1, d).map(|(j, _)| j).filter(|j| *j > 0);
                    assert_eq!(*s, want, "d={d} m={}", i + 1);
                }
                // the spread row puts a-hat(j) on exactly those modes and 0 elsewhere
                let row: Vec<f64> = (0..d).map(|j| 10.0 + j as f64).collect();
                let mut out = vec![0.0; modes];
                spread_row(&row, &runs(modes, d), &mut out);
                for (i, s) in seen.iter().enumerate() {
                    assert_eq!(out[i], s.map_or(0.0, |j| row[j]));
                }
            }
        }
    }

    #[test]
    fn synthesise_inverts_analyse_and_analyse_is_the_matrix_product() {
        for (dx, dy) in [(2usize, 1usize), (4, 4), (7, 5), (12, 3)] {
            let grid = PatchGrid::new(dx, dy);
            let a: Vec<f64> = (0..dx * dy)
                .map(|i| ((i * 31 + 7) % 19) as f64 / 9.0 - 1.0)
                .collect();
            let ahat = analyse(&grid, &a);
            for l in 1..=dy {
                for j in 0..dx {
                    let mut s = 0.0;
                    for q in 0..dy {
                        for p in 0..dx {
                            let th = (2 * p + 1) as f64 * PI / (2.0 * dx as f64);
                            let ph = (2 * q + 1) as f64 * PI / (2.0 * dy as f64);
                            s += (j as f64 * th).cos() * a[q * dx + p] * (l as f64 * ph).sin();
                        }
                    }
                    assert!((ahat[(l - 1) * dx + j] - s).abs() < 1e-12);
                }
            }
            let back = synthesise(&grid, &ahat);
            for (x, y) in back.iter().zip(&a) {
                assert!((x - y).abs() < 1e-12, "{dx}x{dy}: {x} vs {y}");
            }
        }
    }
}
