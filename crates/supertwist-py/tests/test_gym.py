"""Tests of supertwist.gym, the Gymnasium vector environments on supertwist.Batch.

Run: ``.venv-test/bin/python -m pytest -q crates/supertwist-py/tests/test_gym.py`` (skipped without gymnasium).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import supertwist  # noqa: E402

from supertwist.gym import (  # noqa: E402
    OBSERVATION_NAMES,
    TRACK_OBSERVATION_NAMES,
    HoverEnv,
    TrackEnv,
)

from gymnasium.utils.env_checker import data_equivalence  # noqa: E402
from gymnasium.utils.passive_env_checker import check_obs  # noqa: E402


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=dict(os.environ)
    )


def _roll(env, actions, steps):
    """Steps ``steps`` times with the same actions; returns the stacked observations, rewards, terminations,
    truncations and the last infos."""
    obs, rew, term, trunc = [], [], [], []
    infos = {}
    for _ in range(steps):
        o, r, te, tr, infos = env.step(actions)
        obs.append(o)
        rew.append(r)
        term.append(te)
        trunc.append(tr)
    return np.array(obs), np.array(rew), np.array(term), np.array(trunc), infos


# --- optional dependency ----------------------------------------------------------------------------------------


def test_import_supertwist_does_not_import_gymnasium():
    r = _run("import sys, supertwist\nassert 'gymnasium' not in sys.modules, 'gymnasium imported'\n")
    assert r.returncode == 0, r.stderr


def test_import_without_gymnasium_says_how_to_install():
    code = (
        "import sys\n"
        "sys.modules['gymnasium'] = None  # as if not installed\n"
        "try:\n"
        "    import supertwist.gym\n"
        "except ImportError as e:\n"
        "    print(e)\n"
        "else:\n"
        "    raise SystemExit('imported')\n"
    )
    r = _run(code)
    assert r.returncode == 0, r.stderr
    assert "pip install 'supertwist[gym]'" in r.stdout


# --- spaces and API ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("task", ["hover", "track"])
@pytest.mark.parametrize("action", ["setpoint", "rotors"])
def test_spaces(task, action):
    n = 3
    env = HoverEnv(n, task=task, action=action, seed=0)
    dim = 20 if task == "track" else 17
    assert isinstance(env, gym.vector.VectorEnv)
    assert env.num_envs == n
    assert env.single_observation_space.shape == (dim,)
    assert env.single_observation_space.dtype == np.float32
    assert env.observation_space.shape == (n, dim)
    assert env.observation_space.dtype == np.float32
    assert env.single_action_space.shape == (4,)
    assert env.action_space.shape == (n, 4)
    assert np.all(env.single_action_space.low == -1.0) and np.all(env.single_action_space.high == 1.0)
    assert env.observation_space == gym.vector.utils.batch_space(env.single_observation_space, n)
    assert env.action_space == gym.vector.utils.batch_space(env.single_action_space, n)
    assert env.observation_names == (TRACK_OBSERVATION_NAMES if task == "track" else OBSERVATION_NAMES)
    assert len(env.observation_names) == dim
    if hasattr(gym.vector, "AutoresetMode"):
        assert env.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP

    obs, infos = env.reset(seed=1)
    assert isinstance(obs, np.ndarray) and obs.shape == (n, dim) and obs.dtype == np.float32
    assert obs in env.observation_space
    assert isinstance(infos, dict)
    obs, rewards, terminated, truncated, infos = env.step(env.action_space.sample())
    assert obs.shape == (n, dim) and obs.dtype == np.float32 and obs in env.observation_space
    assert rewards.shape == (n,) and rewards.dtype == np.float64
    assert terminated.shape == (n,) and terminated.dtype == np.bool_
    assert truncated.shape == (n,) and truncated.dtype == np.bool_
    for key in ("time_s", "distance_m", "diverged", "tilted", "crashed", "too_far"):
        assert infos[key].shape == (n,), key
    assert infos["target_m"].shape == (n, 3)
    env.close()
    assert env.closed


def test_passive_checker_and_returned_data_not_reused():
    """Gymnasium has no ``check_env`` for vector envs: run its passive checks on the batched data instead."""
    import warnings

    env = HoverEnv(4, world="realistic", seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the passive checker warns rather than raises
        obs0, _ = env.reset(seed=0)
        check_obs(obs0, env.observation_space, "reset")
        obs1, *_ = env.step(env.action_space.sample())
        check_obs(obs1, env.observation_space, "step")
    kept = obs1.copy()
    obs2, *_ = env.step(env.action_space.sample())
    assert not np.shares_memory(obs1, obs2)
    assert not np.shares_memory(obs2, env.batch.states)
    assert np.array_equal(obs1, kept), "a later step changed an earlier observation"


def test_first_observation_and_omega_max():
    env = HoverEnv(2, seed=0)
    np.testing.assert_allclose(env.omega_max, 1000.0, rtol=1e-4)  # the x500's limit
    obs, infos = env.reset(seed=0)
    np.testing.assert_allclose(obs[:, 0:6], 0.0, atol=1e-9)  # on the target, at rest
    np.testing.assert_allclose(obs[:, 6:10], [[1, 0, 0, 0]] * 2, atol=1e-9)  # level
    np.testing.assert_allclose(obs[:, 13:17], 769.5066 / 1000.0, rtol=1e-5)  # hover rotor speed over w_max
    np.testing.assert_allclose(infos["time_s"], 0.0)
    assert HoverEnv(2, omega_max=1100.0).omega_max.tolist() == [1100.0, 1100.0]


def test_works_under_gymnasium_vector_wrappers():
    from gymnasium.wrappers.vector import ClipAction, RecordEpisodeStatistics

    env = RecordEpisodeStatistics(ClipAction(HoverEnv(2, episode_s=0.05, seed=0)))
    env.reset(seed=0)
    done_infos = None
    for _ in range(5):
        *_, infos = env.step(np.zeros((2, 4)))
        if "episode" in infos:
            done_infos = infos
    assert done_infos is not None
    assert done_infos["_episode"].all()
    assert done_infos["episode"]["l"].tolist() == [5, 5]
    np.testing.assert_allclose(done_infos["episode"]["r"], 0.0, atol=1e-9)


# --- determinism ------------------------------------------------------------------------------------------------


def test_reset_is_deterministic_with_a_seed():
    kwargs = dict(world="realistic", target_range_m=0.5)
    a, b = HoverEnv(3, seed=11, **kwargs), HoverEnv(3, seed=99, **kwargs)
    obs_a, _ = a.reset(seed=7)
    obs_b, _ = b.reset(seed=7)
    assert data_equivalence(obs_a, obs_b, exact=True)
    actions = np.full((3, 4), 0.1)
    roll_a = _roll(a, actions, 30)
    roll_b = _roll(b, actions, 30)
    for x, y in zip(roll_a[:4], roll_b[:4]):
        assert data_equivalence(x, y, exact=True)

    again, _ = a.reset(seed=7)  # the same env reset with the same seed again
    assert data_equivalence(again, obs_a, exact=True)
    other, _ = a.reset(seed=8)
    assert not np.array_equal(other, obs_a)  # another seed: other target offsets
    obs_c, _ = HoverEnv(3, seed=5, **kwargs).reset()  # the constructor's seed seeds the first reset
    obs_d, _ = HoverEnv(3, seed=5, **kwargs).reset()
    assert data_equivalence(obs_c, obs_d, exact=True)


# --- behaviour --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("world", ["ideal", "realistic"])
def test_setpoint_zero_action_holds_the_target(world):
    env = HoverEnv(4, action="setpoint", world=world, seed=0)
    env.reset(seed=0)
    obs, rewards, terminated, truncated, infos = _roll(env, np.zeros((4, 4)), 200)  # 2 s
    assert not terminated.any() and not truncated.any()
    tol = 1e-6 if world == "ideal" else 0.25  # m
    assert np.abs(obs[:, :, 0:3]).max() < tol
    assert np.linalg.norm(obs[:, :, 0:3], axis=2).max() < tol
    assert rewards.max() <= 1e-12
    assert rewards.min() > -(1e-6 if world == "ideal" else 0.3)
    np.testing.assert_allclose(infos["time_s"], 2.0)


def test_setpoint_action_moves_the_vehicle():
    env = HoverEnv(1, seed=0)
    env.reset(seed=0)
    actions = np.array([[0.5, 0.0, 0.0, 0.0]])  # a setpoint 1 m north of the target
    obs, rewards, terminated, _, infos = _roll(env, actions, 300)
    assert not terminated.any()
    assert obs[-1, 0, 0] == pytest.approx(1.0, abs=0.1)  # 1 m north of the target
    assert rewards[-1, 0] == pytest.approx(-1.0, abs=0.1)


@pytest.mark.parametrize("level", [-1.0, 0.0])
def test_rotors_low_action_falls_and_terminates(level):
    """-1 stops the rotors; 0 is w_max / 2, 42 % of the x500's hover thrust: both fall and crash."""
    env = HoverEnv(3, action="rotors", seed=0)
    env.reset(seed=0)
    actions = np.full((3, 4), level)
    for i in range(150):  # at most 1.5 s
        obs, rewards, terminated, truncated, infos = env.step(actions)
        assert obs[:, 5].max() <= 1e-9  # never climbs
        if terminated.any():
            break
    assert terminated.all(), f"no termination after {i + 1} steps"
    assert infos["crashed"].all()
    assert not truncated.any()
    assert rewards.max() < -env.crash_penalty + 1e-9
    np.testing.assert_allclose(obs[:, 13:17], (level + 1.0) / 2.0, atol=0.05)  # rotors at the command


