//! The loop's own commands: DO_MOTOR_TEST, a controller rebuild and
//! MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN.

use super::*;

/// A running DO_MOTOR_TEST: one motor at a speed until a vehicle time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct MotorTest {
    pub(super) motor: usize,
    pub(super) speed_rad_s: f64,
    pub(super) until_s: f64,
}

/// What the motors are driven with: the controller's command, or, while a motor test runs on
/// a disarmed vehicle, only the tested motor at its speed. Pure, for the tests.
pub(super) fn motor_test_command(
    command: octoftc_hal::MotorCommand,
    test: Option<&MotorTest>,
    armed: bool,
    t: f64,
) -> octoftc_hal::MotorCommand {
    match test {
        Some(m) if !armed && t < m.until_s && (1..=MOTORS).contains(&m.motor) => {
            let mut c = octoftc_hal::MotorCommand::default();
            c.speed_rad_s[m.motor - 1] = m.speed_rad_s;
            c
        }
        _ => command,
    }
}

/// DO_MOTOR_TEST and MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN: the loop's own commands.
impl<H: FlightHal> Vehicle<H> {
    /// PX4's rules: disarmed only (and here also on the ground, which a disarmed vehicle
    /// nearly always is); one motor; a speed of 0 stops the test.
    pub(super) fn start_motor_test(
        &mut self,
        motor: usize,
        speed_rad_s: f64,
        duration_s: f64,
    ) -> Reply {
        if self.supervisor.armed() {
            return Reply::Denied("motor test refused: armed (disarm first)".into());
        }
        if self.supervisor.landed_state() != crate::runtime::LandedState::OnGround
            || self.telemetry.position_m[2] > 0.2
        {
            return Reply::Denied("motor test refused: not on the ground".into());
        }
        if !(1..=MOTORS).contains(&motor) {
            return Reply::Denied(format!(
                "motor test refused: motor {motor} does not exist (1..={MOTORS})"
            ));
        }
        let in_range = speed_rad_s.is_finite()
            && speed_rad_s >= 0.0
            && duration_s.is_finite()
            && duration_s > 0.0;
        if !in_range {
            return Reply::Denied("motor test refused: speed or duration out of range".into());
        }
        if speed_rad_s == 0.0 {
            self.motor_test = None;
            self.emit(Event::Text(Severity::Info, "motor test stopped".into()));
            return Reply::Accepted;
        }
        let duration_s = duration_s.min(MOTOR_TEST_MAX_S);
        self.motor_test = Some(MotorTest {
            motor,
            speed_rad_s,
            until_s: self.time_s() + duration_s,
        });
        self.emit(Event::Text(
            Severity::Notice,
            format!("motor test: motor {motor} at {speed_rad_s:.0} rad/s for {duration_s:.1} s"),
        ));
        Reply::Accepted
    }

    /// This step's motor command with a running test applied; the test ends at its time, or
    /// at once when the vehicle is armed.
    pub(super) fn motor_test_step(
        &mut self,
        command: octoftc_hal::MotorCommand,
        t: f64,
    ) -> octoftc_hal::MotorCommand {
        let armed = self.supervisor.armed();
        let c = motor_test_command(command, self.motor_test.as_ref(), armed, t);
        if self.motor_test.is_some_and(|m| armed || t >= m.until_s) {
            self.motor_test = None;
            self.emit(Event::Text(Severity::Info, "motor test done".into()));
        }
        c
    }

    /// [`Command::Rebuild`]: builds on a thread of its own what `then` needs, which comes back
    /// to the loop as the requests it makes ([`Command::SetStrategy`] first for a strategy,
    /// then [`Command::ReplaceController`] or [`Command::Reboot`]); `reply` answers the first.
    pub(super) fn rebuild(
        &self,
        config: Box<Config>,
        strategy: StrategyKind,
        then: Rebuild,
        reply: Option<tokio::sync::oneshot::Sender<Reply>>,
    ) {
        let built = self.built_tx.clone();
        let build = move || {
            let mut reply = reply;
            let c = &config;
            if then == Rebuild::Strategy {
                let s = crate::ftc::build(
                    strategy,
                    &c.airframe,
                    &c.gains.smc(),
                    c.allocation.anti_saturation(),
                    &c.ftc(),
                );
                let command = Command::SetStrategy(s);
                let _ = built.send(Request {
                    command,
                    reply: reply.take(),
                });
            }
            let ctl = Box::new(FlightController::new(
                c,
                strategy,
                FdiMode::default(),
                Vec::new(),
            ));
            let command = match then {
                Rebuild::Reboot => Command::Reboot(ctl),
                Rebuild::Controller | Rebuild::Strategy => Command::ReplaceController(ctl),
            };
            let _ = built.send(Request { command, reply });
        };
        let spawned = std::thread::Builder::new()
            .name("rebuild".into())
            .spawn(build);
        if let Err(e) = spawned {
            // The reply went with the closure: the asker hears no answer (its timeout).
            tracing::error!(error = %e, ?then, "could not start building a controller");
        }
    }

    /// A reboot as a power cycle would do it, without stopping the process (so links and
    /// ground stations stay connected): the HAL as at power-on, the given controller (built
    /// from the parameters in force), the supervisor from its settings with the mission kept,
    /// vehicle time from 0 again. Disarmed only.
    pub(super) fn reboot(&mut self, controller: Box<FlightController>) -> Reply {
        if self.supervisor.armed() {
            return Reply::Denied("reboot refused: armed (disarm first)".into());
        }
        let Some(make) = &self.reboot_hal else {
            return Reply::Denied("reboot refused: this loop cannot restart its HAL".into());
        };
        self.hal = make();
        self.controller = *controller;
        self.pending_controller = None;
        self.supervisor = self.supervisor.rebooted();
        self.boot_k = self.k;
        self.last_imu = ImuSample::default();
        self.last_esc = [EscSample::default(); MOTORS];
        self.position_ok = false;
        self.imu_ok = false;
        self.position_seen = false;
        self.position_stale_said = false;
        self.imu_seen = false;
        self.imu_stale_said = false;
        self.esc_stale = [true; MOTORS];
        // A fresh HAL has no injected failures (the rebooted supervisor forgets them too).
        self.injected = [1.0; MOTORS];
        self.esc_seen = false;
        self.esc_stale_said = false;
        self.settle_until = 0.0;
        self.battery_used_ah = 0.0;
        self.crashed_reported = false;
        self.motor_test = None;
        tracing::warn!("rebooted by command");
        self.emit(Event::Text(Severity::Critical, "rebooted".into()));
        Reply::Accepted
    }
}
