//! Actuation patches and their closed-form modal responses.
//!
//! A rectangle patch $|x - c_x| \le L_x$, $|y - c_y| \le L_y$ with $f_{Fx} = a$ on it has the
//! sine coefficients (paper eq. 3.2, generalised to a rectangle and a $l_x\times l_y$ membrane)
//! $$d_{mn} = a\\, s(m,n)\\, X(m)\\, Y(n),\quad X(m) = \cos(k_x c_x)\sin(k_x L_x),\quad
//!   Y(n) = \sin(k_y c_y)\sin(k_y L_y),$$
//! with $s(m,n)$ from [`crate::model::basis`]. Everything but $s$ separates in $m$ and $n$, which is
//! what makes the Gram matrix a product of small dense matrices.
//!
//! The $D_x\times D_y$ grid tiles the membrane with pitches $w_x = l_x/D_x$, $w_y = l_y/D_y$:
//! centres $(2p-1)w_x/2$ and $(2q-1)w_y/2$. With the fill factors $F_x, F_y \in (0, 1]$ (the
//! electrode width over the pitch, [`Fill`]) the half-widths are $L_x = F_xw_x/2$,
//! $L_y = F_yw_y/2$, and the gaps $(1-F)w$ between neighbours carry no slip. At full fill
//! the $X$ factors of one x-row telescope, $\sum_p X_p(m) = \tfrac12[\sin(k_x l_x) - \sin 0]
//! = 0$: adding one constant to every patch of an x-row changes no deformation (the gauge
//! of §5). With gaps ($F_x < 1$) it does, but only through the modes $m \equiv 0 \pmod{2D_x}$,
//! pitch-scale ripples ([`crate::problem::spectral`] says how the design treats them).

use faer::Mat;
use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};
use crate::model::basis::{Membrane, ModalBasis};

/// One rectangular patch of uniform slip forcing $f_{Fx}$.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Patch {
    /// Centre, x.
    pub cx: f64,
    /// Centre, y.
    pub cy: f64,
    /// Half its width along x.
    pub half_width_x: f64,
    /// Half its width along y.
    pub half_width_y: f64,
}

impl Patch {
    /// A square patch of half-width `half_width` centred at `(cx, cy)`.
    pub fn square(cx: f64, cy: f64, half_width: f64) -> Patch {
        Patch {
            cx,
            cy,
            half_width_x: half_width,
            half_width_y: half_width,
        }
    }

    /// Checks that the patch is non-degenerate and lies inside the membrane.
    pub fn validate(&self, membrane: &Membrane) -> Result<()> {
        let vals = [self.cx, self.cy, self.half_width_x, self.half_width_y];
        if vals.iter().any(|v| !v.is_finite()) {
            return Err(invalid(format!("patch {self:?} has a non-finite value")));
        }
        if self.half_width_x <= 0.0 || self.half_width_y <= 0.0 {
            return Err(invalid(format!(
                "patch at ({}, {}) must have a positive half-width",
                self.cx, self.cy
            )));
        }
        let slack = 1e-12 * membrane.length.max(membrane.width);
        if self.cx - self.half_width_x < -slack
            || self.cx + self.half_width_x > membrane.length + slack
            || self.cy - self.half_width_y < -slack
            || self.cy + self.half_width_y > membrane.width + slack
        {
            return Err(invalid(format!(
                "patch at ({}, {}) with half-widths ({}, {}) lies outside the membrane [0, {}] x [0, {}]",
                self.cx,
                self.cy,
                self.half_width_x,
                self.half_width_y,
                membrane.length,
                membrane.width
            )));
        }
        Ok(())
    }
}

/// The fill factors: each electrode's width over the pitch, per axis, in $(0, 1]$ (1: the
/// patches tile the floor edge to edge, as in the paper).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Fill {
    /// $F_x$.
    pub x: f64,
    /// $F_y$.
    pub y: f64,
}

impl Default for Fill {
    fn default() -> Fill {
        Fill::FULL
    }
}

impl Fill {
    /// Edge-to-edge patches.
    pub const FULL: Fill = Fill { x: 1.0, y: 1.0 };

    /// The same fill along both axes.
    pub fn uniform(f: f64) -> Fill {
        Fill { x: f, y: f }
    }

