//! Offboard (PX4 OFFBOARD): position/velocity setpoints ([`Offboard`]) and attitude targets
//! ([`Attitude`]), flown from where the vehicle was when offboard started. Whatever a client
//! asks is flown as a bounded, smooth motion: clamped to the envelope's speeds, acceleration
//! and cylinder fence, and stopped at the plan geofence.

use super::{GuidanceMode, Phase, Start, StepInput, StepOutput};
use crate::runtime::envelope::Envelope;
use crate::runtime::geofence::Geofence;
use crate::runtime::{AttitudeTarget, Setpoint};
use octoftc_mission::Reference;

/// Follows the newest position/velocity setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Offboard {
    reference: Reference,
}

impl GuidanceMode for Offboard {
    type Request = ();

    fn activate(_: (), start: &Start) -> Result<Self, String> {
        Ok(Self {
            reference: Reference::hold(start.measured),
        })
    }

    fn reference(&self) -> Reference {
        self.reference
    }

    fn phase(&self) -> Phase {
        Phase::Setpoint
    }

    fn step(&mut self, input: &StepInput<'_>) -> StepOutput {
        let Some(sp) = input.setpoint else {
            return StepOutput::default();
        };
        let r = &self.reference;
        let (next, clamped) = offboard_step(r, &sp, input.envelope, input.home, input.dt);
        // And the plan's fence (inclusion/exclusion zones): a step out of it refused.
        let (next, refused) = geofence_step(input.geofence, r, next);
        self.reference = next;
        let yaw = if let Some(y) = sp.yaw_rad.filter(|y| y.is_finite()) {
            Some(y)
        } else if let Some(rate) = sp.yaw_rate_rad_s.filter(|r| r.is_finite()) {
            let rate = rate.clamp(-MAX_YAW_RATE_RAD_S, MAX_YAW_RATE_RAD_S);
            Some(octoftc_hal::frames::wrap_pi(input.yaw + rate * input.dt))
        } else {
            None
        };
        StepOutput {
            yaw,
            clamped: clamped || refused,
            ..StepOutput::default()
        }
    }
}

/// Flies the newest attitude target: its tilt with the position loop bypassed, its thrust
/// as a climb rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    /// The altitude the thrust moves (x/y are the estimate's).
    reference: Reference,
    target: AttitudeTarget,
}

impl Attitude {
    /// The [roll, pitch] to fly, rad.
    pub fn tilt_rad(&self) -> [f64; 2] {
        [self.target.roll_rad, self.target.pitch_rad]
    }
}

impl GuidanceMode for Attitude {
    /// The target to fly first.
    type Request = AttitudeTarget;

    fn activate(target: AttitudeTarget, start: &Start) -> Result<Self, String> {
        Ok(Self {
            reference: Reference::hold(start.measured),
            target,
        })
    }

    fn reference(&self) -> Reference {
        self.reference
    }

    fn phase(&self) -> Phase {
        Phase::Setpoint
    }

    fn step(&mut self, input: &StepInput<'_>) -> StepOutput {
        let Some(a) = input.attitude_target else {
            return StepOutput::default();
        };
        self.target = a;
        let (next, clamped) = attitude_altitude_step(
            &self.reference,
            &a,
            input.measured,
            input.envelope,
            input.home,
            input.dt,
        );
        self.reference = next;
        StepOutput {
            yaw: Some(a.yaw_rad),
            clamped,
            ..StepOutput::default()
        }
    }
}

/// Yaw rate an offboard setpoint may ask, rad/s (PX4's MPC_YAWRAUTO_MAX default, 45 deg/s).
pub const MAX_YAW_RATE_RAD_S: f64 = std::f64::consts::FRAC_PI_4;
/// Collective of an attitude target that hovers (PX4's MPC_THR_HOVER default).
pub const HOVER_THRUST: f64 = 0.5;

/// The climb rate an attitude target's collective asks, m/s: 0 at [`HOVER_THRUST`], the
/// envelope's climb rate at 1 and its sink rate at 0, linear between. Where PX4 hands the
/// thrust to the motors as it is, we let the altitude loop fly it: the sliding-mode altitude
/// law compensates the tilt and the lost motors, so a client's collective means the same on a
/// faulty octorotor as on a healthy one, and cannot climb or sink beyond the envelope.
pub fn climb_rate_for_thrust(thrust: f64, envelope: &Envelope) -> f64 {
    let t = if thrust.is_finite() {
        thrust.clamp(0.0, 1.0)
    } else {
        HOVER_THRUST
    };
    if t >= HOVER_THRUST {
        (t - HOVER_THRUST) / (1.0 - HOVER_THRUST) * envelope.max_up_speed_m_s
    } else {
        (t - HOVER_THRUST) / HOVER_THRUST * envelope.max_down_speed_m_s
    }
}

