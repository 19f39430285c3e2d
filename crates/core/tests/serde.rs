//! The `serde` feature: configurations round-trip through JSON, the enums use the scenario
//! file's words, and a deserialised configuration cannot bypass validation.
//!
//! Run with `cargo test -p pwlctl-core --features serde --test serde`.
#![cfg(feature = "serde")]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use common::{mrac_spec, pid_spec, ref_model};
use pwlctl_core::prelude::*;
use pwlctl_core::switch::Criterion;

#[test]
fn switch_spec_round_trips() {
    // JSON has no infinity: the specs here use a finite time-out T_max (TOML, the scenario
    // format, writes `inf`; see `infinite_values_do_not_pass_through_json`).
    let Criterion::Identifier {
        eps_id,
        lambda,
        gamma,
        b_min,
        a0,
        b0,
        ..
    } = Criterion::<f64>::identifier()
    else {
        panic!("identifier() is not the identifier criterion");
    };
    let rls = Criterion::Identifier {
        eps_id,
        lambda,
        gamma,
        b_min,
        a0,
        b0,
        rls: Some(Rls {
            forgetting: 0.5,
            p0: 10.0,
            p_max: 100.0,
        }),
    };
    for spec in [
        SwitchSpec::<f64> {
            t_max: 3.0,
            ..SwitchSpec::paper()
        },
        SwitchSpec {
            t_max: 3.0,
            criterion: Criterion::Residual {
                eps_u: Some(0.25),
                eps_rel: 0.05,
                u_floor: 1.0,
            },
            ..SwitchSpec::residual()
        },
        SwitchSpec {
            criterion: rls,
            latch: Latch::RestartOnEntry,
            t_max: 2.5,
            ..SwitchSpec::identifier()
        },
    ] {
        let text = serde_json::to_string(&spec).unwrap();
        let back: SwitchSpec<f64> = serde_json::from_str(&text).unwrap();
        // Structural equality of the decoded value: JSON's shortest round-trip numbers are exact.
        assert!(back == spec, "{text}");
    }
}

#[test]
fn switch_spec_uses_the_scenario_words() {
    let text = serde_json::to_string(&SwitchSpec::<f64>::identifier()).unwrap();
    for word in ["\"identifier\"", "\"latched\"", "\"certainty_equivalence\""] {
        assert!(text.contains(word), "{word} missing in {text}");
    }
}

#[test]
fn infinite_values_do_not_pass_through_json() {
    // T_max = +inf (no time-out) has no JSON number: serde_json writes null and refuses to read
    // it back as a number, an error rather than a silently different value.
    let text = serde_json::to_string(&SwitchSpec::<f64>::paper()).unwrap();
    assert!(text.contains("\"t_max\":null"), "{text}");
    assert!(serde_json::from_str::<SwitchSpec<f64>>(&text).is_err());
}

#[test]
fn reference_model_and_specs_round_trip() {
    let rm = ref_model::<f64>();
    let text = serde_json::to_string(&rm).unwrap();
    let back: ReferenceModel<f64, 2, 2, 1> = serde_json::from_str(&text).unwrap();
    assert!(back == rm, "{text}");
    // A single-region partition: its unused half-space row (bound +inf) is written as 0.
    let single = ReferenceModel::<f64, 2, 2, 1>::try_new(
        Partition::single(),
        common::am(),
        common::bm(),
        RefRegionSource::PlantState,
    )
    .unwrap();
    let text = serde_json::to_string(&single).unwrap();
    let back: ReferenceModel<f64, 2, 2, 1> = serde_json::from_str(&text).unwrap();
    assert!(back == single, "{text}");
    // Finite filter and limits: JSON has no infinity (the defaults are +-inf).
    let pid = PidSpec {
        derivative_filter: 100.0,
        u_min: -10.0,
        u_max: 10.0,
        anti_windup: AntiWindup::BackCalculation { tracking_time: 0.3 },
        integrator: IntegratorPolicy::ResetOnEntry,
        ..pid_spec::<f64>()
    };
    let back: PidSpec<f64, 2, 2> =
        serde_json::from_str(&serde_json::to_string(&pid).unwrap()).unwrap();
    assert!(back == pid);
    // MracSpec's bounds are finite here (+-1000), so JSON holds every field.
    let mrac = mrac_spec::<f64>();
    let back: MracSpec<f64, 2, 2> =
        serde_json::from_str(&serde_json::to_string(&mrac).unwrap()).unwrap();
    assert!(back == mrac);
}

