//! The fused detector: every signal the HAL gives, each against the **nominal** model (the
//! airframe the controller has), never against the plant.
//!
//! Three residuals per motor:
//! - **current**: measured over what the command should draw, through the motor lag and the
//!   current sensor's first-order response (0.311 s, as [`super::CurrentFdi`]);
//! - **speed**: measured rotor speed against the modelled speed (the command through the motor
//!   lag) at the time the sample was taken (telemetry is a period and a latency old, and a
//!   chattering command moves a rotor by tens of rad/s in that time); telemetry older than
//!   `telemetry_timeout_s` is no evidence; a current read while the modelled motor regenerates
//!   (unsigned telemetry reads 0) is no evidence either;
//! - **torque**: the body's motion against the torque the commanded forces should give. A
//!   momentum observer (`r = K (I w - integral of (tau_expected - w x I w + r))`) gives, without
//!   differentiating the gyro, a first-order filter (bandwidth K) of the torque the body misses;
//!   a second low-pass takes the 500 Hz gyro noise and vibration down and a slow bias estimate
//!   takes out what the controller's integrators carry anyway (centre of gravity offset, motor
//!   spread). The expected torque is `sum_i b_i F_i`, `b_i` motor i's roll/pitch/yaw column of
//!   [`effectiveness_matrix`] and `F_i` the force of its modelled speed. It is built from the
//!   **commands**, which keep including a lost motor while it is believed healthy: the
//!   controller's integral action hides the loss from the attitude within a fraction of a
//!   second, but not from this residual, which settles on `-b_i F_i` of the lost motor (and
//!   grows as the controller asks the lost motor for more). The residual is built under two
//!   motor-lag hypotheses (nominal and `slow_motor_time_constant_s`) and each share is the
//!   smaller of the two, so command transients through a motor of unknown lag leave no false
//!   residual.
//!
//! Isolation: the roll/pitch part of the residual, fitted to each motor's column, gives the
//! missing share of the **arm** (both motors of a coaxial pair share it); the yaw part, fitted
//! alone, says which motor of the pair (their yaw columns have opposite signs): the one whose
//! drag reaction is missing. Only the motor that explains most of the residual (the weighted
//! norm its fit removes, its share bounded to [0, 1]) may be blamed. A rotor measured faster
//! than any lag allows (freewheeling down after its command dropped) is modelled at its measured
//! speed, so the thrust it still gives is not read as a loss on the opposite arm.
//!
//! Decisions (each with its [`Evidence`]):
//! - arm share >= `torque_failed_ratio` with the yaw agreeing, or >= `torque_corroborated_ratio`
//!   with the motor's own speed low or current low -> `Failed`: `RotorStopped` if the rotor
//!   turns slower than commanded, `PropLoss` if it turns as commanded, `ThrustLoss` if no fresh
//!   telemetry tells;
//! - current low, speed and torque as expected for `sensor_fault_confirmation_s` ->
//!   `CurrentSensorFault` (motor kept, its current no longer evidence);
//! - speed off, current and torque as expected for as long -> `RpmSensorFault` (kept);
//! - telemetry older than `telemetry_timeout_s` -> `TelemetryLost` (kept, judged on torque);
//! - a settled share between `1 - partial_threshold` and the failure threshold for
//!   `partial_confirmation_s` -> `Partial` with the effectiveness estimated from it.
//!
//! Saturation: the expected torque uses the command as sent, clamped to the motor's range as a
//! motor clamps it; a saturated controller cannot compensate the loss, the body then
//! accelerates and the residual (which is measured minus expected, whatever the controller
//! does) shows the loss all the same.
//!
//! Allocation-free per step: fixed-size arrays and `nalgebra` 3-vectors only.

use super::{
    record, Detection, DetectionKind, Evidence, FaultClass, FdiConfig, FdiInput, FdiStatus,
};
use crate::allocation::effectiveness_matrix;
use nalgebra::Vector3;
use octoftc_hal::{Airframe, MOTORS};

/// Motor-lag hypotheses the torque residual is built under: the nominal time constant and
/// `fdi.slow_motor_time_constant_s`. A thrust loss shows under both; the residual of a command
/// transient through a motor slower or faster than modelled shows under one only, so each
/// motor's missing share is the smaller of the two.
const LAGS: usize = 2;

/// Steps of modelled speed kept to compare a telemetry sample with the model at the time the
/// sample was taken: 32 steps of the 250 Hz loop (128 ms) outlast `telemetry_timeout_s`.
const HISTORY: usize = 32;

