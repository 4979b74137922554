"""The robot's MuJoCo scene: its MJCF (servos swapped for torque motors, variants applied) plus the terrain."""

from __future__ import annotations

import html
import math
import xml.etree.ElementTree as ET
from collections import deque
from dataclasses import dataclass

import mujoco
import numpy as np

from jumpcli.errors import InputError, SimulationError
from jumpcli.robots.description import RobotDescription, default_robot
from jumpcli.plan.terrain import GAP_DEPTH_M, Terrain
from jumpcli.robots.params import payload_box_from_trunk_m
from jumpcli.sim.mjcf import read_mjcf

# Ground friction for load_model(): between MIT's simulator (0.5) and the paper's 1.5.
DEFAULT_FRICTION_MU: float = 1.0
# Half side of the ground plane's slabs when gaps cut it: far beyond any motion.
GROUND_HALF_EXTENT_M: float = 50.0
# Terrain geoms: collide with robot geoms only (robot: contype 1, conaffinity 0); priority 1
# makes their friction and condim the contact's, so friction_mu is what the robot gets.
_TERRAIN_GEOM_ATTRS: str = 'contype="0" conaffinity="1" condim="3" priority="1"'
# MuJoCo's default torsional and rolling friction (condim 3 uses neither).
_TORSION_ROLL_FRICTION: str = "0.005 0.0001"
ELLIPTIC_CONE = int(mujoco.mjtCone.mjCONE_ELLIPTIC)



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


# MuJoCo's warnings (a NaN in an MJCF, an unstable simulation) go here instead of its own printf to stderr,
# which would add lines to the one-line errors: a simulation's failure is read from its warning counters
# (jumpcli.sim.simulation), a bad model from its numbers (check_model_numbers).
MUJOCO_WARNINGS: deque[str] = deque(maxlen=20)
mujoco.set_mju_user_warning(MUJOCO_WARNINGS.append)


def one_line(exc: BaseException) -> str:
    """A MuJoCo compiler message (an error, then the element and line) as one line."""
    return "; ".join(ln.strip() for ln in str(exc).splitlines() if ln.strip())


def mjcf_error(desc: RobotDescription, exc: BaseException) -> InputError:
    """The robot file's error for MuJoCo refusing its MJCF with ``exc``: one line naming both."""
    return InputError(f"{desc.source}: mjcf: MuJoCo could not compile {desc.mjcf_path}: {one_line(exc)}")


def robot_model(robot: RobotDescription | None = None) -> mujoco.MjModel:
    """The robot's MJCF compiled from its file, as authored (includes and asset files found beside it)."""
    desc = robot or default_robot()
    try:
        return mujoco.MjModel.from_xml_path(str(desc.mjcf_path))
    except ValueError as exc:
        raise mjcf_error(desc, exc) from None


# The model's numbers that must be finite, by the kind of element they belong to; those of them that MuJoCo
# takes negative though the simulation then diverges (a negative armature makes the mass matrix indefinite).
_FINITE_FIELDS: tuple[tuple[str, mujoco.mjtObj], ...] = (
    ("body_pos", mujoco.mjtObj.mjOBJ_BODY), ("body_quat", mujoco.mjtObj.mjOBJ_BODY),
    ("body_ipos", mujoco.mjtObj.mjOBJ_BODY), ("body_iquat", mujoco.mjtObj.mjOBJ_BODY),
    ("body_mass", mujoco.mjtObj.mjOBJ_BODY), ("body_inertia", mujoco.mjtObj.mjOBJ_BODY),
    ("geom_size", mujoco.mjtObj.mjOBJ_GEOM), ("geom_pos", mujoco.mjtObj.mjOBJ_GEOM),
    ("jnt_range", mujoco.mjtObj.mjOBJ_JOINT), ("dof_armature", mujoco.mjtObj.mjOBJ_DOF),
    ("dof_damping", mujoco.mjtObj.mjOBJ_DOF), ("dof_frictionloss", mujoco.mjtObj.mjOBJ_DOF),
    ("actuator_forcerange", mujoco.mjtObj.mjOBJ_ACTUATOR), ("actuator_ctrlrange", mujoco.mjtObj.mjOBJ_ACTUATOR),
    ("actuator_gear", mujoco.mjtObj.mjOBJ_ACTUATOR), ("key_qpos", mujoco.mjtObj.mjOBJ_KEY),
)
_NON_NEGATIVE_FIELDS: tuple[str, ...] = ("dof_armature", "dof_damping", "dof_frictionloss")
# Bounds on magnitudes no legged robot comes near (a 100 m limb, a 10 t body): beyond them the robot's
# measurement overflows (a 1e308 m geom made the leg Jacobians' products inf: exit 1, OverflowError).
_MAGNITUDE_MAX: dict[str, tuple[float, str]] = {
    "body_pos": (100.0, "m"), "body_ipos": (100.0, "m"), "geom_size": (100.0, "m"), "geom_pos": (100.0, "m"),
    "body_mass": (1e4, "kg"), "body_inertia": (1e4, "kg m^2"),
}


