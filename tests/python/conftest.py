"""Fixtures for the Python harness: start `supertwist sitl` on free UDP ports and talk to it with real clients.

The daemon under test is `$SUPERTWIST_BIN` (default `target/release/supertwist` in the repository). Every test gets
its own daemon at `--speed $SUPERTWIST_TEST_SPEED` (default 4; at least 2) with a temporary `--log-dir`. The fixture
waits for the first HEARTBEAT rather than sleeping, and on teardown sends SIGINT and requires exit status 0.
The daemon's stderr (and any other registered log) is attached to the report of a failing test.
"""

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

REPO = Path(__file__).resolve().parents[2]
SCRIPTS = REPO / "scripts"
if str(SCRIPTS) not in sys.path:
    sys.path.insert(0, str(SCRIPTS))

SPEED = float(os.environ.get("SUPERTWIST_TEST_SPEED", "4"))
if SPEED < 2:
    raise pytest.UsageError("SUPERTWIST_TEST_SPEED must be at least 2")

STARTUP_TIMEOUT_S = 20.0  # wall: process start to first HEARTBEAT
STOP_TIMEOUT_S = 10.0  # wall: SIGINT to exit


def wall(sim_seconds, slack=5.0, speed=None):
    """A wall-clock timeout for something that takes `sim_seconds` of simulated time at `speed` (the tests' SPEED
    unless given): 3× margin plus `slack`."""
    return 3.0 * sim_seconds / (speed or SPEED) + slack


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_tcp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def daemon_binary():
    path = Path(os.environ.get("SUPERTWIST_BIN", REPO / "target" / "release" / "supertwist"))
    if not path.is_file():
        pytest.fail(f"{path} not found: run `cargo build --release` or set SUPERTWIST_BIN", pytrace=False)
    return path


def tail(path, limit=30000):
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        return f"<{path}: {e}>"
    text = data.decode("utf-8", "replace")
    return text if len(text) <= limit else "…\n" + text[-limit:]


class DaemonError(AssertionError):
    pass


class Daemon:
    """One running `supertwist sitl`. `port` is its `udpin` link (None: no link of ours, PX4's default ports);
    `udpout_ports` the ports it sends to."""

    def __init__(self, name, tmp, port, udpout_ports=(), extra_args=(), speed=SPEED):
        self.name = name
        self.port = port
        self.udpout_ports = list(udpout_ports)
        self.speed = speed
        self.log_dir = tmp / "logs"
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.stderr_path = tmp / "daemon.stderr"
        self.stdout_path = tmp / "daemon.stdout"
        self.argv = [str(daemon_binary()), "sitl", "--speed", f"{speed:g}", "--log-dir", str(self.log_dir)]
        if port is not None:
            self.argv += ["--mavlink", f"udpin:127.0.0.1:{port}"]
        for q in self.udpout_ports:
            self.argv += ["--mavlink", f"udpout:127.0.0.1:{q}"]
        self.argv += list(extra_args)
        env = dict(os.environ)
        env.setdefault("RUST_LOG", "info")
        env.setdefault("NO_COLOR", "1")
        self._tmp, self._env, self._respawns = tmp, env, 0
        self._out = open(self.stdout_path, "wb")
        self._err = open(self.stderr_path, "wb")
        self._spawn()
        self.returncode = None
        self.exited_by_itself = False
        self._conns = []

    def _spawn(self):
        # from the test's own directory, not the repository: the default airframe is built in
        self.proc = subprocess.Popen(
            self.argv, cwd=self._tmp, stdin=subprocess.DEVNULL, stdout=self._out, stderr=self._err, env=self._env
        )

    def _respawn_if_port_taken(self):
        """A port from free_udp_port() is free when it is picked, not necessarily when the daemon binds it a few
        milliseconds later (another socket's automatic bind may take it in between). A daemon that exited at start
        because its udpin port was taken is started again, up to twice, on another free port. Returns whether it
        was."""
        taken = f"to 127.0.0.1:{self.port}: Address already in use"
        if self.port is None or self._respawns >= 2 or self.proc.returncode != 2 or taken not in self.stderr():
            return False
        self._respawns += 1
        old = f"udpin:127.0.0.1:{self.port}"
        self.port = free_udp_port()
        self.argv[self.argv.index(old)] = f"udpin:127.0.0.1:{self.port}"
        self._err.write(f"(harness: port taken at start; started again on {self.port})\n".encode())
        self._err.flush()
        self._spawn()
        return True

    # -- logs ------------------------------------------------------------------------------------
    def stderr(self, limit=30000):
        return tail(self.stderr_path, limit)

    def stdout(self, limit=10000):
        return tail(self.stdout_path, limit)

    def describe(self, limit=30000):
        state = "running" if self.proc.poll() is None else f"exited with status {self.proc.returncode}"
        return (
            f"$ {' '.join(self.argv)}\n({state})\n--- stdout ---\n{self.stdout(limit // 3)}\n"
            f"--- stderr ---\n{self.stderr(limit)}"
        )

    def check_alive(self):
        if self.proc.poll() is not None:
            raise DaemonError(f"supertwist sitl exited with status {self.proc.returncode}\n{self.describe(3000)}")

    # -- MAVLink ---------------------------------------------------------------------------------
    def mavlink(self, timeout=STARTUP_TIMEOUT_S, source_system=255, source_component=mavlink.MAV_COMP_ID_MISSIONPLANNER):
        """A pymavlink connection to the daemon's udpin link that has seen its first HEARTBEAT.

        We send GCS heartbeats until the daemon answers, so its udpin link learns us as a peer."""
        m = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{self.port}", source_system=source_system, source_component=source_component
        )
        try:  # telemetry at 50 Hz × --speed piles up while a test is busy elsewhere
            m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        except OSError:
            pass
        self._conns.append(m)
        deadline = time.monotonic() + timeout
        next_beat = 0.0
        while True:
            if self.proc.poll() is not None and self._respawn_if_port_taken():
                m.close()
                self._conns.remove(m)
                return self.mavlink(max(deadline - time.monotonic(), 1.0), source_system, source_component)
            self.check_alive()
            now = time.monotonic()
            if now >= deadline:
                raise DaemonError(
                    f"no HEARTBEAT from the daemon within {timeout:.0f} s (its output is in the report below)"
                )
            if now >= next_beat:
                m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_beat = now + 0.5
            hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.25)
            if hb is not None and hb.type != mavlink.MAV_TYPE_GCS and hb.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
                m.target_system = hb.get_srcSystem()
                m.target_component = hb.get_srcComponent()
                m.first_heartbeat = hb
                return m

    # -- stopping --------------------------------------------------------------------------------
    def stop(self, timeout=STOP_TIMEOUT_S):
        """SIGINT, wait up to `timeout`; returns the exit status (kills the process if it does not stop)."""
        for m in self._conns:
            try:
                m.close()
            except OSError:
                pass
        self._conns.clear()
        if self.returncode is None:
            if self.proc.poll() is not None:
                self.exited_by_itself = True
            else:
                self.proc.send_signal(signal.SIGINT)
                try:
                    self.proc.wait(timeout=timeout)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(timeout=5)
                    self.returncode = "did not exit within %.0f s of SIGINT (killed)" % timeout
            if self.returncode is None:
                self.returncode = self.proc.returncode
            self._out.close()
            self._err.close()
        return self.returncode


