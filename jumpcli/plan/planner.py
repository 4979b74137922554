"""``plan``: motion spec -> reference -> trajectory optimisation -> 500 Hz plan with A, B, P.

The stages, each a frozen value:

    spec = load_motion(path)                      # MotionSpec
    ref  = build_reference(spec, robot)           # Reference (docs/method.md sec. 2)
    sol  = solve_takeoff(spec, ref, robot)        # TrajOptSolution (sec. 1)
    plan = make_plan(spec, ref, sol, robot)       # Plan: resampled at 500 Hz, A(t), B(t), P(t) (sec. 3-4)
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from jumpcli.plan import so3
from jumpcli.constants import CTRL_DT_S, GRAVITY_MPS2, N_FEET
from jumpcli.errors import InfeasibleError, InputError, SolverError
from jumpcli.plan.linearize import IDX_FEET, N_CONTROL, linearize_trajectory
from jumpcli.plan.motion import MotionSpec, TrackingWeights
from jumpcli.plan.reference import Reference, StartState, build_reference
from jumpcli.plan.riccati import (check_weights, expm_batched, integrate_riccati, piecewise_linear_ab,
                                  suggest_substeps, zoh_riccati)
from jumpcli.robots.params import RobotParams
from jumpcli.sim.measure import robot_params
from jumpcli.plan.srb import rotation_matrices
from jumpcli.plan.trajopt import DEFAULT_MAX_ITER, DEFAULT_SOLVER, TrajOptSolution, is_finite_solution, solve_takeoff

# A plan whose own liftoff misses the target by more than this is reported as
# infeasible: the optimiser did its best within f_max, friction and reach.
LANDING_MISS_TOL_M: float = 0.05
LANDING_MISS_TOL_FRACTION: float = 0.15
ROTATION_MISS_TOL_DEG: float = 20.0
# How the tracking matrices are computed (see :func:`resample_and_riccati`).
RICCATI_METHODS: tuple[str, ...] = ("discrete", "continuous")
DEFAULT_RICCATI: str = "discrete"
# A replan's Riccati recursion beyond its near part (resample_and_riccati ``fine_s``) steps this many control
# ticks at a time: 10 ms, the spacing of replans at the 100 Hz they aim at.
COARSE_RICCATI_TICKS: int = 5
# RK4 step of the predicted flight's torque-free rotation (predict_flight), s: the largest whole number of control
# ticks that keeps every bundled static and running motion's predicted touchdown attitude, on both bundled robots,
# within 0.005 deg of 0.5 ms steps. The attitude's error grows as the step squared (the rotation advances by the
# step's midpoint rate): barrel_roll's, the worst, is 0.0006 deg at 2 ms, 0.0025 at 4 ms, 0.0039 at 5 ms, 0.015 at
# 10 ms (the Go1's 0.0007, 0.0029, 0.0045, 0.018); the angle turned about the motion's axis stays within 2e-5 deg. No rollout reads the rotation (the flight and landing read the liftoff, the
# touchdown position and the flight time, closed form): it is the plan's record and the 20 deg rotation check. Half
# the 2 ms steps' cost: 0.3-0.5 ms of a static plan (platform_jump's 0.59 s flight, the flips' 0.69 s).
FLIGHT_ROTATION_STEP_S: float = 4e-3


@dataclass(frozen=True, eq=False)
class SolverStats:
    """What the NLP solver reported for this plan."""

    solver: str
    status: str
    success: bool
    iterations: int
    solve_time_ms: float
    build_time_ms: float
    objective: float


@dataclass(frozen=True, eq=False)
class Prediction:
    """Liftoff state of the plan and the ballistic flight that follows (SRB, no air drag).

    World frame, metres, seconds; ``omega_body_radps`` in the body frame.
    """

    liftoff_time_s: float
    liftoff_com_pos_m: np.ndarray
    liftoff_com_vel_mps: np.ndarray
    liftoff_R: np.ndarray
    liftoff_omega_body_radps: np.ndarray
    flight_time_s: float
    touchdown_time_s: float
    touchdown_com_pos_m: np.ndarray
    touchdown_com_vel_mps: np.ndarray
    touchdown_R: np.ndarray
    rotation_deg: float


@dataclass(frozen=True, eq=False)
class Tracking:
    """The plan resampled at the control rate, with its linearisation and Riccati matrices.

    M + 1 samples ``t_s`` = 0, ctrl_dt, ..., T (liftoff). Per sample: COM position and
    velocity (world), rotation body-to-world, body angular velocity, foot positions
    (4, 3) and ground forces (4, 3) in the world frame, stance flags; A (24, 24) and
    B (24, 12) of the continuous error dynamics (:mod:`jumpcli.plan.linearize`); P (24, 24) from
    the Riccati equation (:mod:`jumpcli.plan.riccati`) of ``riccati`` ("discrete": the sampled
    system's recursion, "continuous": the paper's RK4 integration). Q, R, P_f are the
    continuous weights used (the discrete recursion charges ``Q dt`` and ``R dt`` per tick).

    The tracking QP at sample k is ``min du^T qp_H[k] du + 2 s^T qp_G[k]^T du`` over the force
    constraints, whatever the method: ``qp_H`` (M+1, 12, 12), ``qp_G`` (M+1, 12, 24). For the
    continuous equation ``H = R`` and ``G = B^T P`` (the paper's eq. 13); for the discrete one
    ``H = R dt + B_d^T P_k+1 B_d`` and ``G = B_d^T P_k+1 A_d`` (the exact one-step cost-to-go);
    the last sample, held after liftoff, repeats the one before.
    """

    ctrl_dt_s: float
    t_s: np.ndarray
    com_pos_m: np.ndarray
    R: np.ndarray
    com_vel_mps: np.ndarray
    omega_body_radps: np.ndarray
    feet_m: np.ndarray
    forces_n: np.ndarray
    contact: np.ndarray
    A: np.ndarray
    B: np.ndarray
    P: np.ndarray
    Q: np.ndarray
    R_weight: np.ndarray
    P_final: np.ndarray
    riccati_substeps: int
    riccati: str
    qp_H: np.ndarray
    qp_G: np.ndarray


@dataclass(frozen=True, eq=False)
class Plan:
    """Everything ``jumpcli plan`` computes, as written to the plan file.

    Attributes:
        spec: the motion; reference: its reference trajectory.
        t_knots_s (N,), X (N, 12), forces_n (K, 4, 3), feet_m (K, 4, 3): the NLP solution.
        stats: solver statistics; prediction: liftoff and flight; tracking: the 500 Hz plan.
    """

    spec: MotionSpec
    reference: Reference
    t_knots_s: np.ndarray
    X: np.ndarray
    forces_n: np.ndarray
    feet_m: np.ndarray
    stats: SolverStats
    prediction: Prediction
    tracking: Tracking
    choices: tuple = ()
    """The :class:`jumpcli.plan.choices.Choice` values the planner chose for keys the motion file left out."""

    @property
    def target_landing_m(self) -> np.ndarray:
        return self.reference.target_com_world_m


def plan_motion(spec: MotionSpec, robot: RobotParams | None = None, solver: str = DEFAULT_SOLVER,
                max_iter: int = DEFAULT_MAX_ITER, start: StartState | None = None,
                riccati: str = DEFAULT_RICCATI) -> Plan:
    """Run the whole planning pipeline for ``spec``, from ``start`` (world frame) if given.

    Without ``start`` the takeoff starts from the motion's nominal initial state (see
    :func:`jumpcli.plan.reference.build_reference`); a running jump's trigger passes the state
    predicted at the start of the takeoff cycle.

    Raises:
        InfeasibleError: the target cannot be reached; SolverError: IPOPT or the Riccati integration failed.
    """
    from jumpcli.plan.choices import raise_push_for_clearance, resolve, takeoff_clearance_shortfall_m

    robot = robot or robot_params(spec.robot)
    spec, choices = resolve(spec, robot, start)
    measured: tuple[tuple[float, float], ...] = ()       # (push, shortfall m) of each plan the raise asked again
    while True:
        ref = build_reference(spec, robot, start)
        # The knee rule's passes keep the flight's clearance as the raise below measures it (trajopt's FlightShortfall).
        shortfall = (functools.partial(takeoff_clearance_shortfall_m, spec, robot, ref) if spec.terrain.boxes else None)
        sol = solve_takeoff(spec, ref, robot, solver=solver, max_iter=max_iter, flight_shortfall=shortfall)
        if not sol.success or not is_finite_solution(sol):
            raise SolverError(f"{spec.source}: takeoff optimisation failed: {sol.solver} returned {sol.status} after {sol.iterations} iterations")
        R_knots, prediction = _predicted(spec, ref, sol, robot)
        # The reference's flight cleared the terrain; the optimised one must too (its liftoff differs). Asked
        # before the tracking matrices are made: a raised push plans again, and only the last plan is tracked.
        raised = raise_push_for_clearance(
            _Flight(spec=spec, reference=ref, X=sol.X, prediction=prediction, choices=choices,
                    knee_folded=sol.knee_folded), robot, measured)
        if raised is None:
            return dataclasses.replace(_tracked(spec, ref, sol, R_knots, prediction, robot, riccati), choices=choices)
        spec, choices, measured = raised


@dataclass(frozen=True, eq=False)
class _Flight:
    """What :func:`jumpcli.plan.choices.raise_push_for_clearance` reads of a plan (and no tracking matrices)."""

    spec: MotionSpec
    reference: Reference
    X: np.ndarray
    prediction: Prediction
    choices: tuple
    knee_folded: bool = False
    """The takeoff's :attr:`jumpcli.plan.trajopt.TrajOptSolution.knee_folded`."""

    @property
    def target_landing_m(self) -> np.ndarray:
        return self.reference.target_com_world_m


