"""`supertwist sitl --vehicles N`: a swarm in one process, stepped in lockstep.

- The shared layout (`--layout shared --mavlink udpin:…`): 20 vehicles behind one link, one pymavlink connection
  for the whole fleet. Every system id 1..20 is heard; each vehicle is armed, taken off, sent to its own point with
  DO_REPOSITION and landed by commands addressed to its system id alone; each one's GLOBAL_POSITION_INT (from its
  own system id) reaches its own point, and COMMAND_ACKs come back from the vehicle addressed only.
- The PX4 layout (the default): 4 vehicles at `--instance 150`, vehicle i's API link sending to 14540 + 150 + i as
  PX4's multi-instance SITL does; one MAVSDK 4 (native) connection per vehicle, all four flown at once: each
  connection sees its own system id and uid, its own home on the grid (3 m apart), takes off and lands.
- Missions: 6 vehicles flying a short mission with `--auto-start --exit-on-land`, at `--speed max` and at
  `--speed 8`: every vehicle's flight.csv is byte-identical between the two runs; the swarm's metrics.json says
  every mission completed without a collision, and its minimum separation is the one in the vehicles' records.
  A mission whose NAV_LAND says "here" (latitude and longitude 0) is flown by a swarm as by one vehicle.

Vehicles stand on a square grid 3 m apart: vehicle k at row k // c (north), column k % c (east), c = ceil(sqrt(N)),
vehicle 0 at the default home (PX4 SITL's).
"""

import asyncio
import collections
import csv
import json
import math
import re
import socket
import subprocess
import time

import pytest
from conftest import SPEED, daemon_binary, free_udp_port, mavlink, wall
from test_mavsdk import EARTH_RADIUS_M, HOME_LAT, HOME_LON, MAVSDK_SPEED, first, native_health, native_land_and_disarm
from test_missions import small_plan

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.telemetry import FlightMode as FlightMode4

HOME_AMSL = 488.0
SPACING_M = 3.0


def grid(k, n):
    """(north, east) m of vehicle k of n from vehicle 0, as the daemon places them."""
    c = math.ceil(math.sqrt(n))
    return (k // c) * SPACING_M, (k % c) * SPACING_M


def local(lat, lon):
    """(north, east) m of `lat`, `lon` (deg) from the default home (flat earth)."""
    return (
        math.radians(lat - HOME_LAT) * EARTH_RADIUS_M,
        math.radians(lon - HOME_LON) * EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT)),
    )


def geo_e7(north_m, east_m):
    lat = HOME_LAT + math.degrees(north_m / EARTH_RADIUS_M)
    lon = HOME_LON + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT))))
    return round(lat * 1e7), round(lon * 1e7)


def custom_mode(hb):
    """(main, sub) of PX4's custom_mode."""
    return (hb.custom_mode >> 16) & 0xFF, hb.custom_mode >> 24


AUTO, LOITER = 4, 3


# -- the shared layout: 20 vehicles, one pymavlink connection -------------------------------------------------------

SHARED_N = 20

ESC_STATUS = 291  # not in pymavlink 2.4.50's dialect: it hands one over as UNKNOWN_291 from system 0 (test_wire.py)

# The 50 Hz streams of a `--mavlink` link, turned off on every vehicle once it is heard, and GLOBAL_POSITION_INT
# slowed to 10 Hz: 20 vehicles send ~8 300 messages per simulated second on the shared link (~33 000/s at --speed
# 4), more than one Python reader parses, and a COMMAND_ACK would wait behind seconds of queued telemetry.
QUIET_STREAMS = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE: -1,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: -1,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: -1,
    mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: -1,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: -1,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: -1,
    ESC_STATUS: -1,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 100_000,
}


