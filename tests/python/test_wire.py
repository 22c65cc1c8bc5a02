"""What a client receives on the wire from `supertwist sitl`, not what the protocol layer returns: PROTOCOL_VERSION,
every message REQUEST_MESSAGE can ask for, STATUSTEXT chunks, the stream sets of PX4's two links, HIGHRES_IMU,
a geofence circle of radius 0, and QGroundControl's connect sequence against the clock.

pymavlink 2.4.50 (this harness's) is generated from a message set that no longer has PROTOCOL_VERSION (300) nor
ESC_STATUS (291): it hands such a frame over as `UNKNOWN_300` with source system 0, so `recv_match(type=
"PROTOCOL_VERSION")` never matches and `mavlogdump.py` prints nothing by that name, although the frame is on the
wire (and in the .tlog). The tests here decode those frames with a parser generated (pymavlink's own `mavgen`) from
the two messages' definitions in common.xml, which checks each frame's CRC with the message's CRC_EXTRA.
"""

import asyncio
import importlib.util
import os
import random
import signal
import socket
import subprocess
import time

import pytest
from conftest import SPEED, STARTUP_TIMEOUT_S, attach_log, daemon_binary, free_udp_port, tail, wall
from pymavlink import mavutil

mavlink = mavutil.mavlink

# The messages of common.xml that we send and pymavlink 2.4.50 does not know (fields as common.xml defines them).
EXTRA_XML = """<?xml version="1.0"?>
<mavlink>
  <version>3</version>
  <dialect>0</dialect>
  <messages>
    <message id="291" name="ESC_STATUS">
      <description>ESC speeds, voltages and currents.</description>
      <field type="uint8_t" name="index">First ESC in this message.</field>
      <field type="uint64_t" name="time_usec" units="us">Timestamp.</field>
      <field type="int32_t[4]" name="rpm" units="rpm">Motor speeds.</field>
      <field type="float[4]" name="voltage" units="V">Voltages.</field>
      <field type="float[4]" name="current" units="A">Currents.</field>
    </message>
    <message id="300" name="PROTOCOL_VERSION">
      <description>MAVLink versions spoken.</description>
      <field type="uint16_t" name="version">Current version x 100.</field>
      <field type="uint16_t" name="min_version">Lowest version.</field>
      <field type="uint16_t" name="max_version">Highest version.</field>
      <field type="uint8_t[8]" name="spec_version_hash">Spec commit.</field>
      <field type="uint8_t[8]" name="library_version_hash">Library commit.</field>
    </message>
  </messages>
</mavlink>
"""

# Every message REQUEST_MESSAGE can ask for (the protocol's streams, `Stream::ALL` in crates/supertwist-core/src/protocol/telemetry/mod.rs,
# and the two it builds on request): id -> (name, streamed). `stream_tests.rs` checks that this table names every
# stream.
# Messages that exist only in some states (ORBIT_EXECUTION_STATUS while orbiting): on the ground they are DENIED.
NOTHING_TO_SEND = {360}

REQUESTABLE = {
    0: ("HEARTBEAT", True),
    1: ("SYS_STATUS", True),
    24: ("GPS_RAW_INT", True),
    29: ("SCALED_PRESSURE", True),
    30: ("ATTITUDE", True),
    31: ("ATTITUDE_QUATERNION", True),
    32: ("LOCAL_POSITION_NED", True),
    33: ("GLOBAL_POSITION_INT", True),
    36: ("SERVO_OUTPUT_RAW", True),
    42: ("MISSION_CURRENT", True),
    49: ("GPS_GLOBAL_ORIGIN", True),
    74: ("VFR_HUD", True),
    83: ("ATTITUDE_TARGET", True),
    85: ("POSITION_TARGET_LOCAL_NED", True),
    87: ("POSITION_TARGET_GLOBAL_INT", True),
    105: ("HIGHRES_IMU", True),
    108: ("SIM_STATE", True),
    141: ("ALTITUDE", True),
    147: ("BATTERY_STATUS", True),
    230: ("ESTIMATOR_STATUS", True),
    148: ("AUTOPILOT_VERSION", False),
    242: ("HOME_POSITION", True),
    245: ("EXTENDED_SYS_STATE", True),
    251: ("NAMED_VALUE_FLOAT", True),
    291: ("ESC_STATUS", True),
    360: ("ORBIT_EXECUTION_STATUS", True),
    300: ("PROTOCOL_VERSION", False),
    331: ("ODOMETRY", True),
    375: ("ACTUATOR_OUTPUT_STATUS", True),
}


