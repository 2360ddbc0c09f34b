//! The supervisor: the commander and the navigator of one vehicle, composed. Pure: commands
//! and the estimate in, the reference to track and whether the motors run, plus [`Event`]s
//! for the operator.
//!
//! The [`commander`](super::commander) decides (arming, the mode, commands, failsafes); the
//! [`navigator`](super::navigator)'s active mode moves the reference. This file holds the
//! state they share and one control step ([`Supervisor::update`]): the failsafes, the mode's
//! step, what its outcome means (items reached, a touchdown, the end of a plan), the disarms.

use super::envelope::Envelope;
use super::failsafe::{BatteryLevel, FailsafeSettings};
use super::geofence::Geofence;
use super::navigator::{
    Guide, Phase, RtlSettings, Start, StepInput, StepOutput, GROUND_ALTITUDE_M,
};
use super::{
    AttitudeTarget, Event, Failsafe, FlightMode, LandedState, MissionState, Setpoint, Severity,
};
use octoftc_mission::{LandSlowdown, MissionItem, Reference, TrajectoryLimits, VerticalSpeeds};

/// Settings of the supervisor (MAVLink parameters in brackets). Units in the names.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleSettings {
    /// Takeoff altitude above home, m \[MIS_TAKEOFF_ALT\]. Default 1 m, the paper's.
    pub takeoff_altitude_m: f64,
    /// Lowest altitude of a return to launch above home, m \[RTL_RETURN_ALT\]. Default 1 m,
    /// the paper's lockstep flights' (`params::Model`, what SITL and `fly` fly: PX4's 60 m).
    pub rtl_altitude_m: f64,
    /// The rest of a return: the cone near home and the descent over it \[RTL_DESCEND_ALT,
    /// RTL_MIN_DIST, RTL_CONE_ANG\]. Default none of either ([`RtlSettings::STRAIGHT`]);
    /// `params::Model`: PX4's.
    pub rtl: RtlSettings,
    /// Disarm this long after landing, s; negative: never \[COM_DISARM_LAND\]. Default 2 s (PX4).
    pub disarm_after_land_s: f64,
    /// Disarm when armed on the ground without a takeoff for this long, s; negative: never
    /// \[COM_DISARM_PRFLT\]. Default 10 s (PX4).
    pub disarm_preflight_s: f64,
    /// Leave offboard for hold when no setpoint arrived for this long, s \[COM_OF_LOSS_T\]. 1 s.
    pub offboard_timeout_s: f64,
    /// Trajectory generator limits of every motion [TRJ_MAX_ACC, TRJ_MAX_VEL]; default the
    /// paper's Algorithm 1 (0.2 m/s^2, 0.3 m/s, 0.01 s).
    pub trajectory: TrajectoryLimits,
    /// Sink rate of an emergency descent, m/s. Default 0.7 m/s, PX4's MPC_LAND_SPEED default
    /// (the speed PX4's DESCEND flies), under the simulator's 1 m/s crash touchdown speed.
    pub descend_speed_m_s: f64,
    /// The envelope every external setpoint is clamped to (offboard today; missions are
    /// flown by the trajectory generator within `trajectory`'s limits, which must lie inside).
    pub envelope: Envelope,
    /// Datalink, offboard, position, IMU and battery failsafes.
    pub failsafes: FailsafeSettings,
    /// Guided, mission, takeoff, land and return speeds as PX4 flies them (the SITL's and a
    /// real vehicle's: `params::Model`); None: every motion at `trajectory`'s limits (the
    /// paper's scenarios in `simulate` and `experiment`, 0.3 m/s).
    pub auto_speeds: Option<AutoSpeeds>,
}

