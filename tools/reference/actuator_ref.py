#!/usr/bin/env python3
"""Independent reference implementation of the nonlinear subsea electro-hydraulic actuator.

Written from the project's plant specification ("Nonlinear subsea electro-hydraulic gate-valve
actuator: model specification", equations N1-N16, L1-L3, sections 2.6, 4 and 6) alone. It shares
no code with the Rust crates; its traces and numbers are the cross-check of `pwlctl-sim`'s
`subsea_actuator` plant.

Tools used for the committed outputs: Python 3.11.7, NumPy 2.4.6, SciPy 1.17.1 (in a virtual
environment: `python3 -m venv target/actref-venv && target/actref-venv/bin/pip install numpy scipy`).

Usage:
    python3 actuator_ref.py lin [OUT.json]       # equilibria, Jacobians, R2/D2 (sec. 4), print + check
    python3 actuator_ref.py run NAME OUTDIR      # one reference run of sec. 6 -> OUTDIR/NAME.csv
    python3 actuator_ref.py all OUTDIR           # linearization.json, every run, summary.json
    python3 actuator_ref.py list                 # the run names
    ... run NAME OUTDIR --rtol 1e-9              # the same with another rtol (atol scaled alike)

Run names: openloop-r1-small, openloop-r1-small-neg, openloop-r2-small, openloop-r2-small-neg,
openloop-cross-boundary, openloop-failsafe-close, openloop-full-open (1 ms samples, 2 s, the step
at t = 0.1 s), case1-pi (w = 2 mm) and case1-pi-sharp (w = 0) (10 ms samples, 40 s).

Semantics of the runs (the specification's sec. 5.2 and 6):
- Samples t_k = k*dt. The command u_k is held over [t_k, t_k + dt) (zero-order hold); the plant is
  integrated with SciPy's Radau IIA (rtol 1e-7, atol (1e-9 m, 1e-8 m/s, 1 Pa, 1e-9)), restarted
  at every sample with first step min(1e-5 s, interval) and max step dt. The Jacobian is SciPy's
  finite-difference one.
- Events (sec. 2.6) are directional terminal events of solve_ivp (roots located by SciPy's brentq
  to about 4 machine epsilons in t); at an event the discrete state (contact mode, and for w = 0
  the region) changes, no continuous state is reset, and the integrator restarts from the event
  with first step min(1e-5 s, remaining interval). More than 200 events in one sample interval
  stop the run with the stop reason "chattering" (recorded in the summary, not raised).
- A trace row at t_k holds the state at t_k (after every event up to t_k), the contact mode then,
  and u_volts = the command held over [t_k, t_k + dt) after the plant's saturation N10/N11
  (the value the valve receives). t is printed as repr(k*dt); all floats by repr (shortest
  round trip).
- Open-loop runs start at rest at the trim (L1-L3 at the given x1): u = u0(y0) for k < 100
  (t < 0.1 s) and the step value from sample k = 100 (t = 0.1 s) on.
- Case 1 (sec. 6.3): r_k = +1 for t_k <= 20 s, -1 after (over [t_k, t_k+dt) the value just after
  t_k, so the interval from 20 s already has -1). x_m follows eq. (47) (A_m1 = [[0,1],[-10,-5]],
  A_m2 = [[0,1],[-5,-5]], b_m = [0,2]) with its region chosen at t_k by x_m1 <= 0.1, one
  classical RK4 step of h = 0.01 per sample. The PI is sampled: e1_k = x_m1(t_k) - x1(t_k),
  u_c,k = 6.0 e1_k + 40 I_k, u_k = u_trim + u_c,k with I_0 = 0 and I_{k+1} = I_k + dt*e1_k
  (forward Euler, as the project's sampled blocks) except that I is frozen when the unsaturated
  u_k lies outside [u_min, u_max] and e1_k pushes further out (conditional integration). The
  columns xm1, xm2, u_c hold x_m(t_k) and u_c,k (before saturation). MSE over all 4001 samples of
  (x_m1 - x1)^2 and (x_m2 - x2)^2.
- Linearisation (sec. 4): central differences of N4-N14 in FREE mode with F_c = 0 and steps
  (1e-7 m, 1e-7 m/s, 1 Pa, 1e-7) for the states; the spec gives no step for u, 1e-6 V is used
  (only N13 depends on u, and smoothly).
"""

import json
import math
import os
import sys
import time

import numpy as np
import scipy
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

# --------------------------------------------------------------------------------------------------
# Parameters: Table P of sec. 3.1
# --------------------------------------------------------------------------------------------------

G = 9.80665  # standard gravity [m/s^2]

DEFAULTS = {
    "rho_sw": 1025.0,       # sea-water density [kg/m^3]
    "H": 1500.0,            # water depth [m]
    "nu": 20.4e-6,          # kinematic viscosity of the control fluid [m^2/s]
    "rho_f": 870.0,         # control-fluid density [kg/m^3]
    "beta": 1.0e9,          # effective bulk modulus [Pa]
    "p_hpu": 34.5e6,        # HPU supply [Pa]
    "dp_sup": 0.0,          # supply line loss [Pa]
    "dp_ret": 0.5e6,        # return-line back pressure [Pa] (closed-loop hydraulics)
    "return_mode": "closed",  # "closed" (p_T = rho_f g H + dp_ret) or "open" (p_T = p_sw + dp_check)
    "dp_check": 0.0,        # check-valve cracking pressure of the open (vented) return [Pa]
    "S": 1.0e-2,            # piston area [m^2]
    "S1": 2.0e-3,           # rod area [m^2]
    "S2": 4.0e-3,           # stem area [m^2]
    "L_s": 0.10,            # stroke [m]
    "V0": 0.8e-3,           # dead volume of the opening chamber [m^3]
    "l_p": 0.040,           # guide-hole length [m]
    "d_p": 0.010,           # guide-hole diameter [m]
    "c_dg": 0.8,            # guide-hole discharge coefficient [-]
    "m": 30.0,              # moving mass [kg]
    "k": 221e3,             # spring rate [N/m]
    "L0": 0.10,             # spring preload length [m]
    "p_bore_rel": 0.0,      # bore pressure relative to sea water [Pa]
    "gamma1": 229e3,        # resistance coefficient, region 1 [N/m]
    "gamma2": 223e3,        # resistance coefficient, region 2 [N/m]
    "y_off": 0.040,         # scaling offset of x1 [m]
    "x_b": 0.1,             # region boundary in x1 [-]
    "w": 2.0e-3,            # blend width [m]; 0 = sharp law with region events
    "F_c": 1.5e3,           # Coulomb friction [N]
    "v_c": 1.0e-4,          # tanh regularisation speed [m/s]
    "b_v": 2.0e3,           # viscous friction [N s/m]
    "C_L": 2e-13,           # piston-seal leakage [m^3/(s Pa)]
    "k_c": 5e8,             # end-stop stiffness [N/m]
    "zeta_c": 0.5,          # end-stop damping ratio [-]
    "valve_mode": "pressure",  # "pressure" (N10) or "flow" (N11)
    "p_nom": 12e6,          # reduced-pressure span [Pa]
    "G_p": 10.0,            # pressure-error gain of the spool [-]
    "Q_N": 20e-3 / 60.0,    # rated flow per edge [m^3/s] (20 L/min)
    "dp_N": 3.5e6,          # rated pressure drop [Pa]
    "x_u": 0.01,            # underlap [-]
    "eps_r": 1e-4,          # smoothing of the opening ramp [-]
    "p_cr": 5e4,            # laminar transition pressure [Pa]
    "tau_v": 0.010,         # spool time constant [s]
    "r_v": 50.0,            # spool rate limit [1/s]
}

# Parameters that must be > 0, and those that must be >= 0 (the others are free or modes).
POSITIVE = ("rho_sw", "nu", "rho_f", "beta", "S", "L_s", "V0", "l_p", "d_p", "c_dg", "m", "v_c",
            "k_c", "p_nom", "G_p", "Q_N", "dp_N", "eps_r", "p_cr", "tau_v", "r_v")
NONNEGATIVE = ("H", "p_hpu", "dp_sup", "dp_ret", "dp_check", "k", "L0", "w", "F_c", "b_v", "C_L",
               "zeta_c", "x_u", "S1", "S2")

# The chamber-pressure scale of the scaled linear models (p in MPa, sec. 4.1 item 3).
P_SCALE = 1e6


