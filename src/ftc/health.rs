//! Health of the vehicle as the FTC sees it, and the policy that turns it into a decision.
//! The detector (FDI) says which motors are lost; this says what the remaining motors can still
//! do: whether hover is possible within the motor limits at all (the paper's "no solution"
//! sets), the margin left at hover, and the remaining authority on each axis.

use std::collections::HashMap;
use std::sync::{Mutex, OnceLock};

use crate::allocation::feasibility::{max_along, min_max_force, rank};
use crate::allocation::{Allocator, Matrix4x8, Vector4, Vector8, DEAD_EFFECTIVENESS};
use octoftc_hal::{Airframe, MOTORS};
use serde::Serialize;

/// What the remaining motors can do.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HealthStatus {
    /// Motors considered failed (1..=8 are indices 0..=7).
    pub failed: [bool; MOTORS],
    /// Effectiveness the strategy works with.
    pub effectiveness: [f64; MOTORS],
    /// Motors still running.
    pub healthy_motors: usize,
    /// Hover is possible within the motor limits (else: the paper's "no solution").
    pub hover_feasible: bool,
    /// Independent axes left (4: roll, pitch, yaw and thrust each controllable on its own).
    pub rank: usize,
    /// Hover feasible with all four axes independent.
    pub controllable: bool,
    /// Least largest motor force that still hovers, N (None: impossible at any force).
    pub hover_peak_force_n: Option<f64>,
    /// `F_max / hover_peak_force`: above 1, that much headroom is left at hover.
    pub hover_margin: f64,
    /// Remaining authority at hover, as a fraction of the healthy frame's: extra thrust, roll,
    /// pitch, yaw torque (the weaker direction of each). 0 where hover itself is impossible.
    pub authority: [f64; 4],
    /// The same in physical units: extra thrust, N, and roll, pitch, yaw torque, N m.
    pub authority_nm: [f64; 4],
    /// The roll or pitch torque the vehicle's own centre-of-gravity tolerance can ask for
    /// (`weight x Airframe::cg_tolerance_m`), N m.
    pub trim_torque_nm: f64,
}

/// What to do about the health (a pure policy, apart from the detector).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum HealthDecision {
    /// Enough margin: continue the mission.
    Continue,
    /// Hover holds but with little margin, or two axes are tied together: land now.
    Land,
    /// Hover is impossible within limits: no control law can hold this set.
    Uncontrollable,
}

/// Thresholds of the policy.
pub const LAND_BELOW_HOVER_MARGIN: f64 = 1.1;
pub const LAND_BELOW_AUTHORITY: f64 = 0.05;
/// The roll and pitch authority left must be at least this many times the torque of the
/// centre-of-gravity tolerance: the motors must hold the vehicle's own trim and still have as
/// much again to move it and meet gusts. On this airframe it lands the six pairs that lose two
/// motors of one spin direction on adjacent arms and different levels (8 % of the roll or pitch
/// authority left, 0.21 N m against a trim of up to 0.16 N m): with the decision 50 ms after
/// each such pair stopped, 12 of 60 realistic-world flights (the six pairs, seeds 3001-3010)
/// drifted off their position, most of them turning through 180 deg of heading.
pub const LAND_BELOW_TRIM_MULTIPLE: f64 = 2.0;

impl HealthStatus {
    pub fn decision(&self) -> HealthDecision {
        if !self.hover_feasible {
            HealthDecision::Uncontrollable
        } else if self.rank < 4
            || self.hover_margin < LAND_BELOW_HOVER_MARGIN
            || self.authority.iter().any(|a| *a < LAND_BELOW_AUTHORITY)
            || self.authority_nm[1].min(self.authority_nm[2])
                < LAND_BELOW_TRIM_MULTIPLE * self.trim_torque_nm
        {
            HealthDecision::Land
        } else {
            HealthDecision::Continue
        }
    }

    /// The smallest remaining authority over the four axes, 0..1.
    pub fn min_authority(&self) -> f64 {
        self.authority.iter().copied().fold(1.0, f64::min)
    }
}

/// Computes [`HealthStatus`] for an effectiveness vector (exact LPs; call on FDI decisions,
/// not per step).
#[derive(Debug, Clone)]
pub struct HealthAssessor {
    allocator: Allocator,
    weight: f64,
    f_max: f64,
    nominal: [f64; 4],
    trim_torque: f64,
}

