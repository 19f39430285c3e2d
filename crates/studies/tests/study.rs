//! Studies: the file format and its errors, draws reproducible from the index, the rows of
//! runs.csv written and read back exactly, the join of shards, the robustness preset against
//! the implementation it replaced, and the export of a run as a scenario file.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};

use approx::assert_abs_diff_eq;
use pwlctl_sim::metrics::{Window, metrics};
use pwlctl_sim::plant::PwlPlant;
use pwlctl_sim::runner;
use pwlctl_sim::scenario::Scenario;
use pwlctl_sim::solver::RunStatus;
use pwlctl_studies::compare::Variant;
use pwlctl_studies::robustness::{self, SplitMix64};
use pwlctl_studies::study::results::{quantile, stats};
use pwlctl_studies::study::spec::{linspace, logspace};
use pwlctl_studies::study::{Study, join, read_csv, summarize, write_csv};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn example(p: &str) -> String {
    root().join(p).display().to_string().replace('\\', "/")
}

fn study(text: &str) -> Result<Study, pwlctl_sim::scenario::ScenarioError> {
    Study::from_text(text, "test.toml", "test", None)
}

/// A short (4 s) Monte Carlo on the eq45 identifier example: a uniform draw of the mass, a
/// percent draw of the damping, and the plant's last row, with three variants.
fn monte_carlo() -> Study {
    study(&format!(
        r#"
scenario = "{}"
variants = ["pid", "mrac", "switch"]
seed = 7
samples = 3
[[param]]
key = "simulation.t_end"
values = [4.0]
[[param]]
key = "plant.parameters.m"
uniform = [0.9, 1.1]
[[param]]
key = "plant.parameters.mu"
percent = 10
[[param]]
matrix = "last_row"
percent = 5
"#,
        example("examples/switching/eq45-case1-identifier.toml")
    ))
    .unwrap()
}

/// Tolerance of sums of a few doubles computed in different orders.
const SUM_TOL: f64 = 1e-15;

#[test]
fn grids_by_hand() {
    // linspace(0, 1, 5) = 0, 0.25, 0.5, 0.75, 1 (exact in binary).
    assert_eq!(linspace(0.0, 1.0, 5), vec![0.0, 0.25, 0.5, 0.75, 1.0]);
    assert_eq!(linspace(3.0, 7.0, 1), vec![3.0]);
    // logspace(1, 100, 3) = 1, 10, 100 (the middle is exp(ln 10), within rounding).
    let l = logspace(1.0, 100.0, 3);
    assert_eq!(l.len(), 3);
    assert_abs_diff_eq!(l[0], 1.0);
    assert_abs_diff_eq!(l[1], 10.0, epsilon = 1e-13);
    assert_abs_diff_eq!(l[2], 100.0);
    // Type 7 quantiles of 1, 2, 3, 4: position q (n - 1) = 3 q: median 2.5, q25 at 0.75
    // -> 1.75, q95 at 2.85 -> 3.85.
    let v = [1.0, 2.0, 3.0, 4.0];
    assert_abs_diff_eq!(quantile(&v, 0.5), 2.5);
    assert_abs_diff_eq!(quantile(&v, 0.25), 1.75, epsilon = SUM_TOL);
    assert_abs_diff_eq!(quantile(&v, 0.95), 3.85, epsilon = 1e-14);
    let s = stats("c", [4.0, f64::NAN, 1.0, 3.0, 2.0].into_iter());
    assert_eq!(s.n, 4);
    assert_abs_diff_eq!(s.mean, 2.5);
}

