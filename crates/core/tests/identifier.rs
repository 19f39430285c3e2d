//! Tests of the identifier criterion of the switch (docs/specs/switching.md, "Criterion `identifier`"):
//! the series-parallel identifier's derivative and its `b_min` projection by hand, the
//! recursive-least-squares variant with its covariance bound, the certainty-equivalence gains
//! of the matching conditions (8) and their installation at the hand-over, the hand-over rules
//! with the identifier's defaults (`T_min = 0.05 s`, `T_hold = 0.5 s`, `T_blend = 0.5 s`), a
//! property test of the residual criterion's bumpless hand-over, and the validation of the
//! identifier's settings.
//!
//! Settings are the presets' (docs/specs/presets.md, `common`) unless a test says otherwise: reference
//! model `A_m1 = [[0,1],[-10,-5]]`, `A_m2 = [[0,1],[-5,-5]]`, `b_m = [0, 2]`, region 1 for
//! `x1 <= 0.1`, PI gains (49), MRAC with `R = 1` and the box `[-1000, 1000]`. Region indices
//! count from 0 in the code and from 1 in the prose.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use approx::assert_abs_diff_eq;
use common::{XorShift, c, col, mrac_spec, pid_spec, ref_model, row};
use nalgebra::{Matrix2, RowVector2, Vector2, matrix};
use proptest::prelude::*;
use pwlctl_core::block::{Block, Continuous};
use pwlctl_core::pid::PidParts;
use pwlctl_core::prelude::*;
use pwlctl_core::shared::RegionState;
use pwlctl_core::switch::{Criterion, Rls, SwitchCont, SwitchDisc, SwitchEval};

/// Tolerance for `f64` values computed with a handful of operations (the hand values below
/// are exact in binary, so the results are too; the tolerance only guards the order of
/// summation).
const TOL: f64 = 1e-12;
/// The same for `f32`: a few rounding units (`2^-23 ~ 1.2e-7`) of the largest value (64).
const TOL32: f32 = 1e-4;
/// Sample period (s), docs/specs/presets.md.
const DT: f64 = 0.01;
/// Tolerance on the blend weight `l = (t_k - t_sw) / T_blend`: the sample times are sums of
/// `0.01` (rounding ~1e-16 per addition), divided by 0.5.
const BLEND_TOL: f64 = 1e-12;

const P: Stage = Stage::Pid;
const M: Stage = Stage::Mrac;

/// The switch with the presets' PID and MRAC and this switch spec.
fn switch<T: Real>(spec: SwitchSpec<T>) -> Switch<T, 2, 2, 1> {
    Switch::try_new(ref_model(), pid_spec(), mrac_spec(), spec).unwrap()
}

/// The identifier spec with its defaults and an edited criterion.
fn ident_spec(edit: impl FnOnce(&mut Criterion<f64>)) -> SwitchSpec<f64> {
    let mut s = SwitchSpec::identifier();
    edit(&mut s.criterion);
    s
}

/// The identifier criterion with its defaults and the named fields overridden.
macro_rules! ident_with {
    ($($field:ident = $v:expr),* $(,)?) => {{
        let mut cr = Criterion::<f64>::identifier();
        $(
            // Evaluated before the field's binding shadows a variable of the same name.
            let value = $v;
            if let Criterion::Identifier { $field, .. } = &mut cr {
                *$field = value;
            }
        )*
        cr
    }};
}

/// The identifier criterion with its defaults and recursive least squares.
fn rls_criterion(forgetting: f64, p0: f64, p_max: f64) -> Criterion<f64> {
    let rls = Some(Rls {
        forgetting,
        p0,
        p_max,
    });
    ident_with!(rls = rls)
}

/// The initial state of `sw` with the plant and the reference model in region `region` and
/// that region in stage `stage` (what `sample` would have decided).
fn at_region<T: Real>(
    sw: &Switch<T, 2, 2, 1>,
    region: usize,
    stage: Stage,
) -> (SwitchCont<T, 2, 2>, SwitchDisc<T, 2, 2>) {
    let (cont, mut disc) = sw.initial();
    disc.regions = RegionState {
        region,
        ref_region: region,
        started: true,
    };
    disc.stage[region] = stage;
    (cont, disc)
}

/// An evaluation applying `u` at `(cont, x)`; the PID part beside it is a different value
/// (100), so a derivative that used `u_PID` instead of the applied `u` would show.
fn applied<T: Real>(cont: &SwitchCont<T, 2, 2>, x: &Vector2<T>, u: f64) -> SwitchEval<T, 2> {
    let hundred = c::<T>(100.0);
    SwitchEval {
        e: cont.xm - x,
        parts: PidParts {
            p: hundred,
            i: T::zero(),
            d: T::zero(),
            unsat: hundred,
            sat: hundred,
            saturated: false,
        },
        u_mrac: T::zero(),
        u: c(u),
        limited: pwlctl_core::limits::Limited::No,
    }
}

// ---------------------------------------------------------------------------------------------
// 1, 8. The gradient identifier's derivative by hand, in f64 and f32.
// ---------------------------------------------------------------------------------------------

/// The identifier's derivative with the defaults (`lambda = 20`, `gamma = 200`, `b_min = 0.5`)
/// for the plant in region `i` (0 or 1), set by hand:
///
/// ```text
/// x = (s 0.5, 1) with s = -1 in region 1 (x1 <= 0.1), s = +1 in region 2,
/// xn_hat = 2, u = 2 (applied), a_i = (-3, -1), b_i = 4; other region j: a_j = (7, 7), b_j = 9.
/// err     = xn_hat - x2 = 2 - 1 = 1
/// m^2     = 1 + |x|^2 + u^2 = 1 + 0.25 + 1 + 4 = 6.25
/// xn_hat' = -lambda err + a_i . x + b_i u = -20 + (-3)(s 0.5) + (-1)(1) + 4*2
///         = -20 - 1.5 s - 1 + 8           = -11.5 (s = -1) or -14.5 (s = +1)
/// g       = -gamma err / m^2 = -200 / 6.25 = -32
/// a_i'    = g x^T = (-32 s 0.5, -32)      = (16, -32) (s = -1) or (-16, -32) (s = +1)
/// b_i'    = g u = -64                     (b_i = 4 > b_min: no projection)
/// ```
///
/// and every entry of region `j`, and the whole RLS covariance (unused), have derivative 0.
/// All these numbers are exact in binary, also in `f32`.
fn gradient_derivative_by_hand<T: Real>(i: usize, stage: Stage, tol: T) {
    let sw = switch::<T>(SwitchSpec::identifier());
    let j = 1 - i;
    let (mut cont, disc) = at_region(&sw, i, stage);
    // theta(0) = (0, 0, 4) in every region, x2_hat(0) = 0, no covariance without RLS.
    assert_abs_diff_eq!(cont.ident.xn_hat, T::zero(), epsilon = T::zero());
    for r in 0..2 {
        assert_abs_diff_eq!(cont.ident.a[r], row(0.0, 0.0), epsilon = T::zero());
        assert_abs_diff_eq!(cont.ident.b[r], c(4.0), epsilon = T::zero());
        assert_abs_diff_eq!(cont.ident.paa[r], Matrix2::zeros(), epsilon = T::zero());
    }
    let s = if i == 0 { -1.0 } else { 1.0 };
    let x = col::<T>(0.5 * s, 1.0);
    cont.ident.xn_hat = c(2.0);
    cont.ident.a[i] = row(-3.0, -1.0);
    cont.ident.b[i] = c(4.0);
    cont.ident.a[j] = row(7.0, 7.0);
    cont.ident.b[j] = c(9.0);
    let d = sw.derivative(&cont, &disc, c(0.7), &x, &applied(&cont, &x, 2.0));
    let id = d.ident;
    assert_abs_diff_eq!(id.xn_hat, c(-13.0 - 1.5 * s), epsilon = tol);
    assert_abs_diff_eq!(id.a[i], row(-16.0 * s, -32.0), epsilon = tol);
    assert_abs_diff_eq!(id.b[i], c(-64.0), epsilon = tol);
    // Only the plant's region moves.
    assert_abs_diff_eq!(id.a[j], row(0.0, 0.0), epsilon = T::zero());
    assert_abs_diff_eq!(id.b[j], T::zero(), epsilon = T::zero());
    for r in 0..2 {
        assert_abs_diff_eq!(id.paa[r], Matrix2::zeros(), epsilon = T::zero());
        assert_abs_diff_eq!(id.pab[r], col(0.0, 0.0), epsilon = T::zero());
        assert_abs_diff_eq!(id.pbb[r], T::zero(), epsilon = T::zero());
    }
    // adapt_in_pid = false (the identifier's default): the laws (11) are frozen in the PID
    // stage, and run in the MRAC stage.
    // (MRAC stage: s = b_m^T P_m e = -1 in region 1, -5 in region 2, and F' = s x^T.)
    let moved = d.mrac.f.iter().map(|f| f.amax()).fold(T::zero(), T::max);
    if stage == P {
        assert_abs_diff_eq!(moved, T::zero(), epsilon = T::zero());
    } else {
        assert!(moved >= c(0.5), "{:?}", d.mrac);
    }
}

