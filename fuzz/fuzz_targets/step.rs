//! `(r, x1, x2, dt)` sequences through `Sampled::step` of the presets' controllers.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pwlctl_fuzz::{StepInput, step_property};

fuzz_target!(|input: StepInput| {
    if let Err(e) = step_property(&input) {
        panic!("{e}");
    }
});
