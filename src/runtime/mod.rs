//! The flight runtime: the fixed-rate control loop around the pure flight controller, with its
//! clock, timing statistics, HAL and supervisor. No MAVLink here: the bridge talks to the loop
//! with the types of this module, through bounded channels, so no I/O can ever block a step.
//!
//! # Layout
//! - [`clock`]: when a step runs on the wall ([`PacedClock`] real time x speed, on the monotonic
//!   clock; [`LockstepClock`] for tests). Vehicle time is always `k * period`.
//! - [`timing`]: wake-up jitter, compute time and overruns in fixed-size histograms.
//! - [`hal`]: [`FlightHal`], the device traits plus what a loop needs (the simulator implements it).
//! - [`supervisor`]: [`Supervisor`], one vehicle's commander and navigator composed: the state
//!   they share and one step of guidance (pure).
//! - [`commander`]: arming and its checks, the mode state machine, the bridge's commands, and
//!   failsafe arbitration (datalink, offboard, position, IMU, battery, geofence; the FTC's
//!   health decision: land, or an emergency descent when hover is impossible).
//! - [`navigator`]: the guidance modes behind one trait (hold, takeoff, land, return to
//!   launch, reposition, mission, offboard, orbit, emergency descent), each stepping a
//!   reference.
//! - [`envelope`] and [`geofence`]: the speed limits and cylinder fence around home, and the
//!   plan geofence of zones.
//! - [`failsafe`]: the failsafe settings (PX4's parameters) and the actions they choose (pure).
//! - [`vehicle`]: [`Vehicle`], one control step (`step`) and the paced loop (`run`), publishing
//!   [`Telemetry`] and [`Event`]s and taking [`Request`]s. Lockstep flights
//!   (`flight::fly`) drive the same `step` one period after another on [`lockstep_channels`].
//!
//! Frames: the stack's earth frame (x forward/north, y left, z up) throughout.

pub mod clock;
pub mod commander;
pub mod devices;
pub mod envelope;
pub mod failsafe;
pub mod flightlog;
pub mod geofence;
pub mod hal;
pub mod navigator;
pub mod supervisor;
#[cfg(test)]
mod test_support;
pub mod timing;
pub mod vehicle;

pub use clock::{Clock, LockstepClock, PacedClock};
pub use devices::{DeviceHal, NoBattery};
pub use envelope::Envelope;
pub use failsafe::FailsafeSettings;
pub use geofence::{Geofence, Zone};
pub use hal::{FlightHal, HalKind, InjectError, SimulatedHal, Truth};
pub use navigator::RtlSettings;
pub use supervisor::{AutoSpeeds, SensorState, Supervisor, VehicleSettings};
pub use timing::{LoopTiming, TimingSummary};
pub use vehicle::{lockstep_channels, LockstepLinks};
pub use vehicle::{LogSample, Vehicle, VehicleChannels, VehicleLinks};

use crate::config::Config;
use crate::flight::FlightController;
use crate::ftc::{FtcStrategy, HealthStatus, StrategyKind};
use octoftc_hal::{EscSample, MOTORS};
use octoftc_mission::MissionItem;

/// Flight modes (the bridge maps them to PX4's custom modes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightMode {
    /// Hold the position (PX4 AUTO.LOITER). The mode after boot and after a takeoff.
    Hold,
    /// Position control without sticks: holds the position (PX4 POSCTL).
    Position,
    /// Altitude control without sticks: holds the position (PX4 ALTCTL).
    Altitude,
    /// Climb to the takeoff altitude, then hold (PX4 AUTO.TAKEOFF).
    Takeoff,
    /// Descend where it is and disarm on the ground (PX4 AUTO.LAND).
    Land,
    /// Fly back above home at the current altitude (at least the RTL altitude), land, disarm.
    ReturnToLaunch,
    /// Fly the uploaded mission (PX4 AUTO.MISSION).
    Mission,
    /// Follow offboard setpoints: position/velocity ([`Setpoint`]) or attitude
    /// ([`AttitudeTarget`]) (PX4 OFFBOARD).
    Offboard,
    /// Emergency descent (PX4 DESCEND, reported as AUTO.LAND as PX4 does): level, x/y given up
    /// (no position hold, the horizontal velocity is not fought), down at a fixed rate
    /// ([`VehicleSettings::descend_speed_m_s`]); motors off on touchdown. Entered when health
    /// says the remaining motors cannot hover.
    Descend,
    /// Circle a point (MAV_CMD_DO_ORBIT; PX4's Orbit, reported as POSCTL sub-mode ORBIT).
    Orbit,
}

