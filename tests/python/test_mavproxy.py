"""MAVProxy against `supertwist sitl`, driven without a human: it connects, shows the mode, reads and sets a parameter;
it flies the README's MAVProxy recipe, read out of README.md and run line by line; and its `mode LOITER` fails as the
README says.

MAVProxy runs as `mavproxy.py --master udpout:127.0.0.1:P` (it sends first, so the daemon's udpin link learns it as a
peer) with its commands fed on stdin, each one sent once the output shows that the previous step happened. Commands
given with `--cmd` run before any PARAM_VALUE has arrived, and `param set` refuses a parameter MAVProxy has not seen
yet, so `--cmd` cannot do the set.
"""

import os
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import MAVPROXY_SPEED, REPO, attach_log, drain, read_param, recv
from conftest import wall as wall_at
from pymavlink import mavutil

mavlink = mavutil.mavlink


def wall(sim_seconds, slack=5.0):
    """`conftest.wall` at MAVPROXY_SPEED: every daemon in this file flies at the speed MAVProxy keeps up with."""
    return wall_at(sim_seconds, slack, MAVPROXY_SPEED)


def mavproxy_argv():
    script = Path(sys.executable).with_name("mavproxy.py")
    if script.is_file():
        return [sys.executable, str(script)]
    found = shutil.which("mavproxy.py")
    if found:
        return [sys.executable, found]
    return [sys.executable, "-m", "MAVProxy.mavproxy"]


class Console:
    """MAVProxy with stdin/stdout pipes; `expect(regex)` waits for output that has not been matched yet."""

    def __init__(self, argv, cwd, env):
        self.proc = subprocess.Popen(
            argv, cwd=cwd, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
        )
        self.text = ""
        self.pos = 0
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        fd = self.proc.stdout.fileno()
        while True:
            chunk = os.read(fd, 65536)  # not line-based: the prompt has no newline
            if not chunk:
                break
            with self._cond:
                self.text += chunk.decode("utf-8", "replace")
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def send(self, line):
        self.proc.stdin.write((line + "\n").encode())
        self.proc.stdin.flush()

    def expect(self, pattern, timeout):
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                match = rx.search(self.text, self.pos)
                if match:
                    self.pos = match.end()
                    return match
                remaining = deadline - time.monotonic()
                if remaining <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    raise AssertionError(f"MAVProxy never printed /{pattern}/ within {timeout:.0f} s")
                self._cond.wait(min(remaining, 0.5))

    def close(self, timeout=15.0):
        try:
            self.proc.stdin.close()  # EOF on stdin: MAVProxy exits
        except OSError:
            pass
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(timeout=5)


def start_mavproxy(request, daemon, tmp_path):
    home = tmp_path / "mavproxy-home"  # no ~/.mavproxy startup scripts of the user's
    home.mkdir()
    env = dict(os.environ, HOME=str(home), PYTHONUNBUFFERED="1", TERM="dumb")
    argv = mavproxy_argv() + ["--master", f"udpout:127.0.0.1:{daemon.port}", "--no-state"]
    console = Console(argv, cwd=tmp_path, env=env)
    attach_log(request.node, "MAVProxy output", lambda: console.text)
    return console


@pytest.fixture
def mavproxy(request, mavproxy_sitl, tmp_path):
    console = start_mavproxy(request, mavproxy_sitl, tmp_path)
    yield console
    console.close()


