//! Sensor models: motion capture, IMU (AHRS) and ESC telemetry.
//!
//! Each sensor samples the truth at its own rate, on physics steps, adds white noise from its own
//! random stream, and keeps its samples in a small fixed ring buffer: a read at time t returns the
//! newest sample taken at or before t - latency. Noise is drawn at sampling time, one draw per
//! sample slot whatever the sensor's fault state, so reading a sensor (often, rarely, or never)
//! changes nothing, and a fault does not shift the noise of later samples.

use nalgebra::Vector3;
use octoftc_hal::{EscSample, ImuSample, PositionSample, MOTORS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::config::{EscConfig, ImuConfig, MocapConfig};
use crate::simulator::TruthState;

/// Random stream numbers: each consumer of randomness has its own stream of the seed's key.
pub(crate) const STREAM_MOCAP: u64 = 0;
pub(crate) const STREAM_IMU: u64 = 1;
pub(crate) const STREAM_ESC: u64 = 2;
pub(crate) const STREAM_WIND: u64 = 3;
/// The plant draw, the AHRS drift, the gyro's vibration noise and the ESC frame dropouts.
pub(crate) const STREAM_PLANT: u64 = 4;
pub(crate) const STREAM_AHRS_DRIFT: u64 = 5;
pub(crate) const STREAM_VIBRATION: u64 = 6;
pub(crate) const STREAM_ESC_DROPOUT: u64 = 7;
/// The accelerometer's white noise and its vibration noise (added after the others, so that
/// no earlier stream moved).
pub(crate) const STREAM_ACCEL: u64 = 8;
pub(crate) const STREAM_ACCEL_VIBRATION: u64 = 9;

/// The random generator of consumer `stream` for `seed`.
pub(crate) fn stream_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

fn normal(rng: &mut ChaCha8Rng, std: f64) -> f64 {
    if std > 0.0 {
        std * rng.sample::<f64, _>(StandardNormal)
    } else {
        0.0
    }
}

// The one angle wrap, to (-pi, pi] (the frames module's).
pub(crate) use octoftc_hal::frames::wrap_pi;

/// Decides on which physics steps a sensor of `rate_hz` samples: step n takes sample k when
/// `n / physics_rate >= k / rate` (integer step counts, so no drift).
#[derive(Debug, Clone)]
struct SampleClock {
    rate_hz: f64,
    physics_rate_hz: f64,
    next: u64,
    /// The first step that takes sample `next`: [`SampleClock::takes`] holds from it on (it
    /// is monotone in the step), so it is solved once a sample, not tested every step.
    next_step: u64,
}

impl SampleClock {
    fn new(rate_hz: f64, physics_rate_hz: f64) -> Self {
        let mut c = SampleClock {
            rate_hz,
            physics_rate_hz,
            next: 0,
            next_step: 0,
        };
        c.next_step = c.first_step();
        c
    }

    fn due(&mut self, step: u64) -> bool {
        let due = self.is_due(step);
        if due {
            self.next += 1;
            self.next_step = self.first_step();
        }
        due
    }

    /// Whether step `step` takes the next sample (without taking it).
    fn is_due(&self, step: u64) -> bool {
        step >= self.next_step
    }

    /// The rule: step `step` takes sample `next`.
    fn takes(&self, step: u64) -> bool {
        let lhs = step as f64 * self.rate_hz;
        let rhs = self.next as f64 * self.physics_rate_hz;
        lhs >= rhs - 1e-9 * rhs.max(1.0)
    }

    /// The first step that takes sample `next`, searched from its estimate both ways.
    fn first_step(&self) -> u64 {
        let estimate = self.next as f64 * self.physics_rate_hz / self.rate_hz;
        if !estimate.is_finite() {
            return u64::MAX;
        }
        // The cast truncates, which for a finite estimate is the floor's cast (a negative one
        // saturates to 0 either way), without the call into libm.
        let mut n = estimate as u64;
        while n > 0 && self.takes(n - 1) {
            n -= 1;
        }
        while !self.takes(n) {
            n += 1;
        }
        n
    }
}

/// Fixed-capacity ring of (step taken, sample), newest last, with the sensor's latency.
#[derive(Debug, Clone)]
struct Delayed<T: Copy> {
    buf: Vec<(u64, T)>,
    head: usize,
    len: usize,
    /// Latency in physics steps, less a small tolerance.
    latency_steps: f64,
}

impl<T: Copy + Default> Delayed<T> {
    fn new(latency_s: f64, rate_hz: f64, physics_rate_hz: f64) -> Self {
        // Samples younger than the latency, plus the one to return, plus slack for jitter.
        let cap = (latency_s * rate_hz).ceil() as usize + 3;
        Delayed {
            buf: vec![(0, T::default()); cap],
            head: 0,
            len: 0,
            latency_steps: latency_s * physics_rate_hz - 1e-6,
        }
    }

    fn push(&mut self, step: u64, v: T) {
        let cap = self.buf.len();
        let at = (self.head + self.len) % cap;
        self.buf[at] = (step, v);
        if self.len < cap {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % cap;
        }
    }

    /// Newest sample at least the latency old at `now_step` (only that one copied out).
    fn newest(&self, now_step: u64) -> Option<T> {
        let cap = self.buf.len();
        (0..self.len).rev().find_map(|k| {
            let (s, v) = &self.buf[(self.head + k) % cap];
            ((now_step - s) as f64 >= self.latency_steps).then_some(*v)
        })
    }
}

/// Motion capture: position and heading, earth frame.
#[derive(Debug, Clone)]
pub(crate) struct Mocap {
    clock: SampleClock,
    buf: Delayed<PositionSample>,
    rng: ChaCha8Rng,
    position_std: f64,
    yaw_std: f64,
    pub(crate) bias: Vector3<f64>,
    /// No new fix is taken before this time, s.
    pub(crate) dropout_until_s: f64,
}

impl Mocap {
    pub(crate) fn new(c: &MocapConfig, physics_rate_hz: f64, rng: ChaCha8Rng) -> Self {
        Mocap {
            clock: SampleClock::new(c.rate_hz, physics_rate_hz),
            buf: Delayed::new(c.latency_s, c.rate_hz, physics_rate_hz),
            rng,
            position_std: c.position_noise_std_m,
            yaw_std: c.yaw_noise_std_deg.to_radians(),
            bias: Vector3::zeros(),
            dropout_until_s: f64::NEG_INFINITY,
        }
    }

    /// Whether step `step` takes a sample (which reads the truth's attitude).
    pub(crate) fn due(&self, step: u64) -> bool {
        self.clock.is_due(step)
    }

    pub(crate) fn sample(&mut self, step: u64, time_s: f64, truth: &TruthState) {
        if !self.clock.due(step) {
            return;
        }
        let mut p = [0.0; 3];
        for (k, pk) in p.iter_mut().enumerate() {
            *pk = truth.position_m[k] + self.bias[k] + normal(&mut self.rng, self.position_std);
        }
        let yaw = wrap_pi(truth.attitude_rad[2] + normal(&mut self.rng, self.yaw_std));
        if time_s < self.dropout_until_s {
            return;
        }
        self.buf.push(
            step,
            PositionSample {
                time_s,
                position_m: p,
                yaw_rad: yaw,
            },
        );
    }

    pub(crate) fn read(&self, now_step: u64) -> Option<PositionSample> {
        self.buf.newest(now_step)
    }
}

/// AHRS: body rates and attitude.
#[derive(Debug, Clone)]
pub(crate) struct ImuSensor {
    clock: SampleClock,
    buf: Delayed<ImuSample>,
    rng: ChaCha8Rng,
    gyro_std: f64,
    attitude_std: f64,
    pub(crate) gyro_bias: Vector3<f64>,
    /// White noise of the accelerometers, m/s^2, on its own stream, and their bias, m/s^2.
    accel_std: f64,
    accel_rng: ChaCha8Rng,
    accel_bias: Vector3<f64>,
    /// Values are frozen before this time, s.
    pub(crate) stuck_until_s: f64,
    /// No new sample is taken before this time, s.
    pub(crate) dropout_until_s: f64,
    last: Option<ImuSample>,
    /// Imperfections of the plant's AHRS (none by default).
    pub(crate) imperfect: Option<ImuImperfections>,
}

/// The plant's AHRS imperfections: static biases, a Gauss-Markov attitude drift and vibration
/// noise on the gyro, each random input on its own stream.
#[derive(Debug, Clone)]
pub(crate) struct ImuImperfections {
    pub(crate) attitude_bias: Vector3<f64>,
    pub(crate) gyro_bias: Vector3<f64>,
    drift: Vector3<f64>,
    drift_std: f64,
    drift_decay: f64,
    drift_drive: f64,
    drift_rng: ChaCha8Rng,
    vibration_std: f64,
    vibration_rng: ChaCha8Rng,
    accel_vibration_std: f64,
    accel_vibration_rng: ChaCha8Rng,
}

impl ImuImperfections {
    /// `drift_std` rad, `drift_tau_s` s, at the AHRS output rate `rate_hz`; the drift starts
    /// drawn from its stationary distribution.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        attitude_bias: Vector3<f64>,
        gyro_bias: Vector3<f64>,
        drift_std: f64,
        drift_tau_s: f64,
        rate_hz: f64,
        vibration_std: f64,
        accel_vibration_std: f64,
        mut drift_rng: ChaCha8Rng,
        vibration_rng: ChaCha8Rng,
        accel_vibration_rng: ChaCha8Rng,
    ) -> Self {
        let decay = (-1.0 / (rate_hz * drift_tau_s)).exp();
        let mut drift = Vector3::zeros();
        for k in 0..3 {
            drift[k] = normal(&mut drift_rng, drift_std);
        }
        ImuImperfections {
            attitude_bias,
            gyro_bias,
            drift,
            drift_std,
            drift_decay: decay,
            drift_drive: drift_std * (1.0 - decay * decay).sqrt(),
            drift_rng,
            vibration_std,
            vibration_rng,
            accel_vibration_std,
            accel_vibration_rng,
        }
    }
}