/// Where the nose points while orbiting (MAVLink ORBIT_YAW_BEHAVIOUR).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OrbitYaw {
    /// Nose to the centre (0, PX4's default).
    FaceCentre,
    /// The heading when the orbit started (1; also 2 "uncontrolled" and 4 "RC", which this
    /// stack has no use for: it always controls yaw and takes no RC).
    Hold,
    /// Along the direction of travel (3).
    Tangent,
}

/// A DO_ORBIT request, in MAVLink's terms (earth frame, z up). `None`: PX4's "NaN" (the centre
/// and altitude where the vehicle is; radius, speed and yaw those of the orbit being flown, or
/// the defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitRequest {
    pub centre_m: Option<[f64; 2]>,
    pub altitude_m: Option<f64>,
    /// m; its sign is the direction, positive clockwise seen from above (as PX4 reads it).
    pub radius_m: Option<f64>,
    /// Speed along the circle, m/s; a negative speed reverses the direction again.
    pub speed_m_s: Option<f64>,
    pub yaw: Option<OrbitYaw>,
}

/// What the supervisor did about the FTC's health decision (PX4's failsafe actions).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Failsafe {
    /// Health said land (little margin, or two axes tied together): a normal landing where it
    /// is, x/y held (PX4 AUTO.LAND).
    Land,
    /// Health said hover is impossible: an emergency descent that spends what thrust is left on
    /// attitude and a fixed sink rate, not on x/y ([`FlightMode::Descend`], PX4 DESCEND).
    Descend,
}

/// Landed state (EXTENDED_SYS_STATE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LandedState {
    OnGround,
    InAir,
    Takeoff,
    Landing,
}

/// Mission progress (MISSION_CURRENT's mission_state).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MissionState {
    NoMission,
    NotStarted,
    Active,
    Paused,
    Complete,
}

/// A position/velocity/yaw setpoint for offboard flight (earth frame, z up). `None` fields are
/// not controlled by the setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Setpoint {
    pub position_m: Option<[f64; 3]>,
    pub velocity_m_s: Option<[f64; 3]>,
    pub yaw_rad: Option<f64>,
    /// Yaw rate, rad/s (counter-clockwise seen from above); flown only without `yaw_rad`, as
    /// PX4 does when both are given (the yaw wins).
    pub yaw_rate_rad_s: Option<f64>,
}

/// An attitude setpoint for offboard flight (SET_ATTITUDE_TARGET), flown with the position
/// loop bypassed. Angles in the stack's frames (ZYX, FLU body in the z-up earth frame), rad.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AttitudeTarget {
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    /// Collective thrust 0..1, 0.5 hovers (PX4's MPC_THR_HOVER default); None keeps the
    /// altitude.
    pub thrust: Option<f64>,
}

/// The motors a failure injection acts on: one (1..=8), or all of them (MAV_CMD_INJECT_FAILURE's
/// instance 0, "0 to signal all").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motors {
    One(usize),
    All,
}

impl Motors {
    /// The motor numbers, in order.
    pub fn list(&self) -> Vec<usize> {
        match *self {
            Motors::One(m) => vec![m],
            Motors::All => (1..=octoftc_hal::MOTORS).collect(),
        }
    }
}

