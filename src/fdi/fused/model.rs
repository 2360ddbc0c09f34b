//! The nominal motor model the residuals compare with: what each motor should be doing for the
//! commands it was sent, from the airframe the controller has (never from the plant).
//!
//! A motor's real speed-loop lag and torque limit are not known exactly (motors, propellers
//! and ESCs differ), so the model runs two hypotheses side by side: **fast** (the nominal
//! time constant, a torque limit `1 + margin` times the nominal) and **slow**
//! (`fdi.slow_motor_time_constant_s`, `1 - margin` times the limit). A healthy motor turns
//! between the two; a residual counts only outside that band. The ESC's current limit bounds
//! the shaft torque `I_r w' + Kt w^2`, so a large command step is followed at a bounded
//! acceleration (as in the plant, with the plant's own constants).
//!
//! A third model, the **bell**, is what the motor would turn at had it lost its propeller: the
//! speed loop then turns the bell alone, a seventh of the rotor's inertia, and follows its
//! command within a few milliseconds (the nominal lag scaled by the inertia ratio). A rotor
//! measured off the band but on the bell's speed has lost its load.
//!
//! The expected measured current is the modelled shaft torque's current `I0 + Q / Km` through
//! the current sensor's first-order lag, under four combinations of the two motor hypotheses
//! and a sensor lag `1 -+ fdi.current_lag_margin` times the nominal: the band a healthy
//! motor's (unsigned) reading falls in.

use std::ops::Range;

use octoftc_hal::{Airframe, MOTORS};

/// Motor hypotheses: 0 fast, 1 slow.
pub const LAGS: usize = 2;

/// Steps of modelled speed kept to compare a telemetry sample with the model at the time the
/// sample was taken: 32 steps of the 250 Hz loop (128 ms) outlast the telemetry timeout.
pub const HISTORY: usize = 32;
// The history's regeneration flags are the bits of a `u32`.
const _: () = assert!(HISTORY <= u32::BITS as usize);

/// Sensor-model combinations: (motor hypothesis, sensor lag factor index).
const CURRENT_MODELS: [(usize, usize); 4] = [(0, 0), (0, 1), (1, 0), (1, 1)];

/// One motor's modelled state. Laid out as written (`repr(C)`): what every step reads and
/// writes first, then the history, of which a step touches a few entries.
#[derive(Debug, Clone, Copy)]
#[repr(C)]
pub struct MotorState {
    /// Modelled speed under each hypothesis, rad/s.
    pub speed: [f64; LAGS],
    /// Modelled acceleration over the last step under each hypothesis, rad/s^2.
    pub accel: [f64; LAGS],
    /// Speed of the bell alone (the propeller lost), rad/s.
    pub bell: f64,
    /// Sensor-filtered modelled current (signed) of each combination of `CURRENT_MODELS`, A.
    current: [f64; 4],
    next: usize,
    drag_current: f64,
    /// Bit `k`: the entry in slot `k` of the history regenerated (a bit here keeps an entry
    /// at six numbers: four entries in three cache lines).
    regenerating: u32,
    /// Recent steps, a ring.
    history: [Entry; HISTORY],
}

/// What the model was at one step.
#[derive(Debug, Clone, Copy)]
struct Entry {
    t: f64,
    /// Slower and faster modelled speed, rad/s.
    w_lo: f64,
    w_hi: f64,
    /// The band of the unsigned measured current, A.
    i_lo: f64,
    i_hi: f64,
    /// The bell's speed, rad/s.
    bell: f64,
}

const EMPTY: Entry = Entry {
    t: f64::NEG_INFINITY,
    w_lo: 0.0,
    w_hi: 0.0,
    i_lo: 0.0,
    i_hi: 0.0,
    bell: 0.0,
};

impl Default for MotorState {
    fn default() -> Self {
        Self {
            speed: [0.0; LAGS],
            accel: [0.0; LAGS],
            bell: 0.0,
            current: [0.0; 4],
            history: [EMPTY; HISTORY],
            next: 0,
            drag_current: 0.0,
            regenerating: 0,
        }
    }
}

