//! [`Vehicle`]: the control loop. One [`Vehicle::step`] reads the HAL, lets the supervisor pick
//! the reference, runs the flight controller and commands the motors; [`Vehicle::run`] paces
//! the steps on a [`Clock`] and measures their timing. Requests come in and telemetry, events
//! and log samples go out through bounded channels that never block a step: a full channel
//! drops the sample (counted) rather than wait.

use super::commander::ArmContext;
use super::hal::{InjectError, Truth};
use super::supervisor::{Guidance, SensorState, Supervisor, VehicleSettings};
use super::timing::{LoopTiming, TimingSummary};
use super::{
    Clock, Command, Event, FlightHal, FlightMode, Motors, Rebuild, Reply, Request, Severity,
    Telemetry,
};
use crate::config::Config;
use crate::fdi::{DetectionKind, FdiMode};
use crate::flight::{FlightController, Measurements, StepOutput};
use crate::ftc::{HealthDecision, StrategyKind};
use octoftc_hal::{EscSample, ImuSample, PositionSample, MOTORS};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

mod own_commands;
mod sensing;
#[cfg(all(test, feature = "sim"))]
mod tests;

use own_commands::MotorTest;

/// Requests the loop takes per step at most (bounded work per step).
pub const MAX_REQUESTS_PER_STEP: usize = 16;
/// Capacity of the request channel.
pub const REQUEST_CAPACITY: usize = 64;
/// Capacity of the event channel.
pub const EVENT_CAPACITY: usize = 256;
/// Capacity of the log channel.
pub const LOG_CAPACITY: usize = 1024;
/// Flight-data log rate, Hz of vehicle time.
pub const LOG_RATE_HZ: f64 = 50.0;
/// Arming is refused this long after a controller replacement (the estimator converges), s.
pub const SETTLE_S: f64 = 1.0;
/// The loop timing in the telemetry is refreshed every this many steps.
pub const TIMING_REFRESH_STEPS: u64 = 50;
/// Loop timing is logged every this many wall seconds.
pub const TIMING_REPORT_S: f64 = 10.0;

/// Battery model (not in the paper): a 4S LiPo of this capacity, Ah.
const BATTERY_CAPACITY_AH: f64 = 5.0;
const BATTERY_CELLS: f64 = 4.0;
const BATTERY_RESISTANCE_OHM: f64 = 0.01;
/// Avionics draw, A.
const AVIONICS_A: f64 = 0.5;
/// Longest motor test, s (PX4 caps DO_MOTOR_TEST's timeout at 3 s, and uses 3 s for 0).
pub const MOTOR_TEST_MAX_S: f64 = 3.0;
/// A shutdown stops the loop this long after its acknowledgement (PX4 waits 400 ms too).
const SHUTDOWN_DELAY: Duration = Duration::from_millis(400);

/// One row of the flight-data CSV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogSample {
    pub telemetry: Telemetry,
    pub truth: Option<Truth>,
}

/// The loop's ends of the channels. A lockstep flight ([`lockstep_channels`]) has no telemetry
/// watch and no log: its driver reads [`Vehicle::telemetry`] after each step.
pub struct VehicleChannels {
    pub requests: mpsc::Receiver<Request>,
    pub telemetry: Option<watch::Sender<Telemetry>>,
    pub events: mpsc::Sender<Event>,
    pub log: Option<mpsc::Sender<LogSample>>,
}

/// The other ends, for the bridge and the logger.
pub struct VehicleLinks {
    pub requests: mpsc::Sender<Request>,
    pub telemetry: watch::Receiver<Telemetry>,
    pub events: mpsc::Receiver<Event>,
    pub log: mpsc::Receiver<LogSample>,
}

/// Makes the channels between a vehicle and the rest.
pub fn channels(initial: Telemetry) -> (VehicleChannels, VehicleLinks) {
    let (req_tx, req_rx) = mpsc::channel(REQUEST_CAPACITY);
    let (tel_tx, tel_rx) = watch::channel(initial);
    let (ev_tx, ev_rx) = mpsc::channel(EVENT_CAPACITY);
    let (log_tx, log_rx) = mpsc::channel(LOG_CAPACITY);
    (
        VehicleChannels {
            requests: req_rx,
            telemetry: Some(tel_tx),
            events: ev_tx,
            log: Some(log_tx),
        },
        VehicleLinks {
            requests: req_tx,
            telemetry: tel_rx,
            events: ev_rx,
            log: log_rx,
        },
    )
}

