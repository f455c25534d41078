//! The request of a plain design: `eoshape design TARGET …` and `eoshape.design`.

use serde::Deserialize;

use super::modes::ModesSpec;
use super::parse::from_text;
use crate::design::DesignSettings;
use crate::error::{invalid, Result};
use crate::model::basis::Membrane;
use crate::model::patches::{Fill, PatchGrid};
use crate::problem::constraints::Constraints;
use crate::problem::weights::Weight;
use crate::solvers::constrained::{BoundedSettings, RouteChoice};
use crate::solvers::solve::Method;

/// The default relative tolerance of `modes = auto`.
pub(crate) const TOLERANCE: f64 = 1e-6;
/// The default resolution (D × D).
pub(crate) const RESOLUTION: usize = 28;

/// A plain design as asked (the flags of `eoshape design`, the keywords of
/// `eoshape.design`); every field defaults to the flag's default.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct DesignSpec {
    /// `[D_x, D_y]` (28 × 28 when absent).
    pub resolution: Option<[usize; 2]>,
    /// Electrode width over pitch (edge to edge when absent).
    pub fill: Option<Fill>,
    /// `auto` or a count per direction.
    pub modes: ModesSpec,
    /// The relative tolerance of `modes = auto` (1e-6 when absent); refused with a count.
    pub tolerance: Option<f64>,
    /// $\lambda$.
    pub lambda: f64,
    /// Dimensionless time since switch-on (the steady state when absent).
    pub time: Option<f64>,
    /// The least-squares method (spectral when absent).
    #[serde(deserialize_with = "from_text")]
    pub method: Option<Method>,
    /// The ridge weight of `tikhonov` (from the L-curve when absent); refused with any
    /// other method.
    pub ridge: Option<f64>,
    /// Nodes per side of the rendered deformation.
    pub render: Option<usize>,
    /// The membrane (the paper's π × π when absent).
    pub membrane: Option<Membrane>,
    /// Hand clarabel the full QP (a constrained design).
    pub full_qp: bool,
    /// Which routes may answer (a constrained design).
    #[serde(deserialize_with = "from_text")]
    pub qp_route: Option<RouteChoice>,
    /// Wall-clock seconds of the matrix-free routes (a constrained design).
    pub time_budget: Option<f64>,
    /// The hardware's limits.
    pub constraints: Constraints,
    /// The weight where the weight is zero (an image's white): a scalar weight outside a
    /// mask; needs a weight.
    pub weight_outside: Option<f64>,
}

