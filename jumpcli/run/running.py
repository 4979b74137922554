"""Running jumps (issue 5): a run-up gait in MuJoCo, the takeoff planned from the measured state.

One rollout of a running motion (:attr:`jumpcli.plan.motion.MotionSpec.is_running`), at the 500 Hz
control rate, runs these phases (rollout phase codes in brackets):

1. **stand** [settle]: the robot stands at the origin (its COM above x = y = 0), balanced by the
   gait controller (:class:`jumpcli.control.gait.LocomotionController`) for ``run.stand`` s;
2. **run-up** [run-up]: the gait starts and its speed ramps to ``initial.speed`` over
   ``run.ramp`` s, then holds;
3. **trigger**: once the gait has run ``run.steady_cycles`` whole cycles at full speed, at
   ``run.plan_lead`` s before each takeoff cycle the runner predicts the state at the start
   of that cycle from the measured run-up (:func:`predict_cycle_start`) and asks whether the
   touchdown point is within reach of it (:func:`jump_reach_m`, at the speed averaged over
   the last cycle): the first cycle whose jump to the target is at most half a stride longer
   than the reach, or, if the next cycle could no longer take off before the obstacle, at
   most a stride longer (the jump stretches rather than being refused). That cycle is
   planned (:func:`jumpcli.plan.planner.plan_motion` from that predicted state, world frame:
   COM position and velocity, trunk rotation, body angular velocity, the footholds of the
   feet in stance when the cycle starts). The planning time (reference, NLP, flight
   prediction, linearisation, Riccati and the tracking controller's set-up; CPU time by
   default, :attr:`RunOptions.charge_clock`) is charged to the run: the plan is usable
   ``planning time + run.plan_latency`` after the trigger. If that is after the cycle's
   start, the jump starts **late**: the planner, once free, plans the next cycle at once.
   A cycle that would start past the latest takeoff start (a stance foot past the
   obstacle's near edge, or for a hurdle or platform the trunk reaching it before liftoff)
   cannot take off, and the jump is **refused** (the rollout ends there);
4. **takeoff** [takeoff] from the start of the takeoff cycle, with whatever state the run-up
   really produced: the tracking controller (VBOC or open loop) takes over from the gait
   controller; then **flight** and **landing** exactly as for a static jump
   (:func:`jumpcli.run.track.track_from`);
5. **gait** [gait]: from the touchdown on, as soon as the robot is upright (tilt under 35 deg)
   with two feet down and nothing else touching, the gait controller takes over again (a
   fresh clock, the speed command ramping from the measured forward speed to
   ``initial.speed``) and runs the gait on for ``run.after_landing`` s, at least until
   success is judged 1 s after touchdown; else the landing controller holds a stand.

Takeoff cycle. The takeoff continues the gait for one cycle (docs/method.md sec. 2), with the
motion's own contact schedule (:func:`jumpcli.plan.motion.gait_schedule`) over ``takeoff.knots - 1``
intervals. Trot and bound: the cycle starts at the gait clock's cycle start (the touchdown of
FR+HL, of the front pair). Pronk: at the start of its flight (phase ``duty``), since the
motion's pronk schedule opens with a quarter of flight.

Prediction (:func:`predict_cycle_start`). A steady gait is periodic, so the state at the
start of cycle c is predicted from the state at the same phase one period earlier (measured,
or at ``run.plan_lead`` = one period, the state now), moved forward by the distance the COM
covered over the last measured period: COM velocity, rotation and angular velocity of the
same phase one period back, COM height then, footholds where the same feet touched down then.
The angular velocity is the whole robot's (:meth:`jumpcli.sim.simulation.Simulation.centroidal_angular_velocity_body`,
the single rigid body's), as the tracking controller sees it. "Measured" is as the robot sees
it: the run's one :class:`jumpcli.run.track.StateChannel` (delay, noise) feeds the gait
controllers, the trigger's prediction and the jump alike; the rollout records the true state.

Frames: everything (plan, terrain, controller state) is in the simulator's world frame, the
origin at the robot's standing COM, the run along +x. No transform is involved.

Entry points: :func:`check_running` (validation, before anything is simulated),
:func:`run_running`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from jumpcli.constants import CHARGE_CLOCKS, CTRL_DT_S, N_FEET
from jumpcli.errors import InfeasibleError, InputError, SimulationError, SolverError
from jumpcli.control.gait import GaitParams, LocomotionController, speed_ramp
from jumpcli.plan.motion import MotionSpec, open_ground_mark
from jumpcli.plan.planner import Plan, plan_motion
from jumpcli.plan.reference import RUN_UP_EDGE_MARGIN_M, StartState, build_reference
from jumpcli.robots.params import RobotParams
from jumpcli.sim.measure import robot_params
from jumpcli.sim.simulation import Simulation
from jumpcli.plan.so3 import angle as so3_angle

__all__ = [
    "JUMP_ON_TIME",
    "JUMP_LATE",
    "JUMP_REFUSED",
    "PlanAttempt",
    "RunOptions",
    "RunResult",
    "check_running",
    "jump_reach_m",
    "predict_cycle_start",
    "run_running",
    "takeoff_phase_fraction",
]

JUMP_ON_TIME: str = "on time"
JUMP_LATE: str = "late"
JUMP_REFUSED: str = "refused"
# The trunk must not reach a hurdle or platform before liftoff: the robot's front (its collision geoms' reach ahead
# of the COM but the feet's, RobotParams.front_extent_m: the front thighs, 0.198 m on the Mini Cheetah, 0.196 m on the
# Go1) plus this margin, m (0.244 m in all for the Mini Cheetah). The feet keep short of the edge by their own rule.
TRUNK_FRONT_MARGIN_M: float = 0.046


# --------------------------------------------------------------------------- options


@dataclass(frozen=True)
class RunOptions:
    """What a user may vary in a running jump beyond :class:`jumpcli.run.track.TrackOptions`.

    Attributes:
        speed_mps: run-up speed, m/s; None: the motion's ``initial.speed``.
        plan_latency_s: added to every measured planning time, s; None: the motion's ``run.plan_latency``.
        charge_clock: which time of the planning is charged against the lead: "cpu" (the
            process's CPU time: what the planner needs on a computer of its own, unaffected by
            other loads on the machine that simulates), "wall" (elapsed time) or "none" (only
            ``plan_latency``: a reproducible planner delay, for experiments and tests).
        runup_push_force_n, runup_push_direction, runup_push_start_s, runup_push_duration_s:
            a push on the trunk during the run-up (N, world direction, s since the start of
            the run, s); 0 N: none. (TrackOptions' push is timed from the start of takeoff.)
    """

    speed_mps: float | None = None
    plan_latency_s: float | None = None
    charge_clock: str = "cpu"
    runup_push_force_n: float = 0.0
    runup_push_direction: tuple[float, float, float] = (0.0, 1.0, 0.0)
    runup_push_start_s: float = 0.0
    runup_push_duration_s: float = 0.1

    def __post_init__(self) -> None:
        if self.speed_mps is not None:
            v = self.speed_mps
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not 0.0 < v <= 10.0:
                raise InputError(f"run option speed: a run-up goes at more than 0 and at most the robot's top "
                                 f"speed (`jumpcli robots`), got {v!r}")
        for name in ("plan_latency_s", "runup_push_force_n", "runup_push_start_s", "runup_push_duration_s"):
            v = getattr(self, name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0.0:
                raise InputError(f"run option {name}: expected a finite number >= 0, got {v!r}")
        if self.charge_clock not in CHARGE_CLOCKS:
            raise InputError(f"run option charge_clock: expected one of {', '.join(CHARGE_CLOCKS)}, "
                             f"got {self.charge_clock!r}")
        d = np.asarray(self.runup_push_direction, dtype=float).reshape(3)
        if not (np.all(np.isfinite(d)) and np.linalg.norm(d) > 1e-9):
            raise InputError(f"run option runup_push_direction: expected a non-zero vector, got {self.runup_push_direction!r}")
        object.__setattr__(self, "runup_push_direction", tuple(float(x) for x in d / np.linalg.norm(d)))

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["runup_push_direction"] = list(self.runup_push_direction)
        return d


def _with_speed(spec: MotionSpec, speed_mps: float | None) -> MotionSpec:
    """``spec`` run up at ``speed_mps`` (None: its own speed); a mark on open ground moves with the run-up."""
    if speed_mps is None or speed_mps == spec.initial.speed_mps:
        return spec
    out = dataclasses.replace(spec, initial=dataclasses.replace(spec.initial, speed_mps=float(speed_mps)))
    if spec.obstacle is not None and spec.obstacle.open_ground:
        period_s = robot_params(spec.robot).gait_period_s
        out = dataclasses.replace(out, obstacle=open_ground_mark(float(speed_mps), spec.run, period_s,
                                                                  spec.landing.target_xy_m[0]))
    return out


# --------------------------------------------------------------------------- geometry of the trigger


def takeoff_phase_fraction(gait: GaitParams) -> float:
    """Gait-clock phase (fraction of the period) at which a takeoff cycle starts (see the module docstring)."""
    return gait.duty if gait.gait == "pronk" else 0.0


def jump_reach_m(spec: MotionSpec, speed_mps: float, flight_time_s: float,
                 nominal_speed_mps: float | None = None) -> float:
    """How far (COM, along x, from the start of takeoff to touchdown) the robot jumps from ``speed_mps``.

    ``landing.target`` x is the jump from the motion file's ``initial.speed`` (``nominal_speed_mps``
    when a run overrides the speed); each m/s more adds the distance it carries over takeoff and
    the nominal flight: ``dx + (v - v_nominal) (T + dT)``.
    """
    v_nom = spec.initial.speed_mps if nominal_speed_mps is None else nominal_speed_mps
    return spec.landing.target_xy_m[0] + (speed_mps - v_nom) * (spec.takeoff.duration_s + flight_time_s)


def _edge_x_m(spec: MotionSpec) -> float:
    """The x every stance foot of the takeoff must stay short of (world, m)."""
    assert spec.obstacle is not None
    if spec.obstacle.open_ground:
        return math.inf
    return spec.obstacle.near_edge_m - RUN_UP_EDGE_MARGIN_M


@dataclass(frozen=True)
class RunUpGeometry:
    """Where things happen along x on a nominal run (world, m) and the clock of the gait (s)."""

    gait: GaitParams
    period_s: float
    plan_lead_s: float
    gait_start_s: float
    steady_from_s: float
    landing_x_m: float
    nominal_start_x_m: float
    earliest_start_x_m: float
    latest_start_x_m: float
    flight_time_s: float


def check_running(spec: MotionSpec, robot: RobotParams | None = None, run: RunOptions = RunOptions()) -> RunUpGeometry:
    """Check that the run-up can reach ``initial.speed`` and plan the jump before the obstacle.

    Raises:
        InputError: not a running motion, a speed the gait does not reach, a planning lead
            longer than a gait cycle, an obstacle too close to run up to speed and plan
            before it, or a jump whose nominal takeoff would put a foot past the obstacle.
            One line naming the field.
    """
    if not spec.is_running:
        raise InputError(f"{spec.source}: obstacle: not a running jump (no obstacle section)")
    robot = robot or robot_params(spec.robot)
    spec = _with_speed(spec, run.speed_mps)
    src = spec.source
    v = spec.initial.speed_mps
    if not 0.0 < v <= robot.top_speed_mps:
        where = "--speed" if run.speed_mps is not None else f"{src}: initial.speed"
        raise InputError(f"{where}: the {spec.gait} of {robot.name} runs at more than 0 and at most "
                         f"{robot.top_speed_mps:g} m/s, got {v:g} m/s")
    gait = GaitParams(gait=spec.gait).resolved(robot)
    P = gait.period_s
    ru = spec.run
    lead = P if ru.plan_lead_s is None else ru.plan_lead_s
    if lead > P + 1e-9:
        raise InputError(f"{src}: run.plan_lead: at most one {spec.gait} cycle ({P:g} s), got {lead:g} s")
    gait_start = _tick_round(ru.stand_s)
    steady_from = gait_start + ru.ramp_s + ru.steady_cycles * P
    ob = spec.obstacle
    assert ob is not None
    x_land = ob.landing_x_m
    x_nominal = spec.nominal_start_xy_m[0]
    x_earliest = ru.earliest_start_x_m(v, P)
    x_latest, flight_time = _latest_start_x_m(spec, robot)
    too_close = x_nominal > x_latest + 1e-9
    if too_close or x_earliest > x_nominal + 1e-9:
        raise InputError(_geometry_refusal(spec, robot, x_earliest, x_latest, too_close, lead))
    return RunUpGeometry(gait=gait, period_s=P, plan_lead_s=lead, gait_start_s=gait_start, steady_from_s=steady_from,
                         landing_x_m=x_land, nominal_start_x_m=x_nominal, earliest_start_x_m=x_earliest,
                         latest_start_x_m=x_latest, flight_time_s=flight_time)


def _latest_start_x_m(spec: MotionSpec, robot: RobotParams) -> tuple[float, float]:
    """The latest x (world, m) the nominal takeoff of ``spec`` may start at, and its reference flight time, s.

    The feet down when the takeoff cycle starts (and those landing early in it) stay short of the
    obstacle's edge; for a hurdle or platform the trunk (the robot's front plus :data:`TRUNK_FRONT_MARGIN_M`
    ahead of the COM) must not reach the box before liftoff: crouched mid-takeoff it is lower than a
    hurdle. Both depend on the jump's length (the reference's travel during takeoff).
    """
    ob = spec.obstacle
    assert ob is not None
    x_nominal = spec.nominal_start_xy_m[0]
    # The reference the plan will have: the push and onset chosen by rule where the file is silent.
    from jumpcli.plan.choices import resolve

    ref = build_reference(resolve(spec, robot)[0], robot)
    first = [(k, i) for i in range(N_FEET) for k in range(spec.takeoff.intervals) if ref.contacts[k, i]]
    k0 = min(k for k, _ in first)
    ahead = max(float(ref.feet0_world_m[i, 0]) - x_nominal if k0 == 0 else
                float(ref.feet_ref_world_m[k0, i, 0]) - x_nominal for k, i in first if k == k0)
    x_latest = _edge_x_m(spec) - ahead
    if ob.kind in ("hurdle", "platform"):
        travel = float(ref.x_ref[-1, 0]) - x_nominal
        x_latest = min(x_latest, ob.near_edge_m - (robot.front_extent_m + TRUNK_FRONT_MARGIN_M) - travel)
    return x_latest, float(ref.flight_time_s)


def _with_jump_m(spec: MotionSpec, dx_m: float) -> MotionSpec:
    """``spec`` with the running jump's length (``landing.target`` dx) set to ``dx_m``."""
    landing = dataclasses.replace(spec.landing, target_xy_m=(float(dx_m), spec.landing.target_xy_m[1]))
    return dataclasses.replace(spec, landing=landing)


