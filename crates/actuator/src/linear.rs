//! Equilibrium (L1–L3) and linearisation (§4): the full 4-state Jacobian at an equilibrium
//! with `F_c = 0`, the scaling of §4.1 step 3, the two-state reductions R2 (residualisation)
//! and D2 (dominant poles) in the form of the paper's eq. (45), with PWA offsets, DC gains and
//! the ideal MRAC matching gains of the paper's condition (8).

use nalgebra::{Complex, Matrix2, Matrix4, Vector2, Vector4};

use crate::error::LinearError;
use crate::model::{Contact, Discrete, Model, Region, State};
use crate::params::ValveMode;

/// An equilibrium at rest (`v = 0`) at position `y0` (§4.1 step 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Equilibrium {
    /// Position \[m\].
    pub y0: f64,
    /// Holding pressure p0 \[Pa\] (L1).
    pub p0: f64,
    /// Spool opening xv0 \[-\] that balances the seal leakage (L2).
    pub xv0: f64,
    /// Equilibrium command u0 \[V\] (L3).
    pub u0: f64,
    /// The discrete state at the equilibrium (FREE inside the stroke; region by `y0 <= y_b`).
    pub mode: Discrete,
}

impl Equilibrium {
    /// The state `(y0, 0, p0, xv0)`.
    #[must_use]
    pub fn state(&self) -> State {
        State::new(self.y0, 0.0, self.p0, self.xv0)
    }
}

/// Scalar root of a continuous `f` on `[a, b]` with `f(a) f(b) <= 0`, by the Illinois variant
/// of regula falsi with a bisection fallback, to `|b - a| <= tol`. `None` without a sign change.
pub(crate) fn bracketed_root(f: impl Fn(f64) -> f64, a: f64, b: f64, tol: f64) -> Option<f64> {
    let (mut a, mut b) = (a, b);
    let (mut fa, mut fb) = (f(a), f(b));
    if !(fa.is_finite() && fb.is_finite()) || fa * fb > 0.0 {
        return None;
    }
    if fa == 0.0 {
        return Some(a);
    }
    if fb == 0.0 {
        return Some(b);
    }
    let mut side = 0i8;
    for it in 0..300 {
        if (b - a).abs() <= tol {
            break;
        }
        let mut c = (a * fb - b * fa) / (fb - fa);
        // every fourth iteration, or when the secant leaves the bracket, bisect
        if it % 4 == 3 || !(c > a.min(b) && c < a.max(b)) {
            c = 0.5 * (a + b);
        }
        let fc = f(c);
        if !fc.is_finite() {
            return None;
        }
        if fc == 0.0 {
            return Some(c);
        }
        if fc * fb < 0.0 {
            a = b;
            fa = fb;
            b = c;
            fb = fc;
            side = 0;
        } else {
            b = c;
            fb = fc;
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        }
    }
    Some(if fa.abs() < fb.abs() { a } else { b })
}

/// The equilibrium at `y0` by L1–L3: `p0` explicitly, `xv0` by a bracketed root search on
/// `[-1, 1]`, `u0` explicitly. The region of the sharp law (w = 0) is 1 for `y0 <= y_b`.
///
/// # Errors
/// `y0` outside `[0, L_s]`; `p0` not inside `(p_T, p_s)`; no spool root; `u0` outside
/// `[u_min, u_max]`.
pub fn equilibrium(model: &Model, y0: f64) -> Result<Equilibrium, LinearError> {
    let (par, der) = (model.parameters(), model.derived());
    if !(y0.is_finite() && (0.0..=par.l_s).contains(&y0)) {
        return Err(LinearError::PositionOutOfStroke { y0, l_s: par.l_s });
    }
    let region = if y0 <= der.y_b {
        Region::One
    } else {
        Region::Two
    };
    let (gam, _) = model.gamma(y0, region);
    // L1
    let p0 = (par.k * (par.l0 + y0) + gam * y0 - der.p_sw * par.s1
        + der.p_sw * der.a_2
        + (der.p_sw + par.p_bore_rel) * par.s2)
        / der.a_p;
    if !(p0 > der.p_t && p0 < der.p_s) {
        return Err(LinearError::PressureUnreachable {
            y0,
            p0,
            p_t: der.p_t,
            p_s: der.p_s,
        });
    }
    // L2
    let leak = par.c_l * (p0 - der.p_sw);
    let xv0 = bracketed_root(|x| model.valve_flow(p0, x).0 - leak, -1.0, 1.0, 1e-15)
        .ok_or(LinearError::NoSpoolRoot { y0 })?;
    // L3
    let u0 = match par.valve_mode {
        ValveMode::Pressure => {
            if xv0.abs() >= 1.0 {
                return Err(LinearError::NoSpoolRoot { y0 });
            }
            par.u_max * (p0 + par.p_nom * xv0.atanh() / par.g_p - der.p_t) / par.p_nom
        }
        ValveMode::Flow => par.u_max * xv0,
    };
    if !(u0 >= par.u_min && u0 <= par.u_max) {
        return Err(LinearError::CommandOutOfRange {
            y0,
            u0,
            u_min: par.u_min,
            u_max: par.u_max,
        });
    }
    Ok(Equilibrium {
        y0,
        p0,
        xv0,
        u0,
        mode: Discrete {
            contact: Contact::Free,
            region,
        },
    })
}

