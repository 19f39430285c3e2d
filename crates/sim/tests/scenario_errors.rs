//! Malformed scenarios are refused with an error that names the key, never a panic; keys with
//! documented defaults (docs/scenario-format.md) may be removed.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use pwlctl_sim::scenario::Scenario;
use toml::Value;

const BASE: &str = include_str!("../../../examples/paper/eq43-case1.toml");

/// Keys of the preset that have a default (docs/scenario-format.md), as dotted paths with
/// `[]` standing for any array index.
const OPTIONAL: &[&str] = &[
    "name",
    "description",
    "plant.parameters",
    "plant.parameters.k",
    "plant.parameters.gamma",
    "plant.parameters.m",
    "plant.parameters.s",
    "plant.parameters.s1",
    "plant.parameters.s2",
    "plant.parameters.mu",
    "plant.parameters.l_p",
    "plant.parameters.d_p",
    "plant.parameters.k_pv",
    "plant.parameters.p_in",
    "reference_model.source",
    "controller.kind",
    "controller.switch",
    "controller.pid.integrator",
    "controller.pid.anti_windup",
    "controller.pid.u_min",
    "controller.pid.u_max",
    "controller.pid.derivative_filter",
    "controller.pid.region[].kd",
    "controller.mrac.sharing",
    "controller.mrac.bounds",
    "controller.mrac.sigma",
    "controller.mrac.dead_zone",
    "controller.mrac.region[].gamma_f",
    "controller.mrac.region[].gamma_k",
    "controller.mrac.region[].f0",
    "controller.mrac.region[].k0",
    "controller.switch.criterion",
    "controller.switch.eps",
    "controller.switch.pinv_zero",
    "controller.switch.singular_guard",
    "controller.switch.latch",
    "controller.switch.mrac_init",
    "controller.switch.adapt_in_pid",
    "controller.switch.t_min",
    "controller.switch.t_hold",
    "controller.switch.t_blend",
    "reference.at_break",
    "simulation.solver",
    "simulation.x0",
    "metrics",
    "metrics.window",
    "metrics.window[].start_inclusive",
    "metrics.window[].end_inclusive",
    "names",
    "names.states",
    "names.units",
    "names.input",
    "names.input_unit",
];

/// Every key path of `v` with its value: `a.b[1].c`.
fn paths(v: &Value, prefix: &str, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Table(t) => {
            for (k, x) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                out.push((p.clone(), x.clone()));
                paths(x, &p, out);
            }
        }
        Value::Array(a) if a.iter().all(Value::is_table) => {
            for (i, x) in a.iter().enumerate() {
                let p = format!("{prefix}[{i}]");
                paths(x, &p, out);
            }
        }
        _ => {}
    }
}

/// Splits `a.b[1].c` into steps.
fn steps(path: &str) -> Vec<(String, Option<usize>)> {
    path.split('.')
        .map(|s| match s.find('[') {
            Some(i) => (
                s[..i].to_string(),
                Some(s[i + 1..s.len() - 1].parse().unwrap()),
            ),
            None => (s.to_string(), None),
        })
        .collect()
}

fn edit(root: &mut Value, path: &str, f: impl FnOnce(&mut toml::Table, &str)) {
    let st = steps(path);
    let mut cur = root;
    for (k, idx) in &st[..st.len() - 1] {
        cur = cur.as_table_mut().unwrap().get_mut(k).unwrap();
        if let Some(i) = idx {
            cur = cur.as_array_mut().unwrap().get_mut(*i).unwrap();
        }
    }
    let (last, idx) = &st[st.len() - 1];
    assert!(idx.is_none(), "edit of an array element {path}");
    f(cur.as_table_mut().unwrap(), last);
}

fn generic(path: &str) -> String {
    let mut s = String::new();
    let mut in_idx = false;
    for c in path.chars() {
        match c {
            '[' => {
                in_idx = true;
                s.push('[');
            }
            ']' => {
                in_idx = false;
                s.push(']');
            }
            _ if in_idx => {}
            _ => s.push(c),
        }
    }
    s
}

fn check(doc: &Value, what: &str) -> Result<Scenario, String> {
    let text = toml::to_string(doc).unwrap();
    // As `pwlctl validate` does: load, require the sections of the file's controller kind, and
    // build every controller present.
    let load = || {
        Scenario::from_text(&text, "t.toml", None)
            .and_then(|s| s.require(s.controller.kind).map(|()| s))
            .and_then(|s| s.check().map(|()| s))
    };
    match std::panic::catch_unwind(load) {
        Ok(Ok(s)) => Ok(s),
        Ok(Err(e)) => {
            let msg = e.to_string();
            assert!(!msg.contains('\n'), "{what}: multi-line message: {msg}");
            assert!(
                msg.starts_with("t.toml: "),
                "{what}: message does not name the file: {msg}"
            );
            Err(msg)
        }
        Err(_) => panic!("{what}: panicked"),
    }
}

