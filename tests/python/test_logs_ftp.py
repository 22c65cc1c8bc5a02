"""Log download, MAVLink FTP and component metadata on the wire, from real clients: pymavlink (LOG_REQUEST_* by
hand, its `mavftp.MAVFTP` client), MAVSDK 4's native `log_files`, `ftp` and `component_metadata` plugins, and the
gRPC API as MAVSDK-Python's `logfile_download.py` and `ftp_list_dir.py` examples use it.

Each daemon's log directory holds the current flight's `flight.ulg` (growing while it is served) and, put there by
the test, an earlier flight in a dated session folder as PX4 SITL keeps them (`2024-05-01/12_30_00.ulg`: the first
64 KiB of the current log, a valid ULog). A download must be the earlier log byte for byte, and the current one as
far as it had been written when listed.
"""

import asyncio
import json
import os
import signal
import struct
import subprocess
import time
import zlib
from pathlib import Path

import pytest
from conftest import SPEED, daemon_binary, free_udp_port, mavlink, wall

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.component_metadata import ComponentMetadataAsync
from mavsdk.asyncio.plugins.ftp import FtpAsync
from mavsdk.asyncio.plugins.log_files import LogFilesAsync
from mavsdk.plugins.component_metadata import MetadataType
from mavsdk.plugins.ftp import FilesystemEntry, FtpError, FtpResult
from mavsdk_grpc import System
from pymavlink import mavutil
from pymavlink.mavftp import MAVFTP

EARLIER = "2024-05-01/12_30_00.ulg"
EARLIER_TIME = 1_714_566_600  # 2024-05-01 12:30:00 UTC
EARLIER_SIZE = 64 * 1024


def mavlink_crc32(data):
    """MAVLink's CRC-32 (PX4's `crc32part` from 0, no final inversion): zlib's with both inversions undone."""
    return ~zlib.crc32(data, 0xFFFFFFFF) & 0xFFFFFFFF


def put_earlier_log(daemon):
    """Copies the first 64 KiB of the current log to the session folder, dated 2024-05-01; returns the bytes."""
    current = daemon.log_dir / "flight.ulg"
    deadline = time.monotonic() + 20
    while not current.exists() or current.stat().st_size < EARLIER_SIZE:
        assert time.monotonic() < deadline, "flight.ulg is not growing"
        daemon.check_alive()
        time.sleep(0.1)
    data = current.read_bytes()[:EARLIER_SIZE]
    path = daemon.log_dir / EARLIER
    path.parent.mkdir()
    path.write_bytes(data)
    os.utime(path, (EARLIER_TIME, EARLIER_TIME))
    return data


def current_log_prefix(daemon, size):
    data = (daemon.log_dir / "flight.ulg").read_bytes()
    assert len(data) >= size, "the log only grows"
    return data[:size]


# -- pymavlink -------------------------------------------------------------------------------------------------------


