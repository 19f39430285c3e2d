//! Human-readable reports.

use std::fmt::Write;

use pwlctl_sim::metrics::{FigureStatus, Metrics};
use pwlctl_sim::plant::PlantModel;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::solver::{OutsideState, RunResult, RunStatus, Violation};
use pwlctl_studies::reproduce::{Pair, PresetRun, Tables};

/// A time in seconds without the rounding noise of `k dt` (`0.7000000000000001` prints `0.7`).
pub fn secs(t: f64) -> String {
    // `+ 0.0` turns -0 into 0.
    format!("{}", (t * 1e9).round() / 1e9 + 0.0)
}

/// `v` with `sig` significant digits, like C's `%g`.
pub fn g(v: f64, sig: usize) -> String {
    if v == 0.0 {
        // Never `-0`.
        return "0".into();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    let exp = v.abs().log10().floor() as i32;
    if exp < -4 || exp >= sig as i32 {
        format!("{:.*e}", sig - 1, v)
    } else {
        format!("{:.*}", (sig as i32 - 1 - exp).max(0) as usize, v)
    }
}

fn row(s: &mut String, label: &str, ours: Pair, paper: Option<Pair>) {
    for (j, (o, p)) in [
        (ours.x1, paper.map(|p| p.x1)),
        (ours.x2, paper.map(|p| p.x2)),
    ]
    .into_iter()
    .enumerate()
    {
        let (ps, ratio) = match p {
            Some(p) => (format!("{p:>11}"), format!("{:>10}", g(o / p, 3))),
            None => (format!("{:>11}", "-"), format!("{:>10}", "-")),
        };
        let _ = writeln!(
            s,
            "  {:<11} x{}  {:>13}  {ps}  {ratio}",
            if j == 0 { label } else { "" },
            j + 1,
            g(o, 6)
        );
    }
}

/// Tables 3-5 of a preset beside the paper's, with the ratio ours / paper.
pub fn tables(name: &str, t: &Tables, paper: &Tables, runs: &[PresetRun]) -> String {
    let mut s = String::new();
    let head = "  controller        ours (MSE)        paper  ours/paper";
    let _ = writeln!(s, "\n== preset {name} ==");
    let _ = writeln!(
        s,
        "Table 3: MSE over Case 1 (0 <= t <= 40 s, 4001 samples)\n{head}"
    );
    for c in ["pid", "mrac", "switch"] {
        if let Some(o) = t.table3.get(c) {
            row(&mut s, c, *o, paper.table3.get(c).copied());
        }
    }
    let _ = writeln!(
        s,
        "Table 4: MSE over the transient windows of Case 1 (r+1: 0 <= t <= 1 s; r-1: 20 < t <= 21 s)\n{head}"
    );
    for w in ["r+1", "r-1"] {
        for c in ["pid", "mrac", "switch"] {
            if let Some(o) = t.table4.get(c).and_then(|m| m.get(w)) {
                let p = paper.table4.get(c).and_then(|m| m.get(w)).copied();
                row(&mut s, &format!("{c} {w}"), *o, p);
            }
        }
    }
    let _ = writeln!(
        s,
        "Table 5: MSE over Case 2 (r = 10, 0 <= t <= 3 s)\n{head}"
    );
    for c in ["mrac", "switch"] {
        if let Some(o) = t.table5.get(c) {
            row(&mut s, c, *o, paper.table5.get(c).copied());
        }
    }
    for r in runs.iter().filter(|r| r.kind == ControllerKind::Switch) {
        let h = r.result.trace.handovers();
        let text = if h.is_empty() {
            "no region leaves PID".to_string()
        } else {
            h.iter()
                .map(|(t, reg)| format!("region {reg} at t = {} s", secs(*t)))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let _ = writeln!(s, "Switch hand-overs, Case {}: {text}", r.case);
    }
    s
}

/// A step-response figure with three decimals, `never` when it is infinite (not reached, not
/// settled), `-` when there is no value (no step, not computed).
fn figure(v: Option<f64>, st: FigureStatus) -> String {
    match (v, st) {
        (Some(v), _) => crate::output::fixed(v, 3),
        (None, FigureStatus::NotReached | FigureStatus::NotSettled) => "never".into(),
        (None, _) => "-".into(),
    }
}

/// The short metrics table of `pwlctl run`, for a run of `samples` samples (all of them, not
/// only those `r.trace` kept for the plots).
pub fn run(
    sc: &Scenario,
    kind: ControllerKind,
    r: &RunResult,
    samples: usize,
    windows: &[Metrics],
) -> String {
    let mut s = String::new();
    let n = r.trace.n;
    let _ = writeln!(
        s,
        "{} with {}: {} sample{}, {}",
        sc.name,
        kind.as_str(),
        samples,
        if samples == 1 { "" } else { "s" },
        status_text(&r.status)
    );
    let mut head = format!("  {:<12}", "window");
    for j in 1..=n {
        head += &format!(" {:>11}", format!("MSE x{j}"));
    }
    head += &format!(" {:>10} {:>10} {:>10}", "IAE x1", "settle s", "max |u|");
    let _ = writeln!(s, "{head}");
    for m in windows {
        let mut line = format!("  {:<12}", m.window);
        for j in 0..n {
            line += &format!(" {:>11}", g(m.mse.get(j).copied().unwrap_or(f64::NAN), 4));
        }
        line += &format!(
            " {:>10} {:>10} {:>10}",
            g(m.iae.first().copied().unwrap_or(f64::NAN), 4),
            figure(m.settling_time, m.settling_time_status),
            g(m.max_abs_u, 4)
        );
        let _ = writeln!(s, "{line}");
    }
    let h = r.trace.handovers();
    if !h.is_empty() {
        let list: Vec<String> = h
            .iter()
            .map(|(t, reg)| format!("region {reg} at {} s", secs(*t)))
            .collect();
        let _ = writeln!(s, "  hand-overs: {}", list.join(", "));
    }
    let _ = writeln!(s, "  {}", r.chatter.line());
    s
}

/// The warning of a completed run that chattered: which region, how often, and the remedy.
pub fn chatter_warning(c: &pwlctl_sim::chatter::ChatterReport, samples: usize) -> String {
    let chat = |s: &pwlctl_sim::chatter::SignalReport| s.episodes_total > 0;
    let (name, s) = match &c.plant {
        Some(p) if chat(p) => ("plant", p),
        _ if chat(&c.controller) => ("controller's", &c.controller),
        _ => ("reference model's", &c.reference),
    };
    format!(
        "the run chattered: the {name} region changed at {} of {samples} samples, {:.3} s in \
         {} episode{} (`chattering` in summary.json says where). A hysteresis band on the \
         controller's regions (regions.hysteresis) removes the controller's part of it.",
        s.changes,
        s.time_chattering,
        s.episodes_total,
        if s.episodes_total == 1 { "" } else { "s" }
    )
}

/// `completed`, `diverged at t = 1.2 s`, ...
pub fn status_text(st: &RunStatus) -> String {
    match st {
        RunStatus::Completed => "completed".into(),
        RunStatus::Diverged { t } => format!("diverged at t = {} s", secs(*t)),
        RunStatus::OutsidePartition {
            t,
            state,
            x,
            left,
            violated,
        } => outside_text(*t, *state, x, *left, violated),
        RunStatus::StepSizeUnderflow { t } => format!("step size underflow at t = {} s", secs(*t)),
        RunStatus::Chattering { t, events } => format!(
            "chattered ({events} plant events or region crossings in one sample interval, at \
             t = {} s)",
            secs(*t)
        ),
        RunStatus::BudgetExhausted { t, steps } => format!(
            "step budget of {steps} steps exhausted at t = {} s",
            secs(*t)
        ),
        RunStatus::NonFinite { t, what } => {
            format!("{what} became non-finite after t = {} s", secs(*t))
        }
    }
}

/// A vector with 4 significant digits per entry: `[0.3, -1.25e-5]`.
pub fn vector(x: &[f64]) -> String {
    let v: Vec<String> = x.iter().map(|v| g(*v, 4)).collect();
    format!("[{}]", v.join(", "))
}

/// `stopped: the reference model's state x_m = [0, 0] lies in no region at t = 0 s (...)`: which
/// state, its value, the region it left and the half-spaces that exclude it.
fn outside_text(
    t: f64,
    state: OutsideState,
    x: &[f64],
    left: Option<usize>,
    violated: &[Violation],
) -> String {
    let who = match state {
        OutsideState::Plant => "the plant state x",
        OutsideState::Controller => "the plant state x (in the controller's regions)",
        OutsideState::ReferenceModel => "the reference model's state x_m",
    };
    let value = if x.is_empty() {
        String::new()
    } else {
        format!(" = {}", vector(x))
    };
    let mut why = Vec::new();
    let beyond = |v: &Violation| {
        format!(
            "half-space {}, {} beyond its bound",
            v.halfspace,
            g(v.excess, 3)
        )
    };
    match left {
        Some(i) => match violated.iter().find(|v| v.region == i) {
            Some(v) => why.push(format!("it left region {i} across its {}", beyond(v))),
            None => why.push(format!("it was in region {i} at the sample before")),
        },
        None if t == 0.0 => why.push("its initial value".to_string()),
        None => {}
    }
    for v in violated.iter().filter(|v| Some(v.region) != left) {
        why.push(format!(
            "region {} excludes it by its {}",
            v.region,
            beyond(v)
        ));
    }
    let why = if why.is_empty() {
        String::new()
    } else {
        format!(" ({})", why.join("; "))
    };
    format!(
        "stopped: {who}{value} lies in no region at t = {} s{why}",
        secs(t)
    )
}

/// What to try when a run ends early.
pub fn divergence_hint(sc: &Scenario, st: &RunStatus) -> String {
    match st {
        RunStatus::Completed => String::new(),
        RunStatus::OutsidePartition {
            state: OutsideState::ReferenceModel,
            t,
            ..
        } => {
            let start = if *t == 0.0 {
                " x_m starts at 0, which no region covers."
            } else {
                ""
            };
            format!(
                "With reference_model.source = \"reference\" the reference model's own state x_m \
                 picks its region, so the regions must cover x_m's whole path, not only the \
                 plant's.{start} Close the gap in [regions] or set reference_model.source = \
                 \"plant\"."
            )
        }
        RunStatus::OutsidePartition { .. } => {
            "The plant state reached a point that no region covers: the partition has a gap there \
             (regions are closed half-spaces H x <= h; check [regions])."
                .into()
        }
        RunStatus::Chattering { .. } if matches!(sc.plant, PlantModel::Pwl(_)) => {
            "The adaptive solver located more plant region crossings in one sample interval than \
             simulation.max_crossings allows: the state slides along a region boundary (`chattering` \
             in summary.json says where). A hysteresis band on the controller's regions \
             (regions.hysteresis) removes the controller's part of it; the fixed-step solvers \
             (joint_rk4, sampled) follow the sliding to the end."
                .into()
        }
        RunStatus::Chattering { .. } => {
            "The plant bounced on an end stop more often than its guard allows in one sample \
             interval (plant.solver.max_events); check the stop damping zeta_c or the command."
                .into()
        }
        RunStatus::BudgetExhausted { .. } => {
            "The adaptive solver used its step budget (simulation.max_steps): the system is stiff \
             or chatters on a region boundary; raise max_steps, loosen rtol/atol, or use the \
             joint_rk4 solver."
                .into()
        }
        RunStatus::StepSizeUnderflow { .. } => {
            "The adaptive solver could not find a step: the system is very stiff or chatters on a \
             region boundary; try looser rtol/atol or the joint_rk4 solver."
                .into()
        }
        RunStatus::NonFinite { .. } => {
            "The plant stayed finite but the controller's own state did not: an adaptation gain \
             (gamma_f, gamma_k, the identifier's gamma) or an integral gain too large for the \
             number range, or projection bounds too wide to catch it; try smaller gains or \
             tighter [mrac] bounds."
                .into()
        }
        RunStatus::Diverged { .. } => {
            let mut h =
                "Check the plant's stability and the signs of the gains with pwlctl analyze \
                         (MRAC with R > 0 needs K_0 > 0)."
                    .to_string();
            if sc.simulation.solver == pwlctl_sim::scenario::SolverSettings::JointRk4 {
                h += &format!(
                    " With the joint RK4 at dt = {} s, large adaptation gains can also make the \
                     integration itself unstable (on the hydraulic presets with r = 10, R = 30 \
                     diverges at dt = 0.01 and not at dt = 0.001): try a smaller simulation.dt or \
                     solver = \"adaptive\".",
                    pwlctl_sim::scenario::num(sc.simulation.dt)
                );
            }
            h
        }
    }
}

/// The table of `pwlctl compare`.
pub fn compare(sc: &Scenario, rows: &[pwlctl_studies::compare::Row]) -> String {
    let mut s = String::new();
    let n = sc.n;
    let windows: Vec<String> = sc.windows.iter().skip(1).map(|w| w.name.clone()).collect();
    let width = rows
        .iter()
        .map(|r| r.variant.len())
        .max()
        .unwrap_or(7)
        .max(7);
    let _ = writeln!(s, "{}: {} s horizon", sc.name, secs(sc.simulation.t_end()));
    let mut head = format!("  {:<width$}", "variant");
    for j in 1..=n {
        head += &format!(" {:>10}", format!("MSE x{j}"));
    }
    for w in &windows {
        for j in 1..=n {
            head += &format!(" {:>13}", format!("x{j} {w}"));
        }
    }
    head += &format!(" {:>9} {:>8} {:>9}", "IAE x1", "settle", "max|u|");
    let _ = writeln!(s, "{head}");
    for r in rows {
        let mut line = format!("  {:<width$}", r.variant);
        let all = r.window("all");
        for j in 0..n {
            let v = all.and_then(|m| m.mse.get(j).copied());
            line += &format!(" {:>10}", v.map_or_else(|| "-".to_string(), |v| g(v, 3)));
        }
        for w in &windows {
            let m = r.window(w).map(|m| m.mse.as_slice());
            for j in 0..n {
                let v = m.and_then(|m| m.get(j).copied());
                line += &format!(" {:>13}", v.map_or_else(|| "-".to_string(), |v| g(v, 3)));
            }
        }
        line += &format!(
            " {:>9} {:>8} {:>9}",
            all.and_then(|m| m.iae.first().copied())
                .map_or_else(|| "-".to_string(), |v| g(v, 3)),
            all.map_or_else(
                || "-".to_string(),
                |m| figure(m.settling_time, m.settling_time_status)
            ),
            all.map_or_else(|| "-".to_string(), |m| g(m.max_abs_u, 3))
        );
        let _ = writeln!(s, "{line}");
    }
    for r in rows {
        if r.status != RunStatus::Completed {
            let _ = writeln!(
                s,
                "  {}: run ended early ({}). {}",
                r.variant,
                status_text(&r.status),
                divergence_hint(sc, &r.status)
            );
        }
        if !r.handovers.is_empty() {
            let h: Vec<String> = r
                .handovers
                .iter()
                .map(|j| {
                    format!(
                        "region {} at {} s (u jump {})",
                        j.region,
                        secs(j.t),
                        g(j.jump, 2)
                    )
                })
                .collect();
            let _ = writeln!(s, "  {}: hand-overs: {}", r.variant, h.join(", "));
        }
    }
    let _ = writeln!(
        s,
        "  region-change jumps of u (not hand-overs): largest |du| per variant"
    );
    for r in rows {
        let worst = r.region_jumps.iter().fold(0.0f64, |m, j| m.max(j.jump));
        let _ = writeln!(
            s,
            "    {:<width$} {} change{}, max {}",
            r.variant,
            r.region_jumps.len(),
            crate::output::plural(r.region_jumps.len()),
            g(worst, 3)
        );
    }
    s
}
