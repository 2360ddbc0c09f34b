//! The stack's frames and MAVLink's, in one place both the device backends and the MAVLink
//! bridge can use (the hal crate depends on nothing of the stack's).
//!
//! The paper and the whole stack use an earth frame with **z up, x forward/north, y left
//! (west)** and a body frame with z up (FLU); MAVLink speaks **NED** (x north, y east, z down)
//! and body **FRD**. With the stack's x axis pointing north the two earth frames differ by a
//! rotation of pi about x, `T = diag(1, -1, -1)`, and so do the body frames. For ZYX Euler
//! angles `T Rz(psi) Ry(theta) Rx(phi) T = Rz(-psi) Ry(-theta) Rx(phi)`: roll is the same
//! number, pitch and yaw change sign, and so do the q and r body rates.
//!
//! Sign table (what a physical motion reads as):
//!
//! | motion                         | MAVLink (NED / FRD)   | stack (z up / FLU)     |
//! |--------------------------------|-----------------------|------------------------|
//! | rolled right (right side down) | roll > 0              | roll > 0               |
//! | pitched nose up                | pitch > 0             | pitch < 0              |
//! | heading east                   | yaw = +pi/2           | yaw = -pi/2            |
//! | rolling right                  | rollspeed > 0         | p > 0                  |
//! | pitching nose up               | pitchspeed > 0        | q < 0                  |
//! | turning toward east (from N)   | yawspeed > 0          | r < 0                  |
//! | 1 m north                      | x = 1                 | x = 1                  |
//! | 1 m east                       | y = 1                 | y = -1                 |
//! | 1 m up                         | z = -1                | z = 1                  |
//! | accelerometers at rest, level  | zacc = -g             | z = +g                 |
//!
//! Every function here is pure and total: non-finite input gives non-finite output (or
//! `None`), never a panic, so callers check finiteness once, before converting.
//!
//! Geodetic positions come from a fixed origin ([`GeoOrigin`]: a motion-capture hall has no GPS;
//! the origin makes GLOBAL_POSITION_INT and global mission items possible). The projection is
//! the local equirectangular one, exact to well under a millimetre over the few hundred metres
//! such a vehicle flies.

use std::f64::consts::{PI, TAU};

/// Earth-frame vector (x forward/north, y left, z up) to NED.
pub fn earth_to_ned(v: [f64; 3]) -> [f64; 3] {
    [v[0], -v[1], -v[2]]
}

/// NED vector to the earth frame (x forward/north, y left, z up).
pub fn ned_to_earth(v: [f64; 3]) -> [f64; 3] {
    [v[0], -v[1], -v[2]]
}

/// Attitude [roll, pitch, yaw] (ZYX, FLU body in the z-up earth frame) to MAVLink's
/// [roll, pitch, yaw] (FRD body in NED), rad; yaw wrapped to (-pi, pi].
pub fn attitude_to_ned(att: [f64; 3]) -> [f64; 3] {
    [att[0], -att[1], wrap_pi(-att[2])]
}

/// MAVLink's [roll, pitch, yaw] (FRD body in NED) to the stack's (FLU body, z up), rad; yaw
/// wrapped to (-pi, pi]. The inverse of [`attitude_to_ned`] (the same sign changes).
pub fn attitude_from_ned(att_ned: [f64; 3]) -> [f64; 3] {
    attitude_to_ned(att_ned)
}

/// A body-frame vector (FLU: body rates, specific force) to FRD.
pub fn body_to_frd(v: [f64; 3]) -> [f64; 3] {
    [v[0], -v[1], -v[2]]
}

/// A body-frame vector in FRD to the stack's FLU body frame; the inverse of [`body_to_frd`].
pub fn body_from_frd(v_frd: [f64; 3]) -> [f64; 3] {
    body_to_frd(v_frd)
}

/// Body rates [p, q, r] (FLU) to FRD, rad/s.
pub fn rates_to_frd(rates: [f64; 3]) -> [f64; 3] {
    body_to_frd(rates)
}

/// Body rates (FRD: rollspeed, pitchspeed, yawspeed) to the stack's [p, q, r] (FLU), rad/s;
/// the inverse of [`rates_to_frd`].
pub fn rates_from_frd(rates_frd: [f64; 3]) -> [f64; 3] {
    rates_to_frd(rates_frd)
}

