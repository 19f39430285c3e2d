#!/usr/bin/env python3
"""Closed loop from Python: a pwlctl controller FMU (FMI 3.0 or 2.0) against a piecewise-linear plant.

    python3 examples/fmu/closed_loop.py CONTROLLER.fmu PLANT.json [--out commands.csv]
                                        [--compare trace.csv]

CONTROLLER.fmu  written by `pwlctl export-fmu SCENARIO --out CONTROLLER.fmu` (any FMI version).
PLANT.json      the scenario's plant, partition and reference as pwlctl resolves them:
                `cargo run -p pwlctl-fmu-export --example plant -- SCENARIO > PLANT.json`.
--compare       a `trace.csv` of `pwlctl run` on the same scenario with `solver = "sampled"`:
                every command `u`, region and stage must be identical (bit for bit); exit 1 if not.

The loop is the sampled solver of pwlctl (`crates/sim/src/solver.rs`, `run_sampled`): at
t_k = k dt the controller reads r(t_k) and x(t_k) and returns u_k (read after setting the inputs:
the FMU's outputs depend directly on its inputs), the plant takes `substeps` classical RK4 steps
with u_k held in the region of x(t_k), then doStep advances the controller over dt. The step
size passed to doStep is computed as an importer would, (k+1) dt - k dt, which is not exactly
dt (e.g. 0.009999999999999787): the FMU accepts any whole number of its periods to 1e-6.

Needs FMPy (`pip install fmpy`); the plant arithmetic is written in the same order as pwlctl's so
that the two runs agree exactly, not merely closely.
"""

import argparse
import csv
import json
import math
import shutil
import sys

from fmpy import extract, read_model_description


# pwlctl's solvers call a run diverged once a plant state reaches this size
# (`BLOWUP` in crates/sim/src/solver.rs).
BLOWUP = 1e150


def classify(regions, x):
    """First region whose half-spaces `row . x <= rhs` all hold (0-based), or None."""
    for i, halfspaces in enumerate(regions):
        if all(dot(row, x) <= rhs for row, rhs in halfspaces):
            return i
    return None


def dot(row, x):
    s = 0.0
    for a, b in zip(row, x):
        s += a * b
    return s


def derivative(a, b, c, x, u):
    """a x + b u + c, summed in the order nalgebra uses (a x column by column, then b u, then c)."""
    n = len(x)
    out = []
    for i in range(n):
        s = a[i][0] * x[0]
        for j in range(1, n):
            s = s + a[i][j] * x[j]
        out.append(s + b[i] * u + c[i])
    return out


def rk4(a, b, c, x, u, h):
    k1 = derivative(a, b, c, x, u)
    k2 = derivative(a, b, c, [xi + ki * (h / 2.0) for xi, ki in zip(x, k1)], u)
    k3 = derivative(a, b, c, [xi + ki * (h / 2.0) for xi, ki in zip(x, k2)], u)
    k4 = derivative(a, b, c, [xi + ki * h for xi, ki in zip(x, k3)], u)
    return [
        xi + (p + q * 2.0 + s * 2.0 + w) * (h / 6.0)
        for xi, p, q, s, w in zip(x, k1, k2, k3, k4)
    ]