#[test]
fn a_grid_is_the_product_in_order() {
    let st = study(&format!(
        r#"
scenario = "{}"
variants = ["switch", "mrac"]
[[param]]
key = "controller.switch.eps"
values = [0.01, 0.1, 1.0]
[[param]]
name = "R"
keys = ["controller.mrac.region[0].gamma_f", "controller.mrac.region[1].gamma_f"]
linspace = [1.0, 3.0, 2]
"#,
        example("examples/paper/eq43-case1.toml")
    ))
    .unwrap();
    assert_eq!(st.grid_shape(), vec![3, 2]);
    assert_eq!(st.points(), 6);
    assert_eq!(st.runs(), 12);
    // Point 3 = grid (1, 1): eps = 0.1, both gamma_f = 3 (the first axis varies slowest).
    let (p, _) = st.point(3);
    assert_eq!(p.coords, vec![1, 1]);
    let v: Vec<String> = p.edits.iter().map(|(k, v)| format!("{k}={v}")).collect();
    assert_eq!(
        v,
        [
            "controller.switch.eps=0.1",
            "controller.mrac.region[0].gamma_f=3.0",
            "controller.mrac.region[1].gamma_f=3.0"
        ]
    );
    assert_eq!(
        st.columns(),
        [
            "controller.switch.eps",
            "controller.mrac.region[0].gamma_f",
            "controller.mrac.region[1].gamma_f"
        ]
    );
    // Run 7 is variant 1 (mrac) at point 3, and its scenario has the values.
    let (sc, kind, cells) = st.scenario_of(7).unwrap();
    assert_eq!(kind.as_str(), "mrac");
    assert_eq!(cells, ["0.1", "3", "3"]);
    assert_abs_diff_eq!(sc.controller.mrac.as_ref().unwrap().region[1].gamma_f, 3.0);
    assert_eq!(
        sc.value_at("controller.switch.eps"),
        Some(toml::Value::Float(0.1))
    );
}

#[test]
fn draws_depend_on_seed_and_sample_only() {
    let st = monte_carlo();
    assert_eq!(st.points(), 3);
    let cols = st.columns();
    // t_end, m, mu, then a21, a22, b2 of both regions.
    assert_eq!(cols.len(), 3 + 6);
    assert_eq!(cols[3], "plant.region[0].a[1][0]");
    assert_eq!(cols[5], "plant.region[0].b[1]");
    // The same index gives the same scenario whatever ran before, in any order.
    let forward: Vec<_> = (0..st.runs())
        .map(|i| st.scenario_of(i).unwrap().2)
        .collect();
    let backward: Vec<_> = (0..st.runs())
        .rev()
        .map(|i| st.scenario_of(i).unwrap().2)
        .collect();
    let mut backward = backward;
    backward.reverse();
    assert_eq!(forward, backward);
    // Sample s draws from SplitMix64(seed + s): m = U(0.9, 1.1) first, then mu's factor.
    let mut rng = SplitMix64::new(7 + 2);
    let m = rng.uniform(0.9, 1.1);
    let f = 1.0 + rng.uniform(-0.1, 0.1);
    let (p, _) = st.point(2);
    assert_abs_diff_eq!(p.edits[1].1.as_float().unwrap(), m);
    // mu's nominal is 20.4 in the file.
    assert_abs_diff_eq!(p.edits[2].1.as_float().unwrap(), 20.4 * f);
    // Every variant of a point sees the same plant.
    let a: Vec<_> = (6..9).map(|i| st.scenario_of(i).unwrap().0.plant).collect();
    assert_eq!(a[0], a[1]);
    assert_eq!(a[1], a[2]);
}

#[test]
fn normal_draws_have_their_moments() {
    // 20 000 Box-Muller draws: the sample mean is within 5 standard errors (5 / sqrt(n)) of 0
    // and the sample variance within 5 of its standard errors (sqrt(2 / n)) of 1.
    let mut rng = SplitMix64::new(3);
    let n = 20_000;
    let z: Vec<f64> = (0..n)
        .map(|_| pwlctl_studies::study::draw::std_normal(&mut rng))
        .collect();
    let mean = z.iter().sum::<f64>() / n as f64;
    let var = z.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
    let nf = n as f64;
    assert!(mean.abs() < 5.0 / nf.sqrt(), "mean {mean}");
    assert!(
        (var - 1.0).abs() < 5.0 * (2.0 / nf).sqrt(),
        "variance {var}"
    );
}

