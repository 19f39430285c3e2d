//! The MRAC's fused joint RK4 step (`Block::rk4_joint` as `Mrac` overrides it) against the
//! trait's default (the generic stage code: `joint_derivative` in every stage, the whole
//! `MracState` combined by `Continuous::axpy`), bit for bit: the plant state and every entry of
//! the continuous state (`x_m` and every parameter set, the idle ones included) after one step,
//! on random controllers and states, `f64` and `f32`, shared and per-region parameter sets,
//! with and without command limits (range, rate window, protection on and off), dead zone,
//! sigma-modification and projection bounds that bind, signed zeros, NaN and infinities in the
//! state, and step sizes that are zero, negative, subnormal, infinite or NaN.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::XorShift;
use nalgebra::{RowSVector, SMatrix, SVector};
use pwlctl_core::block::Block;
use pwlctl_core::limits::{CommandLimits, Limited, LimiterState};
use pwlctl_core::mrac::{MracDisc, MracEval, MracState};
use pwlctl_core::prelude::*;
use pwlctl_core::region::Region;
use pwlctl_core::shared::RegionState;

/// A block whose `rk4_joint` is the trait's default: every other method is `B`'s own.
struct Generic<B>(B);

impl<T: Real, const N: usize, B: Block<T, N>> Block<T, N> for Generic<B> {
    type Cont = B::Cont;
    type Disc = B::Disc;
    type Eval = B::Eval;
    fn initial(&self) -> (Self::Cont, Self::Disc) {
        self.0.initial()
    }
    fn sample(
        &self,
        cont: &mut Self::Cont,
        disc: &mut Self::Disc,
        dt: T,
        r: T,
        x: &SVector<T, N>,
    ) -> Result<(), StepError> {
        self.0.sample(cont, disc, dt, r, x)
    }
    fn eval(&self, cont: &Self::Cont, disc: &Self::Disc, r: T, x: &SVector<T, N>) -> Self::Eval {
        self.0.eval(cont, disc, r, x)
    }
    fn u(&self, eval: &Self::Eval) -> T {
        self.0.u(eval)
    }
    fn derivative(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Self::Cont {
        self.0.derivative(cont, disc, r, x, eval)
    }
    fn output(
        &self,
        cont: &Self::Cont,
        disc: &Self::Disc,
        r: T,
        x: &SVector<T, N>,
        eval: &Self::Eval,
    ) -> Output<T, N> {
        self.0.output(cont, disc, r, x, eval)
    }
    fn constrain(&self, cont: &mut Self::Cont) {
        self.0.constrain(cont)
    }
}

/// The scalars under test, with their bits. Every NaN has the same bits here: Rust does not
/// specify the sign and payload of a NaN an operation returns (RFC 3514, "Float semantics"; the
/// compiler may commute `a + b` of two NaNs), so what both computations must agree on is where
/// a NaN is, not which one.
trait Bits: Real {
    fn bits(self) -> u64;
    fn of(v: f64) -> Self;
}

impl Bits for f64 {
    fn bits(self) -> u64 {
        if self.is_nan() {
            u64::MAX
        } else {
            self.to_bits()
        }
    }
    fn of(v: f64) -> Self {
        v
    }
}

impl Bits for f32 {
    fn bits(self) -> u64 {
        if self.is_nan() {
            u64::MAX
        } else {
            u64::from(self.to_bits())
        }
    }
    fn of(v: f64) -> Self {
        v as f32
    }
}

/// Random values with the special ones a state can hold.
struct Gen(XorShift);

impl Gen {
    fn unit(&mut self) -> f64 {
        self.0.uniform(0.0, 1.0)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.0.next_u64() % n as u64) as usize
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        self.0.uniform(lo, hi)
    }
    /// Mostly moderate values, sometimes a signed zero, a huge value, an infinity or NaN
    /// (`special` is the chance of one of those).
    fn value(&mut self, scale: f64, special: f64) -> f64 {
        if self.unit() < special {
            [
                0.0,
                -0.0,
                1e300,
                -1e300,
                f64::INFINITY,
                -f64::INFINITY,
                f64::NAN,
            ][self.below(7)]
        } else {
            self.range(-scale, scale)
        }
    }
}

