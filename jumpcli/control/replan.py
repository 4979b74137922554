"""Replanning during takeoff: VBOC on a plan re-solved from the measured state (docs/method.md, "Replanning
during takeoff").

:class:`ReplanningVBOC` (``vboc-replan``) tracks the plan as :class:`jumpcli.control.takeoff.VBOCController`
does, and through the takeoff re-solves the takeoff NLP for what is left of it, each replan starting as soon
as the one before is ready (the default) or every ``1 / rate_hz`` seconds:

- **from** the state the controller sees at that tick (COM position and velocity, the whole robot's
  attitude and angular velocity, delay and noise included), the feet that are down where they are seen;
- **over** the remaining horizon: the intervals of the motion's own grid still ahead, the first one cut
  short at the replan's time (the contact schedule, the liftoff time and the knots after the first stay
  the plan's; the NLP for each count of intervals left is built when the controller is made, before the
  jump, and reused: :func:`jumpcli.plan.trajopt.remaining_problem`);
- **about** the original reference's remaining part (the same cost terms at the same knots, and the
  landing term to the same target with the rotation still to turn): from a state on the plan the
  re-solve gives the plan's own remainder, so replanning changes the plan only where the robot is off it;
- **warm-started** from the plan being tracked, the footholds of stances still to come held where it
  put them (a swinging leg is on its way there);

then resamples it at 500 Hz and recomputes the linearisation and Riccati matrices for what remains
(:func:`jumpcli.plan.planner.resample_and_riccati`) and a VBOC on them. All of that (reference, NLP,
prediction, Riccati, VBOC set-up) is timed with ``time.process_time`` (``clock`` "cpu"; or wall time, or
nothing) and charged: the new plan is used from the first tick at least ``charged + latency_s`` after the
replan's tick. The planner works on one replan at a time: at a fixed rate, one that would be ready only
after the next one is due is abandoned then, **dropped** (whatever its outcome); one ready only after the
plan's liftoff time is dropped at any rate; one whose NLP fails (or whose liftoff never comes down to the target's height) in time
**failed**; either way the plan in use stays. Every replan is recorded (:class:`ReplanRecord`).

This module imports no simulator: the controller sees only :class:`jumpcli.control.takeoff.TrackingState`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from jumpcli.constants import CHARGE_CLOCKS, N_FEET
from jumpcli.control.takeoff import ForceCommand, TrackingState, VBOCController
from jumpcli.errors import InfeasibleError, SolverError
from jumpcli.plan import so3
from jumpcli.plan.euler import euler_from_rotation
from jumpcli.plan.planner import Plan, SolverStats, predict_flight, resample_and_riccati
from jumpcli.plan.reference import Reference
from jumpcli.plan.srb import rotation_function, rotation_matrices
from jumpcli.plan.trajopt import TrajOptSolution, is_finite_solution, remaining_problem, solve_remaining
from jumpcli.sim.measure import robot_params

__all__ = [
    "REPLAN_STATUSES",
    "ReplanRecord",
    "ReplanSettings",
    "ReplanningVBOC",
    "replan_summary",
]

REPLAN_STATUSES: tuple[str, ...] = ("accepted", "dropped", "failed")
# A replan's first interval shorter than this is merged into the next (a replan on a knot of the grid), s.
_MIN_FIRST_INTERVAL_S: float = 1e-6
# Replans stop once fewer intervals than this are left. Over the last one the NLP has a single force per
# foot and its reach and torque bounds at the liftoff pose bind: one-interval replans of forward_jump and
# gap_jump predicted touchdowns 11-13 cm short, took over, and landed there (VBOC alone lands within 3 mm).
# With a few more left it still trades the landing for the reference, each replan predicting a little
# further off (platform_jump's went from 1.0 to 3.9 cm over the last four), where VBOC's terminal landing
# weight steers the last ticks better. On the robustness sweep (vboc-replan, 133 cases): 117 succeed
# stopping at 2 intervals, 121 at 3, 123 at 4, 122 at 6.
MIN_REPLAN_INTERVALS: int = 4
# RK4 step of a replan's predicted flight rotation, s.
_FLIGHT_STEP_S: float = 0.01


@dataclass(frozen=True)
class ReplanSettings:
    """How :class:`ReplanningVBOC` replans.

    Attributes:
        rate_hz: replans per second of takeoff (the first one period after its start); 100 Hz is every
            5th tick at 500 Hz. At most the control rate. 0 (the default): as fast as they come, each
            replan starting at the first tick after the one before it is ready (done and charged), as a
            receding-horizon controller runs on a robot: the rate is what the computer sustains, which
            a fixed rate above it would only turn into dropped replans.
        latency_s: added to every replan's charged time, s (a fixed delay: communication, a slower computer).
        clock: the time charged for a replan: "cpu" (this process's CPU time over it), "wall", or "none"
            (only ``latency_s``: reproducible, for experiments and tests).
        max_iter: the NLP solver's iteration cap per replan.
    """

    rate_hz: float = 0.0
    latency_s: float = 0.0
    clock: str = "cpu"
    max_iter: int = 50

    def __post_init__(self) -> None:
        if isinstance(self.rate_hz, bool) or not (isinstance(self.rate_hz, (int, float))
                                                  and 0.0 <= float(self.rate_hz) <= 500.0):
            raise ValueError(f"rate_hz: expected a rate in [0, 500] Hz (0: as fast as replans get ready), "
                             f"got {self.rate_hz!r}")
        if not (isinstance(self.latency_s, (int, float)) and 0.0 <= float(self.latency_s) < math.inf):
            raise ValueError(f"latency_s: expected a finite number >= 0, got {self.latency_s!r}")
        if self.clock not in CHARGE_CLOCKS:
            raise ValueError(f"clock: expected one of {', '.join(CHARGE_CLOCKS)}, got {self.clock!r}")
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) or self.max_iter < 1:
            raise ValueError(f"max_iter: expected a whole number >= 1, got {self.max_iter!r}")

    @property
    def as_fast_as_ready(self) -> bool:
        """Whether each replan starts as soon as the one before is ready (``rate_hz`` 0)."""
        return float(self.rate_hz) == 0.0

    def period_ticks(self, ctrl_dt_s: float) -> int:
        """Control ticks between the ticks a replan may start at (1 when as fast as ready)."""
        return 1 if self.as_fast_as_ready else max(1, int(round(1.0 / (float(self.rate_hz) * ctrl_dt_s))))


@dataclass(frozen=True, eq=False)
class ReplanRecord:
    """One replan, on the takeoff's clock (0 at its first tick).

    Attributes:
        t_s: the tick whose measured state it planned from, s.
        status: "accepted" (ready in time: used from ``ready_s`` on), "dropped" (ready only after the next
            replan was due or after the plan's liftoff time), "failed" (no usable plan: ``message``).
        cpu_ms, wall_ms: its CPU and wall time (reference, NLP, flight prediction, Riccati, VBOC set-up), ms.
        nlp_ms: the NLP solver's own wall time, ms; iterations: its iterations.
        charged_s: the time charged (``clock``'s plus ``latency_s``), s; ready_s = t_s + charged_s.
        intervals: the NLP's intervals (what was left of the takeoff).
        landing_m: (3,) the new plan's predicted touchdown COM, world, m (None when the NLP gave no plan;
            a dropped replan's is what it would have planned, never used).
        com_path_m: (intervals + 1, 3) its COM at the knots, world, m (None likewise).
        used_from_s: the tick it took over at (None: never, e.g. dropped, or the robot lifted off first).
    """

    t_s: float
    status: str
    cpu_ms: float
    wall_ms: float
    nlp_ms: float
    iterations: int
    charged_s: float
    ready_s: float
    intervals: int
    landing_m: np.ndarray | None
    com_path_m: np.ndarray | None
    message: str = ""
    used_from_s: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """The rollout file's JSON form (:func:`jumpcli.run.rollout.save_rollout`)."""
        return {"t_s": self.t_s, "status": self.status, "cpu_ms": self.cpu_ms, "wall_ms": self.wall_ms,
                "nlp_ms": self.nlp_ms, "iterations": self.iterations, "charged_s": self.charged_s,
                "ready_s": self.ready_s, "intervals": self.intervals,
                "landing_m": None if self.landing_m is None else [float(v) for v in self.landing_m],
                "com_path_m": None if self.com_path_m is None else np.asarray(self.com_path_m, dtype=float).tolist(),
                "message": self.message, "used_from_s": self.used_from_s}


def _first_intervals(grid_s: np.ndarray, ticks: range, ctrl_dt_s: float) -> list[int]:
    """Per replan tick, the grid's interval ``j`` holding its time (:func:`_replan_ticks`)."""
    out = []
    for k in ticks:
        j = int(np.searchsorted(grid_s, k * ctrl_dt_s + _MIN_FIRST_INTERVAL_S, side="right")) - 1
        out.append(min(max(j, 0), len(grid_s) - 2))
    return out


def _replan_ticks(grid_s: np.ndarray, n_ticks: int, period_ticks: int, ctrl_dt_s: float) -> list[tuple[int, int]]:
    """(tick, first interval) of every replan of a takeoff of ``n_ticks`` on the knot grid ``grid_s``: one
    period apart, before liftoff, while at least MIN_REPLAN_INTERVALS of the grid are left."""
    ticks = range(period_ticks, n_ticks, period_ticks)
    last_j = len(grid_s) - 1 - MIN_REPLAN_INTERVALS
    return [(k, j) for k, j in zip(ticks, _first_intervals(grid_s, ticks, ctrl_dt_s)) if j <= last_j]


def prepare_replanning(plan: Plan, settings: ReplanSettings = ReplanSettings()) -> None:
    """Build (and cache) the NLP of every remaining horizon the replans of ``plan`` will solve: what a robot
    does before it sets off, so that no replan pays for it (a running jump calls it on its nominal plan)."""
    tr = plan.tracking
    dt = tr.ctrl_dt_s
    period = settings.period_ticks(dt)
    ref = plan.reference
    robot = robot_params(plan.spec.robot)
    for j in sorted({j for _, j in _replan_ticks(np.asarray(ref.t_knots_s, dtype=float), len(tr.t_s) - 1, period, dt)}):
        remaining_problem(plan.spec, ref.contacts[j:], ref.euler_seq, robot, max_iter=settings.max_iter)


def replan_summary(replans: list[dict[str, Any]] | None) -> dict[str, Any] | None:
    """Counts and times of a rollout's replans (their :meth:`ReplanRecord.as_dict` forms), None without any record.

    ``count``, ``accepted``, ``dropped``, ``failed``, ``used`` (accepted and taken over before liftoff);
    ``solve_ms_median``, ``solve_ms_p99``: the time charged per replan, ms, over every replan (the clock's
    and the latency); ``cpu_ms_median``, ``cpu_ms_p99``: their CPU time; ``rate_hz``: replans per second
    from the first to the last (the rate asked for when every due replan ran; None with fewer than two),
    ``accepted_rate_hz`` the accepted ones' share of it.
    """
    if replans is None:
        return None
    n = len(replans)
    count = {s: sum(r["status"] == s for r in replans) for s in REPLAN_STATUSES}
    charged = np.array([1e3 * float(r["charged_s"]) for r in replans])
    cpu = np.array([float(r["cpu_ms"]) for r in replans])

    def stat(a: np.ndarray, q: float) -> float | None:
        return float(np.percentile(a, q)) if a.size else None

    out: dict[str, Any] = {"count": n, **count, "used": sum(r.get("used_from_s") is not None for r in replans),
                           "solve_ms_median": stat(charged, 50), "solve_ms_p99": stat(charged, 99),
                           "cpu_ms_median": stat(cpu, 50), "cpu_ms_p99": stat(cpu, 99)}
    span = float(replans[-1]["t_s"]) - float(replans[0]["t_s"]) if n >= 2 else 0.0
    out["rate_hz"] = (n - 1) / span if span > 0.0 else None
    out["accepted_rate_hz"] = out["rate_hz"] * count["accepted"] / n if span > 0.0 else None
    return out


@dataclass(frozen=True, eq=False)
class _Active:
    """The plan in use: its VBOC, its start on the takeoff clock and the rotation turned before it, rad."""

    plan: Plan
    controller: VBOCController
    t0_s: float
    angle0_rad: float
    t_knots_s: np.ndarray            # (N,) its knots on the takeoff clock


class ReplanningVBOC:
    """VBOC that re-solves its plan through the takeoff (``vboc-replan``; see the module docstring).

    Args:
        plan: the plan made before the jump; its time grid, contact schedule and liftoff time stay.
        settings: rate, latency, clock (:class:`ReplanSettings`).

    After a rollout, :attr:`replans` holds its :class:`ReplanRecord` list and :attr:`active_plan` the plan
    in use at the end (the last accepted one that took over; the flight reads its predicted touchdown).
    """

    name: str = "vboc-replan"

    def __init__(self, plan: Plan, settings: ReplanSettings = ReplanSettings()) -> None:
        self.plan = plan
        self.tracking = tr = plan.tracking
        self.settings = settings
        self.spec = spec = plan.spec
        self.robot = robot_params(spec.robot)
        self._base = VBOCController(plan)
        dt = tr.ctrl_dt_s
        self._ctrl_dt_s = dt
        self.period_ticks = settings.period_ticks(dt)
        self.period_s = self.period_ticks * dt
        self.T_s = float(tr.t_s[-1])
        n_ticks = len(tr.t_s) - 1
        # Every tick a replan is due at: one period apart, each with MIN_REPLAN_INTERVALS of the grid left.
        self._grid_s = np.asarray(plan.reference.t_knots_s, dtype=float)
        self._first_interval = dict(_replan_ticks(self._grid_s, n_ticks, self.period_ticks, dt))
        self.replan_ticks = tuple(self._first_interval)
        self._due = frozenset(self.replan_ticks)
        self._R_of = rotation_function(plan.reference.euler_seq)
        prepare_replanning(plan, settings)
        self.reset()

    # ------------------------------------------------------------------ the controller interface

    def reset(self) -> None:
        """Back to the plan made before the jump, no replan pending, no records."""
        self._base.take_qp()
        self._active = _Active(plan=self.plan, controller=self._base, t0_s=0.0, angle0_rad=0.0,
                               t_knots_s=self._grid_s)
        self._pending: tuple[int, _Active, float] | None = None     # (record index, plan, ready time)
        self._busy_until_s = 0.0      # as fast as ready: when the last replan was done and charged
        self.replans: list[ReplanRecord] = []

    @property
    def active_plan(self) -> Plan:
        """The plan in use: the last accepted replan that took over, else the plan made before the jump."""
        return self._active.plan

    def command(self, t_s: float, state: TrackingState) -> ForceCommand:
        """Switch to a replan that is ready, start the replan due at this tick, then VBOC on the plan in use."""
        eps = 1e-9
        if self._pending is not None and t_s >= self._pending[2] - eps:
            index, active, _ = self._pending
            self._pending = None
            self._active = active
            active.controller.take_qp()
            rec = self.replans[index]
            self.replans[index] = dataclasses.replace(rec, used_from_s=float(t_s))
        k = int(math.floor(t_s / self._ctrl_dt_s + 0.5))
        due = k in self._due and abs(t_s - k * self._ctrl_dt_s) < eps
        if due and self.settings.as_fast_as_ready:
            due = self._pending is None and t_s >= self._busy_until_s - eps
        if due:
            self._replan(k, state)
        a = self._active
        return a.controller.command(t_s - a.t0_s, state)

    # ------------------------------------------------------------------ replanning

    def _horizon(self, tick: int) -> tuple[int, np.ndarray]:
        """The grid's interval ``j`` holding tick ``tick`` (a replan tick) and the knots' times left from it on
        (takeoff clock)."""
        j = self._first_interval[tick]
        return j, np.concatenate([[tick * self._ctrl_dt_s], self._grid_s[j + 1:]])

    def _replan(self, tick: int, state: TrackingState) -> None:
        settings = self.settings
        w0, c0 = time.perf_counter(), time.process_time()
        j, t_knots = self._horizon(tick)
        t_s = float(t_knots[0])
        new: _Active | None = None
        nlp_ms, iterations, message = 0.0, 0, ""
        try:
            ref, warm = self._remaining_reference(j, t_knots, state)
            dts = np.diff(t_knots)
            sol = solve_remaining(self.spec, ref, self.robot, dts, warm, max_iter=settings.max_iter)
            nlp_ms, iterations = float(sol.solve_time_ms), int(sol.iterations)
            if not sol.success or not is_finite_solution(sol):
                message = f"{sol.solver}: {sol.status} after {sol.iterations} iterations"
            else:
                new = self._make_active(ref, sol, t_knots)
        except (InfeasibleError, SolverError, ValueError, np.linalg.LinAlgError) as exc:
            message = str(exc)
        wall_ms = (time.perf_counter() - w0) * 1e3
        cpu_ms = (time.process_time() - c0) * 1e3
        charged = {"cpu": cpu_ms, "wall": wall_ms, "none": 0.0}[settings.clock] / 1e3 + settings.latency_s
        ready = t_s + charged
        # One replan at a time: one not done when the next is due is abandoned then (whatever its outcome
        # would have been), and the next starts from the state of its own tick. As fast as ready, the next
        # starts only once this one is done.
        self._busy_until_s = ready
        if not self.settings.as_fast_as_ready and ready > t_s + self.period_s + 1e-9:
            status, message = "dropped", f"ready at {ready:.4f} s, after the next replan is due" + (
                f" ({message})" if message else "")
        elif new is None:
            status = "failed"
        elif ready > self.T_s + 1e-9:
            status, message = "dropped", f"ready at {ready:.4f} s, after the plan's liftoff"
        else:
            status = "accepted"
        pred = None if new is None else new.plan.prediction
        self.replans.append(ReplanRecord(
            t_s=t_s, status=status, cpu_ms=cpu_ms, wall_ms=wall_ms, nlp_ms=nlp_ms, iterations=iterations,
            charged_s=charged, ready_s=ready, intervals=len(t_knots) - 1,
            landing_m=None if pred is None else np.asarray(pred.touchdown_com_pos_m, dtype=float).copy(),
            com_path_m=None if new is None else np.asarray(new.plan.X[:, 0:3], dtype=float).copy(),
            message=message))
        if status == "accepted":
            # A pending replan not yet ready is overtaken (it cannot be: it was ready within its period).
            self._pending = (len(self.replans) - 1, new, ready)

    def _remaining_reference(self, j: int, t_knots: np.ndarray,
                             state: TrackingState) -> tuple[Reference, TrajOptSolution]:
        """The reference over what is left from the grid's interval ``j`` on (knots ``t_knots``, takeoff
        clock) from the ``state`` seen, and the warm start: the plan in use at those knots."""
        ref0 = self.plan.reference
        seq = ref0.euler_seq
        t_r = float(t_knots[0])
        grid = self._grid_s
        # The original reference at the knots: its own rows after the first, interpolated at t_r.
        w = (t_r - grid[j]) / (grid[j + 1] - grid[j])
        x_ref = np.vstack([(1.0 - w) * ref0.x_ref[j] + w * ref0.x_ref[j + 1], ref0.x_ref[j + 1:]])
        R_ref = np.concatenate([so3.interpolate(ref0.R_ref[j], ref0.R_ref[j + 1], w)[None], ref0.R_ref[j + 1:]])
        warm = self._warm(t_knots, j)
        # The measured attitude in the planner's coordinates, on the branch nearest the plan's there.
        theta = np.asarray(euler_from_rotation(state.R_world_body, seq), dtype=float)
        theta = warm.X[0, 3:6] + (theta - warm.X[0, 3:6] + math.pi) % (2.0 * math.pi) - math.pi
        x0 = np.concatenate([state.com_pos_world_m, theta, state.com_vel_world_mps, state.omega_body_radps])
        contacts = np.ascontiguousarray(ref0.contacts[j:])
        feet0 = ref0.feet0_world_m.copy()
        terrain = self.spec.terrain
        for i in np.flatnonzero(contacts[0]):
            x, y = (float(v) for v in state.foot_pos_world_m[i, 0:2])
            z = terrain.height_m(x, y)
            if not math.isfinite(z):
                raise InfeasibleError(f"replan at t = {t_r:.3f} s: foot {i} is seen over a gap")
            feet0[i] = (x, y, z)
        # The rotation turned so far: the plan's, plus how far the robot is off it about the axis.
        R_plan = np.asarray(self._R_of(warm.X[0, 3:6]), dtype=float)
        turned = self._angle_at(t_r) + float(ref0.axis_body @ so3.log(R_plan.T @ state.R_world_body))
        ref = Reference(
            t_knots_s=t_knots.copy(), x_ref=x_ref, R_ref=R_ref, f_ref_world_n=ref0.f_ref_world_n[j:].copy(),
            feet_ref_world_m=ref0.feet_ref_world_m[j:].copy(), contacts=contacts, euler_seq=seq, x0=x0,
            feet0_world_m=feet0, target_com_world_m=ref0.target_com_world_m.copy(), flight_time_s=ref0.flight_time_s,
            accel_xy_mps2=ref0.accel_xy_mps2, alpha_radps2=ref0.alpha_radps2, axis_body=ref0.axis_body,
            angle_total_rad=ref0.angle_total_rad - turned)
        return ref, warm

    def _warm(self, t_knots: np.ndarray, j: int) -> TrajOptSolution:
        """The plan in use at the knots ``t_knots`` (takeoff clock): states interpolated between its knots,
        each interval's forces and feet those of its interval holding the new one's middle; the feet of
        stances still to come where the plan in use put them."""
        a = self._active
        tk = a.t_knots_s
        X = a.plan.X
        n = len(tk) - 1
        idx = np.clip(np.searchsorted(tk, t_knots, side="right") - 1, 0, n - 1)
        s = np.clip((t_knots - tk[idx]) / (tk[idx + 1] - tk[idx]), 0.0, 1.0)[:, None]
        X_new = (1.0 - s) * X[idx] + s * X[idx + 1]
        mid = 0.5 * (t_knots[:-1] + t_knots[1:])
        iv = np.clip(np.searchsorted(tk, mid, side="right") - 1, 0, n - 1)
        forces = np.where(self.plan.reference.contacts[j:, :, None], a.plan.forces_n[iv], 0.0)
        return TrajOptSolution(X=X_new, forces_world_n=forces, feet_world_m=a.plan.feet_m[iv].copy(), status="",
                               success=True, iterations=0, solve_time_ms=0.0, build_time_ms=0.0, objective=0.0,
                               solver="")

    def _angle_at(self, t_s: float) -> float:
        """The rotation about the motion's axis the plan in use has turned by ``t_s`` (takeoff clock), rad:
        its start's plus its forward-Euler steps (as the NLP accumulates it)."""
        a = self._active
        tk = a.t_knots_s
        rate = a.plan.X[:-1, 9:12] @ self.plan.reference.axis_body
        spans = np.clip(t_s - tk[:-1], 0.0, np.diff(tk))
        return a.angle0_rad + float(rate @ spans)

    def _make_active(self, ref: Reference, sol: TrajOptSolution, t_knots: np.ndarray) -> _Active:
        """The replanned plan (its prediction on the takeoff clock), resampled with its Riccati matrices, and its VBOC."""
        spec, robot = self.spec, self.robot
        dts = np.diff(t_knots)
        R_knots = rotation_matrices(ref.euler_seq, sol.X[:, 3:6])     # one mapped call (per knot: 0.4 ms a replan)
        # The flight's rotation in 10 ms RK4 steps (the plan's 2 ms agree to far below a degree; a replan is timed).
        prediction = predict_flight(spec, ref, sol, R_knots, robot, step_s=_FLIGHT_STEP_S, dt_s=dts,
                                    liftoff_time_s=float(t_knots[-1]))
        tracking = resample_and_riccati(spec, ref, sol, R_knots, robot, riccati=self.tracking.riccati,
                                        t_knots_s=t_knots - t_knots[0])
        stats = SolverStats(solver=sol.solver, status=sol.status, success=sol.success, iterations=sol.iterations,
                            solve_time_ms=sol.solve_time_ms, build_time_ms=sol.build_time_ms, objective=sol.objective)
        plan = Plan(spec=spec, reference=ref, t_knots_s=t_knots.copy(), X=sol.X, forces_n=sol.forces_world_n,
                    feet_m=sol.feet_world_m, stats=stats, prediction=prediction, tracking=tracking,
                    choices=self.plan.choices)
        base = self._base
        # On the base's OSQP workspace (the QP's structure is the same; taken over with take_qp when used).
        controller = VBOCController(plan, settings=base.settings, normal_band_n=base.normal_band_n,
                                    f_z_min_n=base.f_z_min_n, use_measured_contact=base.use_measured_contact,
                                    share_qp_with=base)
        # Its start has turned what the reference's remaining rotation leaves of the whole.
        return _Active(plan=plan, controller=controller, t0_s=float(t_knots[0]),
                       angle0_rad=float(self.plan.reference.angle_total_rad - ref.angle_total_rad),
                       t_knots_s=t_knots.copy())
