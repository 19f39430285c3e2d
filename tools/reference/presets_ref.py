#!/usr/bin/env python3
"""Independent reference implementation of the pwlctl presets `eq43` and `eq45`.

Written from the project's specification alone (docs/specs/presets.md, the paper
zuo-2017 and the trace CSV format of docs/scenario-format.md); it shares no code with the Rust
crates. Pure standard-library Python so that it runs on a bare python3.

Usage:
    python3 presets_ref.py tables                 # Tables 3/4/5 of both presets as JSON
    python3 presets_ref.py check                  # compare with docs/specs/presets.md, exit 1 if rel. err > 1e-5
    python3 presets_ref.py trace PRESET CASE CONTROLLER OUT.csv [--pid-adapt]
        PRESET eq43|eq45, CASE 1|2, CONTROLLER pid|mrac|switch
    python3 presets_ref.py summary                # switch times and final F, K of all 12 runs

Semantics ("joint"): samples t_k = k*dt, dt = 0.01. At each t_k the plant region (by x1), the
reference model's region (by x_m1), the switch stage (switch test with u_PID from the state and r at
t_k) and r (its value just after t_k) are decided and frozen over [t_k, t_k + dt). All continuous
states (x, x_m, z, F_1, K_1, F_2, K_2) then take one classical RK4 step together, with u evaluated
inside every RK4 stage from that stage's states.

Choices not pinned down by docs/specs/presets.md (made here, keep them in sync with the Rust fixtures' tests):
- t_k is printed as repr(k * 0.01) (so e.g. 19.990000000000002); decisions use the index k.
- The `pid` controller runs no adaptive laws: its F, K columns stay 0.0 (`--pid-adapt` runs the
  laws (11) as passive observers instead; u and the tables are unaffected).
- With `pinv_zero` off (eq45) and F_i = 0 exactly, the switch test is skipped (x_hat empty).
- The switch test is also evaluated at the last sample; the test and the logged u use r(t_k).
- Projection only zeroes outward derivative entries at a bound (no clamping after a step); the
  bounds are never reached in the presets.
"""

import json
import math
import sys

# --------------------------------------------------------------------------------------------------
# Physical parameters (paper, Table 2) and the plant readings
# --------------------------------------------------------------------------------------------------

K_SPRING = 221.0            # k (the paper's Table 2; used as the number in eq. (45))
GAMMA = (-229.0, -223.0)    # gamma_1, gamma_2 (resistance coefficients of region 1, 2)
MASS = 1.0                  # m (kg)
S_MM2, S1_MM2, S2_MM2 = 10.0, 2.0, 4.0   # piston, rod and stem areas (mm^2)
MU_MM2_S = 20.4             # control fluid viscosity (mm^2/s)
LP_MM = 40.0                # guide hole length (mm)
DP_MM = 10.0                # guide hole diameter (mm)
K_PV = 1.0
P_IN = 1.0

# Values listed in docs/specs/presets.md (only used to check the matrices computed below).
PRESETS_A22 = {
    "eq43": (-3.654491662654333e-05, -3.558740789397014e-05),
    "eq45": (3.654491662654333e-05, 3.558740789397014e-05),
}
PRESETS_A21 = {"eq43": (-450.0, -444.0), "eq45": (8.0, 2.0)}
PRESETS_B2 = 8.0


def viscous_coefficient(gamma_abs):
    """|gamma| * 128 mu l_p / (pi d_p^4) * (S - S2)(S - S1), all in SI units (m, m^2, m^2/s)."""
    mu = MU_MM2_S * 1e-6            # m^2/s
    lp = LP_MM * 1e-3               # m
    dp = DP_MM * 1e-3               # m
    s, s1, s2 = S_MM2 * 1e-6, S1_MM2 * 1e-6, S2_MM2 * 1e-6   # m^2
    return gamma_abs * 128.0 * mu * lp / (math.pi * dp ** 4) * (s - s2) * (s - s1)


def plant(preset):
    """Return ((A_1, A_2), b) for a preset; A_i = [[0, 1], [a21, a22]], b = [0, b2]."""
    mats = []
    for g in GAMMA:
        c = viscous_coefficient(abs(g))      # >= 0
        if preset == "eq43":
            # sign of eq. (43): the resistance acts as a restoring force
            a21 = -(K_SPRING + abs(g)) / MASS
            a22 = -c / MASS
        elif preset == "eq45":
            # eq. (45) as printed: a21 = -(k + gamma)/m, a22 = -(gamma * visc)/m
            a21 = -(K_SPRING + g) / MASS
            a22 = -math.copysign(c, g) / MASS
        else:
            raise ValueError("unknown preset %r" % preset)
        mats.append(((0.0, 1.0), (a21, a22)))
    # b2 = (S - S1) k_pv p_in / m with S, S1 in mm^2 as docs/specs/presets.md lists (b2 = 8)
    b2 = (S_MM2 - S1_MM2) * K_PV * P_IN / MASS
    return tuple(mats), (0.0, b2)