class Fleet:
    """What one pymavlink connection hears from a whole fleet, kept per system id; commands addressed to one
    vehicle, resent until its COMMAND_ACK comes. Sends a GCS HEARTBEAT every wall second (the daemon forgets a peer
    silent for 10 s)."""

    def __init__(self, m, daemon, ids):
        self.m, self.daemon, self.ids = m, daemon, set(ids)
        self.heartbeat = {}  # system id -> (monotonic time received, HEARTBEAT)
        self.position = {}  # system id -> GLOBAL_POSITION_INT
        self.home = {}  # system id -> HOME_POSITION
        self.acks = []  # (monotonic time, COMMAND_ACK), every one from a fleet's system id
        self.sent = collections.defaultdict(int)  # (system id, command) -> times sent
        self.unasked = []  # COMMAND_ACKs from a system not sent that command (yet)
        self.strangers = collections.Counter()  # (system id, component, type) of messages from outside the fleet
        self.components = collections.Counter()  # (system id, component) of the fleet's messages
        self.kinds = collections.Counter()  # message types heard (cleared once the streams are quiet)
        self.messages = 0
        self._next_beat = 0.0

    def beat(self):
        now = time.monotonic()
        if now >= self._next_beat:
            self.m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._next_beat = now + 1.0

    def pump(self, timeout=0.1):
        """Take in the next message (waiting up to `timeout` wall seconds for one)."""
        self.beat()
        self.daemon.check_alive()
        msg = self.m.recv_match(blocking=True, timeout=timeout)
        if msg is None or msg.get_type() == "BAD_DATA":
            return
        self.messages += 1
        src, comp, kind = msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type()
        if kind.startswith("UNKNOWN_"):  # pymavlink could not decode it (ESC_STATUS); its source reads as 0
            self.kinds[kind] += 1
            return
        if src not in self.ids:
            self.strangers[(src, comp, kind)] += 1
            return
        self.components[(src, comp)] += 1
        self.kinds[kind] += 1
        if kind == "HEARTBEAT":
            self.heartbeat[src] = (time.monotonic(), msg)
        elif kind == "GLOBAL_POSITION_INT":
            self.position[src] = msg
        elif kind == "HOME_POSITION":
            self.home[src] = msg
        elif kind == "COMMAND_ACK":
            self.acks.append((time.monotonic(), msg))
            if not self.sent[(src, msg.command)]:
                self.unasked.append(msg)

    def until(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}\n{self.summary()}")
            self.pump()

    def summary(self):
        lines = [f"{self.messages} messages; strangers {dict(self.strangers)}"]
        for k in sorted(self.ids):
            hb = self.heartbeat.get(k)
            p = self.position.get(k)
            where = "-" if p is None else f"{local(p.lat / 1e7, p.lon / 1e7)} rel {p.relative_alt / 1e3:.2f} m"
            state = "-" if hb is None else f"base_mode {hb[1].base_mode:#x} mode {custom_mode(hb[1])}"
            lines.append(f"  {k}: {state}; at {where}")
        return "\n".join(lines)

    def armed(self, k):
        return bool(self.heartbeat[k][1].base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    def fresh_heartbeats(self, since, timeout, what):
        """Wait until every vehicle's last HEARTBEAT was received after `since` (monotonic)."""
        self.until(lambda: all(k in self.heartbeat and self.heartbeat[k][0] > since for k in self.ids), timeout, what)

    def command(self, k, command, params=(), timeout=5.0, frame=None):
        """COMMAND_LONG (or COMMAND_INT in `frame`, params then x, y, z) to system `k` component 1, resent every
        wall second; returns the first COMMAND_ACK for `command` from `k` after the first send."""
        start = len(self.acks)
        deadline = time.monotonic() + timeout
        next_send = 0.0
        while True:
            now = time.monotonic()
            for _, a in self.acks[start:]:
                if a.get_srcSystem() == k and a.command == command:
                    return a
            if now > deadline:
                raise AssertionError(f"no COMMAND_ACK for command {command} from system {k} in {timeout:.0f} s")
            if now >= next_send:
                p = list(params) + [0.0] * (7 - len(params))
                if frame is None:
                    self.m.mav.command_long_send(k, 1, command, 0, *p)
                else:
                    self.m.mav.command_int_send(k, 1, frame, command, 0, 0, *p[:4], int(p[4]), int(p[5]), p[6])
                self.sent[(k, command)] += 1
                next_send = now + 1.0
            self.pump(0.05)

    def accepted(self, k, command, params=(), frame=None, timeout=5.0):
        ack = self.command(k, command, params, timeout, frame)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"system {k}: command {command} answered {ack}"
        return ack


def to_point(p, target):
    """Horizontal distance (m) and height error (m) of GLOBAL_POSITION_INT `p` from `target` = (north, east, up)."""
    n, e = local(p.lat / 1e7, p.lon / 1e7)
    return math.hypot(n - target[0], e - target[1]), abs(p.relative_alt / 1e3 - target[2])


def test_twenty_vehicles_on_one_shared_link_each_flown_by_its_system_id(start_sitl):
    ids = range(1, SHARED_N + 1)
    daemon = start_sitl(extra_args=["--vehicles", str(SHARED_N), "--layout", "shared"], speed=SPEED)
    m = daemon.mavlink()
    fleet = Fleet(m, daemon, ids)

    # every system id 1..20, each a PX4 quadrotor, component 1; nothing else
    fleet.until(lambda: set(fleet.heartbeat) == fleet.ids, wall(3, slack=10), "HEARTBEATs from system ids 1..20")
    for k in ids:
        hb = fleet.heartbeat[k][1]
        assert (hb.type, hb.autopilot) == (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4), (k, hb)
        assert not fleet.armed(k), f"vehicle {k} starts armed"

    # quieten every vehicle's fast streams, one vehicle at a time: the ACKs say it was that vehicle that answered
    for k in ids:
        for msg_id, interval in QUIET_STREAMS.items():
            fleet.accepted(k, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval), timeout=10.0)
    # what was already queued drains; then the fast streams are silent (on every vehicle), the rest still comes
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        fleet.pump()
    fleet.kinds.clear()
    quiet_from = time.monotonic()

    # a command for one vehicle is answered by that vehicle alone
    n_acks = len(fleet.acks)
    ack = fleet.command(7, 31999)
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED, ack
    end = time.monotonic() + 1.5
    while time.monotonic() < end:
        fleet.pump()
    answered = {a.get_srcSystem() for _, a in fleet.acks[n_acks:] if a.command == 31999}
    assert answered == {7}, f"command 31999 sent to system 7 was answered by systems {sorted(answered)}"

    # each vehicle's home on the grid: its own place, 3 m from its neighbours
    fleet.until(lambda: set(fleet.home) == fleet.ids and set(fleet.position) == fleet.ids, wall(3), "HOME_POSITIONs")
    homes = {}
    for k in ids:
        h = fleet.home[k]
        homes[k] = local(h.latitude / 1e7, h.longitude / 1e7)
        want = grid(k - 1, SHARED_N)
        assert math.dist(homes[k], want) < 0.5, f"vehicle {k}: home at {homes[k]} m, the grid puts it at {want}"

    # arm and take off the first half: the second half stays disarmed on the ground
    half = SHARED_N // 2
    for k in range(1, half + 1):
        fleet.accepted(k, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        fleet.accepted(k, mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, HOME_AMSL + 3.0))
    fleet.fresh_heartbeats(time.monotonic(), wall(2), "a HEARTBEAT from every vehicle after the first half armed")
    armed = {k for k in ids if fleet.armed(k)}
    assert armed == set(range(1, half + 1)), f"armed after arming vehicles 1..{half}: {sorted(armed)}"
    for k in range(half + 1, SHARED_N + 1):
        fleet.accepted(k, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        fleet.accepted(k, mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, HOME_AMSL + 3.0))

    def hovering(k, up):
        hb, p = fleet.heartbeat[k][1], fleet.position.get(k)
        return custom_mode(hb) == (AUTO, LOITER) and p is not None and abs(p.relative_alt / 1e3 - up) < 0.3

    fleet.until(lambda: all(hovering(k, 3.0) for k in ids), wall(15), "every vehicle hovering 3 m up in HOLD")

    # each to its own point: 1.5 m north, 1 m east of its home, at its own height (3.0, 3.5, 4.0 or 4.5 m)
    targets = {}
    for k in ids:
        n, e = homes[k]
        targets[k] = (n + 1.5, e + 1.0, 3.0 + 0.5 * ((k - 1) % 4))
        x, y = geo_e7(*targets[k][:2])
        params = (-1, 1, 0, math.nan, x, y, targets[k][2])
        fleet.accepted(k, mavlink.MAV_CMD_DO_REPOSITION, params, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)

    def there(k):
        p = fleet.position.get(k)
        if p is None:
            return False
        dh, dv = to_point(p, targets[k])
        return dh < 0.3 and dv < 0.3 and math.hypot(p.vx, p.vy) < 20  # cm/s

    fleet.until(lambda: all(there(k) for k in ids), wall(20), "every vehicle at its own point")
    # each system id's position is its own vehicle's: nearest its own point, well away from every other one
    for k in ids:
        p = fleet.position[k]
        for j in ids:
            if j != k:
                dh, _ = to_point(p, targets[j])
                assert dh > 2.0, f"vehicle {k} at {local(p.lat / 1e7, p.lon / 1e7)} is {dh:.2f} m from {j}'s point"
    print("at their points:\n" + fleet.summary())

    # land every vehicle; each disarms on the ground
    for k in ids:
        fleet.accepted(k, mavlink.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, math.nan, math.nan, math.nan))
    landed_from = time.monotonic()
    fleet.until(
        lambda: all(fleet.heartbeat[k][0] > landed_from and not fleet.armed(k) for k in ids),
        wall(25),
        "every vehicle landed and disarmed",
    )
    for k in ids:
        p = fleet.position[k]
        assert p.relative_alt / 1e3 < 0.3, f"vehicle {k} disarmed {p.relative_alt / 1e3:.2f} m up"
        dh, _ = to_point(p, targets[k])
        assert dh < 0.5, f"vehicle {k} landed {dh:.2f} m from below its point"

    # every COMMAND_ACK came from a vehicle that had been sent that command
    assert not fleet.unasked, f"COMMAND_ACKs from systems not sent the command: {fleet.unasked}"
    assert not fleet.strangers, f"messages from outside system ids 1..20: {dict(fleet.strangers)}"
    assert {c for _, c in fleet.components} == {1}, f"components heard: {sorted(set(fleet.components))}"
    # the streams turned off stayed off on every vehicle, the others kept coming
    quiet_s = time.monotonic() - quiet_from
    print(f"{fleet.messages} messages in all; in the {quiet_s:.1f} s since the streams were quietened:")
    print(dict(fleet.kinds))
    silenced = {
        mavlink.mavlink_map[i].msgname if i in mavlink.mavlink_map else f"UNKNOWN_{i}"
        for i, interval in QUIET_STREAMS.items()
        if interval == -1
    }
    assert not silenced & set(fleet.kinds), f"turned off, still streamed: {sorted(silenced & set(fleet.kinds))}"
    assert fleet.kinds["GLOBAL_POSITION_INT"] > 0 and fleet.kinds["SYS_STATUS"] > 0, dict(fleet.kinds)
    daemon.check_alive()


