//! The plant's sensors as MAVLink devices: the AHRS (HIGHRES_IMU + ATTITUDE_QUATERNION) and the
//! motion-capture bridge (ODOMETRY), each on its own link opened with the `mavlink` crate's
//! transports, each sample sent once, when the simulator says it has arrived.
//!
//! **Who sends.** The AHRS is a sensor of the vehicle: system 1, component 200
//! (`MAV_COMP_ID_IMU`), HEARTBEAT type `MAV_TYPE_IMU`. The motion-capture bridge is system 1,
//! component 197 (`MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY`: MAVLink has no motion-capture
//! component; 197 is the one for external position estimates), HEARTBEAT type
//! `MAV_TYPE_ONBOARD_CONTROLLER`, and says what it is in ODOMETRY's `estimator_type`
//! (`MAV_ESTIMATOR_TYPE_MOCAP`). Neither is component 1: the flight stack itself is the
//! vehicle's autopilot (system 1, component 1). Each link also carries its sender's HEARTBEAT
//! once a second, as devices do (and a `udpin` link needs the stack to speak first: the
//! stack's `udpout` sources send a heartbeat a second).
//!
//! **What is sent** (frames: [`octoftc_hal::frames`], the stack's z-up/FLU to NED/FRD):
//! - HIGHRES_IMU: the simulator's gyro sample as `x/y/zgyro` (FRD, rad/s) and its
//!   accelerometer sample as `x/y/zacc` (FRD, m/s^2), `fields_updated` the gyro and
//!   accelerometer bits; the magnetometer, pressure and temperature fields are NaN: the
//!   simulator models none of them. `time_usec` is the sample's plant time.
//! - ATTITUDE_QUATERNION: the simulator's AHRS attitude (FRD body in NED) and the same sample's
//!   rates; `repr_offset_q` zero (not supported). `time_boot_ms` the sample's plant time.
//! - ODOMETRY: `MAV_FRAME_LOCAL_NED` pose, `MAV_FRAME_BODY_FRD` child frame, the fix's
//!   position and heading. The simulated motion capture measures position and heading only
//!   (what the paper's Optitrack fed its controller: x, y, z, psi), so the quaternion is that
//!   heading with roll and pitch 0, and the velocities, rates and both covariances are NaN
//!   (unknown, as the message defines it); `quality` 0 (unknown).

use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use mavlink::dialects::common::{
    HighresImuUpdatedFlags, MavAutopilot, MavEstimatorType, MavFrame, MavMessage, MavModeFlag,
    MavState, MavType, ATTITUDE_QUATERNION_DATA, HEARTBEAT_DATA, HIGHRES_IMU_DATA, ODOMETRY_DATA,
};
use mavlink::{
    Connectable, Connection, ConnectionAddress, MavConnection, MavHeader, SerialConfig, TcpConfig,
    TcpMode, UdpConfig, UdpMode,
};
use octoftc_hal::frames::{
    attitude_to_ned, body_to_frd, earth_to_ned, euler_to_quaternion, rates_to_frd, yaw_to_ned,
};
use octoftc_hal::mavlink_source::LinkSpec;
use octoftc_hal::{ImuSample, PositionSample};

/// MAVLink system id of the plant's devices (the vehicle's).
pub const SYSTEM_ID: u8 = 1;
/// Component id of the AHRS (`MAV_COMP_ID_IMU`).
pub const IMU_COMPONENT_ID: u8 = 200;
/// Component id of the motion-capture bridge (`MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY`).
pub const MOCAP_COMPONENT_ID: u8 = 197;

/// The three HIGHRES_IMU bits of the gyro fields.
fn gyro_updated() -> HighresImuUpdatedFlags {
    HighresImuUpdatedFlags::HIGHRES_IMU_UPDATED_XGYRO
        | HighresImuUpdatedFlags::HIGHRES_IMU_UPDATED_YGYRO
        | HighresImuUpdatedFlags::HIGHRES_IMU_UPDATED_ZGYRO
}