def make_plan(spec: MotionSpec, ref: Reference, sol: TrajOptSolution, robot: RobotParams,
              riccati: str = DEFAULT_RICCATI) -> Plan:
    """Predict the flight, check it reaches the target, resample at 500 Hz and solve the Riccati equation."""
    R_knots, prediction = _predicted(spec, ref, sol, robot)
    return _tracked(spec, ref, sol, R_knots, prediction, robot, riccati)


def _predicted(spec: MotionSpec, ref: Reference, sol: TrajOptSolution,
               robot: RobotParams) -> tuple[np.ndarray, Prediction]:
    """The knots' rotations (N, 3, 3) and the predicted flight, checked to reach the target."""
    R_knots = rotation_matrices(ref.euler_seq, sol.X[:, 3:6])
    prediction = predict_flight(spec, ref, sol, R_knots, robot)
    _check_reaches_target(spec, ref, prediction, robot)
    return R_knots, prediction


def _tracked(spec: MotionSpec, ref: Reference, sol: TrajOptSolution, R_knots: np.ndarray, prediction: Prediction,
             robot: RobotParams, riccati: str) -> Plan:
    """The plan of :func:`make_plan` from its predicted flight: resampled at 500 Hz, with its Riccati matrices."""
    tracking = resample_and_riccati(spec, ref, sol, R_knots, robot, riccati=riccati)
    stats = SolverStats(solver=sol.solver, status=sol.status, success=sol.success, iterations=sol.iterations,
                        solve_time_ms=sol.solve_time_ms, build_time_ms=sol.build_time_ms, objective=sol.objective)
    return Plan(spec=spec, reference=ref, t_knots_s=ref.t_knots_s.copy(), X=sol.X, forces_n=sol.forces_world_n,
                feet_m=sol.feet_world_m, stats=stats, prediction=prediction, tracking=tracking)


