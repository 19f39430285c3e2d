//! The stability and design analysis of a scenario (Lemma 4, Theorem 10, eqs. (3), (8), (27))
//! from `pwlctl-analysis`, plus a simulation of the scenario for the shortest time between region
//! changes: the data behind `pwlctl analyze`.

use nalgebra::{DMatrix, DVector};
use pwlctl_analysis::{
    Analysis, AnalysisOptions, Convention, ProjectionBox, ProjectionWeights, RegionInput,
    analyze_regions, projection_constant, tracking_error_bound,
};
use pwlctl_sim::format::on_grid;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::{Scenario, ScenarioError};
use pwlctl_sim::solver::RunStatus;
use serde_json::{Value, json};

/// Why a scenario could not be analysed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AnalyzeError {
    /// The scenario lacks what the analysis needs.
    #[error("{0}")]
    Scenario(#[from] ScenarioError),
    /// The analysis itself failed (shapes, a singular system).
    #[error("{0}")]
    Analysis(String),
}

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

fn inputs(sc: &Scenario) -> Result<Vec<RegionInput>, AnalyzeError> {
    let plant = sc.pwl("analyze").map_err(AnalyzeError::Scenario)?;
    let Some(m) = &sc.controller.mrac else {
        return Err(AnalyzeError::Scenario(sc.error(
            "controller.mrac",
            "analyze needs the MRAC section (its P_m matrices)",
        )));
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
            a: plant.a[i].clone(),
            b: plant.b[i].clone(),
            kp: DMatrix::from_row_slice(1, n, &kp),
            ki: DMatrix::from_row_slice(1, n, &ki),
        });
    }
    Ok(out)
}

/// The analysis as the JSON object of the contract, with the run-based checks added.
pub fn analyze(sc: &Scenario) -> Result<(Analysis, Value), AnalyzeError> {
    let regions = inputs(sc)?;
    let an = analyze_regions(&regions, &AnalysisOptions::default())
        .map_err(|e| AnalyzeError::Analysis(format!("{}: {e}", sc.file)))?;
    // The run-based checks need a controller that can be built; otherwise they are skipped and
    // the reason is reported.
    let (changes, run_error, run_status) = match runner::run(sc, sc.controller.kind) {
        Ok(run) => (
            crate::compare::region_jumps(&run.trace)
                .iter()
                .map(|j| j.t)
                .collect::<Vec<f64>>(),
            None,
            Some(run.status),
        ),
        Err(e) => (Vec::new(), Some(e.to_string()), None),
    };
    // A run that ended early (diverged, a state in no region) tells nothing about the dwell
    // time of the closed loop: the run-based checks are not made on it.
    let ended_early = run_status
        .as_ref()
        .is_some_and(|s| *s != RunStatus::Completed);
    let t0 = if run_error.is_some() || ended_early {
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
            _ if run_error.is_some() || ended_early => None,
            (None, Some(_)) => Some(true),
            (Some(t0), Some((_, td))) => Some(t0 >= td),
            _ => None,
        };
        met_any |= met == Some(true);
        // `null` is "no value"; the status says which absence (docs/scenario-format.md).
        let td_status = if best.is_some() {
            "ok"
        } else if b.dwell_time.iter().any(|d| d.t_d.state() == "unbounded") {
            "unbounded"
        } else {
            "undefined"
        };
        let met_status = match met {
            Some(_) => "ok",
            None if run_error.is_some() => "run_failed",
            None => "no_finite_t_d",
        };
        dwell.insert(
            name.into(),
            json!({"smallest_t_d": best.map(|b| b.1), "smallest_t_d_status": td_status,
                   "kappa": best.map(|b| b.0), "kappa_status": td_status,
                   "met": met, "met_status": met_status}),
        );
    }
    // The bound (27) over the whole horizon, where its constants exist: c from the projection
    // box with P_F = 1/R_1, P_K = 1/R_2, V(t_0) from the initial error and parameters.
    let mut tracking = serde_json::Map::new();
    if let (Some(m), Some(t0v), false) = (&sc.controller.mrac, t0, ended_early)
        && let Some([lo, hi]) = m.bounds
    {
        let mut boxes = Vec::new();
        let mut v0 = 0.0;
        let x0 = DVector::from_vec(sc.simulation.x0.clone());
        let e0 = -x0;
        let i0 = 0;
        for (i, r) in an.regions.iter().enumerate() {
            let w = ProjectionWeights::from_gains(m.region[i].gamma_f, m.region[i].gamma_k)
                .map_err(|e| AnalyzeError::Analysis(format!("{}: {e}", sc.file)))?;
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
    let mut v = serde_json::to_value(&an).map_err(|e| AnalyzeError::Analysis(e.to_string()))?;
    if let Value::Object(o) = &mut v {
        let dt = sc.simulation.dt;
        o.insert("min_dwell_in_run".into(), json!(t0.map(|t| on_grid(t, dt))));
        let dwell_status = match (&run_error, t0) {
            (Some(_), _) => "run_failed",
            (None, None) => "no_region_change",
            (None, Some(_)) => "ok",
        };
        o.insert("min_dwell_in_run_status".into(), json!(dwell_status));
        let changes: Vec<f64> = changes.iter().map(|t| on_grid(*t, dt)).collect();
        o.insert("region_changes_in_run".into(), json!(changes));
        o.insert("theorem_condition_met".into(), json!(met_any));
        o.insert("dwell_check".into(), Value::Object(dwell));
        o.insert("tracking_bound".into(), Value::Object(tracking));
        o.insert("scenario".into(), json!(sc.file));
        o.insert("run_error".into(), json!(run_error));
        o.insert("run_status".into(), json!(run_status));
        o.insert("warnings".into(), json!(warnings(sc)));
    }
    Ok((an, v))
}

/// What the analysis assumes and the scenario does not give: an affine offset `c_i` of the
/// plant (the analysis is of `x' = A_i x + b_i u`, the paper's eq. (1)), and the scenario's own
/// warnings ([`Scenario::warnings`]).
pub fn warnings(sc: &Scenario) -> Vec<String> {
    let mut out = Vec::new();
    if let Ok(p) = sc.pwl("analyze") {
        for (i, c) in p.c.iter().enumerate() {
            if c.iter().any(|v| *v != 0.0) {
                let v: Vec<String> = c.iter().map(|v| pwlctl_sim::scenario::num(*v)).collect();
                out.push(format!(
                    "plant.region[{i}].c = [{}] is not zero: the analysis (Lyapunov pairs, \
                     matching conditions (8), Theorem 10 and bound (27)) is of the paper's \
                     x' = A_i x + b_i u and ignores the offset c_i, which moves the plant's \
                     equilibria; only the run-based checks include it",
                    v.join(", ")
                ));
            }
        }
    }
    out.extend(sc.warnings());
    out
}
