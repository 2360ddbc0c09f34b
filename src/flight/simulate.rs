//! One simulated flight in lockstep: the simulator advances to each control instant, the
//! controller reads the simulated devices through the HAL traits and commands the motors.
//! Deterministic: the same configuration and seed give the same flight bit for bit.

use super::controller::{FlightController, Measurements};
use super::metrics::{AxisErrors, ErrorWindow};
use crate::config::Config;
use crate::fdi::{DetectionKind, Evidence, FaultClass, FdiMode, ScheduledFault};
use crate::ftc::{HealthDecision, HealthStatus, StrategyKind};
use octoftc_hal::{EscTelemetry, Imu, ImuSample, MotorOutputs, PositionSource, MOTORS};
use octoftc_mission::{MissionFollower, MissionPlan, Scenario};
use octoftc_sim::{FailureEvent, Fault, MotorFailure, Simulator, World};
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// One motor fault to inject.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FailureSpec {
    /// Motor number, 1..=8.
    pub motor: usize,
    pub time_s: f64,
    /// How it fails; the paper's failures are `stop` (the drive stops, the propeller
    /// freewheels down).
    pub failure: MotorFailure,
}

impl FailureSpec {
    /// The simulator fault that carries this failure out.
    pub fn fault(&self) -> Fault {
        Fault::MotorFailure {
            motor: self.motor,
            failure: self.failure,
        }
    }

    /// Thrust the motor still gives after the fault (0 for a complete loss).
    pub fn effectiveness(&self) -> f64 {
        self.failure.effectiveness()
    }
}

/// Parses `paper`, `none`, or `M@T[:CLASS],...`: motor M at time T s, CLASS one of `stop` (the
/// default, the paper's), `brake`, `seize`, `prop_loss`, `desync`, or a number in (0, 1) for a
/// partial loss.
pub fn parse_failures(text: &str, config: &Config) -> Result<Vec<FailureSpec>, String> {
    match text.trim() {
        "paper" => Ok(config
            .experiment
            .failed_motors_in_order
            .iter()
            .zip(&config.experiment.failure_times_s)
            .map(|(&motor, &time_s)| FailureSpec {
                motor,
                time_s,
                failure: MotorFailure::Stop,
            })
            .collect()),
        "none" | "" => Ok(Vec::new()),
        list => list
            .split(',')
            .map(|item| {
                let bad = || {
                    format!(
                        "bad failure '{item}': expected MOTOR@TIME[:CLASS], CLASS one of stop, brake, \
                         seize, prop_loss, desync or a number in (0, 1), e.g. 6@18.28 or 6@18.28:brake or 6@18.28:0.5"
                    )
                };
                let (m, rest) = item.trim().split_once('@').ok_or_else(bad)?;
                let (t, class) = match rest.split_once(':') {
                    Some((t, c)) => (t, Some(c)),
                    None => (rest, None),
                };
                let motor: usize = m.trim().parse().map_err(|_| bad())?;
                let time_s: f64 = t.trim().parse().map_err(|_| bad())?;
                let failure = match class {
                    Some(c) => c
                        .parse::<MotorFailure>()
                        .map_err(|e| format!("bad failure '{item}': {e}"))?,
                    None => MotorFailure::Stop,
                };
                if !(1..=MOTORS).contains(&motor) {
                    return Err(format!("bad failure '{item}': motor {motor} is not 1..8"));
                }
                if !time_s.is_finite() || time_s < 0.0 {
                    return Err(format!("bad failure '{item}': time must be a number >= 0"));
                }
                Ok(FailureSpec {
                    motor,
                    time_s,
                    failure,
                })
            })
            .collect(),
    }
}

/// What to fly.
#[derive(Debug, Clone, PartialEq)]
pub struct FlightSpec {
    pub scenario: Scenario,
    pub strategy: StrategyKind,
    pub seed: u64,
    pub fdi: FdiMode,
    /// The simulated world (`paper`: the plant is the controller's model).
    pub world: World,
    pub failures: Vec<FailureSpec>,
    /// Keep a trace sample every this many control steps (0: no trace).
    pub trace_every: usize,
}

/// How one injected fault was detected.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DetectionReport {
    pub motor: usize,
    pub injected_at_s: Option<f64>,
    pub detected_at_s: f64,
    pub latency_s: Option<f64>,
    pub kind: DetectionKind,
    /// What the FDI believed happened.
    pub class: FaultClass,
    pub effectiveness: f64,
    /// The residuals behind the decision.
    pub evidence: Evidence,
}

