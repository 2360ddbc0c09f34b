//! How high a return to launch flies and where it descends, as PX4's multicopter return
//! (RTL_TYPE 0) decides it: climb to `RTL_RETURN_ALT` above the destination unless already
//! higher (then return at the current altitude); near the destination (within `RTL_MIN_DIST`)
//! climb only into the cone of half-angle `RTL_CONE_ANG` around it; over the destination,
//! descend to `RTL_DESCEND_ALT` and land. Pure.

use octoftc_mission::DEFAULT_ACCEPTANCE_RADIUS_M;

/// The return's parameters (PX4's names in brackets).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RtlSettings {
    /// Over the destination, descend to this altitude above it before landing, m; 0: land
    /// straight from the return altitude \[RTL_DESCEND_ALT\].
    pub descend_altitude_m: f64,
    /// Within this horizontal distance of the destination the return altitude comes from the
    /// cone, m \[RTL_MIN_DIST\].
    pub min_dist_m: f64,
    /// Half-angle of the cone, degrees; 0: no cone, always climb to the return altitude
    /// \[RTL_CONE_ANG\].
    pub cone_half_angle_deg: f64,
}

impl RtlSettings {
    /// PX4's defaults: descend to 30 m, a 45° cone within 10 m.
    pub const PX4: RtlSettings = RtlSettings {
        descend_altitude_m: 30.0,
        min_dist_m: 10.0,
        cone_half_angle_deg: 45.0,
    };

    /// The paper's lockstep flights: no cone, land straight from the return altitude (what a
    /// return did before PX4's was followed).
    pub const STRAIGHT: RtlSettings = RtlSettings {
        descend_altitude_m: 0.0,
        min_dist_m: 10.0,
        cone_half_angle_deg: 0.0,
    };

    /// The cone half-angles offered (PX4's RTL_CONE_ANG values), degrees.
    pub const CONE_ANGLES_DEG: [f64; 6] = [0.0, 25.0, 45.0, 65.0, 80.0, 90.0];

    /// Refuses a negative or non-finite altitude or distance and a cone angle PX4 does not
    /// offer.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.descend_altitude_m.is_finite() && self.descend_altitude_m >= 0.0) {
            return Err(format!(
                "return descent altitude {} m must be 0 (none) or positive",
                self.descend_altitude_m
            ));
        }
        if !(self.min_dist_m.is_finite() && self.min_dist_m > 0.0) {
            return Err(format!(
                "return cone distance {} m must be positive",
                self.min_dist_m
            ));
        }
        if !Self::CONE_ANGLES_DEG.contains(&self.cone_half_angle_deg) {
            return Err(format!(
                "return cone half-angle {} deg is not offered (0, 25, 45, 65, 80, 90)",
                self.cone_half_angle_deg
            ));
        }
        Ok(())
    }
}

/// The altitude (earth frame, m) a return flies at, from `position` to a destination
/// `distance_m` away horizontally whose ground is at `ground_z_m`, with `return_altitude_m`
/// (RTL_RETURN_ALT) above it. PX4's `computeReturnAltitude` for a multicopter, with this
/// stack's waypoint acceptance radius (0.2 m) where PX4 has NAV_ACC_RAD: never below the
/// vehicle (it climbs only when lower); with a cone, within the acceptance radius at most
/// twice the distance, within `min_dist_m` at most the cone's height at that distance (and at
/// least twice the acceptance radius), further out the return altitude.
pub fn return_altitude(
    rtl: &RtlSettings,
    z_m: f64,
    distance_m: f64,
    ground_z_m: f64,
    return_altitude_m: f64,
) -> f64 {
    let highest = ground_z_m + return_altitude_m;
    if rtl.cone_half_angle_deg <= 0.0 {
        return z_m.max(highest);
    }
    let acceptance = DEFAULT_ACCEPTANCE_RADIUS_M;
    let z = if distance_m <= acceptance {
        ground_z_m + 2.0 * distance_m
    } else {
        let mut z = highest;
        if distance_m <= rtl.min_dist_m {
            let half = rtl.cone_half_angle_deg.clamp(1.0, 89.0).to_radians();
            z = z.min(ground_z_m + distance_m / half.tan());
        }
        z.max(ground_z_m + 2.0 * acceptance)
    };
    // PX4 constrains it to [current, highest]; the current altitude wins when above.
    z.min(highest).max(z_m)
}

