//! `octoftc sitl` over loopback with the `mavlink` crate as the client: identity, bad input of
//! every kind (each refused or ignored, none fatal, nothing accepted lost), and a 10 s flood at
//! 10,000 messages/s while the control loop keeps its rate.
//!
//! Each test starts the real binary on a UDP port the test owns (bound to 0), so tests never
//! share ports; they run one at a time (the flood test measures timing).

// Frames 5 and 6 (GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT) are deprecated but what MAVSDK sends.
#![allow(deprecated)]

mod common;

use mavlink::dialects::common::*;
use mavlink::{MAVLinkV1MessageRaw, MAVLinkV2MessageRaw, MavHeader, Message};
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Holds the other tests of this file off until it is dropped (a test that failed while
/// holding it does not stop the others).
fn one_at_a_time() -> MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

const GCS: MavHeader = MavHeader {
    system_id: 255,
    component_id: 190,
    sequence: 0,
};

/// A PX4 flight mode, (main mode, sub mode) as DO_SET_MODE takes them.
type Px4Mode = (u8, u8);
/// AUTO.LOITER.
const HOLD: Px4Mode = (4, 3);
/// AUTO.MISSION.
const MISSION: Px4Mode = (4, 4);
/// AUTO.RTL.
const RTL: Px4Mode = (4, 5);
const OFFBOARD: Px4Mode = (6, 0);
/// POSCTL.ORBIT.
const ORBIT: Px4Mode = (3, 1);

/// `mode` in HEARTBEAT.custom_mode.
const fn custom_mode((main, sub): Px4Mode) -> u32 {
    ((main as u32) << 16) | ((sub as u32) << 24)
}

/// The data of the next `$kind` message from the vehicle within `$within`, if one comes:
/// `next!(s, Duration::from_secs(2), HEARTBEAT)` is an `Option<HEARTBEAT_DATA>`.
macro_rules! next {
    ($s:expr, $within:expr, $kind:ident) => {
        match $s.recv_until($within, |m| matches!(m, MavMessage::$kind(_))) {
            Some(MavMessage::$kind(data)) => Some(data),
            _ => None,
        }
    };
}

/// A COMMAND_LONG from the GCS to `target_system`, component 1, with params `p`.
fn command_long(command: MavCmd, p: [f32; 7], target_system: u8) -> MavMessage {
    let [param1, param2, param3, param4, param5, param6, param7] = p;
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1,
        param2,
        param3,
        param4,
        param5,
        param6,
        param7,
        command,
        target_system,
        target_component: 1,
        confirmation: 0,
    })
}

/// MAV_CMD_REQUEST_MESSAGE for the message of id `id`, to the vehicle.
fn request_message(id: f32) -> MavMessage {
    command_long(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [id, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        1,
    )
}

/// DO_SET_MODE to the vehicle: PX4's `mode` (custom mode flag set).
fn set_mode_command((main, sub): Px4Mode) -> MavMessage {
    let p = [1.0, f32::from(main), f32::from(sub), 0.0, 0.0, 0.0, 0.0];
    command_long(MavCmd::MAV_CMD_DO_SET_MODE, p, 1)
}

/// `m` as the GCS's MAVLink 2 frame of sequence 0.
fn gcs_frame(m: &MavMessage) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(GCS, m);
    raw.raw_bytes().to_vec()
}

/// PARAM_REQUEST_READ of the parameter of index `param_index`, to the vehicle.
fn param_read(param_index: i16) -> MavMessage {
    MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
        param_index,
        target_system: 1,
        target_component: 1,
        param_id: [0u8; 16].into(),
    })
}

/// Sends SIGINT (Ctrl-C) to `child`.
fn interrupt(child: &Child) {
    let _ = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status();
}

struct Sitl {
    child: Child,
    sock: UdpSocket,
    peer: Option<SocketAddr>,
    seq: u8,
    _dir: TempDir,
    /// Dropped last, once the process and its state are gone.
    _one: MutexGuard<'static, ()>,
}

/// A state directory of the test's own (`octoftc-NAME-PID` in the temporary directory), empty at
/// first and removed when dropped.
struct TempDir(std::path::PathBuf);

impl TempDir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("octoftc-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

impl Sitl {
    /// Starts the SITL at `speed` times real time, without logs, once the other tests' SITLs
    /// are done; returns when it is armable.
    fn start(speed: f64, name: &str) -> Self {
        Self::start_with(speed, name, &["--no-logs"])
    }

    fn start_with(speed: f64, name: &str, extra: &[&str]) -> Self {
        let one = one_at_a_time();
        let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let port = sock.local_addr().unwrap().port();
        let dir = TempDir::new(name);
        let child = Command::new(env!("CARGO_BIN_EXE_octoftc"))
            .args([
                "sitl",
                "--speed",
                &speed.to_string(),
                "--mavlink",
                &format!("udpout:127.0.0.1:{port}"),
                "--state-dir",
            ])
            .arg(&dir.0)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut s = Self {
            child,
            sock,
            peer: None,
            seq: 0,
            _dir: dir,
            _one: one,
        };
        next!(s, Duration::from_secs(10), HEARTBEAT).expect("no heartbeat");
        assert!(s.armable_within(Duration::from_secs(10)), "never armable");
        s
    }

    /// Next decoded message from the vehicle, if any arrives within the socket timeout.
    fn recv(&mut self) -> Option<(MavHeader, MavMessage)> {
        let mut buf = [0u8; 2048];
        let (n, from) = self.sock.recv_from(&mut buf).ok()?;
        self.peer = Some(from);
        let mut r = mavlink::MavlinkReader::new(&buf[..n]);
        r.read_any_message::<MavMessage>().ok()
    }

    fn recv_until(
        &mut self,
        within: Duration,
        mut pred: impl FnMut(&MavMessage) -> bool,
    ) -> Option<MavMessage> {
        let end = Instant::now() + within;
        while Instant::now() < end {
            if let Some((h, m)) = self.recv() {
                assert_eq!(
                    (h.system_id, h.component_id),
                    (1, 1),
                    "from system 1 component 1"
                );
                if pred(&m) {
                    return Some(m);
                }
            }
        }
        None
    }

    /// Whether a SYS_STATUS saying the prearm checks pass comes within `within`.
    fn armable_within(&mut self, within: Duration) -> bool {
        let armable = |m: &MavMessage| matches!(m, MavMessage::SYS_STATUS(s) if s.onboard_control_sensors_health.contains(MavSysStatusSensor::MAV_SYS_STATUS_PREARM_CHECK));
        self.recv_until(within, armable).is_some()
    }

    /// Reads (and drops) what comes for `wall`: a test waits by reading, not sleeping, since at
    /// a full socket buffer what comes is dropped.
    fn read_for(&mut self, wall: Duration) {
        let _ = self.recv_until(wall, |_| false);
    }

    fn send_bytes(&self, bytes: &[u8]) {
        if let Some(p) = self.peer {
            self.sock.send_to(bytes, p).unwrap();
        }
    }

    /// The GCS's header for the next message it sends.
    fn next_header(&mut self) -> MavHeader {
        self.seq = self.seq.wrapping_add(1);
        MavHeader {
            sequence: self.seq,
            ..GCS
        }
    }

    fn send(&mut self, m: &MavMessage) {
        let mut raw = MAVLinkV2MessageRaw::new();
        raw.serialize_message(self.next_header(), m);
        self.send_bytes(raw.raw_bytes());
    }

    fn send_v1(&mut self, m: &MavMessage) {
        let mut raw = MAVLinkV1MessageRaw::new();
        raw.serialize_message(self.next_header(), m);
        self.send_bytes(raw.raw_bytes());
    }

    fn command(&mut self, command: MavCmd, p: [f32; 7], target: u8) -> Option<MavResult> {
        self.send(&command_long(command, p, target));
        self.ack_of(command)
    }

    /// The result of the next COMMAND_ACK of `command` (within 1.5 s).
    fn ack_of(&mut self, command: MavCmd) -> Option<MavResult> {
        match self.recv_until(
            Duration::from_millis(1500),
            |m| matches!(m, MavMessage::COMMAND_ACK(a) if a.command == command),
        ) {
            Some(MavMessage::COMMAND_ACK(a)) => Some(a.result),
            _ => None,
        }
    }

    /// Sends a COMMAND_LONG to the vehicle and asserts its acknowledgement.
    #[track_caller]
    fn expect_ack(&mut self, command: MavCmd, p: [f32; 7], result: MavResult) {
        assert_eq!(
            self.command(command, p, 1),
            Some(result),
            "{command:?} {p:?}"
        );
    }

    /// Sets the interval of the message of id `id` with SET_MESSAGE_INTERVAL (us; -1 off, 0
    /// its default) and asserts it is accepted.
    #[track_caller]
    fn set_interval(&mut self, id: f32, interval_us: f32) {
        self.expect_ack(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
            MavResult::MAV_RESULT_ACCEPTED,
        );
    }

    #[track_caller]
    fn arm(&mut self) {
        self.expect_ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            MavResult::MAV_RESULT_ACCEPTED,
        );
    }

    #[track_caller]
    fn disarm(&mut self) {
        self.expect_ack(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [0.0; 7],
            MavResult::MAV_RESULT_ACCEPTED,
        );
    }

    /// Asks for a takeoff to MIS_TAKEOFF_ALT as MAVSDK does (no pitch, yaw or position: NaN)
    /// and asserts it is accepted.
    #[track_caller]
    fn ask_takeoff(&mut self) {
        let nan = f32::NAN;
        self.expect_ack(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, nan, nan, nan, nan],
            MavResult::MAV_RESULT_ACCEPTED,
        );
    }

    /// Arms, takes off and waits (10 s) until the vehicle is more than 0.9 m up.
    #[track_caller]
    fn climb_to_1_m(&mut self) {
        self.arm();
        self.ask_takeoff();
        assert!(
            self.recv_until(
                Duration::from_secs(10),
                |m| matches!(m, MavMessage::LOCAL_POSITION_NED(p) if p.z < -0.9)
            )
            .is_some(),
            "never 0.9 m up"
        );
    }

    /// Asks for `mode` with DO_SET_MODE; its acknowledgement.
    fn set_mode(&mut self, mode: Px4Mode) -> Option<MavResult> {
        self.send(&set_mode_command(mode));
        self.ack_of(MavCmd::MAV_CMD_DO_SET_MODE)
    }

    /// Asks for `mode` with DO_SET_MODE and asserts its acknowledgement.
    #[track_caller]
    fn expect_mode(&mut self, mode: Px4Mode, result: MavResult) {
        assert_eq!(self.set_mode(mode), Some(result), "mode {mode:?}");
    }

    fn param_set(&mut self, name: &str, value: f32, kind: MavParamType) -> Option<f32> {
        let mut id = [0u8; 16];
        id[..name.len()].copy_from_slice(name.as_bytes());
        self.send(&MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: value,
            target_system: 1,
            target_component: 1,
            param_id: id.into(),
            param_type: kind,
        }));
        match self.recv_until(
            Duration::from_secs(2),
            |m| matches!(m, MavMessage::PARAM_VALUE(p) if p.param_id.to_str().ok() == Some(name)),
        ) {
            Some(MavMessage::PARAM_VALUE(p)) => Some(p.param_value),
            _ => None,
        }
    }

    /// Sets an INT32 parameter as PX4 sends it (the bytes of the integer in the float); the
    /// value echoed.
    fn param_set_int32(&mut self, name: &str, value: u32) -> Option<u32> {
        self.param_set(
            name,
            f32::from_bits(value),
            MavParamType::MAV_PARAM_TYPE_INT32,
        )
        .map(f32::to_bits)
    }

    fn mission_upload(&mut self, items: &[MISSION_ITEM_INT_DATA]) -> Option<MavMissionResult> {
        self.plan_upload(items, MavMissionType::MAV_MISSION_TYPE_MISSION)
    }

    /// Uploads the mission `items` and asserts the vehicle's answer.
    #[track_caller]
    fn expect_mission(&mut self, items: &[MISSION_ITEM_INT_DATA], result: MavMissionResult) {
        assert_eq!(self.mission_upload(items), Some(result));
    }

    /// Uploads the plan `items` of `mission_type` and asserts the vehicle's answer.
    #[track_caller]
    fn expect_plan(
        &mut self,
        items: &[MISSION_ITEM_INT_DATA],
        mission_type: MavMissionType,
        result: MavMissionResult,
    ) {
        assert_eq!(
            self.plan_upload(items, mission_type),
            Some(result),
            "{mission_type:?}"
        );
    }

    fn plan_upload(
        &mut self,
        items: &[MISSION_ITEM_INT_DATA],
        mission_type: MavMissionType,
    ) -> Option<MavMissionResult> {
        self.send(&MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: 1,
            target_component: 1,
            mission_type,
            opaque_id: 0,
        }));
        let end = Instant::now() + Duration::from_secs(10);
        while Instant::now() < end {
            match self.recv_until(Duration::from_secs(2), |m| {
                matches!(
                    m,
                    MavMessage::MISSION_REQUEST_INT(_) | MavMessage::MISSION_ACK(_)
                )
            })? {
                MavMessage::MISSION_REQUEST_INT(r) => {
                    let item = items[usize::from(r.seq)].clone();
                    self.send(&MavMessage::MISSION_ITEM_INT(item));
                }
                MavMessage::MISSION_ACK(a) => return Some(a.mavtype),
                _ => {}
            }
        }
        None
    }

    /// Keeps sending `m` (as an offboard client streams its setpoints, one every `every` at
    /// most) while waiting up to 3 s for a heartbeat; the heartbeat.
    #[track_caller]
    fn heartbeat_streaming(&mut self, m: &MavMessage, every: Duration) -> HEARTBEAT_DATA {
        let end = Instant::now() + Duration::from_secs(3);
        let mut heartbeat = None;
        while Instant::now() < end && heartbeat.is_none() {
            self.send(m);
            heartbeat = next!(self, every, HEARTBEAT);
        }
        heartbeat.expect("no heartbeat")
    }

    /// Stops with SIGINT (Ctrl-C) and returns the binary's stdout.
    fn stop(mut self) -> String {
        interrupt(&self.child);
        let mut out = String::new();
        if let Some(stdout) = self.child.stdout.take() {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                out.push_str(&line);
                out.push('\n');
            }
        }
        let end = Instant::now() + Duration::from_secs(10);
        while Instant::now() < end {
            if let Ok(Some(status)) = self.child.try_wait() {
                assert!(status.success(), "exit status {status}: {out}");
                return out;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        panic!("the SITL did not stop on Ctrl-C: {out}");
    }
}