/// Guided flight's speeds, m/s, PX4's parameters in brackets; each is capped by the envelope's
/// limit of its axis (PX4 constrains them so too), and the acceleration is the envelope's
/// \[MPC_ACC_HOR\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoSpeeds {
    /// Horizontal \[MPC_XY_CRUISE\]: of missions, DO_REPOSITION without a speed, returns.
    pub cruise_m_s: f64,
    /// Climb \[MPC_Z_V_AUTO_UP\] and sink \[MPC_Z_V_AUTO_DN\].
    pub up_m_s: f64,
    pub down_m_s: f64,
    /// Takeoff climb \[MPC_TKO_SPEED\] and landing descent \[MPC_LAND_SPEED\].
    pub takeoff_m_s: f64,
    pub land_m_s: f64,
    /// A landing sinks at `down_m_s` down to `land_alt1_m` above the ground, slows linearly to
    /// `land_m_s` at `land_alt2_m` and lands at that, m \[MPC_LAND_ALT1, MPC_LAND_ALT2\].
    pub land_alt1_m: f64,
    pub land_alt2_m: f64,
}

impl AutoSpeeds {
    /// PX4's defaults: 5, 3, 1.5, 1.5 and 0.7 m/s (the landing speed is also under the 1 m/s at
    /// which the simulator calls a touchdown a crash), slowing between 10 m and 5 m.
    pub const PX4: AutoSpeeds = AutoSpeeds {
        cruise_m_s: 5.0,
        up_m_s: 3.0,
        down_m_s: 1.5,
        takeoff_m_s: 1.5,
        land_m_s: 0.7,
        land_alt1_m: 10.0,
        land_alt2_m: 5.0,
    };
}

impl Default for VehicleSettings {
    fn default() -> Self {
        Self {
            takeoff_altitude_m: 1.0,
            rtl_altitude_m: 1.0,
            rtl: RtlSettings::STRAIGHT,
            disarm_after_land_s: 2.0,
            disarm_preflight_s: 10.0,
            offboard_timeout_s: 1.0,
            trajectory: TrajectoryLimits::default(),
            descend_speed_m_s: 0.7,
            envelope: Envelope::default(),
            failsafes: FailsafeSettings::default(),
            auto_speeds: None,
        }
    }
}

/// What the vehicle's sensors give this step, for the failsafes. Each flag is this step's
/// answer, never latched: a source that goes stale is reported stale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorState {
    /// The newest position fix is within COM_POS_FS_DELAY.
    pub position_ok: bool,
    /// The newest IMU sample is within FS_IMU_LOSS_T.
    pub imu_ok: bool,
    /// Battery remaining, 0..1, where one is known.
    pub battery_remaining: Option<f64>,
}

impl Default for SensorState {
    fn default() -> Self {
        Self {
            position_ok: true,
            imu_ok: true,
            battery_remaining: None,
        }
    }
}

/// What to track in this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Guidance {
    pub reference: Reference,
    pub yaw_rad: f64,
    /// Motors run under control (false: stopped).
    pub active: bool,
    /// No attitude feedback (IMU lost): collective thrust only, no torque asked.
    pub blind: bool,
    /// Offboard attitude: [roll, pitch] to fly with the position loop bypassed, rad (the
    /// controller limits them to POS_TILT_MAX); `reference` then only gives the altitude.
    pub tilt_rad: Option<[f64; 2]>,
}

