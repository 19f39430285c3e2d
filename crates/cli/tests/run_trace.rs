//! `pwlctl run` of a run longer than the samples kept for the plots: `trace.csv` (written on a
//! second thread) has every sample, and the report counts every sample, not the kept ones.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::PathBuf;
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pwlctl-run-trace-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The peers' scenario for 400 s at dt = 0.01: 40,001 samples, twice the 20,001 that `run`
/// keeps for its plots.
#[test]
fn a_long_run_writes_and_counts_every_sample() {
    let dir = tmp("long");
    let text = std::fs::read_to_string(root().join("bench/peers/peers.toml")).unwrap();
    assert!(text.contains("\nt_end = 40.0\n"));
    let scenario = dir.join("peers-400.toml");
    std::fs::write(
        &scenario,
        text.replace("\nt_end = 40.0\n", "\nt_end = 400.0\n"),
    )
    .unwrap();
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_pwlctl"))
        .args([
            "run",
            scenario.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        stdout.contains("peers with mrac: 40001 samples, completed"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    // The header and one row per sample t = 0, 0.01, ..., 400 (k = 0..=40,000).
    assert_eq!(lines.len(), 1 + 40_001);
    assert!(lines[0].starts_with("t,r,region,"));
    for (k, line) in lines[1..].iter().enumerate() {
        let want = format!("{}.{:02},", k / 100, k % 100);
        assert!(line.starts_with(&want), "row {k}: {line}");
    }
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(summary.contains("\"samples\": 40001"), "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}
