//! Command handling: each [`Command`] the bridge sends, checked and turned into the mode it
//! asks for (PX4's commander and navigator semantics for DO_REPOSITION, DO_CHANGE_ALTITUDE,
//! DO_ORBIT, DO_SET_HOME and DO_PAUSE_CONTINUE; see each function), and the plans uploaded
//! (mission, geofence, rally points).

use super::arming::ArmContext;
use crate::runtime::geofence::Geofence;
use crate::runtime::navigator::orbit::{
    OrbitCircle, DEFAULT_ORBIT_RADIUS_M, DEFAULT_ORBIT_SPEED_M_S, MAX_ORBIT_RADIUS_M,
    MIN_ORBIT_RADIUS_M,
};
use crate::runtime::navigator::{GuidanceMode, Guide, Orbit, Reposition};
use crate::runtime::supervisor::Supervisor;
use crate::runtime::{
    Command, Event, FlightMode, MissionState, OrbitRequest, OrbitYaw, Reply, Severity,
};
use octoftc_mission::MissionItem;

/// Lowest altitude above the ground a reposition or orbit may ask for, m.
const MIN_GUIDED_ALTITUDE_M: f64 = 0.3;

impl Supervisor {
    /// Handles one command. Strategy, controller and failure commands are the vehicle's, not
    /// the supervisor's, and are refused here.
    pub fn handle(&mut self, command: Command, ctx: &ArmContext) -> Reply {
        if let Some(r) = self.refused_without_estimate(&command) {
            return r;
        }
        match command {
            Command::GcsHeard => self.gcs_heard(),
            Command::Arm { force } => self.arm(force, ctx),
            Command::Disarm { force } => self.disarm_command(force),
            Command::Takeoff { altitude_m } => self.takeoff_command(altitude_m),
            Command::Land => self.start_land(),
            Command::ReturnToLaunch => self.start_rtl(),
            Command::SetMode(mode) => self.set_mode(mode),
            Command::StartMission { first } => {
                let seq = first.unwrap_or(if self.mission_state == MissionState::Complete {
                    0
                } else {
                    self.mission_seq
                });
                self.start_mission(seq)
            }
            Command::SetCurrentMissionItem(seq) => self.set_current_item(seq),
            Command::SetGeofence(fence) => self.set_geofence(fence),
            Command::SetRally(points) => self.set_rally(points),
            Command::SetMission(items) => self.set_mission(items),
            Command::ChangeSpeed(v) => self.change_speed(v),
            Command::Setpoint(sp) => {
                self.setpoint = Some((sp, self.link_now()));
                Reply::Accepted
            }
            Command::AttitudeTarget(a) => {
                self.attitude_target = Some((a, self.link_now()));
                Reply::Accepted
            }
            Command::SetSettings(s) => {
                self.settings = *s;
                Reply::Accepted
            }
            Command::Reposition {
                xy_m,
                altitude_m,
                yaw_rad,
                speed_m_s,
                change_mode,
            } => self.reposition(xy_m, altitude_m, yaw_rad, speed_m_s, change_mode),
            Command::Orbit(req) => self.start_orbit(&req),
            Command::SetHome(p) => self.set_home(p),
            Command::PauseContinue { pause } => self.pause_continue(pause),
            Command::InjectMotorFailure { .. }
            | Command::RestoreMotor { .. }
            | Command::SetStrategy(_)
            | Command::ReplaceController(_)
            | Command::MotorTest { .. }
            | Command::Reboot(_)
            | Command::Rebuild { .. }
            | Command::Shutdown => Reply::Denied("not a supervisor command".into()),
        }
    }

    /// A GCS heartbeat: the datalink counts from now (link time), and a loss is over.
    fn gcs_heard(&mut self) -> Reply {
        self.gcs_heard_at = Some(self.link_now());
        if self.datalink_lost {
            self.datalink_lost = false;
            self.text(Severity::Info, "datalink regained");
        }
        Reply::Accepted
    }

    fn disarm_command(&mut self, force: bool) -> Reply {
        if self.engaged && !self.on_ground() && !force {
            return Reply::Denied(
                "disarm refused: in the air (force it to stop the motors)".into(),
            );
        }
        self.disarm(if force { "forced" } else { "by command" });
        Reply::Accepted
    }

