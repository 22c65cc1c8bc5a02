"""Missions against `supertwist sitl`: scripts/fly_mission.py, the mission protocol from pymavlink, and MAVProxy's
`wp load` (MAVSDK's mission plugin, through both of its APIs, is in test_mavsdk.py).

The missions written here are small (a few metres, a few metres up) so that a flight takes seconds of simulated time;
the shipped mission files are flown too, at a higher --speed. Home is the daemon's default (PX4's).
"""

import json
import math
import os
import subprocess
import sys
import time

import pytest
from conftest import MAVPROXY_SPEED, REPO, SCRIPTS, SPEED, download_plan, drain, recv, wall
from conftest import wall as wall_at
from pymavlink import mavutil

import fly_mission
from test_mavproxy import start_mavproxy

mavlink = mavutil.mavlink

HOME_LAT, HOME_LON, HOME_AMSL = 47.397742, 8.545594, 488.0
MISSION = mavlink.MAV_MISSION_TYPE_MISSION


def offset(north_m, east_m):
    """Latitude, longitude (deg) `north_m`, `east_m` from home (flat earth, as fly_mission.to_local)."""
    lat = HOME_LAT + math.degrees(north_m / fly_mission.EARTH_RADIUS_M)
    lon = HOME_LON + math.degrees(east_m / (fly_mission.EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT))))
    return lat, lon


def simple(command, frame, params, auto=True):
    """A .plan SimpleItem (NaN written as null, as QGroundControl does)."""
    return {
        "type": "SimpleItem",
        "command": command,
        "frame": frame,
        "params": [None if isinstance(p, float) and math.isnan(p) else p for p in params],
        "autoContinue": auto,
        "doJumpId": 0,
    }


def write_plan(path, items):
    plan = {
        "fileType": "Plan",
        "groundStation": "QGroundControl",
        "version": 1,
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2,
            "firmwareType": 12,
            "vehicleType": 2,
            "cruiseSpeed": 15,
            "hoverSpeed": 5,
            "plannedHomePosition": [HOME_LAT, HOME_LON, HOME_AMSL],
            "items": items,
        },
    }
    path.write_text(json.dumps(plan, indent=2))
    return path


def write_waypoints(path, rows):
    """A QGC WPL 110 file; rows are (current, frame, command, p1, p2, p3, p4, x, y, z, autocontinue)."""
    lines = ["QGC WPL 110"]
    for i, r in enumerate(rows):
        lines.append("\t".join(str(v) for v in (i, *r)))
    path.write_text("\n".join(lines) + "\n")
    return path


def small_plan(path, land_at="here"):
    """Take off to 3 m, 4 m/s, two waypoints 6 m apart, land where the last one is: 5 items, about 15 s. The landing
    item says "here" (latitude and longitude 0, as MAVSDK and QGroundControl write it), or, with
    land_at="waypoint", the last waypoint's latitude and longitude."""
    a, b = offset(6.0, 0.0), offset(6.0, 6.0)
    nan = math.nan
    land = (0, 0) if land_at == "here" else b
    return write_plan(
        path,
        [
            simple(22, 3, [0, 0, 0, nan, nan, nan, 3.0]),
            simple(178, 2, [1, 4.0, -1, 0, 0, 0, 0]),
            simple(16, 3, [0, 0, 0, nan, a[0], a[1], 3.0]),
            simple(16, 3, [0, 0, 0, nan, b[0], b[1], 3.0]),
            simple(21, 3, [0, 0, 0, nan, land[0], land[1], 0]),
        ],
    )


def recv_beating(m, types, timeout, condition=None, daemon=None):
    """`recv`, sending a GCS heartbeat every second meanwhile: the daemon forgets a peer it has not heard from in
    10 s (wall), and a watching connection would otherwise say nothing for a whole flight."""
    deadline = time.monotonic() + timeout
    while True:
        m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return None
        msg = recv(m, types, min(remaining, 1.0), condition, daemon)
        if msg is not None:
            return msg


def run_script(args, timeout):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    argv = [sys.executable, str(SCRIPTS / "fly_mission.py"), *map(str, args)]
    p = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, env=env, cwd=REPO)
    print(p.stdout)
    print(p.stderr, file=sys.stderr)
    return p


