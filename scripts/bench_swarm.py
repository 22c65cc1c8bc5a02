#!/usr/bin/env python3
"""Measure `supertwist sitl --vehicles N` (a swarm in one process, stepped in lockstep) for several N and print a
Markdown table.

    .venv-test/bin/python scripts/bench_swarm.py                    # N = 1, 10, 100, 250, 500, 1000; ~10 min
    .venv-test/bin/python scripts/bench_swarm.py --quick            # N = 1, 10, 100 over 5 s each (~1 min)
    .venv-test/bin/python scripts/bench_swarm.py --counts 1,50 --duration 60 --json out/bench-swarm.json

Each run is

    supertwist sitl --vehicles N --no-api --world realistic --mission mission/survey.plan --auto-start --speed 1

PX4's layout with the GCS link only: vehicle i binds 127.0.0.1:18570+i and sends its telemetry to 127.0.0.1:14550,
where this script binds a UDP socket and counts what arrives (datagrams, MAVLink frames, distinct senders), so that
the telemetry has a peer, as it would with a ground station. Every vehicle flies the survey from its own home on
the grid (3 m apart), which lasts ~140 simulated seconds: longer than the warm-up and the measurement.

The measurement window runs between two of the daemon's own rate lines on stderr (every 5 s wall: `t = 20.0 s
simulated: 1.00x real time over the last 5 s; 0 ticks late so far`): the first one at least `--warmup` seconds
after `simulation running`, and the first one at least `--duration` seconds after that. At each of the two lines,
as it is read, the script samples the process's CPU time (utime + stime from /proc/PID/stat), its memory (VmRSS
and VmHWM from /proc/PID/status) and its telemetry counters, so that every figure is over the same simulated
interval the lines give:

- real-time factor: simulated seconds over wall seconds in the window. Simulated time is each rate line's factor
  times the wall time since the line before it (the factor has 2 decimals, the line's `t` only 1), the wall times
  those of the lines' arrival here. Also: the lowest factor a line reported in the window, and, as a cross-check
  independent of the lines, the factor the telemetry gives (the newest ATTITUDE.time_boot_ms heard at 14550 at
  each end of the window). At `--speed 1` a run that cannot keep up shows a factor below 1: what it reached. One
  vehicle alone prints no rate lines: its window is timed here and its simulated time is the telemetry's.
- CPU: seconds of CPU per simulated second (total, and per vehicle in ms), and % of one core over wall time.
- memory: VmRSS and VmHWM (the peak) at the end of the window, in MB (10^6 bytes), total and per vehicle.
- telemetry: MAVLink frames received per wall second at 14550 (total and per vehicle), the distinct senders heard
  in the window (should be N), and what the kernel dropped at this script's socket (the `drops` of /proc/net/udp:
  datagrams this script did not read in time, not the daemon's doing).
- missed ticks: the `ticks late so far` counter's increase over the window, and after the stop (SIGINT) the final
  `stopped after …` line's `ticks more than 20 ms late` and its worst start after a deadline.

A run whose daemon does not start, does not print rate lines, or does not stop on SIGINT within `--stop-timeout`
is reported with what was measured (SIGKILL after the timeout) and the script carries on with the next N.

Exit status: 0 if every run was measured, 2 if one could not be (the table says which).
"""

import argparse
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
GCS_PORT = 14550
DEFAULT_COUNTS = (1, 10, 100, 250, 500, 1000)
QUICK_COUNTS = (1, 10, 100)
PAGE = os.sysconf("SC_PAGE_SIZE")
CLK_TCK = os.sysconf("SC_CLK_TCK")

RATE_RE = re.compile(
    r"t = ([0-9.]+) s simulated: ([0-9.]+)x real time over the last ([0-9.]+) s; (\d+) ticks? late so far"
)
STOPPED_RE = re.compile(
    r"stopped after ([0-9.]+) s simulated in ([0-9.]+) s wall \(([0-9.]+)x real time, (\d+) ticks; worst start "
    r"([0-9.]+) ms after its deadline, (\d+) ticks? more than 20 ms late\)"
)
SWARM_RE = re.compile(r"^swarm: (\d+) vehicles?, ([0-9.]+)x real time, (\d+) collisions?(.*)$", re.M)


# -- /proc ---------------------------------------------------------------------------------------------------------


