"""Spot check of MPC_XY_VEL_MAX's derivation (src/ftc/stopping.rs): how far the vehicle flies on
after motors fail at cruise speed, reacting 1 s later with a pause (DO_REPOSITION, position not
set: hold here). Paper world, `octoftc sitl --speed 4`, 10 m up, a reposition 400 m north.

    OCTOFTC_BIN=target/release/octoftc tools/.venv/bin/python tools/clients/stopping_check.py CRUISE MOTORS

CRUISE in m/s (default 8, MPC_XY_VEL_MAX's default), MOTORS comma-separated (default 1,5: the worst
set health continues on). Prints the distance from the failure point to where it stopped."""
import math
import pathlib
import sys
import tempfile
import time

from conftest import Sitl
from mav import command, mavutil, set_param, wait, wait_ready

MAV = mavutil.mavlink
speed_sitl = 4.0
cruise = float(sys.argv[1]) if len(sys.argv) > 1 else 8.0
motors = [int(x) for x in (sys.argv[2] if len(sys.argv) > 2 else "1,5").split(",")]
m = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
port = m.port.getsockname()[1]
sitl = Sitl([f"udpout:127.0.0.1:{port}"], pathlib.Path(tempfile.mkdtemp()), speed=speed_sitl)
try:
    m.wait_heartbeat(timeout=10); m.target_system, m.target_component = 1, 1
    wait_ready(m)
    set_param(m, "SYS_FAILURE_EN", 1, MAV.MAV_PARAM_TYPE_INT32)
    set_param(m, "MPC_XY_CRUISE", cruise, MAV.MAV_PARAM_TYPE_REAL32)
    assert command(m, MAV.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    home = wait(m, "GLOBAL_POSITION_INT", 5)
    assert command(m, MAV.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, home.alt / 1000 + 10) == 0
    wait(m, "GLOBAL_POSITION_INT", 60, lambda p: p.relative_alt > 9500)
    lat = home.lat + int(400.0 / 111195.0 * 1e7)
    m.mav.command_int_send(1, 1, 0, 192, 0, 0, -1, 1, 0, math.nan, lat, home.lon, home.alt / 1000 + 10)
    p = wait(m, "LOCAL_POSITION_NED", 120, lambda p: math.hypot(p.vx, p.vy) > 0.97 * cruise)
    x_fail, v_fail = p.x, math.hypot(p.vx, p.vy)
    for mot in motors:
        m.mav.command_long_send(1, 1, MAV.MAV_CMD_INJECT_FAILURE, 0, 101, 1, mot, 0, 0, 0, 0)
    t_fail = p.time_boot_ms
    texts = []
    while True:  # 1 s of vehicle time to react
        q = m.recv_match(blocking=True, timeout=1)
        if q is None: continue
        if q.get_type() == "STATUSTEXT": texts.append(q.text)
        if q.get_type() == "COMMAND_ACK" and q.command == MAV.MAV_CMD_INJECT_FAILURE: texts.append(f"ack {q.result}")
        if q.get_type() == "LOCAL_POSITION_NED" and q.time_boot_ms >= t_fail + 1000:
            p = q; break
    m.mav.command_int_send(1, 1, 0, 192, 0, 0, -1, 1, 0, math.nan, 0x7FFFFFFF, 0x7FFFFFFF, math.nan)  # pause here
    x_max, z_min, stopped = p.x, -p.z, None
    t_end = time.monotonic() + 30 / speed_sitl
    while time.monotonic() < t_end:
        q = m.recv_match(blocking=True, timeout=0.2)
        if q is None: continue
        if q.get_type() == "STATUSTEXT": texts.append(q.text)
        if q.get_type() == "LOCAL_POSITION_NED":
            x_max = max(x_max, q.x); z_min = min(z_min, -q.z)
            if stopped is None and math.hypot(q.vx, q.vy) < 0.2: stopped = q.x
    print(f"cruise {cruise} m/s, motors {motors} off at {v_fail:.2f} m/s: furthest {x_max - x_fail:.1f} m beyond the failure point "
          f"(stopped {stopped - x_fail if stopped is not None else float('nan'):.1f} m), lowest {z_min:.1f} m of 10; texts: {[t for t in texts if 'health' in t or 'failed' in t or 'ack' in t or 'land' in t][:6]}")
finally:
    sitl.stop()
