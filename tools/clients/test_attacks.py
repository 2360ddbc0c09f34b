"""Attack tests: the SITL tried as an attacker and a careless operator would, with pymavlink.

Each test starts its own `octoftc sitl` listening on a free loopback port (`udpin`), so every
client socket is a peer of its own. The counts asserted here are the README's."""

import os
import pathlib
import signal
import socket
import struct
import subprocess
import threading
import time

import pytest

from conftest import Sitl, binary
from mav import command, decode_param, drain, pause, wait

from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
KEY = bytes(range(1, 33))
WRONG_KEY = bytes(range(2, 34))


def start(tmp_path, *extra, key=None, speed=4.0):
    if key is not None:
        k = tmp_path / "signing.key"
        k.write_text(key.hex() + "\n")
        os.chmod(k, 0o600)
    sitl = Sitl(["udpin:127.0.0.1:0"], tmp_path, speed=speed, extra=extra)
    return sitl, sitl.port()


def client(port, sysid=255, key=None, compid=190):
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=compid)
    if key is not None:
        m.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda *_: True)
    m.target_system, m.target_component = 1, 1
    m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    assert m.wait_heartbeat(timeout=10) is not None, "no heartbeat"
    return m


def param(m, name, timeout=3.0):
    drain(m)
    m.mav.param_request_read_send(1, 1, name.encode(), -1)
    p = wait(m, "PARAM_VALUE", timeout, lambda p: p.param_id == name)
    return None if p is None else decode_param(p)


def set_param(m, name, value, ptype=M.MAV_PARAM_TYPE_REAL32):
    wire = struct.unpack("<f", struct.pack("<i", int(value)))[0] if ptype == M.MAV_PARAM_TYPE_INT32 else float(value)
    drain(m)
    m.mav.param_set_send(1, 1, name.encode(), wire, ptype)
    p = wait(m, "PARAM_VALUE", 3.0, lambda p: p.param_id == name)
    return None if p is None else decode_param(p)


def state_changes(m):
    """One of each kind of state-changing message; returns how many were sent."""
    sends = [
        lambda: m.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
        lambda: m.mav.command_long_send(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0),
        lambda: m.mav.command_long_send(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, float("nan"), 0, 0, 498),
        lambda: m.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 2, 0, 0, 0, 0),
        lambda: m.mav.command_long_send(1, 1, M.MAV_CMD_INJECT_FAILURE, 0, 101, 1, 1, 0, 0, 0, 0),
        lambda: m.mav.command_int_send(1, 1, 0, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0, 0),
        lambda: m.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4 << 16),
        lambda: m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 7.5, M.MAV_PARAM_TYPE_REAL32),
        lambda: m.mav.param_set_send(1, 1, b"SYS_FAILURE_EN", struct.unpack("<f", struct.pack("<i", 1))[0], M.MAV_PARAM_TYPE_INT32),
        lambda: m.mav.mission_count_send(1, 1, 1, M.MAV_MISSION_TYPE_MISSION),
        lambda: m.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_MISSION),
        lambda: m.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 0, -10000, 0, 0, 0, 0, 0, 0, 0, 0),
        lambda: m.mav.setup_signing_send(1, 1, bytes(32), 0),
    ]
    for s in sends:
        s()
    return len(sends)


def accepted_acks(m, seconds):
    """COMMAND_ACKs with MAV_RESULT_ACCEPTED and MISSION_ACKs with MAV_MISSION_ACCEPTED read."""
    n = 0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        msg = m.recv_match(type=["COMMAND_ACK", "MISSION_ACK"], blocking=True, timeout=0.2)
        if msg is None:
            continue
        if msg.get_type() == "COMMAND_ACK" and msg.result == M.MAV_RESULT_ACCEPTED:
            n += 1
        if msg.get_type() == "MISSION_ACK" and msg.type == M.MAV_MISSION_ACCEPTED:
            n += 1
    return n


