//! Helpers shared by the integration tests.
#![allow(dead_code)]

use octoftc_hal::{Airframe, MotorCommand, MOTORS};
use octoftc_sim::{SimConfig, Simulator};

/// A noiseless simulator hovering at `z` metres above the origin.
pub fn hovering_at(z: f64) -> Simulator {
    Simulator::new_hovering(Airframe::paper(), SimConfig::noiseless(), 1, [0.0, 0.0, z]).unwrap()
}

/// Every motor at `w` rad/s.
pub fn all(w: f64) -> MotorCommand {
    MotorCommand {
        speed_rad_s: [w; MOTORS],
    }
}
