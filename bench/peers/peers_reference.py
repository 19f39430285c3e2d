"""High-accuracy reference: the event-locating integration of peers_scipy.py with DOP853 at
rtol 1e-12, atol 1e-14, both region boundaries located as terminal events and r split at t = 20.

Its MSE is the yardstick of the table. It is checked against the figures measured earlier and
independently on this machine type (bench/peers/README.md) by run.sh.
"""

import argparse

import common as c
from peers_scipy import simulate

RTOL, ATOL = 1e-12, 1e-14


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=c.positive_int, default=1)
    a = ap.parse_args()
    t, cput, (x, xm, restarts) = c.median_time(lambda: simulate("DOP853", RTOL, ATOL), a.repeats)
    c.emit(peer="reference", semantics="events", method="DOP853", rtol=RTOL, atol=ATOL,
           mse=c.mse(x, xm), time_per_sim_s=t, cpu_per_sim_s=cput, repeats=a.repeats,
           restarts=restarts)


if __name__ == "__main__":
    main()
