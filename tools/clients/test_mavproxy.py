"""MAVProxy (PyPI, pinned) against `octoftc sitl`, headless (no console or map; commands on stdin):
parameter sets within 2 s of connect (MAVProxy downloads ArduPilot's `@PARAM/param.pck` over FTP
at its first 1 Hz check; then it types every parameter REAL32, so the INT32 one goes as a plain
float), arm, `wp load` of a QGC WPL 110 file, the mission flown to its landing and disarm, then
`log list` / `log download` of the tlog. A second test feeds our param.pck to MAVProxy's own
decoder (`param_ftp.ftp_param_decode`) and compares it with the PARAM_REQUEST_LIST answer.

A pymavlink observer on a second link reads the vehicle's state and the parameter back.
MAVProxy's `mode NAME` is broken for PX4 in 1.8.x (/work/notes/clients.md): modes go as
`long DO_SET_MODE 157 4 4` (CUSTOM_MODE_ENABLED | AUTO | GUIDED | STABILIZE | SAFETY_ARMED, AUTO,
MISSION)."""

import pathlib
import queue
import re
import shutil
import struct
import subprocess
import sys
import threading
import time

import pytest

from conftest import Sitl
from mav import decode_param, drain, wait, mavutil

MAV = mavutil.mavlink
HOME = (47.397742, 8.545594, 488.0)
# Issue 11's acceptance: `param set` within 2 s of connect (from MAVProxy's "Detected vehicle").
LIMIT_S = 2.0


