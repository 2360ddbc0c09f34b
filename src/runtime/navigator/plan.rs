//! Takeoff, land, return to launch and reposition: each a small plan of mission items flown
//! by the mission crate's [`MissionFollower`], so every motion is the trajectory generator's
//! (the paper's Algorithm 1, within its limits).

use super::{GuidanceMode, Start, StepInput, StepOutput};
use crate::runtime::LandedState;
use octoftc_mission::{
    MissionFollower, MissionItem, MissionPlan, Reference, DEFAULT_ACCEPTANCE_RADIUS_M,
};

/// A waypoint at `position_m` with the default acceptance radius, no hold and no yaw.
pub fn wp(position_m: [f64; 3]) -> MissionItem {
    MissionItem::Waypoint {
        position_m,
        hold_s: 0.0,
        acceptance_radius_m: DEFAULT_ACCEPTANCE_RADIUS_M,
        yaw_rad: None,
    }
}

/// A plan being flown from where the vehicle is.
pub struct Plan {
    follower: Box<MissionFollower>,
}

impl Plan {
    fn new(items: Vec<MissionItem>, start: &Start) -> Result<Self, String> {
        let plan = MissionPlan::new(items, start.limits).map_err(|e| e.to_string())?;
        Ok(Self {
            follower: Box::new(MissionFollower::new(plan, start.measured)),
        })
    }

    pub fn set_max_speed(&mut self, v: f64) {
        let _ = self.follower.set_max_speed(v);
    }

    fn step(&mut self, input: &StepInput<'_>) -> StepOutput {
        let f = &mut self.follower;
        f.update(input.t, input.position, input.velocity);
        StepOutput {
            landed: f.landed(),
            finished: f.is_finished().then(|| f.end_index()),
            ..StepOutput::default()
        }
    }
}

/// The landed state of a follower's current item: landing on a land item, taking off on a
/// takeoff item below half the takeoff altitude.
pub fn follower_landed_state(
    follower: &MissionFollower,
    z: f64,
    _takeoff_altitude_m: f64,
) -> Option<LandedState> {
    let item = follower
        .current_item()
        .and_then(|i| follower.plan().items().get(i));
    match item {
        Some(MissionItem::Land) => Some(LandedState::Landing),
        // Half way up the takeoff's own altitude (a NAV_TAKEOFF may ask for another than
        // MIS_TAKEOFF_ALT: with 1 m asked and 2.5 m set, it was "taking off" at 1 m for good).
        Some(MissionItem::Takeoff { altitude_m }) if z < 0.5 * altitude_m => {
            Some(LandedState::Takeoff)
        }
        _ => None,
    }
}

/// The [`GuidanceMode`] of a plan mode: everything but the activation is the [`Plan`]'s.
macro_rules! plan_mode {
    ($mode:ident) => {
        impl $mode {
            pub fn set_max_speed(&mut self, v: f64) {
                self.0.set_max_speed(v);
            }
        }

        impl GuidanceMode for $mode {
            type Request = <$mode as PlanRequest>::Request;

            fn activate(request: Self::Request, start: &Start) -> Result<Self, String> {
                let items = <$mode as PlanRequest>::items(request, start);
                Plan::new(items, start).map($mode)
            }

            fn reference(&self) -> Reference {
                self.0.follower.reference()
            }

            fn step(&mut self, input: &StepInput<'_>) -> StepOutput {
                self.0.step(input)
            }

            fn landed_state(&self, z: f64, takeoff_altitude_m: f64) -> Option<LandedState> {
                follower_landed_state(&self.0.follower, z, takeoff_altitude_m)
            }
        }
    };
}

/// The items a plan mode flies for its request.
pub trait PlanRequest {
    type Request;
    fn items(request: Self::Request, start: &Start) -> Vec<MissionItem>;
}

/// Climb to an altitude, then the commander holds (PX4 AUTO.TAKEOFF).
pub struct Takeoff(Plan);

impl PlanRequest for Takeoff {
    /// The altitude to climb to, m (earth frame, not above home).
    type Request = f64;
    fn items(z: f64, _start: &Start) -> Vec<MissionItem> {
        vec![MissionItem::Takeoff { altitude_m: z }]
    }
}
plan_mode!(Takeoff);

/// Descend where the vehicle is, x/y held, to a touchdown (PX4 AUTO.LAND).
pub struct Land(Plan);

impl PlanRequest for Land {
    type Request = ();
    fn items(_: (), _start: &Start) -> Vec<MissionItem> {
        vec![MissionItem::Land]
    }
}
plan_mode!(Land);

