"""QGroundControl's initial connect, replayed with pymavlink (no QGC binary here).

The sequence and the timeouts are QGC's (src/Vehicle/InitialConnectStateMachine.cc,
ParameterManager.cc, PlanManager.cc, the PX4 plugin's setup components): AUTOPILOT_VERSION,
PROTOCOL_VERSION (4.x), AVAILABLE_MODES, COMPONENT_METADATA / _INFORMATION (the metadata download
itself: test_qgc_metadata.py), the whole parameter
list, the mission, then fence and rally when the capability bits say so, SYSTEM_TIME, gimbal
manager requests. The test fails on a request QGC would wait for in vain, a parameter QGC's PX4
plugin reads that is missing or of the wrong type, a vehicle QGC would call not set up, or a
capability bit that is set but not served."""

import struct
import time

from conftest import Sitl
from pymavlink import mavutil

M = mavutil.mavlink

# Parameters QGC's PX4 plugin reads without checking they exist (the "Parameters are missing
# from firmware" popup), with their type in QGC's bundled PX4 metadata.
INT32 = ["SYS_AUTOSTART", "MAV_SYS_ID", "SYS_PARAM_VER", "SYS_HAS_MAG", "CAL_GYRO0_ID", "CAL_ACC0_ID",
         "CAL_MAG0_ID", "CAL_MAG1_ID", "CAL_MAG2_ID", "CAL_MAG3_ID", "CAL_MAG0_ROT", "CAL_MAG1_ROT",
         "CAL_MAG2_ROT", "CAL_MAG3_ROT", "SENS_BOARD_ROT", "COM_RC_IN_MODE", "RC_MAP_ROLL", "RC_MAP_PITCH",
         "RC_MAP_YAW", "RC_MAP_THROTTLE", "RC_MAP_FLAPS", "RC_MAP_AUX1", "RC_MAP_AUX2", "COM_FLTMODE1",
         "COM_FLTMODE2", "COM_FLTMODE3", "COM_FLTMODE4", "COM_FLTMODE5", "COM_FLTMODE6", "BAT1_SOURCE",
         "COM_LOW_BAT_ACT", "NAV_RCL_ACT", "NAV_DLL_ACT", "COM_DL_LOSS_T", "GF_ACTION", "TRIG_MODE",
         "UAVCAN_ENABLE", "BAT1_N_CELLS", "SYS_HITL",
         # The setup pages' reads (docs/sitl-mavlink.md, *QGroundControl's parameter audit*):
         # the flight modes page and its summary, the Safety page.
         "RC_MAP_FLTMODE", "RC_MAP_MODE_SW", "COM_OBS_AVOID"]
REAL32 = ["RTL_RETURN_ALT", "RTL_DESCEND_ALT", "RTL_LAND_DELAY", "COM_RC_LOSS_T", "BAT_LOW_THR", "BAT_CRIT_THR",
          "BAT_EMERGEN_THR", "GF_MAX_HOR_DIST", "GF_MAX_VER_DIST", "SENS_DPRES_OFF", "SENS_BOARD_X_OFF",
          "SENS_BOARD_Y_OFF", "SENS_BOARD_Z_OFF", "BAT1_V_CHARGED", "BAT1_V_EMPTY",
          "COM_DISARM_LAND", "MPC_LAND_SPEED",  # the last two: the Safety page
          "BAT1_V_LOAD_DROP", "CP_DIST", "MPC_XY_VEL_MAX"]  # the power page, Safety, the PX4 plugin
# Honest values of the ones added by the audit: no RC switch, no collision prevention (no distance
# sensor), no obstacle avoidance, the modelled pack's load drop per cell.
AUDITED = {"RC_MAP_FLTMODE": 0, "RC_MAP_MODE_SW": 0, "COM_OBS_AVOID": 0, "CP_DIST": -1.0,
           "BAT1_V_LOAD_DROP": 0.24}

# QGC waits 3 s for a COMMAND_ACK (then retries twice): an answer after 1 s is already a stall.
ACK_WITHIN_S = 1.0


