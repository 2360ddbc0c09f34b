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
                           VelocityBodyYawspeed, close, connect, mission_raw)

R = 6371000.0
# Vehicle time runs this many times real time: nothing here waits on real time but MAVSDK's
# own timeouts, which are generous next to a reply's latency.
EXAMPLE_SPEED = 4.0


def offset(lat, lon, n, e):
    return lat + math.degrees(n / R), lon + math.degrees(e / (R * math.cos(math.radians(lat))))


def ne(lat0, lon0, lat, lon):
    return math.radians(lat - lat0) * R, math.radians(lon - lon0) * R * math.cos(math.radians(lat0))


@pytest.fixture
def vehicle(tmp_path):
    """(SITL, a connected drone with global position and home, home, event loop)."""
    port = free_udp_port()
    sitl = Sitl([f"udpout:127.0.0.1:{port}"], tmp_path, speed=EXAMPLE_SPEED)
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
        assert farthest < 6.5, f"{farthest:.1f} m north, the fence is at 5 m"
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


def test_offboard_position_ned_starts_right_after_the_first_setpoint_20_of_20(vehicle):
    _, drone, _, loop = vehicle

    async def example():
        await take_off(drone, 2.0)
        # Setpoints go stale after COM_OF_LOSS_T of wall time (whatever the SITL's speed): 0.4 s
        # here, so that the wait between rounds makes each start a fresh one.
        await drone.param.set_param_float("COM_OF_LOSS_T", 0.4)
        started = 0
        for k in range(20):
            await drone.offboard.set_position_ned(PositionNedYaw(0.5 * (k % 2), 0.0, -2.0, 0.0))
            try:
                await drone.offboard.start()
                started += 1
            except OffboardError:
                pass
            await asyncio.sleep(0.3)
            await drone.offboard.stop()
            await asyncio.sleep(0.6)  # the setpoint goes stale (COM_OF_LOSS_T): the next start is a fresh one
        assert started == 20
        await drone.action.land()
        await wait_landed_disarmed(drone)

    run(loop, example(), 240)


def test_offboard_velocity_body_moves_along_the_heading(vehicle):
    _, drone, home, loop = vehicle

    async def example():
        await take_off(drone, 2.0)
        await drone.offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
        await drone.offboard.start()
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
        await drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))
        await drone.offboard.start()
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