class SpecError(ValueError):
    """Bad input (parameter, operating point, run name): the message names what is wrong."""


class Chattering(RuntimeError):
    """More than 200 events in one sample interval (sec. 2.6 guard)."""


def _ramp(s, eps):
    """r(s) of N12: smooth opening ramp."""
    return 0.5 * (s + math.sqrt(s * s + eps * eps))


def _phi(dp, p_cr):
    """phi(dp) of N12: regularised square-root law."""
    return dp / (dp * dp + p_cr * p_cr) ** 0.25


def _dphi(dp, p_cr):
    """phi'(dp), used only by the analytic R2 formulas of sec. 4.2."""
    q = dp * dp + p_cr * p_cr
    return (0.5 * dp * dp + p_cr * p_cr) / q ** 1.25


class Actuator:
    """The plant N1-N14 with its derived constants; `rhs` is the FREE/contact right-hand side."""

    def __init__(self, **overrides):
        par = dict(DEFAULTS)
        for key, val in overrides.items():
            if key not in par:
                raise SpecError("unknown parameter %r" % key)
            par[key] = val
        for key in POSITIVE:
            v = par[key]
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
                raise SpecError("parameter %s must be a finite number > 0, got %r" % (key, v))
        for key in NONNEGATIVE:
            v = par[key]
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise SpecError("parameter %s must be a finite number >= 0, got %r" % (key, v))
        for key in ("gamma1", "gamma2", "y_off", "x_b", "p_bore_rel"):
            if not math.isfinite(par[key]):
                raise SpecError("parameter %s must be finite, got %r" % (key, par[key]))
        if par["valve_mode"] not in ("pressure", "flow"):
            raise SpecError("valve_mode must be 'pressure' or 'flow', got %r" % par["valve_mode"])
        if par["return_mode"] not in ("closed", "open"):
            raise SpecError("return_mode must be 'closed' or 'open', got %r" % par["return_mode"])
        if not (par["S1"] < par["S"] and par["S2"] < par["S"]):
            raise SpecError("areas S1 and S2 must be smaller than S")
        self.par = par
        for key, val in par.items():
            setattr(self, key, val)
        # N1
        self.p_sw = self.rho_sw * G * self.H
        self.p_s = self.p_hpu + self.rho_f * G * self.H - self.dp_sup
        if self.return_mode == "closed":
            self.p_T = self.rho_f * G * self.H + self.dp_ret
        else:
            self.p_T = self.p_sw + self.dp_check
        if not self.p_s > self.p_T:
            raise SpecError("supply pressure p_s = %.6g Pa must exceed return p_T = %.6g Pa"
                            % (self.p_s, self.p_T))
        # N2
        self.mu = self.rho_f * self.nu
        self.R_lam = 128.0 * self.mu * self.l_p / (math.pi * self.d_p ** 4)
        self.K_tur = self.rho_f / (2.0 * self.c_dg ** 2 * (math.pi * self.d_p ** 2 / 4.0) ** 2)
        # N3
        self.K_v = self.Q_N / math.sqrt(self.dp_N)
        self.c_c = 2.0 * self.zeta_c * math.sqrt(self.k_c * self.m)
        self.y_b = self.y_off + self.x_b * self.L_s
        # sec. 2.1
        self.A_p = self.S - self.S1
        self.A_2 = self.S - self.S2
        # sec. 2.4: command range
        if self.valve_mode == "pressure":
            self.u_min, self.u_max = 0.0, 10.0
        else:
            self.u_min, self.u_max = -10.0, 10.0

    # ---- the resistance law N8 -------------------------------------------------------------------
    def gamma(self, y, rho=1):
        """gamma(y) of N8: the smooth blend for w > 0, the region's value for w = 0."""
        if self.w > 0.0:
            sig = 0.5 * (1.0 + math.tanh(0.5 * (y - self.y_b) / self.w))
            return self.gamma1 + (self.gamma2 - self.gamma1) * sig
        return self.gamma1 if rho == 1 else self.gamma2

    def dgamma(self, y):
        """gamma'(y) (0 for the sharp law away from y_b)."""
        if self.w > 0.0:
            sig = 0.5 * (1.0 + math.tanh(0.5 * (y - self.y_b) / self.w))
            return (self.gamma2 - self.gamma1) * sig * (1.0 - sig) / self.w
        return 0.0

    def region_of(self, y):
        """Initial region rho of sec. 2.6 (1 if y <= y_b)."""
        return 1 if y <= self.y_b else 2

    def mode_of(self, y):
        """Initial contact mode of sec. 2.6."""
        if y <= 0.0:
            return -1
        if y >= self.L_s:
            return 1
        return 0

    def saturate(self, u):
        """u_s = clamp(u, u_min, u_max) of sec. 2.4."""
        return min(max(u, self.u_min), self.u_max)

    def valve_flow(self, xv, p):
        """Q_v of N12."""
        return self.K_v * (_ramp(xv + self.x_u, self.eps_r) * _phi(self.p_s - p, self.p_cr)
                           - _ramp(self.x_u - xv, self.eps_r) * _phi(p - self.p_T, self.p_cr))

    def f_hyd(self, p, v):
        """F_hyd of N5 with the guide-hole drop N6."""
        qg = self.A_2 * v
        dpg = self.R_lam * qg + self.K_tur * qg * abs(qg)
        return (p * self.A_p + self.p_sw * self.S1 - (self.p_sw + dpg) * self.A_2
                - (self.p_sw + self.p_bore_rel) * self.S2)

    def f_stop(self, y, v, mode):
        """F_stop of N9."""
        if mode == -1:
            return max(0.0, -self.k_c * y - self.c_c * v)
        if mode == 1:
            return min(0.0, -self.k_c * (y - self.L_s) - self.c_c * v)
        return 0.0

    def rhs(self, z, u, mode=0, rho=1):
        """dz/dt of N4-N14 for z = (y, v, p, xv), command u [V], contact mode, region (w = 0)."""
        y, v, p, xv = z[0], z[1], z[2], z[3]
        us = min(max(u, self.u_min), self.u_max)
        # N4-N9
        qg = self.A_2 * v
        dpg = self.R_lam * qg + self.K_tur * qg * abs(qg)
        fhyd = (p * self.A_p + self.p_sw * self.S1 - (self.p_sw + dpg) * self.A_2
                - (self.p_sw + self.p_bore_rel) * self.S2)
        if self.w > 0.0:
            gam = self.gamma1 + (self.gamma2 - self.gamma1) * 0.5 * (
                1.0 + math.tanh(0.5 * (y - self.y_b) / self.w))
        else:
            gam = self.gamma1 if rho == 1 else self.gamma2
        ffr = self.F_c * math.tanh(v / self.v_c) + self.b_v * v
        if mode == 0:
            fst = 0.0
        elif mode == -1:
            fst = max(0.0, -self.k_c * y - self.c_c * v)
        else:
            fst = min(0.0, -self.k_c * (y - self.L_s) - self.c_c * v)
        dv = (fhyd - self.k * (self.L0 + y) - gam * y - ffr + fst) / self.m
        # N10-N13
        if self.valve_mode == "pressure":
            p_ref = self.p_T + self.p_nom * us / self.u_max
            xc = math.tanh(self.G_p * (p_ref - p) / self.p_nom)
        else:
            xc = us / self.u_max
        e = self.eps_r
        s1 = xv + self.x_u
        s2 = self.x_u - xv
        d1 = self.p_s - p
        d2 = p - self.p_T
        pc2 = self.p_cr * self.p_cr
        qv = self.K_v * (0.5 * (s1 + math.sqrt(s1 * s1 + e * e)) * d1 / (d1 * d1 + pc2) ** 0.25
                         - 0.5 * (s2 + math.sqrt(s2 * s2 + e * e)) * d2 / (d2 * d2 + pc2) ** 0.25)
        dxv = self.r_v * math.tanh((xc - xv) / (self.tau_v * self.r_v))
        # N14
        vol = self.V0 + self.A_p * y
        dp = self.beta / vol * (qv - self.A_p * v - self.C_L * (p - self.p_sw))
        return [v, dv, dp, dxv]

    # ---- equilibrium L1-L3 -----------------------------------------------------------------------
    def equilibrium(self, y0):
        """(p0, xv0, u0) at rest at y0 (L1-L3). Errors if y0 is not inside the stroke or u0 is
        outside the command range."""
        if not (math.isfinite(y0) and 0.0 < y0 < self.L_s):
            raise SpecError("equilibrium position y0 = %r m must lie inside (0, L_s = %g m)"
                            % (y0, self.L_s))
        f = self.gamma(y0, self.region_of(y0)) * y0
        p0 = (self.k * (self.L0 + y0) + f - self.p_sw * self.S1 + self.p_sw * self.A_2
              + (self.p_sw + self.p_bore_rel) * self.S2) / self.A_p
        leak = self.C_L * (p0 - self.p_sw)

        def g(xv):
            return self.valve_flow(xv, p0) - leak

        ga, gb = g(-1.0), g(1.0)
        if not (ga < 0.0 < gb):
            raise SpecError("no spool position in [-1, 1] balances the leakage at y0 = %r m "
                            "(p0 = %.6g Pa outside (p_T, p_s)?)" % (y0, p0))
        xv0 = brentq(g, -1.0, 1.0, xtol=1e-300, rtol=4.0 * np.finfo(float).eps, maxiter=500)
        if self.valve_mode == "pressure":
            if abs(xv0) >= 1.0:
                raise SpecError("equilibrium spool position |xv0| >= 1 at y0 = %r m" % y0)
            u0 = self.u_max * (p0 + self.p_nom * math.atanh(xv0) / self.G_p - self.p_T) / self.p_nom
        else:
            u0 = self.u_max * xv0
        if not (self.u_min <= u0 <= self.u_max):
            raise SpecError("equilibrium at y0 = %r m needs u0 = %.6g V outside [%g, %g] V"
                            % (y0, u0, self.u_min, self.u_max))
        return p0, xv0, u0

    def y_of_x1(self, x1):
        """N15 inverted: y = y_off + x1 L_s."""
        return self.y_off + x1 * self.L_s

    def trim_state(self, x1):
        """Rest state (y, 0, p0, xv0) and u0 at scaled position x1."""
        y0 = self.y_of_x1(x1)
        p0, xv0, u0 = self.equilibrium(y0)
        return [y0, 0.0, p0, xv0], u0

    def u_trim(self):
        """N16: u_trim = u0(y_off)."""
        return self.equilibrium(self.y_off)[2]