class MavProxy:
    """mavproxy.py as a child: lines of its output are collected by a thread."""

    def __init__(self, port, cwd):
        exe = shutil.which("mavproxy.py", path=str(pathlib.Path(sys.executable).parent))
        if exe is None:
            pytest.fail("mavproxy.py not in the venv: run through tools/client-tests")
        self.lines = []
        self.q = queue.Queue()
        self.proc = subprocess.Popen(
            # Not --non-interactive: 1.8.75 then never reads stdin (its main loop only sleeps).
            [sys.executable, exe, f"--master=udpout:127.0.0.1:{port}",
             "--target-system=1", "--target-component=1", "--state-basedir", str(cwd)],
            cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            self.q.put((time.monotonic(), line.rstrip("\n")))

    def send(self, cmd):
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern, timeout):
        """The first line from now on matching `pattern`, or a failure with the output so far."""
        return self.expect_at(pattern, timeout)[0]

    def expect_at(self, pattern, timeout):
        """expect(), and when the line was read (time.monotonic())."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                at, line = self.q.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                break
            m = rx.search(line)
            if m:
                return m, at
        pytest.fail(f"MAVProxy never said /{pattern}/ within {timeout} s:\n" + "\n".join(self.lines[-60:]))

    def stop(self):
        if self.proc.poll() is None:
            try:
                self.send("exit")
            except OSError:
                pass
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def wpl(path, lat, lon):
    """A QGC WPL 110 mission: home, takeoff to 2 m, a waypoint 4 m north, land there."""
    north = lat + 4.0 / 111_320.0
    rows = [
        (0, 1, 0, 16, 0, 0, 0, 0, lat, lon, HOME[2], 1),
        (1, 0, 3, 22, 0, 0, 0, 0, lat, lon, 2.0, 1),
        (2, 0, 3, 16, 0, 1, 0, 0, north, lon, 2.0, 1),
        (3, 0, 3, 21, 0, 0, 0, 0, north, lon, 0.0, 1),
    ]
    text = "QGC WPL 110\n" + "".join("\t".join(f"{v:.8f}" if isinstance(v, float) else str(v) for v in r) + "\n" for r in rows)
    path.write_text(text)
    return len(rows)


MAVPROXY_SPEED = 2.0


def test_mavproxy_param_set_at_connect_mission_flight_and_log_download(tmp_path):
    obs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=254, source_component=190)
    obs_port = obs.port.getsockname()[1]
    # At half the suite's speed: the streams run on vehicle time, so at --speed 4 MAVProxy (one
    # Python thread, every module on every message) is sent four times the real rates, and on
    # a loaded machine its replies (LOG_ENTRY, the log download) fell seconds behind.
    sitl = Sitl(["udpin:127.0.0.1:0", f"udpout:127.0.0.1:{obs_port}"], tmp_path, speed=MAVPROXY_SPEED,
                extra=["--origin", ",".join(str(v) for v in HOME)])
    port = sitl.port(0)
    mp_dir = tmp_path / "mavproxy"
    mp_dir.mkdir()
    mp = None
    try:
        assert obs.wait_heartbeat(timeout=10) is not None
        obs.target_system, obs.target_component = 1, 1
        assert wait(obs, "SYS_STATUS", 15, lambda s: s.onboard_control_sensors_health & 0x10000000) is not None
        mp = MavProxy(port, mp_dir)
        _, t0 = mp.expect_at(r"Detected vehicle 1:1|online system 1", 15)

        # 1. Parameter sets within 2 s of connect (issue 11). MAVProxy sets only names it has
        # fetched; its fetch check runs at 1 Hz from module load, and the first one downloads
        # param.pck over FTP (before it was served: a NAK, PARAM_REQUEST_LIST a tick later, the
        # list ~2.0 s after detection). After the download every type is REAL32 in MAVProxy, so
        # COM_DL_LOSS_T (INT32) goes as REAL32 12.0; its echo is INT32 bytewise.
        m, t_fetch = mp.expect_at(r"Received \d+ parameters.*", LIMIT_S)
        assert "(ftp)" in m.group(0), m.group(0)
        mp.send("param set MIS_TAKEOFF_ALT 3.5")
        mp.send("param set COM_DL_LOSS_T 12")
        want = {"MIS_TAKEOFF_ALT": 3.5, "COM_DL_LOSS_T": 12}
        done = {}
        asked = 0.0
        # The echo goes to every link (the observer too); a read now and then in case it was lost.
        while len(done) < len(want) and time.monotonic() - t0 < LIMIT_S + 1.0:
            if time.monotonic() - asked > 0.5:
                for name in set(want) - set(done):
                    obs.mav.param_request_read_send(1, 1, name.encode(), -1)
                asked = time.monotonic()
            p = obs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.05)
            if p is not None and p.param_id in want and p.param_id not in done and abs(decode_param(p) - want[p.param_id]) < 1e-6:
                done[p.param_id] = (time.monotonic(), p.param_type)
        times = {n: round(t - t0, 3) for n, (t, _) in done.items()}
        print(f"after detection: parameters fetched {t_fetch - t0:.3f} s, set {times}")
        assert set(done) == set(want), f"not set ({times}):\n" + "\n".join(mp.lines)
        assert done["COM_DL_LOSS_T"][1] == MAV.MAV_PARAM_TYPE_INT32
        for name, (t, _) in done.items():
            assert t - t0 <= LIMIT_S, f"{name} set {t - t0:.2f} s after detection (limit {LIMIT_S} s)"
        # Persisted too (the file is written before the echo).
        params = (tmp_path / "parameters.params").read_text()
        assert "\tMIS_TAKEOFF_ALT\t3.5\t9" in params and "\tCOM_DL_LOSS_T\t12\t6" in params, params
        assert not any("Failed to set" in l or "Unable to find" in l for l in mp.lines), "\n".join(mp.lines)

        # 2. Mission upload with `wp load`.
        n = wpl(tmp_path / "mission.txt", HOME[0], HOME[1])
        mp.send(f"wp load {tmp_path / 'mission.txt'}")
        mp.expect(rf"Sent all {n} waypoints|Loaded {n} waypoints in", 10)

        # 3. Arm and fly it: AUTO.MISSION takes off, flies the waypoint, lands and disarms.
        mp.send("arm throttle")
        mp.expect(r"ARMED", 10)
        mp.send("long DO_SET_MODE 157 4 4")
        up = wait(obs, "GLOBAL_POSITION_INT", 30, lambda g: g.relative_alt > 1500)
        assert up is not None, "did not take off:\n" + "\n".join(mp.lines[-40:])
        reached = wait(obs, "MISSION_ITEM_REACHED", 40, lambda r: r.seq >= 2)
        assert reached is not None, "waypoint not reached"
        mp.expect(r"DISARMED", 60)
        drain(obs)
        landed = wait(obs, "GLOBAL_POSITION_INT", 5)
        assert landed.relative_alt < 500

        # 4. Logs: list, then download the tlog; the file matches the vehicle's log.
        mp.send("log list")
        m = mp.expect(r"Log (\d+)\s+numLogs (\d+)\s+lastLog (\d+)\s+size (\d+)", 10)
        log_id, size = int(m.group(1)), int(m.group(4))
        assert int(m.group(2)) == 1 and size > 10_000
        mp.send(f"log download {log_id} dl.tlog")
        mp.expect(r"Finished downloading", 40)
        got = (mp_dir / "dl.tlog").read_bytes()
        tlog = sitl.logs(".tlog")
        assert len(tlog) == 1
        assert len(got) == size
        assert tlog[0].read_bytes()[:size] == got
    finally:
        if mp is not None:
            mp.stop()
        sitl.stop()
        obs.close()


def ftp_ask(m, seq, session, opcode, offset=0, data=b"", size=None):
    """One FTP request (MAVProxy's header layout); returns the reply's opcode and data."""
    size = len(data) if size is None else size
    payload = struct.pack("<HBBBBBBI", seq, session, opcode, size, 0, 0, 0, offset) + data
    m.mav.file_transfer_protocol_send(0, 1, 1, payload.ljust(251, b"\0"))
    r = wait(m, "FILE_TRANSFER_PROTOCOL", 2.0, lambda r: struct.unpack_from("<H", bytes(r.payload))[0] == (seq + 1) & 0xFFFF)
    assert r is not None, f"no FTP reply to opcode {opcode}"
    p = bytes(r.payload)
    return p[3], p[12:12 + p[4]]


def download(m, path):
    """A file read with ReadFile requests (239 bytes each) to EOF."""
    op, data = ftp_ask(m, 1, 5, 4, data=path)
    assert op == 128, f"open {path}: NAK {data}"
    size, = struct.unpack("<I", data[:4])
    got, seq = b"", 3
    while True:
        op, data = ftp_ask(m, seq, 5, 5, offset=len(got), size=239)
        seq += 2
        if op == 129:
            assert data[:1] == b"\x06", "only EOF ends the read"
            break
        got += data
    assert ftp_ask(m, seq, 5, 1)[0] == 128
    assert len(got) == size
    return got


def test_param_pck_decodes_with_mavproxys_own_decoder_to_the_parameter_list(pymav):
    from MAVProxy.modules.lib import param_ftp

    m, _ = pymav
    assert decode_param(set_and_echo(m, "MIS_TAKEOFF_ALT", 3.5, MAV.MAV_PARAM_TYPE_REAL32)) == 3.5
    # The parameter list as PARAM_REQUEST_LIST gives it (PX4 bytewise INT32 decoded).
    m.mav.param_request_list_send(1, 1)
    listed = {}
    count = None
    deadline = time.monotonic() + 10
    while (count is None or len(listed) < count) and time.monotonic() < deadline:
        p = wait(m, "PARAM_VALUE", 1.0)
        if p is not None and p.param_index != 65535:
            listed[p.param_id] = (p.param_index, decode_param(p), p.param_type)
            count = p.param_count
    assert count is not None and len(listed) == count

    int32, real32 = 3, 4
    for query, with_defaults in ((b"?withdefaults=1", True), (b"", False)):
        data = download(m, b"@PARAM/param.pck" + query)
        pdata = param_ftp.ftp_param_decode(data)
        assert pdata is not None, "MAVProxy's decoder refused the file"
        magic, num, total = struct.unpack("<HHH", data[:6])
        assert (magic, num, total) == (0x671C if with_defaults else 0x671B, count, count)
        names = [n.decode() for n, _, _ in pdata.params]
        assert names == sorted(listed, key=lambda n: listed[n][0]), "index order, every parameter"
        for name, value, ptype in pdata.params:
            index, want, mav_type = listed[name.decode()]
            assert ptype == (int32 if mav_type == MAV.MAV_PARAM_TYPE_INT32 else real32), name
            assert value == want, f"{name}: {value} != {want}"
        if not with_defaults:
            assert pdata.defaults is None
            continue
        defaults = {n.decode(): v for n, v, _ in pdata.defaults}
        changed = {n: v for n, v in defaults.items() if v != listed[n][1]}
        assert changed == {"MIS_TAKEOFF_ALT": 2.5}, changed


def set_and_echo(m, name, value, ptype):
    m.mav.param_set_send(1, 1, name.encode(), value, ptype)
    echo = wait(m, "PARAM_VALUE", 3.0, lambda p: p.param_id == name)
    assert echo is not None
    return echo