/// One step of the altitude of an attitude target: the climb rate of its thrust, reached at
/// the acceleration limit, integrated and kept inside the fence's ceiling and above the ground.
/// x/y follow the estimate (not flown). Returns the next reference and whether the fence
/// stopped the climb.
pub fn attitude_altitude_step(
    r: &Reference,
    a: &AttitudeTarget,
    measured: [f64; 3],
    envelope: &Envelope,
    home: [f64; 3],
    dt: f64,
) -> (Reference, bool) {
    let wanted = a.thrust.map_or(0.0, |t| climb_rate_for_thrust(t, envelope));
    let dv = envelope.max_accel_m_s2 * dt;
    let vz = r.velocity[2] + (wanted - r.velocity[2]).clamp(-dv, dv);
    let z = r.position[2] + vz * dt;
    let fenced = envelope.fence_clamp(home, [home[0], home[1], z])[2];
    let stopped = (fenced - z).abs() > 1e-12;
    let vz = if stopped { 0.0 } else { vz };
    (
        Reference {
            position: [measured[0], measured[1], fenced],
            velocity: [0.0, 0.0, vz],
            acceleration: [0.0; 3],
        },
        stopped && wanted != 0.0,
    )
}

/// The plan geofence on one offboard step: a step that would leave the allowed region (or go
/// deeper outside it) is refused and the reference stops horizontally where it was. Returns
/// the reference and whether the step was refused.
pub fn geofence_step(fence: &Geofence, prev: &Reference, next: Reference) -> (Reference, bool) {
    if fence.is_empty() {
        return (next, false);
    }
    let before = fence.outside_by([prev.position[0], prev.position[1]]);
    let after = fence.outside_by([next.position[0], next.position[1]]);
    if after <= 0.0 || after < before {
        return (next, false);
    }
    let stopped = Reference {
        position: [prev.position[0], prev.position[1], next.position[2]],
        velocity: [0.0, 0.0, next.velocity[2]],
        acceleration: [0.0, 0.0, next.acceleration[2]],
    };
    (stopped, true)
}

