"""Go-to, orbit and follow-me on the wire, as PX4 SITL answers them.

- MAVSDK 4 (the native binding): `action.goto_location` (DO_REPOSITION in COMMAND_INT, GLOBAL_INT, with the
  change-mode flag) then `action.do_orbit` (DO_ORBIT in COMMAND_INT) in one flight; `follow_me` (its FLW_TGT_*
  parameters through `set_config`, AUTO.FOLLOW_TARGET through `start`, FOLLOW_TARGET through
  `set_target_location`).
- pymavlink: DO_REPOSITION in COMMAND_INT with a relative altitude, DO_ORBIT and its ORBIT_EXECUTION_STATUS stream
  (rate and content), the HEARTBEAT modes, and a follow target that goes silent.
"""

import asyncio
import math
import time

from conftest import command_long, drain, free_udp_port, mavlink, recv, wall
from test_mavsdk import EARTH_RADIUS_M, HOME_LAT, HOME_LON, MAVSDK_SPEED, first, native_health, native_system
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.follow_me import FollowMeAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.action import OrbitYawBehavior
from mavsdk.plugins.follow_me import Config, FollowMeError, TargetLocation
from mavsdk.plugins.telemetry import FlightMode as FlightMode4


def geo(north_m, east_m):
    """Latitude, longitude (deg) `north_m`, `east_m` from home (flat earth, PX4's default home)."""
    lat = HOME_LAT + math.degrees(north_m / EARTH_RADIUS_M)
    lon = HOME_LON + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT))))
    return lat, lon


def bearing_deg(north, east):
    return math.degrees(math.atan2(east, north)) % 360.0


def angle_error_deg(a, b):
    return abs((a - b + 180.0) % 360.0 - 180.0)


async def airborne(udp_port, daemon):
    """MAVSDK 4 connected, armed and hovering after `action.takeoff` (MIS_TAKEOFF_ALT, 2.5 m), in HOLD."""
    mavsdk, system = await native_system(udp_port, daemon)
    telemetry, action = TelemetryAsync(system), ActionAsync(system)
    await native_health(telemetry)
    await asyncio.wait_for(action.arm(), timeout=10)
    await asyncio.wait_for(action.takeoff(), timeout=10)
    await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode4.HOLD, wall(20), "take-off done: HOLD")
    return mavsdk, system, telemetry, action


async def goto_then_orbit(udp_port, daemon):
    mavsdk, system, telemetry, action = await airborne(udp_port, daemon)
    try:
        home = await first(telemetry.subscribe_home(), lambda h: math.isfinite(h.absolute_altitude_m), wall(5), "home")
        # goto_location: 12 m north, 6 m east, 6 m up, facing east.
        lat, lon = geo(12.0, 6.0)
        await asyncio.wait_for(action.goto_location(lat, lon, home.absolute_altitude_m + 6.0, 90.0), timeout=10)
        pv = await first(
            telemetry.subscribe_position_velocity_ned(),
            lambda pv: math.dist((pv.position.north_m, pv.position.east_m, pv.position.down_m), (12, 6, -6)) < 0.3
            and math.hypot(pv.velocity.north_m_s, pv.velocity.east_m_s) < 0.2,
            wall(25),
            "at the go-to position, at rest",
        )
        print("goto reached", vars(pv.position))
        heading = await first(telemetry.subscribe_heading(), lambda h: True, wall(2), "heading")
        assert angle_error_deg(heading.heading_deg, 90.0) < 5.0, f"heading {heading.heading_deg}"
        mode = await first(telemetry.subscribe_flight_mode(), lambda m: True, wall(2), "flight mode")
        assert mode == FlightMode4.HOLD, f"goto flies in HOLD (AUTO.LOITER), got {mode}"

        # do_orbit: 5 m around a centre 5 m east of here, 2 m/s, facing the centre, at the current altitude.
        centre = (12.0, 11.0)
        clat, clon = geo(*centre)
        await asyncio.wait_for(
            action.do_orbit(5.0, 2.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, clat, clon, float("nan")),
            timeout=10,
        )
        mode = await first(telemetry.subscribe_flight_mode(), lambda m: m != FlightMode4.HOLD, wall(5), "orbit mode")
        assert mode == FlightMode4.POSCTL, f"PX4's ORBIT is POSCTL with sub mode ORBIT: MAVSDK says {mode}"

        def on_circle(pv):
            r = math.hypot(pv.position.north_m - centre[0], pv.position.east_m - centre[1])
            speed = math.hypot(pv.velocity.north_m_s, pv.velocity.east_m_s)
            return abs(r - 5.0) < 0.2 and abs(speed - 2.0) < 0.1

        await first(telemetry.subscribe_position_velocity_ned(), on_circle, wall(30), "on the circle at 2 m/s")
        samples = []

        async def collect():
            async for pv in telemetry.subscribe_position_velocity_ned():
                samples.append(pv)
                if len(samples) >= 250:  # 5 simulated seconds of the onboard link's 50 Hz
                    return

        await asyncio.wait_for(collect(), timeout=wall(10))
        heading = await first(telemetry.subscribe_heading(), lambda h: True, wall(2), "heading")
        last = samples[-1].position
        bearings = [bearing_deg(s.position.north_m - centre[0], s.position.east_m - centre[1]) for s in samples]
        turned = sum(((b1 - b0 + 180.0) % 360.0) - 180.0 for b0, b1 in zip(bearings, bearings[1:]))
        radii = [math.hypot(s.position.north_m - centre[0], s.position.east_m - centre[1]) for s in samples]
        print(f"orbit: radius {min(radii):.2f}-{max(radii):.2f} m, turned {turned:.0f} deg in {len(samples)} samples")
        assert max(abs(r - 5.0) for r in radii) < 0.2
        # 2 m/s on 5 m is 23 deg/s; clockwise from above is the bearing from the centre increasing.
        assert turned > 60.0, f"turned {turned} deg: not clockwise"
        to_centre = bearing_deg(centre[0] - last.north_m, centre[1] - last.east_m)
        assert angle_error_deg(heading.heading_deg, to_centre) < 10.0, f"heading {heading.heading_deg} vs {to_centre}"
        daemon.check_alive()
    finally:
        mavsdk.destroy()


