"""The paper's Case 1 (eq43 reading) with PID, MRAC and the switch controller, plotted with
matplotlib: x1 against the reference model, and the control.

    python examples/python/case1_plot.py [--out out/python]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; remove to show windows
import matplotlib.pyplot as plt  # noqa: E402

import pwlctl  # noqa: E402

HERE = Path(__file__).resolve().parent


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("out/python"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    sc = pwlctl.Scenario.from_file(HERE.parent / "paper" / "eq43-case1.toml")
    fig, (ax_x, ax_u) = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
    print(f"{sc.name}: MSE over 0-40 s (Table 3)")
    for kind in ["pid", "mrac", "switch"]:
        res = sc.run(kind)
        tr = res.trace
        mse = res.metrics["all"]["mse"]
        print(f"  {kind:<7} x1 {mse[0]:.6g}  x2 {mse[1]:.6g}  hand-overs {res.handovers}")
        ax_x.plot(tr["t"], tr["x1"], label=kind)
        ax_u.plot(tr["t"], tr["u"], label=kind)
    ax_x.plot(tr["t"], tr["xm1"], "k--", label="reference model")
    ax_x.set_ylabel("x1")
    ax_u.set_ylabel("u")
    ax_u.set_xlabel("t (s)")
    ax_x.legend()
    fig.suptitle("Zuo et al. (2017), Case 1, eq43 reading")
    path = args.out / "case1.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
