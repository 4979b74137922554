"""Where runs live on disk: ``runs/<motion>/plan.npz``, ``track-<controller>.npz``, ``report.rrd``.

This module only finds and names files; :mod:`jumpcli.pipeline` runs the stages. A *run
folder* is a folder holding a ``plan.npz`` and, once tracked, one ``track-*.npz`` per
controller. "The latest run" is the run folder whose newest file is the most recent.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from jumpcli.errors import InputError

RUNS_DIR = Path("runs")
PLAN_NAME = "plan.npz"
REPORT_NAME = "report.rrd"
TRACK_PREFIX = "track-"


def plan_path_for(motion_name: str, runs_dir: Path = RUNS_DIR) -> Path:
    """The default plan file of a motion: ``runs/<motion>/plan.npz``."""
    return runs_dir / motion_name / PLAN_NAME


def track_path_for(run_dir: Path, controller: str) -> Path:
    """The rollout file of ``controller`` in ``run_dir``: ``track-<controller>.npz``.

    A plugin's ``package.module:Name`` is written with ``_`` for each run of characters other than
    letters, digits, ``.``, ``-`` and ``_`` (``track-my_pkg.ctrl_PD.npz``): a file name on every system.
    """
    return run_dir / f"{TRACK_PREFIX}{re.sub(r'[^A-Za-z0-9._-]+', '_', controller)}.npz"


def track_files(run_dir: Path) -> list[Path]:
    """The rollout files of a run folder, sorted by name."""
    return sorted(p for p in run_dir.glob(f"{TRACK_PREFIX}*.npz") if p.is_file())


def run_folders(runs_dir: Path = RUNS_DIR) -> list[Path]:
    """Every run folder under ``runs_dir`` (folders holding a plan file)."""
    if not runs_dir.is_dir():
        return []
    return sorted(p.parent for p in runs_dir.glob(f"*/{PLAN_NAME}") if p.is_file())


def _newest_mtime(run_dir: Path) -> float:
    return max(p.stat().st_mtime for p in [run_dir / PLAN_NAME, *track_files(run_dir)] if p.exists())


def latest_run(runs_dir: Path = RUNS_DIR) -> Path:
    """The run folder changed most recently. Raises InputError when there is none."""
    folders = run_folders(runs_dir)
    if not folders:
        raise InputError(f"{runs_dir}: no runs yet (no {runs_dir}/<motion>/{PLAN_NAME}); "
                         f"run `jumpcli plan <motion>` first")
    return max(folders, key=_newest_mtime)


@dataclass(frozen=True)
class RunFiles:
    """The files of one run to report on: a plan and the rollouts tracked from it."""

    run_dir: Path
    plan_path: Path
    track_paths: tuple[Path, ...]


def run_files(arg: Path) -> RunFiles:
    """A run folder, a plan file or a rollout file, as the run it belongs to.

    A plan file brings every rollout of its folder; a rollout file only itself (with the
    plan of its folder, or for one written elsewhere with ``track -o``, the plan its header
    names). Raises InputError when the path holds no run, PlanFileError when a file other
    than a plan or track-*.npz is not a jumpcli file.
    """
    arg = Path(arg)
    if arg.is_dir():
        plan = arg / PLAN_NAME
        if not plan.is_file():
            raise InputError(f"{arg}: not a run folder (no {PLAN_NAME} in it)")
        return RunFiles(arg, plan, tuple(track_files(arg)))
    if not arg.exists():
        raise InputError(f"{arg}: no such run folder or file")
    if arg.suffix != ".npz":
        raise InputError(f"{arg}: not a run (expected a run folder, a {PLAN_NAME} or a {TRACK_PREFIX}*.npz)")
    plan = arg.parent / PLAN_NAME
    if arg.name.startswith(TRACK_PREFIX):
        if not plan.is_file():
            raise InputError(f"{arg}: its plan {plan} is missing")
        return RunFiles(arg.parent, plan, (arg,))
    if arg.name != PLAN_NAME:
        # Another name: a rollout `track -o` wrote (its header names the plan it tracked), or a plan.
        from jumpcli.plan.planfile import peek_header
        from jumpcli.run.rollout import ROLLOUT_KIND

        header = peek_header(arg)
        if header.get("kind") == ROLLOUT_KIND:
            recorded = header.get("plan_path")
            candidates = [Path(recorded)] if isinstance(recorded, str) and recorded else []
            found = next((c for c in [*candidates, plan] if c.is_file()), None)
            if found is None:
                raise InputError(f"{arg}: its plan {candidates[0] if candidates else plan} is missing")
            return RunFiles(found.parent, found, (arg,))
        return RunFiles(arg.parent, arg, ())
    return RunFiles(arg.parent, arg, tuple(track_files(arg.parent)))
