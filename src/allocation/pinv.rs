//! Weighted pseudo-inverse (eq. 14-15 in the consistent reading of NOTES.md):
//! minimising `F^T W F` subject to `B F = v` gives `F = W^-1 B^T (B W^-1 B^T)^-1 v`.
//! A **larger cost weight means the motor is used less**; a motor with `W^-1 = 0` is not used.
//!
//! The allocator needs `F` for a few demands and a few weight sets per step (eq. 53 raises
//! some weights, redistribution drops motors), so [`WeightedLeastNorm`] keeps `M^-1`,
//! `M = B W^-1 B^T`, and solves per demand without forming the 8x4 matrix; a change of one
//! motor's weight is a rank-1 change of `M`, applied to `M^-1` by the Sherman-Morrison formula
//! instead of inverting again.
//!
//! Sets that do not span the four axes get the damped (least-squares) solve, always computed
//! afresh: its inverse is of order `1/delta`, too large to update accurately. Three motors or
//! fewer never span the axes, and redistribution reaches such sets often when a demand is out
//! of reach; their solve goes through a 3x3 system, cheaper than the 4x4 one and more accurate.

use super::effectiveness::{Matrix4x8, Matrix8x4, Vector4, Vector8};
use nalgebra::{Matrix3, Matrix4, Vector3};
use octoftc_hal::MOTORS;

/// Frobenius condition number of `M` beyond which the used columns are taken not to span the
/// four axes (a full set of motors is about 1e4; a rank-deficient set, 1e16 or more).
const SINGULAR_CONDITION: f64 = 1e12;

/// Relative damping `delta / max(M_ii)` of the damped fallback.
const DAMPING: f64 = 1e-9;

/// Sherman-Morrison denominator below which a weight change is applied by solving afresh: it
/// is `1 - h_i` for a dropped motor of leverage `h_i`, and the condition number of the updated
/// `M` grows like its inverse, so below it a dropped motor takes an axis with it (the
/// denominators seen there are at rounding level, 1e-15) and the set gets the damped solve.
const MIN_UPDATE_DENOMINATOR: f64 = 1e-6;

/// The minimum-cost solution of `B F = v` for one set of weights. It does not keep `B`: every
/// method takes the same `B` it was built with (the allocator owns it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightedLeastNorm {
    w_inv: Vector8,
    inverse: Inverse,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Inverse {
    /// `M^-1`: the used columns span the four axes.
    Exact(Matrix4<f64>),
    /// `(M + delta I)^-1`: four or more used columns that do not span the four axes.
    Damped(Matrix4<f64>),
    /// Three used columns or fewer, `F_f = W_f (B_f^T B_f W_f + delta I)^-1 B_f^T v`: the
    /// same damped solve, by the push-through identity `B^T (B W B^T + delta I)^-1 =
    /// (B^T B W + delta I)^-1 B^T`, on a 3x3 system (padded with identity below three).
    Few {
        columns: [usize; 3],
        count: usize,
        h_inv: Matrix3<f64>,
    },
}

impl WeightedLeastNorm {
    /// `None` when the used columns (`w_inv > 0`) do not span the four axes.
    pub fn new(b: &Matrix4x8, w_inv: &Vector8) -> Option<Self> {
        Self::exact(&normal_matrix(b, w_inv)?, w_inv)
    }

    /// Like [`new`](Self::new), but where the used columns do not span the four axes it
    /// solves `W^-1 B^T (B W^-1 B^T + delta I)^-1 v` instead: the reachable part of a demand,
    /// in the least-squares sense, rather than failing. `None` only when no column is used.
    pub fn damped(b: &Matrix4x8, w_inv: &Vector8) -> Option<Self> {
        Self::fresh(b, w_inv, true)
    }

    /// A fresh solve; `may_span` false for columns known not to span the four axes, which
    /// skips the exact attempt.
    fn fresh(b: &Matrix4x8, w_inv: &Vector8, may_span: bool) -> Option<Self> {
        let used = w_inv.iter().filter(|w| **w > 0.0).count();
        if used <= 3 {
            return Self::few(b, w_inv);
        }
        let m = normal_matrix(b, w_inv)?;
        let exact = if may_span {
            Self::exact(&m, w_inv)
        } else {
            None
        };
        exact.or_else(|| Self::damped_inverse(&m, w_inv))
    }