@pytest.fixture(scope="module")
def extra(tmp_path_factory):
    """A pymavlink parser for the messages pymavlink lacks, generated with its mavgen."""
    from pymavlink.generator import mavgen

    d = tmp_path_factory.mktemp("extra_dialect")
    xml, py = d / "extra.xml", d / "extra_dialect.py"
    xml.write_text(EXTRA_XML)
    opts = mavgen.Opts(str(py), wire_protocol="2.0", language="Python3", validate=False)
    assert mavgen.mavgen(opts, [str(xml)]), "mavgen failed on the extra messages"
    spec = importlib.util.spec_from_file_location("extra_dialect", py)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def frame_header(buf):
    """(message id, source system) of a MAVLink 1 or 2 frame."""
    if buf[0] == 0xFD:
        return buf[7] | buf[8] << 8 | buf[9] << 16, buf[5]
    return buf[5], buf[3]


class Wire:
    """A pymavlink connection read frame by frame: every frame from the autopilot is decoded, the ones pymavlink
    does not know by the extra parser (a CRC failure there raises), and a frame pymavlink rejects (BAD_DATA) fails
    the test."""

    def __init__(self, m, extra):
        self.m = m
        self.parser = extra.MAVLink(None)
        self.parser_ids = set(extra.mavlink_map)
        self.seen = {}

    def next(self, timeout):
        """The next message from the autopilot (decoded), or None after `timeout` wall seconds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.m.recv_match(blocking=True, timeout=min(0.25, max(deadline - time.monotonic(), 0.01)))
            if msg is None:
                continue
            kind = msg.get_type()
            assert kind != "BAD_DATA", f"a frame pymavlink could not take: {msg}"
            buf = bytes(msg.get_msgbuf())
            msg_id, source = frame_header(buf)
            if source != self.m.target_system:
                continue
            if kind.startswith("UNKNOWN_"):
                assert msg_id in self.parser_ids, f"message {msg_id}: neither pymavlink nor EXTRA_XML defines it"
                msg = self.parser.decode(bytearray(buf))
            self.seen[msg_id] = self.seen.get(msg_id, 0) + 1
            return msg
        return None

    def wait(self, name, timeout, condition=None):
        """The next `name` satisfying condition(msg) within `timeout` wall seconds, or None."""
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            msg = self.next(left)
            if msg is not None and msg.get_type() == name and (condition is None or condition(msg)):
                return msg
        return None

    def command(self, command, params=(), timeout=2.0):
        """COMMAND_LONG; its ACK, read in order with everything else (so what follows the ACK is still to come)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.m.mav.command_long_send(self.m.target_system, self.m.target_component, command, 0, *p)
        return self.wait("COMMAND_ACK", timeout, lambda a: a.command == command)


def test_protocol_version_reaches_the_wire(sitl, extra):
    w = Wire(sitl.mavlink(), extra)
    requests = ((mavlink.MAV_CMD_REQUEST_MESSAGE, (300,)), (mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, (1,)))
    for command, params in requests:
        ack = w.command(command, params)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"{command}: {ack}"
        pv = w.wait("PROTOCOL_VERSION", 1.0)
        assert pv is not None, f"ACCEPTED, but no PROTOCOL_VERSION followed on the wire for command {command}"
        assert (pv.version, pv.min_version, pv.max_version) == (200, 100, 200)
        assert list(pv.spec_version_hash) == [0] * 8 and list(pv.library_version_hash) == [0] * 8