impl MotorState {
    /// The history entries within `margin` of `time_s`. Written once per control step, so only
    /// the slots around `(latest - time_s) / dt` steps back are looked at.
    fn near(&self, time_s: f64, margin: f64, dt: f64) -> impl Iterator<Item = &Entry> {
        self.near_slots(time_s, margin, dt)
            .map(|k| &self.history[k])
    }

    /// The history slots of [`MotorState::near`]'s entries.
    fn near_slots(&self, time_s: f64, margin: f64, dt: f64) -> impl Iterator<Item = usize> + '_ {
        self.window(time_s, margin, dt)
            .map(move |back| self.slot(back))
            .filter(move |&k| (self.history[k].t - time_s).abs() <= margin)
    }

    /// The steps back from the latest entry that [`MotorState::near`] looks at.
    fn window(&self, time_s: f64, margin: f64, dt: f64) -> Range<usize> {
        let t_latest = self.back(0).t;
        if !(time_s.is_finite() && t_latest.is_finite() && dt > 0.0) {
            return 1..1;
        }
        // Step counts past 1e15 lie outside the history either way; within, the bounds are
        // exact in integers.
        let steps = |x: f64| x.clamp(-1e15, 1e15);
        let lo = floor_int(steps((t_latest - time_s - margin) / dt)) - 2;
        let hi = 2 - floor_int(-steps((t_latest - time_s + margin) / dt));
        let from = lo.max(0) as usize;
        let to = hi.min(HISTORY as i64 - 1);
        let to = if to >= 0 { to as usize + 1 } else { 0 };
        from..to.max(from)
    }

    /// The entry `back` steps before the latest.
    fn back(&self, back: usize) -> &Entry {
        &self.history[self.slot(back)]
    }

    /// The slot of the entry `back` steps before the latest.
    fn slot(&self, back: usize) -> usize {
        (self.next + 2 * HISTORY - 1 - back) % HISTORY
    }

    /// Slowest and fastest modelled speed within one step of `time_s` (a telemetry sample's
    /// time), rad/s; the latest model if the history does not reach back that far.
    pub fn speed_band_at(&self, time_s: f64, dt: f64) -> (f64, f64) {
        self.speed_band_within(time_s, 0.0, dt)
    }

    /// The same for a sample taken up to `age_s` before `time_s` (a stamp on receipt): the
    /// band over `time_s - age_s - dt ..= time_s + dt`.
    pub fn speed_band_within(&self, time_s: f64, age_s: f64, dt: f64) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for e in self.near(time_s - 0.5 * age_s, dt + 0.5 * age_s, dt) {
            lo = lo.min(e.w_lo);
            hi = hi.max(e.w_hi);
        }
        if lo <= hi {
            (lo, hi)
        } else {
            let [a, b] = self.speed;
            (a.min(b), a.max(b))
        }
    }

    /// Whether the modelled motor regenerated (under either hypothesis) within `margin` of
    /// `time_s`: an ESC's unsigned current then reads 0, which is no evidence of anything.
    pub fn regenerating_near(&self, time_s: f64, margin: f64, dt: f64) -> bool {
        self.regenerating_within(time_s, 0.0, margin, dt)
    }

    /// The same for a sample taken up to `age_s` before `time_s`.
    pub fn regenerating_within(&self, time_s: f64, age_s: f64, margin: f64, dt: f64) -> bool {
        self.near_slots(time_s - 0.5 * age_s, margin + 0.5 * age_s, dt)
            .any(|k| self.regenerating & (1 << k) != 0)
    }

    /// The band `[lo, hi]` of the current a healthy motor's unsigned telemetry should read
    /// now, A.
    pub fn current_band(&self) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for c in self.current {
            let c = c.max(0.0);
            lo = lo.min(c);
            hi = hi.max(c);
        }
        (lo, hi)
    }

    /// The bell's modelled speed nearest `time_s` (a telemetry sample's time), rad/s.
    pub fn bell_at(&self, time_s: f64, dt: f64) -> f64 {
        let mut best: Option<(f64, f64)> = None;
        for e in self.near(time_s, dt, dt) {
            let d = (e.t - time_s).abs();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, e.bell));
            }
        }
        best.map_or(self.bell, |(_, w)| w)
    }

    /// The same within one step `dt` of `time_s` (a telemetry sample's time), A; the present
    /// band if the history does not reach back that far.
    pub fn current_band_at(&self, time_s: f64, dt: f64) -> (f64, f64) {
        self.current_band_within(time_s, 0.0, dt)
    }

    /// The same for a sample taken up to `age_s` before `time_s`.
    pub fn current_band_within(&self, time_s: f64, age_s: f64, dt: f64) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for e in self.near(time_s - 0.5 * age_s, dt + 0.5 * age_s, dt) {
            lo = lo.min(e.i_lo);
            hi = hi.max(e.i_hi);
        }
        if lo <= hi {
            (lo, hi)
        } else {
            self.current_band()
        }
    }

    /// `speed_band_within` and `current_band_within` at once: both read the same history
    /// entries, so one pass finds them (each with its own fallback, as there).
    pub fn bands_within(&self, time_s: f64, age_s: f64, dt: f64) -> ((f64, f64), (f64, f64)) {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut i_lo, mut i_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for e in self.near(time_s - 0.5 * age_s, dt + 0.5 * age_s, dt) {
            lo = lo.min(e.w_lo);
            hi = hi.max(e.w_hi);
            i_lo = i_lo.min(e.i_lo);
            i_hi = i_hi.max(e.i_hi);
        }
        self.bands_or_present((lo, hi), (i_lo, i_hi))
    }

    /// The bands found in the history, or the present ones where it held no entry (an
    /// empty range, `lo > hi`).
    fn bands_or_present(
        &self,
        (lo, hi): (f64, f64),
        (i_lo, i_hi): (f64, f64),
    ) -> ((f64, f64), (f64, f64)) {
        let speed = if lo <= hi {
            (lo, hi)
        } else {
            let [a, b] = self.speed;
            (a.min(b), a.max(b))
        };
        let current = if i_lo <= i_hi {
            (i_lo, i_hi)
        } else {
            self.current_band()
        };
        (speed, current)
    }

    /// [`MotorState::bands_within`] and [`MotorState::bell_at`] the sample's middle time
    /// (`time_s - age_s / 2`, `age_s >= 0`) in one walk: the bell's window, a step either
    /// side, lies within the bands' (slots and margin), so its entries come in the same
    /// order among theirs; each counts only where its own window holds it.
    pub fn bands_and_bell_within(
        &self,
        time_s: f64,
        age_s: f64,
        dt: f64,
    ) -> ((f64, f64), (f64, f64), f64) {
        let (centre, margin) = (time_s - 0.5 * age_s, dt + 0.5 * age_s);
        let bell_window = self.window(centre, dt, dt);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut i_lo, mut i_hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut bell: Option<(f64, f64)> = None;
        for back in self.window(centre, margin, dt) {
            let e = self.back(back);
            let d = (e.t - centre).abs();
            if d <= margin {
                lo = lo.min(e.w_lo);
                hi = hi.max(e.w_hi);
                i_lo = i_lo.min(e.i_lo);
                i_hi = i_hi.max(e.i_hi);
            }
            if d <= dt && bell_window.contains(&back) && bell.is_none_or(|(bd, _)| d < bd) {
                bell = Some((d, e.bell));
            }
        }
        let (speed, current) = self.bands_or_present((lo, hi), (i_lo, i_hi));
        (speed, current, bell.map_or(self.bell, |(_, w)| w))
    }

    /// Mean of the modelled speed hypotheses, rad/s.
    pub fn mean_speed(&self) -> f64 {
        0.5 * (self.speed[0] + self.speed[1])
    }

    /// The part of the modelled steady current that the propeller's drag draws, `l Kt w^2 /
    /// Km` at the mean modelled speed, A: what a lost propeller's current loses.
    pub fn drag_current_a(&self) -> f64 {
        self.drag_current
    }
}

