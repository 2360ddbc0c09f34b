//! The parameter table: every parameter the stack serves, in the order it serves them (the
//! index of a parameter is its place in [`PARAMS`]), each with what a ground station shows of
//! it (type, group, default, range, unit, decimal places, descriptions, enum labels, bitmask
//! bits) and where its value lives in the [`Model`].
//!
//! Names, units and labels of PX4's parameters are PX4's, so that QGroundControl and MAVSDK
//! read them as they read PX4's; where this stack refuses some of PX4's values, `values` lists
//! only the ones it accepts. A parameter this vehicle cannot change (no magnetometer, no RC) is
//! fixed at its honest value (the `fixed` entries at the end).

use super::Model;
use crate::ftc::StrategyKind;
use crate::runtime::AutoSpeeds;

/// Types a parameter can have (MAVLink MAV_PARAM_TYPE numbering in [`ParamType::mav_code`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamType {
    Int32,
    Real32,
}

impl ParamType {
    /// MAV_PARAM_TYPE: INT32 = 6, REAL32 = 9.
    pub fn mav_code(self) -> u8 {
        match self {
            ParamType::Int32 => 6,
            ParamType::Real32 => 9,
        }
    }

    pub fn from_mav_code(code: u8) -> Option<Self> {
        match code {
            6 => Some(ParamType::Int32),
            9 => Some(ParamType::Real32),
            _ => None,
        }
    }
}

/// What a change of the parameter does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Effect {
    /// Rebuilds the flight controller; the new one takes over at the next disarmed step.
    Controller,
    /// Switches the FTC strategy at once, in flight too.
    Strategy,
    /// New supervisor settings, at once.
    Settings,
    /// Read by the MAVLink bridge itself, at once.
    Bridge,
    /// Takes effect at the next start (QGroundControl's "reboot required").
    Restart,
}

/// Where a ground station files a parameter (QGroundControl's parameter groups; PX4's group
/// for PX4's parameters).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Group {
    Ftc,
    Fdi,
    SlidingMode,
    PositionControl,
    Allocation,
    Multiplexing,
    Adaptive,
    ControlLoop,
    Trajectory,
    Mission,
    ReturnMode,
    Commander,
    Failsafe,
    Battery,
    MulticopterPosition,
    Geofence,
    System,
    Mavlink,
    Logging,
    Sensors,
    SensorCalibration,
    RadioCalibration,
    CameraTrigger,
    Uavcan,
    CollisionPrevention,
    RadioSwitches,
}

impl Group {
    /// The group's name as a ground station shows it.
    pub fn label(self) -> &'static str {
        match self {
            Group::Ftc => "FTC",
            Group::Fdi => "FDI",
            Group::SlidingMode => "Sliding Mode Control",
            Group::PositionControl => "Position Control",
            Group::Allocation => "Control Allocation",
            Group::Multiplexing => "Multiplexing",
            Group::Adaptive => "Adaptive Control",
            Group::ControlLoop => "Control Loop",
            Group::Trajectory => "Trajectory",
            Group::Mission => "Mission",
            Group::ReturnMode => "Return Mode",
            Group::Commander => "Commander",
            Group::Failsafe => "Failsafe",
            Group::Battery => "Battery Calibration",
            Group::MulticopterPosition => "Multicopter Position Control",
            Group::Geofence => "Geofence",
            Group::System => "System",
            Group::Mavlink => "MAVLink",
            Group::Logging => "Logging",
            Group::Sensors => "Sensors",
            Group::SensorCalibration => "Sensor Calibration",
            Group::RadioCalibration => "Radio Calibration",
            Group::CameraTrigger => "Camera trigger",
            Group::Uavcan => "UAVCAN",
            Group::CollisionPrevention => "Collision Prevention",
            Group::RadioSwitches => "Radio Switches",
        }
    }
}

/// Where the value of a parameter lives.
#[derive(Debug, Clone, Copy)]
pub(super) enum Access {
    /// Nowhere: a fact of this vehicle, always the parameter's default (see `fixed`).
    Fixed,
    /// A field of the [`Model`], read and written as an f64 (see `at!`).
    Model {
        get: fn(&Model) -> f64,
        set: fn(&mut Model, f64),
    },
}

/// One parameter.
#[derive(Debug, Clone, Copy)]
pub struct ParamDef {
    /// At most 16 characters (MAVLink's param_id).
    pub name: &'static str,
    pub kind: ParamType,
    pub group: Group,
    /// The built-in value: what a default [`Model`] reads (a configuration file may give the
    /// vehicle another, which `ParamStore::default_value` then reports).
    pub default: f64,
    pub min: f64,
    pub max: f64,
    /// As PX4 writes units ("m/s^2", "norm"); empty: none.
    pub unit: &'static str,
    /// Decimal places a ground station shows (every default and range end has at most these).
    pub decimals: u8,
    /// One line: what the parameter is.
    pub short: &'static str,
    /// What the short description leaves out (may be empty).
    pub long: &'static str,
    /// An enumerated parameter's accepted values with their labels; empty: not enumerated.
    pub values: &'static [(i32, &'static str)],
    /// A bitmask parameter's bits (bit number, name); empty: not a bitmask.
    pub bits: &'static [(u8, &'static str)],
    /// What a change does; [`Effect::Restart`] is "reboot required".
    pub effect: Effect,
    pub(super) access: Access,
}

impl ParamDef {
    /// A parameter that only describes the vehicle (the `fixed` entries of the table).
    pub fn is_fixed(&self) -> bool {
        matches!(self.access, Access::Fixed)
    }

    /// Whether it is written to the parameter file (not volatile, not fixed).
    pub fn is_saved(&self) -> bool {
        !self.is_fixed() && !VOLATILE.contains(&self.name)
    }

    /// Whether a change takes effect only at the next start.
    pub fn reboot_required(&self) -> bool {
        self.effect == Effect::Restart
    }

    /// The value in `model`.
    pub fn read(&self, model: &Model) -> f64 {
        match self.access {
            Access::Fixed => self.default,
            Access::Model { get, .. } => get(model),
        }
    }

    /// Writes `value` into `model` (unchecked: see `ParamStore::set`).
    pub(super) fn write(&self, model: &mut Model, value: f64) {
        if let Access::Model { set, .. } = self.access {
            set(model, value);
        }
    }
}

/// Parameters that are never written to the parameter file (a restart clears them).
pub const VOLATILE: &[&str] = &["SYS_FAILURE_EN"];

/// Our parameters that QGroundControl's PX4 metadata marks volatile (left out of `_HASH_CHECK`).
pub(crate) const QGC_VOLATILE: &[&str] = &["SENS_DPRES_OFF"];

/// The accessors of a field of the [`Model`]: `at!(config.gains.epsilon)` for an f64,
/// `at!(u8 settings.envelope.fence_action)` for a code, `at!(bool failure_injection)` for a
/// flag (set from 0.5 up).
macro_rules! at {
    (u8 $($path:tt)+) => {
        Access::Model {
            get: |m: &Model| f64::from(m.$($path)+),
            set: |m: &mut Model, v: f64| m.$($path)+ = v as u8,
        }
    };
    (bool $($path:tt)+) => {
        Access::Model {
            get: |m: &Model| if m.$($path)+ { 1.0 } else { 0.0 },
            set: |m: &mut Model, v: f64| m.$($path)+ = v >= 0.5,
        }
    };
    ($($path:tt)+) => {
        Access::Model {
            get: |m: &Model| m.$($path)+,
            set: |m: &mut Model, v: f64| m.$($path)+ = v,
        }
    };
}

