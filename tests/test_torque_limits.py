"""Joint-torque limits: the legs' Jacobians against MuJoCo's, the takeoff NLP's torque bounds, VBOC's torque rows.

Every torque here is recomputed independently: MuJoCo's own foot Jacobians at the robot placed where the plan
or the state puts it (``Simulation.place``), not the closed-form kinematics the code under test uses.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from jumpcli.constants import N_FEET
from jumpcli.control.takeoff import TrackingState, VBOCController
from jumpcli.plan import so3, trajopt
from jumpcli.plan.srb import rotation_function
from jumpcli.plan.motion import bundled_motions, load_motion
from jumpcli.plan.planner import Plan, plan_motion
from jumpcli.robots.description import resolve_robot
from jumpcli.robots.params import RobotParams
from jumpcli.sim.measure import robot_params
from jumpcli.sim.simulation import Simulation


def _leg_torque_ratio(sim: Simulation, robot: RobotParams, forces_world_n: np.ndarray,
                      stance: np.ndarray) -> float:
    """The largest |J^T f| / tau_max over the stance legs, with MuJoCo's Jacobians at the current pose."""
    J = sim.foot_jacobians_world()
    worst = 0.0
    for k in np.flatnonzero(stance):
        tau = J[k][:, 3 * k:3 * k + 3].T @ forces_world_n[k]
        worst = max(worst, float(np.max(np.abs(tau) / robot.torque_limit_nm[3 * k:3 * k + 3])))
    return worst


@pytest.mark.parametrize("name", ["mini_cheetah", "go1"])
def test_leg_jacobian_equals_mujocos_at_random_poses(name: str) -> None:
    """The closed-form contact-point Jacobian equals MuJoCo's (trunk frame) for random joint angles and trunk tilts."""
    desc = resolve_robot(name)
    robot = robot_params(desc)
    sim = Simulation(robot=desc)
    rng = np.random.default_rng(3)
    lo, hi = robot.joint_range_rad[:, 0], robot.joint_range_rad[:, 1]
    for _ in range(5):
        q = lo + (hi - lo) * rng.uniform(0.1, 0.9, size=lo.shape)
        qpos = sim.qpos.copy()
        R = so3.exp(rng.normal(scale=0.5, size=3))
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, R.reshape(9))
        qpos[3:7] = quat
        qpos[7:] = q
        ms = sim.set_state(qpos, np.zeros_like(sim.qvel))
        q_meas = ms.joint_pos_rad
        R_t = ms.R_world_body
        J = robot.legs.jacobian(q_meas, R_t.T @ [0.0, 0.0, -robot.foot_radius_m])
        maps = robot.legs.torque_maps(q_meas, R_t, robot.foot_radius_m, 1.0 / robot.torque_limit_nm)
        Jw = sim.foot_jacobians_world()
        for k in range(N_FEET):
            Jk = Jw[k][:, 3 * k:3 * k + 3]
            np.testing.assert_allclose(J[k], R_t.T @ Jk, atol=1e-12)
            np.testing.assert_allclose(maps[k], Jk.T / robot.torque_limit_nm[3 * k:3 * k + 3, None], atol=1e-12)


def _plan_joint_ratios(plan: Plan, robot: RobotParams) -> np.ndarray:
    """(12,) the plan's worst torque fraction per joint over its stance legs, each interval's forces at the robot
    placed at its start knot (MuJoCo's Jacobians)."""
    sim = Simulation(plan.spec.terrain, plan.spec.physics.mu, robot=plan.spec.robot)
    rotation = rotation_function(plan.reference.euler_seq)
    worst = np.zeros(3 * N_FEET)
    for k in range(len(plan.forces_n)):
        x = plan.X[k]
        R = np.asarray(rotation(x[3:6]))
        stance = np.abs(plan.forces_n[k]).sum(axis=1) > 0.0
        feet = plan.feet_m[k].copy()
        for i in np.flatnonzero(~stance):                      # a swing foot: anywhere reachable
            feet[i] = x[0:3] + R @ robot.foot_pos_stand_body_m[i]
        sim.place(x[0:3], R, feet)
        J = sim.foot_jacobians_world()
        for i in np.flatnonzero(stance):
            tau = J[i][:, 3 * i:3 * i + 3].T @ plan.forces_n[k, i]
            j = slice(3 * i, 3 * i + 3)
            worst[j] = np.maximum(worst[j], np.abs(tau) / robot.torque_limit_nm[j])
    return worst


