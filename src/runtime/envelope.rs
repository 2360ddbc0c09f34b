//! The envelope: the speed limits every external setpoint is clamped to and the cylinder
//! geofence around home (radius and ceiling). Pure; the plan geofence of zones is
//! [`super::geofence`], which the commander checks beside this one.

/// Speed limits and geofence (PX4's parameter names in brackets; PX4's defaults are for
/// large outdoor vehicles, ours for a 1.6 kg octorotor flown in a lab or a field, and PX4
/// leaves the fence off by default where we keep one on: sized so that the published MAVSDK
/// examples' plans and a survey 500 m out and 120 m up fly, and a runaway setpoint still stops
/// at the usual legal ceiling and within visual range).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    /// Horizontal speed, m/s \[MPC_XY_VEL_MAX\]. Default 8 (PX4 12): see docs/sitl-mavlink.md,
    /// *Speeds*, for what a failure at this speed leaves.
    pub max_xy_speed_m_s: f64,
    /// Climb rate, m/s \[MPC_Z_VEL_MAX_UP\]. Default 3 (PX4's).
    pub max_up_speed_m_s: f64,
    /// Sink rate, m/s \[MPC_Z_VEL_MAX_DN\]. Default 1.5 (PX4's); landings descend at
    /// MPC_LAND_SPEED, 0.7, under the 1 m/s at which the simulator calls a touchdown a crash.
    pub max_down_speed_m_s: f64,
    /// Acceleration of the reference, every axis, m/s^2 [MPC_ACC_HOR; PX4 has separate
    /// vertical limits]. Default 1 (PX4 3): a speed step the position loop can track without
    /// overshooting the speed limit.
    pub max_accel_m_s2: f64,
    /// Largest horizontal distance from home, m; 0: no limit \[GF_MAX_HOR_DIST\]. Default
    /// 600: a survey 500 m from home with 100 m to spare (ArduCopter's FENCE_RADIUS is 300).
    pub fence_horizontal_m: f64,
    /// Largest altitude above home, m; 0: no limit \[GF_MAX_VER_DIST\]. Default 120: the usual
    /// legal ceiling (EU open category 120 m, FAA 400 ft); a mission item at 120 m is taken
    /// (only one above is refused) and a breach is more than 1 m over.
    pub fence_vertical_m: f64,
    /// What a breach does \[GF_ACTION\]: 0 nothing, 1 warning, 2 hold, 3 return to launch,
    /// 5 land (PX4's numbering; PX4's 4, flight termination, is not offered). Default 2.
    pub fence_action: u8,
}

impl Default for Envelope {
    fn default() -> Self {
        Self {
            max_xy_speed_m_s: 8.0,
            max_up_speed_m_s: 3.0,
            max_down_speed_m_s: 1.5,
            max_accel_m_s2: 1.0,
            fence_horizontal_m: 600.0,
            fence_vertical_m: 120.0,
            fence_action: 2,
        }
    }
}

