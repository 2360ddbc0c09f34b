//! Stage 1: residuals. Each compares a measurement with what the nominal model says it should
//! be, and says how far off it is in units of its own uncertainty.
//!
//! Per motor, from its ESC telemetry ([`Telemetry`]):
//! - **speed**: the measured speed against the model's band at the time the sample was taken
//!   (`z_slow`, `z_fast`: how many standard deviations below the slow or above the fast
//!   hypothesis);
//! - **current**: the measured current against the band of the current the commands should
//!   draw, corrected by a slowly learnt per-motor gain (the current sensor's gain and offset,
//!   the motor's constants and the propeller's drag coefficient all differ from nominal);
//! - **flatline**: how many fresh samples in a row repeat the previous value exactly (a stuck
//!   sensor; a live one never does with its noise, PX4's `DataValidator` makes the same check);
//! - **staleness**: no fresh sample for `fdi.telemetry_timeout_s`.
//!
//! For the body ([`BodyObserver`]): the wrench the body shows against the wrench the modelled
//! motor forces should give, `[thrust, roll, pitch, yaw]`. Torques from a momentum observer
//! (`r = K (J w - integral of (tau_expected - w x J w + r))`, a first-order filter of the
//! torque the body misses, without differentiating the gyro); thrust from the accelerometers
//! (`m f_z - T_expected`) through the same first-order filter, so the four axes share their
//! dynamics; then a second low-pass and a slowly learnt bias (centre of gravity offset, mass,
//! coaxial losses and motor spread, all of which the controller's integrators carry anyway).
//! Both motor hypotheses give a residual; their mean is the residual, half their difference is
//! added to its uncertainty (a command transient through a motor of unknown lag).

use std::ops::ControlFlow;

use nalgebra::{Vector3, Vector4};
use octoftc_hal::{EscSample, ImuSample, MOTORS};

use super::model::{MotorModels, MotorState, HISTORY, LAGS};

/// One motor's telemetry residuals in this step.
#[derive(Debug, Clone, Copy, Default)]
pub struct MotorResidual {
    /// A sample no older than the telemetry timeout.
    pub fresh: bool,
    /// The sample is new since the last step.
    pub new_sample: bool,
    /// The speed reading is judged (fresh, trusted, finite, the model turning).
    pub speed_known: bool,
    /// Measured speed, rad/s.
    pub speed_rad_s: f64,
    /// Modelled speed band at the sample's time, rad/s.
    pub model_lo: f64,
    pub model_hi: f64,
    /// Standard deviations below the slow hypothesis (positive: slow) and above the fast one.
    pub z_slow: f64,
    pub z_fast: f64,
    /// The speed follows the bell's model rather than the band (a CUSUM of the log-likelihood
    /// ratio of the two, Page 1954, crossed `unloaded_cusum`): the rotor lost its load.
    pub unloaded: bool,
    /// The same test the other way: the speed follows the loaded band rather than the bell
    /// (the rotor still turns its propeller).
    pub loaded: bool,
    /// Standard deviations below the bell's model (positive: slower than even an unloaded
    /// motor would be): a rotor that slows whatever its command.
    pub z_below_bell: f64,
    /// Share of its thrust the rotor gives up at its measured speed, `1 - (w / w_model)^2`
    /// (the model the middle of the band), and its standard deviation (speed noise, and the
    /// sample's age for a fast-changing speed): what a rotor that slows loses.
    pub speed_share: f64,
    pub speed_share_std: f64,
    /// The current reading is judged (fresh, trusted, finite, enough current expected).
    pub current_known: bool,
    /// Measured current over the (gain-corrected) middle of the expected band.
    pub current_ratio: f64,
    /// Measured minus the (gain-corrected) middle of the expected band, A, and its standard
    /// deviation (noise, model error, and half the band).
    pub current_residual_a: f64,
    pub current_residual_std_a: f64,
    /// Time the telemetry sample was taken, s.
    pub sample_s: f64,

    /// Standard deviations below the expected band's floor (positive: low).
    pub z_current_low: f64,
    /// The measured current and the (gain-corrected) expected band, A.
    pub current_a: f64,
    pub current_lo: f64,
    pub current_hi: f64,
    /// The modelled motor regenerated near the sample's time (an unsigned reading of 0 is
    /// then no evidence).
    pub regenerating: bool,
    /// The modelled motor regenerated within one current-sensor time constant before the
    /// sample: the sensor's filtered current is still climbing back from below 0, by how much
    /// the model knows only nominally (the rotor's inertia and speed loop), so an unsigned
    /// reading of all but 0 does not yet say the drag current is gone.
    pub recovering: bool,
    /// Fresh samples in a row repeating the previous current, speed exactly.
    pub current_flat: u32,
    pub speed_flat: u32,
}

