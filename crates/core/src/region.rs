//! Polyhedral partitions of the state space.
//!
//! A region is a closed polyhedron `S_i = { x : H_i x <= h_i }` (paper, eq. (1)). A
//! [`Partition`] is an ordered list of regions.
//!
//! **Tie rule.** Classification returns the *first* region, in index order, whose inequalities
//! all hold. On a shared boundary the lower-indexed region wins. The paper's split
//! `Omega_1 = {x1 <= 0.1}`, `Omega_2 = {x1 > 0.1}` is `Partition::threshold(0, 0.1)`: region 1 is
//! `x1 <= 0.1`, region 2 is `-x1 <= -0.1`, and `x1 = 0.1` belongs to region 1 as in the paper.
//!
//! A state that satisfies no region's inequalities (a partition that does not cover the space,
//! or a NaN) classifies as `None`: the controllers report it as
//! [`StepError::StateOutsidePartition`](crate::StepError::StateOutsidePartition).
//!
//! Capacity: `H` half-spaces per region. Unused rows are `0 x <= +inf`, always satisfied.
//!
//! **Hysteresis.** [`Partition::classify_hysteresis`] is the classification a real controller
//! uses on a noisy or sliding state: with a band `h > 0` it keeps its current region `S_c` while
//! every half-space of `S_c` holds within `h` (`H_k x - h_k <= h` for every `k`, i.e. the
//! margin `<= h`) and otherwise classifies as [`Partition::classify`]. On the threshold split
//! `x1 <= 0.1 | x1 >= 0.1`, a state sweeping up leaves region 1 once `x1 > 0.1 + h` and, sweeping
//! down, leaves region 2 once `x1 < 0.1 - h`: the switching points are `+h` and `-h` around the
//! boundary (a loop of total width `2 h`), in the units of the half-space function `H_k x`.
//! With `h = 0` it is [`Partition::classify`] exactly.

use nalgebra::{RowSVector, SMatrix, SVector};

use crate::{ConfigError, Param, Real, inf};

/// One closed polyhedral region `{ x : H x <= h }` with at most `H` half-spaces.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        try_from = "RegionRepr<T, N, H>",
        into = "RegionRepr<T, N, H>",
        bound(
            serialize = "T: serde::Serialize",
            deserialize = "T: serde::Deserialize<'de>"
        )
    )
)]
pub struct Region<T: Real, const N: usize, const H: usize> {
    rows: SMatrix<T, H, N>,
    rhs: SVector<T, H>,
    used: usize,
}

impl<T: Real, const N: usize, const H: usize> Region<T, N, H> {
    /// The whole space (no half-space).
    pub fn whole() -> Self {
        Self {
            rows: SMatrix::zeros(),
            rhs: SVector::from_element(inf()),
            used: 0,
        }
    }

    /// Adds the half-space `row x <= rhs`.
    ///
    /// # Errors
    /// [`ConfigError::TooManyHalfSpaces`] past the capacity `H` (a region does not know its
    /// index, so the error names region 0), [`ConfigError::NonFinite`] for a non-finite row or a NaN bound
    /// (`rhs = +inf` is allowed and means no constraint).
    pub fn with(mut self, row: RowSVector<T, N>, rhs: T) -> Result<Self, ConfigError> {
        if self.used >= H {
            return Err(ConfigError::TooManyHalfSpaces {
                region: 0,
                capacity: H,
            });
        }
        if row.iter().any(|v| !v.is_finite()) || crate::is_nan(rhs) {
            return Err(ConfigError::NonFinite {
                param: Param::HalfSpace,
                region: None,
            });
        }
        self.rows.set_row(self.used, &row);
        self.rhs[self.used] = rhs;
        self.used += 1;
        Ok(self)
    }

    /// Number of half-spaces in use.
    pub fn len(&self) -> usize {
        self.used
    }

    /// Whether the region has no half-space (it is the whole space).
    pub fn is_empty(&self) -> bool {
        self.used == 0
    }

    /// The half-space rows `H` (unused rows are zero).
    pub fn rows(&self) -> &SMatrix<T, H, N> {
        &self.rows
    }

    /// The bounds `h` (unused entries are `+inf`).
    pub fn rhs(&self) -> &SVector<T, H> {
        &self.rhs
    }

    /// Whether `x` satisfies every inequality (closed region). False for a NaN `x`.
    #[inline]
    pub fn contains(&self, x: &SVector<T, N>) -> bool {
        self.rows
            .row_iter()
            .zip(self.rhs.iter())
            .take(self.used)
            .all(|(row, h)| row.dot(&x.transpose()) <= *h)
    }

