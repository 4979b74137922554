"""The robot's named MuJoCo elements (trunk, joints, motors, feet, geoms), resolved once per compiled model."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from jumpcli.constants import N_FEET
from jumpcli.errors import InputError, SimulationError
from jumpcli.robots.description import RobotDescription

# Contact roles of geoms (RobotIds.contact_role); a foot geom's role is its leg's index.
CONTACT_TERRAIN: int = -3
CONTACT_NONE: int = -2
CONTACT_ROBOT: int = -1


def _index(ids: np.ndarray) -> "slice | np.ndarray":
    """``ids`` (1-d int array) as the equivalent slice when they are a contiguous ascending run (views, no
    copies, on the per-tick path), else the array itself (a robot file listing its legs in another order
    than the MJCF's)."""
    ids = np.asarray(ids, dtype=np.int64)
    if len(ids) and np.array_equal(ids, np.arange(ids[0], ids[0] + len(ids))):
        return slice(int(ids[0]), int(ids[0]) + len(ids))
    return ids


@dataclass(frozen=True, eq=False)
class RobotIds:
    """MuJoCo ids and addresses of the robot's named elements, resolved once per model.

    Joint-indexed arrays are (12,) in the robot file's joint order, foot-indexed ones (4,) in its leg order.
    """

    robot: RobotDescription
    trunk_body: int
    root_qpos_adr: int          # 7 entries: position (world), quaternion (w, x, y, z)
    root_dof_adr: int           # 6 entries: linear velocity (world), angular velocity (body)
    joint: np.ndarray
    joint_qpos_adr: np.ndarray
    joint_dof_adr: np.ndarray
    actuator: np.ndarray
    hip_joint: np.ndarray
    foot_geom: np.ndarray
    foot_body: np.ndarray
    foot_radius_m: float
    robot_geom: np.ndarray      # (ngeom,) bool: geom belongs to the robot
    terrain_geom: np.ndarray    # (ngeom,) bool: geom belongs to the world body
    stand_key: int
    # Per geom, as plain ints for the per-tick contact scan: CONTACT_TERRAIN, CONTACT_NONE,
    # CONTACT_ROBOT (a robot geom other than a foot) or the foot's leg index k.
    contact_role: tuple[int, ...]
    # The same runs as slices where contiguous (the per-tick code takes views through them), else arrays.
    joint_qpos_index: "slice | np.ndarray"
    joint_dof_index: "slice | np.ndarray"
    actuator_index: "slice | np.ndarray"

    @staticmethod
    def resolve(model: mujoco.MjModel, robot: RobotDescription) -> "RobotIds":
        src = robot.source

        def ident(obj: mujoco.mjtObj, name: str, field: str) -> int:
            i = mujoco.mj_name2id(model, obj, name)
            if i < 0:
                kind = obj.name.removeprefix("mjOBJ_").lower()
                raise InputError(f"{src}: {field}: {robot.mjcf_path.name} has no {kind} named {name!r}")
            return i

        trunk = ident(mujoco.mjtObj.mjOBJ_BODY, robot.trunk, "trunk")
        root = int(model.body_jntadr[trunk])
        if root < 0 or model.jnt_type[root] != mujoco.mjtJoint.mjJNT_FREE:
            raise InputError(f"{src}: trunk: body {robot.trunk!r} needs a free joint")
        joints, feet = [], []
        for k, leg in enumerate(robot.legs):
            for role, name in zip(("abduction", "hip", "knee"), leg.joints):
                j = ident(mujoco.mjtObj.mjOBJ_JOINT, name, f"legs[{k}].{role}")
                if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                    raise InputError(f"{src}: legs[{k}].{role}: joint {name!r} is not a hinge")
                joints.append(j)
            g = ident(mujoco.mjtObj.mjOBJ_GEOM, leg.foot, f"legs[{k}].foot")
            if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_SPHERE:
                raise InputError(f"{src}: legs[{k}].foot: geom {leg.foot!r} is not a sphere")
            if int(model.geom_bodyid[g]) != int(model.jnt_bodyid[joints[-1]]):
                raise InputError(f"{src}: legs[{k}].foot: geom {leg.foot!r} is not on the knee's body")
            feet.append(g)
        joints_arr = np.array(joints)
        # One torque motor per joint, gear 1, so that ctrl is the joint torque: the scene's (position
        # servos are swapped for such motors by build_scene_xml).
        actuators = []
        for j, name in zip(joints, robot.joint_names):
            drives = [a for a in range(model.nu) if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                      and int(model.actuator_trnid[a, 0]) == j]
            ok = (len(drives) == 1 and np.allclose(model.actuator_gear[drives[0], 0], 1.0)
                  and model.actuator_gaintype[drives[0]] == mujoco.mjtGain.mjGAIN_FIXED
                  and model.actuator_biastype[drives[0]] == mujoco.mjtBias.mjBIAS_NONE
                  and np.isclose(model.actuator_gainprm[drives[0], 0], 1.0))
            if not ok:
                raise InputError(f"{src}: actuators: joint {name!r} needs exactly one gear-1 torque motor "
                                 f"(found {len(drives)} actuators; `actuators: position` has its servos replaced)")
            actuators.append(drives[0])
        actuators_arr = np.array(actuators)
        foot_geom = np.array(feet)
        radii = model.geom_size[foot_geom, 0]
        if not np.allclose(radii, radii[0]):
            raise InputError(f"{src}: legs: the foot spheres must have one radius, got {radii.tolist()}")
        robot_geom = model.body_rootid[model.geom_bodyid] == trunk
        terrain_geom = model.geom_bodyid == 0
        role = np.where(terrain_geom, CONTACT_TERRAIN, np.where(robot_geom, CONTACT_ROBOT, CONTACT_NONE))
        role[foot_geom] = np.arange(N_FEET)
        joint_qpos_adr = model.jnt_qposadr[joints_arr].copy()
        joint_dof_adr = model.jnt_dofadr[joints_arr].copy()
        return RobotIds(
            robot=robot,
            trunk_body=trunk,
            root_qpos_adr=int(model.jnt_qposadr[root]),
            root_dof_adr=int(model.jnt_dofadr[root]),
            joint=joints_arr,
            joint_qpos_adr=joint_qpos_adr,
            joint_dof_adr=joint_dof_adr,
            actuator=actuators_arr,
            hip_joint=joints_arr[1::3].copy(),
            foot_geom=foot_geom,
            foot_body=model.geom_bodyid[foot_geom].copy(),
            foot_radius_m=float(radii[0]),
            robot_geom=robot_geom,
            terrain_geom=terrain_geom,
            stand_key=ident(mujoco.mjtObj.mjOBJ_KEY, robot.stand_keyframe, "stand_keyframe"),
            contact_role=tuple(int(r) for r in role),
            joint_qpos_index=_index(joint_qpos_adr),
            joint_dof_index=_index(joint_dof_adr),
            actuator_index=_index(actuators_arr),
        )


def all_finite(x: np.ndarray) -> bool:
    """Whether every entry of the float vector ``x`` is finite.

    ``x @ x`` is finite when every entry is (unless squares overflow, |x| > 1e154, which the
    entrywise check then settles): one C call instead of numpy's Python-level reductions.
    """
    return math.isfinite(x @ x) or bool(np.isfinite(x).all())


def as_slice(index: np.ndarray, what: str) -> slice:
    """``index`` (1-d int array) as the equivalent slice; SimulationError unless a contiguous ascending run."""
    out = _index(index)
    if not isinstance(out, slice):
        raise SimulationError(f"the {what} must have consecutive ids, got {np.asarray(index).tolist()}")
    return out


def contact_points_world(data: mujoco.MjData, ids: RobotIds) -> np.ndarray:
    """(4, 3) foot contact points, world frame, m: sphere centres lowered by the radius."""
    points = data.geom_xpos[ids.foot_geom]      # integer-array indexing: a copy
    points[:, 2] -= ids.foot_radius_m
    return points


def composite_inertia_world(model: mujoco.MjModel, data: mujoco.MjData, root_body: int) -> np.ndarray:
    """(3, 3) inertia of the tree under ``root_body`` about its COM, world axes, kg m^2.

    ``cinert`` holds each body's inertia about ``subtree_com`` of its tree's root, in world
    axes, packed (xx, yy, zz, xy, xz, yz, m c (3), m); summing the rotational parts over
    the tree is the composite rigid-body inertia about the whole robot's COM.
    """
    in_tree = model.body_rootid == root_body
    xx, yy, zz, xy, xz, yz = data.cinert[in_tree, :6].sum(axis=0)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
