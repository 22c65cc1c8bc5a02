#!/usr/bin/env python3
"""Fly a square in OFFBOARD mode with pymavlink, the way a PX4 SITL user would.

    python3 scripts/offboard_square.py                        # PX4's API link: listens on 127.0.0.1:14540
    python3 scripts/offboard_square.py --connect udpout:127.0.0.1:14580 --side 5 --altitude 3

Needs only pymavlink (`pip install pymavlink`). It works the same against `supertwist sitl` and PX4 SITL.

What it does: connects and waits for the autopilot's HEARTBEAT; streams SET_POSITION_TARGET_LOCAL_NED
(position + yaw, frame LOCAL_NED) from a background thread before asking for OFFBOARD, as PX4 requires;
switches to OFFBOARD and waits until the heartbeat says so; arms; climbs to --altitude above the start point;
flies a square of side --side, holding at each corner until within --tolerance (or a timeout) and turning 90°
in yaw there; lands with MAV_CMD_NAV_LAND; waits for EXTENDED_SYS_STATE to say ON_GROUND and for the
heartbeat's armed bit to clear (disarming itself if the autopilot does not auto-disarm); prints the tracking
error. The tracking error is LOCAL_POSITION_NED minus POSITION_TARGET_LOCAL_NED (the reference the controller
is tracking), paired by time_boot_ms, over the square; the hold error at each corner is also printed.

The setpoint stream is paced in wall time, but the autopilot's setpoint-loss failsafe (COM_OF_LOSS_T) counts
simulated time, so a simulator running faster than real time sees fewer setpoints per simulated second. The
stream therefore measures the simulation speed from time_boot_ms and sends at least --min-sim-rate setpoints per
simulated second (and never fewer than --rate per wall second). --speed-check prints that measured speed and the
largest gap between two setpoints in simulated time, and fails the run if that gap exceeded half of COM_OF_LOSS_T.

Exit status: 0 when the square was flown and the vehicle landed and disarmed; 1 otherwise.
"""

import argparse
import collections
import math
import os
import socket
import sys
import threading
import time

# MAVLink 2 for what we send (the autopilot accepts 1 and 2; PX4 speaks 2).
os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

DEFAULT_URL = "udpin:127.0.0.1:14540"

# Position and yaw used; velocity, acceleration and yaw rate ignored.
TYPE_MASK_POSITION_YAW = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)

FORCE_DISARM_MAGIC = 21196


class FlightError(RuntimeError):
    """A step of the flight did not happen within its timeout."""


def wrap_pi(angle):
    return math.atan2(math.sin(angle), math.cos(angle))


def _is_autopilot_heartbeat(msg):
    return (
        msg is not None
        and msg.get_type() == "HEARTBEAT"
        and msg.type != mavlink.MAV_TYPE_GCS
        and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
    )


def connect(url=DEFAULT_URL, timeout=30.0, source_system=255, source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER):
    """Open `url` (any pymavlink URL) and wait for an autopilot HEARTBEAT; returns the pymavlink connection.

    For `udpout:` (and tcp) URLs the autopilot learns of us from what we send, so a GCS heartbeat goes out
    every 0.5 s until the autopilot's arrives. Raises FlightError after `timeout` wall seconds.
    """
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
        if _is_autopilot_heartbeat(msg):
            master.target_system = msg.get_srcSystem()
            master.target_component = msg.get_srcComponent()
            return master


class _Streamer(threading.Thread):
    """Sends the current setpoint at a wall rate that stays >= min_sim_rate per simulated second, plus a GCS
    heartbeat at 1 Hz. The speed estimate comes from the main thread (time_boot_ms vs wall clock)."""

    def __init__(self, vehicle, rate_hz, min_sim_rate_hz, max_rate_hz=500.0):
        super().__init__(name="setpoint-stream", daemon=True)
        self.v = vehicle
        self.rate_hz = rate_hz
        self.min_sim_rate_hz = min_sim_rate_hz
        self.max_rate_hz = max_rate_hz
        self.setpoint = None  # (x, y, z, yaw) NED, rad
        self.streaming = threading.Event()
        self.stopping = threading.Event()
        self.sent = 0
        self.max_gap_wall_s = 0.0
        self.max_gap_sim_s = 0.0
        self._last_send = None

    def period(self):
        rate = max(self.rate_hz, self.min_sim_rate_hz * max(self.v.speed_factor, 1e-3))
        return 1.0 / min(rate, self.max_rate_hz)

    def run(self):
        next_beat = time.monotonic()
        while not self.stopping.is_set():
            now = time.monotonic()
            if now >= next_beat:
                self.v.send(lambda m: m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0))
                next_beat = now + 1.0
            sp = self.setpoint
            if self.streaming.is_set() and sp is not None:
                self._send_setpoint(sp)
                if self._last_send is not None:
                    gap = now - self._last_send
                    self.max_gap_wall_s = max(self.max_gap_wall_s, gap)
                    self.max_gap_sim_s = max(self.max_gap_sim_s, gap * self.v.speed_factor)
                self._last_send = now
                self.sent += 1
            else:
                self._last_send = None
            self.stopping.wait(self.period())

    def _send_setpoint(self, sp):
        x, y, z, yaw = sp
        v = self.v
        v.send(
            lambda m: m.mav.set_position_target_local_ned_send(
                v.last_time_boot_ms & 0xFFFFFFFF,
                m.target_system,
                m.target_component,
                mavlink.MAV_FRAME_LOCAL_NED,
                TYPE_MASK_POSITION_YAW,
                x, y, z,
                0.0, 0.0, 0.0,
                0.0, 0.0, 0.0,
                yaw, 0.0,
            )
        )