def next_of(m, types, timeout, condition=lambda _: True):
    """Next message of `types` from the vehicle, including those pymavlink does not know (UNKNOWN_<id>, source 0)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = m.recv_match(type=types, blocking=True, timeout=0.2)
        if msg is not None and condition(msg):
            return msg
    return None


def list_logs(m):
    m.mav.log_request_list_send(m.target_system, m.target_component, 0, 0xFFFF)
    entries = {}
    while True:
        e = next_of(m, "LOG_ENTRY", 5)
        assert e is not None, f"LOG_ENTRY missing after {sorted(entries)}"
        if e.num_logs == 0:
            return []
        entries[e.id] = e
        if len(entries) == e.num_logs:
            return [entries[i] for i in range(e.num_logs)]


def download_log(m, entry, timeout=30):
    """LOG_REQUEST_DATA for the whole log, then again for what went missing; returns (bytes, ATTITUDE seen)."""
    got = {}
    attitudes = 0
    deadline = time.monotonic() + timeout
    missing = [(0, entry.size)]
    while missing:
        assert time.monotonic() < deadline, f"log {entry.id}: {len(got)} of {entry.size // 90 + 1} blocks"
        ofs, count = missing[0]
        m.mav.log_request_data_send(m.target_system, m.target_component, entry.id, ofs, count)
        while True:
            msg = m.recv_match(type=["LOG_DATA", "ATTITUDE"], blocking=True, timeout=0.5)
            if msg is None:
                break
            if msg.get_type() == "ATTITUDE":
                attitudes += 1
                continue
            if msg.id == entry.id and msg.count > 0:
                got[msg.ofs] = bytes(msg.data[: msg.count])
            if msg.ofs + msg.count >= ofs + count:
                break
        have = 0
        missing = []
        for o in sorted(got):
            if o > have:
                missing.append((have, o - have))
            have = max(have, o + len(got[o]))
        if have < entry.size:
            missing.append((have, entry.size - have))
    data = b"".join(got[o] for o in sorted(got))
    return data, attitudes


def test_pymavlink_downloads_the_logs_byte_for_byte_and_erases_the_earlier_one(sitl):
    m = sitl.mavlink()
    earlier = put_earlier_log(sitl)
    before = (sitl.log_dir / "flight.ulg").stat().st_size
    entries = list_logs(m)
    assert len(entries) == 2, entries
    assert (entries[0].size, entries[0].time_utc, entries[0].last_log_num) == (EARLIER_SIZE, EARLIER_TIME, 1)
    assert entries[1].size >= before, "the current flight, listed as it is being written"
    assert abs(entries[1].time_utc - time.time()) < 60

    t0 = time.monotonic()
    data, _ = download_log(m, entries[0])
    assert data == earlier
    data, attitudes = download_log(m, entries[1])
    took = time.monotonic() - t0
    assert data == current_log_prefix(sitl, entries[1].size)
    print(f"{EARLIER_SIZE + entries[1].size} bytes in {took:.1f} s, {attitudes} ATTITUDE meanwhile")
    # Telemetry went on meanwhile: the download did not starve it.
    assert attitudes >= 10 * took, f"{attitudes} ATTITUDE in {took:.1f} s"

    m.mav.log_erase_send(m.target_system, m.target_component)
    text = next_of(m, "STATUSTEXT", 5, lambda t: t.text.startswith("Logs erased"))
    assert text is not None and text.text == "Logs erased: 1, 1 in use kept"
    assert not (sitl.log_dir / EARLIER).parent.exists(), "the session folder went with its log"
    assert (sitl.log_dir / "flight.ulg").exists()
    assert [e.size > 0 for e in list_logs(m)] == [True]


def request_message(m, message_id):
    m.mav.command_long_send(
        m.target_system, m.target_component, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, message_id, 0, 0, 0, 0, 0, 0
    )


def component_metadata_message(raw):
    """COMPONENT_METADATA from pymavlink's UNKNOWN_397 (its message set lacks it): the frame, header 10 bytes."""
    payload = bytes(raw.data[10:-2]).ljust(108, b"\0")
    time_boot_ms, file_crc = struct.unpack_from("<II", payload)
    uri = payload[8:108].split(b"\0")[0].decode()
    return time_boot_ms, file_crc, uri


def test_pymavlink_gets_the_component_metadata_within_a_second_and_its_files_over_ftp(sitl):
    m = sitl.mavlink()
    t0 = time.monotonic()
    request_message(m, 397)
    ack = next_of(m, "COMMAND_ACK", 2, lambda a: a.command == mavlink.MAV_CMD_REQUEST_MESSAGE)
    raw = next_of(m, "UNKNOWN_397", 2)
    took = time.monotonic() - t0
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert raw is not None, "no COMPONENT_METADATA"
    assert took < 1.0, f"COMPONENT_METADATA after {took:.2f} s"
    _, general_crc, uri = component_metadata_message(raw)
    assert uri == "mftp://etc/extras/component_general.json"

    ftp = MAVFTP(m, m.target_system, m.target_component)
    general = ftp.read(uri[len("mftp://") :], 1 << 20)
    assert general is not None
    assert mavlink_crc32(general) == general_crc
    general = json.loads(general)
    assert general["version"] == 1 and general["vendorName"] == "supertwist"
    [params_type] = general["metadataTypes"]
    assert params_type["type"] == 1  # COMP_METADATA_TYPE_PARAMETER
    params = ftp.read(params_type["uri"][len("mftp://") :], 1 << 20)
    assert mavlink_crc32(params) == params_type["fileCrc"]
    params = json.loads(params)["parameters"]
    m.mav.param_request_read_send(m.target_system, m.target_component, b"MIS_TAKEOFF_ALT", -1)
    pv = next_of(m, "PARAM_VALUE", 5, lambda p: p.param_id == "MIS_TAKEOFF_ALT")
    assert len(params) == pv.param_count, "every parameter"
    alt = next(p for p in params if p["name"] == "MIS_TAKEOFF_ALT")
    assert (alt["type"], alt["units"], alt["default"], alt["min"], alt["max"]) == ("Float", "m", 2.5, 0.5, 100.0)

    assert ftp.cmd_list(["/"]).error_code == 0
    assert sorted((e.name, e.is_dir) for e in ftp.list_result) == [("etc", True), ("log", True)]
    assert ftp.cmd_list(["@MAV_LOG"]).error_code == 0
    assert {"flight.ulg", "flight.csv", "mavlink.tlog"} <= {e.name for e in ftp.list_result}
    # The log being written is served at its size when opened: wait until the daemon has flushed 100 000 bytes of it,
    # which takes a varying few seconds of wall time.
    deadline = time.monotonic() + 30
    while (sitl.log_dir / "flight.ulg").stat().st_size < 100_000:
        assert time.monotonic() < deadline, "flight.ulg never reached 100 000 bytes"
        time.sleep(0.1)
    current = ftp.read("/log/flight.ulg", 100_000)
    assert current is not None and len(current) == 100_000 and current == current_log_prefix(sitl, len(current))

    request_message(m, 395)
    raw = next_of(m, "UNKNOWN_395", 2)
    assert raw is not None, "no COMPONENT_INFORMATION"
    payload = bytes(raw.data[10:-2]).ljust(212, b"\0")
    assert struct.unpack_from("<I", payload, 4)[0] == general_crc
    assert payload[12:112].split(b"\0")[0].decode() == uri


