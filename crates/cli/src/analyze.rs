//! `pwlctl analyze`: the stability and design analysis of a scenario (Lemma 4, Theorem 10,
//! eqs. (3), (8), (27)) from `pwlctl-analysis`, plus a simulation of the scenario for the
//! shortest time between region changes.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Result;
use nalgebra::DMatrix;
use pwlctl_analysis::{Analysis, Constant};
use pwlctl_sim::scenario::Scenario;
use pwlctl_studies::analyze::analyze;
use serde_json::Value;

use crate::report::g;

fn c(v: Constant) -> String {
    match v {
        Constant::Finite(x) => g(x, 4),
        Constant::Unbounded => "unbounded".into(),
        Constant::Undefined => "undefined".into(),
    }
}

fn eig(v: &[[f64; 2]]) -> String {
    v.iter()
        .map(|[re, im]| {
            if im.abs() < 1e-12 {
                g(*re, 4)
            } else {
                format!(
                    "{} {} {}i",
                    g(*re, 4),
                    if *im < 0.0 { "-" } else { "+" },
                    g(im.abs(), 4)
                )
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn mat(m: &DMatrix<f64>) -> String {
    let rows: Vec<String> = m
        .row_iter()
        .map(|r| {
            format!(
                "[{}]",
                r.iter().map(|v| g(*v, 4)).collect::<Vec<_>>().join(", ")
            )
        })
        .collect();
    format!("[{}]", rows.join(", "))
}

fn is(ok: bool) -> &'static str {
    if ok { "is" } else { "is NOT" }
}

fn verdict(ok: bool) -> &'static str {
    if ok { "ok" } else { "FAIL" }
}

/// The human report.
pub fn report(sc: &Scenario, an: &Analysis, v: &Value) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Analysis of {} ({} state{}, {} region{})",
        sc.file,
        sc.n,
        crate::output::plural(sc.n),
        sc.l,
        crate::output::plural(sc.l)
    );
    if let Some(ws) = v["warnings"].as_array() {
        for w in ws.iter().filter_map(Value::as_str) {
            let _ = writeln!(s, "  [warn] {w}");
        }
    }
    for r in &an.regions {
        let _ = writeln!(s, "\nRegion {}", r.index);
        let _ = writeln!(
            s,
            "  [{}] reference model A_m {} Hurwitz: eigenvalues {}",
            verdict(r.am_hurwitz),
            is(r.am_hurwitz),
            eig(&r.am_eigenvalues)
        );
        let stable = r.plant_eigenvalues.iter().all(|e| e[0] < 0.0);
        let _ = writeln!(
            s,
            "  [info] plant A open loop {}: eigenvalues {}",
            if stable { "stable" } else { "UNSTABLE" },
            eig(&r.plant_eigenvalues)
        );
        let _ = writeln!(
            s,
            "  [{}] PI stage closed loop (region frozen) {}: eigenvalues {}",
            verdict(r.pi_closed_loop_hurwitz),
            if r.pi_closed_loop_hurwitz {
                "stable"
            } else {
                "unstable"
            },
            eig(&r.pi_closed_loop_eigenvalues)
        );
        let _ = writeln!(
            s,
            "  [{}] P_m {} symmetric positive definite: eigenvalues {}",
            verdict(r.p_positive_definite),
            is(r.p_positive_definite),
            r.p_eigenvalues
                .iter()
                .map(|v| g(*v, 4))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(
            s,
            "  [{}] Q implied by P_m, -(A_m^T P + P A_m) = {}, {} positive definite (eigenvalues {})",
            verdict(r.q_implied_pd),
            mat(&r.q_implied),
            is(r.q_implied_pd),
            r.q_implied_eigenvalues
                .iter()
                .map(|v| g(*v, 4))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(
            s,
            "  [info] P_m solves (3) with Q = I? relative residual {} ({})",
            g(r.p_residual_for_q, 3),
            if r.p_residual_for_q < 1e-9 {
                "yes"
            } else {
                "no"
            }
        );
        if let Some(p) = &r.p_for_q {
            let _ = writeln!(
                s,
                "  [info] the P solving (3) for Q = I: {} (residual {})",
                mat(p),
                r.lyapunov_residual.map_or("-".into(), |x| g(x, 2))
            );
        }
        let m = &r.matching;
        let _ = writeln!(
            s,
            "  [{}] matching conditions (8): F_0 = {}, K_0 = {} ({}; residuals {}, {})",
            verdict(m.k0_positive),
            mat(&m.f0),
            g(m.k0, 4),
            if m.exact { "exact" } else { "least squares" },
            g(m.residual.a, 2),
            g(m.residual.b, 2)
        );
        if !m.k0_positive {
            let _ = writeln!(
                s,
                "         K_0 <= 0: the laws (11) with R > 0 adapt in the wrong direction"
            );
        }
        let _ = writeln!(
            s,
            "  [info] ||exp(A_m t)|| <= a exp(-lambda t): spectral a = {}, lambda = {}; lyapunov a = {}, lambda = {}",
            c(r.bounds.spectral.a),
            g(r.bounds.spectral.lambda, 4),
            c(r.bounds.lyapunov.a),
            c(r.bounds.lyapunov.lambda)
        );
    }
    let _ = writeln!(
        s,
        "\nSet: alpha = {}, beta = {}, Delta A_m = {}",
        g(an.alpha, 4),
        g(an.beta, 4),
        g(an.delta_am, 4)
    );
    for (name, b) in [
        ("spectral", &an.bounds.spectral),
        ("lyapunov", &an.bounds.lyapunov),
    ] {
        let td: Vec<String> = b
            .dwell_time
            .iter()
            .map(|d| format!("kappa {}: {} s", g(d.kappa, 2), c(d.t_d)))
            .collect();
        let _ = writeln!(
            s,
            "  {name:<8}: a_m = {}, lambda_m = {}, mu = {}; dwell time T_d (26): {}",
            c(b.a_m),
            c(b.lambda_m),
            c(b.mu),
            td.join(", ")
        );
    }
    if let Some(e) = v["run_error"].as_str() {
        let _ = writeln!(
            s,
            "  [FAIL] the scenario cannot run, so the run-based checks are skipped: {e}"
        );
        return s;
    }
    let status = &v["run_status"];
    if let Some(name) = status["status"].as_str()
        && name != "completed"
    {
        let _ = writeln!(
            s,
            "  [FAIL] the {} run ended early ({}), so the run-based checks (Theorem 10's dwell \
             condition, bound (27)) are not made: `pwlctl run` gives the diagnosis",
            sc.controller.kind.as_str(),
            status_summary(status)
        );
        return s;
    }
    let t0 = v["min_dwell_in_run"].as_f64();
    let _ = writeln!(
        s,
        "  shortest time between plant region changes in a run ({}): {}",
        sc.controller.kind.as_str(),
        t0.map_or("no region change".into(), |t| format!("{} s", g(t, 4)))
    );
    let met = v["theorem_condition_met"].as_bool().unwrap_or(false);
    let _ = writeln!(
        s,
        "  [{}] Theorem 10's dwell condition T_0 >= T_d {}",
        verdict(met),
        if met {
            "holds"
        } else {
            "does not hold: the theorem guarantees nothing for this run"
        }
    );
    if let Some(b) = v["tracking_bound"]["spectral"]["bound"].as_f64() {
        let _ = writeln!(
            s,
            "  [info] bound (27) on ||e||^2 over the run (spectral, kappa = 1): {}",
            g(b, 4)
        );
    }
    s
}

/// `diverged at t = 0.18 s`, `outside_partition at t = 0 s: the reference model's state
/// x_m = [0, 0] lies in no region`, from the run status of the analysis's JSON.
fn status_summary(st: &Value) -> String {
    let name = st["status"].as_str().unwrap_or("?");
    let mut text = match st["t"].as_f64() {
        Some(t) => format!("{name} at t = {} s", crate::report::secs(t)),
        None => name.to_string(),
    };
    if let Some(what) = st["what"].as_str() {
        text += &format!(": {what}");
    }
    if name == "outside_partition" {
        let who = match st["state"].as_str() {
            Some("reference_model") => "the reference model's state x_m",
            Some("controller") => "the plant state x (in the controller's regions)",
            _ => "the plant state x",
        };
        let x: Vec<f64> = st["x"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_f64).collect())
            .unwrap_or_default();
        text += &format!(": {who} = {} lies in no region", crate::report::vector(&x));
    }
    text
}

/// Loads, analyses and prints.
pub fn run(path: &Path, json_out: bool) -> Result<()> {
    let sc = Scenario::load(path)?;
    let (an, v) = analyze(&sc)?;
    let text = report(&sc, &an, &v);
    if text.contains("[FAIL]") {
        crate::exit::flag(crate::exit::CHECK_FAILED);
    }
    if json_out {
        let v = pwlctl_studies::output::Provenance::of(
            &sc,
            pwlctl_studies::output::Provenance::command_line(),
        )
        .attach(v);
        outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        out!("{text}");
    }
    Ok(())
}
