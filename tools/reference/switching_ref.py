#!/usr/bin/env python3
"""Independent reference implementation of docs/specs/switching.md's PID -> MRAC hand-over criteria.

Written from docs/specs/switching.md and docs/specs/presets.md; it shares no code with the
Rust crates. Only the preset *data* (plants eq43/eq45 built from the paper's Table 2, A_m, b_m, PI
gains, P matrices, reference signals, dt, region threshold, projection bounds) is imported from
presets_ref.py; the simulation loop, the hand-over rules and the criteria are written here.

Usage:
    python3 switching_ref.py table [--R 10]        # docs/specs/switching.md's "What to expect" table as JSON
    python3 switching_ref.py check [--R 10]        # the table beside docs/specs/switching.md's numbers
    python3 switching_ref.py trace PRESET CASE CONTROLLER OUT.csv [--R 10]
        PRESET eq43|eq45, CASE 1|2, CONTROLLER pid|mrac|residual|identifier|paper

Semantics (docs/specs/presets.md "joint"): samples t_k = k*dt, dt = 0.01. At each t_k the plant region (x1),
the reference-model region (x_m1), the criterion test, the stages, the blend factor l and r (its
value just after t_k) are decided and frozen over [t_k, t_k + dt). All continuous states (x, x_m,
z, F_i, K_i of both regions, the identifier's x2_hat and theta_i of both regions) take one
classical RK4 step together; u (blended), the adaptive laws and the identifier are evaluated inside
every RK4 stage from that stage's states.

Rules (docs/specs/switching.md, "Rules common to every criterion"):
- per-region stage PID/MRAC, latched, no re-initialisation on re-entry;
- the criterion is evaluated at t_k while the plant's region is in PID; a sample passes when the
  inequality holds and t_k - t_entry >= T_min (t_entry: sample at which the plant entered its
  current region, 0 at the start);
- hand over at t_k when the consecutive passes of the current visit cover [t_k - T_hold, t_k],
  i.e. t_k - t_first_pass >= T_hold (counter reset on a failure and on every region change);
- after the hand-over u = (1 - l) u_PID + l u_MRAC, l = min(1, (t_k - t_sw,i)/T_blend) frozen over
  the sample (T_blend = 0 -> l = 1); the PI integrator z integrates e in both stages;
- time comparisons use a 1e-9 s tolerance.

Choices made here where the text leaves room (keep in sync with the Rust tests):
- Times are k * dt; t_entry, t_first_pass and t_sw are stored as sample indices.
- "pid": no adaptive laws, F, K stay 0; "mrac": MRAC from t = 0 in both regions, laws (11) with
  gain R from F = K = 0; neither runs the identifier.
- The adaptive laws use s = b_m^T P_mi e with the *plant's* region i (as docs/specs/presets.md), gain R on
  F and K, docs/specs/presets.md's projection bounds [-1000, 1000] (never reached here).
- Criterion value (column nu_or_rho) is computed and logged at every sample at which the plant's
  region is in PID at t_k (also when T_min or (F, K) != 0 makes the sample fail); empty otherwise.
- residual: rho uses F_i, K_i at t_k and r(t_k); "(F_i, K_i) != 0" means not all three exactly 0.
- identifier: theta_i is updated whenever the plant is in region i, in both stages (also after the
  hand-over); x2_hat always follows the predictor with theta of the current region. The test uses
  theta_i at t_k; the hand-over gains use theta_i at t_k and A_mi of the plant's region i.
- A hand-over at t_k takes effect at t_k: the logged stage is MRAC, the logged u is the blended u
  with l = 0 (T_blend > 0, so u = u_PID) or u_MRAC with the just-initialised F_i, K_i (T_blend = 0).
- Optional T_max time-out (off by default): a sample also hands over when t_k - t_entry >= T_max.
"""

import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import presets_ref as P  # noqa: E402  (preset data only)

DT = P.DT
TOL = 1e-9

# State vector layout
X1, X2, XM1, XM2, Z1, Z2 = 0, 1, 2, 3, 4, 5
FK = (6, 9)          # F_i[0], F_i[1], K_i at FK[i] .. FK[i] + 2
XH = 12              # x2_hat (shared predictor state)
TH = (13, 16)        # theta_i = (a21_hat, a22_hat, b2_hat) at TH[i] .. TH[i] + 2
N = 19

