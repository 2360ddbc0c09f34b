#!/usr/bin/env python3
"""Fly the paper's 2 m square at 1 m with pymavlink and lose the four top motors (6, 2, 4, 8).

    octoftc sitl                          # in another terminal
    python3 tools/clients/pymavlink_square.py            # listens on udp 14550 like a GCS

Uploads the mission with the mission protocol (MISSION_COUNT / MISSION_REQUEST_INT /
MISSION_ITEM_INT), enables failure injection (SYS_FAILURE_EN), arms, starts the mission with
MAV_CMD_MISSION_START, injects one motor failure per side with MAV_CMD_INJECT_FAILURE, prints the
vehicle's STATUSTEXTs and waits for the landing and the disarm. Exit code 0 on success.
"""

import argparse
import math
import os
import sys
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from mav import command, mavutil, set_param, wait, wait_ready  # noqa: E402

MAV = mavutil.mavlink
R = 6371000.0


def gcs_heartbeats(m):
    while True:
        m.mav.heartbeat_send(MAV.MAV_TYPE_GCS, MAV.MAV_AUTOPILOT_INVALID, 0, 0, MAV.MAV_STATE_ACTIVE)
        time.sleep(1.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--url", default="udpin:0.0.0.0:14550")
    ap.add_argument("--side", type=float, default=2.0)
    ap.add_argument("--altitude", type=float, default=1.0)
    ap.add_argument("--speed", type=float, default=0.3)
    ap.add_argument("--failures", default="6,2,4,8")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--plant-failures", default=None,
                    help="inject nothing: these motors fail in the plant (octoftc plant --failures) and must be "
                         "the ones the vehicle reports")
    a = ap.parse_args()
    expected = a.plant_failures if a.plant_failures is not None else a.failures
    failures = [int(x) for x in expected.split(",") if x]
    inject = a.plant_failures is None

    m = mavutil.mavlink_connection(a.url, source_system=255, source_component=190)
    # A GCS's heartbeat a second, as QGroundControl sends it: the vehicle's datalink-loss
    # failsafe counts from it, and on udpout it is how the vehicle learns where we are.
    threading.Thread(target=gcs_heartbeats, args=(m,), daemon=True).start()
    if m.wait_heartbeat(timeout=30) is None:
        sys.exit("no heartbeat from the vehicle in 30 s")
    m.target_system, m.target_component = 1, 1
    print(f"connected: mode {m.flightmode}")
    wait_ready(m)
    origin = wait(m, "GPS_GLOBAL_ORIGIN", 10)
    lat0, lon0 = origin.latitude * 1e-7, origin.longitude * 1e-7

    def ll(n, e):
        return (int(round((lat0 + math.degrees(n / R)) * 1e7)), int(round((lon0 + math.degrees(e / (R * math.cos(math.radians(lat0))))) * 1e7)))

    rel = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    items = [m.mav.mission_item_int_encode(1, 1, 0, rel, MAV.MAV_CMD_NAV_TAKEOFF, 0, 1, 0, 0, 0, math.nan, 0, 0, a.altitude)]
    # The paper's 0.3 m/s (DO_CHANGE_SPEED, ground speed): without it the vehicle flies PX4's
    # MPC_XY_CRUISE and the square is over before the failures.
    items.append(m.mav.mission_item_int_encode(1, 1, 1, MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_DO_CHANGE_SPEED, 0, 1,
                                               1, a.speed, -1, 0, 0, 0, 0))
    s = a.side
    for n, e in [(0, 0), (s, 0), (s, s), (0, s), (0, 0)]:
        x, y = ll(n, e)
        items.append(m.mav.mission_item_int_encode(1, 1, len(items), rel, MAV.MAV_CMD_NAV_WAYPOINT, 0, 1, 1.0, 0.2, 0, math.nan, x, y, a.altitude))
    items.append(m.mav.mission_item_int_encode(1, 1, len(items), MAV.MAV_FRAME_MISSION, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 1, 0, 0, 0, 0, 0, 0, 0))

    m.mav.mission_count_send(1, 1, len(items), MAV.MAV_MISSION_TYPE_MISSION)
    while True:
        r = wait(m, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 5)
        if r is None:
            sys.exit("mission upload stalled")
        if r.get_type() == "MISSION_ACK":
            if r.type != MAV.MAV_MISSION_ACCEPTED:
                sys.exit(f"mission refused: {r.type}")
            break
        m.mav.send(items[r.seq])
    print(f"mission of {len(items)} items uploaded")
    if inject and failures and set_param(m, "SYS_FAILURE_EN", 1, MAV.MAV_PARAM_TYPE_INT32) != 1:
        sys.exit("could not enable failure injection")
    if command(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) != MAV.MAV_RESULT_ACCEPTED:
        sys.exit("arming refused")
    if command(m, MAV.MAV_CMD_MISSION_START, 0, 0) != MAV.MAV_RESULT_ACCEPTED:
        sys.exit("mission start refused")

    t0 = time.monotonic()
    pending = list(failures) if inject else []
    sides_seen = set()
    due_ms = None
    now_ms = 0
    armed = True
    failed = []
    while armed and time.monotonic() - t0 < a.timeout:
        msg = m.recv_match(blocking=True, timeout=1)
        if msg is None:
            continue
        kind = msg.get_type()
        if hasattr(msg, "time_boot_ms"):
            now_ms = msg.time_boot_ms
        if kind == "STATUSTEXT":
            print(f"vehicle: {msg.text}")
            if msg.text.startswith("motor ") and " failed" in msg.text:
                failed.append(int(msg.text.split()[1]))
        elif kind == "HEARTBEAT" and msg.get_srcSystem() == 1:
            armed = bool(msg.base_mode & MAV.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "COMMAND_ACK" and msg.command == MAV.MAV_CMD_INJECT_FAILURE:
            print(f"failure injection: {'accepted' if msg.result == MAV.MAV_RESULT_ACCEPTED else f'result {msg.result}'}")
        elif kind == "MISSION_CURRENT" and 3 <= msg.seq <= 6 and msg.seq not in sides_seen:
            # Items 3..6 are the sides A-B, B-C, C-D, D-A: one failure per side, 3 s into it
            # (vehicle time, so it works at any --speed).
            sides_seen.add(msg.seq)
            if pending:
                due_ms = now_ms + 3000
        if due_ms is not None and now_ms >= due_ms and pending:
            motor = pending.pop(0)
            due_ms = None
            print(f"injecting: motor {motor} off")
            m.mav.command_long_send(1, 1, MAV.MAV_CMD_INJECT_FAILURE, 0, 101, 1, motor, 0, 0, 0, 0)
    if armed:
        sys.exit("timed out before the vehicle landed and disarmed")
    if sorted(failed) != sorted(failures):
        sys.exit(f"expected failures {failures}, the vehicle reported {failed}")
    print(f"landed and disarmed after losing motors {failed}")


if __name__ == "__main__":
    main()