impl ImuSensor {
    pub(crate) fn new(c: &ImuConfig, physics_rate_hz: f64, rng: ChaCha8Rng) -> Self {
        ImuSensor {
            clock: SampleClock::new(c.rate_hz, physics_rate_hz),
            buf: Delayed::new(c.latency_s, c.rate_hz, physics_rate_hz),
            rng,
            gyro_std: c.gyro_noise_std_rad_s,
            attitude_std: c.attitude_noise_std_deg.to_radians(),
            gyro_bias: Vector3::zeros(),
            accel_std: c.accel_noise_std_m_s2,
            accel_rng: ChaCha8Rng::seed_from_u64(0),
            accel_bias: Vector3::zeros(),
            stuck_until_s: f64::NEG_INFINITY,
            dropout_until_s: f64::NEG_INFINITY,
            last: None,
            imperfect: None,
        }
    }

    /// The accelerometers' bias, m/s^2, and the stream of their white noise.
    pub(crate) fn set_accelerometer(&mut self, bias: Vector3<f64>, rng: ChaCha8Rng) {
        self.accel_bias = bias;
        self.accel_rng = rng;
    }

    /// Whether step `step` takes a sample (which reads the truth's attitude).
    pub(crate) fn due(&self, step: u64) -> bool {
        self.clock.is_due(step)
    }