/// Where a return goes and at what altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtlRequest {
    /// Home or a rally point (only x/y are flown to).
    pub destination: [f64; 3],
    /// The altitude of the return, m: climbed to first when above the vehicle.
    pub altitude_m: f64,
    /// Over the destination, descend to this altitude (m) before landing (RTL_DESCEND_ALT).
    pub descend_to_m: Option<f64>,
}

/// Return to launch: climb to the return altitude where needed, fly above the destination,
/// descend to the loiter altitude where asked, land there (PX4 AUTO.RTL). In guided flight
/// the climb is a climb (MPC_Z_V_AUTO_UP, as PX4's), not a takeoff; the paper's lockstep
/// flights (no separate vertical speeds) keep their takeoff item.
pub struct Rtl(Plan);

impl PlanRequest for Rtl {
    type Request = RtlRequest;
    fn items(r: RtlRequest, start: &Start) -> Vec<MissionItem> {
        let (p, z, dest) = (start.measured, r.altitude_m, r.destination);
        let mut items = Vec::with_capacity(4);
        if z > p[2] + 0.05 {
            items.push(if start.limits.vertical.is_some() {
                wp([p[0], p[1], z])
            } else {
                MissionItem::Takeoff { altitude_m: z }
            });
        }
        items.push(wp([dest[0], dest[1], z]));
        if let Some(low) = r.descend_to_m.filter(|low| *low < z) {
            items.push(wp([dest[0], dest[1], low]));
        }
        items.push(MissionItem::Land);
        items
    }
}
plan_mode!(Rtl);

/// DO_REPOSITION / DO_CHANGE_ALTITUDE: fly to a point, then the commander holds there.
pub struct Reposition(Plan);

