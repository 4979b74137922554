"""Takeoff tracking controllers: ground forces to realise at every control tick (docs/method.md section 5).

Both controllers read the 500 Hz plan (:class:`jumpcli.plan.planner.Tracking`) and answer
``command(t_s, state) -> ForceCommand`` with the ground forces ON the robot, world frame,
per foot (in the robot file's leg order). Mapping them to joint torques (the leg
pushes on the ground with ``-f_i``) is the caller's job.

- :class:`OpenLoopController`: the planned forces, linearly interpolated in time; no
  feedback (paper Sec. IV-A).
- :class:`VBOCController`: the variational-based optimal controller, eq. (13): every
  tick the QP

      minimise   du^T H du + 2 s^T P(t) B(t) du
      subject to f_d + du in U(f_d)

  with ``H = R_weight`` (the Riccati control weight), so that the unconstrained
  minimiser is the LQR law ``du = -R^-1 B^T P s``. ``U(f_d)`` is, per foot in stance,
  the friction pyramid ``|f_x|, |f_y| <= mu f_z`` (flat ground, normal +z) and the
  normal-force band ``max(f_z_min, f_z,d - delta) <= f_z <= min(f_max, f_z,d + delta)``;
  a foot not in stance gets ``f = 0`` (``du = -f_d``).

Plan sampling: the VBOC uses the plan sample ``k = round(t_s / ctrl_dt)`` clipped to
``[0, M]`` (at 500 Hz ticks ``t_s = k ctrl_dt`` this is exactly the sample; after the
plan's end it holds the last sample). The open-loop forces are interpolated linearly
between samples; its error state (reported for logging only) is about the nearest sample.

Solvers (:class:`QPSettings` ``solver``): OSQP (``"osqp"``, the default, the paper's method);
DAQP (``"daqp"``, the ``vboc-daqp`` controller), the same QP, torque rows included, solved
exactly by a dual active set; ``"auto"``: with the planner's weight ``H = c I`` the QP without
its torque rows splits per foot into the Euclidean projection of the LQR force onto ``U``,
computed in closed form (exact for that QP, no iterations), else OSQP.

OSQP and DAQP are imported here and nowhere else. The QP is built once per controller with a
constant sparsity pattern (12 variables, 7 rows per foot, 3 torque rows per foot); each tick its values
change (``P`` with the sample, the rows scaled by the tick on OSQP, see :class:`QPSettings`), and the solver
warm-starts from the previous tick's primal-dual solution (with one cold retry if that fails, see
:class:`VBOCController`); on OSQP a tick whose unconstrained minimiser meets every row is answered by it. Nothing OSQP prints
reaches stdout (the CLI's JSON channel): it goes to stderr.
"""

from __future__ import annotations

import functools
import math
import sys
import time
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import daqp
import numpy as np
import osqp
import scipy.sparse as sparse

from jumpcli.plan import so3
from jumpcli.constants import N_FEET
from jumpcli.errors import SolverError
from jumpcli.plan.linearize import N_CONTROL, _error_state_single, _plan_error_offset
from jumpcli.plan.planner import Plan, Tracking
from jumpcli.sim.measure import robot_params
from jumpcli.sim.simulation import FOOT_MASKS, foot_bits

__all__ = [
    "TrackingState",
    "ForceCommand",
    "Controller",
    "OpenLoopController",
    "QPSettings",
    "VBOCController",
    "TickTiming",
    "time_ticks",
    "DEFAULT_NORMAL_BAND_FRACTION",
    "ROWS_PER_FOOT",
    "OsqpOutputToStderr",
    "osqp_calls",
    "dense_qp_solve",
]

# Default half-width of the normal-force band around the planned f_z, as a fraction of f_max.
DEFAULT_NORMAL_BAND_FRACTION: float = 0.5

# Constraint rows per foot, on du_i = (dx, dy, dz) with f = f_d + du:
#   0: f_x - mu f_z in [-inf, 0]      2: f_y - mu f_z in [-inf, 0]     4: f_x (box / swing equality)
#   1: f_x + mu f_z in [0, inf]       3: f_y + mu f_z in [0, inf]      5: f_y (box / swing equality)
#                                                                       6: f_z in the normal band (swing: 0)
ROWS_PER_FOOT: int = 7
# Then, after the 28 rows above, three per foot: its leg's joint torques J^T R^T f as fractions of
# their limits, in [-1, 1] in stance (free in swing, or without the legs' kinematics or joint angles).
TORQUE_ROWS_PER_FOOT: int = 3
_N_ROWS: int = (ROWS_PER_FOOT + TORQUE_ROWS_PER_FOOT) * N_FEET
_N_CONE_ROWS: int = ROWS_PER_FOOT * N_FEET
_SOLVED_STATUSES = frozenset({"solved", "solved inaccurate"})
_QP_SOLVERS = ("auto", "osqp", "daqp")
# OSQP's infinity: its wrapper clips bounds to +-this on every update; the tables are stored clipped.
_OSQP_INFTY = float(osqp.constant("OSQP_INFTY"))


def _frozen_array(value: object, name: str, shape: tuple[int, ...], dtype: type = float) -> np.ndarray:
    if type(value) is np.ndarray and value.dtype == dtype and value.shape == shape:
        arr = value.copy()          # np.array's copy, without its conversion machinery (per tick)
    else:
        arr = np.array(value, dtype=dtype)
        if arr.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    arr.flags.writeable = False
    return arr


class _StderrSink:
    """Forwards writes to the current ``sys.stderr`` (dropped if there is none)."""

    def write(self, text: str) -> int:
        err = sys.stderr
        if err is not None:
            err.write(text)
        return len(text)

    def flush(self) -> None:
        err = sys.stderr
        if err is not None:
            err.flush()


_STDERR_SINK = _StderrSink()


class OsqpOutputToStderr:
    """``with OsqpOutputToStderr():`` around every OSQP call. osqp 1.1.3 writes through
    ``PySys_WriteStdout``, i.e. to ``sys.stdout`` ("Polishing not needed ..." despite
    ``verbose=False``, data-validation errors), and the CLI's stdout carries JSON only.
    One instance per ``with`` (nesting is fine); costs about 0.3 us. Other threads' writes to
    ``sys.stdout`` inside the window (one solve) go to stderr too."""

    __slots__ = ("_stdout",)

    def __enter__(self) -> None:
        self._stdout, sys.stdout = sys.stdout, _STDERR_SINK

    def __exit__(self, *exc_info: object) -> None:
        sys.stdout = self._stdout


_FLOAT = np.dtype(float)
_BOOL = np.dtype(bool)
# TrackingState's array fields: name, shape, dtype.
_TRACKING_STATE_ARRAYS: tuple[tuple[str, tuple[int, ...], np.dtype], ...] = (
    ("com_pos_world_m", (3,), _FLOAT), ("R_world_body", (3, 3), _FLOAT), ("com_vel_world_mps", (3,), _FLOAT),
    ("omega_body_radps", (3,), _FLOAT), ("foot_pos_world_m", (N_FEET, 3), _FLOAT),
    ("foot_contact", (N_FEET,), _BOOL))


# The float fields TrackingState._of_frozen may copy, and their shapes.
_FROZEN_SHAPES: dict[str, tuple[int, ...]] = {"R_world_body": (3, 3), "omega_body_radps": (3,), "com_pos_world_m": (3,),
                                              "com_vel_world_mps": (3,), "foot_pos_world_m": (N_FEET, 3)}


