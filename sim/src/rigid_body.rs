//! Full nonlinear rigid body: earth-frame position and velocity (z up), attitude as a unit
//! quaternion (body to earth), body rates, integrated with classical RK4.
//!
//! Newton-Euler:
//! - `p' = v`
//! - `v' = F / m` (F: total earth-frame force, gravity included by the caller)
//! - `q' = q * (0, omega) / 2`
//! - `J omega' = tau - omega x (J omega)` (tau: body-frame torque)

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Forces and torques acting on the body at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    /// Total force, N, earth frame (gravity included).
    pub force_earth: Vector3<f64>,
    /// Total torque about the centre of mass, N m, body frame.
    pub torque_body: Vector3<f64>,
}

/// The point within an RK4 step at which a wrench is evaluated (inputs that vary along a step,
/// such as the motor speeds, are evaluated there).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// Start of the step.
    Start,
    /// Middle of the step.
    Mid,
    /// End of the step.
    End,
}

/// Kinematic state of the rigid body.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    /// Position of the centre of mass, m, earth frame (z up).
    pub position: Vector3<f64>,
    /// Velocity, m/s, earth frame.
    pub velocity: Vector3<f64>,
    /// Attitude: rotation from body to earth.
    pub attitude: UnitQuaternion<f64>,
    /// Body angular rates [p, q, r], rad/s.
    pub rates: Vector3<f64>,
}

impl Default for RigidBody {
    fn default() -> Self {
        RigidBody {
            position: Vector3::zeros(),
            velocity: Vector3::zeros(),
            attitude: UnitQuaternion::identity(),
            rates: Vector3::zeros(),
        }
    }
}

/// Mass properties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassProperties {
    pub mass_kg: f64,
    /// Principal inertia [Ixx, Iyy, Izz], kg m^2 (body axes are principal axes).
    pub inertia: Vector3<f64>,
}

/// State as integrated inside a step: the quaternion is not renormalised between stages.
#[derive(Debug, Clone, Copy)]
struct Raw {
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: Quaternion<f64>,
    w: Vector3<f64>,
}

impl Raw {
    fn offset(&self, d: &Raw, h: f64) -> Raw {
        Raw {
            p: self.p + d.p * h,
            v: self.v + d.v * h,
            q: self.q + d.q * h,
            w: self.w + d.w * h,
        }
    }

    fn body(&self) -> RigidBody {
        RigidBody {
            position: self.p,
            velocity: self.v,
            attitude: UnitQuaternion::new_normalize(self.q),
            rates: self.w,
        }
    }
}

fn derivative(x: &Raw, body: &RigidBody, wrench: &Wrench, mp: &MassProperties) -> Raw {
    let w = x.w;
    let j = mp.inertia;
    let jw = j.component_mul(&w);
    let wdot = (wrench.torque_body - w.cross(&jw)).component_div(&j);
    let qdot = x.q * Quaternion::new(0.0, w.x, w.y, w.z) * 0.5;
    Raw {
        p: body.velocity,
        v: wrench.force_earth / mp.mass_kg,
        q: qdot,
        w: wdot,
    }
}

impl RigidBody {
    /// Advances the state by `dt` seconds with classical RK4. `wrench(stage, state)` gives the
    /// forces at a stage; it is called four times (Start, Mid, Mid, End).
    pub fn rk4_step<F>(&mut self, dt: f64, mp: &MassProperties, mut wrench: F)
    where
        F: FnMut(Stage, &RigidBody) -> Wrench,
    {
        let x0 = Raw {
            p: self.position,
            v: self.velocity,
            q: *self.attitude.quaternion(),
            w: self.rates,
        };
        let b1 = *self;
        let k1 = derivative(&x0, &b1, &wrench(Stage::Start, &b1), mp);
        let x2 = x0.offset(&k1, 0.5 * dt);
        let b2 = x2.body();
        let k2 = derivative(&x2, &b2, &wrench(Stage::Mid, &b2), mp);
        let x3 = x0.offset(&k2, 0.5 * dt);
        let b3 = x3.body();
        let k3 = derivative(&x3, &b3, &wrench(Stage::Mid, &b3), mp);
        let x4 = x0.offset(&k3, dt);
        let b4 = x4.body();
        let k4 = derivative(&x4, &b4, &wrench(Stage::End, &b4), mp);
        let h = dt / 6.0;
        self.position = x0.p + (k1.p + (k2.p + k3.p) * 2.0 + k4.p) * h;
        self.velocity = x0.v + (k1.v + (k2.v + k3.v) * 2.0 + k4.v) * h;
        self.attitude =
            UnitQuaternion::new_normalize(x0.q + (k1.q + (k2.q + k3.q) * 2.0 + k4.q) * h);
        self.rates = x0.w + (k1.w + (k2.w + k3.w) * 2.0 + k4.w) * h;
    }

    /// ZYX Euler angles [roll phi, pitch theta, yaw psi], rad (R = Rz(psi) Ry(theta) Rx(phi)).
    pub fn euler(&self) -> [f64; 3] {
        let (r, p, y) = self.attitude.euler_angles();
        [r, p, y]
    }