def test_strangers_unsigned_and_forged_state_changes_are_refused_and_the_signed_gcs_keeps_control(tmp_path):
    # Real time: pymavlink checks each signature in Python, about 400 messages/s.
    sitl, port = start(tmp_path, key=KEY, speed=1.0)
    try:
        gcs = client(port, 255, key=KEY)
        assert param(gcs, "MIS_TAKEOFF_ALT") is not None
        before = {n: param(gcs, n) for n in ("MIS_TAKEOFF_ALT", "SYS_FAILURE_EN")}
        attackers = {
            "stranger (sysid 99, unsigned)": client(port, 99),
            "stranger (sysid 99, signed with the key)": client(port, 99, key=KEY),
            "the GCS's sysid, unsigned": client(port, 255),
            "the GCS's sysid, forged signature": client(port, 255, key=WRONG_KEY),
        }
        sent = 0
        rounds = 5
        for _ in range(rounds):
            for a in attackers.values():
                sent += state_changes(a)
            pause(gcs, 0.2)
        accepted = sum(accepted_acks(a, 1.0) for a in attackers.values())
        # Nothing changed: disarmed, no mission, parameters as they were, the key unchanged.
        hb = wait(gcs, "HEARTBEAT", 3.0, lambda h: h.get_srcSystem() == 1)
        assert hb is not None and not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        assert {n: param(gcs, n) for n in before} == before
        gcs.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
        count = wait(gcs, "MISSION_COUNT", 3.0)
        assert count is not None and count.count == 0
        print(f"state-changing messages from attackers accepted: {accepted} of {sent}")
        assert sent == 4 * 13 * rounds
        assert accepted == 0
        # The signed GCS still commands (the key was not switched off by the strangers).
        assert set_param(gcs, "MIS_TAKEOFF_ALT", 3.5) == pytest.approx(3.5)
    finally:
        sitl.stop()


def test_a_replayed_signed_parameter_write_is_refused(tmp_path):
    sitl, port = start(tmp_path, key=KEY, speed=1.0)
    try:
        gcs = client(port, 255, key=KEY)
        # A signed PARAM_SET captured on the wire (packed by the GCS's own signing state).
        captured = gcs.mav.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", 4.0, M.MAV_PARAM_TYPE_REAL32).pack(gcs.mav)
        gcs.write(captured)
        # Its echo first (sent after the save), so no reply of it is taken for a later one's.
        echo = wait(gcs, "PARAM_VALUE", 3.0, lambda p: p.param_id == "MIS_TAKEOFF_ALT")
        assert echo is not None and echo.param_value == pytest.approx(4.0)
        assert param(gcs, "MIS_TAKEOFF_ALT") == pytest.approx(4.0)
        assert set_param(gcs, "MIS_TAKEOFF_ALT", 3.0) == pytest.approx(3.0)
        replayer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(10):
            replayer.sendto(captured, ("127.0.0.1", port))
            gcs.write(captured)
        pause(gcs, 0.5)
        assert param(gcs, "MIS_TAKEOFF_ALT") == pytest.approx(3.0)
    finally:
        sitl.stop()


def test_setup_signing_over_udp_is_refused_and_the_key_file_must_be_private(tmp_path):
    sitl, port = start(tmp_path)
    try:
        gcs = client(port, 255)
        gcs.mav.setup_signing_send(1, 1, KEY, 0)
        text = wait(gcs, "STATUSTEXT", 3.0, lambda t: "SETUP_SIGNING" in t.text)
        assert text is not None and "refused" in text.text
        # Still unsigned: an unsigned write is taken.
        assert set_param(gcs, "MIS_TAKEOFF_ALT", 3.5) == pytest.approx(3.5)
    finally:
        sitl.stop()
    key = tmp_path / "open.key"
    key.write_text(KEY.hex())
    os.chmod(key, 0o644)
    r = subprocess.run([binary(), "sitl", "--signing-key", str(key), "--state-dir", str(tmp_path / "s2"), "--duration", "1"], capture_output=True, text=True, timeout=30)
    assert r.returncode != 0 and "chmod 600" in r.stderr, r.stderr