@dataclass(frozen=True, eq=False)
class TrackingState:
    """The robot's measured state at one control tick, as the tracking controllers read it.

    Attributes:
        com_pos_world_m: (3,) whole-robot COM position, world frame [m].
        R_world_body: (3, 3) body-to-world rotation of the trunk (body frame: x forward, y left, z up).
        com_vel_world_mps: (3,) COM velocity, world frame [m/s].
        omega_body_radps: (3,) trunk angular velocity, body frame [rad/s].
        foot_pos_world_m: (4, 3) foot contact points, world frame [m], the robot file's leg order.
        foot_contact: (4,) bool, foot measured in contact with the ground.
        joint_pos_rad: (12,) joint angles (the robot file's joints, leg-major), or None when not
            measured; with ``R_world_trunk`` (3, 3), the trunk's own rotation (``R_world_body`` may be
            the whole robot's attitude), they give the legs' Jacobians: VBOC's joint-torque rows.
    """

    com_pos_world_m: np.ndarray
    R_world_body: np.ndarray
    com_vel_world_mps: np.ndarray
    omega_body_radps: np.ndarray
    foot_pos_world_m: np.ndarray
    foot_contact: np.ndarray
    joint_pos_rad: np.ndarray | None = None
    R_world_trunk: np.ndarray | None = None

    def __post_init__(self) -> None:
        # Called every control tick: each field becomes a read-only float (bool) array of its shape. An
        # array that already is one and owns its data (a MeasuredState's fields are) cannot change
        # under us and is shared; anything else is copied. (Written to __dict__: the class is frozen.)
        fields = self.__dict__
        for name, shape, dtype in _TRACKING_STATE_ARRAYS:
            value = fields[name]
            if not (type(value) is np.ndarray and value.dtype is dtype and value.shape == shape
                    and value.base is None and not value.flags.writeable):
                fields[name] = _frozen_array(value, name, shape, dtype)
        for name, shape in (("joint_pos_rad", (3 * N_FEET,)), ("R_world_trunk", (3, 3))):
            value = fields[name]
            if value is not None and not (type(value) is np.ndarray and value.dtype is _FLOAT and value.shape == shape
                                          and value.base is None and not value.flags.writeable):
                fields[name] = _frozen_array(value, name, shape, float)

    @classmethod
    def _of_frozen(cls, copied: tuple[str, ...] = (), **fields: np.ndarray) -> TrackingState:
        """Build from ``fields`` (every field by name) that already are what :meth:`__post_init__` makes
        (read-only float or bool arrays of the right shapes owning their data: a MeasuredState's), shared
        and not checked again; those named in ``copied`` (float arrays) are checked and frozen as copies.
        The per-tick path of :func:`jumpcli.run.track.observe`."""
        for name in copied:
            fields[name] = _frozen_array(fields[name], name, _FROZEN_SHAPES[name])
        self = object.__new__(cls)
        self.__dict__.update(fields)
        return self

    @classmethod
    def from_plan(cls, tracking: Tracking, k: int, contact: np.ndarray | None = None) -> TrackingState:
        """The state exactly on plan sample ``k`` (measured contact = planned contact unless given)."""
        return cls(com_pos_world_m=tracking.com_pos_m[k], R_world_body=tracking.R[k],
                   com_vel_world_mps=tracking.com_vel_mps[k], omega_body_radps=tracking.omega_body_radps[k],
                   foot_pos_world_m=tracking.feet_m[k],
                   foot_contact=tracking.contact[k] if contact is None else contact)


@dataclass(frozen=True, eq=False)
class ForceCommand:
    """What a tracking controller asks for at one tick.

    Attributes:
        forces_world_n: (4, 3) ground forces ON the robot to realise, world frame [N]; zero for
            feet not in stance.
        planned_forces_world_n: (4, 3) the plan's forces at this tick, world frame [N] (the VBOC's: a read-only view).
        qp_status: OSQP's status string ("solved", "maximum iterations reached", ...; "solved" for the
            VBOC's closed form; on DAQP "solved" or "daqp exit flag N"), or "none" for a controller without a
            QP, or "nonfinite error state".
        qp_failed: True when the QP gave no usable answer and the planned forces were used.
        qp_iterations: ADMM iterations of this tick's solve, a cold retry included (DAQP's active-set
            iterations on DAQP; 1 for a tick answered by its unconstrained minimiser, one active-set iteration
            as DAQP counts it; 0 without a QP and for the VBOC's closed-form solve).
        error_state: (24,) ``s`` about the plan sample (:func:`jumpcli.plan.linearize.error_state`).
    """

    forces_world_n: np.ndarray
    planned_forces_world_n: np.ndarray
    qp_status: str
    qp_failed: bool
    qp_iterations: int
    error_state: np.ndarray

    @classmethod
    def _solved(cls, forces_world_n: np.ndarray, planned_forces_world_n: np.ndarray,
                error_state: np.ndarray, qp_status: str = "solved", qp_iterations: int = 0) -> "ForceCommand":
        """A command that did not fail: a solved QP's (the closed form's by default: "solved", no iterations; the
        open loop's with ``qp_status`` "none"), built without the frozen ``__init__``'s per-field setattr (per tick)."""
        self = object.__new__(cls)
        self.__dict__.update(forces_world_n=forces_world_n, planned_forces_world_n=planned_forces_world_n,
                             qp_status=qp_status, qp_failed=False, qp_iterations=qp_iterations,
                             error_state=error_state)
        return self


@runtime_checkable
class Controller(Protocol):
    """A takeoff tracking controller: ``t_s`` is the time since takeoff start [s]."""

    name: str

    def reset(self) -> None:
        """Forget any state carried between ticks (warm starts); call before each rollout."""
        ...

    def command(self, t_s: float, state: TrackingState) -> ForceCommand:
        """Ground forces to realise at time ``t_s`` given the measured ``state``."""
        ...


def _nearest_sample(t_s: float, ctrl_dt_s: float, last: int) -> int:
    return min(max(int(math.floor(t_s / ctrl_dt_s + 0.5)), 0), last)


class OpenLoopController:
    """The planned forces, linearly interpolated between 500 Hz samples, no feedback.

    At ``t_s`` between samples ``k`` and ``k + 1`` (weight ``w``): a foot in planned contact
    at both gets ``(1 - w) f_k + w f_k+1``; a foot in contact at ``k`` only keeps ``f_k``
    (the planner's own convention within an interval); a foot not in contact at ``k`` gets
    zero. Before 0 and after the plan's end the first / last sample is held. Measured
    contact is ignored.
    """

    name: str = "open_loop"

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        self.tracking = tr = plan.tracking
        self._last = len(self.tracking.t_s) - 1
        # The error state's plan part per sample, as the VBOC has it (the tick's unbatched error state).
        self._offset = _plan_error_offset(tr.com_pos_m, tr.com_vel_mps, tr.omega_body_radps, tr.feet_m)
        self._R_d_T = np.swapaxes(np.asarray(tr.R, dtype=float), -1, -2)

    def reset(self) -> None:
        """Nothing to forget."""

    def planned_forces(self, t_s: float) -> np.ndarray:
        """(4, 3) interpolated planned forces at ``t_s`` [N], world frame."""
        tr = self.tracking
        x = min(max(t_s / tr.ctrl_dt_s, 0.0), float(self._last))
        k0 = int(math.floor(x))
        if x - k0 > 1.0 - 1e-9:  # t_s on a knot up to rounding
            k0 += 1
        k0 = min(k0, self._last)
        w = min(max(x - k0, 0.0), 1.0)
        k1 = min(k0 + 1, self._last)
        f0, f1 = tr.forces_n[k0], tr.forces_n[k1]
        c0, c1 = tr.contact[k0], tr.contact[k1]
        f = np.where((c0 & c1)[:, None], (1.0 - w) * f0 + w * f1, f0)
        return np.where(c0[:, None], f, 0.0)

    def command(self, t_s: float, state: TrackingState) -> ForceCommand:
        """The planned forces at ``t_s``; the error state is about the nearest sample."""
        f = self.planned_forces(t_s)
        k = _nearest_sample(t_s, self.tracking.ctrl_dt_s, self._last)
        s = _error_state_single(state.com_pos_world_m, state.R_world_body, state.com_vel_world_mps,
                                state.omega_body_radps, state.foot_pos_world_m, self._offset[k], self._R_d_T[k])
        return ForceCommand._solved(f, f.copy(), s, "none")