impl HealthAssessor {
    pub fn new(airframe: &Airframe, allocator: Allocator) -> Self {
        let mut s = Self {
            allocator,
            weight: airframe.weight_n(),
            f_max: airframe.max_motor_force_n,
            nominal: [1.0; 4],
            trim_torque: airframe.weight_n() * airframe.cg_tolerance_m,
        };
        s.nominal = s.raw_authority(&Vector8::repeat(1.0));
        s
    }

    /// The healthy frame's authority at hover: extra thrust (N) and the roll, pitch and yaw
    /// torques (N m, the weaker direction of each) the motors can add within their limits.
    pub fn nominal_authority(&self) -> [f64; 4] {
        self.nominal
    }

    fn raw_authority(&self, eff: &Vector8) -> [f64; 4] {
        let b = self.allocator.effective_b(eff);
        let key = lp_key(&b, &[self.weight, self.f_max]);
        memoized(&RAW_AUTHORITY, key, || self.raw_authority_of(&b))
    }

    fn raw_authority_of(&self, b: &Matrix4x8) -> [f64; 4] {
        let hover = Vector4::new(self.weight, 0.0, 0.0, 0.0);
        let mut out = [0.0; 4];
        for (axis, o) in out.iter_mut().enumerate() {
            let mut dir = Vector4::zeros();
            dir[axis] = 1.0;
            let up = max_along(b, &hover, &dir, self.f_max)
                .unwrap_or(0.0)
                .max(0.0);
            *o = if axis == 0 {
                up
            } else {
                let down = max_along(b, &hover, &(-dir), self.f_max)
                    .unwrap_or(0.0)
                    .max(0.0);
                up.min(down)
            };
        }
        out
    }

    /// The vehicle's weight, N.
    pub fn weight_n(&self) -> f64 {
        self.weight
    }

    pub fn assess(&self, effectiveness: &Vector8) -> HealthStatus {
        let b = self.allocator.effective_b(effectiveness);
        let (peak, rank) = hover_peak_and_rank(&b, self.weight);
        let hover_feasible = peak.is_some_and(|p| p <= self.f_max * (1.0 + 1e-9));
        let raw = if hover_feasible {
            self.raw_authority(effectiveness)
        } else {
            [0.0; 4]
        };
        let failed: [bool; MOTORS] = std::array::from_fn(|i| effectiveness[i] < DEAD_EFFECTIVENESS);
        HealthStatus {
            failed,
            effectiveness: std::array::from_fn(|i| effectiveness[i]),
            healthy_motors: failed.iter().filter(|f| !**f).count(),
            hover_feasible,
            rank,
            controllable: hover_feasible && rank == 4,
            hover_peak_force_n: peak,
            hover_margin: peak.map_or(0.0, |p| {
                if p > 0.0 {
                    self.f_max / p
                } else {
                    f64::INFINITY
                }
            }),
            authority: std::array::from_fn(|i| {
                if self.nominal[i] > 0.0 {
                    (raw[i] / self.nominal[i]).clamp(0.0, 1.0)
                } else {
                    0.0
                }
            }),
            authority_nm: raw,
            trim_torque_nm: self.trim_torque,
        }
    }
}

/// The linear programs of an assessment depend only on the effective matrix and the numbers
/// beside it, and every flight of a campaign asks the same few failure sets of the same
/// airframe: their results are kept for the process (exact bits as keys, so a hit returns
/// exactly what the computation would).
type Memo<T> = OnceLock<Mutex<HashMap<Vec<u64>, T>>>;
static PEAK_AND_RANK: Memo<(Option<f64>, usize)> = OnceLock::new();
static RAW_AUTHORITY: Memo<[f64; 4]> = OnceLock::new();

/// `min_max_force` of a hover at `weight_n` and the `rank` of the effective matrix `b`.
pub(crate) fn hover_peak_and_rank(b: &Matrix4x8, weight_n: f64) -> (Option<f64>, usize) {
    memoized(&PEAK_AND_RANK, lp_key(b, &[weight_n]), || {
        let hover = Vector4::new(weight_n, 0.0, 0.0, 0.0);
        (min_max_force(b, &hover), rank(b))
    })
}

