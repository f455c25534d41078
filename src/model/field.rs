//! Modal fields and their evaluation on a render grid.
//!
//! A field is its $M_x\times M_y$ sine-coefficient array $c_{mn}$;
//! $f(x,y) = \sum_{m,n} c_{mn}\sin(k_x x)\sin(k_y y)$ is evaluated on a grid as the product
//! $S_x\\,C\\,S_y^\top$ of two sine tables. The pressure of a deformation is
//! $p = \lambda\nabla^4 d - \nabla^2 d$ (eq. 2.8), i.e. $p_{mn} = (\lambda k^4 + k^2)d_{mn}$.

use faer::Mat;

use crate::model::basis::{node_cosine_table, node_sine_table, Membrane, ModalBasis};
use crate::transform::{rows, transposed, Kind};

/// A field on the membrane held as sine coefficients.
#[derive(Clone, Debug)]
pub struct ModalField {
    /// The membrane the modes live on.
    pub membrane: Membrane,
    /// $c_{mn}$ at row $m-1$, column $n-1$.
    pub coeffs: Mat<f64>,
}

/// A field sampled on a grid of nodes that includes the edges.
#[derive(Clone, Debug)]
pub struct GridField {
    /// Nodes along x.
    pub nx: usize,
    /// Nodes along y.
    pub ny: usize,
    /// Row-major, first row the top edge ($y = l_y$), first column $x = 0$.
    pub values: Vec<f64>,
}

impl GridField {
    /// Largest value.
    pub fn max(&self) -> f64 {
        self.values
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
    }

    /// Smallest value.
    pub fn min(&self) -> f64 {
        self.values.iter().copied().fold(f64::INFINITY, f64::min)
    }

    /// The value at column `ix` (from x = 0) and row `iy` from the bottom.
    pub fn at(&self, ix: usize, iy: usize) -> f64 {
        self.values[(self.ny - 1 - iy) * self.nx + ix]
    }
}

/// A value of a field and where it is taken.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Extreme {
    /// Position along x (membrane units, or metres in a scene).
    pub x: f64,
    /// Position along y.
    pub y: f64,
    /// The value there.
    pub value: f64,
}

/// The largest and the smallest value of a field ([`ModalField::extremes`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Extremes {
    /// The largest value (0 on the edges when the field is nowhere positive).
    pub max: Extreme,
    /// The smallest value.
    pub min: Extreme,
}

/// One Newton climb of [`ModalField::extremes`] on `sign` times the series.
struct Climb {
    sign: f64,
    x: f64,
    y: f64,
    /// The jet at (x, y), of the field itself (not times `sign`).
    here: [f64; 6],
    /// The step to try next.
    step: (f64, f64),
    halvings: usize,
    steps: usize,
    done: bool,
}

impl Climb {
    fn new(sign: f64, x: f64, y: f64) -> Self {
        Climb {
            sign,
            x,
            y,
            here: [0.0; 6],
            step: (0.0, 0.0),
            halvings: 0,
            steps: 0,
            done: false,
        }
    }

    fn start(&mut self, jet: [f64; 6], cell: (f64, f64), scale: f64) {
        self.here = jet;
        self.plan(cell, scale);
    }

    /// The Newton step where the Hessian of `sign` times the field is negative definite,
    /// else half a cell up the gradient; at most one cell; done when settled.
    fn plan(&mut self, cell: (f64, f64), scale: f64) {
        let [_, fx, fy, fxx, fxy, fyy] = self.here.map(|v| self.sign * v);
        let det = fxx * fyy - fxy * fxy;
        let (mut dx, mut dy) = if fxx < 0.0 && det > 0.0 {
            ((-fyy * fx + fxy * fy) / det, (fxy * fx - fxx * fy) / det)
        } else {
            let g = fx.hypot(fy).max(f64::MIN_POSITIVE);
            (0.5 * cell.0 * fx / g, 0.5 * cell.1 * fy / g)
        };
        let over = (dx.abs() / cell.0).max(dy.abs() / cell.1);
        if over > 1.0 {
            dx /= over;
            dy /= over;
        }
        // settled: the step is a sliver of a cell, or its predicted gain is at rounding
        let gain = 0.5 * (fx * dx + fy * dy);
        self.step = (dx, dy);
        self.halvings = 0;
        self.done = !(over > 1e-10 && gain > 1e-15 * scale) || self.steps >= 16;
    }

