//! The hybrid model: state, discrete state, right-hand side N4–N14 with its analytic Jacobian,
//! the event functions of §2.6 and the scaled adapter N15–N16.

use nalgebra::{Matrix4, Vector4};
use serde::{Deserialize, Serialize};

use crate::error::ParamError;
use crate::params::{Derived, Parameters, ValveMode};

/// Continuous state `z = (y, v, p, xv)`: position \[m\], velocity \[m/s\], opening-chamber gauge
/// pressure \[Pa\], spool opening \[-\].
pub type State = Vector4<f64>;

/// Index of `y` in [`State`].
pub const Y: usize = 0;
/// Index of `v` in [`State`].
pub const V: usize = 1;
/// Index of `p` in [`State`].
pub const P: usize = 2;
/// Index of `xv` in [`State`].
pub const XV: usize = 3;

/// Contact mode `c` of §2.6.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Contact {
    /// `c = -1`: in contact with the closed stop at `y = 0`.
    Closed,
    /// `c = 0`: free.
    Free,
    /// `c = +1`: in contact with the open stop at `y = L_s`.
    Open,
}

impl Contact {
    /// The specification's integer code (-1, 0, +1).
    #[must_use]
    pub fn code(self) -> i8 {
        match self {
            Self::Closed => -1,
            Self::Free => 0,
            Self::Open => 1,
        }
    }
}

/// Resistance region `ρ` of the sharp law (used only when `w = 0`, §2.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Region {
    /// `ρ = 1`: `y <= y_b`, stiffness `γ1`.
    One,
    /// `ρ = 2`: `y > y_b`, stiffness `γ2`.
    Two,
}

/// Discrete state: the contact mode and the sharp-law region (§2.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Discrete {
    /// Contact mode.
    pub contact: Contact,
    /// Region of the sharp resistance law; ignored by the right-hand side when `w > 0`.
    pub region: Region,
}

/// What an event did (§2.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EventKind {
    /// `y` falling through 0 in FREE mode: contact with the closed stop.
    CloseImpact,
    /// `y` rising through 0 in CLOSED mode: separation from the closed stop.
    CloseSeparation,
    /// `y - L_s` rising through 0 in FREE mode: contact with the open stop.
    OpenImpact,
    /// `y - L_s` falling through 0 in OPEN mode: separation from the open stop.
    OpenSeparation,
    /// `y - y_b` rising through 0 with `w = 0`: region 1 to 2.
    RegionUp,
    /// `y - y_b` falling through 0 with `w = 0`: region 2 to 1.
    RegionDown,
}

/// An event function that is active in a discrete state, with its direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guard {
    /// What happens when it fires.
    pub kind: EventKind,
    /// `+1`: fires on a rising zero crossing, `-1`: on a falling one.
    pub direction: i8,
}

impl EventKind {
    /// The discrete state after this event, starting from `d`.
    #[must_use]
    pub fn apply(self, d: Discrete) -> Discrete {
        match self {
            Self::CloseImpact => Discrete {
                contact: Contact::Closed,
                ..d
            },
            Self::OpenImpact => Discrete {
                contact: Contact::Open,
                ..d
            },
            Self::CloseSeparation | Self::OpenSeparation => Discrete {
                contact: Contact::Free,
                ..d
            },
            Self::RegionUp => Discrete {
                region: Region::Two,
                ..d
            },
            Self::RegionDown => Discrete {
                region: Region::One,
                ..d
            },
        }
    }
}

/// Smooth opening ramp `r(s) = (s + sqrt(s² + ε²))/2` (N12) and its slope.
fn ramp(s: f64, eps: f64) -> (f64, f64) {
    let q = (s * s + eps * eps).sqrt();
    (0.5 * (s + q), 0.5 * (1.0 + s / q))
}

/// Regularised square-root law `φ(Δp) = Δp/(Δp² + p_cr²)^¼` (N12) and its slope
/// `φ' = (Δp²/2 + p_cr²)/(Δp² + p_cr²)^(5/4)`.
fn phi(dp: f64, p_cr: f64) -> (f64, f64) {
    let q = dp * dp + p_cr * p_cr;
    let q4 = q.sqrt().sqrt();
    (dp / q4, (0.5 * dp * dp + p_cr * p_cr) / (q * q4))
}

/// Logistic `σ(s) = 1/(1 + e^-s)` written through tanh so that it never overflows.
fn sigma(s: f64) -> f64 {
    0.5 * (1.0 + (0.5 * s).tanh())
}

/// The validated model: parameters plus derived constants.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    par: Parameters,
    der: Derived,
}

