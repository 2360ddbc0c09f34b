//! The allocator every strategy shares: weighted pseudo-inverse, the paper's anti-saturation
//! reweighting (eq. 53), then motor limits enforced by redistribution, with the part of the
//! demand that could not be allocated reported. Where the whole demand does not fit, yaw is
//! given up first: thrust, roll and pitch are redistributed without it, then as much yaw is
//! added back as the motors left free can give without disturbing them.

use super::effectiveness::{effectiveness_matrix, Matrix4x8, Matrix8x4, Vector4, Vector8};
use super::pinv::WeightedLeastNorm;
use octoftc_hal::{Airframe, MOTORS};

/// Weight of a yaw error, relative to its authority, against thrust, roll and pitch errors
/// relative to theirs, where a demand cannot be met: yaw is given up first (as PX4 does), ten
/// times more readily than the other axes.
const YAW_PRIORITY: f64 = 0.1;

/// Default of [`AntiSaturation::recovery_s`]. Swept on the tuning seeds (2001-2500, 2101-2200;
/// docs/robustness.md): with the window, and the thrust never below the steady demand before
/// the loss, a vehicle that loses three or four motors of a level at one instant keeps its
/// attitude (prop_loss, simultaneous: 1,000 of 1,000 flights against 968 with the paper's
/// thrust-first allocation), and those that lose them seconds apart do as well as without it.
pub const RECOVERY_S: f64 = 1.5;

/// Default of [`AntiSaturation::recovery_height_m`], from the same sweep (0.5, 0.7, 0.9 m): a
/// height that leaves a hovering vehicle 0.3 m of the 1 m it may stray.
pub const RECOVERY_HEIGHT_M: f64 = 0.7;

/// Effectiveness below which a motor is treated as dead (its column is dropped).
pub const DEAD_EFFECTIVENESS: f64 = 0.05;

/// Parameters of eq. (53): a motor asked for more than `eta2 F_max` gets its cost weight
/// multiplied by `xi^2`, `xi = (1 + eta1) F / (eta2 F_max)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AntiSaturation {
    pub eta1: f64,
    pub eta2: f64,
    /// Reweighting passes before the limits are enforced: the paper applies eq. (53) once.
    pub iterations: usize,
    /// For this long after a newly declared loss, s, roll and pitch come before thrust where
    /// the three do not fit (see [`Allocator::allocate_prioritised`]); 0: never.
    pub recovery_s: f64,
    /// ... and only while the height that costs stays under this, m (`ftc::RecoveryWindow`).
    pub recovery_height_m: f64,
}

impl Default for AntiSaturation {
    fn default() -> Self {
        Self {
            eta1: 0.2,
            eta2: 0.8,
            iterations: 1,
            recovery_s: RECOVERY_S,
            recovery_height_m: RECOVERY_HEIGHT_M,
        }
    }
}

/// Outcome of one allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    /// Commanded force of each motor, N (what the motor would give at full effectiveness).
    pub forces: Vector8,
    /// The virtual input these forces give on the believed effectiveness.
    pub achieved: Vector4,
    /// `demand - achieved`: what could not be allocated within the motor limits.
    pub unallocated: Vector4,
    /// Some motor sits at a limit.
    pub saturated: bool,
}

/// A solve prepared beforehand for one set of motor effectiveness (a multiplexing law, the
/// nominal set of a passive scheme).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreparedSolve {
    effectiveness: Vector8,
    /// `Q B L` for that effectiveness (the allocator's row scaling).
    b: Matrix4x8,
    solve: WeightedLeastNorm,
}

/// What redistribution reached.
struct Redistribution {
    forces: Vector8,
    /// The solve of the motors left free (`None`: none is).
    free: Option<WeightedLeastNorm>,
    /// It stopped where the motors left free no longer span the four axes.
    gave_up: bool,
}