/// The driver's ends of a lockstep vehicle's channels: requests in, events out.
pub struct LockstepLinks {
    pub requests: mpsc::Sender<Request>,
    pub events: mpsc::Receiver<Event>,
}

/// Channels for a vehicle stepped in lockstep by its driver (no telemetry watch, no flight log:
/// nothing costly per step).
pub fn lockstep_channels() -> (VehicleChannels, LockstepLinks) {
    let (req_tx, req_rx) = mpsc::channel(REQUEST_CAPACITY);
    let (ev_tx, ev_rx) = mpsc::channel(EVENT_CAPACITY);
    (
        VehicleChannels {
            requests: req_rx,
            telemetry: None,
            events: ev_tx,
            log: None,
        },
        LockstepLinks {
            requests: req_tx,
            events: ev_rx,
        },
    )
}

/// The control loop of one vehicle over a HAL `H`.
pub struct Vehicle<H: FlightHal> {
    hal: H,
    controller: FlightController,
    pending_controller: Option<Box<FlightController>>,
    supervisor: Supervisor,
    channels: VehicleChannels,
    k: u64,
    dt: f64,
    /// The last fresh IMU sample (what a blind step propagates the estimate with).
    last_imu: ImuSample,
    last_esc: [EscSample; MOTORS],
    /// This step's position fix is fresh (not latched: a fix that goes stale clears it).
    position_ok: bool,
    imu_ok: bool,
    /// A fresh sample was seen since the start, and its staleness was said (once per outage).
    position_seen: bool,
    position_stale_said: bool,
    imu_seen: bool,
    imu_stale_said: bool,
    /// Motors whose ESC telemetry is older than FS_ESC_LOSS_T this step.
    esc_stale: [bool; MOTORS],
    /// What MAV_CMD_INJECT_FAILURE left each motor (1 untouched, 0 off): the pre-arm checks
    /// see it (a simulated HAL only).
    injected: [f64; MOTORS],
    esc_seen: bool,
    esc_stale_said: bool,
    settle_until: f64,
    timing: LoopTiming,
    window: TimingSummary,
    /// `timing.total()`, refreshed every [`TIMING_REFRESH_STEPS`] paced steps (its quantiles
    /// scan the histograms: too costly for every step).
    total: TimingSummary,
    battery_used_ah: f64,
    crashed_reported: bool,
    dropped_events: u64,
    dropped_logs: u64,
    log_every: u64,
    telemetry: Telemetry,
    time_controller: bool,
    controller_s: f64,
    motor_test: Option<MotorTest>,
    /// Builds the HAL a reboot starts from (None: this loop cannot reboot its HAL).
    reboot_hal: Option<Box<dyn Fn() -> H + Send>>,
    /// The step at which the vehicle last (re)booted: vehicle time counts from it, while the
    /// pacing clock keeps counting `k`.
    boot_k: u64,
    /// A shutdown was accepted: the loop stops at this instant.
    shutdown_at: Option<Instant>,
    /// What [`Command::Rebuild`]s built off the loop, as the requests they become.
    built_tx: mpsc::UnboundedSender<Request>,
    built_rx: mpsc::UnboundedReceiver<Request>,
}

/// One loop-timing summary in the log.
fn log_timing(w: &TimingSummary, what: &str) {
    tracing::info!(
        steps = w.steps,
        period_us = w.period_us,
        jitter_p50_us = w.jitter_p50_us,
        jitter_p99_us = w.jitter_p99_us,
        jitter_max_us = w.jitter_max_us,
        compute_p99_us = w.compute_p99_us,
        overruns = w.overruns,
        skipped = w.skipped,
        load = w.load,
        "{what}"
    );
}

fn tilt(att: [f64; 3]) -> f64 {
    (att[0].cos() * att[1].cos()).clamp(-1.0, 1.0).acos()
}

