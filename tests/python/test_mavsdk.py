"""MAVSDK against `supertwist sitl`, through both of its Python APIs, each flying the same two flights: health OK,
arm, OFFBOARD position NED, land, landed and disarmed; and the mission plugin from upload and download to mission
finished, return, landed and disarmed.

- MAVSDK 4 (`pip install mavsdk`, what a newcomer gets): the native binding, MAVSDK's C++ library inside this
  process. `Mavsdk(Configuration(...))` listens on `udpin://127.0.0.1:Q` and finds the autopilot; plugins are built
  on the system (`ActionAsync(system)`, `OffboardAsync(system)`, `MissionAsync(system)`, `TelemetryAsync(system)`).
- The gRPC API (`pip install mavsdk-grpc`, imported as `mavsdk_grpc`; it was `mavsdk` up to 3.x): drives the C++
  `mavsdk_server` shipped in its wheel, which the `start_mavsdk_server` fixture starts listening on
  `udpin://127.0.0.1:Q`.

The two packages install side by side (different import names). The daemon is given `--mavlink udpout:127.0.0.1:Q`,
as PX4 SITL's API link sends to MAVSDK's 14540. The README's two MAVSDK scripts are read out of README.md and run as
written, with only their ports (MAVSDK's 14540, the gRPC 50051) changed to free ones.
"""

import asyncio
import math
import re
import subprocess
import sys

import pytest
from conftest import REPO, SPEED, free_tcp_port, free_udp_port, wall

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission import MissionItem as MissionItem4
from mavsdk.plugins.mission import MissionPlan as MissionPlan4
from mavsdk.plugins.offboard import PositionNedYaw as PositionNedYaw4
from mavsdk.plugins.telemetry import FlightMode as FlightMode4
from mavsdk.plugins.telemetry import LandedState as LandedState4
from mavsdk_grpc import System
from mavsdk_grpc.mission import MissionItem, MissionPlan
from mavsdk_grpc.offboard import PositionNedYaw
from mavsdk_grpc.telemetry import FlightMode, LandedState

MAVSDK_SPEED = max(SPEED, 5.0)

HOME_LAT, HOME_LON = 47.397742, 8.545594  # the daemon's default home (PX4 SITL's)
EARTH_RADIUS_M = 6_371_000.0

OFFBOARD_TARGET = (2.0, 1.0, -2.0)  # NED (m)
MISSION_SQUARE = ((4.0, 0.0), (4.0, 4.0), (0.0, 4.0))  # north, east (m) at 3 m up, 4 m/s


async def first(stream, predicate, timeout, what):
    """First item of the async generator `stream` satisfying predicate, within `timeout` wall seconds."""
    last = []

    async def scan():
        async for item in stream:
            last[:] = [item]
            if predicate(item):
                return item

    try:
        return await asyncio.wait_for(scan(), timeout)
    except asyncio.TimeoutError:
        raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}; last seen: {last[0] if last else None}")


def distance(p, target):
    return math.dist((p.north_m, p.east_m, p.down_m), target)


def offset(north_m, east_m):
    """Latitude, longitude (deg) `north_m`, `east_m` from home (flat earth)."""
    lat = HOME_LAT + math.degrees(north_m / EARTH_RADIUS_M)
    lon = HOME_LON + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT))))
    return lat, lon


def waypoint_args(north_m, east_m):
    """MissionItem's fields, in the order both APIs take them: a fly-through waypoint 3 m up at 4 m/s."""
    lat, lon = offset(north_m, east_m)
    nan = math.nan
    # lat, lon, relative alt, speed, fly through, gimbal pitch, gimbal yaw, camera action, loiter time,
    # photo interval, acceptance radius, yaw, photo distance, vehicle action
    return [lat, lon, 3.0, 4.0, True, nan, nan, None, nan, nan, 1.0, nan, nan, None]


def assert_same_mission(back, sent):
    assert len(back) == len(sent)
    for got, want in zip(back, sent):
        assert got.latitude_deg == pytest.approx(want.latitude_deg, abs=2e-7)
        assert got.longitude_deg == pytest.approx(want.longitude_deg, abs=2e-7)
        assert got.relative_altitude_m == pytest.approx(want.relative_altitude_m, abs=1e-3)
        assert got.speed_m_s == pytest.approx(want.speed_m_s)


def progress_done(seen, total):
    def done(p):
        seen.append((p.current, p.total))
        return p.total == total and p.current == p.total

    return done


def assert_monotonic(seen):
    currents = [c for c, _ in seen]
    assert currents == sorted(currents), f"progress went backwards: {seen}"


# -- MAVSDK 4, the native binding -----------------------------------------------------------------------------------


async def native_system(udp_port, daemon):
    """(Mavsdk, System): MAVSDK 4 listening on `udp_port`, with the autopilot found."""
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{udp_port}")
    system = await mavsdk.first_autopilot(timeout_s=wall(10, slack=20))
    assert system is not None, "MAVSDK found no autopilot"
    assert await system.get_system_id() == 1
    daemon.check_alive()
    return mavsdk, system


