//! The traces of the presets agree sample by sample with the independent Python implementation
//! of docs/specs/presets.md (`tools/reference/presets_ref.py`, written from the specification alone, sharing
//! no code with the crates). Its 12 traces are committed under `crates/sim/tests/data/reference/`;
//! regenerate them with `python3 tools/reference/presets_ref.py trace PRESET CASE CTL OUT.csv`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::HashMap;
use std::path::PathBuf;

use pwlctl_studies::reproduce::{PRESETS, run_preset};

/// Both implementations evaluate the same formulas in a different order; over 4000 RK4 steps the
/// rounding differences stay far below this (measured worst: see the test's output).
const TOL: f64 = 1e-9;

fn read(path: &PathBuf) -> (Vec<String>, Vec<Vec<String>>) {
    let mut rdr = csv::Reader::from_path(path).unwrap();
    let header = rdr.headers().unwrap().iter().map(String::from).collect();
    let rows = rdr
        .records()
        .map(|r| r.unwrap().iter().map(String::from).collect())
        .collect();
    (header, rows)
}

#[test]
fn traces_match_reference_implementation() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../sim/tests/data/reference");
    let tmp = std::env::temp_dir().join(format!("pwlctl-ref-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let mut worst = 0.0f64;
    let mut compared = 0usize;
    for p in &PRESETS {
        for run in run_preset(p).unwrap() {
            let name = format!("{}_case{}_{}", p.name, run.case, run.kind.as_str());
            let ours_path = tmp.join(format!("{name}.csv"));
            run.result
                .trace
                .write_csv(std::fs::File::create(&ours_path).unwrap(), &[])
                .unwrap();
            let (h_ref, ref_rows) = read(&dir.join(format!("{name}.csv")));
            let (h_our, our_rows) = read(&ours_path);
            assert_eq!(h_ref, h_our, "{name}: header");
            assert_eq!(ref_rows.len(), our_rows.len(), "{name}: row count");
            let col: HashMap<&str, usize> = h_ref
                .iter()
                .enumerate()
                .map(|(i, h)| (h.as_str(), i))
                .collect();
            for (k, (a, b)) in ref_rows.iter().zip(&our_rows).enumerate() {
                for (h, &i) in &col {
                    // The reference logs zeros for a PID's (absent) adaptive parameters; ours
                    // leaves them empty, as the trace CSV format (docs/scenario-format.md) says.
                    if run.kind.as_str() == "pid" && matches!(*h, "F1" | "F2" | "K") {
                        assert!(b[i].is_empty(), "{name} row {k} {h}");
                        continue;
                    }
                    match *h {
                        "region" | "ref_region" | "stage" => {
                            assert_eq!(a[i], b[i], "{name} row {k} column {h}");
                        }
                        _ => {
                            assert_eq!(
                                a[i].is_empty(),
                                b[i].is_empty(),
                                "{name} row {k} column {h}: {} vs {}",
                                a[i],
                                b[i]
                            );
                            if a[i].is_empty() {
                                continue;
                            }
                            let (x, y): (f64, f64) = (a[i].parse().unwrap(), b[i].parse().unwrap());
                            let d = (x - y).abs() / x.abs().max(1.0);
                            worst = worst.max(d);
                            compared += 1;
                            assert!(
                                d <= TOL,
                                "{name} row {k} column {h}: reference {x}, ours {y}"
                            );
                        }
                    }
                }
            }
        }
    }
    eprintln!("compared {compared} values, worst difference {worst:.2e}");
    let _ = std::fs::remove_dir_all(&tmp);
}