/// One step of the offboard reference towards setpoint `sp`: the target (a position, or a
/// velocity) is clamped into the fence and the speed limits, and the reference moves towards
/// it with its velocity changing no faster than the acceleration limit, braking in time to
/// stop at a position target. So a setpoint of any size is flown as a bounded, smooth motion.
/// A setpoint with a non-finite component is ignored (the reference comes to a stop). Returns
/// the next reference and whether the envelope changed what was asked.
pub fn offboard_step(
    r: &Reference,
    sp: &Setpoint,
    envelope: &Envelope,
    home: [f64; 3],
    dt: f64,
) -> (Reference, bool) {
    let finite = |v: &Option<[f64; 3]>| v.is_none_or(|v| v.iter().all(|c| c.is_finite()));
    let sane = finite(&sp.position_m) && finite(&sp.velocity_m_s);
    let mut clamped = !sane;
    let a = envelope.max_accel_m_s2;
    // The velocity wanted this step.
    let wanted: [f64; 3] = match (sane, sp.position_m, sp.velocity_m_s) {
        (true, Some(p), _) => {
            let fenced = envelope.fence_clamp(home, p);
            clamped |= fenced[0] != p[0]
                || fenced[1] != p[1]
                || fenced[2] < p[2] - 1e-9
                || fenced[2] > p[2] + 1e-9;
            // Towards the target, no faster than stops there at the acceleration limit.
            let d: [f64; 3] = std::array::from_fn(|k| fenced[k] - r.position[k]);
            let h = d[0].hypot(d[1]);
            let vh = (2.0 * a * h).sqrt();
            let vz = (2.0 * a * d[2].abs()).sqrt() * d[2].signum();
            let k = if h > 1e-9 { vh / h } else { 0.0 };
            envelope.speed_clamp([d[0] * k, d[1] * k, vz])
        }
        (true, None, Some(v)) => {
            let c = envelope.speed_clamp(v);
            clamped |= c != v;
            c
        }
        _ => [0.0; 3],
    };
    let dv_max = a * dt;
    let velocity: [f64; 3] =
        std::array::from_fn(|k| r.velocity[k] + (wanted[k] - r.velocity[k]).clamp(-dv_max, dv_max));
    let moved: [f64; 3] = std::array::from_fn(|k| r.position[k] + velocity[k] * dt);
    let position = envelope.fence_clamp(home, moved);
    // Where the fence (or the ground) stopped the motion, the velocity on that axis stops too.
    let velocity: [f64; 3] = std::array::from_fn(|k| {
        if (position[k] - moved[k]).abs() > 1e-12 {
            0.0
        } else {
            velocity[k]
        }
    });
    // The acceleration fed forward, so the position loop does not lag the speed-up and then
    // overshoot the speed limit catching up.
    // Within the limit, also where the fence stops the motion (that stop is not fed forward).
    let acceleration: [f64; 3] =
        std::array::from_fn(|k| ((velocity[k] - r.velocity[k]) / dt.max(1e-6)).clamp(-a, a));
    (
        Reference {
            position,
            velocity,
            acceleration,
        },
        clamped,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::test_support::*;

    #[test]
    fn offboard_needs_a_fresh_setpoint_and_falls_back_to_hold() {
        let mut s = Supervisor::new(VehicleSettings::default());
        let mut pos = [0.0; 3];
        s.update(0.0, 0.01, pos, [0.0; 3]);
        s.handle(Command::Arm { force: false }, &ctx());
        assert!(matches!(
            s.handle(Command::SetMode(FlightMode::Offboard), &ctx()),
            Reply::Denied(_)
        ));
        s.handle(
            Command::Setpoint(Setpoint {
                position_m: Some([0.0, 0.0, 0.5]),
                ..Default::default()
            }),
            &ctx(),
        );
        assert_eq!(
            s.handle(Command::SetMode(FlightMode::Offboard), &ctx()),
            Reply::Accepted
        );
        // 0.5 m at the 1 m/s^2 acceleration limit (1.4 s), the setpoint streamed.
        let sp = Setpoint {
            position_m: Some([0.0, 0.0, 0.5]),
            ..Default::default()
        };
        for k in 0..4 {
            fly(&mut s, 0.6 * k as f64, 0.6 * (k + 1) as f64, &mut pos);
            s.handle(Command::Setpoint(sp), &ctx());
        }
        assert!((pos[2] - 0.5).abs() < 1e-3 && pos[0] == 0.0, "{pos:?}");
        fly(&mut s, 2.4, 4.0, &mut pos);
        assert_eq!(s.mode(), FlightMode::Hold);
    }

    /// Armed, 1 m up and in offboard, streaming `sp` every step for `seconds`; returns the
    /// largest horizontal and vertical speeds flown, the events, and the final position.
    fn runaway(sp: Setpoint, seconds: f64) -> (f64, f64, Vec<Event>, [f64; 3], Supervisor) {
        let (mut s, mut pos) = hovering();
        s.handle(Command::Setpoint(sp), &ctx());
        assert_eq!(
            s.handle(Command::SetMode(FlightMode::Offboard), &ctx()),
            Reply::Accepted
        );
        let dt = 0.01;
        let (mut vxy, mut vz) = (0.0f64, 0.0f64);
        let mut events = Vec::new();
        let n = (seconds / dt).round() as usize;
        for k in 1..=n {
            let t = 12.0 + k as f64 * dt;
            s.handle(Command::Setpoint(sp), &ctx());
            let g = s.update(t, dt, pos, [0.0; 3]);
            let r = g.reference;
            vxy = vxy.max(r.velocity[0].hypot(r.velocity[1]));
            vz = vz.max(r.velocity[2].abs());
            let moved: [f64; 3] = std::array::from_fn(|i| (r.position[i] - pos[i]) / dt);
            vxy = vxy.max(moved[0].hypot(moved[1]));
            vz = vz.max(moved[2].abs());
            pos = r.position;
            events.extend(s.drain_events());
        }
        (vxy, vz, events, pos, s)
    }

    #[test]
    fn runaway_offboard_setpoints_fly_within_the_speed_limits_and_the_geofence() {
        let e = Envelope::default();
        let cases = [
            ("z = 10 km up", Some([0.0, 0.0, 10_000.0]), None),
            ("x = y = 1e30", Some([1e30, 1e30, 1.0]), None),
            ("vx = 1e30", None, Some([1e30, 0.0, 0.0])),
            ("vz = -1e30 (down)", None, Some([0.0, 0.0, -1e30])),
            ("NaN position", Some([f64::NAN, 0.0, 1.0]), None),
        ];
        for (what, position_m, velocity_m_s) in cases {
            let sp = Setpoint {
                position_m,
                velocity_m_s,
                ..Default::default()
            };
            let (vxy, vz, events, pos, s) = runaway(sp, 60.0);
            assert!(vxy <= e.max_xy_speed_m_s + 1e-9, "{what}: {vxy} m/s");
            assert!(vz <= e.max_up_speed_m_s + 1e-9, "{what}: {vz} m/s");
            assert!(!e.outside(s.home(), pos, 1e-9), "{what}: at {pos:?}");
            assert!(pos[2] >= 0.0, "{what}: {pos:?}");
            let clamped = said(&events, "clamped");
            assert_eq!(clamped.len(), 1, "{what}: said {clamped:?}");
        }
    }

    #[test]
    fn hold_after_a_runaway_setpoint_starts_from_where_the_vehicle_is() {
        let sp = Setpoint {
            position_m: Some([0.0, 0.0, 10_000.0]),
            ..Default::default()
        };
        let (_, _, _, pos, mut s) = runaway(sp, 2.0);
        // The vehicle lags its reference: it is measured 0.5 m below it.
        let measured = [pos[0], pos[1], pos[2] - 0.5];
        s.update(14.01, 0.01, measured, [0.0, 0.0, 1.0]);
        s.handle(Command::SetMode(FlightMode::Hold), &ctx());
        let g = s.update(14.02, 0.01, measured, [0.0, 0.0, 1.0]);
        assert_eq!(g.reference.position, measured);
        for command in [Command::ReturnToLaunch, Command::Land] {
            let (_, _, _, pos, mut s) = runaway(sp, 2.0);
            let measured = [pos[0], pos[1], pos[2] - 0.5];
            s.update(14.01, 0.01, measured, [0.0; 3]);
            assert_eq!(s.handle(command, &ctx()), Reply::Accepted);
            let g = s.update(14.02, 0.01, measured, [0.0; 3]);
            let d: f64 = (0..3)
                .map(|k| (g.reference.position[k] - measured[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(d < 0.01, "starts {d} m from the vehicle");
        }
    }

    #[test]
    fn an_attitude_target_alone_enters_offboard_and_its_thrust_moves_the_altitude() {
        let (mut s, mut pos) = hovering();
        let a = AttitudeTarget {
            roll_rad: 0.1,
            pitch_rad: -0.05,
            yaw_rad: 0.3,
            thrust: Some(HOVER_THRUST),
        };
        s.handle(Command::AttitudeTarget(a), &ctx());
        assert_eq!(
            s.handle(Command::SetMode(FlightMode::Offboard), &ctx()),
            Reply::Accepted
        );
        // Hover thrust: the tilt is flown, the altitude kept, x/y left to the tilt.
        let z0 = pos[2];
        let (g, _) = fly_attitude(&mut s, a, 12.0, 2.0, &mut pos);
        assert_eq!(g.tilt_rad, Some([0.1, -0.05]));
        assert_eq!(g.yaw_rad, 0.3);
        assert!((g.reference.position[2] - z0).abs() < 1e-9);
        assert_eq!(s.mode(), FlightMode::Offboard);
        // Full thrust: the envelope's climb rate (3 m/s), once the acceleration limit let it.
        let up = AttitudeTarget {
            thrust: Some(1.0),
            ..a
        };
        let (g, _) = fly_attitude(&mut s, up, 14.0, 4.0, &mut pos);
        let climb = s.settings().envelope.max_up_speed_m_s;
        assert!((g.reference.velocity[2] - climb).abs() < 1e-9, "{g:?}");
        // Throttle ignored: the altitude stops (at the acceleration limit) and is kept.
        let keep = AttitudeTarget { thrust: None, ..a };
        let (g, _) = fly_attitude(&mut s, keep, 18.0, 4.0, &mut pos);
        assert_eq!(g.reference.velocity[2], 0.0);
        // A position setpoint takes over from where the vehicle is, position loop back.
        s.handle(
            Command::Setpoint(Setpoint {
                position_m: Some([0.0, 0.0, 2.0]),
                ..Default::default()
            }),
            &ctx(),
        );
        let g = s.update(22.01, 0.01, pos, [0.0; 3]);
        assert_eq!(g.tilt_rad, None);
        assert_eq!(s.mode(), FlightMode::Offboard);
        // Lost: COM_OF_LOSS_T later, held (the default action), tilt given back.
        let g = s.update(23.5, 0.01, pos, [0.0; 3]);
        assert_eq!(s.mode(), FlightMode::Hold);
        assert_eq!(g.tilt_rad, None);
    }

    #[test]
    fn thrust_maps_to_the_envelope_climb_and_sink_rates() {
        let e = Envelope::default();
        assert_eq!(climb_rate_for_thrust(HOVER_THRUST, &e), 0.0);
        assert_eq!(climb_rate_for_thrust(1.0, &e), e.max_up_speed_m_s);
        assert_eq!(climb_rate_for_thrust(0.0, &e), -e.max_down_speed_m_s);
        assert!((climb_rate_for_thrust(0.75, &e) - 0.5 * e.max_up_speed_m_s).abs() < 1e-12);
        assert_eq!(climb_rate_for_thrust(f64::NAN, &e), 0.0);
        assert_eq!(climb_rate_for_thrust(7.0, &e), e.max_up_speed_m_s);
    }

    #[test]
    fn an_attitude_target_climbs_no_higher_than_the_fence_and_a_breach_takes_gf_action() {
        let (mut s, mut pos) = hovering();
        let up = AttitudeTarget {
            thrust: Some(1.0),
            ..Default::default()
        };
        s.handle(Command::AttitudeTarget(up), &ctx());
        s.handle(Command::SetMode(FlightMode::Offboard), &ctx());
        // 125 s at MPC_Z_VEL_MAX_UP (1 m/s) from 1 m: past the 120 m ceiling.
        let (g, events) = fly_attitude(&mut s, up, 12.0, 125.0, &mut pos);
        let ceiling = s.home()[2] + s.settings().envelope.fence_vertical_m;
        assert!((g.reference.position[2] - ceiling).abs() < 1e-9, "{g:?}");
        assert_eq!(said(&events, "clamped").len(), 1);
        // Carried beyond it (a gust, a bad estimate): GF_ACTION 2 holds, back at the fence.
        s.handle(Command::AttitudeTarget(up), &ctx());
        let g = s.update(137.01, 0.01, [0.0, 0.0, ceiling + 2.0], [0.0; 3]);
        assert_eq!(s.mode(), FlightMode::Hold);
        assert_eq!(g.tilt_rad, None);
        assert!(said(&s.drain_events().collect::<Vec<_>>(), "geofence breached").len() == 1);
    }

    #[test]
    fn a_yaw_rate_setpoint_turns_the_heading_and_a_yaw_wins_over_it() {
        let (mut s, pos) = hovering();
        let sp = Setpoint {
            velocity_m_s: Some([0.0; 3]),
            yaw_rate_rad_s: Some(0.2),
            ..Default::default()
        };
        s.handle(Command::Setpoint(sp), &ctx());
        s.handle(Command::SetMode(FlightMode::Offboard), &ctx());
        let mut g = None;
        for k in 1..=100 {
            s.handle(Command::Setpoint(sp), &ctx());
            g = Some(s.update(12.0 + k as f64 * 0.01, 0.01, pos, [0.0; 3]));
        }
        // From the takeoff's heading, 0.
        assert!((g.unwrap().yaw_rad - 0.2).abs() < 1e-9);
        // Faster than MPC_YAWRAUTO_MAX is flown at it.
        let fast = Setpoint {
            yaw_rate_rad_s: Some(5.0),
            ..sp
        };
        let before = s.update(13.01, 0.01, pos, [0.0; 3]).yaw_rad;
        s.handle(Command::Setpoint(fast), &ctx());
        let after = s.update(13.02, 0.01, pos, [0.0; 3]).yaw_rad;
        assert!((after - before - MAX_YAW_RATE_RAD_S * 0.01).abs() < 1e-9);
        let both = Setpoint {
            yaw_rad: Some(-1.0),
            ..fast
        };
        s.handle(Command::Setpoint(both), &ctx());
        assert_eq!(s.update(13.03, 0.01, pos, [0.0; 3]).yaw_rad, -1.0);
    }

    #[test]
    fn offboard_setpoints_beyond_a_polygon_fence_stop_at_it() {
        let (mut s, mut pos) = hovering();
        s.handle(Command::SetGeofence(square_fence(3.0)), &ctx());
        let sp = Setpoint {
            position_m: Some([8.0, 0.0, 1.0]),
            ..Default::default()
        };
        let mut events = Vec::new();
        s.handle(Command::Setpoint(sp), &ctx());
        assert_eq!(
            s.handle(Command::SetMode(FlightMode::Offboard), &ctx()),
            Reply::Accepted
        );
        for k in 0..2000 {
            let t = 12.0 + 0.01 * f64::from(k);
            s.handle(Command::Setpoint(sp), &ctx());
            let g = s.update(t, 0.01, pos, [0.0; 3]);
            pos = g.reference.position;
            events.extend(s.drain_events());
        }
        assert!(pos[0] <= 3.0 + 1e-9 && pos[0] > 2.5, "{pos:?}");
        assert_eq!(
            s.mode(),
            FlightMode::Offboard,
            "no breach: the fence held it"
        );
        assert_eq!(said(&events, "clamped").len(), 1);
    }
}
