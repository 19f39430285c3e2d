//! `pwlctl`: reproduce the paper; run, validate, analyse, compare and stress-test scenarios.
//!
//! A thin binary over the library crates; every error is one line on stderr naming the file,
//! the key and what is wrong, with a non-zero exit code.

// The doc comments below are clap's help text, where `<name>` reads as a placeholder.
#![allow(rustdoc::invalid_html_tags)]

/// `print!` that stops quietly when stdout is closed (`pwlctl ... | head`) instead of panicking.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let mut o = std::io::stdout().lock();
        if let Err(e) = write!(o, $($t)*).and_then(|()| o.flush()) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            // A full disk or a closed terminal: say so, do not report success.
            eprintln!("error: cannot write to standard output: {e}");
            std::process::exit(1);
        }
    }};
}

/// `println!` with the behaviour of [`out!`].
macro_rules! outln {
    ($($t:tt)*) => {{
        out!($($t)*);
        out!("\n");
    }};
}

/// Exit statuses (documented in README.md): 0 when everything completed, [`exit::ENDED_EARLY`] when a
/// run diverged or left its partition (its files are still written), [`exit::CHECK_FAILED`] for an
/// `analyze` with a `[FAIL]` verdict, 1 for errors, 2 for usage errors (clap).
pub mod exit {
    use std::sync::atomic::{AtomicU8, Ordering};

    /// A run ended before its horizon.
    pub const ENDED_EARLY: u8 = 3;
    /// A check reported a failure.
    pub const CHECK_FAILED: u8 = 4;

    static CODE: AtomicU8 = AtomicU8::new(0);

    /// Records an outcome; the process exits with the largest recorded.
    pub fn flag(code: u8) {
        CODE.fetch_max(code, Ordering::Relaxed);
    }

    /// The status to exit with.
    pub fn code() -> u8 {
        CODE.load(Ordering::Relaxed)
    }
}

mod analyze;
mod export_fmu;
mod figures;
mod linearize;
mod output;
mod report;
mod run;
mod sweep;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use pwlctl_sim::scenario::{ControllerKind, Scenario};
use pwlctl_studies::output::Provenance;
use pwlctl_studies::reproduce::{PRESETS, paper_tables, run_preset, tables};

/// Adaptive switched control of piecewise-linear systems: the PID / MRAC switch controller of
/// Zuo et al. (2017) and a workbench around it: reproduce, run, compare, robustness, sweep,
/// analyze, linearize, export-fmu, validate.
#[derive(Parser)]
#[command(name = "pwlctl", version, about = ABOUT, long_about = None, after_help = TOP_EXAMPLES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The summary line of `pwlctl --help`: what pwlctl is and every command.
const ABOUT: &str = "pwlctl: adaptive switched control of piecewise-linear systems. Commands: \
reproduce, run, compare, robustness, sweep, analyze, linearize, export-fmu, validate";

/// The examples of `pwlctl --help`.
const TOP_EXAMPLES: &str = "\
Examples:
  pwlctl reproduce                                  the paper's tables and figures (out/reproduce)
  pwlctl validate examples/paper/eq43-case1.toml    what a scenario defines
  pwlctl run examples/paper/eq43-case1.toml -c mrac -o out/mrac
  pwlctl compare examples/switching/eq45-case1-identifier.toml -c pid -c mrac -c switch
  pwlctl robustness examples/switching/eq45-case1-identifier.toml -c pid -c switch -n 100
  pwlctl sweep examples/studies/eq43-switch-eps-R.toml -o out/sweep

Output folders: every command that writes a folder records its files in .pwlctl-manifest.json;
a rerun into the folder removes its earlier files that it does not write again, and refuses to
replace a file pwlctl did not write unless given --force. Exit statuses: 0 completed, 3 a run
ended early, 4 a check failed, 1 an error, 2 a usage error.";

#[derive(Clone, Copy, ValueEnum)]
enum PresetArg {
    Eq43,
    Eq45,
    All,
}

#[derive(Clone, Copy, ValueEnum)]
enum ControllerArg {
    Pid,
    Mrac,
    Switch,
}

