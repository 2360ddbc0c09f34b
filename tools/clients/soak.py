#!/usr/bin/env python3
"""Soak: hours of vehicle time of `octoftc sitl` at a high --speed, under three clients at once.

    tools/soak                          # one hour of vehicle time at --speed 20 (3 min)
    tools/soak --vehicle-s 600 --seed 7

- the GCS (sysid 255) flies sortie after sortie: a random square mission (MISSION_COUNT /
  MISSION_ITEM_INT), a random FTC strategy (FTC_MODE), arm, MISSION_START, one to four of the
  top motors switched off at random times (MAV_CMD_INJECT_FAILURE), the return, the landing and
  the disarm; then the motors restored for the next sortie;
- a second GCS (sysid 245) churns parameters the whole time: envelope and return parameters in
  flight, values the vehicle must refuse (NaN, out of range, unknown names, controller gains
  while armed), reads and whole-list requests;
- a flooder sends garbage, truncated and corrupted frames and strangers' commands from eight
  source ports at --flood datagrams a second.

Passes (exit 0) when the SITL never panicked and is still running at the end, its resident
memory at the end is within --rss-growth-mb of what it was a quarter of the way in, every
injected failure was declared by the vehicle (STATUSTEXT "motor N failed"), no sortie crashed or
timed out, every refused parameter was refused and SIGINT stops it cleanly. Prints the figures;
`--json FILE` writes them. Vehicle time is read from the vehicle's own time stamps
(time_boot_ms), so the schedule holds at any --speed.
"""

import argparse
import json
import math
import os
import pathlib
import random
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
R_EARTH = 6371000.0
TOP_MOTORS = (2, 4, 6, 8)
ROOT = pathlib.Path(__file__).resolve().parents[2]


def copy_to(stream, path):
    with open(path, "w") as out:
        shutil.copyfileobj(stream, out)


def banner_port(proc):
    """The port the SITL's first link was bound to, from its banner (until 'Ctrl-C')."""
    lines = []
    for line in proc.stdout:
        lines.append(line)
        m = re.search(r"MAVLink link \S+ \(local [^)]*:(\d+)\)", line)
        if m:
            return int(m.group(1))
        if "Ctrl-C" in line or len(lines) > 20:
            break
    raise RuntimeError("no bound MAVLink link in the SITL's banner:\n" + "".join(lines))


def rss_kib(pid):
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        pass
    return None


def int_bits(v):
    return struct.unpack("<f", struct.pack("<i", int(v)))[0]


