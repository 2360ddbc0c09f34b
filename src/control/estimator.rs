//! State estimation for the control loop: position and velocity from motion capture, fused with
//! the thrust the controller commands (a model input, as an accelerometer-free estimator does),
//! and Euler-angle rates from the gyro.
//!
//! Per axis, a Kalman filter on [position, velocity, acceleration bias] with the model
//! acceleration `R e3 T/m - G` as input: the bias state absorbs what the model does not know
//! (a failed motor, the coaxial loss, wind), so a failure does not bias the velocity estimate.

use nalgebra::{Matrix3, RowVector3, Vector3};

/// Noise figures of the estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorNoise {
    /// Position measurement noise std, m.
    pub position_m: f64,
    /// Acceleration process noise std, m/s^2 (unmodelled accelerations).
    pub accel_m_s2: f64,
    /// Bias random-walk std, m/s^3.
    pub bias_m_s3: f64,
}

impl Default for EstimatorNoise {
    fn default() -> Self {
        Self {
            position_m: 0.002,
            accel_m_s2: 1.0,
            bias_m_s3: 2.0,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct AxisFilter {
    x: Vector3<f64>,
    p: Matrix3<f64>,
}

impl AxisFilter {
    fn new(position: f64) -> Self {
        Self {
            x: Vector3::new(position, 0.0, 0.0),
            p: Matrix3::from_diagonal(&Vector3::new(1e-4, 1e-2, 1.0)),
        }
    }

    fn predict(&mut self, accel: f64, dt: f64, n: &EstimatorNoise) {
        let f = Matrix3::new(1.0, dt, 0.5 * dt * dt, 0.0, 1.0, dt, 0.0, 0.0, 1.0);
        let b = Vector3::new(0.5 * dt * dt, dt, 0.0);
        self.x = f * self.x + b * accel;
        let qa = n.accel_m_s2 * n.accel_m_s2 * dt;
        let qb = n.bias_m_s3 * n.bias_m_s3 * dt;
        let q = Matrix3::from_diagonal(&Vector3::new(0.25 * qa * dt * dt, qa, qb));
        self.p = f * self.p * f.transpose() + q;
    }

    fn correct(&mut self, z: f64, n: &EstimatorNoise) {
        let h = RowVector3::new(1.0, 0.0, 0.0);
        let s = self.p[(0, 0)] + n.position_m * n.position_m;
        let k = self.p * h.transpose() / s;
        let innovation = z - self.x[0];
        self.x += k * innovation;
        self.p = (Matrix3::identity() - k * h) * self.p;
    }
}

/// Position/velocity estimator of the three earth axes.
#[derive(Debug, Clone)]
pub struct PositionEstimator {
    axes: [AxisFilter; 3],
    noise: EstimatorNoise,
    last_fix_time: Option<f64>,
}

impl PositionEstimator {
    pub fn new(position: [f64; 3], noise: EstimatorNoise) -> Self {
        Self {
            axes: position.map(AxisFilter::new),
            noise,
            last_fix_time: None,
        }
    }

    /// Propagates by `dt` with the model acceleration (earth frame, m/s^2).
    pub fn predict(&mut self, accel: [f64; 3], dt: f64) {
        for (a, acc) in self.axes.iter_mut().zip(accel) {
            a.predict(if acc.is_finite() { acc } else { 0.0 }, dt, &self.noise);
        }
    }

    /// Fuses a position fix taken at `time_s`; a fix already fused, or a non-finite one, is
    /// ignored. Returns whether the fix was used.
    pub fn correct(&mut self, position: [f64; 3], time_s: f64) -> bool {
        if self.last_fix_time.is_some_and(|t| time_s <= t)
            || position.iter().any(|v| !v.is_finite())
        {
            return false;
        }
        self.last_fix_time = Some(time_s);
        for (a, z) in self.axes.iter_mut().zip(position) {
            a.correct(z, &self.noise);
        }
        true
    }

    pub fn position(&self) -> [f64; 3] {
        self.axes.map(|a| a.x[0])
    }

    pub fn velocity(&self) -> [f64; 3] {
        self.axes.map(|a| a.x[1])
    }

    /// Time of the last fused fix, s.
    pub fn last_fix_time(&self) -> Option<f64> {
        self.last_fix_time
    }
}

/// Sines and cosines of the attitude [phi, theta, psi] (ZYX), computed once per step for
/// everything that needs them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeTrig {
    pub sin: [f64; 3],
    pub cos: [f64; 3],
}

impl AttitudeTrig {
    pub fn new(angles: [f64; 3]) -> Self {
        let sc = angles.map(f64::sin_cos);
        Self {
            sin: sc.map(|(s, _)| s),
            cos: sc.map(|(_, c)| c),
        }
    }
}

/// Earth-frame acceleration (z up) of thrust `thrust_n` along body +z at the attitude `trig`
/// is of, minus gravity.
pub fn thrust_acceleration(
    trig: &AttitudeTrig,
    thrust_n: f64,
    mass: f64,
    gravity: f64,
) -> [f64; 3] {
    let [sphi, sth, spsi] = trig.sin;
    let [cphi, cth, cpsi] = trig.cos;
    let a = thrust_n / mass;
    [
        a * (cphi * sth * cpsi + sphi * spsi),
        a * (cphi * sth * spsi - sphi * cpsi),
        a * cphi * cth - gravity,
    ]
}

/// Euler-angle rates from body rates (the inverse of the paper's transform T, eq. 6-7).
pub fn euler_rates(trig: &AttitudeTrig, body_rates: [f64; 3]) -> [f64; 3] {
    let [sphi, sth, _] = trig.sin;
    let [cphi, cth, _] = trig.cos;
    let cth = cth.max(1e-3);
    let tth = sth / cth;
    let [p, q, r] = body_rates;
    [
        p + sphi * tth * q + cphi * tth * r,
        cphi * q - sphi * r,
        (sphi * q + cphi * r) / cth,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimator_recovers_a_constant_velocity_from_noise_free_fixes() {
        let mut est = PositionEstimator::new([0.0; 3], EstimatorNoise::default());
        let dt = 0.004;
        for k in 1..=1000 {
            let t = k as f64 * dt;
            est.predict([0.0; 3], dt);
            if k % 2 == 0 {
                est.correct([0.3 * t, -0.1 * t, 1.0], t);
            }
        }
        let v = est.velocity();
        assert!(
            (v[0] - 0.3).abs() < 0.01 && (v[1] + 0.1).abs() < 0.01,
            "{v:?}"
        );
    }

    #[test]
    fn bias_state_absorbs_a_wrong_thrust_model() {
        // The model says hover (0 m/s^2) while the vehicle sinks at constant 0.5 m/s^2.
        let mut est = PositionEstimator::new([0.0, 0.0, 1.0], EstimatorNoise::default());
        let dt = 0.004;
        for k in 1..=1500 {
            let t = k as f64 * dt;
            est.predict([0.0; 3], dt);
            if k % 2 == 0 {
                est.correct([0.0, 0.0, 1.0 - 0.25 * t * t], t);
            }
        }
        let t = 1500.0 * dt;
        assert!(
            (est.velocity()[2] + 0.5 * t).abs() < 0.02,
            "{:?}",
            est.velocity()
        );
    }

    #[test]
    fn old_or_nan_fixes_are_ignored() {
        let mut est = PositionEstimator::new([0.0; 3], EstimatorNoise::default());
        assert!(est.correct([0.0; 3], 1.0));
        assert!(!est.correct([5.0; 3], 1.0));
        assert!(!est.correct([f64::NAN, 0.0, 0.0], 2.0));
        assert!(est.position()[0].abs() < 1e-9);
    }

    #[test]
    fn level_hover_thrust_cancels_gravity() {
        let a = thrust_acceleration(&AttitudeTrig::new([0.0; 3]), 1.6 * 9.81, 1.6, 9.81);
        assert!(a.iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn euler_rates_equal_body_rates_when_level() {
        assert_eq!(
            euler_rates(&AttitudeTrig::new([0.0; 3]), [0.1, 0.2, 0.3]),
            [0.1, 0.2, 0.3]
        );
    }
}
