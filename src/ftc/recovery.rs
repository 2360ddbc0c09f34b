//! When roll and pitch come before thrust (`Allocator::allocate_prioritised`): for
//! `AntiSaturation::recovery_s` after a newly declared loss, and only while the height that
//! trade has cost stays within `AntiSaturation::recovery_height_m`.
//!
//! Just after an abrupt loss a level vehicle that sinks a little is saved where a tilting one
//! is not; but a vehicle already hovering at its limits (the third or fourth loss of a
//! sequence) never gets back the height it gave up, and sinks to the ground inside the window.
//! The height counted is what is lost if thrust came first from now on: the altitude error so
//! far and the sink's arrest distance `v²/(2a)`, with `a = g·(extra thrust)/W` the upward
//! braking the believed set has left at hover (its health's thrust authority). Once spent, the
//! window stays closed until the next loss.
//!
//! Nor does the trade go below the thrust the vehicle was asking for in steady flight before
//! the loss (its mean over [`HOVER_AVERAGE_S`]): in the model's units that is what the vehicle
//! really needs to hover. The plant is not the model (the realistic world draws the mass up to
//! 10 % heavier, Kf 5 % weaker and coaxial losses larger than the model's: docs/plant.md), so a
//! floor at the model's weight alone lets the sink grow by the difference: on the tuning seeds
//! it lost vehicles whose losses came 0.05-1 s apart (seed 2433: 0.9 m/s of sink before its
//! third loss was declared).

use super::health::HealthStatus;
use crate::control::SurfaceSample;
use octoftc_hal::Airframe;

/// Upward braking at hover that `health`'s set has left: `g·(extra thrust)/W`, m/s^2.
pub fn braking_m_s2(airframe: &Airframe, health: &HealthStatus) -> f64 {
    airframe.gravity_m_s2 * health.authority_nm[0].max(0.0) / airframe.weight_n()
}

/// Time constant of the steady thrust demand's mean, s: longer than the altitude loop's
/// transients, shorter than a battery's sag.
pub const HOVER_AVERAGE_S: f64 = 1.0;

#[derive(Debug, Clone, PartialEq)]
pub struct RecoveryWindow {
    window_s: f64,
    height_m: f64,
    /// Upward braking of the believed set at hover, m/s^2.
    braking_m_s2: f64,
    /// Time since the last newly declared loss, s (infinite: none).
    since_loss_s: f64,
    /// The height budget was spent since that loss.
    spent: bool,
    /// Mean thrust demand while the window was closed, N (NaN: none yet).
    steady_thrust_n: f64,
}

impl RecoveryWindow {
    pub fn new(window_s: f64, height_m: f64) -> Self {
        Self {
            window_s,
            height_m,
            braking_m_s2: f64::INFINITY,
            since_loss_s: f64::INFINITY,
            spent: false,
            steady_thrust_n: f64::NAN,
        }
    }

    /// A motor lost effectiveness; the set now believed brakes a sink at `braking_m_s2`.
    pub fn on_loss(&mut self, braking_m_s2: f64) {
        self.since_loss_s = 0.0;
        self.spent = false;
        self.braking_m_s2 = braking_m_s2;
    }

    /// The believed set changed without a new loss (a motor handed back).
    pub fn set_braking(&mut self, braking_m_s2: f64) {
        self.braking_m_s2 = braking_m_s2;
    }

    /// Whether roll and pitch come first this step, given the altitude surface's errors
    /// (`e = z - z_d`, altitude up) and the thrust asked, N: if so, the thrust they may not
    /// take below (the steady demand before the loss; NaN before any). Then advances the
    /// clock by `dt`.
    pub fn step(&mut self, altitude: &SurfaceSample, thrust_n: f64, dt: f64) -> Option<f64> {
        let open = self.since_loss_s < self.window_s;
        if !open && thrust_n.is_finite() {
            self.steady_thrust_n = if self.steady_thrust_n.is_finite() {
                let k = (dt / HOVER_AVERAGE_S).min(1.0);
                self.steady_thrust_n + k * (thrust_n - self.steady_thrust_n)
            } else {
                thrust_n
            };
        }
        if open && !self.spent {
            let sink = (-altitude.de).max(0.0);
            let arrest = if sink > 0.0 {
                sink * sink / (2.0 * self.braking_m_s2.max(0.0))
            } else {
                0.0
            };
            let finite = altitude.e.is_finite() && altitude.de.is_finite();
            self.spent = !finite || (-altitude.e).max(0.0) + arrest >= self.height_m;
        }
        self.since_loss_s += dt;
        (open && !self.spent).then_some(self.steady_thrust_n)
    }