#[test]
fn gradient_identifier_derivative_by_hand() {
    for i in 0..2 {
        // The identifier runs in both stages of the plant's region.
        for stage in [P, M] {
            gradient_derivative_by_hand::<f64>(i, stage, TOL);
        }
    }
}

#[test]
fn gradient_identifier_derivative_by_hand_f32() {
    for i in 0..2 {
        for stage in [P, M] {
            gradient_derivative_by_hand::<f32>(i, stage, TOL32);
        }
    }
}

#[test]
fn predictor_error_zero_freezes_the_estimate() {
    // err = xn_hat - x2 = 0: theta' = 0 whatever phi, and xn_hat' = a . x + b u:
    // x = (-0.5, 1), u = 2, a = (-3, -1), b = 4: 1.5 - 1 + 8 = 8.5.
    let sw = switch(SwitchSpec::identifier());
    let (mut cont, disc) = at_region(&sw, 0, P);
    cont.ident.xn_hat = 1.0;
    cont.ident.a[0] = row(-3.0, -1.0);
    let d = sw.derivative(
        &cont,
        &disc,
        0.0,
        &col(-0.5, 1.0),
        &applied(&cont, &col(-0.5, 1.0), 2.0),
    );
    assert_abs_diff_eq!(d.ident.xn_hat, 8.5, epsilon = TOL);
    assert_abs_diff_eq!(d.ident.a[0], row(0.0, 0.0), epsilon = 0.0);
    assert_abs_diff_eq!(d.ident.b[0], 0.0, epsilon = 0.0);
}

// ---------------------------------------------------------------------------------------------
// 2. The b_min projection.
// ---------------------------------------------------------------------------------------------

/// `b_1'` for `b_1 = b` and applied `u`, with the numbers of test 1 in region 1
/// (`x = (-0.5, 1)`, `err = 1`): `m^2 = 1 + 0.25 + 1 + u^2 = 6.25` for `u = +-2`,
/// `g = -32`, raw `b_1' = -32 u`, and `a_1' = (16, -32)` whatever `b`.
fn projected_db(b: f64, u: f64) -> f64 {
    let sw = switch(SwitchSpec::identifier());
    let (mut cont, disc) = at_region(&sw, 0, P);
    cont.ident.xn_hat = 2.0;
    cont.ident.b[0] = b;
    let d = sw.derivative(
        &cont,
        &disc,
        0.0,
        &col(-0.5, 1.0),
        &applied(&cont, &col(-0.5, 1.0), u),
    );
    // The projection acts on b only.
    assert_abs_diff_eq!(d.ident.a[0], row(16.0, -32.0), epsilon = TOL);
    d.ident.b[0]
}

#[test]
fn projection_stops_b_falling_at_or_below_b_min() {
    // b_1 = b_min = 0.5 and raw b' = -32 * 2 = -64 < 0: projected to 0; also below b_min.
    assert_abs_diff_eq!(projected_db(0.5, 2.0), 0.0, epsilon = 0.0);
    assert_abs_diff_eq!(projected_db(0.25, 2.0), 0.0, epsilon = 0.0);
    assert_abs_diff_eq!(projected_db(-1.0, 2.0), 0.0, epsilon = 0.0);
}

#[test]
fn projection_keeps_b_rising_at_b_min() {
    // b_1 = b_min and u = -2: raw b' = -32 * (-2) = +64 points back up: kept.
    assert_abs_diff_eq!(projected_db(0.5, -2.0), 64.0, epsilon = TOL);
    assert_abs_diff_eq!(projected_db(0.25, -2.0), 64.0, epsilon = TOL);
}

#[test]
fn projection_is_inactive_above_b_min() {
    // b_1 > b_min: the raw derivative is kept in either direction; one ulp above b_min too.
    let above = f64::from_bits(0.5f64.to_bits() + 1);
    assert_abs_diff_eq!(projected_db(above, 2.0), -64.0, epsilon = TOL);
    assert_abs_diff_eq!(projected_db(0.6, 2.0), -64.0, epsilon = TOL);
    assert_abs_diff_eq!(projected_db(4.0, -2.0), 64.0, epsilon = TOL);
}

/// docs/specs/switching.md: "projection `b2_hat >= b_min`". The derivative is projected (above), but the
/// state is not put back after a step: `Switch::constrain` only clamps the MRAC parameters.
/// Hand numbers: `b_hat(0) = 0.6`, first sample at `x = (0, 10)`, `r = 0`: `e = -x`,
/// `u = u_PID = k_p^1 e = -10`, `err = 0 - 10 = -10`, `m^2 = 1 + 100 + 100 = 201`, raw
/// `b' = -200 (-10)(-10) / 201 = -99.5`: one Euler step of 0.01 gives
/// `b_hat = 0.6 - 0.995 = -0.395`, below `b_min = 0.5` (and of the wrong sign). RK4 projects
/// its inner stages but ends the step at `b_hat = 0.133 < b_min` all the same.
#[test]
fn projection_keeps_b_hat_at_or_above_b_min_after_a_step() {
    let spec = ident_spec(|cr| *cr = ident_with!(b0 = 0.6));
    for method in [Method::Euler, Method::Rk4] {
        let mut ctl = Sampled::new(switch(spec), method);
        ctl.step(0.0, &col(0.0, 10.0), DT).unwrap();
        let b = ctl.cont().ident.b[0];
        assert!(b >= 0.5, "{method:?}: b_hat = {b} < b_min = 0.5");
    }
}

// ---------------------------------------------------------------------------------------------
// 3. Recursive least squares.
// ---------------------------------------------------------------------------------------------

