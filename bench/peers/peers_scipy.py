"""SciPy peer: solve_ivp with terminal events at both region boundaries, restarted at each.

Semantics "events": the plant's region (and so P_i) and the reference model's region change at
the located crossing of x1 = 0.1 and x_m1 = 0.1 (terminal events, one per boundary, direction
given by the current region), and r changes at t = 20 (the integration is split there). Between
two such instants the right-hand side is smooth, so the solver meets its tolerances. The same
code with DOP853 and rtol 1e-12 is the high-accuracy reference (peers_reference.py).
"""

import argparse

import numpy as np
from scipy.integrate import solve_ivp

import common as c


def rhs(ip, jm, r):
    """The closed loop's right-hand side with the plant in region ip, the reference model in
    region jm and the reference r held: y = (x1, x2, xm1, xm2, F1, F2, K)."""
    a, am, p = c.A[ip], c.AM[jm], c.P[ip]
    bm_p = c.BM @ p  # b_m^T P_i

    def f(_t, y):
        x, xm, fv, k = y[0:2], y[2:4], y[4:6], y[6]
        u = fv @ x + k * r
        s = bm_p @ (xm - x)
        dfk = np.array([s * x[0], s * x[1], s * r])
        # the projection onto [-BOUND, BOUND] (never active here): no motion out of the box
        blocked = ((y[4:] >= c.BOUND) & (dfk > 0.0)) | ((y[4:] <= -c.BOUND) & (dfk < 0.0))
        dfk[blocked] = 0.0
        return np.concatenate((a @ x + c.B * u, am @ xm + c.BM * r, dfk))

    return f


def boundary(index, region):
    """Terminal event of y[index] = THRESHOLD, armed in the direction that leaves `region`."""

    def g(_t, y):
        return y[index] - c.THRESHOLD

    g.terminal = True
    g.direction = 1.0 if region == 0 else -1.0
    return g


def simulate(method="RK45", rtol=1e-6, atol=1e-9):
    """One 40 s run. Returns (x, xm) at the 4001 samples and the number of restarts."""
    y = np.zeros(7)
    ip, jm = 0, 0  # x1 = x_m1 = 0 <= 0.1: both in region 1
    out = np.empty((c.STEPS + 1, 7))
    out[0] = y
    done = 1  # samples filled so far
    restarts = 0
    for t0, t1, r in ((0.0, c.T_SWITCH, 1.0), (c.T_SWITCH, c.T_END, -1.0)):
        t = t0
        while True:
            sel = c.SAMPLES[done:]
            sel = sel[sel <= t1]
            sol = solve_ivp(rhs(ip, jm, r), (t, t1), y, method=method, rtol=rtol, atol=atol,
                            t_eval=sel, events=[boundary(0, ip), boundary(2, jm)])
            if sol.status == -1:
                raise RuntimeError(f"solve_ivp failed at t = {t}: {sol.message}")
            k = sol.t.size
            out[done:done + k] = sol.y.T
            done += k
            if sol.status != 1:  # reached t1, which is a sample (20 or 40)
                if k == 0 or abs(sol.t[-1] - t1) > 1e-12:
                    raise RuntimeError(f"segment end {t1} is not the last sample")
                y = sol.y[:, -1]
                break
            restarts += 1
            if sol.t_events[0].size:
                t, y, ip = sol.t_events[0][0], sol.y_events[0][0], 1 - ip
            else:
                t, y, jm = sol.t_events[1][0], sol.y_events[1][0], 1 - jm
    if done != c.STEPS + 1:
        raise RuntimeError(f"{done} samples filled, {c.STEPS + 1} expected")
    return out[:, 0:2], out[:, 2:4], restarts


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=c.positive_int, default=7)
    a = ap.parse_args()
    t, cput, (x, xm, restarts) = c.median_time(simulate, a.repeats)
    c.emit(peer="scipy", semantics="events", method="RK45", rtol=1e-6, atol=1e-9,
           mse=c.mse(x, xm), time_per_sim_s=t, cpu_per_sim_s=cput, repeats=a.repeats,
           restarts=restarts)


if __name__ == "__main__":
    main()