/// `x.floor()` as an integer for `|x| <= 1e15`, without the call into libm for the step counts
/// `near` rounds (the baseline x86-64 target has no rounding instruction): truncation, one
/// down below a negative.
fn floor_int(x: f64) -> i64 {
    let t = x as i64;
    if t as f64 > x {
        t - 1
    } else {
        t
    }
}

/// The eight motors' nominal models.
#[derive(Debug, Clone)]
pub struct MotorModels {
    pub motors: [MotorState; MOTORS],
    /// Time constant of each hypothesis, s.
    lags: [f64; LAGS],
    /// Factor on the nominal torque range of each hypothesis.
    limit_scale: [f64; LAGS],
    /// Current-sensor time constants, s: short and long.
    sensor_lags: [f64; 2],
    w_max: f64,
    inertia: f64,
    /// Time constant of the bell alone, s.
    bell_lag: f64,
    kt: f64,
    km: f64,
    no_load_a: f64,
    q_max: f64,
    q_min: f64,
    /// Time of the last step, s.
    last_t: f64,
    /// The step's first-order gains, computed once per step length (the same `exp` every
    /// motor and every step would otherwise recompute).
    gains: StepGains,
}

/// `1 - exp(-dt / tau)` of each motor hypothesis and of the bell, for the step length `dt`.
#[derive(Debug, Clone, Copy)]
struct StepGains {
    dt: f64,
    motor: [f64; LAGS],
    bell: f64,
}

