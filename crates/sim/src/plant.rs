//! Plant models: a piecewise-affine state-space plant, the electro-hydraulic actuator of the
//! paper built from its physical parameters, and the nonlinear subsea actuator of
//! `pwlctl-actuator` behind the sampled-plant interface ([`ActuatorSampled`]).
//!
//! ```text
//! x' = A_i x + b_i u + c_i,    x in S_i                (paper eq. (1), with an optional offset c_i)
//! ```

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// A piecewise-affine plant with `A_i`, `b_i`, `c_i` per region (dynamic sizes; the runner
/// converts it to fixed sizes). Regions are those of the scenario's partition.
#[derive(Debug, Clone, PartialEq)]
pub struct PwlPlant {
    /// `A_i` (n x n) per region.
    pub a: Vec<DMatrix<f64>>,
    /// `b_i` (n) per region.
    pub b: Vec<DVector<f64>>,
    /// `c_i` (n) per region (zero for a linear plant).
    pub c: Vec<DVector<f64>>,
}

/// A [`PwlPlant`] in fixed sizes for the solvers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedPlant<const N: usize, const L: usize> {
    /// `A_i`.
    pub a: [SMatrix<f64, N, N>; L],
    /// `b_i`.
    pub b: [SVector<f64, N>; L],
    /// `c_i`.
    pub c: [SVector<f64, N>; L],
}

impl<const N: usize, const L: usize> FixedPlant<N, L> {
    /// `x' = A_i x + b_i u + c_i` ([`PlantRegion::derivative`]).
    #[inline]
    pub fn derivative(&self, i: usize, x: &SVector<f64, N>, u: f64) -> SVector<f64, N> {
        self.region(i).derivative(x, u)
    }

    /// Region `i`'s `A_i`, `b_i`, `c_i`, copied: what a solver that keeps the region over a
    /// step looks up once for the step.
    #[inline]
    pub fn region(&self, i: usize) -> PlantRegion<N> {
        PlantRegion {
            a: self.a[i],
            b: self.b[i],
            c: self.c[i],
        }
    }
}

/// One region of a [`FixedPlant`]: `x' = A x + b u + c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantRegion<const N: usize> {
    /// `A`.
    pub a: SMatrix<f64, N, N>,
    /// `b`.
    pub b: SVector<f64, N>,
    /// `c`.
    pub c: SVector<f64, N>,
}

impl<const N: usize> PlantRegion<N> {
    /// `x' = A x + b u + c`, the bits of nalgebra's `a * x + b * u + c` (`((A x)_i + b_i u) +
    /// c_i`, `A x` in nalgebra's order, [`pwlctl_core::exact::mat_vec`]) on scalars: a joint
    /// RK4 step calls it in each of its four stages (issue 9).
    #[inline(always)]
    pub fn derivative(&self, x: &SVector<f64, N>, u: f64) -> SVector<f64, N> {
        let ax = pwlctl_core::exact::mat_vec(&self.a, &x.data.0[0]);
        let (b, c) = (&self.b.data.0[0], &self.c.data.0[0]);
        let mut d = [0.0; N];
        for (m, dm) in d.iter_mut().enumerate() {
            *dm = ax[m] + b[m] * u + c[m];
        }
        SVector::from(d)
    }
}

impl PwlPlant {
    /// Number of states.
    pub fn states(&self) -> usize {
        self.a.first().map_or(0, |a| a.nrows())
    }

    /// The plant in fixed sizes (`N` must equal [`Self::states`], at most `L` regions; the
    /// runner checks both).
    pub fn to_fixed<const N: usize, const L: usize>(&self) -> FixedPlant<N, L> {
        let mut p = FixedPlant {
            a: [SMatrix::zeros(); L],
            b: [SVector::zeros(); L],
            c: [SVector::zeros(); L],
        };
        for i in 0..self.a.len().min(L) {
            p.a[i] = SMatrix::from_fn(|r, c| self.a[i][(r, c)]);
            p.b[i] = SVector::from_fn(|r, _| self.b[i][r]);
            p.c[i] = SVector::from_fn(|r, _| self.c[i][r]);
        }
        p
    }
}