class Vehicle:
    """The state a flight needs, kept current by `pump()` from every message the autopilot sends."""

    def __init__(self, master, log=print):
        self.m = master
        self.log = log
        self._lock = threading.Lock()
        self.sysid = master.target_system
        self.compid = master.target_component or 1
        self.pos = None  # (x, y, z)
        self.vel = None
        self.pos_t_ms = None
        self.yaw = None
        self.landed_state = None
        self.acks = {}  # command -> (result, monotonic time)
        self.params = {}  # name -> (value, monotonic time)
        self.statustext = []
        self.last_time_boot_ms = 0
        self.speed_factor = 1.0
        self.speed_known = False
        self._speed_window = collections.deque()
        self.watch_offboard = False  # while set, leaving OFFBOARD aborts the waits (left_offboard says for what)
        self.left_offboard = None
        self.recording = False
        self.pos_samples = []  # (t_ms, x, y, z)
        self.target_samples = []  # (t_ms, x, y, z)

    # -- sending ---------------------------------------------------------------------------------
    def send(self, fn):
        with self._lock:
            fn(self.m)

    def command_long(self, command, params=(0, 0, 0, 0, 0, 0, 0), timeout=3.0, retries=3):
        """Send COMMAND_LONG and wait for its COMMAND_ACK; returns the MAV_RESULT, or None if none came."""
        p = list(params) + [0.0] * (7 - len(params))
        for confirmation in range(retries):
            sent_at = time.monotonic()
            self.send(lambda m: m.mav.command_long_send(self.sysid, self.compid, command, confirmation, *p))
            deadline = sent_at + timeout
            while True:
                ok = self.pump(lambda: command in self.acks and self.acks[command][1] >= sent_at, deadline - time.monotonic())
                if not ok:
                    break
                result = self.acks[command][0]
                if result == mavlink.MAV_RESULT_IN_PROGRESS:
                    self.acks.pop(command, None)
                    continue
                return result
        return None

    def read_param(self, name, timeout=3.0):
        sent_at = time.monotonic()
        self.send(lambda m: m.mav.param_request_read_send(self.sysid, self.compid, name.encode("ascii"), -1))
        if self.pump(lambda: name in self.params and self.params[name][1] >= sent_at, timeout):
            return self.params[name][0]
        return None

    # -- receiving -------------------------------------------------------------------------------
    def pump(self, predicate, timeout):
        """Process incoming messages until predicate() is true (returns True) or `timeout` wall seconds pass."""
        deadline = time.monotonic() + max(timeout, 0.0)
        while True:
            if predicate():
                return True
            if self.left_offboard is not None:
                return False
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            msg = self.m.recv_match(blocking=True, timeout=min(remaining, 0.1))
            if msg is not None:
                self._handle(msg)

    def _handle(self, msg):
        if msg.get_srcSystem() != self.sysid or msg.get_srcComponent() != self.compid:
            return
        t = msg.get_type()
        if t == "HEARTBEAT":
            if self.watch_offboard and self.left_offboard is None and self.m.flightmode != "OFFBOARD":
                self.left_offboard = self.m.flightmode
        elif t == "LOCAL_POSITION_NED":
            self.pos = (msg.x, msg.y, msg.z)
            self.vel = (msg.vx, msg.vy, msg.vz)
            self.pos_t_ms = msg.time_boot_ms
            self._note_time(msg.time_boot_ms)
            if self.recording:
                self.pos_samples.append((msg.time_boot_ms, msg.x, msg.y, msg.z))
        elif t == "POSITION_TARGET_LOCAL_NED":
            if self.recording and all(math.isfinite(v) for v in (msg.x, msg.y, msg.z)):
                self.target_samples.append((msg.time_boot_ms, msg.x, msg.y, msg.z))
        elif t == "ATTITUDE":
            self.yaw = msg.yaw
            self._note_time(msg.time_boot_ms)
        elif t == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif t == "COMMAND_ACK":
            self.acks[msg.command] = (msg.result, time.monotonic())
        elif t == "PARAM_VALUE":
            self.params[msg.param_id] = (msg.param_value, time.monotonic())
        elif t == "STATUSTEXT":
            self.statustext.append(msg.text)
            self.log(f"  autopilot: {msg.text}")

    def _note_time(self, t_ms):
        """Track simulated time and its ratio to wall time over the last ~2 wall seconds."""
        now = time.monotonic()
        if t_ms < self.last_time_boot_ms:
            self._speed_window.clear()  # autopilot restarted
        self.last_time_boot_ms = t_ms
        w = self._speed_window
        w.append((now, t_ms))
        while len(w) > 2 and now - w[0][0] > 2.0:
            w.popleft()
        if len(w) >= 2 and w[-1][0] - w[0][0] > 0.25:
            self.speed_factor = max((w[-1][1] - w[0][1]) / 1000.0 / (w[-1][0] - w[0][0]), 1e-3)
            self.speed_known = True

    # -- state -----------------------------------------------------------------------------------
    @property
    def flightmode(self):
        return self.m.flightmode

    @property
    def armed(self):
        return bool(self.m.motors_armed())

    def distance_to(self, x, y, z):
        if self.pos is None:
            return math.inf
        return math.dist(self.pos, (x, y, z))


