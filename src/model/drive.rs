//! Drives in time: what each patch applies, and the exact modal response to it.
//!
//! Eq. (2.13) is linear with constant coefficients, so each sine mode of the deformation
//! answers a drive $u(t)$ on its own: with $F$ its rate (eq. 3.2b) and $c^{s}$ its steady
//! coefficient for a unit drive,
//! $$\frac{dc}{dt} = -F\\,\big(c - c^{s}u(t)\big),\qquad c(0) = 0,\qquad
//!   c(t) = c^{s}\\,r(F, t),\qquad r(F,t) = \int_0^t F e^{-F(t-s)}u(s)\\,ds.$$
//! The switched-on step of §3 is $u = H(t)$, $r = 1 - e^{-Ft}$.
//!
//! **Piecewise constant** ($u = v_k$ on $[\tau_k, \tau_{k+1})$, the last value held, $0$
//! before $\tau_0$): with $a_k = \min(\tau_k, t)$ and $b_k = \min(\tau_{k+1}, t)$,
//! $$r(F,t) = \sum_k v_k\\,e^{-F(t-b_k)}\big(1 - e^{-F(b_k - a_k)}\big),$$
//! a sum of $(1 - e^{-F\Delta t})$ terms, no time stepping. Its long-time limit is the last
//! value.
//!
//! **Sinusoid** ($u = A\sin(\omega t + \varphi)$ from rest at $t = 0$): with
//! $\theta = \omega t + \varphi$ and $\epsilon = \omega/F$,
//! $$r(F,t) = \frac{A}{1+\epsilon^2}\Big(\sin\theta - \epsilon\cos\theta -
//!   e^{-Ft}\big(\sin\varphi - \epsilon\cos\varphi\big)\Big),$$
//! whose periodic part has the gain $1/\sqrt{1 + (\omega/F)^2}$ and the lag
//! $\operatorname{atan}(\omega/F)$: a mode follows a frequency well below its rate and
//! falls behind above it. A sinusoid has no steady state.
//!
//! A [`Drive`] is a sum of these parts. Its response is linear in the drive, so
//! superposition and time shifts hold exactly (tested).

use serde::{Deserialize, Serialize};

use crate::error::{invalid, Result};

/// A piecewise-constant waveform: `values[k]` from `times[k]` until `times[k + 1]`, the last
/// value held, zero before `times[0]`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Steps {
    times: Vec<f64>,
    values: Vec<f64>,
}

/// Checks breakpoints: finite, non-negative, strictly increasing, at least one.
pub(crate) fn validate_times(times: &[f64], what: &str) -> Result<()> {
    if times.is_empty() {
        return Err(invalid(format!("{what}: give at least one time")));
    }
    for (i, t) in times.iter().enumerate() {
        if !(t.is_finite() && *t >= 0.0) {
            return Err(invalid(format!(
                "{what}: time {i} is {t}; times must be finite and non-negative"
            )));
        }
        if i > 0 && *t <= times[i - 1] {
            return Err(invalid(format!(
                "{what}: times must increase strictly (time {i} = {t} follows {})",
                times[i - 1]
            )));
        }
    }
    Ok(())
}

impl Steps {
    /// A validated piecewise-constant waveform.
    pub fn new(times: Vec<f64>, values: Vec<f64>) -> Result<Steps> {
        validate_times(&times, "drive")?;
        if values.len() != times.len() {
            return Err(invalid(format!(
                "drive: {} times but {} values; give one value per time",
                times.len(),
                values.len()
            )));
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(invalid(format!(
                "drive: value {i} is {}; values must be finite",
                values[i]
            )));
        }
        Ok(Steps { times, values })
    }

    /// The breakpoints $\tau_k$.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The values $v_k$.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// $u(t)$.
    pub fn value_at(&self, t: f64) -> f64 {
        match self.times.iter().rposition(|tau| *tau <= t) {
            Some(k) => self.values[k],
            None => 0.0,
        }
    }

    /// $r(F, t)$ in closed form (module docs).
    pub fn response(&self, rate: f64, t: f64) -> f64 {
        let mut r = 0.0;
        for (k, (tau, v)) in self.times.iter().zip(&self.values).enumerate() {
            if *tau >= t {
                break;
            }
            let b = self.times.get(k + 1).map_or(t, |next| next.min(t));
            r += v * (-rate * (t - b)).exp() * -(-rate * (b - tau)).exp_m1();
        }
        r
    }
}

/// $A\sin(\omega t + \varphi)$, switched on at $t = 0$ from rest.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Sine {
    amplitude: f64,
    omega: f64,
    phase: f64,
}

