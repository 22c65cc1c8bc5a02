"""pymavlink against `supertwist sitl`: identity, the offboard square, stream rates, commands, parameters, bad input."""

import math
import os
import random
import socket
import struct
import subprocess
import sys
import time

import pytest
from conftest import SCRIPTS, SPEED, STARTUP_TIMEOUT_S, command_long, drain, finite, read_param, recv, wall
from pymavlink import mavutil

import offboard_square

mavlink = mavutil.mavlink


# -- (a) identity ----------------------------------------------------------------------------------


def test_heartbeat_says_px4_quadrotor_with_px4_modes(sitl):
    m = sitl.mavlink()
    hb = m.first_heartbeat
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1), "instance 0 is system 1, component 1"
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "starts disarmed"
    assert hb.get_msgbuf()[0] == 0xFD, "MAVLink 2 out"
    modes = m.mode_mapping()
    assert modes is not None and "OFFBOARD" in modes
    assert m.flightmode in modes, f"custom_mode {hb.custom_mode:#x} decodes to {m.flightmode}, not a PX4 mode"


# -- (b) the offboard square -----------------------------------------------------------------------


def test_offboard_square_tracks_within_15_cm_and_lands_disarmed(sitl):
    m = offboard_square.connect(f"udpout:127.0.0.1:{sitl.port}", timeout=STARTUP_TIMEOUT_S)
    try:
        r = offboard_square.fly_square(
            m,
            side=3.0,
            altitude=2.5,
            corner_timeout=wall(15),
            land_timeout=wall(20),
            disarm_timeout=wall(10),
        )
    finally:
        m.close()
    print({k: v for k, v in r.items() if k != "corners"})
    for c in r["corners"]:
        print(c)
    assert all(c["reached"] and c["yaw_reached"] for c in r["corners"]), r["corners"]
    assert r["tracking_samples"] > 100, "too few LOCAL_POSITION_NED / POSITION_TARGET_LOCAL_NED pairs"
    assert r["rms_tracking_error_m"] < 0.15
    assert r["max_hold_error_m"] < 0.15
    assert r["landed"], "EXTENDED_SYS_STATE never said ON_GROUND"
    assert r["disarmed"], "heartbeat still armed after landing"
    assert r["max_setpoint_gap_sim_s"] < r["com_of_loss_t_s"], "setpoint stream paused longer than COM_OF_LOSS_T"
    assert r["speed_factor"] == pytest.approx(SPEED, rel=0.25), "simulated time does not run at --speed"


def test_offboard_square_script_runs_as_a_command(sitl):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    argv = [sys.executable, str(SCRIPTS / "offboard_square.py"), "--connect", f"udpout:127.0.0.1:{sitl.port}"]
    argv += ["--side", "2", "--altitude", "2", "--corner-timeout", f"{wall(15):.0f}", "--speed-check"]
    p = subprocess.run(argv, capture_output=True, text=True, timeout=wall(120, slack=30), env=env)
    print(p.stdout)
    print(p.stderr, file=sys.stderr)
    assert p.returncode == 0
    assert "tracking error" in p.stdout and "landed: True, disarmed: True" in p.stdout


# -- (c) stream rates in simulated time ------------------------------------------------------------


def sim_rates(m, types, sim_seconds, daemon, after_ms=0):
    """Rate of each message type in simulated time (time_boot_ms), over at least `sim_seconds` of it, counting
    only messages stamped after `after_ms`."""
    stamps = {t: [] for t in types}
    deadline = time.monotonic() + wall(sim_seconds)
    while min(len(s) for s in stamps.values()) < 2 or min(s[-1] - s[0] for s in stamps.values()) < sim_seconds * 1000:
        assert time.monotonic() < deadline, f"streams too slow: {({t: len(s) for t, s in stamps.items()})}"
        msg = recv(m, types, 1.0, daemon=daemon)
        if msg is not None and msg.time_boot_ms > after_ms:
            stamps[msg.get_type()].append(msg.time_boot_ms)
    return {t: (len(s) - 1) / ((s[-1] - s[0]) / 1000.0) for t, s in stamps.items()}


