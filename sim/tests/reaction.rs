//! Reaction torques of the rotors on the body: what the motors' stators push against, the
//! reaction of a rotor's acceleration and the rotors' gyroscopic torque.

mod common;

use common::hovering_at;
use octoftc_hal::{Airframe, MotorCommand, MOTORS};
use octoftc_sim::{Fault, MotorFailure};

/// Yaw torque on the body from its yaw acceleration over one step (rates small: no coupling).
fn yaw_torque_over_one_step(sim: &mut octoftc_sim::Simulator) -> f64 {
    let a = Airframe::paper();
    let r0 = sim.truth().body_rates_rad_s[2];
    sim.step();
    (sim.truth().body_rates_rad_s[2] - r0) / sim.dt_s() * a.inertia_kg_m2[2]
}

#[test]
fn an_unpowered_rotor_puts_no_yaw_torque_on_the_body_beyond_its_bearing_friction() {
    let a = Airframe::paper();
    for motor in 1..=MOTORS {
        let mut sim = hovering_at(100.0);
        let w = sim.hover_speed_rad_s();
        sim.inject_now(Fault::MotorFailure {
            motor,
            failure: MotorFailure::Stop,
        })
        .unwrap();
        let yaw = yaw_torque_over_one_step(&mut sim);
        // The seven driven rotors' drag reactions no longer balance: the missing one is the
        // stopped motor's drag reaction. Its own contribution is its bearing friction, which
        // drags the stator (the body) along the rotor's direction of turning (-yaw_sign).
        let s = a.motors[motor - 1].spin.yaw_sign();
        let expected = -s * a.drag_coeff * w * w - s * a.rotor_bearing_friction_nm;
        assert!(
            (yaw - expected).abs() < 1e-3 * a.drag_coeff * w * w,
            "motor {motor}: {yaw} vs {expected}"
        );
        assert_eq!(
            sim.truth().motor_torque_nm[motor - 1],
            -a.rotor_bearing_friction_nm
        );
    }
}

#[test]
fn an_accelerating_rotors_reaction_torque_is_its_inertia_times_its_acceleration() {
    let a = Airframe::paper();
    let mut sim = hovering_at(100.0);
    let mut cmd: MotorCommand = *sim.command();
    cmd.speed_rad_s[1] += 60.0;
    sim.set_command(&cmd).unwrap();
    let w0 = sim.truth().motor_speed_rad_s[1];
    let yaw = yaw_torque_over_one_step(&mut sim);
    let w1 = sim.truth().motor_speed_rad_s[1];
    let dt = sim.dt_s();
    let w_dot = (w1 - w0) / dt;
    let drag_change = a.drag_coeff * (0.5 * (w0 + w1)).powi(2) - a.drag_coeff * w0 * w0;
    // Motor 2 turns clockwise: its reaction is +z.
    let expected = a.rotor_inertia_kg_m2 * w_dot + drag_change;
    assert!(
        a.rotor_inertia_kg_m2 * w_dot > 0.3,
        "a large step: {}",
        a.rotor_inertia_kg_m2 * w_dot
    );
    assert!(
        (yaw - expected).abs() < 0.01 * expected,
        "{yaw} vs {expected}"
    );
}

#[test]
fn rotor_gyroscopic_torque_is_minus_omega_cross_the_rotors_angular_momentum() {
    let a = Airframe::paper();
    let mut sim = hovering_at(100.0);
    let w = sim.hover_speed_rad_s();
    // Counter-clockwise rotors (yaw_sign -1) faster than clockwise ones: net momentum +z. Each
    // arm has one of each, so the thrust moments still cancel.
    let cmd = MotorCommand {
        speed_rad_s: std::array::from_fn(|i| {
            if a.motors[i].spin.yaw_sign() < 0.0 {
                w + 20.0
            } else {
                w - 20.0
            }
        }),
    };
    sim.set_command(&cmd).unwrap();
    sim.step_to(0.5);
    let h: f64 = (0..MOTORS)
        .map(|i| -a.motors[i].spin.yaw_sign() * a.rotor_inertia_kg_m2 * cmd.speed_rad_s[i])
        .sum();
    assert!((h - 8.0 * 20.0 * a.rotor_inertia_kg_m2).abs() < 1e-6, "{h}");
    let r = sim.truth().body_rates_rad_s[2];
    sim.set_body_rates([0.5, 0.0, r]);
    // Rolling right (p > 0) with momentum up pitches the body nose up (+y): -(p x) x (h z) = p h y.
    let t = sim.truth().rotor_torque_nm;
    assert!(
        (t[1] - 0.5 * h).abs() < 1e-6,
        "pitch {} vs {}",
        t[1],
        0.5 * h
    );
    assert!(t[0].abs() < 1e-9, "roll {}", t[0]);
    sim.set_body_rates([0.0, 0.5, r]);
    let t = sim.truth().rotor_torque_nm;
    assert!(
        (t[0] + 0.5 * h).abs() < 1e-6,
        "roll {} vs {}",
        t[0],
        -0.5 * h
    );
    // The body answers: pitching (q > 0) with momentum up rolls it left (p < 0).
    sim.step();
    assert!(sim.truth().body_rates_rad_s[0] < 0.0);
}
