#!/usr/bin/env python3
"""Measure `supertwist sitl` against its speed targets and print a report.

    .venv-test/bin/python scripts/bench_sitl.py                      # everything; the speed-1 run lasts 10 min
    .venv-test/bin/python scripts/bench_sitl.py --quick              # a smoke check of every measurement (~2 min)
    .venv-test/bin/python scripts/bench_sitl.py --only cpu --duration 600 --json out/bench-cpu.json
    SUPERTWIST_BIN=/tmp/bench-target/release/supertwist .venv-test/bin/python scripts/bench_sitl.py --only max

Measurements (`--only` picks one; repeat it to pick several):

cpu     `--speed 1` with the default telemetry streams going to two ground stations. By default (`--peers udpout`)
        the daemon has two `--mavlink udpout:` links, as PX4 SITL has its GCS and API links, each to a UDP socket of
        this script that receives and counts everything; `--peers udpin` gives it one `udpin:` link instead, with two
        client sockets here that each send a GCS heartbeat every second (the daemon answers every peer heard within
        10 s). Figures: CPU as (utime + stime) / SC_CLK_TCK over wall time from /proc/PID/stat, between the first
        telemetry received and the end; peak resident memory (VmHWM) and VmRSS at the end from /proc/PID/status; the
        drift of simulated time against speed × wall time. Targets: CPU <= 5 % of one core, VmHWM <= 30 MB, drift
        within 2 ms over the run (10 min by default). `--log-dir` runs it with the daemon writing its records
        (flight.csv, flight.ulg, mavlink.tlog) into the work directory, as `sitl --log-dir` does.
max     `--speed max` with one `udpin:` link nobody talks to (so no telemetry leaves the process), for `--max-seconds`
        wall seconds, then SIGINT; the ratio comes from the daemon's own "stopped after X s simulated in Y s wall"
        line. Target: at least 1000x real time.
square  scripts/offboard_square.py flown against a daemon at `--speed 1` and at `--speed 20` (same options for
        both, its main() run with its figures printed to 1 µm rather than 1 mm, as they are a few mm), each
        `--square-repeat` times; its printed tracking error (position - reference, RMS and max) compared. Target:
        the same tracking error; "the same" is taken as |mean RMS(20) - mean RMS(1)| <= max(--square-rel-tol x
        mean RMS(1), --square-abs-tol), 10 % or 1 mm by default. As a cross-check that does not depend on what
        the client received, each daemon runs with --log-dir and the RMS of |reference - position| over every tick
        of its flight.csv above altitude - 0.5 m is reported too.

How drift is measured: every ATTITUDE message (50 Hz per link) gives its simulated time (time_boot_ms) and the wall
time (CLOCK_MONOTONIC, the daemon's clock too) at which this script received it. lag = wall elapsed - simulated
elapsed / speed, both from the first message. A message that is received late (scheduling of this script, socket
queues) only ever makes lag larger, never smaller, so the pace of the simulation is read from the minimum lag in
each `--window`-second window, and drift (simulated ms) = speed x (that minimum - the first window's minimum):
positive when simulated time is behind speed x wall time. Reported: the largest |drift| over the windows, the drift
in the last window, the rate (ppm) of a straight-line fit, and, for transparency, the per-message lag with its
jitter (p99, max) which is an upper bound that includes receive delays. The windows measure the pace: a stall
shorter than a window that is caught up afterwards does not show in them. The daemon's own worst tick start after
its deadline is the largest amount by which simulated time was ever behind, seen from inside, stalls included; it
is checked against the same 2 ms as "momentary". Its simulated - speed x wall at shutdown is shown too.

Every daemon is stopped with SIGINT, then SIGKILL after a timeout, also when a measurement fails. Ports are picked
free (the listeners are bound to port 0 and their ports given to the daemon). The daemon is `--bin`, else
$SUPERTWIST_BIN, else target/release/supertwist.

Exit status: 0 when every measured target passes, 1 when one is missed, 2 when a measurement could not be made.
"""

import argparse
import json
import math
import os
import re
import selectors
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

REPO = Path(__file__).resolve().parents[1]
SQUARE_SCRIPT = REPO / "scripts" / "offboard_square.py"
SQUARE_MAIN = f"""
import sys
sys.path.insert(0, {str(SQUARE_SCRIPT.parent)!r})
import offboard_square
offboard_square._fmt = lambda x, unit="m": "n/a" if x is None else f"{{x:.6f}} {{unit}}"
sys.argv[0] = {str(SQUARE_SCRIPT)!r}
sys.exit(offboard_square.main(sys.argv[1:]))
"""

CPU_TARGET_PCT = 5.0
RSS_TARGET_MB = 30.0
DRIFT_TARGET_MS = 2.0
MAX_SPEED_TARGET = 1000.0

