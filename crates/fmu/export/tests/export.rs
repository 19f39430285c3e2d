//! The exporter and the model behind the C API, without the C API: the package's layout, the
//! description generated from the variable table, errors, and the FMI rules the model enforces.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::Read as _;
use std::path::{Path, PathBuf};

use pwlctl_fmu_export::model::{FmuConfig, Model, StepOutcome, Value, token};
use pwlctl_fmu_export::{ExportError, ExportOptions, FmiVersion, export, find_library_in};
use pwlctl_sim::scenario::ControllerKind;

fn preset() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../examples/paper/eq43-case1.toml")
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fmu-export");
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn entries(fmu: &Path) -> Vec<(String, Vec<u8>)> {
    let mut z = zip::ZipArchive::new(std::fs::File::open(fmu).unwrap()).unwrap();
    (0..z.len())
        .map(|i| {
            let mut f = z.by_index(i).unwrap();
            let mut v = Vec::new();
            f.read_to_end(&mut v).unwrap();
            (f.name().to_string(), v)
        })
        .collect()
}

fn model(kind: ControllerKind) -> Model {
    let (_, _, sc, cfg) = pwlctl_fmu_export::resources(&preset(), Some(kind)).unwrap();
    let cfg: FmuConfig = toml::from_str(&cfg).unwrap();
    Model::new(&sc, &cfg).unwrap()
}

fn vr(m: &Model, name: &str) -> u32 {
    m.variables().iter().find(|v| v.name == name).unwrap().vr
}

