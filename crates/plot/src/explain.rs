//! What a figure explains beyond its curves: axis labels with names and units ([`Labels`]),
//! region thresholds ([`Threshold`]), marker lines and notes ([`Decor`]), the symmetric-log
//! axis for diverged curves ([`symlog`]) and the detection of curves hidden under identical
//! ones ([`identical_to`]).

use pwlctl_sim::scenario::Names;
use pwlctl_sim::trace::Trace;

/// One axis label: the short text beside the axis (`x1 [mm]`) and, when the scenario names the
/// quantity, a caption above the panel (`x1: piston position [mm]`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AxisLabel {
    /// Beside the axis.
    pub axis: String,
    /// Above the panel, if any.
    pub caption: Option<String>,
}

impl AxisLabel {
    /// A label without caption.
    pub fn plain(axis: impl Into<String>) -> Self {
        Self {
            axis: axis.into(),
            caption: None,
        }
    }
}

/// The axis labels of a run's figures: one per state, per error, the input, and the adaptive
/// parameters `F1..Fn, K`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Labels {
    /// States `x1..xn`.
    pub states: Vec<AxisLabel>,
    /// Errors `e1..en`.
    pub errors: Vec<AxisLabel>,
    /// The input `u`.
    pub input: AxisLabel,
    /// `F1..Fn` then `K`.
    pub gains: Vec<AxisLabel>,
}

/// `text [unit]`, or `text` without a unit.
fn with_unit(text: &str, unit: Option<&str>) -> String {
    match unit {
        Some(u) => format!("{text} [{u}]"),
        None => text.to_string(),
    }
}

/// The unit of a ratio `num / den`: `V/mm`, `1/mm` without a numerator unit, `V` without a
/// denominator unit, none without either. Compound units are parenthesised (`V/(mm/s)`).
pub fn unit_ratio(num: Option<&str>, den: Option<&str>) -> Option<String> {
    let wrap = |u: &str| {
        if u.contains(['/', '*', ' ', '^']) {
            format!("({u})")
        } else {
            u.to_string()
        }
    };
    match (num, den) {
        (Some(a), Some(b)) => Some(format!("{}/{}", wrap(a), wrap(b))),
        (None, Some(b)) => Some(format!("1/{}", wrap(b))),
        (Some(a), None) => Some(a.to_string()),
        (None, None) => None,
    }
}

impl Labels {
    /// `x1..xn`, `e1 = xm1 - x1`, `u`, `F1..Fn`, `K`, without units or captions.
    pub fn plain(n: usize) -> Self {
        Self::from_names(&Names::default(), n)
    }

    /// The labels of `n` states named by a scenario's `[names]`: `x1 [mm]` beside the axis and
    /// `x1: piston position [mm]` above the panel; the errors take their state's unit, `F_j`
    /// the unit of `u / x_j` and `K` that of `u / x1` (`r` is in the units of `x1`).
    pub fn from_names(names: &Names, n: usize) -> Self {
        let unit = |j: usize| names.units.get(j).map(String::as_str);
        let name = |j: usize| names.states.get(j).map(String::as_str);
        let input_unit = names.input_unit.as_deref();
        let states = (0..n)
            .map(|j| {
                let x = format!("x{}", j + 1);
                AxisLabel {
                    axis: with_unit(&x, unit(j)),
                    caption: name(j).map(|nm| with_unit(&format!("{x}: {nm}"), unit(j))),
                }
            })
            .collect();
        let errors = (0..n)
            .map(|j| {
                let e = format!("e{0} = xm{0} - x{0}", j + 1);
                AxisLabel {
                    axis: with_unit(&format!("e{}", j + 1), unit(j)),
                    caption: Some(match name(j) {
                        Some(nm) => with_unit(&format!("{e} ({nm})"), unit(j)),
                        None => with_unit(&e, unit(j)),
                    }),
                }
            })
            .collect();
        let input = AxisLabel {
            axis: with_unit("u", input_unit),
            caption: names
                .input
                .as_deref()
                .map(|nm| with_unit(&format!("u: {nm}"), input_unit)),
        };
        let mut gains: Vec<AxisLabel> = (0..n)
            .map(|j| {
                AxisLabel::plain(with_unit(
                    &format!("F{}", j + 1),
                    unit_ratio(input_unit, unit(j)).as_deref(),
                ))
            })
            .collect();
        gains.push(AxisLabel::plain(with_unit(
            "K",
            unit_ratio(input_unit, unit(0)).as_deref(),
        )));
        Self {
            states,
            errors,
            input,
            gains,
        }
    }

