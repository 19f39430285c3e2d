//! The piecewise-linear reference model `x_m' = A_mj x_m + b_mj r` (paper eq. (2), (46)-(47)).
//!
//! Eq. (2) prints `A_mi x(t)`; the reference model must evolve on its own state `x_m` for the
//! error dynamics (10) to hold, so we read it as `A_mj x_m` (see the project's reproduction
//! notes). The region `j` that drives it is picked, at each sample, by the reference state
//! `x_m` (default, [`RefRegionSource::ReferenceState`]) or by the plant state `x`
//! ([`RefRegionSource::PlantState`]), with the same [`Partition`] as the plant.
//!
//! **Hysteresis** ([`ReferenceModel::with_hysteresis`], default 0): the controller's region
//! selection (its view of the plant's region, and the reference model's region) keeps the
//! region decided at the previous sample while the state lies in it within the band
//! ([`Partition::classify_hysteresis`]). It is the controller's, not the plant's: a plant's own
//! region law is physics and classifies without a band.
//!
//! Every `A_mj` must be Hurwitz (checked by [`ReferenceModel::try_new`]). Units: `A_m` in 1/s,
//! `b_m` in state units per unit of `r` per second.

use nalgebra::{SMatrix, SVector};

use crate::region::Partition;
use crate::{ConfigError, Param, Real, linalg};

/// Which state picks the reference model's region.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum RefRegionSource {
    /// The reference model's own state `x_m` (the presets' reading).
    #[default]
    #[cfg_attr(feature = "serde", serde(rename = "reference"))]
    ReferenceState,
    /// The plant state `x` (the literal reading of eq. (2): "as indicated by `x(t) in S_i`").
    #[cfg_attr(feature = "serde", serde(rename = "plant"))]
    PlantState,
}

impl RefRegionSource {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::ReferenceState => "reference",
            Self::PlantState => "plant",
        }
    }
}

/// A validated piecewise-linear reference model with its partition.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        try_from = "ReferenceModelRepr<T, N, L, H>",
        into = "ReferenceModelRepr<T, N, L, H>",
        bound(
            serialize = "T: serde::Serialize",
            deserialize = "T: serde::Deserialize<'de>"
        )
    )
)]
pub struct ReferenceModel<T: Real, const N: usize, const L: usize, const H: usize> {
    partition: Partition<T, N, L, H>,
    a: [SMatrix<T, N, N>; L],
    b: [SVector<T, N>; L],
    source: RefRegionSource,
    hysteresis: T,
}

/// The serialised form of a [`ReferenceModel`]; deserialising goes through
/// [`ReferenceModel::try_new`], so a non-Hurwitz model is refused.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(
    rename = "ReferenceModel",
    bound(
        serialize = "T: serde::Serialize",
        deserialize = "T: serde::Deserialize<'de>"
    )
)]
struct ReferenceModelRepr<T: Real, const N: usize, const L: usize, const H: usize> {
    partition: Partition<T, N, L, H>,
    #[serde(with = "crate::serde_arrays")]
    a: [SMatrix<T, N, N>; L],
    #[serde(with = "crate::serde_arrays")]
    b: [SVector<T, N>; L],
    #[serde(default)]
    source: RefRegionSource,
    #[serde(default = "zero")]
    hysteresis: T,
}

#[cfg(feature = "serde")]
fn zero<T: Real>() -> T {
    T::zero()
}

#[cfg(feature = "serde")]
impl<T: Real, const N: usize, const L: usize, const H: usize>
    TryFrom<ReferenceModelRepr<T, N, L, H>> for ReferenceModel<T, N, L, H>
{
    type Error = ConfigError;
    fn try_from(r: ReferenceModelRepr<T, N, L, H>) -> Result<Self, ConfigError> {
        Self::try_new(r.partition, r.a, r.b, r.source)?.with_hysteresis(r.hysteresis)
    }
}

