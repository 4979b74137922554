"""The typed exceptions of jumpcli and the exit code each maps to.

Every error carries a one-line message that names the file, the field and the
problem; the CLI prints it and exits with ``exit_code``.
"""

from __future__ import annotations

import math
from typing import Any, Callable


class JumpError(Exception):
    """Base of all jumpcli errors; ``exit_code`` is what the CLI returns."""

    exit_code: int = 1


class InputError(JumpError):
    """Bad user input: a malformed or invalid motion file, option or path."""

    exit_code = 2


class InfeasibleError(JumpError):
    """The motion asks for something the robot cannot do (no liftoff velocity reaches it)."""

    exit_code = 3


class SolverError(JumpError):
    """A numerical solver (IPOPT, OSQP, the Riccati integration) failed."""

    exit_code = 4


class PlanFileError(JumpError):
    """A plan or run file is missing, foreign, corrupt or of another schema version."""

    exit_code = 5


class SimulationError(JumpError):
    """The simulation diverged or could not be set up."""

    exit_code = 6


class ShortfallError(JumpError):
    """A batch ran but fell short of its ``--max-error-pct`` / ``--min-success`` thresholds."""

    exit_code = 7


class JumpFailedError(JumpError):
    """``track`` simulated the jump and wrote its rollout, but the jump failed (``success`` false)."""

    exit_code = 8


class ControllerError(SimulationError):
    """A controller from another package (:mod:`jumpcli.control.plugins`) raised, or returned an unusable command.

    Raised inside a rollout it ends the rollout with status ``controller_failed`` (the rollout
    is still written and scored); raised by the controller's factory, nothing is simulated.
    """


class RegressionError(JumpError):
    """A batch or ``compare`` found cases worse than the baseline by more than ``--max-regression``."""

    exit_code = 9


class LostCasesError(JumpError):
    """A batch ran but lost cases to its executor (a worker process died): they have no row, so
    ``--resume`` runs them again. ``rows`` are the rows the batch has, ``lost`` (case, reason) pairs."""

    exit_code = 10

    def __init__(self, message: str, rows: list | None = None, lost: list | None = None) -> None:
        super().__init__(message)
        self.rows = rows or []
        self.lost = lost or []


def check_range(name: str, value: Any, lo: float, hi: float, fail: Callable[[str, str, Any], InputError], *,
                lo_open: bool = False, unit: str = "") -> float:
    """``value`` as a float if it is a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``).

    Otherwise raises ``fail(name, problem, value)``: each caller words its own prefix (a track
    option, a gait parameter) around the same problem text.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise fail(name, "expected a finite number", value)
    if value < lo or (lo_open and value == lo) or value > hi:
        lo_s = f"> {lo:g}" if lo_open else f">= {lo:g}"
        raise fail(name, f"must be {lo_s} and <= {hi:g}{' ' + unit if unit else ''}", value)
    return float(value)
