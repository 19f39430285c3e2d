//! `pwlctl sweep`: parameter sweeps and Monte Carlo studies (`docs/studies.md`), their shards
//! and merges, the rerun of one run, and `pwlctl robustness` as a preset of a study.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use pwlctl_plot::study::{BoxPanel, LinePanel, WinMap};
use pwlctl_sim::metrics::metrics;
use pwlctl_sim::scenario::Scenario;
use pwlctl_sim::solver::RunStatus;
use pwlctl_studies::output::{Provenance, RunFacts, run_summary};
use pwlctl_studies::study::results::VariantSummary;
use pwlctl_studies::study::results::winner;
use pwlctl_studies::study::{RunRow, Source, Study, Summary, join, read_csv, summarize, write_csv};
use rayon::prelude::*;

use crate::output::{OutDir, write_atomic, wrote};
use crate::report;

/// `pwlctl sweep`.
#[derive(clap::Args)]
pub struct SweepArgs {
    /// The study file (TOML; see docs/studies.md). With --merge, optional: it overrides the
    /// study file named in the shards' study.json.
    study: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(short, long, allow_negative_numbers = true)]
    jobs: Option<usize>,
    /// Output folder (default: out/sweep/<name>; a rerun: out/sweep/<name>/run-<I>).
    #[arg(short, long)]
    out: Option<PathBuf>,
    /// Overwrite files in the output folder that pwlctl did not write (see the folder's
    /// .pwlctl-manifest.json).
    #[arg(short, long)]
    force: bool,
    /// Run only the runs whose index is K mod N (K/N, 0 <= K < N), for a batch scheduler;
    /// join the shards' folders with --merge.
    #[arg(long, value_name = "K/N")]
    shard: Option<String>,
    /// Print study.json on stdout instead of the table (the files are written as well).
    #[arg(long)]
    json: bool,
    /// Join the folders of the shards of one study into --out (runs.csv, study.json, figures).
    #[arg(long, num_args = 1.., value_name = "DIR", conflicts_with_all = ["shard", "rerun"])]
    merge: Vec<PathBuf>,
    /// Rerun run I alone, with its full trace, summary and plots.
    #[arg(long, value_name = "I", allow_negative_numbers = true)]
    rerun: Option<usize>,
    /// With --rerun: also write that run as a scenario file.
    #[arg(long, value_name = "FILE", requires = "rerun")]
    export_scenario: Option<PathBuf>,
}

/// Runs `pwlctl sweep`.
pub fn main(a: SweepArgs) -> Result<()> {
    if !a.merge.is_empty() {
        return merge(a.study.as_deref(), &a.merge, a.out, a.json, a.force);
    }
    let Some(path) = a.study.as_deref() else {
        bail!("sweep: give a study file (or --merge DIR...)");
    };
    if let Some(i) = a.rerun {
        return rerun(
            path,
            i,
            a.out,
            a.export_scenario.as_deref(),
            a.json,
            a.force,
        );
    }
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    let st = Study::load(path)?;
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from(format!("out/sweep/{}", st.name)));
    sweep(&st, shard, a.jobs, &out, a.json, a.force)
}

fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let parsed = s.split_once('/').and_then(|(k, n)| {
        Some((
            k.trim().parse::<usize>().ok()?,
            n.trim().parse::<usize>().ok()?,
        ))
    });
    match parsed {
        Some((k, n)) if n >= 1 && k < n => Ok((k, n)),
        _ => bail!("--shard: expected K/N with 0 <= K < N (0/4, 1/4, ...), found `{s}`"),
    }
}