def test_heartbeats_keep_their_rate_whatever_set_message_interval_says(tmp_path):
    sitl, port = start(tmp_path, speed=1.0)
    try:
        victim = client(port, 255)
        attacker = client(port, 255)
        results = []
        for interval in (-1, 0.5, 1e7):
            attacker.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 0, interval, 0, 0, 0, 0, 0)
            ack = wait(attacker, "COMMAND_ACK", 2.0, lambda a: a.command == M.MAV_CMD_SET_MESSAGE_INTERVAL)
            results.append(ack.result)
        assert results == [M.MAV_RESULT_DENIED] * 3
        # Fifteen messages asked for at 1 us: at most 200 Hz each and 1000 messages/s a link.
        for msg_id in (1, 30, 32, 33, 242, 245, 147, 290, 291, 36, 42, 74, 251, 49, 0):
            attacker.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1, 0, 0, 0, 0, 0)
        for msg_id in (30, 32, 33):
            attacker.mav.command_long_send(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 5000, 0, 0, 0, 0, 0)

        def rates(m, seconds):
            # A GCS's heartbeat (a client silent for PEER_TIMEOUT_S is dropped), and its
            # backlog read away: what was queued while another client was measured is not
            # its rate.
            m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            drain(m)
            counts = {}
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline:
                msg = m.recv_match(blocking=True, timeout=0.1)
                if msg is not None and msg.get_srcSystem() == 1:
                    counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
            return {k: v / seconds for k, v in counts.items()}

        pause(attacker, 0.5)
        a = rates(attacker, 4.0)
        v = rates(victim, 4.0)
        print(f"attacker's link {sum(a.values()):.0f} msg/s, heartbeat {a.get('HEARTBEAT', 0):.2f} Hz; victim {sum(v.values()):.0f} msg/s, heartbeat {v.get('HEARTBEAT', 0):.2f} Hz, attitude {v.get('ATTITUDE', 0):.1f} Hz")
        for r in (a, v):
            assert 0.7 <= r.get("HEARTBEAT", 0) <= 1.5
        assert sum(a.values()) <= 1000 * 1.2
        assert 150 <= a.get("ATTITUDE", 0) <= 230
        # The victim's link kept its own default rates.
        assert 15 <= v.get("ATTITUDE", 0) <= 25
        assert sum(v.values()) < 150
    finally:
        sitl.stop()


@pytest.mark.alone
def test_a_new_gcs_is_served_with_sixteen_chatty_peers_present(tmp_path):
    sitl, port = start(tmp_path, speed=1.0)
    stop = threading.Event()
    sent = [0]

    def chatter(k):
        mav = M.MAVLink(None, srcSystem=100 + k, srcComponent=1)
        frames = [
            mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav),
            mav.param_request_read_encode(1, 1, b"", 3).pack(mav),
            mav.command_long_encode(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0).pack(mav),
        ]
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.setblocking(False)
        i = 0
        while not stop.is_set():
            for _ in range(20):
                s.sendto(frames[i % 3], ("127.0.0.1", port))
                i += 1
            try:
                while s.recv(4096):
                    pass
            except BlockingIOError:
                pass
            time.sleep(0.01)
        sent[0] += i

    threads = [threading.Thread(target=chatter, args=(k,)) for k in range(16)]
    try:
        for t in threads:
            t.start()
        time.sleep(2.0)
        t0 = time.monotonic()
        gcs = client(port, 255)
        first = time.monotonic() - t0
        assert param(gcs, "MIS_TAKEOFF_ALT") is not None
        gcs.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        ack = wait(gcs, "COMMAND_ACK", 2.0, lambda a: a.command == M.MAV_CMD_REQUEST_MESSAGE)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
        att = 0
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            if gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.1) is not None:
                att += 1
        print(f"new GCS heard the vehicle {first:.2f} s after it spoke; {att / 2:.0f} ATTITUDE/s with 16 chatty peers")
        assert att >= 20
    finally:
        stop.set()
        for t in threads:
            t.join()
        sitl.stop()
    assert sent[0] > 16 * 1000


