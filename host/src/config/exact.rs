//! Fixed-length arrays read with their length checked: serde's own `[T; N]` takes the first
//! N values of a longer array and drops the rest without a word.

use serde::{Deserialize, Deserializer};

/// `[T; N]`, exactly N values.
pub fn array<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    let v = Vec::<T>::deserialize(d)?;
    let n = v.len();
    v.try_into()
        .map_err(|_| serde::de::Error::custom(format!("expected {N} values, found {n}")))
}

/// `Option<[T; N]>`, exactly N values when present.
pub fn option<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    #[derive(Deserialize)]
    #[serde(bound = "T: Deserialize<'de>")]
    struct Exact<T, const N: usize>(#[serde(deserialize_with = "array")] [T; N]);
    Ok(Option::<Exact<T, N>>::deserialize(d)?.map(|e| e.0))
}