async def native_health(telemetry):
    return await first(
        telemetry.subscribe_health(),
        lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_armable,
        wall(20, slack=15),
        "health: global position, home position, armable",
    )


async def native_land_and_disarm(telemetry):
    await first(
        telemetry.subscribe_landed_state(), lambda s: s == LandedState4.ON_GROUND, wall(60), "landed ON_GROUND"
    )
    await first(telemetry.subscribe_armed(), lambda a: not a, wall(15), "disarmed after landing")


async def native_offboard(udp_port, daemon):
    mavsdk, system = await native_system(udp_port, daemon)
    try:
        telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        print("health:", vars(await native_health(telemetry)))

        await asyncio.wait_for(action.arm(), timeout=10)
        await first(telemetry.subscribe_armed(), lambda a: a, wall(5), "armed")

        # a setpoint before offboard.start(), as MAVSDK and PX4 require
        await offboard.set_position_ned(PositionNedYaw4(0.0, 0.0, -2.0, 0.0))
        await asyncio.wait_for(offboard.start(), timeout=10)
        await first(
            telemetry.subscribe_flight_mode(), lambda m: m == FlightMode4.OFFBOARD, wall(5), "flight mode OFFBOARD"
        )
        await first(
            telemetry.subscribe_position_velocity_ned(),
            lambda pv: distance(pv.position, (0.0, 0.0, -2.0)) < 0.3,
            wall(20),
            "climb to (0, 0, -2) NED",
        )
        await offboard.set_position_ned(PositionNedYaw4(*OFFBOARD_TARGET, 0.0))
        pv = await first(
            telemetry.subscribe_position_velocity_ned(),
            lambda pv: distance(pv.position, OFFBOARD_TARGET) < 0.3,
            wall(20),
            f"position within 0.3 m of {OFFBOARD_TARGET} NED",
        )
        print("at", vars(pv.position))
        daemon.check_alive()

        await asyncio.wait_for(offboard.stop(), timeout=10)
        await asyncio.wait_for(action.land(), timeout=10)
        await native_land_and_disarm(telemetry)
    finally:
        mavsdk.destroy()


async def native_mission(udp_port, daemon):
    mavsdk, system = await native_system(udp_port, daemon)
    try:
        telemetry, action, mission = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        await native_health(telemetry)

        items = []
        for n, e in MISSION_SQUARE:
            args = waypoint_args(n, e)
            args[7], args[13] = MissionItem4.CameraAction.NONE, MissionItem4.VehicleAction.NONE
            items.append(MissionItem4(*args))
        await mission.set_return_to_launch_after_mission(False)
        await asyncio.wait_for(mission.upload_mission(MissionPlan4(items)), timeout=20)
        back = await asyncio.wait_for(mission.download_mission(), timeout=20)
        assert_same_mission(back.mission_items, items)

        await asyncio.wait_for(action.arm(), timeout=10)
        await first(telemetry.subscribe_armed(), lambda a: a, wall(5), "armed")
        await asyncio.wait_for(mission.start_mission(), timeout=10)
        seen = []
        await first(
            mission.subscribe_mission_progress(),
            progress_done(seen, len(items)),
            wall(60),
            "mission progress to the last item",
        )
        assert_monotonic(seen)
        assert await asyncio.wait_for(mission.is_mission_finished(), timeout=10)
        daemon.check_alive()

        await asyncio.wait_for(action.return_to_launch(), timeout=10)
        await native_land_and_disarm(telemetry)
        return seen
    finally:
        mavsdk.destroy()


def test_mavsdk4_health_arm_offboard_land(start_sitl):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    asyncio.run(native_offboard(q, daemon))
    daemon.check_alive()


def test_mavsdk4_mission_upload_fly_and_return(start_sitl):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    print("mission progress:", asyncio.run(native_mission(q, daemon)))
    daemon.check_alive()


# -- the gRPC API (mavsdk_grpc, mavsdk_server) ----------------------------------------------------------------------


async def grpc_drone(grpc_port, daemon):
    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    # mavsdk_server starts its gRPC service once it has discovered the autopilot
    await asyncio.wait_for(drone.connect(), timeout=wall(10, slack=20))
    await first(drone.core.connection_state(), lambda s: s.is_connected, wall(10), "connection")
    daemon.check_alive()
    await first(
        drone.telemetry.health(),
        lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_armable,
        wall(20, slack=15),
        "health: global position, home position, armable",
    )
    return drone


async def grpc_land_and_disarm(drone):
    await first(drone.telemetry.landed_state(), lambda s: s == LandedState.ON_GROUND, wall(60), "landed ON_GROUND")
    await first(drone.telemetry.armed(), lambda a: not a, wall(15), "disarmed after landing")