def test_no_acknowledged_parameter_is_lost_across_50_sigkills(tmp_path):
    base = {"MIS_TAKEOFF_ALT": 2.0, "SMC_EPS": 0.1, "RTL_RETURN_ALT": 3.0}
    # Per parameter, the values it may hold: the last acknowledged and any sent after it.
    allowed = {}
    checked = 0
    for run in range(50):
        sitl = Sitl(["udpin:127.0.0.1:0"], tmp_path, speed=4.0, extra=["--no-logs"])
        m = client(sitl.port(), 255)
        for name, values in allowed.items():
            v = param(m, name)
            assert any(v == pytest.approx(a) for a in values), f"run {run}: {name} = {v}, acknowledged {values[0]}"
            allowed[name] = [v]
            checked += 1
        # A parameter never written yet may keep the value it starts with (its default) if the
        # kill comes before its write is acknowledged.
        for n in base:
            if n not in allowed:
                allowed[n] = [param(m, n)]
        # Three writes in flight at once; killed the moment the second is acknowledged.
        values = {n: round(b + 0.01 * (run + 1), 4) for n, b in base.items()}
        for n, v in values.items():
            m.mav.param_set_send(1, 1, n.encode(), v, M.MAV_PARAM_TYPE_REAL32)
            allowed.setdefault(n, []).append(v)
        got = 0
        deadline = time.monotonic() + 3.0
        while got < 2 and time.monotonic() < deadline:
            p = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
            if p is not None and p.param_id in values and p.param_value == pytest.approx(values[p.param_id]):
                allowed[p.param_id] = [p.param_value]
                got += 1
        sitl.proc.send_signal(signal.SIGKILL)
        sitl.proc.wait()
        sitl.log.close()
        m.close()
        assert got == 2, f"run {run}: echoes missing"
    assert not list(tmp_path.glob("*.bad"))
    print(f"50 SIGKILLs, 100 acknowledged writes: {checked} values checked after restarts, none lost")


def test_a_parameter_that_cannot_be_saved_is_reported_and_not_set(tmp_path):
    sitl, port = start(tmp_path)
    try:
        m = client(port, 255)
        before = param(m, "MIS_TAKEOFF_ALT")
        # Root writes through read-only modes; a directory where the temporary file goes
        # fails for every user alike.
        (tmp_path / "parameters.params.tmp").mkdir()
        m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 6.0, M.MAV_PARAM_TYPE_REAL32)
        text = wait(m, "STATUSTEXT", 3.0, lambda t: "MIS_TAKEOFF_ALT" in t.text)
        assert text is not None and "not set" in text.text, text
        assert param(m, "MIS_TAKEOFF_ALT") == pytest.approx(before)
    finally:
        sitl.stop()


