"""numpy peer: fixed-step RK4 of the closed loop, vectorised over a batch of plants.

Semantics "stage", like peers.c --semantics stage: the plant's region (and so P_i), the
reference model's region and r(t) are evaluated inside each RK4 stage, from that stage's state
and time. One nominal run (a batch of one) gives the MSE; the Monte Carlo batch runs all plants
at once, each array row one plant (the seeded a21 perturbation of common.a21_factors).
"""

import argparse

import numpy as np

import common as c


def simulate(a21):
    """RK4 over the batch whose plants have last rows [a21[:, i], -4] in region i.

    a21: shape (N, 2). Returns the MSE of e1, e2 per plant, shape (N, 2)."""
    n = a21.shape[0]
    a22 = np.array([c.A[0][1, 1], c.A[1][1, 1]])
    b2 = c.B[1]
    am21 = np.array([c.AM[0][1, 0], c.AM[1][1, 0]])
    am22 = np.array([c.AM[0][1, 1], c.AM[1][1, 1]])
    bm2 = c.BM[1]
    # s = b_m^T P_i e = bm2 (P_i[1, 0] e1 + P_i[1, 1] e2)
    p21 = np.array([c.P[0][1, 0], c.P[1][1, 0]])
    p22 = np.array([c.P[0][1, 1], c.P[1][1, 1]])
    rows = np.arange(n)

    def f(y, r):
        x1, x2, xm1, xm2, f1, f2, k = y
        ip = (x1 > c.THRESHOLD).astype(np.intp)
        jm = (xm1 > c.THRESHOLD).astype(np.intp)
        u = f1 * x1 + f2 * x2 + k * r
        e1 = xm1 - x1
        e2 = xm2 - x2
        s = bm2 * (p21[ip] * e1 + p22[ip] * e2)
        d = np.empty_like(y)
        d[0] = x2
        d[1] = a21[rows, ip] * x1 + a22[ip] * x2 + b2 * u
        d[2] = xm2
        d[3] = am21[jm] * xm1 + am22[jm] * xm2 + bm2 * r
        d[4] = project(f1, s * x1)
        d[5] = project(f2, s * x2)
        d[6] = project(k, s * r)
        return d

    y = np.zeros((7, n))
    acc = np.zeros((2, n))
    h = c.DT
    for step in range(c.STEPS + 1):
        t = step * h
        e = y[2:4] - y[0:2]
        acc += e * e
        if step == c.STEPS:
            break
        k1 = f(y, c.r_of(t))
        k2 = f(y + 0.5 * h * k1, c.r_of(t + 0.5 * h))
        k3 = f(y + 0.5 * h * k2, c.r_of(t + 0.5 * h))
        k4 = f(y + h * k3, c.r_of(t + h))
        y = y + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        np.clip(y[4:], -c.BOUND, c.BOUND, out=y[4:])
    return (acc / (c.STEPS + 1)).T


def project(v, raw):
    """Box projection of an adaptive law: no motion out of [-BOUND, BOUND]."""
    out = (v >= c.BOUND) & (raw > 0.0) | (v <= -c.BOUND) & (raw < 0.0)
    return np.where(out, 0.0, raw)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=c.positive_int, default=5)
    ap.add_argument("--plants", type=c.positive_int, default=1000)
    ap.add_argument("--batch-repeats", type=c.positive_int, default=3)
    ap.add_argument("--seed", type=c.positive_int, default=1)
    a = ap.parse_args()
    nominal = np.array([[c.A[0][1, 0], c.A[1][1, 0]]])
    t_single, c_single, m = c.median_time(lambda: simulate(nominal), a.repeats)
    batch = {}
    if a.plants > 0 and a.batch_repeats > 0:
        a21 = nominal * c.a21_factors(a.plants, a.seed)
        tb, cb, res = c.median_time(lambda: simulate(a21), a.batch_repeats)
        batch = {
            "batch_s": tb,
            "sims_per_s": a.plants / tb,
            "sims_per_cpu_s": a.plants / cb,
            "batch_mean_mse": [float(v) for v in res.mean(axis=0)],
        }
    c.emit(peer="numpy", semantics="stage", mse=[float(v) for v in m[0]],
           time_per_sim_s=t_single, cpu_per_sim_s=c_single, repeats=a.repeats, plants=a.plants,
           **batch)


if __name__ == "__main__":
    main()