impl StepGains {
    fn new(dt: f64, lags: &[f64; LAGS], bell_lag: f64) -> Self {
        Self {
            dt,
            motor: lags.map(|tau| 1.0 - (-dt / tau).exp()),
            bell: 1.0 - (-dt / bell_lag).exp(),
        }
    }
}

impl MotorModels {
    /// The nominal models of `a`; `slow_lag_s` the slow hypothesis' time constant, `margin`
    /// the relative uncertainty of the torque limit, `sensor_lag_s` and `sensor_margin` the
    /// current sensor's nominal time constant and its relative uncertainty.
    pub fn new(
        a: &Airframe,
        slow_lag_s: f64,
        margin: f64,
        sensor_lag_s: f64,
        sensor_margin: f64,
    ) -> Self {
        let km = a.motor_torque_constant_nm_per_a;
        let i0 = a.motor_no_load_current_a;
        let lim = a.esc_current_limit_a;
        let lags = [
            a.motor_time_constant_s,
            slow_lag_s.max(a.motor_time_constant_s),
        ];
        let bell_lag = a.motor_time_constant_s * a.rotor_bell_inertia_kg_m2 / a.rotor_inertia_kg_m2;
        Self {
            motors: [MotorState::default(); MOTORS],
            lags,
            limit_scale: [1.0 + margin, (1.0 - margin).max(0.05)],
            sensor_lags: [
                sensor_lag_s * (1.0 - sensor_margin).max(0.05),
                sensor_lag_s * (1.0 + sensor_margin),
            ],
            w_max: a.max_motor_speed_rad_s(),
            inertia: a.rotor_inertia_kg_m2,
            bell_lag,
            kt: a.drag_coeff,
            km,
            no_load_a: i0,
            q_max: km * (lim - i0).max(0.0),
            q_min: -km * (lim + i0),
            last_t: f64::NEG_INFINITY,
            gains: StepGains::new(f64::NAN, &lags, bell_lag),
        }
    }

