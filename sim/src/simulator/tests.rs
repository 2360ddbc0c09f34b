//! Unit tests of the simulator's kept values against their plain computation.

use super::*;

/// The kept momentum coefficients are those the motors give at every step, through a
/// propeller lost and given back; the truth's effectiveness, written only after a fault,
/// is the motors' at every step, through every class of fault.
#[test]
fn the_kept_momentum_coefficients_have_the_bits_of_the_motors_own() {
    let mut sim =
        Simulator::new_hovering(Airframe::paper(), SimConfig::default(), 3, [0.0, 0.0, 5.0])
            .unwrap();
    let prop_loss = Fault::MotorFailure {
        motor: 3,
        failure: MotorFailure::PropLoss,
    };
    for n in 0..300 {
        match n {
            100 => sim.inject_now(prop_loss).unwrap(),
            200 => sim.inject_now(Fault::MotorRestore { motor: 3 }).unwrap(),
            _ => {}
        }
        sim.step();
        let (bell_only, kept) = sim.momentum_coeffs.unwrap();
        let fresh = sim.motors.momentum_coeffs(&sim.rotor.yaw_sign);
        assert_eq!(bell_only, sim.motors.bell_only, "step {n}");
        assert_eq!(kept.map(f64::to_bits), fresh.map(f64::to_bits), "step {n}");
    }
    assert!(!sim.motors.bell_only[2], "the propeller is back");
    let faults = [
        MotorFailure::Partial { effectiveness: 0.4 },
        MotorFailure::Desync,
        MotorFailure::Seize,
        MotorFailure::Stop,
        MotorFailure::Brake,
        MotorFailure::PropLoss,
    ];
    for (k, failure) in faults.into_iter().enumerate() {
        let motor = k + 1;
        sim.inject_now(Fault::MotorFailure { motor, failure })
            .unwrap();
        for n in 0..2000 {
            if n == 1500 && motor == 1 {
                sim.inject_now(Fault::MotorRestore { motor }).unwrap();
            }
            sim.step();
            let m = &sim.motors;
            let plain: [f64; MOTORS] = std::array::from_fn(|i| {
                if m.mode[i] == MotorMode::Driven {
                    m.effectiveness[i]
                } else {
                    0.0
                }
            });
            let truth = sim.truth.effectiveness;
            assert_eq!(
                truth.map(f64::to_bits),
                plain.map(f64::to_bits),
                "{motor} {n}"
            );
        }
    }
}