    fn damped_inverse(m: &Matrix4<f64>, w_inv: &Vector8) -> Option<Self> {
        let delta = DAMPING * m.diagonal().max();
        Some(Self {
            w_inv: *w_inv,
            inverse: Inverse::Damped((m + Matrix4::identity() * delta).try_inverse()?),
        })
    }

    /// The damped solve of at most three used columns; `None` for none or non-finite input.
    fn few(b: &Matrix4x8, w_inv: &Vector8) -> Option<Self> {
        let mut columns = [0; 3];
        let mut count = 0;
        for i in 0..MOTORS {
            if w_inv[i] > 0.0 {
                columns[count] = i;
                count += 1;
            } else if !(w_inv[i] == 0.0) {
                return None;
            }
        }
        if count == 0 {
            return None;
        }
        // delta as for the 4x4 system: relative to the largest diagonal entry of M.
        let diag_max = (0..4)
            .map(|row| {
                columns[..count]
                    .iter()
                    .map(|&i| w_inv[i] * b[(row, i)] * b[(row, i)])
                    .sum::<f64>()
            })
            .fold(0.0, f64::max);
        if !(diag_max.is_finite() && diag_max > 0.0) {
            return None;
        }
        let delta = DAMPING * diag_max;
        let h = Matrix3::from_fn(|j, l| {
            if j >= count || l >= count {
                return if j == l { 1.0 } else { 0.0 };
            }
            let (cj, cl) = (columns[j], columns[l]);
            let g = b.column(cj).dot(&b.column(cl));
            g * w_inv[cl] + if j == l { delta } else { 0.0 }
        });
        Some(Self {
            w_inv: *w_inv,
            inverse: Inverse::Few {
                columns,
                count,
                h_inv: h.try_inverse()?,
            },
        })
    }

    fn exact(m: &Matrix4<f64>, w_inv: &Vector8) -> Option<Self> {
        // nalgebra's closed-form 4x4 inverse (cheaper here than a Cholesky factorisation),
        // refused when the matrix is nearly singular.
        let m_inv = m.try_inverse()?;
        let cond = m.norm() * m_inv.norm();
        (cond < SINGULAR_CONDITION).then_some(Self {
            w_inv: *w_inv,
            inverse: Inverse::Exact(m_inv),
        })
    }

    /// Moves to new inverse weights (0 drops a motor): one rank-1 update of `M^-1` per changed
    /// motor, or a fresh solve where an update would be ill-conditioned. `false` (and `self`
    /// unchanged) only when no column is left.
    pub fn set_weights(&mut self, b: &Matrix4x8, w_inv: &Vector8) -> bool {
        let reduces = w_inv
            .iter()
            .zip(self.w_inv.iter())
            .all(|(new, old)| new <= old);
        // Only an exact solve is updated: a damped one's inverse is too large (1/delta) to
        // update accurately, and three motors or fewer are cheaper to solve afresh. Dropping
        // or discounting motors of a damped set, or keeping three or fewer, spans no axis more.
        let used = w_inv.iter().filter(|w| **w > 0.0).count();
        let mut may_span = !(self.is_damped() && reduces) && used > 3;
        if may_span && !self.is_damped() {
            match self.update(b, w_inv) {
                Ok(()) => return true,
                Err(lost_axis) => may_span = !lost_axis,
            }
        }
        match Self::fresh(b, w_inv, may_span) {
            Some(fresh) => {
                *self = fresh;
                true
            }
            None => false,
        }
    }