def _fits_before_obstacle(spec: MotionSpec, robot: RobotParams, dx_m: float) -> bool | None:
    """A jump of ``dx_m`` to the same touchdown starts early enough for its feet and trunk; None when
    its reference is infeasible (a jump that long needs more push than friction allows)."""
    jump = _with_jump_m(spec, round(dx_m, 6))
    try:
        x_latest = _latest_start_x_m(jump, robot)[0]
    except InfeasibleError:
        return None
    return jump.nominal_start_xy_m[0] <= x_latest + 1e-9


# The longest jump the advice of a refusal looks for beyond the one asked, m.
_ADVICE_REACH_M: float = 3.0


def _shortest_fitting_jump_m(spec: MotionSpec, robot: RobotParams) -> float | None:
    """The shortest ``landing.target`` dx, to the centimetre, whose takeoff starts early enough for the obstacle.

    Lengthening the jump moves its start back by the same amount but its takeoff travels
    further, so the latest start moves back too (more slowly): the bound is searched on the
    length itself (5 cm steps from the jump asked, then 1 cm), not read off one evaluation.
    None if no feasible jump up to :data:`_ADVICE_REACH_M` longer fits.
    """
    dx0 = _ceil_cm(spec.landing.target_xy_m[0])
    d = dx0
    if _fits_before_obstacle(spec, robot, d):
        while d - 0.05 >= 0.01 and _fits_before_obstacle(spec, robot, d - 0.05):
            d = round(d - 0.05, 2)
    else:
        while True:
            d = round(d + 0.05, 2)
            fits = _fits_before_obstacle(spec, robot, d)
            if fits is None or d > dx0 + _ADVICE_REACH_M:
                return None
            if fits:
                break
    while d - 0.01 >= 0.01 and _fits_before_obstacle(spec, robot, d - 0.01):
        d = round(d - 0.01, 2)
    return d