def tracking_error(pos_samples, target_samples):
    """RMS and max of |position − target|, each position sample paired with the target at the same
    time_boot_ms (linear interpolation between the two nearest target samples when there is no exact match)."""
    import bisect

    tgt = sorted(target_samples)
    times = [s[0] for s in tgt]
    sq = []
    for t, x, y, z in pos_samples:
        i = bisect.bisect_left(times, t)
        if i < len(times) and times[i] == t:
            tx, ty, tz = tgt[i][1:]
        elif 0 < i < len(times):
            (t0, *a), (t1, *b) = tgt[i - 1], tgt[i]
            if t1 - t0 > 100:  # a hole in the target stream: do not interpolate across it
                continue
            f = (t - t0) / (t1 - t0)
            tx, ty, tz = (a[k] + f * (b[k] - a[k]) for k in range(3))
        else:
            continue
        sq.append((x - tx) ** 2 + (y - ty) ** 2 + (z - tz) ** 2)
    if not sq:
        return None, None, 0
    return math.sqrt(sum(sq) / len(sq)), math.sqrt(max(sq)), len(sq)


# Streams the flight does not read; --trim-streams turns them off on our link so that Python keeps up at high --speed.
UNUSED_STREAMS = {
    "ATTITUDE_QUATERNION": 31,
    "GLOBAL_POSITION_INT": 33,
    "ATTITUDE_TARGET": 83,
    "SERVO_OUTPUT_RAW": 36,
    "VFR_HUD": 74,
    "GPS_RAW_INT": 24,
    "ESC_STATUS": 291,
    "ACTUATOR_OUTPUT_STATUS": 375,
}