def check_model_numbers(model: mujoco.MjModel, desc: RobotDescription) -> None:
    """InputError naming the robot file, its MJCF and the first element whose number is not finite, whose
    armature, damping or friction loss is negative (MuJoCo compiles both; the simulation then diverges), or
    whose length, mass or inertia is beyond :data:`_MAGNITUDE_MAX`."""
    for field_name, obj in _FINITE_FIELDS:
        raw = np.asarray(getattr(model, field_name))
        values = raw.reshape(raw.shape[0], -1)
        if values.size == 0:
            continue
        bad_row = np.flatnonzero(~np.isfinite(values).all(axis=1))
        why = "is not finite"
        if not bad_row.size and field_name in _NON_NEGATIVE_FIELDS:
            bad_row, why = np.flatnonzero((values < 0).any(axis=1)), "is negative"
        if not bad_row.size and field_name in _MAGNITUDE_MAX:
            top, unit = _MAGNITUDE_MAX[field_name]
            bad_row, why = np.flatnonzero((np.abs(values) > top).any(axis=1)), f"is beyond {top:g} {unit}"
        if bad_row.size:
            i = int(bad_row[0])
            # A degree of freedom is named by its joint.
            owner_obj, owner = ((mujoco.mjtObj.mjOBJ_JOINT, int(model.dof_jntid[i])) if obj == mujoco.mjtObj.mjOBJ_DOF
                                else (obj, i))
            kind = owner_obj.name[len("mjOBJ_"):].lower()
            name = mujoco.mj_id2name(model, owner_obj, owner) or f"#{owner}"
            raise InputError(f"{desc.source}: mjcf: {desc.mjcf_path.name}: {field_name.split('_', 1)[1]} of {kind} "
                             f"'{name}' {why} ({values[i].tolist()})")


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
    root = read_mjcf(desc.mjcf_path, desc.source)
    root.set("model", f"{desc.name}_scene")
    authored = robot_model(desc) if (desc.actuators == "position" or not variant.is_nominal) else None
    if desc.actuators == "position":
        _swap_servos(root, desc, authored)
    if not variant.is_nominal:
        box = (payload_box_from_trunk_m(trunk_collision_box_m(authored, mujoco.mj_name2id(authored, mujoco.mjtObj.mjOBJ_BODY,
                                                                             desc.trunk)))
               if variant.payload_kg > 0.0 else (0.0, 0.0, 0.0))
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
        raise SimulationError(f"MuJoCo could not compile the scene: {one_line(exc)}") from exc


def load_scene(terrain: Terrain, friction_mu: float, variant: RobotVariant = NOMINAL_ROBOT, *,
               robot: RobotDescription | None = None) -> mujoco.MjModel:
    """Compile :func:`build_scene_xml` into a model. Raises SimulationError if MuJoCo rejects it."""
    return compile_scene_xml(build_scene_xml(terrain, friction_mu, variant, robot=robot))


def load_model(friction_mu: float = DEFAULT_FRICTION_MU, *, robot: RobotDescription | None = None) -> mujoco.MjModel:
    """The robot on flat ground at z = 0 with friction ``friction_mu``."""
    return load_scene(Terrain(), friction_mu, robot=robot)


def trunk_collision_box_m(model: mujoco.MjModel, trunk_body: int) -> tuple[float, float, float]:
    """Full sides (x, y, z) of the bounding box of the trunk body's colliding geoms, trunk frame, m."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for g in np.flatnonzero(model.geom_bodyid == trunk_body):
        if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
            continue
        centre, half = model.geom_aabb[g, :3], model.geom_aabb[g, 3:]
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, model.geom_quat[g])
        corners = (np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T * half + centre)
        pts = corners @ R.reshape(3, 3).T + model.geom_pos[g]
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    return tuple(float(v) for v in (hi - lo)) if np.all(np.isfinite(lo)) else (0.0, 0.0, 0.0)  # type: ignore[return-value]