# -- the PX4 layout: 4 vehicles, one MAVSDK connection each ---------------------------------------------------------

PX4_N = 4
INSTANCE = 150  # far above PX4's usual instances: ports 14690-14693, 14730-14733, 18720-18723


def px4_ports(i):
    """(GCS link's port, API link's port, the port its API link sends to) of vehicle i."""
    return 18570 + INSTANCE + i, 14580 + INSTANCE + i, 14540 + INSTANCE + i


def udp_free(port):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def assert_udp_free(ports):
    taken = [p for p in ports if not udp_free(p)]
    if taken:
        pytest.fail(f"UDP ports {taken} (--instance {INSTANCE}'s fixed ports) are taken", pytrace=False)


async def fly_px4_vehicle(i, daemon):
    """Vehicle i of the px4 layout through its own MAVSDK: identity, home, take-off, position, landing."""
    _, _, api_port = px4_ports(i)
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mavsdk.add_any_connection(f"udpin://0.0.0.0:{api_port}")
        system = await mavsdk.first_autopilot(timeout_s=wall(10, slack=20))
        assert system is not None, f"MAVSDK on {api_port} found no autopilot"
        daemon.check_alive()
        sysid = await system.get_system_id()
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        identification = await asyncio.wait_for(InfoAsync(system).get_identification(), timeout=wall(5, slack=10))
        await native_health(telemetry)
        home = await first(telemetry.subscribe_home(), lambda h: math.isfinite(h.latitude_deg), wall(5), "home")

        await asyncio.wait_for(action.arm(), timeout=10)
        await asyncio.wait_for(action.takeoff(), timeout=10)
        await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode4.HOLD, wall(20), "take-off: HOLD")
        up = await first(
            telemetry.subscribe_position(), lambda p: abs(p.relative_altitude_m - 2.5) < 0.3, wall(10), "2.5 m up"
        )
        await asyncio.wait_for(action.land(), timeout=10)
        await native_land_and_disarm(telemetry)
        systems = await mavsdk.get_systems()
        return {
            "sysid": sysid,
            "systems": len(systems),
            "uid": (identification.hardware_uid, identification.legacy_uid),
            "home": local(home.latitude_deg, home.longitude_deg),
            "up": (*local(up.latitude_deg, up.longitude_deg), up.relative_altitude_m),
        }
    finally:
        mavsdk.destroy()


