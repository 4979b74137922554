"""What produced a result: the record every batch row carries (``provenance``), so that a results
file says which jumpcli, which dependencies, which robot model, which motion, seed and controller
it was made with, and a comparison (:mod:`jumpcli.baseline`) can name what changed.

A row's record is made where the case ran (a worker process, a Dask worker on another machine),
so it is that machine's versions that are recorded.
"""

from __future__ import annotations

import platform
from functools import lru_cache
from pathlib import Path
from typing import Any

__all__ = ["case_provenance", "environment", "robot_provenance"]


@lru_cache(maxsize=1)
def environment() -> dict[str, Any]:
    """jumpcli's version, Python's, and the installed versions of jumpcli's dependencies."""
    from jumpcli import __version__
    from jumpcli.plan.planfile import dependency_versions

    return {"jumpcli_version": __version__, "python": platform.python_version(),
            "dependencies": dependency_versions()}


def robot_provenance(robot: Any) -> dict[str, Any]:
    """The simulated robot (a :class:`jumpcli.robots.description.RobotDescription`): its name, its MJCF's
    file name and SHA-256 (the file the simulator loads)."""
    return {"name": robot.name, "mjcf": Path(robot.mjcf_path).name, "mjcf_sha256": robot.mjcf_sha256}


def case_provenance(motion_sha256: str, controller: str, robot: Any, seed: int | None = None) -> dict[str, Any]:
    """A batch row's ``provenance``: :func:`environment`, ``robot`` (:func:`robot_provenance` of ``robot``),
    ``motion_sha256`` (of the case's motion text), ``seed`` (the rollout's, every random draw; None:
    :class:`jumpcli.run.track.TrackOptions`' default) and
    ``controller`` (:func:`jumpcli.control.plugins.controller_origin`: built-in, or the plugin's module,
    distribution and version)."""
    from jumpcli.control.plugins import controller_origin
    from jumpcli.run.track import CONTROLLERS, TrackOptions

    return {**environment(), "robot": robot_provenance(robot), "motion_sha256": motion_sha256,
            "seed": int(TrackOptions.seed if seed is None else seed),
            "controller": {"name": controller, **controller_origin(controller, tuple(CONTROLLERS))}}
