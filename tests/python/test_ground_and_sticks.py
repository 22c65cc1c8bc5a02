"""A vehicle armed on the ground, and a pilot's sticks, on the wire.

- pymavlink: armed and left for 60 simulated seconds in POSCTL, AUTO.LOITER, AUTO.LAND and AUTO.RTL with
  COM_DISARM_PRFLT 0, the vehicle never leaves the ground (SIM_STATE, the truth), idles (SERVO_OUTPUT_RAW at
  MOT_SPIN_ARM's 1100) and says ON_GROUND; with COM_DISARM_PRFLT back at 10 s it disarms.
- MAVSDK 4's `manual_control` plugin, as MAVSDK-Python's `manual_control.py` uses it: POSCTL with the pitch stick
  flies north, ALTCTL with the throttle centred holds the altitude while the roll stick moves it east.
- pymavlink: STABILIZED refused without sticks, then flown with MANUAL_CONTROL: the throttle up climbs.
"""

import asyncio
import math
import threading
import time

from conftest import command_long, drain, free_udp_port, mavlink, recv, wall
from test_mavsdk import MAVSDK_SPEED, first, native_health, native_system
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.telemetry import FlightMode as FlightMode4

HOME_AMSL_M = 488.0
GROUND_SPEED = 20.0  # 60 simulated seconds in 3 of wall time


def set_param(m, name, value, daemon):
    m.mav.param_set_send(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
    v = recv(m, "PARAM_VALUE", 5, lambda p: p.param_id == name, daemon)
    assert v is not None and v.param_value == value, f"{name}: {v}"


def set_mode(m, main, sub, daemon):
    ack = command_long(m, mavlink.MAV_CMD_DO_SET_MODE, (1, main, sub), daemon=daemon)
    return ack.result if ack is not None else None


def test_armed_on_the_ground_idles_in_every_mode_and_disarms(start_sitl):
    daemon = start_sitl(speed=GROUND_SPEED)
    m = daemon.mavlink()
    m.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 108, 100_000, 0, 0, 0, 0, 0)
    set_param(m, "COM_DISARM_PRFLT", 0.0, daemon)
    for name, (main, sub) in {
        "POSCTL": (3, 0),
        "AUTO.LOITER": (4, 3),
        "AUTO.LAND": (4, 6),
        "AUTO.RTL": (4, 5),
    }.items():
        # AUTO.LAND and AUTO.RTL take a vehicle that is armed: arm in the hold, then switch on the ground.
        arm_in = (main, sub) if name in ("POSCTL", "AUTO.LOITER") else (4, 3)
        assert set_mode(m, *arm_in, daemon) == mavlink.MAV_RESULT_ACCEPTED, name
        ack = command_long(m, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,), daemon=daemon)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"{name}: arm {ack}"
        assert set_mode(m, main, sub, daemon) == mavlink.MAV_RESULT_ACCEPTED, name
        drain(m)
        t0 = None
        highest, servos, landed = -1.0, set(), set()
        end = time.monotonic() + wall(60, speed=GROUND_SPEED)
        while time.monotonic() < end:
            msg = recv(m, ["SIM_STATE", "SERVO_OUTPUT_RAW", "EXTENDED_SYS_STATE", "HEARTBEAT"], 1.0, None, daemon)
            if msg is None:
                continue
            t = msg.get_type()
            if t == "SIM_STATE":
                highest = max(highest, msg.alt - HOME_AMSL_M)
            elif t == "SERVO_OUTPUT_RAW":
                t0 = t0 if t0 is not None else msg.time_usec
                if msg.time_usec - t0 > 2_000_000:  # past the spool-up
                    servos.update((msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw))
                if msg.time_usec - t0 > 60_000_000:
                    break
            elif t == "EXTENDED_SYS_STATE":
                landed.add(msg.landed_state)
            elif t == "HEARTBEAT" and msg.get_srcSystem() == 1:
                assert msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, f"{name}: disarmed with COM_DISARM_PRFLT 0"
        assert t0 is not None and servos, f"{name}: no SERVO_OUTPUT_RAW"
        assert -1.0 < highest < 0.05, f"{name}: the vehicle rose to {highest:.2f} m above home"
        assert servos <= {1100, 1101, 1099}, f"{name}: motors at {sorted(servos)}, idle is 1100"
        assert landed == {mavlink.MAV_LANDED_STATE_ON_GROUND}, f"{name}: landed states {landed}"
        # COM_DISARM_PRFLT back at 10 s: armed for 60 s already, the vehicle disarms.
        set_param(m, "COM_DISARM_PRFLT", 10.0, daemon)
        hb = recv(
            m,
            "HEARTBEAT",
            wall(3, speed=GROUND_SPEED),
            lambda h: h.get_srcSystem() == 1 and not h.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
            daemon,
        )
        assert hb is not None, f"{name}: still armed after COM_DISARM_PRFLT"
        set_param(m, "COM_DISARM_PRFLT", 0.0, daemon)
    daemon.check_alive()


