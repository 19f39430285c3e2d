"""The scenario API: round trips through TOML and dicts, overrides, traces and pandas."""

import numpy as np
import pytest

import pwlctl
from conftest import repo

SAME_RTOL = 1e-12
CASE1 = repo("examples", "paper", "eq43-case1.toml")


def test_properties():
    sc = pwlctl.Scenario.from_file(CASE1)
    assert (sc.name, sc.n, sc.n_regions, sc.controller_kind, sc.solver) == (
        "eq43-case1", 2, 2, "switch", "joint_rk4")
    assert sc.steps == 4000 and sc.dt == pytest.approx(0.01, rel=1e-15)
    assert sc.windows == ["all", "r+1", "r-1"]
    # Case 1: r = +1 up to t = 20 (the left value at the break), -1 after.
    np.testing.assert_allclose(sc.reference(np.array([0.0, 20.0, 20.01])), [1, 1, -1])
    # The eq43 reading's plant (docs/reproduction.md): a companion form, b = [0, b2].
    a = sc.plant["a"][0]
    assert a.shape == (2, 2) and a[0, 1] == pytest.approx(1.0, rel=1e-15)
    assert sc.region_of([0.05, 0.0]) == 1 and sc.region_of([0.2, 0.0]) == 2


@pytest.mark.parametrize("kind", ["pid", "mrac", "switch"])
def test_toml_and_dict_round_trips(kind):
    sc = pwlctl.Scenario.from_file(CASE1)
    ref = sc.run(kind).metrics
    for again in (pwlctl.Scenario.from_toml(sc.to_toml()), pwlctl.Scenario.from_dict(sc.to_dict())):
        m = again.run(kind).metrics
        for w in ref:
            np.testing.assert_allclose(m[w]["mse"], ref[w]["mse"], rtol=SAME_RTOL, atol=0)


def test_overrides_change_the_run_and_keep_the_original():
    sc = pwlctl.Scenario.from_file(CASE1)
    fast = sc.with_overrides({"simulation.dt": 0.005, "controller.pid.region[0].kp": [30, 1]})
    assert fast.steps == 8000 and sc.steps == 4000
    assert "kp = [30, 1]" in fast.to_toml() or "kp = [30.0, 1.0]" in fast.to_toml()
    # The same override written into the file's text gives the same scenario.
    text = CASE1.read_text().replace("dt = 0.01", "dt = 0.005").replace(
        "kp = [20.0, 1.0]", "kp = [30.0, 1.0]")
    same = pwlctl.Scenario.from_toml(text)
    np.testing.assert_allclose(
        fast.run("pid").metrics["all"]["mse"], same.run("pid").metrics["all"]["mse"],
        rtol=SAME_RTOL, atol=0)


def test_trace_and_pandas():
    res = pwlctl.Scenario.from_file(CASE1).run("switch", signals=["u_pid", "ident", "handover"])
    tr = res.trace
    assert len(res) == 4001 and tr["t"].shape == (4001,)
    assert {"u_pid", "a_hat1", "b_hat", "xn_hat", "handover"} <= set(tr)
    assert tr["handover"].dtype == bool
    # e = x_m - x, column by column.
    np.testing.assert_allclose(tr["e1"], tr["xm1"] - tr["x1"], rtol=0, atol=1e-12)
    df = res.to_pandas()
    assert list(df.columns) == list(tr) and len(df) == 4001
    # The paper's test hands region 1 over at t = 0 in eq43 (docs/reproduction.md).
    assert res.handovers[0] == {"t": 0.0, "region": 1}
    m = res.metrics["all"]
    assert m["samples"] == 4001 and len(m["mse"]) == 2
    w = res.window_metrics(0.0, 1.0)
    np.testing.assert_allclose(w["mse"], res.metrics["r+1"]["mse"], rtol=SAME_RTOL, atol=0)


def test_scenarios_pickle():
    import pickle

    sc = pwlctl.Scenario.from_file(CASE1).with_overrides({"simulation.t_end": 2.0})
    again = pickle.loads(pickle.dumps(sc))
    assert again.steps == 200 and again.file == sc.file
    np.testing.assert_allclose(
        again.run("switch").metrics["all"]["mse"], sc.run("switch").metrics["all"]["mse"],
        rtol=SAME_RTOL, atol=0)
