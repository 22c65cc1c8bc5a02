"""`supertwist.Sim` and `supertwist.fly`: the flight the binary flies, bit for bit; the state's frames; setpoints,
rotor commands, a controller written in Python; errors that name the key."""

import json
import math
import subprocess

import numpy as np
import pandas as pd
import pytest

import supertwist


def test_a_scenario_flown_from_python_is_the_binarys_flight_bit_for_bit(repo, supertwist_bin, tmp_path):
    # The realistic world (sensors, estimator, gyro filter, battery, turbulence-free) and the adaptive law, seeded:
    # every part of the tick that draws a random number or keeps state is in it.
    out = tmp_path / "fly"
    subprocess.run(
        [str(supertwist_bin), "fly", str(repo / "mission/helix.toml"), "--controller", "ast-smc",
         "--world", "realistic", "--seed", "3", "--out", str(out), "--no-figures"],
        check=True, capture_output=True,
    )
    flight, metrics = supertwist.fly(repo / "mission/helix.toml", "ast-smc", world="realistic", seed=3)
    csv = pd.read_csv(out / "flight.csv")
    assert list(flight.columns) == list(csv.columns) == supertwist.FLIGHT_COLUMNS
    assert flight.shape == csv.shape == (60_000, 63)
    # flight.csv holds single precision; the DataFrame double, which rounds to exactly the file's values.
    assert np.array_equal(flight.to_numpy().astype(np.float32), csv.to_numpy().astype(np.float32), equal_nan=True)
    written = json.loads((out / "metrics.json").read_text())
    for key, value in written.items():
        if key in ("wall_time_s", "steps_per_second"):
            continue
        assert metrics[key] == value, key


def test_sim_built_from_a_scenario_and_reset_flies_the_same_again(repo):
    sim = supertwist.Sim(scenario=repo / "mission/hover.toml", controller="pid", world="realistic", seed=1)
    first = sim.fly(duration=2.0)
    sim.reset()
    assert sim.ticks == 0
    again = sim.fly(duration=2.0)
    assert first.equals(again)
    assert sim.metrics["controller"] == "pid" and sim.metrics["scenario"] == "hover"


def test_state_frames_units_and_the_quaternion_of_the_euler_angles():
    sim = supertwist.Sim(world="realistic", seed=4)
    sim.set_reference(position=[1.0, -0.5, 3.0], yaw=0.7)
    assert sim.step(3000) == 3000
    s = sim.state
    assert sim.time == pytest.approx(3.0)
    assert np.linalg.norm(s.position - [1.0, -0.5, 3.0]) < 0.2
    w, x, y, z = s.attitude
    assert w * w + x * x + y * y + z * z == pytest.approx(1.0)
    roll, pitch, yaw = s.euler
    # Z-Y-X: q = q_z(yaw) q_y(pitch) q_x(roll), body to inertial.
    assert math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)) == pytest.approx(yaw, abs=1e-9)
    assert math.asin(2 * (w * y - z * x)) == pytest.approx(pitch, abs=1e-9)
    assert yaw == pytest.approx(0.7, abs=0.05)
    assert np.array_equal(s.to_array(), np.concatenate([s.position, s.velocity, s.attitude, s.rates, s.rotor_speeds]))
    assert len(supertwist.STATE_COLUMNS) == 17
    assert sim.reference.position.tolist() == [1.0, -0.5, 3.0]
    out = sim.output
    assert set(out) == {"u", "sliding", "gains", "attitude_target"} and out["u"][0] > 15.0


def test_rotor_speeds_commanded_from_python_fly_instead_of_the_controller():
    sim = supertwist.Sim(controller="st-smc")
    hover = sim.state.rotor_speeds[0]
    # Every rotor a little above hover: the vehicle climbs straight up.
    sim.set_rotor_speeds(np.full(4, hover * 1.05))
    sim.step(1000)
    s = sim.state
    assert s.position[2] > 2.3 and abs(s.position[0]) < 1e-6 and abs(s.euler[0]) < 1e-9
    sim.set_rotor_speeds(None)
    sim.step(3000)
    assert abs(sim.state.position[2] - 2.0) < 0.3, "the controller takes over again and comes back"


class PythonPd:
    """A hover law written in Python: attitude and altitude PD through eq. (5)'s inverse, for the x500."""

    def __init__(self, sim):
        self.hover = sim.state.rotor_speeds[0]
        self.calls = 0

    def update(self, state, reference, dt):
        self.calls += 1
        ez = reference.position[2] - state.position[2]
        thrust = 1.0 + 0.4 * ez - 0.3 * state.velocity[2]
        roll, pitch, _ = state.euler
        p, q, r = state.rates
        droll = -0.02 * roll - 0.004 * p
        dpitch = -0.02 * pitch - 0.004 * q
        base = self.hover * math.sqrt(max(thrust, 0.0))
        # x500 numbering: rotors 2 and 4 act on roll (U_φ ∝ ω4² − ω2²), 1 and 3 on pitch (U_θ ∝ ω3² − ω1²).
        return [base * (1 - dpitch), base * (1 - droll), base * (1 + dpitch), base * (1 + droll)]


