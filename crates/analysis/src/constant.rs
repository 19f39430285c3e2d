//! [`Constant`]: a derived quantity that may be finite, provably unbounded, or undefined; and the
//! serde helpers that write matrices as arrays of rows.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A derived constant of the analysis (a bound constant `a`, a rate `lambda`, `mu`, a dwell time).
///
/// In JSON a finite value is a number, [`Constant::Unbounded`] is the string `"unbounded"` and
/// [`Constant::Undefined`] is `null`, so that an infinite value is never written silently.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Constant {
    /// A finite value.
    Finite(f64),
    /// No finite value exists: for example the constant `a` of `||exp(A t)|| <= a exp(-lambda t)`
    /// when `lambda` is the spectral abscissa and the dominant eigenvalue is defective (a Jordan
    /// block of size > 1), or a quantity computed from such an `a`.
    Unbounded,
    /// The quantity is not defined for these data (for example the Lyapunov-convention rate when
    /// `P` is not positive definite, or `mu` when `lambda_m <= 0`); the warnings say why.
    Undefined,
}

impl Constant {
    /// `Finite(v)` for a finite `v`, [`Constant::Unbounded`] for `+inf`, [`Constant::Undefined`]
    /// otherwise (NaN or `-inf`).
    #[must_use]
    pub fn from_f64(v: f64) -> Self {
        if v.is_finite() {
            Self::Finite(v)
        } else if v > 0.0 {
            Self::Unbounded
        } else {
            Self::Undefined
        }
    }

    /// The value when finite.
    #[must_use]
    pub fn value(self) -> Option<f64> {
        match self {
            Self::Finite(v) => Some(v),
            Self::Unbounded | Self::Undefined => None,
        }
    }

    /// `"finite"`, `"unbounded"` or `"undefined"`.
    #[must_use]
    pub fn state(self) -> &'static str {
        match self {
            Self::Finite(_) => "finite",
            Self::Unbounded => "unbounded",
            Self::Undefined => "undefined",
        }
    }
}

impl Serialize for Constant {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Finite(v) => s.serialize_f64(*v),
            Self::Unbounded => s.serialize_str("unbounded"),
            Self::Undefined => s.serialize_none(),
        }
    }
}

impl<'de> Deserialize<'de> for Constant {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Repr {
            Num(f64),
            Str(String),
        }
        match Option::<Repr>::deserialize(d)? {
            None => Ok(Self::Undefined),
            Some(Repr::Num(v)) => Ok(Self::Finite(v)),
            Some(Repr::Str(s)) if s == "unbounded" => Ok(Self::Unbounded),
            Some(Repr::Str(s)) => Err(D::Error::custom(format!(
                "expected a number, \"unbounded\" or null, got \"{s}\""
            ))),
        }
    }
}

/// Serde for `DMatrix<f64>` as an array of rows (`[[a11, a12], [a21, a22]]`).
pub(crate) mod rows {
    use nalgebra::DMatrix;
    use serde::de::Error as _;
    use serde::ser::SerializeSeq;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(crate) fn serialize<S: Serializer>(m: &DMatrix<f64>, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(m.nrows()))?;
        for row in m.row_iter() {
            let row: Vec<f64> = row.iter().copied().collect();
            seq.serialize_element(&row)?;
        }
        seq.end()
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DMatrix<f64>, D::Error> {
        let rows = Vec::<Vec<f64>>::deserialize(d)?;
        let nrows = rows.len();
        let ncols = rows.first().map_or(0, Vec::len);
        if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != ncols) {
            return Err(D::Error::custom(format!(
                "ragged matrix: row {} has {} entries, row 1 has {ncols}",
                i + 1,
                r.len()
            )));
        }
        Ok(DMatrix::from_row_iterator(
            nrows,
            ncols,
            rows.into_iter().flatten(),
        ))
    }

    /// The same for `Option<DMatrix<f64>>` (`null` for `None`).
    pub(crate) mod option {
        use nalgebra::DMatrix;
        use serde::{Deserialize, Deserializer, Serializer};

        pub(crate) fn serialize<S: Serializer>(
            m: &Option<DMatrix<f64>>,
            s: S,
        ) -> Result<S::Ok, S::Error> {
            match m {
                Some(m) => super::serialize(m, s),
                None => s.serialize_none(),
            }
        }

        pub(crate) fn deserialize<'de, D: Deserializer<'de>>(
            d: D,
        ) -> Result<Option<DMatrix<f64>>, D::Error> {
            #[derive(Deserialize)]
            struct Wrap(#[serde(with = "super")] DMatrix<f64>);
            Ok(Option::<Wrap>::deserialize(d)?.map(|w| w.0))
        }
    }
}

/// Serde for `DVector<f64>` as a flat array.
pub(crate) mod vector {
    use nalgebra::DVector;
    use serde::{Deserialize, Deserializer, Serializer};

    pub(crate) fn serialize<S: Serializer>(v: &DVector<f64>, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter())
    }

    pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DVector<f64>, D::Error> {
        Ok(DVector::from_vec(Vec::<f64>::deserialize(d)?))
    }
}
