//! Builds the core's controllers from a [`Scenario`] and runs them, dispatching the runtime
//! state dimension `n` to a monomorphised `N` (1 to [`MAX_STATES`]) with capacities of
//! [`MAX_REGIONS`] regions and [`MAX_HALFSPACES`] half-spaces per region: one implementation of
//! each controller serves firmware and simulator.

use nalgebra::{RowSVector, SMatrix, SVector};
use pwlctl_core::block::Method;
use pwlctl_core::mrac::{Mrac, MracSpec, ParamSharing};
use pwlctl_core::pid::{AntiWindup, IntegratorPolicy, Pid, PidGains, PidSpec};
use pwlctl_core::refmodel::{RefRegionSource, ReferenceModel};
use pwlctl_core::region::{Partition, Region};
use pwlctl_core::switch::{Criterion, Latch, MracInit, Rls, Switch, SwitchSpec};
use pwlctl_core::{ConfigError, Param};

use crate::plant::FixedPlant;
use crate::scenario::{
    AntiWindupName, ControllerKind, CriterionName, EstimatorName, IntegratorName, LatchName,
    MAX_HALFSPACES, MAX_REGIONS, MAX_STATES, MethodName, MracInitName, RefSource, Scenario,
    ScenarioError, SharingName, SolverName,
};
use crate::solver::{RunResult, RunSpec, Solver, run as run_solver};

const L: usize = MAX_REGIONS;
const H: usize = MAX_HALFSPACES;

/// Calls `$f::<N>($args)` for the runtime dimension `$n`.
macro_rules! dispatch {
    ($n:expr, $f:ident ( $($a:expr),* )) => {
        match $n {
            1 => $f::<1>($($a),*),
            2 => $f::<2>($($a),*),
            3 => $f::<3>($($a),*),
            4 => $f::<4>($($a),*),
            5 => $f::<5>($($a),*),
            6 => $f::<6>($($a),*),
            7 => $f::<7>($($a),*),
            8 => $f::<8>($($a),*),
            n => unreachable_dim(n),
        }
    };
}

fn unreachable_dim<T>(n: usize) -> Result<T, ScenarioError> {
    Err(ScenarioError {
        file: String::new(),
        key: "reference_model.region[0].a".into(),
        reason: format!("the state dimension must be 1 to {MAX_STATES}, found {n}"),
    })
}

/// Validates the settings of controller `kind` by building it.
///
/// # Errors
/// A [`ScenarioError`] naming the offending key.
pub fn validate(sc: &Scenario, kind: ControllerKind) -> Result<(), ScenarioError> {
    sc.require(kind)?;
    dispatch!(sc.n, validate_n(sc, kind))
}

/// Runs controller `kind` on the scenario.
///
/// # Errors
/// A [`ScenarioError`] when the scenario lacks the sections `kind` needs or its settings are
/// invalid. A run that diverges is not an error: see [`RunResult::status`].
pub fn run(sc: &Scenario, kind: ControllerKind) -> Result<RunResult, ScenarioError> {
    sc.require(kind)?;
    dispatch!(sc.n, run_n(sc, kind))
}

fn validate_n<const N: usize>(sc: &Scenario, kind: ControllerKind) -> Result<(), ScenarioError> {
    build::<N>(sc, kind).map(|_| ())
}

enum Built<const N: usize> {
    Pid(Pid<f64, N, L, H>),
    Mrac(Mrac<f64, N, L, H>),
    Switch(Switch<f64, N, L, H>),
}