STARTUP_TIMEOUT_S = 20.0  # wall: process start to its first sign of life
STOP_TIMEOUT_S = 10.0  # wall: SIGINT to exit, then SIGKILL
CLK_TCK = os.sysconf("SC_CLK_TCK")

STOPPED_RE = re.compile(
    r"stopped after ([0-9.]+) s simulated in ([0-9.]+) s wall \(([0-9.]+)x real time, (\d+) ticks; worst start "
    r"([0-9.]+) ms after its deadline, (\d+) ticks more than (\d+) ms late\)"
)
LINK_RE = re.compile(
    r"link (.+?): in: (\d+) datagrams, (\d+) messages; .*?out: (\d+) messages, (\d+) datagrams, (\d+) with no peer, "
    r"(\d+) send errors; (\d+) peers; (\d+) dropped on a full queue"
)
TRACKING_RE = re.compile(r"tracking error \(position − reference\): RMS ([0-9.]+|n/a)(?: m)?, max ([0-9.]+|n/a)(?: m)? over (\d+) samples")
HOLD_RE = re.compile(r"corner hold error: RMS ([0-9.]+|n/a)(?: m)?, max ([0-9.]+|n/a)")
SPEED_RE = re.compile(
    r"simulation speed ×([0-9.]+); (\d+) setpoints, largest gap ([0-9.]+) s simulated \(([0-9.]+) s wall\), limit ([0-9.]+) s"
)


class BenchError(RuntimeError):
    """A measurement could not be made (the daemon did not start, died, or said nothing parseable)."""


# -- the machine and the process -----------------------------------------------------------------------------------


def loadavg():
    return Path("/proc/loadavg").read_text().split()[:3]


def machine():
    model = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem_kb = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                mem_kb = int(line.split()[1])
    except OSError:
        pass
    return {"cpus": os.cpu_count(), "model": model, "mem_total_mb": mem_kb / 1024 if mem_kb else None, "kernel": os.uname().release}