def fly_square(
    master,
    side=5.0,
    altitude=3.0,
    tolerance=0.15,
    yaw_tolerance_deg=5.0,
    corner_timeout=30.0,
    land_timeout=60.0,
    disarm_timeout=10.0,
    rate_hz=20.0,
    min_sim_rate_hz=10.0,
    trim_streams=False,
    log=print,
):
    """Fly the square on a connected `master` (from `connect`). Timeouts are wall seconds.

    Returns a dict: rms_tracking_error_m, max_tracking_error_m, tracking_samples (position − reference over
    the square), corners (per corner: reached, hold_error_m, yaw_reached), rms_hold_error_m,
    max_hold_error_m, landed, disarmed, auto_disarmed, speed_factor (simulated s per wall s),
    setpoints_sent, max_setpoint_gap_sim_s, max_setpoint_gap_wall_s, com_of_loss_t_s.
    Raises FlightError when a step that the rest depends on (position, OFFBOARD, arming) does not happen.
    """
    v = Vehicle(master, log=log)
    # The setpoint thread must get the GIL promptly while this one parses telemetry.
    switch_interval = sys.getswitchinterval()
    sys.setswitchinterval(min(switch_interval, 0.001))
    streamer = _Streamer(v, rate_hz=rate_hz, min_sim_rate_hz=min_sim_rate_hz)
    streamer.start()
    result = {"landed": False, "disarmed": False, "auto_disarmed": False, "corners": []}
    armed_by_us = False

    def check_offboard():
        if v.left_offboard is not None:
            raise FlightError(
                f"vehicle left OFFBOARD for {v.left_offboard} (setpoint-loss failsafe? largest setpoint gap "
                f"{streamer.max_gap_wall_s:.3f} s wall, ≈{streamer.max_gap_sim_s:.3f} s simulated)"
            )
    try:
        if not v.pump(lambda: v.pos is not None and v.yaw is not None and v.speed_known, 10.0):
            raise FlightError("no LOCAL_POSITION_NED / ATTITUDE from the autopilot")
        if trim_streams:
            for msg_id in UNUSED_STREAMS.values():
                v.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, -1), retries=1)
        com_of_loss_t = v.read_param("COM_OF_LOSS_T")
        result["com_of_loss_t_s"] = com_of_loss_t if com_of_loss_t is not None else 1.0
        x0, y0, z0 = v.pos
        yaw = v.yaw
        z = z0 - altitude
        log(f"start at N {x0:.2f} E {y0:.2f} D {z0:.2f}, yaw {math.degrees(yaw):.0f}°; speed ×{v.speed_factor:.1f}")

        # Setpoints must already be flowing when OFFBOARD is requested.
        streamer.setpoint = (x0, y0, z, yaw)
        streamer.streaming.set()
        if not v.pump(lambda: streamer.sent >= 10, 5.0):
            raise FlightError("setpoint stream did not start")

        deadline = time.monotonic() + 15.0
        while v.flightmode != "OFFBOARD":
            if time.monotonic() >= deadline:
                raise FlightError(f"vehicle did not enter OFFBOARD (mode {v.flightmode})")
            v.send(lambda m: m.set_mode("OFFBOARD"))
            # wait for the heartbeat to show the mode, or for a refusal, then ask again
            sent_at = time.monotonic()
            v.pump(
                lambda: v.flightmode == "OFFBOARD"
                or (176 in v.acks and v.acks[176][1] >= sent_at and v.acks[176][0] != mavlink.MAV_RESULT_ACCEPTED),
                2.0,
            )
        log("mode OFFBOARD")
        v.watch_offboard = True

        deadline = time.monotonic() + 15.0
        while not v.armed:
            if time.monotonic() >= deadline:
                raise FlightError("vehicle did not arm")
            res = v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
            if res not in (None, mavlink.MAV_RESULT_ACCEPTED):
                log(f"arm refused (result {res}), retrying")
            v.pump(lambda: v.armed, 2.0)
            check_offboard()
        armed_by_us = True
        log("armed")

        climb_target = (x0, y0, z)
        reached = v.pump(lambda: v.distance_to(*climb_target) < tolerance, corner_timeout)
        check_offboard()
        log(f"climbed to {altitude:.1f} m" if reached else "climb timed out; flying the square anyway")

        corners = [(x0 + side, y0), (x0 + side, y0 + side), (x0, y0 + side), (x0, y0)]
        yaw_tol = math.radians(yaw_tolerance_deg)
        v.recording = True
        for i, (cx, cy) in enumerate(corners, 1):
            streamer.setpoint = (cx, cy, z, yaw)
            ok = v.pump(lambda: v.distance_to(cx, cy, z) < tolerance, corner_timeout)
            yaw = wrap_pi(yaw + math.pi / 2)
            streamer.setpoint = (cx, cy, z, yaw)
            yaw_ok = v.pump(
                lambda: v.yaw is not None and abs(wrap_pi(v.yaw - yaw)) < yaw_tol and v.distance_to(cx, cy, z) < tolerance,
                corner_timeout,
            )
            check_offboard()
            hold_error = v.distance_to(cx, cy, z)  # at the end of the hold, after the turn
            result["corners"].append({"corner": i, "reached": ok, "yaw_reached": yaw_ok, "hold_error_m": hold_error})
            log(
                f"corner {i} N {cx:.2f} E {cy:.2f}: {'reached' if ok else 'TIMED OUT'}, "
                f"yaw {math.degrees(yaw):.0f}° {'reached' if yaw_ok else 'TIMED OUT'}, error {hold_error:.3f} m"
            )
        v.recording = False
        v.watch_offboard = False

        res = v.command_long(mavlink.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, math.nan, math.nan, math.nan))
        if res != mavlink.MAV_RESULT_ACCEPTED:
            log(f"NAV_LAND answered {res}; asking for mode LAND")
            v.send(lambda m: m.set_mode("LAND"))
        streamer.streaming.clear()
        log("landing")
        result["landed"] = v.pump(lambda: v.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND, land_timeout)
        if result["landed"]:
            result["auto_disarmed"] = v.pump(lambda: not v.armed, disarm_timeout)
            if not result["auto_disarmed"]:
                v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0,))
                v.pump(lambda: not v.armed, 5.0)
        result["disarmed"] = not v.armed
        log(f"landed: {result['landed']}, disarmed: {result['disarmed']}")
    except BaseException:
        if armed_by_us and v.armed:
            try:  # do not leave the vehicle hovering with nobody streaming
                v.send(lambda m: m.mav.command_long_send(v.sysid, v.compid, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, 0, math.nan, math.nan, math.nan, math.nan))
            except OSError:
                pass
        raise
    finally:
        streamer.stopping.set()
        streamer.join(timeout=2.0)
        sys.setswitchinterval(switch_interval)

    rms, mx, n = tracking_error(v.pos_samples, v.target_samples)
    holds = [c["hold_error_m"] for c in result["corners"]]
    result.update(
        rms_tracking_error_m=rms,
        max_tracking_error_m=mx,
        tracking_samples=n,
        rms_hold_error_m=math.sqrt(sum(h * h for h in holds) / len(holds)) if holds else None,
        max_hold_error_m=max(holds) if holds else None,
        speed_factor=v.speed_factor,
        setpoints_sent=streamer.sent,
        max_setpoint_gap_sim_s=streamer.max_gap_sim_s,
        max_setpoint_gap_wall_s=streamer.max_gap_wall_s,
    )
    return result


