"""Shared fixtures: the robot's parameters, every bundled motion planned and trot_gap's running jump, once per session;
the example plugin controller on the path."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator

import numpy as np
import pytest

from jumpcli.plan.motion import bundled_motions, load_motion
from jumpcli.plan.planner import Plan, plan_motion
from jumpcli.robots.params import RobotParams
from jumpcli.sim.measure import mini_cheetah
from jumpcli.run.running import RunOptions, RunResult, run_running
from jumpcli.run.track import TrackOptions

if TYPE_CHECKING:
    from jumpcli.sim.simulation import Simulation

_SESSION_CACHE: list[str] = []


def pytest_configure(config: pytest.Config) -> None:
    """The user cache (jumpcli.cache) in a folder of this session's, for this process and every process
    it starts: the tests neither read nor fill the user's own."""
    _SESSION_CACHE.append(tempfile.mkdtemp(prefix="jumpcli-test-cache-"))
    os.environ["JUMPCLI_CACHE_DIR"] = _SESSION_CACHE[-1]


def pytest_unconfigure(config: pytest.Config) -> None:
    for folder in _SESSION_CACHE:
        shutil.rmtree(folder, ignore_errors=True)


# Tests charge the trigger's planning a fixed latency, never the CPU time it took (which depends on
# the machine and its load): a running jump's outcome must not depend on how busy the machine is.
FIXED_PLANNING = RunOptions(charge_clock="none", plan_latency_s=0.05)


@pytest.fixture(scope="session")
def robot() -> RobotParams:
    return mini_cheetah()


@pytest.fixture(scope="session")
def bundled_plans(robot: RobotParams) -> dict[str, Plan]:
    return {name: plan_motion(load_motion(path), robot) for name, path in bundled_motions().items()}


@pytest.fixture(scope="session")
def fixed_planning() -> RunOptions:
    """Run options charging every planning a fixed 50 ms (``charge_clock="none"``), whatever it took."""
    return FIXED_PLANNING


@pytest.fixture(scope="session")
def trot_gap_runs() -> dict[str, RunResult]:
    """trot_gap's whole running jump (stand, run-up, trigger, takeoff, flight, landing, gait), keyed by
    controller (``vboc``, ``open-loop``): a few seconds each, shared by the running, recording and report tests;
    planning charged a fixed latency."""
    spec = load_motion(bundled_motions()["trot_gap"])
    return {c: run_running(spec, TrackOptions(controller=c), run=FIXED_PLANNING) for c in ("vboc", "open-loop")}


@pytest.fixture(scope="session")
def random_robot_states() -> Callable[[str, int, int], Iterator[Simulation]]:
    """``states(robot_name, seed, n)``: a bundled robot's simulation put in ``n`` random states in turn (the trunk
    moved ~0.1 m from the stand and turned any way, the joints ~0.5 rad off it, random velocities), yielded each time;
    ``states.rng`` the generator drawing them, for the caller's own draws in between."""
    from jumpcli.robots.description import bundled_robots, load_robot_file
    from jumpcli.sim.simulation import Simulation

    def states(robot_name: str, seed: int, n: int) -> Iterator[Simulation]:
        sim = Simulation(robot=load_robot_file(bundled_robots()[robot_name]))
        sim.reset_to_stand()
        rng = states.rng = np.random.default_rng(seed)
        q0 = sim.qpos
        for _ in range(n):
            qpos = q0.copy()
            qpos[:3] += rng.normal(size=3) * 0.1
            quat = rng.normal(size=4)
            qpos[3:7] = quat / np.linalg.norm(quat)
            qpos[7:] += rng.normal(size=12) * 0.5
            sim.set_state(qpos, rng.normal(size=sim.model.nv))
            yield sim

    return states


EXAMPLE_CONTROLLER_DIR = Path(__file__).resolve().parents[1] / "examples" / "pd_com_controller"


@pytest.fixture(scope="session")
def plugin_path() -> Iterator[Path]:
    """The example controller package (examples/pd_com_controller) and tests/ (tests/plugin_controllers.py)
    importable, here and in the worker processes a batch spawns (PYTHONPATH), as if installed."""
    tests_dir = str(Path(__file__).resolve().parent)
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(EXAMPLE_CONTROLLER_DIR))
        mp.syspath_prepend(tests_dir)
        mp.setenv("PYTHONPATH", os.pathsep.join(p for p in (str(EXAMPLE_CONTROLLER_DIR), tests_dir,
                                                            os.environ.get("PYTHONPATH", "")) if p))
        yield EXAMPLE_CONTROLLER_DIR
