//! Pure control math: the shared integral sliding manifold, the subsystem models with the
//! baseline SMC law, the x/y position loop and the state estimator. No I/O, no clocks.

pub mod estimator;
pub mod position;
pub mod smc;
pub mod surface;

pub use position::{PositionLoop, PositionReference, TiltReference};
pub use smc::{AxisReference, CoreOutput, SlidingCore, SubsystemState, AXES, PITCH, ROLL, YAW, Z};
pub use surface::{sat, IntegralSurface, SmcGains, SurfaceSample};

/// Test fixtures shared by the control and FTC unit tests.
#[cfg(test)]
pub(crate) mod fixtures {
    use super::{CoreOutput, SmcGains, AXES};
    use octoftc_hal::Airframe;

    /// The paper's gains, eq. (58).
    pub fn paper_gains() -> [SmcGains; AXES] {
        let l = [3.0, 5.0, 5.0, 4.0];
        let k = [3.0, 4.0, 4.0, 5.0];
        let kk = [6.0, 5.0, 5.0, 6.0];
        std::array::from_fn(|i| SmcGains {
            lambda: l[i],
            k: k[i],
            switching: kk[i],
            epsilon: 0.15,
        })
    }

    /// The core's output at level hover exactly on the reference.
    pub fn hover_core(a: &Airframe) -> CoreOutput {
        let [ixx, iyy, izz] = a.inertia_kg_m2;
        CoreOutput {
            nu: [a.gravity_m_s2, 0.0, 0.0, 0.0],
            g: [1.0 / a.mass_kg, 1.0 / ixx, 1.0 / iyy, 1.0 / izz],
            ..Default::default()
        }
    }
}
