//! Byte-level tests of the MAVLink sources against the MAVLink specification.
//!
//! Frames are built here by hand from the message definitions (common.xml: message id, field
//! order, CRC_EXTRA; MAVLink 2 framing and its X.25 checksum), compared byte for byte with the
//! `mavlink` crate's serialisation of the same message, and fed through
//! [`Receiver::feed_bytes`], which frames bytes the way a link does. CRC_EXTRA is computed
//! here from the field lists as the specification defines it, not taken from the crate.

use mavlink::dialects::common::*;
use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader, MessageData};
use octoftc_hal::mavlink_source::{
    BatteryParser, ImuParser, PositionParser, Receiver, RejectReason,
};
use octoftc_hal::{Battery, Imu, PositionSource};
use std::f32::consts::FRAC_1_SQRT_2;
use std::f64::consts::FRAC_PI_2;

// ---------------------------------------------------------------------------------------
// The specification, by hand.

/// One step of the MAVLink checksum (CRC-16/MCRF4XX, "X.25"), as the specification gives it.
fn crc_accumulate(byte: u8, crc: u16) -> u16 {
    let mut tmp = byte ^ (crc & 0xff) as u8;
    tmp ^= tmp << 4;
    let tmp = u16::from(tmp);
    (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
}

fn crc(bytes: &[u8], init: u16) -> u16 {
    bytes.iter().fold(init, |c, &b| crc_accumulate(b, c))
}

/// Wire size of a MAVLink base type.
fn type_size(t: &str) -> usize {
    match t {
        "uint64_t" | "int64_t" | "double" => 8,
        "uint32_t" | "int32_t" | "float" => 4,
        "uint16_t" | "int16_t" => 2,
        "uint8_t" | "int8_t" | "char" => 1,
        other => panic!("no such type {other}"),
    }
}

/// A field as common.xml declares it: type, name, array length.
type Field = (&'static str, &'static str, Option<u8>);

/// CRC_EXTRA of a message: the checksum of "NAME " and, for each base (non-extension) field
/// in wire order (stable sort by type size, largest first), "type " "name " and the array
/// length byte, folded to one byte.
fn crc_extra(name: &str, base_fields: &[Field]) -> u8 {
    let mut fields = base_fields.to_vec();
    fields.sort_by_key(|(t, _, _)| std::cmp::Reverse(type_size(t)));
    let mut c = crc(format!("{name} ").as_bytes(), 0xffff);
    for (t, n, len) in fields {
        c = crc(format!("{t} ").as_bytes(), c);
        c = crc(format!("{n} ").as_bytes(), c);
        if let Some(len) = len {
            c = crc_accumulate(len, c);
        }
    }
    ((c & 0xff) ^ (c >> 8)) as u8
}

/// Payload bytes, little-endian, in the order written.
#[derive(Default, Clone)]
struct Payload(Vec<u8>);

/// Writers of MAVLink base types: each appends its value's little-endian bytes.
macro_rules! le_writers {
    ($($name:ident: $t:ty),* $(,)?) => {
        $(
            fn $name(mut self, v: $t) -> Self {
                self.0.extend(v.to_le_bytes());
                self
            }
        )*
    };
}

impl Payload {
    le_writers!(u8: u8, i8: i8, u16: u16, i16: i16, u32: u32, i32: i32, u64: u64, f32: f32);

    fn f32s(self, v: &[f32]) -> Self {
        v.iter().fold(self, |p, &x| p.f32(x))
    }
}

const SYS: u8 = 1;
const COMP: u8 = 1;

/// A MAVLink 2 frame: STX 0xFD, len, incompat, compat, seq, sysid, compid, msgid (3 bytes
/// LE), payload with trailing zero bytes removed (at least one byte kept), checksum over
/// len..payload then CRC_EXTRA.
fn v2_frame(seq: u8, msgid: u32, payload: &[u8], extra: u8) -> Vec<u8> {
    let mut len = payload.len();
    while len > 1 && payload[len - 1] == 0 {
        len -= 1;
    }
    v2_frame_untruncated(seq, msgid, &payload[..len], extra, 0)
}

/// A MAVLink 2 frame with the payload as given (a sender need not truncate).
fn v2_frame_untruncated(seq: u8, msgid: u32, payload: &[u8], extra: u8, incompat: u8) -> Vec<u8> {
    let id = msgid.to_le_bytes();
    let mut f = vec![
        0xFD,
        payload.len() as u8,
        incompat,
        0,
        seq,
        SYS,
        COMP,
        id[0],
        id[1],
        id[2],
    ];
    f.extend(payload);
    let c = crc_accumulate(extra, crc(&f[1..], 0xffff));
    f.extend(c.to_le_bytes());
    f
}

/// A MAVLink 1 frame: STX 0xFE, len, seq, sysid, compid, msgid, payload, checksum.
fn v1_frame(seq: u8, msgid: u8, payload: &[u8], extra: u8) -> Vec<u8> {
    let mut f = vec![0xFE, payload.len() as u8, seq, SYS, COMP, msgid];
    f.extend(payload);
    let c = crc_accumulate(extra, crc(&f[1..], 0xffff));
    f.extend(c.to_le_bytes());
    f
}

fn header(seq: u8) -> MavHeader {
    MavHeader {
        system_id: u32::from(SYS),
        component_id: COMP,
        sequence: seq,
    }
}

/// The crate's MAVLink 2 serialisation.
fn crate_v2(seq: u8, msg: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(header(seq), msg);
    raw.raw_bytes().to_vec()
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
}

// ---------------------------------------------------------------------------------------
// The frames of each message.

/// HIGHRES_IMU (id 105): all fields, gyro (0.5, -0.25, 1.0) rad/s FRD, every field updated.
fn highres_payload() -> Payload {
    Payload::default()
        .u64(123_456_789)
        .f32s(&[0.1, -0.2, -9.81]) // acc
        .f32s(&[0.5, -0.25, 1.0]) // gyro
        .f32s(&[0.2, 0.0, 0.4]) // mag
        .f32s(&[1013.25, 0.0, 488.0, 25.0]) // abs, diff pressure, pressure alt, temperature
        .u16(0x1fff) // fields_updated: all 13 flags
        .u8(0) // id (extension)
}

fn highres_msg() -> MavMessage {
    MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        time_usec: 123_456_789,
        xacc: 0.1,
        yacc: -0.2,
        zacc: -9.81,
        xgyro: 0.5,
        ygyro: -0.25,
        zgyro: 1.0,
        xmag: 0.2,
        ymag: 0.0,
        zmag: 0.4,
        abs_pressure: 1013.25,
        diff_pressure: 0.0,
        pressure_alt: 488.0,
        temperature: 25.0,
        fields_updated: HighresImuUpdatedFlags::all(),
        id: 0,
    })
}