    fn takeoff_command(&mut self, altitude_m: Option<f64>) -> Reply {
        let alt = altitude_m.unwrap_or(self.settings.takeoff_altitude_m);
        if !(alt.is_finite() && (0.2..=100.0).contains(&alt)) {
            return Reply::Denied(format!(
                "takeoff refused: altitude {alt} m above home is not in 0.2..100 m"
            ));
        }
        self.start_takeoff(alt)
    }

    fn set_current_item(&mut self, seq: usize) -> Reply {
        if seq >= self.mission.len() {
            return Reply::Denied(format!(
                "item {seq} does not exist ({} items)",
                self.mission.len()
            ));
        }
        self.mission_seq = seq;
        self.events.push(Event::CurrentItem(seq));
        if self.mode == FlightMode::Mission
            && self.armed
            && self.mission_state == MissionState::Active
        {
            return self.start_mission(seq);
        }
        if self.mission_state == MissionState::Complete {
            self.mission_state = MissionState::NotStarted;
        }
        Reply::Accepted
    }

    fn set_mission(&mut self, items: Vec<MissionItem>) -> Reply {
        let flying_it =
            self.mode == FlightMode::Mission && self.mission_state == MissionState::Active;
        self.jump_counts = vec![0; items.len()];
        self.mission = items;
        self.mission_seq = 0;
        self.mission_state = if self.mission.is_empty() {
            MissionState::NoMission
        } else {
            MissionState::NotStarted
        };
        self.events.push(Event::CurrentItem(0));
        if flying_it {
            if self.mission.is_empty() {
                self.mode = FlightMode::Hold;
                self.hold_here();
            } else {
                return self.start_mission(0);
            }
        }
        Reply::Accepted
    }

    fn change_speed(&mut self, v: f64) -> Reply {
        if !(v.is_finite() && v > 0.0 && v <= octoftc_mission::MAX_SPEED_LIMIT_M_S) {
            return Reply::Denied(format!("speed {v} m/s refused: must be in (0, 20]"));
        }
        // Capped by MPC_XY_VEL_MAX in guided flight at PX4's speeds, as PX4 caps it.
        let v = match self.settings.auto_speeds {
            Some(_) => v.min(self.settings.envelope.max_xy_speed_m_s),
            None => v,
        };
        self.speed_override = Some(v);
        self.guide.set_max_speed(v);
        self.text(Severity::Info, format!("cruise speed {v:.2} m/s"));
        Reply::Accepted
    }

    fn set_geofence(&mut self, fence: Geofence) -> Reply {
        if let Err(e) = fence.validate() {
            return Reply::Denied(format!("geofence refused: {e}"));
        }
        self.geofence = fence;
        Reply::Accepted
    }

    fn set_rally(&mut self, points: Vec<[f64; 3]>) -> Reply {
        if points.iter().flatten().any(|c| !c.is_finite()) {
            return Reply::Denied("rally points refused: a coordinate is not a number".into());
        }
        self.rally = points;
        Reply::Accepted
    }

    /// Where a guided command's NaN position means "here": the hold target while holding
    /// (PX4 keeps the loiter setpoint), else the estimate.
    fn guided_base(&self) -> [f64; 3] {
        match (&self.guide, self.mode) {
            (Guide::Hold(h), FlightMode::Hold) => h.position(),
            _ => self.measured(),
        }
    }

    /// Refuses a guided target outside the geofence or too low, with the reason.
    fn check_guided_target(&self, what: &str, p: [f64; 3]) -> Result<(), String> {
        if p[2] < self.home[2] + MIN_GUIDED_ALTITUDE_M {
            return Err(format!(
                "{what} refused: {:.2} m above home is below the {MIN_GUIDED_ALTITUDE_M} m a guided target needs",
                p[2] - self.home[2]
            ));
        }
        let e = &self.settings.envelope;
        if e.outside(self.home, p, 0.0) {
            return Err(format!(
                "{what} refused: target {:.1} m from home, {:.1} m above it, is outside the geofence ({:.0} m / {:.0} m)",
                (p[0] - self.home[0]).hypot(p[1] - self.home[1]),
                p[2] - self.home[2],
                e.fence_horizontal_m,
                e.fence_vertical_m
            ));
        }
        Ok(())
    }

