//! The one record of a simulation that everything downstream (metrics, CSV/JSON, plots)
//! consumes.

use std::io::Write;

use pwlctl_core::Stage;
use serde::Serialize;

/// One sample `t_k` of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sample {
    /// Time (s).
    pub t: f64,
    /// Reference `r(t_k)`.
    pub r: f64,
    /// Plant region (1-based).
    pub region: usize,
    /// Reference-model region (1-based).
    pub ref_region: usize,
    /// Stage of the plant's region (`pid` or `mrac`).
    pub stage: Stage,
    /// Whether the plant's region handed over from PID to MRAC at this sample.
    pub handover: bool,
    /// Control applied, evaluated with the states and `r` at `t_k`.
    pub u: f64,
    /// PID output (after limits).
    pub u_pid: f64,
    /// MRAC output `F x + K r` (0 for a PID controller).
    pub u_mrac: f64,
    /// Plant state.
    pub x: Vec<f64>,
    /// Reference-model state.
    pub xm: Vec<f64>,
    /// Tracking error `x_m - x`.
    pub e: Vec<f64>,
    /// Adaptive parameters `(F, K)` of the plant's region, where the controller has them.
    pub params: Option<(Vec<f64>, f64)>,
    /// The estimated state of the switching test, where evaluated at `t_k`.
    pub xhat: Option<Vec<f64>>,
    /// The value of the switching test, where evaluated at `t_k`.
    pub residual: Option<f64>,
}

/// A whole run: samples in time order, all of dimension `n`.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct Trace {
    /// Number of states.
    pub n: usize,
    /// Samples in time order.
    pub samples: Vec<Sample>,
}

impl Trace {
    /// An empty trace for `n` states.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            samples: Vec::new(),
        }
    }

    /// The times.
    pub fn t(&self) -> Vec<f64> {
        self.samples.iter().map(|s| s.t).collect()
    }

    /// Column `j` (0-based) of the plant state.
    pub fn x(&self, j: usize) -> Vec<f64> {
        self.samples.iter().map(|s| s.x[j]).collect()
    }

    /// Column `j` of the reference-model state.
    pub fn xm(&self, j: usize) -> Vec<f64> {
        self.samples.iter().map(|s| s.xm[j]).collect()
    }

    /// Column `j` of the error.
    pub fn e(&self, j: usize) -> Vec<f64> {
        self.samples.iter().map(|s| s.e[j]).collect()
    }

    /// The hand-overs `(t, region)` (region 1-based), in time order.
    pub fn handovers(&self) -> Vec<(f64, usize)> {
        self.samples
            .iter()
            .filter(|s| s.handover)
            .map(|s| (s.t, s.region))
            .collect()
    }

    /// The control.
    pub fn u(&self) -> Vec<f64> {
        self.samples.iter().map(|s| s.u).collect()
    }

    /// The header of the trace CSV (DESIGN.md "CLI contract").
    pub fn csv_header(&self) -> String {
        let n = self.n;
        let mut h = vec!["t", "r", "region", "ref_region", "stage", "u"]
            .into_iter()
            .map(String::from)
            .collect::<Vec<_>>();
        for p in ["x", "xm", "e"] {
            h.extend((1..=n).map(|j| format!("{p}{j}")));
        }
        h.extend((1..=n).map(|j| format!("F{j}")));
        h.push("K".into());
        h.extend((1..=n).map(|j| format!("xhat{j}")));
        h.join(",")
    }

    /// Writes the trace CSV: header, one row per sample, shortest round-trip floats, empty
    /// fields where a value does not exist (no adaptive parameters, test not evaluated).
    ///
    /// # Errors
    /// I/O errors of `w`.
    pub fn write_csv<W: Write>(&self, mut w: W) -> std::io::Result<()> {
        writeln!(w, "{}", self.csv_header())?;
        let mut line = String::new();
        for s in &self.samples {
            use std::fmt::Write as _;
            line.clear();
            let _ = write!(
                line,
                "{},{},{},{},{},{}",
                Num(s.t),
                Num(s.r),
                s.region,
                s.ref_region,
                s.stage.as_str(),
                Num(s.u)
            );
            for v in s.x.iter().chain(&s.xm).chain(&s.e) {
                let _ = write!(line, ",{}", Num(*v));
            }
            match &s.params {
                Some((f, k)) => {
                    for v in f {
                        let _ = write!(line, ",{}", Num(*v));
                    }
                    let _ = write!(line, ",{}", Num(*k));
                }
                None => line.push_str(&",".repeat(self.n + 1)),
            }
            match &s.xhat {
                Some(xh) => {
                    for v in xh {
                        let _ = write!(line, ",{}", Num(*v));
                    }
                }
                None => line.push_str(&",".repeat(self.n)),
            }
            writeln!(w, "{line}")?;
        }
        Ok(())
    }
}

/// An `f64` in shortest round-trip form: positional between 1e-5 and 1e16, scientific outside
/// (Rust's `Display` and `LowerExp` both print the shortest digits that read back exactly).
#[derive(Debug, Clone, Copy)]
pub struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a == 0.0 || !a.is_finite() || (1e-5..1e16).contains(&a) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip() {
        for v in [
            0.1,
            1.0 / 3.0,
            1e-7,
            -2.5e-300,
            6.02e23,
            19.990000000000002,
            0.0,
            -0.0,
        ] {
            let s = Num(v).to_string();
            let back: f64 = s.parse().unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{s}");
        }
        assert_eq!(Num(1e-7).to_string(), "1e-7");
        assert_eq!(Num(20.0).to_string(), "20");
    }
}
