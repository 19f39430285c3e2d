//! Reference signals `r(t)`.
//!
//! Each signal has a value at `t` and a right limit `r(t+)` (the value just after `t`). The
//! solvers hold `r(t_k+)` over the interval `[t_k, t_k + dt)` and log `r(t_k)`: for the paper's
//! Case 1 (`r = +1` for `t <= 20`, `-1` after) the trace shows `+1` at `t = 20` and the step acts
//! from the interval starting at 20.

use serde::{Deserialize, Serialize};

/// What a piecewise signal takes exactly at a breakpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AtBreak {
    /// The value of the piece before (`r = a` for `t <= t_1`: the paper's Case 1).
    #[default]
    Left,
    /// The value of the piece after (`r = b` for `t >= t_1`).
    Right,
}

/// A reference signal.
#[derive(Debug, Clone, PartialEq)]
pub enum Signal {
    /// `r = value`.
    Constant(f64),
    /// Piecewise constant: `values[0]` before `times[0]`, `values[k]` between `times[k-1]` and
    /// `times[k]`, ...; `values.len() == times.len() + 1`, `times` increasing. A step is the case
    /// of one breakpoint.
    Piecewise {
        /// Breakpoints (s), increasing.
        times: Vec<f64>,
        /// Values, one more than breakpoints.
        values: Vec<f64>,
        /// The value taken exactly at a breakpoint.
        at_break: AtBreak,
    },
    /// Square wave: `offset + amplitude` on the first half of each period, `offset - amplitude`
    /// on the second (left-continuous at its edges).
    Square {
        /// Amplitude.
        amplitude: f64,
        /// Period (s).
        period: f64,
        /// Offset.
        offset: f64,
    },
    /// `offset + amplitude * sin(2 pi frequency t + phase)`.
    Sine {
        /// Amplitude.
        amplitude: f64,
        /// Frequency (Hz).
        frequency: f64,
        /// Phase (rad).
        phase: f64,
        /// Offset.
        offset: f64,
    },
    /// `offset + slope * (t - start)` for `t >= start`, `offset` before.
    Ramp {
        /// Slope (units of r per s).
        slope: f64,
        /// Start time (s).
        start: f64,
        /// Offset.
        offset: f64,
    },
    /// Samples `(t_k, r_k)` with linear interpolation, held constant outside.
    Samples {
        /// Sample times (s), strictly increasing.
        t: Vec<f64>,
        /// Values.
        r: Vec<f64>,
    },
}

impl Signal {
    /// `r(t)`.
    pub fn value(&self, t: f64) -> f64 {
        self.eval(t, false)
    }

    /// `r(t+)`, the value just after `t`.
    pub fn value_after(&self, t: f64) -> f64 {
        self.eval(t, true)
    }

    /// Whether the signal is constant between its breakpoints ([`Signal::next_break`]), so
    /// that a solver may hold `r(t+)` over a step that ends at the next breakpoint.
    pub fn piecewise_constant(&self) -> bool {
        matches!(
            self,
            Self::Constant(_) | Self::Piecewise { .. } | Self::Square { .. }
        )
    }

    /// The first instant after `t` (strictly) where the signal jumps or its slope changes
    /// (a piecewise breakpoint, a square edge, a ramp's start, a sample time of `Samples`),
    /// or `None` when there is none.
    pub fn next_break(&self, t: f64) -> Option<f64> {
        let first_after = |ts: &[f64]| ts.iter().copied().find(|&b| b > t);
        match self {
            Self::Constant(_) | Self::Sine { .. } => None,
            Self::Piecewise { times, .. } => first_after(times),
            Self::Samples { t: ts, .. } => first_after(ts),
            Self::Ramp { start, .. } => (*start > t).then_some(*start),
            Self::Square { period, .. } => {
                let half = 0.5 * period;
                if !(half > 0.0 && half.is_finite()) {
                    return None;
                }
                let mut b = ((t / half).floor() + 1.0) * half;
                if b <= t {
                    b += half;
                }
                Some(b)
            }
        }
    }

