//! Shared builders for the integration tests: the paper's settings (docs/specs/presets.md, "Everything
//! else"), a simulated plant (preset `eq43`) with its own RK4, and small helpers.
//!
//! Every test binary includes this module with `mod common;` and uses a subset of it.
#![allow(dead_code)]

use core::fmt::Debug;

use nalgebra::{RowSVector, SMatrix, SVector, Vector2, matrix, vector};
use pwlctl_core::block::Block;
use pwlctl_core::prelude::*;

/// `f64` constant into `T` (exact for `f64`, rounded for `f32`).
pub fn c<T: Real>(v: f64) -> T {
    nalgebra::convert::<f64, T>(v)
}

/// The paper's split `x1 <= 0.1` / `x1 > 0.1` (docs/specs/presets.md, "The two plant readings").
pub fn partition<T: Real>() -> Partition<T, 2, 2, 1> {
    Partition::threshold(0, c(0.1)).unwrap()
}

/// `A_m1 = [[0,1],[-10,-5]]`, `A_m2 = [[0,1],[-5,-5]]` (docs/specs/presets.md, eq. (47)).
pub fn am<T: Real>() -> [SMatrix<T, 2, 2>; 2] {
    [
        matrix![c(0.0), c(1.0); c(-10.0), c(-5.0)],
        matrix![c(0.0), c(1.0); c(-5.0), c(-5.0)],
    ]
}

/// `b_m = [0, 2]` for both regions (docs/specs/presets.md).
pub fn bm<T: Real>() -> [SVector<T, 2>; 2] {
    [vector![c(0.0), c(2.0)], vector![c(0.0), c(2.0)]]
}

/// The paper's reference model, region picked by `x_m` (docs/specs/presets.md).
pub fn ref_model<T: Real>() -> ReferenceModel<T, 2, 2, 1> {
    ReferenceModel::try_new(partition(), am(), bm(), RefRegionSource::ReferenceState).unwrap()
}

/// PI gains (49): `k_p^1 = [20, 1]`, `k_i^1 = [10, 1]`, `k_p^2 = [15, 3]`, `k_i^2 = [2, 2]`.
pub fn pi_gains<T: Real>() -> [PidGains<T, 2>; 2] {
    [
        PidGains::pi(matrix![c(20.0), c(1.0)], matrix![c(10.0), c(1.0)]),
        PidGains::pi(matrix![c(15.0), c(3.0)], matrix![c(2.0), c(2.0)]),
    ]
}

/// `P_m1 = [[3,1],[1,1]]`, `P_m2 = [[3,1],[1,2]]` (eq. (50)).
pub fn p_m<T: Real>() -> [SMatrix<T, 2, 2>; 2] {
    [
        matrix![c(3.0), c(1.0); c(1.0), c(1.0)],
        matrix![c(3.0), c(1.0); c(1.0), c(2.0)],
    ]
}

/// The presets' PID spec: the gains (49), no limits, shared integrator.
pub fn pid_spec<T: Real>() -> PidSpec<T, 2, 2> {
    PidSpec::new(pi_gains())
}

/// The presets' MRAC spec: R = 1, zero initial parameters, bounds [-1000, 1000].
pub fn mrac_spec<T: Real>() -> MracSpec<T, 2, 2> {
    MracSpec::new(p_m()).with_bounds(c(-1000.0), c(1000.0))
}

pub fn pid<T: Real>() -> Pid<T, 2, 2, 1> {
    Pid::try_new(ref_model(), pid_spec()).unwrap()
}

pub fn mrac<T: Real>() -> Mrac<T, 2, 2, 1> {
    Mrac::try_new(ref_model(), mrac_spec()).unwrap()
}

pub fn switch<T: Real>(spec: SwitchSpec<T>) -> Switch<T, 2, 2, 1> {
    Switch::try_new(ref_model(), pid_spec(), mrac_spec(), spec).unwrap()
}

/// A row vector `[a, b]`.
pub fn row<T: Real>(a: f64, b: f64) -> RowSVector<T, 2> {
    matrix![c(a), c(b)]
}

/// A column vector `[a, b]`.
pub fn col<T: Real>(a: f64, b: f64) -> SVector<T, 2> {
    vector![c(a), c(b)]
}

/// A bit-exact fingerprint of a controller's state (`Debug` prints every float exactly, NaN
/// included, which a derived `PartialEq` would not compare equal).
pub fn fingerprint<T, const N: usize, B>(ctl: &Sampled<T, N, B>) -> String
where
    T: Real,
    B: Block<T, N>,
    B::Cont: Debug,
    B::Disc: Debug,
{
    format!("{:?} | {:?} | {:?}", ctl.cont(), ctl.disc(), ctl.samples())
}

/// Plant `eq43` (docs/specs/presets.md): `A_1 = [[0,1],[-450,-3.654491662654333e-05]]`,
/// `A_2 = [[0,1],[-444,-3.558740789397014e-05]]`, `b = [0, 8]`, region 1 for `x1 <= 0.1`.
pub struct Eq43;

impl Eq43 {
    pub const A21: [f64; 2] = [-450.0, -444.0];
    pub const A22: [f64; 2] = [-3.654491662654333e-05, -3.558740789397014e-05];
    pub const B2: f64 = 8.0;

    /// `x' = A_i x + b u` with the region `i` of `x` itself (a true piecewise-linear plant).
    pub fn f(x: &Vector2<f64>, u: f64) -> Vector2<f64> {
        let i = usize::from(x[0] > 0.1);
        Vector2::new(
            x[1],
            Self::A21[i] * x[0] + Self::A22[i] * x[1] + Self::B2 * u,
        )
    }

    /// One classical RK4 step of `h` with `u` held (zero-order hold).
    pub fn rk4(x: &Vector2<f64>, u: f64, h: f64) -> Vector2<f64> {
        let k1 = Self::f(x, u);
        let k2 = Self::f(&(x + k1 * (h / 2.0)), u);
        let k3 = Self::f(&(x + k2 * (h / 2.0)), u);
        let k4 = Self::f(&(x + k3 * h), u);
        x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
    }
}

/// docs/specs/presets.md, Case 1: `r = +1` for `t <= 20`, `-1` after (the step acts from the sample
/// `t_k = 20.00` on; with `k` the sample index and dt = 0.01, `r = +1` for `k < 2000`).
pub fn case1_r(k: usize) -> f64 {
    if k < 2000 { 1.0 } else { -1.0 }
}

/// A small deterministic generator (xorshift64*, Vigna 2016) for seeded inputs.
pub struct XorShift(pub u64);

impl XorShift {
    pub fn next_u64(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// Uniform in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let unit = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * unit
    }
}
