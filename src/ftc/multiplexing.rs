//! Multiplexing, offline control mixing (Section 6.2, the paper's ref. \[31\]): for every set of
//! complete failures a law is prepared in advance (an allocation matrix and a gain set), and
//! the FDI decision selects it.
//!
//! The "offline" design here computes, for each of the 162 sets of one to four failed motors
//! (and the fault-free set), the weighted pseudo-inverse of `B L` (exact at every `u`, where
//! the paper's hover factors are exact only at hover) and the least largest motor force that
//! still hovers. A set whose hover needs more than `F_max` is the paper's "no solution".
//! The paper's per-configuration gains are not given; the rule here: the switching gains grow
//! with the load the set puts on its busiest motor, `K_set = K (peak(set) / peak(none))^2`
//! (capped at 3), with the boundary layer grown alike (as STSMC does, for the same reason).
//! Partial faults are outside the paper's table ("hundreds" of configurations): a motor counts
//! as failed here only when the FDI declares it failed.

use super::health::{hover_peak_and_rank, HealthAssessor, HealthStatus};
use super::recovery::{braking_m_s2, RecoveryWindow};
use super::{limit_demand, FtcStep, FtcStrategy, StrategyKind};
use crate::allocation::{Allocator, AntiSaturation, Matrix8x4, PreparedSolve, Vector4, Vector8};
use crate::control::{CoreOutput, SmcGains};
use crate::fdi::FdiStatus;
use octoftc_hal::{Airframe, MOTORS};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MultiplexingConfig {
    /// Largest factor the rule may scale a gain set's switching gains by.
    pub max_gain_scale: f64,
    /// Exponent n of the load ratio in the gain rule, `K_set = K (peak(set)/peak(none))^n`.
    /// 2: a sweep of n = 1, 2, 3 over seeds 1-10 of both scenarios with the paper's failures
    /// left transients of up to 0.39 m with n = 1 and about 0.12 m with 2 or 3; 2 is the
    /// smaller gain that does it.
    pub gain_exponent: f64,
    /// Grow the boundary layer with the gain (as STSMC).
    pub boundary_scaling: bool,
}

impl Default for MultiplexingConfig {
    fn default() -> Self {
        Self {
            max_gain_scale: 3.0,
            gain_exponent: 2.0,
            boundary_scaling: true,
        }
    }
}

/// The law prepared for one failure set.
#[derive(Debug, Clone, PartialEq)]
pub struct MixingLaw {
    /// Bit i set: motor i+1 failed.
    pub mask: u8,
    /// `F = P u` for this set (W = I on the healthy motors).
    pub pinv: Option<Matrix8x4>,
    /// The same law as a prepared solve for the allocator.
    pub solve: Option<PreparedSolve>,
    /// Least largest motor force that still hovers, N.
    pub hover_peak_force_n: Option<f64>,
    /// Hover is possible within the motor limits (the paper's tables list a solution).
    pub hover_feasible: bool,
    /// Independent axes the remaining motors give (4 = full authority).
    pub rank: usize,
    /// Hover feasible and all four axes independent.
    pub controllable: bool,
    /// Factor on the switching gains (and boundary layers).
    pub gain_scale: f64,
}

impl MixingLaw {
    /// Hover reallocation factors `c_i = F'_i / F_i` of this law (the form of Tables 2-4).
    pub fn hover_factors(&self, airframe: &Airframe) -> Option<[f64; MOTORS]> {
        let p = self.pinv?;
        let nominal =
            airframe.weight_n() / (8.0 * airframe.coaxial_efficiency * airframe.shape_factor);
        let f = p * Vector4::new(airframe.weight_n(), 0.0, 0.0, 0.0);
        Some(std::array::from_fn(|i| f[i] / nominal))
    }
}

/// Every prepared law, keyed by failure mask.
#[derive(Debug, Clone)]
pub struct MultiplexingTable {
    laws: HashMap<u8, MixingLaw>,
}

/// Failure mask of a list of motor numbers (1..=8).
pub fn mask_of(motors: &[usize]) -> u8 {
    motors
        .iter()
        .filter(|m| (1..=MOTORS).contains(m))
        .fold(0, |m, i| m | 1 << (i - 1))
}

impl MultiplexingTable {
    /// Prepares the laws of every set of at most four failures.
    pub fn build(airframe: &Airframe, allocator: &Allocator, max_gain_scale: f64) -> Self {
        Self::build_with(
            airframe,
            allocator,
            max_gain_scale,
            MultiplexingConfig::default().gain_exponent,
        )
    }