impl<H: FlightHal> Vehicle<H> {
    /// `wall_period_us`: the nominal wall-clock period of a step (for overrun accounting).
    pub fn new(
        hal: H,
        controller: FlightController,
        settings: VehicleSettings,
        channels: VehicleChannels,
        wall_period_us: f64,
    ) -> Self {
        let dt = controller.period_s();
        let (built_tx, built_rx) = mpsc::unbounded_channel();
        let telemetry = channels
            .telemetry
            .as_ref()
            .map_or_else(|| Self::initial_telemetry(&controller), |t| *t.borrow());
        Self {
            hal,
            controller,
            pending_controller: None,
            supervisor: Supervisor::new(settings),
            channels,
            k: 0,
            dt,
            last_imu: ImuSample::default(),
            last_esc: [EscSample::default(); MOTORS],
            position_ok: false,
            imu_ok: false,
            position_seen: false,
            position_stale_said: false,
            imu_seen: false,
            imu_stale_said: false,
            esc_stale: [true; MOTORS],
            injected: [1.0; MOTORS],
            esc_seen: false,
            esc_stale_said: false,
            settle_until: 0.0,
            timing: LoopTiming::new(wall_period_us),
            window: TimingSummary::default(),
            total: TimingSummary::default(),
            battery_used_ah: 0.0,
            crashed_reported: false,
            dropped_events: 0,
            dropped_logs: 0,
            log_every: ((1.0 / LOG_RATE_HZ) / dt).round().max(1.0) as u64,
            telemetry,
            time_controller: false,
            controller_s: 0.0,
            motor_test: None,
            reboot_hal: None,
            boot_k: 0,
            shutdown_at: None,
            built_tx,
            built_rx,
        }
    }

    /// Lets MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN reboot this vehicle: `make` gives the HAL as
    /// at power-on (the SITL: a fresh simulator).
    pub fn set_reboot_hal(&mut self, make: impl Fn() -> H + Send + 'static) {
        self.reboot_hal = Some(Box::new(make));
    }

    /// The telemetry a vehicle starts with (before its first step).
    pub fn initial_telemetry(controller: &FlightController) -> Telemetry {
        Telemetry {
            time_s: 0.0,
            step: 0,
            armed: false,
            mode: FlightMode::Hold,
            landed: super::LandedState::OnGround,
            position_m: [0.0; 3],
            velocity_m_s: [0.0; 3],
            attitude_rad: [0.0; 3],
            rates_rad_s: [0.0; 3],
            reference_m: [0.0; 3],
            home_m: [0.0; 3],
            position_ok: false,
            imu_ok: false,
            esc_ok: false,
            motor_command_rad_s: [0.0; MOTORS],
            saturated: false,
            esc: [EscSample::default(); MOTORS],
            fdi_effectiveness: [1.0; MOTORS],
            motor_failed: [false; MOTORS],
            strategy: controller.strategy(),
            health: controller.health().copied(),
            mission_seq: 0,
            mission_count: 0,
            mission_state: super::MissionState::NoMission,
            battery_v: BATTERY_CELLS * 4.2,
            battery_a: 0.0,
            battery_remaining: 1.0,
            crashed: false,
            timing: TimingSummary::default(),
            timing_window: TimingSummary::default(),
            pending_requests: 0,
        }
    }

    pub fn hal(&self) -> &H {
        &self.hal
    }

    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    pub fn controller(&self) -> &FlightController {
        &self.controller
    }

    /// Vehicle time of the next step, s.
    pub fn time_s(&self) -> f64 {
        (self.k - self.boot_k) as f64 * self.dt
    }

    pub fn telemetry(&self) -> &Telemetry {
        &self.telemetry
    }

    /// Steps taken so far (the next step is step `k`).
    pub fn steps(&self) -> u64 {
        self.k
    }

    /// Measure the wall time of the flight controller in each step (for the campaign's
    /// timing tables; off by default: it reads the clock twice per step).
    pub fn time_controller(&mut self, on: bool) {
        self.time_controller = on;
    }

    /// Wall time the flight controller took in the last step, s (0 unless timed).
    pub fn controller_s(&self) -> f64 {
        self.controller_s
    }

    /// Loop timing since the start.
    pub fn timing(&self) -> TimingSummary {
        self.timing.total()
    }