# --------------------------------------------------------------------------------------------------
# Linearisation (sec. 4)
# --------------------------------------------------------------------------------------------------

FD_STEPS = (1e-7, 1e-7, 1.0, 1e-7)   # sec. 4.1 item 2
FD_STEP_U = 1e-6                      # not given by the specification (see the docstring)


def jacobians(model, z0, u0):
    """Central-difference A = df/dz, B = df/du in FREE mode (region by z0 for w = 0)."""
    rho = model.region_of(z0[0])
    a = np.zeros((4, 4))
    for j, h in enumerate(FD_STEPS):
        zp = list(z0)
        zm = list(z0)
        zp[j] += h
        zm[j] -= h
        a[:, j] = (np.array(model.rhs(zp, u0, 0, rho)) - np.array(model.rhs(zm, u0, 0, rho))) / (2 * h)
    b = (np.array(model.rhs(z0, u0 + FD_STEP_U, 0, rho))
         - np.array(model.rhs(z0, u0 - FD_STEP_U, 0, rho))) / (2 * FD_STEP_U)
    return a, b


def _two_state(a21, a22, b2):
    return {"a21": a21, "a22": a22, "b2": b2}


def linearize_at(model, x1):
    """Full scaled 4-state model, R2 and D2 at scaled position x1 (F_c = 0 as sec. 4.1 says)."""
    lin = Actuator(**dict(model.par, F_c=0.0))
    z0, u0 = lin.trim_state(x1)
    a, b = jacobians(lin, z0, u0)
    t = np.diag([1.0 / lin.L_s, 1.0 / lin.L_s, 1.0 / P_SCALE, 1.0])
    at = t @ a @ np.linalg.inv(t)
    bt = t @ b
    eig = np.linalg.eigvals(at)
    # by modulus; of a conjugate pair the one with positive imaginary part first
    eig = np.array(sorted(eig, key=lambda c: (round(abs(c), 9), -c.imag)))
    dc = float(-np.linalg.solve(at, bt)[0])   # G(0) = [-A~^-1 b~]_1, x1 per volt
    # R2: residualise p and xv
    a11, a12, a21m, a22m = at[:2, :2], at[:2, 2:], at[2:, :2], at[2:, 2:]
    ar = a11 - a12 @ np.linalg.solve(a22m, a21m)
    br = bt[:2] - a12 @ np.linalg.solve(a22m, bt[2:])
    r2 = _two_state(float(ar[1, 0]), float(ar[1, 1]), float(br[1]))
    r2["row1"] = [float(ar[0, 0]), float(ar[0, 1]), float(br[0])]
    # D2: the two slowest poles, DC gain matched
    l1, l2 = eig[0], eig[1]
    d2a21 = float(-(l1 * l2).real)
    d2 = _two_state(d2a21, float((l1 + l2).real), -d2a21 * dc)
    d2["imag_of_kept_poles"] = [float(l1.imag), float(l2.imag)]
    for mdl in (r2, d2):
        mdl["poles"] = _poles2(mdl["a21"], mdl["a22"])
        mdl["dc_gain"] = mdl["b2"] / -mdl["a21"]
    return {
        "x1": x1, "y0": z0[0], "p0": z0[2], "xv0": z0[3], "u0": u0,
        "A_scaled": at.tolist(), "b_scaled": bt.tolist(),
        "eigenvalues": [[float(e.real), float(e.imag)] for e in eig],
        "dc_gain": dc, "R2": r2, "D2": d2,
        "analytic_R2": analytic_r2(lin, z0),
    }


def _poles2(a21, a22):
    """Roots of s^2 - a22 s - a21 as [re, im] pairs."""
    r = np.roots([1.0, -a22, -a21])
    r = sorted(r, key=lambda c: (round(abs(c), 9), -c.imag))
    return [[float(c.real), float(c.imag)] for c in r]


def analytic_r2(model, z0):
    """The closed forms of sec. 4.2 (an independent check of the numerical R2)."""
    y0, p0, xv0 = z0[0], z0[2], z0[3]
    x_u, e = model.x_u, model.eps_r
    d1, d2 = model.p_s - p0, p0 - model.p_T
    g_x = model.G_p * (1.0 - xv0 ** 2) / model.p_nom
    k_q = model.K_v * (_phi(d1, model.p_cr) + _phi(d2, model.p_cr))
    k_c = model.K_v * (_ramp(xv0 + x_u, e) * _dphi(d1, model.p_cr)
                       + _ramp(x_u - xv0, e) * _dphi(d2, model.p_cr))
    k_ce = k_q * g_x + k_c + model.C_L
    eta = k_q * g_x / k_ce
    rho = model.region_of(y0)
    a21 = -(model.k + model.gamma(y0, rho) + y0 * model.dgamma(y0)) / model.m
    a22 = -(model.b_v + model.R_lam * model.A_2 ** 2 + model.A_p ** 2 / k_ce) / model.m
    b2 = (model.A_p / model.m) * (model.p_nom / model.u_max) * eta / model.L_s
    return {"a21": a21, "a22": a22, "b2": b2, "eta": eta, "K_q": k_q, "K_c": k_c, "K_ce": k_ce,
            "g_x": g_x, "hydraulic_damping_Ap2_over_Kce": model.A_p ** 2 / k_ce,
            "a21_times_m": a21 * model.m}


# Reference model of the paper's Case 1 (eq. (47)) and the matching condition (8).
AM = (np.array([[0.0, 1.0], [-10.0, -5.0]]), np.array([[0.0, 1.0], [-5.0, -5.0]]))
BM = np.array([0.0, 2.0])
XM_THRESHOLD = 0.1


