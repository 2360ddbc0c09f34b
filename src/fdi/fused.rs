//! The fused detector: every signal the HAL gives, each against the **nominal** model (the
//! airframe the controller has), never against the plant.
//!
//! Three residuals per motor:
//! - **current**: measured over what the command should draw, through the motor lag and the
//!   current sensor's first-order response (as [`super::CurrentFdi`]);
//! - **speed**: measured rotor speed over the modelled speed (the command through the motor lag);
//! - **torque**: the body's motion against the torque the commanded forces should give. A
//!   momentum observer (`r = K (I w - integral of (tau_expected - w x I w + r))`) gives, without
//!   differentiating the gyro, a first-order filter of the torque the body misses; a second
//!   low-pass takes the gyro noise down and a slow bias estimate takes out what the controller's
//!   integrators carry anyway (centre of gravity offset, motor spread). The expected torque is
//!   `sum_i b_i F_i`, `b_i` motor i's roll/pitch/yaw column of the effectiveness matrix and `F_i`
//!   the force of its modelled speed, plus the reaction of the rotors' acceleration and their
//!   gyroscopic torque. It is built from the **commands**, which keep including a lost motor
//!   while it is believed healthy: the controller's integral action hides the loss from the
//!   attitude within a fraction of a second, but not from this residual, which settles on
//!   `-b_i F_i` of the lost motor. Each motor's missing share is the weighted least-squares fit
//!   of the residual to its column, over its modelled force. Roll and pitch find the arm; the
//!   yaw sign tells the two motors of a coaxial pair apart.
//!
//! Decisions (each with its [`Evidence`]):
//! - torque missing (share >= `torque_failed_ratio`, or >= `torque_corroborated_ratio` with
//!   the speed off or the current low) -> `Failed`: `RotorStopped` if the rotor does not turn
//!   as commanded, `PropLoss` if it does, `ThrustLoss` if no fresh telemetry tells;
//! - current low, speed and torque as expected for `sensor_fault_confirmation_s` ->
//!   `CurrentSensorFault` (motor kept, current no longer evidence);
//! - speed off, current and torque as expected for as long -> `RpmSensorFault` (kept);
//! - telemetry older than `telemetry_timeout_s` -> `TelemetryLost` (kept, judged on torque);
//! - a settled missing share between `1 - partial_threshold` and the failure threshold for
//!   `partial_confirmation_s` -> `Partial` with the effectiveness estimated from it.
//!
//! Saturation: the expected torque uses the command as sent, clamped to the motor's range as a
//! motor clamps it, so a saturated controller (which cannot compensate the loss) leaves the
//! residual as it is: the body then accelerates and the residual shows the loss directly.
//!
//! Allocation-free per step: fixed-size arrays and `nalgebra` 3-vectors only.

use super::{
    record, Detection, DetectionKind, Evidence, FaultClass, FdiConfig, FdiInput, FdiStatus,
};
use crate::allocation::effectiveness_matrix;
use nalgebra::Vector3;
use octoftc_hal::{Airframe, MOTORS};

/// Per-motor state of the fused detector.
#[derive(Debug, Clone, Copy)]
struct MotorState {
    /// Modelled rotor speed (command through the nominal motor lag), rad/s.
    speed: f64,
    /// Its rate over the last step, rad/s^2.
    speed_rate: f64,
    /// Expected measured current (modelled current through the sensor model), A.
    expected_current: f64,
    /// Expected measured current at the measured speed, A.
    expected_at_speed: f64,
    /// Modelled force the body should get from this motor, N.
    force: f64,
    torque_for: f64,
    corroborated_for: f64,
    current_low_for: f64,
    speed_off_for: f64,
    partial_for: f64,
    /// Low-passed missing share (for partial faults).
    missing_filtered: f64,
    current_trusted: bool,
    rpm_trusted: bool,
    stale_reported: bool,
    /// Class of a declared failure.
    failed_class: FaultClass,
}

