//! `--modes`: `auto` or a count per direction.

use serde::Deserialize;

use crate::design::Modes;
use crate::error::{Error, Result};

/// How many modes a request keeps: `auto` (the design converges them to its tolerance; a
/// forward run takes its default) or a count per direction. It reads `"auto"`, a count,
/// or a count as text, as the command line and JSON give it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(try_from = "Raw")]
pub enum ModesSpec {
    /// Chosen by the run.
    #[default]
    Auto,
    /// Exactly this many per direction.
    Fixed(usize),
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Raw {
    Count(usize),
    Word(String),
}

impl TryFrom<Raw> for ModesSpec {
    type Error = Error;
    fn try_from(r: Raw) -> Result<ModesSpec> {
        match r {
            Raw::Count(n) => Ok(ModesSpec::Fixed(n)),
            Raw::Word(w) => w.parse(),
        }
    }
}

impl ModesSpec {
    /// The design's [`Modes`], `auto` converging to `tolerance`.
    pub fn modes(self, tolerance: f64) -> Modes {
        match self {
            ModesSpec::Auto => Modes::Auto { tolerance },
            ModesSpec::Fixed(m) => Modes::Fixed(m),
        }
    }

    /// The count, or `None` for `auto`.
    pub fn count(self) -> Option<usize> {
        match self {
            ModesSpec::Auto => None,
            ModesSpec::Fixed(m) => Some(m),
        }
    }
}

impl std::str::FromStr for ModesSpec {
    type Err = Error;
    /// As [`Modes`] reads it: `auto` or a whole number.
    fn from_str(s: &str) -> Result<ModesSpec> {
        Ok(match s.trim().parse::<Modes>()? {
            Modes::Auto { .. } => ModesSpec::Auto,
            Modes::Fixed(m) => ModesSpec::Fixed(m),
        })
    }
}

impl std::fmt::Display for ModesSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModesSpec::Auto => f.write_str("auto"),
            ModesSpec::Fixed(m) => write!(f, "{m}"),
        }
    }
}
