"""MAVSDK-Python against `supertwist sitl`: health OK, arm, OFFBOARD position NED, land, landed and disarmed.

MAVSDK-Python drives the C++ `mavsdk_server` shipped in its wheel over gRPC. We start that server ourselves (free gRPC
port, its output kept for the failure report) listening on `udpin://127.0.0.1:Q`, and give the daemon
`--mavlink udpout:127.0.0.1:Q`, as PX4 SITL's API link sends to MAVSDK's 14540.
"""

import asyncio
import math
import subprocess
import warnings
from pathlib import Path

import pytest
from conftest import attach_log, free_tcp_port, free_udp_port, tail, wall

with warnings.catch_warnings():
    # mavsdk 3.x announces that its successor (4.x, a different API) took over the name; this pin is deliberate.
    warnings.simplefilter("ignore", FutureWarning)
    import mavsdk
    import mavsdk.bin
    from mavsdk import System
    from mavsdk.offboard import PositionNedYaw
    from mavsdk.telemetry import FlightMode, LandedState


@pytest.fixture
def mavsdk_link(request, start_sitl, tmp_path):
    """(daemon, grpc_port): a daemon sending to Q and a mavsdk_server listening on Q."""
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q])
    grpc_port = free_tcp_port()
    server_bin = Path(mavsdk.bin.__file__).parent / "mavsdk_server"
    log_path = tmp_path / "mavsdk_server.log"
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(
            [str(server_bin), "-p", str(grpc_port), f"udpin://127.0.0.1:{q}"],
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    attach_log(request.node, "mavsdk_server", lambda: tail(log_path))
    yield daemon, grpc_port
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5)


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


async def fly(grpc_port, daemon):
    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    # mavsdk_server starts its gRPC service once it has discovered the autopilot
    await asyncio.wait_for(drone.connect(), timeout=wall(10, slack=20))
    await first(drone.core.connection_state(), lambda s: s.is_connected, wall(10), "connection")
    daemon.check_alive()

    health = await first(
        drone.telemetry.health(),
        lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_armable,
        wall(20, slack=15),
        "health: global position, home position, armable",
    )
    print("health:", health)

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
    target = (2.0, 1.0, -2.0)
    await drone.offboard.set_position_ned(PositionNedYaw(*target, 0.0))
    pv = await first(
        drone.telemetry.position_velocity_ned(),
        lambda pv: distance(pv.position, target) < 0.3,
        wall(20),
        "position within 0.3 m of (2, 1, -2) NED",
    )
    print("at", pv.position)
    daemon.check_alive()

    await asyncio.wait_for(drone.offboard.stop(), timeout=10)
    await asyncio.wait_for(drone.action.land(), timeout=10)
    await first(drone.telemetry.landed_state(), lambda s: s == LandedState.ON_GROUND, wall(30), "landed ON_GROUND")
    await first(drone.telemetry.armed(), lambda a: not a, wall(15), "disarmed after landing")


def test_mavsdk_health_arm_offboard_land(mavsdk_link):
    daemon, grpc_port = mavsdk_link
    asyncio.run(fly(grpc_port, daemon))
    daemon.check_alive()
