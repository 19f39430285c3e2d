//! File to [`Scenario`]: every value validated and defaulted once, one function per section.

use std::path::Path;

use nalgebra::DVector;
use pwlctl_core::pid::{AntiWindup, AntiWindupKind};
use pwlctl_core::switch::{Criterion, SwitchSpec};

use super::error::{Ctx, config_key, num};
use super::file::*;
use super::keys::{self, SwitchKey};
use super::{
    ControllerSettings, MAX_HALFSPACES, MAX_REGIONS, MAX_STATES, MracRegionSettings, MracSettings,
    Names, OpenLoopSettings, PidRegionSettings, PidSettings, RefModelSettings, Scenario,
    ScenarioError, SimulationSettings, SolverSettings,
};
use crate::chatter::ChatterSettings;
use crate::metrics::Window;
use crate::plant::{ActuatorSettings, ActuatorStart, Hydraulic, PlantModel, PwlPlant, Reading};
use crate::signal::Signal;
use pwlctl_core::switch::{CriterionKind, EstimatorKind};

/// Resolves a parsed file; `stem` names the scenario when the file has no `name`.
pub(super) fn resolve(
    raw: ScenarioFile,
    file: &str,
    stem: &str,
    base: Option<&Path>,
) -> Result<Scenario, ScenarioError> {
    let ctx = Ctx { file };
    let n = dimension(&ctx, &raw.reference_model)?;
    let regions = regions(&ctx, &raw.regions, n)?;
    let l = regions.len();
    let reference_model = reference_model(&ctx, &raw.reference_model, n, l)?;
    let plant = plant(&ctx, &raw.plant, n, l)?;
    let controller = controller(&ctx, &raw.controller, n, l, &plant, base)?;
    let signal = signal(&ctx, &raw.reference, base)?;
    let simulation = simulation(&ctx, &raw.simulation, n)?;
    let chatter = chatter(&ctx, &raw.simulation)?;
    let hysteresis = hysteresis(&ctx, &raw.regions)?;
    if let PlantModel::Actuator(_) = plant {
        // The scaled state is the plant's; the start is `[plant.initial]`.
        if raw.simulation.x0.is_some() {
            return Err(ctx.err(
                "simulation.x0",
                "not used by plant kind `subsea_actuator`: its start is `[plant.initial]` \
                 (`x1` = at rest at that position, or `state` = [y, v, p, xv])",
            ));
        }
        if raw.simulation.substeps.is_some() {
            return Err(ctx.err(
                "simulation.substeps",
                "not used by plant kind `subsea_actuator`: its own implicit solver \
                 (`[plant.solver]`) integrates each sample interval",
            ));
        }
    }
    let windows = windows(&ctx, &raw.metrics)?;
    let faults = faults(&ctx, raw.faults.as_ref(), n, &simulation)?;
    let names = names(&ctx, raw.names.as_ref(), n)?;
    Ok(Scenario {
        file: file.to_string(),
        name: match &raw.name {
            Some(name) => check_name(name).map_err(|e| ctx.err("name", e))?,
            None => stem.to_string(),
        },
        description: raw.description.clone(),
        dir: base.map(Path::to_path_buf),
        n,
        l,
        plant,
        regions,
        reference_model,
        controller,
        signal,
        simulation,
        windows,
        faults,
        names,
        hysteresis,
        chatter,
        source: raw,
        edits: Vec::new(),
    })
}

/// A scenario's or a study's `name`, which names its default output folder
/// (`out/run/<name>-<controller>`, `out/compare/<name>`, `out/sweep/<name>`): refused when it
/// could name a folder elsewhere (a path separator, `..`), is empty, starts with `.` (a hidden
/// file) or holds a control character.
///
/// # Errors
/// What is wrong with the name, quoting it.
pub fn check_name(name: &str) -> Result<String, String> {
    let bad = if name.trim().is_empty() {
        Some("is empty")
    } else if name.contains(['/', '\\']) {
        Some("contains a path separator (`/` or `\\`)")
    } else if name.contains("..") {
        Some("contains `..`")
    } else if name.starts_with('.') {
        Some("starts with `.`")
    } else if name.chars().any(char::is_control) {
        Some("contains a control character")
    } else {
        None
    };
    match bad {
        Some(why) => Err(format!(
            "`{}` {why}: the name becomes the default output folder \
             (out/run/<name>-<controller>, out/compare/<name>), so it must be one plain folder name",
            name.escape_debug()
        )),
        None => Ok(name.to_string()),
    }
}

