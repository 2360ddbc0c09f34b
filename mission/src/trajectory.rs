//! The paper's Algorithm 1 along one straight segment: [`SegmentGenerator`] and its output,
//! [`Reference`].
//!
//! # The algorithm, as implemented
//!
//! The segment start -> goal is flown as a 1-D problem along the unit vector `u` from start to
//! goal: `s` is the reference's distance from the start, `e = L - s` its remaining distance, and
//! the measured speed is the vehicle's velocity projected on `u`. Every fixed step
//! `dT = step_s`:
//!
//! 1. if `e > Vmax^2 / Amax`: while the measured speed is below Vmax accelerate,
//!    `V_d = min(V_d + Amax dT, Vmax)`; once it has reached Vmax hold `V_d = Vmax`;
//! 2. otherwise decelerate, `V_d -= Amax dT`, but never below the creep floor
//!    `CREEP_FLOOR_FACTOR * sqrt(2 Amax e)` (see below);
//! 3. `s += V_d dT`; once `e < 1 mm` the reference snaps onto the goal.
//!
//! The reference acceleration (a feed-forward) is `(V_d - V_d,prev) / dT` along `u`.
//!
//! # Deviations from the paper, and why
//!
//! * **Creep floor.** The paper starts braking at `Vmax^2/Amax` (0.45 m with the paper's
//!   figures) but braking from Vmax at Amax only takes `Vmax^2/(2 Amax)` (0.225 m), so the literal
//!   algorithm brings `V_d` to zero 0.225 m short of the goal and stays there. The floor keeps the
//!   paper's braking point and ramp but lets the reference creep in: `V_d` never drops below
//!   `f sqrt(2 Amax e)`, the speed from which a constant deceleration `f^2 Amax` stops exactly at
//!   the goal. With [`CREEP_FLOOR_FACTOR`] `f = 1/sqrt(2)` that is `sqrt(Amax e)` (a final
//!   deceleration of Amax/2), and a 2 m segment takes 8.8 s (the ideal trapezoid: 8.2 s). With
//!   `f = 0.5` it would take 9.8 s and the square scenario would not end within its 50 s.
//!   Because the floor only ever *raises* `V_d`, the deceleration never exceeds Amax; where the
//!   floor is above `V_d` (a segment shorter than the braking distance, which starts inside the
//!   braking zone at rest) `V_d` climbs to it at Amax instead of jumping.
//! * **Snap.** Within 1 mm of the goal the position is set onto the goal; `V_d` (at most about
//!   1.5 cm/s there) is then brought to zero at Amax over the next few steps while the position
//!   stays on the goal, so the reported acceleration stays within Amax.
//! * **Held speed.** When the measured speed has reached Vmax the paper sets `V_d = Vmax`. If `V_d`
//!   was lower (the vehicle is faster than its reference, e.g. pushed by a gust) that is a jump in
//!   `V_d`; it is kept (it matches the reference to what the vehicle already does) but the
//!   reported feed-forward acceleration is clamped to `[-Amax, Amax]`.
//! * **Lowered speed limit.** After [`SegmentGenerator::set_max_speed`] lowers Vmax below the
//!   current `V_d`, `V_d` comes down at Amax, and the braking point uses `max(V_d, Vmax)`.
//! * **Non-finite measured speed** counts as zero (below Vmax: keep accelerating).
//!
//! # Time
//!
//! The generator is driven by time, not by calls: [`SegmentGenerator::advance_to`] runs every
//! whole step `t0 + k dT <= t` not yet run, then returns the reference, which is held between
//! steps. Any control rate works, and given the same measured speeds at the steps the result does
//! not depend on how often it is called. Each call runs at most [`MAX_STEPS_PER_CALL`] steps, so
//! a wild time stamp costs bounded work (the reference then catches up on later calls).

use serde::{Deserialize, Serialize};

use crate::limits::check_speed;
use crate::{LandSlowdown, MissionError, TrajectoryLimits};

