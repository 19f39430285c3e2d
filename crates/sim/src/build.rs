//! From a resolved [`Scenario`] to the core's controllers, once per run.
//!
//! The runtime state dimension `n` is dispatched to a monomorphised `N` (1 to
//! [`MAX_STATES`]) with capacities of [`MAX_REGIONS`] regions and [`MAX_HALFSPACES`]
//! half-spaces per region, so the simulator runs exactly the firmware's code. The scalar type is
//! generic (`f64` for the workbench, `f32` to compare with a firmware build). The core's own
//! validation runs here (`try_new`) and its errors come back as key paths.
//!
//! [`sampled_controller`] gives a controller behind a dimension-free interface
//! ([`SampledController`]: `step(r, &[x], dt)`), for what drives a controller from outside the
//! simulator's own loops: processor-in-the-loop, an FMU, Python.

use nalgebra::{RowSVector, SMatrix, SVector};
use pwlctl_core::block::{Method, Sampled};
use pwlctl_core::limits::CommandLimits;
use pwlctl_core::mrac::{Mrac, MracSpec};
use pwlctl_core::pid::{Pid, PidGains, PidSpec};
use pwlctl_core::refmodel::ReferenceModel;
use pwlctl_core::region::{Partition, Region};
use pwlctl_core::switch::{Criterion, Rls, Switch, SwitchSpec};
use pwlctl_core::{ConfigError, Real, Stage, StepError};

use crate::scenario::error::config_key;
use crate::scenario::{
    ControllerKind, MAX_HALFSPACES, MAX_REGIONS, MAX_STATES, MracSettings, PidSettings, Scenario,
    ScenarioError,
};

/// Region capacity of every controller the simulator builds.
pub const L: usize = MAX_REGIONS;
/// Half-space capacity per region.
pub const H: usize = MAX_HALFSPACES;

/// Calls `$f::<N>($args)` for the runtime dimension `$n` (1 to [`MAX_STATES`]).
#[macro_export]
#[doc(hidden)]
macro_rules! dispatch_n {
    ($n:expr, $f:ident $(::<$($g:ty),*>)? ( $($a:expr),* )) => {
        match $n {
            1 => $f::<$($($g,)*)? 1>($($a),*),
            2 => $f::<$($($g,)*)? 2>($($a),*),
            3 => $f::<$($($g,)*)? 3>($($a),*),
            4 => $f::<$($($g,)*)? 4>($($a),*),
            5 => $f::<$($($g,)*)? 5>($($a),*),
            6 => $f::<$($($g,)*)? 6>($($a),*),
            7 => $f::<$($($g,)*)? 7>($($a),*),
            8 => $f::<$($($g,)*)? 8>($($a),*),
            n => Err($crate::build::dimension_error(n)),
        }
    };
}
pub use dispatch_n;

#[doc(hidden)]
pub fn dimension_error(n: usize) -> ScenarioError {
    ScenarioError {
        file: String::new(),
        key: "reference_model.region[0].a".into(),
        reason: format!("the state dimension must be 1 to {MAX_STATES}, found {n}"),
    }
}

fn t<T: Real>(v: f64) -> T {
    nalgebra::convert::<f64, T>(v)
}

fn row<T: Real, const N: usize>(v: &[f64]) -> RowSVector<T, N> {
    RowSVector::from_fn(|_, j| t(v.get(j).copied().unwrap_or(0.0)))
}

fn err(sc: &Scenario, e: ConfigError) -> ScenarioError {
    sc.error(config_key(&e), e.to_string())
}

/// The partition of the scenario's regions.
///
/// # Errors
/// A [`ScenarioError`] naming `regions` for a partition the core refuses.
pub fn partition<T: Real, const N: usize>(
    sc: &Scenario,
) -> Result<Partition<T, N, L, H>, ScenarioError> {
    partition_in::<T, N, L, H>(sc)
}