def cpu_ticks(pid):
    """utime + stime of every thread of `pid`, in clock ticks (/proc/PID/stat fields 14 and 15)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    fields = stat[stat.rindex(")") + 2 :].split()  # fields from 3 (state) on
    return int(fields[11]) + int(fields[12])


def memory_kb(pid):
    """VmHWM (peak resident) and VmRSS (resident now) of `pid`, kB."""
    out = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in ("VmHWM", "VmRSS"):
            out[key] = int(value.split()[0])
    return out


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def daemon_binary(arg):
    path = Path(arg or os.environ.get("SUPERTWIST_BIN") or REPO / "target" / "release" / "supertwist")
    if not path.is_file():
        raise BenchError(f"{path} not found: build with `cargo build --release` or pass --bin")
    return path.resolve()


class Daemon:
    """One `supertwist sitl` process, its stderr read line by line on a thread. Use as a context manager: leaving it
    stops the process (SIGINT, then SIGKILL after STOP_TIMEOUT_S) whatever happened."""

    def __init__(self, argv, workdir):
        self.argv = [str(a) for a in argv]
        env = dict(os.environ)
        env["RUST_LOG"] = env.get("SUPERTWIST_BENCH_LOG", "info")
        env["NO_COLOR"] = "1"
        self.stderr_path = Path(workdir) / f"daemon-{len(list(Path(workdir).glob('daemon-*')))}.stderr"
        self.lines = []
        self._cond = threading.Condition()
        self._eof = False
        # from the repository root, where the default airframe path (sitl/x500.toml) is
        self.proc = subprocess.Popen(
            self.argv, cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env
        )
        self.returncode = None
        self.killed = False
        self._reader = threading.Thread(target=self._read, name="daemon-stderr", daemon=True)
        self._reader.start()

    def _read(self):
        with open(self.stderr_path, "wb") as log:
            for raw in self.proc.stderr:
                log.write(raw)
                with self._cond:
                    self.lines.append(raw.decode("utf-8", "replace").rstrip("\n"))
                    self._cond.notify_all()
        with self._cond:
            self._eof = True
            self._cond.notify_all()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False

    @property
    def pid(self):
        return self.proc.pid

    def alive(self):
        return self.proc.poll() is None

    def check_alive(self):
        if not self.alive():
            raise BenchError(f"supertwist sitl exited with status {self.proc.returncode}:\n{self.tail()}")

    def wait_for_line(self, pattern, timeout):
        """The first stderr line matching `pattern` (waits for it, up to `timeout` wall seconds)."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self._cond:
            seen = 0
            while True:
                for line in self.lines[seen:]:
                    if rx.search(line):
                        return line
                seen = len(self.lines)
                if self._eof:
                    raise BenchError(f"supertwist sitl exited before saying /{pattern}/:\n{self.tail()}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise BenchError(f"supertwist sitl did not say /{pattern}/ within {timeout:.0f} s:\n{self.tail()}")
                self._cond.wait(left)

    def stop(self):
        """SIGINT, wait; SIGKILL if it has not exited after STOP_TIMEOUT_S. Returns the exit status."""
        if self.returncode is not None:
            return self.returncode
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.killed = True
                self.proc.kill()
                self.proc.wait()
        self._reader.join(timeout=5.0)
        self.returncode = self.proc.returncode
        return self.returncode

    def tail(self, n=40):
        with self._cond:
            return "\n".join(self.lines[-n:])

    def summary(self):
        """The daemon's shutdown summary: simulated and wall seconds, ratio, tick lateness, per-link counters."""
        with self._cond:
            lines = list(self.lines)
        out = {"links": []}
        for line in lines:
            m = STOPPED_RE.search(line)
            if m:
                out.update(
                    sim_s=float(m[1]),
                    wall_s=float(m[2]),
                    ratio=float(m[3]),
                    ticks=int(m[4]),
                    worst_late_ms=float(m[5]),
                    late_ticks=int(m[6]),
                    late_threshold_ms=int(m[7]),
                )
            m = LINK_RE.search(line)
            if m:
                out["links"].append(
                    {
                        "name": m[1],
                        "datagrams_in": int(m[2]),
                        "messages_in": int(m[3]),
                        "messages_out": int(m[4]),
                        "datagrams_out": int(m[5]),
                        "unsent_no_peer": int(m[6]),
                        "send_errors": int(m[7]),
                        "peers": int(m[8]),
                        "dropped_full_queue": int(m[9]),
                    }
                )
            if "behind the wall clock" in line:
                out["behind_warnings"] = out.get("behind_warnings", 0) + 1
        if "sim_s" not in out:
            raise BenchError(f"no 'stopped after' line in the daemon's log:\n{self.tail()}")
        return out


# -- drift -------------------------------------------------------------------------------------------------------


def drift_analysis(samples, speed, window_s):
    """samples: (wall s, simulated s) per message. See the module docstring for the method. Drifts are simulated ms,
    positive when simulated time is behind speed × wall time."""
    samples = sorted(samples)
    if len(samples) < 2:
        raise BenchError("fewer than two timed messages received")
    w0, s0 = samples[0]
    lags = [(w - w0, (w - w0) - (s - s0) / speed) for w, s in samples]
    windows = []  # (mid wall s, min lag)
    start, best = 0.0, None
    for t, lag in lags:
        while t >= start + window_s:
            if best is not None:
                windows.append((start + window_s / 2, best))
            start, best = start + window_s, None
        best = lag if best is None else min(best, lag)
    if best is not None:
        windows.append((start + window_s / 2, best))
    ref = windows[0][1]
    drifts = [(t, (m - ref) * speed * 1e3) for t, m in windows]
    slope_ppm = None
    if len(windows) >= 3:
        n = len(windows)
        mt = sum(t for t, _ in windows) / n
        mm = sum(m for _, m in windows) / n
        var = sum((t - mt) ** 2 for t, _ in windows)
        if var > 0:
            slope_ppm = sum((t - mt) * (m - mm) for t, m in windows) / var * 1e6
    raw = sorted((lag - ref) * speed * 1e3 for _, lag in lags)
    over = sum(1 for x in raw if abs(x) > DRIFT_TARGET_MS)
    return {
        "messages": len(samples),
        "span_wall_s": lags[-1][0],
        "span_sim_s": samples[-1][1] - s0,
        "window_s": window_s,
        "windows": len(windows),
        "max_abs_drift_ms": max(abs(d) for _, d in drifts),
        "final_drift_ms": drifts[-1][1],
        "rate_ppm": slope_ppm,
        "per_message_lag_p50_ms": raw[len(raw) // 2],
        "per_message_lag_p99_ms": raw[min(len(raw) - 1, int(len(raw) * 0.99))],
        "per_message_lag_max_ms": raw[-1],
        "per_message_lag_min_ms": raw[0],
        "messages_lag_over_target": over,
        "drift_every_60s_ms": [round(d, 4) for t, d in drifts[:: max(1, int(round(60 / window_s)))]],
    }


# -- measurements -------------------------------------------------------------------------------------------------


def gcs_heartbeat_bytes(system_id):
    mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=mavlink.MAV_COMP_ID_MISSIONPLANNER)
    msg = mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)
    return msg.pack(mav)


