//! Arming: the pre-arm checks, arming (home taken where the vehicle is, unless set by
//! DO_SET_HOME), disarming, and the automatic disarms (no takeoff after COM_DISARM_PRFLT,
//! landed for COM_DISARM_LAND).

use crate::ftc::{HealthDecision, HealthStatus};
use crate::runtime::failsafe::BatteryLevel;
use crate::runtime::navigator::Guide;
use crate::runtime::supervisor::Supervisor;
use crate::runtime::{FlightMode, MissionState, Reply, Severity};
use octoftc_hal::MOTORS;

/// What the pre-arm checks look at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmContext {
    pub position_ok: bool,
    pub crashed: bool,
    /// The controller was just replaced and its estimator is still converging.
    pub settling: bool,
    pub health: Option<HealthStatus>,
    pub failed_motors: usize,
    /// Tilt from level, rad.
    pub tilt_rad: f64,
    /// The IMU sample is fresh (within FS_IMU_LOSS_T).
    pub imu_ok: bool,
    /// Motors whose ESC telemetry is older than FS_ESC_LOSS_T.
    pub esc_stale: [bool; MOTORS],
}

/// Largest tilt at which arming is allowed, rad.
const MAX_ARM_TILT_RAD: f64 = 0.35;

impl Supervisor {
    pub(crate) fn arm(&mut self, force: bool, ctx: &ArmContext) -> Reply {
        if self.armed {
            return Reply::Accepted;
        }
        if ctx.crashed {
            return Reply::Denied("arming refused: the vehicle crashed (restart the SITL)".into());
        }
        if !force {
            if let Some(why) = self.prearm_refusal(ctx) {
                return Reply::Denied(why);
            }
        }
        self.armed = true;
        self.armed_at = self.t;
        self.failsafe = None;
        self.touchdown_s = None;
        self.took_off = false;
        self.landed_at = None;
        if !self.manual_home {
            self.home = [self.position[0], self.position[1], 0.0];
        }
        self.text(
            Severity::Info,
            if force { "armed (forced)" } else { "armed" },
        );
        if self.mode == FlightMode::Mission && !self.mission.is_empty() {
            let seq = if self.mission_state == MissionState::Complete {
                0
            } else {
                self.mission_seq
            };
            let _ = self.start_mission(seq);
        }
        Reply::Accepted
    }

    pub(crate) fn disarm(&mut self, why: &str) {
        if self.armed {
            self.text(Severity::Info, format!("disarmed: {why}"));
        }
        self.armed = false;
        self.engaged = false;
        self.landed_at = None;
        if self.mission_state == MissionState::Active {
            self.mission_state = MissionState::Paused;
        }
        self.guide = Guide::hold([self.position[0], self.position[1], 0.0]);
    }

    /// Why arming is refused (the pre-arm checks, PX4's order of severity), or None.
    fn prearm_refusal(&self, ctx: &ArmContext) -> Option<String> {
        if !ctx.position_ok {
            return Some("arming refused: no position fix".into());
        }
        if ctx.settling {
            return Some(
                "arming refused: estimator settling after a parameter change, retry in a second"
                    .into(),
            );
        }
        if !ctx.imu_ok {
            return Some("arming refused: IMU samples stale".into());
        }
        if ctx.esc_stale.contains(&true) {
            let motors: Vec<String> = (1..=MOTORS)
                .filter(|m| ctx.esc_stale[m - 1])
                .map(|m| m.to_string())
                .collect();
            return Some(format!(
                "arming refused: no ESC telemetry from motor {} (FS_ESC_LOSS_T)",
                motors.join(", ")
            ));
        }
        let fs = self.settings.failsafes;
        if let Some(silent) = self.datalink_silence() {
            if fs.datalink_action != 0 {
                return Some(format!(
                    "arming refused: datalink lost (no GCS heartbeat for {silent:.0} s)"
                ));
            }
        }
        if let Some(r) = self.sensors.battery_remaining {
            if fs.battery_action != 0 && fs.battery_level(r) >= BatteryLevel::Critical {
                return Some(format!(
                    "arming refused: battery critical ({:.0}% remaining)",
                    r * 100.0
                ));
            }
        }
        if !self.on_ground() {
            return Some("arming refused: not on the ground".into());
        }
        if ctx.tilt_rad > MAX_ARM_TILT_RAD {
            return Some(format!(
                "arming refused: tilted {:.0} deg",
                ctx.tilt_rad.to_degrees()
            ));
        }
        if let Some(why) = &self.injected_unflyable {
            return Some(format!("arming refused: {why}"));
        }
        if ctx.failed_motors > 0 {
            if let Some(h) = ctx.health {
                if h.decision() != HealthDecision::Continue {
                    return Some(format!(
                        "arming refused: {} motors failed, health says {:?}",
                        ctx.failed_motors,
                        h.decision()
                    ));
                }
            }
        }
        None
    }