/// [`partition`] with capacities `L` regions and `H` half-spaces (at least the scenario's).
///
/// # Errors
/// A [`ScenarioError`] naming `regions` for a partition the core refuses or that does not fit.
pub fn partition_in<T: Real, const N: usize, const L: usize, const H: usize>(
    sc: &Scenario,
) -> Result<Partition<T, N, L, H>, ScenarioError> {
    if sc.l > L || sc.regions.iter().any(|r| r.len() > H) {
        return Err(sc.error(
            "regions",
            format!("does not fit a controller of {L} regions of {H} half-spaces"),
        ));
    }
    let mut regions = [Region::whole(); L];
    for (i, hs) in sc.regions.iter().enumerate() {
        let mut r = Region::whole();
        for (rowv, rhs) in hs {
            r = r
                .with(row::<T, N>(rowv), t(*rhs))
                .map_err(|e| sc.error(format!("regions.region[{i}]"), e.to_string()))?;
        }
        regions[i] = r;
    }
    Partition::try_new(regions, sc.l).map_err(|e| err(sc, e))
}

/// The reference model (validated: every `A_mi` Hurwitz).
///
/// # Errors
/// A [`ScenarioError`] naming the region's `a` or `b`.
pub fn reference_model<T: Real, const N: usize>(
    sc: &Scenario,
) -> Result<ReferenceModel<T, N, L, H>, ScenarioError> {
    reference_model_in::<T, N, L, H>(sc)
}

/// [`reference_model`] with capacities `L` and `H`.
///
/// # Errors
/// As [`reference_model`].
pub fn reference_model_in<T: Real, const N: usize, const L: usize, const H: usize>(
    sc: &Scenario,
) -> Result<ReferenceModel<T, N, L, H>, ScenarioError> {
    let rm = &sc.reference_model;
    let mut a = [SMatrix::<T, N, N>::zeros(); L];
    let mut b = [SVector::<T, N>::zeros(); L];
    for i in 0..sc.l {
        a[i] = SMatrix::from_fn(|r, c| t(rm.a[i][(r, c)]));
        b[i] = SVector::from_fn(|r, _| t(rm.b[i][r]));
    }
    ReferenceModel::try_new(partition_in(sc)?, a, b, rm.source)
        .and_then(|m| m.with_hysteresis(t(sc.hysteresis)))
        .map_err(|e| err(sc, e))
}

/// The core's PID settings (not yet validated: the controller's `try_new` does that).
pub fn pid_spec<T: Real, const N: usize, const L: usize>(p: &PidSettings) -> PidSpec<T, N, L> {
    let mut gains = [PidGains::pi(RowSVector::zeros(), RowSVector::zeros()); L];
    for (g, r) in gains.iter_mut().zip(&p.region) {
        *g = PidGains::pid(row(&r.kp), row(&r.ki), row(&r.kd));
    }
    let mut spec = PidSpec::new(gains);
    spec.derivative_filter = t(p.derivative_filter);
    spec.u_min = t(p.u_min);
    spec.u_max = t(p.u_max);
    spec.integrator = p.integrator;
    spec.anti_windup = match p.anti_windup {
        pwlctl_core::pid::AntiWindup::None => pwlctl_core::pid::AntiWindup::None,
        pwlctl_core::pid::AntiWindup::Clamping => pwlctl_core::pid::AntiWindup::Clamping,
        pwlctl_core::pid::AntiWindup::BackCalculation { tracking_time } => {
            pwlctl_core::pid::AntiWindup::BackCalculation {
                tracking_time: t(tracking_time),
            }
        }
    };
    spec
}

/// The core's MRAC settings (not yet validated).
pub fn mrac_spec<T: Real, const N: usize, const L: usize>(m: &MracSettings) -> MracSpec<T, N, L> {
    let mut spec = MracSpec::new([SMatrix::<T, N, N>::identity(); L]);
    for (i, r) in m.region.iter().enumerate().take(L) {
        spec.p[i] = SMatrix::from_fn(|a, b| t(r.p[(a, b)]));
        spec.gamma_f[i] = t(r.gamma_f);
        spec.gamma_k[i] = t(r.gamma_k);
        spec.f0[i] = row(&r.f0);
        spec.k0[i] = t(r.k0);
    }
    if let Some([lo, hi]) = m.bounds {
        spec = spec.with_bounds(t(lo), t(hi));
    }
    spec.sigma = t(m.sigma);
    spec.dead_zone = t(m.dead_zone);
    spec.sharing = m.sharing;
    spec.limits = limits(&m.limits);
    spec
}