impl From<ControllerArg> for ControllerKind {
    fn from(c: ControllerArg) -> Self {
        match c {
            ControllerArg::Pid => Self::Pid,
            ControllerArg::Mrac => Self::Mrac,
            ControllerArg::Switch => Self::Switch,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Reproduce the paper's Tables 3-5 and Figures 7-15 for the presets.
    #[command(after_help = "Examples:
  pwlctl reproduce
  pwlctl reproduce --preset eq45 -o out/eq45 --json")]
    Reproduce {
        /// Which preset (plant reading) to run.
        #[arg(short, long, value_enum, default_value = "all")]
        preset: PresetArg,
        /// Output folder for traces, figures and tables.json.
        #[arg(short, long, default_value = "out/reproduce")]
        out: PathBuf,
        /// Print the tables as JSON on stdout, nothing else (the files are written as well).
        #[arg(long)]
        json: bool,
        /// Overwrite files in the output folder that pwlctl did not write.
        #[arg(short, long)]
        force: bool,
    },
    /// Run one scenario and write trace.csv, summary.json and plots.
    #[command(after_help = "Examples:
  pwlctl run examples/paper/eq43-case1.toml
  pwlctl run examples/paper/eq43-case1.toml -c switch:identifier -o out/ident
  pwlctl run examples/paper/eq43-case1.toml -c mrac:R=10 --json --no-trace
  pwlctl run examples/studies/eq43-switch-eps-R.toml --index 3")]
    Run {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// The controller instead of the scenario's: a variant as for `compare` (pid, mrac,
        /// switch, switch:<criterion>, with overrides: mrac:R=10).
        #[arg(short, long, value_name = "VARIANT")]
        controller: Option<String>,
        /// Output folder (default: out/run/<name>-<controller>).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Overwrite files in the output folder that pwlctl did not write.
        #[arg(short, long)]
        force: bool,
        /// Print summary.json on stdout instead of the table (the files are written as well).
        #[arg(long)]
        json: bool,
        /// Write no trace.csv (metrics, summary.json and plots only): memory and disk stay
        /// constant at any horizon.
        #[arg(long)]
        no_trace: bool,
        /// Keep every K-th sample for the plots and the step-response metrics (default: every
        /// sample up to 20 001 samples, fewer beyond; the integral metrics use every sample).
        #[arg(long, value_name = "K", allow_negative_numbers = true)]
        decimate: Option<usize>,
        /// Extra trace.csv columns, comma-separated: u_pid, u_mrac, blend, criterion,
        /// handover, ident.
        #[arg(long, value_name = "LIST")]
        signals: Vec<String>,
        /// Run the controller on an emulated Cortex-M4F under QEMU (processor in the loop; a
        /// `sampled`-solver scenario; needs qemu-system-arm, see docs/firmware.md).
        #[arg(long)]
        pil: bool,
        /// Read SCENARIO as a study file and rerun its run I (as `sweep --rerun I`).
        #[arg(
            long,
            value_name = "I",
            conflicts_with = "controller",
            allow_negative_numbers = true
        )]
        index: Option<usize>,
        /// With --index: also write that run as a scenario file.
        #[arg(long, value_name = "FILE", requires = "index")]
        export_scenario: Option<PathBuf>,
    },
    /// Run a scenario with several controller variants and compare them side by side.
    #[command(after_help = "Examples:
  pwlctl compare examples/switching/eq45-case1-identifier.toml -c pid -c mrac -c switch
  pwlctl compare examples/paper/eq43-case1.toml -c mrac -c mrac:R=10 -c switch:residual")]
    Compare {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// A variant: pid, mrac, switch, switch:<criterion>, with overrides (mrac:R=10,
        /// switch:identifier:t_hold=0.2). Repeat for each (each once).
        #[arg(
            short = 'c',
            long = "controller",
            value_name = "VARIANT",
            required = true
        )]
        variants: Vec<String>,
        /// Output folder for traces, compare.json and the overlay plot (default:
        /// out/compare/<name>).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Overwrite files in the output folder that pwlctl did not write.
        #[arg(short, long)]
        force: bool,
        /// Print the comparison as JSON on stdout (the files are written as well).
        #[arg(long)]
        json: bool,
    },
    /// Run controller variants on plants perturbed around the scenario's and count where each
    /// wins and where it diverges.
    #[command(after_help = "Examples:
  pwlctl robustness examples/switching/eq45-case1-identifier.toml -c pid -c mrac -c switch
  pwlctl robustness examples/paper/eq43-case1.toml -c mrac -c switch -n 50 --spread 0.1 -o out/rob")]
    Robustness {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// A variant, as for `compare`. Repeat for each.
        #[arg(
            short = 'c',
            long = "controller",
            value_name = "VARIANT",
            required = true
        )]
        variants: Vec<String>,
        /// Number of perturbed plants.
        #[arg(
            short = 'n',
            long,
            default_value_t = 100,
            allow_negative_numbers = true
        )]
        plants: usize,
        /// Relative spread in [0, 1): each uncertain parameter is scaled by
        /// 1 + U(-spread, spread).
        #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
        spread: f64,
        /// Seed of the perturbations (plant k uses seed + k).
        #[arg(short, long, default_value_t = 1, allow_negative_numbers = true)]
        seed: u64,
        /// Print the study as JSON on stdout.
        #[arg(long)]
        json: bool,
        /// Also write runs.csv, study.json and the figures of `sweep` to this folder.
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Overwrite files in the output folder that pwlctl did not write.
        #[arg(short, long)]
        force: bool,
    },
    /// Run a study: a parameter sweep or Monte Carlo over scenario keys (docs/studies.md).
    #[command(after_help = "Examples:
  pwlctl sweep examples/studies/eq43-switch-eps-R.toml -o out/sweep
  pwlctl sweep examples/studies/eq43-switch-eps-R.toml --shard 0/4 -o out/s0
  pwlctl sweep --merge out/s0 out/s1 out/s2 out/s3 -o out/sweep
  pwlctl sweep examples/studies/eq43-switch-eps-R.toml --rerun 7")]
    Sweep(sweep::SweepArgs),
    /// Stability and design analysis of a scenario (Lyapunov pairs, matching conditions,
    /// exponential bounds, Theorem 10's dwell time).
    #[command(after_help = "Examples:
  pwlctl analyze examples/paper/eq43-case1.toml
  pwlctl analyze examples/paper/eq45-case1.toml --json")]
    Analyze {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Print one JSON object instead of the report.
        #[arg(long)]
        json: bool,
    },
    /// Export the scenario's controller as an FMI co-simulation unit (.fmu) for Simulink,
    /// OpenModelica, FMPy and other importers.
    #[command(after_help = "Examples:
  pwlctl export-fmu examples/paper/eq43-case1.toml -c switch -o switch.fmu
  pwlctl export-fmu examples/paper/eq43-case1.toml --fmi 2 -o switch-fmi2.fmu")]
    ExportFmu {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// The controller (default: the scenario's).
        #[arg(short, long, value_enum)]
        controller: Option<ControllerArg>,
        /// FMI version.
        #[arg(long, value_enum, default_value = "3")]
        fmi: export_fmu::FmiArg,
        /// The FMU binary to package (default: libpwlctl_fmu next to pwlctl).
        #[arg(long)]
        library: Option<PathBuf>,
        /// The .fmu to write.
        #[arg(short, long)]
        out: PathBuf,
    },
    /// The PWL model of a subsea-actuator scenario: equilibrium and static map, the 4-state
    /// Jacobian, R2 and D2 per region with offsets and DC gains, the matching gains (8).
    #[command(after_help = "Examples:
  pwlctl linearize examples/actuator/case1-pi.toml
  pwlctl linearize examples/actuator/case1-pi.toml --at 0 0.3 --write-scenario pwl.toml")]
    Linearize {
        /// The scenario file (TOML) with plant.kind = "subsea_actuator".
        scenario: PathBuf,
        /// Operating points x1, one per region (default: 0 and 0.25).
        #[arg(long, num_args = 1.., allow_negative_numbers = true)]
        at: Vec<f64>,
        /// Print one JSON object instead of the report.
        #[arg(long)]
        json: bool,
        /// Write a PWL scenario (the D2 model per region) to this file.
        #[arg(long)]
        write_scenario: Option<PathBuf>,
    },
    /// Check a scenario file and report what it defines.
    #[command(after_help = "Example:
  pwlctl validate examples/paper/eq43-case1.toml")]
    Validate {
        /// The scenario file (TOML).
        scenario: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let res = match cli.command {
        Command::Reproduce {
            preset,
            out,
            json,
            force,
        } => reproduce(preset, &out, json, force),
        Command::Run {
            scenario,
            out,
            json,
            index: Some(i),
            export_scenario,
            force,
            ..
        } => sweep::rerun(&scenario, i, out, export_scenario.as_deref(), json, force),
        Command::Run {
            scenario,
            controller,
            out,
            json,
            no_trace,
            decimate,
            signals,
            pil,
            force,
            ..
        } => run::run(run::RunArgs {
            scenario,
            controller,
            out,
            json,
            no_trace,
            decimate,
            signals,
            pil,
            force,
        }),
        Command::Compare {
            scenario,
            variants,
            out,
            json,
            force,
        } => compare(&scenario, &variants, out, json, force),
        Command::Analyze { scenario, json } => analyze::run(&scenario, json),
        Command::Robustness {
            scenario,
            variants,
            plants,
            spread,
            seed,
            json,
            out,
            force,
        } => sweep::robustness(
            &scenario, &variants, plants, spread, seed, json, out, None, force,
        ),
        Command::Sweep(args) => sweep::main(args),
        Command::Validate { scenario } => validate(&scenario),
        Command::ExportFmu {
            scenario,
            controller,
            fmi,
            library,
            out,
        } => export_fmu::run(&scenario, controller.map(Into::into), fmi, library, &out),
        Command::Linearize {
            scenario,
            at,
            json,
            write_scenario,
        } => linearize::run(&scenario, &at, json, write_scenario.as_deref()),
    };
    match res {
        Ok(()) => ExitCode::from(exit::code()),
        Err(e) => {
            let msg = format!("{e:#}").replace('\n', " ");
            eprintln!("error: {msg}");
            ExitCode::FAILURE
        }
    }
}

