"""Gymnasium vector environments on ``supertwist.Batch``: many quadcopters stepped together in Rust, for
reinforcement learning.

Needs Gymnasium (>= 1.0; ``pip install supertwist[gym]``). ``import supertwist`` does not import it; importing this
module without it raises ImportError saying so.

``HoverEnv(num_envs, task=..., action=...)`` is one ``gymnasium.vector.VectorEnv`` of ``num_envs`` vehicles (a
``supertwist.Batch``); ``TrackEnv`` is the same with ``task="track"``. There is no Python loop over vehicles: every
step is a few numpy operations on the batch's ``(n, 17)`` state view and one ``Batch.step`` call, which advances every
vehicle ``control_period_s / 1 ms`` control ticks in parallel with the GIL released.

Frames and units are supertwist's: SI, inertial NWU (x north, y west, z up, z = 0 the ground), body rates FLU, the
attitude a unit quaternion (w, x, y, z) rotating body into inertial. The observation is built from the *true* state
(``Batch.states``), not the estimate the built-in controller flies.

Tasks
-----
``t`` is the time since the episode's reset (s): the episode's step count times ``control_period_s``.

===========  ========================================================================================================
task         target position ``p_t(t)`` and velocity ``v_t(t)``
===========  ========================================================================================================
``hover``    ``p_t = c``, ``v_t = 0``: hold the point ``c``.
``track``    a horizontal circle around ``c``: ``p_t = c + R (cos wt, sin wt, 0)``,
             ``v_t = R w (-sin wt, cos wt, 0)``, with ``R = track_radius_m`` (default 1 m) and
             ``w = track_rate_rad_s`` (default 0.5 rad/s: 0.5 m/s, one lap in 12.6 s), counter-clockwise seen from
             above (north towards west).
===========  ========================================================================================================

``c`` is ``target`` (default (0, 0, 2) m; one point, or an ``(n, 3)`` array of one per environment) plus, when
``target_range_m`` > 0, an offset drawn uniformly from ``[-target_range_m, target_range_m]`` per axis at every
reset of that environment. Every vehicle starts at rest, level, yaw 0, rotors at hover speed, at ``start`` (default:
``target`` for ``hover``, ``target + (R, 0, 0)`` for ``track``, i.e. on the circle at ``t = 0`` when
``target_range_m`` = 0); ``Batch.reset`` always rebuilds a vehicle at that start.

Observation
-----------
``float32``, shape ``(num_envs, 17)`` (``hover``) or ``(num_envs, 20)`` (``track``); names in
``OBSERVATION_NAMES`` and ``TRACK_OBSERVATION_NAMES``.

=====  ===============================  ========  ==============================================================
index  element                          unit      definition
=====  ===============================  ========  ==============================================================
0-2    ex, ey, ez                       m         position relative to the target, ``p - p_t(t)`` (NWU)
3-5    vx, vy, vz                       m/s       inertial velocity (NWU)
6-9    qw, qx, qy, qz                   --        attitude quaternion body -> NWU, sign chosen so that qw >= 0
10-12  p, q, r                          rad/s     body rates (FLU: roll, pitch, yaw rate)
13-16  w1/w_max ... w4/w_max            --        rotor speeds over ``omega_max`` (0 stopped, 1 the highest)
17-19  vtx, vty, vtz  (``track`` only)  m/s       target velocity ``v_t(t)`` (NWU)
=====  ===============================  ========  ==============================================================

Bounds: the quaternion in [-1, 1], the rotor speeds in [0, inf), the rest unbounded. Any non-finite value (a
diverged flight) is replaced by 0 so that a terminal observation never carries NaN into a learner.

``omega_max`` (rad/s, ``env.omega_max``, one per environment) is each airframe's rotor limit
(``Batch.rotor_limits``): for the x500 1000 rad/s (hover 769.5 rad/s); for an airframe without rotor limits
(``paper``) twice the hover speed. Pass ``omega_max=`` (rad/s) to set it instead.

Action
------
``float64`` (any float accepted), shape ``(num_envs, 4)``, each element in [-1, 1] (values outside are clipped; a
non-finite one raises ValueError). Under NEXT_STEP autoreset the action given to an environment that is being reset
is ignored.

==============  =====  =========================================================================================
action          index  meaning
==============  =====  =========================================================================================
``setpoint``    0-2    position setpoint ``p_t(t) + setpoint_range_m * a`` (m; default +-2 m per axis around the
                       target in the observation), flown by the built-in ``controller`` (``Batch.set_setpoints``)
``setpoint``    3      yaw setpoint ``pi * a`` (rad, -pi..pi)
``rotors``      0-3    rotor speed command ``(a + 1) / 2 * omega_max`` (rad/s, linear: -1 -> 0, 0 -> w_max/2,
                       1 -> w_max), flown directly instead of the controller (``Batch.set_rotor_speeds``): a learned
                       low-level controller. For the x500 a zero action is 500 rad/s, 42 % of the hover thrust.
==============  =====  =========================================================================================

A zero ``setpoint`` action therefore asks the controller to sit on the target (and, for ``track``, to chase it).

Reward, termination, truncation
-------------------------------
Per environment and step, from the true state at the end of the step::

    reward = alive_bonus - (position_weight * |p - p_t| + velocity_weight * |v - v_t| + rate_weight * |omega|)
             - crash_penalty * terminated

with ``|.|`` the Euclidean norm (m, m/s, rad/s), ``omega = (p, q, r)`` and defaults ``position_weight = 1`` (1/m),
``velocity_weight = 0.1`` (s/m), ``rate_weight = 0.01`` (s/rad), ``alive_bonus = 0``, ``crash_penalty = 100``: 0 for a
perfect hover, -1 per step per metre of error. A non-finite state earns ``-crash_penalty``. With the default
``alive_bonus = 0`` every step costs, so an agent far from the target may prefer to end the episode: for training
with termination consider ``alive_bonus`` > 0 or a larger ``crash_penalty``.

``terminated`` (the episode failed, ``crash_penalty`` applied) when any of:

- ``diverged``: the simulator gave up on the flight (tilt past 90 deg, non-finite, out of its bounds;
  ``Batch.diverged``) or the state is not finite;
- ``tilted``: tilt (angle between body z and NWU z) above ``max_tilt_rad`` (default 60 deg);
- ``crashed``: altitude ``z < min_altitude_m`` (default 0.05 m) while not climbing (``vz <= 0``);
- ``too_far``: ``|p - p_t| > max_distance_m`` (default 10 m).

``truncated`` once an episode has run ``episode_s`` (default 10 s, i.e. ``episode_s / control_period_s`` steps),
whether or not it also terminated on that step.

Autoreset is Gymnasium's NEXT_STEP (``metadata["autoreset_mode"]``): the ``step`` after one that returned
``terminated`` or ``truncated`` for an environment rebuilds that vehicle (``Batch.reset``, with a new seed drawn from
the environment's ``np_random``) and returns its first observation, reward 0, ``terminated = truncated = False``.
``reset(seed=s)`` reseeds ``np_random`` (from which every vehicle seed and target offset is drawn), so the same seed
gives the same episodes; ``reset(options={"reset_mask": mask})`` resets only the environments ``mask`` selects.

``infos`` holds, for every environment (so without ``_key`` masks): ``time_s`` (time since reset, s),
``distance_m`` (``|p - p_t|``, m; NaN for a non-finite state), ``target_m`` (``p_t``, ``(n, 3)``, m), and the
booleans ``diverged``, ``tilted``, ``crashed``, ``too_far`` (why an environment terminated).

Control period and episodes are in simulated time: a step is ``control_period_s`` (default 10 ms, 10 ticks of the 1
kHz simulation; a whole number of milliseconds), an episode ``episode_s``.

Example
-------
::

    import numpy as np
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    from supertwist.gym import HoverEnv, TrackEnv

    envs = RecordEpisodeStatistics(HoverEnv(64, action="rotors", world="realistic", seed=0))
    obs, infos = envs.reset(seed=0)               # obs: (64, 17) float32
    returns = []
    for _ in range(1000):                         # 10 s of simulated flight for each of the 64 vehicles
        actions = envs.action_space.sample()      # (64, 4) in [-1, 1]: your policy here
        obs, rewards, terminated, truncated, infos = envs.step(actions)
        if "episode" in infos:                    # episodes that ended on this step
            returns.extend(infos["episode"]["r"][infos["_episode"]])
    envs.close()
    print(f"{len(returns)} episodes, mean return {np.mean(returns):.1f}")

    # The built-in controller follows the circle when the agent outputs zero offsets:
    track = TrackEnv(8, action="setpoint")
    obs, _ = track.reset(seed=1)                  # obs: (8, 20); obs[:, 17:20] the target's velocity
    obs, rewards, terminated, truncated, infos = track.step(np.zeros((8, 4)))
"""