/// How the paper's actuator equations (40)-(45) are read. See `docs/reproduction.md`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Reading {
    /// The sign of eq. (43): resistance acts as a restoring force, `a21 = -(k + |gamma_i|)/m`,
    /// `a22 = -|gamma_i| c_v / m`; viscous term in SI units; `b2 = (S - S1) k_pv p_in / m` with
    /// the areas as printed (mm^2). The `eq43` preset.
    Eq43,
    /// Eq. (45) as printed: `a21 = -(k + gamma_i)/m`, `a22 = -gamma_i c_v / m`; viscous term in
    /// SI units; `b2` as in `eq43`. The `eq45` preset (open-loop unstable: `a21 > 0`).
    Eq45,
    /// Eq. (45) with every Table 2 number as printed (the viscous term in mm): `a22 ~ +3.6e4`,
    /// a violently unstable plant on which every controller of the paper diverges.
    Literal,
    /// Eq. (45) with every quantity converted to SI (k in N/m, areas in m^2): `a21 ~ -2.2e5`,
    /// `b2 = 8e-6`: a degenerate plant that the paper's gains cannot move.
    Si,
}

/// The actuator's physical parameters (paper Table 2) in the units the paper prints; in a
/// scenario file `[plant.parameters]`, each field defaulting to the paper's value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Hydraulic {
    /// Spring coefficient `k` (kN/m as printed; used as the number 221 in eq. (45)).
    pub k: f64,
    /// Resistance coefficient of each region `gamma_1`, `gamma_2` (as printed, no unit).
    pub gamma: [f64; 2],
    /// Piston mass `m` (kg).
    pub m: f64,
    /// Piston area `S` (mm^2).
    pub s: f64,
    /// Piston rod area `S1` (mm^2).
    pub s1: f64,
    /// Valve stem area `S2` (mm^2).
    pub s2: f64,
    /// Control fluid viscosity `mu` (mm^2/s).
    pub mu: f64,
    /// Guide hole length `l_p` (mm).
    pub l_p: f64,
    /// Guide hole inner diameter `d_p` (mm).
    pub d_p: f64,
    /// Proportional valve gain `k_pv` (the paper takes 1).
    pub k_pv: f64,
    /// Valve input pressure `p_in` (the paper takes 1).
    pub p_in: f64,
}

impl Default for Hydraulic {
    /// Table 2 of the paper, with `k_pv = p_in = 1` (Section 4.1).
    fn default() -> Self {
        Self {
            k: 221.0,
            gamma: [-229.0, -223.0],
            m: 1.0,
            s: 10.0,
            s1: 2.0,
            s2: 4.0,
            mu: 20.4,
            l_p: 40.0,
            d_p: 10.0,
            k_pv: 1.0,
            p_in: 1.0,
        }
    }
}

const MM: f64 = 1e-3;
const MM2: f64 = 1e-6;

impl Hydraulic {
    /// The viscous coefficient `c_v = 128 mu l_p / (pi d_p^4) (S - S2)(S - S1)` of eq. (43),
    /// per unit of `gamma`, in SI units (`mu` m^2/s, lengths m, areas m^2): about 1.596e-7 for
    /// Table 2.
    pub fn viscous_si(&self) -> f64 {
        128.0 * (self.mu * MM2) * (self.l_p * MM) / (std::f64::consts::PI * (self.d_p * MM).powi(4))
            * ((self.s - self.s2) * MM2)
            * ((self.s - self.s1) * MM2)
    }

    /// The same coefficient with every number as printed (mm): about 159.6 for Table 2.
    pub fn viscous_printed(&self) -> f64 {
        128.0 * self.mu * self.l_p / (std::f64::consts::PI * self.d_p.powi(4))
            * (self.s - self.s2)
            * (self.s - self.s1)
    }