/// ATTITUDE_QUATERNION (id 31): heading east (a quarter turn about NED z), rates FRD
/// (0.1, 0.2, 0.3) rad/s, no display offset.
fn attitude_q_payload() -> Payload {
    Payload::default()
        .u32(4242)
        .f32s(&[FRAC_1_SQRT_2, 0.0, 0.0, FRAC_1_SQRT_2])
        .f32s(&[0.1, 0.2, 0.3])
        .f32s(&[0.0; 4]) // repr_offset_q (extension): not supported
}

fn attitude_q_msg() -> MavMessage {
    MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
        time_boot_ms: 4242,
        q1: FRAC_1_SQRT_2,
        q2: 0.0,
        q3: 0.0,
        q4: FRAC_1_SQRT_2,
        rollspeed: 0.1,
        pitchspeed: 0.2,
        yawspeed: 0.3,
        repr_offset_q: [0.0; 4],
    })
}

/// ODOMETRY (id 331): 1 m north, 2 m east, 3 m up, heading east, LOCAL_NED / BODY_FRD.
fn odometry_payload(frame_id: u8) -> Payload {
    Payload::default()
        .u64(7_000_000)
        .f32s(&[1.0, 2.0, -3.0])
        .f32s(&[FRAC_1_SQRT_2, 0.0, 0.0, FRAC_1_SQRT_2])
        .f32s(&[0.5, 0.0, 0.0]) // velocity
        .f32s(&[0.0, 0.0, 0.0]) // rates
        .f32s(&[f32::NAN; 21]) // pose covariance: unknown
        .f32s(&[f32::NAN; 21]) // velocity covariance: unknown
        .u8(frame_id)
        .u8(12) // child_frame_id MAV_FRAME_BODY_FRD
        .u8(3) // reset_counter (extension)
        .u8(6) // estimator_type MAV_ESTIMATOR_TYPE_MOCAP
        .i8(100) // quality
}