impl Envelope {
    /// Refuses limits that would not bound anything, and PX4's flight termination (4), which
    /// a flight stack that keeps flying through failures does not offer.
    pub fn validate(&self) -> Result<(), String> {
        let speeds = [
            ("xy speed", self.max_xy_speed_m_s),
            ("climb rate", self.max_up_speed_m_s),
            ("sink rate", self.max_down_speed_m_s),
            ("acceleration", self.max_accel_m_s2),
        ];
        for (what, v) in speeds {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{what} limit {v} m/s must be positive"));
            }
        }
        for (what, v) in [
            ("horizontal", self.fence_horizontal_m),
            ("vertical", self.fence_vertical_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{what} fence {v} m must be 0 (none) or positive"));
            }
        }
        if !matches!(self.fence_action, 0 | 1 | 2 | 3 | 5) {
            return Err(format!(
                "geofence action {} is not offered (0 none, 1 warning, 2 hold, 3 return, 5 land)",
                self.fence_action
            ));
        }
        Ok(())
    }

    /// `p` moved into the fence around `home` (and above the ground).
    pub fn fence_clamp(&self, home: [f64; 3], p: [f64; 3]) -> [f64; 3] {
        let mut q = p;
        if self.fence_horizontal_m > 0.0 {
            let (dx, dy) = (p[0] - home[0], p[1] - home[1]);
            let d = dx.hypot(dy);
            if d > self.fence_horizontal_m {
                let k = self.fence_horizontal_m / d;
                q[0] = home[0] + dx * k;
                q[1] = home[1] + dy * k;
            }
        }
        q[2] = q[2].max(0.0);
        if self.fence_vertical_m > 0.0 {
            q[2] = q[2].min(home[2] + self.fence_vertical_m);
        }
        q
    }

    /// Whether `p` is outside the fence around `home`, with `margin` of slack, m.
    pub fn outside(&self, home: [f64; 3], p: [f64; 3], margin: f64) -> bool {
        let horizontal = self.fence_horizontal_m > 0.0
            && (p[0] - home[0]).hypot(p[1] - home[1]) > self.fence_horizontal_m + margin;
        let vertical =
            self.fence_vertical_m > 0.0 && p[2] - home[2] > self.fence_vertical_m + margin;
        horizontal || vertical
    }

    /// A velocity clamped to the speed limits (horizontal magnitude, climb and sink).
    pub fn speed_clamp(&self, v: [f64; 3]) -> [f64; 3] {
        let h = v[0].hypot(v[1]);
        let k = if h > self.max_xy_speed_m_s {
            self.max_xy_speed_m_s / h
        } else {
            1.0
        };
        // z is up in the estimate.
        let vz = v[2].clamp(-self.max_down_speed_m_s, self.max_up_speed_m_s);
        [v[0] * k, v[1] * k, vz]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_fence_takes_the_examples_plans_and_a_survey_and_refuses_beyond_the_ceiling() {
        use crate::bridge::mission::within_envelope;
        use octoftc_mission::MissionItem;
        let e = Envelope::default();
        let wp = |n: f64, east: f64, up: f64| MissionItem::Waypoint {
            position_m: [n, east, up],
            hold_s: 0.0,
            acceptance_radius_m: 1.0,
            yaw_rad: None,
        };
        // MAVSDK-Python's goto (191 m, 20 m up), mission (25 m up), mission_import (50 m up),
        // do_orbit (54 m), the 4.x mission (56 m); a survey 500 m out at the 120 m ceiling.
        for (n, east, up) in [
            (191.0, 0.0, 20.0),
            (10.0, 10.0, 25.0),
            (30.0, 0.0, 50.0),
            (0.0, 54.0, 10.0),
            (40.0, 39.0, 10.0),
            (400.0, 300.0, 120.0),
        ] {
            assert!(
                within_envelope(0, wp(n, east, up), &e).is_ok(),
                "{n} {east} {up}"
            );
        }
        let (_, why) = within_envelope(3, wp(0.0, 0.0, 125.0), &e).unwrap_err();
        assert_eq!(
            why,
            "item 3: outside geofence, 125 m up > GF_MAX_VER_DIST 120"
        );
        let (_, why) = within_envelope(4, wp(601.0, 0.0, 10.0), &e).unwrap_err();
        assert_eq!(why, "item 4: outside geofence, 601 m > GF_MAX_HOR_DIST 600");
        // The fence stays on: a runaway is clamped to it.
        assert_eq!(
            e.fence_clamp([0.0; 3], [1e30, 0.0, 1e4]),
            [600.0, 0.0, 120.0]
        );
    }

    #[test]
    fn a_geofence_action_of_flight_termination_is_refused() {
        let mut e = Envelope {
            fence_action: 4,
            ..Envelope::default()
        };
        assert!(e.validate().unwrap_err().contains("not offered"));
        e.fence_action = 3;
        assert!(e.validate().is_ok());
        e.max_xy_speed_m_s = f64::NAN;
        assert!(e.validate().is_err());
    }
}