/// Noise and model uncertainty of the telemetry residuals.
#[derive(Debug, Clone, Copy)]
pub struct TelemetryScales {
    pub timeout_s: f64,
    pub speed_noise_rad_s: f64,
    pub speed_share: f64,
    pub current_noise_a: f64,
    pub current_share: f64,
    pub min_expected_current_a: f64,
    pub regeneration_hold_s: f64,
    /// The current sensor's nominal time constant, s: how long after a modelled regeneration
    /// a reading is `recovering`.
    pub current_lag_s: f64,
    pub gain_time_constant_s: f64,
    /// CUSUM threshold of the bell-against-band test.
    pub unloaded_cusum: f64,
    /// Fresh speed readings in a row repeating the last one exactly that make it a flat line.
    /// Repeats after which a speed reading is no evidence of a loss (probably stuck).
    pub speed_doubt_samples: u32,
}

#[derive(Debug, Clone, Copy)]
struct MotorTrack {
    /// Learnt ratio of the measured current to the model's.
    gain: f64,
    last: EscSample,
    have_last: bool,
    current_flat: u32,
    speed_flat: u32,
    /// Time of the last sample the modelled motor regenerated near, s.
    regenerated_s: f64,
    /// CUSUMs of the bell-against-band log-likelihood ratio, each way.
    unloaded_sum: f64,
    loaded_sum: f64,
    /// The sample time (its bits) of the residuals last computed and the trust they were
    /// computed under: a step without a new sample reads the same sample against the same
    /// model history, so the residuals left in place from then stand (kept there, not copied:
    /// the residuals are a few hundred bytes a motor, read every step).
    cached: Option<(u64, (bool, bool))>,
}

impl Default for MotorTrack {
    fn default() -> Self {
        Self {
            gain: 1.0,
            last: EscSample::default(),
            have_last: false,
            current_flat: 0,
            speed_flat: 0,
            regenerated_s: f64::NEG_INFINITY,
            unloaded_sum: 0.0,
            loaded_sum: 0.0,
            cached: None,
        }
    }
}

/// Per-motor telemetry residuals and what they learn.
#[derive(Debug, Clone)]
pub struct Telemetry {
    scales: TelemetryScales,
    track: [MotorTrack; MOTORS],
}

impl Telemetry {
    pub fn new(scales: TelemetryScales) -> Self {
        Self {
            scales,
            track: [MotorTrack::default(); MOTORS],
        }
    }

    /// Starts the loaded/unloaded tests afresh (a change was just detected: what the rotors
    /// did before it says nothing of their load now).
    pub fn restart_load_tests(&mut self) {
        for t in &mut self.track {
            t.unloaded_sum = 0.0;
            t.loaded_sum = 0.0;
        }
    }

    /// The learnt current gain of each motor.
    pub fn gains(&self) -> [f64; MOTORS] {
        self.track.map(|t| t.gain)
    }

    /// This step's residuals, into `out`, which holds the last step's (a motor whose sample
    /// is the one already read keeps them; any other `out` has them computed afresh).
    /// `trusted`: (current, speed) channels not declared faulty; `learn`: which motors may
    /// update their current gain (healthy, nothing suspect).
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        t: f64,
        dt: f64,
        esc: &[EscSample; MOTORS],
        models: &MotorModels,
        trusted: &[(bool, bool); MOTORS],
        learn: &[bool; MOTORS],
        out: &mut [MotorResidual; MOTORS],
    ) {
        let s = self.scales;
        let step = TelemetryStep {
            t,
            dt,
            scales: s,
            a_gain: (dt / s.gain_time_constant_s).min(1.0),
            floor: 0.1 * models.max_speed(),
        };
        for (i, r) in out.iter_mut().enumerate() {
            self.track[i].residual(&step, esc[i], &models.motors[i], trusted[i], learn[i], r);
        }
    }
}

/// What every motor's residuals of one step are computed with.
struct TelemetryStep {
    t: f64,
    dt: f64,
    scales: TelemetryScales,
    /// The current gain's learning rate over the step.
    a_gain: f64,
    /// Speed below which the model is taken as not turning, rad/s.
    floor: f64,
}

/// One motor's telemetry sample, with its model and what it reads of the model's history.
struct Sample<'a> {
    e: EscSample,
    m: &'a MotorState,
    new_sample: bool,
    /// The model's speed band and current band over the sample's possible time
    /// ([`MotorState::bands_and_bell_within`]), rad/s and A.
    speed_band: (f64, f64),
    current_band: (f64, f64),
    /// The bell's modelled speed nearest the sample's middle time, rad/s.
    bell: f64,
}

