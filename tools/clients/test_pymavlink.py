"""pymavlink (PyPI, pinned) against `octoftc sitl`: identity and modes, parameters, arm/takeoff/land,
mission round trip, failure injection with STATUSTEXT and ESC_STATUS, and the tlog."""

import math
import pathlib
import struct
import subprocess
import sys
import time

from mav import command, decode_param, pause, esc_info, esc_status, home_alt, mavutil, set_param, status_texts, wait

MAV = mavutil.mavlink


def f32(v):
    return struct.unpack("<f", struct.pack("<f", v))[0]


def fly_up(m, altitude=1.0):
    assert command(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MAV.MAV_RESULT_ACCEPTED
    amsl = home_alt(m) + altitude
    assert command(m, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, amsl) == MAV.MAV_RESULT_ACCEPTED
    up = wait(m, "GLOBAL_POSITION_INT", 60, lambda p: p.relative_alt > 0.9 * altitude * 1000)
    assert up is not None, "did not climb"


def test_heartbeat_identity_and_px4_mode_names(pymav):
    m, _ = pymav
    hb = wait(m, "HEARTBEAT", 5, lambda h: m.target_system == 1)
    assert hb.type == MAV.MAV_TYPE_OCTOROTOR
    assert hb.autopilot == MAV.MAV_AUTOPILOT_PX4
    assert hb.get_srcComponent() == 1
    assert m.flightmode == "LOITER"
    # pymavlink's set_mode speaks PX4's encoding (DO_SET_MODE with main/sub modes).
    m.set_mode("POSCTL")
    assert wait(m, "HEARTBEAT", 5, lambda h: mavutil.mode_string_v10(h) == "POSCTL") is not None
    m.set_mode("LOITER")
    assert wait(m, "HEARTBEAT", 5, lambda h: mavutil.mode_string_v10(h) == "LOITER") is not None
    # A manual mode needs RC: refused with a reason.
    assert command(m, MAV.MAV_CMD_DO_SET_MODE, 1, 1, 0) == MAV.MAV_RESULT_DENIED
    assert any("RC" in t for t in status_texts(m, 3, "RC"))
    # AUTOPILOT_VERSION with MISSION_INT, bytewise params and MAVLink 2.
    # As PX4: the message first, then the ACK.
    m.mav.command_long_send(1, 1, MAV.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    av = wait(m, "AUTOPILOT_VERSION", 3)
    assert wait(m, "COMMAND_ACK", 3, lambda a: a.command == MAV.MAV_CMD_REQUEST_MESSAGE).result == MAV.MAV_RESULT_ACCEPTED
    assert av.capabilities & 4 and av.capabilities & 16 and av.capabilities & 8192


def test_full_parameter_list_and_set_with_echo(pymav):
    m, sitl = pymav
    m.mav.param_request_list_send(1, 1)
    seen, count, hash_check = {}, None, None
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and (count is None or len(seen) < count):
        p = wait(m, "PARAM_VALUE", 2)
        if p is None:
            break
        if p.param_id == "_HASH_CHECK":
            # PX4's cache check for QGroundControl, first, outside the indices.
            assert not seen and p.param_index == 65535 and p.param_type == MAV.MAV_PARAM_TYPE_UINT32
            hash_check = p
            continue
        count = p.param_count
        seen[p.param_index] = (p.param_id, decode_param(p))
    assert hash_check is not None and hash_check.param_count == count
    assert count and sorted(seen) == list(range(count)), f"{len(seen)} of {count}"
    names = {v[0] for v in seen.values()}
    for n in ["FTC_MODE", "FDI_DROP_RATIO", "FDI_CONFIRM_S", "CTL_RATE_HZ", "MIS_TAKEOFF_ALT", "SYS_FAILURE_EN", "SMC_LAM_Z"]:
        assert n in names, n
    # A valid set is echoed with the new value, and persisted.
    assert abs(set_param(m, "MIS_TAKEOFF_ALT", 1.5, MAV.MAV_PARAM_TYPE_REAL32) - 1.5) < 1e-6
    # Out of range, NaN and a wrong type: refused, the old value echoed, a STATUSTEXT says why.
    assert abs(set_param(m, "MIS_TAKEOFF_ALT", 5000.0, MAV.MAV_PARAM_TYPE_REAL32) - 1.5) < 1e-6
    assert any("out of range" in t for t in status_texts(m, 3, "out of range"))
    assert abs(set_param(m, "MIS_TAKEOFF_ALT", math.nan, MAV.MAV_PARAM_TYPE_REAL32) - 1.5) < 1e-6
    assert abs(set_param(m, "MIS_TAKEOFF_ALT", 2.0, MAV.MAV_PARAM_TYPE_INT32) - 1.5) < 1e-6, "a wrong type is refused"
    assert set_param(m, "FTC_MODE", 2, MAV.MAV_PARAM_TYPE_INT32) == 2
    m.mav.param_request_read_send(1, 1, b"FTC_MODE", -1)
    assert decode_param(wait(m, "PARAM_VALUE", 3, lambda p: p.param_id == "FTC_MODE")) == 2
    time.sleep(0.5)
    saved = (sitl.state_dir / "parameters.params").read_text()
    assert "\tMIS_TAKEOFF_ALT\t1.5\t9" in saved, saved


def test_arm_takeoff_and_land(pymav):
    m, _ = pymav
    fly_up(m, 1.0)
    ext = wait(m, "EXTENDED_SYS_STATE", 5)
    assert ext.landed_state == MAV.MAV_LANDED_STATE_IN_AIR
    assert command(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 0) == MAV.MAV_RESULT_DENIED, "disarm in the air is refused"
    assert command(m, MAV.MAV_CMD_NAV_LAND) == MAV.MAV_RESULT_ACCEPTED
    down = wait(m, "HEARTBEAT", 90, lambda h: not h.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
    assert down is not None, "did not land and disarm"
    pos = wait(m, "GLOBAL_POSITION_INT", 3)
    assert pos.relative_alt < 150


def upload(m, items):
    m.mav.mission_count_send(1, 1, len(items), MAV.MAV_MISSION_TYPE_MISSION)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        r = wait(m, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 3)
        assert r is not None, "upload stalled"
        if r.get_type() == "MISSION_ACK":
            return r.type
        m.mav.send(items[r.seq])
    raise AssertionError("upload timed out")


def download(m):
    m.mav.mission_request_list_send(1, 1, MAV.MAV_MISSION_TYPE_MISSION)
    n = wait(m, "MISSION_COUNT", 3).count
    got = []
    for seq in range(n):
        m.mav.mission_request_int_send(1, 1, seq, MAV.MAV_MISSION_TYPE_MISSION)
        got.append(wait(m, "MISSION_ITEM_INT", 3, lambda i, s=seq: i.seq == s))
    m.mav.mission_ack_send(1, 1, MAV.MAV_MISSION_ACCEPTED, MAV.MAV_MISSION_TYPE_MISSION)
    return got


def square_items(m, lat0, lon0, side=2.0, alt=1.0):
    def ll(n, e):
        return (int(round((lat0 + math.degrees(n / 6371000.0)) * 1e7)),
                int(round((lon0 + math.degrees(e / (6371000.0 * math.cos(math.radians(lat0))))) * 1e7)))

    rel = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    items = [m.mav.mission_item_int_encode(1, 1, 0, rel, MAV.MAV_CMD_NAV_TAKEOFF, 1, 1, 0, 0, 0, math.nan, 0, 0, alt)]
    for n, e in [(0, 0), (side, 0), (side, side), (0, side), (0, 0)]:
        x, y = ll(n, e)
        items.append(m.mav.mission_item_int_encode(1, 1, len(items), rel, MAV.MAV_CMD_NAV_WAYPOINT, 0, 1, 0.5, 0.2, 0, math.nan, x, y, alt))
    items.append(m.mav.mission_item_int_encode(1, 1, len(items), MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1, 0.3, -1, 0, 0, 0, 0))
    items.append(m.mav.mission_item_int_encode(1, 1, len(items), MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_NAV_DELAY, 0, 1, 1.0, -1, -1, -1, 0, 0, 0))
    items.append(m.mav.mission_item_int_encode(1, 1, len(items), rel, MAV.MAV_CMD_NAV_LAND, 0, 1, 0, 0, 0, math.nan, 0, 0, 0))
    return items


def test_mission_upload_then_download_is_equal(pymav):
    m, _ = pymav
    o = wait(m, "GPS_GLOBAL_ORIGIN", 10)
    items = square_items(m, o.latitude * 1e-7, o.longitude * 1e-7)
    assert upload(m, items) == MAV.MAV_MISSION_ACCEPTED
    got = download(m)
    assert len(got) == len(items)
    for a, b in zip(items, got):
        for f in ["seq", "frame", "command", "x", "y", "autocontinue"]:
            assert getattr(a, f) == getattr(b, f), (f, a, b)
        for f in ["param1", "param2", "param3", "z"]:
            va, vb = f32(getattr(a, f)), f32(getattr(b, f))
            assert (math.isnan(va) and math.isnan(vb)) or va == vb, (f, va, vb)
    # A NaN coordinate and an unknown command are refused with the protocol's answer.
    bad = square_items(m, o.latitude * 1e-7, o.longitude * 1e-7)[:3]
    bad[2] = m.mav.mission_item_int_encode(1, 1, 2, MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MAV.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, bad[2].x, bad[2].y, math.nan)
    assert upload(m, bad) == MAV.MAV_MISSION_INVALID_PARAM7
    assert len(download(m)) == len(items), "a refused upload keeps the mission"
    jump = [m.mav.mission_item_int_encode(1, 1, 0, MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_DO_JUMP, 0, 1, 0, 3, 0, 0, 0, 0, 0)]
    assert upload(m, jump) == MAV.MAV_MISSION_ACCEPTED  # DO_JUMP is flown, as PX4 flies it
    m.mav.mission_clear_all_send(1, 1, MAV.MAV_MISSION_TYPE_MISSION)
    assert wait(m, "MISSION_ACK", 3).type == MAV.MAV_MISSION_ACCEPTED
    assert len(download(m)) == 0


def test_motor_failure_shows_in_statustext_and_esc_status(pymav):
    m, _ = pymav
    # Gated by SYS_FAILURE_EN, like PX4.
    assert command(m, MAV.MAV_CMD_INJECT_FAILURE, 101, 1, 6) == MAV.MAV_RESULT_DENIED
    assert set_param(m, "SYS_FAILURE_EN", 1, MAV.MAV_PARAM_TYPE_INT32) == 1
    fly_up(m, 1.0)
    pause(m, 1.0)
    assert command(m, MAV.MAV_CMD_INJECT_FAILURE, 101, 1, 6) == MAV.MAV_RESULT_ACCEPTED
    texts = status_texts(m, 30, "motor 6 failed")
    assert any(t.startswith("motor 6 failed, reconfigured: STSMC, 7 motors left") for t in texts), texts
    # Motor 6 is the second of motors 5-8. The fused FDI decides within a fraction of a
    # second, before the current sensor's lag (0.31 s) has shown the whole drop: wait for
    # the reported current to fall by 80 % and more, as the paper's Fig. 3 shows it.
    def dropped(st):
        s = esc_status(st)
        others = min(s["current"][0], s["current"][2], s["current"][3])
        return s["index"] == 4 and others > 1.0 and s["current"][1] < 0.2 * others

    st = wait(m, "UNKNOWN_291", 5, dropped)
    assert st is not None, "motor 6's reported current never fell by 80 %"
    s = esc_status(st)
    assert s["rpm"][1] < 0.8 * min(s["rpm"][0], s["rpm"][2], s["rpm"][3]), s
    info = wait(m, "UNKNOWN_290", 5, lambda i: esc_info(i)["index"] == 4)
    assert esc_info(info)["failure_flags"][1] != 0
    pos = wait(m, "GLOBAL_POSITION_INT", 3)
    assert pos.relative_alt > 700, "still flying on seven motors"
    assert command(m, MAV.MAV_CMD_NAV_LAND) == MAV.MAV_RESULT_ACCEPTED


def test_tlog_is_read_by_mavlogdump(pymav):
    m, sitl = pymav
    command(m, MAV.MAV_CMD_REQUEST_MESSAGE, 148)
    wait(m, "AUTOPILOT_VERSION", 3)
    sitl.stop()
    tlogs = sitl.logs(".tlog")
    assert tlogs, "no tlog written"
    out = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "HEARTBEAT,COMMAND_LONG,AUTOPILOT_VERSION", str(tlogs[-1])],
                         capture_output=True, text=True, timeout=60)
    if out.returncode != 0 or not out.stdout:
        # Older pymavlink wheels ship mavlogdump as a script only.
        out = subprocess.run(["mavlogdump.py", "--types", "HEARTBEAT,COMMAND_LONG,AUTOPILOT_VERSION", str(tlogs[-1])], capture_output=True, text=True, timeout=60)
    assert "AUTOPILOT_VERSION" in out.stdout, out.stderr[-2000:]
    assert "COMMAND_LONG" in out.stdout, "inbound messages are logged too"
    assert sitl.logs(".csv") and sitl.logs(".csv")[-1].stat().st_size > 100


def test_pymavlink_square_script_flies_through_four_failures(tmp_path):
    from conftest import Sitl

    # The SITL listens on a port of its own and the script, as a ground station sending to it,
    # makes itself known by its heartbeats.
    sitl = Sitl(["udpin:127.0.0.1:0"], tmp_path)
    try:
        out = subprocess.run([sys.executable, str(pathlib.Path(__file__).parent / "pymavlink_square.py"), "--url", f"udpout:127.0.0.1:{sitl.port()}", "--timeout", "200"],
                             capture_output=True, text=True, timeout=260)
    finally:
        sitl.stop()
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert "landed and disarmed after losing motors [6, 2, 4, 8]" in out.stdout
