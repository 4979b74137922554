"""The robot as MuJoCo measures it: :class:`jumpcli.robots.params.RobotParams` from the compiled model.

The measured facts are kept in the user cache (:mod:`jumpcli.cache`) under a key of everything they
follow from, so a process whose robot was measured before (by any process) imports no MuJoCo to
plan: MuJoCo and the scene modules are imported here only when a robot is measured.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from jumpcli import cache
from jumpcli.constants import N_FEET
from jumpcli.errors import InputError, SimulationError
from jumpcli.robots.params import RobotParams, params_from_record, params_record
from jumpcli.robots.description import RobotDescription, default_robot
from jumpcli.plan.terrain import Terrain
from jumpcli.robots.kinematics import LegGeometry

if TYPE_CHECKING:
    import mujoco

    from jumpcli.sim.ids import RobotIds

# The code a measurement depends on (its source is part of the cache key: an edit measures again).
_MEASURING_CODE: tuple[Path, ...] = tuple(
    Path(__file__).resolve().parents[1] / rel for rel in (
        "sim/measure.py", "sim/scene.py", "sim/ids.py", "sim/mjcf.py", "robots/params.py", "robots/kinematics.py",
        "robots/description.py", "plan/terrain.py", "constants.py"))
CACHE_KIND: str = "robot"


def leg_geometry(model: mujoco.MjModel, ids: RobotIds) -> LegGeometry:
    """The legs' :class:`jumpcli.robots.kinematics.LegGeometry`, read from the compiled model.

    The model must have the structure LegGeometry describes (checked: an InputError names the leg).
    """
    src = ids.robot.source
    abad_pos, lateral, l1, l2, signs, branch = [], [], [], [], [], []
    axes = model.jnt_axis[ids.joint].reshape(N_FEET, 3, 3)
    for k in range(N_FEET):
        j_abad, j_hip, j_knee = ids.joint[3 * k:3 * k + 3]
        abad_b, thigh_b, shank_b = (int(model.jnt_bodyid[j]) for j in (j_abad, j_hip, j_knee))
        thigh = model.body_pos[thigh_b]
        shank = model.body_pos[shank_b]
        foot = model.geom_pos[ids.foot_geom[k]]
        a0, a1, a2 = axes[k]
        ok = (np.allclose(np.abs(a0), [1, 0, 0]) and np.allclose(np.abs(a1), [0, 1, 0])
              and np.allclose(np.abs(a2), [0, 1, 0])
              and int(model.body_parentid[thigh_b]) == abad_b and int(model.body_parentid[shank_b]) == thigh_b
              and np.allclose(model.jnt_pos[[j_abad, j_hip, j_knee]], 0.0)
              and np.allclose(thigh[[0, 2]], 0.0) and abs(shank[0]) < 1e-12 and np.allclose(foot[:2], 0.0)
              and np.allclose(model.body_quat[[abad_b, thigh_b, shank_b]], [1, 0, 0, 0])
              and np.allclose(model.geom_quat[ids.foot_geom[k]], [1, 0, 0, 0])
              and int(model.body_parentid[abad_b]) == ids.trunk_body)
        if not ok:
            raise InputError(f"{src}: legs[{k}]: leg {ids.robot.legs[k].name} does not have the abduction-hip-knee "
                             "structure the leg kinematics assume (abduction about x on a child of the trunk, hip and "
                             "knee about y, the knee below the hip, the foot below the knee, bodies unrotated)")
        s = (1.0 if a0[0] > 0 else -1.0, 1.0 if a1[1] < 0 else -1.0, 1.0 if a2[1] < 0 else -1.0)
        knee_range = np.sort(s[2] * model.jnt_range[j_knee])
        if not (knee_range[0] > 0.0 or knee_range[1] < 0.0) or not model.jnt_limited[j_knee]:
            raise InputError(f"{src}: legs[{k}].knee: the knee's range {model.jnt_range[j_knee].tolist()} must lie "
                             "on one side of straight (0), the way the knee bends")
        signs.extend(s)
        branch.append(1.0 if knee_range[0] > 0.0 else -1.0)
        abad_pos.append(model.body_pos[abad_b].copy())
        lateral.append(float(thigh[1] + shank[1]))
        l1.append(float(-shank[2]))
        l2.append(float(-foot[2]))
    sign = np.array(signs)
    rng = model.jnt_range[ids.joint] * sign[:, None]
    return LegGeometry(abad_pos=np.array(abad_pos), lateral=np.array(lateral), l1=np.array(l1),
                        l2=np.array(l2), sign=sign, knee_branch=np.array(branch),
                        canonical_range=np.sort(rng, axis=1))


# --------------------------------------------------------------------------- measuring the robot


def _planted_motion(model: "mujoco.MjModel", data: "mujoco.MjData", ids: "RobotIds", contacts_world: np.ndarray):
    """The first-order motion of the robot at the pose of ``data`` with every foot held at ``contacts_world``
    (4, 3): a function of the free joint's velocity ``base_vel`` (6,: world linear, body angular) giving the joint
    rates (nv,) with the feet held (each contact point's Jacobian), the whole robot's angular velocity about the
    trunk's x (``I_c^-1 L_c``: the centroidal momentum of
    :meth:`jumpcli.sim.simulation.Simulation.centroidal_angular_velocity_body`) and the COM's velocity (world)."""
    import mujoco

    from jumpcli.sim.ids import composite_inertia_world

    trunk, nv = ids.trunk_body, model.nv
    rot = data.xmat[trunk].reshape(3, 3).copy()
    base = ids.root_dof_adr + np.arange(6)
    jac = np.zeros((3, nv))
    legs_jac = []
    for k in range(N_FEET):
        mujoco.mj_jac(model, data, jac, None, contacts_world[k], int(ids.foot_body[k]))
        legs_jac.append(jac.copy())
    work = mujoco.MjData(model)
    work.qpos[:] = data.qpos

    def motion(base_vel: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        qvel = np.zeros(nv)
        qvel[base] = base_vel
        for k in range(N_FEET):
            dofs = ids.joint_dof_adr[3 * k:3 * k + 3]
            qvel[dofs] = np.linalg.solve(legs_jac[k][:, dofs], -legs_jac[k][:, base] @ base_vel)
        work.qvel[:] = qvel
        mujoco.mj_forward(model, work)
        mujoco.mj_subtreeVel(model, work)
        omega_c = np.linalg.solve(composite_inertia_world(model, work, trunk), work.subtree_angmom[trunk])
        return qvel, float(rot[:, 0] @ omega_c), work.subtree_linvel[trunk].copy()

    return motion


def _side_and_roll(rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The free joint's velocities (6,) of the trunk moving along its own y at 1 m/s (world linear velocity) and of
    its rolling about its own x at 1 rad/s (body angular velocity), for the trunk's rotation ``rot`` (3, 3)."""
    side = np.zeros(6)
    side[0:3] = rot[:, 1]
    roll = np.zeros(6)
    roll[3] = 1.0
    return side, roll


def abduction_per_lean(model: "mujoco.MjModel", data: "mujoco.MjData", ids: "RobotIds",
                       contacts_world: np.ndarray, hips_body: np.ndarray) -> np.ndarray:
    """(4,) per leg, how far its abduction joint turns per radian its leg leans sideways in the single rigid
    body's frame, with the feet planted and the whole robot not turning, at the pose of ``data`` (signed, the
    joint's own sense; rad/rad).

    The planner's single rigid body moves its hips with the COM: pushed sideways over planted feet, each leg
    leans by the angle of its hip-to-foot line about the body's x. The robot's trunk does not stay level meanwhile:
    the legs (a quarter to a half of the mass) swing with their feet as pivots, and for the whole robot's angular
    momentum to stay that of the plan (VBOC tracks it) the trunk rolls the other way, so that the abduction joints,
    between the two, turn by more than the lean. The first-order ratio: a sideways trunk velocity and a roll rate,
    each leg's joint rates from its foot held (:func:`_planted_motion`), the roll rate that leaves the whole
    robot's angular velocity about x at zero, and each abduction rate over the
    rate its leg leans at in the SRB (its hip carried by the COM's velocity, the body not turning).
    """
    trunk = ids.trunk_body
    rot = data.xmat[trunk].reshape(3, 3).copy()
    motion = _planted_motion(model, data, ids, contacts_world)
    side, roll = _side_and_roll(rot)
    _, w_side, _ = motion(side)
    _, w_roll, _ = motion(roll)
    qvel, _, com_vel = motion(side - (w_side / w_roll) * roll)
    out = np.zeros(N_FEET)
    for k in range(N_FEET):
        e = (contacts_world[k] - data.subtree_com[trunk]) @ rot - hips_body[k]      # hip to foot, body frame
        e_dot = -(com_vel @ rot)                                                   # the SRB's hip moves with the COM
        lean_rate = (e_dot[1] * -e[2] + e[1] * e_dot[2]) / (e[1] ** 2 + e[2] ** 2)   # d/dt atan2(e_y, -e_z)
        out[k] = qvel[ids.joint_dof_adr[3 * k]] / lean_rate
    return out


def abduction_per_roll(model: "mujoco.MjModel", data: "mujoco.MjData", ids: "RobotIds",
                       contacts_world: np.ndarray) -> np.ndarray:
    """(4,) per leg, how far its abduction joint turns per radian the whole robot rolls (about the trunk's x, the
    single rigid body's roll) with the feet planted and the COM still, at the pose of ``data`` (signed, the
    joint's own sense; rad/rad).

    A barrel roll's takeoff turns the whole robot over its planted feet. Its legs do not turn with it (their feet
    are held), so the trunk carries the robot's angular momentum nearly alone and rolls by several times the
    single rigid body's angle (a Go1 3.1 times, a Mini Cheetah 2.1 times), and its abduction joints turn by
    as much. The first-order ratio: a sideways trunk velocity and a roll rate (:func:`_planted_motion`) that
    move the COM by nothing along the trunk's y and turn the whole robot at 1 rad/s about x, and each
    abduction joint's rate then.
    """
    rot = data.xmat[ids.trunk_body].reshape(3, 3).copy()
    motion = _planted_motion(model, data, ids, contacts_world)
    side, roll = _side_and_roll(rot)
    _, w_side, v_side = motion(side)
    _, w_roll, v_roll = motion(roll)
    a, b = np.linalg.solve(np.array([[w_side, w_roll], [v_side @ rot[:, 1], v_roll @ rot[:, 1]]]), [1.0, 0.0])
    qvel, _, _ = motion(a * side + b * roll)
    return qvel[ids.joint_dof_adr[0::3]].copy()


def flight_roll_per_abduction(model: "mujoco.MjModel", data: "mujoco.MjData", ids: "RobotIds",
                              sense: np.ndarray) -> float:
    """How far the trunk rolls (about its x, rad) per radian every abduction joint turns, all swinging their
    feet the same way sideways (``sense`` (4,): each joint's sense of its leg's lean, +1 or -1), with the robot in
    the air and its angular momentum about its COM held at zero, at the pose of ``data`` (negative: the trunk
    turns against the legs).

    In flight the legs reach sideways only by turning the trunk the other way: a Go1's trunk rolls back 0.63 rad
    per radian of abduction (its legs turn 0.37 in the world), a Mini Cheetah's 0.51. The first-order ratio: the
    joints' rates and the trunk's roll rate for which the whole robot's angular momentum about x is zero.
    """
    import mujoco

    trunk, nv = ids.trunk_body, model.nv
    work = mujoco.MjData(model)
    work.qpos[:] = data.qpos

    def angmom_x(qvel: np.ndarray) -> float:
        work.qvel[:] = qvel
        mujoco.mj_forward(model, work)
        mujoco.mj_subtreeVel(model, work)
        return float(data.xmat[trunk].reshape(3, 3)[:, 0] @ work.subtree_angmom[trunk])

    swing = np.zeros(nv)
    swing[ids.joint_dof_adr[0::3]] = sense
    roll = np.zeros(nv)
    roll[ids.root_dof_adr + 3] = 1.0        # the trunk rolling about its own x (body angular velocity)
    return -angmom_x(swing) / angmom_x(roll)


def measure_robot(robot: RobotDescription | None = None) -> RobotParams:
    """What MuJoCo measures on ``robot`` (default: the bundled Mini Cheetah) at its stand keyframe.

    Measured on the robot's scene on flat ground (its servos already swapped for torque motors):
    masses and inertias from the bodies; positions from forward kinematics at the stand keyframe
    (hip = the hip joint's anchor; contact points the feet's sphere bottoms); body-frame vectors
    relative to the whole robot's COM, in trunk axes; link lengths from the leg structure of
    :class:`LegGeometry`; torque limits from the motors; each leg's reflected inertia about its
    hip axis (the joint-space mass matrix's hip entry, trunk held) and each leg joint's about its own axis (the
    matrix's diagonal there); each leg's vertical force bound,
    ``min_j tau_max,j / |(J^T e_z)_j|`` over its joints, at the stand pose and in the static jump's
    crouch (the trunk lowered by :data:`jumpcli.robots.params.CROUCH_FRACTION` of the leg, the feet where they
    stand); the trunk's collision box and the robot's reach ahead of its COM. The rules of
    :class:`jumpcli.robots.params.RobotParams` take it from there.

    Raises:
        InputError: the robot file and its MJCF do not agree (a name missing, a leg of another
            structure, unequal feet, asymmetric torque limits, legs not one at each corner).
    """
    import mujoco

    from jumpcli.sim.ids import RobotIds, composite_inertia_world, contact_points_world
    from jumpcli.sim.scene import (DEFAULT_FRICTION_MU, build_scene_xml, check_model_numbers, compile_scene_xml,
                                   mjcf_error, trunk_collision_box_m)

    desc = robot or default_robot()
    try:
        model = compile_scene_xml(build_scene_xml(Terrain(), DEFAULT_FRICTION_MU, robot=desc))
    except SimulationError as exc:   # on flat ground with no terrain: the robot's MJCF is what MuJoCo refused
        raise mjcf_error(desc, exc.__cause__ or exc) from None
    check_model_numbers(model, desc)
    ids = RobotIds.resolve(model, desc)
    legs = leg_geometry(model, ids)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, ids.stand_key)
    mujoco.mj_forward(model, data)

    trunk = ids.trunk_body
    rot_world_trunk = data.xmat[trunk].reshape(3, 3)
    com_world = data.subtree_com[trunk].copy()
    inertia_world = composite_inertia_world(model, data, trunk)
    contacts_world = contact_points_world(data, ids)
    ground_z = float(contacts_world[:, 2].min())   # the lowest contact point is the ground when the feet touch it

    def to_body(points_world: np.ndarray) -> np.ndarray:
        return (points_world - com_world) @ rot_world_trunk

    if not np.all(model.jnt_limited[ids.joint]):
        raise InputError(f"{desc.source}: legs: every leg joint needs a range (limited)")
    limits = model.actuator_ctrlrange[ids.actuator].copy()
    forced = model.actuator_forcelimited[ids.actuator].astype(bool)
    limits[forced, 0] = np.maximum(limits[forced, 0], model.actuator_forcerange[ids.actuator][forced, 0])
    limits[forced, 1] = np.minimum(limits[forced, 1], model.actuator_forcerange[ids.actuator][forced, 1])
    if not (np.all(model.actuator_ctrllimited[ids.actuator]) and np.allclose(limits[:, 0], -limits[:, 1])
            and np.all(limits[:, 1] > 0)):
        raise InputError(f"{desc.source}: actuators: every motor needs a symmetric torque limit, got {limits.tolist()}")
    hips = to_body(data.xanchor[ids.hip_joint])
    front, left = hips[:, 0] > 0.0, hips[:, 1] > 0.0
    if sorted(zip(front.tolist(), left.tolist())) != [(False, False), (False, True), (True, False), (True, True)]:
        raise InputError(f"{desc.source}: legs: the hips must be one at each corner of the trunk "
                         f"(front/hind by x, left/right by y), got {np.round(hips[:, :2], 3).tolist()}")

    full_m = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full_m)
    leg_inertia = full_m[ids.joint_dof_adr[1::3], ids.joint_dof_adr[1::3]]
    joint_inertia = full_m[ids.joint_dof_adr, ids.joint_dof_adr]
    jac = np.zeros((3, model.nv))

    def force_bound(d: mujoco.MjData, contacts: np.ndarray) -> list[float]:
        """Per leg, the largest vertical ground force its torque limits hold in the pose of ``d``."""
        out = []
        for k in range(N_FEET):
            mujoco.mj_jac(model, d, jac, None, contacts[k], int(ids.foot_body[k]))
            lever = np.abs(jac[2, ids.joint_dof_adr[3 * k:3 * k + 3]])
            out.append(float(np.min(limits[3 * k:3 * k + 3, 1] / np.maximum(lever, 1e-9))))
        return out

    bound_stand = force_bound(data, contacts_world)
    # The static jump's crouch (jumpcli.robots.params.CROUCH_FRACTION of the leg): the trunk lowered, the feet where
    # they stand; the push starts there, with the knees most flexed.
    from jumpcli.robots.params import CROUCH_FRACTION

    crouch_m = CROUCH_FRACTION * float(np.mean(legs.l1 + legs.l2))
    centres_trunk = (data.geom_xpos[ids.foot_geom] - data.xpos[trunk]) @ rot_world_trunk + [0.0, 0.0, crouch_m]
    q_crouch, reached = legs.inverse(centres_trunk)
    if not reached.all():
        raise InputError(f"{desc.source}: legs: the legs cannot crouch {crouch_m:.3f} m from the stand pose "
                         "within their joint ranges")
    crouched = mujoco.MjData(model)
    crouched.qpos[:] = data.qpos
    crouched.qpos[ids.joint_qpos_adr] = q_crouch
    crouched.qpos[ids.root_qpos_adr + 2] -= crouch_m
    mujoco.mj_kinematics(model, crouched)
    mujoco.mj_comPos(model, crouched)
    bound_crouch = force_bound(crouched, contact_points_world(crouched, ids))

    # The trunk's collision geoms' bounding box, trunk frame (the payload's box scales from it).
    box = trunk_collision_box_m(model, trunk)
    # The robot's front at the stand pose: the furthest forward corner of its collision geoms' boxes, the feet's
    # aside (ahead of the hips at the stand pose, they are the front of both bundled robots; a takeoff keeps its
    # feet short of an obstacle by their own footholds, jumpcli.run.running).
    front = -np.inf
    colliding = ids.robot_geom & ((model.geom_contype != 0) | (model.geom_conaffinity != 0))
    colliding[ids.foot_geom] = False
    for g in np.flatnonzero(colliding):
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half + centre
        pts = corners @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        front = max(front, float(((pts - com_world) @ rot_world_trunk)[:, 0].max()))

    stand_q = model.key_qpos[ids.stand_key, ids.joint_qpos_adr].copy()
    per_lean = abduction_per_lean(model, data, ids, contacts_world, hips)
    return RobotParams(
        name=desc.name,
        mjcf_sha256=desc.mjcf_sha256,
        leg_names=desc.leg_names,
        joint_names=desc.joint_names,
        mass_kg=float(model.body_mass[model.body_rootid == trunk].sum()),
        inertia_body_kgm2=rot_world_trunk.T @ inertia_world @ rot_world_trunk,
        com_in_trunk_m=rot_world_trunk.T @ (com_world - data.xpos[trunk]),
        hip_pos_body_m=hips,
        foot_pos_stand_body_m=to_body(contacts_world),
        com_height_stand_m=float(com_world[2] - ground_z),
        hip_height_stand_m=float(np.mean(data.xanchor[ids.hip_joint, 2]) - ground_z),
        thigh_length_m=legs.l1,
        shank_length_m=legs.l2,
        knee_lateral_m=np.array([float(model.body_pos[int(model.jnt_bodyid[j]), 1]) for j in ids.joint[2::3]]),
        foot_radius_m=ids.foot_radius_m,
        torque_limit_nm=limits[:, 1],
        joint_range_rad=model.jnt_range[ids.joint].copy(),
        stand_joint_pos_rad=stand_q,
        leg_inertia_kgm2=leg_inertia,
        joint_inertia_kgm2=joint_inertia,
        stand_leg_length_m=np.linalg.norm(contacts_world - data.xanchor[ids.hip_joint], axis=1),
        force_bound_n=np.array(bound_stand),
        force_bound_crouch_n=np.array(bound_crouch),
        trunk_box_m=box,  # type: ignore[arg-type]
        front_extent_m=front if math.isfinite(front) else 0.0,
        legs=legs,
        abduction_per_lean=per_lean,
        abduction_per_roll=abduction_per_roll(model, data, ids, contacts_world),
        flight_roll_per_abduction=flight_roll_per_abduction(model, data, ids, np.where(per_lean < 0.0, -1.0, 1.0)),
    )