def test_a_cut_short_parameter_file_is_kept_aside_and_the_last_good_copy_used(tmp_path):
    sitl, port = start(tmp_path)
    m = client(port, 255)
    assert set_param(m, "MIS_TAKEOFF_ALT", 3.25) == pytest.approx(3.25)
    assert set_param(m, "MIS_TAKEOFF_ALT", 4.5) == pytest.approx(4.5)
    sitl.stop()
    m.close()
    f = tmp_path / "parameters.params"
    text = f.read_text()
    f.write_text(text[: len(text) // 2])
    sitl, port = start(tmp_path)
    try:
        m = client(port, 255)
        t = wait(m, "STATUSTEXT", 5.0, lambda t: "parameter file" in t.text)
        assert t is not None and t.severity == M.MAV_SEVERITY_CRITICAL, t
        assert param(m, "MIS_TAKEOFF_ALT") == pytest.approx(3.25)
        assert (tmp_path / "parameters.params.bad").exists()
    finally:
        sitl.stop()


def test_only_the_upload_partner_changes_a_mission_and_unflyable_items_are_refused_by_number(tmp_path):
    sitl, port = start(tmp_path)
    try:
        gcs = client(port, 255)
        other = client(port, 255)  # the same sysid on another socket: not the partner

        def item(seq, x, y, z, cmd=M.MAV_CMD_NAV_WAYPOINT, p2=0.0):
            return dict(seq=seq, frame=M.MAV_FRAME_LOCAL_NED, command=cmd, current=0, autocontinue=1,
                        param1=0, param2=p2, param3=0, param4=float("nan"), x=int(x * 1e4), y=int(y * 1e4), z=z)

        gcs.mav.mission_count_send(1, 1, 2, M.MAV_MISSION_TYPE_MISSION)
        req = wait(gcs, "MISSION_REQUEST_INT", 2.0)
        assert req is not None and req.seq == 0
        # The stranger answers first and tries to start its own upload: both denied.
        other.mav.mission_item_int_send(1, 1, mission_type=M.MAV_MISSION_TYPE_MISSION, **item(0, 900, 0, -500))
        other.mav.mission_count_send(1, 1, 1, M.MAV_MISSION_TYPE_MISSION)
        denied = [wait(other, "MISSION_ACK", 2.0) for _ in range(2)]
        assert all(d is not None and d.type == M.MAV_MISSION_DENIED for d in denied)
        gcs.mav.mission_item_int_send(1, 1, mission_type=M.MAV_MISSION_TYPE_MISSION, **item(0, 0, 0, -2.0, M.MAV_CMD_NAV_TAKEOFF))
        req = wait(gcs, "MISSION_REQUEST_INT", 2.0, lambda r: r.seq == 1)
        assert req is not None
        gcs.mav.mission_item_int_send(1, 1, mission_type=M.MAV_MISSION_TYPE_MISSION, **item(1, 5, 0, -2.0))
        ack = wait(gcs, "MISSION_ACK", 3.0)
        assert ack is not None and ack.type == M.MAV_MISSION_ACCEPTED
        gcs.mav.mission_request_int_send(1, 1, 1, M.MAV_MISSION_TYPE_MISSION)
        got = wait(gcs, "MISSION_ITEM_INT", 2.0)
        assert got is not None and got.x == 50000
        refused = 0
        for bad, word in ((item(1, 5, 0, 3.0), "below home"), (item(1, 900, 0, -2.0), "geofence"),
                          (item(1, 0, 0, -500.0), "geofence"), (item(1, 5, 0, -2.0, p2=3.4e38), "acceptance radius")):
            gcs.mav.mission_count_send(1, 1, 2, M.MAV_MISSION_TYPE_MISSION)
            assert wait(gcs, "MISSION_REQUEST_INT", 2.0, lambda r: r.seq == 0) is not None
            gcs.mav.mission_item_int_send(1, 1, mission_type=M.MAV_MISSION_TYPE_MISSION, **item(0, 0, 0, -2.0, M.MAV_CMD_NAV_TAKEOFF))
            assert wait(gcs, "MISSION_REQUEST_INT", 2.0, lambda r: r.seq == 1) is not None
            gcs.mav.mission_item_int_send(1, 1, mission_type=M.MAV_MISSION_TYPE_MISSION, **bad)
            ack = wait(gcs, "MISSION_ACK", 3.0)
            text = wait(gcs, "STATUSTEXT", 2.0, lambda t: "mission" in t.text)
            assert ack is not None and ack.type != M.MAV_MISSION_ACCEPTED
            assert text is not None and "item 1" in text.text and word in text.text, text.text
            refused += 1
        assert refused == 4
        # The accepted mission is still the one in force.
        gcs.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
        count = wait(gcs, "MISSION_COUNT", 2.0)
        assert count is not None and count.count == 2
    finally:
        sitl.stop()


@pytest.mark.alone
def test_an_inbound_flood_is_sampled_in_the_tlog_and_the_tlog_is_capped(tmp_path):
    sitl, port = start(tmp_path, speed=1.0)
    try:
        gcs = client(port, 255)
        assert set_param(gcs, "TLOG_MAX_MB", 1.0) == pytest.approx(1.0)
        mav = M.MAVLink(None, srcSystem=77, srcComponent=1)
        frame = mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = time.monotonic()
        n = 0
        while time.monotonic() - t0 < 3.0:
            for _ in range(100):
                s.sendto(frame, ("127.0.0.1", port))
                n += 1
            time.sleep(0.002)
        pause(gcs, 0.5)
    finally:
        sitl.stop()
    tlog = sitl.logs(".tlog")[-1]
    log = mavutil.mavlink_connection(str(tlog))
    recorded = 0
    while True:
        msg = log.recv_match()
        if msg is None:
            break
        if msg.get_srcSystem() == 77:
            recorded += 1
    print(f"flood of {n} frames in 3 s: {recorded} recorded in the tlog ({tlog.stat().st_size} bytes)")
    assert n > 20000
    assert recorded < 3.5 * (500 + n / 3 / 100) + 500


def test_sigterm_and_sigint_stop_the_sitl_even_at_the_slowest_speed(tmp_path):
    for sig in (signal.SIGTERM, signal.SIGINT):
        sitl = Sitl(["udpin:127.0.0.1:0"], tmp_path, speed=0.01, extra=["--no-logs"])
        time.sleep(0.5)
        t0 = time.monotonic()
        sitl.proc.send_signal(sig)
        sitl.proc.wait(timeout=10)
        took = time.monotonic() - t0
        sitl.log.close()
        print(f"{sig.name}: stopped in {took:.2f} s")
        assert took < 6.0


def statustext(m, needle, timeout=3.0):
    t = wait(m, "STATUSTEXT", timeout, lambda t: needle in t.text)
    return None if t is None else t.text


def test_small_bad_inputs_are_refused_with_a_reason(tmp_path):
    # Issue 20's "smaller bad inputs", as a careless or hostile GCS sends them.
    sitl, port = start(tmp_path, "--no-logs")
    try:
        m = client(port, 255)
        # REQUEST_MESSAGE with a NaN id: once a HEARTBEAT and ACCEPTED (NaN cast to id 0).
        drain(m)
        assert command(m, M.MAV_CMD_REQUEST_MESSAGE, float("nan")) == M.MAV_RESULT_DENIED
        assert statustext(m, "REQUEST_MESSAGE refused: message id NaN") is not None
        # DO_ORBIT with an infinite radius: refused for its radius (once the default 1 m).
        drain(m)
        nan = float("nan")
        assert command(m, M.MAV_CMD_DO_ORBIT, float("inf"), 1.0, 0, nan, nan, nan, nan) == M.MAV_RESULT_DENIED
        assert statustext(m, "orbit refused: radius inf") is not None
        # Three motors off by failure injection: arming refused, the reason said (once armed,
        # sitting at 0 m without a word).
        assert set_param(m, "SYS_FAILURE_EN", 1, M.MAV_PARAM_TYPE_INT32) == 1
        for motor in (1, 2, 3):
            assert command(m, M.MAV_CMD_INJECT_FAILURE, 101, 1, motor) == M.MAV_RESULT_ACCEPTED
        drain(m)
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_DENIED
        assert statustext(m, "arming refused: motor 1, 2, 3 failed") is not None
        assert command(m, M.MAV_CMD_INJECT_FAILURE, 101, 0, 0) == M.MAV_RESULT_ACCEPTED
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
    finally:
        sitl.stop()


# Issue 20's hardening: strangers cannot starve the GCS; descriptors, storage and logs stay bounded;
# an unsigned link on the network is said and `--require-signing` refuses unsigned changes.


def vehicle_rate(m, msg_type, seconds):
    """Messages of `msg_type` per second of vehicle time (their time_boot_ms) received in
    `seconds` of wall time, reading everything (a GCS's heartbeat each second)."""
    stamps = []
    deadline = time.monotonic() + seconds
    beat = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= beat:
            m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            beat = time.monotonic() + 1.0
        msg = m.recv_match(blocking=True, timeout=0.1)
        if msg is not None and msg.get_type() == msg_type and msg.get_srcSystem() == 1:
            stamps.append(msg.time_boot_ms)
    if len(stamps) < 2 or stamps[-1] <= stamps[0]:
        return 0.0
    return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)


@pytest.mark.alone
def test_a_gcs_keeps_its_place_and_its_attitude_rate_while_200_stranger_ports_heartbeat(tmp_path):
    sitl, port = start(tmp_path, "--no-logs", speed=1.0)
    stop = threading.Event()
    sent = [0]

    def strangers():
        socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(200)]
        for s in socks:
            s.bind(("127.0.0.1", 0))
        mav = M.MAVLink(None, srcSystem=99, srcComponent=1)
        hb = mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav)
        while not stop.is_set():
            # Each port twice a second at least, 200 ports: the 64-place table turns over
            # many times a second.
            for s in socks:
                s.sendto(hb, ("127.0.0.1", port))
                sent[0] += 1
            time.sleep(0.05)
        for s in socks:
            s.close()

    flood = threading.Thread(target=strangers)
    try:
        gcs = client(port, 255)
        set_rate = 50.0
        assert command(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 1e6 / set_rate) == M.MAV_RESULT_ACCEPTED
        quiet = vehicle_rate(gcs, "ATTITUDE", 1.0)
        flood.start()
        pause(gcs, 0.5)
        under = vehicle_rate(gcs, "ATTITUDE", 3.0)
    finally:
        stop.set()
        if flood.is_alive():
            flood.join()
        sitl.stop()
    print(f"ATTITUDE set to {set_rate:.0f} Hz: {quiet:.1f} Hz alone, {under:.1f} Hz (vehicle time) while 200 stranger ports sent {sent[0]} heartbeats")
    assert sent[0] > 200 * 20
    assert quiet >= 0.8 * set_rate
    assert under >= 0.8 * set_rate