def cpu_seconds(pid):
    """utime + stime of `pid` (s), from /proc/PID/stat (fields 14 and 15, after the parenthesised name)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def memory_mb(pid):
    """(VmRSS, VmHWM) of `pid` in MB (10^6 bytes)."""
    out = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                out[key] = int(value.split()[0]) * 1024 / 1e6
    return out.get("VmRSS", float("nan")), out.get("VmHWM", float("nan"))


def socket_drops(port):
    """The kernel's `drops` counter of the UDP socket bound to 127.0.0.1:`port` (/proc/net/udp), or None."""
    want = f"0100007F:{port:04X}"
    try:
        with open("/proc/net/udp") as f:
            next(f)
            for line in f:
                cols = line.split()
                if cols[1] == want:
                    return int(cols[-1])
    except (OSError, ValueError, IndexError):
        pass
    return None


# -- the telemetry sink ----------------------------------------------------------------------------------------------


class Sink:
    """A UDP socket on 127.0.0.1:14550, read by a thread that counts datagrams, bytes, MAVLink frames and the
    distinct source addresses."""

    def __init__(self, port):
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 16 << 20)
        except OSError:
            pass
        self.sock.bind(("127.0.0.1", port))  # raises if taken
        self.sock.settimeout(0.2)
        self.datagrams = 0
        self.frames = 0
        self.bytes = 0
        self.senders = set()
        self.boot_ms = None  # the latest ATTITUDE's time_boot_ms: the simulated time the telemetry says
        self._stop = False
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="sink", daemon=True)
        self._thread.start()

    def _run(self):
        buf = bytearray(65536)
        view = memoryview(buf)
        recv = self.sock.recvfrom_into
        while not self._stop:
            try:
                n, addr = recv(buf)
            except socket.timeout:
                continue
            except OSError:
                return
            frames = 0
            boot = None
            i = 0
            while i + 2 < n:  # MAVLink 2 (0xFD) and 1 (0xFE) frames, back to back in one datagram
                magic = view[i]
                if magic == 0xFD:
                    length = view[i + 1]
                    if i + 14 <= n and view[i + 7] == 30 and view[i + 8] == 0 and view[i + 9] == 0 and length >= 4:
                        boot = int.from_bytes(view[i + 10 : i + 14], "little")  # ATTITUDE.time_boot_ms
                    i += 12 + length + (13 if view[i + 2] & 1 else 0)
                elif magic == 0xFE:
                    i += 8 + view[i + 1]
                else:
                    break
                frames += 1
            with self._lock:
                self.datagrams += 1
                self.frames += frames
                self.bytes += n
                self.senders.add(addr)
                if boot is not None and (self.boot_ms is None or boot > self.boot_ms):
                    self.boot_ms = boot

    def snapshot(self):
        """{datagrams, frames, bytes, senders since the last snapshot, boot_s}; resets the set of senders."""
        with self._lock:
            s = {
                "datagrams": self.datagrams,
                "frames": self.frames,
                "bytes": self.bytes,
                "senders": self.senders,
                "boot_s": None if self.boot_ms is None else self.boot_ms / 1e3,
            }
            self.senders = set()
        return s

    def close(self):
        self._stop = True
        self._thread.join(timeout=2)
        self.sock.close()


# -- one run ---------------------------------------------------------------------------------------------------------


class Stderr:
    """The daemon's stderr read by a thread: every line with its arrival time (monotonic), the rate lines parsed,
    and a callback run on each rate line as it arrives (to sample /proc at that moment)."""

    def __init__(self, stream, log, on_rate):
        self.lines = []
        self.rates = []  # (arrival, sim_s, factor, over_s, late_so_far)
        self.running_at = None
        self.on_rate = on_rate
        self.log = log
        self._thread = threading.Thread(target=self._run, args=(stream,), name="stderr", daemon=True)
        self._thread.start()

    def _run(self, stream):
        for raw in stream:
            now = time.monotonic()
            line = raw.decode("utf-8", "replace").rstrip("\n")
            self.lines.append(line)
            self.log.write(line + "\n")
            if self.running_at is None and "simulation running" in line:
                self.running_at = now
            m = RATE_RE.search(line)
            if m:
                rate = (now, float(m[1]), float(m[2]), float(m[3]), int(m[4]))
                self.rates.append(rate)
                self.on_rate(rate)

    def join(self, timeout):
        self._thread.join(timeout)


