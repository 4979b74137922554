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
  landing term to the same target with the rotation still to turn, weighed :data:`REPLAN_LANDING_WEIGHT_SCALE`
  times harder where the takeoff ends on all four feet): the first replan moves the liftoff towards the
  target, those after it change the plan only where the robot is off it;
- **warm-started** from the plan being tracked, the footholds of stances still to come held where it
  put them (a swinging leg is on its way there);
- **for** the robot it sees: the mass :class:`MassScaleEstimator` reads from the COM's velocity against the
  forces commanded (the NLP's mass-scale parameter, and the new plan's linearisation), and the ground's
  friction :class:`FrictionEstimator` reads once a foot slips (the NLP's and the new VBOC's ``mu``);

then resamples it at 500 Hz and recomputes the linearisation and Riccati matrices for what remains
(:func:`jumpcli.plan.planner.resample_and_riccati`; the recursion tick by tick over the first
:data:`FINE_RICCATI_S`, in coarser steps beyond, where the next replan takes over) and a VBOC on them. All of that (reference, NLP,
prediction, Riccati, VBOC set-up) is timed with ``time.process_time`` (``clock`` "cpu"; or wall time, or
nothing) and charged: the new plan is used from the first tick at least ``charged + latency_s`` after the
replan started (its tick, or, as fast as ready, the moment the replan before it was done: the state it
plans from is then the last tick's by that moment; it is warm-started from that replan's plan, in use or
not yet). The planner works on one replan at a time: at a fixed rate, one that would be ready only
after the next one is due is abandoned then, **dropped** (whatever its outcome); one ready only after the
plan's liftoff time is dropped at any rate; one whose NLP fails (or whose liftoff never comes down to the target's height) in time
**failed**; either way the plan in use stays. Every replan is recorded (:class:`ReplanRecord`).

This module imports no simulator: the controller sees only :class:`jumpcli.control.takeoff.TrackingState`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from jumpcli.constants import CHARGE_CLOCKS, GRAVITY_WORLD_MPS2, N_FEET
from jumpcli.control.takeoff import ForceCommand, TrackingState, VBOCController
from jumpcli.errors import InfeasibleError, SolverError
from jumpcli.plan import so3
from jumpcli.plan.euler import euler_from_rotation
from jumpcli.plan.motion import MotionSpec
from jumpcli.plan.planner import Plan, SolverStats, predict_flight, resample_and_riccati
from jumpcli.plan.reference import Reference
from jumpcli.plan.srb import rotation_function, rotation_matrices
from jumpcli.plan.trajopt import (TrajOptSolution, abduction_bound_binds, is_finite_solution, remaining_problem,
                                  solve_remaining)
from jumpcli.robots.params import RobotParams
from jumpcli.sim.measure import robot_params