/// `[names]`: `states` and `units` need one entry per state, and no name may be blank.
fn names(ctx: &Ctx<'_>, raw: Option<&NamesSection>, n: usize) -> Result<Names, ScenarioError> {
    let Some(raw) = raw else {
        return Ok(Names::default());
    };
    let list = |key: &str, v: &Option<Vec<String>>| -> Result<Vec<String>, ScenarioError> {
        let Some(v) = v else {
            return Ok(Vec::new());
        };
        if v.len() != n {
            return Err(ctx.err(
                format!("names.{key}"),
                format!(
                    "needs one entry per state: {n} (the state dimension), found {}",
                    v.len()
                ),
            ));
        }
        if let Some(j) = v.iter().position(|s| s.trim().is_empty()) {
            return Err(ctx.err(format!("names.{key}[{j}]"), "must not be empty"));
        }
        Ok(v.iter().map(|s| s.trim().to_string()).collect())
    };
    let one = |key: &str, v: &Option<String>| -> Result<Option<String>, ScenarioError> {
        match v {
            Some(s) if s.trim().is_empty() => {
                Err(ctx.err(format!("names.{key}"), "must not be empty"))
            }
            Some(s) => Ok(Some(s.trim().to_string())),
            None => Ok(None),
        }
    };
    Ok(Names {
        states: list("states", &raw.states)?,
        units: list("units", &raw.units)?,
        input: one("input", &raw.input)?,
        input_unit: one("input_unit", &raw.input_unit)?,
    })
}

/// `regions.hysteresis`: a finite band `>= 0` (default 0).
fn hysteresis(ctx: &Ctx<'_>, rs: &RegionsSection) -> Result<f64, ScenarioError> {
    match rs.hysteresis {
        None => Ok(0.0),
        Some(h) if h.is_finite() && h >= 0.0 => Ok(h),
        Some(h) => Err(ctx.err(
            "regions.hysteresis",
            format!(
                "must be a finite band >= 0 (in the units of the regions' half-space \
                 functions), found {h}"
            ),
        )),
    }
}

/// The chattering settings of `[simulation]`: `1 <= chatter_changes <= chatter_window`,
/// `max_crossings >= 1`.
fn chatter(ctx: &Ctx<'_>, sim: &SimulationSection) -> Result<ChatterSettings, ScenarioError> {
    let d = ChatterSettings::default();
    let window = sim.chatter_window.unwrap_or(d.window);
    if window == 0 {
        return Err(ctx.err("simulation.chatter_window", "must be >= 1 (samples)"));
    }
    let changes = sim.chatter_changes.unwrap_or(d.changes.min(window));
    if changes == 0 || changes > window {
        return Err(ctx.err(
            "simulation.chatter_changes",
            format!(
                "must be 1 to chatter_window = {window} (region changes in a window), found \
                 {changes}"
            ),
        ));
    }
    Ok(ChatterSettings {
        window,
        changes,
        max_crossings: sim.max_crossings.unwrap_or(d.max_crossings),
    })
}

/// `[faults]`, checked against the state dimension; only the sampled solver runs them.
fn faults(
    ctx: &Ctx<'_>,
    raw: Option<&FaultsSection>,
    n: usize,
    sim: &SimulationSettings,
) -> Result<Option<crate::faults::FaultSettings>, ScenarioError> {
    let Some(f) = raw else {
        return Ok(None);
    };
    if !matches!(sim.solver, SolverSettings::Sampled { .. }) {
        return Err(ctx.err(
            "faults",
            "simulated faults need simulation.solver = \"sampled\"",
        ));
    }
    let s = crate::faults::FaultSettings {
        seed: f.seed,
        noise: f.noise.clone(),
        bias: f.bias.clone(),
        quantum: f.quantum.clone(),
        dropout: f.dropout,
        delay: f.delay,
        rate_limit: f.rate_limit.unwrap_or(f64::INFINITY),
    };
    s.validate(n)
        .map_err(|e| ctx.err(format!("faults.{}", e.key), e.reason))?;
    Ok(Some(s))
}

/// The state dimension, from the first reference-model region.
fn dimension(ctx: &Ctx<'_>, rm: &RefModelSection) -> Result<usize, ScenarioError> {
    let n = rm
        .region
        .first()
        .map(|r| r.a.len())
        .ok_or_else(|| ctx.err("reference_model.region", "at least one region is needed"))?;
    if n == 0 || n > MAX_STATES {
        return Err(ctx.err(
            "reference_model.region[0].a",
            format!("the state dimension must be 1 to {MAX_STATES}, found {n}"),
        ));
    }
    Ok(n)
}

type HalfSpaces = Vec<Vec<(Vec<f64>, f64)>>;

