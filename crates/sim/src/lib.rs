//! # pwlctl-sim
//!
//! The workbench around [`pwlctl_core`]: plant models ([`plant`]), reference signals
//! ([`signal`]), execution semantics and solvers ([`solver`]), the [`trace::Trace`] every
//! downstream tool consumes, metrics over time windows ([`metrics`]), and TOML scenario files
//! ([`scenario`]) with the runner that dispatches them to monomorphised controller sizes
//! ([`runner`]).

pub mod build;
pub mod chatter;
pub mod faults;
pub mod format;
pub mod input;
pub mod metrics;
pub mod plant;
pub mod runner;
pub mod scenario;
pub mod signal;
pub mod solver;
pub mod trace;