fn item(
    seq: u16,
    command: MavCmd,
    frame: MavFrame,
    x: i32,
    y: i32,
    z: f32,
) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        seq,
        command,
        frame,
        x,
        y,
        z,
        target_system: 1,
        target_component: 1,
        autocontinue: 1,
        mission_type: MavMissionType::MAV_MISSION_TYPE_MISSION,
        ..Default::default()
    }
}

fn named_value(s: &mut Sitl, name: &str) -> Option<f32> {
    match s.recv_until(
        Duration::from_secs(5),
        |m| matches!(m, MavMessage::NAMED_VALUE_FLOAT(v) if v.name.to_str().ok() == Some(name)),
    ) {
        Some(MavMessage::NAMED_VALUE_FLOAT(v)) => Some(v.value),
        _ => None,
    }
}

#[test]
fn sitl_speaks_as_a_px4_octorotor_and_answers_mavlink_1_requests_in_mavlink_2() {
    let mut s = Sitl::start(4.0, "identity");
    let hb = next!(s, Duration::from_secs(3), HEARTBEAT).expect("no HEARTBEAT");
    assert_eq!(hb.mavtype, MavType::MAV_TYPE_OCTOROTOR);
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert!(hb
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED));
    assert_eq!(hb.custom_mode, 50593792, "AUTO.LOITER (hold) after boot");
    // A MAVLink 1 request, as pymavlink sends before it has seen MAVLink 2.
    s.send_v1(&request_message(148.0));
    let v = next!(s, Duration::from_secs(2), AUTOPILOT_VERSION).expect("no AUTOPILOT_VERSION");
    for c in [
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_RALLY,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
        MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    ] {
        assert!(v.capabilities.contains(c), "{c:?}");
    }
    // Home, origin and the local position of a vehicle on the ground at the origin.
    let p = next!(s, Duration::from_secs(2), LOCAL_POSITION_NED).expect("no LOCAL_POSITION_NED");
    assert!(
        p.x.abs() < 0.05 && p.y.abs() < 0.05 && p.z.abs() < 0.05,
        "{p:?}"
    );
    assert!(next!(s, Duration::from_secs(6), HOME_POSITION).is_some());
    assert!(next!(s, Duration::from_secs(6), GPS_GLOBAL_ORIGIN).is_some());
    // SET_MESSAGE_INTERVAL: ATTITUDE off, then back to its default.
    s.set_interval(30.0, -1.0);
    s.read_for(Duration::from_millis(300));
    assert!(
        next!(s, Duration::from_secs(1), ATTITUDE).is_none(),
        "ATTITUDE was switched off"
    );
    s.set_interval(30.0, 0.0);
    assert!(next!(s, Duration::from_secs(1), ATTITUDE).is_some());
    let out = s.stop();
    assert!(out.contains("loop timing json:"), "{out}");
}

#[test]
fn bad_input_is_refused_or_ignored_and_nothing_accepted_is_lost() {
    let mut s = Sitl::start(4.0, "badinput");
    // Malformed frames: random bytes, a truncated frame, a frame with a broken checksum, a
    // valid frame of an unknown message id.
    let mut rng = 0x1234_5678_u64;
    let mut noise = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng as u8
    };
    for _ in 0..50 {
        let junk: Vec<u8> = (0..(16 + usize::from(noise()))).map(|_| noise()).collect();
        s.send_bytes(&junk);
    }
    let good = gcs_frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    s.send_bytes(&good[..good.len() / 2]);
    let mut bad_crc = good.clone();
    let n = bad_crc.len();
    bad_crc[n - 1] ^= 0xff;
    s.send_bytes(&bad_crc);
    let mut unknown = good.clone();
    unknown[7] = 0x60; // message id 0xEA60 = 60000 (no such message)
    unknown[8] = 0xEA;
    s.send_bytes(&unknown);

    // A command for another system gets no answer and changes nothing.
    assert_eq!(
        s.command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            7
        ),
        None
    );
    let hb = next!(s, Duration::from_secs(3), HEARTBEAT).expect("no HEARTBEAT");
    assert!(!hb
        .base_mode
        .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED));

    // A command id no dialect knows: MAV_RESULT_UNSUPPORTED, with the id echoed.
    let mut bytes = gcs_frame(&command_long(MavCmd::MAV_CMD_NAV_WAYPOINT, [0.0; 7], 1));
    // COMMAND_LONG trims its zero params: rebuild a full payload with command 31999.
    let mut payload = vec![0u8; 33];
    payload[28..30].copy_from_slice(&31999u16.to_le_bytes());
    payload[30] = 1;
    payload[31] = 1;
    bytes.truncate(10);
    bytes[1] = payload.len() as u8;
    bytes.extend_from_slice(&payload);
    let crc = mavlink::calculate_crc(
        &bytes[1..],
        <COMMAND_LONG_DATA as mavlink::MessageData>::EXTRA_CRC,
    );
    bytes.extend_from_slice(&crc.to_le_bytes());
    s.send_bytes(&bytes);
    let mut got_unsupported = false;
    let end = Instant::now() + Duration::from_secs(2);
    while Instant::now() < end && !got_unsupported {
        let mut buf = [0u8; 512];
        if let Ok((n, _)) = s.sock.recv_from(&mut buf) {
            // id 77 COMMAND_ACK with command 31999 (the dialect cannot decode it: read the bytes).
            if n > 14
                && buf[0] == 0xFD
                && buf[7] == 77
                && u16::from_le_bytes([buf[10], buf[11]]) == 31999
            {
                assert_eq!(buf[12], MavResult::MAV_RESULT_UNSUPPORTED as u8);
                got_unsupported = true;
            }
        }
    }
    assert!(got_unsupported, "unknown command not refused");

    // Parameters out of range, NaN, of the wrong type: the old value echoed.
    let real32 = MavParamType::MAV_PARAM_TYPE_REAL32;
    let old = s.param_set("MIS_TAKEOFF_ALT", 1.0, real32).unwrap();
    for (value, kind) in [
        (1e9, real32),
        (f32::NAN, real32),
        (3.0, MavParamType::MAV_PARAM_TYPE_UINT8),
    ] {
        assert_eq!(
            s.param_set("MIS_TAKEOFF_ALT", value, kind),
            Some(old),
            "{value} {kind:?}"
        );
    }
    assert!(s.status_text("refused", Duration::from_secs(2)).is_some());
    // An INT32 parameter set as ArduPilot encodes it (REAL32, the plain float: MAVProxy after
    // param.pck) is refused unless whole and in range (1: refused as an action), then taken
    // and echoed INT32 bytewise (last: an accepted set is announced again 100 ms later).
    let int32 = |s: &mut Sitl, v: f32| s.param_set("COM_LOW_BAT_ACT", v, real32).map(f32::to_bits);
    for refused in [2.5, f32::NAN, 1e9, -1.0, 1.0] {
        assert_eq!(int32(&mut s, refused), Some(3), "{refused}");
    }
    assert_eq!(int32(&mut s, 2.0), Some(2));

    // Missions with a NaN coordinate and with an unknown command.
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT;
    let nan = [
        item(0, MavCmd::MAV_CMD_NAV_TAKEOFF, rel, 0, 0, 1.0),
        item(
            1,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            rel,
            473977420,
            85455940,
            f32::NAN,
        ),
    ];
    s.expect_mission(&nan, MavMissionResult::MAV_MISSION_INVALID_PARAM7);
    let jump = [action_item(0, MavCmd::MAV_CMD_DO_JUMP, 0.0)];
    // DO_JUMP is flown now, as PX4 flies it (issue 11).
    s.expect_mission(&jump, MavMissionResult::MAV_MISSION_ACCEPTED);
    // A mode that does not exist.
    s.expect_mode((42, 0), MavResult::MAV_RESULT_DENIED);

    // Nothing accepted is lost: 40 reads by index mixed with garbage all get their answer.
    let mut answered = std::collections::BTreeSet::new();
    for i in 0..40i16 {
        s.send_bytes(&[0xFD, 0x09, 0x00, 0x00]);
        s.send(&param_read(i));
    }
    let end = Instant::now() + Duration::from_secs(5);
    while Instant::now() < end && answered.len() < 40 {
        if let Some((_, MavMessage::PARAM_VALUE(p))) = s.recv() {
            answered.insert(p.param_index);
        }
    }
    assert_eq!(answered.len(), 40, "{answered:?}");
    // And the vehicle still flies: valid commands after all that.
    assert_eq!(s.param_set("MIS_TAKEOFF_ALT", 1.25, real32), Some(1.25));
    s.arm();
    s.disarm();
    let st = next!(s, Duration::from_secs(3), SYS_STATUS).expect("no SYS_STATUS");
    assert!(st.errors_comm > 0, "malformed input is counted");
    s.stop();
}

/// Overruns allowed during the 10 s flood: 50, 2 % of its 2500 steps. (An overrun is a step
/// that started a full control period or more after its scheduled time, or computed for a
/// period or longer.) The SITL gives its loop real-time (FIFO) priority where the OS allows it;
/// on a quiet host the flood then causes none (measured: 0, wake-up jitter p99 45 us). This
/// shared VM's host now and then stalls the whole guest for ~20 ms whatever runs in it (runs
/// of this test measured 0, 4, 17, 26 late steps); a loop blocked by the flood's I/O would be
/// late on hundreds or thousands.
const FLOOD_OVERRUN_TOLERANCE: f32 = 50.0;

/// Above this share of CPU time taken by the hypervisor ("steal", /proc/stat) during the flood,
/// the VM itself was descheduled and wake-up lateness says nothing about the stack: it is
/// reported, not judged (the loop's own compute time is judged always). Measured on this
/// shared 2-core VM: 9-11 % steal is its normal (0 overruns); at 54 % steal, 667 overruns.
const MAX_HOST_STEAL: f64 = 0.20;

/// (steal, total) CPU ticks of the machine, from /proc/stat.
fn cpu_ticks() -> Option<(u64, u64)> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let line = stat.lines().next()?;
    let v: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    Some((*v.get(7)?, v.iter().take(8).sum()))
}

/// A number field of the loop timing JSON summary.
fn json_field(json: &str, key: &str) -> Option<f64> {
    let v: serde_json::Value = serde_json::from_str(json).ok()?;
    v.get(key)?.as_f64()
}

