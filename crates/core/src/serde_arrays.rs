//! Serde support for const-generic arrays `[X; L]` (serde's own impls stop at fixed lengths up
//! to 32 and are not generic over `L`): a sequence of exactly `L` elements, no allocation.
//!
//! Use as `#[serde(with = "crate::serde_arrays")]`. A zero-length array cannot be deserialised
//! (there is no element to build it from); no valid configuration has `L = 0`.

use core::fmt;
use core::marker::PhantomData;

use serde::de::{Deserialize, Deserializer, Error, SeqAccess, Visitor};
use serde::ser::{SerializeTuple, Serializer};

/// Serialises `[X; L]` as a tuple (a sequence of `L` elements).
///
/// # Errors
/// The serializer's.
pub fn serialize<S, X, const L: usize>(v: &[X; L], s: S) -> Result<S::Ok, S::Error>
where
    S: Serializer,
    X: serde::Serialize,
{
    let mut t = s.serialize_tuple(L)?;
    for x in v {
        t.serialize_element(x)?;
    }
    t.end()
}

struct ArrayVisitor<X, const L: usize>(PhantomData<X>);

impl<'de, X: Deserialize<'de> + Copy, const L: usize> Visitor<'de> for ArrayVisitor<X, L> {
    type Value = [X; L];

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "a sequence of {L} elements")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[X; L], A::Error> {
        let Some(first) = seq.next_element::<X>()? else {
            return Err(A::Error::invalid_length(0, &self));
        };
        let mut out = [first; L];
        for (i, slot) in out.iter_mut().enumerate().skip(1) {
            match seq.next_element::<X>()? {
                Some(x) => *slot = x,
                None => return Err(A::Error::invalid_length(i, &self)),
            }
        }
        if L == 0 {
            return Err(A::Error::invalid_length(1, &self));
        }
        if seq.next_element::<serde::de::IgnoredAny>()?.is_some() {
            return Err(A::Error::invalid_length(L + 1, &self));
        }
        Ok(out)
    }
}

/// Deserialises `[X; L]` from a sequence of exactly `L` elements.
///
/// # Errors
/// A sequence of another length, or the element's errors.
pub fn deserialize<'de, D, X, const L: usize>(d: D) -> Result<[X; L], D::Error>
where
    D: Deserializer<'de>,
    X: Deserialize<'de> + Copy,
{
    d.deserialize_tuple(L, ArrayVisitor::<X, L>(PhantomData))
}
