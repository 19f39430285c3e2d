//! Number formats of the outputs: sample times on the sample grid.
//!
//! A run's sample times are computed as `k as f64 * dt`, which is not always the double nearest
//! to the decimal `k dt`: `35.0 * 0.01` is `0.35000000000000003`. What a user reads in a table or
//! a JSON file is the grid point, `0.35`. [`grid_time`] gives the double nearest to the exact
//! decimal `k dt` (so that Rust's shortest round-trip `Display`, and [`crate::trace::Num`], print
//! its shortest decimal), and [`on_grid`] moves a time (or a duration) that is a multiple of `dt`
//! up to rounding onto that grid point, leaving any other time (a located event, an off-grid
//! breakpoint) as it is.

/// `dt` as an exact decimal fraction `(d, p)` with `dt = d / 10^p`, from its shortest decimal
/// form, when `d` and `10^p` are exact in `f64` (`d < 2^53`, `0 <= p <= 22`).
fn decimal(dt: f64) -> Option<(u64, i32)> {
    if !(dt.is_finite() && dt > 0.0) {
        return None;
    }
    // `{:e}` prints the shortest digits that read back exactly: `1e-2`, `2.5e-3`, `1.25e0`.
    let s = format!("{dt:e}");
    let (mant, exp) = s.split_once('e')?;
    let exp: i32 = exp.parse().ok()?;
    let (int, frac) = mant.split_once('.').unwrap_or((mant, ""));
    let digits = format!("{int}{frac}");
    let d: u64 = digits.parse().ok()?;
    let p = frac.len() as i32 - exp;
    if p < 0 {
        // An integer dt (`2e1`): `d 10^-p`, exact while it stays below 2^53.
        let scale = 10u64.checked_pow(p.unsigned_abs())?;
        let d = d.checked_mul(scale)?;
        return (d < (1 << 53)).then_some((d, 0));
    }
    (d < (1 << 53) && p <= 22).then_some((d, p))
}

/// The sample time `k dt` as the double nearest to the exact decimal product of `k` and `dt`'s
/// shortest decimal form (`grid_time(35, 0.01)` is `0.35`, where `35.0 * 0.01` is
/// `0.35000000000000003`). Falls back to `k as f64 * dt` when `dt` has no short decimal form or
/// the product does not fit `f64`'s integers (beyond `2^53`), where the two agree to rounding.
pub fn grid_time(k: u64, dt: f64) -> f64 {
    grid_time_dec(k, dt, decimal(dt))
}

/// [`grid_time`] with `dt`'s decimal form ([`decimal`]) given.
fn grid_time_dec(k: u64, dt: f64, dec: Option<(u64, i32)>) -> f64 {
    if let Some((d, p)) = dec
        && let Some(num) = k.checked_mul(d)
        && num < (1 << 53)
    {
        // Both operands are exact doubles, so the quotient is correctly rounded: the double
        // nearest to the decimal num / 10^p.
        return num as f64 / 10f64.powi(p);
    }
    k as f64 * dt
}

/// Relative distance (in units of `dt`) within which a time counts as the grid point `k dt`:
/// `k as f64 * dt` and sums of `dt`s are off by far less (about `k 1e-16` of `dt`), a located
/// event or a breakpoint off the grid by far more.
pub const GRID_TOL: f64 = 1e-6;

/// `t` moved onto the sample grid of `dt` when it is a multiple `k dt` up to [`GRID_TOL`]
/// (`on_grid(0.35000000000000003, 0.01)` is `0.35`; a duration `t_90 - t_10` likewise), else `t`
/// unchanged. Non-finite `t`, and `dt` that is not a positive finite number, give `t`.
pub fn on_grid(t: f64, dt: f64) -> f64 {
    Grid::new(dt).snap(t)
}

/// The sample grid of `dt` with `dt`'s decimal form found once: [`Grid::snap`] is [`on_grid`]
/// for many times of the same grid (the decimal form is found by printing `dt`).
#[derive(Debug, Clone, Copy)]
pub struct Grid {
    dt: f64,
    dec: Option<(u64, i32)>,
}

impl Grid {
    /// The grid of `dt`.
    pub fn new(dt: f64) -> Self {
        Self {
            dt,
            dec: decimal(dt),
        }
    }