    /// Advances every motor to time `t` under `command`, the command sent at the last step
    /// (rad/s; non-finite reads as 0, out-of-range is clamped as a motor clamps it), in steps
    /// of `dt`. Normally one step; a loop that skipped steps (it woke late on real devices)
    /// sent nothing in between, so the ESCs held this command through the gap, and the model
    /// holds it too, step by step (at most [`HISTORY`]: by then the model has settled).
    /// `effectiveness`: what the detector has declared of each propeller (its drag, so its
    /// current, scales). Returns the steps advanced.
    pub fn advance(
        &mut self,
        t: f64,
        dt: f64,
        command: &[f64; MOTORS],
        effectiveness: &[f64; MOTORS],
    ) -> usize {
        let steps = crate::fdi::steps_since(self.last_t, t, dt, HISTORY);
        for back in (0..steps).rev() {
            self.step(t - back as f64 * dt, dt, command, effectiveness);
        }
        self.last_t = t;
        steps
    }

    /// One control step `dt` ending at time `t`.
    fn step(&mut self, t: f64, dt: f64, command: &[f64; MOTORS], effectiveness: &[f64; MOTORS]) {
        let sensor_gain = self.sensor_lags.map(|tau| (dt / tau).min(1.0));
        if self.gains.dt.to_bits() != dt.to_bits() {
            self.gains = StepGains::new(dt, &self.lags, self.bell_lag);
        }
        let gains = self.gains;
        for i in 0..MOTORS {
            let cmd = command[i];
            let cmd = if cmd.is_finite() {
                cmd.clamp(0.0, self.w_max)
            } else {
                0.0
            };
            let k = effectiveness[i].clamp(0.0, 1.0) * self.kt;
            let m = &mut self.motors[i];
            // The two hypotheses side by side (a pair of lanes, no branch between them).
            let w = m.speed;
            let next: [f64; LAGS] = std::array::from_fn(|h| {
                let w = w[h];
                let first_order = (cmd - w) * gains.motor[h];
                // The ESC's current limit bounds the acceleration: I w' = Q - k w^2.
                let s = self.limit_scale[h];
                let up = (s * self.q_max - k * w * w).max(0.0) / self.inertia * dt;
                let down = (-s * self.q_min + k * w * w) / self.inertia * dt;
                let dw = first_order.clamp(-down, up);
                (w + dw).max(0.0)
            });
            m.accel = std::array::from_fn(|h| (next[h] - w[h]) / dt.max(1e-9));
            m.speed = next;
            let q: [f64; LAGS] =
                std::array::from_fn(|h| self.inertia * m.accel[h] + k * next[h] * next[h]);
            let regenerating = q.iter().any(|&q| q < 0.0);
            // Each hypothesis' current once (two sensor lags read it).
            let model: [f64; LAGS] = std::array::from_fn(|h| {
                if m.speed[h] > 0.0 {
                    self.no_load_a + q[h] / self.km
                } else {
                    0.0
                }
            });
            for (c, &(h, s)) in m.current.iter_mut().zip(&CURRENT_MODELS) {
                *c += (model[h] - *c) * sensor_gain[s];
            }
            // The bell alone: its lag, no drag to speak of, the limit seven times as strong.
            m.bell += (cmd - m.bell) * gains.bell;
            let [w0, w1] = m.speed;
            let wm = 0.5 * (w0 + w1);
            m.drag_current = k * wm * wm / self.km;
            let (i_lo, i_hi) = m.current_band();
            m.history[m.next] = Entry {
                t,
                w_lo: w0.min(w1),
                w_hi: w0.max(w1),
                i_lo,
                i_hi,
                bell: m.bell,
            };
            let bit = 1 << m.next;
            m.regenerating = (m.regenerating & !bit) | if regenerating { bit } else { 0 };
            m.next = (m.next + 1) % HISTORY;
        }
    }