def test_mavproxy_reads_mode_and_sets_a_parameter(mavproxy_sitl, mavproxy):
    sitl = mavproxy_sitl
    m = sitl.mavlink()
    modes = m.mode_mapping()

    mavproxy.expect(r"Detected vehicle 1:1", wall(10, slack=20))
    mode = mavproxy.expect(r"Mode ([A-Z_.]+)", wall(10)).group(1)
    assert mode in modes, f"MAVProxy shows mode {mode}, not a PX4 mode"
    assert mode == m.flightmode, "MAVProxy and pymavlink disagree on the mode"

    mavproxy.send("param fetch MIS_TAKEOFF_ALT")
    value = float(mavproxy.expect(r"MIS_TAKEOFF_ALT = (-?[0-9.]+)", wall(5, slack=15)).group(1))
    p = read_param(m, "MIS_TAKEOFF_ALT", daemon=sitl)
    assert p is not None and p.param_value == pytest.approx(value)
    assert value != pytest.approx(3.5), "pick a test value that differs from the default"

    mavproxy.send("param show MIS_TAKEOFF_ALT")
    shown = float(mavproxy.expect(r"MIS_TAKEOFF_ALT\s+(-?[0-9.]+)", 10).group(1))
    assert shown == pytest.approx(value)

    mavproxy.send("param set MIS_TAKEOFF_ALT 3.5")
    deadline = time.monotonic() + wall(5, slack=15)
    while True:
        sitl.check_alive()
        p = read_param(m, "MIS_TAKEOFF_ALT", timeout=1.0, daemon=sitl)
        if p is not None and p.param_value == pytest.approx(3.5):
            break
        assert time.monotonic() < deadline, f"MIS_TAKEOFF_ALT still {p and p.param_value} after MAVProxy's set"
        assert "Failed to set" not in mavproxy.text and "Unable to find" not in mavproxy.text

    # MAVProxy, too, now reads 3.5 (its input can lag: an answer to an earlier request may come first)
    deadline = time.monotonic() + wall(5, slack=15)
    while True:
        mavproxy.send("param fetch MIS_TAKEOFF_ALT")
        seen = float(mavproxy.expect(r"MIS_TAKEOFF_ALT = (-?[0-9.]+)", max(deadline - time.monotonic(), 1)).group(1))
        if seen == pytest.approx(3.5):
            break
        assert time.monotonic() < deadline, f"MAVProxy still reads MIS_TAKEOFF_ALT = {seen}"
    sitl.check_alive()


# -- the README's recipe --------------------------------------------------------------------------------------------

RECIPE_MARK = "<!-- MAVProxy recipe: tests/python/test_mavproxy.py runs the block below line by line -->"

PX4_AUTO_LOITER = (4 << 16) | (3 << 24)  # HEARTBEAT custom_mode: main mode AUTO, sub mode LOITER
DEFAULT_HOME_AMSL_M = 488.0


def readme_recipe():
    """The lines of the code block that follows RECIPE_MARK in README.md."""
    text = (REPO / "README.md").read_text(encoding="utf-8")
    assert RECIPE_MARK in text, "README.md lost the MAVProxy recipe's marker"
    block = re.match(r"\s*```text\n(.*?)\n```", text[text.index(RECIPE_MARK) + len(RECIPE_MARK) :], re.S)
    assert block, "no ```text block right after the MAVProxy recipe's marker"
    return [line.strip() for line in block.group(1).splitlines() if line.strip()]


class Watcher:
    """A pymavlink peer of the daemon that keeps itself heard (a GCS heartbeat each wall second) while it waits."""

    def __init__(self, daemon):
        self.daemon = daemon
        self.m = daemon.mavlink()
        self.next_beat = 0.0

    def wait(self, types, condition, sim_seconds, what):
        deadline = time.monotonic() + wall(sim_seconds)
        while True:
            now = time.monotonic()
            assert now < deadline, f"timed out waiting for {what}"
            if now >= self.next_beat:
                self.m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                self.next_beat = now + 1.0
            msg = recv(self.m, types, min(1.0, deadline - now), condition, self.daemon)
            if msg is not None:
                return msg


def armed(hb):
    return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def after_arm(watcher, console):
    watcher.wait("HEARTBEAT", armed, 3, "HEARTBEAT armed")


def after_takeoff(watcher, console):
    # 491 m AMSL: 3 m above the default home
    target = 491.0 - DEFAULT_HOME_AMSL_M
    watcher.wait("GLOBAL_POSITION_INT", lambda p: p.relative_alt / 1000.0 > target - 0.1, 20, "climb to 3 m")
    assert "not above home" not in console.text, "the take-off altitude was not taken as AMSL"
    console.takeoff_pos = console.pos