fn base() -> Value {
    toml::from_str(BASE).unwrap()
}

fn all_paths() -> Vec<(String, Value)> {
    let mut out = Vec::new();
    paths(&base(), "", &mut out);
    out
}

/// The error names the key: the full path, or (for a missing key) its parent path and its name.
fn names_key(msg: &str, path: &str) -> bool {
    let last = steps(path).last().unwrap().0.clone();
    msg.contains(path) || msg.contains(&format!("`{last}`")) && msg.contains(&last)
}

#[test]
fn the_preset_is_valid() {
    check(&base(), "preset").unwrap();
}

#[test]
fn each_key_removed() {
    for (path, _) in all_paths() {
        let mut doc = base();
        edit(&mut doc, &path, |t, k| {
            t.remove(k);
        });
        let optional = OPTIONAL.contains(&generic(&path).as_str());
        match check(&doc, &format!("removing {path}")) {
            Ok(_) => assert!(optional, "removing required key {path} was accepted"),
            Err(msg) => {
                assert!(!optional, "removing optional key {path} failed: {msg}");
                assert!(
                    names_key(&msg, &path),
                    "removing {path}: message does not name it: {msg}"
                );
            }
        }
    }
}

#[test]
fn each_value_of_the_wrong_type() {
    for (path, v) in all_paths() {
        let wrong = match v {
            Value::String(_) => Value::Integer(7),
            Value::Table(_) => continue, // a table replaced wholesale is covered by removal
            Value::Array(ref a) if a.iter().all(Value::is_table) => continue,
            _ => Value::String("oops".into()),
        };
        let mut doc = base();
        edit(&mut doc, &path, |t, k| {
            t.insert(k.to_string(), wrong);
        });
        let msg = check(&doc, &format!("wrong type at {path}")).expect_err(&path);
        assert!(
            msg.contains(&path),
            "wrong type at {path}: message does not name it: {msg}"
        );
    }
}

#[test]
fn nan_in_each_number() {
    for (path, v) in all_paths() {
        let nanned = match v {
            Value::Float(_) | Value::Integer(_) => Value::Float(f64::NAN),
            Value::Array(a)
                if a.iter().all(|x| x.is_float() || x.is_integer()) && !a.is_empty() =>
            {
                let mut a = a.clone();
                a[0] = Value::Float(f64::NAN);
                Value::Array(a)
            }
            Value::Array(a) if a.iter().all(Value::is_array) && !a.is_empty() => {
                let mut a = a.clone();
                a[0].as_array_mut().unwrap()[0] = Value::Float(f64::NAN);
                Value::Array(a)
            }
            _ => continue,
        };
        if path == "regions.state" {
            continue; // an index: NaN is a wrong type, covered above
        }
        let mut doc = base();
        edit(&mut doc, &path, |t, k| {
            t.insert(k.to_string(), nanned);
        });
        let msg = check(&doc, &format!("NaN at {path}")).expect_err(&path);
        assert!(
            msg.contains(&path),
            "NaN at {path}: message does not name it: {msg}"
        );
    }
}

#[test]
fn unknown_key_in_each_table() {
    let mut tables = vec![String::new()];
    tables.extend(
        all_paths()
            .into_iter()
            .filter(|(_, v)| v.is_table())
            .map(|(p, _)| p),
    );
    // Elements of arrays of tables too.
    for (p, v) in all_paths() {
        if let Value::Array(a) = v
            && a.iter().all(Value::is_table)
        {
            tables.extend((0..a.len()).map(|i| format!("{p}[{i}]")));
        }
    }
    for t in tables {
        let mut doc = base();
        let key = if t.is_empty() {
            "bogus".to_string()
        } else {
            format!("{t}.bogus")
        };
        if t.is_empty() {
            doc.as_table_mut()
                .unwrap()
                .insert("bogus".into(), Value::Integer(1));
        } else {
            edit(&mut doc, &key, |tb, k| {
                tb.insert(k.to_string(), Value::Integer(1));
            });
        }
        let msg = check(&doc, &format!("unknown key {key}")).expect_err(&key);
        assert!(msg.contains("bogus"), "unknown key {key}: {msg}");
    }
}

