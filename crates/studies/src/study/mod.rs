//! Studies: parameter sweeps and Monte Carlo over any scenario key (`pwlctl sweep`; the format
//! is documented in `docs/studies.md`).
//!
//! A study file names a base scenario, the controller variants (the `compare` syntax) and the
//! varied quantities (`[[param]]`): grid axes (`values`, `linspace`, `logspace`; their product)
//! and seeded random draws (`uniform`, `normal`, `lognormal`, `percent` of the nominal value),
//! each applied to the scenario file by key path ([`pwlctl_sim::scenario::Scenario::with_overrides`])
//! and resolved again; or the rule of `pwlctl robustness` on the resolved plant's matrices
//! ([`Target::PlantLastRow`]).
//!
//! * [`spec`]: the file and its validation;
//! * [`draw`]: the values of a point, from the seed and the point index alone;
//! * [`exec`]: one run by index, many in parallel;
//! * [`results`]: the rows of `runs.csv` (written and read back exactly), the summary of
//!   `study.json`, and the join of shards.
//!
//! Run `i` is variant `i % V` at point `i / V` (`V` variants), so a run is reproducible from its
//! index, and `--shard K/N` (the runs with `i % N == K`) splits a study over machines.

pub mod draw;
pub mod exec;
pub mod results;
pub mod spec;

pub use exec::Outcome;
pub use results::{RunRow, Summary, join, read_csv, summarize, write_csv};
pub use spec::{Dist, Param, Source, Study, Target};