def predict_flight(spec: MotionSpec, ref: Reference, sol: TrajOptSolution, R_knots: np.ndarray,
                   robot: RobotParams, step_s: float = FLIGHT_ROTATION_STEP_S, *, dt_s: np.ndarray | None = None,
                   liftoff_time_s: float | None = None) -> Prediction:
    """Ballistic COM flight to the target's touchdown height and torque-free rotation (RK4).

    ``dt_s`` (K,): the intervals' lengths when they are not the motion's (a replan's remaining horizon), s;
    ``liftoff_time_s``: the liftoff's time on the takeoff's clock (default the motion's takeoff duration).
    """
    x_lo = sol.X[-1]
    p, v, w = x_lo[0:3], x_lo[6:9], x_lo[9:12]
    z_td = float(ref.target_com_world_m[2])
    disc = v[2] ** 2 + 2.0 * GRAVITY_MPS2 * (p[2] - z_td)
    if disc < 0.0:
        raise InfeasibleError(f"{spec.source}: landing.target: the optimised liftoff (v_z {v[2]:.2f} m/s) never reaches "
                              f"the touchdown height {z_td:.3f} m")
    dT = (v[2] + math.sqrt(disc)) / GRAVITY_MPS2
    p_td = p + v * dT + 0.5 * np.array([0.0, 0.0, -GRAVITY_MPS2]) * dT ** 2
    v_td = v + np.array([0.0, 0.0, -GRAVITY_MPS2]) * dT
    axis = ref.axis_body
    # Rotation about the motion's axis: the takeoff's (Euler-integrated, as planned) then the flight's.
    if dt_s is None:
        angle0 = float(np.sum(sol.X[:-1, 9:12] @ axis) * spec.takeoff.dt_s)
    else:
        angle0 = float(np.sum((sol.X[:-1, 9:12] @ axis) * np.asarray(dt_s, dtype=float)))
    R, angle = _torque_free_rotation(R_knots[-1], w, robot.inertia_body_kgm2, axis, dT, step_s)
    angle += angle0
    T = spec.takeoff.duration_s if liftoff_time_s is None else float(liftoff_time_s)
    return Prediction(liftoff_time_s=T, liftoff_com_pos_m=p.copy(), liftoff_com_vel_mps=v.copy(), liftoff_R=R_knots[-1],
                      liftoff_omega_body_radps=w.copy(), flight_time_s=dT, touchdown_time_s=T + dT,
                      touchdown_com_pos_m=p_td, touchdown_com_vel_mps=v_td, touchdown_R=R,
                      rotation_deg=math.degrees(angle))