def open_fds(pid):
    return len(os.listdir(f"/proc/{pid}/fd"))


def test_tcp_connections_beyond_the_cap_are_closed_and_a_parameter_save_still_succeeds(tmp_path):
    import resource

    cap = 16  # the default of --tcp-max-clients
    sitl = Sitl(["udpin:127.0.0.1:0", "tcpin:127.0.0.1:0"], tmp_path, extra=["--no-logs"])
    udp_port, tcp_port = sitl.port(0), sitl.port(1)
    conns = []
    try:
        gcs = client(udp_port, 255)
        # Descriptors for the stack's own files and the capped clients (at most three each),
        # and no more: 60 connections beyond the cap would exhaust them.
        limit = open_fds(sitl.proc.pid) + 3 * cap + 8
        resource.prlimit(sitl.proc.pid, resource.RLIMIT_NOFILE, (limit, limit))
        for _ in range(cap + 60):
            c = socket.create_connection(("127.0.0.1", tcp_port), timeout=5)
            c.settimeout(3.0)
            conns.append(c)
        served = closed = stuck = 0
        for c in conns:
            try:
                data = c.recv(4096)
            except ConnectionResetError:
                data = b""
            except socket.timeout:
                data = None
            if data is None:
                stuck += 1
            elif data:
                served += 1
            else:
                closed += 1
        # A parameter save still finds a descriptor for its temporary file.
        text = statustext(gcs, "not set", timeout=0.1)
        assert text is None, text
        assert set_param(gcs, "MIS_TAKEOFF_ALT", 3.75) == pytest.approx(3.75)
        print(f"{cap + 60} TCP connections: {served} served, {closed} closed by the vehicle, {stuck} left unanswered; the parameter save succeeded")
        assert (served, closed, stuck) == (cap, 60, 0)
    finally:
        for c in conns:
            c.close()
        sitl.stop()