    /// DO_REPOSITION (and DO_CHANGE_ALTITUDE, an altitude-only reposition): fly to the point
    /// on the trajectory generator and hold there, in Hold (PX4's AUTO.LOITER). Without the
    /// change-mode flag it is taken only while in Hold, as PX4's navigator uses it only there.
    /// All of position, altitude and yaw NaN pauses where the vehicle is. A target outside the
    /// fence is refused (PX4: "Reposition is outside geofence"); the speed is capped by the
    /// envelope's horizontal limit.
    fn reposition(
        &mut self,
        xy: Option<[f64; 2]>,
        altitude: Option<f64>,
        yaw: Option<f64>,
        speed: Option<f64>,
        change_mode: bool,
    ) -> Reply {
        if !self.engaged {
            return Reply::Denied("reposition refused: not flying (take off first)".into());
        }
        if !change_mode && self.mode != FlightMode::Hold {
            return Reply::Denied(
                "reposition refused: not in Hold (set MAV_DO_REPOSITION_FLAGS_CHANGE_MODE to switch)"
                    .into(),
            );
        }
        let finite = |v: &[f64]| v.iter().all(|c| c.is_finite());
        if !xy.is_none_or(|p| finite(&p))
            || !altitude.is_none_or(f64::is_finite)
            || !yaw.is_none_or(f64::is_finite)
        {
            return Reply::Denied("reposition refused: a non-finite coordinate".into());
        }
        self.pause_mission();
        if xy.is_none() && altitude.is_none() && yaw.is_none() {
            self.mode = FlightMode::Hold;
            self.hold_here();
            self.text(Severity::Info, "paused: holding here");
            return Reply::Accepted;
        }
        let base = self.guided_base();
        let [x, y] = xy.unwrap_or([base[0], base[1]]);
        let target = [x, y, altitude.unwrap_or(base[2])];
        if let Err(why) = self.check_guided_target("reposition", target) {
            return Reply::Denied(why);
        }
        let cap = self.settings.envelope.max_xy_speed_m_s;
        let speed = speed
            .filter(|v| v.is_finite() && *v > 0.0)
            .map(|v| v.min(cap));
        let mut m = match Reposition::activate(target, &self.start()) {
            Ok(m) => m,
            Err(e) => return Reply::Denied(format!("reposition refused: {e}")),
        };
        if let Some(v) = speed {
            m.set_max_speed(v);
        }
        self.engage(Guide::Reposition(m));
        if let Some(y) = yaw {
            self.yaw_ref = y;
        }
        self.mode = FlightMode::Hold;
        self.text(
            Severity::Info,
            format!(
                "repositioning to ({:.1}, {:.1}) m at {:.1} m",
                target[0], target[1], target[2]
            ),
        );
        Reply::Accepted
    }