fn run_n<const N: usize>(sc: &Scenario, kind: ControllerKind) -> Result<RunResult, ScenarioError> {
    let built = build::<N>(sc, kind)?;
    let sim = &sc.raw.simulation;
    let spec = RunSpec {
        plant: sc.plant.to_fixed::<N, L>(),
        partition: partition::<N>(sc)?,
        signal: &sc.signal,
        x0: SVector::from_fn(|i, _| sc.x0[i]),
        dt: sim.dt,
        steps: sc.steps,
        solver: match sim.solver {
            SolverName::JointRk4 => Solver::JointRk4,
            SolverName::Sampled => Solver::Sampled {
                method: match sim.method() {
                    MethodName::Euler => Method::Euler,
                    MethodName::Rk4 => Method::Rk4,
                },
                substeps: sim.substeps(),
            },
            SolverName::Adaptive => Solver::Adaptive {
                rtol: sim.rtol(),
                atol: sim.atol(),
            },
        },
    };
    let _: &FixedPlant<N, L> = &spec.plant;
    Ok(match &built {
        Built::Pid(c) => run_solver(c, &spec),
        Built::Mrac(c) => run_solver(c, &spec),
        Built::Switch(c) => run_solver(c, &spec),
    })
}

fn row<const N: usize>(v: &[f64]) -> RowSVector<f64, N> {
    RowSVector::from_fn(|_, j| v.get(j).copied().unwrap_or(0.0))
}

fn partition<const N: usize>(sc: &Scenario) -> Result<Partition<f64, N, L, H>, ScenarioError> {
    let mut regions = [Region::whole(); L];
    for (i, hs) in sc.regions.iter().enumerate() {
        let mut r = Region::whole();
        for (rowv, rhs) in hs {
            r = r
                .with(row::<N>(rowv), *rhs)
                .map_err(|e| sc.error(format!("regions.region[{i}]"), e.to_string()))?;
        }
        regions[i] = r;
    }
    Partition::try_new(regions, sc.l).map_err(|e| sc.error("regions", e.to_string()))
}

fn build<const N: usize>(sc: &Scenario, kind: ControllerKind) -> Result<Built<N>, ScenarioError> {
    let part = partition::<N>(sc)?;
    let mut a = [SMatrix::<f64, N, N>::zeros(); L];
    let mut b = [SVector::<f64, N>::zeros(); L];
    for i in 0..sc.l {
        a[i] = SMatrix::from_fn(|r, c| sc.am[i][(r, c)]);
        b[i] = SVector::from_fn(|r, _| sc.bm[i][r]);
    }
    let source = match sc.raw.reference_model.source {
        RefSource::Reference => RefRegionSource::ReferenceState,
        RefSource::Plant => RefRegionSource::PlantState,
    };
    let rm = ReferenceModel::try_new(part, a, b, source).map_err(|e| map_err(sc, e))?;
    Ok(match kind {
        ControllerKind::Pid => {
            Built::Pid(Pid::try_new(rm, pid_spec::<N>(sc)?).map_err(|e| map_err(sc, e))?)
        }
        ControllerKind::Mrac => {
            Built::Mrac(Mrac::try_new(rm, mrac_spec::<N>(sc)?).map_err(|e| map_err(sc, e))?)
        }
        ControllerKind::Switch => Built::Switch(
            Switch::try_new(
                rm,
                pid_spec::<N>(sc)?,
                mrac_spec::<N>(sc)?,
                switch_spec(sc)?,
            )
            .map_err(|e| map_err(sc, e))?,
        ),
    })
}

