"""Every result of the package that is a JSON output of the CLI carries the same `provenance`
object (docs/python.md, docs/scenario-format.md "Outputs"): the version, the scenario file with
the SHA-256 of its bytes, the solver, `dt`, `t_end`, the precision, and as `command` the Python
call. The reference values here come from the files themselves (hashlib, tomllib), not from the
package."""

import hashlib
import math

import pytest

try:
    import tomllib
except ImportError:  # Python < 3.11: the same parser as a package (the `test` extra)
    import tomli as tomllib

import pwlctl
from conftest import repo

# dt and t_end are read back from JSON numbers that the package computed as `steps * dt`; one
# rounding at most.
GRID_REL = 1e-15


@pytest.fixture(autouse=True)
def at_repo(monkeypatch):
    """Scenario paths relative to the repository: the provenance names the file as given."""
    monkeypatch.chdir(repo())


def sha256(rel):
    return hashlib.sha256(repo(rel).read_bytes()).hexdigest()


def check_scenario_provenance(prov, rel):
    """The provenance of an output of scenario file `rel` (as given)."""
    sim = tomllib.loads(repo(rel).read_text())["simulation"]
    assert prov["pwlctl_version"] == pwlctl.__version__
    assert prov["scenario"] == {"path": rel, "sha256": sha256(rel)}
    assert prov["study"] is None
    assert "builtin" not in prov
    assert prov["solver"]["name"] == sim["solver"]
    assert math.isclose(prov["dt"], sim["dt"], rel_tol=GRID_REL, abs_tol=0.0)
    assert math.isclose(prov["t_end"], sim["t_end"], rel_tol=GRID_REL, abs_tol=0.0)
    assert prov["precision"] == "f64"
    assert "overrides" not in prov, "a scenario as its file gives it lists no overrides"


def test_analyze_has_the_provenance_of_its_scenario_and_call():
    rel = "examples/paper/eq43-case1.toml"
    sc = pwlctl.Scenario.from_file(rel, check=False)
    doc = pwlctl.analyze(sc)
    prov = doc["provenance"]
    check_scenario_provenance(prov, rel)
    assert prov["solver"] == {"name": "joint_rk4"}
    assert prov["command"] == ["pwlctl.analyze", f"scenario={sc!r}"]
    assert prov["command"][1].startswith('scenario=Scenario(name="eq43-case1", file="examples')
    # The analysis itself is still there.
    assert set(doc) - {"provenance"}, doc


def test_analyze_of_a_scenario_given_as_text_has_no_hash():
    text = repo("examples/paper/eq43-case1.toml").read_text()
    sc = pwlctl.Scenario.from_toml(text, check=False)
    prov = pwlctl.analyze(sc)["provenance"]
    # No file to read: the name given and no hash (docs/scenario-format.md, "Outputs").
    assert prov["scenario"] == {"path": "<string>", "sha256": None}
    assert prov["solver"]["name"] == "joint_rk4"


@pytest.mark.parametrize("preset", ["eq43", "eq45", "all"])
def test_reproduce_has_the_builtin_presets_and_its_call(preset):
    prov = pwlctl.reproduce(preset)["provenance"]
    names = ["eq43", "eq45"] if preset == "all" else [preset]
    files = [f"examples/paper/{n}-case{c}.toml" for n in names for c in (1, 2)]
    # The presets are built into the package from these files, hashed as built in.
    assert prov["builtin"] == [{"path": f, "sha256": sha256(f)} for f in files]
    assert prov["scenario"] is None and prov["study"] is None
    assert prov["solver"] is None and prov["dt"] is None and prov["t_end"] is None
    assert prov["pwlctl_version"] == pwlctl.__version__
    assert prov["precision"] == "f64"
    assert prov["command"] == ["pwlctl.reproduce", f"preset='{preset}'"]


def test_run_summary_and_robustness_record_the_call():
    rel = "examples/sine-eq45.toml"
    sc = pwlctl.Scenario.from_file(rel)
    prov = sc.run("pid", signals=["u_pid"]).summary()["provenance"]
    check_scenario_provenance(prov, rel)
    assert prov["solver"] == {"name": "sampled", "substeps": 10}
    assert prov["command"] == [
        "pwlctl.Scenario.run", repr(sc), "controller='pid'", "signals=['u_pid']"]

    short = sc.with_overrides({"simulation.t_end": 1.0})
    rob = pwlctl.robustness(short, ["pid", "mrac"], plants=2, spread=0.1, seed=7)
    assert rob["provenance"]["command"] == [
        "pwlctl.robustness", f"scenario={short!r}", "variants=['pid', 'mrac']", "plants=2",
        "spread=0.1", "seed=7"]


def test_simulate_records_the_call():
    sc = pwlctl.Scenario.from_file("examples/sine-eq45.toml").with_overrides(
        {"simulation.t_end": 0.1})

    def plant(t, x, u):
        return [x[1], -x[0] - x[1] + u]

    res = sc.simulate(plant, controller="pid", substeps=2)
    cmd = res.summary()["provenance"]["command"]
    assert cmd == [
        "pwlctl.Scenario.simulate", repr(sc), f"plant={plant!r}", "controller='pid'",
        "x0=None", "method=None", "substeps=2", "signals=None"]
    # Joined, it reads as the call.
    text = f"{cmd[0]}({', '.join(cmd[1:])})"
    assert text.startswith("pwlctl.Scenario.simulate(Scenario(") and "substeps=2" in text


def test_overrides_are_in_the_provenance_and_survive_pickling():
    import pickle

    rel = "examples/sine-eq45.toml"
    sc = pwlctl.Scenario.from_file(rel).with_overrides({"simulation.t_end": 1.0}).with_overrides(
        {"controller.pid.region[0].kp": [20.0, 1.0]})
    want = [{"path": "simulation.t_end", "value": 1.0},
            {"path": "controller.pid.region[0].kp", "value": [20.0, 1.0]}]
    prov = sc.run("pid").summary()["provenance"]
    assert prov["overrides"] == want
    # The hash is the file's, before the overrides.
    assert prov["scenario"] == {"path": rel, "sha256": sha256(rel)}
    assert math.isclose(prov["t_end"], 1.0, rel_tol=GRID_REL, abs_tol=0.0)
    again = pickle.loads(pickle.dumps(sc))
    assert again.run("pid").summary()["provenance"]["overrides"] == want
    rob = pwlctl.robustness(sc, ["pid", "mrac"], plants=1, spread=0.1, seed=7)
    assert rob["provenance"]["overrides"] == want
