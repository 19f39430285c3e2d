"""The scenario of bench/peers/peers.toml as constants, shared by the Python peers.

Only data and bookkeeping live here (the matrices, the sample grid, the seeded perturbation,
timing and the JSON line each peer prints); every peer writes its own dynamics and integration.
"""

import argparse
import json
import statistics
import sys
import time

import numpy as np

THRESHOLD = 0.1  # region 1 while x1 <= 0.1 (plant) / x_m1 <= 0.1 (reference model)
A = [np.array([[0.0, 1.0], [8.0, -4.0]]), np.array([[0.0, 1.0], [2.0, -4.0]])]
B = np.array([0.0, 8.0])
AM = [np.array([[0.0, 1.0], [-10.0, -5.0]]), np.array([[0.0, 1.0], [-5.0, -5.0]])]
BM = np.array([0.0, 2.0])
P = [np.array([[3.0, 1.0], [1.0, 1.0]]), np.array([[3.0, 1.0], [1.0, 2.0]])]
BOUND = 100.0  # projection box of F and K (never reached)
T_SWITCH = 20.0  # r = +1 for t <= 20, -1 after
T_END = 40.0
DT = 0.01
STEPS = 4000
SAMPLES = np.arange(STEPS + 1) * DT  # t_k = k dt, as pwlctl and the C loop compute them


def r_of(t):
    """The reference r(t): +1 for t <= 20, -1 after."""
    return 1.0 if t <= T_SWITCH else -1.0


def mse(x, xm):
    """MSE of e = x_m - x per state over the samples; x, xm have shape (samples, 2)."""
    e = np.asarray(xm) - np.asarray(x)
    return [float(v) for v in np.mean(e * e, axis=0)]


MASK = (1 << 64) - 1


def splitmix64(state):
    """One SplitMix64 step (Steele, Lea & Flood 2014): returns (new state, 64 random bits)."""
    state = (state + 0x9E3779B97F4A7C15) & MASK
    z = state
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
    return state, z ^ (z >> 31)


def a21_factors(plants, seed=1, spread=0.2):
    """Per plant k the factors of the two a21 entries, 1 + U(-spread, spread), drawn from
    SplitMix64 seeded with seed + k: the same draws as peers.c. Shape (plants, 2)."""
    out = np.empty((plants, 2))
    for k in range(plants):
        s = seed + k
        for m in range(2):
            s, bits = splitmix64(s)
            u = (bits >> 11) / float(1 << 53)
            lo, hi = -spread, spread
            out[k, m] = 1.0 + (lo + (hi - lo) * u)
    return out


def median_time(fn, repeats):
    """Median wall and CPU time of fn() over max(repeats, 1) calls, and the last call's result.

    CPU time (time.process_time, all threads) is what a call costs whatever else the machine
    is doing; wall time is what one waits."""
    walls, cpus = [], []
    result = None
    for _ in range(max(repeats, 1)):
        t0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus), result


def emit(**fields):
    """Print the peer's result as one JSON line on stdout."""
    json.dump(fields, sys.stdout)
    sys.stdout.write("\n")


def positive_int(text):
    """argparse type: an integer >= 0 (a clear error otherwise)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, found {text!r}")
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, found {text!r}")
    return v