def _ceil_cm(x_m: float) -> float:
    return math.ceil(x_m * 100.0 - 1e-6) / 100.0


def _geometry_refusal(spec: MotionSpec, robot: RobotParams, x_earliest: float, x_latest: float, too_close: bool,
                      lead: float) -> str:
    """The one-line refusal of a running jump that cannot take off between the run-up and the obstacle.

    The advice is checked to work as given: a jump length (``landing.target`` dx) that fits between
    the earliest takeoff the run-up allows and the latest the obstacle allows, or, when no length
    fits both, the shortest length that clears the obstacle with the obstacle distance it needs.
    """
    ob = spec.obstacle
    assert ob is not None
    src, ru, v = spec.source, spec.run, spec.initial.speed_mps
    dx, dy = spec.landing.target_xy_m
    x_land, x_nominal = ob.landing_x_m, spec.nominal_start_xy_m[0]
    dx_min = _shortest_fitting_jump_m(spec, robot)
    dx_max = math.floor((x_land - x_earliest) * 100.0 + 1e-6) / 100.0      # starts no earlier than the run-up allows
    if dx_min is not None and dx_min <= dx_max:
        fix = (f"a jump of {dx_min:.2f} m fits (landing.target [{dx_min:.2f}, {dy:g}])" if dx_min == dx_max else
               f"a jump of {dx_min:.2f} to {dx_max:.2f} m fits (landing.target [{dx_min:.2f}, {dy:g}] to "
               f"[{dx_max:.2f}, {dy:g}])")
    elif dx_min is not None:
        need = _ceil_cm(ob.distance_m + x_earliest - (x_land - dx_min))
        fix = (f"no jump length fits the run-up before this obstacle: lengthen the jump to landing.target "
               f"[{dx_min:.2f}, {dy:g}] and put the obstacle at least {need:.2f} m ahead (obstacle.distance)")
    else:
        fix = (f"no feasible jump up to {_ADVICE_REACH_M:g} m longer takes off short of this obstacle "
               f"at {v:g} m/s")
    if too_close:
        return (f"{src}: landing.target: a jump of {dx:g} m to x = {x_land:.2f} m starts at x = {x_nominal:.2f} m, "
                f"too close to the obstacle for its feet or trunk (this jump's takeoff must start by "
                f"x = {x_latest:.2f} m); {fix}")
    need = _ceil_cm(ob.distance_m + (x_earliest - x_nominal))
    also = f"; or: {fix}" if dx_min is not None and dx_min <= dx_max else ""
    return (f"{src}: obstacle.distance: {ob.distance_m:g} m is too close to plan the jump before it: the run-up to "
            f"{v:g} m/s (run.ramp {ru.ramp_s:g} s, run.steady_cycles {ru.steady_cycles}, run.plan_lead "
            f"{lead:g} s) needs {x_earliest:.2f} m before its first takeoff, but this jump takes off at "
            f"x = {x_nominal:.2f} m; put the obstacle at least {need:.2f} m ahead{also}")