impl Default for MotorState {
    fn default() -> Self {
        Self {
            speed: 0.0,
            speed_rate: 0.0,
            expected_current: 0.0,
            expected_at_speed: 0.0,
            force: 0.0,
            torque_for: 0.0,
            corroborated_for: 0.0,
            current_low_for: 0.0,
            speed_off_for: 0.0,
            partial_for: 0.0,
            missing_filtered: 0.0,
            current_trusted: true,
            rpm_trusted: true,
            stale_reported: false,
            failed_class: FaultClass::RotorStopped,
        }
    }
}

/// The body-torque observer.
#[derive(Debug, Clone, Copy, Default)]
struct TorqueObserver {
    /// Integrated expected momentum, N m s.
    momentum: Vector3<f64>,
    /// Observer output (measured minus expected torque, first order), N m.
    raw: Vector3<f64>,
    /// Second low-pass of `raw`, N m.
    filtered: Vector3<f64>,
    /// Slow bias of `filtered`, N m.
    bias: Vector3<f64>,
    /// Time of the last IMU sample used, s.
    last_imu_s: Option<f64>,
}

/// Fused FDI: current, speed and body motion against the nominal model.
#[derive(Debug, Clone)]
pub struct FusedFdi {
    config: FdiConfig,
    airframe: Airframe,
    /// Roll/pitch/yaw column of each motor, N m per N of motor force (coaxial efficiency of a
    /// healthy pair included).
    columns: [Vector3<f64>; MOTORS],
    inertia: Vector3<f64>,
    weights: Vector3<f64>,
    motors: [MotorState; MOTORS],
    observer: TorqueObserver,
    settle_until_s: f64,
    status: FdiStatus,
    detections: Vec<Detection>,
}

/// Result of fitting the torque residual to the motors' columns.
#[derive(Debug, Clone, Copy, Default)]
struct Fit {
    /// Missing share of each motor's modelled force (0 judged as expected; NaN not judged).
    missing: [f64; MOTORS],
    /// The motor whose column explains the residual best (largest missing share), if any.
    best: Option<usize>,
}

impl FusedFdi {
    pub fn new(airframe: &Airframe, config: FdiConfig) -> Self {
        let b = effectiveness_matrix(airframe);
        let columns = std::array::from_fn(|i| Vector3::new(b[(1, i)], b[(2, i)], b[(3, i)]));
        let s = Vector3::new(
            config.torque_scale_roll_pitch_nm,
            config.torque_scale_roll_pitch_nm,
            config.torque_scale_yaw_nm,
        );
        Self {
            columns,
            inertia: Vector3::from(airframe.inertia_kg_m2),
            weights: s.map(|v| 1.0 / (v * v)),
            config,
            airframe: airframe.clone(),
            motors: [MotorState::default(); MOTORS],
            observer: TorqueObserver::default(),
            settle_until_s: f64::NEG_INFINITY,
            status: FdiStatus::default(),
            detections: Vec::new(),
        }
    }

    pub fn status(&self) -> &FdiStatus {
        &self.status
    }

    pub fn detections(&self) -> &[Detection] {
        &self.detections
    }