async def fly_px4_swarm(daemon):
    return await asyncio.gather(*(fly_px4_vehicle(i, daemon) for i in range(PX4_N)))


@pytest.mark.xdist_group("px4-ports")
def test_four_vehicles_in_the_px4_layout_one_mavsdk_each(start_sitl):
    assert_udp_free([p for i in range(PX4_N) for p in px4_ports(i)])
    daemon = start_sitl(
        extra_args=["--vehicles", str(PX4_N), "--instance", str(INSTANCE)], speed=MAVSDK_SPEED, udpin=False
    )
    # each vehicle's two links bind their PX4 ports: GCS 18570 + 150 + i, API 14580 + 150 + i
    deadline = time.monotonic() + wall(2, slack=10)
    while True:
        daemon.check_alive()
        free = [p for i in range(PX4_N) for p in px4_ports(i)[:2] if udp_free(p)]
        if not free:
            break
        assert time.monotonic() < deadline, f"ports not bound by the daemon: {free}"
        time.sleep(0.1)
    flown = asyncio.run(fly_px4_swarm(daemon))
    for i, f in enumerate(flown):
        print(f"vehicle {i}:", f)
    for i, f in enumerate(flown):
        assert f["sysid"] == INSTANCE + 1 + i, f"the connection on {px4_ports(i)[2]} talks to system {f['sysid']}"
        assert f["systems"] == 1, f"the connection on {px4_ports(i)[2]} sees {f['systems']} systems"
        want = grid(i, PX4_N)  # c = 2: vehicle 1 is 3 m east of vehicle 0, 2 is 3 m north, 3 is north-east
        assert math.dist(f["home"], want) < 0.5, f"vehicle {i}: home at {f['home']}, the grid puts it at {want}"
        assert math.dist(f["up"][:2], f["home"]) < 0.5, f"vehicle {i} took off from {f['up']}, home {f['home']}"
    uids = [f["uid"] for f in flown]
    assert len(set(uids)) == PX4_N and all(u != ("", 0) for u in uids), f"uids not one per vehicle: {uids}"
    daemon.check_alive()