def test_every_requestable_message_arrives(sitl, extra):
    """Table-driven: with every stream off, REQUEST_MESSAGE of each message brings it, decoded and CRC-checked."""
    w = Wire(sitl.mavlink(), extra)
    for msg_id, (name, streamed) in REQUESTABLE.items():
        if streamed:
            ack = w.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, -1))
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"interval -1 for {name}: {ack}"
    missing = []
    for msg_id, (name, _) in REQUESTABLE.items():
        ack = w.command(mavlink.MAV_CMD_REQUEST_MESSAGE, (msg_id,))
        if msg_id in NOTHING_TO_SEND:
            # Nothing to say now (no orbit flown): DENIED, as PX4 answers a request it cannot fill.
            if ack is None or ack.result != mavlink.MAV_RESULT_DENIED:
                missing.append(f"{name} ({msg_id}): wanted DENIED, ACK {ack}")
            continue
        if ack is None or ack.result != mavlink.MAV_RESULT_ACCEPTED:
            missing.append(f"{name} ({msg_id}): ACK {ack}")
            continue
        # The message follows its ACK on the same link; its stream is off, so this one is the answer.
        if w.wait(name, 1.0) is None:
            missing.append(f"{name} ({msg_id}): ACCEPTED, but nothing on the wire")
    assert not missing, "\n".join(missing)
    # The other requests that are answered with a message.
    for command, params, name in (
        (mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, (1,), "AUTOPILOT_VERSION"),
        (mavlink.MAV_CMD_GET_HOME_POSITION, (), "HOME_POSITION"),
        (mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, (105,), "MESSAGE_INTERVAL"),
    ):
        ack = w.command(command, params)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, f"{command}: {ack}"
        assert w.wait(name, 1.0) is not None, f"no {name} after command {command}"
    print("frames seen by message id:", dict(sorted(w.seen.items())))


def statustext_chunks(w, predicate, timeout):
    """The STATUSTEXT chunks of the next long text whose first chunk satisfies predicate(text)."""
    first = w.wait("STATUSTEXT", timeout, lambda t: t.id != 0 and t.chunk_seq == 0 and predicate(t.text))
    assert first is not None, "no chunked STATUSTEXT"
    chunks = [first]
    while len(chunks[-1].text) == 50:
        nxt = w.wait("STATUSTEXT", 1.0, lambda t: t.id == first.id)
        assert nxt is not None, f"a chunk is missing after {[c.text for c in chunks]}"
        chunks.append(nxt)
    return chunks


def test_a_long_statustext_goes_out_in_chunks_of_one_id(sitl, extra):
    w = Wire(sitl.mavlink(), extra)
    m = w.m
    # A refusal of 48 characters: one message, id 0.
    m.mav.param_set_send(m.target_system, m.target_component, b"COM_OF_LOSS_T", -5.0, mavlink.MAV_PARAM_TYPE_REAL32)
    short = w.wait("STATUSTEXT", 2.0, lambda t: t.text.startswith("COM_OF_LOSS_T"))
    assert short is not None and (short.id, short.chunk_seq) == (0, 0), short
    # One of more than 50, twice: each in chunks 0, 1 of one nonzero id, the two with different ids.
    texts = []
    for _ in range(2):
        m.mav.param_set_send(
            m.target_system, m.target_component, b"MPC_Z_VEL_MAX_UP", -5.0, mavlink.MAV_PARAM_TYPE_REAL32
        )
        chunks = statustext_chunks(w, lambda t: t.startswith("MPC_Z_VEL_MAX_UP"), 2.0)
        assert [c.chunk_seq for c in chunks] == list(range(len(chunks))) and len(chunks) >= 2, chunks
        assert len({c.id for c in chunks}) == 1 and len({c.severity for c in chunks}) == 1
        text = "".join(c.text for c in chunks)
        assert len(text) > 50 and text.startswith("MPC_Z_VEL_MAX_UP: -5 is outside"), text
        texts.append((chunks[0].id, text))
    print(texts)
    assert texts[0][0] != texts[1][0], "the same text said twice carries two ids"
    assert texts[0][1] == texts[1][1]


# -- MAVSDK: one text, HIGHRES_IMU, the geofence example's fence ------------------------------------------------