    /// The largest violation `max_k (H_k x - h_k)` (`<= 0` inside). `-inf` for the whole
    /// space. Used by event location to find boundary crossings.
    pub fn margin(&self, x: &SVector<T, N>) -> T {
        let mut m = -inf::<T>();
        for k in 0..self.used {
            let v = self.rows.row(k).dot(&x.transpose()) - self.rhs[k];
            if v > m {
                m = v;
            }
        }
        m
    }

    /// Whether `x` satisfies every inequality within `band` (`H_k x - h_k <= band` for every
    /// half-space in use). False for a NaN `x` or `band`.
    #[inline]
    pub fn contains_within(&self, x: &SVector<T, N>, band: T) -> bool {
        self.rows
            .row_iter()
            .zip(self.rhs.iter())
            .take(self.used)
            .all(|(row, h)| row.dot(&x.transpose()) - *h <= band)
    }
}

/// An ordered list of `count <= L` regions; see the module docs for the tie rule.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(
        try_from = "PartitionRepr<T, N, L, H>",
        into = "PartitionRepr<T, N, L, H>",
        bound(
            serialize = "T: serde::Serialize",
            deserialize = "T: serde::Deserialize<'de>"
        )
    )
)]
pub struct Partition<T: Real, const N: usize, const L: usize, const H: usize> {
    regions: [Region<T, N, H>; L],
    count: usize,
}

impl<T: Real, const N: usize, const L: usize, const H: usize> Partition<T, N, L, H> {
    /// A partition from the first `count` of `regions`.
    ///
    /// # Errors
    /// [`ConfigError::NoStates`] for `N = 0`; [`ConfigError::RegionCount`] unless
    /// `1 <= count <= L`; [`ConfigError::ZeroHalfSpace`] for a
    /// zero row with a finite bound.
    pub fn try_new(regions: [Region<T, N, H>; L], count: usize) -> Result<Self, ConfigError> {
        if N == 0 {
            return Err(ConfigError::NoStates);
        }
        if count == 0 || count > L {
            return Err(ConfigError::RegionCount {
                requested: count,
                capacity: L,
            });
        }
        for (i, r) in regions.iter().take(count).enumerate() {
            for k in 0..r.used {
                if r.rows.row(k).iter().all(|v| *v == T::zero()) && r.rhs[k].is_finite() {
                    return Err(ConfigError::ZeroHalfSpace { region: i });
                }
            }
        }
        Ok(Self { regions, count })
    }

    /// The single region covering everything (a linear, not piecewise, plant).
    pub fn single() -> Self {
        Self {
            regions: [Region::whole(); L],
            count: 1,
        }
    }

    /// Two regions split on state `index` at `threshold`: region 1 is `x[index] <= threshold`,
    /// region 2 is `x[index] >= threshold` (the boundary goes to region 1 by the tie rule).
    ///
    /// # Errors
    /// [`ConfigError::RegionCount`] when `L < 2` (or `H < 1`), [`ConfigError::StateIndex`] when
    /// `index >= N`, [`ConfigError::NonFinite`] for a non-finite threshold.
    pub fn threshold(index: usize, threshold: T) -> Result<Self, ConfigError> {
        if L < 2 || H < 1 {
            return Err(ConfigError::RegionCount {
                requested: 2,
                capacity: if H < 1 { 0 } else { L },
            });
        }
        if index >= N {
            return Err(ConfigError::StateIndex { index });
        }
        if !threshold.is_finite() {
            return Err(ConfigError::NonFinite {
                param: Param::Threshold,
                region: None,
            });
        }
        let mut e = RowSVector::<T, N>::zeros();
        e[index] = T::one();
        let mut regions = [Region::whole(); L];
        regions[0] = Region::whole().with(e, threshold)?;
        regions[1] = Region::whole().with(-e, -threshold)?;
        Self::try_new(regions, 2)
    }

    /// Number of regions in use.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The regions in use.
    pub fn regions(&self) -> &[Region<T, N, H>] {
        &self.regions[..self.count]
    }

    /// The first region containing `x` (0-based), or `None` when no region does.
    #[inline]
    pub fn classify(&self, x: &SVector<T, N>) -> Option<usize> {
        // An indexed loop over the regions in use: fewer instructions in the joint run than
        // `iter().take(count).position(..)` (issue 9) and a smaller firmware; the same tests.
        (0..self.count.min(L)).find(|&i| self.regions[i].contains(x))
    }

