//! Figures: the paper's Figures 7-15 for `reproduce`, and the plots of `run` and `compare`
//! (each as SVG and PNG, drawn by `pwlctl-plot`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use pwlctl_plot::{Decor, Labels};
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::solver::{RunResult, RunStatus};
use pwlctl_sim::trace::Trace;
use pwlctl_studies::reproduce::PresetRun;

fn find(runs: &[PresetRun], case: u8, kind: ControllerKind) -> Option<&PresetRun> {
    runs.iter().find(|r| r.case == case && r.kind == kind)
}

/// The traces of several preset runs, named by controller, and their decoration.
fn group<'a>(rs: &[&'a PresetRun]) -> (Vec<(&'a str, &'a Trace)>, Decor) {
    let list: Vec<(&str, &Trace)> = rs
        .iter()
        .map(|r| (r.kind.as_str(), &r.result.trace))
        .collect();
    let notes = rs
        .iter()
        .filter_map(|r| ended_note(r.kind.as_str(), &r.result))
        .collect();
    let n = rs.first().map_or(1, |r| r.result.trace.n);
    let d = rs.first().map_or_else(Decor::default, |r| {
        decor(&r.scenario, n, compare_markers(&list), notes)
    });
    (list, d)
}

/// Figures 7-15 of the paper for one preset, in `dir/figures/`, with the presets' names and
/// units, `r`, the region threshold, the reference steps and hand-overs marked.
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
    let single = |name: &str, title: &str, r: &PresetRun, window| -> Result<()> {
        let label = title.split(':').next().unwrap_or("");
        let d = decor(
            &r.scenario,
            r.result.trace.n,
            pwlctl_plot::markers(&r.result.trace, ""),
            ended_note(label, &r.result).into_iter().collect(),
        );
        pwlctl_plot::states_with(
            &fig.join(name),
            title,
            &[(label, &r.result.trace)],
            window,
            &d,
        )?;
        Ok(())
    };
    single("fig07_mrac", &format!("MRAC: {tag}"), mrac1, None)?;
    single("fig08_pid", &format!("PID: {tag}"), pid1, None)?;
    single("fig09_switch", &format!("switch: {tag}"), sw1, None)?;
    let (all, d) = group(&[pid1, mrac1, sw1]);
    pwlctl_plot::errors_with(
        &fig.join("fig10_errors"),
        &format!("Errors: {tag}"),
        &all,
        None,
        &d,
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
    pwlctl_plot::states_with(
        &fig.join("case1_states"),
        &format!("All controllers: {tag}"),
        &all,
        None,
        &d,
    )?;
    pwlctl_plot::control_with(
        &fig.join("case1_control"),
        &format!("Control u: {tag}"),
        &all,
        None,
        &d,
    )?;
    pwlctl_plot::params(
        &fig.join("case1_params"),
        &format!("Adaptive parameters: {tag}"),
        &all,
        &d,
    )?;
    pwlctl_plot::timeline(
        &fig.join("case1_timeline"),
        &format!("Regions and stages, switch: {tag}"),
        &sw1.result.trace,
    )?;
    if let (Some(mrac2), Some(sw2), Some(pid2)) = (
        find(runs, 2, ControllerKind::Mrac),
        find(runs, 2, ControllerKind::Switch),
        find(runs, 2, ControllerKind::Pid),
    ) {
        let tag2 = format!("{preset}, Case 2 (r = 10)");
        single("fig14_mrac_case2", &format!("MRAC: {tag2}"), mrac2, None)?;
        single("fig15_switch_case2", &format!("switch: {tag2}"), sw2, None)?;
        let (all2, d2) = group(&[pid2, mrac2, sw2]);
        pwlctl_plot::errors_with(
            &fig.join("case2_errors"),
            &format!("Errors: {tag2}"),
            &all2,
            None,
            &d2,
        )?;
        pwlctl_plot::timeline(
            &fig.join("case2_timeline"),
            &format!("Regions and stages, switch: {tag2}"),
            &sw2.result.trace,
        )?;
    }
    Ok(())
}

