//! Settings read from their text as the command line reads them, so that a refused value
//! gets the same one-line message from JSON (Python) as from a flag.

use serde::{Deserialize, Deserializer};

/// An optional setting parsed by its `FromStr` (a JSON string, or null).
pub(super) fn from_text<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
where
    D: Deserializer<'de>,
    T: std::str::FromStr,
    T::Err: std::fmt::Display,
{
    Option::<String>::deserialize(d)?
        .map(|s| s.parse::<T>().map_err(serde::de::Error::custom))
        .transpose()
}
