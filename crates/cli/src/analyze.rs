//! `pwlctl analyze`: the stability and design analysis of a scenario (Lemma 4, Theorem 10,
//! eqs. (3), (8), (27)) from `pwlctl-analysis`, plus a simulation of the scenario for the
//! shortest time between region changes.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Result, bail};
use nalgebra::{DMatrix, DVector};
use pwlctl_analysis::{
    Analysis, AnalysisOptions, Constant, Convention, ProjectionBox, ProjectionWeights, RegionInput,
    analyze_regions, projection_constant, tracking_error_bound,
};
use pwlctl_sim::runner;
use pwlctl_sim::scenario::Scenario;
use serde_json::{Value, json};

use crate::report::g;

/// The shortest time between plant region changes in the run, counting from `t = 0` (the
/// paper's `T_0 = min_k (t_k - t_(k-1))` with `t_0` the start), and the change times; `None`
/// when the region never changes.
fn min_dwell(times: &[f64]) -> Option<f64> {
    let mut prev = 0.0;
    let mut best: Option<f64> = None;
    for &t in times {
        let d = t - prev;
        best = Some(best.map_or(d, |b: f64| b.min(d)));
        prev = t;
    }
    best
}

fn inputs(sc: &Scenario) -> Result<Vec<RegionInput>> {
    let Some(m) = &sc.controller.mrac else {
        bail!(
            "{}: controller.mrac: analyze needs the MRAC section (its P_m matrices)",
            sc.file
        );
    };
    let n = sc.n;
    let mut out = Vec::new();
    for i in 0..sc.l {
        let (kp, ki) = match &sc.controller.pid {
            Some(pid) => (pid.region[i].kp.clone(), pid.region[i].ki.clone()),
            None => (vec![0.0; n], vec![0.0; n]),
        };
        out.push(RegionInput {
            am: sc.reference_model.a[i].clone(),
            bm: sc.reference_model.b[i].clone(),
            pm: m.region[i].p.clone(),
            a: sc.plant.a[i].clone(),
            b: sc.plant.b[i].clone(),
            kp: DMatrix::from_row_slice(1, n, &kp),
            ki: DMatrix::from_row_slice(1, n, &ki),
        });
    }
    Ok(out)
}

/// The analysis as the JSON object of the contract, with the run-based checks added.
pub fn analyze(sc: &Scenario) -> Result<(Analysis, Value)> {
    let regions = inputs(sc)?;
    let an = analyze_regions(&regions, &AnalysisOptions::default())
        .map_err(|e| anyhow::anyhow!("{}: {e}", sc.file))?;
    // The run-based checks need a controller that can be built; otherwise they are skipped and
    // the reason is reported.
    let (changes, run_error) = match runner::run(sc, sc.controller.kind) {
        Ok(run) => (
            pwlctl_sim::compare::region_jumps(&run.trace)
                .iter()
                .map(|j| j.t)
                .collect::<Vec<f64>>(),
            None,
        ),
        Err(e) => (Vec::new(), Some(e.to_string())),
    };
    let t0 = if run_error.is_some() {
        None
    } else {
        min_dwell(&changes)
    };
    // Theorem 10 asks T_0 >= T_d(kappa) for some kappa > 0; T_d grows with kappa, so the
    // listed kappa with the smallest T_d decides, under each convention.
    let mut dwell = serde_json::Map::new();
    let mut met_any = false;
    for (name, conv) in [
        ("spectral", Convention::Spectral),
        ("lyapunov", Convention::Lyapunov),
    ] {
        let b = an.set_bounds(conv);
        let best = b
            .dwell_time
            .iter()
            .filter_map(|d| d.t_d.value().map(|t| (d.kappa, t)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let met = match (t0, best) {
            _ if run_error.is_some() => None,
            (None, Some(_)) => Some(true),
            (Some(t0), Some((_, td))) => Some(t0 >= td),
            _ => None,
        };
        met_any |= met == Some(true);
        dwell.insert(
            name.into(),
            json!({"smallest_t_d": best.map(|b| b.1), "kappa": best.map(|b| b.0), "met": met}),
        );
    }
    // The bound (27) over the whole horizon, where its constants exist: c from the projection
    // box with P_F = 1/R_1, P_K = 1/R_2, V(t_0) from the initial error and parameters.
    let mut tracking = serde_json::Map::new();
    if let (Some(m), Some(t0v)) = (&sc.controller.mrac, t0)
        && let Some([lo, hi]) = m.bounds
    {
        let mut boxes = Vec::new();
        let mut v0 = 0.0;
        let x0 = DVector::from_vec(sc.simulation.x0.clone());
        let e0 = -x0;
        let i0 = 0;
        for (i, r) in an.regions.iter().enumerate() {
            let w = ProjectionWeights::from_gains(m.region[i].gamma_f, m.region[i].gamma_k)
                .map_err(|e| anyhow::anyhow!("{}: {e}", sc.file))?;
            boxes.push(ProjectionBox::uniform(&r.matching, lo, hi, w));
            if i == i0 {
                let f0 = m.region[i].f0.clone();
                let ft: f64 = r
                    .matching
                    .f0
                    .iter()
                    .zip(&f0)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum();
                let kt = (r.matching.k0 - m.region[i].k0).powi(2);
                v0 = (e0.transpose() * &regions[i].pm * &e0)[0] + w.p_f * ft + w.p_k * kt;
            }
        }
        if let Ok(c) = projection_constant(&boxes) {
            for (name, conv) in [
                ("spectral", Convention::Spectral),
                ("lyapunov", Convention::Lyapunov),
            ] {
                let horizon = sc.simulation.t_end();
                let v = an
                    .tracking_input(conv, c.c, v0, horizon, t0v, 1.0)
                    .and_then(|inp| tracking_error_bound(&inp).map(|b| (inp, b)));
                tracking.insert(
                    name.into(),
                    match v {
                        Ok((inp, b)) => {
                            json!({"kappa": 1.0, "c": inp.c, "v0": inp.v0, "horizon": inp.horizon,
                            "min_dwell": inp.min_dwell, "g": b.g, "f": b.f, "bound": b.bound,
                            "t_d": b.t_d, "dwell_condition_met": b.dwell_condition_met})
                        }
                        Err(e) => json!({"error": e.to_string()}),
                    },
                );
            }
        }
    }
    let mut v = serde_json::to_value(&an)?;
    if let Value::Object(o) = &mut v {
        o.insert("min_dwell_in_run".into(), json!(t0));
        o.insert("region_changes_in_run".into(), json!(changes));
        o.insert("theorem_condition_met".into(), json!(met_any));
        o.insert("dwell_check".into(), Value::Object(dwell));
        o.insert("tracking_bound".into(), Value::Object(tracking));
        o.insert("scenario".into(), json!(sc.file));
        o.insert("run_error".into(), json!(run_error));
    }
    Ok((an, v))
}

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
        "Analysis of {} ({} states, {} regions)",
        sc.file, sc.n, sc.l
    );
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

/// Loads, analyses and prints.
pub fn run(path: &Path, json_out: bool) -> Result<()> {
    let sc = Scenario::load(path)?;
    let (an, v) = analyze(&sc)?;
    if json_out {
        outln!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        out!("{}", report(&sc, &an, &v));
    }
    Ok(())
}
