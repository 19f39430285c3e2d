//! The configuration encoding (no QEMU): the host's validated `f32` controller (capacities
//! `L = H = 8`), encoded and decoded into the firmware's small capacities, steps bit for bit
//! like the host's controller in the whole closed loop; malformed configurations are refused
//! with an error, never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use nalgebra::SVector;
use pwlctl_core::block::{Block, Method, Sampled};
use pwlctl_pil::closed_loop::run_loop;
use pwlctl_pil::proto::{self, Built, DecodeError};
use pwlctl_pil::run::{encode, sampled_variant};
use pwlctl_sim::build::{self, ControlError, ControlOutput, SampledController};
use pwlctl_sim::scenario::{ControllerKind, Scenario};

fn load(rel: &str) -> Scenario {
    let sc = Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(rel),
    )
    .unwrap();
    match sc.simulation.solver {
        pwlctl_sim::scenario::SolverSettings::Sampled { .. } => sc,
        _ => sampled_variant(&sc, 10).unwrap(),
    }
}

/// What the firmware does with a decoded controller, on the host: `Sampled::step` and the same
/// conversion to the interface as the firmware's `T_OUTPUT` (regions 0-based on the wire, 1-based
/// here).
struct Decoded<const N: usize, B: Block<f32, N>>(Sampled<f32, N, B>);

impl<const N: usize, B> SampledController<f32> for Decoded<N, B>
where
    B: Block<f32, N> + Send,
    B::Cont: Send,
    B::Disc: Send,
{
    fn states(&self) -> usize {
        N
    }
    fn step(&mut self, r: f32, x: &[f32], dt: f32) -> Result<ControlOutput<f32>, ControlError> {
        let xs = SVector::<f32, N>::from_fn(|i, _| x[i]);
        let o = self.0.step(r, &xs, dt)?;
        Ok(ControlOutput::from_core(&o))
    }
    fn reset(&mut self) {
        self.0.reset();
    }
}

/// Encodes `kind` of `sc`, decodes it with capacities `N, L, H`, runs both closed loops and
/// asserts every output bit equal; returns the number of samples.
fn round_trip<const N: usize, const L: usize, const H: usize>(
    sc: &Scenario,
    kind: ControllerKind,
) -> usize {
    let method = Method::Rk4;
    let (sizes, bytes) = encode(sc, kind, method).unwrap();
    assert_eq!((sizes.n, sizes.l, sizes.h), (N, L, H), "{}", sc.name);
    let (built, m) = proto::decode_config::<N, L, H>(&bytes, proto::kind::ALL).unwrap();
    assert_eq!(m, method);
    let mut dec: Box<dyn SampledController<f32>> = match built {
        Built::Pid(c) => Box::new(Decoded(Sampled::new(c, m))),
        Built::Mrac(c) => Box::new(Decoded(Sampled::new(c, m))),
        Built::Switch(c) => Box::new(Decoded(Sampled::new(c, m))),
    };
    let mut host = build::sampled_controller::<f32>(sc, kind, method).unwrap();
    let a = run_loop::<f32>(sc, dec.as_mut()).unwrap();
    let b = run_loop::<f32>(sc, host.as_mut()).unwrap();
    assert_eq!(a.status, b.status, "{}", sc.name);
    assert_eq!(a.trace.len(), b.trace.len());
    for (s, r) in a.trace.iter().zip(b.trace.iter()) {
        assert_eq!(s.u.to_bits(), r.u.to_bits(), "{} t={}", sc.name, s.t);
        assert_eq!(s.u_pid.to_bits(), r.u_pid.to_bits());
        assert_eq!(s.u_mrac.to_bits(), r.u_mrac.to_bits());
        assert_eq!(
            (s.region, s.ref_region, s.stage, s.handover),
            (r.region, r.ref_region, r.stage, r.handover)
        );
        assert_eq!(s.criterion.map(f64::to_bits), r.criterion.map(f64::to_bits));
        for (p, q) in s.x.iter().zip(r.x) {
            assert_eq!(p.to_bits(), q.to_bits());
        }
    }
    a.trace.len()
}

#[test]
fn the_presets_switch_controller_survives_the_wire_and_the_smaller_capacities() {
    let sc = load("examples/paper/eq43-case1.toml");
    assert_eq!(round_trip::<2, 2, 1>(&sc, ControllerKind::Switch), 4001);
}

#[test]
fn every_kind_and_criterion_survives_the_wire() {
    let sine = load("examples/sine-eq45.toml");
    for kind in ControllerKind::ALL {
        assert_eq!(round_trip::<2, 2, 1>(&sine, kind), 3001);
    }
    round_trip::<2, 2, 1>(
        &load("examples/switching/eq43-case1-residual.toml"),
        ControllerKind::Switch,
    );
    round_trip::<2, 2, 1>(
        &load("examples/switching/eq45-case1-identifier.toml"),
        ControllerKind::Switch,
    );
    // Three regions, the middle one of two half-spaces; three states in one region.
    round_trip::<2, 3, 2>(&load("examples/three-region.toml"), ControllerKind::Switch);
    round_trip::<3, 1, 1>(
        &load("examples/identifier-3-states.toml"),
        ControllerKind::Switch,
    );
}