/// Arming, modes and guidance of one vehicle.
pub struct Supervisor {
    pub(super) settings: VehicleSettings,
    /// Why the motors failure injection has switched off (or weakened) leave a vehicle that
    /// cannot fly (health not Continue): arming and a takeoff from the ground are refused
    /// with it, as for failures the FDI declared. None: nothing injected, or a set it flies.
    pub(super) injected_unflyable: Option<String>,
    pub(super) armed: bool,
    /// Motors running under control.
    pub(super) engaged: bool,
    pub(super) took_off: bool,
    pub(super) mode: FlightMode,
    /// The navigator's active mode.
    pub(super) guide: Guide,
    pub(super) mission: Vec<MissionItem>,
    pub(super) mission_seq: usize,
    pub(super) mission_state: MissionState,
    pub(super) home: [f64; 3],
    pub(super) armed_at: f64,
    pub(super) landed_at: Option<f64>,
    pub(super) setpoint: Option<(Setpoint, f64)>,
    /// The newest offboard attitude target and when it came, s.
    pub(super) attitude_target: Option<(AttitudeTarget, f64)>,
    pub(super) speed_override: Option<f64>,
    pub(super) yaw_ref: f64,
    pub(super) t: f64,
    pub(super) position: [f64; 3],
    pub(super) velocity: [f64; 3],
    pub(super) events: Vec<Event>,
    pub(super) failsafe: Option<(Failsafe, f64)>,
    pub(super) touchdown_s: Option<f64>,
    /// An offboard setpoint was clamped to the envelope since offboard was entered (said once).
    pub(super) clamp_said: bool,
    /// The vehicle is outside the fence and the breach action was taken.
    pub(super) fence_breached: bool,
    pub(super) sensors: SensorState,
    /// The link clock's time, s, when the loop has one (a paced loop: wall seconds; see
    /// `runtime::clock`); None: vehicle time.
    pub(super) link_t: Option<f64>,
    /// When a GCS heartbeat last arrived, link time s (None: never, and no datalink loss is
    /// counted).
    pub(super) gcs_heard_at: Option<f64>,
    /// The datalink loss was declared (and its action taken) and no heartbeat came since.
    pub(super) datalink_lost: bool,
    /// Position lost in flight: descending without position control until it comes back.
    pub(super) position_lost: bool,
    /// IMU lost in flight: flying blind (or terminated).
    pub(super) imu_lost: bool,
    /// The lowest battery level said so far.
    pub(super) battery_said: BatteryLevel,
    /// The plan geofence (MAVLink FENCE items), on top of the envelope's cylinder.
    pub(super) geofence: Geofence,
    /// Rally points (MAVLink RALLY items), earth frame.
    pub(super) rally: Vec<[f64; 3]>,
    /// DO_JUMP counts per mission item, kept across pauses (PX4 keeps them until reset).
    pub(super) jump_counts: Vec<u16>,
    /// Home was set by DO_SET_HOME: arming no longer moves it (PX4's manual home).
    pub(super) manual_home: bool,
}

impl Supervisor {
    pub fn new(settings: VehicleSettings) -> Self {
        Self {
            settings,
            injected_unflyable: None,
            armed: false,
            engaged: false,
            took_off: false,
            mode: FlightMode::Hold,
            guide: Guide::Hold(super::navigator::Hold::at([0.0; 3])),
            mission: Vec::new(),
            mission_seq: 0,
            mission_state: MissionState::NoMission,
            home: [0.0; 3],
            armed_at: 0.0,
            landed_at: None,
            setpoint: None,
            attitude_target: None,
            speed_override: None,
            yaw_ref: 0.0,
            t: 0.0,
            position: [0.0; 3],
            velocity: [0.0; 3],
            events: Vec::with_capacity(16),
            failsafe: None,
            touchdown_s: None,
            clamp_said: false,
            fence_breached: false,
            sensors: SensorState::default(),
            link_t: None,
            gcs_heard_at: None,
            datalink_lost: false,
            position_lost: false,
            imu_lost: false,
            battery_said: BatteryLevel::Ok,
            geofence: Geofence::default(),
            rally: Vec::new(),
            jump_counts: Vec::new(),
            manual_home: false,
        }
    }

    /// The supervisor after a reboot: its settings and the mission kept (PX4 keeps both in
    /// storage), everything else as at power-on.
    pub fn rebooted(&self) -> Supervisor {
        let mut s = Supervisor::new(self.settings.clone());
        s.mission = self.mission.clone();
        if !s.mission.is_empty() {
            s.mission_state = MissionState::NotStarted;
        }
        s
    }

    /// What failure injection has done to the motors, as the pre-arm checks see it (see
    /// `injected_unflyable`).
    pub fn set_injected_failures(&mut self, unflyable: Option<String>) {
        self.injected_unflyable = unflyable;
    }