#[test]
fn a_flood_of_10000_messages_per_second_for_10_s_leaves_the_control_loop_on_time() {
    let mut s = Sitl::start(1.0, "flood");
    let before = named_value(&mut s, "LOOP_OVR").expect("loop timing over MAVLink");
    // Pre-serialised traffic: heartbeats, parameter reads, unknown-id frames and garbage.
    let heartbeat = gcs_frame(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
    let mut unknown = heartbeat.clone();
    unknown[7] = 0x61;
    unknown[8] = 0xEA;
    let frames: Vec<Vec<u8>> = vec![
        heartbeat,
        unknown,
        vec![0xFE, 0x05, 0x00, 0x01, 0x02, 0x03, 0x04],
        gcs_frame(&param_read(3)),
    ];
    let peer = s.peer.unwrap();
    let flood = UdpSocket::bind("127.0.0.1:0").unwrap();
    let ticks_before = cpu_ticks();
    let start = Instant::now();
    let mut sent = 0u64;
    // 10,000 per second for 10 s, in bursts of 100 every 10 ms, on a schedule (no drift).
    for burst in 0..1000u64 {
        let due = start + Duration::from_millis(10 * burst);
        while Instant::now() < due {
            std::hint::spin_loop();
            std::thread::yield_now();
        }
        for k in 0..100 {
            let f = &frames[(k % frames.len() as u64 as usize) % frames.len()];
            let _ = flood.send_to(f, peer);
            sent += 1;
        }
        // Keep our own socket drained so replies do not pile up.
        if burst % 10 == 0 {
            while s.sock.set_nonblocking(true).is_ok() && s.sock.recv_from(&mut [0u8; 2048]).is_ok()
            {
            }
            s.sock.set_nonblocking(false).unwrap();
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    let steal = match (ticks_before, cpu_ticks()) {
        (Some((s0, t0)), Some((s1, t1))) if t1 > t0 => (s1 - s0) as f64 / (t1 - t0) as f64,
        _ => 0.0,
    };
    assert_eq!(sent, 100_000);
    assert!(elapsed < 11.0, "the flood itself took {elapsed} s");
    // Still answering during and after the flood.
    s.expect_ack(
        MavCmd::MAV_CMD_REQUEST_MESSAGE,
        [148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        MavResult::MAV_RESULT_ACCEPTED,
    );
    let after = named_value(&mut s, "LOOP_OVR").expect("loop timing over MAVLink");
    let j99 = named_value(&mut s, "LOOP_J99").unwrap_or(f32::NAN);
    let out = s.stop();
    let json = out
        .lines()
        .find_map(|l| l.strip_prefix("loop timing json: "))
        .expect("timing summary")
        .to_string();
    eprintln!("flood: {sent} messages in {elapsed:.2} s; host steal {:.1} %; overruns before {before}, after {after}; window jitter p99 {j99} us; whole run {json}", 100.0 * steal);
    // The loop's own work stays far inside its 4 ms period whatever the host does.
    let compute_p99 = json_field(&json, "compute_p99_us").expect("compute p99");
    assert!(
        compute_p99 < 1000.0,
        "control step p99 {compute_p99} us: {json}"
    );
    if steal > MAX_HOST_STEAL {
        eprintln!(
            "host steal {:.1} % during the flood: the VM was descheduled, {} late wake-ups not judged",
            100.0 * steal,
            after - before
        );
    } else {
        assert!(
            after - before <= FLOOD_OVERRUN_TOLERANCE,
            "{} overruns during the flood (host steal {:.1} %): {json}",
            after - before,
            100.0 * steal
        );
    }
}

#[test]
fn message_targets_are_typed() {
    // Guards the dialect assumption the bridge relies on: commands carry a target.
    let m = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        target_system: 7,
        ..Default::default()
    });
    assert_eq!(m.target_system_id(), Some(7));
}

#[test]
fn a_tcp_server_link_serves_a_client_with_the_crates_tokio_transport() {
    let _one = one_at_a_time();
    let dir = TempDir::new("tcp");
    let mut child = Command::new(env!("CARGO_BIN_EXE_octoftc"))
        .args([
            "sitl",
            "--speed",
            "4",
            "--no-logs",
            "--duration",
            "60",
            "--mavlink",
            "tcpin:127.0.0.1:0",
            "--state-dir",
        ])
        .arg(&dir.0)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let local = lines
        .by_ref()
        .take(10)
        .map_while(Result::ok)
        .find_map(|l| {
            l.split("(local ")
                .nth(1)
                .map(|r| r.trim_end_matches(')').to_string())
        })
        .expect("the banner names the TCP port");
    let stream = std::net::TcpStream::connect(&local).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let mut reader = mavlink::MavlinkReader::new(stream);
    let end = Instant::now() + Duration::from_secs(10);
    let mut heartbeat = false;
    while Instant::now() < end && !heartbeat {
        if let Ok((h, MavMessage::HEARTBEAT(hb))) = reader.read_any_message::<MavMessage>() {
            assert_eq!((h.system_id, h.component_id), (1, 1));
            assert_eq!(hb.mavtype, MavType::MAV_TYPE_OCTOROTOR);
            heartbeat = true;
        }
    }
    interrupt(&child);
    let _ = child.wait();
    assert!(heartbeat, "no heartbeat over TCP");
}

#[test]
fn parameters_export_and_import_as_qgroundcontrol_files_and_persist() {
    let _one = one_at_a_time();
    let dir = TempDir::new("params");
    std::fs::create_dir_all(&dir.0).unwrap();
    let file = dir.0.join("exported.params");
    let state_dir = ["--state-dir", dir.0.to_str().unwrap()];
    let run = |args: &[&str]| {
        let out = common::octoftc(&[&["sitl"], args, &state_dir].concat());
        assert!(out.status.success(), "{}", common::stderr(&out));
    };
    run(&["--export-params", file.to_str().unwrap()]);
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.starts_with("# Onboard parameters"), "{text}");
    assert!(text.contains("\tFDI_DROP_RATIO\t0.8"), "{text}");
    let edited = text
        .replace("\tFDI_DROP_RATIO\t0.8", "\tFDI_DROP_RATIO\t0.7")
        .replace("\tMIS_TAKEOFF_ALT\t2.5\t", "\tMIS_TAKEOFF_ALT\tnan\t");
    std::fs::write(&file, edited).unwrap();
    // Import (the NaN line is refused, the rest applied), run briefly, and it persists.
    run(&[
        "--import-params",
        file.to_str().unwrap(),
        "--duration",
        "0.2",
        "--no-logs",
        "--mavlink",
        "udpout:127.0.0.1:9",
    ]);
    let saved = std::fs::read_to_string(dir.0.join("parameters.params")).unwrap();
    assert!(
        saved.contains("\tFDI_DROP_RATIO\t0.699999988079071"),
        "{saved}"
    );
    assert!(saved.contains("\tMIS_TAKEOFF_ALT\t2.5\t"), "{saved}");
}

#[test]
#[allow(deprecated)] // MISSION_SET_CURRENT: QGroundControl and older clients still send it.
fn offboard_setpoints_fly_the_vehicle_and_set_current_and_change_speed_are_confirmed() {
    let mut s = Sitl::start(4.0, "offboard");
    // MISSION_SET_CURRENT is confirmed by MISSION_CURRENT with that item.
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT;
    let items = [
        item(0, MavCmd::MAV_CMD_NAV_TAKEOFF, rel, 0, 0, 1.0),
        item(
            1,
            MavCmd::MAV_CMD_NAV_WAYPOINT,
            rel,
            473977420,
            85455940,
            1.0,
        ),
        item(2, MavCmd::MAV_CMD_NAV_LAND, rel, 0, 0, 0.0),
    ];
    s.expect_mission(&items, MavMissionResult::MAV_MISSION_ACCEPTED);
    s.send(&MavMessage::MISSION_SET_CURRENT(MISSION_SET_CURRENT_DATA {
        seq: 2,
        target_system: 1,
        target_component: 1,
    }));
    assert!(s
        .recv_until(
            Duration::from_secs(3),
            |m| matches!(m, MavMessage::MISSION_CURRENT(c) if c.seq == 2 && c.total == 3)
        )
        .is_some());
    s.expect_ack(
        MavCmd::MAV_CMD_DO_SET_MISSION_CURRENT,
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        MavResult::MAV_RESULT_ACCEPTED,
    );
    assert!(s
        .recv_until(
            Duration::from_secs(3),
            |m| matches!(m, MavMessage::MISSION_CURRENT(c) if c.seq == 1)
        )
        .is_some());
    s.expect_ack(
        MavCmd::MAV_CMD_DO_CHANGE_SPEED,
        [1.0, 0.5, -1.0, 0.0, 0.0, 0.0, 0.0],
        MavResult::MAV_RESULT_ACCEPTED,
    );
    s.expect_ack(
        MavCmd::MAV_CMD_DO_CHANGE_SPEED,
        [1.0, 50.0, -1.0, 0.0, 0.0, 0.0, 0.0],
        MavResult::MAV_RESULT_DENIED,
    );
    // Offboard: setpoints first (refused without), then the mode, then the vehicle follows.
    s.arm();
    s.expect_mode(OFFBOARD, MavResult::MAV_RESULT_DENIED);
    let setpoint = local_position_target([0.0, 0.0, -0.8]);
    for _ in 0..5 {
        s.send(&setpoint);
        s.read_for(Duration::from_millis(30));
    }
    s.expect_mode(OFFBOARD, MavResult::MAV_RESULT_ACCEPTED);
    let end = Instant::now() + Duration::from_secs(20);
    let mut reached = false;
    while Instant::now() < end && !reached {
        s.send(&setpoint);
        if let Some(p) = next!(s, Duration::from_millis(60), LOCAL_POSITION_NED) {
            reached = (p.z + 0.8).abs() < 0.05 && p.x.abs() < 0.1 && p.y.abs() < 0.1;
        }
    }
    assert!(reached, "did not reach the offboard setpoint");
    // Still in offboard: the setpoints keep streaming while we wait for a heartbeat, as an
    // offboard client's must (a pause longer than COM_OF_LOSS_T, 1 s of wall time, rightly
    // drops the vehicle to Hold).
    let hb = s.heartbeat_streaming(&setpoint, Duration::from_millis(60));
    assert_eq!(hb.custom_mode, 393216, "OFFBOARD");
    s.stop();
}

#[test]
fn a_setpoint_sent_right_before_the_offboard_mode_command_counts_20_times_of_20() {
    // MAVSDK's offboard.start() sends one setpoint and DO_SET_MODE(OFFBOARD) in the same
    // millisecond: the setpoint must reach the loop before the mode command does.
    let mut s = Sitl::start(8.0, "offboard-race");
    s.climb_to_1_m();
    // Setpoints go stale after COM_OF_LOSS_T of wall time: 0.1 s, so that each round is short.
    let v = s.param_set("COM_OF_LOSS_T", 0.1, MavParamType::MAV_PARAM_TYPE_REAL32);
    assert_eq!(v, Some(0.1));
    let setpoint = local_position_target([0.0, 0.0, -1.0]);
    let mut accepted = 0;
    for _ in 0..20 {
        // Hold, then longer than COM_OF_LOSS_T (0.1 s of wall time here) without a setpoint:
        // only the one sent next can make the mode command fresh.
        s.expect_mode(HOLD, MavResult::MAV_RESULT_ACCEPTED);
        s.read_for(Duration::from_millis(150));
        s.send(&setpoint);
        if s.set_mode(OFFBOARD) == Some(MavResult::MAV_RESULT_ACCEPTED) {
            accepted += 1;
        }
    }
    assert_eq!(accepted, 20);
    s.stop();
}

#[test]
fn a_runaway_offboard_setpoint_stays_in_the_envelope_hold_stops_it_and_a_nan_disarm_is_refused() {
    let mut s = Sitl::start(8.0, "runaway");
    // A lab-sized fence (the defaults, 600 m and 120 m, are out of reach in 60 s at the
    // envelope's speeds): the clamp at the fence is what is measured.
    // And a lab's envelope: 2 m/s across, 1 m/s up (the defaults are PX4's 3 m/s up and 8 m/s).
    for (name, v) in [
        ("GF_MAX_HOR_DIST", 50.0),
        ("GF_MAX_VER_DIST", 20.0),
        ("MPC_XY_VEL_MAX", 2.0),
        ("MPC_Z_VEL_MAX_UP", 1.0),
    ] {
        let echo = s.param_set(name, v, MavParamType::MAV_PARAM_TYPE_REAL32);
        assert_eq!(echo, Some(v), "{name}");
    }
    s.climb_to_1_m();
    // The runaway: 10 km up and 1e30 m away, in one setpoint.
    let setpoint = local_position_target([1e30, 1e30, -10_000.0]);
    for _ in 0..5 {
        s.send(&setpoint);
        s.read_for(Duration::from_millis(20));
    }
    // The mode command's ACK is read in the loop below, with the STATUSTEXT that follows it.
    s.send(&set_mode_command(OFFBOARD));
    let mut offboard_ack = None;
    // 60 s of vehicle time streaming it (7.5 s at speed 8): climb 1 m/s and 2 m/s across at
    // most (MPC_Z_VEL_MAX_UP, MPC_XY_VEL_MAX), never beyond GF_MAX_HOR_DIST 50 m and
    // GF_MAX_VER_DIST 20 m (each with a metre of slack for the tracking error).
    let end = Instant::now() + Duration::from_millis(7500);
    let (mut far, mut high) = (0.0f32, 0.0f32);
    let mut track: Vec<(u32, f32, f32, f32)> = Vec::new();
    let mut clamped_said = 0;
    let mut last = None;
    while Instant::now() < end {
        s.send(&setpoint);
        let end_step = Instant::now() + Duration::from_millis(40);
        while let Some(m) =
            s.recv_until(end_step.saturating_duration_since(Instant::now()), |_| true)
        {
            match m {
                MavMessage::LOCAL_POSITION_NED(p) => {
                    track.push((p.time_boot_ms, p.x, p.y, p.z));
                    far = far.max(p.x.hypot(p.y));
                    high = high.max(-p.z);
                    last = Some(p);
                }
                MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("").contains("clamped") => {
                    clamped_said += 1;
                }
                MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_DO_SET_MODE => {
                    offboard_ack = Some(a.result);
                }
                _ => {}
            }
        }
    }
    // Speeds over each second of vehicle time (the estimate's velocity is noisy sample by
    // sample; a user checks the distance flown).
    let (mut top_xy, mut top_up) = (0.0f32, 0.0f32);
    for (i, a) in track.iter().enumerate() {
        if let Some(b) = track[i..].iter().find(|b| b.0 >= a.0 + 1000) {
            let dt = (b.0 - a.0) as f32 / 1000.0;
            top_xy = top_xy.max((b.1 - a.1).hypot(b.2 - a.2) / dt);
            top_up = top_up.max(-(b.3 - a.3) / dt);
        }
    }
    assert_eq!(offboard_ack, Some(MavResult::MAV_RESULT_ACCEPTED));
    assert!(top_xy < 2.0 * 1.1, "horizontal speed {top_xy} m/s");
    assert!(top_up < 1.0 * 1.1, "climb rate {top_up} m/s");
    assert!(
        top_xy > 1.5,
        "it should have flown at the limit: {top_xy} m/s"
    );
    assert!(
        far < 51.0 && high < 21.0,
        "reached {far} m out, {high} m up"
    );
    assert!(
        high > 10.0,
        "it should have climbed towards the fence: {high} m"
    );
    assert_eq!(clamped_said, 1, "the clamp is said once");
    // A force-disarm with a NaN action is refused: the motors keep running.
    s.expect_ack(
        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        [f32::NAN, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        MavResult::MAV_RESULT_DENIED,
    );
    // Hold (PX4 AUTO.LOITER): the vehicle stops where it is, within a bounded distance.
    s.expect_mode(HOLD, MavResult::MAV_RESULT_ACCEPTED);
    let at_hold = last.expect("positions were streamed");
    let end = Instant::now() + Duration::from_secs(3);
    let mut after = at_hold.clone();
    while Instant::now() < end {
        if let Some(p) = next!(s, Duration::from_millis(100), LOCAL_POSITION_NED) {
            after = p;
        }
    }
    let moved = ((after.x - at_hold.x).powi(2)
        + (after.y - at_hold.y).powi(2)
        + (after.z - at_hold.z).powi(2))
    .sqrt();
    assert!(moved < 3.0, "moved {moved} m after Hold");
    assert!(
        after.vx.hypot(after.vy) < 0.3 && after.vz.abs() < 0.3,
        "{after:?}"
    );
    let hb = next!(s, Duration::from_secs(2), HEARTBEAT).expect("no heartbeat");
    assert!(
        hb.base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
        "still armed after the NaN disarm"
    );
    s.stop();
}

#[test]
fn a_sitl_speed_too_slow_to_stop_or_too_fast_is_refused_with_exit_code_2() {
    // `--speed 1e-300` used to start a loop whose first wait outlasted every signal.
    for speed in ["1e-300", "0.001", "0", "-1", "NaN", "1e9"] {
        let out = common::octoftc(&["sitl", "--no-logs", &format!("--speed={speed}")]);
        let err = common::stderr(&out);
        assert_eq!(out.status.code(), Some(2), "--speed {speed}: {err}");
        assert!(
            err.contains("--speed must be in [0.01, 1000]"),
            "--speed {speed}: {err}"
        );
    }
}

/// Vehicle time of a message that carries one, ms.
fn vehicle_ms(m: &MavMessage) -> Option<u32> {
    match m {
        MavMessage::ATTITUDE(a) => Some(a.time_boot_ms),
        MavMessage::GLOBAL_POSITION_INT(g) => Some(g.time_boot_ms),
        MavMessage::LOCAL_POSITION_NED(p) => Some(p.time_boot_ms),
        _ => None,
    }
}

/// PX4's AUTO.RTL in HEARTBEAT.custom_mode.
const AUTO_RTL: u32 = custom_mode(RTL);

/// A GCS heartbeat (QGroundControl's and MAVSDK's are of MAV_TYPE_GCS).
fn gcs_heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
        ..Default::default()
    })
}

