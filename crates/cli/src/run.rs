//! `pwlctl run`: one scenario, its trace streamed to `trace.csv` as the run goes, its metrics
//! computed online, a decimated copy of the trace kept for the plots and the step-response
//! figures, so that memory does not grow with the horizon.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use pwlctl_sim::metrics::OnlineMetrics;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_sim::solver::{RunResult, RunStatus};
use pwlctl_sim::trace::{CsvThread, CsvWriter, Decimated, Signal};

use pwlctl_studies::output::{Provenance, RunFacts, run_summary};

use crate::output::{AtomicFile, OutDir, Progress, StreamedFile, write_atomic, wrote};
use crate::{figures, report};

/// Samples kept in memory for plots when no `--decimate` is given: runs up to this long keep
/// every sample (and so compute every metric from every sample).
pub const KEEP: usize = 20_001;

/// The options of `pwlctl run`.
pub struct RunArgs {
    /// The scenario file.
    pub scenario: PathBuf,
    /// The controller variant (`mrac`, `switch:identifier`, `mrac:R=10`), if not the file's.
    pub controller: Option<String>,
    /// The output folder.
    pub out: Option<PathBuf>,
    /// Print summary.json instead of the table.
    pub json: bool,
    /// Write no trace.csv.
    pub no_trace: bool,
    /// Keep every k-th sample for the plots.
    pub decimate: Option<usize>,
    /// Extra trace columns.
    pub signals: Vec<String>,
    /// Run the controller on an emulated Cortex-M4F (processor in the loop).
    pub pil: bool,
    /// Overwrite files in the output folder that pwlctl did not write.
    pub force: bool,
}

/// The extra columns named on the command line.
///
/// # Errors
/// An unknown name, with the names there are.
pub fn signals(names: &[String]) -> Result<Vec<Signal>> {
    names
        .iter()
        .flat_map(|s| s.split(','))
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            Signal::from_name(s.trim()).with_context(|| {
                let all: Vec<&str> = Signal::ALL.iter().map(|s| s.name()).collect();
                format!("--signals: unknown signal `{s}` ({})", all.join(", "))
            })
        })
        .collect()
}

