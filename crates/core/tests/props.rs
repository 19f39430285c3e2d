//! Property tests (proptest) of invariants: projection keeps `F`, `K` in their box, the PID
//! output stays within its limits and its integrator bounded under saturation, no step returns
//! NaN for finite inputs, sampled RK4 of the reference model matches the analytic solution, and
//! the Lyapunov function (28) of the ideal laws is non-increasing on a matched plant.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{mrac_spec, p_m, pid_spec, ref_model};
use nalgebra::{Matrix1, Matrix2, RowVector2, SVector, Vector1, Vector2};
use proptest::prelude::*;
use pwlctl_core::block::Block;
use pwlctl_core::mrac::{MracCont, MracState};
use pwlctl_core::prelude::*;
use pwlctl_core::shared::RegionState;

/// Inputs `(r, x1, x2)` of reasonable magnitude: `|r|, |x_i| <= 1e3`.
fn inputs(len: std::ops::Range<usize>) -> impl Strategy<Value = Vec<(f64, f64, f64)>> {
    proptest::collection::vec((-1e3f64..1e3, -1e3f64..1e3, -1e3f64..1e3), len)
}

fn method() -> impl Strategy<Value = Method> {
    prop_oneof![Just(Method::Euler), Just(Method::Rk4)]
}

/// Per-entry bounds `[lo, lo + width]` with `lo in [-5, 0]`, `width in [0, 5]`, and an initial
/// value at fraction `frac` of the box.
fn bounded() -> impl Strategy<Value = (f64, f64, f64)> {
    (-5.0f64..0.0, 0.0f64..5.0, 0.0f64..=1.0)
}

/// An MRAC spec with arbitrary boxes for `F` (per entry) and `K`, initial values inside, and
/// arbitrary positive gains and leakage.
fn boxed_spec<T: Real>(
    f_box: [(f64, f64, f64); 2],
    k_box: (f64, f64, f64),
    gains: (f64, f64, f64),
) -> MracSpec<T, 2, 2> {
    let cv = common::c::<T>;
    let mut s = MracSpec::new(p_m());
    for (j, (lo, w, fr)) in f_box.iter().enumerate() {
        s.f_min[j] = cv(*lo);
        s.f_max[j] = cv(lo + w);
        for f in s.f0.iter_mut() {
            // Round inside the box also in f32.
            f[j] = cv(lo + w * fr).max(s.f_min[j]).min(s.f_max[j]);
        }
    }
    let (lo, w, fr) = k_box;
    s.k_min = cv(lo);
    s.k_max = cv(lo + w);
    s.k0 = [cv(lo + w * fr).max(s.k_min).min(s.k_max); 2];
    s.gamma_f = [cv(gains.0); 2];
    s.gamma_k = [cv(gains.1); 2];
    s.sigma = cv(gains.2);
    s
}

fn in_box<T: Real>(p: &MracCont<T, 2, 2>, s: &MracSpec<T, 2, 2>) -> bool {
    p.f.iter()
        .all(|f| (0..2).all(|j| f[j] >= s.f_min[j] && f[j] <= s.f_max[j]))
        && p.k.iter().all(|k| *k >= s.k_min && *k <= s.k_max)
}

/// A single-region, 2-state PID with the same gains everywhere, for the saturation properties.
fn single_pid(
    kp: [f64; 2],
    ki: [f64; 2],
    lo: f64,
    hi: f64,
    aw: AntiWindup<f64>,
) -> Pid<f64, 2, 1, 1> {
    let rm = ReferenceModel::try_new(
        Partition::<f64, 2, 1, 1>::single(),
        [Matrix2::new(0.0, 1.0, -10.0, -5.0)],
        [Vector2::new(0.0, 2.0)],
        RefRegionSource::ReferenceState,
    )
    .unwrap();
    let mut s = PidSpec::new([PidGains::pi(
        RowVector2::new(kp[0], kp[1]),
        RowVector2::new(ki[0], ki[1]),
    )]);
    s.u_min = lo;
    s.u_max = hi;
    s.anti_windup = aw;
    Pid::try_new(rm, s).unwrap()
}

