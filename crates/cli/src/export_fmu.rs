//! `pwlctl export-fmu SCENARIO [--controller KIND] [--fmi 3|2] [--library LIB] --out FILE.fmu`:
//! the scenario's controller as an FMI co-simulation unit (`docs/fmu.md`), written by
//! [`pwlctl_fmu_export::export`].

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::ValueEnum;
use pwlctl_fmu_export::{ExportOptions, FmiVersion, export};
use pwlctl_sim::scenario::ControllerKind;

/// `--fmi`: the FMI version of the unit.
#[derive(Clone, Copy, Debug, Default, ValueEnum)]
pub enum FmiArg {
    /// FMI 3.0 co-simulation.
    #[default]
    #[value(name = "3")]
    V3,
    /// FMI 2.0 co-simulation, for importers without FMI 3.0.
    #[value(name = "2")]
    V2,
}

/// Writes the FMU and prints one line saying what it holds. `library` is the `pwlctl-fmu`
/// binary to package (default: the one built next to this program).
///
/// # Errors
/// The scenario's error (file, key, reason), a missing FMU binary (with the `cargo build`
/// command that builds it), or an I/O error.
pub fn run(
    scenario: &Path,
    controller: Option<ControllerKind>,
    fmi: FmiArg,
    library: Option<PathBuf>,
    out: &Path,
) -> Result<()> {
    let opts = ExportOptions {
        controller,
        fmi: match fmi {
            FmiArg::V3 => FmiVersion::V3,
            FmiArg::V2 => FmiVersion::V2,
        },
        library,
    };
    let r = export(scenario, &opts, out)?;
    outln!(
        "wrote {} (FMI {} co-simulation, {} controller, fixed step {} s, {} inputs, {} outputs, {} parameters)",
        r.out.display(),
        match fmi {
            FmiArg::V3 => "3.0",
            FmiArg::V2 => "2.0",
        },
        r.controller.as_str(),
        r.dt,
        r.inputs,
        r.outputs,
        r.parameters
    );
    Ok(())
}
