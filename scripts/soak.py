#!/usr/bin/env python3
"""Soak `supertwist sitl` at `--speed 1` with several ground stations and print what it costs and what it loses.

    .venv-test/bin/python scripts/soak.py                   # 30 minutes, 8 peers
    .venv-test/bin/python scripts/soak.py --minutes 3 --json out/soak.json

Each peer is a UDP socket with its own system id (200 + i) on the daemon's one `udpin` link, sending a GCS HEARTBEAT
each second and running jobs in turn, with a pause of `--pause` s between them:

upload  a mission of 10-30 waypoints (MISSION_COUNT, then each MISSION_ITEM_INT the vehicle asks for); done at the
        MISSION_ACK addressed to this peer. ACCEPTED counts as an upload; DENIED (another peer's transfer in
        progress: one transfer at a time, as PX4) as a busy answer, which is a reply too.
params  a storm: 40 PARAM_REQUEST_READs at once by index, then a PARAM_SET of each of those parameters to the value
        it already has, each answered by a PARAM_VALUE. The indexes a peer reads are its own (index mod peers =
        its number), so no other peer's answer counts for it.

With `--stream HZ`, besides the jobs, even peers stream LOCAL_NED position setpoints and odd peers PARAM_REQUEST_READs
of their own indexes at HZ (`--peers 16 --stream 50`: sixteen ground stations at 50 Hz).

A request (an upload or one parameter read or set) not answered within `--lost-after` s is lost.

Memory: VmRSS of the daemon every `--sample` s; start is the first sample after the first minute (or a fifth of the
run, if shorter), end the last; slope is the least-squares fit over those samples (kB per minute); VmHWM at the end.

Time: the ATTITUDE messages peer 0 receives carry time_boot_ms (simulated). Per 10-s window, the smallest
(wall - simulated) lag is taken (the message least delayed on its way to this script), and the drift is its change
from the first window, in ms: `max |drift|` over the run is what the issue asks to keep within 2 ms (bench_sitl.py's
method, shared with it).

Exit status: 0 when nothing was lost and the drift is within 2 ms, 1 otherwise, 2 when the soak could not run.
"""

import argparse
import json
import random
import selectors
import socket
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_sitl  # noqa: E402
from bench_sitl import BenchError, Daemon, daemon_binary, drift_analysis, free_udp_port, loadavg, memory_kb  # noqa: E402

mavlink = bench_sitl.mavlink

HOME = (47.397742, 8.545594)
LINK_EXTRA_RE = __import__("re").compile(
    r"link (.+?): .*?(\d+) inbound queue full, (\d+) rate-limited; peer table: (\d+) evicted, (\d+) refused; .*?; "
    r"(\d+) dropped on a full queue"
)