/// Command limits in `T`.
fn limits<T: Real>(l: &CommandLimits<f64>) -> CommandLimits<T> {
    CommandLimits {
        u_min: t(l.u_min),
        u_max: t(l.u_max),
        rate_limit: t(l.rate_limit),
        protect_adaptation: l.protect_adaptation,
    }
}

/// The switch settings in `T`.
pub fn switch_spec<T: Real>(s: &SwitchSpec<f64>) -> SwitchSpec<T> {
    let criterion = match s.criterion {
        Criterion::Paper {
            eps,
            pinv_zero,
            singular_guard,
        } => Criterion::Paper {
            eps: t(eps),
            pinv_zero,
            singular_guard: t(singular_guard),
        },
        Criterion::Residual {
            eps_u,
            eps_rel,
            u_floor,
        } => Criterion::Residual {
            eps_u: eps_u.map(t),
            eps_rel: t(eps_rel),
            u_floor: t(u_floor),
        },
        Criterion::Identifier {
            eps_id,
            lambda,
            gamma,
            b_min,
            a0,
            b0,
            rls,
        } => Criterion::Identifier {
            eps_id: t(eps_id),
            lambda: t(lambda),
            gamma: t(gamma),
            b_min: t(b_min),
            a0: t(a0),
            b0: t(b0),
            rls: rls.map(|r| Rls {
                forgetting: t(r.forgetting),
                p0: t(r.p0),
                p_max: t(r.p_max),
            }),
        },
    };
    SwitchSpec {
        criterion,
        latch: s.latch,
        mrac_init: s.mrac_init,
        adapt_in_pid: s.adapt_in_pid,
        t_min: t(s.t_min),
        t_hold: t(s.t_hold),
        t_blend: t(s.t_blend),
        t_max: t(s.t_max),
        limits: limits(&s.limits),
    }
}

/// A controller built from a scenario, with capacities of `L` regions and `H` half-spaces
/// (by default the simulator's largest, [`MAX_REGIONS`] and [`MAX_HALFSPACES`]).
#[derive(Debug, Clone)]
pub enum Controller<
    T: Real,
    const N: usize,
    const L: usize = MAX_REGIONS,
    const H: usize = MAX_HALFSPACES,
> {
    /// PID only.
    Pid(Pid<T, N, L, H>),
    /// MRAC only.
    Mrac(Mrac<T, N, L, H>),
    /// The PID/MRAC switch controller.
    Switch(Switch<T, N, L, H>),
}

/// Builds controller `kind` of the scenario in `T` with `N` states (`N` must be the scenario's
/// `n`).
///
/// # Errors
/// A [`ScenarioError`] naming the missing section or the key the core refused.
pub fn controller<T: Real, const N: usize>(
    sc: &Scenario,
    kind: ControllerKind,
) -> Result<Controller<T, N>, ScenarioError> {
    controller_in::<T, N, L, H>(sc, kind)
}

/// [`controller`] with capacities `L` regions and `H` half-spaces: the simulator builds the
/// common small shapes (two regions split by one half-space) at their real size, so a step pays
/// for 2 regions and 1 half-space, not 8 and 8.
///
/// # Errors
/// As [`controller`], and a partition that does not fit the capacities.
pub fn controller_in<T: Real, const N: usize, const L: usize, const H: usize>(
    sc: &Scenario,
    kind: ControllerKind,
) -> Result<Controller<T, N, L, H>, ScenarioError> {
    sc.require(kind)?;
    if sc.n != N {
        return Err(dimension_error(sc.n));
    }
    let rm = reference_model_in::<T, N, L, H>(sc)?;
    let c = &sc.controller;
    let (pid, mrac) = (c.pid.as_ref(), c.mrac.as_ref());
    Ok(match (kind, pid, mrac) {
        (ControllerKind::Pid, Some(p), _) => {
            Controller::Pid(Pid::try_new(rm, pid_spec(p)).map_err(|e| err(sc, e))?)
        }
        (ControllerKind::Mrac, _, Some(m)) => {
            Controller::Mrac(Mrac::try_new(rm, mrac_spec(m)).map_err(|e| err(sc, e))?)
        }
        (ControllerKind::Switch, Some(p), Some(m)) => Controller::Switch(
            Switch::try_new(rm, pid_spec(p), mrac_spec(m), switch_spec(&c.switch))
                .map_err(|e| err(sc, e))?,
        ),
        // `require` above has refused a missing section.
        _ => return Err(sc.error("controller", "missing section")),
    })
}

