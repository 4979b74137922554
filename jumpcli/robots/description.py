"""A robot is a folder of data: an MJCF and a robot file naming what the MJCF cannot tell.

The robot file (YAML, read by :mod:`jumpcli.yamlio`) names the trunk body, the four legs in the
order of every per-leg array of jumpcli (each leg's name, its abduction, hip and knee joints and
its foot, a sphere geom), how the MJCF drives the joints (``position`` servos, replaced by torque
motors in every scene jumpcli simulates, or ``motor``: torque motors already) and the standing
keyframe. Everything else (masses, inertias, hip positions, link lengths, limits, gains, force
bounds, speeds) is derived from the compiled model by :func:`jumpcli.sim.measure.robot_params`.

This module validates the file into a frozen :class:`RobotDescription` (one line naming the file
and the field on a bad one, exit 2, like a motion file) and finds robots: a bundled name
(``jumpcli/robots/<name>/robot.yaml``) or a path to a robot file. It does not import MuJoCo.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from jumpcli.errors import InputError
from jumpcli.fields import FieldChecker, kind
from jumpcli.yamlio import read_yaml

__all__ = [
    "ACTUATOR_KINDS",
    "DEFAULT_ROBOT",
    "LegDescription",
    "RobotDescription",
    "SERVO_DAMPING",
    "bundled_robots",
    "default_robot",
    "load_robot_file",
    "resolve_robot",
]

ACTUATOR_KINDS: tuple[str, ...] = ("motor", "position")
# What the scene does with the joints' damping when it replaces position servos by torque motors:
# keep it (a real damper), or drop it (it stood in for the servos' derivative term).
SERVO_DAMPING: tuple[str, ...] = ("keep", "drop")
DEFAULT_ROBOT: str = "mini_cheetah"
ROBOT_FILE_NAME: str = "robot.yaml"
N_LEGS: int = 4
_TOP_KEYS: tuple[str, ...] = ("name", "description", "mjcf", "trunk", "actuators", "servo_damping",
                              "stand_keyframe", "legs")
_LEG_KEYS: tuple[str, ...] = ("name", "abduction", "hip", "knee", "foot")
NAME_MAX: int = 64


@dataclass(frozen=True)
class LegDescription:
    """One leg as the robot file names it: the leg, its three joints from the trunk outwards, its foot geom."""

    name: str
    abduction: str
    hip: str
    knee: str
    foot: str

    @property
    def joints(self) -> tuple[str, str, str]:
        return (self.abduction, self.hip, self.knee)


@dataclass(frozen=True)
class RobotDescription:
    """A validated robot file.

    Attributes:
        name: the robot's name (tables, plan and rollout files; ``robot: <name>`` of a bundled one).
        description: free text.
        source: the robot file's path as given (error messages).
        mjcf_path: the MJCF, absolute.
        mjcf_sha256: SHA-256 of the MJCF file's bytes (recorded in plan and rollout files).
        trunk: the body carrying the free joint; its frame is jumpcli's body frame (x forward, y left, z up).
        actuators: ``"motor"`` (gear-1 torque motors, limit = ``ctrlrange`` within ``forcerange``) or
            ``"position"`` (servos: every scene replaces them by torque motors limited to their ``forcerange``).
        servo_damping: for position servos, whether the joints' damping is kept in the torque-motor
            scene (``"keep"``) or dropped (``"drop"``: it modelled the servos' derivative term).
        stand_keyframe: the keyframe of the standing pose (its joint angles).
        legs: the four legs, in the order of every per-leg array of jumpcli.
        bundled: shipped with jumpcli (``jumpcli/robots/<name>/``).
    """

    name: str
    description: str
    source: str
    mjcf_path: Path
    mjcf_sha256: str
    trunk: str
    actuators: str
    servo_damping: str
    stand_keyframe: str
    legs: tuple[LegDescription, ...]
    bundled: bool = False

    @property
    def leg_names(self) -> tuple[str, ...]:
        return tuple(leg.name for leg in self.legs)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """(12,) the MJCF joint names, leg-major (abduction, hip, knee per leg): the order of every joint array."""
        return tuple(j for leg in self.legs for j in leg.joints)

    @property
    def foot_geoms(self) -> tuple[str, ...]:
        return tuple(leg.foot for leg in self.legs)

    @property
    def robot_file(self) -> Path:
        return Path(self.source)

    def record(self) -> dict[str, Any]:
        """The description as plan and rollout headers record it (JSON types)."""
        return {"name": self.name, "file": str(Path(self.source).resolve()), "bundled": self.bundled,
                "mjcf": str(self.mjcf_path), "mjcf_sha256": self.mjcf_sha256, "trunk": self.trunk,
                "actuators": self.actuators, "servo_damping": self.servo_damping,
                "stand_keyframe": self.stand_keyframe,
                "legs": [{"name": g.name, "abduction": g.abduction, "hip": g.hip, "knee": g.knee, "foot": g.foot}
                         for g in self.legs]}

    @classmethod
    def from_record(cls, record: Any, where: str) -> "RobotDescription":
        """A description back from :meth:`record` (a rollout's header: its scene MJCF is self-contained, so the
        robot file need not exist any more). Raises InputError naming ``where`` on a malformed record."""
        ck = _Checker(where)
        if not isinstance(record, dict):
            raise ck.fail("robot", f"expected a mapping, got {kind(record)}")
        top = ck.mapping(record, "robot", ("name", "file", "bundled", "mjcf", "mjcf_sha256", "trunk", "actuators",
                                           "servo_damping", "stand_keyframe", "legs"))
        for key in ("name", "file", "mjcf", "mjcf_sha256", "trunk", "actuators", "servo_damping", "stand_keyframe"):
            ck.string(top.get(key), f"robot.{key}")
        legs = _legs(ck, top.get("legs"), "robot.legs")
        return cls(name=top["name"], description="", source=top["file"], mjcf_path=Path(top["mjcf"]),
                   mjcf_sha256=top["mjcf_sha256"], trunk=top["trunk"],
                   actuators=ck.choice(top["actuators"], "robot.actuators", ACTUATOR_KINDS),
                   servo_damping=ck.choice(top["servo_damping"], "robot.servo_damping", SERVO_DAMPING),
                   stand_keyframe=top["stand_keyframe"], legs=legs, bundled=bool(top.get("bundled", False)))


class _Checker(FieldChecker):
    """A :class:`jumpcli.fields.FieldChecker` whose names may be missing (``None``: the field is absent)."""

    def string(self, value: Any, field_name: str) -> str:
        if value is None:
            raise self.fail(field_name, "missing")
        return super().string(value, field_name)


def _legs(ck: _Checker, value: Any, field: str) -> tuple[LegDescription, ...]:
    if not isinstance(value, list):
        raise ck.fail(field, f"expected a list of {N_LEGS} legs, got {kind(value)}")
    if len(value) != N_LEGS:
        raise ck.fail(field, f"a quadruped has {N_LEGS} legs, got {len(value)}")
    legs = []
    for k, item in enumerate(value):
        where = f"{field}[{k}]"
        if not isinstance(item, dict):
            raise ck.fail(where, f"expected a mapping of name, abduction, hip, knee and foot, got {kind(item)}")
        it = ck.mapping(item, where, _LEG_KEYS)
        legs.append(LegDescription(*(ck.string(it.get(key), f"{where}.{key}") for key in _LEG_KEYS)))
    for attr in _LEG_KEYS:
        seen: dict[str, int] = {}
        for k, leg in enumerate(legs):
            v = getattr(leg, attr)
            if v in seen:
                raise ck.fail(f"{field}[{k}].{attr}", f"{v!r} is leg {seen[v]}'s too: every leg names its own")
            seen[v] = k
    joints = [j for leg in legs for j in leg.joints]
    if len(set(joints)) != len(joints):
        dup = next(j for j in joints if joints.count(j) > 1)
        raise ck.fail(field, f"joint {dup!r} is named twice: each leg has its own abduction, hip and knee")
    for k, leg in enumerate(legs):
        if not (leg.name.replace("_", "").isalnum() and len(leg.name) <= 16):
            raise ck.fail(f"{field}[{k}].name", f"use up to 16 letters, digits or '_', got {leg.name!r}")
    return tuple(legs)


@lru_cache(maxsize=32)
def _sha256(path: Path, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@lru_cache(maxsize=32)
def _parse(path: Path, mtime_ns: int, size: int) -> RobotDescription:
    return _load(path)


def load_robot_file(path: Path | str) -> RobotDescription:
    """Read and validate a robot file; its MJCF is hashed (both cached while the files are unchanged).

    Raises:
        InputError: the file is missing, not YAML, or a field is missing, unknown or malformed, or the
            MJCF it names does not exist: one line naming the file and the field.
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p}: a folder, not a robot file")
    try:
        st = p.stat()
    except OSError:
        raise InputError(f"{p}: no such robot file") from None
    desc = _parse(p.resolve(), st.st_mtime_ns, st.st_size)
    if desc.source != str(p):
        desc = dataclasses.replace(desc, source=str(p))
    try:
        mst = desc.mjcf_path.stat()
    except OSError:
        raise InputError(f"{p}: mjcf: {desc.mjcf_path} does not exist") from None
    return dataclasses.replace(desc, mjcf_sha256=_sha256(desc.mjcf_path, mst.st_mtime_ns, mst.st_size))


