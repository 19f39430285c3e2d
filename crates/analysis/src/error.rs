//! The error type of the analysis crate.

use thiserror::Error;

/// Why an analysis could not be carried out.
///
/// Matrix names are the paper's symbols (`A_m`, `b_m`, `P_m`, `A`, `b`, `kp`, `ki`, `Q`); region
/// indices count from 1, as in the CLI and the trace files.
#[derive(Debug, Clone, Error)]
#[non_exhaustive]
pub enum AnalysisError {
    /// A matrix or vector has no entries.
    #[error("{name} is empty")]
    Empty {
        /// Which matrix.
        name: &'static str,
    },
    /// A matrix that must be square is not.
    #[error("{name} must be square, got {rows}x{cols}")]
    NotSquare {
        /// Which matrix.
        name: &'static str,
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
    },
    /// A matrix or vector has the wrong shape.
    #[error("{name} has shape {rows}x{cols}, expected {expected_rows}x{expected_cols}")]
    Shape {
        /// Which matrix.
        name: &'static str,
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
        /// Rows expected.
        expected_rows: usize,
        /// Columns expected.
        expected_cols: usize,
    },
    /// An entry is NaN or infinite.
    #[error("{name} has a non-finite entry {value} at row {row}, column {col} (counting from 1)")]
    NonFinite {
        /// Which matrix.
        name: &'static str,
        /// Row of the entry, from 1.
        row: usize,
        /// Column of the entry, from 1.
        col: usize,
        /// The offending value.
        value: f64,
    },
    /// An entry is so large that products of matrices would overflow.
    #[error("{name} has an entry of magnitude {value:e}, above the supported {limit:e}")]
    OutOfRange {
        /// Which matrix.
        name: &'static str,
        /// The magnitude found.
        value: f64,
        /// The largest magnitude supported.
        limit: f64,
    },
    /// The state dimension is larger than this crate's dense algorithms support.
    #[error("{name} has dimension {n}, above the supported maximum {max}")]
    TooLarge {
        /// Which matrix.
        name: &'static str,
        /// Dimension given.
        n: usize,
        /// Largest dimension supported.
        max: usize,
    },
    /// The list of regions is empty.
    #[error("no regions given")]
    NoRegions,
    /// Regions have different state dimensions.
    #[error("region {index} has {n} states, but region 1 has {expected}")]
    DimensionMismatch {
        /// Region index, from 1.
        index: usize,
        /// Its state dimension.
        n: usize,
        /// The dimension of region 1.
        expected: usize,
    },
    /// A scalar parameter or option is out of its domain.
    #[error("{name} = {value}: {reason}")]
    InvalidParameter {
        /// Which parameter.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What the value must satisfy.
        reason: &'static str,
    },
    /// The plant input vector `b` is zero, so the matching conditions (8) determine nothing.
    #[error("plant input vector b is zero: the matching conditions (8) have no solution")]
    ZeroInput,
    /// The Lyapunov equation `A^T P + P A = -Q` has no unique solution.
    #[error(
        "Lyapunov equation A^T P + P A = -Q is singular: A has eigenvalues with \
         lambda_i + lambda_j = {separation:e} (relative to ||A||), so no unique P exists"
    )]
    LyapunovSingular {
        /// `min |lambda_i + lambda_j| / max(1, ||A||_F)`.
        separation: f64,
    },
    /// An iterative decomposition did not converge.
    #[error("{what} did not converge")]
    NoConvergence {
        /// Which decomposition.
        what: &'static str,
    },
    /// A tracking-bound query asked for a quantity the analysis could not provide.
    #[error("{what} is {state}, so the tracking-error bound (27) cannot be evaluated")]
    NotAvailable {
        /// Which quantity.
        what: &'static str,
        /// `"unbounded"` or `"undefined"`.
        state: &'static str,
    },
    /// An error in the data of one region.
    #[error("region {index}: {error}")]
    Region {
        /// Region index, from 1.
        index: usize,
        /// What is wrong.
        error: Box<AnalysisError>,
    },
}

impl AnalysisError {
    /// Attaches a region index (from 1) to this error.
    #[must_use]
    pub fn in_region(self, index: usize) -> Self {
        Self::Region {
            index,
            error: Box::new(self),
        }
    }
}
