//! Figures: the paper's Figures 7-15 for `reproduce`, and the plots of `run` and `compare`
//! (each as SVG and PNG, drawn by `pwlctl-plot`).

use std::path::Path;

use anyhow::{Context, Result};
use pwlctl_sim::scenario::ControllerKind;
use pwlctl_sim::solver::RunResult;
use pwlctl_sim::trace::Trace;
use pwlctl_studies::reproduce::PresetRun;

const HYDRAULIC: [&str; 2] = ["x1 (piston position)", "x2 (piston velocity)"];

fn find(runs: &[PresetRun], case: u8, kind: ControllerKind) -> Option<&Trace> {
    runs.iter()
        .find(|r| r.case == case && r.kind == kind)
        .map(|r| &r.result.trace)
}

/// Figures 7-15 of the paper for one preset, in `dir/figures/`.
pub fn reproduce(dir: &Path, preset: &str, runs: &[PresetRun]) -> Result<()> {
    let fig = dir.join("figures");
    std::fs::create_dir_all(&fig).with_context(|| format!("cannot create {}", fig.display()))?;
    let (Some(pid1), Some(mrac1), Some(sw1)) = (
        find(runs, 1, ControllerKind::Pid),
        find(runs, 1, ControllerKind::Mrac),
        find(runs, 1, ControllerKind::Switch),
    ) else {
        return Ok(());
    };
    let tag = format!("{preset}, Case 1 (r = +1 then -1 at t = 20 s)");
    let all = [("pid", pid1), ("mrac", mrac1), ("switch", sw1)];
    let single = |name: &str, title: &str, tr: &Trace, window| {
        pwlctl_plot::states(
            &fig.join(name),
            title,
            &[(title.split(':').next().unwrap_or(""), tr)],
            &HYDRAULIC,
            window,
        )
    };
    single("fig07_mrac", &format!("MRAC: {tag}"), mrac1, None)?;
    single("fig08_pid", &format!("PID: {tag}"), pid1, None)?;
    single("fig09_switch", &format!("switch: {tag}"), sw1, None)?;
    pwlctl_plot::errors(
        &fig.join("fig10_errors"),
        &format!("Errors: {tag}"),
        &all,
        None,
    )?;
    let zoom = Some((0.0, 2.0));
    single(
        "fig11_pid_transient",
        &format!("PID: {tag}, transient"),
        pid1,
        zoom,
    )?;
    single(
        "fig12_mrac_transient",
        &format!("MRAC: {tag}, transient"),
        mrac1,
        zoom,
    )?;
    single(
        "fig13_switch_transient",
        &format!("switch: {tag}, transient"),
        sw1,
        zoom,
    )?;
    pwlctl_plot::states(
        &fig.join("case1_states"),
        &format!("All controllers: {tag}"),
        &all,
        &HYDRAULIC,
        None,
    )?;
    pwlctl_plot::control(
        &fig.join("case1_control"),
        &format!("Control u: {tag}"),
        &all,
        None,
    )?;
    pwlctl_plot::timeline(
        &fig.join("case1_timeline"),
        &format!("Regions and stages, switch: {tag}"),
        sw1,
    )?;
    if let (Some(mrac2), Some(sw2), Some(pid2)) = (
        find(runs, 2, ControllerKind::Mrac),
        find(runs, 2, ControllerKind::Switch),
        find(runs, 2, ControllerKind::Pid),
    ) {
        let tag2 = format!("{preset}, Case 2 (r = 10)");
        single("fig14_mrac_case2", &format!("MRAC: {tag2}"), mrac2, None)?;
        single("fig15_switch_case2", &format!("switch: {tag2}"), sw2, None)?;
        let all2 = [("pid", pid2), ("mrac", mrac2), ("switch", sw2)];
        pwlctl_plot::errors(
            &fig.join("case2_errors"),
            &format!("Errors: {tag2}"),
            &all2,
            None,
        )?;
        pwlctl_plot::timeline(
            &fig.join("case2_timeline"),
            &format!("Regions and stages, switch: {tag2}"),
            sw2,
        )?;
    }
    Ok(())
}

fn labels(n: usize) -> Vec<String> {
    (1..=n).map(|j| format!("x{j}")).collect()
}

/// The plots of `run`: states, errors, control and (for a switch) the region/stage timeline.
pub fn run(dir: &Path, name: &str, kind: ControllerKind, r: &RunResult) -> Result<()> {
    let tr = &r.trace;
    if tr.is_empty() {
        return Ok(());
    }
    let l = labels(tr.n);
    let l: Vec<&str> = l.iter().map(String::as_str).collect();
    let k = kind.as_str();
    let runs = [(k, tr)];
    pwlctl_plot::states(
        &dir.join("states"),
        &format!("{name}: {k}"),
        &runs,
        &l,
        None,
    )?;
    pwlctl_plot::errors(
        &dir.join("errors"),
        &format!("{name}: {k}, errors"),
        &runs,
        None,
    )?;
    pwlctl_plot::control(
        &dir.join("control"),
        &format!("{name}: {k}, control"),
        &runs,
        None,
    )?;
    pwlctl_plot::timeline(
        &dir.join("timeline"),
        &format!("{name}: {k}, regions and stages"),
        tr,
    )?;
    // The plant's own signals (the subsea actuator's physical states, contact mode and applied
    // command; v is x2 of the states plot).
    pwlctl_plot::plant(
        &dir.join("plant"),
        &format!("{name}: {k}, plant (SI)"),
        &runs,
        &["v"],
    )?;
    Ok(())
}

/// The overlay plot of `compare`, with every variant's hand-overs marked.
/// Runs that ended early are left out of the plots: their blow-up would stretch every axis (the
/// table says how they ended).
pub fn compare(dir: &Path, name: &str, runs: &[(String, RunResult)]) -> Result<()> {
    let list: Vec<(&str, &Trace)> = runs
        .iter()
        .filter(|(_, r)| {
            !r.trace.is_empty() && r.status == pwlctl_sim::solver::RunStatus::Completed
        })
        .map(|(l, r)| (l.as_str(), &r.trace))
        .collect();
    if list.is_empty() {
        return Ok(());
    }
    let mut marks: Vec<(String, f64)> = Vec::new();
    for (label, tr) in &list {
        for (m, t) in pwlctl_plot::markers(tr, &format!("{label}: ")) {
            if !marks
                .iter()
                .any(|(n, s)| n == &m || (m.starts_with("r =") && (s - t).abs() < 1e-9))
            {
                marks.push((m, t));
            }
        }
    }
    let marks: Vec<(&str, f64)> = marks.iter().map(|(l, t)| (l.as_str(), *t)).collect();
    pwlctl_plot::overlay(
        &dir.join("overlay"),
        &format!("{name}: compare"),
        &list,
        &marks,
    )?;
    let l = labels(list[0].1.n);
    let l: Vec<&str> = l.iter().map(String::as_str).collect();
    pwlctl_plot::states(
        &dir.join("states"),
        &format!("{name}: states"),
        &list,
        &l,
        None,
    )?;
    pwlctl_plot::errors(&dir.join("errors"), &format!("{name}: errors"), &list, None)?;
    pwlctl_plot::control(
        &dir.join("control"),
        &format!("{name}: control"),
        &list,
        None,
    )?;
    Ok(())
}