    /// `attitude * (0, 0, thrust)` plus `gravity` (earth frame, x and y zero): nalgebra's
    /// rotation (`t = 2 v x u`, then `u + w t + v x t`) without the products of `u`'s zero
    /// components. Those change only the sign of a zero, which adding the gravity's `+0` x and
    /// y sets again, so every bit is the same, for a third of the arithmetic.
    pub fn thrust_plus_gravity(&self, thrust: f64, gravity: &Vector3<f64>) -> Vector3<f64> {
        let q = self.attitude.quaternion();
        let (i, j, k, w) = (q.i, q.j, q.k, q.w);
        let (tx, ty) = (j * thrust * 2.0, -(i * thrust) * 2.0);
        Vector3::new(tx * w - k * ty, ty * w + k * tx, (i * ty - j * tx) + thrust) + gravity
    }

    /// Cosine of the tilt: earth-z component of the body z axis (cos phi cos theta).
    pub fn cos_tilt(&self) -> f64 {
        let q = self.attitude.quaternion();
        1.0 - 2.0 * (q.i * q.i + q.j * q.j)
    }

    /// Angular momentum, N m s, body frame.
    pub fn angular_momentum_body(&self, mp: &MassProperties) -> Vector3<f64> {
        mp.inertia.component_mul(&self.rates)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mp() -> MassProperties {
        MassProperties {
            mass_kg: 1.6,
            inertia: Vector3::new(0.042, 0.05, 0.075),
        }
    }

    fn free(_: Stage, _: &RigidBody) -> Wrench {
        Wrench {
            force_earth: Vector3::zeros(),
            torque_body: Vector3::zeros(),
        }
    }

    #[test]
    fn torque_free_spinning_body_keeps_its_angular_momentum_and_energy_over_10_s() {
        let mp = mp();
        let mut b = RigidBody {
            rates: Vector3::new(1.0, 0.5, 2.0),
            ..Default::default()
        };
        let l0_earth = b.attitude * b.angular_momentum_body(&mp);
        let e0 = 0.5 * b.rates.dot(&b.angular_momentum_body(&mp));
        for _ in 0..10_000 {
            b.rk4_step(1e-3, &mp, free);
        }
        let l_body = b.angular_momentum_body(&mp);
        let l_earth = b.attitude * l_body;
        let e = 0.5 * b.rates.dot(&l_body);
        let rel = |a: f64, b: f64| (a - b).abs() / b.abs();
        assert!(rel(l_body.norm(), l0_earth.norm()) < 1e-6);
        // In the earth frame the vector itself is conserved, which also checks the attitude.
        assert!((l_earth - l0_earth).norm() / l0_earth.norm() < 1e-6);
        assert!(rel(e, e0) < 1e-6);
        assert!((b.attitude.quaternion().norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn constant_rate_about_one_axis_gives_the_exact_angle() {
        let mp = mp();
        let mut b = RigidBody {
            rates: Vector3::new(0.0, 0.0, 0.5),
            ..Default::default()
        };
        for _ in 0..1000 {
            b.rk4_step(1e-3, &mp, free);
        }
        let [r, p, y] = b.euler();
        assert!(r.abs() < 1e-12 && p.abs() < 1e-12);
        assert!((y - 0.5).abs() < 1e-10, "yaw {y}");
    }

    #[test]
    fn constant_force_gives_the_exact_parabola() {
        let mp = mp();
        let mut b = RigidBody::default();
        for _ in 0..1000 {
            b.rk4_step(1e-3, &mp, |_, _| Wrench {
                force_earth: Vector3::new(0.0, 0.0, -1.6 * 9.81),
                torque_body: Vector3::zeros(),
            });
        }
        assert!((b.position.z + 0.5 * 9.81).abs() < 1e-9);
        assert!((b.velocity.z + 9.81).abs() < 1e-9);
    }

    #[test]
    fn the_thrust_with_gravity_has_the_bits_of_the_full_rotation() {
        let gravity = Vector3::new(0.0, 0.0, -15.7);
        let angles = [0.0, -0.0, 1e-9, -0.3, 0.7, 1.5, -2.9, 3.1];
        for &r in &angles {
            for &p in &angles {
                for &y in &angles {
                    let b = RigidBody {
                        attitude: UnitQuaternion::from_euler_angles(r, p, y),
                        ..Default::default()
                    };
                    for t in [0.0, -0.0, 1e-12, 3.25, 15.7, 40.0] {
                        let full = b.attitude * Vector3::new(0.0, 0.0, t) + gravity;
                        let fast = b.thrust_plus_gravity(t, &gravity);
                        for k in 0..3 {
                            assert_eq!(full[k].to_bits(), fast[k].to_bits(), "{r} {p} {y} {t}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn euler_angles_follow_zyx_with_z_up() {
        let q = UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3);
        let b = RigidBody {
            attitude: q,
            ..Default::default()
        };
        let [r, p, y] = b.euler();
        assert!((r - 0.1).abs() < 1e-12 && (p + 0.2).abs() < 1e-12 && (y - 0.3).abs() < 1e-12);
        assert!((b.cos_tilt() - 0.1f64.cos() * 0.2f64.cos()).abs() < 1e-12);
        // A positive roll turns body +y towards earth +z (right-hand rule about +x).
        let roll = UnitQuaternion::from_euler_angles(0.3, 0.0, 0.0);
        assert!((roll * Vector3::y()).z > 0.0);
    }
}
