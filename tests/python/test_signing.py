"""MAVLink 2 signing against `supertwist sitl`: pymavlink sets a key with SETUP_SIGNING and flies the offboard square
signed; with a key, unsigned commands, parameter sets and mission uploads are ignored while an unsigned HEARTBEAT is
still answered; a replayed frame, a frame signed with another key, one from more than a minute in the future and an
unsigned SETUP_SIGNING are rejected and counted while the vehicle flies on; MAVProxy's `signing setup` and `signing
key` work; a key file open to others stops start-up with status 2.

"Ignored" is shown without waiting for a silence: after the frame that must be ignored, a signed REQUEST_MESSAGE goes
out on the same link, and its COMMAND_ACK comes after any answer the first frame would have had (the daemon handles a
link's frames in order). An observer with no key of its own reads everything the daemon sends (pymavlink checks
signatures only when it has a key).
"""

import os
import re
import subprocess
import time

import pytest
from conftest import MAVPROXY_SPEED, STARTUP_TIMEOUT_S, daemon_binary, drain, read_param, recv, wall
from conftest import wall as wall_at
from pymavlink import mavutil
from test_mavproxy import start_mavproxy

import offboard_square

mavlink = mavutil.mavlink

KEY = bytes(range(32))
OTHER_KEY = bytes([0xA5] * 32)
EPOCH_2015 = 1420070400
MINUTE = 60 * 100_000  # signing timestamps count 10 µs


def signing_now():
    """The signing timestamp of the wall clock now (10 µs units since 2015-01-01)."""
    return int((time.time() - EPOCH_2015) * 1e5)


def key_file(tmp_path, key=KEY, mode=0o600, name="signing.key"):
    path = tmp_path / name
    path.write_text(key.hex() + "\n")
    os.chmod(path, mode)
    return path


def forge(msg, key, timestamp, link_id=0, src=(250, 190)):
    """`msg` packed and signed with `key` at `timestamp`, as a ground station with that key would send it."""
    mav = mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    return msg.pack(mav)


def arm_msg(arm=1, force=0):
    return mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, force, 0, 0, 0, 0, 0)


def signed_peer(daemon, key=KEY, source_system=255):
    m = daemon.mavlink(source_system=source_system)
    m.setup_signing(key, sign_outgoing=True)
    return m


