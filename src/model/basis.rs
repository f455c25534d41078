//! The modal (double sine series) basis of the linearised problem.
//!
//! The sheet obeys the linearised thin-film equation (paper eq. 2.13)
//! $$\partial_t d - \lambda \nabla^6 d + \nabla^4 d = -\nabla\cdot\boldsymbol f_F,$$
//! on the membrane $[0, l_x]\times[0, l_y]$ (the paper sets $l_x = l_y = \pi$), with the
//! simply-supported, zero-pressure edges of eqs. (2.15–2.16) and $d(t=0) = 0$.
//! The eigenfunctions are $\sin(k_x x)\sin(k_y y)$ with $k_x = m\pi/l_x$, $k_y = n\pi/l_y$,
//! $m, n = 1, 2, \dots$, and each mode relaxes with the rate (eq. 3.2b)
//! $$F(m,n) = k^4(\lambda k^2 + 1), \qquad k^2 = k_x^2 + k_y^2,$$
//! so a forcing switched on at $t = 0$ gives a mode the growth factor $1 - e^{-F t}$
//! ($1$ at steady state).
//!
//! Parseval on the membrane: $\int\\!\\!\int f g \\,dx\\,dy = \tfrac{l_x l_y}{4}\sum_{m,n} f_{mn} g_{mn}$.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use crate::error::{invalid, Result};

/// The dimensionless membrane $[0, l_x]\times[0, l_y]$; the paper's is $\pi\times\pi$.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Membrane {
    /// $l_x$, along image columns.
    pub length: f64,
    /// $l_y$, along image rows (bottom to top).
    pub width: f64,
}

impl Default for Membrane {
    fn default() -> Self {
        Membrane {
            length: PI,
            width: PI,
        }
    }
}

impl Membrane {
    /// Checks that both sides are finite and positive.
    pub fn validate(&self) -> Result<()> {
        if !(self.length.is_finite()
            && self.length > 0.0
            && self.width.is_finite()
            && self.width > 0.0)
        {
            return Err(invalid(format!(
                "membrane sides must be finite and positive (got {} x {})",
                self.length, self.width
            )));
        }
        Ok(())
    }

    /// The Parseval weight $l_x l_y / 4$.
    pub(crate) fn parseval(&self) -> f64 {
        self.length * self.width / 4.0
    }
}

/// A truncated modal basis: modes $m = 1..M_x$, $n = 1..M_y$, for one $\lambda$ and time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModalBasis {
    /// The membrane's sides.
    pub membrane: Membrane,
    /// Modes along x.
    pub modes_x: usize,
    /// Modes along y.
    pub modes_y: usize,
    /// Bending-to-stretching ratio $\lambda = B/(T l^{\*2})$ (eq. 2.7).
    pub lambda: f64,
    /// Dimensionless time since switch-on; `None` is the steady state.
    pub time: Option<f64>,
}

impl ModalBasis {
    /// $M$ modes in each direction on `membrane`.
    pub(crate) fn square(membrane: Membrane, m: usize, lambda: f64, time: Option<f64>) -> Self {
        ModalBasis {
            membrane,
            modes_x: m,
            modes_y: m,
            lambda,
            time,
        }
    }

    /// $k_x$ for the 1-based mode index `m`.
    pub(crate) fn kx(&self, m: usize) -> f64 {
        m as f64 * PI / self.membrane.length
    }

    /// $k_y$ for the 1-based mode index `n`.
    pub(crate) fn ky(&self, n: usize) -> f64 {
        n as f64 * PI / self.membrane.width
    }

    /// The modal rate $F(m,n) = k^4(\lambda k^2 + 1)$ (eq. 3.2b), 1-based indices.
    pub fn rate(&self, m: usize, n: usize) -> f64 {
        let k2 = self.kx(m).powi(2) + self.ky(n).powi(2);
        k2 * k2 * (self.lambda * k2 + 1.0)
    }

    /// The growth factor $1 - e^{-F t}$, or 1 at steady state.
    pub(crate) fn growth(&self, rate: f64) -> f64 {
        match self.time {
            None => 1.0,
            Some(t) => -(-rate * t).exp_m1(),
        }
    }