/// The RLS derivative in region 1 by hand, with forgetting `beta = 0.5` and the bound
/// `p_max`:
///
/// ```text
/// x = (-1, 1), u = 1, xn_hat = 3 (err = 3 - 1 = 2), a_1 = (-3, -1), b_1 = 4
/// P_1 = [[P_aa, p_ab], [p_ab^T, p_bb]] = [[2, 0.5, 1], [0.5, 1, 0.5], [1, 0.5, 3]]
///       (positive definite: minors 2, 1.75, 4.25), tr P_1 = 6
/// phi = (x, u) = (-1, 1, 1), m^2 = 1 + 1 + 1 + 1 = 4
/// g   = P phi = (-2 + 0.5 + 1, -0.5 + 1 + 0.5, -1 + 0.5 + 3) = (-0.5, 1, 2.5)
/// theta' = -g err / m^2 = -g / 2 = (0.25, -0.5, -1.25): a_1' = (0.25, -0.5), b_1' = -1.25
/// g g^T / m^2 = [[0.25, -0.5, -1.25], [-0.5, 1, 2.5], [-1.25, 2.5, 6.25]] / 4
///             = [[0.0625, -0.125, -0.3125], [-0.125, 0.25, 0.625], [-0.3125, 0.625, 1.5625]]
/// P' = beta P - g g^T / m^2:
///   beta = 0.5 (tr P = 6 < p_max): P_aa' = [[0.9375, 0.375], [0.375, 0.25]],
///                                   p_ab' = (0.5 + 0.3125, 0.25 - 0.625) = (0.8125, -0.375),
///                                   p_bb' = 1.5 - 1.5625 = -0.0625
///   beta = 0   (tr P = 6 >= p_max): P_aa' = [[-0.0625, 0.125], [0.125, -0.25]],
///                                   p_ab' = (0.3125, -0.625), p_bb' = -1.5625
/// xn_hat' = -20 * 2 + (-3)(-1) + (-1)(1) + 4 * 1 = -40 + 3 - 1 + 4 = -34
/// ```
///
/// Region 2 (`a_2 = (7, 7)`, `b_2 = 9`, `P_2 = p0 I`) does not move.
fn rls_derivative(criterion: Criterion<f64>) -> SwitchCont<f64, 2, 2> {
    let sw = switch(ident_spec(|cr| *cr = criterion));
    let (mut cont, disc) = at_region(&sw, 0, P);
    let id = &mut cont.ident;
    id.xn_hat = 3.0;
    id.a = [row(-3.0, -1.0), row(7.0, 7.0)];
    id.b = [4.0, 9.0];
    id.paa[0] = matrix![2.0, 0.5; 0.5, 1.0];
    id.pab[0] = col(1.0, 0.5);
    id.pbb[0] = 3.0;
    sw.derivative(
        &cont,
        &disc,
        0.0,
        &col(-1.0, 1.0),
        &applied(&cont, &col(-1.0, 1.0), 1.0),
    )
}

fn assert_rls_common(d: &SwitchCont<f64, 2, 2>) {
    let id = &d.ident;
    assert_abs_diff_eq!(id.xn_hat, -34.0, epsilon = TOL);
    assert_abs_diff_eq!(id.a[0], row(0.25, -0.5), epsilon = TOL);
    assert_abs_diff_eq!(id.b[0], -1.25, epsilon = TOL);
    assert_abs_diff_eq!(id.a[1], row(0.0, 0.0), epsilon = 0.0);
    assert_abs_diff_eq!(id.b[1], 0.0, epsilon = 0.0);
    assert_abs_diff_eq!(id.paa[1], Matrix2::zeros(), epsilon = 0.0);
    assert_abs_diff_eq!(id.pab[1], col(0.0, 0.0), epsilon = 0.0);
    assert_abs_diff_eq!(id.pbb[1], 0.0, epsilon = 0.0);
}

#[test]
fn rls_starts_from_p0_times_identity() {
    // P_i(0) = p0 I per region: P_aa = 1.5 I, p_ab = 0, p_bb = 1.5.
    let (cont, _) = switch(ident_spec(|cr| *cr = rls_criterion(0.5, 1.5, 100.0))).initial();
    for i in 0..2 {
        assert_abs_diff_eq!(cont.ident.paa[i], Matrix2::identity() * 1.5, epsilon = 0.0);
        assert_abs_diff_eq!(cont.ident.pab[i], col(0.0, 0.0), epsilon = 0.0);
        assert_abs_diff_eq!(cont.ident.pbb[i], 1.5, epsilon = 0.0);
        assert_abs_diff_eq!(cont.ident.b[i], 4.0, epsilon = 0.0);
    }
}

#[test]
fn rls_derivative_by_hand_with_forgetting() {
    // tr P = 6 < p_max = 100: beta = forgetting = 0.5.
    let d = rls_derivative(rls_criterion(0.5, 1.0, 100.0));
    assert_rls_common(&d);
    assert_abs_diff_eq!(
        d.ident.paa[0],
        matrix![0.9375, 0.375; 0.375, 0.25],
        epsilon = TOL
    );
    assert_abs_diff_eq!(d.ident.pab[0], col(0.8125, -0.375), epsilon = TOL);
    assert_abs_diff_eq!(d.ident.pbb[0], -0.0625, epsilon = TOL);
    // Just below the bound (tr P = 6 < 6.5): still forgetting.
    let d = rls_derivative(rls_criterion(0.5, 1.0, 6.5));
    assert_abs_diff_eq!(d.ident.pbb[0], -0.0625, epsilon = TOL);
}

#[test]
fn rls_covariance_bound_switches_forgetting_off() {
    // tr P = 6 >= p_max = 6 (equality included) and 6 >= 3: beta = 0, P' = -g g^T / m^2.
    for p_max in [6.0, 3.0] {
        let d = rls_derivative(rls_criterion(0.5, 1.0, p_max));
        assert_rls_common(&d);
        assert_abs_diff_eq!(
            d.ident.paa[0],
            matrix![-0.0625, 0.125; 0.125, -0.25],
            epsilon = TOL
        );
        assert_abs_diff_eq!(d.ident.pab[0], col(0.3125, -0.625), epsilon = TOL);
        assert_abs_diff_eq!(d.ident.pbb[0], -1.5625, epsilon = TOL);
    }
}

#[test]
fn rls_ignores_gamma() {
    // "gamma is then unused": the same derivative with gamma = 200 and gamma = 7.
    let rls = Some(Rls {
        forgetting: 0.5,
        p0: 1.0,
        p_max: 100.0,
    });
    let with_gamma = |g: f64| rls_derivative(ident_with!(gamma = g, rls = rls));
    let (a, b) = (with_gamma(200.0), with_gamma(7.0));
    assert_abs_diff_eq!(a.ident.a[0], b.ident.a[0], epsilon = 0.0);
    assert_abs_diff_eq!(a.ident.b[0], b.ident.b[0], epsilon = 0.0);
    assert_abs_diff_eq!(a.ident.paa[0], b.ident.paa[0], epsilon = 0.0);
}