impl MotorTrack {
    /// The residuals of one motor's sample `e` against its model `m` (`trusted`: its
    /// (current, speed) channels not declared faulty; `learn`: it may update its current gain),
    /// written into `r` (in place: the residuals are a few hundred bytes, a move is a copy).
    fn residual(
        &mut self,
        step: &TelemetryStep,
        e: EscSample,
        m: &MotorState,
        trusted: (bool, bool),
        learn: bool,
        r: &mut MotorResidual,
    ) {
        let (t, dt, s) = (step.t, step.dt, step.scales);
        let fresh = e.time_s.is_finite() && t - e.time_s <= s.timeout_s;
        let new_sample = fresh && (!self.have_last || e.time_s > self.last.time_s);
        // The same sample as last step, old enough that no newer model step falls within
        // a step of its time, young enough that the history still holds those around it:
        // its residuals are the ones computed then (ESC telemetry comes at 100 Hz, the
        // loop runs at 250 Hz).
        let age = t - e.time_s;
        if fresh && !new_sample && age > 2.0 * dt && age < (HISTORY as f64 - 4.0) * dt {
            if let Some((bits, tr_at)) = self.cached {
                if tr_at == trusted && r.sample_s.to_bits() == bits {
                    r.new_sample = false;
                    return;
                }
            }
        }
        *r = MotorResidual {
            fresh,
            new_sample,
            speed_share: f64::NAN,
            current_residual_a: f64::NAN,
            sample_s: e.time_s,
            ..Default::default()
        };
        if !fresh {
            self.cached = None;
            return;
        }
        // A sample stamped on receipt may be older than its stamp: the band over that.
        let older = if e.age_bound_s.is_finite() {
            e.age_bound_s.clamp(0.0, 0.25 * HISTORY as f64 * dt)
        } else {
            0.0
        };
        let (speed_band, current_band, bell) = m.bands_and_bell_within(e.time_s, older, dt);
        let sample = Sample {
            e,
            m,
            new_sample,
            speed_band,
            current_band,
            bell,
        };
        let (current_ok, speed_ok) = trusted;
        self.speed_residual(r, step, &sample, speed_ok);
        r.regenerating = m.regenerating_within(e.time_s, older, s.regeneration_hold_s, dt);
        if r.regenerating {
            self.regenerated_s = e.time_s;
        }
        // (A clock that stepped back leaves nothing recovering.)
        r.recovering = (0.0..s.current_lag_s).contains(&(e.time_s - self.regenerated_s));
        self.current_residual(r, step, &sample, current_ok, learn);
        self.count_repeats(step, &sample);
        r.current_flat = self.current_flat;
        r.speed_flat = self.speed_flat;
        // A speed reading repeating itself exactly at a running speed is probably a stuck
        // sensor (a live eRPM reading moves by its noise; only a stopped rotor's 0 repeats):
        // it says nothing of the rotor's thrust, so it is no speed evidence for the isolation
        // or the decision, only the flat line the sensor-fault verdict reads.
        if self.speed_flat >= s.speed_doubt_samples && e.speed_rad_s > step.floor {
            r.forget_speed_evidence();
        }
        self.cached = Some((r.sample_s.to_bits(), trusted));
    }

    /// The speed residuals (`speed_ok`: the speed channel is trusted): the model's band, and
    /// where the reading is judged its distances from the band and the bell, the load tests
    /// and the share of thrust its speed gives up.
    fn speed_residual(
        &mut self,
        r: &mut MotorResidual,
        step: &TelemetryStep,
        sample: &Sample,
        speed_ok: bool,
    ) {
        let s = step.scales;
        let e = sample.e;
        let (lo, hi) = sample.speed_band;
        r.model_lo = lo;
        r.model_hi = hi;
        r.speed_rad_s = e.speed_rad_s;
        if !(speed_ok && e.speed_rad_s.is_finite() && lo > step.floor) {
            return;
        }
        let sigma = super::rss(s.speed_noise_rad_s, s.speed_share * hi);
        r.speed_known = true;
        r.z_slow = (lo - e.speed_rad_s) / sigma;
        r.z_fast = (e.speed_rad_s - hi) / sigma;
        let bell = sample.bell;
        let z_bell = (e.speed_rad_s - bell) / sigma;
        r.z_below_bell = -z_bell;
        if sample.new_sample {
            // Each sample's log-likelihood ratio of the bell's model against the band
            // (a Gaussian of the distance outside it), bounded so one odd sample
            // cannot decide.
            let off = r.z_slow.max(r.z_fast).max(0.0);
            let llr = (0.5 * (off * off - z_bell * z_bell)).clamp(-8.0, 8.0);
            // Each capped just above its threshold, so that it turns within a sample or
            // two of the evidence turning (a rotor loaded for minutes and unloaded now).
            let cap = 1.5 * s.unloaded_cusum;
            self.unloaded_sum = (self.unloaded_sum + llr).clamp(0.0, cap);
            self.loaded_sum = (self.loaded_sum - llr).clamp(0.0, cap);
        }
        r.unloaded = self.unloaded_sum >= s.unloaded_cusum;
        r.loaded = self.loaded_sum >= s.unloaded_cusum;
        let mid = 0.5 * (lo + hi);
        let ratio = e.speed_rad_s.max(0.0) / mid;
        r.speed_share = 1.0 - ratio * ratio;
        // A ratio this far from 1 changes fast (a braking rotor loses a third of its
        // speed in 20 ms): the sample's age is part of the uncertainty.
        r.speed_share_std = super::rss(2.0 * sigma / mid, 0.15 * r.speed_share.abs());
    }

