"""The Python package gives the CLI's numbers for the paper's presets, and the expected tables."""

import json
import math
import re

import numpy as np
import pandas as pd
import pytest

import pwlctl
from conftest import repo

# The package and the CLI run the same Rust code on the same input, so their tables agree to
# rounding of the JSON text at most; the issue asks 1e-12.
CLI_REL = 1e-12
# The independent reproduction of the presets prints six significant digits
# (crates/sim/tests/data/presets_expected.rs).
EXPECTED_REL = 1e-5


@pytest.fixture(autouse=True)
def at_repo(monkeypatch):
    """Scenario paths relative to the repository, as the CLI (run there) sees them: the
    summaries name the file as given."""
    monkeypatch.chdir(repo())


def close(a, b, rel):
    """Whether two numbers (or two `None`s) agree to `rel` relative."""
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return math.isclose(a, b, rel_tol=rel, abs_tol=0.0)


def assert_tree_close(a, b, rel, path="$"):
    """Two JSON-like trees with the same shape and numbers within `rel`."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{path}: keys {set(a)} != {set(b)}"
        for k in a:
            assert_tree_close(a[k], b[k], rel, f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), f"{path}: lengths differ"
        for i, (x, y) in enumerate(zip(a, b)):
            assert_tree_close(x, y, rel, f"{path}[{i}]")
    elif isinstance(a, bool) or a is None or isinstance(a, str):
        assert a == b, f"{path}: {a!r} != {b!r}"
    else:
        assert close(a, b, rel), f"{path}: {a!r} != {b!r}"


def expected_tables():
    """(preset, table, controller, window, x1, x2) parsed from the Rust tests' data file."""
    text = repo("crates", "sim", "tests", "data", "presets_expected.rs").read_text()
    rows = re.findall(
        r'\("(\w+)", "(\d)", "(\w+)", "([^"]*)", ([0-9.e+-]+), ([0-9.e+-]+)\)', text
    )
    assert len(rows) == 22, "the data file changed shape"
    return [(p, t, c, w, float(x1), float(x2)) for p, t, c, w, x1, x2 in rows]


def test_reproduce_matches_expected_tables():
    t = pwlctl.reproduce()
    for preset, table, ctl, win, x1, x2 in expected_tables():
        tabs = t["presets"][preset]
        got = {
            "3": lambda: tabs["table3"][ctl],
            "4": lambda: tabs["table4"][ctl][win],
            "5": lambda: tabs["table5"][ctl],
        }[table]()
        assert close(got["x1"], x1, EXPECTED_REL), (preset, table, ctl, win, got, x1)
        assert close(got["x2"], x2, EXPECTED_REL), (preset, table, ctl, win, got, x2)
    # The paper's own numbers come along, as in tables.json (Table 3 of Zuo et al. 2017).
    assert close(t["paper"]["table3"]["switch"]["x1"], 0.0015, 1e-15)


def test_unknown_preset_is_a_value_error():
    with pytest.raises(ValueError, match="preset: unknown preset `eq44`"):
        pwlctl.reproduce("eq44")


def split_provenance(doc, call=None):
    """`doc` without its `provenance`, and the provenance, whose `command` is the CLI's command
    line (`call=None`: the binary, then its arguments) or the Python call `call`
    (docs/python.md: the function, then each argument as its `repr`)."""
    doc = dict(doc)
    prov = doc.pop("provenance")
    if call is None:
        assert prov["command"][0].endswith("pwlctl"), prov["command"]
    else:
        assert prov["command"] == call, prov["command"]
    return doc, prov


def assert_same_provenance(py_prov, cli_prov):
    """Everything but the command is the same from Python as from the CLI (and the git commit,
    which each build records only when it was built with `PWLCTL_GIT_COMMIT` set)."""
    assert set(py_prov) == set(cli_prov)
    for k in py_prov:
        if k not in ("command", "git_commit"):
            assert py_prov[k] == cli_prov[k], k


