//! The discrete logic and output fields that every controller shares: the regions decided at a
//! sample (with the PID law's region-entry and first-sample rules) and the common part of an
//! [`Output`].

use nalgebra::SVector;

use crate::block::check_inputs;
use crate::pid::{PidCont, PidParts, PidSpec};
use crate::refmodel::ReferenceModel;
use crate::{Output, Real, Stage, StepError};

/// Discrete state shared by the controllers: the regions decided at the last sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RegionState {
    /// Plant region at the last sample (0-based).
    pub region: usize,
    /// Reference-model region at the last sample (0-based).
    pub ref_region: usize,
    /// Whether a sample has been taken.
    pub started: bool,
}

/// The event margin of the regions in `regions` (see `Block::event_margin`): the largest of the
/// plant region's margin at `x` and the reference-model region's margin at `xm`.
#[inline]
pub(crate) fn region_margin<T: Real, const N: usize, const L: usize, const H: usize>(
    rm: &ReferenceModel<T, N, L, H>,
    regions: &RegionState,
    x: &SVector<T, N>,
    xm: &SVector<T, N>,
) -> T {
    let mp = rm.margin_with_band(regions.region, x);
    let mm = rm.margin_with_band(regions.ref_region, xm);
    if mp > mm { mp } else { mm }
}

/// Fills the fields every controller's output shares.
#[inline]
pub(crate) fn pid_output<T: Real, const N: usize>(
    parts: &PidParts<T>,
    disc: &RegionState,
    e: SVector<T, N>,
    xm: SVector<T, N>,
) -> Output<T, N> {
    Output {
        u: parts.sat,
        u_p: parts.p,
        u_i: parts.i,
        u_d: parts.d,
        u_pid_unsat: parts.unsat,
        u_pid_sat: parts.sat,
        saturated: parts.saturated,
        u_mrac: T::zero(),
        region: disc.region,
        ref_region: disc.ref_region,
        stage: Stage::Pid,
        handover: false,
        e,
        x_hat: None,
        criterion: None,
        blend: T::zero(),
        xm,
        params: None,
        ident: None,
        fault: None,
    }
}

/// Decides the regions at a sample and applies the region-entry and first-sample rules of the
/// PID law. Returns whether the plant entered a new region. State is untouched on error.
#[inline]
pub(crate) fn sample_regions<T: Real, const N: usize, const L: usize, const H: usize>(
    rm: &ReferenceModel<T, N, L, H>,
    spec: &PidSpec<T, N, L>,
    xm: &SVector<T, N>,
    pid: &mut PidCont<T, N, L>,
    disc: &mut RegionState,
    r: T,
    x: &SVector<T, N>,
) -> Result<bool, StepError> {
    check_inputs(r, x)?;
    let prev = disc.started.then_some((disc.region, disc.ref_region));
    let (i, j) = rm.classify_from(x, xm, prev)?;
    let entered = !disc.started || i != disc.region;
    if !disc.started {
        // Start the derivative filter at the current error: no derivative kick at t = 0.
        pid.w = xm - x;
    } else if entered {
        spec.on_region_entry(pid, i);
    }
    *disc = RegionState {
        region: i,
        ref_region: j,
        started: true,
    };
    Ok(entered)
}
