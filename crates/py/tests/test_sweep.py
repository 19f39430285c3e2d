"""Sweeps: rows equal the individual runs, draws are reproducible from the run index, and a Dask
LocalCluster with two worker processes gives the same DataFrame as the local run."""

import math

import numpy as np
import pandas as pd
import pytest

import pwlctl
from conftest import repo

# A sweep row and the run it stands for are the same Rust computation.
SAME_RTOL = 1e-12

EQ45 = repo("examples", "paper", "eq45-case1.toml")


def short(path=EQ45, t_end=4.0):
    return pwlctl.Scenario.from_file(path).with_overrides({"simulation.t_end": t_end})


def monte_carlo(samples=12):
    return {
        "scenario": short(),
        "variants": ["pid", "switch:identifier"],
        "random": {
            "plant.parameters.k": {"percent": 20},
            "plant.parameters.mu": {"uniform": [15.0, 25.0]},
        },
        "samples": samples,
        "seed": 7,
    }


def test_rows_equal_individual_runs():
    sc = short()
    grid = {"controller.mrac.region[0].gamma_f": [1.0, 10.0], "simulation.dt": [0.01, 0.005]}
    df = pwlctl.sweep({"scenario": sc, "variants": ["mrac", "switch"], "grid": grid})
    assert len(df) == 2 * 2 * 2
    assert list(df["index"]) == list(range(8))
    # Run i is point i // 2 with variant i % 2; the grid's last key varies fastest.
    assert list(df["variant"]) == ["mrac", "switch"] * 4
    assert list(df["simulation.dt"]) == [0.01, 0.01, 0.005, 0.005] * 2
    for _, row in df.iterrows():
        point = {k: row[k] for k in grid}
        res = sc.with_overrides(point).run(row["variant"])
        assert row["status"] == res.status == "completed"
        for w, m in res.metrics.items():
            for j in (1, 2):
                assert math.isclose(row[f"{w}.mse.x{j}"], m["mse"][j - 1], rel_tol=SAME_RTOL)
                assert math.isclose(row[f"{w}.itae.x{j}"], m["itae"][j - 1], rel_tol=SAME_RTOL)
            assert row[f"{w}.region_changes"] == len(m["region_changes"])
        assert row["handovers"] == len(res.handovers)


def test_columns_are_those_of_runs_csv():
    cols, runs = pwlctl.sweep_plan(monte_carlo(3))
    assert runs == 6
    head = ["index", "point", "variant", "plant.parameters.k", "plant.parameters.mu",
            "status", "status_t", "handovers", "handover_times"]
    assert cols[: len(head)] == head
    assert cols[len(head)] == "all.mse.x1" and cols[-1] == "error"
    # 4 per-state metrics x 2 states + 8 scalars per window, windows all, r+1, r-1.
    assert len(cols) == len(head) + 3 * (4 * 2 + 8) + 1


def test_draws_are_reproducible_and_in_range():
    a = pwlctl.sweep(monte_carlo())
    b = pwlctl.sweep(monte_carlo())
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    k = a["plant.parameters.k"]
    # k nominal 221 (Table 2) scaled by 1 + U(-0.2, 0.2).
    assert ((k >= 221 * 0.8) & (k < 221 * 1.2)).all()
    mu = a["plant.parameters.mu"]
    assert ((mu >= 15.0) & (mu < 25.0)).all()
    # Both variants of a point see the same draw; different points different draws.
    assert (a.groupby("point")["plant.parameters.k"].nunique() == 1).all()
    assert a["plant.parameters.k"].nunique() == 12
    # Another seed, other draws.
    other = pwlctl.sweep({**monte_carlo(), "seed": 8})
    assert not np.allclose(other["plant.parameters.k"], k)


def test_a_rejected_point_is_an_error_row():
    df = pwlctl.sweep({
        "scenario": short(),
        "variants": ["pid"],
        "points": [{"simulation.dt": 0.01}, {"simulation.dt": -1.0}],
    })
    assert list(df["status"]) == ["completed", "error"]
    assert "simulation.dt" in df["error"][1] and df["error"][0] == ""
    assert math.isnan(df["all.mse.x1"][1])


@pytest.mark.parametrize(
    "patch, key",
    [
        ({"variants": ["lqr"]}, "--controller lqr"),
        ({"sampels": 3}, "sampels"),
        ({"samples": 0}, "samples"),
        ({"random": {"plant.parameters.k": {"cauchy": [0, 1]}}}, "random.plant.parameters.k"),
        ({"random": {"plant.parameters.k": {"uniform": [2.0, 1.0]}}}, "random.plant.parameters.k.uniform"),
        ({"random": {"simulation.steps": {"percent": 10}}}, "random.simulation.steps.percent"),
        ({"points": [{"simulation.dt": 0.01}]}, "random"),
    ],
)
def test_bad_studies_name_the_key(patch, key):
    with pytest.raises(ValueError) as e:
        pwlctl.sweep_plan({**monte_carlo(), **patch})
    assert e.value.key == key, str(e.value)


def test_local_cluster_equals_local():
    distributed = pytest.importorskip("distributed")
    study = monte_carlo(samples=10)
    local = pwlctl.sweep(study)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, distributed.Client(cluster) as client:
        remote = pwlctl.sweep(study, client=client, chunk_size=3)
        # The tasks ran on both worker processes, not in this one.
        assert len(client.scheduler_info()["workers"]) == 2
    # Identity is the claim (the same code on the same inputs), so the comparison is exact.
    pd.testing.assert_frame_equal(local, remote, check_exact=True)
    assert len(local) == 20 and (local["status"] == "completed").all()