    /// DO_ORBIT (PX4's FlightTaskOrbit): radius NaN or speed NaN keep those of the orbit being
    /// flown (else 1 m, 1 m/s); the radius's sign gives the direction (positive clockwise), a
    /// negative speed reverses it; centre NaN is the current centre while orbiting, else where
    /// the vehicle is; altitude NaN the current one. The speed is lowered (and said) to what
    /// the envelope allows: the horizontal limit, and a centripetal acceleration under half
    /// the acceleration limit. The whole circle must lie inside the fence.
    fn start_orbit(&mut self, req: &OrbitRequest) -> Reply {
        if !self.engaged || self.on_ground() {
            return Reply::Denied("orbit refused: not flying (take off first)".into());
        }
        let prev = match &self.guide {
            Guide::Orbit(o) => Some(**o),
            _ => None,
        };
        let mut clockwise = prev.is_none_or(|o| o.speed >= 0.0);
        let mut radius = prev.map_or(DEFAULT_ORBIT_RADIUS_M, |o| o.radius);
        if let Some(r) = req.radius_m {
            clockwise = r > 0.0;
            radius = r.abs();
        }
        let v = req
            .speed_m_s
            .unwrap_or(prev.map_or(DEFAULT_ORBIT_SPEED_M_S, |o| o.speed.abs()));
        let values = [radius, v]
            .into_iter()
            .chain(req.centre_m.into_iter().flatten())
            .chain(req.altitude_m);
        if values.into_iter().any(|x| !x.is_finite()) {
            return Reply::Denied("orbit refused: a non-finite parameter".into());
        }
        if !(MIN_ORBIT_RADIUS_M..=MAX_ORBIT_RADIUS_M).contains(&radius) {
            return Reply::Denied(format!(
                "orbit refused: radius {radius} m is not in {MIN_ORBIT_RADIUS_M}..{MAX_ORBIT_RADIUS_M} m"
            ));
        }
        let e = self.settings.envelope;
        let mut speed = if clockwise { v } else { -v };
        let vmax = e
            .max_xy_speed_m_s
            .min((0.5 * e.max_accel_m_s2 * radius).sqrt());
        if speed.abs() > vmax {
            speed = vmax.copysign(speed);
            self.text(
                Severity::Warning,
                format!("orbit speed limited to {vmax:.2} m/s by the envelope"),
            );
        }
        let here = self.measured();
        let centre = req
            .centre_m
            .or(prev.map(|o| o.centre))
            .unwrap_or([here[0], here[1]]);
        let z = req.altitude_m.unwrap_or(here[2]);
        if let Err(why) = self.check_guided_target("orbit", [centre[0], centre[1], z]) {
            return Reply::Denied(why);
        }
        let reach = (centre[0] - self.home[0]).hypot(centre[1] - self.home[1]) + radius;
        if e.fence_horizontal_m > 0.0 && reach > e.fence_horizontal_m {
            return Reply::Denied(format!(
                "orbit refused: the circle reaches {reach:.1} m from home, beyond the {:.0} m geofence",
                e.fence_horizontal_m
            ));
        }
        let yaw = req
            .yaw
            .or(prev.map(|o| o.yaw))
            .unwrap_or(OrbitYaw::FaceCentre);
        let circle = OrbitCircle {
            centre,
            z,
            radius,
            speed,
            yaw,
            prev,
        };
        let orbit = match Orbit::activate(circle, &self.start()) {
            Ok(o) => o,
            Err(e) => return Reply::Denied(format!("orbit refused: {e}")),
        };
        self.pause_mission();
        self.guide = Guide::Orbit(Box::new(orbit));
        self.mode = FlightMode::Orbit;
        self.landed_at = None;
        self.text(
            Severity::Info,
            format!(
                "orbit: radius {radius:.1} m at {:.2} m/s {}",
                speed.abs(),
                if speed >= 0.0 {
                    "clockwise"
                } else {
                    "counter-clockwise"
                }
            ),
        );
        Reply::Accepted
    }

    /// DO_SET_HOME: the current position (param1 1) or the given point. Arming no longer moves
    /// it afterwards (PX4's manual home). In flight a home that would leave the vehicle
    /// outside the geofence (which is centred on home) is refused.
    fn set_home(&mut self, p: Option<[f64; 3]>) -> Reply {
        let p = p.unwrap_or_else(|| self.measured());
        if p.iter().any(|c| !c.is_finite()) {
            return Reply::Denied("set home refused: a non-finite coordinate".into());
        }
        if self.engaged && self.settings.envelope.outside(p, self.position, 0.0) {
            return Reply::Denied(
                "set home refused: the vehicle would be outside the geofence around the new home"
                    .into(),
            );
        }
        self.home = p;
        self.manual_home = true;
        self.events.push(Event::HomeChanged);
        self.text(
            Severity::Info,
            format!("home set to ({:.1}, {:.1}, {:.1}) m", p[0], p[1], p[2]),
        );
        Reply::Accepted
    }

