"""Collects the peers' results (one JSON object per line, written by run.sh), prints the table
and the ratios of issue 9, and checks every peer's MSE against what its semantics explains.

Usage: table.py RESULTS.jsonl --tol NAME=REL [--tol ...]
Each tolerance is a bound on the relative difference of a row's MSE (both states) to the row it
is checked against; run.sh gives them, with their reasons. Exit status 1 if a check fails, 2 on
bad input.
"""

import argparse
import json
import math
import sys

# The figures measured earlier on this machine type (bench/peers/README.md): the high-accuracy
# reference (10 significant digits) and the C floor with regions chosen per stage (8 digits).
REFERENCE_FIGURES = (1.062336195e-3, 4.559418933e-3)
C_STAGE_FIGURES = (1.0623149e-3, 4.5623833e-3)


NOTES = """\
Semantics: stage = regions, P_i and r(t) chosen inside each RK4 stage; frozen = regions, P_i
and r(t_k+) chosen at each sample and held over the 10 ms step (pwlctl joint_rk4); events =
region changes located as terminal events (both boundaries), r split at t = 20; rhs = regions
and r(t) evaluated in every right-hand-side call, no event location; plant-ev = the plant's
region changes at its located crossing, the reference model's region and P_i at the samples
(pwlctl adaptive; its time: robustness, 1 thread). pwlctl located: the adaptive solver with
switching = "located" (every region change an event, the semantics of "events"; its time:
robustness, 1 thread).
Monte Carlo: C and numpy scale the two a21 entries by 1 + U(-0.2, 0.2) (SplitMix64, seed
1 + k); pwlctl robustness scales every entry of the last row of A_i and b_i (a21, a22, b2 of
both regions) and runs two variants (mrac, mrac:R=1.0, the same loop) per plant: its time per
simulation is its time / (2 x plants), process start included. pwlctl run: the time of
`pwlctl run` minus that of `pwlctl validate` (process start, parsing, validation); it
includes writing trace.csv, summary.json and the SVG/PNG plots."""


def rel(a, b):
    """Largest relative difference over the states of two MSE pairs."""
    return max(abs(x - y) / abs(y) for x, y in zip(a, b))


