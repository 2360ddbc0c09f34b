//! The uploaded mission (PX4 AUTO.MISSION) as PX4 flies what clients depend on: from the
//! ground an automatic takeoff to the takeoff altitude first when the first item is not a
//! takeoff; items the vehicle does not act on (camera, gimbal...) done at once; DO_JUMP
//! looping, with its counts kept across pauses; a waypoint with a yaw turned to at most
//! PX4's MPC_YAWRAUTO_MAX default (45 deg/s), one without keeping the heading. The plan stops
//! at a RETURN_TO_LAUNCH item, which the commander flies as a return.

use super::plan::follower_landed_state;
use super::{GuidanceMode, Start, StepInput, StepOutput};
use crate::runtime::LandedState;
use octoftc_hal::frames::wrap_pi;
use octoftc_mission::{MissionFollower, MissionItem, MissionPlan, Reference};

/// Largest turn rate of a mission yaw, rad/s (PX4's MPC_YAWRAUTO_MAX default, 45 deg/s).
const MISSION_YAW_RATE_RAD_S: f64 = std::f64::consts::FRAC_PI_4;

/// What the commander asks: fly `items` from `seq`.
pub struct MissionRequest {
    pub items: Vec<MissionItem>,
    pub seq: usize,
    /// The motors are not running yet: a takeoff goes first unless item `seq` is one.
    pub from_ground: bool,
    /// The altitude of that automatic takeoff, m (earth frame).
    pub takeoff_altitude_m: f64,
    /// DO_JUMP counts so far, one per item.
    pub jump_counts: Vec<u16>,
}

/// The mission being flown. Mission seq = follower index - `prefix`.
pub struct Mission {
    follower: Box<MissionFollower>,
    /// Items put before the mission (an automatic takeoff), not reported.
    prefix: usize,
    /// Reached items already reported.
    reported: usize,
    /// The heading the mission asked for (None: keep the heading).
    yaw_target: Option<f64>,
}

impl Mission {
    pub fn set_max_speed(&mut self, v: f64) {
        let _ = self.follower.set_max_speed(v);
    }

    /// The DO_JUMP counts of the mission's items (empty if they cannot be told apart).
    pub fn jump_counts(&self) -> &[u16] {
        self.follower
            .jump_counts()
            .get(self.prefix..)
            .unwrap_or(&[])
    }
}

impl GuidanceMode for Mission {
    type Request = MissionRequest;

    /// The whole mission goes to the follower (DO_JUMP may go back before `seq`).
    fn activate(r: MissionRequest, start: &Start) -> Result<Self, String> {
        let takeoff_first = matches!(r.items.get(r.seq), Some(MissionItem::Takeoff { .. }));
        let prefix = usize::from(r.from_ground && !takeoff_first);
        let mut items = Vec::with_capacity(r.items.len() + prefix);
        if prefix == 1 {
            items.push(MissionItem::Takeoff {
                altitude_m: r.takeoff_altitude_m,
            });
        }
        items.extend(r.items.iter().map(|item| match *item {
            MissionItem::Jump { target, repeat } => MissionItem::Jump {
                target: target + prefix,
                repeat,
            },
            other => other,
        }));
        let counts: Vec<u16> = std::iter::repeat_n(0, prefix)
            .chain(r.jump_counts.iter().copied())
            .collect();
        let plan = MissionPlan::new(items, start.limits).map_err(|e| e.to_string())?;
        let follower = MissionFollower::resuming(plan, start.measured, prefix, r.seq + prefix)
            .stop_at_return()
            .with_jump_counts(&counts);
        Ok(Self {
            follower: Box::new(follower),
            prefix,
            reported: 0,
            yaw_target: None,
        })
    }

    fn reference(&self) -> Reference {
        self.follower.reference()
    }

    fn step(&mut self, input: &StepInput<'_>) -> StepOutput {
        let (f, prefix) = (&mut self.follower, self.prefix);
        f.update(input.t, input.position, input.velocity);
        let mut out = StepOutput::default();
        for r in &f.reached()[self.reported..] {
            if r.index >= prefix {
                out.reached.push(r.index - prefix);
            }
        }
        self.reported = f.reached().len();
        if let Some(i) = f.current_item() {
            if i >= prefix {
                out.current = Some(i - prefix);
            }
            if let Some(MissionItem::Waypoint {
                yaw_rad: Some(y), ..
            }) = f.plan().items().get(i)
            {
                self.yaw_target = Some(*y);
            }
        }
        out.yaw = Some(mission_yaw_step(input.yaw, self.yaw_target, input.dt));
        out.landed = f.landed();
        if f.is_finished() {
            out.finished = Some(f.end_index().saturating_sub(prefix));
        }
        out
    }

    fn landed_state(&self, z: f64, takeoff_altitude_m: f64) -> Option<LandedState> {
        follower_landed_state(&self.follower, z, takeoff_altitude_m)
    }
}