def until_barrier(signed, observer, daemon, timeout=None):
    """Sends a signed REQUEST_MESSAGE (AUTOPILOT_VERSION) and returns every message the observer read before its
    COMMAND_ACK: the answers to whatever was sent before it."""
    timeout = timeout or wall(2, slack=10, speed=daemon.speed)
    ping(observer)
    signed.mav.command_long_send(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    seen = []
    deadline = time.monotonic() + timeout
    while True:
        daemon.check_alive()
        assert time.monotonic() < deadline, "no COMMAND_ACK for the signed REQUEST_MESSAGE: signed frames not accepted"
        msg = observer.recv_match(blocking=True, timeout=0.25)
        if msg is None or msg.get_srcSystem() != 1:
            continue
        if msg.get_type() == "COMMAND_ACK" and msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            return seen
        seen.append(msg)


def watch(m):
    """Keeps every STATUSTEXT `m` reads from now on, whoever reads it, so that `wait_text` finds a text that came
    while another wait was reading (the rejection summary comes within a second of the rejections, in any order with
    the answers around it)."""
    m.texts = []
    m.message_hooks.append(lambda _m, msg: m.texts.append(msg.text) if msg.get_type() == "STATUSTEXT" else None)
    return m


def ping(m):
    """A GCS HEARTBEAT, so that `m` stays a peer of the link (a peer silent for 10 s is no longer sent to)."""
    m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def wait_text(m, pattern, timeout, daemon):
    rx = re.compile(pattern)
    ping(m)
    kept = getattr(m, "texts", None)
    if kept is not None:
        deadline = time.monotonic() + timeout
        while not any(rx.search(t) for t in kept):
            assert time.monotonic() < deadline, f"no STATUSTEXT matching /{pattern}/ in {kept}"
            daemon.check_alive()
            m.recv_match(blocking=True, timeout=0.25)
        return next(t for t in kept if rx.search(t))
    msg = recv(m, "STATUSTEXT", timeout, lambda t: rx.search(t.text) is not None, daemon)
    assert msg is not None, f"no STATUSTEXT matching /{pattern}/"
    return msg.text


def exit_summary(daemon):
    """The daemon's signing summary line, after it stopped: the counters by name."""
    assert daemon.stop() == 0
    line = re.search(r"signing: (\d+) signed frames accepted; rejected (\d+): (.*)", daemon.stderr())
    assert line, "no signing summary in the daemon's log"
    counts = {"signed": int(line.group(1)), "rejected": int(line.group(2))}
    for n, name in re.findall(r"(\d+) ([a-z ]+?)(?:,|;|$)", line.group(3)):
        counts[name.strip()] = int(n)
    return counts


def test_pymavlink_sets_a_key_and_flies_the_offboard_square_signed(sitl):
    m = offboard_square.connect(f"udpout:127.0.0.1:{sitl.port}", timeout=STARTUP_TIMEOUT_S)
    try:
        m.mav.setup_signing_send(m.target_system, m.target_component, list(KEY), signing_now())
        wait_text(m, r"key set", wall(2, slack=10), sitl)
        m.setup_signing(KEY, sign_outgoing=True)
        hb = recv(m, "HEARTBEAT", wall(3), None, sitl)
        assert hb is not None and hb.get_signed(), "the daemon's frames are not signed (or not with our key)"
        r = offboard_square.fly_square(
            m, side=3.0, altitude=2.5, corner_timeout=wall(15), land_timeout=wall(20), disarm_timeout=wall(10)
        )
    finally:
        m.close()
    assert all(c["reached"] and c["yaw_reached"] for c in r["corners"]), r["corners"]
    assert r["rms_tracking_error_m"] < 0.15
    assert r["landed"] and r["disarmed"]
    counts = exit_summary(sitl)
    assert counts["signed"] > 100, counts
    assert counts["accepted"] == 1, counts
    assert counts.get("unsigned", 0) == 0 and counts.get("bad signature", 0) == 0, counts


def test_with_a_key_unsigned_commands_params_and_missions_are_ignored_but_a_heartbeat_is_answered(start_sitl, tmp_path):
    d = start_sitl(extra_args=["--signing-key", str(key_file(tmp_path))])
    # An unsigned peer is heard from its HEARTBEAT alone: the daemon streams to it.
    observer = watch(d.mavlink(source_system=251))
    assert recv(observer, "ATTITUDE", wall(2), None, d) is not None
    signed = signed_peer(d)
    before = read_param(signed, "MIS_TAKEOFF_ALT", daemon=d)
    assert before is not None, "no PARAM_VALUE for a signed PARAM_REQUEST_READ"
    new_value = before.param_value + 1.5
    drain(observer)

    observer.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    observer.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", new_value, mavlink.MAV_PARAM_TYPE_REAL32)
    observer.mav.mission_count_send(1, 1, 2, mavlink.MAV_MISSION_TYPE_MISSION)
    seen = until_barrier(signed, observer, d)
    assert not [x for x in seen if x.get_type() == "COMMAND_ACK"], "an unsigned COMMAND_LONG was answered"
    assert not [x for x in seen if x.get_type() == "PARAM_VALUE" and x.param_id == "MIS_TAKEOFF_ALT"]
    assert not [x for x in seen if x.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT")]
    assert not [x for x in seen if x.get_type() == "HEARTBEAT" and x.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED]
    after = read_param(signed, "MIS_TAKEOFF_ALT", daemon=d)
    assert after.param_value == pytest.approx(before.param_value), "an unsigned PARAM_SET changed a parameter"
    # The same PARAM_SET signed is honoured.
    signed.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", new_value, mavlink.MAV_PARAM_TYPE_REAL32)
    want = lambda p: p.param_id == "MIS_TAKEOFF_ALT" and p.param_value == pytest.approx(new_value)  # noqa: E731
    assert recv(observer, "PARAM_VALUE", wall(2, slack=10), want, d) is not None, "a signed PARAM_SET was not honoured"
    wait_text(observer, r"Signing: rejected \d+: .*unsigned", wall(2, slack=10), d)
    counts = exit_summary(d)
    assert counts["unsigned"] >= 3, counts


def test_replayed_foreign_and_future_frames_are_rejected_counted_and_the_vehicle_flies_on(start_sitl, tmp_path):
    d = start_sitl(extra_args=["--signing-key", str(key_file(tmp_path))])
    observer = watch(d.mavlink(source_system=251))
    signed = signed_peer(d)
    gcs = lambda: signed.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)  # noqa: E731
    gcs()
    signed.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = recv(observer, "COMMAND_ACK", wall(2, slack=10), lambda a: a.command == 400, d)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    nan = float("nan")
    signed.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, nan, nan, nan, 491.0)
    ping(observer)
    up = recv(observer, "LOCAL_POSITION_NED", wall(20), lambda p: p.z < -1.5, d)
    assert up is not None, "no climb"

    # A captured signed frame (a GET_HOME_POSITION, sent once and answered) replayed: rejected.
    home = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
    captured = forge(home, KEY, signing_now(), src=(249, 190))
    observer.write(captured)
    seen = until_barrier(signed, observer, d)
    assert [x for x in seen if x.get_type() == "COMMAND_ACK" and x.command == 410], "the original was not answered"

    observer.write(captured)  # the replay
    observer.write(forge(arm_msg(0, 21196), OTHER_KEY, signing_now()))  # another key
    observer.write(forge(arm_msg(0, 21196), KEY, signing_now() + 2 * MINUTE, src=(248, 190)))  # the future
    observer.mav.setup_signing_send(1, 1, list(OTHER_KEY), signing_now())  # unsigned SETUP_SIGNING
    seen = until_barrier(signed, observer, d)
    acks = [x.command for x in seen if x.get_type() == "COMMAND_ACK"]
    assert 410 not in acks and 400 not in acks, f"a rejected frame was answered: {acks}"
    text = wait_text(observer, r"Signing: rejected", wall(2, slack=10), d)
    assert "replay" in text or "bad signature" in text or "future" in text, text
    refused = [x for x in seen if x.get_type() == "STATUSTEXT" and "SETUP_SIGNING refused" in x.text]
    assert refused and "not signed" in refused[0].text, [x.text for x in seen if x.get_type() == "STATUSTEXT"]

    # Still flying, still armed, and the key in force is still ours: a signed command is still honoured.
    hb = recv(observer, "HEARTBEAT", wall(2), None, d)
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "the vehicle was disarmed"
    pos = recv(observer, "LOCAL_POSITION_NED", wall(2), None, d)
    assert pos.z < -1.0, f"the vehicle came down: z = {pos.z:.2f} m"
    # A signed SETUP_SIGNING while armed is refused too.
    signed.mav.setup_signing_send(1, 1, list(OTHER_KEY), signing_now())
    wait_text(observer, r"SETUP_SIGNING refused: vehicle armed", wall(2, slack=10), d)
    signed.mav.command_long_send(1, 1, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, nan, nan, nan, nan)
    ack = recv(observer, "COMMAND_ACK", wall(2, slack=10), lambda a: a.command == mavlink.MAV_CMD_NAV_LAND, d)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    counts = exit_summary(d)
    assert counts["replay"] >= 1 and counts["bad signature"] >= 1 and counts["future"] >= 1, counts
    assert counts["refused"] >= 2, counts


