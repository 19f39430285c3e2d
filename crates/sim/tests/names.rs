//! The optional `[names]` table: resolved as written, checked against the state dimension with
//! errors naming the key, and filled in by the hydraulic presets.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use pwlctl_sim::scenario::{Names, Scenario};

const BASE: &str = include_str!("../../../examples/paper/eq43-case1.toml");

/// The preset without its own `[names]` table, followed by `names` (a `[names]` table or "").
fn with_names(names: &str) -> String {
    let cut = BASE.find("\n[names]").unwrap_or(BASE.len());
    format!("{}\n{names}\n", &BASE[..cut])
}

fn error(text: &str) -> String {
    match Scenario::from_text(text, "t.toml", None) {
        Ok(_) => panic!("accepted: {text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn absent_names_are_empty() {
    let sc = Scenario::from_text(&with_names(""), "t.toml", None).unwrap();
    assert_eq!(sc.names, Names::default());
}

#[test]
fn names_are_read_and_trimmed() {
    let text = with_names(
        "[names]\nstates = [\"position\", \" velocity \"]\nunits = [\"mm\", \"mm/s\"]\n\
         input = \"valve command\"\ninput_unit = \"V\"",
    );
    let sc = Scenario::from_text(&text, "t.toml", None).unwrap();
    assert_eq!(sc.names.states, ["position", "velocity"]);
    assert_eq!(sc.names.units, ["mm", "mm/s"]);
    assert_eq!(sc.names.input.as_deref(), Some("valve command"));
    assert_eq!(sc.names.input_unit.as_deref(), Some("V"));
}

#[test]
fn wrong_lengths_name_the_key() {
    let e = error(&with_names("[names]\nstates = [\"position\"]"));
    assert!(
        e.contains("names.states") && e.contains("2") && e.contains("found 1"),
        "{e}"
    );
    let e = error(&with_names("[names]\nunits = [\"mm\", \"mm/s\", \"N\"]"));
    assert!(e.contains("names.units") && e.contains("found 3"), "{e}");
    let e = error(&with_names("[names]\nunits = [\"mm\", \" \"]"));
    assert!(e.contains("names.units[1]"), "{e}");
    let e = error(&with_names("[names]\ninput_unit = \"\""));
    assert!(e.contains("names.input_unit"), "{e}");
    let e = error(&with_names("[names]\nlabel = \"x\""));
    assert!(e.contains("label"), "{e}");
}

#[test]
fn presets_fill_the_names() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    for f in [
        "examples/paper/eq43-case1.toml",
        "examples/paper/eq43-case2.toml",
        "examples/paper/eq45-case1.toml",
        "examples/paper/eq45-case2.toml",
        "examples/actuator/pwl-d2-boundary-return.toml",
        "examples/actuator/case1-pi.toml",
        "examples/actuator/case1-switch.toml",
    ] {
        let sc = Scenario::load(&root.join(f)).unwrap();
        assert_eq!(sc.names.states.len(), sc.n, "{f}");
        assert_eq!(sc.names.units.len(), sc.n, "{f}");
        assert!(sc.names.input.is_some(), "{f}");
    }
}
