"""A turn about a body axis far from every principal axis of the robot's inertia is refused (exit 3) with a line that
says so and names the key to change: in flight such a spin precesses, and a Mini Cheetah's 360 deg about [1, 1, 0]
came out at 189 deg."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jumpcli.errors import InfeasibleError
from jumpcli.plan.motion import motion_from_text
from jumpcli.plan.planner import _off_principal_note, plan_motion
from jumpcli.robots.description import bundled_robots, resolve_robot
from jumpcli.sim.measure import robot_params


@pytest.mark.parametrize("name", sorted(bundled_robots()))
def test_only_an_axis_off_the_principal_ones_is_named(name: str) -> None:
    robot = robot_params(resolve_robot(name))
    for axis in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]):
        assert _off_principal_note(np.array(axis), robot) == ""
    note = _off_principal_note(np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0), robot)
    assert "rotation.axis is 45 deg from the nearest principal axis" in note


def test_a_diagonal_axis_flip_is_refused_naming_the_axis() -> None:
    spec = motion_from_text("name: diag\nlanding: {target: [0.0, 0.0]}\nrotation: {axis: [1, 1, 0], angle_deg: 360}\n")
    with pytest.raises(InfeasibleError, match=r"rotation\.angle_deg: .*rotation\.axis is 45 deg from"):
        plan_motion(spec)