def check_plant(preset):
    (a1, a2), b = plant(preset)
    ok = True
    for i, a in enumerate((a1, a2)):
        if a[1][0] != PRESETS_A21[preset][i]:
            ok = False
        want = PRESETS_A22[preset][i]
        if abs(a[1][1] - want) > 1e-14 * abs(want):
            ok = False
    if b[1] != PRESETS_B2:
        ok = False
    return ok


# --------------------------------------------------------------------------------------------------
# Controller and reference model data (paper eqs. (47), (49), (50))
# --------------------------------------------------------------------------------------------------

AM = (((0.0, 1.0), (-10.0, -5.0)), ((0.0, 1.0), (-5.0, -5.0)))
BM = (0.0, 2.0)
KP = ((20.0, 1.0), (15.0, 3.0))
KI = ((10.0, 1.0), (2.0, 2.0))
PM = (((3.0, 1.0), (1.0, 1.0)), ((3.0, 1.0), (1.0, 2.0)))
R_GAIN = 1.0
EPS_SWITCH = 0.01
FFT_SKIP = 1e-12
PROJ_LO, PROJ_HI = -1000.0, 1000.0
THRESHOLD = 0.1
DT = 0.01
PINV_ZERO = {"eq43": True, "eq45": False}

# Case: (number of samples, function k -> (r at t_k, r over [t_k, t_k + dt)))
CASES = {
    # r = +1 for t <= 20, -1 after; sample 2000 is t = 20.00 exactly.
    1: (4001, lambda k: (1.0 if k <= 2000 else -1.0, 1.0 if k < 2000 else -1.0)),
    2: (301, lambda k: (10.0, 10.0)),
}


def region_of(x1):
    """0-based region index: region 1 is x1 <= 0.1, region 2 is x1 > 0.1."""
    return 0 if x1 <= THRESHOLD else 1


# State vector layout
IX1, IX2, IXM1, IXM2, IZ1, IZ2 = 0, 1, 2, 3, 4, 5
IPAR = (6, 9)   # F_i(0), F_i(1), K_i start at IPAR[i]
NSTATE = 12


def control(y, i, stage, r):
    e1 = y[IXM1] - y[IX1]
    e2 = y[IXM2] - y[IX2]
    if stage == "pid":
        return KP[i][0] * e1 + KP[i][1] * e2 + KI[i][0] * y[IZ1] + KI[i][1] * y[IZ2]
    p = IPAR[i]
    return y[p] * y[IX1] + y[p + 1] * y[IX2] + y[p + 2] * r


def project(v, d):
    if v >= PROJ_HI and d > 0.0:
        return 0.0
    if v <= PROJ_LO and d < 0.0:
        return 0.0
    return d


def deriv(y, A, b, i, j, stage, r, adapt):
    e1 = y[IXM1] - y[IX1]
    e2 = y[IXM2] - y[IX2]
    u = control(y, i, stage, r)
    Ai = A[i]
    Amj = AM[j]
    d = [0.0] * NSTATE
    d[IX1] = Ai[0][0] * y[IX1] + Ai[0][1] * y[IX2] + b[0] * u
    d[IX2] = Ai[1][0] * y[IX1] + Ai[1][1] * y[IX2] + b[1] * u
    d[IXM1] = Amj[0][0] * y[IXM1] + Amj[0][1] * y[IXM2] + BM[0] * r
    d[IXM2] = Amj[1][0] * y[IXM1] + Amj[1][1] * y[IXM2] + BM[1] * r
    d[IZ1] = e1
    d[IZ2] = e2
    if adapt:
        P = PM[i]
        pe1 = P[0][0] * e1 + P[0][1] * e2
        pe2 = P[1][0] * e1 + P[1][1] * e2
        s = BM[0] * pe1 + BM[1] * pe2          # s = b_m^T P_mi e
        p = IPAR[i]
        d[p] = project(y[p], R_GAIN * s * y[IX1])
        d[p + 1] = project(y[p + 1], R_GAIN * s * y[IX2])
        d[p + 2] = project(y[p + 2], R_GAIN * s * r)
    return d


def rk4(y, h, *args):
    k1 = deriv(y, *args)
    y2 = [y[n] + 0.5 * h * k1[n] for n in range(NSTATE)]
    k2 = deriv(y2, *args)
    y3 = [y[n] + 0.5 * h * k2[n] for n in range(NSTATE)]
    k3 = deriv(y3, *args)
    y4 = [y[n] + h * k3[n] for n in range(NSTATE)]
    k4 = deriv(y4, *args)
    return [y[n] + h / 6.0 * (k1[n] + 2.0 * k2[n] + 2.0 * k3[n] + k4[n]) for n in range(NSTATE)]


