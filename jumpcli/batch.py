"""``batch``: many jumps at once — a sweep file expands into cases, an executor runs them.

A sweep file (YAML) names a base motion and the values to vary, or a list of motion
files; every combination of the varied values is one motion, and each motion runs
under each controller (and under each named variant of the track options, when the sweep
has ``variants``: one perturbation at a time rather than a product). Cases are plain, picklable values with a stable id (a hash of
what they run), so results can be streamed to a JSON Lines file as they finish and an
interrupted batch resumes where it stopped.

The runner takes any ``concurrent.futures.Executor``-like object (``submit`` returning
futures): the default is worker processes on this machine's cores under a per-case time limit
(:class:`_LocalPool`: a case past it is stopped, its worker killed and replaced); a Dask
``distributed.Client`` or a Ray-backed executor works the same way from Python::

    from jumpcli.batch import load_sweep, expand_cases, run_batch
    cases = expand_cases(load_sweep(Path("sweeps/paper_study.yaml")))
    run_batch(cases, Path("runs/batch.jsonl"), executor=client)   # client: dask.distributed.Client
"""

from __future__ import annotations

import contextlib
import copy
import csv
import hashlib
import itertools
import json
import math
import os
import sys
import threading
import time
from concurrent.futures import Executor, Future, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from jumpcli.atomic import check_writable
from jumpcli.bundled import bundled_sweeps
from jumpcli.errors import InputError, JumpError, LostCasesError
from jumpcli.plan.motion import FieldChecker, check_name, find_file_or_bundled, motion_from_text, resolve_motion_path
from jumpcli.yamlio import dump_yaml, read_yaml

CONTROLLER_NAMES: tuple[str, ...] = ("vboc", "open-loop", "vboc-replan", "vboc-daqp")
# The controllers of a sweep that names none: the single-plan ones (vboc-replan solves NLPs during every takeoff).
DEFAULT_CONTROLLERS: tuple[str, ...] = ("vboc", "open-loop")
# The most cases one sweep may expand to. A case takes 1-3 s of one core, so 10 000 are hours of a 2-core
# machine; every case is validated before the first runs (about 2 ms each), so this also keeps a mistyped
# range (a product of long lists) refused in seconds rather than validated for minutes.
MAX_SWEEP_CASES = 10_000
_SWEEP_KEYS = ("name", "description", "base", "motions", "controllers", "vary", "targets", "track", "variants")
# Keys a sweep may vary: dotted motion-file keys, and the track options.
_MOTION_VARY_PREFIXES = ("landing.", "rotation.", "initial.", "physics.", "reference.", "takeoff.", "terrain",
                         "obstacle.", "run.", "weights.", "tracking.", "robot")
_TRACK_KEYS = ("friction", "mass_scale", "inertia_scale", "payload_kg", "push", "delay_ticks", "seed", "noise",
               "replan")
# A variant's name: these characters, at most this long (`/` groups variants into kinds: `push_40n/+x`).
_VARIANT_NAME_CHARS = "_-+./"
_VARIANT_NAME_MAX = 100


@dataclass(frozen=True)
class Sweep:
    """A validated sweep file: the motions (as YAML data) and the controllers to run them with."""

    name: str
    source: str
    motions: tuple[tuple[str, str, dict], ...]  # (label, source, motion data)
    controllers: tuple[str, ...]
    track_variants: tuple[dict, ...]             # one dict of track options per variant
    variant_names: tuple[str, ...] = ()          # with `variants`: the name of each track variant, else empty

    @property
    def n_cases(self) -> int:
        """How many cases :func:`expand_cases` makes of it: every motion under every variant and controller."""
        return len(self.motions) * len(self.track_variants) * len(self.controllers)


@dataclass(frozen=True)
class Case:
    """One motion under one controller with one set of track options."""

    case_id: str
    label: str
    controller: str
    motion_text: str
    motion_source: str
    track: tuple[tuple[str, Any], ...] = field(default_factory=tuple)
    variant: str | None = None                   # the named variant (a sweep's `variants`) it runs, if any

    @property
    def track_options(self) -> dict[str, Any]:
        """The track options as a sweep writes them (mappings and lists, not the frozen tuples of ``track``)."""
        return {k: _thaw(v) for k, v in self.track}


def _set_dotted(data: dict, dotted: str, value: Any, source: str) -> None:
    keys = dotted.split(".")
    node = data
    for key in keys[:-1]:
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise InputError(f"{source}: vary.{dotted}: {key} is not a mapping in the base motion")
    node[keys[-1]] = value


def resolve_sweep_path(arg: Path) -> Path:
    """A sweep file as given if it exists, else a bundled sweep by name (e.g. ``paper_study``)."""
    bundled = bundled_sweeps()
    found, _ = find_file_or_bundled(arg, bundled)
    if found is not None:
        return found
    raise InputError(f"{arg}: no such sweep file and no bundled sweep of that name "
                     f"(bundled: {', '.join(bundled) or 'none'})")


def _absolute_robot(value: Any, here: Path) -> Any:
    """A motion's ``robot`` as its case's text must carry it: a bundled name as it is, a robot file's path
    made absolute from ``here`` (the folder of the file that wrote it), since a case runs from text."""
    if isinstance(value, str) and ("/" in value or value.endswith((".yaml", ".yml"))) and not Path(value).is_absolute():
        return str((here / value).resolve())
    return value


