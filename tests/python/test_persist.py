"""`supertwist sitl --data-dir`: parameters, mission, fence and rally survive a restart; SIGKILL at random points of a
burst of PARAM_SETs and mission uploads leaves every state file whole, holding one of the states sent; SIGTERM in the
middle of an upload leaves every file whole; refused files and unusable directories stop start-up with status 2,
named, and the files are left byte for byte as they were.

The state files are read here with their own checksum (`read_state`), independently of the daemon's reader."""

import hashlib
import random
import signal
import struct
import subprocess
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from conftest import STARTUP_TIMEOUT_S, Daemon, download_plan, drain, free_udp_port, read_param, recv, daemon_binary
from test_missions import offset

mavlink = mavutil.mavlink

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
FILES = ("params.state", "mission.state", "fence.state", "rally.state")
REL = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def e7(deg):
    return int(round(deg * 1e7))


# -- the state files, read independently --------------------------------------------------------------------------


def read_state(path):
    """(header dict, body lines) of a state file; raises AssertionError if it is not whole and consistent."""
    data = Path(path).read_bytes()
    assert data.endswith(b"\n"), f"{path}: does not end with a newline"
    content, _, last = data[:-1].rpartition(b"\n")
    content += b"\n"
    assert last.startswith(b"sha256 "), f"{path}: no checksum line at its end"
    assert last[7:].decode() == hashlib.sha256(content).hexdigest(), f"{path}: checksum mismatch"
    lines = content.decode().split("\n")[:-1]
    assert lines[0] == "supertwist-state 1", lines[0]
    header = dict(line.split(" ", 1) for line in lines[1:5])
    assert lines[5] == "", lines[5]
    assert header["file"] == Path(path).name.removesuffix(".state"), header
    return header, lines[6:]


def state_params(path):
    _, body = read_state(path)
    return {name: f32(float(value)) for name, value in (line.split(" ") for line in body)}


def state_items(path):
    """The items as (command, frame, lat e7, lon e7, z) tuples."""
    _, body = read_state(path)
    assert body[0] == f"count {len(body) - 1}", body[0]
    out = []
    for line in body[1:]:
        w = line.split(" ")
        out.append((int(w[0]), int(w[1]), e7(float(w[6])), e7(float(w[7])), f32(float(w[8]))))
    return out


def write_state(path, kind, airframe, body, version=None):
    """A state file as the daemon writes it (for files it must refuse whose checksum is right)."""
    lines = [
        "supertwist-state 1",
        f"file {kind}",
        f"written-by supertwist {version}",
        airframe[0],
        airframe[1],
        "",
    ]
    content = ("\n".join(lines) + "\n" + body).encode()
    Path(path).write_bytes(content + b"sha256 " + hashlib.sha256(content).hexdigest().encode() + b"\n")


# -- MAVLink helpers ----------------------------------------------------------------------------------------------


def item(m, seq, command, p1, lat, lon, z, plan, frame=REL):
    return mavlink.MAVLink_mission_item_int_message(
        m.target_system, m.target_component, seq, frame, command, 0, 1, p1, 0, 0, 0, e7(lat), e7(lon), z, plan
    )


def waypoints(m, n, tag):
    """A mission of `n` waypoints whose first one's place encodes `tag` (so that each mission sent is told apart)."""
    items = []
    for i in range(n):
        lat, lon = offset(5.0 + i + tag * 0.01, 3.0)
        items.append(item(m, i, mavlink.MAV_CMD_NAV_WAYPOINT, 0, lat, lon, 10.0 + i, MISSION))
    return items


def as_tuples(items):
    return [(i.command, i.frame, i.x, i.y, f32(i.z)) for i in items]