/// Validates controller `kind` of the scenario by building it (in `f64`).
///
/// # Errors
/// A [`ScenarioError`] naming the offending key.
pub fn validate(sc: &Scenario, kind: ControllerKind) -> Result<(), ScenarioError> {
    fn go<const N: usize>(sc: &Scenario, kind: ControllerKind) -> Result<(), ScenarioError> {
        controller::<f64, N>(sc, kind).map(|_| ())
    }
    dispatch_n!(sc.n, go(sc, kind))
}

/// What one step of a [`SampledController`] returns: the control and what the controller
/// knows (its diagnostics), in fixed-size arrays so that nothing is allocated per step; the
/// first [`Self::n`] entries of each vector are used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput<T> {
    /// Number of states.
    pub n: usize,
    /// The control to apply (plant input units).
    pub u: T,
    /// The PID output after its limits.
    pub u_pid: T,
    /// The MRAC output `F x + K r` (0 for a PID).
    pub u_mrac: T,
    /// Plant region (1-based).
    pub region: usize,
    /// Reference-model region (1-based).
    pub ref_region: usize,
    /// Stage of the plant's region.
    pub stage: Stage,
    /// Whether the plant's region handed over from PID to MRAC at this sample.
    pub handover: bool,
    /// The value of the hand-over test, where it was evaluated.
    pub criterion: Option<T>,
    /// The MRAC weight of the blend actually applied (0 in the PID stage, 1 for MRAC).
    pub blend: T,
    /// Reference-model state at the sample.
    pub xm: [T; MAX_STATES],
    /// Tracking error `x_m - x`.
    pub e: [T; MAX_STATES],
    /// `(F, K)` of the plant region's parameter set, if the controller has them.
    pub params: Option<([T; MAX_STATES], T)>,
    /// The paper test's estimated state, where evaluated.
    pub x_hat: Option<[T; MAX_STATES]>,
    /// The identifier's `(a_hat, b_hat, xn_hat)` for the plant's region, where it runs.
    pub ident: Option<([T; MAX_STATES], T, T)>,
}

fn arr<T: Real>(v: &[T]) -> [T; MAX_STATES] {
    let mut a = [T::zero(); MAX_STATES];
    for (d, s) in a.iter_mut().zip(v) {
        *d = *s;
    }
    a
}

impl<T: Real> ControlOutput<T> {
    /// The output of the core's controller.
    pub fn from_core<const N: usize>(o: &pwlctl_core::Output<T, N>) -> Self {
        Self {
            n: N,
            u: o.u,
            u_pid: o.u_pid_sat,
            u_mrac: o.u_mrac,
            region: o.region + 1,
            ref_region: o.ref_region + 1,
            stage: o.stage,
            handover: o.handover,
            criterion: o.criterion,
            blend: o.blend,
            xm: arr(o.xm.as_slice()),
            e: arr(o.e.as_slice()),
            params: o.params.as_ref().map(|(f, k)| (arr(f.as_slice()), *k)),
            x_hat: o.x_hat.as_ref().map(|v| arr(v.as_slice())),
            ident: o
                .ident
                .as_ref()
                .map(|i| (arr(i.a.as_slice()), i.b, i.xn_hat)),
        }
    }
}

/// Why a [`SampledController`] refused a step (its state is then unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ControlError {
    /// The measurement has the wrong number of states.
    #[error("expected {expected} measured states, found {found}")]
    Dimension {
        /// States of the controller.
        expected: usize,
        /// Length of the measurement given.
        found: usize,
    },
    /// The controller refused the sample.
    #[error("{0}")]
    Step(#[from] StepError),
}

