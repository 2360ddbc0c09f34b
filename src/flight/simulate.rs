//! One simulated flight in lockstep: the deployed vehicle step ([`Vehicle::step`]: supervisor,
//! health failsafes, flight controller) flown on the simulator, one control period after
//! another on vehicle time `k * period` (no wall clock, no threads). The scenario is flown as a
//! user would fly it, through the vehicle's request channel with the commands the MAVLink
//! bridge sends: upload the mission, arm, start the mission at the takeoff time. Failures are
//! the world's: scheduled in the simulator's injector. The simulator's truth (position,
//! attitude, crash) is read for the metrics only.
//! Deterministic: the same configuration and seed give the same flight bit for bit.

use super::controller::FlightController;
use super::metrics::ErrorWindow;
use crate::config::Config;
use crate::fdi::{FdiMode, ScheduledFault};
use crate::ftc::StrategyKind;
use crate::runtime::{
    lockstep_channels, Command, Failsafe, LockstepLinks, Reply, Request, Vehicle, VehicleSettings,
};
use octoftc_hal::MOTORS;
use octoftc_mission::scenario::TAKEOFF_TIME_S;
use octoftc_mission::{MissionItem, MissionPlan, Scenario};
use octoftc_sim::{FailureEvent, Simulator, World};
use tokio::sync::oneshot;

pub use super::failures::{
    parse_failures, parse_failures_within, FailureSpec, InjectedFault, TelemetryFault,
    FAILURE_CLASSES, MAX_FAILURE_TIME_S,
};
pub use super::report::{
    DetectionReport, FlightOutcome, FlightReport, HandBack, InjectionReport, TraceSample,
    ESTIMATE_AFTER_S,
};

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
    /// The vehicle refused a command of the scenario's script (a bug of the script or of the
    /// configuration, e.g. a mission the trajectory limits cannot fly).
    #[error("the vehicle refused {command}: {reason}")]
    Refused { command: String, reason: String },
}

/// Slack for comparing a step's time with a failure's (one control period is 4 ms).
const FAILURE_TIME_EPS_S: f64 = 1e-9;
/// End of the climb, from which survival is judged, s.
const JUDGE_FROM_S: f64 = 10.0;
/// A flight that strays this far from its reference after the climb has not survived, m.
const LOST_AT_ERROR_M: f64 = 1.0;
/// Below this after the climb a flight that did not give up its scenario is lost, m.
const LOST_BELOW_ALTITUDE_M: f64 = 0.3;
/// The scenario's user arms at this time, s (the first position fix has long arrived; the
/// takeoff starts at [`TAKEOFF_TIME_S`]).
const ARM_AT_S: f64 = 0.5;
/// A flight that gave up its scenario (land, descend) and is still in the air at the end of the
/// scenario is flown on until it is down, at most this much longer, s.
const FAILSAFE_GRACE_S: f64 = 30.0;

/// Flies one scenario in lockstep simulation, for the scenario's duration.
pub fn fly(config: &Config, spec: &FlightSpec) -> Result<Flight, FlightError> {
    fly_for(config, spec, spec.scenario.duration_s())
}

/// The scenario as its user flies it: the commands, when, through the request channel.
struct ScenarioPilot {
    /// (time, command), in order.
    script: Vec<(f64, Command)>,
    next: usize,
    pending: PendingCommands,
}

impl ScenarioPilot {
    /// Upload at once, arm at [`ARM_AT_S`], start the mission at the scenario's takeoff time
    /// (its leading `HoldUntil`, which the start command replaces).
    fn new(scenario: Scenario, config: &Config) -> Result<Self, FlightError> {
        let e = &config.experiment;
        let mut items = scenario.items_for(e.hover_altitude_m, e.square_side_m);
        let start_at = match items.first() {
            Some(MissionItem::HoldUntil { time_s }) => {
                let t = *time_s;
                items.remove(0);
                t
            }
            _ => TAKEOFF_TIME_S,
        };
        // The bridge validates an upload before it reaches the vehicle; so does this user.
        MissionPlan::new(items.clone(), config.trajectory)
            .map_err(|e| FlightError::Config(e.to_string()))?;
        Ok(Self {
            script: vec![
                (0.0, Command::SetMission(items)),
                (ARM_AT_S.min(start_at), Command::Arm { force: false }),
                (start_at, Command::StartMission { first: Some(0) }),
            ],
            next: 0,
            pending: PendingCommands::default(),
        })
    }

