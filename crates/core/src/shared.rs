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
    let regions = classify_regions(rm, disc, xm, r, x)?;
    Ok(apply_regions(spec, xm, pid, disc, regions, x))
}

/// The regions decided at a sample (the first half of [`sample_regions`], which writes
/// nothing): the plant's and the reference model's, and whether the plant enters a new region
/// (always at the first sample).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Regions {
    /// The regions decided.
    pub(crate) state: RegionState,
    /// Whether this is the first sample.
    pub(crate) first: bool,
    /// Whether the plant enters a new region (or this is the first sample).
    pub(crate) entered: bool,
}

impl Regions {
    /// Whether [`apply_regions`] writes the PID state for these regions with `spec`.
    #[inline]
    pub(crate) fn writes_pid<T: Real, const N: usize, const L: usize>(
        &self,
        spec: &PidSpec<T, N, L>,
    ) -> bool {
        self.first || (self.entered && spec.resets_on_entry())
    }
}

/// Classifies `(x, xm)` against the regions of the last sample in `disc` (hysteresis), after
/// refusing a non-finite `r` or `x`. Writes nothing.
#[inline]
pub(crate) fn classify_regions<T: Real, const N: usize, const L: usize, const H: usize>(
    rm: &ReferenceModel<T, N, L, H>,
    disc: &RegionState,
    xm: &SVector<T, N>,
    r: T,
    x: &SVector<T, N>,
) -> Result<Regions, StepError> {
    check_inputs(r, x)?;
    let prev = disc.started.then_some((disc.region, disc.ref_region));
    let (i, j) = rm.classify_from_inlined(x, xm, prev)?;
    Ok(Regions {
        state: RegionState {
            region: i,
            ref_region: j,
            started: true,
        },
        first: !disc.started,
        entered: !disc.started || i != disc.region,
    })
}

/// The second half of [`sample_regions`]: the first-sample and region-entry rules of the PID
/// law, and the regions stored. Returns whether the plant entered a new region.
#[inline]
pub(crate) fn apply_regions<T: Real, const N: usize, const L: usize>(
    spec: &PidSpec<T, N, L>,
    xm: &SVector<T, N>,
    pid: &mut PidCont<T, N, L>,
    disc: &mut RegionState,
    regions: Regions,
    x: &SVector<T, N>,
) -> bool {
    if regions.first {
        // Start the derivative filter at the current error: no derivative kick at t = 0.
        pid.w = xm - x;
    } else if regions.entered {
        spec.on_region_entry(pid, regions.state.region);
    }
    *disc = regions.state;
    regions.entered
}