def load_sweep(path: Path, controllers: Sequence[str] | None = None, robot: str | None = None, *,
               validate: bool = True) -> Sweep:
    """Read and validate a sweep file (unknown keys, empty ranges and bad motions are refused).

    ``validate=False`` (a listing that only counts the cases, ``jumpcli motions``) leaves out the checks
    of each case's motion and track options, which build every motion and import the simulator; the
    sweep's own structure is still checked.

    ``robot`` (``--robot``: a bundled name or a robot file, relative to the working directory) runs every
    case on that robot, over the motions' own ``robot``; a sweep may also vary ``robot`` (an axis, as any
    motion key: ``vary: {robot: [mini_cheetah, go1]}``).

    Track options: the ``track`` section under every case, ``vary: track.<option>`` (or a dotted key
    into ``push`` and ``noise``) merged over it key by key, and ``variants`` (:func:`_named_variants`)
    merged over each of those; every resulting set of options is validated here, before any case runs.
    """
    path = resolve_sweep_path(path)
    data, _ = read_yaml(path)
    src = str(path)
    ck = FieldChecker(src)
    top = ck.mapping(data, "", _SWEEP_KEYS)
    # The name names the results file runs/batch/<name>.jsonl; without one, the file's stem does.
    name = check_name(ck, top["name"], "name") if "name" in top else check_name(ck, path.stem, "name (the file's)")
    ck.text(top.get("description"), "description")
    if ("base" in top) == ("motions" in top):
        raise ck.fail("base", "give either `base` (a motion to vary) or `motions` (a list of motion files)")
    here = path.parent

    def motion_data(arg: Any, where: str) -> tuple[str, dict]:
        ref = ck.string(arg, where)
        cand = here / ref
        try:
            mpath = cand if cand.is_file() else resolve_motion_path(ref)
        except InputError as exc:     # "<ref>: no such motion file ...", said of the sweep's field
            raise ck.fail(where, str(exc)) from None
        mdata, text = read_yaml(mpath)
        if validate:
            motion_from_text(text, str(mpath))  # validate the base as it is
        if isinstance(mdata, dict) and "robot" in mdata:
            mdata["robot"] = _absolute_robot(mdata["robot"], mpath.parent)
        return str(mpath), mdata

    motions: list[tuple[str, str, dict]] = []
    track_variants: list[dict] = [{}]
    if "motions" in top:
        items = top["motions"]
        if not isinstance(items, list) or not items:
            raise ck.fail("motions", "expected a non-empty list of motion files or motions written in place")
        for j, item in enumerate(items):
            if isinstance(item, dict):
                # A motion written in place: validated as if it were a file of its own.
                msrc, mdata = f"{src} (motions[{j}])", item
                if "robot" in mdata:
                    mdata["robot"] = _absolute_robot(mdata["robot"], here)
            else:
                msrc, mdata = motion_data(item, f"motions[{j}]")
            motions.append((str(mdata.get("name", Path(msrc).stem)), msrc, mdata))
    else:
        msrc, base = motion_data(top["base"], "base")
        raw_vary = top.get("vary")
        vary = ck.mapping(raw_vary, "vary", tuple(raw_vary) if isinstance(raw_vary, dict) else ())
        axes: list[tuple[str, list]] = []
        for key, values in vary.items():
            if not isinstance(values, list) or not values:
                raise ck.fail(f"vary.{key}", "expected a non-empty list of values")
            if key == "robot":
                values = [_absolute_robot(v, here) for v in values]
            if key.startswith("track."):
                opt = key[len("track."):].split(".")[0]      # track.push.force_n varies one key of push
                if opt not in _TRACK_KEYS:
                    raise ck.fail(f"vary.{key}", f"unknown track option (known: {', '.join(_TRACK_KEYS)})")
            elif not key.startswith(_MOTION_VARY_PREFIXES):
                raise ck.fail(f"vary.{key}", "unknown key: vary motion keys (landing.target, rotation.angle_deg, "
                                             "physics.mu, ...) or track.<option>")
            axes.append((key, values))
        tg = ck.mapping(top.get("targets"), "targets", ("distances", "directions_deg"))
        if tg:
            dists = tg.get("distances")
            dirs = tg.get("directions_deg")
            for key, vals in (("distances", dists), ("directions_deg", dirs)):
                if not isinstance(vals, list) or not vals:
                    raise ck.fail(f"targets.{key}", "expected a non-empty list of numbers")
            targets = [[round(d * math.cos(math.radians(a)), 6), round(d * math.sin(math.radians(a)), 6)]
                       for d in (ck.number(v, "targets.distances", lo=0.0) for v in dists)
                       for a in (ck.number(v, "targets.directions_deg") for v in dirs)]
            axes.append(("landing.target", targets))
        motion_axes = [(k, v) for k, v in axes if not k.startswith("track.")]
        track_axes = [(k[len("track."):], v) for k, v in axes if k.startswith("track.")]
        _check_size(ck, "vary", math.prod(len(v) for _, v in axes), "combinations")   # before building any
        for combo in itertools.product(*[v for _, v in motion_axes]) if motion_axes else [()]:
            mdata = copy.deepcopy(base)
            parts = []
            for (key, _), value in zip(motion_axes, combo):
                _set_dotted(mdata, key, value, src)
                parts.append(f"{key}={json.dumps(value)}")
            label = f"{base.get('name', 'motion')}[{', '.join(parts)}]" if parts else str(base.get("name", "motion"))
            motions.append((label, f"{src} ({label})", mdata))
        if track_axes:
            track_variants = [_track_combo(track_axes, combo, src)
                              for combo in itertools.product(*[v for _, v in track_axes])]
    # Each motion as written: a motion that is valid for its own robot but not for the one --robot or
    # vary.robot puts it on (a run-up faster than that robot's top speed) is that case's refusal, its
    # row's InputError, not the batch's: a suite written for one robot still runs on another.
    varies_robot = "base" in top and "robot" in (top.get("vary") or {})
    as_written = [copy.deepcopy(mdata) for _, _, mdata in motions] if robot is not None or varies_robot else None
    if as_written is not None and "base" in top:
        for mdata in as_written:
            mdata.pop("robot", None)
            if "robot" in base:
                mdata["robot"] = base["robot"]
    if robot is not None:
        from jumpcli.robots.description import resolve_robot

        chosen = resolve_robot(robot, field="--robot")
        value = chosen.name if chosen.bundled else str(Path(chosen.source).resolve())
        for _, _, mdata in motions:
            mdata["robot"] = value
    if validate:
        for j, (label, msrc, mdata) in enumerate(motions):   # every case's motion, as it will run: refused now
            try:
                motion_from_text(dump_yaml(mdata), msrc)
            except InputError:
                own = None if as_written is None else as_written[j]
                if own is None or mdata.get("robot") == own.get("robot"):
                    raise
                motion_from_text(dump_yaml(own), msrc)   # bad as written: the batch's error
    base_track = ck.mapping(top.get("track"), "track", _TRACK_KEYS)
    track_variants = [_merged(base_track, tv) for tv in track_variants]

    def check_options(options: dict, section: str = "track") -> None:
        if validate:
            from jumpcli.pipeline import track_options  # late: it imports the simulator

            track_options("vboc", options, source=src, section=section)

    for tv in track_variants:     # refuse bad option values now, not case by case
        check_options(tv)
    variant_names: list[str] = []
    if "variants" in top:
        named = _named_variants(ck, top["variants"])
        for name, options in named:     # each as written, then over every combination: errors name the variant
            check_options(options, f"variants.{name}")
        track_variants = [_merged(tv, options) for tv in track_variants for _, options in named]
        variant_names = [name for _ in range(len(track_variants) // len(named)) for name, _ in named]
        for name, tv in zip(variant_names, track_variants):
            check_options(tv, f"variants.{name}")

    ctrl = list(controllers) if controllers else top.get("controllers", list(DEFAULT_CONTROLLERS))
    if not isinstance(ctrl, list) or not ctrl:
        raise ck.fail("controllers", "expected a non-empty list")
    for c in ctrl:
        if not isinstance(c, str):
            raise ck.fail("controllers", f"expected controller names, got {c!r}")
        if c not in CONTROLLER_NAMES:    # a plugin's (jumpcli.control.plugins): an entry point or package.module:Name
            from jumpcli.control.plugins import plugin_problem

            problem = plugin_problem(c, CONTROLLER_NAMES)
            if problem is not None:
                raise ck.fail("controllers", problem)
    sweep = Sweep(name=name, source=src, motions=tuple(motions), controllers=tuple(ctrl),
                  track_variants=tuple(track_variants), variant_names=tuple(variant_names))
    _check_size(ck, "vary" if "vary" in top or "targets" in top else "motions", sweep.n_cases, "cases")
    return sweep


def _check_size(ck: FieldChecker, field_name: str, n: int, what: str) -> None:
    """Refuse a sweep of more than :data:`MAX_SWEEP_CASES` cases (``n`` of ``what``) by ``field_name``."""
    if n > MAX_SWEEP_CASES:
        raise ck.fail(field_name, f"expands to {n:,} {what}, more than the {MAX_SWEEP_CASES:,} cases a sweep "
                                  "may have; split the study into several sweep files")


def _merged(base: dict, over: dict) -> dict:
    """``over`` on top of ``base``, mappings merged key by key (a variant's ``push: {force_n: 40}`` keeps
    the base's ``push.start_s``); neither is changed."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        out[key] = _merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) \
            else copy.deepcopy(value)
    return out


def _track_combo(track_axes: list[tuple[str, list]], combo: tuple, source: str) -> dict:
    """One combination of the varied track options as a mapping (a dotted key, ``push.force_n``, nested)."""
    options: dict = {}
    for (key, _), value in zip(track_axes, combo):
        _set_dotted(options, key, copy.deepcopy(value), source)
    return options


def _named_variants(ck: FieldChecker, value: Any) -> list[tuple[str, dict]]:
    """A sweep's ``variants``: a non-empty mapping of names to track options (an empty mapping, ``{}``,
    is the unperturbed case), each run on its own: one perturbation at a time, not a product.

    Raises:
        InputError: not a mapping, empty, a bad name or a variant that is not a mapping of track options.
    """
    if not isinstance(value, dict) or not value:
        raise ck.fail("variants", "expected a non-empty mapping of names to track options "
                                  "(e.g. {none: {}, mass_115: {mass_scale: 1.15}})")
    named = []
    for name, options in value.items():
        text = str(name)
        if (not isinstance(name, str) or not text or len(text) > _VARIANT_NAME_MAX
                or not all(ch.isalnum() or ch in _VARIANT_NAME_CHARS for ch in text) or not (text[0].isalnum()
                                                                                         or text[0] == "_")):
            raise ck.fail(f"variants.{text}", f"a variant name is letters, digits and {_VARIANT_NAME_CHARS!r}, "
                                              f"starting with a letter, digit or '_', at most {_VARIANT_NAME_MAX} "
                                              f"characters")
        named.append((text, ck.mapping({} if options is None else options, f"variants.{text}", _TRACK_KEYS)))
    return named


def expand_cases(sweep: Sweep) -> list[Case]:
    """Every (motion, track variant, controller) of ``sweep`` as a :class:`Case`, in a stable order."""
    cases = []
    names = sweep.variant_names or (None,) * len(sweep.track_variants)
    for label, msrc, mdata in sweep.motions:
        text = dump_yaml(mdata)
        for tv, variant in zip(sweep.track_variants, names):
            track = tuple(sorted((k, _freeze(v)) for k, v in tv.items()))
            tlabel = label + (f" ({variant})" if variant else "") + (
                f" {{{', '.join(f'{k}={v}' for k, v in track)}}}" if track else "")
            for controller in sweep.controllers:
                # A named variant is part of the id (two variants may run the same options); without, the
                # ids are those of earlier jumpcli versions, so --resume of their files still works.
                what = [text, track, controller] + ([variant] if variant else [])
                digest = hashlib.sha256(json.dumps(what, default=str).encode()).hexdigest()[:16]
                cases.append(Case(case_id=digest, label=tlabel, controller=controller, motion_text=text,
                                  motion_source=msrc, track=track, variant=variant))
    return cases


def _freeze(value: Any) -> Any:
    if isinstance(value, dict):
        return tuple(sorted((k, _freeze(v)) for k, v in value.items()))
    if isinstance(value, list):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    if isinstance(value, tuple) and value and all(isinstance(v, tuple) and len(v) == 2 and isinstance(v[0], str) for v in value):
        return {k: _thaw(v) for k, v in value}
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


def case_folder(case: Case, motion_name: str) -> str:
    """The run folder name of a case's kept files: its motion and track options (shared by its controllers)."""
    digest = hashlib.sha256(json.dumps([case.motion_text, case.track], default=str).encode()).hexdigest()[:12]
    return f"{motion_name}-{digest}"


def rollouts_dir_for(results_path: Path) -> Path:
    """Where ``--keep-rollouts`` keeps the run folders of a results file: ``<results stem>-rollouts/`` beside it."""
    return results_path.with_name(f"{results_path.stem}-rollouts")


def _group_key(case: Case) -> tuple[Any, ...]:
    """The cases one plan serves: the built-in controllers of one motion under one set of track options (the
    plan depends on the motion file alone; grouping by the track options too keeps the groups small). A
    plugin controller's case runs alone: a plugin may kill its worker, and then only its own case is lost."""
    alone = case.case_id if case.controller not in CONTROLLER_NAMES else None
    return case.motion_text, case.motion_source, case.track, alone


def case_groups(cases: Sequence[Case]) -> list[list[Case]]:
    """``cases`` in groups of :func:`_group_key`, in the order each group first appears."""
    groups: dict[tuple, list[Case]] = {}
    for c in cases:
        groups.setdefault(_group_key(c), []).append(c)
    return list(groups.values())


def run_cases(cases: Sequence[Case], keep_dir: str | None = None) -> list[dict[str, Any]]:
    """:func:`run_case` for each of ``cases``, planning each motion once for all its controllers (as
    ``jumpcli track`` reuses a run folder's plan): the batch's unit of work."""
    plans: dict[tuple[str, str], Any] = {}
    return [run_case(c, keep_dir, plans) for c in cases]


def run_case(case: Case, keep_dir: str | None = None, plans: dict[tuple[str, str], Any] | None = None,
             on_progress: Callable[[str, dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Plan and track one case; failures are recorded as rows, never raised.

    ``keep_dir``: also write the case's plan and rollout into a run folder there
    (:func:`case_folder`: the controllers of one motion share it, as ``jumpcli track`` does), which
    ``jumpcli report`` opens; the row's ``rollout_path`` names the rollout. ``plans``: the plans (or
    the planning errors) of motions planned before in this process, keyed by motion text and source;
    this case's is added (:func:`run_cases`); None: planned for this case alone. ``on_progress(what, fields)``:
    told ``"started"`` with the row's fields so far (motion, robot, provenance) once the motion is read, then
    ``"planning"`` and ``"planned"`` about this case's planning of its motion, if it plans it (the local pool's
    time limit reads them: :class:`_LocalPool`).
    """
    from jumpcli.pipeline import evaluate_motion  # late: workers import only what they run
    from jumpcli.plan.planner import plan_motion

    from jumpcli.provenance import case_provenance

    row: dict[str, Any] = {"case_id": case.case_id, "label": case.label, "controller": case.controller,
                           "variant": case.variant}
    t0 = time.perf_counter()
    provenance = None
    try:
        spec = motion_from_text(case.motion_text, case.motion_source)
        row["motion"] = spec.name
        track = case.track_options
        provenance = case_provenance(spec.sha256, case.controller, spec.robot, track.get("seed"))
        row["robot"] = spec.robot.name
        run_dir = None if keep_dir is None else Path(keep_dir) / case_folder(case, spec.name)
        plans = {} if plans is None else plans
        key = (case.motion_text, case.motion_source)
        if on_progress is not None:
            on_progress("started", {**row, "provenance": provenance})
        if key not in plans:
            if on_progress is not None:
                on_progress("planning", {})
            try:
                plans[key] = plan_motion(spec)
            except JumpError as exc:
                plans[key] = exc
            if on_progress is not None:
                on_progress("planned", {})
        plan = plans[key]
        if isinstance(plan, JumpError):
            raise plan
        row.update(evaluate_motion(spec, case.controller, track, keep_dir=run_dir, plan=plan))
    except JumpError as exc:
        row.update(status=type(exc).__name__, error=str(exc), success=False)
    except Exception as exc:  # noqa: BLE001 - one broken case must not stop the batch
        row.update(status="error", error=f"{type(exc).__name__}: {exc}", success=False)
    row["wall_time_s"] = round(time.perf_counter() - t0, 3)
    if provenance is not None:
        row["provenance"] = provenance       # what produced the row (jumpcli.provenance), on the machine it ran on
    return row


# Columns of a CSV results file (JSON Lines rows may hold more); lists and mappings are JSON-encoded.
CSV_COLUMNS: tuple[str, ...] = (
    "case_id", "label", "variant", "controller", "robot", "motion", "status", "error", "success", "failures", "target_landing",
    "start_com", "touchdown_com", "landing_error_m", "landing_error_horizontal_m", "jump_distance_m",
    "landing_error_pct", "liftoff_velocity_error", "max_orientation_error_deg", "torque_saturation_ticks",
    "qp_failures", "solve_time_ms", "solver_iterations", "tick_time_us_median", "real_time_factor", "replan",
    "track_options", "rollout_path", "wall_time_s", "provenance",
)


def _is_csv(path: Path) -> bool:
    return path.suffix.lower() == ".csv"


RESULTS_SUFFIXES: tuple[str, ...] = (".jsonl", ".csv")


def check_results_path(path: Path, resume: bool = False, overwrite: bool = False) -> Path:
    """Refuse, before any case runs, a results file that is neither ``.jsonl`` nor ``.csv``, cannot be
    written, exists (holding rows) without ``resume`` or ``overwrite``, or is locked by a running batch
    (:func:`run_batch` takes the lock itself; this only reports it before anything starts)."""
    check_writable(path, "a results file (JSON Lines or CSV)", RESULTS_SUFFIXES)
    if resume and overwrite:
        raise InputError(f"{path}: --resume continues the results file, --overwrite starts it afresh: give one")
    if path.is_file() and path.stat().st_size > 0 and not (resume or overwrite):
        raise InputError(f"{path}: results file exists; pass --resume to continue it, --overwrite to start afresh, "
                         f"or choose another --output")
    if path.is_file():
        with path.open("rb") as probe:
            _lock(probe, path)
    return path


def check_thresholds(max_error_pct: float | None, min_success: float | None) -> None:
    """Refuse a NaN, infinite or negative ``--max-error-pct`` and a ``--min-success`` outside [0, 1]."""
    if max_error_pct is not None and not (math.isfinite(max_error_pct) and max_error_pct >= 0.0):
        raise InputError(f"--max-error-pct: expected a finite percentage >= 0, got {max_error_pct}")
    if min_success is not None and not (math.isfinite(min_success) and 0.0 <= min_success <= 1.0):
        raise InputError(f"--min-success: expected a fraction from 0 to 1, got {min_success}")


def read_results(path: Path) -> list[dict[str, Any]]:
    """Rows of a JSON Lines or CSV results file (a torn last line from an interrupted run is skipped)."""
    if not path.exists():
        return []
    if _is_csv(path):
        with path.open(newline="", encoding="utf-8") as fh:
            rows = []
            for raw in csv.DictReader(fh):
                if None in raw or any(v is None for v in raw.values()):
                    continue                     # a torn last line
                try:
                    rows.append({k: json.loads(v) if v != "" else None for k, v in raw.items()})
                except (json.JSONDecodeError, RecursionError):
                    continue
            return rows
    rows = []
    for line in path.read_text(encoding="utf-8").splitlines():
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except (json.JSONDecodeError, RecursionError):    # torn, or nested past the recursion limit: no row
            continue
    return rows


def _lock(fh: Any, path: Path) -> None:
    """Hold an exclusive lock on the open results file ``fh`` (released when it is closed), or refuse."""
    try:
        import fcntl
    except ImportError:          # not POSIX: no lock, as before
        return
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise InputError(f"{path}: another batch is writing this results file (it is locked); wait for it to "
                         f"finish or choose another --output") from None


class _ResultsWriter:
    """The results file of one batch: locked against a second batch, each row flushed and fsynced.

    Opening it drops a torn last line (an interrupted write: everything after the last newline),
    or with ``overwrite`` every row, before anything is read or appended.
    """

    def __init__(self, path: Path, overwrite: bool = False) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = path.open("a+", encoding="utf-8", newline="")
        try:
            _lock(self.fh, path)
            if overwrite:
                self.fh.truncate(0)
            else:
                self._drop_torn_line()
            fresh = path.stat().st_size == 0
        except BaseException:
            self.fh.close()
            raise
        self.csv = None
        if _is_csv(path):
            # A resumed file keeps its own columns (one written by an older jumpcli may lack some).
            columns = CSV_COLUMNS if fresh else self._header()
            self.csv = csv.DictWriter(self.fh, fieldnames=columns, extrasaction="ignore")
            if fresh:
                self.csv.writeheader()
                self._sync()

    def _header(self) -> tuple[str, ...]:
        with self.path.open(newline="", encoding="utf-8") as fh:
            return tuple(next(csv.reader(fh), CSV_COLUMNS))

    def _drop_torn_line(self) -> None:
        with self.path.open("rb") as raw:
            data = raw.read()
        if data and not data.endswith(b"\n"):
            self.fh.truncate(data.rfind(b"\n") + 1)
            self._sync()

    def _sync(self) -> None:
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def write(self, row: dict[str, Any]) -> None:
        if self.csv is not None:
            self.csv.writerow({k: json.dumps(row.get(k), default=_json_default) for k in self.csv.fieldnames})
        else:
            self.fh.write(json.dumps(row, default=_json_default) + "\n")
        self._sync()

    def close(self) -> None:
        self.fh.close()


def die_with_parent() -> None:
    """Have the kernel SIGKILL this process when its parent dies (Linux's ``PR_SET_PDEATHSIG``; nothing elsewhere).

    The signal follows the parent's thread that started this process: callers arm it only where that is the
    parent's main thread, which lives as long as the parent does."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        pr_set_pdeathsig = 1
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)


def _worker_init(parent_pid: int, death_signal: bool) -> None:
    """Make a pool worker end with the batch that started it, even when that one is killed (kill -9).

    On Linux the kernel sends SIGKILL when the parent dies (:func:`die_with_parent`; ``death_signal`` only when the
    process that forked it did so from its main thread: the pool's, under "spawn"; the fork server's always, which
    itself ends with the batch); everywhere, a daemon thread checks once a second that the batch is still there
    (multiprocessing's sentinel of the parent process, the batch under "spawn" and "forkserver" alike; ``parent_pid``
    where there is none).
    """
    from multiprocessing import parent_process

    if death_signal:
        die_with_parent()
    parent = parent_process()

    def gone() -> bool:
        return not parent.is_alive() if parent is not None else os.getppid() != parent_pid

    if gone():        # the batch died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(_WATCHDOG_PERIOD_S)
            if gone():
                os._exit(1)

    threading.Thread(target=watch, name="jumpcli-parent-watchdog", daemon=True).start()


_WATCHDOG_PERIOD_S: float = 1.0


# The local pool's per-case time limit when none is given, s: about twice the slowest case this project's shared
# 2-core machine has recorded (156 s wall of 36 823 case rows, under up to seven busy processes; median 0.7 s,
# 99 % under 14 s), so that a case reaches it only when it is stuck, not under load or the kernels' first compile.
DEFAULT_CASE_TIMEOUT_S: float = 300.0


def check_case_timeout(value: float | None) -> None:
    """Refuse a NaN, infinite or negative per-case time limit (0 is no limit)."""
    if value is not None and not (math.isfinite(value) and value >= 0.0):
        raise InputError(f"--case-timeout: expected a finite number of seconds >= 0 (0: no limit), got {value}")


def _pool_worker(conn: Any, parent_pid: int, death_signal: bool, keep_dir: str | None,
                 run: Callable[..., dict[str, Any]] | None = None) -> None:
    """A :class:`_LocalPool` worker process: runs each group of cases it is sent (``run``, default :func:`run_case`,
    with one plan cache per group as :func:`run_cases`), sending back each case's progress and row on ``conn``; ends
    at None or when the pipe closes."""
    _worker_init(parent_pid, death_signal)
    run = run or run_case
    plans: dict[tuple[str, str], Any] = {}
    while True:
        try:
            group = conn.recv()
        except EOFError:
            return
        if group is None:
            return
        if group and (group[0].motion_text, group[0].motion_source) not in plans:
            plans = {}          # one motion's plan kept: the rest of a split group (_LocalPool.run) reuses it
        for case in group:
            row = run(case, keep_dir, plans, lambda what, fields: conn.send((what, fields)))
            conn.send(("row", row))


class _ForkServerFailed(Exception):
    """The fork server could not start a worker: the pool spawns its workers from then on."""


@dataclass(eq=False)
class _PoolWorker:
    """One worker process of a :class:`_LocalPool`, and the group of cases it runs."""

    process: Any
    conn: Any
    group: list[Case] = field(default_factory=list)
    done: int = 0                # rows received of the group: its current case is group[done]
    started_s: float = 0.0       # time.monotonic() when the current case began (its group sent, or its last row in)
    planning: bool = False       # the current case is planning the group's motion
    fields: dict[str, Any] = field(default_factory=dict)     # the current case's row so far

    def give(self, group: list[Case]) -> None:
        self.conn.send(group)
        self.group, self.done, self.started_s, self.planning, self.fields = group, 0, time.monotonic(), False, {}

    def read(self, emit: Callable[[dict[str, Any]], None]) -> bool:
        """Take in what the worker sent (rows to ``emit``); False if its pipe broke (the process is gone)."""
        try:
            while self.conn.poll():
                what, payload = self.conn.recv()
                if what == "row":
                    emit(payload)
                    self.done += 1
                    self.started_s, self.planning, self.fields = time.monotonic(), False, {}
                elif what == "started":
                    self.fields = payload
                else:
                    self.planning = what == "planning"
        except (EOFError, OSError):
            return False
        return True

    def stop(self) -> None:
        """Kill the process (SIGKILL: a case stuck in compiled code does not return to Python) and reap it."""
        self.process.kill()
        self.process.join()
        self.conn.close()


def _timed_out_row(case: Case, fields: dict[str, Any], error: str, wall_s: float | None) -> dict[str, Any]:
    """The row of a case the time limit stopped: a failed case, status ``timed_out``."""
    row = {"case_id": case.case_id, "label": case.label, "controller": case.controller, "variant": case.variant}
    row.update({k: v for k, v in fields.items() if k not in row})
    row.update(status="timed_out", error=error, success=False,
               wall_time_s=None if wall_s is None else round(wall_s, 3))
    return row


def cpu_task(loops: int) -> int:
    """A fixed amount of pure-Python CPU work (no I/O, no shared state, no imports): the machine's own scaling."""
    acc = 0
    for i in range(loops):
        acc = (acc + i * i) % 1_000_003
    return acc


def ceiling_case(case: Case, keep_dir: str | None, plans: dict | None,
                 on_progress: Callable[[str, dict[str, Any]], None] | None = None, *, loops: int) -> dict[str, Any]:
    """A stand-in for :func:`run_case` (``run_batch(case_runner=partial(ceiling_case, loops=n))``): ``loops`` of
    :func:`cpu_task` in place of planning and tracking, and a row as small as the case's own keys. Run through
    the batch's pool and results file, it is what the machine and this machinery allow a batch of equal cases
    that load nothing beyond this module (``jumpcli bench --suite scaling``)."""
    t0 = time.perf_counter()
    row: dict[str, Any] = {"case_id": case.case_id, "label": case.label, "controller": case.controller,
                           "variant": case.variant}
    if on_progress is not None:
        on_progress("started", dict(row))
    cpu_task(loops)
    row.update(status="ok", success=True, wall_time_s=round(time.perf_counter() - t0, 3))
    return row


# ------------------------------------------------------------------------------ how the pool starts its workers

# What the fork server imports before it forks a worker: the main module (as "spawn" would in every worker) and the
# warm-up (jumpcli/batch_warmup.py: what every worker would load and do at the start of its first case).
_FORK_SERVER_PRELOAD: tuple[str, ...] = ("__main__", "jumpcli.batch_warmup")
# How long a forked worker may take to answer that it runs this process's jumpcli, s (it imports nothing: ms).
_HELLO_TIMEOUT_S: float = 60.0
# This process's fork server: started (by jumpcli, from the main thread), and why it is not used (None: it is).
_fork_server: dict[str, Any] = {"started": False, "failed": None}


def _jumpcli_file() -> str:
    import jumpcli

    return str(Path(jumpcli.__file__).resolve())


def _fork_context() -> Any:
    """multiprocessing's "forkserver" context, its server started with jumpcli's warm-up, or None: start workers
    with "spawn".

    Linux only: on macOS forking a process that has loaded the system's frameworks (numpy's Accelerate) is unsafe,
    which is why Python spawns there by default; Windows has no fork. The server is started once per process, from
    the main thread (its death signal follows the thread that started it), and kept for the process's later
    batches; where it cannot be (a batch's first pool in another thread) or has failed, workers are spawned.
    """
    import multiprocessing

    if (_fork_server["failed"] is not None or not sys.platform.startswith("linux")
            or "forkserver" not in multiprocessing.get_all_start_methods()):
        return None
    ctx = multiprocessing.get_context("forkserver")
    if not _fork_server["started"]:
        if threading.current_thread() is not threading.main_thread():
            return None
        from multiprocessing import forkserver

        ctx.set_forkserver_preload(list(_FORK_SERVER_PRELOAD))
        forkserver.ensure_running()      # returns at once: the server imports and warms up beside this process
        _fork_server["started"] = True
    return ctx


def start_workers() -> None:
    """Start the fork server the local pool forks its workers from (Linux; elsewhere nothing), so that its imports
    and warm-up (about 1.6 s of CPU) run while this process still reads and checks its sweep, before the batch."""
    _fork_context()


def _worker_process(main: Callable[..., None], conn: Any, parent_pid: int, death_signal: bool, keep_dir: str | None,
                    *, env: dict[str, str], hello: str | None, **kwargs: Any) -> None:
    """What a :class:`_LocalPool` process runs: the batch's environment as it is now (a forked worker's process was
    made when the fork server started), then, when forked (``hello``: the parent's jumpcli), the answer that it runs
    the same jumpcli, warmed up ("no" ends it), then ``main``."""
    if os.environ != env:
        os.environ.clear()
        os.environ.update(env)
    if hello is not None:
        # The server imported its jumpcli, and the warm-up (which arms its death signal), from its own path: the
        # worker has the warm-up's module only if that import worked, and runs the batch's code only if it is the
        # same jumpcli.
        same = _jumpcli_file() == hello and _FORK_SERVER_PRELOAD[-1] in sys.modules
        conn.send(("hello", same))
        if not same:
            return
    main(conn, parent_pid, death_signal, keep_dir, **kwargs)


class _LocalPool:
    """``workers`` worker processes that run groups of cases (:func:`case_groups`) under a per-case time limit.

    On Linux each worker is forked from a fork server (multiprocessing's "forkserver", :func:`_fork_context`) that
    has imported and warmed up what a case needs (``jumpcli/batch_warmup.py``) once per process: a worker starts in
    milliseconds, its first case as fast as its tenth. Elsewhere, or when the server fails, workers are spawned
    (multiprocessing's "spawn": each imports and warms up on its own, ~1.1 s in its first case). Either way a
    worker gets the batch's environment as it is at the batch.

    A case still running ``limit_s`` after it began (its group handed to the worker, or the worker's previous row
    received: a spawned worker's start-up and imports count; the fork server's warm-up, before the first worker is
    forked, does not) is stopped: its worker process is killed (SIGKILL) and a
    new one started for the cases still to run. The case gets a row, status ``timed_out``, "timed out after N s";
    the rest of its group runs on a fresh worker, but where the stopped case was planning the motion the group
    shares: its plan would run as long again, so they get that row too. A worker that dies mid-case loses that
    case (no row; ``--resume`` runs it again) and the rest of its group runs on a fresh worker.

    Groups go out in order, whole, while there are at least as many as workers; after that each is handed out one
    case at a time, the rest of it queued as a group of its own, so that the batch's tail spreads over the workers
    (a case taken by another worker than the one that planned its motion plans it again: the same plan). Such a
    rest runs on its own under the limit, also when the first case was stopped planning.
    """

    def __init__(self, workers: int | None, keep_dir: str | None, limit_s: float | None,
                 worker_main: Callable[..., None] | None = None,
                 case_runner: Callable[..., dict[str, Any]] | None = None) -> None:
        self.worker_main = worker_main or _pool_worker    # what the processes run (a test gives its own)
        self.case_runner = case_runner                    # what _pool_worker runs per case, if not run_case
        self.n = workers or os.cpu_count() or 1
        self.keep_dir = keep_dir
        self.limit_s = limit_s or None
        self.fork_ctx = _fork_context()
        self.death_signal = threading.current_thread() is threading.main_thread()

    def _start(self) -> _PoolWorker:
        """A new worker: forked from the warm fork server, else (none, or it failed: then for the rest of this
        process) spawned."""
        if self.fork_ctx is not None:
            try:
                return self._launch(self.fork_ctx, True)
            except _ForkServerFailed as exc:
                _fork_server["failed"] = str(exc)
                self.fork_ctx = None
        from multiprocessing import get_context

        return self._launch(get_context("spawn"), False)

    def _launch(self, ctx: Any, forked: bool) -> _PoolWorker:
        parent_end, child_end = ctx.Pipe()
        kwargs = {"env": dict(os.environ), "hello": _jumpcli_file() if forked else None}
        if self.case_runner is not None:
            kwargs["run"] = self.case_runner
        # A forked worker's parent is the fork server's main thread: its death signal holds (the server ends with
        # this process).
        process = ctx.Process(target=_worker_process, name="jumpcli-batch-worker", kwargs=kwargs,
                              args=(self.worker_main, child_end, os.getpid(), forked or self.death_signal,
                                    self.keep_dir))
        try:
            process.start()
        except (OSError, EOFError) as exc:      # the server died (its warm-up's limit, a thread) or cannot be reached
            parent_end.close()
            if not forked:
                raise
            raise _ForkServerFailed(f"the fork server did not fork a worker ({type(exc).__name__}: {exc})") from None
        finally:
            child_end.close()
        worker = _PoolWorker(process, parent_end)
        if forked:
            answer = None
            with contextlib.suppress(EOFError, OSError):
                answer = parent_end.recv() if parent_end.poll(_HELLO_TIMEOUT_S) else None
            if answer != ("hello", True):
                worker.stop()
                raise _ForkServerFailed("a forked worker did not run this process's jumpcli, warmed up (the fork "
                                        "server imported another from its path, or not the warm-up)"
                                        if answer == ("hello", False) else
                                        f"a forked worker did not answer within {_HELLO_TIMEOUT_S:g} s")
        return worker

    def run(self, groups: Sequence[list[Case]], emit: Callable[[dict[str, Any]], None]) -> list[tuple[Case, str]]:
        """Run ``groups``, each row to ``emit`` as it comes; returns the lost cases with the reasons."""
        from collections import deque
        from multiprocessing.connection import wait

        pending = deque(groups)
        busy: list[_PoolWorker] = []
        idle: list[_PoolWorker] = []
        lost: list[tuple[Case, str]] = []
        limit = self.limit_s
        # Rows are written (each fsynced, about 5 ms here) after the idle workers have their next groups: a worker
        # never waits on the results file.
        arrived: list[dict[str, Any]] = []
        try:
            while True:
                while pending and (idle or len(busy) < self.n):
                    worker = idle.pop() if idle else None
                    if worker is not None and not worker.process.is_alive():    # ended between two groups
                        worker.stop()
                        worker = None
                    worker = worker or self._start()
                    group = pending.popleft()
                    if len(group) > 1 and len(pending) + 1 < self.n:
                        # Fewer groups left than workers: the rest of this one goes back as a group of its own, for
                        # whichever worker frees first (this one keeps its plan; another plans the motion again, the
                        # same plan), so that no worker idles while another still has a case to start.
                        pending.appendleft(group[1:])
                        group = group[:1]
                    worker.give(group)
                    busy.append(worker)
                for row in arrived:
                    emit(row)
                arrived.clear()
                if not busy:
                    break
                timeout = None if limit is None else max(0.0, min(w.started_s for w in busy) + limit - time.monotonic())
                wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout)
                for worker in list(busy):
                    alive = worker.process.is_alive()       # before reading: all a dead one sent is in the pipe
                    intact = worker.read(arrived.append)
                    if worker.done == len(worker.group):
                        busy.remove(worker)
                        idle.append(worker)
                        continue
                    case, rest = worker.group[worker.done], worker.group[worker.done + 1:]
                    if not (alive and intact):
                        busy.remove(worker)
                        worker.stop()
                        lost.append((case, f"its worker process died (exit code {worker.process.exitcode})"))
                    elif limit is not None and time.monotonic() - worker.started_s > limit:
                        busy.remove(worker)
                        ran_s, planning = time.monotonic() - worker.started_s, worker.planning
                        worker.stop()
                        arrived.append(_timed_out_row(case, worker.fields, f"timed out after {limit:g} s (its worker "
                                                                           f"process was stopped)", ran_s))
                        if planning:
                            shared = {k: worker.fields[k] for k in ("motion", "robot") if k in worker.fields}
                            for other in rest:
                                arrived.append(_timed_out_row(other, shared, f"timed out after {limit:g} s: planning "
                                                                             f"its motion, which it shares with its "
                                                                             f"{case.controller} case, ran past the "
                                                                             f"limit", None))
                            rest = []
                    else:
                        continue
                    if rest:
                        pending.appendleft(rest)
        finally:
            for worker in idle:
                with contextlib.suppress(OSError):
                    worker.conn.send(None)
            for worker in idle:
                worker.process.join(timeout=10.0)
            for worker in busy + idle:
                worker.stop()
        return lost


def run_batch(cases: Sequence[Case], results_path: Path, *, executor: Executor | None = None,
              workers: int | None = None, resume: bool = False, overwrite: bool = False,
              keep_rollouts: bool = False, case_timeout_s: float | None = None,
              on_result: Callable[[dict[str, Any]], None] | None = None,
              case_runner: Callable[..., dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """Run ``cases``, appending one row per finished case to ``results_path`` (``.jsonl`` or ``.csv``).

    The results file is locked while the batch runs: a second batch on it is refused. With
    ``resume`` the cases already in the file are skipped (and kept; a torn last line is dropped);
    with ``overwrite`` the file starts afresh; with neither it must not hold rows yet, so earlier
    results are never overwritten by accident. ``keep_rollouts``: each case's plan and rollout are
    kept in a run folder under :func:`rollouts_dir_for` (the row's ``rollout_path``). Returns every
    row of this batch, previous ones included, in case order.

    Without ``executor`` the cases run on ``workers`` local processes (default one per core) under a per-case
    time limit, ``case_timeout_s`` (None: :data:`DEFAULT_CASE_TIMEOUT_S`; 0: none): a case past it is stopped,
    its worker process killed and replaced, and recorded as failed, status ``timed_out`` (:class:`_LocalPool`).
    An ``executor`` of yours runs cases where this process cannot stop them: no limit (``case_timeout_s`` other
    than None or 0 is refused); its own limits apply.

    A case the executor loses (its worker process died: a killed local worker, Dask's
    ``KilledWorker``, a lost connection to the cluster) gets no row, so ``resume`` runs it again;
    the others go on. If any was lost, :class:`jumpcli.errors.LostCasesError` is raised at the
    end, after every other row is written, carrying the rows and the lost cases with the reasons.

    ``case_runner``: what each local worker runs per case in place of :func:`run_case` (same arguments, a row
    back; a module-level function or a ``functools.partial`` of one, since it is sent to spawned workers). The
    bench's machine ceiling (:func:`ceiling_case`) runs fixed CPU work through this same pool and results file.
    """
    check_case_timeout(case_timeout_s)
    if executor is not None and case_timeout_s:
        raise InputError("--case-timeout: the time limit stops local worker processes; cases on another executor "
                         "(--scheduler) run where this process cannot stop them")
    if executor is not None and case_runner is not None:
        raise ValueError("case_runner replaces what the local pool's workers run; an executor runs run_cases")
    check_results_path(results_path, resume, overwrite)
    writer = _ResultsWriter(results_path, overwrite=overwrite)
    own = executor is None
    try:
        done = {r["case_id"]: r for r in read_results(results_path)} if resume else {}
        todo = [c for c in cases if c.case_id not in done]
        keep_dir = str(rollouts_dir_for(results_path)) if keep_rollouts else None
        new: dict[str, dict[str, Any]] = {}
        lost: list[tuple[Case, str]] = []

        def record(row: dict[str, Any]) -> None:
            writer.write(row)
            new[row["case_id"]] = row
            if on_result:
                on_result(row)

        if own:
            limit = DEFAULT_CASE_TIMEOUT_S if case_timeout_s is None else case_timeout_s
            lost = _LocalPool(workers, keep_dir, limit, case_runner=case_runner).run(case_groups(todo), record)
        else:
            futures: dict[Future, list[Case]] = {executor.submit(run_cases, g, keep_dir): g
                                                 for g in case_groups(todo)}
            for fut in as_completed(futures):
                try:
                    group_rows = fut.result()
                except Exception as exc:  # noqa: BLE001 - run_case never raises: the executor lost these cases
                    lost.extend((c, f"{type(exc).__name__}: {exc}") for c in futures[fut])
                    continue
                for row in group_rows:
                    record(row)
    finally:
        writer.close()
    merged = {**done, **new}
    rows = [merged[c.case_id] for c in cases if c.case_id in merged]
    if lost:
        raise LostCasesError(f"{results_path}: {len(lost)} of {len(todo)} cases lost (first: {lost[0][0].label} "
                             f"{lost[0][0].controller}: {lost[0][1]}); their workers died, so they have no row: "
                             f"--resume runs them again", rows=rows, lost=lost)
    return rows


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


@dataclass(frozen=True)
class ControllerSummary:
    """Per-controller aggregate of a batch.

    The error statistics are over the cases that touched down with a landing error % (jumps of
    5 cm or more); ``not_landed`` counts the cases that never touched down (planning failed, the
    motion was infeasible, the simulation failed, or the robot never landed): they have no
    error to average, and ``--max-error-pct`` counts them as infinitely far off. ``failures``
    counts the cases whose status is not "ok" (they did not plan or simulate).
    """

    controller: str
    count: int
    succeeded: int
    success_rate: float
    mean_error_pct: float | None
    median_error_pct: float | None
    max_error_pct: float | None
    mean_solve_time_ms: float | None
    failures: int
    not_landed: int = 0
    robot: str | None = None

    @property
    def name(self) -> str:
        """The controller, and the robot when a batch ran several."""
        return self.controller if self.robot is None else f"{self.controller} on {self.robot}"


def summarise(rows: Iterable[dict[str, Any]]) -> list[ControllerSummary]:
    """Count, success rate and landing-error statistics per controller (per robot and controller when the
    rows are of several robots: a sweep varying ``robot``)."""
    rows = list(rows)
    several = len({r.get("robot") for r in rows if r.get("robot") is not None}) > 1
    by: dict[tuple[str | None, str], list[dict]] = {}
    for r in rows:
        by.setdefault((r.get("robot") if several else None, r["controller"]), []).append(r)
    out = []
    for (robot, controller), rs in by.items():
        errs = [r["landing_error_pct"] for r in rs if r.get("landing_error_pct") is not None]
        solves = [r["solve_time_ms"] for r in rs if r.get("solve_time_ms") is not None]
        ok = sum(bool(r.get("success")) for r in rs)
        out.append(ControllerSummary(
            controller=controller, count=len(rs), succeeded=ok, success_rate=ok / len(rs),
            mean_error_pct=float(np.mean(errs)) if errs else None,
            median_error_pct=float(np.median(errs)) if errs else None,
            max_error_pct=float(np.max(errs)) if errs else None,
            mean_solve_time_ms=float(np.mean(solves)) if solves else None,
            failures=sum(1 for r in rs if r.get("status") not in (None, "ok")),
            not_landed=sum(1 for r in rs if r.get("status") != "ok" or r.get("touchdown_com") is None),
            robot=robot,
        ))
    return out


def shortfalls(summary: Sequence[ControllerSummary], max_error_pct: float | None,
               min_success: float | None) -> list[str]:
    """Reasons the batch falls short of the CI thresholds (empty when it meets them).

    ``max_error_pct``: every case must have landed (a case that did not counts as an infinite
    error, so a batch of failed cases never passes) and the mean landing error % of those with
    one must not exceed it. ``min_success``: the share of successful cases must reach it.
    """
    out = []
    for s in summary:
        if max_error_pct is not None:
            if s.not_landed:
                out.append(f"{s.name}: {s.not_landed} of {s.count} cases did not land (their error counts as "
                           f"infinite) > --max-error-pct {max_error_pct:g}")
            elif s.mean_error_pct is None:
                out.append(f"{s.name}: no case has a landing error % (all jumps in place, under 5 cm) for "
                           f"--max-error-pct {max_error_pct:g}")
            elif s.mean_error_pct > max_error_pct:
                out.append(f"{s.name}: mean landing error {s.mean_error_pct:.2f} % > --max-error-pct "
                           f"{max_error_pct:g}")
        if min_success is not None and s.success_rate < min_success:
            out.append(f"{s.name}: success rate {s.success_rate:.2f} < --min-success {min_success:g}")
    return out