/// What a configuration turns on.
#[derive(Clone, Copy, Debug)]
struct Setting {
    shared: bool,
    limits: bool,
    rate: bool,
    protect: bool,
    dead_zone: bool,
    sigma: bool,
    bounds: bool,
    special: f64,
}

/// How often the checks saw each behaviour (so that the comparison is known to reach it).
#[derive(Default, Debug)]
struct Seen {
    limited: usize,
    dead: usize,
    on_bound: usize,
    cases: usize,
}

/// A random valid MRAC with `L` regions over `N` states for `s`.
fn controller<T: Bits, const N: usize, const L: usize>(
    g: &mut Gen,
    s: Setting,
) -> Mrac<T, N, L, 1> {
    let part = Partition::try_new([Region::<T, N, 1>::whole(); L], L).unwrap();
    // Upper-triangular with a negative diagonal: Hurwitz, its eigenvalues the diagonal.
    let a = core::array::from_fn(|_| {
        SMatrix::<T, N, N>::from_fn(|i, j| match i.cmp(&j) {
            core::cmp::Ordering::Equal => T::of(-g.range(0.5, 10.0)),
            core::cmp::Ordering::Less => T::of(g.range(-3.0, 3.0)),
            core::cmp::Ordering::Greater => T::zero(),
        })
    });
    let b = core::array::from_fn(|_| SVector::<T, N>::from_fn(|_, _| T::of(g.range(-3.0, 3.0))));
    let rm = ReferenceModel::try_new(part, a, b, RefRegionSource::ReferenceState).unwrap();
    // P = M M^T + I: symmetric (the same products for (i, j) and (j, i)) and positive definite.
    let p = core::array::from_fn(|_| {
        let m = SMatrix::<T, N, N>::from_fn(|_, _| T::of(g.range(-2.0, 2.0)));
        m * m.transpose() + SMatrix::identity()
    });
    let mut spec = MracSpec::new(p);
    spec.sharing = if s.shared {
        ParamSharing::Shared
    } else {
        ParamSharing::PerRegion
    };
    for i in 0..L {
        spec.gamma_f[i] = T::of(g.range(0.1, 20.0));
        spec.gamma_k[i] = T::of(g.range(0.1, 20.0));
    }
    if s.bounds {
        for j in 0..N {
            // Some entries unbounded on one side (the default's infinite bounds).
            let lo = if g.unit() < 0.2 {
                f64::NEG_INFINITY
            } else {
                g.range(-2.0, 0.0)
            };
            let hi = if g.unit() < 0.2 {
                f64::INFINITY
            } else {
                g.range(0.0, 2.0)
            };
            spec.f_min[j] = T::of(lo);
            spec.f_max[j] = T::of(hi);
        }
        spec.k_min = T::of(g.range(-2.0, 0.0));
        spec.k_max = T::of(g.range(0.0, 2.0));
    }
    // Initial parameters (validated inside the bounds): zero, inside the box.
    if s.sigma {
        spec.sigma = T::of(g.range(0.0, 3.0));
    }
    if s.dead_zone {
        spec.dead_zone = T::of(g.range(0.01, 2.0));
    }
    if s.limits {
        let lo = g.range(-5.0, 0.0);
        let mut l = CommandLimits::range(T::of(lo), T::of(lo + g.range(0.0, 6.0)));
        if s.rate {
            l = l.with_rate_limit(T::of(g.range(0.1, 50.0)));
        }
        spec.limits = l.with_protection(s.protect);
    } else if s.rate {
        spec.limits = CommandLimits::none()
            .with_rate_limit(T::of(g.range(0.1, 50.0)))
            .with_protection(s.protect);
    }
    Mrac::try_new(rm, spec).unwrap()
}