    /// The two-region companion-form plant `A_i = [[0, 1], [a21_i, a22_i]]`, `b = [0, b2]` under
    /// `reading`.
    pub fn plant(&self, reading: Reading) -> PwlPlant {
        let mut a = Vec::new();
        let b2 = match reading {
            Reading::Si => (self.s - self.s1) * MM2 * self.k_pv * self.p_in / self.m,
            _ => (self.s - self.s1) * self.k_pv * self.p_in / self.m,
        };
        for g in self.gamma {
            let (a21, a22) = match reading {
                Reading::Eq43 => (
                    -(self.k + g.abs()) / self.m,
                    -g.abs() * self.viscous_si() / self.m,
                ),
                Reading::Eq45 => (-(self.k + g) / self.m, -g * self.viscous_si() / self.m),
                Reading::Literal => (-(self.k + g) / self.m, -g * self.viscous_printed() / self.m),
                Reading::Si => (
                    -(self.k * 1e3 + g) / self.m,
                    -g * self.viscous_si() / self.m,
                ),
            };
            a.push(DMatrix::from_row_slice(2, 2, &[0.0, 1.0, a21, a22]));
        }
        PwlPlant {
            b: vec![DVector::from_vec(vec![0.0, b2]); 2],
            c: vec![DVector::zeros(2); 2],
            a,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn presets_matrices() {
        // docs/specs/presets.md, "The two plant readings": eq43 a21 = -450, -444; a22 = -3.654491662654333e-05,
        // -3.558740789397014e-05; eq45 a21 = 8, 2 and a22 of opposite sign; b2 = 8.
        let h = Hydraulic::default();
        let p = h.plant(Reading::Eq43);
        assert_relative_eq!(p.a[0][(1, 0)], -450.0);
        assert_relative_eq!(p.a[1][(1, 0)], -444.0);
        assert_relative_eq!(p.a[0][(1, 1)], -3.654491662654333e-05, max_relative = 1e-14);
        assert_relative_eq!(p.a[1][(1, 1)], -3.558740789397014e-05, max_relative = 1e-14);
        assert_relative_eq!(p.b[0][1], 8.0);
        let p = h.plant(Reading::Eq45);
        assert_relative_eq!(p.a[0][(1, 0)], 8.0);
        assert_relative_eq!(p.a[1][(1, 0)], 2.0);
        assert_relative_eq!(p.a[0][(1, 1)], 3.654491662654333e-05, max_relative = 1e-14);
        // Literal reading: 229 * 128 * 20.4 * 40 / (pi 1e4) * 6 * 8 = 3.6545e4 (docs/specs/presets.md: ~3.6e4).
        let p = h.plant(Reading::Literal);
        assert_relative_eq!(p.a[0][(1, 1)], 3.654491662654333e4, max_relative = 1e-12);
        // SI reading: b2 = 8 mm^2 = 8e-6 m^2; a21 = -(221e3 - 229).
        let p = h.plant(Reading::Si);
        assert_relative_eq!(p.b[0][1], 8e-6);
        assert_relative_eq!(p.a[0][(1, 0)], -220_771.0);
    }
}

/// Why a plant's integration over a sample interval stopped the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlantStop {
    /// A state became non-finite or absurdly large (the closed loop diverged).
    Diverged,
    /// The measured state lies in no region of the partition.
    OutsidePartition,
    /// Too many events (end-stop contacts, region changes) in one interval.
    Chattering {
        /// Events located in the interval.
        events: usize,
    },
    /// The plant's own solver could not take a step (too stiff for its settings).
    StepSizeUnderflow,
    /// The plant's own solver exceeded its step budget.
    Budget,
}

/// A plant as the sampled-data loop sees it (zero-order hold on the controller's command).
///
/// It owns its physical state and discrete modes (regions, contact modes), maps its state to
/// the controller's scaled measurement `x` ([`Self::measure`], N15 for the subsea actuator) and
/// the controller's command to its input (saturation, trim: done inside [`Self::advance`]), and
/// may record signals of its own ([`Self::signal_names`]: physical states, contact mode, the
/// applied input) beside the controller's columns of the trace. Implemented by [`PwlSampled`]
/// (the PWL and hydraulic readings) and by the nonlinear subsea actuator.
pub trait SampledPlant {
    /// Number of measured states (the controller's `n`).
    fn states(&self) -> usize;
    /// The measurement the controller sees now (length [`Self::states`]).
    fn measure(&self) -> &[f64];
    /// Names of the plant's own signals (empty for a PWL plant).
    fn signal_names(&self) -> &'static [&'static str] {
        &[]
    }
    /// The plant's own signals now (as many as [`Self::signal_names`]).
    fn signals(&self) -> &[f64] {
        &[]
    }
    /// The plant's own signals now, for the sample whose command is `u` (the controller's
    /// output about to be held over the next interval): written to `out` (at least
    /// [`MAX_PLANT_SIGNALS`] long), returns how many. The default copies [`Self::signals`]; a
    /// plant that records its applied input (the subsea actuator's `u_volts`) fills it in here.
    fn signals_for(&self, u: f64, out: &mut [f64]) -> usize {
        let _ = u;
        let s = self.signals();
        let k = s.len().min(out.len());
        out[..k].copy_from_slice(&s[..k]);
        k
    }
    /// The constant between the plant's input and the controller's command: the plant applies
    /// `input_offset() + u` (the trim `u_trim` of N16 for the subsea actuator, 0 otherwise).
    /// An open-loop command in the plant's own units is sent as `command - input_offset()`.
    fn input_offset(&self) -> f64 {
        0.0
    }
    /// Advances the plant over `dt` seconds with the controller's command `u` held.
    ///
    /// # Errors
    /// [`PlantStop`] when the run cannot go on.
    fn advance(&mut self, u: f64, dt: f64) -> Result<(), PlantStop>;
    /// Events located during the last [`Self::advance`] (time, text), for the run's report.
    fn events(&self) -> &[(f64, &'static str)] {
        &[]
    }
}

/// A [`FixedPlant`] in the sampled loop: its region chosen at each sample and held over the
/// interval, integrated by `substeps` RK4 steps (the `sampled` solver's semantics).
#[derive(Debug, Clone)]
pub struct PwlSampled<const N: usize, const L: usize, const H: usize> {
    /// The plant.
    pub plant: FixedPlant<N, L>,
    /// Its regions.
    pub partition: pwlctl_core::region::Partition<f64, N, L, H>,
    /// Its state.
    pub x: SVector<f64, N>,
    /// RK4 steps per sample (`>= 1`).
    pub substeps: usize,
}

/// The most plant signals a trace records per sample.
pub const MAX_PLANT_SIGNALS: usize = 16;

/// States beyond this magnitude count as diverged.
pub const BLOWUP: f64 = 1e150;

impl<const N: usize, const L: usize, const H: usize> SampledPlant for PwlSampled<N, L, H> {
    fn states(&self) -> usize {
        N
    }