impl Sine {
    /// A validated sinusoid: finite amplitude and phase, finite $\omega \ge 0$.
    pub fn new(amplitude: f64, omega: f64, phase: f64) -> Result<Sine> {
        if !(amplitude.is_finite() && phase.is_finite()) {
            return Err(invalid(format!(
                "sine: amplitude and phase must be finite (got {amplitude}, {phase})"
            )));
        }
        if !(omega.is_finite() && omega >= 0.0) {
            return Err(invalid(format!(
                "sine: omega must be finite and non-negative (got {omega})"
            )));
        }
        Ok(Sine {
            amplitude,
            omega,
            phase,
        })
    }

    /// Its amplitude.
    pub fn amplitude(&self) -> f64 {
        self.amplitude
    }

    /// Its angular frequency $\omega$.
    pub fn omega(&self) -> f64 {
        self.omega
    }

    /// Its phase.
    pub fn phase(&self) -> f64 {
        self.phase
    }

    /// $u(t)$ for $t \ge 0$.
    pub fn value_at(&self, t: f64) -> f64 {
        if t < 0.0 {
            0.0
        } else {
            self.amplitude * (self.omega * t + self.phase).sin()
        }
    }

    /// $r(F, t)$ in closed form (module docs).
    pub fn response(&self, rate: f64, t: f64) -> f64 {
        if t <= 0.0 {
            return 0.0;
        }
        let e = self.omega / rate;
        let th = self.omega * t + self.phase;
        let start = self.phase.sin() - e * self.phase.cos();
        self.amplitude / (1.0 + e * e) * (th.sin() - e * th.cos() - (-rate * t).exp() * start)
    }

    /// The periodic response's gain $1/\sqrt{1+(\omega/F)^2}$ and lag
    /// $\operatorname{atan}(\omega/F)$ (radians) for a mode of rate $F$.
    pub fn gain_and_lag(&self, rate: f64) -> (f64, f64) {
        let e = self.omega / rate;
        (1.0 / (1.0 + e * e).sqrt(), e.atan())
    }
}

/// What one patch drives over time: a sum of piecewise-constant parts and sinusoids.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Drive {
    steps: Vec<Steps>,
    sines: Vec<Sine>,
}

impl Drive {
    /// A step of `value` switched on at $t = 0$ (§3's actuation).
    pub fn step(value: f64) -> Result<Drive> {
        Ok(Drive::from(Steps::new(vec![0.0], vec![value])?))
    }

    /// This drive plus another.
    #[must_use]
    pub fn plus(mut self, other: Drive) -> Drive {
        self.steps.extend(other.steps);
        self.sines.extend(other.sines);
        self
    }

    /// The piecewise-constant parts.
    pub fn steps(&self) -> &[Steps] {
        &self.steps
    }

    /// The sinusoids.
    pub fn sines(&self) -> &[Sine] {
        &self.sines
    }

    /// True when the drive does nothing (no part).
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty() && self.sines.is_empty()
    }

    /// `Some(v)` when the drive is a step of `v` at $t = 0$ and nothing else.
    pub fn as_step(&self) -> Option<f64> {
        match (self.steps.as_slice(), self.sines.is_empty()) {
            ([s], true) if s.times == [0.0] => Some(s.values[0]),
            _ => None,
        }
    }

    /// $u(t)$.
    pub fn value_at(&self, t: f64) -> f64 {
        self.steps.iter().map(|s| s.value_at(t)).sum::<f64>()
            + self.sines.iter().map(|s| s.value_at(t)).sum::<f64>()
    }

    /// $r(F, t)$; `None` is the steady state (the held values), which a sinusoid has not.
    pub fn response(&self, rate: f64, time: Option<f64>) -> Result<f64> {
        match time {
            Some(t) => Ok(self.steps.iter().map(|s| s.response(rate, t)).sum::<f64>()
                + self.sines.iter().map(|s| s.response(rate, t)).sum::<f64>()),
            None => self.steady_value(),
        }
    }

    /// The long-time value of the drive; an error when a sinusoid keeps it moving.
    pub fn steady_value(&self) -> Result<f64> {
        if !self.sines.is_empty() {
            return Err(invalid(
                "a sinusoidal drive has no steady state: give a time (--time or --times)",
            ));
        }
        Ok(self
            .steps
            .iter()
            .map(|s| s.values.last().copied().unwrap_or(0.0))
            .sum())
    }
}

impl From<Steps> for Drive {
    fn from(s: Steps) -> Drive {
        Drive {
            steps: vec![s],
            sines: vec![],
        }
    }
}

impl From<Sine> for Drive {
    fn from(s: Sine) -> Drive {
        Drive {
            steps: vec![],
            sines: vec![s],
        }
    }
}

/// The JSON form of a piecewise-constant drive.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct StepsSpec {
    pub times: Vec<f64>,
    pub values: Vec<f64>,
}