/// One random case: the override and the default from the same state, compared bit for bit.
fn case<T: Bits, const N: usize, const L: usize>(g: &mut Gen, s: Setting, seen: &mut Seen) {
    let ctl = controller::<T, N, L>(g, s);
    let spec = *ctl.law().spec();
    let sp = s.special;
    let mut cont: MracState<T, N, L> = ctl.initial().0;
    cont.xm = SVector::from_fn(|_, _| T::of(g.value(2.0, sp)));
    for m in 0..L {
        cont.params.f[m] = RowSVector::from_fn(|_, j| {
            // Often on a bound, so that the projection acts.
            match g.below(4) {
                0 => spec.f_min[j],
                1 => spec.f_max[j],
                _ => T::of(g.value(2.0, sp)),
            }
        });
        cont.params.k[m] = match g.below(4) {
            0 => spec.k_min,
            1 => spec.k_max,
            _ => T::of(g.value(2.0, sp)),
        };
    }
    let x = SVector::<T, N>::from_fn(|_, _| T::of(g.value(2.0, sp)));
    // Near x_m now and then, so that a dead zone binds.
    let x = if g.unit() < 0.3 {
        cont.xm + SVector::from_fn(|_, _| T::of(g.range(-0.05, 0.05)))
    } else {
        x
    };
    let r = T::of(g.value(2.0, sp / 2.0));
    let (lo, hi) = (g.range(-4.0, 0.5), g.range(-0.5, 4.0));
    let disc = MracDisc {
        regions: RegionState {
            region: g.below(L),
            ref_region: g.below(L),
            started: true,
        },
        limiter: LimiterState {
            lo: T::of(lo.min(hi)),
            hi: T::of(lo.max(hi)),
            last: None,
        },
    };
    let h = T::of(match g.below(40) {
        0 => 0.0,
        1 => -0.0,
        2 => -0.01,
        3 => f64::INFINITY,
        4 => f64::NAN,
        5 => 1e-310,
        6 => 1e3,
        _ => g.range(1e-4, 0.2),
    });
    // A plant in the step's frozen region: x' = A x + b u + c.
    let ap = SMatrix::<T, N, N>::from_fn(|_, _| T::of(g.range(-10.0, 10.0)));
    let bp = SVector::<T, N>::from_fn(|_, _| T::of(g.range(-10.0, 10.0)));
    let cp = SVector::<T, N>::from_fn(|_, _| T::of(g.range(-1.0, 1.0)));
    let plant = |x: &SVector<T, N>, u: T| ap * x + bp * u + cp;

    let ev: MracEval<T, N> = ctl.eval(&cont, &disc, r, &x);
    let set = ctl.law().set(disc.regions.region);
    seen.cases += 1;
    seen.limited += usize::from(ev.limited != Limited::No);
    seen.dead += usize::from(spec.dead_zone > T::zero() && ev.e.norm() <= spec.dead_zone);
    let live = &cont.params.f[set];
    seen.on_bound += usize::from(
        (0..N).any(|j| live[j] == spec.f_min[j] || live[j] == spec.f_max[j])
            || cont.params.k[set] == spec.k_min
            || cont.params.k[set] == spec.k_max,
    );

    let (mut c1, mut x1) = (cont, x);
    ctl.rk4_joint(&mut c1, &disc, &ev, r, &mut x1, h, plant);
    let (mut c2, mut x2) = (cont, x);
    Generic(ctl).rk4_joint(&mut c2, &disc, &ev, r, &mut x2, h, plant);
    let bits = |c: &MracState<T, N, L>, x: &SVector<T, N>| -> Vec<u64> {
        let mut v: Vec<u64> = x.iter().chain(c.xm.iter()).map(|e| e.bits()).collect();
        for m in 0..L {
            v.extend(c.params.f[m].iter().map(|e| e.bits()));
            v.push(c.params.k[m].bits());
        }
        v
    };
    assert_eq!(
        bits(&c1, &x1),
        bits(&c2, &x2),
        "{s:?}, h = {h:?}, set {set}, disc {disc:?}\nfused:   {c1:?} {x1:?}\ndefault: {c2:?} {x2:?}"
    );
}

