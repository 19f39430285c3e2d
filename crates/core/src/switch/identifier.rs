//! The identifier behind [`Criterion::Identifier`]: a series-parallel model of the plant's last
//! row with a normalised gradient law or recursive least squares, and the certainty-equivalence
//! gains of its estimate.

use nalgebra::{RowSVector, SMatrix, SVector};

use super::criteria::Criterion;
use crate::Real;
use crate::block::Continuous;

/// The identifier's estimation law (the scenario file's word).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum EstimatorKind {
    /// The normalised gradient law.
    #[default]
    Gradient,
    /// Recursive least squares ([`Rls`]).
    Rls,
}

impl EstimatorKind {
    /// The name used in scenario files and by serde.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Gradient => "gradient",
            Self::Rls => "rls",
        }
    }
}

/// Settings of the continuous-time recursive-least-squares identifier (Ioannou & Sun,
/// *Robust Adaptive Control*, 4.3.6, least squares with forgetting and a covariance bound):
///
/// ```text
/// theta_i' = -P_i phi (xn_hat - x_n) / m^2,    m^2 = 1 + |x|^2 + u^2
/// P_i'     = beta P_i - P_i phi phi^T P_i / m^2   (beta = 0 while tr P_i >= p_max)
/// ```
///
/// with `P_i(0) = p0 I` per region and the same `b >= b_min` projection as the gradient law.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(bound(
        serialize = "T: serde::Serialize",
        deserialize = "T: serde::Deserialize<'de>"
    ))
)]
pub struct Rls<T: Real> {
    /// Forgetting rate `beta` (1/s, `>= 0`).
    pub forgetting: T,
    /// Initial covariance `p0` (> 0).
    pub p0: T,
    /// Covariance bound on `tr P` (`>= p0`; forgetting stops while `tr P >= p_max`, so a bound
    /// below `(n + 1) p0` turns forgetting off from the start).
    pub p_max: T,
}

/// State of the series-parallel identifier of the companion-form plant's last row
/// `x_n' = a_i x + b_i u` (the other rows are the known shift structure):
///
/// ```text
/// xn_hat' = -lambda (xn_hat - x_n) + a_i x + b_i u          (one predictor, shared)
/// a_i'    = -gamma (xn_hat - x_n) x^T / (1 + |x|^2 + u^2)   (region i only, both stages)
/// b_i'    = -gamma (xn_hat - x_n) u   / (1 + |x|^2 + u^2)   (0 when b_i <= b_min and falling)
/// ```
///
/// (Ioannou & Sun, *Robust Adaptive Control*, 5.2.2: series-parallel model, normalised
/// gradient law, projection.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentCont<T: Real, const N: usize, const L: usize> {
    /// Predictor state `xn_hat` (unit of `x_n`).
    pub xn_hat: T,
    /// Row estimates `a_i` per region.
    pub a: [RowSVector<T, N>; L],
    /// Input-gain estimates `b_i` per region.
    pub b: [T; L],
    /// RLS covariance per region, block `P_aa` (N x N) of `P = [[P_aa, p_ab], [p_ab^T, p_bb]]`.
    pub paa: [SMatrix<T, N, N>; L],
    /// RLS covariance block `p_ab`.
    pub pab: [SVector<T, N>; L],
    /// RLS covariance block `p_bb`.
    pub pbb: [T; L],
    /// Whether the identifier runs (its derivative is non-zero); `axpy` skips it otherwise.
    pub active: bool,
    /// Whether the RLS covariance runs; `axpy` skips it otherwise.
    pub rls: bool,
}

impl<T: Real, const N: usize, const L: usize> Continuous<T> for IdentCont<T, N, L> {
    // Out of line: the sampled switch step calls it eight times (Euler and RK4) when the
    // identifier runs, and inlined copies of its loops cost firmware flash.
    #[inline(never)]
    fn axpy(&mut self, a: T, d: &Self) {
        // The derivative says which parts move: an unused identifier costs nothing in a step.
        if !d.active {
            return;
        }
        self.xn_hat += a * d.xn_hat;
        for (x, dx) in self.a.iter_mut().zip(d.a.iter()) {
            *x += dx * a;
        }
        for (x, dx) in self.b.iter_mut().zip(d.b.iter()) {
            *x += a * *dx;
        }
        if !d.rls {
            return;
        }
        for (x, dx) in self.paa.iter_mut().zip(d.paa.iter()) {
            *x += dx * a;
        }
        for (x, dx) in self.pab.iter_mut().zip(d.pab.iter()) {
            *x += dx * a;
        }
        for (x, dx) in self.pbb.iter_mut().zip(d.pbb.iter()) {
            *x += a * *dx;
        }
    }
    /// Whether every entry of a running identifier is finite; an inactive one (the state
    /// without the identifier criterion, all zero) is not part of the controller's state:
    /// `axpy` never moves it and nothing reads it, so it is not tested.
    fn is_finite(&self) -> bool {
        !self.active
            || (self.xn_hat.is_finite()
                & crate::all_finite(self.a.iter().flat_map(|a| a.iter()))
                & crate::all_finite(&self.b)
                & crate::all_finite(self.paa.iter().flat_map(|p| p.iter()))
                & crate::all_finite(self.pab.iter().flat_map(|p| p.iter()))
                & crate::all_finite(&self.pbb))
    }
}