async def mavsdk_checks(udp_port, daemon):
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{udp_port}")
    system = await mavsdk.first_autopilot(timeout_s=wall(10, slack=20))
    assert system is not None, "MAVSDK found no autopilot"
    try:
        telemetry, param = TelemetryAsync(system), ParamAsync(system)
        texts = []

        async def collect():
            async for t in telemetry.subscribe_status_text():
                texts.append(t.text)

        collector = asyncio.ensure_future(collect())
        await asyncio.sleep(0.2)

        # A refused parameter: its reason is longer than 50 characters, and MAVSDK shows it as one text.
        try:
            await asyncio.wait_for(param.set_param_float("MPC_Z_VEL_MAX_UP", -5.0), timeout=5)
        except Exception as e:  # MAVSDK reports the value it did not get set as an error of its own
            print("set_param_float:", type(e).__name__, e)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and not any(t.startswith("MPC_Z_VEL_MAX_UP") for t in texts):
            await asyncio.sleep(0.1)
        said = [t for t in texts if "MPC_Z_VEL_MAX_UP" in t or "keeping" in t]
        assert said, f"MAVSDK showed no text for the refusal: {texts}"
        assert all(t.startswith("MPC_Z_VEL_MAX_UP: -5 is outside") and len(t) > 50 for t in said), said

        # HIGHRES_IMU: SET_MESSAGE_INTERVAL 105 is accepted, and MAVSDK's IMU reads it (FRD: −g down at rest).
        await asyncio.wait_for(telemetry.set_rate_imu(50.0), timeout=5)
        imus = []
        async for imu in telemetry.subscribe_imu():
            imus.append(imu)
            if len(imus) == 20:
                break
        last = imus[-1]
        print("imu:", vars(last.acceleration_frd), vars(last.magnetic_field_frd), last.temperature_degc)
        assert abs(last.acceleration_frd.down_m_s2 + 9.81) < 0.5
        assert abs(last.acceleration_frd.forward_m_s2) < 0.5 and abs(last.acceleration_frd.right_m_s2) < 0.5
        assert 0.38 < abs(last.magnetic_field_frd.down_gauss) < 0.5
        assert all(b.timestamp_us > a.timestamp_us for a, b in zip(imus, imus[1:]))

        collector.cancel()
    finally:
        mavsdk.destroy()


def test_mavsdk4_shows_one_text_and_reads_highres_imu(start_sitl):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q])
    asyncio.run(mavsdk_checks(q, daemon))
    daemon.check_alive()


def test_the_geofence_examples_fence_is_accepted_with_a_warning(sitl, extra):
    """MAVSDK-Python's examples/geofence.py uploads a square of ±0.0001° around home and, as its "no circle",
    Circle(Point(0, 0), 0, INCLUSION); MAVSDK 3 sends it as its geofence plugin assembles items (MISSION_ITEM_INT in
    GLOBAL_INT, the first item current, autocontinue 0), played here with pymavlink. (MAVSDK 4.1.0 refuses that
    circle itself with INVALID_ARGUMENT before sending anything.)"""
    w = Wire(sitl.mavlink(), extra)
    m = w.m
    home = None
    while home is None:
        ack = w.command(mavlink.MAV_CMD_REQUEST_MESSAGE, (242,))
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        home = w.wait("HOME_POSITION", 1.0)
    lat, lon = home.latitude * 1e-7, home.longitude * 1e-7
    square = [(lat - 1e-4, lon - 1e-4), (lat + 1e-4, lon - 1e-4), (lat + 1e-4, lon + 1e-4), (lat - 1e-4, lon + 1e-4)]
    items = [(mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 4.0, p) for p in square]
    items.append((mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0.0, (0.0, 0.0)))
    fence = mavlink.MAV_MISSION_TYPE_FENCE
    m.mav.mission_count_send(m.target_system, m.target_component, len(items), fence)
    ack, texts = None, []
    deadline = time.monotonic() + 5
    while ack is None and time.monotonic() < deadline:
        msg = w.next(1.0)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_REQUEST_INT" and msg.mission_type == fence:
            command, p1, (x, y) = items[msg.seq]
            m.mav.mission_item_int_send(
                m.target_system, m.target_component, msg.seq, mavlink.MAV_FRAME_GLOBAL_INT, command,
                int(msg.seq == 0), 0, p1, 0, 0, 0, round(x * 1e7), round(y * 1e7), 0, fence,
            )
        elif msg.get_type() == "MISSION_ACK" and msg.mission_type == fence:
            ack = msg
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED, ack
    while (t := w.wait("STATUSTEXT", 1.0)) is not None:
        texts.append(t.text)
    print("STATUSTEXT:", texts)
    said = "".join(texts)
    assert "inclusion circle at item 4 has radius 0 m and encloses nothing: ignored" in said, texts
    # Kept as uploaded: the download has all five items.
    m.mav.mission_request_list_send(m.target_system, m.target_component, fence)
    count = w.wait("MISSION_COUNT", 2.0, lambda c: c.mission_type == fence)
    assert count is not None and count.count == 5