class Qgc:
    """A GCS of sysid 255 / compid 190 that keeps every message (nothing filtered away)."""

    def __init__(self, port):
        self.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        self.m.target_system, self.m.target_component = 1, 1
        self.log = []
        self.last_hb = 0.0
        self.v1_frames = 0

    def pump(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if time.monotonic() - self.last_hb >= 1.0:
                self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
                self.last_hb = time.monotonic()
            msg = self.m.recv_match(blocking=True, timeout=0.02)
            # pymavlink 2.4's dialect lacks a few messages (PROTOCOL_VERSION): it returns them as
            # UNKNOWN_<id>, the whole frame as data and no header.
            unknown = msg is not None and msg.get_type().startswith("UNKNOWN_")
            if msg is None or (msg.get_srcSystem() != 1 and not unknown):
                continue
            if msg.get_type() != "HEARTBEAT" and not unknown and msg.get_msgbuf()[0] != 0xFD:
                self.v1_frames += 1
            self.log.append((time.monotonic(), msg))

    def until(self, cond, timeout):
        """The first message logged from now on for which cond holds, or None."""
        start = len(self.log)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for _, msg in self.log[start:]:
                if cond(msg):
                    return msg
            start = len(self.log)
            self.pump(0.02)
        return None

    def request_message(self, msg_id, *params):
        """REQUEST_MESSAGE as QGC sends it; returns (ACK result, the message if it came)."""
        p = list(params) + [0.0] * (6 - len(params))
        mark = len(self.log)
        self.m.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, *p)
        ack = self.until(lambda x: x.get_type() == "COMMAND_ACK" and x.command == M.MAV_CMD_REQUEST_MESSAGE, ACK_WITHIN_S)
        self.pump(0.2)
        # pymavlink 2.4's common dialect lacks some messages (PROTOCOL_VERSION): UNKNOWN_<id>.
        got = [x for _, x in self.log[mark:] if x.get_msgId() == msg_id or x.get_type() == f"UNKNOWN_{msg_id}"]
        return (None if ack is None else ack.result), (got[0] if got else None)

    def download(self, mission_type):
        """PlanManager's read: MISSION_REQUEST_LIST, MISSION_REQUEST_INT per item, MISSION_ACK."""
        self.m.mav.mission_request_list_send(1, 1, mission_type)
        count = self.until(lambda x: x.get_type() == "MISSION_COUNT" and x.mission_type == mission_type, 1.5)
        assert count is not None, f"no MISSION_COUNT for mission_type {mission_type} within QGC's 1.5 s"
        items = []
        for seq in range(count.count):
            self.m.mav.mission_request_int_send(1, 1, seq, mission_type)
            item = self.until(lambda x: x.get_type() == "MISSION_ITEM_INT" and x.seq == seq, 0.25 * 6)
            assert item is not None, f"mission_type {mission_type}: item {seq} never came"
            items.append(item)
        self.m.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, mission_type)
        return items


