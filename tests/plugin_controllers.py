"""Plugin controllers that misbehave, for the tests (tests/ is on the path of pytest and of the batch
workers it spawns: ``--controller plugin_controllers:NaNForces``).

Each wraps the example PD-on-COM controller (examples/pd_com_controller, put on the path by the
tests) and breaks one thing, at a known tick, so that the rollout gets that far first.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import time
from pathlib import Path

import numpy as np
from pd_com_controller import PDComController

# The tick at which the broken controllers break: 10 ms into the takeoff.
BREAK_AT_S: float = 0.01


class Raises(PDComController):
    """command() raises a ZeroDivisionError from 10 ms on."""

    def command(self, t_s, state):
        if t_s >= BREAK_AT_S:
            raise ZeroDivisionError("gain schedule divided by zero")
        return super().command(t_s, state)


class NaNForces(PDComController):
    """command() returns NaN forces from 10 ms on."""

    def command(self, t_s, state):
        cmd = super().command(t_s, state)
        if t_s >= BREAK_AT_S:
            cmd = dataclasses.replace(cmd, forces_world_n=np.full((4, 3), np.nan))
        return cmd


class WrongShape(PDComController):
    """command() returns the forces of three feet, (3, 3)."""

    def command(self, t_s, state):
        cmd = super().command(t_s, state)
        return dataclasses.replace(cmd, forces_world_n=cmd.forces_world_n[:3])


class NotACommand(PDComController):
    """command() returns the bare force array instead of a ForceCommand."""

    def command(self, t_s, state):
        return super().command(t_s, state).forces_world_n


class ResetRaises(PDComController):
    """reset() raises (the failure is the first takeoff tick's)."""

    def reset(self):
        raise RuntimeError("no warm start to reset")


def factory_raises(plan):
    """A factory that fails before any simulation."""
    raise ValueError("this plan is not for me")


NOT_CALLABLE = 42


class DiesOnce(PDComController):
    """Kills its own worker process (SIGKILL) on its first tick, unless the file named by the environment
    variable ``JUMPCLI_TEST_DIES_ONCE`` exists (it creates it first): a worker lost mid-case, once."""

    def command(self, t_s, state):
        marker = Path(os.environ["JUMPCLI_TEST_DIES_ONCE"])
        if not marker.exists():
            marker.write_text("died once\n")
            os.kill(os.getpid(), signal.SIGKILL)
        return super().command(t_s, state)


class Hangs(PDComController):
    """Never returns from its first tick, deaf to SIGTERM and SIGINT (a worker stuck in a case), after writing its
    process id as an empty file into the folder named by the environment variable ``JUMPCLI_TEST_HANG_DIR``."""

    def command(self, t_s, state):
        (Path(os.environ["JUMPCLI_TEST_HANG_DIR"]) / str(os.getpid())).write_text("")
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        while True:
            time.sleep(3600.0)