DEFAULTS = {
    "residual": {"eps_rel": 0.05, "u_floor": 1.0, "eps_u": None, "T_min": 0.05, "T_hold": 0.0,
                 "T_blend": 0.0, "adapt_in_pid": True, "T_max": None},
    "identifier": {"eps_id": 0.01, "lam": 20.0, "gamma": 200.0, "theta0": (0.0, 0.0, 4.0),
                   "b_min": 0.5, "x2hat0": 0.0, "T_min": 0.05, "T_hold": 0.5, "T_blend": 0.5,
                   "adapt_in_pid": False, "T_max": None},
    # the paper's test (eq. (16)) with docs/specs/presets.md's conventions; used to cross-check the loop
    "paper": {"eps": P.EPS_SWITCH, "pinv_zero": None, "T_min": 0.0, "T_hold": 0.0,
              "T_blend": 0.0, "adapt_in_pid": True, "T_max": None},
}


def u_pid(y, i):
    e1, e2 = y[XM1] - y[X1], y[XM2] - y[X2]
    kp, ki = P.KP[i], P.KI[i]
    return kp[0] * e1 + kp[1] * e2 + ki[0] * y[Z1] + ki[1] * y[Z2]


def u_mrac(y, i, r):
    p = FK[i]
    return y[p] * y[X1] + y[p + 1] * y[X2] + y[p + 2] * r


def applied_u(y, i, stage, l, r):
    if stage == "pid":
        return u_pid(y, i)
    if l >= 1.0:
        return u_mrac(y, i, r)
    return (1.0 - l) * u_pid(y, i) + l * u_mrac(y, i, r)


def bounded(v, d):
    if (v >= P.PROJ_HI and d > 0.0) or (v <= P.PROJ_LO and d < 0.0):
        return 0.0
    return d


def deriv(y, ctx, i, j, stage, l, r):
    A, b, R, adapt_pid, ident = ctx["A"], ctx["b"], ctx["R"], ctx["adapt_in_pid"], ctx["ident"]
    u = applied_u(y, i, stage, l, r)
    e1, e2 = y[XM1] - y[X1], y[XM2] - y[X2]
    Ai, Amj = A[i], P.AM[j]
    d = [0.0] * N
    d[X1] = Ai[0][0] * y[X1] + Ai[0][1] * y[X2] + b[0] * u
    d[X2] = Ai[1][0] * y[X1] + Ai[1][1] * y[X2] + b[1] * u
    d[XM1] = Amj[0][0] * y[XM1] + Amj[0][1] * y[XM2] + P.BM[0] * r
    d[XM2] = Amj[1][0] * y[XM1] + Amj[1][1] * y[XM2] + P.BM[1] * r
    d[Z1] = e1
    d[Z2] = e2
    if stage == "mrac" or adapt_pid:
        Pm = P.PM[i]
        s = P.BM[0] * (Pm[0][0] * e1 + Pm[0][1] * e2) + P.BM[1] * (Pm[1][0] * e1 + Pm[1][1] * e2)
        p = FK[i]
        d[p] = bounded(y[p], R * s * y[X1])
        d[p + 1] = bounded(y[p + 1], R * s * y[X2])
        d[p + 2] = bounded(y[p + 2], R * s * r)
    if ident is not None:
        q = TH[i]
        phi = (y[X1], y[X2], u)
        err = y[XH] - y[X2]
        d[XH] = -ident["lam"] * err + y[q] * phi[0] + y[q + 1] * phi[1] + y[q + 2] * phi[2]
        c = -ident["gamma"] * err / (1.0 + phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2])
        d[q] = c * phi[0]
        d[q + 1] = c * phi[1]
        db2 = c * phi[2]
        if y[q + 2] <= ident["b_min"] and db2 < 0.0:
            db2 = 0.0
        d[q + 2] = db2
    return d


def rk4(y, h, *args):
    k1 = deriv(y, *args)
    k2 = deriv([y[n] + 0.5 * h * k1[n] for n in range(N)], *args)
    k3 = deriv([y[n] + 0.5 * h * k2[n] for n in range(N)], *args)
    k4 = deriv([y[n] + h * k3[n] for n in range(N)], *args)
    return [y[n] + h / 6.0 * (k1[n] + 2.0 * k2[n] + 2.0 * k3[n] + k4[n]) for n in range(N)]