def test_mavproxy_signing_setup_and_signing_key(request, mavproxy_sitl, tmp_path):
    sitl = mavproxy_sitl

    def wall(sim_seconds, slack=5.0):
        return wall_at(sim_seconds, slack, MAVPROXY_SPEED)

    observer = watch(sitl.mavlink(source_system=251))
    (tmp_path / "first").mkdir()
    (tmp_path / "second").mkdir()
    first = start_mavproxy(request, sitl, tmp_path / "first")
    try:
        first.expect(r"Detected vehicle 1:1", wall(10, slack=20))
        first.send("signing setup supertwist-test")
        first.expect(r"Setup signing key", wall(2, slack=10))
        wait_text(observer, r"key set", wall(2, slack=10), sitl)
        first.send("param fetch MIS_TAKEOFF_ALT")
        first.expect(r"MIS_TAKEOFF_ALT = ", wall(5, slack=15))
        ping(observer)
        first.send("param set MIS_TAKEOFF_ALT 3.5")
        got = recv(observer, "PARAM_VALUE", wall(5, slack=15), lambda p: p.param_id == "MIS_TAKEOFF_ALT"
                   and p.param_value == pytest.approx(3.5), sitl)
        assert got is not None, "MAVProxy's signed PARAM_SET was not honoured"
    finally:
        first.close()
    import hashlib

    key = hashlib.sha256(b"supertwist-test").digest()
    second = start_mavproxy(request, sitl, tmp_path / "second")
    try:
        second.expect(r"Detected vehicle 1:1", wall(10, slack=20))
        second.send("signing key supertwist-test")
        second.expect(r"Setup signing key", wall(2, slack=10))
        second.send("param fetch MIS_TAKEOFF_ALT")
        second.expect(r"MIS_TAKEOFF_ALT = ", wall(5, slack=15))
        ping(observer)
        second.send("param set MIS_TAKEOFF_ALT 4.5")
        got = recv(observer, "PARAM_VALUE", wall(5, slack=15), lambda p: p.param_id == "MIS_TAKEOFF_ALT"
                   and p.param_value == pytest.approx(4.5), sitl)
        assert got is not None, "MAVProxy with `signing key` was not honoured"
    finally:
        second.close()
    # pymavlink with the passphrase's key is honoured; without it, not.
    signed = signed_peer(sitl, key)
    assert read_param(signed, "MIS_TAKEOFF_ALT", daemon=sitl).param_value == pytest.approx(4.5)
    drain(observer)
    observer.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 5.5, mavlink.MAV_PARAM_TYPE_REAL32)
    seen = until_barrier(signed, observer, sitl)
    assert not [x for x in seen if x.get_type() == "PARAM_VALUE" and x.param_value == pytest.approx(5.5)]