/// A controller stepped from outside the simulator's loops, whatever its dimension: the
/// firmware form (`Sampled::step`) behind slices.
pub trait SampledController<T>: Send {
    /// Number of measured states.
    fn states(&self) -> usize;
    /// One sample: `u` for `(r, x)` now, then the controller state advanced over `dt` (s).
    ///
    /// # Errors
    /// [`ControlError`]; the state is unchanged on error.
    fn step(&mut self, r: T, x: &[T], dt: T) -> Result<ControlOutput<T>, ControlError>;
    /// Back to the initial state.
    fn reset(&mut self);
}

struct Stepped<T: Real, const N: usize, B: pwlctl_core::block::Block<T, N>>(Sampled<T, N, B>);

impl<T, const N: usize, B> SampledController<T> for Stepped<T, N, B>
where
    T: Real + Send,
    B: pwlctl_core::block::Block<T, N> + Send,
    B::Cont: Send,
    B::Disc: Send,
{
    fn states(&self) -> usize {
        N
    }

    fn step(&mut self, r: T, x: &[T], dt: T) -> Result<ControlOutput<T>, ControlError> {
        if x.len() != N {
            return Err(ControlError::Dimension {
                expected: N,
                found: x.len(),
            });
        }
        let xs = SVector::<T, N>::from_fn(|i, _| x[i]);
        let o = self.0.step(r, &xs, dt)?;
        Ok(ControlOutput::from_core(&o))
    }

    fn reset(&mut self) {
        self.0.reset();
    }
}

/// Controller `kind` of the scenario in `T`, in its sampled-data form with `method`, behind the
/// dimension-free [`SampledController`].
///
/// # Errors
/// As [`controller`].
pub fn sampled_controller<T: Real + Send>(
    sc: &Scenario,
    kind: ControllerKind,
    method: Method,
) -> Result<Box<dyn SampledController<T>>, ScenarioError> {
    fn go<T: Real + Send, const N: usize>(
        sc: &Scenario,
        kind: ControllerKind,
        method: Method,
    ) -> Result<Box<dyn SampledController<T>>, ScenarioError> {
        Ok(match controller::<T, N>(sc, kind)? {
            Controller::Pid(c) => Box::new(Stepped(Sampled::new(c, method))),
            Controller::Mrac(c) => Box::new(Stepped(Sampled::new(c, method))),
            Controller::Switch(c) => Box::new(Stepped(Sampled::new(c, method))),
        })
    }
    dispatch_n!(sc.n, go::<T>(sc, kind, method))
}

/// The `open_loop` controller: no feedback, the plant's input is `base + command(t_k)` held over
/// each interval. It reports no reference model, tracking error or PID/MRAC outputs: those
/// trace columns are NaN; `region` is the partition's region of the measured state.
#[derive(Debug, Clone)]
pub struct OpenLoop {
    command: crate::signal::Signal,
    base: f64,
    offset: f64,
    n: usize,
    regions: Vec<Vec<(Vec<f64>, f64)>>,
    k: usize,
}

impl OpenLoop {
    /// The scenario's `[controller.open_loop]` for a plant whose input is `offset + u`
    /// ([`crate::plant::SampledPlant::input_offset`]): the controller outputs
    /// `base + command(t) - offset`, so that the plant applies `base + command(t)`.
    ///
    /// # Errors
    /// A [`ScenarioError`] naming `controller.open_loop` when the section is missing.
    pub fn new(sc: &Scenario, offset: f64) -> Result<Self, ScenarioError> {
        sc.require(ControllerKind::OpenLoop)?;
        let o = sc
            .controller
            .open_loop
            .as_ref()
            .ok_or_else(|| sc.error("controller.open_loop", "missing section"))?;
        Ok(Self {
            command: o.command.clone(),
            base: o.base,
            offset,
            n: sc.n,
            regions: sc.regions.clone(),
            k: 0,
        })
    }

    fn region_of(&self, x: &[f64]) -> usize {
        self.regions
            .iter()
            .position(|hs| {
                hs.iter()
                    .all(|(row, rhs)| row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>() <= *rhs)
            })
            .map_or(0, |i| i + 1)
    }
}

impl SampledController<f64> for OpenLoop {
    fn states(&self) -> usize {
        self.n
    }