fn odometry_msg() -> MavMessage {
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: 7_000_000,
        x: 1.0,
        y: 2.0,
        z: -3.0,
        q: [FRAC_1_SQRT_2, 0.0, 0.0, FRAC_1_SQRT_2],
        vx: 0.5,
        vy: 0.0,
        vz: 0.0,
        rollspeed: 0.0,
        pitchspeed: 0.0,
        yawspeed: 0.0,
        pose_covariance: [f32::NAN; 21],
        velocity_covariance: [f32::NAN; 21],
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 3,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
        quality: 100,
    })
}

/// ATT_POS_MOCAP (id 138): (-1, -0.5, -0.25) m NED, heading north.
fn mocap_payload() -> Payload {
    Payload::default()
        .u64(99)
        .f32s(&[1.0, 0.0, 0.0, 0.0])
        .f32s(&[-1.0, -0.5, -0.25])
        .f32s(&[f32::NAN; 21]) // covariance (extension): unknown
}

fn mocap_msg() -> MavMessage {
    MavMessage::ATT_POS_MOCAP(ATT_POS_MOCAP_DATA {
        time_usec: 99,
        q: [1.0, 0.0, 0.0, 0.0],
        x: -1.0,
        y: -0.5,
        z: -0.25,
        covariance: [f32::NAN; 21],
    })
}

/// VISION_POSITION_ESTIMATE (id 102): (2, -1, -1.5) m NED, yaw -pi/4 (north-west).
fn vision_payload() -> Payload {
    Payload::default()
        .u64(55)
        .f32s(&[2.0, -1.0, -1.5])
        .f32s(&[0.05, -0.05, -std::f32::consts::FRAC_PI_4])
        .f32s(&[0.0; 21])
        .u8(1) // reset_counter
}

fn vision_msg() -> MavMessage {
    MavMessage::VISION_POSITION_ESTIMATE(VISION_POSITION_ESTIMATE_DATA {
        usec: 55,
        x: 2.0,
        y: -1.0,
        z: -1.5,
        roll: 0.05,
        pitch: -0.05,
        yaw: -std::f32::consts::FRAC_PI_4,
        covariance: [0.0; 21],
        reset_counter: 1,
    })
}

/// BATTERY_STATUS (id 147): 6 cells of 4.1 V, 23.45 A, 80 %.
fn battery_payload() -> Payload {
    Payload::default()
        .i32(1200) // current_consumed mAh
        .i32(-1) // energy_consumed: unknown
        .i16(2500) // temperature cdegC
        .u16(4100)
        .u16(4100)
        .u16(4100)
        .u16(4100)
        .u16(4100)
        .u16(4100)
        .u16(u16::MAX)
        .u16(u16::MAX)
        .u16(u16::MAX)
        .u16(u16::MAX)
        .i16(2345) // current_battery cA
        .u8(0) // id
        .u8(1) // battery_function MAV_BATTERY_FUNCTION_ALL
        .u8(1) // type MAV_BATTERY_TYPE_LIPO
        .i8(80) // battery_remaining
        .i32(600) // time_remaining (extension)
        .u8(1) // charge_state MAV_BATTERY_CHARGE_STATE_OK
        .u16(0)
        .u16(0)
        .u16(0)
        .u16(0) // voltages_ext: none
        .u8(0) // mode MAV_BATTERY_MODE_UNKNOWN
        .u32(0) // fault_bitmask
}

fn battery_msg() -> MavMessage {
    let mut voltages = [u16::MAX; 10];
    voltages[..6].fill(4100);
    MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
        current_consumed: 1200,
        energy_consumed: -1,
        temperature: 2500,
        voltages,
        current_battery: 2345,
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: 80,
        time_remaining: 600,
        charge_state: MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
        voltages_ext: [0; 4],
        mode: MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
        fault_bitmask: MavBatteryFault::empty(),
    })
}

