//! What a set of motors can still do, exactly: small linear programs over motor forces in
//! their box `[0, F_max]`, solved by enumerating the vertices of the feasible polytope (a basic
//! solution of four equality rows has at most four motors strictly inside their limits). With
//! eight motors that is at most C(8,4) 2^4 = 1120 4x4 solves, cheap enough for start-up tables
//! and for health updates on each FDI decision, never per control step.

use super::effectiveness::{Matrix4x8, Vector4};
use nalgebra::Matrix4;
use octoftc_hal::MOTORS;

const TOL: f64 = 1e-9;

/// Inverse of a basis matrix, `None` when its columns are (nearly) dependent: the determinant
/// is compared with Hadamard's bound, the product of the column norms.
fn basis_inverse(m: &Matrix4<f64>) -> Option<Matrix4<f64>> {
    let bound: f64 = m.column_iter().map(|c| c.norm()).product();
    if !(bound > 0.0) || m.determinant().abs() < 1e-9 * bound {
        return None;
    }
    m.try_inverse()
}

fn alive_columns(b: &Matrix4x8) -> Vec<usize> {
    (0..MOTORS)
        .filter(|&i| b.column(i).iter().any(|v| *v != 0.0))
        .collect()
}

/// Calls `f` with every k-subset of `items`.
fn for_each_subset(items: &[usize], k: usize, f: &mut dyn FnMut(&[usize])) {
    fn rec(items: &[usize], k: usize, start: usize, cur: &mut Vec<usize>, f: &mut dyn FnMut(&[usize])) {
        if cur.len() == k {
            f(cur);
            return;
        }
        for i in start..items.len() {
            cur.push(items[i]);
            rec(items, k, i + 1, cur, f);
            cur.pop();
        }
    }
    rec(items, k, 0, &mut Vec::with_capacity(k), f);
}

/// Is there `F` with `B F = v` and `0 <= F_i <= hi` for the motors whose column is not zero?
pub fn is_feasible(b: &Matrix4x8, v: &Vector4, hi: f64) -> bool {
    let alive = alive_columns(b);
    if alive.len() < 4 {
        return false;
    }
    let mut found = false;
    for_each_subset(&alive, 4, &mut |basis| {
        if found {
            return;
        }
        let m = Matrix4::from_fn(|r, c| b[(r, basis[c])]);
        let Some(inv) = basis_inverse(&m) else { return };
        let others: Vec<usize> = alive.iter().copied().filter(|i| !basis.contains(i)).collect();
        for mask in 0u32..(1 << others.len()) {
            let mut rhs = *v;
            for (k, &j) in others.iter().enumerate() {
                if mask & (1 << k) != 0 {
                    rhs -= b.column(j) * hi;
                }
            }
            let x = inv * rhs;
            if x.iter().all(|f| *f >= -TOL * (1.0 + hi) && *f <= hi * (1.0 + TOL) + TOL) {
                found = true;
                return;
            }
        }
    });
    found
}

/// The least possible largest motor force that still gives `v` exactly, N; `None` when no
/// allocation gives `v` at any force (too few motors or a rank-deficient set).
pub fn min_max_force(b: &Matrix4x8, v: &Vector4) -> Option<f64> {
    let mut hi = 1.0;
    while !is_feasible(b, v, hi) {
        hi *= 2.0;
        if hi > 1e6 {
            return None;
        }
    }
    let mut lo = 0.0;
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if is_feasible(b, v, mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// The largest `a` such that `B F = base + a dir` has a solution with `0 <= F <= hi`, or `None`
/// when even `a` of the feasible range does not exist. Exact LP by enumerating bases made of
/// `a` and three motors.
pub fn max_along(b: &Matrix4x8, base: &Vector4, dir: &Vector4, hi: f64) -> Option<f64> {
    let alive = alive_columns(b);
    if alive.len() < 3 {
        return None;
    }
    let mut best: Option<f64> = None;
    for_each_subset(&alive, 3, &mut |basis| {
        let m = Matrix4::from_fn(|r, c| if c < 3 { b[(r, basis[c])] } else { -dir[r] });
        let Some(inv) = basis_inverse(&m) else { return };
        let others: Vec<usize> = alive.iter().copied().filter(|i| !basis.contains(i)).collect();
        for mask in 0u32..(1 << others.len()) {
            let mut rhs = *base;
            for (k, &j) in others.iter().enumerate() {
                if mask & (1 << k) != 0 {
                    rhs -= b.column(j) * hi;
                }
            }
            let x = inv * rhs;
            if (0..3).all(|k| x[k] >= -TOL * (1.0 + hi) && x[k] <= hi * (1.0 + TOL) + TOL)
                && best.is_none_or(|bst| x[3] > bst)
            {
                best = Some(x[3]);
            }
        }
    });
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::allocation::effectiveness::{effectiveness_matrix, Vector8};
    use crate::allocation::Allocator;
    use octoftc_hal::Airframe;

    fn b_without(a: &Airframe, failed: &[usize]) -> Matrix4x8 {
        let mut eff = Vector8::repeat(1.0);
        for m in failed {
            eff[m - 1] = 0.0;
        }
        Allocator::new(a, Default::default()).effective_b(&eff)
    }

    /// NOTES.md worked figure: the least largest motor force at hover after 0..4 of the paper's
    /// failures (6, 2, 4, 8): 1.96 / 2.62 / 3.92 / 3.92 / 3.92 N at alpha = 1 and
    /// 2.31 / 2.99 / 4.24 / 4.11 / 3.92 N at alpha = 0.85 (a lone rotor has alpha 1).
    #[test]
    fn least_largest_hover_force_matches_the_notes() {
        let seq = [6, 2, 4, 8];
        let mut a = Airframe::paper();
        a.coaxial_efficiency = 1.0;
        let expected = [1.96, 2.62, 3.92, 3.92, 3.92];
        for n in 0..=4 {
            let b = b_without(&a, &seq[..n]);
            let v = Vector4::new(a.weight_n(), 0.0, 0.0, 0.0);
            let f = min_max_force(&b, &v).unwrap();
            assert!((f - expected[n]).abs() < 0.006, "{n} failures: {f}");
        }
        let a = Airframe::paper();
        let expected = [2.31, 2.99, 4.24, 4.11, 3.92];
        for n in 0..=4 {
            let b = b_without(&a, &seq[..n]);
            let v = Vector4::new(a.weight_n(), 0.0, 0.0, 0.0);
            let f = min_max_force(&b, &v).unwrap();
            assert!((f - expected[n]).abs() < 0.006, "{n} failures at alpha 0.85: {f}");
        }
    }

    #[test]
    fn hover_is_infeasible_with_three_motors_of_one_side_lost() {
        // Motors 1, 2, 3 fail: the paper finds no solution (Table 3, "1 & 2 & 3").
        let a = Airframe::paper();
        let b = b_without(&a, &[1, 2, 3]);
        let v = Vector4::new(a.weight_n(), 0.0, 0.0, 0.0);
        assert!(!is_feasible(&b, &v, a.max_motor_force_n));
    }

    #[test]
    fn largest_thrust_of_a_healthy_frame_is_eight_motors_at_the_limit() {
        let a = Airframe::paper();
        let b = effectiveness_matrix(&a);
        let t = max_along(&b, &Vector4::zeros(), &Vector4::new(1.0, 0.0, 0.0, 0.0), 5.0).unwrap();
        assert!((t - 8.0 * 5.0 * a.coaxial_efficiency).abs() < 1e-9, "{t}");
    }
}