def _fmt(x, unit="m"):
    return "n/a" if x is None else f"{x:.3f} {unit}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--connect", default=DEFAULT_URL, help=f"pymavlink URL (default {DEFAULT_URL}, where PX4's API link sends)")
    ap.add_argument("--side", type=float, default=5.0, help="side of the square, m (default 5)")
    ap.add_argument("--altitude", type=float, default=3.0, help="altitude above the start point, m (default 3)")
    ap.add_argument("--tolerance", type=float, default=0.15, help="distance to a corner that counts as reached, m")
    ap.add_argument("--corner-timeout", type=float, default=30.0, help="wall seconds to reach a corner or a yaw")
    ap.add_argument("--rate", type=float, default=20.0, help="setpoints per wall second, at least (default 20)")
    ap.add_argument("--min-sim-rate", type=float, default=10.0, help="setpoints per simulated second, at least (default 10)")
    ap.add_argument(
        "--trim-streams",
        action="store_true",
        help="turn off, on this link, the telemetry streams the script does not read (for high --speed)",
    )
    ap.add_argument(
        "--speed-check",
        action="store_true",
        help="print the measured simulation speed and the largest setpoint gap in simulated time; "
        "fail if that gap exceeded half of COM_OF_LOSS_T",
    )
    args = ap.parse_args(argv)

    try:
        master = connect(args.connect)
    except FlightError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(f"connected to system {master.target_system} (mode {master.flightmode})")
    try:
        r = fly_square(
            master,
            side=args.side,
            altitude=args.altitude,
            tolerance=args.tolerance,
            corner_timeout=args.corner_timeout,
            rate_hz=args.rate,
            min_sim_rate_hz=args.min_sim_rate,
            trim_streams=args.trim_streams,
        )
    except FlightError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 1
    finally:
        master.close()

    print(
        f"tracking error (position − reference): RMS {_fmt(r['rms_tracking_error_m'])}, "
        f"max {_fmt(r['max_tracking_error_m'])} over {r['tracking_samples']} samples"
    )
    print(f"corner hold error: RMS {_fmt(r['rms_hold_error_m'])}, max {_fmt(r['max_hold_error_m'])}")
    ok = r["landed"] and r["disarmed"] and all(c["reached"] for c in r["corners"])
    if args.speed_check:
        limit = 0.5 * r["com_of_loss_t_s"]
        print(
            f"simulation speed ×{r['speed_factor']:.2f}; {r['setpoints_sent']} setpoints, largest gap "
            f"{r['max_setpoint_gap_sim_s']:.3f} s simulated ({r['max_setpoint_gap_wall_s']:.3f} s wall), limit {limit:.3f} s"
        )
        ok = ok and r["max_setpoint_gap_sim_s"] <= limit
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
