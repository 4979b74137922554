"""MuJoCo: the robot's scene, its measurement and the simulation primitives.

This is the only module of jumpcli that imports :mod:`mujoco`. It owns

- the scene builder (:func:`build_scene_xml`, :func:`load_scene`, :func:`load_model`): the robot's
  MJCF (a :class:`jumpcli.robots.description.RobotDescription`; default the bundled Mini Cheetah)
  with its position servos swapped for torque motors, plus the terrain;
- the measurement of the robot the planner and controllers use (:func:`measure_robot`, behind
  :func:`jumpcli.robots.params.robot_params`);
- :class:`Simulation`, a thin wrapper around ``MjModel``/``MjData`` with what a tracking
  controller needs: reset on the terrain, torque steps, a measured state, foot Jacobians,
  contact forces and inverse dynamics.

Conventions: world frame z up, SI units, angles in radians. The body frame is the trunk's
(x forward, y left, z up). Per-foot arrays follow the robot file's leg order and (12,) joint
arrays its joints, leg-major (abduction, hip, knee per leg). Joint angles are the MJCF's own, with
its signs: the closed-form leg kinematics (:class:`_LegGeometry`) reads each joint's axis and the
knee's range, so a knee about +y flexing negative (the Menagerie's) and one about -y flexing
positive (our Mini Cheetah's) are the same to every caller. A foot's *contact point* is the bottom of
its sphere, ``foot_radius_m`` below the sphere centre along world z: the point touching horizontal
ground, which is all the terrain here has (flat ground, box tops). Forces are those the ground
applies ON the robot.
"""

from __future__ import annotations

import html
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

from jumpcli.constants import CTRL_DT_S, N_FEET, N_JOINTS
from jumpcli.errors import InputError, SimulationError
from jumpcli.robots.params import RobotParams
from jumpcli.robots.description import RobotDescription, default_robot
from jumpcli.plan.terrain import GAP_DEPTH_M, Gap, Terrain

__all__ = [
    "DEFAULT_FRICTION_MU",
    "NOMINAL_ROBOT",
    "RobotVariant",
    "MeasuredState",
    "ObstacleStrike",
    "Simulation",
    "build_scene_xml",
    "compile_scene_xml",
    "load_model",
    "load_scene",
    "measure_robot",
    "robot_model",
    "GeomSpec",
    "JointLimits",
    "body_poses",
    "joint_limits",
    "robot_geoms",
]

# Ground friction for load_model(): between MIT's simulator (0.5) and the paper's 1.5.
DEFAULT_FRICTION_MU: float = 1.0
# Half side of the ground plane's slabs when gaps cut it: far beyond any motion.
GROUND_HALF_EXTENT_M: float = 50.0
# Terrain geoms: collide with robot geoms only (robot: contype 1, conaffinity 0); priority 1
# makes their friction and condim the contact's, so friction_mu is what the robot gets.
_TERRAIN_GEOM_ATTRS: str = 'contype="0" conaffinity="1" condim="3" priority="1"'
# MuJoCo's default torsional and rolling friction (condim 3 uses neither).
_TORSION_ROLL_FRICTION: str = "0.005 0.0001"
_ELLIPTIC = int(mujoco.mjtCone.mjCONE_ELLIPTIC)
_DIVERGENCE_WARNINGS: tuple[mujoco.mjtWarning, ...] = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)
# A terrain contact whose normal is further than this from vertical (|n_z| below the cosine)
# touches a box's or a ground slab's side or rim, not its top: a platform's edge, a gap's wall.
# On a face MuJoCo's box contacts have exactly vertical normals; 10 deg leaves rounding room.
EDGE_NORMAL_TILT_MIN_DEG: float = 10.0
# MJCF elements whose ``file`` is relative to the compiler's directory of their kind.
_ASSET_DIRS: dict[str, str] = {"mesh": "meshdir", "skin": "meshdir", "hfield": "assetdir", "texture": "texturedir"}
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




@dataclass(frozen=True)
class RobotVariant:
    """How the simulated robot differs from the authored MJCF (the planner keeps the nominal model).

    Attributes:
        mass_scale: every body's mass times this (> 0); inertias scale with it.
        inertia_scale: every body's rotational inertia times this, on top of ``mass_scale`` (> 0).
        payload_kg: a point-like extra mass (>= 0) welded to the trunk at its origin, with the
            inertia of a uniform box (:attr:`jumpcli.robots.params.RobotParams.payload_box_m`: a load strapped
            along the back).
    """

    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    payload_kg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mass_scale", "inertia_scale"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise InputError(f"{name} must be a positive number, got {value!r}")
        if not (isinstance(self.payload_kg, (int, float)) and math.isfinite(self.payload_kg)
                and self.payload_kg >= 0):
            raise InputError(f"payload_kg must be a number >= 0, got {self.payload_kg!r}")

    @property
    def is_nominal(self) -> bool:
        return self.mass_scale == 1.0 and self.inertia_scale == 1.0 and self.payload_kg == 0.0


NOMINAL_ROBOT = RobotVariant()
PAYLOAD_BODY: str = "payload"


def _exact(x: float) -> str:
    """A float written so that it reads back bit-identical."""
    return repr(float(x))


def _scaled_numbers(text: str, factor: float) -> str:
    return " ".join(_exact(float(v) * factor) for v in text.split())


def robot_model(robot: RobotDescription | None = None) -> mujoco.MjModel:
    """The robot's MJCF compiled from its file, as authored (includes and asset files found beside it)."""
    desc = robot or default_robot()
    try:
        return mujoco.MjModel.from_xml_path(str(desc.mjcf_path))
    except ValueError as exc:
        raise InputError(f"{desc.source}: mjcf: MuJoCo could not compile {desc.mjcf_path}: {exc}") from None


def _read_mjcf(path: Path, source: str) -> ET.Element:
    """The MJCF at ``path`` as a tree, comments kept (the stored scene documents itself), every
    ``<include>`` expanded in place (relative to the including file) and every asset ``file`` made
    absolute: the scene compiles from a string, where relative paths would mean nothing."""
    try:
        parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
        root = ET.fromstring(path.read_text(encoding="utf-8"), parser=parser)
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"{source}: mjcf: cannot read {path}: {exc}") from None
    _expand_includes(root, path.parent, source, depth=0)
    compiler = root.find("compiler")
    dirs = {key: (path.parent / compiler.get(key, "")) if compiler is not None else path.parent
            for key in ("meshdir", "texturedir", "assetdir")}
    if compiler is not None and compiler.get("assetdir"):
        for key in ("meshdir", "texturedir"):
            if not compiler.get(key):
                dirs[key] = dirs["assetdir"]
    for tag, key in _ASSET_DIRS.items():
        for el in root.iter(tag):
            if el.get("file") and not Path(el.get("file")).is_absolute():
                el.set("file", str((dirs[key] / el.get("file")).resolve()))
    if compiler is not None:
        for key in ("meshdir", "texturedir", "assetdir"):
            compiler.attrib.pop(key, None)
    return root