/// At `speed`: a 1 Hz heartbeat on the wall clock never trips the datalink failsafe (5 s in
/// the air), and silence trips it within COM_DL_LOSS_T (2 s) of wall time, said once, then
/// AUTO.RTL; a heartbeat again is "datalink regained". Returns the wall seconds of silence.
fn datalink_loss_on_the_wall_clock(speed: f64, name: &str) -> f64 {
    let mut s = Sitl::start(speed, name);
    let hb = gcs_heartbeat();
    s.send(&hb);
    // COM_DL_LOSS_T set over MAVLink (INT32, bytewise); NAV_DLL_ACT 5 (terminate) is refused
    // and the default 2, return to launch, stays.
    let loss_s = 2.0;
    assert_eq!(
        s.param_set_int32("COM_DL_LOSS_T", 2),
        Some(2),
        "INT32, bytewise"
    );
    assert_eq!(
        s.param_set_int32("NAV_DLL_ACT", 5),
        Some(2),
        "NAV_DLL_ACT 5 refused"
    );
    s.send(&hb);
    s.arm();
    s.send(&hb);
    s.ask_takeoff();
    // Climb, then 5 s at 1 m, a heartbeat every wall second (as a ground station sends it).
    let mut last_hb = Instant::now();
    let mut up_since = None;
    let end = Instant::now() + Duration::from_secs(40);
    while Instant::now() < end && up_since.is_none_or(|t: Instant| t.elapsed().as_secs() < 5) {
        if last_hb.elapsed() >= Duration::from_secs(1) {
            s.send(&hb);
            last_hb = Instant::now();
        }
        let Some((_, m)) = s.recv() else { continue };
        match &m {
            MavMessage::GLOBAL_POSITION_INT(g) if g.relative_alt > 900 => {
                up_since.get_or_insert_with(Instant::now);
            }
            MavMessage::STATUSTEXT(t) => {
                let text = t.text.to_str().unwrap_or("");
                assert!(
                    !text.contains("datalink"),
                    "speed {speed}, with heartbeats: {text}"
                );
            }
            _ => {}
        }
    }
    assert!(up_since.is_some(), "never reached 1 m");
    // Silence: NAV_DLL_ACT after COM_DL_LOSS_T of wall time, said once; then AUTO.RTL.
    let mut said = Vec::new();
    let mut rtl = None;
    let end = Instant::now() + Duration::from_secs(10);
    while Instant::now() < end && rtl.is_none_or(|t: Instant| t.elapsed().as_millis() < 500) {
        let Some((_, m)) = s.recv() else { continue };
        match &m {
            MavMessage::STATUSTEXT(t) => {
                let text = t.text.to_str().unwrap_or("").to_string();
                if text.contains("datalink") {
                    said.push((last_hb.elapsed().as_secs_f64(), t.severity, text));
                }
            }
            MavMessage::HEARTBEAT(h) if h.custom_mode == AUTO_RTL => {
                rtl.get_or_insert_with(Instant::now);
            }
            _ => {}
        }
    }
    let [(silent_s, severity, text)] = &said[..] else {
        panic!("speed {speed}: said once: {said:?}")
    };
    assert_eq!(text, "datalink lost: returning to launch");
    assert_eq!(*severity, MavSeverity::MAV_SEVERITY_CRITICAL);
    assert!(rtl.is_some(), "never in AUTO.RTL");
    // The heartbeat reached the loop within a step of being sent; the text leaves at once.
    assert!(
        (loss_s - 0.05..loss_s + 0.3).contains(silent_s),
        "speed {speed}: declared after {silent_s} s of wall time without a heartbeat"
    );
    // The link comes back: said; the vehicle keeps returning (the operator changes the mode).
    s.send(&hb);
    let regained = s.recv_until(
        Duration::from_secs(3),
        |m| matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str().unwrap_or("") == "datalink regained"),
    );
    assert!(regained.is_some(), "regaining not said");
    assert!(s.wait_mode(RTL, Duration::from_secs(3)), "not returning");
    s.stop();
    *silent_s
}

#[test]
fn datalink_loss_at_speed_10_is_timed_on_the_wall_clock_a_1_hz_heartbeat_holds_it() {
    // Before: timed on vehicle time, a 1 Hz heartbeat was 0.1 Hz to the vehicle and tripped
    // COM_DL_LOSS_T at once (the flapping RTL).
    let silent = datalink_loss_on_the_wall_clock(10.0, "datalink-10");
    eprintln!(
        "speed 10: datalink loss declared {silent:.3} s of wall time after the last heartbeat"
    );
}

#[test]
fn datalink_loss_at_speed_half_is_timed_on_the_wall_clock() {
    // Before: COM_DL_LOSS_T of vehicle time was twice as long on the wall at speed 0.5.
    let silent = datalink_loss_on_the_wall_clock(0.5, "datalink-half");
    eprintln!(
        "speed 0.5: datalink loss declared {silent:.3} s of wall time after the last heartbeat"
    );
}

/// The origin's latitude/longitude (PX4's SITL home) moved `north_m`, `east_m`, as 1e7 integers.
fn geo(north_m: f64, east_m: f64) -> (i32, i32) {
    let (lat0, lon0) = (47.397742_f64, 8.545594_f64);
    let lat = lat0 + north_m / 111_195.0;
    let lon = lon0 + east_m / (111_195.0 * lat0.to_radians().cos());
    ((lat * 1e7).round() as i32, (lon * 1e7).round() as i32)
}

fn plan_item(
    seq: u16,
    command: MavCmd,
    mission_type: MavMissionType,
    (x, y): (i32, i32),
    param1: f32,
) -> MISSION_ITEM_INT_DATA {
    MISSION_ITEM_INT_DATA {
        param1,
        mission_type,
        ..item(seq, command, MavFrame::MAV_FRAME_GLOBAL_INT, x, y, 0.0)
    }
}

/// A mission that takes off to 1 m and flies to `(lat, lon)` (1e7), 1 m above home.
fn take_off_and_fly_to((lat, lon): (i32, i32)) -> [MISSION_ITEM_INT_DATA; 2] {
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
    [
        item(0, MavCmd::MAV_CMD_NAV_TAKEOFF, rel, 0, 0, 1.0),
        item(1, MavCmd::MAV_CMD_NAV_WAYPOINT, rel, lat, lon, 1.0),
    ]
}

/// A mission item of `command` that is no place (MAV_FRAME_MISSION), `z` its param 7.
fn action_item(seq: u16, command: MavCmd, z: f32) -> MISSION_ITEM_INT_DATA {
    item(seq, command, MavFrame::MAV_FRAME_MISSION, 0, 0, z)
}

/// Downloads the plan of `mission_type` (MISSION_REQUEST_LIST, then MISSION_REQUEST_INT each).
fn plan_download(s: &mut Sitl, mission_type: MavMissionType) -> Vec<MISSION_ITEM_INT_DATA> {
    s.send(&MavMessage::MISSION_REQUEST_LIST(
        MISSION_REQUEST_LIST_DATA {
            target_system: 1,
            target_component: 1,
            mission_type,
        },
    ));
    let c = next!(s, Duration::from_secs(2), MISSION_COUNT).expect("no MISSION_COUNT");
    assert_eq!(c.mission_type, mission_type);
    (0..c.count)
        .map(|seq| {
            s.send(&MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                seq,
                target_system: 1,
                target_component: 1,
                mission_type,
            }));
            match s.recv_until(
                Duration::from_secs(2),
                |m| matches!(m, MavMessage::MISSION_ITEM_INT(i) if i.seq == seq),
            ) {
                Some(MavMessage::MISSION_ITEM_INT(i)) => i,
                _ => panic!("no item {seq}"),
            }
        })
        .collect()
}

#[test]
fn a_mission_with_a_camera_item_and_a_do_jump_uploads_and_flies() {
    let mut s = Sitl::start(4.0, "jump");
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
    let (n1, e1) = geo(1.0, 0.0);
    let (n0, e0) = geo(0.0, 0.0);
    // Back to item 1, once.
    let jump = MISSION_ITEM_INT_DATA {
        param1: 1.0,
        param2: 1.0,
        ..action_item(4, MavCmd::MAV_CMD_DO_JUMP, 0.0)
    };
    let mut yawed = item(3, MavCmd::MAV_CMD_NAV_WAYPOINT, rel, n0, e0, 1.0);
    yawed.param4 = f32::NAN;
    let items = [
        item(0, MavCmd::MAV_CMD_NAV_TAKEOFF, rel, 0, 0, 1.0),
        item(1, MavCmd::MAV_CMD_NAV_WAYPOINT, rel, n1, e1, 1.0),
        action_item(2, MavCmd::MAV_CMD_IMAGE_START_CAPTURE, f32::NAN),
        yawed,
        jump,
        item(5, MavCmd::MAV_CMD_NAV_LAND, rel, 0, 0, 0.0),
    ];
    s.expect_mission(&items, MavMissionResult::MAV_MISSION_ACCEPTED);
    s.arm();
    s.expect_mode(MISSION, MavResult::MAV_RESULT_ACCEPTED);
    let mut reached = Vec::new();
    let end = Instant::now() + Duration::from_secs(60);
    while Instant::now() < end && !reached.contains(&5) {
        if let Some(r) = next!(s, Duration::from_millis(500), MISSION_ITEM_REACHED) {
            reached.push(r.seq);
        }
    }
    assert_eq!(
        reached,
        [0, 1, 2, 3, 1, 2, 3, 5],
        "the loop once more, the camera skipped"
    );
    s.stop();
}