# -- the mission protocol from pymavlink ---------------------------------------------------------------


def item_int(seq, frame, command, params, x, y, z, autocontinue=1, m=None):
    return mavlink.MAVLink_mission_item_int_message(
        m.target_system, m.target_component, seq, frame, command, 0, autocontinue, *params, x, y, z, MISSION
    )


def upload(m, items, daemon, timeout=10.0):
    """MISSION_COUNT, then each requested item; returns (MISSION_ACK type, sequence numbers requested)."""
    drain(m)
    m.mav.mission_count_send(m.target_system, m.target_component, len(items), MISSION)
    requested = []
    deadline = time.monotonic() + timeout
    ours = m.mav.srcSystem

    while True:
        msg = recv(
            m,
            ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
            deadline - time.monotonic(),
            lambda x: x.target_system == ours,
            daemon,
        )
        assert msg is not None, f"upload stalled after requests {requested}"
        if msg.get_type() == "MISSION_ACK":
            return msg.type, requested
        assert 0 <= msg.seq < len(items), f"request for item {msg.seq} of {len(items)}"
        requested.append(msg.seq)
        m.mav.send(items[msg.seq])


def download(m, daemon, timeout=10.0):
    """The stored mission, downloaded item by item."""
    return download_plan(m, MISSION, daemon, timeout)


def same(a, b):
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


FIELDS = ("seq", "frame", "command", "autocontinue", "param1", "param2", "param3", "param4", "x", "y", "z")


def fields(msg, frame=None):
    d = {f: getattr(msg, f) for f in FIELDS}
    if frame is not None:
        d["frame"] = frame
    return d


def assert_same_items(got, want, frames=None):
    """Downloaded MISSION_ITEM_INTs equal the uploaded ones, field by field (NaN equals NaN); `frames` maps an
    uploaded frame to the one the download is expected to carry."""
    frames = frames or {}
    assert len(got) == len(want), f"downloaded {len(got)} items, uploaded {len(want)}"
    for g, w in zip(got, want):
        expect = fields(w, frames.get(w.frame, w.frame))
        actual = fields(g)
        diff = {k: (actual[k], expect[k]) for k in FIELDS if not same(actual[k], expect[k])}
        assert not diff, f"item {w.seq}: (downloaded, uploaded) differ in {diff}"


def test_upload_download_round_trip_and_a_bad_item_keeps_the_previous_mission(sitl):
    m = sitl.mavlink()
    nan = math.nan
    a, b = offset(5.0, -3.0), offset(-2.5, 4.0)
    e7 = lambda deg: int(round(deg * 1e7))  # noqa: E731
    good = [
        item_int(0, 6, 22, (0, 0, 0, nan), 0, 0, 3.0, m=m),
        item_int(1, 2, 178, (1, 4.0, -1, 0), 0, 0, 0.0, m=m),
        item_int(2, 6, 16, (0.5, 1.5, 0, 90.0), e7(a[0]), e7(a[1]), 4.0, m=m),
        item_int(3, 5, 19, (2.0, 0, 0, nan), e7(b[0]), e7(b[1]), HOME_AMSL + 3.5, autocontinue=0, m=m),
        item_int(4, 3, 16, (0, 0, 0, nan), e7(a[0]), e7(b[1]), 2.25, m=m),
        item_int(5, 2, 20, (0, 0, 0, 0), 0, 0, 0.0, m=m),
    ]
    result, requested = upload(m, good, sitl)
    assert result == mavlink.MAV_MISSION_ACCEPTED, mavlink.enums["MAV_MISSION_RESULT"][result].name
    assert requested == list(range(len(good))), "each item requested once, in order"

    # Every item comes back in the frame it was uploaded in: GLOBAL_RELATIVE_ALT (3) stays 3
    first_download = download(m, sitl)
    assert_same_items(first_download, good)

    bad = list(good)
    bad[2] = item_int(2, 6, 16, (0.5, 1.5, 0, 90.0), e7(123.0), e7(a[1]), 4.0, m=m)
    result, requested = upload(m, bad, sitl)
    assert result == mavlink.MAV_MISSION_INVALID_PARAM5_X, mavlink.enums["MAV_MISSION_RESULT"][result].name
    assert requested == [0, 1, 2], "the upload ends at the first bad item"

    assert_same_items(download(m, sitl), good)
    sitl.check_alive()


