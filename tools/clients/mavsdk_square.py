#!/usr/bin/env python3
"""Fly the paper's 2 m square at 1 m with MAVSDK-Python (4.x) and lose the four top motors.

Written like the public MAVSDK examples (mission.py, failure_injection.py): connect, wait for
health, upload a mission, arm, start it, inject failures with the Failure plugin, wait for the
mission to finish and for the vehicle to land and disarm.

    octoftc sitl                      # in another terminal (sends to udp 14540 and 14550)
    python3 tools/clients/mavsdk_square.py

Options: --url (default udpin://0.0.0.0:14540), --side, --altitude, --speed, --failures
(motor numbers in order, default the paper's 6,2,4,8), --no-failures. Prints a JSON summary on
the last line (used by the tests): max distance from the square's edges while flying them.
"""

import argparse
import asyncio
import json
import math
import sys
import time

from mavsdk.asyncio import Mavsdk, Configuration, ComponentType
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.failure import FailureAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.failure import FailureUnit, FailureType

EARTH_RADIUS_M = 6371000.0


def offset(lat, lon, north_m, east_m):
    """A point north_m / east_m away from (lat, lon), degrees."""
    dlat = math.degrees(north_m / EARTH_RADIUS_M)
    dlon = math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat))))
    return lat + dlat, lon + dlon


def to_ne(lat0, lon0, lat, lon):
    n = math.radians(lat - lat0) * EARTH_RADIUS_M
    e = math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return n, e


def distance_to_square(n, e, side):
    """Horizontal distance from the outline of the square (0,0)-(side,0)-(side,side)-(0,side)."""
    corners = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side)]
    best = float("inf")
    for (an, ae), (bn, be) in zip(corners, corners[1:] + corners[:1]):
        dn, de = bn - an, be - ae
        s = max(0.0, min(1.0, ((n - an) * dn + (e - ae) * de) / (dn * dn + de * de)))
        best = min(best, math.hypot(n - an - s * dn, e - ae - s * de))
    return best


async def run(args):
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(args.url)
        print("waiting for the vehicle...", flush=True)
        drone = await mavsdk.first_autopilot(timeout_s=args.timeout)
        if drone is None:
            raise SystemExit("no autopilot found")
        action = ActionAsync(drone)
        mission = MissionAsync(drone)
        telemetry = TelemetryAsync(drone)
        failure = FailureAsync(drone)
        param = ParamAsync(drone)

        print("waiting for global position and home...", flush=True)
        async for health in telemetry.subscribe_health():
            if health.is_global_position_ok and health.is_home_position_ok:
                break
        home = await telemetry.home()
        lat0, lon0 = home.latitude_deg, home.longitude_deg

        side, alt = args.side, args.altitude
        # The square A-B-C-D-A: B north of A, C north-east, D east (A is the launch point).
        corners = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
        items = []
        for n, e in corners:
            lat, lon = offset(lat0, lon0, n, e)
            items.append(MissionItem(lat, lon, alt, args.speed, False, float("nan"), float("nan"),
                                     MissionItem.CameraAction.NONE, float("nan"), float("nan"),
                                     float("nan"), float("nan"), float("nan"),
                                     MissionItem.VehicleAction.NONE))
        await mission.set_return_to_launch_after_mission(True)
        print(f"uploading a {side} m square at {alt} m ({len(items)} items)", flush=True)
        await mission.upload_mission(MissionPlan(items))

        if args.failures:
            await param.set_param_int("SYS_FAILURE_EN", 1)

        print("arming and starting the mission", flush=True)
        await action.arm()
        await mission.start_mission()

        worst = 0.0
        samples = 0
        injected = []
        texts = []
        t0 = time.monotonic()
        pending = list(args.failures)
        edge_items = set(range(1, len(items)))  # progress.current while flying toward corner k
        state = {"current": -1, "finished": False}

        async def watch_progress():
            async for p in mission.subscribe_mission_progress():
                state["current"] = p.current
                print(f"mission progress {p.current}/{p.total}", flush=True)

        async def watch_text():
            async for s in telemetry.subscribe_status_text():
                texts.append(s.text)
                print(f"vehicle: {s.text}", flush=True)

        tasks = [asyncio.ensure_future(watch_progress()), asyncio.ensure_future(watch_text())]
        try:
            async for pos in telemetry.subscribe_position():
                if time.monotonic() - t0 > args.timeout:
                    raise SystemExit("timed out waiting for the mission to finish")
                n, e = to_ne(lat0, lon0, pos.latitude_deg, pos.longitude_deg)
                flying_edges = state["current"] in edge_items and pos.relative_altitude_m > 0.8 * alt
                if flying_edges:
                    worst = max(worst, distance_to_square(n, e, side))
                    samples += 1
                    # One failure per side, once the vehicle is well into it.
                    if pending and state["current"] >= len(injected) + 1 and distance_from_corner(n, e, side, state["current"]) > 0.5:
                        motor = pending.pop(0)
                        print(f"injecting failure: motor {motor} off", flush=True)
                        await failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, motor)
                        injected.append(motor)
                if await mission.is_mission_finished():
                    state["finished"] = True
                    break
            print("mission finished; waiting for landing and disarm", flush=True)
            async for armed in telemetry.subscribe_armed():
                if not armed:
                    break
                if time.monotonic() - t0 > args.timeout:
                    raise SystemExit("timed out waiting for disarm")
            in_air = await telemetry.in_air()
        finally:
            for t in tasks:
                t.cancel()
        summary = {"finished": state["finished"], "injected": injected, "max_edge_distance_m": worst,
                   "samples": samples, "landed": not in_air, "texts": texts}
        print(json.dumps(summary), flush=True)
        return summary


def distance_from_corner(n, e, side, current):
    corners = [(0.0, 0.0), (side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
    k = max(0, min(current - 1, len(corners) - 1))
    cn, ce = corners[k]
    return math.hypot(n - cn, e - ce)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--url", default="udpin://0.0.0.0:14540")
    ap.add_argument("--side", type=float, default=2.0)
    ap.add_argument("--altitude", type=float, default=1.0)
    ap.add_argument("--speed", type=float, default=0.3)
    ap.add_argument("--failures", default="6,2,4,8", help="motors to fail, one per side, in order")
    ap.add_argument("--no-failures", action="store_true")
    ap.add_argument("--timeout", type=float, default=300.0, help="wall-clock seconds")
    args = ap.parse_args()
    args.failures = [] if args.no_failures or not args.failures else [int(m) for m in args.failures.split(",")]
    summary = asyncio.run(run(args))
    ok = summary["finished"] and summary["landed"] and len(summary["injected"]) == len(args.failures)
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
