"""Stepping a controller from Python reproduces `run()` for the sampled solver, and plants written
in Python run against pwlctl controllers."""

import numpy as np
import pytest

import pwlctl
from conftest import repo

# The Python loop below redoes the sampled solver's plant integration in numpy (RK4 substeps of
# A_i x + b_i u + c_i, region held over the sample), so it differs from the Rust loop by
# floating-point rounding only (summation order of the matrix products), amplified over the
# run's closed loop; this bounds that, with the scale of the signal (|x| ~ 1).
LOOP_RTOL = 1e-9
LOOP_ATOL = 1e-9
# The same computation on both sides (the same Python f evaluated in the same order).
SAME_RTOL = 1e-12


def classify(sc, x):
    """The region (1-based) of x: the first whose half-spaces `row . x <= rhs` all hold."""
    for i, hs in enumerate(sc.halfspaces):
        if all(np.dot(row, x) <= rhs for row, rhs in hs):
            return i + 1
    raise AssertionError(f"{x} is in no region")


class PwlPlant:
    """The scenario's PWL plant in numpy with the sampled solver's semantics: the region is
    chosen at the sample and held; `substeps` RK4 steps per sample."""

    def __init__(self, sc, substeps):
        p = sc.plant
        self.a, self.b, self.c = p["a"], p["b"], p["c"]
        self.sc, self.x, self.m = sc, np.array(sc.x0, dtype=float), substeps

    def measure(self):
        return self.x

    def advance(self, u, dt):
        i = classify(self.sc, self.x) - 1
        f = lambda x: self.a[i] @ x + self.b[i] * u + self.c[i]  # noqa: E731
        h, x = dt / self.m, self.x
        for _ in range(self.m):
            k1 = f(x)
            k2 = f(x + k1 * (h / 2))
            k3 = f(x + k2 * (h / 2))
            k4 = f(x + k3 * h)
            x = x + (k1 + k2 * 2 + k3 * 2 + k4) * (h / 6)
        self.x = x


def python_loop(sc, ctl, plant):
    """The sampled-data loop written out: u from (r(t_k), x(t_k)), held over the sample."""
    rows = []
    for k in range(sc.steps + 1):
        t = k * sc.dt
        x = np.array(plant.measure(), dtype=float)
        out = ctl.step(sc.reference(t), x, sc.dt)
        rows.append((t, out.u, *x, out.region, out.stage))
        if k < sc.steps:
            plant.advance(out.u, sc.dt)
    return rows


@pytest.fixture(params=["pid", "mrac", "switch"])
def sampled(request):
    """Case 1 of eq43 on the sampled solver (RK4 controller, 4 plant substeps)."""
    sc = pwlctl.Scenario.from_file(repo("examples", "paper", "eq43-case1.toml"))
    sc = sc.with_overrides(
        {"simulation.solver": "sampled", "simulation.method": "rk4", "simulation.substeps": 4}
    )
    return sc, request.param


def test_step_loop_reproduces_run(sampled):
    sc, kind = sampled
    assert sc.solver == "sampled"
    run = sc.run(kind).trace
    rows = python_loop(sc, sc.controller(kind), PwlPlant(sc, 4))
    assert len(rows) == len(run["t"])
    t, u, x1, x2, region, stage = (np.array(c) for c in zip(*rows))
    np.testing.assert_allclose(t, run["t"], rtol=SAME_RTOL, atol=0)
    for name, got in [("u", u), ("x1", x1), ("x2", x2)]:
        np.testing.assert_allclose(got, run[name], rtol=LOOP_RTOL, atol=LOOP_ATOL, err_msg=name)
    assert (region == run["region"]).all()
    assert list(stage) == list(run["stage"])


def test_object_plant_reproduces_run(sampled):
    sc, kind = sampled
    run = sc.run(kind).trace
    res = sc.simulate(PwlPlant(sc, 4), controller=kind)
    assert res.status == "completed"
    tr = res.trace
    for c in ["u", "x1", "x2", "xm1", "xm2", "e1", "e2"]:
        np.testing.assert_allclose(tr[c], run[c], rtol=LOOP_RTOL, atol=LOOP_ATOL, err_msg=c)
    assert (tr["region"] == run["region"]).all()


def test_callable_plant_equals_python_loop():
    """A plant as f(t, x, u): simulate() integrates it with RK4 substeps in Rust; the same
    loop in Python (RK4 written out, f evaluated at the same points) gives the same run."""
    sc = pwlctl.Scenario.from_file(repo("examples", "paper", "eq45-case1.toml"))
    sc = sc.with_overrides({"simulation.t_end": 5.0})
    p = sc.plant

    def f(t, x, u):
        # The eq45 actuator with its region picked at every stage, plus a small nonlinear
        # friction term that no scenario file can express.
        i = 0 if x[0] <= 0.1 else 1
        return p["a"][i] @ x + p["b"][i] * u - np.array([0.0, 0.5 * np.tanh(50 * x[1])])

    m = 3
    res = sc.simulate(f, controller="switch", substeps=m, signals="all")
    assert res.status == "completed"

    class Rk4:
        def __init__(self):
            self.x, self.t = np.array(sc.x0, dtype=float), 0.0

        def measure(self):
            return self.x

        def advance(self, u, dt):
            h, x, t = dt / m, self.x, self.t
            for _ in range(m):
                k1 = np.asarray(f(t, x, u))
                k2 = np.asarray(f(t + h / 2, x + h / 2 * k1, u))
                k3 = np.asarray(f(t + h / 2, x + h / 2 * k2, u))
                k4 = np.asarray(f(t + h, x + h * k3, u))
                x = x + (k1 + 2 * k2 + 2 * k3 + k4) * (h / 6)
                t += h
            self.x, self.t = x, t

    rows = python_loop(sc, sc.controller("switch"), Rk4())
    t, u, x1, x2, region, stage = (np.array(c) for c in zip(*rows))
    tr = res.trace
    for name, got in [("u", u), ("x1", x1), ("x2", x2)]:
        np.testing.assert_allclose(got, tr[name], rtol=LOOP_RTOL, atol=LOOP_ATOL, err_msg=name)
    assert list(stage) == list(tr["stage"])


def test_controller_reset_restarts():
    sc = pwlctl.Scenario.from_file(repo("examples", "paper", "eq43-case1.toml"))
    ctl = sc.controller("mrac")
    first = [ctl.step(1.0, [0.01 * k, 0.0], 0.01).u for k in range(20)]
    ctl.reset()
    again = [ctl.step(1.0, [0.01 * k, 0.0], 0.01).u for k in range(20)]
    np.testing.assert_allclose(again, first, rtol=SAME_RTOL, atol=0)


def test_diagnostics_of_a_step():
    sc = pwlctl.Scenario.from_file(repo("examples", "paper", "eq43-case1.toml"))
    out = sc.controller("pid").step(1.0, [0.0, 0.0], 0.01)
    # At t = 0 with x = x_m = 0 the PI's error and integrator are zero, so u = 0 (eq. (49)).
    assert out.u == pytest.approx(0.0, abs=1e-15)
    assert out.region == 1 and out.stage == "pid" and out.F is None
    np.testing.assert_allclose(out.e, [0.0, 0.0], atol=1e-15)
    d = out.to_dict()
    assert set(d) >= {"u", "u_pid", "u_mrac", "stage", "criterion", "blend", "xm", "e"}