def test_autoreset_on_the_next_step_after_termination():
    env = HoverEnv(2, action="rotors", seed=0)
    first, _ = env.reset(seed=0)
    # Env 0 stops its rotors, env 1 holds near hover (0.5389 maps to ~769.5 rad/s).
    hover = 2.0 * 769.5066 / 1000.0 - 1.0
    actions = np.array([[-1.0] * 4, [hover] * 4])
    for _ in range(150):
        _, _, terminated, truncated, infos = env.step(actions)
        if terminated[0]:
            break
    assert terminated[0] and not terminated[1] and not truncated.any()
    time_before = infos["time_s"].copy()

    obs, rewards, terminated, truncated, infos = env.step(actions)  # env 0's action is ignored: it resets
    np.testing.assert_allclose(obs[0], first[0], atol=1e-12)  # its reset observation
    assert rewards[0] == 0.0 and not terminated[0] and not truncated[0]
    assert infos["time_s"][0] == 0.0 and env.batch.times[0] == 0.0
    assert infos["time_s"][1] == pytest.approx(time_before[1] + 0.01)  # env 1 flew on

    obs, rewards, *_ = env.step(actions)  # and env 0's next episode starts
    assert obs[0, 5] < 0.0 and rewards[0] < 0.0
    assert env._steps[0] == 1