/// The trim command `u_trim = u0(y_off)` of N16.
///
/// # Errors
/// As [`equilibrium`].
pub fn u_trim(model: &Model) -> Result<f64, LinearError> {
    Ok(equilibrium(model, model.parameters().y_off)?.u0)
}

/// The scaled plant adapter of §2.7 (N15–N16): physical state to the controllers' `(x1, x2)`
/// and controller output `u_c` to volts, `u = u_trim + u_c` with `u_trim = u0(y_off)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adapter {
    /// Origin of `x1` \[m\].
    pub y_off: f64,
    /// Stroke, the unit of `x1` \[m\].
    pub l_s: f64,
    /// Trim command `u0(y_off)` \[V\].
    pub u_trim: f64,
}

impl Adapter {
    /// The adapter of a model, with `u_trim` from its equilibrium at `y_off`.
    ///
    /// # Errors
    /// As [`equilibrium`] at `y_off`.
    pub fn new(model: &Model) -> Result<Self, LinearError> {
        let par = model.parameters();
        Ok(Self {
            y_off: par.y_off,
            l_s: par.l_s,
            u_trim: u_trim(model)?,
        })
    }

    /// N15: `(x1, x2) = ((y - y_off)/L_s, v/L_s)`.
    #[must_use]
    pub fn scaled(&self, z: &State) -> [f64; 2] {
        [(z[0] - self.y_off) / self.l_s, z[1] / self.l_s]
    }

    /// N16: `u = u_trim + u_c` \[V\] (saturation is applied by the model).
    #[must_use]
    pub fn volts(&self, u_c: f64) -> f64 {
        self.u_trim + u_c
    }

    /// Inverse of N16: `u_c = u - u_trim`.
    #[must_use]
    pub fn u_c(&self, u: f64) -> f64 {
        u - self.u_trim
    }
}

/// The scaling `T = diag(1/L_s, 1/L_s, 1e-6, 1)` of §4.1 step 3: `z̃ = (x1, x2, p/1 MPa, xv)`.
#[must_use]
pub fn scaling(model: &Model) -> Matrix4<f64> {
    let l = model.parameters().l_s;
    Matrix4::from_diagonal(&Vector4::new(1.0 / l, 1.0 / l, 1e-6, 1.0))
}

/// The 4-state linearisation at an equilibrium (§4.1 step 2), in physical and scaled units.
#[derive(Debug, Clone, PartialEq)]
pub struct Linearisation {
    /// The equilibrium (computed with the model's own `F_c`, which does not enter L1–L3).
    pub eq: Equilibrium,
    /// `A = ∂f/∂z` (physical units), FREE mode, `F_c = 0`.
    pub a: Matrix4<f64>,
    /// `B = ∂f/∂u` (physical units, per volt).
    pub b: Vector4<f64>,
    /// `Ã = T A T⁻¹`.
    pub a_scaled: Matrix4<f64>,
    /// `b̃ = T B`.
    pub b_scaled: Vector4<f64>,
    /// `x1` of the operating point, `(y0 - y_off)/L_s`.
    pub x1_op: f64,
}