fn pid_spec<const N: usize>(sc: &Scenario) -> Result<PidSpec<f64, N, L>, ScenarioError> {
    let Some(p) = &sc.raw.controller.pid else {
        return Err(sc.error("controller.pid", "missing section"));
    };
    if p.region.len() != sc.l {
        return Err(sc.error(
            "controller.pid.region",
            format!(
                "expected one entry per region ({}), found {}",
                sc.l,
                p.region.len()
            ),
        ));
    }
    let mut gains = [PidGains::pi(RowSVector::zeros(), RowSVector::zeros()); L];
    for (i, g) in p.region.iter().enumerate() {
        let key = |k: &str| format!("controller.pid.region[{i}].{k}");
        let check = |k: &str, v: &[f64]| -> Result<RowSVector<f64, N>, ScenarioError> {
            if v.len() != N {
                return Err(sc.error(key(k), format!("expected {N} numbers, found {}", v.len())));
            }
            if let Some(j) = v.iter().position(|x| !x.is_finite()) {
                return Err(sc.error(format!("{}[{j}]", key(k)), "must be a finite number"));
            }
            Ok(row::<N>(v))
        };
        gains[i] = PidGains::pid(
            check("kp", &g.kp)?,
            check("ki", &g.ki)?,
            match &g.kd {
                Some(kd) => check("kd", kd)?,
                None => RowSVector::zeros(),
            },
        );
    }
    let mut spec = PidSpec::new(gains);
    spec.derivative_filter = p.derivative_filter;
    spec.u_min = p.u_min;
    spec.u_max = p.u_max;
    spec.integrator = match p.integrator {
        IntegratorName::Shared => IntegratorPolicy::Shared,
        IntegratorName::PerRegion => IntegratorPolicy::PerRegion,
        IntegratorName::Reset => IntegratorPolicy::ResetOnEntry,
    };
    if p.tracking_time.is_some() && p.anti_windup != AntiWindupName::BackCalculation {
        return Err(sc.error(
            "controller.pid.tracking_time",
            "key `tracking_time` is only used by anti_windup = \"back_calculation\"",
        ));
    }
    spec.anti_windup = match (p.anti_windup, p.tracking_time) {
        (AntiWindupName::None, _) => AntiWindup::None,
        (AntiWindupName::Clamping, _) => AntiWindup::Clamping,
        (AntiWindupName::BackCalculation, Some(t)) => {
            AntiWindup::BackCalculation { tracking_time: t }
        }
        (AntiWindupName::BackCalculation, None) => {
            return Err(sc.error(
                "controller.pid.tracking_time",
                "missing: back-calculation anti-windup needs a tracking time (s)",
            ));
        }
    };
    Ok(spec)
}

fn mrac_spec<const N: usize>(sc: &Scenario) -> Result<MracSpec<f64, N, L>, ScenarioError> {
    let Some(m) = &sc.raw.controller.mrac else {
        return Err(sc.error("controller.mrac", "missing section"));
    };
    if m.region.len() != sc.l {
        return Err(sc.error(
            "controller.mrac.region",
            format!(
                "expected one entry per region ({}), found {}",
                sc.l,
                m.region.len()
            ),
        ));
    }
    let mut p = [SMatrix::<f64, N, N>::identity(); L];
    let mut spec = MracSpec::new(p);
    for (i, r) in m.region.iter().enumerate() {
        let key = |k: &str| format!("controller.mrac.region[{i}].{k}");
        if r.p.len() != N || r.p.iter().any(|row| row.len() != N) {
            return Err(sc.error(
                key("p"),
                format!("expected a {N}x{N} matrix ({N} rows of {N} numbers)"),
            ));
        }
        p[i] = SMatrix::from_fn(|a, b| r.p[a][b]);
        if p[i].iter().any(|v| !v.is_finite()) {
            return Err(sc.error(key("p"), "every entry must be a finite number"));
        }
        spec.gamma_f[i] = r.gamma_f;
        spec.gamma_k[i] = r.gamma_k;
        if let Some(f0) = &r.f0 {
            if f0.len() != N {
                return Err(sc.error(
                    key("f0"),
                    format!("expected {N} numbers, found {}", f0.len()),
                ));
            }
            spec.f0[i] = row::<N>(f0);
        }
        spec.k0[i] = r.k0;
    }
    spec.p = p;
    if let Some([lo, hi]) = m.bounds {
        spec = spec.with_bounds(lo, hi);
    }
    spec.sigma = m.sigma;
    spec.dead_zone = m.dead_zone;
    spec.sharing = match m.sharing {
        SharingName::PerRegion => ParamSharing::PerRegion,
        SharingName::Shared => ParamSharing::Shared,
    };
    Ok(spec)
}