def test_truncation_at_episode_end_then_reset():
    env = HoverEnv(2, episode_s=0.1, seed=0)  # 10 steps
    first, _ = env.reset(seed=0)
    _, _, terminated, truncated, infos = _roll(env, np.zeros((2, 4)), 10)
    assert not terminated.any()
    assert not truncated[:-1].any() and truncated[-1].all()
    np.testing.assert_allclose(infos["time_s"], 0.1)
    obs, rewards, terminated, truncated, infos = env.step(np.zeros((2, 4)))
    assert not truncated.any() and (rewards == 0.0).all()
    np.testing.assert_allclose(infos["time_s"], 0.0)
    np.testing.assert_allclose(obs, first, atol=1e-12)


def test_partial_reset_with_a_mask():
    env = HoverEnv(3, action="rotors", seed=0)
    first, _ = env.reset(seed=0)
    env.step(np.full((3, 4), -1.0))
    mask = np.array([False, True, False])
    obs, _ = env.reset(options={"reset_mask": mask})
    np.testing.assert_allclose(obs[1], first[1], atol=1e-12)
    assert obs[0, 5] < 0.0 and obs[2, 5] < 0.0  # the others still falling
    assert env.batch.times.tolist() == pytest.approx([0.01, 0.0, 0.01])


def test_track_target_moves_on_the_circle():
    env = TrackEnv(2, seed=0)
    assert env.task == "track"
    obs, infos = env.reset(seed=0)
    np.testing.assert_allclose(infos["target_m"], [[1.0, 0.0, 2.0]] * 2)  # R = 1 m north of (0, 0, 2)
    np.testing.assert_allclose(obs[:, 0:3], 0.0, atol=1e-12)  # starts on the circle
    np.testing.assert_allclose(obs[:, 17:20], [[0.0, 0.5, 0.0]] * 2, atol=1e-7)  # R w, towards west (+y)
    obs, rewards, terminated, truncated, infos = _roll(env, np.zeros((2, 4)), 300)  # 3 s
    t = 3.0
    angle = 0.5 * t
    np.testing.assert_allclose(infos["target_m"][0], [math.cos(angle), math.sin(angle), 2.0], atol=1e-9)
    np.testing.assert_allclose(
        obs[-1, 0, 17:20], [-0.5 * math.sin(angle), 0.5 * math.cos(angle), 0.0], atol=1e-6
    )
    assert not terminated.any() and not truncated.any()
    assert np.linalg.norm(obs[-1, :, 0:3], axis=1).max() < 1.0  # the controller follows, with some lag
    assert rewards[-1].min() > -1.0