/// The three HIGHRES_IMU bits of the accelerometer fields.
fn accel_updated() -> HighresImuUpdatedFlags {
    HighresImuUpdatedFlags::HIGHRES_IMU_UPDATED_XACC
        | HighresImuUpdatedFlags::HIGHRES_IMU_UPDATED_YACC
        | HighresImuUpdatedFlags::HIGHRES_IMU_UPDATED_ZACC
}

fn f32s<const N: usize>(v: [f64; N]) -> [f32; N] {
    v.map(|c| c as f32)
}

/// HIGHRES_IMU and ATTITUDE_QUATERNION of one AHRS sample (stack frames in, MAVLink's out).
pub fn imu_messages(sample: &ImuSample) -> [MavMessage; 2] {
    let gyro = f32s(rates_to_frd(sample.gyro_rad_s));
    let q = f32s(euler_to_quaternion(attitude_to_ned(sample.attitude_rad)));
    let usec = (sample.time_s.max(0.0) * 1e6) as u64;
    let nan = f32::NAN;
    let (acc, acc_updated) = match sample.accel_m_s2 {
        Some(a) => (f32s(body_to_frd(a)), accel_updated()),
        None => ([nan; 3], HighresImuUpdatedFlags::empty()),
    };
    [
        MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
            time_usec: usec,
            xacc: acc[0],
            yacc: acc[1],
            zacc: acc[2],
            xgyro: gyro[0],
            ygyro: gyro[1],
            zgyro: gyro[2],
            xmag: nan,
            ymag: nan,
            zmag: nan,
            abs_pressure: nan,
            diff_pressure: nan,
            pressure_alt: nan,
            temperature: nan,
            fields_updated: gyro_updated() | acc_updated,
            id: 0,
        }),
        MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
            time_boot_ms: (usec / 1000) as u32,
            q1: q[0],
            q2: q[1],
            q3: q[2],
            q4: q[3],
            rollspeed: gyro[0],
            pitchspeed: gyro[1],
            yawspeed: gyro[2],
            repr_offset_q: [0.0; 4],
        }),
    ]
}

/// ODOMETRY of one motion-capture fix (stack frames in, local NED out).
pub fn odometry_message(fix: &PositionSample) -> MavMessage {
    let p = f32s(earth_to_ned(fix.position_m));
    let q = f32s(euler_to_quaternion([0.0, 0.0, yaw_to_ned(fix.yaw_rad)]));
    let nan = f32::NAN;
    let mut unknown = [0.0f32; 21];
    unknown[0] = nan;
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: (fix.time_s.max(0.0) * 1e6) as u64,
        x: p[0],
        y: p[1],
        z: p[2],
        q,
        vx: nan,
        vy: nan,
        vz: nan,
        rollspeed: nan,
        pitchspeed: nan,
        yawspeed: nan,
        pose_covariance: unknown,
        velocity_covariance: unknown,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
        quality: 0,
    })
}

/// The HEARTBEAT of a device of type `mavtype`.
pub fn heartbeat(mavtype: MavType) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// Counters of one output link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    /// Messages handed to the link.
    pub sent: u64,
    /// Messages a `udpin` link could not send yet (no peer has spoken).
    pub no_peer: u64,
    /// Messages the transport refused (a serial line nobody reads, a closed TCP peer).
    pub errors: u64,
}

/// One device's MAVLink link: a connection of the `mavlink` crate and the sender's identity.
/// A `udpin` link listens in a thread, so that it learns whom to answer.
pub struct MavlinkOut {
    conn: Arc<Connection<MavMessage>>,
    header: MavHeader,
    spec: String,
    stats: LinkStats,
    last_error: Option<String>,
    stop: Arc<AtomicBool>,
    listener: Option<JoinHandle<()>>,
}

