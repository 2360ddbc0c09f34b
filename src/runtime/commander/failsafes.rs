//! Failsafe arbitration: the conditions watched in flight, most severe first, each with its
//! action (chosen by [`crate::runtime::failsafe`]'s settings), and the rule between them: a
//! failsafe never undoes a more severe one. Also the FTC's health decision and what is
//! refused while flying without an estimate.
//!
//! Health failsafes, after PX4's: when the FTC's health says `Land` (hover holds, but with
//! little margin or two axes tied together) the vehicle lands where it is, holding x/y (PX4's
//! actuator-failure action "land"). When it says `Uncontrollable` (no motor forces within the
//! limits hover), holding x/y would spend on tilting thrust that cannot even hold the weight,
//! so the vehicle enters an emergency descent as PX4's DESCEND mode flies it without a
//! position estimate. Whether it touches down slowly enough is the plant's answer.

use crate::ftc::{HealthDecision, HealthStatus};
use crate::runtime::failsafe::{Action, BatteryLevel, ImuAction};
use crate::runtime::navigator::Guide;
use crate::runtime::supervisor::Supervisor;
use crate::runtime::{Command, Failsafe, FlightMode, MissionState, Reply, Severity};

/// Sink rate of the descent without a position fix, m/s: slower than the health descent's,
/// since the altitude is dead-reckoned on the thrust model and the real sink rate drifts
/// from it (in the simulator about 30 % faster by touchdown from 1 m); at this rate a drift
/// of that size still touches down well under the 1 m/s the simulator calls a crash.
const DEAD_RECKONED_DESCEND_M_S: f64 = 0.4;
/// Slack beyond the fence before a breach is declared (estimate noise, overshoot of a clamped
/// setpoint at the fence), m.
const FENCE_MARGIN_M: f64 = 1.0;

/// A failsafe: its condition watched, and its action taken once.
type Check = fn(&mut Supervisor);

/// The conditions checked every step, in this order (each may change the mode the next one
/// sees). The geofence is checked later in the step, after the offboard and orbit modes
/// moved their reference ([`Supervisor::check_fence`]).
const FAILSAFES: [(&str, Check); 5] = [
    (
        "IMU loss (FS_IMU_LOSS_T, FS_IMU_ACT)",
        Supervisor::check_imu,
    ),
    (
        "position loss (COM_POS_FS_DELAY)",
        Supervisor::check_position,
    ),
    (
        "battery (BAT_*_THR, COM_LOW_BAT_ACT)",
        Supervisor::check_battery,
    ),
    (
        "datalink loss (COM_DL_LOSS_T, NAV_DLL_ACT)",
        Supervisor::check_datalink,
    ),
    (
        "offboard loss (COM_OF_LOSS_T, COM_OBL_RC_ACT)",
        Supervisor::check_offboard,
    ),
];

impl Supervisor {
    /// The failsafes of [`FAILSAFES`], in order.
    pub(crate) fn run_failsafes(&mut self) {
        for (_, check) in FAILSAFES {
            check(self);
        }
    }

    /// Offboard setpoints lost (none within COM_OF_LOSS_T): COM_OBL_RC_ACT.
    fn check_offboard(&mut self) {
        if self.guide.offboard_kind().is_none() || self.fresh_offboard().is_some() {
            return;
        }
        // Out of offboard first: whatever COM_OBL_RC_ACT does starts from a hold.
        self.mode = FlightMode::Hold;
        self.hold_here();
        let action = self.settings.failsafes.offboard();
        self.failsafe_action(Severity::Warning, "offboard setpoints lost", action);
    }

    /// The FTC's health after an FDI decision: land when it says land, descend when hover is
    /// impossible (see the module documentation). A descent is never turned back into a land.
    pub fn on_health(&mut self, health: &HealthStatus) {
        let descending = self.mode == FlightMode::Descend;
        match health.decision() {
            HealthDecision::Continue => {}
            HealthDecision::Land
                if self.engaged && self.mode != FlightMode::Land && !descending =>
            {
                self.text(
                    Severity::Critical,
                    "health: too little control authority left, landing now",
                );
                if self.mission_state == MissionState::Active {
                    self.mission_state = MissionState::Paused;
                }
                if self.start_land() == Reply::Accepted {
                    self.failsafe = Some((Failsafe::Land, self.t));
                }
            }
            HealthDecision::Uncontrollable if self.engaged && !descending => {
                self.text(
                    Severity::Emergency,
                    "health: hover impossible with the remaining motors: emergency descent, position given up",
                );
                if self.start_descend() == Reply::Accepted {
                    self.failsafe = Some((Failsafe::Descend, self.t));
                }
            }
            _ => {}
        }
    }

