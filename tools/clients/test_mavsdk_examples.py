"""MAVSDK-Python doing what the official examples do, against `octoftc sitl`, under both lines:
3.x (the gRPC line with its bundled mavsdk_server, which MAVSDK-Python's examples/ are written
for; tools/.venv-mavsdk3) and 4.x (native; tools/.venv). tools/client-tests runs this file in
each environment; mavsdk_compat gives both lines 3.x's face.

Each test is one example's calls in the example's order (takeoff_and_land, mission, mission_raw,
mission_raw import with rally points, geofence, goto, do_orbit, offboard_position_ned,
offboard_velocity_body, offboard_attitude, failure_injection, telemetry / gps_info, all_params,
firmware_version), with assertions a user would check. Written here, not copied."""

import asyncio
import json
import math

import pytest

from conftest import Sitl, free_udp_port
from mavsdk_compat import (LINE, Attitude, FailureType, FailureUnit, FenceType, GeofenceData, MissionItem,  # noqa: F401
                           MissionPlan, OffboardError, OrbitYawBehavior, Point, Polygon, PositionNedYaw,
                           VelocityBodyYawspeed, close, connect, mission_raw, no_setpoint_set)

R = 6371000.0
# Vehicle time runs this many times real time: nothing here waits on real time but MAVSDK's
# own timeouts, which are generous next to a reply's latency.
EXAMPLE_SPEED = 4.0


def offset(lat, lon, n, e):
    return lat + math.degrees(n / R), lon + math.degrees(e / (R * math.cos(math.radians(lat))))


def ne(lat0, lon0, lat, lon):
    return math.radians(lat - lat0) * R, math.radians(lon - lon0) * R * math.cos(math.radians(lat0))


# The examples' own distances and altitudes (hundreds of metres, 20-50 m up) fly at this speed.
FAR_SPEED = 10.0


@pytest.fixture
def vehicle(tmp_path):
    """(SITL, a connected drone with global position and home, home, event loop)."""
    yield from _vehicle(tmp_path, EXAMPLE_SPEED)


@pytest.fixture
def vehicle_fast(tmp_path):
    """As `vehicle`, at --speed 10 (PX4's own SITL tests run sped up too)."""
    yield from _vehicle(tmp_path, FAR_SPEED)


def _vehicle(tmp_path, speed):
    port = free_udp_port()
    sitl = Sitl([f"udpout:127.0.0.1:{port}"], tmp_path, speed=speed)
    loop = asyncio.new_event_loop()

    async def ready():
        drone = await connect(port)
        async for health in drone.telemetry.health():
            if health.is_global_position_ok and health.is_home_position_ok:
                break
        async for home in drone.telemetry.home():
            return drone, home

    drone, home = loop.run_until_complete(asyncio.wait_for(ready(), 60))
    try:
        yield sitl, drone, home, loop
    finally:
        loop.run_until_complete(close(drone))
        loop.close()
        sitl.stop()


def run(loop, coro, timeout=120):
    return loop.run_until_complete(asyncio.wait_for(coro, timeout))


async def first(stream, cond=lambda x: True):
    async for x in stream:
        if cond(x):
            return x


async def wait_landed_disarmed(drone):
    await first(drone.telemetry.armed(), lambda a: not a)


async def take_off(drone, alt=None):
    if alt is not None:
        await drone.action.set_takeoff_altitude(alt)
    await drone.action.arm()
    await drone.action.takeoff()
    target = alt if alt is not None else await drone.action.get_takeoff_altitude()
    await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 0.9 * target)


def test_takeoff_and_land(vehicle):
    _, drone, _, loop = vehicle

    async def example():
        await take_off(drone, 2.0)
        await drone.action.land()
        await wait_landed_disarmed(drone)

    run(loop, example())


def test_mission_with_camera_and_gimbal_items_is_flown_and_ends_disarmed(vehicle):
    _, drone, home, loop = vehicle

    async def example():
        lat0, lon0 = home.latitude_deg, home.longitude_deg
        items = []
        for i, (n, e) in enumerate([(3, 0), (3, 3), (0, 3)]):
            lat, lon = offset(lat0, lon0, n, e)
            # As the example: gimbal angles and camera actions on items the vehicle does not act on.
            items.append(MissionItem(lat, lon, 2.0, 1.0, True, -45.0 if i else float("nan"), 0.0 if i else float("nan"),
                                     MissionItem.CameraAction.TAKE_PHOTO if i == 1 else MissionItem.CameraAction.NONE,
                                     float("nan"), float("nan"), 0.5, float("nan"), float("nan"),
                                     MissionItem.VehicleAction.NONE))
        await drone.mission.set_return_to_launch_after_mission(True)
        await drone.mission.upload_mission(MissionPlan(items))
        await drone.action.arm()
        await drone.mission.start_mission()
        await first(drone.mission.mission_progress(), lambda p: p.current == p.total)
        await wait_landed_disarmed(drone)

    run(loop, example(), 240)


