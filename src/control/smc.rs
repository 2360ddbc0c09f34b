//! The four decoupled subsystems of the paper (eq. 16-23) and the baseline sliding-mode law
//! (eq. 30). Subsystem i: `x'' = f_i + g_i u_i` for altitude z, roll, pitch and yaw, with
//! `f_1 = -G`, `f_2 = theta' psi' (Iyy-Izz)/Ixx`, `f_3 = phi' psi' (Izz-Ixx)/Iyy`,
//! `f_4 = phi' theta' (Ixx-Iyy)/Izz`, `g_1 = cos(phi)cos(theta)/m`, `g_2..4 = 1/I`.

use super::surface::{sat, DisturbanceTrim, IntegralSurface, SmcGains, SurfaceSample};
use octoftc_hal::Airframe;
// The one angle wrap, to (-pi, pi] (the frames module's).
use octoftc_hal::frames::wrap_pi;

/// Number of controlled subsystems (z, roll, pitch, yaw), the rows of the virtual input.
pub const AXES: usize = 4;
pub const Z: usize = 0;
pub const ROLL: usize = 1;
pub const PITCH: usize = 2;
pub const YAW: usize = 3;

/// Desired value, rate and acceleration of one subsystem.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct AxisReference {
    pub x: f64,
    pub dx: f64,
    pub ddx: f64,
}

/// Measured state the subsystems need: altitude (m, z up), Euler angles (rad) and their rates.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SubsystemState {
    pub z: f64,
    pub dz: f64,
    pub angles: [f64; 3],
    pub angle_rates: [f64; 3],
}

/// What the shared core computes for each subsystem before a strategy closes the law.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CoreOutput {
    /// `nu_i = x_d'' - lambda e' - k e - f_i - d_hat_i`: the equivalent-control acceleration,
    /// with the disturbance trim `d_hat_i` (0 without trim, the paper's law).
    pub nu: [f64; AXES],
    /// Model input gain g_i.
    pub g: [f64; AXES],
    /// Errors and sliding variables.
    pub surface: [SurfaceSample; AXES],
    /// The disturbance trim `d_hat_i` in `nu_i`, subsystem acceleration units.
    pub trim: [f64; AXES],
}

impl CoreOutput {
    /// The baseline law (eq. 30) with switching gains `k_sw` and boundary layers `eps`,
    /// with `1/g_i` given by `inv_g` (the model's, or an adaptive estimate).
    pub fn law(&self, inv_g: &[f64; AXES], k_sw: &[f64; AXES], eps: &[f64; AXES]) -> [f64; AXES] {
        std::array::from_fn(|i| inv_g[i] * (self.nu[i] - k_sw[i] * sat(self.surface[i].s / eps[i])))
    }

    /// The model's `1/g_i`.
    pub fn inv_g(&self) -> [f64; AXES] {
        std::array::from_fn(|i| 1.0 / self.g[i])
    }
}

/// The shared sliding-mode core: the four integral surfaces and the subsystem models.
#[derive(Debug, Clone)]
pub struct SlidingCore {
    gains: [SmcGains; AXES],
    surfaces: [IntegralSurface; AXES],
    trims: [DisturbanceTrim; AXES],
    mass: f64,
    gravity: f64,
    inertia: [f64; 3],
    /// Tilt beyond which `cos(phi)cos(theta)` is not trusted for the altitude gain.
    min_tilt_cos: f64,
}

impl SlidingCore {
    /// The paper's core, without disturbance trim.
    pub fn new(airframe: &Airframe, gains: [SmcGains; AXES]) -> Self {
        Self::with_trim(airframe, gains, 0.0, 0.0)
    }

    /// The core with a [`DisturbanceTrim`] on each subsystem (`time_constant_s` 0: none).
    pub fn with_trim(
        airframe: &Airframe,
        gains: [SmcGains; AXES],
        time_constant_s: f64,
        limit_ratio: f64,
    ) -> Self {
        Self {
            gains,
            surfaces: gains.map(|g| IntegralSurface::new(g.lambda, g.k)),
            trims: gains.map(|g| DisturbanceTrim::new(&g, time_constant_s, limit_ratio)),
            mass: airframe.mass_kg,
            gravity: airframe.gravity_m_s2,
            inertia: airframe.inertia_kg_m2,
            min_tilt_cos: 0.5,
        }
    }

    pub fn gains(&self) -> &[SmcGains; AXES] {
        &self.gains
    }

    pub fn reset(&mut self) {
        self.surfaces.iter_mut().for_each(IntegralSurface::reset);
        self.trims.iter_mut().for_each(DisturbanceTrim::reset);
    }

    /// Nominal `1/g_i` at level attitude: [m, Ixx, Iyy, Izz].
    pub fn nominal_inv_g(&self) -> [f64; AXES] {
        [self.mass, self.inertia[0], self.inertia[1], self.inertia[2]]
    }