def _torque_free_rotation(R0: np.ndarray, w0: np.ndarray, inertia: np.ndarray, axis: np.ndarray, duration_s: float,
                          step_s: float) -> tuple[np.ndarray, float]:
    """Torque-free rigid-body rotation over ``duration_s``: the final rotation and the angle turned about ``axis``.

    Euler's equation ``I w' = -w x (I w)`` by RK4 (steps of at most ``step_s``), the rotation
    advanced by ``exp(h w_mid)`` per step (Rodrigues' formula, its series near zero). Plain float arithmetic, unrolled: a few
    hundred steps of 3-vectors cost far more in numpy's per-call overhead than in arithmetic. The four stages'
    ``w'`` and the step's exponential are written out in the loop rather than called as functions: the calls were
    a sixth of its time (a 0.5 s flight 0.78 -> 0.64 ms); the same operations in the same order, the same numbers.
    """
    n = max(1, int(math.ceil(duration_s / step_s)))
    h = float(duration_s) / n
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = np.asarray(inertia, dtype=float).tolist()
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = np.linalg.inv(np.asarray(inertia, dtype=float)).tolist()
    ax, ay, az = (float(v) for v in axis)
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(R0, dtype=float).tolist()
    x, y, z = (float(v) for v in w0)
    angle = 0.0
    hh, h6 = 0.5 * h, h / 6.0
    sqrt, sin, cos = math.sqrt, math.sin, math.cos
    stages = ((hh, 2.0), (hh, 2.0), (h, 1.0))        # k2, k3, k4: where each is taken, its weight
    for _ in range(n):
        # k1 .. k4: w' = I^-1 (-(w x I w)) at each stage's rate; (ux, uy, uz) sums k1 + 2 k2 + 2 k3 + k4 in that order.
        ix, iy, iz = a00 * x + a01 * y + a02 * z, a10 * x + a11 * y + a12 * z, a20 * x + a21 * y + a22 * z
        cx, cy, cz = z * iy - y * iz, x * iz - z * ix, y * ix - x * iy
        kx, ky, kz = b00 * cx + b01 * cy + b02 * cz, b10 * cx + b11 * cy + b12 * cz, b20 * cx + b21 * cy + b22 * cz
        ux, uy, uz = kx, ky, kz
        for c, weight in stages:
            sx, sy, sz = x + c * kx, y + c * ky, z + c * kz
            ix, iy, iz = a00 * sx + a01 * sy + a02 * sz, a10 * sx + a11 * sy + a12 * sz, a20 * sx + a21 * sy + a22 * sz
            cx, cy, cz = sz * iy - sy * iz, sx * iz - sz * ix, sy * ix - sx * iy
            kx, ky, kz = b00 * cx + b01 * cy + b02 * cz, b10 * cx + b11 * cy + b12 * cz, b20 * cx + b21 * cy + b22 * cz
            ux, uy, uz = ux + weight * kx, uy + weight * ky, uz + weight * kz      # 1.0 * k is k exactly
        nx, ny, nz = x + h6 * ux, y + h6 * uy, z + h6 * uz
        px, py, pz = hh * (x + nx), hh * (y + ny), hh * (z + nz)
        angle += px * ax + py * ay + pz * az
        # exp of the step's rotation vector (px, py, pz) by Rodrigues' formula.
        th2 = px * px + py * py + pz * pz
        if th2 < 1e-12:
            a, b = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0
        else:
            th = sqrt(th2)
            a, b = sin(th) / th, (1.0 - cos(th)) / th2
        e00, e01, e02 = 1.0 - b * (py * py + pz * pz), -a * pz + b * px * py, a * py + b * px * pz
        e10, e11, e12 = a * pz + b * px * py, 1.0 - b * (px * px + pz * pz), -a * px + b * py * pz
        e20, e21, e22 = -a * py + b * px * pz, a * px + b * py * pz, 1.0 - b * (px * px + py * py)
        # R <- R E, row by row, written out (a comprehension over the rows and columns cost as much as the rest).
        r00, r01, r02 = (r00 * e00 + r01 * e10 + r02 * e20, r00 * e01 + r01 * e11 + r02 * e21,
                         r00 * e02 + r01 * e12 + r02 * e22)
        r10, r11, r12 = (r10 * e00 + r11 * e10 + r12 * e20, r10 * e01 + r11 * e11 + r12 * e21,
                         r10 * e02 + r11 * e12 + r12 * e22)
        r20, r21, r22 = (r20 * e00 + r21 * e10 + r22 * e20, r20 * e01 + r21 * e11 + r22 * e21,
                         r20 * e02 + r21 * e12 + r22 * e22)
        x, y, z = nx, ny, nz
    return np.array([[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]]), angle