    /// As [`MultiplexingTable::build`], with the gain rule's exponent.
    pub fn build_with(
        airframe: &Airframe,
        allocator: &Allocator,
        max_gain_scale: f64,
        gain_exponent: f64,
    ) -> Self {
        let mut laws = HashMap::new();
        let mut nominal_peak = None;
        for mask in 0u16..256 {
            let mask = mask as u8;
            if mask.count_ones() > 4 {
                continue;
            }
            let eff = Vector8::from_fn(|i, _| if mask & (1 << i) != 0 { 0.0 } else { 1.0 });
            let w_inv = Allocator::weights_from_effectiveness(&eff);
            let pinv = allocator.pinv(&eff, &w_inv);
            let solve = allocator.prepare(&eff, &w_inv);
            let b = allocator.effective_b(&eff);
            let (peak, rank) = hover_peak_and_rank(&b, airframe.weight_n());
            if mask == 0 {
                nominal_peak = peak;
            }
            let hover_feasible =
                peak.is_some_and(|p| p <= airframe.max_motor_force_n * (1.0 + 1e-9));
            let gain_scale = match (peak, nominal_peak) {
                (Some(p), Some(n)) if n > 0.0 => {
                    (p / n).powf(gain_exponent).clamp(1.0, max_gain_scale)
                }
                _ => max_gain_scale,
            };
            laws.insert(
                mask,
                MixingLaw {
                    mask,
                    pinv,
                    solve,
                    hover_peak_force_n: peak,
                    hover_feasible,
                    rank,
                    controllable: hover_feasible && rank == 4,
                    gain_scale,
                },
            );
        }
        Self { laws }
    }

    /// The law of a failure set, `None` beyond four failures.
    pub fn law(&self, mask: u8) -> Option<&MixingLaw> {
        self.laws.get(&mask)
    }

    /// Number of prepared failure sets, the fault-free one excluded.
    pub fn failure_sets(&self) -> usize {
        self.laws.len() - 1
    }
}

#[derive(Debug, Clone)]
pub struct Multiplexing {
    airframe: Airframe,
    base: [SmcGains; 4],
    config: MultiplexingConfig,
    allocator: Allocator,
    table: MultiplexingTable,
    assessor: HealthAssessor,
    health: HealthStatus,
    mask: u8,
    revision: Option<u32>,
    /// When roll and pitch come before thrust (after the failure set grew).
    recovery: RecoveryWindow,
    effectiveness: Vector8,
    w_inv: Vector8,
    k_sw: [f64; 4],
    eps: [f64; 4],
}

impl Multiplexing {
    pub fn new(
        airframe: &Airframe,
        gains: &[SmcGains; 4],
        anti: AntiSaturation,
        config: MultiplexingConfig,
    ) -> Self {
        let allocator = Allocator::new(airframe, anti);
        let table = MultiplexingTable::build_with(
            airframe,
            &allocator,
            config.max_gain_scale,
            config.gain_exponent,
        );
        let assessor = HealthAssessor::new(airframe, allocator.clone());
        let health = assessor.assess(&Vector8::repeat(1.0));
        let mut s = Self {
            airframe: airframe.clone(),
            base: *gains,
            config,
            allocator,
            table,
            assessor,
            health,
            mask: 0,
            revision: None,
            recovery: RecoveryWindow::new(anti.recovery_s, anti.recovery_height_m),
            effectiveness: Vector8::repeat(1.0),
            w_inv: Vector8::repeat(1.0),
            k_sw: gains.map(|g| g.switching),
            eps: gains.map(|g| g.epsilon),
        };
        s.switch_to(0);
        s
    }

    pub fn table(&self) -> &MultiplexingTable {
        &self.table
    }

    /// The failure set whose law is active.
    pub fn active_mask(&self) -> u8 {
        self.mask
    }

    pub fn switching_gains(&self) -> [f64; 4] {
        self.k_sw
    }

    fn switch_to(&mut self, mask: u8) {
        self.mask = mask;
        self.effectiveness = Vector8::from_fn(|i, _| if mask & (1 << i) != 0 { 0.0 } else { 1.0 });
        self.w_inv = Allocator::weights_from_effectiveness(&self.effectiveness);
        let scale = self
            .table
            .law(mask)
            .map_or(self.config.max_gain_scale, |l| l.gain_scale);
        for i in 0..4 {
            self.k_sw[i] = self.base[i].switching * scale;
            self.eps[i] = self.base[i].epsilon
                * if self.config.boundary_scaling {
                    scale
                } else {
                    1.0
                };
        }
        self.health = self.assessor.assess(&self.effectiveness);
    }
}

