//! Robustness on the subsea actuator perturbs its physical parameters (`beta`, `f_c`, `m`,
//! `gamma1`, `gamma2`) through the scenario file and keeps the nominal trim.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use approx::assert_relative_eq;
use pwlctl_sim::plant::PlantModel;
use pwlctl_sim::scenario::Scenario;
use pwlctl_studies::robustness::{ACTUATOR_PARAMETERS, perturb_actuator};

fn case1() -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/actuator/case1-pi.toml"),
    )
    .unwrap()
}

#[test]
fn perturbed_parameters_are_scaled_and_the_trim_is_nominal() {
    let sc = case1();
    let factors = [1.1, 0.8, 1.2, 0.9, 1.05];
    assert_eq!(factors.len(), ACTUATOR_PARAMETERS.len());
    let p = perturb_actuator(&sc, &factors).unwrap();
    let (PlantModel::Actuator(a), PlantModel::Actuator(b)) = (&sc.plant, &p.plant) else {
        panic!("not the actuator");
    };
    let (pa, pb) = (a.model.parameters(), b.model.parameters());
    // Table P: beta 1e9 Pa, F_c 1500 N, m 30 kg, gamma1 229e3, gamma2 223e3 N/m.
    assert_relative_eq!(pb.beta, 1.1e9, max_relative = 1e-12);
    assert_relative_eq!(pb.f_c, 1200.0, max_relative = 1e-12);
    assert_relative_eq!(pb.m, 36.0, max_relative = 1e-12);
    assert_relative_eq!(pb.gamma1, 0.9 * 229e3, max_relative = 1e-12);
    assert_relative_eq!(pb.gamma2, 1.05 * 223e3, max_relative = 1e-12);
    assert_relative_eq!(pb.k, pa.k);
    // The controllers' trim stays the nominal one; the plant starts at rest at its own
    // equilibrium (gamma1 changed, so u0 at x1 = 0 moved).
    assert_relative_eq!(b.adapter.u_trim, a.adapter.u_trim);
    let moved = (b.u_rest.unwrap() - a.u_rest.unwrap()).abs();
    assert!(moved > 1e-3, "u_rest moved by {moved}");
}

#[test]
fn a_pwl_plant_is_not_an_actuator() {
    let sc = Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/paper/eq43-case1.toml"),
    )
    .unwrap();
    let e = perturb_actuator(&sc, &[1.0; 5]).unwrap_err();
    assert_eq!(e.key, "plant.kind");
}
