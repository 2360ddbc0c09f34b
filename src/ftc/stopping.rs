//! The horizontal speed from which the vehicle can still stop within a stated distance after
//! losing the worst set of motors health continues on (`HealthDecision::Continue`): the
//! derivation behind the envelope's `MPC_XY_VEL_MAX` (docs/sitl-mavlink.md, *Speeds*).
//!
//! After a failure the vehicle brakes with what the remaining motors leave: holding its weight
//! `W`, the largest thrust `T = W + extra` (the health's extra-thrust authority) tilted by `θ`
//! gives `a = g·tan θ` across while `T·cos θ = W`, so `a = g·sqrt((T/W)² − 1)`, and never more
//! than the tilt limit allows (`g·tan POS_TILT_MAX`). It reacts after `t_r` (the FDI's decision
//! and the reconfiguration), flying on at `v` meanwhile: `d = v·t_r + v²/(2a)`, so the speed
//! that stops within `d` is `v = a·(sqrt(t_r² + 2d/a) − t_r)`.

use super::health::{HealthAssessor, HealthDecision, HealthStatus};
use crate::allocation::Vector8;
use octoftc_hal::MOTORS;

/// The worst set health continues on and the speed it allows.
#[derive(Debug, Clone, PartialEq)]
pub struct StoppingSpeed {
    /// The failed motors (1-based) of the continuable set with the least thrust to brake with.
    pub worst_set: Vec<usize>,
    /// What its thrust alone allows, m/s^2.
    pub thrust_braking_m_s2: f64,
    /// Its braking, m/s^2: the thrust's within the tilt limit.
    pub braking_m_s2: f64,
    /// The speed from which it stops within the distance, m/s.
    pub speed_m_s: f64,
}

/// Over every set of failed motors (all 255 non-empty ones) that `assessor` says to continue
/// on: the least braking, and the speed that stops within `distance_m` reacting after
/// `reaction_s`, the tilt limited to `tilt_max_rad`.
pub fn stopping_speed(
    assessor: &HealthAssessor,
    gravity_m_s2: f64,
    distance_m: f64,
    reaction_s: f64,
    tilt_max_rad: f64,
) -> StoppingSpeed {
    let tilt_cap = gravity_m_s2 * tilt_max_rad.tan();
    let weight = assessor.weight_n();
    let worst = least_over_continuable_sets(assessor, |h| {
        let ratio = (weight + h.authority_nm[0]) / weight;
        gravity_m_s2 * (ratio * ratio - 1.0).max(0.0).sqrt()
    });
    let (worst_set, thrust_braking) = worst.unwrap_or((Vec::new(), tilt_cap));
    let a = thrust_braking.min(tilt_cap);
    let speed_m_s = a * ((reaction_s * reaction_s + 2.0 * distance_m / a).sqrt() - reaction_s);
    StoppingSpeed {
        worst_set,
        thrust_braking_m_s2: thrust_braking,
        braking_m_s2: a,
        speed_m_s,
    }
}

/// The worst continuable set's vertical brake and the height it needs to arrest a sink.
#[derive(Debug, Clone, PartialEq)]
pub struct SinkArrest {
    /// The failed motors (1-based) of the continuable set with the least spare thrust.
    pub worst_set: Vec<usize>,
    /// Its upward braking with the thrust held level, m/s^2: `g·(T/W − 1)`.
    pub braking_m_s2: f64,
    /// The height lost from the sink rate asked, reacting after the time asked, m.
    pub height_m: f64,
}