fn reproduce(preset: PresetArg, out: &Path, json: bool, force: bool) -> Result<()> {
    let chosen: Vec<_> = PRESETS
        .iter()
        .filter(|p| match preset {
            PresetArg::Eq43 => p.name == "eq43",
            PresetArg::Eq45 => p.name == "eq45",
            PresetArg::All => true,
        })
        .collect();
    let paper = paper_tables();
    let mut all = serde_json::Map::new();
    let folder = output::OutDir::open(out, force)?;
    folder.check(&["tables.json"])?;
    for p in chosen {
        let runs = run_preset(p)?;
        let dir = folder.stage().join(p.name);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        for r in &runs {
            let path = dir.join(format!("case{}_{}.csv", r.case, r.kind.as_str()));
            write_trace(&path, &r.result.trace)?;
        }
        figures::reproduce(&dir, p.name, &runs)?;
        let t = tables(&runs);
        if !json {
            out!("{}", report::tables(p.name, &t, &paper, &runs));
        }
        all.insert(p.name.to_string(), serde_json::to_value(&t)?);
    }
    let mut prov = Provenance::bare(Provenance::command_line());
    for p in PRESETS.iter().filter(|p| all.contains_key(p.name)) {
        let dir = "examples/paper";
        prov = prov
            .with_builtin(&format!("{dir}/{}-case1.toml", p.name), p.case1)
            .with_builtin(&format!("{dir}/{}-case2.toml", p.name), p.case2);
    }
    let doc = prov.attach(serde_json::json!({ "presets": all, "paper": paper }));
    output::write_atomic(
        &folder.path("tables.json")?,
        (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(),
    )?;
    let files = folder.commit()?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        outln!("Wrote {} to {}", output::wrote(&files), out.display());
    }
    Ok(())
}