@dataclass(frozen=True)
class QPSettings:
    """How the VBOC solves its QP, and OSQP's settings (https://osqp.org/docs/interfaces/solver_settings.html).

    ``solver``: ``"osqp"`` (default, the paper's method) always solves the QP with OSQP, set
    up once and warm-started every tick; ``"daqp"`` solves the same QP (torque rows included) with
    DAQP's dual active set (https://darnstrom.github.io/daqp/), from a cold start every tick: exact
    (the active set's KKT system solved to rounding; inactive rows met to ``daqp_primal_tol``, in
    N for the cone rows and fractions of the limits for the torque rows), 6-7 active-set iterations a
    tick on average (measured on the forward jump, backflip and spin with 1-6 sigma errors and
    perturbed joint angles, at most 39), and its answers within 1e-6 N (1.2e-4 N on the backflip) of
    OSQP's run to eps 1e-10; ``"auto"`` solves it in closed form when its weight
    ``H`` is a multiple of the identity (the planner's ``R_weight`` always is), else with
    OSQP (no named controller uses it; ``QPSettings(solver="auto")``). With ``H = h I`` the QP
    splits per foot into the Euclidean projection of the LQR force onto ``U`` (see
    :func:`_project_onto_U`): exact, no iterations, and the whole ``command()`` about 2.5 times faster than with OSQP (37 vs
    88 us median in :func:`time_ticks` on the forward jump), but without the legs' torque rows, so
    not the QP itself once the state carries the joint angles. The other fields configure OSQP only,
    but for ``daqp_primal_tol`` (DAQP's).

    The QP is scaled so that forces are in newtons in both residuals (see
    :class:`VBOCController`), so ``eps_abs`` is in N. Measured on a forward-jump plan with
    errors of 2 cm / 0.1 rad / 0.2 m/s / 1 rad/s: 30-45 ADMM iterations a tick, up to
    ~260 for errors five to ten times larger, and at the liftoff sample, whose ``P_f`` carries
    the landing miss, one such error warm-started from another sample's answer took more than
    400 and its cold retry 360: hence ``max_iter = 1000``, a bound the rollouts never reach (a
    tick that needs the cold retry may run up to twice that). Termination is checked every 5 iterations:
    checking every one saved no iterations worth its cost. Polishing is off: it changed
    nothing measurable but time (+5 us a tick), and osqp 1.1.3 prints "Polishing not
    needed ..." to stdout, ignoring ``verbose=False``, whenever no constraint is active.
    A fixed rho (``adaptive_rho=False``) needed 3-5 times more iterations at p99.

    Every tick changes the torque rows' values in the constraint matrix, and osqp 1.x then undoes its Ruiz
    scaling, rescales (``scaling`` passes) and refactors its KKT system; it also checks the duality gap at
    every termination check (``check_dualgap``, new in osqp 1.0), and adapts rho every
    ``adaptive_rho_interval`` iterations (osqp-python's default 50; 0: osqp's automatic, 4 termination checks,
    20 iterations here). Measured on the takeoff ticks of five bundled rollouts replayed (forward jump, backflip,
    spin, flip, barrel roll, 8 times each; 2026-12-17, loaded 2-core machine), those defaults (10 passes, the gap
    checked, 50) against ``scaling = 3``, ``check_dualgap = False``, ``adaptive_rho_interval = 0``: ``command()``
    39 -> 30 us median, 31.4 -> 22.2 ADMM iterations a tick on average, at most 350 -> 200; the answers move
    within the tolerances (at most 0.43 N), the bundled motions' landings by at most 5 um (bitid), the paper
    study's VBOC mean not at all (1.220648 %, 40/40). Three passes equilibrate these rows (newtons, and torque
    fractions) as well as ten; the termination tests are osqp 0.6's: the primal and dual residuals.

    ``row_scaling`` (default): instead of OSQP's Ruiz passes (``scaling = 0``), the tick scales each row ``a`` of
    the constraint matrix and its bounds by ``(a^T P^-1 a)^-1/2``, the rule that gives the dual problem ADMM iterates
    on (its Hessian ``A P^-1 A^T``) a unit diagonal. The QP and its answer are the same; the rows' scales are the
    plan sample's for the cone rows (a table) and the tick's for the torque rows (from its legs' Jacobians). Why:
    every tick changed the matrices, and osqp then undid and redid its Ruiz scaling, 2.2 of the update's 4.6 us
    (replayed ticks, osqp 1.1.3); and Ruiz equilibrates the matrices' entries, not the dual's curvature, which at
    the flips' last sample is what ADMM needs: there ``P`` has a condition number of 4.7e4 (the landing tilt
    weight in ``P_f`` seen through ``B``: a stiff direction over ``R dt``) and the ticks held on it after the plan's
    end took 170-200 iterations. Replayed on the takeoff ticks of the eight bundled static motions (2026-12-18),
    against Ruiz's 3 passes: ADMM iterations a tick 31.3 -> 26.4 on the flips (99th percentile 198 -> 138),
    12.7-17.5 against 12.9-18.3 on the others, answers within the tolerances (as close to DAQP's exact ones). OSQP
    then tests the primal residual in the scaled rows, a row's tolerance ``eps / e`` in its own units: so all rows
    are scaled by one factor more, the sample's smallest cone-row scale made 1, and no row in newtons is held to
    less than ``eps``; the relative tolerance is divided by ``sqrt(1 + mu^2)``, the spread of the cone rows' scales
    (``P = I``), as OSQP measures it against the largest scaled row.

    ``unconstrained_first`` (default, with ``row_scaling``): a tick first forms the QP's unconstrained minimiser (the
    swing feet's forces at zero, the stance feet's by a Cholesky solve of their block of ``P``) and, if it meets
    every row exactly (no tolerance), answers with it: that is the QP's solution (the KKT conditions with all
    multipliers zero), to rounding where OSQP's is to its tolerance; OSQP's next solve starts from it (``x``, and
    ``y = 0``). Measured in rollouts of the eight bundled static motions (2026-12-18): 64-100 % of the takeoff
    ticks (the spin: all), which had cost OSQP's matrix update, vector update and 10-15 iterations, ~19 us of the
    tick; the landings moved by at most 5 um (bitid), the paper study's VBOC mean not at all (1.220584 %, 40/40).
    It also keeps OSQP's rho: a solve with no active row had adapted it to its floor (1e-6), and the next tick with
    one then took 35-40 iterations to bring it back.
    """

    eps_abs: float = 1e-5
    eps_rel: float = 1e-5
    max_iter: int = 1000
    polishing: bool = False
    check_termination: int = 5
    adaptive_rho: bool = True
    adaptive_rho_interval: int = 0
    scaling: int = 0
    check_dualgap: bool = False
    rho: float = 0.1
    solver: str = "osqp"
    daqp_primal_tol: float = 1e-9
    row_scaling: bool = True
    unconstrained_first: bool = True

    def __post_init__(self) -> None:
        if self.solver not in _QP_SOLVERS:
            raise ValueError(f"QPSettings.solver must be one of {', '.join(_QP_SOLVERS)}, got {self.solver!r}")

    def daqp_settings(self) -> dict:
        """DAQP's settings (``daqp.Model.settings``): its primal tolerance; the rest DAQP's defaults."""
        return {"primal_tol": self.daqp_primal_tol}

    def osqp_kwargs(self) -> dict:
        """Keyword arguments of ``osqp.OSQP.setup``."""
        return dict(eps_abs=self.eps_abs, eps_rel=self.eps_rel, max_iter=self.max_iter, polishing=self.polishing,
                    check_termination=self.check_termination, adaptive_rho=self.adaptive_rho, rho=self.rho,
                    adaptive_rho_interval=self.adaptive_rho_interval, scaling=self.scaling,
                    check_dualgap=self.check_dualgap, verbose=False, warm_starting=True)


@functools.cache
def _osqp_algebra() -> str:
    """OSQP's default linear-algebra backend, looked up once: ``osqp.OSQP()`` looks for every backend again
    (a failed import of each one it lacks searches the module path: 0.3 ms, every replan's VBOC)."""
    return osqp.default_algebra()


@dataclass(frozen=True, eq=False)
class _QPStructure:
    """What a VBOC's QP has in common with every other of the same friction coefficient (:func:`_qp_structure`):
    P's pattern (the upper triangle, CSC order), the constraint matrix and where its torque rows' entries sit."""

    P_rows: np.ndarray            # (78,) row and column of P's entries, CSC order
    P_cols: np.ndarray
    P_pattern: sparse.csc_matrix  # (12, 12) that pattern (values: placeholders)
    A_qp: sparse.csc_matrix       # (40, 12) :meth:`VBOCController._constraint_matrix` (never written to)
    A_tau_index: np.ndarray       # (4, 9) per foot the torque block's entries in A_qp.data, row-major


@functools.lru_cache(maxsize=8)
def _qp_structure(mu: float) -> _QPStructure:
    """The QP structure for friction ``mu``, built once: a replanning VBOC makes a controller per replan, and
    the sparse matrices' construction (SciPy's checks) cost ~0.3 ms of each."""
    iu_row, iu_col = np.triu_indices(N_CONTROL)
    order = np.lexsort((iu_row, iu_col))                       # column-major (CSC) order
    P_rows, P_cols = iu_row[order], iu_col[order]
    P_pattern = sparse.csc_matrix((np.ones(len(P_rows)), (P_rows, P_cols)), shape=(N_CONTROL, N_CONTROL))
    assert P_pattern.nnz == len(P_rows) and P_pattern.has_sorted_indices
    A_dense = VBOCController._constraint_matrix(mu)
    A_qp = sparse.csc_matrix(A_dense)
    assert A_qp.nnz == int(np.count_nonzero(A_dense))
    # The torque rows' entries in A's CSC data: per foot its (3, 3) block, row-major.
    rows, cols = np.nonzero(A_dense.T)                                    # column-major order = CSC
    index = {(int(r), int(c)): n for n, (c, r) in enumerate(zip(rows, cols))}
    A_tau_index = np.array([[index[(_N_CONE_ROWS + 3 * i + a, 3 * i + b)] for a in range(3) for b in range(3)]
                            for i in range(N_FEET)])
    for a in (P_rows, P_cols, A_qp.data, A_qp.indices, A_qp.indptr, A_tau_index):
        a.setflags(write=False)
    return _QPStructure(P_rows=P_rows, P_cols=P_cols, P_pattern=P_pattern, A_qp=A_qp, A_tau_index=A_tau_index)


@functools.lru_cache(maxsize=8)
def _row_scale_matrix_part(mu: float) -> np.ndarray:
    """:func:`jumpcli.control.kernels.vboc_row_scale_part` for friction ``mu`` (the constraint matrix's set-up values,
    their rows and columns, ``mu``), made once per friction."""
    from jumpcli.control import kernels

    A = _qp_structure(mu).A_qp
    return kernels.vboc_row_scale_part(A.data, A.indices, np.repeat(np.arange(N_CONTROL), np.diff(A.indptr)), mu)


