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

/// The upper and lower rotors' coaxial efficiencies of a pair whose mean is `alpha` and whose
/// lower rotor has `lower_ratio` of the upper's efficiency (the upper at most 1, the mean kept).
pub fn level_efficiencies(alpha: f64, lower_ratio: f64) -> [f64; 2] {
    let upper = (2.0 * alpha / (1.0 + lower_ratio)).min(1.0);
    [upper, (2.0 * alpha - upper).min(upper)]
}

/// As [`pair_thrust`], each rotor with its own efficiency (`ai` for the rotor giving free-air
/// `fi`, `aj` for its partner): each loses `(1 - a)` of its force in the share of the pair's
/// force the two have in common, `2 min(fi, fj) / (fi + fj)`. Equal efficiencies give
/// [`pair_thrust`].
pub fn pair_thrust_by_level(ai: f64, aj: f64, fi: f64, fj: f64) -> f64 {
    let (fi, fj) = (fi.max(0.0), fj.max(0.0));
    let sum = fi + fj;
    if sum <= 0.0 {
        return 0.0;
    }
    let common = 2.0 * fi.min(fj) / sum;
    sum - common * ((1.0 - ai) * fi + (1.0 - aj) * fj)
}

/// The share of a rotor's modelled force `fi` that is lost, from the share `theta` a fit of its
/// linear signature gives (the body's deficit over what losing the whole of it would cost the
/// pair on the symmetric model, [`pair_thrust`] with `alpha`), read with each rotor's own
/// efficiency (`own`, `partner`). The pair's interaction eases as one rotor weakens, and eases
/// the lower rotor's wake loss more than the upper's: the body misses less than `theta` of a
/// damaged lower rotor's whole loss and more of an upper one's. The deficit grows with the
/// share, so it is inverted by bisection. `theta` at or above 1 (a whole loss), a partner
/// giving nothing (no interaction) or no modelled force: `theta` as it is.
pub fn share_by_level(theta: f64, alpha: f64, own: f64, partner: f64, fi: f64, fj: f64) -> f64 {
    let whole = pair_thrust(alpha, fi, fj) - pair_thrust(alpha, 0.0, fj);
    if !(theta.is_finite() && theta > 0.0 && theta < 1.0 && fi > 0.0 && fj > 0.0 && whole > 0.0) {
        return theta;
    }
    let deficit = |s: f64| {
        pair_thrust_by_level(own, partner, fi, fj)
            - pair_thrust_by_level(own, partner, (1.0 - s) * fi, fj)
    };
    let target = theta * whole;
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    // 30 halvings: 1e-9 of the share.
    for _ in 0..30 {
        let mid = 0.5 * (lo + hi);
        if deficit(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

#[cfg(test)]
mod tests {
    use super::{level_efficiencies, pair_thrust, pair_thrust_by_level, share_by_level};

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

    #[test]
    fn level_efficiencies_keep_the_pair_s_mean() {
        let [u, l] = level_efficiencies(0.8, 0.8);
        // 2 * 0.8 / 1.8 and 1.6 - 0.8889.
        assert!((u - 0.888_888_888_9).abs() < 1e-9 && (l - 0.711_111_111_1).abs() < 1e-9);
        assert_eq!(level_efficiencies(0.85, 1.0), [0.85, 0.85]);
        // The upper rotor at most 1.
        assert_eq!(level_efficiencies(0.9, 0.5), [1.0, 0.8]);
    }

    #[test]
    fn a_pair_by_level_with_equal_efficiencies_is_the_symmetric_pair() {
        for (fi, fj) in [(3.0, 3.0), (4.0, 1.0), (0.0, 2.5), (1.5, 0.0)] {
            let d = pair_thrust_by_level(0.8, 0.8, fi, fj) - pair_thrust(0.8, fi, fj);
            assert!(d.abs() < 1e-12, "{fi} {fj}");
        }
        // Equal rotors: each loses its own (1 - a): 0.9 x 3 + 0.7 x 3.
        assert!((pair_thrust_by_level(0.9, 0.7, 3.0, 3.0) - 4.8).abs() < 1e-12);
    }

    #[test]
    fn a_damaged_lower_rotor_s_share_is_more_than_the_linear_fit_says() {
        // Equal rotors of f, alpha 0.8, lower/upper 0.8 (0.8889 / 0.7111). Half the lower
        // rotor's force lost: the pair gives, by hand, f (0.5 + 1) less (2 x 0.5 / 1.5) of
        // (0.1111 f + 0.2889 x 0.5 f) = 1.5 f - 0.6667 x 0.2556 f = 1.3296 f, of 1.6 f: a
        // deficit of 0.2704 f. Losing the whole of it costs (2 x 0.8 - 1) f = 0.6 f on the
        // symmetric model, so the linear fit says 0.2704 / 0.6 = 0.4507.
        let f = 3.0;
        let [u, l] = level_efficiencies(0.8, 0.8);
        let theta = 0.270_370_370_4 / 0.6;
        let s = share_by_level(theta, 0.8, l, u, f, f);
        assert!((s - 0.5).abs() < 1e-6, "{s}");
        // The upper rotor's half: 1.5 f - 0.6667 (0.1111 x 0.5 + 0.2889) f = 1.2704 f, a
        // deficit of 0.3296 f, read 0.5494 by the fit: its share is less.
        let theta = 0.329_629_629_6 / 0.6;
        let s = share_by_level(theta, 0.8, u, l, f, f);
        assert!((s - 0.5).abs() < 1e-6, "{s}");
    }

    #[test]
    fn equal_efficiencies_and_equal_rotors_leave_the_share_as_fitted() {
        for theta in [0.05, 0.3, 0.5, 0.77, 0.99] {
            let s = share_by_level(theta, 0.85, 0.85, 0.85, 2.0, 2.0);
            assert!((s - theta).abs() < 1e-6, "{theta}: {s}");
        }
    }

    #[test]
    fn a_whole_loss_a_stopped_partner_and_no_force_are_left_as_fitted() {
        assert_eq!(share_by_level(1.0, 0.8, 0.71, 0.89, 3.0, 3.0), 1.0);
        assert_eq!(share_by_level(0.4, 0.8, 0.71, 0.89, 3.0, 0.0), 0.4);
        assert_eq!(share_by_level(0.4, 0.8, 0.71, 0.89, 0.0, 3.0), 0.4);
        assert!(share_by_level(f64::NAN, 0.8, 0.71, 0.89, 3.0, 3.0).is_nan());
    }
}