def linearization(model=None):
    """Everything of sec. 4.3 as a dict (the content of linearization.json)."""
    if model is None:
        model = Actuator()
    u_trim = model.u_trim()
    regions = {}
    for name, x1 in (("region1", 0.0), ("region2", 0.25)):
        lin = linearize_at(model, x1)
        for key in ("R2", "D2"):
            mdl = lin[key]
            # PWA offset c_i = -A_i x_op - b_i (u0,i - u_trim) (second row; the first is 0)
            mdl["c2"] = -mdl["a21"] * x1 - mdl["b2"] * (lin["u0"] - u_trim)
        regions[name] = lin
    for key in ("R2", "D2"):
        for idx, name in enumerate(("region1", "region2")):
            mdl = regions[name][key]
            am = AM[idx]
            mdl["F0"] = [(am[1, 0] - mdl["a21"]) / mdl["b2"], (am[1, 1] - mdl["a22"]) / mdl["b2"]]
            mdl["K0"] = BM[1] / mdl["b2"]
            mdl["a21_times_m"] = mdl["a21"] * model.m
    out = {"u_trim": u_trim, "regions": regions}
    # derived constants the spec quotes (sec. 2.2, 3.1)
    out["derived"] = {
        "p_sw": model.p_sw, "p_s": model.p_s, "p_T": model.p_T, "mu": model.mu,
        "R_lam": model.R_lam, "K_tur": model.K_tur, "K_v": model.K_v, "c_c": model.c_c,
        "y_b": model.y_b, "guide_hole_damping": model.R_lam * model.A_2 ** 2,
        "net_force_margin": (model.p_s - model.p_sw) * model.A_p,
        "static_map": {}, "u0_strictly_increasing_200": None,
    }
    # static map of sec. 3.1 (y = 0 and L_s are limits: evaluate L1-L3 just inside)
    for label, y in (("y=0", 1e-12), ("y=40mm", 0.040), ("y=L_s", model.L_s - 1e-12)):
        p0, xv0, u0 = model.equilibrium(y)
        out["derived"]["static_map"][label] = {"p0": p0, "u0": u0}
    ys = np.linspace(1e-9, model.L_s - 1e-9, 200)
    u0s = [model.equilibrium(float(y))[2] for y in ys]
    out["derived"]["u0_strictly_increasing_200"] = bool(np.all(np.diff(u0s) > 0.0))
    out["derived"]["full_open_load"] = model.k * (model.L0 + model.L_s) + model.gamma(
        model.L_s, 2) * model.L_s
    # drift inside the regions (sec. 4.3, "not exactly PWL", item 1)
    drift = {}
    for x1 in (-0.3, 0.0, 0.25, 0.5):
        lin = linearize_at(model, x1)
        res = [e for e in lin["eigenvalues"] if abs(e[1]) > 0.0]
        drift["x1=%g" % x1] = {"D2_b2": lin["D2"]["b2"], "R2_b2": lin["R2"]["b2"],
                               "resonance_abs": math.hypot(*res[0]) if res else None,
                               "resonance_imag": abs(res[0][1]) if res else None}
    out["drift"] = drift
    # single-edge slow pole (item 3): 8.5 phi(p_s-p0)/(phi(p_s-p0)+phi(p0-p_T)) and the reverse
    r1 = regions["region1"]
    slow = -r1["eigenvalues"][0][0]
    ps = _phi(model.p_s - r1["p0"], model.p_cr)
    pt = _phi(r1["p0"] - model.p_T, model.p_cr)
    out["single_edge_slow_pole"] = {"slow_pole": slow, "opening": slow * ps / (ps + pt),
                                    "closing": slow * pt / (ps + pt)}
    # flow-control variant
    flow = Actuator(**dict(model.par, valve_mode="flow"))
    fl = {}
    for name, x1 in (("region1", 0.0), ("region2", 0.25)):
        lin = linearize_at(flow, x1)
        fl[name] = {"eigenvalues": lin["eigenvalues"], "D2": lin["D2"], "u0": lin["u0"],
                    "dc_gain": lin["dc_gain"]}
    out["flow_mode"] = fl
    # the paper's presets, the last two rows of the sec. 4.3 table, from presets_ref.py (the
    # project's independent reference of the presets, computed from the paper's Table 2)
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import presets_ref
    pres = {}
    for preset in ("eq43", "eq45"):
        mats, bvec = presets_ref.plant(preset)
        pres[preset] = {}
        for idx, mat in enumerate(mats):
            a21, a22 = mat[1]
            pres[preset]["region%d" % (idx + 1)] = {"a21": a21, "a22": a22, "b2": bvec[1],
                                                    "poles": _poles2(a21, a22)}
    out["paper_presets"] = pres
    # linear models against the nonlinear plant (F_c = 0) for small and larger steps
    out["step_vs_linear"] = {"du=5mV": step_vs_linear(model, 5e-3),
                             "du=0.1V": step_vs_linear(model, 0.1)}
    return out


def step_vs_linear(model, du, x1=0.0, t_end=2.0, dt=1e-3):
    """Nonlinear step response (F_c = 0, from rest at the trim x1, u0 + du from t = 0, no
    sampling) against the full 4-state, D2 and R2 linear models of the same point: the largest
    |x1_nl - x1_lin| over the 1 ms grid, relative to the nonlinear response's peak |dx1|
    (sec. 4.3 "D2 is the better control model" and item 3 of "not exactly PWL")."""
    from scipy.linalg import expm
    lin_model = Actuator(**dict(model.par, F_c=0.0))
    lin = linearize_at(model, x1)
    z0, u0 = lin_model.trim_state(x1)
    ts = np.arange(0, int(round(t_end / dt)) + 1) * dt
    sol = solve_ivp(lambda t, z: lin_model.rhs(z, u0 + du, 0, lin_model.region_of(z0[0])),
                    (0.0, ts[-1]), z0, method="Radau", rtol=1e-10, atol=ATOL * 1e-3,
                    first_step=FIRST_STEP, t_eval=ts)
    if sol.status != 0 or sol.t.shape[0] != ts.shape[0]:
        raise RuntimeError("step_vs_linear: integration failed: %s" % sol.message)
    dx1_nl = (sol.y[0] - z0[0]) / lin_model.L_s

    def lin_step(a, b):
        # exact step response of x' = a x + b du sampled on the grid: [x; 1] with expm
        n = a.shape[0]
        big = np.zeros((n + 1, n + 1))
        big[:n, :n] = a
        big[:n, n] = b * du
        phi = expm(big * dt)
        x = np.zeros(n + 1)
        x[n] = 1.0
        out = np.empty(ts.shape[0])
        for i in range(ts.shape[0]):
            out[i] = x[0]
            x = phi @ x
        return out

    peak = float(np.max(np.abs(dx1_nl)))
    res = {"du_V": du, "x1": x1, "peak_dx1": peak, "t_end_s": t_end}
    full = lin_step(np.array(lin["A_scaled"]), np.array(lin["b_scaled"]))
    res["full"] = float(np.max(np.abs(dx1_nl - full))) / peak
    for key in ("D2", "R2"):
        mdl = lin[key]
        a = np.array([[0.0, 1.0], [mdl["a21"], mdl["a22"]]])
        res[key] = float(np.max(np.abs(dx1_nl - lin_step(a, np.array([0.0, mdl["b2"]]))))) / peak
    return res