    /// Sends the commands due by vehicle time `t` (taken by the next step).
    fn send_due(&mut self, t: f64, links: &LockstepLinks, slack: f64) -> Result<(), FlightError> {
        while let Some((at, _)) = self.script.get(self.next) {
            if *at > t + slack {
                break;
            }
            let (_, command) =
                std::mem::replace(&mut self.script[self.next], (f64::INFINITY, Command::Land));
            self.next += 1;
            self.pending.send(links, command)?;
        }
        Ok(())
    }
}

/// Commands sent through the request channel whose answers the next step gives.
#[derive(Default)]
pub(crate) struct PendingCommands(Vec<(String, oneshot::Receiver<Reply>)>);

impl PendingCommands {
    /// Sends `command` (taken by the next step).
    pub(crate) fn send(
        &mut self,
        links: &LockstepLinks,
        command: Command,
    ) -> Result<(), FlightError> {
        let name = format!("{command:?}");
        let (request, reply) = Request::new(command);
        links
            .requests
            .try_send(request)
            .map_err(|_| FlightError::Refused {
                command: name.clone(),
                reason: "request channel full".into(),
            })?;
        self.0.push((name, reply));
        Ok(())
    }

    /// Checks the answers to the commands the last step took.
    pub(crate) fn check_replies(&mut self) -> Result<(), FlightError> {
        for (name, mut rx) in self.0.drain(..) {
            match rx.try_recv() {
                Ok(Reply::Accepted) => {}
                Ok(Reply::Denied(reason)) | Ok(Reply::TemporarilyRejected(reason)) => {
                    return Err(FlightError::Refused {
                        command: name,
                        reason,
                    })
                }
                Err(_) => {
                    return Err(FlightError::Refused {
                        command: name,
                        reason: "no answer from the vehicle".into(),
                    })
                }
            }
        }
        Ok(())
    }
}

/// A scenario flown one control step at a time: the vehicle SITL flies (supervisor, health
/// failsafes, flight controller) on the simulator, and the scenario's user sending its
/// commands through the request channel. What [`fly`] drives; benches step it themselves.
pub struct LockstepFlight {
    vehicle: Vehicle<Simulator>,
    pilot: ScenarioPilot,
    links: LockstepLinks,
    config: Config,
}

impl LockstepFlight {
    /// `config` is flown as given when it was built for `spec.world` ([`Config::world`]); a
    /// configuration of another world is flown with that world's `[sim]` table.
    pub fn new(config: &Config, spec: &FlightSpec) -> Result<Self, FlightError> {
        let config = config.in_world(spec.world);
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
        // The paper's simulated FDI declares thrust losses only: a telemetry fault takes no
        // thrust, so it is not on its schedule.
        let schedule: Vec<ScheduledFault> = spec
            .failures
            .iter()
            .filter(|f| f.loses_thrust())
            .map(|f| ScheduledFault {
                motor: f.motor,
                injected_at_s: f.time_s,
                effectiveness: f.effectiveness(),
            })
            .collect();
        let controller = FlightController::new(&config, spec.strategy, spec.fdi, schedule);
        let dt = controller.period_s();
        let pilot = ScenarioPilot::new(spec.scenario, &config)?;
        let (channels, links) = lockstep_channels();
        // The supervisor settings SITL starts with (`params::Model::of`) but the speeds: the
        // paper's scenarios fly every motion at the trajectory's limits (0.3 m/s), not PX4's.
        let settings = VehicleSettings {
            trajectory: config.trajectory,
            ..Default::default()
        };
        let vehicle = Vehicle::new(sim, controller, settings, channels, dt * 1e6);
        Ok(Self {
            vehicle,
            pilot,
            links,
            config,
        })
    }