    /// This step's sensor state (call before [`update`](Self::update)).
    pub fn sensors(&mut self, sensors: SensorState) {
        self.sensors = sensors;
    }

    /// The datalink failsafe was declared and no GCS heartbeat came since.
    pub fn datalink_lost(&self) -> bool {
        self.datalink_lost
    }

    pub fn settings(&self) -> &VehicleSettings {
        &self.settings
    }
    pub fn armed(&self) -> bool {
        self.armed
    }
    pub fn engaged(&self) -> bool {
        self.engaged
    }
    pub fn mode(&self) -> FlightMode {
        self.mode
    }
    pub fn home(&self) -> [f64; 3] {
        self.home
    }
    pub fn mission_len(&self) -> usize {
        self.mission.len()
    }
    pub fn mission_seq(&self) -> usize {
        self.mission_seq
    }
    pub fn mission_state(&self) -> MissionState {
        self.mission_state
    }
    pub fn geofence(&self) -> &Geofence {
        &self.geofence
    }

    /// The health failsafe taken in this flight (since arming) and when, s.
    pub fn failsafe(&self) -> Option<(Failsafe, f64)> {
        self.failsafe
    }
    /// When the vehicle last touched down at the end of a land or descent, s.
    pub fn touchdown_s(&self) -> Option<f64> {
        self.touchdown_s
    }

    /// Events since the last call.
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, Event> {
        self.events.drain(..)
    }

    pub(crate) fn text(&mut self, severity: Severity, text: impl Into<String>) {
        self.events.push(Event::Text(severity, text.into()));
    }

    pub(crate) fn on_ground(&self) -> bool {
        self.position[2] < GROUND_ALTITUDE_M
    }

    /// The estimated position, on or above the ground.
    pub(crate) fn measured(&self) -> [f64; 3] {
        [
            self.position[0],
            self.position[1],
            self.position[2].max(0.0),
        ]
    }

    /// The trajectory generator's limits of a mode started now: the auto speeds (each within
    /// the envelope's limit of its axis) where set, else the trajectory's; a DO_CHANGE_SPEED's
    /// speed over either.
    pub(crate) fn limits(&self) -> TrajectoryLimits {
        let mut l = self.settings.trajectory;
        if let Some(a) = self.settings.auto_speeds {
            let e = &self.settings.envelope;
            l.max_speed_m_s = a.cruise_m_s.min(e.max_xy_speed_m_s);
            l.max_accel_m_s2 = e.max_accel_m_s2;
            l.vertical = Some(VerticalSpeeds {
                up_m_s: a.up_m_s.min(e.max_up_speed_m_s),
                down_m_s: a.down_m_s.min(e.max_down_speed_m_s),
                takeoff_m_s: a.takeoff_m_s.min(e.max_up_speed_m_s),
                land_m_s: a.land_m_s.min(e.max_down_speed_m_s),
                land_slowdown: Some(LandSlowdown {
                    alt1_m: a.land_alt1_m,
                    alt2_m: a.land_alt2_m,
                }),
            });
        }
        if let Some(v) = self.speed_override {
            l.max_speed_m_s = v;
        }
        l
    }

    /// Where a mode activated now starts from.
    pub(crate) fn start(&self) -> Start {
        Start {
            measured: self.measured(),
            t: self.t,
            yaw: self.yaw_ref,
            limits: self.limits(),
        }
    }

    /// The link clock's time now (see `runtime::clock`): what a heartbeat's and a setpoint's
    /// arrival and their silence are measured on. Vehicle time unless the loop set one.
    pub(crate) fn link_now(&self) -> f64 {
        self.link_t.unwrap_or(self.t)
    }

    /// Sets the link clock's time (None: links are timed on vehicle time, as in lockstep).
    pub fn set_link_time(&mut self, t: Option<f64>) {
        self.link_t = t.filter(|t| t.is_finite());
    }

