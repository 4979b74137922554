"""A takeoff from a stand keeps its feet's rolling contact off the edges (:func:`jumpcli.plan.reference.
takeoff_footholds_back_from_edges`): a foot is a sphere on its shank, and over the push it rolls forward by at most
its radius times the shank's turn; a foot standing within that of its ground's edge is set back until it clears.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from jumpcli.plan.motion import motion_from_text
from jumpcli.plan.reference import build_reference, shank_pitch_rad
from jumpcli.plan.choices import resolve
from jumpcli.robots.description import bundled_robots, resolve_robot
from jumpcli.sim.measure import robot_params
from jumpcli.sim.simulation import Simulation


@pytest.fixture(scope="module", params=sorted(bundled_robots()))
def robot_and_legs(request):
    desc = resolve_robot(request.param)
    return desc, robot_params(desc), Simulation(robot=desc).leg_geometry


def test_the_shank_pitch_is_the_legs_kinematics(robot_and_legs) -> None:
    """In the plane of a leg at zero abduction, the pitch from the hip's place over the foot is the knee's: the foot
    and the knee by the robot's own forward kinematics (MJCF angles from canonical ones)."""
    _, robot, legs = robot_and_legs
    rng = np.random.default_rng(7)
    for _ in range(20):
        canonical = np.zeros(12)
        for k in range(4):
            lo, hi = legs.canonical_range[3 * k + 2]
            canonical[3 * k + 1] = rng.uniform(-0.8, 0.8)
            canonical[3 * k + 2] = rng.uniform(max(lo, 0.4), min(hi, 2.4))
        q = legs.sign * canonical
        feet, knees = legs.forward(q), legs.knees(q)
        for k in range(4):
            truth = math.atan2(knees[k, 0] - feet[k, 0], knees[k, 2] - feet[k, 2])
            mine = shank_pitch_rad(robot, k, float(legs.abad_pos[k, 0] - feet[k, 0]),
                                   float(legs.abad_pos[k, 2] - feet[k, 2]))
            assert math.isclose(mine, truth, abs_tol=1e-9)


def _off_box(desc, edge_m: float):
    return motion_from_text(f"name: off\nlanding: {{target: [{edge_m + 0.3}, 0]}}\n"
                            f"terrain: {{platforms: [{{x: [-0.6, {edge_m}], y: [-0.6, 0.6], height: 0.2}}]}}",
                            robot=desc)


def test_feet_at_a_box_edge_are_set_back_by_their_roll_and_others_stay_under_the_hips(robot_and_legs) -> None:
    desc, robot, _ = robot_and_legs
    front = robot.hip_pos_body_m[:, 0] > 0.0
    x_front = float(robot.hip_pos_body_m[front, 0].max())
    # The box's edge 3 mm ahead of the front feet under their hips: set back, their rolled centre inside the edge.
    spec, _ = resolve(_off_box(desc, round(x_front + 0.003, 3)), robot)
    ref = build_reference(spec, robot)
    hips_xy = ref.x0[:2] + robot.hip_pos_body_m[:, :2]
    set_back = hips_xy[:, 0] - ref.feet0_world_m[:, 0]
    assert np.all(set_back[front] > 0.0) and np.all(set_back[front] < 0.03)
    np.testing.assert_array_equal(ref.feet0_world_m[~front, :2], hips_xy[~front])     # the hind feet far from it
    np.testing.assert_array_equal(ref.feet0_world_m[:, 1], hips_xy[:, 1])
    assert np.all(ref.feet0_world_m[:, 2] == 0.2)
    # 5 cm from the edge nothing rolls that far: the feet under the hips.
    spec, _ = resolve(_off_box(desc, round(x_front + 0.05, 3)), robot)
    ref = build_reference(spec, robot)
    np.testing.assert_array_equal(ref.feet0_world_m[:, :2], ref.x0[:2] + robot.hip_pos_body_m[:, :2])
