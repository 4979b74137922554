"""MuJoCo: the robot model, the terrain scene and the simulation primitives.

This is the only module of jumpcli that imports :mod:`mujoco`. It owns

- the robot's MJCF (:data:`MJCF_PATH`) and the scene builder that adds the terrain
  (:func:`build_scene_xml`, :func:`load_scene`, :func:`load_model`);
- the lumped robot parameters the planner uses, computed from the MJCF
  (:func:`robot_params_from_mjcf`);
- :class:`Simulation`, a thin wrapper around ``MjModel``/``MjData`` with what a tracking
  controller needs: reset on the terrain, torque steps, a measured state, foot Jacobians,
  contact forces and inverse dynamics.

Conventions: world frame z up, SI units, angles in radians. The body frame is the trunk's
(x forward, y left, z up). Per-foot arrays follow :data:`jumpcli.constants.FEET` and (12,)
joint arrays follow :data:`jumpcli.constants.JOINT_NAMES`. A foot's *contact point* is the
bottom of its sphere, ``foot_radius_m`` below the sphere centre along world z: the point
touching horizontal ground, which is all the terrain here has (flat ground, box tops).
Forces are those the ground applies ON the robot.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from jumpcli.constants import CTRL_DT_S, FEET, JOINT_NAMES, JOINTS_PER_LEG, N_FEET, N_JOINTS
from jumpcli.errors import InputError, SimulationError
from jumpcli.robot import RobotParams
from jumpcli.terrain import GAP_DEPTH_M, Terrain

__all__ = [
    "DEFAULT_FRICTION_MU",
    "MJCF_PATH",
    "PLANNER_KNEE_MIN_RAD",
    "MeasuredState",
    "Simulation",
    "build_scene_xml",
    "load_model",
    "load_scene",
    "robot_params_from_mjcf",
]

MJCF_PATH: Path = Path(__file__).resolve().parent / "model" / "mini_cheetah.xml"
STAND_KEYFRAME: str = "stand"
TRUNK_BODY: str = "trunk"
FOOT_SITES: tuple[str, ...] = tuple(f"{leg}_foot" for leg in FEET)
"""Sites at the foot sphere centres; the foot collision geoms carry the same names."""
FOOT_GEOMS: tuple[str, ...] = FOOT_SITES
HIP_JOINTS: tuple[str, ...] = tuple(f"{leg}_hip" for leg in FEET)

# Planner knee bound. A nearly straight leg cannot deliver force: as the leg extends the
# knee's lever arm vanishes, the joint accelerates into its 0.3 rad stop and the push ends
# early (method.md: l_max 0.36 m leaned on a straight leg; 0.30 m halved the landing error).
# 1.45 rad (83 deg) is the knee flexion that method.md's 0.30 m means for a point foot
# 0.195 m below the knee (about 1.47 rad), rounded towards straighter. With this model's
# sphere foot it gives leg_reach_max_m = 0.322 m, 2.1 cm longer than the stand leg.
PLANNER_KNEE_MIN_RAD: float = 1.45

# Ground friction for load_model(): between MIT's simulator (0.5) and the paper's 1.5.
DEFAULT_FRICTION_MU: float = 1.0
# Half side of the ground plane's slabs when gaps cut it: far beyond any motion.
GROUND_HALF_EXTENT_M: float = 50.0
# Terrain geoms: collide with robot geoms only (robot: contype 1, conaffinity 0); priority 1
# makes their friction and condim the contact's, so friction_mu is what the robot gets.
_TERRAIN_GEOM_ATTRS: str = 'contype="0" conaffinity="1" condim="3" priority="1"'
# MuJoCo's default torsional and rolling friction (condim 3 uses neither).
_TORSION_ROLL_FRICTION: str = "0.005 0.0001"
_DIVERGENCE_WARNINGS: tuple[mujoco.mjtWarning, ...] = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)


# --------------------------------------------------------------------------- scene


def _fmt(x: float) -> str:
    return f"{x:.9g}"


def _vec(v: "np.ndarray | tuple[float, ...] | list[float]") -> str:
    return " ".join(_fmt(float(c)) for c in v)


def _merged_gap_intervals(terrain: Terrain) -> list[tuple[float, float]]:
    """Gap strips as sorted, disjoint x intervals (overlapping gaps merged)."""
    merged: list[tuple[float, float]] = []
    for gap in sorted(terrain.gaps, key=lambda g: g.x_min_m):
        if merged and gap.x_min_m <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], gap.x_max_m))
        else:
            merged.append((gap.x_min_m, gap.x_max_m))
    return merged


def _ground_geoms_xml(terrain: Terrain, friction: str) -> list[str]:
    """The ground: one plane at z = 0, or with gaps a plane at -GAP_DEPTH_M plus slabs.

    Each slab is a box from z = -GAP_DEPTH_M to 0 covering one x interval between gaps,
    across the whole width; gap strips have no slab, so a foot over them drops to the plane.
    """
    attrs = f'{_TERRAIN_GEOM_ATTRS} friction="{friction}" rgba="0.5 0.55 0.5 1"'
    intervals = _merged_gap_intervals(terrain)
    if not intervals:
        return [f'<geom name="ground" type="plane" size="0 0 0.05" {attrs}/>']
    geoms = [f'<geom name="ground" type="plane" size="0 0 0.05" pos="0 0 {_fmt(-GAP_DEPTH_M)}" {attrs}/>']
    edges = [-GROUND_HALF_EXTENT_M]
    for lo, hi in intervals:
        edges.extend((lo, hi))
    edges.append(GROUND_HALF_EXTENT_M)
    for k in range(0, len(edges), 2):
        x_lo, x_hi = edges[k], edges[k + 1]
        if x_hi <= x_lo:
            continue
        centre = (0.5 * (x_lo + x_hi), 0.0, -0.5 * GAP_DEPTH_M)
        half = (0.5 * (x_hi - x_lo), GROUND_HALF_EXTENT_M, 0.5 * GAP_DEPTH_M)
        geoms.append(f'<geom name="ground_slab_{k // 2}" type="box" pos="{_vec(centre)}" '
                     f'size="{_vec(half)}" {attrs}/>')
    return geoms


def build_scene_xml(terrain: Terrain, friction_mu: float) -> str:
    """A complete MJCF scene: the robot (``<include>`` of :data:`MJCF_PATH`) plus the terrain.

    The ground is a plane at z = 0 when there are no gaps; with gaps it is a plane at
    ``z = -GAP_DEPTH_M`` under slabs whose tops are at z = 0 everywhere except the gap
    strips. Every :class:`~jumpcli.terrain.TerrainBox` becomes a static box. All terrain
    geoms use Coulomb friction ``friction_mu`` (condim 3).

    Args:
        terrain: ground, gaps and boxes, world frame.
        friction_mu: ground friction coefficient, > 0.

    Raises:
        InputError: ``friction_mu`` is not a positive finite number.
    """
    if not (math.isfinite(friction_mu) and friction_mu > 0):
        raise InputError(f"friction_mu must be a positive number, got {friction_mu!r}")
    friction = f"{_fmt(friction_mu)} {_TORSION_ROLL_FRICTION}"
    geoms = _ground_geoms_xml(terrain, friction)
    for i, box in enumerate(terrain.boxes):
        lo, hi = np.asarray(box.min_m, float), np.asarray(box.max_m, float)
        name = html.escape(f"terrain_box_{i}_{box.name}", quote=True)
        geoms.append(f'<geom name="{name}" type="box" pos="{_vec(0.5 * (lo + hi))}" '
                     f'size="{_vec(0.5 * (hi - lo))}" {_TERRAIN_GEOM_ATTRS} friction="{friction}" '
                     f'rgba="0.6 0.45 0.3 1"/>')
    body = "\n    ".join(geoms)
    return f"""<mujoco model="mini_cheetah_scene">
  <include file="{html.escape(str(MJCF_PATH), quote=True)}"/>
  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    {body}
  </worldbody>