impl MavlinkOut {
    /// Opens `spec` for a device with component id `component_id` (system [`SYSTEM_ID`]).
    pub fn open(spec: &LinkSpec, component_id: u8) -> io::Result<Self> {
        let read_timeout = Duration::from_millis(50);
        let mut bound = None;
        let address: ConnectionAddress = match spec {
            LinkSpec::Serial { path, baud } => SerialConfig::new(path.clone(), *baud)
                .timeout(Duration::from_millis(5))
                .into(),
            // Bound here so that port 0 (a free port) is known: the spec names the bound one.
            LinkSpec::UdpIn { host, port } => {
                let socket = std::net::UdpSocket::bind(format!("{host}:{port}"))?;
                bound = Some(socket.local_addr()?);
                UdpConfig::from_socket(socket, UdpMode::Udpin)?
                    .read_timeout(read_timeout)
                    .into()
            }
            LinkSpec::UdpOut { host, port } => {
                UdpConfig::new(format!("{host}:{port}"), UdpMode::Udpout)
                    .read_timeout(read_timeout)
                    .into()
            }
            LinkSpec::TcpOut { host, port } => {
                TcpConfig::new(format!("{host}:{port}"), TcpMode::TcpOut).into()
            }
        };
        let conn = Arc::new(address.connect::<MavMessage>()?);
        let stop = Arc::new(AtomicBool::new(false));
        let listener = match spec {
            LinkSpec::UdpIn { .. } => {
                let (c, s) = (conn.clone(), stop.clone());
                Some(
                    std::thread::Builder::new()
                        .name("plant-udpin".into())
                        .spawn(move || {
                            // Reads only to learn the peer (the crate answers the last sender);
                            // what the stack says is not used.
                            while !s.load(Ordering::Relaxed) {
                                let _ = c.recv();
                            }
                        })?,
                )
            }
            _ => None,
        };
        Ok(Self {
            conn,
            header: MavHeader {
                system_id: u32::from(SYSTEM_ID),
                component_id,
                sequence: 0,
            },
            spec: match bound {
                Some(local) => format!("mavlink:udpin:{local}"),
                None => spec.to_string(),
            },
            stats: LinkStats::default(),
            last_error: None,
            stop,
            listener,
        })
    }

    /// Sends one message; a failure is counted (the first reason kept), never fatal: the
    /// device keeps sending, as a real one would into a dead line.
    pub fn send(&mut self, msg: &MavMessage) {
        match self.conn.send(&self.header, msg) {
            Ok(0) => self.stats.no_peer += 1,
            Ok(_) => self.stats.sent += 1,
            Err(e) => {
                self.stats.errors += 1;
                if self.last_error.is_none() {
                    eprintln!("plant: {}: cannot send: {e}", self.spec);
                }
                self.last_error = Some(e.to_string());
            }
        }
    }

    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    /// The link, as its device string.
    pub fn spec(&self) -> &str {
        &self.spec
    }
}

impl Drop for MavlinkOut {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.listener.take() {
            // It wakes within its read timeout.
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use octoftc_hal::mavlink_source::{ImuParser, Outcome, PositionParser, Receiver};
    use octoftc_hal::{Imu, PositionSource};

    const H: MavHeader = MavHeader {
        system_id: 1,
        component_id: 200,
        sequence: 0,
    };

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
    }