    pub(crate) fn sample(&mut self, step: u64, time_s: f64, truth: &TruthState) {
        if !self.clock.due(step) {
            return;
        }
        let mut s = ImuSample {
            time_s,
            ..ImuSample::default()
        };
        for k in 0..3 {
            s.gyro_rad_s[k] = truth.body_rates_rad_s[k]
                + self.gyro_bias[k]
                + normal(&mut self.rng, self.gyro_std);
        }
        for k in 0..3 {
            s.attitude_rad[k] = truth.attitude_rad[k] + normal(&mut self.rng, self.attitude_std);
        }
        let mut accel = [0.0; 3];
        for (k, a) in accel.iter_mut().enumerate() {
            *a = truth.specific_force_m_s2[k]
                + self.accel_bias[k]
                + normal(&mut self.accel_rng, self.accel_std);
        }
        if let Some(m) = &mut self.imperfect {
            for a in &mut accel {
                *a += normal(&mut m.accel_vibration_rng, m.accel_vibration_std);
            }
        }
        s.accel_m_s2 = Some(accel);
        if let Some(m) = &mut self.imperfect {
            for k in 0..3 {
                if m.drift_std > 0.0 {
                    m.drift[k] =
                        m.drift_decay * m.drift[k] + normal(&mut m.drift_rng, m.drift_drive);
                }
                s.attitude_rad[k] += m.attitude_bias[k] + m.drift[k];
                s.gyro_rad_s[k] += m.gyro_bias[k] + normal(&mut m.vibration_rng, m.vibration_std);
            }
        }
        s.attitude_rad[2] = wrap_pi(s.attitude_rad[2]);
        if time_s < self.stuck_until_s {
            if let Some(last) = self.last {
                s = ImuSample { time_s, ..last };
            }
        }
        if time_s < self.dropout_until_s {
            return;
        }
        self.last = Some(s);
        self.buf.push(step, s);
    }

    pub(crate) fn read(&self, now_step: u64) -> Option<ImuSample> {
        self.buf.newest(now_step)
    }
}

