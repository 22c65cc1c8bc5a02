#!/usr/bin/env python3
"""Upload a mission file and fly it in AUTO.MISSION with pymavlink, the way a PX4 SITL user would.

    python3 scripts/fly_mission.py mission/survey.plan                 # PX4's API link: listens on 127.0.0.1:14540
    python3 scripts/fly_mission.py tour.waypoints --connect udpout:127.0.0.1:14580 --json summary.json

Needs only pymavlink (`pip install pymavlink`). It works the same against `supertwist sitl` and PX4 SITL.

Files: a QGroundControl `.plan` (JSON: `mission.items` of SimpleItem, and ComplexItem surveys and corridor scans
whose `TransectStyleComplexItem.Items` hold simple items) or a `QGC WPL 110` list (`.waypoints`, `.txt`), read with
pymavlink's mavwp.MAVWPLoader. Every item of a WPL file is uploaded, line 0 included, as MAVProxy's `wp load` does;
--drop-home leaves out line 0 when it is a Mission Planner home row (see load_waypoints).

What it does: connects and waits for the autopilot's HEARTBEAT; uploads the mission with the mission protocol
(MISSION_COUNT, then a MISSION_ITEM_INT for every MISSION_REQUEST_INT or MISSION_REQUEST, until MISSION_ACK);
arms; starts the mission with MAV_CMD_MISSION_START (falling back to the AUTO.MISSION mode if the command is not
supported); prints each item as it becomes current (MISSION_CURRENT) and as it is reached (MISSION_ITEM_REACHED),
stamped with simulated time from time_boot_ms; if the mission ends in the air without NAV_LAND or
NAV_RETURN_TO_LAUNCH, asks for --end (return to launch by default); waits for EXTENDED_SYS_STATE to say ON_GROUND
and for the heartbeat's armed bit to clear; prints a summary: items reached of the total, mission time, and the
largest distance between the vehicle and the planned path (the straight legs between the items with a position).

Every wait has a timeout; none sleeps. --timeout bounds the flight in wall seconds; by default it comes from the
mission's length, the cruise speed and the simulation speed measured from time_boot_ms (--speed-hint overrides
the measurement, e.g. for a simulator that is about to change speed).

Exit status: 0 when every item was reached in order and the vehicle landed and disarmed; 1 when the flight failed
(no autopilot, upload refused, arm refused, start refused, an item skipped, the mission interrupted, disarmed in
the air, timeout), with the reason on stderr; 2 when the mission file cannot be read.
"""

import argparse
import collections
import json
import math
import os
import socket
import sys
import time

# MAVLink 2 for what we send (the autopilot accepts 1 and 2; PX4 speaks 2).
os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil, mavwp  # noqa: E402

mavlink = mavutil.mavlink

DEFAULT_URL = "udpin:127.0.0.1:14540"

EARTH_RADIUS_M = 6378137.0

# Frames whose x/y are latitude/longitude (MISSION_ITEM_INT carries them as degE7, PX4 also in GLOBAL and
# GLOBAL_RELATIVE_ALT), and those whose altitude is above home.
GLOBAL_FRAMES = {0, 3, 5, 6, 10, 11}
RELATIVE_ALT_FRAMES = {3, 6}
LOCAL_FRAMES = {1, 4, 7, 8, 9, 20, 21}

CMD_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
CMD_LOITER_TIME = mavlink.MAV_CMD_NAV_LOITER_TIME
CMD_RTL = mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH
CMD_LAND = mavlink.MAV_CMD_NAV_LAND
CMD_TAKEOFF = mavlink.MAV_CMD_NAV_TAKEOFF
CMD_CHANGE_SPEED = mavlink.MAV_CMD_DO_CHANGE_SPEED

# Mission protocol timing (the mavlink dev guide's recommendations): wait this long for the next message of a
# transfer, and send the last message again at most this many times.
TRANSFER_TIMEOUT_S = 1.5
TRANSFER_RETRIES = 5

# For the default flight timeout: PX4's defaults where the mission does not say (m/s, m).
CRUISE_DEFAULT_M_S = 5.0
CLIMB_M_S = 1.0
LAND_M_S = 0.7
RTL_RETURN_ALT_M = 10.0
TAKEOFF_ALT_M = 2.5


class MissionFileError(ValueError):
    """The mission file cannot be read."""


class FlightError(RuntimeError):
    """A step of the flight failed; the message says which and why."""


# -- mission files ----------------------------------------------------------------------------------


class Item:
    """One mission item as a file states it: x and y in degrees in the global frames, params NaN where unused."""

    __slots__ = ("command", "frame", "params", "x", "y", "z", "autocontinue", "current")

    def __init__(self, command, frame, params, x, y, z, autocontinue=True, current=0):
        self.command = int(command)
        self.frame = int(frame)
        self.params = [float(p) for p in params]
        self.x, self.y, self.z = float(x), float(y), float(z)
        self.autocontinue = bool(autocontinue)
        self.current = int(current)

    def name(self):
        return command_name(self.command)

    def has_position(self):
        return self.frame in GLOBAL_FRAMES and self.command not in (CMD_RTL, CMD_CHANGE_SPEED)

    def __repr__(self):
        return (
            f"Item({self.name()}, frame {self.frame}, params {self.params}, x {self.x}, y {self.y}, z {self.z}, "
            f"autocontinue {self.autocontinue})"
        )


