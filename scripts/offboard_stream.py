#!/usr/bin/env python3
"""Stream a figure-eight in OFFBOARD with pymavlink and measure how closely the vehicle follows the streamed path.

    python3 scripts/offboard_stream.py                                   # PX4's API link, udpin:127.0.0.1:14540
    python3 scripts/offboard_stream.py --kinds pos,posvel,posvelacc --laps 2 --step 10
    python3 scripts/offboard_stream.py --bench target/release/supertwist  # the benchmark: table over speeds/controllers

The path is x = R sin ωt (north), y = (R/2) sin 2ωt (east), 3 m above the start, R = 2 m, fastest 1 m/s where
it crosses itself (ω = 1 / (R √2), a lap of 17.8 s). It is streamed as SET_POSITION_TARGET_LOCAL_NED (frame
LOCAL_NED, a fixed yaw), --rate setpoints per *simulated* second (default 10; simulated time is read from the
autopilot's time_boot_ms and the measured speed), the way MAVSDK's offboard plugin and MAVROS stream them:

    pos         position only (velocity and acceleration masked)
    posvel      position + velocity (acceleration masked): MAVSDK's set_position_velocity_ned, MAVROS setpoint_raw
    posvelacc   position + velocity + acceleration

The error is the distance between LOCAL_POSITION_NED and the path at the same time_boot_ms, RMS over every lap
after the first (the first opens with the jump from hover to 1 m/s, which the autopilot shapes). --step D then
streams one setpoint D m north of the start and checks the reference (POSITION_TARGET_LOCAL_NED) stays within
MPC_XY_VEL_MAX and MPC_ACC_HOR on the way. Needs only pymavlink. Exit status 0 when every flight was flown.

--bench BIN starts `BIN sitl` for every --speeds × --controllers pair (its own port, --mavlink udpin), flies
every kind and the step, and prints a Markdown table (and --json FILE).
"""

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from offboard_square import UNUSED_STREAMS, FlightError, Vehicle, connect, mavlink  # noqa: E402

R = 2.0
OMEGA = 1.0 / (R * math.sqrt(2.0))
ALTITUDE = 3.0
KINDS = ("pos", "posvel", "posvelacc")

_IGNORE_V = (
    mavlink.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_VZ_IGNORE
)
_IGNORE_A = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
)
TYPE_MASKS = {
    "pos": _IGNORE_V | _IGNORE_A | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
    "posvel": _IGNORE_A | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
    "posvelacc": mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE,
}


def figure_eight(t, origin):
    """NED position, velocity and acceleration of the path at `t` s after it starts, around `origin` (x, y, z)."""
    s1, c1 = math.sin(OMEGA * t), math.cos(OMEGA * t)
    s2, c2 = math.sin(2 * OMEGA * t), math.cos(2 * OMEGA * t)
    x0, y0, z0 = origin
    p = (x0 + R * s1, y0 + 0.5 * R * s2, z0)
    v = (R * OMEGA * c1, R * OMEGA * c2, 0.0)
    a = (-R * OMEGA**2 * s1, -2 * R * OMEGA**2 * s2, 0.0)
    return p, v, a