    /// The current residuals against the gain-corrected band, where the reading is judged
    /// (`current_ok`: the channel is trusted; enough current expected), and the gain learnt
    /// from it where `learn` and the band is narrow.
    fn current_residual(
        &mut self,
        r: &mut MotorResidual,
        step: &TelemetryStep,
        sample: &Sample,
        current_ok: bool,
        learn: bool,
    ) {
        let s = step.scales;
        let e = sample.e;
        let (i_lo, i_hi) = sample.current_band;
        let mid = 0.5 * (i_lo + i_hi);
        if current_ok && e.current_a.is_finite() && mid * self.gain >= s.min_expected_current_a {
            let g = self.gain;
            let sigma = super::rss(s.current_noise_a, s.current_share * g * i_hi);
            r.current_known = true;
            r.current_a = e.current_a;
            r.current_lo = g * i_lo;
            r.current_hi = g * i_hi;
            r.current_ratio = e.current_a / (g * mid);
            r.current_residual_a = e.current_a - g * mid;

            r.current_residual_std_a = super::rss(sigma, 0.5 * g * (i_hi - i_lo));
            r.z_current_low = (g * i_lo - e.current_a) / sigma;
            // Learn the gain where the band is narrow (no transient) and nothing is amiss.
            if learn && sample.new_sample && i_hi - i_lo < 0.1 * mid {
                let ratio = (e.current_a / mid).clamp(0.5, 2.0);
                self.gain += (ratio - self.gain) * step.a_gain;
            }
        }
    }

    /// On a new sample: counts the readings that repeat the last exactly, and keeps it.
    fn count_repeats(&mut self, step: &TelemetryStep, sample: &Sample) {
        let e = sample.e;
        if sample.new_sample && self.have_last {
            // A repeat counts only where the model gives the reading room to move (a stopped
            // rotor reads 0 again and again, and so does its current).
            let moving = sample.m.mean_speed() > step.floor;
            self.current_flat = if moving && e.current_a == self.last.current_a {
                self.current_flat + 1
            } else {
                0
            };
            self.speed_flat = if moving && e.speed_rad_s == self.last.speed_rad_s {
                self.speed_flat + 1
            } else {
                0
            };
        }
        if sample.new_sample {
            self.last = e;
            self.have_last = true;
        }
    }
}

impl MotorResidual {
    /// Drops what the speed reading says (a stuck speed sensor): not judged, no distances,
    /// no load test, no share.
    fn forget_speed_evidence(&mut self) {
        self.speed_known = false;
        self.z_slow = 0.0;
        self.z_fast = 0.0;
        self.z_below_bell = 0.0;
        self.unloaded = false;
        self.loaded = false;
        self.speed_share = f64::NAN;
        self.speed_share_std = 0.0;
    }
}

/// The four axes of the body residual: collective thrust (N) and roll, pitch, yaw torques
/// (N m), body frame, z up.
pub type Wrench = Vector4<f64>;

/// Filter settings of the body residual.
#[derive(Debug, Clone, Copy)]
pub struct BodyScales {
    /// Observer bandwidth K, rad/s.
    pub bandwidth_rad_s: f64,
    /// Time constant of the second low-pass, s.
    pub filter_time_constant_s: f64,
    /// Time constant of the bias, s.
    pub bias_time_constant_s: f64,
    /// Standard deviation of the residual in fault-free flight: [thrust N, roll, pitch, yaw
    /// N m].
    pub sigma: [f64; 4],
    /// Share of the filtered net reaction torque of the modelled rotors that counts as yaw's
    /// uncertainty.
    pub reaction_share: f64,
}

/// The body residual of one step.
#[derive(Debug, Clone, Copy)]
pub struct BodyResidual {
    /// Measured minus expected, filtered, bias removed.
    pub e: Wrench,
    /// Its uncertainty per axis (noise, and the spread of the motor hypotheses); infinite on
    /// an axis without a measurement (no accelerometer).
    pub sigma: Wrench,
    /// A new IMU sample moved the filters in this step (they hold otherwise).
    pub advanced: bool,
    /// The step of the filters in this step, s (0 when not advanced).
    pub h: f64,
}

impl Default for BodyResidual {
    fn default() -> Self {
        Self {
            e: Wrench::zeros(),
            sigma: Wrench::repeat(f64::INFINITY),
            advanced: false,
            h: 0.0,
        }
    }
}

/// A first-order filter with pole `k` followed by a low-pass of time constant `tau`, stepped
/// by `h`: the dynamics the body residual's every axis has (so the signatures it is compared
/// with are put through the same).
#[derive(Debug, Clone, Copy, Default)]
pub struct ResponseFilter {
    pub first: Wrench,
    pub out: Wrench,
}

impl ResponseFilter {
    /// One step of input `u`.
    pub fn step(&mut self, u: &Wrench, k: f64, tau: f64, h: f64) {
        self.first += (u - self.first) * (k * h).min(1.0);
        let a = if tau > 0.0 { (h / tau).min(1.0) } else { 1.0 };
        self.out += (self.first - self.out) * a;
    }
}

/// The body residual of one motor hypothesis.
#[derive(Debug, Clone, Copy, Default)]
struct Hypothesis {
    /// Integrated expected angular momentum, N m s.
    momentum: Vector3<f64>,
    /// Observer output (torques) and the thrust's first-order stage: the first stage of the
    /// response filter; `filter.out` is the filtered residual.
    filter: ResponseFilter,
}