/// How a flight ended, as a user would tell it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightOutcome {
    /// Flew the scenario to its end within the error bound.
    Survived,
    /// The stack gave up the scenario (health said land) and landed under control.
    Landed,
    /// The stack gave up the scenario and came down in an emergency descent, not crashed.
    Descended,
    /// Hit the ground too fast or tilted past the crash limit.
    Crashed,
    /// Strayed more than the error bound from the reference without crashing (yet).
    Lost,
}

/// One trace sample (for CSV output and plots).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TraceSample {
    pub t: f64,
    pub position: [f64; 3],
    pub reference: [f64; 3],
    pub velocity: [f64; 3],
    pub attitude: [f64; 3],
    pub command_rad_s: [f64; MOTORS],
    pub speed_rad_s: [f64; MOTORS],
    pub current_a: [f64; MOTORS],
    pub fdi_effectiveness: [f64; MOTORS],
}

/// The result of one flight.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FlightReport {
    pub strategy: StrategyKind,
    pub scenario: Scenario,
    pub seed: u64,
    pub fdi: FdiMode,
    pub survived: bool,
    /// RMS of the position errors over the metrics window, m.
    pub rms: AxisErrors,
    /// Largest absolute position errors over the metrics window, m.
    pub max: AxisErrors,
    pub metrics_window_s: [f64; 2],
    /// Lowest altitude after the climb (from 10 s on), m.
    pub min_altitude_m: f64,
    /// Largest heading error over the metrics window, degrees (the reference heading is 0).
    pub max_yaw_error_deg: f64,
    /// Largest tilt (angle between body z and vertical) over the metrics window, degrees.
    pub max_tilt_deg: f64,
    pub detections: Vec<DetectionReport>,
    /// Control steps in which some motor was at a limit.
    pub saturated_steps: u64,
    /// Time with some motor at a limit while active, s (`saturated_steps` times the period).
    pub saturated_time_s: f64,
    pub control_steps: u64,
    pub health: Option<HealthStatus>,
    pub health_decision: Option<HealthDecision>,
    pub crashed: bool,
    pub outcome: FlightOutcome,
    /// Wall-clock time the controller spent inside the metrics window, s (not deterministic).
    #[serde(skip)]
    pub controller_cpu_s: f64,
    /// Per-step controller times inside the window, s (not deterministic).
    #[serde(skip)]
    pub controller_step_s: Vec<f64>,
}

/// A flight and its trace.
#[derive(Debug, Clone)]
pub struct Flight {
    pub report: FlightReport,
    pub trace: Vec<TraceSample>,
}

#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("invalid failure: {0}")]
    Failure(String),
}

/// Altitude of the climb's end, from which survival is judged, s.
const JUDGE_FROM_S: f64 = 10.0;
/// A flight that strays this far from its reference after the climb has not survived, m.
const LOST_AT_ERROR_M: f64 = 1.0;

/// Flies one scenario in lockstep simulation, for the scenario's duration.
pub fn fly(config: &Config, spec: &FlightSpec) -> Result<Flight, FlightError> {
    fly_for(config, spec, spec.scenario.duration_s())
}