def test_mavsdk4_goto_location_then_do_orbit(start_sitl):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    asyncio.run(goto_then_orbit(q, daemon))
    daemon.check_alive()


async def follow_me(udp_port, daemon):
    mavsdk, system, telemetry, action = await airborne(udp_port, daemon)
    try:
        follow = FollowMeAsync(system)
        config = Config(
            follow_height_m=8.0,
            follow_distance_m=5.0,
            responsiveness=0.1,
            altitude_mode=Config.FollowAltitudeMode.CONSTANT,
            max_tangential_vel_m_s=5.0,
            follow_angle_deg=180.0,
        )
        await asyncio.wait_for(follow.set_config(config), timeout=20)
        await asyncio.wait_for(follow.start(), timeout=10)
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode4.FOLLOW_ME, wall(5), "FOLLOW_ME")

        # A target 10 m north of home walking north at 1.5 m/s (of simulated time, at the daemon's nominal speed),
        # told to MAVSDK ten times a wall second, positions only: the estimator takes the velocity from them, so a
        # daemon slowed by a loaded machine sees a faster target, not an inconsistent one.
        speed, start, t0 = 1.5, 10.0, time.monotonic()

        def north_now():
            return start + speed * MAVSDK_SPEED * (time.monotonic() - t0)

        refused = []

        async def walk():
            # MAVSDK refuses a target (FollowMeError) until its FollowMe plugin has itself seen the vehicle in
            # FOLLOW_TARGET, which may come a moment after the telemetry plugin saw it: a client tries again at the
            # next fix rather than stop walking (an uncaught error would end this task silently).
            while True:
                lat, lon = geo(north_now(), 0.0)
                try:
                    await follow.set_target_location(TargetLocation(lat, lon, 488.0, math.nan, math.nan, math.nan))
                except FollowMeError as e:
                    refused.append(str(e))
                await asyncio.sleep(0.1)

        run = [0]

        def behind(pv):
            # FLW_TGT_DST (5 m) behind (south of) a target going north, FLW_TGT_HT (8 m) above home, moving with it,
            # for 2 simulated seconds (100 samples of the onboard link's 50 Hz) in a row.
            p = pv.position
            ok = (
                abs(p.east_m) < 0.5
                and abs(-p.down_m - 8.0) < 0.3
                and abs((north_now() - p.north_m) - 5.0) < 1.0
                and pv.velocity.north_m_s > 0.5 * speed
            )
            run[0] = run[0] + 1 if ok else 0
            return run[0] >= 100

        walker = asyncio.create_task(walk())
        try:
            pv = await first(telemetry.subscribe_position_velocity_ned(), behind, wall(40), "following 5 m behind")
        except AssertionError as e:
            raise AssertionError(f"{e}; MAVSDK refused {len(refused)} targets (the last: {refused[-1:]})") from None
        finally:
            walker.cancel()
        p = pv.position
        print(f"follow: vehicle {p.north_m:.1f} N {p.east_m:.1f} E {-p.down_m:.1f} up; target {north_now():.1f} N")
        await asyncio.wait_for(follow.stop(), timeout=10)
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode4.HOLD, wall(5), "HOLD after stop")
        daemon.check_alive()
    finally:
        mavsdk.destroy()


def test_mavsdk4_follow_me(start_sitl):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q], speed=MAVSDK_SPEED)
    asyncio.run(follow_me(q, daemon))
    daemon.check_alive()


# -- pymavlink ------------------------------------------------------------------------------------------------------


def command_int(m, command, frame, params, x, y, z, daemon, timeout=5.0):
    """COMMAND_INT and its COMMAND_ACK."""
    drain(m)
    m.mav.command_int_send(m.target_system, m.target_component, frame, command, 0, 0, *params, x, y, z)
    return recv(m, "COMMAND_ACK", timeout, lambda a: a.command == command, daemon)