def criterion(ctl, cfg, y, i, r, preset):
    """Return (value or None, inequality holds) for the plant's region i at t_k."""
    up = u_pid(y, i)
    p = FK[i]
    f1, f2, kk = y[p], y[p + 1], y[p + 2]
    if ctl == "residual":
        rho = abs(f1 * y[X1] + f2 * y[X2] + kk * r - up)
        nonzero = not (f1 == 0.0 and f2 == 0.0 and kk == 0.0)
        if cfg["eps_u"] is not None:
            ok = rho <= cfg["eps_u"]
        else:
            ok = rho <= cfg["eps_rel"] * max(abs(up), cfg["u_floor"])
        return rho, ok and nonzero
    if ctl == "identifier":
        q = TH[i]
        nu = abs(y[XH] - y[X2]) / math.sqrt(1.0 + y[X1] ** 2 + y[X2] ** 2 + up * up)
        return nu, nu <= cfg["eps_id"] and y[q + 2] > cfg["b_min"]
    if ctl == "paper":
        pinv_zero = cfg["pinv_zero"]
        if pinv_zero is None:
            pinv_zero = P.PINV_ZERO[preset]
        fft = f1 * f1 + f2 * f2
        if fft == 0.0:
            if not pinv_zero:
                return None, False
            xh = (0.0, 0.0)
        elif fft <= P.FFT_SKIP:
            return None, False
        else:
            c = (up - kk * r) / fft
            xh = (f1 * c, f2 * c)
        dist = math.hypot(xh[0] - y[X1], xh[1] - y[X2])
        return dist, dist <= cfg["eps"]
    raise ValueError(ctl)


def simulate(preset, case, ctl, R=10.0, **overrides):
    A, b = P.plant(preset)
    nsamp, rfun = P.CASES[case]
    cfg = dict(DEFAULTS.get(ctl, {}))
    for key, v in overrides.items():
        if key not in cfg:
            raise KeyError("unknown setting %r for %s" % (key, ctl))
        cfg[key] = v
    ident = cfg if ctl == "identifier" else None
    ctx = {"A": A, "b": b, "R": R, "ident": ident,
           "adapt_in_pid": cfg.get("adapt_in_pid", False) if ctl != "pid" else False}
    y = [0.0] * N
    if ident is not None:
        y[XH] = cfg["x2hat0"]
        for i in (0, 1):
            y[TH[i]:TH[i] + 3] = list(cfg["theta0"])
    stages = ["mrac", "mrac"] if ctl == "mrac" else ["pid", "pid"]
    k_sw = [None, None]
    prev_region = None
    k_entry = 0
    k_first_pass = None          # first sample of the current run of consecutive passes
    rows = []
    handovers = []
    for k in range(nsamp):
        t = k * DT
        r_now, r_step = rfun(k)
        i = P.region_of(y[X1])
        j = P.region_of(y[XM1])
        if prev_region is not None and i != prev_region:
            k_entry = k
            k_first_pass = None
        prev_region = i
        value = None
        handover = False
        up = u_pid(y, i)
        if ctl in DEFAULTS and stages[i] == "pid":
            value, holds = criterion(ctl, cfg, y, i, r_now, preset)
            in_region = (k - k_entry) * DT
            passed = holds and in_region >= cfg["T_min"] - TOL
            if passed:
                if k_first_pass is None:
                    k_first_pass = k
            else:
                k_first_pass = None
            timeout = cfg["T_max"] is not None and in_region >= cfg["T_max"] - TOL
            if (passed and (k - k_first_pass) * DT >= cfg["T_hold"] - TOL) or timeout:
                handover = True
                stages[i] = "mrac"
                k_sw[i] = k
                k_first_pass = None
                if ctl == "identifier":
                    q, p = TH[i], FK[i]
                    a21h, a22h, b2h = y[q], y[q + 1], y[q + 2]
                    Am = P.AM[i]
                    y[p] = (Am[1][0] - a21h) / b2h
                    y[p + 1] = (Am[1][1] - a22h) / b2h
                    y[p + 2] = P.BM[1] / b2h
        stage = stages[i]
        if stage == "mrac":
            tb = cfg.get("T_blend", 0.0) if ctl in DEFAULTS else 0.0
            if k_sw[i] is None or tb <= 0.0:
                l = 1.0
            else:
                l = min(1.0, (k - k_sw[i]) * DT / tb)
        else:
            l = 0.0
        u = applied_u(y, i, stage, l, r_now)
        p = FK[i]
        rows.append({
            "k": k, "t": t, "r": r_now, "region": i + 1, "ref_region": j + 1, "stage": stage,
            "u": u, "u_pid": up, "l": l,
            "x1": y[X1], "x2": y[X2], "xm1": y[XM1], "xm2": y[XM2],
            "e1": y[XM1] - y[X1], "e2": y[XM2] - y[X2],
            "F1": y[p], "F2": y[p + 1], "K": y[p + 2], "value": value, "handover": handover,
        })
        if handover:
            handovers.append((i + 1, k))
        if k + 1 < nsamp:
            y = rk4(y, DT, ctx, i, j, stage, l, r_step)
    summary = {
        "handover_times": [None if ks is None else ks * DT for ks in k_sw],
        "final": {"F_1": y[6:8], "K_1": y[8], "F_2": y[9:11], "K_2": y[11],
                  "theta_1": y[13:16], "theta_2": y[16:19]},
        "finite": all(math.isfinite(v) for v in y),
    }
    return rows, summary