#[cfg(feature = "serde")]
impl<T: Real, const N: usize, const L: usize, const H: usize> From<ReferenceModel<T, N, L, H>>
    for ReferenceModelRepr<T, N, L, H>
{
    fn from(m: ReferenceModel<T, N, L, H>) -> Self {
        Self {
            partition: m.partition,
            a: m.a,
            b: m.b,
            source: m.source,
            hysteresis: m.hysteresis,
        }
    }
}

impl<T: Real, const N: usize, const L: usize, const H: usize> ReferenceModel<T, N, L, H> {
    /// Builds and validates a reference model; entries of `a`, `b` past the partition's region
    /// count are ignored.
    ///
    /// # Errors
    /// [`ConfigError::NoStates`] for `N = 0`, [`ConfigError::NonFinite`] for a non-finite `A_m`
    /// or `b_m`, [`ConfigError::NotHurwitz`]
    /// for an `A_mi` with an eigenvalue in the closed right half-plane.
    pub fn try_new(
        partition: Partition<T, N, L, H>,
        a: [SMatrix<T, N, N>; L],
        b: [SVector<T, N>; L],
        source: RefRegionSource,
    ) -> Result<Self, ConfigError> {
        if N == 0 {
            return Err(ConfigError::NoStates);
        }
        // `Partition::single` for a capacity `L = 0` claims one region it cannot hold.
        if partition.count() == 0 || partition.count() > L {
            return Err(ConfigError::RegionCount {
                requested: partition.count(),
                capacity: L,
            });
        }
        for i in 0..partition.count() {
            if a[i].iter().any(|v| !v.is_finite()) {
                return Err(ConfigError::NonFinite {
                    param: Param::RefA,
                    region: Some(i),
                });
            }
            if b[i].iter().any(|v| !v.is_finite()) {
                return Err(ConfigError::NonFinite {
                    param: Param::RefB,
                    region: Some(i),
                });
            }
            if !linalg::is_hurwitz(&a[i]) {
                return Err(ConfigError::NotHurwitz { region: i });
            }
        }
        Ok(Self {
            partition,
            a,
            b,
            source,
            hysteresis: T::zero(),
        })
    }

    /// The model with a hysteresis band `band >= 0` on the controller's region selection (see
    /// the module docs; 0, the default, is the plain classification).
    ///
    /// # Errors
    /// [`ConfigError::Negative`] for a negative or NaN band, [`ConfigError::NonFinite`] for an
    /// infinite one (both naming [`Param::Hysteresis`]).
    pub fn with_hysteresis(mut self, band: T) -> Result<Self, ConfigError> {
        if matches!(
            band.partial_cmp(&T::zero()),
            None | Some(core::cmp::Ordering::Less)
        ) {
            return Err(ConfigError::Negative {
                param: Param::Hysteresis,
            });
        }
        if !band.is_finite() {
            return Err(ConfigError::NonFinite {
                param: Param::Hysteresis,
                region: None,
            });
        }
        self.hysteresis = band;
        Ok(self)
    }

    /// The hysteresis band of the region selection (0: none).
    pub fn hysteresis(&self) -> T {
        self.hysteresis
    }

    /// The partition shared by the plant and the reference model.
    pub fn partition(&self) -> &Partition<T, N, L, H> {
        &self.partition
    }

    /// Number of regions in use.
    pub fn regions(&self) -> usize {
        self.partition.count()
    }

    /// `A_mi`.
    pub fn a(&self, i: usize) -> &SMatrix<T, N, N> {
        &self.a[i]
    }

    /// `b_mi`.
    pub fn b(&self, i: usize) -> &SVector<T, N> {
        &self.b[i]
    }

    /// Which state picks the region.
    pub fn source(&self) -> RefRegionSource {
        self.source
    }

    /// The derivative `A_mj x_m + b_mj r`.
    #[inline]
    pub fn derivative(&self, j: usize, xm: &SVector<T, N>, r: T) -> SVector<T, N> {
        self.a[j] * xm + self.b[j] * r
    }

