//! Arbitrary bytes as a scenario file: load, then run each controller it has (capped horizon).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = pwlctl_fuzz::scenario_property(data);
});