/// Over every set of failed motors `assessor` continues on: the least spare thrust, and the
/// height a sink at `sink_m_s` loses before it is arrested, reacting after `reaction_s` (sinking
/// on at `sink_m_s` meanwhile, as [`stopping_speed`] flies on): `v·t_r + v²/(2a)`. What the
/// descents of a return (`MPC_Z_V_AUTO_DN` above `MPC_LAND_ALT1`, `MPC_LAND_SPEED` below
/// `MPC_LAND_ALT2`) are checked against.
pub fn sink_arrest(
    assessor: &HealthAssessor,
    gravity_m_s2: f64,
    sink_m_s: f64,
    reaction_s: f64,
) -> SinkArrest {
    let worst = least_over_continuable_sets(assessor, |h| {
        gravity_m_s2 * h.authority_nm[0].max(0.0) / assessor.weight_n()
    });
    let (worst_set, braking_m_s2) = worst.unwrap_or((Vec::new(), f64::INFINITY));
    SinkArrest {
        worst_set,
        braking_m_s2,
        height_m: sink_m_s * reaction_s + sink_m_s * sink_m_s / (2.0 * braking_m_s2),
    }
}

/// Over every non-empty set of failed motors that `assessor` continues on, the one with the
/// least `braking` (its failed motors 1-based, and that braking); None if there is none.
fn least_over_continuable_sets(
    assessor: &HealthAssessor,
    braking: impl Fn(&HealthStatus) -> f64,
) -> Option<(Vec<usize>, f64)> {
    let mut worst: Option<(Vec<usize>, f64)> = None;
    for mask in 1u32..(1 << MOTORS) {
        let mut e = Vector8::repeat(1.0);
        let set: Vec<usize> = (0..MOTORS).filter(|m| mask & (1 << m) != 0).collect();
        for m in &set {
            e[*m] = 0.0;
        }
        let h = assessor.assess(&e);
        if h.decision() != HealthDecision::Continue {
            continue;
        }
        let b = braking(&h);
        if worst.as_ref().is_none_or(|w| b < w.1) {
            worst = Some((set.iter().map(|m| m + 1).collect(), b));
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::allocation::Allocator;
    use octoftc_hal::Airframe;

    #[test]
    fn the_envelope_default_speed_stops_within_20_m_after_the_worst_continuable_failure() {
        let a = Airframe::paper();
        let assessor = HealthAssessor::new(&a, Allocator::new(&a, Default::default()));
        // 20 m (a fifth of the fence's spare room around a survey), 1 s to react (the FDI
        // decides in 0.02-0.2 s; the rest is the reconfigured controller's transient), the
        // 20 deg tilt limit (POS_TILT_MAX).
        let s = stopping_speed(&assessor, a.gravity_m_s2, 20.0, 1.0, 20f64.to_radians());
        eprintln!("{s:?}");
        let envelope = crate::runtime::Envelope::default();
        assert!(
            envelope.max_xy_speed_m_s <= s.speed_m_s,
            "MPC_XY_VEL_MAX {} m/s stops in more than 20 m: {s:?}",
            envelope.max_xy_speed_m_s
        );
        assert!(s.speed_m_s < envelope.max_xy_speed_m_s + 1.0, "{s:?}");
    }

    #[test]
    fn px4s_return_descents_are_arrested_above_the_ground_after_the_worst_continuable_failure() {
        let a = Airframe::paper();
        let assessor = HealthAssessor::new(&a, Allocator::new(&a, Default::default()));
        let p = crate::runtime::AutoSpeeds::PX4;
        // MPC_Z_V_AUTO_DN flown down to MPC_LAND_ALT1: arrested within it.
        let fast = sink_arrest(&assessor, a.gravity_m_s2, p.down_m_s, 1.0);
        // MPC_LAND_SPEED below MPC_LAND_ALT2: arrested within it.
        let slow = sink_arrest(&assessor, a.gravity_m_s2, p.land_m_s, 1.0);
        eprintln!("{fast:?}\n{slow:?}");
        assert!(fast.height_m < p.land_alt1_m, "{fast:?}");
        assert!(slow.height_m < p.land_alt2_m, "{slow:?}");
        // The envelope's own sink limit too.
        let e = crate::runtime::Envelope::default();
        let limit = sink_arrest(&assessor, a.gravity_m_s2, e.max_down_speed_m_s, 1.0);
        assert!(limit.height_m < p.land_alt1_m, "{limit:?}");
    }
}