fn regions(ctx: &Ctx<'_>, rs: &RegionsSection, n: usize) -> Result<HalfSpaces, ScenarioError> {
    let rpresent = [
        ("state", rs.state.is_some()),
        ("value", rs.value.is_some()),
        ("region", rs.region.is_some()),
    ];
    let regions: HalfSpaces = match rs.kind {
        RegionsKind::Single => {
            ctx.keys("regions", "single", &[], &[], &rpresent)?;
            vec![vec![]]
        }
        RegionsKind::Threshold => {
            ctx.keys("regions", "threshold", &["state", "value"], &[], &rpresent)?;
            let (state, value) = (rs.state.unwrap_or(0), rs.value.unwrap_or(f64::NAN));
            if state == 0 || state > n {
                return Err(ctx.err(
                    "regions.state",
                    format!("must be a state index from 1 to {n}, found {state}"),
                ));
            }
            ctx.finite("regions.value", value)?;
            let mut e = vec![0.0; n];
            e[state - 1] = 1.0;
            let ne = e.iter().map(|v| -v).collect();
            vec![vec![(e, value)], vec![(ne, -value)]]
        }
        RegionsKind::Polyhedra => {
            ctx.keys("regions", "polyhedra", &["region"], &[], &rpresent)?;
            let mut out = Vec::new();
            for (i, r) in rs.region.iter().flatten().enumerate() {
                if r.halfspace.len() > MAX_HALFSPACES {
                    return Err(ctx.err(
                        format!("regions.region[{i}].halfspace"),
                        format!("at most {MAX_HALFSPACES} half-spaces per region"),
                    ));
                }
                let mut hs = Vec::new();
                for (k, h) in r.halfspace.iter().enumerate() {
                    let key = format!("regions.region[{i}].halfspace[{k}]");
                    let row = ctx.vector(&format!("{key}.row"), &h.row, n)?;
                    if h.rhs.is_nan() {
                        return Err(ctx.err(format!("{key}.rhs"), "must be a number, found NaN"));
                    }
                    if row.iter().all(|v| *v == 0.0) {
                        return Err(
                            ctx.err(format!("{key}.row"), "a half-space row must not be zero")
                        );
                    }
                    hs.push((h.row.clone(), h.rhs));
                }
                out.push(hs);
            }
            out
        }
    };
    let l = regions.len();
    if l == 0 || l > MAX_REGIONS {
        return Err(ctx.err(
            "regions",
            format!("the number of regions must be 1 to {MAX_REGIONS}, found {l}"),
        ));
    }
    Ok(regions)
}

fn reference_model(
    ctx: &Ctx<'_>,
    rm: &RefModelSection,
    n: usize,
    l: usize,
) -> Result<RefModelSettings, ScenarioError> {
    ctx.count("reference_model.region", rm.region.len(), l)?;
    let mut a = Vec::new();
    let mut b = Vec::new();
    for (i, r) in rm.region.iter().enumerate() {
        a.push(ctx.matrix(&format!("reference_model.region[{i}].a"), &r.a, n)?);
        b.push(ctx.vector(&format!("reference_model.region[{i}].b"), &r.b, n)?);
    }
    Ok(RefModelSettings {
        a,
        b,
        source: rm.source,
    })
}

/// `[plant.parameters]` as the kind's parameter type (unknown keys and wrong types named by
/// their key path).
fn parameters<T: serde::de::DeserializeOwned + Default>(
    ctx: &Ctx<'_>,
    t: Option<&toml::Table>,
) -> Result<T, ScenarioError> {
    let Some(t) = t else {
        return Ok(T::default());
    };
    let v = toml::Value::Table(t.clone());
    serde_path_to_error::deserialize(v).map_err(|e| {
        let path = e.path().to_string();
        let key = if path.is_empty() || path == "." {
            "plant.parameters".to_string()
        } else {
            format!("plant.parameters.{path}")
        };
        let msg = e.inner().to_string();
        ctx.err(key, msg.split_whitespace().collect::<Vec<_>>().join(" "))
    })
}