/// Linearises at position `y0` (§4.1): equilibrium, then the analytic Jacobians with
/// `F_c = 0` in FREE mode, then the scaling.
///
/// # Errors
/// As [`equilibrium`].
pub fn linearise(model: &Model, y0: f64) -> Result<Linearisation, LinearError> {
    let eq = equilibrium(model, y0)?;
    let m0 = model.with_coulomb(0.0);
    let (_, a, b) = m0.rhs_jac(&eq.state(), eq.u0, eq.mode);
    let t = scaling(model);
    let tinv = Matrix4::from_diagonal(&t.diagonal().map(|x| 1.0 / x));
    let par = model.parameters();
    Ok(Linearisation {
        eq,
        a,
        b,
        a_scaled: t * a * tinv,
        b_scaled: t * b,
        x1_op: (y0 - par.y_off) / par.l_s,
    })
}

/// The fastest eigenvalue of the §4 linearisation at the trim position `y_off`
/// (−36.2 ± 1421.7j s⁻¹ for Table P): what a simulator names when it refuses the paper's
/// joint fixed-step RK4 semantics for this plant (§5.2; RK4 needs `h |λ| < 2.78`).
///
/// # Errors
/// As [`equilibrium`].
pub fn fastest_eigenvalue(model: &Model) -> Result<Complex<f64>, LinearError> {
    Ok(linearise(model, model.parameters().y_off)?.fastest_eigenvalue())
}

/// Linearises at the scaled position `x1` (N15), e.g. 0 for region 1 and 0.25 for region 2.
///
/// # Errors
/// As [`equilibrium`].
pub fn linearise_at_x1(model: &Model, x1: f64) -> Result<Linearisation, LinearError> {
    linearise(model, model.position_of(x1))
}

/// Which two-state reduction (§4.1 step 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reduction {
    /// R2: residualisation (singular perturbation) of `p` and `xv`.
    Residualised,
    /// D2: the two eigenvalues of smallest modulus with the exact DC gain.
    Dominant,
}

/// A two-state model in the paper's form (45), scaled units:
/// `x' = [[0, 1], [a21, a22]] x + [0, b2] u_c + [0, c2]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reduced {
    /// `a21` \[1/s²\].
    pub a21: f64,
    /// `a22` \[1/s\].
    pub a22: f64,
    /// `b2` \[1/(V s²)\].
    pub b2: f64,
    /// PWA offset `c2 = -(A x_op)_2 - b2 (u0 - u_trim)` \[1/s²\]; 0 at the trim by construction.
    pub c2: f64,
    /// Poles of `[[0, 1], [a21, a22]]`.
    pub poles: [Complex<f64>; 2],
    /// DC gain of `x1` per volt, `-b2/a21`.
    pub dc_gain: f64,
}

impl Reduced {
    /// The matrix `[[0, 1], [a21, a22]]`.
    #[must_use]
    pub fn a(&self) -> Matrix2<f64> {
        Matrix2::new(0.0, 1.0, self.a21, self.a22)
    }

    /// The input vector `[0, b2]`.
    #[must_use]
    pub fn b(&self) -> Vector2<f64> {
        Vector2::new(0.0, self.b2)
    }

    /// Ideal MRAC gains of the matching condition (8) for a reference model with second row
    /// `a_m_row = [a_m21, a_m22]` and input entry `b_m2`: `F0 = (A_m,row2 - A_row2)/b2`,
    /// `K0 = b_m2/b2`.
    ///
    /// # Errors
    /// [`LinearError::Reference`] for a non-finite reference entry; [`LinearError::Singular`]
    /// if `b2 = 0`.
    pub fn matching_gains(
        &self,
        a_m_row: [f64; 2],
        b_m2: f64,
    ) -> Result<([f64; 2], f64), LinearError> {
        if !a_m_row.iter().all(|x| x.is_finite()) {
            return Err(LinearError::Reference { what: "a_m" });
        }
        if !b_m2.is_finite() {
            return Err(LinearError::Reference { what: "b_m" });
        }
        if self.b2.abs() < f64::MIN_POSITIVE {
            return Err(LinearError::Singular {
                what: "matching gains (b2 = 0)",
            });
        }
        Ok((
            [
                (a_m_row[0] - self.a21) / self.b2,
                (a_m_row[1] - self.a22) / self.b2,
            ],
            b_m2 / self.b2,
        ))
    }
}

