"""python-control peer: the closed loop as one nonlinear system (nlsys) simulated with
input_output_response (SciPy RK45 underneath, rtol 1e-6, atol 1e-9 as for the SciPy peer).

Semantics "rhs": the update function picks the plant's region (and so P_i), the reference
model's region and r(t) from its arguments at every evaluation, with no event location: the
integrator's error control alone has to cope with the discontinuous right-hand side. r(t) is
computed inside the update function, because an input signal U given at the samples would be
interpolated linearly over [20, 20.01] instead of stepping at t = 20.
"""

import argparse
import time

T_IMPORT0 = time.perf_counter()
import control as ct  # noqa: E402  (timed: the import is part of what a user pays)
T_IMPORT = time.perf_counter() - T_IMPORT0

import numpy as np  # noqa: E402

import common as c  # noqa: E402

RTOL, ATOL = 1e-6, 1e-9


def updfcn(t, y, _u, _params):
    """dy/dt for y = (x1, x2, xm1, xm2, F1, F2, K)."""
    ip = 0 if y[0] <= c.THRESHOLD else 1
    jm = 0 if y[2] <= c.THRESHOLD else 1
    r = c.r_of(t)
    x, xm, fv, k = y[0:2], y[2:4], y[4:6], y[6]
    u = fv @ x + k * r
    s = c.BM @ c.P[ip] @ (xm - x)
    dfk = np.array([s * x[0], s * x[1], s * r])
    blocked = ((y[4:] >= c.BOUND) & (dfk > 0.0)) | ((y[4:] <= -c.BOUND) & (dfk < 0.0))
    dfk[blocked] = 0.0
    return np.concatenate((c.A[ip] @ x + c.B * u, c.AM[jm] @ xm + c.BM * r, dfk))


SYS = ct.nlsys(updfcn, None, inputs=0, outputs=7, states=7, name="peers_loop")


def simulate():
    """One 40 s run; returns x and x_m at the 4001 samples."""
    resp = ct.input_output_response(SYS, c.SAMPLES, 0.0, np.zeros(7),
                                    solve_ivp_method="RK45",
                                    solve_ivp_kwargs={"rtol": RTOL, "atol": ATOL})
    y = resp.states.T
    return y[:, 0:2], y[:, 2:4]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=c.positive_int, default=5)
    a = ap.parse_args()
    t, cput, (x, xm) = c.median_time(simulate, a.repeats)
    c.emit(peer="python-control", semantics="rhs", method="RK45", rtol=RTOL, atol=ATOL,
           mse=c.mse(x, xm), time_per_sim_s=t, cpu_per_sim_s=cput, repeats=a.repeats,
           import_s=T_IMPORT,
           version=ct.__version__)


if __name__ == "__main__":
    main()