/// `subsea_actuator`: Table P validated, the adapter, the start, the solver options.
fn actuator(ctx: &Ctx<'_>, pl: &PlantSection, n: usize) -> Result<ActuatorSettings, ScenarioError> {
    if n != 2 {
        return Err(ctx.err(
            "plant.kind",
            format!(
                "the subsea actuator's controllers see 2 scaled states (x1, x2); the scenario has {n}"
            ),
        ));
    }
    let par: pwlctl_actuator::Parameters = parameters(ctx, pl.parameters.as_ref())?;
    let model = pwlctl_actuator::Model::new(par).map_err(|e| {
        let name = match &e {
            pwlctl_actuator::ParamError::NonFinite { name, .. }
            | pwlctl_actuator::ParamError::NotPositive { name, .. }
            | pwlctl_actuator::ParamError::Negative { name, .. }
            | pwlctl_actuator::ParamError::Inconsistent { name, .. } => *name,
        };
        ctx.err(format!("plant.parameters.{name}"), e.to_string())
    })?;
    let mut adapter = pwlctl_actuator::Adapter::new(&model).map_err(|e| {
        ctx.err(
            "plant.parameters.y_off",
            format!("no equilibrium at y_off, so no trim command u_trim (N16): {e}"),
        )
    })?;
    if let Some(u) = pl.u_trim {
        adapter.u_trim = ctx.finite("plant.u_trim", u)?;
    }
    let start = match &pl.initial {
        None => ActuatorStart::Rest { x1: 0.0 },
        Some(PlantInitial {
            x1: Some(x1),
            state: None,
        }) => ActuatorStart::Rest {
            x1: ctx.finite("plant.initial.x1", *x1)?,
        },
        Some(PlantInitial {
            x1: None,
            state: Some(z),
        }) => {
            for (j, name) in ["y", "v", "p", "xv"].iter().enumerate() {
                ctx.finite(&format!("plant.initial.state[{j}]"), z[j])
                    .map_err(|e| ScenarioError {
                        reason: format!("{} ({name})", e.reason),
                        ..e
                    })?;
            }
            ActuatorStart::State(*z)
        }
        Some(PlantInitial { x1: Some(_), .. }) => {
            return Err(ctx.err(
                "plant.initial",
                "give either `x1` (at rest at that position) or `state`, not both",
            ));
        }
        Some(PlantInitial { .. }) => {
            return Err(ctx.err(
                "plant.initial",
                "missing key: `x1` (at rest at that position) or `state` ([y, v, p, xv])",
            ));
        }
    };
    let u_rest = match start {
        ActuatorStart::Rest { x1 } => Some(
            pwlctl_actuator::linear::equilibrium(&model, model.position_of(x1))
                .map_err(|e| {
                    ctx.err(
                        "plant.initial.x1",
                        format!("no equilibrium at x1 = {}: {e}", num(x1)),
                    )
                })?
                .u0,
        ),
        ActuatorStart::State(_) => None,
    };
    let solver = pl.solver.clone().unwrap_or_default();
    // The integrator checks its options when it is built: build one now so that a bad option
    // is reported by the key that set it.
    if let Err(e) = pwlctl_actuator::Integrator::new(model.clone(), solver.clone()) {
        let key = match &e {
            pwlctl_actuator::SolveError::BadOption { name, .. } => format!("plant.solver.{name}"),
            _ => "plant.solver".to_string(),
        };
        return Err(ctx.err(key, e.to_string()));
    }
    Ok(ActuatorSettings {
        model,
        adapter,
        start,
        u_rest,
        solver,
    })
}

fn plant(
    ctx: &Ctx<'_>,
    pl: &PlantSection,
    n: usize,
    l: usize,
) -> Result<PlantModel, ScenarioError> {
    let present = [
        ("reading", pl.reading.is_some()),
        ("parameters", pl.parameters.is_some()),
        ("region", pl.region.is_some()),
        ("initial", pl.initial.is_some()),
        ("solver", pl.solver.is_some()),
        ("u_trim", pl.u_trim.is_some()),
    ];
    let plant = match pl.kind {
        PlantKind::SubseaActuator => {
            ctx.keys(
                "plant",
                "subsea_actuator",
                &[],
                &["parameters", "initial", "solver", "u_trim"],
                &present,
            )?;
            return Ok(PlantModel::Actuator(Box::new(actuator(ctx, pl, n)?)));
        }
        PlantKind::Hydraulic => {
            ctx.keys(
                "plant",
                "hydraulic",
                &["reading"],
                &["parameters"],
                &present,
            )?;
            if n != 2 || l != 2 {
                return Err(ctx.err(
                    "plant.kind",
                    format!(
                        "the hydraulic actuator has 2 states and 2 regions; the scenario has {n} states and {l} regions"
                    ),
                ));
            }
            let p: Hydraulic = parameters(ctx, pl.parameters.as_ref())?;
            for (k, v) in [
                ("k", p.k),
                ("gamma", p.gamma[0]),
                ("gamma", p.gamma[1]),
                ("s", p.s),
                ("s1", p.s1),
                ("s2", p.s2),
                ("mu", p.mu),
                ("l_p", p.l_p),
                ("k_pv", p.k_pv),
                ("p_in", p.p_in),
            ] {
                ctx.finite(&format!("plant.parameters.{k}"), v)?;
            }
            for (k, v) in [("m", p.m), ("d_p", p.d_p), ("s", p.s)] {
                if !(v > 0.0 && v.is_finite()) {
                    return Err(ctx.err(
                        format!("plant.parameters.{k}"),
                        format!("must be a positive physical value, found {}", num(v)),
                    ));
                }
            }
            for (k, v) in [("mu", p.mu), ("l_p", p.l_p)] {
                if v < 0.0 {
                    return Err(ctx.err(
                        format!("plant.parameters.{k}"),
                        format!(
                            "must be >= 0 (a physical length or viscosity), found {}",
                            num(v)
                        ),
                    ));
                }
            }
            let reading = pl.reading.unwrap_or(Reading::Eq43);
            p.plant(reading)
        }
        PlantKind::Matrices => {
            ctx.keys("plant", "matrices", &["region"], &[], &present)?;
            let region = pl.region.as_deref().unwrap_or(&[]);
            ctx.count("plant.region", region.len(), l)?;
            let mut p = PwlPlant {
                a: vec![],
                b: vec![],
                c: vec![],
            };
            for (i, r) in region.iter().enumerate() {
                p.a.push(ctx.matrix(&format!("plant.region[{i}].a"), &r.a, n)?);
                p.b.push(ctx.vector(&format!("plant.region[{i}].b"), &r.b, n)?);
                p.c.push(match &r.c {
                    Some(c) => ctx.vector(&format!("plant.region[{i}].c"), c, n)?,
                    None => DVector::zeros(n),
                });
            }
            p
        }
    };
    Ok(PlantModel::Pwl(plant))
}

