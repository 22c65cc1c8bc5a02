"""A short soak: scripts/soak.py's eight ground stations (mission uploads, parameter read and set storms) against
the daemon at `--speed 1` for 20 s. Every request is answered and nothing is dropped; the figures (memory, drift)
are printed, not asserted: they are measurements, for scripts/soak.py's full run."""

import soak
from conftest import daemon_binary


def test_a_short_soak_loses_no_reply(capsys):
    args = soak.parse_args(["--minutes", "0.34", "--sample", "2", "--window", "5", "--bin", str(daemon_binary())])
    r = soak.soak(args, log=lambda *_: None)
    with capsys.disabled():
        soak.report(r)
    assert r["lost"] == 0, r
    assert r["answered"] == r["reads"] + r["sets"], r
    assert r["uploads"] >= 1, r
    assert r["links"] and all(link["inbound_dropped"] == 0 and link["outbound_dropped"] == 0 for link in r["links"]), r
    assert all(link["rate_limited"] == 0 and link["refused"] == 0 for link in r["links"]), r
