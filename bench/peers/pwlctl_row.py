"""Turns pwlctl's outputs into result rows for table.py.

  pwlctl_row.py run TRACE.csv C_TRACE.csv WALL CPU   the `pwlctl run` row: MSE of e1, e2 from
      pwlctl's trace.csv, the largest |difference| of x, x_m to the C loop's frozen-per-sample
      trace (peers_c --semantics frozen --trace), and the wall and CPU time of one simulation
  pwlctl_row.py adaptive TRACE.csv PLANTS WALL CPU   the row of pwlctl's adaptive solver: MSE
      from its trace.csv, time per simulation from a 1-thread robustness study of PLANTS x 2
      simulations that took WALL, CPU seconds
  pwlctl_row.py located RTOL TRACE.csv PLANTS WALL CPU   the same for the adaptive solver with
      every region change located (switching = "located") at tolerance RTOL
  pwlctl_row.py robustness THREADS PLANTS WALL CPU   a `pwlctl robustness` row: 2 variants per
      plant, so 2 PLANTS simulations in WALL seconds of wall time and CPU seconds of CPU time
"""

import csv
import json
import sys


def read(path, columns):
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        sys.exit(f"error: {path}: no rows")
    missing = [c for c in columns if c not in rows[0]]
    if missing:
        sys.exit(f"error: {path}: no column {', '.join(missing)}")
    return [[float(r[c]) for c in columns] for r in rows]


def number(text, what):
    try:
        v = float(text)
    except ValueError:
        sys.exit(f"error: {what} must be a number, found {text!r}")
    if not v > 0.0:
        sys.exit(f"error: {what} must be positive, found {text!r}")
    return v


def main(argv):
    if len(argv) == 5 and argv[0] == "run":
        cols = ["t", "x1", "x2", "xm1", "xm2"]
        p = read(argv[1], cols)
        c = read(argv[2], cols)
        if len(p) != len(c):
            sys.exit(f"error: {len(p)} samples in {argv[1]}, {len(c)} in {argv[2]}")
        n = len(p)
        mse = [sum((r[3] - r[1]) ** 2 for r in p) / n, sum((r[4] - r[2]) ** 2 for r in p) / n]
        diff = max(abs(a - b) for rp, rc in zip(p, c) for a, b in zip(rp, rc))
        row = {"row": "pwlctl-run", "label": "pwlctl run (CLI)", "semantics": "frozen",
               "mse": mse, "samples": n, "trace_max_abs_diff": diff,
               "time_per_sim_s": number(argv[3], "WALL"),
               "cpu_per_sim_s": number(argv[4], "CPU")}
    elif len(argv) == 5 and argv[0] == "adaptive":
        p = read(argv[1], ["x1", "x2", "xm1", "xm2"])
        n = len(p)
        mse = [sum((r[2] - r[0]) ** 2 for r in p) / n, sum((r[3] - r[1]) ** 2 for r in p) / n]
        sims = 2 * int(number(argv[2], "PLANTS"))
        row = {"row": "pwlctl-adaptive", "label": "pwlctl adaptive DP45 1e-6",
               "semantics": "plant-ev", "mse": mse, "samples": n,
               "time_per_sim_s": number(argv[3], "WALL") / sims,
               "cpu_per_sim_s": number(argv[4], "CPU") / sims}
    elif len(argv) == 6 and argv[0] == "located":
        p = read(argv[2], ["x1", "x2", "xm1", "xm2"])
        n = len(p)
        mse = [sum((r[2] - r[0]) ** 2 for r in p) / n, sum((r[3] - r[1]) ** 2 for r in p) / n]
        sims = 2 * int(number(argv[3], "PLANTS"))
        row = {"row": f"pwlctl-located-{argv[1]}", "label": f"pwlctl located DP45 {argv[1]}",
               "semantics": "events", "mse": mse, "samples": n, "rtol": float(argv[1]),
               "time_per_sim_s": number(argv[4], "WALL") / sims,
               "cpu_per_sim_s": number(argv[5], "CPU") / sims}
    elif len(argv) == 5 and argv[0] == "robustness":
        threads = int(number(argv[1], "THREADS"))
        plants = int(number(argv[2], "PLANTS"))
        secs = number(argv[3], "WALL")
        cpu = number(argv[4], "CPU")
        sims = 2 * plants
        row = {"row": f"pwlctl-robustness-{threads}",
               "label": f"pwlctl robustness, {threads} thr.", "semantics": "frozen",
               "time_per_sim_s": secs / sims, "cpu_per_sim_s": cpu / sims,
               "sims_per_s": sims / secs, "sims_per_cpu_s": sims / cpu, "plants": plants,
               "sims": sims, "wall_s": secs, "cpu_s": cpu}
    else:
        sys.exit(__doc__)
    print(json.dumps(row))


if __name__ == "__main__":
    main(sys.argv[1:])