def test_without_a_log_dir_the_log_list_is_empty_and_ftp_has_no_log_folder(tmp_path):
    port = free_udp_port()
    argv = [str(daemon_binary()), "sitl", "--speed", f"{SPEED:g}", "--mavlink", f"udpin:127.0.0.1:{port}"]
    with open(tmp_path / "daemon.stderr", "wb") as err:
        proc = subprocess.Popen(argv, cwd=tmp_path, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err)
    try:
        m = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        deadline = time.monotonic() + 20
        while (hb := m.recv_match(type="HEARTBEAT", blocking=True, timeout=0.25)) is None or hb.type == 6:
            assert proc.poll() is None and time.monotonic() < deadline, "no HEARTBEAT"
            m.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        m.target_system, m.target_component = hb.get_srcSystem(), hb.get_srcComponent()
        assert list_logs(m) == [], "one LOG_ENTRY with num_logs 0"
        ftp = MAVFTP(m, m.target_system, m.target_component)
        assert ftp.cmd_list(["/"]).error_code == 0
        assert [(e.name, e.is_dir) for e in ftp.list_result] == [("etc", True)]
        m.close()
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0, (tmp_path / "daemon.stderr").read_text()


# -- MAVSDK ----------------------------------------------------------------------------------------------------------


async def native_system(udp_port, daemon):
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    await mavsdk.add_any_connection(f"udpin://127.0.0.1:{udp_port}")
    system = await mavsdk.first_autopilot(timeout_s=wall(10, slack=20))
    assert system is not None, "MAVSDK found no autopilot"
    daemon.check_alive()
    return mavsdk, system


async def native_logs_ftp_metadata(udp_port, daemon, earlier, tmp):
    mavsdk, system = await native_system(udp_port, daemon)
    try:
        logs = LogFilesAsync(system)
        entries = await asyncio.wait_for(logs.get_entries(), timeout=10)
        assert [(e.id, e.size_bytes) for e in entries][:1] == [(0, EARLIER_SIZE)] and len(entries) == 2
        assert entries[0].date == "2024-05-01T12:30:00Z"
        for e in entries:
            path = tmp / f"log-{e.id}.ulg"
            async for _result, _progress in logs.download_log_file(e, str(path)):
                pass
            want = earlier if e.id == 0 else current_log_prefix(daemon, e.size_bytes)
            assert path.read_bytes() == want, f"log {e.id}"

        ftp = FtpAsync(system)
        root = await asyncio.wait_for(ftp.list_directory("/"), timeout=10)
        assert sorted((e.name, e.entry_type) for e in root.entries) == [
            ("etc", FilesystemEntry.EntryType.DIRECTORY),
            ("log", FilesystemEntry.EntryType.DIRECTORY),
        ]
        session = await asyncio.wait_for(ftp.list_directory("/log/2024-05-01"), timeout=10)
        [entry] = session.entries
        assert (entry.name, entry.size_bytes, entry.modification_time_s) == ("12_30_00.ulg", EARLIER_SIZE, EARLIER_TIME)
        for use_burst in (True, False):
            local = tmp / f"ftp-burst-{use_burst}"
            local.mkdir()
            async for _result, _progress in ftp.download("/" + "log/" + EARLIER, str(local), use_burst):
                pass
            assert (local / "12_30_00.ulg").read_bytes() == earlier, f"burst {use_burst}"
        assert await ftp.are_files_identical(str(tmp / "log-0.ulg"), "/log/" + EARLIER)
        with pytest.raises(FtpError) as refused:
            await ftp.remove_file("/log/flight.ulg")
        assert refused.value.result == FtpResult.FILE_PROTECTED
        assert (daemon.log_dir / "flight.ulg").exists()

        metadata = ComponentMetadataAsync(system)
        await metadata.request_autopilot_component()
        deadline = time.monotonic() + 10
        while True:
            try:
                params = await metadata.get_metadata(1, MetadataType.PARAMETER)
                break
            except Exception:  # NOT_AVAILABLE until the download is done
                assert time.monotonic() < deadline, "no parameter metadata from MAVSDK"
                await asyncio.sleep(0.2)
        names = {p["name"] for p in json.loads(params.json_metadata)["parameters"]}
        assert {"MIS_TAKEOFF_ALT", "CTRL_TYPE", "COM_DISARM_PRFLT"} <= names
    finally:
        mavsdk.destroy()