def test_mission_raw_upload_download_and_fly(vehicle):
    _, drone, home, loop = vehicle

    async def example():
        lat, lon = offset(home.latitude_deg, home.longitude_deg, 2, 2)
        rel = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        items = [
            mission_raw.MissionItem(0, rel, 22, 1, 1, 0, 0, 0, float("nan"), 0, 0, 2.0, 0),
            mission_raw.MissionItem(1, rel, 16, 0, 1, 0, 0.5, 0, float("nan"), int(lat * 1e7), int(lon * 1e7), 2.0, 0),
            mission_raw.MissionItem(2, 2, 20, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0),
        ]
        await drone.mission_raw.upload_mission(items)
        down = await drone.mission_raw.download_mission()
        assert [i.command for i in down] == [22, 16, 20]
        await drone.action.arm()
        await drone.mission_raw.start_mission()
        await wait_landed_disarmed(drone)

    run(loop, example(), 180)


def test_mission_import_with_rally_points_and_rtl_to_the_rally_point(vehicle, tmp_path):
    _, drone, home, loop = vehicle
    lat0, lon0 = home.latitude_deg, home.longitude_deg
    wlat, wlon = offset(lat0, lon0, 5, 5)
    rlat, rlon = offset(lat0, lon0, 6, 6)
    plan = {
        "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
        "mission": {"cruiseSpeed": 1, "firmwareType": 12, "hoverSpeed": 1, "vehicleType": 2, "version": 2,
                    "plannedHomePosition": [lat0, lon0, home.absolute_altitude_m],
                    "items": [
                        {"type": "SimpleItem", "autoContinue": True, "command": 22, "doJumpId": 1, "frame": 3,
                         "params": [0, 0, 0, None, 0, 0, 2.0], "AMSLAltAboveTerrain": None, "Altitude": 2.0, "AltitudeMode": 1},
                        {"type": "SimpleItem", "autoContinue": True, "command": 16, "doJumpId": 2, "frame": 3,
                         "params": [0, 0.5, 0, None, wlat, wlon, 2.0], "AMSLAltAboveTerrain": None, "Altitude": 2.0, "AltitudeMode": 1},
                    ]},
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [[rlat, rlon, 3.0]], "version": 2},
    }
    path = tmp_path / "with_rally.plan"
    path.write_text(json.dumps(plan))

    async def example():
        data = await drone.mission_raw.import_qgroundcontrol_mission(str(path))
        assert len(data.mission_items) == 2 and len(data.rally_items) == 1
        await drone.mission_raw.upload_mission(data.mission_items)
        await drone.mission_raw.upload_rally_points(data.rally_items)
        await drone.action.arm()
        await drone.mission_raw.start_mission()
        # MAVSDK's mission_raw progress counts the last upload of any type (here the one rally
        # point), so the waypoint is waited for by position.
        await first(drone.telemetry.position(),
                    lambda p: math.dist(ne(lat0, lon0, p.latitude_deg, p.longitude_deg), (5, 5)) < 0.5)
        await drone.action.return_to_launch()
        await wait_landed_disarmed(drone)
        pos = await first(drone.telemetry.position())
        n, e = ne(lat0, lon0, pos.latitude_deg, pos.longitude_deg)
        assert math.hypot(n - 6, e - 6) < 1.0, f"landed at {n:.1f} N {e:.1f} E, not at the rally point"

    run(loop, example(), 240)