def attach_log(node, name, fn):
    """Register `fn() -> str` to be shown in the report when the test fails."""
    if not hasattr(node, "_supertwist_logs"):
        node._supertwist_logs = []
    node._supertwist_logs.append((name, fn))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    if report.failed:
        for name, fn in getattr(item, "_supertwist_logs", []):
            try:
                text = fn()
            except Exception as e:  # a log that cannot be read must not hide the failure
                text = f"<could not read: {e}>"
            report.sections.append((f"{name} ({report.when})", text))
    return report


@pytest.fixture
def start_sitl(request, tmp_path):
    """Factory: start_sitl(udpout_ports=(), extra_args=()) -> Daemon, started and heard from (first HEARTBEAT).
    With udpin=False the daemon gets no `--mavlink` link of ours (PX4's default ports, or what extra_args give)
    and is not waited for: the caller hears from it its own way."""
    daemons = []

    def start(udpout_ports=(), extra_args=(), speed=SPEED, udpin=True):
        n = len(daemons)
        port = free_udp_port() if udpin else None
        d = Daemon(f"sitl{n}", tmp_path / f"sitl{n}", port, udpout_ports, extra_args, speed)
        daemons.append(d)
        attach_log(request.node, f"supertwist sitl #{n}", d.describe)
        if not udpin:
            return d
        probe = d.mavlink()
        d.first_heartbeat = probe.first_heartbeat
        d._conns.remove(probe)
        probe.close()
        return d

    yield start

    problems = []
    for d in daemons:
        rc = d.stop()
        if d.exited_by_itself:
            problems.append(f"supertwist sitl exited by itself (status {rc}) before SIGINT\n{d.describe(3000)}")
        elif rc != 0:
            problems.append(f"supertwist sitl did not stop cleanly on SIGINT: {rc}\n{d.describe(3000)}")
    if problems:
        pytest.fail("\n\n".join(problems), pytrace=False)


@pytest.fixture
def sitl(start_sitl):
    """A daemon with one udpin link for pymavlink."""
    return start_sitl()


