//! Nonlinear simulator of the paper's coaxial octorotor, with motor, current-sensor and sensor
//! models and a failure injector, behind the hal device traits.
//!
//! # Layout
//! - [`config`]: [`SimConfig`], every default with its unit and source; `validate()` names the
//!   bad field as `sim.<section>.<field>`.
//! - [`plant`]: [`PlantUncertainty`] (`[sim.plant]`), the plant's differences from the
//!   controller's model, and the [`Plant`] drawn from it per flight on its own random stream.
//! - [`rigid_body`]: full nonlinear rigid body (quaternion attitude, body rates, z-up earth
//!   frame), classical RK4.
//! - [`motors`]: each motor's speed and shaft torque in every fault class (exact per step),
//!   thrust `l Kf w^2` with the coaxial interference of eq. (5), roll/pitch from the thrusts,
//!   yaw from the reaction of each motor's shaft torque, the rotors' angular momentum.
//! - [`wind`]: mean wind plus a first-order (Dryden-like) gust, acting through linear drag.
//! - [`sensors`]: motion capture, AHRS and ESC telemetry: rates, noise, latency buffers, the
//!   current sensor's first-order response; one random stream per sensor.
//! - [`injector`]: [`Fault`]s of motors and sensors, scheduled or immediate, and the record of
//!   what was applied when.
//! - [`simulator`]: [`Simulator`] ties it together, handles the ground and crashes, and
//!   implements [`octoftc_hal::MotorOutputs`], [`octoftc_hal::EscTelemetry`],
//!   [`octoftc_hal::Imu`] and [`octoftc_hal::PositionSource`].
//!
//! # Driving it from a control loop
//! Each control period: read the sensors (they return what has *arrived* by [`Simulator::time_s`],
//! i.e. samples at least their latency old), compute, [`Simulator::set_command`] (or
//! `set_speeds`), then [`Simulator::step_to`] the next control time. The command is held
//! (zero-order) over the steps; the motors follow it with their time constant. Faults scheduled
//! on the injector take effect at the start of the first step at or after their time.
//!
//! ```
//! use octoftc_hal::{Airframe, EscTelemetry, Imu, MotorCommand, MotorOutputs, PositionSource};
//! use octoftc_sim::{FailureEvent, Fault, MotorFailure, SimConfig, Simulator};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut sim = Simulator::new_hovering(Airframe::paper(), SimConfig::default(), 7, [0.0, 0.0, 1.0])?;
//! sim.injector_mut().schedule(FailureEvent {
//!     time_s: 0.5,
//!     fault: Fault::MotorFailure { motor: 6, failure: MotorFailure::Brake },
//! })?;
//! let period_s = 0.01; // 100 Hz control loop
//! for k in 1..=100u32 {
//!     let _imu = sim.read_imu().ok(); // Err(Timeout) only in the first 2 ms
//!     let _fix = sim.read_position()?; // None until the first fix has arrived (10 ms)
//!     let _esc = sim.read_esc()?;
//!     let cmd = MotorCommand { speed_rad_s: [sim.hover_speed_rad_s(); 8] };
//!     sim.set_speeds(&cmd)?; // a NaN or negative value is refused
//!     sim.step_to(f64::from(k) * period_s); // integer counter: no drift
//! }
//! assert_eq!(sim.truth().effectiveness[5], 0.0);
//! assert_eq!(sim.injector().applied()[0].time_s, 0.5);
//! # Ok(())
//! # }
//! ```
//!
//! Determinism: one seed gives the same flight bit for bit. Each sensor, the gust, the plant
//! draw, the AHRS drift, the vibration noise and the ESC frame dropouts have their own ChaCha8
//! stream of the seed; noise is drawn when a sample is taken, never when it is read, so how
//! often anything is read changes nothing, and turning the plant uncertainty on does not shift
//! the sensor noise.
//!
//! # Worlds
//! [`SimConfig::for_world`]: `paper` (the plant is the controller's model, as in the paper's
//! simulations; the physics of reaction torques and fault classes still applies) and
//! `realistic` (the robustness campaign's: [`PlantUncertainty::realistic`], gusts, ESC
//! telemetry latency). [`Simulator::plant`] tells what a flight drew.

pub mod config;
pub mod injector;
pub mod motors;
pub mod plant;
pub mod rigid_body;
pub mod sensors;
pub mod simulator;
pub mod wind;

pub use config::{
    AeroConfig, EscConfig, GroundConfig, ImuConfig, MocapConfig, SimConfig, SimConfigError, World,
};
pub use injector::{FailureEvent, FailureInjector, Fault, FaultError, MotorFailure};
pub use motors::{MotorBank, MotorMode, RotorModel, RotorWrench, StageSpeeds};
pub use plant::{Plant, PlantUncertainty};
pub use rigid_body::{MassProperties, RigidBody, Stage, Wrench};
pub use simulator::{SimError, Simulator, TruthState};