    fn trial(&self, lx: f64, ly: f64) -> (f64, f64) {
        (
            (self.x + self.step.0).clamp(0.0, lx),
            (self.y + self.step.1).clamp(0.0, ly),
        )
    }

    /// Takes the trial point if it does not lose ground, else halves the step.
    fn judge(&mut self, at: (f64, f64), jet: [f64; 6], cell: (f64, f64), scale: f64) {
        if self.sign * jet[0] >= self.sign * self.here[0] {
            (self.x, self.y, self.here) = (at.0, at.1, jet);
            self.steps += 1;
            self.plan(cell, scale);
        } else {
            self.step = (0.5 * self.step.0, 0.5 * self.step.1);
            self.halvings += 1;
            self.done = self.halvings > 8;
        }
    }
}

impl GridField {
    /// Up to `count` interior nodes where `sign` times the field is at least all eight
    /// neighbours, above 0 and at least half its largest value, best first:
    /// `(column, row from the bottom, value)`.
    fn local_extremes(&self, sign: f64, count: usize) -> Vec<(usize, usize, f64)> {
        let (nx, ny) = (self.nx, self.ny);
        // a node below half the best is never climbed (see ModalField::extremes): skip it
        // before looking at its neighbours
        let floor = 0.5 * self.values.iter().fold(0.0f64, |a, v| a.max(sign * v));
        let mut found = Vec::new();
        for iy in 1..ny.saturating_sub(1) {
            for ix in 1..nx - 1 {
                let v = sign * self.at(ix, iy);
                if v <= 0.0 || v < floor {
                    continue;
                }
                let top =
                    (iy - 1..=iy + 1).all(|j| (ix - 1..=ix + 1).all(|i| sign * self.at(i, j) <= v));
                if top {
                    found.push((ix, iy, sign * v));
                }
            }
        }
        found.sort_by(|a, b| (sign * b.2).total_cmp(&(sign * a.2)));
        found.truncate(count);
        found
    }

    /// The vertex of the quadratic through the 3 x 3 nodes around interior node
    /// `(ix, iy)` (central differences), where `sign` times it has a maximum within one
    /// cell of the node, with the quadratic's value there; else the node and its value.
    fn vertex(&self, ix: usize, iy: usize, sign: f64, cell: (f64, f64)) -> ((f64, f64), f64) {
        let f = |i: usize, j: usize| self.at(i, j);
        let v = f(ix, iy);
        let (hx, hy) = cell;
        let gx = (f(ix + 1, iy) - f(ix - 1, iy)) / (2.0 * hx);
        let gy = (f(ix, iy + 1) - f(ix, iy - 1)) / (2.0 * hy);
        let fxx = (f(ix + 1, iy) - 2.0 * v + f(ix - 1, iy)) / (hx * hx);
        let fyy = (f(ix, iy + 1) - 2.0 * v + f(ix, iy - 1)) / (hy * hy);
        let fxy = (f(ix + 1, iy + 1) - f(ix + 1, iy - 1) - f(ix - 1, iy + 1) + f(ix - 1, iy - 1))
            / (4.0 * hx * hy);
        let node = (ix as f64 * hx, iy as f64 * hy);
        let det = fxx * fyy - fxy * fxy;
        if !(sign * fxx < 0.0 && det > 0.0) {
            return (node, v);
        }
        let (dx, dy) = ((-fyy * gx + fxy * gy) / det, (fxy * gx - fxx * gy) / det);
        if !(dx.abs() <= hx && dy.abs() <= hy) {
            return (node, v);
        }
        ((node.0 + dx, node.1 + dy), v + 0.5 * (gx * dx + gy * dy))
    }
}