    /// The fill of electrodes with a clear gap `gap` between neighbours, at the pitches
    /// `pitch` (x, y), all in one unit.
    pub fn from_gap(gap: f64, pitch: (f64, f64)) -> Result<Fill> {
        if !(gap.is_finite() && gap >= 0.0) {
            return Err(invalid(format!(
                "the electrode gap must be finite and non-negative (got {gap})"
            )));
        }
        let fill = Fill {
            x: 1.0 - gap / pitch.0,
            y: 1.0 - gap / pitch.1,
        };
        if fill.x <= 0.0 || fill.y <= 0.0 {
            return Err(invalid(format!(
                "an electrode gap of {gap} leaves no electrode at the pitch {} x {}",
                pitch.0, pitch.1
            )));
        }
        fill.validate()?;
        Ok(fill)
    }

    /// True at full fill along both axes (the paper's tiling).
    pub fn is_full(&self) -> bool {
        self.x >= 1.0 && self.y >= 1.0
    }

    /// Checks both factors lie in $(0, 1]$.
    pub fn validate(&self) -> Result<()> {
        for (name, f) in [("x", self.x), ("y", self.y)] {
            if !(f.is_finite() && f > 0.0 && f <= 1.0) {
                return Err(invalid(format!(
                    "the fill factor along {name} (electrode width over pitch) must lie in (0, 1], got {f}"
                )));
            }
        }
        Ok(())
    }
}

/// `F` when both axes agree, `FX,FY` otherwise (what [`std::str::FromStr`] reads back).
impl std::fmt::Display for Fill {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.x.to_bits() == self.y.to_bits() {
            write!(f, "{}", self.x)
        } else {
            write!(f, "{},{}", self.x, self.y)
        }
    }
}

/// `F` or `FX,FY` (the CLI's `--fill`), validated.
impl std::str::FromStr for Fill {
    type Err = crate::error::Error;

    fn from_str(s: &str) -> Result<Fill> {
        let bad = || {
            invalid(format!(
                "a fill factor is F or FX,FY with numbers in (0, 1] (e.g. 0.8 or 0.9,0.7), got '{s}'"
            ))
        };
        let num = |t: &str| t.trim().parse::<f64>().map_err(|_| bad());
        let fill = match s.split_once(',') {
            Some((a, b)) => Fill {
                x: num(a)?,
                y: num(b)?,
            },
            None => Fill::uniform(num(s)?),
        };
        fill.validate()?;
        Ok(fill)
    }
}

/// The $D_x\times D_y$ grid of patches on the membrane, at uniform pitch.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PatchGrid {
    /// $D_x$: patches along x (image columns).
    pub nx: usize,
    /// $D_y$: patches along y (image rows).
    pub ny: usize,
    /// Electrode width over pitch per axis (full fill when absent).
    #[serde(default, skip_serializing_if = "Fill::is_full")]
    pub fill: Fill,
}

impl PatchGrid {
    /// A $D_x\times D_y$ grid at full fill.
    pub fn new(nx: usize, ny: usize) -> PatchGrid {
        PatchGrid {
            nx,
            ny,
            fill: Fill::FULL,
        }
    }

    /// The paper's square $D\times D$ grid.
    pub fn square(d: usize) -> PatchGrid {
        PatchGrid::new(d, d)
    }

    /// The same grid with electrodes of fill `fill`.
    #[must_use]
    pub fn with_fill(self, fill: Fill) -> PatchGrid {
        PatchGrid { fill, ..self }
    }

    /// True when row constants drive nothing at all (full fill along x): the gauge of §5 is
    /// exact. Otherwise it is held (see [`crate::problem::spectral`]).
    pub fn gauge_exact(&self) -> bool {
        self.fill.x >= 1.0
    }

    /// Number of patches $D_x D_y$.
    pub fn len(&self) -> usize {
        self.nx * self.ny
    }

    /// True when the grid has no patch.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The rank of the Gram matrix: $(D_x - 1) D_y$, one gauge direction per x-row.
    pub fn gauge_free_dim(&self) -> usize {
        self.nx.saturating_sub(1) * self.ny
    }

    /// The patch in column `p` (x, from 0) and row `q` (y, from 0 at the bottom): centred
    /// in its cell of the pitch, its half-widths the fill's share of half the pitch.
    pub fn patch(&self, membrane: &Membrane, p: usize, q: usize) -> Patch {
        let lx = membrane.length / (2.0 * self.nx as f64);
        let ly = membrane.width / (2.0 * self.ny as f64);
        Patch {
            cx: (2 * p + 1) as f64 * lx,
            cy: (2 * q + 1) as f64 * ly,
            half_width_x: self.fill.x * lx,
            half_width_y: self.fill.y * ly,
        }
    }

