//! Weighted pseudo-inverse (eq. 14-15 in the consistent reading of NOTES.md):
//! minimising `F^T W F` subject to `B F = v` gives `F = W^-1 B^T (B W^-1 B^T)^-1 v`.
//! A **larger cost weight means the motor is used less**; a motor with `W^-1 = 0` is not used.

use super::effectiveness::{Matrix4x8, Matrix8x4, Vector8};
use nalgebra::Matrix4;

/// Weighted pseudo-inverse of `b` with inverse cost weights `w_inv` (0 drops a column).
/// `None` when the used columns do not span the four axes.
pub fn weighted_pinv(b: &Matrix4x8, w_inv: &Vector8) -> Option<Matrix8x4> {
    pinv_with(b, w_inv, false)
}

/// Damped weighted pseudo-inverse `W^-1 B^T (B W^-1 B^T + delta I)^-1`, for a set of columns
/// that no longer spans the four axes: it serves the reachable part of a demand (least squares)
/// instead of failing. `None` only when no column is left.
pub fn damped_weighted_pinv(b: &Matrix4x8, w_inv: &Vector8) -> Option<Matrix8x4> {
    pinv_with(b, w_inv, true)
}

fn pinv_with(b: &Matrix4x8, w_inv: &Vector8, damped_fallback: bool) -> Option<Matrix8x4> {
    // B W^-1 (columns scaled), then M = B W^-1 B^T and P = (B W^-1)^T M^-1.
    let mut bw = *b;
    for (i, mut c) in bw.column_iter_mut().enumerate() {
        c *= w_inv[i];
    }
    let m = bw * b.transpose();
    let m_inv = match invert_spd(&m) {
        Some(inv) => inv,
        None if damped_fallback => {
            let scale = m.diagonal().max();
            if !scale.is_finite() || scale <= 0.0 {
                return None;
            }
            (m + Matrix4::identity() * (1e-9 * scale)).try_inverse()?
        }
        None => return None,
    };
    Some(bw.transpose() * m_inv)
}

/// Inverse of a symmetric positive-definite 4x4 matrix, `None` when it is (nearly) singular.
pub fn invert_spd(m: &Matrix4<f64>) -> Option<Matrix4<f64>> {
    let scale = m.diagonal().max();
    if !scale.is_finite() || scale <= 0.0 {
        return None;
    }
    // nalgebra's closed-form 4x4 inverse, refused when the matrix is (nearly) singular: the
    // Frobenius condition number beyond 1e12 (a full set of motors is about 1e4).
    let inv = m.try_inverse()?;
    let cond = m.norm() * inv.norm();
    if cond.is_nan() || cond >= 1e12 {
        return None;
    }
    Some(inv)
}