def test_stream_rates_in_sim_time_and_set_message_interval(sitl):
    m = sitl.mavlink()
    rates = sim_rates(m, ["ATTITUDE", "LOCAL_POSITION_NED"], 3.0, sitl)
    print("default rates (Hz, simulated):", rates)
    assert rates["ATTITUDE"] == pytest.approx(50.0, rel=0.10)
    assert rates["LOCAL_POSITION_NED"] == pytest.approx(50.0, rel=0.10)

    ack = command_long(m, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (mavlink.MAVLINK_MSG_ID_ATTITUDE, 100_000), daemon=sitl)
    assert ack is not None, "no COMMAND_ACK for SET_MESSAGE_INTERVAL"
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    # Messages received after the ACK were sent after the change; skip 0.2 s more of simulated time.
    first = recv(m, "ATTITUDE", 5.0, daemon=sitl)
    assert first is not None
    rates = sim_rates(m, ["ATTITUDE", "LOCAL_POSITION_NED"], 4.0, sitl, after_ms=first.time_boot_ms + 200)
    print("after SET_MESSAGE_INTERVAL(ATTITUDE, 100 ms):", rates)
    assert rates["ATTITUDE"] == pytest.approx(10.0, rel=0.10)
    assert rates["LOCAL_POSITION_NED"] == pytest.approx(50.0, rel=0.10), "other streams keep their rate"


# -- (d) commands -----------------------------------------------------------------------------------


def test_unknown_command_long_is_unsupported(sitl):
    m = sitl.mavlink()
    ack = command_long(m, 31999, daemon=sitl)
    assert ack is not None, "no COMMAND_ACK for command 31999"
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED


def test_unknown_command_int_is_unsupported(sitl):
    m = sitl.mavlink()
    drain(m)
    m.mav.command_int_send(m.target_system, m.target_component, mavlink.MAV_FRAME_GLOBAL, 31999, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = recv(m, "COMMAND_ACK", 5.0, lambda a: a.command == 31999, sitl)
    assert ack is not None, "no COMMAND_ACK for COMMAND_INT 31999"
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED


def test_takeoff_while_disarmed_is_refused(sitl):
    m = sitl.mavlink()
    ack = command_long(m, mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, 2.5), daemon=sitl)
    assert ack is not None, "no COMMAND_ACK for NAV_TAKEOFF"
    assert ack.result in (mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED)


