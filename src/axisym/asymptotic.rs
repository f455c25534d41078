//! The weakly nonlinear asymptotics of §6.2 for the Bessel actuation (eq. 6.11),
//! $f_F = V_rJ_1(\chi_1 r/R_m)H(t)$, $\chi_1$ the first zero of $J_0$.
//!
//! Leading order (eq. 6.12), $\bar r = \chi r/R_m$, $\tau = 1 - e^{-\chi^4t/R_m^4}$:
//! $$d^{(0)} = -\frac{V_rR_m^3}{\chi^3}J_0(\bar r)\\,\tau,$$
//! first-order tension (eq. 6.13) and its maximum at $r = 0$ (eq. 6.14):
//! $$T_r^{(1)} = \frac{V_r^2R_m^4}{4\chi^4}\Big[\frac{\nu J_1(\chi)^2}{1-\nu} + J_0(\bar r)^2 +
//!   J_1(\bar r)^2 - \frac{J_0(\bar r)J_1(\bar r)}{\bar r}\Big]\tau^2,\qquad
//!   T^{(1)}\_{r,\max} = \frac{V_r^2R_m^4}{4\chi^4}\Big[\frac{\nu J_1(\chi)^2}{1-\nu}+\frac12\Big]\tau^2,$$
//! and the steady first-order deflection (eq. 6.15),
//! $d^{(1)}\_s(r) = \int_r^{R_m}T^{(1)}\_{r,s}\\,\partial_\xi d^{(0)}\_s\\,d\xi$, by Gauss–Legendre
//! quadrature. The large-$\alpha$ scaling (eq. 6.16) is $d\sim V_r^{1/3}\alpha^{-1/3}$,
//! $T_r \sim V_r^{2/3}\alpha^{1/3}$.

/// $\chi_1$, the first zero of $J_0$.
pub const CHI1: f64 = 2.404_825_557_695_773;

/// $J_0$ and $J_1$ (libm).
pub(crate) fn j0(x: f64) -> f64 {
    libm::j0(x)
}

pub(crate) fn j1(x: f64) -> f64 {
    libm::j1(x)
}

/// The closed forms for one Bessel actuation.
#[derive(Clone, Copy, Debug)]
pub struct Asymptotics {
    /// The Bessel amplitude $V_r$.
    pub vr: f64,
    /// Poisson's ratio.
    pub nu: f64,
    /// $R_m$.
    pub radius: f64,
}

impl Asymptotics {
    fn growth(&self, time: Option<f64>) -> f64 {
        match time {
            None => 1.0,
            Some(t) => -(-(CHI1 / self.radius).powi(4) * t).exp_m1(),
        }
    }

    /// $d^{(0)}(r, t)$ (eq. 6.12); `None` is the steady state.
    pub fn d0(&self, r: f64, time: Option<f64>) -> f64 {
        let rb = CHI1 * r / self.radius;
        -self.vr * self.radius.powi(3) / CHI1.powi(3) * j0(rb) * self.growth(time)
    }

    /// $\partial_r d^{(0)}\_s$.
    fn d0_slope(&self, r: f64) -> f64 {
        let rb = CHI1 * r / self.radius;
        self.vr * self.radius.powi(2) / CHI1.powi(2) * j1(rb)
    }

    /// $T^{(1)}\_r(r, t)$ (eq. 6.13).
    pub fn t1(&self, r: f64, time: Option<f64>) -> f64 {
        let rb = CHI1 * r / self.radius;
        let ratio = if rb.abs() < 1e-6 {
            0.5 - rb * rb / 16.0
        } else {
            j0(rb) * j1(rb) / rb
        };
        let bracket =
            self.nu * j1(CHI1).powi(2) / (1.0 - self.nu) + j0(rb).powi(2) + j1(rb).powi(2) - ratio;
        self.vr.powi(2) * self.radius.powi(4) / (4.0 * CHI1.powi(4))
            * bracket
            * self.growth(time).powi(2)
    }

    /// $T^{(1)}\_{r,\max}$ (eq. 6.14).
    pub fn t1_max(&self, time: Option<f64>) -> f64 {
        self.vr.powi(2) * self.radius.powi(4) / (4.0 * CHI1.powi(4))
            * (self.nu * j1(CHI1).powi(2) / (1.0 - self.nu) + 0.5)
            * self.growth(time).powi(2)
    }

    /// $d^{(1)}\_s(r)$ (eq. 6.15).
    pub fn d1_steady(&self, r: f64) -> f64 {
        let (x, w) = gauss_legendre(48);
        let (a, b) = (r, self.radius);
        let half = 0.5 * (b - a);
        x.iter()
            .zip(&w)
            .map(|(xi, wi)| {
                let s = a + half * (xi + 1.0);
                wi * half * self.t1(s, None) * self.d0_slope(s)
            })
            .sum()
    }
}

/// $(P_n(z), P_n'(z))$ by the three-term recurrence.
fn legendre(n: usize, z: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, z);
    for k in 2..=n {
        let p2 = ((2 * k - 1) as f64 * z * p1 - (k - 1) as f64 * p0) / k as f64;
        p0 = p1;
        p1 = p2;
    }
    (p1, n as f64 * (z * p1 - p0) / (z * z - 1.0))
}

/// Gauss–Legendre nodes and weights on $[-1, 1]$ (Newton on $P_n$).
pub(crate) fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        for _ in 0..100 {
            let (p, dp) = legendre(n, z);
            let dz = p / dp;
            z -= dz;
            if dz.abs() < 1e-16 {
                break;
            }
        }
        let (_, dp) = legendre(n, z);
        x[i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
    }
    (x, w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_and_the_closed_forms_hold() {
        let (x, w) = gauss_legendre(20);
        let int: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(30)).sum();
        assert!((int - 2.0 / 31.0).abs() < 1e-14);
        assert!(j0(CHI1).abs() < 1e-15);
        let a = Asymptotics {
            vr: -2.0,
            nu: 0.5,
            radius: 2.0,
        };
        // T1 at r -> 0 is T1max; d0 vanishes at the edge
        assert!((a.t1(1e-9, None) - a.t1_max(None)).abs() < 1e-12);
        assert!(a.d0(2.0, None).abs() < 1e-15);
        // the edge condition r T1' + (1 - nu) T1 = 0 (from r T' + (1-nu)(T-1) = 0)
        let h = 1e-5;
        let dt = (a.t1(2.0 + h, None) - a.t1(2.0 - h, None)) / (2.0 * h);
        assert!((2.0 * dt + 0.5 * a.t1(2.0, None)).abs() < 1e-8);
    }
}
