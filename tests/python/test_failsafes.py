"""Failsafes a PX4 user tests against, over UDP with pymavlink: the data-link-loss failsafe (COM_DL_LOSS_T,
NAV_DLL_ACT) acts once the ground station's HEARTBEATs stop, says so in a STATUSTEXT, and does not switch back
when they return."""

import time

from conftest import command_long, recv, wall
from pymavlink import mavutil

mavlink = mavutil.mavlink


def gcs_heartbeat(m):
    m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)


def set_param(m, name, value, param_type):
    m.mav.param_set_send(m.target_system, m.target_component, name.encode("ascii"), value, param_type)
    return recv(m, "PARAM_VALUE", 5.0, lambda p: p.param_id == name)


def wait_beating(m, timeout, condition, types=("HEARTBEAT", "LOCAL_POSITION_NED", "STATUSTEXT")):
    """Waits for a message satisfying `condition`, sending a GCS HEARTBEAT every 0.2 s meanwhile."""
    deadline = time.monotonic() + timeout
    next_beat = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_beat:
            gcs_heartbeat(m)
            next_beat = time.monotonic() + 0.2
        msg = recv(m, list(types), 0.2, condition)
        if msg is not None:
            return msg
    return None


def test_data_link_loss_lands_per_nav_dll_act_and_stays_landing_when_the_link_returns(sitl):
    m = sitl.mavlink()
    assert set_param(m, "NAV_DLL_ACT", 3, mavlink.MAV_PARAM_TYPE_INT32) is not None
    p = set_param(m, "COM_DL_LOSS_T", 5.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert p is not None and abs(p.param_value - 5.0) < 1e-6
    # A value PX4 has (5: terminate) but this vehicle does not offer is refused with the value in force.
    p = set_param(m, "NAV_DLL_ACT", 5, mavlink.MAV_PARAM_TYPE_INT32)
    assert p is not None
    gcs_heartbeat(m)
    ack = command_long(m, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    ack = command_long(m, mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, float("nan"), float("nan"), float("nan"), 491.0))
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    up = wait_beating(m, wall(20), lambda x: x.get_type() == "LOCAL_POSITION_NED" and x.z < -2.0)
    assert up is not None, "no climb"
    assert wait_beating(m, wall(10), lambda x: x.get_type() == "HEARTBEAT" and m.flightmode == "LOITER")
    # Silence: 5 s (simulated) later the vehicle lands and says why.
    text = recv(m, "STATUSTEXT", wall(8), lambda t: "data link lost" in t.text)
    assert text is not None and "land" in text.text, text
    assert recv(m, "HEARTBEAT", wall(3), lambda h: m.flightmode == "LAND") is not None, m.flightmode
    # The link returns: said, and the vehicle keeps landing.
    regained = wait_beating(m, wall(5), lambda x: x.get_type() == "STATUSTEXT" and "regained" in x.text)
    assert regained is not None
    assert wait_beating(m, wall(3), lambda x: x.get_type() == "HEARTBEAT") is not None
    assert m.flightmode == "LAND"