def test_geofence_upload_and_a_breach_is_stopped(vehicle):
    _, drone, home, loop = vehicle
    lat0, lon0 = home.latitude_deg, home.longitude_deg

    async def example():
        corners = [offset(lat0, lon0, n, e) for n, e in [(-5, -5), (5, -5), (5, 5), (-5, 5)]]
        polygon = Polygon([Point(lat, lon) for lat, lon in corners], FenceType.INCLUSION)
        await drone.geofence.upload_geofence(GeofenceData([polygon], []))
        await take_off(drone, 2.0)
        # Sent 30 m away: the fence holds it inside (GF_ACTION, default hold).
        lat, lon = offset(lat0, lon0, 30, 0)
        await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 2.0, 0.0)
        farthest = 0.0
        async for pos in drone.telemetry.position():
            n, e = ne(lat0, lon0, pos.latitude_deg, pos.longitude_deg)
            farthest = max(farthest, n)
            if farthest > 7 or (await first(drone.telemetry.velocity_ned())).north_m_s < 0.05 and farthest > 3:
                break
        # At MPC_XY_CRUISE the vehicle reaches the fence at about 3 m/s (1 m/s^2 from rest over
        # 5 m) and the breach (1 m of slack) holds it where it is, braking: 2-3 m beyond.
        assert farthest < 8.5, f"{farthest:.1f} m north, the fence is at 5 m"
        await drone.action.land()
        await wait_landed_disarmed(drone)

    run(loop, example(), 180)


def test_goto_location_flies_there_and_holds(vehicle):
    _, drone, home, loop = vehicle

    async def example():
        await take_off(drone, 2.0)
        lat, lon = offset(home.latitude_deg, home.longitude_deg, 4, -3)
        await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 3.0, 90.0)

        def there(p):
            n, e = ne(home.latitude_deg, home.longitude_deg, p.latitude_deg, p.longitude_deg)
            return math.hypot(n - 4, e + 3) < 0.5 and abs(p.relative_altitude_m - 3.0) < 0.4

        await first(drone.telemetry.position(), there)
        await drone.action.land()
        await wait_landed_disarmed(drone)

    run(loop, example(), 180)


def test_do_orbit_circles_the_centre_at_the_radius(vehicle):
    _, drone, home, loop = vehicle

    async def example():
        await take_off(drone, 2.0)
        await drone.action.do_orbit(3.0, 1.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER,
                                    home.latitude_deg, home.longitude_deg, home.absolute_altitude_m + 2.0)
        radii, bearings = [], []
        async for p in drone.telemetry.position():
            n, e = ne(home.latitude_deg, home.longitude_deg, p.latitude_deg, p.longitude_deg)
            r = math.hypot(n, e)
            if r > 2.0:
                radii.append(r)
                bearings.append(math.atan2(e, n))
            if len(radii) > 150:
                break
        settled = radii[len(radii) // 2:]
        assert all(abs(r - 3.0) < 0.6 for r in settled), (min(settled), max(settled))
        turned = sum(abs(math.remainder(b - a, 2 * math.pi)) for a, b in zip(bearings, bearings[1:]))
        assert turned > 1.0, "it circles"
        await drone.action.land()
        await wait_landed_disarmed(drone)

    run(loop, example(), 240)


async def start_offboard(drone, set_first_setpoint):
    """Sets the first setpoint and starts offboard, as the examples do. MAVSDK 3.x forgets the
    setpoint it was given when a heartbeat that is not offboard's comes more than 3 s after its
    last start (OffboardImpl::process_heartbeat): one landing between the two calls makes start()
    fail NO_SETPOINT_SET without asking the vehicle. Such a start is tried again (three times at
    most); what raises is the vehicle's refusal."""
    for attempt in range(3):
        await set_first_setpoint()
        try:
            return await drone.offboard.start()
        except OffboardError as e:
            if not no_setpoint_set(e) or attempt == 2:
                raise


def test_offboard_position_ned_starts_right_after_the_first_setpoint_20_of_20(vehicle):
    _, drone, _, loop = vehicle

    async def example():
        await take_off(drone, 2.0)
        # Setpoints go stale after COM_OF_LOSS_T of wall time (whatever the SITL's speed): 0.4 s
        # here, so that the wait between rounds makes each start a fresh one.
        await drone.param.set_param_float("COM_OF_LOSS_T", 0.4)
        refused = []
        for k in range(20):
            sp = PositionNedYaw(0.5 * (k % 2), 0.0, -2.0, 0.0)
            try:
                await start_offboard(drone, lambda: drone.offboard.set_position_ned(sp))
            except OffboardError as e:
                refused.append(f"round {k}: {e}")
            await asyncio.sleep(0.3)
            await drone.offboard.stop()
            await asyncio.sleep(0.6)  # the setpoint goes stale (COM_OF_LOSS_T): the next start is a fresh one
        assert refused == []
        await drone.action.land()
        await wait_landed_disarmed(drone)

    run(loop, example(), 240)


def test_offboard_velocity_body_moves_along_the_heading(vehicle):
    _, drone, home, loop = vehicle

    async def example():
        await take_off(drone, 2.0)
        await start_offboard(drone, lambda: drone.offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0)))
        heading = (await first(drone.telemetry.heading())).heading_deg
        await drone.offboard.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0))
        await asyncio.sleep(3.0 / 2.0)
        v = await first(drone.telemetry.velocity_ned())
        want = math.radians(heading)
        along = v.north_m_s * math.cos(want) + v.east_m_s * math.sin(want)
        assert along > 0.5, f"{along:.2f} m/s along the heading"
        await drone.offboard.stop()
        await drone.action.land()
        await wait_landed_disarmed(drone)

    run(loop, example(), 180)