    /// One control step at vehicle time `k * period`, with the user's commands due by then.
    pub fn step(&mut self) -> Result<(), FlightError> {
        let t = self.vehicle.time_s();
        let half_period = 0.5 / self.config.control.rate_hz;
        self.pilot.send_due(t, &self.links, half_period)?;
        self.vehicle.step();
        self.pilot.pending.check_replies()?;
        // Texts are for an operator; a lockstep flight has none. Drained so none is dropped.
        while self.links.events.try_recv().is_ok() {}
        Ok(())
    }

    pub fn vehicle(&self) -> &Vehicle<Simulator> {
        &self.vehicle
    }

    pub fn vehicle_mut(&mut self) -> &mut Vehicle<Simulator> {
        &mut self.vehicle
    }

    /// The configuration flown (in the spec's world).
    pub fn config(&self) -> &Config {
        &self.config
    }
}

/// Flies one scenario for `duration_s` seconds (the plan holds its last point after its end);
/// a flight that gave up its scenario is flown on until it is down (at most
/// `FAILSAFE_GRACE_S` more). The world as in [`LockstepFlight::new`].
pub fn fly_for(config: &Config, spec: &FlightSpec, duration_s: f64) -> Result<Flight, FlightError> {
    if !duration_s.is_finite() || duration_s <= 0.0 || duration_s > 1e5 {
        return Err(FlightError::Config(format!(
            "flight duration must be in (0, 1e5] s, got {duration_s}"
        )));
    }
    let mut flight = LockstepFlight::new(config, spec)?;
    let config = flight.config.clone();
    let dt = flight.vehicle.controller().period_s();
    let steps = (duration_s / dt).round() as u64;
    let grace_steps = (FAILSAFE_GRACE_S / dt).round() as u64;
    let mut rec = Recorder::new(spec, config.experiment.metrics_window_s, dt, steps);
    loop {
        let vehicle = &flight.vehicle;
        let k = vehicle.steps();
        let t = vehicle.time_s();
        if k > steps {
            let sup = vehicle.supervisor();
            let coming_down = sup.failsafe().is_some() && sup.touchdown_s().is_none();
            if !coming_down || vehicle.hal().crashed() || k > steps + grace_steps {
                break;
            }
        }
        let in_window = t >= rec.w0 && t <= rec.w1;
        flight.vehicle.time_controller(in_window);
        flight.step()?;
        rec.observe(&flight.vehicle, spec, k, t, in_window);
    }
    Ok(rec.finish(&flight.vehicle, spec, &config, dt))
}

/// What a lockstep flight records step by step for its report.
struct Recorder {
    w0: f64,
    w1: f64,
    window: ErrorWindow,
    min_alt: f64,
    min_alt_flying: f64,
    max_yaw: f64,
    max_tilt: f64,
    lost: bool,
    saturated: u64,
    trace: Vec<TraceSample>,
    cpu: f64,
    /// The command of each failure's motor at the last step at or before its time (kept once a
    /// step at or after that time shows the failure came).
    commanded: Vec<Option<f64>>,
    came: Vec<bool>,
    declared_after: Vec<Option<f64>>,
    handbacks: Vec<HandBack>,
    fdi_revision: u32,
    declared: [f64; MOTORS],
    step_times: Vec<f64>,
}

