//! One flight of the stopping check behind `MPC_XY_VEL_MAX` (`ftc::stopping`), in lockstep
//! simulation: the vehicle SITL flies (PX4's guided speeds, the envelope, the fused FDI) takes
//! off to [`StopSpec::altitude_m`], flies a straight line north at [`StopSpec::speed_m_s`]
//! (DO_REPOSITION with a speed), loses a set of motors at once 1 s after reaching full speed
//! (MAV_CMD_INJECT_FAILURE's command), and [`StopSpec::reaction_s`] later its user pauses it
//! (DO_REPOSITION without a position: hold here). Measured: how far beyond the failure point it
//! flew on along its track, the height it lost, and whether it stayed in the air.
//! Deterministic: the same configuration, world and seed give the same flight bit for bit.

use super::controller::FlightController;
use super::simulate::{FlightError, PendingCommands};
use crate::config::Config;
use crate::fdi::FdiMode;
use crate::ftc::StrategyKind;
use crate::runtime::{lockstep_channels, Command, LockstepLinks, Motors, Vehicle, VehicleSettings};
use octoftc_hal::MOTORS;
use octoftc_sim::{Simulator, World};

/// The user arms at this time, s (the first position fix has long arrived).
const ARM_AT_S: f64 = 0.5;
/// The track's far end, m north of home (well inside the default 600 m fence).
const TRACK_M: f64 = 400.0;
/// Full speed: this fraction of the commanded speed, measured (the simulator's truth).
const FULL_SPEED_FRACTION: f64 = 0.97;
/// Flown on at full speed before the failure, s (the speed settles).
const AT_FULL_SPEED_S: f64 = 1.0;
/// Below this horizontal speed the vehicle has stopped, m/s.
const STOPPED_M_S: f64 = 0.2;
/// Longest wait for each phase (takeoff, reaching full speed), s of vehicle time.
const PHASE_TIMEOUT_S: f64 = 60.0;
/// Flown on after the pause, s: the brake and the settling (PX4's pause overshoots and settles
/// within about 10 s at these gains).
const AFTER_PAUSE_S: f64 = 20.0;
/// Below this height above home after the failure the vehicle is lost, m.
const LOST_BELOW_M: f64 = 0.3;

/// What to fly.
#[derive(Debug, Clone, PartialEq)]
pub struct StopSpec {
    pub world: World,
    pub seed: u64,
    /// The motors (1-based) that stop together at full speed.
    pub motors: Vec<usize>,
    /// The commanded horizontal speed, m/s (capped by the envelope's `MPC_XY_VEL_MAX`).
    pub speed_m_s: f64,
    /// The altitude flown, m above home.
    pub altitude_m: f64,
    /// From the failure to the user's pause, s.
    pub reaction_s: f64,
}

/// What one flight measured.
#[derive(Debug, Clone, PartialEq)]
pub struct StopResult {
    /// Horizontal speed when the motors stopped, m/s.
    pub speed_at_failure_m_s: f64,
    /// The furthest point along the track beyond the failure point, m.
    pub distance_m: f64,
    /// Along the track from the failure point to where the speed first fell below 0.2 m/s
    /// after the pause, m (`None`: it never did).
    pub stopped_at_m: Option<f64>,
    /// Height at the failure less the lowest height after it, m.
    pub height_lost_m: f64,
    /// Not crashed, and never below 0.3 m after the failure.
    pub survived: bool,
    /// A failsafe the vehicle took on its own (e.g. health's "land"), with its name.
    pub failsafe: Option<String>,
    /// The motors (1-based) the FDI holds failed or partly failed at the end.
    pub declared: Vec<usize>,
}

/// The commands sent and the answers still to read.
struct User {
    links: LockstepLinks,
    pending: PendingCommands,
}

impl User {
    fn send(&mut self, command: Command) -> Result<(), FlightError> {
        self.pending.send(&self.links, command)
    }

    /// Checks the answers to the commands the last step took, and drops its events.
    fn check_replies(&mut self) -> Result<(), FlightError> {
        self.pending.check_replies()?;
        while self.links.events.try_recv().is_ok() {}
        Ok(())
    }
}

fn check(spec: &StopSpec) -> Result<(), FlightError> {
    let bad = |what: String| Err(FlightError::Config(what));
    if spec.motors.is_empty() || spec.motors.iter().any(|m| !(1..=MOTORS).contains(m)) {
        return bad(format!(
            "motors must be 1..={MOTORS}, got {:?}",
            spec.motors
        ));
    }
    if !(spec.speed_m_s.is_finite() && spec.speed_m_s > 0.0 && spec.speed_m_s <= 30.0) {
        return bad(format!(
            "speed must be in (0, 30] m/s, got {}",
            spec.speed_m_s
        ));
    }
    if !(spec.altitude_m.is_finite() && (2.0..=100.0).contains(&spec.altitude_m)) {
        return bad(format!(
            "altitude must be in [2, 100] m, got {}",
            spec.altitude_m
        ));
    }
    if !(spec.reaction_s.is_finite() && (0.0..=10.0).contains(&spec.reaction_s)) {
        return bad(format!(
            "reaction must be in [0, 10] s, got {}",
            spec.reaction_s
        ));
    }
    Ok(())
}

