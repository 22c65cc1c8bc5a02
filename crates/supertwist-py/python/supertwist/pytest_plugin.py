"""The pytest plugin ``pip install supertwist`` registers (entry point ``pytest11``): fixtures that give a test a
PX4-compatible vehicle on threads of the test's own process, on free UDP ports, stopped when the test ends.

- ``sitl``: one vehicle, realistic world, real time. ``sitl.mavlink_url()`` for pymavlink,
  ``sitl.mavsdk_url()`` for MAVSDK.
- ``sitl_factory(vehicles=1, **options)``: as many as a test wants, with ``supertwist.sitl``'s options
  (``speed``, ``world``, ``mission``, ``controller``, ...).

``--supertwist-speed`` sets the default speed (e.g. 4 to run a suite's flights four times faster than real time).
"""

from __future__ import annotations

from typing import Any, Callable, Iterator, List

import pytest

import supertwist


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("supertwist", "supertwist in-process SITL")
    group.addoption(
        "--supertwist-speed",
        default="1",
        help="default speed of the sitl fixtures' vehicles: a factor > 0 (1 = real time) or max [default: 1]",
    )


def _speed(text: str) -> Any:
    return text if text == "max" else float(text)


@pytest.fixture
def sitl_factory(request: pytest.FixtureRequest) -> Iterator[Callable[..., supertwist.Sitl]]:
    """Starts vehicles with ``supertwist.sitl``'s options; every one started is stopped when the test ends."""
    started: List[supertwist.Sitl] = []
    default_speed = _speed(request.config.getoption("--supertwist-speed"))

    def start(vehicles: int = 1, **options: Any) -> supertwist.Sitl:
        options.setdefault("speed", default_speed)
        s = supertwist.Sitl(vehicles, **options)
        s.start()
        started.append(s)
        return s

    yield start
    # Every vehicle is stopped, even when one of them failed; the first failure is then raised.
    failure = None
    for s in started:
        try:
            s.stop()
        except Exception as e:
            failure = failure or e
    if failure is not None:
        raise failure


@pytest.fixture
def sitl(sitl_factory: Callable[..., supertwist.Sitl]) -> supertwist.Sitl:
    """One vehicle (x500, st-smc, realistic world) speaking MAVLink on free loopback ports."""
    return sitl_factory()
