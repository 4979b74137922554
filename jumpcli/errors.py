"""The typed exceptions of jumpcli and the exit code each maps to.

Every error carries a one-line message that names the file, the field and the
problem; the CLI prints it and exits with ``exit_code``.
"""

from __future__ import annotations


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