/// Weighted pseudo-inverse allocator with anti-saturation and motor limits.
///
/// Internally every solve is on `Q B` with the demand `Q v`, `Q = diag(1 / authority)` of each
/// axis (the weight for thrust, the largest roll/pitch and yaw torques; yaw weighed down by
/// `YAW_PRIORITY`). Where the demand can be
/// met this changes nothing (the minimum-cost `F` of `B F = v` does not depend on `Q`); where it
/// cannot, the least-squares step trades *relative* errors of the axes instead of newtons of
/// thrust against newton-metres of torque, which gave up thrust first (a 1 N m roll error, half
/// the roll authority, weighed as much as 1 N, 6 % of the weight).
#[derive(Debug, Clone)]
pub struct Allocator {
    b: Matrix4x8,
    /// `Q` of the type documentation, per axis, 1/N and 1/(N m).
    row_scale: Vector4,
    f_max: f64,
    f_min: f64,
    alpha: f64,
    anti: AntiSaturation,
}

impl Allocator {
    pub fn new(airframe: &Airframe, anti: AntiSaturation) -> Self {
        let idle_force = airframe.thrust_coeff * airframe.motor_idle_speed_rad_s.powi(2);
        let row_scale = Vector4::new(
            1.0 / airframe.weight_n(),
            1.0 / airframe.max_roll_pitch_torque_nm,
            1.0 / airframe.max_roll_pitch_torque_nm,
            YAW_PRIORITY / airframe.max_yaw_torque_nm,
        );
        Self {
            b: effectiveness_matrix(airframe),
            row_scale,
            f_max: airframe.max_motor_force_n,
            f_min: idle_force,
            alpha: airframe.coaxial_efficiency,
            anti,
        }
    }

    pub fn b(&self) -> &Matrix4x8 {
        &self.b
    }

    pub fn max_force(&self) -> f64 {
        self.f_max
    }

    /// `B L` for effectiveness `l`: dead motors' columns zeroed, and the partner of a dead
    /// motor freed of the coaxial loss (a lone rotor works in clean air: alpha -> 1, eq. 5).
    pub fn effective_b(&self, effectiveness: &Vector8) -> Matrix4x8 {
        let dead = |i: usize| effectiveness[i] < DEAD_EFFECTIVENESS;
        let mut b = self.b;
        for i in 0..MOTORS {
            let l = if dead(i) { 0.0 } else { effectiveness[i] };
            b.column_mut(i).scale_mut(l);
            if !dead(i) && dead(i ^ 1) {
                // Interference changes thrust (and so roll and pitch), not the drag torque.
                for row in 0..3 {
                    b[(row, i)] /= self.alpha;
                }
            }
        }
        b
    }

    /// `Q B` for effectiveness `l`: the matrix every internal solve uses.
    fn scaled_b(&self, effectiveness: &Vector8) -> Matrix4x8 {
        self.scale_rows(&self.effective_b(effectiveness))
    }

    fn scale_rows(&self, b: &Matrix4x8) -> Matrix4x8 {
        let mut q = *b;
        for row in 0..4 {
            q.row_mut(row).scale_mut(self.row_scale[row]);
        }
        q
    }

    /// Inverse cost weights from effectiveness: the paper's weight `1/l_i` (so `W^-1 = l_i`),
    /// 0 for a dead motor.
    pub fn weights_from_effectiveness(effectiveness: &Vector8) -> Vector8 {
        effectiveness.map(|l| {
            if l < DEAD_EFFECTIVENESS {
                0.0
            } else {
                l.min(1.0)
            }
        })
    }

    /// Weighted pseudo-inverse of `B L` (the offline matrices of multiplexing use this); damped
    /// where the remaining motors do not span the four axes.
    pub fn pinv(&self, effectiveness: &Vector8, w_inv: &Vector8) -> Option<Matrix8x4> {
        let bq = self.scaled_b(effectiveness);
        WeightedLeastNorm::damped(&bq, &self.used(effectiveness, w_inv)).map(|s| {
            let mut p = s.matrix(&bq);
            for k in 0..4 {
                p.column_mut(k).scale_mut(self.row_scale[k]);
            }
            p
        })
    }

    /// The solve of `B L F = v` for these motors and weights, to prepare once and pass to
    /// [`allocate`](Self::allocate).
    pub fn prepare(&self, effectiveness: &Vector8, w_inv: &Vector8) -> Option<PreparedSolve> {
        let b = self.scaled_b(effectiveness);
        Some(PreparedSolve {
            effectiveness: *effectiveness,
            solve: WeightedLeastNorm::damped(&b, &self.used(effectiveness, w_inv))?,
            b,
        })
    }