/// Flies `spec` with `config` (in `spec.world`) and the supervisor settings SITL starts with
/// (`params::Model::of`: PX4's guided speeds, the envelope), the STSMC and the fused FDI.
pub fn fly_stop(config: &Config, spec: &StopSpec) -> Result<StopResult, FlightError> {
    check(spec)?;
    let config = config.in_world(spec.world);
    config.validate().map_err(FlightError::Config)?;
    let sim = Simulator::new(config.airframe.clone(), config.sim.clone(), spec.seed)
        .map_err(|e| FlightError::Config(e.to_string()))?;
    let strategy = StrategyKind::Stsmc;
    let settings: VehicleSettings = crate::params::Model::of(&config, strategy).settings;
    let controller = FlightController::new(&config, strategy, FdiMode::default(), Vec::new());
    let dt = controller.period_s();
    let (channels, links) = lockstep_channels();
    let mut v = Vehicle::new(sim, controller, settings, channels, dt * 1e6);
    let mut user = User {
        links,
        pending: PendingCommands::default(),
    };
    let step = |v: &mut Vehicle<Simulator>, user: &mut User| -> Result<(), FlightError> {
        v.step();
        user.check_replies()
    };
    let until = |v: &mut Vehicle<Simulator>,
                 user: &mut User,
                 what: &str,
                 done: &dyn Fn(&Vehicle<Simulator>) -> bool|
     -> Result<(), FlightError> {
        let end = v.time_s() + PHASE_TIMEOUT_S;
        while !done(v) {
            if v.time_s() > end || v.hal().crashed() {
                return Err(FlightError::Config(format!(
                    "{what} not reached within {PHASE_TIMEOUT_S} s"
                )));
            }
            step(v, user)?;
        }
        Ok(())
    };
    until(&mut v, &mut user, "arming time", &|v| {
        v.time_s() >= ARM_AT_S
    })?;
    user.send(Command::Arm { force: false })?;
    user.send(Command::Takeoff {
        altitude_m: Some(spec.altitude_m),
    })?;
    step(&mut v, &mut user)?;
    let alt = spec.altitude_m;
    until(&mut v, &mut user, "the takeoff altitude", &|v| {
        v.hal().truth().position_m[2] > alt - 0.3
            && v.supervisor().mode() == crate::runtime::FlightMode::Hold
    })?;
    user.send(Command::Reposition {
        xy_m: Some([TRACK_M, 0.0]),
        altitude_m: None,
        yaw_rad: None,
        speed_m_s: Some(spec.speed_m_s),
        change_mode: true,
    })?;
    step(&mut v, &mut user)?;
    let target = spec
        .speed_m_s
        .min(v.supervisor().settings().envelope.max_xy_speed_m_s);
    until(&mut v, &mut user, "full speed", &|v| {
        let [vx, vy, _] = v.hal().truth().velocity_m_s;
        vx.hypot(vy) >= FULL_SPEED_FRACTION * target
    })?;
    let steady = v.time_s() + AT_FULL_SPEED_S;
    until(&mut v, &mut user, "steady full speed", &|v| {
        v.time_s() >= steady
    })?;
    let t0 = v.hal().truth();
    let (p0, [vx, vy, _]) = (t0.position_m, t0.velocity_m_s);
    let speed_at_failure_m_s = vx.hypot(vy);
    let u = [vx / speed_at_failure_m_s, vy / speed_at_failure_m_s];
    for &m in &spec.motors {
        user.send(Command::InjectMotorFailure {
            motors: Motors::One(m),
            effectiveness: 0.0,
        })?;
    }
    let t_fail = v.time_s();
    let (mut distance_m, mut lowest, mut stopped_at_m) = (0.0_f64, p0[2], None);
    let mut paused = false;
    let end = t_fail + spec.reaction_s + AFTER_PAUSE_S;
    while v.time_s() < end && !v.hal().crashed() {
        if !paused && v.time_s() >= t_fail + spec.reaction_s {
            user.send(Command::Reposition {
                xy_m: None,
                altitude_m: None,
                yaw_rad: None,
                speed_m_s: None,
                change_mode: true,
            })?;
            paused = true;
        }
        step(&mut v, &mut user)?;
        let t = v.hal().truth();
        let along = (t.position_m[0] - p0[0]) * u[0] + (t.position_m[1] - p0[1]) * u[1];
        distance_m = distance_m.max(along);
        lowest = lowest.min(t.position_m[2]);
        let [vx, vy, _] = t.velocity_m_s;
        if paused && stopped_at_m.is_none() && vx.hypot(vy) < STOPPED_M_S {
            stopped_at_m = Some(along);
        }
    }
    Ok(StopResult {
        speed_at_failure_m_s,
        distance_m,
        stopped_at_m,
        height_lost_m: p0[2] - lowest,
        survived: !v.hal().crashed() && lowest > LOST_BELOW_M,
        failsafe: v.supervisor().failsafe().map(|(f, _)| format!("{f:?}")),
        declared: (1..=MOTORS)
            .filter(|m| v.controller().fdi_status().effectiveness[m - 1] < 1.0)
            .collect(),
    })
}