/// What the entries below start from: each gives every field but `values` and `bits` (which it
/// gives where they apply) and, when [`fixed`], `min`, `max`, `effect` and `access`.
const PLAIN: ParamDef = ParamDef {
    name: "",
    kind: ParamType::Real32,
    group: Group::System,
    default: 0.0,
    min: 0.0,
    max: 0.0,
    unit: "",
    decimals: 0,
    short: "",
    long: "",
    values: &[],
    bits: &[],
    effect: Effect::Restart,
    access: Access::Fixed,
};

/// A parameter of PX4's that describes this vehicle and that it cannot change: QGroundControl
/// reads these at connect without checking they exist (a missing one pops "Parameters are
/// missing from firmware" and marks the vehicle as not set up). Setting its own value is
/// accepted; any other is refused as fixed. Never saved (an upgrade may change it). Its range
/// is its one value, its value is its default.
const fn fixed(p: ParamDef) -> ParamDef {
    ParamDef {
        min: p.default,
        max: p.default,
        effect: Effect::Bridge,
        access: Access::Fixed,
        ..p
    }
}

const DISABLED_ENABLED: &[(i32, &str)] = &[(0, "Disabled"), (1, "Enabled")];

/// The guided flight speeds a model flies (PX4's where the model has none).
fn auto(m: &Model) -> AutoSpeeds {
    m.settings.auto_speeds.unwrap_or(AutoSpeeds::PX4)
}

fn auto_mut(m: &mut Model) -> &mut AutoSpeeds {
    m.settings.auto_speeds.get_or_insert(AutoSpeeds::PX4)
}

fn strategy_code(s: StrategyKind) -> f64 {
    match s {
        StrategyKind::Stsmc => 0.0,
        StrategyKind::Multiplexing => 1.0,
        StrategyKind::Adaptive => 2.0,
    }
}

fn strategy_of(v: f64) -> StrategyKind {
    match v as i64 {
        1 => StrategyKind::Multiplexing,
        2 => StrategyKind::Adaptive,
        _ => StrategyKind::Stsmc,
    }
}

