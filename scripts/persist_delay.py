#!/usr/bin/env python3
"""Measure how soon a change acknowledged by `supertwist sitl --data-dir` is durable on disk.

    SUPERTWIST_BIN=target/release/supertwist .venv-test/bin/python scripts/persist_delay.py [--count 200] [--rate 20]

Starts the daemon at `--speed 1` with a fresh data directory in a temporary folder, then sends PARAM_SETs of
MPC_XY_VEL_MAX: first `--count` of them spaced at `--rate` per second (each change written on its own), then a burst
of `--count` as fast as they are answered (changes fold into fewer writes). Each phase is a run of its own, stopped
with SIGINT; the figures are the daemon's own, printed at exit: for every write, the wall time from the change being
handed to the writer (the same tick that queues its PARAM_VALUE) to the fsync of the directory after the rename
returning. It prints them, with the round trip PARAM_SET → PARAM_VALUE seen here for scale.
"""

import argparse
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink
REPO = Path(__file__).resolve().parents[1]
LINE = re.compile(r"data directory: (\d+) files written \((\d+) changes folded.*median ([\d.]+) ms, p99 ([\d.]+) ms, "
                  r"max ([\d.]+) ms")


def free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def phase(binary, count, rate):
    with tempfile.TemporaryDirectory() as tmp:
        port = free_port()
        err = Path(tmp) / "stderr"
        with open(err, "wb") as e:
            proc = subprocess.Popen([binary, "sitl", "--speed", "1", "--mavlink", f"udpin:127.0.0.1:{port}",
                                     "--data-dir", str(Path(tmp) / "data")], stdout=subprocess.DEVNULL, stderr=e)
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
        deadline = time.monotonic() + 20
        while m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is None:
            m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            if time.monotonic() > deadline or proc.poll() is not None:
                sys.exit(f"the daemon did not start:\n{err.read_text()}")
        trips = []
        for i in range(count):
            t0 = time.monotonic()
            value = 1.0 + (i % 1000) * 0.01
            m.mav.param_set_send(1, 1, b"MPC_XY_VEL_MAX", value, mavlink.MAV_PARAM_TYPE_REAL32)
            while True:
                p = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=2)
                if p is None or p.param_id == "MPC_XY_VEL_MAX":
                    break
            trips.append(time.monotonic() - t0)
            if rate:
                time.sleep(max(0.0, 1.0 / rate - trips[-1]))
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)
        text = err.read_text()
        found = LINE.search(text)
        if not found:
            sys.exit(f"no persistence figures in the daemon's output:\n{text[-3000:]}")
        trips.sort()
        return found.groups(), trips[len(trips) // 2] * 1e3


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--rate", type=float, default=20.0)
    a = ap.parse_args()
    binary = os.environ.get("SUPERTWIST_BIN", str(REPO / "target" / "release" / "supertwist"))
    for name, rate in ((f"{a.rate:g} changes/s", a.rate), ("burst", 0.0)):
        (writes, folded, med, p99, mx), trip = phase(binary, a.count, rate)
        print(f"{name}: {a.count} PARAM_SETs, {writes} writes ({folded} folded); durable after the change: median "
              f"{med} ms, p99 {p99} ms, max {mx} ms; PARAM_SET -> PARAM_VALUE median {trip:.2f} ms")


if __name__ == "__main__":
    main()