    /// The label of state `j` (0-based), `x{j+1}` past the end.
    pub fn state(&self, j: usize) -> AxisLabel {
        self.states
            .get(j)
            .cloned()
            .unwrap_or_else(|| AxisLabel::plain(format!("x{}", j + 1)))
    }

    /// The label of error `j` (0-based).
    pub fn error(&self, j: usize) -> AxisLabel {
        self.errors
            .get(j)
            .cloned()
            .unwrap_or_else(|| AxisLabel::plain(format!("e{0} = xm{0} - x{0}", j + 1)))
    }

    /// The label of `F_{j+1}` for `j < n`, of `K` for `j = n`.
    pub fn gain(&self, j: usize) -> AxisLabel {
        self.gains
            .get(j)
            .cloned()
            .unwrap_or_else(|| AxisLabel::plain(format!("F{}", j + 1)))
    }
}

/// A metric column `WINDOW.METRIC[.xJ]` of a study (`all.mse.x1`, `r+1.max_abs_u`) with its
/// unit from the scenario's `[names]` appended (`all.mse.x1 [mm^2]`): `mse` in the state's
/// unit squared, `ise` that times s, `iae` the unit times s, `itae` times s^2; rise and
/// settling times in s, the overshoot in %, the steady-state error in the unit of `x1`,
/// `control_effort` (the integral of `u^2`) in the input's unit squared times s, `max_abs_u`
/// in the input's unit. Without a unit to give, the column as it is.
pub fn metric_label(column: &str, names: &Names) -> String {
    let parts: Vec<&str> = column.split('.').collect();
    let state_unit = |s: &str| {
        s.strip_prefix('x')
            .and_then(|j| j.parse::<usize>().ok())
            .and_then(|j| j.checked_sub(1))
            .and_then(|j| names.units.get(j))
            .map(String::as_str)
    };
    let pow = |u: &str, p: &str| {
        if u.contains(['/', '*', ' ', '^']) {
            format!("({u}){p}")
        } else {
            format!("{u}{p}")
        }
    };
    let input = names.input_unit.as_deref();
    let x1 = names.units.first().map(String::as_str);
    let unit = match parts.as_slice() {
        [.., m, x] if x.starts_with('x') => state_unit(x).map(|u| match *m {
            "mse" => pow(u, "^2"),
            "ise" => format!("{} s", pow(u, "^2")),
            "iae" => format!("{u} s"),
            "itae" => format!("{u} s^2"),
            _ => u.to_string(),
        }),
        [.., "rise_time" | "settling_time"] => Some("s".to_string()),
        [.., "overshoot"] => Some("%".to_string()),
        [.., "steady_state_error"] => x1.map(str::to_string),
        [.., "control_effort"] => input.map(|u| format!("{} s", pow(u, "^2"))),
        [.., "max_abs_u"] => input.map(str::to_string),
        _ => None,
    };
    with_unit(column, unit.as_deref())
}

/// A region threshold: the horizontal line `x_{state+1} = value` drawn on that state's panel.
#[derive(Debug, Clone, PartialEq)]
pub struct Threshold {
    /// The state (0-based).
    pub state: usize,
    /// Where the line is.
    pub value: f64,
}

/// The thresholds of a partition given as half-spaces `row . x <= rhs` per region: each
/// half-space on a single state (`row` with one non-zero entry `a` at `j`) is the line
/// `x_j = rhs / a`; lines on the same state within 1e-12 (relative) of each other are one.
/// Half-spaces on several states are not lines of one state's panel and are left out.
pub fn thresholds(regions: &[Vec<(Vec<f64>, f64)>]) -> Vec<Threshold> {
    let mut out: Vec<Threshold> = Vec::new();
    for (row, rhs) in regions.iter().flatten() {
        let mut nz = row
            .iter()
            .enumerate()
            .filter(|(_, a)| a.is_finite() && a.abs() > 0.0);
        let (Some((j, a)), None) = (nz.next(), nz.next()) else {
            continue;
        };
        let value = rhs / a;
        if !value.is_finite() {
            continue;
        }
        let same = |t: &Threshold| {
            t.state == j && (t.value - value).abs() <= 1e-12 * value.abs().max(t.value.abs())
        };
        if !out.iter().any(same) {
            out.push(Threshold { state: j, value });
        }
    }
    out
}