fn settings() -> Vec<Setting> {
    let mut v = Vec::new();
    for bits in 0u32..128 {
        let on = |k: u32| bits & (1 << k) != 0;
        v.push(Setting {
            shared: on(0),
            limits: on(1),
            rate: on(2),
            protect: on(3),
            dead_zone: on(4),
            sigma: on(5),
            bounds: on(6),
            special: 0.0,
        });
    }
    // Special values in the state, with everything on and everything off.
    for (all, shared) in [(true, false), (true, true), (false, false), (false, true)] {
        v.push(Setting {
            shared,
            limits: all,
            rate: all,
            protect: all,
            dead_zone: all,
            sigma: all,
            bounds: all,
            special: 0.15,
        });
    }
    v
}

fn run<T: Bits, const N: usize, const L: usize>(seed: u64, per_setting: usize) -> Seen {
    let mut g = Gen(XorShift(seed));
    let mut seen = Seen::default();
    for s in settings() {
        for _ in 0..per_setting {
            case::<T, N, L>(&mut g, s, &mut seen);
        }
    }
    seen
}

/// The comparison reached the limits, the dead zone and the projection bounds in a fair share
/// of the cases (the counts are properties of the generator, not of the code under test).
fn reached(seen: &Seen) {
    assert!(seen.limited * 10 > seen.cases, "{seen:?}");
    assert!(seen.dead * 100 > seen.cases, "{seen:?}");
    assert!(seen.on_bound * 4 > seen.cases, "{seen:?}");
}

#[test]
fn fused_step_is_the_default_f64() {
    reached(&run::<f64, 2, 2>(1, 60));
    reached(&run::<f64, 3, 3>(2, 30));
    reached(&run::<f64, 1, 1>(3, 30));
    reached(&run::<f64, 2, 4>(4, 30));
}

#[test]
fn fused_step_is_the_default_f32() {
    reached(&run::<f32, 2, 2>(5, 60));
    reached(&run::<f32, 3, 3>(6, 30));
    reached(&run::<f32, 2, 4>(7, 30));
}

/// In a closed loop over many steps (the state the fused step produced fed back, the
/// constraint applied as the solver does), `eq43`'s plant under the presets' MRAC with limits
/// and a rate limit: the two stay bit-identical for 4,000 steps.
#[test]
fn fused_step_is_the_default_in_closed_loop() {
    let mut spec = common::mrac_spec::<f64>();
    spec.limits = CommandLimits::range(-3.0, 3.0).with_rate_limit(40.0);
    spec.sigma = 0.01;
    let ctl = Mrac::try_new(common::ref_model(), spec).unwrap();
    let generic = Generic(ctl);
    let (mut c1, mut d1) = ctl.initial();
    let (mut c2, mut d2) = generic.initial();
    let (mut x1, mut x2) = (SVector::<f64, 2>::zeros(), SVector::<f64, 2>::zeros());
    let plant = |x: &SVector<f64, 2>, u: f64| common::Eq43::f(x, u);
    let h = 0.01;
    let mut limited = 0;
    for k in 0..4000 {
        let r = common::case1_r(k);
        ctl.sample(&mut c1, &mut d1, h, r, &x1).unwrap();
        generic.sample(&mut c2, &mut d2, h, r, &x2).unwrap();
        let (e1, e2) = (ctl.eval(&c1, &d1, r, &x1), generic.eval(&c2, &d2, r, &x2));
        limited += usize::from(e1.limited != Limited::No);
        ctl.rk4_joint(&mut c1, &d1, &e1, r, &mut x1, h, plant);
        generic.rk4_joint(&mut c2, &d2, &e2, r, &mut x2, h, plant);
        ctl.constrain(&mut c1);
        generic.constrain(&mut c2);
        assert_eq!(
            format!("{c1:?} {x1:?}"),
            format!("{c2:?} {x2:?}"),
            "step {k}"
        );
    }
    assert!(limited > 10, "the limits acted at {limited} samples");
}

