"""A foothold the takeoff NLP plans for a leg that touches down keeps that leg's knee above the ground there
(jumpcli.plan.trajopt.knee_clear_offset_m, and the re-solve in _Problem.solve that uses it)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jumpcli.plan.motion import bundled_motions, motion_from_text
from jumpcli.plan.planner import plan_motion
from jumpcli.plan.trajopt import knee_clear_offset_m
from jumpcli.robots.description import resolve_robot
from jumpcli.sim.measure import robot_params


def _knee_height_m(l1: float, l2: float, r: float, hip_height_m: float, ahead_m: float) -> float:
    """The knee joint's height above the ground of a two-link leg in its plane, its hip ``hip_height_m`` up and its
    foot sphere's centre (radius ``r`` on the ground) ``ahead_m`` ahead, the knee pointing backwards."""
    dx, dz = ahead_m, r - hip_height_m              # hip to foot centre
    d = math.hypot(dx, dz)
    # The thigh turns from the hip-foot line toward the back by the law of cosines' angle.
    turn = math.acos((l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d))
    line = math.atan2(dz, dx)
    return hip_height_m + l1 * math.sin(line - turn)


@pytest.mark.parametrize("name", ["mini_cheetah", "go1"])
def test_knee_clear_offset_puts_the_knee_on_the_ground(name: str) -> None:
    """At the offset, the knee joint is at the ground's height; a centimetre further out it is below, one nearer
    above; a hip as high as the thigh is long clears at any offset."""
    robot = robot_params(resolve_robot(name))
    l1, l2, r = float(robot.thigh_length_m[2]), float(robot.shank_length_m[2]), float(robot.foot_radius_m)
    for hip_height in (0.12, 0.15, 0.18):
        a = knee_clear_offset_m(robot, 2, hip_height)
        assert _knee_height_m(l1, l2, r, hip_height, a) == pytest.approx(0.0, abs=1e-9)
        assert _knee_height_m(l1, l2, r, hip_height, a + 0.01) < 0.0 < _knee_height_m(l1, l2, r, hip_height, a - 0.01)
    assert knee_clear_offset_m(robot, 2, l1) == math.inf


def _touchdown_knee_excess_m(plan) -> list[float]:
    """Per touchdown of the plan (after t = 0): how far its foot stands past where its knee would be at the ground's
    height (> 0: the knee folds below it), m."""
    robot = robot_params(plan.spec.robot)
    tr = plan.tracking
    contacts = plan.reference.contacts
    out = []
    for k in range(1, contacts.shape[0]):
        for i in np.flatnonzero(contacts[k] & ~contacts[k - 1]):
            j = int(round(plan.t_knots_s[k] / tr.ctrl_dt_s))
            R = tr.R[j]
            hip = tr.com_pos_m[j] + R @ robot.hip_pos_body_m[i]
            foot = plan.feet_m[k, i]
            heading = R[0:2, 0] / np.linalg.norm(R[0:2, 0])
            ahead = float(heading @ (foot[0:2] - hip[0:2]))
            out.append(ahead - knee_clear_offset_m(robot, int(i), float(hip[2] - foot[2])))
    return out


def test_go1_bound_touches_down_with_its_knees_above_the_ground() -> None:
    """The Go1's bound onto a platform: guessed under the hind hips at mid-stance, the hind feet land 0.18 m ahead
    of hips 0.14 m up and the knees fold 5 cm under the ground; the plan moves them back where the knees clear."""
    spec = motion_from_text(bundled_motions()["bound_platform"].read_text() + "robot: go1\n", "bound_platform (go1)")
    excess = _touchdown_knee_excess_m(plan_motion(spec))
    assert len(excess) == 2
    assert max(excess) <= 1e-3, excess


def test_a_solve_again_that_crouches_lower_is_solved_again_until_the_knees_clear() -> None:
    """A Go1 bound over a 0.39 m gap (generalisation seed 9001, g029): solved again with the hind footholds moved back
    to where the knees clear at the first solution's hips, the solution crouched lower at the touchdown and left the
    knees 4.4 cm past that point (the trot of g014 the same: its calves struck the ground through the second pair's
    touchdown, the trunk rolled 11 deg); solved again from each solution, no further out than its moved footholds,
    until they clear."""
    text = ("name: g029_run_gap\nrobot: go1\ngait: bound\ninitial: {speed: 0.6}\n"
            "obstacle: {kind: gap, distance: 3.2, width: 0.39}\nlanding: {target: [1.43, 0.0]}\n")
    excess = _touchdown_knee_excess_m(plan_motion(motion_from_text(text, "g029.yaml")))
    assert excess and max(excess) <= 1e-3, excess


def _trot_hurdle(speed_mps: float, robot: str | None = None):
    text = bundled_motions()["trot_hurdle"].read_text().replace("initial: {speed: 1.3}", f"initial: {{speed: {speed_mps}}}")
    assert f"speed: {speed_mps}" in text
    return motion_from_text(text + (f"robot: {robot}\n" if robot else ""), f"trot_hurdle at {speed_mps} m/s")


def test_a_solve_again_whose_flight_comes_down_lower_over_the_hurdle_is_not_kept() -> None:
    """The Go1's trot over the bundled hurdle at 1.0 m/s, push 0.4: each solve again moves the footholds back and the
    liftoff with them, and the flight comes down shorter (clear by 1.2 cm, then 0.6 cm, then 1.2 cm short); with every
    solve kept it came down on the hurdle at every push. The second is not kept: planned at 0.4, its flight clears."""
    from jumpcli.plan.choices import takeoff_clearance_shortfall_m

    plan = plan_motion(_trot_hurdle(1.0, "go1"))
    assert plan.spec.reference.gamma == pytest.approx(0.4)
    assert takeoff_clearance_shortfall_m(plan.spec, robot_params(plan.spec.robot), plan.reference, plan.X) <= 0.0


def test_a_knee_left_folded_by_the_flight_is_planned_at_a_stronger_push() -> None:
    """The Mini Cheetah's trot over the bundled hurdle at 0.5 m/s: at pushes 0.4 and 0.425 moving the folded knee's
    footholds back would bring the flight down onto the hurdle; the push is raised a step at a time, to 0.45, where
    the knee rule moves no foothold and the flight clears."""
    from jumpcli.plan.choices import takeoff_clearance_shortfall_m

    plan = plan_motion(_trot_hurdle(0.5))
    assert plan.spec.reference.gamma == pytest.approx(0.45)
    assert takeoff_clearance_shortfall_m(plan.spec, robot_params(plan.spec.robot), plan.reference, plan.X) <= 0.0