#[test]
fn a_fence_uploads_downloads_and_refuses_mission_items_it_excludes() {
    let mut s = Sitl::start(4.0, "fence");
    let fence = MavMissionType::MAV_MISSION_TYPE_FENCE;
    let v = MavCmd::MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION;
    let mut items: Vec<_> = [(-20.0, -20.0), (-20.0, 20.0), (20.0, 20.0), (20.0, -20.0)]
        .iter()
        .enumerate()
        .map(|(k, (n, e))| plan_item(k as u16, v, fence, geo(*n, *e), 4.0))
        .collect();
    items.push(plan_item(
        4,
        MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
        fence,
        geo(10.0, 0.0),
        3.0,
    ));
    s.expect_plan(&items, fence, MavMissionResult::MAV_MISSION_ACCEPTED);
    let back = plan_download(&mut s, fence);
    assert_eq!(back.len(), 5);
    for (a, b) in items.iter().zip(&back) {
        assert_eq!(
            (a.command, a.x, a.y, a.param1, a.mission_type),
            (b.command, b.x, b.y, b.param1, b.mission_type)
        );
    }
    // A mission item in the exclusion zone is refused, naming the item.
    let mission = take_off_and_fly_to(geo(10.0, 1.0));
    s.expect_mission(&mission, MavMissionResult::MAV_MISSION_INVALID_PARAM5_X);
    assert!(s
        .recv_until(Duration::from_secs(2), |m| matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str().is_ok_and(|t| t.contains("item 1") && t.contains("exclusion"))))
        .is_some());
    // Vertex counts that disagree: refused, the fence kept.
    let mut bad = items[..4].to_vec();
    bad[3].param1 = 5.0;
    s.expect_plan(&bad, fence, MavMissionResult::MAV_MISSION_INVALID_PARAM1);
    assert_eq!(plan_download(&mut s, fence).len(), 5);
    // Cleared.
    s.send(&MavMessage::MISSION_CLEAR_ALL(MISSION_CLEAR_ALL_DATA {
        target_system: 1,
        target_component: 1,
        mission_type: fence,
    }));
    assert!(s
        .recv_until(Duration::from_secs(2), |m| matches!(m, MavMessage::MISSION_ACK(a) if a.mission_type == fence && a.mavtype == MavMissionResult::MAV_MISSION_ACCEPTED))
        .is_some());
    assert!(plan_download(&mut s, fence).is_empty());
    s.expect_mission(&mission, MavMissionResult::MAV_MISSION_ACCEPTED);
    s.stop();
}

#[test]
fn return_to_launch_lands_at_the_closer_rally_point() {
    let mut s = Sitl::start(4.0, "rally");
    let rally = MavMissionType::MAV_MISSION_TYPE_RALLY;
    let points = [plan_item(
        0,
        MavCmd::MAV_CMD_NAV_RALLY_POINT,
        rally,
        geo(3.0, 0.0),
        0.0,
    )];
    s.expect_plan(&points, rally, MavMissionResult::MAV_MISSION_ACCEPTED);
    assert_eq!(plan_download(&mut s, rally).len(), 1);
    let mission = take_off_and_fly_to(geo(2.0, 0.0));
    s.expect_mission(&mission, MavMissionResult::MAV_MISSION_ACCEPTED);
    s.arm();
    s.expect_mode(MISSION, MavResult::MAV_RESULT_ACCEPTED);
    let mut texts = Vec::new();
    assert!(
        s.recv_until(Duration::from_secs(40), |m| match m {
            MavMessage::STATUSTEXT(t) => {
                texts.push(t.text.to_str().unwrap_or("").to_string());
                false
            }
            MavMessage::MISSION_ITEM_REACHED(r) => r.seq == 1,
            _ => false,
        })
        .is_some(),
        "{texts:?}"
    );
    // 2 m out: the rally point (1 m on) is closer than home.
    s.expect_mode(RTL, MavResult::MAV_RESULT_ACCEPTED);
    let mut landed_at = None;
    let end = Instant::now() + Duration::from_secs(40);
    let mut said = false;
    let mut last = None;
    while Instant::now() < end && landed_at.is_none() {
        match s.recv() {
            // In RTL (the STATUSTEXT may come before the ACK, read by `command`), then
            // disarmed on the ground.
            Some((_, MavMessage::HEARTBEAT(h))) => {
                said |= h.custom_mode == AUTO_RTL;
                let armed = h
                    .base_mode
                    .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                if said && !armed {
                    landed_at = last.clone();
                }
            }
            Some((_, MavMessage::LOCAL_POSITION_NED(p))) => last = Some(p),
            _ => {}
        }
    }
    assert!(said, "never in RTL");
    let p = landed_at.expect("did not land and disarm");
    assert!(
        (p.x - 3.0).abs() < 0.3 && p.y.abs() < 0.3 && p.z > -0.2,
        "{p:?}"
    );
    s.stop();
}

// Offboard message coverage: the frames and messages MAVSDK's offboard examples use (some of
// them deprecated in MAVLink, still what MAVSDK and PX4 speak).

fn local_target(frame: MavFrame, mask: u16, p: [f32; 3], v: [f32; 3], yaw: f32) -> MavMessage {
    MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: p[0],
        y: p[1],
        z: p[2],
        vx: v[0],
        vy: v[1],
        vz: v[2],
        yaw,
        type_mask: PositionTargetTypemask::from_bits_truncate(mask),
        target_system: 1,
        target_component: 1,
        coordinate_frame: frame,
        ..Default::default()
    })
}

/// An offboard position setpoint `p` (LOCAL_NED, m), nothing else used (type mask 0xFF8).
fn local_position_target(p: [f32; 3]) -> MavMessage {
    local_target(MavFrame::MAV_FRAME_LOCAL_NED, 0xFF8, p, [0.0; 3], 0.0)
}

/// The LOCAL_NED position 1.5 m up, facing `yaw` (NED, rad), of [`hover_in_offboard`].
fn hover_target(yaw: f32) -> MavMessage {
    local_target(
        MavFrame::MAV_FRAME_LOCAL_NED,
        0x9F8,
        [0.0, 0.0, -1.5],
        [0.0; 3],
        yaw,
    )
}

/// Streams `m` every 50 ms of wall time (20 Hz, as MAVSDK) for at most `wall`, until `done`
/// says so of a LOCAL_POSITION_NED; returns the last one and every STATUSTEXT seen.
fn stream(
    s: &mut Sitl,
    m: &MavMessage,
    wall: Duration,
    mut done: impl FnMut(&LOCAL_POSITION_NED_DATA) -> bool,
) -> (Option<LOCAL_POSITION_NED_DATA>, Vec<String>) {
    let end = Instant::now() + wall;
    let mut last = None;
    let mut texts = Vec::new();
    let mut sent = Instant::now() - Duration::from_secs(1);
    while Instant::now() < end {
        if sent.elapsed() >= Duration::from_millis(50) {
            s.send(m);
            sent = Instant::now();
        }
        match s.recv() {
            Some((_, MavMessage::LOCAL_POSITION_NED(p))) => {
                let stop = done(&p);
                last = Some(p);
                if stop {
                    break;
                }
            }
            Some((_, MavMessage::STATUSTEXT(t))) => {
                texts.push(t.text.to_str().unwrap_or("").to_string());
            }
            _ => {}
        }
    }
    (last, texts)
}

/// Arms, enters offboard on a LOCAL_NED position 1.5 m up facing `yaw` (NED, rad) and waits
/// until it is there. COM_OF_LOSS_T goes to 5 s first: these tests check what each setpoint
/// flies, not the loss timing (tested above), and on a loaded machine a test can stall longer
/// than 1 s of vehicle time (a quarter to half a second of wall time) between two setpoints.
fn hover_in_offboard(s: &mut Sitl, yaw: f32) {
    assert_eq!(
        s.param_set("COM_OF_LOSS_T", 5.0, MavParamType::MAV_PARAM_TYPE_REAL32),
        Some(5.0)
    );
    s.arm();
    let up = hover_target(yaw);
    s.send(&up);
    s.expect_mode(OFFBOARD, MavResult::MAV_RESULT_ACCEPTED);
    let (p, _) = stream(s, &up, Duration::from_secs(20), |p| {
        (p.z + 1.5).abs() < 0.05 && p.x.abs() < 0.1 && p.y.abs() < 0.1 && p.vx.abs() < 0.05
    });
    let p = p.expect("no position");
    assert!((p.z + 1.5).abs() < 0.05, "never 1.5 m up: {p:?}");
    // The heading settles too (yaw is slower than the climb).
    let _ = stream(s, &up, Duration::from_secs(2), |_| false);
}

#[test]
#[allow(deprecated)]
fn offboard_body_ned_velocity_flies_along_the_heading_and_bad_masks_are_said_once() {
    let mut s = Sitl::start(2.0, "offboard-body");
    // Facing east.
    hover_in_offboard(&mut s, std::f32::consts::FRAC_PI_2);
    // An acceleration-only setpoint (MAVSDK's set_acceleration_ned mask) is dropped, and
    // said once, not per message; the vehicle keeps hovering on the last good setpoint...
    let accel = local_target(
        MavFrame::MAV_FRAME_LOCAL_NED,
        0xC3F,
        [0.0; 3],
        [0.0; 3],
        0.0,
    );
    // ...but only as long as a good one keeps coming: interleave them.
    let up = hover_target(std::f32::consts::FRAC_PI_2);
    let mut said = Vec::new();
    for _ in 0..10 {
        let (_, t) = stream(&mut s, &accel, Duration::from_millis(60), |_| false);
        said.extend(t);
        let (_, t) = stream(&mut s, &up, Duration::from_millis(60), |_| false);
        said.extend(t);
    }
    let accel_said: Vec<_> = said
        .iter()
        .filter(|t| t.contains("acceleration-only"))
        .collect();
    assert_eq!(accel_said.len(), 1, "said {said:?}");
    // MAVSDK's set_velocity_body: frame 8, mask 0x5C7, 0.5 m/s forward, yaw rate 0.
    let body = MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        vx: 0.5,
        type_mask: PositionTargetTypemask::from_bits_truncate(0x5C7),
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_BODY_NED,
        ..Default::default()
    });
    let (p, _) = stream(&mut s, &body, Duration::from_secs(4), |p| p.y > 3.0);
    let p = p.expect("no position");
    assert!(p.y > 3.0, "did not fly east: {p:?}");
    assert!(p.x.abs() < 0.3, "drifted north/south: {p:?}");
    assert!((p.z + 1.5).abs() < 0.2, "lost altitude: {p:?}");
    assert!((p.vy - 0.5).abs() < 0.15, "not 0.5 m/s east: {p:?}");
    // Still offboard.
    let (_, _) = stream(&mut s, &body, Duration::from_millis(300), |_| false);
    s.stop();
}

#[test]
fn offboard_attitude_target_tilts_the_vehicle_and_its_thrust_holds_the_altitude() {
    let mut s = Sitl::start(2.0, "offboard-att");
    hover_in_offboard(&mut s, 0.0);
    // MAVSDK's set_attitude: mask 0x07, 3 deg nose down (NED pitch -3 deg), thrust 0.5.
    let h = (-3f32).to_radians() / 2.0;
    let att = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        q: [h.cos(), 0.0, h.sin(), 0.0],
        thrust: 0.5,
        type_mask: AttitudeTargetTypemask::from_bits_truncate(0x07),
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    let mut pitch = None;
    let end = Instant::now() + Duration::from_secs(3);
    let mut last = None;
    while Instant::now() < end {
        let (p, _) = stream(&mut s, &att, Duration::from_millis(100), |_| true);
        if p.is_some() {
            last = p;
        }
        if let Some(a) = next!(s, Duration::from_millis(60), ATTITUDE) {
            pitch = Some(a.pitch);
        }
        if last.as_ref().is_some_and(|p| p.x > 2.0) {
            break;
        }
    }
    let p = last.expect("no position");
    assert!(p.x > 2.0, "did not move north: {p:?}");
    // Mostly north (the plant's cross-coupling drifts it a little with no position loop).
    assert!(p.y.abs() < 0.5 * p.x, "drifted east/west: {p:?}");
    assert!((p.z + 1.5).abs() < 0.4, "altitude not held: {p:?}");
    let pitch = pitch.expect("no ATTITUDE");
    assert!(
        (pitch - (-3f32).to_radians()).abs() < 1f32.to_radians(),
        "pitch {} deg",
        pitch.to_degrees()
    );
    // The heartbeat still says OFFBOARD (streaming on while waiting for it, as a client must).
    let hb = s.heartbeat_streaming(&att, Duration::from_millis(50));
    assert_eq!(hb.custom_mode, 393216, "OFFBOARD");
    s.stop();
}

