//! Controller variants and their side-by-side comparison (`pwlctl compare`).
//!
//! A variant is `KIND[:CRITERION][:KEY=VALUE[,KEY=VALUE...]]`: `pid`, `mrac`, `switch`,
//! `switch:identifier`, `mrac:R=10`, `switch:residual:eps_rel=0.02,t_min=0.1`. A key is
//!
//! * `R`: both adaptation gains `gamma_f` and `gamma_k` of every MRAC region;
//! * `gamma_f`, `gamma_k`, `f0`, `k0`, `p`: that key of every MRAC region;
//! * any key of `[controller.switch]`, `[controller.mrac]` or `[controller.pid]` (looked up in
//!   that order for `switch`, in the kind's own section otherwise);
//! * or a full dotted path (`simulation.dt`, `controller.pid.region[0].kp`).
//!
//! Values are TOML (`10`, `true`, `"shared"`, `[1.0, 2.0]`); a bare word is read as a string.
//! Changing the criterion drops the keys of the old criterion.

use serde::Serialize;
use toml::Value;

use pwlctl_sim::format::{on_grid, status_json};
use pwlctl_sim::metrics::{Metrics, metrics};
use pwlctl_sim::runner;
use pwlctl_sim::scenario::keys::{MRAC_KEYS, MRAC_REGION_KEYS, PID_KEYS, named};
use pwlctl_sim::scenario::{
    ControllerKind, CriterionKind, Edit, Scenario, ScenarioError, SwitchKey,
};
use pwlctl_sim::solver::RunResult;
use pwlctl_sim::trace::Trace;

/// A controller variant: a kind and the scenario with its overrides applied.
#[derive(Debug, Clone)]
pub struct Variant {
    /// The text the user gave (`switch:identifier`).
    pub label: String,
    /// The controller kind.
    pub kind: ControllerKind,
    /// The scenario with the variant's settings.
    pub scenario: Scenario,
}

fn verr(sc: &Scenario, label: &str, reason: impl Into<String>) -> ScenarioError {
    sc.error(format!("--controller {label}"), reason)
}

fn parse_value(v: &str) -> Value {
    toml::from_str::<toml::Table>(&format!("v = {v}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(v.to_string()))
}

impl Variant {
    /// Parses a variant and applies it to `base`.
    ///
    /// # Errors
    /// A [`ScenarioError`] naming the variant for an unknown kind, criterion or key, and the
    /// scenario's own errors for a value it rejects.
    pub fn parse(base: &Scenario, label: &str) -> Result<Self, ScenarioError> {
        let mut parts = label.split(':');
        let kind: ControllerKind = parts
            .next()
            .unwrap_or("")
            .parse()
            .map_err(|e: String| verr(base, label, e))?;
        // Criterion parts first, then the KEY=VALUE parts, whatever their order.
        let (settings, criteria): (Vec<&str>, Vec<&str>) = parts.partition(|p| p.contains('='));
        let mut edits = Vec::new();
        for part in criteria {
            if kind != ControllerKind::Switch {
                return Err(verr(
                    base,
                    label,
                    format!("`{part}` is not KEY=VALUE (and only a switch takes a criterion name)"),
                ));
            }
            let c = CriterionKind::ALL
                .into_iter()
                .find(|c| c.as_str() == part)
                .ok_or_else(|| {
                    verr(
                        base,
                        label,
                        format!("unknown criterion `{part}` (paper, residual or identifier)"),
                    )
                })?;
            edits.push(Edit::Criterion(c));
        }
        for part in settings {
            for kv in part.split(',') {
                let (k, v) = kv
                    .split_once('=')
                    .ok_or_else(|| verr(base, label, format!("`{kv}` is not KEY=VALUE")))?;
                edits.extend(
                    edits_for(base.l, kind, k.trim(), parse_value(v.trim()))
                        .map_err(|e| verr(base, label, e))?,
                );
            }
        }
        let scenario = base.edited(&edits)?;
        scenario.require(kind)?;
        Ok(Self {
            label: label.to_string(),
            kind,
            scenario,
        })
    }
}

/// The edits of one `KEY=VALUE` of a variant of `kind` on a scenario with `l` regions.
fn edits_for(l: usize, kind: ControllerKind, key: &str, v: Value) -> Result<Vec<Edit>, String> {
    if key.contains('.') {
        return Ok(vec![Edit::Set(key.to_string(), v)]);
    }
    let regions = |k: &str, v: &Value| -> Vec<Edit> {
        (0..l)
            .map(|i| Edit::Set(format!("controller.mrac.region[{i}].{k}"), v.clone()))
            .collect()
    };
    if kind == ControllerKind::Pid && (key == "R" || MRAC_REGION_KEYS.contains(&key)) {
        return Err(format!(
            "`{key}` is an MRAC setting; the `pid` controller has none"
        ));
    }
    if key == "R" {
        let mut e = regions("gamma_f", &v);
        e.extend(regions("gamma_k", &v));
        return Ok(e);
    }
    if MRAC_REGION_KEYS.contains(&key) {
        return Ok(regions(key, &v));
    }
    // `u_min` / `u_max` of a switch variant stay the PID's (as before the switch had command
    // limits of its own); its command limits are reached by their dotted paths.
    if kind == ControllerKind::Switch
        && let Some(sk) = SwitchKey::from_name(key)
        && !matches!(sk, SwitchKey::UMin | SwitchKey::UMax)
    {
        return Ok(match sk {
            SwitchKey::Criterion => vec![Edit::Criterion(named(&v)?)],
            SwitchKey::Estimator => vec![Edit::Estimator(named(&v)?)],
            _ => vec![Edit::Set(sk.path(), v)],
        });
    }
    let order: &[(&str, &[&str])] = match kind {
        ControllerKind::Switch => &[("mrac", MRAC_KEYS), ("pid", PID_KEYS)],
        ControllerKind::Mrac => &[("mrac", MRAC_KEYS)],
        ControllerKind::Pid => &[("pid", PID_KEYS)],
        ControllerKind::OpenLoop => &[],
    };
    for (section, keys) in order {
        if keys.contains(&key) {
            return Ok(vec![Edit::Set(format!("controller.{section}.{key}"), v)]);
        }
    }
    Err(format!(
        "unknown setting `{key}` for `{}` (see docs/scenario-format.md, or give a dotted path)",
        kind.as_str()
    ))
}

/// A jump of `u` (input units) at a time, in a region.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Jump {
    /// Time (s).
    pub t: f64,
    /// Region (1-based) entered or handing over.
    pub region: usize,
    /// Size of the jump.
    pub jump: f64,
}

/// One row of the comparison (a variant of `compare.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Row {
    /// The variant.
    pub variant: String,
    /// Why the run ended.
    #[serde(skip)]
    pub status: pwlctl_sim::solver::RunStatus,
    /// Why the run ended, as in `summary.json` (`{"status": "diverged", "t": 1.23}`, the time on
    /// the sample grid).
    #[serde(rename = "status")]
    pub status_json: serde_json::Value,
    /// Samples recorded (fewer than the scenario's when the run ended early).
    pub samples: usize,
    /// Every metric of every window that holds a sample (`all` first), as in `summary.json`,
    /// times on the sample grid.
    pub metrics: Vec<Metrics>,
    /// Hand-overs with the jump each introduced (see [`handover_jumps`]).
    pub handovers: Vec<Jump>,
    /// Jumps of `u` at region changes (not hand-overs).
    pub region_jumps: Vec<Jump>,
}