    /// The vehicle crashed: stop everything.
    pub fn on_crash(&mut self) {
        if self.armed {
            self.text(Severity::Emergency, "crash detected: motors stopped");
        }
        self.disarm("crash");
    }

    /// Armed on the ground without a takeoff for COM_DISARM_PRFLT: disarm.
    pub(crate) fn check_preflight_disarm(&mut self) {
        if self.armed
            && !self.engaged
            && !self.took_off
            && self.settings.disarm_preflight_s >= 0.0
            && self.t - self.armed_at > self.settings.disarm_preflight_s
        {
            self.disarm("no takeoff");
        }
    }

    /// Landed for COM_DISARM_LAND: disarm.
    pub(crate) fn check_landed_disarm(&mut self) {
        if let Some(at) = self.landed_at {
            if self.armed
                && self.settings.disarm_after_land_s >= 0.0
                && self.t - at >= self.settings.disarm_after_land_s
            {
                self.disarm("landed");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::test_support::*;

    #[test]
    fn arming_is_refused_without_fresh_esc_telemetry_naming_the_motors() {
        let mut s = Supervisor::new(VehicleSettings::default());
        s.update(0.0, 0.01, [0.0; 3], [0.0; 3]);
        let mut stale = [false; MOTORS];
        stale[2] = true;
        stale[4] = true;
        let r = s.handle(
            Command::Arm { force: false },
            &ArmContext {
                esc_stale: stale,
                ..ctx()
            },
        );
        assert_eq!(
            r,
            Reply::Denied(
                "arming refused: no ESC telemetry from motor 3, 5 (FS_ESC_LOSS_T)".into()
            )
        );
        assert!(!s.armed());
        assert_eq!(
            s.handle(Command::Arm { force: false }, &ctx()),
            Reply::Accepted
        );
    }

    #[test]
    fn arming_is_refused_without_a_position_fix_with_the_reason() {
        let mut s = Supervisor::new(VehicleSettings::default());
        s.update(0.0, 0.01, [0.0; 3], [0.0; 3]);
        let r = s.handle(
            Command::Arm { force: false },
            &ArmContext {
                position_ok: false,
                ..ctx()
            },
        );
        assert_eq!(r, Reply::Denied("arming refused: no position fix".into()));
        assert!(!s.armed());
        assert_eq!(
            s.handle(Command::Arm { force: false }, &ctx()),
            Reply::Accepted
        );
        assert!(s.armed());
    }

    #[test]
    fn armed_without_takeoff_disarms_by_itself() {
        let mut s = Supervisor::new(VehicleSettings::default());
        let mut pos = [0.0; 3];
        s.update(0.0, 0.01, pos, [0.0; 3]);
        s.handle(Command::Arm { force: false }, &ctx());
        fly(&mut s, 0.0, 11.0, &mut pos);
        assert!(!s.armed());
    }
}