class Renames:
    """Counts the files renamed into a directory (inotify IN_MOVED_TO): each atomic save of
    the parameter file is one. IN_MOVED_FROM is watched too: inotify merges an event with an
    identical one queued just before it, and the temporary file's leaving keeps them apart."""

    IN_MOVED_FROM = 0x40
    IN_MOVED_TO = 0x80

    def __init__(self, directory, name):
        import ctypes

        self.libc = ctypes.CDLL(None, use_errno=True)
        self.fd = self.libc.inotify_init1(os.O_NONBLOCK)
        assert self.fd >= 0
        assert self.libc.inotify_add_watch(self.fd, str(directory).encode(), self.IN_MOVED_FROM | self.IN_MOVED_TO) >= 0
        self.name = name.encode()
        self.count = 0

    def poll(self):
        while True:
            try:
                data = os.read(self.fd, 65536)
            except BlockingIOError:
                return self.count
            i = 0
            while i < len(data):
                _wd, mask, _cookie, n = struct.unpack_from("iIII", data, i)
                if mask & self.IN_MOVED_TO and data[i + 16:i + 16 + n].rstrip(b"\0") == self.name:
                    self.count += 1
                i += 16 + n

    def close(self):
        os.close(self.fd)


def saved_value(path, name):
    for line in path.read_text().splitlines():
        f = line.split()
        if len(f) >= 4 and f[2] == name:
            return float(f[3])
    return None