#[test]
fn bad_study_files_name_the_key() {
    let sc = example("examples/paper/eq43-case1.toml");
    let cases = [
        (
            format!("scenario = \"{sc}\"\nvariants = [\"pid\"]\nfoo = 1"),
            "foo",
        ),
        ("variants = [\"pid\"]".to_string(), "scenario"),
        (
            format!("scenario = \"{sc}\"\nvariants = [\"pid\", \"pid\"]"),
            "variants[1]",
        ),
        (
            format!("scenario = \"{sc}\"\nvariants = [\"pd\"]"),
            "--controller pd",
        ),
        (
            format!(
                "scenario = \"{sc}\"\nvariants = [\"pid\"]\n[[param]]\nkey = \"simulation.dt\"\nvalues = [1.0]\nuniform = [0.0, 1.0]"
            ),
            "param[0]",
        ),
        (
            format!(
                "scenario = \"{sc}\"\nvariants = [\"pid\"]\n[[param]]\nkey = \"simulation.dt\"\nuniform = [0.0, 1.0]"
            ),
            "samples",
        ),
        (
            format!(
                "scenario = \"{sc}\"\nvariants = [\"pid\"]\nsamples = 3\n[[param]]\nkey = \"simulation.dt\"\nvalues = [0.01]"
            ),
            "samples",
        ),
        (
            format!("scenario = \"{sc}\"\nvariants = [\"pid\"]\nwindow = \"nope\""),
            "window",
        ),
        (
            format!(
                "scenario = \"{sc}\"\nvariants = [\"pid\"]\nsamples = 2\n[[param]]\nkey = \"controller.mrac.sigma_x\"\npercent = 10"
            ),
            "param[0].percent",
        ),
        (
            format!(
                "scenario = \"{sc}\"\nvariants = [\"pid\"]\n[[param]]\nkey = \"simulation.dt\"\nlinspace = [0.01, 0.02, 2.5]"
            ),
            "param[0].linspace",
        ),
        (
            format!(
                "scenario = \"{sc}\"\nvariants = [\"pid\"]\n[[param]]\nkey = \"simulation.dt\"\nlogspace = [0.0, 0.02, 3]"
            ),
            "param[0].logspace",
        ),
        (
            format!(
                "scenario = \"{sc}\"\nvariants = [\"pid\"]\nsamples = 2\n[[param]]\nmatrix = \"last_row\"\nuniform = [0.0, 1.0]"
            ),
            "param[0].uniform",
        ),
    ];
    for (text, key) in cases {
        let e = study(&text)
            .err()
            .unwrap_or_else(|| panic!("accepted: {text}"));
        assert!(
            e.key == key,
            "expected key `{key}`, got `{}` ({}) for\n{text}",
            e.key,
            e.reason
        );
    }
}

#[test]
fn rows_round_trip_and_shards_join_to_the_whole() {
    let st = monte_carlo();
    let all: Vec<usize> = (0..st.runs()).collect();
    let rows = st.run_many(&all, Some(2), &|| {}).unwrap();
    assert_eq!(rows.len(), 9);
    assert!(rows.iter().all(|r| r.completed()), "{rows:?}");
    let mut whole = Vec::new();
    write_csv(&st, &rows, &mut whole).unwrap();
    let back = read_csv(&st, whole.as_slice()).unwrap();
    assert_eq!(back, rows);
    // One thread gives the same rows.
    let one = st.run_many(&all, Some(1), &|| {}).unwrap();
    assert_eq!(one, rows);
    // Shards 0/2 and 1/2, written and read back, join to the same file.
    let part = |k: usize| {
        let idx: Vec<usize> = all.iter().copied().filter(|i| i % 2 == k).collect();
        let r = st.run_many(&idx, Some(1), &|| {}).unwrap();
        let mut b = Vec::new();
        write_csv(&st, &r, &mut b).unwrap();
        read_csv(&st, b.as_slice()).unwrap()
    };
    let (p1, p0) = (part(1), part(0));
    let joined = join(&st, vec![p1.clone(), p0.clone()], true).unwrap();
    let mut merged = Vec::new();
    write_csv(&st, &joined, &mut merged).unwrap();
    assert_eq!(
        String::from_utf8(merged).unwrap(),
        String::from_utf8(whole).unwrap()
    );
    // (As JSON: the summaries hold NaN for windows no run reached, and NaN != NaN.)
    let json = |r: &[pwlctl_studies::study::RunRow]| {
        serde_json::to_string(&summarize(&st, r, None)).unwrap()
    };
    assert!(json(&joined) == json(&rows), "the summaries differ");
    // A missing shard, or one given twice, is refused.
    assert!(
        join(&st, vec![p0.clone()], true)
            .unwrap_err()
            .contains("missing")
    );
    assert!(
        join(&st, vec![p0.clone(), p0], true)
            .unwrap_err()
            .contains("two shards")
    );
    // Another study's file is refused.
    let other = study(&format!(
        "scenario = \"{}\"\nvariants = [\"pid\"]",
        example("examples/paper/eq43-case1.toml")
    ))
    .unwrap();
    let mut b = Vec::new();
    write_csv(&other, &[], &mut b).unwrap();
    assert!(read_csv(&st, b.as_slice()).unwrap_err().contains("header"));
}

