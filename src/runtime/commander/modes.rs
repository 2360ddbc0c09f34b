//! The mode state machine: entering each flight mode (activating its navigator mode from
//! where the vehicle is), and what follows when a mode's plan ends. Missions follow PX4
//! where clients depend on it: armed on the ground and switched to mission, the vehicle takes
//! off by itself; a RETURN_TO_LAUNCH item ends the mission (state complete) and switches to
//! return-to-launch; a mission that ends elsewhere holds at its last position. Return to
//! launch goes to the closest of home and the rally points (PX4's RTL_TYPE 0), at the
//! altitude and with the descent PX4's rules give (`navigator::return_altitude`).

use crate::runtime::navigator::mission::MissionRequest;
use crate::runtime::navigator::plan::RtlRequest;
use crate::runtime::navigator::return_altitude::{descend_to, return_altitude};
use crate::runtime::navigator::{
    Attitude, Descend, GuidanceMode, Guide, Land, Mission, Offboard, Rtl, Takeoff,
};
use crate::runtime::supervisor::Supervisor;
use crate::runtime::{Event, FlightMode, MissionState, Reply, Severity};
use octoftc_mission::MissionItem;

impl Supervisor {
    pub(crate) fn set_mode(&mut self, mode: FlightMode) -> Reply {
        match mode {
            FlightMode::Hold | FlightMode::Position | FlightMode::Altitude => {
                if self.mode == FlightMode::Mission && self.mission_state == MissionState::Active {
                    self.mission_state = MissionState::Paused;
                }
                self.mode = mode;
                if self.engaged {
                    self.hold_here();
                }
                Reply::Accepted
            }
            FlightMode::Takeoff => self.start_takeoff(self.settings.takeoff_altitude_m),
            FlightMode::Land => self.start_land(),
            FlightMode::Descend => self.start_descend(),
            FlightMode::ReturnToLaunch => self.start_rtl(),
            FlightMode::Mission => {
                let seq = if self.mission_state == MissionState::Complete {
                    0
                } else {
                    self.mission_seq
                };
                self.start_mission(seq)
            }
            FlightMode::Orbit => Reply::Denied(
                "orbit refused: it is entered with MAV_CMD_DO_ORBIT (radius, speed, centre)".into(),
            ),
            FlightMode::Offboard => self.start_offboard(),
        }
    }

    /// Hold where the vehicle is (the estimate, never a commanded reference: an offboard
    /// client's runaway setpoint must not be where Hold, RTL or Land start from).
    pub(crate) fn hold_here(&mut self) {
        self.guide = Guide::hold(self.measured());
    }

    pub(crate) fn pause_mission(&mut self) {
        if self.mission_state == MissionState::Active {
            self.mission_state = MissionState::Paused;
        }
    }

    /// A plan mode became the active one: the motors run under it.
    pub(crate) fn engage(&mut self, guide: Guide) {
        self.guide = guide;
        self.engaged = true;
        self.landed_at = None;
    }

    pub(crate) fn start_takeoff(&mut self, altitude_m: f64) -> Reply {
        if !self.armed {
            return Reply::Denied("takeoff refused: not armed".into());
        }
        if !self.took_off {
            // Armed, then motors switched off by failure injection on the ground.
            if let Some(why) = &self.injected_unflyable {
                return Reply::Denied(format!("takeoff refused: {why}"));
            }
        }
        let z = self.home[2] + altitude_m;
        match Takeoff::activate(z, &self.start()) {
            Ok(m) => {
                self.engage(Guide::Takeoff(m));
                self.mode = FlightMode::Takeoff;
                self.text(Severity::Info, format!("takeoff to {altitude_m:.2} m"));
                Reply::Accepted
            }
            Err(e) => Reply::Denied(format!("takeoff refused: {e}")),
        }
    }

    pub(crate) fn start_land(&mut self) -> Reply {
        self.mode = FlightMode::Land;
        if !self.engaged {
            return Reply::Accepted;
        }
        match Land::activate((), &self.start()) {
            Ok(m) => {
                self.engage(Guide::Land(m));
                self.text(Severity::Info, "landing");
                Reply::Accepted
            }
            Err(e) => Reply::Denied(format!("land refused: {e}")),
        }
    }

    /// The emergency descent, from the estimated altitude (the vehicle may already be sinking).
    pub(crate) fn start_descend(&mut self) -> Reply {
        self.start_descend_at(self.settings.descend_speed_m_s)
    }

