//! Parameters (the specification's Table P, §3.1) and the derived constants N1–N3 (§2.2).
//!
//! Every field is in SI units. The field names are the specification's symbols in snake_case,
//! so that the struct can be read as the `[plant.parameters]` table of a
//! `plant.kind = "subsea_actuator"` scenario: unknown keys are rejected and every missing key
//! takes its Table P default. Source notes: **T2** = the paper's Table 2, **A** = an engineering
//! assumption of the specification, `[n]` = a source cited by the specification.

use serde::{Deserialize, Serialize};

use crate::error::ParamError;

/// Which valve drives the opening chamber (§2.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ValveMode {
    /// Proportional pressure-reducing/relieving valve, N10 (the default): the spool is driven
    /// by the error between `p_ref(u)` and `p`.
    #[default]
    Pressure,
    /// Flow-control (directional) valve, N11: the spool follows `u/u_max`. Use
    /// `u_min = -10` with it (see [`Parameters::flow_default`]).
    Flow,
}

/// Physical parameters of the actuator, Table P (§3.1). All SI.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Parameters {
    /// Gravity `g` \[m/s²\]. Standard gravity, 9.80665.
    pub g: f64,
    /// Sea-water density `ρ_sw` \[kg/m³\]. 1025, source \[11\].
    pub rho_sw: f64,
    /// Water depth `H` \[m\]. 1500 (A, deepwater; gate-valve actuators are used to 2400 m \[2\]).
    pub depth: f64,
    /// Kinematic viscosity of the control fluid `ν` \[m²/s\]. 20.4e-6 (T2, read as kinematic).
    pub nu: f64,
    /// Control-fluid density `ρ_f` \[kg/m³\]. 870 (A, ISO VG 22 class oil).
    pub rho_f: f64,
    /// Effective bulk modulus `β` \[Pa\]. 1.0e9 (A, lowered from the oil's 1.5–1.8 GPa by hoses
    /// and entrained air \[6\]–\[8\]).
    pub beta: f64,
    /// HPU supply pressure at the surface `p_HPU` \[Pa\] (gauge). 34.5e6, 5000 psi \[2\].
    pub p_hpu: f64,
    /// Supply-line loss `Δp_sup` \[Pa\]. 0 (A, local subsea accumulator).
    pub dp_sup: f64,
    /// Return-line back-pressure `Δp_ret` \[Pa\]. 0.5e6 (A; closed-loop hydraulics \[3\]).
    pub dp_ret: f64,
    /// Piston area `S` \[m²\]. 1.0e-2 (T2 ratio, areas ×1000, §3.2).
    pub s: f64,
    /// Rod area `S1` \[m²\]. 2.0e-3 (T2 ratio, ×1000).
    pub s1: f64,
    /// Stem area `S2` \[m²\]. 4.0e-3 (T2 ratio, ×1000).
    pub s2: f64,
    /// Full stroke `L_s` \[m\]. 0.10 (A, 3-1/16"–4-1/16" gate valve).
    pub l_s: f64,
    /// Opening-chamber dead volume `V0` \[m³\]. 0.8e-3 (A, chamber plus about 5 m of ½" hose).
    pub v0: f64,
    /// Guide-hole length `l_p` \[m\]. 0.040 (T2, read in mm).
    pub l_p: f64,
    /// Guide-hole diameter `d_p` \[m\]. 0.010 (T2).
    pub d_p: f64,
    /// Discharge coefficient of the guide hole `c_dg` \[-\]. 0.8 (A).
    pub c_dg: f64,
    /// Moving mass `m` \[kg\]. 30 (A, piston, rod, stem, gate and a third of the spring).
    pub m: f64,
    /// Spring stiffness `k` \[N/m\]. 221e3 (T2).
    pub k: f64,
    /// Spring preload length `L0` \[m\]. 0.10 (A, preload k·L0 = 22.1 kN).
    pub l0: f64,
    /// Bonnet/bore pressure on the stem end relative to sea water `p_bore_rel` \[Pa\]. 0 (A).
    pub p_bore_rel: f64,
    /// Region-1 resistance stiffness `γ1` \[N/m\]. 229e3 (T2 magnitude, restoring sign, §3.2).
    pub gamma1: f64,
    /// Region-2 resistance stiffness `γ2` \[N/m\]. 223e3 (T2 magnitude, restoring sign).
    pub gamma2: f64,
    /// Position of the scaled origin `y_off` \[m\]. 0.040 (A, §2.7).
    pub y_off: f64,
    /// Region boundary in strokes above `y_off`, `x_b` \[-\]. 0.1 (the paper's threshold).
    pub x_b: f64,
    /// Blend width of the resistance law `w` \[m\]. 2.0e-3 (A); 0 selects the sharp law with a
    /// region event (§2.6).
    pub w: f64,
    /// Coulomb friction `F_c` \[N\]. 1.5e3 (A, type after \[10\]).
    pub f_c: f64,
    /// Regularisation velocity of the Coulomb term `v_c` \[m/s\]. 1.0e-4 (A).
    pub v_c: f64,
    /// Viscous seal friction `b_v` \[N s/m\]. 2.0e3 (A).
    pub b_v: f64,
    /// Piston-seal leakage coefficient `C_L` \[m³/(s Pa)\]. 2e-13 (A, 0.1 L/min at 10 MPa).
    pub c_l: f64,
    /// End-stop contact stiffness `k_c` \[N/m\]. 5e8 (A, steel stop).
    pub k_c: f64,
    /// End-stop damping ratio `ζ_c` \[-\]. 0.5 (A).
    pub zeta_c: f64,
    /// Lower command saturation `u_min` \[V\]. 0 (A, pressure mode; flow mode uses -10).
    pub u_min: f64,
    /// Upper command saturation `u_max` \[V\]. 10 (A).
    pub u_max: f64,
    /// Reduced-pressure span `p_nom` \[Pa\]. 12e6 (A; the paper's p_in, k_pv = 1/u_max).
    pub p_nom: f64,
    /// Pressure-error gain of the spool `G_p` \[-\]. 10 (A; full opening at p_nom/G_p).
    pub g_p: f64,
    /// Rated flow per edge `Q_N` \[m³/s\]. 3.333e-4 = 20 L/min (A).
    pub q_n: f64,
    /// Rated pressure drop per edge `Δp_N` \[Pa\]. 3.5e6 (A).
    pub dp_n: f64,
    /// Spool underlap `x_u` \[-\]. 0.01 (A).
    pub x_u: f64,
    /// Smoothing of the opening ramp `ε_r` \[-\]. 1e-4 (A; a tiny leak area as in \[12\]).
    pub eps_r: f64,
    /// Laminar transition pressure of the orifice law `p_cr` \[Pa\]. 5e4 (A, after \[9\]).
    pub p_cr: f64,
    /// Spool time constant `τ_v` \[s\]. 0.010 (A, about 16 Hz).
    pub tau_v: f64,
    /// Spool rate limit `r_v` \[1/s\]. 50 (A; a full stroke takes at least 20 ms).
    pub r_v: f64,
    /// Valve type, `"pressure"` (default) or `"flow"` (§2.4).
    pub valve_mode: ValveMode,
    /// Open-loop hydraulics (§2.2): the return vents to sea, `p_T = p_sw + Δp_check`.
    /// Default false (closed loop, `p_T = ρ_f g H + Δp_ret`).
    pub open_loop_hydraulics: bool,
    /// Check-valve cracking pressure of the open-loop vent `Δp_check` \[Pa\] (§2.2). Not in
    /// Table P (the specification names it only in the open-loop formula); default 0. Used only
    /// with `open_loop_hydraulics = true`.
    pub dp_check: f64,
}