impl std::fmt::Display for Motors {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Motors::One(m) => write!(f, "motor {m}"),
            Motors::All => f.write_str("all motors"),
        }
    }
}

/// What the bridge asks of the vehicle.
pub enum Command {
    /// Arm; `force` skips the pre-arm checks (not the crash check).
    Arm {
        force: bool,
    },
    /// Disarm; in the air only with `force` (the motors stop).
    Disarm {
        force: bool,
    },
    /// Take off to this altitude above home, m (None: the takeoff altitude setting).
    Takeoff {
        altitude_m: Option<f64>,
    },
    Land,
    ReturnToLaunch,
    SetMode(FlightMode),
    /// Start the mission at item `first` (MISSION_START / mode change to mission).
    StartMission {
        first: Option<usize>,
    },
    /// Make `seq` the current mission item (flown from there if the mission is active).
    SetCurrentMissionItem(usize),
    /// Replace the mission (already validated; one item per MAVLink item).
    SetMission(Vec<MissionItem>),
    /// Replace the plan geofence (already validated; empty clears it).
    SetGeofence(Geofence),
    /// Replace the rally points (earth frame, m; empty clears them).
    SetRally(Vec<[f64; 3]>),
    /// Cruise speed, m/s, from now on.
    ChangeSpeed(f64),
    /// Make motor 1..=8, or all, fail: effectiveness 0 stops it, 0 < l < 1 is a partial loss.
    InjectMotorFailure {
        motors: Motors,
        effectiveness: f64,
    },
    /// Undo an injected failure of motor 1..=8, or of all.
    RestoreMotor {
        motors: Motors,
    },
    /// An offboard setpoint (this or an attitude target is needed before switching to
    /// offboard).
    Setpoint(Setpoint),
    /// An offboard attitude setpoint.
    AttitudeTarget(AttitudeTarget),
    /// Switch the FTC strategy at once (in flight too); built off the loop.
    SetStrategy(Box<dyn FtcStrategy>),
    /// A controller built with new gains or FDI thresholds: takes over at the next disarmed step.
    ReplaceController(Box<FlightController>),
    /// New supervisor settings (takeoff altitude, disarm delays...).
    SetSettings(Box<VehicleSettings>),
    /// Fly to a point and hold there (DO_REPOSITION, DO_CHANGE_ALTITUDE); `None` parts keep
    /// the current value. `change_mode`: switch to Hold (else only taken while in Hold).
    Reposition {
        xy_m: Option<[f64; 2]>,
        altitude_m: Option<f64>,
        yaw_rad: Option<f64>,
        speed_m_s: Option<f64>,
        change_mode: bool,
    },
    /// Circle a point (DO_ORBIT).
    Orbit(OrbitRequest),
    /// Move home (DO_SET_HOME): `None` is the current position.
    SetHome(Option<[f64; 3]>),
    /// DO_PAUSE_CONTINUE: pause (hold) or continue the mission.
    PauseContinue {
        pause: bool,
    },
    /// Spin motor 1..=8 at `speed_rad_s` (0 stops the test) for `duration_s`, the others
    /// stopped; disarmed only (DO_MOTOR_TEST).
    MotorTest {
        motor: usize,
        speed_rad_s: f64,
        duration_s: f64,
    },
    /// Restart the vehicle's state as a power cycle would (disarmed only): a fresh HAL where
    /// the loop has one to give, this controller (built from the parameters in force), the
    /// supervisor from its settings, the mission kept.
    Reboot(Box<FlightController>),
    /// The parameters changed what the controller is built from: the vehicle builds what
    /// `then` needs from `config` and `strategy` off the loop (a controller takes longer than a
    /// step), then takes it as the command `then` names. Answered as that command is (a
    /// strategy: as its switch).
    Rebuild {
        config: Box<Config>,
        strategy: StrategyKind,
        then: Rebuild,
    },
    /// Stop the control loop (and so the SITL) shortly after the acknowledgement; disarmed only.
    Shutdown,
    /// A ground control station's HEARTBEAT arrived (the datalink failsafe counts from the
    /// last one). Sent without a reply, at most once per bridge tick.
    GcsHeard,
}

