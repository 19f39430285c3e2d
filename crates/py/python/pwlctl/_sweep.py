"""Parameter sweeps: one study, run locally in parallel or as Dask tasks.

A study is a dict (the Python description of a study)::

    study = {
        "scenario": "examples/paper/eq45-case1.toml",   # a path, or a pwlctl.Scenario
        "variants": ["pid", "switch:identifier"],        # as `pwlctl compare --controller`
        # either an explicit list of points (each a dict of dotted key path -> value) ...
        "points": [{"controller.mrac.region[0].gamma_f": 1.0}, ...],
        # ... or a grid (cartesian product, last key fastest) and/or seeded random draws
        "grid": {"simulation.dt": [0.01, 0.005]},
        "random": {"plant.parameters.k": {"percent": 20},          # nominal x (1 + U(-0.2, 0.2))
                   "plant.parameters.mu": {"uniform": [15, 25]}},  # also normal, lognormal
        "samples": 100,     # random draws per grid point
        "seed": 1,          # point p draws from a SplitMix64 stream seeded with seed + p
    }

Run ``i`` is point ``i // len(variants)`` with variant ``i % len(variants)``; every run is
computed from the study and its index alone, by the same Rust code wherever it runs, so the
result does not depend on where or in which order the runs are computed. The result is a
pandas DataFrame with one row per run, with the columns of ``runs.csv`` of ``pwlctl sweep``:
``index, point, variant``, one column per varied key, ``status, status_t, handovers,
handover_times``, ``WINDOW.METRIC.xJ`` / ``WINDOW.METRIC`` per metric window, ``error``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

from . import _pwlctl


def _normalise(study: Dict[str, Any]) -> Dict[str, Any]:
    """The study with its scenario as ``{"toml", "file", "dir"}``: the text travels with the
    study, so workers need no access to the client's files (only to CSV references, if any)."""
    if isinstance(study, (str, os.PathLike)):
        raise NotImplementedError(
            "study files of `pwlctl sweep` are not read yet (that command has not landed); "
            "give the study as a dict (see help(pwlctl.sweep))"
        )
    if not isinstance(study, dict):
        raise TypeError(f"a study is a dict, found {type(study).__name__}")
    out = dict(study)
    sc = out.get("scenario")
    if isinstance(sc, _pwlctl.Scenario):
        base = sc.base_dir
        out["scenario"] = {
            "toml": sc.to_toml(),
            "file": sc.file,
            "dir": None if base is None else str(base),
        }
    elif isinstance(sc, (str, os.PathLike)):
        p = Path(sc)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as e:
            raise _pwlctl.ScenarioError(f"{p}: -: cannot read the file: {e}") from e
        out["scenario"] = {"toml": text, "file": str(p), "dir": str(p.resolve().parent)}
    elif isinstance(sc, dict) and "toml" in sc:
        pass
    elif sc is None:
        raise _pwlctl.ScenarioError("<study>: scenario: missing")
    else:
        raise _pwlctl.ScenarioError(
            f"<study>: scenario: expected a path or a pwlctl.Scenario, found {type(sc).__name__}"
        )
    return out


def sweep_plan(study: Dict[str, Any]) -> Tuple[List[str], int]:
    """The columns of the study's DataFrame and its number of runs (validates the study)."""
    return _pwlctl.sweep_plan(_normalise(study))


def _rows(study: Dict[str, Any], indices: Sequence[int]) -> List[list]:
    """The rows of runs ``indices`` (a Dask task: runs in parallel in Rust on the worker)."""
    return _pwlctl.sweep_rows(study, list(indices))


def sweep(
    study: Dict[str, Any],
    client: Optional[Any] = None,
    chunk_size: Optional[int] = None,
):
    """Runs a study and returns a pandas DataFrame with one row per run (see the module docs).

    Without ``client`` the runs are computed here, in parallel in Rust with the GIL released.
    With a ``dask.distributed.Client`` the run indices are split into chunks of ``chunk_size``
    (default: about four chunks per worker) and each chunk is one Dask task, computed on a
    worker by the same Rust code; the rows are identical either way. Workers need ``pwlctl``
    installed (the same version) and nothing else: the scenario's text travels with the study.

    A run whose point the scenario rejects is a row with ``status == "error"`` and the message
    in ``error``; a study that is not valid raises ``ScenarioError`` naming its key.
    """
    import pandas as pd

    st = _normalise(study)
    columns, runs = _pwlctl.sweep_plan(st)
    if client is None:
        rows = _rows(st, range(runs))
    else:
        try:
            workers = max(1, len(client.scheduler_info().get("workers", {})))
        except Exception:  # a client without scheduler information: assume one worker
            workers = 1
        size = chunk_size or max(1, math.ceil(runs / (4 * workers)))
        chunks = [list(range(a, min(a + size, runs))) for a in range(0, runs, size)]
        # A list, so that the dict travels as one object (a dict would be scattered per key).
        [shared] = client.scatter([st], broadcast=True)
        futures = [client.submit(_rows, shared, c, pure=False) for c in chunks]
        rows = [r for part in client.gather(futures) for r in part]
    df = pd.DataFrame(rows, columns=columns)
    return df.sort_values("index", kind="stable").reset_index(drop=True)
