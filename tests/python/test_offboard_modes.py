"""OFFBOARD without a position, through MAVSDK 4's native API on the wire, as MAVSDK-Python's examples fly it:
`offboard_velocity_ned.py` (set_velocity_ned), `offboard_velocity_body.py` (set_velocity_body) and
`offboard_attitude.py` (set_attitude, then set_attitude_rate), each from the ground, asserting that the vehicle
moves as commanded. The examples' wall-clock sleeps are simulated seconds here (divided by the daemon's speed).
"""

import asyncio
import math

from conftest import free_udp_port, wall
from test_mavsdk import MAVSDK_SPEED, first, native_health, native_system

from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.offboard import Attitude, AttitudeRate, VelocityBodyYawspeed, VelocityNedYaw
from mavsdk.plugins.telemetry import FlightMode


async def sim_sleep(seconds):
    """Sleeps `seconds` of simulated time."""
    await asyncio.sleep(seconds / MAVSDK_SPEED)


async def now(stream, what):
    """The next item of a telemetry stream."""
    return await first(stream, lambda _: True, wall(2), what)


def heading_error(a_deg, b_deg):
    return abs((a_deg - b_deg + 180.0) % 360.0 - 180.0)


async def start_offboard(system, setpoint):
    """Health, arm, the first setpoint `setpoint(offboard)` and offboard.start(), as every example does."""
    telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
    await native_health(telemetry)
    await asyncio.wait_for(action.arm(), timeout=10)
    await setpoint(offboard)
    await asyncio.wait_for(offboard.start(), timeout=10)
    await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD, wall(5), "OFFBOARD")
    return telemetry, action, offboard


async def velocity_ned(udp_port, daemon):
    mavsdk, system = await native_system(udp_port, daemon)
    try:
        telemetry, _, offboard = await start_offboard(
            system, lambda o: o.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
        )
        # A zero velocity on the ground: the vehicle stays there.
        await sim_sleep(2.0)
        pv = await now(telemetry.subscribe_position_velocity_ned(), "position")
        assert pv.position.down_m > -0.1, vars(pv.position)

        await offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, -1.0, 0.0))
        await sim_sleep(5.0)
        pv = await now(telemetry.subscribe_position_velocity_ned(), "climbing")
        assert pv.position.down_m < -3.0 and abs(pv.velocity.down_m_s + 1.0) < 0.1, (vars(pv.position), vars(pv.velocity))

        # North at 2 m/s, turning to face east.
        await offboard.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 90.0))
        await sim_sleep(5.0)
        pv = await now(telemetry.subscribe_position_velocity_ned(), "going north")
        att = await now(telemetry.subscribe_attitude_euler(), "attitude")
        v = pv.velocity
        assert abs(v.north_m_s - 2.0) < 0.15 and abs(v.east_m_s) < 0.15 and abs(v.down_m_s) < 0.15, vars(v)
        assert heading_error(att.yaw_deg, 90.0) < 3.0, vars(att)

        # The stream stops (MAVSDK's offboard.stop() switches to hold): the vehicle stops where it is.
        await asyncio.wait_for(offboard.stop(), timeout=10)
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, wall(5), "HOLD")
        await sim_sleep(4.0)
        pv = await now(telemetry.subscribe_position_velocity_ned(), "holding")
        speed = math.hypot(pv.velocity.north_m_s, pv.velocity.east_m_s)
        assert speed < 0.1 and pv.position.down_m < -3.0, (vars(pv.position), vars(pv.velocity))
        daemon.check_alive()
    finally:
        mavsdk.destroy()