impl std::fmt::Debug for Command {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Command::Arm { force } => write!(f, "Arm {{ force: {force} }}"),
            Command::Disarm { force } => write!(f, "Disarm {{ force: {force} }}"),
            Command::Takeoff { altitude_m } => {
                write!(f, "Takeoff {{ altitude_m: {altitude_m:?} }}")
            }
            Command::Land => write!(f, "Land"),
            Command::ReturnToLaunch => write!(f, "ReturnToLaunch"),
            Command::SetMode(m) => write!(f, "SetMode({m:?})"),
            Command::StartMission { first } => write!(f, "StartMission {{ first: {first:?} }}"),
            Command::SetCurrentMissionItem(s) => write!(f, "SetCurrentMissionItem({s})"),
            Command::SetMission(items) => write!(f, "SetMission({} items)", items.len()),
            Command::SetGeofence(g) => write!(f, "SetGeofence({} zones)", g.zones.len()),
            Command::SetRally(r) => write!(f, "SetRally({} points)", r.len()),
            Command::ChangeSpeed(v) => write!(f, "ChangeSpeed({v})"),
            Command::InjectMotorFailure {
                motors,
                effectiveness,
            } => {
                write!(
                    f,
                    "InjectMotorFailure {{ motors: {motors:?}, effectiveness: {effectiveness} }}"
                )
            }
            Command::RestoreMotor { motors } => write!(f, "RestoreMotor {{ motors: {motors:?} }}"),
            Command::Setpoint(s) => write!(f, "Setpoint({s:?})"),
            Command::AttitudeTarget(a) => write!(f, "AttitudeTarget({a:?})"),
            Command::SetStrategy(s) => write!(f, "SetStrategy({})", s.kind()),
            Command::ReplaceController(c) => write!(f, "ReplaceController({})", c.strategy()),
            Command::SetSettings(s) => write!(f, "SetSettings({s:?})"),
            Command::GcsHeard => write!(f, "GcsHeard"),
            Command::Reposition {
                xy_m,
                altitude_m,
                yaw_rad,
                speed_m_s,
                change_mode,
            } => write!(
                f,
                "Reposition {{ xy_m: {xy_m:?}, altitude_m: {altitude_m:?}, yaw_rad: {yaw_rad:?}, speed_m_s: {speed_m_s:?}, change_mode: {change_mode} }}"
            ),
            Command::Orbit(o) => write!(f, "Orbit({o:?})"),
            Command::SetHome(p) => write!(f, "SetHome({p:?})"),
            Command::PauseContinue { pause } => write!(f, "PauseContinue {{ pause: {pause} }}"),
            Command::MotorTest {
                motor,
                speed_rad_s,
                duration_s,
            } => write!(
                f,
                "MotorTest {{ motor: {motor}, speed_rad_s: {speed_rad_s}, duration_s: {duration_s} }}"
            ),
            Command::Reboot(_) => write!(f, "Reboot"),
            Command::Rebuild { strategy, then, .. } => {
                write!(f, "Rebuild {{ strategy: {strategy}, then: {then:?} }}")
            }
            Command::Shutdown => write!(f, "Shutdown"),
        }
    }
}

/// What a [`Command::Rebuild`] builds, and the command it becomes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rebuild {
    /// New gains or FDI thresholds: a controller that takes over at the next disarmed step
    /// ([`Command::ReplaceController`]).
    Controller,
    /// Another FTC strategy: switched at once, in flight too ([`Command::SetStrategy`]), and a
    /// controller with it for the next disarmed step.
    Strategy,
    /// A reboot ([`Command::Reboot`]) with a controller built from the configuration.
    Reboot,
}