    fn emit(&mut self, e: Event) {
        if self.channels.events.try_send(e).is_err() {
            self.dropped_events += 1;
            if self.dropped_events.is_power_of_two() {
                tracing::warn!(
                    dropped = self.dropped_events,
                    "event channel full: events dropped"
                );
            }
        }
    }

    fn reply(req: Option<tokio::sync::oneshot::Sender<Reply>>, r: Reply) {
        if let Some(tx) = req {
            let _ = tx.send(r);
        }
    }

    /// A simulated vehicle that hit the ground too hard (real hardware cannot tell).
    fn crashed(&self) -> bool {
        self.hal.simulation_ref().is_some_and(|s| s.crashed())
    }

    /// Tells the supervisor whether the motors failure injection switched off leave a vehicle
    /// that can fly: the health of the injected set together with what the FDI has declared,
    /// as the pre-arm checks judge failures the FDI declares (arming refused unless health
    /// says Continue). Run on each injection and restore only (exact LPs).
    fn assess_injected(&mut self) {
        let injected: Vec<usize> = (1..=MOTORS)
            .filter(|m| self.injected[m - 1] < 1.0)
            .collect();
        if injected.is_empty() {
            self.supervisor.set_injected_failures(None);
            return;
        }
        let declared = self
            .controller
            .health()
            .map_or([1.0; MOTORS], |h| h.effectiveness);
        let mut e = [1.0; MOTORS];
        for m in 0..MOTORS {
            e[m] = declared[m].min(self.injected[m]);
        }
        let decision = self.controller.assess(&e).decision();
        let why = (decision != HealthDecision::Continue).then(|| {
            let list: Vec<String> = injected.iter().map(|m| m.to_string()).collect();
            format!(
                "motor {} failed by failure injection, health says {decision:?} (restore with \
                 MAV_CMD_INJECT_FAILURE, FAILURE_TYPE_OK)",
                list.join(", ")
            )
        });
        self.supervisor.set_injected_failures(why);
    }

    fn arm_context(&self) -> ArmContext {
        ArmContext {
            position_ok: self.position_ok,
            crashed: self.crashed(),
            settling: self.time_s() < self.settle_until,
            health: self.controller.health().copied(),
            failed_motors: self.controller.fdi_status().failed_count(),
            tilt_rad: tilt(self.last_imu.attitude_rad),
            imu_ok: self.imu_ok,
            esc_stale: self.esc_stale,
        }
    }

    fn handle(&mut self, request: Request) {
        let Request { command, reply } = request;
        let answer = match command {
            Command::InjectMotorFailure {
                motors,
                effectiveness,
            } => match self
                .hal
                .simulation()
                .map_or(Err(InjectError::Unsupported), |s| {
                    s.inject_motor_failures(&motors.list(), effectiveness)
                }) {
                Ok(()) => {
                    let what = if effectiveness <= 0.0 {
                        "off".to_string()
                    } else {
                        format!("at {:.0}% thrust", effectiveness * 100.0)
                    };
                    tracing::warn!(%motors, effectiveness, t = self.time_s(), "failure injected");
                    self.emit(Event::Text(
                        Severity::Warning,
                        format!("failure injected: {motors} {what}"),
                    ));
                    for m in motors.list() {
                        self.injected[m - 1] = effectiveness.clamp(0.0, 1.0);
                    }
                    self.assess_injected();
                    Reply::Accepted
                }
                Err(e) => Reply::Denied(format!("failure injection refused: {e}")),
            },
            Command::RestoreMotor { motors } => match self
                .hal
                .simulation()
                .map_or(Err(InjectError::Unsupported), |s| {
                    s.restore_motors(&motors.list())
                }) {
                Ok(()) => {
                    for m in motors.list() {
                        self.injected[m - 1] = 1.0;
                    }
                    self.assess_injected();
                    let kept = match motors {
                        Motors::One(_) => "it",
                        Motors::All => "those it declared",
                    };
                    self.emit(Event::Text(Severity::Info, format!("failure cleared: {motors} restored (the FDI keeps {kept} failed until the next arming)")));
                    Reply::Accepted
                }
                Err(e) => Reply::Denied(format!("restore refused: {e}")),
            },
            Command::SetStrategy(strategy) => {
                let kind = strategy.kind();
                self.controller.set_strategy(strategy);
                if let Some(p) = self.pending_controller.as_mut() {
                    if p.strategy() != kind {
                        // A pending controller must not bring back the old strategy.
                        self.pending_controller = None;
                    }
                }
                tracing::info!(strategy = %kind, "FTC strategy changed");
                self.emit(Event::Text(
                    Severity::Notice,
                    format!("FTC strategy now {}", kind.paper_name()),
                ));
                Reply::Accepted
            }
            Command::ReplaceController(c) => {
                self.pending_controller = Some(c);
                Reply::Accepted
            }
            Command::MotorTest {
                motor,
                speed_rad_s,
                duration_s,
            } => self.start_motor_test(motor, speed_rad_s, duration_s),
            Command::Reboot(c) => self.reboot(c),
            Command::Rebuild {
                config,
                strategy,
                then,
            } => return self.rebuild(config, strategy, then, reply),
            Command::Shutdown => {
                if self.supervisor.armed() {
                    Reply::Denied("shutdown refused: armed (disarm first)".into())
                } else {
                    self.shutdown_at = Some(Instant::now() + SHUTDOWN_DELAY);
                    self.emit(Event::Text(Severity::Critical, "shutting down".into()));
                    Reply::Accepted
                }
            }
            other => {
                let ctx = self.arm_context();
                self.supervisor.handle(other, &ctx)
            }
        };
        Self::reply(reply, answer);
    }

