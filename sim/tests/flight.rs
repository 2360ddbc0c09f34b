//! Rigid-body flight: hover balance, the direction each motor turns the body, ground, crashes, wind.

mod common;

use common::{all, hovering_at};
use octoftc_hal::{Airframe, MotorCommand, MOTORS};
use octoftc_sim::{SimConfig, Simulator};

#[test]
fn hover_speeds_balance_the_weight_through_kf_alpha_and_s() {
    let a = Airframe::paper();
    let sim = hovering_at(1.0);
    let w = sim.truth().motor_speed_rad_s[0];
    assert!(sim.truth().motor_speed_rad_s.iter().all(|&v| v == w));
    let thrust = 8.0 * a.coaxial_efficiency * a.shape_factor * a.thrust_coeff * w * w;
    assert!(
        (thrust - a.mass_kg * a.gravity_m_s2).abs() < 1e-12,
        "{thrust}"
    );
    assert!(w < a.max_motor_speed_rad_s());
}

#[test]
fn hover_speeds_keep_the_vehicle_within_a_millimetre_for_one_second() {
    let mut sim = hovering_at(1.0);
    sim.step_to(1.0);
    let t = sim.truth();
    assert!((t.position_m[0]).abs() < 1e-3);
    assert!((t.position_m[1]).abs() < 1e-3);
    assert!(
        (t.position_m[2] - 1.0).abs() < 1e-3,
        "z {}",
        t.position_m[2]
    );
    assert!(
        t.attitude_rad.iter().all(|a| a.abs() < 1e-9),
        "{:?}",
        t.attitude_rad
    );
    assert!(!sim.crashed() && !sim.on_ground());
}

#[test]
fn extra_thrust_on_one_motor_turns_the_body_as_the_sign_pattern_says() {
    let a = Airframe::paper();
    for i in 0..MOTORS {
        let mut sim = hovering_at(10.0);
        let mut cmd = *sim.command();
        cmd.speed_rad_s[i] += 20.0;
        sim.set_command(&cmd).unwrap();
        sim.step_to(0.05);
        let rates = sim.truth().body_rates_rad_s;
        let signs = a.sign_pattern(i);
        for axis in 0..3 {
            assert_eq!(
                rates[axis].signum(),
                signs[axis],
                "motor {} axis {axis}: rates {rates:?}",
                i + 1
            );
            assert!(rates[axis].abs() > 1e-3, "motor {} axis {axis}", i + 1);
        }
    }
}

#[test]
fn a_positive_roll_rate_leans_the_body_right_side_down_and_drifts_it_to_negative_y() {
    // Roll about +x (x forward, y left, z up): the left side goes up and thrust tilts to -y.
    let mut sim = hovering_at(10.0);
    let mut cmd = *sim.command();
    for i in 4..8 {
        cmd.speed_rad_s[i] += 5.0; // motors 5-8 are on the left (roll sign +)
    }
    for i in 0..4 {
        cmd.speed_rad_s[i] -= 5.0;
    }
    sim.set_command(&cmd).unwrap();
    sim.step_to(0.5);
    let t = sim.truth();
    assert!(t.attitude_rad[0] > 0.0, "{:?}", t.attitude_rad);
    assert!(t.velocity_m_s[1] < 0.0, "{:?}", t.velocity_m_s);
}

#[test]
fn resting_on_the_ground_with_motors_stopped_stays_at_the_origin() {
    let mut sim = Simulator::new(Airframe::paper(), SimConfig::noiseless(), 1).unwrap();
    assert!(sim.on_ground());
    sim.step_to(2.0);
    let t = sim.truth();
    assert_eq!(t.position_m, [0.0; 3]);
    assert_eq!(t.velocity_m_s, [0.0; 3]);
    assert_eq!(t.attitude_rad, [0.0; 3]);
    assert!(t.on_ground && !sim.crashed());
    assert_eq!(sim.max_impact_speed_m_s(), 0.0);
}

#[test]
fn takes_off_only_when_thrust_exceeds_weight() {
    let mut sim = Simulator::new(Airframe::paper(), SimConfig::noiseless(), 1).unwrap();
    let hover = sim.hover_speed_rad_s();
    sim.set_command(&all(0.99 * hover)).unwrap();
    sim.step_to(1.0);
    assert!(sim.on_ground());
    assert_eq!(sim.truth().position_m[2], 0.0);
    sim.set_command(&all(1.05 * hover)).unwrap();
    sim.step_to(2.0);
    assert!(!sim.on_ground());
    assert!(
        sim.truth().position_m[2] > 0.05,
        "{:?}",
        sim.truth().position_m
    );
    assert!(!sim.crashed());
}

