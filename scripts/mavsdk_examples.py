#!/usr/bin/env python3
"""Runs MAVSDK-Python's own examples, unmodified, against a fresh `supertwist sitl` each, and says which work.

The examples are not on PyPI: clone MAVSDK-Python and point this script at its `examples/` folder:

    git clone https://github.com/mavlink/MAVSDK-Python
    .venv-test/bin/python scripts/mavsdk_examples.py --examples MAVSDK-Python/examples

It runs them as their README says, with `mavsdk<4` (the last package whose API they are written for; 3.17.4, with
mavsdk_server 3.17.4 inside), installed with their extra packages into a virtual environment of its own
(`.venv-examples`, from scripts/mavsdk_examples.requirements.txt). Each example gets a new daemon on PX4 SITL's
default links (MAVSDK's `udpin://0.0.0.0:14540` is where the API link sends) with a log directory, in real time
(`--speed 1`, as PX4 SITL runs), and a copy of the examples folder as its working directory, so that downloads land
there and not in the clone. A monitor on the GCS link (UDP 14550, where QGroundControl listens: do not run one
beside it) watches the vehicle, and each example passes only if the vehicle did what the example asks of it, not
merely if the script exited 0. Examples that run until interrupted pass when they are still running, without a
traceback, at their time limit.

Run this script with the test harness's interpreter (`.venv-test`, made by scripts/test): it needs pymavlink.
"""

import argparse
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
REQUIREMENTS = REPO / "scripts" / "mavsdk_examples.requirements.txt"
GCS_PORT = 14550


@dataclass
class Watch:
    """What the monitor saw on the GCS link during one example."""

    modes: set = field(default_factory=set)
    messages: set = field(default_factory=set)
    max_alt_m: float = 0.0
    max_dist_m: float = 0.0
    texts: list = field(default_factory=list)
    home: tuple | None = None
    armed: bool = False


