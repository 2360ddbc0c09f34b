//! The paper's detector (`--fdi current`, Section 7.2). Model-based: each motor's measured
//! current is compared with the current its **command** should draw, through a model of the
//! motor lag and of the current sensor, never with the motor's own earlier current (a
//! legitimate throttle cut would then look like a failure).
//!
//! - A complete failure: measured below `(1 - drop ratio)` of expected for the confirmation
//!   time, and the rotor's speed telemetry agrees it is not turning as commanded (else it is a
//!   current-sensor fault, reported but not acted on).
//! - A partial fault: the measured/expected ratio is the effectiveness `l_i` (a damaged
//!   propeller scales thrust, drag torque and current alike), low-passed; below the partial
//!   threshold for its confirmation time it is declared with that estimate.

use super::{record, Detection, DetectionKind, Evidence, FaultClass, FdiConfig, FdiStatus};
use octoftc_hal::{Airframe, EscSample, MotorCommand, MOTORS};

#[derive(Debug, Clone, Copy, Default)]
struct MotorModel {
    speed: f64,
    expected_current: f64,
    /// Expected current of the measured rotor speed, through the same sensor model.
    expected_at_speed: f64,
    low_for: f64,
    partial_for: f64,
    sensor_fault: bool,
}

/// The per-step rates of the current detector's filters over a step of `dt` s.
struct StepRates {
    dt: f64,
    /// The motor lag's.
    a_motor: f64,
    /// The current sensor's.
    a_sensor: f64,
    /// The effectiveness estimate's low-pass.
    a_est: f64,
}

impl MotorModel {
    /// Steps the modelled rotor `steps` times towards `cmd` and its expected current through
    /// the sensor's lag.
    fn advance(&mut self, a: &Airframe, cmd: f64, steps: usize, rates: &StepRates) {
        let dt = rates.dt;
        // The modelled rotor's acceleration draws (or, slowing under the ESC's
        // complementary PWM, returns) current too: `I_r w' / Km` on top of the steady
        // current, so a commanded slow-down is not a current drop. The ESC's current limit
        // bounds the shaft torque either way, as it does the plant's: a large command step
        // is followed at the limit's rate, and the transient guard of `judge` holds judgement
        // until the rotor has caught up.
        for _ in 0..steps {
            let w_dot = {
                let drag = a.drag_coeff * self.speed * self.speed;
                let q_max = a.motor_torque_constant_nm_per_a
                    * (a.esc_current_limit_a - a.motor_no_load_current_a);
                let wanted = a.rotor_inertia_kg_m2 * (cmd - self.speed) * rates.a_motor / dt + drag;
                (wanted.clamp(-q_max, q_max) - drag) / a.rotor_inertia_kg_m2
            };
            self.speed = (self.speed + w_dot * dt).max(0.0);
            let model_current = a.motor_current_a(self.speed, 1.0)
                + a.rotor_inertia_kg_m2 * w_dot / a.motor_torque_constant_nm_per_a;
            self.expected_current += (model_current - self.expected_current) * rates.a_sensor;
        }
    }

    /// What the command should draw; while a rotor still turns faster than its command (a
    /// stopped motor freewheeling down after the controller cut its command), what that
    /// speed (`w_meas`) should draw: a failed motor's residual then does not depend on what
    /// the controller asks of it meanwhile.
    fn expected(&self, w_meas: f64, running_speed_ratio: f64) -> f64 {
        // Only for a rotor turning well above its model (not following the command down):
        // a driven rotor slowing as commanded draws what the command says.
        let above_model = w_meas.is_finite() && w_meas * running_speed_ratio > self.speed;
        if above_model {
            self.expected_current.max(self.expected_at_speed)
        } else {
            self.expected_current
        }
    }
}

/// Share of the modelled speed by which the command may differ from it before the current
/// detector stops judging (a command step the ESC follows at its current limit).
const TRANSIENT_SPEED_SHARE: f64 = 0.25;

/// How long a vanished current must last on a rotor turning as commanded before the current
/// detector calls it a current-sensor fault, s.
const SENSOR_FAULT_CONFIRM_S: f64 = 0.3;

/// Model-based current FDI.
#[derive(Debug, Clone)]
pub struct CurrentFdi {
    config: FdiConfig,
    airframe: Airframe,
    motors: [MotorModel; MOTORS],
    status: FdiStatus,
    detections: Vec<Detection>,
    /// Time of the last step, s.
    last_t: f64,
}

/// Most steps a gap in the loop is modelled over: as many as the fused detector's model
/// history (the motor model has settled by then).
const MAX_GAP_STEPS: usize = super::fused::model::HISTORY;

impl CurrentFdi {
    pub fn new(airframe: &Airframe, config: FdiConfig) -> Self {
        Self {
            config,
            airframe: airframe.clone(),
            motors: [MotorModel::default(); MOTORS],
            status: FdiStatus::default(),
            detections: Vec::new(),
            last_t: f64::NEG_INFINITY,
        }
    }

