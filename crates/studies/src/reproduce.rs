//! The paper's experiments: the two presets' scenario files (embedded from `examples/paper/`),
//! Tables 3, 4 and 5 computed from their runs, and the paper's own numbers beside them.
//!
//! * Table 3: MSE over every sample of Case 1 (0-40 s), PID, MRAC, switch;
//! * Table 4: MSE over the Case 1 windows `r+1` (`0 <= t <= 1`) and `r-1` (`20 < t <= 21`);
//! * Table 5: MSE over every sample of Case 2 (0-3 s), MRAC and switch.

use std::collections::BTreeMap;

use serde::Serialize;

use pwlctl_sim::metrics::{Window, metrics};
use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Scenario, ScenarioError};
use pwlctl_sim::solver::RunResult;

/// A preset: its name and its two scenario files' text.
#[derive(Debug, Clone, Copy)]
pub struct Preset {
    /// `eq43` or `eq45`.
    pub name: &'static str,
    /// Case 1 scenario (TOML).
    pub case1: &'static str,
    /// Case 2 scenario (TOML).
    pub case2: &'static str,
}

/// The presets, in order.
pub const PRESETS: [Preset; 2] = [
    Preset {
        name: "eq43",
        case1: include_str!("../../../examples/paper/eq43-case1.toml"),
        case2: include_str!("../../../examples/paper/eq43-case2.toml"),
    },
    Preset {
        name: "eq45",
        case1: include_str!("../../../examples/paper/eq45-case1.toml"),
        case2: include_str!("../../../examples/paper/eq45-case2.toml"),
    },
];

/// MSE of `x1` and `x2`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pair {
    /// MSE of `x1`.
    pub x1: f64,
    /// MSE of `x2`.
    pub x2: f64,
}

/// Tables 3, 4 and 5 of one preset (or of the paper).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Tables {
    /// Table 3: controller -> MSE.
    pub table3: BTreeMap<String, Pair>,
    /// Table 4: controller -> window (`r+1`, `r-1`) -> MSE.
    pub table4: BTreeMap<String, BTreeMap<String, Pair>>,
    /// Table 5: controller -> MSE.
    pub table5: BTreeMap<String, Pair>,
}

/// The paper's Tables 3-5 as printed.
pub fn paper_tables() -> Tables {
    let p = |x1, x2| Pair { x1, x2 };
    let t4 = |a: Pair, b: Pair| BTreeMap::from([("r+1".to_string(), a), ("r-1".to_string(), b)]);
    Tables {
        table3: BTreeMap::from([
            ("pid".into(), p(0.616, 0.0655)),
            ("mrac".into(), p(0.0493, 0.1721)),
            ("switch".into(), p(0.0015, 0.0266)),
        ]),
        table4: BTreeMap::from([
            ("pid".into(), t4(p(0.0288, 0.0277), p(0.1101, 0.0518))),
            ("mrac".into(), t4(p(0.0527, 0.0946), p(0.1333, 0.4813))),
            ("switch".into(), t4(p(0.0400, 0.0850), p(0.1040, 0.0361))),
        ]),
        table5: BTreeMap::from([
            ("mrac".into(), p(0.0499, 0.7186)),
            ("switch".into(), p(0.0387, 0.2753)),
        ]),
    }
}

/// One run of a preset.
#[derive(Debug, Clone)]
pub struct PresetRun {
    /// Case 1 or 2.
    pub case: u8,
    /// The controller.
    pub kind: ControllerKind,
    /// The scenario it ran.
    pub scenario: Scenario,
    /// Its result.
    pub result: RunResult,
}

/// The scenario of a preset's case.
///
/// # Errors
/// A [`ScenarioError`] if an embedded file is invalid (a bug: the test suite loads them).
pub fn scenario(p: &Preset, case: u8) -> Result<Scenario, ScenarioError> {
    let (text, file) = match case {
        1 => (p.case1, format!("examples/paper/{}-case1.toml", p.name)),
        _ => (p.case2, format!("examples/paper/{}-case2.toml", p.name)),
    };
    Scenario::from_text(text, &file, None)
}

/// Runs every case and controller of a preset: Case 1 with PID, MRAC and switch; Case 2 with
/// PID, MRAC and switch (Table 5 reports MRAC and switch).
///
/// # Errors
/// As [`scenario`] and [`runner::run`].
pub fn run_preset(p: &Preset) -> Result<Vec<PresetRun>, ScenarioError> {
    let mut out = Vec::new();
    for case in [1u8, 2] {
        let sc = scenario(p, case)?;
        for kind in [
            ControllerKind::Pid,
            ControllerKind::Mrac,
            ControllerKind::Switch,
        ] {
            let result = runner::run(&sc, kind)?;
            out.push(PresetRun {
                case,
                kind,
                scenario: sc.clone(),
                result,
            });
        }
    }
    Ok(out)
}

fn mse(run: &PresetRun, w: &Window) -> Pair {
    match metrics(&run.result.trace, w) {
        Some(m) => Pair {
            x1: m.mse[0],
            x2: m.mse[1],
        },
        None => Pair {
            x1: f64::NAN,
            x2: f64::NAN,
        },
    }
}

/// Tables 3-5 from a preset's runs.
pub fn tables(runs: &[PresetRun]) -> Tables {
    let mut t = Tables {
        table3: BTreeMap::new(),
        table4: BTreeMap::new(),
        table5: BTreeMap::new(),
    };
    for run in runs {
        let k = run.kind.as_str().to_string();
        match run.case {
            1 => {
                t.table3.insert(k.clone(), mse(run, &Window::all()));
                let mut w4 = BTreeMap::new();
                for w in run.scenario.windows.iter().skip(1) {
                    w4.insert(w.name.clone(), mse(run, w));
                }
                t.table4.insert(k, w4);
            }
            _ if run.kind != ControllerKind::Pid => {
                t.table5.insert(k, mse(run, &Window::all()));
            }
            _ => {}
        }
    }
    t
}