@pytest.mark.parametrize(
    "mode, contents, expected",
    [
        (0o644, KEY.hex() + "\n", "group or others"),
        (0o600, "not a key\n", "64 hexadecimal"),
    ],
)
def test_a_bad_key_file_stops_start_up_with_status_2_and_writes_nothing(tmp_path, mode, contents, expected):
    path = tmp_path / "bad.key"
    path.write_text(contents)
    os.chmod(path, mode)
    logs = tmp_path / "logs"
    r = subprocess.run(
        [str(daemon_binary()), "sitl", "--mavlink", "udpin:127.0.0.1:0", "--log-dir", str(logs), "--signing-key",
         str(path)],
        capture_output=True, text=True, timeout=30, cwd=tmp_path,
    )
    assert r.returncode == 2, r
    assert str(path) in r.stderr and expected in r.stderr, r.stderr
    assert not logs.exists(), "something was written before the key was checked"
    assert path.read_text() == contents


def test_a_key_set_with_setup_signing_is_kept_in_the_data_directory_and_a_restart_cannot_be_replayed_into(tmp_path):
    from conftest import Daemon, free_udp_port

    data = tmp_path / "data"
    first = Daemon("first", tmp_path / "first", free_udp_port(), extra_args=["--data-dir", str(data)])
    try:
        m = first.mavlink()
        m.mav.setup_signing_send(1, 1, list(KEY), signing_now())
        wait_text(m, r"key set", wall(2, slack=10), first)
        m.setup_signing(KEY, sign_outgoing=True)
        hb = recv(m, "HEARTBEAT", wall(3), lambda h: h.get_signed(), first)
        assert hb is not None, "no signed HEARTBEAT after SETUP_SIGNING"
        last_before = m.mav.signing.timestamp
        # A signed frame captured on the way: a GET_HOME_POSITION, answered now, replayed after the restart.
        home = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
        captured = forge(home, KEY, signing_now(), src=(249, 190))
        m.write(captured)
        ack = recv(m, "COMMAND_ACK", wall(2), lambda a: a.command == mavlink.MAV_CMD_GET_HOME_POSITION, first)
        assert ack is not None, "the captured frame was not accepted the first time"
    finally:
        assert first.stop() == 0, first.describe()
    key_state = data / "signing.state"
    assert key_state.is_file(), sorted(p.name for p in data.iterdir())
    assert key_state.stat().st_mode & 0o077 == 0, oct(key_state.stat().st_mode)

    second = Daemon("second", tmp_path / "second", free_udp_port(), extra_args=["--data-dir", str(data)])
    try:
        signed = signed_peer(second)
        hb = recv(signed, "HEARTBEAT", wall(3), lambda h: h.get_signed(), second)
        assert hb is not None, "after the restart the daemon's frames are not signed with the stored key"
        # pymavlink's timestamp follows the daemon's accepted frames: ours went on from where they were.
        assert signed.mav.signing.timestamp > last_before
        observer = second.mavlink(source_system=251)
        drain(observer)
        observer.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        seen = until_barrier(signed, observer, second)
        assert not [x for x in seen if x.get_type() == "COMMAND_ACK"], "an unsigned COMMAND_LONG was answered"
        # The frame captured before the restart, replayed within the minute the guide allows a new stream:
        # refused, since it is not above the timestamp saved at shutdown.
        observer.write(captured)
        seen = until_barrier(signed, observer, second)
        assert not [x for x in seen if x.get_type() == "COMMAND_ACK"], "a frame from before the restart was replayed"
    finally:
        counts = exit_summary(second)
    assert counts["replay"] == 1, counts