#[test]
fn rls_uses_the_same_b_min_projection() {
    // b_1 = b_min = 0.5 with the raw b_1' = -1.25 < 0 of the hand case: projected to 0; the
    // covariance and a_1 still move as by hand.
    let sw = switch(ident_spec(|cr| *cr = rls_criterion(0.5, 1.0, 100.0)));
    let (mut cont, disc) = at_region(&sw, 0, P);
    let id = &mut cont.ident;
    id.xn_hat = 3.0;
    id.a[0] = row(-3.0, -1.0);
    id.b[0] = 0.5;
    id.paa[0] = matrix![2.0, 0.5; 0.5, 1.0];
    id.pab[0] = col(1.0, 0.5);
    id.pbb[0] = 3.0;
    let d = sw.derivative(
        &cont,
        &disc,
        0.0,
        &col(-1.0, 1.0),
        &applied(&cont, &col(-1.0, 1.0), 1.0),
    );
    assert_abs_diff_eq!(d.ident.b[0], 0.0, epsilon = 0.0);
    assert_abs_diff_eq!(d.ident.a[0], row(0.25, -0.5), epsilon = TOL);
    assert_abs_diff_eq!(d.ident.pbb[0], -0.0625, epsilon = TOL);
    // u = -1 flips g_b = p_ab . x + p_bb u = -0.5 - 3 = -3.5 and b_1' = 3.5 * 2 / 4 = 1.75 > 0:
    // kept at b_min.
    let d = sw.derivative(
        &cont,
        &disc,
        0.0,
        &col(-1.0, 1.0),
        &applied(&cont, &col(-1.0, 1.0), -1.0),
    );
    assert_abs_diff_eq!(d.ident.b[0], 1.75, epsilon = TOL);
}

// ---------------------------------------------------------------------------------------------
// 4. Certainty-equivalence gains and their installation at the hand-over.
// ---------------------------------------------------------------------------------------------

/// `F_1 = ((A_m1)_21 - a21, (A_m1)_22 - a22) / b`, `K_1 = (b_m1)_2 / b` with the `eq43` plant's
/// region 1 rounded to `a = (-450, -3.65e-5)`, `b = 8` (docs/specs/presets.md):
/// `F_1 = ((-10 + 450) / 8, (-5 + 3.65e-5) / 8) = (55, -4.9999635 / 8) = (55, -0.6249954375)`,
/// `K_1 = 2 / 8 = 0.25` (the matching values of the plant). Region 2 with `a = (-444, -3.56e-5)`:
/// `F_2 = ((-5 + 444) / 8, (-5 + 3.56e-5) / 8) = (54.875, -0.62499555)`, `K_2 = 0.25`.
const F1_EQ43: [f64; 2] = [55.0, -0.624_995_437_5];
const F2_EQ43: [f64; 2] = [54.875, -0.624_995_55];
const K_EQ43: f64 = 0.25;

fn eq43_estimate(cont: &mut SwitchCont<f64, 2, 2>) {
    cont.ident.a = [row(-450.0, -3.65e-5), row(-444.0, -3.56e-5)];
    cont.ident.b = [8.0, 8.0];
}

#[test]
fn certainty_equivalence_gains_by_hand() {
    let sw = switch(SwitchSpec::identifier());
    let (mut cont, _) = sw.initial();
    eq43_estimate(&mut cont);
    let (f, k) = sw.certainty_equivalence(&cont.ident, 0);
    assert_abs_diff_eq!(f, row(F1_EQ43[0], F1_EQ43[1]), epsilon = TOL);
    assert_abs_diff_eq!(k, K_EQ43, epsilon = TOL);
    let (f, k) = sw.certainty_equivalence(&cont.ident, 1);
    assert_abs_diff_eq!(f, row(F2_EQ43[0], F2_EQ43[1]), epsilon = TOL);
    assert_abs_diff_eq!(k, K_EQ43, epsilon = TOL);
    // The default estimate theta(0) = (0, 0, 4): F_1 = (-10, -5) / 4 = (-2.5, -1.25),
    // F_2 = (-5, -5) / 4 = (-1.25, -1.25), K = 2 / 4 = 0.5.
    let (cont, _) = sw.initial();
    let (f, k) = sw.certainty_equivalence(&cont.ident, 0);
    assert_abs_diff_eq!(f, row(-2.5, -1.25), epsilon = TOL);
    assert_abs_diff_eq!(k, 0.5, epsilon = TOL);
    let (f, k) = sw.certainty_equivalence(&cont.ident, 1);
    assert_abs_diff_eq!(f, row(-1.25, -1.25), epsilon = TOL);
    assert_abs_diff_eq!(k, 0.5, epsilon = TOL);
}

/// One RK4 step of `h` of the plant `x' = plant(x, u)` and the controller state together, `u`
/// recomputed from `output` at every stage with the discrete state frozen (the joint semantics
/// of `Block`, as the simulator runs the presets), then `constrain`.
fn joint_rk4<B: Block<f64, 2>>(
    block: &B,
    cont: &mut B::Cont,
    disc: &B::Disc,
    x: &mut Vector2<f64>,
    r: f64,
    h: f64,
    plant: impl Fn(&Vector2<f64>, f64) -> Vector2<f64>,
) {
    let f = |x: &Vector2<f64>, c: &B::Cont| {
        let ev = block.eval(c, disc, r, x);
        (plant(x, block.u(&ev)), block.derivative(c, disc, r, x, &ev))
    };
    let stage = |a: f64, dx: &Vector2<f64>, dc: &B::Cont| {
        let mut c = cont.clone();
        c.axpy(a, dc);
        (*x + dx * a, c)
    };
    let (k1x, k1c) = f(x, cont);
    let (x2, c2) = stage(h / 2.0, &k1x, &k1c);
    let (k2x, k2c) = f(&x2, &c2);
    let (x3, c3) = stage(h / 2.0, &k2x, &k2c);
    let (k3x, k3c) = f(&x3, &c3);
    let (x4, c4) = stage(h, &k3x, &k3c);
    let (k4x, k4c) = f(&x4, &c4);
    *x += (k1x + k2x * 2.0 + k3x * 2.0 + k4x) * (h / 6.0);
    cont.axpy(h / 6.0, &k1c);
    cont.axpy(h / 3.0, &k2c);
    cont.axpy(h / 3.0, &k3c);
    cont.axpy(h / 6.0, &k4c);
    block.constrain(cont);
}

/// The `eq43` plant's region 1 with `a22` rounded as in `F1_EQ43`:
/// `x2' = -450 x1 - 3.65e-5 x2 + 8 u`.
fn eq43_region1(x: &Vector2<f64>, u: f64) -> Vector2<f64> {
    Vector2::new(x[1], -450.0 * x[0] - 3.65e-5 * x[1] + 8.0 * u)
}

/// Largest predictor error `|x2_hat - x2|` allowed at the samples of the matched run: in exact
/// arithmetic `e = x2_hat - x2` obeys `e' = -lambda e` (the estimate is the plant), `e(0) = 0`,
/// so `e = 0`; what is left is rounding of terms of size `450 |x1| + 8 |u| < 1e3`.
const E_MAX: f64 = 1e-12;
/// Tolerance on the installed gains: with `|e| <= E_MAX` the estimate moves by at most
/// `gamma * t * E_MAX * max |phi| / m^2 <= 200 * 0.55 * E_MAX / 2 = 55 E_MAX` (as
/// `|phi| / (1 + |phi|^2) <= 1/2`), and `F = (a_m - a) / b` moves by at most
/// `(1 / b + |F| / b) 55 E_MAX = (1 + 55) / 8 * 55 E_MAX ~ 385 E_MAX = 3.9e-10`.
const CE_TOL: f64 = 1e-9;

