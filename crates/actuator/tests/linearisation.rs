//! The equilibrium and linearisation against the specification's §4.3 tables and §3.1 static
//! map, and the Jacobians against central differences.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use approx::assert_relative_eq;
use pwlctl_actuator::linear::{equilibrium, linearise_at_x1, u_trim};
use pwlctl_actuator::{Model, Parameters, Reduction};

/// The specification's acceptance tolerance for its §4.3 numbers.
const SPEC_REL: f64 = 5e-3;

fn model() -> Model {
    Model::new(Parameters::default()).unwrap()
}

#[test]
fn derived_constants_match_table_p() {
    // Table P / §3.1 "Derived values" (rounded to 3-4 digits there).
    let d = Parameters::default().derived();
    assert_relative_eq!(d.r_lam, 2.892e6, max_relative = 1e-3);
    assert_relative_eq!(d.k_tur, 1.102e11, max_relative = 1e-3);
    assert_relative_eq!(d.p_sw, 15.078e6, max_relative = 1e-4);
    assert_relative_eq!(d.p_s, 47.298e6, max_relative = 1e-4);
    assert_relative_eq!(d.p_t, 13.298e6, max_relative = 1e-4);
    assert_relative_eq!(d.k_v, 1.7817e-7, max_relative = 1e-4);
    // c_c = 2·0.5·sqrt(5e8·30) = 122474 N s/m, quoted as 1.22e5 (3 digits: ±0.41 %)
    assert_relative_eq!(d.c_c, 1.22e5, max_relative = 4.1e-3);
    // guide-hole damping R_lam A_2² = 104 N s/m
    assert_relative_eq!(d.r_lam * d.a_2 * d.a_2, 104.0, max_relative = 2e-3);
}

#[test]
fn equilibrium_matches_static_map_and_hand_arithmetic() {
    let m = model();
    // Hand arithmetic of L1 at y0 = 40 mm: k(L0+y0) = 221e3*0.14 = 30940 N;
    // γ(0.04) = 229e3 - 6e3*σ(-5) = 229e3 - 6e3/(1 + e^5) = 229e3 - 40.1571 = 228959.843 N/m,
    // f = 9158.394 N; the hydrostatic terms sum to p_sw*A_p with
    // p_sw = 1025*9.80665*1500 = 15077724.4 Pa, so p0 = 40098.394/8e-3 + p_sw
    //   = 5012299.2 + 15077724.4 = 20090023.6 Pa (hand arithmetic to 0.1 Pa).
    let eq = equilibrium(&m, 0.04).unwrap();
    assert_relative_eq!(eq.p0, 20_090_023.6, max_relative = 1e-8);
    // §3.1 static map: y = 0 needs 17.85 MPa (3.79 V), 40 mm 20.09 MPa (5.658 V),
    // L_s 23.39 MPa (8.40 V); §2.7 gives u_trim = 5.6577 V, §4.1 u0(65 mm) = 6.7898 V.
    assert_relative_eq!(u_trim(&m).unwrap(), 5.6577, max_relative = 2e-5);
    assert_relative_eq!(
        equilibrium(&m, 0.065).unwrap().u0,
        6.7898,
        max_relative = 2e-5
    );
    let e0 = equilibrium(&m, 0.0).unwrap();
    // y = 0 by hand: p0 = k L0/A_p + p_sw = 22100/8e-3 + 15077724.4 = 17840224.4 Pa. The
    // specification quotes 17.85 MPa; 17.840 is the value of its own L1 (rounded up there).
    assert_relative_eq!(e0.p0, 17_840_224.4, max_relative = 1e-8);
    // L3: u0 = u_max (p0 - p_T)/p_nom + u_max atanh(xv0)/G_p, and |xv0| < x_u (the leak is
    // balanced inside the underlap), so |u0 - 10 (p0 - p_T)/12e6| <= atanh(0.01) = 0.0100 V:
    // y = 0: 10 (17840224.4 - 13297678.3)/12e6 = 3.78545 V (the specification's 3.79 V goes
    // with its 17.85 MPa).
    let spool_band = 0.010_000_3;
    assert!((e0.u0 - 3.785_455).abs() <= spool_band, "u0(0) = {}", e0.u0);
    let e1 = equilibrium(&m, 0.1).unwrap();
    // y = L_s by hand: (k(L0 + L_s) + γ2 L_s)/A_p + p_sw with σ(25) = 1 - 1.4e-11:
    // (44200 + 22300)/8e-3 + 15077724.4 = 23390224.4 Pa (quoted 23.39 MPa).
    assert_relative_eq!(e1.p0, 23_390_224.4, max_relative = 1e-8);
    // y = L_s: 10 (23390224.4 - 13297678.3)/12e6 = 8.41046 V (quoted 8.40 V).
    assert!(
        (e1.u0 - 8.410_455).abs() <= spool_band,
        "u0(L_s) = {}",
        e1.u0
    );
    // L2 holds: the valve flow balances the leakage.
    let leak = m.parameters().c_l * (eq.p0 - m.derived().p_sw);
    assert_relative_eq!(m.valve_flow(eq.p0, eq.xv0).0, leak, epsilon = 1e-18);
    // and the state is a rest point of the full model (F_c does not matter at v = 0).
    let f = m.rhs(&eq.state(), eq.u0, eq.mode);
    assert!(
        f[1].abs() < 1e-9 && f[2].abs() < 1e-3 && f[3].abs() < 1e-9,
        "{f:?}"
    );
}