/// SYS_STATUS (id 1): 15.2 V, 10.5 A, 42 %.
fn sys_status_payload() -> Payload {
    Payload::default()
        .u32(0)
        .u32(0)
        .u32(0) // sensors present, enabled, healthy
        .u16(250) // load d%
        .u16(15_200) // voltage_battery mV
        .i16(1050) // current_battery cA
        .u16(0)
        .u16(0)
        .u16(0)
        .u16(0)
        .u16(0)
        .u16(0) // drop rate, errors
        .i8(42) // battery_remaining
        .u32(0)
        .u32(0)
        .u32(0) // extended sensors (extension)
}

fn sys_status_msg() -> MavMessage {
    // Not `..DEFAULT`: the crate's default of a bit-flag field is its first flag, not 0.
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: MavSysStatusSensor::empty(),
        onboard_control_sensors_enabled: MavSysStatusSensor::empty(),
        onboard_control_sensors_health: MavSysStatusSensor::empty(),
        load: 250,
        voltage_battery: 15_200,
        current_battery: 1050,
        drop_rate_comm: 0,
        errors_comm: 0,
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        battery_remaining: 42,
        onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
    })
}

// ---------------------------------------------------------------------------------------

#[test]
fn the_checksum_has_the_x25_check_value() {
    // CRC-16/MCRF4XX of "123456789" is 0x6F91 (the catalogue's check value).
    assert_eq!(crc(b"123456789", 0xffff), 0x6f91);
}