# Numbers quoted by the specification (sec. 4.3 table and text), with the path into linearization().
SPEC_LIN = [
    ("regions/region1/R2/a21", "-14972"), ("regions/region1/R2/a22", "-1905.8"),
    ("regions/region1/R2/b2", "3197.9"),
    ("regions/region2/R2/a21", "-14797"), ("regions/region2/R2/a22", "-1878.9"),
    ("regions/region2/R2/b2", "3198.1"), ("regions/region2/R2/c2", "78.4"),
    ("regions/region1/R2/poles/0/0", "-7.89"), ("regions/region1/R2/poles/1/0", "-1898"),
    ("regions/region2/R2/poles/0/0", "-7.91"), ("regions/region2/R2/poles/1/0", "-1871"),
    ("regions/region1/D2/a21", "-768.07"), ("regions/region1/D2/a22", "-98.487"),
    ("regions/region1/D2/b2", "164.05"),
    ("regions/region2/D2/a21", "-768.90"), ("regions/region2/D2/a22", "-98.469"),
    ("regions/region2/D2/b2", "166.19"), ("regions/region2/D2/c2", "4.08"),
    ("regions/region1/D2/poles/0/0", "-8.54"), ("regions/region1/D2/poles/1/0", "-89.95"),
    ("regions/region2/D2/poles/0/0", "-8.55"), ("regions/region2/D2/poles/1/0", "-89.92"),
    ("regions/region1/eigenvalues/0/0", "-8.54"), ("regions/region1/eigenvalues/1/0", "-89.9"),
    ("regions/region1/eigenvalues/2/0", "-36.2"), ("regions/region1/eigenvalues/2/1", "1421.7"),
    ("regions/region1/dc_gain", "0.2136"), ("regions/region2/dc_gain", "0.2161"),
    ("regions/region1/R2/a21_times_m", "-449.2e3"), ("regions/region2/R2/a21_times_m", "-443.9e3"),
    ("regions/region1/D2/F0/0", "4.621"), ("regions/region1/D2/F0/1", "0.5699"),
    ("regions/region1/D2/K0", "0.01219"),
    ("regions/region2/D2/F0/0", "4.597"), ("regions/region2/D2/F0/1", "0.5624"),
    ("regions/region2/D2/K0", "0.01203"),
    ("regions/region1/R2/F0/0", "4.679"), ("regions/region1/R2/F0/1", "0.5944"),
    ("regions/region1/R2/K0", "6.25e-4"),
    ("regions/region2/u0", "6.7898"), ("u_trim", "5.6577"),
    ("regions/region1/analytic_R2/hydraulic_damping_Ap2_over_Kce", "5.5e4"),
    ("drift/x1=-0.3/D2_b2", "160.6"), ("drift/x1=0.5/D2_b2", "167.9"),
    ("drift/x1=-0.3/resonance_abs", "1602"), ("drift/x1=0.5/resonance_abs", "1223"),
    ("single_edge_slow_pole/opening", "5.7"), ("single_edge_slow_pole/closing", "2.9"),
    ("flow_mode/region1/eigenvalues/0/0", "-0.0053"), ("flow_mode/region1/eigenvalues/1/0", "-100"),
    ("flow_mode/region1/eigenvalues/2/0", "-35"), ("flow_mode/region1/eigenvalues/2/1", "1385"),
    ("flow_mode/region1/D2/a21", "-0.527"), ("flow_mode/region1/D2/a22", "-100.0"),
    ("flow_mode/region1/D2/b2", "17.28"),
    ("flow_mode/region2/D2/a21", "-0.490"), ("flow_mode/region2/D2/a22", "-100.0"),
    ("flow_mode/region2/D2/b2", "17.52"),
    ("paper_presets/eq43/region1/a21", "-450"), ("paper_presets/eq43/region2/a21", "-444"),
    ("paper_presets/eq43/region1/a22", "-3.65e-5"), ("paper_presets/eq43/region2/a22", "-3.56e-5"),
    ("paper_presets/eq43/region1/b2", "8"), ("paper_presets/eq43/region1/poles/0/1", "21.2"),
    ("paper_presets/eq45/region1/a21", "8"), ("paper_presets/eq45/region2/a21", "2"),
    ("paper_presets/eq45/region1/a22", "3.65e-5"), ("paper_presets/eq45/region2/a22", "3.56e-5"),
    ("paper_presets/eq45/region1/poles/1/0", "2.83"), ("paper_presets/eq45/region2/poles/1/0", "1.41"),
    ("step_vs_linear/du=5mV/D2", "7e-4"), ("step_vs_linear/du=5mV/R2", "5.7e-2"),
    ("step_vs_linear/du=5mV/full", "8e-5"), ("step_vs_linear/du=0.1V/D2", [0.12, 0.13]), ("step_vs_linear/du=0.1V/R2", [0.12, 0.13]),
    ("step_vs_linear/du=0.1V/full", [0.12, 0.13]),
    ("derived/p_sw", "15.078e6"), ("derived/p_s", "47.298e6"), ("derived/p_T", "13.298e6"),
    ("derived/mu", "0.017748"), ("derived/R_lam", "2.892e6"), ("derived/K_tur", "1.102e11"),
    ("derived/K_v", "1.7817e-7"), ("derived/c_c", "1.22e5"), ("derived/guide_hole_damping", "104"),
    ("derived/net_force_margin", "258e3"), ("derived/full_open_load", "66.5e3"),
    ("derived/static_map/y=0/p0", "17.85e6"), ("derived/static_map/y=0/u0", "3.79"),
    ("derived/static_map/y=40mm/p0", "20.09e6"), ("derived/static_map/y=40mm/u0", "5.658"),
    ("derived/static_map/y=L_s/p0", "23.39e6"), ("derived/static_map/y=L_s/u0", "8.40"),
]
# Quoted numbers that belong to the sec. 4.3 table itself (the brief's 0.5 % check); the others
# are printed with their deviation too but reported, not failed, by `lin`.
TABLE_KEYS = set(k for k, _ in SPEC_LIN[:28]) | set(
    k for k, _ in SPEC_LIN if k.startswith("paper_presets/"))
LIN_TOL = 5e-3


def _get(d, path):
    for part in path.split("/"):
        d = d[int(part)] if isinstance(d, list) else d[part]
    return d


def _half_unit(text):
    """Half a unit in the last digit of a quoted number ("-449.2e3" -> 50)."""
    mant, _, exp = text.lower().partition("e")
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    return 0.5 * 10.0 ** (-decimals) * 10.0 ** (int(exp) if exp else 0)


def check_linearization(lin, out=sys.stdout):
    """Print every quoted number beside ours; return (number of sec. 4.3 table entries off by more
    than 0.5 %, rows). Each row also says whether ours rounds to the quoted digits."""
    bad = 0
    rows = []
    for path, quoted in SPEC_LIN:
        have = _get(lin, path)
        in_table = path in TABLE_KEYS
        if isinstance(quoted, list):
            ok_round = quoted[0] <= have <= quoted[1]
            rel = 0.0 if ok_round else min(abs(have - q) / abs(q) for q in quoted)
            want_txt = "%g-%g" % tuple(quoted)
            row = {"quantity": path, "spec_range": quoted, "ours": have}
        else:
            want = float(quoted)
            rel = abs(have - want) / abs(want)
            ok_round = abs(have - want) <= _half_unit(quoted) * (1.0 + 1e-9)
            want_txt = quoted
            row = {"quantity": path, "spec": want, "ours": have, "rel": rel}
        if in_table and rel > LIN_TOL:
            bad += 1
            flag = "FAIL"
        else:
            flag = "ok  " if rel <= LIN_TOL else "diff"
        row.update({"within_quoted_rounding": bool(ok_round), "table_4_3": in_table})
        rows.append(row)
        out.write("%s %-56s spec %-11s ours %-14.7g rel %.2e%s\n"
                  % (flag, path, want_txt, have, rel, "" if ok_round else "  (not its rounding)"))
    return bad, rows


# --------------------------------------------------------------------------------------------------
# Simulation: sampled, Radau per interval, directional events (sec. 2.6, 5.2)
# --------------------------------------------------------------------------------------------------

RTOL = 1e-7
ATOL = np.array([1e-9, 1e-8, 1.0, 1e-9])
FIRST_STEP = 1e-5
MAX_EVENTS = 200