def _tick_round(t_s: float) -> float:
    return round(t_s / CTRL_DT_S) * CTRL_DT_S


# --------------------------------------------------------------------------- prediction


def predict_cycle_start(t_s: np.ndarray, com_pos_m: np.ndarray, com_vel_mps: np.ndarray, R_world_body: np.ndarray,
                        omega_body_radps: np.ndarray, feet_m: np.ndarray, foot_contact: np.ndarray, now: int,
                        cycle_start_s: float, period_s: float, stance_feet: np.ndarray,
                        terrain_height: Any = None) -> StartState:
    """The state at ``cycle_start_s`` predicted from the run-up measured up to tick ``now`` (see the module docstring).

    Args:
        t_s, com_pos_m, ...: the per-tick record (at least one period of it up to ``now``), world frame.
        now: index of the latest measured tick.
        cycle_start_s: the start of the takeoff cycle, s (after ``t_s[now]``, at most one period).
        period_s: the gait's period, s.
        stance_feet: (4,) bool, feet in stance when the cycle starts.
        terrain_height: ``(x, y) -> z`` of the ground (footholds are put on it); None: keep z.

    Raises:
        ValueError: less than one period of record.
    """
    dt = float(t_s[1] - t_s[0]) if len(t_s) > 1 else CTRL_DT_S
    n_period = int(round(period_s / dt))
    same = now - n_period + int(round((cycle_start_s - float(t_s[now])) / dt))   # same phase, one period back
    back = now - n_period
    if back < 0 or same < 0 or same > now:
        raise ValueError("predict_cycle_start: needs one gait period of record before the prediction")
    shift = np.asarray(com_pos_m[now], dtype=float) - np.asarray(com_pos_m[back], dtype=float)
    shift[2] = 0.0
    p = np.asarray(com_pos_m[same], dtype=float) + shift
    feet = np.array(feet_m[same], dtype=float)
    for i in np.flatnonzero(stance_feet):
        # Where the foot came down then: its first contact from that tick on (within the stance).
        down = np.flatnonzero(np.asarray(foot_contact[same:now + 1, i], dtype=bool))
        if down.size:
            feet[i] = feet_m[same + int(down[0]), i]
    feet[:, :2] += shift[:2]
    if terrain_height is not None:
        for i in range(N_FEET):
            z = terrain_height(float(feet[i, 0]), float(feet[i, 1]))
            if math.isfinite(z):
                feet[i, 2] = z
    return StartState(com_pos_m=p, R_world_body=R_world_body[same], com_vel_mps=com_vel_mps[same],
                      omega_body_radps=omega_body_radps[same], feet_m=feet)


# --------------------------------------------------------------------------- the result


@dataclass(frozen=True, eq=False)
class PlanAttempt:
    """One planning of a takeoff cycle.

    Attributes:
        cycle_start_s: when the takeoff cycle starts (simulation time), s.
        trigger_s: when planning started, s; trigger_com_m (3,) the measured COM then.
        start: the predicted state at the cycle's start (what was planned from).
        planning_ms: the time charged for the whole planning (reference, NLP, flight prediction,
            linearisation, Riccati), ms: its CPU time or wall time (:attr:`RunOptions.charge_clock`);
            planning_wall_ms and planning_cpu_ms are both.
        nlp_ms: the NLP solver's own (wall) time, ms (the paper's Table I measure); None if it failed before.
        charged_s: planning_ms plus the latency, s; ready_s = trigger_s + charged_s.
        outcome: "on time" (ready by the cycle start), "late" (not), "infeasible" (no plan: ``message``).
    """

    cycle_start_s: float
    trigger_s: float
    trigger_com_m: np.ndarray
    start: StartState
    planning_ms: float
    planning_wall_ms: float
    planning_cpu_ms: float
    nlp_ms: float | None
    charged_s: float
    ready_s: float
    outcome: str
    message: str = ""
    plan: Plan | None = None
    controller: Any = None

    def as_dict(self) -> dict[str, Any]:
        return {"cycle_start_s": self.cycle_start_s, "trigger_s": self.trigger_s,
                "trigger_com_m": [float(x) for x in self.trigger_com_m],
                "predicted_com_m": [float(x) for x in self.start.com_pos_m],
                "predicted_com_vel_mps": [float(x) for x in self.start.com_vel_mps],
                "planning_ms": self.planning_ms, "planning_wall_ms": self.planning_wall_ms,
                "planning_cpu_ms": self.planning_cpu_ms, "nlp_ms": self.nlp_ms, "charged_s": self.charged_s,
                "ready_s": self.ready_s, "outcome": self.outcome, "message": self.message}