# -- PX4's two links: `supertwist sitl` without --mavlink --------------------------------------------------------


class DefaultLinks:
    """`supertwist sitl --instance N` with PX4 SITL's two links: GCS bound on 18570+N (sending to 14550), API bound
    on 14580+N sending to 14540+N, for an N whose ports are free here."""

    def __init__(self, tmp, speed):
        for _ in range(50):
            n = random.randrange(100, 250)
            if all(port_free(p) for p in (18570 + n, 14580 + n, 14540 + n)):
                break
        else:
            pytest.skip("no free instance ports")
        self.instance = n
        self.gcs_port, self.api_target = 18570 + n, 14540 + n
        (tmp / "logs").mkdir(parents=True, exist_ok=True)
        self.stderr_path = tmp / "daemon.stderr"
        self.argv = [str(daemon_binary()), "sitl", "--instance", str(n), "--speed", f"{speed:g}"]
        self.argv += ["--log-dir", str(tmp / "logs")]
        env = dict(os.environ, RUST_LOG="info", NO_COLOR="1")
        self._err = open(self.stderr_path, "wb")
        self.proc = subprocess.Popen(
            self.argv, cwd=tmp, stdin=subprocess.DEVNULL, stdout=self._err, stderr=self._err, env=env
        )
        self.conns = []

    def describe(self):
        return f"$ {' '.join(self.argv)}\n{tail(self.stderr_path)}"

    def api(self):
        """pymavlink where the API link sends (MAVSDK's and scripts' 14540+N), with the autopilot heard."""
        m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.api_target}", source_system=245)
        return self._heard(m)

    def gcs(self):
        """pymavlink talking to the GCS link's own port (a peer it answers), with the autopilot heard."""
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{self.gcs_port}", source_system=255, source_component=190)
        return self._heard(m)

    def _heard(self, m):
        m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.conns.append(m)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while time.monotonic() < deadline:
            assert self.proc.poll() is None, f"the daemon exited\n{self.describe()}"
            m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if hb is not None and hb.get_srcSystem() == self.instance + 1:
                m.target_system, m.target_component = hb.get_srcSystem(), hb.get_srcComponent()
                return m
        raise AssertionError(f"no HEARTBEAT on the link\n{self.describe()}")

    def stop(self):
        for m in self.conns:
            m.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self._err.close()
        return self.proc.returncode


def port_free(port):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


@pytest.fixture
def default_links(request, tmp_path):
    """Factory: default_links(speed) -> DefaultLinks, stopped at teardown (exit status 0 required)."""
    started = []

    def start(speed=SPEED):
        d = DefaultLinks(tmp_path / f"sitl{len(started)}", speed)
        started.append(d)
        attach_log(request.node, f"supertwist sitl --instance {d.instance}", d.describe)
        return d

    yield start
    codes = [d.stop() for d in started]
    assert all(c == 0 for c in codes), f"exit status {codes}"


def sim_rates(m, types, sim_seconds, daemon_check):
    """Rate (Hz of simulated time, from time_boot_ms or time_usec) of each of `types` over `sim_seconds`; a type
    that does not come is 0."""
    stamps = {t: [] for t in types}
    first_ms = None
    deadline = time.monotonic() + wall(sim_seconds) + 5
    while time.monotonic() < deadline:
        daemon_check()
        msg = m.recv_match(type=list(types) + ["HEARTBEAT"], blocking=True, timeout=0.25)
        if msg is None or msg.get_srcSystem() != m.target_system:
            continue
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            continue
        t_ms = msg.time_boot_ms if hasattr(msg, "time_boot_ms") else msg.time_usec / 1000.0
        first_ms = t_ms if first_ms is None else first_ms
        if t_ms - first_ms > sim_seconds * 1000:
            break
        stamps[kind].append(t_ms)
    return {t: (len(s) - 1) / ((s[-1] - s[0]) / 1000.0) if len(s) > 2 else 0.0 for t, s in stamps.items()}


