//! The gate calibration of zeta hardware: the zeta potential an electrode's gate voltage
//! sets, $\zeta(V_g)$, and its inverse, the gate voltage that a designed $\zeta_i$ needs.
//!
//! In a scene, `[actuation.gate]` holds either a line,
//! $$\zeta(V_g) = \zeta_0 + \frac{d\zeta}{dV}\\,V_g\qquad(\texttt{zeta\\_at\\_zero},\ \texttt{zeta\\_per\\_volt}\ne0),$$
//! or `table = "gate.csv"` (relative to the scene file): the header `gate_v,zeta_v` and at
//! least two rows, gate volts strictly increasing and zeta strictly monotone, interpolated
//! linearly between them and refused outside them (no extrapolation of a measured curve).

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::{invalid, io_err, parse_error, Result};

/// `[actuation.gate]` as written in a scene file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GateSpec {
    /// V: $\zeta$ at zero gate voltage (a linear calibration).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub zeta_at_zero: Option<f64>,
    /// V per V: $d\zeta/dV_g$ (a linear calibration, not zero).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub zeta_per_volt: Option<f64>,
    /// A measured curve, `gate_v,zeta_v` (CSV, relative to the scene file).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub table: Option<String>,
    /// V: the lowest gate voltage the supply gives (with `gate_max`: the zeta bounds are the
    /// calibration's image of the range, within `zeta_min`/`zeta_max` if those are given).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gate_min: Option<f64>,
    /// V: the highest gate voltage the supply gives.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gate_max: Option<f64>,
}

impl GateSpec {
    /// V: `(gate_min, gate_max)` when the supply's range is given, checked: both or
    /// neither, finite, the lower below the upper.
    pub fn range(&self) -> Result<Option<(f64, f64)>> {
        match (self.gate_min, self.gate_max) {
            (None, None) => Ok(None),
            (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() && lo < hi => {
                Ok(Some((lo, hi)))
            }
            (Some(lo), Some(hi)) => Err(invalid(format!(
                "actuation.gate: gate_min ({lo}) must be finite and below a finite gate_max ({hi})"
            ))),
            _ => Err(invalid(
                "actuation.gate: give gate_min and gate_max together (the supply's range, V)",
            )),
        }
    }
}

/// A calibration ready to use (module docs).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Calibration {
    /// $\zeta = \zeta_0 + kV_g$.
    Linear {
        /// V.
        zeta_at_zero: f64,
        /// V/V, not zero.
        zeta_per_volt: f64,
    },
    /// Interpolated between measured points.
    Table {
        /// V, strictly increasing.
        gate_v: Vec<f64>,
        /// V, strictly monotone.
        zeta_v: Vec<f64>,
    },
}

impl Calibration {
    /// The calibration of `spec`, its table read against `base_dir`; every bad calibration
    /// (neither or both kinds, a zero slope, a table that is short, not monotone or not
    /// finite) is refused in one line.
    pub fn from_spec(spec: &GateSpec, base_dir: &Path) -> Result<Calibration> {
        match (spec.zeta_at_zero, spec.zeta_per_volt, &spec.table) {
            (Some(z0), Some(k), None) => {
                if !(z0.is_finite() && k.is_finite() && k != 0.0) {
                    return Err(invalid(format!(
                        "actuation.gate: zeta_at_zero ({z0}) must be finite and zeta_per_volt ({k}) finite and not zero"
                    )));
                }
                Ok(Calibration::Linear {
                    zeta_at_zero: z0,
                    zeta_per_volt: k,
                })
            }
            (None, None, Some(t)) => {
                let path = base_dir.join(t);
                let text = std::fs::read_to_string(&path)
                    .map_err(|e| io_err(format!("cannot read {}", path.display()), e))?;
                Calibration::from_table_csv(&text, &path)
            }
            _ => Err(invalid(
                "actuation.gate takes zeta_at_zero and zeta_per_volt (a line) or table (a gate_v,zeta_v CSV), one of the two",
            )),
        }
    }