def _load(path: Path) -> RobotDescription:
    data, _ = read_yaml(path)
    src = str(path)
    ck = _Checker(src)
    if not isinstance(data, dict):
        raise ck.fail("<top level>", "expected a mapping of the robot's fields")
    top = ck.mapping(data, "", _TOP_KEYS)
    name = ck.string(top.get("name"), "name")
    if not (all(ch.isalnum() or ch in "-_." for ch in name) and name[0].isalnum() and len(name) <= NAME_MAX):
        raise ck.fail("name", f"use letters, digits, '-', '_' or '.', starting with a letter or digit, "
                              f"at most {NAME_MAX} characters, got {name!r}")
    description = ck.text(top.get("description"), "description")
    mjcf_rel = ck.string(top.get("mjcf"), "mjcf")
    mjcf = (path.parent / mjcf_rel).resolve()
    if not mjcf.is_file():
        raise ck.fail("mjcf", f"{mjcf_rel} (relative to the robot file) does not exist")
    actuators = ck.choice(top.get("actuators"), "actuators", ACTUATOR_KINDS)
    servo_damping = ck.choice(top.get("servo_damping", "keep"), "servo_damping", SERVO_DAMPING)
    if actuators == "motor" and "servo_damping" in top:
        raise ck.fail("servo_damping", "only for position servos (actuators: position), which the scene replaces")
    bundled_dir = _bundled_dir()
    return RobotDescription(
        name=name, description=" ".join(description.split()), source=src, mjcf_path=mjcf, mjcf_sha256="",
        trunk=ck.string(top.get("trunk"), "trunk"), actuators=actuators, servo_damping=servo_damping,
        stand_keyframe=ck.string(top.get("stand_keyframe"), "stand_keyframe"),
        legs=_legs(ck, top.get("legs"), "legs"),
        bundled=path.parent.parent == bundled_dir and path.parent.name == name)


