"""The plan file: one ``.npz`` holding every array of a :class:`~jumpcli.plan.planner.Plan` and a JSON header.

Layout (schema version :data:`SCHEMA_VERSION`, documented in the README):

* ``header``: a 0-d unicode array with a JSON object: ``kind`` ("jumpcli-plan"),
  ``schema_version``, ``jumpcli_version``, ``dependencies`` (package versions),
  ``created_utc``, ``motion`` (name, source, sha256 and the motion file's full text),
  ``robot`` (the robot planned for: its name, robot file, MJCF and the MJCF's SHA-256, trunk, legs;
  :meth:`jumpcli.robots.description.RobotDescription.record`),
  ``planning`` (the options it was planned with: ``solver`` as asked, ``max_iter``, ``riccati``; ``code``, the
  planning source's SHA-256)
  and the scalar fields of each group (``reference``, ``stats``, ``prediction``,
  ``tracking``).
* one array per array field, named ``<group>.<field>`` (groups: ``plan``,
  ``reference``, ``prediction``, ``tracking``), in SI units and the frames named in
  :mod:`jumpcli.plan.planner`.

Everything loads with ``numpy.load(path, allow_pickle=False)``; :func:`load_plan` reads
every array at once and checks each one's shape, dtype and finiteness and each header
field's type, so a corrupt or tampered file fails at load (exit 5), not in the tracker.
Writes are atomic (:mod:`jumpcli.atomic`), so an interrupted or failed plan never leaves
a partial file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from jumpcli import __version__
from jumpcli.cache import package_version
from jumpcli.atomic import atomic_path, check_writable
from jumpcli.plan.choices import Choice, apply_choices
from jumpcli.constants import N_FEET
from jumpcli.errors import InputError, PlanFileError
from jumpcli.plan.linearize import N_CONTROL, N_STATE
from jumpcli.plan.motion import motion_from_text
from jumpcli.plan.planner import RICCATI_METHODS, Plan, Prediction, SolverStats, Tracking
from jumpcli.plan.reference import Reference
from jumpcli.robots.description import RobotDescription, load_robot_file, resolve_robot

SCHEMA_VERSION: int = 1
PLAN_KIND: str = "jumpcli-plan"
DEPENDENCIES: tuple[str, ...] = ("casadi", "numpy", "osqp", "daqp", "numba", "mujoco", "rerun-sdk", "typer", "rich",
                                 "pyyaml")
_GROUPS: dict[str, type] = {"reference": Reference, "stats": SolverStats, "prediction": Prediction, "tracking": Tracking}
_PLAN_ARRAYS: tuple[str, ...] = ("t_knots_s", "X", "forces_n", "feet_m")


def dependency_versions() -> dict[str, str]:
    """Installed versions of jumpcli's dependencies (``"missing"`` if absent), each looked up once per process
    (:func:`jumpcli.cache.package_version`: every file written records them)."""
    return {name: package_version(name) for name in DEPENDENCIES}


def _split(obj: Any, group: str, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    scalars: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, np.ndarray):
            arrays[f"{group}.{f.name}"] = value
        else:
            scalars[f.name] = value.item() if isinstance(value, np.generic) else value
    return scalars


def file_header(kind: str, schema_version: int) -> dict[str, Any]:
    """The header every jumpcli ``.npz`` opens with: its kind and schema, who wrote it, when (UTC)."""
    return {"kind": kind, "schema_version": schema_version, "jumpcli_version": __version__,
            "dependencies": dependency_versions(), "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}


def plan_to_arrays(plan: Plan, planning: dict[str, Any] | None = None) -> dict[str, np.ndarray]:
    """Every array of ``plan`` plus the JSON ``header``, ready for ``np.savez``.

    ``planning``: the options it was planned with (``solver`` as asked, ``max_iter``), kept in the
    header so that ``track`` can tell an up-to-date plan (:func:`jumpcli.pipeline.resolve_plan`).
    """
    arrays: dict[str, np.ndarray] = {}
    header = file_header(PLAN_KIND, SCHEMA_VERSION)
    header["motion"] = {"name": plan.spec.name, "source": plan.spec.source, "sha256": plan.spec.sha256,
                        "text": plan.spec.text}
    header["robot"] = plan.spec.robot.record()
    if planning is not None:
        header["planning"] = dict(planning)
    header["choices"] = [c.as_dict() for c in plan.choices]
    for group in _GROUPS:
        header[group] = _split(getattr(plan, group), group, arrays)
    for name in _PLAN_ARRAYS:
        arrays[f"plan.{name}"] = getattr(plan, name)
    arrays["header"] = np.array(json.dumps(header))
    return arrays


# Deflate level of the .npz members: level 1 makes plan and rollout files about 2 % larger than numpy's
# savez_compressed (level 6) and costs less CPU (compression is most of a plan file's write). Stored
# members (no compression) would cost least but make a plan about 3.3 times larger (1.9 MB, not 0.57).
NPZ_COMPRESSLEVEL: int = 1


def write_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` as a compressed ``.npz`` at ``path`` atomically (:func:`jumpcli.atomic.atomic_path`).

    The layout of ``np.savez_compressed`` (one ``<name>.npy`` member per array, no pickles), deflated at
    :data:`NPZ_COMPRESSLEVEL`; ``np.load`` reads it."""
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED,
                                                   compresslevel=NPZ_COMPRESSLEVEL) as zf:
        for name, value in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(value), allow_pickle=False)