def test_mavsdk4_log_files_ftp_and_component_metadata(start_sitl, tmp_path):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q])
    earlier = put_earlier_log(daemon)
    asyncio.run(native_logs_ftp_metadata(q, daemon, earlier, tmp_path))
    daemon.check_alive()


async def grpc_examples(grpc_port, daemon, earlier, tmp):
    """What MAVSDK-Python's examples do: `logfile_download.py` (every log, to a file named after its date) and
    `ftp_list_dir.py` (the root)."""
    drone = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
    await asyncio.wait_for(drone.connect(), timeout=wall(10, slack=20))
    async for state in drone.core.connection_state():
        if state.is_connected:
            break
    entries = await asyncio.wait_for(drone.log_files.get_entries(), timeout=10)
    assert len(entries) == 2
    for entry in entries:
        filename = tmp / f"log-{entry.date.replace(':', '-')}.ulog"
        async for _progress in drone.log_files.download_log_file(entry, str(filename)):
            pass
        want = earlier if entry.id == 0 else current_log_prefix(daemon, entry.size_bytes)
        assert filename.read_bytes() == want, f"log {entry.id}"
    listing = await asyncio.wait_for(drone.ftp.list_directory("/"), timeout=10)
    print("directory list", listing)
    assert sorted(e.name for e in listing.entries) == ["etc", "log"]


def test_mavsdk_grpc_as_the_examples_download_logs_and_list_ftp(start_sitl, start_mavsdk_server, tmp_path):
    q = free_udp_port()
    daemon = start_sitl(udpout_ports=[q])
    earlier = put_earlier_log(daemon)
    grpc_port = start_mavsdk_server(q)
    asyncio.run(grpc_examples(grpc_port, daemon, earlier, tmp_path))
    daemon.check_alive()


def ftp_request(m, seq, opcode, path):
    """One FTP request by hand; returns the reply's (opcode, data)."""
    data = path.encode()
    payload = struct.pack("<HBBBBBBI", seq, 0, opcode, len(data), 0, 0, 0, 0) + data
    m.mav.file_transfer_protocol_send(0, m.target_system, m.target_component, payload.ljust(251, b"\0"))
    reply = next_of(m, "FILE_TRANSFER_PROTOCOL", 3, lambda r: struct.unpack_from("<H", bytes(r.payload))[0] == seq + 1)
    assert reply is not None, f"no reply to opcode {opcode} {path}"
    raw = bytes(reply.payload)
    return raw[3], raw[12 : 12 + raw[4]]


def test_the_log_directory_is_never_left(start_sitl):
    """Nothing outside --log-dir is reachable: `..` is refused (FileProtected), a link out is not followed."""
    daemon = start_sitl()
    outside = daemon.log_dir.parent / "outside.txt"
    outside.write_text("not served")
    (daemon.log_dir / "link.txt").symlink_to(outside)
    m = daemon.mavlink()
    open_ro, list_dir, nak, file_protected, file_not_found = 4, 3, 129, 9, 10
    assert ftp_request(m, 10, open_ro, "/log/../outside.txt") == (nak, bytes([file_protected]))
    assert ftp_request(m, 12, open_ro, "@MAV_LOG/../../outside.txt") == (nak, bytes([file_protected]))
    assert ftp_request(m, 14, open_ro, "/log/link.txt") == (nak, bytes([file_not_found]))
    opcode, listing = ftp_request(m, 16, list_dir, "/log")
    assert opcode == 128 and b"link.txt" not in listing and b"Fflight.ulg\t" in listing
    assert Path(outside).read_text() == "not served"
