//! MPC_XY_VEL_MAX's derivation (`ftc::stopping`) flown: the worst set health continues on,
//! lost at the envelope's full speed in the realistic world, stops within the stated distance.
//! The campaign over every set and many seeds is `octoftc stopping-campaign`
//! (docs/sitl-mavlink.md, *Speeds*).

use octoftc::config::Config;
use octoftc::flight::stop_after_failure::{fly_stop, StopSpec};
use octoftc::flight::stopping_campaign::{
    continuable_sets, derived_distance_m, REACTION_S, STATED_DISTANCE_M,
};
use octoftc::runtime::Envelope;
use octoftc_sim::World;

#[test]
fn losing_motors_1_and_5_at_full_speed_stops_within_the_stated_distance() {
    let world = World::Realistic;
    let config = Config::for_world(world);
    assert!(continuable_sets(&config).contains(&vec![1, 5]));
    let speed = Envelope::default().max_xy_speed_m_s;
    let r = fly_stop(
        &config,
        &StopSpec {
            world,
            seed: 31001,
            motors: vec![1, 5],
            speed_m_s: speed,
            altitude_m: 10.0,
            reaction_s: REACTION_S,
        },
    )
    .unwrap();
    let (_, bound) = derived_distance_m(&config, r.speed_at_failure_m_s);
    eprintln!("{r:?}; derived {bound:.1} m");
    assert!(r.survived, "{r:?}");
    assert!(r.speed_at_failure_m_s > 0.95 * speed, "{r:?}");
    // The stated 20 m holds; the formula's own distance is short by up to 1.5 m in the campaign
    // (it leaves out the controller's tilting into the brake), within a tenth.
    assert!(r.distance_m <= STATED_DISTANCE_M, "{r:?}");
    assert!(r.distance_m <= 1.1 * bound, "{r:?}: derived {bound:.1} m");
    assert!(r.height_lost_m < 1.0, "{r:?}");
}

#[test]
fn a_bad_stop_spec_is_refused_not_flown() {
    let config = Config::for_world(World::Paper);
    let spec = StopSpec {
        world: World::Paper,
        seed: 1,
        motors: vec![9],
        speed_m_s: 8.0,
        altitude_m: 10.0,
        reaction_s: 1.0,
    };
    assert!(fly_stop(&config, &spec).is_err());
    for (motors, speed, alt, reaction) in [
        (vec![], 8.0, 10.0, 1.0),
        (vec![1], f64::NAN, 10.0, 1.0),
        (vec![1], 8.0, -1.0, 1.0),
        (vec![1], 8.0, 10.0, f64::INFINITY),
    ] {
        let s = StopSpec {
            motors,
            speed_m_s: speed,
            altitude_m: alt,
            reaction_s: reaction,
            ..spec.clone()
        };
        assert!(fly_stop(&config, &s).is_err(), "{s:?}");
    }
}