/// Runs `pwlctl run`.
///
/// # Errors
/// A bad scenario, an output folder that cannot be written, a write error.
pub fn run(a: RunArgs) -> Result<()> {
    let base = Scenario::load(&a.scenario)?;
    base.check()?;
    // A variant, as for `compare`: the scenario with its overrides applied.
    let (sc, kind, label) = match &a.controller {
        Some(label) => {
            let v = pwlctl_studies::compare::Variant::parse(&base, label)?;
            v.scenario.check()?;
            (v.scenario, v.kind, crate::output::file_label(label))
        }
        None => {
            let kind = base.controller.kind;
            (base, kind, kind.as_str().to_string())
        }
    };
    let prov = Provenance::of(&sc, Provenance::command_line());
    sc.require(kind)?;
    let extra = signals(&a.signals)?;
    if a.decimate == Some(0) {
        bail!("--decimate must be at least 1");
    }
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from(format!("out/run/{}-{label}", sc.name)));
    let dir = OutDir::open(&out, a.force)?;
    if a.pil {
        return pil(&sc, kind, dir, a.json);
    }
    // The files that matter most, refused before the run rather than after it.
    dir.check(&["trace.csv", "summary.json"])?;
    let samples = sc.simulation.steps + 1;
    let every = a.decimate.unwrap_or_else(|| samples.div_ceil(KEEP).max(1));
    let names = runner::plant_signals(&sc);
    let mut dec = Decimated::new(sc.n, every, samples, names);
    let mut online = OnlineMetrics::new(sc.n, &sc.windows);
    let mut progress = Progress::new(samples);
    let trace_path = dir.path("trace.csv")?;
    let file = if a.no_trace {
        None
    } else {
        Some(AtomicFile::create(&trace_path)?)
    };
    // `trace.csv` is formatted and written on a second thread while the run goes on.
    let end = std::thread::scope(|scope| -> Result<_> {
        let mut csv = match &file {
            Some(f) => Some(
                CsvWriter::new(StreamedFile::new(f.file()), sc.n, &extra, names)
                    .with_time_step(sc.simulation.dt)
                    .spawn(scope)
                    .with_context(|| format!("cannot write {}", trace_path.display()))?,
            ),
            None => None,
        };
        let end = runner::run_recorded(
            &sc,
            kind,
            &mut ((&mut dec, &mut online), (&mut csv, &mut progress)),
        )?;
        progress.finish();
        if let Some(done) = csv.map(CsvThread::finish) {
            done.with_context(|| format!("cannot write {}", trace_path.display()))?;
        }
        Ok(end)
    })?;
    if let Some(f) = file {
        f.commit()?;
    }
    let kept = dec.finish();
    let windows = online.finish_with(Some(&kept));
    let result = RunResult::new(kept, end);
    let warnings = sc.run_warnings(&windows, result.trace.last().map(|s| s.t));
    for w in &warnings {
        eprintln!("warning: {}: {w}", sc.file);
    }
    let from = if every == 1 {
        "every sample".to_string()
    } else {
        format!("every {every}th sample")
    };
    let facts = RunFacts {
        kind,
        status: &result.status,
        samples: windows.first().map_or(0, |m| m.samples),
        handovers: &result.trace.handovers(),
        crossings: &result.crossings,
        events: &result.events,
        step_metrics_from: &from,
        chatter: &result.chatter,
        warnings: &warnings,
    };
    let summary = run_summary(&sc, &facts, &windows, &prov);
    let text = serde_json::to_string_pretty(&summary)? + "\n";
    write_atomic(&dir.path("summary.json")?, text.as_bytes())?;
    figures::run(dir.stage(), &sc.name, &sc, kind, &result)?;
    // A trace of an earlier run (`--no-trace` now) or its plots (no samples now) are removed:
    // they would no longer match this summary.
    let files = dir.commit()?;
    if a.json {
        outln!("{text}");
    } else {
        out!(
            "{}",
            report::run(&sc, kind, &result, progress.samples(), &windows)
        );
        outln!("Wrote {} to {}", wrote(&files), out.display());
    }
    if result.status == RunStatus::Completed && result.chatter.chattering {
        // The result is valid (a fixed-step solver follows a sliding mode to the end), but it
        // is not what a real controller would see.
        eprintln!(
            "warning: {}",
            report::chatter_warning(&result.chatter, sc.simulation.steps + 1)
        );
    }
    if result.status != RunStatus::Completed {
        crate::exit::flag(crate::exit::ENDED_EARLY);
        eprintln!(
            "warning: the run {}; the trace stops there. {}",
            report::status_text(&result.status),
            report::divergence_hint(&sc, &result.status)
        );
    }
    Ok(())
}

/// `pwlctl run --pil`: the controller on the target under QEMU, the plant in the simulator; the
/// target's commands compared with the same controller in `f32` on the host and with the `f64`
/// simulation (`pwlctl-pil`, `docs/firmware.md`).
fn pil(sc: &Scenario, kind: ControllerKind, dir: OutDir, json: bool) -> Result<()> {
    dir.check(&["trace.csv", "instructions.csv", "pil.json"])?;
    let run =
        pwlctl_pil::run_pil(sc, kind, &pwlctl_pil::PilOptions::default()).map_err(|e| match e {
            // A scenario error names its file itself.
            pwlctl_pil::PilError::Scenario(e) => anyhow::anyhow!("{e}"),
            e => anyhow::anyhow!("{}: {e}", sc.file),
        })?;
    // pil.json is the PIL crate's record of the run with the provenance every JSON output
    // carries.
    let prov = Provenance::of(sc, Provenance::command_line());
    run.write_with_provenance(dir.stage(), &prov)
        .map_err(|e| anyhow::anyhow!("cannot write into {}: {e}", dir.dir().display()))?;
    let text = serde_json::to_string_pretty(&run.json_with_provenance(&prov)?)? + "\n";
    let out = dir.dir().to_path_buf();
    let files = dir.commit()?;
    if json {
        outln!("{text}");
    } else {
        out!("{}", run.summary());
        outln!("Wrote {} to {}", wrote(&files), out.display());
    }
    if run.host_f32.mismatches > 0 {
        bail!(
            "{} of {} commands of the target differ from the host's f32 run",
            run.host_f32.mismatches,
            run.host_f32.samples
        );
    }
    Ok(())
}

/// `trace.csv` of an in-memory trace, written atomically.
///
/// # Errors
/// Any write error, naming the file.
pub fn write_trace(path: &Path, trace: &pwlctl_sim::trace::Trace) -> Result<()> {
    let f = AtomicFile::create(path)?;
    trace
        .write_csv(f.file(), &[])
        .with_context(|| format!("cannot write {}", path.display()))?;
    f.commit()
}