def run_one(args, n, workdir):
    """Measure one swarm of `n`; returns a dict of figures (with `error` set if something could not be
    measured)."""
    res = {"vehicles": n}
    argv = [args.bin, "sitl", "--vehicles", str(n), "--no-api", "--world", args.world, "--mission", args.mission]
    argv += ["--auto-start", "--speed", args.speed]
    if args.sim_threads:
        argv += ["--sim-threads", str(args.sim_threads)]
    res["argv"] = argv
    try:
        sink = Sink(GCS_PORT)
    except OSError as e:
        res["error"] = f"cannot bind 127.0.0.1:{GCS_PORT} for the telemetry: {e}"
        return res
    log_path = Path(workdir) / f"vehicles-{n}.stderr"
    samples = []  # dicts: at (monotonic), sim_s, factor, late (None without a rate line), cpu_s, rss, hwm, sink, drops
    lock = threading.Lock()
    proc = None
    err = None
    stdout_chunks = []
    start = end = None
    try:
        with open(log_path, "w") as log:
            t_start = time.monotonic()
            proc = subprocess.Popen(
                argv,
                cwd=workdir,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env=dict(os.environ, NO_COLOR="1", RUST_LOG=os.environ.get("RUST_LOG", "info")),
            )
            pid = proc.pid

            def sample(rate=None):
                at = time.monotonic() if rate is None else rate[0]
                try:
                    cpu, (rss, hwm) = cpu_seconds(pid), memory_mb(pid)
                except OSError:
                    return
                snap = sink.snapshot()
                entry = {"at": at, "cpu_s": cpu, "rss": rss, "hwm": hwm, "sink": snap, "drops": socket_drops(GCS_PORT)}
                if rate is None:
                    entry.update(sim_s=snap["boot_s"], factor=None, late=None)
                else:
                    entry.update(sim_s=rate[1], factor=rate[2], late=rate[4])
                with lock:
                    samples.append(entry)

            err = Stderr(proc.stderr, log, sample)
            out_thread = threading.Thread(target=lambda: stdout_chunks.append(proc.stdout.read()), daemon=True)
            out_thread.start()

            # The window: from a rate line >= warmup after `simulation running` to one >= duration after it. Without
            # rate lines (one vehicle prints none), from a sample at warmup to one at warmup + duration, simulated
            # time from the telemetry's ATTITUDE.time_boot_ms.
            deadline = time.monotonic() + args.startup_timeout + args.warmup + args.duration + 30
            timed = False
            while end is None:
                now = time.monotonic()
                if proc.poll() is not None:
                    res["error"] = f"the daemon exited with status {proc.returncode} before the window ended"
                    break
                if now > deadline:
                    res["error"] = "no rate line closed the window in time (the daemon stalled?)"
                    break
                running = err.running_at
                if running is None:
                    if now - t_start > args.startup_timeout:
                        res["error"] = f"no `simulation running` within {args.startup_timeout:.0f} s"
                        break
                    time.sleep(0.05)
                    continue
                if not timed and not err.rates and now - running > args.warmup + 7.0:
                    timed = True  # no rate lines: sample on a timer
                    res["sim_time_from"] = "telemetry (ATTITUDE.time_boot_ms): the daemon printed no rate lines"
                    sample()
                    start = len(samples) - 1
                    next_at = samples[start]["at"] + args.duration
                if timed:
                    if now >= next_at:
                        sample()
                        end = len(samples) - 1
                    time.sleep(0.05)
                    continue
                with lock:
                    rates = [i for i, e in enumerate(samples) if e["factor"] is not None]
                for i in rates:
                    if start is None and samples[i]["at"] - running >= args.warmup - 0.5:
                        start = i
                    long_enough = start is not None and samples[i]["at"] - samples[start]["at"] >= args.duration - 0.5
                    if i != start and long_enough:
                        end = i
                        break
                time.sleep(0.05)
            res.setdefault("sim_time_from", "the daemon's rate lines")
            res["startup_s"] = None if err.running_at is None else round(err.running_at - t_start, 3)

            # stop
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=args.stop_timeout)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(timeout=10)
                    res["error"] = (
                        res.get("error", "") + f"; did not stop within {args.stop_timeout:.0f} s of SIGINT (killed)"
                    ).lstrip("; ")
            res["exit_status"] = proc.returncode
            err.join(10)
            out_thread.join(10)
    finally:
        sink.close()
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
    stdout = b"".join(c for c in stdout_chunks if c).decode("utf-8", "replace")
    res["stderr_log"] = str(log_path)

    if start is not None and end is None and len(samples) > start + 1:
        end = len(samples) - 1  # a partial window: report what was measured
        res["partial_window"] = True
    if start is not None and end is not None:
        s0, s1 = samples[start], samples[end]
        inside = samples[start + 1 : end + 1]
        wall = s1["at"] - s0["at"]
        if s1["factor"] is not None:
            # each rate line's factor (2 decimals) over the wall time since the previous line: its `t` has 1 decimal
            sim = sum(e["factor"] * (e["at"] - prev["at"]) for prev, e in zip(samples[start:end], inside))
        else:
            sim = None if s0["sim_s"] is None or s1["sim_s"] is None else s1["sim_s"] - s0["sim_s"]
        cpu = s1["cpu_s"] - s0["cpu_s"]
        frames = s1["sink"]["frames"] - s0["sink"]["frames"]
        boot = (s0["sink"]["boot_s"], s1["sink"]["boot_s"])
        factors = [e["factor"] for e in inside if e["factor"] is not None]
        per = lambda x, d: None if x is None or not d else x / d  # noqa: E731
        res.update(
            window_wall_s=round(wall, 3),
            window_sim_s=None if sim is None else round(sim, 3),
            real_time_factor=per(sim, wall),
            telemetry_real_time_factor=per(None if None in boot else boot[1] - boot[0], wall),
            min_reported_factor=min(factors) if factors else None,
            cpu_s_per_sim_s=per(cpu, sim),
            cpu_ms_per_vehicle_per_sim_s=per(None if not sim else 1e3 * cpu / sim, n),
            cpu_pct_of_core=per(100.0 * cpu, wall),
            vm_rss_mb=s1["rss"],
            vm_hwm_mb=s1["hwm"],
            vm_rss_mb_per_vehicle=s1["rss"] / n,
            vm_hwm_mb_per_vehicle=s1["hwm"] / n,
            telemetry_msgs_per_s=per(frames, wall),
            telemetry_msgs_per_s_per_vehicle=per(per(frames, wall), n),
            telemetry_datagrams_per_s=per(s1["sink"]["datagrams"] - s0["sink"]["datagrams"], wall),
            telemetry_mbit_per_s=per(8e-6 * (s1["sink"]["bytes"] - s0["sink"]["bytes"]), wall),
            senders_heard=len(set().union(*(e["sink"]["senders"] for e in inside))),
            sink_drops=None if s0["drops"] is None or s1["drops"] is None else s1["drops"] - s0["drops"],
            late_ticks_in_window=None if s0["late"] is None or s1["late"] is None else s1["late"] - s0["late"],
            late_ticks_total=s1["late"],
        )
    elif "error" not in res:
        res["error"] = "no measurement window"
    rates = [e for e in samples if e["factor"] is not None]
    if rates:
        res["last_rate_line"] = {"sim_s": rates[-1]["sim_s"], "factor": rates[-1]["factor"], "late": rates[-1]["late"]}
    text = "\n".join(err.lines) if err is not None else ""
    m = STOPPED_RE.search(text)
    if m:
        res.update(
            final_sim_s=float(m[1]),
            final_wall_s=float(m[2]),
            final_real_time_factor=float(m[3]),
            final_ticks=int(m[4]),
            worst_late_ms=float(m[5]),
            ticks_over_20ms_late=int(m[6]),
        )
    else:
        res.setdefault("error", "no `stopped after` line on stderr")
    m = SWARM_RE.search(stdout)
    if m:
        res["swarm_line"] = m[0]
        res["collisions"] = int(m[3])
    return res