use run::write_trace;

fn compare(
    path: &Path,
    labels: &[String],
    out: Option<PathBuf>,
    json: bool,
    force: bool,
) -> Result<()> {
    use pwlctl_studies::compare::{Variant, row, run_variant};
    let sc = Scenario::load(path)?;
    let prov = Provenance::of(&sc, Provenance::command_line());
    sc.check()?;
    // Two variants writing one CSV would overwrite each other's trace.
    for (i, l) in labels.iter().enumerate() {
        if let Some(first) = labels[..i]
            .iter()
            .find(|m| output::file_label(m) == output::file_label(l))
        {
            if first == l {
                bail!("--controller {l} is given twice");
            }
            bail!(
                "--controller {first} and --controller {l} would both write {}.csv; name them differently",
                output::file_label(l)
            );
        }
    }
    let variants = labels
        .iter()
        .map(|l| Variant::parse(&sc, l))
        .collect::<Result<Vec<_>, _>>()?;
    // Each variant's own warnings (`switch:identifier` on a plant not in companion form), once.
    let mut warned = std::collections::BTreeSet::new();
    for v in &variants {
        for w in v.scenario.warnings() {
            if warned.insert(w.clone()) {
                eprintln!("warning: {}: {w}", sc.file);
            }
        }
    }
    let out = out.unwrap_or_else(|| PathBuf::from(format!("out/compare/{}", sc.name)));
    let dir = output::OutDir::open(&out, force)?;
    let mut planned: Vec<String> = labels
        .iter()
        .map(|l| format!("{}.csv", output::file_label(l)))
        .collect();
    planned.push("compare.json".into());
    dir.check(&planned)?;
    let mut rows = Vec::new();
    let mut runs = Vec::new();
    for v in &variants {
        let r = run_variant(v)?;
        if r.status != pwlctl_sim::solver::RunStatus::Completed {
            exit::flag(exit::ENDED_EARLY);
        }
        let file = output::file_label(&v.label);
        write_trace(&dir.path(&format!("{file}.csv"))?, &r.trace)?;
        rows.push(row(v, &r));
        runs.push((v.label.clone(), r));
    }
    figures::compare(dir.stage(), &sc, &runs)?;
    let doc = serde_json::json!({
        "scenario": sc.file,
        "name": sc.name,
        "variants": rows,
        "provenance": prov,
    });
    output::write_atomic(
        &dir.path("compare.json")?,
        (serde_json::to_string_pretty(&doc)? + "\n").as_bytes(),
    )?;
    let files = dir.commit()?;
    if json {
        outln!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        out!("{}", report::compare(&sc, &rows));
        outln!("Wrote {} to {}", output::wrote(&files), out.display());
    }
    Ok(())
}

fn validate(path: &Path) -> Result<()> {
    let sc = Scenario::load(path)?;
    let c = &sc.controller;
    let mut sections = Vec::new();
    for (name, present) in [
        ("pid", c.pid.is_some()),
        ("mrac", c.mrac.is_some()),
        ("switch", c.switch_given),
        ("open_loop", c.open_loop.is_some()),
    ] {
        if present {
            sections.push(name);
        }
    }
    if sections.is_empty() {
        bail!(
            "{}: controller: no controller section (pid, mrac, switch or open_loop)",
            sc.file
        );
    }
    sc.require(c.kind)?;
    sc.check()?;
    for w in sc.warnings() {
        eprintln!("warning: {}: {w}", sc.file);
    }
    outln!(
        "ok: {}: {} state{}, {} region{}, {} sample{} of {} s; controller {} (sections: {})",
        sc.file,
        sc.n,
        output::plural(sc.n),
        sc.l,
        output::plural(sc.l),
        sc.simulation.steps + 1,
        output::plural(sc.simulation.steps + 1),
        pwlctl_sim::scenario::num(sc.simulation.dt),
        c.kind.as_str(),
        sections.join(", ")
    );
    Ok(())
}