def _check_reaches_target(spec: MotionSpec, ref: Reference, pred: Prediction, robot: RobotParams) -> None:
    target = ref.target_com_world_m
    miss = float(np.linalg.norm(pred.touchdown_com_pos_m[:2] - target[:2]))
    dist = float(np.linalg.norm(target[:2] - ref.x0[:2]))
    tol = max(LANDING_MISS_TOL_M, LANDING_MISS_TOL_FRACTION * dist)
    rot_miss = abs(pred.rotation_deg - spec.rotation.angle_deg)
    # A turn the takeoff cannot give usually costs the landing too: the rotation is named first then.
    if rot_miss > ROTATION_MISS_TOL_DEG:
        raise InfeasibleError(
            f"{spec.source}: rotation.angle_deg: the best takeoff rotates {pred.rotation_deg:.0f} deg of the "
            f"{spec.rotation.angle_deg:.0f} deg asked for{_off_principal_note(ref.axis_body, robot)}"
            + (f"; it lands {miss:.2f} m from landing.target" if miss > tol else ""))
    if miss > tol:
        raise InfeasibleError(
            f"{spec.source}: landing.target: the best takeoff within f_max, friction and leg reach lands at "
            f"({pred.touchdown_com_pos_m[0]:.2f}, {pred.touchdown_com_pos_m[1]:.2f}) m, {miss:.2f} m from the target")


# An axis further than this from every principal axis of the robot's inertia is named in a rotation's refusal.
PRINCIPAL_AXIS_TOL_DEG: float = 10.0


def _off_principal_note(axis_body: np.ndarray, robot: RobotParams) -> str:
    """Why a turn about ``axis_body`` (3,) unit, body frame, may not come out: "" if it is within
    :data:`PRINCIPAL_AXIS_TOL_DEG` of a principal axis of ``robot``'s inertia, else a clause saying how far it is.
    In a torque-free flight only a spin about a principal axis keeps its axis (any other precesses: a Mini Cheetah
    turn of 360 deg about body [1, 1, 0] came out at 189 deg)."""
    _, vectors = np.linalg.eigh(np.asarray(robot.inertia_body_kgm2, dtype=float))
    a = np.asarray(axis_body, dtype=float)
    off_deg = math.degrees(math.acos(min(1.0, float(np.max(np.abs(vectors.T @ a))))))
    if off_deg <= PRINCIPAL_AXIS_TOL_DEG:
        return ""
    return (f" (rotation.axis is {off_deg:.0f} deg from the nearest principal axis of the robot's inertia; a body in "
            "flight spins about a fixed axis only about a principal one: turn about roll, pitch or yaw)")


def tracking_weights(w: TrackingWeights) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Q (24, 24), R (12, 12), P_f (24, 24) of the VBOC from the motion's tracking weights (``P_f``
    without the landing miss, :func:`landing_miss_weight`, which needs the plan)."""
    q = np.concatenate([np.full(3, w.pos), np.full(3, w.rot), np.full(3, w.vel), np.full(3, w.omega),
                        np.full(3 * N_FEET, w.feet)])
    pf = np.concatenate([np.full(3, w.final_pos), np.full(3, w.final_rot), np.full(3, w.final_vel),
                         np.full(3, w.final_omega), np.full(3 * N_FEET, w.feet)])
    return np.diag(q), w.force * np.eye(N_CONTROL), np.diag(pf)


@functools.lru_cache(maxsize=32)
def _discrete_weights(w: TrackingWeights, ctrl_dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The discrete recursion's ``Q dt`` (24, 24) and ``R dt`` (12, 12) of the weights ``w``, checked once
    (:func:`jumpcli.plan.riccati.check_weights`) for every plan and replan that uses them; read-only."""
    Q, R_w, _ = tracking_weights(w)
    Q_d, R_d = Q * ctrl_dt_s, R_w * ctrl_dt_s
    check_weights(Q_d, R_d)
    for a in (Q_d, R_d):
        a.setflags(write=False)
    return Q_d, R_d


def landing_miss_weight(x_liftoff: np.ndarray, z_touchdown_m: float, axis_body: np.ndarray, w_land: float,
                        w_turn: float) -> np.ndarray:
    """(24, 24) ``J^T W J``: the cost of the touchdown miss a liftoff error causes, to first order.

    ``J`` (3, 24) maps the error state at liftoff (:func:`jumpcli.plan.linearize.error_state`) to the
    miss at touchdown of the ballistic flight from the planned liftoff ``x_liftoff`` (12,) [p, Theta,
    v, w] (world p, v; body w) to the height ``z_touchdown_m``, with the flight time ``T`` and its
    change ``dT = (dp_z + T dv_z) / (g T - v_z)``: the horizontal COM miss ``dp_xy + T dv_xy + v_xy dT``
    (weight ``w_land``, per m^2) and the turn about ``axis_body`` (3,) unit, body, missed:
    ``a . eta + T a . dw + (a . w) dT`` (weight ``w_turn``, per rad^2; the flight's spin held).
    """
    p, v, w = x_liftoff[0:3], x_liftoff[6:9], x_liftoff[9:12]
    a = np.asarray(axis_body, dtype=float)
    disc = max(v[2] ** 2 + 2.0 * GRAVITY_MPS2 * (p[2] - z_touchdown_m), 0.0)
    T = (v[2] + math.sqrt(disc)) / GRAVITY_MPS2
    # d(flight time)/d(z, v_z): the touchdown root moves by the height or speed error over the fall's speed.
    fall_mps = max(GRAVITY_MPS2 * T - v[2], 1e-9)
    dT = np.zeros(24)
    dT[2], dT[8] = 1.0 / fall_mps, T / fall_mps
    J = np.zeros((3, 24))
    for i in (0, 1):
        J[i] = v[i] * dT
        J[i, i] += 1.0
        J[i, 6 + i] += T
    J[2] = float(w @ a) * dT
    J[2, 3:6] += a
    J[2, 9:12] += T * a
    return J.T @ np.diag([w_land, w_land, w_turn]) @ J