/// `n` equally spaced nodes on $[0, l]$, both ends included.
pub(crate) fn nodes(n: usize, l: f64) -> Vec<f64> {
    if n == 1 {
        return vec![0.5 * l];
    }
    (0..n).map(|i| l * i as f64 / (n - 1) as f64).collect()
}

/// Where mode `m` (1-based) lands on `n` nodes: `Some((m', sign))` or `None` (zero there).
fn alias(m: usize, n: usize) -> Option<(usize, f64)> {
    let period = 2 * (n - 1);
    let r = m % period;
    if r == 0 || r == n - 1 {
        None
    } else if r < n - 1 {
        Some((r, 1.0))
    } else {
        Some((period - r, -1.0))
    }
}

impl ModalField {
    /// Samples the field on `nx` x `ny` nodes.
    ///
    /// On nodes $x_i = i\\,l/(N-1)$ the mode $m$ takes the values of mode $m'$ (or minus
    /// them) with $m \equiv \pm m' \pmod{2(N-1)}$, and vanishes where $m \equiv 0$ or
    /// $N-1$; the coefficients are folded onto the $N-2$ modes a grid can tell apart and
    /// synthesised on the interior nodes by one DST-I per direction,
    /// $f(x_i, y_{i'}) = \sum_{m',n'=1}^{N-2} c'\_{m'n'}\sin\frac{\pi m'i}{N-1}\sin\frac{\pi n'i'}{N'-1}$,
    /// exact and $O(N^2\log N)$ however many modes the field has (edges are 0).
    pub fn evaluate(&self, nx: usize, ny: usize) -> GridField {
        if nx < 3 || ny < 3 {
            return self.evaluate_dense(nx, ny);
        }
        let c = &self.coeffs;
        let (lx, ly) = (nx - 2, ny - 2);
        // folded coefficients, rows of fixed n' (contiguous in m')
        let mut buf = vec![0.0; lx * ly];
        let xs: Vec<_> = (1..=c.nrows()).map(|m| alias(m, nx)).collect();
        for (j, ya) in (1..=c.ncols()).map(|n| alias(n, ny)).enumerate() {
            let Some((nj, sy)) = ya else { continue };
            let row = &mut buf[(nj - 1) * lx..nj * lx];
            for (v, xa) in c.col_as_slice(j).iter().zip(&xs) {
                if let Some((mi, sx)) = xa {
                    row[mi - 1] += sx * sy * v;
                }
            }
        }
        rows(&mut buf, lx, Kind::Dst1); // [n'][ix]
        let mut t = transposed(&buf, lx, ly); // [ix][n']
        drop(buf);
        rows(&mut t, ly, Kind::Dst1); // [ix][iy]
        let v = transposed(&t, ly, lx); // [iy][ix]
        drop(t);
        let mut values = vec![0.0; nx * ny];
        for iy in 1..=ly {
            let out = &mut values[(ny - 1 - iy) * nx + 1..][..lx];
            out.copy_from_slice(&v[(iy - 1) * lx..iy * lx]);
        }
        GridField { nx, ny, values }
    }

    /// Direct summation $S_x C S_y^\top$ (tiny grids).
    fn evaluate_dense(&self, nx: usize, ny: usize) -> GridField {
        let c = &self.coeffs;
        let sx = node_sine_table(nx, c.nrows());
        let sy = node_sine_table(ny, c.ncols());
        let v = &sx * c * sy.transpose(); // nx x ny
        let mut values = vec![0.0; nx * ny];
        for iy in 0..ny {
            let row = ny - 1 - iy;
            for ix in 0..nx {
                values[row * nx + ix] = v[(ix, iy)];
            }
        }
        GridField { nx, ny, values }
    }