    /// Updates the surfaces and the subsystem models. `integrate[i]` false holds axis i's
    /// integral and trim (anti-windup); `trim` false holds every trim (on the ground, where
    /// the contact takes the torques).
    pub fn update(
        &mut self,
        state: &SubsystemState,
        refs: &[AxisReference; AXES],
        dt: f64,
        integrate: [bool; AXES],
        trim: bool,
    ) -> CoreOutput {
        let [phi, theta, _] = state.angles;
        let [dphi, dtheta, dpsi] = state.angle_rates;
        let [ixx, iyy, izz] = self.inertia;
        let f = [
            -self.gravity,
            dtheta * dpsi * (iyy - izz) / ixx,
            dphi * dpsi * (izz - ixx) / iyy,
            dphi * dtheta * (ixx - iyy) / izz,
        ];
        let cc = (phi.cos() * theta.cos()).max(self.min_tilt_cos);
        let g = [cc / self.mass, 1.0 / ixx, 1.0 / iyy, 1.0 / izz];
        let x = [state.z, state.angles[0], state.angles[1], state.angles[2]];
        let dx = [state.dz, dphi, dtheta, dpsi];
        let mut out = CoreOutput {
            g,
            ..Default::default()
        };
        for i in 0..AXES {
            let mut e = x[i] - refs[i].x;
            if i == YAW {
                e = wrap_pi(e);
            }
            let de = dx[i] - refs[i].dx;
            let sample = self.surfaces[i].update(e, de, dt, integrate[i]);
            let gi = &self.gains[i];
            let d_hat = self.trims[i].update(sample.s, dt, trim && integrate[i]);
            out.nu[i] = refs[i].ddx - gi.lambda * de - gi.k * e - f[i] - d_hat;
            out.surface[i] = sample;
            out.trim[i] = d_hat;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::fixtures::paper_gains;

    #[test]
    fn hover_on_reference_asks_for_exactly_the_weight() {
        let a = Airframe::paper();
        let mut core = SlidingCore::new(&a, paper_gains());
        let state = SubsystemState {
            z: 1.0,
            ..Default::default()
        };
        let refs = [
            AxisReference {
                x: 1.0,
                ..Default::default()
            },
            AxisReference::default(),
            AxisReference::default(),
            AxisReference::default(),
        ];
        let out = core.update(&state, &refs, 0.004, [true; AXES], true);
        let u = out.law(&out.inv_g(), &[6.0, 5.0, 5.0, 6.0], &[0.15; AXES]);
        assert!((u[Z] - a.weight_n()).abs() < 1e-12, "{}", u[Z]);
        assert_eq!(&u[1..], &[0.0, 0.0, 0.0]);
    }

    #[test]
    fn below_reference_asks_for_more_thrust_and_right_roll_error_for_negative_torque() {
        let a = Airframe::paper();
        let mut core = SlidingCore::new(&a, paper_gains());
        let refs = [
            AxisReference {
                x: 1.0,
                ..Default::default()
            },
            AxisReference::default(),
            AxisReference::default(),
            AxisReference::default(),
        ];
        core.update(
            &SubsystemState {
                z: 1.0,
                ..Default::default()
            },
            &refs,
            0.01,
            [true; 4],
            true,
        );
        let state = SubsystemState {
            z: 0.9,
            angles: [0.1, 0.0, 0.0],
            ..Default::default()
        };
        let out = core.update(&state, &refs, 0.01, [true; AXES], true);
        let u = out.law(&out.inv_g(), &[6.0, 5.0, 5.0, 6.0], &[0.15; AXES]);
        assert!(u[Z] > a.weight_n());
        assert!(u[ROLL] < 0.0);
    }

    /// Reaching condition of eq. (30): for the roll subsystem `phi'' = f + u / Ixx` under a
    /// constant disturbance smaller than the switching gain, `V = s^2 / 2` decreases at every
    /// step while `s` is outside the boundary layer, and `s` then stays inside it.
    #[test]
    fn the_sliding_variable_reaches_the_boundary_layer_and_stays() {
        let a = Airframe::paper();
        let mut core = SlidingCore::new(&a, paper_gains());
        let refs = [
            AxisReference {
                x: 0.0,
                ..Default::default()
            },
            AxisReference {
                x: 0.0,
                ..Default::default()
            },
            AxisReference::default(),
            AxisReference::default(),
        ];
        let dt = 0.001;
        let ixx = a.inertia_kg_m2[0];
        let disturbance = 3.0; // rad/s^2, below K_roll = 5
        core.update(&SubsystemState::default(), &refs, dt, [true; AXES], true);
        // Kicked off the manifold: a 1 rad/s roll rate.
        let (mut phi, mut rate) = (0.0, 1.0);
        let mut last_v = f64::INFINITY;
        let mut inside = false;
        for _ in 0..3000 {
            let state = SubsystemState {
                angles: [phi, 0.0, 0.0],
                angle_rates: [rate, 0.0, 0.0],
                ..Default::default()
            };
            let out = core.update(&state, &refs, dt, [true; AXES], true);
            let s = out.surface[ROLL].s;
            let v = 0.5 * s * s;
            if s.abs() > 0.15 {
                assert!(!inside, "left the boundary layer again: s = {s}");
                assert!(
                    v < last_v,
                    "V did not decrease outside the layer: {v} >= {last_v}"
                );
            } else {
                inside = true;
            }
            last_v = v;
            let u = out.law(&out.inv_g(), &[6.0, 5.0, 5.0, 6.0], &[0.15; AXES]);
            rate += (u[ROLL] / ixx + disturbance) * dt;
            phi += rate * dt;
        }
        assert!(inside && phi.abs() < 0.01, "phi {phi}");
    }

    #[test]
    fn yaw_error_wraps_across_pi() {
        assert!(
            (wrap_pi(3.0 * std::f64::consts::PI / 2.0) + std::f64::consts::FRAC_PI_2).abs() < 1e-12
        );
        assert!((wrap_pi(-0.1) + 0.1).abs() < 1e-12);
    }
}