def landing_tilt_weight(x_liftoff: np.ndarray, R_liftoff: np.ndarray, z_touchdown_m: float, axis_body: np.ndarray,
                        inertia_body_kgm2: np.ndarray, w_tilt: float) -> np.ndarray:
    """(24, 24) ``J^T J w_tilt``: the cost of the tilt off the turn's axis a liftoff attitude or spin error leaves at
    touchdown, to first order, through the torque-free flight.

    Over the ballistic flight's time ``T`` (as :func:`landing_miss_weight`'s) the attitude error ``eta`` and the
    body rate error ``dw`` of the single rigid body (inertia ``inertia_body_kgm2``, body frame) spinning at the
    planned liftoff rate ``w`` follow Euler's equations linearised about it, ``eta' = -w x eta + dw``,
    ``I dw' = (I w) x dw - w x (I dw)``: ``[eta_T, dw_T] = exp(A T) [eta, dw]``. ``J``'s rows are ``eta_T``'s
    components that tip the robot at touchdown (perpendicular to the world vertical there, ``R_td^T e_z`` with
    ``R_td = R_liftoff exp(w T)``) other than the turn about ``axis_body`` (3,) unit, which
    :func:`landing_miss_weight` weighs. Why: a flip about the whole robot's intermediate principal axis (a
    backflip's pitch axis: 0.074 < 0.258 < 0.298 kg m^2) is an unstable spin: over the Mini Cheetah's 0.68 s
    flight a roll rate at liftoff tilts the touchdown 3.2 times as much as a rigid turn at that rate would (its
    roll and yaw rates grow as ``exp(4.8 T)``), and weighed only as the diagonal's attitude and rate errors
    the tracker traded it for the landing position: pushed sideways at 80 N it left at 0.53 rad/s of
    roll and landed on its side; weighed through the flight, at a roll and yaw that cancel at touchdown.
    """
    p, v, w = x_liftoff[0:3], x_liftoff[6:9], np.asarray(x_liftoff[9:12], dtype=float)
    disc = max(v[2] ** 2 + 2.0 * GRAVITY_MPS2 * (p[2] - z_touchdown_m), 0.0)
    T = (v[2] + math.sqrt(disc)) / GRAVITY_MPS2
    inertia = np.asarray(inertia_body_kgm2, dtype=float)
    A = np.zeros((6, 6))
    A[:3, :3] = -so3.hat(w)
    A[:3, 3:] = np.eye(3)
    A[3:, 3:] = np.linalg.solve(inertia, so3.hat(inertia @ w) - so3.hat(w) @ inertia)
    Phi = expm_batched((A * T)[None])[0]
    up = (np.asarray(R_liftoff, dtype=float) @ so3.exp(w * T)).T @ np.array([0.0, 0.0, 1.0])
    a = np.asarray(axis_body, dtype=float)
    turn = a - (a @ up) * up                      # the axis's part that tips the robot (its turn: landing_miss_weight)
    if float(turn @ turn) > 1e-12:
        rows = [np.cross(up, turn / math.sqrt(float(turn @ turn)))]
    else:                                         # a turn about the vertical: every tilt is off its axis
        e = np.eye(3)[int(np.argmin(np.abs(up)))]
        first = np.cross(up, e) / np.linalg.norm(np.cross(up, e))
        rows = [first, np.cross(up, first)]
    J = np.zeros((len(rows), 24))
    for i, r in enumerate(rows):
        J[i, 3:6], J[i, 9:12] = r @ Phi[:3, :3], r @ Phi[:3, 3:]
    return w_tilt * (J.T @ J)


