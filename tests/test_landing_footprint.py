"""Where the planner expects the feet to land (:func:`jumpcli.plan.choices.landing_feet_offsets_m`) is where the
tracker's landing pose puts them (:func:`jumpcli.control.flight.landing_feet_trunk`: the stand feet and the capture
step), and a foot that would come down on an edge is stepped onto the patch (:func:`landing_foot_steps_m`) by the
stated rule: the least 1 cm step towards the COM, at most ``1 - landing_friction_fraction`` of its distance from it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from jumpcli.control.flight import landing_feet_trunk
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan import so3
from jumpcli.plan.choices import (LANDING_EDGE_MARGIN_M, LANDING_STEP_M, landing_feet_offsets_m,
                                  landing_foot_steps_m, resolve)
from jumpcli.plan.motion import motion_from_text
from jumpcli.robots.description import bundled_robots, resolve_robot
from jumpcli.sim.measure import robot_params
from jumpcli.sim.simulation import Simulation


@pytest.fixture(scope="module", params=sorted(bundled_robots()))
def standing(request):
    desc = resolve_robot(request.param)
    return desc, robot_params(desc), Simulation(robot=desc).reset_to_stand()


@pytest.mark.parametrize("v_xy,yaw_deg", [((0.3, 0.0), 0.0), ((1.6, 0.2), 0.0), ((-1.1, 0.9), 0.0),
                                          ((1.4, -0.3), 180.0), ((0.2, 1.5), 90.0), ((2.5, 0.0), 35.0)])
def test_the_planned_landing_feet_are_the_tracker_landing_pose(standing, v_xy, yaw_deg) -> None:
    """A level touchdown at heading ``yaw``: the tracker's feet (heading frame, about the COM) turned into the world
    are the planner's, the capture step and the landing leg's reach included."""
    _, robot, ms = standing
    tuning = TrackTuning().resolved(robot)
    yaw = math.radians(yaw_deg)
    ms = dataclasses.replace(ms, com_vel_world_mps=np.array([v_xy[0], v_xy[1], -1.0]))
    h = robot.com_height_stand_m
    feet = landing_feet_trunk(ms, so3.exp(np.array([0.0, 0.0, yaw])), robot, tuning, h, 0.3, np.zeros(3))[:, :2]
    c, s = math.cos(yaw), math.sin(yaw)
    world = np.column_stack([c * feet[:, 0] - s * feet[:, 1], s * feet[:, 0] + c * feet[:, 1]])
    np.testing.assert_allclose(landing_feet_offsets_m(robot, yaw, np.array(v_xy), h), world, atol=1e-12)


def _onto_box(desc, edge_m: float, past_m: float):
    return motion_from_text(f"name: onto\nlanding: {{target: [{edge_m + past_m}, 0]}}\n"
                            f"terrain: {{platforms: [{{x: [{edge_m}, {edge_m + 1.0}], y: [-0.6, 0.6], height: 0.2}}]}}",
                            robot=desc)


def test_a_jump_landing_just_past_a_box_edge_is_planned(standing) -> None:
    """0.2 m past the near edge the hind feet under the hips (about 0.19 m behind the COM) would be on it; the capture
    step of the chosen push's touchdown carries them onto the box with a foot radius and the margin to spare."""
    desc, robot, _ = standing
    spec = _onto_box(desc, 0.4, 0.2)
    hind = robot.foot_pos_stand_body_m[:, 0] < 0.0
    assert np.all(0.6 + robot.foot_pos_stand_body_m[hind, 0] < 0.4 + robot.foot_radius_m + LANDING_EDGE_MARGIN_M)
    resolve(spec, robot)        # no InfeasibleError


def test_a_foot_on_an_edge_is_stepped_onto_the_patch_by_the_least_step_within_the_rule(standing) -> None:
    desc, robot, _ = standing
    spec = _onto_box(desc, 0.4, 0.2)
    land_xy, travel = np.array([0.6, 0.0]), np.array([0.6, 0.0])
    keep = TrackTuning().resolved(robot).landing_friction_fraction
    r = robot.foot_radius_m + LANDING_EDGE_MARGIN_M
    # Landing slowly (no capture step): the hind feet under the hips, on the edge.
    feet = landing_feet_offsets_m(robot, 0.0, np.zeros(2), robot.com_height_stand_m)
    steps = landing_foot_steps_m(spec, robot, land_xy, 0.2, feet, travel)
    hind = feet[:, 0] < 0.0
    assert steps is not None and np.all(steps[~hind] == 0.0) and np.all(steps[hind, 1] == 0.0)
    x_hind = land_xy[0] + feet[hind, 0] + steps[hind, 0]
    assert np.all(x_hind >= 0.4 + r) and np.all(x_hind - LANDING_STEP_M < 0.4 + r)      # the least step
    assert np.all(steps[hind, 0] <= (1.0 - keep) * np.abs(feet[hind, 0]) + 1e-12)
    # Landing 0.1 m past the edge, no step within the rule puts the hind feet on the box.
    near = _onto_box(desc, 0.5, 0.1)
    assert landing_foot_steps_m(near, robot, land_xy, 0.2, feet, travel) is None


def test_the_flight_steps_the_landing_feet_by_the_plan_steps() -> None:
    """landing_feet_stepped moves the landing pose's feet (the part of the blend past ``q_neutral``) by their world
    steps, the trunk level; the legs without a step keep their targets."""
    from jumpcli.control.flight import landing_feet_stepped

    for name in sorted(bundled_robots()):
        sim = Simulation(robot=resolve_robot(name))
        ms = sim.reset_to_stand()
        reach = float(np.min(robot_params(sim.robot).leg_reach_max_m))
        q_neutral = sim.leg_retracted(sim.stand_joint_pos_rad, 0.8 * reach)
        q_land = np.array(sim.stand_joint_pos_rad, dtype=float)
        s = 0.6
        q = (1.0 - s) * q_neutral + s * q_land
        steps = np.array([[0.0, 0.0], [0.0, 0.0], [0.03, 0.0], [0.03, -0.01]])
        out = landing_feet_stepped(sim, ms, q, q_neutral, s, steps)
        fk = sim.leg_forward_kinematics_body
        moved = fk((out - (1.0 - s) * q_neutral) / s) - fk(q_land)
        world = moved @ ms.R_world_body.T
        np.testing.assert_allclose(world[:, :2], steps, atol=1e-9)
        np.testing.assert_allclose(world[:, 2], 0.0, atol=1e-9)
        np.testing.assert_array_equal(out[:6], q[:6])