/// Residual of the body's motion against the modelled wrench.
#[derive(Debug, Clone)]
pub struct BodyObserver {
    scales: BodyScales,
    inertia: Vector3<f64>,
    mass: f64,
    hyp: [Hypothesis; LAGS],
    bias: Wrench,
    last_imu_s: Option<f64>,
    /// The net reaction torque of the modelled rotors' accelerations (`sum s_i I_r w_i'`)
    /// through the residual's filters, N m: left out of the expected yaw (with the rotors'
    /// real lag and torque limit unknown its timing is not), it is yaw's model uncertainty.
    reaction: ResponseFilter,
    /// The same of the reaction the telemetry measures on rotors slowing whatever their
    /// command (braking, seized), N m: yaw's uncertainty in full.
    braking: ResponseFilter,
    /// The last step's residual.
    last: BodyResidual,
}

impl BodyObserver {
    pub fn new(scales: BodyScales, inertia: [f64; 3], mass_kg: f64) -> Self {
        Self {
            scales,
            inertia: Vector3::from(inertia),
            mass: mass_kg,
            hyp: [Hypothesis::default(); LAGS],
            bias: Wrench::zeros(),
            last_imu_s: None,
            reaction: ResponseFilter::default(),
            braking: ResponseFilter::default(),
            last: BodyResidual::default(),
        }
    }

    /// Starts the residual afresh at the body's momentum of `imu`, keeping the bias (the
    /// expected wrench no longer holds a motor just declared).
    pub fn restart(&mut self, imu: &ImuSample) {
        let w = Vector3::from(imu.gyro_rad_s);
        if w.iter().all(|v| v.is_finite()) {
            let p = self.inertia.component_mul(&w);
            for hy in &mut self.hyp {
                hy.momentum = p;
                hy.filter.first = Wrench::zeros();
                hy.filter.out = self.bias;
            }
        }
        self.last.e = Wrench::zeros();
    }

    /// Advances on a new IMU sample; `expected[h]` is the wrench the modelled motors give
    /// under hypothesis `h`, `reaction` the net reaction torque of their modelled
    /// accelerations (N m, about body z). Off the ground only: on it the ground holds the body.
    /// `skipped`: the loop skipped steps since the last (a stall on real devices): the motors'
    /// wrench over the gap was not this step's, so the observer starts afresh.
    pub fn update(
        &mut self,
        imu: &ImuSample,
        expected: &[Wrench; LAGS],
        reaction: f64,
        braking: f64,
        airborne: bool,
        skipped: bool,
    ) -> BodyResidual {
        let w = Vector3::from(imu.gyro_rad_s);
        let p = self.inertia.component_mul(&w);
        let h = match self.filter_step(imu, &w, p, airborne, skipped) {
            ControlFlow::Continue(h) => h,
            ControlFlow::Break(r) => return r,
        };
        let thrust = imu
            .accel_m_s2
            .filter(|f| f.iter().all(|v| v.is_finite()))
            .map(|f| self.mass * f[2]);
        let out = self.step_hypotheses(expected, &w, &p, thrust, h);
        let centre = (out[0] + out[1]) * 0.5;
        let sigma = self.uncertainty(&out, reaction, braking, h, thrust.is_some());
        self.last = BodyResidual {
            e: centre - self.bias,
            sigma,
            advanced: true,
            h,
        };
        self.last
    }

    /// The step the filters advance by on `imu` (gyro `w`, body momentum `p`), or the residual
    /// to return now: on the ground or without a valid sample (the observer held at the
    /// body's momentum), on the first sample, on no new sample, and after a gap (afresh).
    fn filter_step(
        &mut self,
        imu: &ImuSample,
        w: &Vector3<f64>,
        p: Vector3<f64>,
        airborne: bool,
        skipped: bool,
    ) -> ControlFlow<BodyResidual, f64> {
        let t_imu = imu.time_s;
        let valid = w.iter().all(|v| v.is_finite()) && t_imu.is_finite();
        if !airborne || !valid {
            let p = if valid { p } else { Vector3::zeros() };
            self.hyp = [Hypothesis {
                momentum: p,
                ..Default::default()
            }; LAGS];
            self.last_imu_s = valid.then_some(t_imu);
            self.last = BodyResidual::default();
            return ControlFlow::Break(self.last);
        }
        let Some(last) = self.last_imu_s else {
            for hy in &mut self.hyp {
                hy.momentum = p;
            }
            self.last_imu_s = Some(t_imu);
            return ControlFlow::Break(self.last);
        };
        let h = t_imu - last;
        if h <= 0.0 {
            let mut r = self.last;
            r.advanced = false;
            r.h = 0.0;
            return ControlFlow::Break(r);
        }
        self.last_imu_s = Some(t_imu);
        if h > 0.1 || skipped {
            // A gap of many samples (a frozen IMU, a stalled loop): start afresh.
            self.restart(imu);
            return ControlFlow::Break(self.last);
        }
        ControlFlow::Continue(h)
    }