# -- the report ------------------------------------------------------------------------------------------------------


def fmt(v, spec):
    if v is None:
        return "—"
    if isinstance(v, float) and v != v:
        return "—"
    return format(v, spec)


COLUMNS = [
    ("N", "vehicles", "d"),
    ("real time ×", "real_time_factor", ".3f"),
    ("lowest 5-s ×", "min_reported_factor", ".2f"),
    ("telemetry ×", "telemetry_real_time_factor", ".3f"),
    ("CPU s / sim s", "cpu_s_per_sim_s", ".3f"),
    ("CPU ms / vehicle / sim s", "cpu_ms_per_vehicle_per_sim_s", ".2f"),
    ("CPU % core", "cpu_pct_of_core", ".1f"),
    ("VmRSS MB", "vm_rss_mb", ".1f"),
    ("VmHWM MB", "vm_hwm_mb", ".1f"),
    ("HWM MB / vehicle", "vm_hwm_mb_per_vehicle", ".3f"),
    ("msgs/s at 14550", "telemetry_msgs_per_s", ".0f"),
    ("msgs/s / vehicle", "telemetry_msgs_per_s_per_vehicle", ".1f"),
    ("senders", "senders_heard", "d"),
    ("sink drops", "sink_drops", "d"),
    ("late ticks (window)", "late_ticks_in_window", "d"),
    ("late ticks (so far)", "late_ticks_total", "d"),
    ("ticks > 20 ms late (end)", "ticks_over_20ms_late", "d"),
    ("worst late ms", "worst_late_ms", ".2f"),
    ("collisions", "collisions", "d"),
]