@pytest.mark.xdist_group("px4-ports")
def test_the_api_link_streams_px4s_onboard_set_and_the_gcs_link_its_normal_set(default_links):
    # --speed 2: ATTITUDE's 100 Hz is 200 Hz of wall time, under the 250 Hz cap per stream.
    d = default_links(speed=2)

    def check():
        if d.proc.poll() is not None:
            pytest.fail(f"the daemon exited\n{d.describe()}")

    types = ["ATTITUDE", "HIGHRES_IMU", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "ALTITUDE", "ATTITUDE_TARGET"]
    api = sim_rates(d.api(), types, 3.0, check)
    gcs = sim_rates(d.gcs(), types, 3.0, check)
    print("API link (Hz, simulated):", api)
    print("GCS link (Hz, simulated):", gcs)
    onboard = {"ATTITUDE": 100, "HIGHRES_IMU": 50, "LOCAL_POSITION_NED": 30, "GLOBAL_POSITION_INT": 50}
    onboard |= {"ALTITUDE": 10, "ATTITUDE_TARGET": 10}
    normal = {"ATTITUDE": 15, "HIGHRES_IMU": 0, "LOCAL_POSITION_NED": 1, "GLOBAL_POSITION_INT": 5}
    normal |= {"ALTITUDE": 1, "ATTITUDE_TARGET": 2}
    for kind, rate in onboard.items():
        assert api[kind] == pytest.approx(rate, rel=0.1), f"API {kind}: {api[kind]:.1f} Hz, PX4's onboard {rate}"
    for kind, rate in normal.items():
        assert gcs[kind] == pytest.approx(rate, rel=0.1, abs=0.3), f"GCS {kind}: {gcs[kind]:.1f} Hz, PX4's {rate}"


@pytest.mark.xdist_group("px4-ports")
def test_qgroundcontrols_connect_sequence_is_answered_within_a_second_each(default_links, extra):
    """QGroundControl's InitialConnectStateMachine on the GCS link, each step timed on the wall clock:
    AUTOPILOT_VERSION, PROTOCOL_VERSION, the standard modes (AVAILABLE_MODES: answered, or refused at once), every
    parameter, then the mission, geofence and rally point counts (component metadata and MAVLink FTP are not played
    here)."""
    d = default_links()
    w = Wire(d.gcs(), extra)
    m = w.m
    took = {}

    def timed(what, fn):
        t0 = time.monotonic()
        got = fn()
        took[what] = time.monotonic() - t0
        assert got, f"{what}: no answer"
        assert took[what] < 1.0, f"{what}: {took[what]:.3f} s"
        return got

    def request(msg_id, name):
        def go():
            ack = w.command(mavlink.MAV_CMD_REQUEST_MESSAGE, (msg_id,), timeout=1.0)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED, ack
            return w.wait(name, 1.0)

        return go

    timed("AUTOPILOT_VERSION", request(148, "AUTOPILOT_VERSION"))
    pv = timed("PROTOCOL_VERSION", request(300, "PROTOCOL_VERSION"))
    assert pv.max_version >= 200, "QGroundControl keeps MAVLink 2"
    ack = timed("AVAILABLE_MODES", lambda: w.command(mavlink.MAV_CMD_REQUEST_MESSAGE, (435,), timeout=1.0))
    if ack.result == mavlink.MAV_RESULT_ACCEPTED:
        timed("AVAILABLE_MODES message", lambda: w.wait("AVAILABLE_MODES", 1.0))

    def all_params():
        m.mav.param_request_list_send(m.target_system, m.target_component)
        got, count = set(), None
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline and (count is None or len(got) < count):
            p = w.wait("PARAM_VALUE", deadline - time.monotonic())
            if p is not None:
                got.add(p.param_index)
                count = p.param_count
        return count is not None and len(got) == count and count

    count = timed("every parameter", all_params)

    for plan, name in ((0, "mission"), (1, "geofence"), (2, "rally points")):

        def counted(plan=plan):
            m.mav.mission_request_list_send(m.target_system, m.target_component, plan)
            return w.wait("MISSION_COUNT", 1.0, lambda c: c.mission_type == plan)

        c = timed(name, counted)
        assert c.count == 0
    print(f"{count} parameters; wall seconds:", {k: round(v, 3) for k, v in took.items()})