#[test]
fn static_map_is_strictly_increasing() {
    // §5.4 (6): u0(y) strictly increasing on 200 points of the stroke.
    let m = model();
    let mut prev = f64::NEG_INFINITY;
    for i in 0..200 {
        let y = 0.1 * f64::from(i) / 199.0;
        let u0 = equilibrium(&m, y).unwrap().u0;
        assert!(u0 > prev, "u0({y}) = {u0} <= {prev}");
        prev = u0;
    }
}

#[test]
fn full_linearisation_eigenvalues_match_spec() {
    // §4.3: -8.54, -89.9, -36.2 ± 1421.7j at x1 = 0.
    let lin = linearise_at_x1(&model(), 0.0).unwrap();
    let ev = lin.eigenvalues();
    assert_relative_eq!(ev[0].re, -8.54, max_relative = SPEC_REL);
    assert!(ev[0].im.abs() < 1e-9);
    assert_relative_eq!(ev[1].re, -89.9, max_relative = SPEC_REL);
    assert_relative_eq!(ev[2].re, -36.2, max_relative = SPEC_REL);
    assert_relative_eq!(ev[2].im.abs(), 1421.7, max_relative = SPEC_REL);
    assert_relative_eq!(ev[3].im, -ev[2].im, max_relative = 1e-9);
    let fast = pwlctl_actuator::linear::fastest_eigenvalue(&model()).unwrap();
    assert_relative_eq!(fast.re, lin.fastest_eigenvalue().re, max_relative = 1e-12);
    assert_relative_eq!(
        fast.norm(),
        (36.2f64.powi(2) + 1421.7f64.powi(2)).sqrt(),
        max_relative = SPEC_REL
    );
}