from __future__ import annotations

import math
from typing import Any, Dict, Optional, Sequence, Tuple, Union

import numpy as np

try:
    import gymnasium as gym
    from gymnasium import spaces
    from gymnasium.utils import seeding
    from gymnasium.vector.utils import batch_space
except ImportError as _error:  # pragma: no cover - exercised in a subprocess by the tests
    raise ImportError(
        "supertwist.gym needs Gymnasium (>= 1.0), which is not installed: pip install 'supertwist[gym]'"
    ) from _error

from . import Batch

__all__ = [
    "OBSERVATION_NAMES",
    "TRACK_OBSERVATION_NAMES",
    "TICK_S",
    "HoverEnv",
    "TrackEnv",
]

TICK_S = 0.001
"""One control tick of the simulation (s): ``Batch.step(k)`` advances ``k`` of them."""

OBSERVATION_NAMES: Tuple[str, ...] = (
    "ex_m",
    "ey_m",
    "ez_m",
    "vx_m_s",
    "vy_m_s",
    "vz_m_s",
    "qw",
    "qx",
    "qy",
    "qz",
    "p_rad_s",
    "q_rad_s",
    "r_rad_s",
    "w1_norm",
    "w2_norm",
    "w3_norm",
    "w4_norm",
)
"""The columns of a ``hover`` observation (see the module docstring)."""

