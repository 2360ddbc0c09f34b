//! DO_ORBIT's circle (PX4's FlightTaskOrbit): the reference joins the circle from where the
//! vehicle is (or from the orbit being flown, when one is changed) and goes round it, the
//! nose to the centre, held, or along the path.

use super::{GuidanceMode, Phase, Start, StepInput, StepOutput};
use crate::runtime::envelope::Envelope;
use crate::runtime::OrbitYaw;
use octoftc_mission::Reference;

/// Orbit radius limits, m (PX4's lower limit; the upper one is ours, far beyond any fence).
pub const MIN_ORBIT_RADIUS_M: f64 = 1.0;
pub const MAX_ORBIT_RADIUS_M: f64 = 1000.0;
/// PX4's FlightTaskOrbit defaults when radius or speed are NaN: 1 m, 1 m/s clockwise.
pub const DEFAULT_ORBIT_RADIUS_M: f64 = 1.0;
pub const DEFAULT_ORBIT_SPEED_M_S: f64 = 1.0;

/// DO_ORBIT's circle, flown as a reference that joins it smoothly: the radius, the angular
/// rate and the altitude each approach their targets within the envelope's acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orbit {
    pub centre: [f64; 2],
    z: f64,
    pub radius: f64,
    /// Signed speed, m/s: positive clockwise seen from above (MAVLink's convention).
    pub speed: f64,
    pub yaw: OrbitYaw,
    /// Heading when the orbit started, rad (for [`OrbitYaw::Hold`]).
    yaw0: f64,
    /// The reference's angle about the centre (counter-clockwise from x), its radius, radial
    /// speed, angular rate and climb rate.
    angle: f64,
    r: f64,
    vr: f64,
    w: f64,
    vz: f64,
    reference: Reference,
}

impl Orbit {
    /// One step of the reference. Half the acceleration limit is given to the turn (the
    /// centripetal part is kept under it when the speed is chosen) and half to joining the
    /// circle, so the sum stays within the envelope.
    fn advance(&mut self, envelope: &Envelope, home: [f64; 3], dt: f64) {
        let a = 0.5 * envelope.max_accel_m_s2;
        let towards = |d: f64, v: f64, vmax_up: f64, vmax_down: f64| -> f64 {
            let wanted = ((2.0 * a * d.abs()).sqrt() * d.signum()).clamp(-vmax_down, vmax_up);
            v + (wanted - v).clamp(-a * dt, a * dt)
        };
        let vr_max = 0.5 * envelope.max_xy_speed_m_s;
        self.vr = towards(self.radius - self.r, self.vr, vr_max, vr_max);
        self.r = (self.r + self.vr * dt).max(0.0);
        // Clockwise seen from above is a negative angle in the z-up frame.
        let w_target = -self.speed / self.radius;
        let dw = a / self.r.max(0.2) * dt;
        self.w += (w_target - self.w).clamp(-dw, dw);
        self.angle += self.w * dt;
        let p = self.reference.position;
        self.vz = towards(
            self.z - p[2],
            self.vz,
            envelope.max_up_speed_m_s,
            envelope.max_down_speed_m_s,
        );
        let (s, c) = self.angle.sin_cos();
        let position = envelope.fence_clamp(
            home,
            [
                self.centre[0] + self.r * c,
                self.centre[1] + self.r * s,
                p[2] + self.vz * dt,
            ],
        );
        let velocity = [
            self.vr * c - self.r * self.w * s,
            self.vr * s + self.r * self.w * c,
            self.vz,
        ];
        let am = envelope.max_accel_m_s2;
        let acceleration: [f64; 3] = std::array::from_fn(|k| {
            ((velocity[k] - self.reference.velocity[k]) / dt.max(1e-6)).clamp(-am, am)
        });
        self.reference = Reference {
            position,
            velocity,
            acceleration,
        };
    }

    /// The heading this step asks for (None: keep the current one).
    fn yaw_rad(&self) -> Option<f64> {
        let r = &self.reference;
        match self.yaw {
            OrbitYaw::FaceCentre => {
                let d = [
                    self.centre[0] - r.position[0],
                    self.centre[1] - r.position[1],
                ];
                (d[0].hypot(d[1]) > 0.3).then(|| d[1].atan2(d[0]))
            }
            OrbitYaw::Tangent => {
                let v = r.velocity;
                (v[0].hypot(v[1]) > 0.05).then(|| v[1].atan2(v[0]))
            }
            OrbitYaw::Hold => Some(self.yaw0),
        }
    }
}

/// The circle asked (already checked by the commander) and the orbit flown so far, if any.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbitCircle {
    pub centre: [f64; 2],
    /// Altitude, m.
    pub z: f64,
    pub radius: f64,
    /// Signed speed, m/s, positive clockwise.
    pub speed: f64,
    pub yaw: OrbitYaw,
    pub prev: Option<Orbit>,
}

impl GuidanceMode for Orbit {
    type Request = OrbitCircle;