class Peer:
    """One ground station: its socket, its parser, its job."""

    def __init__(self, i, peers, to, rng, args):
        self.i = i
        self.peers = peers
        self.to = to
        self.rng = rng
        self.args = args
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.sysid = 200 + i
        self.compid = mavlink.MAV_COMP_ID_MISSIONPLANNER
        self.mav = mavlink.MAVLink(None, srcSystem=self.sysid, srcComponent=self.compid)
        self.mav.robust_parsing = True
        self.next_beat = 0.0
        self.job = None
        self.next_job = time.monotonic() + 0.2 * i
        self.turn = i % 2
        self.params = {}  # index -> (name, value, type), learned from the answers
        self.count = None
        self.stats = dict(uploads=0, busy=0, upload_failed=0, reads=0, sets=0, answered=0, lost=0)
        self.lost_log = []
        self.stream_owed = {}  # index -> times sent, for the 50 Hz reads of --stream
        self.next_stream = time.monotonic() + 1.0
        self.streamed = 0
        self.delays = []  # parameter replies (s)
        self.upload_s = []  # MISSION_COUNT to MISSION_ACK (s)

    def send(self, msg):
        self.sock.sendto(msg.pack(self.mav), self.to)

    def mine(self):
        return [k for k in range(self.i, self.count, self.peers)] if self.count else []

    def start_job(self, now):
        kinds = ["upload", "params"]
        kind = kinds[self.turn % 2]
        self.turn += 1
        if kind == "upload":
            n = self.rng.randint(10, 30)
            self.job = {"kind": "upload", "n": n, "since": now}
            self.send(self.mav.mission_count_encode(1, 1, n, mavlink.MAV_MISSION_TYPE_MISSION))
        else:
            # index -> times sent (not yet answered)
            self.job = {"kind": "params", "owed": {}, "since": now, "sets_sent": False}
            if self.count is None:
                self.send(self.mav.param_request_read_encode(1, 1, b"", self.i))
                self.job["owed"][self.i] = [now]
                self.stats["reads"] += 1
                return
            for k in self.rng.sample(self.mine(), min(40, len(self.mine()))):
                self.send(self.mav.param_request_read_encode(1, 1, b"", k))
                self.job["owed"].setdefault(k, []).append(now)
                self.stats["reads"] += 1

    def item(self, seq):
        lat = int((HOME[0] + 0.0001 * (seq % 7)) * 1e7)
        lon = int((HOME[1] + 0.0001 * (seq % 5)) * 1e7)
        return self.mav.mission_item_int_encode(
            1, 1, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1,
            0.0, 2.0, 0.0, float("nan"), lat, lon, 10.0 + seq % 3, mavlink.MAV_MISSION_TYPE_MISSION,
        )

    def on_message(self, m, now):
        t = m.get_type()
        job = self.job
        if t == "PARAM_VALUE":
            if self.count is None:
                self.count = m.param_count
            if m.param_index % self.peers == self.i:
                self.params[m.param_index] = (m.param_id, m.param_value, m.param_type)
            owed = [job["owed"]] if job and job["kind"] == "params" else []
            for table in owed + [self.stream_owed]:
                sent = table.get(m.param_index)
                if sent:
                    self.delays.append(now - sent.pop(0))
                    self.stats["answered"] += 1
                    if not sent:
                        del table[m.param_index]
                    break
        elif job and job["kind"] == "upload" and getattr(m, "target_system", None) == self.sysid:
            if t in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and m.seq < job["n"]:
                job["last"] = (t, m.seq, round(now - job["since"], 3))
                self.send(self.item(m.seq))
            elif t == "MISSION_ACK":
                self.upload_s.append(now - job["since"])
                if m.type == mavlink.MAV_MISSION_ACCEPTED:
                    self.stats["uploads"] += 1
                elif m.type == mavlink.MAV_MISSION_DENIED:
                    self.stats["busy"] += 1
                else:
                    self.stats["upload_failed"] += 1
                self.end_job(now)

    def end_job(self, now):
        self.job = None
        self.next_job = now + self.rng.uniform(0.5, 1.5) * self.args.pause

    def poll(self, now):
        """Heartbeats, job starts, timeouts, the second half of a storm."""
        if now >= self.next_beat:
            self.send(self.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE))
            self.next_beat = now + 1.0
        self.poll_stream(now)
        job = self.job
        if job is None:
            if now >= self.next_job:
                self.start_job(now)
            return
        lost_after = self.args.lost_after
        if job["kind"] == "upload":
            if now - job["since"] > lost_after:
                self.stats["lost"] += 1
                self.lost_log.append(f"peer {self.i}: upload of {job['n']} items, last request {job.get('last')}")
                self.end_job(now)
            return
        for k in list(job["owed"]):
            sent = job["owed"][k]
            while sent and now - sent[0] > lost_after:
                sent.pop(0)
                self.stats["lost"] += 1
                self.lost_log.append(f"peer {self.i}: parameter {k}")
            if not sent:
                del job["owed"][k]
        if not job["owed"]:
            if not job["sets_sent"] and self.params:
                # The second half of the storm: set each parameter read to the value it has.
                job["sets_sent"] = True
                for k, (name, value, ptype) in sorted(self.params.items())[:40]:
                    self.send(self.mav.param_set_encode(1, 1, name.encode(), value, ptype))
                    job["owed"].setdefault(k, []).append(now)
                    self.stats["sets"] += 1
            else:
                self.end_job(now)


    def poll_stream(self, now):
        """--stream: even peers send a position setpoint, odd peers a PARAM_REQUEST_READ of one of their own
        indexes, at that rate (wall time: the daemon runs at --speed 1)."""
        hz = self.args.stream
        for k in list(self.stream_owed):
            sent = self.stream_owed[k]
            while sent and now - sent[0] > self.args.lost_after:
                sent.pop(0)
                self.stats["lost"] += 1
                self.lost_log.append(f"peer {self.i}: streamed read of parameter {k}")
            if not sent:
                del self.stream_owed[k]
        if hz <= 0 or now < self.next_stream or now == float("inf"):
            return
        self.next_stream = max(self.next_stream + 1.0 / hz, now - 0.1)
        self.streamed += 1
        if self.i % 2 == 0:
            self.send(self.mav.set_position_target_local_ned_encode(
                0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 0b110111111000, 0.0, 0.0, -2.0, 0, 0, 0, 0, 0, 0, 0, 0))
        elif self.mine():
            mine = self.mine()
            k = mine[self.streamed % len(mine)]
            self.send(self.mav.param_request_read_encode(1, 1, b"", k))
            self.stream_owed.setdefault(k, []).append(now)
            self.stats["reads"] += 1