    /// The inverse weights of the motors used: dead motors get none.
    fn used(&self, effectiveness: &Vector8, w_inv: &Vector8) -> Vector8 {
        Vector8::from_fn(|i, _| {
            if effectiveness[i] < DEAD_EFFECTIVENESS {
                0.0
            } else {
                w_inv[i]
            }
        })
    }

    /// Allocates `demand` on motors of effectiveness `effectiveness` with inverse cost weights
    /// `w_inv`. `prepared` is a solve computed beforehand (see [`prepare`](Self::prepare)):
    /// for the same effectiveness it saves inverting, and it is where the reweighting starts.
    pub fn allocate(
        &self,
        demand: &Vector4,
        effectiveness: &Vector8,
        w_inv: &Vector8,
        prepared: Option<&PreparedSolve>,
    ) -> Allocation {
        self.allocate_prioritised(demand, effectiveness, w_inv, prepared, None)
    }

    /// [`allocate`](Self::allocate), and with a `thrust_floor` (N), where thrust, roll and pitch
    /// do not fit together, roll and pitch first: the thrust closest to the demand at which they
    /// fit, no lower than the floor, the vehicle's weight or the motors' mid-range thrust, then
    /// as much yaw as the motors left free can give. Just after an abrupt loss the vehicle stops
    /// climbing back (or arresting its sink) rather than tilting away: a tilted vehicle loses
    /// its lift and its position, a level one only the height it had already lost. Below the
    /// weight the sink would grow: that lost vehicles already hovering at their limits (the
    /// third or fourth loss of a sequence, docs/robustness.md); below mid-range less thrust
    /// frees no torque.
    pub fn allocate_prioritised(
        &self,
        demand: &Vector4,
        effectiveness: &Vector8,
        w_inv: &Vector8,
        prepared: Option<&PreparedSolve>,
        thrust_floor: Option<f64>,
    ) -> Allocation {
        let attitude_first = thrust_floor.is_some();
        let mut w_inv = self.used(effectiveness, w_inv);
        // A solve prepared for other motors is of no use.
        let prepared = prepared.filter(|p| p.effectiveness == *effectiveness);
        // From here on in scaled units (`Q B`, `Q v`); `finish` reports in physical ones.
        let b = match prepared {
            Some(p) => p.b,
            None => self.scaled_b(effectiveness),
        };
        let physical = demand;
        let demand = &demand.component_mul(&self.row_scale);
        let start = match prepared {
            Some(p) => {
                let mut s = p.solve;
                s.set_weights(&b, &w_inv).then_some(s)
            }
            None => WeightedLeastNorm::damped(&b, &w_inv),
        };
        let Some(mut base) = start else {
            return self.finish(&b, physical, Vector8::zeros());
        };
        let mut forces = base.forces(&b, demand);
        let limit = self.anti.eta2 * self.f_max;
        if forces.iter().all(|f| *f <= limit && *f >= self.f_min) {
            return self.finish(&b, physical, forces);
        }
        // With four motors left the allocation is unique: no weighting can move it.
        let alive = w_inv.iter().filter(|w| **w > 0.0).count();
        let iterations = if alive > 4 { self.anti.iterations } else { 0 };
        // Eq. (53): raise the cost of motors near their limit, W_hat = Xi W Xi.
        for _ in 0..iterations {
            let mut changed = false;
            for i in 0..MOTORS {
                let near = (w_inv[i] > 0.0) & (forces[i] > limit);
                let xi = (1.0 + self.anti.eta1) * forces[i] / limit;
                w_inv[i] = if near { w_inv[i] / (xi * xi) } else { w_inv[i] };
                changed |= near;
            }
            if !changed {
                break;
            }
            if !base.set_weights(&b, &w_inv) {
                break;
            }
            forces = base.forces(&b, demand);
        }
        let yaw = demand[3];
        let tol = 1e-9 * (1.0 + demand.norm());
        // The whole demand first. Once the motors left free no longer span the four axes it
        // cannot be met, and with a yaw demand redistribution gives up there: yaw is given up
        // first (as PX4 does). Thrust, roll and pitch are served, then as much of the yaw as
        // the motors left free can take without disturbing them.
        let whole = self.redistribute(&b, demand, &base, forces, yaw != 0.0);
        let first = self.finish(&b, physical, whole.forces);
        // Errors compared in scaled units too: relative to each axis's authority.
        let scaled = |a: &Allocation| a.unallocated.component_mul(&self.row_scale);
        if scaled(&first).norm() <= tol || (yaw == 0.0 && !attitude_first) {
            return first;
        }
        let first = (!whole.gave_up).then_some(first);
        let err = |a: &Allocation| scaled(a).fixed_rows::<3>(0).norm();
        let mut reduced = *demand;
        reduced[3] = 0.0;
        let part = self.redistribute(&b, &reduced, &base, base.forces(&b, &reduced), false);
        let without = self.finish(&b, physical, part.forces);
        // Where even thrust, roll and pitch do not fit, whichever comes closer to them.
        let best = match first {
            Some(first) if err(&first) + 1e-12 < err(&without) => first,
            _ => without,
        };
        if err(&without) >= tol {
            if !attitude_first {
                return best;
            }
            let floor = thrust_floor.unwrap_or(0.0) * self.row_scale[0];
            let (level, fits) = self.roll_pitch_first(&b, &reduced, &base, floor, tol);
            if !fits {
                // Roll and pitch fit at no thrust: whichever comes closer to them.
                let level = self.finish(&b, physical, level.forces);
                let rp = |a: &Allocation| scaled(a).fixed_rows::<2>(1).norm();
                return if rp(&level) + 1e-12 < rp(&best) {
                    level
                } else {
                    best
                };
            }
            let Some(free) = level.free else {
                return self.finish(&b, physical, level.forces);
            };
            return self.finish(&b, physical, self.add_yaw(&b, yaw, level.forces, free));
        }
        let Some(free) = part.free else { return best };
        let with = self.finish(&b, physical, self.add_yaw(&b, yaw, part.forces, free));
        if err(&with) < tol {
            with
        } else {
            best
        }
    }