__all__ = [
    "FrictionEstimator",
    "MassEstimate",
    "MassScaleEstimator",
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
# A replan's NLP weighs the landing miss this many times the motion's ``landing_pos`` (its other terms as the
# motion's). At the motion's weight the landing term is soft against the liftoff terms: the bundled plans
# predict touchdowns up to 1.9 cm off the target (platform_jump 1.05 cm, gap_jump 1.86 cm, trot_gap 5.2 cm),
# every replan inherited that miss from the measured state, and VBOC on the one plan, steering the landing
# the plan predicts, lands as close (replanning: 1.23 % mean on the unperturbed travelling jumps, VBOC
# 0.95 %). The miss shrinks about in proportion to the weight (gap_jump's first replan, on the plan: 1.86, 1.05,
# 0.56, 0.29, 0.15 cm at 1, 2, 4, 8, 16 times); 16 is the smallest power of two that puts every bundled static
# jump's first replan within 2 mm of the target, below what tracking adds (VBOC lands 1.2-9 mm from its
# plan's predicted touchdown on them, about 3 mm the median). Only where the takeoff
# ends on all four feet, as VBOC's landing weight (jumpcli.plan.planner.resample_and_riccati): one ending on
# two (a trot's) has its forces at the legs' limits, and trot_gap's replans weighed so landed further off
# (2.1 % where the motion's weight lands 0.6-1.2 %).
REPLAN_LANDING_WEIGHT_SCALE: float = 16.0
# RK4 step of a replan's predicted flight rotation, s. Nothing in a rollout reads a replan's rotation (the flight
# and landing read its liftoff, touchdown position and flight time, closed form; a replan records its landing
# position): it is the plan's record. 20 ms steps put the bundled plans' flights within 0.07 deg of 0.5 ms steps
# (barrel_roll's attitude at touchdown; the flips', about their principal axis, to 1e-4 deg), 10 ms within 0.02, at
# half the cost (0.1 ms of a backflip replan).
_FLIGHT_STEP_S: float = 0.02
# A replan's Riccati recursion runs tick by tick over this much of its horizon, coarser beyond
# (jumpcli.plan.planner.resample_and_riccati ``fine_s``): the next replan, started when this one is ready, takes
# over once it is ready in turn, two replans' charged time after this one's tick (about 20 ms at the median,
# 10 ms), and 40 ms covers replans up to 20 ms each (at a fixed rate: two periods, if longer). Tick by tick
# throughout where no replan is due that late (the last ones: their plans are tracked to the liftoff).
FINE_RICCATI_S: float = 0.04
# The mass estimate is trusted (a replan plans for it) once its standard error is below this fraction of it.
# The fit's residual holds whatever the model leaves out, so the standard error also says how well a mass
# alone explains the motion: on the bundled jumps with the mass changed it falls to 0.3-1 % within 30-60
# ticks; a push on the trunk (40 N for 50 ms: a force, not a mass) read as a robot 12 % lighter at 2.0-2.2 %
# (trot_gap, trusted at 2.5 %: 8.4 % off where the model's lands 1.9 % off), 5 cm/s of velocity noise a tick
# stays above 1 % for most of a takeoff.
MASS_TRUST_REL_STD: float = 0.01
# A foot's impact is seen as a contact a few ticks after it starts to push, and rings for a few after:
# the ticks this close to a change of the feet seen down are not used for the mass (a trot's
# touchdown pushed 2.3 times the commanded force over the 10 ms before it was seen).
CONTACT_GUARD_S: float = 0.03
# ... and at least this many ticks in (the least squares has 4 unknowns, 3 rows a tick).
MASS_MIN_TICKS: int = 10
# Without a change of mass the estimate comes out below the model's: 2-5 % on the bundled static and
# running jumps (the legs deliver a little more than the forces commanded while they accelerate), 5.2 % on
# spin180 on friction 0.5 (its feet slip). A scale within this band of 1 is not told apart from the model's,
# whose plan is used: it holds all of those with a margin, and a change of mass of 15 % (estimated at
# 0.82-0.87 and 1.10-1.18) lies outside it. (Planning for 0.97 put trot_gap's landing 3.0 % off where the
# model's lands 1.6 % off; spin180 on friction 0.5, its estimate crossing 0.95 and back, failed.)
MASS_MODEL_BAND: float = 0.08
# An estimate outside these multiples of the model's mass is not a mass error (a foot slipping, no foot
# down): never trusted.
MASS_SCALE_RANGE: tuple[float, float] = (0.5, 2.0)


def _positive(name: str, value: float) -> float:
    """``value`` as a float, if a finite number > 0 (else ValueError naming ``name``)."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class MassEstimate:
    """What :class:`MassScaleEstimator` makes of the takeoff so far.

    Attributes:
        scale: the robot's mass as a multiple of the model's (1 before any estimate).
        rel_std: its standard error as a fraction of it (inf before any estimate).
        ticks: the states it has seen.
        trusted: whether a replan plans for it (:data:`MASS_TRUST_REL_STD`, :data:`MASS_MIN_TICKS`,
            :data:`MASS_SCALE_RANGE`) rather than for the model (a scale within :data:`MASS_MODEL_BAND` of 1).
    """

    scale: float = 1.0
    rel_std: float = math.inf
    ticks: int = 0
    trusted: bool = False

    @property
    def used_scale(self) -> float:
        """The scale a replan plans for: the estimate once trusted, else the model's (1)."""
        return self.scale if self.trusted else 1.0


class MassScaleEstimator:
    """The robot's effective mass from what the controller sees through the takeoff: the COM velocity it
    measures against the impulse of the ground forces it commanded (least squares over every tick so far).

    The whole robot's COM moves only by the ground forces and gravity, ``m dv/dt = f + m g``; integrated
    over a run of ticks, ``v(t) = c + (1/m) J(t) + g (t - t_0)`` with ``J(t)`` the commanded forces' impulse
    since the run's first tick ``t_0`` (each tick's sum held until the next) and ``c`` the velocity there.
    Per tick that is 3 rows (x, y, z) in the unknowns ``alpha = 1/m``, shared, and each run's ``c`` (3,);
    the normal equations are accumulated (O(1) a tick, ``c`` eliminated run by run) and solved when asked.
    Integrating rather than differencing the velocity keeps its noise from being divided by the tick
    (5 cm/s of noise differenced over 2 ms is 25 m/s^2).

    A run holds while the feet seen down are the feet given a force, at both ends of every tick: a foot
    that comes down early, or is still down when the plan lifts it, pushes with a force nobody commanded
    (a trot's touchdown gave 2.3 times the commanded vertical force over 10 ms), and would be read as a
    much lighter robot. Such a tick ends the run; the next one starts a new run (a new ``c``). The ticks
    within :data:`CONTACT_GUARD_S` of either end of a run are left out (the open run's last ones too:
    its end may not have been seen yet).

    Gravity is known, so ``alpha`` is identified from the runs alone. A constant external force too is
    not: over a takeoff the commanded forces are close to a ramp in time, so its impulse and ``J`` are
    nearly collinear (fitted on the bundled motions, a force and the mass traded 28 N against 20 % of the
    mass without any perturbation); it is not estimated.

    What the ground delivers differs from what was commanded (the legs' own inertia, torque saturation),
    so the estimate is the mass that maps the commanded forces to the motion seen: the robot the replan
    will command. Needs no simulator: only :class:`jumpcli.control.takeoff.TrackingState`'s velocity and
    contacts, and the forces commanded.

    Args:
        mass_kg: the model's mass, kg (the scale is relative to it).
        ctrl_dt_s: the control period, s (the ticks :data:`CONTACT_GUARD_S` spans).
    """

    def __init__(self, mass_kg: float, ctrl_dt_s: float) -> None:
        self.mass_kg = _positive("mass_kg", mass_kg)
        self._guard_ticks = int(math.ceil(CONTACT_GUARD_S / _positive("ctrl_dt_s", ctrl_dt_s) - 1e-9))
        self.reset()

    def reset(self) -> None:
        """Forget every tick (a new takeoff)."""
        self._last: tuple[float, np.ndarray] | None = None    # the last state's time and feet seen down
        self._force = np.zeros(3)          # the total force commanded since the last state, N
        self._stance = np.zeros(N_FEET, dtype=bool)     # the feet it was commanded to
        # The closed runs' centred sums (their intercepts eliminated), ticks and runs used; the open run's ticks.
        self._S = np.zeros(3)              # JJ, Jy, yy
        self._n_used = 0
        self._runs_used = 0
        self._n = 0
        self._new_run(0.0)

    def _new_run(self, t_s: float) -> None:
        self._run_t0_s = t_s
        self._impulse = np.zeros(3)        # J since the run's first tick, N s
        self._run: list[tuple[np.ndarray, np.ndarray]] = []     # (J, y) per tick

    def _run_sums(self) -> tuple[np.ndarray, int]:
        """The open run's centred sums (JJ, Jy, yy) over its ticks but the guard's at either end, and how many."""
        g = self._guard_ticks
        rows = self._run[g:len(self._run) - g]
        if len(rows) < 2:
            return np.zeros(3), 0
        J = np.array([r[0] for r in rows])
        y = np.array([r[1] for r in rows])
        J = J - J.mean(axis=0)
        y = y - y.mean(axis=0)
        return np.array([float(np.sum(J * J)), float(np.sum(J * y)), float(np.sum(y * y))]), len(rows)

    def observe(self, t_s: float, com_vel_world_mps: np.ndarray, foot_contact: np.ndarray) -> None:
        """A state seen at ``t_s`` (s, on a clock that only goes forward): its COM velocity (3,), world, m/s,
        and the feet seen down (4,) bool."""
        t_s = float(t_s)
        contact = np.asarray(foot_contact, dtype=bool).copy()
        if self._last is not None:
            t_last, contact_last = self._last
            if np.array_equal(contact, contact_last) and np.array_equal(contact_last, self._stance):
                self._impulse = self._impulse + self._force * (t_s - t_last)
            else:
                sums, m = self._run_sums()
                if m:
                    self._S += sums
                    self._n_used += m
                    self._runs_used += 1
                self._new_run(t_s)
        self._last = (t_s, contact)
        y = np.asarray(com_vel_world_mps, dtype=float) - GRAVITY_WORLD_MPS2 * (t_s - self._run_t0_s)
        self._run.append((self._impulse.copy(), y))
        self._n += 1

    def commanded(self, forces_world_n: np.ndarray) -> None:
        """The ground forces (4, 3) on the robot, world, N, commanded from the last state seen on."""
        f = np.asarray(forces_world_n, dtype=float)
        self._force = f.sum(axis=0)
        self._stance = np.any(f != 0.0, axis=1)

    def estimate(self) -> MassEstimate:
        """The least-squares estimate of the ticks so far (see the class docstring)."""
        sums, m = self._run_sums()
        s_JJ, s_Jy, s_yy = self._S + sums
        n_used, runs = self._n_used + m, self._runs_used + (1 if m else 0)
        dof = 3 * (n_used - runs) - 1
        if not (s_JJ > 0.0 and dof > 0):
            return MassEstimate(ticks=n_used)
        alpha = s_Jy / s_JJ
        if not alpha > 0.0:
            return MassEstimate(ticks=n_used)
        rss = max(s_yy - alpha * s_Jy, 0.0)
        rel_std = math.sqrt(rss / dof / s_JJ) / alpha
        scale = 1.0 / (alpha * self.mass_kg)
        lo, hi = MASS_SCALE_RANGE
        trusted = (n_used >= MASS_MIN_TICKS and rel_std <= MASS_TRUST_REL_STD and lo <= scale <= hi
                   and abs(scale - 1.0) > MASS_MODEL_BAND)
        return MassEstimate(scale=float(scale), rel_std=float(rel_std), ticks=n_used, trusted=bool(trusted))


# A foot that pushed for at least this long and is then seen off the ground while its plan still has it down
# may have slipped; the ground's force on it is read over this long before (5 ticks at 500 Hz).
SLIP_WINDOW_S: float = 0.01
# ... it slipped (rather than lifted: a push tipping the trunk, a leg out of reach) if the ground still bore
# at least this share of the normal force it was given there, and gave less of the horizontal force.
SLIP_LOADED_SHARE: float = 0.5
# A friction read below this is not the ground's.
MU_MIN: float = 0.2


class FrictionEstimator:
    """The ground's friction coefficient, once a foot is seen to slip: what the controller sees of a foot given
    a force and seen down that loses the ground while its plan still has it down (mid-stance, after pushing
    for :data:`SLIP_WINDOW_S`).

    Over the window before it, the whole robot's COM acceleration (its velocity's change, seen) times its mass
    is the ground's total force; less the forces commanded to the other feet (taken as delivered), it is the
    force the ground gave the feet that lost it. They slipped if the ground still bore at least
    :data:`SLIP_LOADED_SHARE` of their commanded normal force and gave less horizontal force than commanded
    (a foot that lifts, as a sideways push tips the trunk, carries no load as it goes); their force's ratio
    ``|f_xy| / f_z`` is then the ground's friction (a foot sliding is at the cone's edge). The estimate is the
    largest such ratio read (a slip shows the model's friction was too high; each read, how high the ground's
    at least is), at most the model's, at least :data:`MU_MIN`.

    The velocity is differenced over the window, so a read needs it good to about a centimetre per second
    (5 cm/s of noise a tick, the robustness sweep's, would be some 7 m/s^2 on the window's acceleration), and
    the mass right (the controller gives the one it plans for). Needs no simulator: only
    :class:`jumpcli.control.takeoff.TrackingState`'s velocity and contacts, the forces commanded and the plan's
    stance.

    Args:
        mu_model: the friction the plan was made for.
        ctrl_dt_s: the control period, s.
    """

    def __init__(self, mu_model: float, ctrl_dt_s: float) -> None:
        self.mu_model = _positive("mu_model", mu_model)
        self._window = max(1, int(math.ceil(SLIP_WINDOW_S / _positive("ctrl_dt_s", ctrl_dt_s) - 1e-9)))
        self.reset()

    def reset(self) -> None:
        """Back to the model's friction (a new takeoff)."""
        self.mu = self.mu_model
        self.slips = 0
        self._read = 0.0          # the largest friction read at a slip
        self._seen: deque[tuple[float, np.ndarray]] = deque(maxlen=self._window + 1)   # (t, COM velocity)
        self._forces: deque[np.ndarray] = deque(maxlen=self._window)   # (4, 3) commanded after each state
        self._contact: np.ndarray | None = None
        self._pushed_ticks = np.zeros(N_FEET, dtype=int)

    def observe(self, t_s: float, com_vel_world_mps: np.ndarray, foot_contact: np.ndarray,
                planned_down: np.ndarray, mass_kg: float) -> None:
        """A state seen at ``t_s``, s: its COM velocity (3,), world, m/s, the feet seen down (4,), the feet its
        plan has down there (4,), and the robot's mass, kg (the one planned for)."""
        self._seen.append((float(t_s), np.asarray(com_vel_world_mps, dtype=float).copy()))
        contact = np.asarray(foot_contact, dtype=bool).copy()
        if self._contact is not None:
            lost = (self._contact & ~contact & np.asarray(planned_down, dtype=bool)
                    & (self._pushed_ticks >= self._window))
            if lost.any() and len(self._seen) == self._seen.maxlen:
                self._read_slip(lost, float(mass_kg))
        self._contact = contact

    def _read_slip(self, lost: np.ndarray, mass_kg: float) -> None:
        (t0, v0), (t1, v1) = self._seen[0], self._seen[-1]
        ground = mass_kg * ((v1 - v0) / (t1 - t0) - GRAVITY_WORLD_MPS2)
        commanded = np.mean(np.array(self._forces), axis=0)          # (4, 3) over the window
        f = ground - commanded[~lost].sum(axis=0)                      # what the ground gave the lost feet
        asked = commanded[lost].sum(axis=0)
        if (f[2] >= SLIP_LOADED_SHARE * asked[2] > 0.0
                and math.hypot(f[0], f[1]) < math.hypot(asked[0], asked[1])):
            self.slips += 1
            self._read = max(self._read, math.hypot(f[0], f[1]) / f[2])
            self.mu = min(self.mu_model, max(MU_MIN, self._read))

    def commanded(self, forces_world_n: np.ndarray) -> None:
        """The ground forces (4, 3) on the robot, world, N, commanded from the last state seen on."""
        f = np.asarray(forces_world_n, dtype=float).copy()
        self._forces.append(f)
        pushing = np.any(f != 0.0, axis=1) & (self._contact if self._contact is not None else True)
        self._pushed_ticks = np.where(pushing, self._pushed_ticks + 1, 0)


@dataclass(frozen=True)
class ReplanSettings:
    """How :class:`ReplanningVBOC` replans.

    Attributes:
        rate_hz: replans per second of takeoff (the first one period after its start); 100 Hz is every
            5th tick at 500 Hz. At most the control rate. 0 (the default): as fast as they come, each
            replan starting the moment the one before it is ready (done and charged), from the state of the
            last tick by then, as a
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
        charged_s: the time charged (``clock``'s plus ``latency_s``), s; ready_s = started_s + charged_s.
        started_s: when the planner started it, s: ``t_s``, or (as fast as ready) the moment the replan
            before was done, if that came after ``t_s``'s tick (None in records made before it was: ``t_s``).
        intervals: the NLP's intervals (what was left of the takeoff).
        landing_m: (3,) the new plan's predicted touchdown COM, world, m (None when the NLP gave no plan;
            a dropped replan's is what it would have planned, never used).
        com_path_m: (intervals + 1, 3) its COM at the knots, world, m (None likewise).
        used_from_s: the tick it took over at (None: never, e.g. dropped, or the robot lifted off first).
        mass_scale: the robot's mass it planned for, as a multiple of the model's (:class:`MassScaleEstimator`;
            1 while the estimate is not trusted).
        mu: the ground's friction it planned for (:class:`FrictionEstimator`; the motion's until a foot slips;
            None in records made before it was).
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
    mass_scale: float = 1.0
    mu: float | None = None
    started_s: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """The rollout file's JSON form (:func:`jumpcli.run.rollout.save_rollout`)."""
        return {"t_s": self.t_s, "status": self.status, "cpu_ms": self.cpu_ms, "wall_ms": self.wall_ms,
                "nlp_ms": self.nlp_ms, "iterations": self.iterations, "charged_s": self.charged_s,
                "ready_s": self.ready_s, "intervals": self.intervals,
                "landing_m": None if self.landing_m is None else [float(v) for v in self.landing_m],
                "com_path_m": None if self.com_path_m is None else np.asarray(self.com_path_m, dtype=float).tolist(),
                "message": self.message, "used_from_s": self.used_from_s, "mass_scale": self.mass_scale,
                "mu": self.mu, "started_s": self.started_s}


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


def replan_spec(spec: MotionSpec) -> MotionSpec:
    """The motion a replan's NLP is posed for: ``spec`` with its landing weight scaled by
    :data:`REPLAN_LANDING_WEIGHT_SCALE` if its takeoff ends on all four feet (else ``spec``)."""
    if not np.asarray(spec.contacts)[-1].all():
        return spec
    w = spec.weights
    return dataclasses.replace(spec, weights=dataclasses.replace(
        w, landing_pos=w.landing_pos * REPLAN_LANDING_WEIGHT_SCALE))


def prepare_replanning(plan: Plan, settings: ReplanSettings = ReplanSettings()) -> None:
    """Build (and cache) the NLP of every remaining horizon the replans of ``plan`` will solve: what a robot
    does before it sets off, so that no replan pays for it (a running jump calls it on its nominal plan)."""
    tr = plan.tracking
    dt = tr.ctrl_dt_s
    period = settings.period_ticks(dt)
    ref = plan.reference
    robot = robot_params(plan.spec.robot)
    lean = _lean_rows_needed(plan, robot)
    nlp_spec = replan_spec(plan.spec)
    for j in sorted({j for _, j in _replan_ticks(np.asarray(ref.t_knots_s, dtype=float), len(tr.t_s) - 1, period, dt)}):
        prob = remaining_problem(nlp_spec, ref.contacts[j:], ref.euler_seq, robot, max_iter=settings.max_iter, lean=lean)
        if prob.calls == 0:
            _first_solve(plan, nlp_spec, robot, j, settings, lean)


def _first_solve(plan: Plan, nlp_spec: MotionSpec, robot: RobotParams, j: int, settings: ReplanSettings,
                 lean: bool) -> None:
    """Solve a newly built remaining horizon once, from knot ``j`` of ``plan`` on (its reference's rows, its state
    there, warm-started from it), the answer unused. Why: a built problem's first solve costs 4 ms more than the
    next (backflip's 12 intervals: 9.4-10.3 ms against 5.4-6.3 ms, the same solve repeated in one process: the
    solver's memory set up and first touched), which was charged to the first replan of every horizon length; the
    replans' results do not depend on it (a solve does not depend on what the process solved before:
    :meth:`jumpcli.plan.trajopt._Problem.solve`, the bounded variables the same set every time)."""
    ref0 = plan.reference
    t_knots = np.asarray(plan.t_knots_s, dtype=float)[j:]
    ref = dataclasses.replace(
        ref0, t_knots_s=t_knots.copy(), x_ref=ref0.x_ref[j:].copy(), R_ref=ref0.R_ref[j:].copy(),
        f_ref_world_n=ref0.f_ref_world_n[j:].copy(), feet_ref_world_m=ref0.feet_ref_world_m[j:].copy(),
        contacts=np.ascontiguousarray(ref0.contacts[j:]), x0=np.asarray(plan.X[j], dtype=float).copy(),
        feet0_world_m=np.asarray(plan.feet_m[j], dtype=float).copy())
    warm = TrajOptSolution(X=plan.X[j:].copy(), forces_world_n=plan.forces_n[j:].copy(), feet_world_m=plan.feet_m[j:].copy(),
                           status="", success=True, iterations=0, solve_time_ms=0.0, build_time_ms=0.0, objective=0.0,
                           solver="")
    solve_remaining(nlp_spec, ref, robot, np.diff(t_knots), warm, max_iter=settings.max_iter, lean=lean)


def _lean_rows_needed(plan: Plan, robot: RobotParams) -> bool:
    """Whether ``plan``'s replans pose the trunk-roll model's rows: the plan presses on its abduction bound
    (:func:`jumpcli.plan.trajopt.abduction_bound_binds`; replanned without them, a Go1's lateral jump pushed its
    abduction joints back into their stops)."""
    return abduction_bound_binds(plan.X, plan.feet_m, plan.reference.contacts, plan.reference.euler_seq, robot,
                                 np.diff(plan.t_knots_s))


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
        self._nlp_spec = replan_spec(spec)
        self.robot = robot_params(spec.robot)
        self._lean = _lean_rows_needed(plan, self.robot)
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
        self._mass = MassScaleEstimator(self.robot.mass_kg, dt)
        self._friction = FrictionEstimator(float(spec.physics.mu), dt)
        self._qp_hosts: dict[float, VBOCController] = {self._base.mu: self._base}   # friction -> OSQP workspace
        prepare_replanning(plan, settings)
        self.reset()

    # ------------------------------------------------------------------ the controller interface

    def reset(self) -> None:
        """Back to the plan made before the jump, no replan pending, no records."""
        self._base.take_qp()
        self._active = _Active(plan=self.plan, controller=self._base, t0_s=0.0, angle0_rad=0.0,
                               t_knots_s=self._grid_s)
        # Accepted replans not yet in use, oldest first: (record index, plan, ready time).
        self._pending: deque[tuple[int, _Active, float]] = deque()
        self._busy_until_s = 0.0      # as fast as ready: when the last replan was done and charged
        self.replans: list[ReplanRecord] = []
        self._mass.reset()
        self._friction.reset()
        self._mass_scale = 1.0        # the mass scale the last replan planned for

    @property
    def active_plan(self) -> Plan:
        """The plan in use: the last accepted replan that took over, else the plan made before the jump."""
        return self._active.plan

    def command(self, t_s: float, state: TrackingState) -> ForceCommand:
        """Switch to a replan that is ready, start the replan due at this tick, then VBOC on the plan in use
        (the state and the forces commanded feed the mass estimate)."""
        eps = 1e-9
        self._mass.observe(t_s, state.com_vel_world_mps, state.foot_contact)
        a = self._active
        planned_down = a.plan.tracking.contact[min(max(int(math.floor((t_s - a.t0_s) / self._ctrl_dt_s + 0.5)), 0),
                                                   len(a.plan.tracking.t_s) - 1)]
        self._friction.observe(t_s, state.com_vel_world_mps, state.foot_contact, planned_down,
                               self.robot.mass_kg * self._mass_scale)
        taking_over = None
        while self._pending and t_s >= self._pending[0][2] - eps:
            taking_over = self._pending.popleft()      # (two ready by the same tick: the newer takes over)
        if taking_over is not None:
            index, active, _ = taking_over
            self._active = active
            active.controller.take_qp()
            rec = self.replans[index]
            self.replans[index] = dataclasses.replace(rec, used_from_s=float(t_s))
        k = int(math.floor(t_s / self._ctrl_dt_s + 0.5))
        due = k in self._due and abs(t_s - k * self._ctrl_dt_s) < eps
        if due and self.settings.as_fast_as_ready:
            # The planner starts the next replan the moment it is free, from the newest state it has seen: this
            # tick's, if it is free before the next tick (a replan then starts between ticks, not at one).
            due = self._busy_until_s < t_s + self._ctrl_dt_s - eps
        if due:
            self._replan(k, state)
        a = self._active
        cmd = a.controller.command(t_s - a.t0_s, state)
        self._mass.commanded(cmd.forces_world_n)
        self._friction.commanded(cmd.forces_world_n)
        return cmd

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
        mass_scale = self._mass_scale = self._mass.estimate().used_scale
        mu = self._friction.mu
        spec, nlp_spec = (self.spec, self._nlp_spec) if mu == self.spec.physics.mu else (
            dataclasses.replace(s, physics=dataclasses.replace(s.physics, mu=mu)) for s in (self.spec, self._nlp_spec))
        try:
            ref, warm = self._remaining_reference(j, t_knots, state)
            dts = np.diff(t_knots)
            sol = solve_remaining(nlp_spec, ref, self.robot, dts, warm, max_iter=settings.max_iter,
                                  mass_scale=mass_scale, lean=self._lean)
            nlp_ms, iterations = float(sol.solve_time_ms), int(sol.iterations)
            if not sol.success or not is_finite_solution(sol):
                message = f"{sol.solver}: {sol.status} after {sol.iterations} iterations"
            else:
                new = self._make_active(spec, ref, sol, t_knots, mass_scale)
        except (InfeasibleError, SolverError, ValueError, np.linalg.LinAlgError) as exc:
            message = str(exc)
        wall_ms = (time.perf_counter() - w0) * 1e3
        cpu_ms = (time.process_time() - c0) * 1e3
        charged = {"cpu": cpu_ms, "wall": wall_ms, "none": 0.0}[settings.clock] / 1e3 + settings.latency_s
        # One replan at a time: one not done when the next is due is abandoned then (whatever its outcome
        # would have been), and the next starts from the state of its own tick. As fast as ready, the next
        # starts once this one is done, from the state of the last tick by then.
        started = max(t_s, self._busy_until_s) if settings.as_fast_as_ready else t_s
        ready = started + charged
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
            charged_s=charged, ready_s=ready, started_s=started, intervals=len(t_knots) - 1,
            landing_m=None if pred is None else np.asarray(pred.touchdown_com_pos_m, dtype=float).copy(),
            com_path_m=None if new is None else np.asarray(new.plan.X[:, 0:3], dtype=float).copy(),
            message=message, mass_scale=float(mass_scale), mu=float(mu)))
        if status == "accepted":
            self._pending.append((len(self.replans) - 1, new, ready))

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
        """The planner's newest plan (:meth:`_newest`) at the knots ``t_knots`` (takeoff clock): states
        interpolated between its knots, each interval's forces and feet those of its interval holding the new
        one's middle; the feet of stances still to come where that plan put them."""
        a = self._newest()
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

    def _newest(self) -> _Active:
        """The newest plan the planner has made: the last accepted replan, ready but not yet in use (a replan
        started the moment the one before was done), else the plan in use."""
        return self._pending[-1][1] if self._pending else self._active

    def _angle_at(self, t_s: float) -> float:
        """The rotation about the motion's axis the planner's newest plan (:meth:`_newest`) has turned by ``t_s``
        (takeoff clock), rad: its start's plus its forward-Euler steps (as the NLP accumulates it)."""
        a = self._newest()
        tk = a.t_knots_s
        rate = a.plan.X[:-1, 9:12] @ self.plan.reference.axis_body
        spans = np.clip(t_s - tk[:-1], 0.0, np.diff(tk))
        return a.angle0_rad + float(rate @ spans)

    def _make_active(self, spec: MotionSpec, ref: Reference, sol: TrajOptSolution, t_knots: np.ndarray,
                     mass_scale: float) -> _Active:
        """The replanned plan (its prediction on the takeoff clock), resampled with its Riccati matrices, and its
        VBOC; the linearisation (the forces' effect on the COM) for the mass the NLP planned for, the plan's
        ``spec`` the ground's friction it planned for (its VBOC's friction pyramid)."""
        robot = self.robot
        lin_robot = robot if mass_scale == 1.0 else dataclasses.replace(robot, mass_kg=robot.mass_kg * mass_scale)
        dts = np.diff(t_knots)
        R_knots = rotation_matrices(ref.euler_seq, sol.X[:, 3:6])     # one mapped call (per knot: 0.4 ms a replan)
        # The flight's rotation in _FLIGHT_STEP_S RK4 steps (the plan's 2 ms agree to far below a degree; a replan is timed).
        prediction = predict_flight(spec, ref, sol, R_knots, robot, step_s=_FLIGHT_STEP_S, dt_s=dts,
                                    liftoff_time_s=float(t_knots[-1]))
        # Coarse beyond FINE_RICCATI_S (at a fixed rate, two periods if longer: the next replan is due one period
        # on and dropped unless ready within another) only while replans stay due that far on, to replace it.
        fine_s = FINE_RICCATI_S if self.settings.as_fast_as_ready else max(FINE_RICCATI_S, 2.0 * self.period_s)
        later = self.replan_ticks[-1] * self._ctrl_dt_s >= t_knots[0] + fine_s - 1e-9
        tracking = resample_and_riccati(spec, ref, sol, R_knots, lin_robot, riccati=self.tracking.riccati,
                                        t_knots_s=t_knots - t_knots[0], fine_s=fine_s if later else None)
        stats = SolverStats(solver=sol.solver, status=sol.status, success=sol.success, iterations=sol.iterations,
                            solve_time_ms=sol.solve_time_ms, build_time_ms=sol.build_time_ms, objective=sol.objective)
        plan = Plan(spec=spec, reference=ref, t_knots_s=t_knots.copy(), X=sol.X, forces_n=sol.forces_world_n,
                    feet_m=sol.feet_world_m, stats=stats, prediction=prediction, tracking=tracking,
                    choices=self.plan.choices)
        base = self._base
        # On the OSQP workspace of the first VBOC for this friction (the base's, unless the replan plans for an
        # estimated friction: the QP's structure is then another), taken over with take_qp when used.
        mu = float(spec.physics.mu)
        host = self._qp_hosts.get(mu)
        controller = VBOCController(plan, settings=base.settings, normal_band_n=base.normal_band_n,
                                    f_z_min_n=base.f_z_min_n, use_measured_contact=base.use_measured_contact,
                                    share_qp_with=host)
        if host is None:
            self._qp_hosts[mu] = controller
        # Its start has turned what the reference's remaining rotation leaves of the whole.
        return _Active(plan=plan, controller=controller, t0_s=float(t_knots[0]),
                       angle0_rad=float(self.plan.reference.angle_total_rad - ref.angle_total_rad),
                       t_knots_s=t_knots.copy())
