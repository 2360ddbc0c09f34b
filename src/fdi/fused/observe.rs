//! Stage 1's body side, the fused detector's part: the body residual (the measured motion
//! against the wrench the modelled forces give), with the reactions of the rotors the model
//! drives and of those that slow whatever their command, and the uncertainty where the model
//! is unsure (lone rotors in clean air, yaw beyond what the drag of a set explains).

use super::isolation::{self, Signatures};
use super::model::LAGS;
use super::residual::{BodyResidual, MotorResidual, Wrench};
use super::{decision, rss, FusedFdi};
use crate::fdi::{FaultClass, FdiInput};
use octoftc_hal::MOTORS;

impl FusedFdi {
    /// The body residual: the measured motion against the wrench the modelled forces give,
    /// with the rotors' reactions, and its uncertainty where the model is unsure.
    pub(super) fn observe_body(
        &mut self,
        input: &FdiInput,
        motor: &[MotorResidual; MOTORS],
        forces: &[[f64; MOTORS]; LAGS],
        expected: &[Wrench; LAGS],
        sig: &Signatures,
        stepped: usize,
    ) -> BodyResidual {
        let reaction = self.modelled_reaction();
        // A rotor that slows whatever its command (declared stopped, or slowing now) puts the
        // reaction of its deceleration on the body: an ESC braking at its current limit, a
        // seized rotor's momentum, ten times a drag torque. Its telemetry measures it.
        self.measure_rotor_accel(input, motor);
        let braking = self.braking_reaction(motor);
        let lone = self.lone_rotor_variance(forces);
        let mut body = self.body.update(
            input.imu,
            expected,
            reaction,
            braking,
            input.airborne,
            stepped > 1,
        );
        for k in 0..3 {
            body.sigma[k] = (body.sigma[k].powi(2) + lone[k]).sqrt();
        }
        widen_yaw_beyond_drag(&mut body, sig);
        body
    }

    /// The yaw reaction of the healthy rotors' modelled accelerations, N m.
    fn modelled_reaction(&self) -> f64 {
        (0..MOTORS)
            .filter(|&i| !self.status.failed[i])
            .map(|i| {
                let m = &self.models.motors[i];
                self.airframe.motors[i].spin.yaw_sign()
                    * self.airframe.rotor_inertia_kg_m2
                    * 0.5
                    * (m.accel[0] + m.accel[1])
            })
            .sum()
    }

    /// Each rotor's measured acceleration between its last two fresh speed samples.
    fn measure_rotor_accel(&mut self, input: &FdiInput, motor: &[MotorResidual; MOTORS]) {
        for i in 0..MOTORS {
            let r = &motor[i];
            if r.new_sample && r.speed_rad_s.is_finite() {
                let (t0, w0) = self.last_speed[i];
                let h = input.esc[i].time_s - t0;
                self.measured_accel[i] = if h > 0.0 && w0.is_finite() {
                    (r.speed_rad_s - w0) / h
                } else {
                    0.0
                };
                self.last_speed[i] = (input.esc[i].time_s, r.speed_rad_s);
            }
        }
    }

    /// The yaw reaction of the rotors that slow whatever their command, from their measured
    /// deceleration, N m.
    fn braking_reaction(&self, motor: &[MotorResidual; MOTORS]) -> f64 {
        (0..MOTORS)
            .filter(|&i| {
                (self.status.failed[i]
                    && self.decision.motors[i].failed_class == FaultClass::RotorStopped)
                    || decision::rotor_slows(&motor[i], self.config.suspect_z)
            })
            .map(|i| {
                self.airframe.motors[i].spin.yaw_sign()
                    * self.airframe.rotor_inertia_kg_m2
                    * self.measured_accel[i].min(0.0)
            })
            .sum()
    }

    /// The variance (thrust, roll, pitch) of the lone rotors' uncertain share of force.
    fn lone_rotor_variance(&self, forces: &[[f64; MOTORS]; LAGS]) -> Wrench {
        // A rotor whose partner is declared works in clean air; how much more it gives than
        // with its partner turning (the partner still spinning down, the lower rotor's larger
        // loss) the model does not know: that share of its force is uncertain.
        let mut lone = Wrench::zeros();
        for j in 0..MOTORS {
            if !self.status.failed[j] && self.status.failed[self.airframe.pair_of(j)] {
                let f = self.config.lone_rotor_share * 0.5 * (forces[0][j] + forces[1][j]);
                let c = self.arms[j];
                for k in 0..3 {
                    lone[k] += (c[k] * f).powi(2);
                }
            }
        }
        lone
    }
}

/// Yaw beyond what losing any four motors' drag could explain is a reaction the model does
/// not have (a seized rotor's momentum dumped into the body, an ESC braking at its current
/// limit): the excess is yaw's uncertainty, not evidence against a set.
fn widen_yaw_beyond_drag(body: &mut BodyResidual, sig: &Signatures) {
    let mut drags: [f64; MOTORS] = std::array::from_fn(|i| sig.alone[i][3].abs());
    drags.sort_by(|a, b| b.total_cmp(a));
    let explainable: f64 = drags[..isolation::MAX_SET].iter().sum();
    let excess = (body.e[3].abs() - explainable).max(0.0);
    body.sigma[3] = rss(body.sigma[3], excess);
}