    /// Roll and pitch before thrust (scaled units, `reduced` without yaw): the largest thrust
    /// between the floor (`thrust_floor` (scaled), the weight or the motors' mid-range thrust,
    /// whichever is most, or the demand's where it asks less) and the demand's at which roll and
    /// pitch are met, by bisection (the thrusts at which they fit form an interval: the feasible
    /// set is convex); with `false`, the floor's, where they do not fit even there.
    fn roll_pitch_first(
        &self,
        b: &Matrix4x8,
        reduced: &Vector4,
        base: &WeightedLeastNorm,
        thrust_floor: f64,
        tol: f64,
    ) -> (Redistribution, bool) {
        let w = base.w_inv();
        let mid = 0.5 * (self.f_max + self.f_min);
        let t_mid: f64 = (0..MOTORS)
            .filter(|&i| w[i] > 0.0)
            .map(|i| b[(0, i)] * mid)
            .sum();
        let at = |t: f64| {
            let mut d = *reduced;
            d[0] = t;
            let r = self.redistribute(b, &d, base, base.forces(b, &d), false);
            let got = self.finish(b, &Vector4::zeros(), r.forces).achieved;
            (r, d - got.component_mul(&self.row_scale))
        };
        // Scaled thrust is in weights: 1 is the vehicle's. A NaN floor is none.
        let floor = t_mid.max(1.0).max(thrust_floor).min(reduced[0]);
        let (low, missed) = at(floor);
        let fits = |m: &Vector4| m.fixed_rows::<3>(0).norm() < tol;
        if !fits(&missed) {
            return (low, false);
        }
        let (mut ok, mut bad, mut best) = (floor, reduced[0], low);
        // 12 halvings: the thrust to 1/4096 of the interval (under 0.1 % of the weight).
        for _ in 0..12 {
            let t = 0.5 * (ok + bad);
            let (r, missed) = at(t);
            if fits(&missed) {
                (ok, best) = (t, r);
            } else {
                bad = t;
            }
        }
        (best, true)
    }

