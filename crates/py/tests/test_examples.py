"""The examples of examples/python/ run and print what they claim."""

import os
import subprocess
import sys

import math

import pytest

from conftest import repo


# Nine significant digits printed.
PRINTED_REL = 1e-8


def run(name, *args):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    out = subprocess.run(
        [sys.executable, str(repo("examples", "python", name)), *args],
        cwd=repo(), capture_output=True, text=True, env=env, timeout=300,
    )
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_case1_plot(tmp_path):
    pytest.importorskip("matplotlib")
    out = run("case1_plot.py", "--out", str(tmp_path))
    # Table 3 of the eq43 preset (crates/sim/tests/data/presets_expected.rs, 6 digits).
    assert "switch  x1 0.0352267  x2 0.0324675" in out
    assert (tmp_path / "case1.png").stat().st_size > 10_000


def test_python_plant():
    out = run("python_plant.py")
    loop, sim = [line.split("=")[1].split()[:2] for line in out.splitlines() if "MSE of e" in line]
    assert "hands over to MRAC" in out
    # The hand-written loop and simulate() integrate the same f the same way; the numbers are
    # printed to 9 significant digits.
    for a, b in zip(loop, sim):
        assert math.isclose(float(a), float(b), rel_tol=PRINTED_REL)


def test_dask_monte_carlo(tmp_path):
    pytest.importorskip("distributed")
    out = run("dask_monte_carlo.py", "--samples", "6", "--out", str(tmp_path))
    assert "12 runs, 6 plants" in out
    assert (tmp_path / "monte_carlo_runs.csv").is_file()