    /// $|\nabla f|^2$ on `nx` x `ny` nodes, from the coefficients:
    /// $\partial_x f = \sum c_{mn} k_x \cos(k_x x)\sin(k_y y)$ and likewise in y.
    ///
    /// Folded as in [`ModalField::evaluate`]: on the nodes $\cos(m\pi i/(N-1))$ is even in
    /// $m$ with period $2(N-1)$, so the cosine factors fold onto $m' = 0..N-1$ and are
    /// synthesised by one DCT-I (ends included), the sine factors by one DST-I.
    pub fn gradient_sq(&self, nx: usize, ny: usize) -> GridField {
        if nx < 3 || ny < 3 {
            return self.gradient_sq_dense(nx, ny);
        }
        let c = &self.coeffs;
        let (mx, my) = (c.nrows(), c.ncols());
        let pi = std::f64::consts::PI;
        let kx: Vec<f64> = (1..=mx)
            .map(|m| m as f64 * pi / self.membrane.length)
            .collect();
        let ky: Vec<f64> = (1..=my)
            .map(|n| n as f64 * pi / self.membrane.width)
            .collect();
        let cos_fold = |m: usize, n: usize| {
            let period = 2 * (n - 1);
            let r = m % period;
            if r < n {
                r
            } else {
                period - r
            }
        };
        let (ix_in, iy_in) = (nx - 2, ny - 2);
        // d/dx: cos along x (nx nodes), sin along y (interior)
        let mut bx = vec![0.0; nx * iy_in];
        let xs_cos: Vec<usize> = (1..=mx).map(|m| cos_fold(m, nx)).collect();
        for (j, ya) in (1..=my).map(|n| alias(n, ny)).enumerate() {
            let Some((nj, sy)) = ya else { continue };
            let row = &mut bx[(nj - 1) * nx..nj * nx];
            for ((v, &mi), k) in c.col_as_slice(j).iter().zip(&xs_cos).zip(&kx) {
                row[mi] += sy * k * v;
            }
        }
        for row in bx.chunks_mut(nx) {
            row[0] *= 2.0;
            row[nx - 1] *= 2.0;
        }
        rows(&mut bx, nx, Kind::Dct1); // [n'][ix]
        let mut t = transposed(&bx, nx, iy_in); // [ix][n']
        rows(&mut t, iy_in, Kind::Dst1); // [ix][iy interior]
        let gx = t;
        // d/dy: sin along x (interior), cos along y (ny nodes)
        let mut by = vec![0.0; ny * ix_in];
        let xs_sin: Vec<_> = (1..=mx).map(|m| alias(m, nx)).collect();
        for (j, k) in ky.iter().enumerate() {
            let nj = cos_fold(j + 1, ny);
            let row = &mut by[nj * ix_in..(nj + 1) * ix_in];
            for (v, xa) in c.col_as_slice(j).iter().zip(&xs_sin) {
                if let Some((mi, sx)) = xa {
                    row[mi - 1] += sx * k * v;
                }
            }
        }
        rows(&mut by, ix_in, Kind::Dst1); // [n'][ix interior]
        let mut t = transposed(&by, ix_in, ny); // [ix interior][n']
        for row in t.chunks_mut(ny) {
            row[0] *= 2.0;
            row[ny - 1] *= 2.0;
        }
        rows(&mut t, ny, Kind::Dct1); // [ix interior][iy]
        let gy = t;
        let mut values = vec![0.0; nx * ny];
        for iy in 0..ny {
            for ix in 0..nx {
                let a = if (1..=iy_in).contains(&iy) {
                    gx[ix * iy_in + iy - 1]
                } else {
                    0.0
                };
                let b = if (1..=ix_in).contains(&ix) {
                    gy[(ix - 1) * ny + iy]
                } else {
                    0.0
                };
                values[(ny - 1 - iy) * nx + ix] = a * a + b * b;
            }
        }
        GridField { nx, ny, values }
    }