/// The JSON form of a sinusoid.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SineSpec {
    pub amplitude: f64,
    pub omega: f64,
    #[serde(default)]
    pub phase: f64,
}

/// One sinusoid or a list of them.
#[derive(Deserialize)]
#[serde(untagged)]
pub(crate) enum OneOrMany<T> {
    One(T),
    Many(Vec<T>),
}

/// A patch's drive from its JSON keys: `amplitude` (a step at $t = 0$), `drive`
/// (piecewise constant) and `sine` (one or a list), summed; at least one.
pub(crate) fn drive_from_spec(
    amplitude: Option<f64>,
    drive: Option<StepsSpec>,
    sine: Option<OneOrMany<SineSpec>>,
) -> Result<Drive> {
    let mut d = Drive::default();
    if let Some(a) = amplitude {
        d = d.plus(Drive::step(a)?);
    }
    if let Some(s) = drive {
        d = d.plus(Steps::new(s.times, s.values)?.into());
    }
    let sines = match sine {
        None => vec![],
        Some(OneOrMany::One(s)) => vec![s],
        Some(OneOrMany::Many(v)) => v,
    };
    for s in sines {
        d = d.plus(Sine::new(s.amplitude, s.omega, s.phase)?.into());
    }
    if d.is_empty() {
        return Err(invalid(
            "give an amplitude, a drive {\"times\", \"values\"} or a sine {\"amplitude\", \"omega\", \"phase\"}",
        ));
    }
    Ok(d)
}

/// The factors $\big(e^{-F\Delta}, 1 - e^{-F\Delta}\big)$ of one step of length $\Delta$ for
/// many rates, recomputed only when $\Delta$ changes by more than the rounding of the times
/// it came from (decimal times rarely give bit-equal differences).
pub(crate) struct StepFactors {
    delta: f64,
    pub keep: Vec<f64>,
    pub gain: Vec<f64>,
}

impl StepFactors {
    pub fn new(n: usize) -> StepFactors {
        StepFactors {
            delta: f64::NAN,
            keep: vec![0.0; n],
            gain: vec![0.0; n],
        }
    }

    /// Makes the factors those of `delta` (ending at time `t_end`) for `rates`.
    pub fn set(&mut self, rates: &[f64], delta: f64, t_end: f64) {
        let same = (delta - self.delta).abs() <= 8.0 * f64::EPSILON * t_end.abs().max(delta);
        if same {
            return;
        }
        self.delta = delta;
        for ((k, g), f) in self.keep.iter_mut().zip(self.gain.iter_mut()).zip(rates) {
            let e = (-f * delta).exp_m1();
            *k = 1.0 + e;
            *g = -e;
        }
    }
}

/// The events of a piecewise drive against sorted output times: breakpoints and outputs
/// in time order (a breakpoint before an output at the same time).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Event {
    /// The drive takes value `k` from here on.
    Break(usize),
    /// Output `f` is read here.
    Output(usize),
}

/// Breakpoints and outputs merged in time order, each with its time.
pub(crate) fn events(breaks: &[f64], outputs: &[f64]) -> Vec<(f64, Event)> {
    let mut ev: Vec<(f64, Event)> = breaks
        .iter()
        .enumerate()
        .map(|(k, t)| (*t, Event::Break(k)))
        .chain(
            outputs
                .iter()
                .enumerate()
                .map(|(f, t)| (*t, Event::Output(f))),
        )
        .collect();
    ev.sort_by(|a, b| {
        a.0.total_cmp(&b.0).then_with(|| match (a.1, b.1) {
            (Event::Break(_), Event::Output(_)) => std::cmp::Ordering::Less,
            (Event::Output(_), Event::Break(_)) => std::cmp::Ordering::Greater,
            _ => std::cmp::Ordering::Equal,
        })
    });
    ev
}

