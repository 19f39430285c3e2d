//! Figures (placeholder until the plot crate lands).

use std::path::Path;

use anyhow::Result;
use pwlctl_sim::reproduce::PresetRun;
use pwlctl_sim::scenario::ControllerKind;
use pwlctl_sim::solver::RunResult;

/// The figures of `reproduce` for one preset.
pub fn reproduce(_dir: &Path, _preset: &str, _runs: &[PresetRun]) -> Result<()> {
    Ok(())
}

/// The plots of `run`.
pub fn run(_dir: &Path, _name: &str, _kind: ControllerKind, _r: &RunResult) -> Result<()> {
    Ok(())
}

/// The overlay plot of `compare`.
pub fn compare(_dir: &Path, _name: &str, _runs: &[(String, RunResult)]) -> Result<()> {
    Ok(())
}