class Stream:
    """Sends setpoints at a fixed rate in simulated time, and a GCS heartbeat every wall second."""

    def __init__(self, v, rate_hz, yaw):
        self.v = v
        self.rate_hz = rate_hz
        self.yaw = yaw
        self.next_t = None
        self.next_beat = 0.0
        self.targets = []  # (t_ms, x, y, z, vx, vy, afx, afy) from POSITION_TARGET_LOCAL_NED
        self.positions = []  # (t_ms, x, y, z)
        self.recording = False
        self.last_sent = None  # simulated time of the last setpoint sent
        self.max_gap_s = 0.0  # the largest gap between two setpoints, simulated s
        self._handle = v._handle
        v._handle = self._observe

    def _observe(self, msg):
        self._handle(msg)
        if not self.recording or msg.get_srcSystem() != self.v.sysid:
            return
        t = msg.get_type()
        if t == "LOCAL_POSITION_NED":
            self.positions.append((msg.time_boot_ms, msg.x, msg.y, msg.z))
        elif t == "POSITION_TARGET_LOCAL_NED":
            self.targets.append((msg.time_boot_ms, msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.afx, msg.afy))

    def sim_now(self):
        """Simulated time now (s): each recent message's time_boot_ms moved on by the wall time since it was read,
        times the speed; the largest of these, since a message that waited in the socket buffer reads late."""
        w = self.v._speed_window
        if not w:
            return self.v.last_time_boot_ms / 1000.0
        now = time.monotonic()
        speed = self.v.speed_factor
        # Only messages read in the last 20 ms: extrapolating older ones multiplies any error in the speed estimate.
        recent = [t_ms / 1000.0 + (now - wall) * speed for wall, t_ms in list(w)[-50:] if now - wall < 0.02]
        wall, t_ms = w[-1]
        return max(recent) if recent else t_ms / 1000.0 + (now - wall) * speed

    def send(self, kind, p, vel=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0)):
        v = self.v
        v.send(
            lambda m: m.mav.set_position_target_local_ned_send(
                v.last_time_boot_ms & 0xFFFFFFFF,
                m.target_system,
                m.target_component,
                mavlink.MAV_FRAME_LOCAL_NED,
                TYPE_MASKS[kind],
                *p,
                *vel,
                *acc,
                self.yaw,
                0.0,
            )
        )

    def run(self, setpoint, until, timeout_wall_s):
        """Streams `setpoint(t_sim)` → (kind, p, v, a) until `until(t_sim)` is true; pumps telemetry meanwhile."""
        deadline = time.monotonic() + timeout_wall_s
        period = 1.0 / self.rate_hz
        while True:
            now_wall = time.monotonic()
            if now_wall >= deadline:
                raise FlightError("timed out while streaming")
            if self.v.left_offboard is not None:
                raise FlightError(f"vehicle left OFFBOARD for {self.v.left_offboard}")
            if now_wall >= self.next_beat:
                self.v.send(
                    lambda m: m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                )
                self.next_beat = now_wall + 1.0
            t = self.sim_now()
            if until(t):
                return
            if self.next_t is None or t >= self.next_t:
                self.send(*setpoint(t))
                if self.last_sent is not None:
                    self.max_gap_s = max(self.max_gap_s, t - self.last_sent)
                self.last_sent = t
                self.next_t = t + period if self.next_t is None or t - self.next_t > period else self.next_t + period
            wait = max(0.0, (self.next_t - t) / max(self.v.speed_factor, 1e-3))
            msg = self.v.m.recv_match(blocking=True, timeout=min(wait, 0.02))
            while msg is not None:
                self.v._handle(msg)
                msg = self.v.m.recv_match(blocking=False)


def fly(master, kinds=KINDS, laps=2, step_m=10.0, rate_hz=10.0, log=print):
    """Takes off in OFFBOARD, flies the figure-eight `laps` times per kind, then the step; returns a dict."""
    v = Vehicle(master, log=log)
    if not v.pump(lambda: v.pos is not None and v.yaw is not None and v.speed_known, 15.0):
        raise FlightError("no LOCAL_POSITION_NED / ATTITUDE from the autopilot")
    # Streams this flight does not read are turned off on our link, so that Python keeps up at high --speed.
    for msg_id in UNUSED_STREAMS.values():
        v.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, -1), retries=1)
    s = Stream(v, rate_hz, v.yaw)
    x0, y0, z0 = v.pos
    origin = (x0, y0, z0 - ALTITUDE)
    lap_s = 2 * math.pi / OMEGA
    hover = lambda t: ("pos", origin)  # noqa: E731
    t0 = s.sim_now()
    s.run(hover, lambda t: t - t0 > 1.0, 30.0)
    deadline = time.monotonic() + 15.0
    while v.flightmode != "OFFBOARD":
        if time.monotonic() > deadline:
            raise FlightError(f"vehicle did not enter OFFBOARD (mode {v.flightmode})")
        v.send(lambda m: m.set_mode("OFFBOARD"))
        t1 = s.sim_now()
        s.run(hover, lambda t: v.flightmode == "OFFBOARD" or t - t1 > 1.0, 30.0)
    v.watch_offboard = True
    if v.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,)) != mavlink.MAV_RESULT_ACCEPTED:
        raise FlightError("arming refused")
    wall = lambda sim_s: 10.0 + 3.0 * sim_s / max(v.speed_factor, 0.1)  # noqa: E731
    t1 = s.sim_now()
    s.run(hover, lambda t: t - t1 > 12.0, wall(12.0))
    result = {"speed_factor": None, "kinds": {}}
    for kind in kinds:
        t_start = s.sim_now()
        s.positions.clear()
        s.recording = True
        s.max_gap_s = 0.0

        def path(t, kind=kind, t_start=t_start):
            p, vel, acc = figure_eight(t - t_start, origin)
            return kind, p, vel, acc

        s.run(path, lambda t, t_start=t_start: t - t_start > laps * lap_s, wall(laps * lap_s))
        s.recording = False
        sq = []
        for t_ms, x, y, z in s.positions:
            tau = t_ms / 1000.0 - t_start
            if lap_s <= tau <= laps * lap_s:
                sq.append(math.dist((x, y, z), figure_eight(tau, origin)[0]) ** 2)
        rms = math.sqrt(sum(sq) / len(sq)) if sq else None
        result["kinds"][kind] = {"rms_m": rms, "samples": len(sq), "max_setpoint_gap_s": s.max_gap_s}
        log(
            f"  {kind}: {rms:.3f} m RMS from the path over {len(sq)} samples; largest setpoint gap {s.max_gap_s:.3f} s"
            if rms is not None
            else f"  {kind}: no samples"
        )
        t1 = s.sim_now()
        s.run(hover, lambda t, t1=t1: t - t1 > 8.0, wall(8.0))
    if step_m:
        vmax_param = v.read_param("MPC_XY_VEL_MAX")
        acc_param = v.read_param("MPC_ACC_HOR")
        far = (origin[0] + step_m, origin[1], origin[2])
        s.targets.clear()
        s.positions.clear()
        s.recording = True
        t_start = s.sim_now()
        s.run(
            lambda t: ("posvel", far),
            lambda t: t - t_start > 20.0 or (t - t_start > 3.0 and v.distance_to(*far) < 0.1),
            wall(20.0),
        )
        s.recording = False
        speeds = [math.hypot(r[4], r[5]) for r in s.targets if r[0] / 1000.0 >= t_start]
        accs = [math.hypot(r[6], r[7]) for r in s.targets if r[0] / 1000.0 >= t_start]
        result["step"] = {
            "distance_m": step_m,
            "max_reference_speed_m_s": max(speeds, default=None),
            "max_reference_acc_m_s2": max(accs, default=None),
            "mpc_xy_vel_max": vmax_param,
            "mpc_acc_hor": acc_param,
            "arrived": v.distance_to(*far) < 0.1,
            "time_s": s.sim_now() - t_start,
        }
        st = result["step"]
        log(
            f"  step {step_m:g} m: reference speed ≤ {st['max_reference_speed_m_s']:.2f} m/s (MPC_XY_VEL_MAX "
            f"{vmax_param}), acceleration ≤ {st['max_reference_acc_m_s2']:.2f} m/s² (MPC_ACC_HOR {acc_param}), "
            f"arrived {st['arrived']} after {st['time_s']:.1f} s"
        )
    result["speed_factor"] = v.speed_factor
    v.watch_offboard = False
    v.command_long(mavlink.MAV_CMD_NAV_LAND)
    return result