@dataclass(frozen=True, eq=False)
class RunResult:
    """A running jump: the rollout (with its ``run`` record) and what the trigger did.

    Attributes:
        rollout: the :class:`jumpcli.run.rollout.Rollout` (its ``run`` dict is the JSON form of the rest).
        jump: "on time", "late" or "refused".
        attempts: every planning, in order.
        plan: the plan that was tracked (None if refused).
        predicted: the state it was planned from; actual: the measured state at its start (None if refused).
        trigger_distance_m: obstacle's near edge minus the COM x when the used plan was triggered.
    """

    rollout: Any
    jump: str
    attempts: tuple[PlanAttempt, ...]
    plan: Plan | None
    predicted: StartState | None
    actual: StartState | None
    trigger_distance_m: float | None
    info: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------- the run


def _plan_timed(spec: MotionSpec, robot: RobotParams,
                start: StartState) -> tuple[Plan | None, float, float, float | None, str]:
    """Plan from ``start``; returns (plan or None, wall ms, CPU ms of this process, NLP solver ms, error)."""
    w0, c0 = time.perf_counter(), time.process_time()
    try:
        plan = plan_motion(spec, robot, start=start)
    except (InfeasibleError, SolverError, ValueError) as exc:
        return None, (time.perf_counter() - w0) * 1e3, (time.process_time() - c0) * 1e3, None, str(exc)
    return (plan, (time.perf_counter() - w0) * 1e3, (time.process_time() - c0) * 1e3,
            float(plan.stats.solve_time_ms), "")