fn poles_of(a21: f64, a22: f64) -> [Complex<f64>; 2] {
    // s² - a22 s - a21 = 0
    let disc = a22 * a22 + 4.0 * a21;
    if disc >= 0.0 {
        let r = disc.sqrt();
        [
            Complex::new(0.5 * (a22 - r), 0.0),
            Complex::new(0.5 * (a22 + r), 0.0),
        ]
    } else {
        let i = (-disc).sqrt();
        [
            Complex::new(0.5 * a22, -0.5 * i),
            Complex::new(0.5 * a22, 0.5 * i),
        ]
    }
}

impl Linearisation {
    /// Eigenvalues of the (scaled, hence also physical) Jacobian, sorted by modulus.
    #[must_use]
    pub fn eigenvalues(&self) -> [Complex<f64>; 4] {
        let ev = self.a_scaled.complex_eigenvalues();
        let mut v = [ev[0], ev[1], ev[2], ev[3]];
        v.sort_by(|x, y| x.norm().total_cmp(&y.norm()));
        v
    }

    /// The eigenvalue of largest modulus \[1/s\]: the time scale that rules out explicit
    /// fixed-step integration (the paper's joint RK4) for this plant (§5.1–5.2).
    #[must_use]
    pub fn fastest_eigenvalue(&self) -> Complex<f64> {
        self.eigenvalues()[3]
    }

    /// Exact DC gain of `x1` per volt, `G(0) = [-Ã⁻¹ b̃]_1`.
    ///
    /// # Errors
    /// [`LinearError::Singular`] if `Ã` is singular.
    pub fn dc_gain(&self) -> Result<f64, LinearError> {
        let inv = self.a_scaled.try_inverse().ok_or(LinearError::Singular {
            what: "DC gain (A)",
        })?;
        Ok(-(inv * self.b_scaled)[0])
    }

    /// The reduction `kind` with the PWA offset relative to `u_trim` (N16).
    ///
    /// # Errors
    /// A singular `A22` (R2) or `Ã` (D2), or a dominant pair that is not real or conjugate.
    pub fn reduce(&self, kind: Reduction, u_trim: f64) -> Result<Reduced, LinearError> {
        let a = &self.a_scaled;
        let b = &self.b_scaled;
        let (a21, a22, b2) = match kind {
            Reduction::Residualised => {
                let a11 = a.fixed_view::<2, 2>(0, 0).into_owned();
                let a12 = a.fixed_view::<2, 2>(0, 2).into_owned();
                let a21m = a.fixed_view::<2, 2>(2, 0).into_owned();
                let a22m = a.fixed_view::<2, 2>(2, 2).into_owned();
                let inv = a22m
                    .try_inverse()
                    .ok_or(LinearError::Singular { what: "R2 (A22)" })?;
                let ar = a11 - a12 * inv * a21m;
                let b1 = Vector2::new(b[0], b[1]);
                let bb2 = Vector2::new(b[2], b[3]);
                let br = b1 - a12 * inv * bb2;
                (ar[(1, 0)], ar[(1, 1)], br[1])
            }
            Reduction::Dominant => {
                let ev = self.eigenvalues();
                let (l1, l2) = (ev[0], ev[1]);
                let prod = l1 * l2;
                let sum = l1 + l2;
                let scale = l1.norm().max(l2.norm()).max(1.0);
                if prod.im.abs() > 1e-9 * scale * scale || sum.im.abs() > 1e-9 * scale {
                    return Err(LinearError::DominantPair);
                }
                let a21 = -prod.re;
                let g0 = self.dc_gain()?;
                (a21, sum.re, -a21 * g0)
            }
        };
        let c2 = -(a21 * self.x1_op) - b2 * (self.eq.u0 - u_trim);
        Ok(Reduced {
            a21,
            a22,
            b2,
            c2,
            poles: poles_of(a21, a22),
            dc_gain: -b2 / a21,
        })
    }
}
