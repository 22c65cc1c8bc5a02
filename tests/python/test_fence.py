"""Geofence and rally points against `supertwist sitl` from pymavlink: MISSION_ITEM_INT with `mission_type` FENCE and
RALLY sent directly (pymavlink's mavwp has no fence functions for them), downloaded back as sent, a bad vertex count
refused, and a breach of GF_MAX_VER_DIST during a take-off holding (AUTO.LOITER) with a STATUSTEXT saying so."""

import math
import time

from conftest import download_plan, drain, recv
from pymavlink import mavutil

from test_missions import offset

mavlink = mavutil.mavlink

FENCE = mavlink.MAV_MISSION_TYPE_FENCE
RALLY = mavlink.MAV_MISSION_TYPE_RALLY
HOME_AMSL = 488.0
LOITER = (4 << 16) | (3 << 24)  # PX4's AUTO.LOITER custom_mode


def e7(deg):
    return int(round(deg * 1e7))


def item(m, seq, command, p1, lat, lon, z, plan, frame=mavlink.MAV_FRAME_GLOBAL):
    return mavlink.MAVLink_mission_item_int_message(
        m.target_system, m.target_component, seq, frame, command, 0, 1, p1, 0, 0, 0, e7(lat), e7(lon), z, plan
    )


def square_fence(m, half_m):
    """An inclusion square of half-side `half_m` around home and an exclusion circle of 4 m 8 m north of it."""
    corners = [offset(-half_m, -half_m), offset(-half_m, half_m), offset(half_m, half_m), offset(half_m, -half_m)]
    v = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    items = [item(m, i, v, 4, lat, lon, 0, FENCE) for i, (lat, lon) in enumerate(corners)]
    lat, lon = offset(8.0, 0.0)
    items.append(item(m, 4, mavlink.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 4.0, lat, lon, 0, FENCE))
    return items


def upload(m, items, plan, daemon, timeout=10.0):
    """MISSION_COUNT then each requested item, all of type `plan`; returns the MISSION_ACK, whose type must match."""
    drain(m)
    m.mav.mission_count_send(m.target_system, m.target_component, len(items), plan)
    ours = m.mav.srcSystem
    deadline = time.monotonic() + timeout
    while True:
        msg = recv(m, ["MISSION_REQUEST_INT", "MISSION_ACK"], deadline - time.monotonic(),
                   lambda x: x.target_system == ours, daemon)
        assert msg is not None, "upload stalled"
        assert msg.mission_type == plan, msg
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        m.mav.send(items[msg.seq])


FIELDS = ("seq", "frame", "command", "param1", "param2", "param3", "param4", "x", "y", "z", "mission_type")


def assert_same(got, want):
    assert len(got) == len(want)
    for g, w in zip(got, want):
        for f in FIELDS:
            assert getattr(g, f) == getattr(w, f), (f, g, w)


def test_fence_and_rally_round_trip_and_a_breach_holds(sitl):
    m = sitl.mavlink()
    fence = square_fence(m, 20.0)
    assert upload(m, fence, FENCE, sitl) == mavlink.MAV_MISSION_ACCEPTED
    rel = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    rally = [
        item(m, 0, mavlink.MAV_CMD_NAV_RALLY_POINT, 0, *offset(15.0, 0.0), 10.0, RALLY, frame=rel),
        item(m, 1, mavlink.MAV_CMD_NAV_RALLY_POINT, 0, *offset(0.0, -15.0), 10.0, RALLY, frame=rel),
    ]
    assert upload(m, rally, RALLY, sitl) == mavlink.MAV_MISSION_ACCEPTED
    assert_same(download_plan(m, FENCE, sitl), fence)
    assert_same(download_plan(m, RALLY, sitl), rally)

    # A polygon vertex with another vertex count: INVALID_PARAM1, and the stored fence stays.
    bad = list(fence)
    bad[2] = item(m, 2, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 5, *offset(20.0, 20.0), 0, FENCE)
    assert upload(m, bad, FENCE, sitl) == mavlink.MAV_MISSION_INVALID_PARAM1
    # A vertex at NaN latitude (degE7 cannot carry NaN; the float MISSION_ITEM can): INVALID_PARAM5_X.
    drain(m)
    m.mav.mission_count_send(m.target_system, m.target_component, 1, FENCE)
    assert recv(m, "MISSION_REQUEST_INT", 3.0, lambda x: x.mission_type == FENCE, sitl) is not None
    m.mav.mission_item_send(m.target_system, m.target_component, 0, mavlink.MAV_FRAME_GLOBAL,
                            mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0, 1, 30.0, 0, 0, 0,
                            math.nan, 8.545594, 0, FENCE)
    ack = recv(m, "MISSION_ACK", 3.0, lambda x: x.mission_type == FENCE, sitl)
    assert ack is not None and ack.type == mavlink.MAV_MISSION_INVALID_PARAM5_X, ack
    assert_same(download_plan(m, FENCE, sitl), fence)

    # A breach: GF_MAX_VER_DIST 3 m and a take-off to 6 m: GF_ACTION 2 holds at about 3 m.
    drain(m)
    m.mav.param_set_send(m.target_system, m.target_component, b"GF_MAX_VER_DIST", 3.0, mavlink.MAV_PARAM_TYPE_REAL32)
    p = recv(m, "PARAM_VALUE", 5.0, lambda x: x.param_id == "GF_MAX_VER_DIST", sitl)
    assert p is not None and p.param_value == 3.0, p
    drain(m)
    m.mav.command_long_send(m.target_system, m.target_component, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                            1, 0, 0, 0, 0, 0, 0)
    ack = recv(m, "COMMAND_ACK", 5.0, lambda a: a.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM, sitl)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    m.mav.command_long_send(m.target_system, m.target_component, mavlink.MAV_CMD_NAV_TAKEOFF, 0,
                            0, 0, 0, math.nan, math.nan, math.nan, HOME_AMSL + 6.0)
    first = recv(m, "STATUSTEXT", 60.0, lambda s: "geofence breached" in s.text, sitl)
    assert first is not None, "no breach STATUSTEXT"
    # A STATUSTEXT carries 50 characters: the rest of the sentence follows in the next chunks of its id.
    text = first.text
    while not text.endswith("hold"):
        more = recv(m, "STATUSTEXT", 2.0, lambda s: s.id == first.id and s.id != 0, sitl)
        assert more is not None, f"the breach text ends early: {text!r}"
        text += more.text
    assert "GF_MAX_VER_DIST" in text, text
    hb = recv(m, "HEARTBEAT", 5.0, lambda h: h.custom_mode == LOITER, sitl)
    assert hb is not None, "not holding after the breach"
    # It holds where it can stop (a climb at 3 m/s brakes over about 2 m), short of the take-off altitude, and one
    # breach only.
    deadline = time.monotonic() + 3.0
    highest = 0.0
    while time.monotonic() < deadline:
        msg = recv(m, ["LOCAL_POSITION_NED", "STATUSTEXT"], 1.0, None, sitl)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            assert "geofence breached" not in msg.text, "a second breach while holding"
        else:
            highest = max(highest, -msg.z)
    assert 3.0 < highest < 5.5, highest
    sitl.check_alive()