def command_name(command):
    entry = mavlink.enums["MAV_CMD"].get(command)
    if entry is None:
        return f"command {command}"
    return entry.name.replace("MAV_CMD_", "")


def _number(value, where):
    """A .plan number: JSON null is NaN (QGroundControl writes NaN as null)."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionFileError(f"{where}: expected a number or null, got {value!r}")
    return float(value)


def _simple_item(obj, where):
    if not isinstance(obj, dict):
        raise MissionFileError(f"{where}: expected an object")
    try:
        command, frame, params = obj["command"], obj["frame"], obj["params"]
    except KeyError as e:
        raise MissionFileError(f"{where}: SimpleItem without {e}") from None
    if not isinstance(params, list) or len(params) != 7:
        raise MissionFileError(f"{where}.params: expected 7 values, got {params!r}")
    p = [_number(v, f"{where}.params[{i}]") for i, v in enumerate(params)]
    return Item(command, frame, p[:4], p[4], p[5], p[6], obj.get("autoContinue", True))


def load_plan(path):
    """Items of a QGroundControl .plan, in upload order, and the plan's metadata (`plannedHomePosition`,
    `hoverSpeed`). Complex items that hold their simple items (surveys, corridor scans) are expanded."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise MissionFileError(f"{path}: {e}") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan" or not isinstance(doc.get("mission"), dict):
        raise MissionFileError(f"{path}: not a QGroundControl plan (needs fileType \"Plan\" and a mission object)")
    mission = doc["mission"]
    raw = mission.get("items")
    if not isinstance(raw, list):
        raise MissionFileError(f"{path}: mission.items: expected a list")
    items = []
    for i, obj in enumerate(raw):
        where = f"{path}: mission.items[{i}]"
        kind = obj.get("type") if isinstance(obj, dict) else None
        if kind == "SimpleItem":
            items.append(_simple_item(obj, where))
        elif kind == "ComplexItem":
            transect = obj.get("TransectStyleComplexItem")
            inner = transect.get("Items") if isinstance(transect, dict) else None
            if not isinstance(inner, list):
                raise MissionFileError(
                    f"{where}: complex item {obj.get('complexItemType')!r} without TransectStyleComplexItem.Items"
                )
            for j, sub in enumerate(inner):
                items.append(_simple_item(sub, f"{where}.TransectStyleComplexItem.Items[{j}]"))
        else:
            raise MissionFileError(f"{where}: unknown item type {kind!r}")
    home = mission.get("plannedHomePosition")
    info = {
        "planned_home": home if isinstance(home, list) and len(home) == 3 else None,
        "hover_speed_m_s": mission.get("hoverSpeed"),
    }
    return items, info


def load_waypoints(path, drop_home=False):
    """Items of a `QGC WPL 110` file, read with pymavlink's MAVWPLoader.

    Line 0 and a PX4 vehicle: MAVWPLoader keeps every line, line 0 included; the one thing it does to line 0 is
    turn a command of 0 into NAV_WAYPOINT (mavwp.MissionItemProtocol._read_waypoints_v110, "special handling for
    Mission Planner created home wp"). MAVProxy's `wp load` (MAVProxy/modules/lib/mission_item_protocol.py,
    MissionItemProtocolModule.load_waypoints → send_all_items, which sends MISSION_COUNT of wploader.count(), and
    process_waypoint_request, which answers request n with wploader.wp(n)) uploads all of them unchanged, for PX4
    as for ArduPilot: nothing in mavproxy_wp.py or the mission item protocol module looks at the autopilot type.
    So line 0 is uploaded as seq 0 here too, a PX4 vehicle flies it as its first item. A Mission Planner file,
    whose line 0 is the home position (ArduPilot keeps home in seq 0), would then start with a waypoint at home on
    the ground: --drop-home (drop_home=True) leaves line 0 out, as QGroundControl does when it loads such a file.
    """
    loader = mavwp.MAVWPLoader()
    try:
        loader.load(str(path))
    except (OSError, UnicodeDecodeError, ValueError, mavwp.MAVWPError) as e:
        raise MissionFileError(f"{path}: {e}") from None
    items = []
    for i in range(loader.count()):
        w = loader.wp(i)
        items.append(
            Item(w.command, w.frame, (w.param1, w.param2, w.param3, w.param4), w.x, w.y, w.z, w.autocontinue, w.current)
        )
    info = {"planned_home": None, "hover_speed_m_s": None}
    if drop_home and items:
        home = items.pop(0)
        info["planned_home"] = [home.x, home.y, home.z]
    return items, info