/// A MAVLink heading (NED yaw, rad, clockwise from north) to the stack's yaw (counter-clockwise
/// from x), wrapped to (-pi, pi].
pub fn yaw_from_ned(yaw_ned: f64) -> f64 {
    wrap_pi(-yaw_ned)
}

/// The stack's yaw (counter-clockwise from x) to a MAVLink heading (clockwise from north),
/// wrapped to (-pi, pi]; the inverse of [`yaw_from_ned`].
pub fn yaw_to_ned(yaw: f64) -> f64 {
    wrap_pi(-yaw)
}

/// ZYX Euler angles [roll, pitch, yaw] of a unit quaternion [w, x, y, z] (MAVLink's order),
/// rad; None unless the four are finite and not all about zero. Normalised first, so a
/// sender's rounding does not matter; pitch is kept within +-pi/2 at the singularity.
pub fn quaternion_to_euler(q: [f64; 4]) -> Option<[f64; 3]> {
    let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    if !(n.is_finite() && n > 1e-3) {
        return None;
    }
    let [w, x, y, z] = q.map(|c| c / n);
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    Some([roll, pitch, yaw])
}

/// Unit quaternion [w, x, y, z] (MAVLink's order) of ZYX Euler angles [roll, pitch, yaw], rad:
/// `q = qz(yaw) qy(pitch) qx(roll)`, the inverse of [`quaternion_to_euler`] (within pitch
/// +-pi/2), with w >= 0. Convert the angles first ([`attitude_to_ned`]) to get MAVLink's FRD
/// body in NED.
pub fn euler_to_quaternion(angles: [f64; 3]) -> [f64; 4] {
    let (sr, cr) = (angles[0] / 2.0).sin_cos();
    let (sp, cp) = (angles[1] / 2.0).sin_cos();
    let (sy, cy) = (angles[2] / 2.0).sin_cos();
    let q = [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ];
    if q[0] < 0.0 {
        q.map(|c| -c)
    } else {
        q
    }
}

/// A vector in a heading-aligned body frame (MAV_FRAME_BODY_NED / BODY_OFFSET_NED: x forward,
/// y right, z down) to NED, for a vehicle with NED heading `yaw_ned`, rad. Only the heading
/// turns it, as PX4 does: a tilted vehicle's forward is still horizontal, and z stays down.
pub fn heading_to_ned(v: [f64; 3], yaw_ned: f64) -> [f64; 3] {
    let (s, c) = yaw_ned.sin_cos();
    [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
}

/// Wraps an angle to (-pi, pi]; a non-finite angle gives 0.
pub fn wrap_pi(a: f64) -> f64 {
    if !a.is_finite() {
        return 0.0;
    }
    // `fmod` is exact and returns an angle within a turn unchanged (bit for bit, the sign of
    // a zero too): the call is spared for the angles almost every caller gives.
    let mut w = if a.abs() < TAU { a } else { a % TAU };
    if w > PI {
        w -= TAU;
    } else if w <= -PI {
        w += TAU;
    }
    w
}

/// Mean earth radius used by the local projection, m.
pub const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// Farthest a global setpoint may be from the origin, m: the local projection is exact to
/// well within this, and a vehicle with a 50 m fence has no business further.
pub const MAX_GLOBAL_TARGET_M: f64 = 10_000.0;

/// The geodetic point of the earth frame's origin (the point on the ground where x = y = z = 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_m: f64,
}

impl Default for GeoOrigin {
    /// PX4 SITL's default home (Zurich), so scripts written against PX4 SITL find familiar
    /// coordinates.
    fn default() -> Self {
        Self {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_m: 488.0,
        }
    }
}

impl GeoOrigin {
    /// Parses `LAT,LON,ALT` (degrees, degrees, m AMSL).
    pub fn parse(text: &str) -> Result<Self, String> {
        let parts: Vec<&str> = text.split(',').map(str::trim).collect();
        let bad =
            || format!("bad origin '{text}': expected LAT,LON,ALT, e.g. 47.397742,8.545594,488");
        if parts.len() != 3 {
            return Err(bad());
        }
        let v: Vec<f64> = parts
            .iter()
            .map(|p| p.parse::<f64>().map_err(|_| bad()))
            .collect::<Result<_, _>>()?;
        let o = Self {
            lat_deg: v[0],
            lon_deg: v[1],
            alt_m: v[2],
        };
        if !(o.lat_deg.abs() <= 85.0
            && o.lon_deg.abs() <= 180.0
            && o.alt_m.is_finite()
            && o.alt_m.abs() < 1e5)
        {
            return Err(format!(
                "bad origin '{text}': latitude must be within +-85 deg, longitude +-180 deg"
            ));
        }
        Ok(o)
    }

