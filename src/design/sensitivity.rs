//! How much a scene's shape depends on what the user knows only roughly: the film thickness,
//! the tension, the sheet's modulus and thickness, the zeta potential and the viscosity.
//!
//! The hardware drives the same slips $s_i = \zeta_iE_i$; a changed parameter changes the
//! deformation $\tilde d = -K\sum_i s_i d_i$ only through $K = 6\varepsilon_p l^{\*3}/(Th_0^2)$,
//! through $\lambda = B/(Tl^{\*2})$ and through $t/t^\*$ with $t^\* = 12\mu l^{\*4}/(Th_0^3)$
//! ([`crate::design::scene`]), and a change of $\zeta$ scales every slip. The dimensionless
//! membrane is $\pi\times\pi w/l$ whatever they are, so each mode is re-weighted on its own:
//! $$\tilde d'_{mn} = \tilde d_{mn}\\,\frac{K'}{K}\\,\frac{\zeta'}{\zeta}\\,
//!   \frac{F(m,n)}{F'(m,n)}\\,\frac{1 - e^{-F'(m,n)t/t^{\*\prime}}}{1 - e^{-F(m,n)t/t^\*}},\qquad
//!   F = k^4(\lambda k^2 + 1)$$
//! (eqs. 2.13, 3.2; the last factor is 1 at steady state). The relative $L^2$ change is the
//! Parseval sum $\\|\tilde d' - \tilde d\\|/\\|\tilde d\\|$; the peak is found on the modal series
//! from the best nodes of the grid the design's own peak was sought from
//! ([`crate::ModalField::extremes`]).
//! At steady state $h_0$ enters only through $K\propto h_0^{-2}$ ($\pm10\\,\%$ moves the peak by
//! $1.1^{-2} - 1 = -17.4\\,\%$ and $0.9^{-2} - 1 = +23.5\\,\%$), $\zeta$ linearly, and $\mu$ not at all.

use faer::Mat;
use rayon::prelude::*;
use serde::Serialize;

use crate::design::scene::{Scaling, Scene};
use crate::model::basis::ModalBasis;
use crate::model::field::ModalField;

/// A parameter a user knows only roughly (its key in the scene file).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Parameter {
    /// `fluid.film_thickness`, the film thickness $h_0$.
    Gap,
    /// `sheet.tension`, $T$.
    Tension,
    /// `sheet.youngs_modulus`, $E_Y$.
    YoungsModulus,
    /// `sheet.thickness`, $h_m$.
    Thickness,
    /// The zeta potential (every patch's).
    Zeta,
    /// `fluid.viscosity`, $\mu$ (the time scale only).
    Viscosity,
}

impl Parameter {
    const ALL: [Parameter; 6] = [
        Parameter::Gap,
        Parameter::Tension,
        Parameter::YoungsModulus,
        Parameter::Thickness,
        Parameter::Zeta,
        Parameter::Viscosity,
    ];

    fn words(self) -> &'static str {
        match self {
            Parameter::Gap => "the film thickness",
            Parameter::Tension => "the tension",
            Parameter::YoungsModulus => "Young's modulus",
            Parameter::Thickness => "the sheet thickness",
            Parameter::Zeta => "the zeta potential",
            Parameter::Viscosity => "the viscosity",
        }
    }
}

/// The shape's change for one parameter moved by one step.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Change {
    /// The peak height's relative change (the extreme of largest |d|, same sign).
    pub peak: f64,
    /// $\\|\tilde d' - \tilde d\\| / \\|\tilde d\\|$.
    pub rel_l2: f64,
}

/// One parameter moved down and up.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ParameterSensitivity {
    /// Which parameter.
    pub parameter: Parameter,
    /// At $(1 - $ step$)$ times its value.
    pub minus: Change,
    /// At $(1 + $ step$)$ times its value.
    pub plus: Change,
}

/// The `sensitivity` block of a scene's report (module docs).
#[derive(Clone, Debug, Serialize)]
pub struct Sensitivity {
    /// The relative step, 0.1.
    pub step: f64,
    /// Each parameter's changes.
    pub parameters: Vec<ParameterSensitivity>,
    /// The same in plain words, one line a parameter.
    pub summary: Vec<String>,
    /// Wall time of the block (ms).
    pub compute_ms: f64,
}

/// The relative step of the sensitivity block.
pub const STEP: f64 = 0.1;