#[test]
#[allow(deprecated)]
fn offboard_global_int_position_flies_there_and_terrain_altitude_is_refused() {
    let mut s = Sitl::start(2.0, "offboard-global");
    hover_in_offboard(&mut s, 0.0);
    // 4 m north, 3 m east of the default origin (PX4 SITL's home), 2 m above home.
    let (lat0, lon0) = (47.397742f64, 8.545594f64);
    let r = 6_371_000.0f64;
    let lat = lat0 + (4.0 / r).to_degrees();
    let lon = lon0 + (3.0 / (r * lat0.to_radians().cos())).to_degrees();
    let target = |frame| {
        MavMessage::SET_POSITION_TARGET_GLOBAL_INT(SET_POSITION_TARGET_GLOBAL_INT_DATA {
            lat_int: (lat * 1e7).round() as i32,
            lon_int: (lon * 1e7).round() as i32,
            alt: 2.0,
            type_mask: PositionTargetTypemask::from_bits_truncate(0x9F8),
            target_system: 1,
            target_component: 1,
            coordinate_frame: frame,
            ..Default::default()
        })
    };
    let terrain = target(MavFrame::MAV_FRAME_GLOBAL_TERRAIN_ALT_INT);
    let (_, said) = stream(&mut s, &terrain, Duration::from_millis(150), |_| false);
    // Refused: not a setpoint, so nothing keeps offboard alive and the vehicle falls back.
    // (COM_OF_LOSS_T is 5 s, of wall time.)
    let (_, more) = stream(&mut s, &terrain, Duration::from_millis(5600), |_| false);
    let all: Vec<_> = said.iter().chain(&more).collect();
    let terrain_said: Vec<_> = all.iter().filter(|t| t.contains("terrain")).collect();
    assert_eq!(terrain_said.len(), 1, "said {all:?}");
    assert!(
        all.iter().any(|t| t.contains("offboard setpoints lost")),
        "said {all:?}"
    );
    // Back into offboard on the relative-altitude target, flown there.
    let rel = target(MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT);
    s.send(&rel);
    s.expect_mode(OFFBOARD, MavResult::MAV_RESULT_ACCEPTED);
    let (p, _) = stream(&mut s, &rel, Duration::from_secs(20), |p| {
        (p.x - 4.0).abs() < 0.1 && (p.y - 3.0).abs() < 0.1 && (p.z + 2.0).abs() < 0.1
    });
    let p = p.expect("no position");
    assert!(
        (p.x - 4.0).abs() < 0.1 && (p.y - 3.0).abs() < 0.1 && (p.z + 2.0).abs() < 0.1,
        "not at the target: {p:?}"
    );
    s.stop();
}

// PX4 guidance and service commands: DO_REPOSITION, DO_CHANGE_ALTITUDE, DO_ORBIT,
// DO_PAUSE_CONTINUE, DO_SET_HOME, DO_MOTOR_TEST, PREFLIGHT_REBOOT_SHUTDOWN, GET_MESSAGE_INTERVAL.

const EARTH_RADIUS_M: f64 = 6_371_000.0;

impl Sitl {
    fn command_int(
        &mut self,
        command: MavCmd,
        frame: MavFrame,
        p: [f32; 4],
        x: i32,
        y: i32,
        z: f32,
    ) -> Option<MavResult> {
        let [param1, param2, param3, param4] = p;
        self.send(&MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1,
            param2,
            param3,
            param4,
            x,
            y,
            z,
            command,
            frame,
            target_system: 1,
            target_component: 1,
            current: 0,
            autocontinue: 0,
        }));
        self.ack_of(command)
    }

    /// DO_REPOSITION to `(lat, lon)` (1e7) at `alt_m` AMSL as MAVSDK's goto_location sends it
    /// (COMMAND_INT, frame GLOBAL_INT), `p` its params 1-4; the acknowledgement.
    fn reposition(&mut self, p: [f32; 4], (lat, lon): (i32, i32), alt_m: f32) -> Option<MavResult> {
        self.command_int(
            MavCmd::MAV_CMD_DO_REPOSITION,
            MavFrame::MAV_FRAME_GLOBAL_INT,
            p,
            lat,
            lon,
            alt_m,
        )
    }

    /// Waits for a heartbeat in PX4 `mode`.
    fn wait_mode(&mut self, mode: Px4Mode, within: Duration) -> bool {
        let want = custom_mode(mode);
        self.recv_until(
            within,
            |m| matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == want),
        )
        .is_some()
    }

    /// The next LOCAL_POSITION_NED, [x, y, z] (NED).
    fn local_ned(&mut self) -> [f64; 3] {
        let p =
            next!(self, Duration::from_secs(2), LOCAL_POSITION_NED).expect("no LOCAL_POSITION_NED");
        [p.x.into(), p.y.into(), p.z.into()]
    }

    /// Waits until the vehicle is within `tol` of `ned`; returns whether it got there.
    fn reach(&mut self, ned: [f64; 3], tol: f64, within: Duration) -> bool {
        let end = Instant::now() + within;
        while Instant::now() < end {
            let p = self.local_ned();
            if p.iter().zip(ned).all(|(a, b)| (a - b).abs() < tol) {
                return true;
            }
        }
        false
    }

    /// The home position: (lat e7, lon e7, alt AMSL m).
    fn home(&mut self) -> (i32, i32, f32) {
        self.send(&request_message(242.0));
        let h = next!(self, Duration::from_secs(3), HOME_POSITION).expect("no HOME_POSITION");
        (h.latitude, h.longitude, h.altitude as f32 / 1000.0)
    }

    /// Arms and takes off to MIS_TAKEOFF_ALT (2.5 m, PX4's), ending in Hold.
    fn take_off(&mut self) {
        self.arm();
        let nan = f32::NAN;
        self.expect_ack(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [nan; 7],
            MavResult::MAV_RESULT_ACCEPTED,
        );
        assert!(
            self.wait_mode(HOLD, Duration::from_secs(20)),
            "no Hold after the takeoff"
        );
    }

    fn status_text(&mut self, needle: &str, within: Duration) -> Option<String> {
        match self.recv_until(within, |m| {
            matches!(m, MavMessage::STATUSTEXT(t) if t.text.to_str().is_ok_and(|s| s.contains(needle)))
        }) {
            Some(MavMessage::STATUSTEXT(t)) => Some(t.text.to_str().unwrap_or("").to_string()),
            _ => None,
        }
    }
}

/// (lat e7, lon e7) of a point `north`, `east` metres from (lat0, lon0) e7, the vehicle's own
/// local projection.
fn offset_e7(lat0: i32, lon0: i32, north: f64, east: f64) -> (i32, i32) {
    let lat = f64::from(lat0) * 1e-7;
    let dlat = (north / EARTH_RADIUS_M).to_degrees();
    let dlon = (east / (EARTH_RADIUS_M * lat.to_radians().cos())).to_degrees();
    (
        lat0 + (dlat * 1e7).round() as i32,
        lon0 + (dlon * 1e7).round() as i32,
    )
}