def test_a_controller_written_in_python_flies_the_same_world():
    ref = supertwist.Sim()
    law = PythonPd(ref)
    sim = supertwist.Sim(controller=law)
    assert sim.controller == "python"
    sim.set_reference(position=[0.0, 0.0, 2.5])
    assert sim.step(2000) == 2000
    assert law.calls == 2000
    assert abs(sim.state.position[2] - 2.5) < 0.15
    assert sim.diverged is None


def test_a_python_controller_that_returns_garbage_raises_and_leaves_the_vehicle_as_it_was():
    class Bad:
        def update(self, state, reference, dt):
            return [float("nan")] * 4

    sim = supertwist.Sim(controller=Bad())
    with pytest.raises(ValueError, match="finite"):
        sim.step(1)
    assert sim.ticks == 0

    class Raises:
        def update(self, state, reference, dt):
            raise RuntimeError("from the law")

    with pytest.raises(RuntimeError, match="from the law"):
        supertwist.Sim(controller=Raises()).step(5)


def test_a_divergence_stops_the_flight_and_is_named():
    sim = supertwist.Sim(world="ideal")
    sim.set_rotor_speeds([0.0, 900.0, 900.0, 900.0])  # rotor 1 out: it pitches over
    done = sim.step(20_000)
    assert done < 20_000 and sim.diverged in ("tilt", "out_of_bounds", "non_finite")
    assert sim.step(10) == 0


def test_bad_arguments_raise_config_errors_naming_the_key():
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sim(controller="lqr")
    assert e.value.key == "controller" and "st-smc" in e.value.expected and "lqr" in e.value.expected
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sim(airframe="cessna")
    assert e.value.key == "airframe"
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sim(airframe_params={"mass_kg": -1.0})
    assert "mass_kg" in e.value.key
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sim(world={"base": "realistic", "wind": {"speeed_m_s": 3.0}})
    assert "speeed_m_s" in str(e.value)
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sim(world="/nonexistent/world.toml")
    assert e.value.file == "/nonexistent/world.toml"
    # ConfigError is a ValueError, so code that catches bad values catches it.
    assert issubclass(supertwist.ConfigError, ValueError)
    with pytest.raises(ValueError):
        supertwist.Sim().set_rotor_speeds([1.0, 2.0])
    with pytest.raises(ValueError):
        supertwist.Sim().set_rotor_speeds([-1.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        supertwist.Sim().set_reference(position=[0.0, float("inf"), 1.0])
    with pytest.raises(ValueError, match="scenario"):
        supertwist.Sim().fly()
    with pytest.raises(OverflowError):
        supertwist.Sim().step(-1)


def test_a_scenario_file_error_names_the_file_and_the_key(tmp_path, repo):
    bad = tmp_path / "bad.toml"
    bad.write_text((repo / "mission/hover.toml").read_text().replace("duration_s = 30.0", "duration_s = -3.0")
                   .replace('"../sitl/x500.toml"', f'"{repo / "sitl/x500.toml"}"'))
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sim(scenario=bad)
    assert e.value.file == str(bad) and e.value.key == "duration_s"


def test_a_world_given_as_a_dict_is_the_world_of_that_table():
    calm = supertwist.Sim(world="ideal")
    windy = supertwist.Sim(world={"base": "ideal", "wind": {"speed_m_s": 6.0, "from_deg": 0.0}})
    calm.step(2000)
    windy.step(2000)
    # Wind from the north pushes south (−x in NWU) before the loops catch up.
    assert windy.state.position[0] < calm.state.position[0] - 1e-3


def test_a_python_law_may_read_its_own_sim_while_it_flies(repo):
    hover = supertwist.Sim().state.rotor_speeds[0]

    class Peek:
        sim = None
        seen = []

        def update(self, state, reference, dt):
            self.seen.append(round(self.sim.time, 6))
            return [hover] * 4

    law = Peek()
    sim = supertwist.Sim(scenario=repo / "mission/hover.toml", controller=law)
    law.sim = sim
    assert sim.step(3) == 3
    flight = sim.fly(duration=0.01)
    assert law.seen == [round(0.001 * k, 6) for k in range(13)]
    assert len(flight) == 10 and sim.metrics["controller"] == "python"


def test_arguments_as_numpy_values_paths_and_their_refusals(repo):
    import pathlib

    sim = supertwist.Sim(airframe=pathlib.Path(repo / "sitl/x500.toml"), airframe_params={"mass_kg": np.float32(2.2)})
    assert sim.step(10) == 10
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sim(airframe_params={"mass_kg": float("nan")})
    assert "finite" in str(e.value)
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sim(world="realstic")
    assert e.value.key == "world" and "realistic" in e.value.expected
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sim(scenario=repo / "mission/hover.toml", position=[0, 0, 1])
    assert e.value.key == "scenario"
    with pytest.raises(supertwist.ConfigError) as e:
        supertwist.Sim(scenario=repo / "mission/hover.toml").fly(duration=1e9)
    assert e.value.key == "duration"
