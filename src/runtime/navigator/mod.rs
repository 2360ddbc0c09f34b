//! The navigator: one type per guidance mode, each a [`GuidanceMode`]. The commander
//! activates a mode from what it needs (the estimate, the reference flown so far, a plan) and
//! the supervisor steps the active one every control step. A mode only moves a reference and
//! says what happened to it (items reached, a touchdown, the end of its plan); which mode
//! runs, and what follows when one ends, is the commander's.
//!
//! - [`hold`]: hold a point (Hold, Position, Altitude; the end of a takeoff or reposition).
//! - [`plan`]: takeoff, land, return to launch and reposition, each a small plan flown by the
//!   mission crate's follower, so every motion is shaped by the paper's trajectory generator.
//! - [`mission`]: the uploaded mission, with its automatic takeoff, jumps and waypoint yaw.
//! - [`offboard`]: offboard position/velocity setpoints and attitude targets, clamped to the
//!   envelope and the plan geofence.
//! - [`orbit`]: DO_ORBIT's circle.
//! - [`descend`]: the emergency descent, x/y given up, at a fixed sink rate.
//! - [`return_altitude`]: how high a return flies and where it descends (PX4's rules).

pub mod descend;
pub mod hold;
pub mod mission;
pub mod offboard;
pub mod orbit;
pub mod plan;
pub mod return_altitude;

pub use descend::Descend;
pub use hold::Hold;
pub use mission::Mission;
pub use offboard::{Attitude, Offboard};
pub use orbit::Orbit;
pub use plan::{Land, Reposition, Rtl, Takeoff};
pub use return_altitude::RtlSettings;

use super::envelope::Envelope;
use super::geofence::Geofence;
use super::{AttitudeTarget, LandedState, Setpoint};
use octoftc_mission::{Reference, TrajectoryLimits, LANDED_ALTITUDE_M};

/// Below this the vehicle counts as on the ground for the supervisor, m.
pub const GROUND_ALTITUDE_M: f64 = LANDED_ALTITUDE_M;

/// Where a mode starts from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Start {
    /// The estimated position, on or above the ground (never a commanded reference: an
    /// offboard client's runaway setpoint must not be where a new mode starts from).
    pub measured: [f64; 3],
    /// Vehicle time, s.
    pub t: f64,
    /// The heading reference, rad.
    pub yaw: f64,
    /// The trajectory generator's limits (with the cruise speed asked, if any).
    pub limits: TrajectoryLimits,
}

/// What a mode sees in one control step.
pub struct StepInput<'a> {
    pub t: f64,
    pub dt: f64,
    /// The estimate (earth frame).
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    /// The estimated position on or above the ground.
    pub measured: [f64; 3],
    pub envelope: &'a Envelope,
    pub home: [f64; 3],
    pub geofence: &'a Geofence,
    /// The heading reference so far, rad.
    pub yaw: f64,
    /// The newest offboard setpoint and attitude target, fresh or not (the commander leaves
    /// offboard when they are stale).
    pub setpoint: Option<Setpoint>,
    pub attitude_target: Option<AttitudeTarget>,
}

/// What happened in one step, besides the new reference.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepOutput {
    /// The new heading reference (None: keep it).
    pub yaw: Option<f64>,
    /// An external setpoint was clamped to the envelope or the geofence.
    pub clamped: bool,
    /// Touched down at the end of a land or descent.
    pub landed: bool,
    /// The plan was flown to its end; the mission seq where it ended.
    pub finished: Option<usize>,
    /// Mission items reached in this step (mission seq).
    pub reached: Vec<usize>,
    /// The mission item being flown (mission seq).
    pub current: Option<usize>,
}

/// When in the control step a mode is stepped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Modes that track an external target (offboard, orbit): before the geofence check,
    /// which then judges where the vehicle is.
    Setpoint,
    /// Modes that fly a plan (and hold): after all the commander's checks, so a mode they
    /// switch to is flown from this step.
    Plan,
}

/// A guidance mode.
pub trait GuidanceMode: Sized {
    /// What the commander asks of the mode when it activates it.
    type Request;
    /// The mode started from `start`, or why it cannot be.
    fn activate(request: Self::Request, start: &Start) -> Result<Self, String>;
    /// The reference to track now.
    fn reference(&self) -> Reference;
    /// When the mode is stepped.
    fn phase(&self) -> Phase {
        Phase::Plan
    }
    /// One control step of the reference.
    fn step(&mut self, input: &StepInput<'_>) -> StepOutput;
    /// The landed state the mode implies at altitude `z` (None: judged from the altitude).
    fn landed_state(&self, _z: f64, _takeoff_altitude_m: f64) -> Option<LandedState> {
        None
    }
}

/// The active mode.
pub enum Guide {
    Hold(Hold),
    Takeoff(Takeoff),
    Land(Land),
    Rtl(Rtl),
    Reposition(Reposition),
    Mission(Mission),
    Offboard(Offboard),
    /// Offboard attitude: the reference carries the altitude the thrust moves (x/y are the
    /// estimate's: the position loop is bypassed).
    Attitude(Attitude),
    Descend(Descend),
    Orbit(Box<Orbit>),
}

/// Calls `$body` with `$m` bound to the active mode, whatever its type.
macro_rules! each_mode {
    ($guide:expr, $m:ident => $body:expr) => {
        match $guide {
            Guide::Hold($m) => $body,
            Guide::Takeoff($m) => $body,
            Guide::Land($m) => $body,
            Guide::Rtl($m) => $body,
            Guide::Reposition($m) => $body,
            Guide::Mission($m) => $body,
            Guide::Offboard($m) => $body,
            Guide::Attitude($m) => $body,
            Guide::Descend($m) => $body,
            Guide::Orbit($m) => $body,
        }
    };
}

impl Guide {
    /// Holding `p`.
    pub fn hold(p: [f64; 3]) -> Self {
        Guide::Hold(Hold::at(p))
    }

    pub fn reference(&self) -> Reference {
        each_mode!(self, m => m.reference())
    }

    pub fn phase(&self) -> Phase {
        each_mode!(self, m => m.phase())
    }

    pub fn step(&mut self, input: &StepInput<'_>) -> StepOutput {
        each_mode!(self, m => m.step(input))
    }

    pub fn landed_state(&self, z: f64, takeoff_altitude_m: f64) -> Option<LandedState> {
        each_mode!(self, m => m.landed_state(z, takeoff_altitude_m))
    }

    /// The cruise speed of a mode that flies a plan, m/s, from now on (others have none).
    pub fn set_max_speed(&mut self, v: f64) {
        match self {
            Guide::Takeoff(p) => p.set_max_speed(v),
            Guide::Land(p) => p.set_max_speed(v),
            Guide::Rtl(p) => p.set_max_speed(v),
            Guide::Reposition(p) => p.set_max_speed(v),
            Guide::Mission(m) => m.set_max_speed(v),
            _ => {}
        }
    }

    /// Offboard flown: `Some(true)` for an attitude target, `Some(false)` for a setpoint.
    pub fn offboard_kind(&self) -> Option<bool> {
        match self {
            Guide::Offboard(_) => Some(false),
            Guide::Attitude(_) => Some(true),
            _ => None,
        }
    }
}