impl PlanRequest for Reposition {
    /// The target.
    type Request = [f64; 3];
    fn items(target: [f64; 3], _start: &Start) -> Vec<MissionItem> {
        vec![wp(target)]
    }
}
plan_mode!(Reposition);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::test_support::*;

    #[test]
    fn takeoff_then_land_disarms_on_the_ground() {
        let mut s = Supervisor::new(VehicleSettings::default());
        let mut pos = [0.0; 3];
        s.update(0.0, 0.01, pos, [0.0; 3]);
        assert!(matches!(
            s.handle(Command::Takeoff { altitude_m: None }, &ctx()),
            Reply::Denied(_)
        ));
        s.handle(Command::Arm { force: false }, &ctx());
        assert_eq!(
            s.handle(
                Command::Takeoff {
                    altitude_m: Some(1.0)
                },
                &ctx()
            ),
            Reply::Accepted
        );
        fly(&mut s, 0.0, 15.0, &mut pos);
        assert!((pos[2] - 1.0).abs() < 1e-9, "{pos:?}");
        assert_eq!(s.mode(), FlightMode::Hold);
        assert_eq!(s.landed_state(), LandedState::InAir);
        assert!(matches!(
            s.handle(Command::Disarm { force: false }, &ctx()),
            Reply::Denied(_)
        ));
        assert_eq!(s.handle(Command::Land, &ctx()), Reply::Accepted);
        assert_eq!(s.landed_state(), LandedState::Landing);
        fly(&mut s, 15.0, 35.0, &mut pos);
        assert!(!s.armed(), "disarmed after landing");
        assert_eq!(s.landed_state(), LandedState::OnGround);
    }

    #[test]
    fn rtl_goes_to_the_nearest_rally_point_or_home_and_lands_there() {
        let (mut s, _) = hovering();
        s.handle(
            Command::SetRally(vec![[20.0, 0.0, 0.0], [-30.0, 5.0, 0.0]]),
            &ctx(),
        );
        // At 15 m: rally point 0 (5 m) is closer than home (15 m).
        let mut pos = [15.0, 0.0, 1.0];
        s.update(12.01, 0.01, pos, [0.0; 3]);
        assert_eq!(s.handle(Command::ReturnToLaunch, &ctx()), Reply::Accepted);
        let events = fly(&mut s, 12.01, 80.0, &mut pos);
        assert_eq!(said(&events, "rally point 0").len(), 1, "{events:?}");
        assert!(
            (pos[0] - 20.0).abs() < 1e-6 && pos[1].abs() < 1e-6 && pos[2] < 0.1,
            "{pos:?}"
        );
        assert!(!s.armed());
        // Near home, home wins.
        let (mut s, _) = hovering();
        s.handle(Command::SetRally(vec![[20.0, 0.0, 0.0]]), &ctx());
        let mut pos = [2.0, 0.0, 1.0];
        s.update(12.01, 0.01, pos, [0.0; 3]);
        s.handle(Command::ReturnToLaunch, &ctx());
        let events = fly(&mut s, 12.01, 60.0, &mut pos);
        assert_eq!(said(&events, "returning to launch").len(), 1, "{events:?}");
        assert!(pos[0].abs() < 1e-6 && pos[2] < 0.1, "{pos:?}");
    }

    /// Time, position and velocity.
    type Sample = (f64, [f64; 3], [f64; 3]);

    /// PX4's return (`params::Model`'s settings) flown from `pos` with perfect tracking;
    /// returns the trace of (time, position, velocity) and the events.
    fn px4_return_from(pos: [f64; 3]) -> (Vec<Sample>, Vec<Event>) {
        let settings = crate::params::Model::default().settings;
        let mut s = Supervisor::new(settings);
        let mut p = [0.0; 3];
        s.update(0.0, 0.01, p, [0.0; 3]);
        s.handle(Command::Arm { force: false }, &ctx());
        s.handle(
            Command::Takeoff {
                altitude_m: Some(pos[2]),
            },
            &ctx(),
        );
        fly(&mut s, 0.0, 40.0, &mut p);
        // Teleported to the start (the estimate jumps; the return starts from it).
        let mut t = 40.0;
        p = pos;
        s.update(t, 0.01, p, [0.0; 3]);
        assert_eq!(s.handle(Command::ReturnToLaunch, &ctx()), Reply::Accepted);
        let (mut trace, mut events) = (Vec::new(), Vec::new());
        let mut vel = [0.0; 3];
        while s.armed() && t < 400.0 {
            t += 0.01;
            let g = s.update(t, 0.01, p, vel);
            if g.active {
                p = g.reference.position;
                vel = g.reference.velocity;
            }
            trace.push((t, p, vel));
            events.extend(s.drain_events());
        }
        (trace, events)
    }

    #[test]
    fn px4s_return_climbs_to_rtl_return_alt_descends_to_rtl_descend_alt_then_lands_slowing() {
        let (trace, events) = px4_return_from([40.0, 0.0, 20.0]);
        assert_eq!(
            said(&events, "returning to launch at 60 m").len(),
            1,
            "{events:?}"
        );
        let top = trace.iter().map(|x| x.1[2]).fold(0.0, f64::max);
        assert!((top - 60.0).abs() < 1e-6, "{top}");
        // The climb is MPC_Z_V_AUTO_UP's 3 m/s, not the takeoff's 1.5.
        let climb = trace.iter().map(|x| x.2[2]).fold(0.0, f64::max);
        assert!((climb - 3.0).abs() < 1e-9, "{climb}");
        // Over home: 1.5 m/s down to 30 m, a stop there, 1.5 m/s to 10 m, 0.7 below 5 m.
        let sink_at = |z: f64| {
            -trace
                .iter()
                .find(|x| x.1[2] <= z && x.1[0].abs() < 1e-6)
                .unwrap()
                .2[2]
        };
        assert!((sink_at(45.0) - 1.5).abs() < 1e-9);
        assert!((sink_at(20.0) - 1.5).abs() < 1e-9);
        assert!((sink_at(2.0) - 0.7).abs() < 1e-9);
        let stopped_at_30 = trace
            .iter()
            .any(|x| (x.1[2] - 30.0).abs() < 1e-6 && x.2[2] == 0.0);
        assert!(stopped_at_30);
        let last = trace.last().unwrap().1;
        assert!(
            last[0].abs() < 1e-6 && last[1].abs() < 1e-6 && last[2] < 0.1,
            "{last:?}"
        );
    }

    #[test]
    fn near_home_a_return_above_the_cone_returns_level_and_lands() {
        // 6 m from home at 20 m: inside RTL_MIN_DIST and above the 45 deg cone (6 m).
        let (trace, events) = px4_return_from([6.0, 0.0, 20.0]);
        assert_eq!(
            said(&events, "returning to launch at 20 m").len(),
            1,
            "{events:?}"
        );
        assert!(trace.iter().all(|x| x.1[2] <= 20.0 + 1e-9));
        // No descent to RTL_DESCEND_ALT (30 m is above): it lands at once over home.
        let last = trace.last().unwrap().1;
        assert!(last[0].abs() < 1e-6 && last[2] < 0.1, "{last:?}");
        // Below the cone it climbs into it, no higher.
        let (trace, events) = px4_return_from([6.0, 0.0, 2.0]);
        assert_eq!(
            said(&events, "returning to launch at 6 m").len(),
            1,
            "{events:?}"
        );
        let top = trace.iter().map(|x| x.1[2]).fold(0.0, f64::max);
        assert!((top - 6.0).abs() < 1e-6, "{top}");
    }
}