# MAVProxy reads its link on one Python thread. Against the 400 messages per simulated second of this vehicle's
# streams it keeps up at --speed 1 and 2 (0 datagrams dropped in 20 s) but not at 3 or 5 (257-1 023 and 65-3 821
# dropped by its 208 KiB receive buffer in 20 s, `ss -uampn` d column), and a dropped COMMAND_ACK fails a test.
# So the MAVProxy tests fly at --speed 1, as the README's recipe does.
MAVPROXY_SPEED = 1.0


@pytest.fixture
def mavproxy_sitl(start_sitl):
    """A daemon with one udpin link, at the speed MAVProxy keeps up with."""
    return start_sitl(speed=MAVPROXY_SPEED)


# -- helpers shared by the tests ---------------------------------------------------------------------


def drain(m, limit_s=2.0):
    """Read and drop what is already queued, so that an answer to what we send next finds room and comes first."""
    end = time.monotonic() + limit_s
    while time.monotonic() < end and m.recv_match(blocking=False) is not None:
        pass


def recv(m, types, timeout, condition=None, daemon=None):
    """Next message of `types` (str or list) from the autopilot satisfying condition(msg), within `timeout` wall
    seconds; None on timeout."""
    if isinstance(types, str):
        types = [types]
    deadline = time.monotonic() + timeout
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return None
        if daemon is not None:
            daemon.check_alive()
        msg = m.recv_match(type=types, blocking=True, timeout=min(remaining, 0.25))
        if msg is None or msg.get_srcSystem() != m.target_system:
            continue
        if condition is None or condition(msg):
            return msg


def command_long(m, command, params=(), timeout=5.0, daemon=None):
    """COMMAND_LONG and its COMMAND_ACK (None if no ACK within `timeout`)."""
    p = list(params) + [0.0] * (7 - len(params))
    drain(m)
    m.mav.command_long_send(m.target_system, m.target_component, command, 0, *p)
    return recv(m, "COMMAND_ACK", timeout, lambda a: a.command == command, daemon)


def read_param(m, name, timeout=5.0, daemon=None):
    drain(m)
    m.mav.param_request_read_send(m.target_system, m.target_component, name.encode("ascii"), -1)
    return recv(m, "PARAM_VALUE", timeout, lambda p: p.param_id == name, daemon)


def download_plan(m, plan, daemon, timeout=10.0):
    """MISSION_REQUEST_LIST of `plan` (a MAV_MISSION_TYPE), MISSION_COUNT, then MISSION_REQUEST_INT for each item and
    the closing MISSION_ACK; returns the MISSION_ITEM_INTs. Every reply must carry `plan` and be addressed to us."""
    drain(m)
    ours = m.mav.srcSystem
    count = None
    for _ in range(3):
        m.mav.mission_request_list_send(m.target_system, m.target_component, plan)
        count = recv(m, "MISSION_COUNT", 2.0, lambda x: x.target_system == ours and x.mission_type == plan, daemon)
        if count is not None:
            break
    assert count is not None, f"no MISSION_COUNT for MISSION_REQUEST_LIST of plan type {plan}"
    items = []
    deadline = time.monotonic() + timeout
    for seq in range(count.count):
        got = None
        while got is None:
            assert time.monotonic() < deadline, f"download stalled at item {seq} of {count.count}"
            m.mav.mission_request_int_send(m.target_system, m.target_component, seq, plan)
            got = recv(
                m,
                "MISSION_ITEM_INT",
                1.0,
                lambda x: x.seq == seq and x.target_system == ours and x.mission_type == plan,
                daemon,
            )
        items.append(got)
    m.mav.mission_ack_send(m.target_system, m.target_component, mavlink.MAV_MISSION_ACCEPTED, plan)
    return items


def finite(x):
    return isinstance(x, (int, float)) and math.isfinite(x)


@pytest.fixture
def start_mavsdk_server(request, tmp_path):
    """Factory: start_mavsdk_server(udp_port) -> gRPC port of the mavsdk_server in the mavsdk-grpc wheel (MAVSDK's
    gRPC API), started listening on `udpin://127.0.0.1:udp_port` (give the daemon `--mavlink
    udpout:127.0.0.1:udp_port`), its output kept for the failure report. Stopped at teardown."""
    import mavsdk_grpc.bin

    server_bin = Path(mavsdk_grpc.bin.__file__).parent / "mavsdk_server"
    procs = []

    def start(udp_port):
        grpc_port = free_tcp_port()
        log_path = tmp_path / f"mavsdk_server{len(procs)}.log"
        with open(log_path, "wb") as log:
            proc = subprocess.Popen(
                [str(server_bin), "-p", str(grpc_port), f"udpin://127.0.0.1:{udp_port}"],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        procs.append(proc)
        attach_log(request.node, f"mavsdk_server #{len(procs) - 1}", lambda: tail(log_path))
        return grpc_port

    yield start

    for proc in procs:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
