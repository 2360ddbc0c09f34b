//! STSMC, the paper's self-tuning sliding-mode control (Section 6.1, eq. 43-44).
//!
//! On each FDI decision the switching gains become `K_i^f = K_i + g_i sum_j (1 - l_j)
//! Delta u^max_ij` over the faulty motors j, with eq. (44)'s
//! `Delta u^max_j = [F_max alpha S, F_max alpha S d sqrt2/2 (twice), tau_max_j]`.
//! The paper adds the force to the gain directly; its own Lyapunov proof (eq. 46-51) needs the
//! `g_i`-scaled sum, which is also the dimensionally consistent one, so that is built here
//! (NOTES.md). The allocator is reweighted from the FDI (`W^-1 = l_i`, dead columns dropped).
//!
//! With `boundary_scaling` (default), the boundary layer grows with the gain,
//! `eps_i^f = eps K_i^f / K_i`: the larger gain then raises the corrective authority outside
//! the layer without raising the loop gain `K/eps` inside it, which the motors' 30 ms lag could
//! not follow (a roll gain of 5 + 4 x 16.5 over eps = 0.15 is a 470 1/s loop).

use super::health::{HealthAssessor, HealthStatus};
use super::recovery::{braking_m_s2, RecoveryWindow};
use super::{limit_demand, FtcStep, FtcStrategy, StrategyKind};
use crate::allocation::{Allocator, AntiSaturation, Vector8};
use crate::control::{CoreOutput, SmcGains};
use crate::fdi::FdiStatus;
use octoftc_hal::{Airframe, MOTORS};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StsmcConfig {
    /// Grow the boundary layer with the gain (see the module doc).
    pub boundary_scaling: bool,
}

impl Default for StsmcConfig {
    fn default() -> Self {
        Self {
            boundary_scaling: true,
        }
    }
}

#[derive(Debug, Clone)]
pub struct Stsmc {
    airframe: Airframe,
    base: [SmcGains; 4],
    /// `g_i Delta u^max_i` of one completely lost motor, per axis.
    delta: [f64; 4],
    config: StsmcConfig,
    allocator: Allocator,
    assessor: HealthAssessor,
    health: HealthStatus,
    revision: Option<u32>,
    effectiveness: Vector8,
    w_inv: Vector8,
    /// When roll and pitch come before thrust (after a newly declared loss).
    recovery: RecoveryWindow,
    k_sw: [f64; 4],
    eps: [f64; 4],
}

impl Stsmc {
    pub fn new(
        airframe: &Airframe,
        gains: &[SmcGains; 4],
        anti: AntiSaturation,
        config: StsmcConfig,
    ) -> Self {
        let allocator = Allocator::new(airframe, anti);
        let recovery = RecoveryWindow::new(anti.recovery_s, anti.recovery_height_m);
        let assessor = HealthAssessor::new(airframe, allocator.clone());
        let health = assessor.assess(&Vector8::repeat(1.0));
        let a = airframe;
        let f = a.max_motor_force_n * a.coaxial_efficiency * a.shape_factor;
        let arm = a.arm_length_m * std::f64::consts::FRAC_1_SQRT_2;
        let tau_max = a.drag_coeff / a.thrust_coeff * a.max_motor_force_n;
        let [ixx, iyy, izz] = a.inertia_kg_m2;
        // g_i at level attitude: 1/m, 1/Ixx, 1/Iyy, 1/Izz.
        let delta = [f / a.mass_kg, f * arm / ixx, f * arm / iyy, tau_max / izz];
        let mut s = Self {
            airframe: a.clone(),
            base: *gains,
            delta,
            config,
            allocator,
            assessor,
            health,
            revision: None,
            effectiveness: Vector8::repeat(1.0),
            w_inv: Vector8::repeat(1.0),
            recovery,
            k_sw: gains.map(|g| g.switching),
            eps: gains.map(|g| g.epsilon),
        };
        s.retune(&FdiStatus::default());
        s
    }

    /// Current switching gains `K_i^f`.
    pub fn switching_gains(&self) -> [f64; 4] {
        self.k_sw
    }

    fn retune(&mut self, fdi: &FdiStatus) {
        let effectiveness = Vector8::from_fn(|i, _| fdi.effectiveness[i]);
        let lost = effectiveness
            .iter()
            .zip(self.effectiveness.iter())
            .any(|(new, old)| new < old);
        self.effectiveness = effectiveness;
        self.w_inv = Allocator::weights_from_effectiveness(&self.effectiveness);
        let loss: f64 = (0..MOTORS)
            .map(|i| 1.0 - fdi.effectiveness[i].clamp(0.0, 1.0))
            .sum();
        for i in 0..4 {
            let k0 = self.base[i].switching;
            self.k_sw[i] = k0 + self.delta[i] * loss;
            self.eps[i] = if self.config.boundary_scaling && k0 > 0.0 {
                self.base[i].epsilon * self.k_sw[i] / k0
            } else {
                self.base[i].epsilon
            };
        }
        self.health = self.assessor.assess(&self.effectiveness);
        let braking = braking_m_s2(&self.airframe, &self.health);
        if lost {
            self.recovery.on_loss(braking);
        } else {
            self.recovery.set_braking(braking);
        }
        self.revision = Some(fdi.revision);
    }
}

impl FtcStrategy for Stsmc {
    fn kind(&self) -> StrategyKind {
        StrategyKind::Stsmc
    }