    /// Largest rotor speed, rad/s.
    pub fn max_speed(&self) -> f64 {
        self.w_max
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn models() -> (Airframe, MotorModels) {
        let a = Airframe::paper();
        let m = MotorModels::new(&a, 0.06, 0.25, 0.311, 0.3);
        (a, m)
    }

    #[test]
    fn the_step_rounding_is_libms() {
        let xs = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.999_999,
            -7.000_001,
            31.5,
            -1e14 - 0.5,
        ];
        for x in xs
            .into_iter()
            .chain((-4000..4000).map(|k| k as f64 * 0.0137))
        {
            assert_eq!(floor_int(x) as f64, x.floor(), "{x}");
            assert_eq!(-floor_int(-x) as f64, x.ceil(), "{x}");
        }
        assert_eq!(floor_int(1e15) as f64, 1e15);
        assert_eq!(floor_int(-1e15) as f64, -1e15);
    }

    #[test]
    fn both_bands_in_one_pass_are_the_speed_and_current_bands_each_with_its_fallback() {
        let (_, mut m) = models();
        let dt = 0.004;
        // A climb, a hold and a hard slow-down (regenerating): the bands move apart and back.
        for k in 1..=300 {
            let w = match k {
                0..=100 => 150.0 + 2.0 * k as f64,
                101..=200 => 350.0,
                _ => 100.0,
            };
            m.advance(k as f64 * dt, dt, &[w; MOTORS], &[1.0; MOTORS]);
            let s = &m.motors[2];
            for (time_s, age_s) in [
                (k as f64 * dt, 0.0),
                (k as f64 * dt, 0.022),
                ((k as f64 - 3.5) * dt, 0.01),
                // Before the history and after the latest entry: both fall back.
                (-1.0, 0.0),
                (k as f64 * dt + 1.0, 0.0),
            ] {
                assert_eq!(
                    s.bands_within(time_s, age_s, dt),
                    (
                        s.speed_band_within(time_s, age_s, dt),
                        s.current_band_within(time_s, age_s, dt)
                    ),
                    "step {k}, t {time_s}, age {age_s}"
                );
                let (speed, current) = s.bands_within(time_s, age_s, dt);
                let bell = s.bell_at(time_s - 0.5 * age_s, dt);
                let both = s.bands_and_bell_within(time_s, age_s, dt);
                assert_eq!(
                    both,
                    (speed, current, bell),
                    "step {k}, t {time_s}, age {age_s}"
                );
            }
        }
    }

    #[test]
    fn a_small_step_is_followed_with_the_nominal_and_the_slow_lag() {
        let (a, mut m) = models();
        for s in &mut m.motors {
            s.speed = [250.0; LAGS];
        }
        let dt = 0.004;
        for k in 1..=10 {
            m.advance(k as f64 * dt, dt, &[270.0; MOTORS], &[1.0; MOTORS]);
        }
        let t = 10.0 * dt;
        let fast = 250.0 + 20.0 * (1.0 - (-t / a.motor_time_constant_s).exp());
        let slow = 250.0 + 20.0 * (1.0 - (-t / 0.06f64).exp());
        let [w0, w1] = m.motors[0].speed;
        assert!((w0 - fast).abs() < 1e-9, "{w0} vs {fast}");
        assert!((w1 - slow).abs() < 1e-9, "{w1} vs {slow}");
    }

    #[test]
    fn a_full_step_accelerates_no_faster_than_the_current_limit_allows() {
        // From rest: (1 + margin) Km (I_lim - I0) / I_r, 3,575 rad/s^2 for the fast hypothesis.
        let (a, mut m) = models();
        let dt = 0.004;
        m.advance(dt, dt, &[a.max_motor_speed_rad_s(); MOTORS], &[1.0; MOTORS]);
        let q =
            a.motor_torque_constant_nm_per_a * (a.esc_current_limit_a - a.motor_no_load_current_a);
        let fast = 1.25 * q / a.rotor_inertia_kg_m2 * dt;
        let slow = 0.75 * q / a.rotor_inertia_kg_m2 * dt;
        assert!((m.motors[3].speed[0] - fast).abs() < 1e-9);
        assert!((m.motors[3].speed[1] - slow).abs() < 1e-9);
    }