    /// Adds up to `yaw` of yaw torque to `forces` along the solve of the motors left free, a
    /// pure yaw change that leaves thrust, roll and pitch as they are. A motor that reaches a
    /// limit is fixed there and the rest of the yaw goes to the others, while they span the axes.
    fn add_yaw(
        &self,
        b: &Matrix4x8,
        yaw: f64,
        mut forces: Vector8,
        mut solve: WeightedLeastNorm,
    ) -> Vector8 {
        let mut remaining = yaw;
        for _ in 0..MOTORS {
            if solve.is_damped() || remaining == 0.0 {
                break;
            }
            let d = solve.forces(b, &Vector4::new(0.0, 0.0, 0.0, remaining));
            let w = *solve.w_inv();
            // The largest share of the step that keeps every free motor within its limits.
            let mut share = 1.0;
            let mut limiting = None;
            for i in 0..MOTORS {
                if w[i] == 0.0 || d[i] == 0.0 {
                    continue;
                }
                let bound = if d[i] > 0.0 { self.f_max } else { self.f_min };
                let room = ((bound - forces[i]) / d[i]).max(0.0);
                if room < share {
                    share = room;
                    limiting = Some((i, bound));
                }
            }
            for i in 0..MOTORS {
                if w[i] > 0.0 {
                    forces[i] += share * d[i];
                }
            }
            remaining *= 1.0 - share;
            let Some((i, bound)) = limiting else { break };
            forces[i] = bound;
            let mut w = w;
            w[i] = 0.0;
            if !solve.set_weights(b, &w) {
                break;
            }
        }
        forces
    }

    /// Redistributed pseudo-inverse: motors beyond a limit are fixed at it and the rest of the
    /// demand is spread over the others, until none is beyond a limit. With `give_up`, it stops
    /// (returning the damped solve it reached) as soon as the motors left free no longer span
    /// the four axes; otherwise it spreads the rest over them in the least-squares sense.
    fn redistribute(
        &self,
        b: &Matrix4x8,
        demand: &Vector4,
        base: &WeightedLeastNorm,
        mut forces: Vector8,
        give_up: bool,
    ) -> Redistribution {
        let mut free = *base.w_inv();
        let mut solve = *base;
        let mut fixed = Vector8::zeros();
        for _ in 0..MOTORS {
            // Selects rather than branches: which motors cross a limit is data, not a pattern
            // a branch predictor learns.
            let mut violated = false;
            for i in 0..MOTORS {
                let over = forces[i] > self.f_max;
                let hit = (free[i] != 0.0) & (over | (forces[i] < self.f_min));
                let bound = if over { self.f_max } else { self.f_min };
                fixed[i] = if hit { bound } else { fixed[i] };
                free[i] = if hit { 0.0 } else { free[i] };
                violated |= hit;
            }
            if !violated {
                break;
            }
            let rest = demand - b * fixed;
            if solve.set_weights(b, &free) {
                if give_up && solve.is_damped() {
                    return Redistribution {
                        forces,
                        free: Some(solve),
                        gave_up: true,
                    };
                }
                let f = solve.forces(b, &rest);
                for i in 0..MOTORS {
                    forces[i] = if free[i] > 0.0 { f[i] } else { fixed[i] };
                }
            } else {
                // No free motor left: what is fixed is all there is.
                for i in 0..MOTORS {
                    forces[i] = if free[i] > 0.0 { forces[i] } else { fixed[i] };
                }
                return Redistribution {
                    forces,
                    free: None,
                    gave_up: false,
                };
            }
        }
        Redistribution {
            forces,
            free: Some(solve),
            gave_up: false,
        }
    }