/// Flies one scenario for `duration_s` seconds (the plan holds its last point after its end).
pub fn fly_for(config: &Config, spec: &FlightSpec, duration_s: f64) -> Result<Flight, FlightError> {
    if !duration_s.is_finite() || duration_s <= 0.0 || duration_s > 1e5 {
        return Err(FlightError::Config(format!(
            "flight duration must be in (0, 1e5] s, got {duration_s}"
        )));
    }
    config.validate().map_err(FlightError::Config)?;
    let mut sim = Simulator::new(config.airframe.clone(), config.sim.clone(), spec.seed)
        .map_err(|e| FlightError::Config(e.to_string()))?;
    for f in &spec.failures {
        sim.injector_mut()
            .schedule(FailureEvent {
                time_s: f.time_s,
                fault: f.fault(),
            })
            .map_err(|e| FlightError::Failure(e.to_string()))?;
    }
    let schedule: Vec<ScheduledFault> = spec
        .failures
        .iter()
        .map(|f| ScheduledFault {
            motor: f.motor,
            injected_at_s: f.time_s,
            effectiveness: f.effectiveness(),
        })
        .collect();
    let mut controller = FlightController::new(config, spec.strategy, spec.fdi, schedule);
    let e = &config.experiment;
    let items = spec.scenario.items_for(e.hover_altitude_m, e.square_side_m);
    let plan = MissionPlan::new(items, config.trajectory)
        .map_err(|e| FlightError::Config(e.to_string()))?;
    let mut follower = MissionFollower::new(plan, [0.0; 3]);

    let dt = controller.period_s();
    let steps = (duration_s / dt).round() as u64;
    let [w0, w1] = e.metrics_window_s;
    let mut window = ErrorWindow::new(w0, w1);
    let mut min_alt = f64::INFINITY;
    let mut max_yaw: f64 = 0.0;
    let mut max_tilt: f64 = 0.0;
    let mut lost = false;
    let mut saturated = 0u64;
    let mut trace = Vec::new();
    let mut cpu = 0.0;
    let mut step_times = Vec::new();
    let takeoff_at = octoftc_mission::scenario::TAKEOFF_TIME_S;
    let mut last_imu = ImuSample::default();
    for k in 0..=steps {
        let t = k as f64 * dt;
        sim.step_to(t);
        let imu = sim.read_imu().unwrap_or(last_imu);
        last_imu = imu;
        let position = sim.read_position().unwrap_or(None);
        let esc = sim.read_esc().unwrap_or_default();
        let (p_est, v_est) = controller.estimate();
        let reference = follower.update(t, p_est, v_est);
        let active = t >= takeoff_at && !sim.crashed();
        let m = Measurements { imu, position, esc };
        let in_window = t >= w0 && t <= w1;
        let started = in_window.then(Instant::now);
        let out = controller.step(t, &m, &reference, 0.0, active);
        if let Some(s) = started {
            let d = s.elapsed().as_secs_f64();
            cpu += d;
            step_times.push(d);
        }
        // A refused command keeps the previous one in force; the controller never sends NaN.
        let _ = sim.set_speeds(&out.command);
        if active && out.allocation.saturated {
            saturated += 1;
        }
        let truth = *sim.truth();
        let err = std::array::from_fn(|i| truth.position_m[i] - reference.position[i]);
        window.push(t, err);
        if t >= w0 && t <= w1 {
            let [phi, theta, psi] = truth.attitude_rad;
            max_yaw = max_yaw.max(crate::control::smc::wrap_angle(psi).abs().to_degrees());
            max_tilt = max_tilt.max(
                (phi.cos() * theta.cos())
                    .clamp(-1.0, 1.0)
                    .acos()
                    .to_degrees(),
            );
        }
        if t >= JUDGE_FROM_S {
            min_alt = min_alt.min(truth.position_m[2]);
            let n = (err[0] * err[0] + err[1] * err[1] + err[2] * err[2]).sqrt();
            if !n.is_finite() || n > LOST_AT_ERROR_M {
                lost = true;
            }
        }
        if spec.trace_every > 0 && k % spec.trace_every as u64 == 0 {
            trace.push(TraceSample {
                t,
                position: truth.position_m,
                reference: reference.position,
                velocity: truth.velocity_m_s,
                attitude: truth.attitude_rad,
                command_rad_s: out.command.speed_rad_s,
                speed_rad_s: truth.motor_speed_rad_s,
                current_a: esc.map(|e| e.current_a),
                fdi_effectiveness: controller.fdi_status().effectiveness,
            });
        }
    }
    let detections = controller
        .detections()
        .iter()
        .map(|d| {
            let injected = spec
                .failures
                .iter()
                .filter(|f| f.motor == d.motor && f.time_s <= d.time_s)
                .map(|f| f.time_s)
                .fold(None, |acc: Option<f64>, t| {
                    Some(acc.map_or(t, |a| a.max(t)))
                });
            DetectionReport {
                motor: d.motor,
                injected_at_s: injected,
                detected_at_s: d.time_s,
                latency_s: injected.map(|i| d.time_s - i),
                kind: d.kind,
                class: d.class,
                effectiveness: d.effectiveness,
                evidence: d.evidence,
            }
        })
        .collect();
    let crashed = sim.crashed();
    let health = controller.health().copied();
    let report = FlightReport {
        strategy: spec.strategy,
        scenario: spec.scenario,
        seed: spec.seed,
        fdi: spec.fdi,
        survived: !crashed && !lost && min_alt > 0.3,
        rms: window.rms(),
        max: window.max(),
        metrics_window_s: [w0, w1],
        min_altitude_m: if min_alt.is_finite() { min_alt } else { 0.0 },
        max_yaw_error_deg: max_yaw,
        max_tilt_deg: max_tilt,
        detections,
        saturated_steps: saturated,
        saturated_time_s: saturated as f64 * dt,
        control_steps: steps + 1,
        health_decision: health.map(|h| h.decision()),
        health,
        crashed,
        outcome: if crashed {
            FlightOutcome::Crashed
        } else if lost || min_alt <= 0.3 {
            FlightOutcome::Lost
        } else {
            FlightOutcome::Survived
        },
        controller_cpu_s: cpu,
        controller_step_s: step_times,
    };
    Ok(Flight { report, trace })
}