fn controller(
    ctx: &Ctx<'_>,
    c: &ControllerSection,
    n: usize,
    l: usize,
    plant: &PlantModel,
    base: Option<&Path>,
) -> Result<ControllerSettings, ScenarioError> {
    Ok(ControllerSettings {
        kind: c.kind,
        pid: c.pid.as_ref().map(|p| pid(ctx, p, n, l)).transpose()?,
        mrac: c.mrac.as_ref().map(|m| mrac(ctx, m, n, l)).transpose()?,
        switch: switch(ctx, c.switch.as_ref(), n)?,
        switch_given: c.switch.is_some(),
        open_loop: c
            .open_loop
            .as_ref()
            .map(|o| open_loop(ctx, o, plant, base))
            .transpose()?,
    })
}

fn open_loop(
    ctx: &Ctx<'_>,
    o: &OpenLoopSection,
    plant: &PlantModel,
    base: Option<&Path>,
) -> Result<OpenLoopSettings, ScenarioError> {
    let b = match (o.base, plant) {
        (OpenLoopBase::Zero, _) => 0.0,
        (OpenLoopBase::Rest, PlantModel::Actuator(a)) => a.u_rest.ok_or_else(|| {
            ctx.err(
                "controller.open_loop.base",
                "`rest` needs a start at rest (`plant.initial.x1`), not a given state",
            )
        })?,
        (OpenLoopBase::Rest, PlantModel::Pwl(_)) => {
            return Err(ctx.err(
                "controller.open_loop.base",
                "`rest` is only defined for plant kind `subsea_actuator`",
            ));
        }
    };
    let command = signal_at(ctx, &o.command, base, "controller.open_loop.command")?;
    Ok(OpenLoopSettings { base: b, command })
}

fn pid(ctx: &Ctx<'_>, p: &PidSection, n: usize, l: usize) -> Result<PidSettings, ScenarioError> {
    ctx.count("controller.pid.region", p.region.len(), l)?;
    let mut region = Vec::with_capacity(l);
    for (i, g) in p.region.iter().enumerate() {
        let key = |k: &str| format!("controller.pid.region[{i}].{k}");
        let row = |k: &str, v: &[f64]| -> Result<Vec<f64>, ScenarioError> {
            Ok(ctx.vector(&key(k), v, n)?.iter().copied().collect())
        };
        region.push(PidRegionSettings {
            kp: row("kp", &g.kp)?,
            ki: row("ki", &g.ki)?,
            kd: match &g.kd {
                Some(kd) => row("kd", kd)?,
                None => vec![0.0; n],
            },
        });
    }
    if p.tracking_time.is_some() && p.anti_windup != AntiWindupKind::BackCalculation {
        return Err(ctx.err(
            "controller.pid.tracking_time",
            "key `tracking_time` is only used by anti_windup = \"back_calculation\"",
        ));
    }
    let anti_windup = match (p.anti_windup, p.tracking_time) {
        (AntiWindupKind::None, _) => AntiWindup::None,
        (AntiWindupKind::Clamping, _) => AntiWindup::Clamping,
        (AntiWindupKind::BackCalculation, Some(t)) => {
            AntiWindup::BackCalculation { tracking_time: t }
        }
        (AntiWindupKind::BackCalculation, None) => {
            return Err(ctx.err(
                "controller.pid.tracking_time",
                "missing: back-calculation anti-windup needs a tracking time (s)",
            ));
        }
    };
    Ok(PidSettings {
        region,
        derivative_filter: p.derivative_filter,
        u_min: p.u_min,
        u_max: p.u_max,
        anti_windup,
        integrator: p.integrator,
    })
}