/// The decoration of a scenario's time plots: its `[names]` in the axis labels, `r` in the panel
/// of `x1` (the state the examples' `r` sets), the region thresholds on their state, the given
/// marker lines and notes.
pub(crate) fn decor(
    sc: &Scenario,
    n: usize,
    markers: Vec<(String, f64)>,
    notes: Vec<String>,
) -> Decor {
    Decor {
        labels: Some(Labels::from_names(&sc.names, n)),
        markers,
        thresholds: pwlctl_plot::thresholds(&sc.regions),
        reference_on: Some(0),
        notes,
    }
}

/// A note for a run that ended before its horizon (kept in the plots up to its end).
pub(crate) fn ended_note(label: &str, r: &RunResult) -> Option<String> {
    (r.status != RunStatus::Completed).then(|| {
        format!(
            "{label}: {}; plotted up to its end",
            crate::report::status_text(&r.status)
        )
    })
}

/// The plots of `run`: states (four per figure), errors, control, the adaptive parameters
/// `F`, `K` (for MRAC and the switch), the region/stage timeline and the plant's own signals,
/// with the scenario's names and units, `r`, the region thresholds, every reference step and
/// hand-over marked, and a note when the run ended early. Returns the files written.
pub fn run(
    dir: &Path,
    name: &str,
    sc: &Scenario,
    kind: ControllerKind,
    r: &RunResult,
) -> Result<Vec<PathBuf>> {
    let tr = &r.trace;
    if tr.is_empty() {
        return Ok(Vec::new());
    }
    let k = kind.as_str();
    let runs = [(k, tr)];
    let marks = pwlctl_plot::markers(tr, "");
    let d = decor(sc, tr.n, marks, ended_note(k, r).into_iter().collect());
    let mut files = Vec::new();
    files.extend(pwlctl_plot::states_with(
        &dir.join("states"),
        &format!("{name}: {k}"),
        &runs,
        None,
        &d,
    )?);
    files.extend(pwlctl_plot::errors_with(
        &dir.join("errors"),
        &format!("{name}: {k}, errors"),
        &runs,
        None,
        &d,
    )?);
    files.extend(pwlctl_plot::control_with(
        &dir.join("control"),
        &format!("{name}: {k}, control"),
        &runs,
        None,
        &d,
    )?);
    files.extend(pwlctl_plot::params(
        &dir.join("params"),
        &format!("{name}: {k}, adaptive parameters"),
        &runs,
        &d,
    )?);
    let timeline = dir.join("timeline");
    pwlctl_plot::timeline(&timeline, &format!("{name}: {k}, regions and stages"), tr)?;
    files.push(timeline.with_extension("svg"));
    files.push(timeline.with_extension("png"));
    // The plant's own signals (the subsea actuator's physical states, contact mode and applied
    // command; v is x2 of the states plot).
    if tr.plant_signals().iter().any(|s| *s != "v") {
        let plant = dir.join("plant");
        pwlctl_plot::plant(&plant, &format!("{name}: {k}, plant (SI)"), &runs, &["v"])?;
        files.push(plant.with_extension("svg"));
        files.push(plant.with_extension("png"));
    }
    Ok(files)
}

/// The marker lines of several runs: every reference step once (the runs share `r`), every
/// run's hand-overs labelled with its name.
pub(crate) fn compare_markers(list: &[(&str, &Trace)]) -> Vec<(String, f64)> {
    let mut marks: Vec<(String, f64)> = Vec::new();
    for (label, tr) in list {
        for (m, t) in pwlctl_plot::markers(tr, &format!("{label}: ")) {
            if !marks
                .iter()
                .any(|(n, s)| (s - t).abs() < 1e-9 && (n == &m || m.starts_with("r =")))
            {
                marks.push((m, t));
            }
        }
    }
    marks.sort_by(|a, b| a.1.total_cmp(&b.1));
    marks
}