# -- scripts/fly_mission.py -------------------------------------------------------------------------


def test_fly_mission_script_flies_a_plan_in_order_and_lands(sitl, tmp_path):
    plan = small_plan(tmp_path / "small.plan")
    out = tmp_path / "summary.json"
    p = run_script(
        [plan, "--connect", f"udpout:127.0.0.1:{sitl.port}", "--json", out, "--timeout", f"{wall(60):.0f}"],
        timeout=wall(60, slack=40),
    )
    assert p.returncode == 0, p.stderr
    s = json.loads(out.read_text())
    assert s["ok"] and s["reason"] is None
    assert [r["seq"] for r in s["items_reached"]] == [0, 1, 2, 3, 4]
    assert [r["command"] for r in s["items_reached"]] == [
        "NAV_TAKEOFF",
        "DO_CHANGE_SPEED",
        "NAV_WAYPOINT",
        "NAV_WAYPOINT",
        "NAV_LAND",
    ]
    times = [r["sim_time_s"] for r in s["items_reached"]]
    assert times == sorted(times) and times[0] > 0, times
    assert s["landed"] and s["disarmed"] and s["skipped"] == []
    # 6 m at 4 m/s per leg, 3 m down at the landing speed: well under a minute of simulated time
    assert 5.0 < s["mission_time_sim_s"] < 40.0
    assert s["flight_time_sim_s"] >= s["mission_time_sim_s"] + 1.5, "COM_DISARM_LAND is 2 s after touch-down"
    assert s["speed_factor"] == pytest.approx(SPEED, rel=0.25)
    assert s["path_samples"] > 50 and s["max_path_deviation_m"] < 2.0, "strays from the straight legs"
    assert "items reached: 5 of 5 (in order: 0 1 2 3 4)" in p.stdout
    assert "landed: True, disarmed: True" in p.stdout


def test_fly_mission_script_uploads_waypoints_line_0_and_returns_to_launch(sitl, tmp_path):
    """A PX4-style QGC WPL file (line 0 is the take-off, not a home row) is uploaded whole, as MAVProxy's
    `wp load` does; its NAV_RETURN_TO_LAUNCH hands over to AUTO.RTL, which lands at home and disarms."""
    a = offset(4.0, 4.0)
    rows = [
        (1, 3, 22, 0, 0, 0, "NaN", HOME_LAT, HOME_LON, 3, 1),
        (0, 3, 16, 0, 0, 0, "NaN", f"{a[0]:.8f}", f"{a[1]:.8f}", 3, 1),
        (0, 3, 20, 0, 0, 0, 0, 0, 0, 0, 1),
    ]
    path = write_waypoints(tmp_path / "hop.waypoints", rows)
    p = run_script(
        [path, "--connect", f"udpout:127.0.0.1:{sitl.port}", "--json", tmp_path / "s.json"],
        timeout=wall(90, slack=40),
    )
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "s.json").read_text())
    assert [r["command"] for r in s["items_reached"]] == ["NAV_TAKEOFF", "NAV_WAYPOINT", "NAV_RETURN_TO_LAUNCH"]
    assert s["modes"][:2] == ["MISSION", "RTL"], s["modes"]
    assert s["landed"] and s["disarmed"]

    m = sitl.mavlink()
    got = download(m, sitl)
    assert [g.command for g in got] == [22, 16, 20], "line 0 of the file is item 0 on the vehicle"
    lat, lon = (float(f"{v:.8f}") for v in a)  # as written in the file
    assert (got[1].x, got[1].y) == (int(round(lat * 1e7)), int(round(lon * 1e7)))
    home = recv(m, "GLOBAL_POSITION_INT", 5.0, daemon=sitl)
    n, e = fly_mission.to_local(home.lat * 1e-7, home.lon * 1e-7, (HOME_LAT, HOME_LON))
    assert math.hypot(n, e) < 1.0, f"RTL landed {math.hypot(n, e):.2f} m from home"
    assert abs(home.relative_alt) < 300, "on the ground"