class Gcs:
    """The flying client: one event loop, every message seen (nothing filtered away)."""

    def __init__(self, port, rng, speed, stats):
        self.m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        self.m.target_system, self.m.target_component = 1, 1
        self.rng = rng
        self.speed = speed
        self.stats = stats
        self.now_ms = 0
        self.armed = False
        # EXTENDED_SYS_STATE's landed state (2 Hz by default): failures are injected in flight only.
        self.in_air = False
        self.last_hb = 0.0
        self.texts = []
        self.origin = None
        self.acks = {}
        self.params = {}
        self.mission_acks = []
        self.requests = []

    def heartbeat(self):
        # A GCS beats at 1 Hz of vehicle time, or the datalink-loss failsafe would be right.
        t = time.monotonic()
        if t - self.last_hb >= 1.0 / self.speed:
            self.m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self.last_hb = t

    def pump(self, seconds):
        """Reads for `seconds` of wall time, handling everything that arrives."""
        deadline = time.monotonic() + seconds
        while True:
            self.heartbeat()
            left = deadline - time.monotonic()
            if left <= 0:
                return
            msg = self.m.recv_match(blocking=True, timeout=min(0.05, left))
            if msg is None or msg.get_srcSystem() != 1:
                continue
            kind = msg.get_type()
            if hasattr(msg, "time_boot_ms"):
                self.now_ms = max(self.now_ms, msg.time_boot_ms)
            if kind == "HEARTBEAT":
                self.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            elif kind == "EXTENDED_SYS_STATE":
                self.in_air = msg.landed_state not in (M.MAV_LANDED_STATE_ON_GROUND, M.MAV_LANDED_STATE_UNDEFINED)
            elif kind == "STATUSTEXT":
                self.texts.append((self.now_ms, msg.text))
            elif kind == "COMMAND_ACK":
                self.acks.setdefault(msg.command, []).append(msg.result)
            elif kind == "PARAM_VALUE":
                self.params[msg.param_id] = msg.param_value
            elif kind == "GPS_GLOBAL_ORIGIN":
                self.origin = (msg.latitude * 1e-7, msg.longitude * 1e-7)
            elif kind == "MISSION_ACK":
                self.mission_acks.append(msg.type)
            elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                self.requests.append(msg.seq)

    def until(self, cond, vehicle_s, what):
        """Pumps until cond() holds; raises after `vehicle_s` of vehicle time (or its wall
        equivalent if the vehicle's clock stops)."""
        start_ms = self.now_ms
        wall = time.monotonic() + vehicle_s / self.speed * 3 + 10
        while not cond():
            self.pump(0.02)
            if self.now_ms - start_ms > vehicle_s * 1000 or time.monotonic() > wall:
                raise RuntimeError(f"timed out waiting for {what}")

    def command(self, cmd, *p):
        p = list(p) + [0.0] * (7 - len(p))
        for confirmation in range(5):
            n = len(self.acks.get(cmd, []))
            self.m.mav.command_long_send(1, 1, cmd, confirmation, *p)
            try:
                self.until(lambda: len(self.acks.get(cmd, [])) > n, 2.0, f"COMMAND_ACK {cmd}")
                return self.acks[cmd][-1]
            except RuntimeError:
                continue
        raise RuntimeError(f"command {cmd} never acknowledged")

    def set_param(self, name, value, int32=False):
        self.params.pop(name, None)
        self.m.mav.param_set_send(1, 1, name.encode(), int_bits(value) if int32 else float(value),
                                  M.MAV_PARAM_TYPE_INT32 if int32 else M.MAV_PARAM_TYPE_REAL32)
        self.until(lambda: name in self.params, 5.0, f"PARAM_VALUE {name}")
        v = self.params[name]
        return struct.unpack("<i", struct.pack("<f", v))[0] if int32 else v

    def upload(self, items):
        self.requests.clear()
        n_acks = len(self.mission_acks)
        self.m.mav.mission_count_send(1, 1, len(items), M.MAV_MISSION_TYPE_MISSION)
        sent = set()
        start = time.monotonic()
        while len(self.mission_acks) == n_acks:
            self.pump(0.02)
            while self.requests:
                seq = self.requests.pop(0)
                if 0 <= seq < len(items):
                    self.m.mav.send(items[seq])
                    sent.add(seq)
            if time.monotonic() - start > 20:
                raise RuntimeError("mission upload stalled")
        return self.mission_acks[-1]

    def mission(self, side, alt):
        lat0, lon0 = self.origin

        def ll(n, e):
            return (int(round((lat0 + math.degrees(n / R_EARTH)) * 1e7)),
                    int(round((lon0 + math.degrees(e / (R_EARTH * math.cos(math.radians(lat0))))) * 1e7)))

        rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        mk = self.m.mav.mission_item_int_encode
        items = [mk(1, 1, 0, rel, M.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, math.nan, 0, 0, alt)]
        for n, e in [(0, 0), (side, 0), (side, side), (0, side), (0, 0)]:
            x, y = ll(n, e)
            items.append(mk(1, 1, len(items), rel, M.MAV_CMD_NAV_WAYPOINT, 0, 1, 1.0, 0.3, 0, math.nan, x, y, alt))
        items.append(mk(1, 1, len(items), M.MAV_FRAME_MISSION, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 1, 0, 0, 0, 0, 0, 0, 0))
        return items

    def sortie(self, index):
        rng = self.rng
        st = self.stats
        strategy = rng.choice((0, 1, 2))
        if self.set_param("FTC_MODE", strategy, int32=True) != strategy:
            raise RuntimeError("FTC_MODE not set")
        # A controller parameter set to its own value while disarmed: rebuilt, saved, echoed.
        v = self.set_param("FDI_CONFIRM_S", 0.5)
        if abs(v - 0.5) > 1e-6:
            raise RuntimeError(f"FDI_CONFIRM_S echoed {v}")
        st["param_sets_gcs"] += 2
        side, alt = rng.uniform(2.0, 8.0), rng.uniform(1.0, 4.0)
        if self.upload(self.mission(side, alt)) != M.MAV_MISSION_ACCEPTED:
            raise RuntimeError("mission refused")
        st["missions"] += 1
        k = rng.choice((1, 2, 2, 3, 3, 4, 4))
        motors = rng.sample(TOP_MOTORS, k)
        # Failure times in vehicle seconds after the mission start, at least 4 s apart.
        times = sorted(rng.uniform(4.0, 30.0) for _ in motors)
        for i in range(1, len(times)):
            times[i] = max(times[i], times[i - 1] + 4.0)
        self.until(lambda: not self.armed, 30, "disarmed before the sortie")
        if self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != M.MAV_RESULT_ACCEPTED:
            raise RuntimeError("arming refused: " + "; ".join(t for _, t in self.texts[-3:]))
        if self.command(M.MAV_CMD_MISSION_START, 0, 0) != M.MAV_RESULT_ACCEPTED:
            raise RuntimeError("mission start refused")
        t0 = self.now_ms
        text_mark = len(self.texts)
        injected = []
        injected_ms = {}  # when each injection's ACK arrived, vehicle ms
        deadline_ms = t0 + 240_000
        while self.armed or self.now_ms - t0 < 2000:
            self.pump(0.02)
            # In flight only: a motor stopped after the touchdown is not a failure the FDI is there
            # to declare (PX4's return lands near home without climbing, so a sortie can touch
            # down before its last failure time).
            due = len(injected) < len(motors) and self.now_ms - t0 >= times[len(injected)] * 1000
            if due and self.armed and self.in_air:
                motor = motors[len(injected)]
                if self.command(M.MAV_CMD_INJECT_FAILURE, 101, 1, motor) == M.MAV_RESULT_ACCEPTED:
                    injected.append(motor)
                    injected_ms[motor] = self.now_ms
            if self.now_ms > deadline_ms:
                raise RuntimeError(f"sortie {index} still armed after 240 s of vehicle time")
        said = [t for _, t in self.texts[text_mark:]]
        declared = sorted({int(m.group(1)) for t in said for m in [re.match(r"motor (\d) failed", t)] if m})
        if any("crash" in t.lower() for t in said):
            st["crashes"] += 1
            st["problems"].append(f"sortie {index}: crash ({'; '.join(said[-3:])})")
        # A failure acknowledged less than a second of vehicle time before the touchdown ("landed")
        # cannot be declared in flight (FDI_CONFIRM_S is 0.5 s here, and at --speed 20 the ACK's
        # trip is a good part of the rest): counted apart, not expected to be declared.
        landed_ms = next((ms for ms, t in self.texts[text_mark:] if t.startswith("landed")), None)
        late = [m for m in injected if landed_ms is not None and injected_ms[m] + 1000 > landed_ms]
        st["late_injections"] += len(late)
        in_flight = [m for m in injected if m not in late]
        st["failures_injected"] += len(in_flight)
        st["failures_detected"] += len(set(in_flight) & set(declared))
        if set(in_flight) - set(declared):
            st["problems"].append(f"sortie {index} ({['STSMC', 'MPX', 'ADP'][strategy]}): motors {sorted(set(in_flight) - set(declared))} injected, declared {declared}")
        st["sorties"] += 1
        st["vehicle_s"] = self.now_ms / 1000
        for motor in injected:
            self.command(M.MAV_CMD_INJECT_FAILURE, 101, 0, motor)