    /// One control step; returns the decisions taken in it.
    pub fn update(&mut self, input: &FdiInput) -> Vec<Detection> {
        let mut out = Vec::new();
        let dt = input.dt;
        let t = input.t;
        self.model_motors(input);
        let tau_expected = self.expected_torque();
        self.observe(input, &tau_expected);
        let fit = self.fit(dt);
        let residual = self.residual();
        if std::env::var_os("FDI_DEBUG").is_some() && ((t * 250.0).round() as i64) % 5 == 0 {
            eprintln!(
                "DBG t {t:.3} r {:.4} {:.4} {:.4} bias {:.4} {:.4} {:.4} tau {:.4} {:.4} {:.4} best {:?} miss {:?} w {:?}",
                residual[0], residual[1], residual[2],
                self.observer.bias.x, self.observer.bias.y, self.observer.bias.z,
                tau_expected.x, tau_expected.y, tau_expected.z,
                fit.best, fit.missing.map(|v| (v * 100.0).round() / 100.0),
                self.motors.map(|m| m.speed.round())
            );
        }
        let cfg = &self.config;
        let a_est = (dt / cfg.estimate_time_constant_s).min(1.0);
        let settling = t < self.settle_until_s;
        let mut failed_now = false;
        for i in 0..MOTORS {
            if self.status.failed[i] {
                continue;
            }
            let esc = input.esc[i];
            let stale = !(esc.time_s.is_finite() && t - esc.time_s <= cfg.telemetry_timeout_s);
            let m = &mut self.motors[i];
            if stale && !m.stale_reported {
                m.stale_reported = true;
                out.push(self.decision(
                    i,
                    t,
                    DetectionKind::TelemetryLost,
                    FaultClass::TelemetryLost,
                    self.status.effectiveness[i],
                    Evidence {
                        telemetry_stale: true,
                        torque_residual_nm: residual,
                        torque_missing_ratio: nan_to_zero(fit.missing[i]),
                        ..Default::default()
                    },
                ));
            } else if !stale {
                self.motors[i].stale_reported = false;
            }
            let m = &mut self.motors[i];
            // Current: measured over expected (or, while the rotor turns faster than its model,
            // what its measured speed should draw).
            let expected = m.expected_current.max(m.expected_at_speed);
            let current_ratio = if !stale
                && m.current_trusted
                && esc.current_a.is_finite()
                && expected >= cfg.min_expected_current_a
            {
                esc.current_a / expected
            } else {
                f64::NAN
            };
            let current_low = current_ratio < cfg.current_low_ratio;
            let speed_ratio = if !stale
                && m.rpm_trusted
                && esc.speed_rad_s.is_finite()
                && m.speed > 0.1 * self.airframe.max_motor_speed_rad_s()
            {
                esc.speed_rad_s / m.speed
            } else {
                f64::NAN
            };
            let speed_off = speed_ratio.is_finite()
                && (speed_ratio < cfg.running_speed_ratio
                    || speed_ratio * cfg.running_speed_ratio > 1.0);
            let missing = fit.missing[i];
            let judged = missing.is_finite();
            let isolated = fit.best == Some(i);
            let torque_failed = judged && isolated && missing >= cfg.torque_failed_ratio;
            let torque_corroborated = judged
                && isolated
                && missing >= cfg.torque_corroborated_ratio
                && (speed_off || current_low);
            let torque_ok = !judged || missing < cfg.torque_ok_ratio;
            m.torque_for = if torque_failed {
                m.torque_for + dt
            } else {
                0.0
            };
            m.corroborated_for = if torque_corroborated {
                m.corroborated_for + dt
            } else {
                0.0
            };
            m.current_low_for = if current_low && !speed_off && torque_ok {
                m.current_low_for + dt
            } else {
                0.0
            };
            m.speed_off_for = if speed_off && !current_low && torque_ok {
                m.speed_off_for + dt
            } else {
                0.0
            };
            let evidence = Evidence {
                current_low,
                speed_off,
                torque_missing: torque_failed || torque_corroborated,
                current_ratio: nan_to_zero(current_ratio),
                speed_ratio: nan_to_zero(speed_ratio),
                torque_missing_ratio: nan_to_zero(missing),
                telemetry_stale: stale,
                torque_residual_nm: residual,
            };
            let confirm = cfg.torque_confirmation_s;
            if !settling
                && !failed_now
                && ((m.torque_for >= confirm && m.torque_for > 0.0)
                    || (m.corroborated_for >= confirm && m.corroborated_for > 0.0))
            {
                let class = if stale || !(m.rpm_trusted && speed_ratio.is_finite()) {
                    if speed_off {
                        FaultClass::RotorStopped
                    } else {
                        FaultClass::ThrustLoss
                    }
                } else if speed_off {
                    FaultClass::RotorStopped
                } else {
                    FaultClass::PropLoss
                };
                m.failed_class = class;
                self.status.failed[i] = true;
                self.status.effectiveness[i] = 0.0;
                self.status.estimate[i] = 0.0;
                failed_now = true;
                out.push(self.decision(i, t, DetectionKind::Failed, class, 0.0, evidence));
                continue;
            }
            if m.current_low_for >= cfg.sensor_fault_confirmation_s && m.current_low_for > 0.0 {
                m.current_trusted = false;
                out.push(self.decision(
                    i,
                    t,
                    DetectionKind::CurrentSensorFault,
                    FaultClass::CurrentSensorFault,
                    self.status.effectiveness[i],
                    evidence,
                ));
                continue;
            }
            if m.speed_off_for >= cfg.sensor_fault_confirmation_s && m.speed_off_for > 0.0 {
                m.rpm_trusted = false;
                out.push(self.decision(
                    i,
                    t,
                    DetectionKind::RpmSensorFault,
                    FaultClass::RpmSensorFault,
                    self.status.effectiveness[i],
                    evidence,
                ));
                continue;
            }
            // Partial: the settled missing share, relative to what is declared.
            let m = &mut self.motors[i];
            if judged && !settling {
                m.missing_filtered += (missing.clamp(-0.5, 1.5) - m.missing_filtered) * a_est;
            }
            let declared = self.status.effectiveness[i];
            let estimate = (declared * (1.0 - m.missing_filtered)).clamp(0.0, 1.0);
            self.status.estimate[i] = estimate;
            let limit = 1.0 - cfg.partial_threshold;
            if judged && isolated && m.missing_filtered >= limit && !settling {
                m.partial_for += dt;
                if m.partial_for >= cfg.partial_confirmation_s {
                    m.partial_for = 0.0;
                    m.missing_filtered = 0.0;
                    self.status.effectiveness[i] = estimate;
                    self.settle_until_s = t + cfg.settle_after_decision_s;
                    out.push(self.decision(
                        i,
                        t,
                        DetectionKind::Partial,
                        FaultClass::Partial,
                        estimate,
                        evidence,
                    ));
                }
            } else {
                m.partial_for = 0.0;
            }
        }
        if failed_now {
            self.settle_until_s = t + self.config.settle_after_decision_s;
            for m in &mut self.motors {
                m.torque_for = 0.0;
                m.corroborated_for = 0.0;
                m.partial_for = 0.0;
                m.missing_filtered = 0.0;
            }
        }
        record(&mut self.status, &mut self.detections, &out);
        out
    }

