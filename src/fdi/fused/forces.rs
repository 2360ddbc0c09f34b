//! Stage 1's modelled forces: each motor's force under each lag hypothesis, the wrench the
//! pairs give with their coaxial interaction, and each motor's signature for the isolation.

use super::isolation::Signatures;
use super::model::LAGS;
use super::residual::{MotorResidual, Wrench};
use super::FusedFdi;
use crate::fdi::FaultClass;
use octoftc_hal::MOTORS;

impl FusedFdi {
    /// Each motor's modelled force under each hypothesis (N) into `forces`, each motor's
    /// signature into `sig`; returns the wrench they should give.
    pub(super) fn forces(
        &self,
        motor: &[MotorResidual; MOTORS],
        forces: &mut [[f64; MOTORS]; LAGS],
        sig: &mut Signatures,
    ) -> [Wrench; LAGS] {
        let a = &self.airframe;
        let w_max = self.models.max_speed();
        *forces = [[0.0; MOTORS]; LAGS];
        let mut expected = [Wrench::zeros(); LAGS];
        *sig = Signatures::default();
        let alpha = a.coaxial_efficiency;
        for i in 0..MOTORS {
            let m = &self.models.motors[i];
            let r = &motor[i];
            let rpm_ok = self.decision.motors[i].rpm_trusted;
            if self.status.failed[i] {
                // A stopped rotor still gives thrust while it spins down: what its measured
                // speed gives, if known. A lost propeller gives none.
                let f = if self.decision.motors[i].failed_class == FaultClass::RotorStopped
                    && r.fresh
                    && rpm_ok
                    && r.speed_rad_s.is_finite()
                {
                    let w = r.speed_rad_s.clamp(0.0, w_max);
                    a.thrust_coeff * w * w
                } else {
                    0.0
                };
                for h in 0..LAGS {
                    forces[h][i] = f;
                }
                continue;
            }
            // A rotor measured faster than any lag allows (freewheeling after its command
            // dropped, before it is declared) gives the thrust of its speed.
            let excess = if r.fresh && rpm_ok && r.speed_known && r.z_fast > self.config.suspect_z {
                (r.speed_rad_s.min(w_max) - r.model_hi).max(0.0)
            } else {
                0.0
            };
            let l = self.status.effectiveness[i];
            for h in 0..LAGS {
                let w = m.speed[h] + excess;
                forces[h][i] = l * a.thrust_coeff * w * w;
            }
        }
        // `pair_thrust` is symmetric to the bit in its rotors: once per pair (partner first).
        let (mut pairs, mut wholes) = ([[0.0; MOTORS]; LAGS], [0.0; MOTORS]);
        for i in (0..MOTORS).filter(|&i| a.pair_of(i) > i) {
            let j = a.pair_of(i);
            for h in 0..LAGS {
                pairs[h][i] = pair_thrust(alpha, forces[h][i], forces[h][j]);
                pairs[h][j] = pairs[h][i];
            }
            let mean = |k: usize| 0.5 * (forces[0][k] + forces[1][k]);
            wholes[i] = pair_thrust(alpha, mean(i), mean(j));
            wholes[j] = wholes[i];
        }
        for i in 0..MOTORS {
            let j = a.pair_of(i);
            // Thrust and arm torques per N of free-air force (the pair shares its arm).
            let arm = self.arms[i];
            let f = 0.5 * (forces[0][i] + forces[1][i]);
            let fj = 0.5 * (forces[0][j] + forces[1][j]);
            for h in 0..LAGS {
                let (fi, fj) = (forces[h][i], forces[h][j]);
                // Each rotor's part of its pair's thrust (the pair's shared arm makes the
                // split matter for yaw only, which the interaction does not touch).
                let part = if fi + fj > 0.0 {
                    pairs[h][i] * fi / (fi + fj)
                } else {
                    0.0
                };
                for k in 0..3 {
                    expected[h][k] += arm[k] * part;
                }
                if !self.status.failed[i] {
                    // An unpowered rotor's drag slows the rotor, not the body.
                    expected[h][3] += self.columns[i][3] * fi;
                }
            }
            if !self.status.failed[i] {
                // Losing the whole of motor i's force: with its partner turning on, the pair
                // gives what the partner gives alone; with the partner lost in the same set,
                // i's part of the pair's thrust.
                let mut with = Wrench::zeros();
                let mut alone = Wrench::zeros();
                let whole = wholes[i];
                let own = if f + fj > 0.0 {
                    whole * f / (f + fj)
                } else {
                    0.0
                };
                for k in 0..3 {
                    with[k] = -arm[k] * (whole - pair_thrust(alpha, 0.0, fj));
                    alone[k] = -arm[k] * own;
                }
                with[3] = -self.columns[i][3] * f;
                alone[3] = with[3];
                sig.with_partner[i] = with;
                sig.alone[i] = alone;
            }
        }
        expected
    }
}

/// Free-air thrusts `fi`, `fj` (N) of a coaxial pair turned into the thrust the pair gives:
/// the wakes' interaction costs `(1 - alpha)` of the force the two rotors share, `2 min(fi,
/// fj)`: `alpha (fi + fj)` for equal rotors (the airframe's coaxial efficiency, eq. 5), the
/// whole `fi` of a rotor whose partner is stopped (clean air, as the allocator assumes). The
/// nominal model's interpolation between the two ends; the plant's rotors differ by level.
pub fn pair_thrust(alpha: f64, fi: f64, fj: f64) -> f64 {
    fi.max(0.0) + fj.max(0.0) - 2.0 * (1.0 - alpha) * fi.max(0.0).min(fj.max(0.0))
}

#[cfg(test)]
mod tests {
    use super::pair_thrust;

    #[test]
    fn a_coaxial_pair_of_equal_rotors_gives_alpha_of_their_sum() {
        // Eq. 5's coaxial efficiency: two equal rotors give alpha (f + f).
        let (alpha, f) = (0.8, 3.0);
        assert!((pair_thrust(alpha, f, f) - alpha * 2.0 * f).abs() < 1e-12);
    }

    #[test]
    fn a_rotor_whose_partner_is_stopped_gives_its_clean_air_thrust() {
        assert_eq!(pair_thrust(0.8, 3.0, 0.0), 3.0);
        assert_eq!(pair_thrust(0.8, 0.0, 2.5), 2.5);
    }

    #[test]
    fn the_pair_loses_the_interaction_on_the_force_the_rotors_share() {
        // 4 N and 1 N: they share 2 x 1 N, of which (1 - alpha) is lost.
        let v = pair_thrust(0.8, 4.0, 1.0);
        assert!((v - (5.0 - 0.2 * 2.0)).abs() < 1e-12, "{v}");
        // Negative forces (a model's reading below zero) count as none.
        assert_eq!(pair_thrust(0.8, 4.0, -1.0), 4.0);
    }

    #[test]
    fn a_pair_gives_the_same_bits_whichever_rotor_comes_first() {
        // `forces` computes it once per pair on that.
        let v = [0.0, -0.0, -1.0, 1e-300, 0.3, 2.5, 3.0, 7.25, f64::MAX];
        for &fi in &v {
            for &fj in &v {
                let (a, b) = (pair_thrust(0.77, fi, fj), pair_thrust(0.77, fj, fi));
                assert_eq!(a.to_bits(), b.to_bits(), "{fi} {fj}");
            }
        }
    }
}