    /// [`on_grid`]`(t, dt)`.
    pub fn snap(&self, t: f64) -> f64 {
        let dt = self.dt;
        if !(t.is_finite() && dt.is_finite() && dt > 0.0) {
            return t;
        }
        let k = (t / dt).round();
        if k.abs() >= 9.0e15 || (t - k * dt).abs() > GRID_TOL * dt {
            return t;
        }
        let g = grid_time_dec(k.abs() as u64, dt, self.dec);
        if k < 0.0 { -g } else { g }
    }
}

/// The JSON of a run's `status` (`{"status": "diverged", "t": 1.23}`) with its time `t` moved
/// onto the sample grid of `dt` ([`on_grid`]).
pub fn status_json(status: &crate::solver::RunStatus, dt: f64) -> serde_json::Value {
    let mut v = serde_json::to_value(status).unwrap_or(serde_json::Value::Null);
    if let Some(t) = v.get_mut("t")
        && let Some(x) = t.as_f64()
    {
        *t = serde_json::Value::from(on_grid(x, dt));
    }
    v
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn decimal_forms() {
        // 0.01 = 1 / 10^2; 0.0025 = 25 / 10^4; 1.25 = 125 / 10^2; 20 = 20 / 10^0.
        assert_eq!(decimal(0.01), Some((1, 2)));
        assert_eq!(decimal(0.0025), Some((25, 4)));
        assert_eq!(decimal(1.25), Some((125, 2)));
        assert_eq!(decimal(20.0), Some((20, 0)));
        assert_eq!(decimal(0.0), None);
        assert_eq!(decimal(f64::NAN), None);
        // 1/3 has 16 significant digits: d = 3333333333333333 < 2^53, p = 16.
        assert_eq!(decimal(1.0 / 3.0), Some((3_333_333_333_333_333, 16)));
    }

    #[test]
    fn grid_times_print_as_their_decimal() {
        // The products of the issue: 35 * 0.01 and 7 * 0.1 are not the doubles of 0.35 and 0.7.
        assert_eq!(format!("{}", 35.0 * 0.01), "0.35000000000000003");
        assert_eq!(format!("{}", grid_time(35, 0.01)), "0.35");
        assert_eq!(format!("{}", 7.0 * 0.1), "0.7000000000000001");
        assert_eq!(format!("{}", grid_time(7, 0.1)), "0.7");
        // Every sample of a 40 s run at dt = 0.01 prints with at most two decimals.
        for k in 0..=4000u64 {
            let s = format!("{}", grid_time(k, 0.01));
            let decimals = s.split_once('.').map_or(0, |(_, f)| f.len());
            assert!(decimals <= 2, "k = {k}: {s}");
        }
        // dt = 0.0025: 3 * 0.0025 = 0.0075 exactly in decimal.
        assert_eq!(format!("{}", grid_time(3, 0.0025)), "0.0075");
        assert_eq!(format!("{}", grid_time(4, 20.0)), "80");
    }

    #[test]
    fn on_grid_snaps_only_grid_times() {
        assert_eq!(format!("{}", on_grid(35.0 * 0.01, 0.01)), "0.35");
        // A sum of dts (rounding grows with k) still lands on the grid.
        let mut t = 0.0;
        for _ in 0..2001 {
            t += 0.01;
        }
        assert_eq!(format!("{}", on_grid(t, 0.01)), "20.01");
        // A difference of grid times: 0.35000000000000003 - 0.1 is a duration of 25 samples.
        assert_eq!(format!("{}", on_grid(35.0 * 0.01 - 0.1, 0.01)), "0.25");
        // An event located between samples stays as it is.
        let ev = 0.123_456_789;
        assert_eq!(on_grid(ev, 0.01).to_bits(), ev.to_bits());
        assert_eq!(format!("{}", on_grid(-0.7000000000000001, 0.1)), "-0.7");
        assert!(on_grid(f64::INFINITY, 0.01).is_infinite());
        assert_eq!(on_grid(0.35, 0.0).to_bits(), 0.35f64.to_bits());
        let st = crate::solver::RunStatus::Diverged { t: 35.0 * 0.01 };
        assert_eq!(
            status_json(&st, 0.01).to_string(),
            r#"{"status":"diverged","t":0.35}"#
        );
    }
}