    /// [`ModalField::gradient_sq`] by direct summation (tiny grids, and the check).
    fn gradient_sq_dense(&self, nx: usize, ny: usize) -> GridField {
        let (mx, my) = (self.coeffs.nrows(), self.coeffs.ncols());
        let (lx, ly) = (self.membrane.length, self.membrane.width);
        let k = |j: usize, l: f64| (j + 1) as f64 * std::f64::consts::PI / l;
        let sx = node_sine_table(nx, mx);
        let sy = node_sine_table(ny, my);
        let mut cx = node_cosine_table(nx, mx);
        let mut cy = node_cosine_table(ny, my);
        for j in 0..mx {
            cx.col_as_slice_mut(j)
                .iter_mut()
                .for_each(|v| *v *= k(j, lx));
        }
        for j in 0..my {
            cy.col_as_slice_mut(j)
                .iter_mut()
                .for_each(|v| *v *= k(j, ly));
        }
        let gx = &cx * &self.coeffs * sy.transpose();
        let gy = &sx * &self.coeffs * cy.transpose();
        let mut values = vec![0.0; nx * ny];
        for iy in 0..ny {
            for ix in 0..nx {
                values[(ny - 1 - iy) * nx + ix] = gx[(ix, iy)].powi(2) + gy[(ix, iy)].powi(2);
            }
        }
        GridField { nx, ny, values }
    }

    /// The field at one point.
    pub fn value_at(&self, x: f64, y: f64) -> f64 {
        let (mx, my) = (self.coeffs.nrows(), self.coeffs.ncols());
        let sx: Vec<f64> = (1..=mx)
            .map(|m| (m as f64 * std::f64::consts::PI / self.membrane.length * x).sin())
            .collect();
        let sy: Vec<f64> = (1..=my)
            .map(|n| (n as f64 * std::f64::consts::PI / self.membrane.width * y).sin())
            .collect();
        let mut acc = 0.0;
        for (j, syj) in sy.iter().enumerate() {
            for (i, sxi) in sx.iter().enumerate() {
                acc += self.coeffs[(i, j)] * sxi * syj;
            }
        }
        acc
    }

    /// The largest and the smallest value of the series, with where they are.
    ///
    /// `grid` is this field on a grid of nodes (edges included, as
    /// [`ModalField::evaluate`] draws it). Its best interior local maxima and minima (up to
    /// four of each, at least half the best node's magnitude) are refined by Newton's method on the series itself, from the vertex
    /// of the quadratic through each one's 3 x 3 nodes: value, gradient and Hessian
    /// $\partial_x^a\partial_y^b f = \sum_{m,n} c_{mn}\,\partial_x^a\sin(k_x x)\,\partial_y^b\sin(k_y y)$,
    /// each step held within one grid cell and taken only where it does not lose ground
    /// (halved up to 8 times). A climb stops when its step is below $10^{-10}$ of a cell or
    /// would gain less than $10^{-15}$ of the field's magnitude. The best vertex is climbed,
    /// and the others within four times its gain over its node (or $10^{-3}$ of its value)
    /// of it: the rest cannot rise above it unless the grid misses far more within a cell
    /// than it does there. Climbs advance in lockstep, so that
    /// each round is one product $C^\top T$ over the coefficients for every point at once
    /// ($T$ the x-factors of all of them): a large field is read once a round, not once a
    /// point. The edges hold 0, which bounds both extremes.
    ///
    /// What the render grid cannot see is not sought: a dip narrower than a cell beside an
    /// edge, where a truncated series rings (about $10^{-6}$ of the peak and below in a
    /// design), is missed, so an extreme that small is the grid's, refined.
    pub fn extremes(&self, grid: &GridField) -> Extremes {
        let cell = (
            self.membrane.length / (grid.nx.max(2) - 1) as f64,
            self.membrane.width / (grid.ny.max(2) - 1) as f64,
        );
        let scale = grid.max().abs().max(grid.min().abs());
        // every sign's best local extremes, started at the vertex of the quadratic through
        // their 3 x 3 nodes; those whose vertex lies within four times the best one's gain
        // over its node (or 1e-3 of its value) of it are climbed, all in lockstep
        let mut climbs: Vec<Climb> = Vec::new();
        for sign in [1.0, -1.0] {
            let found: Vec<((f64, f64), f64, f64)> = grid
                .local_extremes(sign, 4)
                .into_iter()
                .map(|(ix, iy, v)| {
                    let (at, top) = grid.vertex(ix, iy, sign, cell);
                    (at, top, v)
                })
                .collect();
            let Some(&(_, best, node)) = found
                .iter()
                .max_by(|a, b| (sign * a.1).total_cmp(&(sign * b.1)))
            else {
                continue;
            };
            let margin = 4.0 * (sign * (best - node)).max(1e-3 * best.abs());
            climbs.extend(
                found
                    .iter()
                    .filter(|c| sign * c.1 >= sign * best - margin)
                    .map(|&((x, y), _, _)| Climb::new(sign, x, y)),
            );
        }
        self.advance(&mut climbs, cell, scale);
        let pick = |sign: f64| {
            climbs
                .iter()
                .filter(|c| (c.sign > 0.0) == (sign > 0.0))
                .map(|c| Extreme {
                    x: c.x,
                    y: c.y,
                    value: c.here[0],
                })
                .fold(
                    Extreme {
                        x: 0.0,
                        y: 0.0,
                        value: 0.0,
                    },
                    |a, b| {
                        if sign * b.value > sign * a.value {
                            b
                        } else {
                            a
                        }
                    },
                )
        };
        Extremes {
            max: pick(1.0),
            min: pick(-1.0),
        }
    }