/// Validates `[controller.switch]` on its own (it may be present while the scenario runs a PID
/// or an MRAC controller).
///
/// # Errors
/// A [`ScenarioError`] naming the key.
pub fn validate_switch_section(sc: &Scenario) -> Result<(), ScenarioError> {
    switch_spec(sc)?.validate().map_err(|e| map_err(sc, e))
}

fn switch_spec(sc: &Scenario) -> Result<SwitchSpec<f64>, ScenarioError> {
    let Some(s) = &sc.raw.controller.switch else {
        return Ok(SwitchSpec::paper());
    };
    let base = match s.criterion {
        CriterionName::Paper => SwitchSpec::paper(),
        CriterionName::Residual => SwitchSpec::residual(),
        CriterionName::Identifier => SwitchSpec::identifier(),
    };
    let name = s.criterion.as_str();
    let own = s.criterion.keys(Some(s.estimator.unwrap_or_default()));
    let present = [
        ("eps", s.eps.is_some()),
        ("pinv_zero", s.pinv_zero.is_some()),
        ("singular_guard", s.singular_guard.is_some()),
        ("eps_u", s.eps_u.is_some()),
        ("eps_rel", s.eps_rel.is_some()),
        ("u_floor", s.u_floor.is_some()),
        ("eps_id", s.eps_id.is_some()),
        ("lambda", s.lambda.is_some()),
        ("gamma", s.gamma.is_some()),
        ("b_min", s.b_min.is_some()),
        ("a0", s.a0.is_some()),
        ("b0", s.b0.is_some()),
        ("estimator", s.estimator.is_some()),
        ("forgetting", s.forgetting.is_some()),
        ("p0", s.p0.is_some()),
        ("p_max", s.p_max.is_some()),
    ];
    if let Some((k, _)) = present.iter().find(|(k, p)| *p && !own.contains(k)) {
        let with = match (s.criterion, s.estimator.unwrap_or_default()) {
            (CriterionName::Identifier, EstimatorName::Gradient) => " with estimator `gradient`",
            (CriterionName::Identifier, EstimatorName::Rls) => " with estimator `rls`",
            _ => "",
        };
        return Err(sc.error(
            format!("controller.switch.{k}"),
            format!("key `{k}` is not used by criterion `{name}`{with}"),
        ));
    }
    let criterion = match base.criterion {
        Criterion::Paper {
            eps,
            pinv_zero,
            singular_guard,
        } => Criterion::Paper {
            eps: s.eps.unwrap_or(eps),
            pinv_zero: s.pinv_zero.unwrap_or(pinv_zero),
            singular_guard: s.singular_guard.unwrap_or(singular_guard),
        },
        Criterion::Residual {
            eps_u,
            eps_rel,
            u_floor,
        } => Criterion::Residual {
            eps_u: s.eps_u.or(eps_u),
            eps_rel: s.eps_rel.unwrap_or(eps_rel),
            u_floor: s.u_floor.unwrap_or(u_floor),
        },
        Criterion::Identifier {
            eps_id,
            lambda,
            gamma,
            b_min,
            a0,
            b0,
            ..
        } => Criterion::Identifier {
            rls: match s.estimator.unwrap_or_default() {
                EstimatorName::Gradient => None,
                EstimatorName::Rls => {
                    let p0 = s.p0.unwrap_or(100.0);
                    Some(Rls {
                        forgetting: s.forgetting.unwrap_or(0.0),
                        p0,
                        p_max: s.p_max.unwrap_or(1e3 * (sc.n as f64 + 1.0) * p0.max(1.0)),
                    })
                }
            },
            eps_id: s.eps_id.unwrap_or(eps_id),
            lambda: s.lambda.unwrap_or(lambda),
            gamma: s.gamma.unwrap_or(gamma),
            b_min: s.b_min.unwrap_or(b_min),
            a0: s.a0.unwrap_or(a0),
            b0: s.b0.unwrap_or(b0),
        },
    };
    Ok(SwitchSpec {
        criterion,
        latch: match s.latch {
            LatchName::Latched => Latch::Latched,
            LatchName::RestartOnEntry => Latch::RestartOnEntry,
        },
        mrac_init: match s.mrac_init {
            None => base.mrac_init,
            Some(MracInitName::Continue) => MracInit::Continue,
            Some(MracInitName::Zero) => MracInit::Zero,
            Some(MracInitName::CertaintyEquivalence) => MracInit::CertaintyEquivalence,
        },
        adapt_in_pid: s.adapt_in_pid.unwrap_or(base.adapt_in_pid),
        t_min: s.t_min.unwrap_or(base.t_min),
        t_hold: s.t_hold.unwrap_or(base.t_hold),
        t_blend: s.t_blend.unwrap_or(base.t_blend),
        t_max: s.t_max.unwrap_or(base.t_max),
    })
}