    /// The emergency descent at `rate`, m/s.
    pub(crate) fn start_descend_at(&mut self, rate: f64) -> Reply {
        if !self.engaged {
            return Reply::Denied("descend refused: not flying".into());
        }
        self.mode = FlightMode::Descend;
        if self.mission_state == MissionState::Active {
            self.mission_state = MissionState::Paused;
        }
        match Descend::activate(rate, &self.start()) {
            Ok(m) => self.guide = Guide::Descend(m),
            Err(e) => return Reply::Denied(format!("descend refused: {e}")),
        }
        self.landed_at = None;
        Reply::Accepted
    }

    pub(crate) fn start_rtl(&mut self) -> Reply {
        if !self.engaged {
            return Reply::Denied("return to launch refused: not flying".into());
        }
        let p = self.measured();
        let (destination, said) = self.rtl_destination(p);
        let rtl = &self.settings.rtl;
        let distance = (destination[0] - p[0]).hypot(destination[1] - p[1]);
        let ground = self.home[2];
        let z = return_altitude(rtl, p[2], distance, ground, self.settings.rtl_altitude_m);
        let request = RtlRequest {
            destination,
            altitude_m: z,
            descend_to_m: descend_to(rtl, z, ground),
        };
        match Rtl::activate(request, &self.start()) {
            Ok(m) => {
                self.engage(Guide::Rtl(m));
                self.mode = FlightMode::ReturnToLaunch;
                self.text(
                    Severity::Info,
                    format!("{said} at {:.0} m above home", z - ground),
                );
                Reply::Accepted
            }
            Err(e) => Reply::Denied(format!("return to launch refused: {e}")),
        }
    }

    /// Where a return goes from `p`: the closest (horizontally) of home and the rally points,
    /// as PX4's RTL_TYPE 0; with what to say.
    fn rtl_destination(&self, p: [f64; 3]) -> ([f64; 3], String) {
        let d = |q: &[f64; 3]| (q[0] - p[0]).hypot(q[1] - p[1]);
        let home = d(&self.home);
        let closest = self
            .rally
            .iter()
            .enumerate()
            .min_by(|a, b| d(a.1).total_cmp(&d(b.1)));
        match closest {
            Some((k, r)) if d(r) < home => (*r, format!("returning to rally point {k}")),
            _ => (self.home, "returning to launch".to_string()),
        }
    }

    /// Flies the mission from `seq` (armed) or waits for arming (disarmed).
    pub(crate) fn start_mission(&mut self, seq: usize) -> Reply {
        if self.mission.is_empty() {
            return Reply::Denied("mission refused: no mission uploaded".into());
        }
        if seq >= self.mission.len() {
            return Reply::Denied(format!(
                "mission refused: item {seq} does not exist ({} items)",
                self.mission.len()
            ));
        }
        if self.mission_state == MissionState::Complete {
            // A mission flown again from its end loops again (PX4 resets its jump counts).
            self.jump_counts = vec![0; self.mission.len()];
        }
        self.mode = FlightMode::Mission;
        self.mission_seq = seq;
        self.events.push(Event::CurrentItem(seq));
        if !self.armed {
            self.mission_state = MissionState::NotStarted;
            return Reply::Accepted;
        }
        match self.follow_mission(seq) {
            Ok(()) => {
                self.mission_state = MissionState::Active;
                self.text(Severity::Info, format!("mission started at item {seq}"));
                Reply::Accepted
            }
            Err(e) => Reply::Denied(format!("mission refused: {e}")),
        }
    }

    /// Flies the mission from item `seq`, with an automatic takeoff first when on the ground
    /// and the item is not a takeoff; it stops at a RETURN_TO_LAUNCH item, which
    /// [`on_finished`](Self::on_finished) flies as a return.
    fn follow_mission(&mut self, seq: usize) -> Result<(), String> {
        if self.jump_counts.len() != self.mission.len() {
            self.jump_counts = vec![0; self.mission.len()];
        }
        // In guided flight at PX4's speeds a mission's DO_CHANGE_SPEED is capped by
        // MPC_XY_VEL_MAX, as PX4 caps it (the paper's scenarios fly theirs as given).
        let cap = self
            .settings
            .auto_speeds
            .map_or(f64::INFINITY, |_| self.settings.envelope.max_xy_speed_m_s);
        let items = self
            .mission
            .iter()
            .map(|item| match *item {
                MissionItem::ChangeSpeed { speed_m_s } => MissionItem::ChangeSpeed {
                    speed_m_s: speed_m_s.min(cap),
                },
                other => other,
            })
            .collect();
        let request = MissionRequest {
            items,
            seq,
            from_ground: !self.engaged,
            takeoff_altitude_m: self.home[2] + self.settings.takeoff_altitude_m,
            jump_counts: self.jump_counts.clone(),
        };
        let m = Mission::activate(request, &self.start())?;
        self.engage(Guide::Mission(m));
        Ok(())
    }