    /// The Sherman-Morrison updates of an exact solve; `Err` (and `self` unchanged) where one is
    /// ill-conditioned, `Err(true)` when that is a motor dropped from a set it leaves unable
    /// to span the four axes.
    fn update(&mut self, b: &Matrix4x8, w_inv: &Vector8) -> Result<(), bool> {
        let Inverse::Exact(mut m_inv) = self.inverse else {
            return Err(false);
        };
        for i in 0..MOTORS {
            let delta = self.w_inv[i] - w_inv[i];
            if delta == 0.0 {
                continue;
            }
            // M' = M - delta b b^T  =>  M'^-1 = M^-1 + delta u u^T / (1 - delta b^T u).
            let bi = b.column(i);
            let u = m_inv * bi;
            let denom = 1.0 - delta * bi.dot(&u);
            if !(denom >= MIN_UPDATE_DENOMINATOR && w_inv[i].is_finite()) {
                return Err(w_inv[i] == 0.0);
            }
            m_inv.ger(delta / denom, &u, &u, 1.0);
        }
        self.inverse = Inverse::Exact(m_inv);
        self.w_inv = *w_inv;
        Ok(())
    }

    /// The motors used do not span the four axes: this is the damped (least-squares) solve.
    pub fn is_damped(&self) -> bool {
        !matches!(self.inverse, Inverse::Exact(_))
    }

    /// The inverse weights this solve is for.
    pub fn w_inv(&self) -> &Vector8 {
        &self.w_inv
    }

    /// Motor forces `W^-1 B^T M^-1 v`.
    pub fn forces(&self, b: &Matrix4x8, v: &Vector4) -> Vector8 {
        match &self.inverse {
            Inverse::Exact(m_inv) | Inverse::Damped(m_inv) => {
                b.tr_mul(&(m_inv * v)).component_mul(&self.w_inv)
            }
            Inverse::Few {
                columns,
                count,
                h_inv,
            } => {
                let g = Vector3::from_fn(|j, _| {
                    if j < *count {
                        b.column(columns[j]).dot(v)
                    } else {
                        0.0
                    }
                });
                let x = h_inv * g;
                let mut f = Vector8::zeros();
                for j in 0..*count {
                    f[columns[j]] = self.w_inv[columns[j]] * x[j];
                }
                f
            }
        }
    }

    /// The pseudo-inverse itself, `W^-1 B^T M^-1` (for tables computed offline).
    pub fn matrix(&self, b: &Matrix4x8) -> Matrix8x4 {
        Matrix8x4::from_columns(&[0, 1, 2, 3].map(|k| self.forces(b, &Vector4::ith(k, 1.0))))
    }
}