    /// Earth-frame position (m, z up) to (latitude deg, longitude deg, altitude m AMSL).
    pub fn to_global(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let [n, e, d] = earth_to_ned(p);
        let lat = self.lat_deg + (n / EARTH_RADIUS_M).to_degrees();
        let lon =
            self.lon_deg + (e / (EARTH_RADIUS_M * self.lat_deg.to_radians().cos())).to_degrees();
        (lat, lon, self.alt_m - d)
    }

    /// A SET_POSITION_TARGET_GLOBAL_INT position (degE7, degE7, altitude m) to the earth
    /// frame: `home_z_m` Some for an altitude above home (GLOBAL_RELATIVE_ALT_INT), None for
    /// AMSL (GLOBAL_INT). None when the numbers are not a place: out of range, or farther
    /// than [`MAX_GLOBAL_TARGET_M`] from the origin (a wrong origin, not a flight).
    pub fn target_to_local(
        &self,
        lat_e7: i32,
        lon_e7: i32,
        alt_m: f64,
        home_z_m: Option<f64>,
    ) -> Option<[f64; 3]> {
        let (lat, lon) = (f64::from(lat_e7) * 1e-7, f64::from(lon_e7) * 1e-7);
        if !(lat.abs() <= 90.0 && lon.abs() <= 180.0 && alt_m.is_finite()) {
            return None;
        }
        let amsl = match home_z_m {
            Some(home_z) => self.alt_m + home_z + alt_m,
            None => alt_m,
        };
        let p = self.to_local(lat, lon, amsl);
        (p.iter().all(|c| c.is_finite()) && p[0].hypot(p[1]).hypot(p[2]) <= MAX_GLOBAL_TARGET_M)
            .then_some(p)
    }