    /// One control step at vehicle time `k * period`, as the pipeline it is: the ground's
    /// requests, sense, command (the supervisor's guidance), control (estimate, detect,
    /// allocate: the flight controller), actuate, publish.
    pub fn step(&mut self) {
        let t = self.time_s();
        self.hal.advance_to(t);
        self.take_requests(t);
        let m = self.sense(t);
        let guidance = self.command(t);
        let out = self.control(t, &m, &guidance);
        let out = self.actuate(t, out);
        self.publish(t, &m, &guidance, &out);
        self.k += 1;
    }

    /// Skips `steps` steps: a loop that woke that late on real devices runs the present step
    /// next, not a replay of the missed ones ([`super::clock`]). Nothing is sent meanwhile, so
    /// the ESCs hold the last command (a simulator HAL moves on under it too).
    pub fn skip_steps(&mut self, steps: u64) {
        self.k += steps;
        self.timing.record_skipped(steps);
    }

    /// The requests queued since the last step (a bounded number, so a flood cannot stall the
    /// loop) and what a [`Command::Rebuild`] built, a rebuilt controller once disarmed, and a
    /// crash said once.
    fn take_requests(&mut self, t: f64) {
        let mut taken = 0;
        while taken < MAX_REQUESTS_PER_STEP {
            match self.channels.requests.try_recv() {
                Ok(r) => {
                    self.handle(r);
                    taken += 1;
                }
                Err(_) => break,
            }
        }
        while let Ok(r) = self.built_rx.try_recv() {
            self.handle(r);
        }
        if !self.supervisor.armed() {
            if let Some(c) = self.pending_controller.take() {
                self.controller = *c;
                self.settle_until = t + SETTLE_S;
                tracing::info!("controller rebuilt with the new parameters");
            }
        }
        if self.crashed() && !self.crashed_reported {
            self.crashed_reported = true;
            self.supervisor.on_crash();
        }
    }

    /// This step's IMU sample, position fix and ESC telemetry.
    fn sense(&mut self, t: f64) -> Measurements {
        let (imu, position) = self.read_sensors(t);
        // A missing ESC frame keeps the last one with its old time stamps: the FDI judges
        // each motor's telemetry age itself (telemetry lost), so nothing stale is used unseen.
        let esc = self.hal.read_esc().unwrap_or(self.last_esc);
        self.last_esc = esc;
        self.watch_esc(t, &esc);
        Measurements { imu, position, esc }
    }

    /// The supervisor's guidance for this step, from the estimate and the sensors' health.
    fn command(&mut self, t: f64) -> Guidance {
        let (p_est, v_est) = self.controller.estimate();
        self.supervisor.sensors(SensorState {
            position_ok: self.position_ok,
            imu_ok: self.imu_ok,
            battery_remaining: self.hal.battery_remaining().filter(|r| r.is_finite()),
        });
        self.supervisor.update(t, self.dt, p_est, v_est)
    }