impl Default for Parameters {
    fn default() -> Self {
        Self {
            g: 9.80665,
            rho_sw: 1025.0,
            depth: 1500.0,
            nu: 20.4e-6,
            rho_f: 870.0,
            beta: 1.0e9,
            p_hpu: 34.5e6,
            dp_sup: 0.0,
            dp_ret: 0.5e6,
            s: 1.0e-2,
            s1: 2.0e-3,
            s2: 4.0e-3,
            l_s: 0.10,
            v0: 0.8e-3,
            l_p: 0.040,
            d_p: 0.010,
            c_dg: 0.8,
            m: 30.0,
            k: 221e3,
            l0: 0.10,
            p_bore_rel: 0.0,
            gamma1: 229e3,
            gamma2: 223e3,
            y_off: 0.040,
            x_b: 0.1,
            w: 2.0e-3,
            f_c: 1.5e3,
            v_c: 1.0e-4,
            b_v: 2.0e3,
            c_l: 2e-13,
            k_c: 5e8,
            zeta_c: 0.5,
            u_min: 0.0,
            u_max: 10.0,
            p_nom: 12e6,
            g_p: 10.0,
            q_n: 20.0e-3 / 60.0,
            dp_n: 3.5e6,
            x_u: 0.01,
            eps_r: 1e-4,
            p_cr: 5e4,
            tau_v: 0.010,
            r_v: 50.0,
            valve_mode: ValveMode::Pressure,
            open_loop_hydraulics: false,
            dp_check: 0.0,
        }
    }
}