def load_mission(path, drop_home=False):
    """(items, info) of a .plan (JSON) or QGC WPL file, told apart by their content, not their name."""
    try:
        with open(path, "rb") as f:
            head = f.read(64).lstrip()
    except OSError as e:
        raise MissionFileError(f"{path}: {e}") from None
    if head.startswith(b"{"):
        items, info = load_plan(path)
    elif head.startswith(b"QGC WPL"):
        items, info = load_waypoints(path, drop_home=drop_home)
    else:
        raise MissionFileError(f"{path}: neither a QGroundControl .plan (JSON) nor a QGC WPL 110 file")
    if not items:
        raise MissionFileError(f"{path}: the mission has no items")
    return items, info


def mission_item_int(item, seq, target_system, target_component):
    """The MISSION_ITEM_INT of `item` as item `seq`: degE7 in the global frames, ×1e4 in local ones (the message's
    definition), the integer value of param5/param6 otherwise. NaN latitude/longitude (a NAV_LAND or NAV_TAKEOFF
    "here") is sent as 0, which PX4 reads the same way."""

    def scaled(v, k):
        if not math.isfinite(v):
            return 0
        return int(round(v * k))

    if item.frame in GLOBAL_FRAMES:
        x, y = scaled(item.x, 1e7), scaled(item.y, 1e7)
    elif item.frame in LOCAL_FRAMES:
        x, y = scaled(item.x, 1e4), scaled(item.y, 1e4)
    else:
        x, y = scaled(item.x, 1), scaled(item.y, 1)
    return mavlink.MAVLink_mission_item_int_message(
        target_system,
        target_component,
        seq,
        item.frame,
        item.command,
        item.current,
        1 if item.autocontinue else 0,
        *item.params,
        x,
        y,
        item.z,
        mavlink.MAV_MISSION_TYPE_MISSION,
    )


# -- geometry ---------------------------------------------------------------------------------------