impl Row {
    /// The metrics of the window `name`, if it holds a sample.
    pub fn window(&self, name: &str) -> Option<&Metrics> {
        self.metrics.iter().find(|m| m.window == name)
    }
}

/// The jump of `u` that each hand-over introduces: the part of a one-sample change of `u` due
/// to the change of the recorded blend weight `l`, `max_k (l_k - l_(k-1)) |u_MRAC(t_k) -
/// u_PID(t_k)|` from the hand-over until the blend reaches 1, in the same region visit (`l = 0`
/// before the hand-over). Without a blend it is `|u_MRAC - u_PID|` at the hand-over; with one it
/// is spread over `t_blend / dt` samples. (The evolution of `u_PID` and `u_MRAC` themselves is
/// not a jump.)
pub fn handover_jumps(trace: &Trace) -> Vec<Jump> {
    let mut out = Vec::new();
    for (k, h) in trace.iter().enumerate().filter(|(_, h)| h.handover) {
        let mut prev = 0.0;
        let mut worst: f64 = 0.0;
        for x in trace.iter().skip(k).take_while(|x| x.region == h.region) {
            worst = worst.max((x.blend - prev) * (x.u_mrac - x.u_pid).abs());
            prev = x.blend;
            if x.blend >= 1.0 {
                break;
            }
        }
        out.push(Jump {
            t: h.t,
            region: h.region,
            jump: worst,
        });
    }
    out
}

/// The jumps `|u(t_k) - u(t_(k-1))|` at the samples where the plant's region changed.
pub fn region_jumps(trace: &Trace) -> Vec<Jump> {
    let mut out = Vec::new();
    let mut prev: Option<pwlctl_sim::trace::Sample<'_>> = None;
    for s in trace.iter() {
        if let Some(p) = prev
            && p.region != s.region
        {
            out.push(Jump {
                t: s.t,
                region: s.region,
                jump: (s.u - p.u).abs(),
            });
        }
        prev = Some(s);
    }
    out
}

/// Runs a variant.
///
/// # Errors
/// As [`runner::run`].
pub fn run_variant(v: &Variant) -> Result<RunResult, ScenarioError> {
    runner::run(&v.scenario, v.kind)
}

/// The comparison row of a variant's run.
pub fn row(v: &Variant, r: &RunResult) -> Row {
    let dt = v.scenario.simulation.dt;
    let grid = |mut j: Vec<Jump>| {
        for x in &mut j {
            x.t = on_grid(x.t, dt);
        }
        j
    };
    Row {
        variant: v.label.clone(),
        status: r.status.clone(),
        status_json: status_json(&r.status, dt),
        samples: r.trace.len(),
        metrics: v
            .scenario
            .windows
            .iter()
            .filter_map(|w| metrics(&r.trace, w).map(|m| m.on_grid(dt)))
            .collect(),
        handovers: grid(handover_jumps(&r.trace)),
        region_jumps: grid(region_jumps(&r.trace)),
    }
}