# Measured robots, by what their measurement depends on: the MJCF (its path and hash) and the robot file's names.
_MEASURED: dict[tuple, RobotParams] = {}


def robot_params(robot: object | None = None) -> RobotParams:
    """The :class:`RobotParams` of a :class:`jumpcli.robots.description.RobotDescription` (None: the default
    robot), measured once per process and robot (an edited MJCF, of another hash, is measured again),
    and read from the user cache when a process measured it before (:func:`cache_key`)."""
    desc = default_robot() if robot is None else robot
    key = (desc.mjcf_path, desc.mjcf_sha256, desc.trunk, desc.actuators, desc.servo_damping,  # type: ignore[attr-defined]
           desc.stand_keyframe, desc.legs)  # type: ignore[attr-defined]
    if key not in _MEASURED:
        _MEASURED[key] = _cached_or_measured(desc)  # type: ignore[arg-type]
    return _MEASURED[key]


def cache_key(desc: RobotDescription) -> str:
    """The user-cache key of ``desc``'s measurement: its robot file's fields, the bytes of its MJCF, of every
    file that includes and every asset it names, the source of the measuring code, and the versions of
    jumpcli and MuJoCo (:func:`jumpcli.cache.digest`). Raises InputError if the MJCF cannot be read."""
    from jumpcli.sim.mjcf import mjcf_inputs

    fields = {k: v for k, v in desc.record().items() if k not in ("file", "bundled", "mjcf_sha256")}
    return cache.digest(CACHE_KIND, [*mjcf_inputs(desc.mjcf_path, desc.source), *_MEASURING_CODE],
                        extra=(json.dumps(fields, sort_keys=True), cache.package_version("mujoco")))


def _cached_or_measured(desc: RobotDescription) -> RobotParams:
    """The cached measurement of ``desc`` if there is a readable one, else :func:`measure_robot` (then stored)."""
    key = cache_key(desc)
    record = cache.load_entry(CACHE_KIND, key)
    if record is not None:
        try:
            return params_from_record(record)
        except (KeyError, TypeError, ValueError):
            pass                                    # unreadable: measured again and rewritten
    params = measure_robot(desc)
    cache.store_entry(CACHE_KIND, key, params_record(params))
    return params


def mini_cheetah() -> RobotParams:
    """The bundled Mini Cheetah's parameters (the default robot)."""
    from jumpcli.robots.description import resolve_robot

    return robot_params(resolve_robot("mini_cheetah"))