def to_local(lat, lon, origin):
    """North, east (m) of a latitude/longitude from `origin` (lat, lon), flat-earth: good to centimetres over the
    few kilometres of a mission."""
    lat0, lon0 = origin
    n = math.radians(lat - lat0) * EARTH_RADIUS_M
    e = math.radians(lon - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    return n, e


def segment_distance(p, a, b):
    """Distance from point p to the segment a–b (3-tuples, m)."""
    ab = [b[i] - a[i] for i in range(3)]
    ap = [p[i] - a[i] for i in range(3)]
    den = sum(c * c for c in ab)
    t = 0.0 if den == 0.0 else max(0.0, min(1.0, sum(ab[i] * ap[i] for i in range(3)) / den))
    return math.dist(p, [a[i] + t * ab[i] for i in range(3)])


class PlannedPath:
    """The straight legs between the items that have a position, in a local frame (north, east, up above home, m),
    and the largest distance of the vehicle from them while it flies waypoint legs.

    Where the vehicle is measured against: while item i (a waypoint or timed loiter) is current, the leg into it,
    the leg out of it (a vehicle rounding a corner is near the next leg already) and the leg before (an item is
    reached within its acceptance radius, so the vehicle finishes that leg while item i is current); a
    NAV_TAKEOFF is the point above the start position, a NAV_LAND the point on the ground below its
    position (or below the previous point). Legs from an implicit take-off and the return of NAV_RETURN_TO_LAUNCH
    are not planned paths, and are not measured."""

    def __init__(self, items, origin, home_amsl_m, start_ne):
        self.points = {}  # seq -> (n, e, up)
        self.samples = 0
        self.max_m = None
        last = None
        for seq, it in enumerate(items):
            if it.command == CMD_RTL:
                break
            if not it.has_position():
                continue
            up = it.z if it.frame in RELATIVE_ALT_FRAMES else it.z - home_amsl_m
            if it.command == CMD_TAKEOFF:
                n, e = start_ne if last is None else last[:2]
            elif it.command == CMD_LAND:
                if math.isfinite(it.x) and math.isfinite(it.y) and (it.x, it.y) != (0.0, 0.0):
                    n, e = to_local(it.x, it.y, origin)
                elif last is not None:
                    n, e = last[:2]
                else:
                    n, e = start_ne
                up = 0.0
            else:
                n, e = to_local(it.x, it.y, origin)
            if not math.isfinite(up):
                up = last[2] if last is not None else 0.0
            self.points[seq] = (n, e, up)
            last = (n, e, up)
        self.order = sorted(self.points)
        self.rank = {s: k for k, s in enumerate(self.order)}
        self.measured = {s for s in self.order if items[s].command in (CMD_WAYPOINT, CMD_LOITER_TIME)}

    def sample(self, current_seq, p):
        """Record the vehicle at `p` (n, e, up) while item `current_seq` is current."""
        if current_seq not in self.measured:
            return
        k = self.rank[current_seq]
        if k == 0:
            return  # the first point: no planned leg into it
        # the legs into and out of the current point, and the one before (an item counts as reached within its
        # acceptance radius, so the vehicle is still finishing that leg when the next item becomes current)
        pts = [self.points[s] for s in self.order[max(k - 2, 0) : k + 2]]
        d = min(segment_distance(p, a, b) for a, b in zip(pts, pts[1:]))
        self.samples += 1
        self.max_m = d if self.max_m is None else max(self.max_m, d)


def estimate_flight_s(items, start_ne, origin, home_amsl_m):
    """A rough upper estimate of the simulated seconds the flight takes: legs at the cruise speed, climbs and
    descents at PX4's default rates, holds, the return of NAV_RETURN_TO_LAUNCH and the final landing."""
    speed = CRUISE_DEFAULT_M_S
    n, e, up = start_ne[0], start_ne[1], 0.0
    total = 0.0
    ends_on_ground = False
    for it in items:
        if it.command == CMD_CHANGE_SPEED and math.isfinite(it.params[1]) and it.params[1] > 0:
            speed = it.params[1]
            continue
        if it.command == CMD_RTL:
            climb = max(RTL_RETURN_ALT_M - up, 0.0)
            total += climb / CLIMB_M_S + math.hypot(n - start_ne[0], e - start_ne[1]) / speed
            total += max(up, RTL_RETURN_ALT_M) / LAND_M_S
            ends_on_ground = True
            break
        if not it.has_position():
            continue
        z = it.z if it.frame in RELATIVE_ALT_FRAMES else it.z - home_amsl_m
        if not math.isfinite(z):
            z = up
        if it.command == CMD_TAKEOFF:
            total += abs(z - up) / CLIMB_M_S
            up = z
            continue
        if up < 0.5:  # an implicit take-off
            total += TAKEOFF_ALT_M / CLIMB_M_S
            up = TAKEOFF_ALT_M
        if it.command == CMD_LAND:
            if math.isfinite(it.x) and (it.x, it.y) != (0.0, 0.0):
                tn, te = to_local(it.x, it.y, origin)
                total += math.hypot(tn - n, te - e) / speed
                n, e = tn, te
            total += up / LAND_M_S
            up = 0.0
            ends_on_ground = True
            continue
        tn, te = to_local(it.x, it.y, origin)
        total += math.hypot(tn - n, te - e) / speed + abs(z - up) / CLIMB_M_S
        if it.command in (CMD_WAYPOINT, CMD_LOITER_TIME) and math.isfinite(it.params[0]):
            total += max(it.params[0], 0.0)
        n, e, up = tn, te, z
    if not ends_on_ground:  # --end flies home (or lands) after the mission
        total += math.hypot(n - start_ne[0], e - start_ne[1]) / speed + (max(up, RTL_RETURN_ALT_M) + 5) / LAND_M_S
    return total + 10.0  # auto-disarm and settling


# -- the vehicle ------------------------------------------------------------------------------------


def connect(url=DEFAULT_URL, timeout=30.0, source_system=255, source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER):
    """Open `url` (any pymavlink URL) and wait for an autopilot HEARTBEAT; returns the pymavlink connection.

    For `udpout:` (and tcp) URLs the autopilot learns of us from what we send, so a GCS heartbeat goes out every
    0.5 s until the autopilot's arrives. Raises FlightError after `timeout` wall seconds."""
    master = mavutil.mavlink_connection(url, source_system=source_system, source_component=source_component)
    try:  # room for bursts of telemetry when the simulator runs faster than real time
        master.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    except (AttributeError, OSError):
        pass
    deadline = time.monotonic() + timeout
    next_beat = 0.0
    while True:
        now = time.monotonic()
        if now >= deadline:
            master.close()
            raise FlightError(f"no autopilot HEARTBEAT on {url} within {timeout:.0f} s")
        if now >= next_beat:
            try:
                master.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            except OSError:
                pass  # udpin with no peer yet: nothing to send to
            next_beat = now + 0.5
        msg = master.recv_match(type="HEARTBEAT", blocking=True, timeout=min(0.25, deadline - now))
        if msg is not None and msg.type != mavlink.MAV_TYPE_GCS and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            master.target_system = msg.get_srcSystem()
            master.target_component = msg.get_srcComponent()
            return master


class Vehicle:
    """The state a mission flight needs, kept current by `pump()` from every message the autopilot sends."""

    def __init__(self, master, log=print):
        self.m = master
        self.log = log
        self.sysid = master.target_system
        self.compid = master.target_component or 1
        self.our_ids = (master.mav.srcSystem, master.mav.srcComponent)
        self.mode = None
        self.armed = None
        self.landed_state = None
        self.gpos = None  # (lat deg, lon deg, alt AMSL m, relative alt m)
        self.home = None  # (lat, lon, alt AMSL m) from HOME_POSITION
        self.time_ms = None  # latest time_boot_ms
        self.speed_factor = None
        self._speed_window = collections.deque()
        self.mission_current = None
        self.acks = {}  # command -> (result, monotonic)
        self.transfer = collections.deque()  # mission protocol messages addressed to us
        self.statustext = []
        self.on_position = None  # callback(gpos) for the path measurement
        self.on_event = None  # callback(kind, msg) for MISSION_CURRENT / MISSION_ITEM_REACHED / mode / armed
        self._next_beat = 0.0

    # -- sending ---------------------------------------------------------------------------------
    def command_long(self, command, params=(), timeout=3.0, retries=3):
        """COMMAND_LONG and its COMMAND_ACK; returns the MAV_RESULT, or None if no ACK came."""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(retries):
            sent_at = time.monotonic()
            self.m.mav.command_long_send(self.sysid, self.compid, command, confirmation, *p)
            while True:
                acked = self.pump(
                    lambda: command in self.acks and self.acks[command][1] >= sent_at,
                    sent_at + timeout - time.monotonic(),
                )
                if not acked:
                    break
                result = self.acks[command][0]
                if result == mavlink.MAV_RESULT_IN_PROGRESS:
                    self.acks.pop(command, None)
                    continue
                return result
        return None

    # -- receiving -------------------------------------------------------------------------------
    def pump(self, predicate, timeout):
        """Handle incoming messages until predicate() is true (True) or `timeout` wall seconds pass (False).
        Sends our GCS heartbeat once a second meanwhile, so that the autopilot keeps answering us."""
        deadline = time.monotonic() + max(timeout, 0.0)
        while True:
            if predicate():
                return True
            now = time.monotonic()
            if now >= self._next_beat:
                self.m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self._next_beat = now + 1.0
            remaining = deadline - now
            if remaining <= 0:
                return False
            msg = self.m.recv_match(blocking=True, timeout=min(remaining, 0.1))
            if msg is not None:
                self._handle(msg)

    def _for_us(self, msg):
        return getattr(msg, "target_system", 0) in (0, self.our_ids[0]) and getattr(msg, "target_component", 0) in (
            0,
            self.our_ids[1],
        )

    def _handle(self, msg):
        if msg.get_srcSystem() != self.sysid or msg.get_srcComponent() != self.compid:
            return
        t = msg.get_type()
        stamp = getattr(msg, "time_boot_ms", None)
        if stamp is not None and t != "HEARTBEAT":
            self._note_time(stamp)
        if t == "HEARTBEAT":
            mode = mavutil.mode_string_v10(msg)
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if mode != self.mode:
                old, self.mode = self.mode, mode
                if old is not None and self.on_event:
                    self.on_event("mode", mode)
            if armed != self.armed:
                old, self.armed = self.armed, armed
                if old is not None and self.on_event:
                    self.on_event("armed", armed)
        elif t == "GLOBAL_POSITION_INT":
            self.gpos = (msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, msg.relative_alt * 1e-3)
            if self.on_position:
                self.on_position(self.gpos)
        elif t == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif t == "HOME_POSITION":
            self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif t == "MISSION_CURRENT":
            if msg.seq != self.mission_current:
                self.mission_current = msg.seq
                if self.on_event:
                    self.on_event("current", msg.seq)
        elif t == "MISSION_ITEM_REACHED":
            if self.on_event:
                self.on_event("reached", msg.seq)
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT"):
            if self._for_us(msg):
                self.transfer.append(msg)
        elif t == "COMMAND_ACK":
            self.acks[msg.command] = (msg.result, time.monotonic())
        elif t == "STATUSTEXT":
            self.statustext.append(msg.text)
            self.log(f"  autopilot: {msg.text}")

    def _note_time(self, t_ms):
        """Track simulated time and its ratio to wall time over the last ~2 wall seconds."""
        now = time.monotonic()
        if self.time_ms is not None and t_ms < self.time_ms - 1000:
            self._speed_window.clear()  # the autopilot restarted
        self.time_ms = t_ms
        w = self._speed_window
        w.append((now, t_ms))
        while len(w) > 2 and now - w[0][0] > 2.0:
            w.popleft()
        if len(w) >= 2 and w[-1][0] - w[0][0] > 0.25:
            self.speed_factor = max((w[-1][1] - w[0][1]) / 1000.0 / (w[-1][0] - w[0][0]), 1e-3)

    def sim_s(self):
        return None if self.time_ms is None else self.time_ms / 1000.0


def result_name(enum, value):
    entry = mavlink.enums[enum].get(value)
    return entry.name if entry is not None else f"{enum} {value}"


def upload(v, items, log=print):
    """Upload `items` with the mission protocol; returns when the autopilot's MISSION_ACK says ACCEPTED.

    MISSION_COUNT goes out again if no request follows within TRANSFER_TIMEOUT_S (up to TRANSFER_RETRIES times);
    after the first request the autopilot drives the transfer and asks again for what it missed, so a silence as
    long then ends the upload. Raises FlightError naming the MAV_MISSION_RESULT (and the autopilot's STATUSTEXT)
    when the upload is refused."""
    n = len(items)
    v.transfer.clear()
    texts_before = len(v.statustext)
    started = time.monotonic()

    def send_count():
        v.m.mav.mission_count_send(v.sysid, v.compid, n, mavlink.MAV_MISSION_TYPE_MISSION)

    send_count()
    counts_sent = 1
    requested = set()
    while True:
        if not v.pump(lambda: bool(v.transfer), TRANSFER_TIMEOUT_S):
            if not requested and counts_sent <= TRANSFER_RETRIES:
                send_count()
                counts_sent += 1
                continue
            waiting = "the first MISSION_REQUEST" if not requested else f"a request after item {max(requested)}"
            raise FlightError(f"upload timed out waiting for {waiting} ({time.monotonic() - started:.1f} s)")
        msg = v.transfer.popleft()
        t = msg.get_type()
        if getattr(msg, "mission_type", 0) != mavlink.MAV_MISSION_TYPE_MISSION:
            continue
        if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            if not 0 <= msg.seq < n:
                raise FlightError(f"upload: the autopilot asked for item {msg.seq} of {n}")
            v.m.mav.send(mission_item_int(items[msg.seq], msg.seq, v.sysid, v.compid))
            requested.add(msg.seq)
        elif t == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                if n and len(requested) < n:
                    missing = sorted(set(range(n)) - requested)
                    log(f"  note: upload accepted without requests for items {missing}")
                log(f"uploaded {n} items in {time.monotonic() - started:.2f} s: MISSION_ACK MAV_MISSION_ACCEPTED")
                return
            why = "; ".join(v.statustext[texts_before:])
            raise FlightError(
                f"upload refused: MISSION_ACK {result_name('MAV_MISSION_RESULT', msg.type)}"
                + (f" after item {max(requested)}" if requested else "")
                + (f" ({why})" if why else "")
            )


def describe(item):
    """One line for a person: the command and where it goes."""
    parts = [item.name()]
    if item.has_position():
        if math.isfinite(item.x) and (item.x, item.y) != (0.0, 0.0):
            parts.append(f"{item.x:.7f} {item.y:.7f}")
        if math.isfinite(item.z):
            parts.append(f"{item.z:g} m" + (" rel" if item.frame in RELATIVE_ALT_FRAMES else " AMSL"))
    if item.command == CMD_CHANGE_SPEED and math.isfinite(item.params[1]):
        parts.append(f"{item.params[1]:g} m/s")
    if item.command in (CMD_WAYPOINT, CMD_LOITER_TIME) and math.isfinite(item.params[0]) and item.params[0] > 0:
        parts.append(f"hold {item.params[0]:g} s")
    return ", ".join(parts)


def fly(
    master,
    items,
    timeout=None,
    speed_hint=None,
    end="rtl",
    planned_home=None,
    arm_timeout=10.0,
    land_check_s=5.0,
    log=print,
):
    """Upload `items` and fly them on a connected `master` (from `connect`). `timeout`: wall seconds from the start
    of the mission to the disarm (None: from the mission's estimated length). `end`: "rtl" or "land", what to ask
    for when the mission ends in the air. `planned_home`: [lat, lon, alt] the plan was made for, if it says.

    Returns the summary dict (see main); raises FlightError when the flight fails before the mission starts
    (no telemetry, upload refused, arm or start refused). Failures after the start are in the summary: `ok` False
    and `reason`."""
    v = Vehicle(master, log=log)
    n = len(items)
    wall0 = time.monotonic()
    summary = {
        "items_total": n,
        "items_reached": [],
        "reached_count": 0,
        "skipped": [],
        "modes": [],  # the flight modes the heartbeat said after the upload, in order
        "landed": False,
        "disarmed": False,
        "ok": False,
        "reason": None,
    }
    if not v.pump(lambda: v.gpos is not None and v.armed is not None and v.time_ms is not None, 10.0):
        raise FlightError("no GLOBAL_POSITION_INT / HEARTBEAT telemetry from the autopilot")
    v.pump(lambda: v.speed_factor is not None and v.landed_state is not None and v.home is not None, 5.0)
    speed = speed_hint or v.speed_factor or 1.0

    lat0, lon0, amsl0, rel0 = v.gpos
    origin = (v.home[0], v.home[1]) if v.home else (lat0, lon0)
    home_amsl = v.home[2] if v.home else amsl0 - rel0
    start_ne = to_local(lat0, lon0, origin)
    path = PlannedPath(items, origin, home_amsl, start_ne)
    estimate = estimate_flight_s(items, start_ne, origin, home_amsl)
    if timeout is None:
        timeout = 3.0 * estimate / speed + 30.0
    log(
        f"{n} items; estimated flight {estimate:.0f} s simulated; simulation speed ×{speed:.2f}; "
        f"timeout {timeout:.0f} s wall"
    )
    if v.armed:
        log("  note: the vehicle is armed already")
    if planned_home:
        away = math.hypot(*to_local(planned_home[0], planned_home[1], origin))
        if away > 50.0:
            log(f"  note: the plan was made for a home {away:.0f} m from the vehicle's")

    upload(v, items, log=log)

    # Progress, printed as it happens.
    state = {"start_ms": None, "next": 0, "failure": None, "end_asked": False}
    last_is_rtl = items[-1].command == CMD_RTL
    ends_itself = last_is_rtl or items[-1].command == CMD_LAND

    def stamp():
        """Simulated time since the mission start (before it: since the autopilot's boot, marked so)."""
        s = v.sim_s()
        if s is None:
            return "t=?"
        if state["start_ms"] is None:
            return f"boot+{s:.1f} s"
        return f"t={s - state['start_ms'] / 1000.0:6.1f} s"

    def on_event(kind, value):
        if kind == "current":
            if 0 <= value < n:
                log(f"{stamp()}  item {value}/{n - 1} current: {describe(items[value])}")
        elif kind == "reached":
            seq = value
            if state["start_ms"] is None or seq < state["next"]:
                return  # from before this flight, or a repeat
            if seq >= n:
                state["failure"] = state["failure"] or f"MISSION_ITEM_REACHED for item {seq}, past the mission's end"
                return
            if seq > state["next"]:
                skipped = list(range(state["next"], seq))
                summary["skipped"].extend(skipped)
                log(f"{stamp()}  items {skipped} were SKIPPED (no MISSION_ITEM_REACHED)")
                state["failure"] = state["failure"] or f"item(s) {skipped} skipped: no MISSION_ITEM_REACHED"
            t = round(v.sim_s() - state["start_ms"] / 1000.0, 3)
            summary["items_reached"].append({"seq": seq, "command": items[seq].name(), "sim_time_s": t})
            state["next"] = seq + 1
            log(f"{stamp()}  item {seq}/{n - 1} reached: {items[seq].name()}")
        elif kind == "mode":
            summary["modes"].append(value)
            log(f"{stamp()}  mode {value}")
        elif kind == "armed":
            log(f"{stamp()}  {'armed' if value else 'disarmed'}")

    v.on_event = on_event

    def on_position(gpos):
        lat, lon, _amsl, rel = gpos
        if v.mission_current is not None and v.mode == "MISSION":
            n_, e_ = to_local(lat, lon, origin)
            path.sample(v.mission_current, (n_, e_, rel))

    v.on_position = on_position

    # Arm, then start. (PX4 also takes off when armed in AUTO.MISSION; the explicit start works from any mode.)
    if not v.armed:
        res = v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        if res != mavlink.MAV_RESULT_ACCEPTED:
            why = f" ({v.statustext[-1]})" if v.statustext else ""
            raise FlightError(
                "arm refused: " + ("no COMMAND_ACK" if res is None else result_name("MAV_RESULT", res)) + why
            )
        if not v.pump(lambda: v.armed, arm_timeout):
            raise FlightError(f"arm accepted but the heartbeat did not say armed within {arm_timeout:.0f} s")
    state["start_ms"] = v.time_ms
    res = v.command_long(mavlink.MAV_CMD_MISSION_START, (0, n - 1))
    if res == mavlink.MAV_RESULT_UNSUPPORTED:
        log("MISSION_START unsupported; switching to AUTO.MISSION")
        v.m.set_mode("MISSION")
        if not v.pump(lambda: v.mode == "MISSION", 5.0):
            raise FlightError(f"the vehicle did not enter AUTO.MISSION (mode {v.mode})")
    elif res != mavlink.MAV_RESULT_ACCEPTED:
        why = f" ({v.statustext[-1]})" if v.statustext else ""
        raise FlightError(
            "mission start refused: " + ("no COMMAND_ACK" if res is None else result_name("MAV_RESULT", res)) + why
        )
    v.mission_current = None  # so that the first MISSION_CURRENT of the flight is printed
    log(f"{stamp()}  mission started")
    if not v.pump(lambda: v.mode == "MISSION" or state["next"] > 0, 5.0):
        raise FlightError(f"mission start accepted but the heartbeat did not say MISSION within 5 s (mode {v.mode})")

    deadline = time.monotonic() + timeout
    while True:
        ok = v.pump(
            lambda: state["failure"] is not None
            or v.armed is False
            or (state["next"] >= n and not ends_itself and not state["end_asked"])
            or (state["next"] < n and v.mode not in ("MISSION", None) and not (last_is_rtl and v.mode == "RTL")),
            deadline - time.monotonic(),
        )
        if not ok:
            state["failure"] = (
                f"timeout after {timeout:.0f} s wall: {state['next']} of {n} items reached, mode {v.mode}, "
                f"{'armed' if v.armed else 'disarmed'}, landed state "
                f"{result_name('MAV_LANDED_STATE', v.landed_state) if v.landed_state is not None else '?'}"
            )
            break
        if state["failure"] is not None:
            break
        if state["next"] >= n and not ends_itself and not state["end_asked"]:
            state["end_asked"] = True
            cmd, name = (CMD_RTL, "return to launch") if end == "rtl" else (CMD_LAND, "land")
            log(f"{stamp()}  mission done in the air: asking to {name}")
            res = v.command_long(cmd, (0, 0, 0, math.nan, math.nan, math.nan, math.nan))
            if res != mavlink.MAV_RESULT_ACCEPTED:
                answer = "no COMMAND_ACK" if res is None else result_name("MAV_RESULT", res)
                state["failure"] = f"{name} refused at the end of the mission: {answer}"
                break
            continue
        if v.armed is False:
            # Disarmed: on the ground, or in the air? EXTENDED_SYS_STATE comes at 1 Hz; give it a moment.
            v.pump(lambda: v.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND, land_check_s)
            summary["disarmed"] = True
            summary["landed"] = v.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
            if not summary["landed"]:
                rel = v.gpos[3] if v.gpos else math.nan
                state["failure"] = f"disarmed in the air ({rel:.1f} m above home, landed state " + (
                    f"{result_name('MAV_LANDED_STATE', v.landed_state)})" if v.landed_state is not None else "?)"
                )
            elif state["next"] < n:
                state["failure"] = f"landed and disarmed after {state['next']} of {n} items"
            break
        # left the mission before its end
        state["failure"] = f"the vehicle left AUTO.MISSION for {v.mode} with {state['next']} of {n} items reached"
        break

    reached = summary["items_reached"]
    summary.update(
        reached_count=len(reached),
        mission_time_sim_s=reached[-1]["sim_time_s"] if reached else None,
        flight_time_sim_s=round((v.time_ms - state["start_ms"]) / 1000.0, 3),
        wall_time_s=time.monotonic() - wall0,
        speed_factor=v.speed_factor,
        max_path_deviation_m=path.max_m,
        path_samples=path.samples,
        final_mode=v.mode,
        reason=state["failure"],
    )
    summary["ok"] = state["failure"] is None and summary["landed"] and summary["disarmed"]
    if not summary["ok"] and summary["reason"] is None:
        summary["reason"] = "the vehicle did not land and disarm"
    return summary


def _fmt(x, unit):
    return "n/a" if x is None else f"{x:.1f} {unit}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("file", help="mission file: QGroundControl .plan, or QGC WPL 110 (.waypoints, .txt)")
    ap.add_argument(
        "--connect", default=DEFAULT_URL, help=f"pymavlink URL (default {DEFAULT_URL}, where PX4's API link sends)"
    )
    ap.add_argument(
        "--timeout",
        type=float,
        default=None,
        help="wall seconds from the start of the mission to the disarm (default: from the mission's length and the "
        "measured simulation speed)",
    )
    ap.add_argument(
        "--speed-hint",
        type=float,
        default=None,
        help="simulated seconds per wall second to assume for the default timeout, instead of measuring it",
    )
    ap.add_argument(
        "--connect-timeout", type=float, default=30.0, help="wall seconds to wait for the autopilot (default 30)"
    )
    ap.add_argument(
        "--end",
        choices=("rtl", "land"),
        default="rtl",
        help="what to ask for when the mission ends in the air without NAV_LAND or NAV_RETURN_TO_LAUNCH (default rtl)",
    )
    ap.add_argument(
        "--drop-home",
        action="store_true",
        help="QGC WPL files: leave out line 0 (a Mission Planner home row); by default every line is uploaded, as "
        "MAVProxy's `wp load` does",
    )
    ap.add_argument("--json", metavar="FILE", help="also write the summary to FILE as JSON")
    args = ap.parse_args(argv)
    if args.speed_hint is not None and not args.speed_hint > 0:
        ap.error("--speed-hint must be positive")

    try:
        items, info = load_mission(args.file, drop_home=args.drop_home)
    except MissionFileError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"{args.file}: {len(items)} items")
    for seq, it in enumerate(items):
        if len(items) <= 40 or seq < 30 or seq >= len(items) - 5:
            print(f"  {seq:3d}  {describe(it)}")
        elif seq == 30:
            print(f"  ...  ({len(items) - 35} more)")

    summary = {"file": str(args.file), "items_total": len(items), "ok": False}
    try:
        master = connect(args.connect, timeout=args.connect_timeout)
    except FlightError as e:
        print(f"error: {e}", file=sys.stderr)
        summary["reason"] = str(e)
        _write_json(args.json, summary)
        return 1
    print(f"connected to system {master.target_system}")
    try:
        summary.update(
            fly(
                master,
                items,
                timeout=args.timeout,
                speed_hint=args.speed_hint,
                end=args.end,
                planned_home=info["planned_home"],
            )
        )
    except FlightError as e:
        print(f"error: {e}", file=sys.stderr)
        summary["reason"] = str(e)
        _write_json(args.json, summary)
        return 1
    except KeyboardInterrupt:
        return 1
    finally:
        master.close()
    summary["file"] = str(args.file)

    reached = summary["items_reached"]
    print(
        f"items reached: {summary['reached_count']} of {summary['items_total']}"
        + (f" (in order: {' '.join(str(r['seq']) for r in reached)})" if reached else "")
    )
    print(
        f"mission time: {_fmt(summary['mission_time_sim_s'], 's')} simulated to the last item, "
        f"{_fmt(summary['flight_time_sim_s'], 's')} to the disarm ({summary['wall_time_s']:.1f} s wall)"
    )
    if summary["max_path_deviation_m"] is not None:
        print(
            f"max distance from the planned path: {summary['max_path_deviation_m']:.2f} m "
            f"over {summary['path_samples']} samples"
        )
    print(f"landed: {summary['landed']}, disarmed: {summary['disarmed']}")
    _write_json(args.json, summary)
    if not summary["ok"]:
        print(f"error: {summary['reason']}", file=sys.stderr)
        return 1
    print("mission flown")
    return 0


def _finite(obj):
    """`obj` with every NaN or infinity replaced by None, which JSON can hold."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(x) for k, x in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(x) for x in obj]
    return obj


def _write_json(path, summary):
    if path:
        with open(path, "w", encoding="utf-8") as f:
            json.dump(_finite(summary), f, indent=2, allow_nan=False, default=str)
            f.write("\n")


if __name__ == "__main__":
    sys.exit(main())