/// The parameter table; the index of a parameter is its place here (dense and stable).
pub static PARAMS: &[ParamDef] = &[
    ParamDef {
        name: "FTC_MODE",
        kind: ParamType::Int32,
        group: Group::Ftc,
        default: 0.0,
        min: 0.0,
        max: 2.0,
        unit: "",
        decimals: 0,
        short: "FTC strategy",
        long: "The fault-tolerant control law flown; changes in flight too.",
        values: &[(0, "STSMC"), (1, "Multiplexing"), (2, "Adaptive (ASMCA)")],
        effect: Effect::Strategy,
        access: Access::Model {
            get: |m| strategy_code(m.strategy),
            set: |m, v| m.strategy = strategy_of(v),
        },
        ..PLAIN
    },
    ParamDef {
        name: "FDI_DROP_RATIO",
        kind: ParamType::Real32,
        group: Group::Fdi,
        default: 0.8,
        min: 0.05,
        max: 0.99,
        unit: "",
        decimals: 2,
        short: "Current drop that means a complete failure",
        long: "A motor whose measured current falls below (1 - this) of the expected current \
               has failed completely (a fraction of expected; the paper's 0.8, an 80 % drop).",
        effect: Effect::Controller,
        access: at!(config.fdi.current_drop_ratio),
        ..PLAIN
    },
    ParamDef {
        name: "FDI_CONFIRM_S",
        kind: ParamType::Real32,
        group: Group::Fdi,
        default: 0.02,
        min: 0.0,
        max: 5.0,
        unit: "s",
        decimals: 2,
        short: "How long the current drop must last before a failure is declared",
        long: "Two telemetry samples by default, so that a single noise sample cannot decide.",
        effect: Effect::Controller,
        access: at!(config.fdi.confirmation_time_s),
        ..PLAIN
    },
    ParamDef {
        name: "FDI_PART_THR",
        kind: ParamType::Real32,
        group: Group::Fdi,
        default: 0.85,
        min: 0.0,
        max: 1.0,
        unit: "",
        decimals: 2,
        short: "Effectiveness below which a partial fault is declared",
        long: "The estimated effectiveness of a motor (1: as modelled).",
        effect: Effect::Controller,
        access: at!(config.fdi.partial_threshold),
        ..PLAIN
    },
    ParamDef {
        name: "FDI_PART_CONF_S",
        kind: ParamType::Real32,
        group: Group::Fdi,
        default: 1.0,
        min: 0.0,
        max: 60.0,
        unit: "s",
        decimals: 1,
        short: "How long a partial fault must last before it is declared",
        long: "The effectiveness estimate must stay below FDI_PART_THR this long.",
        effect: Effect::Controller,
        access: at!(config.fdi.partial_confirmation_s),
        ..PLAIN
    },
    ParamDef {
        name: "FDI_MIN_CUR_A",
        kind: ParamType::Real32,
        group: Group::Fdi,
        default: 1.0,
        min: 0.0,
        max: 100.0,
        unit: "A",
        decimals: 1,
        short: "Expected current below which a motor is not judged",
        long: "A motor at idle or commanded off draws too little current to judge.",
        effect: Effect::Controller,
        access: at!(config.fdi.min_expected_current_a),
        ..PLAIN
    },
    ParamDef {
        name: "FDI_RUN_RATIO",
        kind: ParamType::Real32,
        group: Group::Fdi,
        default: 0.9,
        min: 0.2,
        max: 0.99,
        unit: "",
        decimals: 2,
        short: "Rotor speed ratio that means still turning (current sensor fault)",
        long: "A rotor at this fraction of its commanded speed or more runs as commanded: a \
               vanished current is then a current sensor fault, not a motor failure.",
        effect: Effect::Controller,
        access: at!(config.fdi.running_speed_ratio),
        ..PLAIN
    },
    ParamDef {
        name: "FDI_SENS_TAU_S",
        kind: ParamType::Real32,
        group: Group::Fdi,
        default: 0.311,
        min: 0.001,
        max: 10.0,
        unit: "s",
        decimals: 3,
        short: "Current sensor time constant of the FDI model",
        long: "The time constant of the measured current's response to a change of the motor \
               current (0.31 s reproduces the paper's Fig. 3).",
        effect: Effect::Controller,
        access: at!(config.fdi.current_sensor_time_constant_s),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_LAM_Z",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 3.0,
        min: 0.01,
        max: 1000.0,
        unit: "1/s",
        decimals: 2,
        short: "Sliding surface lambda, altitude",
        long: "The paper's eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.lambda[0]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_LAM_R",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 5.0,
        min: 0.01,
        max: 1000.0,
        unit: "1/s",
        decimals: 2,
        short: "Sliding surface lambda, roll",
        long: "The paper's eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.lambda[1]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_LAM_P",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 5.0,
        min: 0.01,
        max: 1000.0,
        unit: "1/s",
        decimals: 2,
        short: "Sliding surface lambda, pitch",
        long: "The paper's eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.lambda[2]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_LAM_Y",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 4.0,
        min: 0.01,
        max: 1000.0,
        unit: "1/s",
        decimals: 2,
        short: "Sliding surface lambda, yaw",
        long: "The paper's eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.lambda[3]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_K_Z",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 3.0,
        min: 0.01,
        max: 1000.0,
        unit: "1/s^2",
        decimals: 2,
        short: "Integral gain k, altitude",
        long: "The paper's eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.k[0]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_K_R",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 4.0,
        min: 0.01,
        max: 1000.0,
        unit: "1/s^2",
        decimals: 2,
        short: "Integral gain k, roll",
        long: "The paper's eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.k[1]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_K_P",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 4.0,
        min: 0.01,
        max: 1000.0,
        unit: "1/s^2",
        decimals: 2,
        short: "Integral gain k, pitch",
        long: "The paper's eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.k[2]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_K_Y",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 5.0,
        min: 0.01,
        max: 1000.0,
        unit: "1/s^2",
        decimals: 2,
        short: "Integral gain k, yaw",
        long: "The paper's eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.k[3]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_KSW_Z",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 6.0,
        min: 0.01,
        max: 1000.0,
        unit: "",
        decimals: 2,
        short: "Switching gain K, altitude",
        long: "The gain of the switching term sat(s/eps) of eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.switching[0]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_KSW_R",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 5.0,
        min: 0.01,
        max: 1000.0,
        unit: "",
        decimals: 2,
        short: "Switching gain K, roll",
        long: "The gain of the switching term sat(s/eps) of eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.switching[1]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_KSW_P",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 5.0,
        min: 0.01,
        max: 1000.0,
        unit: "",
        decimals: 2,
        short: "Switching gain K, pitch",
        long: "The gain of the switching term sat(s/eps) of eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.switching[2]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_KSW_Y",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 6.0,
        min: 0.01,
        max: 1000.0,
        unit: "",
        decimals: 2,
        short: "Switching gain K, yaw",
        long: "The gain of the switching term sat(s/eps) of eq. (58).",
        effect: Effect::Controller,
        access: at!(config.gains.switching[3]),
        ..PLAIN
    },
    ParamDef {
        name: "SMC_EPS",
        kind: ParamType::Real32,
        group: Group::SlidingMode,
        default: 0.15,
        min: 0.001,
        max: 100.0,
        unit: "",
        decimals: 3,
        short: "Boundary layer epsilon of sat(s/eps)",
        long: "Inside the boundary layer the switching term is linear in s, which avoids \
               chattering.",
        effect: Effect::Controller,
        access: at!(config.gains.epsilon),
        ..PLAIN
    },
    ParamDef {
        name: "POS_LAM",
        kind: ParamType::Real32,
        group: Group::PositionControl,
        default: 1.2,
        min: 0.0,
        max: 100.0,
        unit: "1/s",
        decimals: 2,
        short: "Position loop lambda",
        long: "The x/y position loop has the paper's integral sliding surface (not given by \
               the paper).",
        effect: Effect::Controller,
        access: at!(config.position.lambda),
        ..PLAIN
    },
    ParamDef {
        name: "POS_K",
        kind: ParamType::Real32,
        group: Group::PositionControl,
        default: 0.6,
        min: 0.0,
        max: 100.0,
        unit: "1/s^2",
        decimals: 2,
        short: "Position loop integral gain",
        long: "",
        effect: Effect::Controller,
        access: at!(config.position.k),
        ..PLAIN
    },
    ParamDef {
        name: "POS_KSW",
        kind: ParamType::Real32,
        group: Group::PositionControl,
        default: 0.4,
        min: 0.0,
        max: 100.0,
        unit: "m/s^2",
        decimals: 2,
        short: "Position loop switching gain",
        long: "",
        effect: Effect::Controller,
        access: at!(config.position.switching),
        ..PLAIN
    },
    ParamDef {
        name: "POS_EPS",
        kind: ParamType::Real32,
        group: Group::PositionControl,
        default: 0.4,
        min: 0.001,
        max: 100.0,
        unit: "",
        decimals: 3,
        short: "Position loop boundary layer",
        long: "",
        effect: Effect::Controller,
        access: at!(config.position.epsilon),
        ..PLAIN
    },
    ParamDef {
        name: "POS_TILT_MAX",
        kind: ParamType::Real32,
        group: Group::PositionControl,
        default: 20.0,
        min: 1.0,
        max: 60.0,
        unit: "deg",
        decimals: 1,
        short: "Largest roll/pitch reference",
        long: "",
        effect: Effect::Controller,
        access: at!(config.position.max_tilt_deg),
        ..PLAIN
    },
    ParamDef {
        name: "ALLOC_ETA1",
        kind: ParamType::Real32,
        group: Group::Allocation,
        default: 0.2,
        min: 0.0,
        max: 10.0,
        unit: "",
        decimals: 2,
        short: "Anti-saturation eta1",
        long: "The paper's eq. (53).",
        effect: Effect::Controller,
        access: at!(config.allocation.eta1),
        ..PLAIN
    },
    ParamDef {
        name: "ALLOC_ETA2",
        kind: ParamType::Real32,
        group: Group::Allocation,
        default: 0.8,
        min: 0.01,
        max: 1.0,
        unit: "",
        decimals: 2,
        short: "Anti-saturation eta2",
        long: "The paper's eq. (53).",
        effect: Effect::Controller,
        access: at!(config.allocation.eta2),
        ..PLAIN
    },
    ParamDef {
        name: "ALLOC_RECOV_S",
        kind: ParamType::Real32,
        group: Group::Allocation,
        default: crate::allocation::RECOVERY_S,
        min: 0.0,
        max: 3600.0,
        unit: "s",
        decimals: 1,
        short: "Attitude-first time after a loss",
        long: "For this long after a newly declared loss, where thrust, roll and pitch do not \
               fit together, roll and pitch come before the thrust above what the vehicle \
               asked for in steady flight before the loss. 0: never (the paper's allocation).",
        effect: Effect::Controller,
        access: at!(config.allocation.recovery_s),
        ..PLAIN
    },
    ParamDef {
        name: "ALLOC_RECOV_DZ",
        kind: ParamType::Real32,
        group: Group::Allocation,
        default: crate::allocation::RECOVERY_HEIGHT_M,
        min: 0.0,
        max: 1000.0,
        unit: "m",
        decimals: 2,
        short: "Height attitude-first may cost",
        long: "Roll and pitch come before thrust after a loss (ALLOC_RECOV_S) only while the \
               altitude given up, with the distance to arrest the sink, stays under this.",
        effect: Effect::Controller,
        access: at!(config.allocation.recovery_height_m),
        ..PLAIN
    },
    ParamDef {
        name: "MPX_MAX_GAIN",
        kind: ParamType::Real32,
        group: Group::Multiplexing,
        default: 3.0,
        min: 1.0,
        max: 20.0,
        unit: "",
        decimals: 1,
        short: "Multiplexing: largest switching-gain scale",
        long: "The largest factor the multiplexing rule may scale a gain set's switching \
               gains by.",
        effect: Effect::Controller,
        access: at!(config.multiplexing.max_gain_scale),
        ..PLAIN
    },
    ParamDef {
        name: "ADP_GAMMA_Z",
        kind: ParamType::Real32,
        group: Group::Adaptive,
        default: 1.0,
        min: 0.0,
        max: 1000.0,
        unit: "",
        decimals: 2,
        short: "Adaptive: adaptation rate, altitude",
        long: "Relative to the nominal 1/g.",
        effect: Effect::Controller,
        access: at!(config.adaptive.gamma[0]),
        ..PLAIN
    },
    ParamDef {
        name: "ADP_GAMMA_R",
        kind: ParamType::Real32,
        group: Group::Adaptive,
        default: 1.0,
        min: 0.0,
        max: 1000.0,
        unit: "",
        decimals: 2,
        short: "Adaptive: adaptation rate, roll",
        long: "Relative to the nominal 1/g.",
        effect: Effect::Controller,
        access: at!(config.adaptive.gamma[1]),
        ..PLAIN
    },
    ParamDef {
        name: "ADP_GAMMA_P",
        kind: ParamType::Real32,
        group: Group::Adaptive,
        default: 1.0,
        min: 0.0,
        max: 1000.0,
        unit: "",
        decimals: 2,
        short: "Adaptive: adaptation rate, pitch",
        long: "Relative to the nominal 1/g.",
        effect: Effect::Controller,
        access: at!(config.adaptive.gamma[2]),
        ..PLAIN
    },
    ParamDef {
        name: "ADP_GAMMA_Y",
        kind: ParamType::Real32,
        group: Group::Adaptive,
        default: 1.0,
        min: 0.0,
        max: 1000.0,
        unit: "",
        decimals: 2,
        short: "Adaptive: adaptation rate, yaw",
        long: "Relative to the nominal 1/g.",
        effect: Effect::Controller,
        access: at!(config.adaptive.gamma[3]),
        ..PLAIN
    },
    ParamDef {
        name: "ADP_MIN_RATIO",
        kind: ParamType::Real32,
        group: Group::Adaptive,
        default: 0.5,
        min: 0.001,
        max: 1.0,
        unit: "",
        decimals: 3,
        short: "Adaptive: lower projection bound of Y/Y_nominal",
        long: "",
        effect: Effect::Controller,
        access: at!(config.adaptive.min_ratio),
        ..PLAIN
    },
    ParamDef {
        name: "ADP_MAX_RATIO",
        kind: ParamType::Real32,
        group: Group::Adaptive,
        default: 4.0,
        min: 1.0,
        max: 100.0,
        unit: "",
        decimals: 2,
        short: "Adaptive: upper projection bound of Y/Y_nominal",
        long: "",
        effect: Effect::Controller,
        access: at!(config.adaptive.max_ratio),
        ..PLAIN
    },
    ParamDef {
        name: "CTL_RATE_HZ",
        kind: ParamType::Real32,
        group: Group::ControlLoop,
        default: 250.0,
        min: 50.0,
        max: 2000.0,
        unit: "Hz",
        decimals: 0,
        short: "Control loop rate",
        long: "250 Hz: the IMU's 500 Hz halved, and the usual ESC update rate.",
        effect: Effect::Restart,
        access: at!(config.control.rate_hz),
        ..PLAIN
    },
    ParamDef {
        name: "TRJ_MAX_ACC",
        kind: ParamType::Real32,
        group: Group::Trajectory,
        default: 0.2,
        min: 0.01,
        max: 10.0,
        unit: "m/s^2",
        decimals: 2,
        short: "Trajectory generator Amax",
        long: "The acceleration limit of every motion the trajectory generator plans (the \
               paper's Algorithm 1).",
        effect: Effect::Settings,
        access: at!(settings.trajectory.max_accel_m_s2),
        ..PLAIN
    },
    ParamDef {
        name: "TRJ_MAX_VEL",
        kind: ParamType::Real32,
        group: Group::Trajectory,
        default: 0.3,
        min: 0.01,
        max: 20.0,
        unit: "m/s",
        decimals: 2,
        short: "Trajectory generator Vmax, cruise speed",
        long: "",
        effect: Effect::Settings,
        access: at!(settings.trajectory.max_speed_m_s),
        ..PLAIN
    },
    ParamDef {
        name: "MIS_TAKEOFF_ALT",
        kind: ParamType::Real32,
        group: Group::Mission,
        default: 2.5,
        min: 0.2,
        max: 100.0,
        unit: "m",
        decimals: 1,
        short: "Takeoff altitude",
        long: "Above home.",
        effect: Effect::Settings,
        access: at!(settings.takeoff_altitude_m),
        ..PLAIN
    },
    ParamDef {
        name: "RTL_RETURN_ALT",
        kind: ParamType::Real32,
        group: Group::ReturnMode,
        default: 60.0,
        min: 0.2,
        max: 100.0,
        unit: "m",
        decimals: 1,
        short: "Return mode return altitude",
        long: "The lowest altitude above home of a return to launch: a vehicle below climbs to \
               it, one above returns at its own altitude; within RTL_MIN_DIST of home the \
               climb stops at RTL_CONE_ANG's cone.",
        effect: Effect::Settings,
        access: at!(settings.rtl_altitude_m),
        ..PLAIN
    },
    ParamDef {
        name: "RTL_DESCEND_ALT",
        kind: ParamType::Real32,
        group: Group::ReturnMode,
        default: 30.0,
        min: 0.0,
        max: 100.0,
        unit: "m",
        decimals: 1,
        short: "Return mode loiter altitude",
        long: "Over home the return descends to this altitude above it at MPC_Z_V_AUTO_DN, \
               then lands (RTL_LAND_DELAY 0); 0, or arriving lower: it lands at once.",
        effect: Effect::Settings,
        access: at!(settings.rtl.descend_altitude_m),
        ..PLAIN
    },
    ParamDef {
        name: "RTL_MIN_DIST",
        kind: ParamType::Real32,
        group: Group::ReturnMode,
        default: 10.0,
        min: 0.5,
        max: 100.0,
        unit: "m",
        decimals: 1,
        short: "Min distance for return cone altitude calculation",
        long: "Within this horizontal distance of home the return altitude comes from \
               RTL_CONE_ANG.",
        effect: Effect::Settings,
        access: at!(settings.rtl.min_dist_m),
        ..PLAIN
    },
    ParamDef {
        name: "RTL_CONE_ANG",
        kind: ParamType::Int32,
        group: Group::ReturnMode,
        default: 45.0,
        min: 0.0,
        max: 90.0,
        unit: "deg",
        decimals: 0,
        short: "Half-angle of the return mode altitude cone",
        long: "Within RTL_MIN_DIST of home a return climbs only to the cone of this half-angle \
               around home (at the distance d, d / tan(angle) up), never above RTL_RETURN_ALT \
               and never descending first.",
        values: &[
            (0, "No cone, always climb to RTL_RETURN_ALT above home"),
            (25, "25 degrees half cone angle"),
            (45, "45 degrees half cone angle"),
            (65, "65 degrees half cone angle"),
            (80, "80 degrees half cone angle"),
            (90, "No climb near home (89 degrees)"),
        ],
        effect: Effect::Settings,
        access: at!(settings.rtl.cone_half_angle_deg),
        ..PLAIN
    },
    ParamDef {
        name: "COM_DISARM_LAND",
        kind: ParamType::Real32,
        group: Group::Commander,
        default: 2.0,
        min: -1.0,
        max: 60.0,
        unit: "s",
        decimals: 2,
        short: "Time-out for auto disarm after landing",
        long: "Disarm this long after landing; a negative value: never.",
        effect: Effect::Settings,
        access: at!(settings.disarm_after_land_s),
        ..PLAIN
    },
    ParamDef {
        name: "COM_DISARM_PRFLT",
        kind: ParamType::Real32,
        group: Group::Commander,
        default: 10.0,
        min: -1.0,
        max: 300.0,
        unit: "s",
        decimals: 2,
        short: "Time-out for auto disarm if not taking off",
        long: "Disarm when armed on the ground without a takeoff this long; a negative value: \
               never.",
        effect: Effect::Settings,
        access: at!(settings.disarm_preflight_s),
        ..PLAIN
    },
    ParamDef {
        name: "COM_OF_LOSS_T",
        kind: ParamType::Real32,
        group: Group::Commander,
        default: 1.0,
        min: 0.05,
        max: 60.0,
        unit: "s",
        decimals: 2,
        short: "Time-out for offboard setpoints",
        long: "COM_OBL_RC_ACT is taken after this long without an offboard setpoint.",
        effect: Effect::Settings,
        access: at!(settings.offboard_timeout_s),
        ..PLAIN
    },
    ParamDef {
        name: "COM_OBL_RC_ACT",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: 0.0,
        min: 0.0,
        max: 7.0,
        unit: "",
        decimals: 0,
        short: "Offboard loss action",
        long: "Position mode is a hold here (there are no sticks). PX4's 1 altitude, 2 manual, \
               6 terminate and 7 disarm are refused.",
        values: &[
            (0, "Position mode (hold)"),
            (3, "Return mode"),
            (4, "Land mode"),
            (5, "Hold mode"),
        ],
        effect: Effect::Settings,
        access: at!(u8 settings.failsafes.offboard_action),
        ..PLAIN
    },
    // Whole seconds, INT32 as in PX4 (QGroundControl decodes a parameter by PX4's type).
    ParamDef {
        name: "COM_DL_LOSS_T",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: 10.0,
        min: 1.0,
        max: 300.0,
        unit: "s",
        decimals: 0,
        short: "Datalink loss time threshold",
        long: "NAV_DLL_ACT is taken after this long without a GCS heartbeat, once one was \
               heard.",
        effect: Effect::Settings,
        access: at!(settings.failsafes.datalink_loss_s),
        ..PLAIN
    },
    ParamDef {
        name: "NAV_DLL_ACT",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: 2.0,
        min: 0.0,
        max: 6.0,
        unit: "",
        decimals: 0,
        short: "Datalink loss action",
        long: "PX4's 5 terminate and 6 disarm are refused: they would drop a vehicle that can \
               still fly. The default returns (PX4's is disabled): a vehicle nobody can see or \
               command any more should come home by itself.",
        values: &[
            (0, "Disabled"),
            (1, "Hold mode"),
            (2, "Return mode"),
            (3, "Land mode"),
        ],
        effect: Effect::Settings,
        access: at!(u8 settings.failsafes.datalink_action),
        ..PLAIN
    },
    ParamDef {
        name: "COM_POS_FS_DELAY",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: 1.0,
        min: 1.0,
        max: 100.0,
        unit: "s",
        decimals: 0,
        short: "Loss of position failsafe activation delay",
        long: "A position fix older than this is not used; in flight: an emergency descent \
               without position control. Whole seconds, as PX4's.",
        effect: Effect::Settings,
        access: at!(settings.failsafes.position_timeout_s),
        ..PLAIN
    },
    ParamDef {
        name: "FS_IMU_LOSS_T",
        kind: ParamType::Real32,
        group: Group::Failsafe,
        default: 0.05,
        min: 0.005,
        max: 1.0,
        unit: "s",
        decimals: 3,
        short: "IMU loss time threshold",
        long: "An IMU sample older than this is not used; in flight: FS_IMU_ACT.",
        effect: Effect::Settings,
        access: at!(settings.failsafes.imu_timeout_s),
        ..PLAIN
    },
    ParamDef {
        name: "FS_ESC_LOSS_T",
        kind: ParamType::Real32,
        group: Group::Failsafe,
        default: 0.1,
        min: 0.005,
        max: 1.0,
        unit: "s",
        decimals: 3,
        short: "ESC telemetry loss time threshold",
        long: "ESC telemetry older than this counts missing: arming is refused and the GCS \
               told. In flight the FDI judges a motor without telemetry on its torque.",
        effect: Effect::Settings,
        access: at!(settings.failsafes.esc_timeout_s),
        ..PLAIN
    },
    ParamDef {
        name: "FS_IMU_ACT",
        kind: ParamType::Int32,
        group: Group::Failsafe,
        default: 0.0,
        min: 0.0,
        max: 1.0,
        unit: "",
        decimals: 0,
        short: "IMU loss action",
        long: "Blind descent: collective thrust on the altitude, no torque. Terminate: motors \
               off.",
        values: &[(0, "Blind descent"), (1, "Terminate")],
        effect: Effect::Settings,
        access: at!(u8 settings.failsafes.imu_action),
        ..PLAIN
    },
    ParamDef {
        name: "BAT_LOW_THR",
        kind: ParamType::Real32,
        group: Group::Battery,
        default: 0.15,
        min: 0.12,
        max: 0.5,
        unit: "norm",
        decimals: 2,
        short: "Low threshold",
        long: "A warning below this remaining share of the battery.",
        effect: Effect::Settings,
        access: at!(settings.failsafes.battery_low),
        ..PLAIN
    },
    ParamDef {
        name: "BAT_CRIT_THR",
        kind: ParamType::Real32,
        group: Group::Battery,
        default: 0.07,
        min: 0.05,
        max: 0.25,
        unit: "norm",
        decimals: 2,
        short: "Critical threshold",
        long: "Below this remaining share COM_LOW_BAT_ACT acts; it must be under BAT_LOW_THR.",
        effect: Effect::Settings,
        access: at!(settings.failsafes.battery_critical),
        ..PLAIN
    },
    ParamDef {
        name: "BAT_EMERGEN_THR",
        kind: ParamType::Real32,
        group: Group::Battery,
        default: 0.05,
        min: 0.03,
        max: 0.2,
        unit: "norm",
        decimals: 2,
        short: "Emergency threshold",
        long: "Below this remaining share COM_LOW_BAT_ACT acts; it must be under \
               BAT_CRIT_THR.",
        effect: Effect::Settings,
        access: at!(settings.failsafes.battery_emergency),
        ..PLAIN
    },
    ParamDef {
        name: "COM_LOW_BAT_ACT",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: 3.0,
        min: 0.0,
        max: 3.0,
        unit: "",
        decimals: 0,
        short: "Battery failsafe mode",
        long: "1 (return, gone from PX4 too) is refused. The default returns (PX4's warns \
               only), for the same reason as NAV_DLL_ACT's.",
        values: &[
            (0, "Warning"),
            (2, "Land mode"),
            (3, "Return at critical level, land at emergency level"),
        ],
        effect: Effect::Settings,
        access: at!(u8 settings.failsafes.battery_action),
        ..PLAIN
    },
    ParamDef {
        name: "MPC_XY_VEL_MAX",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 8.0,
        min: 0.1,
        max: 20.0,
        unit: "m/s",
        decimals: 2,
        short: "Maximum horizontal velocity",
        long: "The largest horizontal speed of an offboard setpoint, a reposition and guided \
               flight (MPC_XY_CRUISE above it flies at it; MAVSDK's set_maximum_speed sets it).",
        effect: Effect::Settings,
        access: at!(settings.envelope.max_xy_speed_m_s),
        ..PLAIN
    },
    ParamDef {
        name: "MPC_Z_VEL_MAX_UP",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 3.0,
        min: 0.1,
        max: 8.0,
        unit: "m/s",
        decimals: 2,
        short: "Maximum ascent velocity",
        long: "The largest climb rate of an offboard setpoint and of guided flight.",
        effect: Effect::Settings,
        access: at!(settings.envelope.max_up_speed_m_s),
        ..PLAIN
    },
    ParamDef {
        name: "MPC_Z_VEL_MAX_DN",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 1.5,
        min: 0.1,
        max: 4.0,
        unit: "m/s",
        decimals: 2,
        short: "Maximum descent velocity",
        long: "The largest sink rate of an offboard setpoint and of guided flight.",
        effect: Effect::Settings,
        access: at!(settings.envelope.max_down_speed_m_s),
        ..PLAIN
    },
    ParamDef {
        name: "MPC_ACC_HOR",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 1.0,
        min: 0.1,
        max: 10.0,
        unit: "m/s^2",
        decimals: 2,
        short: "Acceleration for autonomous and offboard flight",
        long: "The largest acceleration of an offboard reference, on every axis (PX4 has \
               separate vertical limits).",
        effect: Effect::Settings,
        access: at!(settings.envelope.max_accel_m_s2),
        ..PLAIN
    },
    ParamDef {
        name: "MPC_XY_CRUISE",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 5.0,
        min: 0.1,
        max: 20.0,
        unit: "m/s",
        decimals: 2,
        short: "Default horizontal velocity in mission",
        long: "Missions without DO_CHANGE_SPEED, DO_REPOSITION without a speed and returns fly \
               at it (at most MPC_XY_VEL_MAX). Not the paper's scenarios: `simulate` and \
               `experiment` fly at TRJ_MAX_VEL.",
        effect: Effect::Settings,
        access: Access::Model {
            get: |m| auto(m).cruise_m_s,
            set: |m, v| auto_mut(m).cruise_m_s = v,
        },
        ..PLAIN
    },
    ParamDef {
        name: "MPC_Z_V_AUTO_UP",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 3.0,
        min: 0.1,
        max: 8.0,
        unit: "m/s",
        decimals: 2,
        short: "Automatic ascent velocity",
        long: "The climb of missions and guided flight (at most MPC_Z_VEL_MAX_UP).",
        effect: Effect::Settings,
        access: Access::Model {
            get: |m| auto(m).up_m_s,
            set: |m, v| auto_mut(m).up_m_s = v,
        },
        ..PLAIN
    },
    ParamDef {
        name: "MPC_Z_V_AUTO_DN",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 1.5,
        min: 0.1,
        max: 4.0,
        unit: "m/s",
        decimals: 2,
        short: "Automatic descent velocity",
        long: "The descent of missions and guided flight above the landing (at most \
               MPC_Z_VEL_MAX_DN).",
        effect: Effect::Settings,
        access: Access::Model {
            get: |m| auto(m).down_m_s,
            set: |m, v| auto_mut(m).down_m_s = v,
        },
        ..PLAIN
    },
    ParamDef {
        name: "MPC_TKO_SPEED",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 1.5,
        min: 0.1,
        max: 5.0,
        unit: "m/s",
        decimals: 2,
        short: "Takeoff climb rate",
        long: "A takeoff's climb to MIS_TAKEOFF_ALT (at most MPC_Z_VEL_MAX_UP).",
        effect: Effect::Settings,
        access: Access::Model {
            get: |m| auto(m).takeoff_m_s,
            set: |m, v| auto_mut(m).takeoff_m_s = v,
        },
        ..PLAIN
    },
    ParamDef {
        name: "MPC_LAND_SPEED",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 0.7,
        min: 0.1,
        max: 0.95,
        unit: "m/s",
        decimals: 2,
        short: "Landing descend rate",
        long: "The descent of a landing below MPC_LAND_ALT2 (under the simulator's 1 m/s \
               crash touchdown; at most MPC_Z_VEL_MAX_DN).",
        effect: Effect::Settings,
        access: Access::Model {
            get: |m| auto(m).land_m_s,
            set: |m, v| auto_mut(m).land_m_s = v,
        },
        ..PLAIN
    },
    ParamDef {
        name: "MPC_LAND_ALT1",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 10.0,
        min: 0.0,
        max: 122.0,
        unit: "m",
        decimals: 1,
        short: "Altitude for 1. step of slow landing (descend)",
        long: "Below this height above home a landing slows from MPC_Z_V_AUTO_DN, linearly, to \
               MPC_LAND_SPEED at MPC_LAND_ALT2 (below MPC_LAND_ALT2 counts as MPC_LAND_ALT2).",
        effect: Effect::Settings,
        access: Access::Model {
            get: |m| auto(m).land_alt1_m,
            set: |m, v| auto_mut(m).land_alt1_m = v,
        },
        ..PLAIN
    },
    ParamDef {
        name: "MPC_LAND_ALT2",
        kind: ParamType::Real32,
        group: Group::MulticopterPosition,
        default: 5.0,
        min: 0.0,
        max: 122.0,
        unit: "m",
        decimals: 1,
        short: "Altitude for 2. step of slow landing (landing)",
        long: "Below this height above home a landing descends at MPC_LAND_SPEED.",
        effect: Effect::Settings,
        access: Access::Model {
            get: |m| auto(m).land_alt2_m,
            set: |m, v| auto_mut(m).land_alt2_m = v,
        },
        ..PLAIN
    },
    ParamDef {
        name: "GF_MAX_HOR_DIST",
        kind: ParamType::Real32,
        group: Group::Geofence,
        default: 600.0,
        min: 0.0,
        max: 10000.0,
        unit: "m",
        decimals: 0,
        short: "Max horizontal distance from home",
        long: "0: no limit. The default fits a survey 500 m from home with 100 m to spare; PX4 \
               ships the fence off.",
        effect: Effect::Settings,
        access: at!(settings.envelope.fence_horizontal_m),
        ..PLAIN
    },
    ParamDef {
        name: "GF_MAX_VER_DIST",
        kind: ParamType::Real32,
        group: Group::Geofence,
        default: 120.0,
        min: 0.0,
        max: 10000.0,
        unit: "m",
        decimals: 0,
        short: "Max vertical distance from home",
        long: "The largest altitude above home; 0: no limit. The default is the usual legal \
               ceiling (120 m); a mission item at it is taken, only one above is refused.",
        effect: Effect::Settings,
        access: at!(settings.envelope.fence_vertical_m),
        ..PLAIN
    },
    ParamDef {
        name: "GF_ACTION",
        kind: ParamType::Int32,
        group: Group::Geofence,
        default: 2.0,
        min: 0.0,
        max: 5.0,
        unit: "",
        decimals: 0,
        short: "Geofence violation action",
        long: "PX4's 4, flight termination, is refused.",
        values: &[
            (0, "None"),
            (1, "Warning"),
            (2, "Hold mode"),
            (3, "Return mode"),
            (5, "Land mode"),
        ],
        effect: Effect::Settings,
        access: at!(u8 settings.envelope.fence_action),
        ..PLAIN
    },
    ParamDef {
        name: "SYS_FAILURE_EN",
        kind: ParamType::Int32,
        group: Group::System,
        default: 0.0,
        min: 0.0,
        max: 1.0,
        unit: "",
        decimals: 0,
        short: "Enable failure injection",
        long: "Enables MAV_CMD_INJECT_FAILURE (simulation and test stands only). Never saved: \
               every start is without it.",
        values: DISABLED_ENABLED,
        effect: Effect::Bridge,
        access: at!(bool failure_injection),
        ..PLAIN
    },
    ParamDef {
        name: "MAV_SIGN_CFG",
        kind: ParamType::Int32,
        group: Group::Mavlink,
        default: 1.0,
        min: 0.0,
        max: 2.0,
        unit: "",
        decimals: 0,
        short: "MAVLink protocol signing",
        long: "Whether MAVLink 2 signing is required once a key is set (PX4's 1 exempts USB, \
               ours serial links).",
        values: &[
            (0, "Message signing disabled"),
            (1, "Signing enabled except on serial links"),
            (2, "Signing always enabled"),
        ],
        effect: Effect::Bridge,
        access: at!(u8 link.mode),
        ..PLAIN
    },
    ParamDef {
        name: "MAV_SIGN_RO",
        kind: ParamType::Int32,
        group: Group::Mavlink,
        default: 1.0,
        min: 0.0,
        max: 1.0,
        unit: "",
        decimals: 0,
        short: "Answer unsigned read-only requests",
        long: "When signing is required, unsigned read-only requests (parameter and mission \
               downloads, message requests) are still answered (ours).",
        values: DISABLED_ENABLED,
        effect: Effect::Bridge,
        access: at!(bool link.unsigned_read_only),
        ..PLAIN
    },
    ParamDef {
        name: "TLOG_MAX_MB",
        kind: ParamType::Real32,
        group: Group::Logging,
        default: 100.0,
        min: 1.0,
        max: 100000.0,
        unit: "MB",
        decimals: 0,
        short: "Largest telemetry log of one run",
        long: "Logging to the .tlog stops there (ours).",
        effect: Effect::Restart,
        access: at!(tlog_max_mb),
        ..PLAIN
    },
    ParamDef {
        name: "MAV_GPS_RAW",
        kind: ParamType::Int32,
        group: Group::Mavlink,
        default: 1.0,
        min: 0.0,
        max: 2.0,
        unit: "",
        decimals: 0,
        short: "What GPS_RAW_INT reports",
        long: "Ours; the vehicle flies on motion capture, not GNSS. None: as PX4 without a \
               receiver. No fix, 0 satellites: QGC's GPS indicator and MAVSDK's gps_info see a \
               receiver without a fix. Estimate: the position estimate as a 3D fix, 0 \
               satellites.",
        values: &[
            (0, "None"),
            (1, "No fix"),
            (2, "Position estimate as a 3D fix"),
        ],
        effect: Effect::Bridge,
        access: at!(u8 gps_raw),
        ..PLAIN
    },
    // PX4's parameters QGroundControl reads at connect and on its setup and summary pages,
    // with this vehicle's honest values (QGC's PX4 plugin: AirframeComponent, SensorsComponent,
    // PX4RadioComponent, PowerComponent and their summaries; PX4 itself always exposes them).
    fixed(ParamDef {
        name: "SYS_AUTOSTART",
        kind: ParamType::Int32,
        group: Group::System,
        default: 12001.0,
        unit: "",
        decimals: 0,
        short: "Auto-start script index",
        long: "The airframe: 12001, PX4's generic coaxial octorotor (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "MAV_SYS_ID",
        kind: ParamType::Int32,
        group: Group::Mavlink,
        default: 1.0,
        unit: "",
        decimals: 0,
        short: "MAVLink system ID",
        long: "Fixed: 1.",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "SYS_PARAM_VER",
        kind: ParamType::Int32,
        group: Group::System,
        default: 1.0,
        unit: "",
        decimals: 0,
        short: "Parameter version",
        long: "The version of the parameter set (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "SYS_HAS_MAG",
        kind: ParamType::Int32,
        group: Group::System,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Control if the vehicle has a magnetometer",
        long: "No magnetometer: the heading comes from the position source (fixed).",
        values: &[(0, "Disabled")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CAL_GYRO0_ID",
        kind: ParamType::Int32,
        group: Group::SensorCalibration,
        default: 1.0,
        unit: "",
        decimals: 0,
        short: "ID of the gyroscope that the calibration is for",
        long: "1: the HAL's IMU, which needs no calibration (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CAL_ACC0_ID",
        kind: ParamType::Int32,
        group: Group::SensorCalibration,
        default: 1.0,
        unit: "",
        decimals: 0,
        short: "ID of the accelerometer that the calibration is for",
        long: "1: the HAL's IMU (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CAL_MAG0_ID",
        kind: ParamType::Int32,
        group: Group::SensorCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "ID of the magnetometer that the calibration is for",
        long: "0: no magnetometer (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CAL_MAG1_ID",
        kind: ParamType::Int32,
        group: Group::SensorCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "ID of the magnetometer that the calibration is for",
        long: "0: no magnetometer (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CAL_MAG2_ID",
        kind: ParamType::Int32,
        group: Group::SensorCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "ID of the magnetometer that the calibration is for",
        long: "0: no magnetometer (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CAL_MAG3_ID",
        kind: ParamType::Int32,
        group: Group::SensorCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "ID of the magnetometer that the calibration is for",
        long: "0: no magnetometer (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CAL_MAG0_ROT",
        kind: ParamType::Int32,
        group: Group::SensorCalibration,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "Rotation of the magnetometer relative to the airframe",
        long: "No magnetometer (fixed at PX4's -1).",
        values: &[(-1, "Internal")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CAL_MAG1_ROT",
        kind: ParamType::Int32,
        group: Group::SensorCalibration,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "Rotation of the magnetometer relative to the airframe",
        long: "No magnetometer (fixed at PX4's -1).",
        values: &[(-1, "Internal")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CAL_MAG2_ROT",
        kind: ParamType::Int32,
        group: Group::SensorCalibration,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "Rotation of the magnetometer relative to the airframe",
        long: "No magnetometer (fixed at PX4's -1).",
        values: &[(-1, "Internal")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CAL_MAG3_ROT",
        kind: ParamType::Int32,
        group: Group::SensorCalibration,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "Rotation of the magnetometer relative to the airframe",
        long: "No magnetometer (fixed at PX4's -1).",
        values: &[(-1, "Internal")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "SENS_BOARD_ROT",
        kind: ParamType::Int32,
        group: Group::Sensors,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Board rotation",
        long: "None: the HAL reports the body frame (fixed).",
        values: &[(0, "No rotation")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "SENS_BOARD_X_OFF",
        kind: ParamType::Real32,
        group: Group::Sensors,
        default: 0.0,
        unit: "deg",
        decimals: 1,
        short: "Board rotation X (roll) offset",
        long: "None: the HAL reports the body frame (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "SENS_BOARD_Y_OFF",
        kind: ParamType::Real32,
        group: Group::Sensors,
        default: 0.0,
        unit: "deg",
        decimals: 1,
        short: "Board rotation Y (pitch) offset",
        long: "None: the HAL reports the body frame (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "SENS_BOARD_Z_OFF",
        kind: ParamType::Real32,
        group: Group::Sensors,
        default: 0.0,
        unit: "deg",
        decimals: 1,
        short: "Board rotation Z (yaw) offset",
        long: "None: the HAL reports the body frame (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "SENS_DPRES_OFF",
        kind: ParamType::Real32,
        group: Group::SensorCalibration,
        default: 0.0,
        unit: "Pa",
        decimals: 2,
        short: "Differential pressure sensor offset",
        long: "No airspeed sensor (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "COM_RC_IN_MODE",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: 1.0,
        unit: "",
        decimals: 0,
        short: "RC control input mode",
        long: "No RC receiver: commands come over MAVLink only (fixed).",
        values: &[(1, "MAVLink only")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "COM_RC_LOSS_T",
        kind: ParamType::Real32,
        group: Group::Commander,
        default: 0.5,
        unit: "s",
        decimals: 1,
        short: "Manual control loss timeout",
        long: "No RC: it never triggers (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "NAV_RCL_ACT",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Set RC loss failsafe mode",
        long: "None: there is no RC (fixed).",
        values: &[(0, "Disabled")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "RC_MAP_ROLL",
        kind: ParamType::Int32,
        group: Group::RadioCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Roll control channel mapping",
        long: "No RC channel is mapped (fixed).",
        values: &[(0, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "RC_MAP_PITCH",
        kind: ParamType::Int32,
        group: Group::RadioCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Pitch control channel mapping",
        long: "No RC channel is mapped (fixed).",
        values: &[(0, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "RC_MAP_YAW",
        kind: ParamType::Int32,
        group: Group::RadioCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Yaw control channel mapping",
        long: "No RC channel is mapped (fixed).",
        values: &[(0, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "RC_MAP_THROTTLE",
        kind: ParamType::Int32,
        group: Group::RadioCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Throttle control channel mapping",
        long: "No RC channel is mapped (fixed).",
        values: &[(0, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "RC_MAP_FLAPS",
        kind: ParamType::Int32,
        group: Group::RadioCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Flaps channel",
        long: "No RC channel is mapped (fixed).",
        values: &[(0, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "RC_MAP_AUX1",
        kind: ParamType::Int32,
        group: Group::RadioCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "AUX1 passthrough RC channel",
        long: "No RC channel is mapped (fixed).",
        values: &[(0, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "RC_MAP_AUX2",
        kind: ParamType::Int32,
        group: Group::RadioCalibration,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "AUX2 passthrough RC channel",
        long: "No RC channel is mapped (fixed).",
        values: &[(0, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "RC_MAP_FLTMODE",
        kind: ParamType::Int32,
        group: Group::RadioSwitches,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Single channel flight mode selection",
        long: "No RC: modes are set over MAVLink (fixed).",
        values: &[(0, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "RC_MAP_MODE_SW",
        kind: ParamType::Int32,
        group: Group::RadioSwitches,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Mode switch channel",
        long: "No RC: modes are set over MAVLink (fixed).",
        values: &[(0, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "COM_FLTMODE1",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "First flightmode slot",
        long: "No RC flight-mode switch (fixed).",
        values: &[(-1, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "COM_FLTMODE2",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "Second flightmode slot",
        long: "No RC flight-mode switch (fixed).",
        values: &[(-1, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "COM_FLTMODE3",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "Third flightmode slot",
        long: "No RC flight-mode switch (fixed).",
        values: &[(-1, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "COM_FLTMODE4",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "Fourth flightmode slot",
        long: "No RC flight-mode switch (fixed).",
        values: &[(-1, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "COM_FLTMODE5",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "Fifth flightmode slot",
        long: "No RC flight-mode switch (fixed).",
        values: &[(-1, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "COM_FLTMODE6",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "Sixth flightmode slot",
        long: "No RC flight-mode switch (fixed).",
        values: &[(-1, "Unassigned")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "BAT1_SOURCE",
        kind: ParamType::Int32,
        group: Group::Battery,
        default: -1.0,
        unit: "",
        decimals: 0,
        short: "Battery 1 monitoring source",
        long: "None in the HAL (fixed).",
        values: &[(-1, "Disabled")],
        ..PLAIN
    }),
    // The pack the battery telemetry models (runtime::vehicle: 4 cells, 3.5 V empty to 4.2 V
    // charged per cell, when the HAL has no battery monitor); QGroundControl's PX4 power page
    // reads the three at connect.
    fixed(ParamDef {
        name: "BAT1_N_CELLS",
        kind: ParamType::Int32,
        group: Group::Battery,
        default: 4.0,
        unit: "",
        decimals: 0,
        short: "Number of cells for battery 1",
        long: "The 4S pack the battery telemetry models (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "BAT1_V_CHARGED",
        kind: ParamType::Real32,
        group: Group::Battery,
        default: 4.2,
        unit: "V",
        decimals: 2,
        short: "Full cell voltage",
        long: "Per cell, of the pack the battery telemetry models (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "BAT1_V_EMPTY",
        kind: ParamType::Real32,
        group: Group::Battery,
        default: 3.5,
        unit: "V",
        decimals: 2,
        short: "Empty cell voltage",
        long: "Per cell, of the pack the battery telemetry models (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "BAT1_V_LOAD_DROP",
        kind: ParamType::Real32,
        group: Group::Battery,
        default: 0.24,
        unit: "V",
        decimals: 2,
        short: "Voltage drop per cell on full throttle",
        long: "Of the pack the battery telemetry models: 0.01 ohm at the 94 A of eight motors at \
               full speed, 0.94 V over four cells (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "SYS_HITL",
        kind: ParamType::Int32,
        group: Group::System,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Enable HITL/SIH mode",
        long:
            "Not hardware in the loop: `octoftc sitl` is a software simulation and `octoftc fly` \
               flies real devices (fixed).",
        values: &[(0, "HITL and SIH disabled")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "CP_DIST",
        kind: ParamType::Real32,
        group: Group::CollisionPrevention,
        default: -1.0,
        unit: "m",
        decimals: 1,
        short: "Minimum distance the vehicle should keep to all obstacles",
        long: "Collision prevention off: the vehicle has no distance sensor (fixed; negative: \
               disabled).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "COM_OBS_AVOID",
        kind: ParamType::Int32,
        group: Group::Commander,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Flag to enable obstacle avoidance",
        long: "No obstacle avoidance (fixed).",
        values: &[(0, "Disabled")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "RTL_LAND_DELAY",
        kind: ParamType::Real32,
        group: Group::ReturnMode,
        default: 0.0,
        unit: "s",
        decimals: 1,
        short: "Return mode delay",
        long: "The return lands at once after its descent to RTL_DESCEND_ALT (fixed).",
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "TRIG_MODE",
        kind: ParamType::Int32,
        group: Group::CameraTrigger,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "Camera trigger mode",
        long: "No camera trigger (fixed).",
        values: &[(0, "Disable")],
        ..PLAIN
    }),
    fixed(ParamDef {
        name: "UAVCAN_ENABLE",
        kind: ParamType::Int32,
        group: Group::Uavcan,
        default: 0.0,
        unit: "",
        decimals: 0,
        short: "UAVCAN mode",
        long: "No DroneCAN bus (fixed).",
        values: &[(0, "Disabled")],
        ..PLAIN
    }),
];