impl<T: Real, const N: usize, const L: usize> IdentCont<T, N, L> {
    /// The inactive, all-zero state (no identifier).
    #[inline]
    pub fn zero() -> Self {
        Self {
            xn_hat: T::zero(),
            a: [RowSVector::zeros(); L],
            b: [T::zero(); L],
            paa: [SMatrix::zeros(); L],
            pab: [SVector::zeros(); L],
            pbb: [T::zero(); L],
            active: false,
            rls: false,
        }
    }

    /// The initial state for `criterion`: `a_hat = a0`, `b_hat = b0`, `P = p0 I` in every region
    /// with the identifier criterion, inactive otherwise.
    pub fn initial(criterion: &Criterion<T>) -> Self {
        match *criterion {
            Criterion::Identifier { a0, b0, rls, .. } => {
                let p0 = rls.map_or(T::zero(), |r| r.p0);
                Self {
                    xn_hat: T::zero(),
                    a: [RowSVector::from_element(a0); L],
                    b: [b0; L],
                    paa: [SMatrix::identity() * p0; L],
                    pab: [SVector::zeros(); L],
                    pbb: [p0; L],
                    active: true,
                    rls: rls.is_some(),
                }
            }
            Criterion::Paper { .. } | Criterion::Residual { .. } => Self::zero(),
        }
    }

    /// The derivative of the identifier with the plant in region `i`, measured state `x` and
    /// applied input `u` (zero and inactive unless the criterion is the identifier's).
    #[inline]
    pub fn derivative(&self, criterion: &Criterion<T>, i: usize, x: &SVector<T, N>, u: T) -> Self {
        let mut ident = Self::zero();
        let Criterion::Identifier {
            lambda,
            gamma,
            b_min,
            rls,
            ..
        } = *criterion
        else {
            return ident;
        };
        let id = self;
        ident.active = true;
        ident.rls = rls.is_some();
        let err = id.xn_hat - x[N - 1];
        let m2 = T::one() + x.norm_squared() + u * u;
        ident.xn_hat = -lambda * err + (id.a[i] * x)[0] + id.b[i] * u;
        let db = match rls {
            None => {
                let g = -gamma * err / m2;
                ident.a[i] = x.transpose() * g;
                g * u
            }
            Some(r) => {
                // g = P phi with phi = (x, u), in blocks.
                let ga = id.paa[i] * x + id.pab[i] * u;
                let gb = id.pab[i].dot(x) + id.pbb[i] * u;
                let k = -err / m2;
                ident.a[i] = ga.transpose() * k;
                let beta = if id.paa[i].trace() + id.pbb[i] >= r.p_max {
                    T::zero()
                } else {
                    r.forgetting
                };
                ident.paa[i] = id.paa[i] * beta - ga * ga.transpose() / m2;
                ident.pab[i] = id.pab[i] * beta - ga * (gb / m2);
                ident.pbb[i] = id.pbb[i] * beta - gb * gb / m2;
                gb * k
            }
        };
        ident.b[i] = if id.b[i] <= b_min && db < T::zero() {
            T::zero()
        } else {
            db
        };
        ident
    }

    /// The projection `b_hat >= b_min`: a step that overshot the floor is put back.
    #[inline]
    pub fn constrain(&mut self, criterion: &Criterion<T>) {
        if let Criterion::Identifier { b_min, .. } = *criterion {
            for b in self.b.iter_mut() {
                if *b < b_min {
                    *b = b_min;
                }
            }
        }
    }

    /// The certainty-equivalence gains of region `i` for the reference model `(a_m, b_m)` of
    /// that region: the least-squares solution of (8) with the known shift rows,
    /// `F_i = (a_m,n - a_hat) / b_hat`, `K_i = b_m,n / b_hat` (`a_m,n`, `b_m,n`: the last rows).
    pub fn certainty_equivalence(
        &self,
        am: &SMatrix<T, N, N>,
        bm: &SVector<T, N>,
        i: usize,
    ) -> (RowSVector<T, N>, T) {
        let b = self.b[i];
        let am = am.row(N - 1).into_owned();
        ((am - self.a[i]) / b, bm[N - 1] / b)
    }
}
