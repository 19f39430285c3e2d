"""A plant written in Python against a pwlctl controller, step by step (the shape of a
hardware-in-the-loop loop: read the sensors, step the controller, write the actuator).

The plant is the eq45 actuator of the paper's Case 1 (with the identifier hand-over) plus a Coulomb-like friction on x2 that no
scenario file can express. The same loop is then run by `Scenario.simulate`, which integrates
the Python `f(t, x, u)` with RK4 substeps in Rust.

    python examples/python/python_plant.py
"""

from pathlib import Path

import numpy as np

import pwlctl

HERE = Path(__file__).resolve().parent

sc = pwlctl.Scenario.from_file(HERE.parent / "switching" / "eq45-case1-identifier.toml")
sc = sc.with_overrides({"simulation.t_end": 10.0})
P = sc.plant


def f(t, x, u):
    """dx/dt of the plant: the scenario's PWL model plus friction."""
    i = 0 if x[0] <= 0.1 else 1
    return P["a"][i] @ x + P["b"][i] * u - np.array([0.0, 0.5 * np.tanh(50.0 * x[1])])


def rk4(x, t, u, dt, m=4):
    """m RK4 steps of f over dt with u held (a zero-order hold)."""
    h = dt / m
    for _ in range(m):
        k1 = f(t, x, u)
        k2 = f(t + h / 2, x + h / 2 * k1, u)
        k3 = f(t + h / 2, x + h / 2 * k2, u)
        k4 = f(t + h, x + h * k3, u)
        x, t = x + (k1 + 2 * k2 + 2 * k3 + k4) * (h / 6), t + h
    return x


ctl = sc.controller("switch")
x, dt = np.array(sc.x0, dtype=float), sc.dt
err = []
for k in range(sc.steps + 1):
    t = k * dt
    r = sc.reference(t)
    out = ctl.step(r, x, dt)  # u now, from (r, x) now
    err.append(out.e)
    if out.handover:
        print(f"t = {t:.2f} s: region {out.region} hands over to MRAC (criterion {out.criterion})")
    x = rk4(x, t, out.u, dt)
err = np.array(err)
print("Python loop : MSE of e =", " ".join(f"{v:.8e}" for v in (err**2).mean(axis=0)))

res = sc.simulate(f, controller="switch", substeps=4)
mse = res.metrics["all"]["mse"]
print("simulate()  : MSE of e =", " ".join(f"{v:.8e}" for v in mse), f"({res.status})")
