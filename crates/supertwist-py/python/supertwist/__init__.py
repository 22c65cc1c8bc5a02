"""supertwist from Python: the quadcopter simulator and its PX4-compatible MAVLink SITL.

- ``Sim``: one vehicle (plant, world, sensors and estimator, controller), stepped a control tick (1 ms) at a time;
  ``Sim(scenario=...)`` is the vehicle ``supertwist fly`` flies, bit for bit.
- ``Batch``: many vehicles stepped in parallel in Rust with the GIL released; their states an ``(n, 17)`` array.
- ``fly`` and ``sweep``: a scenario flight or a robustness campaign, as pandas DataFrames.
- ``sitl``: vehicles speaking MAVLink on threads of this process, for testing a MAVLink app (pymavlink, MAVSDK,
  MAVProxy); the pytest plugin's ``sitl`` fixture is built on it.
- ``supertwist.gym``: Gymnasium vector environments (``pip install supertwist[gym]``).

Units are SI. Positions and velocities are inertial NWU (z up, z = 0 the ground), body rates FLU, the attitude a
unit quaternion (w, x, y, z) rotating body into inertial.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from typing import Any, Iterator, Optional, Union

from ._supertwist import (
    CONTROLLERS,
    FLIGHT_COLUMNS,
    STATE_COLUMNS,
    Batch,
    ConfigError,
    Reference,
    Sim,
    Sitl,
    State,
)
from ._supertwist import sweep as _sweep

__all__ = [
    "CONTROLLERS",
    "FLIGHT_COLUMNS",
    "STATE_COLUMNS",
    "Batch",
    "ConfigError",
    "Reference",
    "Sim",
    "Sitl",
    "State",
    "fly",
    "sitl",
    "sweep",
]

__version__ = "0.1.0"

PathLike = Union[str, "os.PathLike[str]"]


def _plain(value: Any) -> Any:
    """``json.dumps``'s fallback for the native module's arguments: numpy scalars and arrays as Python numbers and
    lists, paths as strings."""
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"{type(value).__name__} is not a number, a string, a list or a dict")


def fly(
    scenario: PathLike,
    controller: Optional[str] = None,
    *,
    airframe: Optional[str] = None,
    world: Any = None,
    seed: Optional[int] = None,
):
    """Flies a scenario file as ``supertwist fly SCENARIO`` does and returns ``(flight, metrics)``: the flight as a
    DataFrame with ``flight.csv``'s columns (double precision) and the fields of ``metrics.json``. ``controller``
    defaults to the scenario's first; ``airframe``, ``world`` and ``seed`` override the scenario's as the command's
    options do."""
    sim = Sim(airframe, controller, world, seed, scenario=os.fspath(scenario))
    flight = sim.fly()
    return flight, sim.metrics


class _Progress:
    """A progress bar for ``sweep``: tqdm's (``tqdm.auto``: a widget in notebooks) when tqdm is installed, else one
    line on a terminal's stderr, else nothing."""

    def __init__(self, name: str, enabled: bool):
        self.bar = None
        self.line = False
        self.name = name
        if not enabled:
            return
        try:
            from tqdm.auto import tqdm
        except ImportError:
            self.line = sys.stderr.isatty()
            return
        self.bar = tqdm(desc=name, unit="flight")

    def __call__(self, done: int, total: int) -> None:
        if self.bar is not None:
            if self.bar.total != total:
                self.bar.total = total
            self.bar.n = done
            self.bar.refresh()
        elif self.line:
            print(f"\r{self.name}: {done}/{total} flights", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.line:
            print(file=sys.stderr)


def sweep(
    campaign: PathLike,
    jobs: Optional[int] = None,
    *,
    out: Optional[PathLike] = None,
    csv: bool = False,
    figures: bool = False,
    progress: bool = True,
):
    """Flies a campaign file (``mission/robustness.toml``) as ``supertwist sweep`` does, on ``jobs`` threads (default:
    every core), and returns its rows as a DataFrame with the columns of ``results.parquet``. The outputs
    (``results.parquet``, ``summary.json``, ``summary.md``; with ``figures`` the figures, with ``csv`` every flight's
    records) are written to ``out``, or to a temporary directory that is removed. Shows a progress bar (tqdm's when
    installed). Ctrl-C finishes the flights in the air and raises KeyboardInterrupt."""
    import pandas as pd

    path = os.fspath(campaign)
    bar = _Progress(os.path.basename(path), progress)
    try:
        if out is None:
            with tempfile.TemporaryDirectory(prefix="supertwist-sweep-") as tmp:
                columns, types, rows = _sweep(path, tmp, jobs, csv, figures, bar)
        else:
            columns, types, rows = _sweep(path, os.fspath(out), jobs, csv, figures, bar)
    finally:
        bar.close()
    return _frame(pd, columns, types, rows)


def _frame(pd, columns, types, rows):
    """The rows as a DataFrame: float64 for floats (NaN where empty), int64 for integers and bool for booleans
    (pandas' nullable Int64 and boolean, with <NA>, in a column some rows leave empty), pandas' nullable string
    for text."""
    data = {}
    for i, (name, kind) in enumerate(zip(columns, types)):
        values = [r[i] for r in rows]
        empty = any(v is None for v in values)
        if kind == "float":
            data[name] = pd.array([float("nan") if v is None else v for v in values], dtype="float64")
        elif kind == "int":
            data[name] = pd.array(values, dtype="Int64" if empty else "int64")
        elif kind == "bool":
            data[name] = pd.array(values, dtype="boolean" if empty else "bool")
        else:
            # pandas' nullable string dtype: an empty cell is <NA> on pandas 2 and 3 alike ("str" turned None into
            # the text "None" before pandas 3).
            data[name] = pd.array(values, dtype="string")
    return pd.DataFrame(data, columns=columns)


@contextlib.contextmanager
def sitl(vehicles: int = 1, **options: Any) -> Iterator[Sitl]:
    """Runs ``vehicles`` PX4-compatible vehicles on threads of this process for the ``with`` block and yields the
    ``Sitl``: ``s.mavlink_url(i)`` for ``pymavlink.mavutil.mavlink_connection`` (and MAVProxy's ``--master``),
    ``s.mavsdk_url(i)`` for MAVSDK, ``s.system_id(i)``. Each vehicle's links send to free UDP ports on loopback
    (``ports="px4"``: PX4 SITL's own, 14550 and 14540+i). Options, as ``supertwist sitl``'s: ``airframe``
    (x500), ``controller`` (st-smc), ``world`` (realistic), ``seed``, ``mission`` (a .plan or .waypoints file),
    ``speed`` (1.0, or "max"), ``home`` ((lat, lon, alt)), ``api`` (True: the API link too), ``log_dir``,
    ``data_dir``, ``auto_start``, ``exit_on_land``. On leaving the block the vehicles stop cleanly; their summary
    is then ``s.summary()``."""
    s = Sitl(vehicles, **options)
    s.start()
    try:
        yield s
    except BaseException:
        # The block's own exception is the one to see; a run that also failed is said in the summary.
        try:
            s.stop()
        except Exception:
            pass
        raise
    s.stop()
