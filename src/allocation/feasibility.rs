//! What a set of motors can still do, exactly: small linear programs over motor forces in
//! their box `[0, F_max]`, solved by enumerating the vertices of the feasible polytope (a basic
//! solution of r equality rows has at most r motors strictly inside their limits). With eight
//! motors that is at most a few thousand r x r solves, cheap enough for start-up tables and for
//! health updates on each FDI decision, never per control step.
//!
//! A failure set can leave B rank-deficient (two axes tied together: e.g. motors 1, 3, 6, 8
//! have the same pitch and yaw signs). The programs then work on the independent rows
//! (an orthonormal basis of B's column space, from the SVD) and check that the demand lies in
//! that space.

use super::effectiveness::{Matrix4x8, Vector4};
use nalgebra::{DMatrix, DVector, Matrix4};
use octoftc_hal::MOTORS;

const TOL: f64 = 1e-9;

/// The equality rows of a problem after removing dependent ones.
struct Reduced {
    /// r x n matrix over the alive motors.
    a: DMatrix<f64>,
    /// Right-hand side of the base demand.
    rhs: DVector<f64>,
    /// Right-hand side of the direction (for `max_along`).
    dir: DVector<f64>,
    alive: Vec<usize>,
    consistent: bool,
}

fn reduce(b: &Matrix4x8, v: &Vector4, dir: &Vector4) -> Option<Reduced> {
    let alive: Vec<usize> = (0..MOTORS)
        .filter(|&i| b.column(i).iter().any(|x| *x != 0.0))
        .collect();
    if alive.is_empty() {
        return None;
    }
    let bm = DMatrix::from_fn(4, alive.len(), |r, c| b[(r, alive[c])]);
    let svd = bm.clone().svd(true, false);
    let u = svd.u?;
    let smax = svd.singular_values.max();
    let keep: Vec<usize> = (0..svd.singular_values.len())
        .filter(|&k| svd.singular_values[k] > 1e-9 * smax.max(1e-300))
        .collect();
    let ur = DMatrix::from_fn(4, keep.len(), |r, c| u[(r, keep[c])]);
    let vv = DVector::from_column_slice(v.as_slice());
    let dd = DVector::from_column_slice(dir.as_slice());
    let rhs = ur.transpose() * &vv;
    let dproj = ur.transpose() * &dd;
    let scale = 1.0 + vv.norm();
    let consistent = (&ur * &rhs - &vv).norm() < 1e-9 * scale;
    let dir_consistent = (&ur * &dproj - &dd).norm() < 1e-9 * (1.0 + dd.norm());
    Some(Reduced {
        a: ur.transpose() * bm,
        rhs,
        dir: if dir_consistent {
            dproj
        } else {
            DVector::zeros(keep.len())
        },
        alive,
        consistent: consistent && dir_consistent,
    })
}

/// Rank of the columns B still has (4 = every axis independently controllable).
pub fn rank(b: &Matrix4x8) -> usize {
    reduce(b, &Vector4::zeros(), &Vector4::zeros()).map_or(0, |r| r.a.nrows())
}

/// Calls `f` with every k-subset of `0..n`.
fn for_each_subset(n: usize, k: usize, f: &mut dyn FnMut(&[usize])) {
    fn rec(n: usize, k: usize, start: usize, cur: &mut Vec<usize>, f: &mut dyn FnMut(&[usize])) {
        if cur.len() == k {
            f(cur);
            return;
        }
        for i in start..n {
            cur.push(i);
            rec(n, k, i + 1, cur, f);
            cur.pop();
        }
    }
    rec(n, k, 0, &mut Vec::with_capacity(k), f);
}

/// Solves a square system, `None` when its columns are (nearly) dependent: the determinant is
/// compared with Hadamard's bound, the product of the column norms.
fn solve(m: DMatrix<f64>, rhs: &DVector<f64>) -> Option<DVector<f64>> {
    let bound: f64 = m.column_iter().map(|c| c.norm()).product();
    let lu = m.lu();
    if bound.is_nan() || bound <= 0.0 || lu.determinant().abs() < 1e-9 * bound {
        return None;
    }
    lu.solve(rhs)
}

fn alive_of(b: &Matrix4x8) -> Vec<usize> {
    (0..MOTORS)
        .filter(|&i| b.column(i).iter().any(|x| *x != 0.0))
        .collect()
}

