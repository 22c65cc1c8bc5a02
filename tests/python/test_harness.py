"""The harness itself: a daemon whose free port was taken before it could bind it is started again on another."""

import socket

from conftest import Daemon, free_udp_port


def test_a_daemon_whose_port_was_taken_at_start_is_started_again_on_another(tmp_path):
    port = free_udp_port()
    thief = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    thief.bind(("127.0.0.1", port))
    d = Daemon("taken", tmp_path / "taken", port)
    try:
        m = d.mavlink()
        assert d.port != port
        assert m.first_heartbeat.get_srcSystem() == 1
        assert "port taken at start; started again" in d.stderr()
    finally:
        thief.close()
        assert d.stop() == 0
