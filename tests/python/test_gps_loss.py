"""GPS lost in hover, as a pymavlink client sees it (issue 18): after EKF2_NOAID_TOUT no LOCAL_POSITION_NED or
GLOBAL_POSITION_INT claims a position the vehicle does not have, ESTIMATOR_STATUS's flags say so (and, 10 s after
the last fix, that the fake position holds the estimate), SYS_STATUS's GPS health goes, the vehicle lands, and the
estimate, which ODOMETRY carries throughout, stays where the vehicle really is (SIM_STATE's ground truth) instead of
flying off on the map. GPS back: the position is valid again, reset to the fix."""

import math
import time

from conftest import command_long, recv, wall
from pymavlink import mavutil

mavlink = mavutil.mavlink

HORIZONTAL = mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_POS_HORIZ_REL | mavlink.ESTIMATOR_POS_HORIZ_ABS
PREDICTED = mavlink.ESTIMATOR_PRED_POS_HORIZ_REL | mavlink.ESTIMATOR_PRED_POS_HORIZ_ABS
NOAID_TOUT_S = 5.0  # EKF2_NOAID_TOUT
GPS_DATA_TIMEOUT_S = 10.0  # EKF2 1.14's "GPS data stopped"
NOAID_NOISE_M = 10.0  # EKF2_NOAID_NOISE
EARTH_RADIUS_M = 6371000.0


def set_param(m, name, value, param_type):
    m.mav.param_set_send(m.target_system, m.target_component, name.encode("ascii"), value, param_type)
    return recv(m, "PARAM_VALUE", 5.0, lambda p: p.param_id == name)


def inject_gps(m, kind, daemon):
    ack = command_long(m, mavlink.MAV_CMD_INJECT_FAILURE, (mavlink.FAILURE_UNIT_SENSOR_GPS, kind, 0), daemon=daemon)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack


def north_east(lat_e7, lon_e7, home):
    """A position (degE7) north and east of `home` (HOME_POSITION), metres, in the local frame (small distances)."""
    d_lat = math.radians((lat_e7 - home.latitude) * 1e-7)
    d_lon = math.radians((lon_e7 - home.longitude) * 1e-7)
    east = EARTH_RADIUS_M * d_lon * math.cos(math.radians(home.latitude * 1e-7))
    return home.x + EARTH_RADIUS_M * d_lat, home.y + east


class Record:
    """Every message of interest, in arrival order, each ODOMETRY paired with the SIM_STATE of its tick."""

    def __init__(self):
        self.positions = []  # (t, type, msg) for LOCAL_POSITION_NED and GLOBAL_POSITION_INT
        self.estimator = []  # (t, ESTIMATOR_STATUS)
        self.odometry = []  # (t, ODOMETRY, SIM_STATE)
        self.sys_status = []  # SYS_STATUS
        self.texts = []
        self.truth = None

    def collect(self, m, daemon, until, stop=None):
        """Records until simulated time `until` (s) has been seen, or `stop(msg)` is true; returns that message."""
        types = ["LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ESTIMATOR_STATUS", "ODOMETRY", "SIM_STATE", "SYS_STATUS",
                 "STATUSTEXT", "HEARTBEAT"]
        deadline = time.monotonic() + wall(30)
        while time.monotonic() < deadline:
            msg = recv(m, types, 1.0, None, daemon)
            if msg is None:
                continue
            kind = msg.get_type()
            if kind in ("LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"):
                self.positions.append((msg.time_boot_ms * 1e-3, kind, msg))
            elif kind == "ESTIMATOR_STATUS":
                self.estimator.append((msg.time_usec * 1e-6, msg))
                if until is not None and msg.time_usec * 1e-6 >= until:
                    return msg
            elif kind == "SIM_STATE":
                self.truth = msg
            elif kind == "ODOMETRY" and self.truth is not None:
                self.odometry.append((msg.time_usec * 1e-6, msg, self.truth))
            elif kind == "SYS_STATUS":
                self.sys_status.append(msg)
            elif kind == "STATUSTEXT":
                self.texts.append(msg.text)
            if stop is not None and stop(msg):
                return msg
        raise AssertionError(f"simulated time {until} s never came")


