//! `pwlctl linearize`: the PWL model of a `subsea_actuator` scenario (§4 of the actuator's
//! specification): per operating point the equilibrium (L1-L3), the full 4-state Jacobian in
//! the scaled coordinates `(x1, x2, p/1 MPa, xv)`, its eigenvalues and DC gain, the R2 and D2
//! reductions with their PWA offsets and DC gains, and the ideal MRAC gains of the matching
//! condition (8) against the scenario's reference model; the static map `u0(x1)`; and, with
//! `--write-scenario`, a ready PWL scenario (the D2 model per region) for the other commands.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result, bail};
use nalgebra::Complex;
use pwlctl_actuator::linear::{Linearisation, linearise_at_x1};
use pwlctl_actuator::{Reduced, Reduction};
use pwlctl_sim::plant::PlantModel;
use pwlctl_sim::scenario::Scenario;
use serde_json::{Value, json};

use crate::report::g;

/// The default operating points: region 1 at the trim `x1 = 0`, region 2 at `x1 = 0.25`
/// (§4.1 step 3).
pub const DEFAULT_AT: [f64; 2] = [0.0, 0.25];

/// Positions of the static map (scaled `x1`).
const MAP: [f64; 9] = [-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3, 0.4, 0.5];

fn cx(c: Complex<f64>) -> Value {
    json!([c.re, c.im])
}

fn cs(c: Complex<f64>) -> String {
    if c.im.abs() < 1e-9 * c.norm().max(1.0) {
        g(c.re, 5)
    } else {
        format!(
            "{} {} {}j",
            g(c.re, 5),
            if c.im < 0.0 { "-" } else { "+" },
            g(c.im.abs(), 5)
        )
    }
}