    /// Steps each motor hypothesis's observer and filters by `h` (gyro `w`, body momentum
    /// `p`, the accelerometers' `m f_z` if measured) and returns their filtered residuals.
    fn step_hypotheses(
        &mut self,
        expected: &[Wrench; LAGS],
        w: &Vector3<f64>,
        p: &Vector3<f64>,
        thrust: Option<f64>,
        h: f64,
    ) -> [Wrench; LAGS] {
        let s = self.scales;
        let euler = w.cross(p);
        let k = s.bandwidth_rad_s;
        let mut out = [Wrench::zeros(); LAGS];
        for (hy, (exp, o)) in self.hyp.iter_mut().zip(expected.iter().zip(&mut out)) {
            // Momentum observer for the torques: its output moves as a first-order filter of
            // the torque residual with pole K.
            let tau = Vector3::new(exp[1], exp[2], exp[3]);
            let r_old = Vector3::new(hy.filter.first[1], hy.filter.first[2], hy.filter.first[3]);
            hy.momentum += (tau - euler + r_old) * h;
            let r = (p - hy.momentum) * k;
            // The thrust's first-order stage has the same pole.
            let thrust_first = match thrust {
                Some(m_fz) => {
                    hy.filter.first[0] + ((m_fz - exp[0]) - hy.filter.first[0]) * (k * h).min(1.0)
                }
                None => 0.0,
            };
            hy.filter.first = Wrench::new(thrust_first, r.x, r.y, r.z);
            let a = if s.filter_time_constant_s > 0.0 {
                (h / s.filter_time_constant_s).min(1.0)
            } else {
                1.0
            };
            hy.filter.out += (hy.filter.first - hy.filter.out) * a;
            *o = hy.filter.out;
        }
        out
    }

    /// The residual's uncertainty per axis: noise and the hypotheses' spread (`out`), yaw's
    /// reaction torques stepped through the filters by `h`, and no thrust axis without the
    /// accelerometers (`thrust_measured`).
    fn uncertainty(
        &mut self,
        out: &[Wrench; LAGS],
        reaction: f64,
        braking: f64,
        h: f64,
        thrust_measured: bool,
    ) -> Wrench {
        let s = self.scales;
        let k = s.bandwidth_rad_s;
        self.reaction.step(
            &Wrench::new(0.0, 0.0, 0.0, reaction),
            k,
            s.filter_time_constant_s,
            h,
        );
        let spread = (out[0] - out[1]).abs() * 0.5;
        let mut sigma = Wrench::from_fn(|j, _| super::rss(s.sigma[j], spread[j]));
        self.braking.step(
            &Wrench::new(0.0, 0.0, 0.0, braking),
            k,
            s.filter_time_constant_s,
            h,
        );
        sigma[3] = super::rss(
            super::rss(sigma[3], s.reaction_share * self.reaction.out[3].abs()),
            self.braking.out[3].abs(),
        );
        if !thrust_measured {
            sigma[0] = f64::INFINITY;
        }
        sigma
    }