/// `M = B W^-1 B^T`; `None` for non-finite input or no used column.
fn normal_matrix(b: &Matrix4x8, w_inv: &Vector8) -> Option<Matrix4<f64>> {
    let mut bw = *b;
    for (i, mut c) in bw.column_iter_mut().enumerate() {
        c *= w_inv[i];
    }
    let m = bw * b.transpose();
    let scale = m.diagonal().max();
    (scale.is_finite() && scale > 0.0 && m.iter().all(|v| v.is_finite())).then_some(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::allocation::effectiveness_matrix;
    use octoftc_hal::Airframe;

    fn b() -> Matrix4x8 {
        effectiveness_matrix(&Airframe::paper())
    }

    #[test]
    fn solving_a_demand_gives_exactly_that_demand() {
        let b = b();
        let w = Vector8::from_fn(|i, _| 0.3 + 0.1 * i as f64);
        let v = Vector4::new(15.0, 0.4, -0.3, 0.05);
        let s = WeightedLeastNorm::new(&b, &w).unwrap();
        assert!((b * s.forces(&b, &v) - v).norm() < 1e-12);
        assert!((s.matrix(&b) * v - s.forces(&b, &v)).norm() < 1e-12);
    }

    #[test]
    fn the_solution_costs_least_among_solutions() {
        // Any other solution F + n, with n in the null space of B, costs more under W.
        let b = b();
        let w = Vector8::from_fn(|i, _| 1.0 / (1.0 + i as f64));
        let v = Vector4::new(15.0, 0.4, -0.3, 0.05);
        let f = WeightedLeastNorm::new(&b, &w).unwrap().forces(&b, &v);
        let cost = |x: &Vector8| (0..8).map(|i| x[i] * x[i] / w[i]).sum::<f64>();
        let ones = WeightedLeastNorm::new(&b, &Vector8::repeat(1.0)).unwrap();
        for k in 0..8 {
            let mut e = Vector8::zeros();
            e[k] = 0.1;
            let n = e - ones.matrix(&b) * (b * e);
            assert!((b * n).norm() < 1e-12);
            assert!(cost(&(f + n)) > cost(&f));
        }
    }

    #[test]
    fn columns_that_do_not_span_the_axes_are_refused_or_damped() {
        // Three columns can never span four axes.
        let b = b();
        let mut w = Vector8::zeros();
        for i in [0, 1, 2] {
            w[i] = 1.0;
        }
        assert!(WeightedLeastNorm::new(&b, &w).is_none());
        let d = WeightedLeastNorm::damped(&b, &w).unwrap();
        let v = Vector4::new(5.0, 0.0, 0.0, 0.0);
        let f = d.forces(&b, &v);
        assert!(f.iter().all(|x| x.is_finite()));
        assert_eq!(f.rows(3, 5).abs().sum(), 0.0, "unused motors get nothing");
        assert!(WeightedLeastNorm::damped(&b, &Vector8::zeros()).is_none());
    }

    #[test]
    fn weight_updates_agree_with_a_fresh_solve() {
        // Eq. 53 lowers some weights, redistribution drops motors (weight 0), down to a set
        // that no longer spans the axes: each step must match inverting afresh.
        let b = b();
        let v = Vector4::new(15.0, 0.4, -0.3, 0.05);
        let mut w = Vector8::repeat(1.0);
        let mut s = WeightedLeastNorm::new(&b, &w).unwrap();
        let steps: [&[(usize, f64)]; 5] = [
            &[(1, 0.4), (5, 0.7)],
            &[(1, 0.1)],
            &[(5, 0.0)],
            &[(1, 0.0), (3, 0.0)],
            &[(7, 0.0)],
        ];
        for changes in steps {
            for &(i, wi) in changes {
                w[i] = wi;
            }
            assert!(s.set_weights(&b, &w));
            let fresh = WeightedLeastNorm::damped(&b, &w).unwrap();
            assert_eq!(s.is_damped(), fresh.is_damped(), "weights {w:?}");
            let (ours, theirs) = (s.forces(&b, &v), fresh.forces(&b, &v));
            assert!(
                (ours - theirs).norm() < 1e-9 * theirs.norm(),
                "{ours} vs {theirs}"
            );
        }
        assert!(!s.set_weights(&b, &Vector8::zeros()));
    }

    #[test]
    fn non_finite_weights_are_refused() {
        let mut w = Vector8::repeat(1.0);
        w[2] = f64::NAN;
        assert!(WeightedLeastNorm::damped(&b(), &w).is_none());
        let mut s = WeightedLeastNorm::new(&b(), &Vector8::repeat(1.0)).unwrap();
        let before = s;
        assert!(!s.set_weights(&b(), &w));
        assert_eq!(s, before);
    }

    #[test]
    fn three_motors_or_fewer_give_the_least_squares_fit_of_the_demand() {
        // Damped least squares: the residual is orthogonal to every used column (the normal
        // equations), up to the damping. (Independent columns: that fixes the solution.)
        let b = b();
        let v = Vector4::new(15.0, 0.4, -0.3, 0.05);
        for used in [&[0usize, 3, 5][..], &[2, 7][..], &[4][..]] {
            let mut w = Vector8::zeros();
            for (k, &i) in used.iter().enumerate() {
                w[i] = 0.5 + 0.2 * k as f64;
            }
            let s = WeightedLeastNorm::damped(&b, &w).unwrap();
            assert!(s.is_damped());
            let f = s.forces(&b, &v);
            let residual = v - b * f;
            for &i in used {
                let normal = b.column(i).dot(&residual);
                assert!(normal.abs() < 1e-6 * v.norm(), "motors {used:?}: {normal}");
            }
            assert!((0..MOTORS).all(|i| used.contains(&i) || f[i] == 0.0));
        }
    }
}