def churn(port, rng, stop, stats):
    """The second GCS: parameter churn, valid and invalid, the whole time."""
    m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=245, source_component=190)
    good = [("MPC_XY_VEL_MAX", 2.0, 12.0), ("MPC_Z_VEL_MAX_UP", 1.0, 3.0), ("MPC_Z_VEL_MAX_DN", 0.5, 1.5),
            ("RTL_RETURN_ALT", 3.0, 10.0), ("COM_OF_LOSS_T", 0.5, 5.0)]
    bad = [("MPC_XY_VEL_MAX", math.nan), ("MPC_XY_VEL_MAX", 1e30), ("NO_SUCH_PARAM", 1.0), ("SMC_K_Z", 0.0),
           ("FDI_RUN_RATIO", 0.0), ("SMC_LAM_Z", -3.0), ("MIS_TAKEOFF_ALT", math.inf)]
    pending = {}
    last_hb = 0.0
    while not stop.is_set():
        t = time.monotonic()
        if t - last_hb > 0.05:
            m.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            last_hb = t
        r = rng.random()
        if r < 0.5:
            name, lo, hi = rng.choice(good)
            v = round(rng.uniform(lo, hi), 2)
            m.mav.param_set_send(1, 1, name.encode(), v, M.MAV_PARAM_TYPE_REAL32)
            stats["param_sets_churn"] += 1
        elif r < 0.85:
            name, v = rng.choice(bad)
            m.mav.param_set_send(1, 1, name.encode(), v, M.MAV_PARAM_TYPE_REAL32)
            stats["param_sets_bad"] += 1
            pending[name] = v
        elif r < 0.97:
            m.mav.param_request_read_send(1, 1, rng.choice(good)[0].encode(), -1)
        else:
            m.mav.param_request_list_send(1, 1)
        end = time.monotonic() + 0.03
        while time.monotonic() < end:
            msg = m.recv_match(blocking=True, timeout=0.01)
            if msg is None or msg.get_type() != "PARAM_VALUE":
                continue
            v = pending.pop(msg.param_id, None)
            if v is not None and (msg.param_value == v or (msg.param_id == "SMC_K_Z" and msg.param_value == 0.0)):
                stats["bad_accepted"] += 1
                stats["problems"].append(f"{msg.param_id} = {v} accepted")


