"""The plan file: one ``.npz`` holding every array of a :class:`~jumpcli.planner.Plan` and a JSON header.

Layout (schema version :data:`SCHEMA_VERSION`, documented in the README):

* ``header``: a 0-d unicode array with a JSON object: ``kind`` ("jumpcli-plan"),
  ``schema_version``, ``jumpcli_version``, ``dependencies`` (package versions),
  ``created_utc``, ``motion`` (name, source, sha256 and the motion file's full text)
  and the scalar fields of each group (``reference``, ``stats``, ``prediction``,
  ``tracking``).
* one array per array field, named ``<group>.<field>`` (groups: ``plan``,
  ``reference``, ``prediction``, ``tracking``), in SI units and the frames named in
  :mod:`jumpcli.planner`.

Everything loads with ``numpy.load(path, allow_pickle=False)``. Writes are atomic:
a temporary file in the same folder, flushed and fsynced, then renamed over the
target, so an interrupted or failed plan never leaves a partial file.
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from jumpcli import __version__
from jumpcli.errors import InputError, PlanFileError
from jumpcli.motion import motion_from_text
from jumpcli.planner import Plan, Prediction, SolverStats, Tracking
from jumpcli.reference import Reference

SCHEMA_VERSION: int = 1
PLAN_KIND: str = "jumpcli-plan"
DEPENDENCIES: tuple[str, ...] = ("casadi", "numpy", "osqp", "mujoco", "rerun-sdk", "typer", "rich", "pyyaml")
_GROUPS: dict[str, type] = {"reference": Reference, "stats": SolverStats, "prediction": Prediction, "tracking": Tracking}
_PLAN_ARRAYS: tuple[str, ...] = ("t_knots_s", "X", "forces_n", "feet_m")


def dependency_versions() -> dict[str, str]:
    """Installed versions of jumpcli's dependencies (``"missing"`` if absent)."""
    out = {}
    for name in DEPENDENCIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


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


def plan_to_arrays(plan: Plan) -> dict[str, np.ndarray]:
    """Every array of ``plan`` plus the JSON ``header``, ready for ``np.savez``."""
    arrays: dict[str, np.ndarray] = {}
    header = file_header(PLAN_KIND, SCHEMA_VERSION)
    header["motion"] = {"name": plan.spec.name, "source": plan.spec.source, "sha256": plan.spec.sha256,
                        "text": plan.spec.text}
    header["choices"] = [c.as_dict() for c in plan.choices]
    for group in _GROUPS:
        header[group] = _split(getattr(plan, group), group, arrays)
    for name in _PLAN_ARRAYS:
        arrays[f"plan.{name}"] = getattr(plan, name)
    arrays["header"] = np.array(json.dumps(header))
    return arrays


def set_default_mode(path: Path) -> None:
    """Give a ``mkstemp`` file (mode 0600) the mode a plain ``open()`` would have given it."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def write_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write ``arrays`` as an ``.npz`` at ``path`` atomically (temp file + fsync + rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez_compressed(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        set_default_mode(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_plan(plan: Plan, path: Path) -> Path:
    """Write ``plan`` to ``path`` (an ``.npz``), atomically; returns the path."""
    if path.suffix != ".npz":
        raise InputError(f"{path}: a plan file must end in .npz")
    write_atomic(path, plan_to_arrays(plan))
    return path


def read_header(path: Path, kind: str = PLAN_KIND, schema_version: int = SCHEMA_VERSION,
                remedy: str = "re-plan it with `jumpcli plan`") -> tuple[dict[str, Any], Any]:
    """Open a jumpcli ``.npz`` and check its kind and schema version; returns (header, npz).

    ``remedy`` ends the message for a file of another schema version (what to re-run).
    """
    if not path.is_file():
        raise PlanFileError(f"{path}: no such file")
    try:
        npz = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise PlanFileError(f"{path}: not a jumpcli file (cannot read as .npz: {exc})") from None
    if "header" not in npz.files:
        raise PlanFileError(f"{path}: not a jumpcli file (no header)")
    try:
        header = json.loads(str(npz["header"]))
    except (ValueError, TypeError) as exc:
        raise PlanFileError(f"{path}: header: not valid JSON ({exc})") from None
    if not isinstance(header, dict) or header.get("kind") != kind:
        raise PlanFileError(f"{path}: header.kind: expected {kind!r}, got {header.get('kind') if isinstance(header, dict) else header!r}")
    if header.get("schema_version") != schema_version:
        raise PlanFileError(f"{path}: header.schema_version: file has {header.get('schema_version')!r}, this jumpcli reads "
                            f"{schema_version}; {remedy}")
    return header, npz


def load_plan(path: Path) -> Plan:
    """Read a plan file written by :func:`save_plan`.

    Raises:
        PlanFileError: missing, foreign, corrupt, or of another schema version.
    """
    header, npz = read_header(path)
    return plan_from_arrays(header, npz, str(path))


def plan_from_arrays(header: dict[str, Any], arrays: Any, where: str) -> Plan:
    """The :class:`~jumpcli.planner.Plan` of :func:`plan_to_arrays`' output: its parsed ``header`` and
    ``arrays`` (a mapping of the rest, e.g. an open ``.npz``); ``where`` names the file in errors.

    Raises:
        PlanFileError: something missing or malformed.
    """
    names = set(arrays.files if hasattr(arrays, "files") else arrays)
    npz = arrays
    try:
        from jumpcli.choices import Choice, apply_choices

        motion = header["motion"]
        choices = tuple(Choice(key=str(c["key"]), value=c["value"], rule=str(c["rule"]))
                        for c in header.get("choices", []))
        spec = apply_choices(motion_from_text(motion["text"], motion["source"]), choices)
        groups = {}
        for group, cls in _GROUPS.items():
            kwargs = dict(header[group])
            for f in dataclasses.fields(cls):
                key = f"{group}.{f.name}"
                if key in names:
                    kwargs[f.name] = npz[key]
            groups[group] = cls(**kwargs)
        plan_arrays = {name: npz[f"plan.{name}"] for name in _PLAN_ARRAYS}
    except (KeyError, TypeError, ValueError, InputError) as exc:
        raise PlanFileError(f"{where}: corrupt plan ({type(exc).__name__}: {exc})") from None
    return Plan(spec=spec, **groups, **plan_arrays, choices=choices)