def test_termination_when_too_far():
    env = HoverEnv(1, seed=0, max_distance_m=0.5)
    env.reset(seed=0)
    for _ in range(300):
        _, rewards, terminated, _, infos = env.step(np.array([[1.0, 0.0, 0.0, 0.0]]))  # 2 m away
        if terminated[0]:
            break
    assert terminated[0] and infos["too_far"][0] and not infos["crashed"][0]
    assert infos["distance_m"][0] > 0.5


# --- validation -------------------------------------------------------------------------------------------------


def test_bad_arguments_and_actions():
    with pytest.raises(ValueError):
        HoverEnv(2, task="orbit")
    with pytest.raises(ValueError):
        HoverEnv(2, action="thrust")
    with pytest.raises(ValueError):
        HoverEnv(2, control_period_s=0.0015)
    with pytest.raises(ValueError):
        HoverEnv(0)
    env = HoverEnv(2, seed=0)
    env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(np.zeros((3, 4)))
    with pytest.raises(ValueError):
        env.step(np.full((2, 4), np.nan))
    with pytest.raises(ValueError):
        env.reset(options={"reset_mask": np.array([1, 0])})


def test_actions_are_clipped():
    a, b = HoverEnv(1, action="rotors", seed=0), HoverEnv(1, action="rotors", seed=0)
    a.reset(seed=0)
    b.reset(seed=0)
    roll_a = _roll(a, np.full((1, 4), 5.0), 5)
    roll_b = _roll(b, np.full((1, 4), 1.0), 5)
    assert np.array_equal(roll_a[0], roll_b[0])


def test_control_period_sets_ticks_per_step():
    env = HoverEnv(1, control_period_s=0.02, episode_s=1.0, seed=0)
    assert env.ticks_per_step == 20 and env.max_episode_steps == 50
    env.reset(seed=0)
    env.step(np.zeros((1, 4)))
    assert env.batch.times[0] == pytest.approx(0.02)
