"""Wall time, user and system CPU time and peak resident memory of one command.

Usage: rusage.py COMMAND [ARG ...]
Prints "WALL_S USER_S SYS_S MAXRSS_KB" (the child's resource usage, all its threads together;
its standard output is discarded). Exits with the command's status if it fails.
"""

import os
import subprocess
import sys
import time


def main(argv):
    if not argv:
        sys.exit(__doc__)
    t0 = time.perf_counter()
    p = subprocess.Popen(argv, stdout=subprocess.DEVNULL)
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        print(f"error: {' '.join(argv)} exited with {code}", file=sys.stderr)
        sys.exit(code if code > 0 else 1)
    print(f"{wall:.6f} {ru.ru_utime:.6f} {ru.ru_stime:.6f} {ru.ru_maxrss}")


if __name__ == "__main__":
    main(sys.argv[1:])