    /// A new orbit joins the circle from where the vehicle is; a changed one from its own
    /// reference, so the motion stays smooth.
    fn activate(c: OrbitCircle, start: &Start) -> Result<Self, String> {
        let (centre, z, radius, speed, yaw) = (c.centre, c.z, c.radius, c.speed, c.yaw);
        let here = start.measured;
        Ok(match c.prev {
            Some(o) => Orbit {
                centre,
                z,
                radius,
                speed,
                yaw,
                angle: (o.reference.position[1] - centre[1])
                    .atan2(o.reference.position[0] - centre[0]),
                r: (o.reference.position[0] - centre[0]).hypot(o.reference.position[1] - centre[1]),
                ..o
            },
            None => Orbit {
                centre,
                z,
                radius,
                speed,
                yaw,
                yaw0: start.yaw,
                angle: (here[1] - centre[1]).atan2(here[0] - centre[0]),
                r: (here[0] - centre[0]).hypot(here[1] - centre[1]),
                vr: 0.0,
                w: 0.0,
                vz: 0.0,
                reference: Reference::hold(here),
            },
        })
    }

    fn reference(&self) -> Reference {
        self.reference
    }

    fn phase(&self) -> Phase {
        Phase::Setpoint
    }

    fn step(&mut self, input: &StepInput<'_>) -> StepOutput {
        self.advance(input.envelope, input.home, input.dt);
        StepOutput {
            yaw: self.yaw_rad(),
            ..StepOutput::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::test_support::*;

    /// Position, velocity and yaw of one step.
    type OrbitSample = ([f64; 3], [f64; 3], f64);

    /// Flies an orbit request from a hover and returns the samples (position, velocity) of
    /// its last `sample_s` seconds, after `settle_s`.
    fn orbit_samples(
        req: OrbitRequest,
        settle_s: f64,
        sample_s: f64,
    ) -> (Supervisor, Vec<Event>, Vec<OrbitSample>) {
        let (mut s, mut pos) = hovering();
        assert_eq!(s.handle(Command::Orbit(req), &ctx()), Reply::Accepted);
        assert_eq!(s.mode(), FlightMode::Orbit);
        let mut events = s.drain_events().collect::<Vec<_>>();
        events.extend(fly(&mut s, 12.0, 12.0 + settle_s, &mut pos));
        let (dt, mut vel) = (0.01, [0.0; 3]);
        let mut samples = Vec::new();
        let n = (sample_s / dt).round() as usize;
        for k in 1..=n {
            let g = s.update(12.0 + settle_s + k as f64 * dt, dt, pos, vel);
            pos = g.reference.position;
            vel = g.reference.velocity;
            samples.push((pos, vel, g.yaw_rad));
        }
        (s, events, samples)
    }

    #[test]
    fn orbit_circles_the_centre_at_the_asked_radius_and_speed_clockwise_facing_the_centre() {
        let req = OrbitRequest {
            centre_m: Some([2.0, 0.0]),
            altitude_m: Some(1.5),
            radius_m: Some(1.5),
            speed_m_s: Some(0.5),
            yaw: None,
        };
        let (s, _, samples) = orbit_samples(req, 30.0, 20.0);
        for (p, v, yaw) in &samples {
            let d = [p[0] - 2.0, p[1]];
            let r = d[0].hypot(d[1]);
            assert!((r - 1.5).abs() < 0.02, "radius {r}");
            assert!((p[2] - 1.5).abs() < 0.01, "altitude {}", p[2]);
            assert!((v[0].hypot(v[1]) - 0.5).abs() < 0.02, "speed {v:?}");
            // Clockwise seen from above: (p - c) x v points down in the z-up frame.
            assert!(d[0] * v[1] - d[1] * v[0] < 0.0, "direction");
            let facing = (-d[1]).atan2(-d[0]);
            assert!(
                octoftc_hal::frames::wrap_pi(yaw - facing).abs() < 0.05,
                "yaw {yaw} vs {facing}"
            );
        }
        assert_eq!(s.mode(), FlightMode::Orbit);
    }

    #[test]
    fn a_negative_radius_orbits_counter_clockwise_and_too_fast_an_orbit_is_slowed_and_said() {
        let req = OrbitRequest {
            centre_m: None,
            altitude_m: None,
            radius_m: Some(-1.0),
            speed_m_s: Some(5.0),
            yaw: Some(OrbitYaw::Tangent),
        };
        let (_, events, samples) = orbit_samples(req, 30.0, 10.0);
        assert_eq!(said(&events, "orbit speed limited").len(), 1, "{events:?}");
        // Half the 1 m/s^2 acceleration limit at 1 m: sqrt(0.5) m/s.
        let vmax = 0.5f64.sqrt();
        for (p, v, yaw) in &samples {
            let speed = v[0].hypot(v[1]);
            assert!((speed - vmax).abs() < 0.02, "speed {speed}");
            assert!(p[0] * v[1] - p[1] * v[0] > 0.0, "counter-clockwise");
            assert!(
                octoftc_hal::frames::wrap_pi(yaw - v[1].atan2(v[0])).abs() < 0.05,
                "tangent yaw"
            );
        }
    }

    #[test]
    fn hold_ends_an_orbit_where_the_vehicle_is() {
        let req = OrbitRequest {
            centre_m: None,
            altitude_m: None,
            radius_m: Some(1.0),
            speed_m_s: Some(0.5),
            yaw: None,
        };
        let (mut s, _, samples) = orbit_samples(req, 20.0, 1.0);
        let mut pos = samples.last().unwrap().0;
        assert_eq!(
            s.handle(Command::SetMode(FlightMode::Hold), &ctx()),
            Reply::Accepted
        );
        let here = pos;
        fly(&mut s, 33.0, 40.0, &mut pos);
        assert!(near(pos, here, 0.01), "{pos:?} vs {here:?}");
    }
}
