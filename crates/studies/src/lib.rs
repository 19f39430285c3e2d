//! # pwlctl-studies
//!
//! What the CLI and the Python package share on top of the simulator: side-by-side comparisons
//! of controller variants ([`compare`]), parameter sweeps and Monte Carlo studies ([`study`]),
//! robustness studies over perturbed plants ([`robustness`], a preset of a study), the paper's experiments ([`reproduce`]) and the stability and design
//! analysis of a scenario ([`analyze`]), and what every JSON output carries ([`output`]: provenance,
//! the run summary). The simulator (`pwlctl-sim`) knows nothing of these.

pub mod analyze;
pub mod compare;
pub mod output;
pub mod reproduce;
pub mod robustness;
pub mod study;
