//! `pwlctl-pil`: runs a scenario's controller on the emulated Cortex-M4F in closed loop with the
//! simulated plant, writes the trace and the per-step instruction counts, and checks the run
//! against the host's `f32` controller and the given budgets. Its `pil.json` carries the
//! `provenance` object of every pwlctl JSON output.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;
use pwlctl_pil::{PilOptions, run_pil, sampled_variant};
use pwlctl_sim::scenario::{ControllerKind, Scenario, SolverSettings};
use pwlctl_sim::solver::RunStatus;
use pwlctl_studies::output::Provenance;

/// Processor-in-the-loop: the controller on QEMU's Cortex-M4F, the plant simulated.
#[derive(Debug, Parser)]
#[command(name = "pwlctl-pil", version)]
struct Args {
    /// The scenario file (its solver must be `sampled`, or give `--as-sampled`).
    scenario: PathBuf,
    /// The controller to run (default: the file's).
    #[arg(long)]
    controller: Option<ControllerKind>,
    /// Run a scenario written for another solver with the `sampled` one (RK4 controller) and
    /// this many plant RK4 steps per sample.
    #[arg(long, value_name = "SUBSTEPS")]
    as_sampled: Option<usize>,
    /// Folder for trace.csv, instructions.csv and pil.json.
    #[arg(long)]
    out: Option<PathBuf>,
    /// A prebuilt firmware ELF instead of building one.
    #[arg(long)]
    elf: Option<PathBuf>,
    /// Seconds to wait for any answer of the target.
    #[arg(long, default_value_t = 20.0)]
    timeout: f64,
    /// Fail when the stack peak exceeds this many bytes.
    #[arg(long)]
    max_stack: Option<u32>,
    /// Fail when a step takes more instructions than this.
    #[arg(long)]
    max_instructions: Option<f64>,
    /// Require bit-identical commands to the host's f32 controller, a completed run and no
    /// refused step (exit 1 otherwise).
    #[arg(long)]
    check: bool,
}

fn main() -> ExitCode {
    match run() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<bool> {
    let a = Args::parse();
    let mut sc = Scenario::load(&a.scenario)?;
    if let Some(m) = a.as_sampled
        && !matches!(sc.simulation.solver, SolverSettings::Sampled { .. })
    {
        sc = sampled_variant(&sc, m)?;
    }
    let kind = a.controller.unwrap_or(sc.controller.kind);
    let opts = PilOptions {
        timeout: Duration::from_secs_f64(a.timeout.max(0.1)),
        elf: a.elf.clone(),
    };
    let pil = run_pil(&sc, kind, &opts)?;
    print!("{}", pil.summary());
    if let Some(dir) = &a.out {
        // pil.json carries the provenance every JSON output of pwlctl has (the scenario file
        // as given and its SHA-256, the solver that ran, dt, t_end, this command line).
        let prov = Provenance::of(&sc, Provenance::command_line());
        pil.write_with_provenance(dir, &prov)
            .with_context(|| format!("writing {}", dir.display()))?;
        println!("  wrote {}", dir.display());
    }
    let mut ok = true;
    let mut fail = |msg: String| {
        eprintln!("FAIL: {msg}");
        ok = false;
    };
    if let Some(max) = a.max_stack {
        let peak = pil.stack.stack_step.max(pil.stack.stack_config);
        if peak > max {
            fail(format!("stack peak {peak} B above the budget of {max} B"));
        }
    }
    if let (Some(max), Some(i)) = (a.max_instructions, pil.instructions)
        && i.max > max
    {
        fail(format!(
            "{:.0} instructions in a step, above the budget of {max:.0}",
            i.max
        ));
    }
    if a.check {
        if pil.host_f32.mismatches > 0 || !pil.host_f32.closed_loop_identical {
            fail(format!(
                "{} of {} commands differ from the host's f32 controller",
                pil.host_f32.mismatches, pil.host_f32.samples
            ));
        }
        if let Some(e) = &pil.refusal {
            fail(format!("the target refused a step: {e}"));
        }
        if pil.status != RunStatus::Completed {
            fail(format!("the run did not complete: {:?}", pil.status));
        }
    }
    Ok(ok)
}