def _expand_includes(node: ET.Element, here: Path, source: str, depth: int) -> None:
    if depth > 16:
        raise InputError(f"{source}: mjcf: includes nested more than 16 deep")
    for i, child in enumerate(list(node)):
        if child.tag == "include":
            target = here / child.get("file", "")
            try:
                inc = ET.fromstring(target.read_text(encoding="utf-8"),
                                    parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
            except (OSError, ET.ParseError) as exc:
                raise InputError(f"{source}: mjcf: cannot read the included {target}: {exc}") from None
            _expand_includes(inc, target.parent, source, depth + 1)
            node.remove(child)
            for k, grand in enumerate(list(inc)):
                node.insert(i + k, grand)
            return _expand_includes(node, here, source, depth)      # indices moved: scan again
        _expand_includes(child, here, source, depth)
    return None


def _swap_servos(root: ET.Element, desc: RobotDescription, authored: mujoco.MjModel) -> None:
    """Replace the actuators of the leg joints by gear-1 torque motors limited to the servos' force range.

    Keyframes lose their ``ctrl`` (servo set points, meaningless as torques). With ``servo_damping:
    drop`` the leg joints' damping is set to 0 (it modelled the servos' derivative term).
    """
    joint_ids = {n: mujoco.mj_name2id(authored, mujoco.mjtObj.mjOBJ_JOINT, n) for n in desc.joint_names}
    for k, leg in enumerate(desc.legs):
        for role, name in zip(("abduction", "hip", "knee"), leg.joints):
            if joint_ids[name] < 0:
                raise InputError(f"{desc.source}: legs[{k}].{role}: {desc.mjcf_path.name} has no joint named {name!r}")
    names: dict[str, str] = {}
    limits: dict[str, tuple[float, float]] = {}
    for a in range(authored.nu):
        j = int(authored.actuator_trnid[a, 0])
        for jname, jid in joint_ids.items():
            if j == jid and authored.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
                names[jname] = mujoco.mj_id2name(authored, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"{jname}_motor"
                if not authored.actuator_forcelimited[a]:
                    raise InputError(f"{desc.source}: actuators: position servo {names[jname]!r} has no forcerange, "
                                     "the torque limit of the motor that replaces it")
                limits[jname] = tuple(float(v) for v in authored.actuator_forcerange[a])  # type: ignore[assignment]
    missing = [n for n in desc.joint_names if n not in names]
    if missing:
        raise InputError(f"{desc.source}: actuators: joint {missing[0]!r} has no position servo in {desc.mjcf_path}")
    for section in root.findall("actuator"):
        for el in list(section):
            if el.get("joint") in names:
                section.remove(el)
    section = root.find("actuator")
    if section is None:
        section = ET.SubElement(root, "actuator")
    section.append(ET.Comment(" jumpcli: the position servos replaced by torque motors, limited to their "
                              "force ranges "))
    for jname in desc.joint_names:
        lo, hi = limits[jname]
        ET.SubElement(section, "motor", {"name": names[jname], "joint": jname, "gear": "1", "ctrllimited": "true",
                                         "ctrlrange": f"{_exact(lo)} {_exact(hi)}", "forcelimited": "false"})
    for key in root.iter("key"):
        key.attrib.pop("ctrl", None)
    if desc.servo_damping == "drop":
        wanted = set(desc.joint_names)
        for el in root.iter("joint"):
            if el.get("name") in wanted:
                el.set("damping", "0")


def _apply_variant(root: ET.Element, variant: RobotVariant, desc: RobotDescription, authored: mujoco.MjModel,
                   payload_box_m: tuple[float, float, float]) -> None:
    """Scale the robot's inertias and add the payload body, in place (see :class:`RobotVariant`).

    A body whose mass comes from its geoms (no ``<inertial>``) first gets an explicit one, the
    compiled model's, so that scaling reaches every body whatever the MJCF's way of giving mass.
    """
    if variant.mass_scale != 1.0 or variant.inertia_scale != 1.0:
        bodies = list(root.find("worldbody").iter("body"))           # depth first: MuJoCo's body ids 1, 2, ...
        compiler = root.find("compiler")
        from_geoms = compiler is not None and compiler.get("inertiafromgeom") == "true"
        if len(bodies) == authored.nbody - 1:
            for b, el in enumerate(bodies, start=1):
                if (el.find("inertial") is None or from_geoms) and authored.body_mass[b] > 0:
                    old = el.find("inertial")
                    if old is not None:
                        el.remove(old)
                    el.insert(0, ET.Element("inertial", {
                        "pos": _vec(authored.body_ipos[b]), "quat": _vec(authored.body_iquat[b]),
                        "mass": _exact(authored.body_mass[b]),
                        "diaginertia": " ".join(_exact(v) for v in authored.body_inertia[b])}))
            if from_geoms:
                compiler.set("inertiafromgeom", "auto")
        for inertial in root.iter("inertial"):
            inertial.set("mass", _exact(float(inertial.get("mass", "0")) * variant.mass_scale))
            for key in ("diaginertia", "fullinertia"):
                if key in inertial.attrib:
                    inertial.set(key, _scaled_numbers(inertial.attrib[key],
                                                      variant.mass_scale * variant.inertia_scale))
    if variant.payload_kg > 0.0:
        trunk = next((b for b in root.iter("body") if b.get("name") == desc.trunk), None)
        if trunk is None:
            raise InputError(f"{desc.source}: trunk: no body named {desc.trunk!r} in {desc.mjcf_path}")
        a, b, c = payload_box_m
        m = variant.payload_kg
        inertia = (m * (b * b + c * c) / 12.0, m * (a * a + c * c) / 12.0, m * (a * a + b * b) / 12.0)
        payload = ET.Element("body", {"name": PAYLOAD_BODY, "pos": "0 0 0"})
        ET.SubElement(payload, "inertial", {"pos": "0 0 0", "mass": _exact(m),
                                            "diaginertia": " ".join(_exact(v) for v in inertia)})
        # Its box, to be seen (recordings draw the scene's geoms): no contact, and no mass, since the
        # body's <inertial> is explicit.
        ET.SubElement(payload, "geom", {"name": PAYLOAD_BODY, "type": "box", "size": _vec(0.5 * np.asarray(payload_box_m)),
                                        "contype": "0", "conaffinity": "0", "rgba": "0.9 0.55 0.1 1"})
        # After the freejoint and the trunk's own inertial: a child body may come anywhere.
        trunk.append(payload)


def build_scene_xml(terrain: Terrain, friction_mu: float, variant: RobotVariant = NOMINAL_ROBOT, *,
                    robot: RobotDescription | None = None) -> str:
    """A complete, self-contained MJCF scene: the robot's MJCF plus the terrain.

    The robot's file is read (its includes expanded, its asset files named by absolute path), its
    position servos, if the robot file says it has them, replaced by gear-1 torque motors limited to
    their force ranges (:func:`_swap_servos`), and the terrain geoms are added to its
    ``<worldbody>``, so the string alone compiles to the simulated model, with every other number
    of the authored file kept verbatim: the tracking rollout stores it for replay. ``variant``
    scales masses and inertias or adds a payload (:class:`RobotVariant`).

    The ground is a plane at z = 0 when there are no gaps; with gaps it is a plane at
    ``z = -GAP_DEPTH_M`` under slabs whose tops are at z = 0 everywhere except the gap
    strips. Every :class:`~jumpcli.plan.terrain.TerrainBox` becomes a static box. All terrain
    geoms use Coulomb friction ``friction_mu`` (condim 3).

    Args:
        terrain: ground, gaps and boxes, world frame.
        friction_mu: ground friction coefficient, > 0.
        variant: how the simulated robot departs from the authored one (default: not at all).
        robot: the robot (default: the bundled Mini Cheetah).

    Raises:
        InputError: ``friction_mu`` is not a positive finite number, or the robot's MJCF cannot be read.
    """
    if not (isinstance(friction_mu, (int, float)) and math.isfinite(friction_mu) and friction_mu > 0):
        raise InputError(f"friction_mu must be a positive number, got {friction_mu!r}")
    desc = robot or default_robot()
    friction = f"{_fmt(friction_mu)} {_TORSION_ROLL_FRICTION}"
    geoms = _ground_geoms_xml(terrain, friction)
    for i, box in enumerate(terrain.boxes):
        lo, hi = np.asarray(box.min_m, float), np.asarray(box.max_m, float)
        name = html.escape(f"terrain_box_{i}_{box.name}", quote=True)
        geoms.append(f'<geom name="{name}" type="box" pos="{_vec(0.5 * (lo + hi))}" '
                     f'size="{_vec(0.5 * (hi - lo))}" {_TERRAIN_GEOM_ATTRS} friction="{friction}" '
                     f'rgba="0.6 0.45 0.3 1"/>')
    root = _read_mjcf(desc.mjcf_path, desc.source)
    root.set("model", f"{desc.name}_scene")
    authored = robot_model(desc) if (desc.actuators == "position" or not variant.is_nominal) else None
    if desc.actuators == "position":
        _swap_servos(root, desc, authored)
    if not variant.is_nominal:
        from jumpcli.robots.params import robot_params

        box = robot_params(desc).payload_box_m if variant.payload_kg > 0.0 else (0.0, 0.0, 0.0)
        _apply_variant(root, variant, desc, authored, box)
    worldbody = root.find("worldbody")
    if worldbody is None:
        raise InputError(f"{desc.source}: mjcf: {desc.mjcf_path} has no <worldbody>")
    scene = ['<light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>'] + geoms
    for k, text in enumerate(scene):
        worldbody.insert(k, ET.fromstring(text))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def compile_scene_xml(xml: str) -> mujoco.MjModel:
    """Compile an MJCF string. Raises SimulationError if MuJoCo rejects it."""
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise SimulationError(f"MuJoCo could not compile the scene: {exc}") from exc


def load_scene(terrain: Terrain, friction_mu: float, variant: RobotVariant = NOMINAL_ROBOT, *,
               robot: RobotDescription | None = None) -> mujoco.MjModel:
    """Compile :func:`build_scene_xml` into a model. Raises SimulationError if MuJoCo rejects it."""
    return compile_scene_xml(build_scene_xml(terrain, friction_mu, variant, robot=robot))


def load_model(friction_mu: float = DEFAULT_FRICTION_MU, *, robot: RobotDescription | None = None) -> mujoco.MjModel:
    """The robot on flat ground at z = 0 with friction ``friction_mu``."""
    return load_scene(Terrain(), friction_mu, robot=robot)


# --------------------------------------------------------------------------- model ids


# Contact roles of geoms (_RobotIds.contact_role); a foot geom's role is its leg's index.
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
class _RobotIds:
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
    def resolve(model: mujoco.MjModel, robot: RobotDescription) -> "_RobotIds":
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
        return _RobotIds(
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


def _all_finite(x: np.ndarray) -> bool:
    """Whether every entry of the float vector ``x`` is finite.

    ``x @ x`` is finite when every entry is (unless squares overflow, |x| > 1e154, which the
    entrywise check then settles): one C call instead of numpy's Python-level reductions.
    """
    return math.isfinite(x @ x) or bool(np.isfinite(x).all())


def _as_slice(index: np.ndarray, what: str) -> slice:
    """``index`` (1-d int array) as the equivalent slice; SimulationError unless a contiguous ascending run."""
    out = _index(index)
    if not isinstance(out, slice):
        raise SimulationError(f"the {what} must have consecutive ids, got {np.asarray(index).tolist()}")
    return out


def _contact_points_world(data: mujoco.MjData, ids: _RobotIds) -> np.ndarray:
    """(4, 3) foot contact points, world frame, m: sphere centres lowered by the radius."""
    points = data.geom_xpos[ids.foot_geom]      # integer-array indexing: a copy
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


@dataclass(frozen=True, eq=False)
class _LegGeometry:
    """The legs' kinematic parameters, read from the model, for closed-form inverse kinematics.

    Per leg (robot-file order), trunk frame: ``abad_pos`` (4, 3) the abduction axis origin,
    ``lateral`` (4,) the signed y offset of the leg's plane from it (abduction link + knee offset),
    ``l1`` (4,) hip to knee, ``l2`` (4,) knee to the foot sphere's centre.

    The closed form works in *canonical* angles: abduction about +x, hip and knee about -y, so that a
    positive hip angle swings the foot forward. ``sign`` (12,) maps the MJCF's angles to them,
    ``canonical = sign * q``: +1 for an abduction about +x and a hip or knee about -y, -1 for their
    opposites (the Menagerie's hip and knee turn about +y). ``knee_branch`` (4,) is the sign of the
    knee's flexion in canonical angles (its range lies on one side of straight): +1 for both the
    Mini Cheetah (knee range [0.3, 2.7] about -y) and the Go1 ([-2.818, -0.888] about +y), whose
    knees both point backwards. ``canonical_range`` (12, 2) the joint ranges in canonical angles.
    The model must have this structure: each leg's abduction body a child of the trunk, the hip body
    its child at its y offset, the knee body straight below the hip, the foot straight below the knee,
    every joint at its body's origin, bodies unrotated.
    """

    abad_pos: np.ndarray
    lateral: np.ndarray
    l1: np.ndarray
    l2: np.ndarray
    sign: np.ndarray
    knee_branch: np.ndarray
    canonical_range: np.ndarray

    def __post_init__(self) -> None:
        # Per leg, as plain floats for inverse(): abad origin (3), lateral, l1, l2, the knee branch, the three
        # joints' signs and their canonical (lo, hi) ranges.
        legs = []
        for k in range(N_FEET):
            rng = self.canonical_range[3 * k:3 * k + 3].tolist()
            legs.append((*self.abad_pos[k].tolist(), float(self.lateral[k]), float(self.l1[k]), float(self.l2[k]),
                         float(self.knee_branch[k]), *self.sign[3 * k:3 * k + 3].tolist(), *rng[0], *rng[1], *rng[2]))
        object.__setattr__(self, "_scalar_legs", tuple(legs))

    @staticmethod
    def from_model(model: mujoco.MjModel, ids: _RobotIds) -> "_LegGeometry":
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
        return _LegGeometry(abad_pos=np.array(abad_pos), lateral=np.array(lateral), l1=np.array(l1),
                            l2=np.array(l2), sign=sign, knee_branch=np.array(branch),
                            canonical_range=np.sort(rng, axis=1))

    def forward(self, q: np.ndarray) -> np.ndarray:
        """(4, 3) foot sphere centres in the trunk frame for joint angles ``q`` (12,)."""
        q = (np.asarray(q, dtype=float).reshape(N_JOINTS) * self.sign).reshape(N_FEET, 3)
        q0, q1, q2 = q[:, 0], q[:, 1], q[:, 2]
        x = self.l1 * np.sin(q1) + self.l2 * np.sin(q1 + q2)
        z = -self.l1 * np.cos(q1) - self.l2 * np.cos(q1 + q2)
        c, s = np.cos(q0), np.sin(q0)
        return self.abad_pos + np.stack([x, self.lateral * c - z * s, self.lateral * s + z * c], axis=-1)

    def retract(self, q: np.ndarray, length_m: float) -> np.ndarray:
        """Joint angles (12,) with each leg shortened to at most ``length_m`` along its own line.

        The length is the hip-to-foot-centre distance in the leg's plane; the abduction angle and
        the line's direction (hip to foot) are kept, so the foot moves straight towards the
        hip: off the ground, without sweeping along it.
        """
        q = (np.asarray(q, dtype=float).reshape(N_JOINTS) * self.sign).reshape(N_FEET, 3)
        l1, l2 = self.l1, self.l2
        x = l1 * np.sin(q[:, 1]) + l2 * np.sin(q[:, 1] + q[:, 2])
        z = -l1 * np.cos(q[:, 1]) - l2 * np.cos(q[:, 1] + q[:, 2])
        length = np.minimum(np.hypot(x, z), max(float(length_m), float(np.max(np.abs(l1 - l2))) + 1e-6))
        q2 = self.knee_branch * np.arccos(np.clip((length ** 2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2), -1.0, 1.0))
        q1 = np.arctan2(x, -z) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
        out = np.stack([q[:, 0], q1, q2], axis=-1).reshape(N_JOINTS)
        out = np.clip(out, self.canonical_range[:, 0], self.canonical_range[:, 1])
        return out * self.sign

    def inverse(self, centres_trunk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles (12,) that put the foot sphere centres at ``centres_trunk`` (4, 3), trunk frame.

        Closed form, the knee flexed the way its range allows, the leg below its abduction axis. A
        target out of reach is pulled onto the reachable shell along the hip-to-target line and the
        angles are clipped into the joint ranges; the second value (4,) bool says which legs
        reached their target exactly. Plain float arithmetic, leg by leg: on 4 legs it is
        several times faster than numpy's per-call cost.
        """
        q_out: list[float] = []
        exact: list[bool] = []
        for (ax, ay, az, d, l1, l2, br, s0, s1, s2, lo0, hi0, lo1, hi1, lo2, hi2), (px, py, pz) in zip(
                self._scalar_legs, np.asarray(centres_trunk, dtype=float).reshape(N_FEET, 3).tolist()):
            px, py, pz = px - ax, py - ay, pz - az
            r2 = py * py + pz * pz
            z_plane = -math.sqrt(max(r2 - d * d, 0.0))
            q0 = (math.atan2(pz, py) - math.atan2(z_plane, d) + math.pi) % (2.0 * math.pi) - math.pi
            length = math.hypot(px, z_plane)
            length_ok = min(max(length, abs(l1 - l2) + 1e-9), l1 + l2 - 1e-9)
            cos_knee = (length_ok * length_ok - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
            q2 = br * math.acos(min(max(cos_knee, -1.0), 1.0))
            q1 = math.atan2(px, -z_plane) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
            c0, c1, c2 = min(max(q0, lo0), hi0), min(max(q1, lo1), hi1), min(max(q2, lo2), hi2)
            q_out += (s0 * c0, s1 * c1, s2 * c2)
            exact.append(abs(length - length_ok) < 1e-9 and r2 >= d * d and c0 == q0 and c1 == q1 and c2 == q2)
        return np.array(q_out), np.array(exact)


# --------------------------------------------------------------------------- measuring the robot


def measure_robot(robot: RobotDescription | None = None) -> RobotParams:
    """What MuJoCo measures on ``robot`` (default: the bundled Mini Cheetah) at its stand keyframe.

    Measured on the robot's scene on flat ground (its servos already swapped for torque motors):
    masses and inertias from the bodies; positions from forward kinematics at the stand keyframe
    (hip = the hip joint's anchor; contact points the feet's sphere bottoms); body-frame vectors
    relative to the whole robot's COM, in trunk axes; link lengths from the leg structure of
    :class:`_LegGeometry`; torque limits from the motors; each leg's reflected inertia about its
    hip axis (the joint-space mass matrix's hip entry, trunk held); each leg's vertical force bound,
    ``min_j tau_max,j / |(J^T e_z)_j|`` over its joints, at the stand pose and in the static jump's
    crouch (the trunk lowered by :data:`jumpcli.robots.params.CROUCH_FRACTION` of the leg, the feet where they
    stand); the trunk's collision box and the robot's reach ahead of its COM. The rules of
    :class:`jumpcli.robots.params.RobotParams` take it from there.

    Raises:
        InputError: the robot file and its MJCF do not agree (a name missing, a leg of another
            structure, unequal feet, asymmetric torque limits, legs not one at each corner).
    """
    desc = robot or default_robot()
    model = compile_scene_xml(build_scene_xml(Terrain(), DEFAULT_FRICTION_MU, robot=desc))
    ids = _RobotIds.resolve(model, desc)
    legs = _LegGeometry.from_model(model, ids)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, ids.stand_key)
    mujoco.mj_forward(model, data)

    trunk = ids.trunk_body
    rot_world_trunk = data.xmat[trunk].reshape(3, 3)
    com_world = data.subtree_com[trunk].copy()
    inertia_world = _composite_inertia_world(model, data, trunk)
    contacts_world = _contact_points_world(data, ids)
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
    bound_crouch = force_bound(crouched, _contact_points_world(crouched, ids))

    # The trunk's collision geoms' bounding box, trunk frame (the payload's box scales from it).
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for g in np.flatnonzero(model.geom_bodyid == trunk):
        if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
            continue
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, model.geom_quat[g])
        corners = (np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half + centre)
        pts = corners @ R.reshape(3, 3).T + model.geom_pos[g]
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    box = tuple(float(v) for v in (hi - lo)) if np.all(np.isfinite(lo)) else (0.0, 0.0, 0.0)
    # The robot's front at the stand pose: the furthest forward corner of its collision geoms' boxes.
    front = -np.inf
    for g in np.flatnonzero(ids.robot_geom & ((model.geom_contype != 0) | (model.geom_conaffinity != 0))):
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half + centre
        pts = corners @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g]
        front = max(front, float(((pts - com_world) @ rot_world_trunk)[:, 0].max()))

    stand_q = model.key_qpos[ids.stand_key, ids.joint_qpos_adr].copy()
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
        stand_leg_length_m=np.linalg.norm(contacts_world - data.xanchor[ids.hip_joint], axis=1),
        force_bound_n=np.array(bound_stand),
        force_bound_crouch_n=np.array(bound_crouch),
        trunk_box_m=box,  # type: ignore[arg-type]
        front_extent_m=front if math.isfinite(front) else 0.0,
    )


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
        joint_pos_rad: (12,) joint angles, the robot file's joint order.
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
        for name in _MEASURED_ARRAYS:
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def _from_fresh_arrays(cls, time_s: float, trunk_contact: bool, **arrays: np.ndarray) -> "MeasuredState":
        """Build from arrays nothing else references (made for this state): frozen in place, not copied.

        ``arrays`` are the array fields by name, of the right shapes and dtypes. The per-tick
        path of :meth:`Simulation.state`; :meth:`__post_init__` would copy each once more.
        """
        for arr in arrays.values():
            arr.setflags(write=False)
        self = object.__new__(cls)
        self.__dict__.update(arrays, time_s=time_s, trunk_contact=trunk_contact)
        return self


_MEASURED_ARRAYS: tuple[str, ...] = ("com_pos_world_m", "com_vel_world_mps", "R_world_body", "omega_body_radps",
                                     "foot_pos_world_m", "joint_pos_rad", "joint_vel_radps", "foot_contact")


@dataclass(frozen=True)
class ObstacleStrike:
    """A robot geom touching an obstacle of the terrain rather than standing on the ground.

    Attributes:
        part: the robot's part: ``"trunk"``, a body such as ``"HR_shank"`` or ``"FL_thigh"``,
            or a foot, ``"HR_foot"``.
        obstacle: what it touched: ``"hurdle 'name'"`` (any contact), ``"the edge of platform
            'name'"`` (its side or rim, not its top), ``"the wall of gap 'name'"`` (the side of the
            ground at the gap), ``"the floor of gap 'name'"``.
        pos_world_m: (3,) the contact point, world frame, m.
    """

    part: str
    obstacle: str
    pos_world_m: tuple[float, float, float]


class Simulation:
    """The robot on a terrain in MuJoCo, stepped at the control rate with joint torques.

    Attributes:
        model, data: the MuJoCo model and data (read them, but drive through the methods).
        terrain: the terrain the scene was built from.
        sim_dt_s: physics time step, s (the MJCF's).
        ctrl_dt_s: control period, s: one :meth:`step` by default.
        n_substeps: physics steps per control period, ``round(ctrl_dt_s / sim_dt_s)``.
        torque_limit_nm: (12,) motor limits, N m, the robot file's joint order.
        robot: the :class:`jumpcli.robots.description.RobotDescription` simulated.

    The robot starts at the MJCF's stand keyframe; :meth:`reset_to_stand` places it on the
    terrain. After construction, :meth:`reset_to_stand` and :meth:`step`, every derived
    quantity (kinematics, contacts, contact forces) matches the current state.

    The per-tick methods read and write ``data`` through views made at construction (its
    arrays never move): keep ``data`` the object created here.
    """

    def __init__(self, terrain: Terrain | None = None, friction_mu: float = DEFAULT_FRICTION_MU,
                 ctrl_dt_s: float = CTRL_DT_S, *, robot: RobotDescription | None = None,
                 variant: RobotVariant = NOMINAL_ROBOT, scene_xml: str | None = None) -> None:
        """Build the scene of ``robot`` (default: the bundled Mini Cheetah) from ``terrain``,
        ``friction_mu`` and ``variant``, or compile ``scene_xml``.

        With ``scene_xml`` (a string from :func:`build_scene_xml`, e.g. stored in a rollout, with
        ``robot`` the robot it was built for) ``friction_mu`` and ``variant`` are ignored and
        ``terrain`` only serves :meth:`reset_to_stand`.
        """
        self.robot = robot or default_robot()
        self.terrain = terrain if terrain is not None else Terrain()
        self.scene_xml = (scene_xml if scene_xml is not None
                          else build_scene_xml(self.terrain, friction_mu, variant, robot=self.robot))
        self.model = compile_scene_xml(self.scene_xml)
        self.data = mujoco.MjData(self.model)
        self._ids = _RobotIds.resolve(self.model, self.robot)
        self.sim_dt_s = float(self.model.opt.timestep)
        self.ctrl_dt_s = float(ctrl_dt_s)
        self.n_substeps = round(self.ctrl_dt_s / self.sim_dt_s)
        if self.n_substeps < 1 or abs(self.n_substeps * self.sim_dt_s - self.ctrl_dt_s) > 1e-9:
            raise SimulationError(f"ctrl_dt_s {ctrl_dt_s} is not a whole number of physics steps "
                                  f"({self.sim_dt_s} s)")
        self.torque_limit_nm = self.model.actuator_ctrlrange[self._ids.actuator, 1].copy()
        self.torque_limit_nm.setflags(write=False)
        self.mass_kg = float(self.model.body_mass[self.model.body_rootid == self._ids.trunk_body].sum())
        self._legs = _LegGeometry.from_model(self.model, self._ids)
        self._init_buffers()
        # The authored stand keyframe (feet on z = 0 at the origin); reset_to_stand() places
        # the robot on the terrain.
        mujoco.mj_resetDataKeyframe(self.model, self.data, self._ids.stand_key)
        self._forward()

    def _init_buffers(self) -> None:
        """Views into MuJoCo's arrays, index tables and scratch arrays of the per-tick methods, made once.

        MjData's arrays never move, so a view taken now always shows the current values; each
        ``data.<name>`` access, by contrast, builds a new numpy array (about as costly as a small op).
        """
        m, d, ids = self.model, self.data, self._ids
        nv = m.nv
        trunk = ids.trunk_body
        self._neg_torque_limit = -self.torque_limit_nm
        self._foot_body = tuple(int(b) for b in ids.foot_body)
        self._root_dofs = slice(ids.root_dof_adr, ids.root_dof_adr + 6)
        self._qpos, self._qvel, self._qacc = d.qpos, d.qvel, d.qacc
        self._qfrc_bias, self._qfrc_passive = d.qfrc_bias, d.qfrc_passive
        self._warning_counts = d.warning.number                # (mjNWARNING,) a view as well
        self._ctrl_joints = d.ctrl[ids.actuator_index] if isinstance(ids.actuator_index, slice) else None
        self._trunk_force, self._trunk_torque = d.xfrc_applied[trunk, :3], d.xfrc_applied[trunk, 3:]
        self._com = d.subtree_com[trunk]
        self._com_vel = d.subtree_linvel[trunk]
        self._R_trunk = d.xmat[trunk].reshape(3, 3)
        self._omega = d.qvel[ids.root_dof_adr + 3:ids.root_dof_adr + 6]
        # Joint rows as views when the robot file's joints are a run of the MJCF's, else buffers that
        # _refresh() gathers (per tick, before they are read); the foot centres always gathered (their
        # geoms are spread among the others).
        contiguous = isinstance(ids.joint_qpos_index, slice) and isinstance(ids.joint_dof_index, slice)
        self._joint_pos = d.qpos[ids.joint_qpos_index] if contiguous else np.zeros(N_JOINTS)
        self._joint_vel = d.qvel[ids.joint_dof_index] if contiguous else np.zeros(N_JOINTS)
        self._joint_bias = d.qfrc_bias[ids.joint_dof_index] if contiguous else np.zeros(N_JOINTS)
        self._gathered = () if contiguous else ((self._joint_pos, d.qpos, ids.joint_qpos_adr),
                                                (self._joint_vel, d.qvel, ids.joint_dof_adr),
                                                (self._joint_bias, d.qfrc_bias, ids.joint_dof_adr))
        self._foot_geom = ids.foot_geom
        self._geom_xpos = d.geom_xpos
        self._foot_centres = np.zeros((N_FEET, 3))
        self._angmom = d.subtree_angmom[trunk]
        # The robot's bodies (its tree under the trunk) are one run of body ids; their cinert rows.
        tree = _as_slice(np.flatnonzero(m.body_rootid == trunk), "robot's bodies")
        self._cinert_tree = d.cinert[tree]
        self._ones_tree = np.ones(tree.stop - tree.start)
        self._geom_body_name = tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(b)) or f"body{int(b)}"
                                     for b in m.geom_bodyid)
        # obstacle_strikes(): per robot geom its part's name, per terrain geom that can be struck its
        # kind ("hurdle", "platform", "slab": ground beside a gap, "floor": the gap's bottom) and name.
        legs = self.robot.leg_names
        self._part_name = tuple(f"{legs[role]}_foot" if role >= 0 else self._geom_body_name[g]
                                for g, role in enumerate(ids.contact_role))
        self._obstacle_geom: dict[int, tuple[str, str]] = {}
        for g in np.flatnonzero(ids.terrain_geom).tolist():
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            if name.startswith("terrain_box_"):
                index = int(name.split("_")[2])
                box = self.terrain.boxes[index] if index < len(self.terrain.boxes) else None
                self._obstacle_geom[g] = (box.kind, box.name) if box is not None else ("platform", name)
            elif name.startswith("ground_slab_"):
                self._obstacle_geom[g] = ("slab", name)
            elif name == "ground" and self.terrain.gaps:
                self._obstacle_geom[g] = ("floor", name)
        self._edge_normal_z_max = math.cos(math.radians(EDGE_NORMAL_TILT_MIN_DEG))
        # Scratch buffers, and views into them.
        self._foot_offset = np.array([0.0, 0.0, ids.foot_radius_m])
        self._points = np.zeros((N_FEET, 3))           # foot contact points, world
        self._point_rows = tuple(self._points)
        self._jac = np.zeros((N_FEET, 3, nv))          # their Jacobians
        self._jac_blocks = tuple(self._jac)
        self._jac_rows = self._jac.reshape(3 * N_FEET, nv)
        self._jac_dot = np.zeros((N_FEET, 3, nv))      # and time derivatives (stance feet only)
        self._jac_dot_blocks = tuple(self._jac_dot)
        self._jac_dot_rows = self._jac_dot.reshape(3 * N_FEET, nv)
        self._mass_matrix = np.zeros((nv, nv))
        self._mass_base_rows = self._mass_matrix[self._root_dofs]
        self._mass_joint_rows = (self._mass_matrix[ids.joint_dof_index] if isinstance(ids.joint_dof_index, slice)
                                 else None)
        self._contact_wrench = np.zeros(6)
        # Every robot-terrain contact has 3 or more dimensions (normal and two tangents in efc_force):
        # no explicit contact pairs, and condim >= 3 on both sides.
        # Geoms that cannot collide (drawn only: contype and conaffinity 0) do not count.
        colliding = (ids.robot_geom | ids.terrain_geom) & ((m.geom_contype != 0) | (m.geom_conaffinity != 0))
        self._contacts_3d = m.npair == 0 and bool(np.all(m.geom_condim[colliding] >= 3))
        # Inverse dynamics: the rows of its linear system are the base's 6 equations of motion and
        # 3 per leg (stance: the foot's acceleration is zero; swing: the leg's joint accelerations).
        # Square when nv = 6 + 12 (always for this robot), then solved by LAPACK's dgesv (kept in
        # Fortran order, LAPACK's: no transposition on the way in); numpy's solve costs twice the call.
        n_rows = 6 + 3 * N_FEET
        self._id_square = n_rows == nv
        self._id_matrix = np.zeros((n_rows, nv), order="F")
        self._id_rhs = np.zeros(n_rows)
        self._id_matrix_base, self._id_matrix_legs = self._id_matrix[:6], self._id_matrix[6:]
        self._id_rhs_base, self._id_rhs_legs = self._id_rhs[:6], self._id_rhs[6:]
        self._id_select = np.zeros((N_FEET, 3, nv))
        for k in range(N_FEET):
            self._id_select[k, np.arange(3), ids.joint_dof_adr[3 * k:3 * k + 3]] = 1.0
        # qpos, qvel of the last mj_forward this class made (see step()).
        self._forwarded: tuple[bytes, bytes] | None = None

    def _forward(self) -> None:
        """``mj_forward``, remembering the (qpos, qvel) it was made at for :meth:`step`."""
        mujoco.mj_forward(self.model, self.data)
        self._forwarded = (self._qpos.tobytes(), self._qvel.tobytes())
        self._refresh()

    def _refresh(self) -> None:
        """Gather the rows the per-tick methods read that are no views of MuJoCo's arrays (the foot centres,
        and the joints of a robot file whose legs run in another order than the MJCF's)."""
        np.take(self._geom_xpos, self._foot_geom, axis=0, out=self._foot_centres)
        for buffer, source, index in self._gathered:
            np.take(source, index, out=buffer)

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
        self._forward()
        return self.state()

    def place(self, com_pos_world_m: np.ndarray, R_world_body: np.ndarray, feet_world_m: np.ndarray,
              iterations: int = 8) -> tuple[MeasuredState, np.ndarray]:
        """Put the robot at rest with its whole-body COM, trunk rotation and foot contact points given.

        The legs are solved by :meth:`leg_inverse_kinematics`; as the legs carry mass, the
        trunk position is corrected until the COM is where asked (a few iterations).
        Velocities and warm starts are zeroed (``mj_resetData``). Returns the state and the
        joint angles (12,).

        Raises:
            SimulationError: a foot cannot be reached (out of reach or beyond a joint limit).
        """
        m, d, ids = self.model, self.data, self._ids
        com_des = np.asarray(com_pos_world_m, dtype=float).reshape(3)
        R = np.asarray(R_world_body, dtype=float).reshape(3, 3)
        feet = np.asarray(feet_world_m, dtype=float).reshape(N_FEET, 3)
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, R.reshape(9))
        mujoco.mj_resetData(m, d)
        root = ids.root_qpos_adr
        d.qpos[root + 3:root + 7] = quat
        trunk_pos = com_des.copy()
        q = self.stand_joint_pos_rad
        for _ in range(iterations):
            d.qpos[root:root + 3] = trunk_pos
            q, exact = self.leg_inverse_kinematics(feet, trunk_pos, R)
            if not exact.all():
                bad = ", ".join(self.robot.leg_names[k] for k in np.flatnonzero(~exact))
                raise SimulationError(f"place: foot {bad} cannot reach its position "
                                      f"(COM {np.round(com_des, 3).tolist()})")
            d.qpos[ids.joint_qpos_adr] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            trunk_pos = trunk_pos + (com_des - d.subtree_com[ids.trunk_body])
        d.qpos[root:root + 3] = trunk_pos
        q, _ = self.leg_inverse_kinematics(feet, trunk_pos, R)
        d.qpos[ids.joint_qpos_adr] = q
        self._forward()
        return self.state(), q

    @property
    def trunk_body_id(self) -> int:
        """MuJoCo id of the trunk body (``data.xpos[id]`` is the trunk origin)."""
        return self._ids.trunk_body

    @property
    def stand_joint_pos_rad(self) -> np.ndarray:
        """(12,) joint angles of the MJCF's stand keyframe, rad."""
        return self.model.key_qpos[self._ids.stand_key, self._ids.joint_qpos_adr].copy()

    def leg_inverse_kinematics(self, feet_world_m: np.ndarray, trunk_pos_world_m: np.ndarray | None = None,
                               R_world_body: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles (12,) putting the foot contact points at ``feet_world_m`` (4, 3), world, m.

        For the trunk pose given (default: the current one). The contact point is the sphere's
        bottom (world z), so the sphere centre goes ``foot_radius_m`` above it. Closed form
        (see :class:`_LegGeometry`); also returns (4,) bool, True where the foot is reached
        exactly (else the nearest reachable angles within the joint ranges).
        """
        d, ids = self.data, self._ids
        pos = d.xpos[ids.trunk_body] if trunk_pos_world_m is None else np.asarray(trunk_pos_world_m, float)
        R = d.xmat[ids.trunk_body].reshape(3, 3) if R_world_body is None else np.asarray(R_world_body, float)
        centres = np.asarray(feet_world_m, dtype=float).reshape(N_FEET, 3) + np.array([0.0, 0.0, ids.foot_radius_m])
        return self._legs.inverse((centres - pos) @ R)

    def leg_inverse_kinematics_body(self, centres_trunk_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles (12,) putting the foot sphere centres at ``centres_trunk_m`` (4, 3), trunk frame."""
        return self._legs.inverse(centres_trunk_m)

    def leg_retracted(self, joint_pos_rad: np.ndarray, length_m: float) -> np.ndarray:
        """(12,) joint angles with every leg pulled in along its hip-to-foot line to at most ``length_m``."""
        return self._legs.retract(joint_pos_rad, length_m)

    def leg_forward_kinematics_body(self, joint_pos_rad: np.ndarray) -> np.ndarray:
        """(4, 3) foot sphere centres in the trunk frame for joint angles (12,), closed form."""
        return self._legs.forward(joint_pos_rad)

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray, time_s: float = 0.0) -> MeasuredState:
        """Reset MuJoCo's data (warm starts included) and set the generalised state; for replay."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:] = np.asarray(qpos, dtype=float).reshape(m.nq)
        d.qvel[:] = np.asarray(qvel, dtype=float).reshape(m.nv)
        d.time = float(time_s)
        self._forward()
        return self.state()

    @property
    def qpos(self) -> np.ndarray:
        """(nq,) copy of the generalised positions (free joint: position, quaternion w x y z; then joints)."""
        return self.data.qpos.copy()

    @property
    def qvel(self) -> np.ndarray:
        """(nv,) copy of the generalised velocities (free joint: linear world, angular body; then joints)."""
        return self.data.qvel.copy()

    def set_trunk_force(self, force_world_n: np.ndarray) -> None:
        """Apply an external force, world frame, N, at the trunk's centre of mass until changed.

        A disturbance (a push), never part of a controller: held through every physics step
        of the following :meth:`step` calls. Pass zeros to remove it.
        """
        f = np.asarray(force_world_n, dtype=float).reshape(3)
        if not _all_finite(f):
            raise SimulationError(f"non-finite trunk force {f}")
        self._trunk_force[...] = f
        self._trunk_torque[...] = 0.0

    def clamp_torques(self, torques_nm: np.ndarray) -> tuple[np.ndarray, int]:
        """Clip (12,) joint torques, N m, to the motor limits; also return how many were clipped."""
        tau = np.asarray(torques_nm, dtype=float).reshape(N_JOINTS)
        if not _all_finite(tau):
            raise SimulationError(f"non-finite joint torque command at t = {self.data.time:.4f} s: {tau}")
        clipped = np.minimum(np.maximum(tau, self._neg_torque_limit), self.torque_limit_nm)  # np.clip's formula
        return clipped, int(np.count_nonzero(clipped != tau))

    def step(self, torques_nm: np.ndarray, n_substeps: int | None = None) -> int:
        """Hold (12,) joint torques, N m, for ``n_substeps`` physics steps (default: one control period).

        Torques beyond the motor limits are clipped. Returns the number of clipped joints.
        Afterwards the data is forwarded (``mj_forward``) at the new state, so kinematics,
        contacts and contact forces describe it (``mj_step`` alone leaves them one physics
        step behind).

        The first physics step reuses that forward pass when qpos and qvel are still the
        ones it was made at: ``mj_step2`` (actuation, constraint solve with the new torques
        and pushes, integration) instead of ``mj_step``, bit-identical to it. Edit the model
        between steps only with a ``mujoco.mj_forward`` after the edit.

        Raises:
            SimulationError: the torques are not finite or the simulation diverged.
        """
        m, d = self.model, self.data
        clipped, n_saturated = self.clamp_torques(torques_nm)
        if self._ctrl_joints is not None:
            self._ctrl_joints[...] = clipped
        else:
            d.ctrl[self._ids.actuator_index] = clipped
        n = self.n_substeps if n_substeps is None else n_substeps
        if n > 0 and self._forwarded == (self._qpos.tobytes(), self._qvel.tobytes()):
            mujoco.mj_step2(m, d)
            n -= 1
        for _ in range(n):
            mujoco.mj_step(m, d)
        self._forward()
        self._check_divergence()
        return n_saturated

    def _check_divergence(self) -> None:
        d = self.data
        if any(self._warning_counts.tolist()):             # any warning at all: look at the ones that matter
            warned = [w.name for w in _DIVERGENCE_WARNINGS if d.warning[w].number > 0]
            if warned:
                raise SimulationError(f"simulation diverged at t = {d.time:.4f} s "
                                      f"(MuJoCo warnings: {', '.join(warned)})")
        qpos, qvel, qacc = self._qpos, self._qvel, self._qacc
        # Finite when every entry is (squares overflowing, |x| > 1e154, go to the entrywise check).
        if not math.isfinite(qpos @ qpos + qvel @ qvel + qacc @ qacc) and not (
                np.isfinite(qpos).all() and np.isfinite(qvel).all() and np.isfinite(qacc).all()):
            raise SimulationError(f"simulation diverged at t = {d.time:.4f} s (NaN state)")

    # ---------------------------------------------------------------- measurements

    def state(self) -> MeasuredState:
        """The measured state now (see :class:`MeasuredState` for frames and units)."""
        mujoco.mj_subtreeVel(self.model, self.data)
        self._refresh()
        feet = [False] * N_FEET
        trunk_contact = False
        for _, role, _, _ in self._active_terrain_contacts():
            if role >= 0:
                feet[role] = True
            else:
                trunk_contact = True
        return MeasuredState._from_fresh_arrays(
            time_s=self.data.time,
            com_pos_world_m=self._com.copy(),
            com_vel_world_mps=self._com_vel.copy(),
            R_world_body=self._R_trunk.copy(),
            # A free joint's angular velocity is expressed in its body's frame.
            omega_body_radps=self._omega.copy(),
            foot_pos_world_m=self._foot_centres - self._foot_offset,
            joint_pos_rad=self._joint_pos.copy(),
            joint_vel_radps=self._joint_vel.copy(),
            foot_contact=np.array(feet),
            trunk_contact=trunk_contact,
        )

    def _active_terrain_contacts(self) -> list[tuple[int, int, float, int]]:
        """(contact index, role, sign, efc address) for each robot-terrain contact in the solver.

        ``role`` is the foot's leg index, or CONTACT_ROBOT for any other robot geom.
        ``sign`` is +1 when the robot geom is the contact's geom2: MuJoCo's contact force,
        rotated to the world frame, is the force geom1 applies on geom2. One pass over
        plain lists (a handful of contacts: cheaper than numpy's per-call cost).
        """
        d = self.data
        if d.ncon == 0:
            return []
        con = d.contact
        role = self._ids.contact_role
        found = []
        for i, ((g1, g2), adr) in enumerate(zip(con.geom.tolist(), con.efc_address.tolist())):
            if adr < 0:
                continue
            r1, r2 = role[g1], role[g2]
            if r1 == CONTACT_TERRAIN and r2 >= CONTACT_ROBOT:
                found.append((i, r2, 1.0, adr))
            elif r2 == CONTACT_TERRAIN and r1 >= CONTACT_ROBOT:
                found.append((i, r1, -1.0, adr))
        return found

    def contact_forces_world(self) -> np.ndarray:
        """(4, 3) force the terrain applies on each foot, world frame, N (zero when airborne).

        The sum over each foot's terrain contacts of MuJoCo's contact force (``mj_contactForce``:
        with the elliptic cone, the contact's constraint forces ``efc_force`` in its frame,
        normal then the two tangents), rotated to the world frame.
        """
        found = [c for c in self._active_terrain_contacts() if c[1] >= 0]
        if not found:
            return np.zeros((N_FEET, 3))
        d = self.data
        con = d.contact
        if not (self._contacts_3d and self.model.opt.cone == _ELLIPTIC):
            forces = np.zeros((N_FEET, 3))
            wrench = self._contact_wrench
            for i, k, sign, _ in found:
                mujoco.mj_contactForce(self.model, d, i, wrench)
                forces[k] += sign * con.frame[i].reshape(3, 3).T @ wrench[:3]
            return forces
        # Elliptic cone: mj_contactForce is efc_force[adr:adr + 3], read here in one pass. Plain
        # float arithmetic on a handful of contacts beats numpy's per-call cost.
        frames, efc = con.frame.tolist(), d.efc_force.tolist()
        rows = [[0.0, 0.0, 0.0] for _ in range(N_FEET)]
        for i, k, sign, adr in found:
            fn, f1, f2 = sign * efc[adr], sign * efc[adr + 1], sign * efc[adr + 2]
            # frame rows are the contact axes (normal, tangent 1, tangent 2) in world coordinates.
            n0, n1, n2, a0, a1, a2, b0, b1, b2 = frames[i]
            row = rows[k]
            row[0] += n0 * fn + a0 * f1 + b0 * f2
            row[1] += n1 * fn + a1 * f1 + b1 * f2
            row[2] += n2 * fn + a2 * f1 + b2 * f2
        return np.array(rows)

    def _foot_jacobians_full(self) -> tuple[np.ndarray, np.ndarray]:
        """(4, 3, nv) translational Jacobians of the foot contact points, world frame, and the points (4, 3).

        Both are this object's scratch buffers, overwritten by the next call: copy to keep.
        """
        m, d = self.model, self.data
        np.take(self._geom_xpos, self._foot_geom, axis=0, out=self._foot_centres)
        np.subtract(self._foot_centres, self._foot_offset, out=self._points)
        for jac, point, body in zip(self._jac_blocks, self._point_rows, self._foot_body):
            mujoco.mj_jac(m, d, jac, None, point, body)
        return self._jac, self._points

    def foot_jacobians_world(self) -> np.ndarray:
        """(4, 3, 12) translational Jacobians of the feet, world frame, m/rad; trunk held still.

        Row block k maps joint velocities to the velocity of the point of foot k's shank that
        is at its contact point now (where the ground force acts; a rolling sphere's contact
        point itself moves like the sphere centre). Column j is the robot file's joint j; the floating
        base's columns are dropped. A torque
        ``tau = -J[k].T @ f`` makes leg k push the ground with ``-f``, i.e. the ground push
        the robot with ``f`` (plus the legs' own gravity and inertia, see
        :meth:`inverse_dynamics_torques`).
        """
        jac, _ = self._foot_jacobians_full()
        return jac[:, :, self._ids.joint_dof_index].copy()

    # ---------------------------------------------------------------- control helpers

    def joint_pd(self, q_des_rad: np.ndarray, kp: float | np.ndarray, kd: float | np.ndarray,
                 qd_des_radps: np.ndarray | None = None) -> np.ndarray:
        """(12,) joint torques, N m: ``kp (q_des - q) + kd (qd_des - qd)``; gains per joint or scalar.

        Units: kp in N m/rad, kd in N m s/rad; ``qd_des`` defaults to zero. Not clamped.
        """
        tau = np.asarray(kp) * (np.asarray(q_des_rad, dtype=float) - self._joint_pos)
        if qd_des_radps is None:
            tau -= np.asarray(kd) * self._joint_vel
        else:
            tau += np.asarray(kd) * (np.asarray(qd_des_radps, dtype=float) - self._joint_vel)
        return tau

    def gravity_coriolis_torques(self) -> np.ndarray:
        """(12,) joint part of MuJoCo's bias force (gravity + Coriolis/centrifugal), N m.

        At rest it is the torque each joint needs to hold its own leg's weight when the
        trunk is held; add ``-J.T f`` for the ground forces.
        """
        return self._joint_bias.copy()

    def inverse_dynamics_torques(self, foot_forces_world_n: np.ndarray, contact_mask: np.ndarray,
                                 qdd_joints_des_radps2: np.ndarray | None = None) -> np.ndarray:
        """(12,) joint torques, N m, that make the ground push with the given forces, legs' dynamics included.

        Solves the whole-body equations at the current state, ``M qdd + h = S^T tau + passive
        + sum_k J_k^T f_k``, for the torques together with the base and joint accelerations,
        assuming stance feet (``contact_mask``) stay put (``J_k qdd + dJ_k qd = 0``) and swing
        joints accelerate as ``qdd_joints_des`` (default 0). Unlike ``-J^T f`` this pays for
        the legs' gravity and for accelerating the legs along with the body. Joint dry
        friction is not included; torques are not clamped.

        The accelerations solve a square system (the base's 6 unactuated rows of the equations
        of motion, 3 rows per leg: its stance constraint or its swing accelerations) by LU;
        were it singular (a stance leg fully straight, which the knee's range prevents),
        by least squares. Then ``tau = (M qdd + h - passive - sum_k J_k^T f_k)`` on the joints.

        Args:
            foot_forces_world_n: (4, 3) planned forces of the ground on each foot, world, N.
            contact_mask: (4,) bool, feet in stance; other feet get no force.
            qdd_joints_des_radps2: (12,) desired joint accelerations, rad/s^2, used for swing legs only.
        """
        m, d = self.model, self.data
        forces = np.asarray(foot_forces_world_n, dtype=float).reshape(3 * N_FEET)
        stance = np.asarray(contact_mask, dtype=bool).reshape(N_FEET).tolist()
        qdd_des = (None if qdd_joints_des_radps2 is None
                   else np.asarray(qdd_joints_des_radps2, dtype=float).reshape(N_JOINTS))
        mujoco.mj_fullM(m, d, self._mass_matrix)
        self._foot_jacobians_full()
        if not all(stance):
            forces = forces.copy()
            for k in range(N_FEET):
                if not stance[k]:
                    forces[3 * k:3 * k + 3] = 0.0
        rhs_dyn = self._qfrc_passive - self._qfrc_bias
        rhs_dyn += forces @ self._jac_rows                       # = M qdd - S^T tau, with sum_k J_k^T f_k

        rows, rhs = self._id_matrix, self._id_rhs
        self._id_matrix_base[...] = self._mass_base_rows          # unactuated rows: no torque
        self._id_rhs_base[...] = rhs_dyn[self._root_dofs]
        self._id_matrix_legs[...] = self._jac_rows                # stance: J_k qdd = -dJ_k qd
        for k in range(N_FEET):
            if stance[k]:
                mujoco.mj_jacDot(m, d, self._jac_dot_blocks[k], None, self._point_rows[k], self._foot_body[k])
        np.negative(self._jac_dot_rows @ self._qvel, out=self._id_rhs_legs)
        for k in range(N_FEET):
            if not stance[k]:                                     # swing: qdd_leg = qdd_des
                r = slice(6 + 3 * k, 9 + 3 * k)
                rows[r] = self._id_select[k]
                rhs[r] = 0.0 if qdd_des is None else qdd_des[3 * k:3 * k + 3]
        qdd = None
        if self._id_square:
            _, _, qdd, info = _dgesv(rows, rhs)
            if info != 0 or not _all_finite(qdd):
                qdd = None
        if qdd is None:
            # Least squares so that a straight (singular) stance leg still yields an answer.
            qdd = np.linalg.lstsq(rows, rhs, rcond=None)[0]
        joint_rows = self._mass_joint_rows if self._mass_joint_rows is not None else self._mass_matrix[self._ids.joint_dof_index]
        return joint_rows @ qdd - rhs_dyn[self._ids.joint_dof_index]

    # ---------------------------------------------------------------- whole-body contact and momentum (tracking)

    def centroidal_angular_velocity_body(self) -> np.ndarray:
        """(3,) the whole robot's average angular velocity in the trunk frame, rad/s: ``R^T I_c^-1 L_c``.

        ``L_c`` is the angular momentum of every body about the whole-robot COM and ``I_c``
        their composite inertia about it (world axes), ``R`` the trunk's rotation. This is
        the angular velocity of the single rigid body the planner models, the one the flight
        keeps (with ``L_c``); while the legs move relative to the trunk (feet planted, the
        trunk rolling over them) it differs from the trunk's own rate,
        :attr:`MeasuredState.omega_body_radps`.
        """
        mujoco.mj_subtreeVel(self.model, self.data)
        # _composite_inertia_world's sum, as one matrix-vector product over the tree's cinert rows;
        # then the 3 x 3 solve by cofactors and R^T, in float arithmetic (numpy's solve alone
        # costs more than all of it).
        xx, yy, zz, xy, xz, yz = (self._ones_tree @ self._cinert_tree)[:6].tolist()
        lx, ly, lz = self._angmom.tolist()
        c00, c01, c02 = yy * zz - yz * yz, xz * yz - xy * zz, xy * yz - xz * yy
        c11, c12, c22 = xx * zz - xz * xz, xy * xz - xx * yz, xx * yy - xy * xy
        det = xx * c00 + xy * c01 + xz * c02
        wx = (c00 * lx + c01 * ly + c02 * lz) / det
        wy = (c01 * lx + c11 * ly + c12 * lz) / det
        wz = (c02 * lx + c12 * ly + c22 * lz) / det
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = self._R_trunk.tolist()
        return np.array([r00 * wx + r10 * wy + r20 * wz, r01 * wx + r11 * wy + r21 * wz,
                         r02 * wx + r12 * wy + r22 * wz])

    def terrain_contact_bodies(self) -> tuple[str, ...]:
        """Names of the robot bodies touching the terrain now through a geom other than a foot (sorted, unique).

        ``MeasuredState.trunk_contact`` says whether there is any; this says which (``"trunk"``,
        ``"FR_shank"``, ``"HL_thigh"``, ...). A contact counts once the solver holds it.
        """
        d = self.data
        if d.ncon == 0:
            return ()
        con = d.contact
        role, body_name = self._ids.contact_role, self._geom_body_name
        names: set[str] = set()
        for (g1, g2), adr in zip(con.geom.tolist(), con.efc_address.tolist()):
            if adr < 0:
                continue
            r1, r2 = role[g1], role[g2]
            if r1 == CONTACT_TERRAIN and r2 == CONTACT_ROBOT:
                names.add(body_name[g2])
            elif r2 == CONTACT_TERRAIN and r1 == CONTACT_ROBOT:
                names.add(body_name[g1])
        return tuple(sorted(names))

    def obstacle_strikes(self) -> tuple[ObstacleStrike, ...]:
        """The robot's contacts with obstacles now (see :class:`ObstacleStrike`), in MuJoCo's contact order.

        Standing on the ground, on a box's top or on the ground beside a gap is no strike. A
        contact strikes when it is with a hurdle (any contact), with a platform's side or rim
        or the side of the ground at a gap (its normal tilted more than
        :data:`EDGE_NORMAL_TILT_MIN_DEG` from vertical), or with the floor of a gap. Gaps are
        named by the nearest gap edge (a wall) or the gap containing the point (the floor).
        A contact counts once the solver holds it.
        """
        d = self.data
        if d.ncon == 0 or not self._obstacle_geom:
            return ()
        con = d.contact
        role, obstacle = self._ids.contact_role, self._obstacle_geom
        found: list[ObstacleStrike] = []
        for i, ((g1, g2), adr) in enumerate(zip(con.geom.tolist(), con.efc_address.tolist())):
            if adr < 0:
                continue
            if role[g1] == CONTACT_TERRAIN and role[g2] >= CONTACT_ROBOT:
                terrain_geom, robot_geom = g1, g2
            elif role[g2] == CONTACT_TERRAIN and role[g1] >= CONTACT_ROBOT:
                terrain_geom, robot_geom = g2, g1
            else:
                continue
            what = obstacle.get(terrain_geom)
            if what is None:
                continue
            kind, name = what
            pos = con.pos[i]
            on_side = abs(float(con.frame[i][2])) < self._edge_normal_z_max
            if kind == "hurdle":
                label = f"hurdle '{name}'"
            elif kind == "platform" and on_side:
                label = f"the edge of platform '{name}'"
            elif kind == "slab" and on_side:
                label = f"the wall of gap {self._gap_name(float(pos[0]), wall=True)}"
            elif kind == "floor":
                label = f"the floor of gap {self._gap_name(float(pos[0]), wall=False)}"
            else:
                continue
            found.append(ObstacleStrike(part=self._part_name[robot_geom], obstacle=label,
                                        pos_world_m=(float(pos[0]), float(pos[1]), float(pos[2]))))
        return tuple(found)

    def _gap_name(self, x_m: float, wall: bool) -> str:
        """The quoted name of the terrain's gap nearest ``x_m`` (by its nearest edge for a wall, else
        the gap holding ``x_m`` first); ``''`` when the terrain lists no gap."""
        gaps = self.terrain.gaps
        if not gaps:
            return "''"

        def distance(g: Gap) -> float:
            edge = min(abs(x_m - g.x_min_m), abs(x_m - g.x_max_m))
            return 0.0 if not wall and g.x_min_m <= x_m <= g.x_max_m else edge

        return f"'{min(gaps, key=distance).name}'"


# --- geometry for recordings ---
# What jumpcli.report.recording needs to draw the robot without importing mujoco: each geom of the
# MJCF in its body's frame, and the world poses of those bodies along a qpos trajectory.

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
    ids = _RobotIds.resolve(model, robot or default_robot())
    if not np.all(model.jnt_limited[ids.joint]) or not np.all(model.actuator_ctrllimited[ids.actuator]):
        raise SimulationError("every joint and motor must be limited")
    torque = model.actuator_ctrlrange[ids.actuator].copy()
    forced = model.actuator_forcelimited[ids.actuator].astype(bool)
    force = model.actuator_forcerange[ids.actuator]
    torque[forced, 0] = np.maximum(torque[forced, 0], force[forced, 0])
    torque[forced, 1] = np.minimum(torque[forced, 1], force[forced, 1])
    return JointLimits(angle_rad=model.jnt_range[ids.joint].copy(), torque_nm=torque,
                       qpos_adr=ids.joint_qpos_adr.copy(), dof_adr=ids.joint_dof_adr.copy())
