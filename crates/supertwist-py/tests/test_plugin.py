"""The pytest plugin, used as a MAVLink app's CI uses it: the `sitl` fixture with pymavlink and with MAVSDK, and
`sitl_factory` for options. The README's pytest examples are read out of README.md and run as written."""

import asyncio
import math
import pathlib
import re
import sys

import numpy as np
import pytest

import supertwist

README = pathlib.Path(__file__).resolve().parents[3] / "README.md"


def readme_example(client):
    """The ```python block right after the README's marker for `client`'s pytest example."""
    mark = f"<!-- pytest example ({client}): crates/supertwist-py/tests/test_plugin.py runs the block below -->"
    text = README.read_text(encoding="utf-8")
    assert mark in text, f"README.md lost the marker {mark}"
    block = re.match(r"\s*```python\n(.*?)\n```", text[text.index(mark) + len(mark):], re.S)
    assert block, f"no ```python block right after {mark}"
    return block.group(1) + "\n"


def test_the_readme_pymavlink_example_passes(pytester):
    pytester.makepyfile(test_app=readme_example("pymavlink"))
    result = pytester.runpytest_subprocess("-q", "--supertwist-speed", "2")
    result.assert_outcomes(passed=1)


def test_the_readme_mavsdk_example_passes(pytester):
    pytester.makepyfile(test_app=readme_example("MAVSDK"))
    result = pytester.runpytest_subprocess("-q", "--supertwist-speed", "2")
    result.assert_outcomes(passed=1)


def test_the_fixture_is_one_vehicle_on_free_ports(sitl):
    from pymavlink import mavutil

    assert sitl.running and len(sitl) == 1 and sitl.system_id() == 1
    m = mavutil.mavlink_connection(sitl.mavlink_url())
    hb = m.wait_heartbeat(timeout=10)
    assert hb is not None and m.target_system == 1
    assert hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
    m.close()


def test_the_factory_starts_vehicles_with_their_own_ids_and_ports(sitl_factory, tmp_path):
    from pymavlink import mavutil

    s = sitl_factory(3, speed=2, world="ideal", log_dir=tmp_path)
    ports = [s.ports(i) for i in range(3)]
    assert len({p["gcs"] for p in ports} | {p["api"] for p in ports}) == 6
    for i in range(3):
        m = mavutil.mavlink_connection(s.mavlink_url(i))
        m.wait_heartbeat(timeout=10)
        assert m.target_system == s.system_id(i) == i + 1
        m.close()
    summary = s.stop()
    assert summary["ticks"] > 0 and [v["system_id"] for v in summary["vehicles"]] == [1, 2, 3]
    assert (tmp_path / "vehicle-002" / "flight.csv").exists()


def test_a_mission_flown_to_the_end_in_process(repo, tmp_path):
    with supertwist.sitl(mission=repo / "mission/survey.plan", speed="max", auto_start=True, exit_on_land=True,
                         world="ideal") as s:
        assert s.wait(timeout=1e20)  # too long for the clock: for ever, until the mission ends
    m = s.summary()["vehicles"][0]["mission"]
    assert m["completed"] and m["items_reached"] == list(range(m["items_total"]))


def test_bad_sitl_options_raise_config_errors():
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sitl(0)
    assert e.value.key == "vehicles"
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sitl(ports="qgc")
    assert e.value.key == "ports"
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sitl(speed=-1)
    assert e.value.key == "speed"
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sitl(mission="/nonexistent.plan")
    assert e.value.key == "mission" and "/nonexistent.plan" in e.value.expected
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sitl(home=[47.0, 8.0])
    assert e.value.key == "home"
    assert supertwist.Sitl(home=np.array([47.4, 8.5, 488.0])).system_id() == 1
    s = supertwist.Sitl(api=False)
    with pytest.raises(ValueError, match="api=False"):
        s.mavsdk_url()
    with pytest.raises(IndexError):
        s.mavlink_url(1)
    with pytest.raises(RuntimeError, match="not been started"):
        s.wait(0)
