//! The PX4 commands a ground station flies and services the vehicle with: DO_REPOSITION,
//! DO_CHANGE_ALTITUDE, DO_ORBIT, DO_SET_HOME, DO_PAUSE_CONTINUE, DO_MOTOR_TEST and
//! PREFLIGHT_REBOOT_SHUTDOWN. Each parameter is checked here (finite, in range) before the
//! loop sees it; what the vehicle can do (armed, flying, the geofence) is the loop's answer.

use super::*;
use crate::runtime::{OrbitRequest, OrbitYaw};

/// MAV_DO_REPOSITION_FLAGS_CHANGE_MODE.
const REPOSITION_CHANGE_MODE: u32 = 1;
/// Both x and y of a COMMAND_INT at INT32_MAX: "not set" (PX4 reads them as NaN).
const INT_UNSET: i32 = i32::MAX;
/// A float NaN's bits cast to an integer: PX4 refuses such x/y as a client bug.
const INT_NAN: i32 = 0x7ff8_0000;

/// A position from params 5-7, in the earth frame: horizontal and altitude each `None` where
/// not set (NaN, or INT32_MAX x and y).
type Point = (Option<[f64; 2]>, Option<f64>);

impl Bridge {
    /// Latitude and longitude (params 5, 6: degrees, or 1e7 integers in a COMMAND_INT) and
    /// the altitude (param 7, AMSL). As PX4, the COMMAND_INT frame is not read: the altitude
    /// is AMSL whatever it says (MAVSDK's do_orbit sends frame 3 with an AMSL altitude).
    fn command_point(&self, c: &Cmd) -> Result<Point, String> {
        let (lat, lon) = match c.int {
            Some((_, x, y)) if x == INT_UNSET && y == INT_UNSET => (f64::NAN, f64::NAN),
            Some((_, x, y)) if x == INT_NAN && y == INT_NAN => {
                return Err("x/y hold a NaN sent as an integer (use INT32_MAX for not set)".into())
            }
            Some((_, x, y)) => (f64::from(x) / 1e7, f64::from(y) / 1e7),
            None => (f64::from(c.p[4]), f64::from(c.p[5])),
        };
        let origin = self.cfg.origin;
        let xy = if lat.is_finite() && lon.is_finite() {
            if lat.abs() > 90.0 || lon.abs() > 180.0 {
                return Err(format!("latitude {lat} / longitude {lon} out of range"));
            }
            let p = origin.to_local(lat, lon, origin.alt_m);
            Some([p[0], p[1]])
        } else {
            None
        };
        let alt = c.p[6];
        let z = alt.is_finite().then(|| f64::from(alt) - origin.alt_m);
        if z.is_some_and(|z| z.abs() > 10_000.0) {
            return Err(format!("altitude {alt} m AMSL is not near the origin's"));
        }
        Ok((xy, z))
    }

    /// DO_REPOSITION: param1 ground speed (<= 0 or NaN: the cruise speed), param2 flags
    /// (CHANGE_MODE: switch to Hold), param4 yaw in radians as PX4's navigator reads it (the
    /// common.xml text says degrees; MAVSDK and PX4 use radians), params 5-7 the target.
    pub(super) fn on_reposition(&mut self, c: &Cmd) {
        let p = c.p;
        let (xy, altitude) = match self.command_point(c) {
            Ok(v) => v,
            Err(e) => {
                return self.refuse_command(
                    c,
                    MavResult::MAV_RESULT_DENIED,
                    &format!("reposition refused: {e}"),
                )
            }
        };
        let flags = if p[1].is_finite() && p[1] >= 0.0 {
            p[1] as u32
        } else {
            0
        };
        let cmd = Command::Reposition {
            xy_m: xy,
            altitude_m: altitude,
            yaw_rad: p[3]
                .is_finite()
                .then(|| frames::yaw_from_ned(f64::from(p[3]))),
            speed_m_s: (p[0].is_finite() && p[0] > 0.0).then(|| f64::from(p[0])),
            change_mode: flags & REPOSITION_CHANGE_MODE != 0,
        };
        self.request(cmd, Then::command_ack(c));
    }