/// What a time plot shows beyond the curves; `Default` is nothing beyond them.
#[derive(Debug, Clone, Default)]
pub struct Decor {
    /// Axis labels (default [`Labels::plain`]).
    pub labels: Option<Labels>,
    /// Labelled vertical lines `(label, t)` in every panel: reference steps and hand-overs
    /// ([`crate::markers`]).
    pub markers: Vec<(String, f64)>,
    /// Region thresholds, drawn on their state's panel.
    pub thresholds: Vec<Threshold>,
    /// Draw the reference `r` (dotted grey) in the panel of this state (0-based).
    pub reference_on: Option<usize>,
    /// Lines of text under the legend (diverged variants, ...).
    pub notes: Vec<String>,
}

impl Decor {
    pub(crate) fn labels(&self, n: usize) -> Labels {
        self.labels.clone().unwrap_or_else(|| Labels::plain(n))
    }
}

/// A curve whose largest magnitude exceeds this many times the panel's reference range is
/// drawn on a symmetric-log axis.
pub const SYMLOG_RATIO: f64 = 1e3;

/// Any magnitude beyond this is drawn on a symmetric-log axis whatever the reference range.
pub const SYMLOG_ABSOLUTE: f64 = 1e12;

/// The symmetric-log transform `sign(v) log10(1 + |v| / c)` with linear range `c > 0`: about
/// linear (`v / (c ln 10)`) for `|v| << c`, logarithmic beyond; odd, monotonic, 0 at 0.
pub fn symlog(v: f64, c: f64) -> f64 {
    v.signum() * (v.abs() / c).ln_1p() / std::f64::consts::LN_10
}

/// The inverse of [`symlog`]: `sign(y) c (10^|y| - 1)`.
pub fn symlog_inv(y: f64, c: f64) -> f64 {
    y.signum() * c * (y.abs() * std::f64::consts::LN_10).exp_m1()
}

/// Whether values with largest magnitude `max_abs` need a symmetric-log axis against the
/// reference range `scale`: beyond [`SYMLOG_RATIO`] times it, or beyond [`SYMLOG_ABSOLUTE`].
pub fn needs_symlog(max_abs: f64, scale: f64) -> bool {
    max_abs.is_finite()
        && (max_abs > SYMLOG_ABSOLUTE
            || (scale.is_finite() && scale > 0.0 && max_abs > SYMLOG_RATIO * scale))
}

/// Relative tolerance of [`identical_to`]: two curves closer than this times their range draw
/// on the same pixels.
pub const IDENTICAL_TOL: f64 = 1e-9;

/// Whether two traces draw the same curves: the same sample times, and states, errors and
/// control within `tol` times each signal's range (the largest magnitude of either trace,
/// at least 1e-300); non-finite values must sit at the same samples.
pub fn traces_identical(a: &Trace, b: &Trace, tol: f64) -> bool {
    if a.len() != b.len() || a.n != b.n {
        return false;
    }
    let close_vec = |x: &[f64], y: &[f64]| {
        let scale = x
            .iter()
            .chain(y)
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs()))
            .max(1e-300);
        x.iter().zip(y).all(|(p, q)| {
            if p.is_finite() && q.is_finite() {
                (p - q).abs() <= tol * scale
            } else {
                (p.is_nan() && q.is_nan())
                    || (p.is_infinite()
                        && q.is_infinite()
                        && p.is_sign_positive() == q.is_sign_positive())
            }
        })
    };
    let ta = a.t();
    let tb = b.t();
    let t_ok = ta.iter().zip(tb).all(|(p, q)| {
        (p - q).abs() <= 1e-12 * p.abs().max(q.abs()).max(1.0) || p.is_nan() && q.is_nan()
    });
    t_ok && close_vec(a.u(), b.u())
        && (0..a.n).all(|j| close_vec(&a.x(j), &b.x(j)) && close_vec(&a.e(j), &b.e(j)))
}