fn mrac(ctx: &Ctx<'_>, m: &MracSection, n: usize, l: usize) -> Result<MracSettings, ScenarioError> {
    ctx.count("controller.mrac.region", m.region.len(), l)?;
    let mut region = Vec::with_capacity(l);
    for (i, r) in m.region.iter().enumerate() {
        let key = |k: &str| format!("controller.mrac.region[{i}].{k}");
        region.push(MracRegionSettings {
            p: ctx.matrix(&key("p"), &r.p, n)?,
            gamma_f: r.gamma_f,
            gamma_k: r.gamma_k,
            f0: match &r.f0 {
                Some(f0) => ctx.vector(&key("f0"), f0, n)?.iter().copied().collect(),
                None => vec![0.0; n],
            },
            k0: r.k0,
        });
    }
    Ok(MracSettings {
        region,
        bounds: m.bounds,
        sigma: m.sigma,
        dead_zone: m.dead_zone,
        sharing: m.sharing,
        limits: pwlctl_core::limits::CommandLimits {
            u_min: m.u_min,
            u_max: m.u_max,
            rate_limit: m.rate_limit,
            protect_adaptation: m.protect_adaptation,
        },
    })
}

/// `[controller.switch]`, read key by key: the criterion (and the identifier's estimator)
/// first, its defaults, then every other key, refused when the criterion does not use it. The
/// result is validated on its own here (it does not depend on the state dimension).
fn switch(
    ctx: &Ctx<'_>,
    t: Option<&toml::Table>,
    n: usize,
) -> Result<SwitchSpec<f64>, ScenarioError> {
    let Some(t) = t else {
        return Ok(SwitchSpec::paper());
    };
    let err = |k: SwitchKey, reason: String| ctx.err(k.path(), reason);
    let criterion: CriterionKind = match t.get(SwitchKey::Criterion.name()) {
        None => CriterionKind::default(),
        Some(v) => keys::named(v).map_err(|e| err(SwitchKey::Criterion, e))?,
    };
    let estimator: EstimatorKind = match t.get(SwitchKey::Estimator.name()) {
        Some(v) if criterion == CriterionKind::Identifier => {
            keys::named(v).map_err(|e| err(SwitchKey::Estimator, e))?
        }
        _ => EstimatorKind::default(),
    };
    let mut spec = keys::criterion_defaults(criterion);
    if estimator == EstimatorKind::Rls
        && let Criterion::Identifier { rls, .. } = &mut spec.criterion
    {
        *rls = Some(keys::rls_defaults());
    }
    for (k, v) in t {
        let Some(key) = SwitchKey::from_name(k) else {
            return Err(ctx.err(
                format!("controller.switch.{k}"),
                format!("unknown field `{k}`"),
            ));
        };
        if !key.used_by(criterion, Some(estimator)) {
            let with = if criterion == CriterionKind::Identifier {
                format!(" with estimator `{}`", estimator.as_str())
            } else {
                String::new()
            };
            return Err(err(
                key,
                format!(
                    "key `{k}` is not used by criterion `{}`{with}",
                    criterion.as_str()
                ),
            ));
        }
        key.apply(&mut spec, v).map_err(|e| err(key, e))?;
    }
    if let Criterion::Identifier { rls: Some(r), .. } = &mut spec.criterion
        && r.p_max.is_nan()
    {
        r.p_max = keys::rls_p_max(n, r.p0);
    }
    spec.validate()
        .map_err(|e| ctx.err(config_key(&e), e.to_string()))?;
    Ok(spec)
}

