"""The MAVSDK-Python line this environment has, behind one face: 3.x (gRPC, `System`, streams
as methods) or 4.x (native, `Mavsdk` + `*Async` plugins, streams as `subscribe_*`). The example
tests are written once, as the 3.x examples read, and run under both lines."""

import asyncio
import socket

import mavsdk

LINE = int(mavsdk.__version__.split(".")[0]) if hasattr(mavsdk, "__version__") else 3
try:  # 4.x
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    LINE = 4
except ImportError:
    LINE = 3

if LINE == 4:
    from mavsdk.plugins.action import OrbitYawBehavior  # noqa: F401
    from mavsdk.plugins.failure import FailureType, FailureUnit  # noqa: F401
    from mavsdk.plugins.geofence import Circle, FenceType, GeofenceData, Point, Polygon  # noqa: F401
    from mavsdk.plugins.mission import MissionItem, MissionPlan  # noqa: F401
    from mavsdk.plugins import mission_raw  # noqa: F401
    from mavsdk.plugins.offboard import Attitude, OffboardError, OffboardResult, PositionNedYaw, VelocityBodyYawspeed  # noqa: F401
else:
    from mavsdk.action import OrbitYawBehavior  # noqa: F401
    from mavsdk.failure import FailureType, FailureUnit  # noqa: F401
    from mavsdk.geofence import Circle, FenceType, GeofenceData, Point, Polygon  # noqa: F401
    from mavsdk.mission import MissionItem, MissionPlan  # noqa: F401
    from mavsdk import mission_raw  # noqa: F401
    from mavsdk.offboard import Attitude, OffboardError, OffboardResult, PositionNedYaw, VelocityBodyYawspeed  # noqa: F401


def no_setpoint_set(error):
    """Whether an OffboardError is MAVSDK's own NO_SETPOINT_SET: refused in the client, the vehicle
    never asked."""
    if LINE == 4:
        return error.result == OffboardResult.NO_SETPOINT_SET
    return error._result.result == OffboardResult.Result.NO_SETPOINT_SET


class _Plugin:
    """A 4.x plugin with 3.x's names: `position()` streams `subscribe_position()`."""

    def __init__(self, inner):
        self._inner = inner

    def __getattr__(self, name):
        sub = getattr(self._inner, f"subscribe_{name}", None)
        return sub if sub is not None else getattr(self._inner, name)


class _Drone4:
    def __init__(self, mav, system):
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.failure import FailureAsync
        from mavsdk.asyncio.plugins.geofence import GeofenceAsync
        from mavsdk.asyncio.plugins.info import InfoAsync
        from mavsdk.asyncio.plugins.mission import MissionAsync
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
        self._mav = mav
        self.action = _Plugin(ActionAsync(system))
        self.failure = _Plugin(FailureAsync(system))
        self.geofence = _Plugin(GeofenceAsync(system))
        self.info = _Plugin(InfoAsync(system))
        self.mission = _Plugin(MissionAsync(system))
        self.mission_raw = _Plugin(MissionRawAsync(system))
        self.offboard = _Plugin(OffboardAsync(system))
        self.param = _Plugin(ParamAsync(system))
        self.telemetry = _Plugin(TelemetryAsync(system))


def _free_tcp_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


async def connect(udp_port):
    """A connected drone listening on udp_port (udpin), as the examples connect."""
    url = f"udpin://127.0.0.1:{udp_port}"
    if LINE == 4:
        mav = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        await mav.__aenter__()
        await mav.add_any_connection(url)
        system = await mav.first_autopilot(timeout_s=30)
        assert system is not None, "no autopilot"
        return _Drone4(mav, system)
    drone = mavsdk.System(port=_free_tcp_port())  # its own mavsdk_server per test
    await drone.connect(system_address=url)
    async for state in drone.core.connection_state():
        if state.is_connected:
            break
    return drone


async def close(drone):
    if LINE == 4:
        await drone._mav.__aexit__(None, None, None)
    else:
        drone.__del__()
        await asyncio.sleep(0)
