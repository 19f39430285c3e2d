//! # pwlctl-pil
//!
//! Processor-in-the-loop for pwlctl: the controller runs on an emulated Cortex-M4F (QEMU's
//! `mps2-an386`, firmware in `firmware/pil`), the plant in `pwlctl-sim`, one UART frame per
//! sample. See `docs/firmware.md`.
//!
//! * [`proto`]: the framed binary protocol and the configuration encoding, the same source file
//!   the firmware compiles;
//! * [`closed_loop`]: the sampled-data loop over any [`pwlctl_sim::build::SampledController`];
//! * [`target`]: building the firmware, running QEMU, and [`target::PilController`], the target
//!   behind the controller interface;
//! * [`run`]: a whole run ([`run::run_pil`]) with its comparisons against the host's `f32`
//!   controller and the `f64` simulation, instruction counts and stack peaks;
//! * [`elf`]: flash and RAM of a firmware image.
//!
//! `cargo test -p pwlctl-pil` needs no QEMU; the `pwlctl-pil` binary runs the real thing.

pub mod closed_loop;
pub mod elf;
#[allow(clippy::cast_possible_truncation)]
pub mod proto;
pub mod run;
pub mod target;

pub use run::{PilOptions, PilRun, run_pil, sampled_variant};
pub use target::PilError;