    /// One step of `dt` seconds: `command` is what was sent over the last step, `esc` the
    /// latest telemetry. Returns the decisions taken in this step.
    pub fn update(
        &mut self,
        t: f64,
        dt: f64,
        command: &MotorCommand,
        esc: &[EscSample; MOTORS],
    ) -> Vec<Detection> {
        let mut out = Vec::new();
        let cfg = &self.config;
        let rates = StepRates {
            dt,
            a_motor: (dt / self.airframe.motor_time_constant_s).min(1.0),
            a_sensor: (dt / cfg.current_sensor_time_constant_s).min(1.0),
            a_est: (dt / cfg.estimate_time_constant_s).min(1.0),
        };
        let w_max = self.airframe.max_motor_speed_rad_s();
        // A loop that skipped steps (it woke late on real devices) sent nothing in between: the
        // ESCs held this command, and the model holds it step by step.
        let steps = super::steps_since(self.last_t, t, dt, MAX_GAP_STEPS);
        self.last_t = t;
        for i in 0..MOTORS {
            let m = &mut self.motors[i];
            let cmd = command.speed_rad_s[i];
            let cmd = if cmd.is_finite() {
                cmd.clamp(0.0, w_max)
            } else {
                0.0
            };
            m.advance(&self.airframe, cmd, steps, &rates);
            let w_meas = esc[i].speed_rad_s;
            if w_meas.is_finite() {
                let at_speed = self.airframe.motor_current_a(w_meas.clamp(0.0, w_max), 1.0);
                m.expected_at_speed += (at_speed - m.expected_at_speed) * rates.a_sensor;
            }
            if self.status.failed[i] {
                continue;
            }
            out.extend(self.judge(i, t, cmd, &esc[i], &rates));
        }
        record(&mut self.status, &mut self.detections, &out);
        out
    }

    /// Judges motor `i`'s measured current against its model (commanded `cmd`): updates its
    /// effectiveness estimate and how long it has been low, and returns what that confirms.
    fn judge(
        &mut self,
        i: usize,
        t: f64,
        cmd: f64,
        esc: &EscSample,
        rates: &StepRates,
    ) -> Option<Detection> {
        let cfg = &self.config;
        let m = &mut self.motors[i];
        let measured = esc.current_a;
        let expected = m.expected(esc.speed_rad_s, cfg.running_speed_ratio);
        if !measured.is_finite() || expected < cfg.min_expected_current_a {
            m.low_for = 0.0;
            return None;
        }
        // While the command moves fast the ESC's current limit, not the model, sets the
        // rotor's acceleration and current: no judgement either way until it settles.
        if (cmd - m.speed).abs() > TRANSIENT_SPEED_SHARE * m.speed.max(cmd) {
            return None;
        }
        let ratio = measured / expected;
        let est = &mut self.status.estimate[i];
        *est += (ratio.clamp(0.0, 1.5) - *est) * rates.a_est;
        if ratio < 1.0 - cfg.current_drop_ratio {
            m.low_for += rates.dt;
        } else {
            m.low_for = 0.0;
        }
        if m.low_for >= cfg.confirmation_time_s && m.low_for > 0.0 {
            return self.confirm_low_current(i, t, esc.speed_rad_s);
        }
        if m.sensor_fault {
            return None;
        }
        self.confirm_partial(i, t, rates.dt)
    }

    /// Motor `i`'s current has stayed low for the confirmation time: a current-sensor fault
    /// if its rotor (measured `speed`) turns as commanded, once that has lasted; else failed.
    fn confirm_low_current(&mut self, i: usize, t: f64, speed: f64) -> Option<Detection> {
        let cfg = &self.config;
        let m = &mut self.motors[i];
        // Turning as commanded: within the ratio of the modelled speed, from below and above
        // (a freewheeling rotor decays; after a command cut it is above the model).
        let turning = speed.is_finite()
            && speed >= cfg.running_speed_ratio * m.speed
            && speed * cfg.running_speed_ratio <= m.speed;
        if turning {
            // A sensor fault is not urgent (nothing is done about it) and a hard
            // slow-down's returned current looks the same for a while: it must last.
            if !m.sensor_fault && m.low_for >= SENSOR_FAULT_CONFIRM_S {
                m.sensor_fault = true;
                return Some(Detection {
                    motor: i + 1,
                    time_s: t,
                    kind: DetectionKind::CurrentSensorFault,
                    class: FaultClass::CurrentSensorFault,
                    effectiveness: self.status.effectiveness[i],
                    evidence: Evidence::default(),
                });
            }
            None
        } else {
            self.status.failed[i] = true;
            self.status.effectiveness[i] = 0.0;
            self.status.estimate[i] = 0.0;
            Some(Detection {
                motor: i + 1,
                time_s: t,
                kind: DetectionKind::Failed,
                class: FaultClass::RotorStopped,
                effectiveness: 0.0,
                evidence: Evidence::default(),
            })
        }
    }

    /// Motor `i`'s effectiveness estimate below the partial threshold for its confirmation
    /// time (`dt` more of it now): a new partial fault, or a change of one, declared.
    fn confirm_partial(&mut self, i: usize, t: f64, dt: f64) -> Option<Detection> {
        let cfg = &self.config;
        let m = &mut self.motors[i];
        let est = self.status.estimate[i];
        if est < cfg.partial_threshold {
            m.partial_for += dt;
            if m.partial_for >= cfg.partial_confirmation_s {
                let declared = est.clamp(0.0, 1.0);
                let was_healthy = self.status.effectiveness[i] >= 1.0;
                // Report a new partial fault, or a change of more than 0.05 of one.
                if was_healthy || (self.status.effectiveness[i] - declared).abs() > 0.05 {
                    self.status.effectiveness[i] = declared;
                    return Some(Detection {
                        motor: i + 1,
                        time_s: t,
                        kind: DetectionKind::Partial,
                        class: FaultClass::Partial,
                        effectiveness: declared,
                        evidence: Evidence::default(),
                    });
                }
            }
        } else {
            m.partial_for = 0.0;
        }
        None
    }

    pub fn status(&self) -> &FdiStatus {
        &self.status
    }

    pub fn detections(&self) -> &[Detection] {
        &self.detections
    }
}
