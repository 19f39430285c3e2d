//! Unit tests of the exponential bounds against closed forms and an independent brute force.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use approx::assert_relative_eq;
use nalgebra::{DMatrix, dmatrix};

use super::{DominantKind, SpectralBound, SupOptions, spectral_bound};
use crate::constant::Constant;
use crate::linalg::spectral_norm;

/// Accuracy demanded of `a` against closed forms (the default `rel_tol` is 1e-9).
const A_TOL: f64 = 1e-8;

fn bound(a: &DMatrix<f64>) -> SpectralBound {
    spectral_bound(a, &SupOptions::default()).unwrap()
}

#[test]
fn diagonal_matrices_have_a_one() {
    // Normal matrices: ||exp(A t)|| = e^{max Re eig t}, so a = 1 exactly.
    for a in [
        dmatrix![-1.0, 0.0; 0.0, -2.0],
        dmatrix![-3.0],
        dmatrix![-1.0, 0.0, 0.0; 0.0, -1.0, 0.0; 0.0, 0.0, -7.0],
        dmatrix![0.5, 0.0; 0.0, -2.0],
    ] {
        let s = bound(&a);
        assert_relative_eq!(s.a.value().unwrap(), 1.0, max_relative = A_TOL);
        assert!(s.converged && s.dominant == DominantKind::Real);
    }
    assert_relative_eq!(bound(&dmatrix![0.5, 0.0; 0.0, -2.0]).lambda, -0.5);
}

#[test]
fn non_normal_triangular_sup_at_infinity() {
    // A = [[-1, c], [0, -2]], lambda = 1: exp(A t) e^t = [[1, c (1 - s)], [0, s]], s = e^-t.
    // (1 + c^2) I - M^T M has (1,1) entry c^2 >= 0 and determinant
    // c^2 s ((1 + c^2)(2 - s) - s) >= 0 on s in [0, 1], so ||M|| <= sqrt(1 + c^2), with
    // equality in the limit s -> 0: a = sqrt(1 + c^2), approached but never attained.
    for c in [0.5, 3.0, 20.0] {
        let s = bound(&dmatrix![-1.0, c; 0.0, -2.0]);
        let exact = (1.0_f64 + c * c).sqrt();
        assert_relative_eq!(s.a.value().unwrap(), exact, max_relative = A_TOL);
        assert!(s.a.value().unwrap() >= exact * (1.0 - 1e-12));
        assert!(s.a_lower.unwrap() <= exact * (1.0 + 1e-12));
        assert_relative_eq!(s.lambda, 1.0, epsilon = 1e-14);
        assert!(s.converged);
    }
}

#[test]
fn rotation_like_periodic_case() {
    // A = [[-1, 4], [-1, -1]]: eigenvalues -1 +- 2i, B = A + I = S [[0, 2], [-2, 0]] S^-1
    // with S = diag(2, 1), so exp(B t) = S Rot(2t) S^-1 and sup ||.|| = cond(S) = 2, attained
    // at 2t = pi/2 (exp(B pi/4) = [[0, 2], [-1/2, 0]]).
    let s = bound(&dmatrix![-1.0, 4.0; -1.0, -1.0]);
    assert_relative_eq!(s.a.value().unwrap(), 2.0, max_relative = A_TOL);
    assert_relative_eq!(s.lambda, 1.0, epsilon = 1e-14);
    assert_eq!(s.dominant, DominantKind::Periodic);
    assert!(s.converged);
}

#[test]
fn quasi_periodic_gives_a_valid_bracket() {
    // blockdiag([[-1, 4], [-1, -1]], [[-1, 9], [-1, -1]]): eigenvalues -1 +- 2i and -1 +- 3i.
    // Each block is S_k Rot S_k^-1 + (-1) I with S_k = diag(2, 1), diag(3, 1) (see the
    // periodic test), and the norm of a block-diagonal matrix is the largest block norm, so
    // a = max(cond S_1, cond S_2) = 3. With two distinct dominant frequencies the method only
    // brackets the limit: a_lower <= 3 <= a, the upper end from the triangle inequality.
    let a = dmatrix![
        -1.0, 4.0, 0.0, 0.0;
        -1.0, -1.0, 0.0, 0.0;
        0.0, 0.0, -1.0, 9.0;
        0.0, 0.0, -1.0, -1.0
    ];
    let s = bound(&a);
    assert_eq!(s.dominant, DominantKind::QuasiPeriodic);
    let upper = s.a.value().unwrap();
    let lower = s.a_lower.unwrap();
    assert!(lower <= 3.0 * (1.0 + 1e-12) && upper >= 3.0 * (1.0 - 1e-12));
    assert_relative_eq!(lower, 3.0, max_relative = A_TOL);
    assert!(upper <= 5.0 * (1.0 + 1e-8));
}

