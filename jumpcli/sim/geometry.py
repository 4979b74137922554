"""The robot's geoms and body poses for drawing it (what jumpcli.report.recording needs without importing
mujoco): each geom in its body's frame, the world poses of those bodies along a qpos trajectory, joint limits."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from jumpcli.errors import InputError, SimulationError
from jumpcli.robots.description import RobotDescription, default_robot
from jumpcli.plan.terrain import Terrain
from jumpcli.sim.scene import DEFAULT_FRICTION_MU
from jumpcli.sim.scene import build_scene_xml, compile_scene_xml
from jumpcli.sim.ids import RobotIds

_GEOM_KINDS: dict[int, str] = {
    int(mujoco.mjtGeom.mjGEOM_BOX): "box",
    int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere",
    int(mujoco.mjtGeom.mjGEOM_CAPSULE): "capsule",
    int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
    int(mujoco.mjtGeom.mjGEOM_ELLIPSOID): "ellipsoid",
    int(mujoco.mjtGeom.mjGEOM_MESH): "mesh",
}


@dataclass(frozen=True, eq=False)
class GeomSpec:
    """One geom of the robot's MJCF, expressed in the frame of the body that carries it.

    Attributes:
        name: the geom's MJCF name, or ``"<body>_geom<i>"`` (its i-th geom) when it has none.
        body: name of the body carrying it.
        kind: ``"box"``, ``"sphere"``, ``"capsule"``, ``"cylinder"``, ``"ellipsoid"`` or ``"mesh"``.
        size: MuJoCo's size, m: box half-sides; sphere radius first; capsule and cylinder
            (radius, half-length along the geom's local z); ellipsoid semi-axes; unused for a mesh.
        pos_m: (3,) geom centre in the body frame, m (the compiled one: MuJoCo moves a mesh geom's
            frame to its mesh's centre and principal axes).
        quat_wxyz: (4,) geom orientation in the body frame, MuJoCo's (w, x, y, z) order.
        rgba: (4,) colour, each in [0, 1].
        mesh_vertices_m: a mesh's (V, 3) vertices in the geom frame, m (MuJoCo's compiled ones); else None.
        mesh_faces: a mesh's (F, 3) triangles, indices into its vertices; else None.
    """

    name: str
    body: str
    kind: str
    size: tuple[float, float, float]
    pos_m: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]
    mesh_vertices_m: np.ndarray | None = None
    mesh_faces: np.ndarray | None = None


def _scene_model(scene_xml: str | None, robot: RobotDescription | None) -> mujoco.MjModel:
    """A complete scene given as MJCF text (a rollout's ``scene_mjcf``), or the robot's own on flat ground."""
    return compile_scene_xml(scene_xml if scene_xml is not None
                             else build_scene_xml(Terrain(), DEFAULT_FRICTION_MU, robot=robot))


def robot_geoms(scene_xml: str | None = None, *, robot: RobotDescription | None = None) -> tuple[GeomSpec, ...]:
    """Every geom of the robot, in model order, body frame: of the robot's scene (default the bundled
    Mini Cheetah), or of the scene ``scene_xml`` (e.g. a rollout's ``scene_mjcf``: its robot as
    simulated, a payload's box included; the terrain, the world body's geoms, left out).

    Raises:
        SimulationError: the MJCF does not compile or has a geom type other than box, sphere,
            capsule, cylinder, ellipsoid or mesh (a plane, a height field).
    """
    model = _scene_model(scene_xml, robot)
    specs = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0:
            continue
        kind = _GEOM_KINDS.get(int(model.geom_type[g]))
        if kind is None:
            raise SimulationError(f"geom {g} has type {int(model.geom_type[g])}, which recordings cannot draw")
        body_id = int(model.geom_bodyid[g])
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body_id)
        # An unnamed geom: by its place in its body, the same in the robot MJCF and in any scene.
        name = (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
                or f"{body}_geom{g - int(model.body_geomadr[body_id])}")
        vertices = faces = None
        if kind == "mesh":
            mesh = int(model.geom_dataid[g])
            v0, nv = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
            f0, nf = int(model.mesh_faceadr[mesh]), int(model.mesh_facenum[mesh])
            vertices = model.mesh_vert[v0:v0 + nv].astype(float).copy()
            faces = model.mesh_face[f0:f0 + nf].astype(np.int64).copy()
        specs.append(GeomSpec(
            name=name, body=body, kind=kind,
            size=tuple(float(v) for v in model.geom_size[g]),
            pos_m=tuple(float(v) for v in model.geom_pos[g]),
            quat_wxyz=tuple(float(v) for v in model.geom_quat[g]),
            rgba=tuple(float(v) for v in model.geom_rgba[g]),
            mesh_vertices_m=vertices, mesh_faces=faces,
        ))
    return tuple(specs)


def body_poses(qpos_traj: np.ndarray, body_names: "tuple[str, ...] | list[str]",
               scene_xml: str | None = None, *, robot: RobotDescription | None = None) -> np.ndarray:
    """World poses of the named robot bodies along a qpos trajectory (forward kinematics).

    Args:
        qpos_traj: (T, nq) generalised positions of the robot model (free joint: position m
            and quaternion w, x, y, z; then the joint angles, rad), e.g. a rollout's qpos.
        body_names: bodies of the scene, e.g. the ``body`` of :func:`robot_geoms`.
        scene_xml: the scene the trajectory ran in (a rollout's ``scene_mjcf``); None: ``robot``'s own.

    Returns:
        (T, len(body_names), 7): body-frame origin in the world, m, then the body-to-world
        quaternion (w, x, y, z).

    Raises:
        InputError: ``qpos_traj`` is not (T, nq) or a body name is unknown.
    """
    model = _scene_model(scene_xml, robot)
    qpos = np.asarray(qpos_traj, dtype=float)
    if qpos.ndim != 2 or qpos.shape[1] != model.nq:
        raise InputError(f"qpos trajectory must be (T, {model.nq}), got {qpos.shape}")
    ids = []
    for name in body_names:
        body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if body_id < 0:
            raise InputError(f"the scene has no body named {name!r}")
        ids.append(body_id)
    data = mujoco.MjData(model)
    poses = np.empty((qpos.shape[0], len(ids), 7))
    for t in range(qpos.shape[0]):
        data.qpos[:] = qpos[t]
        mujoco.mj_kinematics(model, data)
        poses[t, :, :3] = data.xpos[ids]
        poses[t, :, 3:] = data.xquat[ids]
    return poses


@dataclass(frozen=True, eq=False)
class JointLimits:
    """The robot's joint limits as its scene states them, per joint in the robot file's joint order.

    Attributes:
        angle_rad: (12, 2) lower and upper joint angle (``jnt_range``), rad.
        torque_nm: (12, 2) lower and upper motor torque (``actuator_ctrlrange`` within
            ``actuator_forcerange``; gear 1), N m.
        qpos_adr, dof_adr: (12,) each joint's index in ``qpos`` and in ``qvel``.

    The MJCF states no joint velocity limit.
    """

    angle_rad: np.ndarray
    torque_nm: np.ndarray
    qpos_adr: np.ndarray
    dof_adr: np.ndarray


def joint_limits(scene_xml: str | None = None, *, robot: RobotDescription | None = None) -> JointLimits:
    """The :class:`JointLimits` of ``robot``'s scene (default the bundled Mini Cheetah), or of the scene
    ``scene_xml`` (a rollout's ``scene_mjcf``; ``robot`` the robot it simulated).

    Raises:
        SimulationError: the MJCF does not compile, or a joint or motor is missing or unlimited.
    """
    model = _scene_model(scene_xml, robot)
    ids = RobotIds.resolve(model, robot or default_robot())
    if not np.all(model.jnt_limited[ids.joint]) or not np.all(model.actuator_ctrllimited[ids.actuator]):
        raise SimulationError("every joint and motor must be limited")
    torque = model.actuator_ctrlrange[ids.actuator].copy()
    forced = model.actuator_forcelimited[ids.actuator].astype(bool)
    force = model.actuator_forcerange[ids.actuator]
    torque[forced, 0] = np.maximum(torque[forced, 0], force[forced, 0])
    torque[forced, 1] = np.minimum(torque[forced, 1], force[forced, 1])
    return JointLimits(angle_rad=model.jnt_range[ids.joint].copy(), torque_nm=torque,
                       qpos_adr=ids.joint_qpos_adr.copy(), dof_adr=ids.joint_dof_adr.copy())