    /// How long no GCS heartbeat came, link time s, when beyond COM_DL_LOSS_T (None: a GCS
    /// was never heard, or it was heard recently enough).
    pub(crate) fn datalink_silence(&self) -> Option<f64> {
        let silent = self.link_now() - self.gcs_heard_at?;
        (silent > self.settings.failsafes.datalink_loss_s).then_some(silent)
    }

    /// Says `why: what was done` once and does `action`. A failsafe never undoes a more
    /// severe one: a vehicle coming down (land, emergency descent) is not sent elsewhere, and
    /// one returning to launch is not stopped to hold.
    fn failsafe_action(&mut self, severity: Severity, why: &str, action: Action) {
        let coming_down = matches!(self.mode, FlightMode::Land | FlightMode::Descend);
        let returning = self.mode == FlightMode::ReturnToLaunch;
        let not_done = match action {
            Action::None | Action::Warn => Some(action.describe()),
            _ if !self.engaged => Some("not flying, nothing to do"),
            _ if coming_down => Some("already coming down"),
            Action::Hold | Action::Return if returning => Some("already returning to launch"),
            _ => None,
        };
        self.text(
            severity,
            format!("{why}: {}", not_done.unwrap_or(action.describe())),
        );
        if not_done.is_some() {
            return;
        }
        self.pause_mission();
        match action {
            Action::Hold => {
                self.mode = FlightMode::Hold;
                self.hold_here();
            }
            Action::Return => {
                if self.start_rtl() != Reply::Accepted {
                    let _ = self.start_land();
                }
            }
            _ => {
                let _ = self.start_land();
            }
        }
    }

    /// IMU loss (FS_IMU_LOSS_T, FS_IMU_ACT): no attitude feedback, so neither position nor
    /// attitude control is possible. PX4 has no action for this (its estimator stops); ours
    /// is the least bad we found: a blind descent, or termination where a parachute makes
    /// that better. When samples come back, attitude control resumes and the descent goes on.
    fn check_imu(&mut self) {
        if self.sensors.imu_ok {
            if self.imu_lost {
                self.imu_lost = false;
                if self.engaged {
                    self.text(
                        Severity::Warning,
                        "IMU back: attitude control resumed, the descent continues",
                    );
                }
            }
            return;
        }
        if self.imu_lost || !self.engaged {
            return;
        }
        self.imu_lost = true;
        self.pause_mission();
        match self.settings.failsafes.imu() {
            ImuAction::Terminate => {
                self.text(
                    Severity::Emergency,
                    "IMU lost: flight terminated, motors stopped",
                );
                self.disarm("IMU lost");
            }
            ImuAction::BlindDescent => {
                self.text(
                    Severity::Emergency,
                    "IMU lost: blind descent on collective thrust, attitude not controlled",
                );
                if self.mode != FlightMode::Descend {
                    let _ = self.start_descend();
                }
            }
        }
    }

    /// Position loss (COM_POS_FS_DELAY): the emergency descent, which asks for no horizontal
    /// correction (level attitude, heading held) and sinks at the fixed rate on the
    /// estimator's dead reckoning (PX4's DESCEND without a position estimate). As in PX4 the
    /// vehicle stays in it when the position comes back, until the operator changes the mode.
    fn check_position(&mut self) {
        if self.sensors.position_ok {
            if self.position_lost {
                self.position_lost = false;
                if self.engaged {
                    self.text(
                        Severity::Notice,
                        "position regained: the descent continues until the mode is changed",
                    );
                }
            }
            return;
        }
        if self.position_lost || !self.engaged {
            return;
        }
        self.position_lost = true;
        self.pause_mission();
        if self.mode == FlightMode::Descend {
            self.text(
                Severity::Critical,
                "position lost: the descent continues without position control",
            );
        } else {
            self.text(
                Severity::Critical,
                "position lost: emergency descent without position control (level, heading held)",
            );
            let rate = self
                .settings
                .descend_speed_m_s
                .min(DEAD_RECKONED_DESCEND_M_S);
            let _ = self.start_descend_at(rate);
        }
    }