fn simulation(
    ctx: &Ctx<'_>,
    sim: &SimulationSection,
    n: usize,
) -> Result<SimulationSettings, ScenarioError> {
    if sim.dt.is_nan() || sim.dt <= 0.0 || !sim.dt.is_finite() {
        return Err(ctx.err(
            "simulation.dt",
            format!("must be a finite number > 0, found {}", num(sim.dt)),
        ));
    }
    if sim.t_end.is_nan() || sim.t_end < 0.0 || !sim.t_end.is_finite() {
        return Err(ctx.err(
            "simulation.t_end",
            format!("must be a finite number >= 0, found {}", num(sim.t_end)),
        ));
    }
    let steps_f = (sim.t_end / sim.dt).round();
    // More than 1e8 steps is checked first: a huge t_end is the problem, whatever dt is.
    if steps_f > 1e8 {
        return Err(ctx.err(
            "simulation.t_end",
            format!(
                "t_end / dt = {} / {} = {} steps, more than 1e8: choose a shorter t_end or a \
                 larger dt",
                num(sim.t_end),
                num(sim.dt),
                num(steps_f)
            ),
        ));
    }
    if sim.t_end > 0.0 && sim.dt > sim.t_end * (1.0 + 1e-9) {
        // Not one step fits: the step is the problem (t_end = 40 with dt = 1e300).
        return Err(ctx.err(
            "simulation.dt",
            format!(
                "must be at most t_end = {} s (found dt = {} s: not one step fits)",
                num(sim.t_end),
                num(sim.dt)
            ),
        ));
    }
    if (steps_f * sim.dt - sim.t_end).abs() > 1e-9 * sim.t_end.max(1.0) {
        return Err(ctx.err(
            "simulation.t_end",
            format!(
                "must be a whole number of steps dt = {} (found t_end = {}, {} steps)",
                num(sim.dt),
                num(sim.t_end),
                num(sim.t_end / sim.dt)
            ),
        ));
    }
    let spresent = [
        ("method", sim.method.is_some()),
        ("substeps", sim.substeps.is_some()),
        ("rtol", sim.rtol.is_some()),
        ("atol", sim.atol.is_some()),
        ("switching", sim.switching.is_some()),
        ("max_steps", sim.max_steps.is_some()),
        ("max_crossings", sim.max_crossings.is_some()),
    ];
    match sim.solver {
        SolverName::JointRk4 => ctx.keys("simulation", "joint_rk4", &[], &[], &spresent)?,
        SolverName::Sampled => ctx.keys(
            "simulation",
            "sampled",
            &[],
            &["method", "substeps"],
            &spresent,
        )?,
        SolverName::Adaptive => ctx.keys(
            "simulation",
            "adaptive",
            &[],
            &["rtol", "atol", "switching", "max_steps", "max_crossings"],
            &spresent,
        )?,
    }
    if sim.max_steps == Some(0) {
        return Err(ctx.err("simulation.max_steps", "must be >= 1"));
    }
    if sim.max_crossings == Some(0) {
        return Err(ctx.err("simulation.max_crossings", "must be >= 1"));
    }
    if sim.substeps() == 0 {
        return Err(ctx.err("simulation.substeps", "must be >= 1"));
    }
    for (k, v) in [
        ("simulation.rtol", sim.rtol()),
        ("simulation.atol", sim.atol()),
    ] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(ctx.err(k, format!("must be a finite number > 0, found {}", num(v))));
        }
    }
    let x0 = match &sim.x0 {
        Some(v) => ctx.vector("simulation.x0", v, n)?.iter().copied().collect(),
        None => vec![0.0; n],
    };
    Ok(SimulationSettings {
        solver: match sim.solver {
            SolverName::JointRk4 => SolverSettings::JointRk4,
            SolverName::Sampled => SolverSettings::Sampled {
                method: sim.method(),
                euler_pid_integrator: sim.method == Some(MethodName::Rk4EulerPid),
                substeps: sim.substeps(),
            },
            SolverName::Adaptive => SolverSettings::Adaptive {
                rtol: sim.rtol(),
                atol: sim.atol(),
                switching: sim.switching.unwrap_or_default(),
                max_steps: sim.max_steps.unwrap_or(crate::solver::DEFAULT_MAX_STEPS),
            },
        },
        dt: sim.dt,
        steps: steps_f as usize,
        x0,
    })
}

fn windows(ctx: &Ctx<'_>, m: &MetricsSection) -> Result<Vec<Window>, ScenarioError> {
    let mut windows = vec![Window::all()];
    for (k, w) in m.window.iter().enumerate() {
        let key = format!("metrics.window[{k}]");
        if w.start.is_nan() {
            return Err(ctx.err(format!("{key}.start"), "must be a number, found NaN"));
        }
        if w.end.is_nan() {
            return Err(ctx.err(format!("{key}.end"), "must be a number, found NaN"));
        }
        if w.start > w.end {
            return Err(ctx.err(
                key,
                format!(
                    "needs start <= end, found [{}, {}]",
                    num(w.start),
                    num(w.end)
                ),
            ));
        }
        windows.push(w.clone());
    }
    Ok(windows)
}

fn signal(
    ctx: &Ctx<'_>,
    r: &ReferenceSection,
    base: Option<&Path>,
) -> Result<Signal, ScenarioError> {
    signal_at(ctx, r, base, "reference")
}

