//! Every plot of a small synthetic trace: both files written, the PNG decodes to the
//! documented size, the SVG names the bundled font and carries the legend text; invalid input
//! gives an error naming the stem, never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use pwlctl_core::Stage;
use pwlctl_plot::{PlotError, SIZE, TIMELINE_ROW, TIMELINE_SIZE};
use pwlctl_sim::trace::{Sample, Trace};

/// A two-state run over `0..=2` s (dt = 0.01 s): `x_m = (1 - e^{-2t}, 2 e^{-2t})`, the plant
/// `x = (1 - e^{-a t}, a e^{-a t})`; region 2 once `x1 > 0.1`, the model's once `xm1 > 0.1`;
/// stage `mrac` from `t = 0.5` s (the hand-over). With `diverge_at`, every state is NaN from that time on.
fn synthetic(a: f64, diverge_at: Option<f64>) -> Trace {
    let mut tr = Trace::new(2);
    for k in 0..=200 {
        let t = f64::from(k) * 0.01;
        let xm = vec![1.0 - (-2.0 * t).exp(), 2.0 * (-2.0 * t).exp()];
        let mut x = vec![1.0 - (-a * t).exp(), a * (-a * t).exp()];
        if diverge_at.is_some_and(|td| t >= td) {
            x = vec![f64::NAN, f64::INFINITY];
        }
        let e = vec![xm[0] - x[0], xm[1] - x[1]];
        tr.push(&Sample {
            t,
            r: 1.0,
            region: if x[0] > 0.1 { 2 } else { 1 },
            ref_region: if xm[0] > 0.1 { 2 } else { 1 },
            stage: if t < 0.5 { Stage::Pid } else { Stage::Mrac },
            handover: k == 50,
            u: 2.0 - x[0] - 0.5 * x[1],
            u_pid: 0.0,
            u_mrac: 0.0,
            blend: 0.0,
            criterion: None,
            x: &x,
            xm: &xm,
            e: &e,
            params: None,
            xhat: None,
            ident: None,
            plant: &[],
        });
    }
    tr
}

fn with(stem: &Path, ext: &str) -> PathBuf {
    PathBuf::from(format!("{}.{ext}", stem.display()))
}

/// Both files exist and are non-empty, the PNG is `size`, the SVG names the font and holds
/// every text of `texts`.
fn check(stem: &Path, size: (u32, u32), texts: &[&str]) {
    let png = with(stem, "png");
    let svg = with(stem, "svg");
    assert!(
        std::fs::metadata(&png).unwrap().len() > 0,
        "{}",
        png.display()
    );
    let img = image::open(&png).unwrap();
    assert_eq!((img.width(), img.height()), size, "{}", png.display());
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(!text.is_empty());
    assert!(
        text.contains("font-family=\"DejaVu Sans\""),
        "{}",
        svg.display()
    );
    for t in texts {
        assert!(text.contains(t), "{} lacks {t:?}", svg.display());
    }
}

#[test]
fn every_plot_writes_svg_and_png() {
    let dir = tempfile::tempdir().unwrap();
    let (pid, mrac) = (synthetic(5.0, None), synthetic(1.0, None));
    let runs = [("pid", &pid), ("mrac", &mrac)];

    let stem = dir.path().join("states");
    pwlctl_plot::states(&stem, "States", &runs, &["x1 [position]"], None).unwrap();
    check(
        &stem,
        SIZE,
        &[
            "States",
            "pid",
            "mrac",
            "reference model",
            "x1 [position]",
            "x2",
            "t [s]",
        ],
    );

    let stem = dir.path().join("zoom");
    pwlctl_plot::states(&stem, "Transient", &runs, &[], Some((0.0, 0.5))).unwrap();
    check(&stem, SIZE, &["Transient", "pid", "x1"]);

    let stem = dir.path().join("errors");
    pwlctl_plot::errors(&stem, "Errors", &runs, None).unwrap();
    check(
        &stem,
        SIZE,
        &["Errors", "pid", "mrac", "e1 = xm1 - x1", "e2 = xm2 - x2"],
    );

    let stem = dir.path().join("control");
    pwlctl_plot::control(&stem, "Control", &runs, Some((0.2, 1.0))).unwrap();
    check(&stem, SIZE, &["Control", "pid", "mrac"]);

    let stem = dir.path().join("timeline");
    pwlctl_plot::timeline(&stem, "Timeline", &pid).unwrap();
    // Two regions: one stage row more than the single-region size.
    check(
        &stem,
        (TIMELINE_SIZE.0, TIMELINE_SIZE.1 + TIMELINE_ROW),
        &[
            "Timeline",
            "plant region",
            "model region",
            "stage, region 1",
            "stage, region 2",
            "mrac",
        ],
    );

    // Nested, not yet existing directory; a stem with a dot keeps it.
    let stem = dir.path().join("sub/dir/overlay.case1");
    let markers = [("MRAC on", 0.5), ("off-axis", 99.0)];
    pwlctl_plot::overlay(&stem, "Overlay", &runs, &markers).unwrap();
    check(
        &stem,
        SIZE,
        &[
            "Overlay",
            "MRAC on",
            "e1, e2 (dashed)",
            "reference model x_m1",
        ],
    );
    let svg = std::fs::read_to_string(with(&stem, "svg")).unwrap();
    assert!(
        !svg.contains("off-axis"),
        "a marker outside the time range is not drawn"
    );
}

