//! Fixed-length arrays that refuse a wrong length. `toml` fills a `[T; N]` from
//! the first `N` values of a longer array and drops the rest without a word, so
//! `camera_pan = [1, 7, 9]` would load as `[1, 7]`; these read the whole array
//! and refuse it unless it has exactly `N` values.

use serde::de::{Deserialize, Deserializer};

/// An array of exactly `N` values (`#[serde(deserialize_with = "exact::array")]`).
pub fn array<'de, D, T, const N: usize>(deserializer: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let values = Vec::<T>::deserialize(deserializer)?;
    exactly(values)
}

/// `N` `[board, servo]` pairs of exactly two values each.
pub fn pairs<'de, D, const N: usize>(deserializer: D) -> Result<[[u8; 2]; N], D::Error>
where
    D: Deserializer<'de>,
{
    let values = Vec::<Vec<u8>>::deserialize(deserializer)?;
    let pairs = values
        .into_iter()
        .map(exactly::<D::Error, u8, 2>)
        .collect::<Result<Vec<_>, _>>()?;
    exactly(pairs)
}

fn exactly<E: serde::de::Error, T, const N: usize>(values: Vec<T>) -> Result<[T; N], E> {
    let len = values.len();
    values
        .try_into()
        .map_err(|_| E::invalid_length(len, &format!("exactly {N} values").as_str()))
}
