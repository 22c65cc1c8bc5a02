"""`supertwist.Batch`: a vehicle of a batch is a lone `Sim` with its seed; the states are a read-only view updated
in place; per-vehicle airframes and worlds; setpoints, rotor commands and masked resets."""

import numpy as np
import pytest

import supertwist


def lone(seed, **kw):
    sim = supertwist.Sim(world="realistic", seed=seed, **kw)
    sim.step(700)
    return sim.state.to_array()


def test_each_vehicle_of_a_batch_flies_as_a_lone_sim_with_its_seed():
    b = supertwist.Batch(6, world="realistic", seeds=[5, 6, 7, 8, 9, 10])
    b.step(300)
    b.step(400)
    for i, seed in enumerate([5, 6, 7, 8, 9, 10]):
        assert np.array_equal(b.states[i], lone(seed)), i
    # Different seeds, different noise: no two vehicles alike.
    assert len({tuple(r) for r in b.states.tolist()}) == 6


def test_states_are_a_read_only_view_of_the_batchs_memory_updated_in_place():
    b = supertwist.Batch(4)
    view = b.states
    assert view.shape == (4, 17) and view.dtype == np.float64
    assert not view.flags.writeable and not view.flags.owndata
    with pytest.raises(ValueError):
        view[0, 0] = 1.0
    before = view.copy()
    b.set_setpoints(np.array([[1.0, 0.0, 2.0, 0.0]] * 4))
    b.step(500)
    assert np.shares_memory(view, b.states)
    assert not np.array_equal(before, view), "the view sees the step without being fetched again"
    assert np.all(b.times == 0.5)


def test_per_vehicle_airframes_controllers_and_worlds():
    heavy = np.array([2.064, 2.3, 2.6])
    b = supertwist.Batch(
        3,
        controller=["st-smc", "pid", "ast-smc"],
        world=["ideal", {"base": "ideal", "model": {"mass": 1.1}}, "realistic"],
        airframe_params={"mass_kg": heavy},
    )
    b.step(1000)
    for i, kind in enumerate(["st-smc", "pid", "ast-smc"]):
        w = ["ideal", {"base": "ideal", "model": {"mass": 1.1}}, "realistic"][i]
        sim = supertwist.Sim(controller=kind, world=w, seed=i, airframe_params={"mass_kg": float(heavy[i])})
        sim.step(1000)
        assert np.array_equal(b.states[i], sim.state.to_array()), kind
    assert not b.diverged.any()


def test_rotor_commands_masked_reset_and_new_seeds():
    b = supertwist.Batch(4, world="realistic", seeds=[1, 2, 3, 4])
    start = b.states.copy()
    b.set_rotor_speeds(np.zeros((4, 4)))
    b.step(800)
    assert np.all(b.states[:, 2] < 1.0), "with the rotors stopped every vehicle falls"
    b.reset(np.array([True, False, True, False]))
    assert np.array_equal(b.states[[0, 2]], start[[0, 2]])
    assert b.times.tolist() == [0.0, 0.8, 0.0, 0.8]
    b.reset(np.array([False, True, False, False]), seeds=np.array([0, 42, 0, 0], dtype=np.uint64))
    b.step(700)
    assert np.array_equal(b.states[1], lone(42))
    assert np.array_equal(b.states[0], lone(1))


def test_a_diverged_vehicle_stops_alone():
    b = supertwist.Batch(3)
    speeds = np.full((3, 4), 770.0)
    b.set_setpoints(np.array([[0.0, 0.0, 2.0, 0.0]] * 3))
    b.set_rotor_speeds(speeds)
    speeds[1] = [0.0, 900.0, 900.0, 900.0]
    b.set_rotor_speeds(speeds)
    b.step(5000)
    assert b.diverged.tolist() == [False, True, False]
    assert b.times[1] < b.times[0] == 5.0


def test_batch_arguments_are_checked():
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Batch(3, controller=["pid", "pid"])
    assert e.value.key == "controller" and "3" in e.value.expected
    with pytest.raises(supertwist.ConfigError):
        supertwist.Batch(0)
    b = supertwist.Batch(2)
    with pytest.raises(ValueError, match=r"\(2, 4\)"):
        b.set_setpoints(np.zeros((3, 4)))
    with pytest.raises(ValueError):
        b.set_rotor_speeds(np.full((2, 4), np.nan))
    with pytest.raises(ValueError):
        b.reset(np.array([True]))


def test_batch_takes_array_likes_of_any_dtype_and_per_vehicle_vectors():
    b = supertwist.Batch(3, airframe_params={"inertia_kg_m2": np.array([0.02, 0.02, 0.04])})
    b.set_setpoints(np.zeros((3, 4), dtype=np.float32) + [0, 0, 2, 0])
    b.set_rotor_speeds([[770.0] * 4] * 3)
    b.step(10)
    b.reset([True, False, True], seeds=np.arange(3))
    per = supertwist.Batch(2, airframe_params={"inertia_kg_m2": np.array([[0.02, 0.02, 0.04], [0.03, 0.03, 0.05]])})
    per.step(10)
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Batch(10**11)
    assert e.value.key == "n"


def test_rotor_limits_are_each_airframes_own():
    b = supertwist.Batch(2, airframe=["x500", "paper"])
    hover_paper = supertwist.Batch(1, airframe="paper").states[0, 13]
    assert b.rotor_limits.tolist() == [1000.0, 2.0 * hover_paper]