    /// The active mode flew its plan to the end (`end_seq`: the mission seq where it ended).
    pub(crate) fn on_finished(&mut self, end_seq: usize) {
        match &self.guide {
            Guide::Takeoff(_) | Guide::Reposition(_) => {
                // The climb's own end point (not an external setpoint): holding it avoids
                // a step of the estimate's noise at the end of every takeoff.
                self.mode = FlightMode::Hold;
                let end = self.guide.reference().position;
                self.guide = Guide::hold(end);
            }
            Guide::Mission(_) if self.mission_state == MissionState::Active => {
                self.mission_state = MissionState::Complete;
                let rtl_next =
                    matches!(self.mission.get(end_seq), Some(MissionItem::ReturnToLaunch));
                if rtl_next && self.engaged {
                    self.mission_seq = end_seq;
                    self.events.push(Event::CurrentItem(end_seq));
                    self.text(Severity::Info, "mission complete, returning to launch");
                    let _ = self.start_rtl();
                } else {
                    self.text(Severity::Info, "mission complete");
                }
            }
            _ => {}
        }
    }

    /// The newest offboard setpoint of either kind if it is within COM_OF_LOSS_T: `Some(true)`
    /// for an attitude target. The newer kind is the one flown, as PX4 follows the newest
    /// offboard control mode.
    pub(crate) fn fresh_offboard(&self) -> Option<bool> {
        let timeout = self.settings.offboard_timeout_s;
        let now = self.link_now();
        let fresh = |at: f64| now - at <= timeout;
        match (self.setpoint, self.attitude_target) {
            (Some((_, p)), Some((_, a))) if fresh(p.max(a)) => Some(a > p),
            (Some((_, p)), None) if fresh(p) => Some(false),
            (None, Some((_, a))) if fresh(a) => Some(true),
            _ => None,
        }
    }

    fn start_offboard(&mut self) -> Reply {
        let Some(attitude) = self.fresh_offboard() else {
            return Reply::Denied(
                "offboard refused: no recent setpoint (stream SET_POSITION_TARGET_* or SET_ATTITUDE_TARGET first)"
                    .into(),
            );
        };
        if !self.armed {
            return Reply::Denied("offboard refused: not armed".into());
        }
        self.offboard_guide(attitude);
        self.clamp_said = false;
        self.mode = FlightMode::Offboard;
        self.engaged = true;
        self.landed_at = None;
        Reply::Accepted
    }

    /// The offboard mode of the kind asked, starting where the vehicle is.
    fn offboard_guide(&mut self, attitude: bool) {
        let start = self.start();
        self.guide = match (attitude, self.attitude_target) {
            (true, Some((target, _))) => {
                Guide::Attitude(Attitude::activate(target, &start).expect("infallible"))
            }
            _ => Guide::Offboard(Offboard::activate((), &start).expect("infallible")),
        };
    }

    /// In offboard, the kind of setpoint flown follows the newest one (the loss is a
    /// failsafe, taken before).
    pub(crate) fn follow_newest_offboard(&mut self) {
        let Some(attitude_now) = self.guide.offboard_kind() else {
            return;
        };
        if let Some(attitude) = self.fresh_offboard() {
            if attitude != attitude_now {
                self.offboard_guide(attitude);
            }
        }
    }

    /// An offboard setpoint was clamped: said once per offboard flight.
    pub(crate) fn say_clamped(&mut self) {
        if self.clamp_said {
            return;
        }
        self.clamp_said = true;
        let e = self.settings.envelope;
        self.events.push(Event::Text(
            Severity::Warning,
            format!(
                "offboard setpoint outside the envelope: clamped (xy {:.1} m/s, up {:.1} / down {:.1} m/s, fence {:.0} m / {:.0} m)",
                e.max_xy_speed_m_s,
                e.max_up_speed_m_s,
                e.max_down_speed_m_s,
                e.fence_horizontal_m,
                e.fence_vertical_m
            ),
        ));
    }
}