def run_running(spec: MotionSpec, options: Any = None, *, run: RunOptions = RunOptions(), tuning: Any = None,
                robot: RobotParams | None = None, plan_path: str | None = None, until: str = "end",
                geometry: RunUpGeometry | None = None, nominal: Plan | None = None) -> RunResult:
    """Simulate a running jump of ``spec`` with ``options.controller`` (see the module docstring).

    Args:
        spec: a running motion (``obstacle`` section).
        options: :class:`jumpcli.run.track.TrackOptions` (controller, model changes, a push timed
            from the start of takeoff, delay, noise); default: VBOC.
        run: :class:`RunOptions` (speed override, planning latency, a push during the run-up).
        tuning: :class:`jumpcli.run.track.TrackTuning` (takeoff, flight and landing gains).
        robot: SRB parameters of the planner (default: the motion's robot's, :func:`jumpcli.sim.measure.robot_params`).
        plan_path: recorded in the rollout (the nominal plan file of ``jumpcli track``), optional.
        until: "end" (the whole sequence) or "handover" (stop at the start of the takeoff cycle:
            the run-up and the trigger alone, e.g. to study the planning from the measured state).
        geometry: what :func:`check_running` returned for ``spec``, ``robot`` and ``run``, when the
            caller has checked it already (``jumpcli track``, before planning); None: checked here.
        nominal: ``plan_motion(spec, robot)``, when the caller has planned it already in this process (its
            NLP built, so that no trigger pays for that: a batch case), used unless ``run`` changes the
            speed (planned here then); None: planned here.

    Raises:
        InputError: see :func:`check_running`; bad options.
    """
    from jumpcli.run import track as trk
    from jumpcli.run.rollout import PHASE_RUNUP, PHASE_SETTLE

    if until not in ("end", "handover"):
        raise ValueError(f"until: 'end' or 'handover', got {until!r}")

    options = trk.TrackOptions() if options is None else options
    tuning = trk.TrackTuning() if tuning is None else tuning
    if not isinstance(options, trk.TrackOptions):
        raise InputError(f"track options must be TrackOptions, got {type(options).__name__}")
    robot = robot or robot_params(spec.robot)
    tuning = tuning.resolved(robot)
    geo = check_running(spec, robot, run) if geometry is None else geometry
    file_speed = spec.initial.speed_mps
    at_file_speed = spec
    spec = _with_speed(spec, run.speed_mps)
    if spec is not at_file_speed:
        nominal = None
    if run.plan_latency_s is not None:
        spec = dataclasses.replace(spec, run=dataclasses.replace(spec.run, plan_latency_s=float(run.plan_latency_s)))
    ru, ob = spec.run, spec.obstacle
    assert ob is not None
    # The NLP is built (CasADi, fatrop) once per structure and cached: build it now, as a robot
    # would before it sets off, so that no trigger pays for it. The nominal plan also proves the
    # jump feasible at all.
    if nominal is None:
        try:
            nominal = plan_motion(spec, robot)
        except (InfeasibleError, SolverError) as exc:
            raise type(exc)(f"{exc} (the nominal running jump)") from None
    trk.prepare_controller(options.controller, nominal, options)    # likewise (vboc-replan's NLPs)
    v_run = spec.initial.speed_mps
    dt = CTRL_DT_S
    P = geo.period_s
    n_period = int(round(P / dt))
    phi = takeoff_phase_fraction(geo.gait)
    stance0 = spec.contacts[0].copy()

    sim, effective = trk.simulation_for(spec, options, dt)
    ms = sim.reset_to_stand()
    off = ms.com_pos_world_m[:2] - sim.data.xpos[sim.trunk_body_id][:2]
    ms = sim.reset_to_stand(base_xy=(float(-off[0]), float(-off[1])))
    t0 = ms.time_s
    gait_start = t0 + geo.gait_start_s
    ctl = LocomotionController(robot, geo.gait, sim)
    ctl.reset(gait_start_s=gait_start)

    # Capacity: the run-up to the obstacle at the slowest it may go, then the jump and what follows.
    runup_max_s = geo.gait_start_s + ru.ramp_s + (ob.distance_m + 1.0) / max(0.5 * v_run, 0.2) + 2 * P
    after = tuning.settle_max_s + spec.takeoff.duration_s + tuning.takeoff_overrun_s + tuning.flight_max_s \
        + max(tuning.landing_s, ru.after_landing_s + 0.5)
    capacity = int(round((runup_max_s + after) / dt)) + 16
    rec = trk._Recorder(capacity, sim.model.nq, sim.model.nv)
    a = rec.a

    # The one channel of the run: the gait, the trigger and the jump all read the state through it.
    channel = trk.state_channel(options, robot, tuning, dt)
    # The run-up as the robot saw it (the trigger predicts from it); angular velocity: the single
    # rigid body's (what VBOC sees) with tuning.centroidal_omega.
    seen_rec = {"com_pos_m": np.zeros((capacity, 3)), "com_vel_mps": np.zeros((capacity, 3)),
                "R_world_body": np.zeros((capacity, 3, 3)), "omega_body_radps": np.zeros((capacity, 3)),
                "feet_m": np.zeros((capacity, N_FEET, 3)), "foot_contact": np.zeros((capacity, N_FEET), dtype=bool)}
    push_vec = run.runup_push_force_n * np.asarray(run.runup_push_direction)
    push_on = int(round(run.runup_push_start_s / dt))
    push_off = push_on + int(round(run.runup_push_duration_s / dt))
    has_push = bool(push_vec.any())
    no_push = np.zeros(3)
    pushing = True          # whether the trunk force last set may be non-zero (set at the first tick)

    attempts: list[PlanAttempt] = []
    pending: PlanAttempt | None = None         # the attempt whose cycle is coming
    busy_until = -math.inf                     # the planner is busy (its last plan not ready) until then
    tried_cycles: set[int] = set()
    out_of_reach: tuple[float, float, float] | None = None   # the last cycle not planned: (jump needed m, speed m/s, reach m)
    handover: int | None = None
    status, message = "ok", ""
    notes: list[str] = []
    wall0 = time.perf_counter()
    n_max_runup = int(round(runup_max_s / dt))
    # The arrays each tick writes, bound once (a dict lookup each is much of a small write's cost).
    seen_com, seen_vel, seen_R, seen_omega, seen_feet, seen_contact = (seen_rec[name] for name in (
        "com_pos_m", "com_vel_mps", "R_world_body", "omega_body_radps", "feet_m", "foot_contact"))
    forces_cmd = a["forces_cmd_n"]
    cos_fall = math.cos(math.radians(60.0))
    try:
        for i in range(n_max_runup):
            ms = sim.state()
            t = ms.time_s
            if pending is not None and t >= pending.cycle_start_s - 0.5 * dt:
                if pending.outcome == JUMP_ON_TIME:
                    handover = i
                    break
                pending = None
            phase = PHASE_SETTLE if t < gait_start - 0.5 * dt else PHASE_RUNUP
            rec.state(sim, ms, phase)
            # The data untouched since state() (the record reads it only): its subtree momenta are current.
            obs = channel(ms, sim.centroidal_angular_velocity_body(after_state=True) if tuning.centroidal_omega
                          else None)
            seen, view = obs.state, obs.tracking
            seen_com[i], seen_vel[i] = view.com_pos_world_m, view.com_vel_world_mps
            seen_R[i], seen_omega[i] = view.R_world_body, view.omega_body_radps
            seen_feet[i], seen_contact[i] = view.foot_pos_world_m, view.foot_contact
            # ---- the trigger: at plan_lead before each takeoff cycle, once the gait is steady
            if pending is None and i >= n_period and t >= t0 + geo.steady_from_s - 0.5 * dt and t >= busy_until:
                j = int(math.floor((t - gait_start) / P - phi + 1e-6)) + 1     # the next takeoff cycle
                t_c = gait_start + (j + phi) * P
                # After a late (or failed) planning the jump is triggered already: the next cycle is
                # planned as soon as the planner is free, not a lead before it.
                urgent = bool(attempts) and attempts[-1].outcome != JUMP_ON_TIME
                if j not in tried_cycles and (urgent or t >= t_c - geo.plan_lead_s - 0.5 * dt):
                    tried_cycles.add(j)
                    start = predict_cycle_start(a["t_s"], seen_rec["com_pos_m"], seen_rec["com_vel_mps"],
                                                seen_rec["R_world_body"], seen_rec["omega_body_radps"],
                                                seen_rec["feet_m"], seen_rec["foot_contact"], i, t_c, P,
                                                stance0, spec.terrain.height_m)
                    x_c = float(start.com_pos_m[0])
                    foot_x = float(start.feet_m[stance0, 0].max()) if stance0.any() else -math.inf
                    if foot_x > _edge_x_m(spec) + 1e-9 or x_c > geo.latest_start_x_m + 1e-9:
                        notes.append(f"jump refused: no plan was ready for a takeoff before the obstacle (the cycle "
                                     f"at t = {t_c:.3f} s would start at x = {x_c:.3f} m, past the latest takeoff "
                                     f"start {geo.latest_start_x_m:.3f} m, or with a foot past {_edge_x_m(spec):.3f} m)"
                                     + (f"; no earlier cycle was in reach: from {out_of_reach[1]:.2f} m/s the jump reaches "
                                        f"{out_of_reach[2]:.2f} m, the last cycle before it needed {out_of_reach[0]:.2f} m"
                                        if out_of_reach and not attempts else ""))
                        break
                    # Reach at the current speed: the last cycle's average (a gait's speed swings within a cycle).
                    stride = float(seen_rec["com_pos_m"][i, 0] - seen_rec["com_pos_m"][i - n_period, 0])
                    reach = jump_reach_m(spec, stride / P, geo.flight_time_s, file_speed)
                    # The cycle planned is the one whose jump is within half a stride of the reach;
                    # the last cycle that can take off before the obstacle is planned even if the target
                    # is up to a stride beyond the reach: the jump stretches (the NLP decides whether
                    # it can), rather than being refused at the next cycle.
                    last_chance = (foot_x + stride > _edge_x_m(spec) + 1e-9
                                   or x_c + stride > geo.latest_start_x_m + 1e-9)
                    out_of_reach = (geo.landing_x_m - x_c, stride / P, reach)
                    if geo.landing_x_m - x_c <= reach + stride * (1.0 if last_chance else 0.5):
                        plan, wall_ms, cpu_ms, nlp_ms, err = _plan_timed(spec, robot, start)
                        controller = None
                        if plan is not None:
                            # The controller's tables (B^T P per sample, bounds, OSQP set-up) are
                            # part of getting ready: charged with the plan.
                            w0, c0 = time.perf_counter(), time.process_time()
                            controller = trk.make_controller(options.controller, plan, options)
                            wall_ms += (time.perf_counter() - w0) * 1e3
                            cpu_ms += (time.process_time() - c0) * 1e3
                        planning_ms = {"cpu": cpu_ms, "wall": wall_ms, "none": 0.0}[run.charge_clock]
                        charged = planning_ms / 1e3 + ru.plan_latency_s
                        ready = t + charged
                        busy_until = ready
                        outcome = "infeasible" if plan is None else (
                            JUMP_ON_TIME if ready <= t_c + 1e-9 else JUMP_LATE)
                        att = PlanAttempt(cycle_start_s=t_c, trigger_s=t, trigger_com_m=ms.com_pos_world_m.copy(),
                                          start=start, planning_ms=planning_ms, planning_wall_ms=wall_ms,
                                          planning_cpu_ms=cpu_ms, nlp_ms=nlp_ms, charged_s=charged,
                                          ready_s=ready, outcome=outcome, message=err, plan=plan,
                                          controller=controller)
                        attempts.append(att)
                        if outcome == JUMP_ON_TIME:
                            pending = att
            # ---- the gait
            v_cmd = speed_ramp(t, gait_start, ru.ramp_s, v_run)
            tau = ctl.command(t, seen, v_cmd)
            forces_cmd[i] = ctl.last.forces_world_n
            pushed = has_push and push_on <= i < push_off
            f_push = push_vec if pushed else no_push
            applied = rec.record_torques(sim, i, tau, f_push)
            if ms.trunk_contact or ms.R_world_body[2, 2] < cos_fall:
                notes.append(f"fell during the run-up at t = {t:.3f} s")
                break
            if pushed or pushing:       # the force held stays until changed: set only when it may change
                sim.set_trunk_force(f_push)
                pushing = pushed
            sim.step(applied, clamped=True, contact_snapshot=True)
            rec.stepped(sim)
        else:
            notes.append("the run-up reached no takeoff cycle")
    except SimulationError as exc:
        status, message = "diverged", str(exc)
        rec.n = max(rec.n - 1, 0)
    used = pending if handover is not None else None
    if used is None:
        jump = JUMP_REFUSED
    else:
        jump = JUMP_ON_TIME if used is attempts[0] else JUMP_LATE
    return _finish(spec, options, tuning, sim, rec, channel, status, message, notes, jump, attempts, used, handover,
                   wall0, geo, run, plan_path, robot, until, ctl, effective)


