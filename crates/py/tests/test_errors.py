"""Bad input raises ValueError (ScenarioError) naming the key, or RunError; never a panic."""

import math

import numpy as np
import pytest

import pwlctl
from conftest import repo

CASE1 = repo("examples", "paper", "eq43-case1.toml")


def case1_text():
    return CASE1.read_text()


@pytest.mark.parametrize(
    "old, new, key",
    [
        ("kp = [20.0, 1.0]", "kp = [20.0]", "controller.pid.region[0].kp"),
        ("dt = 0.01", "dt = -0.01", "simulation.dt"),
        ("dt = 0.01", 'dt = "fast"', "simulation.dt"),
        ("eps = 0.01", "eps = nan", "controller.switch.eps"),
        ('reading = "eq43"', 'reading = "eq44"', "plant.reading"),
        ("sigma = 0.0", "sigma = 0.0\nsgima = 1.0", "controller.mrac"),
        ("p = [[3.0, 1.0], [1.0, 1.0]]", "p = [[3.0, 1.0], [1.0, -1.0]]", "controller.mrac.region[0].p"),
    ],
)
def test_bad_scenario_text_names_the_key(old, new, key):
    text = case1_text()
    assert old in text
    with pytest.raises(ValueError) as e:
        pwlctl.Scenario.from_toml(text.replace(old, new, 1))
    assert isinstance(e.value, pwlctl.ScenarioError)
    assert e.value.key.startswith(key), (e.value.key, str(e.value))
    assert str(e.value).startswith(f"<string>: {e.value.key}: ")


def test_message_is_the_clis(cli, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(case1_text().replace("kp = [20.0, 1.0]", "kp = [20.0]"))
    out = cli("validate", bad, check=False)
    assert out.returncode == 1
    with pytest.raises(ValueError) as e:
        pwlctl.Scenario.from_file(bad)
    assert out.stderr.strip() == f"error: {e.value}"


def test_missing_file():
    with pytest.raises(ValueError, match="cannot read the file"):
        pwlctl.Scenario.from_file("no/such/file.toml")


def test_bad_overrides_name_the_key():
    sc = pwlctl.Scenario.from_file(CASE1)
    with pytest.raises(ValueError) as e:
        sc.with_overrides({"controller.pid.region[5].kp": [1.0, 2.0]})
    assert "controller.pid.region[5]" in e.value.key
    with pytest.raises(ValueError) as e:
        sc.with_overrides({"simulation.dt": float("inf")})
    assert e.value.key == "simulation.dt"
    with pytest.raises(ValueError) as e:
        sc.with_overrides({"simulation.x0": {1, 2}})
    assert e.value.key == "simulation.x0" and "set" in e.value.reason


def test_from_dict_errors_name_the_key():
    d = pwlctl.Scenario.from_file(CASE1).to_dict()
    d["controller"]["mrac"]["region"][1]["p"] = [[3.0, 1.0], [0.0, 2.0]]
    with pytest.raises(ValueError, match="not symmetric") as e:
        pwlctl.Scenario.from_dict(d)
    assert e.value.key == "controller.mrac.region[1].p"
    d = pwlctl.Scenario.from_file(CASE1).to_dict()
    d["simulation"]["x0"] = [0.0, object()]
    with pytest.raises(ValueError) as e:
        pwlctl.Scenario.from_dict(d)
    assert e.value.key == "simulation.x0[1]"


def test_bad_run_arguments():
    sc = pwlctl.Scenario.from_file(CASE1)
    with pytest.raises(ValueError, match="controller"):
        sc.run("lqr")
    with pytest.raises(ValueError, match="unknown signal `u_lqr`"):
        sc.run("pid", signals=["u_lqr"])
    with pytest.raises(ValueError, match="method"):
        sc.controller("pid", method="rk45")
    only_pid = sc.to_dict()
    del only_pid["controller"]["mrac"], only_pid["controller"]["switch"]
    only_pid["controller"]["kind"] = "pid"
    with pytest.raises(ValueError) as e:
        pwlctl.Scenario.from_dict(only_pid).run("mrac")
    assert e.value.key == "controller.mrac"


def test_bad_steps_raise_value_error_and_keep_the_state():
    sc = pwlctl.Scenario.from_file(CASE1)
    ctl = sc.controller("switch")
    ref = sc.controller("switch")
    for bad in [(math.nan, [0.0, 0.0], 0.01), (1.0, [0.0, math.inf], 0.01), (1.0, [0.0, 0.0], 0.0)]:
        with pytest.raises(ValueError):
            ctl.step(*bad)
    with pytest.raises(ValueError, match="expected 2 measured states, found 3"):
        ctl.step(1.0, [0.0, 0.0, 0.0], 0.01)
    # The refused steps changed nothing: the next steps equal a fresh controller's.
    for k in range(5):
        a = ctl.step(1.0, [0.01 * k, 0.0], 0.01).u
        b = ref.step(1.0, [0.01 * k, 0.0], 0.01).u
        assert a == pytest.approx(b, rel=1e-15, abs=0.0)


def test_state_outside_the_partition_is_a_run_error():
    # Two regions that do not cover the state space: x1 <= 0.1 and x1 >= 0.2.
    d = pwlctl.Scenario.from_file(CASE1).to_dict()
    d["regions"] = {
        "kind": "polyhedra",
        "region": [
            {"halfspace": [{"row": [1.0, 0.0], "rhs": 0.1}]},
            {"halfspace": [{"row": [-1.0, 0.0], "rhs": -0.2}]},
        ],
    }
    sc = pwlctl.Scenario.from_dict(d)
    with pytest.raises(pwlctl.RunError):
        sc.controller("pid").step(1.0, [0.15, 0.0], 0.01)


def test_python_plant_errors_are_run_errors():
    sc = pwlctl.Scenario.from_file(CASE1).with_overrides({"simulation.t_end": 0.5})

    def boom(t, x, u):
        if t > 0.2:
            raise ZeroDivisionError("plant exploded")
        return np.zeros(2)

    with pytest.raises(pwlctl.RunError, match="plant exploded") as e:
        sc.simulate(boom, controller="pid")
    assert isinstance(e.value.__cause__, ZeroDivisionError)
    with pytest.raises(pwlctl.RunError, match="3 derivatives for 2 states"):
        sc.simulate(lambda t, x, u: [0.0, 0.0, 0.0], controller="pid")
    with pytest.raises(TypeError):
        sc.simulate(42, controller="pid")
    with pytest.raises(ValueError, match="x0"):
        sc.simulate(lambda t, x, u: x, x0=[0.0], controller="pid")


def test_divergence_is_a_status_not_an_error():
    sc = pwlctl.Scenario.from_file(CASE1).with_overrides({"simulation.t_end": 2.0})
    res = sc.simulate(lambda t, x, u: 1000.0 * x + 1.0, controller="pid")
    assert res.status == "diverged" and res.status_t is not None and res.status_t < 2.0
