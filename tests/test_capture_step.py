"""The landing feet's capture step (:func:`jumpcli.control.flight.landing_feet_trunk`): the feet step by the least
that brings the capture point of the COM's horizontal velocity inside the stance's footprint (the box of the feet
about the COM, shrunk by the landing's friction fraction).

The states are the standing robot given a hand-picked velocity, the trunk level (no tilt to take out).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from jumpcli.constants import GRAVITY_MPS2
from jumpcli.control.flight import landing_feet_trunk
from jumpcli.control.tuning import TrackTuning
from jumpcli.robots.description import bundled_robots, resolve_robot
from jumpcli.robots.params import RobotParams
from jumpcli.sim.measure import robot_params
from jumpcli.sim.simulation import MeasuredState, Simulation


@pytest.fixture(scope="module", params=sorted(bundled_robots()))
def standing(request) -> tuple[RobotParams, MeasuredState]:
    desc = resolve_robot(request.param)
    return robot_params(desc), Simulation(robot=desc).reset_to_stand()


def _feet(standing, tuning: TrackTuning, v_world_mps: tuple[float, float, float]) -> np.ndarray:
    """(4, 2) landing foot centres' xy about the COM for the standing robot moving at ``v``, the trunk level, m."""
    robot, ms = standing
    ms = dataclasses.replace(ms, com_vel_world_mps=np.asarray(v_world_mps, dtype=float))
    return landing_feet_trunk(ms, np.eye(3), robot, tuning, robot.com_height_stand_m, 0.3, np.zeros(3))[:, :2]


def _tuning(robot: RobotParams) -> TrackTuning:
    # The leg-length cap lifted: this test is about the step, not about how far a leg reaches.
    return dataclasses.replace(TrackTuning().resolved(robot), landing_leg_length_m=10.0)


def test_no_step_while_the_capture_point_is_inside_the_footprint(standing) -> None:
    robot = standing[0]
    tuning = _tuning(robot)
    stand = robot.foot_pos_stand_body_m[:, :2]
    capture_s = math.sqrt(robot.com_height_stand_m / GRAVITY_MPS2)
    half_width = tuning.landing_friction_fraction * float(np.min(np.abs(stand[:, 1])))
    v = 0.9 * half_width / capture_s            # its capture point 10 % inside the shrunk footprint's side
    for direction in ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)):
        feet = _feet(standing, tuning, (v * direction[0], v * direction[1], -1.0))
        np.testing.assert_allclose(feet, stand, atol=1e-9)


def test_a_capture_point_outside_is_brought_onto_the_footprint_edge(standing) -> None:
    """The step is the same for every foot and puts the capture point on the shrunk footprint's edge, in x and in y."""
    robot = standing[0]
    tuning = _tuning(robot)
    stand = robot.foot_pos_stand_body_m[:, :2]
    capture_s = math.sqrt(robot.com_height_stand_m / GRAVITY_MPS2)
    vx, vy = 1.5, -1.2
    feet = _feet(standing, tuning, (vx, vy, -1.0))
    step = feet - stand
    np.testing.assert_allclose(step, np.broadcast_to(step[0], step.shape), atol=1e-9)   # every foot the same step
    cp = capture_s * np.array([vx, vy])
    margin = tuning.landing_friction_fraction
    assert cp[0] > stand[:, 0].max() and cp[1] < stand[:, 1].min()   # outside at the start
    # On the shrunk footprint's edge after: the step is the capture point's distance past that edge.
    np.testing.assert_allclose(step[0], cp - margin * np.array([stand[:, 0].max(), stand[:, 1].min()]), atol=1e-9)