#[test]
fn reductions_match_spec_tables() {
    // §4.3 table (a21, a22, b2, c2) and DC gains 0.2136 / 0.2161.
    let m = model();
    let ut = u_trim(&m).unwrap();
    let l1 = linearise_at_x1(&m, 0.0).unwrap();
    let l2 = linearise_at_x1(&m, 0.25).unwrap();
    let cases = [
        (
            l1.reduce(Reduction::Residualised, ut).unwrap(),
            [-14972.0, -1905.8, 3197.9, 0.0],
        ),
        (
            l2.reduce(Reduction::Residualised, ut).unwrap(),
            [-14797.0, -1878.9, 3198.1, 78.4],
        ),
        (
            l1.reduce(Reduction::Dominant, ut).unwrap(),
            [-768.07, -98.487, 164.05, 0.0],
        ),
        (
            l2.reduce(Reduction::Dominant, ut).unwrap(),
            [-768.90, -98.469, 166.19, 4.08],
        ),
    ];
    for (r, want) in cases {
        assert_relative_eq!(r.a21, want[0], max_relative = SPEC_REL);
        assert_relative_eq!(r.a22, want[1], max_relative = SPEC_REL);
        assert_relative_eq!(r.b2, want[2], max_relative = SPEC_REL);
        // c2 is a small difference of two large numbers: 0.5 % of the larger term.
        let scale = (r.a21 * 0.25).abs();
        assert!(
            (r.c2 - want[3]).abs() <= SPEC_REL * scale.max(1.0),
            "c2 {} vs {}",
            r.c2,
            want[3]
        );
    }
    assert_relative_eq!(l1.dc_gain().unwrap(), 0.2136, max_relative = SPEC_REL);
    assert_relative_eq!(l2.dc_gain().unwrap(), 0.2161, max_relative = SPEC_REL);
    // D2 keeps the two slowest eigenvalues: -8.54, -89.95 / -8.55, -89.92.
    let d1 = l1.reduce(Reduction::Dominant, ut).unwrap();
    assert_relative_eq!(d1.poles[1].re, -8.54, max_relative = SPEC_REL);
    assert_relative_eq!(d1.poles[0].re, -89.95, max_relative = SPEC_REL);
    // D2 reproduces the exact DC gain by construction.
    assert_relative_eq!(d1.dc_gain, l1.dc_gain().unwrap(), max_relative = 1e-12);
}

#[test]
fn matching_gains_match_spec() {
    // §4.3: with the paper's reference models A_m = [[0,1],[-10,-5]] (region 1),
    // [[0,1],[-5,-5]] (region 2), b_m = [0, 2]: F0 = [4.621, 0.5699], K0 = 0.01219 (D2,
    // region 1), F0 = [4.597, 0.5624], K0 = 0.01203 (region 2); R2 region 1 F0 = [4.679, 0.5944],
    // K0 = 6.25e-4.
    let m = model();
    let ut = u_trim(&m).unwrap();
    let l1 = linearise_at_x1(&m, 0.0).unwrap();
    let l2 = linearise_at_x1(&m, 0.25).unwrap();
    let (f, k) = l1
        .reduce(Reduction::Dominant, ut)
        .unwrap()
        .matching_gains([-10.0, -5.0], 2.0)
        .unwrap();
    assert_relative_eq!(f[0], 4.621, max_relative = SPEC_REL);
    assert_relative_eq!(f[1], 0.5699, max_relative = SPEC_REL);
    assert_relative_eq!(k, 0.01219, max_relative = SPEC_REL);
    let (f, k) = l2
        .reduce(Reduction::Dominant, ut)
        .unwrap()
        .matching_gains([-5.0, -5.0], 2.0)
        .unwrap();
    assert_relative_eq!(f[0], 4.597, max_relative = SPEC_REL);
    assert_relative_eq!(f[1], 0.5624, max_relative = SPEC_REL);
    assert_relative_eq!(k, 0.01203, max_relative = SPEC_REL);
    let (f, k) = l1
        .reduce(Reduction::Residualised, ut)
        .unwrap()
        .matching_gains([-10.0, -5.0], 2.0)
        .unwrap();
    assert_relative_eq!(f[0], 4.679, max_relative = SPEC_REL);
    assert_relative_eq!(f[1], 0.5944, max_relative = SPEC_REL);
    assert_relative_eq!(k, 6.25e-4, max_relative = SPEC_REL);
}