    fn decision(
        &self,
        i: usize,
        t: f64,
        kind: DetectionKind,
        class: FaultClass,
        effectiveness: f64,
        evidence: Evidence,
    ) -> Detection {
        Detection {
            motor: i + 1,
            time_s: t,
            kind,
            class,
            effectiveness,
            evidence,
        }
    }

    /// Advances each motor's model (speed, current, force) by one step of the command.
    fn model_motors(&mut self, input: &FdiInput) {
        let a = &self.airframe;
        let dt = input.dt;
        let a_motor = (dt / a.motor_time_constant_s).min(1.0);
        let a_sensor = (dt / self.config.current_sensor_time_constant_s).min(1.0);
        let w_max = a.max_motor_speed_rad_s();
        for i in 0..MOTORS {
            let m = &mut self.motors[i];
            let cmd = input.command.speed_rad_s[i];
            let cmd = if cmd.is_finite() {
                cmd.clamp(0.0, w_max)
            } else {
                0.0
            };
            let before = m.speed;
            m.speed += (cmd - m.speed) * a_motor;
            m.speed_rate = if dt > 0.0 {
                (m.speed - before) / dt
            } else {
                0.0
            };
            let model_current = a.motor_current_a(m.speed, 1.0);
            m.expected_current += (model_current - m.expected_current) * a_sensor;
            let esc = input.esc[i];
            let w_meas = esc.speed_rad_s;
            if w_meas.is_finite() && m.rpm_trusted {
                let at_speed = a.motor_current_a(w_meas.clamp(0.0, w_max), 1.0);
                m.expected_at_speed += (at_speed - m.expected_at_speed) * a_sensor;
            }
            m.force = if self.status.failed[i] {
                // A stopped rotor still gives thrust while it spins down: what its measured
                // speed gives, if that is known. A lost propeller gives none.
                let fresh = esc.time_s.is_finite()
                    && input.t - esc.time_s <= self.config.telemetry_timeout_s;
                if m.failed_class == FaultClass::RotorStopped
                    && fresh
                    && m.rpm_trusted
                    && w_meas.is_finite()
                {
                    let w = w_meas.clamp(0.0, w_max);
                    a.thrust_coeff * w * w
                } else {
                    0.0
                }
            } else {
                self.status.effectiveness[i] * a.thrust_coeff * m.speed * m.speed
            };
        }
    }

