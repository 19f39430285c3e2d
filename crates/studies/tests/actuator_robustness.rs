//! Studies on the nonlinear subsea actuator: a `percent` draw on a physical parameter the file
//! leaves at its Table P default perturbs that default, and `pwlctl robustness`'s preset
//! perturbs the documented physical parameters with the controllers' trim kept nominal.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use approx::assert_relative_eq;
use pwlctl_sim::plant::PlantModel;
use pwlctl_sim::scenario::Scenario;
use pwlctl_studies::robustness::{self, ACTUATOR_UNCERTAIN};
use pwlctl_studies::study::Study;
use toml::Value;

fn example(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").join(p)
}

/// Relative tolerance of a product of two doubles recomputed in another order.
const ROUNDING: f64 = 1e-14;

/// The draws of SplitMix64 as `1 + U(-0.2, 0.2)` factors, from an independent computation (a
/// Python transcription of Vigna's splitmix64.c, `u = (x >> 11) / 2^53`, factor
/// `0.8 + 0.4 u`). Seed 0: the first output is 0xE220A8397B1DCDAF (the published reference),
/// `u = 0.8833108082136426`, factor 1.153324323285457. Seed 1: the first five.
const SEED0_FIRST: f64 = 1.153_324_323_285_457;
const SEED1: [f64; 5] = [
    1.026_624_630_068_912_4,
    1.098_312_702_905_080_5,
    1.188_401_101_434_718_7,
    0.977_743_686_822_308_8,
    0.977_705_880_330_543_3,
];
/// Table P (§3.1 of the actuator's specification): beta, F_c, m, gamma1, gamma2.
const TABLE_P: [f64; 5] = [1.0e9, 1.5e3, 30.0, 229e3, 223e3];

fn params(sc: &Scenario) -> pwlctl_actuator::Parameters {
    match &sc.plant {
        PlantModel::Actuator(a) => a.model.parameters().clone(),
        PlantModel::Pwl(_) => panic!("not the actuator"),
    }
}

fn u_trim(sc: &Scenario) -> f64 {
    match &sc.plant {
        PlantModel::Actuator(a) => a.adapter.u_trim,
        PlantModel::Pwl(_) => panic!("not the actuator"),
    }
}

#[test]
fn a_percent_draw_on_a_default_parameter_perturbs_the_default() {
    let base = example("examples/actuator/case1-switch.toml");
    let text = format!(
        r#"
scenario = "{}"
variants = ["pid", "mrac"]
seed = 0
samples = 1
[[param]]
key = "plant.parameters.beta"
percent = 20
"#,
        base.display().to_string().replace('\\', "/")
    );
    let st = Study::from_text(&text, "t.toml", "t", None).unwrap();
    // The file does not write beta: its nominal value is Table P's 1 GPa.
    assert!(st.base.value_at("plant.parameters.beta").is_none());
    assert_relative_eq!(st.params[0].nominal[0], 1.0e9, max_relative = ROUNDING);
    let (pv, _) = st.point(0);
    let Value::Float(beta) = pv.edits[0].1 else {
        panic!("{:?}", pv.edits)
    };
    assert_relative_eq!(beta, 1.0e9 * SEED0_FIRST, max_relative = ROUNDING);
    // ... and the run's plant is built with it.
    let (sc, _, cells) = st.scenario_of(0).unwrap();
    assert_relative_eq!(
        params(&sc).beta,
        1.0e9 * SEED0_FIRST,
        max_relative = ROUNDING
    );
    assert_eq!(cells.len(), 1);
    // A key with neither a value nor a default is still an error naming it.
    let bad = text.replace("plant.parameters.beta", "plant.parameters.no_such_key");
    let e = Study::from_text(&bad, "t.toml", "t", None).unwrap_err();
    assert!(e.to_string().contains("no_such_key"), "{e}");
}

#[test]
fn robustness_on_the_actuator_perturbs_its_physical_parameters() {
    // Two plants x two variants, 3 s of Case 1 (the first move, r = +1).
    let path = example("examples/actuator/case1-switch.toml");
    let base = Scenario::load(&path)
        .unwrap()
        .with_overrides(&[("simulation.t_end".into(), Value::Float(3.0))])
        .unwrap();
    let nominal_trim = u_trim(&base);
    let labels = ["pid".to_string(), "mrac".to_string()];
    let st = robustness::preset(&base, &path, "", &labels, 2, 0.2, 1).unwrap();
    let names: Vec<&str> = st.params.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ACTUATOR_UNCERTAIN);
    for (p, want) in st.params.iter().zip(TABLE_P) {
        assert_relative_eq!(p.nominal[0], want, max_relative = ROUNDING);
    }
    // Plant 0 (seed 1): each parameter is its Table P value times its own factor, drawn in
    // the order of ACTUATOR_UNCERTAIN; the controllers keep the nominal trim, while the
    // plant's own equilibrium command at y_off moves with gamma1.
    let (sc, _, _) = st.scenario_of(0).unwrap();
    let p = params(&sc);
    let got = [p.beta, p.f_c, p.m, p.gamma1, p.gamma2];
    for ((g, n), f) in got.iter().zip(TABLE_P).zip(SEED1) {
        assert_relative_eq!(*g, n * f, max_relative = ROUNDING);
    }
    assert_relative_eq!(u_trim(&sc), nominal_trim, max_relative = ROUNDING);
    let PlantModel::Actuator(a) = &sc.plant else {
        panic!()
    };
    let own = pwlctl_actuator::Adapter::new(&a.model).unwrap().u_trim;
    assert!(
        (own - nominal_trim).abs() > 1e-3,
        "the perturbed plant's trim {own} V should differ from the nominal {nominal_trim} V"
    );
    // The four runs complete, and the two plants give different results.
    let rows = st.run_many(&[0, 1, 2, 3], Some(1), &|| {}).unwrap();
    let rob = robustness::from_rows(&st, &rows, 0.2);
    assert_eq!(rob.failures, vec![0, 0]);
    let pid = |k: usize| rob.results[k].mse[0][0];
    assert!(pid(0).is_finite() && pid(1).is_finite());
    assert!(
        (pid(0) - pid(1)).abs() > 1e-3 * pid(0),
        "{} {}",
        pid(0),
        pid(1)
    );
}

/// `examples/studies/actuator-physical.toml` is the preset's study written as a file: the same
/// plants (every perturbed parameter and the pinned trim) at every point.
#[test]
fn the_example_study_is_the_preset() {
    let file = Study::load(&example("examples/studies/actuator-physical.toml")).unwrap();
    let path = example("examples/actuator/case1-switch.toml");
    let base = Scenario::load(&path).unwrap();
    let labels: Vec<String> = ["pid", "mrac", "switch", "switch:identifier"]
        .iter()
        .map(|s| (*s).to_string())
        .collect();
    let preset = robustness::preset(&base, &path, "", &labels, 20, 0.2, 1).unwrap();
    assert_eq!(file.runs(), preset.runs());
    for i in [0, 5, 42, 79] {
        let (a, ka, _) = file.scenario_of(i).unwrap();
        let (b, kb, _) = preset.scenario_of(i).unwrap();
        assert_eq!(ka, kb);
        let five = |p: pwlctl_actuator::Parameters| [p.beta, p.f_c, p.m, p.gamma1, p.gamma2];
        for (x, y) in five(params(&a)).iter().zip(five(params(&b))) {
            assert_relative_eq!(*x, y, max_relative = ROUNDING);
        }
        assert_relative_eq!(u_trim(&a), u_trim(&b), max_relative = ROUNDING);
    }
}
