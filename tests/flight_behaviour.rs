//! Behaviour of the flight core in single flights: what a user of the stack would check.

mod common;

use octoftc::config::Config;
use octoftc::fdi::{DetectionKind, FdiMode};
use octoftc::flight::{fly, parse_failures, Flight, FlightOutcome, FlightSpec};
use octoftc::ftc::{HealthDecision, StrategyKind};
use octoftc::runtime::Failsafe;
use octoftc_mission::Scenario;

/// A paper-world flight with a trace sample every 25 control steps.
fn flight(
    strategy: StrategyKind,
    scenario: Scenario,
    fdi: FdiMode,
    failures: &str,
    seed: u64,
) -> FlightSpec {
    FlightSpec {
        trace_every: 25,
        ..common::paper_flight(scenario, strategy, fdi, seed, failures)
    }
}

/// [`flight`] flown with the paper's configuration.
fn fly_paper(
    strategy: StrategyKind,
    scenario: Scenario,
    fdi: FdiMode,
    failures: &str,
    seed: u64,
) -> Flight {
    fly(
        &Config::paper(),
        &flight(strategy, scenario, fdi, failures, seed),
    )
    .unwrap()
}

/// [`fly_paper`] in hover.
fn hover(strategy: StrategyKind, fdi: FdiMode, failures: &str, seed: u64) -> Flight {
    fly_paper(strategy, Scenario::Hover, fdi, failures, seed)
}

#[test]
fn a_single_top_motor_loss_in_hover_keeps_altitude_within_5_cm() {
    for s in StrategyKind::ALL {
        let f = hover(s, FdiMode::Current, "6@20", 3);
        assert!(f.report.survived, "{s}");
        assert!(f.report.max.ez < 0.05, "{s}: max |ez| {}", f.report.max.ez);
        assert!(
            f.report.min_altitude_m > 0.95,
            "{s}: {}",
            f.report.min_altitude_m
        );
    }
}

#[test]
fn a_half_lost_propeller_is_estimated_within_a_tenth_and_flown() {
    let f = hover(StrategyKind::Stsmc, FdiMode::Current, "3@20:0.5", 4);
    assert!(f.report.survived);
    let last = f
        .report
        .detections
        .iter()
        .rev()
        .find(|d| d.motor == 3)
        .expect("motor 3 partial fault detected");
    assert_eq!(last.kind, DetectionKind::Partial);
    assert!(
        (last.effectiveness - 0.5).abs() < 0.1,
        "estimated {}",
        last.effectiveness
    );
    assert!(
        f.report.detections.iter().all(|d| d.motor == 3),
        "{:?}",
        f.report.detections
    );
    let h = f.report.health.unwrap();
    assert!((h.effectiveness[2] - 0.5).abs() < 0.1 && !h.failed[2]);
}

#[test]
fn losing_three_motors_of_one_side_is_reported_uncontrollable_not_flown_silently() {
    // Motors 1, 2, 3: the paper's Table 3 marks this set "no solution".
    for s in [StrategyKind::Stsmc, StrategyKind::Multiplexing] {
        let f = hover(s, FdiMode::Paper, "1@20,2@21,3@22", 1);
        let h = f.report.health.expect("health status");
        assert!(!h.hover_feasible && !h.controllable, "{s}: {h:?}");
        assert_eq!(
            f.report.health_decision,
            Some(HealthDecision::Uncontrollable),
            "{s}"
        );
        assert_eq!(h.authority, [0.0; 4]);
    }
}

#[test]
fn health_tracks_the_remaining_authority_through_the_papers_failures() {
    let f = hover(StrategyKind::Stsmc, FdiMode::Paper, "paper", 1);
    let h = f.report.health.unwrap();
    assert_eq!(h.healthy_motors, 4);
    assert_eq!(
        h.failed,
        [false, true, false, true, false, true, false, true]
    );
    assert!(h.controllable && h.rank == 4);
    assert!(
        h.min_authority() > 0.0 && h.min_authority() < 0.6,
        "{:?}",
        h.authority
    );
}