#[test]
fn a_row_has_the_metrics_of_its_run() {
    let st = monte_carlo();
    let o = st.run_index(5, true).unwrap();
    let sc = o.scenario.as_ref().unwrap();
    let r = o.result.as_ref().unwrap();
    // Independently: the metrics of the trace over the scenario's windows.
    let m = metrics(&r.trace, &Window::all()).unwrap();
    let names = st.metric_columns();
    let at = |c: &str| o.row.metrics[names.iter().position(|n| n == c).unwrap()].unwrap();
    assert_abs_diff_eq!(at("all.mse.x2"), m.mse[1]);
    assert_abs_diff_eq!(at("all.itae.x1"), m.itae[0]);
    assert_abs_diff_eq!(at("all.max_abs_u"), m.max_abs_u);
    assert_abs_diff_eq!(at("all.region_changes"), m.region_changes.len() as f64);
    let w = &sc.windows[1];
    let mw = metrics(&r.trace, w).unwrap();
    assert_abs_diff_eq!(at(&format!("{}.mse.x1", w.name)), mw.mse[0]);
    assert_eq!(o.row.handovers, r.trace.handovers());
    assert_eq!(o.row.variant, "switch");
    // Run 5 is variant 2 at point 1.
    assert_eq!(o.row.point, 1);
}

#[test]
fn a_row_without_a_kept_trace_has_the_same_bits() {
    // `run_index(i, false)` (what `run_many` does) records the metrics online, the columns of
    // the step-response figures and the hand-overs instead of a trace; `run_index(i, true)`
    // computes the row from the whole trace with `metrics`. Every cell must agree bit for bit,
    // rise and settling times and overshoot included, over every window.
    let st = monte_carlo();
    let bits = |r: &pwlctl_studies::study::RunRow| -> Vec<Option<u64>> {
        r.metrics.iter().map(|m| m.map(f64::to_bits)).collect()
    };
    let mut step_figures = 0;
    for i in 0..st.runs() {
        let kept = st.run_index(i, true).unwrap().row;
        let online = st.run_index(i, false).unwrap().row;
        assert_eq!(bits(&kept), bits(&online), "run {i}");
        assert_eq!(kept.handovers, online.handovers, "run {i}");
        assert_eq!(
            (kept.status.as_str(), kept.status_t),
            (online.status.as_str(), online.status_t),
            "run {i}"
        );
        let names = st.metric_columns();
        let rise = names.iter().position(|n| n == "all.rise_time").unwrap();
        step_figures += usize::from(online.metrics[rise].is_some());
    }
    // The comparison covers runs that have a rise time, not only empty cells.
    assert!(step_figures > 0);
}