/// The creep floor is `CREEP_FLOOR_FACTOR * sqrt(2 Amax e)`; see the module documentation.
pub const CREEP_FLOOR_FACTOR: f64 = std::f64::consts::FRAC_1_SQRT_2;

/// Within this remaining distance the reference snaps onto the goal, m.
pub const SNAP_DISTANCE_M: f64 = 1e-3;

/// Most steps one [`SegmentGenerator::advance_to`] call runs (about 11.6 h at 0.01 s).
pub const MAX_STEPS_PER_CALL: u64 = 1 << 22;

/// Slack, in steps, when turning a time into a whole number of steps, so that time stamps such
/// as `3 * 0.01` that land a rounding error short of a step boundary still count it.
const STEP_SLACK: f64 = 1e-6;

/// Desired position, velocity and acceleration, earth frame (z up), m, m/s, m/s^2.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Reference {
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub acceleration: [f64; 3],
}

impl Reference {
    /// At rest at `position`.
    pub fn hold(position: [f64; 3]) -> Self {
        Self {
            position,
            ..Self::default()
        }
    }

    /// Norm of the velocity, m/s.
    pub fn speed(&self) -> f64 {
        norm(self.velocity)
    }
}

pub(crate) fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

pub(crate) fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]])
}

/// The paper's Algorithm 1 along the straight segment start -> goal, started at time `t0`.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentGenerator {
    start: [f64; 3],
    goal: [f64; 3],
    /// Unit vector start -> goal; zero for a segment shorter than [`SNAP_DISTANCE_M`].
    dir: [f64; 3],
    length: f64,
    limits: TrajectoryLimits,
    t0: f64,
    steps: u64,
    /// Distance of the reference from the start along `dir`, m.
    s: f64,
    /// V_d, m/s (>= 0, along `dir`).
    v: f64,
    /// Feed-forward acceleration of the last step, m/s^2 (along `dir`).
    a: f64,
    arrived: bool,
    /// A landing's slowdown near the goal's altitude and its landing speed, m/s (see
    /// [`SegmentGenerator::with_slowdown`]).
    slowdown: Option<(LandSlowdown, f64)>,
}

impl SegmentGenerator {
    /// A generator from `start` to `goal` with `limits`, whose first step ends at
    /// `t0_s + step_s`. Refuses invalid limits and non-finite points or start time.
    pub fn new(
        start: [f64; 3],
        goal: [f64; 3],
        limits: TrajectoryLimits,
        t0_s: f64,
    ) -> Result<Self, MissionError> {
        limits.validate()?;
        let finite = |p: [f64; 3]| p.iter().all(|c| c.is_finite());
        if !finite(start) || !finite(goal) || !t0_s.is_finite() {
            return Err(MissionError::InvalidLimit {
                field: "segment".to_string(),
                reason: format!(
                    "start {start:?}, goal {goal:?} and start time {t0_s} must be finite"
                ),
            });
        }
        Ok(Self::new_unchecked(start, goal, limits, t0_s))
    }

    /// As [`SegmentGenerator::new`], for arguments already checked by the caller. Never panics
    /// (bad numbers give a bad reference, not a crash).
    pub(crate) fn new_unchecked(
        start: [f64; 3],
        goal: [f64; 3],
        limits: TrajectoryLimits,
        t0_s: f64,
    ) -> Self {
        let d = [goal[0] - start[0], goal[1] - start[1], goal[2] - start[2]];
        let length = norm(d);
        let short = length.is_nan() || length < SNAP_DISTANCE_M;
        let dir = if short {
            [0.0; 3]
        } else {
            [d[0] / length, d[1] / length, d[2] / length]
        };
        Self {
            start,
            goal,
            dir,
            length: if short { 0.0 } else { length },
            limits,
            t0: t0_s,
            steps: 0,
            s: if short { length } else { 0.0 },
            v: 0.0,
            a: 0.0,
            arrived: short,
            slowdown: None,
        }
    }