    /// Torque the modelled motors should put on the body, N m, body frame: thrust moments
    /// and drag reactions. The reaction of the rotors' acceleration (`I_r w'`) and their
    /// gyroscopic torque are left out: with the motors' real lag unknown (30 ms nominal, 60 ms
    /// measured on some builds) the modelled `I_r w'` of a chattering command is wrong by more
    /// than a motor's whole drag torque, while its mean over the observer's window is zero.
    fn expected_torque(&self) -> Vector3<f64> {
        let a = &self.airframe;
        let mut tau = Vector3::zeros();
        for i in 0..MOTORS {
            let mut col = self.columns[i];
            if self.status.failed[a.pair_of(i)] {
                // The partner of a dead motor works in clean air (alpha -> 1), as the
                // allocator assumes.
                col.x /= a.coaxial_efficiency;
                col.y /= a.coaxial_efficiency;
            }
            if self.status.failed[i] {
                // An unpowered rotor's drag slows the rotor, not the body: thrust only.
                col.z = 0.0;
            }
            tau += col * self.motors[i].force;
        }
        tau
    }

    /// Advances the torque observer on a new IMU sample.
    fn observe(&mut self, input: &FdiInput, tau_expected: &Vector3<f64>) {
        let c = &self.config;
        let o = &mut self.observer;
        let w = Vector3::from(input.imu.gyro_rad_s);
        let p = self.inertia.component_mul(&w);
        let t_imu = input.imu.time_s;
        if !input.airborne || !w.iter().all(|v| v.is_finite()) || !t_imu.is_finite() {
            // On the ground the ground holds the body: its motion is no evidence. Restart.
            *o = TorqueObserver {
                momentum: if w.iter().all(|v| v.is_finite()) {
                    p
                } else {
                    Vector3::zeros()
                },
                last_imu_s: t_imu.is_finite().then_some(t_imu),
                ..Default::default()
            };
            return;
        }
        let Some(last) = o.last_imu_s else {
            o.momentum = p;
            o.last_imu_s = Some(t_imu);
            return;
        };
        let h = t_imu - last;
        if h <= 0.0 {
            return;
        }
        // A gap longer than a few samples (a frozen IMU) restarts the observer.
        if h > 0.1 {
            o.momentum = p;
            o.raw = Vector3::zeros();
            o.last_imu_s = Some(t_imu);
            return;
        }
        o.last_imu_s = Some(t_imu);
        let euler = w.cross(&p);
        o.momentum += (tau_expected - euler + o.raw) * h;
        let k = c.torque_observer_bandwidth_rad_s;
        o.raw = (p - o.momentum) * k;
        let a_f = if c.torque_filter_time_constant_s > 0.0 {
            (h / c.torque_filter_time_constant_s).min(1.0)
        } else {
            1.0
        };
        o.filtered += (o.raw - o.filtered) * a_f;
    }

    /// The residual with its bias taken out, N m.
    fn residual(&self) -> [f64; 3] {
        (self.observer.filtered - self.observer.bias).into()
    }

    /// Fits the residual to each judged motor's column; updates the bias while no motor is
    /// suspect.
    fn fit(&mut self, dt: f64) -> Fit {
        let c = &self.config;
        let e = self.observer.filtered - self.observer.bias;
        let mut fit = Fit {
            missing: [f64::NAN; MOTORS],
            best: None,
        };
        let mut best = f64::NEG_INFINITY;
        for i in 0..MOTORS {
            let m = &self.motors[i];
            if self.status.failed[i] || m.force < c.min_judged_force_n {
                continue;
            }
            let b = self.columns[i];
            let wb = b.component_mul(&self.weights);
            let force = -wb.dot(&e) / wb.dot(&b);
            let share = force / m.force;
            fit.missing[i] = share;
            if share > best {
                best = share;
                fit.best = Some(i);
            }
        }
        let suspect = best >= c.torque_ok_ratio;
        if !suspect && self.observer.last_imu_s.is_some() {
            let a_b = (dt / c.torque_bias_time_constant_s).min(1.0);
            let o = &mut self.observer;
            o.bias += (o.filtered - o.bias) * a_b;
        }
        fit
    }
}

fn nan_to_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}