# -- missions: each vehicle flies the plan from its own home; the same flights at --speed max and --speed 8 -------

DET_N = 6


def plan_landing_at(path, land_at):
    """test_missions.small_plan: take off to 3 m, waypoints 6 m north then 6 m north-east of home, land at the last
    waypoint (land_at="waypoint") or where the vehicle is (land_at="here")."""
    return small_plan(path, land_at)


def run_swarm_mission(tmp, plan, speed, n):
    """`sitl --vehicles n` flying `plan` with --auto-start --exit-on-land at `speed`, to its exit: (log dir, the
    completed process). Its one link is a udpin nobody talks to, so that no fixed port is bound."""
    log_dir = tmp / f"{plan.stem}-speed-{speed}"
    argv = [str(daemon_binary()), "sitl", "--vehicles", str(n), "--layout", "shared"]
    argv += ["--mavlink", f"udpin:127.0.0.1:{free_udp_port()}", "--mission", str(plan), "--auto-start"]
    argv += ["--exit-on-land", "--speed", speed, "--log-dir", str(log_dir)]
    p = subprocess.run(argv, cwd=tmp, capture_output=True, text=True, timeout=wall(40, slack=30, speed=8))
    assert p.returncode == 0, f"$ {' '.join(argv)}\nstatus {p.returncode}\n{p.stdout}\n{p.stderr[-5000:]}"
    return log_dir, p