fn lp_key(b: &Matrix4x8, scalars: &[f64]) -> Vec<u64> {
    b.iter().chain(scalars).map(|x| x.to_bits()).collect()
}

fn memoized<T: Copy>(memo: &'static Memo<T>, key: Vec<u64>, compute: impl FnOnce() -> T) -> T {
    let map = memo.get_or_init(Default::default);
    if let Some(v) = map.lock().unwrap_or_else(|e| e.into_inner()).get(&key) {
        return *v;
    }
    let v = compute();
    map.lock().unwrap_or_else(|e| e.into_inner()).insert(key, v);
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assessor() -> HealthAssessor {
        let a = Airframe::paper();
        HealthAssessor::new(&a, Allocator::new(&a, Default::default()))
    }

    fn without(failed: &[usize]) -> Vector8 {
        let mut e = Vector8::repeat(1.0);
        for m in failed {
            e[m - 1] = 0.0;
        }
        e
    }

    #[test]
    fn healthy_frame_has_full_authority_and_continues() {
        let h = assessor().assess(&Vector8::repeat(1.0));
        assert!(h.controllable);
        assert!(
            h.authority.iter().all(|a| (a - 1.0).abs() < 1e-9),
            "{:?}",
            h.authority
        );
        assert_eq!(h.decision(), HealthDecision::Continue);
    }

    #[test]
    fn each_top_failure_takes_authority_away() {
        let a = assessor();
        let seq = [6, 2, 4, 8];
        for n in 1..=4 {
            let h = a.assess(&without(&seq[..n]));
            assert!(h.controllable, "{n} failures");
            assert_eq!(h.healthy_motors, 8 - n);
            assert!(
                h.min_authority() < 0.9 && h.min_authority() > 0.0,
                "{n}: {:?}",
                h.authority
            );
            assert!(h.hover_margin > 1.0);
        }
    }

    #[test]
    fn two_motors_of_one_spin_on_adjacent_arms_and_levels_land_for_want_of_trim_authority() {
        // Motors 1 (bottom, Ccw) and 4 (top, Ccw) of the front-right and rear-right arms:
        // hover holds with margin 1.17 and 8 % of the roll authority, 0.21 N m, against the
        // 1.6 kg x 9.81 x 0.01 m = 0.157 N m a centre of gravity 1 cm off asks for.
        let a = assessor();
        for set in [[1, 4], [2, 3], [4, 5], [3, 6], [2, 7], [1, 8]] {
            let h = a.assess(&without(&set));
            assert!(h.hover_feasible && h.rank == 4, "{set:?}");
            let weakest = h.authority_nm[1].min(h.authority_nm[2]);
            assert!(weakest < 2.0 * h.trim_torque_nm, "{set:?}: {weakest}");
            assert!((h.trim_torque_nm - 1.6 * 9.81 * 0.01).abs() < 1e-12);
            assert_eq!(h.decision(), HealthDecision::Land, "{set:?}");
        }
        // The same spins on opposite arms keep most of their roll and pitch: continue.
        for set in [[1, 5], [2, 6], [3, 7], [4, 8]] {
            let h = a.assess(&without(&set));
            assert!(h.authority_nm[1].min(h.authority_nm[2]) > 4.0 * h.trim_torque_nm);
            assert_eq!(h.decision(), HealthDecision::Continue, "{set:?}");
        }
    }

    #[test]
    fn a_set_that_ties_two_axes_together_says_land() {
        let h = assessor().assess(&without(&[2, 4, 5, 7]));
        assert!(h.hover_feasible && h.rank == 3 && !h.controllable);
        assert_eq!(h.decision(), HealthDecision::Land);
    }

    #[test]
    fn a_no_solution_set_is_reported_uncontrollable_not_flown_silently() {
        // Motors 1, 2, 3: the paper marks it "no solution" (Table 3).
        let h = assessor().assess(&without(&[1, 2, 3]));
        assert!(!h.controllable && !h.hover_feasible);
        assert_eq!(h.decision(), HealthDecision::Uncontrollable);
        assert_eq!(h.authority, [0.0; 4]);
    }
}