/// Where the return descends to over the destination before landing (earth frame, m), if
/// below the altitude it arrives at: `RTL_DESCEND_ALT` above the ground there (PX4: the
/// loiter altitude, the lower of it and the return altitude).
pub fn descend_to(rtl: &RtlSettings, arrival_z_m: f64, ground_z_m: f64) -> Option<f64> {
    let z = ground_z_m + rtl.descend_altitude_m;
    (rtl.descend_altitude_m > 0.0 && z < arrival_z_m - 0.05).then_some(z)
}

#[cfg(test)]
mod tests {
    use super::*;

    const PX4: RtlSettings = RtlSettings::PX4;

    #[test]
    fn far_from_home_a_low_vehicle_climbs_to_the_return_altitude_and_a_high_one_keeps_its_own() {
        assert_eq!(return_altitude(&PX4, 20.0, 100.0, 0.0, 60.0), 60.0);
        assert_eq!(return_altitude(&PX4, 80.0, 100.0, 0.0, 60.0), 80.0);
        // The ground of the destination is what the return altitude is above.
        assert_eq!(return_altitude(&PX4, 20.0, 100.0, 5.0, 60.0), 65.0);
    }

    #[test]
    fn within_rtl_min_dist_the_climb_stops_at_the_cone_and_never_descends_first() {
        // 45 deg: the cone's height is the distance.
        assert!((return_altitude(&PX4, 2.0, 8.0, 0.0, 60.0) - 8.0).abs() < 1e-9);
        // Already above the cone: return at the current altitude (then descend over home).
        assert_eq!(return_altitude(&PX4, 25.0, 8.0, 0.0, 60.0), 25.0);
        // Just outside RTL_MIN_DIST: the full climb.
        assert_eq!(return_altitude(&PX4, 2.0, 10.5, 0.0, 60.0), 60.0);
        // A wider cone climbs less; close to home at least twice the acceptance radius.
        let wide = RtlSettings {
            cone_half_angle_deg: 80.0,
            ..PX4
        };
        let z = return_altitude(&wide, 0.2, 5.0, 0.0, 60.0);
        assert!((z - 5.0 / 80f64.to_radians().tan()).abs() < 1e-9, "{z}");
        assert!((return_altitude(&wide, 0.1, 0.3, 0.0, 60.0) - 0.4).abs() < 1e-9);
        // Within the acceptance radius: twice the distance, or where it is.
        assert!((return_altitude(&PX4, 0.1, 0.15, 0.0, 60.0) - 0.3).abs() < 1e-9);
        assert_eq!(return_altitude(&PX4, 3.0, 0.1, 0.0, 60.0), 3.0);
    }

    #[test]
    fn without_a_cone_the_return_always_climbs_to_its_altitude() {
        let s = RtlSettings::STRAIGHT;
        assert_eq!(return_altitude(&s, 0.5, 2.0, 0.0, 1.0), 1.0);
        assert_eq!(return_altitude(&s, 3.0, 2.0, 0.0, 1.0), 3.0);
        assert_eq!(return_altitude(&s, 0.5, 0.0, 0.0, 60.0), 60.0);
    }

    #[test]
    fn bad_settings_are_refused_with_the_reason() {
        PX4.validate().unwrap();
        RtlSettings::STRAIGHT.validate().unwrap();
        for (bad, word) in [
            (
                RtlSettings {
                    cone_half_angle_deg: 30.0,
                    ..PX4
                },
                "half-angle",
            ),
            (
                RtlSettings {
                    descend_altitude_m: f64::NAN,
                    ..PX4
                },
                "descent",
            ),
            (
                RtlSettings {
                    min_dist_m: 0.0,
                    ..PX4
                },
                "distance",
            ),
        ] {
            assert!(bad.validate().unwrap_err().contains(word), "{bad:?}");
        }
    }

    #[test]
    fn the_descent_over_home_is_to_rtl_descend_alt_only_when_below_the_arrival() {
        assert_eq!(descend_to(&PX4, 60.0, 0.0), Some(30.0));
        assert_eq!(descend_to(&PX4, 30.0, 0.0), None);
        assert_eq!(descend_to(&PX4, 20.0, 0.0), None);
        assert_eq!(descend_to(&RtlSettings::STRAIGHT, 60.0, 0.0), None);
    }
}