/// The identifier starts at the plant's true region-1 row (set by hand in the state, since the
/// spec's `a0` sets every entry alike), the plant is simulated jointly with the controller, so
/// the predictor error stays at rounding level: every sample from `T_min = 0.05 s` passes, the
/// region hands over at `t = 0.05 + 0.5 = 0.55 s` (sample 55), and the MRAC parameters become
/// the certainty-equivalence gains `F1_EQ43`, `K_EQ43` of the estimate at that sample.
#[test]
fn handover_installs_the_certainty_equivalence_gains() {
    let sw = switch(SwitchSpec::identifier());
    let (mut cont, mut disc) = sw.initial();
    eq43_estimate(&mut cont);
    // r = -1 drives x_m1 towards 0.2 r = -0.2, so the plant stays in region 1 (asserted).
    let r = -1.0;
    let mut x = Vector2::<f64>::zeros();
    let mut max_e = 0.0f64;
    let mut max_x1 = 0.0f64;
    for k in 0..=55 {
        let t = k as f64 * DT;
        assert!(x[0] <= 0.1, "plant left region 1 at t = {t}: x = {x:?}");
        max_e = max_e.max((cont.ident.xn_hat - x[1]).abs());
        max_x1 = max_x1.max(x[0].abs());
        sw.sample(&mut cont, &mut disc, DT, r, &x).unwrap();
        assert_eq!(disc.regions.region, 0);
        if k < 55 {
            assert_eq!(disc.stage[0], P, "t = {t}");
            assert!(!disc.handover);
        } else {
            assert!(disc.handover, "no hand-over at t = {t}");
            assert_eq!(disc.stage[0], M);
            // Handed over at this very sample: no time since the hand-over yet.
            assert_abs_diff_eq!(disc.since_switch[0].get(), 0.0, epsilon = 0.0);
            // The gains installed are the CE gains of the estimate at this sample...
            let (f, kk) = sw.certainty_equivalence(&cont.ident, 0);
            assert_abs_diff_eq!(cont.mrac.f[0], f, epsilon = TOL);
            assert_abs_diff_eq!(cont.mrac.k[0], kk, epsilon = TOL);
            // ...which are the plant's matching values by hand.
            assert_abs_diff_eq!(
                cont.mrac.f[0],
                row(F1_EQ43[0], F1_EQ43[1]),
                epsilon = CE_TOL
            );
            assert_abs_diff_eq!(cont.mrac.k[0], K_EQ43, epsilon = CE_TOL);
            // Region 2 was never visited: its parameters are the initial zeros.
            assert_abs_diff_eq!(cont.mrac.f[1], row(0.0, 0.0), epsilon = 0.0);
            assert_abs_diff_eq!(cont.mrac.k[1], 0.0, epsilon = 0.0);
            break;
        }
        joint_rk4(&sw, &mut cont, &disc, &mut x, r, DT, eq43_region1);
    }
    assert!(max_e <= E_MAX, "predictor error {max_e}");
    // The run is not at rest: the plant moved (x1 reaches about -0.037 by t = 0.55 s), so a
    // wrong estimate would have shown (next test).
    assert!(max_x1 > 0.02, "max |x1| = {max_x1}");
}

#[test]
fn default_estimate_does_not_hand_over_on_eq43_at_the_same_time() {
    // The same run from theta(0) = (0, 0, 4) (not the plant): the predictor error is large
    // and the region is still PID at t = 0.55 s, so the test above discriminates.
    let sw = switch(SwitchSpec::identifier());
    let (mut cont, mut disc) = sw.initial();
    let mut x = Vector2::<f64>::zeros();
    let mut max_nu = 0.0f64;
    for _ in 0..=55 {
        sw.sample(&mut cont, &mut disc, DT, -1.0, &x).unwrap();
        max_nu = max_nu.max(disc.criterion.unwrap_or(0.0));
        joint_rk4(&sw, &mut cont, &disc, &mut x, -1.0, DT, eq43_region1);
    }
    assert_eq!(disc.stage[0], P);
    assert!(max_nu > 0.01, "max nu = {max_nu}");
}

/// The same installation in the sampled-data form (`Sampled::step_observed`, which shows the
/// state at the sample instant, after the discrete logic): a double integrator `x2' = 4 u`
/// (simulated here by RK4, `u` held) matches the default estimate `theta(0) = (0, 0, 4)`, and
/// `r = 0.1` keeps the held-input predictor error far below `eps_id` (nu stays below 1e-3), so
/// the region hands over at `T_min + T_hold = 0.55 s`, sample 55. The held `x` makes the
/// predictor's `x2` lag the plant's over each period, so the estimate drifts a little from
/// `theta(0)`; at the hand-over sample `F_1`, `K_1` must be the CE gains of the estimate *at
/// that sample*, recomputed here from (8) by hand: `F_1 = ((-10 - a21) / b, (-5 - a22) / b)`,
/// `K_1 = 2 / b` (a handful of operations on the same numbers: `TOL`).
#[test]
fn sampled_handover_installs_the_gains_of_the_estimate_at_that_sample() {
    let mut ctl = Sampled::new(switch(SwitchSpec::identifier()), Method::Rk4);
    let plant = |x: &Vector2<f64>, u: f64| Vector2::new(x[1], 4.0 * u);
    let mut x = Vector2::<f64>::zeros();
    let mut seen = None;
    for k in 0..=55 {
        let mut at_sample = None;
        let out = ctl
            .step_observed(0.1, &x, DT, |cont, disc, _| {
                at_sample = Some((*cont, *disc));
            })
            .unwrap();
        assert!(out.criterion.unwrap() <= 1e-3, "nu = {:?}", out.criterion);
        assert_eq!(out.handover, k == 55, "sample {k}");
        if out.handover {
            seen = at_sample;
        }
        x = rk4(plant, &x, out.u, DT);
    }
    let (cont, disc) = seen.unwrap();
    assert_eq!(disc.regions.region, 0);
    let (a, b) = (cont.ident.a[0], cont.ident.b[0]);
    let f_hand = RowVector2::new((-10.0 - a[0]) / b, (-5.0 - a[1]) / b);
    assert_abs_diff_eq!(cont.mrac.f[0], f_hand, epsilon = TOL);
    assert_abs_diff_eq!(cont.mrac.k[0], 2.0 / b, epsilon = TOL);
    // The estimate did move (b = 3.99973..., a ~ (1e-4, 4e-4)), so these are not the gains of
    // theta(0), (-2.5, -1.25) and 0.5, which the check above would otherwise not tell apart.
    assert!(
        (b - 4.0).abs() > 1e-5 && a.norm() > 1e-5,
        "a = {a}, b = {b}"
    );
    assert!((cont.mrac.f[0] - row(-2.5, -1.25)).norm() > 1e-6);
}