def upload(m, items, plan, daemon, timeout=10.0, stop_after=None):
    """MISSION_COUNT then each requested item; returns the MISSION_ACK's type. With `stop_after`, returns None once
    that many items were sent (the upload left unfinished)."""
    drain(m, 0.2)
    m.mav.mission_count_send(m.target_system, m.target_component, len(items), plan)
    ours = m.mav.srcSystem
    deadline = time.monotonic() + timeout
    sent = 0
    while True:
        msg = recv(m, ["MISSION_REQUEST_INT", "MISSION_ACK"], deadline - time.monotonic(),
                   lambda x: x.target_system == ours and x.mission_type == plan, daemon)
        assert msg is not None, "upload stalled"
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        if stop_after is not None and sent >= stop_after:
            return None
        m.mav.send(items[msg.seq])
        sent += 1


def set_param(m, name, value, daemon, timeout=5.0):
    m.mav.param_set_send(m.target_system, m.target_component, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
    return recv(m, "PARAM_VALUE", timeout, lambda p: p.param_id == name, daemon)


def start(tmp, name, data_dir, extra=()):
    d = Daemon(name, tmp / name, free_udp_port(), extra_args=["--data-dir", str(data_dir), *extra])
    return d


# -- restart ------------------------------------------------------------------------------------------------------


def test_params_mission_fence_and_rally_survive_a_restart(tmp_path):
    data = tmp_path / "data"
    d = start(tmp_path, "first", data)
    try:
        m = d.mavlink()
        got = set_param(m, "MPC_XY_VEL_MAX", 7.5, d)
        assert got is not None and got.param_value == 7.5
        mission = waypoints(m, 3, 1)
        assert upload(m, mission, MISSION, d) == mavlink.MAV_MISSION_ACCEPTED
        lat, lon = offset(0.0, 0.0)
        fence = [item(m, 0, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 80.0, lat, lon, 0, FENCE,
                      frame=mavlink.MAV_FRAME_GLOBAL)]
        assert upload(m, fence, FENCE, d) == mavlink.MAV_MISSION_ACCEPTED
        lat, lon = offset(10.0, -10.0)
        rally = [item(m, 0, mavlink.MAV_CMD_NAV_RALLY_POINT, 0, lat, lon, 15.0, RALLY)]
        assert upload(m, rally, RALLY, d) == mavlink.MAV_MISSION_ACCEPTED
    finally:
        assert d.stop() == 0, d.describe()
    assert "durable after the change" in d.stderr(), d.stderr()
    # Only the parameter set away from its default is kept, as PX4 keeps it.
    assert state_params(data / "params.state") == {"MPC_XY_VEL_MAX": 7.5}
    assert sorted(p.name for p in data.iterdir()) == ["LOCK", *sorted(FILES)]

    d = start(tmp_path, "second", data)
    try:
        m = d.mavlink()
        assert read_param(m, "MPC_XY_VEL_MAX", daemon=d).param_value == 7.5
        for plan, sent in ((MISSION, mission), (FENCE, fence), (RALLY, rally)):
            assert as_tuples(download_plan(m, plan, d)) == as_tuples(sent), plan
        # A parameter set back to its default leaves the file.
        assert set_param(m, "MPC_XY_VEL_MAX", 12.0, d).param_value == 12.0
    finally:
        assert d.stop() == 0, d.describe()
    assert state_params(data / "params.state") == {}


def test_mission_clear_all_is_kept(tmp_path):
    data = tmp_path / "data"
    d = start(tmp_path, "first", data)
    try:
        m = d.mavlink()
        assert upload(m, waypoints(m, 2, 0), MISSION, d) == mavlink.MAV_MISSION_ACCEPTED
        drain(m, 0.2)
        m.mav.mission_clear_all_send(m.target_system, m.target_component, MISSION)
        ack = recv(m, "MISSION_ACK", 5.0, lambda a: a.mission_type == MISSION, d)
        assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
    finally:
        assert d.stop() == 0, d.describe()
    assert state_items(data / "mission.state") == []


# -- SIGKILL in a burst -------------------------------------------------------------------------------------------


def test_sigkill_during_a_burst_leaves_every_file_old_or_new_and_whole(tmp_path):
    """Seeded: each round starts the daemon on the same directory, checks what it finds, sends PARAM_SETs and mission
    uploads as fast as they are answered, and SIGKILLs it after a random delay."""
    rng = random.Random(11)
    data = tmp_path / "data"
    sent_params = [None]  # None: the parameter at its default (no file, or not in it)
    sent_missions = [None]  # None: no mission file
    found_params = found_mission = None
    rounds = 8
    for r in range(rounds):
        d = start(tmp_path, f"round{r}", data)
        try:
            m = d.mavlink()  # it started: nothing it wrote was refused
            if found_params is not None:
                got = read_param(m, "MPC_XY_VEL_MAX", daemon=d)
                assert got is not None and f32(got.param_value) == found_params.get("MPC_XY_VEL_MAX", 12.0)
            killer = threading.Timer(rng.uniform(0.2, 2.0), d.proc.kill)
            killer.start()
            n = 0
            try:
                while d.proc.poll() is None and n < 1999:
                    n += 1
                    value = f32(1.0 + (r * 2000 + n) * 0.001)  # below MPC_XY_VEL_MAX's 20 for 8 rounds
                    sent_params.append(value)
                    set_param(m, "MPC_XY_VEL_MAX", value, d, timeout=1.0)
                    if n % 3 == 0:
                        mission = waypoints(m, 1 + n % 7, r * 2000 + n)
                        sent_missions.append(as_tuples(mission))
                        upload(m, mission, MISSION, d, timeout=2.0)
            except (AssertionError, OSError, ConnectionError):
                pass  # the daemon died in the middle: that is the point
            killer.join()
            d.proc.wait(timeout=10)
            assert d.proc.returncode == -signal.SIGKILL, d.describe(3000)
        finally:
            d.stop()
        # Every file present is whole and holds one of the states sent, no older than what the last round found.
        params_path, mission_path = data / "params.state", data / "mission.state"
        params = state_params(params_path) if params_path.exists() else {}
        value = params.get("MPC_XY_VEL_MAX")
        assert value in sent_params, (value, sent_params[-5:])
        if found_params is not None and "MPC_XY_VEL_MAX" in found_params:
            assert value is not None and value >= found_params["MPC_XY_VEL_MAX"]
        mission = state_items(mission_path) if mission_path.exists() else None
        assert mission in sent_missions, mission
        if found_mission is not None:
            assert sent_missions.index(mission) >= sent_missions.index(found_mission)
        for name in FILES[2:]:
            assert not (data / name).exists()
        found_params, found_mission = params, mission
        print(f"round {r}: killed after {n} PARAM_SETs; found MPC_XY_VEL_MAX = {value}, "
              f"mission of {len(mission) if mission else 0} items")
    # The burst reached the files: the last rounds found states beyond the first.
    assert found_params.get("MPC_XY_VEL_MAX") is not None


# -- SIGTERM in an upload -----------------------------------------------------------------------------------------


def test_sigterm_during_a_mission_upload_leaves_every_file_whole(tmp_path):
    data = tmp_path / "data"
    d = start(tmp_path, "first", data)
    try:
        m = d.mavlink()
        first = waypoints(m, 4, 0)
        assert upload(m, first, MISSION, d) == mavlink.MAV_MISSION_ACCEPTED
        assert set_param(m, "MPC_XY_VEL_MAX", 9.0, d).param_value == 9.0
        second = waypoints(m, 40, 1)
        assert upload(m, second, MISSION, d, stop_after=20) is None
        d.proc.send_signal(signal.SIGTERM)
        d.proc.wait(timeout=10)
        assert d.proc.returncode == 0, d.describe()
    finally:
        d.stop()
    # The upload never completed: the stored mission is the first one, whole.
    assert state_items(data / "mission.state") == as_tuples(first)
    assert state_params(data / "params.state") == {"MPC_XY_VEL_MAX": 9.0}
    assert not list(data.glob(".*.tmp"))


# -- refusals -----------------------------------------------------------------------------------------------------


def run_refused(tmp_path, data, extra=()):
    """Starts the daemon on `data` expecting it to refuse: returns its stderr."""
    argv = [str(daemon_binary()), "sitl", "--speed", "4", "--mavlink", f"udpin:127.0.0.1:{free_udp_port()}",
            "--data-dir", str(data), *extra]
    p = subprocess.run(argv, cwd=tmp_path, stdin=subprocess.DEVNULL, capture_output=True, timeout=STARTUP_TIMEOUT_S)
    assert p.returncode == 2, (p.returncode, p.stderr.decode())
    return p.stderr.decode()


@pytest.fixture
def saved(tmp_path):
    """A data directory holding a params and a mission file, written by the daemon."""
    data = tmp_path / "data"
    d = start(tmp_path, "writer", data)
    try:
        m = d.mavlink()
        assert set_param(m, "MPC_XY_VEL_MAX", 7.5, d).param_value == 7.5
        assert upload(m, waypoints(m, 2, 0), MISSION, d) == mavlink.MAV_MISSION_ACCEPTED
    finally:
        assert d.stop() == 0
    return data


def test_a_corrupt_or_truncated_file_is_refused_and_left_as_it_is(tmp_path, saved):
    path = saved / "params.state"
    good = path.read_bytes()
    corrupt = bytearray(good)
    corrupt[len(good) // 2] ^= 0x04
    path.write_bytes(bytes(corrupt))
    err = run_refused(tmp_path, saved)
    assert "params.state" in err and "corrupt" in err, err
    assert path.read_bytes() == bytes(corrupt)
    path.write_bytes(good)

    mission = saved / "mission.state"
    whole = mission.read_bytes()
    mission.write_bytes(whole[: len(whole) - 30])
    err = run_refused(tmp_path, saved)
    assert "mission.state" in err and "truncated" in err, err
    assert mission.read_bytes() == whole[: len(whole) - 30]


def test_another_version_airframe_or_an_unknown_parameter_is_refused(tmp_path, saved):
    path = saved / "params.state"
    header, _ = read_state(path)
    airframe = (f"airframe {header['airframe']}", f"airframe-sha256 {header['airframe-sha256']}")
    version = header["written-by"].split(" ")[1]

    write_state(path, "params", airframe, "MPC_XY_VEL_MAX 7.5\n", version="0.0.1")
    before = path.read_bytes()
    err = run_refused(tmp_path, saved)
    assert "params.state" in err and "written by supertwist 0.0.1" in err, err
    assert path.read_bytes() == before

    write_state(path, "params", airframe, "NO_SUCH_PARAM 1\n", version=version)
    before = path.read_bytes()
    err = run_refused(tmp_path, saved)
    assert "params.state" in err and "unknown parameter NO_SUCH_PARAM" in err, err
    assert path.read_bytes() == before

    write_state(path, "params", airframe, "MPC_XY_VEL_MAX 99\n", version=version)
    err = run_refused(tmp_path, saved)
    assert "params.state" in err and "MPC_XY_VEL_MAX" in err, err

    write_state(path, "params", airframe, "MPC_XY_VEL_MAX 7.5\n", version=version)
    repo = Path(__file__).resolve().parents[2]
    before = {p.name: p.read_bytes() for p in saved.iterdir()}
    err = run_refused(tmp_path, saved, ["--airframe", str(repo / "sitl" / "paper.toml")])
    assert "params.state" in err and "written for airframe" in err, err
    assert {p.name: p.read_bytes() for p in saved.iterdir()} == before


def test_a_directory_in_use_or_unusable_is_refused_by_name(tmp_path):
    data = tmp_path / "data"
    d = start(tmp_path, "holder", data)
    try:
        d.mavlink()
        err = run_refused(tmp_path, data)
        assert str(data) in err and "in use by another daemon" in err, err
    finally:
        assert d.stop() == 0
    not_a_dir = tmp_path / "a-file"
    not_a_dir.write_bytes(b"x")
    err = run_refused(tmp_path, not_a_dir)
    assert str(not_a_dir) in err, err
    # A directory no one may write (the kernel's /proc refuses even root).
    err = run_refused(tmp_path, Path("/proc/1"))
    assert "/proc/1" in err, err