    /// Makes Vmax depend on the reference's height above the goal, as PX4 slows a landing:
    /// Vmax down to `slowdown.alt1_m`, `land_m_s` from `slowdown.alt2_m`, linear between
    /// ([`LandSlowdown::speed_at`]). Decided at each step from the reference itself, so it does
    /// not depend on the call rate; a lower limit is reached at Amax.
    pub fn with_slowdown(mut self, slowdown: LandSlowdown, land_m_s: f64) -> Self {
        self.slowdown = Some((slowdown, land_m_s));
        self
    }

    /// Vmax at the reference's place.
    fn speed_limit(&self) -> f64 {
        let v = self.limits.max_speed_m_s;
        match self.slowdown {
            Some((slow, land)) => {
                let z = self.start[2] + self.dir[2] * self.s;
                v.min(slow.speed_at(z - self.goal[2], v, land))
            }
            None => v,
        }
    }

    /// Runs every whole step up to `t_s` not yet run, with `measured_velocity` (earth frame,
    /// m/s) as the vehicle's velocity at those steps, and returns the reference. A time before
    /// the last step run, or a non-finite one, runs nothing.
    pub fn advance_to(&mut self, t_s: f64, measured_velocity: [f64; 3]) -> Reference {
        let target = ((t_s - self.t0) / self.limits.step_s + STEP_SLACK).floor();
        if target.is_nan() || target <= self.steps as f64 {
            return self.reference();
        }
        // `as` saturates at u64::MAX for huge values.
        let target = target as u64;
        let u = self.dir;
        let measured =
            measured_velocity[0] * u[0] + measured_velocity[1] * u[1] + measured_velocity[2] * u[2];
        let measured = if measured.is_finite() { measured } else { 0.0 };
        let mut budget = MAX_STEPS_PER_CALL;
        while self.steps < target && budget > 0 {
            if self.at_rest() {
                // Further steps change nothing but the (zero) acceleration.
                self.a = 0.0;
                self.steps = target;
                break;
            }
            self.step(measured);
            self.steps += 1;
            budget -= 1;
        }
        self.reference()
    }

    fn step(&mut self, measured_speed: f64) {
        let dt = self.limits.step_s;
        let amax = self.limits.max_accel_m_s2;
        let vmax = self.speed_limit();
        let dv = amax * dt;
        let prev = self.v;
        if self.arrived {
            self.v = (prev - dv).max(0.0);
        } else {
            let e = self.length - self.s;
            let cruise = vmax.max(prev);
            if e > cruise * cruise / amax {
                self.v = if prev > vmax {
                    (prev - dv).max(vmax)
                } else if measured_speed < vmax {
                    (prev + dv).min(vmax)
                } else {
                    vmax
                };
            } else {
                let floor = CREEP_FLOOR_FACTOR * (2.0 * amax * e.max(0.0)).sqrt();
                self.v = (prev - dv).max(floor).min(prev + dv);
            }
            self.s += self.v * dt;
            let remaining = self.length - self.s;
            if remaining.is_nan() || remaining < SNAP_DISTANCE_M {
                self.s = self.length;
                self.arrived = true;
            }
        }
        self.a = ((self.v - prev) / dt).clamp(-amax, amax);
    }

    /// The reference after the last step run (held between steps).
    pub fn reference(&self) -> Reference {
        let u = self.dir;
        let position = if self.arrived {
            self.goal
        } else {
            [
                self.start[0] + u[0] * self.s,
                self.start[1] + u[1] * self.s,
                self.start[2] + u[2] * self.s,
            ]
        };
        Reference {
            position,
            velocity: [u[0] * self.v, u[1] * self.v, u[2] * self.v],
            acceleration: [u[0] * self.a, u[1] * self.a, u[2] * self.a],
        }
    }

    /// Changes Vmax from the next step on (DO_CHANGE_SPEED). A lower limit than the current
    /// `V_d` is reached at Amax, not at once. Refuses speeds outside (0, 20] m/s.
    pub fn set_max_speed(&mut self, speed_m_s: f64) -> Result<(), MissionError> {
        check_speed(speed_m_s).map_err(|reason| MissionError::InvalidLimit {
            field: "speed_m_s".to_string(),
            reason,
        })?;
        self.limits.max_speed_m_s = speed_m_s;
        Ok(())
    }