def mse(rows):
    n = len(rows)
    return {"x1": sum(r["e1"] ** 2 for r in rows) / n, "x2": sum(r["e2"] ** 2 for r in rows) / n}


def jumps(rows):
    """u jumps at each hand-over: u(t_sw) - u_PID(t_sw) and u(t_sw + dt) - u(t_sw)."""
    out = []
    for n, row in enumerate(rows):
        if row["handover"]:
            nxt = rows[n + 1] if n + 1 < len(rows) else None
            out.append({
                "region": row["region"], "t_sw": row["t"],
                "u_minus_upid": row["u"] - row["u_pid"],
                "next_minus_u": None if nxt is None else nxt["u"] - row["u"],
                "next_region": None if nxt is None else nxt["region"],
            })
    return out


# docs/specs/switching.md, "What to expect" (Case 1, R = 10)
EXPECTED = {
    "eq45": {"pid": (3.57e-5, 2.07e-4), "mrac": (2.03e-5, 1.31e-3),
             "identifier": (9.55e-6, 1.06e-4), "handover": (23.62, 1.02)},
    "eq43": {"pid": (0.0606, 0.381), "mrac": (7.50e-3, 0.0251),
             "residual": (7.37e-3, 0.0246), "handover": (0.50, 2.16)},
}
SWITCH_OF = {"eq45": "identifier", "eq43": "residual"}


def table(R=10.0):
    out = {}
    for preset in ("eq45", "eq43"):
        sw = SWITCH_OF[preset]
        ent = {}
        for ctl in ("pid", "mrac", sw):
            rows, summ = simulate(preset, 1, ctl, R=R)
            ent[ctl] = mse(rows)
            if ctl == sw:
                ent[ctl]["criterion"] = ctl
                ent[ctl]["handover_times"] = summ["handover_times"]
                ent[ctl]["u_jumps"] = jumps(rows)
        out[preset] = ent
    return out


def cmd_check(R):
    got = table(R)
    for preset, exp in EXPECTED.items():
        sw = SWITCH_OF[preset]
        for ctl in ("pid", "mrac", sw):
            for n, key in enumerate(("x1", "x2")):
                have, want = got[preset][ctl][key], exp[ctl][n]
                print("%s %-10s %s got %-12.4g want %-10.4g rel %+.2e"
                      % (preset, ctl, key, have, want, have / want - 1.0))
        print("%s %s hand-over (region 1, 2): got %r want %r"
              % (preset, sw, got[preset][sw]["handover_times"], exp["handover"]))
        for jmp in got[preset][sw]["u_jumps"]:
            print("   u jump region %d at %.2f: u - u_PID = %.3e, u(t+dt) - u(t) = %.3e"
                  % (jmp["region"], jmp["t_sw"], jmp["u_minus_upid"], jmp["next_minus_u"]))
    return 0


HEADER = ("t,r,region,ref_region,stage,u,x1,x2,xm1,xm2,e1,e2,F1,F2,K,xhat1,xhat2,"
          "nu_or_rho,handover")


def cmd_trace(preset, case, ctl, path, R):
    rows, _ = simulate(preset, int(case), ctl, R=R)
    with open(path, "w", newline="") as f:
        f.write(HEADER + "\n")
        for r in rows:
            cells = [repr(r["t"]), repr(r["r"]), str(r["region"]), str(r["ref_region"]),
                     r["stage"]] + [repr(r[c]) for c in
                                    ("u", "x1", "x2", "xm1", "xm2", "e1", "e2", "F1", "F2", "K")]
            cells += ["", "", "" if r["value"] is None else repr(r["value"]),
                      "1" if r["handover"] else "0"]
            f.write(",".join(cells) + "\n")
    return 0


def main(argv):
    R = 10.0
    if "--R" in argv:
        n = argv.index("--R")
        try:
            R = float(argv[n + 1])
        except (IndexError, ValueError):
            sys.stderr.write(__doc__)
            return 2
        argv = argv[:n] + argv[n + 2:]
    if argv == ["table"]:
        print(json.dumps(table(R), indent=2))
        return 0
    if argv == ["check"]:
        return cmd_check(R)
    if len(argv) == 5 and argv[0] == "trace":
        preset, case, ctl, path = argv[1:]
        if (preset in ("eq43", "eq45") and case in ("1", "2")
                and ctl in ("pid", "mrac", "residual", "identifier", "paper")):
            return cmd_trace(preset, case, ctl, path, R)
    sys.stderr.write(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