async def sticks_flight(udp_port, daemon):
    mavsdk, system = await native_system(udp_port, daemon)
    telemetry, action, manual = TelemetryAsync(system), ActionAsync(system), ManualControlAsync(system)
    sticks = [0.0, 0.0, 0.5, 0.0]  # x pitch, y roll, z throttle (0.5 centre), r yaw
    stop = asyncio.Event()

    async def send_sticks():
        # Well inside COM_RC_LOSS_T (0.5 s simulated) at MAVSDK_SPEED.
        while not stop.is_set():
            await manual.set_manual_control_input(*sticks)
            await asyncio.sleep(0.02)

    try:
        await native_health(telemetry)
        await asyncio.wait_for(action.arm(), timeout=10)
        await asyncio.wait_for(action.takeoff(), timeout=10)
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode4.HOLD, wall(20), "take-off: HOLD")
        sender = asyncio.create_task(send_sticks())
        await asyncio.sleep(0.3)
        await asyncio.wait_for(manual.start_position_control(), timeout=10)
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode4.POSCTL, wall(3), "POSCTL")
        start = await first(telemetry.subscribe_position_velocity_ned(), lambda pv: True, wall(3), "position")
        sticks[0] = 0.5  # half pitch forward: north, the heading
        moved = await first(
            telemetry.subscribe_position_velocity_ned(),
            lambda pv: pv.position.north_m > start.position.north_m + 5.0,
            wall(6),
            "POSCTL: 5 m north on the pitch stick",
        )
        assert abs(moved.position.east_m - start.position.east_m) < 1.0, moved
        sticks[0] = 0.0
        await first(
            telemetry.subscribe_position_velocity_ned(),
            lambda pv: math.hypot(pv.velocity.north_m_s, pv.velocity.east_m_s) < 0.2,
            wall(10),
            "POSCTL: stopped with the sticks centred",
        )
        await asyncio.wait_for(manual.start_altitude_control(), timeout=10)
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode4.ALTCTL, wall(3), "ALTCTL")
        held = await first(telemetry.subscribe_position_velocity_ned(), lambda pv: True, wall(3), "position")
        sticks[1] = 0.4  # roll right: east
        east = await first(
            telemetry.subscribe_position_velocity_ned(),
            lambda pv: pv.position.east_m > held.position.east_m + 3.0,
            wall(8),
            "ALTCTL: 3 m east on the roll stick",
        )
        assert abs(east.position.down_m - held.position.down_m) < 0.6, (east, held)
        sticks[1] = 0.0
        stop.set()
        await sender
        daemon.check_alive()
    finally:
        stop.set()
        mavsdk.destroy()


def test_mavsdk4_manual_control_flies_posctl_and_altctl(start_sitl):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    asyncio.run(sticks_flight(q, daemon))


def test_stabilized_needs_sticks_and_flies_them(start_sitl):
    daemon = start_sitl()
    m = daemon.mavlink()
    assert set_mode(m, 7, 0, daemon) == mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "STABILIZED without sticks"
    throttle = [0]  # z: the bottom
    stop = threading.Event()

    def pilot():
        while not stop.is_set():
            m.mav.manual_control_send(1, 0, 0, throttle[0], 0, 0)
            time.sleep(0.02)

    sender = threading.Thread(target=pilot, daemon=True)
    sender.start()
    try:
        time.sleep(0.2)
        assert set_mode(m, 7, 0, daemon) == mavlink.MAV_RESULT_ACCEPTED
        ack = command_long(m, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,), daemon=daemon)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
        # The throttle at the bottom: on the ground, at idle, for 3 simulated seconds.
        drain(m)
        p = recv(m, "GLOBAL_POSITION_INT", wall(3), lambda p: p.time_boot_ms > 0, daemon)
        t_end = p.time_boot_ms + 3000
        while p.time_boot_ms < t_end:
            p = recv(m, "GLOBAL_POSITION_INT", wall(1), None, daemon)
            assert abs(p.relative_alt) < 100, f"left the ground at the bottom of the throttle: {p.relative_alt} mm"
        # The throttle past the centre: a climb.
        throttle[0] = 700
        up = recv(m, "GLOBAL_POSITION_INT", wall(6), lambda p: p.relative_alt > 2000, daemon)
        assert up is not None, "STABILIZED never climbed with the throttle up"
        throttle[0] = 500
    finally:
        stop.set()
        sender.join(timeout=2)
    daemon.check_alive()