/// One operating point.
struct Point {
    x1: f64,
    lin: Linearisation,
    r2: Reduced,
    d2: Reduced,
    dc_full: f64,
    /// `(name, F0, K0)` for D2 and R2 against the reference model of this point's region.
    matching: Vec<(&'static str, [f64; 2], f64)>,
}

fn reduced_json(r: &Reduced) -> Value {
    json!({
        "a21": r.a21, "a22": r.a22, "b2": r.b2, "c2": r.c2,
        "poles": [cx(r.poles[0]), cx(r.poles[1])], "dc_gain": r.dc_gain,
    })
}

fn points(sc: &Scenario, at: &[f64]) -> Result<(f64, Vec<Point>)> {
    let PlantModel::Actuator(a) = &sc.plant else {
        bail!(
            "{}: plant.kind: linearize needs plant kind `subsea_actuator` (this plant is \
             already piecewise linear)",
            sc.file
        );
    };
    let model = &a.model;
    let u_trim = a.adapter.u_trim;
    let mut out = Vec::new();
    for (i, &x1) in at.iter().enumerate() {
        if !x1.is_finite() {
            bail!("--at: operating point {i} is not a finite number: {x1}");
        }
        let lin = linearise_at_x1(model, x1)
            .map_err(|e| anyhow::anyhow!("{}: --at {x1}: {e}", sc.file))?;
        let r2 = lin
            .reduce(Reduction::Residualised, u_trim)
            .map_err(|e| anyhow::anyhow!("{}: --at {x1}: R2: {e}", sc.file))?;
        let d2 = lin
            .reduce(Reduction::Dominant, u_trim)
            .map_err(|e| anyhow::anyhow!("{}: --at {x1}: D2: {e}", sc.file))?;
        let dc_full = lin
            .dc_gain()
            .map_err(|e| anyhow::anyhow!("{}: --at {x1}: {e}", sc.file))?;
        // The reference model of the region this point lies in (regions in order, first match).
        let region = sc
            .regions
            .iter()
            .position(|hs| {
                hs.iter().all(|(row, rhs)| {
                    row.iter().zip([x1, 0.0]).map(|(a, b)| a * b).sum::<f64>() <= *rhs
                })
            })
            .unwrap_or(0);
        let rm = &sc.reference_model;
        let (am, bm) = (&rm.a[region], &rm.b[region]);
        let mut matching = Vec::new();
        for (name, r) in [("d2", &d2), ("r2", &r2)] {
            let (f0, k0) = r
                .matching_gains([am[(1, 0)], am[(1, 1)]], bm[1])
                .map_err(|e| anyhow::anyhow!("{}: matching gains: {e}", sc.file))?;
            matching.push((name, f0, k0));
        }
        out.push(Point {
            x1,
            lin,
            r2,
            d2,
            dc_full,
            matching,
        });
    }
    Ok((u_trim, out))
}

fn static_map(sc: &Scenario) -> Vec<(f64, f64, f64, f64)> {
    let PlantModel::Actuator(a) = &sc.plant else {
        return Vec::new();
    };
    MAP.iter()
        .filter_map(|&x1| {
            let m = &a.model;
            pwlctl_actuator::linear::equilibrium(m, m.position_of(x1))
                .ok()
                .map(|e| (x1, e.y0, e.p0, e.u0))
        })
        .collect()
}

/// The whole result as JSON.
fn to_json(sc: &Scenario, u_trim: f64, pts: &[Point]) -> Value {
    let fastest = pts.first().map(|p| p.lin.fastest_eigenvalue());
    json!({
        "scenario": sc.file,
        "u_trim": u_trim,
        "fastest_eigenvalue": fastest.map(cx),
        "points": pts.iter().map(|p| {
            let e = &p.lin.eq;
            json!({
                "x1": p.x1,
                "equilibrium": {"y": e.y0, "p": e.p0, "xv": e.xv0, "u0": e.u0},
                "a_scaled": (0..4).map(|i| (0..4).map(|j| p.lin.a_scaled[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
                "b_scaled": (0..4).map(|i| p.lin.b_scaled[i]).collect::<Vec<_>>(),
                "eigenvalues": p.lin.eigenvalues().iter().map(|c| cx(*c)).collect::<Vec<_>>(),
                "dc_gain": p.dc_full,
                "r2": reduced_json(&p.r2),
                "d2": reduced_json(&p.d2),
                "matching": p.matching.iter().map(|(n, f0, k0)| (n.to_string(), json!({"f0": f0, "k0": k0}))).collect::<serde_json::Map<_, _>>(),
            })
        }).collect::<Vec<_>>(),
        "static_map": static_map(sc).iter().map(|(x1, y, p, u)| json!({"x1": x1, "y": y, "p0": p, "u0": u})).collect::<Vec<_>>(),
    })
}

fn report(sc: &Scenario, u_trim: f64, pts: &[Point]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{}: subsea actuator, linearised (F_c = 0, FREE mode)",
        sc.name
    );
    let trim = crate::output::fixed(u_trim, 9);
    if sc.value_at("plant.u_trim").is_some() {
        let _ = writeln!(s, "trim u_trim = {trim} V (plant.u_trim)");
    } else {
        let _ = writeln!(s, "trim u_trim = u0(y_off) = {trim} V");
    }
    for (i, p) in pts.iter().enumerate() {
        let e = &p.lin.eq;
        let _ = writeln!(
            s,
            "\npoint {} at x1 = {}: y0 = {} mm, p0 = {} MPa, xv0 = {}, u0 = {} V",
            i + 1,
            g(p.x1, 4),
            g(e.y0 * 1e3, 6),
            g(e.p0 * 1e-6, 6),
            g(e.xv0, 5),
            crate::output::fixed(e.u0, 9)
        );
        let _ = writeln!(
            s,
            "  4-state Jacobian, scaled (x1, x2, p/1 MPa, xv):  A | b"
        );
        for r in 0..4 {
            let row: Vec<String> = (0..4)
                .map(|c| format!("{:>12}", g(p.lin.a_scaled[(r, c)], 5)))
                .collect();
            let _ = writeln!(s, "   {} | {:>12}", row.join(" "), g(p.lin.b_scaled[r], 5));
        }
        let ev: Vec<String> = p.lin.eigenvalues().iter().map(|c| cs(*c)).collect();
        let _ = writeln!(s, "  eigenvalues: {}", ev.join(", "));
        let _ = writeln!(s, "  DC gain of x1 per volt: {}", g(p.dc_full, 5));
        let _ = writeln!(
            s,
            "  {:<4} {:>11} {:>11} {:>11} {:>11} {:>10}  poles",
            "", "a21", "a22", "b2", "c2", "DC gain"
        );
        for (name, r) in [("R2", &p.r2), ("D2", &p.d2)] {
            let _ = writeln!(
                s,
                "  {:<4} {:>11} {:>11} {:>11} {:>11} {:>10}  {}, {}",
                name,
                g(r.a21, 5),
                g(r.a22, 5),
                g(r.b2, 5),
                g(r.c2, 4),
                g(r.dc_gain, 4),
                cs(r.poles[0]),
                cs(r.poles[1])
            );
        }
        for (name, f0, k0) in &p.matching {
            let _ = writeln!(
                s,
                "  matching (8) with {}: F0 = [{}, {}], K0 = {}",
                name.to_uppercase(),
                g(f0[0], 4),
                g(f0[1], 4),
                g(*k0, 4)
            );
        }
    }
    if let Some(p) = pts.first() {
        let _ = writeln!(
            s,
            "\nfastest eigenvalue: {} 1/s (the paper's joint RK4 needs h < {} s)",
            cs(p.lin.fastest_eigenvalue()),
            g(2.78 / p.lin.fastest_eigenvalue().norm(), 3)
        );
    }
    let _ = writeln!(s, "\nstatic map (at rest):");
    let _ = writeln!(
        s,
        "  {:>6} {:>9} {:>10} {:>10}",
        "x1", "y mm", "p0 MPa", "u0 V"
    );
    for (x1, y, p, u) in static_map(sc) {
        let _ = writeln!(
            s,
            "  {:>6} {:>9} {:>10} {:>10}",
            g(x1, 3),
            g(y * 1e3, 5),
            g(p * 1e-6, 6),
            crate::output::fixed(u, 5)
        );
    }
    s
}

/// Adds `shift` to a signal table written with the keys of `[reference]`.
fn shift_signal(cmd: &mut toml::Table, shift: f64) -> Result<()> {
    let add = |v: &mut toml::Value| {
        if let Some(x) = v.as_float().or_else(|| v.as_integer().map(|i| i as f64)) {
            *v = (x + shift).into();
        }
    };
    let kind = cmd.get("kind").and_then(toml::Value::as_str).unwrap_or("");
    match kind {
        "constant" => cmd.get_mut("value").into_iter().for_each(add),
        "step" => {
            for k in ["before", "after"] {
                cmd.get_mut(k).into_iter().for_each(add);
            }
        }
        "piecewise" => {
            if let Some(toml::Value::Array(vs)) = cmd.get_mut("values") {
                vs.iter_mut().for_each(add);
            }
        }
        "square" | "sine" | "ramp" => {
            let o = cmd
                .get("offset")
                .and_then(toml::Value::as_float)
                .unwrap_or(0.0);
            cmd.insert("offset".into(), (o + shift).into());
        }
        other => bail!(
            "controller.open_loop.command: cannot move a `{other}` command to the PWL model's \
             input u_c = u - u_trim"
        ),
    }
    Ok(())
}

fn rows(a21: f64, a22: f64) -> toml::Value {
    toml::Value::Array(vec![
        toml::Value::Array(vec![0.0.into(), 1.0.into()]),
        toml::Value::Array(vec![a21.into(), a22.into()]),
    ])
}

/// The scenario file of `sc` with its plant replaced by the D2 model of `pts` (one point per
/// region), for the PWL commands: the joint RK4 solver, `x0 = [x1 of the start, 0]`, the
/// `[controller]` sections kept (an `open_loop` controller replaced by the switch), the §6.3
/// PI and an MRAC section added where missing (the paper's `P_m` and `R = 1`, starting at the
/// ideal gains of the matching condition (8) on D2).
fn write_scenario(
    path: &Path,
    sc: &Scenario,
    pts: &[Point],
    u_trim: f64,
    out: &Path,
) -> Result<()> {
    if pts.len() != sc.l {
        bail!(
            "--write-scenario needs one operating point per region ({} regions, {} --at points)",
            sc.l,
            pts.len()
        );
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut doc: toml::Table = text
        .parse()
        .with_context(|| format!("{}: not TOML", path.display()))?;
    let x1_start = match &sc.plant {
        PlantModel::Actuator(a) => match a.start {
            pwlctl_sim::plant::ActuatorStart::Rest { x1 } => x1,
            pwlctl_sim::plant::ActuatorStart::State(z) => a.adapter.scaled(&z.into())[0],
        },
        PlantModel::Pwl(_) => 0.0,
    };
    let mut plant = toml::Table::new();
    plant.insert("kind".into(), "matrices".into());
    let regions: Vec<toml::Value> = pts
        .iter()
        .map(|p| {
            let mut t = toml::Table::new();
            t.insert("a".into(), rows(p.d2.a21, p.d2.a22));
            t.insert(
                "b".into(),
                toml::Value::Array(vec![0.0.into(), p.d2.b2.into()]),
            );
            t.insert(
                "c".into(),
                toml::Value::Array(vec![0.0.into(), p.d2.c2.into()]),
            );
            toml::Value::Table(t)
        })
        .collect();
    plant.insert("region".into(), toml::Value::Array(regions));
    doc.insert("plant".into(), toml::Value::Table(plant));
    let open_loop = sc.controller.kind == pwlctl_sim::scenario::ControllerKind::OpenLoop;
    if let Some(toml::Value::Table(sim)) = doc.get_mut("simulation") {
        for k in ["method", "substeps", "rtol", "atol"] {
            sim.remove(k);
        }
        // An open-loop command runs in the sampled loop; everything else as the paper.
        sim.insert(
            "solver".into(),
            if open_loop { "sampled" } else { "joint_rk4" }.into(),
        );
        sim.insert(
            "x0".into(),
            toml::Value::Array(vec![x1_start.into(), 0.0.into()]),
        );
    }
    if let Some(toml::Value::Table(ctl)) = doc.get_mut("controller") {
        if let Some(toml::Value::Table(ol)) = ctl.get_mut("open_loop") {
            // The PWL model's input is u_c = u - u_trim: a command in volts becomes
            // base + command - u_trim.
            let base = sc.controller.open_loop.as_ref().map_or(0.0, |o| o.base);
            let shift = base - u_trim;
            ol.insert("base".into(), "zero".into());
            if let Some(toml::Value::Table(cmd)) = ol.get_mut("command") {
                shift_signal(cmd, shift)?;
            }
        }
        if !ctl.contains_key("pid") {
            let mut pid = toml::Table::new();
            pid.insert("integrator".into(), "shared".into());
            let reg: Vec<toml::Value> = (0..sc.l)
                .map(|_| {
                    let mut t = toml::Table::new();
                    t.insert(
                        "kp".into(),
                        toml::Value::Array(vec![6.0.into(), 0.0.into()]),
                    );
                    t.insert(
                        "ki".into(),
                        toml::Value::Array(vec![40.0.into(), 0.0.into()]),
                    );
                    toml::Value::Table(t)
                })
                .collect();
            pid.insert("region".into(), toml::Value::Array(reg));
            ctl.insert("pid".into(), toml::Value::Table(pid));
        }
        if !ctl.contains_key("mrac") {
            let mut mrac = toml::Table::new();
            mrac.insert("sharing".into(), "per_region".into());
            let p = [[[3.0, 1.0], [1.0, 1.0]], [[3.0, 1.0], [1.0, 2.0]]];
            let reg: Vec<toml::Value> = (0..sc.l)
                .map(|i| {
                    let m = p[i.min(1)];
                    let mut t = toml::Table::new();
                    // Start at the ideal gains of the matching condition (8) on D2.
                    if let Some((_, f0, k0)) = pts[i].matching.first() {
                        t.insert(
                            "f0".into(),
                            toml::Value::Array(vec![f0[0].into(), f0[1].into()]),
                        );
                        t.insert("k0".into(), (*k0).into());
                    }
                    t.insert(
                        "p".into(),
                        toml::Value::Array(
                            m.iter()
                                .map(|r| toml::Value::Array(vec![r[0].into(), r[1].into()]))
                                .collect(),
                        ),
                    );
                    toml::Value::Table(t)
                })
                .collect();
            mrac.insert("region".into(), toml::Value::Array(reg));
            ctl.insert("mrac".into(), toml::Value::Table(mrac));
        }
    }
    let mut head = format!(
        "# Written by `pwlctl linearize {} --write-scenario`:\n# the D2 (dominant-pole) PWL model \
         of the subsea actuator, one region per operating point:",
        path.display()
    );
    for p in pts {
        let _ = write!(head, "\n#   x1 = {}", g(p.x1, 4));
        if let Some((_, f0, k0)) = p.matching.first() {
            let _ = write!(
                head,
                " (ideal MRAC gains F0 = [{}, {}], K0 = {})",
                g(f0[0], 4),
                g(f0[1], 4),
                g(*k0, 4)
            );
        }
    }
    head.push_str("\n# states x1 = (y - y_off)/L_s, x2 = v/L_s, input u_c = u - u_trim (volts).\n");
    let body = toml::to_string(&doc).context("cannot write the scenario as TOML")?;
    crate::output::write_atomic(out, (head + &body).as_bytes())?;
    // The written file must load as a scenario.
    Scenario::load(out)?.check()?;
    Ok(())
}

/// Runs the command.
pub fn run(path: &Path, at: &[f64], json: bool, write: Option<&Path>) -> Result<()> {
    let sc = Scenario::load(path)?;
    let at = if at.is_empty() { &DEFAULT_AT[..] } else { at };
    let (u_trim, pts) = points(&sc, at)?;
    if let Some(out) = write {
        write_scenario(path, &sc, &pts, u_trim, out)?;
    }
    if json {
        outln!(
            "{}",
            serde_json::to_string_pretty(
                &pwlctl_studies::output::Provenance::of(
                    &sc,
                    pwlctl_studies::output::Provenance::command_line()
                )
                .attach(to_json(&sc, u_trim, &pts))
            )?
        );
    } else {
        out!("{}", report(&sc, u_trim, &pts));
        if let Some(out) = write {
            outln!("\nWrote the PWL scenario {}", out.display());
        }
    }
    Ok(())
}