    /// One step at vehicle time `t` with the estimated position and velocity (earth frame).
    pub fn update(&mut self, t: f64, dt: f64, position: [f64; 3], velocity: [f64; 3]) -> Guidance {
        self.t = t;
        self.position = position;
        self.velocity = velocity;
        self.check_preflight_disarm();
        // Failsafes, most severe first: each may change the mode the next one sees.
        self.run_failsafes();
        self.follow_newest_offboard();
        self.step_mode(Phase::Setpoint, dt);
        self.check_fence();
        let out = self.step_mode(Phase::Plan, dt);
        self.after_step(out);
        self.check_landed_disarm();
        self.guidance()
    }

    /// Steps the active mode if it runs in `phase`, taking its heading and saying a clamp.
    fn step_mode(&mut self, phase: Phase, dt: f64) -> StepOutput {
        if self.guide.phase() != phase {
            return StepOutput::default();
        }
        let input = StepInput {
            t: self.t,
            dt,
            position: self.position,
            velocity: self.velocity,
            measured: self.measured(),
            envelope: &self.settings.envelope,
            home: self.home,
            geofence: &self.geofence,
            yaw: self.yaw_ref,
            setpoint: self.setpoint.map(|(sp, _)| sp),
            attitude_target: self.attitude_target.map(|(a, _)| a),
        };
        let out = self.guide.step(&input);
        if let Guide::Mission(m) = &self.guide {
            let counts = m.jump_counts();
            if counts.len() == self.jump_counts.len() {
                self.jump_counts.copy_from_slice(counts);
            }
        }
        if let Some(y) = out.yaw {
            self.yaw_ref = y;
        }
        if out.clamped {
            self.say_clamped();
        }
        out
    }

    /// What a mode's step means: items reached, the current item, a takeoff, a touchdown, and
    /// the end of its plan.
    fn after_step(&mut self, out: StepOutput) {
        for seq in out.reached {
            self.events.push(Event::ItemReached(seq));
        }
        if let Some(seq) = out.current {
            if seq != self.mission_seq {
                self.mission_seq = seq;
                self.events.push(Event::CurrentItem(seq));
            }
        }
        if self.engaged && self.position[2] > 2.0 * GROUND_ALTITUDE_M {
            self.took_off = true;
        }
        if out.landed && self.engaged {
            // On the ground at the end of a land: motors off, disarm after the delay.
            self.engaged = false;
            self.landed_at = Some(self.t);
            self.touchdown_s = Some(self.t);
            self.text(Severity::Info, "landed");
        }
        if let Some(end_seq) = out.finished {
            self.on_finished(end_seq);
        }
    }

    fn guidance(&self) -> Guidance {
        let position = self.position;
        let reference = if self.engaged {
            self.guide.reference()
        } else {
            Reference::hold([position[0], position[1], 0.0])
        };
        Guidance {
            reference,
            yaw_rad: self.yaw_ref,
            active: self.engaged,
            blind: self.engaged && self.imu_lost && matches!(self.guide, Guide::Descend(_)),
            tilt_rad: match &self.guide {
                Guide::Attitude(a) if self.engaged => Some(a.tilt_rad()),
                _ => None,
            },
        }
    }