class Controller:
    """The FMU behind one interface for both FMI versions."""

    def __init__(self, path):
        self.md = read_model_description(path)
        self.dir = extract(path)
        self.version = self.md.fmiVersion
        vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.vr = vr
        cs = self.md.coSimulation
        if self.version.startswith("3"):
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.dir,
                                 modelIdentifier=cs.modelIdentifier, instanceName="pwlctl")
            self.fmu.instantiate()
            self.fmu.enterInitializationMode(startTime=0.0)
            self.fmu.exitInitializationMode()
            self.set_real, self.get_real = self.fmu.setFloat64, self.fmu.getFloat64
            self.get_int = self.fmu.getInt32
            self.dt = float(cs.fixedInternalStepSize)
        else:
            from fmpy.fmi2 import FMU2Slave

            self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                                 modelIdentifier=cs.modelIdentifier, instanceName="pwlctl")
            self.fmu.instantiate()
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
            self.fmu.exitInitializationMode()
            self.set_real, self.get_real = self.fmu.setReal, self.fmu.getReal
            self.get_int = self.fmu.getInteger
            self.dt = float(self.md.defaultExperiment.stepSize)
        self.inputs = [vr["r"]] + [vr["x%d" % (i + 1)] for i in range(self.states())]

    def states(self):
        return sum(1 for v in self.md.modelVariables
                   if v.causality == "input" and v.name.startswith("x"))

    def sample(self, r, x):
        """Set the inputs at this communication point and read (u, region, stage)."""
        self.set_real(self.inputs, [r] + list(x))
        u = self.get_real([self.vr["u"]])[0]
        region, stage = self.get_int([self.vr["region"], self.vr["stage"]])
        return u, region, stage

    def step(self, t, h):
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


def run(fmu_path, plant):
    ctl = Controller(fmu_path)
    dt, steps, m = plant["dt"], plant["steps"], plant["substeps"]
    if abs(ctl.dt - dt) > 1e-12 * dt:
        raise SystemExit("the FMU's period %r differs from the plant file's dt %r" % (ctl.dt, dt))
    a, b, c, regions = plant["a"], plant["b"], plant["c"], plant["regions"]
    x = list(plant["x0"])
    rows = []
    try:
        for k in range(steps + 1):
            t = k * dt
            ip = classify(regions, x)
            if ip is None:
                print("state %r outside the partition at t = %r: stopping" % (x, t))
                break
            u, region, stage = ctl.sample(plant["r"][k], x)
            rows.append((t, u, region, stage))
            if k == steps:
                break
            h = dt / m
            for _ in range(m):
                x = rk4(a[ip], b[ip], c[ip], x, u, h)
            if not all(math.isfinite(v) and abs(v) < BLOWUP for v in x):
                # pwlctl stops a diverging run here too (the trace ends at t_k).
                print("the plant state diverged after t = %r: stopping" % t)
                break
            ctl.step(t, (k + 1) * dt - t)
    finally:
        ctl.close()
    return ctl.version, rows


def compare(rows, trace_path):
    with open(trace_path, newline="") as f:
        trace = list(csv.DictReader(f))
    if len(trace) != len(rows):
        print("FAIL: %d samples from the FMU, %d in %s" % (len(rows), len(trace), trace_path))
        return False
    stage_of = {"pid": 0, "mrac": 1}
    for k, ((t, u, region, stage), row) in enumerate(zip(rows, trace)):
        want_u = float(row["u"])
        same_u = u == want_u or (u != u and want_u != want_u)
        if not same_u or region != int(row["region"]) or stage != stage_of[row["stage"]]:
            print("FAIL at sample %d (t = %r): FMU u = %r region %d stage %d, pwlctl u = %r "
                  "region %s stage %s" % (k, t, u, region, stage, want_u, row["region"],
                                          row["stage"]))
            return False
    return True


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("fmu")
    p.add_argument("plant")
    p.add_argument("--out", help="write t,u,region,stage per sample to this CSV")
    p.add_argument("--compare", help="pwlctl trace.csv (sampled solver) to compare with")
    args = p.parse_args()
    with open(args.plant) as f:
        plant = json.load(f)
    version, rows = run(args.fmu, plant)
    print("FMI %s: %d samples, u(0) = %r, u(end) = %r" % (version, len(rows), rows[0][1],
                                                          rows[-1][1]))
    if args.out:
        with open(args.out, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["t", "u", "region", "stage"])
            for t, u, region, stage in rows:
                w.writerow([repr(t), repr(u), region, stage])
    if args.compare:
        if not compare(rows, args.compare):
            return 1
        print("identical to %s: every u (bit for bit), region and stage of %d samples"
              % (args.compare, len(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