/// A signal table at key path `at` (`reference`, `controller.open_loop.command`).
fn signal_at(
    ctx: &Ctx<'_>,
    r: &ReferenceSection,
    base: Option<&Path>,
    at: &str,
) -> Result<Signal, ScenarioError> {
    let key = |k: &str| format!("{at}.{k}");
    use ReferenceKind as K;
    let present = [
        ("value", r.value.is_some()),
        ("time", r.time.is_some()),
        ("before", r.before.is_some()),
        ("after", r.after.is_some()),
        ("times", r.times.is_some()),
        ("values", r.values.is_some()),
        ("at_break", r.at_break.is_some()),
        ("amplitude", r.amplitude.is_some()),
        ("period", r.period.is_some()),
        ("frequency", r.frequency.is_some()),
        ("phase", r.phase.is_some()),
        ("offset", r.offset.is_some()),
        ("slope", r.slope.is_some()),
        ("start", r.start.is_some()),
        ("path", r.path.is_some()),
    ];
    let (name, req, opt): (&str, &[&str], &[&str]) = match r.kind {
        K::Constant => ("constant", &["value"], &[]),
        K::Step => ("step", &["time", "before", "after"], &["at_break"]),
        K::Piecewise => ("piecewise", &["times", "values"], &["at_break"]),
        K::Square => ("square", &["amplitude", "period"], &["offset"]),
        K::Sine => ("sine", &["amplitude", "frequency"], &["phase", "offset"]),
        K::Ramp => ("ramp", &["slope"], &["start", "offset"]),
        K::Csv => ("csv", &["path"], &[]),
    };
    ctx.keys(at, name, req, opt, &present)?;
    let num = |k: &str, v: Option<f64>| ctx.finite(&key(k), v.unwrap_or(0.0));
    let at_break = r.at_break.unwrap_or_default();
    Ok(match r.kind {
        K::Constant => Signal::Constant(num("value", r.value)?),
        K::Step => Signal::Piecewise {
            times: vec![num("time", r.time)?],
            values: vec![num("before", r.before)?, num("after", r.after)?],
            at_break,
        },
        K::Piecewise => {
            let times = r.times.clone().unwrap_or_default();
            let values = r.values.clone().unwrap_or_default();
            if values.len() != times.len() + 1 {
                return Err(ctx.err(
                    key("values"),
                    format!(
                        "needs one more value than breakpoints ({} times), found {}",
                        times.len(),
                        values.len()
                    ),
                ));
            }
            for (k, v) in times.iter().enumerate() {
                ctx.finite(&format!("{at}.times[{k}]"), *v)?;
            }
            for (k, v) in values.iter().enumerate() {
                ctx.finite(&format!("{at}.values[{k}]"), *v)?;
            }
            if times.windows(2).any(|w| w[1] <= w[0]) {
                return Err(ctx.err(key("times"), "breakpoints must be strictly increasing"));
            }
            Signal::Piecewise {
                times,
                values,
                at_break,
            }
        }
        K::Square => {
            let period = num("period", r.period)?;
            if period.is_nan() || period <= 0.0 {
                return Err(ctx.err(key("period"), format!("must be > 0, found {period}")));
            }
            Signal::Square {
                amplitude: num("amplitude", r.amplitude)?,
                period,
                offset: num("offset", r.offset)?,
            }
        }
        K::Sine => {
            let frequency = num("frequency", r.frequency)?;
            if frequency < 0.0 {
                return Err(ctx.err(key("frequency"), format!("must be >= 0, found {frequency}")));
            }
            Signal::Sine {
                amplitude: num("amplitude", r.amplitude)?,
                frequency,
                phase: num("phase", r.phase)?,
                offset: num("offset", r.offset)?,
            }
        }
        K::Ramp => Signal::Ramp {
            slope: num("slope", r.slope)?,
            start: num("start", r.start)?,
            offset: num("offset", r.offset)?,
        },
        K::Csv => {
            let path = r.path.clone().unwrap_or_default();
            let full = match base {
                Some(b) if path.is_relative() => b.join(&path),
                _ => path,
            };
            let (t, r) = read_samples(&full).map_err(|e| ctx.err(key("path"), e))?;
            Signal::Samples { t, r }
        }
    })
}

/// Reads `t,r` samples from a CSV file with a header naming the columns `t` and `r`: a regular
/// file of at most [`crate::input::MAX_CSV_BYTES`] (a FIFO or a device is refused before it is
/// opened).
fn read_samples(path: &Path) -> Result<(Vec<f64>, Vec<f64>), String> {
    let bytes = crate::input::read_limited(path, crate::input::MAX_CSV_BYTES)?;
    let mut rdr = csv::Reader::from_reader(bytes.as_slice());
    let headers = rdr
        .headers()
        .map_err(|e| format!("{}: {e}", path.display()))?
        .clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| format!("{}: no column `{name}` in the header", path.display()))
    };
    let (it, ir) = (col("t")?, col("r")?);
    let (mut t, mut r) = (Vec::new(), Vec::new());
    for (k, rec) in rdr.records().enumerate() {
        let rec = rec.map_err(|e| format!("{}: {e}", path.display()))?;
        let num = |i: usize, what: &str| -> Result<f64, String> {
            let s = rec.get(i).unwrap_or("").trim();
            let v: f64 = s.parse().map_err(|_| {
                format!(
                    "{}: row {}: `{what}` = `{s}` is not a number",
                    path.display(),
                    k + 2
                )
            })?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!(
                    "{}: row {}: `{what}` is not finite",
                    path.display(),
                    k + 2
                ))
            }
        };
        t.push(num(it, "t")?);
        r.push(num(ir, "r")?);
    }
    if t.is_empty() {
        return Err(format!("{}: no samples", path.display()));
    }
    if t.windows(2).any(|w| w[1] <= w[0]) {
        return Err(format!(
            "{}: times must be strictly increasing",
            path.display()
        ));
    }
    Ok((t, r))
}