def simulate(preset, case, controller, pid_adapt=False):
    """Return a list of per-sample rows (dicts) and a summary (switch times, final F, K)."""
    A, b = plant(preset)
    nsamp, rfun = CASES[case]
    pinv_zero = PINV_ZERO[preset]
    y = [0.0] * NSTATE
    if controller == "pid":
        stages = ["pid", "pid"]
        adapt = pid_adapt
    elif controller == "mrac":
        stages = ["mrac", "mrac"]
        adapt = True
    elif controller == "switch":
        stages = ["pid", "pid"]
        adapt = True
    else:
        raise ValueError("unknown controller %r" % controller)
    switch_times = [None, None]
    rows = []
    for k in range(nsamp):
        t = k * DT
        r_now, r_step = rfun(k)
        i = region_of(y[IX1])
        j = region_of(y[IXM1])
        xhat = None
        if controller == "switch" and stages[i] == "pid":
            p = IPAR[i]
            f1, f2, kk = y[p], y[p + 1], y[p + 2]
            fft = f1 * f1 + f2 * f2
            if fft == 0.0:
                if pinv_zero:
                    xhat = (0.0, 0.0)
            elif fft > FFT_SKIP:
                upid = control(y, i, "pid", r_now)
                c = (upid - kk * r_now) / fft
                xhat = (f1 * c, f2 * c)
            if xhat is not None:
                dist = math.hypot(xhat[0] - y[IX1], xhat[1] - y[IX2])
                if dist <= EPS_SWITCH:
                    stages[i] = "mrac"
                    switch_times[i] = t
        stage = stages[i]
        u = control(y, i, stage, r_now)
        p = IPAR[i]
        rows.append({
            "t": t, "r": r_now, "region": i + 1, "ref_region": j + 1, "stage": stage, "u": u,
            "x1": y[IX1], "x2": y[IX2], "xm1": y[IXM1], "xm2": y[IXM2],
            "e1": y[IXM1] - y[IX1], "e2": y[IXM2] - y[IX2],
            "F1": y[p], "F2": y[p + 1], "K": y[p + 2], "xhat": xhat,
        })
        if k + 1 < nsamp:
            y = rk4(y, DT, A, b, i, j, stage, r_step, adapt)
    summary = {
        "switch_times": switch_times,
        "final": {"F_1": [y[6], y[7]], "K_1": y[8], "F_2": [y[9], y[10]], "K_2": y[11]},
        "max_abs_param": max(abs(v) for v in y[6:]),
    }
    return rows, summary


def mse(rows, lo, hi):
    """MSE of (x_mj - x_j) over samples with index lo <= k <= hi."""
    sel = rows[lo:hi + 1]
    n = len(sel)
    return {
        "x1": sum(r["e1"] ** 2 for r in sel) / n,
        "x2": sum(r["e2"] ** 2 for r in sel) / n,
    }


def tables(with_summary=False):
    out = {}
    summ = {}
    for preset in ("eq43", "eq45"):
        t3, t4, t5 = {}, {}, {}
        for ctl in ("pid", "mrac", "switch"):
            rows, s1 = simulate(preset, 1, ctl)
            summ["%s_case1_%s" % (preset, ctl)] = s1
            t3[ctl] = mse(rows, 0, 4000)
            # Table 4: 0 <= t <= 1 (samples 0..100) and 20 < t <= 21 (samples 2001..2100)
            t4[ctl] = {"r+1": mse(rows, 0, 100), "r-1": mse(rows, 2001, 2100)}
            rows2, s2 = simulate(preset, 2, ctl)
            summ["%s_case2_%s" % (preset, ctl)] = s2
            if ctl != "pid":
                t5[ctl] = mse(rows2, 0, 300)
        out[preset] = {"table3": t3, "table4": t4, "table5": t5}
    if with_summary:
        return out, summ
    return out


# --------------------------------------------------------------------------------------------------
# Expected numbers: copied from docs/specs/presets.md
# ("Expected numbers (independent reproduction ...)"). eq45 Table 4 Switch is not listed there;
# docs/specs/presets.md states that in eq45 "Switch equals PID", so the PID numbers are used for it.
# --------------------------------------------------------------------------------------------------