</mujoco>
"""


def load_scene(terrain: Terrain, friction_mu: float) -> mujoco.MjModel:
    """Compile :func:`build_scene_xml` into a model. Raises SimulationError if MuJoCo rejects it."""
    xml = build_scene_xml(terrain, friction_mu)
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise SimulationError(f"{MJCF_PATH}: MuJoCo could not compile the scene: {exc}") from exc


def load_model(friction_mu: float = DEFAULT_FRICTION_MU) -> mujoco.MjModel:
    """The robot on flat ground at z = 0 with friction ``friction_mu``."""
    return load_scene(Terrain(), friction_mu)


# --------------------------------------------------------------------------- model ids


@dataclass(frozen=True, eq=False)
class _RobotIds:
    """MuJoCo ids and addresses of the robot's named elements, resolved once per model.

    Joint-indexed arrays are (12,) in JOINT_NAMES order, foot-indexed ones (4,) in FEET order.
    """

    trunk_body: int
    root_qpos_adr: int          # 7 entries: position (world), quaternion (w, x, y, z)
    root_dof_adr: int           # 6 entries: linear velocity (world), angular velocity (body)
    joint: np.ndarray
    joint_qpos_adr: np.ndarray
    joint_dof_adr: np.ndarray
    actuator: np.ndarray
    hip_joint: np.ndarray
    foot_site: np.ndarray
    foot_geom: np.ndarray
    foot_body: np.ndarray
    foot_radius_m: float
    robot_geom: np.ndarray      # (ngeom,) bool: geom belongs to the robot
    terrain_geom: np.ndarray    # (ngeom,) bool: geom belongs to the world body
    stand_key: int

    @staticmethod
    def resolve(model: mujoco.MjModel) -> "_RobotIds":
        def ident(obj: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, obj, name)
            if i < 0:
                kind = obj.name.removeprefix("mjOBJ_").lower()
                raise SimulationError(f"{MJCF_PATH}: no {kind} named {name!r}")
            return i

        trunk = ident(mujoco.mjtObj.mjOBJ_BODY, TRUNK_BODY)
        root = int(model.body_jntadr[trunk])
        if root < 0 or model.jnt_type[root] != mujoco.mjtJoint.mjJNT_FREE:
            raise SimulationError(f"{MJCF_PATH}: body {TRUNK_BODY!r} needs a free joint")
        joints = np.array([ident(mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES])
        actuators = np.array([ident(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in JOINT_NAMES])
        # Each motor must drive the joint of its own name, with unit gear, so that ctrl is torque.
        if not (np.array_equal(model.actuator_trnid[actuators, 0], joints)
                and np.allclose(model.actuator_gear[actuators, 0], 1.0)):
            raise SimulationError(f"{MJCF_PATH}: motors must drive their namesake joints with gear 1")
        foot_site = np.array([ident(mujoco.mjtObj.mjOBJ_SITE, n) for n in FOOT_SITES])
        foot_geom = np.array([ident(mujoco.mjtObj.mjOBJ_GEOM, n) for n in FOOT_GEOMS])
        radii = model.geom_size[foot_geom, 0]
        if (np.any(model.geom_type[foot_geom] != mujoco.mjtGeom.mjGEOM_SPHERE)
                or not np.allclose(radii, radii[0])
                or not np.allclose(model.site_pos[foot_site], model.geom_pos[foot_geom])):
            raise SimulationError(f"{MJCF_PATH}: feet must be equal spheres centred on their sites")
        robot_geom = model.body_rootid[model.geom_bodyid] == trunk
        return _RobotIds(
            trunk_body=trunk,
            root_qpos_adr=int(model.jnt_qposadr[root]),
            root_dof_adr=int(model.jnt_dofadr[root]),
            joint=joints,
            joint_qpos_adr=model.jnt_qposadr[joints].copy(),
            joint_dof_adr=model.jnt_dofadr[joints].copy(),
            actuator=actuators,
            hip_joint=np.array([ident(mujoco.mjtObj.mjOBJ_JOINT, n) for n in HIP_JOINTS]),
            foot_site=foot_site,
            foot_geom=foot_geom,
            foot_body=model.site_bodyid[foot_site].copy(),
            foot_radius_m=float(radii[0]),
            robot_geom=robot_geom,
            terrain_geom=model.geom_bodyid == 0,
            stand_key=ident(mujoco.mjtObj.mjOBJ_KEY, STAND_KEYFRAME),
        )


def _contact_points_world(data: mujoco.MjData, ids: _RobotIds) -> np.ndarray:
    """(4, 3) foot contact points, world frame, m: sphere centres lowered by the radius."""
    points = data.site_xpos[ids.foot_site].copy()
    points[:, 2] -= ids.foot_radius_m
    return points


def _composite_inertia_world(model: mujoco.MjModel, data: mujoco.MjData, root_body: int) -> np.ndarray:
    """(3, 3) inertia of the tree under ``root_body`` about its COM, world axes, kg m^2.

    ``cinert`` holds each body's inertia about ``subtree_com`` of its tree's root, in world
    axes, packed (xx, yy, zz, xy, xz, yz, m c (3), m); summing the rotational parts over
    the tree is the composite rigid-body inertia about the whole robot's COM.
    """
    in_tree = model.body_rootid == root_body
    xx, yy, zz, xy, xz, yz = data.cinert[in_tree, :6].sum(axis=0)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


# --------------------------------------------------------------------------- robot params


def robot_params_from_mjcf(path: Path | str = MJCF_PATH) -> RobotParams:
    """Lumped SRB parameters and leg geometry of the robot in ``path``, at its stand keyframe.

    Everything is measured with MuJoCo: masses and inertias from the bodies, positions from
    forward kinematics at the ``stand`` keyframe, torque limits from the motors. Body-frame
    vectors are relative to the whole robot's COM, in trunk axes. ``leg_reach_max_m`` is the
    hip-to-contact-point distance of a leg pointing straight down with the knee at
    :data:`PLANNER_KNEE_MIN_RAD` (abad 0): the planner's reach bound.

    Raises:
        SimulationError: the file does not load or lacks the names jumpcli expects.
    """
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise SimulationError(f"{path}: MuJoCo could not load the robot: {exc}") from exc
    ids = _RobotIds.resolve(model)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, ids.stand_key)
    mujoco.mj_forward(model, data)

    trunk = ids.trunk_body
    rot_world_trunk = data.xmat[trunk].reshape(3, 3)
    com_world = data.subtree_com[trunk].copy()
    inertia_world = _composite_inertia_world(model, data, trunk)
    contacts_world = _contact_points_world(data, ids)

    def to_body(points_world: np.ndarray) -> np.ndarray:
        return (points_world - com_world) @ rot_world_trunk

    limits = model.actuator_ctrlrange[ids.actuator].reshape(N_FEET, len(JOINTS_PER_LEG), 2)
    if not (np.allclose(limits, limits[0]) and np.allclose(limits[0, :, 0], -limits[0, :, 1])):
        raise SimulationError(f"{path}: motor limits must be symmetric and equal on every leg")

    return RobotParams(
        mass_kg=float(model.body_mass[model.body_rootid == trunk].sum()),
        inertia_body_kgm2=rot_world_trunk.T @ inertia_world @ rot_world_trunk,
        com_in_trunk_m=rot_world_trunk.T @ (com_world - data.xpos[trunk]),
        hip_pos_body_m=to_body(data.xanchor[ids.hip_joint]),
        foot_pos_stand_body_m=to_body(contacts_world),
        # The lowest contact point is the ground when the feet touch it.
        com_height_stand_m=float(com_world[2] - contacts_world[:, 2].min()),
        leg_reach_max_m=_leg_reach_max_m(model, ids),
        foot_radius_m=ids.foot_radius_m,
        torque_limit_nm=limits[0, :, 1].copy(),
        stand_joint_pos_rad=model.key_qpos[ids.stand_key, ids.joint_qpos_adr].copy(),
    )


def _leg_reach_max_m(model: mujoco.MjModel, ids: _RobotIds) -> np.ndarray:
    """(4,) hip-to-contact distance, m, with abad 0 and the knee at PLANNER_KNEE_MIN_RAD.

    With the leg pointing straight down the contact point is the radius below the sphere
    centre, so the distance is ``sqrt(dy^2 + l1^2 + l2^2 + 2 l1 l2 cos(knee)) + r`` (dy the
    knee's lateral offset); forward kinematics evaluates exactly that from the model.
    """
    knee_range = model.jnt_range[ids.joint[2::3]]
    if not np.all((knee_range[:, 0] < PLANNER_KNEE_MIN_RAD) & (PLANNER_KNEE_MIN_RAD < knee_range[:, 1])):
        raise SimulationError(f"PLANNER_KNEE_MIN_RAD {PLANNER_KNEE_MIN_RAD} lies outside the knee range")
    data = mujoco.MjData(model)
    q = np.zeros(N_JOINTS)
    q[2::3] = PLANNER_KNEE_MIN_RAD
    data.qpos[ids.joint_qpos_adr] = q
    mujoco.mj_kinematics(model, data)
    centre_to_hip = np.linalg.norm(data.site_xpos[ids.foot_site] - data.xanchor[ids.hip_joint], axis=1)
    return centre_to_hip + ids.foot_radius_m


# --------------------------------------------------------------------------- simulation


@dataclass(frozen=True, eq=False)
class MeasuredState:
    """What the robot's sensors would report, world frame unless named otherwise.

    Attributes:
        time_s: simulation time, s.
        com_pos_world_m: (3,) whole-robot COM, m.
        com_vel_world_mps: (3,) whole-robot COM velocity (linear momentum / mass), m/s.
        R_world_body: (3, 3) trunk orientation, body-to-world rotation.
        omega_body_radps: (3,) trunk angular velocity in the body frame, rad/s.
        foot_pos_world_m: (4, 3) foot contact points (sphere bottoms), m.
        joint_pos_rad: (12,) joint angles, JOINT_NAMES order.
        joint_vel_radps: (12,) joint velocities, rad/s.
        foot_contact: (4,) bool, foot sphere touching the terrain.
        trunk_contact: any robot geom other than a foot (trunk, thigh, shank) touching the terrain.
    """

    time_s: float
    com_pos_world_m: np.ndarray
    com_vel_world_mps: np.ndarray
    R_world_body: np.ndarray
    omega_body_radps: np.ndarray
    foot_pos_world_m: np.ndarray
    joint_pos_rad: np.ndarray
    joint_vel_radps: np.ndarray
    foot_contact: np.ndarray
    trunk_contact: bool

    def __post_init__(self) -> None:
        for name in ("com_pos_world_m", "com_vel_world_mps", "R_world_body", "omega_body_radps",
                     "foot_pos_world_m", "joint_pos_rad", "joint_vel_radps", "foot_contact"):
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


class Simulation:
    """The robot on a terrain in MuJoCo, stepped at the control rate with joint torques.

    Attributes:
        model, data: the MuJoCo model and data (read them, but drive through the methods).
        terrain: the terrain the scene was built from.
        sim_dt_s: physics time step, s (the MJCF's).
        ctrl_dt_s: control period, s: one :meth:`step` by default.
        n_substeps: physics steps per control period, ``round(ctrl_dt_s / sim_dt_s)``.
        torque_limit_nm: (12,) motor limits, N m, JOINT_NAMES order.

    The robot starts at the MJCF's stand keyframe; :meth:`reset_to_stand` places it on the
    terrain. After construction, :meth:`reset_to_stand` and :meth:`step`, every derived
    quantity (kinematics, contacts, contact forces) matches the current state.
    """

    def __init__(self, terrain: Terrain | None = None, friction_mu: float = DEFAULT_FRICTION_MU,
                 ctrl_dt_s: float = CTRL_DT_S) -> None:
        self.terrain = terrain if terrain is not None else Terrain()
        self.model = load_scene(self.terrain, friction_mu)
        self.data = mujoco.MjData(self.model)
        self._ids = _RobotIds.resolve(self.model)
        self.sim_dt_s = float(self.model.opt.timestep)
        self.ctrl_dt_s = float(ctrl_dt_s)
        self.n_substeps = round(self.ctrl_dt_s / self.sim_dt_s)
        if self.n_substeps < 1 or abs(self.n_substeps * self.sim_dt_s - self.ctrl_dt_s) > 1e-9:
            raise SimulationError(f"ctrl_dt_s {ctrl_dt_s} is not a whole number of physics steps "
                                  f"({self.sim_dt_s} s)")
        self.torque_limit_nm = self.model.actuator_ctrlrange[self._ids.actuator, 1].copy()
        self.torque_limit_nm.setflags(write=False)
        self._jac_scratch = np.zeros((3, self.model.nv))
        # The authored stand keyframe (feet on z = 0 at the origin); reset_to_stand() places
        # the robot on the terrain.
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._ids.stand_key)
        mujoco.mj_forward(self.model, self.data)

    # ---------------------------------------------------------------- reset and step

    def reset_to_stand(self, com_height_m: float | None = None, joint_pos: np.ndarray | None = None,
                       base_xy: tuple[float, float] = (0.0, 0.0)) -> MeasuredState:
        """Put the robot at rest, trunk level, at ``base_xy`` and return its state.

        Args:
            com_height_m: world z of the whole-robot COM, m. None: as low as the terrain
                allows, i.e. the feet rest on the terrain under them (the highest-standing
                foot touches, none penetrates; feet over gaps are ignored).
            joint_pos: (12,) joint angles, rad; None: the stand keyframe.
            base_xy: trunk origin's world x, y, m.

        Raises:
            SimulationError: ``com_height_m`` is None and no foot has ground beneath it.
        """
        m, d, ids = self.model, self.data, self._ids
        mujoco.mj_resetDataKeyframe(m, d, ids.stand_key)
        if joint_pos is not None:
            d.qpos[ids.joint_qpos_adr] = np.asarray(joint_pos, dtype=float).reshape(N_JOINTS)
        root = ids.root_qpos_adr
        d.qpos[root:root + 2] = base_xy
        d.qpos[root + 3:root + 7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        if com_height_m is None:
            contacts = _contact_points_world(d, ids)
            ground = np.array([self.terrain.height_m(x, y) for x, y, _ in contacts])
            supported = np.isfinite(ground)
            if not supported.any():
                raise SimulationError(f"reset_to_stand: no ground under any foot at base_xy "
                                      f"{tuple(base_xy)}; give com_height_m")
            lift_m = float(np.max(ground[supported] - contacts[supported, 2]))
        else:
            lift_m = float(com_height_m) - float(d.subtree_com[ids.trunk_body, 2])
        d.qpos[root + 2] += lift_m
        mujoco.mj_forward(m, d)
        return self.state()

    def clamp_torques(self, torques_nm: np.ndarray) -> tuple[np.ndarray, int]:
        """Clip (12,) joint torques, N m, to the motor limits; also return how many were clipped."""
        tau = np.asarray(torques_nm, dtype=float).reshape(N_JOINTS)
        if not np.all(np.isfinite(tau)):
            raise SimulationError(f"non-finite joint torque command at t = {self.data.time:.4f} s: {tau}")
        clipped = np.clip(tau, -self.torque_limit_nm, self.torque_limit_nm)
        return clipped, int(np.count_nonzero(np.abs(tau) > self.torque_limit_nm))

    def step(self, torques_nm: np.ndarray, n_substeps: int | None = None) -> int:
        """Hold (12,) joint torques, N m, for ``n_substeps`` physics steps (default: one control period).

        Torques beyond the motor limits are clipped. Returns the number of clipped joints.

        Raises:
            SimulationError: the torques are not finite or the simulation diverged.
        """
        m, d = self.model, self.data
        clipped, n_saturated = self.clamp_torques(torques_nm)
        d.ctrl[self._ids.actuator] = clipped
        for _ in range(self.n_substeps if n_substeps is None else n_substeps):
            mujoco.mj_step(m, d)
        # mj_step leaves positions, contacts and forces one physics step behind qpos/qvel;
        # recompute so every query below describes the current state.
        mujoco.mj_forward(m, d)
        self._check_divergence()
        return n_saturated

    def _check_divergence(self) -> None:
        d = self.data
        warned = [w.name for w in _DIVERGENCE_WARNINGS if d.warning[w].number > 0]
        if warned or not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
                          and np.all(np.isfinite(d.qacc))):
            cause = f"MuJoCo warnings: {', '.join(warned)}" if warned else "NaN state"
            raise SimulationError(f"simulation diverged at t = {d.time:.4f} s ({cause})")

    # ---------------------------------------------------------------- measurements

    def state(self) -> MeasuredState:
        """The measured state now (see :class:`MeasuredState` for frames and units)."""
        m, d, ids = self.model, self.data, self._ids
        mujoco.mj_subtreeVel(m, d)
        trunk, dof = ids.trunk_body, ids.root_dof_adr
        foot_contact, trunk_contact = self._terrain_contacts()
        return MeasuredState(
            time_s=float(d.time),
            com_pos_world_m=d.subtree_com[trunk].copy(),
            com_vel_world_mps=d.subtree_linvel[trunk].copy(),
            R_world_body=d.xmat[trunk].reshape(3, 3).copy(),
            # A free joint's angular velocity is expressed in its body's frame.
            omega_body_radps=d.qvel[dof + 3:dof + 6].copy(),
            foot_pos_world_m=_contact_points_world(d, ids),
            joint_pos_rad=d.qpos[ids.joint_qpos_adr].copy(),
            joint_vel_radps=d.qvel[ids.joint_dof_adr].copy(),
            foot_contact=foot_contact,
            trunk_contact=trunk_contact,
        )

    def _active_terrain_contacts(self) -> list[tuple[int, int, float]]:
        """(contact index, robot geom id, sign) for each robot-terrain contact in the solver.

        ``sign`` is +1 when the robot geom is the contact's geom2: MuJoCo's contact force,
        rotated to the world frame, is the force geom1 applies on geom2.
        """
        d, ids = self.data, self._ids
        found = []
        for i in range(d.ncon):
            if d.contact.efc_address[i] < 0:
                continue
            g1, g2 = (int(g) for g in d.contact.geom[i])
            if ids.terrain_geom[g1] and ids.robot_geom[g2]:
                found.append((i, g2, 1.0))
            elif ids.terrain_geom[g2] and ids.robot_geom[g1]:
                found.append((i, g1, -1.0))
        return found

    def _terrain_contacts(self) -> tuple[np.ndarray, bool]:
        foot_contact = np.zeros(N_FEET, dtype=bool)
        trunk_contact = False
        for _, geom, _ in self._active_terrain_contacts():
            hit = np.flatnonzero(self._ids.foot_geom == geom)
            if hit.size:
                foot_contact[hit[0]] = True
            else:
                trunk_contact = True
        return foot_contact, trunk_contact

    def contact_forces_world(self) -> np.ndarray:
        """(4, 3) force the terrain applies on each foot, world frame, N (zero when airborne)."""
        forces = np.zeros((N_FEET, 3))
        wrench = np.zeros(6)
        for i, geom, sign in self._active_terrain_contacts():
            hit = np.flatnonzero(self._ids.foot_geom == geom)
            if not hit.size:
                continue
            mujoco.mj_contactForce(self.model, self.data, i, wrench)
            # frame rows are the contact axes (normal, tangent 1, tangent 2) in world coordinates.
            forces[hit[0]] += sign * self.data.contact.frame[i].reshape(3, 3).T @ wrench[:3]
        return forces

    def _foot_jacobians_full(self) -> np.ndarray:
        """(4, 3, nv) translational Jacobians of the foot contact points, world frame."""
        ids = self._ids
        points = _contact_points_world(self.data, ids)
        jac = np.zeros((N_FEET, 3, self.model.nv))
        for k in range(N_FEET):
            mujoco.mj_jac(self.model, self.data, self._jac_scratch, None, points[k], int(ids.foot_body[k]))
            jac[k] = self._jac_scratch
        return jac

    def foot_jacobians_world(self) -> np.ndarray:
        """(4, 3, 12) translational Jacobians of the feet, world frame, m/rad; trunk held still.

        Row block k maps joint velocities to the velocity of the point of foot k's shank that
        is at its contact point now (where the ground force acts; a rolling sphere's contact
        point itself moves like the sphere centre). Column j is JOINT_NAMES[j]; the floating
        base's columns are dropped. A torque
        ``tau = -J[k].T @ f`` makes leg k push the ground with ``-f``, i.e. the ground push
        the robot with ``f`` (plus the legs' own gravity and inertia, see
        :meth:`inverse_dynamics_torques`).
        """
        return self._foot_jacobians_full()[:, :, self._ids.joint_dof_adr]

    # ---------------------------------------------------------------- control helpers

    def joint_pd(self, q_des_rad: np.ndarray, kp: float | np.ndarray, kd: float | np.ndarray,
                 qd_des_radps: np.ndarray | None = None) -> np.ndarray:
        """(12,) joint torques, N m: ``kp (q_des - q) + kd (qd_des - qd)``; gains per joint or scalar.

        Units: kp in N m/rad, kd in N m s/rad; ``qd_des`` defaults to zero. Not clamped.
        """
        ids, d = self._ids, self.data
        qd_des = np.zeros(N_JOINTS) if qd_des_radps is None else np.asarray(qd_des_radps, dtype=float)
        return (np.asarray(kp) * (np.asarray(q_des_rad, dtype=float) - d.qpos[ids.joint_qpos_adr])
                + np.asarray(kd) * (qd_des - d.qvel[ids.joint_dof_adr]))

    def gravity_coriolis_torques(self) -> np.ndarray:
        """(12,) joint part of MuJoCo's bias force (gravity + Coriolis/centrifugal), N m.

        At rest it is the torque each joint needs to hold its own leg's weight when the
        trunk is held; add ``-J.T f`` for the ground forces.
        """
        return self.data.qfrc_bias[self._ids.joint_dof_adr].copy()

    def inverse_dynamics_torques(self, foot_forces_world_n: np.ndarray, contact_mask: np.ndarray,
                                 qdd_joints_des_radps2: np.ndarray | None = None) -> np.ndarray:
        """(12,) joint torques, N m, that make the ground push with the given forces, legs' dynamics included.

        Solves the whole-body equations at the current state, ``M qdd + h = S^T tau + passive
        + sum_k J_k^T f_k``, for the torques together with the base and joint accelerations,
        assuming stance feet (``contact_mask``) stay put (``J_k qdd + dJ_k qd = 0``) and swing
        joints accelerate as ``qdd_joints_des`` (default 0). Unlike ``-J^T f`` this pays for
        the legs' gravity and for accelerating the legs along with the body. Joint dry
        friction is not included; torques are not clamped.

        Args:
            foot_forces_world_n: (4, 3) planned forces of the ground on each foot, world, N.
            contact_mask: (4,) bool, feet in stance; other feet get no force.
            qdd_joints_des_radps2: (12,) desired joint accelerations, used for swing legs only.
        """
        m, d, ids = self.model, self.data, self._ids
        forces = np.asarray(foot_forces_world_n, dtype=float).reshape(N_FEET, 3)
        stance = np.asarray(contact_mask, dtype=bool).reshape(N_FEET)
        qdd_des = (np.zeros(N_JOINTS) if qdd_joints_des_radps2 is None
                   else np.asarray(qdd_joints_des_radps2, dtype=float).reshape(N_JOINTS))
        nv = m.nv
        mass_matrix = np.zeros((nv, nv))
        mujoco.mj_fullM(m, d, mass_matrix)
        jac = self._foot_jacobians_full()
        points = _contact_points_world(d, ids)
        contact_frc = sum((jac[k].T @ forces[k] for k in range(N_FEET) if stance[k]), np.zeros(nv))
        rhs_dyn = contact_frc + d.qfrc_passive - d.qfrc_bias     # = M qdd - S^T tau

        base = slice(ids.root_dof_adr, ids.root_dof_adr + 6)
        rows, rhs = [mass_matrix[base]], [rhs_dyn[base]]             # unactuated rows: no torque
        jac_dot = np.zeros((3, nv))
        for k in range(N_FEET):
            leg_dofs = ids.joint_dof_adr[3 * k:3 * k + 3]
            if stance[k]:
                mujoco.mj_jacDot(m, d, jac_dot, None, points[k], int(ids.foot_body[k]))
                rows.append(jac[k])
                rhs.append(-jac_dot @ d.qvel)
            else:
                select = np.zeros((3, nv))
                select[np.arange(3), leg_dofs] = 1.0
                rows.append(select)
                rhs.append(qdd_des[3 * k:3 * k + 3])
        # Least squares so that a straight (singular) stance leg still yields an answer.
        qdd = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
        return (mass_matrix @ qdd - rhs_dyn)[ids.joint_dof_adr]
