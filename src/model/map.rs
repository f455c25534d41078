//! The forward map of a uniform patch grid as a linear operator, amplitudes → deformation
//! on the nodes, and its adjoint: for a user's own solver or controller (Python wraps it
//! as a `scipy.sparse.linalg.LinearOperator`).
//!
//! With the patch factors $X$ ($M_x\times D_x$) and $Y$ ($M_y\times D_y$) of
//! [`crate::model::patches::patch_response`], the response scale $s$ (eq. 3.6) and the
//! sine tables of the nodes $S_x$ ($N_x\times M_x$), $S_y$ ($N_y\times M_y$), the map of an
//! amplitude matrix $A$ ($D_x\times D_y$) is separable,
//! $$F(A) = S_x\big(s\circ(XAY^\top)\big)S_y^\top,\qquad
//!   F^\top(G) = X^\top\big(s\circ(S_x^\top GS_y)\big)Y,$$
//! $O(NM(N + M) + MD(M + D))$ each way, and never a dense $N^2\times D^2$ matrix. The
//! steady state or a time (the rates' factor is in $s$), as [`ForwardSettings`] has it.

use faer::Mat;

use crate::error::{invalid, Result};
use crate::model::basis::{node_sine_table, ModalBasis};
use crate::model::forward::ForwardSettings;
use crate::model::patches::PatchGrid;

/// The forward map of a uniform patch grid (module docs).
#[derive(Clone, Debug)]
pub struct ForwardMap {
    grid: PatchGrid,
    nodes: usize,
    /// $X$, $Y$ of one column and one row of patches.
    x: Mat<f64>,
    y: Mat<f64>,
    scale: Mat<f64>,
    sx: Mat<f64>,
    sy: Mat<f64>,
}

impl ForwardMap {
    /// The map of `grid`'s amplitudes to the deformation on `settings.grid` nodes per
    /// side, with `settings`' lambda, time, membrane and modes.
    pub fn new(grid: PatchGrid, settings: &ForwardSettings) -> Result<ForwardMap> {
        settings.validate()?;
        grid.validate()?;
        let m = settings.modes_used();
        let n = settings.grid;
        let (d, nf) = (grid.nx.max(grid.ny) as f64, n as f64);
        // the sine tables, the factors and the scale, and one product's intermediates
        crate::resources::ensure_fits(
            "modes",
            m,
            &|mm| 8.0 * (mm as f64) * (3.0 * nf + 2.0 * d + 3.0 * mm as f64) + 16.0 * nf * nf,
            "the forward map",
        )?;
        let basis = ModalBasis::square(settings.membrane, m, settings.lambda, settings.time);
        Ok(ForwardMap {
            grid,
            nodes: n,
            x: grid.x_factors(&basis),
            y: grid.y_factors(&basis),
            scale: basis.response_scale(),
            sx: node_sine_table(n, m),
            sy: node_sine_table(n, m),
        })
    }

    /// The patch grid.
    pub fn grid(&self) -> PatchGrid {
        self.grid
    }

    /// Nodes per side of the deformation.
    pub fn nodes(&self) -> usize {
        self.nodes
    }

    /// The deformation of `amplitudes` (the patches in the order of `amplitudes.npy`,
    /// row-major, row 0 at y = 0) on the nodes, row-major, row 0 at y = 0.
    pub fn apply(&self, amplitudes: &[f64]) -> Result<Vec<f64>> {
        let (dx, dy) = (self.grid.nx, self.grid.ny);
        if amplitudes.len() != dx * dy {
            return Err(invalid(format!(
                "the forward map takes {} amplitudes ({dx} x {dy}), got {}",
                dx * dy,
                amplitudes.len()
            )));
        }
        let a = Mat::from_fn(dx, dy, |p, q| amplitudes[q * dx + p]);
        let mut c = &self.x * &a * self.y.transpose();
        hadamard(&mut c, &self.scale);
        let v = &self.sx * &c * self.sy.transpose();
        let n = self.nodes;
        Ok((0..n * n).map(|k| v[(k % n, k / n)]).collect())
    }

    /// The adjoint: $\langle F a, g\rangle = \langle a, F^\top g\rangle$ for `values` on the
    /// nodes (row-major, row 0 at y = 0), in the amplitudes' order.
    pub fn adjoint(&self, values: &[f64]) -> Result<Vec<f64>> {
        let n = self.nodes;
        if values.len() != n * n {
            return Err(invalid(format!(
                "the forward map's adjoint takes {} node values ({n} x {n}), got {}",
                n * n,
                values.len()
            )));
        }
        let g = Mat::from_fn(n, n, |ix, iy| values[iy * n + ix]);
        let mut c = self.sx.transpose() * &g * &self.sy;
        hadamard(&mut c, &self.scale);
        let a = self.x.transpose() * &c * &self.y;
        let dx = self.grid.nx;
        Ok((0..dx * self.grid.ny)
            .map(|k| a[(k % dx, k / dx)])
            .collect())
    }
}

fn hadamard(c: &mut Mat<f64>, s: &Mat<f64>) {
    for j in 0..c.ncols() {
        for i in 0..c.nrows() {
            c[(i, j)] *= s[(i, j)];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::actuators::{Actuators, DriveGrid};
    use crate::vector::{dot, Lcg};

    #[test]
    fn the_map_is_the_forward_run_and_its_adjoint_is_its_transpose() {
        for (grid, time) in [
            (PatchGrid::new(6, 4), None),
            (PatchGrid::new(5, 5), Some(0.3)),
        ] {
            let settings = ForwardSettings::default().grid(33).lambda(0.1).time(time);
            let map = ForwardMap::new(grid, &settings).unwrap();
            let mut rng = Lcg(5);
            let a: Vec<f64> = (0..grid.len()).map(|_| rng.next()).collect();
            let d = map.apply(&a).unwrap();
            // the forward run of the same grid (its field top row first)
            let drive = DriveGrid::new(grid, vec![0.0], vec![a.clone()]).unwrap();
            let run =
                crate::model::forward::forward_driven(Actuators::Grid(&drive), &settings).unwrap();
            let f = &run.deformation_grid;
            let scale = f.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for iy in 0..33 {
                for ix in 0..33 {
                    let (ours, theirs) = (d[iy * 33 + ix], f.values[(32 - iy) * 33 + ix]);
                    assert!(
                        (ours - theirs).abs() <= 1e-12 * scale,
                        "{grid:?} ({ix}, {iy}): {ours} vs {theirs}"
                    );
                }
            }
            let g: Vec<f64> = (0..33 * 33).map(|_| rng.next()).collect();
            let (lhs, rhs) = (dot(&d, &g), dot(&a, &map.adjoint(&g).unwrap()));
            assert!(
                (lhs - rhs).abs() <= 1e-12 * lhs.abs().max(rhs.abs()),
                "{lhs} vs {rhs}"
            );
        }
    }

    #[test]
    fn the_map_refuses_arrays_of_the_wrong_size() {
        let map =
            ForwardMap::new(PatchGrid::new(4, 4), &ForwardSettings::default().grid(9)).unwrap();
        assert!(map.apply(&[0.0; 15]).is_err());
        assert!(map.adjoint(&[0.0; 80]).is_err());
    }
}