#[test]
#[allow(deprecated)] // MAV_FRAME_GLOBAL_INT: what MAVSDK sends.
fn reposition_flies_to_the_target_and_holds_and_orbit_circles_at_the_asked_radius() {
    let mut s = Sitl::start(4.0, "guided");
    let nan = f32::NAN;
    // On the ground: refused with the reason.
    let (lat0, lon0, alt0) = s.home();
    assert_eq!(
        s.reposition([nan, 1.0, nan, nan], (lat0, lon0), alt0 + 2.0),
        Some(MavResult::MAV_RESULT_DENIED)
    );
    s.take_off();
    // MAVSDK's goto_location: COMMAND_INT frame 5, AMSL, yaw in radians, CHANGE_MODE.
    let (lat, lon) = offset_e7(lat0, lon0, 2.0, 1.0);
    assert_eq!(
        s.reposition([1.0, 1.0, nan, 0.5], (lat, lon), alt0 + 2.0),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert!(
        s.reach([2.0, 1.0, -2.0], 0.15, Duration::from_secs(20)),
        "never reached the target"
    );
    assert!(s.wait_mode(HOLD, Duration::from_secs(2)), "not in Hold");
    s.read_for(Duration::from_secs(1));
    assert!(
        s.reach([2.0, 1.0, -2.0], 0.15, Duration::from_secs(1)),
        "left the target"
    );
    // Outside the geofence (600 m): refused, the vehicle stays.
    let (far_lat, far_lon) = offset_e7(lat0, lon0, 650.0, 0.0);
    assert_eq!(
        s.reposition([nan, 1.0, nan, nan], (far_lat, far_lon), alt0 + 2.0),
        Some(MavResult::MAV_RESULT_DENIED)
    );
    // DO_CHANGE_ALTITUDE, above home, in Hold.
    s.expect_ack(
        MavCmd::MAV_CMD_DO_CHANGE_ALTITUDE,
        [1.5, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        MavResult::MAV_RESULT_ACCEPTED,
    );
    assert!(s.reach([2.0, 1.0, -1.5], 0.15, Duration::from_secs(15)));
    // MAVSDK's do_orbit: COMMAND_INT, frame 3 with an AMSL altitude, centre 1.5 m north.
    let (clat, clon) = offset_e7(lat0, lon0, 3.5, 1.0);
    // An infinite radius or speed is refused (before: a 1 m orbit, as NaN asks); the vehicle
    // stays in Hold.
    for (p, what) in [
        ([f32::INFINITY, 0.4, 0.0, nan], "radius inf"),
        ([f32::NEG_INFINITY, 0.4, 0.0, nan], "radius -inf"),
        ([1.5, f32::INFINITY, 0.0, nan], "speed inf"),
    ] {
        assert_eq!(
            s.command_int(
                MavCmd::MAV_CMD_DO_ORBIT,
                MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
                p,
                clat,
                clon,
                alt0 + 1.5
            ),
            Some(MavResult::MAV_RESULT_DENIED),
            "{what}"
        );
        assert!(
            s.status_text(&format!("orbit refused: {what}"), Duration::from_secs(2))
                .is_some(),
            "{what}: no STATUSTEXT"
        );
    }
    assert!(!s.wait_mode(ORBIT, Duration::from_millis(500)), "orbiting");
    assert_eq!(
        s.command_int(
            MavCmd::MAV_CMD_DO_ORBIT,
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            [1.5, 0.4, 0.0, nan],
            clat,
            clon,
            alt0 + 1.5
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    assert!(
        s.wait_mode(ORBIT, Duration::from_secs(2)),
        "not reported as POSCTL/ORBIT"
    );
    // Joined after a few seconds; then on the circle within 0.25 m for 10 s of vehicle time.
    s.read_for(Duration::from_secs_f64(10.0 / 4.0));
    let end = Instant::now() + Duration::from_secs_f64(10.0 / 4.0);
    let (mut lo, mut hi, mut n) = (f64::MAX, 0.0f64, 0);
    while Instant::now() < end {
        let p = s.local_ned();
        let r = (p[0] - 3.5).hypot(p[1] - 1.0);
        lo = lo.min(r);
        hi = hi.max(r);
        n += 1;
    }
    assert!(n > 20, "{n} samples");
    assert!(lo > 1.25 && hi < 1.75, "radius {lo:.2}..{hi:.2} m");
    // Hold ends it; land.
    s.expect_mode(HOLD, MavResult::MAV_RESULT_ACCEPTED);
    s.expect_ack(
        MavCmd::MAV_CMD_NAV_LAND,
        [nan; 7],
        MavResult::MAV_RESULT_ACCEPTED,
    );
    s.stop();
}

#[test]
#[allow(deprecated)] // MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: what MAVSDK sends.
fn pause_holds_the_mission_and_continue_resumes_it() {
    let mut s = Sitl::start(4.0, "pause");
    let (lat0, lon0, _) = s.home();
    let rel = MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT_INT;
    let (lat1, lon1) = offset_e7(lat0, lon0, 3.0, 0.0);
    let (lat2, lon2) = offset_e7(lat0, lon0, 3.0, 2.0);
    let items = [
        item(0, MavCmd::MAV_CMD_NAV_WAYPOINT, rel, lat1, lon1, 1.0),
        item(1, MavCmd::MAV_CMD_NAV_WAYPOINT, rel, lat2, lon2, 1.0),
    ];
    s.expect_mission(&items, MavMissionResult::MAV_MISSION_ACCEPTED);
    // DO_PAUSE_CONTINUE: param 1 is 0 to pause, 1 to continue.
    let pause_continue = |s: &mut Sitl, go_on: f32| {
        let p = [go_on, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        s.command(MavCmd::MAV_CMD_DO_PAUSE_CONTINUE, p, 1)
    };
    // Nothing to continue yet.
    assert_eq!(
        pause_continue(&mut s, 1.0),
        Some(MavResult::MAV_RESULT_DENIED),
        "continue with nothing paused"
    );
    s.arm();
    s.expect_mode(MISSION, MavResult::MAV_RESULT_ACCEPTED);
    // Paused on the way to the first waypoint (x 0..3 m north).
    let end = Instant::now() + Duration::from_secs(20);
    while Instant::now() < end && s.local_ned()[0] < 1.0 {}
    assert_eq!(
        pause_continue(&mut s, 0.0),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "pause"
    );
    assert!(s.wait_mode(HOLD, Duration::from_secs(2)), "not in Hold");
    // Paused at up to 1.7 m/s (MPC_XY_CRUISE on a 3 m leg): Hold holds where the pause found
    // the vehicle, which overshoots by 0.6 m and settles in about 10 s of vehicle time (the
    // paper's position gains; measured, 2026-12-24), so 12 s before the check.
    s.read_for(Duration::from_secs(3));
    let a = s.local_ned();
    s.read_for(Duration::from_secs(1));
    let b = s.local_ned();
    assert!(
        (a[0] - b[0]).hypot(a[1] - b[1]) < 0.1,
        "moved while paused: {a:?} {b:?}"
    );
    assert!(b[0] < 2.8, "paused before the waypoint: {b:?}");
    assert_eq!(
        pause_continue(&mut s, 1.0),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "continue"
    );
    assert!(
        s.wait_mode(MISSION, Duration::from_secs(2)),
        "not back in Mission"
    );
    assert!(
        s.recv_until(Duration::from_secs(40), |m| matches!(
            m,
            MavMessage::MISSION_ITEM_REACHED(r) if r.seq == 1
        ))
        .is_some(),
        "the last item was never reached"
    );
    s.stop();
}

#[test]
#[allow(deprecated)] // GET_MESSAGE_INTERVAL: clients still send it.
fn motor_test_spins_only_the_asked_motor_and_only_disarmed_and_service_commands_answer() {
    let mut s = Sitl::start(1.0, "service");
    // GET_MESSAGE_INTERVAL: the interval this link set, the default, -1 off, 0 unknown.
    let interval = |s: &mut Sitl, id: f32| -> i32 {
        let p = [id, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        s.send(&command_long(MavCmd::MAV_CMD_GET_MESSAGE_INTERVAL, p, 1));
        match s.recv_until(
            Duration::from_secs(2),
            |m| matches!(m, MavMessage::MESSAGE_INTERVAL(i) if f32::from(i.message_id) == id),
        ) {
            Some(MavMessage::MESSAGE_INTERVAL(i)) => i.interval_us,
            _ => panic!("no MESSAGE_INTERVAL for {id}"),
        }
    };
    assert_eq!(interval(&mut s, 30.0), 50_000, "ATTITUDE's default");
    s.set_interval(30.0, 200_000.0);
    assert_eq!(interval(&mut s, 30.0), 200_000);
    s.set_interval(30.0, -1.0);
    assert_eq!(interval(&mut s, 30.0), -1);
    assert_eq!(interval(&mut s, 9999.0), 0, "not a stream");

    // DO_MOTOR_TEST with params 1-4 `p` (motor, throttle type, throttle, timeout s).
    let motor_test = |s: &mut Sitl, p: [f32; 4]| {
        let p = [p[0], p[1], p[2], p[3], 0.0, 0.0, 0.0];
        s.command(MavCmd::MAV_CMD_DO_MOTOR_TEST, p, 1)
    };
    // Motor test: motor 6 at 30 % for 1 s; ESC_STATUS (index 4: motors 5..8) shows it alone.
    let motor_6 = [6.0, 0.0, 30.0, 1.0];
    assert_eq!(
        motor_test(&mut s, motor_6),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "motor test disarmed"
    );
    s.read_for(Duration::from_millis(500));
    let spinning = s.recv_until(
        Duration::from_secs(2),
        |m| matches!(m, MavMessage::ESC_STATUS(e) if e.index == 4 && e.rpm[1] > 500),
    );
    match spinning {
        Some(MavMessage::ESC_STATUS(e)) => {
            assert!(
                e.rpm[0].abs() < 20 && e.rpm[2].abs() < 20 && e.rpm[3].abs() < 20,
                "{e:?}"
            )
        }
        _ => panic!("motor 6 never spun"),
    }
    assert!(s
        .recv_until(Duration::from_secs(2), |m| matches!(
            m,
            MavMessage::ESC_STATUS(e) if e.index == 0 && e.rpm.iter().all(|r| r.abs() < 100)
        ))
        .is_some());
    s.read_for(Duration::from_secs(2));
    assert!(
        s.recv_until(Duration::from_secs(2), |m| matches!(
            m,
            MavMessage::ESC_STATUS(e) if e.index == 4 && e.rpm[1] < 100
        ))
        .is_some(),
        "still spinning after the timeout"
    );
    // Bad input: refused with a reason, never fatal.
    for (p, want) in [
        ([9.0, 0.0, 30.0, 1.0], MavResult::MAV_RESULT_DENIED),
        ([1.0, 1.0, 1500.0, 1.0], MavResult::MAV_RESULT_UNSUPPORTED),
        ([1.0, 0.0, f32::NAN, 1.0], MavResult::MAV_RESULT_DENIED),
        ([1.0, 0.0, 130.0, 1.0], MavResult::MAV_RESULT_DENIED),
    ] {
        assert_eq!(motor_test(&mut s, p), Some(want), "{p:?}");
    }
    // DO_SET_HOME here: accepted, and HOME_POSITION is sent (before or after the ACK).
    let here = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    s.send(&command_long(MavCmd::MAV_CMD_DO_SET_HOME, here, 1));
    let (mut acked, mut home) = (None, false);
    let end = Instant::now() + Duration::from_secs(2);
    while Instant::now() < end && !(acked.is_some() && home) {
        match s.recv_until(Duration::from_millis(100), |m| {
            matches!(m, MavMessage::HOME_POSITION(_))
                || matches!(m, MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_DO_SET_HOME)
        }) {
            Some(MavMessage::COMMAND_ACK(a)) => acked = Some(a.result),
            Some(MavMessage::HOME_POSITION(_)) => home = true,
            _ => {}
        }
    }
    assert_eq!(acked, Some(MavResult::MAV_RESULT_ACCEPTED));
    assert!(home, "no HOME_POSITION after DO_SET_HOME");
    // Armed: the motor test and the reboot are refused with the reason.
    // PREFLIGHT_REBOOT_SHUTDOWN of the autopilot: param 1 is 1 to reboot, 2 to shut down.
    let reboot_shutdown = |s: &mut Sitl, what: f32| {
        let p = [what, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        s.command(MavCmd::MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, p, 1)
    };
    s.arm();
    assert_eq!(
        motor_test(&mut s, motor_6),
        Some(MavResult::MAV_RESULT_DENIED),
        "motor test armed"
    );
    assert!(s
        .status_text("motor test refused: armed", Duration::from_secs(1))
        .is_some());
    assert_eq!(
        reboot_shutdown(&mut s, 1.0),
        Some(MavResult::MAV_RESULT_DENIED),
        "reboot armed"
    );
    s.disarm();
    // Disarmed: a reboot restarts the vehicle (time from 0) on the same link.
    assert_eq!(
        reboot_shutdown(&mut s, 1.0),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "reboot disarmed"
    );
    assert!(
        s.recv_until(Duration::from_secs(2), |m| vehicle_ms(m)
            .is_some_and(|t| t < 1500))
            .is_some(),
        "vehicle time did not restart"
    );
    assert!(
        s.armable_within(Duration::from_secs(10)),
        "never armable after the reboot"
    );
    // Shutdown: acknowledged, then the process ends by itself with success.
    assert_eq!(
        reboot_shutdown(&mut s, 2.0),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "shutdown"
    );
    let end = Instant::now() + Duration::from_secs(10);
    let status = loop {
        if let Ok(Some(st)) = s.child.try_wait() {
            break st;
        }
        assert!(
            Instant::now() < end,
            "the SITL did not exit after a shutdown"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status}");
}

fn ftp(seq: u16, session: u8, opcode: u8, offset: u32, size: u8, data: &[u8]) -> MavMessage {
    let mut payload = [0u8; 251];
    payload[0..2].copy_from_slice(&seq.to_le_bytes());
    payload[2] = session;
    payload[3] = opcode;
    payload[4] = size;
    payload[8..12].copy_from_slice(&offset.to_le_bytes());
    payload[12..12 + data.len()].copy_from_slice(data);
    MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system: 1,
        target_component: 1,
        payload,
    })
}

/// Sends an FTP request and returns the reply payload (checked: addressed to us, seq + 1).
fn ftp_ask(s: &mut Sitl, req: MavMessage) -> [u8; 251] {
    let MavMessage::FILE_TRANSFER_PROTOCOL(r) = &req else {
        unreachable!()
    };
    let seq = u16::from_le_bytes([r.payload[0], r.payload[1]]);
    s.send(&req);
    match s.recv_until(Duration::from_secs(2), |m| {
        matches!(m, MavMessage::FILE_TRANSFER_PROTOCOL(_))
    }) {
        Some(MavMessage::FILE_TRANSFER_PROTOCOL(a)) => {
            assert_eq!((a.target_system, a.target_component), (255, 190));
            assert_eq!(
                u16::from_le_bytes([a.payload[0], a.payload[1]]),
                seq.wrapping_add(1)
            );
            a.payload
        }
        _ => panic!("no FTP reply"),
    }
}

/// The data of an FTP reply payload (its `size` bytes from offset 12).
fn ftp_data(payload: &[u8; 251]) -> &[u8] {
    &payload[12..12 + usize::from(payload[4])]
}

const FTP_ACK: u8 = 128;
const FTP_NAK: u8 = 129;

#[test]
fn ftp_lists_and_burst_reads_the_log_and_the_log_protocol_downloads_it() {
    let mut s = Sitl::start_with(4.0, "ftp", &[]);
    let logs = s._dir.0.join("logs");
    std::fs::write(logs.join("1000000000-1.tlog"), vec![7u8; 180]).unwrap();
    // Reading all along, not sleeping: telemetry at speed 4 fills the socket's receive buffer
    // in a fraction of a second, and a reply arriving at a full buffer is dropped.
    s.read_for(Duration::from_millis(1500));
    // AUTOPILOT_VERSION says FTP.
    // The message comes before its ACK: wait for it, not for the ACK.
    let mut version = None;
    for _ in 0..3 {
        s.send(&request_message(148.0));
        if let Some(v) = next!(s, Duration::from_secs(2), AUTOPILOT_VERSION) {
            version = Some(v);
            break;
        }
    }
    let v = version.expect("no AUTOPILOT_VERSION in 3 requests");
    assert!(v
        .capabilities
        .contains(MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FTP));

    // List the root and the logs.
    let r = ftp_ask(&mut s, ftp(1, 0, 3, 0, 1, b"/"));
    assert_eq!(r[3], FTP_ACK);
    assert!(ftp_data(&r).starts_with(b"Dlogs\0"));
    let r = ftp_ask(&mut s, ftp(3, 0, 3, 0, 4, b"logs"));
    assert_eq!(r[3], FTP_ACK);
    let listing = String::from_utf8_lossy(ftp_data(&r)).to_string();
    let current = std::fs::read_dir(&logs)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.file_name().into_string().unwrap())
        .find(|n| n.ends_with(".tlog") && !n.starts_with("1000000000"))
        .expect("the current tlog");
    assert!(listing.contains(&format!("F{current}\t")), "{listing}");
    assert!(listing.contains("F1000000000-1.tlog\t180\0"), "{listing}");

    // Refused at once: other virtual files, escapes, writes.
    for path in [
        &b"@SYS/threads.txt"[..],
        b"/logs/../signing.key",
        b"/etc/passwd",
    ] {
        let r = ftp_ask(&mut s, ftp(5, 1, 4, 0, path.len() as u8, path));
        assert_eq!(
            (r[3], r[12]),
            (FTP_NAK, 10),
            "{}",
            String::from_utf8_lossy(path)
        );
    }
    let r = ftp_ask(&mut s, ftp(7, 1, 8, 0, 4, b"logs"));
    assert_eq!((r[3], r[12]), (FTP_NAK, 9));

    // ArduPilot's param.pck (what MAVProxy asks for first): every parameter, with defaults.
    let path = b"@PARAM/param.pck?withdefaults=1";
    let r = ftp_ask(&mut s, ftp(17, 3, 4, 0, path.len() as u8, path));
    assert_eq!((r[3], r[4]), (FTP_ACK, 4));
    let size = u32::from_le_bytes([r[12], r[13], r[14], r[15]]);
    let mut pck = Vec::new();
    let mut seq = 19;
    loop {
        let r = ftp_ask(&mut s, ftp(seq, 3, 5, pck.len() as u32, 239, b""));
        seq += 2;
        if r[3] == FTP_NAK {
            assert_eq!(r[12], 6, "EOF");
            break;
        }
        pck.extend_from_slice(ftp_data(&r));
    }
    assert_eq!(pck.len(), size as usize);
    s.send(&param_read(0));
    let Some(MavMessage::PARAM_VALUE(p)) = s.recv_until(
        Duration::from_secs(2),
        |m| matches!(m, MavMessage::PARAM_VALUE(p) if p.param_index == 0),
    ) else {
        panic!("no PARAM_VALUE")
    };
    let count = p.param_count.to_le_bytes();
    assert_eq!(
        pck[..6],
        [0x1c, 0x67, count[0], count[1], count[0], count[1]],
        "magic with defaults, all of the parameters"
    );
    // The first entry: INT32, nothing in common, 8 bytes of name, its value as an i32.
    assert_eq!(&pck[6..16], b"\x03\x70FTC_MODE");
    assert_eq!(
        pck[16..20],
        i32::from_le_bytes(p.param_value.to_le_bytes()).to_le_bytes()
    );
    assert_eq!(ftp_ask(&mut s, ftp(seq, 3, 1, 0, 0, b""))[3], FTP_ACK);

    // Open and burst-read the current log: the bytes are the file's.
    let path = format!("/logs/{current}");
    let r = ftp_ask(&mut s, ftp(9, 2, 4, 0, path.len() as u8, path.as_bytes()));
    assert_eq!((r[3], r[2], r[4]), (FTP_ACK, 2, 4));
    let size = u32::from_le_bytes([r[12], r[13], r[14], r[15]]) as usize;
    assert!(size > 1000, "{size}");
    s.send(&ftp(11, 2, 15, 0, 239, b""));
    let mut got = vec![0u8; size];
    let mut have = 0;
    let end = Instant::now() + Duration::from_secs(20);
    let mut telemetry = 0;
    let began = Instant::now();
    while Instant::now() < end {
        match s.recv() {
            Some((_, MavMessage::FILE_TRANSFER_PROTOCOL(a))) => {
                let p = a.payload;
                if p[3] == FTP_NAK {
                    assert_eq!(p[12], 6, "only EOF ends a burst");
                    break;
                }
                let ofs = u32::from_le_bytes([p[8], p[9], p[10], p[11]]) as usize;
                let n = usize::from(p[4]);
                got[ofs..ofs + n].copy_from_slice(&p[12..12 + n]);
                have += n;
                if p[6] == 1 {
                    break;
                }
            }
            Some(_) => telemetry += 1,
            None => {}
        }
    }
    assert_eq!(have, size);
    let disk = std::fs::read(logs.join(&current)).unwrap();
    assert_eq!(&disk[..size], &got[..]);
    // Paced: a burst of more than half a second leaves room for the telemetry.
    assert!(
        telemetry > 0 || began.elapsed() < Duration::from_millis(500),
        "telemetry went on during the burst"
    );
    assert_eq!(ftp_ask(&mut s, ftp(13, 2, 1, 0, 0, b""))[3], FTP_ACK);
    assert_eq!(
        ftp_ask(&mut s, ftp(15, 2, 5, 0, 10, b""))[12],
        4,
        "terminated"
    );

    // The log protocol: two logs, the old one first; download the old one (a multiple of 90:
    // a final empty LOG_DATA) and the current one.
    s.send(&MavMessage::LOG_REQUEST_LIST(LOG_REQUEST_LIST_DATA {
        start: 0,
        end: 0xFFFF,
        target_system: 1,
        target_component: 1,
    }));
    let mut entries = Vec::new();
    while let Some(MavMessage::LOG_ENTRY(e)) = s.recv_until(Duration::from_secs(1), |m| {
        matches!(m, MavMessage::LOG_ENTRY(_))
    }) {
        entries.push(e);
        if entries.len() == 2 {
            break;
        }
    }
    assert_eq!(entries.len(), 2, "{entries:?}");
    assert_eq!(
        (entries[0].id, entries[0].num_logs, entries[0].last_log_num),
        (0, 2, 1)
    );
    assert_eq!((entries[0].size, entries[0].time_utc), (180, 1_000_000_000));
    for e in &entries {
        s.send(&MavMessage::LOG_REQUEST_DATA(LOG_REQUEST_DATA_DATA {
            ofs: 0,
            count: 0xFFFF_FFFF,
            id: e.id,
            target_system: 1,
            target_component: 1,
        }));
        let mut data = Vec::new();
        let end = Instant::now() + Duration::from_secs(20);
        while Instant::now() < end {
            if let Some((_, MavMessage::LOG_DATA(d))) = s.recv() {
                assert_eq!((d.id, d.ofs as usize), (e.id, data.len()));
                data.extend_from_slice(&d.data[..usize::from(d.count)]);
                if d.count < 90 {
                    break;
                }
            }
        }
        assert_eq!(data.len(), e.size as usize);
        let name = if e.id == 0 {
            "1000000000-1.tlog"
        } else {
            current.as_str()
        };
        assert_eq!(
            &std::fs::read(logs.join(name)).unwrap()[..data.len()],
            &data[..]
        );
    }
    // Gaps asked for at once (MAVProxy asks for up to 20 when its stream goes quiet): each is
    // served, in order, not only the last.
    assert!(entries[1].size >= 3 * 90, "{:?}", entries[1]);
    for ofs in [0, 180] {
        s.send(&MavMessage::LOG_REQUEST_DATA(LOG_REQUEST_DATA_DATA {
            ofs,
            count: 90,
            id: 1,
            target_system: 1,
            target_component: 1,
        }));
    }
    let mut got = Vec::new();
    let end = Instant::now() + Duration::from_secs(5);
    while Instant::now() < end && got.len() < 2 {
        if let Some((_, MavMessage::LOG_DATA(d))) = s.recv() {
            got.push((d.id, d.ofs, d.count));
        }
    }
    assert_eq!(got, [(1, 0, 90), (1, 180, 90)]);
    s.send(&MavMessage::LOG_REQUEST_END(LOG_REQUEST_END_DATA {
        target_system: 1,
        target_component: 1,
    }));

    // LOG_ERASE: refused while armed; disarmed, it keeps only the log being written.
    let erase = MavMessage::LOG_ERASE(LOG_ERASE_DATA {
        target_system: 1,
        target_component: 1,
    });
    s.arm();
    s.send(&erase);
    assert!(s
        .status_text("LOG_ERASE refused", Duration::from_secs(2))
        .is_some());
    assert!(logs.join("1000000000-1.tlog").exists());
    s.disarm();
    s.send(&erase);
    s.status_text("erased", Duration::from_secs(2))
        .expect("erase confirmed");
    assert!(!logs.join("1000000000-1.tlog").exists());
    assert!(logs.join(&current).exists());
    s.stop();
}

/// INJECT_FAILURE for a motor, as a COMMAND_LONG frame: unit motor (101), `kind` (0 ok, 1 off),
/// `instance` 1..=8, or 0 for all.
fn inject_frame(s: &mut Sitl, kind: f32, instance: f32) -> Vec<u8> {
    let mut raw = MAVLinkV2MessageRaw::new();
    let p = [101.0, kind, instance, 0.0, 0.0, 0.0, 0.0];
    raw.serialize_message(
        s.next_header(),
        &command_long(MavCmd::MAV_CMD_INJECT_FAILURE, p, 1),
    );
    raw.raw_bytes().to_vec()
}

/// Reads for up to `within` until `acks` INJECT_FAILURE acknowledgements and as many
/// "failure injected" texts have come (in whatever order the bridge sends them).
fn inject_answers(s: &mut Sitl, acks: usize, within: Duration) -> (Vec<MavResult>, Vec<String>) {
    let (mut results, mut texts) = (Vec::new(), Vec::new());
    let end = Instant::now() + within;
    while Instant::now() < end && (results.len() < acks || texts.len() < acks) {
        match s.recv() {
            Some((_, MavMessage::COMMAND_ACK(a)))
                if a.command == MavCmd::MAV_CMD_INJECT_FAILURE =>
            {
                results.push(a.result)
            }
            Some((_, MavMessage::STATUSTEXT(t))) => {
                let text = t.text.to_str().unwrap_or("").to_string();
                if text.starts_with("failure injected") {
                    texts.push(text);
                }
            }
            _ => {}
        }
    }
    texts.sort();
    (results, texts)
}

/// Reads until both ESC_STATUS halves satisfy `pred` on their four rpm (motors 1-4, 5-8).
fn esc_rpm_until(s: &mut Sitl, within: Duration, pred: impl Fn(&[[i32; 4]; 2]) -> bool) -> bool {
    let mut rpm = [[i32::MAX; 4]; 2];
    let end = Instant::now() + within;
    while Instant::now() < end {
        if let Some((_, MavMessage::ESC_STATUS(e))) = s.recv() {
            rpm[usize::from(e.index / 4).min(1)] = e.rpm;
            if !rpm.iter().flatten().any(|r| *r == i32::MAX) && pred(&rpm) {
                return true;
            }
        }
    }
    false
}

#[test]
fn arming_and_takeoff_are_refused_while_injected_failures_leave_a_set_health_says_cannot_fly() {
    let mut s = Sitl::start(4.0, "inject-arm");
    assert_eq!(s.param_set_int32("SYS_FAILURE_EN", 1), Some(1));
    let arm = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let arm_refused = |s: &mut Sitl, what: &str| {
        assert_eq!(
            s.command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, arm, 1),
            Some(MavResult::MAV_RESULT_DENIED),
            "armed with {what}"
        );
        s.status_text("arming refused: motor", Duration::from_secs(2))
            .unwrap_or_else(|| panic!("{what}: no STATUSTEXT saying why"))
    };
    // Each motor switched off by failure injection, every injection accepted.
    let switch_off = |s: &mut Sitl, motors: &[f32]| {
        for &m in motors {
            let f = inject_frame(s, 1.0, m);
            s.send_bytes(&f);
        }
        let (results, _) = inject_answers(s, motors.len(), Duration::from_secs(5));
        assert_eq!(results, vec![MavResult::MAV_RESULT_ACCEPTED; motors.len()]);
    };
    // Three motors off on the ground (the two rotors of one arm and a third): refused, the
    // text names them and the health decision.
    switch_off(&mut s, &[1.0, 2.0, 3.0]);
    let why = arm_refused(&mut s, "motors 1, 2, 3 off");
    // (The first 50 bytes: the rest of the reason follows in further STATUSTEXT chunks.)
    assert!(why.contains("motor 1, 2, 3 failed"), "{why}");
    // Five off: refused too.
    switch_off(&mut s, &[5.0, 7.0]);
    let why = arm_refused(&mut s, "five motors off");
    assert!(why.contains("motor 1, 2, 3, 5, 7"), "{why}");
    // All restored: arming is taken again.
    let f = inject_frame(&mut s, 0.0, 0.0);
    s.send_bytes(&f);
    assert_eq!(
        s.ack_of(MavCmd::MAV_CMD_INJECT_FAILURE),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    s.arm();
    // Armed on the ground, then three motors off: the takeoff is refused with the reason.
    for m in [1.0, 2.0, 3.0] {
        let f = inject_frame(&mut s, 1.0, m);
        s.send_bytes(&f);
    }
    let (results, _) = inject_answers(&mut s, 3, Duration::from_secs(5));
    assert_eq!(results, [MavResult::MAV_RESULT_ACCEPTED; 3]);
    let nan = f32::NAN;
    assert_eq!(
        s.command(
            MavCmd::MAV_CMD_NAV_TAKEOFF,
            [0.0, 0.0, 0.0, nan, nan, nan, nan],
            1
        ),
        Some(MavResult::MAV_RESULT_DENIED),
        "takeoff with three motors off"
    );
    assert!(s
        .status_text("takeoff refused: motor 1, 2, 3", Duration::from_secs(2))
        .is_some());
    s.disarm();
    s.stop();
}

#[test]
fn request_message_with_a_nan_negative_or_fractional_id_is_denied_with_a_reason() {
    let mut s = Sitl::start(1.0, "request-bad-id");
    // Cast as it came, NaN was id 0: a HEARTBEAT and ACCEPTED.
    for id in [f32::NAN, f32::INFINITY, -1.0, 0.5, 1e9] {
        s.send(&request_message(id));
        assert_eq!(
            s.ack_of(MavCmd::MAV_CMD_REQUEST_MESSAGE),
            Some(MavResult::MAV_RESULT_DENIED),
            "id {id}"
        );
        assert!(
            s.status_text(
                &format!("REQUEST_MESSAGE refused: message id {id}"),
                Duration::from_secs(2)
            )
            .is_some(),
            "id {id}: no STATUSTEXT"
        );
    }
    // A whole id still works: the HEARTBEAT asked for by its id 0.
    s.send(&request_message(0.0));
    assert_eq!(
        s.ack_of(MavCmd::MAV_CMD_REQUEST_MESSAGE),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    s.stop();
}

#[test]
fn two_motor_failures_in_one_datagram_are_both_carried_out_and_instance_0_stops_all_eight() {
    let mut s = Sitl::start(2.0, "inject");
    assert_eq!(s.param_set_int32("SYS_FAILURE_EN", 1), Some(1));
    s.arm();
    s.ask_takeoff();
    assert!(s
        .recv_until(Duration::from_secs(30), |m| {
            matches!(m, MavMessage::GLOBAL_POSITION_INT(g) if g.relative_alt > 900)
        })
        .is_some());
    // Motors 2 and 6 off, back to back in one write: two acknowledgements, two texts, and
    // both rotors slow while the other six carry on.
    let mut both = inject_frame(&mut s, 1.0, 2.0);
    both.extend(inject_frame(&mut s, 1.0, 6.0));
    s.send_bytes(&both);
    let (results, texts) = inject_answers(&mut s, 2, Duration::from_secs(5));
    assert_eq!(results, [MavResult::MAV_RESULT_ACCEPTED; 2], "{texts:?}");
    assert_eq!(
        texts,
        [
            "failure injected: motor 2 off",
            "failure injected: motor 6 off"
        ]
    );
    let slow = |r: &[[i32; 4]; 2]| {
        let others = [r[0][0], r[0][2], r[0][3], r[1][0], r[1][2], r[1][3]];
        let least = others.into_iter().min().unwrap_or(0);
        least > 1000 && r[0][1] < least / 2 && r[1][1] < least / 2
    };
    assert!(
        esc_rpm_until(&mut s, Duration::from_secs(10), slow),
        "motors 2 and 6 did not both slow"
    );
    // Instance 0: every motor (MAVLink's "0 to signal all").
    let all = inject_frame(&mut s, 1.0, 0.0);
    s.send_bytes(&all);
    let (results, texts) = inject_answers(&mut s, 1, Duration::from_secs(5));
    assert_eq!(results, [MavResult::MAV_RESULT_ACCEPTED]);
    assert_eq!(texts, ["failure injected: all motors off"]);
    assert!(
        esc_rpm_until(&mut s, Duration::from_secs(15), |r| r
            .iter()
            .flatten()
            .all(|x| x.abs() < 100)),
        "not all eight motors stopped"
    );
    assert_eq!(
        s.command(
            MavCmd::MAV_CMD_INJECT_FAILURE,
            [101.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            1
        ),
        Some(MavResult::MAV_RESULT_ACCEPTED),
        "all restored"
    );
    s.stop();
}