async def grpc_offboard(grpc_port, daemon):
    drone = await grpc_drone(grpc_port, daemon)

    await asyncio.wait_for(drone.action.arm(), timeout=10)
    await first(drone.telemetry.armed(), lambda a: a, wall(5), "armed")

    # MAVSDK requires a setpoint before offboard.start()
    await drone.offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -2.0, 0.0))
    await asyncio.wait_for(drone.offboard.start(), timeout=10)
    await first(drone.telemetry.flight_mode(), lambda m: m == FlightMode.OFFBOARD, wall(5), "flight mode OFFBOARD")

    await first(
        drone.telemetry.position_velocity_ned(),
        lambda pv: distance(pv.position, (0.0, 0.0, -2.0)) < 0.3,
        wall(20),
        "climb to (0, 0, -2) NED",
    )
    await drone.offboard.set_position_ned(PositionNedYaw(*OFFBOARD_TARGET, 0.0))
    pv = await first(
        drone.telemetry.position_velocity_ned(),
        lambda pv: distance(pv.position, OFFBOARD_TARGET) < 0.3,
        wall(20),
        f"position within 0.3 m of {OFFBOARD_TARGET} NED",
    )
    print("at", pv.position)
    daemon.check_alive()

    await asyncio.wait_for(drone.offboard.stop(), timeout=10)
    await asyncio.wait_for(drone.action.land(), timeout=10)
    await grpc_land_and_disarm(drone)


async def grpc_mission(grpc_port, daemon):
    drone = await grpc_drone(grpc_port, daemon)

    items = []
    for n, e in MISSION_SQUARE:
        args = waypoint_args(n, e)
        args[7], args[13] = MissionItem.CameraAction.NONE, MissionItem.VehicleAction.NONE
        items.append(MissionItem(*args))
    await drone.mission.set_return_to_launch_after_mission(False)
    await asyncio.wait_for(drone.mission.upload_mission(MissionPlan(items)), timeout=20)
    back = await asyncio.wait_for(drone.mission.download_mission(), timeout=20)
    assert_same_mission(back.mission_items, items)

    await asyncio.wait_for(drone.action.arm(), timeout=10)
    await first(drone.telemetry.armed(), lambda a: a, wall(5), "armed")
    await asyncio.wait_for(drone.mission.start_mission(), timeout=10)
    seen = []
    await first(
        drone.mission.mission_progress(), progress_done(seen, len(items)), wall(60), "mission progress to the last item"
    )
    assert_monotonic(seen)
    assert await asyncio.wait_for(drone.mission.is_mission_finished(), timeout=10)
    daemon.check_alive()

    await asyncio.wait_for(drone.action.return_to_launch(), timeout=10)
    await grpc_land_and_disarm(drone)
    return seen


def test_mavsdk_grpc_health_arm_offboard_land(start_sitl, start_mavsdk_server):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    grpc_port = start_mavsdk_server(q)
    asyncio.run(grpc_offboard(grpc_port, daemon))
    daemon.check_alive()


def test_mavsdk_grpc_mission_upload_fly_and_return(start_sitl, start_mavsdk_server):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    grpc_port = start_mavsdk_server(q)
    print("mission progress:", asyncio.run(grpc_mission(grpc_port, daemon)))
    daemon.check_alive()


# -- the README's scripts -------------------------------------------------------------------------------------------

README_URL = "udpin://0.0.0.0:14540"
README_GRPC_PORT = "port=50051"


def readme_script(mark):
    """The ```python block right after the HTML comment `mark` in README.md."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert mark in text, f"README.md lost the marker {mark}"
    block = re.match(r"\s*```python\n(.*?)\n```", text[text.index(mark) + len(mark) :], re.S)
    assert block, f"no ```python block right after {mark}"
    return block.group(1)


@pytest.mark.parametrize(
    "mark",
    [
        "<!-- MAVSDK 4 example: tests/python/test_mavsdk.py runs the block below -->",
        "<!-- MAVSDK gRPC example: tests/python/test_mavsdk.py runs the block below -->",
    ],
    ids=["mavsdk4", "grpc"],
)
def test_readme_mavsdk_script_flies_as_written(start_sitl, tmp_path, mark):
    script = readme_script(mark)
    assert script.count(README_URL) == 1, f"the README script should listen on {README_URL}"
    q = free_udp_port()
    script = script.replace(README_URL, f"udpin://127.0.0.1:{q}")
    if "mavsdk_grpc" in script:
        assert script.count(README_GRPC_PORT) == 1, f"the gRPC script should name {README_GRPC_PORT}"
        script = script.replace(README_GRPC_PORT, f"port={free_tcp_port()}")
    path = tmp_path / "readme_example.py"
    path.write_text(script, encoding="utf-8")
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    # the script ends only once the vehicle has flown 5 m north, landed and disarmed
    p = subprocess.run(
        [sys.executable, str(path)], cwd=tmp_path, capture_output=True, text=True, timeout=wall(60, slack=60)
    )
    assert p.returncode == 0, f"stdout:\n{p.stdout}\nstderr:\n{p.stderr}"
    daemon.check_alive()
