//! Pure control math: the shared integral sliding manifold, the subsystem models with the
//! baseline SMC law, the x/y position loop and the state estimator. No I/O, no clocks.

pub mod estimator;
pub mod position;
pub mod smc;
pub mod surface;

pub use position::{PositionLoop, PositionReference, TiltReference};
pub use smc::{AxisReference, CoreOutput, SlidingCore, SubsystemState, AXES, PITCH, ROLL, YAW, Z};
pub use surface::{sat, IntegralSurface, SmcGains, SurfaceSample};