def test_fly_mission_script_reports_a_refused_upload(sitl, tmp_path):
    nan = math.nan
    url = f"udpout:127.0.0.1:{sitl.port}"
    bad_lat = write_plan(
        tmp_path / "bad_lat.plan",
        [simple(22, 3, [0, 0, 0, nan, nan, nan, 3.0]), simple(16, 3, [0, 0, 0, nan, 123.0, HOME_LON, 3.0])],
    )
    p = run_script([bad_lat, "--connect", url, "--json", tmp_path / "a.json"], timeout=60)
    assert p.returncode == 1
    assert "upload refused: MISSION_ACK MAV_MISSION_INVALID_PARAM5_X after item 1" in p.stderr
    assert json.loads((tmp_path / "a.json").read_text())["ok"] is False

    camera = write_plan(
        tmp_path / "camera.plan",
        [simple(22, 3, [0, 0, 0, nan, nan, nan, 3.0]), simple(206, 2, [5.0, 0, 1, 0, 0, 0, 0])],
    )
    p = run_script([camera, "--connect", url], timeout=60)
    assert p.returncode == 1
    assert "MAV_MISSION_UNSUPPORTED" in p.stderr

    p = run_script([tmp_path / "missing.plan", "--connect", url], timeout=60)
    assert p.returncode == 2 and "missing.plan" in p.stderr

    m = sitl.mavlink()
    hb = recv(m, "HEARTBEAT", 5.0, daemon=sitl)
    assert hb is not None and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "a refused upload never arms"


def test_fly_mission_script_lands_a_mission_that_ends_in_the_air(sitl, tmp_path):
    nan = math.nan
    a = offset(0.0, 5.0)
    plan = write_plan(
        tmp_path / "open.plan",
        [simple(22, 3, [0, 0, 0, nan, nan, nan, 3.0]), simple(16, 3, [0, 0, 0, nan, a[0], a[1], 3.0])],
    )
    p = run_script(
        [plan, "--connect", f"udpout:127.0.0.1:{sitl.port}", "--end", "land", "--json", tmp_path / "s.json"],
        timeout=wall(60, slack=40),
    )
    assert p.returncode == 0, p.stderr
    assert "mission done in the air: asking to land" in p.stdout
    s = json.loads((tmp_path / "s.json").read_text())
    assert [r["seq"] for r in s["items_reached"]] == [0, 1] and s["landed"] and s["disarmed"]
    assert "LAND" in s["modes"], s["modes"]

    m = sitl.mavlink()
    here = recv(m, "GLOBAL_POSITION_INT", 5.0, daemon=sitl)
    n, e = fly_mission.to_local(here.lat * 1e-7, here.lon * 1e-7, (HOME_LAT, HOME_LON))
    assert math.hypot(n - 0.0, e - 5.0) < 2.0, f"landed at N {n:.2f} E {e:.2f}, not below the last waypoint"


def test_waypoints_line_0_is_uploaded_unless_it_is_dropped_as_home(tmp_path):
    """Pure file reading (no daemon): a Mission Planner file, whose line 0 is home with command 0, keeps it as a
    NAV_WAYPOINT item 0 (mavwp's reading, and what MAVProxy's `wp load` uploads); --drop-home leaves it out."""
    a = offset(3.0, 0.0)
    rows = [
        (1, 0, 0, 0, 0, 0, 0, HOME_LAT, HOME_LON, HOME_AMSL, 1),
        (0, 3, 22, 0, 0, 0, 0, 0, 0, 3, 1),
        (0, 3, 16, 0, 0, 0, 0, f"{a[0]:.8f}", f"{a[1]:.8f}", 3, 1),
    ]
    path = write_waypoints(tmp_path / "mp.waypoints", rows)
    items, _ = fly_mission.load_mission(path)
    assert [i.command for i in items] == [16, 22, 16]
    assert (items[0].x, items[0].y, items[0].z, items[0].frame) == (HOME_LAT, HOME_LON, HOME_AMSL, 0)
    items, info = fly_mission.load_mission(path, drop_home=True)
    assert [i.command for i in items] == [22, 16]
    assert info["planned_home"] == [HOME_LAT, HOME_LON, HOME_AMSL]


SHIPPED_SPEED = max(SPEED, 10.0)