    pub fn reset(&mut self) {
        self.since_loss_s = f64::INFINITY;
        self.spent = false;
        self.braking_m_s2 = f64::INFINITY;
        self.steady_thrust_n = f64::NAN;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(e: f64, de: f64) -> SurfaceSample {
        SurfaceSample { e, de, s: 0.0 }
    }

    #[test]
    fn the_window_opens_on_a_loss_and_closes_after_its_time() {
        let mut w = RecoveryWindow::new(0.1, f64::INFINITY);
        assert!(
            w.step(&sample(0.0, 0.0), 10.0, 0.04).is_none(),
            "no loss yet"
        );
        w.on_loss(1.0);
        let open: Vec<bool> = (0..4)
            .map(|_| w.step(&sample(-5.0, -5.0), 10.0, 0.04).is_some())
            .collect();
        assert_eq!(open, [true, true, true, false]);
    }

    #[test]
    fn the_window_closes_for_good_once_the_height_given_up_reaches_the_budget() {
        let mut w = RecoveryWindow::new(10.0, 0.3);
        w.on_loss(2.0);
        // 0.1 m below and sinking at 0.8 m/s: 0.1 + 0.64 / 4 = 0.26 m, within 0.3 m.
        assert!(w.step(&sample(-0.1, -0.8), 10.0, 0.004).is_some());
        // 0.1 m below at 1 m/s: 0.1 + 1 / 4 = 0.35 m, over the budget.
        assert!(w.step(&sample(-0.1, -1.0), 10.0, 0.004).is_none());
        // Back above the reference and climbing: still closed until the next loss.
        assert!(w.step(&sample(0.2, 0.5), 10.0, 0.004).is_none());
        w.on_loss(2.0);
        assert!(w.step(&sample(0.2, 0.5), 10.0, 0.004).is_some());
    }

    #[test]
    fn a_set_with_no_spare_thrust_closes_the_window_as_soon_as_it_sinks() {
        let mut w = RecoveryWindow::new(10.0, 0.3);
        w.on_loss(0.0);
        assert!(
            w.step(&sample(-0.01, 0.0), 10.0, 0.004).is_some(),
            "level, not sinking"
        );
        assert!(w.step(&sample(-0.01, -0.01), 10.0, 0.004).is_none());
    }

    #[test]
    fn the_floor_is_the_steady_thrust_demand_before_the_loss() {
        let mut w = RecoveryWindow::new(1.0, f64::INFINITY);
        // 3 s of steady flight asking 18 N (time constant 1 s: within 5 %), then one step at
        // 30 N, the sink the loss starts, before the loss is declared.
        for _ in 0..750 {
            assert_eq!(w.step(&sample(0.0, 0.0), 18.0, 0.004), None);
        }
        w.step(&sample(0.0, 0.0), 30.0, 0.004);
        w.on_loss(1.0);
        let floor = w.step(&sample(0.0, 0.0), 40.0, 0.004).unwrap();
        assert!((floor - 18.0).abs() < 0.05, "{floor}");
        // The demand inside the window does not move it.
        let later = w.step(&sample(0.0, 0.0), 40.0, 0.004).unwrap();
        assert_eq!(later, floor);
    }

    #[test]
    fn a_nan_error_closes_the_window() {
        let mut w = RecoveryWindow::new(10.0, 0.3);
        w.on_loss(2.0);
        assert!(w.step(&sample(f64::NAN, 0.0), 10.0, 0.004).is_none());
    }
}
