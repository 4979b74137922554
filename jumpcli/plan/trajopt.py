"""The takeoff trajectory optimisation (docs/method.md sec. 1, paper eq. 4-9), CasADi + fatrop (or IPOPT).

Decision variables: the SRB states X_1..X_N (X_0 is the measured initial state),
the ground forces of the feet that are down in each interval, and the foothold
(x, y) of every stance phase that starts after t = 0 (a foot already down at t = 0
stays where it is). Each foothold lies on one flat patch of the terrain
(:meth:`jumpcli.plan.terrain.Terrain.foothold_region`), so its height is a constant and
the NLP stays smooth. States before the first touchdown (a running jump that starts
in flight) follow from X_0 alone and are not variables.

Constraints: the SRB dynamics, one step per interval (the COM's exact motion under the
interval's constant force, forward Euler for the attitude and angular velocity); leg reach ``|p_i - p_hip,i(x)| <= l_max``
at both ends of each stance interval; the friction pyramid ``|f_x|, |f_y| <= mu f_z``
and ``0 <= f_z <= f_max``; no force in swing (no variable at all). The cost is the
paper's terminal-dominated quadratic tracking of the reference.

The problem is built once per structure (horizon, schedule, Euler sequence,
weights, robot, solver) and cached, so repeated solves (benchmarks, batch sweeps, replanning)
pay only the solve. Its expression graph is also kept in the user cache (:mod:`jumpcli.cache`,
key: :func:`_nlp_cache_key`), so that a process that finds it there sets up only the solver.
``build_time_ms`` and ``solve_time_ms`` are reported apart.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
import zlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable

import casadi as ca
import numpy as np

from jumpcli import cache
from jumpcli.constants import GRAVITY_MPS2, N_FEET
from jumpcli.errors import InputError, SolverError
from jumpcli.plan import so3
from jumpcli.plan.euler import rotation_sym
from jumpcli.plan.motion import CostWeights, MotionSpec
from jumpcli.plan.reference import Reference
from jumpcli.robots.params import RobotParams, params_record
from jumpcli.plan.srb import STATE_DIM, rotation_function, rotation_matrices, srb_step_sym

# Forces are optimised in units of a quarter of the robot's weight, so every
# variable is O(1) and IPOPT's scaling is sane.
_IPOPT_OPTIONS: dict = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.tol": 1e-6,
    "ipopt.acceptable_tol": 1e-4,
    "ipopt.linear_solver": "mumps",
}

SOLVERS: tuple[str, ...] = ("ipopt", "fatrop")
DEFAULT_SOLVER: str = "auto"
DEFAULT_MAX_ITER: int = 300
# A foothold's bound on a side the terrain leaves open, m (see _Problem.solve).
OPEN_SIDE_BOUND_M: float = 1000.0
# At most this many solves again, each from the last, of a takeoff whose knee folds below the ground at a touchdown
# (_Problem.solve).
KNEE_CLEAR_PASSES: int = 3

# A takeoff's states X (N, 12) -> how far its flight passes too low over the terrain, m (<= 0: it clears; the
# planner's measure, jumpcli.plan.choices.takeoff_clearance_shortfall_m). A knee pass is kept only if it leaves the
# flight no further below the clearance than the solve it started from (_Problem.solve).
FlightShortfall = Callable[[np.ndarray], float]

# The SRB model has no lower bound on leg length, so a plan could fold the legs flat to gain
# stroke. A folded leg (a Mini Cheetah's, knee at its limit, is ~9 cm hip-to-foot) cannot push
# from there: the hips stay at least the robot's min_hip_height_m high (37 % of its leg, 0.15 m
# for the Mini Cheetah).
# A foot already down at t = 0 with its leg beyond the reach bound (a running state) gets a bound
# this much above its initial length.
REACH_SLACK_M: float = 0.005
# A pitch flip whose extending legs' thighs turn against its spin keeps the hips its pitch lifts short of full reach
# by how far that pitch lifts them up their legs (the body's z) while the trunk turns by FLIP_REACH_INTERVALS
# intervals' turn at the reference's liftoff pitch rate (flip_reach_lift_m). The tracked trunk runs ahead of the
# planned attitude: forward-Euler attitude steps lag the spin they integrate by half an interval's turn at liftoff,
# and as a planted leg extends its thigh turns toward the hip-to-foot line, about the body's y against its knee's
# flexion (knees pointing backwards: the backflip's sense), and the trunk carries the counter-turn of that, which
# the single rigid body leaves out. In a front flip the two add: a Go1 front flip in place (hind hips 0.19 m behind
# the COM, the reference at 7.6 rad/s at liftoff, 20 ms intervals) ran 12.8 deg ahead at the plan's liftoff, 1.5 intervals' turn
# (its backflip 7.4 deg), and its hind legs, planned at full reach and 170 N up to liftoff, left the ground 12 ms
# early with 78 % of the planned pitch momentum; it touched down 45-70 deg short of upright and rolled over. The
# rule: the measured lead, 1.5 intervals. A backflip (the thighs' turn with its spin) keeps l_max: the Go1's and the
# Mini Cheetah's land without a margin, and one (1.5 intervals on the lifted front legs) winds the crouch up until
# the Mini Cheetah's front legs fold to 0.106 m, where they do not reach their footholds.
# Posed at the reference's liftoff pitch rate, then, like the torque rows (within TORQUE_PASSES solves), once more at
# the solution's when that is more than TORQUE_TOLERANCE faster: the plan may spin up faster than its reference (a
# Go1 front flip in place at reference.gamma 0.95: 8.1 rad/s against 6.1), and its trunk leads by as much more.
# Explicit grid (reference.gamma 0.75-0.95 x rotation.onset 0-0.5), Go1 front flips in place / 0.23 m: 13 / 17 of 35
# land without the margin, 27 / 26 posed at the reference's rate, 32 / 35 re-posed at the solution's.
FLIP_REACH_INTERVALS: float = 1.5
# The joint-torque bounds are posed at the reference, then again at the solution while it needs more
# than this fraction over a limit, at most TORQUE_PASSES solves in all (each warm-started).
# A re-pose costs about a whole solve (trot_hurdle 16 + 20 iterations, bound_platform 18 + 16, backflip 18 + 14):
# fatrop restarts its barrier (mu_init) and pushes every slack bound_push inside its bound whatever the warm start,
# and neither can be changed for one solve: CasADi's fatrop interface (3.7) sets the options given at construction
# before every solve (FatropInterface::solve) and has no setter for them (a running takeoff re-poses with a
# second solver, WARM_BOUND_PUSH; a static one, whose process may be a fresh `jumpcli plan`, does not build it);
# the first pass's multipliers passed as lam_x0 / lam_g0 changed no iteration. Started cold (from the reference) instead, trot_hurdle's
# re-pose took 16, backflip's 17, bound_platform's 16. Nor does a lower first pose make it unneeded: trot_hurdle's
# reference-posed rows do not bind (its first solution needs 0.88 of the limits there, 1.076 at its own pose, at
# the first diagonal's last interval, a hind knee); posed at its solution's height alone it needs 0.77, at its
# solution's x alone (5 cm behind the reference's) 1.37: the COM's lag, not its crouch, loads that knee.
# A static takeoff's re-pose on that second solver would gain nothing and cost its build: the backflip's second solve
# takes 14 iterations at bound_push 1e-5 as at 0.05 (16-129 with mu_init 1e-4 or 1e-5 too), and the solver takes
# 85-100 ms to build (a fresh `jumpcli plan backflip` takes 0.47 s with one). It is not kept in the user cache
# either: CasADi serialises it to 7.6 MB, read back in ~240 ms. Nor does a predicted first pose save the re-pose
# unless it has the answer's COM and attitude both: posed at the backflip's final solution, its first solve is its
# only one (17 iterations); at that solution's COM (x and z) alone, or its height and attitude, 31-32. Rows to first
# order in the NLP's COM about the reference's pose (bilinear in the COM and the force) took 27 + 19 + 15. Exact rows
# (each joint's moment of the foot force, the knee placed from the hip-to-foot distance) solve the backflip once, in
# 20 iterations, but their Hessian is 6 times as costly to evaluate: 37 ms against 27 for the backflip, 7.8 against
# 4.8 for spin180 (one run), and building the NLP and its solver takes 0.9-1.0 s against 0.2-0.3 s.
# Each of these also moves the backflip's optimum (objective 47.65-47.89 against 47.64), as TORQUE_TOLERANCE allows.
# A COM height guess scaled down to the liftoff within reach keeps the optimum and saves 3 (29); it costs a barrel roll
# one, so only a pitch flip's first solve starts from it (_Problem._flip_height_guess).
TORQUE_TOLERANCE: float = 0.02
TORQUE_PASSES: int = 3
# The force guess's floor on each f_z, a fraction of f_max (_Problem._force_guess). A forward jump's reference
# pitches the trunk with its front feet's push nearly off: the least change of the even split asks for f_z below
# zero there, and a floor that holds it up misses that pitch (at 5 %, platform_jump's and gap_jump's first intervals
# broke the pitch rate's dynamics by 0.24 and 0.45 rad/s; their solves' first iterations went to finding it). The
# rule: of 5, 3, 2, 1.5 and 1 %, the lowest that costs the paper study's 40 forward jumps no iteration (mean 7.65
# at 5, 3 and 2 %; 7.70 at 1.5 %, 7.83 at 1 % and at fatrop's bound push, 1.1 N). At 2 %:
# platform_jump 9 -> 8 iterations, gap_jump 9 -> 8, the other bundled static motions the same; the generalisation
# suite's 64 plans 21.59 -> 21.44 (mean).
FORCE_GUESS_FLOOR: float = 0.02
# A running takeoff keeps this fraction of each hip-pitch (thigh) joint's torque limit in reserve for the tracking
# controller; the abduction and knee joints keep their whole limits. In a bound's last stance the hind pair pushes
# alone, and its thighs carry the push along the run at their limit. The tracked robot needed more there than the
# plan's statics at its pose: the inverse dynamics (the legs' own inertia) 3-5 % over J^T f, the feedback more,
# and VBOC's torque rows held the thighs at their limit. On a Go1 bound at 0.6 m/s over a 0.39 m gap the
# takeoff lost 0.17 m/s up and 0.09 m/s forward and landed 0.22 m short. Measured on the Go1's bounds of a
# fresh draw (seed 5150, five cases): 10.4 % mean landing error kept the whole limit, 2.4 % with a tenth kept
# at the thighs (as the abduction range's reserve, ABDUCTION_RESERVE_FRACTION); on three of them 11.2 % against
# 4.7 % with 5 % kept at every joint.
# Not at the knees: with a tenth kept there too, the Mini Cheetah's trot over the bundled hurdle (its plan binds
# at a hind knee) came down on the hurdle. Static takeoffs keep their joints' inertial torque instead
# (MAX_INERTIAL_RESERVE).
RUNNING_HIP_TORQUE_RESERVE: float = 0.1
# A static takeoff's torque rows keep each joint's inertial torque at the posed motion in reserve
# (_Problem._joint_reserve: its reflected inertia, measured, times its acceleration between the posed knots), posed
# at the reference, then at the first solution, and held there while the rows' statics are posed again (at the
# solution while it needs more than TORQUE_TOLERANCE over a limit). The legs' acceleration changes little after the
# first solution (the Mini Cheetah's backflip: 0.125 and 0.122 of its front knees' limit at its first and second),
# but each re-posed reserve moved the solution again and asked for a third solve (its plan 32 -> 47 iterations,
# 33 held). The Go1's backflip still takes a third (31 -> 66: its first solution moves 1.30 of a knee's limit
# from the reference's pose, its second still needs 1.10 at its own), its barrel roll 34 -> 54.
# The rows hold J^T f; the tracking controller's inverse dynamics asks the legs' own dynamics on top, mostly the
# knee's reflected inertia times its acceleration where a push ends, and the motors' clip cut it: an A1-class
# robot's backflip (knees of 33.5 N m, planned at 33.3 by J^T f) was asked 38-44 N m, 51 takeoff ticks
# saturated, lifted off 0.18 m/s slow and did not land upright; with the reserve it lifts off 0.057 m/s slow
# (17 ticks) and lands. The Mini Cheetah's bundled backflip planned 1.126 of its front knees' limits counting
# their inertial torque (MuJoCo's statics and mass matrix at the plan's knots), 1.027 with the reserve.
# At most this fraction of a limit: a guard that keeps every row feasible whatever the posed motion; the most
# seen (the bundled static motions on both bundled robots, the A1's backflip) is 0.27, the A1's knees.
MAX_INERTIAL_RESERVE: float = 0.5
# Per joint (leg-major: abduction, hip, knee), the share of its limit a running takeoff's torque rows allow.
_RUNNING_TORQUE_SHARE = np.tile([1.0, 1.0 - RUNNING_HIP_TORQUE_RESERVE, 1.0], N_FEET)
# The liftoff state must reach the touchdown height: keeps sqrt() in the landing term smooth.
_MIN_FLIGHT_DISC: float = 0.05
# The lean rows keep each abduction joint this fraction of its travel (from its stand angle, each way) inside its
# range: the reserve the first-order model of their turn needs (_abduction_travel_rad).
ABDUCTION_RESERVE_FRACTION: float = 0.1

# The user-cache kind of a built NLP's expression graph (see _nlp_cache_key).
NLP_CACHE_KIND: str = "nlp"
# The code a built NLP follows from (its source is part of the cache key: an edit builds again): the
# planning stage (this module, the SRB model, the rotations, the motion's weights) and the robot's rules.
_PKG = Path(__file__).resolve().parents[1]
_NLP_CODE_DIRS: tuple[Path, ...] = (_PKG / "plan", _PKG / "robots")
_NLP_CODE_FILES: tuple[Path, ...] = (_PKG / "constants.py", _PKG / "cache.py")
# A built NLP's graph: the Function (x, p) -> (f, g), the fixed knots' Function of p, where each variable
# sits in x (var_index) and each constraint row's kind.
_Graph = tuple[ca.Function, ca.Function, dict[tuple, slice], list[str]]


@dataclass(frozen=True)
class StanceSegment:
    """One stance phase of one foot: intervals ``[k_start, k_end)``; ``fixed`` if down at t = 0."""

    foot: int
    k_start: int
    k_end: int
    fixed: bool


@dataclass(frozen=True, eq=False)
class TrajOptSolution:
    """The optimised takeoff.

    Attributes:
        X: (N, 12) SRB states at the knots (world p, v; Euler Theta; body w).
        forces_world_n: (K, 4, 3) ground forces per interval, zero in swing.
        feet_world_m: (K, 4, 3) foot positions per interval: the stance foothold; in swing,
            the foothold of the foot's next stance (after its last one: that one's).
        status: IPOPT's return status; success: whether it converged.
        iterations, solve_time_ms (the solver call alone), build_time_ms (building the
        NLP and solver in this process; 0 when the cached one was reused), objective.
        knee_folded: the knee rule's first pass was dropped (:meth:`_Problem.solve`: its flight would come down
            lower over the terrain): a knee folds below the ground at a touchdown, as the first solve planned it.
    """

    X: np.ndarray
    forces_world_n: np.ndarray
    feet_world_m: np.ndarray
    status: str
    success: bool
    iterations: int
    solve_time_ms: float
    build_time_ms: float
    objective: float
    solver: str
    knee_folded: bool = False


def knee_clear_offset_m(robot: RobotParams, foot: int, hip_height_m: float) -> float:
    """How far (m) foot ``foot`` may stand from under its hip, toward the side its knee does not point, with the
    hip ``hip_height_m`` above the ground under the foot and the knee joint no lower than that ground (inf: any).

    In the leg's plane (thigh ``l1``, shank ``l2`` to the foot sphere's centre, ``r`` above the ground): the knee
    is at the ground's height when it is ``sqrt(l1^2 - H^2)`` from under the hip on its own side and the shank
    rises the sphere's radius to the foot centre, the foot ``sqrt(l2^2 - r^2) - sqrt(l1^2 - H^2)`` past the hip on
    the other side; a foot further out folds the knee lower (a Go1's hind foot 0.18 m ahead of a hip 0.14 m up
    puts its knee 5 cm under the ground, and the shank strikes it as the leg swings there).
    """
    l1 = float(robot.thigh_length_m[foot])
    l2 = float(robot.shank_length_m[foot])
    r = float(robot.foot_radius_m)
    H = float(hip_height_m)
    if H >= l1:
        return math.inf
    return math.sqrt(max(l2 * l2 - r * r, 0.0)) - math.sqrt(l1 * l1 - H * H)


def stance_segments(contacts: np.ndarray) -> tuple[StanceSegment, ...]:
    """Split a (K, 4) bool schedule into per-foot stance phases."""
    segs: list[StanceSegment] = []
    K = contacts.shape[0]
    for i in range(contacts.shape[1]):
        k = 0
        while k < K:
            if contacts[k, i]:
                start = k
                while k < K and contacts[k, i]:
                    k += 1
                segs.append(StanceSegment(foot=i, k_start=start, k_end=k, fixed=start == 0))
            else:
                k += 1
    return tuple(segs)


def _lean(e_body: Any) -> Any:
    """A leg's sideways lean ``atan2(e_y, -e_z)`` (rad, about the body's x) from its hip-to-foot vector ``e_body``
    (body frame; CasADi or NumPy)."""
    return ca.atan2(e_body[1], -e_body[2]) if isinstance(e_body, ca.SX) else math.atan2(float(e_body[1]), float(-e_body[2]))


def _trunk_lean(e_body: Any, hip_body: np.ndarray, yaw_lag: Any) -> Any:
    """A leg's sideways lean (:func:`_lean`) in the trunk's frame, which is turned by ``yaw_lag`` (rad, about the
    body's z: :func:`attitude_lag_rad` of the yaw rate) ahead of the single rigid body's: ``e_body`` the COM-to-foot
    vector in the body's frame, ``hip_body`` the hip's place (body frame, from the COM; CasADi or NumPy).

    With the feet planted, a trunk turned about its vertical carries its hips sideways over the feet, the front and
    the hind pair opposite ways (about 0.8 rad of lean per radian of yaw for a Go1's legs, hip x over hip height):
    a Go1's spin of 188 deg 0.24 m away had its trunk 6 deg of yaw ahead of its plan's attitude 0.04 s before
    liftoff and its front legs' abduction joints 4-10 deg beyond what the plan's attitude made of their lean, on
    their way to the stops. Seen in the turned frame, the bound binds earlier in a fast spin: a Go1's 180 deg spin
    off an 11 cm box, which rolled at 6 rad/s before liftoff and fell after its touchdown, lands 2.5 % off."""
    sym = isinstance(e_body, ca.SX)
    c, s = (ca.cos(yaw_lag), ca.sin(yaw_lag)) if sym else (math.cos(float(yaw_lag)), math.sin(float(yaw_lag)))
    # In the trunk's frame (the body's turned by the lag about z) a body-frame vector is R_z(lag)^T e; the lean
    # reads only its y and z.
    y_trunk = c * e_body[1] - s * e_body[0] - hip_body[1]
    z_trunk = e_body[2] - hip_body[2]
    return ca.atan2(y_trunk, -z_trunk) if sym else math.atan2(float(y_trunk), float(-z_trunk))


def _trunk_roll(feet: list[int], leans: list[Any], robot: RobotParams, roll: Any = 0.0, lag: Any = 0.0) -> Any:
    """The trunk's roll beyond the single rigid body's (rad, about the body's x) as the legs ``feet``, down together at
    one knot, lean by ``leans``, the body rolled by ``roll`` from level and its attitude ``lag`` behind the robot's
    (:func:`attitude_lag_rad`): each leg's lean less its abduction joint's turn (:func:`_abduction_turns`), mean over
    those legs: against the legs' mean lean, with the roll."""
    turns = _abduction_turns(feet, leans, robot, roll, lag)
    return sum(lean - turn for lean, turn in zip(leans, turns)) / len(leans)


def _roll_x(angle: Any) -> Any:
    """The rotation by ``angle`` about x (CasADi for a CasADi angle, else NumPy)."""
    if isinstance(angle, ca.SX):
        c, s = ca.cos(angle), ca.sin(angle)
        return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _abduction_turns(feet: list[int], leans: list[Any], robot: RobotParams, roll: Any = 0.0,
                     lag: Any = 0.0) -> list[Any]:
    """How far (rad, from the stand angle, in the sense of its leg's lean) the abduction joint of each of the legs
    ``feet`` turns, down together at one knot, leaning by ``leans`` (rad), the body rolled by ``roll`` (rad, about
    its x, from level) and its attitude ``lag`` (rad) behind the robot's: ``lean_i + gain_i * mean(leans)``
    (:attr:`jumpcli.robots.params.RobotParams.stance_abduction_model`) plus ``extra_i * roll + full_i * lag``
    (:attr:`jumpcli.robots.params.RobotParams.stance_roll_abduction`, when the robot has it)."""
    gain, _ = robot.stance_abduction_model
    mean = sum(leans) / len(leans)
    turns = [lean + float(gain[i]) * mean for i, lean in zip(feet, leans)]
    rolled = robot.stance_roll_abduction
    if rolled is None:
        return turns
    extra, full = rolled
    return [turn + float(extra[i]) * roll + float(full[i]) * lag for i, turn in zip(feet, turns)]


def _abduction_travel_rad(robot: RobotParams) -> np.ndarray:
    """(4, 2) how far (rad, from its stand angle, in the sense of its leg's lean) each abduction joint may turn in a
    plan's stance: its travel to either end of its range (:attr:`RobotParams.stance_abduction_model`) less
    :data:`ABDUCTION_RESERVE_FRACTION` of it (a Go1's 49.4 deg each way, 44.5 planned).

    The turn the rows bound is the first-order model's (the lean's and the roll's gains measured at the stand pose),
    and the joints of the tracked robot go beyond it where the legs lean most, at liftoff: a Go1's yaw spins with
    travel and its barrel rolls with sideways travel, planned with their joints on the bound, turned them 2-4 deg
    past it in the push's last interval, into the stops (the stops then carried the trunk's roll through the feet,
    and of 14 Go1 yaw spins of 90-270 deg with 0.3-0.67 m of travel and barrel rolls with 0.2-0.3 m, 6 fell after
    touchdown; planned a tenth inside, none, and the 40-jump study's lateral jumps land closer, 1.90 % against
    2.06 %). A tenth of the travel covers that error with room; a robot whose joints stay well inside their range
    (every Mini Cheetah plan, 40 deg inside at the most) is planned as it was."""
    _, travel = robot.stance_abduction_model
    return travel * (1.0 - ABDUCTION_RESERVE_FRACTION)


def _abduction_rows(feet: list[int], leans: list[Any], robot: RobotParams, roll: Any = 0.0, lag: Any = 0.0) -> Any:
    """The rows ``<= 0`` that keep the abduction joints of the legs ``feet`` (down together at one knot, leaning by
    ``leans``, rad, the body rolled by ``roll`` with its attitude ``lag`` behind) within their planned travel
    (:func:`_abduction_turns`, :func:`_abduction_travel_rad`). CasADi rows for CasADi leans, else an array."""
    travel = _abduction_travel_rad(robot)
    rows = []
    for i, turn in zip(feet, _abduction_turns(feet, leans, robot, roll, lag)):
        rows += [turn - float(travel[i, 1]), float(travel[i, 0]) - turn]
    return ca.vertcat(*rows) if isinstance(sum(leans), ca.SX) else np.array(rows)


def _body_roll(R: Any) -> Any:
    """The body's roll about its own x from level (rad): ``atan2(R_zy, R_zz)`` of its body-to-world rotation ``R``
    (CasADi or NumPy; a stance's attitude, within a quarter turn of pitch from level)."""
    return ca.atan2(R[2, 1], R[2, 2]) if isinstance(R, ca.SX) else math.atan2(float(R[2, 1]), float(R[2, 2]))


def attitude_lag_rad(omega_x_radps: Any, omega0_x_radps: Any, dt_s: Any) -> Any:
    """How far (rad, about the body's x) the NLP's attitude at a knot trails the robot's: the attitude takes
    forward-Euler steps (:func:`jumpcli.plan.srb.srb_step_sym`), each turning by its interval's first angular
    velocity, while the robot turns through every value between (the tracked angular velocity, interpolated), so
    it is ahead by half of each interval's change: ``dt / 2 (omega_x - omega0_x)`` at a knot of roll rate
    ``omega_x`` after intervals of ``dt_s`` from one of ``omega0_x`` (rad/s; for intervals of unequal length, the
    last one's). A barrel roll's liftoff at 11 rad/s is 6 deg further over than its plan's attitude says."""
    return 0.5 * dt_s * (omega_x_radps - omega0_x_radps)


def flip_reach_lift_m(ref: Reference, robot: RobotParams, omega_y_radps: float | None = None) -> np.ndarray:
    """(4,) per leg how far (m) its reach bound stays short of ``l_max`` in the takeoff of ``ref``: in a pitch flip
    (rotation about the body's y) whose extending legs' thighs turn against its spin (the leg's ``knee_branch``
    the spin's sign: knees pointing backwards in a front flip), a leg whose hip the pitch lifts keeps it short by
    that lift, ``-x_hip * phi`` with ``phi`` :data:`FLIP_REACH_INTERVALS` intervals' turn (the last of ``ref``'s)
    at the liftoff pitch rate ``omega_y_radps`` (rad/s, about the body's y; None: the reference's); every other
    leg, motion or robot without leg kinematics: 0."""
    out = np.zeros(N_FEET)
    ax, ay, az = (abs(float(a)) for a in ref.axis_body)
    # (Per replan of a flip too: plain floats, a few microseconds.)
    if ref.angle_total_rad == 0.0 or not (ay > ax and ay >= az) or robot.legs is None:
        return out
    h = float(ref.t_knots_s[-1] - ref.t_knots_s[-2])
    phi = FLIP_REACH_INTERVALS * h * float(ref.x_ref[-1, 10] if omega_y_radps is None else omega_y_radps)
    for i in range(N_FEET):
        lift = -phi * float(robot.hip_pos_body_m[i, 0])
        if phi * float(robot.legs.knee_branch[i]) > 0.0 and lift > 0.0:
            out[i] = lift
    return out


def _reach_knots(contacts: np.ndarray) -> list[tuple[int, list[tuple[int, int]]]]:
    """The knots whose leg reach the NLP bounds for the schedule ``contacts`` (K, 4), each with its legs (foot, the
    interval of its stance phase there): at knot k the feet down in interval k and those whose stance ended with
    interval k - 1, but at the first knot with a foot down (``k_s``) not those down from t = 0, and at the last knot
    the feet down in the last interval (:meth:`_Problem._graph`'s ``reach`` calls)."""
    c = np.asarray(contacts, dtype=bool)
    K = c.shape[0]
    k_s = int(np.flatnonzero(c.any(axis=1))[0])
    out = []
    for k in range(k_s, K):
        feet = [(i, k) for i in range(N_FEET) if c[k, i]]
        if k > 0:
            feet += [(i, k - 1) for i in range(N_FEET) if c[k - 1, i] and not c[k, i]]
        if k == k_s:
            feet = [(i, kk) for i, kk in feet if not c[:kk + 1, i].all()]     # down since t = 0: fixed
        out.append((k, feet))
    out.append((K, [(i, K - 1) for i in range(N_FEET) if c[K - 1, i]]))
    return [(k, feet) for k, feet in out if feet]


@lru_cache(maxsize=64)
def _reach_pairs(contacts_bytes: bytes, K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_reach_knots` of the schedule ``contacts_bytes`` ((K, 4) bool) as flat index arrays, one entry per
    (knot, leg) pair in its order: the knot j, the foot i and its stance interval k there (each (P,)), and each
    pair's knot as a group number (P,) (0, 1, ... over the knots listed). Cached: a plan's schedule is one of a few."""
    pairs = [(j, i, k, n) for n, (j, feet) in enumerate(_reach_knots(np.frombuffer(contacts_bytes, dtype=bool)
                                                                      .reshape(K, N_FEET))) for i, k in feet]
    j, i, k, n = (np.array(col, dtype=int) for col in (zip(*pairs) if pairs else ((), (), (), ())))
    for a in (j, i, k, n):
        a.setflags(write=False)
    return j, i, k, n


def abduction_excess_rad(X: np.ndarray, feet_world_m: np.ndarray, contacts: np.ndarray, seq: str,
                         robot: RobotParams, dt_s: np.ndarray) -> float:
    """How far (rad) the takeoff of SRB states ``X`` (N, 12) and footholds ``feet_world_m`` (K, 4, 3) on the schedule
    ``contacts`` (K, 4; Euler sequence ``seq``; intervals of ``dt_s`` (K,), s) turns a stance leg's abduction joint
    beyond its range as it leans its legs and rolls over them (:func:`_abduction_turns`), at the knots where the
    reach is bounded: the largest abduction row of the ``lean`` rows (negative: the least margin; 0 without the
    model).

    Every (knot, leg) pair at once (:func:`_reach_pairs`): the formulas of :func:`_trunk_lean`, :func:`_body_roll`
    and :func:`_abduction_turns` on arrays, each knot's mean lean summed over its legs in their order. Called on
    every plan (its answer decides the second solve), where a loop over the knots in plain floats cost ~0.6 ms."""
    model = robot.stance_abduction_model
    if model is None:
        return 0.0
    gain, _ = model
    travel = _abduction_travel_rad(robot)
    contacts = np.ascontiguousarray(contacts, dtype=bool)
    K = contacts.shape[0]
    j, i, k, n = _reach_pairs(contacts.tobytes(), K)
    R = rotation_matrices(seq, X[:, 3:6])
    h = np.broadcast_to(np.asarray(dt_s, dtype=float), (K,))[np.maximum(j - 1, 0)]
    Rj = R[j]
    # The COM-to-foot vector in the body frame (row vector times R), then the lean in the trunk's frame turned by the
    # yaw lag (_trunk_lean).
    e = np.matmul((feet_world_m[k, i] - X[j, 0:3])[:, None, :], Rj)[:, 0, :]
    yaw_lag = attitude_lag_rad(X[j, 11], X[0, 11], h)
    c, s = np.cos(yaw_lag), np.sin(yaw_lag)
    hip = robot.hip_pos_body_m[i]
    leans = np.arctan2(c * e[:, 1] - s * e[:, 0] - hip[:, 1], -(e[:, 2] - hip[:, 2]))
    counts = np.bincount(n)
    turns = leans + gain[i] * (np.bincount(n, weights=leans) / counts)[n]
    rolled = robot.stance_roll_abduction
    if rolled is not None:
        extra, full = rolled
        roll = np.arctan2(Rj[:, 2, 1], Rj[:, 2, 2])
        turns = turns + extra[i] * roll + full[i] * attitude_lag_rad(X[j, 9], X[0, 9], h)
    worst = float(np.max(np.maximum(turns - travel[i, 1], travel[i, 0] - turns), initial=-math.inf))
    return worst if math.isfinite(worst) else 0.0


def abduction_bound_binds(X: np.ndarray, feet_world_m: np.ndarray, contacts: np.ndarray, seq: str,
                          robot: RobotParams, dt_s: np.ndarray) -> bool:
    """Whether a takeoff (as :func:`abduction_excess_rad` takes it) turns an abduction joint to its range, to within
    the solver's acceptable level (:data:`ACCEPTABLE_TOL`): a plan made with the trunk-roll model posed, whose
    replans then pose it too (:func:`remaining_problem`'s ``lean``); a plan well within it (every Mini Cheetah plan)
    is replanned without it."""
    return robot.stance_abduction_model is not None and abduction_excess_rad(X, feet_world_m, contacts, seq,
                                                                             robot, dt_s) > -ACCEPTABLE_TOL


def _lstsq_gufunc():
    """``lstsq(A, b)`` -> (x, rank) for stacks A (G, m, n), b (G, m, 1): :func:`numpy.linalg.lstsq` (rcond None) of
    each matrix, the LAPACK gufunc behind it called once for the stack when this numpy has it where numpy 1.26-2.x
    keep it (the same gelsd per matrix, so the same result to the bit, without the wrapper's ~20 us a call), else the
    wrapper matrix by matrix. An SVD that does not converge raises LinAlgError, as the wrapper does."""
    gufunc = getattr(getattr(np.linalg, "_umath_linalg", None), "lstsq", None)

    def by_matrix(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = [np.linalg.lstsq(a, v, rcond=None) for a, v in zip(A, b)]
        return np.array([o[0] for o in out]).reshape(b.shape[0], A.shape[2], 1), np.array([o[2] for o in out])

    def not_converged(*_: object) -> None:
        raise np.linalg.LinAlgError("SVD did not converge in Linear Least Squares")

    def stacked(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        with np.errstate(call=not_converged, invalid="call", over="ignore", divide="ignore", under="ignore"):
            x, _, rank, _ = gufunc(A, b, np.finfo(float).eps * max(A.shape[1:]), signature="ddd->ddid")
        return x, rank

    return by_matrix if gufunc is None else stacked


_lstsq = _lstsq_gufunc()


class _Problem:
    """A built NLP for one structure, and the maps from its vector w to named quantities.

    The knots before the first touchdown are not variables: X_0 is the measured state and
    a flight from it is ballistic, so the states up to the first interval with a foot down
    (``k_s``) are expressions of the parameters. The NLP is then laid out stage by stage,
    ``w = [u_ks, z_ks+1, u_ks+1, ..., z_K]``, with each stage's constraints after its
    gap-closing constraint ``z_{k+1} - F(z_k, u_k) = 0``: the optimal-control structure
    fatrop exploits (IPOPT does not mind). ``u_k`` holds the forces of the feet down in
    interval k, in units of a quarter of the robot's weight, and the (x, y) of each free
    foothold whose stance starts at k. The stage state ``z_j`` (13 + 2 S_j) is the SRB
    state, the rotation accumulated about the motion's axis (so the landing term needs
    only z_K) and the S_j free footholds still needed at knot j (a foothold is carried
    from the knot after its stance starts to the knot its stance ends, where its leg
    reach is bounded last). Keeping the stages this small is what makes fatrop fast.

    The expression graph (:meth:`_graph`) is read from the user cache when a process built this structure
    before (``from_cache`` True) and built and stored otherwise; either way nlpsol gets the same Function,
    so the solver and its solutions are the same bit for bit. ``build_time_ms`` covers both.
    """

    def __init__(self, K: int, dt: float | None, contacts_bytes: bytes, seq: str, weights: CostWeights,
                 robot: RobotParams, solver: str, max_iter: int, lean: bool = False) -> None:
        t0 = time.perf_counter()
        # lean: the trunk's roll against the legs' lean modelled (rows "lean": the abduction joints in range, the
        # reach from the rolled trunk's hips; see _solve_with).
        self.lean = lean and robot.stance_abduction_model is not None
        # dt None: each interval's length is a parameter (``dt_s`` of :meth:`solve`), so that one built NLP
        # serves every horizon of this structure (a replan's shrinking horizon, :func:`solve_remaining`).
        contacts = np.frombuffer(contacts_bytes, dtype=bool).reshape(K, N_FEET)
        if not contacts.any():
            raise InputError("contacts: the takeoff has no interval with a foot down")
        self.K, self.dt, self.contacts, self.seq = K, dt, contacts, seq
        self.segments = stance_segments(contacts)
        self.f_scale = robot.weight_n / N_FEET
        self.hip_z_body = robot.hip_pos_body_m[:, 2].copy()
        self.min_hip_height_m = robot.min_hip_height_m
        # The first interval with a foot down: knots 0..k_s are fixed by X_0 (a ballistic flight).
        self.k_s = int(np.flatnonzero(contacts.any(axis=1))[0])
        # Each stance foot's joint-torque statics at each interval (see _torque_maps): 3 x 3, row-major.
        self.torque_pairs = [(k, i) for k in range(K) for i in range(N_FEET) if contacts[k, i]]
        self.variable_dt = dt is None
        seg_of = {}
        for s_idx, seg in enumerate(self.segments):
            for k in range(seg.k_start, seg.k_end):
                seg_of[(k, seg.foot)] = s_idx
        free = [s_idx for s_idx, seg in enumerate(self.segments) if not seg.fixed]
        # Free footholds carried in the state at knot j: stance started before j, ends at j or later.
        self.carried = [[s for s in free if self.segments[s].k_start < j <= self.segments[s].k_end] for j in range(K + 1)]
        self._seg_of = seg_of
        self.l_max_sq = [float(robot.leg_reach_max_m[i]) ** 2 for i in range(N_FEET)]
        self.hip_body = robot.hip_pos_body_m.copy()
        self.inertia = np.asarray(robot.inertia_body_kgm2, dtype=float).copy()
        self.robot = robot
        self.solver_name = solver
        self.max_iter = max_iter
        S = len(self.segments)
        self.n_p = (STATE_DIM * (K + 2) + 3 * N_FEET * K + 3 * S + 1 + 3 + 1 + 3 + 9 + S + 1
                    + (K if dt is None else 0) + 9 * len(self.torque_pairs))

        # The NLP's expression graph from the user cache if a process built this structure before (the key
        # covers everything it follows from: _nlp_cache_key), else built here and stored.
        key = _nlp_cache_key(K, dt, contacts_bytes, seq, weights, robot, solver, max_iter, self.lean)
        graph = self._cached_graph(key)
        self.from_cache = graph is not None
        if graph is None:
            graph = self._graph(weights, free)
            _store_graph(key, graph)
        nlp, self.fixed_fn, self.var_index, kinds = graph
        self.n_w = int(nlp.size1_in(0))
        self._index_arrays()
        self.g_kind_arr = np.array(kinds)
        # Rows are g <= 0 but for the dynamics (g = 0) and the joint torques (-1 <= g <= 1: one row a joint,
        # both of its limits on one slack).
        torque = self.g_kind_arr == "torque"
        self.lbg = np.where(self.g_kind_arr == "dynamics", 0.0, np.where(torque, -1.0, -np.inf))
        self.ubg = np.where(torque, 1.0, 0.0)
        # The same bounds as CasADi matrices, converted once: CasADi converts a NumPy argument element by element
        # (~0.12 us each, ~65 us for a takeoff's 541 rows) at every solver call.
        self._lbg_dm, self._ubg_dm = ca.DM(self.lbg), ca.DM(self.ubg)
        opts = solver_options(solver, max_iter, remaining=dt is None)
        if solver == "fatrop":
            opts["equality"] = [bool(k == "dynamics") for k in kinds]
        self.solver = ca.nlpsol("takeoff", solver, nlp, opts)
        # The solver of a solve started from a solution: for a whole takeoff with footholds to choose a second one,
        # its slacks started WARM_BOUND_PUSH inside their bounds; else the same.
        self.warm_solver = self.solver
        if solver == "fatrop" and dt is not None and free:
            warm_opts = dict(opts, fatrop=solver_options(solver, max_iter, warm=True)["fatrop"])
            self.warm_solver = ca.nlpsol("takeoff_warm", solver, nlp, warm_opts)
        self.build_time_ms = (time.perf_counter() - t0) * 1e3
        self.calls = 0

    def _index_arrays(self) -> None:
        """Where :meth:`solve` reads and writes w, as index arrays (``var_index``'s slices, gathered once): each
        torque pair's force (``_pair_k``, ``_pair_i`` (P,), ``_force_w`` (P, 3); every pair's interval has its
        feet's forces as variables), the free knots' SRB states (``_z_w`` (K - k_s, 12)), and, per interval and
        foot, the knot whose foothold the plan gives it (``_feet_src`` (K, 4): its own in stance; in swing, its
        next stance's, else its last one's; its own if it never stands)."""
        pairs = np.array(self.torque_pairs, dtype=int).reshape(-1, 2)
        self._pair_k, self._pair_i = pairs[:, 0], pairs[:, 1]
        self._stance_knots = np.unique(self._pair_k)
        self._force_w = np.array([np.arange(self.var_index[("f", k, i)].start, self.var_index[("f", k, i)].stop)
                                  for k, i in self.torque_pairs], dtype=int).reshape(-1, 3)
        self._z_w = np.array([np.arange(self.var_index[("z", k)].start, self.var_index[("z", k)].start + STATE_DIM)
                              for k in range(self.k_s + 1, self.K + 1)], dtype=int).reshape(-1, STATE_DIM)
        # Each free foothold carried in a knot's state (``carried``): where its (x, y) sits in w (M, 2), whose it is (M,).
        carried = [(self.var_index[("z", k)].start + STATE_DIM + 1 + 2 * c, s_idx)
                   for k in range(self.k_s + 1, self.K + 1) for c, s_idx in enumerate(self.carried[k])]
        self._carried_w = np.array([(i, i + 1) for i, _ in carried], dtype=int).reshape(-1, 2)
        self._carried_seg = np.array([s_idx for _, s_idx in carried], dtype=int)
        src = np.repeat(np.arange(self.K)[:, None], N_FEET, axis=1)
        for i in range(N_FEET):
            down = np.flatnonzero(self.contacts[:, i])
            for k in np.flatnonzero(~self.contacts[:, i]) if down.size else ():
                later = down[down > k]
                src[k, i] = later[0] if later.size else down[down < k][-1]
        self._feet_src = src
        # Per interval, each foot's stance phase (-1 in swing), for the torque maps' leg poses.
        self._knot_seg = np.array([[self._seg_of.get((k, f), -1) for f in range(N_FEET)] for k in range(self.K)],
                                  dtype=int).reshape(self.K, N_FEET)
        # Per knot (K + 1), each foot's stance phase there: its interval's, or the one that ends at the knot (its
        # foot still on the foothold); -1 in swing. The legs' motion the inertial reserve reads (_joint_reserve).
        self._knot_seg_ext = np.full((self.K + 1, N_FEET), -1, dtype=int)
        self._knot_seg_ext[:self.K] = self._knot_seg
        for s_idx, seg in enumerate(self.segments):
            self._knot_seg_ext[seg.k_end, seg.foot] = s_idx
        # The force guess's intervals (those with three or more feet down), grouped by how many: per group the
        # intervals (G,) and their feet down (G, n), in the feet's order.
        down = self._knot_seg >= 0
        self._guess_groups = [(ks, np.array([np.flatnonzero(down[k]) for k in ks], dtype=int).reshape(ks.size, n))
                              for n in range(3, N_FEET + 1) for ks in [np.flatnonzero(down.sum(axis=1) == n)] if ks.size]

    def _cached_graph(self, key: str) -> _Graph | None:
        """The graph stored under ``key`` (:func:`_store_graph`) if there is one and it fits this structure's
        layout, else None (a malformed entry is rebuilt and rewritten)."""
        entry = cache.load_blob(NLP_CACHE_KIND, key)
        if entry is None:
            return None
        try:
            graph = _graph_from_entry(*entry)
        except (RuntimeError, ValueError, TypeError, KeyError, IndexError, zlib.error):
            return None         # RuntimeError: CasADi could not read it
        nlp, fixed_fn, var_index, kinds = graph
        n_w = nlp.size1_in(0) if nlp.n_in() == 2 else -1
        fits = (nlp.name_in() == ["x", "p"] and nlp.name_out() == ["f", "g"] and nlp.size1_in(1) == self.n_p
                and nlp.size1_out(0) == 1 and nlp.size1_out(1) == len(kinds)
                and fixed_fn.n_in() == 1 and fixed_fn.size1_in(0) == self.n_p and fixed_fn.n_out() == 1
                and fixed_fn.size_out(0) == (STATE_DIM, self.k_s + 1)
                and all(0 <= sl.start < sl.stop <= n_w for sl in var_index.values())
                and all(("z", k) in var_index for k in range(self.k_s + 1, self.K + 1)))
        return graph if fits else None

    def _graph(self, weights: CostWeights, free: list[int]) -> _Graph:
        """Build the NLP's expression graph: the Function (w, p) -> (J, g), the fixed knots' Function of p,
        the layout of w (``var_index``) and the kind of each constraint row (see the class docstring)."""
        K, dt, contacts, seq, robot = self.K, self.dt, self.contacts, self.seq, self.robot
        k_s, seg_of, carried = self.k_s, self._seg_of, self.carried

        # Parameters.
        x0 = ca.SX.sym("x0", STATE_DIM)
        x_ref = ca.SX.sym("x_ref", STATE_DIM, K + 1)
        f_ref = ca.SX.sym("f_ref", 3 * N_FEET, K)
        seg_pos = ca.SX.sym("seg_pos", 3, len(self.segments))  # fixed: full position; free: ref xy + patch z
        seg_reach_sq = ca.SX.sym("seg_reach_sq", len(self.segments))  # squared reach bound per stance phase
        mu = ca.SX.sym("mu")
        target = ca.SX.sym("target", 3)
        theta_total = ca.SX.sym("theta_total")
        axis = ca.SX.sym("axis", 3)
        R_td_target = ca.SX.sym("R_td_target", 3, 3)   # the attitude the landing asks for (see _landing_attitude)
        torque_map = ca.SX.sym("torque_map", 9 * len(self.torque_pairs))
        # The robot's mass as a multiple of the model's (1: the model; a replan's estimate of the robot it
        # tracks: jumpcli.control.replan.MassScaleEstimator), so that one built NLP serves every estimate.
        mass_scale = ca.SX.sym("mass_scale")
        dt_k = ca.SX.sym("dt", K) if dt is None else None
        p = ca.vertcat(x0, ca.vec(x_ref), ca.vec(f_ref), ca.vec(seg_pos), mu, target, theta_total, axis,
                       ca.vec(R_td_target), seg_reach_sq, mass_scale, *([dt_k] if dt_k is not None else []),
                       torque_map)
        pair_index = {pair: n for n, pair in enumerate(self.torque_pairs)}

        w: list[ca.SX] = []
        var_index: dict[tuple, slice] = {}
        n_w = 0

        def new(key: tuple, n: int) -> ca.SX:
            nonlocal n_w
            v = ca.SX.sym("_".join(map(str, key)), n)
            var_index[key] = slice(n_w, n_w + n)
            n_w += n
            w.append(v)
            return v

        g: list[ca.SX] = []
        kinds: list[str] = []

        def add_g(expr: ca.SX, kind: str) -> None:
            g.append(expr)
            kinds.extend([kind] * int(expr.numel()))

        Wx = np.repeat([weights.pos, weights.rot, weights.vel, weights.omega], 3)
        Wn = np.repeat([weights.terminal_pos, weights.terminal_rot, weights.terminal_vel, weights.terminal_omega], 3)
        hips = [ca.DM(robot.hip_pos_body_m[i]) for i in range(N_FEET)]
        hip_sq = [float(robot.hip_pos_body_m[i] @ robot.hip_pos_body_m[i]) for i in range(N_FEET)]

        # Where each free foothold is found at knot j: in u_j where its stance starts, else in z_j.
        foot_at: dict[tuple[int, int], ca.SX] = {}

        def foot_pos(j: int, s_idx: int) -> ca.SX:
            if self.segments[s_idx].fixed:
                return seg_pos[:, s_idx]
            return ca.vertcat(foot_at[(j, s_idx)], seg_pos[2, s_idx])

        def reach(z: ca.SX, j: int, feet_segs: list[tuple[int, int]]) -> None:
            """Leg reach at knot j (state z) for the (foot, stance phase) pairs given."""
            if not feet_segs:
                return
            R = rotation_sym(z[3:6], seq)
            h = dt if dt_k is None else dt_k[max(j - 1, 0)]
            leans = []
            for i, s_idx in feet_segs:
                # |e - R hip|^2 with e = foot - COM, expanded: |e|^2 - 2 (R hip).e + |hip|^2. The same row; its
                # Hessian has the attitude only in the cross term (8 % fewer Hessian instructions, ~4 % of a
                # solver iteration).
                e = foot_pos(j, s_idx) - z[0:3]
                add_g(ca.sumsqr(e) - 2.0 * ca.dot(R @ hips[i], e) + hip_sq[i] - seg_reach_sq[s_idx], "reach")
                if self.lean:
                    leans.append(_trunk_lean(R.T @ e, hips[i], attitude_lag_rad(z[11], x0[11], h)))
            if self.lean:
                feet = [i for i, _ in feet_segs]
                body_roll, lag = _body_roll(R), attitude_lag_rad(z[9], x0[9], h)
                add_g(_abduction_rows(feet, leans, robot, body_roll, lag), "lean")
                roll = _trunk_roll(feet, leans, robot, body_roll, lag)
                for i, s_idx in feet_segs:
                    add_g(ca.sumsqr(foot_pos(j, s_idx) - z[0:3] - R @ (_roll_x(roll) @ hips[i])) - seg_reach_sq[s_idx],
                          "lean")

        def step(z: ca.SX, k: int, feet_k: ca.SX, forces_k: ca.SX) -> ca.SX:
            """The SRB state and accumulated rotation at knot k + 1 (:func:`jumpcli.plan.srb.srb_step_sym`)."""
            h = dt if dt_k is None else dt_k[k]
            x_next = srb_step_sym(z[0:STATE_DIM], feet_k, forces_k, robot.mass_kg * mass_scale,
                                  robot.inertia_body_kgm2, seq, h)
            return ca.vertcat(x_next, z[STATE_DIM] + h * ca.dot(z[9:12], axis))

        # Knots 0..k_s: the measured state and the flight from it (no variables).
        J = 0
        z = ca.vertcat(x0, 0.0)
        fixed_knots = [z[0:STATE_DIM]]
        for k in range(k_s):
            z = step(z, k, ca.SX.zeros(3 * N_FEET), ca.SX.zeros(3 * N_FEET))
            fixed_knots.append(z[0:STATE_DIM])
            dx = z[0:STATE_DIM] - x_ref[:, k + 1]
            J += ca.sum1(ca.DM(Wx) * dx * dx)  # a constant: kept so the objective is the whole cost
        fixed_fn = ca.Function("fixed_knots", [p], [ca.horzcat(*fixed_knots)])

        # The (foot, stance phase) pairs whose reach each knot bounds (_reach_knots, which abduction_excess_rad reads
        # too): the feet down in interval k and the stances that ended at interval k-1 (bounded at their end knot z_k
        # too); at the fixed knot z_ks only the footholds that are variables (a foot already down at t = 0 is within
        # its bound there by construction); at z_K the feet down in the last interval.
        reach_at = {j: [(i, seg_of[(kk, i)]) for i, kk in feet] for j, feet in _reach_knots(contacts)}
        for k in range(k_s, K):
            down = [i for i in range(N_FEET) if contacts[k, i]]
            starting = [s for s in free if self.segments[s].k_start == k]
            u = new(("u", k), 3 * len(down) + 2 * len(starting))
            u0 = var_index[("u", k)].start
            j = 3 * len(down)
            for s_idx in starting:
                var_index[("foot", s_idx)] = slice(u0 + j, u0 + j + 2)
                foot_at[(k, s_idx)] = u[j:j + 2]
                J += weights.foot * ca.sumsqr(u[j:j + 2] - seg_pos[0:2, s_idx])
                j += 2
            feet_k = ca.SX.zeros(3 * N_FEET)
            forces_k = ca.SX.zeros(3 * N_FEET)
            for j, i in enumerate(down):
                var_index[("f", k, i)] = slice(u0 + 3 * j, u0 + 3 * j + 3)
                fu = u[3 * j:3 * j + 3]
                forces_k[3 * i: 3 * i + 3] = self.f_scale * fu
                feet_k[3 * i: 3 * i + 3] = foot_pos(k, seg_of[(k, i)])
                J += weights.force * ca.sumsqr(self.f_scale * fu - f_ref[3 * i: 3 * i + 3, k])
            z_next_expr = ca.vertcat(step(z, k, feet_k, forces_k), *[foot_at[(k, s)] for s in carried[k + 1]])
            z_next = new(("z", k + 1), STATE_DIM + 1 + 2 * len(carried[k + 1]))
            for c, s_idx in enumerate(carried[k + 1]):
                foot_at[(k + 1, s_idx)] = z_next[STATE_DIM + 1 + 2 * c: STATE_DIM + 3 + 2 * c]
            add_g(z_next - z_next_expr, "dynamics")
            # Stage k's path constraints: friction on u_k, reach at z_k (reach_at).
            for j, i in enumerate(down):
                fv = u[3 * j:3 * j + 3]
                add_g(ca.vertcat(fv[0] - mu * fv[2], -fv[0] - mu * fv[2],
                                 fv[1] - mu * fv[2], -fv[1] - mu * fv[2]), "friction")
                n = pair_index[(k, i)]
                tau = ca.reshape(torque_map[9 * n:9 * n + 9], 3, 3).T @ fv   # joint torque / limit
                add_g(tau, "torque")
            reach(z, k, reach_at.get(k, []))
            dx = z_next[0:STATE_DIM] - x_ref[:, k + 1]
            J += ca.sum1(ca.DM(Wn if k + 1 == K else Wx) * dx * dx)
            z = z_next
        reach(z, K, reach_at.get(K, []))
        # Beyond the paper: also score where the liftoff state lands. The ballistic
        # flight from z_K is closed-form, so the optimiser may trade liftoff height
        # against speed (the legs' reach rarely allows the reference's height) and
        # still land on the target with the asked-for rotation.
        disc = z[8] ** 2 + 2.0 * GRAVITY_MPS2 * (z[2] - target[2])
        add_g(_MIN_FLIGHT_DISC - disc, "flight")
        flight_s = (z[8] + ca.sqrt(disc)) / GRAVITY_MPS2
        landing_xy = z[0:2] + z[6:8] * flight_s
        angle = z[STATE_DIM] + ca.dot(z[9:12], axis) * flight_s
        J += weights.landing_pos * ca.sumsqr(landing_xy - target[0:2]) + weights.landing_rot * (angle - theta_total) ** 2
        # The landing attitude off the motion's axis too (a tilt the flight carries to touchdown): the
        # liftoff attitude turned about the axis by the flight's angle and, to first order, by the rest
        # of the angular velocity (held over the flight). Without it a takeoff whose legs run out of
        # reach pitches the trunk to keep a foot down (a bound's hind push) and lands tilted by as much,
        # at no cost. (The whole turn by Rodrigues instead: 57 of 61 generalisation motions land, 59 so.)
        w_axis = ca.dot(z[9:12], axis)
        phi = w_axis * flight_s
        A = ca.skew(axis)
        R_spin = ca.SX.eye(3) + ca.sin(phi) * A + (1.0 - ca.cos(phi)) * (A @ A)
        R_td = rotation_sym(z[3:6], seq) @ R_spin @ (ca.SX.eye(3) + ca.skew((z[9:12] - w_axis * axis) * flight_s))
        E = R_td_target.T @ R_td
        tilt = 0.5 * ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1])
        tilt_off_axis = tilt - ca.dot(tilt, axis) * axis
        J += weights.landing_rot * ca.sumsqr(tilt_off_axis)

        # Common subexpressions (each knot's rotation serves its dynamics and every leg's reach)
        # are evaluated once, in the NLP functions and in their derivatives.
        nlp = ca.Function("nlp", [ca.vertcat(*w), p], [ca.cse(J), ca.cse(ca.vertcat(*g))], ["x", "p"], ["f", "g"])
        return nlp, fixed_fn, var_index, kinds

    def lean_excess_rad(self, sol: TrajOptSolution) -> float:
        """:func:`abduction_excess_rad` of ``sol`` (this problem's schedule, Euler sequence and intervals: a problem of
        fixed intervals, as :func:`_solve_with` solves)."""
        return abduction_excess_rad(sol.X, sol.feet_world_m, self.contacts, self.seq, self.robot, self.dt)

    def _reach_bounds_sq(self, ref: Reference, seg_pos: np.ndarray, short_m: np.ndarray) -> np.ndarray:
        """Squared reach bound of each stance phase: ``l_max^2`` (less ``short_m`` (4,), m, per leg: a pitch flip's
        :func:`flip_reach_lift_m`),
        or for a foot already down at t = 0
        a leg already longer than that (a measured running state), its length then plus
        :data:`REACH_SLACK_M`: the initial state is fixed, so a bound it breaks would leave no
        feasible point at all; the leg may not get longer than it starts."""
        out = np.empty(len(self.segments))
        R0 = np.asarray(rotation_function(self.seq)(ref.x0[3:6]))
        for s_idx, seg in enumerate(self.segments):
            l_sq = self.l_max_sq[seg.foot]
            if short_m[seg.foot] > 0.0:
                l_sq = (math.sqrt(l_sq) - float(short_m[seg.foot])) ** 2
            if seg.fixed:
                d = seg_pos[:, s_idx] - ref.x0[0:3] - R0 @ self.hip_body[seg.foot]
                l_sq = max(l_sq, (math.sqrt(float(d @ d)) + REACH_SLACK_M) ** 2)
            out[s_idx] = l_sq
        return out

    def _torque_maps(self, com_m: np.ndarray, R_world_body: np.ndarray, seg_xyz: np.ndarray,
                     running: bool = False, reserve_nm: np.ndarray | None = None) -> np.ndarray:
        """(n_pairs * 9,) per stance foot and interval (``torque_pairs``), the 3 x 3 map from its force (in
        units of ``f_scale``, world frame) to its leg's joint torques as fractions of their limits (``running``: a
        running takeoff's, the hip-pitch joints' less :data:`RUNNING_HIP_TORQUE_RESERVE`; ``reserve_nm`` (K, 4, 3)
        given, a static one's :meth:`_posed_reserve`: each joint's less that, N m, at most
        :data:`MAX_INERTIAL_RESERVE` of it), row-major:
        ``J^T R^T f_scale / tau_max`` (:meth:`jumpcli.robots.kinematics.LegGeometry.jacobian` at the contact
        point), the leg posed by the COM ``com_m`` (K + 1, 3; world, m) and attitude ``R_world_body``
        (K + 1, 3, 3) at the interval's start and the foothold (``seg_xyz`` (3, S): each stance phase's, m).

        The SRB's force bound (``f_max``) is one number for every posture; a leg's joints hold far less
        along some directions and postures than others (a bound's hind legs behind and below a sunk body
        needed up to 1.2 times their knees' torque). Evaluated at a given pose, not the NLP's own: the
        constraints stay linear in the forces (:meth:`solve` evaluates them at the reference, then at the
        solution if that needs more). A robot without leg kinematics gets zero maps (no bound)."""
        legs = self.robot.legs
        if legs is None:
            return np.zeros(9 * len(self.torque_pairs))
        r = self.robot.foot_radius_m
        scale = self.f_scale / self.robot.torque_limit_nm
        if running:
            scale = scale / _RUNNING_TORQUE_SHARE
        knots = self._stance_knots
        maps = np.zeros((self.K, N_FEET, 3, 3))
        maps[knots] = legs.stance_torque_maps(self._leg_centres_trunk(com_m, R_world_body, seg_xyz, knots,
                                                                      self._knot_seg[knots]),
                                              R_world_body[knots], r, scale)
        if reserve_nm is not None:
            # Each joint's limit less its inertial torque there (_joint_reserve): its rows scaled up by as much.
            tau_max = self.robot.torque_limit_nm.reshape(N_FEET, 3)
            reserve = reserve_nm[knots]
            maps[knots] *= (tau_max / np.maximum(tau_max - reserve, (1.0 - MAX_INERTIAL_RESERVE) * tau_max))[..., None]
        return maps[self._pair_k, self._pair_i].reshape(-1)

    def _posed_reserve(self, com_m: np.ndarray, R_world_body: np.ndarray, seg_xyz: np.ndarray, running: bool,
                       dt_s: np.ndarray) -> np.ndarray | None:
        """(K, 4, 3) :meth:`_joint_reserve` for a static takeoff's torque rows, N m; None for a running takeoff's
        (its thighs keep RUNNING_HIP_TORQUE_RESERVE instead), or a robot without leg kinematics or measured joint
        inertia."""
        if running or self.robot.legs is None or self.robot.joint_inertia_kgm2 is None:
            return None
        return self._joint_reserve(com_m, R_world_body, seg_xyz, dt_s)

    def _leg_centres_trunk(self, com_m: np.ndarray, R_world_body: np.ndarray, seg_xyz: np.ndarray,
                           knots: np.ndarray, seg: np.ndarray) -> np.ndarray:
        """(n, 4, 3) the foot sphere centres in the trunk frame at ``knots`` (n,): each leg's on the foothold of its
        stance phase ``seg`` (n, 4), a leg in swing (-1) at its stand pose (any reachable point: each leg's
        inverse and map are its own, and a swing leg's are not read); the COM ``com_m`` (N, 3; world, m), attitude
        ``R_world_body`` (N, 3, 3) and footholds ``seg_xyz`` (3, S) as :meth:`_torque_maps` takes them."""
        lift = np.array([0.0, 0.0, self.robot.foot_radius_m])
        p, R = com_m[knots][:, None, :], R_world_body[knots]
        feet = np.where((seg >= 0)[..., None], seg_xyz.T[seg],
                        p + self.robot.foot_pos_stand_body_m @ R.transpose(0, 2, 1))
        return (feet + lift - p) @ R + self.robot.com_in_trunk_m

    def _joint_reserve(self, com_m: np.ndarray, R_world_body: np.ndarray, seg_xyz: np.ndarray,
                       dt_s: np.ndarray) -> np.ndarray:
        """(K, 4, 3) per interval, leg and joint the torque its own inertia needs at the posed motion, N m (0 in
        swing): ``|I_j qdd_j|``, ``I_j`` the joint's reflected inertia (``joint_inertia_kgm2``) and ``qdd_j`` its
        angle's second difference over the knots (intervals ``dt_s`` (K,), s) with the legs posed by the COM,
        attitude and footholds as :meth:`_torque_maps` takes them; an interval whose stance starts at its knot
        takes the next knot's (a touchdown's joint rates are not posed), a stance of one interval none.

        The torque rows hold ``J^T f`` only; the tracking controller's inverse dynamics adds the legs' own
        dynamics to it, and at a static push's end, where the knees extend fastest, that is mostly the knee's
        reflected inertia times its acceleration (an A1-class robot's backflip: 3-15 N m over ``J^T f`` at the
        knees of 33.5, clipped there, the liftoff 0.18 m/s short)."""
        legs = self.robot.legs
        seg = self._knot_seg_ext
        N = self.K + 1
        centres = self._leg_centres_trunk(com_m, R_world_body, seg_xyz, np.arange(N), seg)
        q = np.array([legs.inverse(c)[0] for c in centres]).reshape(N, N_FEET, 3)
        h = np.asarray(dt_s, dtype=float)
        rate = (q[1:] - q[:-1]) / h[:, None, None]                                     # (K, 4, 3) per interval
        qdd = np.zeros((N, N_FEET, 3))
        qdd[1:-1] = 2.0 * (rate[1:] - rate[:-1]) / (h[1:] + h[:-1])[:, None, None]
        # Interior knots of a stance only (both neighbours on the same foothold), and only where the three legs are
        # within the reach bound: a reference's legs run past it at its push's end (the bundled backflip's front
        # knees 1.24, 0.36, 0.30 rad at its last three knots, 0.47 of their limit held in reserve there), where no
        # solution's legs go. A solution's legs end their push on the bound, within its solver's tolerance: counted
        # within up to REACH_SLACK_M over it (at the bound itself the backflip's front legs were within for fatrop's
        # first solution and not for IPOPT's, whose final solutions then differed by 2.9 in objective).
        feet_body = (centres - self.robot.com_in_trunk_m - [0.0, 0.0, self.robot.foot_radius_m] @ R_world_body[:, None]
                     - self.hip_body)
        within = np.sum(feet_body ** 2, axis=-1) <= (np.sqrt(self.l_max_sq) + REACH_SLACK_M) ** 2
        inner = np.zeros((N, N_FEET), dtype=bool)
        inner[1:-1] = ((seg[1:-1] >= 0) & (seg[:-2] == seg[1:-1]) & (seg[2:] == seg[1:-1])
                       & within[:-2] & within[1:-1] & within[2:])
        qdd[~inner] = 0.0
        # A stance's first interval (touchdown or t = 0) takes the second's.
        first = np.zeros((self.K, N_FEET), dtype=bool)
        first[0] = self._knot_seg[0] >= 0
        first[1:] = (self._knot_seg[1:] >= 0) & (self._knot_seg[1:] != self._knot_seg[:-1])
        out = np.abs(qdd[:self.K] * self.robot.joint_inertia_kgm2.reshape(N_FEET, 3))
        ks, fs = np.nonzero(first)
        nxt = np.minimum(ks + 1, self.K - 1)
        out[ks, fs] = np.where(inner[nxt, fs][:, None], out[nxt, fs], 0.0)
        return out

    def _torque_pose(self, ref: Reference, warm: TrajOptSolution | None) -> tuple[np.ndarray, np.ndarray]:
        """The COM (N, 3) and attitude (N, 3, 3) the torque bounds are first posed at: the reference's, or the
        warm start's (a replan's: nearer the answer, so that a second pass is rarely needed)."""
        if warm is None:
            return ref.x_ref[:, 0:3], ref.R_ref
        return warm.X[:, 0:3], self._knot_rotations(warm.X)

    def _knot_rotations(self, X: np.ndarray) -> np.ndarray:
        """(N, 3, 3) the body-to-world rotations of the states ``X`` (N, 12) at the knots."""
        return rotation_matrices(self.seq, X[:, 3:6])

    def _seg_xyz(self, seg_pos: np.ndarray, free_xy: dict[int, tuple[float, float]]) -> np.ndarray:
        """(3, S) each stance phase's foothold: ``seg_pos`` with the free ones' (x, y) from ``free_xy``."""
        out = seg_pos.copy()
        for s_idx, xy in free_xy.items():
            out[0:2, s_idx] = xy
        return out

    def _torque_ratio(self, maps: np.ndarray, w: np.ndarray) -> float:
        """The largest joint torque, as a fraction of its limit, that the forces in ``w`` need under ``maps``."""
        tau = maps.reshape(-1, 3, 3) @ w[self._force_w][:, :, None]
        return float(np.max(np.abs(tau), initial=0.0))

    def _flip_height_guess(self, ref: Reference) -> np.ndarray | None:
        """The COM heights (N,), m, the first solve of a static pitch flip starts from: the reference's, scaled about
        its first knot's so that its liftoff is at the height within the legs' reach (:meth:`_reach_height_m`), when
        the reference lifts off above it; None (the reference's own) for every other takeoff.

        A pitch flip's reference rises to a liftoff above what the legs reach (the bundled backflip's 0.40 m against
        0.31 m), and its answer crouches and lifts off lower (0.25 m); the torque rows, posed at the reference, are
        then exceeded at the answer's crouched push (knees 3-8 % over) and posed again. Started from heights within
        reach, the first solve finds that answer in fewer iterations, and the re-pose's start is that solve's answer as
        before. Measured: the bundled backflip and flip 32 -> 29 iterations; the 36 pitch flips of a 72-motion Mini
        Cheetah sweep of flips and rolls 1-4 each (1614 -> 1515 in all), their touchdowns within 2e-7 m. Not for rolls
        or yaw turns: a barrel roll's reference also lifts off above its reach (0.33 m against 0.31), and so started
        it took 10 iterations instead of 9."""
        ax, ay, az = (abs(float(a)) for a in ref.axis_body)
        if (ref.angle_total_rad == 0.0 or not (ay > ax and ay >= az) or self.k_s != 0
                or not all(seg.fixed for seg in self.segments)):
            return None
        z0, z_end = float(ref.x0[2]), float(ref.x_ref[-1, 2])
        z_reach = self._reach_height_m(ref)
        if not z_end > z_reach > z0:
            return None
        return z0 + (z_reach - z0) / (z_end - z0) * (ref.x_ref[:, 2] - z0)

    def _reach_height_m(self, ref: Reference) -> float:
        """The highest COM (m, world z) over the reference's liftoff (x, y) at which every foot, where it stands at
        t = 0, is within its leg's reach ``l_max`` of its hip, the trunk upright at the reference's first heading."""
        feet = ref.feet0_world_m
        R0 = np.asarray(ref.R_ref[0], dtype=float)
        hips_xy = self.hip_body[:, 0:2] @ so3.rot_z(math.atan2(R0[1, 0], R0[0, 0]))[0:2, 0:2].T
        dxy = feet[:, 0:2] - (ref.x_ref[-1, 0:2] + hips_xy)
        l_sq = np.asarray(self.l_max_sq)
        hip_up_m = np.sqrt(np.maximum(l_sq - np.sum(dxy * dxy, axis=1), 0.0))      # each hip's height over its foot
        return float(np.min(feet[:, 2] + hip_up_m - self.hip_body[:, 2]))

    def _force_guess(self, ref: Reference, spec: MotionSpec, seg_pos: np.ndarray,
                     foot_xy: dict[int, tuple[float, float]], dt_s: np.ndarray | None = None) -> np.ndarray:
        """The forces' initial guess (K, 4, 3), N: the reference's, each interval's spread over its feet
        so that they also give the torque the reference's rotation needs (Euler-consistent, about the
        reference's COM and the guessed footholds): the least change of the reference's even split
        that does. The even split pitches the body whenever the COM is not centred over the feet, and a
        guess that far from the dynamics costs the solver iterations. Two feet cannot torque about the
        line through them: with fewer than three feet down (or three in a line) the even split stays.
        The result is kept inside the force bounds and the friction pyramid."""
        F = ref.f_ref_world_n.copy()
        dt_s = np.full(self.K, self.dt) if dt_s is None else dt_s        # the intervals' lengths, s
        f_max, mu = spec.physics.f_max_n, spec.physics.mu
        I = self.inertia
        feet_xyz = self._seg_xyz(seg_pos, foot_xy).T                       # (S, 3) each stance phase's foothold
        # The intervals with the same number of feet down at once (G of them, n feet: A d = b is (6, 3n) each).
        for ks, down in self._guess_groups:
            G, n = down.shape
            x, R = ref.x_ref[ks], ref.R_ref[ks]
            w = x[:, 9:12]
            w_dot = (ref.x_ref[ks + 1, 9:12] - w) / dt_s[ks][:, None]
            Iw = np.matmul(I, w[:, :, None])[:, :, 0]
            spin = np.stack([w[:, 1] * Iw[:, 2] - w[:, 2] * Iw[:, 1], w[:, 2] * Iw[:, 0] - w[:, 0] * Iw[:, 2],
                             w[:, 0] * Iw[:, 1] - w[:, 1] * Iw[:, 0]], axis=-1)          # so3.cross3(w, I w)
            b = np.zeros((G, 6, 1))
            b[:, 3:, 0] = np.matmul(R, (np.matmul(I, w_dot[:, :, None])[:, :, 0] + spin)[:, :, None])[:, :, 0]
            r = feet_xyz[self._knot_seg[ks[:, None], down]] - x[:, None, 0:3]            # (G, n, 3)
            f_k = F[ks[:, None], down]                                                  # (G, n, 3)
            A = np.zeros((G, 6, 3 * n))
            for j in range(n):
                (r0, r1, r2), (f0, f1, f2) = r[:, j].T, f_k[:, j].T
                A[:, 0:3, 3 * j:3 * j + 3] = np.eye(3)
                A[:, 3, 3 * j + 1], A[:, 3, 3 * j + 2] = -r2, r1                         # so3.hat(r)
                A[:, 4, 3 * j], A[:, 4, 3 * j + 2] = r2, -r0
                A[:, 5, 3 * j], A[:, 5, 3 * j + 1] = -r1, r0
                b[:, 3, 0] -= r1 * f2 - r2 * f1                                        # so3.cross3(r, F[k, i])
                b[:, 4, 0] -= r2 * f0 - r0 * f2
                b[:, 5, 0] -= r0 * f1 - r1 * f0
            d, rank = _lstsq(A, b)
            # Full rank only: two feet (or more in a line) cannot torque about the line through them.
            full = rank >= 6
            f = f_k[full] + d[full, :, 0].reshape(-1, n, 3)
            f[..., 2] = np.minimum(np.maximum(f[..., 2], FORCE_GUESS_FLOOR * f_max), 0.95 * f_max)
            lim = (0.9 * mu * f[..., 2])[..., None]
            f[..., 0:2] = np.clip(f[..., 0:2], -lim, lim)
            F[ks[full][:, None], down[full]] = f
        return F

    def _converged(self, stats: dict, sol: dict, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> bool:
        """Whether the solve that left ``stats`` and ``sol`` converged: CasADi's success, or, for a whole takeoff's
        fatrop solve stopped with code :data:`_FATROP_STOPPED` before its iteration cap, a point that meets the
        acceptable level (:data:`ACCEPTABLE_TOL`) itself: the KKT conditions at the multipliers fatrop returned, as
        far as they can be read from them (the code alone does not tell an acceptable stop from a failed line search):
        stationarity of the Lagrangian and the constraints' violation within the level, every multiplier of more
        than that pressing on a bound that exists. (Complementarity is not read: CasADi returns the multipliers of
        fatrop's slack equalities, which meet their bounds' only to the dual infeasibility times the slack.)"""
        if stats.get("success", False):
            return True
        if (self.solver_name != "fatrop" or self.variable_dt or stats.get("return_status") != _FATROP_STOPPED
                or int(stats.get("iter_count", self.max_iter + 1)) > self.max_iter):
            return False
        x, lam_g, lam_x = (np.asarray(sol[k], dtype=float).ravel() for k in ("x", "lam_g", "lam_x"))
        grad_f = np.asarray(self.solver.get_function("nlp_grad_f")(x, p), dtype=float).ravel()
        g, jac_g = self.solver.get_function("nlp_jac_g")(x, p)
        g = np.asarray(g, dtype=float).ravel()
        dual = grad_f + np.asarray(ca.mtimes(jac_g.T, ca.DM(lam_g)), dtype=float).ravel() + lam_x
        viol = np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0)
        # CasADi's sign: a multiplier > 0 presses on the upper bound, < 0 on the lower.
        wrong_sign = any(np.any(((lam > ACCEPTABLE_TOL) & ~np.isfinite(hi)) | ((lam < -ACCEPTABLE_TOL) & ~np.isfinite(lo)))
                         for lam, lo, hi in ((lam_x, lbx, ubx), (lam_g, self.lbg, self.ubg)))
        return bool(np.max(np.abs(dual), initial=0.0) <= ACCEPTABLE_TOL and np.max(viol, initial=0.0) <= ACCEPTABLE_TOL
                    and not wrong_sign)

    def solve(self, ref: Reference, spec: MotionSpec, dt_s: np.ndarray | None = None,
              warm: TrajOptSolution | None = None, pin_footholds: bool = False,
              torque_passes: int = TORQUE_PASSES, mass_scale: float = 1.0,
              foothold_guess: dict[int, tuple[float, float]] | None = None,
              flight_shortfall: FlightShortfall | None = None, give_way_m: float | None = None) -> TrajOptSolution:
        """Solve about ``ref``. ``dt_s`` (K,): the intervals' lengths, s (required by, and only for, a problem
        built with ``dt`` None). ``warm``: start from this solution's states, forces and footholds (on the same
        intervals) instead of the reference's; ``pin_footholds``: hold the footholds of the stances still to come
        at ``warm``'s. ``torque_passes``: at most this many solves, the joint-torque bounds posed again at
        each one's solution while it needs more than they allow (1: posed once, at ``warm``'s poses if given).
        ``mass_scale``: the robot's mass as a multiple of the model's, in the dynamics (the forces' units, the
        torque and force bounds stay the model's: the legs are the same). ``foothold_guess``: the guess (x, y) of
        these free stance phases' footholds (by phase index) instead of the reference's; given (even empty), the
        solve is final, else a solution that folds a knee below the ground at a touchdown is solved again from
        itself with those footholds guessed where the knee clears (:meth:`_knee_clear_footholds`), and again from
        each such solve that still folds one a foot radius or more, up to :data:`KNEE_CLEAR_PASSES` solves.
        ``flight_shortfall`` (:data:`FlightShortfall`): such a solve is kept only if its flight passes no further
        below the terrain's clearance than the solve it started from (a shortfall <= 0 counted as 0); the first
        that does is dropped (its iterations and time counted) and the passes stop there; if that is the first
        pass, the solution says so (``knee_folded``). ``give_way_m`` (with ``flight_shortfall``; a knee pass's: the
        shortfall of the solve it started from, m): a first solution whose flight passes further below the clearance
        than that is returned as it is, its torque rows not posed again (the pass gives way to the flight's clearance
        and is dropped)."""
        if not (math.isfinite(mass_scale) and mass_scale > 0.0):
            raise ValueError(f"mass_scale: expected a finite number > 0, got {mass_scale!r}")
        K, N = self.K, self.K + 1
        if self.variable_dt != (dt_s is not None):
            raise ValueError("dt_s: give the intervals' lengths exactly for a problem built with variable dt")
        dt_k = np.full(K, self.dt) if dt_s is None else np.asarray(dt_s, dtype=float)
        seg_pos = np.zeros((3, len(self.segments)))
        lbx = np.full(self.n_w, -np.inf)
        ubx = np.full(self.n_w, np.inf)
        w0 = np.zeros(self.n_w)
        foot_guess: dict[int, tuple[float, float]] = {}
        for s_idx, seg in enumerate(self.segments):
            if seg.fixed:
                seg_pos[:, s_idx] = ref.feet0_world_m[seg.foot]
            else:
                mid = (seg.k_start + seg.k_end - 1) // 2
                fx, fy, _ = ref.feet_ref_world_m[mid, seg.foot]
                if foothold_guess is not None and s_idx in foothold_guess:
                    fx, fy = foothold_guess[s_idx]
                zg, lo, hi = spec.terrain.foothold_region(float(fx), float(fy))
                seg_pos[:, s_idx] = (fx, fy, zg)
                sl = self.var_index[("foot", s_idx)]
                if warm is not None and pin_footholds:
                    # The leg is already swinging there: the foothold stays put (its height the terrain's there).
                    fx, fy, zg = (float(v) for v in warm.feet_world_m[seg.k_start, seg.foot])
                    seg_pos[:, s_idx] = (fx, fy, zg)
                    lo = hi = np.array([fx, fy])
                # A side the terrain leaves open gets a bound far away rather than none: fatrop (as
                # CasADi drives it) restarts with its own default options (mu_init, tol, max_iter) when
                # the set of bounded variables differs from the solve before, so a built problem solved
                # for a gap jump, then for a platform jump, stalled on the second (1000 iterations, 1.6 s)
                # where a fresh process converges in 13. With the same set every time, a solve does not
                # depend on what the process solved before.
                lbx[sl], ubx[sl], w0[sl] = np.maximum(lo, -OPEN_SIDE_BOUND_M), np.minimum(hi, OPEN_SIDE_BOUND_M), (fx, fy)
                foot_guess[s_idx] = (float(fx), float(fy))
        z_floor = float(np.min(ref.feet0_world_m[:, 2])) + self.min_hip_height_m - float(np.mean(self.hip_z_body))
        # The rotation about the axis accumulated along the initial guess's states (the reference's, or warm's).
        omega_axis = (ref.x_ref if warm is None else warm.X)[:, 9:12] @ ref.axis_body
        theta_acc = np.concatenate([[0.0], np.cumsum(omega_axis[:-1] * dt_k)])
        # The free knots' states: the guess's SRB state, its accumulated rotation and the footholds carried; the
        # height bounded below by the hips' floor.
        w0[self._z_w] = (ref.x_ref if warm is None else warm.X)[self.k_s + 1:]
        w0[self._z_w[:, 0] + STATE_DIM] = theta_acc[self.k_s + 1:]
        if warm is None:
            z_guess = self._flip_height_guess(ref)
            if z_guess is not None:
                w0[self._z_w[:, 2]] = z_guess[self.k_s + 1:]
        if self._carried_seg.size:
            w0[self._carried_w] = [foot_guess[s] for s in self._carried_seg.tolist()]
        lbx[self._z_w[:, 2]] = z_floor
        fz_max = spec.physics.f_max_n / self.f_scale
        f_guess = self._force_guess(ref, spec, seg_pos, foot_guess, dt_k) if warm is None else warm.forces_world_n
        w0[self._force_w] = f_guess[self._pair_k, self._pair_i] / self.f_scale
        lbx[self._force_w[:, 2]], ubx[self._force_w[:, 2]] = 0.0, fz_max
        # CasADi's vec() stacks columns: a (12, N) parameter is the (N, 12) array row by row.
        p_head = [ref.x0, ref.x_ref.reshape(-1), ref.f_ref_world_n.reshape(-1), seg_pos.reshape(-1, order="F"),
                  [spec.physics.mu], ref.target_com_world_m, [ref.angle_total_rad], ref.axis_body,
                  _landing_attitude(ref, self.robot).reshape(-1, order="F")]
        reach_p = slice(sum(len(a) for a in p_head), sum(len(a) for a in p_head) + len(self.segments))
        short_m = flip_reach_lift_m(ref, self.robot)
        pose, seg_xyz = self._torque_pose(ref, warm), self._seg_xyz(seg_pos, foot_guess)
        reserve = self._posed_reserve(*pose, seg_xyz, spec.is_running, dt_k)
        p = np.concatenate(p_head + [self._reach_bounds_sq(ref, seg_pos, short_m), [mass_scale],
                                     dt_k if self.variable_dt else [],
                                     self._torque_maps(*pose, seg_xyz, spec.is_running, reserve)])
        # A flip's reach rows are re-posed at most once (FLIP_REACH_INTERVALS), at the solution's liftoff pitch rate.
        reach_reposable = bool(short_m.any())
        # With a foot down from the start the only fixed knot is X_0 itself (fixed_fn would copy it).
        X_fixed = ref.x0[None, :].copy() if self.k_s == 0 else np.asarray(self.fixed_fn(p)).T
        build_ms = self.build_time_ms if self.calls == 0 else 0.0
        self.calls += 1
        if np.any(X_fixed[1:, 2] < z_floor):
            # The flight before the first touchdown dips below the hips' floor: no feasible point.
            return TrajOptSolution(
                X=np.full((N, STATE_DIM), np.nan), forces_world_n=np.zeros((K, N_FEET, 3)),
                feet_world_m=ref.feet_ref_world_m.copy(), status="infeasible: the flight before the first touchdown "
                "takes the hips below their floor", success=False, iterations=0, solve_time_ms=0.0,
                build_time_ms=build_ms, objective=float("nan"), solver=self.solver_name)
        solve_ms, iterations = 0.0, 0
        n_map = 9 * len(self.torque_pairs)
        # The knee rule (below) for a first solve whose footholds are free (a takeoff with touchdowns).
        knee_rule = (foothold_guess is None and not pin_footholds and self.robot.legs is not None
                     and not all(seg.fixed for seg in self.segments))
        moved: dict[int, tuple[float, float]] = {}
        # CasADi reads a NumPy argument element by element through its flat iterator (about 840 machine instructions
        # an element under callgrind), a list of floats in about 550 with the list made: x0 and p go as lists, the
        # bounds as matrices converted once for every pass, and a pass started from the last one's solution starts
        # from its own matrix. The same numbers.
        x0_arg: Any = w0
        bounds_dm: tuple[ca.DM, ca.DM] | None = None
        reserve_held = False
        for attempt in range(torque_passes):
            t0 = time.perf_counter()
            slv = self.warm_solver if (attempt > 0 or warm is not None) else self.solver
            if bounds_dm is None:
                bounds_dm = ca.DM(lbx.tolist()), ca.DM(ubx.tolist())
            sol = slv(x0=x0_arg.tolist() if isinstance(x0_arg, np.ndarray) else x0_arg, p=p.tolist(),
                      lbx=bounds_dm[0], ubx=bounds_dm[1], lbg=self._lbg_dm, ubg=self._ubg_dm)
            solve_ms += (time.perf_counter() - t0) * 1e3
            stats = slv.stats()
            converged = self._converged(stats, sol, p, lbx, ubx)
            iterations += int(stats.get("iter_count", -1))
            wopt = np.asarray(sol["x"]).ravel()
            X = np.concatenate([X_fixed, wopt[self._z_w]])
            R_sol = None        # X's knot rotations, once formed (by the knee check, which the torque check reads)
            if (converged and attempt == 0 and give_way_m is not None and flight_shortfall is not None
                    and max(0.0, flight_shortfall(X)) > give_way_m):
                break
            if converged and reach_reposable and attempt + 1 < torque_passes:
                reach_reposable = False
                omega_y = float(X[-1, 10])
                if abs(omega_y) > (1.0 + TORQUE_TOLERANCE) * abs(float(ref.x_ref[-1, 10])):
                    # Spinning up faster than its reference, the trunk leads by more: pose the rows there, again.
                    p = p.copy()
                    p[reach_p] = self._reach_bounds_sq(ref, seg_pos, flip_reach_lift_m(ref, self.robot, omega_y))
                    x0_arg = sol["x"]
                    continue
            if converged and knee_rule:
                # A solution the knee rule solves again is not re-posed first: that solve poses the torque rows at
                # this solution (with the footholds moved), as a re-pose here would, and then as often as needed.
                R_sol = self._knot_rotations(X)
                footholds = {s_idx: wopt[self.var_index[("foot", s_idx)]] for s_idx, seg in enumerate(self.segments)
                             if not seg.fixed}
                moved = self._knee_clear_footholds(X, footholds, seg_pos, R_sol)
                if moved:
                    break
            if self.robot.legs is None or not n_map or not converged or attempt + 1 == torque_passes:
                break
            # The torque bounds were posed at the reference; at the solution's own pose (a deeper crouch,
            # another attitude) its forces may need more. Pose them there and solve again, warm.
            free_xy = {s: tuple(wopt[self.var_index[("foot", s)]]) for s, seg in enumerate(self.segments) if not seg.fixed}
            R_sol = self._knot_rotations(X) if R_sol is None else R_sol
            seg_xyz = self._seg_xyz(seg_pos, free_xy)
            if not reserve_held:       # the reserve posed at the first solution, then held (MAX_INERTIAL_RESERVE)
                reserve, reserve_held = self._posed_reserve(X[:, 0:3], R_sol, seg_xyz, spec.is_running, dt_k), True
            maps = self._torque_maps(X[:, 0:3], R_sol, seg_xyz, spec.is_running, reserve)
            if self._torque_ratio(maps, wopt) <= 1.0 + TORQUE_TOLERANCE:
                break
            p = p.copy()
            p[len(p) - n_map:] = maps
            x0_arg = sol["x"]
        forces = np.zeros((K, N_FEET, 3))
        forces[self._pair_k, self._pair_i] = self.f_scale * wopt[self._force_w]
        feet = ref.feet_ref_world_m.copy()
        for s_idx, seg in enumerate(self.segments):
            pos = seg_pos[:, s_idx].copy()
            if not seg.fixed:
                pos[0:2] = wopt[self.var_index[("foot", s_idx)]]
            feet[seg.k_start:seg.k_end, seg.foot] = pos
        # A foot in swing is planned where it comes down next (else where it last stood): the
        # plan's foot positions then stay put across each touchdown, as the tracking
        # controller's error model (dp_i' = 0) has them.
        feet = feet[self._feet_src, np.arange(N_FEET)]
        status = str(stats.get("return_status", ""))
        if self.solver_name == "fatrop":
            status = ("Solve_Succeeded" if stats.get("success", False) else
                      "Solved_To_Acceptable_Level" if converged else f"fatrop return code {status}")
        solution = TrajOptSolution(
            X=X, forces_world_n=forces, feet_world_m=feet, status=status,
            success=converged, iterations=iterations,
            solve_time_ms=solve_ms, build_time_ms=build_ms, objective=float(sol["f"]), solver=self.solver_name,
        )
        if converged and moved:
            # A foot guessed under its hip at mid-stance lands well ahead of it at touchdown; with the hip low (a
            # bound's hind legs at the hips' floor) the knee folds below the ground there and the shank strikes it
            # as the leg swings in. Such footholds (``moved``: the last pass's, converged) are guessed back where the
            # knee clears and solved again. The new solution may crouch lower at the touchdown and fold the knee again
            # (a Go1 trot's replan over a hurdle: moved back 5.2 cm, then 4.0 and 2.7 more): solved again from it
            # while a foot stands a foot radius or more past its clearance, up to KNEE_CLEAR_PASSES solves in all.
            # (``footholds``: the last pass's free footholds, which the knee rule read.)
            # Each pass moves footholds back, and the liftoff with them (a Go1 trot over the bundled hurdle at 1.0
            # m/s, push 0.4: 2.68 m, then 2.64 after one pass, 2.58 after three), so the flight from it comes down
            # shorter, onto the hurdle; raising the push does not lift it off (a stronger push flies higher and
            # slower: down on the hurdle at every push to the strongest after three passes). So a pass must not
            # leave the flight lower over the terrain than the solve it started from, below the clearance: the knee
            # rule gives way to the flight's clearance, and what the push raise then measures is the kept solve. A
            # first pass dropped leaves the knee folded as first planned (a Go1 trot at 1.25 m/s so tracked struck
            # the hurdle with a calf); the solution says so and the planner raises the push a step instead
            # (jumpcli.plan.choices.raise_push_for_clearance). Kept after one pass or more, the bundled trots over
            # the hurdle land (1.0-1.3 m/s, both robots).
            below_m = None if flight_shortfall is None else max(0.0, flight_shortfall(X))
            for n in range(KNEE_CLEAR_PASSES):
                if n > 0:
                    moved = self._knee_clear_footholds(X, footholds, seg_pos)
                    if not moved or all(math.dist(xy, footholds[s_idx]) < self.robot.foot_radius_m
                                        for s_idx, xy in moved.items()):
                        break
                # A pass whose first solve already comes down lower than the solve it started from is dropped then,
                # before its torque rows are posed again (1-2 solves). Of 33 recorded running plans (both robots'
                # bundled running jumps at 1.0 m/s and top speed, nominal and trigger starts) 4 dropped a pass after
                # its re-poses, and each of them came down lower on its first solve already: solves 90 -> 82,
                # iterations 1203 -> 1094, every plan the same to the bit.
                again = self.solve(ref, spec, dt_s, warm=solution, torque_passes=torque_passes, mass_scale=mass_scale,
                                   foothold_guess=moved, flight_shortfall=flight_shortfall, give_way_m=below_m)
                if not again.success:
                    break
                iterations += again.iterations
                solve_ms += again.solve_time_ms
                if below_m is not None:
                    again_below_m = max(0.0, flight_shortfall(again.X))
                    if again_below_m > below_m:
                        solution = dataclasses.replace(solution, iterations=iterations, solve_time_ms=solve_ms,
                                                       knee_folded=n == 0)
                        break
                    below_m = again_below_m
                solution = dataclasses.replace(again, iterations=iterations, solve_time_ms=solve_ms,
                                               build_time_ms=build_ms)
                X = again.X
                footholds = {s_idx: again.feet_world_m[self.segments[s_idx].k_start, self.segments[s_idx].foot, 0:2]
                             for s_idx in footholds}
        return solution

    def _knee_clear_footholds(self, X: np.ndarray, footholds: dict[int, np.ndarray], seg_pos: np.ndarray,
                              R_sol: np.ndarray | None = None) -> dict[int, tuple[float, float]]:
        """The free footholds ``footholds`` (stance phase index -> (x, y), world, m) of a solution (states ``X``; the
        phases' ground heights ``seg_pos[2]``) whose knee its touchdown knot folds below the ground, each moved back
        along the trunk's heading there to :func:`knee_clear_offset_m` from its hip (at the solution's hip height);
        empty if none. ``R_sol``: ``X``'s knot rotations if formed already (None: formed here, when a foothold is
        free: a stand's are not)."""
        if all(seg.fixed for seg in self.segments):
            return {}
        R_sol = self._knot_rotations(X) if R_sol is None else R_sol
        moved: dict[int, tuple[float, float]] = {}
        for s_idx, seg in enumerate(self.segments):
            if seg.fixed:
                continue
            k = seg.k_start
            R = R_sol[k]
            hip = X[k, 0:3] + R @ self.hip_body[seg.foot]
            fx, fy = (float(v) for v in footholds[s_idx])
            heading = np.array([R[0, 0], R[1, 0]])
            norm = float(np.hypot(*heading))
            if norm < 1e-9:
                continue
            heading /= norm
            a_max = knee_clear_offset_m(self.robot, seg.foot, float(hip[2]) - float(seg_pos[2, s_idx]))
            branch = float(self.robot.legs.knee_branch[seg.foot])
            ahead = branch * float(heading @ (np.array([fx, fy]) - hip[0:2]))
            if ahead > a_max:
                back = branch * (ahead - a_max)
                moved[s_idx] = (fx - back * float(heading[0]), fy - back * float(heading[1]))
        return moved


# fatrop (1.1.8) answers 1 both for a stop at its acceptable tolerance (tol_acceptable for acceptable_iter iterations)
# and for a failure (the iteration cap, a line search that found no point); CasADi reports it as no success.
_FATROP_STOPPED: int = 1
# The acceptable level of a whole takeoff's solve (solver_options) and what a stop with that code must meet to count.
ACCEPTABLE_TOL: float = 1e-3
# How many iterations running a whole takeoff's solve must stay within ACCEPTABLE_TOL to stop there. Not IPOPT's 15:
# the stop is not taken on trust (_converged checks the point's own KKT conditions at that level), so the count only
# guards against a single iterate dipping below it. At 15 the solves that stopped there (bound_platform's, from its
# nominal start and the measured ones of `jumpcli bench --suite running`) spent the last 12 of their 27-30 iterations
# crawling, the objective moving in its 6th digit (151.5422 -> 151.5415) and the liftoff state within 1e-5; at 3 they
# stop 12 iterations earlier. Every solve that reaches fatrop's tolerance is untouched at 2 or more (at 1, the last
# iteration of most of them goes: 1 counts a single iterate).
ACCEPTABLE_ITER: int = 3
# A replan's (a remaining horizon's) fatrop tolerance and how far inside its bounds a slack may start: a hundredth of
# the tolerance (the push itself then leaves the warm start within 1 % of it; below it the iterations stop falling:
# 6.6-6.9 on the backflip's replans from 1e-5 to 1e-9, 7.2 at 1e-4, 8.4 at 1e-3). See solver_options.
REPLAN_TOL: float = 1e-3
REPLAN_BOUND_PUSH: float = 0.01 * REPLAN_TOL
# How far inside its bound a slack starts in a whole takeoff's solve started from a solution (a torque or reach
# re-pose, the knee rule's second solve) when the takeoff has footholds to choose (a running one): the replans'
# push, for the same reason (at 0.05 every row the solution holds on its bound, the hips' floor, the torque limits
# the re-pose moved only a little, forces at f_max, starts 5 % off it, and the solve spends its first iterations
# finding them again). Iterations, first solve + the knee rule's three passes, 0.05 -> 1e-5: bound_platform
# 18 + 15/17/17 -> 18 + 15/17/10, trot_hurdle 16 + 21/24/26 -> 16 + 23/17/13, trot_hurdle from its 1.3 m/s
# trigger's state 14 + 21/26/30 -> 14 + 17/15/13, each at the same optimum (objectives within 1e-5). Its own
# solver (options are fixed at construction: see TORQUE_TOLERANCE), built with the first (~85-130 ms a structure
# a process); a takeoff without free footholds (every static one) has none and re-poses as before.
WARM_BOUND_PUSH: float = REPLAN_BOUND_PUSH


@lru_cache(maxsize=1)
def _nlp_code() -> tuple[Path, ...]:
    return tuple(sorted(f for d in _NLP_CODE_DIRS for f in d.rglob("*.py"))) + _NLP_CODE_FILES


@lru_cache(maxsize=1)
def planning_code_sha256() -> str:
    """SHA-256 of the source a plan follows from (:data:`_NLP_CODE_DIRS`, :data:`_NLP_CODE_FILES`: what the built
    NLP's cache key hashes) and jumpcli's version, once per process: a plan file records it
    (:func:`jumpcli.pipeline.planning_options`) and `track` plans again where it differs, an edited or
    reinstalled planning code at the same version included."""
    return cache.digest("plan-code", _nlp_code())


def _nlp_cache_key(K: int, dt: float | None, contacts_bytes: bytes, seq: str, weights: CostWeights,
                   robot: RobotParams, solver: str, max_iter: int, lean: bool = False) -> str:
    """The user-cache key of the NLP of this structure: every argument of :class:`_Problem` (the robot as its
    exact record, every number it holds), the solver's options, the source of the code that builds it
    (:data:`_NLP_CODE_DIRS`, :data:`_NLP_CODE_FILES`), jumpcli's, CasADi's and NumPy's versions and the
    interpreter (:func:`jumpcli.cache.digest`)."""
    structure = {"K": K, "dt": dt, "contacts": contacts_bytes.hex(), "seq": seq, "weights": dataclasses.asdict(weights),
                 "robot": params_record(robot), "solver": solver, "max_iter": max_iter, "lean": lean,
                 "options": solver_options(solver, max_iter, remaining=dt is None)}
    return cache.digest(NLP_CACHE_KIND, _nlp_code(),
                        extra=(json.dumps(structure, sort_keys=True), ca.__version__, np.__version__,
                               sys.implementation.cache_tag, sys.byteorder))


def _store_graph(key: str, graph: _Graph) -> None:
    """Store ``graph`` under ``key`` in the user cache: CasADi's serialisation of both Functions, compressed,
    and the layout as JSON (no error if the cache is off or cannot be written)."""
    nlp, fixed_fn, var_index, kinds = graph
    texts = [nlp.serialize().encode("ascii"), fixed_fn.serialize().encode("ascii")]
    runs: list[list[Any]] = []
    for kind in kinds:
        if runs and runs[-1][0] == kind:
            runs[-1][1] += 1
        else:
            runs.append([kind, 1])
    meta = {"sizes": [len(t) for t in texts], "var_index": [[list(k), sl.start, sl.stop] for k, sl in var_index.items()],
            "kinds": runs}
    cache.store_blob(NLP_CACHE_KIND, key, meta, zlib.compress(b"".join(texts), 1))


def _graph_from_entry(meta: Any, payload: bytes) -> _Graph:
    """The graph of a :func:`_store_graph` entry. Raises ValueError, TypeError, KeyError, zlib.error or (CasADi)
    RuntimeError on a malformed one."""
    text = zlib.decompress(payload)
    n_nlp, n_fixed = (int(n) for n in meta["sizes"])
    if n_nlp + n_fixed != len(text):
        raise ValueError("the entry's sizes do not add up")
    nlp = ca.Function.deserialize(text[:n_nlp].decode("ascii"))
    fixed_fn = ca.Function.deserialize(text[n_nlp:].decode("ascii"))
    var_index = {tuple(k): slice(int(a), int(b)) for k, a, b in meta["var_index"]}
    kinds = [str(kind) for kind, n in meta["kinds"] for _ in range(int(n))]
    return nlp, fixed_fn, var_index, kinds


def _landing_attitude(ref: Reference, robot: RobotParams) -> np.ndarray:
    """(3, 3) the trunk attitude a landing asks for: the reference's first attitude turned by the rotation still to
    turn (the motion's; a replan's, what remains of it), levelled at that heading (a landing is upright), and rolled
    toward the side it lands moving to where its capture step is beyond the abduction joints' reach in flight
    (:meth:`jumpcli.robots.params.RobotParams.capture_roll_rad`, of the reference's sideways liftoff velocity)."""
    R_end = np.asarray(ref.R_ref[0], dtype=float) @ so3.rotation_about_axis(np.asarray(ref.axis_body, dtype=float),
                                                                          ref.angle_total_rad)
    R_yaw = so3.rot_z(math.atan2(R_end[1, 0], R_end[0, 0]))
    roll = robot.capture_roll_rad(float((R_yaw.T @ np.asarray(ref.liftoff_vel_mps, dtype=float))[1]))
    return R_yaw if roll == 0.0 else R_yaw @ so3.rotation_about_axis(np.array([1.0, 0.0, 0.0]), roll)


def solver_options(solver: str, max_iter: int, remaining: bool = False, warm: bool = False) -> dict:
    """CasADi nlpsol options for ``solver`` with an iteration cap; ``remaining``: for a takeoff's remaining
    horizon (:func:`remaining_problem`, a replan's); ``warm``: for a whole takeoff's solve started from a solution
    (:data:`WARM_BOUND_PUSH`)."""
    if solver == "ipopt":
        opts = dict(_IPOPT_OPTIONS)
        opts["ipopt.max_iter"] = max_iter
        return opts
    if solver == "fatrop":
        return {"structure_detection": "auto", "print_time": False, "debug": False,
                # tol 1e-4 on fatrop's unscaled residuals lands within 0.02 % (objective) of IPOPT's
                # optimum on every bundled motion whose objective is above 1, 1.1e-3 above it below
                # (platform_jump's 0.15), its liftoff state within 4e-4; mu_init 1e-3 suits the good initial guess; a
                # bound_push of 0.05 (start that far inside the force and height bounds) saves an
                # iteration or two on many motions and running states (none of the bundled needs more).
                # A replan starts from the plan in use and is replaced by the next one ~10 ms later: at
                # tol 1e-3 the 144 replans of the bundled static motions' vboc-replan rollouts took 7.4
                # iterations (mean) instead of 8.7, their objectives 9e-6 (median) from tol 1e-4's, their
                # forces at most 0.8 N off; 3e-3 took 6.2 but moved forces by up to 3.4 N.
                # A whole takeoff's solve that has stayed within the replans' tolerance (1e-3) for
                # ACCEPTABLE_ITER iterations running has converged as far as it will: bound_platform's crawled
                # there for 60-70 iterations of Hessian regularisation (its dual infeasibility at 1-3e-4, the
                # objective moving in the 7th digit) before reaching 1e-4.
                # A replan starts at the plan in use, whose active constraints sit on their bounds (the backflip's:
                # the hips at their floor in the crouch, two legs at full reach at liftoff, knees at their torque
                # limits, forces at f_max; multipliers up to ~950). fatrop starts every inequality's slack
                # bound_push (times max(1, |bound|)) inside its bound and its multiplier at 1: at 0.05 each active
                # row started 0.05 off the warm start (5 cm of the floor, 5 % of a torque limit), and the solve
                # spent 6-8 iterations of short steps (alpha_pr 0.004-0.3) finding its active set again: the
                # backflip's replans took 11-16 iterations where spin180's, nothing active, took 3. A replan's
                # slacks start at most REPLAN_BOUND_PUSH inside. Mean iterations of the bundled static motions'
                # replans (vboc-replan rollouts, replan clock none, one every tick): backflip 13.0 -> 7.0,
                # platform_jump 7.6 -> 5.2, gap_jump 6.9 -> 5.1, barrel_roll 6.2 -> 4.4, forward_jump 4.5 -> 4.1,
                # spin180 3.1 -> 3.0; against a solve to 1e-9 their forces as far off as before (0.7 N at most).
                # mu_init stays 1e-3: at 1e-4 they took another 1-1.5 fewer (the last decrease of mu saved), but
                # from warm starts further off (replans 8-16 ms apart, as the CPU time charged spaces them) a few
                # stalled at the iteration cap (13 of 1949 in the robustness sweep, none at 1e-3).
                # Tried on the bundled static motions' whole-takeoff solves (iterations, spin180 / platform_spin_off /
                # gap / forward / platform / barrel / backflip: 4/7/8/8/8/9/32): linsol_it_ref off leaves the same
                # iterates and the same work (iterative refinement stops at its first residual, 1e-12-1e-14, and
                # its check stays); mu_init 1e-4 4/6/8/6/8/9/42, 3e-4 .../7/8/9/36, 3e-3 more everywhere;
                # barrier_tol_factor 3 or 100, kappa_sigma 1e3, mu_superlinear_decrease_power 1.3: more; tau_min,
                # theta_min/max_fact, gamma_theta, eta_phi, delta, s_theta, lam_max, max_soc 0, bound_frac 0.05,
                # bound_push 0.01 or 0.1: the same iterations within one (every step but a flip's takes alpha 1).
                # Where a solve's time goes (callgrind, forward_jump): fatrop's Riccati 44 % (a dense syrk of each
                # stage's 37 inequality columns 28 %), CasADi's function evaluation 22 %, its projection of the
                # Jacobian and Hessian into fatrop's blocks 10 %; the torque rows alone cost 16 % of it.
                "fatrop": {"print_level": 0, "max_iter": max_iter, "tol": REPLAN_TOL if remaining else 1e-4,
                           "mu_init": 1e-3,
                           "bound_push": REPLAN_BOUND_PUSH if remaining else WARM_BOUND_PUSH if warm else 0.05,
                           **({} if remaining else {"tol_acceptable": ACCEPTABLE_TOL, "acceptable_iter": ACCEPTABLE_ITER})}}
    raise SolverError(f"solver: unknown NLP solver {solver!r} (available: {', '.join(SOLVERS)})")


@lru_cache(maxsize=32)
def _problem(K: int, dt: float | None, contacts_bytes: bytes, seq: str, weights: CostWeights,
             robot: RobotParams, solver: str, max_iter: int, lean: bool = False) -> _Problem:
    return _Problem(K, dt, contacts_bytes, seq, weights, robot, solver, max_iter, lean)


def solve_takeoff(spec: MotionSpec, ref: Reference, robot: RobotParams, solver: str = DEFAULT_SOLVER,
                  max_iter: int = DEFAULT_MAX_ITER, flight_shortfall: FlightShortfall | None = None) -> TrajOptSolution:
    """Optimise the takeoff of ``spec`` about ``ref``; reuses the built NLP for the same structure.

    ``solver`` is "fatrop", "ipopt" or "auto" (fatrop, then IPOPT if fatrop does not
    converge; the times of both attempts are added). ``flight_shortfall``: the measure the knee rule's passes
    keep the flight's clearance by (:meth:`_Problem.solve`; None: the passes do not look at the flight).
    """
    if solver not in SOLVERS + ("auto",):
        raise InputError(f"--solver: unknown NLP solver {solver!r} (choose auto, {', '.join(SOLVERS)})")
    if solver == "auto":
        first = _solve_with(spec, ref, robot, "fatrop", max_iter, flight_shortfall)
        if first.success:
            return first
        second = _solve_with(spec, ref, robot, "ipopt", max_iter, flight_shortfall)
        return dataclasses.replace(second, solver=f"ipopt (after fatrop: {first.status})",
                                   solve_time_ms=first.solve_time_ms + second.solve_time_ms,
                                   build_time_ms=first.build_time_ms + second.build_time_ms)
    return _solve_with(spec, ref, robot, solver, max_iter, flight_shortfall)


def _solve_with(spec: MotionSpec, ref: Reference, robot: RobotParams, solver: str, max_iter: int,
                flight_shortfall: FlightShortfall | None = None) -> TrajOptSolution:
    """One solver's takeoff; solved again with the trunk's roll against the legs' lean modelled
    (:attr:`jumpcli.robots.params.RobotParams.stance_abduction_model`: the abduction joints within their ranges,
    the reach from the hips where the rolled trunk puts them) when its solution leans the legs so that an
    abduction joint would turn beyond its range.

    The single rigid body does not see what its push does to the trunk: with the feet planted, the trunk rolls
    against the legs' lean (the legs swing about their feet and the whole robot's angular momentum stays the
    plan's), so a leg's abduction joint turns by a multiple of its lean. A Go1's lateral jump of 0.4 m, leaning
    its legs 22 deg at liftoff, drove them into their 49 deg stops 20 ms before liftoff; the stops stopped the
    trunk's roll through the feet and the robot left the ground rolling at 2.4 rad/s and landed on its back.
    Bounded only when needed, so that a plan within the bound is the same NLP's, bit for bit.
    """
    key = (spec.takeoff.intervals, spec.takeoff.dt_s, ref.contacts.astype(bool).tobytes(), ref.euler_seq, spec.weights,
           robot, solver, max_iter)
    prob = _problem(*key)
    first = _solved(prob, ref, spec, solver, flight_shortfall=flight_shortfall)
    if not (first.success and robot.stance_abduction_model is not None and prob.lean_excess_rad(first) > 0.0):
        return first
    second = _solved(_problem(*key, lean=True), ref, spec, solver, warm=first, flight_shortfall=flight_shortfall)
    return dataclasses.replace(second, iterations=first.iterations + second.iterations,
                               solve_time_ms=first.solve_time_ms + second.solve_time_ms,
                               build_time_ms=first.build_time_ms + second.build_time_ms)


def _solved(prob: _Problem, ref: Reference, spec: MotionSpec, solver: str, **kwargs: object) -> TrajOptSolution:
    """``prob.solve(ref, spec, **kwargs)``, a solver that aborts (CasADi raises) answered as a failed solution."""
    try:
        return prob.solve(ref, spec, **kwargs)
    except RuntimeError as exc:  # CasADi raises when a plugin aborts (e.g. fatrop's own errors)
        n = (ref.x0.size, ref.contacts.shape[0] + 1)
        return TrajOptSolution(X=np.full((n[1], STATE_DIM), np.nan), forces_world_n=np.zeros((n[1] - 1, N_FEET, 3)),
                               feet_world_m=ref.feet_ref_world_m.copy(), status=f"error: {str(exc).splitlines()[0][:120]}",
                               success=False, iterations=-1, solve_time_ms=0.0, build_time_ms=0.0,
                               objective=float("nan"), solver=solver)


def remaining_problem(spec: MotionSpec, contacts: np.ndarray, seq: str, robot: RobotParams, solver: str = "fatrop",
                      max_iter: int = DEFAULT_MAX_ITER, lean: bool = False) -> _Problem:
    """The built NLP of a takeoff's remaining horizon: the intervals of ``contacts`` (K', 4), each of a length
    given at solve time (one build serves every replan with that many intervals left; cached). ``lean``: with the
    trunk-roll model's rows (:func:`_solve_with`; for a plan that needed them, :func:`abduction_bound_binds`)."""
    contacts = np.ascontiguousarray(contacts, dtype=bool)
    return _problem(int(contacts.shape[0]), None, contacts.tobytes(), seq, spec.weights, robot, solver, max_iter, lean)


def solve_remaining(spec: MotionSpec, ref: Reference, robot: RobotParams, dt_s: np.ndarray,
                    warm: TrajOptSolution | None = None, *, pin_footholds: bool = True, solver: str = "fatrop",
                    max_iter: int = DEFAULT_MAX_ITER, mass_scale: float = 1.0, lean: bool = False) -> TrajOptSolution:
    """Optimise what is left of a takeoff: ``ref`` over the intervals of lengths ``dt_s`` (K',), s, from its
    ``x0`` (a measured state), warm-started from ``warm`` (on the same intervals) and, with ``pin_footholds``,
    the footholds of the stances still to come held at ``warm``'s (docs/method.md, "Replanning during takeoff"),
    for a robot of ``mass_scale`` times the model's mass (an NLP parameter: the same built NLP at every scale).

    The NLP is :func:`remaining_problem`'s; one solver (no fallback: a replan that fails keeps the plan).
    Warm-started, the joint-torque bounds are posed once, at ``warm``'s poses (the plan in use: near the answer),
    and not posed again at the solution's.
    """
    prob = remaining_problem(spec, ref.contacts, ref.euler_seq, robot, solver, max_iter, lean)
    return _solved(prob, ref, spec, solver, dt_s=np.asarray(dt_s, dtype=float), warm=warm,
                   pin_footholds=pin_footholds and warm is not None, torque_passes=1 if warm is not None else TORQUE_PASSES,
                   mass_scale=float(mass_scale))


def clear_cache() -> None:
    """Forget built problems (the next solve pays the build again, as in a fresh process)."""
    _problem.cache_clear()


def is_finite_solution(sol: TrajOptSolution) -> bool:
    return bool(np.all(np.isfinite(sol.X)) and np.all(np.isfinite(sol.forces_world_n)) and math.isfinite(sol.objective))
