//! `RunSpec::shared_partition` (the plant's region handed to the controller's
//! `Block::sample_in`, and after the first step only `x_m` and the live parameter set clamped
//! and tested, `Block::constrain_joint`) against the run that classifies `x` again in the
//! controller and clamps and tests the whole state (`shared_partition = false`, the code
//! before the change): the same trace, bit for bit (every recorded value's `Debug`, which
//! round-trips an `f64`), and the same `RunStatus` (time and the named part), for the PID, the
//! MRAC and the switch controller, both joint solvers, and scenarios edited so that
//! projection bounds bind, the reference model's region follows the plant state, the
//! controller has a hysteresis band (its regions then differ from the plant's), and an
//! adaptation gain of 1e308 makes the parameters overflow (a `NonFinite` or `Diverged` end).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use nalgebra::SVector;
use pwlctl_core::block::Block;
use pwlctl_sim::build::{self, Controller};
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::solver::{self, RunResult, RunSpec, RunStatus, Solver, Switching};

fn text(rel: &str) -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(rel);
    std::fs::read_to_string(p).unwrap()
}

/// `text` with the one occurrence (the last, with `last`) of `from` replaced by `to`.
fn edit(text: &str, from: &str, to: &str, last: bool) -> String {
    let at = if last {
        text.rfind(from)
    } else {
        text.find(from)
    };
    let at = at.unwrap_or_else(|| panic!("{from:?} not found"));
    format!("{}{to}{}", &text[..at], &text[at + from.len()..])
}

/// The scenarios: the presets, and edits of them that reach the edge cases.
fn scenarios() -> Vec<(String, Scenario)> {
    let eq43 = text("examples/paper/eq43-case1.toml");
    let eq43b = text("examples/paper/eq43-case2.toml");
    let eq45 = text("examples/paper/eq45-case2.toml");
    let hyst = text("examples/faults/eq43-hysteresis.toml");
    let mut v = vec![
        ("eq43-case1".to_string(), eq43.clone()),
        ("eq43-case2".to_string(), eq43b.clone()),
        ("eq45-case2".to_string(), eq45),
        // Bounds that bind: the parameters reach them within the run.
        (
            "eq43-case1 bounds 0.05".to_string(),
            edit(
                &eq43,
                "bounds = [-1000.0, 1000.0]",
                "bounds = [-0.05, 0.05]",
                false,
            ),
        ),
        (
            "eq43-case1 bounds [0, 0]".to_string(),
            edit(
                &eq43,
                "bounds = [-1000.0, 1000.0]",
                "bounds = [0.0, 0.0]",
                false,
            ),
        ),
        // The reference model's region picked by the plant state.
        (
            "eq43-case1 source plant".to_string(),
            edit(&eq43, "source = \"reference\"", "source = \"plant\"", false),
        ),
        // The controller's regions with a band: not the plant's classification.
        ("eq43-hysteresis".to_string(), hyst),
        // Overflowing parameters.
        (
            "eq43-case1 gamma_f 1e308".to_string(),
            edit(&eq43, "gamma_f = 1.0", "gamma_f = 1e308", true),
        ),
        (
            "eq43-case2 gamma_f 1e308".to_string(),
            edit(&eq43b, "gamma_f = 1.0", "gamma_f = 1e308", true),
        ),
    ];
    // Fast adaptation into tight bounds.
    v.push((
        "eq43-case1 gamma 100 bounds 0.05".to_string(),
        v[3].1.replace("gamma_f = 1.0", "gamma_f = 100.0"),
    ));
    v.push((
        "eq43-case1 shared bounds 0.05".to_string(),
        edit(
            &v[3].1,
            "sharing = \"per_region\"",
            "sharing = \"shared\"",
            false,
        ),
    ));
    v.into_iter()
        .map(|(name, t)| {
            let sc = Scenario::from_text(&t, &format!("{name}.toml"), None).unwrap();
            (name, sc)
        })
        .collect()
}

/// The run of `block` with `shared` as the runner builds it (`runner::run_sized`).
fn run<B: Block<f64, 2>>(sc: &Scenario, block: &B, solver: Solver, shared: bool) -> RunResult {
    let sim = &sc.simulation;
    let spec = RunSpec {
        plant: sc.pwl("the test").unwrap().to_fixed::<2, 2>(),
        partition: build::partition_in::<f64, 2, 2, 1>(sc).unwrap(),
        signal: &sc.signal,
        x0: SVector::from_fn(|i, _| sim.x0[i]),
        dt: sim.dt,
        steps: sim.steps,
        solver,
        shared_partition: shared,
    };
    solver::run(block, &spec)
}

fn fingerprint(r: &RunResult) -> (String, Vec<String>) {
    let rows = r.trace.iter().map(|s| format!("{s:?}")).collect();
    (format!("{:?}", r.status), rows)
}

#[test]
fn shared_partition_changes_nothing() {
    let solvers = [
        Solver::JointRk4,
        Solver::Adaptive {
            rtol: 1e-6,
            atol: 1e-9,
            switching: Switching::Sampled,
            max_steps: solver::DEFAULT_MAX_STEPS,
        },
    ];
    let (mut ended, mut runs, mut clamped) = (0, 0, 0);
    for (name, sc) in scenarios() {
        for kind in [
            ControllerKind::Pid,
            ControllerKind::Mrac,
            ControllerKind::Switch,
        ] {
            let ctl = build::controller_in::<f64, 2, 2, 1>(&sc, kind).unwrap();
            for &s in &solvers {
                let pair = |shared| match &ctl {
                    Controller::Pid(c) => run(&sc, c, s, shared),
                    Controller::Mrac(c) => run(&sc, c, s, shared),
                    Controller::Switch(c) => run(&sc, c, s, shared),
                };
                let (a, b) = (pair(true), pair(false));
                let (fa, fb) = (fingerprint(&a), fingerprint(&b));
                assert_eq!(fa.0, fb.0, "{name} {kind:?} {s:?}: status");
                assert_eq!(fa.1.len(), fb.1.len(), "{name} {kind:?} {s:?}: rows");
                for (i, (ra, rb)) in fa.1.iter().zip(&fb.1).enumerate() {
                    assert_eq!(ra, rb, "{name} {kind:?} {s:?}: row {i}");
                }
                runs += 1;
                // Rows with a parameter exactly on a bound of 0.05 (the bounds bind).
                let on = |v: f64| v.abs().to_bits() == 0.05f64.to_bits();
                clamped += a
                    .trace
                    .iter()
                    .filter(|r| {
                        r.params
                            .is_some_and(|(f, k)| f.iter().any(|&v| on(v)) || on(k))
                    })
                    .count();
                ended += usize::from(!matches!(a.status, RunStatus::Completed));
            }
        }
    }
    // The edits' property, not the code's: some runs end early (the overflowing gains).
    assert!(ended >= 2, "{ended} of {runs} runs ended early");
    assert!(clamped >= 10, "{clamped} rows with a parameter on a bound");
}