#[test]
fn bad_values_name_their_key() {
    let cases: &[(&str, &str, Value)] =
        &[
            ("negative step", "simulation.dt", Value::Float(-0.01)),
            ("zero step", "simulation.dt", Value::Float(0.0)),
            ("negative horizon", "simulation.t_end", Value::Float(-1.0)),
            (
                "horizon not a whole number of steps",
                "simulation.t_end",
                Value::Float(40.005),
            ),
            (
                "non-Hurwitz reference model",
                "reference_model.region[1].a",
                toml::from_str::<toml::Table>("v = [[0.0, 1.0], [5.0, -5.0]]").unwrap()["v"]
                    .clone(),
            ),
            (
                "wrong-length matrix",
                "reference_model.region[0].a",
                toml::from_str::<toml::Table>("v = [[0.0, 1.0], [-10.0, -5.0], [1.0, 1.0]]")
                    .unwrap()["v"]
                    .clone(),
            ),
            (
                "ragged matrix",
                "controller.mrac.region[0].p",
                toml::from_str::<toml::Table>("v = [[3.0, 1.0], [1.0]]").unwrap()["v"].clone(),
            ),
            (
                "wrong-length vector",
                "reference_model.region[0].b",
                toml::from_str::<toml::Table>("v = [0.0, 2.0, 1.0]").unwrap()["v"].clone(),
            ),
            (
                "wrong-length gain",
                "controller.pid.region[1].kp",
                toml::from_str::<toml::Table>("v = [15.0]").unwrap()["v"].clone(),
            ),
            (
                "indefinite P",
                "controller.mrac.region[0].p",
                toml::from_str::<toml::Table>("v = [[1.0, 2.0], [2.0, 1.0]]").unwrap()["v"].clone(),
            ),
            (
                "non-symmetric P",
                "controller.mrac.region[1].p",
                toml::from_str::<toml::Table>("v = [[3.0, 1.0], [0.0, 2.0]]").unwrap()["v"].clone(),
            ),
            ("eps <= 0", "controller.switch.eps", Value::Float(0.0)),
            (
                "negative sigma",
                "controller.mrac.sigma",
                Value::Float(-1.0),
            ),
            (
                "bounds disordered",
                "controller.mrac.bounds",
                toml::from_str::<toml::Table>("v = [1.0, -1.0]").unwrap()["v"].clone(),
            ),
            ("state index 0", "regions.state", Value::Integer(0)),
            ("state index 3", "regions.state", Value::Integer(3)),
            ("negative mass", "plant.parameters.m", Value::Float(-1.0)),
            ("zero guide hole", "plant.parameters.d_p", Value::Float(0.0)),
            (
                "unknown reading",
                "plant.reading",
                Value::String("eq44".into()),
            ),
            (
                "unknown solver",
                "simulation.solver",
                Value::String("euler".into()),
            ),
            (
                "x0 wrong length",
                "simulation.x0",
                toml::from_str::<toml::Table>("v = [0.0]").unwrap()["v"].clone(),
            ),
            (
                "derivative gain without filter",
                "controller.pid.region[0].kd",
                toml::from_str::<toml::Table>("v = [1.0, 0.0]").unwrap()["v"].clone(),
            ),
            (
                "limits disordered",
                "controller.pid.u_min",
                Value::Float(10.0),
            ),
        ];
    for (what, path, v) in cases {
        let mut doc = base();
        if *path == "controller.pid.u_min" {
            edit(&mut doc, "controller.pid.u_max", |t, k| {
                t.insert(k.to_string(), Value::Float(1.0));
            });
        }
        edit(&mut doc, path, |t, k| {
            t.insert(k.to_string(), v.clone());
        });
        let msg = check(&doc, what).expect_err(what);
        assert!(
            msg.contains(path),
            "{what}: message does not name {path}: {msg}"
        );
    }
}

#[test]
fn region_count_mismatch() {
    let mut doc = base();
    edit(&mut doc, "controller.pid.region", |t, k| {
        let a = t.get_mut(k).unwrap().as_array_mut().unwrap();
        a.pop();
    });
    let msg = check(&doc, "one PID region missing").unwrap_err();
    assert!(msg.contains("controller.pid.region"), "{msg}");
}

#[test]
fn toml_syntax_error_is_one_line() {
    let msg = Scenario::from_text("[plant\nkind = 1", "t.toml", None)
        .unwrap_err()
        .to_string();
    assert!(!msg.contains('\n') && msg.contains("syntax"), "{msg}");
}