/// $r(F_i, t_f)$ of a piecewise drive for every rate $F_i$ and sorted output time $t_f$,
/// by the exact recursion $c \leftarrow e^{-F\Delta}c + (1 - e^{-F\Delta})v$ between
/// events: `out[f * rates.len() + i]`.
pub(crate) fn steps_responses(steps: &Steps, rates: &[f64], outputs: &[f64]) -> Vec<f64> {
    let n = rates.len();
    let mut out = vec![0.0; n * outputs.len()];
    let mut c = vec![0.0; n];
    let mut factors = StepFactors::new(n);
    let (mut now, mut v) = (0.0f64, 0.0f64);
    for (t, e) in events(&steps.times, outputs) {
        if t > now {
            factors.set(rates, t - now, t);
            for ((ci, k), g) in c.iter_mut().zip(&factors.keep).zip(&factors.gain) {
                *ci = k * *ci + g * v;
            }
            now = t;
        }
        match e {
            Event::Break(k) => v = steps.values[k],
            Event::Output(f) => out[f * n..(f + 1) * n].copy_from_slice(&c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recursion_equals_the_closed_form() {
        let s = Steps::new(vec![0.0, 0.3, 0.35, 1.0], vec![1.0, -2.0, 0.5, 3.0]).unwrap();
        let rates = [0.1, 4.0, 50.0, 1e4];
        let outs = [0.1, 0.3, 0.33, 0.9, 1.0, 2.5];
        let r = steps_responses(&s, &rates, &outs);
        for (f, t) in outs.iter().enumerate() {
            for (i, rate) in rates.iter().enumerate() {
                let exact = s.response(*rate, *t);
                assert!((r[f * 4 + i] - exact).abs() < 1e-14, "F={rate} t={t}");
            }
        }
    }

    /// RK4 on $c' = -F(c - u(t))$ with `steps` steps over $[0, t]$: an independent check.
    fn rk4(rate: f64, u: &dyn Fn(f64) -> f64, t: f64, steps: usize) -> f64 {
        let h = t / steps as f64;
        let f = |s: f64, c: f64| -rate * (c - u(s));
        let mut c = 0.0;
        for i in 0..steps {
            let s = i as f64 * h;
            let k1 = f(s, c);
            let k2 = f(s + 0.5 * h, c + 0.5 * h * k1);
            let k3 = f(s + 0.5 * h, c + 0.5 * h * k2);
            let k4 = f(s + h, c + h * k3);
            c += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        c
    }

    #[test]
    fn the_sine_response_solves_the_modal_ode_and_settles_to_its_gain_and_lag() {
        let s = Sine::new(1.7, 9.0, 0.4).unwrap();
        for rate in [0.5, 4.0, 30.0, 200.0] {
            for t in [0.05, 0.7, 2.0] {
                let exact = s.response(rate, t);
                let steps = ((rate.max(9.0) * t) * 400.0) as usize + 100;
                let num = rk4(rate, &|x| s.value_at(x), t, steps);
                assert!(
                    (exact - num).abs() < 1e-10,
                    "F={rate} t={t}: {exact} vs {num}"
                );
            }
            // long after switch-on: gain * A sin(wt + phi - lag)
            let (gain, lag) = s.gain_and_lag(rate);
            let t = 60.0 / rate.min(9.0) + 50.0;
            let periodic = gain * 1.7 * (9.0 * t + 0.4 - lag).sin();
            assert!((s.response(rate, t) - periodic).abs() < 1e-12, "F={rate}");
            assert!((gain - 1.0 / (1.0 + (9.0 / rate).powi(2)).sqrt()).abs() < 1e-15);
        }
    }

    #[test]
    fn the_piecewise_response_solves_the_modal_ode() {
        let s = Steps::new(vec![0.1, 0.4, 0.45], vec![2.0, -1.0, 0.5]).unwrap();
        for rate in [0.3, 5.0, 80.0] {
            // RK4 across the jumps in pieces that end on the breakpoints
            let t_end = 1.2;
            let mut c = 0.0;
            let mut edges = vec![0.0, 0.1, 0.4, 0.45, t_end];
            edges.dedup();
            for w in edges.windows(2) {
                let v = s.value_at(w[0]);
                let n = ((rate * (w[1] - w[0])) * 300.0) as usize + 50;
                let h = (w[1] - w[0]) / n as f64;
                for _ in 0..n {
                    let f = |c: f64| -rate * (c - v);
                    let k1 = f(c);
                    let k2 = f(c + 0.5 * h * k1);
                    let k3 = f(c + 0.5 * h * k2);
                    let k4 = f(c + h * k3);
                    c += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                }
            }
            assert!((s.response(rate, t_end) - c).abs() < 1e-11, "F={rate}");
        }
    }

    #[test]
    fn bad_drives_are_refused_with_one_line() {
        for (times, values) in [
            (vec![0.0, 0.5, 0.4], vec![1.0, 2.0, 3.0]),
            (vec![-1.0], vec![1.0]),
            (vec![0.0, 1.0], vec![1.0]),
            (vec![0.0], vec![f64::NAN]),
            (vec![f64::INFINITY], vec![1.0]),
            (vec![], vec![]),
        ] {
            let e = Steps::new(times, values).unwrap_err().to_string();
            assert!(
                !e.contains('\n') && e.starts_with("invalid input: drive"),
                "{e}"
            );
        }
        assert!(Sine::new(1.0, -2.0, 0.0).is_err());
        assert!(Sine::new(f64::NAN, 2.0, 0.0).is_err());
        assert!(Drive::from(Sine::new(1.0, 2.0, 0.0).unwrap())
            .steady_value()
            .is_err());
    }
}