/// Per-motor state of the fused detector.
#[derive(Debug, Clone, Copy)]
struct MotorState {
    /// Modelled rotor speed under each lag hypothesis, rad/s.
    speed: [f64; LAGS],
    /// Recent modelled speeds (slower and faster of the hypotheses) with their times, a ring
    /// buffer: telemetry arrives a period and a latency after it was taken, and a rotor whose
    /// command chatters changes its speed by tens of rad/s over that time.
    history: [(f64, f64, f64, bool); HISTORY],
    /// Next slot of `history`.
    history_next: usize,
    /// Modelled force the body should get from this motor under each hypothesis, N.
    force: [f64; LAGS],
    /// Expected measured current (modelled current through the sensor model), A.
    expected_current: f64,
    /// Expected measured current at the measured speed, A.
    expected_at_speed: f64,
    torque_for: f64,
    /// How long the arm share has stayed above `torque_ok_ratio`, s.
    suspect_for: f64,
    corroborated_for: f64,
    current_low_for: f64,
    /// How long the current has been low while the partner stood declared a lost propeller on
    /// the torque alone, s.
    handback_for: f64,
    speed_off_for: f64,
    partial_for: f64,
    /// Low-passed missing share (for partial faults).
    missing_filtered: f64,
    /// Low-passed yaw share (which motor of the pair, for partial faults).
    yaw_filtered: f64,
    current_trusted: bool,
    rpm_trusted: bool,
    stale_reported: bool,
    /// When the modelled motor last regenerated, s.
    regenerated_at_s: f64,
    /// Class of a declared failure.
    failed_class: FaultClass,
    /// When it was declared failed, s.
    failed_at_s: f64,
}

impl Default for MotorState {
    fn default() -> Self {
        Self {
            speed: [0.0; LAGS],
            history: [(f64::NEG_INFINITY, 0.0, 0.0, false); HISTORY],
            history_next: 0,
            force: [0.0; LAGS],
            expected_current: 0.0,
            expected_at_speed: 0.0,
            torque_for: 0.0,
            suspect_for: 0.0,
            corroborated_for: 0.0,
            current_low_for: 0.0,
            handback_for: 0.0,
            speed_off_for: 0.0,
            partial_for: 0.0,
            missing_filtered: 0.0,
            yaw_filtered: 0.0,
            current_trusted: true,
            rpm_trusted: true,
            stale_reported: false,
            regenerated_at_s: f64::NEG_INFINITY,
            failed_class: FaultClass::RotorStopped,
            failed_at_s: f64::NEG_INFINITY,
        }
    }
}

impl MotorState {
    /// The history entries within `margin` of `time_s`. The history is written once per
    /// control step, so only the few slots around `(latest - time_s) / dt` steps back are
    /// looked at (two slots of slack each side for an irregular step), not all 32.
    fn near(
        &self,
        time_s: f64,
        margin: f64,
        dt: f64,
    ) -> impl Iterator<Item = &(f64, f64, f64, bool)> {
        let latest = (self.history_next + HISTORY - 1) % HISTORY;
        let t_latest = self.history[latest].0;
        let (from, to) = if time_s.is_finite() && t_latest.is_finite() && dt > 0.0 {
            let lo = ((t_latest - time_s - margin) / dt).floor() - 2.0;
            let hi = ((t_latest - time_s + margin) / dt).ceil() + 2.0;
            (lo.max(0.0) as usize, hi.min(HISTORY as f64 - 1.0))
        } else {
            (1, -1.0)
        };
        let to = if to >= 0.0 { to as usize + 1 } else { 0 };
        (from..to.max(from))
            .map(move |back| &self.history[(latest + HISTORY - back) % HISTORY])
            .filter(move |e| (e.0 - time_s).abs() <= margin)
    }

    /// Slowest and fastest modelled speed within one step `dt` of `time_s` (a telemetry
    /// sample's time), rad/s; the latest model if the history does not reach back that far.
    fn speed_band_at(&self, time_s: f64, dt: f64) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(_, l, h, _) in self.near(time_s, dt, dt) {
            lo = lo.min(l);
            hi = hi.max(h);
        }
        if lo <= hi {
            (lo, hi)
        } else {
            let [w0, w1] = self.speed;
            (w0.min(w1), w0.max(w1))
        }
    }

    /// Whether the modelled motor regenerated (under either lag) within `margin` of `time_s`
    /// (a telemetry sample's time).
    fn regenerating_near(&self, time_s: f64, margin: f64, dt: f64) -> bool {
        self.near(time_s, margin, dt).any(|&(_, _, _, r)| r)
    }
}