#[test]
fn diverging_and_rejected_points_are_recorded() {
    // R = 1e6 makes the MRAC diverge (at 0.27 s); eps = -1 is rejected by the scenario.
    let st = study(&format!(
        r#"
scenario = "{}"
variants = ["switch", "mrac"]
[[param]]
key = "simulation.t_end"
values = [4.0]
[[param]]
name = "R"
keys = ["controller.mrac.region[0].gamma_f", "controller.mrac.region[0].gamma_k", "controller.mrac.region[1].gamma_f", "controller.mrac.region[1].gamma_k"]
values = [1.0, 1e6]
[[param]]
key = "controller.switch.eps"
values = [0.1, -1.0]
"#,
        example("examples/paper/eq43-case1.toml")
    ))
    .unwrap();
    let all: Vec<usize> = (0..st.runs()).collect();
    let rows = st.run_many(&all, None, &|| {}).unwrap();
    assert_eq!(rows.len(), 8);
    // Point order: (R, eps) = (1, 0.1), (1, -1), (1e6, 0.1), (1e6, -1); variant switch, mrac.
    let status: Vec<&str> = rows.iter().map(|r| r.status.as_str()).collect();
    assert_eq!(status[0], "completed");
    assert_eq!(status[1], "completed");
    assert_eq!(status[2], "error");
    assert!(
        rows[2].error.contains("controller.switch.eps"),
        "{}",
        rows[2].error
    );
    assert_eq!(rows[2].values[5], "-1");
    assert_eq!(status[5], "diverged");
    assert!(rows[5].status_t.is_some());
    assert!(rows[5].metrics.iter().all(Option::is_none));
    let sum = summarize(&st, &rows, None);
    assert_eq!(sum.variants[1].failures, 3);
    assert_eq!(sum.variants[0].errors, 2);
}

#[test]
fn an_exported_run_reproduces_its_row() {
    let st = monte_carlo();
    for i in [4, 8] {
        let o = st.run_index(i, true).unwrap();
        let text = st.export_scenario(i).unwrap();
        let sc = Scenario::from_text(&text, "exported.toml", None).unwrap();
        // The perturbed hydraulic plant is written as matrices and reads back the same.
        assert_eq!(sc.plant, o.scenario.as_ref().unwrap().plant);
        let r = runner::run(&sc, sc.controller.kind).unwrap();
        let m = metrics(&r.trace, &Window::all()).unwrap();
        let names = st.metric_columns();
        let k = names.iter().position(|n| n == "all.mse.x1").unwrap();
        // Exactly the same run: the same bits.
        assert_eq!(o.row.metrics[k].unwrap().to_bits(), m.mse[0].to_bits());
    }
}

// ---- The robustness study as it was before it became a preset of `sweep` (copied from
// crates/sim/src/robustness.rs at commit e33ef6b), the reference for the preset's numbers. ----

fn old_perturb(plant: &PwlPlant, spread: f64, rng: &mut SplitMix64) -> PwlPlant {
    let mut p = plant.clone();
    for (a, b) in p.a.iter_mut().zip(p.b.iter_mut()) {
        let n = a.nrows();
        if n == 0 {
            continue;
        }
        for j in 0..n {
            a[(n - 1, j)] *= 1.0 + rng.uniform(-spread, spread);
        }
        b[n - 1] *= 1.0 + rng.uniform(-spread, spread);
    }
    p
}

fn old_median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

/// (wins_all_states, failures, median_mse, per-plant MSE) of the old `study`.
#[allow(clippy::type_complexity)]
fn old_study(
    variants: &[Variant],
    plants: usize,
    spread: f64,
    seed: u64,
) -> (Vec<usize>, Vec<usize>, Vec<Vec<f64>>, Vec<Vec<Vec<f64>>>) {
    let mut results = Vec::new();
    for k in 0..plants {
        let mut rng = SplitMix64::new(seed.wrapping_add(k as u64));
        let plant = old_perturb(variants[0].scenario.pwl("test").unwrap(), spread, &mut rng);
        let mut mse = Vec::new();
        let mut failed = Vec::new();
        for v in variants {
            let mut sc = v.scenario.clone();
            sc.plant = pwlctl_sim::plant::PlantModel::Pwl(plant.clone());
            let r = runner::run(&sc, v.kind).unwrap();
            let ok = r.status == RunStatus::Completed;
            let m = metrics(&r.trace, &Window::all())
                .map(|m| m.mse)
                .unwrap_or_default();
            mse.push(if ok { m } else { vec![f64::NAN; sc.n] });
            failed.push(!ok);
        }
        results.push((mse, failed));
    }
    let nv = variants.len();
    let n = variants[0].scenario.n;
    let mut wins = vec![0; nv];
    let mut failures = vec![0; nv];
    for (mse, failed) in &results {
        for (i, f) in failed.iter().enumerate() {
            failures[i] += usize::from(*f);
        }
        for (i, w) in wins.iter_mut().enumerate() {
            let beats = (0..nv).filter(|&o| o != i).all(|o| {
                (0..n).all(|j| {
                    let (a, b) = (mse[i][j], mse[o][j]);
                    a.is_finite() && (!b.is_finite() || a < b)
                })
            });
            if beats && nv > 1 {
                *w += 1;
            }
        }
    }
    let median_mse = (0..nv)
        .map(|i| {
            (0..n)
                .map(|j| old_median(results.iter().map(|r| r.0[i][j]).collect()))
                .collect()
        })
        .collect();
    (
        wins,
        failures,
        median_mse,
        results.into_iter().map(|r| r.0).collect(),
    )
}