/// The fused step first integrates without projection and keeps that result only when the
/// parameters of every stage state lie strictly inside their bounds. Here the first state is
/// inside (`F = 0`, `K = 0` in `[-0.05, 0.05]`) and a later stage state is on or beyond a bound
/// (checked below from the first stage's derivative: it carries a parameter past 0.05 at
/// `h/2` for the larger errors), so the step is
/// taken again with projection; it must still have the default's bits (without the second
/// pass the second stage's derivative of that entry would not be zeroed, and the bits differ).
#[test]
fn fused_step_redone_when_a_stage_reaches_a_bound() {
    let spec = common::mrac_spec::<f64>().with_bounds(-0.05, 0.05);
    let ctl = Mrac::try_new(common::ref_model(), spec).unwrap();
    let generic = Generic(ctl);
    let plant = |x: &SVector<f64, 2>, u: f64| common::Eq43::f(x, u);
    let (h, r) = (0.05, 1.0);
    let mut crossed = 0;
    for scale in [0.01, 0.1, 1.0, 10.0, 100.0] {
        let (mut c1, mut d1) = ctl.initial();
        let x0 = SVector::<f64, 2>::new(-scale, 0.3 * scale);
        ctl.sample(&mut c1, &mut d1, h, r, &x0).unwrap();
        let (mut c2, d2) = (c1, d1);
        let ev = ctl.eval(&c1, &d1, r, &x0);
        // The second stage's parameters `p + h/2 k1`, from the first stage's derivative.
        let k1 = ctl.derivative(&c1, &d1, r, &x0, &ev);
        let set = ctl.law().set(d1.regions.region);
        let f2 = c1.params.f[set] + k1.params.f[set] * (h / 2.0);
        let k2 = c1.params.k[set] + h / 2.0 * k1.params.k[set];
        crossed += usize::from(f2.iter().chain([&k2]).any(|v| v.abs() >= 0.05));
        let (mut x1, mut x2) = (x0, x0);
        ctl.rk4_joint(&mut c1, &d1, &ev, r, &mut x1, h, plant);
        generic.rk4_joint(&mut c2, &d2, &ev, r, &mut x2, h, plant);
        assert_eq!(
            format!("{c1:?} {x1:?}"),
            format!("{c2:?} {x2:?}"),
            "scale {scale}"
        );
    }
    // The generator's property, not the code's: some stage states did reach a bound.
    assert!(crossed >= 2, "{crossed} cases reached a bound");
}

