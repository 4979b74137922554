"""The flight's compiled blend into the landing pose (:func:`jumpcli.control.kernels.flight_landing_pose`, the
flight's tick) against :func:`jumpcli.control.flight.flight_pose`'s numpy and float path, on random flight states
of every bundled robot: the same joint targets to rounding."""

from __future__ import annotations

import numpy as np
import pytest

from jumpcli.control.flight import _CompiledLandingPose, flight_pose
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan import so3
from jumpcli.plan.terrain import Terrain
from jumpcli.robots.description import bundled_robots, resolve_robot
from jumpcli.sim.measure import robot_params
from jumpcli.sim.simulation import MeasuredState, Simulation


@pytest.mark.parametrize("name", sorted(bundled_robots()))
def test_the_compiled_landing_pose_is_the_numpy_one(name: str) -> None:
    desc = resolve_robot(name)
    robot, sim = robot_params(desc), Simulation(robot=desc)
    stand = sim.reset_to_stand()
    tuning = TrackTuning().resolved(robot)
    height = robot.com_height_stand_m
    q_neutral = np.array(sim.stand_joint_pos_rad, dtype=float)
    compiled = _CompiledLandingPose.make(sim, q_neutral, robot, tuning, height)
    assert compiled is not None
    rng = np.random.default_rng(21)
    blended = 0
    for _ in range(200):
        # In the air: the COM up to 0.4 m above its landing height, moving and turning, the legs anywhere near stand.
        R = so3.exp(rng.normal(size=3) * rng.choice([0.05, 0.5, 2.0]))
        com = np.array([0.0, 0.0, height]) + rng.uniform([-0.2, -0.2, 0.0], [0.2, 0.2, 0.4])
        q = stand.joint_pos_rad + 0.3 * rng.normal(size=12)
        centres = sim.leg_forward_kinematics_body(q) @ R.T + com
        ms = MeasuredState(time_s=0.0, com_pos_world_m=com, com_vel_world_mps=rng.normal(size=3) * [1.5, 1.5, 2.0],
                           R_world_body=R, omega_body_radps=rng.normal(size=3),
                           foot_pos_world_m=centres - [0.0, 0.0, robot.foot_radius_m], joint_pos_rad=q,
                           joint_vel_radps=np.zeros(12), foot_contact=np.zeros(4, dtype=bool), trunk_contact=False)
        omega_c = 3.0 * rng.normal(size=3)
        flight_s = float(rng.uniform(0.1, 0.6))
        args = (sim, ms, omega_c, q_neutral, robot, tuning, Terrain(), 0.0, height, flight_s)
        expected = flight_pose(*args)
        got = flight_pose(*args, compiled=compiled)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-11)
        blended += not np.array_equal(expected, q_neutral)
    assert blended > 50          # most states were past the start of the blend (the kernel's part)