def check_swarm_records(log_dir, p, n):
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("swarm:")]
    assert line and re.match(rf"swarm: {n} vehicles, .* 0 collisions", line[-1]), p.stdout
    metrics = json.loads((log_dir / "metrics.json").read_text())
    print({k: v for k, v in metrics.items() if not isinstance(v, (list, dict))})
    assert metrics["vehicles"] == n
    assert metrics["missions"] == n and metrics["completed"] == n and metrics["incomplete"] == [], metrics
    assert metrics["collided"] == [] and metrics["collisions"] == 0, metrics
    for k in range(1, n + 1):
        v = log_dir / f"vehicle-{k:03d}"
        for name in ("flight.csv", "flight.ulg", "mavlink.tlog", "metrics.json"):
            assert (v / name).is_file(), f"no {v / name}"
    # The vehicles fly the same path from homes 3 m apart, but not in step (each one's sensor noise makes its
    # take-off end at its own moment), so two neighbours come closer than 3 m. The separation the daemon reports
    # is the one in their records: each flight.csv in its vehicle's frame (x north, y west), moved to its home.
    seen, pair = closest_approach(log_dir, n)
    print(f"closest approach in the records: {seen:.3f} m, vehicles {pair}")
    assert metrics["min_separation_m"] == pytest.approx(seen, abs=0.05), (metrics, seen, pair)
    assert tuple(sorted(metrics["min_separation_pair"])) == pair, (metrics, seen, pair)
    return metrics


def closest_approach(log_dir, n, above_m=0.3):
    """Smallest distance (m) of two vehicles' centres, both more than `above_m` up, over their flight.csv rows,
    and the pair (1-based)."""
    tracks = []
    for k in range(n):
        with open(log_dir / f"vehicle-{k + 1:03d}" / "flight.csv", newline="") as f:
            rows = csv.reader(f)
            head = next(rows)
            ix, iy, iz = head.index("x_m"), head.index("y_m"), head.index("z_m")
            north, east = grid(k, n)
            tracks.append([(north + float(r[ix]), -east + float(r[iy]), float(r[iz])) for r in rows])
    best = (math.inf, None)
    for t in range(min(len(tr) for tr in tracks)):
        up = [(k, tr[t]) for k, tr in enumerate(tracks) if tr[t][2] > above_m]
        for a in range(len(up)):
            for b in range(a + 1, len(up)):
                d = math.dist(up[a][1], up[b][1])
                if d < best[0]:
                    best = (d, (up[a][0] + 1, up[b][0] + 1))
    return best


def test_a_swarm_flies_the_same_at_max_speed_and_at_speed_8(tmp_path):
    plan = plan_landing_at(tmp_path / "land-at-waypoint.plan", "waypoint")
    runs = {speed: run_swarm_mission(tmp_path, plan, speed, DET_N) for speed in ("max", "8")}
    for speed, (log_dir, p) in runs.items():
        print(f"--speed {speed}:", end=" ")
        check_swarm_records(log_dir, p, DET_N)
    a, b = runs["max"][0], runs["8"][0]
    for k in range(1, DET_N + 1):
        x = (a / f"vehicle-{k:03d}" / "flight.csv").read_bytes()
        y = (b / f"vehicle-{k:03d}" / "flight.csv").read_bytes()
        assert len(x.splitlines()) > 1000, f"vehicle {k}: a short flight.csv"
        assert x == y, f"vehicle {k}: flight.csv differs between --speed max and --speed 8"


def test_a_swarm_flies_a_mission_that_lands_where_it_is(tmp_path):
    # NAV_LAND at latitude and longitude 0 is "land here"; one vehicle flies this plan (test_missions.py), and a
    # swarm, each vehicle from its own home, should too.
    plan = plan_landing_at(tmp_path / "land-here.plan", "here")
    log_dir, p = run_swarm_mission(tmp_path, plan, "max", 2)
    check_swarm_records(log_dir, p, 2)