    /// Checks the grid has at least two columns and one row, and its fill.
    pub fn validate(&self) -> Result<()> {
        self.fill.validate()?;
        if self.nx == 0 || self.ny == 0 {
            return Err(invalid(format!(
                "resolution must be at least 1 (got {} x {})",
                self.nx, self.ny
            )));
        }
        if self.nx < 2 {
            return Err(invalid(
                "resolution along x must be at least 2: a single column of patches drives no deformation (its gauge absorbs it)",
            ));
        }
        Ok(())
    }

    /// $X(m, p) = \cos(k_x c_{x,p})\sin(k_x L_x)$, an $M_x\times D_x$ matrix.
    pub(crate) fn x_factors(&self, basis: &ModalBasis) -> Mat<f64> {
        let patches: Vec<Patch> = (0..self.nx)
            .map(|p| self.patch(&basis.membrane, p, 0))
            .collect();
        x_factors(basis, &patches)
    }

    /// $Y(n, q) = \sin(k_y c_{y,q})\sin(k_y L_y)$, an $M_y\times D_y$ matrix.
    pub(crate) fn y_factors(&self, basis: &ModalBasis) -> Mat<f64> {
        let patches: Vec<Patch> = (0..self.ny)
            .map(|q| self.patch(&basis.membrane, 0, q))
            .collect();
        y_factors(basis, &patches)
    }
}

/// `D` for a square grid, `DXxDY` otherwise (what [`std::str::FromStr`] reads back).
impl std::fmt::Display for PatchGrid {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.nx == self.ny {
            write!(f, "{}", self.nx)
        } else {
            write!(f, "{}x{}", self.nx, self.ny)
        }
    }
}

/// `D` (a D x D grid) or `DXxDY` (e.g. `32x16`: 32 patches along x, 16 along y), as the
/// CLI's `--resolution` takes it; the grid is validated ([`PatchGrid::validate`]).
impl std::str::FromStr for PatchGrid {
    type Err = crate::error::Error;

    fn from_str(s: &str) -> Result<PatchGrid> {
        let bad = || {
            invalid(format!(
                "a resolution is D or DXxDY with whole numbers (e.g. 28 or 32x16), got '{s}'"
            ))
        };
        let t = s.trim();
        let grid = match t.split_once(['x', 'X']) {
            Some((a, b)) => PatchGrid::new(
                a.trim().parse().map_err(|_| bad())?,
                b.trim().parse().map_err(|_| bad())?,
            ),
            None => PatchGrid::square(t.parse().map_err(|_| bad())?),
        };
        grid.validate()?;
        Ok(grid)
    }
}

/// $X(m, i) = \cos(k_x c_{x,i})\sin(k_x L_{x,i})$ for each patch `i`.
pub(crate) fn x_factors(basis: &ModalBasis, patches: &[Patch]) -> Mat<f64> {
    Mat::from_fn(basis.modes_x, patches.len(), |i, j| {
        let k = basis.kx(i + 1);
        (k * patches[j].cx).cos() * (k * patches[j].half_width_x).sin()
    })
}

/// $Y(n, i) = \sin(k_y c_{y,i})\sin(k_y L_{y,i})$ for each patch `i`.
pub(crate) fn y_factors(basis: &ModalBasis, patches: &[Patch]) -> Mat<f64> {
    Mat::from_fn(basis.modes_y, patches.len(), |i, j| {
        let k = basis.ky(i + 1);
        (k * patches[j].cy).sin() * (k * patches[j].half_width_y).sin()
    })
}

/// The modal coefficients ($M_x\times M_y$) of the deformation driven by patches with the
/// given amplitudes: $d_{mn} = s(m,n)\sum_i a_i X_i(m) Y_i(n)$, as one product
/// $s \circ (X\\,\mathrm{diag}(a)\\,Y^\top)$.
pub fn patch_response(basis: &ModalBasis, patches: &[Patch], amplitudes: &[f64]) -> Mat<f64> {
    let x = x_factors(basis, patches);
    let y = y_factors(basis, patches);
    let xa = Mat::from_fn(x.nrows(), x.ncols(), |i, j| x[(i, j)] * amplitudes[j]);
    let mut d = &xa * y.transpose();
    let s = basis.response_scale();
    for j in 0..d.ncols() {
        for i in 0..d.nrows() {
            d[(i, j)] *= s[(i, j)];
        }
    }
    d
}