async def velocity_body(udp_port, daemon):
    mavsdk, system = await native_system(udp_port, daemon)
    try:
        telemetry, _, offboard = await start_offboard(
            system, lambda o: o.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
        )
        # Climb while turning clockwise at 30 °/s, as the example's first step does.
        await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, -1.0, 30.0))
        await sim_sleep(4.0)
        await offboard.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
        await sim_sleep(1.0)
        att = await now(telemetry.subscribe_attitude_euler(), "attitude")
        assert 90.0 < att.yaw_deg % 360.0 < 150.0, f"heading {att.yaw_deg}° after 4 s at 30 °/s"

        # Forward and to the right: along the heading, rotated by it into north and east.
        await offboard.set_velocity_body(VelocityBodyYawspeed(2.0, 1.0, 0.0, 0.0))
        await sim_sleep(5.0)
        pv = await now(telemetry.subscribe_position_velocity_ned(), "flying forward")
        att = await now(telemetry.subscribe_attitude_euler(), "attitude")
        h = math.radians(att.yaw_deg)
        forward = pv.velocity.north_m_s * math.cos(h) + pv.velocity.east_m_s * math.sin(h)
        right = -pv.velocity.north_m_s * math.sin(h) + pv.velocity.east_m_s * math.cos(h)
        assert abs(forward - 2.0) < 0.15 and abs(right - 1.0) < 0.15, (forward, right, vars(pv.velocity), att.yaw_deg)
        assert abs(pv.velocity.down_m_s) < 0.15, vars(pv.velocity)
        daemon.check_alive()
    finally:
        mavsdk.destroy()


async def attitude(udp_port, daemon):
    mavsdk, system = await native_system(udp_port, daemon)
    try:
        telemetry, action, offboard = await start_offboard(
            system, lambda o: o.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0))
        )
        await sim_sleep(1.0)
        pv = await now(telemetry.subscribe_position_velocity_ned(), "on the ground")
        assert pv.position.down_m > -0.1, vars(pv.position)

        # The example: up at 70 % thrust, roll 30° right and left at 60 %, level at 60 %.
        await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.7))
        await sim_sleep(2.0)
        pv = await now(telemetry.subscribe_position_velocity_ned(), "going up")
        assert pv.position.down_m < -1.0 and pv.velocity.down_m_s < -1.0, (vars(pv.position), vars(pv.velocity))

        await offboard.set_attitude(Attitude(30.0, 0.0, 0.0, 0.6))
        await sim_sleep(2.0)
        pv = await now(telemetry.subscribe_position_velocity_ned(), "rolled right")
        att = await now(telemetry.subscribe_attitude_euler(), "attitude")
        assert abs(att.roll_deg - 30.0) < 2.0 and abs(att.pitch_deg) < 2.0, vars(att)
        assert pv.velocity.east_m_s > 3.0 and abs(pv.velocity.north_m_s) < 1.0, vars(pv.velocity)
        east_after_right = pv.velocity.east_m_s

        await offboard.set_attitude(Attitude(-30.0, 0.0, 0.0, 0.6))
        await sim_sleep(2.0)
        pv = await now(telemetry.subscribe_position_velocity_ned(), "rolled left")
        assert pv.velocity.east_m_s < east_after_right - 3.0, vars(pv.velocity)

        await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.6))
        await sim_sleep(2.0)
        att = await now(telemetry.subscribe_attitude_euler(), "level")
        assert abs(att.roll_deg) < 2.0 and abs(att.pitch_deg) < 2.0, vars(att)

        # Body rates: yaw clockwise at 30 °/s for 2 s.
        before = att.yaw_deg
        await offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 30.0, 0.6))
        await sim_sleep(2.0)
        await offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, 0.6))
        await sim_sleep(0.5)
        att = await now(telemetry.subscribe_attitude_euler(), "after the turn")
        assert heading_error(att.yaw_deg, before + 60.0) < 8.0, (before, vars(att))
        pv = await now(telemetry.subscribe_position_velocity_ned(), "still up")
        assert pv.position.down_m < -1.0, vars(pv.position)

        # The example ends with offboard.stop(): hold, then land.
        await asyncio.wait_for(offboard.stop(), timeout=10)
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, wall(5), "HOLD")
        await asyncio.wait_for(action.land(), timeout=10)
        await first(telemetry.subscribe_armed(), lambda a: not a, wall(60), "landed and disarmed")
        daemon.check_alive()
    finally:
        mavsdk.destroy()


def test_mavsdk4_offboard_velocity_ned(start_sitl):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    asyncio.run(velocity_ned(q, daemon))


def test_mavsdk4_offboard_velocity_body(start_sitl):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    asyncio.run(velocity_body(q, daemon))


def test_mavsdk4_offboard_attitude_and_rates(start_sitl):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    asyncio.run(attitude(q, daemon))
