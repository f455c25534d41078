//! Files: all-or-nothing output folders (feature `io`), reading a design folder back, the
//! JSON of a report.

pub(crate) mod folder;
#[cfg(feature = "io")]
pub(crate) mod output;
pub(crate) mod readback;

use crate::error::Result;

/// A report as pretty JSON, every `warnings` entry with its numbers tidied
/// ([`crate::error::tidy_numbers`]): what `report.json`, `--json` and Python's `report` hold.
pub fn report_json(value: &impl serde::Serialize) -> Result<String> {
    let fail = |e: serde_json::Error| crate::error::encode_error("a report as JSON", e);
    let mut v = serde_json::to_value(value).map_err(fail)?;
    tidy_warnings(&mut v);
    serde_json::to_string_pretty(&v).map_err(fail)
}

fn tidy_warnings(v: &mut serde_json::Value) {
    use serde_json::Value;
    match v {
        Value::Object(map) => {
            for (k, x) in map.iter_mut() {
                match x {
                    Value::Array(items) if k == "warnings" => {
                        for item in items {
                            if let Value::String(s) = item {
                                *s = crate::error::tidy_numbers(s);
                            }
                        }
                    }
                    other => tidy_warnings(other),
                }
            }
        }
        Value::Array(items) => items.iter_mut().for_each(tidy_warnings),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_warnings_print_their_numbers_tidily_and_nothing_else_changes() {
        let huge = format!("the field {} V/m is beyond the gap", 1e300);
        assert!(huge.len() > 300);
        let report = serde_json::json!({
            "rel_l2_error": 0.123_456_789_012_345_67,
            "title": huge,
            "warnings": [huge, "short 2.5"],
            "inner": {"warnings": [format!("{}", 5e-324)]},
        });
        let v: serde_json::Value = serde_json::from_str(&report_json(&report).unwrap()).unwrap();
        assert_eq!(v["warnings"][0], "the field 1e300 V/m is beyond the gap");
        assert_eq!(v["warnings"][1], "short 2.5");
        assert_eq!(v["inner"]["warnings"][0], "5e-324");
        // only warnings are rewritten: numbers and other strings stay as they were
        assert_eq!(v["title"], report["title"]);
        assert_eq!(v["rel_l2_error"], report["rel_l2_error"]);
    }
}