    /// The region of `x` for a classifier with hysteresis (see the module docs): `current`
    /// (0-based, the region decided last) is kept while `x` lies in it within `band`; otherwise,
    /// or with `current = None` or `band <= 0`, the result is [`Self::classify`]`(x)`. `None`
    /// when no region contains `x` (a NaN `x` included).
    #[inline]
    pub fn classify_hysteresis(
        &self,
        x: &SVector<T, N>,
        current: Option<usize>,
        band: T,
    ) -> Option<usize> {
        if band > T::zero()
            && let Some(c) = current
            && let Some(r) = self.regions().get(c)
            && r.contains_within(x, band)
        {
            return Some(c);
        }
        self.classify(x)
    }
}

/// The serialised form of a [`Region`]: the rows in use (`used` of them) of `rows` and `rhs`.
/// Deserialising rebuilds the region through [`Region::with`] (rows past `used` are ignored),
/// so a malformed region is refused.
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(
    rename = "Region",
    bound(
        serialize = "T: serde::Serialize",
        deserialize = "T: serde::Deserialize<'de>"
    )
)]
struct RegionRepr<T: Real, const N: usize, const H: usize> {
    rows: SMatrix<T, H, N>,
    rhs: SVector<T, H>,
    used: usize,
}

#[cfg(feature = "serde")]
impl<T: Real, const N: usize, const H: usize> TryFrom<RegionRepr<T, N, H>> for Region<T, N, H> {
    type Error = ConfigError;
    fn try_from(r: RegionRepr<T, N, H>) -> Result<Self, ConfigError> {
        if r.used > H {
            return Err(ConfigError::TooManyHalfSpaces {
                region: 0,
                capacity: H,
            });
        }
        let mut out = Self::whole();
        for k in 0..r.used {
            out = out.with(r.rows.row(k).into_owned(), r.rhs[k])?;
        }
        Ok(out)
    }
}

#[cfg(feature = "serde")]
impl<T: Real, const N: usize, const H: usize> From<Region<T, N, H>> for RegionRepr<T, N, H> {
    fn from(r: Region<T, N, H>) -> Self {
        // Unused bounds are +inf internally; written as 0 (they are ignored when read back) so
        // that formats without an infinity (JSON) can hold every region.
        let mut rhs = r.rhs;
        for k in r.used..H {
            rhs[k] = T::zero();
        }
        Self {
            rows: r.rows,
            rhs,
            used: r.used,
        }
    }
}

/// The serialised form of a [`Partition`]; deserialising goes through [`Partition::try_new`].
#[cfg(feature = "serde")]
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(
    rename = "Partition",
    bound(
        serialize = "T: serde::Serialize",
        deserialize = "T: serde::Deserialize<'de>"
    )
)]
struct PartitionRepr<T: Real, const N: usize, const L: usize, const H: usize> {
    #[serde(with = "crate::serde_arrays")]
    regions: [Region<T, N, H>; L],
    count: usize,
}

#[cfg(feature = "serde")]
impl<T: Real, const N: usize, const L: usize, const H: usize> TryFrom<PartitionRepr<T, N, L, H>>
    for Partition<T, N, L, H>
{
    type Error = ConfigError;
    fn try_from(r: PartitionRepr<T, N, L, H>) -> Result<Self, ConfigError> {
        Self::try_new(r.regions, r.count)
    }
}

