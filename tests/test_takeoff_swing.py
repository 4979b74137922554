"""The legs a running takeoff lifts for good (control/takeoff_phase.py ``TakeoffSwing``): they pull in far enough
to stay clear of the ground while the plan's trunk still crouches into its last push.

The case: a trot at 1.3 m/s over a 0.75 m gap, the widest of the running study. Its plan crouches the hips to
about 0.15 m in the last stance; the trailing pair lifts as the COM sinks. Pulled in only to the flight's
``retract_length_m`` (half the leg), a front foot dragged along the ground for 0.13 s, carried up to 48 N the
plan does not have, and the jump landed 23 % short with its trunk on the terrain.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from jumpcli.constants import N_FEET
from jumpcli.control.takeoff_phase import TakeoffSwing
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan.motion import bundled_motions, load_motion, motion_from_text
from jumpcli.plan.planner import Plan, plan_motion
from jumpcli.robots.params import RobotParams
from jumpcli.run.running import RunOptions, run_running
from jumpcli.run.track import TrackOptions, run_track
from jumpcli.sim.simulation import FootJacobianTables, MeasuredState


def _wide_fast_trot():
    """trot_gap at 1.3 m/s over 0.75 m, as the running study (motions/sweeps/running_study.yaml) varies it."""
    text = bundled_motions()["trot_gap"].read_text()
    text = text.replace("initial: {speed: 1.0}", "initial: {speed: 1.3}")
    text = text.replace("distance: 2.8, width: 0.25", "distance: 3.2, width: 0.75")
    assert "width: 0.75" in text and "speed: 1.3" in text
    return motion_from_text(text, "trot_gap_1.3_0.75.yaml")


@pytest.fixture(scope="module")
def plan(robot: RobotParams) -> Plan:
    return plan_motion(_wide_fast_trot(), robot)


def _lifts_for_good(plan: Plan) -> list[tuple[int, int]]:
    """(foot, sample) of each foot the plan lifts during takeoff and does not put down again."""
    c = np.asarray(plan.tracking.contact, dtype=bool)
    out = []
    for i in range(N_FEET):
        down = np.flatnonzero(c[:, i])
        if down.size and down[-1] < len(c) - 1:
            out.append((i, int(down[-1]) + 1))
    return out


def _state(robot: RobotParams, plan: Plan, k: int, foot: int, lean_rad: float) -> MeasuredState:
    """The plan's trunk at sample k, ``foot``'s leg 0.2 m long leaning ``lean_rad`` back from the vertical."""
    tr = plan.tracking
    com = tr.com_pos_m[k]
    hip = com + tr.R[k] @ robot.hip_pos_body_m[foot]
    feet = np.array(tr.feet_m[k], dtype=float)
    centre = hip + 0.2 * np.array([-np.sin(lean_rad), 0.0, -np.cos(lean_rad)])
    feet[foot] = centre - [0.0, 0.0, robot.foot_radius_m]
    return MeasuredState(time_s=0.0, com_pos_world_m=com, com_vel_world_mps=tr.com_vel_mps[k], R_world_body=tr.R[k],
                         omega_body_radps=tr.omega_body_radps[k], foot_pos_world_m=feet,
                         joint_pos_rad=np.zeros(12), joint_vel_radps=np.zeros(12),
                         foot_contact=np.zeros(N_FEET, dtype=bool), trunk_contact=False)


def test_the_plan_crouches_below_the_flight_retraction(plan: Plan, robot: RobotParams) -> None:
    """The case needs the rule: under the plan's lowest hip a leg at the flight's retraction would touch down."""
    lifts = _lifts_for_good(plan)
    assert len(lifts) == 2
    tr = plan.tracking
    k = lifts[0][1]
    hips_z = tr.com_pos_m[k:, 2][:, None] + np.einsum("kj,nj->kn", tr.R[k:, 2, :], robot.hip_pos_body_m)
    assert hips_z.min() - robot.foot_radius_m < TrackTuning().resolved(robot).retract_length_m


@pytest.mark.parametrize("lean_deg", [0.0, 40.0])
def test_retract_length_fits_the_leg_under_the_lowest_hip(plan: Plan, robot: RobotParams,
                                                                           lean_deg: float) -> None:
    """Closed form: a leg pulled in along its line drops ``L cos(lean)`` below its hip, and the foot's centre must
    stay no lower than where it was at the lift, under the lowest the plan puts that hip from then on."""
    tuning = TrackTuning().resolved(robot)
    swing = TakeoffSwing(plan, tuning, robot.hip_pos_body_m, robot.foot_radius_m)
    tr = plan.tracking
    for foot, k in _lifts_for_good(plan):
        ms = _state(robot, plan, k, foot, np.radians(lean_deg))
        lift = ms.foot_pos_world_m[foot]
        lowest_hip = min(float(tr.com_pos_m[j, 2] + (tr.R[j] @ robot.hip_pos_body_m[foot])[2])
                         for j in range(k, len(tr.t_s)))
        room = lowest_hip - (lift[2] + robot.foot_radius_m)
        expected = min(tuning.retract_length_m, room / np.cos(np.radians(lean_deg)))
        assert swing._retract_length_m(ms, k, foot, lift) == pytest.approx(expected, rel=1e-9)
        assert expected < tuning.retract_length_m    # the crouch binds for both feet of this case


def test_lifted_feet_stay_off_the_ground_and_the_jump_lands(robot: RobotParams) -> None:
    """The whole running jump (VBOC, planning charged a fixed latency): no foot the plan lifts for good touches the
    ground again before liftoff, and the jump succeeds (it failed, 23 % short, with the legs at the flight's
    retraction)."""
    res = run_running(_wide_fast_trot(), TrackOptions(controller="vboc"),
                      run=RunOptions(charge_clock="none", plan_latency_s=0.05))
    r = res.rollout
    assert r.metrics.success, r.metrics.failures
    k0 = r.takeoff_start
    liftoff = k0 + int(np.flatnonzero(r.phase[k0:] != r.phase[k0])[0])
    # 10 ms for the leg to come up after its planned lift.
    settle = int(round(0.01 / r.ctrl_dt_s))
    for foot, k in _lifts_for_good(res.plan):
        assert not r.foot_contact[k0 + k + settle:liftoff, foot].any(), foot


def test_a_foot_a_push_lifts_in_a_static_takeoff_reaches_back_down(robot: RobotParams) -> None:
    """forward_jump with VBOC under a 120 N push to +y for 50 ms from 0.05 s: the push lifts the right-hand feet.
    Sent to their footholds at the ground's height, they hovered there for most of the takeoff (up 73 and 63 of
    its 115 ticks: two feet pushed, and the robot fell); reaching below the footholds (``takeoff_swing_probe_m``,
    as a late foot of a running takeoff does) they are back down within a few ticks and the jump lands."""
    plan = plan_motion(load_motion(bundled_motions()["forward_jump"]), robot)
    r = run_track(plan, TrackOptions(controller="vboc", push_force_n=120.0, push_direction=(0.0, 1.0, 0.0),
                                     push_start_s=0.05, push_duration_s=0.05))
    k0, n = r.takeoff_start, len(plan.tracking.t_s) - 1
    up = (~np.asarray(r.foot_contact[k0:k0 + n - 5], dtype=bool)).sum(axis=0)
    assert up.max() >= 2                      # the push does lift them
    assert up.max() <= 10, up
    assert r.metrics.success, r.metrics.failures


def test_feet_chattering_early_in_a_static_push_are_not_the_liftoff(robot: RobotParams) -> None:
    """forward_jump (planned for friction 1.5) with VBOC on ground whose friction is just what its planned takeoff
    needs (its horizontal impulse over its vertical one, the reference's own friction check): the push's peaks slip
    and all four feet are seen off the ground for a tick early in the push. The liftoff is looked for only from
    halfway through the takeoff (as in a running takeoff's last stance), by the phase and by the metrics alike: the
    push goes on, and the jump lands, not scored as touched down where it stood. (The feet seen up are taken as up
    here: left at the ground, a loaded foot seen up pushes on, ``takeoff_contact_gap_m``, and these ones are never
    all seen up at once. The gap jump on friction 0.5 showed it until its reference lifted off within the legs'
    reach: its push now slips only on ground too slippery for the jump.)"""
    plan = plan_motion(load_motion(bundled_motions()["forward_jump"]), robot)
    impulse = plan.forces_n.sum(axis=(0, 1))
    mu = float(np.max(np.abs(impulse[:2])) / impulse[2])
    r = run_track(plan, TrackOptions(controller="vboc", friction_mu=mu),
                  tuning=TrackTuning(takeoff_contact_gap_m=-math.inf))
    k0, n = r.takeoff_start, len(plan.tracking.t_s) - 1
    airborne = np.flatnonzero(~np.asarray(r.foot_contact[k0:k0 + n // 2], dtype=bool).any(axis=1))
    assert airborne.size                                   # the chatter this is about
    assert (r.phase[k0 + airborne] == r.phase[k0]).all()   # still the takeoff
    assert r.liftoff_after == k0 + n // 2
    assert r.metrics.liftoff_time_s > 0.5 * plan.tracking.t_s[-1]
    assert r.metrics.success, r.metrics.failures


def test_a_loaded_foot_seen_up_at_its_foothold_keeps_pushing() -> None:
    """The Go1's spin180 with VBOC: pushing hard under the spinning trunk, a pair of feet hovers at zero depth in the
    soft contact and is seen off the ground 10-20 ms before the plan's liftoff. Taken as lifted, those feet left the
    QP and swung to their probe targets, and the robot left the ground 0.24 m/s short upward, landing 1.2 cm off in
    place; still at their footholds and loaded by the plan, they push on (``takeoff_contact_gap_m``), and the liftoff
    is the plan's."""
    from jumpcli.robots.description import resolve_robot
    plan = plan_motion(load_motion(bundled_motions()["spin180"], robot=resolve_robot("go1")))
    r = run_track(plan, TrackOptions(controller="vboc"))
    k0, n = r.takeoff_start, len(plan.tracking.t_s) - 1
    assert (~np.asarray(r.foot_contact[k0:k0 + n - 5], dtype=bool)).any()    # the feet seen up early
    assert r.metrics.success, r.metrics.failures
    assert abs(r.metrics.liftoff_velocity_error_mps[2]) < 0.12, r.metrics.liftoff_velocity_error_mps


class _LegsAsPoints:
    """The few Simulation reads of ``TakeoffSwing.torques``, for feet that are free points: each foot's Jacobian the
    identity on its own leg's joints, no bias torques, the trunk at rest. With the swing's stiffness set to 0 and
    its damping to 1, a swing leg's torques are then its arc's velocity (world, m/s)."""

    def gravity_coriolis_torques(self) -> np.ndarray:
        return np.zeros(12)

    def joint_bias_view(self) -> np.ndarray:
        return np.zeros(12)

    def trunk_motion_views(self) -> tuple[np.ndarray, np.ndarray]:
        return self.qvel[:6], self.data.xpos[0]

    def foot_jacobian_tables(self) -> FootJacobianTables:
        """Every leg's joints move its foot along world x, y, z: the dofs' motions (cdof) unit linear axes."""
        cdof = np.zeros((18, 6))
        for j in range(12):
            cdof[6 + j, 3 + j % 3] = 1.0
        return FootJacobianTables(cdof=cdof, subtree_com=np.zeros((1, 3)), geom_xpos=np.zeros((N_FEET, 3)),
                                  foot_geom=np.arange(N_FEET), foot_root=np.zeros(N_FEET, dtype=np.int64),
                                  foot_radius_m=0.0, leg_dofs=np.arange(6, 18).reshape(N_FEET, 3))

    def foot_jacobians_world(self) -> np.ndarray:
        jac = np.zeros((N_FEET, 3, 12))
        for i in range(N_FEET):
            jac[i][:, 3 * i:3 * i + 3] = np.eye(3)
        return jac

    def __init__(self, retract_offset_rad: float = 0.3) -> None:
        self.qvel = np.zeros(18)
        self.trunk_body_id = 0
        self.data = type("Data", (), {"xpos": np.zeros((1, 3))})()
        self.retract_offset_rad = retract_offset_rad

    def leg_retracted(self, q_joint: np.ndarray, length_m: float) -> np.ndarray:
        """A pulled-in pose ``retract_offset_rad`` away from the one now, in every joint."""
        return np.asarray(q_joint, dtype=float) + self.retract_offset_rad


def test_a_swinging_foot_arrives_at_its_foothold_with_no_vertical_speed(plan: Plan, robot: RobotParams) -> None:
    """The arc of a foot the running takeoff swings and puts down again (the trot's second pair) slows its descent
    to nothing by the planned touchdown (a half sine all the way down arrived at its fastest, ``pi h / span``: a Go1
    pronk's feet struck the ground at 2.2-2.5 m/s, an impulse the plan does not have, and left 0.1-0.4 m/s short)."""
    tuning = TrackTuning().resolved(robot)
    swing = TakeoffSwing(plan, tuning, robot.hip_pos_body_m, robot.foot_radius_m)
    swing.kp, swing.kd = np.zeros(3), np.ones(3)
    tr = plan.tracking
    c = np.asarray(tr.contact, dtype=bool)
    sim = _LegsAsPoints()
    checked = 0
    for i in range(N_FEET):
        lands = [k for k in range(1, len(c)) if c[k, i] and not c[k - 1, i]]
        if not lands:
            continue
        k_td = lands[0]
        k0 = max([k for k in range(1, k_td) if c[k - 1, i] and not c[k, i]], default=0)   # the swing's first sample
        state = _state(robot, plan, k0, i, 0.0)
        swing.reset()
        vz = []
        for k in range(k0, k_td):
            tau = swing.torques(sim, state, k, ~c[k], np.zeros(12), np.zeros(12))
            vz.append(tau[3 * i + 2])
        vz = np.array(vz)
        peak_descent = -vz.min()
        assert peak_descent > 0.0
        # The last sample before the touchdown: a sine arrived at its peak descent; a smoothstep at a few % of it.
        assert -vz[-1] < 0.2 * peak_descent, (i, vz[-1], peak_descent)
        checked += 1
    assert checked >= 1


def test_a_foot_lifted_for_good_but_still_down_is_neither_dragged_nor_pressed_in(plan: Plan,
                                                                                  robot: RobotParams) -> None:
    """A foot the plan lifts for good that the ground still holds is pulled in only by the upward part of its joint
    PD's foot force: no horizontal force on the ground, none pressing it in. Once up, its leg pulls in under the joint
    PD as before. (The whole pull while still loaded pushed a Go1 bound's front feet back along the ground for ~40 ms
    past the plan's lift: up to 3.1 N s of braking, the jump up to 0.37 m/s short forward.)"""
    import dataclasses
    tuning = TrackTuning().resolved(robot)
    swing = TakeoffSwing(plan, tuning, robot.hip_pos_body_m, robot.foot_radius_m)
    c = np.asarray(plan.tracking.contact, dtype=bool)
    kp_joint, kd_joint = np.full(12, 2.0), np.ones(12)
    lifts = _lifts_for_good(plan)
    assert lifts
    # The stub's legs are points (identity Jacobians): a leg's torques are its foot's force, and the joint PD's
    # pull-in is kp times the stub's offset on every joint (upward for +0.3 rad, downward for -0.3).
    for offset, held in ((0.3, [0.0, 0.0, 0.6]), (-0.3, [0.0, 0.0, 0.0])):
        sim = _LegsAsPoints(offset)
        for foot, k in lifts:
            cols = slice(3 * foot, 3 * foot + 3)
            up = _state(robot, plan, k, foot, 0.0)
            down = dataclasses.replace(up, foot_contact=np.eye(N_FEET, dtype=bool)[foot])
            swing.reset()
            tau = swing.torques(sim, down, k, ~c[k], kp_joint, kd_joint)[cols]
            assert tau == pytest.approx(held, abs=1e-12), (offset, tau)
            tau = swing.torques(sim, up, k + 1, ~c[k + 1], kp_joint, kd_joint)[cols]
            assert tau == pytest.approx([2.0 * offset] * 3, abs=1e-12), (offset, tau)    # seen up: the whole pull-in


def test_a_go1_yaw_spin_whose_abduction_binds_pulls_its_legs_in_at_the_plans_end():
    """A Go1 spinning 180 deg as it jumps 0.45 m sideways: its trunk turns ahead of the robot over the planted feet,
    and its plan's front abduction joints end on their bound; left limp past the plan's end, the last feet stood on
    the ground while the spin drove a joint into its stop, and it fell after touchdown. Its legs still down are pulled
    in, as a barrel roll's; the same sideways jump without the spin (a push, not turning the robot) leaves them limp."""
    from jumpcli.control.takeoff_phase import pulls_legs_in
    from jumpcli.robots.description import resolve_robot
    from jumpcli.sim.measure import robot_params

    go1 = resolve_robot("go1")
    params = robot_params(go1)
    spin = ("name: spin_side\nlanding:\n  target: [0.0, 0.45]\nrotation: {axis: yaw, angle_deg: 180.0}\n")
    push = "name: side\nlanding:\n  target: [0.0, 0.45]\n"
    assert pulls_legs_in(plan_motion(motion_from_text(spin, "spin_side.yaml", go1), params), params)
    assert not pulls_legs_in(plan_motion(motion_from_text(push, "side.yaml", go1), params), params)