impl FtcStrategy for Multiplexing {
    fn kind(&self) -> StrategyKind {
        StrategyKind::Multiplexing
    }

    fn step(&mut self, core: &CoreOutput, fdi: &FdiStatus, dt: f64) -> FtcStep {
        if self.revision != Some(fdi.revision) {
            self.revision = Some(fdi.revision);
            let failed: Vec<usize> = (0..MOTORS)
                .filter(|&i| fdi.failed[i])
                .map(|i| i + 1)
                .collect();
            let mask = mask_of(&failed);
            if mask != self.mask {
                let grew = mask & !self.mask != 0;
                self.switch_to(mask);
                let braking = braking_m_s2(&self.airframe, &self.health);
                if grew {
                    self.recovery.on_loss(braking);
                } else {
                    self.recovery.set_braking(braking);
                }
            }
        }
        let u = core.law(&core.inv_g(), &self.k_sw, &self.eps);
        let demand = limit_demand(&self.airframe, u);
        let fast = self.table.law(self.mask).and_then(|l| l.solve.as_ref());
        let thrust_floor = self.recovery.step(&core.surface[0], demand[0], dt);
        let allocation = self.allocator.allocate_prioritised(
            &demand,
            &self.effectiveness,
            &self.w_inv,
            fast,
            thrust_floor,
        );
        FtcStep { demand, allocation }
    }

    fn health(&self) -> Option<&HealthStatus> {
        Some(&self.health)
    }