fn all_finite<T: Real, const N: usize>(o: &Output<T, N>) -> bool {
    [
        o.u,
        o.u_p,
        o.u_i,
        o.u_d,
        o.u_pid_unsat,
        o.u_pid_sat,
        o.u_mrac,
    ]
    .iter()
    .all(|v| v.is_finite())
        && o.e.iter().all(|v| v.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// Projection + clamping keep every entry of every `F_i`, `K_i` within its bounds after
    /// every sampled step, for the MRAC controller and the switch.
    #[test]
    fn projection_keeps_parameters_in_bounds(
        f_box in [bounded(), bounded()], k_box in bounded(),
        gains in (0.1f64..100.0, 0.1f64..100.0, 0.0f64..1.0),
        seq in inputs(1..40), dt in 1e-3f64..0.05, m in method(),
    ) {
        let spec = boxed_spec::<f64>(f_box, k_box, gains);
        let mut mrac = Sampled::new(Mrac::try_new(ref_model(), spec).unwrap(), m);
        let sw = Switch::try_new(ref_model(), pid_spec(), spec, SwitchSpec::paper()).unwrap();
        let mut sw = Sampled::new(sw, m);
        for (r, x1, x2) in seq {
            let x = Vector2::new(x1, x2);
            mrac.step(r, &x, dt).unwrap();
            sw.step(r, &x, dt).unwrap();
            prop_assert!(in_box(&mrac.cont().params, &spec), "{:?}", mrac.cont().params);
            prop_assert!(in_box(&sw.cont().mrac, &spec), "{:?}", sw.cont().mrac);
        }
    }

    #[test]
    fn projection_keeps_parameters_in_bounds_f32(
        f_box in [bounded(), bounded()], k_box in bounded(),
        gains in (0.1f64..100.0, 0.1f64..100.0, 0.0f64..1.0),
        seq in inputs(1..40), dt in 1e-3f32..0.05, m in method(),
    ) {
        let spec = boxed_spec::<f32>(f_box, k_box, gains);
        let mut mrac = Sampled::new(Mrac::try_new(ref_model(), spec).unwrap(), m);
        for (r, x1, x2) in seq {
            let x = Vector2::new(x1 as f32, x2 as f32);
            mrac.step(r as f32, &x, dt).unwrap();
            prop_assert!(in_box(&mrac.cont().params, &spec), "{:?}", mrac.cont().params);
        }
    }

    /// `u_min <= u <= u_max` at every sample, for arbitrary gains, limits, anti-windup and
    /// inputs; `u` is the clamp of the unsaturated output.
    #[test]
    fn pid_output_respects_its_limits(
        kp in [-50.0f64..50.0, -50.0f64..50.0], ki in [-50.0f64..50.0, -50.0f64..50.0],
        lo in -100.0f64..0.0, width in 0.0f64..200.0, tt in 0.01f64..10.0, aw in 0usize..3,
        seq in inputs(1..60), dt in 1e-3f64..0.05, m in method(),
    ) {
        let hi = lo + width;
        let aw = [
            AntiWindup::None,
            AntiWindup::Clamping,
            AntiWindup::BackCalculation { tracking_time: tt },
        ][aw];
        let mut ctl = Sampled::new(single_pid(kp, ki, lo, hi, aw), m);
        for (r, x1, x2) in seq {
            let o = ctl.step(r, &Vector2::new(x1, x2), dt).unwrap();
            prop_assert!(o.u >= lo && o.u <= hi, "u = {} not in [{lo}, {hi}]", o.u);
            prop_assert!((o.u - o.u_pid_unsat.clamp(lo, hi)).abs() <= 1e-12 * (1.0 + o.u.abs()));
        }
    }

    #[test]
    fn pid_output_respects_its_limits_f32(
        lo in -100.0f32..0.0, width in 0.0f32..200.0,
        seq in inputs(1..60), dt in 1e-3f32..0.05,
    ) {
        let hi = lo + width;
        let mut spec = pid_spec::<f32>();
        spec.u_min = lo;
        spec.u_max = hi;
        let mut ctl = Sampled::new(Pid::try_new(ref_model(), spec).unwrap(), Method::Rk4);
        for (r, x1, x2) in seq {
            let o = ctl.step(r as f32, &Vector2::new(x1 as f32, x2 as f32), dt).unwrap();
            prop_assert!(o.u >= lo && o.u <= hi);
        }
    }

    /// Clamping under a constant error `e = -x` (r = 0 keeps x_m = 0): while the integrator
    /// runs, `u_i` moves by `dt k_i e` per sample and stops once `u_p + u_i` crosses the limit
    /// it is pushed towards, so `|u_i| <= max(|u_min|, |u_max|) + |u_p| + dt |k_i e|`.
    #[test]
    fn clamping_keeps_the_integrator_bounded(
        kp in [-50.0f64..50.0, -50.0f64..50.0], ki in [-50.0f64..50.0, -50.0f64..50.0],
        lo in -100.0f64..-0.1, hi in 0.1f64..100.0,
        x in [-10.0f64..10.0, -10.0f64..10.0], dt in 1e-3f64..0.05, m in method(),
    ) {
        let mut ctl = Sampled::new(single_pid(kp, ki, lo, hi, AntiWindup::Clamping), m);
        let kie = -(ki[0] * x[0] + ki[1] * x[1]);
        for _ in 0..300 {
            let o = ctl.step(0.0, &Vector2::new(x[0], x[1]), dt).unwrap();
            let bound = lo.abs().max(hi) + o.u_p.abs() + dt * kie.abs();
            prop_assert!(o.u_i.abs() <= bound * (1.0 + 1e-9), "u_i = {} > {bound}", o.u_i);
        }
    }

    /// Back-calculation under a constant error: in saturation `u_i` contracts by `1 - dt/T_t`
    /// per sample towards `u_lim - u_p + T_t k_i e`, so with `T_t >= dt`
    /// `|u_i| <= max(|u_min|, |u_max|) + |u_p| + (T_t + dt) |k_i e|`.
    #[test]
    fn back_calculation_keeps_the_integrator_bounded(
        kp in [-50.0f64..50.0, -50.0f64..50.0], ki in [-50.0f64..50.0, -50.0f64..50.0],
        lo in -100.0f64..-0.1, hi in 0.1f64..100.0, tt_over_dt in 1.0f64..100.0,
        x in [-10.0f64..10.0, -10.0f64..10.0], dt in 1e-3f64..0.05, m in method(),
    ) {
        let tt = tt_over_dt * dt;
        let aw = AntiWindup::BackCalculation { tracking_time: tt };
        let mut ctl = Sampled::new(single_pid(kp, ki, lo, hi, aw), m);
        let kie = -(ki[0] * x[0] + ki[1] * x[1]);
        for _ in 0..300 {
            let o = ctl.step(0.0, &Vector2::new(x[0], x[1]), dt).unwrap();
            let bound = lo.abs().max(hi) + o.u_p.abs() + (tt + dt) * kie.abs();
            prop_assert!(o.u_i.abs() <= bound * (1.0 + 1e-9), "u_i = {} > {bound}", o.u_i);
        }
    }

    /// No step of the presets' PID, MRAC or switch returns an error or a non-finite value for
    /// finite inputs with `|x|, |r| <= 1e3`.
    #[test]
    fn no_nan_for_finite_inputs(seq in inputs(1..60), dt in 1e-3f64..0.02, m in method()) {
        let mut pid = Sampled::new(Pid::try_new(ref_model(), pid_spec()).unwrap(), m);
        let mut mrac = Sampled::new(Mrac::try_new(ref_model(), mrac_spec()).unwrap(), m);
        let mk = |s| Switch::try_new(ref_model(), pid_spec(), mrac_spec(), s).unwrap();
        let mut paper = Sampled::new(mk(SwitchSpec::paper()), m);
        let mut resid = Sampled::new(mk(SwitchSpec::residual()), m);
        for (r, x1, x2) in seq {
            let x = Vector2::new(x1, x2);
            prop_assert!(all_finite(&pid.step(r, &x, dt).unwrap()));
            prop_assert!(all_finite(&mrac.step(r, &x, dt).unwrap()));
            prop_assert!(all_finite(&paper.step(r, &x, dt).unwrap()));
            prop_assert!(all_finite(&resid.step(r, &x, dt).unwrap()));
        }
    }

    #[test]
    fn no_nan_for_finite_inputs_f32(seq in inputs(1..60), dt in 1e-3f32..0.02, m in method()) {
        let mut pid = Sampled::new(Pid::try_new(ref_model(), pid_spec()).unwrap(), m);
        let mut mrac = Sampled::new(Mrac::try_new(ref_model(), mrac_spec()).unwrap(), m);
        let sw = Switch::try_new(ref_model(), pid_spec(), mrac_spec(), SwitchSpec::paper());
        let mut sw = Sampled::new(sw.unwrap(), m);
        for (r, x1, x2) in seq {
            let (r, x) = (r as f32, Vector2::new(x1 as f32, x2 as f32));
            prop_assert!(all_finite(&pid.step(r, &x, dt).unwrap()));
            prop_assert!(all_finite(&mrac.step(r, &x, dt).unwrap()));
            prop_assert!(all_finite(&sw.step(r, &x, dt).unwrap()));
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Sampled RK4 of the reference model alone, `x_m' = -a x_m + b r`, against
    /// `x_m(t) = (b r / a)(1 - e^{-a t})` over three time constants. With `q = a h` the global
    /// error is at most `q^4 |b r| / (120 e a) <= 1e-8 * 50 / (326 * 0.5) = 3e-9` for
    /// `q <= 0.01`, `|b r| <= 50`, `a >= 0.5`.
    #[test]
    fn rk4_reference_model_matches_analytic(
        a in 0.5f64..20.0, q in 1e-3f64..0.01, b in -5.0f64..5.0, r in -10.0f64..10.0,
    ) {
        let h = q / a;
        let rm = ReferenceModel::try_new(
            Partition::<f64, 1, 1, 1>::single(),
            [Matrix1::new(-a)],
            [Vector1::new(b)],
            RefRegionSource::ReferenceState,
        )
        .unwrap();
        let gains = [PidGains::pi(Matrix1::zeros(), Matrix1::zeros())];
        let mut ctl = Sampled::new(Pid::try_new(rm, PidSpec::new(gains)).unwrap(), Method::Rk4);
        let n = (3.0 / q).ceil() as usize;
        for k in 1..=n {
            ctl.step(r, &Vector1::new(0.0), h).unwrap();
            let t = k as f64 * h;
            let exact = b * r / a * (1.0 - (-a * t).exp());
            let got = ctl.cont().xm[0];
            prop_assert!((got - exact).abs() <= 1e-8, "t = {t}: {got} vs {exact}");
        }
    }

    /// Lyapunov function (28) on a matched plant (8): `A = A_m1 - b F_0`, `b = b_m / K_0` with
    /// `b = [0, b2]`, `K_0 = 2 / b2 > 0`. With `e = x_m - x`, `F~ = F_0 - F`, `K~ = K_0 - K`,
    /// `V = e^T P e + (F~ F~^T / R_1 + K~^2 / R_2) / K_0` and the laws' `F'`, `K'` (read from
    /// `Block::derivative`), `V' = 2 e^T P e' - 2 (F~ F'^T / R_1 + K~ K' / R_2) / K_0` must equal
    /// `-e^T Q e` with `Q = -(A_m1^T P + P A_m1) = [[20, 12], [12, 8]]` (positive definite).
    #[test]
    fn lyapunov_function_is_non_increasing_on_a_matched_plant(
        b2 in 0.5f64..10.0, f_0 in [-50.0f64..50.0, -50.0f64..50.0],
        f in [-50.0f64..50.0, -50.0f64..50.0], k in -5.0f64..5.0,
        xm in [-1.0f64..1.0, -1.0f64..1.0], x in [-1.0f64..1.0, -1.0f64..1.0], r in -2.0f64..2.0,
        g in (0.1f64..10.0, 0.1f64..10.0),
    ) {
        let mut spec = MracSpec::new(p_m());
        spec.gamma_f = [g.0; 2];
        spec.gamma_k = [g.1; 2];
        let m = Mrac::try_new(ref_model(), spec).unwrap();
        let st = MracState {
            xm: Vector2::new(xm[0], xm[1]),
            params: MracCont { f: [RowVector2::new(f[0], f[1]); 2], k: [k; 2] },
        };
        // Plant and reference model in region 1 (the matching holds region by region).
        let disc = pwlctl_core::mrac::MracDisc::in_regions(RegionState { region: 0, ref_region: 0, started: true });
        let x = Vector2::new(x[0], x[1]);
        let out = m.output(&st, &disc, r, &x, &m.eval(&st, &disc, r, &x));
        let d = m.derivative(&st, &disc, r, &x, &m.eval(&st, &disc, r, &x));
        let (am, p) = (common::am::<f64>()[0], p_m::<f64>()[0]);
        let b = Vector2::new(0.0, b2);
        let k0 = 2.0 / b2;
        let f0 = RowVector2::new(f_0[0], f_0[1]);
        let a = am - b * f0;
        let x_dot = a * x + b * out.u;
        let e: SVector<f64, 2> = st.xm - x;
        let e_dot = d.xm - x_dot;
        let ft = f0 - st.params.f[0];
        let kt = k0 - k;
        let v_dot = 2.0 * (e.transpose() * p * e_dot)[0]
            - 2.0 * ((ft * d.params.f[0].transpose())[0] / g.0 + kt * d.params.k[0] / g.1) / k0;
        let q = Matrix2::new(20.0, 12.0, 12.0, 8.0);
        let expect = -(e.transpose() * q * e)[0];
        let scale = 1.0 + (e.norm() * (e_dot.norm() + 1.0)) * 1e3;
        prop_assert!(v_dot <= 1e-10 * scale, "V' = {v_dot} > 0");
        prop_assert!((v_dot - expect).abs() <= 1e-10 * scale, "V' = {v_dot}, -e'Qe = {expect}");
    }
}
