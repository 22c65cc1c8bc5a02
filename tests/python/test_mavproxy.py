"""MAVProxy against `supertwist sitl`, driven without a human: it connects, shows the mode, reads and sets a parameter.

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
from conftest import attach_log, read_param, wall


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


@pytest.fixture
def mavproxy(request, sitl, tmp_path):
    home = tmp_path / "mavproxy-home"  # no ~/.mavproxy startup scripts of the user's
    home.mkdir()
    env = dict(os.environ, HOME=str(home), PYTHONUNBUFFERED="1", TERM="dumb")
    argv = mavproxy_argv() + ["--master", f"udpout:127.0.0.1:{sitl.port}", "--no-state"]
    console = Console(argv, cwd=tmp_path, env=env)
    attach_log(request.node, "MAVProxy output", lambda: console.text)
    yield console
    console.close()


def test_mavproxy_reads_mode_and_sets_a_parameter(sitl, mavproxy):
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