/// One RK4 step of `x' = f(x, u)` with `u` held.
fn rk4(
    f: impl Fn(&Vector2<f64>, f64) -> Vector2<f64>,
    x: &Vector2<f64>,
    u: f64,
    h: f64,
) -> Vector2<f64> {
    let k1 = f(x, u);
    let k2 = f(&(x + k1 * (h / 2.0)), u);
    let k3 = f(&(x + k2 * (h / 2.0)), u);
    let k4 = f(&(x + k3 * h), u);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

// ---------------------------------------------------------------------------------------------
// 5. The hand-over rules with the identifier's defaults.
// ---------------------------------------------------------------------------------------------

/// Defaults of the identifier test: `eps_id = 0.01`, `b_min = 0.5`, `T_min = 0.05 s`.
const EPS_ID: f64 = 0.01;
const B_MIN: f64 = 0.5;
const T_MIN: f64 = 0.05;

/// One sample of `ctl` at `(r, x)`, with whether it passed the identifier test by the rule
/// (`nu <= eps_id`, `b_hat > b_min` and `t_k - t_entry >= T_min`; the plant stays in region 1
/// here, so `t_entry = 0`), read from the output's `criterion` (= nu) and the state sampled.
fn step_passing<B: Block<f64, 2, Cont = SwitchCont<f64, 2, 2>>>(
    ctl: &mut Sampled<f64, 2, B>,
    r: f64,
    x: [f64; 2],
) -> (Output<f64, 2>, bool) {
    let t = ctl.samples() as f64 * DT;
    let b_ok = ctl.cont().ident.b[0] > B_MIN;
    let out = ctl.step(r, &col(x[0], x[1]), DT).unwrap();
    assert_eq!(out.region, 0);
    let nu = out.criterion;
    let pass = nu.is_some_and(|nu| nu <= EPS_ID) && b_ok && t + 1e-9 >= T_MIN;
    (out, pass)
}

#[test]
fn t_hold_needs_51_consecutive_passing_samples() {
    // x = 0, r = 0 (the measurement is given, no plant): x_m = 0, e = 0, u = 0 and
    // x2_hat = 0 = x2, so nu = 0 and the estimate stays at theta(0). Samples pass from
    // t = T_min = 0.05 (sample 5); the run has lasted T_hold = 0.5 s at t = 0.55 (sample 55):
    // samples 5..=55 are 0.5 / 0.01 + 1 = 51 passing samples, the last one hands over.
    let mut ctl = Sampled::new(switch(SwitchSpec::identifier()), Method::Rk4);
    let mut run = 0usize;
    for k in 0..=60 {
        let (out, pass) = step_passing(&mut ctl, 0.0, [0.0, 0.0]);
        // After the hand-over the test is no longer evaluated (criterion None): no pass.
        assert_eq!(pass, (5..=55).contains(&k), "sample {k}");
        run = if pass { run + 1 } else { 0 };
        assert_eq!(out.handover, k == 55, "sample {k}");
        assert_eq!(out.stage, if k < 55 { P } else { M }, "sample {k}");
        if k == 54 {
            // 50 passing samples (0.49 s) are not enough.
            assert_eq!(run, 50);
        }
        if k == 55 {
            assert_eq!(run, 51);
        }
    }
    // Handed over at sample 55: 5 samples of 0.01 s since then.
    assert_abs_diff_eq!(ctl.disc().since_switch[0].get(), 0.05, epsilon = BLEND_TOL);
}

#[test]
fn a_failing_sample_restarts_the_hold() {
    // As above, but at sample 20 the measurement jumps to x = (0, 0.5): nu = |0 - 0.5| /
    // sqrt(1 + 0.25 + u^2) with u = k_p^1 e = -0.5, i.e. 0.5 / sqrt(1.5) = 0.41 > eps_id (fails),
    // and the predictor is pulled away from x2 = 0, so the next samples at x = 0 fail until
    // nu has decayed below 0.01. The hand-over then comes at the 51st sample of the new run.
    let mut ctl = Sampled::new(switch(SwitchSpec::identifier()), Method::Rk4);
    let mut run = 0usize;
    let mut handover_at = None;
    let mut last_fail = 0usize;
    for k in 0..300 {
        let x = if k == 20 { [0.0, 0.5] } else { [0.0, 0.0] };
        let (out, pass) = step_passing(&mut ctl, 0.0, x);
        if k == 20 {
            assert_abs_diff_eq!(out.criterion.unwrap(), 0.5 / 1.5f64.sqrt(), epsilon = TOL);
        }
        if !pass {
            last_fail = k;
        }
        run = if pass { run + 1 } else { 0 };
        if out.handover {
            handover_at = Some(k);
            break;
        }
        assert!(
            run < 51,
            "sample {k}: {run} passing samples without a hand-over"
        );
    }
    let k = handover_at.expect("no hand-over");
    assert_eq!(run, 51);
    assert_eq!(k, last_fail + 51);
    // The disturbance did cost samples: the hand-over is later than sample 20 + 51.
    assert!(last_fail > 20, "last failure at sample {last_fail}");
}

#[test]
fn t_blend_ramps_the_applied_u_over_half_a_second() {
    // Samples 0..=54 at x = 0, r = 0 as above; from sample 55 on x = (-0.05, 0), r = 1.
    // Sample 55 (t_sw = 0.55) still passes (x2_hat = 0 = x2, nu = 0) and hands over with the
    // CE gains of theta(0) = (0, 0, 4) (unmoved, since x = 0, u = 0 so far):
    // F_1 = (-2.5, -1.25), K_1 = 0.5. There e = x_m - x = (0.05, 0) and z = 0:
    //   u_PID  = 20 * 0.05 + 1 * 0 = 1.0
    //   u_MRAC = -2.5 * (-0.05) - 1.25 * 0 + 0.5 * 1 = 0.125 + 0.5 = 0.625
    //   l = 0, u = u_PID = 1.0.
    // Later samples: l = min(1, (t_k - 0.55) / 0.5) = 0.02, 0.1, 0.5, 1, 1 at
    // t_k = 0.56, 0.60, 0.80, 1.05, 1.10, and u = (1 - l) u_PID + l u_MRAC from the fields.
    let mut ctl = Sampled::new(switch(SwitchSpec::identifier()), Method::Rk4);
    for _ in 0..55 {
        ctl.step(0.0, &col(0.0, 0.0), DT).unwrap();
    }
    let x = col(-0.05, 0.0);
    let out = ctl.step(1.0, &x, DT).unwrap();
    assert!(out.handover);
    assert_abs_diff_eq!(ctl.disc().blend, 0.0, epsilon = 0.0);
    assert_abs_diff_eq!(out.u_pid_sat, 1.0, epsilon = TOL);
    assert_abs_diff_eq!(out.u_mrac, 0.625, epsilon = TOL);
    assert_abs_diff_eq!(out.u, 1.0, epsilon = TOL);
    let checks = [(56, 0.02), (60, 0.1), (80, 0.5), (105, 1.0), (110, 1.0)];
    let mut gap = f64::INFINITY;
    for k in 56..=110 {
        let out = ctl.step(1.0, &x, DT).unwrap();
        assert_eq!(out.stage, M);
        assert!(!out.handover);
        if let Some(&(_, l)) = checks.iter().find(|(kk, _)| *kk == k) {
            assert_abs_diff_eq!(ctl.disc().blend, l, epsilon = BLEND_TOL);
            let blended = (1.0 - l) * out.u_pid_sat + l * out.u_mrac;
            assert_abs_diff_eq!(out.u, blended, epsilon = TOL);
            gap = gap.min((out.u_pid_sat - out.u_mrac).abs());
        }
    }
    // The two laws differ by at least 0.4 at every checked sample (0.40 at t = 0.56, growing
    // as the PI integrator winds up on the held error), so the blend is visible.
    assert!(gap > 0.3, "gap {gap}");
}

// ---------------------------------------------------------------------------------------------
// 6. Property: the residual criterion's hand-over jump never exceeds its threshold.
// ---------------------------------------------------------------------------------------------

/// Relative slack on the jump bound. The criterion computes `rho = |F x + K r - u_PID|` from
/// the same state and the same operations as the output's `u_mrac` and `u_pid_sat`, so the
/// bound holds exactly; the slack only allows for a different association of those sums.
const JUMP_REL_TOL: f64 = 1e-12;

/// One run of the residual switch on a given measurement sequence (no plant: a sampled
/// controller must keep its promise for any measurements).
#[derive(Debug, Clone)]
struct ResidualCase {
    /// `eps_u` (absolute form) or `None` (relative form).
    eps_u: Option<f64>,
    eps_rel: f64,
    u_floor: f64,
    /// Initial `F_i` (per region) and `K_i`, inside the MRAC box `[-100, 100]`.
    f0: [[f64; 2]; 2],
    k0: [f64; 2],
    /// PI gains per region: `k_p^i`, `k_i^i`.
    kp: [[f64; 2]; 2],
    ki: [[f64; 2]; 2],
    /// MRAC adaptation gains `R_1`, `R_2`.
    gamma: (f64, f64),
    /// Symmetric PID output limit (`+inf`: none).
    u_lim: f64,
    adapt_in_pid: bool,
    restart: bool,
    t_min: f64,
    t_hold: f64,
    /// `(r, x1, x2)` at each sample.
    seq: Vec<(f64, f64, f64)>,
}

/// Runs `case` and checks at every hand-over sample (`Output.handover`) that the jump
/// `|u_MRAC - u_PID|` of that very sample is at most the criterion's threshold, that `u` is
/// `u_MRAC` there (`T_blend = 0`), and that the reported residual is that jump. Returns the
/// number of hand-overs.
fn check_residual_jumps(case: &ResidualCase) -> Result<usize, TestCaseError> {
    let mut m = MracSpec::new(common::p_m()).with_bounds(-100.0, 100.0);
    for i in 0..2 {
        m.f0[i] = row(case.f0[i][0], case.f0[i][1]);
        m.k0[i] = case.k0[i];
    }
    m.gamma_f = [case.gamma.0; 2];
    m.gamma_k = [case.gamma.1; 2];
    let gains = [0, 1].map(|i| {
        PidGains::pi(
            row(case.kp[i][0], case.kp[i][1]),
            row(case.ki[i][0], case.ki[i][1]),
        )
    });
    let mut pid = PidSpec::new(gains);
    pid.u_min = -case.u_lim;
    pid.u_max = case.u_lim;
    let spec = SwitchSpec {
        criterion: Criterion::Residual {
            eps_u: case.eps_u,
            eps_rel: case.eps_rel,
            u_floor: case.u_floor,
        },
        latch: if case.restart {
            Latch::RestartOnEntry
        } else {
            Latch::Latched
        },
        adapt_in_pid: case.adapt_in_pid,
        t_min: case.t_min,
        t_hold: case.t_hold,
        t_blend: 0.0,
        ..SwitchSpec::residual()
    };
    let mut ctl = Sampled::new(
        Switch::try_new(ref_model(), pid, m, spec).unwrap(),
        Method::Rk4,
    );
    let mut handovers = 0;
    for (k, &(r, x1, x2)) in case.seq.iter().enumerate() {
        let out = ctl.step(r, &col(x1, x2), DT).unwrap();
        if !out.handover {
            continue;
        }
        handovers += 1;
        let jump = (out.u_mrac - out.u_pid_sat).abs();
        let thr = match case.eps_u {
            Some(e) => e,
            None => case.eps_rel * out.u_pid_sat.abs().max(case.u_floor),
        };
        prop_assert!(
            jump <= thr * (1.0 + JUMP_REL_TOL),
            "sample {k}: jump {jump} > threshold {thr} ({out:?})"
        );
        prop_assert_eq!(out.stage, M);
        prop_assert!(approx::abs_diff_eq!(out.u, out.u_mrac, epsilon = 0.0));
        let rho = out.criterion.unwrap();
        prop_assert!(approx::abs_diff_eq!(
            rho,
            jump,
            epsilon = JUMP_REL_TOL * (1.0 + jump)
        ));
    }
    Ok(handovers)
}

/// Measurement sequences with `|r|, |x_i| <= 2` (both regions visited, split at x1 = 0.1).
fn sequence() -> impl Strategy<Value = Vec<(f64, f64, f64)>> {
    proptest::collection::vec((-2.0f64..2.0, -2.0f64..2.0, -2.0f64..2.0), 1..60)
}

/// Everything of a [`ResidualCase`] but the threshold, in field order: `f0`, `k0`, `kp`, `ki`,
/// `gamma`, `u_lim`, `(adapt_in_pid, restart)`, `(t_min, t_hold)`, `seq`.
type CaseRest = (
    [[f64; 2]; 2],
    [f64; 2],
    [[f64; 2]; 2],
    [[f64; 2]; 2],
    (f64, f64),
    f64,
    (bool, bool),
    (f64, f64),
    Vec<(f64, f64, f64)>,
);

/// F0 within `[-50, 50]^2`, K0 within `[-5, 5]` (inside the MRAC box `[-100, 100]`), PI gains
/// within `[-50, 50]`, adaptation gains within `[0.1, 10]`, no limit or a limit of 0.5 to 50,
/// both latches, adaptation in the PID stage or not, `T_min`, `T_hold` of 0 to 5 samples.
fn case_rest() -> impl Strategy<Value = CaseRest> {
    let pair = || [-50.0f64..50.0, -50.0f64..50.0];
    (
        [pair(), pair()],
        [-5.0f64..5.0, -5.0f64..5.0],
        [pair(), pair()],
        [pair(), pair()],
        (0.1f64..10.0, 0.1f64..10.0),
        prop_oneof![Just(f64::INFINITY), 0.5f64..50.0],
        (any::<bool>(), any::<bool>()),
        (
            prop_oneof![Just(0.0), Just(0.02), Just(0.05)],
            prop_oneof![Just(0.0), Just(0.02)],
        ),
        sequence(),
    )
}

fn make_case(eps: (Option<f64>, f64, f64), rest: CaseRest) -> ResidualCase {
    let (f0, k0, kp, ki, gamma, u_lim, (adapt_in_pid, restart), (t_min, t_hold), seq) = rest;
    ResidualCase {
        eps_u: eps.0,
        eps_rel: eps.1,
        u_floor: eps.2,
        f0,
        k0,
        kp,
        ki,
        gamma,
        u_lim,
        adapt_in_pid,
        restart,
        t_min,
        t_hold,
        seq,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Absolute form: the jump at the hand-over is at most `eps_u` (1e-3 to 100, log-uniform).
    #[test]
    fn residual_handover_jump_is_within_eps_u(log_eps in -3.0f64..2.0, rest in case_rest()) {
        let case = make_case((Some(10f64.powf(log_eps)), 0.05, 1.0), rest);
        check_residual_jumps(&case)?;
    }

    /// Relative form: the jump is at most `eps_rel * max(|u_PID|, u_floor)`.
    #[test]
    fn residual_handover_jump_is_within_the_relative_threshold(
        eps_rel in 1e-3f64..2.0, u_floor in 1e-3f64..10.0, rest in case_rest(),
    ) {
        let case = make_case((None, eps_rel, u_floor), rest);
        check_residual_jumps(&case)?;
    }
}

/// The property above is not vacuous: over 200 seeded cases from the same ranges (unit
/// adaptation gains, no output limit, `T_min = T_hold = 0`), more than half of the runs hand
/// over (122 of 200 with this seed, 427 hand-overs); a run with no hand-over checks nothing.
#[test]
fn residual_jump_property_sees_handovers() {
    let mut rng = XorShift(0x1d_e471_f1e5);
    let mut u = |lo: f64, hi: f64| rng.uniform(lo, hi);
    let (mut runs_with, mut total) = (0, 0);
    for n in 0..200 {
        let mut pair = |s: f64| [u(-s, s), u(-s, s)];
        let f0 = [pair(50.0), pair(50.0)];
        let k0 = pair(5.0);
        let kp = [pair(50.0), pair(50.0)];
        let ki = [pair(50.0), pair(50.0)];
        let seq = (0..40)
            .map(|_| (u(-2.0, 2.0), u(-2.0, 2.0), u(-2.0, 2.0)))
            .collect();
        let eps = if n % 2 == 0 {
            (Some(10f64.powf(u(-3.0, 2.0))), 0.05, 1.0)
        } else {
            (None, u(1e-3, 2.0), u(1e-3, 10.0))
        };
        let rest = (
            f0,
            k0,
            kp,
            ki,
            (1.0, 1.0),
            f64::INFINITY,
            (n % 3 == 0, n % 5 == 0),
            (0.0, 0.0),
            seq,
        );
        let h = check_residual_jumps(&make_case(eps, rest)).unwrap();
        runs_with += usize::from(h > 0);
        total += h;
    }
    assert!(
        runs_with >= 100,
        "{runs_with} of 200 runs handed over ({total} hand-overs)"
    );
}

// ---------------------------------------------------------------------------------------------
// 7. Validation of the identifier's settings.
// ---------------------------------------------------------------------------------------------

const NAN: f64 = f64::NAN;
const INF: f64 = f64::INFINITY;

/// `Switch::try_new` with the identifier's spec and `criterion`.
fn try_ident(criterion: Criterion<f64>) -> Result<Switch<f64, 2, 2, 1>, ConfigError> {
    Switch::try_new(
        ref_model(),
        pid_spec(),
        mrac_spec(),
        ident_spec(|cr| *cr = criterion),
    )
}

/// The error of `try_new`, which `SwitchSpec::validate` on its own must report as well.
fn ident_err(criterion: Criterion<f64>) -> ConfigError {
    let e = try_ident(criterion).unwrap_err();
    assert_eq!(ident_spec(|cr| *cr = criterion).validate(), Err(e));
    e
}

fn np(param: Param) -> ConfigError {
    ConfigError::NotPositive { param }
}

#[test]
fn identifier_defaults_are_valid() {
    assert!(try_ident(Criterion::identifier()).is_ok());
    assert!(try_ident(rls_criterion(0.5, 1.0, 100.0)).is_ok());
    assert!(
        Switch::try_new(
            ref_model::<f32>(),
            pid_spec(),
            mrac_spec(),
            SwitchSpec::identifier()
        )
        .is_ok()
    );
}

#[test]
fn identifier_gains_must_be_positive_and_finite() {
    for v in [0.0, -1.0, NAN, INF] {
        assert_eq!(
            ident_err(ident_with!(eps_id = v)),
            np(Param::EpsId),
            "eps_id = {v}"
        );
        assert_eq!(
            ident_err(ident_with!(lambda = v)),
            np(Param::Lambda),
            "lambda = {v}"
        );
        assert_eq!(
            ident_err(ident_with!(gamma = v)),
            np(Param::Gamma),
            "gamma = {v}"
        );
        assert_eq!(
            ident_err(ident_with!(b_min = v)),
            np(Param::BMin),
            "b_min = {v}"
        );
    }
    // Small positive values are fine.
    assert!(try_ident(ident_with!(eps_id = 1e-9, lambda = 1e-3, gamma = 1e-3)).is_ok());
}

#[test]
fn b0_must_exceed_b_min() {
    let order = ConfigError::OutOfRange { param: Param::B0 };
    // b0 = b_min (0.5), below it, negative, NaN, infinite: rejected.
    for v in [0.5, 0.2, -4.0, NAN, INF] {
        assert_eq!(ident_err(ident_with!(b0 = v)), order, "b0 = {v}");
    }
    // With b_min = 2: b0 = 2 rejected, 2.5 accepted; one ulp above b_min accepted.
    assert_eq!(ident_err(ident_with!(b_min = 2.0, b0 = 2.0)), order);
    assert!(try_ident(ident_with!(b_min = 2.0, b0 = 2.5)).is_ok());
    let above = f64::from_bits(0.5f64.to_bits() + 1);
    assert!(try_ident(ident_with!(b0 = above)).is_ok());
}

#[test]
fn a0_must_be_finite() {
    for v in [NAN, INF, -INF] {
        assert_eq!(
            ident_err(ident_with!(a0 = v)),
            ConfigError::NonFinite {
                param: Param::A0,
                region: None
            }
        );
    }
    // Any finite value, also negative (the plant's a21 is -450).
    assert!(try_ident(ident_with!(a0 = -450.0)).is_ok());
}

#[test]
fn rls_settings() {
    for p0 in [0.0, -1.0, NAN] {
        assert_eq!(
            ident_err(rls_criterion(0.5, p0, 100.0)),
            np(Param::P0),
            "p0 = {p0}"
        );
    }
    let order = ConfigError::OutOfRange { param: Param::PMax };
    for p_max in [1.0, 0.0, -3.0, NAN, INF] {
        assert_eq!(
            ident_err(rls_criterion(0.5, 2.0, p_max)),
            order,
            "p_max = {p_max}"
        );
    }
    for forgetting in [-0.1, NAN, INF] {
        assert_eq!(
            ident_err(rls_criterion(forgetting, 1.0, 100.0)),
            ConfigError::Negative {
                param: Param::Forgetting
            },
            "forgetting = {forgetting}"
        );
    }
    // Boundaries that are allowed: no forgetting, p_max = p0.
    assert!(try_ident(rls_criterion(0.0, 1.0, 100.0)).is_ok());
    assert!(try_ident(rls_criterion(0.5, 2.0, 2.0)).is_ok());
}

#[test]
fn certainty_equivalence_needs_the_identifier() {
    let incompatible = ConfigError::Incompatible {
        param: Param::MracInit,
    };
    for criterion in [Criterion::<f64>::paper(), Criterion::residual()] {
        let spec = SwitchSpec {
            criterion,
            mrac_init: MracInit::CertaintyEquivalence,
            ..SwitchSpec::identifier()
        };
        assert_eq!(
            Switch::try_new(ref_model(), pid_spec(), mrac_spec(), spec).unwrap_err(),
            incompatible
        );
    }
    // The identifier with the other initialisations is fine.
    for mrac_init in [MracInit::Continue, MracInit::Zero] {
        let spec = SwitchSpec {
            mrac_init,
            ..SwitchSpec::identifier()
        };
        assert!(Switch::try_new(ref_model::<f64>(), pid_spec(), mrac_spec(), spec).is_ok());
    }
}