    #[test]
    fn the_stack_reads_back_the_imu_sample_it_was_given() {
        for (att, gyro) in [
            ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]),
            ([0.1, -0.2, 0.3], [0.5, -0.25, 1.0]),
            ([-0.4, 0.3, -2.9], [-1.0, 2.0, -0.1]),
            ([0.05, 0.02, 3.1], [0.0, 0.0, -3.0]),
        ] {
            let accel = [gyro[0], 0.3, 9.81 + att[0]];
            let sample = ImuSample {
                time_s: 1.234,
                gyro_rad_s: gyro,
                attitude_rad: att,
                accel_m_s2: Some(accel),
            };
            let mut r = Receiver::new(ImuParser::default());
            for m in imu_messages(&sample) {
                assert_eq!(r.feed(&m, &H, 7.0), Outcome::Used, "{m:?}");
            }
            let got = r.read_imu().unwrap();
            assert_eq!(got.time_s, 7.0, "the stack stamps its receive time");
            // f32 on the wire: 1e-6 rad.
            assert!(close(&got.gyro_rad_s, &gyro, 1e-6), "{got:?}");
            assert!(close(&got.attitude_rad, &att, 1e-5), "{att:?} -> {got:?}");
            assert!(close(&got.accel_m_s2.unwrap(), &accel, 1e-5), "{got:?}");
        }
        let [MavMessage::HIGHRES_IMU(h), MavMessage::ATTITUDE_QUATERNION(a)] =
            imu_messages(&ImuSample {
                time_s: 2.5,
                gyro_rad_s: [0.1, 0.2, 0.3],
                attitude_rad: [0.0; 3],
                accel_m_s2: Some([0.0, 0.0, 9.81]),
            })
        else {
            panic!("HIGHRES_IMU then ATTITUDE_QUATERNION");
        };
        assert_eq!(h.time_usec, 2_500_000);
        assert_eq!(a.time_boot_ms, 2_500);
        assert_eq!(h.fields_updated, gyro_updated() | accel_updated());
        // At rest, level: FRD reads -g on z.
        assert_eq!((h.xacc, h.yacc, h.zacc), (0.0, 0.0, -9.81));
        assert!(h.xmag.is_nan() && h.temperature.is_nan());
        // FRD: q and r change sign.
        assert_eq!((h.xgyro, h.ygyro, h.zgyro), (0.1, -0.2, -0.3));
        assert_eq!((a.q1, a.q2, a.q3, a.q4), (1.0, 0.0, 0.0, 0.0));
    }

    #[test]
    fn the_stack_reads_back_the_fix_it_was_given() {
        for (p, yaw) in [
            ([0.0, 0.0, 0.0], 0.0),
            ([1.0, 2.0, 3.0], 0.5),
            ([-1.5, 0.25, 0.01], -3.0),
        ] {
            let fix = PositionSample {
                time_s: 3.0,
                position_m: p,
                yaw_rad: yaw,
            };
            let mut r = Receiver::new(PositionParser::default());
            assert_eq!(r.feed(&odometry_message(&fix), &H, 9.0), Outcome::Used);
            let got = r.read_position().unwrap().unwrap();
            assert_eq!(got.time_s, 9.0);
            assert!(close(&got.position_m, &p, 1e-6), "{got:?}");
            assert!((got.yaw_rad - yaw).abs() < 1e-6, "{got:?}");
        }
        let MavMessage::ODOMETRY(o) = odometry_message(&PositionSample {
            time_s: 0.01,
            position_m: [1.0, 2.0, 3.0],
            yaw_rad: 0.0,
        }) else {
            panic!("ODOMETRY");
        };
        assert_eq!((o.x, o.y, o.z), (1.0, -2.0, -3.0), "NED");
        assert_eq!(o.time_usec, 10_000);
        assert_eq!(o.estimator_type, MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP);
        assert!(o.vx.is_nan() && o.pose_covariance[0].is_nan());
    }

    #[test]
    fn a_udpin_link_on_port_0_names_its_port_and_answers_the_first_peer() {
        let spec = LinkSpec::parse("mavlink:udpin:127.0.0.1:0").unwrap();
        let mut out = MavlinkOut::open(&spec, 200).unwrap();
        let (host, port) = out.spec().rsplit_once(':').unwrap();
        assert_eq!(host, "mavlink:udpin:127.0.0.1");
        let port: u16 = port.parse().unwrap();
        assert_ne!(port, 0, "the spec names the bound port");
        // Nobody has spoken yet: counted, not sent.
        out.send(&heartbeat(MavType::MAV_TYPE_GENERIC));
        assert_eq!(out.stats().no_peer, 1);
        let peer = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        peer.set_read_timeout(Some(Duration::from_millis(20)))
            .unwrap();
        let mut raw = mavlink::MAVLinkV2MessageRaw::new();
        raw.serialize_message(H, &heartbeat(MavType::MAV_TYPE_ONBOARD_CONTROLLER));
        peer.send_to(raw.raw_bytes(), ("127.0.0.1", port)).unwrap();
        // The listener learns the peer within its read timeout; the plant's sends then reach it.
        let deadline = std::time::Instant::now() + Duration::from_secs(10);
        let mut buf = [0u8; 300];
        loop {
            assert!(std::time::Instant::now() < deadline, "{:?}", out.stats());
            out.send(&heartbeat(MavType::MAV_TYPE_GENERIC));
            if peer.recv(&mut buf).is_ok() {
                break;
            }
        }
        assert!(out.stats().sent >= 1);
    }
}