/// The plots of `compare`: the overlay with every reference step and every variant's
/// hand-overs marked, the states, errors, control and adaptive parameters of all variants.
/// Variants that ended early are kept up to their end and named in a note; an axis that
/// their blow-up would stretch turns symmetric-log; a variant identical to an earlier one is
/// named so in the legend. Returns the files written.
pub fn compare(dir: &Path, sc: &Scenario, runs: &[(String, RunResult)]) -> Result<Vec<PathBuf>> {
    let name = &sc.name;
    let kept: Vec<&(String, RunResult)> =
        runs.iter().filter(|(_, r)| !r.trace.is_empty()).collect();
    let list: Vec<(&str, &Trace)> = kept.iter().map(|(l, r)| (l.as_str(), &r.trace)).collect();
    let Some((_, first)) = list.first() else {
        return Ok(Vec::new());
    };
    let mut notes: Vec<String> = kept.iter().filter_map(|(l, r)| ended_note(l, r)).collect();
    let empty: Vec<&str> = runs
        .iter()
        .filter(|(_, r)| r.trace.is_empty())
        .map(|(l, _)| l.as_str())
        .collect();
    if !empty.is_empty() {
        notes.push(format!("no samples to plot: {}", empty.join(", ")));
    }
    let d = decor(sc, first.n, compare_markers(&list), notes);
    let mut files = Vec::new();
    files.extend(pwlctl_plot::overlay_with(
        &dir.join("overlay"),
        &format!("{name}: compare"),
        &list,
        &d,
    )?);
    files.extend(pwlctl_plot::states_with(
        &dir.join("states"),
        &format!("{name}: states"),
        &list,
        None,
        &d,
    )?);
    files.extend(pwlctl_plot::errors_with(
        &dir.join("errors"),
        &format!("{name}: errors"),
        &list,
        None,
        &d,
    )?);
    files.extend(pwlctl_plot::control_with(
        &dir.join("control"),
        &format!("{name}: control"),
        &list,
        None,
        &d,
    )?);
    files.extend(pwlctl_plot::params(
        &dir.join("params"),
        &format!("{name}: adaptive parameters"),
        &list,
        &d,
    )?);
    Ok(files)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;
    use pwlctl_core::Stage;
    use pwlctl_sim::trace::Sample;

    /// A square `r` over 0..8 s (period 4 s: 1, -1 at 2, 1 at 4, -1 at 6), a hand-over at
    /// `handover` if given.
    fn square(handover: Option<usize>) -> Trace {
        let mut tr = Trace::new(1);
        for k in 0..80u32 {
            let t = f64::from(k) * 0.1;
            let r = if (t / 2.0).floor() as i64 % 2 == 0 {
                1.0
            } else {
                -1.0
            };
            tr.push(&Sample {
                t,
                r,
                region: 1,
                ref_region: 1,
                stage: Stage::Pid,
                handover: handover == Some(k as usize),
                u: 0.0,
                u_pid: 0.0,
                u_mrac: 0.0,
                blend: 0.0,
                criterion: None,
                x: &[0.0],
                xm: &[0.0],
                e: &[0.0],
                params: None,
                xhat: None,
                ident: None,
                plant: &[],
            });
        }
        tr
    }

    #[test]
    fn every_step_once_and_every_handover() {
        let (a, b) = (square(Some(10)), square(Some(30)));
        let m = compare_markers(&[("pid", &a), ("switch", &b)]);
        let labels: Vec<&str> = m.iter().map(|(l, _)| l.as_str()).collect();
        // Steps at 2, 4, 6 s (each value twice: -1, 1, -1), marked once although both runs
        // have them; the hand-overs of both runs (t = 1 and 3 s).
        assert_eq!(
            labels,
            [
                "pid: MRAC in region 1",
                "r = -1",
                "switch: MRAC in region 1",
                "r = 1",
                "r = -1"
            ]
        );
        let times: Vec<f64> = m.iter().map(|(_, t)| *t).collect();
        for (t, want) in times.iter().zip([1.0, 2.0, 3.0, 4.0, 6.0]) {
            assert!((t - want).abs() < 1e-9, "{times:?}");
        }
    }
}