    /// Landed state for EXTENDED_SYS_STATE.
    pub fn landed_state(&self) -> LandedState {
        if !self.engaged {
            return LandedState::OnGround;
        }
        let z = self.position[2];
        if let Some(s) = self.guide.landed_state(z, self.settings.takeoff_altitude_m) {
            s
        } else if z < GROUND_ALTITUDE_M {
            LandedState::Takeoff
        } else {
            LandedState::InAir
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::test_support::*;

    /// Steps `s` for `link_s` of link time with vehicle time `speed` times as fast (a paced
    /// SITL at `--speed`), a heartbeat every `heartbeat_s` of link time (0: none); the link
    /// times at which a text containing `needle` was said. `clocks`: vehicle time, link time,
    /// the link time of the last heartbeat.
    fn on_the_link_clock(
        s: &mut Supervisor,
        clocks: &mut (f64, f64, f64),
        speed: f64,
        link_s: f64,
        heartbeat_s: f64,
        needle: &str,
    ) -> Vec<f64> {
        let (dt_link, pos) = (0.004 / speed, s.measured());
        let (end, mut next_hb, mut at) = (clocks.1 + link_s, clocks.1, Vec::new());
        s.set_link_time(Some(clocks.1));
        while clocks.1 < end {
            if heartbeat_s > 0.0 && clocks.1 >= next_hb {
                s.handle(Command::GcsHeard, &ctx());
                clocks.2 = clocks.1;
                next_hb += heartbeat_s;
            }
            clocks.0 += 0.004;
            clocks.1 += dt_link;
            s.set_link_time(Some(clocks.1));
            s.update(clocks.0, 0.004, pos, [0.0; 3]);
            let events: Vec<Event> = s.drain_events().collect();
            at.extend(said(&events, needle).iter().map(|_| clocks.1));
        }
        at
    }

    #[test]
    fn the_datalink_is_timed_on_the_link_clock_at_any_speed() {
        for speed in [10.0, 0.5] {
            let (mut s, _) = hovering();
            // Link time starts far from vehicle time (a paced clock's wall seconds).
            let mut clocks = (12.0, 1000.0, 0.0);
            // A 1 Hz heartbeat for 30 s of link time: never lost (at speed 10 that is 10 s
            // of vehicle time between heartbeats, past COM_DL_LOSS_T's 10 s).
            let lost = on_the_link_clock(&mut s, &mut clocks, speed, 30.0, 1.0, "datalink");
            assert!(lost.is_empty(), "speed {speed}: {lost:?}");
            // Silent: lost within COM_DL_LOSS_T (10 s) of link time, once.
            let heard = clocks.2;
            let lost = on_the_link_clock(&mut s, &mut clocks, speed, 12.0, 0.0, "datalink lost");
            let [at] = lost[..] else {
                panic!("speed {speed}: {lost:?}")
            };
            let silent = at - heard;
            assert!((10.0..10.05).contains(&silent), "speed {speed}: {silent}");
        }
    }

    #[test]
    fn offboard_setpoints_are_timed_on_the_link_clock() {
        let (mut s, _) = hovering();
        let sp = Setpoint {
            velocity_m_s: Some([0.0; 3]),
            ..Default::default()
        };
        let mut clocks = (12.0, 500.0, 0.0);
        s.set_link_time(Some(clocks.1));
        s.handle(Command::Setpoint(sp), &ctx());
        assert_eq!(
            s.handle(Command::SetMode(FlightMode::Offboard), &ctx()),
            Reply::Accepted
        );
        // At speed 10: 0.9 s of link time (9 s of vehicle time) without a new setpoint is
        // within COM_OF_LOSS_T (1 s); 0.2 s more is not.
        let lost = on_the_link_clock(&mut s, &mut clocks, 10.0, 0.9, 0.0, "offboard");
        assert!(lost.is_empty(), "{lost:?}");
        assert_eq!(s.mode(), FlightMode::Offboard);
        let lost = on_the_link_clock(
            &mut s,
            &mut clocks,
            10.0,
            0.2,
            0.0,
            "offboard setpoints lost",
        );
        assert_eq!(lost.len(), 1, "{lost:?}");
        assert!((lost[0] - 501.0).abs() < 0.01, "{lost:?}");
    }

    #[test]
    fn a_reboot_keeps_the_settings_and_the_mission_and_forgets_the_flight() {
        let (mut s, _) = hovering();
        s.handle(Command::SetMission(vec![wp([1.0, 0.0, 1.0])]), &ctx());
        s.handle(Command::SetHome(None), &ctx());
        let r = s.rebooted();
        assert_eq!(r.settings(), s.settings());
        assert_eq!(r.mission_len(), 1);
        assert_eq!(r.mission_state(), MissionState::NotStarted);
        assert!(!r.armed());
        assert_eq!(r.home(), [0.0; 3]);
        assert_eq!(r.mode(), FlightMode::Hold);
    }
}
