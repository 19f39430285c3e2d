//! Parameters: defaults, TOML form (`[plant.parameters]`), validation naming the bad key.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use pwlctl_actuator::{Model, ParamError, Parameters, ValveMode};

#[test]
fn empty_table_is_table_p_and_keys_override() {
    let p: Parameters = toml::from_str("").unwrap();
    assert_eq!(p, Parameters::default());
    let p: Parameters = toml::from_str("depth = 2400.0\nvalve_mode = \"flow\"\nu_min = -10.0\nw = 0.0\nopen_loop_hydraulics = true").unwrap();
    assert_eq!(p.valve_mode, ValveMode::Flow);
    assert!(p.open_loop_hydraulics);
    assert!((p.depth - 2400.0).abs() < 1e-12);
    assert!((p.m - 30.0).abs() < 1e-12);
    assert!(p.validate().is_ok());
    // open loop: p_T = p_sw + dp_check, below the closed-loop return only by the fluid column
    let d = p.derived();
    assert!((d.p_t - d.p_sw).abs() < 1e-6);
}

#[test]
fn unknown_keys_and_bad_modes_are_rejected() {
    let e = toml::from_str::<Parameters>("gamma = 1.0")
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field `gamma`"), "{e}");
    let e = toml::from_str::<Parameters>("valve_mode = \"servo\"")
        .unwrap_err()
        .to_string();
    assert!(e.contains("servo"), "{e}");
}

#[test]
fn validate_names_the_bad_parameter() {
    let cases: [(Parameters, &str); 9] = [
        (
            Parameters {
                m: -1.0,
                ..Parameters::default()
            },
            "m",
        ),
        (
            Parameters {
                beta: f64::NAN,
                ..Parameters::default()
            },
            "beta",
        ),
        (
            Parameters {
                w: -1e-3,
                ..Parameters::default()
            },
            "w",
        ),
        (
            Parameters {
                k_c: 0.0,
                ..Parameters::default()
            },
            "k_c",
        ),
        (
            Parameters {
                s1: 0.02,
                ..Parameters::default()
            },
            "s1",
        ),
        (
            Parameters {
                u_min: 10.0,
                ..Parameters::default()
            },
            "u_min",
        ),
        (
            Parameters {
                p_hpu: 1.0,
                ..Parameters::default()
            },
            "p_hpu",
        ),
        (
            Parameters {
                x_b: 0.7,
                ..Parameters::default()
            },
            "x_b",
        ),
        (
            Parameters {
                tau_v: f64::INFINITY,
                ..Parameters::default()
            },
            "tau_v",
        ),
    ];
    for (p, name) in cases {
        let e = p.validate().unwrap_err();
        let got = match &e {
            ParamError::NonFinite { name, .. }
            | ParamError::NotPositive { name, .. }
            | ParamError::Negative { name, .. }
            | ParamError::Inconsistent { name, .. } => *name,
        };
        assert_eq!(got, name, "{e}");
        assert!(e.to_string().contains(name));
        assert!(Model::new(p).is_err());
    }
    assert!(Parameters::default().validate().is_ok());
    assert!(Parameters::flow_default().validate().is_ok());
}

#[test]
fn equilibrium_errors_are_values() {
    use pwlctl_actuator::LinearError;
    use pwlctl_actuator::linear::equilibrium;
    let m = Model::new(Parameters::default()).unwrap();
    assert!(matches!(
        equilibrium(&m, -0.01),
        Err(LinearError::PositionOutOfStroke { .. })
    ));
    assert!(matches!(
        equilibrium(&m, f64::NAN),
        Err(LinearError::PositionOutOfStroke { .. })
    ));
    // a 30 MPa bore pressure on the stem adds 30e6 S2/A_p = 15 MPa: p0(L_s) = 38.4 MPa is below
    // p_s but needs u0 = 10 (38.4 - 13.3)/12 = 20.9 V > u_max
    let m = Model::new(Parameters {
        p_bore_rel: 30e6,
        ..Parameters::default()
    })
    .unwrap();
    assert!(matches!(
        equilibrium(&m, 0.1),
        Err(LinearError::CommandOutOfRange { .. })
    ));
    // 70 MPa: p0 = 23.4 + 35 MPa exceeds the supply p_s = 47.3 MPa
    let m = Model::new(Parameters {
        p_bore_rel: 70e6,
        ..Parameters::default()
    })
    .unwrap();
    assert!(matches!(
        equilibrium(&m, 0.1),
        Err(LinearError::PressureUnreachable { .. })
    ));
}

#[test]
fn flow_mode_needs_a_negative_lower_limit() {
    let p: Parameters = toml::from_str("valve_mode = \"flow\"").unwrap();
    let e = p.validate().unwrap_err();
    assert!(
        matches!(e, ParamError::Inconsistent { name: "u_min", .. }),
        "{e}"
    );
}