class Plant:
    """The hybrid plant: continuous state z, contact mode c, region rho (used only for w = 0)."""

    def __init__(self, model, z0):
        self.m = model
        self.z = np.array(z0, dtype=float)
        self.mode = model.mode_of(z0[0])
        self.rho = model.region_of(z0[0])
        self.events = []       # (t, kind)
        self.nfev = 0

    def _event_functions(self):
        """[(function, action)] for the current discrete state (the table of sec. 2.6)."""
        m = self.m
        evs = []

        def ev_y(t, z):
            return z[0]

        def ev_top(t, z):
            return z[0] - m.L_s

        def ev_b(t, z):
            return z[0] - m.y_b

        if self.mode == 0:
            f1 = lambda t, z: ev_y(t, z)
            f1.terminal, f1.direction = True, -1
            f2 = lambda t, z: ev_top(t, z)
            f2.terminal, f2.direction = True, 1
            evs += [(f1, ("mode", -1, "seat")), (f2, ("mode", 1, "open_stop"))]
        elif self.mode == -1:
            f = lambda t, z: ev_y(t, z)
            f.terminal, f.direction = True, 1
            evs.append((f, ("mode", 0, "separate_seat")))
        else:
            f = lambda t, z: ev_top(t, z)
            f.terminal, f.direction = True, -1
            evs.append((f, ("mode", 0, "separate_open_stop")))
        if m.w == 0.0:
            f = lambda t, z: ev_b(t, z)
            if self.rho == 1:
                f.terminal, f.direction = True, 1
                evs.append((f, ("rho", 2, "region_1_to_2")))
            else:
                f.terminal, f.direction = True, -1
                evs.append((f, ("rho", 1, "region_2_to_1")))
        return evs

    def advance(self, t0, t1, u):
        """Integrate over [t0, t1] with u held; events switch the discrete state."""
        t = t0
        count = 0
        while t < t1:
            evs = self._event_functions()
            mode, rho, m = self.mode, self.rho, self.m

            def fun(_t, z):
                return m.rhs(z, u, mode, rho)

            span = t1 - t
            sol = solve_ivp(fun, (t, t1), self.z, method="Radau", rtol=RTOL, atol=ATOL,
                            first_step=min(FIRST_STEP, span), max_step=t1 - t0,
                            events=[f for f, _ in evs])
            self.nfev += sol.nfev
            if sol.status == -1:
                raise RuntimeError("Radau failed at t = %r: %s" % (t, sol.message))
            if sol.status == 1:
                # the terminating event: the one at the final time of the solution
                t_stop = sol.t[-1]
                hit = None
                for idx, te in enumerate(sol.t_events):
                    if len(te) and te[-1] == t_stop:
                        hit = idx
                if hit is None:
                    raise RuntimeError("terminal event not identified at t = %r" % t_stop)
                self.z = np.array(sol.y_events[hit][-1], dtype=float)
                kind, value, label = evs[hit][1]
                if kind == "mode":
                    self.mode = value
                else:
                    self.rho = value
                self.events.append((float(t_stop), label))
                count += 1
                if count > MAX_EVENTS:
                    raise Chattering("more than %d events in the sample interval [%r, %r]"
                                     % (MAX_EVENTS, t0, t1))
                t = float(t_stop)
            else:
                self.z = np.array(sol.y[:, -1], dtype=float)
                t = t1


def _row(model, t, u_applied, plant):
    y, v, p, xv = (float(c) for c in plant.z)
    return {"t": t, "u_volts": u_applied, "y": y, "v": v, "p": p, "xv": xv,
            "contact_mode": plant.mode, "x1": (y - model.y_off) / model.L_s, "x2": v / model.L_s}


def run_openloop(model, x1_start, u_step, dt=1e-3, t_end=2.0, k_step=100):
    """Open-loop step of sec. 6.1: rest at the trim x1_start, u = u_step from sample k_step."""
    z0, u0 = model.trim_state(x1_start)
    plant = Plant(model, z0)
    n = int(round(t_end / dt))
    rows = []
    stop = None
    for k in range(n + 1):
        t = k * dt
        u = u0 if k < k_step else u_step
        ua = model.saturate(u)
        rows.append(_row(model, t, ua, plant))
        if k == n:
            break
        try:
            plant.advance(k * dt, (k + 1) * dt, u)
        except Chattering as exc:
            stop = str(exc)
            break
    return rows, plant, {"u_before": u0, "u_after": u_step, "x1_start": x1_start,
                         "z0": list(z0), "stop": stop}


def rk4_ref(xm, j, r, h):
    """One classical RK4 step of x_m' = A_mj x_m + b_m r."""
    a = AM[j]

    def f(x):
        return a @ x + BM * r

    k1 = f(xm)
    k2 = f(xm + 0.5 * h * k1)
    k3 = f(xm + 0.5 * h * k2)
    k4 = f(xm + h * k3)
    return xm + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


KP_PI, KI_PI = 6.0, 40.0


def run_case1(model, dt=0.01, nsamp=4001, k_switch=2000):
    """Sampled PI on position of sec. 6.3 with the paper's Case 1 reference (eq. (47))."""
    z0, u_trim = model.trim_state(0.0)
    plant = Plant(model, z0)
    xm = np.zeros(2)
    integ = 0.0
    rows = []
    stop = None
    for k in range(nsamp):
        t = k * dt
        r_step = 1.0 if k < k_switch else -1.0     # r over [t_k, t_k + dt)
        x1 = (plant.z[0] - model.y_off) / model.L_s
        e1 = xm[0] - x1
        u_c = KP_PI * e1 + KI_PI * integ
        u = u_trim + u_c
        ua = model.saturate(u)
        row = _row(model, t, ua, plant)
        row.update({"xm1": float(xm[0]), "xm2": float(xm[1]), "u_c": u_c})
        rows.append(row)
        if k + 1 == nsamp:
            break
        # conditional integration: freeze I when saturated and e1 pushes further out
        if not ((u > model.u_max and e1 > 0.0) or (u < model.u_min and e1 < 0.0)):
            integ += dt * e1
        j = 0 if xm[0] <= XM_THRESHOLD else 1
        try:
            plant.advance(t, (k + 1) * dt, u)
        except Chattering as exc:
            stop = str(exc)
            break
        xm = rk4_ref(xm, j, r_step, dt)
    return rows, plant, {"u_trim": u_trim, "stop": stop}


# --------------------------------------------------------------------------------------------------
# Runs, metrics and output
# --------------------------------------------------------------------------------------------------

OPENLOOP = {
    # name: (x1 of the start trim, step value: ("delta", dV) | ("trim", x1) | ("abs", V))
    "openloop-r1-small": (0.0, ("delta", 0.2)),
    "openloop-r1-small-neg": (0.0, ("delta", -0.2)),
    "openloop-r2-small": (0.25, ("delta", 0.2)),
    "openloop-r2-small-neg": (0.25, ("delta", -0.2)),
    "openloop-cross-boundary": (0.0, ("trim", 0.25)),
    "openloop-failsafe-close": (0.0, ("abs", 0.0)),
    "openloop-full-open": (0.0, ("abs", 10.0)),
}
CLOSED = {"case1-pi": 2.0e-3, "case1-pi-sharp": 0.0}
RUNS = list(OPENLOOP) + list(CLOSED)

COLUMNS = ["t", "u_volts", "y", "v", "p", "xv", "contact_mode", "x1", "x2"]
CLOSED_COLUMNS = COLUMNS + ["xm1", "xm2", "u_c"]


def write_csv(path, rows, columns):
    with open(path, "w", newline="") as f:
        f.write(",".join(columns) + "\n")
        for r in rows:
            f.write(",".join(str(r[c]) if c == "contact_mode" else repr(float(r[c]))
                             for c in columns) + "\n")


def _settle_time(ts, ys, y_final, band, t_from):
    """Last time after t_from at which |y - y_final| > band (0 after t_from if never)."""
    last = t_from
    for t, y in zip(ts, ys):
        if t >= t_from and abs(y - y_final) > band:
            last = t
    return last - t_from


def energy_balance(model, rows):
    """Sec. 5.4 item 1 on a FREE-mode trace: E = m v^2/2 + k (L0 y + y^2/2) + int_0^y gamma(s) s ds
    against the trapezoidal (1 ms) integral of the power (F_hyd - F_fr + F_stop) v. Returns the
    residual relative to |E_end - E_0| and to the integral of |power| (the spec does not say
    which it quotes)."""
    from scipy.integrate import quad

    def energy(r):
        y, v = r["y"], r["v"]
        res, _ = quad(lambda q: model.gamma(q, model.region_of(q)) * q, 0.0, y,
                      epsabs=0.0, epsrel=1e-13, limit=200,
                      points=[model.y_b] if 0.0 < model.y_b < y else None)
        return 0.5 * model.m * v * v + model.k * (model.L0 * y + 0.5 * y * y) + res

    def power(r):
        y, v = r["y"], r["v"]
        ffr = model.F_c * math.tanh(v / model.v_c) + model.b_v * v
        return (model.f_hyd(r["p"], v) - ffr + model.f_stop(y, v, r["contact_mode"])) * v

    ts = np.array([r["t"] for r in rows])
    pw = np.array([power(r) for r in rows])
    work = float(np.sum(0.5 * (pw[1:] + pw[:-1]) * np.diff(ts)))
    abs_work = float(np.sum(0.5 * (np.abs(pw[1:]) + np.abs(pw[:-1])) * np.diff(ts)))
    de = energy(rows[-1]) - energy(rows[0])
    return {"dE_J": de, "work_J": work, "residual_rel_dE": abs(de - work) / abs(de),
            "residual_rel_abs_work": abs(de - work) / abs_work}


def _first_time(ts, mask):
    idx = np.nonzero(mask)[0]
    return float(ts[idx[0]]) if len(idx) else None