    fn measure(&self) -> &[f64] {
        self.x.as_slice()
    }

    fn advance(&mut self, u: f64, dt: f64) -> Result<(), PlantStop> {
        let ip = self
            .partition
            .classify(&self.x)
            .ok_or(PlantStop::OutsidePartition)?;
        let m = self.substeps.max(1);
        let h = dt / m as f64;
        let g = |x: &SVector<f64, N>| self.plant.derivative(ip, x, u);
        let mut x = self.x;
        for _ in 0..m {
            let k1 = g(&x);
            let k2 = g(&(x + k1 * (h / 2.0)));
            let k3 = g(&(x + k2 * (h / 2.0)));
            let k4 = g(&(x + k3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        self.x = x;
        if x.iter().all(|v| v.is_finite() && v.abs() < BLOWUP) {
            Ok(())
        } else {
            Err(PlantStop::Diverged)
        }
    }
}

/// The plant of a scenario.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantModel {
    /// Matrices per region (`matrices`, or `hydraulic` under a reading).
    Pwl(PwlPlant),
    /// The nonlinear subsea actuator (`subsea_actuator`).
    Actuator(Box<ActuatorSettings>),
}

/// Where a subsea-actuator run starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ActuatorStart {
    /// At rest at the equilibrium (L1-L3) of the scaled position `x1`.
    Rest {
        /// Scaled position `x1 = (y - y_off)/L_s`.
        x1: f64,
    },
    /// At a physical state `[y, v, p, xv]` (SI), in the initial mode of §2.6.
    State([f64; 4]),
}

/// A `subsea_actuator` plant, resolved: the model (Table P validated), its adapter (N15-N16,
/// with `u_trim = u0(y_off)`), the start and the integrator's options.
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorSettings {
    /// The model.
    pub model: pwlctl_actuator::Model,
    /// The scaled interface N15-N16.
    pub adapter: pwlctl_actuator::Adapter,
    /// The start.
    pub start: ActuatorStart,
    /// The equilibrium command of the start position when starting at rest \[V\].
    pub u_rest: Option<f64>,
    /// Options of the Radau IIA(5) integrator.
    pub solver: pwlctl_actuator::SolverOptions,
}

impl ActuatorSettings {
    /// The sampled plant at its start.
    ///
    /// # Errors
    /// The actuator's error text when the start equilibrium does not exist or the solver
    /// options are out of range.
    pub fn sampled(&self) -> Result<ActuatorSampled, String> {
        let plant = match self.start {
            ActuatorStart::Rest { x1 } => {
                pwlctl_actuator::Plant::at_rest(self.model.clone(), self.solver.clone(), x1)
                    .map_err(|e| e.to_string())?
                    .0
            }
            ActuatorStart::State(z) => pwlctl_actuator::Plant::new(
                self.model.clone(),
                self.solver.clone(),
                nalgebra::Vector4::from(z),
                0.0,
            )
            .map_err(|e| e.to_string())?,
        };
        Ok(ActuatorSampled::new(plant, self.adapter))
    }
}

/// Names of the subsea actuator's own trace columns (SI; `contact_mode` -1, 0, +1; `u_volts`
/// the command held over the interval that starts at the sample, after saturation).
pub const ACTUATOR_SIGNALS: [&str; 6] = ["y", "v", "p", "xv", "contact_mode", "u_volts"];

/// The name of an actuator event in reports.
pub fn event_name(kind: pwlctl_actuator::EventKind) -> &'static str {
    use pwlctl_actuator::EventKind as K;
    match kind {
        K::CloseImpact => "close_impact",
        K::CloseSeparation => "close_separation",
        K::OpenImpact => "open_impact",
        K::OpenSeparation => "open_separation",
        K::RegionUp => "region_up",
        K::RegionDown => "region_down",
    }
}

/// The nonlinear subsea actuator as a [`SampledPlant`]: the controller's command `u_c` becomes
/// `u = u_trim + u_c` volts (N16), saturated by the model, held over the interval while the
/// Radau IIA(5) integrator (restarted at every sample, events located) advances the plant; the
/// measurement is the scaled `(x1, x2)` of N15.
#[derive(Debug, Clone)]
pub struct ActuatorSampled {
    plant: pwlctl_actuator::Plant,
    adapter: pwlctl_actuator::Adapter,
    x: [f64; 2],
    signals: [f64; 6],
    events: Vec<(f64, &'static str)>,
}

impl ActuatorSampled {
    /// Wraps a plant with its adapter.
    pub fn new(plant: pwlctl_actuator::Plant, adapter: pwlctl_actuator::Adapter) -> Self {
        let mut s = Self {
            plant,
            adapter,
            x: [0.0; 2],
            signals: [0.0; 6],
            events: Vec::new(),
        };
        s.refresh();
        s
    }