#[test]
fn non_hurwitz_reference_model_is_refused() {
    let mut v: serde_json::Value = serde_json::to_value(ref_model::<f64>()).unwrap();
    // A_m of region 2, stored column-major: [a11, a21, a12, a22] = [0, -5, 1, -5]. Setting
    // a21 = +5 gives [[0, 1], [5, -5]], characteristic polynomial s^2 + 5 s - 5 with a root
    // at (-5 + sqrt(45)) / 2 > 0: not Hurwitz.
    v["a"][1][1] = serde_json::json!(5.0);
    let err = serde_json::from_value::<ReferenceModel<f64, 2, 2, 1>>(v).unwrap_err();
    let expected = ConfigError::NotHurwitz { region: 1 }.to_string();
    assert!(err.to_string().contains(&expected), "{err}");
}

#[test]
fn malformed_partition_is_refused() {
    let mut v: serde_json::Value = serde_json::to_value(ref_model::<f64>()).unwrap();
    v["partition"]["count"] = serde_json::json!(3);
    let err = serde_json::from_value::<ReferenceModel<f64, 2, 2, 1>>(v).unwrap_err();
    assert!(err.to_string().contains("3 regions requested"), "{err}");
    // A region claiming more half-spaces than its capacity H = 1.
    let mut v: serde_json::Value = serde_json::to_value(ref_model::<f64>()).unwrap();
    v["partition"]["regions"][0]["used"] = serde_json::json!(2);
    let err = serde_json::from_value::<ReferenceModel<f64, 2, 2, 1>>(v).unwrap_err();
    assert!(err.to_string().contains("more than 1 half-spaces"), "{err}");
    // An array of the wrong length.
    let mut v: serde_json::Value = serde_json::to_value(ref_model::<f64>()).unwrap();
    v["b"] = serde_json::json!([[0.0, 2.0]]);
    assert!(serde_json::from_value::<ReferenceModel<f64, 2, 2, 1>>(v).is_err());
}

#[test]
fn enum_words_match_as_str() {
    fn word<E: serde::Serialize>(e: E) -> String {
        serde_json::to_value(e)
            .unwrap()
            .as_str()
            .unwrap()
            .to_owned()
    }
    for s in [Stage::Pid, Stage::Mrac] {
        assert_eq!(word(s), s.as_str());
    }
    for p in [
        IntegratorPolicy::Shared,
        IntegratorPolicy::PerRegion,
        IntegratorPolicy::ResetOnEntry,
    ] {
        assert_eq!(word(p), p.as_str());
    }
    assert_eq!(IntegratorPolicy::ResetOnEntry.as_str(), "reset");
    for k in [
        AntiWindupKind::None,
        AntiWindupKind::Clamping,
        AntiWindupKind::BackCalculation,
    ] {
        assert_eq!(word(k), k.as_str());
    }
    assert_eq!(AntiWindupKind::BackCalculation.as_str(), "back_calculation");
    for k in [ParamSharing::PerRegion, ParamSharing::Shared] {
        assert_eq!(word(k), k.as_str());
    }
    for k in CriterionKind::ALL {
        assert_eq!(word(k), k.as_str());
    }
    for k in [EstimatorKind::Gradient, EstimatorKind::Rls] {
        assert_eq!(word(k), k.as_str());
    }
    for k in [Latch::Latched, Latch::RestartOnEntry] {
        assert_eq!(word(k), k.as_str());
    }
    for k in [
        MracInit::Continue,
        MracInit::Zero,
        MracInit::CertaintyEquivalence,
    ] {
        assert_eq!(word(k), k.as_str());
    }
    for k in [RefRegionSource::ReferenceState, RefRegionSource::PlantState] {
        assert_eq!(word(k), k.as_str());
    }
    assert_eq!(RefRegionSource::ReferenceState.as_str(), "reference");
    for k in [Method::Euler, Method::Rk4] {
        assert_eq!(word(k), k.as_str());
    }
    let from: Latch = serde_json::from_str("\"restart_on_entry\"").unwrap();
    assert_eq!(from, Latch::RestartOnEntry);
    assert!(serde_json::from_str::<Latch>("\"RestartOnEntry\"").is_err());
}

#[test]
fn defaults_are_the_documented_ones() {
    assert_eq!(Stage::default().as_str(), "pid");
    assert_eq!(IntegratorPolicy::default().as_str(), "shared");
    assert_eq!(AntiWindupKind::default().as_str(), "clamping");
    assert_eq!(
        AntiWindup::<f64>::default().kind(),
        AntiWindupKind::Clamping
    );
    assert_eq!(ParamSharing::default().as_str(), "per_region");
    assert_eq!(CriterionKind::default().as_str(), "paper");
    assert_eq!(EstimatorKind::default().as_str(), "gradient");
    assert_eq!(Latch::default().as_str(), "latched");
    assert_eq!(MracInit::default().as_str(), "continue");
    assert_eq!(RefRegionSource::default().as_str(), "reference");
    assert_eq!(Method::default().as_str(), "rk4");
    assert_eq!(
        Criterion::<f64>::identifier().kind(),
        CriterionKind::Identifier
    );
    assert_eq!(
        Criterion::<f64>::identifier().estimator(),
        Some(EstimatorKind::Gradient)
    );
}