    /// The allocation of `forces` on the scaled `b` against the physical `demand`.
    fn finish(&self, b: &Matrix4x8, demand: &Vector4, forces: Vector8) -> Allocation {
        let mut saturated = false;
        let mut out = Vector8::zeros();
        for i in 0..MOTORS {
            let alive = b.column(i).iter().any(|v| *v != 0.0);
            let f = if forces[i].is_finite() {
                forces[i]
            } else {
                0.0
            };
            let lo = if alive { self.f_min } else { 0.0 };
            if alive && (f >= self.f_max - 1e-9 || f <= lo) {
                saturated = true;
            }
            out[i] = f.clamp(lo, self.f_max);
        }
        let achieved = (b * out).component_div(&self.row_scale);
        Allocation {
            forces: out,
            achieved,
            unallocated: demand - achieved,
            saturated,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::allocation::effectiveness::speed_for_force;

    fn paper() -> (Airframe, Allocator) {
        let a = Airframe::paper();
        let al = Allocator::new(&a, AntiSaturation::default());
        (a, al)
    }

    #[test]
    fn identity_weights_reproduce_the_closed_form_of_eq_54() {
        let (a, al) = paper();
        let v = Vector4::new(16.0, 0.3, -0.2, 0.02);
        let ones = Vector8::repeat(1.0);
        let p = al.pinv(&ones, &ones).unwrap();
        let f = p * v;
        let aks = a.coaxial_efficiency * a.thrust_coeff * a.shape_factor;
        let arm = aks * a.arm_length_m * std::f64::consts::FRAC_1_SQRT_2;
        for i in 0..MOTORS {
            let [sr, sp, sy] = a.sign_pattern(i);
            let w2 =
                (v[0] / aks + sr * v[1] / arm + sp * v[2] / arm + sy * v[3] / a.drag_coeff) / 8.0;
            let ours = speed_for_force(&a, f[i]).powi(2);
            assert!(
                (ours - w2).abs() < 1e-6 * w2,
                "motor {}: {ours} vs {w2}",
                i + 1
            );
        }
    }

    #[test]
    fn hover_allocation_balances_within_limits() {
        let (a, al) = paper();
        let v = Vector4::new(a.weight_n(), 0.0, 0.0, 0.0);
        let ones = Vector8::repeat(1.0);
        let out = al.allocate(&v, &ones, &ones, None);
        assert!(out.unallocated.norm() < 1e-9);
        assert!(!out.saturated);
        let per_motor = a.weight_n() / (8.0 * a.coaxial_efficiency);
        assert!(out.forces.iter().all(|f| (f - per_motor).abs() < 1e-9));
    }

    #[test]
    fn a_dead_motor_gets_nothing_and_the_others_keep_hover() {
        let (a, al) = paper();
        let mut eff = Vector8::repeat(1.0);
        eff[5] = 0.0;
        let v = Vector4::new(a.weight_n(), 0.0, 0.0, 0.0);
        let out = al.allocate(&v, &eff, &Allocator::weights_from_effectiveness(&eff), None);
        assert_eq!(out.forces[5], 0.0);
        assert!(out.unallocated.norm() < 1e-9, "{:?}", out.unallocated);
    }

    #[test]
    fn after_three_top_failures_anti_saturation_lowers_the_peak_motor() {
        // NOTES.md: after failures 6, 2, 4 the plain pseudo-inverse loads one motor to ~98 % of
        // F_max at hover (4.91 N at alpha = 1; 4.79 N here, with alpha = 0.85 and lone rotors
        // at alpha = 1), while the best bounded allocation needs 4.11 N. Eq. (53) must pull the
        // peak down from the plain answer, toward that optimum, and still give hover exactly.
        let (a, al) = paper();
        let mut eff = Vector8::repeat(1.0);
        for m in [6, 2, 4] {
            eff[m - 1] = 0.0;
        }
        let w = Allocator::weights_from_effectiveness(&eff);
        let v = Vector4::new(a.weight_n(), 0.0, 0.0, 0.0);
        let plain = al.pinv(&eff, &w).unwrap() * v;
        assert!(
            plain.max() > 0.95 * a.max_motor_force_n,
            "plain pinv {}",
            plain.max()
        );
        let out = al.allocate(&v, &eff, &w, None);
        assert!(
            out.forces.max() < plain.max() - 0.2,
            "{} vs {}",
            out.forces.max(),
            plain.max()
        );
        assert!(out.forces.max() >= 4.11 - 1e-6);
        assert!(out.unallocated.norm() < 1e-6, "{:?}", out.unallocated);
    }

    #[test]
    fn an_impossible_demand_is_reported_as_unallocated() {
        let (a, al) = paper();
        let ones = Vector8::repeat(1.0);
        let v = Vector4::new(10.0 * a.weight_n(), 0.0, 0.0, 0.0);
        let out = al.allocate(&v, &ones, &ones, None);
        assert!(out.saturated);
        assert!(out.unallocated[0] > 0.0);
        assert!(out.forces.iter().all(|f| *f <= a.max_motor_force_n));
    }

    #[test]
    fn negative_forces_are_never_commanded() {
        let (_, al) = paper();
        let ones = Vector8::repeat(1.0);
        let v = Vector4::new(2.0, 1.5, 0.0, 0.0);
        let out = al.allocate(&v, &ones, &ones, None);
        assert!(out.forces.iter().all(|f| *f >= 0.0), "{:?}", out.forces);
    }

    #[test]
    fn an_unreachable_yaw_demand_keeps_thrust_roll_pitch_and_as_much_yaw_as_fits() {
        use crate::allocation::feasibility::max_along;
        let (a, al) = paper();
        let yaw = Vector4::new(0.0, 0.0, 0.0, 1.0);
        for failed in [&[][..], &[6][..], &[6, 2][..], &[6, 2, 4][..]] {
            let mut eff = Vector8::repeat(1.0);
            for m in failed {
                eff[m - 1] = 0.0;
            }
            let w = Allocator::weights_from_effectiveness(&eff);
            let b = al.effective_b(&eff);
            let hover = Vector4::new(a.weight_n(), 0.05, -0.05, 0.0);
            // The most yaw any allocation within [0, F_max] gives at this thrust and tilt (the
            // allocator also keeps motors above idle, so it may get a little less).
            let most = max_along(&b, &hover, &yaw, a.max_motor_force_n).unwrap();
            let out = al.allocate(&(hover + yaw * 2.0 * most), &eff, &w, None);
            assert!(
                out.unallocated.fixed_rows::<3>(0).norm() < 1e-9,
                "failed {failed:?}: {:?}",
                out.unallocated
            );
            assert!(out.achieved[3] <= most * (1.0 + 1e-9));
            assert!(
                out.achieved[3] >= 0.8 * most,
                "failed {failed:?}: yaw {} of {most}",
                out.achieved[3]
            );
        }
    }

    #[test]
    fn an_out_of_reach_roll_demand_is_not_paid_for_in_thrust_first() {
        // After top-motor failures a large roll demand cannot be met at hover thrust. The
        // least-squares step must weigh the axes by their authority: before, it traded 1 N of
        // thrust (6 % of the weight) against 1 N m of roll (half the roll authority) and yaw
        // (N m, tiny) took the rest.
        let (a, al) = paper();
        for failed in [&[6][..], &[6, 2][..], &[6, 2, 4][..]] {
            let mut eff = Vector8::repeat(1.0);
            for m in failed {
                eff[m - 1] = 0.0;
            }
            let w = Allocator::weights_from_effectiveness(&eff);
            let v = Vector4::new(a.weight_n(), 1.5, 0.0, 0.0);
            let out = al.allocate(&v, &eff, &w, None);
            assert!(
                out.saturated,
                "failed {failed:?}: the demand should not fit"
            );
            let thrust = out.unallocated[0].abs() / a.weight_n();
            let roll = out.unallocated[1].abs() / a.max_roll_pitch_torque_nm;
            assert!(roll > 0.0, "failed {failed:?}: {:?}", out.unallocated);
            // Motors fixed at their limits by redistribution keep it from the exact weighted
            // optimum (equal shares); within a factor of two of it.
            assert!(
                thrust <= 2.0 * roll,
                "failed {failed:?}: thrust {thrust:.3} vs roll {roll:.3} of authority"
            );
        }
    }

    /// The four bottom motors lost: thrust near the top four's limit and a roll demand.
    fn four_bottom_lost_overloaded(a: &Airframe) -> (Vector8, Vector8, Vector4) {
        let mut eff = Vector8::repeat(1.0);
        for m in [1, 3, 5, 7] {
            eff[m - 1] = 0.0;
        }
        let w = Allocator::weights_from_effectiveness(&eff);
        // All four top motors at their limit give this much thrust (lone rotors, alpha -> 1).
        let full = 4.0 * a.max_motor_force_n;
        (eff, w, Vector4::new(1.05 * full, 0.2, -0.15, 0.0))
    }

    #[test]
    fn just_after_a_loss_roll_and_pitch_come_before_thrust() {
        let (a, al) = paper();
        let (eff, w, v) = four_bottom_lost_overloaded(&a);
        let balanced = al.allocate_prioritised(&v, &eff, &w, None, None);
        let level = al.allocate_prioritised(&v, &eff, &w, None, Some(0.0));
        // Balanced: the relative errors are traded, roll and pitch pay part.
        assert!(
            balanced.unallocated.fixed_rows::<2>(1).norm() > 1e-3,
            "{balanced:?}"
        );
        // Attitude first: roll and pitch met, the thrust short instead.
        assert!(
            level.unallocated.fixed_rows::<2>(1).norm() < 1e-6,
            "{level:?}"
        );
        assert!(level.unallocated[0] > 0.0);
        assert!(level
            .forces
            .iter()
            .all(|f| *f <= a.max_motor_force_n + 1e-12 && *f >= 0.0));
        // The thrust kept is the most at which roll and pitch still fit: 1 % more does not.
        let more = Vector4::new(level.achieved[0] + 0.01 * a.weight_n(), v[1], v[2], 0.0);
        let tried = al.allocate_prioritised(&more, &eff, &w, None, None);
        assert!(
            tried.unallocated.fixed_rows::<3>(0).norm() > 1e-6,
            "{tried:?}"
        );
    }

    #[test]
    fn a_demand_that_fits_is_allocated_the_same_whatever_the_priority() {
        let (a, al) = paper();
        let mut eff = Vector8::repeat(1.0);
        eff[5] = 0.0;
        let w = Allocator::weights_from_effectiveness(&eff);
        for v in [
            Vector4::new(a.weight_n(), 0.0, 0.0, 0.0),
            Vector4::new(1.2 * a.weight_n(), 0.3, -0.2, 0.01),
        ] {
            let balanced = al.allocate_prioritised(&v, &eff, &w, None, None);
            let level = al.allocate_prioritised(&v, &eff, &w, None, Some(0.0));
            assert!(balanced.unallocated.norm() < 1e-9);
            assert_eq!(balanced, level);
        }
    }

    #[test]
    fn attitude_first_gives_up_no_thrust_below_the_weight() {
        let (a, al) = paper();
        let (eff, w, mut v) = four_bottom_lost_overloaded(&a);
        // A roll the four top rotors can give only below the weight.
        v[1] = 0.65;
        let balanced = al.allocate_prioritised(&v, &eff, &w, None, None);
        let level = al.allocate_prioritised(&v, &eff, &w, None, Some(0.0));
        let weight = a.weight_n();
        // At the floor the redistribution still trades a little thrust for the roll.
        assert!(
            level.achieved[0] > 0.99 * weight && level.achieved[0] < weight + 1e-9,
            "thrust held at the weight: {level:?}"
        );
        assert!(level.unallocated[1] > 0.0, "the roll is short: {level:?}");
        assert!(
            level.achieved[1] > balanced.achieved[1],
            "{level:?} {balanced:?}"
        );
        // A floor above the weight (the steady demand of a vehicle the model makes too light).
        let (_, _, v0) = four_bottom_lost_overloaded(&a);
        let held = al.allocate_prioritised(&v0, &eff, &w, None, Some(1.15 * weight));
        assert!(held.achieved[0] > 0.99 * 1.15 * weight, "{held:?}");
        // A demand for less than the weight is not raised.
        let low = Vector4::new(0.5 * weight, v[1], v[2], 0.0);
        let level = al.allocate_prioritised(&low, &eff, &w, None, Some(0.0));
        assert!(level.achieved[0] <= 0.5 * weight + 1e-9, "{level:?}");
    }

    #[test]
    fn roll_and_pitch_beyond_every_thrust_are_served_as_well_as_the_limits_allow() {
        let (a, al) = paper();
        let (eff, w, mut v) = four_bottom_lost_overloaded(&a);
        v[1] = 50.0 * a.max_roll_pitch_torque_nm;
        let balanced = al.allocate_prioritised(&v, &eff, &w, None, None);
        let level = al.allocate_prioritised(&v, &eff, &w, None, Some(0.0));
        let rp = |x: &Allocation| x.unallocated.fixed_rows::<2>(1).norm();
        assert!(rp(&level) <= rp(&balanced) + 1e-12);
        assert!(level.forces.iter().all(|f| f.is_finite()));
    }
}