    /// The regions `(i, j)` of the plant state `x` and of the reference model at a sample.
    ///
    /// # Errors
    /// [`crate::StepError::StateOutsidePartition`] or
    /// [`crate::StepError::ReferenceOutsidePartition`].
    #[inline]
    pub fn classify(
        &self,
        x: &SVector<T, N>,
        xm: &SVector<T, N>,
    ) -> Result<(usize, usize), crate::StepError> {
        self.classify_from(x, xm, None)
    }

    /// [`Self::classify`] from the regions `(i, j)` decided at the previous sample (`None` at
    /// the first), with the model's hysteresis band: each region is kept while its state lies
    /// in it within the band. With a band of 0 it is [`Self::classify`] whatever `prev`.
    ///
    /// # Errors
    /// As [`Self::classify`].
    // Out of line on hosted targets, where LLVM chose so before anyway: inlined, it made LLVM
    // take the MRAC's `output`, `constrain` and finiteness test out of line in its sampled step
    // (about 70 instructions more on x86-64, issue 9). The switch's step calls the always
    // inlined body, which saves it about 20.
    #[cfg_attr(not(target_os = "none"), inline(never))]
    #[cfg_attr(target_os = "none", inline)]
    pub fn classify_from(
        &self,
        x: &SVector<T, N>,
        xm: &SVector<T, N>,
        prev: Option<(usize, usize)>,
    ) -> Result<(usize, usize), crate::StepError> {
        self.classify_from_inlined(x, xm, prev)
    }

    /// [`Self::classify_from`], always inlined on hosted targets (the switch's sampled step).
    #[cfg_attr(not(target_os = "none"), inline(always))]
    #[cfg_attr(target_os = "none", inline)]
    pub(crate) fn classify_from_inlined(
        &self,
        x: &SVector<T, N>,
        xm: &SVector<T, N>,
        prev: Option<(usize, usize)>,
    ) -> Result<(usize, usize), crate::StepError> {
        let h = self.hysteresis;
        let i = self
            .partition
            .classify_hysteresis(x, prev.map(|p| p.0), h)
            .ok_or(crate::StepError::StateOutsidePartition)?;
        Ok((i, self.ref_region(i, xm, prev, h)?))
    }

    /// [`Self::classify_from`] for a plant state `x` the caller has already classified into
    /// `region` with this model's partition ([`Partition::classify`]; a joint solver whose
    /// plant shares the model's regions): the same result and errors. Without a hysteresis
    /// band `x`'s region is `region`, taken as it is; with one, `x` is classified as in
    /// [`Self::classify_from`].
    ///
    /// # Errors
    /// As [`Self::classify`].
    #[inline]
    pub fn classify_from_region(
        &self,
        region: usize,
        x: &SVector<T, N>,
        xm: &SVector<T, N>,
        prev: Option<(usize, usize)>,
    ) -> Result<(usize, usize), crate::StepError> {
        let h = self.hysteresis;
        if h > T::zero() {
            return self.classify_from(x, xm, prev);
        }
        Ok((region, self.ref_region(region, xm, prev, h)?))
    }

    /// The reference model's region for the plant region `i`: `i` itself, or `xm`'s region
    /// within the band `h` of the previous one.
    #[inline(always)]
    fn ref_region(
        &self,
        i: usize,
        xm: &SVector<T, N>,
        prev: Option<(usize, usize)>,
        h: T,
    ) -> Result<usize, crate::StepError> {
        match self.source {
            RefRegionSource::PlantState => Ok(i),
            RefRegionSource::ReferenceState => self
                .partition
                .classify_hysteresis(xm, prev.map(|p| p.1), h)
                .ok_or(crate::StepError::ReferenceOutsidePartition),
        }
    }