#[cfg(feature = "serde")]
impl<T: Real, const N: usize, const L: usize, const H: usize> From<Partition<T, N, L, H>>
    for PartitionRepr<T, N, L, H>
{
    fn from(p: Partition<T, N, L, H>) -> Self {
        Self {
            regions: p.regions,
            count: p.count,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{RowVector2, Vector2};

    #[test]
    fn paper_split_and_tie_rule() {
        // Paper Section 4.1: Omega_1 = {x1 <= 0.1}, Omega_2 = {x1 > 0.1}.
        let p = Partition::<f64, 2, 2, 1>::threshold(0, 0.1).unwrap();
        assert_eq!(p.classify(&Vector2::new(-5.0, 3.0)), Some(0));
        assert_eq!(p.classify(&Vector2::new(0.1, 0.0)), Some(0)); // boundary: first region
        assert_eq!(p.classify(&Vector2::new(0.100_000_1, 0.0)), Some(1));
        assert_eq!(p.classify(&Vector2::new(f64::NAN, 0.0)), None);
    }

    /// A state sweeping across the paper's boundary `x1 = 0.1` up and then down, in steps of
    /// 0.01 from 0.0 to 0.3 and back, with the band `h = 0.055` (off the grid, so that no
    /// sample lies on a switching point): by the definition (keep the region while its margin is
    /// `<= h`) region 1 (`x1 <= 0.1`) is left at the first `x1` with `x1 - 0.1 > 0.055`, i.e.
    /// 0.16, and region 2 (`-x1 <= -0.1`) at the first `x1` with `0.1 - x1 > 0.055`, i.e. 0.04. Without the band the switches are at 0.11 and 0.10 (the
    /// boundary belongs to region 1).
    #[test]
    fn hysteresis_switches_at_plus_and_minus_band() {
        let p = Partition::<f64, 2, 2, 1>::threshold(0, 0.1).unwrap();
        // 0.00, 0.01, ..., 0.30, then 0.30, 0.29, ..., 0.00.
        let path = |k: i32| f64::from(if k <= 30 { k } else { 61 - k }) * 0.01;
        // The (x1, new region) of every region change, and how many there were.
        let switches = |band: f64| {
            let mut cur = None;
            let mut at = [(0.0, None); 4];
            let mut n = 0;
            for k in 0..62 {
                let x1 = path(k);
                let next = p.classify_hysteresis(&Vector2::new(x1, 0.0), cur, band);
                if cur.is_some() && next != cur {
                    if n < at.len() {
                        at[n] = (x1, next);
                    }
                    n += 1;
                }
                cur = next;
            }
            (at, n)
        };
        let (band, n) = switches(0.055);
        assert_eq!(n, 2, "{band:?}");
        approx::assert_abs_diff_eq!(band[0].0, 0.16, epsilon = 1e-12);
        assert_eq!(band[0].1, Some(1));
        approx::assert_abs_diff_eq!(band[1].0, 0.04, epsilon = 1e-12);
        assert_eq!(band[1].1, Some(0));
        let (none, n) = switches(0.0);
        assert_eq!(n, 2, "{none:?}");
        approx::assert_abs_diff_eq!(none[0].0, 0.11, epsilon = 1e-12);
        approx::assert_abs_diff_eq!(none[1].0, 0.10, epsilon = 1e-12);
        // Band 0 is the plain classification, whatever the current region.
        for k in 0..62 {
            let x = Vector2::new(path(k), 0.0);
            for cur in [None, Some(0), Some(1)] {
                assert_eq!(p.classify_hysteresis(&x, cur, 0.0), p.classify(&x));
            }
        }
        // A NaN state is in no region, with or without the band; a region index past the
        // partition's count is ignored.
        let nan = Vector2::new(f64::NAN, 0.0);
        assert_eq!(p.classify_hysteresis(&nan, Some(0), 0.05), None);
        assert_eq!(
            p.classify_hysteresis(&Vector2::new(0.12, 0.0), Some(7), 0.05),
            Some(1)
        );
    }

    #[test]
    fn uncovered_state_is_outside() {
        // Region 1: x1 <= 0; region 2: x1 >= 1. The strip 0 < x1 < 1 is covered by neither.
        let a = Region::<f64, 2, 1>::whole()
            .with(RowVector2::new(1.0, 0.0), 0.0)
            .unwrap();
        let b = Region::whole()
            .with(RowVector2::new(-1.0, 0.0), -1.0)
            .unwrap();
        let p = Partition::try_new([a, b], 2).unwrap();
        assert_eq!(p.classify(&Vector2::new(0.5, 0.0)), None);
        assert_eq!(p.classify(&Vector2::new(1.0, 0.0)), Some(1));
        // margin: x1 = 0.5 violates region 1's x1 <= 0 by 0.5.
        approx::assert_abs_diff_eq!(p.regions()[0].margin(&Vector2::new(0.5, 0.0)), 0.5);
    }

    #[test]
    fn bad_partitions_are_rejected() {
        let r = Region::<f64, 2, 1>::whole();
        assert_eq!(
            Partition::try_new([r; 2], 3),
            Err(ConfigError::RegionCount {
                requested: 3,
                capacity: 2
            })
        );
        assert_eq!(
            r.with(RowVector2::new(1.0, 0.0), 0.0)
                .unwrap()
                .with(RowVector2::new(0.0, 1.0), 0.0),
            Err(ConfigError::TooManyHalfSpaces {
                region: 0,
                capacity: 1
            })
        );
        let zero = r.with(RowVector2::new(0.0, 0.0), 1.0).unwrap();
        assert_eq!(
            Partition::try_new([zero, r], 2),
            Err(ConfigError::ZeroHalfSpace { region: 0 })
        );
        assert_eq!(
            Partition::<f64, 2, 2, 1>::threshold(2, 0.1),
            Err(ConfigError::StateIndex { index: 2 })
        );
        assert!(r.with(RowVector2::new(f64::NAN, 0.0), 0.0).is_err());
    }

    #[test]
    fn f32_classification() {
        let p = Partition::<f32, 2, 2, 1>::threshold(0, 0.1).unwrap();
        assert_eq!(p.classify(&nalgebra::Vector2::new(0.5f32, 0.0)), Some(1));
    }
}