fn bits(v: &[Vec<f64>]) -> Vec<Vec<u64>> {
    v.iter()
        .map(|r| r.iter().map(|x| x.to_bits()).collect())
        .collect()
}

#[test]
fn the_robustness_preset_keeps_the_old_numbers() {
    // A 5 s horizon (to keep the debug build quick) and a spread of 0.6, large enough for
    // some plants to defeat some controllers, on the eq43 residual example.
    for (file, spread) in [
        ("examples/switching/eq45-case1-identifier.toml", 0.2),
        ("examples/switching/eq43-case1-residual.toml", 0.6),
    ] {
        let path = root().join(file);
        let base = Scenario::load(&path)
            .unwrap()
            .with_overrides(&[("simulation.t_end".into(), toml::Value::Float(5.0))])
            .unwrap();
        let labels: Vec<String> = ["pid", "mrac", "switch"].map(String::from).to_vec();
        let variants: Vec<Variant> = labels
            .iter()
            .map(|l| Variant::parse(&base, l).unwrap())
            .collect();
        let (plants, seed) = (6, 11);
        let (wins, failures, median, per_plant) = old_study(&variants, plants, spread, seed);
        let st = robustness::preset(&base, &path, "", &labels, plants, spread, seed).unwrap();
        let all: Vec<usize> = (0..st.runs()).collect();
        let rows = st.run_many(&all, Some(2), &|| {}).unwrap();
        let new = robustness::from_rows(&st, &rows, spread);
        // The same numbers, bit for bit: the same draws in the same order, the same runs.
        assert_eq!(new.wins_all_states, wins, "{file}");
        assert_eq!(new.failures, failures, "{file}");
        assert_eq!(bits(&new.median_mse), bits(&median), "{file}");
        for (k, p) in new.results.iter().enumerate() {
            assert_eq!(p.index, k);
            assert_eq!(bits(&p.mse), bits(&per_plant[k]), "{file}, plant {k}");
        }
    }
}

#[test]
fn a_variant_resolved_again_without_edits_is_the_same_scenario() {
    // `Study::scenario_of` takes the variant's scenario as it is when the point edits no key
    // (the robustness preset, a study of the plant's last row only) instead of resolving its
    // file again; that is the same run only if resolving again gives an equal scenario.
    for (file, labels) in [
        ("bench/peers/peers.toml", &["mrac", "mrac:R=1.0"][..]),
        (
            "examples/switching/eq45-case1-identifier.toml",
            &["pid", "mrac", "switch", "switch:residual"][..],
        ),
        ("examples/paper/eq43-case1.toml", &["pid", "mrac:R=0.5"][..]),
    ] {
        let base = Scenario::load(&root().join(file)).unwrap();
        for l in labels {
            let v = Variant::parse(&base, l).unwrap();
            let again = v.scenario.with_overrides(&[]).unwrap();
            assert!(again == v.scenario, "{file}, variant {l}");
        }
    }
}