/// The body-torque observer of one lag hypothesis.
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
}

impl TorqueObserver {
    fn residual(&self) -> Vector3<f64> {
        self.filtered - self.bias
    }

    /// Restarts the residual from zero at momentum `p`, keeping the bias.
    fn restart(&mut self, p: Vector3<f64>) {
        self.momentum = p;
        self.raw = Vector3::zeros();
        self.filtered = self.bias;
    }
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
    /// Motor time constant of each lag hypothesis, s.
    lags: [f64; LAGS],
    motors: [MotorState; MOTORS],
    observers: [TorqueObserver; LAGS],
    /// Time of the last IMU sample used, s.
    last_imu_s: Option<f64>,
    /// Time the vehicle was last seen getting airborne, s.
    airborne_since_s: Option<f64>,
    settle_until_s: f64,
    /// Until then the torque residual's bias is learnt afresh after a decision.
    relearn_until_s: f64,
    /// Motors whose current was low in the last step (a common-mode drop is not a sensor fault).
    current_low_count: usize,
    /// Motors whose rotor was slow or whose current had all but gone in the last step: a
    /// torque-only decision does not blame the partner of such a motor.
    corroborating: [bool; MOTORS],
    /// Last step's unloading score of each motor (NaN where unknown, the rotor slow or its
    /// model regenerating): how far it turns above its faster model plus how far its current
    /// is below what it should draw, each counted only that way (a current above the model,
    /// common at the small currents of a rotor asked for little, is no evidence of load). A
    /// rotor that lost its propeller scores high, its loaded partner about 0.
    unloading: [f64; MOTORS],
    /// Largest arm share of any judged healthy motor seen so far (outside the settling after a
    /// decision and the warm-up): the margin a fault-free flight leaves to the thresholds.
    peak_share: f64,
    status: FdiStatus,
    detections: Vec<Detection>,
}

/// The torque residual fitted to each motor's column (the smaller share of the two lag
/// hypotheses; NaN for a motor not judged).
#[derive(Debug, Clone, Copy)]
struct Fit {
    /// Missing share of the force, from roll, pitch and yaw weighted together.
    missing: [f64; MOTORS],
    /// From roll and pitch alone: the arm.
    arm: [f64; MOTORS],
    /// From yaw alone: which motor of the pair.
    yaw: [f64; MOTORS],
    /// The motor that explains most of the residual, if any is judged.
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
            lags: [
                airframe.motor_time_constant_s,
                config.slow_motor_time_constant_s,
            ],
            config,
            airframe: airframe.clone(),
            motors: [MotorState::default(); MOTORS],
            observers: [TorqueObserver::default(); LAGS],
            last_imu_s: None,
            airborne_since_s: None,
            settle_until_s: f64::NEG_INFINITY,
            relearn_until_s: f64::NEG_INFINITY,
            current_low_count: 0,
            corroborating: [false; MOTORS],
            unloading: [f64::NAN; MOTORS],
            peak_share: 0.0,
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

    /// Largest arm (roll/pitch) missing share of any judged healthy motor seen so far, outside
    /// the settling window after a decision and the warm-up (0 before).
    pub fn peak_missing_share(&self) -> f64 {
        self.peak_share
    }

    /// The body-torque residual under the nominal motor lag (measured minus expected, bias
    /// removed), N m, body frame.
    pub fn torque_residual_nm(&self) -> [f64; 3] {
        self.observers[0].residual().into()
    }

