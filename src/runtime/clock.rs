//! Clocks the control loop runs on. The loop's own time is always `k * period` (a step
//! counter, so it never drifts); a clock only decides *when* step k runs on the wall: a
//! [`PacedClock`] at real time or `speed` times faster, on the monotonic clock, and a
//! [`LockstepClock`] as fast as possible (tests).
//!
//! Links are timed on another clock than the vehicle: a ground station's 1 Hz heartbeat and an
//! offboard client's setpoints are sent on the wall clock, whatever `--speed` the vehicle runs
//! at, so their silence (COM_DL_LOSS_T, COM_OF_LOSS_T) is measured on the monotonic wall clock
//! ([`Clock::link_time_s`]: a paced clock's seconds since its start). In lockstep, where the
//! driver (a test, a lockstep flight) is the only thing sending, the link's clock is the
//! driver's: vehicle time. The vehicle's own sources (IMU, position, ESC telemetry) are always
//! timed on vehicle time.
//!
//! A loop that wakes late (a descheduled process) either replays the steps it missed back to
//! back or skips them. A simulated vehicle replays them: the simulator only moves when the loop
//! steps, so the replay is what would have happened. Real devices do not wait: the ESCs held
//! the last command through the stall and the sensors kept measuring, so a replay would run the
//! controller on stale samples and send, in a millisecond, commands that stand for the
//! stall's time. A clock for devices ([`PacedClock::for_devices`]) has the loop skip them
//! instead, as a loop driven by its sensors (PX4's) does: the next step is the present one.

use std::time::{Duration, Instant};

/// When step k may start.
pub trait Clock: Send {
    /// Waits until the wall time of vehicle time `t_s` and returns how late it woke, us
    /// (0 for a clock that does not wait).
    fn wait_until(&mut self, t_s: f64) -> f64;
    /// Nominal wall-clock duration of `dt_s` of vehicle time, us.
    fn wall_us(&self, dt_s: f64) -> f64;
    /// How many steps of `dt_s` a loop that woke `late_us` late skips instead of running them
    /// back to back: none unless the clock drives real devices (see the module notes).
    fn steps_to_skip(&self, _late_us: f64, _dt_s: f64) -> u64 {
        0
    }
    /// The time links are timed on, s (see the module notes): None for vehicle time (a
    /// lockstep driver's clock), else monotonic wall seconds.
    fn link_time_s(&self) -> Option<f64> {
        None
    }
}

/// Real time times `speed`, on [`Instant`] (monotonic).
#[derive(Debug, Clone)]
pub struct PacedClock {
    start: Instant,
    speed: f64,
    /// Vehicle time the loop fell behind by and gave up catching up on, s.
    rebased_s: f64,
    /// Missed steps are skipped (real devices), not replayed (a simulator).
    skip_missed: bool,
}

/// A loop further behind than this (wall time) stops trying to catch up: the schedule moves,
/// and the steps in between are counted as overruns by the caller. s.
pub const MAX_CATCH_UP_S: f64 = 0.25;

impl PacedClock {
    /// `speed` > 0: vehicle seconds per wall second.
    pub fn new(speed: f64) -> Self {
        Self {
            start: Instant::now(),
            speed: if speed.is_finite() && speed > 0.0 {
                speed
            } else {
                1.0
            },
            rebased_s: 0.0,
            skip_missed: false,
        }
    }

    /// As [`PacedClock::new`], with vehicle time 0 at `start` (devices stamping their samples
    /// from the same instant then share the loop's time).
    pub fn starting_at(speed: f64, start: Instant) -> Self {
        Self {
            start,
            ..Self::new(speed)
        }
    }

    /// Real time from `start` (the instant the devices stamp their samples from), for a loop
    /// driving real devices: a late loop skips the steps it missed (see the module notes), so
    /// it never falls behind the devices' time.
    pub fn for_devices(start: Instant) -> Self {
        Self {
            skip_missed: true,
            ..Self::starting_at(1.0, start)
        }
    }

    pub fn speed(&self) -> f64 {
        self.speed
    }

    fn deadline(&self, t_s: f64) -> Instant {
        let wall = ((t_s - self.rebased_s) / self.speed).max(0.0);
        self.start + Duration::from_secs_f64(wall.min(1e9))
    }
}

impl Clock for PacedClock {
    fn wait_until(&mut self, t_s: f64) -> f64 {
        let deadline = self.deadline(t_s);
        let now = Instant::now();
        if deadline > now {
            std::thread::sleep(deadline - now);
        }
        let woke = Instant::now();
        let late = woke.saturating_duration_since(deadline).as_secs_f64();
        if late > MAX_CATCH_UP_S && !self.skip_missed {
            // Hopelessly behind (the machine stalled): move the schedule instead of running a
            // burst of steps back to back.
            self.rebased_s += late * self.speed;
        }
        late * 1e6
    }

    fn wall_us(&self, dt_s: f64) -> f64 {
        dt_s / self.speed * 1e6
    }

    /// Wall seconds since the clock started (monotonic, never rebased: a stalled loop does
    /// not stop a link's silence from counting).
    fn link_time_s(&self) -> Option<f64> {
        Some(self.start.elapsed().as_secs_f64())
    }

    fn steps_to_skip(&self, late_us: f64, dt_s: f64) -> u64 {
        let period_us = self.wall_us(dt_s);
        if !(self.skip_missed && late_us.is_finite() && period_us > 0.0) {
            return 0;
        }
        (late_us / period_us).floor().max(0.0) as u64
    }
}

/// No waiting at all: steps run back to back (deterministic tests).
#[derive(Debug, Clone, Default)]
pub struct LockstepClock;

impl Clock for LockstepClock {
    fn wait_until(&mut self, _t_s: f64) -> f64 {
        0.0
    }

    fn wall_us(&self, dt_s: f64) -> f64 {
        dt_s * 1e6
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_paced_clock_at_speed_ten_runs_a_vehicle_second_in_a_tenth() {
        let mut c = PacedClock::new(10.0);
        let t0 = Instant::now();
        c.wait_until(1.0);
        let wall = t0.elapsed().as_secs_f64();
        assert!((0.095..0.5).contains(&wall), "{wall}");
        assert_eq!(c.wall_us(0.004), 400.0);
    }

    #[test]
    fn a_device_clock_skips_the_steps_a_late_loop_missed_and_a_simulator_clock_replays_them() {
        let devices = PacedClock::for_devices(Instant::now());
        assert_eq!(devices.steps_to_skip(100_000.0, 0.004), 25);
        assert_eq!(devices.steps_to_skip(3_900.0, 0.004), 0);
        assert_eq!(devices.steps_to_skip(f64::NAN, 0.004), 0);
        assert_eq!(PacedClock::new(1.0).steps_to_skip(100_000.0, 0.004), 0);
        assert_eq!(LockstepClock.steps_to_skip(100_000.0, 0.004), 0);
    }

    #[test]
    fn links_are_timed_on_the_wall_when_paced_and_on_vehicle_time_in_lockstep() {
        let c = PacedClock::new(10.0);
        std::thread::sleep(Duration::from_millis(50));
        let t = c
            .link_time_s()
            .expect("a paced clock times links on the wall");
        // Wall seconds, not vehicle seconds (which would be ten times as many).
        assert!((0.045..0.3).contains(&t), "{t}");
        assert_eq!(LockstepClock.link_time_s(), None);
    }

    #[test]
    fn a_bad_speed_means_real_time() {
        assert_eq!(PacedClock::new(f64::NAN).speed(), 1.0);
        assert_eq!(PacedClock::new(-2.0).speed(), 1.0);
    }
}
