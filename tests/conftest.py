"""Shared fixtures: the robot's parameters and every bundled motion planned once per session."""

from __future__ import annotations

import pytest

from jumpcli.motion import bundled_motions, load_motion
from jumpcli.planner import Plan, plan_motion
from jumpcli.robot import RobotParams, mini_cheetah


@pytest.fixture(scope="session")
def robot() -> RobotParams:
    return mini_cheetah()


@pytest.fixture(scope="session")
def bundled_plans(robot: RobotParams) -> dict[str, Plan]:
    return {name: plan_motion(load_motion(path), robot) for name, path in bundled_motions().items()}