    /// One control step; returns the decisions taken in it.
    pub fn update(&mut self, input: &FdiInput) -> Vec<Detection> {
        let mut out = Vec::new();
        let dt = input.dt;
        let t = input.t;
        self.model_motors(input);
        let tau: [Vector3<f64>; LAGS] = std::array::from_fn(|h| self.expected_torque(h));
        self.observe(input, &tau);
        if !input.airborne {
            self.airborne_since_s = None;
        } else if self.airborne_since_s.is_none() {
            self.airborne_since_s = Some(t);
        }
        let warming = self
            .airborne_since_s
            .is_none_or(|s| t - s < self.config.torque_warmup_s);
        // After a decision the allocation, the gains and the lone partner's clean air change
        // the residual's bias: it is learnt afresh, fast, and meanwhile only a thrust loss
        // that a second signal corroborates is declared (a torque-only one waits).
        let relearning = t < self.relearn_until_s;
        let fit = self.fit(dt, warming || relearning);
        let residual = self.torque_residual_nm();
        let cfg = &self.config;
        let a_est = (dt / cfg.estimate_time_constant_s).min(1.0);
        let settling = t < self.settle_until_s || warming;
        if !settling {
            for &arm in &fit.arm {
                if arm.is_finite() && arm > self.peak_share {
                    self.peak_share = arm;
                }
            }
        }
        let mut failed_now = false;
        let mut partial_now = false;
        let mut low_now = 0;
        let mut corroborating = [false; MOTORS];
        let mut unloading = [f64::NAN; MOTORS];
        for i in 0..MOTORS {
            if self.status.failed[i] {
                continue;
            }
            // What the partner says, read before this motor's state is borrowed.
            let pair = self.airframe.pair_of(i);
            let partner_corroborates = !self.status.failed[pair] && self.corroborating[pair];
            let partner_unloading = if self.status.failed[pair] {
                f64::NAN
            } else {
                self.unloading[pair]
            };
            let partner_blamed_on_torque = self.status.failed[pair]
                && self.motors[pair].failed_class == FaultClass::PropLoss
                && t - self.motors[pair].failed_at_s <= cfg.misattribution_window_s;
            let esc = input.esc[i];
            let stale = !(esc.time_s.is_finite() && t - esc.time_s <= cfg.telemetry_timeout_s);
            if stale && !self.motors[i].stale_reported {
                self.motors[i].stale_reported = true;
                out.push(decision(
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
            // A healthy motor braking down regenerates and its unsigned current reads 0: no
            // evidence (of a failure or of a sensor fault) while the model regenerates or did
            // within the telemetry's delay.
            let regenerating = m.regenerating_near(esc.time_s, cfg.regeneration_hold_s, dt);
            let current_low = current_ratio < cfg.current_low_ratio && !regenerating;
            low_now += usize::from(current_low);
            // Speed: below the slower of the two modelled speeds is slow, above the faster
            // is fast; in between, the motor is within what its unknown lag allows.
            let (w_lo, w_hi) = m.speed_band_at(esc.time_s, dt);
            let speed_known = !stale
                && m.rpm_trusted
                && esc.speed_rad_s.is_finite()
                && w_lo > 0.1 * self.airframe.max_motor_speed_rad_s();
            let (slow_ratio, fast_ratio) = if speed_known {
                (esc.speed_rad_s / w_lo, esc.speed_rad_s / w_hi)
            } else {
                (f64::NAN, f64::NAN)
            };
            let speed_low = slow_ratio < cfg.running_speed_ratio;
            let speed_high = fast_ratio * cfg.running_speed_ratio > 1.0;
            let speed_off = speed_low || speed_high;
            let speed_ratio = if speed_low { slow_ratio } else { fast_ratio };
            // Roll and pitch find the arm (noise and mismatch leave under 0.25 of a motor's
            // share there); yaw, noisier (vibration, unmodelled rotor reactions), only says
            // which motor of the pair: the one whose drag reaction is missing.
            let missing = fit.arm[i];
            let judged = missing.is_finite();
            let partner = self.airframe.pair_of(i);
            let yaw_partner = if fit.yaw[partner].is_finite() {
                fit.yaw[partner]
            } else {
                f64::NEG_INFINITY
            };
            let yaw_agrees =
                judged && fit.yaw[i] >= cfg.yaw_agreement_ratio && fit.yaw[i] > yaw_partner;
            // A complete loss takes the share past the failure threshold within tens of ms of
            // its onset; a share that has hovered above the suspect level for longer is a
            // partial loss (settling at 1 - l), left to the partial path.
            m.suspect_for = if judged && missing >= cfg.torque_ok_ratio {
                m.suspect_for + dt
            } else {
                0.0
            };
            // Only the motor that explains the residual best may be blamed: after earlier
            // failures the allocator's answer to a new one moves other motors' commands (and
            // speeds) a lot, and their shares follow the lost motor's, weaker.
            let best_fit = fit.best == Some(i);
            // Which rotor of the pair lost its thrust, from the two rotors' own signals where
            // they clearly differ: a rotor that lost its propeller spins up faster than its
            // model (the load is gone) and its current falls towards the no-load current,
            // while its partner, asked for more, lags its model and draws what it should.
            // The yaw, which would otherwise say, is masked meanwhile by the reaction of that
            // very spin-up (`I_r w'` acts like the drag it replaces). Seen on seed 92 of the
            // acceptance campaign: the third lost propeller was blamed on its partner (score
            // 0.2-0.3 against -0.05) and the arm went without thrust until the hand-back.
            let score = if speed_low || regenerating {
                f64::NAN
            } else {
                (fast_ratio - 1.0).max(0.0) + (1.0 - current_ratio).max(0.0)
            };
            unloading[i] = score;
            let margin = cfg.pair_unloading_margin;
            let arm_best = best_fit || fit.best == Some(partner);
            let pair_says_me = score - partner_unloading > margin && arm_best;
            let pair_says_partner = partner_unloading - score > margin;
            let chosen = !pair_says_partner && (pair_says_me || best_fit && yaw_agrees);
            // On the torque alone only a motor asked for a real share of the load: a motor
            // asked for little (a top rotor chattering near idle after two failures, whose
            // real lag differs from the model's) leaves residuals that are a large share of
            // its small force, and its loss would cost little until it is asked for more.
            let asked = m.force[0].min(m.force[1]) >= cfg.torque_only_min_force_n;
            let torque_failed = judged
                && !relearning
                && !partner_corroborates
                && asked
                && chosen
                && missing >= cfg.torque_failed_ratio
                && m.suspect_for <= cfg.torque_onset_s;
            // A second signal corroborates a thrust loss when the rotor turns slower than
            // commanded or its current is all but gone (the paper's 80 % drop): a merely low
            // current is what a damaged propeller draws too.
            // The ESC's unsigned current reads 0 while a motor regenerates, and its sensor's lag
            // keeps it low for a time constant after: a current all but gone then is no second
            // signal. (Tuning seeds 1011-1080, acceptance seeds 13 and 60: a top rotor
            // chattering near idle after two failures was declared on this.)
            let regenerated_lately = t - m.regenerated_at_s < cfg.current_sensor_time_constant_s;
            let current_gone = current_ratio < 1.0 - cfg.current_drop_ratio
                && !regenerating
                && !regenerated_lately;
            corroborating[i] = speed_low || current_gone;
            // Yaw must point at this motor rather than its partner: the partner of a failing
            // motor is commanded up at once and lags behind its model too.
            let yaw_prefers = judged && fit.yaw[i] > yaw_partner;
            let torque_corroborated = judged
                && !pair_says_partner
                && (pair_says_me || best_fit && yaw_prefers)
                && missing >= cfg.torque_corroborated_ratio
                && (speed_low || current_gone);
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
            // Several currents low at once is the model (a hard slow-down, a landing), not
            // several sensors failing together.
            let common_mode = self.current_low_count > 1;
            // While the modelled motor regenerates its current is no evidence either way: the
            // count of a vanished current pauses (a dead sensor is still found between the
            // command's drops, which a chattering controller makes frequent).
            m.current_low_for = if regenerating && !speed_off && torque_ok {
                m.current_low_for
            } else if current_low && !speed_off && torque_ok && !common_mode {
                m.current_low_for + dt
            } else {
                0.0
            };
            m.handback_for = if partner_blamed_on_torque && (speed_low || current_low && !speed_off)
            {
                m.handback_for + dt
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
                let class = if speed_low {
                    FaultClass::RotorStopped
                } else if speed_known {
                    FaultClass::PropLoss
                } else {
                    FaultClass::ThrustLoss
                };
                m.failed_class = class;
                m.failed_at_s = t;
                self.status.failed[i] = true;
                self.status.effectiveness[i] = 0.0;
                self.status.estimate[i] = 0.0;
                failed_now = true;
                out.push(decision(i, t, DetectionKind::Failed, class, 0.0, evidence));
                continue;
            }
            if m.handback_for >= cfg.handback_confirmation_s && m.handback_for > 0.0 {
                // The partner was declared a lost propeller on the torque alone, and now this
                // motor turns slower than commanded, or draws (all but) the no-load current
                // while turning as commanded: the thrust lost was this one's. Undo the
                // partner's decision and declare this motor. (Both rotors of a pair failing
                // within the window would be taken for this; the second is then declared
                // when the torque shows it after the relearning.)
                let class = if speed_low {
                    FaultClass::RotorStopped
                } else {
                    FaultClass::PropLoss
                };
                m.failed_class = class;
                m.failed_at_s = t;
                self.status.failed[i] = true;
                self.status.effectiveness[i] = 0.0;
                self.status.estimate[i] = 0.0;
                self.status.failed[pair] = false;
                self.status.effectiveness[pair] = 1.0;
                self.status.estimate[pair] = 1.0;
                failed_now = true;
                out.push(decision(i, t, DetectionKind::Failed, class, 0.0, evidence));
                continue;
            }
            if m.current_low_for >= cfg.sensor_fault_confirmation_s && m.current_low_for > 0.0 {
                m.current_trusted = false;
                out.push(decision(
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
                out.push(decision(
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
            if judged && !settling {
                m.missing_filtered += (missing.clamp(-0.5, 1.5) - m.missing_filtered) * a_est;
                m.yaw_filtered += (fit.yaw[i].clamp(-3.0, 3.0) - m.yaw_filtered) * a_est;
            }
            let declared = self.status.effectiveness[i];
            let estimate = (declared * (1.0 - m.missing_filtered)).clamp(0.0, 1.0);
            self.status.estimate[i] = estimate;
            let limit = 1.0 - cfg.partial_threshold;
            let yaw_filtered_partner = self.motors[partner].yaw_filtered;
            let m = &mut self.motors[i];
            if judged
                && !relearning
                && m.missing_filtered >= limit
                && m.yaw_filtered > yaw_filtered_partner
                && !settling
            {
                m.partial_for += dt;
                if m.partial_for >= cfg.partial_confirmation_s {
                    m.partial_for = 0.0;
                    m.missing_filtered = 0.0;
                    self.status.effectiveness[i] = estimate;
                    partial_now = true;
                    out.push(decision(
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
        self.current_low_count = low_now;
        self.corroborating = corroborating;
        self.unloading = unloading;
        if failed_now || partial_now {
            self.settle_until_s = t + self.config.settle_after_decision_s;
            self.relearn_until_s = t + self.config.relearn_after_decision_s;
            // The expected torque no longer holds the failed motor: start the residual afresh
            // rather than wait for the filters to forget it.
            self.restart_observers(input);
            for m in &mut self.motors {
                m.torque_for = 0.0;
                m.suspect_for = 0.0;
                m.corroborated_for = 0.0;
                m.partial_for = 0.0;
                m.missing_filtered = 0.0;
                m.yaw_filtered = 0.0;
            }
        }
        record(&mut self.status, &mut self.detections, &out);
        out
    }

    fn restart_observers(&mut self, input: &FdiInput) {
        let w = Vector3::from(input.imu.gyro_rad_s);
        if w.iter().all(|v| v.is_finite()) {
            let p = self.inertia.component_mul(&w);
            for o in &mut self.observers {
                o.restart(p);
            }
        }
    }

    /// Advances each motor's model (speeds, current, forces) by one step of the command.
    fn model_motors(&mut self, input: &FdiInput) {
        let a = &self.airframe;
        let dt = input.dt;
        let a_sensor = (dt / self.config.current_sensor_time_constant_s).min(1.0);
        let w_max = a.max_motor_speed_rad_s();
        let gains: [f64; LAGS] = std::array::from_fn(|h| (dt / self.lags[h]).min(1.0));
        for i in 0..MOTORS {
            let m = &mut self.motors[i];
            let cmd = input.command.speed_rad_s[i];
            let cmd = if cmd.is_finite() {
                cmd.clamp(0.0, w_max)
            } else {
                0.0
            };
            let mut regenerating = false;
            for h in 0..LAGS {
                let before = m.speed[h];
                m.speed[h] += (cmd - m.speed[h]) * gains[h];
                // Shaft torque of the modelled motor: I_r w' + Kt w^2; below zero it brakes.
                let w_dot = (m.speed[h] - before) / dt.max(1e-6);
                let w = m.speed[h];
                if a.rotor_inertia_kg_m2 * w_dot + a.drag_coeff * w * w < 0.0 {
                    regenerating = true;
                }
            }
            let [w0, w1] = m.speed;
            m.history[m.history_next] = (input.t, w0.min(w1), w0.max(w1), regenerating);
            if regenerating {
                m.regenerated_at_s = input.t;
            }
            m.history_next = (m.history_next + 1) % HISTORY;
            // A declared partial loss draws less current as well.
            let l = self.status.effectiveness[i];
            let model_current = a.motor_current_a(m.speed[0], l);
            m.expected_current += (model_current - m.expected_current) * a_sensor;
            let esc = input.esc[i];
            let w_meas = esc.speed_rad_s;
            if w_meas.is_finite() && m.rpm_trusted {
                let at_speed = a.motor_current_a(w_meas.clamp(0.0, w_max), l);
                m.expected_at_speed += (at_speed - m.expected_at_speed) * a_sensor;
            }
            if self.status.failed[i] {
                // A stopped rotor still gives thrust while it spins down: what its measured
                // speed gives, if that is known. A lost propeller gives none.
                let fresh = esc.time_s.is_finite()
                    && input.t - esc.time_s <= self.config.telemetry_timeout_s;
                let f = if m.failed_class == FaultClass::RotorStopped
                    && fresh
                    && m.rpm_trusted
                    && w_meas.is_finite()
                {
                    let w = w_meas.clamp(0.0, w_max);
                    a.thrust_coeff * w * w
                } else {
                    0.0
                };
                m.force = [f; LAGS];
            } else {
                // A rotor measured faster than any lag allows (a freewheeling rotor whose
                // command dropped, before it is declared) gives the thrust of its speed: the
                // excess over the model at the sample's time is added to the model. Otherwise
                // the thrust it still gives reads as a loss on the opposite arm.
                let fresh = esc.time_s.is_finite()
                    && input.t - esc.time_s <= self.config.telemetry_timeout_s;
                let excess = if fresh && m.rpm_trusted && w_meas.is_finite() {
                    let (_, w_hi) = m.speed_band_at(esc.time_s, dt);
                    (w_meas.min(w_max) - w_hi).max(0.0)
                } else {
                    0.0
                };
                for h in 0..LAGS {
                    let w = m.speed[h] + excess;
                    m.force[h] = l * a.thrust_coeff * w * w;
                }
            }
        }
    }

    /// Torque the modelled motors should put on the body under lag hypothesis `h`, N m, body
    /// frame: thrust moments and drag reactions. The reaction of the rotors' acceleration
    /// (`I_r w'`) and their gyroscopic torque are left out: with the motors' real lag unknown
    /// the modelled `I_r w'` of a chattering command is wrong by more than a motor's whole
    /// drag torque, while its mean over the observer's window is zero (the residual it leaves
    /// in fault-free flight is under 0.01 N m, see the tests).
    fn expected_torque(&self, h: usize) -> Vector3<f64> {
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
            tau += col * self.motors[i].force[h];
        }
        tau
    }

    /// Advances the torque observers on a new IMU sample.
    fn observe(&mut self, input: &FdiInput, tau_expected: &[Vector3<f64>; LAGS]) {
        let c = &self.config;
        let w = Vector3::from(input.imu.gyro_rad_s);
        let t_imu = input.imu.time_s;
        let valid = w.iter().all(|v| v.is_finite()) && t_imu.is_finite();
        let p = self.inertia.component_mul(&w);
        if !input.airborne || !valid {
            // On the ground the ground holds the body: its motion is no evidence. Restart.
            let p = if valid { p } else { Vector3::zeros() };
            self.observers = [TorqueObserver {
                momentum: p,
                ..Default::default()
            }; LAGS];
            self.last_imu_s = valid.then_some(t_imu);
            return;
        }
        let Some(last) = self.last_imu_s else {
            for o in &mut self.observers {
                o.momentum = p;
            }
            self.last_imu_s = Some(t_imu);
            return;
        };
        let h = t_imu - last;
        if h <= 0.0 {
            return;
        }
        self.last_imu_s = Some(t_imu);
        if h > 0.1 {
            // A gap of many samples (a frozen IMU): start the residual afresh.
            for o in &mut self.observers {
                o.restart(p);
            }
            return;
        }
        let euler = w.cross(&p);
        let k = c.torque_observer_bandwidth_rad_s;
        let a_f = if c.torque_filter_time_constant_s > 0.0 {
            (h / c.torque_filter_time_constant_s).min(1.0)
        } else {
            1.0
        };
        for (o, tau) in self.observers.iter_mut().zip(tau_expected) {
            o.momentum += (tau - euler + o.raw) * h;
            o.raw = (p - o.momentum) * k;
            o.filtered += (o.raw - o.filtered) * a_f;
        }
    }

    /// Fits the residuals to each judged motor's column; updates the biases while no motor is
    /// suspect.
    fn fit(&mut self, dt: f64, warming: bool) -> Fit {
        let c = &self.config;
        let mut fit = Fit {
            missing: [f64::NAN; MOTORS],
            arm: [f64::NAN; MOTORS],
            yaw: [f64::NAN; MOTORS],
            best: None,
        };
        let residuals: [Vector3<f64>; LAGS] = std::array::from_fn(|h| self.observers[h].residual());
        let mut best = f64::NEG_INFINITY;
        let mut largest_share = f64::NEG_INFINITY;
        for i in 0..MOTORS {
            let m = &self.motors[i];
            if self.status.failed[i] || m.force[0].min(m.force[1]) < c.min_judged_force_n {
                continue;
            }
            let b = self.columns[i];
            let wb = b.component_mul(&self.weights);
            let rp = b.x * b.x + b.y * b.y;
            let (mut all, mut arm, mut yaw) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
            for (h, e) in residuals.iter().enumerate() {
                let f = m.force[h];
                all = all.min(-wb.dot(e) / wb.dot(&b) / f);
                arm = arm.min(-(b.x * e.x + b.y * e.y) / rp / f);
                yaw = yaw.min(-e.z / b.z / f);
            }
            fit.missing[i] = all;
            fit.arm[i] = arm;
            fit.yaw[i] = yaw;
            // The motor that explains the most of the residual (weighted norm removed by the
            // fit, its share bounded to [0, 1]: no motor loses more than its whole force) is
            // the best fit. Ranking by the share alone favours a motor asked for little: a
            // residual that is another motor's loss is a large share of its small force.
            largest_share = largest_share.max(all);
            let f = m.force[0].min(m.force[1]);
            let s = all.clamp(0.0, 1.0);
            let explained = s * f * f * wb.dot(&b) * (2.0 * all - s);
            if explained > best {
                best = explained;
                fit.best = Some(i);
            }
        }
        if warming || largest_share < c.torque_ok_ratio {
            // While warming up after take-off, or relearning after a decision, the bias
            // settles ten times faster.
            let tau = if warming {
                0.1 * c.torque_bias_time_constant_s
            } else {
                c.torque_bias_time_constant_s
            };
            let a_b = (dt / tau).min(1.0);
            for o in &mut self.observers {
                o.bias += (o.filtered - o.bias) * a_b;
            }
        }
        fit
    }
}

fn decision(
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

fn nan_to_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use octoftc_hal::{EscSample, ImuSample, MotorCommand};

    /// A motor at a steady command with telemetry that stops at `lost_at_s`.
    #[test]
    fn telemetry_older_than_the_timeout_is_reported_once() {
        let a = Airframe::paper();
        let mut fdi = FusedFdi::new(&a, FdiConfig::default());
        let cmd = MotorCommand {
            speed_rad_s: [280.0; MOTORS],
        };
        let mut esc = [EscSample {
            current_a: a.motor_current_a(280.0, 1.0),
            speed_rad_s: 280.0,
            time_s: 0.0,
        }; MOTORS];
        let mut reports = Vec::new();
        for k in 0..500 {
            let t = k as f64 * 0.004;
            for (i, e) in esc.iter_mut().enumerate() {
                if i != 2 || t < 1.0 {
                    e.time_s = t;
                }
            }
            let imu = ImuSample {
                time_s: t,
                ..Default::default()
            };
            reports.extend(fdi.update(&FdiInput {
                t,
                dt: 0.004,
                command: &cmd,
                esc: &esc,
                imu: &imu,
                airborne: false,
            }));
        }
        assert_eq!(reports.len(), 1, "{reports:?}");
        let d = reports[0];
        assert_eq!((d.motor, d.kind), (3, DetectionKind::TelemetryLost));
        assert!((1.09..1.11).contains(&d.time_s), "{}", d.time_s);
        assert!(!fdi.status().failed[2]);
    }

    #[test]
    fn thresholds_out_of_order_are_refused() {
        let c = FdiConfig {
            torque_ok_ratio: 0.5,
            torque_corroborated_ratio: 0.3,
            ..Default::default()
        };
        assert!(c.validate().unwrap_err().contains("fdi.torque_ok_ratio"));
    }

    #[test]
    fn fused_is_the_default_mode_and_parses() {
        assert_eq!(
            super::super::FdiMode::default(),
            super::super::FdiMode::Fused
        );
        assert_eq!("fused".parse(), Ok(super::super::FdiMode::Fused));
    }
}
