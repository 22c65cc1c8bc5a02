"""The Python package's tests, run by scripts/test in a fresh virtual environment holding the built wheel (as a user
installs it) and the clients the tests drive; the repository's scenario files and the `supertwist` binary
(SUPERTWIST_BIN) are the references a flight is compared with."""

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="session")
def repo() -> pathlib.Path:
    return REPO


@pytest.fixture(scope="session")
def supertwist_bin() -> pathlib.Path:
    path = pathlib.Path(os.environ.get("SUPERTWIST_BIN", REPO / "target" / "release" / "supertwist"))
    if not path.exists():
        pytest.skip(f"no supertwist binary at {path} (set SUPERTWIST_BIN)")
    return path
pytest_plugins = ["pytester"]