/// For each run, the first earlier run it is identical to ([`traces_identical`] with
/// [`IDENTICAL_TOL`]), whose curves it hides.
pub fn identical_to(runs: &[(&str, &Trace)]) -> Vec<Option<usize>> {
    (0..runs.len())
        .map(|k| (0..k).find(|&j| traces_identical(runs[j].1, runs[k].1, IDENTICAL_TOL)))
        .collect()
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;
    use pwlctl_core::Stage;
    use pwlctl_sim::trace::Sample;

    const TOL: f64 = 1e-12;

    fn names() -> Names {
        Names {
            states: vec!["position".into(), "velocity".into()],
            units: vec!["mm".into(), "mm/s".into()],
            input: Some("valve command".into()),
            input_unit: Some("V".into()),
        }
    }

    #[test]
    fn labels_carry_names_and_units() {
        let l = Labels::from_names(&names(), 2);
        assert_eq!(l.state(0).axis, "x1 [mm]");
        assert_eq!(l.state(0).caption.as_deref(), Some("x1: position [mm]"));
        assert_eq!(l.state(1).axis, "x2 [mm/s]");
        assert_eq!(l.error(1).axis, "e2 [mm/s]");
        assert_eq!(
            l.error(1).caption.as_deref(),
            Some("e2 = xm2 - x2 (velocity) [mm/s]")
        );
        assert_eq!(l.input.axis, "u [V]");
        assert_eq!(l.input.caption.as_deref(), Some("u: valve command [V]"));
        // F_j has the unit of u / x_j, K that of u / r with r in the units of x1.
        assert_eq!(l.gain(0).axis, "F1 [V/mm]");
        assert_eq!(l.gain(1).axis, "F2 [V/(mm/s)]");
        assert_eq!(l.gain(2).axis, "K [V/mm]");
    }

    #[test]
    fn plain_labels_have_no_units() {
        let l = Labels::plain(2);
        assert_eq!(l.state(0), AxisLabel::plain("x1"));
        assert_eq!(l.error(0).axis, "e1");
        assert_eq!(l.error(0).caption.as_deref(), Some("e1 = xm1 - x1"));
        assert_eq!(l.input, AxisLabel::plain("u"));
        assert_eq!(l.gain(2).axis, "K");
        // Past the end: the default names.
        assert_eq!(l.state(5).axis, "x6");
    }

    #[test]
    fn metric_labels_carry_units() {
        let nm = names();
        assert_eq!(metric_label("all.mse.x1", &nm), "all.mse.x1 [mm^2]");
        assert_eq!(metric_label("all.mse.x2", &nm), "all.mse.x2 [(mm/s)^2]");
        assert_eq!(metric_label("r+1.iae.x1", &nm), "r+1.iae.x1 [mm s]");
        assert_eq!(metric_label("all.ise.x1", &nm), "all.ise.x1 [mm^2 s]");
        assert_eq!(metric_label("all.itae.x1", &nm), "all.itae.x1 [mm s^2]");
        assert_eq!(
            metric_label("all.settling_time", &nm),
            "all.settling_time [s]"
        );
        assert_eq!(metric_label("all.overshoot", &nm), "all.overshoot [%]");
        assert_eq!(metric_label("all.max_abs_u", &nm), "all.max_abs_u [V]");
        assert_eq!(
            metric_label("all.control_effort", &nm),
            "all.control_effort [V^2 s]"
        );
        assert_eq!(
            metric_label("all.region_changes", &nm),
            "all.region_changes"
        );
        // Without names: only the units that do not depend on them.
        let none = Names::default();
        assert_eq!(metric_label("all.mse.x1", &none), "all.mse.x1");
        assert_eq!(metric_label("all.rise_time", &none), "all.rise_time [s]");
    }

    #[test]
    fn unit_ratios() {
        assert_eq!(unit_ratio(Some("V"), Some("mm")).as_deref(), Some("V/mm"));
        assert_eq!(unit_ratio(None, Some("mm")).as_deref(), Some("1/mm"));
        assert_eq!(unit_ratio(Some("V"), None).as_deref(), Some("V"));
        assert_eq!(unit_ratio(None, None), None);
    }

    #[test]
    fn thresholds_of_single_state_half_spaces() {
        // The threshold partition on x1 at 0.1: x1 <= 0.1 and -x1 <= -0.1 (one line);
        // 2 x2 <= 3 is x2 = 1.5; x1 + x2 <= 1 is on two states and left out.
        let regions = vec![
            vec![(vec![1.0, 0.0], 0.1), (vec![1.0, 1.0], 1.0)],
            vec![(vec![-1.0, 0.0], -0.1), (vec![0.0, 2.0], 3.0)],
        ];
        let t = thresholds(&regions);
        assert_eq!(t.len(), 2, "{t:?}");
        assert_eq!(t[0].state, 0);
        assert!((t[0].value - 0.1).abs() < TOL);
        assert_eq!(t[1].state, 1);
        assert!((t[1].value - 1.5).abs() < TOL);
        assert!(thresholds(&[vec![]]).is_empty());
    }

    #[test]
    fn symlog_is_odd_monotonic_and_inverted() {
        let c = 2.0;
        // log10(1 + 18/2) = log10(10) = 1.
        assert!((symlog(18.0, c) - 1.0).abs() < TOL);
        assert!((symlog(-18.0, c) + 1.0).abs() < TOL);
        assert!(symlog(0.0, c).abs() < TOL);
        // Near zero: v / (c ln 10); the next term, -v^2 / (2 c^2 ln 10), is 5.4e-14 here.
        let v = 1e-6;
        let near_zero_tol = 1e-13;
        assert!((symlog(v, c) - v / (c * std::f64::consts::LN_10)).abs() < near_zero_tol);
        for v in [-1e300, -1e142, -3.0, -0.1, 0.0, 0.1, 3.0, 1e142, 1e300] {
            let y = symlog(v, c);
            assert!(y.is_finite());
            let back = symlog_inv(y, c);
            assert!((back - v).abs() <= 1e-9 * v.abs().max(1.0), "{v} -> {back}");
        }
        let ys: Vec<f64> = [-1e9, -5.0, -1.0, 0.0, 1.0, 5.0, 1e9]
            .iter()
            .map(|&v| symlog(v, c))
            .collect();
        assert!(ys.windows(2).all(|w| w[0] < w[1]), "{ys:?}");
    }

    #[test]
    fn symlog_only_beyond_the_ratio() {
        assert!(!needs_symlog(999.0, 1.0));
        assert!(needs_symlog(1001.0, 1.0));
        assert!(needs_symlog(1e13, f64::NAN));
        assert!(!needs_symlog(10.0, f64::NAN));
        assert!(!needs_symlog(f64::INFINITY, 1.0));
    }

    fn trace(x1: impl Fn(f64) -> f64) -> Trace {
        let mut tr = Trace::new(1);
        for k in 0..50 {
            let t = f64::from(k) * 0.1;
            let x = [x1(t)];
            tr.push(&Sample {
                t,
                r: 1.0,
                region: 1,
                ref_region: 1,
                stage: Stage::Pid,
                handover: false,
                u: 1.0 - x[0],
                u_pid: 0.0,
                u_mrac: 0.0,
                blend: 0.0,
                criterion: None,
                x: &x,
                xm: &[1.0],
                e: &[1.0 - x[0]],
                params: None,
                xhat: None,
                ident: None,
                plant: &[],
            });
        }
        tr
    }

    #[test]
    fn identical_curves_are_detected() {
        let a = trace(|t| 1.0 - (-t).exp());
        // Differs by 1e-13 of its range: identical; by 1e-6: not.
        let b = trace(|t| 1.0 - (-t).exp() + 1e-13);
        let c = trace(|t| 1.0 - (-t).exp() + 1e-6);
        let d = trace(|t| if t > 2.0 { f64::NAN } else { 1.0 - (-t).exp() });
        assert!(traces_identical(&a, &b, IDENTICAL_TOL));
        assert!(!traces_identical(&a, &c, IDENTICAL_TOL));
        assert!(!traces_identical(&a, &d, IDENTICAL_TOL));
        assert!(traces_identical(&d, &d.clone(), IDENTICAL_TOL));
        let runs = [("pid", &a), ("mrac", &c), ("switch", &b)];
        assert_eq!(identical_to(&runs), vec![None, None, Some(0)]);
    }
}