#[test]
fn crc_extra_and_lengths_follow_from_the_xml_field_lists() {
    // Transcribed from common.xml: id, CRC_EXTRA as the generator gives it, base fields in
    // XML order, bytes of extension fields.
    struct Spec {
        name: &'static str,
        id: u32,
        extra: u8,
        fields: Vec<Field>,
        ext_len: usize,
        /// The crate's generated (CRC_EXTRA, id, encoded payload length).
        crate_says: (u8, u32, usize),
    }
    fn f(t: &'static str, n: &'static str) -> Field {
        (t, n, None)
    }
    /// Fields of one type `t`, named `names`, in that order.
    fn all(t: &'static str, names: &[&'static str]) -> Vec<Field> {
        names.iter().map(|&n| f(t, n)).collect()
    }
    fn crate_says<M: MessageData>() -> (u8, u32, usize) {
        (M::EXTRA_CRC, M::ID, M::ENCODED_LEN)
    }
    /// Accelerometer, gyro and magnetometer axes, as the IMU messages name them.
    const NINE_AXES: [&str; 9] = [
        "xacc", "yacc", "zacc", "xgyro", "ygyro", "zgyro", "xmag", "ymag", "zmag",
    ];
    // SCALED_IMU and SCALED_IMU2 share their fields.
    let scaled_imu = || {
        [
            vec![f("uint32_t", "time_boot_ms")],
            all("int16_t", &NINE_AXES),
        ]
        .concat()
    };
    let messages = [
        Spec {
            name: "HIGHRES_IMU",
            id: 105,
            extra: 93,
            fields: [
                vec![f("uint64_t", "time_usec")],
                all("float", &NINE_AXES),
                all(
                    "float",
                    &[
                        "abs_pressure",
                        "diff_pressure",
                        "pressure_alt",
                        "temperature",
                    ],
                ),
                vec![f("uint16_t", "fields_updated")],
            ]
            .concat(),
            ext_len: 1,
            crate_says: crate_says::<HIGHRES_IMU_DATA>(),
        },
        Spec {
            name: "SCALED_IMU",
            id: 26,
            extra: 170,
            fields: scaled_imu(),
            ext_len: 2,
            crate_says: crate_says::<SCALED_IMU_DATA>(),
        },
        Spec {
            name: "SCALED_IMU2",
            id: 116,
            extra: 76,
            fields: scaled_imu(),
            ext_len: 2,
            crate_says: crate_says::<SCALED_IMU2_DATA>(),
        },
        Spec {
            name: "ATTITUDE",
            id: 30,
            extra: 39,
            fields: [
                vec![f("uint32_t", "time_boot_ms")],
                all(
                    "float",
                    &[
                        "roll",
                        "pitch",
                        "yaw",
                        "rollspeed",
                        "pitchspeed",
                        "yawspeed",
                    ],
                ),
            ]
            .concat(),
            ext_len: 0,
            crate_says: crate_says::<ATTITUDE_DATA>(),
        },
        Spec {
            name: "ATTITUDE_QUATERNION",
            id: 31,
            extra: 246,
            fields: [
                vec![f("uint32_t", "time_boot_ms")],
                all(
                    "float",
                    &[
                        "q1",
                        "q2",
                        "q3",
                        "q4",
                        "rollspeed",
                        "pitchspeed",
                        "yawspeed",
                    ],
                ),
            ]
            .concat(),
            ext_len: 16,
            crate_says: crate_says::<ATTITUDE_QUATERNION_DATA>(),
        },
        Spec {
            name: "ODOMETRY",
            id: 331,
            extra: 91,
            fields: vec![
                f("uint64_t", "time_usec"),
                f("uint8_t", "frame_id"),
                f("uint8_t", "child_frame_id"),
                f("float", "x"),
                f("float", "y"),
                f("float", "z"),
                ("float", "q", Some(4)),
                f("float", "vx"),
                f("float", "vy"),
                f("float", "vz"),
                f("float", "rollspeed"),
                f("float", "pitchspeed"),
                f("float", "yawspeed"),
                ("float", "pose_covariance", Some(21)),
                ("float", "velocity_covariance", Some(21)),
            ],
            ext_len: 3,
            crate_says: crate_says::<ODOMETRY_DATA>(),
        },
        Spec {
            name: "ATT_POS_MOCAP",
            id: 138,
            extra: 109,
            fields: vec![
                f("uint64_t", "time_usec"),
                ("float", "q", Some(4)),
                f("float", "x"),
                f("float", "y"),
                f("float", "z"),
            ],
            ext_len: 84,
            crate_says: crate_says::<ATT_POS_MOCAP_DATA>(),
        },
        Spec {
            name: "VISION_POSITION_ESTIMATE",
            id: 102,
            extra: 158,
            fields: [
                vec![f("uint64_t", "usec")],
                all("float", &["x", "y", "z", "roll", "pitch", "yaw"]),
            ]
            .concat(),
            ext_len: 85,
            crate_says: crate_says::<VISION_POSITION_ESTIMATE_DATA>(),
        },
        Spec {
            name: "BATTERY_STATUS",
            id: 147,
            extra: 154,
            fields: vec![
                f("uint8_t", "id"),
                f("uint8_t", "battery_function"),
                f("uint8_t", "type"),
                f("int16_t", "temperature"),
                ("uint16_t", "voltages", Some(10)),
                f("int16_t", "current_battery"),
                f("int32_t", "current_consumed"),
                f("int32_t", "energy_consumed"),
                f("int8_t", "battery_remaining"),
            ],
            ext_len: 18,
            crate_says: crate_says::<BATTERY_STATUS_DATA>(),
        },
        Spec {
            name: "SYS_STATUS",
            id: 1,
            extra: 124,
            fields: vec![
                f("uint32_t", "onboard_control_sensors_present"),
                f("uint32_t", "onboard_control_sensors_enabled"),
                f("uint32_t", "onboard_control_sensors_health"),
                f("uint16_t", "load"),
                f("uint16_t", "voltage_battery"),
                f("int16_t", "current_battery"),
                f("int8_t", "battery_remaining"),
                f("uint16_t", "drop_rate_comm"),
                f("uint16_t", "errors_comm"),
                f("uint16_t", "errors_count1"),
                f("uint16_t", "errors_count2"),
                f("uint16_t", "errors_count3"),
                f("uint16_t", "errors_count4"),
            ],
            ext_len: 12,
            crate_says: crate_says::<SYS_STATUS_DATA>(),
        },
    ];
    for m in messages {
        let name = m.name;
        assert_eq!(
            crc_extra(name, &m.fields),
            m.extra,
            "{name}: CRC_EXTRA from its fields"
        );
        let (crate_extra, crate_id, crate_len) = m.crate_says;
        assert_eq!(crate_extra, m.extra, "{name}: the crate's CRC_EXTRA");
        assert_eq!(crate_id, m.id, "{name}: id");
        let base: usize = m
            .fields
            .iter()
            .map(|(t, _, n)| type_size(t) * usize::from(n.unwrap_or(1)))
            .sum();
        assert_eq!(base + m.ext_len, crate_len, "{name}: payload length");
    }
}