    /// Runs `climbs` to their ends in lockstep, one product over the coefficients a round.
    fn advance(&self, climbs: &mut [Climb], cell: (f64, f64), scale: f64) {
        if climbs.is_empty() {
            return;
        }
        let points: Vec<(f64, f64)> = climbs.iter().map(|c| (c.x, c.y)).collect();
        for (climb, jet) in climbs.iter_mut().zip(self.jets(&points)) {
            climb.start(jet, cell, scale);
        }
        let (lx, ly) = (self.membrane.length, self.membrane.width);
        for _ in 0..64 {
            let live: Vec<usize> = (0..climbs.len()).filter(|&i| !climbs[i].done).collect();
            if live.is_empty() {
                break;
            }
            let trial: Vec<(f64, f64)> = live.iter().map(|&i| climbs[i].trial(lx, ly)).collect();
            for ((&i, p), jet) in live.iter().zip(&trial).zip(self.jets(&trial)) {
                climbs[i].judge(*p, jet, cell, scale);
            }
        }
    }

    /// $[f, f_x, f_y, f_{xx}, f_{xy}, f_{yy}]$ at each point: $U = C^\top T$ with the three
    /// x-factors $[\sin, k_x\cos, -k_x^2\sin]$ of every point as the columns of $T$ (one
    /// product over the coefficients), then sums over each point's y-factors.
    fn jets(&self, points: &[(f64, f64)]) -> Vec<[f64; 6]> {
        let (mx, my) = (self.coeffs.nrows(), self.coeffs.ncols());
        let pi = std::f64::consts::PI;
        let (ax, ay) = (pi / self.membrane.length, pi / self.membrane.width);
        let mut t = Mat::<f64>::zeros(mx, 3 * points.len());
        for (p, &(x, _)) in points.iter().enumerate() {
            for m in 0..mx {
                let k = (m + 1) as f64 * ax;
                let (s, c) = (k * x).sin_cos();
                t[(m, 3 * p)] = s;
                t[(m, 3 * p + 1)] = k * c;
                t[(m, 3 * p + 2)] = -k * k * s;
            }
        }
        let par = crate::resources::par_for(mx.max(my));
        let mut u = Mat::<f64>::zeros(my, t.ncols());
        faer::linalg::matmul::matmul(
            u.as_mut(),
            faer::Accum::Replace,
            self.coeffs.transpose(),
            t.as_ref(),
            1.0,
            par,
        );
        points
            .iter()
            .enumerate()
            .map(|(p, &(_, y))| {
                let mut out = [0.0; 6];
                for n in 0..my {
                    let k = (n + 1) as f64 * ay;
                    let (s, c) = (k * y).sin_cos();
                    let (u0, u1, u2) = (u[(n, 3 * p)], u[(n, 3 * p + 1)], u[(n, 3 * p + 2)]);
                    out[0] += u0 * s;
                    out[1] += u1 * s;
                    out[2] += u0 * k * c;
                    out[3] += u2 * s;
                    out[4] += u1 * k * c;
                    out[5] -= u0 * k * k * s;
                }
                out
            })
            .collect()
    }