def test_reproduce_equals_cli(cli, tmp_path):
    out = cli("reproduce", "--json", "--out", tmp_path / "rep")
    doc, prov = split_provenance(json.loads(out.stdout))
    assert [b["path"] for b in prov["builtin"]][:2] == [
        "examples/paper/eq43-case1.toml", "examples/paper/eq43-case2.toml"]
    tables, py_prov = split_provenance(pwlctl.reproduce(), ["pwlctl.reproduce", "preset='all'"])
    assert_same_provenance(py_prov, prov)
    assert_tree_close(tables, doc, CLI_REL)


@pytest.mark.parametrize("preset", ["eq43", "eq45"])
@pytest.mark.parametrize("case", [1, 2])
@pytest.mark.parametrize("controller", ["pid", "mrac", "switch"])
def test_run_equals_cli(cli, tmp_path, preset, case, controller):
    path = repo("examples", "paper", f"{preset}-case{case}.toml")
    rel = path.relative_to(repo())
    out = tmp_path / "run"
    doc = json.loads(
        cli("run", rel, "--controller", controller, "--out", out, "--json").stdout
    )
    sc = pwlctl.Scenario.from_file(rel)
    res = sc.run(controller)
    doc, cli_prov = split_provenance(doc)
    summary, py_prov = split_provenance(
        res.summary(),
        ["pwlctl.Scenario.run", repr(sc), f"controller='{controller}'", "signals=None"],
    )
    # The same scenario file, hashed alike, the same solver and grid.
    assert_same_provenance(py_prov, cli_prov)
    assert_tree_close(summary, doc, CLI_REL)
    assert res.status == doc["status"]["status"]
    # The trace: the CLI's trace.csv against the package's arrays, column by column.
    csv = pd.read_csv(out / "trace.csv", keep_default_na=True)
    tr = res.trace
    assert list(csv.columns) == list(tr), "the trace columns are those of trace.csv"
    for c in csv.columns:
        if c == "stage":
            assert list(csv[c]) == list(tr[c])
        else:
            np.testing.assert_allclose(
                tr[c].astype(float), csv[c].to_numpy(float), rtol=CLI_REL, atol=0.0,
                equal_nan=True, err_msg=c,
            )


def test_to_csv_writes_the_cli_file(cli, tmp_path):
    rel = "examples/paper/eq45-case1.toml"
    cli("run", rel, "--controller", "switch", "--out", tmp_path / "cli")
    pwlctl.Scenario.from_file(rel).run("switch").to_csv(tmp_path / "py.csv")
    assert (tmp_path / "py.csv").read_text() == (tmp_path / "cli" / "trace.csv").read_text()


def test_compare_robustness_analyze_equal_cli(cli, tmp_path):
    rel = "examples/switching/eq45-case1-identifier.toml"
    sc = pwlctl.Scenario.from_file(rel)
    variants = ["pid", "mrac:R=10", "switch:identifier:t_hold=0.2"]
    args = [a for v in variants for a in ("--controller", v)]
    doc = json.loads(cli("compare", rel, *args, "--out", tmp_path / "c", "--json").stdout)
    assert_tree_close(pwlctl.compare(sc, variants), doc["variants"], CLI_REL)
    doc, cli_prov = split_provenance(json.loads(
        cli("robustness", rel, *args, "--plants", "6", "--seed", "3", "--json").stdout
    ))
    rob, py_prov = split_provenance(
        pwlctl.robustness(sc, variants, plants=6, seed=3),
        ["pwlctl.robustness", f"scenario={sc!r}", f"variants={variants!r}", "plants=6",
         "spread=0.2", "seed=3"],
    )
    assert_same_provenance(py_prov, cli_prov)
    assert_tree_close(rob, doc, CLI_REL)
    # `pwlctl analyze` exits 4 when a check fails (README, "Exit statuses"): this scenario's run
    # does not meet Theorem 10's dwell condition.
    out = cli("analyze", rel, "--json", check=False)
    assert out.returncode in (0, 4), out.stderr
    doc, cli_prov = split_provenance(json.loads(out.stdout))
    unchecked = pwlctl.Scenario.from_file(rel, check=False)
    an, py_prov = split_provenance(
        pwlctl.analyze(unchecked), ["pwlctl.analyze", f"scenario={unchecked!r}"])
    assert_same_provenance(py_prov, cli_prov)
    assert_tree_close(an, doc, CLI_REL)