/// Per-motor current sensors (first-order response) and speed telemetry, with the telemetry
/// faults of the injector.
#[derive(Debug, Clone)]
pub(crate) struct EscSensor {
    clock: SampleClock,
    buf: Delayed<[EscSample; MOTORS]>,
    rng: ChaCha8Rng,
    current_std: f64,
    speed_std: f64,
    /// 1 - exp(-dt / tau) of each motor's sensor: exact discretisation of its first-order
    /// response.
    gain: [f64; MOTORS],
    /// Noise-free output of each current sensor's response, A.
    pub(crate) filtered_a: [f64; MOTORS],
    /// Current sensors that read 0.
    pub(crate) zeroed: [bool; MOTORS],
    /// Current sensors that repeat their last reading.
    pub(crate) current_stuck: [bool; MOTORS],
    /// Speed telemetry that repeats its last reading.
    pub(crate) rpm_stuck: [bool; MOTORS],
    /// ESCs that send nothing: reads keep their last sample with its old time stamp.
    pub(crate) lost: [bool; MOTORS],
    /// The last sample of each motor that was sent.
    last: [EscSample; MOTORS],
    /// Whether `last` holds a real sample yet.
    have_last: bool,
    /// Imperfections of the plant's ESC telemetry (none by default).
    pub(crate) imperfect: Option<EscImperfections>,
}

/// The plant's ESC telemetry imperfections: current-sensor gain and offset, quantisation of
/// current and speed, and lost frames (own random stream).
#[derive(Debug, Clone)]
pub(crate) struct EscImperfections {
    pub(crate) gain: [f64; MOTORS],
    pub(crate) offset_a: [f64; MOTORS],
    pub(crate) current_quantum_a: f64,
    pub(crate) speed_quantum_rad_s: f64,
    pub(crate) dropout_probability: f64,
    pub(crate) dropout_rng: ChaCha8Rng,
}

fn quantise(v: f64, q: f64) -> f64 {
    if q > 0.0 {
        round(v / q) * q
    } else {
        v
    }
}

/// `x.round()` (half away from zero) without the call into libm for the counts a reading is
/// quantised to (the baseline x86-64 target has no rounding instruction): the truncation and
/// the exact remainder decide.
fn round(x: f64) -> f64 {
    if x.is_nan() || x.abs() >= 1e15 {
        return x.round();
    }
    let t = x as i64 as f64;
    let r = if x - t >= 0.5 {
        t + 1.0
    } else if x - t <= -0.5 {
        t - 1.0
    } else {
        t
    };
    // The sign of a zero as libm gives it (-0.4 rounds to -0).
    if r == 0.0 {
        0.0f64.copysign(x)
    } else {
        r
    }
}

impl EscSensor {
    /// `lag_scale`: each current sensor's time constant over `c.current_time_constant_s`.
    pub(crate) fn new(
        c: &EscConfig,
        lag_scale: &[f64; MOTORS],
        physics_rate_hz: f64,
        rng: ChaCha8Rng,
    ) -> Self {
        EscSensor {
            clock: SampleClock::new(c.rate_hz, physics_rate_hz),
            buf: Delayed::new(c.latency_s, c.rate_hz, physics_rate_hz),
            rng,
            current_std: c.current_noise_std_a,
            speed_std: c.speed_noise_std_rad_s,
            gain: std::array::from_fn(|i| {
                1.0 - (-1.0 / (physics_rate_hz * c.current_time_constant_s * lag_scale[i])).exp()
            }),
            filtered_a: [0.0; MOTORS],
            zeroed: [false; MOTORS],
            current_stuck: [false; MOTORS],
            rpm_stuck: [false; MOTORS],
            lost: [false; MOTORS],
            last: [EscSample::default(); MOTORS],
            have_last: false,
            imperfect: None,
        }
    }

    /// Clears every telemetry fault of motor `i` (0-based).
    pub(crate) fn restore(&mut self, i: usize) {
        self.zeroed[i] = false;
        self.current_stuck[i] = false;
        self.rpm_stuck[i] = false;
        self.lost[i] = false;
    }

    /// Advances the current sensors' response by one physics step towards the true currents.
    pub(crate) fn filter(&mut self, true_current_a: &[f64; MOTORS]) {
        for ((m, i), g) in self
            .filtered_a
            .iter_mut()
            .zip(true_current_a)
            .zip(&self.gain)
        {
            *m += g * (i - *m);
        }
    }