    /// (latitude deg, longitude deg, altitude m AMSL) to the earth-frame position (m, z up).
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> [f64; 3] {
        let n = (lat_deg - self.lat_deg).to_radians() * EARTH_RADIUS_M;
        let e = (lon_deg - self.lon_deg).to_radians()
            * EARTH_RADIUS_M
            * self.lat_deg.to_radians().cos();
        ned_to_earth([n, e, self.alt_m - alt_m])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    type M3 = [[f64; 3]; 3];

    fn mul(a: &M3, b: &M3) -> M3 {
        let mut c = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        c
    }

    /// Body-to-earth rotation of ZYX Euler angles (the same formula in either convention).
    fn rotation(att: [f64; 3]) -> M3 {
        let [phi, theta, psi] = att;
        let (sf, cf) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let (sp, cp) = psi.sin_cos();
        let rz = [[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]];
        let ry = [[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]];
        let rx = [[1.0, 0.0, 0.0], [0.0, cf, -sf], [0.0, sf, cf]];
        mul(&rz, &mul(&ry, &rx))
    }

    /// Quaternion [w, x, y, z] of a rotation by `angle` about a unit `axis`.
    fn axis_angle(axis: [f64; 3], angle: f64) -> [f64; 4] {
        let (s, c) = (angle / 2.0).sin_cos();
        [c, axis[0] * s, axis[1] * s, axis[2] * s]
    }

    fn close(a: &[f64], b: &[f64]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn positions_north_east_up_have_the_table_signs() {
        assert_eq!(ned_to_earth([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0]);
        assert_eq!(ned_to_earth([0.0, 1.0, 0.0]), [0.0, -1.0, -0.0]);
        assert_eq!(ned_to_earth([0.0, 0.0, -1.0]), [0.0, -0.0, 1.0]);
        assert_eq!(earth_to_ned([0.0, 0.0, 1.0]), [0.0, -0.0, -1.0]);
        assert_eq!(earth_to_ned([2.0, 1.0, 0.0]), [2.0, -1.0, -0.0]);
        let p = [1.5, -0.25, 3.0];
        assert_eq!(ned_to_earth(earth_to_ned(p)), p);
    }

    #[test]
    fn quaternions_of_the_sign_table_read_as_the_table_says() {
        let a = 0.3;
        // Rolled right: a rotation about FRD x (forward) by +a, in NED.
        let roll = quaternion_to_euler(axis_angle([1.0, 0.0, 0.0], a)).unwrap();
        let s = attitude_from_ned(roll);
        assert!(
            close(&roll, &[a, 0.0, 0.0]) && close(&s, &[a, 0.0, 0.0]),
            "{s:?}"
        );
        // Nose up: about FRD y (right wing) by +a turns the nose (x) toward -z (up in NED).
        let q = axis_angle([0.0, 1.0, 0.0], a);
        let pitch = quaternion_to_euler(q).unwrap();
        let s = attitude_from_ned(pitch);
        assert!(
            close(&pitch, &[0.0, a, 0.0]) && close(&s, &[0.0, -a, 0.0]),
            "{s:?}"
        );
        let nose = rotation(pitch);
        assert!(nose[2][0] < 0.0, "the nose points up (NED z < 0)");
        // Heading east: about NED z (down) by +pi/2.
        let east = quaternion_to_euler(axis_angle([0.0, 0.0, 1.0], FRAC_PI_2)).unwrap();
        let s = attitude_from_ned(east);
        assert!(close(&east, &[0.0, 0.0, FRAC_PI_2]), "{east:?}");
        assert!(close(&s, &[0.0, 0.0, -FRAC_PI_2]), "{s:?}");
        assert!((yaw_from_ned(east[2]) + FRAC_PI_2).abs() < 1e-12);
        // The stack's forward axis at that yaw is -y, which is east.
        let fwd = rotation(s);
        assert!(close(&[fwd[0][0], fwd[1][0]], &[0.0, -1.0]), "{fwd:?}");
    }

    #[test]
    fn body_rates_have_the_table_signs() {
        // Rolling right, pitching nose up, turning toward east, each at 1 rad/s in FRD.
        assert_eq!(rates_from_frd([1.0, 0.0, 0.0]), [1.0, -0.0, -0.0]);
        assert_eq!(rates_from_frd([0.0, 1.0, 0.0]), [0.0, -1.0, -0.0]);
        assert_eq!(rates_from_frd([0.0, 0.0, 1.0]), [0.0, -0.0, -1.0]);
        assert_eq!(rates_to_frd([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3]);
        assert_eq!(
            rates_from_frd(rates_to_frd([0.1, 0.2, 0.3])),
            [0.1, 0.2, 0.3]
        );
    }

    #[test]
    fn converted_angles_describe_the_same_physical_attitude() {
        // T R_flu(att) T must equal R_frd(converted att) for any attitude, both ways.
        let t = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]];
        for att in [
            [0.1, 0.2, 0.3],
            [-0.4, 0.05, 2.9],
            [0.0, -0.3, -1.2],
            [0.7, 0.6, 3.1],
        ] {
            let lhs = mul(&t, &mul(&rotation(att), &t));
            for rhs in [
                rotation(attitude_to_ned(att)),
                rotation(attitude_from_ned(att)),
            ] {
                for i in 0..3 {
                    assert!(close(&lhs[i], &rhs[i]), "{att:?}");
                }
            }
            let back = attitude_from_ned(attitude_to_ned(att));
            assert!(close(&back, &att), "{back:?}");
        }
    }

    #[test]
    fn yaw_round_trips_and_wraps() {
        for y in [0.0, 0.5, -2.0, 3.0, -3.1] {
            assert!((yaw_from_ned(yaw_to_ned(y)) - y).abs() < 1e-12);
        }
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12, "-pi maps to +pi");
        assert_eq!(wrap_pi(f64::NAN), 0.0);
        assert_eq!(yaw_to_ned(0.5), -0.5);
    }

    #[test]
    fn wrap_pi_has_the_bits_of_the_full_fmod() {
        let full = |a: f64| {
            let mut w = a % TAU;
            if w > PI {
                w -= TAU;
            } else if w <= -PI {
                w += TAU;
            }
            w
        };
        let edges = [0.0, -0.0, PI, -PI, TAU, -TAU, 1e-300, 3.0 * PI, 1e17];
        let near = edges
            .iter()
            .flat_map(|&e: &f64| [e, e.next_up(), e.next_down()])
            .flat_map(|e| [e, -e]);
        let grid = (-20_000..20_000).map(|k| k as f64 * 0.000_731_3);
        for a in near.chain(grid) {
            assert_eq!(wrap_pi(a).to_bits(), full(a).to_bits(), "{a}");
        }
    }

    #[test]
    fn degenerate_quaternions_give_none_and_scale_does_not_matter() {
        assert!(quaternion_to_euler([0.0; 4]).is_none());
        assert!(quaternion_to_euler([f64::NAN, 0.0, 0.0, 1.0]).is_none());
        assert!(quaternion_to_euler([f64::INFINITY, 0.0, 0.0, 0.0]).is_none());
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let e = quaternion_to_euler([2.0 * s, 0.0, 0.0, 2.0 * s]).unwrap();
        assert!((e[2] - FRAC_PI_2).abs() < 1e-12, "{e:?}");
        // Gimbal lock: pitch stays at +-pi/2, finite.
        let e = quaternion_to_euler(axis_angle([0.0, 1.0, 0.0], FRAC_PI_2)).unwrap();
        assert!((e[1] - FRAC_PI_2).abs() < 1e-6 && e.iter().all(|c| c.is_finite()));
    }

    #[test]
    fn euler_angles_to_quaternions_and_back() {
        // The sign table's rotations are the axis-angle quaternions.
        let a = 0.3;
        assert!(close(
            &euler_to_quaternion([a, 0.0, 0.0]),
            &axis_angle([1.0, 0.0, 0.0], a)
        ));
        assert!(close(
            &euler_to_quaternion([0.0, a, 0.0]),
            &axis_angle([0.0, 1.0, 0.0], a)
        ));
        assert!(close(
            &euler_to_quaternion([0.0, 0.0, FRAC_PI_2]),
            &axis_angle([0.0, 0.0, 1.0], FRAC_PI_2)
        ));
        assert_eq!(euler_to_quaternion([0.0; 3]), [1.0, 0.0, 0.0, 0.0]);
        for att in [
            [0.1, 0.2, 0.3],
            [-0.4, 0.05, 2.9],
            [0.0, -0.3, -1.2],
            [0.7, 0.6, 3.1],
            [-3.0, 1.2, -3.1],
        ] {
            let q = euler_to_quaternion(att);
            let n: f64 = q.iter().map(|c| c * c).sum();
            assert!((n - 1.0).abs() < 1e-12 && q[0] >= 0.0, "{q:?}");
            let back = quaternion_to_euler(q).unwrap();
            for k in 0..3 {
                assert!(wrap_pi(back[k] - att[k]).abs() < 1e-12, "{att:?}: {back:?}");
            }
            // The quaternion is the rotation of the angles: R(q) = Rz Ry Rx.
            let [w, x, y, z] = q;
            let rq = [
                [
                    1.0 - 2.0 * (y * y + z * z),
                    2.0 * (x * y - w * z),
                    2.0 * (x * z + w * y),
                ],
                [
                    2.0 * (x * y + w * z),
                    1.0 - 2.0 * (x * x + z * z),
                    2.0 * (y * z - w * x),
                ],
                [
                    2.0 * (x * z - w * y),
                    2.0 * (y * z + w * x),
                    1.0 - 2.0 * (x * x + y * y),
                ],
            ];
            let r = rotation(att);
            for i in 0..3 {
                assert!(close(&rq[i], &r[i]), "{att:?}");
            }
        }
    }

    #[test]
    fn at_heading_90_deg_body_forward_is_east_and_right_is_south() {
        let east = heading_to_ned([1.0, 0.0, 0.5], FRAC_PI_2);
        assert!(close(&east, &[0.0, 1.0, 0.5]), "{east:?}");
        let south = heading_to_ned([0.0, 2.0, 0.0], FRAC_PI_2);
        assert!(close(&south, &[-2.0, 0.0, 0.0]), "{south:?}");
        // Heading 180 deg: forward is south.
        let back = heading_to_ned([1.0, 0.0, 0.0], PI);
        assert!((back[0] + 1.0).abs() < 1e-12 && back[1].abs() < 1e-12);
        // In the stack's frame, east is -y.
        assert_eq!(ned_to_earth([0.0, 1.0, 0.0]), [0.0, -1.0, -0.0]);
    }

    #[test]
    fn climbing_is_negative_down_and_flying_left_is_west() {
        assert_eq!(earth_to_ned([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0]);
        assert_eq!(earth_to_ned([2.0, 1.0, 0.0]), [2.0, -1.0, 0.0]);
        let p = [1.5, -0.25, 3.0];
        assert_eq!(ned_to_earth(earth_to_ned(p)), p);
    }

    #[test]
    fn nose_down_pitch_in_the_paper_frame_is_negative_pitch_in_ned() {
        // Paper frame: +theta about y-left turns the nose (body x) toward -z, i.e. down.
        let nose = rotation([0.0, 0.2, 0.0]);
        assert!(nose[2][0] < 0.0);
        assert!(attitude_to_ned([0.0, 0.2, 0.0])[1] < 0.0);
        // Turning left (counter-clockwise seen from above) is a negative NED heading.
        assert!(attitude_to_ned([0.0, 0.0, 0.5])[2] < 0.0);
        assert!((yaw_from_ned(attitude_to_ned([0.0, 0.0, 0.5])[2]) - 0.5).abs() < 1e-12);
        assert_eq!(rates_to_frd([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3]);
    }

    #[test]
    fn a_metre_north_is_about_nine_microdegrees_and_round_trips() {
        let o = GeoOrigin::default();
        let (lat, lon, alt) = o.to_global([1.0, 0.0, 0.0]);
        assert!((lat - o.lat_deg - 8.993e-6).abs() < 1e-8, "{lat}");
        assert_eq!(lon, o.lon_deg);
        assert_eq!(alt, o.alt_m);
        let (lat, lon, alt) = o.to_global([0.0, 2.0, 1.0]);
        assert!(lon < o.lon_deg, "y left is west");
        assert_eq!(alt, o.alt_m + 1.0);
        let back = o.to_local(lat, lon, alt);
        for (b, p) in back.iter().zip([0.0, 2.0, 1.0]) {
            assert!((b - p).abs() < 1e-6, "{back:?}");
        }
    }

    #[test]
    fn quaternions_give_their_euler_angles() {
        // 30 deg roll: q = [cos 15, sin 15, 0, 0].
        let h = 15f64.to_radians();
        let e = quaternion_to_euler([h.cos(), h.sin(), 0.0, 0.0]).unwrap();
        assert!(
            (e[0] - 30f64.to_radians()).abs() < 1e-12 && e[1].abs() < 1e-12,
            "{e:?}"
        );
        // Yaw 90 deg, scaled by 2 (normalised away).
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let e = quaternion_to_euler([2.0 * s, 0.0, 0.0, 2.0 * s]).unwrap();
        assert!((e[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12, "{e:?}");
        // 10 deg nose up (NED pitch +10) is the stack's pitch -10 (y points left).
        let h = 5f64.to_radians();
        let e = quaternion_to_euler([h.cos(), 0.0, h.sin(), 0.0]).unwrap();
        let stack = attitude_from_ned(e);
        assert!((stack[1] + 10f64.to_radians()).abs() < 1e-12, "{stack:?}");
        assert!(quaternion_to_euler([0.0; 4]).is_none());
        assert!(quaternion_to_euler([f64::NAN, 0.0, 0.0, 1.0]).is_none());
    }

    #[test]
    fn global_targets_land_where_the_projection_says() {
        let o = GeoOrigin::default();
        let lat = ((o.lat_deg + 8.993_216e-6 * 10.0) * 1e7).round() as i32;
        let lon = (o.lon_deg * 1e7).round() as i32;
        // 10 m north, 5 m above home at 1 m (relative), or 500 m AMSL (12 m above the origin).
        let p = o.target_to_local(lat, lon, 5.0, Some(1.0)).unwrap();
        assert!((p[0] - 10.0).abs() < 0.02 && p[1].abs() < 0.02, "{p:?}");
        assert!((p[2] - 6.0).abs() < 1e-6, "{p:?}");
        let p = o.target_to_local(lat, lon, 500.0, None).unwrap();
        assert!((p[2] - 12.0).abs() < 1e-6, "{p:?}");
        // Not a place, or far away.
        assert!(o.target_to_local(lat, lon, f64::NAN, None).is_none());
        assert!(o.target_to_local(910_000_000, lon, 5.0, None).is_none());
        assert!(o
            .target_to_local(lat + 10_000_000, lon, 5.0, None)
            .is_none());
    }

    #[test]
    fn origin_text_is_parsed_and_checked() {
        let o = GeoOrigin::parse("10.5, -20.25, 100").unwrap();
        assert_eq!((o.lat_deg, o.lon_deg, o.alt_m), (10.5, -20.25, 100.0));
        assert!(GeoOrigin::parse("91,0,0").is_err());
        assert!(GeoOrigin::parse("nan,0,0").is_err());
        assert!(GeoOrigin::parse("1,2").is_err());
    }
}
