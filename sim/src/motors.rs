//! Motors and rotors: first-order speed response, thrust with coaxial interference, and the
//! torques they put on the body. All geometry and coefficients come from the [`Airframe`].

use nalgebra::Vector3;
use octoftc_hal::{Airframe, MOTORS};

/// Per-motor constants read once from the [`Airframe`] (no trigonometry per step).
#[derive(Debug, Clone, PartialEq)]
pub struct RotorModel {
    /// Motor positions in the body frame, m (x forward, y left), from `Airframe::motor_position`.
    pub x: [f64; MOTORS],
    pub y: [f64; MOTORS],
    /// Sign of each motor's reaction torque about body +z (`Spin::yaw_sign`).
    pub yaw_sign: [f64; MOTORS],
    /// Index (0-based) of each motor's coaxial partner (`Airframe::pair_of`).
    pub pair: [usize; MOTORS],
    /// Thrust coefficient Kf, N s^2/rad^2.
    pub kf: f64,
    /// Drag-torque coefficient Kt, N m s^2/rad^2.
    pub kt: f64,
    /// Coaxial efficiency alpha of a pair with both motors equal.
    pub alpha: f64,
    /// Shape factor S.
    pub shape: f64,
}

/// Total rotor thrust (along body +z) and torque (body frame) of all motors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RotorWrench {
    /// Total thrust, N, along body +z.
    pub thrust_n: f64,
    /// Torque [roll, pitch, yaw], N m, body frame.
    pub torque_nm: Vector3<f64>,
    /// Each motor's share of the thrust after coaxial interference, N.
    pub motor_thrust_n: [f64; MOTORS],
}

impl RotorModel {
    pub fn new(airframe: &Airframe) -> Self {
        let mut x = [0.0; MOTORS];
        let mut y = [0.0; MOTORS];
        let mut yaw_sign = [0.0; MOTORS];
        let mut pair = [0; MOTORS];
        for i in 0..MOTORS {
            [x[i], y[i]] = airframe.motor_position(i);
            yaw_sign[i] = airframe.motors[i].spin.yaw_sign();
            pair[i] = airframe.pair_of(i);
        }
        RotorModel {
            x,
            y,
            yaw_sign,
            pair,
            kf: airframe.thrust_coeff,
            kt: airframe.drag_coeff,
            alpha: airframe.coaxial_efficiency,
            shape: airframe.shape_factor,
        }
    }

    /// Coaxial efficiency of a pair whose motors give free-air thrusts `fi` and `fj`:
    /// `1 - (1 - alpha) * 2 min(fi, fj) / (fi + fj)`; alpha when both are equal, 1 when one
    /// is stopped (no wake interaction).
    pub fn pair_efficiency(&self, fi: f64, fj: f64) -> f64 {
        let sum = fi + fj;
        if sum <= 0.0 {
            return 1.0;
        }
        1.0 - (1.0 - self.alpha) * 2.0 * fi.min(fj) / sum
    }

    /// Thrust and torques for rotor speeds `w` (rad/s) and effectiveness `l`.
    /// Per motor `F_i = l_i Kf w_i^2`; the pair (i, j) delivers `alpha_eff (F_i + F_j) S`, shared
    /// in proportion (`F_i' = alpha_eff S F_i`); roll = sum y_i F_i', pitch = sum -x_i F_i',
    /// yaw = sum yaw_sign_i l_i Kt w_i^2.
    pub fn wrench(&self, w: &[f64; MOTORS], l: &[f64; MOTORS]) -> RotorWrench {
        let mut f = [0.0; MOTORS];
        for i in 0..MOTORS {
            f[i] = l[i] * self.kf * w[i] * w[i];
        }
        let mut fp = [0.0; MOTORS];
        for i in 0..MOTORS {
            let j = self.pair[i];
            if i < j {
                let k = self.pair_efficiency(f[i], f[j]) * self.shape;
                fp[i] = k * f[i];
                fp[j] = k * f[j];
            }
        }
        let mut thrust = 0.0;
        let mut roll = 0.0;
        let mut pitch = 0.0;
        let mut yaw = 0.0;
        for i in 0..MOTORS {
            thrust += fp[i];
            roll += self.y[i] * fp[i];
            pitch -= self.x[i] * fp[i];
            yaw += self.yaw_sign[i] * l[i] * w[i] * w[i];
        }
        yaw *= self.kt;
        RotorWrench {
            thrust_n: thrust,
            torque_nm: Vector3::new(roll, pitch, yaw),
            motor_thrust_n: fp,
        }
    }

    /// Speed of every motor that holds `weight_n` with all eight motors healthy and equal:
    /// `8 alpha S Kf w^2 = weight`.
    pub fn hover_speed_rad_s(&self, weight_n: f64) -> f64 {
        (weight_n / (MOTORS as f64 * self.alpha * self.shape * self.kf)).sqrt()
    }
}