def e7(north_m, east_m):
    lat, lon = geo(north_m, east_m)
    return round(lat * 1e7), round(lon * 1e7)


def near(m, ned, tol, timeout, daemon):
    return recv(
        m,
        "LOCAL_POSITION_NED",
        timeout,
        lambda p: math.dist((p.x, p.y, p.z), ned) < tol and math.hypot(p.vx, p.vy) < 0.2,
        daemon,
    )


def test_pymavlink_reposition_orbit_status_and_a_silent_follow_target(sitl):
    m = sitl.mavlink()
    ack = command_long(m, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1], daemon=sitl)
    assert ack and ack.result == mavlink.MAV_RESULT_ACCEPTED
    ack = command_long(m, mavlink.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, math.nan, math.nan, math.nan, 0], daemon=sitl)
    assert ack and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert near(m, (0, 0, -2.5), 0.2, wall(15), sitl), "no take-off"

    # DO_REPOSITION, COMMAND_INT, relative altitude: 8 m north, 4 m above home.
    x, y = e7(8.0, 0.0)
    frame = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    ack = command_int(m, mavlink.MAV_CMD_DO_REPOSITION, frame, [-1, 1, 0, math.nan], x, y, 4.0, sitl)
    assert ack and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert near(m, (8, 0, -4), 0.2, wall(20), sitl), "never reached the reposition"
    hb = recv(m, "HEARTBEAT", wall(2), daemon=sitl)
    assert m.flightmode == "LOITER", m.flightmode
    ack = command_int(m, mavlink.MAV_CMD_DO_REPOSITION, frame, [-1, 0, 0, math.nan], x, y, 4.0, sitl)
    assert ack and ack.result == mavlink.MAV_RESULT_UNSUPPORTED, "no change-mode flag"

    # DO_ORBIT, 3 m around a point 3 m north, at 1.5 m/s, the altitude AMSL: ORBIT_EXECUTION_STATUS at 2 Hz.
    cx, cy = e7(11.0, 0.0)
    ack = command_int(m, mavlink.MAV_CMD_DO_ORBIT, mavlink.MAV_FRAME_GLOBAL, [3, 1.5, 0, 0], cx, cy, 492.0, sitl)
    assert ack and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    hb = recv(m, "HEARTBEAT", wall(2), daemon=sitl)
    assert (hb.custom_mode >> 16) & 0xFF == 3 and hb.custom_mode >> 24 == 1, f"custom_mode {hb.custom_mode:#x}"
    assert m.flightmode == "POSCTL", "pymavlink names PX4's ORBIT POSCTL"
    statuses = []
    deadline = time.monotonic() + wall(4)
    while len(statuses) < 9 and time.monotonic() < deadline:
        s = recv(m, "ORBIT_EXECUTION_STATUS", 1.0, daemon=sitl)
        if s is not None:
            statuses.append(s)
    assert len(statuses) == 9, f"{len(statuses)} ORBIT_EXECUTION_STATUS"
    gaps = [(b.time_usec - a.time_usec) / 1e6 for a, b in zip(statuses, statuses[1:])]
    print("ORBIT_EXECUTION_STATUS gaps (s, simulated):", gaps)
    assert all(abs(g - 0.5) < 0.01 for g in gaps), gaps
    s = statuses[-1]
    assert (s.radius, s.x, s.y, s.frame) == (3.0, cx, cy, mavlink.MAV_FRAME_GLOBAL)
    assert abs(s.z - 492.0) < 1e-3

    # AUTO.FOLLOW_TARGET: a target 10 m ahead heard of three times, then silent: lost after 3 s, held.
    ack = command_long(m, mavlink.MAV_CMD_DO_SET_MODE, [1 | 4 | 8 | 16, 4, 8], daemon=sitl)
    assert ack and ack.result == mavlink.MAV_RESULT_ACCEPTED
    tx, ty = e7(20.0, 0.0)
    nan3 = [math.nan] * 3
    for _ in range(3):
        m.mav.follow_target_send(0, 1, tx, ty, 488.0, [0, 0, 0], nan3, [1] + nan3, nan3, nan3, 0)
        time.sleep(0.25 / sitl.speed)
    hb = recv(m, "HEARTBEAT", wall(2), daemon=sitl)
    assert m.flightmode == "FOLLOWME", m.flightmode
    lost = recv(m, "STATUSTEXT", wall(5), lambda t: t.text.startswith("Follow target lost"), sitl)
    assert lost is not None, "no STATUSTEXT for the lost target"
    # It keeps its place beside the last target, FLW_TGT_DST (8 m) behind it and FLW_TGT_HT (8 m) up, and holds.
    a = near(m, (12, 0, -8), 1.0, wall(20), sitl)
    assert a is not None, "never settled beside the lost target"
    time.sleep(2.0 / sitl.speed)
    drain(m)
    b = recv(m, "LOCAL_POSITION_NED", wall(2), daemon=sitl)
    print("held from", (a.x, a.y, a.z), "to", (b.x, b.y, b.z))
    assert math.dist((a.x, a.y, a.z), (b.x, b.y, b.z)) < 0.3, "drifting after the target was lost"