    fn reset(&mut self) {
        self.revision = None;
        self.recovery.reset();
        self.switch_to(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::fixtures::{hover_core, paper_gains};
    use serde::Deserialize;

    #[derive(Deserialize)]
    struct Reallocation {
        sign_pattern: HashMap<String, [f64; 8]>,
        factors: HashMap<String, Option<[f64; 8]>>,
    }

    fn reference() -> Reallocation {
        serde_json::from_str(include_str!("../../reference/hover-reallocation.json")).unwrap()
    }

    fn motors(key: &str) -> Vec<usize> {
        key.split(',').map(|m| m.trim().parse().unwrap()).collect()
    }

    fn table() -> (Airframe, MultiplexingTable) {
        let a = Airframe::paper();
        let al = Allocator::new(&a, Default::default());
        let t = MultiplexingTable::build(&a, &al, 3.0);
        (a, t)
    }

    #[test]
    fn the_table_covers_all_162_failure_sets_of_at_most_four_motors() {
        let (_, t) = table();
        assert_eq!(t.failure_sets(), 162);
        assert!(t.law(mask_of(&[1, 2, 3, 4, 5])).is_none());
    }

    #[test]
    fn the_airframe_sign_pattern_is_the_papers() {
        let a = Airframe::paper();
        let r = reference();
        for i in 0..MOTORS {
            let [roll, pitch, yaw] = a.sign_pattern(i);
            assert_eq!(roll, r.sign_pattern["roll"][i]);
            assert_eq!(pitch, r.sign_pattern["pitch"][i]);
            assert_eq!(yaw, r.sign_pattern["yaw"][i]);
        }
    }

    /// Table 1 (sign of the additive fault when motor i fails) is the negative of eq. (3).
    #[test]
    fn losing_a_motor_at_hover_disturbs_each_axis_against_its_sign() {
        let a = Airframe::paper();
        let al = Allocator::new(&a, Default::default());
        let ones = Vector8::repeat(1.0);
        let hover = al.pinv(&ones, &ones).unwrap() * Vector4::new(a.weight_n(), 0.0, 0.0, 0.0);
        for i in 0..MOTORS {
            let mut eff = ones;
            eff[i] = 0.0;
            let fault = al.effective_b(&eff) * hover - al.b() * hover;
            let signs = a.sign_pattern(i);
            assert!(fault[0] < 0.0);
            for axis in 0..3 {
                assert_eq!(
                    fault[axis + 1].signum(),
                    -signs[axis],
                    "motor {} axis {axis}",
                    i + 1
                );
            }
        }
    }

    #[test]
    fn the_papers_hover_factors_balance_on_our_airframe() {
        let a = Airframe::paper();
        let b = crate::allocation::effectiveness_matrix(&a);
        for (key, f) in reference().factors {
            let Some(f) = f else { continue };
            let nominal = a.weight_n() / (8.0 * a.coaxial_efficiency);
            let forces = Vector8::from_fn(|i, _| f[i] * nominal);
            let v = b * forces;
            assert!((v[0] - a.weight_n()).abs() < 1e-9, "{key}: thrust {}", v[0]);
            assert!(v.fixed_rows::<3>(1).norm() < 1e-9, "{key}: torques {:?}", v);
            for m in motors(&key) {
                assert_eq!(f[m - 1], 0.0, "{key}: failed motor {m} must give nothing");
            }
        }
    }

    /// Table 4: with four failures the remaining four motors have one hover solution, so our
    /// offline law must give exactly the paper's factors. Five of its seven sets leave two axes
    /// tied together (rank 3: e.g. 1, 3, 6, 8 have equal pitch and yaw signs); only the all-top
    /// and all-bottom sets keep full authority.
    #[test]
    fn four_failure_laws_reproduce_table_4() {
        let (_, t) = table();
        let mut a1 = Airframe::paper();
        a1.coaxial_efficiency = 1.0;
        let al = Allocator::new(&a1, Default::default());
        let t1 = MultiplexingTable::build(&a1, &al, 3.0);
        for (key, f) in reference().factors {
            let set = motors(&key);
            if set.len() != 4 {
                continue;
            }
            let law = t1.law(mask_of(&set)).unwrap();
            let ours = law.hover_factors(&a1).unwrap();
            let paper = f.unwrap();
            for i in 0..MOTORS {
                assert!(
                    (ours[i] - paper[i]).abs() < 1e-6,
                    "{key}: {ours:?} vs {paper:?}"
                );
            }
            let law = t.law(mask_of(&set)).unwrap();
            assert!(law.hover_feasible, "{key}");
            let full = key == "1,3,5,7" || key == "2,4,6,8";
            assert_eq!(law.rank == 4, full, "{key}: rank {}", law.rank);
            assert_eq!(law.controllable, full, "{key}");
        }
    }

    /// Tables 2-3: the sets the paper found no solution for are the ones whose hover needs more
    /// than F_max on some motor, and every set it solved is solvable (alpha = 1, the paper's
    /// static reallocation in thrust units).
    #[test]
    fn no_solution_sets_of_tables_2_and_3_are_exactly_the_infeasible_ones() {
        let mut a1 = Airframe::paper();
        a1.coaxial_efficiency = 1.0;
        let al = Allocator::new(&a1, Default::default());
        let t = MultiplexingTable::build(&a1, &al, 3.0);
        for (key, f) in reference().factors {
            let law = t.law(mask_of(&motors(&key))).unwrap();
            assert_eq!(
                law.hover_feasible,
                f.is_some(),
                "{key}: peak {:?}",
                law.hover_peak_force_n
            );
        }
    }

    #[test]
    fn one_failure_law_matches_the_paper_where_both_are_minimum_norm() {
        // Table 2, motors 1 & 6: 4/3 on the six others is also the W = I pseudo-inverse
        // (in the paper's thrust units, i.e. without the coaxial loss).
        let mut a = Airframe::paper();
        a.coaxial_efficiency = 1.0;
        let t = MultiplexingTable::build(&a, &Allocator::new(&a, Default::default()), 3.0);
        let ours = t.law(mask_of(&[1, 6])).unwrap().hover_factors(&a).unwrap();
        for i in [1, 2, 3, 4, 6, 7] {
            assert!((ours[i] - 4.0 / 3.0).abs() < 1e-9, "{ours:?}");
        }
    }

    #[test]
    fn selecting_a_law_follows_the_fdi_failure_set() {
        let a = Airframe::paper();
        let gains = paper_gains();
        let mut m = Multiplexing::new(&a, &gains, Default::default(), Default::default());
        let mut fdi = FdiStatus::default();
        fdi.failed[5] = true;
        fdi.effectiveness[5] = 0.0;
        fdi.revision = 1;
        let core = hover_core(&a);
        let out = m.step(&core, &fdi, 0.004);
        assert_eq!(m.active_mask(), mask_of(&[6]));
        assert_eq!(out.allocation.forces[5], 0.0);
        assert!(m.switching_gains()[0] > 6.0);
    }
}