/// The heading reference turned towards `target` by at most the mission yaw rate over `dt`
/// (a step of the reference would ask the yaw loop for all the authority it has).
pub fn mission_yaw_step(yaw: f64, target: Option<f64>, dt: f64) -> f64 {
    match target {
        Some(t) if t.is_finite() && yaw.is_finite() && dt.is_finite() && dt > 0.0 => {
            let step = MISSION_YAW_RATE_RAD_S * dt;
            wrap_pi(yaw + wrap_pi(t - yaw).clamp(-step, step))
        }
        _ => yaw,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::test_support::*;

    #[test]
    fn armed_and_switched_to_mission_it_takes_off_flies_and_returns() {
        let mut s = Supervisor::new(VehicleSettings::default());
        let mut pos = [0.0; 3];
        s.update(0.0, 0.01, pos, [0.0; 3]);
        let items = vec![
            wp([1.0, 0.0, 1.0]),
            MissionItem::ChangeSpeed { speed_m_s: 0.5 },
            wp([1.0, 1.0, 1.0]),
            MissionItem::ReturnToLaunch,
        ];
        s.handle(Command::SetMission(items), &ctx());
        s.handle(Command::Arm { force: false }, &ctx());
        assert_eq!(
            s.handle(Command::SetMode(FlightMode::Mission), &ctx()),
            Reply::Accepted
        );
        let events = fly(&mut s, 0.0, 60.0, &mut pos);
        let reached: Vec<usize> = events
            .iter()
            .filter_map(|e| {
                if let Event::ItemReached(i) = e {
                    Some(*i)
                } else {
                    None
                }
            })
            .collect();
        assert_eq!(reached, [0, 1, 2], "no reached for the RTL item");
        assert_eq!(s.mission_state(), MissionState::Complete);
        assert!(!s.armed());
        assert!(
            pos[0].abs() < 1e-6 && pos[1].abs() < 1e-6 && pos[2] < 0.1,
            "{pos:?}"
        );
    }

    #[test]
    fn a_mission_skips_camera_items_loops_its_jump_and_turns_to_waypoint_yaw() {
        let mut s = Supervisor::new(VehicleSettings::default());
        let mut pos = [0.0; 3];
        s.update(0.0, 0.01, pos, [0.0; 3]);
        let turn = MissionItem::Waypoint {
            position_m: [1.0, 1.0, 1.0],
            hold_s: 0.0,
            acceptance_radius_m: DEFAULT_ACCEPTANCE_RADIUS_M,
            yaw_rad: Some(1.0),
        };
        let items = vec![
            wp([1.0, 0.0, 1.0]),
            MissionItem::Skip,
            turn,
            MissionItem::Jump {
                target: 0,
                repeat: 1,
            },
            MissionItem::Skip,
            MissionItem::ReturnToLaunch,
        ];
        s.handle(Command::SetMission(items), &ctx());
        s.handle(Command::Arm { force: false }, &ctx());
        s.handle(Command::SetMode(FlightMode::Mission), &ctx());
        let mut events = fly(&mut s, 0.0, 6.0, &mut pos);
        // Turning at no more than 45 deg/s, towards the waypoint's yaw once it is current.
        let g = s.update(6.01, 0.01, pos, [0.0; 3]);
        assert!(
            g.yaw_rad.abs() < 1e-9,
            "still on the first leg: {}",
            g.yaw_rad
        );
        events.extend(fly(&mut s, 6.01, 120.0, &mut pos));
        assert_eq!(reached_of(&events), [0, 1, 2, 0, 1, 2, 4]);
        assert_eq!(s.mission_state(), MissionState::Complete);
        assert!(!s.armed(), "returned and landed");
        let g = s.update(120.01, 0.01, pos, [0.0; 3]);
        assert!((g.yaw_rad - 1.0).abs() < 1e-9, "{}", g.yaw_rad);
        let currents: Vec<usize> = events
            .iter()
            .filter_map(|e| match e {
                Event::CurrentItem(i) => Some(*i),
                _ => None,
            })
            .collect();
        assert!(currents.ends_with(&[5]), "{currents:?}");
        assert_eq!(
            currents.iter().filter(|&&c| c == 2).count(),
            2,
            "{currents:?}"
        );
    }

    #[test]
    fn the_mission_yaw_turns_at_the_rate_limit() {
        let y = (0..100).fold(0.0, |y, _| mission_yaw_step(y, Some(3.0), 0.01));
        assert!((y - MISSION_YAW_RATE_RAD_S).abs() < 1e-9);
        // The short way round, across pi.
        let y = mission_yaw_step(3.1, Some(-3.1), 0.01);
        assert!(!(-3.1..=3.1).contains(&y), "{y}");
        assert_eq!(mission_yaw_step(0.5, None, 0.01), 0.5);
        assert_eq!(mission_yaw_step(0.5, Some(f64::NAN), 0.01), 0.5);
    }
}