    fn step(&mut self, core: &CoreOutput, fdi: &FdiStatus, dt: f64) -> FtcStep {
        if self.revision != Some(fdi.revision) {
            self.retune(fdi);
        }
        let u = core.law(&core.inv_g(), &self.k_sw, &self.eps);
        let demand = limit_demand(&self.airframe, u);
        let thrust_floor = self.recovery.step(&core.surface[0], demand[0], dt);
        let allocation = self.allocator.allocate_prioritised(
            &demand,
            &self.effectiveness,
            &self.w_inv,
            None,
            thrust_floor,
        );
        FtcStep { demand, allocation }
    }

    fn health(&self) -> Option<&HealthStatus> {
        Some(&self.health)
    }

    fn reset(&mut self) {
        self.retune(&FdiStatus::default());
        self.recovery.reset();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::fixtures::{hover_core, paper_gains};

    #[test]
    fn gains_grow_by_g_scaled_eq_44_per_lost_motor() {
        let a = Airframe::paper();
        let mut s = Stsmc::new(&a, &paper_gains(), Default::default(), Default::default());
        assert_eq!(s.switching_gains(), [6.0, 5.0, 5.0, 6.0]);
        let mut fdi = FdiStatus::default();
        fdi.effectiveness[5] = 0.0;
        fdi.failed[5] = true;
        fdi.revision = 1;
        s.retune(&fdi);
        let k = s.switching_gains();
        // z: g_1 F_max alpha S = 5 * 0.85 / 1.6
        assert!((k[0] - (6.0 + 5.0 * 0.85 / 1.6)).abs() < 1e-12, "{k:?}");
        let roll = 5.0 * 0.85 * 0.23 * std::f64::consts::FRAC_1_SQRT_2 / 0.042;
        assert!((k[1] - (5.0 + roll)).abs() < 1e-12);
        assert!(s.health().unwrap().failed[5]);
    }

    #[test]
    fn a_detected_failure_takes_the_motor_out_of_the_allocation() {
        let a = Airframe::paper();
        let mut s = Stsmc::new(&a, &paper_gains(), Default::default(), Default::default());
        let mut fdi = FdiStatus::default();
        fdi.effectiveness[1] = 0.0;
        fdi.failed[1] = true;
        fdi.revision = 1;
        let core = hover_core(&a);
        let out = s.step(&core, &fdi, 0.004);
        assert_eq!(out.allocation.forces[1], 0.0);
        assert!((out.allocation.achieved[0] - a.weight_n()).abs() < 1e-9);
    }

    /// STSMC told the four bottom motors are lost, and a core asking more thrust than the four
    /// top motors give, and a roll torque.
    fn bottom_level_lost_asked_beyond_the_top(
        a: &Airframe,
        anti: AntiSaturation,
    ) -> (Stsmc, FdiStatus, CoreOutput) {
        let s = Stsmc::new(a, &paper_gains(), anti, Default::default());
        let mut fdi = FdiStatus::default();
        for m in [1, 3, 5, 7] {
            fdi.effectiveness[m - 1] = 0.0;
            fdi.failed[m - 1] = true;
        }
        fdi.revision = 1;
        let mut core = hover_core(a);
        core.nu[0] = 1.05 * 4.0 * a.max_motor_force_n * core.g[0];
        core.nu[1] = 0.2 * core.g[1];
        (s, fdi, core)
    }

    #[test]
    fn roll_and_pitch_come_before_thrust_for_the_recovery_time_after_a_new_loss_only() {
        let a = Airframe::paper();
        let window = 1.5;
        let anti = AntiSaturation {
            recovery_s: window,
            ..Default::default()
        };
        let (mut s, mut fdi, core) = bottom_level_lost_asked_beyond_the_top(&a, anti);
        let roll_missed = |s: &mut Stsmc, fdi: &FdiStatus| {
            s.step(&core, fdi, 0.004).allocation.unallocated[1].abs()
        };
        let steps = (window / 0.004).round() as usize;
        for _ in 0..steps - 1 {
            assert!(roll_missed(&mut s, &fdi) < 1e-6);
        }
        // (the window's last steps: sums of 4 ms steps round either way)
        roll_missed(&mut s, &fdi);
        roll_missed(&mut s, &fdi);
        assert!(
            roll_missed(&mut s, &fdi) > 1e-3,
            "balanced again after {window} s"
        );
        // The same set reported again is no new loss; one more motor lost is.
        fdi.revision = 2;
        assert!(roll_missed(&mut s, &fdi) > 1e-3);
        // Two seconds of steady hover (the thrust floor follows it), then a further loss.
        let hover = hover_core(&a);
        for _ in 0..500 {
            s.step(&hover, &fdi, 0.004);
        }
        fdi.effectiveness[1] = 0.9;
        fdi.revision = 3;
        assert!(roll_missed(&mut s, &fdi) < 1e-6);
    }

    #[test]
    fn thrust_comes_first_again_once_the_height_budget_is_spent() {
        let a = Airframe::paper();
        let anti = AntiSaturation {
            recovery_s: 1.5,
            recovery_height_m: 0.3,
            ..Default::default()
        };
        let (mut s, fdi, mut core) = bottom_level_lost_asked_beyond_the_top(&a, anti);
        let mut roll_missed = |s: &mut Stsmc, e: f64| {
            core.surface[0].e = e;
            s.step(&core, &fdi, 0.004).allocation.unallocated[1].abs()
        };
        // Level, 0.1 m and then 0.29 m below the reference, not sinking: roll and pitch first.
        assert!(roll_missed(&mut s, -0.1) < 1e-6);
        assert!(roll_missed(&mut s, -0.29) < 1e-6);
        // 0.3 m given up: thrust first for the rest of the window, even back at the reference.
        assert!(roll_missed(&mut s, -0.3) > 1e-3);
        assert!(roll_missed(&mut s, 0.0) > 1e-3);
    }
}