    #[test]
    fn the_current_band_settles_on_the_steady_current_of_the_speed() {
        let (a, mut m) = models();
        let dt = 0.004;
        for k in 1..=2000 {
            m.advance(k as f64 * dt, dt, &[280.0; MOTORS], &[1.0; MOTORS]);
        }
        let (lo, hi) = m.motors[0].current_band();
        let steady = a.motor_current_a(280.0, 1.0);
        assert!(
            (lo - steady).abs() < 1e-6 && (hi - steady).abs() < 1e-6,
            "{lo} {hi}"
        );
        // A hard slow-down regenerates: the unsigned band's floor is 0 and it is flagged.
        m.advance(2001.0 * dt, dt, &[0.0; MOTORS], &[1.0; MOTORS]);
        assert!(m.motors[0].regenerating_near(2001.0 * dt, 0.0, dt));
    }

    #[test]
    fn a_gap_in_the_loop_holds_the_last_command_step_by_step() {
        // Step 10 then step 36 (a stalled loop skipped 25): the ESCs held the command sent
        // at step 10, so the model is where 26 steps under it would have taken it, and its
        // history has an entry for every step of the gap.
        let dt = 0.004;
        let (_, mut gap) = models();
        let (_, mut steady) = models();
        for k in 1..=10 {
            gap.advance(k as f64 * dt, dt, &[300.0; MOTORS], &[1.0; MOTORS]);
            steady.advance(k as f64 * dt, dt, &[300.0; MOTORS], &[1.0; MOTORS]);
        }
        assert_eq!(
            gap.advance(36.0 * dt, dt, &[0.0; MOTORS], &[1.0; MOTORS]),
            26
        );
        for k in 11..=36 {
            steady.advance(k as f64 * dt, dt, &[0.0; MOTORS], &[1.0; MOTORS]);
        }
        for (g, s) in gap.motors.iter().zip(&steady.motors) {
            assert!(
                (g.speed[0] - s.speed[0]).abs() < 1e-9 && (g.speed[1] - s.speed[1]).abs() < 1e-9
            );
        }
        let (g, s) = (
            gap.motors[0].speed_band_at(20.5 * dt, dt),
            steady.motors[0].speed_band_at(20.5 * dt, dt),
        );
        assert!(
            (g.0 - s.0).abs() < 1e-9 && (g.1 - s.1).abs() < 1e-9,
            "{g:?} {s:?}"
        );
    }

    #[test]
    fn a_sample_stamped_on_receipt_is_compared_with_the_band_over_its_possible_age() {
        // 300 rad/s until step 20, then 0: a sample stamped at step 25 that may be 22 ms
        // (5.5 steps) old may have been taken before the command fell.
        let (_, mut m) = models();
        let dt = 0.004;
        for k in 1..=25 {
            let cmd = if k <= 20 { 300.0 } else { 0.0 };
            m.advance(k as f64 * dt, dt, &[cmd; MOTORS], &[1.0; MOTORS]);
        }
        let m0 = &m.motors[0];
        let at = m0.speed_band_at(25.0 * dt, dt);
        assert_eq!(m0.speed_band_within(25.0 * dt, 0.0, dt), at);
        let (lo, hi) = m0.speed_band_within(25.0 * dt, 0.022, dt);
        let (_, before) = m0.speed_band_at(19.0 * dt, dt);
        assert!(lo <= at.0 && hi >= before, "{lo} {hi} {at:?} {before}");
    }

    #[test]
    fn the_speed_band_is_read_at_the_time_a_sample_was_taken() {
        let (_, mut m) = models();
        let dt = 0.004;
        for k in 1..=25 {
            m.advance(k as f64 * dt, dt, &[300.0; MOTORS], &[1.0; MOTORS]);
        }
        let (lo_then, hi_then) = m.motors[0].speed_band_at(10.0 * dt, dt);
        let (lo_now, _) = m.motors[0].speed_band_at(25.0 * dt, dt);
        assert!(lo_then < hi_then && hi_then < lo_now + 60.0);
        assert!(lo_then < lo_now, "the band 60 ms ago was lower");
    }
}
