"""Median wall and CPU time of a command run REPEATS times (its output discarded).

Usage: timecmd.py REPEATS COMMAND [ARG ...]
Prints "WALL_S CPU_S": the medians of the wall time and of the CPU time (user + system, from the
child's resource usage, all its threads together). Exits with the command's status if it fails.
"""

import os
import statistics
import subprocess
import sys
import time


def main(argv):
    if len(argv) < 2:
        sys.exit(__doc__)
    try:
        reps = int(argv[0])
    except ValueError:
        sys.exit(f"error: REPEATS must be an integer, found {argv[0]!r}")
    if reps < 1:
        sys.exit(f"error: REPEATS must be at least 1, found {reps}")
    walls, cpus = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        p = subprocess.Popen(argv[1:], stdout=subprocess.DEVNULL)
        _, status, ru = os.wait4(p.pid, 0)
        walls.append(time.perf_counter() - t0)
        cpus.append(ru.ru_utime + ru.ru_stime)
        code = os.waitstatus_to_exitcode(status)
        if code != 0:
            print(f"error: {' '.join(argv[1:])} exited with {code}", file=sys.stderr)
            sys.exit(code if code > 0 else 1)
    print(f"{statistics.median(walls):.9f} {statistics.median(cpus):.9f}")


if __name__ == "__main__":
    main(sys.argv[1:])