def _can_run(ms: Any, tilt_max_deg: float = 35.0) -> bool:
    """Upright, nothing but feet on the ground, at least two feet down: the gait may take over."""
    return (not ms.trunk_contact and int(ms.foot_contact.sum()) >= 2
            and ms.R_world_body[2, 2] >= math.cos(math.radians(tilt_max_deg)))


def _finish(spec: MotionSpec, options: Any, tuning: Any, sim: Simulation, rec: Any, channel: Any, status: str,
            message: str, notes: list[str], jump: str, attempts: list[PlanAttempt], used: PlanAttempt | None,
            handover: int | None, wall0: float, geo: RunUpGeometry, run: RunOptions, plan_path: str | None,
            robot: RobotParams, until: str, runup_ctl: LocomotionController,
            effective: dict[str, Any]) -> RunResult:
    """Hand over (takeoff, flight, landing by :func:`jumpcli.run.track.track_from`), resume the gait, record."""
    from jumpcli.run import track as trk
    from jumpcli.run.rollout import Rollout, score

    dt = CTRL_DT_S
    ob = spec.obstacle
    assert ob is not None
    ph = trk._Phases()
    actual = None
    gait_resumed = False
    plan = None if used is None else used.plan
    if jump == JUMP_REFUSED and not any("refused" in n for n in notes):
        notes.append("jump refused: no plan was ready for a takeoff cycle before the obstacle")
    if plan is not None and status == "ok":
        ms0 = sim.state()
        omega0 = sim.centroidal_angular_velocity_body() if tuning.centroidal_omega else ms0.omega_body_radps
        actual = StartState(com_pos_m=ms0.com_pos_world_m, R_world_body=ms0.R_world_body,
                            com_vel_mps=ms0.com_vel_world_mps, omega_body_radps=omega0, feet_m=ms0.foot_pos_world_m)
    if plan is not None and status == "ok" and until == "end":
        status, message = trk.track_from(sim, plan, used.controller, options, tuning, rec, ph, channel,
                                         robot=robot, gait_ready=_can_run, gait_after_s=_LANDING_HOLD_S)
        landing_ticks = int(round(tuning.landing_s / dt))
        gait_resumed = (status == "ok" and ph.touchdown is not None and rec.n - ph.touchdown < landing_ticks)
        if gait_resumed:
            status, message = _resume_gait(spec, sim, rec, ph, geo, robot, channel, tuning)
        elif status == "ok" and ph.touchdown is not None:
            notes.append("the gait did not resume after landing (not upright on its feet): it stood")
    elif plan is not None and until == "handover":
        ph.takeoff_start = rec.n
    wall = time.perf_counter() - wall0
    notes = notes + ph.notes
    if not message and notes:
        message = "; ".join(notes)
    takeoff_start = ph.takeoff_start if ph.takeoff_start >= 0 else rec.n

    if plan is not None:
        target = np.asarray(plan.reference.target_com_world_m, dtype=float).copy()
        start_com = np.asarray(plan.tracking.com_pos_m[0], dtype=float).copy()
        lo_vel = np.asarray(plan.prediction.liftoff_com_vel_mps, dtype=float).copy()
        lo_time = float(plan.prediction.liftoff_time_s)
        liftoff_after = ph.liftoff_after
    else:
        x_land, y_land = spec.landing_xy_world_m
        z_land = spec.terrain.height_m(x_land, y_land) + robot.com_height_stand_m
        target = np.array([x_land, y_land, z_land])
        start_com = np.array([geo.nominal_start_x_m, 0.0, robot.com_height_stand_m])
        lo_vel, lo_time, liftoff_after = np.zeros(3), 0.0, None
    run_record = _run_record(spec, geo, run, jump, attempts, used, actual, rec, takeoff_start, notes,
                             gait_resumed, ph)
    fields: dict[str, Any] = dict(
        motion=spec.name, motion_source=spec.source, motion_sha256=spec.sha256, motion_text=spec.text,
        plan_path=None if plan_path is None else str(plan_path), controller=options.controller,
        options=options.as_dict(), tuning=tuning.as_dict(), status=status, status_message=message,
        scene_mjcf=sim.scene_xml, ctrl_dt_s=dt, n_substeps=sim.n_substeps, takeoff_start=takeoff_start,
        target_landing_m=target, start_com_m=start_com, planned_liftoff_vel_mps=lo_vel,
        planned_liftoff_time_s=lo_time, final_qpos=sim.qpos, final_qvel=sim.qvel, wall_time_s=wall,
        run=run_record, liftoff_after=liftoff_after, support_window_s=geo.period_s if gait_resumed else 0.0,
        tracked_plan=plan, effective=effective, landing_region=trk.landing_region(spec.terrain, target),
        robot=spec.robot.record(), replans=None if used is None else trk.replan_records(used.controller),
        **rec.arrays())
    fields["metrics"] = score(fields, status, wall)
    rollout = Rollout(**fields)
    trig = None if used is None else float(ob.near_edge_m - used.trigger_com_m[0])
    return RunResult(rollout=rollout, jump=jump, attempts=tuple(attempts), plan=plan,
                     predicted=None if used is None else used.start, actual=actual, trigger_distance_m=trig,
                     info={"gait_resumed": gait_resumed, "notes": notes})