#[test]
fn r2_matches_analytic_form() {
    // §4.2: a21 = -(k + γ + y0 γ'(y0))/m exactly (the residualisation only moves damping and
    // gain); in region 1 a21 m = -449.2 kN/m, region 2 -443.9 kN/m (§4.3).
    let m = model();
    let ut = u_trim(&m).unwrap();
    let par = m.parameters();
    for (x1, want) in [(0.0, -449.2e3), (0.25, -443.9e3)] {
        let lin = linearise_at_x1(&m, x1).unwrap();
        let r = lin.reduce(Reduction::Residualised, ut).unwrap();
        let y0 = m.position_of(x1);
        let (g, dg) = m.gamma(y0, pwlctl_actuator::Region::One);
        // x1-scaling leaves a21 unchanged (both rows scale by 1/L_s)
        assert_relative_eq!(r.a21, -(par.k + g + y0 * dg) / par.m, max_relative = 1e-3);
        assert_relative_eq!(r.a21 * par.m, want, max_relative = SPEC_REL);
    }
}

#[test]
fn flow_mode_linearisation_matches_spec() {
    // §4.3 flow-control variant: poles -0.0053, -100, -35 ± 1385j; D2 region 1
    // A = [[0,1],[-0.527,-100.0]], b2 = 17.28.
    let m = Model::new(Parameters::flow_default()).unwrap();
    let ut = u_trim(&m).unwrap();
    let lin = linearise_at_x1(&m, 0.0).unwrap();
    let ev = lin.eigenvalues();
    assert_relative_eq!(ev[0].re, -0.0053, max_relative = 2e-2); // quoted to 2 digits
    assert_relative_eq!(ev[1].re, -100.0, max_relative = SPEC_REL);
    assert_relative_eq!(ev[2].im.abs(), 1385.0, max_relative = SPEC_REL);
    let d = lin.reduce(Reduction::Dominant, ut).unwrap();
    assert_relative_eq!(d.a21, -0.527, max_relative = SPEC_REL);
    assert_relative_eq!(d.a22, -100.0, max_relative = SPEC_REL);
    assert_relative_eq!(d.b2, 17.28, max_relative = SPEC_REL);
}

/// Central-difference Jacobian with the steps of §4.1 step 2 scaled down.
fn fd_jac(
    m: &Model,
    z: &pwlctl_actuator::State,
    u: f64,
    d: pwlctl_actuator::Discrete,
) -> (nalgebra::Matrix4<f64>, nalgebra::Vector4<f64>) {
    let h = [1e-8, 1e-8, 0.1, 1e-8];
    let mut j = nalgebra::Matrix4::zeros();
    for c in 0..4 {
        let mut zp = *z;
        let mut zm = *z;
        zp[c] += h[c];
        zm[c] -= h[c];
        let col = (m.rhs(&zp, u, d) - m.rhs(&zm, u, d)) / (2.0 * h[c]);
        j.set_column(c, &col);
    }
    let hu = 1e-6;
    let b = (m.rhs(z, u + hu, d) - m.rhs(z, u - hu, d)) / (2.0 * hu);
    (j, b)
}