    /// DO_PAUSE_CONTINUE: 0 holds where the vehicle is (a mission is paused), 1 continues a
    /// paused mission from its current item.
    fn pause_continue(&mut self, pause: bool) -> Reply {
        if pause {
            if !self.engaged {
                return Reply::Denied("pause refused: not flying".into());
            }
            let r = self.set_mode(FlightMode::Hold);
            self.text(Severity::Info, "paused: holding here");
            return r;
        }
        if self.mission_state != MissionState::Paused {
            return Reply::Denied(format!(
                "continue refused: no paused mission (mission {:?})",
                self.mission_state
            ));
        }
        self.start_mission(self.mission_seq)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::test_support::*;

    // DO_REPOSITION, DO_CHANGE_ALTITUDE, DO_ORBIT, DO_SET_HOME, DO_PAUSE_CONTINUE.

    fn reposition(xy: Option<[f64; 2]>, alt: Option<f64>, change_mode: bool) -> Command {
        Command::Reposition {
            xy_m: xy,
            altitude_m: alt,
            yaw_rad: None,
            speed_m_s: None,
            change_mode,
        }
    }

    #[test]
    fn reposition_flies_to_the_target_then_holds_there_in_hold() {
        let (mut s, mut pos) = hovering();
        let r = s.handle(
            Command::Reposition {
                xy_m: Some([3.0, -2.0]),
                altitude_m: Some(2.0),
                yaw_rad: Some(0.5),
                speed_m_s: None,
                change_mode: true,
            },
            &ctx(),
        );
        assert_eq!(r, Reply::Accepted);
        assert_eq!(s.mode(), FlightMode::Hold);
        fly(&mut s, 12.0, 60.0, &mut pos);
        assert!(near(pos, [3.0, -2.0, 2.0], 1e-3), "{pos:?}");
        let g = s.update(60.01, 0.01, pos, [0.0; 3]);
        assert_eq!(g.yaw_rad, 0.5);
        assert_eq!(s.mode(), FlightMode::Hold);
        fly(&mut s, 60.01, 70.0, &mut pos);
        assert!(near(pos, [3.0, -2.0, 2.0], 1e-3), "held: {pos:?}");
    }

    #[test]
    fn an_altitude_only_reposition_keeps_the_hold_position() {
        let (mut s, mut pos) = hovering();
        let start = pos;
        assert_eq!(
            s.handle(reposition(None, Some(2.5), false), &ctx()),
            Reply::Accepted
        );
        fly(&mut s, 12.0, 30.0, &mut pos);
        assert!(near(pos, [start[0], start[1], 2.5], 1e-3), "{pos:?}");
    }

    #[test]
    fn a_reposition_with_everything_nan_pauses_where_the_vehicle_is() {
        let (mut s, mut pos) = hovering();
        s.handle(reposition(Some([4.0, 0.0]), None, true), &ctx());
        fly(&mut s, 12.0, 15.0, &mut pos);
        let here = pos;
        assert_eq!(
            s.handle(reposition(None, None, true), &ctx()),
            Reply::Accepted
        );
        fly(&mut s, 15.0, 25.0, &mut pos);
        assert!(near(pos, here, 0.05), "{pos:?} vs {here:?}");
    }

    #[test]
    fn reposition_is_refused_outside_the_fence_on_the_ground_and_outside_hold_without_the_flag() {
        let mut ground = Supervisor::new(VehicleSettings::default());
        ground.update(0.0, 0.01, [0.0; 3], [0.0; 3]);
        let r = ground.handle(reposition(Some([1.0, 0.0]), Some(1.0), true), &ctx());
        assert!(
            matches!(r, Reply::Denied(ref w) if w.contains("not flying")),
            "{r:?}"
        );

        let (mut s, _) = hovering();
        let r = s.handle(reposition(Some([610.0, 0.0]), None, true), &ctx());
        assert!(
            matches!(r, Reply::Denied(ref w) if w.contains("geofence")),
            "{r:?}"
        );
        let r = s.handle(reposition(None, Some(125.0), true), &ctx());
        assert!(
            matches!(r, Reply::Denied(ref w) if w.contains("geofence")),
            "{r:?}"
        );
        let r = s.handle(reposition(None, Some(0.1), true), &ctx());
        assert!(
            matches!(r, Reply::Denied(ref w) if w.contains("below")),
            "{r:?}"
        );
        s.handle(Command::SetMode(FlightMode::Position), &ctx());
        let r = s.handle(reposition(Some([1.0, 0.0]), None, false), &ctx());
        assert!(
            matches!(r, Reply::Denied(ref w) if w.contains("not in Hold")),
            "{r:?}"
        );
        assert_eq!(s.mode(), FlightMode::Position);
    }

    #[test]
    fn orbit_is_refused_on_the_ground_beyond_the_fence_with_a_bad_radius_or_by_a_mode_change() {
        let mut ground = Supervisor::new(VehicleSettings::default());
        ground.update(0.0, 0.01, [0.0; 3], [0.0; 3]);
        let req = OrbitRequest {
            centre_m: None,
            altitude_m: None,
            radius_m: Some(2.0),
            speed_m_s: None,
            yaw: None,
        };
        let r = ground.handle(Command::Orbit(req), &ctx());
        assert!(
            matches!(r, Reply::Denied(ref w) if w.contains("not flying")),
            "{r:?}"
        );
        let (mut s, _) = hovering();
        let far = OrbitRequest {
            centre_m: Some([599.5, 0.0]),
            ..req
        };
        let r = s.handle(Command::Orbit(far), &ctx());
        assert!(
            matches!(r, Reply::Denied(ref w) if w.contains("geofence")),
            "{r:?}"
        );
        let small = OrbitRequest {
            radius_m: Some(0.5),
            ..req
        };
        let r = s.handle(Command::Orbit(small), &ctx());
        assert!(
            matches!(r, Reply::Denied(ref w) if w.contains("radius")),
            "{r:?}"
        );
        let r = s.handle(Command::SetMode(FlightMode::Orbit), &ctx());
        assert!(matches!(r, Reply::Denied(_)), "{r:?}");
        assert_eq!(s.mode(), FlightMode::Hold);
    }

    #[test]
    fn set_home_moves_home_says_so_and_arming_keeps_it() {
        let mut s = Supervisor::new(VehicleSettings::default());
        s.update(0.0, 0.01, [0.0; 3], [0.0; 3]);
        assert_eq!(
            s.handle(Command::SetHome(Some([1.0, 2.0, 0.0])), &ctx()),
            Reply::Accepted
        );
        assert!(s.drain_events().any(|e| e == Event::HomeChanged));
        assert_eq!(s.home(), [1.0, 2.0, 0.0]);
        s.handle(Command::Arm { force: false }, &ctx());
        assert_eq!(s.home(), [1.0, 2.0, 0.0], "a manual home survives arming");
        let (mut s, pos) = hovering();
        assert_eq!(s.handle(Command::SetHome(None), &ctx()), Reply::Accepted);
        assert_eq!(s.home(), pos);
        let r = s.handle(Command::SetHome(Some([700.0, 0.0, 0.0])), &ctx());
        assert!(
            matches!(r, Reply::Denied(ref w) if w.contains("geofence")),
            "{r:?}"
        );
        let r = s.handle(Command::SetHome(Some([f64::NAN, 0.0, 0.0])), &ctx());
        assert!(matches!(r, Reply::Denied(_)), "{r:?}");
        assert_eq!(s.home(), pos);
    }

    #[test]
    fn pause_holds_the_mission_and_continue_resumes_it_to_the_end() {
        let mut s = Supervisor::new(VehicleSettings::default());
        let mut pos = [0.0; 3];
        s.update(0.0, 0.01, pos, [0.0; 3]);
        s.handle(
            Command::SetMission(vec![wp([3.0, 0.0, 1.0]), wp([3.0, 3.0, 1.0])]),
            &ctx(),
        );
        s.handle(Command::Arm { force: false }, &ctx());
        s.handle(Command::SetMode(FlightMode::Mission), &ctx());
        let r = s.handle(Command::PauseContinue { pause: false }, &ctx());
        assert!(
            matches!(r, Reply::Denied(ref w) if w.contains("no paused mission")),
            "{r:?}"
        );
        fly(&mut s, 0.0, 12.0, &mut pos);
        assert_eq!(s.mission_state(), MissionState::Active);
        assert_eq!(
            s.handle(Command::PauseContinue { pause: true }, &ctx()),
            Reply::Accepted
        );
        assert_eq!(
            (s.mode(), s.mission_state()),
            (FlightMode::Hold, MissionState::Paused)
        );
        let here = pos;
        fly(&mut s, 12.0, 20.0, &mut pos);
        assert!(near(pos, here, 0.05), "paused: {pos:?} vs {here:?}");
        assert_eq!(
            s.handle(Command::PauseContinue { pause: false }, &ctx()),
            Reply::Accepted
        );
        assert_eq!(
            (s.mode(), s.mission_state()),
            (FlightMode::Mission, MissionState::Active)
        );
        fly(&mut s, 20.0, 80.0, &mut pos);
        assert_eq!(s.mission_state(), MissionState::Complete);
        assert!(near(pos, [3.0, 3.0, 1.0], 1e-3), "{pos:?}");
    }
}