def check_plan_path(path: Path) -> Path:
    """Refuse, before planning, a plan path that does not end in ``.npz`` or cannot be written."""
    return check_writable(path, "a plan file", (".npz",))


def save_plan(plan: Plan, path: Path, planning: dict[str, Any] | None = None) -> Path:
    """Write ``plan`` to ``path`` (an ``.npz``), atomically; returns the path. ``planning``: see :func:`plan_to_arrays`."""
    check_plan_path(path)
    write_atomic(path, plan_to_arrays(plan, planning))
    return path


# --------------------------------------------------------------------------- reading and checking

# A plan or rollout file's arrays unpacked: about 2 MB for a static jump, tens of MB for the longest takeoff
# the motion checks allow; a member past the sum is a decompression bomb (a 2 MB file of zeros that unpacked
# to 1.6 GB took 16 s before its shape was refused).
MAX_UNPACKED_BYTES: int = 256 * 2**20


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` at ``path``, read now (numpy reads members lazily: a corrupt
    member would otherwise fail wherever it is first used).

    Raises:
        PlanFileError: not a zip archive, or any member unreadable.
    """
    if not path.is_file():
        raise PlanFileError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise PlanFileError(f"{path}: not a jumpcli file (empty)")
    if not zipfile.is_zipfile(path):
        raise PlanFileError(f"{path}: not a jumpcli file (not an .npz archive)")
    try:
        # Each member unpacks to at most its declared size (zipfile stops there): the sum bounds the memory
        # and time a file can take before any array is read (zeros compress a thousandfold).
        with zipfile.ZipFile(path) as zf:
            unpacked = sum(info.file_size for info in zf.infolist())
    except Exception as exc:  # noqa: BLE001 - a damaged central directory
        raise PlanFileError(f"{path}: corrupt file ({type(exc).__name__}: {exc})") from None
    if unpacked > MAX_UNPACKED_BYTES:
        raise PlanFileError(f"{path}: not a jumpcli file (its arrays unpack to {unpacked / 2**20:.0f} MiB, more "
                            f"than the {MAX_UNPACKED_BYTES // 2**20} MiB a plan or rollout file holds)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            return {name: npz[name] for name in npz.files}
    except ValueError as exc:
        if "pickle" in str(exc):       # numpy's own words suggest allow_pickle=True: never for a jumpcli file
            raise PlanFileError(f"{path}: corrupt file (it holds a Python object array)") from None
        raise PlanFileError(f"{path}: corrupt file ({exc})") from None
    except Exception as exc:  # noqa: BLE001 - zipfile, zlib and numpy raise many types; all mean a corrupt file
        raise PlanFileError(f"{path}: corrupt file ({type(exc).__name__}: {exc})") from None


def json_header(arrays: dict[str, np.ndarray], where: str) -> dict[str, Any]:
    """The parsed JSON ``header`` of a jumpcli file's arrays; ``where`` names it in errors."""
    if "header" not in arrays:
        raise PlanFileError(f"{where}: not a jumpcli file (no header)")
    raw = arrays["header"]
    if raw.shape != () or raw.dtype.kind != "U":
        raise PlanFileError(f"{where}: header: expected one JSON string, got an array of shape {raw.shape}")
    try:
        header = json.loads(str(raw))
    except ValueError as exc:
        raise PlanFileError(f"{where}: header: not valid JSON ({exc})") from None
    except RecursionError:        # nested past Python's recursion limit: no header of ours is
        raise PlanFileError(f"{where}: header: not a jumpcli header (JSON nested too deep)") from None
    if not isinstance(header, dict):
        raise PlanFileError(f"{where}: header: expected a JSON object, got {type(header).__name__}")
    return header


def peek_header(path: Path) -> dict[str, Any]:
    """The JSON header of any jumpcli ``.npz`` (a plan, a rollout), its kind unchecked.

    Raises:
        PlanFileError: missing, not an archive, corrupt, or no header.
    """
    return json_header(_read_npz(path), str(path))


def read_header(path: Path, kind: str = PLAN_KIND, schema_version: int = SCHEMA_VERSION,
                remedy: str = "re-plan it with `jumpcli plan`") -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Open a jumpcli ``.npz``, read every array and check its kind and schema version.

    Returns (header, arrays). ``remedy`` ends the message for a file of another schema
    version (what to re-run).

    Raises:
        PlanFileError: missing, not an archive, corrupt, another kind or schema version.
    """
    arrays = _read_npz(path)
    return checked_header(arrays, str(path), kind, schema_version, remedy), arrays


def checked_header(arrays: dict[str, np.ndarray], where: str, kind: str = PLAN_KIND,
                   schema_version: int = SCHEMA_VERSION, remedy: str = "re-plan it with `jumpcli plan`") -> dict[str, Any]:
    """The JSON ``header`` of ``arrays`` (see :func:`json_header`), its kind, schema version and
    provenance fields checked; ``where`` names the file in errors."""
    header = json_header(arrays, where)
    if header.get("kind") != kind:
        raise PlanFileError(f"{where}: header.kind: expected {kind!r}, got {header.get('kind')!r}")
    version = header.get("schema_version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise PlanFileError(f"{where}: header.schema_version: expected an integer, got {version!r}")
    if version != schema_version:
        raise PlanFileError(f"{where}: header.schema_version: file has {version!r}, this jumpcli reads "
                            f"{schema_version}; {remedy}")
    for key, typ in (("jumpcli_version", str), ("created_utc", str), ("dependencies", dict)):
        if key in header and not isinstance(header[key], typ):
            raise PlanFileError(f"{where}: header.{key}: expected {typ.__name__}, got {header[key]!r}"[:200])
    return header


def annotation(f: dataclasses.Field) -> str:
    """A dataclass field's type as written ("float", "int | None"), with or without postponed annotations."""
    return f.type.__name__ if isinstance(f.type, type) else str(f.type)


def check_scalar(value: Any, annotation: str, where: str) -> Any:
    """``value`` (from a JSON header) checked against a dataclass field's ``annotation`` string.

    ``float``: a finite number (an int is one); ``int``: an integer, not a boolean; ``str``,
    ``bool``, ``dict``: that type; ``X | None`` also None; any other annotation: as it is.

    Raises:
        PlanFileError: naming ``where`` and what was found.
    """
    options = [a.strip() for a in annotation.split("|")]
    if value is None:
        if "None" in options:
            return None
        raise PlanFileError(f"{where}: missing (null)")
    for ann in options:
        if ann == "float" and isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise PlanFileError(f"{where}: expected a finite number, got {value!r}")
            return float(value)
        if ann == "int" and isinstance(value, int) and not isinstance(value, bool):
            return value
        if ann in _JSON_TYPES and isinstance(value, _JSON_TYPES[ann]):
            return value
        if ann not in ("float", "int", "None", *_JSON_TYPES):
            return value
    raise PlanFileError(f"{where}: expected {annotation}, got {type(value).__name__} {value!r}"[:200])


_JSON_TYPES: dict[str, type] = {"str": str, "bool": bool, "dict": dict, "dict[str, Any]": dict, "list": list}


def check_array(value: np.ndarray, shape: tuple[int | None, ...], where: str, *, kind: str = "f",
                finite: bool = True) -> np.ndarray:
    """``value`` if it has ``shape`` (None: any length there), a dtype of ``kind`` and (floats) finite entries.

    ``kind``: "f" a real number array (integers and booleans are accepted and widened by the
    arithmetic that uses them), "b" booleans, "i" integers.

    Raises:
        PlanFileError: naming ``where``, the shape or dtype found, or the first non-finite entry.
    """
    arr = np.asarray(value)
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise PlanFileError(f"{where}: shape {arr.shape}, expected {want}")
    allowed = {"f": "fiub", "b": "b", "i": "iu"}[kind]
    if arr.dtype.kind not in allowed:
        raise PlanFileError(f"{where}: dtype {arr.dtype}, expected {'booleans' if kind == 'b' else 'numbers'}")
    if finite and arr.dtype.kind == "f" and not np.isfinite(arr).all():
        bad = int(np.flatnonzero(~np.isfinite(arr.ravel()))[0])
        raise PlanFileError(f"{where}: not finite (entry {np.unravel_index(bad, arr.shape)} is "
                            f"{arr.ravel()[bad]}, {int((~np.isfinite(arr)).sum())} of {arr.size})")
    return arr


def _plan_shapes(knots: int, samples: int) -> dict[str, tuple[tuple[int, ...], str]]:
    """Expected shape and dtype kind of every array of a plan of ``knots`` knots and ``samples`` 500 Hz samples."""
    n, k, m, f, s, c = knots, knots - 1, samples, N_FEET, N_STATE, N_CONTROL
    return {
        "plan.t_knots_s": ((n,), "f"), "plan.X": ((n, 12), "f"), "plan.forces_n": ((k, f, 3), "f"),
        "plan.feet_m": ((k, f, 3), "f"),
        "reference.t_knots_s": ((n,), "f"), "reference.x_ref": ((n, 12), "f"), "reference.R_ref": ((n, 3, 3), "f"),
        "reference.f_ref_world_n": ((k, f, 3), "f"), "reference.feet_ref_world_m": ((k, f, 3), "f"),
        "reference.contacts": ((k, f), "b"), "reference.x0": ((12,), "f"), "reference.feet0_world_m": ((f, 3), "f"),
        "reference.target_com_world_m": ((3,), "f"), "reference.accel_xy_mps2": ((2,), "f"),
        "reference.axis_body": ((3,), "f"),
        "prediction.liftoff_com_pos_m": ((3,), "f"), "prediction.liftoff_com_vel_mps": ((3,), "f"),
        "prediction.liftoff_R": ((3, 3), "f"), "prediction.liftoff_omega_body_radps": ((3,), "f"),
        "prediction.touchdown_com_pos_m": ((3,), "f"), "prediction.touchdown_com_vel_mps": ((3,), "f"),
        "prediction.touchdown_R": ((3, 3), "f"),
        "tracking.t_s": ((m,), "f"), "tracking.com_pos_m": ((m, 3), "f"), "tracking.R": ((m, 3, 3), "f"),
        "tracking.com_vel_mps": ((m, 3), "f"), "tracking.omega_body_radps": ((m, 3), "f"),
        "tracking.feet_m": ((m, f, 3), "f"), "tracking.forces_n": ((m, f, 3), "f"), "tracking.contact": ((m, f), "b"),
        "tracking.A": ((m, s, s), "f"), "tracking.B": ((m, s, c), "f"), "tracking.P": ((m, s, s), "f"),
        "tracking.Q": ((s, s), "f"), "tracking.R_weight": ((c, c), "f"), "tracking.P_final": ((s, s), "f"),
        "tracking.qp_H": ((m, c, c), "f"), "tracking.qp_G": ((m, c, s), "f"),
    }


def plan_from_arrays(header: dict[str, Any], arrays: Any, where: str) -> Plan:
    """The :class:`~jumpcli.plan.planner.Plan` of :func:`plan_to_arrays`' output: its parsed ``header`` and
    ``arrays`` (a mapping of the rest); ``where`` names the file in errors.

    Every part is checked: the motion text validates (and matches its hash), each header scalar
    has its field's type (floats finite), and each array its shape (from the motion's knots and
    the number of 500 Hz samples), dtype and finite entries. An array field this table does not
    know (a newer writer's) is checked finite.

    Raises:
        PlanFileError: something missing or malformed, one line naming the field.
    """
    motion = header.get("motion")
    if not isinstance(motion, dict):
        raise PlanFileError(f"{where}: header.motion: expected an object, got {motion!r}"[:200])
    for key in ("name", "source", "sha256", "text"):
        if not isinstance(motion.get(key), str):
            raise PlanFileError(f"{where}: header.motion.{key}: expected a string, got {motion.get(key)!r}"[:200])
    if motion["text"] and hashlib.sha256(motion["text"].encode("utf-8")).hexdigest() != motion["sha256"]:
        raise PlanFileError(f"{where}: header.motion: the text does not match its sha256")
    robot = plan_robot(header, where)
    try:
        spec = motion_from_text(motion["text"], motion["source"], robot=robot)
    except InputError as exc:
        raise PlanFileError(f"{where}: header.motion.text: {exc}") from None
    choices = _choices(header.get("choices", []), where)
    try:
        spec = apply_choices(spec, choices)
    except ValueError as exc:
        raise PlanFileError(f"{where}: header.choices: {exc}") from None
    t_s = arrays.get("tracking.t_s")
    samples = int(t_s.shape[0]) if isinstance(t_s, np.ndarray) and t_s.ndim == 1 and t_s.shape[0] >= 2 else -1
    if samples < 0:
        raise PlanFileError(f"{where}: tracking.t_s: missing or not a list of at least 2 times")
    shapes = _plan_shapes(spec.takeoff.knots, samples)
    groups = {}
    for group, cls in _GROUPS.items():
        scalars = header.get(group)
        if not isinstance(scalars, dict):
            raise PlanFileError(f"{where}: header.{group}: expected an object, got {scalars!r}"[:200])
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            key = f"{group}.{f.name}"
            if key in arrays:
                shape, kind = shapes.get(key, (None, "f"))
                arr = arrays[key]
                kwargs[f.name] = check_array(arr, shape if shape is not None else (None,) * arr.ndim, f"{where}: {key}",
                                             kind=kind)
            elif "ndarray" in annotation(f):
                raise PlanFileError(f"{where}: {key}: missing")
            elif f.name in scalars:
                kwargs[f.name] = check_scalar(scalars[f.name], annotation(f), f"{where}: header.{key}")
            elif f.default is not dataclasses.MISSING:
                kwargs[f.name] = f.default
            else:
                raise PlanFileError(f"{where}: {key}: missing")
        groups[group] = cls(**kwargs)
    plan_arrays = {}
    for name in _PLAN_ARRAYS:
        key = f"plan.{name}"
        if key not in arrays:
            raise PlanFileError(f"{where}: {key}: missing")
        shape, kind = shapes[key]
        plan_arrays[name] = check_array(arrays[key], shape, f"{where}: {key}", kind=kind)
    ref, tr = groups["reference"], groups["tracking"]
    if sorted(ref.euler_seq) != ["x", "y", "z"]:
        raise PlanFileError(f"{where}: header.reference.euler_seq: expected a sequence of x, y, z, got {ref.euler_seq!r}")
    if tr.ctrl_dt_s <= 0.0:
        raise PlanFileError(f"{where}: header.tracking.ctrl_dt_s: must be > 0, got {tr.ctrl_dt_s!r}")
    if tr.riccati not in RICCATI_METHODS:
        raise PlanFileError(f"{where}: header.tracking.riccati: expected one of {', '.join(RICCATI_METHODS)}, "
                            f"got {tr.riccati!r}")
    return Plan(spec=spec, **groups, **plan_arrays, choices=choices)


def plan_robot(header: dict[str, Any], where: str) -> RobotDescription:
    """The robot a plan file was planned for, as it is on disk now: its bundled robot by name, or its
    robot file; files without a ``robot`` (written before robots were data) were planned for the
    Mini Cheetah.

    Raises:
        PlanFileError: the record is malformed, the robot file is gone, or its MJCF no longer hashes to
            the plan's (the robot was edited since: the plan is not for this robot any more).
    """
    rec = header.get("robot")
    if rec is None:
        return resolve_robot("mini_cheetah")
    try:
        recorded = RobotDescription.from_record(rec, f"{where}: header")
    except InputError as exc:
        raise PlanFileError(str(exc)) from None
    try:
        robot = resolve_robot(recorded.name) if recorded.bundled else load_robot_file(recorded.source)
    except InputError as exc:
        raise PlanFileError(f"{where}: header.robot: planned for robot {recorded.name!r}, which cannot be "
                            f"loaded now: {exc}") from None
    if robot.mjcf_sha256 != recorded.mjcf_sha256:
        raise PlanFileError(f"{where}: header.robot: planned for {recorded.name} with an MJCF of sha256 "
                            f"{recorded.mjcf_sha256[:12]}..., its MJCF {robot.mjcf_path} now hashes to "
                            f"{robot.mjcf_sha256[:12]}...: plan it again")
    return robot


def _choices(raw: Any, where: str) -> tuple[Choice, ...]:
    """The header's ``choices`` (a list of {key, value, rule}), checked."""
    if not isinstance(raw, list):
        raise PlanFileError(f"{where}: header.choices: expected a list, got {raw!r}"[:200])
    out = []
    for j, c in enumerate(raw):
        if not (isinstance(c, dict) and isinstance(c.get("key"), str) and isinstance(c.get("rule"), str)
                and isinstance(c.get("value"), (int, float)) and not isinstance(c.get("value"), bool)
                and math.isfinite(c["value"])):
            raise PlanFileError(f"{where}: header.choices[{j}]: expected {{key, value (a finite number), rule}}, "
                                f"got {c!r}"[:200])
        out.append(Choice(key=c["key"], value=c["value"], rule=c["rule"]))
    return tuple(out)


def load_plan(path: Path) -> Plan:
    """Read and check a plan file written by :func:`save_plan` (see :func:`plan_from_arrays`).

    Raises:
        PlanFileError: missing, foreign, corrupt, or of another schema version.
    """
    header, arrays = read_header(path)
    return plan_from_arrays(header, arrays, str(path))