def _bundled_dir() -> Path:
    return Path(__file__).resolve().parent


def bundled_robots() -> dict[str, Path]:
    """The bundled robots' files by name (``jumpcli/robots/<name>/robot.yaml``), sorted."""
    return {p.parent.name: p for p in sorted(_bundled_dir().glob(f"*/{ROBOT_FILE_NAME}"))}


def default_robot() -> RobotDescription:
    """The robot of a motion that names none: the bundled :data:`DEFAULT_ROBOT`."""
    return load_robot_file(bundled_robots()[DEFAULT_ROBOT])


def resolve_robot(arg: str, relative_to: Path | None = None, field: str = "robot") -> RobotDescription:
    """The robot ``arg`` names: a bundled robot's name, or a path to a robot file (relative to
    ``relative_to``, a folder, when given: a motion file's folder; else the working directory).

    A path is anything with a ``/`` or ending in ``.yaml``; a folder stands for its ``robot.yaml``.

    Raises:
        InputError: no such robot (with a did-you-mean among the bundled ones), or a bad robot file.
    """
    if not isinstance(arg, str) or not arg.strip():
        raise InputError(f"{field}: expected a bundled robot's name or a robot file, got {arg!r}")
    bundled = bundled_robots()
    looks_like_path = "/" in arg or arg.endswith((".yaml", ".yml"))
    if not looks_like_path:
        if arg in bundled:
            return load_robot_file(bundled[arg])
        near = difflib.get_close_matches(arg, bundled, n=1)
        hint = f" (did you mean '{near[0]}'?)" if near else f" (bundled: {', '.join(bundled)}; or a path to a robot file)"
        raise InputError(f"{field}: unknown robot {arg!r}{hint}")
    p = Path(arg).expanduser()
    if not p.is_absolute() and relative_to is not None:
        p = relative_to / p
    if p.is_dir():
        p = p / ROBOT_FILE_NAME
    if not p.is_file():
        raise InputError(f"{field}: {arg}: no such robot file" + (f" (looked for {p})" if str(p) != arg else ""))
    return load_robot_file(p)