    /// A measured curve from its CSV text (`path` for messages).
    pub fn from_table_csv(text: &str, path: &Path) -> Result<Calibration> {
        let bad = |reason: String| parse_error(path, reason);
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .comment(Some(b'#'))
            .from_reader(text.as_bytes());
        let header = reader.headers().map_err(|e| bad(e.to_string()))?.clone();
        if header.iter().collect::<Vec<_>>() != ["gate_v", "zeta_v"] {
            return Err(bad(format!(
                "the header is '{}', not gate_v,zeta_v",
                header.iter().collect::<Vec<_>>().join(",")
            )));
        }
        let (mut gate_v, mut zeta_v) = (Vec::new(), Vec::new());
        for (i, r) in reader.records().enumerate() {
            let r = r.map_err(|e| bad(e.to_string()))?;
            let num = |k: usize| -> Result<f64> {
                r.get(k)
                    .and_then(|s| s.parse::<f64>().ok())
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| {
                        bad(format!(
                            "line {}: '{}' is not a finite number",
                            i + 2,
                            r.get(k).unwrap_or("")
                        ))
                    })
            };
            gate_v.push(num(0)?);
            zeta_v.push(num(1)?);
        }
        if gate_v.len() < 2 {
            return Err(bad("a gate table needs at least two rows".into()));
        }
        if gate_v.windows(2).any(|w| w[1] <= w[0]) {
            return Err(bad("gate_v must increase strictly down the table".into()));
        }
        let up = zeta_v[1] > zeta_v[0];
        if zeta_v
            .windows(2)
            .any(|w| if up { w[1] <= w[0] } else { w[1] >= w[0] })
        {
            return Err(bad(
                "zeta_v is not strictly monotone in gate_v: one zeta would need two gate voltages"
                    .into(),
            ));
        }
        Ok(Calibration::Table { gate_v, zeta_v })
    }

    /// V: the zeta potentials a gate range `[lo, hi]` sets, lower first (the calibration is
    /// monotone, so its image is the interval between the ends' images; refused where the
    /// range leaves a table's).
    pub fn zeta_range(&self, lo: f64, hi: f64) -> Result<(f64, f64)> {
        let (a, b) = (self.zeta(lo)?, self.zeta(hi)?);
        Ok((a.min(b), a.max(b)))
    }

    /// V: the zeta potential gate voltage `v` sets (refused off a table's range).
    pub fn zeta(&self, v: f64) -> Result<f64> {
        match self {
            Calibration::Linear {
                zeta_at_zero,
                zeta_per_volt,
            } => Ok(zeta_at_zero + zeta_per_volt * v),
            Calibration::Table { gate_v, zeta_v } => interpolate(gate_v, zeta_v, v, "gate voltage"),
        }
    }

    /// V: the gate voltage that sets zeta potential `z` (refused off a table's range).
    pub fn gate(&self, z: f64) -> Result<f64> {
        match self {
            Calibration::Linear {
                zeta_at_zero,
                zeta_per_volt,
            } => Ok((z - zeta_at_zero) / zeta_per_volt),
            Calibration::Table { gate_v, zeta_v } => {
                if zeta_v[1] > zeta_v[0] {
                    interpolate(zeta_v, gate_v, z, "zeta potential")
                } else {
                    let (z2, g2): (Vec<f64>, Vec<f64>) =
                        zeta_v.iter().rev().zip(gate_v.iter().rev()).unzip();
                    interpolate(&z2, &g2, z, "zeta potential")
                }
            }
        }
    }
}