/// The sensitivity of the deformation `coeffs` (m) of `scene`, designed on `basis` (its
/// $\lambda$ and $t/t^\*$) with the scene's `scaling`; `extremes` = (max, min) of its
/// series, sought from a grid of `n` x `n` nodes, as the perturbed peaks are.
pub(crate) fn sensitivity(
    scene: &Scene,
    scaling: &Scaling,
    basis: &ModalBasis,
    coeffs: &Mat<f64>,
    extremes: (f64, f64),
    n: usize,
) -> Sensitivity {
    let clock = crate::stopwatch::Stopwatch::start();
    let (max, min) = extremes;
    let peak = if max.abs() >= min.abs() { max } else { min };
    let norm: f64 = coeffs
        .col_iter()
        .flat_map(faer::ColRef::iter)
        .map(|v| v * v)
        .sum();
    let (mx, my) = (coeffs.nrows(), coeffs.ncols());
    let kx2: Vec<f64> = (1..=mx).map(|m| basis.kx(m).powi(2)).collect();
    let ky2: Vec<f64> = (1..=my).map(|m| basis.ky(m).powi(2)).collect();
    let change = |p: Parameter, f: f64| -> Change {
        let mut s = scene.clone();
        match p {
            Parameter::Gap => s.fluid.film_thickness *= f,
            Parameter::Tension => s.sheet.tension *= f,
            Parameter::YoungsModulus => s.sheet.youngs_modulus *= f,
            Parameter::Thickness => s.sheet.thickness *= f,
            Parameter::Viscosity => s.fluid.viscosity *= f,
            Parameter::Zeta => {}
        }
        let sc = s.scaling();
        let zeta = if p == Parameter::Zeta { f } else { 1.0 };
        let scale = sc.deformation_factor / scaling.deformation_factor * zeta;
        let moved = ModalBasis {
            lambda: sc.lambda,
            time: s.target.time.map(|t| t / sc.t_star),
            ..*basis
        };
        let same_shape = moved.lambda.to_bits() == basis.lambda.to_bits()
            && moved.time.map(f64::to_bits) == basis.time.map(f64::to_bits);
        if same_shape {
            // one factor for every mode: the shape is the same, scaled
            return Change {
                peak: scale - 1.0,
                rel_l2: (scale - 1.0).abs(),
            };
        }
        let mut c = Mat::<f64>::zeros(mx, my);
        let mut diff = 0.0;
        for (j, &ky) in ky2.iter().enumerate() {
            let (src, dst) = (coeffs.col_as_slice(j), c.col_as_slice_mut(j));
            for ((w, &v), &kx) in dst.iter_mut().zip(src).zip(&kx2) {
                let k2 = kx + ky;
                // F / F' (the k^4 cancels), times the growth factors' ratio in time
                let mut ratio = (basis.lambda * k2 + 1.0) / (moved.lambda * k2 + 1.0);
                if basis.time.is_some() {
                    let k4 = k2 * k2;
                    let (fa, fb) = (
                        k4 * (basis.lambda * k2 + 1.0),
                        k4 * (moved.lambda * k2 + 1.0),
                    );
                    let g = basis.growth(fa);
                    ratio = if g > 0.0 {
                        ratio * moved.growth(fb) / g
                    } else {
                        0.0
                    };
                }
                *w = v * scale * ratio;
                diff += (*w - v) * (*w - v);
            }
        }
        let field = ModalField {
            membrane: basis.membrane,
            coeffs: c,
        };
        let e = field.extremes(&field.evaluate(n, n));
        let moved_peak = if peak >= 0.0 {
            e.max.value
        } else {
            e.min.value
        };
        Change {
            peak: if peak.abs() > 0.0 {
                moved_peak / peak - 1.0
            } else {
                0.0
            },
            rel_l2: if norm > 0.0 {
                (diff / norm).sqrt()
            } else {
                0.0
            },
        }
    };
    let parameters: Vec<ParameterSensitivity> = Parameter::ALL
        .par_iter()
        .map(|&p| ParameterSensitivity {
            parameter: p,
            minus: change(p, 1.0 - STEP),
            plus: change(p, 1.0 + STEP),
        })
        .collect();
    // percent with a sign, in three figures where it is small
    let pct = |v: f64, sign: bool| {
        let r = 100.0 * v;
        let s = if r.abs() >= 0.05 || r == 0.0 {
            format!("{r:.1}")
        } else {
            format!("{r:.1e}")
        };
        if sign && r >= 0.0 {
            format!("+{s}")
        } else {
            s
        }
    };
    let summary = parameters
        .iter()
        .map(|s| {
            format!(
                "-{0:.0} % / +{0:.0} % in {1} move the peak height by {2} % / {3} % (the shape by {4} % / {5} % in L2)",
                100.0 * STEP,
                s.parameter.words(),
                pct(s.minus.peak, true),
                pct(s.plus.peak, true),
                pct(s.minus.rel_l2, false),
                pct(s.plus.rel_l2, false)
            )
        })
        .collect();
    Sensitivity {
        step: STEP,
        parameters,
        summary,
        compute_ms: clock.ms(),
    }
}