def test_gps_off_in_hover_claims_no_position_keeps_the_estimate_bounded_and_comes_back(sitl):
    m = sitl.mavlink()
    assert set_param(m, "SYS_FAILURE_EN", 1, mavlink.MAV_PARAM_TYPE_INT32) is not None
    for msg_id in (mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS, mavlink.MAVLINK_MSG_ID_ODOMETRY,
                   mavlink.MAVLINK_MSG_ID_SIM_STATE):
        ack = command_long(m, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 100_000), daemon=sitl)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, (msg_id, ack)
    ack = command_long(m, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,), daemon=sitl)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    nan = float("nan")
    ack = command_long(m, mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, nan, nan, nan, 498.0), daemon=sitl)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
    assert recv(m, "LOCAL_POSITION_NED", wall(25), lambda p: p.z < -9.7, sitl) is not None, "no climb to 10 m"
    assert recv(m, "HEARTBEAT", wall(10), lambda h: m.flightmode == "LOITER", sitl) is not None
    m.mav.command_long_send(m.target_system, m.target_component, mavlink.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0,
                            0, 0)
    home = recv(m, "HOME_POSITION", 5.0, None, sitl)
    assert home is not None
    es = recv(m, "ESTIMATOR_STATUS", 5.0, None, sitl)
    assert es is not None and es.flags & HORIZONTAL == HORIZONTAL and es.flags & PREDICTED == PREDICTED, es
    assert es.pos_horiz_ratio < 1.0 and 0.0 < es.pos_horiz_accuracy < 1.0, es

    inject_gps(m, mavlink.FAILURE_TYPE_OFF, sitl)
    rec = Record()
    first = rec.collect(m, sitl, until=None, stop=lambda x: x.get_type() == "ESTIMATOR_STATUS")
    # The loss happened at or before this message's time: a bound from above on it.
    t_loss = first.time_usec * 1e-6
    rec.collect(m, sitl, until=t_loss + GPS_DATA_TIMEOUT_S + 6.0)

    # Valid until EKF2_NOAID_TOUT after the last fix, and not a message after.
    valid = [t for t, _, _ in rec.positions if t_loss + 0.5 < t < t_loss + NOAID_TOUT_S - 0.5]
    assert len(valid) > 10, "positions are reported while the estimate is still valid"
    late = [(t, kind) for t, kind, _ in rec.positions if t > t_loss + NOAID_TOUT_S + 0.02]
    assert late == [], f"position messages after the timeout: {late[:5]}"
    for t, e in rec.estimator:
        if t < t_loss + NOAID_TOUT_S - 0.5:
            assert e.flags & HORIZONTAL == HORIZONTAL, (t - t_loss, e)
        if t > t_loss + NOAID_TOUT_S + 0.05:
            assert e.flags & HORIZONTAL == 0, (t - t_loss, e)
            assert e.flags & mavlink.ESTIMATOR_ATTITUDE and e.flags & mavlink.ESTIMATOR_POS_VERT_ABS, e
        if t > t_loss + GPS_DATA_TIMEOUT_S + 0.05:
            assert e.flags & PREDICTED == 0 and e.flags & mavlink.ESTIMATOR_CONST_POS_MODE, (t - t_loss, e)
            assert e.pos_horiz_accuracy <= NOAID_NOISE_M * math.sqrt(2) + 0.1, e
    assert not rec.sys_status[-1].onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_SENSOR_GPS
    assert any("position lost" in t for t in rec.texts), rec.texts
    assert m.flightmode == "LAND", m.flightmode

    # The estimate (ODOMETRY) against the truth (SIM_STATE): it moves with the vehicle and stays with it, within the
    # fake position's 3 sigma gate (EKF2_NOAID_NOISE), where before the fake position it dead-reckoned 444 m in 30 s.
    # (As flown here, a few metres: the 10 s of dead reckoning before GPS fusion stops.)
    t0, o0, s0 = rec.odometry[0]
    true0 = north_east(s0.lat_int, s0.lon_int, home)
    worst = 0.0
    for t, o, s in rec.odometry:
        n, e = north_east(s.lat_int, s.lon_int, home)
        drift_error = math.hypot((o.x - o0.x) - (n - true0[0]), (o.y - o0.y) - (e - true0[1]))
        worst = max(worst, drift_error)
        assert drift_error < 3 * NOAID_NOISE_M, (t - t_loss, drift_error)
    print(f"the estimate drifted {worst:.2f} m from the vehicle in {t - t0:.1f} s without GPS")
    last_odometry = rec.odometry[-1][1]
    assert last_odometry.pose_covariance[0] <= NOAID_NOISE_M**2 + 1.0, last_odometry.pose_covariance

    # GPS back: the position is valid again at once, reset to the fix, and agrees with the truth.
    inject_gps(m, mavlink.FAILURE_TYPE_OK, sitl)
    back = recv(m, "LOCAL_POSITION_NED", wall(3), None, sitl)
    assert back is not None, "no LOCAL_POSITION_NED once GPS is back"
    truth = recv(m, "SIM_STATE", 2.0, None, sitl)
    n, e = north_east(truth.lat_int, truth.lon_int, home)
    assert math.hypot(back.x - n, back.y - e) < 1.0, (back, n, e)
    es = recv(m, "ESTIMATOR_STATUS", 3.0, lambda x: x.flags & HORIZONTAL == HORIZONTAL, sitl)
    assert es is not None and es.flags & PREDICTED == PREDICTED, es
    assert recv(m, "GLOBAL_POSITION_INT", 2.0, None, sitl) is not None