    fn eval(&self, t: f64, after: bool) -> f64 {
        match self {
            Self::Constant(v) => *v,
            Self::Piecewise {
                times,
                values,
                at_break,
            } => {
                let right = after || *at_break == AtBreak::Right;
                let k = times
                    .iter()
                    .take_while(|&&b| if right { b <= t } else { b < t })
                    .count();
                values.get(k).copied().unwrap_or(f64::NAN)
            }
            Self::Square {
                amplitude,
                period,
                offset,
            } => {
                // High on (0, T/2] of each period (left-continuous), and at t <= 0.
                let frac = (t / period).rem_euclid(1.0);
                let high = if after {
                    frac < 0.5
                } else {
                    (frac > 0.0 && frac <= 0.5) || t <= 0.0
                };
                offset + if high { *amplitude } else { -amplitude }
            }
            Self::Sine {
                amplitude,
                frequency,
                phase,
                offset,
            } => offset + amplitude * (2.0 * std::f64::consts::PI * frequency * t + phase).sin(),
            Self::Ramp {
                slope,
                start,
                offset,
            } => {
                offset
                    + if t >= *start {
                        slope * (t - start)
                    } else {
                        0.0
                    }
            }
            Self::Samples { t: ts, r } => interpolate(ts, r, t),
        }
    }
}

fn interpolate(ts: &[f64], rs: &[f64], t: f64) -> f64 {
    match (ts.first(), ts.last()) {
        (Some(&t0), _) if t <= t0 => rs[0],
        (_, Some(&tn)) if t >= tn => rs[rs.len() - 1],
        (Some(_), Some(_)) => {
            let k = ts.partition_point(|&s| s <= t);
            let (t0, t1, r0, r1) = (ts[k - 1], ts[k], rs[k - 1], rs[k]);
            r0 + (r1 - r0) * (t - t0) / (t1 - t0)
        }
        _ => f64::NAN,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    #[test]
    fn case1_breakpoint_semantics() {
        // docs/specs/presets.md: r = +1 for t <= 20, -1 after; logged r(20) = +1, interval from 20 uses -1.
        let s = Signal::Piecewise {
            times: vec![20.0],
            values: vec![1.0, -1.0],
            at_break: AtBreak::Left,
        };
        assert_abs_diff_eq!(s.value(20.0), 1.0);
        assert_abs_diff_eq!(s.value_after(20.0), -1.0);
        assert_abs_diff_eq!(s.value(19.99), 1.0);
        assert_abs_diff_eq!(s.value_after(19.99), 1.0);
        assert_abs_diff_eq!(s.value(20.01), -1.0);
    }

    #[test]
    fn other_signals() {
        let sq = Signal::Square {
            amplitude: 2.0,
            period: 4.0,
            offset: 1.0,
        };
        assert_abs_diff_eq!(sq.value(1.0), 3.0);
        assert_abs_diff_eq!(sq.value(3.0), -1.0);
        assert_abs_diff_eq!(sq.value(2.0), 3.0); // left-continuous at the falling edge
        assert_abs_diff_eq!(sq.value_after(2.0), -1.0);
        assert_abs_diff_eq!(sq.value_after(4.0), 3.0);
        let sine = Signal::Sine {
            amplitude: 2.0,
            frequency: 0.25,
            phase: 0.0,
            offset: 0.0,
        };
        assert_abs_diff_eq!(sine.value(1.0), 2.0, epsilon = 1e-12); // sin(pi/2)
        let ramp = Signal::Ramp {
            slope: 0.5,
            start: 1.0,
            offset: 1.0,
        };
        assert_abs_diff_eq!(ramp.value(0.5), 1.0);
        assert_abs_diff_eq!(ramp.value(3.0), 2.0);
        let s = Signal::Samples {
            t: vec![0.0, 1.0, 3.0],
            r: vec![0.0, 2.0, 0.0],
        };
        assert_abs_diff_eq!(s.value(0.5), 1.0);
        assert_abs_diff_eq!(s.value(2.0), 1.0);
        assert_abs_diff_eq!(s.value(9.0), 0.0);
        assert_abs_diff_eq!(s.value(-1.0), 0.0);
    }
}