def openloop_metrics(model, rows, plant, info):
    ts = np.array([r["t"] for r in rows])
    ys = np.array([r["y"] for r in rows])
    vs = np.array([r["v"] for r in rows])
    ps = np.array([r["p"] for r in rows])
    xvs = np.array([r["xv"] for r in rows])
    t_step = 0.1
    after = ts >= t_step - 1e-12
    y0, yf = ys[0], ys[-1]
    du = info["u_after"] - info["u_before"]
    dy = yf - y0
    u_f = model.saturate(info["u_after"])
    p_ref = model.p_T + model.p_nom * u_f / model.u_max if model.valve_mode == "pressure" else None
    fin = rows[-1]
    f_static = (model.f_hyd(fin["p"], 0.0) - model.k * (model.L0 + fin["y"])
                - model.gamma(fin["y"], model.region_of(fin["y"])) * fin["y"])
    steps = np.diff(ys[after])
    out = {
        "u_before_V": info["u_before"], "u_after_V": info["u_after"],
        "y_start_mm": y0 * 1e3, "y_final_mm": yf * 1e3, "dy_mm": dy * 1e3,
        "x1_final": float(rows[-1]["x1"]),
        "y_at_0.6s_mm": float(ys[int(np.argmin(np.abs(ts - 0.6)))] * 1e3),
        "v_final_mm_s": float(vs[-1] * 1e3),
        "settle_10pct_s": _settle_time(ts, ys, yf, 0.10 * abs(dy), t_step) if dy != 0 else 0.0,
        "settle_2pct_s": _settle_time(ts, ys, yf, 0.02 * abs(dy), t_step) if dy != 0 else 0.0,
        "settle_5pct_s": _settle_time(ts, ys, yf, 0.05 * abs(dy), t_step) if dy != 0 else 0.0,
        "p_final_Pa": float(ps[-1]),
        "p_final_minus_p_ref_Pa": None if p_ref is None else float(ps[-1] - p_ref),
        "p_min_Pa": float(ps.min()), "p_max_Pa": float(ps.max()),
        "t_p_max_s": float(ts[np.argmax(ps)]),
        "xv0": float(xvs[0]), "xv_max_abs": float(np.abs(xvs).max()),
        "xv_peak_dev": float(np.abs(xvs - xvs[0]).max()),
        "v_max_abs_mm_s": float(np.abs(vs).max() * 1e3),
        "final_static_force_residual_N": f_static,
        "final_mode": plant.mode,
        "events": [[t, kind] for t, kind in plant.events],
        "monotone_min_signed_dy_m": float(np.min(np.sign(du) * steps)) if du != 0 else None,
        "nfev": plant.nfev, "stop": info["stop"],
    }
    seat = [t for t, kind in plant.events if kind == "seat"]
    top = [t for t, kind in plant.events if kind == "open_stop"]
    # the dynamic part: time after the step from which |v| stays below 0.5 mm/s (friction creep)
    fast = np.nonzero(after & (np.abs(vs) >= 0.5e-3))[0]
    out["t_creep_after_step_s"] = float(ts[fast[-1] + 1] - t_step) if len(fast) else 0.0
    if all(r["contact_mode"] == 0 for r in rows):
        out["energy_balance"] = energy_balance(model, rows)
    # mean speed between 10 % and 90 % of the travel from the start towards the stop (large steps)
    if seat or top:
        target = 0.0 if seat else model.L_s
        t10 = _first_time(ts, np.abs(ys - y0) >= 0.1 * abs(target - y0))
        t90 = _first_time(ts, np.abs(ys - y0) >= 0.9 * abs(target - y0))
        out["speed_10_90_mm_s"] = 0.8 * abs(target - y0) * 1e3 / (t90 - t10)
        out["p_final_minus_p_T_Pa"] = float(ps[-1] - model.p_T)
    if seat:
        out["t_first_seat_s"] = seat[0]
        out["mean_closing_speed_mm_s"] = y0 * 1e3 / (seat[0] - t_step)
    if top:
        out["t_first_open_stop_s"] = top[0]
        out["mean_opening_speed_mm_s"] = (model.L_s - y0) * 1e3 / (top[0] - t_step)
    return out


def closed_metrics(model, rows, plant, info):
    e1 = np.array([r["xm1"] - r["x1"] for r in rows])
    e2 = np.array([r["xm2"] - r["x2"] for r in rows])
    ts = np.array([r["t"] for r in rows])
    us = np.array([r["u_volts"] for r in rows])
    ps = np.array([r["p"] for r in rows])
    x1 = np.array([r["x1"] for r in rows])
    xm1 = np.array([r["xm1"] for r in rows])
    uc = np.array([r["u_c"] for r in rows])
    thr = 1e-3   # 0.1 mm of motion

    def first_above(a):
        idx = np.nonzero(np.abs(a) > thr)[0]
        return float(ts[idx[0]]) if len(idx) else None

    late = ts > 20.0
    hold1 = (ts >= 5.0) & (ts <= 20.0)
    hold2 = (ts >= 25.0)
    # settled at -0.2: last time after 20 s with |x1 + 0.2| > 0.01
    far = np.nonzero(late & (np.abs(x1 + 0.2) > 0.01))[0]
    return {
        "n_samples": len(rows), "u_trim_V": info["u_trim"],
        "mse_x1": float(np.mean(e1 ** 2)), "mse_x2": float(np.mean(e2 ** 2)),
        "u_min_V": float(us.min()), "u_max_V": float(us.max()),
        "u_c_min_V": float(uc.min()), "u_c_max_V": float(uc.max()),
        "p_min_Pa": float(ps.min()), "p_max_Pa": float(ps.max()),
        "contact_events": [[t, k] for t, k in plant.events if "region" not in k],
        "region_events": [[t, k] for t, k in plant.events if "region" in k],
        "modes_seen": sorted(set(int(r["contact_mode"]) for r in rows)),
        "t_motion_start_s": first_above(x1), "t_ref_start_s": first_above(xm1),
        "x1_min_after_20s": float(x1[late].min()),
        "t_x1_min_after_20s": float(ts[late][np.argmin(x1[late])]),
        "t_settled_within_0.01_of_-0.2_s": float(ts[far[-1] + 1]) if len(far) else None,
        "u_hunt_halfrange_5_20s_V": float((us[hold1].max() - us[hold1].min()) / 2),
        "u_hunt_halfrange_25_40s_V": float((us[hold2].max() - us[hold2].min()) / 2),
        "nfev": plant.nfev, "stop": info["stop"],
    }


def do_run(name, outdir):
    """Run one reference run, write OUTDIR/NAME.csv, return its metrics (with the run time)."""
    t0 = time.perf_counter()
    if name in OPENLOOP:
        model = Actuator()
        x1s, (kind, val) = OPENLOOP[name]
        _, u0 = model.trim_state(x1s)
        if kind == "delta":
            u_step = u0 + val
        elif kind == "trim":
            u_step = model.trim_state(val)[1]
        else:
            u_step = val
        rows, plant, info = run_openloop(model, x1s, u_step)
        write_csv(os.path.join(outdir, name + ".csv"), rows, COLUMNS)
        met = openloop_metrics(model, rows, plant, info)
    elif name in CLOSED:
        model = Actuator(w=CLOSED[name])
        rows, plant, info = run_case1(model)
        write_csv(os.path.join(outdir, name + ".csv"), rows, CLOSED_COLUMNS)
        met = closed_metrics(model, rows, plant, info)
    else:
        raise SpecError("unknown run %r (known: %s)" % (name, ", ".join(RUNS)))
    met["run_time_s"] = time.perf_counter() - t0
    return met