    /// DO_CHANGE_ALTITUDE: param1 altitude, param2 its frame. PX4 reads only AMSL; the
    /// relative frames are honoured here (above home), others refused. Taken in Hold only,
    /// where PX4's navigator uses it.
    pub(super) fn on_change_altitude(&mut self, c: &Cmd) {
        let (alt, frame) = (c.p[0], c.p[1]);
        if !alt.is_finite() {
            return self.refuse_command(
                c,
                MavResult::MAV_RESULT_DENIED,
                "change altitude refused: param1 (altitude) is not set",
            );
        }
        let frame = if frame.is_finite() { frame as i32 } else { 0 };
        let z = match frame {
            0 | 5 => f64::from(alt) - self.cfg.origin.alt_m,
            3 | 6 => self.telemetry.borrow().home_m[2] + f64::from(alt),
            _ => {
                return self.refuse_command(
                    c,
                    MavResult::MAV_RESULT_UNSUPPORTED,
                    &format!(
                        "change altitude refused: frame {frame} (0/5 AMSL, 3/6 above home only)"
                    ),
                )
            }
        };
        let cmd = Command::Reposition {
            xy_m: None,
            altitude_m: Some(z),
            yaw_rad: None,
            speed_m_s: None,
            change_mode: false,
        };
        self.request(cmd, Then::command_ack(c));
    }

    /// DO_ORBIT: param1 radius (sign: direction, positive clockwise), param2 speed, param3 yaw
    /// behaviour (ORBIT_YAW_BEHAVIOUR), params 5-7 the centre; NaN keeps or defaults each
    /// (see the supervisor), as MAVLink's DO_ORBIT says ("NaN: use vehicle default radius, or
    /// current radius if already orbiting", the same for the velocity). An infinite radius or
    /// speed is no such request: DENIED (an invalid parameter) with a STATUSTEXT, where before
    /// it fell to the default as NaN does. param4, the number of orbits, is not read: the
    /// vehicle circles until another command, as PX4's multicopter orbit does.
    pub(super) fn on_orbit(&mut self, c: &Cmd) {
        let p = c.p;
        for (value, what) in [(p[0], "radius"), (p[1], "speed")] {
            if value.is_infinite() {
                return self.refuse_command(
                    c,
                    MavResult::MAV_RESULT_DENIED,
                    &format!(
                        "orbit refused: {what} {value} (a finite number, or NaN for the default)"
                    ),
                );
            }
        }
        let yaw = if p[2].is_finite() {
            match p[2].round() as i32 {
                0 => Some(OrbitYaw::FaceCentre),
                1 | 2 | 4 => Some(OrbitYaw::Hold),
                3 => Some(OrbitYaw::Tangent),
                other => {
                    return self.refuse_command(
                        c,
                        MavResult::MAV_RESULT_DENIED,
                        &format!("orbit refused: yaw behaviour {other} unknown (0..4)"),
                    )
                }
            }
        } else {
            None
        };
        let (centre, altitude) = match self.command_point(c) {
            Ok(v) => v,
            Err(e) => {
                return self.refuse_command(
                    c,
                    MavResult::MAV_RESULT_DENIED,
                    &format!("orbit refused: {e}"),
                )
            }
        };
        let req = OrbitRequest {
            centre_m: centre,
            altitude_m: altitude,
            radius_m: p[0].is_finite().then(|| f64::from(p[0])),
            speed_m_s: p[1].is_finite().then(|| f64::from(p[1])),
            yaw,
        };
        self.request(Command::Orbit(req), Then::command_ack(c));
    }

    /// DO_SET_HOME: param1 1 the current position (PX4: > 0.5), else params 5-7, all needed.
    /// HOME_POSITION follows once the loop has moved home (its `HomeChanged` event).
    pub(super) fn on_set_home(&mut self, c: &Cmd) {
        if c.p[0] > 0.5 {
            return self.request(Command::SetHome(None), Then::command_ack(c));
        }
        match self.command_point(c) {
            Ok((Some([x, y]), Some(z))) => {
                self.request(Command::SetHome(Some([x, y, z])), Then::command_ack(c))
            }
            Ok(_) => self.refuse_command(
                c,
                MavResult::MAV_RESULT_DENIED,
                "set home refused: latitude, longitude and altitude are all needed (or param1 1 for here)",
            ),
            Err(e) => self.refuse_command(
                c,
                MavResult::MAV_RESULT_DENIED,
                &format!("set home refused: {e}"),
            ),
        }
    }

