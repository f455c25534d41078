//! Modal fields and their evaluation on a render grid.
//!
//! A field is its $M_x\times M_y$ sine-coefficient array $c_{mn}$;
//! $f(x,y) = \sum_{m,n} c_{mn}\sin(k_x x)\sin(k_y y)$ is evaluated on a grid as the product
//! $S_x\,C\,S_y^\top$ of two sine tables. The pressure of a deformation is
//! $p = \lambda\nabla^4 d - \nabla^2 d$ (eq. 2.8), i.e. $p_{mn} = (\lambda k^4 + k^2)d_{mn}$.

use faer::Mat;

use crate::basis::{node_sine_table, Membrane, ModalBasis};

/// A field on the membrane held as sine coefficients.
#[derive(Clone, Debug)]
pub struct ModalField {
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

/// `n` equally spaced nodes on $[0, l]$, both ends included.
pub(crate) fn nodes(n: usize, l: f64) -> Vec<f64> {
    if n == 1 {
        return vec![0.5 * l];
    }
    (0..n).map(|i| l * i as f64 / (n - 1) as f64).collect()
}

impl ModalField {
    /// Samples the field on `nx` x `ny` nodes.
    pub fn evaluate(&self, nx: usize, ny: usize) -> GridField {
        let sx = node_sine_table(nx, self.coeffs.nrows());
        let sy = node_sine_table(ny, self.coeffs.ncols());
        let v = &sx * &self.coeffs * sy.transpose(); // nx x ny
        let mut values = vec![0.0; nx * ny];
        for iy in 0..ny {
            let row = ny - 1 - iy;
            for ix in 0..nx {
                values[row * nx + ix] = v[(ix, iy)];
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

    /// The exact $L^2$ norm squared (Parseval).
    pub fn norm_sq(&self) -> f64 {
        self.membrane.parseval() * self.coeffs.squared_norm_l2()
    }

    /// The pressure $p = \lambda\nabla^4 d - \nabla^2 d$ of this deformation.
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