#[test]
fn command_limits_survive_the_wire() {
    // Protocol version 3: the MRAC's and the switch's command limits (position, rate,
    // protection) reach the firmware, which then limits exactly as the host does.
    let sc = load("examples/faults/eq43-case2-limited.toml");
    assert_eq!(round_trip::<2, 2, 1>(&sc, ControllerKind::Mrac), 301);
    assert_eq!(round_trip::<2, 2, 1>(&sc, ControllerKind::Switch), 301);
    let (_, bytes) = encode(&sc, ControllerKind::Switch, Method::Rk4).unwrap();
    let (built, _) = proto::decode_config::<2, 2, 1>(&bytes, proto::kind::ALL).unwrap();
    let Built::Switch(sw) = built else {
        panic!("not a switch")
    };
    let l = sw.spec().limits;
    assert_eq!(
        (l.u_min, l.u_max, l.rate_limit, l.protect_adaptation),
        (-150.0, 150.0, 500.0, true)
    );
}

#[test]
fn malformed_configurations_are_refused_without_panicking() {
    let sc = load("examples/paper/eq43-case1.toml");
    let (_, bytes) = encode(&sc, ControllerKind::Switch, Method::Rk4).unwrap();
    // Every strict prefix is truncated.
    for n in 0..bytes.len() {
        let e = proto::decode_config::<2, 2, 1>(&bytes[..n], proto::kind::ALL).unwrap_err();
        assert!(matches!(e, DecodeError::Truncated), "prefix {n}: {e:?}");
    }
    let mut long = bytes.clone();
    long.push(0);
    assert_eq!(
        proto::decode_config::<2, 2, 1>(&long, proto::kind::ALL).unwrap_err(),
        DecodeError::Trailing
    );
    // Version, kind and method tags.
    let mut b = bytes.clone();
    b[0] = 7;
    assert_eq!(
        proto::decode_config::<2, 2, 1>(&b, proto::kind::ALL).unwrap_err(),
        DecodeError::Version(7)
    );
    let mut b = bytes.clone();
    b[1] = 3;
    assert_eq!(
        proto::decode_config::<2, 2, 1>(&b, proto::kind::ALL).unwrap_err(),
        DecodeError::BadTag(proto::field::KIND)
    );
    let mut b = bytes.clone();
    b[2] = 2;
    assert_eq!(
        proto::decode_config::<2, 2, 1>(&b, proto::kind::ALL).unwrap_err(),
        DecodeError::BadTag(proto::field::METHOD)
    );
    // A kind the build does not include.
    assert_eq!(
        proto::decode_config::<2, 2, 1>(&bytes, 1 << proto::kind::PID).unwrap_err(),
        DecodeError::KindNotBuilt(proto::kind::SWITCH)
    );
    // Capacities too small for the configuration: another N, one region, no half-space.
    assert_eq!(
        proto::decode_config::<3, 2, 1>(&bytes, proto::kind::ALL).unwrap_err(),
        DecodeError::Sizes(2, 0, 0)
    );
    assert_eq!(
        proto::decode_config::<2, 1, 1>(&bytes, proto::kind::ALL).unwrap_err(),
        DecodeError::Sizes(2, 2, 0)
    );
}

#[test]
fn a_configuration_the_core_refuses_comes_back_as_its_error() {
    let sc = load("examples/paper/eq43-case1.toml");
    let (_, bytes) = encode(&sc, ControllerKind::Pid, Method::Rk4).unwrap();
    // Layout (proto::encode_config): version, kind, method, n, l, source (bytes 0-5); region 1:
    // half-space count (byte 6), row (2 f32) and rhs (f32) up to byte 19; region 2 likewise up
    // to byte 32; then A_m1 row-major. Its entry (0, 0), 0 in the file, set to 10 gives
    // A_m1 = [[10, 1], [-10, -5]]: trace 5 > 0, so not Hurwitz.
    let mut b = bytes.clone();
    b[32..36].copy_from_slice(&10.0f32.to_le_bytes());
    let e = proto::decode_config::<2, 2, 1>(&b, proto::kind::ALL).unwrap_err();
    assert_eq!(
        e,
        DecodeError::Config(pwlctl_core::ConfigError::NotHurwitz { region: 0 })
    );
    assert_eq!(proto::configured_status(Some(&e)), (2, 6, 0));
    assert_eq!(proto::configured_status(None), (0, 0, 0));
}