#[test]
fn the_adaptive_strategy_reports_no_health_status() {
    let f = hover(StrategyKind::Adaptive, FdiMode::Current, "none", 1);
    assert!(f.report.health.is_none());
}

#[test]
fn the_same_seed_gives_the_same_flight_bit_for_bit() {
    let sp = flight(
        StrategyKind::Multiplexing,
        Scenario::Square,
        FdiMode::Current,
        "paper",
        7,
    );
    let a = fly(&Config::paper(), &sp).unwrap();
    let b = fly(&Config::paper(), &sp).unwrap();
    assert_eq!(
        serde_json::to_string(&a.report).unwrap(),
        serde_json::to_string(&b.report).unwrap()
    );
    assert_eq!(a.trace, b.trace);
    let mut other = sp.clone();
    other.seed = 8;
    let c = fly(&Config::paper(), &other).unwrap();
    assert_ne!(a.trace, c.trace, "another seed gives other noise");
}

#[test]
fn the_square_is_flown_corner_to_corner() {
    let f = fly_paper(
        StrategyKind::Stsmc,
        Scenario::Square,
        FdiMode::Current,
        "none",
        2,
    );
    let corners = [[2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
    for c in corners {
        let near = f
            .trace
            .iter()
            .any(|s| (s.position[0] - c[0]).hypot(s.position[1] - c[1]) < 0.05);
        assert!(near, "corner {c:?} never reached");
    }
}

#[test]
fn a_bad_failure_list_is_refused_with_the_item() {
    let c = Config::paper();
    for bad in ["9@10", "6@-1", "6@x", "6@10:1.5", "six"] {
        let e = parse_failures(bad, &c).unwrap_err();
        assert!(e.contains(bad), "{bad}: {e}");
    }
}

#[test]
fn losing_one_arm_which_health_sends_to_land_is_landed_not_flown_until_it_crashes() {
    // Motors 2 and 1 are the two rotors of one arm: hover holds with a margin of 1.08 and no
    // roll/pitch authority to spare, so health says land. The lockstep flight is the vehicle
    // SITL flies: its supervisor lands (before the one loop, `experiment` flew on and crashed).
    for s in [StrategyKind::Stsmc, StrategyKind::Multiplexing] {
        let f = hover(s, FdiMode::Current, "2@20,1@20.5", 1);
        let r = &f.report;
        assert_eq!(r.health_decision, Some(HealthDecision::Land), "{s}");
        assert_eq!(r.failsafe, Some(Failsafe::Land), "{s}");
        assert_eq!(r.outcome, FlightOutcome::Landed, "{s}: {r:?}");
        assert!(!r.crashed && !r.survived, "{s}");
        let decided = r
            .detections
            .iter()
            .map(|d| d.detected_at_s)
            .fold(0.0, f64::max);
        assert_eq!(r.failsafe_at_s, Some(decided), "{s}: lands at the decision");
        let down = r.touchdown_at_s.expect("touched down");
        assert!(down > decided && down < 50.0, "{s}: touched down at {down}");
        let last = f.trace.last().unwrap();
        assert!(
            last.position[2].abs() < 0.05,
            "{s}: on the ground {:?}",
            last.position
        );
    }
}

#[test]
fn a_set_that_cannot_hover_is_met_with_an_emergency_descent_and_most_flights_touch_down() {
    // Motors 1, 4, 5, 8: no motor forces within the limits hover (the paper's "no solution").
    // Health says uncontrollable at the third decision; the supervisor gives up x/y and sinks
    // at the fixed rate, as PX4's DESCEND does: on every seed. Whether the remaining motors
    // bring it down under the 1 m/s crash speed is marginal: the vehicle spins (yaw is lost
    // with the set), and in the paper world 12 of seeds 1-16 touch down, before issue 18's
    // one angle wrap and after it, on different seeds (a rounding of the yaw error is enough
    // to move one). So the descent is asserted on each flight and the touchdown on most.
    let seeds = 1..=8u64;
    let mut touched_down = 0;
    for seed in seeds.clone() {
        let f = hover(
            StrategyKind::Multiplexing,
            FdiMode::Current,
            "1@20,4@21,5@22,8@23",
            seed,
        );
        let r = &f.report;
        assert_eq!(
            r.health_decision,
            Some(HealthDecision::Uncontrollable),
            "seed {seed}"
        );
        assert_eq!(r.failsafe, Some(Failsafe::Descend), "seed {seed}");
        let third = r.detections[2].detected_at_s;
        assert_eq!(
            r.failsafe_at_s,
            Some(third),
            "seed {seed}: descends at the decision"
        );
        if r.outcome == FlightOutcome::Descended {
            assert!(!r.crashed, "seed {seed}");
            assert!(r.touchdown_at_s.is_some_and(|t| t > third), "seed {seed}");
            touched_down += 1;
        } else {
            assert_eq!(r.outcome, FlightOutcome::Crashed, "seed {seed}: {r:?}");
        }
    }
    // Three in four of 16 seeds; of these 8, at least 5 (6 before the wrap and after it).
    let n = seeds.count();
    assert!(
        touched_down >= 5,
        "{touched_down} of {n} flights touched down under the crash speed"
    );
}

#[test]
fn a_flight_reports_its_world() {
    let f = hover(StrategyKind::Stsmc, FdiMode::Current, "none", 1);
    assert_eq!(f.report.world, octoftc_sim::World::Paper);
    assert_eq!(f.report.outcome, FlightOutcome::Survived);
    assert!(f.report.survived && f.report.failsafe.is_none());
}

/// A paper-world flight of a vehicle whose centre of gravity is `cg_m` off in body x and y
/// (nothing else differs from the controller's model), hovering fault-free.
fn off_centre_hover(cg_m: f64, trim_time_constant_s: f64) -> octoftc::flight::FlightReport {
    let mut config = Config::paper();
    config.sim.plant.cg_offset_m = cg_m;
    config.control.trim_time_constant_s = trim_time_constant_s;
    // The plant draws the offset uniformly in +-cg_m per axis: pick a seed where both are
    // near the bound, so the torque is what this test says.
    let seed = (1..500)
        .find(|&s| {
            let sim = octoftc_sim::Simulator::new(config.airframe.clone(), config.sim.clone(), s)
                .unwrap();
            sim.plant().cg_offset_m.iter().all(|c| c.abs() > 0.8 * cg_m)
        })
        .expect("a seed with a large offset");
    let spec = flight(
        StrategyKind::Stsmc,
        Scenario::Hover,
        FdiMode::Fused,
        "none",
        seed,
    );
    fly(&config, &spec).unwrap().report
}

#[test]
fn a_centre_of_gravity_two_centimetres_off_is_trimmed_out_and_hover_holds() {
    // 1.6 kg x 9.81 x 0.016-0.02 m = 0.25-0.31 N m on roll and pitch: past the paper's
    // switching gain (K I = 5 x 0.042 = 0.21 N m), which alone leaves the attitude off its
    // reference and the vehicle drifting.
    let untrimmed = off_centre_hover(0.02, 0.0);
    assert_ne!(untrimmed.outcome, FlightOutcome::Survived, "{untrimmed:?}");
    let trimmed = off_centre_hover(0.02, 2.0);
    assert_eq!(trimmed.outcome, FlightOutcome::Survived, "{trimmed:?}");
    assert!(
        trimmed.max.ex < 0.1 && trimmed.max.ey < 0.1,
        "max errors {:?}",
        trimmed.max
    );
    assert!(trimmed.detections.is_empty(), "{:?}", trimmed.detections);
}