EXPECTED = {
    "eq43": {
        "table3": {
            "pid": {"x1": 0.0606278, "x2": 0.381324},
            "mrac": {"x1": 0.0501571, "x2": 0.0742504},
            "switch": {"x1": 0.0352267, "x2": 0.0324675},
        },
        "table4": {
            "pid": {"r+1": {"x1": 0.00788, "x2": 0.0257689},
                    "r-1": {"x1": 0.0164837, "x2": 0.349694}},
            "mrac": {"r+1": {"x1": 0.0153544, "x2": 0.0502612},
                     "r-1": {"x1": 0.110948, "x2": 0.732593}},
            "switch": {"r+1": {"x1": 0.0153544, "x2": 0.0502612},
                       "r-1": {"x1": 0.0139481, "x2": 0.146144}},
        },
        "table5": {
            "mrac": {"x1": 0.0500432, "x2": 0.365375},
            "switch": {"x1": 4.67094, "x2": 1.50917},
        },
    },
    "eq45": {
        "table3": {
            "pid": {"x1": 3.57303e-05, "x2": 0.000206722},
            "mrac": {"x1": 0.000840584, "x2": 0.00808992},
            "switch": {"x1": 3.57303e-05, "x2": 0.000206722},
        },
        "table4": {
            "pid": {"r+1": {"x1": 2.93116e-05, "x2": 0.00187978},
                    "r-1": {"x1": 0.000304987, "x2": 0.00595241}},
            "mrac": {"r+1": {"x1": 0.00113143, "x2": 0.0265357},
                     "r-1": {"x1": 0.00802908, "x2": 0.157575}},
            # not listed in docs/specs/presets.md; "Switch equals PID" for eq45
            "switch": {"r+1": {"x1": 2.93116e-05, "x2": 0.00187978},
                       "r-1": {"x1": 0.000304987, "x2": 0.00595241}},
        },
        "table5": {
            "mrac": {"x1": 1.93692e-05, "x2": 0.044151},
            "switch": {"x1": 0.0026879, "x2": 0.0284165},
        },
    },
}


def _leaves(d, prefix=()):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _leaves(v, prefix + (k,))
        else:
            yield prefix + (k,), v


def _get(d, path):
    for k in path:
        d = d[k]
    return d


def cmd_check():
    ok = True
    for preset in ("eq43", "eq45"):
        if not check_plant(preset):
            print("FAIL plant matrices of %s differ from docs/specs/presets.md: %r" % (preset, plant(preset)))
            ok = False
        else:
            print("ok   plant matrices of %s equal docs/specs/presets.md's (a21, a22, b2)" % preset)
    got, summ = tables(with_summary=True)
    worst = 0.0
    for path, want in _leaves(EXPECTED):
        have = _get(got, path)
        rel = abs(have - want) / abs(want)
        worst = max(worst, rel)
        flag = "ok  " if rel <= 1e-5 else "FAIL"
        if rel > 1e-5:
            ok = False
        print("%s %-36s got %-24r want %-12r rel %.2e" % (flag, "/".join(path), have, want, rel))
    print("max relative error: %.3e" % worst)
    for name, s in summ.items():
        if s["max_abs_param"] >= PROJ_HI:
            print("note: projection bound reached in %s" % name)
    return 0 if ok else 1


def fmt(v):
    return repr(v)


HEADER = "t,r,region,ref_region,stage,u,x1,x2,xm1,xm2,e1,e2,F1,F2,K,xhat1,xhat2"


def cmd_trace(preset, case, controller, path, pid_adapt=False):
    rows, _ = simulate(preset, int(case), controller, pid_adapt=pid_adapt)
    with open(path, "w", newline="") as f:
        f.write(HEADER + "\n")
        for r in rows:
            xh = r["xhat"]
            cells = [fmt(r["t"]), fmt(r["r"]), str(r["region"]), str(r["ref_region"]), r["stage"],
                     fmt(r["u"]), fmt(r["x1"]), fmt(r["x2"]), fmt(r["xm1"]), fmt(r["xm2"]),
                     fmt(r["e1"]), fmt(r["e2"]), fmt(r["F1"]), fmt(r["F2"]), fmt(r["K"]),
                     "" if xh is None else fmt(xh[0]), "" if xh is None else fmt(xh[1])]
            f.write(",".join(cells) + "\n")
    return 0


def cmd_summary():
    _, summ = tables(with_summary=True)
    print(json.dumps(summ, indent=2))
    return 0


USAGE = __doc__


def main(argv):
    if len(argv) >= 1 and argv[0] == "tables":
        print(json.dumps(tables(), indent=2))
        return 0
    if len(argv) >= 1 and argv[0] == "check":
        return cmd_check()
    if len(argv) >= 1 and argv[0] == "summary":
        return cmd_summary()
    if len(argv) in (5, 6) and argv[0] == "trace":
        preset, case, ctl, path = argv[1:5]
        pid_adapt = len(argv) == 6 and argv[5] == "--pid-adapt"
        if (preset not in ("eq43", "eq45") or case not in ("1", "2")
                or ctl not in ("pid", "mrac", "switch")
                or (len(argv) == 6 and not pid_adapt)):
            sys.stderr.write(USAGE)
            return 2
        return cmd_trace(preset, case, ctl, path, pid_adapt)
    sys.stderr.write(USAGE)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
