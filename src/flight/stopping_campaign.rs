//! The failure campaign at cruise speed that checks `MPC_XY_VEL_MAX`'s derivation
//! (`ftc::stopping`): every set of motors health continues on, each flown over a range of seeds
//! ([`super::stop_after_failure`]), against the derived stopping distance.

use super::simulate::FlightError;
use super::stop_after_failure::{fly_stop, StopResult, StopSpec};
use crate::allocation::{Allocator, Vector8};
use crate::config::Config;
use crate::ftc::stopping::stopping_speed;
use crate::ftc::{HealthAssessor, HealthDecision};
use octoftc_hal::MOTORS;
use octoftc_sim::World;

/// The stated distance the derivation keeps, m, its reaction time, s, and tilt limit, deg
/// (docs/sitl-mavlink.md, *Speeds*).
pub const STATED_DISTANCE_M: f64 = 20.0;
pub const REACTION_S: f64 = 1.0;
pub const TILT_MAX_DEG: f64 = 20.0;

/// Every set of failed motors (1-based, ascending) that health continues on, fewest first.
pub fn continuable_sets(config: &Config) -> Vec<Vec<usize>> {
    let a = &config.airframe;
    let assessor = HealthAssessor::new(a, Allocator::new(a, Default::default()));
    let mut sets: Vec<Vec<usize>> = (1u32..(1 << MOTORS))
        .filter_map(|mask| {
            let set: Vec<usize> = (0..MOTORS).filter(|m| mask & (1 << m) != 0).collect();
            let mut e = Vector8::repeat(1.0);
            for m in &set {
                e[*m] = 0.0;
            }
            (assessor.assess(&e).decision() == HealthDecision::Continue)
                .then(|| set.iter().map(|m| m + 1).collect())
        })
        .collect();
    sets.sort_by_key(|s: &Vec<usize>| (s.len(), s.clone()));
    sets
}

/// The derivation's braking, m/s^2, and the distance it gives from `speed_m_s`, m.
pub fn derived_distance_m(config: &Config, speed_m_s: f64) -> (f64, f64) {
    let a = &config.airframe;
    let assessor = HealthAssessor::new(a, Allocator::new(a, Default::default()));
    let s = stopping_speed(
        &assessor,
        a.gravity_m_s2,
        STATED_DISTANCE_M,
        REACTION_S,
        TILT_MAX_DEG.to_radians(),
    );
    let b = s.braking_m_s2;
    (
        b,
        speed_m_s * REACTION_S + speed_m_s * speed_m_s / (2.0 * b),
    )
}

/// One flight of the campaign.
#[derive(Debug, Clone)]
pub struct CampaignFlight {
    pub motors: Vec<usize>,
    pub seed: u64,
    pub result: Result<StopResult, String>,
}

/// Flies every set of `sets` with every seed of `seeds`, at `speed_m_s`, `altitude_m` up.
pub fn run(
    config: &Config,
    world: World,
    sets: &[Vec<usize>],
    seeds: std::ops::RangeInclusive<u64>,
    speed_m_s: f64,
    altitude_m: f64,
) -> Vec<CampaignFlight> {
    let mut out = Vec::new();
    for set in sets {
        for seed in seeds.clone() {
            let spec = StopSpec {
                world,
                seed,
                motors: set.clone(),
                speed_m_s,
                altitude_m,
                reaction_s: REACTION_S,
            };
            let result = fly_stop(config, &spec).map_err(|e: FlightError| e.to_string());
            out.push(CampaignFlight {
                motors: set.clone(),
                seed,
                result,
            });
        }
    }
    out
}

/// The `q`-quantile (nearest rank) of `xs`, NaN when empty.
pub fn quantile(xs: &[f64], q: f64) -> f64 {
    let mut v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}