#[test]
fn a_plant_perturbed_in_place_has_the_bits_of_a_fresh_copy() {
    // `perturb_last_row_into` (a study's runs reuse one copy of the variant's plant) against
    // `perturb_last_row` (a fresh copy) and `old_perturb` above (the rule as it was first
    // written): the same draws in the same order, the same products, so the same bits, whatever
    // the plant held before (a plant perturbed by another seed, one of another shape).
    use pwlctl_studies::study::draw::{Entry, perturb_last_row, perturb_last_row_into};
    let sc = Scenario::load(&root().join("examples/switching/eq45-case1-identifier.toml")).unwrap();
    let plant = sc.pwl("test").unwrap().clone();
    let flat = |p: &PwlPlant| -> Vec<u64> {
        let a = p.a.iter().flat_map(|m| m.iter().copied());
        let b = p.b.iter().flat_map(|v| v.iter().copied());
        let c = p.c.iter().flat_map(|v| v.iter().copied());
        a.chain(b).chain(c).map(f64::to_bits).collect()
    };
    let mut reused = plant.clone();
    let mut other = PwlPlant {
        a: vec![],
        b: vec![],
        c: vec![],
    };
    for seed in 0..20 {
        let (fresh, vals) = perturb_last_row(&plant, 0.3, &mut SplitMix64::new(seed));
        let old = old_perturb(&plant, 0.3, &mut SplitMix64::new(seed));
        assert_eq!(flat(&fresh), flat(&old), "seed {seed}");
        let mut seen = Vec::new();
        let mut rng = SplitMix64::new(seed);
        perturb_last_row_into(&mut reused, &plant, 0.3, &mut rng, |i, at, x| {
            seen.push((i, at, x.to_bits()));
        });
        assert_eq!(flat(&reused), flat(&fresh), "seed {seed}");
        let mut rng = SplitMix64::new(seed);
        perturb_last_row_into(&mut other, &plant, 0.3, &mut rng, |_, _, _| {});
        assert_eq!(flat(&other), flat(&fresh), "seed {seed}");
        // The values reported, in order, and where they lie.
        let bits: Vec<u64> = seen.iter().map(|s| s.2).collect();
        let want: Vec<u64> = vals.iter().map(|v| v.1.to_bits()).collect();
        assert_eq!(bits, want, "seed {seed}");
        let n = plant.a[0].nrows();
        assert_eq!(seen[0].1, Entry::A(n - 1, 0));
        assert_eq!(seen[n].1, Entry::B(n - 1));
        assert_eq!(vals[n].0, format!("plant.region[0].b[{}]", n - 1));
        // A different plant for the next seed: `other` of another shape again.
        other.a.pop();
    }
}

#[test]
fn rows_of_many_runs_are_the_rows_of_each_run_alone() {
    // `run_many` takes the variants' scenarios from a cache per thread and writes each run's
    // perturbed plant into it; `run_index` builds each run's scenario afresh. The rows must be
    // the same, bit for bit, in the robustness preset (a perturbed plant, no key edits) and in
    // a study that also edits keys.
    let path = root().join("examples/switching/eq45-case1-identifier.toml");
    let base = Scenario::load(&path)
        .unwrap()
        .with_overrides(&[("simulation.t_end".into(), toml::Value::Float(3.0))])
        .unwrap();
    let labels: Vec<String> = ["pid", "mrac", "switch"].map(String::from).to_vec();
    let preset = robustness::preset(&base, &path, "", &labels, 4, 0.4, 3).unwrap();
    for st in [preset, monte_carlo()] {
        let all: Vec<usize> = (0..st.runs()).collect();
        let rows = st.run_many(&all, Some(1), &|| {}).unwrap();
        for (i, r) in rows.iter().enumerate() {
            let alone = st.run_index(i, false).unwrap().row;
            let b = |r: &pwlctl_studies::study::RunRow| -> Vec<Option<u64>> {
                r.metrics.iter().map(|m| m.map(f64::to_bits)).collect()
            };
            assert_eq!(b(r), b(&alone), "run {i}");
            assert_eq!(r.values, alone.values, "run {i}");
            assert_eq!(r.handovers, alone.handovers, "run {i}");
            assert_eq!(r.status, alone.status, "run {i}");
            assert_eq!(r.error, alone.error, "run {i}");
        }
        // The perturbed plants differ from run to run (the cache is rewritten, not reused as
        // it was).
        assert!(rows.windows(2).any(|w| w[0].values != w[1].values));
    }
}