    /// The flight controller's step (estimate, detect, control, allocate), blind without an
    /// IMU; timed when asked.
    fn control(&mut self, t: f64, m: &Measurements, guidance: &Guidance) -> StepOutput {
        let started = self.time_controller.then(Instant::now);
        let out = if guidance.blind {
            self.controller.step_blind(m, &guidance.reference)
        } else {
            self.controller.step_with_tilt(
                t,
                m,
                &guidance.reference,
                guidance.yaw_rad,
                guidance.active,
                guidance.tilt_rad,
            )
        };
        self.controller_s = started.map_or(0.0, |s| s.elapsed().as_secs_f64());
        out
    }

    /// The motor command to the HAL (a motor test's in its place while one runs).
    fn actuate(&mut self, t: f64, mut out: StepOutput) -> StepOutput {
        out.command = self.motor_test_step(out.command, t);
        if let Err(e) = self.hal.set_speeds(&out.command) {
            tracing::error!(error = ?e, "motor command refused by the HAL");
        }
        out
    }

    /// The battery's state: a battery monitor's reading where the HAL has one; the simulator
    /// (which has no pack) an estimate from the ESC currents; a real vehicle without a
    /// monitor: unknown (NaN), never invented. Returns (voltage, current, remaining share).
    fn battery_state(&mut self, esc: &[EscSample; MOTORS]) -> (f64, f64, f64) {
        let current: f64 = esc
            .iter()
            .map(|e| {
                if e.current_a.is_finite() {
                    e.current_a
                } else {
                    0.0
                }
            })
            .sum::<f64>()
            + AVIONICS_A;
        self.battery_used_ah += current * self.dt / 3600.0;
        match self.hal.battery() {
            Some(b) => (
                b.voltage_v,
                b.current_a.unwrap_or(f64::NAN),
                b.remaining.unwrap_or(f64::NAN),
            ),
            None if self.hal.simulation_ref().is_some() => {
                let r = (1.0 - self.battery_used_ah / BATTERY_CAPACITY_AH).clamp(0.0, 1.0);
                (
                    BATTERY_CELLS * (3.5 + 0.7 * r) - BATTERY_RESISTANCE_OHM * current,
                    current,
                    r,
                )
            }
            None => (f64::NAN, f64::NAN, f64::NAN),
        }
    }

    /// The step's telemetry, then its events and detections (after the telemetry they
    /// describe, so a reader never sees an older state), then a log sample.
    fn publish(&mut self, t: f64, m: &Measurements, guidance: &Guidance, out: &StepOutput) {
        let (battery_v, battery_a, remaining) = self.battery_state(&m.esc);
        let fdi = self.controller.fdi_status();
        let imu = &m.imu;
        self.telemetry = Telemetry {
            time_s: t,
            step: self.k,
            armed: self.supervisor.armed(),
            mode: self.supervisor.mode(),
            landed: self.supervisor.landed_state(),
            position_m: out.position,
            velocity_m_s: out.velocity,
            attitude_rad: imu.attitude_rad,
            rates_rad_s: imu.gyro_rad_s,
            reference_m: guidance.reference.position,
            home_m: self.supervisor.home(),
            position_ok: self.position_ok,
            imu_ok: self.imu_ok,
            esc_ok: !self.esc_stale.contains(&true),
            motor_command_rad_s: out.command.speed_rad_s,
            saturated: guidance.active && out.allocation.saturated,
            esc: m.esc,
            fdi_effectiveness: fdi.effectiveness,
            motor_failed: fdi.failed,
            strategy: self.controller.strategy(),
            health: self.controller.health().copied(),
            mission_seq: self.supervisor.mission_seq(),
            mission_count: self.supervisor.mission_len(),
            mission_state: self.supervisor.mission_state(),
            battery_v,
            battery_a,
            battery_remaining: remaining,
            crashed: self.crashed(),
            timing: self.total,
            timing_window: self.window,
            pending_requests: self.channels.requests.len(),
        };
        if let Some(tx) = &self.channels.telemetry {
            tx.send_replace(self.telemetry);
        }
        let events: Vec<Event> = self.supervisor.drain_events().collect();
        for e in events {
            self.emit(e);
        }
        if !out.detections.is_empty() {
            self.on_detections(&out.detections);
        }
        if let Some(log) = &self.channels.log {
            if self.k.is_multiple_of(self.log_every) {
                let sample = LogSample {
                    telemetry: self.telemetry,
                    truth: self.hal.simulation_ref().map(|s| s.truth()),
                };
                if log.try_send(sample).is_err() {
                    self.dropped_logs += 1;
                }
            }
        }
    }