# Numbers quoted in sec. 6.1 and 6.3 (and the run invariants of sec. 5.4), beside ours. Each is
# (run, metric, quoted value or [lo, hi] range, the spec's words). They are reported, not failed:
# most are rounded loosely ("about").
SPEC_RUNS = [
    ("openloop-r1-small", "dy_mm", [1.2, 1.3], "6.1: a +-1.2-1.3 mm change"),
    ("openloop-r1-small-neg", "dy_mm", [-1.3, -1.2], "6.1: a +-1.2-1.3 mm change"),
    ("openloop-r2-small", "dy_mm", [1.2, 1.3], "6.1: a +-1.2-1.3 mm change"),
    ("openloop-r2-small-neg", "dy_mm", [-1.3, -1.2], "6.1: a +-1.2-1.3 mm change"),
    ("openloop-r1-small", "t_creep_after_step_s", 0.5, "6.1: settles in about 0.5 s"),
    ("openloop-r1-small", "xv_max_abs", 0.06, "6.1: spool peaks at about 6 %"),
    ("openloop-r1-small-neg", "xv_max_abs", 0.06, "6.1: spool peaks at about 6 %"),
    ("openloop-r2-small", "xv_max_abs", 0.06, "6.1: spool peaks at about 6 %"),
    ("openloop-r2-small-neg", "xv_max_abs", 0.06, "6.1: spool peaks at about 6 %"),
    ("openloop-r1-small", "p_final_minus_p_ref_Pa", [1e3, 4.4e3], "5.4(3): 1-4.4 kPa"),
    ("openloop-r1-small-neg", "p_final_minus_p_ref_Pa", [1e3, 4.4e3], "5.4(3): 1-4.4 kPa"),
    ("openloop-r2-small", "p_final_minus_p_ref_Pa", [1e3, 4.4e3], "5.4(3): 1-4.4 kPa"),
    ("openloop-r2-small-neg", "p_final_minus_p_ref_Pa", [1e3, 4.4e3], "5.4(3): 1-4.4 kPa"),
    ("openloop-r1-small", "final_static_force_residual_N", 1375, "5.4(2): 1375-1383 N"),
    ("openloop-r1-small-neg", "final_static_force_residual_N", -1383, "5.4(2): 1375-1383 N"),
    ("openloop-r2-small", "final_static_force_residual_N", 1375, "5.4(2): 1375-1383 N"),
    ("openloop-r2-small-neg", "final_static_force_residual_N", -1383, "5.4(2): 1375-1383 N"),
    ("openloop-r1-small", "energy_balance/residual_rel_dE", 5.3e-4, "5.4(1): 5.3e-4"),
    ("openloop-cross-boundary", "energy_balance/residual_rel_dE", 9.2e-5, "5.4(1): 9.2e-5"),
    ("openloop-cross-boundary", "settle_5pct_s", 0.6, "6.1: settles in about 0.6 s"),
    ("openloop-cross-boundary", "y_final_mm", 61.9, "6.1: at 61.9 mm"),
    ("openloop-failsafe-close", "speed_10_90_mm_s", 62, "6.1: closes at about 62 mm/s"),
    ("openloop-failsafe-close", "v_max_abs_mm_s", 62, "6.1: closes at about 62 mm/s"),
    ("openloop-failsafe-close", "t_first_seat_s", 0.88, "6.1: seats at t = 0.88 s"),
    ("openloop-failsafe-close", "y_final_mm", -0.072, "5.4(5): y = -F_net/k_c = -0.072 mm"),
    ("openloop-failsafe-close", "p_min_Pa", 13.30e6, "5.4(4): range 13.30-28.34 MPa"),
    ("openloop-full-open", "speed_10_90_mm_s", 110, "6.1: about 110 mm/s"),
    ("openloop-full-open", "t_first_open_stop_s", 0.66, "6.1: hits the open stop at 0.66 s"),
    ("openloop-full-open", "p_max_Pa", 28.34e6, "6.1/5.4(4): 28.3 / 28.34 MPa spike"),
    ("openloop-full-open", "p_final_Pa", 25.30e6, "6.1/5.4(5): p -> 25.30 MPa"),
    ("case1-pi", "mse_x1", 3.40e-4, "6.3: MSE x1 3.40e-4 (5.4(7): 3.3981e-4)"),
    ("case1-pi", "mse_x2", 2.30e-3, "6.3: MSE x2 2.30e-3"),
    ("case1-pi", "u_min_V", 3.13, "6.3: u in [3.13, 7.63] V"),
    ("case1-pi", "u_max_V", 7.63, "6.3: u in [3.13, 7.63] V"),
    ("case1-pi", "u_c_min_V", -2.5, "4.4(3): u_c in [-2.5, 2.0] V"),
    ("case1-pi", "u_c_max_V", 2.0, "4.4(3): u_c in [-2.5, 2.0] V"),
    ("case1-pi", "p_min_Pa", 18.4e6, "6.3: p in [18.4, 22.5] MPa"),
    ("case1-pi", "p_max_Pa", 22.5e6, "6.3: p in [18.4, 22.5] MPa"),
    ("case1-pi", "x1_min_after_20s", -0.27, "6.3: overshoots to x1 = -0.27"),
    ("case1-pi", "t_settled_within_0.01_of_-0.2_s", 22.5, "6.3: settles at -0.2 by about 22.5 s"),
    ("case1-pi", "u_hunt_halfrange_5_20s_V", 0.15, "6.3: a slow +-0.15 V hunt in u"),
    ("case1-pi-sharp", "mse_x1", 3.3991e-4, "6.3: sharp law MSE x1 3.3991e-4"),
    ("case1-pi-sharp", "mse_x2", 2.2996e-3, "6.3: sharp law MSE x2 2.2996e-3"),
]


def run_comparison(runs):
    """Rows of SPEC_RUNS with our values (skipping runs that were not made)."""
    rows = []
    for run, metric, want, words in SPEC_RUNS:
        if run not in runs:
            continue
        have = _get(runs[run], metric)
        row = {"run": run, "metric": metric, "spec": want, "ours": have, "spec_says": words}
        if isinstance(want, list):
            row["in_range"] = bool(want[0] <= have <= want[1])
        else:
            row["rel"] = abs(have - want) / abs(want)
        rows.append(row)
    return rows


def versions():
    return {"python": sys.version.split()[0], "numpy": np.__version__, "scipy": scipy.__version__}


def cmd_lin(path=None):
    lin = linearization()
    bad, rows = check_linearization(lin)
    lin["spec_comparison"] = rows
    lin["tool_versions"] = versions()
    if path:
        with open(path, "w") as f:
            json.dump(lin, f, indent=2)
            f.write("\n")
    print("sec. 4.3 table entries off by more than %.1f %%: %d" % (LIN_TOL * 100, bad))
    return 1 if bad else 0


def cmd_all(outdir):
    os.makedirs(outdir, exist_ok=True)
    rc = cmd_lin(os.path.join(outdir, "linearization.json"))
    summary = {"tool_versions": versions(), "runs": {}, "spec_comparison": []}
    for name in RUNS:
        met = do_run(name, outdir)
        summary["runs"][name] = met
        print("%-26s %6.1f s  %s" % (name, met["run_time_s"],
                                     json.dumps({k: v for k, v in met.items()
                                                 if k not in ("events", "contact_events",
                                                              "region_events")})))
        summary["spec_comparison"] = run_comparison(summary["runs"])
        with open(os.path.join(outdir, "summary.json"), "w") as f:
            json.dump(summary, f, indent=2)
            f.write("\n")
    for row in summary["spec_comparison"]:
        cmp = ("in range" if row["in_range"] else "OUT of range") if "in_range" in row \
            else "rel %.2e" % row["rel"]
        print("%-24s %-34s spec %-16s ours %-14.6g %s" % (row["run"], row["metric"],
                                                          row["spec"], row["ours"], cmp))
    return rc


def main(argv):
    global RTOL, ATOL
    if len(argv) >= 2 and argv[-2] == "--rtol":
        # accuracy studies: a tighter (or looser) rtol, atol scaled by the same factor
        try:
            rtol = float(argv[-1])
        except ValueError:
            rtol = float("nan")
        if not (math.isfinite(rtol) and 1e-13 <= rtol <= 1e-3):
            sys.stderr.write("error: --rtol must be a number in [1e-13, 1e-3], got %r\n" % argv[-1])
            return 2
        ATOL = ATOL * (rtol / RTOL)
        RTOL = rtol
        argv = argv[:-2]
    try:
        if argv[:1] == ["lin"] and len(argv) in (1, 2):
            return cmd_lin(argv[1] if len(argv) == 2 else None)
        if argv[:1] == ["run"] and len(argv) == 3:
            os.makedirs(argv[2], exist_ok=True)
            print(json.dumps(do_run(argv[1], argv[2]), indent=2))
            return 0
        if argv[:1] == ["all"] and len(argv) == 2:
            return cmd_all(argv[1])
        if argv[:1] == ["list"]:
            print("\n".join(RUNS))
            return 0
    except SpecError as exc:
        sys.stderr.write("error: %s\n" % exc)
        return 2
    sys.stderr.write(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