TRACK_OBSERVATION_NAMES: Tuple[str, ...] = OBSERVATION_NAMES + ("target_vx_m_s", "target_vy_m_s", "target_vz_m_s")
"""The columns of a ``track`` observation: the ``hover`` ones and the target's velocity."""

_TASKS = ("hover", "track")
_ACTIONS = ("setpoint", "rotors")

# Gymnasium >= 1.1 names the autoreset modes; 1.0 only had next-step autoreset, under this value.
_AUTORESET_MODE: Any = (
    gym.vector.AutoresetMode.NEXT_STEP if hasattr(gym.vector, "AutoresetMode") else "NextStep"
)

_ArrayLike = Union[Sequence[float], np.ndarray]


def _points(value: _ArrayLike, n: int, name: str) -> np.ndarray:
    """One point (3,) or one per environment (n, 3), as an (n, 3) float64 array."""
    a = np.asarray(value, dtype=np.float64)
    if a.shape == (3,):
        a = np.broadcast_to(a, (n, 3))
    if a.shape != (n, 3) or not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite (x, y, z) in m or an ({n}, 3) array; got shape {a.shape}")
    return np.array(a)


class HoverEnv(gym.vector.VectorEnv):
    """``num_envs`` quadcopters as one Gymnasium vector environment (next-step autoreset); see the module docstring
    for the observation, action and reward.

    Arguments (keyword only after ``num_envs``; lengths in m, times in s, angles in rad):

    - ``task``: ``"hover"`` (hold ``target``) or ``"track"`` (follow a circle of ``track_radius_m`` around it at
      ``track_rate_rad_s``; the observation gains the target's velocity).
    - ``action``: ``"setpoint"`` (offsets from the target for the built-in ``controller``, +-``setpoint_range_m``,
      and a yaw) or ``"rotors"`` (rotor speeds, 0..``omega_max``).
    - ``world``, ``controller``, ``airframe``, ``airframe_params``: as ``supertwist.Batch`` (one value, or one per
      environment). ``controller`` still flies the vehicles under ``action="rotors"`` until the first step.
    - ``episode_s`` (10), ``control_period_s`` (0.01: a whole number of 1 ms ticks).
    - ``seed``: seeds ``np_random`` at construction (a later ``reset(seed=...)`` reseeds it).
    - ``target`` ((0, 0, 2) or ``(n, 3)``), ``target_range_m`` (0: a random offset per axis at each reset),
      ``start`` (where the vehicles are built; default on the target's path at t = 0).
    - ``omega_max``: the rotor-speed normalisation (rad/s); default the airframe's limit (x500: 1000).
    - termination: ``max_distance_m`` (10), ``max_tilt_rad`` (60 deg), ``min_altitude_m`` (0.05).
    - reward: ``position_weight`` (1), ``velocity_weight`` (0.1), ``rate_weight`` (0.01), ``alive_bonus`` (0),
      ``crash_penalty`` (100).

    Attributes beyond Gymnasium's: ``batch`` (the ``supertwist.Batch``; its ``states`` are the true states),
    ``task``, ``action``, ``omega_max`` (``(n,)`` rad/s), ``ticks_per_step``, ``max_episode_steps``,
    ``observation_names``.
    """

    metadata: Dict[str, Any] = {"autoreset_mode": _AUTORESET_MODE, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        *,
        task: str = "hover",
        action: str = "setpoint",
        world: Any = "ideal",
        controller: Any = "st-smc",
        airframe: Any = "x500",
        airframe_params: Optional[Dict[str, Any]] = None,
        episode_s: float = 10.0,
        control_period_s: float = 0.01,
        seed: Optional[int] = None,
        target: _ArrayLike = (0.0, 0.0, 2.0),
        target_range_m: float = 0.0,
        start: Optional[_ArrayLike] = None,
        track_radius_m: float = 1.0,
        track_rate_rad_s: float = 0.5,
        setpoint_range_m: float = 2.0,
        omega_max: Optional[Union[float, _ArrayLike]] = None,
        max_distance_m: float = 10.0,
        max_tilt_rad: float = math.radians(60.0),
        min_altitude_m: float = 0.05,
        position_weight: float = 1.0,
        velocity_weight: float = 0.1,
        rate_weight: float = 0.01,
        alive_bonus: float = 0.0,
        crash_penalty: float = 100.0,
    ) -> None:
        n = int(num_envs)
        if n < 1:
            raise ValueError(f"num_envs must be at least 1; got {num_envs}")
        if task not in _TASKS:
            raise ValueError(f"task must be one of {_TASKS}; got {task!r}")
        if action not in _ACTIONS:
            raise ValueError(f"action must be one of {_ACTIONS}; got {action!r}")
        ticks = int(round(control_period_s / TICK_S))
        if ticks < 1 or abs(ticks * TICK_S - control_period_s) > 1e-9:
            raise ValueError(f"control_period_s must be a whole number of 1 ms ticks; got {control_period_s}")
        steps = int(round(episode_s / control_period_s))
        if steps < 1:
            raise ValueError(f"episode_s must be at least one control period; got {episode_s}")
        if target_range_m < 0 or setpoint_range_m < 0 or track_radius_m < 0:
            raise ValueError("target_range_m, setpoint_range_m and track_radius_m must be >= 0")

        self.num_envs = n
        self.task = task
        self.action = action
        self.control_period_s = ticks * TICK_S
        self.ticks_per_step = ticks
        self.episode_s = episode_s
        self.max_episode_steps = steps
        self.track_radius_m = float(track_radius_m)
        self.track_rate_rad_s = float(track_rate_rad_s)
        self.target_range_m = float(target_range_m)
        self.setpoint_range_m = float(setpoint_range_m)
        self.max_distance_m = float(max_distance_m)
        self.max_tilt_rad = float(max_tilt_rad)
        self.min_altitude_m = float(min_altitude_m)
        self.position_weight = float(position_weight)
        self.velocity_weight = float(velocity_weight)
        self.rate_weight = float(rate_weight)
        self.alive_bonus = float(alive_bonus)
        self.crash_penalty = float(crash_penalty)
        self._cos_max_tilt = math.cos(self.max_tilt_rad)

        self._target = _points(target, n, "target")
        self._center = self._target.copy()
        if start is None:
            start_points = self._target.copy()
            if task == "track":
                start_points[:, 0] += self.track_radius_m
        else:
            start_points = _points(start, n, "start")

        if omega_max is not None:
            w = np.broadcast_to(np.asarray(omega_max, dtype=np.float64), (n,))
            if not (np.isfinite(w).all() and (w > 0).all()):
                raise ValueError(f"omega_max must be > 0 rad/s; got {omega_max}")

        self._np_random, self._np_random_seed = seeding.np_random(seed)
        self.batch = Batch(
            n,
            airframe,
            controller,
            world,
            self._draw_seeds(),
            position=start_points.tolist(),
            rotors="hover",
            airframe_params=airframe_params,
        )
        self._states = self.batch.states  # zero-copy view, updated in place by step and reset
        self.omega_max = self.batch.rotor_limits if omega_max is None else np.array(w)
        self._steps = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)

        self.observation_names = TRACK_OBSERVATION_NAMES if task == "track" else OBSERVATION_NAMES
        dim = len(self.observation_names)
        low = np.full(dim, -np.inf, dtype=np.float32)
        high = np.full(dim, np.inf, dtype=np.float32)
        low[6:10], high[6:10] = -1.0, 1.0
        low[13:17] = 0.0
        self.single_observation_space = spaces.Box(low, high, shape=(dim,), dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float64)
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)

    # --- Gymnasium API -------------------------------------------------------------------------------------------

    def reset(
        self,
        *,
        seed: Optional[int] = None,
        options: Optional[Dict[str, Any]] = None,
    ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Rebuilds every vehicle (or those ``options["reset_mask"]``, an ``(n,)`` bool array, selects) at its start
        with new seeds drawn from ``np_random``, which ``seed`` reseeds first. Returns ``(observations, infos)``."""
        super().reset(seed=seed)
        mask = np.ones(self.num_envs, dtype=bool)
        if options is not None and options.get("reset_mask") is not None:
            mask = np.asarray(options["reset_mask"])
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be an ({self.num_envs},) bool array")
        if mask.any():
            self._reset_envs(mask)
        self._autoreset[mask] = False
        pos_t, vel_t = self._reference()
        obs = self._observe(pos_t, vel_t)
        _, _, _, infos = self._evaluate(pos_t, vel_t)
        return obs, infos

    def step(
        self, actions: Any
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        """Flies ``actions`` (``(n, 4)`` in [-1, 1]) for one control period; returns ``(observations, rewards,
        terminations, truncations, infos)``. Environments that ended on the previous step are reset instead."""
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, 4):
            raise ValueError(f"actions must have shape ({self.num_envs}, 4); got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite")
        a = np.clip(a, -1.0, 1.0)

        if self.action == "setpoint":
            pos_t, _ = self._reference()
            setpoints = np.empty((self.num_envs, 4), dtype=np.float64)
            setpoints[:, :3] = pos_t + self.setpoint_range_m * a[:, :3]
            setpoints[:, 3] = math.pi * a[:, 3]
            self.batch.set_setpoints(setpoints)
        else:
            self.batch.set_rotor_speeds((a + 1.0) * 0.5 * self.omega_max[:, None])

        self.batch.step(self.ticks_per_step)
        self._steps += 1

        reset = self._autoreset.copy()
        if reset.any():
            self._reset_envs(reset)

        pos_t, vel_t = self._reference()
        obs = self._observe(pos_t, vel_t)
        rewards, terminated, truncated, infos = self._evaluate(pos_t, vel_t)
        rewards[reset] = 0.0
        terminated[reset] = False
        truncated[reset] = False
        self._autoreset = terminated | truncated
        return obs, rewards, terminated, truncated, infos

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release: the batch is freed with the environment."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(num_envs={self.num_envs}, task={self.task!r}, action={self.action!r})"

    # --- internals ----------------------------------------------------------------------------------------------

    def _draw_seeds(self) -> np.ndarray:
        return self.np_random.integers(0, 2**64, size=self.num_envs, dtype=np.uint64, endpoint=False)

    def _reset_envs(self, mask: np.ndarray) -> None:
        """Rebuilds the masked vehicles with fresh seeds and, with ``target_range_m``, fresh target offsets."""
        self.batch.reset(mask, self._draw_seeds())
        self._steps[mask] = 0
        if self.target_range_m > 0:
            r = self.target_range_m
            offsets = self.np_random.uniform(-r, r, size=(int(mask.sum()), 3))
            self._center[mask] = self._target[mask] + offsets

    def _reference(self) -> Tuple[np.ndarray, np.ndarray]:
        """The target's position and velocity now, ``(n, 3)`` each."""
        if self.task == "hover":
            return self._center, np.zeros((self.num_envs, 3))
        angle = self.track_rate_rad_s * self.control_period_s * self._steps
        c, s = np.cos(angle), np.sin(angle)
        r = self.track_radius_m
        pos = self._center.copy()
        pos[:, 0] += r * c
        pos[:, 1] += r * s
        vel = np.zeros((self.num_envs, 3))
        vel[:, 0] = -r * self.track_rate_rad_s * s
        vel[:, 1] = r * self.track_rate_rad_s * c
        return pos, vel

    def _observe(self, pos_t: np.ndarray, vel_t: np.ndarray) -> np.ndarray:
        s = self._states
        obs = np.empty((self.num_envs, len(self.observation_names)), dtype=np.float32)
        obs[:, 0:3] = s[:, 0:3] - pos_t
        obs[:, 3:6] = s[:, 3:6]
        obs[:, 6:10] = s[:, 6:10] * np.where(s[:, 6:7] < 0.0, -1.0, 1.0)
        obs[:, 10:13] = s[:, 10:13]
        obs[:, 13:17] = s[:, 13:17] / self.omega_max[:, None]
        if self.task == "track":
            obs[:, 17:20] = vel_t
        return np.nan_to_num(obs, copy=False, nan=0.0, posinf=0.0, neginf=0.0)

    def _evaluate(
        self, pos_t: np.ndarray, vel_t: np.ndarray
    ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, Dict[str, Any]]:
        s = self._states
        finite = np.isfinite(s).all(axis=1)
        with np.errstate(invalid="ignore"):
            distance = np.linalg.norm(s[:, 0:3] - pos_t, axis=1)
            speed_error = np.linalg.norm(s[:, 3:6] - vel_t, axis=1)
            rate = np.linalg.norm(s[:, 10:13], axis=1)
            cos_tilt = 1.0 - 2.0 * (s[:, 7] ** 2 + s[:, 8] ** 2)
            diverged = np.asarray(self.batch.diverged, dtype=bool) | ~finite
            tilted = finite & (cos_tilt < self._cos_max_tilt)
            crashed = finite & (s[:, 2] < self.min_altitude_m) & (s[:, 5] <= 0.0)
            too_far = finite & (distance > self.max_distance_m)
        terminated = diverged | tilted | crashed | too_far
        cost = self.position_weight * distance + self.velocity_weight * speed_error + self.rate_weight * rate
        rewards = np.where(finite, self.alive_bonus - cost, 0.0) - self.crash_penalty * terminated
        truncated = self._steps >= self.max_episode_steps
        infos = {
            "time_s": self._steps * self.control_period_s,
            "distance_m": np.where(finite, distance, np.nan),
            "target_m": pos_t.copy(),
            "diverged": diverged,
            "tilted": tilted,
            "crashed": crashed,
            "too_far": too_far,
        }
        return rewards.astype(np.float64), terminated, truncated, infos


class TrackEnv(HoverEnv):
    """``HoverEnv`` with ``task="track"``: follow a horizontal circle of ``track_radius_m`` (1 m) around ``target``
    at ``track_rate_rad_s`` (0.5 rad/s); the observation is 20 wide, its last three the target's velocity."""

    def __init__(self, num_envs: int, **kwargs: Any) -> None:
        kwargs.setdefault("task", "track")
        super().__init__(num_envs, **kwargs)
