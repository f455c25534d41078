//! The request of a design in time: `eoshape design --frames …` or `--velocity …`, and
//! `eoshape.design_sequence`.

use serde::Deserialize;

use super::design::{RESOLUTION, TOLERANCE};
use super::modes::ModesSpec;
use crate::design::sequence::{travelling_targets, SequenceSettings, MAX_FRAMES};
use crate::error::{invalid, Result};
use crate::model::basis::Membrane;
use crate::model::patches::{Fill, PatchGrid};
use crate::target::Target;

/// A design in time as asked: its frames (targets given, or one target moving at
/// `velocity`), their times (`frame_times`, or `frame_interval` apart) and weights. Times
/// and velocities are in the caller's units: dimensionless for a plain design, seconds and
/// m/s for a scene's.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
#[non_exhaustive]
pub struct SequenceSpec {
    /// `[D_x, D_y]` (28 × 28 when absent).
    pub resolution: Option<[usize; 2]>,
    /// Electrode width over pitch (edge to edge when absent).
    pub fill: Option<Fill>,
    /// `auto` or a count per direction.
    pub modes: ModesSpec,
    /// The relative tolerance of `modes = auto` (1e-6 when absent).
    pub tolerance: Option<f64>,
    /// $\lambda$.
    pub lambda: f64,
    /// The membrane (the paper's π × π when absent).
    pub membrane: Option<Membrane>,
    /// Nodes per side of the rendered frames.
    pub render: Option<usize>,
    /// The frame times, increasing and positive.
    pub frame_times: Option<Vec<f64>>,
    /// Frames at `dt, 2 dt, …` instead of `frame_times`.
    pub frame_interval: Option<f64>,
    /// The number of frames of a moving target.
    pub frame_count: Option<usize>,
    /// One weight per frame.
    pub frame_weights: Option<Vec<f64>>,
    /// The drive repeats with the period of the last frame time.
    pub periodic: bool,
    /// One target moving at `[vx, vy]`.
    pub velocity: Option<[f64; 2]>,
}

impl SequenceSpec {
    /// The frame times for `given` targets: as many as the targets, or for a moving
    /// target `frame_count` (or as many as `frame_times`).
    pub fn frame_times(&self, given: usize) -> Result<Vec<f64>> {
        let count = match (self.velocity, self.frame_count) {
            (Some(_), _) if given != 1 => {
                return Err(invalid(format!(
                    "velocity moves one target ({given} given)"
                )))
            }
            (Some(_), Some(k)) => k,
            (Some(_), None) => self.frame_times.as_ref().map(Vec::len).ok_or_else(|| {
                invalid("a moving target needs frame_count (or frame_times)")
            })?,
            (None, Some(_)) => {
                return Err(invalid(
                    "frame_count is the number of frames of a moving target: with frames given, the targets are the frames",
                ))
            }
            (None, None) => given,
        };
        if count > MAX_FRAMES {
            return Err(invalid(format!(
                "frame_count {count}: at most {MAX_FRAMES} frames"
            )));
        }
        let times = match (self.frame_interval, &self.frame_times) {
            (Some(_), Some(_)) => {
                return Err(invalid("give frame_interval or frame_times, not both"))
            }
            (Some(dt), None) => {
                if !(dt.is_finite() && dt > 0.0) {
                    return Err(invalid(format!(
                        "frame_interval must be finite and positive (got {dt})"
                    )));
                }
                (1..=count).map(|k| k as f64 * dt).collect()
            }
            (None, Some(t)) => t.clone(),
            (None, None) => return Err(invalid("give frame_interval or frame_times")),
        };
        if times.len() != count {
            return Err(invalid(format!(
                "{} frame times for {count} frames",
                times.len()
            )));
        }
        Ok(times)
    }

    /// The settings of a plain design in time of `given` targets.
    pub fn settings(&self, given: usize) -> Result<SequenceSettings> {
        if self.tolerance.is_some() && self.modes != ModesSpec::Auto {
            return Err(invalid(format!(
                "tolerance (--tolerance) is the tolerance of modes auto: drop it with modes {}",
                self.modes
            )));
        }
        let [nx, ny] = self.resolution.unwrap_or([RESOLUTION, RESOLUTION]);
        let settings = SequenceSettings::default()
            .grid(PatchGrid::new(nx, ny).with_fill(self.fill.unwrap_or_default()))
            .modes(self.modes.modes(self.tolerance.unwrap_or(TOLERANCE)))
            .lambda(self.lambda)
            .membrane(self.membrane.unwrap_or_default())
            .frame_times(self.frame_times(given)?)
            .weights(self.frame_weights.clone())
            .periodic(self.periodic)
            .render_points(self.render);
        settings.validate()?;
        Ok(settings)
    }

    /// The frames' targets under `settings`: those `given`, or the one given moving at
    /// `velocity` and sampled at the frame times.
    pub fn targets(&self, given: Vec<Target>, settings: &SequenceSettings) -> Result<Vec<Target>> {
        match self.velocity {
            Some([vx, vy]) => {
                let [one] = &given[..] else {
                    return Err(invalid(format!(
                        "velocity moves one target ({} given)",
                        given.len()
                    )));
                };
                travelling_targets(one, &settings.membrane, (vx, vy), &settings.frame_times)
            }
            None => Ok(given),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_times_come_from_the_interval_or_the_list_and_are_counted() {
        let spec = SequenceSpec {
            frame_interval: Some(0.5),
            ..SequenceSpec::default()
        };
        assert_eq!(spec.frame_times(3).unwrap(), vec![0.5, 1.0, 1.5]);
        let moving = SequenceSpec {
            velocity: Some([0.1, 0.0]),
            frame_count: Some(4),
            ..spec.clone()
        };
        assert_eq!(moving.frame_times(1).unwrap(), vec![0.5, 1.0, 1.5, 2.0]);
        let listed = SequenceSpec {
            frame_times: Some(vec![0.2, 0.4]),
            ..SequenceSpec::default()
        };
        assert!(listed.frame_times(3).is_err(), "two times for three frames");
        for bad in [
            SequenceSpec {
                frame_count: Some(2),
                ..spec.clone()
            },
            SequenceSpec {
                frame_times: Some(vec![1.0]),
                ..spec.clone()
            },
            SequenceSpec {
                frame_interval: Some(-1.0),
                ..SequenceSpec::default()
            },
            SequenceSpec::default(),
        ] {
            assert!(bad.frame_times(2).is_err(), "{bad:?}");
        }
        assert!(
            moving.frame_times(2).is_err(),
            "a moving design moves one target"
        );
    }
}