#[test]
fn interior_maximum_against_brute_force() {
    // A = diag(-1, [[-2, c], [0, -3]]), lambda = 1: the 2x2 block contributes
    // e^t [[e^-2t, c (e^-2t - e^-3t)], [0, e^-3t]] whose norm peaks at finite t and then
    // decays; for c = 50 the peak (~ 12.5) dominates the limit 1. Reference: an independent
    // dense grid (step 2.5e-4 on [0, 5]) refined by golden-section search.
    let c = 50.0;
    let a = dmatrix![-1.0, 0.0, 0.0; 0.0, -2.0, c; 0.0, 0.0, -3.0];
    let phi = |t: f64| {
        let e = (a.clone() * t).exp() * t.exp();
        spectral_norm(&e).unwrap()
    };
    let (mut best_t, mut best) = (0.0, 0.0);
    for k in 0..=20_000 {
        let t = k as f64 * 2.5e-4;
        let v = phi(t);
        if v > best {
            best = v;
            best_t = t;
        }
    }
    let (mut lo, mut hi) = (best_t - 2.5e-4, best_t + 2.5e-4);
    let g = (5.0_f64.sqrt() - 1.0) / 2.0;
    for _ in 0..100 {
        let x1 = hi - g * (hi - lo);
        let x2 = lo + g * (hi - lo);
        if phi(x1) > phi(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    let reference = phi(0.5 * (lo + hi)).max(best);
    let s = bound(&a);
    assert_relative_eq!(s.a.value().unwrap(), reference, max_relative = A_TOL);
    assert!(s.a_lower.unwrap() <= reference * (1.0 + 1e-12));
    assert!(s.converged);
}

#[test]
fn defective_dominant_eigenvalue_is_unbounded() {
    // Jordan block: exp(J t) e^t = [[1, t], [0, 1]], unbounded in t.
    let s = bound(&dmatrix![-1.0, 1.0; 0.0, -1.0]);
    assert_eq!(s.a, Constant::Unbounded);
    assert_eq!(s.dominant, DominantKind::Defective);
    // The same block hidden by a similarity (the computed eigenvalues split by ~1e-8).
    let t = dmatrix![1.0, 2.0, 0.5; -0.3, 1.0, 0.7; 0.2, -0.4, 1.5];
    let j = dmatrix![-1.0, 1.0, 0.0; 0.0, -1.0, 0.0; 0.0, 0.0, -3.0];
    let a = &t * j * t.clone().try_inverse().unwrap();
    assert_eq!(bound(&a).a, Constant::Unbounded);
    // A Jordan block that is not dominant does not matter: a is finite.
    let a = dmatrix![-1.0, 0.0, 0.0; 0.0, -2.0, 1.0; 0.0, 0.0, -2.0];
    let s = bound(&a);
    assert!(matches!(s.a, Constant::Finite(_)) && s.converged);
    // Complex defective pair: blockdiag of [[-1, 2], [-2, -1]] repeated with coupling I.
    let a = dmatrix![
        -1.0, 2.0, 1.0, 0.0;
        -2.0, -1.0, 0.0, 1.0;
        0.0, 0.0, -1.0, 2.0;
        0.0, 0.0, -2.0, -1.0
    ];
    assert_eq!(bound(&a).a, Constant::Unbounded);
}

#[test]
fn bound_holds_on_a_grid() {
    // Validity: ||exp(A t)|| <= a e^{-lambda t} at every grid point, for a mixed matrix.
    let a = dmatrix![-0.5, 3.0, 0.0; -1.0, -0.5, 2.0; 0.0, 0.0, -4.0];
    let s = bound(&a);
    let aa = s.a.value().unwrap();
    for k in 0..2000 {
        let t = k as f64 * 0.01;
        let v = spectral_norm(&(a.clone() * t).exp()).unwrap();
        assert!(v <= aa * (-s.lambda * t).exp() * (1.0 + 1e-12));
    }
    assert!(s.converged);
}