def test_a_parameter_write_flood_is_saved_in_groups_and_each_echo_comes_after_its_save(tmp_path):
    sitl, port = start(tmp_path, "--no-logs")
    renames = Renames(tmp_path, "parameters.params")
    try:
        gcs = client(port, 255)
        f = tmp_path / "parameters.params"
        n = 300
        values = [round(2.0 + 0.001 * (k + 1), 4) for k in range(n)]
        echoes = []
        early = []
        renames.poll()
        saves0 = renames.count
        t0 = time.monotonic()
        for k, v in enumerate(values):
            gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", v, M.MAV_PARAM_TYPE_REAL32)
            # Read what has come; each echo's value must already be on disk (or a later one).
            while True:
                p = gcs.recv_match(type="PARAM_VALUE", blocking=k % 10 == 9, timeout=0.01)
                if p is None:
                    break
                if p.param_id == "MIS_TAKEOFF_ALT":
                    echoes.append(p.param_value)
                    on_disk = saved_value(f, "MIS_TAKEOFF_ALT")
                    if on_disk is None or on_disk < p.param_value - 1e-6:
                        early.append((p.param_value, on_disk))
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and (not echoes or echoes[-1] != pytest.approx(values[-1])):
            p = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
            if p is not None and p.param_id == "MIS_TAKEOFF_ALT":
                echoes.append(p.param_value)
        took = time.monotonic() - t0
        saves = renames.poll() - saves0
        print(f"{n} PARAM_SETs in {took:.2f} s: {saves} saves of the parameter file, {len(echoes)} echoes and notifications, none before its save")
        assert not early, early[:5]
        assert echoes and echoes[-1] == pytest.approx(values[-1])
        assert saved_value(f, "MIS_TAKEOFF_ALT") == pytest.approx(values[-1])
        # One save per 100 ms window at most (and the first at once).
        assert 1 <= saves <= took / 0.1 + 2
    finally:
        renames.close()
        sitl.stop()


def test_a_stranger_flood_writes_a_bounded_log_and_says_how_many_lines_it_suppressed(tmp_path, monkeypatch):
    monkeypatch.setenv("RUST_LOG", "info")
    sitl, port = start(tmp_path, "--no-logs")
    sent = 0
    try:
        gcs = client(port, 255)
        mav = M.MAVLink(None, srcSystem=99, srcComponent=1)
        frames = [
            mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav),
            mav.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", 9.0, M.MAV_PARAM_TYPE_REAL32).pack(mav),
            mav.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_MISSION).pack(mav),
            mav.param_request_read_encode(1, 1, b"NO_SUCH_PARAM", -1).pack(mav),
        ]
        socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(8)]
        for r in range(400):
            for s in socks:
                s.sendto(frames[r % len(frames)], ("127.0.0.1", port))
                sent += 1
            if r % 50 == 49:
                pause(gcs, 0.05)
        pause(gcs, 0.5)
        assert param(gcs, "MIS_TAKEOFF_ALT") != pytest.approx(9.0)
        for s in socks:
            s.close()
    finally:
        sitl.stop()
    import re

    log = [re.sub(r"\x1b\[[0-9;]*m", "", l) for l in (tmp_path / "sitl.log").read_text().splitlines()]
    refused = [l for l in log if "message refused" in l or "unknown parameter" in l]
    # Each kind's count (the line after its interval, or the last report at shutdown), not the
    # shutdown line's total (log_lines_suppressed).
    suppressed = sum(int(n) for l in log for n in re.findall(r"\bsuppressed=(\d+)", l))
    print(f"{sent} stranger frames: {len(log)} log lines ({len(refused)} of refusals), {suppressed} suppressed lines counted")
    assert sent == 3200
    assert len(log) < 200
    assert suppressed > 1000


def test_an_unsigned_link_on_the_network_is_said_and_require_signing_refuses_unsigned_changes(tmp_path):
    # Bound beyond loopback: anyone on the network may reach it.
    sitl = Sitl(["udpin:0.0.0.0:0"], tmp_path, extra=["--no-logs", "--require-signing"])
    port = sitl.port()
    try:
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        m.target_system, m.target_component = 1, 1
        m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        warning = wait(m, "STATUSTEXT", 5.0, lambda t: "unsigned" in t.text)
        assert warning is not None and warning.severity == M.MAV_SEVERITY_WARNING, warning
        # Read-only requests are answered; unsigned changes refused, from the GCS's own id.
        before = param(m, "MIS_TAKEOFF_ALT")
        assert before is not None
        drain(m)
        m.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", before + 1.0, M.MAV_PARAM_TYPE_REAL32)
        refusal = statustext(m, "refused")
        assert refusal is not None and "unsigned" in refusal, refusal
        assert param(m, "MIS_TAKEOFF_ALT") == pytest.approx(before)
        assert command(m, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_DENIED
        m.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
        ack = wait(m, "MISSION_ACK", 3.0)
        assert ack is not None and ack.type == M.MAV_MISSION_DENIED
        assert wait(m, "HEARTBEAT", 3.0, lambda h: h.get_srcSystem() == 1) is not None
        m.close()
    finally:
        sitl.stop()
    log = (tmp_path / "sitl.log").read_text()
    assert "warning: --require-signing and no signing key" in log, log