def test_command_for_another_system_is_ignored(sitl):
    m = sitl.mavlink()
    drain(m)
    m.mav.command_long_send(m.target_system + 41, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
    assert recv(m, "COMMAND_ACK", 2.0, lambda a: a.command == 31999, sitl) is None
    # ...while target 0 (broadcast) is ours
    m.mav.command_long_send(0, 0, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
    assert recv(m, "COMMAND_ACK", 5.0, lambda a: a.command == 31999, sitl) is not None


# -- (e) parameters ----------------------------------------------------------------------------------


def test_param_read_and_out_of_range_set(sitl):
    m = sitl.mavlink()
    p = read_param(m, "MIS_TAKEOFF_ALT", daemon=sitl)
    assert p is not None, "no PARAM_VALUE for MIS_TAKEOFF_ALT"
    assert p.param_type == mavlink.MAV_PARAM_TYPE_REAL32
    assert finite(p.param_value) and p.param_value > 0
    assert p.param_count > 0 and 0 <= p.param_index < p.param_count

    before = read_param(m, "COM_OF_LOSS_T", daemon=sitl)
    assert before is not None, "no PARAM_VALUE for COM_OF_LOSS_T"
    assert before.param_value == pytest.approx(1.0), "PX4's default COM_OF_LOSS_T is 1 s"

    drain(m)
    m.mav.param_set_send(m.target_system, m.target_component, b"COM_OF_LOSS_T", -5.0, mavlink.MAV_PARAM_TYPE_REAL32)
    answer, texts = None, []
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and (answer is None or not texts):
        msg = recv(m, ["PARAM_VALUE", "STATUSTEXT"], 0.5, daemon=sitl)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
        elif msg.param_id == "COM_OF_LOSS_T" and answer is None:
            answer = msg
    assert answer is not None, "PARAM_SET out of range got no PARAM_VALUE"
    assert answer.param_value == pytest.approx(before.param_value), "refused value must leave the old one in force"
    assert texts, "no STATUSTEXT saying why the value was refused"
    print("STATUSTEXT:", texts)
    again = read_param(m, "COM_OF_LOSS_T", daemon=sitl)
    assert again is not None and again.param_value == pytest.approx(before.param_value)

    # an in-range set is taken
    drain(m)
    m.mav.param_set_send(m.target_system, m.target_component, b"MIS_TAKEOFF_ALT", 3.0, mavlink.MAV_PARAM_TYPE_REAL32)
    ok = recv(m, "PARAM_VALUE", 5.0, lambda v: v.param_id == "MIS_TAKEOFF_ALT", sitl)
    assert ok is not None and ok.param_value == pytest.approx(3.0)


# -- (f) bad input ------------------------------------------------------------------------------------


def _v2_frame(msgid, payload, seq=0, sysid=255, compid=190, crc=b"\x00\x00"):
    return struct.pack("<BBBBBBB", 0xFD, len(payload), 0, 0, seq, sysid, compid) + msgid.to_bytes(3, "little") + payload + crc


def garbage_datagrams(m):
    rng = random.Random(1234)
    good = m.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(m.mav)
    good_cmd = m.mav.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(m.mav)
    out = [b"", b"\xfd", b"\xfe", b"\xfd\xff", good[:5], good[:-1], good_cmd[:-3]]
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    out.append(bytes(bad_crc))
    bad_cmd = bytearray(good_cmd)  # an ARM command with a wrong CRC must not arm
    bad_cmd[-2] ^= 0x55
    out.append(bytes(bad_cmd))
    out.append(_v2_frame(0xFFFFFE, b"\x01\x02\x03\x04"))  # unknown message id
    out.append(struct.pack("<BBBBBBB", 0xFD, 255, 0, 0, 0, 255, 190) + b"\x4c\x00\x00" + b"\x00" * 10)  # claims 255 B
    out.append(struct.pack("<BBBBBBB", 0xFD, 9, 0x01, 0, 0, 255, 190) + b"\x00\x00\x00" + b"\x00" * 11)  # signed, no sig
    out.append(b"\xfe\x09\x00\xff\xbe\x00" + b"\x00" * 5)  # MAVLink 1 heartbeat, truncated
    out += [bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 600))) for _ in range(60)]
    out += [b"\xfd" * 300, b"\xfe" * 300, bytes(rng.getrandbits(8) for _ in range(65000))]
    return out


def test_garbage_does_not_kill_the_daemon(sitl):
    m = sitl.mavlink()
    datagrams = garbage_datagrams(m)
    # from a stranger...
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for d in datagrams:
            s.sendto(d, ("127.0.0.1", sitl.port))
    # ...and from a known peer, also as garbage glued to a good frame in one datagram
    good = m.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(m.mav)
    for d in datagrams:
        m.write(d)
        m.write(d + good)
    sitl.check_alive()
    drain(m)

    # still alive and still talking: fresh heartbeats, answers, telemetry
    t0 = time.monotonic()
    beats = 0
    while beats < 2:
        assert time.monotonic() - t0 < wall(4), "heartbeats stopped after garbage"
        if recv(m, "HEARTBEAT", 1.0, daemon=sitl) is not None:
            beats += 1
    assert read_param(m, "MIS_TAKEOFF_ALT", daemon=sitl) is not None, "no PARAM_VALUE after garbage"
    assert recv(m, "ATTITUDE", 2.0, daemon=sitl) is not None
    hb = recv(m, "HEARTBEAT", wall(2), daemon=sitl)
    assert hb is not None and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "a corrupted ARM command armed it"
    sitl.check_alive()


# -- records -------------------------------------------------------------------------------------------


def test_tlog_is_written_and_readable(sitl):
    m = sitl.mavlink()
    assert read_param(m, "MIS_TAKEOFF_ALT", daemon=sitl) is not None
    assert sitl.stop() == 0
    tlogs = sorted(sitl.log_dir.rglob("*.tlog"))
    assert tlogs, f"no .tlog under {sitl.log_dir}: {sorted(p.name for p in sitl.log_dir.rglob('*'))}"
    log = mavutil.mavlink_connection(str(tlogs[0]))
    seen = set()
    while True:
        msg = log.recv_match()
        if msg is None:
            break
        seen.add(msg.get_type())
    assert {"HEARTBEAT", "PARAM_REQUEST_READ", "PARAM_VALUE"} <= seen, f"tlog holds {sorted(seen)}"