/// The eight motors' speeds and health, with the first-order speed response
/// `w' = (w_target - w) / tau`, solved exactly over each physics step.
#[derive(Debug, Clone, PartialEq)]
pub struct MotorBank {
    /// Rotor speeds, rad/s.
    pub speed: [f64; MOTORS],
    /// Effectiveness l_i of the propeller: 1 healthy, 0 gone.
    pub effectiveness: [f64; MOTORS],
    /// Whether the ESC drives the motor (false after a stop: it freewheels).
    pub driven: [bool; MOTORS],
    max_speed: f64,
    /// exp(-dt / (2 tau)) and exp(-dt / tau).
    decay_half: f64,
    decay_full: f64,
    /// `Kt / I_rotor`: spin-down rate of an unpowered rotor, 1/rad.
    drag_over_inertia: f64,
    dt: f64,
}

/// Rotor speeds at the three RK4 stage times of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageSpeeds {
    pub start: [f64; MOTORS],
    pub mid: [f64; MOTORS],
    pub end: [f64; MOTORS],
}

impl MotorBank {
    pub fn new(airframe: &Airframe, dt: f64) -> Self {
        let tau = airframe.motor_time_constant_s;
        MotorBank {
            speed: [0.0; MOTORS],
            effectiveness: [1.0; MOTORS],
            driven: [true; MOTORS],
            max_speed: airframe.max_motor_speed_rad_s(),
            decay_half: (-0.5 * dt / tau).exp(),
            decay_full: (-dt / tau).exp(),
            drag_over_inertia: airframe.drag_coeff / airframe.rotor_inertia_kg_m2,
            dt,
        }
    }

    /// Largest rotor speed, rad/s.
    pub fn max_speed(&self) -> f64 {
        self.max_speed
    }

    /// Speed a motor is heading for under `command` (rad/s): the command clamped to
    /// [0, max speed]; a dead motor (l = 0) has no drive torque and heads for 0.
    pub fn target(&self, i: usize, command: f64) -> f64 {
        if self.effectiveness[i] <= 0.0 || !self.driven[i] {
            0.0
        } else {
            command.clamp(0.0, self.max_speed)
        }
    }

    /// Speeds at the start, middle and end of the coming step under `command`, from the exact
    /// solution `w(t) = target + (w0 - target) exp(-t / tau)` for a driven motor. A dead motor
    /// has no drive torque: it freewheels down under its own drag, `I w' = -Kt w^2`, exactly
    /// `w(t) = w0 / (1 + w0 t Kt / I)` (about a second for a 12-inch propeller, not the
    /// driven motor's 30 ms).
    pub fn stage_speeds(&self, command: &[f64; MOTORS]) -> StageSpeeds {
        let mut s = StageSpeeds {
            start: self.speed,
            mid: [0.0; MOTORS],
            end: [0.0; MOTORS],
        };
        for (i, &c) in command.iter().enumerate() {
            if self.effectiveness[i] <= 0.0 || !self.driven[i] {
                let w = self.speed[i].max(0.0);
                s.mid[i] = w / (1.0 + w * 0.5 * self.dt * self.drag_over_inertia);
                s.end[i] = w / (1.0 + w * self.dt * self.drag_over_inertia);
                continue;
            }
            let target = self.target(i, c);
            let d = self.speed[i] - target;
            s.mid[i] = target + d * self.decay_half;
            s.end[i] = target + d * self.decay_full;
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pair_efficiency_is_alpha_for_equal_motors_and_one_for_a_stopped_partner() {
        let r = RotorModel::new(&Airframe::paper());
        assert!((r.pair_efficiency(2.0, 2.0) - r.alpha).abs() < 1e-15);
        assert_eq!(r.pair_efficiency(2.0, 0.0), 1.0);
        assert_eq!(r.pair_efficiency(0.0, 2.0), 1.0);
        assert_eq!(r.pair_efficiency(0.0, 0.0), 1.0);
        let mid = r.pair_efficiency(2.0, 1.0);
        assert!(mid > r.alpha && mid < 1.0);
    }

    #[test]
    fn equal_speeds_give_pure_thrust_alpha_kf_s() {
        let a = Airframe::paper();
        let r = RotorModel::new(&a);
        let w = [300.0; MOTORS];
        let out = r.wrench(&w, &[1.0; MOTORS]);
        let expected = 8.0 * a.coaxial_efficiency * a.shape_factor * a.thrust_coeff * 300.0 * 300.0;
        assert!((out.thrust_n - expected).abs() < 1e-12);
        assert!(out.torque_nm.norm() < 1e-12, "{:?}", out.torque_nm);
    }

    #[test]
    fn motor_speed_reaches_63_percent_after_one_time_constant() {
        let a = Airframe::paper();
        let dt = 1e-3;
        let mut m = MotorBank::new(&a, dt);
        let cmd = [200.0; MOTORS];
        let steps = (a.motor_time_constant_s / dt).round() as usize;
        for _ in 0..steps {
            m.speed = m.stage_speeds(&cmd).end;
        }
        let ratio = m.speed[0] / 200.0;
        assert!((ratio - (1.0 - (-1f64).exp())).abs() < 1e-9, "{ratio}");
    }

    #[test]
    fn commands_are_clamped_to_the_speed_range() {
        let a = Airframe::paper();
        let m = MotorBank::new(&a, 1e-3);
        assert_eq!(m.target(0, 1e6), a.max_motor_speed_rad_s());
        assert_eq!(m.target(0, -5.0), 0.0);
    }
}