def test_running_takeoff_keeps_the_hip_reserve(monkeypatch: pytest.MonkeyPatch) -> None:
    """A running takeoff's plan leaves the tracking controller RUNNING_HIP_TORQUE_RESERVE of each hip-pitch joint's
    limit (MuJoCo's statics at the planned poses, within the re-pose tolerance and 3 % for the poses between
    knots): the Go1's bound onto the platform, whose hind thighs push at their limit without it; the knees keep
    their whole limit."""
    desc = resolve_robot("go1")
    go1 = robot_params(desc)
    spec = load_motion(bundled_motions()["bound_platform"], robot=desc)
    hips = np.arange(1, 3 * N_FEET, 3)
    share = 1.0 - trajopt.RUNNING_HIP_TORQUE_RESERVE
    reserved = _plan_joint_ratios(plan_motion(spec, go1), go1)
    monkeypatch.setattr(trajopt, "_RUNNING_TORQUE_SHARE", np.ones(3 * N_FEET))   # a parameter: no rebuild
    whole = _plan_joint_ratios(plan_motion(spec, go1), go1)
    assert reserved[hips].max() <= share * (1.0 + trajopt.TORQUE_TOLERANCE) + 0.03, reserved[hips]
    assert whole[hips].max() > share * (1.0 + trajopt.TORQUE_TOLERANCE) + 0.03, whole[hips]
    assert reserved[hips + 1].max() > share * (1.0 + trajopt.TORQUE_TOLERANCE) + 0.03, reserved[hips + 1]


def _plan_inertial_ratios(plan: Plan, robot: RobotParams) -> np.ndarray:
    """(12,) the plan's worst ``(|J^T f| + |I_j qdd_j|) / tau_max`` per joint over its stance legs: the statics at
    each interval's start knot (MuJoCo's Jacobians, the robot placed there) plus the joint's inertia (MuJoCo's
    mass-matrix diagonal at the stand keyframe) times its angle's second difference over the placed knots, at
    the knots inside a stance (the feet on the same footholds at the knots either side)."""
    sim = Simulation(plan.spec.terrain, plan.spec.physics.mu, robot=plan.spec.robot)
    inertia = _joint_inertia(sim.model, plan.spec.robot)
    rotation = rotation_function(plan.reference.euler_seq)
    K, dt = len(plan.forces_n), float(plan.spec.takeoff.dt_s)
    stance = np.abs(plan.forces_n).sum(axis=2) > 0.0                         # (K, 4)
    q, tau = np.zeros((K + 1, 3 * N_FEET)), np.zeros((K, 3 * N_FEET))
    for k in range(K + 1):
        x = plan.X[k]
        R = np.asarray(rotation(x[3:6]))
        feet = plan.feet_m[min(k, K - 1)].copy()
        for i in range(N_FEET):
            if not (stance[min(k, K - 1), i] or (k > 0 and stance[k - 1, i])):
                feet[i] = x[0:3] + R @ robot.foot_pos_stand_body_m[i]        # a swing foot: anywhere reachable
            elif k == K or (k > 0 and stance[k - 1, i] and not stance[k, i]):
                feet[i] = plan.feet_m[k - 1, i]                              # its stance ends here: still on it
        _, q[k] = sim.place(x[0:3], R, feet)
        if k < K:
            J = sim.foot_jacobians_world()
            for i in np.flatnonzero(stance[k]):
                tau[k, 3 * i:3 * i + 3] = J[i][:, 3 * i:3 * i + 3].T @ plan.forces_n[k, i]
    worst = np.zeros(3 * N_FEET)
    for k in range(1, K):
        qdd = (q[k + 1] - 2.0 * q[k] + q[k - 1]) / dt ** 2
        for i in np.flatnonzero(stance[k - 1] & stance[k] & (stance[k + 1] if k + 1 < K else stance[k])):
            j = slice(3 * i, 3 * i + 3)
            worst[j] = np.maximum(worst[j], (np.abs(tau[k, j]) + np.abs(inertia[j] * qdd[j])) / robot.torque_limit_nm[j])
    return worst


