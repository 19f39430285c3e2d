//! Step 4 of the spectral method (also used by steps 2 and 3): the certified branch and bound
//! for `sup_{t in [0, t_end]} ||exp(B t) M_0||`.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use nalgebra::DMatrix;

use crate::AnalysisError;
use crate::linalg::{expm, spectral_norm, symmetric_eigenvalues};

/// `(e^x - 1 - x) / x^2` for `x >= 0` (`1/2` at 0): the Taylor tail factor.
fn taylor2(x: f64) -> f64 {
    if x < 1e-4 {
        0.5 + x / 6.0
    } else {
        (x.exp_m1() - x) / (x * x)
    }
}

/// `exp(B t)`, refusing arguments whose norm is beyond [`crate::linalg::MAX_EXPM_NORM`].
pub(super) fn exp_bt(b: &DMatrix<f64>, t: f64) -> Result<DMatrix<f64>, AnalysisError> {
    expm(&(b * t))
}

/// A branch-and-bound interval `[t, t + delta]` with `m = M(t)`.
struct Seg {
    /// Upper bound of `||M||` on the interval.
    ub: f64,
    /// Start of the interval.
    t: f64,
    /// Length of the interval.
    delta: f64,
    /// Number of bisections that led to it.
    depth: usize,
    /// `||M(t)||`.
    phi: f64,
    /// `M(t)`.
    m: DMatrix<f64>,
}

impl PartialEq for Seg {
    fn eq(&self, other: &Self) -> bool {
        self.ub.total_cmp(&other.ub) == Ordering::Equal
    }
}
impl Eq for Seg {}
impl PartialOrd for Seg {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Seg {
    fn cmp(&self, other: &Self) -> Ordering {
        self.ub.total_cmp(&other.ub)
    }
}

/// The tail bound `||exp(B t)|| <= l_up + ||exp(B t) c||` used in the main run.
pub(super) struct Tail<'a> {
    /// `I - Pi`.
    pub(super) c: &'a DMatrix<f64>,
    /// Upper end of the bracket on `L = sup_t ||exp(B t) Pi||`.
    pub(super) l_up: f64,
}

/// The outcome of one branch-and-bound run.
pub(super) struct Sup {
    /// Largest `||M(t)||` found.
    pub(super) best: f64,
    /// Certified upper bound of `sup_{[0, t_end]} ||M(t)||`.
    pub(super) upper: f64,
}

/// The state of one run: the open intervals and the bounds of the closed ones.
struct Search {
    /// Open intervals, best upper bound first.
    heap: BinaryHeap<Seg>,
    /// Largest `||M(t)||` found.
    best: f64,
    /// Known lower bound of the supremum (intervals below it need no refinement).
    floor: f64,
    /// Relative accuracy of the run.
    rel_tol: f64,
    /// Intervals with an upper bound at most this are discarded.
    threshold: f64,
    /// Largest upper bound of a discarded interval.
    discarded: f64,
    /// Largest upper bound of an interval that could not be refined further.
    stuck: f64,
}

impl Search {
    fn new(phi0: f64, floor: f64, rel_tol: f64) -> Self {
        Self {
            heap: BinaryHeap::new(),
            best: phi0,
            floor,
            rel_tol,
            threshold: phi0.max(floor) * (1.0 + rel_tol),
            discarded: f64::NEG_INFINITY,
            stuck: f64::NEG_INFINITY,
        }
    }

    /// Records a value `||M(t)||` found.
    fn found(&mut self, phi: f64) {
        self.best = self.best.max(phi);
        self.threshold = self.best.max(self.floor) * (1.0 + self.rel_tol);
    }

    /// Discards `s` if its bound is below the threshold, keeps it open otherwise.
    fn file(&mut self, s: Seg) {
        if s.ub <= self.threshold {
            self.discarded = self.discarded.max(s.ub);
        } else {
            self.heap.push(s);
        }
    }

    /// The bracket: the best value and the largest bound of any interval, closed or open.
    fn result(&self) -> Sup {
        let remaining = self.heap.peek().map_or(f64::NEG_INFINITY, |s| s.ub);
        let upper = self.discarded.max(self.stuck).max(remaining).max(self.best);
        Sup {
            best: self.best,
            upper,
        }
    }
}

/// The generator `B` and its norms.
pub(super) struct Gen<'a> {
    /// `B = A + lambda I`.
    b: &'a DMatrix<f64>,
    /// `||B||_2`.
    norm: f64,
    /// Logarithmic norm `lambda_max((B + B^T) / 2)`.
    log_norm: f64,
    /// Budget of matrix evaluations per run.
    max_evaluations: usize,
}

impl<'a> Gen<'a> {
    /// The generator `b` with its norms, and the evaluation budget of each run.
    pub(super) fn new(b: &'a DMatrix<f64>, max_evaluations: usize) -> Result<Self, AnalysisError> {
        let sym = symmetric_eigenvalues(b)?;
        Ok(Gen {
            b,
            norm: spectral_norm(b)?,
            log_norm: sym.last().copied().unwrap_or(0.0),
            max_evaluations,
        })
    }

    /// `B`.
    pub(super) fn b(&self) -> &DMatrix<f64> {
        self.b
    }