def resample_and_riccati(spec: MotionSpec, ref: Reference, sol: TrajOptSolution, R_knots: np.ndarray,
                         robot: RobotParams, ctrl_dt_s: float = CTRL_DT_S, riccati: str = DEFAULT_RICCATI,
                         t_knots_s: np.ndarray | None = None, fine_s: float | None = None) -> Tracking:
    """Linearly interpolate the plan at the control rate (rotations on SO(3)), then A, B, P and the QP's matrices.

    ``riccati`` "discrete" (the default): the error dynamics linearised at each tick's sample
    are discretised exactly for a force held over the tick (:func:`jumpcli.plan.riccati.zoh_discretize`)
    and the finite-horizon discrete Riccati recursion of that sampled system gives P
    (:func:`jumpcli.plan.riccati.discrete_riccati`): exact for the 500 Hz controller, no substeps,
    never stiff. "continuous": the paper's differential Riccati equation by RK4, with the
    substeps its stiffness at P_f asks for (:func:`jumpcli.plan.riccati.suggest_substeps`).

    ``t_knots_s`` (K+1,): the knots' times from 0, s, when the intervals are not the motion's uniform
    ones (a replan's remaining horizon, its first interval cut short); their span is a whole number of
    control periods. The exponentials are formed on the states that move alone (the feet's error rows of
    A and B are zero: :func:`jumpcli.plan.riccati.zoh_discretize` ``moving_rows``).

    ``fine_s`` (a replan's, "discrete" only): the recursion runs tick by tick over the first ``fine_s``
    seconds and up to the last change of the stance only (more by up to a coarse step, so that the rest
    divides evenly: no coarse step holds a foot's touchdown or liftoff); beyond, the next replan
    takes over before the robot gets there, and it steps :data:`COARSE_RICCATI_TICKS` ticks at a time
    (each step's system the exact discretisation over the step of the mean of the linearisations at its
    ends, its weights ``Q`` and ``R`` times the step). The near part's recursion starts from the coarse one's P
    there; a far tick's QP matrices are its coarse step's (the cost-to-go of a force held over the step:
    only a next replan that fails leaves the robot there), its P the one at the step's start.
    None (the default): tick by tick throughout.
    """
    if riccati not in RICCATI_METHODS:
        raise InputError(f"--riccati: unknown method {riccati!r} (choose {', '.join(RICCATI_METHODS)})")
    if t_knots_s is None:
        dt = spec.takeoff.dt_s
        K = spec.takeoff.intervals
        T = spec.takeoff.duration_s
        M = int(round(T / ctrl_dt_s))
        t = np.linspace(0.0, T, M + 1)
        k = np.minimum((t / dt).astype(int), K - 1)
        s = np.clip(t / dt - k, 0.0, 1.0)
    else:
        t_knots = np.asarray(t_knots_s, dtype=float)
        K = len(t_knots) - 1
        T = float(t_knots[-1])
        M = int(round(T / ctrl_dt_s))
        t = np.linspace(0.0, T, M + 1)
        k = np.clip(np.searchsorted(t_knots, t + 1e-12, side="right") - 1, 0, K - 1)
        s = np.clip((t - t_knots[k]) / (t_knots[k + 1] - t_knots[k]), 0.0, 1.0)
    X = sol.X
    lerp = lambda a, b: (1.0 - s)[:, None] * a + s[:, None] * b  # noqa: E731
    com_pos = lerp(X[k, 0:3], X[k + 1, 0:3])
    com_vel = lerp(X[k, 6:9], X[k + 1, 6:9])
    omega = lerp(X[k, 9:12], X[k + 1, 9:12])
    R = so3.interpolate(R_knots[k], R_knots[k + 1], s)
    contact = ref.contacts[k]
    feet = sol.feet_world_m[k]
    # Forces are per interval; interpolate between consecutive intervals while the foot stays down.
    f_now = sol.forces_world_n[k]
    f_next = sol.forces_world_n[np.minimum(k + 1, K - 1)]
    stays = contact & ref.contacts[np.minimum(k + 1, K - 1)]
    forces = np.where(stays[:, :, None], (1.0 - s)[:, None, None] * f_now + s[:, None, None] * f_next, f_now)
    forces = np.where(contact[:, :, None], forces, 0.0)
    A, B = linearize_trajectory(com_pos, R, com_vel, omega, feet, forces, contact, robot.mass_kg,
                                robot.inertia_body_kgm2)
    Q, R_w, P_f = tracking_weights(spec.tracking)
    if contact[-1].all():
        # A takeoff that ends on all four feet can still steer where it lands; one ending on two (a
        # trot's, a bound's) has its forces at the legs' limits, and the term made it land further off.
        # The turn missed about the axis, by the share of it that tips the robot over (a flip's, a roll's:
        # 1 - a_z^2 of the body axis), where the motion turns: a yaw turn missed only changes the heading,
        # which the diagonal's final_rot keeps (weighted as a flip's, it cost the Go1's spin off the
        # platform a foot on the platform's edge, and a heading weight that stiff on a jump that does not
        # turn made OSQP's liftoff QP ill-conditioned for nothing).
        a_z = float(ref.axis_body[2])
        w_turn = spec.tracking.landing_rot * (1.0 - a_z * a_z) if ref.angle_total_rad != 0.0 else 0.0
        P_f = P_f + landing_miss_weight(X[-1], float(ref.target_com_world_m[2]), ref.axis_body,
                                        spec.tracking.landing_pos, w_turn)
        if w_turn > 0.0:
            # The tilt off the axis through the torque-free flight, by the same weight (a flip's, a roll's).
            P_f = P_f + landing_tilt_weight(X[-1], R_knots[-1], float(ref.target_com_world_m[2]), ref.axis_body,
                                            robot.inertia_body_kgm2, w_turn)
    if riccati == "discrete":
        # The force of tick k is held over [t_k, t_k+1] with the stance of sample k: that sample's
        # linearisation, discretised exactly over the tick.
        # Foot states are uncontrollable (dp_i' = 0): P is only semidefinite there, allow rounding.
        Q_d, R_d = _discrete_weights(spec.tracking, float(ctrl_dt_s))
        c = COARSE_RICCATI_TICKS
        n_far = 0
        if fine_s is not None:
            # Coarse steps only over the last stance (none holds a foot's touchdown or liftoff within it).
            changes = np.flatnonzero(np.any(contact[1:] != contact[:-1], axis=1))
            near = max(int(math.ceil(fine_s / ctrl_dt_s - 1e-9)), int(changes[-1]) + 1 if changes.size else 0)
            n_far = (M - min(M, near)) // c
        if n_far < 2:
            P, S, G = zoh_riccati(A[:-1], B[:-1], ctrl_dt_s, IDX_FEET.start, Q_d, R_d, P_f, psd_tol=1e-6,
                                  checked_QR=True)
        else:
            P, S, G = _coarse_far_riccati(spec, A, B, Q_d, R_d, P_f, ctrl_dt_s, M - n_far * c, n_far)
        qp_H = np.concatenate([S, S[-1:]])
        qp_G = np.concatenate([G, G[-1:]])
        substeps = 0
    else:
        substeps = suggest_substeps(A[-1], B[-1], R_w, P_f, ctrl_dt_s)
        P = integrate_riccati(piecewise_linear_ab(t, A, B), t, Q, R_w, P_f, substeps=substeps, psd_tol=1e-6)
        qp_H = np.broadcast_to(R_w, (M + 1, N_CONTROL, N_CONTROL)).copy()
        qp_G = np.einsum("nji,njk->nik", B, P)
    return Tracking(ctrl_dt_s=ctrl_dt_s, t_s=t, com_pos_m=com_pos, R=R, com_vel_mps=com_vel, omega_body_radps=omega,
                    feet_m=feet, forces_n=forces, contact=contact, A=A, B=B, P=P, Q=Q, R_weight=R_w, P_final=P_f,
                    riccati_substeps=substeps, riccati=riccati, qp_H=qp_H, qp_G=qp_G)