/// Derived constants N1–N3 (§2.2) and the two chamber areas (§2.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derived {
    /// Sea-water pressure `p_sw = ρ_sw g H` \[Pa\] (N1).
    pub p_sw: f64,
    /// Supply pressure at the subsea valve `p_s = p_HPU + ρ_f g H - Δp_sup` \[Pa\] (N1).
    pub p_s: f64,
    /// Return pressure at the subsea valve `p_T` \[Pa\] (N1; open-loop variant of §2.2).
    pub p_t: f64,
    /// Dynamic viscosity `μ = ρ_f ν` \[Pa s\] (N2).
    pub mu: f64,
    /// Hagen–Poiseuille resistance of the guide hole `R_lam` \[Pa s/m³\] (N2).
    pub r_lam: f64,
    /// Minor loss of the guide hole `K_tur` \[Pa s²/m⁶\] (N2).
    pub k_tur: f64,
    /// Orifice coefficient per unit opening `K_v = Q_N/sqrt(Δp_N)` \[m³/(s Pa^½)\] (N3).
    pub k_v: f64,
    /// Contact damping `c_c = 2 ζ_c sqrt(k_c m)` \[N s/m\] (N3).
    pub c_c: f64,
    /// Physical region boundary `y_b = y_off + x_b L_s` \[m\] (N3).
    pub y_b: f64,
    /// Opening-chamber annulus `A_p = S - S1` \[m²\] (§2.1).
    pub a_p: f64,
    /// Spring-chamber annulus `A_2 = S - S2` \[m²\] (§2.1).
    pub a_2: f64,
}

impl Parameters {
    /// Table P with the flow-control valve (`valve_mode = "flow"`, `u_min = -10 V`, §2.4).
    #[must_use]
    pub fn flow_default() -> Self {
        Self {
            valve_mode: ValveMode::Flow,
            u_min: -10.0,
            ..Self::default()
        }
    }