#[test]
fn a_diverged_run_is_plotted_without_panic() {
    let dir = tempfile::tempdir().unwrap();
    let (ok, bad) = (synthetic(3.0, None), synthetic(3.0, Some(0.7)));
    let runs = [("ok", &ok), ("diverged", &bad)];
    let stem = dir.path().join("diverged");
    pwlctl_plot::states(&stem, "Diverged", &runs, &[], None).unwrap();
    check(&stem, SIZE, &["diverged"]);
    pwlctl_plot::errors(&stem, "Diverged", &runs, None).unwrap();
    pwlctl_plot::control(&stem, "Diverged", &runs, None).unwrap();
    pwlctl_plot::overlay(&stem, "Diverged", &runs, &[]).unwrap();
    // Every state non-finite from the start: the plot is still written.
    let all_bad = synthetic(3.0, Some(0.0));
    pwlctl_plot::states(&stem, "All bad", &[("bad", &all_bad)], &[], None).unwrap();
    check(&stem, SIZE, &["All bad"]);
}

#[test]
fn a_long_trace_is_decimated() {
    // 400 001 samples of a smooth run over 40 s (dt = 1e-4 s): without decimation the SVG
    // would hold ~4 MB of path data per line.
    let base = synthetic(2.0, None);
    let mut tr = Trace::new(2);
    for k in 0..=400_000_u32 {
        let mut s = base.get(0);
        s.t = f64::from(k) * 1e-4;
        let x = [s.t.sin(), s.t.cos()];
        let xm = [(s.t + 0.1).sin(), (s.t + 0.1).cos()];
        s.x = &x;
        s.xm = &xm;
        tr.push(&s);
    }
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("long");
    pwlctl_plot::states(&stem, "Long", &[("long", &tr)], &[], None).unwrap();
    let len = std::fs::metadata(with(&stem, "svg")).unwrap().len();
    assert!(len < 1_000_000, "SVG of {len} bytes");
}

#[test]
fn invalid_input_is_an_error_naming_the_stem() {
    let dir = tempfile::tempdir().unwrap();
    let stem = dir.path().join("bad");
    let good = synthetic(2.0, None);
    let empty = Trace::new(2);

    let e = pwlctl_plot::states(&stem, "t", &[("good", &good), ("empty", &empty)], &[], None)
        .unwrap_err();
    assert!(
        matches!(&e, PlotError::EmptyTrace { run, .. } if run == "empty"),
        "{e}"
    );
    assert!(e.to_string().contains(&stem.display().to_string()), "{e}");

    let e = pwlctl_plot::errors(&stem, "t", &[], None).unwrap_err();
    assert!(matches!(e, PlotError::NoRuns { .. }), "{e}");

    let e = pwlctl_plot::timeline(&stem, "t", &empty).unwrap_err();
    assert!(matches!(e, PlotError::EmptyTrace { .. }), "{e}");

    let mut one = synthetic(2.0, None);
    one.n = 1;
    let e = pwlctl_plot::control(&stem, "t", &[("good", &good), ("one", &one)], None).unwrap_err();
    assert!(
        matches!(
            e,
            PlotError::Dimension {
                found: 1,
                expected: 2,
                ..
            }
        ),
        "{e}"
    );

    for w in [(5.0, 6.0), (1.0, 0.5), (f64::NAN, 1.0)] {
        let e = pwlctl_plot::states(&stem, "t", &[("good", &good)], &[], Some(w)).unwrap_err();
        assert!(matches!(e, PlotError::Window { .. }), "{e}");
    }
    assert!(!with(&stem, "svg").exists() && !with(&stem, "png").exists());
}