    pub(crate) fn sample(&mut self, step: u64, truth: &TruthState) {
        if !self.clock.due(step) {
            return;
        }
        let mut s = [EscSample::default(); MOTORS];
        for (i, si) in s.iter_mut().enumerate() {
            // Noise is drawn whatever the fault state, so faults do not shift later samples.
            let mut current = self.filtered_a[i] + normal(&mut self.rng, self.current_std);
            let mut speed = truth.motor_speed_rad_s[i] + normal(&mut self.rng, self.speed_std);
            let mut dropped = false;
            if let Some(m) = &mut self.imperfect {
                current = quantise(m.gain[i] * current + m.offset_a[i], m.current_quantum_a);
                speed = quantise(speed, m.speed_quantum_rad_s);
                if m.dropout_probability > 0.0 {
                    dropped = m.dropout_rng.gen::<f64>() < m.dropout_probability;
                }
            }
            if (self.lost[i] || dropped) && self.have_last {
                *si = self.last[i];
                continue;
            }
            // The ESC reports an unsigned current (KISS / BLHeli_32 telemetry: an unsigned
            // count of 10 mA), so a regenerating (actively decelerating) motor reads 0.
            si.current_a = if self.zeroed[i] {
                0.0
            } else if self.current_stuck[i] && self.have_last {
                self.last[i].current_a
            } else {
                current.max(0.0)
            };
            si.speed_rad_s = if self.rpm_stuck[i] && self.have_last {
                self.last[i].speed_rad_s
            } else {
                speed.max(0.0)
            };
            si.time_s = truth.time_s;
        }
        self.last = s;
        self.have_last = true;
        self.buf.push(step, s);
    }

    pub(crate) fn read(&self, now_step: u64) -> Option<[EscSample; MOTORS]> {
        self.buf.newest(now_step)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_clock_hits_every_tenth_step_at_100_hz_of_1000() {
        let mut c = SampleClock::new(100.0, 1000.0);
        let steps: Vec<u64> = (0..50).filter(|&n| c.due(n)).collect();
        assert_eq!(steps, [0, 10, 20, 30, 40]);
        let mut c = SampleClock::new(300.0, 1000.0);
        let n = (0..10_000).filter(|&n| c.due(n)).count();
        assert_eq!(n, 3000);
    }

    #[test]
    fn the_quantiser_rounds_as_libm() {
        let xs = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            0.499_999_999_999_999_9,
            1.5,
            -2.5,
            2.5,
            -0.4,
            1e14 + 0.5,
        ];
        for x in xs
            .into_iter()
            .chain((-5000..5000).map(|k| k as f64 * 0.0731))
        {
            assert_eq!(round(x).to_bits(), x.round().to_bits(), "{x}");
        }
        assert!(round(f64::NAN).is_nan());
        assert_eq!(round(f64::NEG_INFINITY), f64::NEG_INFINITY);
    }

    #[test]
    fn the_truncating_cast_is_the_floors_cast() {
        let edges = [
            0.0, -0.0, 0.5, 1.0, -0.5, -1.0, -1.5, 1e15, 1.8e19, 1.9e19, 1e300,
        ];
        let near = edges
            .iter()
            .flat_map(|&e: &f64| [e, e.next_up(), e.next_down()]);
        let grid = (-5000..200_000).map(|k| k as f64 * 0.3137);
        for x in near.chain(grid) {
            assert_eq!(x as u64, x.floor() as u64, "{x}");
        }
    }

    #[test]
    fn sample_clock_takes_the_steps_its_rule_gives() {
        for (rate, physics) in [
            (500.0, 1000.0),
            (333.3, 1000.0),
            (7.0, 1000.0),
            (250.0, 250.0),
        ] {
            let mut c = SampleClock::new(rate, physics);
            let mut next = 0u64;
            for n in 0..20_000u64 {
                let rhs = next as f64 * physics;
                let rule = n as f64 * rate >= rhs - 1e-9 * rhs.max(1.0);
                assert_eq!(c.due(n), rule, "rate {rate} of {physics}, step {n}");
                next += u64::from(rule);
            }
        }
    }

    #[test]
    fn delayed_returns_the_newest_sample_old_enough() {
        let mut d: Delayed<u64> = Delayed::new(0.010, 100.0, 1000.0);
        for step in (0..100).step_by(10) {
            d.push(step, step);
        }
        assert_eq!(d.newest(95), Some(80));
        assert_eq!(d.newest(100), Some(90));
        let e: Delayed<u64> = Delayed::new(0.010, 100.0, 1000.0);
        assert_eq!(e.newest(5), None);
    }

    #[test]
    fn wrap_pi_stays_in_range() {
        use std::f64::consts::PI;
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-0.5) + 0.5).abs() < 1e-15);
        assert!((wrap_pi(2.0 * PI + 0.1) - 0.1).abs() < 1e-12);
    }
}