def load(path):
    rows = {}
    with open(path, encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            line = line.strip()
            if not line:
                continue
            try:
                d = json.loads(line)
            except json.JSONDecodeError as e:
                sys.exit(f"error: {path}:{n}: not JSON ({e})")
            if "row" not in d:
                sys.exit(f"error: {path}:{n}: no `row` key")
            rows[d["row"]] = d
    return rows


def fmt_time(s):
    if s is None or not math.isfinite(s):
        return ""
    if s < 1e-3:
        return f"{s * 1e6:.0f} us"
    if s < 1.0:
        return f"{s * 1e3:.3g} ms"
    return f"{s:.3g} s"


def fmt(v, spec):
    return "" if v is None or not math.isfinite(v) else format(v, spec)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results")
    ap.add_argument("--tol", action="append", default=[], metavar="NAME=REL")
    a = ap.parse_args()
    tol = {}
    for t in a.tol:
        name, _, value = t.partition("=")
        try:
            tol[name] = float(value)
        except ValueError:
            sys.exit(f"error: --tol {t}: expected NAME=REL with a number")
    rows = load(a.results)
    if "reference" not in rows:
        sys.exit("error: no `reference` row in the results")
    ref = rows["reference"]["mse"]

    order = ["c-stage", "c-frozen", "pwlctl-run", "pwlctl-robustness-1", "pwlctl-robustness-2",
             "pwlctl-adaptive", "pwlctl-located-1e-6", "pwlctl-located-1e-7", "numpy", "scipy", "python-control", "reference"]
    print()
    head = (f"{'peer':<26} {'semantics':<9} {'wall/sim':>9} {'CPU/sim':>9} {'MC sims/s':>9} "
            f"{'per CPU-s':>9} {'MSE x1':>16} {'MSE x2':>16} {'rel. x1':>8} {'rel. x2':>8}")
    print(head)
    print("-" * len(head))
    for key in order:
        d = rows.get(key)
        if d is None:
            continue
        m = d.get("mse") or [float("nan")] * 2
        print(f"{d['label']:<26} {d['semantics']:<9} {fmt_time(d.get('time_per_sim_s')):>9} "
              f"{fmt_time(d.get('cpu_per_sim_s')):>9} {fmt(d.get('sims_per_s'), '.0f'):>9} "
              f"{fmt(d.get('sims_per_cpu_s'), '.0f'):>9} {fmt(m[0], '.10e'):>16} "
              f"{fmt(m[1], '.10e'):>16} {fmt(abs(m[0] - ref[0]) / ref[0], '.1e'):>8} "
              f"{fmt(abs(m[1] - ref[1]) / ref[1], '.1e'):>8}")
    print("(wall/sim: median wall time of one 40 s simulation; CPU/sim: its CPU time; MC sims/s:")
    print("Monte Carlo simulations per second of wall time, per CPU-s: per second of CPU time;")
    print("rel.: relative difference of the MSE to the high-accuracy reference's.)")
    print()
    print(NOTES)
    if "python-control" in rows:
        print(f"python-control import: {fmt_time(rows['python-control'].get('import_s'))} "
              "(not in its per-simulation time).")

    c_frozen = rows.get("c-frozen")
    p1 = rows.get("pwlctl-robustness-1")
    p2 = rows.get("pwlctl-robustness-2")
    if c_frozen and p1 and p2:
        print()
        print("Ratios of issue 9 (C: the loop frozen per sample, the same computation as "
              "pwlctl's):")
        print(f"  pwlctl per-simulation time (robustness, 1 thread) / C:    "
              f"{p1['time_per_sim_s'] / c_frozen['time_per_sim_s']:.2f} wall, "
              f"{p1['cpu_per_sim_s'] / c_frozen['cpu_per_sim_s']:.2f} CPU")
        print(f"  pwlctl MC sims/s (robustness, 2 threads) / C, 1 thread:  "
              f"{p2['sims_per_s'] / c_frozen['sims_per_s']:.2f} wall, "
              f"{p2['sims_per_cpu_s'] / c_frozen['sims_per_cpu_s']:.2f} per CPU-s")
        sp = rows.get("scipy")
        if sp:
            # The fastest located row at least as accurate as SciPy (both states), against the
            # reference; the issue's ratio is taken at the same or better accuracy.
            acc = lambda d: [abs(a - b) / b for a, b in zip(d["mse"], ref)]
            ok = [d for k, d in rows.items() if k.startswith("pwlctl-located-")
                  and all(a <= b for a, b in zip(acc(d), acc(sp)))]
            if ok:
                best = min(ok, key=lambda d: d["cpu_per_sim_s"])
                print(f"  SciPy solve_ivp RK45 with events / pwlctl located "
                      f"(rtol {best['rtol']:g}, at least SciPy's accuracy): "
                      f"{sp['time_per_sim_s'] / best['time_per_sim_s']:.0f} wall, "
                      f"{sp['cpu_per_sim_s'] / best['cpu_per_sim_s']:.0f} CPU")
            else:
                print("  no pwlctl located row is as accurate as SciPy's")
        if "pwlctl-run" in rows:
            r = rows["pwlctl-run"]
            print(f"  pwlctl run (one simulation, CLI) / C:                    "
                  f"{r['time_per_sim_s'] / c_frozen['time_per_sim_s']:.0f} wall, "
                  f"{r['cpu_per_sim_s'] / c_frozen['cpu_per_sim_s']:.0f} CPU")

    # The checks: (what, value, tolerance name).
    checks = [("reference vs the figures measured earlier", rel(ref, REFERENCE_FIGURES),
               "reference")]
    against = {
        "c-stage": ("reference", "c-stage"),
        "c-frozen": ("reference", "c-frozen"),
        "numpy": ("c-stage", "numpy"),
        "scipy": ("reference", "scipy"),
        "python-control": ("reference", "python-control"),
        "pwlctl-run": ("c-frozen", "pwlctl"),
        "pwlctl-adaptive": ("reference", "pwlctl-adaptive"),
    }
    if "c-stage" in rows:
        checks.append(("c-stage vs the figures measured earlier",
                       rel(rows["c-stage"]["mse"], C_STAGE_FIGURES), "c-stage-figures"))
    for key, (base, tname) in against.items():
        if key in rows and base in rows:
            checks.append((f"{key} vs {base}", rel(rows[key]["mse"], rows[base]["mse"]), tname))
    for key in [k for k in rows if k.startswith("pwlctl-located-")]:
        checks.append((f"{key} vs reference", rel(rows[key]["mse"], ref), "pwlctl-located"))
    if "numpy" in rows and "c-stage" in rows and "batch_mean_mse" in rows["numpy"]:
        checks.append(("numpy batch mean MSE vs c-stage batch (same plants)",
                       rel(rows["numpy"]["batch_mean_mse"], rows["c-stage"]["batch_mean_mse"]),
                       "numpy"))
    if "pwlctl-run" in rows and "trace_max_abs_diff" in rows["pwlctl-run"]:
        checks.append(("pwlctl trace vs c-frozen trace, max |diff| of x, x_m",
                       rows["pwlctl-run"]["trace_max_abs_diff"], "pwlctl-trace"))
    print()
    print("Checks (relative difference of the MSE unless stated; tolerances and reasons in "
          "run.sh):")
    failed = 0
    for what, value, tname in checks:
        if tname not in tol:
            sys.exit(f"error: no tolerance `{tname}` given (--tol {tname}=REL)")
        ok = math.isfinite(value) and value <= tol[tname]
        failed += not ok
        mark = "ok  " if ok else "FAIL"
        print(f"  {mark} {what:<58} {value:.2e} <= {tol[tname]:.0e}")
    if failed:
        print(f"{failed} check(s) failed", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
