//! Lists on the command line: resolutions (`4,6,8`, `2..32`, `2..32:2`) and numbers
//! (`0,1e-3,1,10`).

use crate::error::{invalid, Result};

/// The most entries a list on the command line may expand to (a range is counted before
/// it is expanded).
pub const MAX_LIST: usize = 100_000;

/// Parses a resolution SPEC: a comma list, or an inclusive range `a..b` with an optional
/// step `a..b:s`. Every resolution must be at least 2; a list of more than [`MAX_LIST`]
/// is refused before it is built.
pub fn parse_resolutions(spec: &str) -> Result<Vec<usize>> {
    let bad = |why: &str| invalid(format!("bad resolution SPEC '{spec}': {why}"));
    let num = |s: &str| -> Result<usize> {
        s.trim()
            .parse::<usize>()
            .map_err(|_| bad(&format!("'{}' is not a whole number", s.trim())))
    };
    let values: Vec<usize> = if let Some((lo, rest)) = spec.split_once("..") {
        let (hi, step) = match rest.split_once(':') {
            Some((hi, step)) => (hi, num(step)?),
            None => (rest, 1),
        };
        let (lo, hi) = (num(lo)?, num(hi)?);
        if step == 0 {
            return Err(bad("the step must be positive"));
        }
        if hi < lo {
            return Err(bad("the range is empty (end below start)"));
        }
        let count = (hi - lo) / step + 1;
        if count > MAX_LIST {
            return Err(bad(&format!(
                "{count} resolutions; at most {MAX_LIST} (give a coarser step)"
            )));
        }
        (lo..=hi).step_by(step).collect()
    } else {
        spec.split(',').map(num).collect::<Result<_>>()?
    };
    if values.is_empty() {
        return Err(bad("no resolution"));
    }
    if let Some(d) = values.iter().find(|&&d| d < 2) {
        return Err(bad(&format!("resolution {d} is below 2")));
    }
    Ok(values)
}

/// Parses a comma list of finite numbers.
pub fn parse_numbers(spec: &str, what: &str) -> Result<Vec<f64>> {
    let values: Vec<f64> = spec
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    invalid(format!(
                        "bad {what} list '{spec}': '{}' is not a finite number",
                        s.trim()
                    ))
                })
        })
        .collect::<Result<_>>()?;
    Ok(values)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_and_ranges() {
        assert_eq!(parse_resolutions("4,6,8").unwrap(), vec![4, 6, 8]);
        assert_eq!(parse_resolutions("2..5").unwrap(), vec![2, 3, 4, 5]);
        assert_eq!(parse_resolutions("2..9:3").unwrap(), vec![2, 5, 8]);
        for bad in ["0..4", "8..2", "a", "", "2..8:0", "1", "4,x"] {
            assert!(parse_resolutions(bad).is_err(), "{bad}");
        }
        assert_eq!(
            parse_numbers("0, 1e-3,10", "lambda").unwrap(),
            vec![0.0, 1e-3, 10.0]
        );
        assert!(parse_numbers("1,nan", "lambda").is_err());
    }
}