    /// Checks every parameter and returns the first bad one by its (snake_case) name.
    ///
    /// # Errors
    /// [`ParamError`] naming the parameter: non-finite values, non-positive physical
    /// quantities, negative `w`/`f_c`/`b_v`/`c_l`/..., `S1 >= S` or `S2 >= S`, `u_min >= u_max`,
    /// a supply not above the return pressure, a region boundary outside the stroke.
    pub fn validate(&self) -> Result<(), ParamError> {
        let all: &[(&'static str, f64)] = &[
            ("g", self.g),
            ("rho_sw", self.rho_sw),
            ("depth", self.depth),
            ("nu", self.nu),
            ("rho_f", self.rho_f),
            ("beta", self.beta),
            ("p_hpu", self.p_hpu),
            ("dp_sup", self.dp_sup),
            ("dp_ret", self.dp_ret),
            ("s", self.s),
            ("s1", self.s1),
            ("s2", self.s2),
            ("l_s", self.l_s),
            ("v0", self.v0),
            ("l_p", self.l_p),
            ("d_p", self.d_p),
            ("c_dg", self.c_dg),
            ("m", self.m),
            ("k", self.k),
            ("l0", self.l0),
            ("p_bore_rel", self.p_bore_rel),
            ("gamma1", self.gamma1),
            ("gamma2", self.gamma2),
            ("y_off", self.y_off),
            ("x_b", self.x_b),
            ("w", self.w),
            ("f_c", self.f_c),
            ("v_c", self.v_c),
            ("b_v", self.b_v),
            ("c_l", self.c_l),
            ("k_c", self.k_c),
            ("zeta_c", self.zeta_c),
            ("u_min", self.u_min),
            ("u_max", self.u_max),
            ("p_nom", self.p_nom),
            ("g_p", self.g_p),
            ("q_n", self.q_n),
            ("dp_n", self.dp_n),
            ("x_u", self.x_u),
            ("eps_r", self.eps_r),
            ("p_cr", self.p_cr),
            ("tau_v", self.tau_v),
            ("r_v", self.r_v),
            ("dp_check", self.dp_check),
        ];
        for &(name, value) in all {
            if !value.is_finite() {
                return Err(ParamError::NonFinite { name, value });
            }
        }
        let positive: &[(&'static str, f64)] = &[
            ("g", self.g),
            ("rho_sw", self.rho_sw),
            ("nu", self.nu),
            ("rho_f", self.rho_f),
            ("beta", self.beta),
            ("p_hpu", self.p_hpu),
            ("s", self.s),
            ("s1", self.s1),
            ("s2", self.s2),
            ("l_s", self.l_s),
            ("v0", self.v0),
            ("l_p", self.l_p),
            ("d_p", self.d_p),
            ("c_dg", self.c_dg),
            ("m", self.m),
            ("k", self.k),
            ("v_c", self.v_c),
            ("k_c", self.k_c),
            ("zeta_c", self.zeta_c),
            ("u_max", self.u_max),
            ("p_nom", self.p_nom),
            ("g_p", self.g_p),
            ("q_n", self.q_n),
            ("dp_n", self.dp_n),
            ("eps_r", self.eps_r),
            ("p_cr", self.p_cr),
            ("tau_v", self.tau_v),
            ("r_v", self.r_v),
        ];
        for &(name, value) in positive {
            if value <= 0.0 {
                return Err(ParamError::NotPositive { name, value });
            }
        }
        let non_negative: &[(&'static str, f64)] = &[
            ("depth", self.depth),
            ("dp_sup", self.dp_sup),
            ("dp_ret", self.dp_ret),
            ("l0", self.l0),
            ("gamma1", self.gamma1),
            ("gamma2", self.gamma2),
            ("w", self.w),
            ("f_c", self.f_c),
            ("b_v", self.b_v),
            ("c_l", self.c_l),
            ("x_u", self.x_u),
            ("dp_check", self.dp_check),
        ];
        for &(name, value) in non_negative {
            if value < 0.0 {
                return Err(ParamError::Negative { name, value });
            }
        }
        if self.s1 >= self.s {
            return Err(ParamError::Inconsistent {
                name: "s1",
                reason: "the rod area S1 must be smaller than the piston area S",
            });
        }
        if self.s2 >= self.s {
            return Err(ParamError::Inconsistent {
                name: "s2",
                reason: "the stem area S2 must be smaller than the piston area S",
            });
        }
        if self.u_min >= self.u_max {
            return Err(ParamError::Inconsistent {
                name: "u_min",
                reason: "u_min must be below u_max",
            });
        }
        if self.valve_mode == ValveMode::Flow && self.u_min >= 0.0 {
            return Err(ParamError::Inconsistent {
                name: "u_min",
                reason: "the flow-control valve needs u_min < 0 to vent the chamber (Table P: -10 V)",
            });
        }
        if self.x_u >= 1.0 {
            return Err(ParamError::Inconsistent {
                name: "x_u",
                reason: "the underlap x_u must be below 1 (full opening)",
            });
        }
        let d = self.derived();
        if d.p_s <= d.p_t {
            return Err(ParamError::Inconsistent {
                name: "p_hpu",
                reason: "the supply pressure p_s must exceed the return pressure p_T",
            });
        }
        if !(d.y_b > 0.0 && d.y_b < self.l_s) {
            return Err(ParamError::Inconsistent {
                name: "x_b",
                reason: "the region boundary y_b = y_off + x_b L_s must lie inside (0, L_s)",
            });
        }
        Ok(())
    }

    /// The derived constants N1–N3 (no validation).
    #[must_use]
    pub fn derived(&self) -> Derived {
        let p_sw = self.rho_sw * self.g * self.depth;
        let p_s = self.p_hpu + self.rho_f * self.g * self.depth - self.dp_sup;
        let p_t = if self.open_loop_hydraulics {
            p_sw + self.dp_check
        } else {
            self.rho_f * self.g * self.depth + self.dp_ret
        };
        let mu = self.rho_f * self.nu;
        let pi = core::f64::consts::PI;
        let r_lam = 128.0 * mu * self.l_p / (pi * self.d_p.powi(4));
        let area = pi * self.d_p * self.d_p / 4.0;
        let k_tur = self.rho_f / (2.0 * self.c_dg * self.c_dg * area * area);
        Derived {
            p_sw,
            p_s,
            p_t,
            mu,
            r_lam,
            k_tur,
            k_v: self.q_n / self.dp_n.sqrt(),
            c_c: 2.0 * self.zeta_c * (self.k_c * self.m).sqrt(),
            y_b: self.y_off + self.x_b * self.l_s,
            a_p: self.s - self.s1,
            a_2: self.s - self.s2,
        }
    }
}
