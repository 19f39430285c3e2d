//! The presets reproduce docs/specs/presets.md's expected numbers (independent reproduction made while
//! planning the project; copied from the project's planning notes into docs/specs/presets.md,
//! "Expected numbers") to a relative error of 1e-5.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use pwlctl_studies::reproduce::{PRESETS, run_preset, tables};

include!("../../sim/tests/data/presets_expected.rs");

#[test]
fn presets_match_expected_tables() {
    let mut worst = 0.0f64;
    for p in &PRESETS {
        let t = tables(&run_preset(p).unwrap());
        for &(name, table, ctl, win, x1, x2) in EXPECTED.iter().filter(|e| e.0 == p.name) {
            let got = match table {
                "3" => t.table3[ctl],
                "4" => t.table4[ctl][win],
                _ => t.table5[ctl],
            };
            for (g, e, s) in [(got.x1, x1, "x1"), (got.x2, x2, "x2")] {
                let rel = ((g - e) / e).abs();
                worst = worst.max(rel);
                assert!(
                    rel <= REL,
                    "{name} table {table} {ctl} {win} {s}: got {g}, expected {e} (rel {rel:.2e})"
                );
            }
        }
    }
    eprintln!("worst relative error against docs/specs/presets.md: {worst:.2e}");
}