def measure_cpu(args, workdir, log):
    speed = 1.0
    socks = []
    try:
        for _ in range(2):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            socks.append(s)
        argv = [args.bin, "sitl", "--speed", "1"]
        if args.log_dir:
            argv += ["--log-dir", str(Path(workdir) / "cpu-logs")]
        daemon_port = None
        if args.peers == "udpout":
            for s in socks:
                argv += ["--mavlink", f"udpout:127.0.0.1:{s.getsockname()[1]}"]
        else:
            daemon_port = free_udp_port()
            argv += ["--mavlink", f"udpin:127.0.0.1:{daemon_port}"]
        beats = [gcs_heartbeat_bytes(255), gcs_heartbeat_bytes(254)]
        load_start = loadavg()
        log(f"cpu: $ {' '.join(map(str, argv))}   ({args.duration:.0f} s, load {' '.join(load_start)})")
        with Daemon(argv, workdir) as d:
            sel = selectors.DefaultSelector()
            for i, s in enumerate(socks):
                sel.register(s, selectors.EVENT_READ, i)
            parsers = [mavlink.MAVLink(None) for _ in socks]
            for p in parsers:
                p.robust_parsing = True
            datagrams = [0, 0]
            by_type = [Counter(), Counter()]
            bad = [0, 0]
            timed = []  # (wall, sim s) of ATTITUDE, both peers
            t0 = None
            cpu0 = None
            next_beat = 0.0
            next_sample = None
            samples = []  # (wall s since t0, cpu ticks, VmRSS kB)
            startup_deadline = time.monotonic() + STARTUP_TIMEOUT_S
            deadline = math.inf
            while True:
                now = time.monotonic()
                if now >= deadline:
                    break
                if t0 is None and now >= startup_deadline:
                    raise BenchError(f"no telemetry within {STARTUP_TIMEOUT_S:.0f} s:\n{d.tail()}")
                d.check_alive()
                if daemon_port is not None and now >= next_beat:
                    for s, b in zip(socks, beats):
                        s.sendto(b, ("127.0.0.1", daemon_port))
                    next_beat = now + 1.0
                if next_sample is not None and now >= next_sample:
                    samples.append((now - t0, cpu_ticks(d.pid), memory_kb(d.pid).get("VmRSS")))
                    next_sample += args.sample_every
                wake = min(deadline, next_beat if daemon_port is not None else math.inf, next_sample or math.inf)
                for key, _ in sel.select(timeout=max(0.0, min(wake - now, 0.5))):
                    i, s = key.data, key.fileobj
                    while True:
                        try:
                            data = s.recv(65536)
                        except BlockingIOError:
                            break
                        t = time.monotonic()
                        if t0 is None:
                            t0, cpu0 = t, cpu_ticks(d.pid)
                            deadline = t0 + args.duration
                            next_sample = t0 + args.sample_every
                            log(f"cpu: first telemetry {t0 - (startup_deadline - STARTUP_TIMEOUT_S):.2f} s after start")
                        datagrams[i] += 1
                        try:
                            msgs = parsers[i].parse_buffer(data) or []
                        except mavlink.MAVError:
                            bad[i] += 1
                            continue
                        for m in msgs:
                            name = m.get_type()
                            if name == "BAD_DATA":
                                bad[i] += 1
                                continue
                            by_type[i][name] += 1
                            if name == "ATTITUDE":
                                timed.append((t, m.time_boot_ms / 1000.0))
            t1 = time.monotonic()
            cpu1 = cpu_ticks(d.pid)
            mem = memory_kb(d.pid)
            load_end = loadavg()
            own = os.times()
            rc = d.stop()
            summary = d.summary()
        if rc != 0:
            raise BenchError(f"supertwist sitl exited with status {rc} after SIGINT:\n{d.tail()}")
    finally:
        for s in socks:
            s.close()

    wall = t1 - t0
    cpu_pct = (cpu1 - cpu0) / CLK_TCK / wall * 100.0
    per_interval = []
    prev = (0.0, cpu0)
    for t, ticks, _ in samples + [(wall, cpu1, mem.get("VmRSS"))]:
        if t - prev[0] >= 0.5 * args.sample_every:
            per_interval.append((ticks - prev[1]) / CLK_TCK / (t - prev[0]) * 100.0)
            prev = (t, ticks)
    drift = drift_analysis(timed, speed, args.window)
    final_self = summary["sim_s"] - speed * summary["wall_s"]
    res = {
        "command": argv,
        "peers": args.peers,
        "duration_wall_s": wall,
        "cpu_pct_one_core": cpu_pct,
        "cpu_pct_per_interval": {"interval_s": args.sample_every, "min": min(per_interval), "max": max(per_interval)},
        "vmhwm_mb": mem["VmHWM"] / 1024.0,
        "vmrss_end_mb": mem["VmRSS"] / 1024.0,
        "vmrss_max_sampled_mb": max([r for _, _, r in samples if r] + [mem["VmRSS"]]) / 1024.0,
        "drift": drift,
        "daemon_worst_late_ms": summary["worst_late_ms"],
        "daemon_late_ticks": summary["late_ticks"],
        "daemon_final_sim_minus_wall_ms": final_self * 1e3,
        "daemon_summary": summary,
        "received": [
            {"datagrams": datagrams[i], "bad": bad[i], "messages": sum(by_type[i].values()), "by_type": dict(by_type[i])}
            for i in range(2)
        ],
        "bench_process_cpu_pct": (own.user + own.system) / wall * 100.0,
        "loadavg_start": load_start,
        "loadavg_end": load_end,
    }
    res["checks"] = [
        check("CPU at --speed 1, two peers", cpu_pct, "%", CPU_TARGET_PCT, "<="),
        check("peak RSS (VmHWM)", res["vmhwm_mb"], "MB", RSS_TARGET_MB, "<="),
        check(f"max |sim drift| over {wall / 60:.1f} min", drift["max_abs_drift_ms"], "ms", DRIFT_TARGET_MS, "<="),
        check("final sim drift (absolute)", abs(drift["final_drift_ms"]), "ms", DRIFT_TARGET_MS, "<="),
        check(
            "momentary: worst tick start after its deadline (daemon's own)",
            summary["worst_late_ms"],
            "ms",
            DRIFT_TARGET_MS,
            "<=",
        ),
    ]
    return res