#[test]
fn analytic_jacobian_matches_central_differences() {
    use pwlctl_actuator::{Contact, Discrete, Region, State};
    let base = Parameters::default();
    let flow = Parameters::flow_default();
    let sharp = Parameters {
        w: 0.0,
        ..Parameters::default()
    };
    let free1 = Discrete {
        contact: Contact::Free,
        region: Region::One,
    };
    let free2 = Discrete {
        contact: Contact::Free,
        region: Region::Two,
    };
    let closed = Discrete {
        contact: Contact::Closed,
        region: Region::One,
    };
    let open = Discrete {
        contact: Contact::Open,
        region: Region::Two,
    };
    // states away from kinks: moving, inside and outside the underlap, near the blend, in
    // stop contact (penetrating and pushing)
    let cases = [
        (&base, State::new(0.049, 0.02, 20.5e6, 0.004), 5.9, free1),
        (&base, State::new(0.05, -0.05, 19.0e6, -0.3), 4.0, free1),
        (&base, State::new(0.03, 3e-5, 21.0e6, 0.02), 6.0, free1), // inside the tanh friction
        (&flow, State::new(0.06, 0.1, 22.0e6, 0.5), 3.0, free2),
        (&sharp, State::new(0.07, 0.01, 23.0e6, 0.1), 7.0, free2),
        (&base, State::new(-5e-5, -0.01, 17.0e6, -0.5), 0.5, closed),
        (&base, State::new(0.10005, 0.01, 25.0e6, 0.2), 9.5, open),
        (&base, State::new(0.04, 0.0, 20.0e6, 0.0), 12.0, free1), // saturated command
    ];
    for (p, z, u, d) in cases {
        let m = Model::new(p.clone()).unwrap();
        let (_, j, b) = m.rhs_jac(&z, u, d);
        let (jf, bf) = fd_jac(&m, &z, u, d);
        for r in 0..4 {
            let row_scale = (0..4)
                .map(|c| (jf[(r, c)] * [1e-3, 1e-2, 1e6, 1.0][c]).abs())
                .fold(0.0, f64::max);
            for c in 0..4 {
                let scaled = (j[(r, c)] - jf[(r, c)]).abs() * [1e-3, 1e-2, 1e6, 1.0][c];
                // a typical perturbation size per column; finite-difference error is O(h²)
                assert!(
                    scaled <= 1e-5 * row_scale.max(1e-30),
                    "d f{r}/d z{c}: {} vs {} at {z:?}",
                    j[(r, c)],
                    jf[(r, c)]
                );
            }
            assert!(
                (b[r] - bf[r]).abs() <= 1e-6 * bf[r].abs().max(1e-12 * row_scale),
                "df{r}/du: {} vs {}",
                b[r],
                bf[r]
            );
        }
    }
}

#[test]
fn linearisation_matches_python_reference() {
    // tests/data/reference/linearization.json (independent Python implementation; its Jacobian
    // is by central differences with h = (1e-7 m, 1e-7 m/s, 1 Pa, 1e-7), so agreement is to the
    // differences' truncation error, about 1e-6 of each row's scale).
    let path = format!(
        "{}/tests/data/reference/linearization.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let m = model();
    let adapter = pwlctl_actuator::Adapter::new(&m).unwrap();
    assert_relative_eq!(
        adapter.u_trim,
        j["u_trim"].as_f64().unwrap(),
        max_relative = 1e-12
    );
    for (key, x1) in [("region1", 0.0), ("region2", 0.25)] {
        let r = &j["regions"][key];
        let lin = linearise_at_x1(&m, x1).unwrap();
        assert_relative_eq!(lin.eq.p0, r["p0"].as_f64().unwrap(), max_relative = 1e-12);
        assert_relative_eq!(lin.eq.xv0, r["xv0"].as_f64().unwrap(), max_relative = 1e-9);
        assert_relative_eq!(lin.eq.u0, r["u0"].as_f64().unwrap(), max_relative = 1e-12);
        for row in 0..4 {
            let want: Vec<f64> = r["A_scaled"][row]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect();
            let scale = want.iter().fold(0.0f64, |a, x| a.max(x.abs()));
            for (col, w) in want.iter().enumerate() {
                assert!(
                    (lin.a_scaled[(row, col)] - w).abs() <= 1e-6 * scale,
                    "{key} A[{row},{col}] {} vs {w}",
                    lin.a_scaled[(row, col)]
                );
            }
        }
        for (kind, name) in [(Reduction::Residualised, "R2"), (Reduction::Dominant, "D2")] {
            let red = lin.reduce(kind, adapter.u_trim).unwrap();
            for (got, field) in [(red.a21, "a21"), (red.a22, "a22"), (red.b2, "b2")] {
                assert_relative_eq!(got, r[name][field].as_f64().unwrap(), max_relative = 1e-5);
            }
        }
    }
}
