"""OFFBOARD setpoint streams over UDP, as pymavlink, MAVSDK's offboard plugin and MAVROS send them: a figure-eight
streamed 10 times per simulated second as position, position + velocity and position + velocity + acceleration is
followed without the lag of a reference that brakes against the stream, and a single far setpoint is still shaped.
The flight is scripts/offboard_stream.py's, against the daemon at FLIGHT_SPEED."""

import pytest
from conftest import SPEED

import offboard_stream

# The targets are 0.15 m (position + velocity) and 0.10 m (all three); position alone must do no worse than
# PX4's proportional position loop, whose lag at 1 m/s is v / MPC_XY_P = 1 / 0.95 ≈ 1.05 m. Measured: about 0.01 m
# (position + velocity), 0.005 m (all three) and 0.1 m (position only) at --speed 2 and 20
# (scripts/offboard_stream.py --bench; README).
BOUNDS_M = {"posvel": 0.15, "posvelacc": 0.10, "pos": 0.5}

# The flights are 150 s of simulated time each; on a quiet machine the errors above are the same at --speed 2 and 20
# (the flight turns off the streams it does not read, so Python keeps up). They fly at the suite's speed: at 10,
# with the suite's other worker and its daemon on the same two cores, the sender once fell behind (setpoint gaps of
# 0.17 simulated s, 17 ms of wall time, and the data link declared lost and regained every few seconds) and the
# position-only stream flew 0.54 m from the path; a gap of as much simulated time takes 2.5 times as long a stall
# at 4.
FLIGHT_SPEED = SPEED


@pytest.mark.parametrize("controller", ["st-smc", "pid"])
def test_figure_eight_streams_are_tracked_and_a_far_setpoint_is_shaped(start_sitl, controller):
    d = start_sitl(extra_args=("--controller", controller), speed=FLIGHT_SPEED)
    m = d.mavlink()
    logs = []
    result = offboard_stream.fly(m, laps=2, step_m=10.0, log=logs.append)
    for kind, bound in BOUNDS_M.items():
        rms = result["kinds"][kind]["rms_m"]
        assert result["kinds"][kind]["samples"] > 100, f"{kind}: too few position samples\n" + "\n".join(logs)
        assert rms is not None and rms < bound, f"{kind}: {rms} m RMS from the path (bound {bound} m)\n" + "\n".join(logs)
    step = result["step"]
    assert step["arrived"], "\n".join(logs)
    assert step["max_reference_speed_m_s"] <= step["mpc_xy_vel_max"] * 1.001
    assert step["max_reference_acc_m_s2"] <= step["mpc_acc_hor"] * 1.001
    # Shaped, not passed through: a 10 m jump takes the reference seconds, and it never moves faster than the
    # acceleration limit allows over that distance (√(a·d) for a triangle profile).
    assert step["time_s"] > 4.0
    assert step["max_reference_speed_m_s"] <= (step["mpc_acc_hor"] * 10.0) ** 0.5 * 1.01
    assert result["speed_factor"] > 2.0, f"flown at {result['speed_factor']}x, not faster than real time"