def flood(port, rng, stop, stats, rate):
    """The third client: garbage and strangers' frames from eight source ports."""
    mav = M.MAVLink(None, srcSystem=66, srcComponent=1)
    mav.robust_parsing = True
    frames = [
        mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(mav),
        mav.param_request_list_encode(1, 1).pack(mav),
        mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0).pack(mav),
        mav.command_long_encode(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 30, 1, 0, 0, 0, 0, 0).pack(mav),
        mav.mission_count_encode(1, 1, 5, M.MAV_MISSION_TYPE_MISSION).pack(mav),
        mav.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_MISSION).pack(mav),
        mav.param_set_encode(1, 1, b"SYS_FAILURE_EN", int_bits(0), M.MAV_PARAM_TYPE_INT32).pack(mav),
        mav.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 0, -1e4, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav),
    ]
    datagrams = []
    for _ in range(512):
        k = rng.random()
        f = bytearray(rng.choice(frames))
        if k < 0.3:
            datagrams.append(bytes(f))
        elif k < 0.5:
            f[rng.randrange(len(f))] ^= 1 << rng.randrange(8)  # a bad CRC (or a worse header)
            datagrams.append(bytes(f))
        elif k < 0.7:
            datagrams.append(bytes(f[: rng.randrange(1, len(f))]))
        elif k < 0.85:
            datagrams.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))
        else:
            datagrams.append(b"".join(rng.choice(frames) for _ in range(rng.randrange(2, 10))))
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(8)]
    for s in socks:
        s.setblocking(False)
    dest = ("127.0.0.1", port)
    sent = 0
    t0 = time.monotonic()
    while not stop.is_set():
        due = int((time.monotonic() - t0) * rate)
        while sent < due:
            try:
                socks[sent % 8].sendto(datagrams[sent % len(datagrams)], dest)
            except OSError:
                pass
            sent += 1
        for s in socks:  # read away the replies, or the kernel drops what cannot be queued
            try:
                while s.recv(65536):
                    pass
            except OSError:
                pass
        time.sleep(0.002)
    stats["flood_datagrams"] = sent


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicle-s", type=float, default=3600.0, help="vehicle time to fly, s (default an hour)")
    ap.add_argument("--speed", type=float, default=20.0, help="SITL --speed (default 20)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--flood", type=float, default=5000.0, help="flood datagrams a second (default 5000)")
    ap.add_argument("--rss-growth-mb", type=float, default=8.0)
    ap.add_argument("--bin", default=os.environ.get("OCTOFTC_BIN", str(ROOT / "target" / "release" / "octoftc")))
    ap.add_argument("--state-dir", default=None)
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)

    rng = random.Random(a.seed)
    state = pathlib.Path(a.state_dir or tempfile.mkdtemp(prefix="octoftc-soak-"))
    state.mkdir(parents=True, exist_ok=True)
    log = open(state / "sitl.log", "w")
    # The SITL listens on a free port of its own (port 0) and names it in its banner; the rest
    # of what it prints goes to sitl.out.
    proc = subprocess.Popen([a.bin, "sitl", "--speed", str(a.speed), "--state-dir", str(state),
                             "--mavlink", "udpin:127.0.0.1:0"], stdout=subprocess.PIPE, stderr=log, text=True)
    port = banner_port(proc)
    threading.Thread(target=copy_to, args=(proc.stdout, state / "sitl.out"), daemon=True).start()
    stats = {"seed": a.seed, "speed": a.speed, "vehicle_s": 0.0, "sorties": 0, "missions": 0,
             "failures_injected": 0, "failures_detected": 0, "late_injections": 0, "crashes": 0, "param_sets_gcs": 0,
             "param_sets_churn": 0, "param_sets_bad": 0, "bad_accepted": 0, "flood_datagrams": 0,
             "rss_kib": [], "panics": 0, "problems": []}
    stop = threading.Event()
    helpers = [threading.Thread(target=churn, args=(port, random.Random(a.seed + 1), stop, stats), daemon=True),
               threading.Thread(target=flood, args=(port, random.Random(a.seed + 2), stop, stats, a.flood), daemon=True)]
    rss_samples = []

    def sample_rss():
        while not stop.is_set():
            r = rss_kib(proc.pid)
            if r is not None:
                rss_samples.append((time.monotonic(), r))
            stop.wait(1.0)

    sampler = threading.Thread(target=sample_rss, daemon=True)
    wall0 = time.monotonic()
    ok = True
    try:
        gcs = Gcs(port, rng, a.speed, stats)
        gcs.until(lambda: gcs.origin is not None, 60, "the vehicle's GPS_GLOBAL_ORIGIN")
        if gcs.set_param("SYS_FAILURE_EN", 1, int32=True) != 1:
            raise RuntimeError("failure injection not enabled")
        for h in helpers:
            h.start()
        sampler.start()
        index = 0
        while gcs.now_ms / 1000 < a.vehicle_s:
            index += 1
            gcs.sortie(index)
            print(f"sortie {index}: vehicle {gcs.now_ms / 1000:.0f} s, {stats['failures_detected']}/{stats['failures_injected']} failures declared", flush=True)
            if proc.poll() is not None:
                raise RuntimeError(f"the SITL exited with {proc.returncode}")
    except RuntimeError as e:
        stats["problems"].append(str(e))
        ok = False
    stop.set()
    for h in helpers:
        h.join(timeout=5)
    wall = time.monotonic() - wall0
    alive = proc.poll() is None
    if alive:
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = "hung on SIGINT"
    else:
        code = proc.returncode
    log.close()
    text = (state / "sitl.log").read_text(errors="replace")
    stats["panics"] = text.count("panicked")
    stats["wall_s"] = round(wall, 1)
    stats["exit_code"] = code
    if rss_samples:
        quarter = rss_samples[len(rss_samples) // 4][1]
        stats["rss_kib"] = {"quarter": quarter, "end": rss_samples[-1][1], "max": max(r for _, r in rss_samples)}
        growth = (rss_samples[-1][1] - quarter) / 1024
        if growth > a.rss_growth_mb:
            stats["problems"].append(f"resident memory grew {growth:.1f} MB after the first quarter")
    if not alive:
        stats["problems"].append("the SITL was not running at the end")
    if code != 0:
        stats["problems"].append(f"SIGINT exit code {code}")
    if stats["panics"]:
        stats["problems"].append(f"{stats['panics']} panics in the SITL's log")
    if stats["failures_detected"] != stats["failures_injected"]:
        ok = False
    ok = ok and not stats["problems"]
    print(json.dumps({k: v for k, v in stats.items()}, indent=1))
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps(stats, indent=1))
    print(f"soak {'passed' if ok else 'FAILED'}: {stats['vehicle_s']:.0f} s of vehicle time in {wall:.0f} s, state in {state}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