def soak(args, log=print):
    binary = daemon_binary(args.bin)
    port = free_udp_port()
    to = ("127.0.0.1", port)
    workdir = Path(tempfile.mkdtemp(prefix="supertwist-soak-"))
    argv = [binary, "sitl", "--speed", "1", "--mavlink", f"udpin:127.0.0.1:{port}"]
    rng = random.Random(args.seed)
    duration = args.minutes * 60.0
    log(f"soak: $ {' '.join(map(str, argv))}   ({args.minutes:g} min, {args.peers} peers, load {' '.join(loadavg())})")
    with Daemon(argv, workdir) as d:
        # Its socket is bound once it says so: a datagram sent before would be lost on the way.
        d.wait_for_line(r"simulation running", bench_sitl.STARTUP_TIMEOUT_S)
        peers = [Peer(i, args.peers, to, random.Random(rng.random()), args) for i in range(args.peers)]
        sel = selectors.DefaultSelector()
        for p in peers:
            sel.register(p.sock, selectors.EVENT_READ, p)
        timed = []  # (wall, simulated s) of ATTITUDE at peer 0
        rss = []  # (wall s since start, VmRSS kB)
        t0 = time.monotonic()
        end = t0 + duration
        next_sample = t0
        while True:
            now = time.monotonic()
            d.check_alive()
            if now >= next_sample:
                rss.append((now - t0, memory_kb(d.pid).get("VmRSS")))
                next_sample += args.sample
            if now >= end:
                break
            for p in peers:
                p.poll(now)
            for key, _ in sel.select(timeout=0.01):
                p = key.data
                while True:
                    try:
                        data = p.sock.recv(65536)
                    except BlockingIOError:
                        break
                    t = time.monotonic()
                    for m in p.mav.parse_buffer(data) or []:
                        if m.get_type() == "BAD_DATA" or m.get_srcSystem() != 1:
                            continue
                        if p.i == 0 and m.get_type() == "ATTITUDE":
                            timed.append((t, m.time_boot_ms / 1000.0))
                        p.on_message(m, t)
        # Let the last jobs finish (their replies still count), then stop.
        drain_end = time.monotonic() + args.lost_after
        for p in peers:
            p.args = argparse.Namespace(**{**vars(args), "stream": 0.0})
        while any(p.job or p.stream_owed for p in peers) and time.monotonic() < drain_end:
            now = time.monotonic()
            for p in peers:
                if p.job is None:
                    p.next_job = float("inf")
                p.poll(now)
            for key, _ in sel.select(timeout=0.01):
                p = key.data
                while True:
                    try:
                        data = p.sock.recv(65536)
                    except BlockingIOError:
                        break
                    for m in p.mav.parse_buffer(data) or []:
                        if m.get_type() != "BAD_DATA" and m.get_srcSystem() == 1:
                            p.on_message(m, time.monotonic())
        for p in peers:
            if p.job or p.stream_owed:
                p.poll(float("inf"))
        mem = memory_kb(d.pid)
        rc = d.stop()
        summary = d.summary()
        extra = [LINK_EXTRA_RE.search(line) for line in d.lines]
        extra = [m for m in extra if m]
    if rc != 0:
        raise BenchError(f"supertwist sitl exited with status {rc} after SIGINT:\n{d.tail()}")

    warm = min(60.0, duration / 5)
    kept = [(t, kb) for t, kb in rss if t >= warm and kb is not None] or [(t, kb) for t, kb in rss if kb is not None]
    slope = None
    if len(kept) >= 3:
        n = len(kept)
        mt = sum(t for t, _ in kept) / n
        mk = sum(k for _, k in kept) / n
        var = sum((t - mt) ** 2 for t, _ in kept)
        slope = sum((t - mt) * (k - mk) for t, k in kept) / var * 60.0 if var > 0 else None
    totals = {k: sum(p.stats[k] for p in peers) for k in peers[0].stats}
    delays = sorted(x for p in peers for x in p.delays)
    uploads = sorted(x for p in peers for x in p.upload_s)
    drift = drift_analysis(timed, 1.0, args.window)
    result = {
        "minutes": args.minutes,
        "peers": args.peers,
        "stream_hz": args.stream,
        "rss_start_kb": kept[0][1],
        "rss_end_kb": kept[-1][1],
        "vm_hwm_kb": mem.get("VmHWM"),
        "rss_slope_kb_per_min": slope,
        **totals,
        "reply_p50_ms": delays[len(delays) // 2] * 1e3 if delays else None,
        "reply_p99_ms": delays[min(len(delays) - 1, int(len(delays) * 0.99))] * 1e3 if delays else None,
        "reply_max_ms": delays[-1] * 1e3 if delays else None,
        "upload_p50_ms": uploads[len(uploads) // 2] * 1e3 if uploads else None,
        "upload_max_ms": uploads[-1] * 1e3 if uploads else None,
        "max_abs_drift_ms": drift["max_abs_drift_ms"],
        "final_drift_ms": drift["final_drift_ms"],
        "drift_rate_ppm": drift["rate_ppm"],
        "sim_s": summary["sim_s"],
        "wall_s": summary["wall_s"],
        "late_ticks": summary["late_ticks"],
        "worst_late_ms": summary["worst_late_ms"],
        "links": [
            {"name": m[1], "inbound_dropped": int(m[2]), "rate_limited": int(m[3]), "evicted": int(m[4]),
             "refused": int(m[5]), "outbound_dropped": int(m[6])}
            for m in extra
        ],
        "load_end": loadavg(),
        "lost_log": [x for p in peers for x in p.lost_log],
    }
    return result


def report(r, log=print):
    stream = f", each streaming at {r['stream_hz']:g} Hz" if r["stream_hz"] else ""
    log(f"soak: {r['minutes']:g} min at --speed 1, {r['peers']} peers on one link{stream} (load at the end {' '.join(r['load_end'])})")
    log(f"  memory: VmRSS {r['rss_start_kb'] / 1024:.1f} MB at start, {r['rss_end_kb'] / 1024:.1f} MB at end, "
        f"slope {r['rss_slope_kb_per_min'] if r['rss_slope_kb_per_min'] is None else round(r['rss_slope_kb_per_min'], 1)} kB/min; "
        f"VmHWM {r['vm_hwm_kb'] / 1024:.1f} MB")
    fmt = lambda x: "n/a" if x is None else f"{x:.2f}"  # noqa: E731
    log(f"  uploads: {r['uploads']} accepted, {r['busy']} busy (DENIED: another transfer), {r['upload_failed']} failed; "
        f"MISSION_COUNT to MISSION_ACK p50 {fmt(r['upload_p50_ms'])} ms, max {fmt(r['upload_max_ms'])} ms")
    log(f"  parameters: {r['reads']} reads, {r['sets']} sets, {r['answered']} answered")
    log(f"  parameter replies: p50 {fmt(r['reply_p50_ms'])} ms, p99 {fmt(r['reply_p99_ms'])} ms, max {fmt(r['reply_max_ms'])} ms; LOST {r['lost']}")
    log(f"  time: max |drift| {r['max_abs_drift_ms']:.3f} ms (final {r['final_drift_ms']:.3f} ms) over "
        f"{r['sim_s']:.1f} s simulated in {r['wall_s']:.1f} s wall; {r['late_ticks']} ticks > 20 ms late, worst "
        f"{r['worst_late_ms']:.2f} ms")
    for what in r["lost_log"][:20]:
        log(f"  lost: {what}")
    for link in r["links"]:
        log(f"  link {link['name']}: {link['inbound_dropped']} inbound dropped, {link['rate_limited']} rate-limited, "
            f"{link['evicted']} peers evicted, {link['refused']} refused, {link['outbound_dropped']} outbound dropped")


def ok(r):
    return (
        r["lost"] == 0
        and r["max_abs_drift_ms"] <= bench_sitl.DRIFT_TARGET_MS
        and all(link["outbound_dropped"] == 0 and link["inbound_dropped"] == 0 for link in r["links"])
    )


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--peers", type=int, default=8)
    ap.add_argument("--pause", type=float, default=1.0, help="mean pause between a peer's jobs (s)")
    ap.add_argument("--lost-after", type=float, default=5.0, help="a request unanswered this long is lost (s)")
    ap.add_argument("--sample", type=float, default=5.0, help="VmRSS sampling period (s)")
    ap.add_argument("--window", type=float, default=10.0, help="drift window (s)")
    ap.add_argument("--stream", type=float, default=0.0, metavar="HZ",
                    help="besides the jobs, even peers stream position setpoints and odd peers parameter reads at HZ")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--bin", help="the daemon (default $SUPERTWIST_BIN, else target/release/supertwist)")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    return ap.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    try:
        r = soak(args)
    except BenchError as e:
        print(f"soak: {e}", file=sys.stderr)
        return 2
    report(r)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(r, indent=2) + "\n")
    good = ok(r)
    print("targets (no reply lost, |drift| <= 2 ms, nothing dropped):", "met" if good else "NOT met")
    return 0 if good else 1


if __name__ == "__main__":
    sys.exit(main())
