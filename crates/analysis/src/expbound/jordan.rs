//! Step 1 of the spectral method, per eigenvalue: the dominant eigenvalue groups and, for each,
//! the Jordan (defectiveness) check and the real spectral projector onto its invariant subspace.

use nalgebra::{Complex, DMatrix};

use crate::AnalysisError;
use crate::linalg::{jacobi_svd, spectral_norm};

/// A dominant eigenvalue group.
pub(super) struct Group {
    /// Mean of the group's eigenvalues (real for a real group, in the upper half-plane for a
    /// complex one).
    pub(super) center: Complex<f64>,
    /// Number of eigenvalues in the group (for a complex group, in the upper half-plane).
    pub(super) count: usize,
}

/// The union-find root of `i`, with path halving.
fn root(label: &mut [usize], mut i: usize) -> usize {
    while label[i] != i {
        label[i] = label[label[i]];
        i = label[i];
    }
    i
}

/// Single-linkage clusters of `points` at distance `delta`.
pub(super) fn cluster(points: &[Complex<f64>], delta: f64) -> Vec<Vec<Complex<f64>>> {
    let k = points.len();
    let mut label: Vec<usize> = (0..k).collect();
    for i in 0..k {
        for j in (i + 1)..k {
            if (points[i] - points[j]).norm() <= delta {
                let (ri, rj) = (root(&mut label, i), root(&mut label, j));
                label[ri] = rj;
            }
        }
    }
    let mut groups: Vec<(usize, Vec<Complex<f64>>)> = Vec::new();
    for (i, &p) in points.iter().enumerate() {
        let r = root(&mut label, i);
        match groups.iter_mut().find(|(g, _)| *g == r) {
            Some((_, v)) => v.push(p),
            None => groups.push((r, vec![p])),
        }
    }
    groups.into_iter().map(|(_, v)| v).collect()
}

/// The groups of eigenvalues with `Re >= max_re - delta`: real ones and those of the upper
/// half-plane (standing for their conjugate pairs), each clustered at distance `delta`.
pub(super) fn dominant_groups(eig: &[Complex<f64>], max_re: f64, delta: f64) -> Vec<Group> {
    let dom = eig.iter().filter(|z| z.re >= max_re - delta);
    let real: Vec<Complex<f64>> = dom
        .clone()
        .filter(|z| z.im.abs() <= delta)
        .copied()
        .collect();
    let upper: Vec<Complex<f64>> = dom.filter(|z| z.im > delta).copied().collect();
    let mut out = Vec::new();
    for g in cluster(&real, delta) {
        let re = g.iter().map(|z| z.re).sum::<f64>() / g.len() as f64;
        out.push(Group {
            center: Complex::new(re, 0.0),
            count: g.len(),
        });
    }
    for g in cluster(&upper, delta) {
        let c = g.iter().sum::<Complex<f64>>() / g.len() as f64;
        out.push(Group {
            center: c,
            count: g.len(),
        });
    }
    out
}

/// The real spectral projector onto the invariant subspace of `mu` (and of `conj(mu)` when
/// `Im mu > 0`), each of algebraic multiplicity `m`, along the other eigenvalues; `None` when
/// the eigenvalue is (numerically) defective.
///
/// Works in real arithmetic: with `N = A - mu I` for real `mu` and `N = (A - mu I)(A - conj(mu)
/// I) = A^2 - 2 Re(mu) A + |mu|^2 I` for a complex one, the eigenvalue is semisimple iff
/// `dim ker N` equals the algebraic multiplicity `k` (`m`, or `2m` for a pair). Then with
/// orthonormal bases `V` of `ker N` and `W` of `ker N^T` (the last singular vectors of `N`),
/// `Pi = V (W^T V)^-1 W^T`.
pub(super) fn spectral_projector(
    a: &DMatrix<f64>,
    mu: Complex<f64>,
    m: usize,
    delta: f64,
) -> Result<Option<DMatrix<f64>>, AnalysisError> {
    let n = a.nrows();
    let id = DMatrix::<f64>::identity(n, n);
    let (nmat, k, tol) = if mu.im > 0.0 {
        let q = a * a - a * (2.0 * mu.re) + &id * mu.norm_sqr();
        (q, 2 * m, delta * (spectral_norm(a)? + mu.norm()).max(1.0))
    } else {
        (a - &id * mu.re, m, delta)
    };
    if k == 0 || k > n {
        return Ok(None);
    }
    // Right singular vectors of N (Jacobi SVD, ascending from the end) and of N^T (the left
    // singular vectors of N).
    let (sv, vr) = jacobi_svd(&nmat)?;
    let geometric = sv.iter().filter(|&&s| s <= tol).count();
    if geometric < k {
        return Ok(None);
    }
    let (_, vl) = jacobi_svd(&nmat.transpose())?;
    let v: DMatrix<f64> = vr.columns(n - k, k).into_owned();
    let w: DMatrix<f64> = vl.columns(n - k, k).into_owned();
    oblique_projector(&v, &w)
}

/// `V (W^T V)^-1 W^T` for orthonormal bases `V` of the right and `W` of the left kernel; `None`
/// when `W^T V` is nearly singular (a numerically defective eigenvalue).
fn oblique_projector(
    v: &DMatrix<f64>,
    w: &DMatrix<f64>,
) -> Result<Option<DMatrix<f64>>, AnalysisError> {
    let g = w.transpose() * v;
    // V and W have orthonormal columns, so the singular values of G lie in [0, 1]; a tiny one
    // means an eigenvalue condition number near 1/sqrt(eps): numerically defective.
    let (gsv, _) = jacobi_svd(&g)?;
    let gmin = gsv.last().copied().unwrap_or(0.0);
    if gmin <= f64::EPSILON.sqrt() {
        return Ok(None);
    }
    let Some(x) = g.lu().solve(&w.transpose()) else {
        return Ok(None);
    };
    Ok(Some(v * x))
}