/// A progress bar on stderr with the rate and the ETA, hidden unless stderr is a terminal.
fn progress(len: usize, what: &str) -> indicatif::ProgressBar {
    let target = if std::io::stderr().is_terminal() {
        indicatif::ProgressDrawTarget::stderr()
    } else {
        indicatif::ProgressDrawTarget::hidden()
    };
    let pb = indicatif::ProgressBar::with_draw_target(Some(len as u64), target);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg} [{bar:32}] {pos}/{len} runs, {per_sec}, ETA {eta}",
    ) {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

/// Runs the study (or one shard of it) and writes its files to `out`.
pub fn sweep(
    st: &Study,
    shard: Option<(usize, usize)>,
    jobs: Option<usize>,
    out: &Path,
    json: bool,
    force: bool,
) -> Result<()> {
    let dir = OutDir::open(out, force)?;
    dir.check(&["runs.csv", "study.json"])?;
    let indices: Vec<usize> = (0..st.runs())
        .filter(|i| shard.is_none_or(|(k, n)| i % n == k))
        .collect();
    let rows = run_rows(st, &indices, jobs)?;
    let shard = shard.map(|(k, n)| format!("{k}/{n}"));
    write_outputs(st, &rows, shard, dir, json)
}

/// The rows of `indices`, with a progress bar.
pub fn run_rows(st: &Study, indices: &[usize], jobs: Option<usize>) -> Result<Vec<RunRow>> {
    let pb = progress(indices.len(), &st.name);
    let rows = st.run_many(indices, jobs, &|| pb.inc(1));
    pb.finish();
    Ok(rows?)
}

/// `runs.csv` and `study.json` of `rows` in the staging folder of `dir`; the figures too
/// unless `figs` is false. Returns the summary.
fn write_study(
    st: &Study,
    rows: &[RunRow],
    shard: Option<String>,
    dir: &OutDir,
    figs: bool,
) -> Result<Summary> {
    let csv = dir.path("runs.csv")?;
    let f = crate::output::AtomicFile::create(&csv)?;
    {
        let mut w = std::io::BufWriter::new(f.file());
        write_csv(st, rows, &mut w).with_context(|| format!("cannot write {}", csv.display()))?;
        std::io::Write::flush(&mut w).with_context(|| format!("cannot write {}", csv.display()))?;
    }
    f.commit()?;
    let mut sum = summarize(st, rows, shard);
    sum.provenance.command = Provenance::command_line();
    let doc = serde_json::to_string_pretty(&sum)? + "\n";
    write_atomic(&dir.path("study.json")?, doc.as_bytes())?;
    if figs {
        figures(st, rows, &sum, dir.stage())?;
    }
    Ok(sum)
}

fn write_outputs(
    st: &Study,
    rows: &[RunRow],
    shard: Option<String>,
    dir: OutDir,
    json: bool,
) -> Result<()> {
    let sum = write_study(st, rows, shard.clone(), &dir, shard.is_none())?;
    let doc = serde_json::to_string_pretty(&sum)? + "\n";
    let out = dir.dir().to_path_buf();
    let files = dir.commit()?;
    if json {
        out!("{doc}");
    } else {
        out!("{}", table(st, &sum));
        outln!(
            "Wrote {}{} to {}",
            wrote(&files),
            if shard.is_none() {
                ""
            } else {
                " (a shard: figures come with --merge)"
            },
            out.display()
        );
    }
    let failed: usize = sum.variants.iter().map(|v| v.failures).sum();
    if let Some(first) = rows.iter().find(|r| r.status == "error")
        && rows.iter().all(|r| r.status == "error")
    {
        eprintln!(
            "warning: no run could be built (a key path or value the scenario rejects?); run {}: {}",
            first.index, first.error
        );
    } else if failed > 0 {
        eprintln!(
            "note: {failed} of {} runs did not complete (status and error columns of runs.csv)",
            rows.len()
        );
    }
    Ok(())
}

fn table(st: &Study, sum: &Summary) -> String {
    let n = st.base.n;
    let mut s = format!(
        "{}: {} runs ({} points x {} variants{}), seed {}; ranked by {}\n",
        st.name,
        sum.runs,
        sum.points,
        st.variants.len(),
        sum.shard.as_ref().map_or(String::new(), |k| format!(
            ", shard {k} of {} runs",
            sum.runs_total
        )),
        st.seed,
        sum.rank
    );
    s += &format!(
        "  {:<28} {:>6} {:>9} {:>10}",
        "variant", "wins", "failures", "errors"
    );
    for j in 1..=n {
        s += &format!(" {:>14}", format!("median {} x{j}", st.metric));
    }
    s += &format!(" {:>8} {:>8}\n", "best", "worst");
    for v in &sum.variants {
        s += &format!(
            "  {:<28} {:>6} {:>9} {:>10}",
            v.variant, v.wins, v.failures, v.errors
        );
        for j in 1..=n {
            let c = format!("{}.x{j}", sum.rank);
            let m = v
                .metrics
                .iter()
                .find(|m| m.column == c)
                .map_or(f64::NAN, |m| m.median);
            s += &format!(" {:>14}", report::g(m, 3));
        }
        let pick = |p: Option<pwlctl_studies::study::results::Pick>| {
            p.map_or_else(|| "-".to_string(), |p| format!("#{}", p.index))
        };
        s += &format!(" {:>8} {:>8}\n", pick(v.best), pick(v.worst));
    }
    s += &format!(
        "  (wins: points where a variant beat every other on {} of every state; best/worst: runs \
         by the sum over the states)\n",
        sum.rank
    );
    s
}

use crate::output::file_label;

/// The figures of a study in `out`: the ranking metric against each numeric grid axis (median
/// over the other axes and the samples), box plots per variant when there are random samples,
/// the win map of a two-axis grid, and each variant's best and worst runs overlaid (rerun with
/// their traces).
///
/// The figures are independent of each other, so they are made in parallel on the study's
/// thread pool: they are the study's serial part after its runs, which limits its Monte Carlo
/// rate (issue 9). When several fail, the summary figures' error is reported first, then the
/// variants' in their order.
fn figures(st: &Study, rows: &[RunRow], sum: &Summary, out: &Path) -> Result<()> {
    let (summary, variants) = rayon::join(
        || summary_figures(st, rows, sum, out),
        || {
            sum.variants
                .par_iter()
                .map(|v| best_worst(st, sum, v, out))
                .collect::<Vec<_>>()
        },
    );
    summary?;
    variants.into_iter().collect()
}

/// The figures made from the rows: metric against each grid parameter, box plots, win map.
fn summary_figures(st: &Study, rows: &[RunRow], sum: &Summary, out: &Path) -> Result<()> {
    let nv = st.variants.len();
    let rank = st.rank_columns();
    let names = st.metric_columns();
    let grid: Vec<(usize, &pwlctl_studies::study::Param)> = st
        .params
        .iter()
        .filter(|p| p.is_grid())
        .enumerate()
        .collect();
    let coords: Vec<Vec<usize>> = (0..st.points()).map(|p| st.point(p).0.coords).collect();
    let median = |mut v: Vec<f64>| {
        v.retain(|x| x.is_finite());
        v.sort_by(f64::total_cmp);
        pwlctl_studies::study::results::quantile(&v, 0.5)
    };
    for (axis, p) in &grid {
        let Source::Grid(vals) = &p.source else {
            continue;
        };
        let xs: Option<Vec<f64>> = vals
            .iter()
            .map(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
            .collect();
        let Some(xs) = xs else { continue };
        let panels: Vec<LinePanel> = rank
            .iter()
            .map(|&k| LinePanel {
                y_label: format!(
                    "median {}",
                    pwlctl_plot::metric_label(&names[k], &st.base.names)
                ),
                lines: (0..nv)
                    .map(|v| {
                        let pts = xs
                            .iter()
                            .enumerate()
                            .map(|(c, &x)| {
                                let ys = rows
                                    .iter()
                                    .filter(|r| {
                                        r.index % nv == v
                                            && r.completed()
                                            && coords[r.point][*axis] == c
                                    })
                                    .filter_map(|r| r.metrics[k])
                                    .collect();
                                (x, median(ys))
                            })
                            .collect();
                        (st.variants[v].label.clone(), pts)
                    })
                    .collect(),
            })
            .collect();
        let log_x = pwlctl_plot::study::wants_log(xs.iter().copied());
        pwlctl_plot::study::metric_lines(
            &out.join(format!("metric_vs_{}", file_label(&p.name))),
            &format!("{}: {} against {}", st.name, sum.rank, p.name),
            &p.name,
            &panels,
            log_x,
        )?;
    }
    if st.samples > 1 {
        let panels: Vec<BoxPanel> = rank
            .iter()
            .map(|&k| BoxPanel {
                y_label: pwlctl_plot::metric_label(&names[k], &st.base.names),
                groups: (0..nv)
                    .map(|v| {
                        let vals = rows
                            .iter()
                            .filter(|r| r.index % nv == v && r.completed())
                            .filter_map(|r| r.metrics[k])
                            .collect();
                        (st.variants[v].label.clone(), vals)
                    })
                    .collect(),
            })
            .collect();
        pwlctl_plot::study::box_plots(
            &out.join("boxplots"),
            &format!(
                "{}: {} over {} samples per point",
                st.name, sum.rank, st.samples
            ),
            &panels,
        )?;
    }
    if grid.len() == 2 && nv >= 2 {
        let ticks = |p: &pwlctl_studies::study::Param| match &p.source {
            Source::Grid(v) => v
                .iter()
                .map(pwlctl_studies::study::exec::value_cell)
                .collect(),
            Source::Random(_) => vec![],
        };
        let (px, py) = (grid[0].1, grid[1].1);
        let (x_ticks, y_ticks): (Vec<String>, Vec<String>) = (ticks(px), ticks(py));
        let mut counts = vec![vec![vec![0usize; nv]; x_ticks.len()]; y_ticks.len()];
        let mut by_point: std::collections::BTreeMap<usize, Vec<&RunRow>> = Default::default();
        for r in rows {
            by_point.entry(r.point).or_default().push(r);
        }
        for (p, rs) in &by_point {
            if let Some(w) = winner(st, rs) {
                let c = &coords[*p];
                counts[c[1]][c[0]][w] += 1;
            }
        }
        let cells = counts
            .iter()
            .map(|row| {
                row.iter()
                    .map(|c| {
                        let best = c.iter().copied().max().unwrap_or(0);
                        let top: Vec<usize> = (0..nv).filter(|&v| c[v] == best).collect();
                        (best > 0 && top.len() == 1).then(|| top[0])
                    })
                    .collect()
            })
            .collect();
        pwlctl_plot::study::win_map(
            &out.join("win_map"),
            &format!("{}: winner by {} (most samples)", st.name, sum.rank),
            &WinMap {
                x_label: px.name.clone(),
                y_label: py.name.clone(),
                x_ticks,
                y_ticks,
                variants: st.variants.iter().map(|v| v.label.clone()).collect(),
                cells,
            },
        )?;
    }
    Ok(())
}

/// Variant `v`'s best and worst runs, rerun with their traces, in one overlay figure.
fn best_worst(st: &Study, sum: &Summary, v: &VariantSummary, out: &Path) -> Result<()> {
    {
        let (Some(b), Some(w)) = (v.best, v.worst) else {
            return Ok(());
        };
        let best = st.run_index(b.index, true)?;
        let worst = st.run_index(w.index, true)?;
        let (Some(rb), Some(rw)) = (best.result, worst.result) else {
            return Ok(());
        };
        let lb = format!("best: run {}", b.index);
        let lw = format!("worst: run {}", w.index);
        let (list, ends) = if b.index == w.index {
            (vec![(lb.as_str(), &rb.trace)], vec![(lb.as_str(), &rb)])
        } else {
            (
                vec![(lb.as_str(), &rb.trace), (lw.as_str(), &rw.trace)],
                vec![(lb.as_str(), &rb), (lw.as_str(), &rw)],
            )
        };
        let notes = ends
            .iter()
            .filter_map(|(l, r)| crate::figures::ended_note(l, r))
            .collect();
        let d = crate::figures::decor(
            &st.base,
            st.base.n,
            crate::figures::compare_markers(&list),
            notes,
        );
        pwlctl_plot::overlay_with(
            &out.join(format!("best_worst_{}", file_label(&v.variant))),
            &format!("{}: {}, best and worst by {}", st.name, v.variant, sum.rank),
            &list,
            &d,
        )?;
    }
    Ok(())
}

/// Reruns run `i` of the study at `path` and writes its trace, summary.json, row.csv (the
/// header and the row of runs.csv) and plots; optionally exports it as a scenario file.
pub fn rerun(
    path: &Path,
    i: usize,
    out: Option<PathBuf>,
    export: Option<&Path>,
    json: bool,
    force: bool,
) -> Result<()> {
    let st = Study::load(path)?;
    let out = out.unwrap_or_else(|| PathBuf::from(format!("out/sweep/{}/run-{i}", st.name)));
    let dir = OutDir::open(&out, force)?;
    dir.check(&["row.csv", "trace.csv", "summary.json"])?;
    let o = st.run_index(i, true)?;
    let mut row_csv = Vec::new();
    write_csv(&st, std::slice::from_ref(&o.row), &mut row_csv)
        .with_context(|| format!("cannot write {}", out.join("row.csv").display()))?;
    write_atomic(&dir.path("row.csv")?, &row_csv)?;
    if let Some(e) = export {
        let text = st.export_scenario(i)?;
        write_atomic(e, text.as_bytes())?;
    }
    let (Some(sc), Some(result)) = (&o.scenario, &o.result) else {
        // The row says why; it is written, the folder's other earlier files are kept.
        dir.commit()?;
        bail!("run {i} ({}) could not run: {}", o.row.variant, o.row.error);
    };
    crate::write_trace(&dir.path("trace.csv")?, &result.trace)?;
    let windows: Vec<_> = sc
        .windows
        .iter()
        .filter_map(|w| metrics(&result.trace, w))
        .collect();
    let columns = st.columns();
    let facts = RunFacts {
        kind: o.kind,
        status: &result.status,
        samples: result.trace.len(),
        handovers: &result.trace.handovers(),
        crossings: &result.crossings,
        events: &result.events,
        step_metrics_from: "every sample",
        chatter: &result.chatter,
        warnings: &sc.run_warnings(&windows, result.trace.last().map(|s| s.t)),
    };
    let prov = Provenance::of(sc, Provenance::command_line()).with_study(&st.file);
    let mut summary = run_summary(sc, &facts, &windows, &prov);
    // Which run of the study this is.
    if let Some(m) = summary.as_object_mut() {
        m.insert("study".into(), st.file.clone().into());
        m.insert("index".into(), i.into());
        m.insert("point".into(), o.row.point.into());
        m.insert("variant".into(), o.row.variant.clone().into());
        m.insert(
            "values".into(),
            columns
                .iter()
                .zip(&o.row.values)
                .map(|(k, v)| serde_json::json!({"key": k, "value": v}))
                .collect::<Vec<_>>()
                .into(),
        );
    }
    write_atomic(
        &dir.path("summary.json")?,
        (serde_json::to_string_pretty(&summary)? + "\n").as_bytes(),
    )?;
    crate::figures::run(
        dir.stage(),
        &format!("{} run {i}", st.name),
        sc,
        o.kind,
        result,
    )?;
    let files = dir.commit()?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        outln!(
            "{}: run {i}, point {}, variant {}",
            st.name,
            o.row.point,
            o.row.variant
        );
        for (k, v) in columns.iter().zip(&o.row.values) {
            outln!("  {k} = {v}");
        }
        out!(
            "{}",
            report::run(sc, o.kind, result, result.trace.len(), &windows)
        );
        outln!(
            "Wrote {}{} to {}",
            wrote(&files),
            export.map_or(String::new(), |e| format!(" (scenario: {})", e.display())),
            out.display()
        );
    }
    if result.status != RunStatus::Completed {
        eprintln!(
            "warning: the run {}; the trace stops there. {}",
            report::status_text(&result.status),
            report::divergence_hint(sc, &result.status)
        );
    }
    Ok(())
}

fn merge(
    study: Option<&Path>,
    dirs: &[PathBuf],
    out: Option<PathBuf>,
    json: bool,
    force: bool,
) -> Result<()> {
    let mut metas = Vec::new();
    for d in dirs {
        let p = d.join("study.json");
        let text = pwlctl_sim::input::read_limited(&p, pwlctl_sim::input::MAX_CSV_BYTES)
            .map_err(anyhow::Error::msg)?;
        let v: serde_json::Value = serde_json::from_slice(&text)
            .with_context(|| format!("{}: not a study.json", p.display()))?;
        metas.push(v);
    }
    let file =
        match study {
            Some(s) => s.to_path_buf(),
            None => PathBuf::from(metas[0]["study_file"].as_str().with_context(|| {
                format!("{}: no study_file", dirs[0].join("study.json").display())
            })?),
        };
    let st = Study::load(&file)
        .with_context(|| "--merge: the study file of the shards (give it as STUDY if it moved)")?;
    let mut parts = Vec::new();
    for (d, m) in dirs.iter().zip(&metas) {
        if m["fingerprint"].as_str() != Some(st.fingerprint.as_str()) {
            bail!(
                "--merge: {} is a shard of another study (or of another version of {} or its scenario)",
                d.display(),
                st.file
            );
        }
        let p = d.join("runs.csv");
        let bytes = pwlctl_sim::input::read_limited(&p, pwlctl_sim::input::MAX_CSV_BYTES)
            .map_err(anyhow::Error::msg)?;
        let rows =
            read_csv(&st, bytes.as_slice()).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        parts.push(rows);
    }
    let rows = join(&st, parts, true).map_err(|e| anyhow::anyhow!("--merge: {e}"))?;
    let out = out.unwrap_or_else(|| PathBuf::from(format!("out/sweep/{}", st.name)));
    let dir = OutDir::open(&out, force)?;
    write_outputs(&st, &rows, None, dir, json)
}

/// `pwlctl robustness` as a preset of a study: every entry of the last rows of the resolved
/// plant scaled by `1 + U(-spread, spread)`, plant `k` seeded with `seed + k`.
#[allow(clippy::too_many_arguments)]
pub fn robustness(
    path: &Path,
    labels: &[String],
    plants: usize,
    spread: f64,
    seed: u64,
    json: bool,
    out: Option<PathBuf>,
    jobs: Option<usize>,
    force: bool,
) -> Result<()> {
    let sc = Scenario::load(path)?;
    sc.check()?;
    let text = pwlctl_sim::input::read_text_bare(path, pwlctl_sim::input::MAX_TEXT_BYTES)
        .unwrap_or_default();
    let st = pwlctl_studies::robustness::preset(&sc, path, &text, labels, plants, spread, seed)?;
    let dir = out.as_deref().map(|o| OutDir::open(o, force)).transpose()?;
    if let Some(d) = &dir {
        d.check(&["runs.csv", "study.json"])?;
    }
    let indices: Vec<usize> = (0..st.runs()).collect();
    let rows = run_rows(&st, &indices, jobs)?;
    let mut rob = pwlctl_studies::robustness::from_rows(&st, &rows, spread);
    rob.provenance.command = Provenance::command_line();
    let mut files = Vec::new();
    if let Some(d) = dir {
        // The same files as `sweep`, quietly (the table or the JSON follows).
        write_study(&st, &rows, None, &d, true)?;
        files = d.commit()?;
    }
    if json {
        outln!("{}", serde_json::to_string_pretty(&rob)?);
        return Ok(());
    }
    let which: Vec<&str> = st.params.iter().map(|p| p.name.as_str()).collect();
    outln!(
        "{}: {} plants, uncertain parameters ({}) scaled by 1 + U(-{spread}, {spread}), seed {seed}",
        sc.name,
        plants,
        which.join(", ")
    );
    let mut head = format!(
        "  {:<28} {:>14} {:>10}",
        "variant", "beats all (%)", "failures"
    );
    for j in 1..=sc.n {
        head += &format!(" {:>14}", format!("median MSE x{j}"));
    }
    outln!("{head}");
    for (i, v) in rob.variants.iter().enumerate() {
        let mut line = format!(
            "  {:<28} {:>14} {:>10}",
            v,
            report::g(100.0 * rob.wins_all_states[i] as f64 / plants as f64, 3),
            rob.failures[i]
        );
        for m in &rob.median_mse[i] {
            line += &format!(" {:>14}", report::g(*m, 3));
        }
        outln!("{line}");
    }
    outln!("  (\"beats all\": a smaller whole-run MSE than every other variant on every state)");
    if let Some(out) = &out {
        outln!("Wrote {} to {}", wrote(&files), out.display());
    }
    Ok(())
}