def test_qgroundcontrols_initial_connect_finds_every_answer_parameter_and_capability(tmp_path):
    sitl = Sitl(["udpin:127.0.0.1:0"], tmp_path, speed=1.0)
    port = sitl.port()
    try:
        q = Qgc(port)
        q.pump(0.1)
        assert q.until(lambda x: x.get_type() == "HEARTBEAT", 5) is not None

        # 1. AUTOPILOT_VERSION: a DEV build (no "not latest stable" prompt), a real version.
        result, av = q.request_message(148)
        assert result == M.MAV_RESULT_ACCEPTED and av is not None
        assert av.flight_sw_version != 0 and av.flight_sw_version & 0xFF == M.FIRMWARE_VERSION_TYPE_DEV
        assert (av.flight_sw_version >> 24, (av.flight_sw_version >> 16) & 0xFF) == (1, 15)
        caps = av.capabilities
        # 2. PROTOCOL_VERSION (QGC 4.x falls back to MAVLink 1 without it).
        result, pv = q.request_message(300)
        assert result == M.MAV_RESULT_ACCEPTED and pv is not None
        if pv.get_type() == "UNKNOWN_300":
            frame = bytes(pv.data)
            raw = frame[10:10 + frame[1]].ljust(6, b"\0")  # MAVLink 2 payload, zeros trimmed
        else:
            raw = struct.pack("<HHH", pv.version, pv.min_version, pv.max_version)
        assert struct.unpack("<HHH", raw[:6])[2] == 200, "max_version 200: MAVLink 2"
        # 3.-4. Standard modes, component metadata and information (answered, the download is in
        # test_qgc_metadata.py), gimbal manager: refused at once is fine, silence costs 9 s each.
        for msg_id, p2 in ((435, 1), (397, 0), (395, 0), (280, 0)):
            result, _ = q.request_message(msg_id, p2)
            assert result is not None, f"REQUEST_MESSAGE {msg_id} unanswered within {ACK_WITHIN_S} s"

        # 5. The whole parameter list (to component 0, as QGC asks), within QGC's 5 s.
        mark = len(q.log)
        q.m.mav.param_request_list_send(1, 0)
        params, counts, hash_check = {}, set(), None
        t0 = time.monotonic()
        while time.monotonic() - t0 < 5 and (not counts or len(params) < max(counts)):
            q.pump(0.1)
            for _, p in q.log[mark:]:
                if p.get_type() != "PARAM_VALUE":
                    continue
                if p.param_id == "_HASH_CHECK":
                    hash_check = p
                    continue
                counts.add(p.param_count)
                params[p.param_id] = p
        assert len(counts) == 1, f"param_count changed: {counts}"
        count = counts.pop()
        assert sorted(p.param_index for p in params.values()) == list(range(count)), "indices 0..N-1, no gaps"
        assert hash_check is not None and hash_check.param_type == M.MAV_PARAM_TYPE_UINT32
        missing = [n for n in INT32 + REAL32 if n not in params]
        assert not missing, f"QGC would say 'Parameters are missing from firmware': {missing}"
        wrong = [n for n in INT32 if params[n].param_type != M.MAV_PARAM_TYPE_INT32]
        wrong += [n for n in REAL32 if params[n].param_type != M.MAV_PARAM_TYPE_REAL32]
        assert not wrong, f"not of PX4's type (QGC decodes by it): {wrong}"

        def i32(name):
            return struct.unpack("<i", struct.pack("<f", params[name].param_value))[0]

        # The setup pages' "complete" rules (AirframeComponent, SensorsComponent,
        # PX4RadioComponent, PowerComponent): no "vehicle components require setup".
        assert i32("SYS_AUTOSTART") != 0
        assert i32("CAL_GYRO0_ID") != 0 and i32("CAL_ACC0_ID") != 0
        assert i32("SYS_HAS_MAG") == 0 or i32("CAL_MAG0_ID") != 0
        assert i32("COM_RC_IN_MODE") == 1 or all(i32(f"RC_MAP_{a}") != 0 for a in ("ROLL", "PITCH", "YAW", "THROTTLE"))
        assert i32("BAT1_SOURCE") == -1
        for name, value in AUDITED.items():
            got = i32(name) if name in INT32 else params[name].param_value
            assert abs(got - value) < 1e-6, f"{name} = {got}, want {value}"
        # The return's loiter altitude is PX4's and settable now (the Safety page's "Loiter
        # Altitude"); its return altitude PX4's 60 m.
        assert abs(params["RTL_DESCEND_ALT"].param_value - 30.0) < 1e-6
        assert abs(params["RTL_RETURN_ALT"].param_value - 60.0) < 1e-6

        # QGC's "cache matches" answer is taken without an echo or an error.
        mark = len(q.log)
        q.m.mav.param_set_send(1, 1, b"_HASH_CHECK", hash_check.param_value, M.MAV_PARAM_TYPE_UINT32)
        q.pump(0.5)
        assert not [x for _, x in q.log[mark:] if x.get_type() == "PARAM_VALUE" and x.param_id == "_HASH_CHECK"]

        # 6.-8. Mission, then fence and rally when the capability bits say they are served.
        q.download(M.MAV_MISSION_TYPE_MISSION)
        served = {M.MAV_PROTOCOL_CAPABILITY_MISSION_INT, M.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                  M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE}
        if caps & M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE:
            q.download(M.MAV_MISSION_TYPE_FENCE)
            served.add(M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE)
        if caps & M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY:
            q.download(M.MAV_MISSION_TYPE_RALLY)
            served.add(M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
        if caps & M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT:
            q.m.mav.command_int_send(1, 1, 0, M.MAV_CMD_REQUEST_MESSAGE, 0, 0, 148, 0, 0, 0, 0, 0, 0)
            ack = q.until(lambda x: x.get_type() == "COMMAND_ACK" and x.command == M.MAV_CMD_REQUEST_MESSAGE, ACK_WITHIN_S)
            assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, "COMMAND_INT not served"
            served.add(M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
        if caps & M.MAV_PROTOCOL_CAPABILITY_FTP:
            # ListDirectory of "/": any FTP answer (ACK or NAK) proves the service.
            payload = struct.pack("<HBBBBBBI", 1, 0, 3, 1, 0, 0, 0, 0) + b"/"
            q.m.mav.file_transfer_protocol_send(0, 1, 1, payload.ljust(251, b"\0"))
            ftp = q.until(lambda x: x.get_type() == "FILE_TRANSFER_PROTOCOL", ACK_WITHIN_S)
            assert ftp is not None, "FTP capability set but no FTP answer"
            served.add(M.MAV_PROTOCOL_CAPABILITY_FTP)
        # Offboard setpoint capabilities are flown in the offboard tests (tests/sitl_mavlink.rs).
        served |= {M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
                   M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
                   M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET}
        unserved = [b for b in range(32) if caps & (1 << b) and (1 << b) not in served]
        assert not unserved, f"capability bits set but not checked served: {[1 << b for b in unserved]}"

        # 9. After the parameters: SYSTEM_TIME twice; then what the instrument panel needs.
        for _ in range(2):
            q.m.mav.system_time_send(int(time.time() * 1e6), 0)
        mark = len(q.log)
        q.pump(4.0)
        window = q.log[mark:]
        kinds = {x.get_type() for _, x in window}
        for needed in ("HEARTBEAT", "SYS_STATUS", "EXTENDED_SYS_STATE", "ATTITUDE", "VFR_HUD", "GLOBAL_POSITION_INT",
                       "HOME_POSITION", "BATTERY_STATUS"):
            assert needed in kinds, f"{needed} not streamed"
        beats = [t for t, x in window if x.get_type() == "HEARTBEAT"]
        assert max(b - a for a, b in zip(beats, beats[1:])) < 3.5, "QGC calls a vehicle lost after 3.5 s"
        assert q.v1_frames == 0, "QGC master shows a popup for non-heartbeat MAVLink 1"
    finally:
        sitl.stop()