impl Recorder {
    fn new(spec: &FlightSpec, [w0, w1]: [f64; 2], dt: f64, steps: u64) -> Self {
        Self {
            w0,
            w1,
            window: ErrorWindow::new(w0, w1),
            min_alt: f64::INFINITY,
            min_alt_flying: f64::INFINITY,
            max_yaw: 0.0,
            max_tilt: 0.0,
            lost: false,
            saturated: 0,
            trace: Vec::with_capacity(
                (steps as usize)
                    .checked_div(spec.trace_every)
                    .map_or(0, |n| n + 1),
            ),
            cpu: 0.0,
            commanded: vec![None; spec.failures.len()],
            came: vec![false; spec.failures.len()],
            declared_after: vec![None; spec.failures.len()],
            handbacks: Vec::new(),
            fdi_revision: 0,
            declared: [1.0; MOTORS],
            step_times: Vec::with_capacity(((w1 - w0).max(0.0) / dt) as usize + 2),
        }
    }

    /// The step `k` just flown at vehicle time `t`.
    fn observe(
        &mut self,
        vehicle: &Vehicle<Simulator>,
        spec: &FlightSpec,
        k: u64,
        t: f64,
        in_window: bool,
    ) {
        if in_window {
            let d = vehicle.controller_s();
            self.cpu += d;
            self.step_times.push(d);
        }
        let tel = vehicle.telemetry();
        if tel.saturated {
            self.saturated += 1;
        }
        self.observe_failures(vehicle, spec, t);
        let truth = vehicle.hal().truth();
        let reference = tel.reference_m;
        let err: [f64; 3] = std::array::from_fn(|i| truth.position_m[i] - reference[i]);
        self.window.push(t, err);
        if in_window {
            let [phi, theta, psi] = truth.attitude_rad;
            self.max_yaw = self
                .max_yaw
                .max(octoftc_hal::frames::wrap_pi(psi).abs().to_degrees());
            self.max_tilt = self.max_tilt.max(
                (phi.cos() * theta.cos())
                    .clamp(-1.0, 1.0)
                    .acos()
                    .to_degrees(),
            );
        }
        if t >= JUDGE_FROM_S {
            self.min_alt = self.min_alt.min(truth.position_m[2]);
        }
        if t >= JUDGE_FROM_S && vehicle.supervisor().failsafe().is_none() {
            self.min_alt_flying = self.min_alt_flying.min(truth.position_m[2]);
            let n = (err[0] * err[0] + err[1] * err[1] + err[2] * err[2]).sqrt();
            if !n.is_finite() || n > LOST_AT_ERROR_M {
                self.lost = true;
            }
        }
        if spec.trace_every > 0 && k.is_multiple_of(spec.trace_every as u64) {
            self.trace.push(TraceSample {
                t,
                position: truth.position_m,
                reference,
                velocity: truth.velocity_m_s,
                attitude: truth.attitude_rad,
                command_rad_s: tel.motor_command_rad_s,
                speed_rad_s: truth.motor_speed_rad_s,
                current_a: tel.esc.map(|e| e.current_a),
                fdi_effectiveness: tel.fdi_effectiveness,
            });
        }
    }

    /// Each failure's command when it came, the FDI's estimate 1 s after it, and hand-backs.
    fn observe_failures(&mut self, vehicle: &Vehicle<Simulator>, spec: &FlightSpec, t: f64) {
        let tel = vehicle.telemetry();
        for ((c, came), f) in self
            .commanded
            .iter_mut()
            .zip(&mut self.came)
            .zip(&spec.failures)
        {
            if t <= f.time_s + FAILURE_TIME_EPS_S {
                *c = tel.motor_command_rad_s.get(f.motor - 1).copied();
            }
            *came |= t + FAILURE_TIME_EPS_S >= f.time_s;
        }
        let status = vehicle.controller().fdi_status();
        for (d, f) in self.declared_after.iter_mut().zip(&spec.failures) {
            if d.is_none() && t + FAILURE_TIME_EPS_S >= f.time_s + ESTIMATE_AFTER_S {
                *d = status.effectiveness.get(f.motor - 1).copied();
            }
        }
        if status.revision != self.fdi_revision {
            self.fdi_revision = status.revision;
            for (i, (was, now)) in self
                .declared
                .iter_mut()
                .zip(status.effectiveness)
                .enumerate()
            {
                if *was < 1.0 && now >= 1.0 {
                    self.handbacks.push(HandBack {
                        motor: i + 1,
                        at_s: t,
                    });
                }
                *was = now;
            }
        }
    }