/// Breakdown of the forces and flows at one state (for diagnostics, energy checks and tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Forces {
    /// Hydraulic force N5 \[N\] (includes the guide-hole loss).
    pub f_hyd: f64,
    /// Spring force `k (L0 + y)` \[N\].
    pub f_spring: f64,
    /// Resistance `f(y)` N8 \[N\].
    pub f_res: f64,
    /// Seal friction N7 \[N\].
    pub f_fr: f64,
    /// End-stop force N9 \[N\].
    pub f_stop: f64,
    /// Guide-hole flow `Q_g = A_2 v` \[m³/s\] (N6).
    pub q_g: f64,
    /// Guide-hole pressure drop `Δp_g` \[Pa\] (N6).
    pub dp_g: f64,
    /// Valve flow into the chamber `Q_v` \[m³/s\] (N12).
    pub q_v: f64,
    /// Commanded spool position `x_c` \[-\] (N10/N11).
    pub x_c: f64,
    /// Pressure reference `p_ref` \[Pa\] (N10). The flow-mode valve has none: NaN there.
    pub p_ref: f64,
}

impl Model {
    /// Validates the parameters and builds the model.
    ///
    /// # Errors
    /// The first bad parameter, by name.
    pub fn new(par: Parameters) -> Result<Self, ParamError> {
        par.validate()?;
        let der = par.derived();
        Ok(Self { par, der })
    }

    /// The parameters.
    #[must_use]
    pub fn parameters(&self) -> &Parameters {
        &self.par
    }

    /// The derived constants N1–N3.
    #[must_use]
    pub fn derived(&self) -> &Derived {
        &self.der
    }

    /// A copy with the Coulomb friction set to `f_c` (e.g. 0 for the linearisation of §4.1).
    #[must_use]
    pub fn with_coulomb(&self, f_c: f64) -> Self {
        let mut par = self.par.clone();
        par.f_c = f_c.max(0.0);
        Self { par, der: self.der }
    }

    /// Command saturation `u_s = clamp(u, u_min, u_max)` (§2.4).
    #[must_use]
    pub fn saturate(&self, u: f64) -> f64 {
        u.clamp(self.par.u_min, self.par.u_max)
    }

    /// Initial discrete state rule of §2.6: `c = -1` if `y0 <= 0`, `+1` if `y0 >= L_s`, else 0;
    /// `ρ = 1` if `y0 <= y_b`, else 2.
    #[must_use]
    pub fn initial_mode(&self, y0: f64) -> Discrete {
        let contact = if y0 <= 0.0 {
            Contact::Closed
        } else if y0 >= self.par.l_s {
            Contact::Open
        } else {
            Contact::Free
        };
        let region = if y0 <= self.der.y_b {
            Region::One
        } else {
            Region::Two
        };
        Discrete { contact, region }
    }

    /// Resistance stiffness `γ(y)` and its slope `γ'(y)` (N8). With `w = 0` the sharp law is
    /// selected by the discrete region and the slope is 0.
    #[must_use]
    pub fn gamma(&self, y: f64, region: Region) -> (f64, f64) {
        let (g1, g2, w) = (self.par.gamma1, self.par.gamma2, self.par.w);
        if w > 0.0 {
            let s = sigma((y - self.der.y_b) / w);
            (g1 + (g2 - g1) * s, (g2 - g1) * s * (1.0 - s) / w)
        } else {
            match region {
                Region::One => (g1, 0.0),
                Region::Two => (g2, 0.0),
            }
        }
    }

    /// End-stop force N9 and its partial derivatives `(F, ∂F/∂y, ∂F/∂v)`.
    fn stop(&self, y: f64, v: f64, contact: Contact) -> (f64, f64, f64) {
        let (kc, cc) = (self.par.k_c, self.der.c_c);
        match contact {
            Contact::Free => (0.0, 0.0, 0.0),
            Contact::Closed => {
                let f = -kc * y - cc * v;
                if f > 0.0 {
                    (f, -kc, -cc)
                } else {
                    (0.0, 0.0, 0.0)
                }
            }
            Contact::Open => {
                let f = -kc * (y - self.par.l_s) - cc * v;
                if f < 0.0 {
                    (f, -kc, -cc)
                } else {
                    (0.0, 0.0, 0.0)
                }
            }
        }
    }

    /// Commanded spool position `x_c` (N10/N11) and its derivatives `(x_c, ∂x_c/∂p, ∂x_c/∂u)`.
    /// `∂x_c/∂u` is the slope of the unsaturated law for `u_min <= u <= u_max` and 0 outside.
    fn spool_command(&self, p: f64, u: f64) -> (f64, f64, f64) {
        let us = self.saturate(u);
        let inside = u >= self.par.u_min && u <= self.par.u_max;
        match self.par.valve_mode {
            ValveMode::Pressure => {
                let p_ref = self.der.p_t + self.par.p_nom * us / self.par.u_max;
                let xc = (self.par.g_p * (p_ref - p) / self.par.p_nom).tanh();
                let sl = (1.0 - xc * xc) * self.par.g_p;
                let dxu = if inside { sl / self.par.u_max } else { 0.0 };
                (xc, -sl / self.par.p_nom, dxu)
            }
            ValveMode::Flow => {
                let dxu = if inside { 1.0 / self.par.u_max } else { 0.0 };
                (us / self.par.u_max, 0.0, dxu)
            }
        }
    }