#[test]
fn does_not_slide_on_the_ground_in_a_strong_wind() {
    let mut cfg = SimConfig::noiseless();
    cfg.aero.wind_mean_m_s = [8.0, -3.0, 0.0];
    let mut sim = Simulator::new(Airframe::paper(), cfg, 1).unwrap();
    sim.set_command(&all(0.5 * sim.hover_speed_rad_s()))
        .unwrap();
    sim.step_to(2.0);
    assert_eq!(sim.truth().position_m, [0.0; 3]);
}

#[test]
fn free_fall_from_one_metre_lands_and_sets_crashed() {
    let mut sim = hovering_at(1.0);
    sim.set_command(&MotorCommand::default()).unwrap();
    sim.step_to(2.0);
    let t = sim.truth();
    assert!(t.on_ground);
    assert_eq!(t.position_m[2], 0.0, "no sinking");
    assert!(
        t.position_m[0].abs() < 1e-9 && t.position_m[1].abs() < 1e-9,
        "no sliding"
    );
    assert_eq!(t.velocity_m_s, [0.0; 3], "no bounce");
    assert!(sim.crashed());
    // sqrt(2 g h) = 4.43 m/s, a little less for the motors' spin-down and the drag.
    let v = sim.max_impact_speed_m_s();
    assert!((4.0..4.45).contains(&v), "impact {v}");
}

#[test]
fn a_gentle_landing_is_not_a_crash() {
    let mut sim = hovering_at(0.2);
    let w = sim.hover_speed_rad_s();
    sim.set_command(&all(0.98f64.sqrt() * w)).unwrap(); // 98 % of the weight
    sim.step_to(3.0);
    assert!(sim.on_ground());
    let v = sim.max_impact_speed_m_s();
    assert!(v > 0.1 && v < 1.0, "impact {v}");
    assert!(!sim.crashed());
}

#[test]
fn tilting_beyond_90_degrees_sets_crashed() {
    let mut sim = hovering_at(50.0);
    let mut cmd = *sim.command();
    for i in 0..4 {
        cmd.speed_rad_s[i] = 0.0; // the right side stops: the body rolls over to the right
    }
    sim.set_command(&cmd).unwrap();
    sim.step_to(0.05);
    assert!(!sim.crashed());
    sim.step_to(2.0);
    assert!(sim.crashed());
    assert!(
        sim.truth().position_m[2] > 0.0,
        "it crashed by tilting, not by hitting"
    );
}

#[test]
fn a_mean_wind_pushes_the_vehicle_downwind_through_the_drag() {
    let mut cfg = SimConfig::noiseless();
    cfg.aero.wind_mean_m_s = [2.0, 0.0, 0.0];
    let a = Airframe::paper();
    let c = cfg.aero.drag_coeff_n_s_m;
    let mut sim = Simulator::new_hovering(a.clone(), cfg, 1, [0.0, 0.0, 10.0]).unwrap();
    sim.step_to(1.0);
    // x'' = c (w - x') / m, x(0) = x'(0) = 0: x(t) = w (t - m/c (1 - exp(-c t / m))).
    let k = c / a.mass_kg;
    let expected = 2.0 * (1.0 - (1.0 - (-k).exp()) / k);
    let x = sim.truth().position_m[0];
    assert!((x - expected).abs() < 1e-6, "x {x}, expected {expected}");
    assert!(sim.truth().position_m[1].abs() < 1e-12);
}

#[test]
fn gusts_move_a_vehicle_that_calm_air_leaves_alone() {
    let mut cfg = SimConfig::noiseless();
    cfg.aero.gust_std_m_s = 1.0;
    let mut sim = Simulator::new_hovering(Airframe::paper(), cfg, 3, [0.0, 0.0, 10.0]).unwrap();
    sim.step_to(5.0);
    let t = sim.truth();
    assert!(
        t.wind_m_s.iter().any(|w| w.abs() > 0.05),
        "{:?}",
        t.wind_m_s
    );
    assert!(t.position_m[0].abs() + t.position_m[1].abs() > 1e-3);
}