/// The vehicle's answer to a [`Command`].
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    Accepted,
    /// Refused, with the reason (said to the user).
    Denied(String),
    /// Could not be done right now (busy); the same request may work later.
    TemporarilyRejected(String),
}

/// A command and where its answer goes.
pub struct Request {
    pub command: Command,
    pub reply: Option<tokio::sync::oneshot::Sender<Reply>>,
}

impl Request {
    pub fn new(command: Command) -> (Self, tokio::sync::oneshot::Receiver<Reply>) {
        let (tx, rx) = tokio::sync::oneshot::channel();
        (
            Self {
                command,
                reply: Some(tx),
            },
            rx,
        )
    }
}

/// Severity of an [`Event::Text`], as MAVLink's MAV_SEVERITY (0 emergency .. 7 debug).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum Severity {
    Emergency = 0,
    Alert = 1,
    Critical = 2,
    Error = 3,
    Warning = 4,
    Notice = 5,
    Info = 6,
}

/// Something that happened in the loop, to tell the ground (rare: never per step).
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// A message for the operator (STATUSTEXT).
    Text(Severity, String),
    /// Mission item `seq` was reached (MISSION_ITEM_REACHED).
    ItemReached(usize),
    /// The current mission item changed (MISSION_CURRENT at once).
    CurrentItem(usize),
    /// Remaining control authority after an FDI decision (NAMED_VALUE_FLOAT).
    Health(HealthStatus),
    /// Home moved (HOME_POSITION at once, as PX4 sends it).
    HomeChanged,
}

/// What the loop publishes after every step (a copy; the bridge samples it at its own rates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    /// Vehicle time, s.
    pub time_s: f64,
    pub step: u64,
    pub armed: bool,
    pub mode: FlightMode,
    pub landed: LandedState,
    /// Estimated position, m, and velocity, m/s (earth frame, z up).
    pub position_m: [f64; 3],
    pub velocity_m_s: [f64; 3],
    /// Attitude [roll, pitch, yaw], rad, and body rates, rad/s (z-up frames).
    pub attitude_rad: [f64; 3],
    pub rates_rad_s: [f64; 3],
    /// Reference position being tracked, m.
    pub reference_m: [f64; 3],
    /// Home (the launch point), m.
    pub home_m: [f64; 3],
    /// A position fix has arrived.
    pub position_ok: bool,
    /// The IMU sample is fresh (FS_IMU_LOSS_T).
    pub imu_ok: bool,
    /// Every motor's ESC telemetry is fresh (FS_ESC_LOSS_T).
    pub esc_ok: bool,
    /// Commanded rotor speeds, rad/s.
    pub motor_command_rad_s: [f64; MOTORS],
    /// Some motor was at a limit (0 or F_max) in this step's allocation.
    pub saturated: bool,
    /// ESC telemetry (measured current and speed).
    pub esc: [EscSample; MOTORS],
    /// The FDI's declared effectiveness of each motor (1 healthy, 0 failed).
    pub fdi_effectiveness: [f64; MOTORS],
    /// Motors the FDI declared failed.
    pub motor_failed: [bool; MOTORS],
    pub strategy: StrategyKind,
    pub health: Option<HealthStatus>,
    /// Mission: current item (MAVLink seq), item count, state.
    pub mission_seq: usize,
    pub mission_count: usize,
    pub mission_state: MissionState,
    /// Battery: voltage, V; current, A; remaining, 0..1.
    pub battery_v: f64,
    pub battery_a: f64,
    pub battery_remaining: f64,
    pub crashed: bool,
    /// Loop timing: since the start, and over the last report window.
    pub timing: TimingSummary,
    pub timing_window: TimingSummary,
    /// Requests waiting to be taken by the loop, and requests it dropped for lack of room.
    pub pending_requests: usize,
}