    fn step(&mut self, _r: f64, x: &[f64], dt: f64) -> Result<ControlOutput<f64>, ControlError> {
        if x.len() != self.n {
            return Err(ControlError::Dimension {
                expected: self.n,
                found: x.len(),
            });
        }
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(ControlError::Step(StepError::BadTimeStep));
        }
        if let Some(index) = x.iter().position(|v| !v.is_finite()) {
            return Err(ControlError::Step(StepError::NonFiniteState { index }));
        }
        let t = self.k as f64 * dt;
        self.k += 1;
        let nan = [f64::NAN; MAX_STATES];
        let region = self.region_of(x);
        Ok(ControlOutput {
            n: self.n,
            u: self.base + self.command.value(t) - self.offset,
            u_pid: f64::NAN,
            u_mrac: f64::NAN,
            region,
            ref_region: region,
            stage: Stage::Pid,
            handover: false,
            criterion: None,
            blend: 0.0,
            xm: nan,
            e: nan,
            params: None,
            x_hat: None,
            ident: None,
        })
    }

    fn reset(&mut self) {
        self.k = 0;
    }
}

/// The `pid` controller in the sampled discretisation `rk4_euler_pid`: at each sample the
/// core's discrete logic and output as in [`Sampled::step`], then its reference model advanced
/// by RK4 (`x`, `r` held) and its integrator (and derivative filter) by forward Euler on the
/// sampled error, `z_(k+1) = z_k + dt e_k` (the anti-windup rule applied at the sample).
#[derive(Debug, Clone)]
pub struct EulerPid<const N: usize> {
    block: Pid<f64, N, L, H>,
    cont: pwlctl_core::pid::PidState<f64, N, L>,
    disc: <Pid<f64, N, L, H> as pwlctl_core::block::Block<f64, N>>::Disc,
    prev_dt: f64,
}

impl<const N: usize> EulerPid<N> {
    /// The controller at its initial state.
    pub fn new(block: Pid<f64, N, L, H>) -> Self {
        use pwlctl_core::block::Block;
        let (cont, disc) = block.initial();
        Self {
            block,
            cont,
            disc,
            prev_dt: 0.0,
        }
    }
}

impl<const N: usize> SampledController<f64> for EulerPid<N> {
    fn states(&self) -> usize {
        N
    }

    fn step(&mut self, r: f64, x: &[f64], dt: f64) -> Result<ControlOutput<f64>, ControlError> {
        use pwlctl_core::block::{Block, Continuous};
        if x.len() != N {
            return Err(ControlError::Dimension {
                expected: N,
                found: x.len(),
            });
        }
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(ControlError::Step(StepError::BadTimeStep));
        }
        let xs = SVector::<f64, N>::from_column_slice(x);
        let (mut cont, mut disc) = (self.cont, self.disc);
        self.block
            .sample(&mut cont, &mut disc, self.prev_dt, r, &xs)?;
        let ev = self.block.eval(&cont, &disc, r, &xs);
        let out = self.block.output(&cont, &disc, r, &xs, &ev);
        let f = |c: &pwlctl_core::pid::PidState<f64, N, L>| {
            self.block.derivative(c, &disc, r, &xs, &ev)
        };
        let k1 = f(&cont);
        let mut s = cont;
        s.axpy(0.5 * dt, &k1);
        let k2 = f(&s);
        let mut s = cont;
        s.axpy(0.5 * dt, &k2);
        let k3 = f(&s);
        let mut s = cont;
        s.axpy(dt, &k3);
        let k4 = f(&s);
        let mut next = cont;
        next.axpy(dt / 6.0, &k1);
        next.axpy(dt / 3.0, &k2);
        next.axpy(dt / 3.0, &k3);
        next.axpy(dt / 6.0, &k4);
        // The PID law's own states by forward Euler on the rates at the sample.
        next.pid = cont.pid;
        next.pid.axpy(dt, &k1.pid);
        self.block.constrain(&mut next);
        self.cont = next;
        self.disc = disc;
        self.prev_dt = dt;
        Ok(ControlOutput::from_core(&out))
    }

    fn reset(&mut self) {
        use pwlctl_core::block::Block;
        let (cont, disc) = self.block.initial();
        self.cont = cont;
        self.disc = disc;
        self.prev_dt = 0.0;
    }
}