    /// The flight's report and trace, once it has ended.
    fn finish(
        self,
        vehicle: &Vehicle<Simulator>,
        spec: &FlightSpec,
        config: &Config,
        dt: f64,
    ) -> Flight {
        let crashed = vehicle.hal().crashed();
        let health = vehicle.controller().health().copied();
        let sup = vehicle.supervisor();
        let failsafe = sup.failsafe();
        let touchdown = sup
            .touchdown_s()
            .filter(|td| failsafe.is_some_and(|(_, at)| *td >= at));
        let outcome = match (crashed, failsafe, touchdown) {
            (true, _, _) => FlightOutcome::Crashed,
            (false, Some((Failsafe::Land, _)), Some(_)) => FlightOutcome::Landed,
            (false, Some((Failsafe::Descend, _)), Some(_)) => FlightOutcome::Descended,
            // Gave up the scenario and still not down after the grace time.
            (false, Some(_), None) => FlightOutcome::Lost,
            (false, None, _) if self.lost || self.min_alt_flying <= LOST_BELOW_ALTITUDE_M => {
                FlightOutcome::Lost
            }
            (false, None, _) => FlightOutcome::Survived,
        };
        let report = FlightReport {
            strategy: spec.strategy,
            scenario: spec.scenario,
            seed: spec.seed,
            fdi: spec.fdi,
            world: spec.world,
            survived: outcome == FlightOutcome::Survived,
            rms: self.window.rms(),
            max: self.window.max(),
            metrics_window_s: [self.w0, self.w1],
            min_altitude_m: if self.min_alt.is_finite() {
                self.min_alt
            } else {
                0.0
            },
            max_yaw_error_deg: self.max_yaw,
            max_tilt_deg: self.max_tilt,
            detections: detection_reports(vehicle, spec),
            injections: injection_reports(
                spec,
                &self.commanded,
                &self.came,
                &self.declared_after,
                config.airframe.thrust_coeff,
            ),
            handbacks: self.handbacks,
            fdi_effectiveness_end: vehicle.controller().fdi_status().effectiveness,
            saturated_steps: self.saturated,
            saturated_time_s: self.saturated as f64 * dt,
            control_steps: vehicle.steps(),
            health_decision: health.map(|h| h.decision()),
            health,
            crashed,
            outcome,
            failsafe: failsafe.map(|f| f.0),
            failsafe_at_s: failsafe.map(|f| f.1),
            touchdown_at_s: touchdown,
            final_mode: sup.mode(),
            controller_cpu_s: self.cpu,
            controller_step_s: self.step_times,
        };
        Flight {
            report,
            trace: self.trace,
        }
    }
}

/// Each FDI decision with the injection it answers (the latest on its motor at or before it).
fn detection_reports(vehicle: &Vehicle<Simulator>, spec: &FlightSpec) -> Vec<DetectionReport> {
    vehicle
        .controller()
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
        .collect()
}

/// Each injection with the command its motor had when it came (and that command's force) and
/// the FDI's effectiveness 1 s after it.
fn injection_reports(
    spec: &FlightSpec,
    commanded: &[Option<f64>],
    came: &[bool],
    declared_after: &[Option<f64>],
    kf: f64,
) -> Vec<InjectionReport> {
    spec.failures
        .iter()
        .zip(commanded.iter().zip(came))
        .zip(declared_after)
        .map(|((f, (c, came)), d)| (f, c.filter(|_| *came), *d))
        .map(|(f, c, d)| InjectionReport {
            motor: f.motor,
            injected_at_s: f.time_s,
            class: f.name(),
            effectiveness: f.effectiveness(),
            commanded_rad_s: c,
            commanded_force_n: c.map(|w| kf * w * w),
            declared_after_1s: d,
        })
        .collect()
}
