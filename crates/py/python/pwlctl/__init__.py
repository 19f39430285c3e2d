"""pwlctl: adaptive switched control of piecewise-linear systems, the Rust engine in Python.

Scenarios are the TOML files of ``docs/scenario-format.md``::

    import pwlctl
    sc = pwlctl.Scenario.from_file("examples/paper/eq43-case1.toml")
    res = sc.run("switch")              # the scenario's solver, in Rust, GIL released
    res.status, res.metrics["all"]["mse"], res.handovers
    df = res.to_pandas()                # the trace.csv columns

    ctl = sc.controller("switch")       # the firmware's step, one sample at a time
    out = ctl.step(r, x, dt); out.u, out.stage, out.criterion

    sc.simulate(lambda t, x, u: ..., controller="pid")   # a plant written in Python

    pwlctl.compare(sc, ["pid", "mrac", "switch"])
    pwlctl.robustness(sc, ["pid", "switch:identifier"], plants=100)
    pwlctl.analyze(sc)
    pwlctl.reproduce("eq43")            # Tables 3-5, as `pwlctl reproduce`
    pwlctl.sweep(study, client=None)    # locally in parallel, or on a Dask cluster

Errors: a bad scenario (or study, or override) raises :class:`ScenarioError`, a
``ValueError`` whose message is the CLI's ``FILE: KEY: REASON``; a run that cannot go on
raises :class:`RunError`. A diverging run is not an error: ``RunResult.status`` says so.
"""

from ._pwlctl import (
    Controller,
    ControlOutput,
    RunError,
    RunResult,
    Scenario,
    ScenarioError,
    __version__,
    analyze,
    compare,
    reproduce,
    robustness,
)
from ._sweep import sweep, sweep_plan

__all__ = [
    "Controller",
    "ControlOutput",
    "RunError",
    "RunResult",
    "Scenario",
    "ScenarioError",
    "__version__",
    "analyze",
    "compare",
    "reproduce",
    "robustness",
    "sweep",
    "sweep_plan",
]