#[test]
fn the_package_holds_description_binary_and_resources_for_both_versions() {
    // A stand-in for the library: the exporter packages the file as it is.
    let lib = tmp("libstandin.so");
    std::fs::write(&lib, b"binary").unwrap();
    for (fmi, bin) in [
        (FmiVersion::V3, "binaries/x86_64-linux/pwlctl_fmu.so"),
        (FmiVersion::V2, "binaries/linux64/pwlctl_fmu.so"),
    ] {
        let out = tmp(&format!("x-{fmi:?}.fmu"));
        let opts = ExportOptions {
            controller: Some(ControllerKind::Switch),
            fmi,
            library: Some(lib.clone()),
        };
        let rep = export(&preset(), &opts, &out).unwrap();
        assert_eq!((rep.inputs, rep.outputs), (3, 10));
        let e = entries(&out);
        let names: Vec<&str> = e.iter().map(|(n, _)| n.as_str()).collect();
        if cfg!(all(target_os = "linux", target_arch = "x86_64")) {
            assert_eq!(
                names,
                [
                    "modelDescription.xml",
                    bin,
                    "resources/scenario.toml",
                    "resources/pwlctl.toml"
                ]
            );
        }
        assert_eq!(e[1].1, b"binary");
        let xml = String::from_utf8(e[0].1.clone()).unwrap();
        // The token in the description is the hash of the packaged resources.
        let sc = String::from_utf8(e[2].1.clone()).unwrap();
        let cfg = String::from_utf8(e[3].1.clone()).unwrap();
        assert_eq!(rep.token, token(&sc, &cfg));
        assert!(xml.contains(&rep.token));
        match fmi {
            FmiVersion::V3 => {
                assert!(xml.contains(r#"fmiVersion="3.0""#));
                assert!(xml.contains(r#"fixedInternalStepSize="0.01""#));
                assert!(xml.contains(r#"<Float64 name="time" valueReference="0""#));
                assert!(xml.contains(r#"<Output valueReference="4" dependencies="1 2 3"/>"#));
            }
            FmiVersion::V2 => {
                assert!(xml.contains(r#"fmiVersion="2.0""#));
                assert!(!xml.contains(r#"name="time""#));
                // u is the 4th variable (r, x1, x2, u) of FMI 2's 1-based index.
                assert!(xml.contains(r#"<Unknown index="4" dependencies="1 2 3"/>"#));
            }
        }
        // The scenario inside: the reference replaced by the input, the kind set.
        assert!(sc.contains("kind = \"constant\""));
        assert!(cfg.contains("controller = \"switch\""));
        assert!(cfg.contains("method = \"rk4\""));
    }
}

#[test]
fn a_missing_library_names_the_build_command() {
    let d = tmp("empty-release").join("release");
    std::fs::create_dir_all(&d).unwrap();
    let e = find_library_in(std::slice::from_ref(&d)).unwrap_err();
    assert!(matches!(e, ExportError::LibraryMissing { .. }));
    let msg = e.to_string();
    assert!(msg.contains("cargo build --release -p pwlctl-fmu"), "{msg}");
}

#[test]
fn scenario_errors_name_the_key() {
    let text = std::fs::read_to_string(preset()).unwrap();
    let bad = tmp("bad-eps.toml");
    std::fs::write(&bad, text.replace("eps = 0.01", "eps = -1.0")).unwrap();
    let opts = ExportOptions {
        library: Some(bad.clone()),
        ..ExportOptions::default()
    };
    let e = export(&bad, &opts, &tmp("never.fmu")).unwrap_err();
    assert!(e.to_string().contains("controller.switch.eps"), "{e}");
    assert!(!tmp("never.fmu").exists());
}

#[test]
fn communication_steps_must_be_whole_periods_at_the_fmus_time() {
    let mut m = model(ControllerKind::Switch);
    // Not in step mode yet.
    assert!(m.do_step(0.0, 0.01).is_err());
    m.enter_initialization(0.0).unwrap();
    m.exit_initialization().unwrap();
    // What importers pass for 0.01 (0.01 * 1 - 0.0 style round-off) is one period.
    assert_eq!(m.do_step(0.0, 0.009999999999999898), Ok(StepOutcome::Done));
    assert_eq!(m.time().to_bits(), 0.01f64.to_bits());
    for h in [0.015, 0.0, -0.01, 0.004, f64::NAN, f64::INFINITY] {
        let e = m.do_step(0.01, h).unwrap_err();
        assert!(e.contains("whole number"), "{h}: {e}");
    }
    // Five periods at once; time is k dt from the start, not a running sum.
    assert_eq!(m.do_step(0.01, 0.05), Ok(StepOutcome::Done));
    assert_eq!(m.time().to_bits(), (0.0 + 6.0 * 0.01f64).to_bits());
    let e = m.do_step(0.5, 0.01).unwrap_err();
    assert!(e.contains("not the FMU's time"), "{e}");
}

#[test]
fn what_can_be_set_and_when() {
    let mut m = model(ControllerKind::Switch);
    let (u, r, eps) = (vr(&m, "u"), vr(&m, "r"), vr(&m, "controller.switch.eps"));
    assert!(
        m.set(u, Value::Float64(1.0))
            .unwrap_err()
            .contains("cannot be set")
    );
    assert!(m.set(r, Value::Int32(1)).unwrap_err().contains("type"));
    assert!(
        m.set(9999, Value::Float64(1.0))
            .unwrap_err()
            .contains("unknown")
    );
    assert_eq!(m.get(eps), Ok(Value::Float64(0.01)));
    m.set(eps, Value::Float64(0.02)).unwrap();
    m.enter_initialization(0.0).unwrap();
    m.set(eps, Value::Float64(0.03)).unwrap();
    m.exit_initialization().unwrap();
    assert_eq!(m.get(eps), Ok(Value::Float64(0.03)));
    assert!(
        m.set(eps, Value::Float64(0.04))
            .unwrap_err()
            .contains("fixed")
    );
    // Inputs can always be set; outputs before any sample are defined.
    m.set(r, Value::Float64(1.0)).unwrap();
    m.reset().unwrap();
    assert_eq!(m.get(eps), Ok(Value::Float64(0.01)));
    assert_eq!(m.get(u), Ok(Value::Float64(0.0)));
    assert_eq!(m.get(vr(&m, "region")), Ok(Value::Int32(0)));
}

#[test]
fn tokens_change_with_the_resources() {
    let a = token("x", "y");
    assert_eq!(a, token("x", "y"));
    assert_ne!(a, token("x", "z"));
    assert_ne!(a, token("xy", ""));
    assert_eq!(a.len(), 38);
    assert!(a.starts_with('{') && a.ends_with('}'));
}

#[test]
fn xml_numbers_and_text() {
    use pwlctl_fmu_export::xml::{double, escape};
    assert_eq!(double(f64::INFINITY), "INF");
    assert_eq!(double(f64::NEG_INFINITY), "-INF");
    assert_eq!(double(0.1), "0.1");
    assert_eq!(double(1e-12), "1e-12");
    // Shortest round trip: the text reads back as the same number.
    let v = -3.6544916626543326e-05_f64;
    assert_eq!(double(v).parse::<f64>().unwrap().to_bits(), v.to_bits());
    assert_eq!(escape(r#"a<b & "c">"#), "a&lt;b &amp; &quot;c&quot;&gt;");
}

/// The .fmu replaces an earlier one only when complete (written under a temporary name beside
/// it and renamed): afterwards the folder holds the new package and no temporary file.
#[test]
fn the_package_replaces_an_earlier_one_whole() {
    let dir = tmp("atomic");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("x.fmu");
    std::fs::write(&out, b"an earlier export").unwrap();
    let lib = tmp("libstandin-atomic.so");
    std::fs::write(&lib, b"binary").unwrap();
    let opts = ExportOptions {
        controller: Some(ControllerKind::Pid),
        fmi: FmiVersion::V3,
        library: Some(lib),
    };
    export(&preset(), &opts, &out).unwrap();
    assert_eq!(entries(&out)[0].0, "modelDescription.xml");
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["x.fmu"]);
}