    /// Battery levels (BAT_LOW_THR, BAT_CRIT_THR, BAT_EMERGEN_THR), each said once, and
    /// COM_LOW_BAT_ACT's action. A level that rises again while disarmed (a new battery)
    /// can be said again.
    fn check_battery(&mut self) {
        let Some(r) = self.sensors.battery_remaining else {
            return;
        };
        let fs = self.settings.failsafes;
        let level = fs.battery_level(r);
        if level <= self.battery_said {
            if level < self.battery_said && !self.armed {
                self.battery_said = level;
            }
            return;
        }
        self.battery_said = level;
        let (name, severity) = match level {
            BatteryLevel::Ok => return,
            BatteryLevel::Low => ("low", Severity::Warning),
            BatteryLevel::Critical => ("critical", Severity::Critical),
            BatteryLevel::Emergency => ("emergency", Severity::Emergency),
        };
        let why = format!("battery {name}, {:.0}% remaining", r * 100.0);
        self.failsafe_action(severity, &why, fs.battery(level));
    }

    /// Datalink loss (COM_DL_LOSS_T, NAV_DLL_ACT): counted only once a GCS was heard (as
    /// PX4) and only in flight; the action once per loss.
    fn check_datalink(&mut self) {
        if self.datalink_lost || !self.engaged || self.datalink_silence().is_none() {
            return;
        }
        self.datalink_lost = true;
        let action = self.settings.failsafes.datalink();
        self.failsafe_action(Severity::Critical, "datalink lost", action);
    }

    /// While the position or the IMU is lost in flight, nothing that needs them is started:
    /// a land (or descend) request leaves the emergency descent as it is.
    pub(crate) fn refused_without_estimate(&self, command: &Command) -> Option<Reply> {
        if !self.engaged || !(self.position_lost || self.imu_lost) {
            return None;
        }
        let what = if self.imu_lost {
            "IMU lost"
        } else {
            "position lost"
        };
        match command {
            Command::Land | Command::SetMode(FlightMode::Land | FlightMode::Descend) => {
                Some(Reply::Accepted)
            }
            Command::Takeoff { .. }
            | Command::ReturnToLaunch
            | Command::StartMission { .. }
            | Command::Reposition { .. }
            | Command::Orbit(_)
            | Command::PauseContinue { pause: false }
            | Command::SetMode(_) => Some(Reply::Denied(format!(
                "refused: {what}, descending without position control"
            ))),
            _ => None,
        }
    }

    /// The geofence: outside it (with [`FENCE_MARGIN_M`] of slack) the breach action is
    /// taken once, and again only after the vehicle came back inside. Not while landing or
    /// descending, which already bring the vehicle down where it is.
    pub(crate) fn check_fence(&mut self) {
        let e = self.settings.envelope;
        if !self.engaged {
            self.fence_breached = false;
            return;
        }
        let cylinder = e.outside(self.home, self.position, FENCE_MARGIN_M);
        let outside = cylinder || self.outside_plan_fence();
        if !outside {
            self.fence_breached = false;
            return;
        }
        if self.fence_breached
            || matches!(self.mode, FlightMode::Land | FlightMode::Descend)
            || e.fence_action == 0
        {
            return;
        }
        self.fence_breached = true;
        if self.mission_state == MissionState::Active {
            self.mission_state = MissionState::Paused;
        }
        let action = match e.fence_action {
            1 => "warning only",
            2 => "holding",
            3 => "returning to launch",
            _ => "landing",
        };
        self.text(Severity::Critical, format!("geofence breached: {action}"));
        match e.fence_action {
            1 => {}
            2 => {
                self.mode = FlightMode::Hold;
                // Back at the fence, not where the breach carried it (a plan fence has no
                // single nearest edge: there, where the vehicle is).
                let p = if cylinder {
                    e.fence_clamp(self.home, self.measured())
                } else {
                    self.measured()
                };
                self.guide = Guide::hold(p);
            }
            3 => {
                let _ = self.start_rtl();
            }
            _ => {
                let _ = self.start_land();
            }
        }
    }

