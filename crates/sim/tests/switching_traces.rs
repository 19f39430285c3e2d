//! The switching examples (docs/specs/switching.md's criteria) agree sample by sample with the independent
//! Python implementation `tools/reference/switching_ref.py` (written from docs/specs/switching.md alone;
//! traces committed under `tests/data/reference/switching/`, R = 10).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;

use pwlctl_sim::runner::run;
use pwlctl_sim::scenario::{ControllerKind, Scenario};

const TOL: f64 = 1e-9;

#[test]
fn switching_traces_match_reference_implementation() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut worst = 0.0f64;
    for name in [
        "eq45_case1_identifier",
        "eq43_case1_residual",
        "eq45_case2_identifier",
        "eq43_case2_residual",
    ] {
        let file = root.join(format!(
            "../../examples/switching/{}.toml",
            name.replace('_', "-")
        ));
        let sc = Scenario::load(&file).unwrap();
        let res = run(&sc, ControllerKind::Switch).unwrap();
        let mut rdr =
            csv::Reader::from_path(root.join(format!("tests/data/reference/switching/{name}.csv")))
                .unwrap();
        let h: Vec<String> = rdr.headers().unwrap().iter().map(String::from).collect();
        let col = |k: &str| h.iter().position(|x| x == k).unwrap();
        let rows: Vec<csv::StringRecord> = rdr.records().map(Result::unwrap).collect();
        assert_eq!(rows.len(), res.trace.len(), "{name}: row count");
        for (k, (row, s)) in rows.iter().zip(res.trace.iter()).enumerate() {
            let num = |c: &str| -> Option<f64> {
                let v = &row[col(c)];
                (!v.is_empty()).then(|| v.parse().unwrap())
            };
            // A documented difference: the reference only freezes a parameter's derivative at a
            // projection bound, so a step can carry it past the bound (eq43 Case 2: K reaches
            // 1001.78 > 1000); pwlctl also clamps after each step, so the bound holds at every
            // sample. The trajectories part there; check the clamp and stop comparing.
            let over = ["F1", "F2", "K"]
                .iter()
                .any(|c| num(c).is_some_and(|v| v.abs() > 1000.0));
            if over {
                let (f, kk) = s.params.unwrap();
                assert!(
                    f.iter().chain([&kk]).all(|v| v.abs() <= 1000.0),
                    "{name} row {k}: bound violated"
                );
                assert!(
                    f.iter()
                        .chain([&kk])
                        .any(|v| (v.abs() - 1000.0).abs() < 1e-12),
                    "{name} row {k}: not on the bound"
                );
                eprintln!(
                    "{name}: reference passes a projection bound at row {k}; compared up to there"
                );
                break;
            }
            let mut cmp = |c: &str, ours: f64| {
                let r = num(c).unwrap_or_else(|| panic!("{name} row {k}: {c} empty"));
                let d = (r - ours).abs() / r.abs().max(1.0);
                worst = worst.max(d);
                assert!(d <= TOL, "{name} row {k} {c}: reference {r}, ours {ours}");
            };
            cmp("t", s.t);
            cmp("r", s.r);
            cmp("u", s.u);
            for j in 0..2 {
                cmp(&format!("x{}", j + 1), s.x[j]);
                cmp(&format!("xm{}", j + 1), s.xm[j]);
                cmp(&format!("e{}", j + 1), s.e[j]);
            }
            let (f, kk) = s.params.unwrap();
            cmp("F1", f[0]);
            cmp("F2", f[1]);
            cmp("K", kk);
            assert_eq!(
                row[col("region")].parse::<usize>().unwrap(),
                s.region,
                "{name} row {k}"
            );
            assert_eq!(
                row[col("ref_region")].parse::<usize>().unwrap(),
                s.ref_region,
                "{name} row {k}"
            );
            assert_eq!(&row[col("stage")], s.stage.as_str(), "{name} row {k}");
            assert_eq!(
                &row[col("handover")] == "1",
                s.handover,
                "{name} row {k} handover"
            );
            match (num("nu_or_rho"), s.criterion) {
                (Some(_), Some(b)) => cmp("nu_or_rho", b),
                (None, None) => {}
                (a, b) => panic!("{name} row {k}: criterion value {a:?} vs ours {b:?}"),
            }
        }
    }
    eprintln!("worst difference {worst:.2e}");
}