    fn refresh(&mut self) {
        let z = *self.plant.state();
        self.x = self.adapter.scaled(&z);
        self.signals = [
            z[0],
            z[1],
            z[2],
            z[3],
            f64::from(self.plant.mode().contact.code()),
            f64::NAN,
        ];
    }

    /// The wrapped plant.
    pub fn plant(&self) -> &pwlctl_actuator::Plant {
        &self.plant
    }
}

impl SampledPlant for ActuatorSampled {
    fn states(&self) -> usize {
        2
    }

    fn measure(&self) -> &[f64] {
        &self.x
    }

    fn signal_names(&self) -> &'static [&'static str] {
        &ACTUATOR_SIGNALS
    }

    fn signals(&self) -> &[f64] {
        &self.signals
    }

    fn signals_for(&self, u: f64, out: &mut [f64]) -> usize {
        let k = self.signals.len().min(out.len());
        out[..k].copy_from_slice(&self.signals[..k]);
        if k == self.signals.len() {
            out[5] = self.plant.model().saturate(self.adapter.volts(u));
        }
        k
    }

    fn input_offset(&self) -> f64 {
        self.adapter.u_trim
    }

    fn advance(&mut self, u: f64, dt: f64) -> Result<(), PlantStop> {
        use pwlctl_actuator::Status;
        self.events.clear();
        let volts = self.adapter.volts(u);
        let out = self
            .plant
            .step(volts, dt)
            .map_err(|_| PlantStop::Diverged)?;
        self.events
            .extend(out.events.iter().map(|e| (e.t, event_name(e.kind))));
        self.refresh();
        let finite = self.plant.state().iter().all(|v| v.is_finite());
        match out.status {
            _ if !finite => Err(PlantStop::Diverged),
            Status::Ok => Ok(()),
            Status::Chattering => Err(PlantStop::Chattering {
                events: out.events.len(),
            }),
            Status::StepSizeUnderflow => Err(PlantStop::StepSizeUnderflow),
            Status::BudgetExhausted => Err(PlantStop::Budget),
        }
    }

    fn events(&self) -> &[(f64, &'static str)] {
        &self.events
    }
}