/// The key path of a core configuration error.
fn map_err(sc: &Scenario, e: ConfigError) -> ScenarioError {
    let region = |name: &str| match e.region() {
        Some(i) => format!("{name}[{i}]"),
        None => name.to_owned(),
    };
    let key = match e.param() {
        Param::Regions | Param::HalfSpace | Param::Threshold => "regions".into(),
        Param::RefA => format!("{}.a", region("reference_model.region")),
        Param::RefB => format!("{}.b", region("reference_model.region")),
        Param::Kp | Param::Ki if e.region().is_none() => "controller.pid".into(),
        Param::Kp => format!("{}.kp", region("controller.pid.region")),
        Param::Ki => format!("{}.ki", region("controller.pid.region")),
        Param::Kd => format!("{}.kd", region("controller.pid.region")),
        Param::DerivativeFilter => "controller.pid.derivative_filter".into(),
        Param::UMin => "controller.pid.u_min".into(),
        Param::UMax => "controller.pid.u_max".into(),
        Param::TrackingTime => "controller.pid.tracking_time".into(),
        Param::P => format!("{}.p", region("controller.mrac.region")),
        Param::GammaF => format!("{}.gamma_f", region("controller.mrac.region")),
        Param::GammaK => format!("{}.gamma_k", region("controller.mrac.region")),
        Param::F0 => format!("{}.f0", region("controller.mrac.region")),
        Param::K0 => format!("{}.k0", region("controller.mrac.region")),
        Param::FBounds | Param::KBounds => "controller.mrac.bounds".into(),
        Param::Sigma => "controller.mrac.sigma".into(),
        Param::DeadZone => "controller.mrac.dead_zone".into(),
        Param::Eps => "controller.switch.eps".into(),
        Param::SingularGuard => "controller.switch.singular_guard".into(),
        Param::EpsU => "controller.switch.eps_u".into(),
        Param::EpsRel => "controller.switch.eps_rel".into(),
        Param::UFloor => "controller.switch.u_floor".into(),
        Param::EpsId => "controller.switch.eps_id".into(),
        Param::Lambda => "controller.switch.lambda".into(),
        Param::Gamma => "controller.switch.gamma".into(),
        Param::BMin => "controller.switch.b_min".into(),
        Param::A0 => "controller.switch.a0".into(),
        Param::B0 => "controller.switch.b0".into(),
        Param::Forgetting => "controller.switch.forgetting".into(),
        Param::P0 => "controller.switch.p0".into(),
        Param::PMax => "controller.switch.p_max".into(),
        Param::MracInit => "controller.switch.mrac_init".into(),
        Param::TMin => "controller.switch.t_min".into(),
        Param::THold => "controller.switch.t_hold".into(),
        Param::TBlend => "controller.switch.t_blend".into(),
        Param::TMax => "controller.switch.t_max".into(),
    };
    sc.error(key, e.to_string())
}