#[test]
fn hand_built_frames_equal_the_crates_serialisation() {
    let cases = [
        (highres_payload(), 105, 93, highres_msg()),
        (attitude_q_payload(), 31, 246, attitude_q_msg()),
        (odometry_payload(1), 331, 91, odometry_msg()),
        (mocap_payload(), 138, 109, mocap_msg()),
        (vision_payload(), 102, 158, vision_msg()),
        (battery_payload(), 147, 154, battery_msg()),
        (sys_status_payload(), 1, 124, sys_status_msg()),
    ];
    for (seq, (payload, id, extra, msg)) in cases.into_iter().enumerate() {
        let seq = seq as u8;
        let hand = v2_frame(seq, id, &payload.0, extra);
        assert_eq!(hand, crate_v2(seq, &msg), "message {id}");
        // Untruncated payloads are full length, as the definitions say.
        let full_len = match id {
            105 => 63,
            31 => 48,
            331 => 233,
            138 => 120,
            102 => 117,
            147 => 54,
            _ => 43,
        };
        assert_eq!(payload.0.len(), full_len, "message {id}");
    }
    // One frame checked to the byte: the header and checksum of ATTITUDE_QUATERNION, whose
    // trailing zero bytes (repr_offset_q) are truncated away.
    let f = v2_frame(7, 31, &attitude_q_payload().0, 246);
    assert_eq!(&f[..10], &[0xFD, 32, 0, 0, 7, 1, 1, 31, 0, 0]);
    assert_eq!(f.len(), 10 + 32 + 2);
}

#[test]
fn imu_frames_give_the_stack_frame_sample() {
    let mut r = Receiver::new(ImuParser::default());
    let mut bytes = v2_frame(0, 105, &highres_payload().0, 93);
    bytes.extend(v2_frame(1, 31, &attitude_q_payload().0, 246));
    assert_eq!(r.feed_bytes(&bytes, 12.5), 2);
    let s = r.read_imu().unwrap();
    assert_eq!(s.time_s, 12.5, "the receive time, not the sender's");
    assert!(close(&s.gyro_rad_s, &[0.5, 0.25, -1.0], 1e-7), "{s:?}");
    assert!(
        close(&s.attitude_rad, &[0.0, 0.0, -FRAC_PI_2], 1e-6),
        "{s:?}"
    );
    assert_eq!(r.stats().used, 2);
}

#[test]
fn mavlink_1_frames_and_untruncated_mavlink_2_frames_are_read() {
    let mut r = Receiver::new(ImuParser::default());
    // ATTITUDE (id 30) as MAVLink 1: roll 0.1, pitch 0.2, yaw 0.3, rates 0.01..0.03.
    let att = Payload::default()
        .u32(1)
        .f32s(&[0.1, 0.2, 0.3, 0.01, 0.02, 0.03]);
    let v1 = v1_frame(0, 30, &att.0, 39);
    let mut raw = MAVLinkV1MessageRaw::new();
    let att_msg = MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: 1,
        roll: 0.1,
        pitch: 0.2,
        yaw: 0.3,
        rollspeed: 0.01,
        pitchspeed: 0.02,
        yawspeed: 0.03,
    });
    raw.serialize_message(header(0), &att_msg);
    assert_eq!(v1, raw.raw_bytes());
    // SCALED_IMU (id 26) as MAVLink 2, its temperature extension zero but not truncated.
    let scaled = Payload::default()
        .u32(2)
        .i16(0)
        .i16(0)
        .i16(-1000)
        .i16(100)
        .i16(-200)
        .i16(300)
        .i16(0)
        .i16(0)
        .i16(0)
        .i16(0);
    let v2 = v2_frame_untruncated(1, 26, &scaled.0, 170, 0);
    assert_eq!(v2[1], 24);
    let mut bytes = v1;
    bytes.extend(v2);
    assert_eq!(r.feed_bytes(&bytes, 1.0), 2);
    let s = r.read_imu().unwrap();
    assert!(close(&s.attitude_rad, &[0.1, -0.2, -0.3], 1e-6), "{s:?}");
    assert!(close(&s.gyro_rad_s, &[0.1, 0.2, -0.3], 1e-12), "{s:?}");
}