impl DesignSpec {
    /// The design's settings, with `weight` (read by the caller from its file or array):
    /// the combinations a design would otherwise ignore are refused, each in one line.
    pub fn settings(&self, weight: Option<Weight>) -> Result<DesignSettings> {
        let method = self.method.unwrap_or_default();
        if self.ridge.is_some() && method != Method::Tikhonov {
            return Err(invalid(
                "ridge (--ridge) is the weight of method tikhonov: give method tikhonov, or drop ridge",
            ));
        }
        if self.tolerance.is_some() && self.modes != ModesSpec::Auto {
            return Err(invalid(format!(
                "tolerance (--tolerance) is the tolerance of modes auto: drop it with modes {}",
                self.modes
            )));
        }
        let routed = self.full_qp || self.qp_route.is_some() || self.time_budget.is_some();
        if routed && self.constraints.is_empty() {
            return Err(invalid(
                "full_qp, qp_route and time_budget (--full-qp, --qp-route, --time-budget) apply to a constrained design: give limits (amplitude_max, neighbour_max, ...) or a scene (--scene)",
            ));
        }
        let weight = match (weight, self.weight_outside) {
            (Some(w), Some(v)) => Some(w.outside(v)?),
            (None, Some(_)) => {
                return Err(invalid(
                    "weight_outside is the weight outside a mask: give a weight",
                ))
            }
            (w, None) => w,
        };
        // the plain design's own certificate (gap_rel), the route as asked
        let qp = BoundedSettings::from_choices(self.full_qp, self.qp_route, self.time_budget)?
            .gap_rel(DesignSettings::default().qp.gap_rel);
        let [nx, ny] = self.resolution.unwrap_or([RESOLUTION, RESOLUTION]);
        let settings = DesignSettings::default()
            .grid(PatchGrid::new(nx, ny).with_fill(self.fill.unwrap_or_default()))
            .modes(self.modes.modes(self.tolerance.unwrap_or(TOLERANCE)))
            .lambda(self.lambda)
            .time(self.time)
            .method(method)
            .ridge(self.ridge)
            .render_points(self.render)
            .membrane(self.membrane.unwrap_or_default())
            .constraints(self.constraints.clone())
            .qp(qp)
            .weight(weight);
        settings.validate()?;
        Ok(settings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_the_command_lines_and_json_reads_by_name() {
        let s = DesignSpec::default().settings(None).unwrap();
        assert_eq!(s.grid, PatchGrid::square(28));
        assert_eq!(s.modes, crate::design::Modes::Auto { tolerance: 1e-6 });
        assert_eq!(s.method, Method::Spectral);
        let spec: DesignSpec = serde_json::from_str(
            r#"{"resolution": [12, 8], "modes": 40, "lambda": 0.5,
                "constraints": {"amplitude_max": 3.0}, "qp_route": "splitting"}"#,
        )
        .unwrap();
        let s = spec.settings(None).unwrap();
        assert_eq!((s.grid.nx, s.grid.ny), (12, 8));
        assert_eq!(s.modes, crate::design::Modes::Fixed(40));
        assert_eq!(s.lambda.to_bits(), 0.5f64.to_bits());
        assert_eq!(s.constraints.amplitude_max, Some(3.0));
        assert_eq!(s.qp.route, RouteChoice::Splitting);
        let spec: DesignSpec =
            serde_json::from_str(r#"{"modes": "auto", "method": "gauge"}"#).unwrap();
        assert_eq!(spec.modes, ModesSpec::Auto);
        assert_eq!(spec.settings(None).unwrap().method, Method::Gauge);
    }

    #[test]
    fn what_a_design_would_ignore_is_refused_by_name() {
        let refused = |spec: DesignSpec, word: &str| {
            let e = spec.settings(None).err().map(|e| e.to_string());
            assert!(e.as_deref().is_some_and(|e| e.contains(word)), "{e:?}");
        };
        refused(
            DesignSpec {
                ridge: Some(1e-3),
                ..DesignSpec::default()
            },
            "tikhonov",
        );
        refused(
            DesignSpec {
                modes: ModesSpec::Fixed(40),
                tolerance: Some(1e-3),
                ..DesignSpec::default()
            },
            "modes 40",
        );
        refused(
            DesignSpec {
                qp_route: Some(RouteChoice::Dense),
                ..DesignSpec::default()
            },
            "constrained design",
        );
        refused(
            DesignSpec {
                weight_outside: Some(0.1),
                ..DesignSpec::default()
            },
            "give a weight",
        );
        // an unknown keyword is named by the parse
        let e = serde_json::from_str::<DesignSpec>(r#"{"lamda": 1.0}"#)
            .err()
            .map(|e| e.to_string());
        assert!(e.as_deref().is_some_and(|e| e.contains("lamda")), "{e:?}");
        for (json, word) in [
            (r#"{"modes": "many"}"#, "many"),
            (r#"{"method": "magic"}"#, "unknown method 'magic'"),
            (r#"{"qp_route": "fastest"}"#, "unknown QP route"),
        ] {
            let e = serde_json::from_str::<DesignSpec>(json)
                .err()
                .map(|e| e.to_string());
            assert!(e.as_deref().is_some_and(|e| e.contains(word)), "{e:?}");
        }
    }
}
