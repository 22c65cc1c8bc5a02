"""Type stubs of the native module (Rust, PyO3). Units are SI; positions and velocities inertial NWU (z up, z = 0
the ground), body rates FLU, attitude a unit quaternion (w, x, y, z) rotating body into inertial."""

import os
from typing import Any, Callable, Dict, List, Optional, Protocol, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt
import pandas as pd

_Path = Union[str, "os.PathLike[str]"]
_World = Union[str, "os.PathLike[str]", Dict[str, Any]]
_F64 = npt.NDArray[np.float64]

STATE_COLUMNS: List[str]
"""The 17 columns of a state row: x_m y_m z_m, vx_m_s vy_m_s vz_m_s, qw qx qy qz, p_rad_s q_rad_s r_rad_s,
w1_rad_s..w4_rad_s."""
FLIGHT_COLUMNS: List[str]
"""The 63 columns of flight.csv, and of the DataFrame `Sim.fly` returns."""
CONTROLLERS: List[str]
"""The built-in controllers: st-smc, smc, it2-fuzzy, pid, ast-smc."""

class ConfigError(ValueError):
    """A configuration that cannot be used; `file`, `key` and `expected` say which and what was expected."""

    file: Optional[str]
    key: Optional[str]
    expected: Optional[str]

class State:
    """A vehicle's state at one instant."""

    @property
    def position(self) -> _F64:
        """(x, y, z) in m, inertial NWU."""
    @property
    def velocity(self) -> _F64:
        """m/s, inertial NWU."""
    @property
    def attitude(self) -> _F64:
        """Unit quaternion (w, x, y, z), body (FLU) to inertial (NWU)."""
    @property
    def euler(self) -> _F64:
        """Z-Y-X Euler angles (roll, pitch, yaw) in rad; yaw not wrapped."""
    @property
    def rates(self) -> _F64:
        """Body rates (p, q, r) in rad/s, FLU."""
    @property
    def rotor_speeds(self) -> _F64:
        """ω1..ω4 in rad/s."""
    def to_array(self) -> _F64:
        """The 17 values of STATE_COLUMNS."""

class Reference:
    """What the vehicle is asked to do at one instant."""

    @property
    def position(self) -> _F64: ...
    @property
    def velocity(self) -> _F64: ...
    @property
    def acceleration(self) -> _F64: ...
    @property
    def yaw(self) -> float: ...
    @property
    def yaw_rate(self) -> float: ...

class Controller(Protocol):
    """A control law written in Python: called once per 1 ms tick with the estimated state."""

    def update(self, state: State, reference: Reference, dt: float) -> Sequence[float]:
        """The four rotor speeds (rad/s, ≥ 0) to fly for the next `dt` s."""

class Sim:
    """One simulated quadcopter, stepped a control tick (1 ms) at a time."""

    def __init__(
        self,
        airframe: Optional[str] = None,
        controller: Union[str, Controller, None] = None,
        world: Optional[_World] = None,
        seed: Optional[int] = None,
        *,
        scenario: Optional[_Path] = None,
        position: Sequence[float] = (0.0, 0.0, 2.0),
        yaw: float = 0.0,
        rotors: str = "hover",
        airframe_params: Optional[Dict[str, Any]] = None,
    ) -> None: ...
    def step(self, n: int = 1) -> int:
        """Advances n ticks (fewer if the flight diverges); returns the ticks stepped."""
    @property
    def time(self) -> float:
        """Simulated time (s)."""
    @property
    def ticks(self) -> int: ...
    @property
    def dt(self) -> float:
        """Control period (s)."""
    @property
    def state(self) -> State:
        """The true state."""
    @property
    def estimate(self) -> State:
        """The state the controller flies."""
    @property
    def reference(self) -> Reference: ...
    @property
    def controller(self) -> str: ...
    @property
    def diverged(self) -> Optional[str]:
        """non_finite, tilt, out_of_bounds, or None."""
    @property
    def output(self) -> Optional[Dict[str, List[float]]]:
        """The last tick's u, sliding, gains and attitude_target."""
    @property
    def metrics(self) -> Optional[Dict[str, Any]]:
        """The last fly()'s metrics (metrics.json's fields)."""
    def set_reference(
        self,
        position: Optional[Sequence[float]] = None,
        yaw: float = 0.0,
        velocity: Optional[Sequence[float]] = None,
        acceleration: Optional[Sequence[float]] = None,
        *,
        scenario: Optional[_Path] = None,
    ) -> None: ...
    def set_rotor_speeds(self, speeds: Optional[npt.ArrayLike]) -> None:
        """Fly these four rotor speeds (rad/s) instead of the controller; None gives control back."""
    def reset(self) -> None: ...
    def fly(self, scenario: Optional[_Path] = None, duration: Optional[float] = None) -> pd.DataFrame:
        """Flies a scenario's reference; the flight with flight.csv's columns."""