/// Inverse of a 4x4 basis, `None` when its columns are (nearly) dependent (determinant against
/// Hadamard's bound, the product of the column norms).
fn basis_inverse4(m: &Matrix4<f64>) -> Option<Matrix4<f64>> {
    let bound: f64 = m.column_iter().map(|c| c.norm()).product();
    if bound.is_nan() || bound <= 0.0 || m.determinant().abs() < 1e-9 * bound {
        return None;
    }
    m.try_inverse()
}

/// `min_max_force` for a full-rank B, on fixed-size matrices (no allocation per basis).
fn min_max_force4(b: &Matrix4x8, v: &Vector4, alive: &[usize]) -> Option<f64> {
    let n = alive.len();
    let mut best: Option<f64> = None;
    for_each_subset(n, 3, &mut |basis| {
        let others: Vec<usize> = (0..n).filter(|i| !basis.contains(i)).collect();
        for mask in 1u32..(1 << others.len()) {
            let mut at_t = Vector4::zeros();
            for (k, &j) in others.iter().enumerate() {
                if mask & (1 << k) != 0 {
                    at_t += b.column(alive[j]);
                }
            }
            let m = Matrix4::from_fn(|r, c| {
                if c < 3 {
                    b[(r, alive[basis[c]])]
                } else {
                    at_t[r]
                }
            });
            let Some(inv) = basis_inverse4(&m) else {
                continue;
            };
            let x = inv * v;
            let t = x[3];
            if t >= -TOL
                && (0..3).all(|k| x[k] >= -TOL * (1.0 + t) && x[k] <= t * (1.0 + TOL) + TOL)
                && best.is_none_or(|bst| t < bst)
            {
                best = Some(t);
            }
        }
    });
    best
}