def table(results):
    lines = ["| " + " | ".join(c[0] for c in COLUMNS) + " |", "|" + "|".join("---:" for _ in COLUMNS) + "|"]
    for r in results:
        lines.append("| " + " | ".join(fmt(r.get(key), spec) for _, key, spec in COLUMNS) + " |")
    notes = [f"- N = {r['vehicles']}: {r['error']}" for r in results if r.get("error")]
    notes += [
        f"- N = {r['vehicles']}: partial window ({r['window_wall_s']} s)" for r in results if r.get("partial_window")
    ]
    notes += [
        f"- N = {r['vehicles']}: simulated time from {r['sim_time_from']}"
        for r in results
        if r.get("sim_time_from", "").startswith("telemetry")
    ]
    return "\n".join(lines + ([""] + notes if notes else []))


def marginal_memory(results):
    """VmHWM per added vehicle against the smallest N measured (MB)."""
    done = [r for r in results if r.get("vm_hwm_mb") is not None]
    if len(done) < 2:
        return []
    base = min(done, key=lambda r: r["vehicles"])
    out = []
    for r in done:
        if r["vehicles"] > base["vehicles"]:
            per = (r["vm_hwm_mb"] - base["vm_hwm_mb"]) / (r["vehicles"] - base["vehicles"])
            out.append(f"N = {r['vehicles']}: {per:.3f} MB VmHWM per vehicle beyond N = {base['vehicles']}")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--counts", help=f"vehicle counts, comma-separated (default {','.join(map(str, DEFAULT_COUNTS))})")
    ap.add_argument("--duration", type=float, help="measurement window, wall seconds (default 20; --quick 5)")
    ap.add_argument("--warmup", type=float, default=5.0, help="wall seconds after `simulation running` (default 5)")
    ap.add_argument("--quick", action="store_true", help="counts 1,10,100 over 5 s each")
    ap.add_argument("--bin", default=os.environ.get("SUPERTWIST_BIN", str(REPO / "target" / "release" / "supertwist")))
    ap.add_argument("--mission", default=str(REPO / "mission" / "survey.plan"), help="default mission/survey.plan")
    ap.add_argument("--world", default="realistic")
    ap.add_argument("--speed", default="1", help="--speed of the daemon (default 1)")
    ap.add_argument("--sim-threads", type=int, help="--sim-threads of the daemon (default: the daemon's own)")
    ap.add_argument("--startup-timeout", type=float, default=60.0, help="to `simulation running` (s, default 60)")
    ap.add_argument("--stop-timeout", type=float, default=30.0, help="SIGINT to exit (s, default 30)")
    ap.add_argument("--json", help="write the results here too")
    ap.add_argument("--workdir", help="keep the daemons' stderr here (default: a temporary directory)")
    args = ap.parse_args(argv)
    counts = args.counts or (",".join(map(str, QUICK_COUNTS)) if args.quick else None)
    counts = [int(c) for c in counts.split(",")] if counts else list(DEFAULT_COUNTS)
    if args.duration is None:
        args.duration = 5.0 if args.quick else 20.0
    if not Path(args.bin).is_file():
        print(f"{args.bin} not found: run `cargo build --release` or pass --bin", file=sys.stderr)
        return 2
    args.mission = str(Path(args.mission).resolve())

    tmp = None
    workdir = args.workdir
    if workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="bench-swarm-")
        workdir = tmp.name
    Path(workdir).mkdir(parents=True, exist_ok=True)
    results = []
    try:
        for n in counts:
            print(f"N = {n}: measuring {args.duration:g} s after {args.warmup:g} s of warm-up ...", file=sys.stderr)
            r = run_one(args, n, workdir)
            results.append(r)
            brief = {k: r.get(k) for k in ("real_time_factor", "cpu_s_per_sim_s", "vm_hwm_mb",
                                           "telemetry_msgs_per_s", "late_ticks_in_window", "error")}
            print(f"N = {n}: {json.dumps(brief)}", file=sys.stderr)
    except KeyboardInterrupt:
        print("interrupted: the table holds the runs done", file=sys.stderr)
    finally:
        report = table(results)
        extra = marginal_memory(results)
        print(f"\n`sitl --vehicles N --no-api --world {args.world} --mission {Path(args.mission).name} --auto-start "
              f"--speed {args.speed}`, {args.duration:g} s window after {args.warmup:g} s, {os.cpu_count()} CPUs\n")
        print(report)
        if extra:
            print("\n" + "\n".join(f"- {x}" for x in extra))
        if args.json:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(json.dumps({"args": vars(args), "results": results}, indent=2, default=str))
        if tmp is not None:
            tmp.cleanup()
    return 2 if any(r.get("error") for r in results) or len(results) < len(counts) else 0


if __name__ == "__main__":
    sys.exit(main())