def _free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def bench(binary, speeds, controllers, kinds, laps, step_m, rate_hz):
    rows = []
    for speed in speeds:
        for controller in controllers:
            port = _free_udp_port()
            argv = [binary, "sitl", "--speed", str(speed), "--controller", controller, "--mavlink", f"udpin:127.0.0.1:{port}"]
            proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            try:
                master = connect(f"udpout:127.0.0.1:{port}", timeout=30.0)
                print(f"--speed {speed}, {controller}:")
                r = fly(master, kinds=kinds, laps=laps, step_m=step_m, rate_hz=rate_hz)
                master.close()
            finally:
                proc.terminate()
                proc.wait(timeout=30)
            rows.append({"speed": speed, "controller": controller, **r})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--connect", default="udpin:127.0.0.1:14540", help="pymavlink URL (default PX4's API link)")
    ap.add_argument("--kinds", default=",".join(KINDS), help="comma-separated: pos, posvel, posvelacc")
    ap.add_argument("--laps", type=int, default=2, help="laps per kind; the first is not measured (default 2)")
    ap.add_argument("--step", type=float, default=10.0, help="then a step of this many metres north (0: none)")
    ap.add_argument("--rate", type=float, default=10.0, help="setpoints per simulated second (default 10)")
    ap.add_argument("--bench", metavar="BIN", help="start BIN sitl per speed and controller and print a table")
    ap.add_argument("--speeds", default="2,20", help="with --bench (default 2,20)")
    ap.add_argument("--controllers", default="st-smc,pid", help="with --bench (default st-smc,pid)")
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()
    kinds = [k for k in args.kinds.split(",") if k]
    for k in kinds:
        if k not in KINDS:
            ap.error(f"--kinds: unknown kind {k!r} (expected {', '.join(KINDS)})")
    if args.laps < 2:
        ap.error("--laps must be at least 2 (the first lap is not measured)")
    try:
        if args.bench:
            speeds = [float(x) for x in args.speeds.split(",")]
            rows = bench(args.bench, speeds, args.controllers.split(","), kinds, args.laps, args.step, args.rate)
            print("\n| speed | controller | " + " | ".join(f"{k} RMS (m)" for k in kinds) + " | step: max speed, acc |")
            print("|---:|---|" + "---:|" * len(kinds) + "---|")
            for r in rows:
                cells = [f"{r['kinds'][k]['rms_m']:.3f}" for k in kinds]
                st = r.get("step") or {}
                step = f"{st.get('max_reference_speed_m_s', 0):.2f} m/s, {st.get('max_reference_acc_m_s2', 0):.2f} m/s²"
                print(f"| {r['speed']:g} | {r['controller']} | " + " | ".join(cells) + f" | {step} |")
            out = rows
        else:
            master = connect(args.connect)
            out = fly(master, kinds=kinds, laps=args.laps, step_m=args.step, rate_hz=args.rate)
    except FlightError as e:
        print(f"offboard_stream: {e}", file=sys.stderr)
        return 1
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