def after_loiter(watcher, console):
    hb = watcher.wait("HEARTBEAT", lambda h: h.custom_mode == PX4_AUTO_LOITER, 3, "HEARTBEAT in AUTO.LOITER")
    assert armed(hb)
    # A take-off that has settled goes on in AUTO.LOITER by itself (as PX4's), which MAVProxy may have printed
    # before this command's ACK: look from the climb on.
    console.pos = min(console.pos, console.takeoff_pos)
    console.expect(r"Mode LOITER", wall(3))
    drain(watcher.m)
    t0 = watcher.wait("GLOBAL_POSITION_INT", None, 1, "position").time_boot_ms
    # two simulated seconds into the hold
    p = watcher.wait("GLOBAL_POSITION_INT", lambda p: p.time_boot_ms >= t0 + 2000, 3, "position 2 s later")
    assert abs(p.relative_alt / 1000.0 - 3.0) < 0.2, f"holding at {p.relative_alt / 1000.0:.2f} m, not 3 m"


def after_land(watcher, console):
    watcher.wait(
        "EXTENDED_SYS_STATE", lambda s: s.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND, 30, "landed ON_GROUND"
    )
    watcher.wait("HEARTBEAT", lambda h: not armed(h), 15, "disarmed after the landing")


# Each recipe line: the command MAVProxy's "Got COMMAND_ACK: <command>: ACCEPTED" must name, and what the vehicle
# must then do. A line the README gains needs its entry here.
RECIPE_EFFECTS = {
    "arm throttle": ("COMPONENT_ARM_DISARM", after_arm),
    "takeoff 491": ("NAV_TAKEOFF", after_takeoff),
    "long DO_SET_MODE 1 4 3": ("DO_SET_MODE", after_loiter),
    "long NAV_LAND": ("NAV_LAND", after_land),
}


def test_readme_mavproxy_recipe_flies_line_by_line(request, mavproxy_sitl, tmp_path):
    recipe = readme_recipe()
    unknown = [line for line in recipe if line not in RECIPE_EFFECTS]
    assert not unknown, f"README recipe lines without an expectation in this test: {unknown}"
    assert len(recipe) >= 4, recipe

    daemon = mavproxy_sitl
    watcher = Watcher(daemon)
    console = start_mavproxy(request, daemon, tmp_path)
    try:
        console.expect(r"Detected vehicle 1:1", wall(10, slack=20))
        console.expect(r"Received \d+ parameters", wall(10, slack=20))  # MAVProxy's start-up traffic is done
        for line in recipe:
            command, effect = RECIPE_EFFECTS[line]
            console.send(line)
            result = console.expect(rf"Got COMMAND_ACK: {command}: (\w+)", wall(3, slack=10)).group(1)
            assert result == "ACCEPTED", f"`{line}`: {command} {result}"
            effect(watcher, console)
        assert "ERROR" not in console.text, console.text
    finally:
        console.close()
    daemon.check_alive()


def test_mavproxy_mode_by_name_fails_before_sending_as_the_readme_says(request, mavproxy_sitl, tmp_path):
    sitl = mavproxy_sitl
    console = start_mavproxy(request, sitl, tmp_path)
    try:
        console.expect(r"Detected vehicle 1:1", wall(10, slack=20))
        console.expect(r"Mode ([A-Z_.]+)", wall(10))
        console.send("mode LOITER")
        console.expect(re.escape("ERROR in command ['LOITER']: required argument is not a float"), wall(3, slack=10))
        # nothing reached the vehicle: the next command's ACK is the first DO_SET_MODE answer
        console.send("long DO_SET_MODE 1 4 3")
        console.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", wall(3, slack=10))
        assert console.text.count("Got COMMAND_ACK: DO_SET_MODE") == 1, console.text
    finally:
        console.close()
    sitl.check_alive()
