//! The request of an axisymmetric run: `eoshape axisym …` and `eoshape.axisym`.

use serde::Deserialize;

use crate::axisym::{AxisymSettings, Forcing};
use crate::error::{invalid, Result};

/// An axisymmetric run as asked (the flags of `eoshape axisym`, the keywords of
/// `eoshape.axisym`); an absent field takes [`AxisymSettings::default`]'s value.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct AxisymSpec {
    /// $\alpha$.
    pub alpha: Option<f64>,
    /// $\beta$.
    pub beta: Option<f64>,
    /// $V_r$ of the Bessel actuation (eq. 6.11).
    pub vr: Option<f64>,
    /// A slip profile instead: radii from 0 to the radius, and the slip at each.
    pub slip: Option<(Vec<f64>, Vec<f64>)>,
    /// Poisson's ratio.
    pub nu: Option<f64>,
    /// $R_m$.
    pub radius: Option<f64>,
    /// Time since switch-on (the steady state when absent).
    pub time: Option<f64>,
    /// Relative change under refinement to stop at.
    pub tolerance: Option<f64>,
}

impl AxisymSpec {
    /// The run's settings, validated.
    pub fn settings(&self) -> Result<AxisymSettings> {
        let d = AxisymSettings::default();
        let forcing = match (self.vr, &self.slip) {
            (Some(_), Some(_)) => return Err(invalid("give vr or a slip profile, not both")),
            (_, Some((r, slip))) => Forcing::Samples {
                r: r.clone(),
                slip: slip.clone(),
            },
            (Some(vr), None) => Forcing::Bessel { vr },
            (None, None) => d.forcing.clone(),
        };
        let s = AxisymSettings {
            alpha: self.alpha.unwrap_or(d.alpha),
            beta: self.beta.unwrap_or(d.beta),
            nu: self.nu.unwrap_or(d.nu),
            radius: self.radius.unwrap_or(d.radius),
            forcing,
            time: self.time,
            tolerance: self.tolerance.unwrap_or(d.tolerance),
        };
        s.validate()?;
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absent_fields_are_the_settings_defaults_and_one_forcing_is_taken() {
        assert_eq!(
            AxisymSpec::default().settings().unwrap(),
            AxisymSettings::default()
        );
        let spec: AxisymSpec =
            serde_json::from_str(r#"{"alpha": 2.0, "vr": -1.0, "time": 0.5}"#).unwrap();
        let s = spec.settings().unwrap();
        assert_eq!(s.forcing, Forcing::Bessel { vr: -1.0 });
        assert_eq!(s.time, Some(0.5));
        let both = AxisymSpec {
            vr: Some(1.0),
            slip: Some((vec![0.0, 2.0], vec![0.0, 0.0])),
            ..AxisymSpec::default()
        };
        assert!(both.settings().is_err());
        assert!(serde_json::from_str::<AxisymSpec>(r#"{"alhpa": 1}"#).is_err());
    }
}