    /// Whether the reference position has reached the goal (it may still be shedding its last
    /// ~1 cm/s of speed; see [`SegmentGenerator::at_rest`]).
    pub fn arrived(&self) -> bool {
        self.arrived
    }

    /// Arrived with zero reference speed.
    pub fn at_rest(&self) -> bool {
        self.arrived && self.v == 0.0
    }

    pub fn start(&self) -> [f64; 3] {
        self.start
    }

    pub fn goal(&self) -> [f64; 3] {
        self.goal
    }

    pub fn limits(&self) -> TrajectoryLimits {
        self.limits
    }

    /// Length of the segment, m (0 for one shorter than [`SNAP_DISTANCE_M`]).
    pub fn length_m(&self) -> f64 {
        self.length
    }

    /// Remaining distance of the reference to the goal, m.
    pub fn remaining_m(&self) -> f64 {
        (self.length - self.s).max(0.0)
    }

    /// V_d, m/s.
    pub fn speed_m_s(&self) -> f64 {
        self.v
    }

    /// Time of the last step run, s (`t0` before the first).
    pub fn time_s(&self) -> f64 {
        self.t0 + self.steps as f64 * self.limits.step_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Flies start -> goal with a vehicle whose velocity is the last reference velocity, calling
    /// the generator at `rate_hz`; returns (time, reference) at each call.
    fn fly_tracking(
        start: [f64; 3],
        goal: [f64; 3],
        limits: TrajectoryLimits,
        rate_hz: u32,
        duration_s: f64,
    ) -> Vec<(f64, Reference)> {
        let mut g = SegmentGenerator::new(start, goal, limits, 0.0).unwrap();
        let mut r = g.reference();
        let n = (duration_s * f64::from(rate_hz)).round() as u32;
        (1..=n)
            .map(|i| {
                let t = f64::from(i) / f64::from(rate_hz);
                r = g.advance_to(t, r.velocity);
                (t, r)
            })
            .collect()
    }

    #[test]
    fn two_metre_segment_respects_limits_and_arrives_in_about_nine_seconds() {
        let goal = [2.0, 0.0, 1.0];
        let run = fly_tracking(
            [0.0, 0.0, 1.0],
            goal,
            TrajectoryLimits::default(),
            100,
            15.0,
        );
        let mut arrival = None;
        let mut prev_speed = 0.0;
        for (t, r) in &run {
            assert!(r.speed() <= 0.3 + 1e-12, "t={t}: speed {}", r.speed());
            assert!(norm(r.acceleration) <= 0.2 + 1e-9, "t={t}: {r:?}");
            // The feed-forward is the finite difference of the reference speed.
            assert!(((r.speed() - prev_speed) / 0.01 - r.acceleration[0]).abs() < 1e-9);
            prev_speed = r.speed();
            if arrival.is_none() && distance(r.position, goal) < 1e-3 {
                arrival = Some(*t);
            }
        }
        let arrival = arrival.expect("never arrived");
        assert!((8.0..9.5).contains(&arrival), "arrived at {arrival} s");
        let (_, last) = run.last().unwrap();
        assert_eq!(last.position, goal);
        assert_eq!(last.velocity, [0.0; 3]);
        // It cruises at Vmax in between.
        assert!(run.iter().any(|(_, r)| (r.speed() - 0.3).abs() < 1e-12));
    }

    #[test]
    fn literal_braking_point_is_kept() {
        // The reference cruises at Vmax until 0.45 m (Vmax^2/Amax) before the goal.
        let run = fly_tracking(
            [0.0; 3],
            [2.0, 0.0, 0.0],
            TrajectoryLimits::default(),
            100,
            15.0,
        );
        let first_brake = run
            .windows(2)
            .find(|w| w[1].1.speed() < w[0].1.speed() && w[0].1.speed() == 0.3)
            .expect("never braked");
        let remaining = 2.0 - first_brake[0].1.position[0];
        assert!((remaining - 0.45).abs() <= 0.3 * 0.01 + 1e-9, "{remaining}");
    }

    #[test]
    fn reference_is_identical_at_100_hz_and_500_hz() {
        let start = [0.5, -1.0, 1.0];
        let goal = [-1.0, 1.5, 2.0];
        let slow = fly_tracking(start, goal, TrajectoryLimits::default(), 100, 20.0);
        let fast = fly_tracking(start, goal, TrajectoryLimits::default(), 500, 20.0);
        assert_eq!(slow.len() * 5, fast.len());
        for (k, (t, r)) in slow.iter().enumerate() {
            let (tf, rf) = fast[5 * k + 4];
            assert!((t - tf).abs() < 1e-9);
            assert_eq!(*r, rf, "t={t}");
        }
        // Between steps the reference is held.
        assert_eq!(fast[5].1, fast[6].1);
    }

    #[test]
    fn segment_shorter_than_braking_distance_ramps_up_without_a_jump() {
        let goal = [0.0, 0.0, 0.2];
        let run = fly_tracking([0.0; 3], goal, TrajectoryLimits::default(), 100, 5.0);
        for (t, r) in &run {
            assert!(norm(r.acceleration) <= 0.2 + 1e-9, "t={t}: {r:?}");
        }
        assert_eq!(run.last().unwrap().1.position, goal);
    }

    #[test]
    fn vehicle_already_at_cruise_speed_holds_vmax() {
        let mut g =
            SegmentGenerator::new([0.0; 3], [5.0, 0.0, 0.0], Default::default(), 0.0).unwrap();
        let r = g.advance_to(0.01, [0.3, 0.0, 0.0]);
        assert_eq!(r.velocity[0], 0.3);
        assert!(r.acceleration[0] <= 0.2);
        // A lagging vehicle (measured speed below Vmax) gets the ramp.
        let mut g =
            SegmentGenerator::new([0.0; 3], [5.0, 0.0, 0.0], Default::default(), 0.0).unwrap();
        let r = g.advance_to(0.01, [0.0; 3]);
        assert!((r.velocity[0] - 0.002).abs() < 1e-12);
    }

    #[test]
    fn lowering_the_speed_limit_mid_segment_decelerates_at_amax() {
        let mut g =
            SegmentGenerator::new([0.0; 3], [0.0, 10.0, 0.0], Default::default(), 0.0).unwrap();
        let mut r = g.reference();
        for i in 1..=500 {
            r = g.advance_to(f64::from(i) * 0.01, r.velocity);
        }
        assert_eq!(r.speed(), 0.3);
        g.set_max_speed(0.1).unwrap();
        for i in 501..=1000 {
            r = g.advance_to(f64::from(i) * 0.01, r.velocity);
            assert!(norm(r.acceleration) <= 0.2 + 1e-9);
        }
        assert!((r.speed() - 0.1).abs() < 1e-12);
        assert!(g.set_max_speed(0.0).is_err());
        assert!(g.set_max_speed(f64::NAN).is_err());
    }

    #[test]
    fn zero_length_segment_has_arrived_at_once() {
        let p = [1.0, 2.0, 3.0];
        let mut g = SegmentGenerator::new(p, p, Default::default(), 4.0).unwrap();
        assert!(g.arrived());
        assert_eq!(g.advance_to(100.0, [1.0; 3]), Reference::hold(p));
    }

    #[test]
    fn wild_times_and_velocities_do_not_panic() {
        let mut g =
            SegmentGenerator::new([0.0; 3], [1.0, 1.0, 1.0], Default::default(), 0.0).unwrap();
        for t in [
            f64::NAN,
            -1e300,
            f64::NEG_INFINITY,
            0.5,
            0.2,
            f64::INFINITY,
            1e300,
        ] {
            let r = g.advance_to(t, [f64::NAN, f64::INFINITY, -1e308]);
            assert!(r.position.iter().all(|c| c.is_finite()), "{t}: {r:?}");
        }
        assert_eq!(g.reference().position, [1.0, 1.0, 1.0]);
        assert!(SegmentGenerator::new([f64::NAN; 3], [0.0; 3], Default::default(), 0.0).is_err());
    }
}