def monitor(stop, watch):
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{GCS_PORT}", source_system=254)
    while not stop.is_set():
        m = conn.recv_match(blocking=True, timeout=0.2)
        if m is None or m.get_srcSystem() != 1:
            continue
        t = m.get_type()
        watch.messages.add(t)
        if t == "HEARTBEAT":
            watch.modes.add(conn.flightmode)
            watch.armed = watch.armed or bool(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif t == "GLOBAL_POSITION_INT":
            watch.max_alt_m = max(watch.max_alt_m, m.relative_alt / 1000.0)
            if watch.home is None:
                watch.home = (m.lat / 1e7, m.lon / 1e7)
            dn = (m.lat / 1e7 - watch.home[0]) * 111_319.5
            de = (m.lon / 1e7 - watch.home[1]) * 111_319.5 * math.cos(math.radians(watch.home[0]))
            watch.max_dist_m = max(watch.max_dist_m, math.hypot(dn, de))
        elif t == "STATUSTEXT":
            watch.texts.append(m.text)
    conn.close()


def flew(alt=2.0, modes=(), dist=0.0, messages=()):
    """A check: the vehicle climbed above `alt` m, was seen in each of `modes`, went `dist` m from home, and sent
    each of `messages`."""

    def check(w):
        missing = [m for m in modes if m not in w.modes]
        if w.max_alt_m < alt:
            return f"climbed only to {w.max_alt_m:.1f} m (wanted {alt} m)"
        if missing:
            return f"never in {', '.join(missing)} (seen: {', '.join(sorted(w.modes))})"
        if w.max_dist_m < dist:
            return f"went only {w.max_dist_m:.0f} m from home (wanted {dist} m)"
        absent = [m for m in messages if m not in w.messages]
        if absent:
            return f"never sent {', '.join(absent)}"
        return None

    return check


def quiet(_w):
    return None


@dataclass
class Example:
    path: str
    limit_s: float
    forever: bool = False
    check: object = quiet
    args: tuple = ()
    needs_server: bool = False  # talks to a mavsdk_server on port 50051 that it does not start itself
    output: str = ""  # a line the example prints when it works


# Every example in MAVSDK-Python's examples/ that a PX4 SITL quadcopter without camera, gimbal or payload can run.
EXAMPLES = [
    Example("all_params.py", 60, output="MIS_TAKEOFF_ALT"),
    Example("firmware_version.py", 30),
    Example("takeoff_and_land.py", 60, check=flew(alt=2.0, modes=("TAKEOFF", "LAND"))),
    Example("telemetry_takeoff_and_land.py", 90, check=flew(alt=8.0, modes=("TAKEOFF", "LAND"))),
    Example("goto.py", 60, forever=True, check=flew(alt=10.0, dist=100.0)),
    Example("do_orbit.py", 120, check=flew(alt=5.0, dist=30.0, messages=("ORBIT_EXECUTION_STATUS",))),
    Example("follow_me_example.py", 90, check=flew(alt=2.0, modes=("FOLLOWME",))),
    Example("manual_control.py", 60, forever=True, check=flew(alt=1.0, modes=("POSCTL",))),
    Example("offboard_attitude.py", 60, check=flew(alt=0.5, modes=("OFFBOARD",))),
    Example("offboard_position_ned.py", 90, check=flew(alt=4.0, modes=("OFFBOARD",), dist=8.0)),
    Example("offboard_position_velocity_ned.py", 90, check=flew(alt=8.0, modes=("OFFBOARD",), dist=30.0)),
    Example("offboard_velocity_body.py", 90, check=flew(alt=1.0, modes=("OFFBOARD",))),
    Example("offboard_velocity_ned.py", 90, check=flew(alt=1.0, modes=("OFFBOARD",), dist=5.0)),
    Example("offboard_from_csv/offboard_from_csv.py", 240, check=flew(alt=2.0, modes=("OFFBOARD",))),
    Example("mission.py", 300, check=flew(alt=10.0, modes=("MISSION",), dist=20.0)),
    Example("mission_import.py", 60),
    Example("mission_raw.py", 60),
    Example("geofence.py", 60),
    Example("failure_injection.py", 90, check=flew(alt=10.0)),
    Example("highres_imu.py", 20, forever=True, output="IMU"),
    Example("logfile_download.py", 90),
    Example("ftp_list_dir.py", 60, needs_server=True),
    Example("mavlink_direct_receive.py", 20, forever=True),
    Example("mavlink_direct_send.py", 60),
    Example("send_status_message.py", 30),
    Example("rtcm.py", 30),
    Example("tune.py", 30),
    Example("telemetry.py", 20, forever=True),
    Example("telemetry_flight_mode.py", 20, forever=True),
    Example("telemetry_is_armed_is_in_air.py", 20, forever=True),
    Example("telemetry_status_text.py", 20, forever=True),
    Example("transponder.py", 20, forever=True),
    Example("px4_ev_automation.py", 40, forever=True),
]

# The rest, and why they are left out.
NOT_APPLICABLE = {
    "camera.py": "needs a camera component (and uses the 2.x camera API that mavsdk 3 refuses)",
    "camera_params.py": "needs a camera component and a keyboard",
    "gimbal.py": "needs a gimbal",
    "gripper.py": "needs a gripper",
    "winch.py": "needs a winch",
    "rtk_base_ublox.py": "needs a u-blox RTK base station on a serial port",
    "ftp_download_file.py": "downloads a file only a Pixhawk with an IO board has",
    "calibration.py": "asks for the vehicle to be turned through six orientations by hand",
    "px4_ev_automation_keyboard.py": "asks for keyboard input while flying",
    "upload_params.py": "needs a connection URL and a QGroundControl .params file on its command line",
    "shell.py": "needs a terminal; NuttX's shell over SERIAL_CONTROL is not simulated",
    "show_debug_output.py": "connects to an invalid URL on purpose; it needs no vehicle",
}


def examples_venv(venv):
    python = venv / "bin" / "python"
    if not python.is_file():
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run(
        [str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "-r", str(REQUIREMENTS)],
        check=True,
    )
    return python


def wait_heartbeat(timeout_s):
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{GCS_PORT}", source_system=254)
    try:
        return conn.wait_heartbeat(timeout=timeout_s) is not None
    finally:
        conn.close()


def run_one(ex, args, python, workdir, log_dir):
    daemon = subprocess.Popen(
        [str(args.bin), "sitl", "--speed", str(args.speed), "--log-dir", str(log_dir)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    server = None
    try:
        if not wait_heartbeat(20):
            return False, "the daemon sent no HEARTBEAT"
        watch = Watch()
        stop = threading.Event()
        mon = threading.Thread(target=monitor, args=(stop, watch), daemon=True)
        mon.start()
        if ex.needs_server:
            server_bin = next(Path(python).parent.parent.glob("lib/python*/site-packages/mavsdk/bin/mavsdk_server"))
            server = subprocess.Popen(
                [str(server_bin), "-p", "50051", "udpin://0.0.0.0:14540"],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            time.sleep(3)
        script = workdir / ex.path
        start = time.monotonic()
        proc = subprocess.Popen(
            [str(python), script.name, *ex.args],
            cwd=script.parent,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            # Its own process group: the mavsdk_server it starts goes with it, and does not hold port 50051
            # (and a stale connection) for the next example.
            start_new_session=True,
        )
        lines = []
        reader = threading.Thread(target=lambda: lines.extend(proc.stdout), daemon=True)
        reader.start()
        try:
            proc.wait(timeout=ex.limit_s)
            timed_out = False
            before_stop = None
        except subprocess.TimeoutExpired:
            # What the example printed before it was interrupted: a traceback after the interrupt is Python's own.
            before_stop = len(lines)
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            timed_out = True
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        reader.join(timeout=5)
        out = "".join(lines)
        early = "".join(lines[:before_stop]) if before_stop is not None else out
        took = time.monotonic() - start
        # The last command's effect (a mode change) shows in the next HEARTBEAT, up to a second later.
        time.sleep(2.5)
        stop.set()
        mon.join(timeout=5)
        # What the example said last before any traceback (MAVSDK's own shutdown noise comes after it).
        said = out.split("Traceback")[0].strip().splitlines()
        error = [line for line in out.splitlines() if "Error" in line and "ImportError: sys.meta_path" not in line]
        tail = " | ".join(said[-2:] + error[-1:])
        if args.verbose:
            print(out)
        if timed_out and not ex.forever:
            return False, f"still running after {ex.limit_s:.0f} s: {tail}"
        if not timed_out and ex.forever:
            return False, f"exited ({proc.returncode}) after {took:.0f} s, before its limit: {tail}"
        if not timed_out and proc.returncode != 0:
            return False, f"exit status {proc.returncode}: {tail}"
        if timed_out and "Traceback" in early:
            return False, f"raised before its limit: {tail}"
        if ex.output and ex.output not in out:
            return False, f"never printed {ex.output!r}: {tail}"
        why = ex.check(watch)
        if why:
            return False, why
        return True, f"{took:.0f} s"
    finally:
        if server:
            server.kill()
            server.wait()
        daemon.send_signal(signal.SIGINT)
        try:
            daemon.wait(timeout=10)
        except subprocess.TimeoutExpired:
            daemon.kill()
            daemon.wait()


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--examples", type=Path, required=True, help="MAVSDK-Python's examples/ folder")
    p.add_argument("--bin", type=Path, default=REPO / "target" / "release" / "supertwist")
    p.add_argument("--venv", type=Path, default=REPO / ".venv-examples")
    p.add_argument("--speed", type=float, default=1.0, help="the daemon's --speed (default 1: real time)")
    p.add_argument("--only", help="comma-separated example names (e.g. goto,do_orbit)")
    p.add_argument("-v", "--verbose", action="store_true", help="print each example's output")
    args = p.parse_args()
    if not (args.examples / "takeoff_and_land.py").is_file():
        p.error(f"{args.examples} holds no takeoff_and_land.py: give MAVSDK-Python's examples/ folder")
    if not args.bin.is_file():
        p.error(f"{args.bin} not found: build it (cargo build --release) or pass --bin")
    python = examples_venv(args.venv)
    only = set(args.only.split(",")) if args.only else None
    chosen = [e for e in EXAMPLES if only is None or Path(e.path).stem in only]
    present = {str(f.relative_to(args.examples)) for f in args.examples.rglob("*.py")}
    unknown = sorted(present - {e.path for e in EXAMPLES} - set(NOT_APPLICABLE))
    results = []
    with tempfile.TemporaryDirectory(prefix="mavsdk-examples-") as tmp:
        for ex in chosen:
            if ex.path not in present:
                results.append((ex.path, None, "not in this checkout"))
                continue
            workdir = Path(tmp) / Path(ex.path).stem
            shutil.copytree(args.examples, workdir)
            log_dir = Path(tmp) / (Path(ex.path).stem + "-logs")
            ok, why = run_one(ex, args, python, workdir, log_dir)
            results.append((ex.path, ok, why))
            print(f"{'PASS' if ok else 'FAIL'}  {ex.path:42} {why}", flush=True)
    passed = sum(1 for _, ok, _ in results if ok)
    failed = sum(1 for _, ok, _ in results if ok is False)
    print()
    for name, why in sorted(NOT_APPLICABLE.items()):
        print(f"n/a   {name:42} {why}")
    for name in unknown:
        print(f"new   {name:42} not in this script's list: run it by hand")
    print(f"\n{passed} passed, {failed} failed")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