/// The unprojected first pass at the edges of the projection's definition (`project` zeroes
/// an outward derivative of an entry `>= hi` or `<= lo`, so "strictly inside" must be strict
/// in the same comparisons): bounds `lo == hi` (`0`, `-0`, `[-0, +0]`, `0.3`), one-sided and
/// infinite bounds, tiny boxes; every moving parameter exactly on a bound, one ulp inside it,
/// beyond it, `+0`, `-0`, NaN and both infinities; step sizes positive, zero, `-0`, negative,
/// NaN, infinite and subnormal; with and without sigma-modification, a dead zone and command
/// limits (`FULL` true and false). Every case is compared bit for bit with the trait's default
/// (NaN as one value, see [`Bits`]), the idle set included.
#[test]
fn fused_step_is_the_default_at_the_bounds_edges() {
    let inf = f64::INFINITY;
    let boxes = [
        (0.0, 0.0),
        (-0.0, -0.0),
        (-0.0, 0.0),
        (0.3, 0.3),
        (-inf, inf),
        (-inf, 0.0),
        (-0.0, inf),
        (-1.0, 1.0),
        (-1e-300, 1e-300),
    ];
    let up = |v: f64| {
        if v.is_finite() {
            v + v.abs().max(1e-300) * 1e-15
        } else {
            v
        }
    };
    let down = |v: f64| {
        if v.is_finite() {
            v - v.abs().max(1e-300) * 1e-15
        } else {
            v
        }
    };
    let steps = [0.05, 0.0, -0.0, -0.05, f64::NAN, inf, 1e-310];
    let plant = |x: &SVector<f64, 2>, u: f64| common::Eq43::f(x, u);
    let (mut cases, mut inside, mut edge, mut redone) = (0usize, 0usize, 0usize, 0usize);
    for (variant, &(lo, hi)) in (0..3).flat_map(|v| boxes.iter().map(move |b| (v, b))) {
        let mut spec = common::mrac_spec::<f64>().with_bounds(lo, hi);
        spec.f0 = [RowSVector::from_element(lo.max(-1.0).min(hi)); 2];
        spec.k0 = [lo.max(-1.0).min(hi); 2];
        match variant {
            1 => spec.sigma = 0.7,
            2 => {
                spec.dead_zone = 0.05;
                spec.limits = CommandLimits::range(-2.0, 2.0);
            }
            _ => {}
        }
        let ctl = Mrac::try_new(common::ref_model(), spec).unwrap();
        // The values a moving parameter takes: on, inside by about one ulp and beyond each
        // bound, the signed zeros, NaN and the infinities.
        let values = [
            lo,
            hi,
            up(lo),
            down(hi),
            down(lo),
            up(hi),
            0.0,
            -0.0,
            f64::NAN,
            inf,
            -inf,
            0.25,
            -0.25,
            0.999,
            -0.999,
        ];
        for (n, &h) in steps.iter().enumerate() {
            for (a, &f0) in values.iter().enumerate() {
                for (b, &k) in values.iter().enumerate() {
                    let f1 = values[(a + b + n) % values.len()];
                    let (mut cont, mut disc) = ctl.initial();
                    // Errors of both signs and sizes, so that the laws push both ways.
                    let scale = [0.01, 1.0, 100.0, -0.01, -1.0, -100.0][(a + 2 * b + n) % 6];
                    let x = SVector::<f64, 2>::new(-scale, 0.3 * scale);
                    ctl.sample(&mut cont, &mut disc, 0.05, 1.0, &x).unwrap();
                    let set = ctl.law().set(disc.regions.region);
                    cont.params.f[set] = RowSVector::from_row_slice(&[f0, f1]);
                    cont.params.k[set] = k;
                    // The idle set: a signed zero, so that its one `+ 0` shows.
                    cont.params.f[1 - set] = RowSVector::from_element(-0.0);
                    cont.params.k[1 - set] = -0.0;
                    let strictly = [f0, f1, k].iter().all(|&v| v > lo && v < hi);
                    inside += usize::from(strictly);
                    edge += usize::from([f0, f1, k].iter().any(|&v| v <= lo || v >= hi));
                    let ev = ctl.eval(&cont, &disc, 1.0, &x);
                    // A first state strictly inside whose second stage state is not (from the
                    // first stage's derivative, `p + h/2 k1`): the first pass is redone.
                    let k1 = ctl.derivative(&cont, &disc, 1.0, &x, &ev).params;
                    let p2 = cont.params.f[set] + k1.f[set] * (h / 2.0);
                    let k2 = cont.params.k[set] + h / 2.0 * k1.k[set];
                    let left = p2.iter().chain([&k2]).any(|&v| v <= lo || v >= hi);
                    redone += usize::from(strictly && left);
                    let (mut c1, mut x1) = (cont, x);
                    ctl.rk4_joint(&mut c1, &disc, &ev, 1.0, &mut x1, h, plant);
                    let (mut c2, mut x2) = (cont, x);
                    Generic(ctl).rk4_joint(&mut c2, &disc, &ev, 1.0, &mut x2, h, plant);
                    let bits = |c: &MracState<f64, 2, 2>, x: &SVector<f64, 2>| -> Vec<u64> {
                        let mut v: Vec<u64> =
                            x.iter().chain(c.xm.iter()).map(|e| e.bits()).collect();
                        for m in 0..2 {
                            v.extend(c.params.f[m].iter().map(|e| e.bits()));
                            v.push(c.params.k[m].bits());
                        }
                        v
                    };
                    assert_eq!(
                        bits(&c1, &x1),
                        bits(&c2, &x2),
                        "box [{lo:?}, {hi:?}] variant {variant} h {h:?} f [{f0:?}, {f1:?}] k {k:?}\n\
                         fused:   {c1:?} {x1:?}\ndefault: {c2:?} {x2:?}"
                    );
                    cases += 1;
                }
            }
        }
    }
    // The generator's properties, not the code's: both passes were reached.
    assert!(inside > cases / 50, "{inside} of {cases} strictly inside");
    assert!(redone > inside / 10, "{redone} of {inside} redone");
    assert!(edge > cases / 4, "{edge} of {cases} on or beyond a bound");
}