    /// The event margin of region `i` at `x` for a located solver: the region's margin less the
    /// hysteresis band (a region change happens where it is positive).
    #[inline]
    pub fn margin_with_band(&self, i: usize, x: &SVector<T, N>) -> T {
        let h = self.hysteresis;
        self.partition.regions().get(i).map_or(T::one(), |r| {
            if h > T::zero() {
                r.margin(x) - h
            } else {
                r.margin(x)
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{matrix, vector};

    #[test]
    fn rejects_unstable_and_nan() {
        let part = Partition::<f64, 2, 2, 1>::threshold(0, 0.1).unwrap();
        let good = matrix![0.0, 1.0; -10.0, -5.0];
        let b = [vector![0.0, 2.0]; 2];
        let bad = matrix![0.0, 1.0; 1.0, -5.0]; // det < 0: a positive real eigenvalue
        assert_eq!(
            ReferenceModel::try_new(part, [good, bad], b, RefRegionSource::default()),
            Err(ConfigError::NotHurwitz { region: 1 })
        );
        let nan = matrix![0.0, f64::NAN; -1.0, -1.0];
        assert_eq!(
            ReferenceModel::try_new(part, [nan, good], b, RefRegionSource::default()),
            Err(ConfigError::NonFinite {
                param: Param::RefA,
                region: Some(0)
            })
        );
    }

    #[test]
    fn derivative_by_hand() {
        // [[0,1],[-10,-5]] [1, 2] + [0, 2] * 3 = [2, -10 - 10 + 6] = [2, -14].
        let part = Partition::<f64, 2, 2, 1>::threshold(0, 0.1).unwrap();
        let rm = ReferenceModel::try_new(
            part,
            [
                matrix![0.0, 1.0; -10.0, -5.0],
                matrix![0.0, 1.0; -5.0, -5.0],
            ],
            [vector![0.0, 2.0]; 2],
            RefRegionSource::ReferenceState,
        )
        .unwrap();
        let d = rm.derivative(0, &vector![1.0, 2.0], 3.0);
        approx::assert_abs_diff_eq!(d, vector![2.0, -14.0], epsilon = 1e-12);
        // Region by x_m (default) versus by the plant state.
        assert_eq!(
            rm.classify(&vector![0.5, 0.0], &vector![0.0, 0.0]),
            Ok((1, 0))
        );
    }

    /// The band is validated and applies to both of the controller's regions: by hand, with
    /// `h = 0.05` on `x1 <= 0.1 | x1 >= 0.1`, from regions (1, 1) a plant state 0.14 and a
    /// reference state 0.12 stay in region 1 (margins 0.04 and 0.02 <= 0.05), 0.16 leaves
    /// (0.06 > 0.05) while 0.12 stays; the event margin is the region's margin less the band.
    #[test]
    fn hysteresis_on_both_regions() {
        let part = Partition::<f64, 2, 2, 1>::threshold(0, 0.1).unwrap();
        let am = [
            matrix![0.0, 1.0; -10.0, -5.0],
            matrix![0.0, 1.0; -5.0, -5.0],
        ];
        let rm =
            ReferenceModel::try_new(part, am, [vector![0.0, 2.0]; 2], RefRegionSource::default())
                .unwrap();
        for bad in [-0.1, f64::NAN] {
            assert_eq!(
                rm.with_hysteresis(bad),
                Err(ConfigError::Negative {
                    param: Param::Hysteresis
                })
            );
        }
        assert_eq!(
            rm.with_hysteresis(f64::INFINITY),
            Err(ConfigError::NonFinite {
                param: Param::Hysteresis,
                region: None
            })
        );
        let h = rm.with_hysteresis(0.05).unwrap();
        approx::assert_abs_diff_eq!(h.hysteresis(), 0.05);
        let (x, xm) = (vector![0.14, 0.0], vector![0.12, 0.0]);
        assert_eq!(h.classify_from(&x, &xm, Some((0, 0))), Ok((0, 0)));
        assert_eq!(h.classify_from(&x, &xm, None), Ok((1, 1)));
        assert_eq!(rm.classify_from(&x, &xm, Some((0, 0))), Ok((1, 1)));
        assert_eq!(
            h.classify_from(&vector![0.16, 0.0], &xm, Some((0, 0))),
            Ok((1, 0))
        );
        // 0.14 - 0.1 - 0.05 = -0.01.
        approx::assert_abs_diff_eq!(h.margin_with_band(0, &x), -0.01, epsilon = 1e-12);
        approx::assert_abs_diff_eq!(rm.margin_with_band(0, &x), 0.04, epsilon = 1e-12);
    }
}