    /// Outside the plan geofence by more than the margin (horizontally).
    fn outside_plan_fence(&self) -> bool {
        self.geofence
            .outside_by([self.position[0], self.position[1]])
            > FENCE_MARGIN_M
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::test_support::*;

    #[test]
    fn a_vehicle_with_little_margin_left_lands() {
        // Motors 2, 4, 5, 7: hover holds but two axes are tied together (rank 3).
        let h = health_without(&[2, 4, 5, 7]);
        assert_eq!(h.decision(), HealthDecision::Land);
        let (mut s, mut pos) = hovering();
        s.on_health(&h);
        assert_eq!(s.mode(), FlightMode::Land);
        assert_eq!(s.failsafe().map(|f| f.0), Some(Failsafe::Land));
        fly(&mut s, 12.0, 30.0, &mut pos);
        assert!(!s.armed() && s.touchdown_s().is_some());
    }

    #[test]
    fn a_vehicle_carried_outside_the_geofence_holds_at_its_edge_and_says_so_once() {
        let (mut s, _) = hovering();
        // Blown 610 m away (the fence is 600 m): the breach action (hold) at the fence.
        let mut events = Vec::new();
        for k in 0..50 {
            let p = [610.0 + 0.01 * k as f64, 0.0, 1.0];
            s.update(12.01 + 0.01 * k as f64, 0.01, p, [0.0; 3]);
            events.extend(s.drain_events());
        }
        let g = s.update(12.6, 0.01, [610.0, 0.0, 1.0], [0.0; 3]);
        assert_eq!(s.mode(), FlightMode::Hold);
        assert!((g.reference.position[0] - 600.0).abs() < 1e-9, "{g:?}");
        let breach = said(&events, "geofence");
        assert_eq!(breach.len(), 1, "{breach:?}");
    }

    #[test]
    fn datalink_loss_returns_to_launch_after_com_dl_loss_t_and_says_so_once() {
        let (mut s, mut pos) = hovering();
        assert_eq!(s.handle(Command::GcsHeard, &ctx()), Reply::Accepted);
        // Heard at 12 s; COM_DL_LOSS_T is 10 s: nothing at 22 s, RTL in the step after.
        let texts = fly_timed(&mut s, 12.0, 22.0, &mut pos);
        assert!(matching(&texts, "datalink").is_empty(), "{texts:?}");
        assert_eq!(s.mode(), FlightMode::Hold);
        let texts = fly_timed(&mut s, 22.0, 30.0, &mut pos);
        let lost = matching(&texts, "datalink lost");
        assert_eq!(lost.len(), 1, "{texts:?}");
        let (at, severity, text) = lost[0];
        assert!((at - 22.01).abs() < 1e-9, "triggered at {at} s");
        assert_eq!(*severity, Severity::Critical);
        assert_eq!(text, "datalink lost: returning to launch");
        assert_eq!(s.mode(), FlightMode::ReturnToLaunch);
        assert!(s.datalink_lost());
        // The link comes back: said once; the vehicle keeps returning (PX4 does not undo the
        // action: the operator takes over by changing the mode).
        s.handle(Command::GcsHeard, &ctx());
        s.handle(Command::GcsHeard, &ctx());
        let regained = said(&s.drain_events().collect::<Vec<_>>(), "datalink regained");
        assert_eq!(regained.len(), 1);
        assert_eq!(s.mode(), FlightMode::ReturnToLaunch);
        let texts = fly_timed(&mut s, 30.0, 60.0, &mut pos);
        assert!(matching(&texts, "datalink lost").is_empty(), "{texts:?}");
    }

    #[test]
    fn no_datalink_loss_before_a_gcs_was_ever_heard_or_while_disarmed() {
        // Never heard (a pymavlink script that sends no heartbeat): never lost.
        let (mut s, mut pos) = hovering();
        let texts = fly_timed(&mut s, 12.0, 80.0, &mut pos);
        assert!(matching(&texts, "datalink").is_empty(), "{texts:?}");
        assert_eq!(s.mode(), FlightMode::Hold);
        // Heard, then silent on the ground, disarmed: no failsafe, but no arming either.
        let mut s = Supervisor::new(VehicleSettings::default());
        let mut pos = [0.0; 3];
        s.update(0.0, 0.01, pos, [0.0; 3]);
        s.handle(Command::GcsHeard, &ctx());
        let texts = fly_timed(&mut s, 0.0, 30.0, &mut pos);
        assert!(matching(&texts, "datalink").is_empty(), "{texts:?}");
        let r = s.handle(Command::Arm { force: false }, &ctx());
        assert!(
            matches!(&r, Reply::Denied(why) if why.contains("datalink lost")),
            "{r:?}"
        );
        s.handle(Command::GcsHeard, &ctx());
        assert_eq!(
            s.handle(Command::Arm { force: false }, &ctx()),
            Reply::Accepted
        );
    }

    #[test]
    fn nav_dll_act_hold_and_land_are_flown_and_zero_only_warns() {
        for (action, mode, text) in [
            (1, FlightMode::Hold, "datalink lost: holding position"),
            (3, FlightMode::Land, "datalink lost: landing"),
            (
                0,
                FlightMode::Mission,
                "datalink lost: no action (disabled)",
            ),
        ] {
            let mut s = Supervisor::new(with_failsafes(|f| f.datalink_action = action));
            let mut pos = [0.0; 3];
            s.update(0.0, 0.01, pos, [0.0; 3]);
            s.handle(Command::SetMission(vec![wp([5.0, 0.0, 1.0])]), &ctx());
            s.handle(Command::GcsHeard, &ctx());
            s.handle(Command::Arm { force: false }, &ctx());
            s.handle(Command::SetMode(FlightMode::Mission), &ctx());
            let texts = fly_timed(&mut s, 0.0, 10.5, &mut pos);
            let lost = matching(&texts, "datalink lost");
            assert_eq!(lost.len(), 1, "{action}: {texts:?}");
            assert_eq!(lost[0].2, text);
            assert!(
                (lost[0].0 - 10.01).abs() < 1e-9,
                "{action}: at {}",
                lost[0].0
            );
            assert_eq!(s.mode(), mode, "{action}");
        }
    }

    #[test]
    fn offboard_loss_after_com_of_loss_t_takes_com_obl_rc_act() {
        for (action, mode, text) in [
            (
                0,
                FlightMode::Hold,
                "offboard setpoints lost: holding position",
            ),
            (
                3,
                FlightMode::ReturnToLaunch,
                "offboard setpoints lost: returning to launch",
            ),
            (4, FlightMode::Land, "offboard setpoints lost: landing"),
        ] {
            let (mut s, mut pos) = hovering_with(with_failsafes(|f| f.offboard_action = action));
            let sp = Setpoint {
                position_m: Some([0.0, 0.0, 1.0]),
                ..Default::default()
            };
            s.handle(Command::Setpoint(sp), &ctx());
            assert_eq!(
                s.handle(Command::SetMode(FlightMode::Offboard), &ctx()),
                Reply::Accepted
            );
            // The last setpoint at 12 s; COM_OF_LOSS_T 1 s.
            let texts = fly_timed(&mut s, 12.0, 15.0, &mut pos);
            let lost = matching(&texts, "offboard setpoints lost");
            assert_eq!(lost.len(), 1, "{action}: {texts:?}");
            assert_eq!(lost[0].2, text);
            assert!(
                (lost[0].0 - 13.01).abs() < 1e-9,
                "{action}: at {}",
                lost[0].0
            );
            assert_eq!(s.mode(), mode, "{action}");
        }
    }

    #[test]
    fn position_loss_in_flight_descends_level_and_stays_in_the_descent_when_the_fix_returns() {
        let (mut s, _) = hovering();
        s.sensors(SensorState {
            position_ok: false,
            ..Default::default()
        });
        // Drifting at 0.3 m/s on the dead-reckoned estimate: the reference follows, asking
        // for no horizontal correction (level attitude), heading held.
        let vel = [0.3, 0.0, 0.0];
        let mut pos = [0.0, 0.0, 1.0];
        let mut events = Vec::new();
        for k in 1..=100 {
            let g = s.update(12.0 + 0.01 * k as f64, 0.01, pos, vel);
            assert_eq!(&g.reference.position[..2], &pos[..2]);
            assert_eq!(&g.reference.velocity[..2], &vel[..2]);
            assert_eq!(g.yaw_rad, 0.0);
            assert!(g.active && !g.blind);
            pos[0] += 0.003;
            events.extend(s.drain_events());
        }
        assert_eq!(s.mode(), FlightMode::Descend);
        let lost = said(&events, "position lost");
        assert_eq!(lost.len(), 1, "{lost:?}");
        assert!(lost[0].contains("emergency descent without position control"));
        // Nothing that needs a position is started; land keeps the descent.
        assert!(matches!(
            s.handle(Command::SetMode(FlightMode::Hold), &ctx()),
            Reply::Denied(_)
        ));
        assert_eq!(s.handle(Command::Land, &ctx()), Reply::Accepted);
        assert_eq!(s.mode(), FlightMode::Descend);
        // The fix comes back: said once, the descent goes on until the mode is changed.
        s.sensors(SensorState::default());
        let texts = fly_timed(&mut s, 13.0, 13.5, &mut pos);
        assert_eq!(matching(&texts, "position regained").len(), 1, "{texts:?}");
        assert_eq!(s.mode(), FlightMode::Descend);
        assert_eq!(
            s.handle(Command::SetMode(FlightMode::Hold), &ctx()),
            Reply::Accepted
        );
    }

    #[test]
    fn no_position_failsafe_on_the_ground() {
        let mut s = Supervisor::new(VehicleSettings::default());
        let mut pos = [0.0; 3];
        s.sensors(SensorState {
            position_ok: false,
            ..Default::default()
        });
        let texts = fly_timed(&mut s, 0.0, 5.0, &mut pos);
        assert!(texts.is_empty(), "{texts:?}");
        assert_eq!(s.mode(), FlightMode::Hold);
    }

    #[test]
    fn imu_loss_in_flight_descends_blind_or_terminates_per_fs_imu_act() {
        let (mut s, mut pos) = hovering();
        s.sensors(SensorState {
            imu_ok: false,
            ..Default::default()
        });
        let g = s.update(12.01, 0.01, pos, [0.0; 3]);
        assert!(g.active && g.blind, "{g:?}");
        assert_eq!(s.mode(), FlightMode::Descend);
        let first: Vec<Event> = s.drain_events().collect();
        assert_eq!(said(&first, "IMU lost").len(), 1, "{first:?}");
        let texts = fly_timed(&mut s, 12.01, 13.0, &mut pos);
        assert!(texts.is_empty(), "said once, at the first step: {texts:?}");
        assert!(matches!(
            s.handle(Command::ReturnToLaunch, &ctx()),
            Reply::Denied(_)
        ));
        // Samples back: attitude control resumes, the descent goes on.
        s.sensors(SensorState::default());
        let g = s.update(13.01, 0.01, pos, [0.0; 3]);
        assert!(g.active && !g.blind);
        assert_eq!(s.mode(), FlightMode::Descend);

        let (mut s, pos) = hovering_with(with_failsafes(|f| f.imu_action = 1));
        s.sensors(SensorState {
            imu_ok: false,
            ..Default::default()
        });
        let g = s.update(12.01, 0.01, pos, [0.0; 3]);
        assert!(!g.active && !s.armed(), "terminated");
        let events: Vec<Event> = s.drain_events().collect();
        let said = said(&events, "IMU lost");
        assert_eq!(
            said,
            [
                "IMU lost: flight terminated, motors stopped",
                "disarmed: IMU lost"
            ]
        );
    }

    #[test]
    fn imu_loss_is_said_as_an_emergency_once() {
        let (mut s, mut pos) = hovering();
        s.sensors(SensorState {
            imu_ok: false,
            ..Default::default()
        });
        let texts = fly_timed(&mut s, 12.0, 14.0, &mut pos);
        let lost = matching(&texts, "IMU lost");
        assert_eq!(lost.len(), 1, "{texts:?}");
        assert_eq!(lost[0].1, Severity::Emergency);
        assert!((lost[0].0 - 12.01).abs() < 1e-9);
    }

    #[test]
    fn battery_levels_are_said_once_each_then_it_returns_at_critical_and_lands_at_emergency() {
        let (mut s, mut pos) = hovering();
        let mut texts = Vec::new();
        let mut t = 12.0;
        for (remaining, mode) in [
            (0.5, FlightMode::Hold),
            (0.14, FlightMode::Hold),
            (0.13, FlightMode::Hold),
            (0.06, FlightMode::ReturnToLaunch),
            (0.04, FlightMode::Land),
        ] {
            s.sensors(SensorState {
                battery_remaining: Some(remaining),
                ..Default::default()
            });
            texts.extend(fly_timed(&mut s, t, t + 1.0, &mut pos));
            t += 1.0;
            assert_eq!(s.mode(), mode, "at {remaining}");
        }
        let battery: Vec<&str> = texts
            .iter()
            .filter(|(_, _, x)| x.starts_with("battery"))
            .map(|(_, _, x)| x.as_str())
            .collect();
        assert_eq!(
            battery,
            [
                "battery low, 14% remaining: warning only",
                "battery critical, 6% remaining: returning to launch",
                "battery emergency, 4% remaining: landing",
            ]
        );
        // COM_LOW_BAT_ACT 0: warnings only.
        let (mut s, mut pos) = hovering_with(with_failsafes(|f| f.battery_action = 0));
        s.sensors(SensorState {
            battery_remaining: Some(0.01),
            ..Default::default()
        });
        let texts = fly_timed(&mut s, 12.0, 13.0, &mut pos);
        assert_eq!(matching(&texts, "battery emergency").len(), 1);
        assert_eq!(s.mode(), FlightMode::Hold);
    }

    #[test]
    fn a_datalink_hold_does_not_stop_a_battery_return_to_launch() {
        let (mut s, mut pos) = hovering_with(with_failsafes(|f| {
            f.datalink_action = 1;
            f.datalink_loss_s = 1.0;
        }));
        s.handle(Command::GcsHeard, &ctx());
        s.sensors(SensorState {
            battery_remaining: Some(0.06),
            ..Default::default()
        });
        let texts = fly_timed(&mut s, 12.0, 13.5, &mut pos);
        assert_eq!(
            matching(&texts, "datalink lost")
                .iter()
                .map(|(_, _, t)| t.as_str())
                .collect::<Vec<_>>(),
            ["datalink lost: already returning to launch"],
            "{texts:?}"
        );
        assert_eq!(s.mode(), FlightMode::ReturnToLaunch);
    }

    #[test]
    fn an_uncontrollable_set_is_said_as_an_emergency_once_and_descends() {
        let h = health_without(&[1, 2, 3]);
        let (mut s, _) = hovering();
        s.on_health(&h);
        s.on_health(&h);
        let events: Vec<Event> = s.drain_events().collect();
        let emergency: Vec<&Event> = events
            .iter()
            .filter(|e| matches!(e, Event::Text(Severity::Emergency, t) if t.contains("emergency descent")))
            .collect();
        assert_eq!(emergency.len(), 1, "{events:?}");
        assert_eq!(s.mode(), FlightMode::Descend);
        // A later failsafe does not send the descending vehicle elsewhere.
        s.handle(Command::GcsHeard, &ctx());
        let mut pos = [0.0, 0.0, 1.0];
        let texts = fly_timed(&mut s, 12.0, 12.5, &mut pos);
        s.sensors(SensorState {
            battery_remaining: Some(0.06),
            ..Default::default()
        });
        let texts2 = fly_timed(&mut s, 12.5, 12.6, &mut pos);
        assert!(texts.is_empty(), "{texts:?}");
        assert_eq!(texts2.len(), 1, "{texts2:?}");
        assert!(texts2[0].2.ends_with("already coming down"), "{texts2:?}");
        assert_eq!(s.mode(), FlightMode::Descend);
    }

    #[test]
    fn a_breach_of_a_polygon_fence_takes_gf_action_once() {
        for (action, mode) in [(2, FlightMode::Hold), (3, FlightMode::ReturnToLaunch)] {
            let mut settings = VehicleSettings::default();
            settings.envelope.fence_action = action;
            let (mut s, _) = hovering_with(settings);
            assert_eq!(
                s.handle(Command::SetGeofence(square_fence(10.0)), &ctx()),
                Reply::Accepted
            );
            // Carried to 12 m (inside the 50 m cylinder, outside the 10 m square + margin).
            let mut events = Vec::new();
            for k in 0..100 {
                let p = [12.0 + 0.01 * k as f64, 0.0, 1.0];
                s.update(12.01 + 0.01 * k as f64, 0.01, p, [0.0; 3]);
                events.extend(s.drain_events());
            }
            assert_eq!(s.mode(), mode, "GF_ACTION {action}");
            assert_eq!(said(&events, "geofence breached").len(), 1, "{events:?}");
        }
        let (mut s, _) = hovering();
        let bad = Geofence {
            zones: vec![Zone::Polygon {
                inclusion: true,
                vertices: vec![[0.0, 0.0], [1.0, 0.0]],
            }],
        };
        assert!(matches!(
            s.handle(Command::SetGeofence(bad), &ctx()),
            Reply::Denied(_)
        ));
    }
}