    /// The exact $L^2$ norm squared (Parseval).
    pub fn norm_sq(&self) -> f64 {
        self.membrane.parseval() * self.coeffs.norm_l2().powi(2)
    }

    /// The pressure $p = \lambda\nabla^4 d - \nabla^2 d$ of this deformation.
    #[must_use]
    pub fn pressure(&self, basis: &ModalBasis) -> ModalField {
        let coeffs = Mat::from_fn(self.coeffs.nrows(), self.coeffs.ncols(), |i, j| {
            basis.pressure_factor(i + 1, j + 1) * self.coeffs[(i, j)]
        });
        ModalField {
            membrane: self.membrane,
            coeffs,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folded_gradient_equals_direct_summation() {
        // more modes than nodes, unequal sides, a rectangle: every fold is exercised
        let membrane = crate::model::basis::Membrane {
            length: 2.0,
            width: 3.5,
        };
        let c = faer::Mat::from_fn(37, 29, |i, j| {
            (((i * 7 + j * 13) % 19) as f64 - 9.0) / (1.0 + (i + j) as f64)
        });
        let f = ModalField {
            membrane,
            coeffs: c,
        };
        for (nx, ny) in [(3usize, 3usize), (9, 7), (17, 12), (40, 33)] {
            let fast = f.gradient_sq(nx, ny);
            let slow = f.gradient_sq_dense(nx, ny);
            let scale = slow.values.iter().copied().fold(0.0, f64::max);
            for (a, b) in fast.values.iter().zip(&slow.values) {
                assert!((a - b).abs() <= 1e-11 * scale, "{nx}x{ny}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let membrane = Membrane::default();
        let coeffs = Mat::from_fn(12, 9, |i, j| 1.0 / ((i + 1) * (j + 2)) as f64);
        let f = ModalField { membrane, coeffs };
        let n = 33;
        let g = f.gradient_sq(n, n);
        let xs = nodes(n, membrane.length);
        let h = 1e-6;
        for (iy, ix) in [(5usize, 7usize), (16, 16), (30, 2)] {
            let (x, y) = (xs[ix], xs[iy]);
            let dx = (f.value_at(x + h, y) - f.value_at(x - h, y)) / (2.0 * h);
            let dy = (f.value_at(x, y + h) - f.value_at(x, y - h)) / (2.0 * h);
            assert!((g.at(ix, iy) - (dx * dx + dy * dy)).abs() < 1e-7);
        }
    }

    #[test]
    fn folded_rendering_equals_direct_summation() {
        let membrane = Membrane {
            length: 2.0,
            width: 3.0,
        };
        let coeffs = Mat::from_fn(70, 55, |i, j| ((i * 31 + j * 17) % 23) as f64 / 23.0 - 0.4);
        let f = ModalField { membrane, coeffs };
        let (nx, ny) = (17, 12);
        let g = f.evaluate(nx, ny);
        let xs = nodes(nx, membrane.length);
        let ys = nodes(ny, membrane.width);
        for (iy, y) in ys.iter().enumerate() {
            for (ix, x) in xs.iter().enumerate() {
                let direct = f.value_at(*x, *y);
                assert!((g.at(ix, iy) - direct).abs() < 1e-11, "({ix},{iy})");
            }
        }
    }
}