    /// DO_PAUSE_CONTINUE: param1 0 pauses (hold), 1 continues the mission.
    pub(super) fn on_pause_continue(&mut self, c: &Cmd) {
        let v = c.p[0];
        let pause = if v == 0.0 {
            true
        } else if v == 1.0 {
            false
        } else {
            {
                return self.refuse_command(
                    c,
                    MavResult::MAV_RESULT_DENIED,
                    &format!(
                        "pause/continue refused: param1 {v} is neither 0 (pause) nor 1 (continue)"
                    ),
                );
            }
        };
        self.request(Command::PauseContinue { pause }, Then::command_ack(c));
    }

    /// DO_MOTOR_TEST, PX4's rules: param1 motor 1..8, param2 throttle type (percent, 0, only),
    /// param3 throttle 0..100 % of full speed (0 stops the test), param4 timeout s (0: 3 s,
    /// at most 3 s), param5 motor count (one). Disarmed only: the loop checks.
    pub(super) fn on_motor_test(&mut self, c: &Cmd) {
        let p = c.p;
        let deny = |s: &mut Self, r: MavResult, why: String| {
            s.refuse_command(c, r, &format!("motor test refused: {why}"))
        };
        if !(p[0].is_finite() && (0.5..8.5).contains(&p[0])) {
            return deny(
                self,
                MavResult::MAV_RESULT_DENIED,
                format!("motor {} is not 1..8", p[0]),
            );
        }
        if !p[1].is_finite() || p[1].round() != 0.0 {
            return deny(
                self,
                MavResult::MAV_RESULT_UNSUPPORTED,
                format!("throttle type {} (only 0, percent)", p[1]),
            );
        }
        if !(p[2].is_finite() && (0.0..=100.0).contains(&p[2])) {
            return deny(
                self,
                MavResult::MAV_RESULT_DENIED,
                format!("throttle {} % is not 0..100", p[2]),
            );
        }
        if !(p[3].is_finite() && p[3] >= 0.0) {
            return deny(
                self,
                MavResult::MAV_RESULT_DENIED,
                format!("timeout {} s", p[3]),
            );
        }
        if p[4].is_finite() && p[4].round() > 1.0 {
            return deny(
                self,
                MavResult::MAV_RESULT_UNSUPPORTED,
                format!("motor count {} (one motor at a time)", p[4]),
            );
        }
        let timeout = if p[3] == 0.0 {
            crate::runtime::vehicle::MOTOR_TEST_MAX_S
        } else {
            f64::from(p[3])
        };
        let cmd = Command::MotorTest {
            motor: p[0].round() as usize,
            speed_rad_s: f64::from(p[2]) / 100.0 * self.cfg.max_speed_rad_s,
            duration_s: timeout,
        };
        self.request(cmd, Then::command_ack(c));
    }

    /// PREFLIGHT_REBOOT_SHUTDOWN, param1 (the autopilot): 0 nothing, 1 reboot, 2 shutdown,
    /// 3 bootloader (there is none). A reboot needs a controller built from the parameters
    /// in force: the vehicle builds it off its loop, and refuses while armed.
    pub(super) fn on_reboot_shutdown(&mut self, c: &Cmd) {
        let what = if c.p[0].is_finite() {
            c.p[0].round() as i32
        } else {
            -1
        };
        match what {
            0 => self.ack(c.command, MavResult::MAV_RESULT_ACCEPTED, c.from),
            1 => self.request(self.rebuild(Rebuild::Reboot), Then::command_ack(c)),
            2 => self.request(Command::Shutdown, Then::command_ack(c)),
            3 => self.refuse_command(
                c,
                MavResult::MAV_RESULT_UNSUPPORTED,
                "reboot to bootloader refused: this vehicle has no bootloader",
            ),
            _ => self.refuse_command(
                c,
                MavResult::MAV_RESULT_DENIED,
                &format!(
                    "reboot/shutdown refused: param1 {} (0 none, 1 reboot, 2 shutdown)",
                    c.p[0]
                ),
            ),
        }
    }
}