class Batch:
    """n vehicles stepped together in parallel."""

    def __init__(
        self,
        n: int,
        airframe: Union[str, Sequence[str], None] = None,
        controller: Union[str, Sequence[str], None] = None,
        world: Union[_World, Sequence[_World], None] = None,
        seeds: Union[int, Sequence[int], npt.ArrayLike, None] = None,
        *,
        position: Optional[npt.ArrayLike] = None,
        yaw: float = 0.0,
        rotors: str = "hover",
        airframe_params: Optional[Dict[str, Any]] = None,
    ) -> None: ...
    def __len__(self) -> int: ...
    def step(self, k: int = 1) -> None: ...
    @property
    def states(self) -> _F64:
        """(n, 17) read-only view, updated in place by step and reset."""
    def estimates(self) -> _F64: ...
    @property
    def times(self) -> _F64: ...
    @property
    def rotor_limits(self) -> _F64:
        """(n,) each vehicle's highest rotor speed (rad/s): its airframe's limit, or twice hover without one."""
    @property
    def diverged(self) -> npt.NDArray[np.bool_]: ...
    def set_setpoints(self, setpoints: _F64) -> None:
        """(n, 4): x, y, z (m), yaw (rad)."""
    def set_rotor_speeds(self, speeds: _F64) -> None:
        """(n, 4) rotor speeds (rad/s)."""
    def reset(
        self, mask: Optional[npt.NDArray[np.bool_]] = None, seeds: Optional[npt.NDArray[np.uint64]] = None
    ) -> None: ...

class Sitl:
    """PX4-compatible vehicles on threads of this process."""

    def __init__(
        self,
        vehicles: int = 1,
        *,
        airframe: Optional[str] = None,
        controller: Optional[str] = None,
        world: Optional[_World] = None,
        seed: Optional[int] = None,
        mission: Optional[_Path] = None,
        speed: Union[float, str, None] = None,
        home: Optional[Tuple[float, float, float]] = None,
        ports: str = "free",
        api: bool = True,
        log_dir: Optional[_Path] = None,
        data_dir: Optional[_Path] = None,
        auto_start: bool = False,
        exit_on_land: bool = False,
    ) -> None: ...
    def start(self) -> None: ...
    def stop(self) -> Optional[Dict[str, Any]]: ...
    def wait(self, timeout: Optional[float] = None) -> bool: ...
    @property
    def running(self) -> bool: ...
    def __len__(self) -> int: ...
    def system_id(self, i: int = 0) -> int: ...
    def mavlink_url(self, i: int = 0) -> str: ...
    def mavsdk_url(self, i: int = 0) -> str: ...
    def ports(self, i: int = 0) -> Dict[str, Optional[int]]: ...
    @property
    def help(self) -> str: ...
    def summary(self) -> Optional[Dict[str, Any]]: ...

def sweep(
    path: _Path,
    out: _Path,
    jobs: Optional[int] = None,
    csv: bool = False,
    figures: bool = False,
    progress: Optional[Callable[[int, int], None]] = None,
) -> Tuple[List[str], List[str], List[List[Any]]]: ...