def _coarse_far_riccati(spec: MotionSpec, A: np.ndarray, B: np.ndarray, Q_d: np.ndarray, R_d: np.ndarray,
                        P_f: np.ndarray, ctrl_dt_s: float, n_near: int,
                        n_far: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`resample_and_riccati`'s recursion with ``fine_s``: tick by tick over the first ``n_near`` ticks,
    then ``n_far`` coarse steps of :data:`COARSE_RICCATI_TICKS` ticks. ``A``, ``B`` (M+1, ...): the samples'
    linearisation; returns ``P`` (M+1, 24, 24), ``S`` (M, 12, 12), ``G`` (M, 12, 24) as
    :func:`jumpcli.plan.riccati.discrete_riccati` does, a far tick's ``S`` and ``G`` its coarse step's (the
    cost-to-go of a force held over the step) and its ``P`` the one at the step's start."""
    c = COARSE_RICCATI_TICKS
    nodes = n_near + c * np.arange(n_far)
    # A coarse step's system: the mean of the linearisations at its ends (second order in the step, where its
    # start's alone is first order), discretised exactly over it.
    Q_c, R_c = _discrete_weights(spec.tracking, float(c * ctrl_dt_s))
    # One recursion through the near ticks and then the coarse steps (the same steps as the coarse recursion
    # followed by the near one from its P, set up and checked once).
    P, S, G = zoh_riccati(A[:n_near], B[:n_near], ctrl_dt_s, IDX_FEET.start, Q_d, R_d, P_f, psd_tol=1e-6,
                          checked_QR=True, then=(0.5 * (A[nodes] + A[nodes + c]), 0.5 * (B[nodes] + B[nodes + c]),
                                                 c * ctrl_dt_s, Q_c, R_c))
    return (np.concatenate([P[:n_near], np.repeat(P[n_near:-1], c, axis=0), P[-1:]]),
            np.concatenate([S[:n_near], np.repeat(S[n_near:], c, axis=0)]),
            np.concatenate([G[:n_near], np.repeat(G[n_near:], c, axis=0)]))