    /// Valve flow `Q_v` (N12) and its derivatives `(Q_v, ∂Q_v/∂p, ∂Q_v/∂xv)`.
    #[must_use]
    pub fn valve_flow(&self, p: f64, xv: f64) -> (f64, f64, f64) {
        let (xu, eps, pcr) = (self.par.x_u, self.par.eps_r, self.par.p_cr);
        let (ra, dra) = ramp(xv + xu, eps);
        let (rb, drb) = ramp(xu - xv, eps);
        let (fa, dfa) = phi(self.der.p_s - p, pcr);
        let (fb, dfb) = phi(p - self.der.p_t, pcr);
        let kv = self.der.k_v;
        (
            kv * (ra * fa - rb * fb),
            kv * (-ra * dfa - rb * dfb),
            kv * (dra * fa + drb * fb),
        )
    }

    /// Forces and flows at a state (N5–N12).
    #[must_use]
    pub fn forces(&self, z: &State, u: f64, d: Discrete) -> Forces {
        let (y, v, p, xv) = (z[Y], z[V], z[P], z[XV]);
        let (par, der) = (&self.par, &self.der);
        let q_g = der.a_2 * v;
        let dp_g = der.r_lam * q_g + der.k_tur * q_g * q_g.abs();
        let f_hyd = p * der.a_p + der.p_sw * par.s1
            - (der.p_sw + dp_g) * der.a_2
            - (der.p_sw + par.p_bore_rel) * par.s2;
        let (gam, _) = self.gamma(y, d.region);
        let f_fr = par.f_c * (v / par.v_c).tanh() + par.b_v * v;
        let (f_stop, _, _) = self.stop(y, v, d.contact);
        let (q_v, _, _) = self.valve_flow(p, xv);
        let (x_c, _, _) = self.spool_command(p, u);
        let p_ref = match par.valve_mode {
            ValveMode::Pressure => der.p_t + par.p_nom * self.saturate(u) / par.u_max,
            ValveMode::Flow => f64::NAN,
        };
        Forces {
            f_hyd,
            f_spring: par.k * (par.l0 + y),
            f_res: gam * y,
            f_fr,
            f_stop,
            q_g,
            dp_g,
            q_v,
            x_c,
            p_ref,
        }
    }

    /// Right-hand side `dz/dt` of N4–N14 in the discrete state `d` with command `u` \[V\].
    #[must_use]
    pub fn rhs(&self, z: &State, u: f64, d: Discrete) -> State {
        self.eval(z, u, d, false).0
    }

    /// Right-hand side with its analytic Jacobians `∂f/∂z` (4×4) and `∂f/∂u` (4).
    #[must_use]
    pub fn rhs_jac(&self, z: &State, u: f64, d: Discrete) -> (State, Matrix4<f64>, State) {
        self.eval(z, u, d, true)
    }