    /// Moves the bias towards the present residual with time constant `tau_s` over `h` s
    /// (called while nothing is suspect).
    pub fn learn_bias(&mut self, h: f64, tau_s: f64) {
        if h <= 0.0 {
            return;
        }
        let a = (h / tau_s).min(1.0);
        let centre = (self.hyp[0].filter.out + self.hyp[1].filter.out) * 0.5;
        self.bias += (centre - self.bias) * a;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every ESC reading at `t` what a healthy motor turning at motor 1's mean modelled speed
    /// reads: that speed, and the airframe's nominal current for it.
    fn healthy_reading(a: &octoftc_hal::Airframe, m: &MotorModels, t: f64) -> [EscSample; MOTORS] {
        let w = m.motors[0].mean_speed();
        [EscSample {
            current_a: a.motor_current_a(w, 1.0),
            speed_rad_s: w,
            time_s: t,
            age_bound_s: 0.0,
        }; MOTORS]
    }

    fn telemetry() -> Telemetry {
        Telemetry::new(TelemetryScales {
            timeout_s: 0.1,
            speed_noise_rad_s: 3.0,
            speed_share: 0.015,
            current_noise_a: 0.05,
            current_share: 0.05,
            min_expected_current_a: 1.0,
            regeneration_hold_s: 0.3,
            current_lag_s: 0.311,
            gain_time_constant_s: 3.0,
            unloaded_cusum: 8.0,
            speed_doubt_samples: 4,
        })
    }

    /// Flies the nominal models at a constant command for `steps` loop steps of 4 ms, with ESC
    /// samples every 10 ms from `reading(k, model_speed)` for motor 1 (the others read the
    /// model), and returns motor 1's residuals of each step.
    fn fly_reading(
        steps: usize,
        command: f64,
        reading: impl Fn(usize, f64) -> f64,
    ) -> Vec<MotorResidual> {
        let a = octoftc_hal::Airframe::paper();
        let mut m = MotorModels::new(&a, 0.06, 0.3, 0.311, 0.3);
        let mut tel = telemetry();
        let dt = 0.004;
        let cmd = [command; MOTORS];
        let mut esc = [EscSample::default(); MOTORS];
        let mut out = Vec::new();
        let mut sample = 0;
        // Kept between steps, as the detector keeps it.
        let mut r = [MotorResidual::default(); MOTORS];
        for k in 0..steps {
            let t = k as f64 * dt;
            m.advance(t, dt, &cmd, &[1.0; MOTORS]);
            if t >= sample as f64 * 0.01 {
                let w = m.motors[0].mean_speed();
                for (i, e) in esc.iter_mut().enumerate() {
                    let speed = if i == 0 { reading(sample, w) } else { w };
                    *e = EscSample {
                        current_a: a.motor_current_a(speed, 1.0),
                        speed_rad_s: speed,
                        time_s: t,
                        age_bound_s: 0.0,
                    };
                }
                sample += 1;
            }
            let ok = [(true, true); MOTORS];
            tel.update(t, dt, &esc, &m, &ok, &[true; MOTORS], &mut r);
            out.push(r[0]);
        }
        out
    }

    #[test]
    fn a_step_that_reads_the_same_sample_again_keeps_its_residuals() {
        // Samples every 10 ms, steps every 4 ms: most steps read the sample of an earlier
        // step. Those keep what that step computed, flagged as no new sample.
        let r = fly_reading(300, 300.0, |k, w| w + if k % 2 == 0 { 1.5 } else { -1.5 });
        let mut kept = 0;
        for k in 100..300 {
            let (prev, now) = (r[k - 1], r[k]);
            if now.sample_s != prev.sample_s || now.sample_s - (k as f64 * 0.004) > -0.008 {
                continue;
            }
            assert!(
                !now.new_sample && now.fresh && now.speed_known,
                "step {k}: {now:?}"
            );
            assert_eq!(
                format!(
                    "{:?}",
                    MotorResidual {
                        new_sample: false,
                        ..prev
                    }
                ),
                format!("{now:?}")
            );
            kept += 1;
        }
        // A sample is re-read from a kept buffer once it is over two steps old: a fifth of the steps.
        assert!(kept >= 30, "only {kept} steps re-read a sample");
    }

    #[test]
    fn residuals_handed_a_buffer_of_other_values_are_computed_afresh() {
        // A caller that does not keep the last step's residuals still gets them all: a
        // buffer of defaults is not mistaken for the kept sample's.
        let a = octoftc_hal::Airframe::paper();
        let mut m = MotorModels::new(&a, 0.06, 0.3, 0.311, 0.3);
        let mut tel = telemetry();
        let dt = 0.004;
        let ok = [(true, true); MOTORS];
        let mut esc = [EscSample::default(); MOTORS];
        for k in 0..300 {
            let t = k as f64 * dt;
            m.advance(t, dt, &[300.0; MOTORS], &[1.0; MOTORS]);
            if k % 5 == 0 {
                esc = healthy_reading(&a, &m, t);
            }
            let mut r = [MotorResidual::default(); MOTORS];
            tel.update(t, dt, &esc, &m, &ok, &[true; MOTORS], &mut r);
            if k >= 100 {
                let r = r[0];
                assert!(
                    r.fresh && r.speed_known && r.current_known,
                    "step {k}: {r:?}"
                );
                assert_eq!(r.sample_s, esc[0].time_s);
                assert!(
                    r.z_slow.abs() < 3.0 && r.current_residual_a.is_finite(),
                    "{r:?}"
                );
            }
        }
    }

    #[test]
    fn a_speed_reading_stuck_at_a_running_speed_stops_being_speed_evidence() {
        // A hover-like command (the paper's rotors hover near 290 rad/s, 408 at most); the
        // reading follows the model for 1 s (with a +-1.5 rad/s quantum of noise, as eRPM
        // telemetry moves), then repeats 200 rad/s: a stuck sensor.
        let r = fly_reading(600, 300.0, |k, w| {
            if k < 100 {
                w + if k % 2 == 0 { 1.5 } else { -1.5 }
            } else {
                200.0
            }
        });
        // Before: judged, and not slow.
        assert!(r[240].speed_known && r[240].z_slow < 3.0, "{:?}", r[240]);
        // Just after it sticks (two repeats) the reading is judged, and far too slow (the evidence that makes the motor a candidate).
        let at = |repeats: u32| r[250..].iter().find(|x| x.speed_flat == repeats).unwrap();
        let soon = at(2);
        assert!(soon.speed_known && soon.z_slow > 10.0, "{soon:?}");
        // After four repeats it is doubted, no speed evidence; after twenty, a flat line.
        let doubted = at(4);
        assert!(!doubted.speed_known && doubted.z_slow == 0.0 && doubted.speed_share.is_nan());
        let late = r[599];
        assert!(late.speed_flat >= 20, "{late:?}");
        assert!(!late.speed_known && late.z_slow == 0.0 && late.speed_share.is_nan());
    }

    #[test]
    fn a_reading_is_recovering_for_one_sensor_time_constant_after_the_model_regenerates() {
        // Hover at 300 rad/s, a 40 ms drop of the command to 100 rad/s at 1 s (the modelled
        // rotor brakes: its shaft torque, so its current, turns negative), then 300 again.
        // The reading follows the model. The model brakes only during the drop and the first
        // steps after it, so a reading recovers before 1 s, during the sensor's 0.311 s
        // after the drop, and is no longer recovering once that has passed.
        let a = octoftc_hal::Airframe::paper();
        let mut m = MotorModels::new(&a, 0.06, 0.3, 0.311, 0.3);
        let mut tel = Telemetry::new(TelemetryScales {
            regeneration_hold_s: 0.012,
            ..telemetry().scales
        });
        let dt = 0.004;
        let mut esc = [EscSample::default(); MOTORS];
        let mut sample = 0;
        let mut regenerated = false;
        for k in 0..500 {
            let t = k as f64 * dt;
            let c = if (1.0..1.04).contains(&t) {
                100.0
            } else {
                300.0
            };
            m.advance(t, dt, &[c; MOTORS], &[1.0; MOTORS]);
            let new = t >= sample as f64 * 0.01;
            if new {
                esc = healthy_reading(&a, &m, t);
                sample += 1;
            }
            let mut r = [MotorResidual::default(); MOTORS];
            tel.update(
                t,
                dt,
                &esc,
                &m,
                &[(true, true); MOTORS],
                &[false; MOTORS],
                &mut r,
            );
            if !new {
                continue;
            }
            let r = r[0];
            regenerated |= r.regenerating;
            if t < 1.0 {
                assert!(!r.regenerating && !r.recovering, "t {t}: {r:?}");
            } else if (1.05..1.3).contains(&t) {
                assert!(r.recovering, "t {t}: {r:?}");
            } else if t >= 1.5 {
                assert!(!r.recovering, "t {t}: {r:?}");
            }
        }
        assert!(regenerated, "the drop must make the model regenerate");
    }

    #[test]
    fn a_stopped_rotor_reading_zero_again_and_again_stays_speed_evidence() {
        // The rotor stops at 1 s while commanded to hover: its reading of 0 repeats, which is
        // what a stopped rotor reads, and stays evidence that it is slow.
        let r = fly_reading(
            600,
            550.0,
            |k, w| if k < 100 { w + (k % 2) as f64 } else { 0.0 },
        );
        let late = r[599];
        assert!(late.speed_flat >= 20, "{late:?}");
        assert!(late.speed_known && late.z_slow > 10.0, "{late:?}");
    }

    #[test]
    fn the_response_filter_settles_on_a_constant_input() {
        let mut f = ResponseFilter::default();
        let u = Wrench::new(1.0, -2.0, 0.5, 0.1);
        for _ in 0..2000 {
            f.step(&u, 25.0, 0.02, 0.002);
        }
        assert!((f.out - u).norm() < 1e-9, "{:?}", f.out);
    }

    #[test]
    fn a_thrust_deficit_shows_in_the_thrust_axis_only() {
        // Hovering level and still; the motors are modelled to give 2 N more than the
        // accelerometer shows: the thrust residual settles on -2 N, the torques stay 0.
        let scales = BodyScales {
            bandwidth_rad_s: 25.0,
            filter_time_constant_s: 0.02,
            bias_time_constant_s: 2.0,
            sigma: [0.1, 0.03, 0.03, 0.006],
            reaction_share: 0.5,
        };
        let mut b = BodyObserver::new(scales, [0.042, 0.042, 0.075], 1.6);
        let weight = 1.6 * 9.81;
        let expected = [Wrench::new(weight + 2.0, 0.0, 0.0, 0.0); LAGS];
        let mut r = BodyResidual::default();
        for k in 0..1000 {
            let imu = ImuSample {
                time_s: k as f64 * 0.004,
                accel_m_s2: Some([0.0, 0.0, 9.81]),
                ..Default::default()
            };
            r = b.update(&imu, &expected, 0.0, 0.0, true, false);
        }
        assert!((r.e[0] + 2.0).abs() < 1e-6, "{:?}", r.e);
        assert!(r.e.fixed_rows::<3>(1).norm() < 1e-9);
        // Without an accelerometer (the next sample has none) the thrust axis is not
        // measured.
        let imu = ImuSample {
            time_s: 1000.0 * 0.004,
            ..Default::default()
        };
        let r = b.update(&imu, &expected, 0.0, 0.0, true, false);
        assert!(r.sigma[0].is_infinite());
    }

    #[test]
    fn a_missing_roll_torque_shows_through_the_momentum_observer() {
        // The body does not roll although the model expects +0.3 N m: the residual is the
        // -0.3 N m the body misses.
        let scales = BodyScales {
            bandwidth_rad_s: 25.0,
            filter_time_constant_s: 0.02,
            bias_time_constant_s: 2.0,
            sigma: [0.1, 0.03, 0.03, 0.006],
            reaction_share: 0.5,
        };
        let mut b = BodyObserver::new(scales, [0.042, 0.042, 0.075], 1.6);
        let expected = [Wrench::new(0.0, 0.3, 0.0, 0.0); LAGS];
        let mut r = BodyResidual::default();
        for k in 0..1000 {
            let imu = ImuSample {
                time_s: k as f64 * 0.004,
                accel_m_s2: Some([0.0, 0.0, 0.0]),
                ..Default::default()
            };
            r = b.update(&imu, &expected, 0.0, 0.0, true, false);
        }
        assert!((r.e[1] + 0.3).abs() < 1e-6, "{:?}", r.e);
    }
}