#[test]
fn position_frames_of_the_three_kinds_give_the_stack_frame_fix() {
    // Each kind on a receiver of its own, so the fix is that frame's.
    let fix = |frame: Vec<u8>, at_s: f64| {
        let mut r = Receiver::new(PositionParser::default());
        r.feed_bytes(&frame, at_s);
        r.read_position().unwrap().unwrap()
    };
    let s = fix(v2_frame(0, 331, &odometry_payload(1).0, 91), 3.0);
    assert!(close(&s.position_m, &[1.0, -2.0, 3.0], 1e-6), "{s:?}");
    assert!(
        (s.yaw_rad + FRAC_PI_2).abs() < 1e-6 && s.time_s == 3.0,
        "{s:?}"
    );

    let s = fix(v2_frame(0, 138, &mocap_payload().0, 109), 4.0);
    assert!(
        close(&s.position_m, &[-1.0, 0.5, 0.25], 1e-6) && s.yaw_rad == 0.0,
        "{s:?}"
    );

    let s = fix(v2_frame(0, 102, &vision_payload().0, 158), 5.0);
    assert!(close(&s.position_m, &[2.0, 1.0, 1.5], 1e-6), "{s:?}");
    assert!(
        (s.yaw_rad - std::f64::consts::FRAC_PI_4).abs() < 1e-6,
        "{s:?}"
    );
}

#[test]
fn odometry_in_another_frame_is_rejected_by_reason() {
    let mut r = Receiver::new(PositionParser::default());
    // frame_id 4 = MAV_FRAME_LOCAL_ENU.
    r.feed_bytes(&v2_frame(0, 331, &odometry_payload(4).0, 91), 1.0);
    assert_eq!(r.read_position(), Ok(None));
    assert_eq!(r.stats().rejected.get(RejectReason::Frame), 1);
    let why = r.stats().last_reject.clone().unwrap();
    assert!(why.contains("MAV_FRAME_LOCAL_ENU"), "{why}");
    // frame_id 99 is no MAV_FRAME at all: the payload does not decode.
    r.feed_bytes(&v2_frame(1, 331, &odometry_payload(99).0, 91), 1.0);
    assert_eq!(r.stats().rejected.undecodable, 1);
    assert_eq!(r.stats().received, 2);
}

#[test]
fn battery_frames_give_volts_amps_and_a_fraction() {
    let mut r = Receiver::new(BatteryParser::new());
    r.feed_bytes(&v2_frame(0, 1, &sys_status_payload().0, 124), 1.0);
    let s = r.read_battery().unwrap().unwrap();
    assert!((s.voltage_v - 15.2).abs() < 1e-9 && (s.current_a.unwrap() - 10.5).abs() < 1e-9);
    assert_eq!(s.remaining, Some(0.42));
    r.feed_bytes(&v2_frame(1, 147, &battery_payload().0, 154), 2.0);
    let s = r.read_battery().unwrap().unwrap();
    assert!((s.voltage_v - 24.6).abs() < 1e-9, "{s:?}");
    assert!((s.current_a.unwrap() - 23.45).abs() < 1e-9, "{s:?}");
    assert_eq!((s.remaining, s.time_s), (Some(0.8), 2.0));
}

#[test]
fn garbage_before_a_frame_is_skipped() {
    let mut r = Receiver::new(ImuParser::default());
    // Noise with stray start markers of both versions and a plausible-looking header.
    let mut bytes = vec![
        0x00, 0x55, 0xFD, 0x09, 0x00, 0xFE, 0x1C, 0xAA, 0xFD, 0xFF, 0x13,
    ];
    bytes.extend((0u8..200).map(|i| i.wrapping_mul(37)));
    bytes.extend(v2_frame(0, 31, &attitude_q_payload().0, 246));
    r.feed_bytes(&bytes, 1.0);
    assert_eq!(r.stats().used, 1, "{:?}", r.stats());
    assert!(r.read_imu().is_ok());
}

