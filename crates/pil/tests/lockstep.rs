//! The lock-step comparison finds a one-ulp difference in a command, at the sample where it
//! happens (a check that can fail: a PIL run that reports "bit-identical" is believed because of
//! this test). No QEMU.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use pwlctl_core::block::Method;
use pwlctl_pil::closed_loop::run_loop;
use pwlctl_pil::run::Lockstep;
use pwlctl_sim::build::{self, ControlError, ControlOutput, SampledController};
use pwlctl_sim::scenario::{ControllerKind, Scenario};

fn scenario() -> Scenario {
    Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/sine-eq45.toml"))
        .unwrap()
}

/// The host's controller with the last bit of `u` flipped at sample `at`.
struct OneUlpOff {
    inner: Box<dyn SampledController<f32>>,
    k: usize,
    at: usize,
}

impl SampledController<f32> for OneUlpOff {
    fn states(&self) -> usize {
        self.inner.states()
    }
    fn step(&mut self, r: f32, x: &[f32], dt: f32) -> Result<ControlOutput<f32>, ControlError> {
        let mut o = self.inner.step(r, x, dt)?;
        if self.k == self.at {
            o.u = f32::from_bits(o.u.to_bits() ^ 1);
        }
        self.k += 1;
        Ok(o)
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
}

fn host(sc: &Scenario) -> Box<dyn SampledController<f32>> {
    build::sampled_controller::<f32>(sc, ControllerKind::Mrac, Method::Rk4).unwrap()
}

#[test]
fn identical_controllers_do_not_differ() {
    let sc = scenario();
    let mut target = host(&sc);
    let mut ls = Lockstep::new(target.as_mut(), host(&sc));
    let run = run_loop::<f32>(&sc, &mut ls).unwrap();
    assert_eq!(ls.k, run.trace.len());
    assert_eq!(ls.mismatches, 0);
    assert!(ls.first.is_empty());
}

#[test]
fn a_one_ulp_difference_is_found_where_it_happens() {
    let sc = scenario();
    let mut target = OneUlpOff {
        inner: host(&sc),
        k: 0,
        at: 100,
    };
    let mut ls = Lockstep::new(&mut target, host(&sc));
    run_loop::<f32>(&sc, &mut ls).unwrap();
    // Both controllers see the same (perturbed) plant afterwards and agree again: one sample.
    assert_eq!(ls.mismatches, 1);
    assert_eq!(ls.first[0].k, 100, "{:?}", ls.first);
    assert!(ls.first[0].what.contains("u="), "{}", ls.first[0].what);
}