@pytest.mark.parametrize("name", ["tour.waypoints", "survey.plan"])
def test_fly_mission_script_flies_a_shipped_mission(start_sitl, name):
    path = REPO / "mission" / name
    items, _ = fly_mission.load_mission(path)
    sitl = start_sitl(speed=SHIPPED_SPEED)
    p = run_script(
        [path, "--connect", f"udpout:127.0.0.1:{sitl.port}", "--json", sitl.log_dir / "summary.json"],
        timeout=3.0 * 300 / SHIPPED_SPEED + 60,
    )
    assert p.returncode == 0, p.stderr
    s = json.loads((sitl.log_dir / "summary.json").read_text())
    assert [r["seq"] for r in s["items_reached"]] == list(range(len(items)))
    assert s["landed"] and s["disarmed"]


# -- MAVProxy's `wp load` -----------------------------------------------------------------------------


@pytest.fixture
def mavproxy_console(request, mavproxy_sitl, tmp_path):
    console = start_mavproxy(request, mavproxy_sitl, tmp_path)
    yield console
    console.close()


def test_mavproxy_wp_load_then_mission_mode_flies_it(mavproxy_sitl, mavproxy_console, tmp_path):
    sitl, mp = mavproxy_sitl, mavproxy_console

    def wall(sim_seconds, slack=5.0):
        return wall_at(sim_seconds, slack, MAVPROXY_SPEED)

    a, b = offset(5.0, 0.0), offset(5.0, 5.0)
    rows = [
        (1, 3, 22, 0, 0, 0, 0, HOME_LAT, HOME_LON, 3, 1),
        (0, 3, 16, 0, 0, 0, 0, f"{a[0]:.8f}", f"{a[1]:.8f}", 3, 1),
        (0, 3, 16, 0, 0, 0, 0, f"{b[0]:.8f}", f"{b[1]:.8f}", 3, 1),
        (0, 3, 21, 0, 0, 0, 0, 0, 0, 0, 1),
    ]
    write_waypoints(tmp_path / "square.waypoints", rows)
    m = sitl.mavlink()  # a second ground station on the same link, watching

    mp.expect(r"Detected vehicle 1:1", wall(10, slack=20))
    mp.expect(r"Mode [A-Z]+", wall(10))
    mp.send("wp load square.waypoints")
    mp.expect(r"Loaded 4 waypoints from square.waypoints", 15)
    mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", wall(5, slack=15))

    got = download(m, sitl)
    assert [g.command for g in got] == [22, 16, 16, 21], "MAVProxy uploads line 0 as item 0"
    # MAVProxy converts degrees to degE7 with int(), truncating: within one unit (1e-7 deg, about 1 cm)
    assert abs(got[2].x - b[0] * 1e7) <= 1 and abs(got[2].y - b[1] * 1e7) <= 1, (got[2].x, got[2].y, b)

    # `mode MISSION` would be the command, but for a PX4 vehicle MAVProxy 1.8.74 hands pymavlink's set_mode the
    # (base, main, sub) tuple of mode_mapping_px4 and pymavlink fails to pack it ("required argument is not a float")
    # before anything is sent. DO_SET_MODE with PX4's encoding is what that command means to send:
    # base mode CUSTOM|AUTO|GUIDED|STABILIZE (29), main mode AUTO (4), sub mode MISSION (4).
    mp.send("long DO_SET_MODE 29 4 4")
    mp.expect(r"Mode MISSION", wall(5, slack=10))
    drain(m)
    mp.send("arm throttle")
    mp.expect(r"ARMED", wall(5, slack=10))

    reached = []
    deadline = time.monotonic() + wall(60)
    while 3 not in reached:
        assert time.monotonic() < deadline, f"MISSION_ITEM_REACHED so far: {reached}"
        msg = recv_beating(m, "MISSION_ITEM_REACHED", 1.0, daemon=sitl)
        if msg is not None:
            reached.append(msg.seq)
    assert reached == [0, 1, 2, 3], "each item reached once, in order"

    hb = recv_beating(m, "HEARTBEAT", wall(10), lambda h: not h.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, sitl)
    assert hb is not None, "not disarmed after the landing"
    mp.expect(r"DISARMED", wall(5, slack=10))
    sitl.check_alive()