#[test]
fn a_truncated_frame_is_skipped_and_the_stream_resynchronises() {
    let mut r = Receiver::new(PositionParser::default());
    let cut = v2_frame(0, 331, &odometry_payload(1).0, 91);
    let head = &cut[..40];
    // The test relies on no start marker in the cut-off part after its own.
    assert!(!head[1..].iter().any(|&b| b == 0xFD || b == 0xFE));
    let mut bytes = head.to_vec();
    for seq in 1..=3 {
        bytes.extend(v2_frame(seq, 138, &mocap_payload().0, 109));
    }
    assert_eq!(r.feed_bytes(&bytes, 1.0), 3);
    let s = r.stats();
    assert_eq!((s.received, s.used), (3, 3), "{s:?}");
    assert_eq!(s.lost, 0, "sequence 1..=3 arrived; 0 was never read");
    // A frame cut off by the line going quiet waits; what follows still reads.
    let next = v2_frame(4, 138, &mocap_payload().0, 109);
    r.feed_bytes(&next[..30], 2.0);
    assert_eq!(r.stats().used, 3);
    r.feed_bytes(&v2_frame(5, 138, &mocap_payload().0, 109), 3.0);
    assert_eq!(r.stats().used, 4);
    assert_eq!(r.read_position().unwrap().unwrap().time_s, 3.0);
    assert_eq!(r.stats().lost, 1, "frame 4 never arrived whole");
}

#[test]
fn a_wrong_checksum_or_crc_extra_is_skipped() {
    let mut r = Receiver::new(BatteryParser::new());
    let good = v2_frame(0, 147, &battery_payload().0, 154);
    let mut bad_crc = good.clone();
    let n = bad_crc.len();
    bad_crc[n - 1] ^= 0x01;
    let mut bad_payload = good.clone();
    bad_payload[20] ^= 0x80;
    // Checksummed with another message's CRC_EXTRA (a dialect mismatch).
    let wrong_extra = v2_frame(0, 147, &battery_payload().0, 153);
    for (i, bad) in [&bad_crc, &bad_payload, &wrong_extra].iter().enumerate() {
        assert_eq!(r.feed_bytes(bad, 1.0), 0, "case {i}: {:?}", r.stats());
    }
    assert_eq!(r.stats().received, 0);
    assert_eq!(r.read_battery(), Ok(None));
    // A message id this dialect does not know: the crate checks its checksum with a CRC_EXTRA
    // of 0, and then cannot decode it, which is counted.
    assert_eq!(r.feed_bytes(&v2_frame(0, 60_000, &[1, 2, 3], 7), 1.0), 0);
    assert_eq!(r.feed_bytes(&v2_frame(0, 60_000, &[1, 2, 3], 0), 1.0), 1);
    let s = r.stats();
    assert_eq!(
        (s.received, s.rejected.undecodable, s.used),
        (1, 1, 0),
        "{s:?}"
    );
    assert!(s.last_reject.as_deref().unwrap().contains("60000"));
    assert_eq!(r.feed_bytes(&good, 2.0), 1);
    assert_eq!(r.read_battery().unwrap().unwrap().time_s, 2.0);
}

#[test]
fn a_signed_frame_is_read_though_not_verified() {
    // Incompatibility flag 0x01: 13 signature bytes follow the checksum (link id, 6-byte
    // timestamp, 6-byte signature). Device links here do not check signatures.
    let mut r = Receiver::new(ImuParser::default());
    let mut f = v2_frame_untruncated(0, 31, &attitude_q_payload().0[..32], 246, 0x01);
    f.extend([0u8; 13]);
    assert_eq!(r.feed_bytes(&f, 1.0), 1);
    assert_eq!(r.stats().used, 1);
}

#[test]
fn a_device_that_goes_silent_keeps_its_last_sample_ever_older() {
    let mut r = Receiver::new(PositionParser::default());
    for k in 0..10u8 {
        let t = f64::from(k) * 0.01;
        r.feed_bytes(&v2_frame(k, 331, &odometry_payload(1).0, 91), t);
    }
    let last = r.read_position().unwrap().unwrap();
    assert!((last.time_s - 0.09).abs() < 1e-12);
    // Silence, then noise on the line: nothing is refreshed.
    for now in [0.5, 1.0, 5.0, 60.0] {
        r.feed_bytes(&[0x00, 0xFD, 0x10, 0x42], now);
        assert_eq!(r.read_position().unwrap().unwrap(), last, "at {now}");
        assert!((r.age_s(now).unwrap() - (now - 0.09)).abs() < 1e-12);
    }
    assert_eq!(r.stats().used, 10);
}