def test_offboard_attitude_tilts_and_thrust_holds_it_up(vehicle):
    _, drone, _, loop = vehicle

    async def example():
        await take_off(drone, 2.5)
        await start_offboard(drone, lambda: drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5)))
        await drone.offboard.set_attitude(Attitude(5.0, 0.0, 0.0, 0.5))
        await asyncio.sleep(1.0)
        att = await first(drone.telemetry.attitude_euler())
        assert att.roll_deg > 2.0, att
        await drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))
        await asyncio.sleep(0.5)
        pos = await first(drone.telemetry.position())
        assert pos.relative_altitude_m > 0.5
        await drone.offboard.stop()
        await drone.action.land()
        await wait_landed_disarmed(drone)

    run(loop, example(), 180)


def test_failure_injection_turns_a_motor_off_and_the_vehicle_says_so(vehicle):
    _, drone, _, loop = vehicle

    async def example():
        await drone.param.set_param_int("SYS_FAILURE_EN", 1)
        await take_off(drone, 2.0)
        await drone.failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.OFF, 6)
        text = await first(drone.telemetry.status_text(), lambda t: t.text.startswith("motor 6 failed"))
        assert "7 motors left" in text.text
        pos = await first(drone.telemetry.position())
        assert pos.relative_altitude_m > 1.0, "still flying on seven"
        await drone.action.land()
        await wait_landed_disarmed(drone)

    run(loop, example(), 180)


def test_telemetry_and_gps_info(vehicle):
    _, drone, _, loop = vehicle

    async def example():
        gps = await first(drone.telemetry.gps_info())
        assert gps.num_satellites == 0, "motion capture, no satellites"
        battery = await first(drone.telemetry.battery())
        assert 0.0 <= battery.remaining_percent <= 100.0
        flight_mode = await first(drone.telemetry.flight_mode())
        assert flight_mode is not None
        in_air = await first(drone.telemetry.in_air())
        assert in_air is False

    run(loop, example(), 60)


def test_all_params_and_firmware_version(vehicle):
    _, drone, _, loop = vehicle

    async def example():
        params = await drone.param.get_all_params()
        ints = {p.name: p.value for p in params.int_params}
        floats = {p.name: p.value for p in params.float_params}
        assert ints["SYS_AUTOSTART"] == 12001 and ints["SYS_FAILURE_EN"] == 0
        assert "MIS_TAKEOFF_ALT" in floats and "FDI_DROP_RATIO" in floats
        assert "_HASH_CHECK" not in ints and "_HASH_CHECK" not in floats
        version = await drone.info.get_version()
        assert (version.flight_sw_major, version.flight_sw_minor) == (1, 15)
        assert getattr(version.flight_sw_version_type, "name", str(version.flight_sw_version_type)).endswith("DEV")

    run(loop, example(), 60)


# The examples' flights at their own sizes, at --speed 10 (issue 19): goto.py flies 191 m away
# and 20 m up, mission.py's items are 25 m up, mission_import.py's 50 m up, do_orbit.py's centre
# 54 m away; a survey 500 m out at 120 m is the fence's other case (src/runtime/envelope.rs).
GOTO_LAT, GOTO_LON = 47.397606, 8.543060  # goto.py's target, ~191 m from PX4 SITL's home


def px4_time(distance_m, cruise=5.0, accel=1.0):
    """How long a straight leg takes at PX4's cruise speed, accelerating and braking at MPC_ACC_HOR."""
    return distance_m / cruise + cruise / accel