    fn on_detections(&mut self, detections: &[crate::fdi::Detection]) {
        let strategy = self.controller.strategy().paper_name();
        let left = MOTORS - self.controller.fdi_status().failed_count();
        for d in detections {
            let text = match d.kind {
                DetectionKind::Failed => format!(
                    "motor {} failed, reconfigured: {strategy}, {left} motors left",
                    d.motor
                ),
                DetectionKind::Partial => format!(
                    "motor {} partial loss: {:.0}% thrust left, reconfigured: {strategy}",
                    d.motor,
                    d.effectiveness * 100.0
                ),
                DetectionKind::CurrentSensorFault => {
                    format!("motor {} current sensor fault: motor kept running", d.motor)
                }
                DetectionKind::RpmSensorFault => {
                    format!("motor {} rpm sensor fault: motor kept running", d.motor)
                }
                DetectionKind::TelemetryLost => {
                    format!("motor {} ESC telemetry lost: motor kept running", d.motor)
                }
            };
            tracing::warn!(
                motor = d.motor,
                kind = ?d.kind,
                class = ?d.class,
                t = d.time_s,
                evidence = ?d.evidence,
                "{text}"
            );
            self.emit(Event::Text(Severity::Critical, text));
        }
        if let Some(h) = self.controller.health().copied() {
            let [a0, a1, a2, a3] = h.authority.map(|a| a * 100.0);
            let text = format!(
                "authority left: thrust {a0:.0}% roll {a1:.0}% pitch {a2:.0}% yaw {a3:.0}%, margin {:.2}: {:?}",
                h.hover_margin,
                h.decision()
            );
            tracing::warn!("{text}");
            self.emit(Event::Text(Severity::Warning, text));
            self.emit(Event::Health(h));
            self.supervisor.on_health(&h);
            let events: Vec<Event> = self.supervisor.drain_events().collect();
            for e in events {
                self.emit(e);
            }
        }
    }

    /// Runs steps paced by `clock` until `shutdown` is set (or vehicle time reaches `until_s`).
    /// Returns the loop timing of the whole run.
    pub fn run(
        mut self,
        clock: &mut dyn Clock,
        shutdown: &AtomicBool,
        until_s: Option<f64>,
    ) -> (TimingSummary, H) {
        let mut last_report = Instant::now();
        let report_every = Duration::from_secs_f64(TIMING_REPORT_S);
        while !shutdown.load(Ordering::Relaxed) {
            if self.shutdown_at.is_some_and(|at| Instant::now() >= at) {
                tracing::info!("shutdown by command");
                break;
            }
            // The clock paces every step since the start, across reboots.
            let t = self.k as f64 * self.dt;
            if until_s.is_some_and(|u| t > u) {
                break;
            }
            let late_us = clock.wait_until(t);
            // Woken late on real devices: the present step, not a replay of the missed ones.
            self.skip_steps(clock.steps_to_skip(late_us, self.dt));
            // Links (GCS heartbeats, offboard setpoints) are timed on the clock's link time.
            self.supervisor.set_link_time(clock.link_time_s());
            let started = Instant::now();
            self.step();
            let compute_us = started.elapsed().as_secs_f64() * 1e6;
            self.timing.record(late_us, compute_us);
            if self.k.is_multiple_of(TIMING_REFRESH_STEPS) {
                self.total = self.timing.total();
            }
            if last_report.elapsed() >= report_every {
                last_report = Instant::now();
                self.window = self.timing.take_window();
                log_timing(&self.window, "control loop timing");
            }
        }
        let total = self.timing.total();
        log_timing(&total, "control loop stopped");
        (total, self.hal)
    }
}
