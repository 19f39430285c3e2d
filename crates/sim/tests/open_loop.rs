//! The `open_loop` controller on a PWL plant against the analytic step response.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use approx::assert_relative_eq;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::Scenario;
use pwlctl_sim::solver::RunStatus;

/// RK4 with 10 substeps of 1 ms on x' = -2 x + 3 u: local error ~ (h |a|)^5 / 120 ~ 3e-14 per
/// step; 1e-9 covers it with room.
const TOL: f64 = 1e-9;

const SRC: &str = r#"
[plant]
kind = "matrices"
[[plant.region]]
a = [[-2.0]]
b = [3.0]
[regions]
kind = "single"
[reference_model]
[[reference_model.region]]
a = [[-1.0]]
b = [1.0]
[controller]
kind = "open_loop"
[controller.open_loop]
command = { kind = "step", time = 0.5, before = 0.0, after = 1.5, at_break = "right" }
[reference]
kind = "constant"
value = 0.0
[simulation]
solver = "sampled"
substeps = 10
dt = 0.01
t_end = 2.0
"#;

#[test]
fn open_loop_step_on_a_first_order_plant() {
    let sc = Scenario::from_text(SRC, "t.toml", None).unwrap();
    sc.check().unwrap();
    let r = runner::run(&sc, sc.controller.kind).unwrap();
    assert_eq!(r.status, RunStatus::Completed);
    // x(t) = 0 before 0.5 s; after, x = (3 * 1.5 / 2) (1 - exp(-2 (t - 0.5))) (the step lands
    // on the sample at 0.5 s, held from there: exact ZOH).
    for s in r.trace.iter() {
        let want = if s.t < 0.5 - 1e-12 {
            0.0
        } else {
            2.25 * (1.0 - (-2.0 * (s.t - 0.5)).exp())
        };
        assert!(
            (s.x[0] - want).abs() < TOL,
            "t = {}: {} vs {want}",
            s.t,
            s.x[0]
        );
        // The command is the controller's output (a PWL plant has no input offset).
        let u = if s.t < 0.5 - 1e-12 { 0.0 } else { 1.5 };
        assert_relative_eq!(s.u, u);
        assert!(s.e[0].is_nan() && s.xm[0].is_nan());
    }
}

#[test]
fn open_loop_needs_the_sampled_solver_and_its_section() {
    let src = SRC.replace("solver = \"sampled\"\nsubsteps = 10\n", "");
    let sc = Scenario::from_text(&src, "t.toml", None).unwrap();
    assert_eq!(sc.check().unwrap_err().key, "simulation.solver");
    let src = SRC.replace(
        "kind = \"open_loop\"\n[controller.open_loop]",
        "kind = \"open_loop\"\n[controller.open_loop_x]",
    );
    assert!(Scenario::from_text(&src, "t.toml", None).is_err());
    let src = SRC.replace("base", "x").replace(
        "[controller.open_loop]\ncommand",
        "[controller.open_loop]\nbase = \"rest\"\ncommand",
    );
    let e = Scenario::from_text(&src, "t.toml", None).unwrap_err();
    assert_eq!(e.key, "controller.open_loop.base");
    let src = SRC.replace("after = 1.5", "after = nan");
    let e = Scenario::from_text(&src, "t.toml", None).unwrap_err();
    assert_eq!(e.key, "controller.open_loop.command.after");
}