def test_goto_py_191_m_away_20_m_up_arrives_within_the_time_px4s_speeds_give(vehicle_fast):
    _, drone, home, loop = vehicle_fast

    async def example():
        await take_off(drone)  # MIS_TAKEOFF_ALT, PX4's 2.5 m, at MPC_TKO_SPEED
        n, e = ne(home.latitude_deg, home.longitude_deg, GOTO_LAT, GOTO_LON)
        distance = math.hypot(n, e)
        assert 185 < distance < 195, distance
        start = await first(drone.telemetry.position())
        clock = asyncio.get_running_loop().time
        await drone.action.goto_location(GOTO_LAT, GOTO_LON, home.absolute_altitude_m + 20.0, 0.0)
        t0 = clock()
        async for p in drone.telemetry.position():
            dn, de = ne(home.latitude_deg, home.longitude_deg, p.latitude_deg, p.longitude_deg)
            if math.hypot(dn - n, de - e) < 1.0 and abs(p.relative_altitude_m - 20.0) < 1.0:
                break
        # Vehicle seconds: the SITL runs FAR_SPEED times the wall clock.
        vehicle_s = (clock() - t0) * FAR_SPEED
        # 191 m at 5 m/s with 1 m/s^2 to speed up and to brake: 43 s; 20 % and 3 s to settle.
        budget = 1.2 * px4_time(distance) + 3.0
        print(f"goto.py: {distance:.0f} m and 20 m up in {vehicle_s:.1f} s of vehicle time (PX4's speeds: "
              f"{px4_time(distance):.1f} s, budget {budget:.1f} s)")
        assert vehicle_s < budget, f"arrived after {vehicle_s:.0f} s of vehicle time, PX4's speeds give {budget:.0f} s"
        assert start.relative_altitude_m > 2.0
        await drone.action.land()

    run(loop, example(), 120)


def test_mission_py_and_mission_import_altitudes_25_and_50_m_up_and_the_return_altitude(vehicle_fast):
    _, drone, home, loop = vehicle_fast

    async def example():
        lat0, lon0 = home.latitude_deg, home.longitude_deg
        # mission.py's three items, 25 m up, ~40-60 m from home; then one 50 m up (mission_import).
        items = []
        for (n, e, alt) in [(33.0, -2.4, 25.0), (33.0, 40.0, 25.0), (0.0, 56.0, 25.0), (20.0, 20.0, 50.0)]:
            lat, lon = offset(lat0, lon0, n, e)
            items.append(MissionItem(lat, lon, alt, 10.0, True, float("nan"), float("nan"),
                                     MissionItem.CameraAction.NONE, float("nan"), float("nan"), 1.0,
                                     float("nan"), float("nan"), MissionItem.VehicleAction.NONE))
        # MAVSDK's takeoff and return altitudes (MIS_TAKEOFF_ALT, RTL_RETURN_ALT). Its maximum
        # speed, MPC_XY_VEL_MAX: set_maximum_speed is gone from both lines (3.15, 4.1), which
        # set the parameter; here the parameter itself, and set_current_speed below.
        await drone.action.set_takeoff_altitude(5.0)
        assert abs(await drone.action.get_takeoff_altitude() - 5.0) < 1e-3
        await drone.action.set_return_to_launch_altitude(30.0)
        assert abs(await drone.action.get_return_to_launch_altitude() - 30.0) < 1e-3
        await drone.param.set_param_float("MPC_XY_VEL_MAX", 6.0)
        assert abs(await drone.param.get_param_float("MPC_XY_VEL_MAX") - 6.0) < 1e-3
        await drone.mission.set_return_to_launch_after_mission(True)
        await drone.mission.upload_mission(MissionPlan(items))
        top = [0.0]

        async def watch():
            async for p in drone.telemetry.position():
                top[0] = max(top[0], p.relative_altitude_m)

        watcher = asyncio.ensure_future(watch())
        await drone.action.arm()
        await drone.mission.start_mission()
        # DO_CHANGE_SPEED in flight (MAVSDK's set_current_speed): taken, capped at MPC_XY_VEL_MAX.
        await first(drone.telemetry.position(), lambda p: p.relative_altitude_m > 10.0)
        await drone.action.set_current_speed(4.0)
        await first(drone.mission.mission_progress(), lambda p: p.current == p.total)
        await wait_landed_disarmed(drone)
        watcher.cancel()
        assert top[0] > 49.0, f"climbed to {top[0]:.1f} m of the last item's 50 m"

    run(loop, example(), 240)