def _joint_inertia(model: mujoco.MjModel, desc) -> np.ndarray:
    """(12,) the leg joints' entries of the joint-space mass matrix's diagonal at the robot's stand keyframe."""
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, desc.stand_keyframe))
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    adr = [model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in desc.joint_names]
    return full[adr, adr]


def test_static_takeoff_keeps_each_joints_inertial_torque(robot: RobotParams) -> None:
    """A static takeoff's plan leaves each joint its inertial torque: the backflip's stance legs need at most their
    limits for the planned forces' statics and their joints' reflected inertia times their acceleration
    (independently: MuJoCo's Jacobians and mass matrix, the robot placed at the plan's knots), within the re-pose
    tolerance and 5 % for the legs' mass the SRB leaves out; planned without the reserve (no joint inertia)
    the knees need more."""
    spec = load_motion(bundled_motions()["backflip"])
    knees = np.arange(2, 3 * N_FEET, 3)
    kept = _plan_inertial_ratios(plan_motion(spec, robot), robot)
    whole = _plan_inertial_ratios(plan_motion(spec, dataclasses.replace(robot, joint_inertia_kgm2=None)), robot)
    assert kept.max() <= 1.0 + trajopt.TORQUE_TOLERANCE + 0.05, kept
    assert whole[knees].max() > kept[knees].max() + 0.05, (whole, kept)


def _plan_torque_ratio(plan: Plan, robot: RobotParams) -> float:
    """The plan's worst stance-leg torque fraction, each interval's forces at the robot placed at its start knot."""
    return float(_plan_joint_ratios(plan, robot).max())


def test_planned_forces_stay_within_the_motors_torque(robot: RobotParams) -> None:
    """The backflip's plan needs at most its joints' torque limits (MuJoCo's statics at the planned poses, within
    5 % for the legs' mass the SRB leaves out); planned without the legs' kinematics it needs more."""
    spec = load_motion(bundled_motions()["backflip"])
    bounded = _plan_torque_ratio(plan_motion(spec, robot), robot)
    unbounded = _plan_torque_ratio(plan_motion(spec, dataclasses.replace(robot, legs=None)), robot)
    assert bounded <= 1.05, bounded
    assert unbounded > 1.05, unbounded


def test_vboc_keeps_each_leg_within_its_torque_limits(robot: RobotParams,
                                                      bundled_plans: dict[str, Plan]) -> None:
    """With the measured joint angles VBOC's forces need no joint beyond its limit (MuJoCo's Jacobians, OSQP's
    tolerance aside), where without them the same large error asks for more."""
    plan = bundled_plans["forward_jump"]
    tr = plan.tracking
    k = int(0.8 * (len(tr.t_s) - 1) * tr.contact[:, 0].mean())    # late in the push, all feet down
    assert tr.contact[k].all()
    sim = Simulation(plan.spec.terrain, plan.spec.physics.mu, robot=plan.spec.robot)
    ms, _ = sim.place(tr.com_pos_m[k], tr.R[k], tr.feet_m[k])
    ctrl = VBOCController(plan)
    # Far behind the plan: 1.5 m/s slower upwards and forwards, pitching at 3 rad/s.
    base = dict(com_pos_world_m=tr.com_pos_m[k], R_world_body=tr.R[k],
                com_vel_world_mps=tr.com_vel_mps[k] - [1.5, 0.0, 1.5],
                omega_body_radps=tr.omega_body_radps[k] + [0.0, 3.0, 0.0],
                foot_pos_world_m=ms.foot_pos_world_m, foot_contact=np.ones(N_FEET, dtype=bool))
    t_s = k * tr.ctrl_dt_s
    free = ctrl.command(t_s, TrackingState(**base)).forces_world_n
    ctrl.reset()
    limited = ctrl.command(t_s, TrackingState(**base, joint_pos_rad=ms.joint_pos_rad,
                                              R_world_trunk=ms.R_world_body)).forces_world_n
    stance = np.ones(N_FEET, dtype=bool)
    assert _leg_torque_ratio(sim, robot, free, stance) > 1.1
    assert _leg_torque_ratio(sim, robot, limited, stance) <= 1.01