# After touchdown the landing controller holds at least this long before the gait takes over.
_LANDING_HOLD_S: float = 0.0


def _resume_gait(spec: MotionSpec, sim: Simulation, rec: Any, ph: Any, geo: RunUpGeometry, robot: RobotParams,
                 channel: Any, tuning: Any) -> tuple[str, str]:
    """The gait controller from the landing on, at ``initial.speed``, until ``run.after_landing`` after touchdown.

    It runs at least until :data:`jumpcli.run.metrics.SETTLED_AFTER_S` after touchdown (plus a tick),
    when success is judged. The speed command ramps from the measured forward speed to
    ``initial.speed`` over :data:`_RESUME_RAMP_S`.
    """
    from jumpcli.constants import SETTLED_AFTER_S
    from jumpcli.run.rollout import PHASE_GAIT

    dt = CTRL_DT_S
    end = ph.touchdown + int(round(max(spec.run.after_landing_s, SETTLED_AFTER_S) / dt)) + 2
    ctl = LocomotionController(robot, geo.gait, sim)
    ms = sim.state()
    t_start = ms.time_s
    ctl.reset(gait_start_s=t_start)
    v_run = spec.initial.speed_mps
    v0: float | None = None
    forces_cmd = rec.a["forces_cmd_n"]
    no_push = np.zeros(3)
    sim.set_trunk_force(no_push)     # held from here on: no push in the gait after landing
    try:
        while rec.n < end:
            ms = sim.state()
            i = rec.state(sim, ms, PHASE_GAIT)
            seen = channel(ms, sim.centroidal_angular_velocity_body(after_state=True) if tuning.centroidal_omega
                           else None).state
            if v0 is None:               # the ramp starts from the forward speed the robot sees
                v0 = min(max(float(seen.com_vel_world_mps[0]), 0.0), v_run)
            s = min(max((ms.time_s - t_start) / _RESUME_RAMP_S, 0.0), 1.0)
            v_cmd = min(v0 + (v_run - v0) * s * s * (3.0 - 2.0 * s), robot.top_speed_mps)
            tau = ctl.command(ms.time_s, seen, v_cmd)
            forces_cmd[i] = ctl.last.forces_world_n
            applied = rec.record_torques(sim, i, tau, no_push)
            if ms.trunk_contact and "trunk" in sim.terrain_contact_bodies():
                return "ok", f"the trunk touched the terrain in the gait after landing at t = {ms.time_s:.3f} s"
            sim.step(applied, clamped=True, contact_snapshot=True)
            rec.stepped(sim)
    except SimulationError as exc:
        rec.n = max(rec.n - 1, 0)
        return "diverged", str(exc)
    return "ok", ""


_RESUME_RAMP_S: float = 0.5


def _run_record(spec: MotionSpec, geo: RunUpGeometry, run: RunOptions, jump: str, attempts: list[PlanAttempt],
                used: PlanAttempt | None, actual: StartState | None, rec: Any, takeoff_start: int, notes: list[str],
                gait_resumed: bool, ph: Any) -> dict[str, Any]:
    """The rollout file's ``run`` object (JSON-ready)."""
    ob = spec.obstacle
    assert ob is not None
    out: dict[str, Any] = {
        "gait": spec.gait, "speed_mps": spec.initial.speed_mps, "period_s": geo.period_s,
        "obstacle": dataclasses.asdict(ob), "landing_x_m": geo.landing_x_m,
        "plan_lead_s": geo.plan_lead_s, "plan_latency_s": spec.run.plan_latency_s, "charge_clock": run.charge_clock,
        "options": run.as_dict(),
        "jump": jump, "gait_resumed": gait_resumed,
        "attempts": [x.as_dict() for x in attempts], "notes": list(notes),
        "trigger_time_s": None, "trigger_com_m": None, "trigger_distance_m": None, "takeoff_start_time_s": None,
        "planning_ms": None, "planning_wall_ms": None, "planning_cpu_ms": None, "nlp_ms": None,
        "prediction_error": None,
    }
    if used is not None:
        out.update({
            "trigger_time_s": used.trigger_s, "trigger_com_m": [float(x) for x in used.trigger_com_m],
            "trigger_distance_m": float(ob.near_edge_m - used.trigger_com_m[0]),
            "takeoff_start_time_s": used.cycle_start_s, "planning_ms": used.planning_ms,
            "planning_wall_ms": used.planning_wall_ms, "planning_cpu_ms": used.planning_cpu_ms, "nlp_ms": used.nlp_ms,
        })
    if used is not None and actual is not None:
        p = used.start
        out["prediction_error"] = {
            "com_pos_m": [float(x) for x in actual.com_pos_m - p.com_pos_m],
            "com_vel_mps": [float(x) for x in actual.com_vel_mps - p.com_vel_mps],
            "rotation_deg": float(np.degrees(so3_angle(p.R_world_body.T @ actual.R_world_body))),
            "omega_body_radps": [float(x) for x in actual.omega_body_radps - p.omega_body_radps],
            "stance_feet_xy_m": [[float(v) for v in (actual.feet_m[i, :2] - p.feet_m[i, :2])]
                                 for i in np.flatnonzero(spec.contacts[0])],
        }
    return out