    /// The non-separable part of a patch response,
    /// $s(m,n) = \dfrac{16}{l_x l_y\\,k_y\\,F(m,n)}\\,(1 - e^{-F t})$, as an $M_x\times M_y$ array.
    ///
    /// A rectangle $|x-c_x|\le L_x$, $|y-c_y|\le L_y$ with $f_{Fx} = 1$ has the sine
    /// coefficients $s(m,n)\\,\cos(k_x c_x)\sin(k_x L_x)\\,\sin(k_y c_y)\sin(k_y L_y)$: the paper's
    /// eq. (3.2) for $l_x = l_y = \pi$, where $16/(\pi^2 n F)$ appears.
    pub(crate) fn response_scale(&self) -> faer::Mat<f64> {
        let c = 16.0 / (self.membrane.length * self.membrane.width);
        faer::Mat::from_fn(self.modes_x, self.modes_y, |i, j| {
            let f = self.rate(i + 1, j + 1);
            c / (self.ky(j + 1) * f) * self.growth(f)
        })
    }

    /// The pressure multiplier $\lambda k^4 + k^2$: $p = \lambda\nabla^4 d - \nabla^2 d$ (eq. 2.8).
    pub(crate) fn pressure_factor(&self, m: usize, n: usize) -> f64 {
        let k2 = self.kx(m).powi(2) + self.ky(n).powi(2);
        self.lambda * k2 * k2 + k2
    }

    /// Checks $\lambda \ge 0$, $t \ge 0$ and the mode counts.
    pub fn validate(&self) -> Result<()> {
        self.membrane.validate()?;
        validate_lambda_time(self.lambda, self.time)?;
        if self.modes_x == 0 || self.modes_y == 0 {
            return Err(invalid("the number of modes must be at least 1"));
        }
        Ok(())
    }
}

pub(crate) fn validate_lambda_time(lambda: f64, time: Option<f64>) -> Result<()> {
    if !(lambda.is_finite() && lambda >= 0.0) {
        return Err(invalid(format!(
            "lambda must be finite and non-negative (got {lambda})"
        )));
    }
    if let Some(t) = time {
        if !(t.is_finite() && t >= 0.0) {
            return Err(invalid(format!(
                "time must be finite and non-negative (got {t})"
            )));
        }
    }
    Ok(())
}

/// The table $\sin(\pi\\, s_i\\, j / p)$ for rows $i$ (row step $s_i$ = `step(i)`) and modes
/// $j = 1..M$: exact, as look-ups into one period of $2p$ sines, with the integer angle
/// advanced by $s_i$ per mode (no division in the loop).
pub(crate) fn periodic_sine_table(
    rows: usize,
    modes: usize,
    p: usize,
    step: impl Fn(usize) -> usize,
) -> faer::Mat<f64> {
    periodic_table(rows, modes, p, step, f64::sin)
}

/// As [`periodic_sine_table`] for any $2\pi$-periodic `wave` (sine or cosine).
pub(crate) fn periodic_table(
    rows: usize,
    modes: usize,
    p: usize,
    step: impl Fn(usize) -> usize,
    wave: fn(f64) -> f64,
) -> faer::Mat<f64> {
    let period = 2 * p;
    let table: Vec<f64> = (0..period)
        .map(|r| wave(PI * r as f64 / p as f64))
        .collect();
    let steps: Vec<usize> = (0..rows).map(|i| step(i) % period).collect();
    let mut angle = vec![0usize; rows];
    let mut out = faer::Mat::<f64>::zeros(rows, modes);
    for j in 0..modes {
        let col = out.col_as_slice_mut(j);
        for ((v, a), s) in col.iter_mut().zip(angle.iter_mut()).zip(&steps) {
            *a += s;
            if *a >= period {
                *a -= period;
            }
            *v = table[*a];
        }
    }
    out
}

/// $\sin(k_j x_i)$ on `n` equally spaced nodes of $[0, l]$ (edges included), $j = 1..M$:
/// $k_j x_i = \pi i j/(n-1)$.
pub(crate) fn node_sine_table(n: usize, modes: usize) -> faer::Mat<f64> {
    if n < 2 {
        return faer::Mat::from_fn(n, modes, |_, j| (PI * (j + 1) as f64 / 2.0).sin());
    }
    periodic_sine_table(n, modes, n - 1, |i| i)
}

/// $\cos(k_j x_i)$ on the same nodes.
pub(crate) fn node_cosine_table(n: usize, modes: usize) -> faer::Mat<f64> {
    if n < 2 {
        return faer::Mat::from_fn(n, modes, |_, j| (PI * (j + 1) as f64 / 2.0).cos());
    }
    periodic_table(n, modes, n - 1, |i| i, f64::cos)
}