    /// The interval `[t, t + delta]` with `M(t) = m`, `||m|| = phi`, and its upper bound.
    fn seg(
        &self,
        t: f64,
        delta: f64,
        depth: usize,
        m: DMatrix<f64>,
        phi: f64,
        tail: Option<&Tail<'_>>,
    ) -> Result<Seg, AnalysisError> {
        let bm = self.b * &m;
        let lin_end = spectral_norm(&(&m + &bm * delta))?;
        let b2m = spectral_norm(&(self.b * &bm))?;
        let rem = if b2m > 0.0 {
            b2m * delta * delta * taylor2(delta * self.norm)
        } else {
            0.0
        };
        let growth = (self.log_norm * delta).exp();
        let mut ub = phi.max(lin_end) + rem;
        if phi > 0.0 {
            ub = ub.min(growth * phi);
        }
        if let Some(tail) = tail {
            let r = spectral_norm(&(&m * tail.c))?;
            let tb = if r > 0.0 {
                tail.l_up + growth * r
            } else {
                tail.l_up
            };
            ub = ub.min(tb);
        }
        let ub = if ub.is_nan() {
            f64::INFINITY
        } else {
            ub.max(phi)
        };
        Ok(Seg {
            ub,
            t,
            delta,
            depth,
            phi,
            m,
        })
    }

    /// Branch and bound for `sup_{t in [0, t_end]} ||exp(B t) m0||`: intervals whose bound is
    /// within `rel_tol` of the best value found (or of `floor`) are discarded.
    pub(super) fn sup(
        &self,
        m0: &DMatrix<f64>,
        t_end: f64,
        tail: Option<&Tail<'_>>,
        floor: f64,
        rel_tol: f64,
        evaluations: &mut usize,
    ) -> Result<Sup, AnalysisError> {
        let phi0 = spectral_norm(m0)?;
        if t_end.partial_cmp(&0.0) != Some(Ordering::Greater) {
            return Ok(Sup {
                best: phi0,
                upper: phi0,
            });
        }
        let mut search = Search::new(phi0, floor, rel_tol);
        let delta0 = self.grid(m0, t_end, tail, &mut search, evaluations)?;
        self.refine(delta0, tail, &mut search, evaluations)?;
        Ok(search.result())
    }

    /// The initial uniform grid on `[0, t_end]` (about one point per `1 / ||B||`, at most 4096
    /// intervals); returns the grid step.
    fn grid(
        &self,
        m0: &DMatrix<f64>,
        t_end: f64,
        tail: Option<&Tail<'_>>,
        search: &mut Search,
        evaluations: &mut usize,
    ) -> Result<f64, AnalysisError> {
        let n0 = (t_end * self.norm).ceil().clamp(1.0, 4096.0) as usize;
        let delta0 = t_end / n0 as f64;
        for j in 0..=n0 {
            let t = if j == n0 { t_end } else { j as f64 * delta0 };
            let m = exp_bt(self.b, t)? * m0;
            *evaluations += 1;
            let phi = spectral_norm(&m)?;
            search.found(phi);
            if j < n0 {
                search.file(self.seg(t, delta0, 0, m, phi, tail)?);
            }
        }
        Ok(delta0)
    }

    /// Best-first bisection of the open intervals until all are below the threshold, the
    /// budget is spent, or no interval can be split further.
    fn refine(
        &self,
        delta0: f64,
        tail: Option<&Tail<'_>>,
        search: &mut Search,
        evaluations: &mut usize,
    ) -> Result<(), AnalysisError> {
        // steps[d] = exp(B delta0 / 2^(d + 1)): the half step of an interval at depth d.
        let mut steps: Vec<DMatrix<f64>> = Vec::new();
        let mut budget = self.max_evaluations.saturating_sub(*evaluations);
        while let Some(top) = search.heap.pop() {
            if top.ub <= search.threshold {
                search.discarded = search.discarded.max(top.ub);
                search.heap.clear();
                break;
            }
            if budget == 0 {
                search.stuck = search.stuck.max(top.ub);
                break;
            }
            let half = top.delta / 2.0;
            if half <= 4.0 * f64::EPSILON * top.t.abs().max(1.0) || top.depth >= 200 {
                search.stuck = search.stuck.max(top.ub);
                continue;
            }
            while steps.len() <= top.depth {
                let k = steps.len() as i32;
                steps.push(exp_bt(self.b, delta0 * 0.5_f64.powi(k + 1))?);
            }
            let mid = &steps[top.depth] * &top.m;
            *evaluations += 1;
            budget -= 1;
            self.bisect(top, half, mid, tail, search)?;
        }
        Ok(())
    }

    /// Replaces `top` by its halves, the right one starting at `mid = M(top.t + half)`.
    fn bisect(
        &self,
        top: Seg,
        half: f64,
        mid: DMatrix<f64>,
        tail: Option<&Tail<'_>>,
        search: &mut Search,
    ) -> Result<(), AnalysisError> {
        let phi_mid = spectral_norm(&mid)?;
        search.found(phi_mid);
        let left = self.seg(top.t, half, top.depth + 1, top.m, top.phi, tail)?;
        let right = self.seg(top.t + half, half, top.depth + 1, mid, phi_mid, tail)?;
        search.file(left);
        search.file(right);
        Ok(())
    }
}