def measure_max(args, workdir, log):
    port = free_udp_port()
    argv = [args.bin, "sitl", "--speed", "max", "--mavlink", f"udpin:127.0.0.1:{port}"]
    load_start = loadavg()
    log(f"max: $ {' '.join(map(str, argv))}   ({args.max_seconds:.0f} s, load {' '.join(load_start)})")
    with Daemon(argv, workdir) as d:
        d.wait_for_line(r"simulation running", STARTUP_TIMEOUT_S)
        t0, cpu0 = time.monotonic(), cpu_ticks(d.pid)
        try:
            d.proc.wait(timeout=args.max_seconds)
            raise BenchError(f"supertwist sitl exited by itself with status {d.proc.returncode}:\n{d.tail()}")
        except subprocess.TimeoutExpired:
            pass
        t1, cpu1 = time.monotonic(), cpu_ticks(d.pid)
        mem = memory_kb(d.pid)
        load_end = loadavg()
        rc = d.stop()
        summary = d.summary()
    if rc != 0:
        raise BenchError(f"supertwist sitl exited with status {rc} after SIGINT:\n{d.tail()}")
    ratio = summary["sim_s"] / summary["wall_s"]
    sent = sum(link["datagrams_out"] for link in summary["links"])
    res = {
        "command": argv,
        "sim_s": summary["sim_s"],
        "wall_s": summary["wall_s"],
        "ratio": ratio,
        "ticks_per_wall_s": summary["ticks"] / summary["wall_s"],
        "cpu_pct_one_core": (cpu1 - cpu0) / CLK_TCK / (t1 - t0) * 100.0,
        "vmhwm_mb": mem["VmHWM"] / 1024.0,
        "datagrams_sent": sent,
        "daemon_summary": summary,
        "loadavg_start": load_start,
        "loadavg_end": load_end,
    }
    res["checks"] = [check("--speed max, no peers", ratio, "x real time", MAX_SPEED_TARGET, ">=")]
    return res


def parse_square(stdout):
    def num(s):
        return None if s == "n/a" else float(s)

    out = {}
    m = TRACKING_RE.search(stdout)
    if m:
        out.update(rms_tracking_error_m=num(m[1]), max_tracking_error_m=num(m[2]), tracking_samples=int(m[3]))
    m = HOLD_RE.search(stdout)
    if m:
        out.update(rms_hold_error_m=num(m[1]), max_hold_error_m=num(m[2]))
    m = SPEED_RE.search(stdout)
    if m:
        out.update(
            measured_speed=float(m[1]),
            setpoints_sent=int(m[2]),
            max_setpoint_gap_sim_s=float(m[3]),
            max_setpoint_gap_wall_s=float(m[4]),
            setpoint_gap_limit_s=float(m[5]),
        )
    return out


def flight_csv_error(path, min_z):
    """RMS and max |reference - position| (m) over the rows of the daemon's flight.csv with z above `min_z` (m), and
    the number of such rows: the tracking error at every control tick, as the daemon recorded it."""
    import csv

    sq, worst, n = 0.0, 0.0, 0
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if float(row["z_m"]) <= min_z:
                continue
            e2 = float(row["e_x_m"]) ** 2 + float(row["e_y_m"]) ** 2 + float(row["e_z_m"]) ** 2
            sq += e2
            worst = max(worst, e2)
            n += 1
    if n == 0:
        return None, None, 0
    return math.sqrt(sq / n), math.sqrt(worst), n