    fn eval(&self, z: &State, u: f64, d: Discrete, want_jac: bool) -> (State, Matrix4<f64>, State) {
        let (y, v, p, xv) = (z[Y], z[V], z[P], z[XV]);
        let (par, der) = (&self.par, &self.der);
        // Mechanics N4-N9.
        let q_g = der.a_2 * v;
        let dp_g = der.r_lam * q_g + der.k_tur * q_g * q_g.abs();
        let f_hyd = p * der.a_p + der.p_sw * par.s1
            - (der.p_sw + dp_g) * der.a_2
            - (der.p_sw + par.p_bore_rel) * par.s2;
        let (gam, dgam) = self.gamma(y, d.region);
        let th = (v / par.v_c).tanh();
        let f_fr = par.f_c * th + par.b_v * v;
        let (f_stop, dstop_y, dstop_v) = self.stop(y, v, d.contact);
        let acc = (f_hyd - par.k * (par.l0 + y) - gam * y - f_fr + f_stop) / par.m;
        // Valve N10-N13.
        let (xc, dxc_p, dxc_u) = self.spool_command(p, u);
        let e = (xc - xv) / (par.tau_v * par.r_v);
        let te = e.tanh();
        let dxv = par.r_v * te;
        let (q_v, dq_p, dq_xv) = self.valve_flow(p, xv);
        // Chamber N14.
        let vol = par.v0 + der.a_p * y;
        let net = q_v - der.a_p * v - par.c_l * (p - der.p_sw);
        let dp = par.beta / vol * net;
        let f = State::new(v, acc, dp, dxv);
        if !want_jac {
            return (f, Matrix4::zeros(), State::zeros());
        }
        let mut j = Matrix4::zeros();
        j[(Y, V)] = 1.0;
        let ddpg_dv = der.a_2 * (der.r_lam + 2.0 * der.k_tur * q_g.abs());
        let dfhyd_dv = -der.a_2 * ddpg_dv;
        let dffr_dv = par.f_c * (1.0 - th * th) / par.v_c + par.b_v;
        j[(V, Y)] = (-par.k - gam - y * dgam + dstop_y) / par.m;
        j[(V, V)] = (dfhyd_dv - dffr_dv + dstop_v) / par.m;
        j[(V, P)] = der.a_p / par.m;
        j[(P, Y)] = -par.beta * der.a_p / (vol * vol) * net;
        j[(P, V)] = -par.beta * der.a_p / vol;
        j[(P, P)] = par.beta / vol * (dq_p - par.c_l);
        j[(P, XV)] = par.beta / vol * dq_xv;
        let sech2 = (1.0 - te * te) / par.tau_v;
        j[(XV, P)] = sech2 * dxc_p;
        j[(XV, XV)] = -sech2;
        let b = State::new(0.0, 0.0, 0.0, sech2 * dxc_u);
        (f, j, b)
    }

    /// The event functions active in the discrete state `d`, with their directions (§2.6).
    #[must_use]
    pub fn guards(&self, d: Discrete) -> Vec<Guard> {
        let mut g = Vec::with_capacity(2);
        match d.contact {
            Contact::Free => {
                g.push(Guard {
                    kind: EventKind::CloseImpact,
                    direction: -1,
                });
                g.push(Guard {
                    kind: EventKind::OpenImpact,
                    direction: 1,
                });
            }
            Contact::Closed => g.push(Guard {
                kind: EventKind::CloseSeparation,
                direction: 1,
            }),
            Contact::Open => g.push(Guard {
                kind: EventKind::OpenSeparation,
                direction: -1,
            }),
        }
        if self.par.w <= 0.0 {
            match d.region {
                Region::One => g.push(Guard {
                    kind: EventKind::RegionUp,
                    direction: 1,
                }),
                Region::Two => g.push(Guard {
                    kind: EventKind::RegionDown,
                    direction: -1,
                }),
            }
        }
        g
    }

    /// Value of the event function of `kind` at state `z` (§2.6): `y`, `y - L_s` or `y - y_b` \[m\].
    #[must_use]
    pub fn event_value(&self, kind: EventKind, z: &State) -> f64 {
        match kind {
            EventKind::CloseImpact | EventKind::CloseSeparation => z[Y],
            EventKind::OpenImpact | EventKind::OpenSeparation => z[Y] - self.par.l_s,
            EventKind::RegionUp | EventKind::RegionDown => z[Y] - self.der.y_b,
        }
    }

    /// The scaled adapter N15: `(x1, x2) = ((y - y_off)/L_s, v/L_s)`.
    #[must_use]
    pub fn scaled(&self, z: &State) -> [f64; 2] {
        [(z[Y] - self.par.y_off) / self.par.l_s, z[V] / self.par.l_s]
    }

    /// Physical position of a scaled `x1` (inverse of N15): `y = y_off + L_s x1` \[m\].
    #[must_use]
    pub fn position_of(&self, x1: f64) -> f64 {
        self.par.y_off + self.par.l_s * x1
    }

    /// Mechanical energy of §5.4 (1): `½ m v² + k (L0 y + y²/2) + ∫₀^y γ(s) s ds` \[J\].
    /// The resistance integral is composite Simpson on 1024 sub-intervals for the blend and
    /// closed-form for the sharp law (`w = 0`, where the region follows `y`).
    #[must_use]
    pub fn mechanical_energy(&self, z: &State) -> f64 {
        let (y, v) = (z[Y], z[V]);
        let par = &self.par;
        let kin = 0.5 * par.m * v * v;
        let spring = par.k * (par.l0 * y + 0.5 * y * y);
        let res = if par.w > 0.0 {
            let panels = 512;
            crate::quad::integrate(|s| self.gamma(s, Region::One).0 * s, 0.0, y, panels)
        } else {
            // sharp law: γ1 below y_b, γ2 above (closed form).
            let yb = self.der.y_b;
            let lo = y.min(yb);
            let mut e = 0.5 * par.gamma1 * lo * lo;
            if y > yb {
                e += 0.5 * par.gamma2 * (y * y - yb * yb);
            }
            e
        };
        kin + spring + res
    }
}