class VBOCController:
    """Variational-based optimal control (docs/method.md section 5): the LQR law projected on ``U(f_d)``.

    Each tick, at plan sample ``k = round(t_s / ctrl_dt)`` (held after the plan's end):

    1. ``s = error_state(state, plan[k])`` (24,);
    2. solve ``min du^T H du + 2 s^T P_k B_k du`` s.t. ``f_d,k + du in U(f_d,k)``, with
       ``H = R_weight`` so that the unconstrained answer is ``-R^-1 B^T P s``;
    3. return ``f = f_d,k + du`` for feet in stance (clipped into ``U``, which removes
       OSQP's residual violation of about its tolerance), zero for the others.

    A foot is in stance when it is in planned contact at ``k`` and (if
    ``use_measured_contact``) measured in contact. ``U`` per stance foot: friction pyramid
    with the plan's ``mu``, ``max(f_z_min, f_z,d - delta) <= f_z <= min(f_max, f_z,d + delta)``
    with ``delta = normal_band_n`` (default ``DEFAULT_NORMAL_BAND_FRACTION * f_max``; pass
    ``math.inf`` for the plain ``[f_z_min, f_max]``), and ``|f_x|, |f_y| <= mu f_max`` (implied,
    kept as box rows so the pattern stays constant); and, when the state carries the joint angles
    and the trunk's rotation and the plan's robot its leg kinematics, the leg's joint torques
    ``|J^T R_trunk^T f| <= tau_max`` (:meth:`_torque_block`; the A matrix's values change every tick).

    Closed form (``settings.solver = "auto"`` and ``H = c I``, as the planner makes it;
    attribute ``closed_form``): the objective is then ``c |du - du_lqr|^2`` up to a constant
    and ``U`` is a product over feet, so the QP's answer is, per stance foot, the Euclidean
    projection of the LQR force ``f_d + du_lqr`` onto ``U`` (:func:`_project_onto_U`), computed
    exactly without OSQP (without the torque rows): ``qp_status`` "solved", ``qp_iterations`` 0,
    never a failure but for a non-finite error state. Otherwise OSQP solves the QP, as follows.

    OSQP form (``1/2 x^T P x + q^T x``): ``P = H / h``, ``q = B^T P s / h`` with ``h`` the
    mean of ``diag(H)``; the minimiser is unchanged and the dual residual is in newtons.
    ``B_k^T P_k / h`` is precomputed for every sample, and so are the bounds of every
    row for both the stance and the swing case, and the plan's part of the error state;
    a tick selects them. The tick talks to OSQP's extension object directly: the
    ``osqp.OSQP`` wrapper's ``update`` and ``solve`` cost about 12 us a tick more (they
    re-clip the bounds, cache the data for derivatives and copy the info into a namespace).

    Warm start: OSQP starts each tick from the previous tick's primal-dual solution and
    rho (or, after a tick answered by its unconstrained minimiser, :class:`QPSettings` ``unconstrained_first``, from
    that answer with zero multipliers). If that solve fails (status other than solved / solved inaccurate), it is retried
    once cold (x = y = 0, initial rho): rare ticks with a large error near the friction
    pyramid's apex stall from a distant warm start but solve cold. If the retry fails too,
    or the error state is not finite, the tick falls back to the planned forces (zero for
    feet not in stance) and sets ``qp_failed``; the next tick starts cold.

    DAQP (``settings.solver = "daqp"``): the same QP data (``P``, ``q``, the rows and bounds, dense)
    to DAQP every tick, solved from a cold start (no state carried between ticks); the answer is
    clipped into ``U`` as OSQP's is; an exit flag other than optimal (an infeasible QP: torque rows
    that the normal band contradicts) falls back as an OSQP failure does.

    ``share_qp_with``: another VBOC whose OSQP workspace this one uses instead of setting up its own (the
    same friction, QP settings and torque rows; a replan's VBOC, :class:`jumpcli.control.replan.ReplanningVBOC`):
    made without touching the workspace, it must :meth:`take_qp` before its first tick. (On DAQP each
    has its own workspace.)

    Raises:
        SolverError: OSQP could not be set up.
    """

    name: str = "vboc"

    def __init__(self, plan: Plan, *, settings: QPSettings = QPSettings(), normal_band_n: float | None = None,
                 f_z_min_n: float = 0.0, use_measured_contact: bool = True,
                 share_qp_with: VBOCController | None = None) -> None:
        self.plan = plan
        self.tracking = tr = plan.tracking
        self.settings = settings
        self.use_measured_contact = use_measured_contact
        mu = float(plan.spec.physics.mu)
        f_max = float(plan.spec.physics.f_max_n)
        self.mu = mu
        self.f_max_n = f_max
        self.f_z_min_n = float(f_z_min_n)
        self.normal_band_n = DEFAULT_NORMAL_BAND_FRACTION * f_max if normal_band_n is None else float(normal_band_n)
        if not self.normal_band_n >= 0.0:
            raise ValueError(f"normal_band_n must be >= 0, got {normal_band_n}")
        if not 0.0 <= self.f_z_min_n <= f_max:
            raise ValueError(f"f_z_min_n must lie in [0, f_max = {f_max}], got {f_z_min_n}")
        self._last = len(tr.t_s) - 1

        H = np.asarray(tr.qp_H, dtype=float)                       # (M+1, 12, 12)
        G = np.asarray(tr.qp_G, dtype=float)                       # (M+1, 12, 24)
        # Exactly symmetric (the planner's) passes without the tolerance test.
        if H.shape != (len(tr.t_s), N_CONTROL, N_CONTROL) or not (
                np.array_equal(H, np.swapaxes(H, 1, 2)) or np.allclose(H, np.swapaxes(H, 1, 2))):
            raise ValueError("tracking.qp_H must be (M+1, 12, 12) symmetric matrices")
        try:
            np.linalg.cholesky(H)          # a batched Cholesky succeeds exactly when every H_k is positive definite
        except np.linalg.LinAlgError:
            raise ValueError("tracking.qp_H must be positive definite at every sample") from None
        self.H = H
        # Per sample the QP is scaled by h_k = mean(diag(H_k)) so that OSQP's residuals are in newtons.
        scalar = bool(np.array_equal(H, H[:, :1, :1] * np.eye(N_CONTROL)))          # every H_k = c_k I
        self._h_scale = np.mean(np.diagonal(H, axis1=1, axis2=2), axis=1)        # (M+1,)
        if scalar:
            self._h_scale = H[:, 0, 0].copy()      # exactly c_k, so that the closed form's tables are exact
        # (M+1, 12, 24): G_k / h_k, contiguous so q = self._BtP[k] @ s is one matvec.
        self._BtP = np.ascontiguousarray(G / self._h_scale[:, None, None])
        self.closed_form = settings.solver == "auto" and scalar
        # (M+1, 12, 24): -G_k / c_k for H_k = c_k I, so du_lqr = self._lqr_gain[k] @ s.
        self._lqr_gain = np.ascontiguousarray(-self._BtP) if self.closed_form else None
        # OSQP's P: the upper triangle of H_k / h_k, every entry kept (a constant pattern), its
        # values per sample in CSC order; the tick updates them when they change (discrete Riccati).
        structure = _qp_structure(mu)
        self._P_rows, self._P_cols = structure.P_rows, structure.P_cols
        self._P_x = np.ascontiguousarray((H / self._h_scale[:, None, None])[:, self._P_rows, self._P_cols])
        self._P_varies = not bool(np.all(self._P_x == self._P_x[0]))
        self._P_k = 0
        self._f_d = np.ascontiguousarray(np.where(tr.contact[:, :, None], tr.forces_n, 0.0))  # (M+1, 4, 3)
        # Read-only: a tick's command hands out its row as the planned forces, a view, not a copy.
        self._f_d.flags.writeable = False
        self._contact = np.ascontiguousarray(tr.contact, dtype=bool)
        (self._l_stance, self._u_stance, self._l_swing, self._u_swing,
         self._lo_z, self._hi_z) = self._bounds_table()
        # (M+1, 2, 4, 7): [l; u] per foot and cone row, clipped to OSQP's infinity as its wrapper would.
        shape = (len(tr.t_s), 2, N_FEET, ROWS_PER_FOOT)
        self._lu_stance = np.clip(np.stack([self._l_stance, self._u_stance], axis=1), -_OSQP_INFTY,
                                  _OSQP_INFTY).reshape(shape)
        self._lu_swing = np.clip(np.stack([self._l_swing, self._u_swing], axis=1), -_OSQP_INFTY,
                                 _OSQP_INFTY).reshape(shape)
        # Per-sample tables of the tick, as arrays (error state) and as nested lists of floats (clipping).
        self._offset = _plan_error_offset(tr.com_pos_m, tr.com_vel_mps, tr.omega_body_radps, tr.feet_m)
        self._R_d_T = np.swapaxes(np.asarray(tr.R, dtype=float), -1, -2)
        # The clipping's lists, per sample the first time a tick asks for it (:meth:`_float_rows`): a replan's
        # VBOC ticks on a few of its samples before the next replan takes over, and converting every sample
        # up front cost ~0.3 ms of each replan. The closed form's f_d flat (M+1, 12), made only for it.
        self._rows: dict[int, tuple[list, list, list, list]] = {}
        if self.closed_form:
            self._f_d_flat = np.ascontiguousarray(self._f_d.reshape(len(tr.t_s), N_CONTROL))
        self._x0 = np.zeros(N_CONTROL)
        self._y0 = np.zeros(_N_ROWS)
        # The tick's row bounds [l; u] (2, 40), rewritten every tick (OSQP copies them in): views of the
        # cone rows per foot (2, 4, 7) and of the torque rows (2, 4, 3).
        self._lu = np.empty((2, _N_ROWS))
        self._l, self._u = self._lu      # its rows, made once (the solvers read them every tick)
        self._lu_cone = self._lu[:, :_N_CONE_ROWS].reshape(2, N_FEET, ROWS_PER_FOOT)
        self._lu_tau = self._lu[:, _N_CONE_ROWS:].reshape(2, N_FEET, TORQUE_ROWS_PER_FOOT)

        self._A_qp = structure.A_qp
        self._A_tau_index = structure.A_tau_index
        self._A_x = np.ascontiguousarray(self._A_qp.data.copy())
        # The legs' kinematics and torque limits of the plan's robot (None: a parameter set without them).
        robot = robot_params(plan.spec.robot)
        self._legs = robot.legs
        self._foot_radius_m = float(robot.foot_radius_m)
        self._inv_torque_limit = np.ascontiguousarray(1.0 / robot.torque_limit_nm, dtype=float)
        # The compiled tick (imported here: numba is the tracking path's alone, never a plan's or a validation's),
        # its tables: the legs' per-leg floats (LegGeometry's: abduction origin, lateral, l1, l2, knee branch,
        # joint signs), stand-ins for the joints of a state without them, R_d^T contiguous, and where the torque
        # blocks go in the constraint matrix's values (OSQP's; DAQP's dense matrix in _setup_daqp).
        from jumpcli.control import kernels

        self._kernels = kernels
        self._legs_table = np.zeros((N_FEET, 16)) if robot.legs is None else robot.legs.per_leg_table
        self._no_legs = (np.zeros(3 * N_FEET), np.eye(3))
        self._R_d_T_c = np.ascontiguousarray(self._R_d_T)
        self._A_kernel = (self._A_x, self._A_tau_index)
        # The tick's compiled calls read sample k's rows from one table and the constants from one array
        # (kernels.vboc_sample_table, vboc_constants); the planned contacts per sample as foot bits.
        self._sample_table = kernels.vboc_sample_table(self._offset, self._R_d_T_c, self._BtP, self._f_d,
                                                       self._lu_stance, self._lu_swing, self._lo_z, self._hi_z)
        self._consts = kernels.vboc_constants(self._legs_table, self._inv_torque_limit, self._foot_radius_m,
                                              _OSQP_INFTY)
        self._contact_bits = [foot_bits(c) for c in self._contact]
        self._ctrl_dt_s = float(tr.ctrl_dt_s)
        self._q = np.empty(N_CONTROL)        # the tick's q (OSQP and DAQP copy it in)
        # The unconstrained answer of the tick (QPSettings.unconstrained_first), and the last one that was the tick's
        # answer, to start OSQP's next solve from (pending: no solve since).
        self._x_free = np.empty(N_CONTROL)
        self._warm_x = np.empty(N_CONTROL)
        self._warm_pending = False
        self.torque_rows = robot.legs is not None
        # Whether a state with the joint angles gets the torque rows (the closed form has none), and the tick's
        # compiled calls, looked up once (per tick).
        self._torque_rows_possible = not self.closed_form and robot.legs is not None
        self._qp_data_kernel, self._clip_kernel = kernels.vboc_sample_qp_data, kernels.vboc_sample_clip
        # OSQP's rows scaled by the tick (QPSettings.row_scaling): the kernel that also scales them, its tables.
        self._row_scaled = settings.row_scaling and settings.solver != "daqp" and not self.closed_form
        self._unconstrained_first = settings.unconstrained_first
        if self._row_scaled:
            self._sample_table, self._consts = self._row_scale_tables()
            self._qp_data_kernel = kernels.vboc_scaled_qp_data
        self._rho0 = settings.rho
        self._daqp: daqp.Model | None = None
        if share_qp_with is not None:
            self._check_shareable(share_qp_with)
        if settings.solver == "daqp":
            self.name = "vboc-daqp"
            self._setup_daqp(structure)
            return
        if share_qp_with is not None:
            self._share_qp(share_qp_with)
            return
        self._solver = osqp.OSQP(algebra=_osqp_algebra())
        self._qp_user = [self]          # which of the VBOCs sharing this OSQP workspace last held it
        P_qp = structure.P_pattern.copy()
        P_qp.data = self._P_x[0].copy()       # explicit zeros kept: the pattern never changes
        try:
            free = np.full(TORQUE_ROWS_PER_FOOT * N_FEET, _OSQP_INFTY)
            with OsqpOutputToStderr():
                # A copy of A: osqp's wrapper keeps the matrix it is set up with and, updated through it
                # (_WrapperCalls), sets its values to the tick's array, which the cached structure must not share.
                self._solver.setup(P_qp, np.zeros(N_CONTROL), self._A_qp.copy(),
                                   np.concatenate([self._lu_stance[0, 0].ravel(), -free]),
                                   np.concatenate([self._lu_stance[0, 1].ravel(), free]), **self._osqp_kwargs())
        except (osqp.OSQPException, ValueError) as exc:  # pragma: no cover - defensive
            raise SolverError(f"{plan.spec.source}: VBOC: OSQP setup failed: {exc}") from exc
        self._osqp = osqp_calls(self._solver)
        # Whether the workspace is as reset() leaves it (no solve since): shared with the VBOCs that share it.
        self._qp_fresh = [False]
        self.reset()

    def _osqp_kwargs(self) -> dict:
        """OSQP's set-up settings: :meth:`QPSettings.osqp_kwargs`, with row scaling its relative tolerance divided by
        ``sqrt(1 + mu^2)``: OSQP measures it against the largest scaled row, and a pyramid row's scale is that much
        below a box row's (``P = I``), so each row in newtons keeps its relative tolerance too."""
        kwargs = self.settings.osqp_kwargs()
        if self._row_scaled:
            kwargs["eps_rel"] = self.settings.eps_rel / math.sqrt(1.0 + self.mu * self.mu)
        return kwargs

    def _row_scale_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """The tick's tables for the unconstrained answer and OSQP's row scaling
        (:func:`jumpcli.control.kernels.vboc_scaled_qp_data`): ``P_k`` per sample after the sample table, and room
        for the rows' scales, which a sample's first scaled tick computes (a replan's VBOC ticks on a few of its
        samples: computing them all up front cost 0.2-0.4 ms of each); the constraint matrix's set-up values, their
        rows and columns and the friction after the constants."""
        table = self._kernels.vboc_row_scale_table(self._sample_table, self.H / self._h_scale[:, None, None])
        return table, np.concatenate([self._consts, _row_scale_matrix_part(self.mu)])

    def _check_shareable(self, other: VBOCController) -> None:
        if (other.mu != self.mu or other.settings != self.settings or other.torque_rows != self.torque_rows
                or other.closed_form != self.closed_form):
            raise ValueError("share_qp_with: a VBOC with another friction, QP settings or torque rows")

    def _share_qp(self, other: VBOCController) -> None:
        """Use ``other``'s OSQP workspace instead of setting one up (a replan's VBOC: OSQP's set-up is ~1 ms of
        it). The QPs have one structure (the same friction, settings and torque rows); the values differ, so
        whoever ticks on it after another one did first calls :meth:`take_qp`."""
        self._solver, self._osqp, self._qp_user = other._solver, other._osqp, other._qp_user
        self._qp_fresh = other._qp_fresh

    def _setup_daqp(self, structure: _QPStructure) -> None:
        """The QP's DAQP workspace (``settings.solver = "daqp"``): the same QP as OSQP's (``P``, ``q``, the 40
        rows and their bounds), dense, solved exactly by DAQP's dual active set every tick. Its own workspace
        even for a replan's VBOC (``share_qp_with``): DAQP's set-up of 12 variables costs microseconds."""
        n = len(self.tracking.t_s)
        # (M+1, 12, 12) the full P_k = H_k / h_k, the scaled weight OSQP gets as its upper triangle.
        self._P_dense = np.ascontiguousarray(self.H / self._h_scale[:, None, None])
        self._A_dense = np.ascontiguousarray(structure.A_qp.toarray())
        # The torque blocks' entries in A_dense's flat data, per foot row-major (A_tau_index's order).
        self._A_dense_tau = np.array([(_N_CONE_ROWS + 3 * i + a) * N_CONTROL + 3 * i + b for i in range(N_FEET)
                                      for a in range(TORQUE_ROWS_PER_FOOT) for b in range(3)])
        self._A_kernel = (self._A_dense.reshape(-1), self._A_dense_tau.reshape(N_FEET, 9))
        self._no_sense = np.zeros(_N_ROWS, dtype=np.int32)
        model = daqp.Model()
        free = np.full(TORQUE_ROWS_PER_FOOT * N_FEET, _OSQP_INFTY)
        flag, _ = model.setup(self._P_dense[0], np.zeros(N_CONTROL), self._A_dense,
                              np.concatenate([self._lu_stance[0, 1].ravel(), free]),
                              np.concatenate([self._lu_stance[0, 0].ravel(), -free]))
        if flag < 0:  # pragma: no cover - defensive
            raise SolverError(f"{self.plan.spec.source}: VBOC: DAQP setup failed (exit flag {flag})")
        model.settings = self.settings.daqp_settings()
        self._daqp = model
        self._P_k = 0
        assert n == len(self._P_dense)

    def warm_up(self, state: TrackingState) -> ForceCommand:
        """The command of a tick at the plan's t = 0 on ``state``, then the controller as it was: its first real
        tick after the settle phase then runs with its code and data in the caches (measured cold, that tick cost
        ~300 us, five ordinary ones: the mass matrix's, OSQP's and the kernels' code evicted by 250 settle ticks).

        On OSQP the workspace is put back as :meth:`reset` after its set-up leaves it: ``q = 0`` first (OSQP's
        cost scaling reads ``q``), then ``P`` (the sample the controller holds) and ``A`` (the set-up's), which
        OSQP scales afresh and refactors, the set-up's row bounds (their types), then the reset (``rho``, the zero
        warm start). Only the workspace's own user warms it; a shared one (a replan's) is left alone, and the
        answer is then the planned forces. DAQP and the closed form carry nothing between ticks; DAQP's warm tick
        writes its H anew (the same matrix), so that the path of a tick at a new sample is warm as well.
        """
        tr = self.tracking
        if self._daqp is None and not self.closed_form and (self._qp_user[0] is not self or self._P_k < 0):
            return ForceCommand._solved(self._f_d[0].copy(), self._f_d[0].copy(), np.zeros(24), "none")
        if self._daqp is not None:
            # The warm tick writes DAQP its H as a tick at a new sample does (the set-up's, the same numbers again):
            # the takeoff's second tick is the first to, and cold, that cost it ~10 us more than an ordinary one.
            self._P_k = -1
        cmd = self.command(float(tr.t_s[0]), state)
        if self._daqp is None and not self.closed_form:
            free = np.full(TORQUE_ROWS_PER_FOOT * N_FEET, _OSQP_INFTY)
            l0 = np.concatenate([self._lu_stance[0, 0].ravel(), -free])
            u0 = np.concatenate([self._lu_stance[0, 1].ravel(), free])
            solver = self._osqp
            with OsqpOutputToStderr():
                solver.update_data_vec(self._x0, l0, u0)
                solver.update_data_mat(self._P_x[self._P_k], None, self._A_qp.data, None)
                solver.update_data_vec(self._x0, l0, u0)
            self._qp_fresh[0] = False
            self.reset()
        return cmd

    def take_qp(self) -> None:
        """Make this VBOC the user of its (possibly shared, :meth:`_share_qp`) OSQP workspace and :meth:`reset`
        it: if another VBOC ticked on it last, the next tick writes this one's P (whatever its pattern of
        change) and its A. Nothing but the reset for a VBOC that was its last user (and one on DAQP, whose
        workspace is its own)."""
        if self._daqp is None and self._qp_user[0] is not self:
            self._qp_user[0] = self
            self._P_k = -1
        self.reset()

    @staticmethod
    def _constraint_matrix(mu: float) -> np.ndarray:
        """(40, 12) constraint matrix on du: the constant cone rows (block-diagonal per foot, see
        ROWS_PER_FOOT), then each foot's torque rows (a dense 3 x 3 block, ones as placeholders: the
        tick sets their values, see :meth:`_torque_block`)."""
        block = np.array([[1.0, 0.0, -mu], [1.0, 0.0, mu], [0.0, 1.0, -mu], [0.0, 1.0, mu],
                          [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        return np.vstack([np.kron(np.eye(N_FEET), block), np.kron(np.eye(N_FEET), np.ones((3, 3)))])

    def _torque_block(self, state: TrackingState) -> np.ndarray | None:
        """(4, 3, 3) per foot the map from its force (world, N) to its leg's joint torques as fractions of
        their limits, ``J^T R_trunk^T / tau_max`` (:meth:`jumpcli.robots.kinematics.LegGeometry.jacobian`
        at the contact point, at the measured joint angles), or None without the means to form it."""
        if self._legs is None or state.joint_pos_rad is None or state.R_world_trunk is None:
            return None
        return self._legs.torque_maps(state.joint_pos_rad, state.R_world_trunk, self._foot_radius_m,
                                      self._inv_torque_limit)

    def _bounds_table(self) -> tuple[np.ndarray, ...]:
        """Row bounds for every sample, (M+1, 28) each: l, u if every foot were in stance, l, u if in swing;
        then the normal-force band lo_z, hi_z (M+1, 4) [N]."""
        mu, f_max, inf = self.mu, self.f_max_n, np.inf
        fd = self._f_d  # (M+1, 4, 3)
        fx, fy, fz = fd[..., 0], fd[..., 1], fd[..., 2]
        hi_z = np.minimum(f_max, fz + self.normal_band_n)
        lo_z = np.minimum(np.maximum(self.f_z_min_n, fz - self.normal_band_n), hi_z)
        box = mu * f_max
        n = fd.shape[0]
        ninf = np.full((n, N_FEET), -inf)
        pinf = np.full((n, N_FEET), inf)
        # Rows in terms of du: row value = A_row @ du, constraint on f = row value + A_row @ f_d.
        l_st = np.stack([ninf, -(fx + mu * fz), ninf, -(fy + mu * fz), -box - fx, -box - fy, lo_z - fz], axis=-1)
        u_st = np.stack([-(fx - mu * fz), pinf, -(fy - mu * fz), pinf, box - fx, box - fy, hi_z - fz], axis=-1)
        # Swing: f = 0 exactly by the three identity rows; the pyramid rows are left free (redundant).
        l_sw = np.stack([ninf, ninf, ninf, ninf, -fx, -fy, -fz], axis=-1)
        u_sw = np.stack([pinf, pinf, pinf, pinf, -fx, -fy, -fz], axis=-1)
        shape = (n, _N_CONE_ROWS)
        rows = tuple(np.ascontiguousarray(b.reshape(shape)) for b in (l_st, u_st, l_sw, u_sw))
        return rows + (lo_z, hi_z)

    def reset(self) -> None:
        """Warm start from zero (du = 0, no active constraint) and OSQP's initial rho on the next tick.

        After a reset the same tick sequence gives bit-identical commands. (DAQP starts every tick cold.)
        Nothing to do when no solve ran on the workspace since the last reset: the takeoff's start resets
        the controller its construction reset, and OSQP's update_rho refactors its KKT system (with the
        warm start, 40-60 us of the takeoff's first tick, its caches cold after the settle phase).
        """
        self._warm_pending = False
        if self._daqp is not None or self._qp_fresh[0]:
            return
        with OsqpOutputToStderr():
            self._osqp.update_rho(self._rho0)
            self._osqp.warm_start(self._x0, self._y0)
        self._qp_fresh[0] = True

    def stance(self, t_s: float, state: TrackingState) -> np.ndarray:
        """(4,) bool: the feet the QP may push with at ``t_s``."""
        k = _nearest_sample(t_s, self.tracking.ctrl_dt_s, self._last)
        return self._stance(k, state)

    def _stance(self, k: int, state: TrackingState) -> np.ndarray:
        """(4,) bool, read-only (a :data:`FOOT_MASKS` entry or a row of the plan's contacts)."""
        if self.use_measured_contact:
            return FOOT_MASKS[self._contact_bits[k] & foot_bits(state.foot_contact)]
        return self._contact[k]

    def lqr_du(self, t_s: float, s: np.ndarray) -> np.ndarray:
        """(12,) the unconstrained minimiser ``-H_k^-1 G_k s`` at ``t_s`` [N] (``-R^-1 B^T P s`` for the continuous plan)."""
        k = _nearest_sample(t_s, self.tracking.ctrl_dt_s, self._last)
        return -np.linalg.solve(self.H[k], self.tracking.qp_G[k] @ np.asarray(s, dtype=float))

    def command(self, t_s: float, state: TrackingState) -> ForceCommand:
        """Error state, QP, forces (see the class docstring)."""
        k = min(max(int(math.floor(t_s / self._ctrl_dt_s + 0.5)), 0), self._last)     # _nearest_sample
        # _stance, inline (per tick)
        stance = (FOOT_MASKS[self._contact_bits[k] & foot_bits(state.foot_contact)] if self.use_measured_contact
                  else self._contact[k])
        # The QP's data in one compiled call (jumpcli.control.kernels.vboc_qp_data: the error state about sample k,
        # q, the row bounds and the torque rows, as command_error_state forms them from the error state). The closed
        # form takes the error state alone: it has no torque rows.
        s, q = np.empty(24), self._q
        q_joint, R_trunk = state.joint_pos_rad, state.R_world_trunk
        torque_rows = self._torque_rows_possible and q_joint is not None and R_trunk is not None
        if not torque_rows:
            q_joint, R_trunk = self._no_legs
        A_flat, A_index = self._A_kernel
        if self._row_scaled:
            # jumpcli.control.kernels.vboc_scaled_qp_data: the same data, then the unconstrained answer if it meets
            # every row, else the rows scaled.
            status = self._qp_data_kernel(
                k, self._sample_table, self._consts, A_index, state.com_pos_world_m, state.R_world_body,
                state.com_vel_world_mps, state.omega_body_radps, state.foot_pos_world_m, stance, q_joint, R_trunk,
                torque_rows, A_flat, s, q, self._lu, self._unconstrained_first, self._x_free)
            if status == self._kernels.UNCONSTRAINED:
                # The QP's answer with no row active (KKT, zero multipliers), exact: OSQP's next solve starts there.
                self._warm_x, self._x_free = self._x_free, self._warm_x       # (buffers swapped: no copy)
                self._warm_pending = True
                f = np.empty((N_FEET, 3))
                self._clip_kernel(k, self._sample_table, self._warm_x, stance, self.mu, f)
                return ForceCommand._solved(f, self._f_d[k], s, "solved", 1)
        else:
            status = self._qp_data_kernel(
                k, self._sample_table, self._consts, A_index, state.com_pos_world_m, state.R_world_body,
                state.com_vel_world_mps, state.omega_body_radps, state.foot_pos_world_m, stance, q_joint, R_trunk,
                torque_rows, A_flat, s, q, self._lu)
        if status == self._kernels.NO_LOG:
            # An attitude far from a rotation: the error state as numpy's log has it, the QP formed from it.
            s = _error_state_single(state.com_pos_world_m, state.R_world_body, state.com_vel_world_mps,
                                    state.omega_body_radps, state.foot_pos_world_m, self._offset[k], self._R_d_T[k])
            return self.command_error_state(k, s, stance, self._torque_block(state) if torque_rows else None)
        if self.closed_form:
            return self.command_error_state(k, s, stance)
        if status == self._kernels.NONFINITE:
            return self._fallback(self._f_d[k], stance, s, "nonfinite error state", 0)
        if self._daqp is not None:
            return self._solve_daqp(k, s, stance, q, torque_rows)
        return self._solve(k, s, stance, q, torque_rows)

    def command_error_state(self, k: int, s: np.ndarray, stance: np.ndarray,
                            torque_block: np.ndarray | None = None) -> ForceCommand:
        """The QP at plan sample ``k`` for a given error state ``s`` (24,), stance mask (4,) and the legs'
        torque maps ``torque_block`` (4, 3, 3; :meth:`_torque_block`; None: no torque rows)."""
        f_d = self._f_d[k]
        if self.closed_form:
            du = self._lqr_gain[k] @ s
            # du @ du is finite when every entry is (an overflow, |du| > 1e154, goes to the entrywise check).
            if not math.isfinite(du @ du) and not np.isfinite(du).all():
                return self._fallback(f_d, stance, s, "nonfinite error state", 0)
            return ForceCommand._solved(self._project(k, du, stance.tolist()), f_d.copy(), s)
        q = self._BtP[k] @ s
        # A finite sum means every entry is finite; only a non-finite sum needs the entrywise check.
        if not math.isfinite(q.sum()) and not np.isfinite(q).all():
            return self._fallback(f_d, stance, s, "nonfinite error state", 0)
        all_down = bool(stance.all())
        lu, lu_cone, lu_tau = self._lu, self._lu_cone, self._lu_tau
        if all_down:
            lu_cone[...] = self._lu_stance[k]
        else:
            np.copyto(lu_cone, np.where(stance[:, None], self._lu_stance[k], self._lu_swing[k]))
        A_x = None
        if self._row_scaled:
            # This tick's QP unscaled (numpy's path): the cone rows' set-up values over the last tick's scaled ones.
            np.copyto(self._A_x, self._A_qp.data)
        if torque_block is None:
            lu_tau[0], lu_tau[1] = -_OSQP_INFTY, _OSQP_INFTY
        else:
            # -1 <= M (f_d + du) <= 1 for the feet in stance: the motors' limits, so that no joint
            # saturates and turns the force asked for into another (a pushing leg at its knee's limit
            # loses the horizontal force and pitches the trunk).
            Mf = np.einsum("kij,kj->ki", torque_block, f_d)
            if all_down:
                np.subtract(-1.0, Mf, out=lu_tau[0])
                np.subtract(1.0, Mf, out=lu_tau[1])
            else:
                lu_tau[0] = np.where(stance[:, None], -1.0 - Mf, -_OSQP_INFTY)
                lu_tau[1] = np.where(stance[:, None], 1.0 - Mf, _OSQP_INFTY)
            A_x = self._A_x if self._daqp is None else self._A_dense
            A_x.reshape(-1)[self._A_kernel[1].reshape(-1)] = torque_block.reshape(-1)
        return self._solve(k, s, stance, q, A_x is not None)

    def _solve(self, k: int, s: np.ndarray, stance: np.ndarray, q: np.ndarray, torque_rows: bool) -> ForceCommand:
        """The tick's QP at sample ``k``: its bounds in ``self._lu``, ``q`` (12,), and (``torque_rows``) the
        torque rows' values in the constraint matrix (OSQP's ``_A_x`` or DAQP's ``_A_dense``); by OSQP, warm
        started, or by DAQP (:meth:`_solve_daqp`); the answer clipped into ``U``."""
        if self._daqp is not None:
            return self._solve_daqp(k, s, stance, q, torque_rows)
        # Row-scaled, every row's values change with the sample.
        A_x = self._A_x if torque_rows or self._row_scaled else None
        f_d = self._f_d[k]
        solver = self._osqp
        self._qp_fresh[0] = False
        # OsqpOutputToStderr's redirect written out: its object and two calls cost ~1 us of a rollout's tick.
        stdout, sys.stdout = sys.stdout, _STDERR_SINK
        try:
            # _P_k < 0: the workspace holds another VBOC's P (take_qp).
            P_new = k != self._P_k and (self._P_varies or self._P_k < 0)
            if P_new or A_x is not None:
                P_x = None
                if P_new:
                    P_x = self._P_x[k]
                    self._P_k = k
                solver.update_data_mat(P_x, None, A_x, None)
            solver.update_data_vec(q, self._l, self._u)
            if self._warm_pending:
                solver.warm_start(self._warm_x, self._y0)
                self._warm_pending = False
            solver.solve()
            info = solver.info
            status, iters = info.status, int(info.iter)
            if status not in _SOLVED_STATUSES:
                # A warm start far from the new answer (with rho adapted to the old one) can stall
                # ADMM near the pyramid's apex; one cold retry solves those.
                self.reset()
                self._qp_fresh[0] = False
                solver.solve()
                info = solver.info
                status, iters = info.status, iters + int(info.iter)
        finally:
            sys.stdout = stdout
        if status not in _SOLVED_STATUSES:
            return self._fallback(f_d, stance, s, status, iters)
        f = np.empty((N_FEET, 3))     # _clip, inline (per tick)
        self._clip_kernel(k, self._sample_table, solver.solution.x, stance, self.mu, f)
        return ForceCommand._solved(f, f_d, s, status, iters)

    def _clip(self, k: int, du: np.ndarray, stance: np.ndarray) -> np.ndarray:
        """(4, 3) ``f = f_d + du`` (``du`` (12,): the QP's answer) clipped into ``U``: f_z into its band, then
        |f_x|, |f_y| <= mu f_z; 0 in swing (:func:`jumpcli.control.kernels.vboc_clip`). OSQP meets the constraints only
        to its tolerance (about ``eps_abs + eps_rel |f|``); this removes that residue so the command is exactly in ``U``."""
        f = np.empty((N_FEET, 3))
        self._clip_kernel(k, self._sample_table, du, stance, self.mu, f)
        return f

    def _solve_daqp(self, k: int, s: np.ndarray, stance: np.ndarray, q: np.ndarray,
                    torque_rows: bool) -> ForceCommand:
        """The tick's QP (its bounds in ``self._lu``) by DAQP, from a cold start; the answer clipped into ``U``
        as OSQP's is (DAQP meets inactive rows to ``daqp_primal_tol``, active ones to rounding)."""
        model = self._daqp
        P = None
        if k != self._P_k and self._P_varies:
            P = self._P_dense[k]
            self._P_k = k
        A = self._A_dense if torque_rows else None
        model.update(H=P, f=q, A=A, bupper=self._u, blower=self._l, sense=self._no_sense)
        x, _, flag, info = model.solve()
        self._qp_x = x
        if flag < 1:
            return self._fallback(self._f_d[k], stance, s, f"daqp exit flag {flag}", int(info["iterations"]))
        f = np.empty((N_FEET, 3))     # _clip, inline (per tick)
        self._clip_kernel(k, self._sample_table, x, stance, self.mu, f)
        return ForceCommand._solved(f, self._f_d[k], s, "solved", int(info["iterations"]))

    def _project(self, k: int, du_lqr: np.ndarray, stance: list[bool]) -> np.ndarray:
        """(4, 3) the closed-form answer: ``f_d + du_lqr`` projected onto ``U`` per stance foot, 0 in swing."""
        f_lqr = (self._f_d_flat[k] + du_lqr).tolist()
        return np.array(_project_feet_onto_U(f_lqr, self._float_rows(k)[3], stance, self.mu)).reshape(N_FEET, 3)

    def _float_rows(self, k: int) -> tuple[list, list, list, list]:
        """Sample ``k``'s planned forces (4 rows of 3), normal-force band lo_z, hi_z (4,) and per foot the
        band (lo_z, hi_z), as Python floats (made once per sample)."""
        rows = self._rows.get(k)
        if rows is None:
            lo, hi = self._lo_z[k].tolist(), self._hi_z[k].tolist()
            rows = self._rows[k] = (self._f_d[k].tolist(), lo, hi, list(zip(lo, hi)))
        return rows

    def _fallback(self, f_d: np.ndarray, stance: np.ndarray, s: np.ndarray, status: str, iters: int) -> ForceCommand:
        self.reset()
        f = np.where(stance[:, None], f_d, 0.0)
        return ForceCommand(forces_world_n=f, planned_forces_world_n=f_d.copy(), qp_status=status, qp_failed=True,
                            qp_iterations=iters, error_state=s)


def _project_onto_U(a: float, b: float, c: float, mu: float, lo: float, hi: float) -> tuple[float, float, float]:
    """Euclidean projection of the force ``(a, b, c)`` [N] onto ``{|x|, |y| <= mu z, lo <= z <= hi}``.

    Needs ``mu >= 0`` and ``0 <= lo <= hi``. Exact, in float arithmetic: for a fixed ``z``
    the nearest ``x, y`` are ``a, b`` clipped into ``[-mu z, mu z]``, which leaves the 1-d
    convex piecewise quadratic ``g(z) = (z - c)^2 + max(|a| - mu z, 0)^2 + max(|b| - mu z, 0)^2``.
    Its slope increases, so its minimiser over the reals is found piece by piece (neither,
    the larger, or both of ``|a|``, ``|b|`` beyond the pyramid); clipped into ``[lo, hi]``
    it is the minimiser over the band (``g`` is convex), and then ``x, y`` follow. The box
    ``|x|, |y| <= mu f_max`` of the QP is implied by ``z <= hi <= f_max``.
    """
    x, y, z = _project_feet_onto_U([a, b, c], [(lo, hi)], [True], mu)
    return x, y, z


def _project_feet_onto_U(f: list[float], bands: list[tuple[float, float]], stance: list[bool],
                         mu: float) -> list[float]:
    """:func:`_project_onto_U` of each foot's force ``f[3 i:3 i + 3]`` in its band ``bands[i]``.

    Zero for a foot not in ``stance``. One loop over the feet (no call per foot: this runs
    every control tick). Returns the forces flat, like ``f``.
    """
    out: list[float] = []
    for i, ((lo, hi), on) in enumerate(zip(bands, stance)):
        if not on:
            out += (0.0, 0.0, 0.0)
            continue
        a, b, c = f[3 * i], f[3 * i + 1], f[3 * i + 2]
        if mu > 0.0:
            big, small = abs(a), abs(b)
            if small > big:
                big, small = small, big
            if c * mu >= big:                                       # z = c: inside the pyramid
                z = c
            else:
                z = (c + mu * big) / (1.0 + mu * mu)                # only the larger side clipped
                if z * mu < small:
                    z = (c + mu * (big + small)) / (1.0 + 2.0 * mu * mu)  # both sides clipped
        else:
            z = c
        z = min(max(z, lo), hi)
        lim = mu * z
        out += (min(max(a, -lim), lim), min(max(b, -lim), lim), z)
    return out


class _WrapperCalls:
    """The extension calls the tick makes, through osqp's public ``osqp.OSQP`` wrapper instead.

    Used only if the installed osqp has no extension object where 1.1.3 keeps it.
    """

    def __init__(self, solver: osqp.OSQP) -> None:
        self._solver = solver
        self.info = None
        self.solution = None

    def update_data_vec(self, q: np.ndarray, l: np.ndarray, u: np.ndarray) -> int:
        self._solver.update(q=q, l=l, u=u)
        return 0

    def update_data_mat(self, P_x: np.ndarray | None, P_i: None, A_x: np.ndarray | None, A_i: None) -> int:
        self._solver.update(Px=P_x, Ax=A_x)
        return 0

    def solve(self) -> int:
        self.solution = self._solver.solve(raise_error=False)
        self.info = self.solution.info
        return 0

    def update_rho(self, rho: float) -> int:
        self._solver.update_settings(rho=rho)
        return 0

    def warm_start(self, x: np.ndarray, y: np.ndarray) -> int:
        self._solver.warm_start(x=x, y=y)
        return 0


def osqp_calls(solver: osqp.OSQP) -> object:
    """The object the tick calls: osqp's extension solver (``osqp.OSQP._solver`` in osqp 1.x) if it has
    the methods used, else :class:`_WrapperCalls` around the public wrapper."""
    ext = getattr(solver, "_solver", None)
    needed = ("update_data_vec", "update_data_mat", "solve", "info", "solution", "update_rho", "warm_start")
    if ext is not None and all(hasattr(ext, name) for name in needed):
        return ext
    return _WrapperCalls(solver)  # pragma: no cover - depends on the installed osqp


def dense_qp_solve(H: np.ndarray, f: np.ndarray, A: np.ndarray, upper: np.ndarray, lower: np.ndarray,
                   sense: np.ndarray) -> tuple[np.ndarray, int, int]:
    """``min 1/2 x^T H x + f^T x`` subject to ``lower <= [x; A x] <= upper`` (the first ``len(upper) - len(A)``
    rows bound the first variables), solved exactly by DAQP's dual active set from a cold start, DAQP's
    default settings: the run-up gait's QP (:class:`jumpcli.control.gait.ConvexMPC`) reaches DAQP here,
    this module being its one importer. ``sense``: DAQP's (int32) row flags, zeros for plain rows; bounds
    at +-1e30 are free. Returns (x, DAQP's exit flag: 1 optimal, < 1 no answer; its iterations)."""
    x, _, flag, info = daqp.solve(H, f, A, upper, lower, sense)
    return x, int(flag), int(info["iterations"])


@dataclass(frozen=True)
class TickTiming:
    """Wall-clock time of ``command()`` over ``n`` ticks [us]."""

    controller: str
    n: int
    median_us: float
    p99_us: float
    max_us: float
    mean_iterations: float
    failures: int


def _perturbed_state(tr: Tracking, k: int, rng: np.random.Generator, scale: float) -> TrackingState:
    return TrackingState(
        com_pos_world_m=tr.com_pos_m[k] + scale * 0.02 * rng.normal(size=3),
        R_world_body=tr.R[k] @ so3.exp(scale * 0.1 * rng.normal(size=3)),
        com_vel_world_mps=tr.com_vel_mps[k] + scale * 0.2 * rng.normal(size=3),
        omega_body_radps=tr.omega_body_radps[k] + scale * 1.0 * rng.normal(size=3),
        foot_pos_world_m=tr.feet_m[k] + scale * 0.005 * rng.normal(size=(N_FEET, 3)),
        foot_contact=tr.contact[k],
    )


def time_ticks(controller: Controller, n: int = 2000, *, scale: float = 1.0, seed: int = 0) -> TickTiming:
    """Micro-benchmark: time ``n`` calls of ``controller.command`` along its plan.

    The states are the plan's samples with seeded Gaussian errors (``scale = 1``: 2 cm,
    0.1 rad, 0.2 m/s, 1 rad/s, 5 mm per foot, 1 sigma), built before timing, without joint angles (so
    VBOC's QP has no joint-torque rows here: a rollout's tick forms them from the measured joints); ticks sweep
    the plan in order, as in a rollout, restarting (and resetting) at its end. The
    controller needs a ``tracking`` attribute (both controllers here have one).
    """
    tr: Tracking = controller.tracking  # type: ignore[attr-defined]
    rng = np.random.default_rng(seed)
    m = len(tr.t_s)
    ks = np.arange(n) % m
    states = [_perturbed_state(tr, int(k), rng, scale) for k in ks]
    times = np.empty(n)
    iters = np.empty(n)
    failures = 0
    for j, (k, st) in enumerate(zip(ks, states)):
        if k == 0:
            controller.reset()
        t = float(tr.t_s[k])
        t0 = time.perf_counter_ns()
        cmd = controller.command(t, st)
        times[j] = (time.perf_counter_ns() - t0) * 1e-3
        iters[j] = cmd.qp_iterations
        failures += cmd.qp_failed
    return TickTiming(controller=controller.name, n=n, median_us=float(np.median(times)),
                      p99_us=float(np.percentile(times, 99)), max_us=float(times.max()),
                      mean_iterations=float(iters.mean()), failures=failures)