/// Linear interpolation of `ys` over increasing `xs` at `x`, refused outside `xs`.
fn interpolate(xs: &[f64], ys: &[f64], x: f64, what: &str) -> Result<f64> {
    let (first, last) = (xs[0], xs[xs.len() - 1]);
    // a hair of rounding at the ends is the end
    let slack = 1e-12 * (last - first).abs();
    if !(x.is_finite() && x >= first - slack && x <= last + slack) {
        return Err(invalid(format!(
            "the {what} {x} V lies outside the gate table's range [{first}, {last}] V"
        )));
    }
    let x = x.clamp(first, last);
    let k = xs.partition_point(|&v| v <= x).clamp(1, xs.len() - 1);
    let (x0, x1, y0, y1) = (xs[k - 1], xs[k], ys[k - 1], ys[k]);
    Ok(y0 + (y1 - y0) * (x - x0) / (x1 - x0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_calibrations_round_trip() {
        let line = Calibration::Linear {
            zeta_at_zero: -0.02,
            zeta_per_volt: -0.004,
        };
        let table = Calibration::from_table_csv(
            "gate_v,zeta_v\n-10,0.01\n0,-0.02\n5,-0.03\n20,-0.09\n",
            Path::new("gate.csv"),
        )
        .unwrap();
        for cal in [&line, &table] {
            for v in [-10.0, -3.3, 0.0, 2.5, 7.0, 20.0] {
                let z = cal.zeta(v).unwrap();
                let back = cal.gate(z).unwrap();
                assert!((back - v).abs() < 1e-12, "{cal:?}: {v} -> {z} -> {back}");
            }
        }
        assert!((table.zeta(2.5).unwrap() + 0.025).abs() < 1e-15);
        assert!(table.zeta(21.0).is_err() && table.gate(0.02).is_err());
    }

    #[test]
    fn bad_calibrations_are_refused_in_one_line() {
        let p = Path::new("gate.csv");
        for (text, needle) in [
            ("gate_v,zeta_v\n0,0.1\n1,0.2\n2,0.15\n", "monotone"),
            ("gate_v,zeta_v\n0,0.1\n0,0.2\n", "increase"),
            ("gate_v,zeta_v\n0,NaN\n1,0.2\n", "finite"),
            ("gate_v,zeta_v\n0,0.1\n", "two rows"),
            ("volts,zeta\n0,0.1\n1,0.2\n", "header"),
        ] {
            let e = Calibration::from_table_csv(text, p)
                .unwrap_err()
                .to_string();
            assert!(e.contains(needle) && !e.contains('\n'), "{needle}: {e}");
        }
        let spec = GateSpec {
            zeta_at_zero: Some(0.0),
            zeta_per_volt: Some(0.0),
            ..GateSpec::default()
        };
        assert!(Calibration::from_spec(&spec, Path::new(".")).is_err());
        let both = GateSpec {
            table: Some("gate.csv".into()),
            ..spec
        };
        assert!(Calibration::from_spec(&both, Path::new(".")).is_err());
        for (lo, hi) in [
            (Some(1.0), None),
            (Some(2.0), Some(1.0)),
            (Some(f64::NAN), Some(1.0)),
        ] {
            let g = GateSpec {
                gate_min: lo,
                gate_max: hi,
                ..GateSpec::default()
            };
            let e = g.range().unwrap_err().to_string();
            assert!(e.contains("gate_m") && !e.contains('\n'), "{e}");
        }
    }

    #[test]
    fn a_gate_range_maps_to_the_zeta_interval_either_way_round() {
        // a falling line: the lower gate voltage gives the upper zeta
        let line = Calibration::Linear {
            zeta_at_zero: -0.02,
            zeta_per_volt: -0.004,
        };
        let (lo, hi) = line.zeta_range(-5.0, 10.0).unwrap();
        assert!(
            (lo + 0.06).abs() < 1e-15 && (hi - 0.0).abs() < 1e-15,
            "{lo} {hi}"
        );
        let table = Calibration::from_table_csv(
            "gate_v,zeta_v\n-10,0.01\n0,-0.02\n5,-0.03\n20,-0.09\n",
            Path::new("gate.csv"),
        )
        .unwrap();
        let (lo, hi) = table.zeta_range(0.0, 5.0).unwrap();
        assert!(
            (lo + 0.03).abs() < 1e-15 && (hi + 0.02).abs() < 1e-15,
            "{lo} {hi}"
        );
        assert!(table.zeta_range(-11.0, 5.0).is_err());
    }
}