/// `max_along` for a full-rank B, on fixed-size matrices.
fn max_along4(
    b: &Matrix4x8,
    base: &Vector4,
    dir: &Vector4,
    hi: f64,
    alive: &[usize],
) -> Option<f64> {
    let n = alive.len();
    let mut best: Option<f64> = None;
    for_each_subset(n, 3, &mut |basis| {
        let m = Matrix4::from_fn(|r, c| {
            if c < 3 {
                b[(r, alive[basis[c]])]
            } else {
                -dir[r]
            }
        });
        let Some(inv) = basis_inverse4(&m) else {
            return;
        };
        let others: Vec<usize> = (0..n).filter(|i| !basis.contains(i)).collect();
        for mask in 0u32..(1 << others.len()) {
            let mut rhs = *base;
            for (k, &j) in others.iter().enumerate() {
                if mask & (1 << k) != 0 {
                    rhs -= b.column(alive[j]) * hi;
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

/// The least possible largest motor force that still gives `v` exactly, N; `None` when no
/// allocation gives `v` at any force. Exact: the LP `min t, A F = v, 0 <= F_i <= t` has
/// vertices made of `t` and r - 1 motors strictly inside, every other motor at 0 or at `t`.
pub fn min_max_force(b: &Matrix4x8, v: &Vector4) -> Option<f64> {
    let red = reduce(b, v, &Vector4::zeros())?;
    if red.a.nrows() == 4 {
        return min_max_force4(b, v, &alive_of(b));
    }
    if !red.consistent {
        return None;
    }
    let r = red.a.nrows();
    let n = red.alive.len();
    let mut best: Option<f64> = None;
    for_each_subset(n, r - 1, &mut |basis| {
        let others: Vec<usize> = (0..n).filter(|i| !basis.contains(i)).collect();
        for mask in 1u32..(1 << others.len()) {
            let mut at_t = DVector::zeros(r);
            for (k, &j) in others.iter().enumerate() {
                if mask & (1 << k) != 0 {
                    at_t += red.a.column(j);
                }
            }
            let m = DMatrix::from_fn(r, r, |row, c| {
                if c + 1 < r {
                    red.a[(row, basis[c])]
                } else {
                    at_t[row]
                }
            });
            let Some(x) = solve(m, &red.rhs) else {
                continue;
            };
            let t = x[r - 1];
            if t >= -TOL
                && (0..r - 1).all(|k| x[k] >= -TOL * (1.0 + t) && x[k] <= t * (1.0 + TOL) + TOL)
                && best.is_none_or(|bst| t < bst)
            {
                best = Some(t);
            }
        }
    });
    best
}

/// Is there `F` with `B F = v` and `0 <= F_i <= hi` on the motors whose column is not zero?
pub fn is_feasible(b: &Matrix4x8, v: &Vector4, hi: f64) -> bool {
    min_max_force(b, v).is_some_and(|t| t <= hi * (1.0 + TOL) + TOL)
}

/// The largest `a` such that `B F = base + a dir` has a solution with `0 <= F <= hi`; `None`
/// when there is none (for any `a`). Exact LP: bases made of `a` and r - 1 motors.
/// A direction the remaining motors cannot produce independently gives `Some(0)` at most.
pub fn max_along(b: &Matrix4x8, base: &Vector4, dir: &Vector4, hi: f64) -> Option<f64> {
    let red = reduce(b, base, dir)?;
    if red.a.nrows() == 4 {
        return max_along4(b, base, dir, hi, &alive_of(b));
    }
    if !red.consistent {
        // The direction (or the base) leaves the reachable space: only a = 0 can work.
        return is_feasible(b, base, hi).then_some(0.0);
    }
    let r = red.a.nrows();
    let n = red.alive.len();
    let mut best: Option<f64> = None;
    for_each_subset(n, r - 1, &mut |basis| {
        let others: Vec<usize> = (0..n).filter(|i| !basis.contains(i)).collect();
        let m = DMatrix::from_fn(r, r, |row, c| {
            if c + 1 < r {
                red.a[(row, basis[c])]
            } else {
                -red.dir[row]
            }
        });
        let bound: f64 = m.column_iter().map(|c| c.norm()).product();
        let lu = m.lu();
        if bound.is_nan() || bound <= 0.0 || lu.determinant().abs() < 1e-9 * bound {
            return;
        }
        for mask in 0u32..(1 << others.len()) {
            let mut rhs = red.rhs.clone();
            for (k, &j) in others.iter().enumerate() {
                if mask & (1 << k) != 0 {
                    rhs -= red.a.column(j) * hi;
                }
            }
            let Some(x) = lu.solve(&rhs) else { continue };
            if (0..r - 1).all(|k| x[k] >= -TOL * (1.0 + hi) && x[k] <= hi * (1.0 + TOL) + TOL)
                && best.is_none_or(|bst| x[r - 1] > bst)
            {
                best = Some(x[r - 1]);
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
        for (alpha, expected) in [
            (1.0, [1.96, 2.62, 3.92, 3.92, 3.92]),
            (0.85, [2.31, 2.99, 4.24, 4.11, 3.92]),
        ] {
            let mut a = Airframe::paper();
            a.coaxial_efficiency = alpha;
            for n in 0..=4 {
                let b = b_without(&a, &seq[..n]);
                let v = Vector4::new(a.weight_n(), 0.0, 0.0, 0.0);
                let f = min_max_force(&b, &v).unwrap();
                assert!(
                    (f - expected[n]).abs() < 0.006,
                    "alpha {alpha}, {n} failures: {f}"
                );
            }
        }
    }

    #[test]
    fn hover_is_infeasible_with_three_motors_of_one_side_lost() {
        // Motors 1, 2, 3 fail: the paper finds no solution (Table 3, "1 & 2 & 3").
        let a = Airframe::paper();
        let b = b_without(&a, &[1, 2, 3]);
        let v = Vector4::new(a.weight_n(), 0.0, 0.0, 0.0);
        assert!(!is_feasible(&b, &v, a.max_motor_force_n));
        assert_eq!(rank(&b), 4);
    }

    #[test]
    fn one_diagonal_left_ties_pitch_to_yaw() {
        // Motors 2, 4, 5, 7 fail: 1, 3, 6, 8 remain, whose pitch and yaw signs are equal, so
        // pitch cannot be had without yaw; hover itself still balances (Table 4).
        let a = Airframe::paper();
        let b = b_without(&a, &[2, 4, 5, 7]);
        assert_eq!(rank(&b), 3);
        let hover = Vector4::new(a.weight_n(), 0.0, 0.0, 0.0);
        assert!(is_feasible(&b, &hover, a.max_motor_force_n));
        let pitch_only = max_along(&b, &hover, &Vector4::new(0.0, 0.0, 1.0, 0.0), 5.0);
        assert_eq!(pitch_only, Some(0.0));
    }

    #[test]
    fn largest_thrust_of_a_healthy_frame_is_eight_motors_at_the_limit() {
        let a = Airframe::paper();
        let b = effectiveness_matrix(&a);
        let t = max_along(
            &b,
            &Vector4::zeros(),
            &Vector4::new(1.0, 0.0, 0.0, 0.0),
            5.0,
        )
        .unwrap();
        assert!((t - 8.0 * 5.0 * a.coaxial_efficiency).abs() < 1e-9, "{t}");
    }
}
