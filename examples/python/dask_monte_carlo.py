"""A Monte Carlo study on Dask: the switch controller with the identifier criterion against PID
on eq45 actuators whose physical parameters are drawn around Table 2's.

Every run is computed from the study and its index, by the same Rust code on whichever worker
gets it, so the DataFrame is the same as `pwlctl.sweep(study)` without a cluster.

    python examples/python/dask_monte_carlo.py                      # a LocalCluster, 2 workers
    python examples/python/dask_monte_carlo.py --scheduler tcp://head:8786 --samples 2000
"""

import argparse
from pathlib import Path

import pwlctl

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scheduler", help="address of a running Dask scheduler")
    ap.add_argument("--samples", type=int, default=40)
    ap.add_argument("--out", type=Path, default=Path("out/python"))
    args = ap.parse_args()

    from dask.distributed import Client, LocalCluster

    study = {
        "scenario": HERE.parent / "switching" / "eq45-case1-identifier.toml",
        "variants": ["pid", "switch:identifier"],
        "random": {
            "plant.parameters.k": {"percent": 20},
            "plant.parameters.mu": {"percent": 20},
            "plant.parameters.m": {"uniform": [0.8, 1.2]},
        },
        "samples": args.samples,
        "seed": 1,
    }
    if args.scheduler:
        client = Client(args.scheduler)
        cluster = None
    else:
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None)
        client = Client(cluster)
    try:
        df = pwlctl.sweep(study, client=client)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "monte_carlo_runs.csv"
    df.to_csv(path, index=False)
    print(f"{len(df)} runs, {df['point'].nunique()} plants; rows in {path}")
    print(df.groupby(["variant", "status"]).size().to_string())
    ok = df[df["status"] == "completed"]
    print("median whole-run MSE of x1 per variant:")
    print(ok.groupby("variant")["all.mse.x1"].median().to_string())
    wide = ok.pivot(index="point", columns="variant", values="all.mse.x1").dropna()
    wins = (wide["switch:identifier"] < wide["pid"]).mean()
    print(f"the switch beats PID on x1 for {100 * wins:.0f} % of the plants")


if __name__ == "__main__":
    main()