def fly_square(args, workdir, speed, log):
    port = free_udp_port()
    records = Path(workdir) / f"square-x{speed:g}-{len(list(Path(workdir).glob(f'square-x{speed:g}-*')))}"
    argv = [args.bin, "sitl", "--speed", f"{speed:g}", "--mavlink", f"udpin:127.0.0.1:{port}", "--log-dir", records]
    opts = ["--connect", f"udpout:127.0.0.1:{port}", "--side", f"{args.side:g}", "--altitude", f"{args.altitude:g}"]
    opts += ["--speed-check", *args.square_arg]
    # The script's own main(), with its figures printed to 1 µm instead of 1 mm (they are a few mm).
    client = [sys.executable, "-c", SQUARE_MAIN, *opts]
    shown = [sys.executable, str(SQUARE_SCRIPT.relative_to(REPO)), *opts]
    load_start = loadavg()
    log(f"square x{speed:g}: $ {' '.join(map(str, argv))}")
    log(f"square x{speed:g}: $ {' '.join(shown)}   (load {' '.join(load_start)})")
    with Daemon(argv, workdir) as d:
        t0 = time.monotonic()
        try:
            p = subprocess.run(client, cwd=REPO, capture_output=True, text=True, timeout=args.square_timeout)
        except subprocess.TimeoutExpired as e:
            raise BenchError(f"offboard_square.py did not finish within {args.square_timeout:.0f} s: {e.stdout}") from e
        wall = time.monotonic() - t0
        d.check_alive()
        rc = d.stop()
        summary = d.summary()
    (records / "client.stdout").write_text(p.stdout + "\n--- stderr ---\n" + p.stderr)
    csv_rms, csv_max, csv_rows = flight_csv_error(records / "flight.csv", args.altitude - 0.5)
    res = {
        "speed": speed,
        "command": argv,
        "client": shown,
        "client_exit": p.returncode,
        "client_wall_s": wall,
        "daemon_exit": rc,
        "daemon_ratio": summary["ratio"],
        "daemon_worst_late_ms": summary["worst_late_ms"],
        "daemon_late_ticks": summary["late_ticks"],
        "loadavg_start": load_start,
        "loadavg_end": loadavg(),
        "flight_csv_rms_error_m": csv_rms,
        "flight_csv_max_error_m": csv_max,
        "flight_csv_rows": csv_rows,
        "csv_min_z": args.altitude - 0.5,
        **parse_square(p.stdout),
    }
    if res.get("rms_tracking_error_m") is None:
        raise BenchError(f"offboard_square.py at x{speed:g} printed no tracking error (exit {p.returncode}):\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    return res


def measure_square(args, workdir, log):
    flights = [fly_square(args, workdir, s, log) for s in args.square_speeds for _ in range(args.square_repeat)]
    checks = []
    for f in flights:
        checks.append(
            check(
                f"square x{f['speed']:g} client exit status (0: flown, landed, disarmed, largest setpoint gap "
                f"<= COM_OF_LOSS_T / 2 simulated)",
                f["client_exit"],
                "",
                0,
                "==",
            )
        )
    by_speed = {}
    for f in flights:
        by_speed.setdefault(f["speed"], []).append(f["rms_tracking_error_m"])
    mean = {s: sum(v) / len(v) for s, v in by_speed.items()}
    spread = {s: (min(v), max(v)) for s, v in by_speed.items()}
    csv = {}
    for f in flights:
        if f["flight_csv_rms_error_m"] is not None:
            csv.setdefault(f["speed"], []).append(f["flight_csv_rms_error_m"])
    csv_mean = {s: sum(v) / len(v) for s, v in csv.items()}
    base = args.square_speeds[0]
    for speed in args.square_speeds[1:]:
        diff = abs(mean[speed] - mean[base])
        tol = max(args.square_rel_tol * mean[base], args.square_abs_tol)
        n = f" (mean of {args.square_repeat})" if args.square_repeat > 1 else ""
        checks.append(
            check(
                f"|RMS tracking x{speed:g} - x{base:g}|{n}: {mean[speed] * 1e3:.3f} vs {mean[base] * 1e3:.3f} mm, "
                f"{diff / mean[base] * 100:.1f} % of x{base:g}",
                diff,
                "m",
                tol,
                "<=",
            )
        )
    return {"flights": flights, "rms_mean_m": mean, "rms_min_max_m": spread, "flight_csv_rms_mean_m": csv_mean, "checks": checks}


def check(what, value, unit, target, op):
    ok = {"<=": value <= target, ">=": value >= target, "==": value == target}[op]
    return {"what": what, "value": value, "unit": unit, "target": target, "op": op, "pass": bool(ok)}


# -- report -------------------------------------------------------------------------------------------------------


def fmt(x, digits=3):
    if x is None:
        return "n/a"
    if isinstance(x, float):
        return f"{x:.{digits}f}"
    return str(x)


def report(results, mach):
    lines = [f"machine: {mach['cpus']} CPUs, {mach['model']}, {fmt(mach['mem_total_mb'], 0)} MB, Linux {mach['kernel']}"]
    if "cpu" in results:
        r = results["cpu"]
        d = r["drift"]
        lines += [
            "",
            f"== --speed 1, two peers ({r['peers']}), {r['duration_wall_s']:.1f} s wall ==",
            f"  $ {' '.join(map(str, r['command']))}",
            f"  load average: start {' '.join(r['loadavg_start'])}, end {' '.join(r['loadavg_end'])}",
            f"  CPU {r['cpu_pct_one_core']:.2f} % of one core (per {r['cpu_pct_per_interval']['interval_s']:.0f} s: "
            f"{r['cpu_pct_per_interval']['min']:.2f}-{r['cpu_pct_per_interval']['max']:.2f} %); this script "
            f"{r['bench_process_cpu_pct']:.2f} %",
            f"  memory: VmHWM {r['vmhwm_mb']:.2f} MB, VmRSS at the end {r['vmrss_end_mb']:.2f} MB",
            f"  drift (simulated - 1 x wall, from {d['messages']} ATTITUDE over {d['span_wall_s']:.1f} s, "
            f"{d['window_s']:g} s windows): max |drift| {d['max_abs_drift_ms']:.3f} ms, final {d['final_drift_ms']:+.3f} ms, "
            f"rate {fmt(d['rate_ppm'], 2)} ppm",
            f"  per-message lag incl. receive jitter: p50 {d['per_message_lag_p50_ms']:+.3f}, p99 "
            f"{d['per_message_lag_p99_ms']:+.3f}, max {d['per_message_lag_max_ms']:+.3f} ms; "
            f"{d['messages_lag_over_target']} of {d['messages']} messages more than {DRIFT_TARGET_MS:g} ms off",
            f"  daemon: worst tick start {r['daemon_worst_late_ms']:.2f} ms after its deadline, {r['daemon_late_ticks']} "
            f"ticks > 20 ms late; simulated - wall at shutdown {r['daemon_final_sim_minus_wall_ms']:+.3f} ms (both printed "
            f"to 1 ms; tick k computes [k, k+1] ms from wall k ms, so -1 to +2 ms is on time)",
        ]
        for i, rx in enumerate(r["received"]):
            lines.append(f"  peer {i + 1}: received {rx['datagrams']} datagrams, {rx['messages']} messages ({rx['bad']} bad)")
        for link in r["daemon_summary"]["links"]:
            lines.append(
                f"  daemon link {link['name']}: sent {link['messages_out']} messages in {link['datagrams_out']} datagrams "
                f"to {link['peers']} peer(s), {link['dropped_full_queue']} dropped on a full queue"
            )
    if "max" in results:
        r = results["max"]
        lines += [
            "",
            f"== --speed max, no peers, {r['wall_s']:.1f} s wall ==",
            f"  $ {' '.join(map(str, r['command']))}",
            f"  load average: start {' '.join(r['loadavg_start'])}, end {' '.join(r['loadavg_end'])}",
            f"  {r['sim_s']:.1f} s simulated in {r['wall_s']:.3f} s wall: {r['ratio']:.0f}x real time "
            f"({r['ticks_per_wall_s']:.0f} ticks/s); CPU {r['cpu_pct_one_core']:.1f} % of one core; VmHWM {r['vmhwm_mb']:.2f} MB; "
            f"{r['datagrams_sent']} datagrams sent",
        ]
    if "square" in results:
        lines += ["", "== offboard square (scripts/offboard_square.py) =="]
        for speed, (lo, hi) in results["square"]["rms_min_max_m"].items():
            m = results["square"]["rms_mean_m"][speed]
            c = results["square"]["flight_csv_rms_mean_m"].get(speed)
            lines.append(
                f"  x{speed:g}: RMS tracking error (client) mean {m * 1e3:.3f} mm, min {lo * 1e3:.3f}, max {hi * 1e3:.3f} mm; "
                f"daemon's flight.csv mean {fmt(c * 1e3 if c is not None else None)} mm"
            )
        for f in results["square"]["flights"]:
            lines += [
                f"  x{f['speed']:g}: $ {' '.join(map(str, f['command']))}",
                f"        $ {' '.join(f['client'])}",
                f"        load average: start {' '.join(f['loadavg_start'])}, end {' '.join(f['loadavg_end'])}",
                f"        tracking error RMS {fmt(f.get('rms_tracking_error_m'), 5)} m, max {fmt(f.get('max_tracking_error_m'), 5)} m "
                f"over {f.get('tracking_samples')} samples; corner hold RMS {fmt(f.get('rms_hold_error_m'), 4)} m, "
                f"max {fmt(f.get('max_hold_error_m'), 4)} m",
                f"        daemon's flight.csv, every tick above {f.get('csv_min_z', 0):g} m: RMS "
                f"{fmt(f['flight_csv_rms_error_m'], 5)} m, max {fmt(f['flight_csv_max_error_m'], 5)} m over {f['flight_csv_rows']} ticks",
                f"        measured speed x{fmt(f.get('measured_speed'), 2)} (daemon x{f['daemon_ratio']:.2f}); largest setpoint gap "
                f"{fmt(f.get('max_setpoint_gap_sim_s'))} s simulated; client exit {f['client_exit']} after {f['client_wall_s']:.1f} s; "
                f"worst tick {f['daemon_worst_late_ms']:.2f} ms late",
            ]
    lines += ["", "== targets =="]
    for name in ("cpu", "max", "square"):
        for c in results.get(name, {}).get("checks", []):
            digits = 5 if c["unit"] == "m" else 3
            value = fmt(c["value"], digits) if isinstance(c["value"], float) else str(c["value"])
            target = fmt(c["target"], digits) if isinstance(c["target"], float) else str(c["target"])
            lines.append(f"  {'PASS' if c['pass'] else 'FAIL'}  {c['what']}: {value} {c['unit']} (target {c['op']} {target})")
    for name, err in results.get("errors", {}).items():
        lines.append(f"  ERROR {name}: {err.splitlines()[0] if err else ''}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bin", help="the supertwist binary (default $SUPERTWIST_BIN, else target/release/supertwist)")
    ap.add_argument("--only", action="append", choices=["cpu", "max", "square"], help="run only this measurement (repeatable)")
    ap.add_argument("--quick", action="store_true", help="short runs for a smoke check (cpu 20 s, max 5 s, a 2 m square)")
    ap.add_argument("--json", type=Path, help="also write every figure to this file")
    ap.add_argument("--keep", type=Path, help="keep the daemons' logs and the client outputs in this directory")
    g = ap.add_argument_group("cpu")
    g.add_argument("--duration", type=float, help="wall seconds at --speed 1 (default 600; --quick 20)")
    g.add_argument("--peers", choices=["udpout", "udpin"], default="udpout", help="how the two ground stations connect (default udpout)")
    g.add_argument("--log-dir", action="store_true",
                   help="run the daemon with --log-dir (flight.csv, flight.ulg, mavlink.tlog into the work directory)")
    g.add_argument("--window", type=float, default=1.0, help="wall seconds per drift window (default 1)")
    g.add_argument("--sample-every", type=float, help="wall seconds between CPU/RSS samples (default 30; --quick 5)")
    g = ap.add_argument_group("max")
    g.add_argument("--max-seconds", type=float, help="wall seconds at --speed max (default 20; --quick 5)")
    g = ap.add_argument_group("square")
    g.add_argument("--square-speeds", type=lambda s: [float(x) for x in s.split(",")], default=[1.0, 20.0],
                   help="comma-separated speeds, the first is the baseline (default 1,20)")
    g.add_argument("--side", type=float, help="side of the square, m (default 5; --quick 2)")
    g.add_argument("--altitude", type=float, default=3.0, help="altitude, m (default 3)")
    g.add_argument("--square-arg", action="append", default=[], help="extra argument for offboard_square.py, same at every speed (repeatable)")
    g.add_argument("--square-timeout", type=float, default=900.0, help="wall seconds one flight may take (default 900)")
    g.add_argument("--square-repeat", type=int, default=1, help="flights per speed, compared by their mean RMS (default 1)")
    g.add_argument("--square-rel-tol", type=float, default=0.10, help="'same tracking error': relative tolerance on the RMS (default 0.10)")
    g.add_argument("--square-abs-tol", type=float, default=0.001,
                   help="... or absolute, m, whichever is larger (default 0.001, the 1 mm the script prints)")
    args = ap.parse_args(argv)
    q = args.quick
    args.duration = args.duration if args.duration is not None else (20.0 if q else 600.0)
    args.max_seconds = args.max_seconds if args.max_seconds is not None else (5.0 if q else 20.0)
    args.sample_every = args.sample_every if args.sample_every is not None else (5.0 if q else 30.0)
    args.side = args.side if args.side is not None else (2.0 if q else 5.0)
    only = args.only or ["cpu", "max", "square"]

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    try:
        args.bin = daemon_binary(args.bin)
    except BenchError as e:
        log(f"error: {e}")
        return 2
    if args.keep:
        args.keep.mkdir(parents=True, exist_ok=True)
        workdir_ctx = None
        workdir = str(args.keep)
    else:
        workdir_ctx = tempfile.TemporaryDirectory(prefix="bench-sitl-")
        workdir = workdir_ctx.name
    mach = machine()
    results = {"machine": mach, "binary": str(args.bin), "errors": {}}
    measure = {"cpu": measure_cpu, "max": measure_max, "square": measure_square}
    try:
        for name in ("cpu", "max", "square"):
            if name not in only:
                continue
            try:
                results[name] = measure[name](args, workdir, log)
            except (BenchError, OSError) as e:
                results["errors"][name] = str(e)
                log(f"{name}: could not measure: {e}")
    except KeyboardInterrupt:
        log("interrupted")
        return 2
    finally:
        if workdir_ctx is not None:
            workdir_ctx.cleanup()
    print(report(results, mach))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2, default=str) + "\n")
    if results["errors"]:
        return 2
    checks = [c for n in ("cpu", "max", "square") for c in results.get(n, {}).get("checks", [])]
    return 0 if all(c["pass"] for c in checks) else 1


if __name__ == "__main__":
    sys.exit(main())
