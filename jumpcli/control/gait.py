"""Locomotion: pronk, bound and trot at a commanded forward speed (issue 5, first part).

A controller of our own that takes the simulated robot from standing to a steady gait at 0 to
its top speed (:attr:`jumpcli.robots.params.RobotParams.top_speed_mps`) forward on flat ground. Three parts, all at the 500 Hz
control rate (:data:`jumpcli.constants.CTRL_DT_S`, torques held in between):

- **Gait clock** (:meth:`LocomotionController.phase`): period and duty factor per gait; a
  foot ``k`` is scheduled in stance while ``(phase - offset_k) mod 1 < duty``. Offsets:
  pronk all four together, bound fronts then hinds, trot the diagonals front-right + hind-left
  then front-left + hind-right (which leg is where: from its hip, :func:`jumpcli.plan.motion.gait_groups`).
  Phase 0 is the start of a cycle: the touchdown of the first group (all feet for the
  pronk, the fronts for the bound, FR+HL for the trot). A jump trigger plans "the gait's
  next cycle" from :attr:`GaitPhase.time_to_next_cycle_s`.
- **Stance forces** (:class:`ConvexMPC`): a short-horizon QP on the single-rigid-body
  model (docs/method.md sec. 1) with the linearisation of Di Carlo et al., "Dynamic Locomotion
  in the MIT Cheetah 3 Through Convex Model-Predictive Control" (IROS 2018): roll and pitch
  small, so the Euler rates are ``Rz(yaw)^T w`` and the inertia is taken at the current
  attitude; lever arms from the feet (current footholds, planned touchdowns) to the
  reference COM. Friction pyramid, normal-force bounds, zero force for feet scheduled in
  swing. Solved every :attr:`GaitParams.mpc_every_ticks` ticks (and at once when a foot's
  contact state changes): condensed onto the stance feet's forces and solved exactly by DAQP
  (or, :attr:`GaitParams.mpc_solver`, the sparse QP by OSQP, warm-started). A one-step QP cannot balance a bound or
  a pronk (a front pair alone pitches the trunk, a flight phase must be paid for in the
  stance before it); a horizon of one gait cycle sees both.
- **Legs**: a stance foot's force ``f`` (ground on robot, world) becomes
  ``tau = bias - J^T f`` (or whole-body inverse dynamics, :attr:`GaitParams.torque_mapping`);
  a swing foot follows a world-frame trajectory (smoothstep in x, y; up to the apex and
  down in z) from its liftoff point to a Raibert touchdown point
  ``hip(t_td) + v T_stance / 2 + k (v - v_cmd)``, tracked by ``J^T`` of a world-frame
  spring-damper (or joint PD on the closed-form IK, :attr:`GaitParams.swing_control`)
  with the trajectory's velocity as feed-forward. The caller clips the torques at the motor limits
  (:meth:`jumpcli.sim.simulation.Simulation.clamp_torques`, as ``sim.step`` does). Measured contact
  switches a late swing foot that touches down to stance and keeps a scheduled stance foot
  that has not touched down yet reaching down (up to a time-out), which keeps MuJoCo's real
  contacts and the clock in step.

Entry points: :class:`GaitParams`, :class:`LocomotionController`, :func:`run_gait`.

Tuning (on the Mini Cheetah, flat ground; ``run_gait`` at 0.5, 1.0 and 1.3 m/s for every gait,
on ground friction 1.0 and 0.4, with a 2 kg payload, masses +-10 %, a 0.5 s ramp, 60 N lateral
pushes and 12 s runs; all held). The robot-sized values are rules of :class:`jumpcli.robots.params.RobotParams`
that give these on the Mini Cheetah (:meth:`GaitParams.resolved`): the period (dynamic similarity),
swing height, body height (the stand COM height), Raibert bound, force bound and swing gains.

- period 0.25 s, duty 0.5 for all three gaits. With 0.30 s and softer swing gains
  (500 N/m) the 1.3 m/s pronk put the front feet about 13 cm ahead of the hips at
  touchdown; with the body compressed and the feet sunk 2 cm into MuJoCo's soft contact,
  a nearly horizontal front shank touched the ground. With the final gains 0.30 s holds,
  with less margin (lowest COM 0.255 m against 0.270 m).
- QP weights: MIT's convex-MPC weights (roll, pitch 0.25; forces 4e-5) let the bound run
  7-10 % slow with 12-17 deg pitch swings; with the force regulariser at 4e-6 (towards
  each foot's static share) and roll, pitch 1 it holds speed within 3 % and pitch within
  5 deg.
- ``mu`` 0.4 (MIT's MPC): the QP must not count on more friction than the ground has.
- Cartesian swing gains 2000 N/m, 40 N s/m: at 500 N/m the foot lagged its trajectory by
  up to 5 cm and came down late and fast (the landing spike was twice the commanded force).

Frames and units: world z up, SI, angles in rad; per-foot arrays in the robot file's leg order,
(12,) joint arrays in its joint order; forces are those the
ground applies ON the robot. Only :mod:`jumpcli.sim.simulation` touches MuJoCo; this module
composes its public methods.
"""

from __future__ import annotations

import math
import time
import dataclasses
from dataclasses import dataclass, fields
from typing import Any, Callable

import numpy as np
import osqp
import scipy.sparse as sparse

from jumpcli.constants import CTRL_DT_S, GRAVITY_MPS2, N_FEET, N_JOINTS
from jumpcli.control.takeoff import OsqpOutputToStderr, dense_qp_solve, osqp_calls
from jumpcli.errors import InputError, SimulationError, SolverError, check_range
from jumpcli.robots.params import RobotParams
from jumpcli.sim.simulation import MeasuredState, Simulation

__all__ = [
    "GAITS",
    "gait_offsets",
    "TORQUE_MAPPINGS",
    "GaitParams",
    "GaitPhase",
    "ConvexMPC",
    "MPCSolution",
    "LocomotionController",
    "TickInfo",
    "GaitRun",
    "run_gait",
    "speed_ramp",
    "euler_zyx",
    "SWING_CONTROLS",
    "MPC_SOLVERS",
]


def _inverse_dynamics_map() -> Callable[[Simulation, np.ndarray, np.ndarray], np.ndarray]:
    """The takeoff's inverse-dynamics force-to-torque map (one compiled call giving the numbers of
    :meth:`Simulation.inverse_dynamics_torques`, which is plain Python), imported when a gait first asks for it."""
    from jumpcli.control.takeoff_phase import TORQUE_MAPPINGS

    return TORQUE_MAPPINGS["inverse-dynamics"]


GAITS: tuple[str, ...] = ("pronk", "bound", "trot")
TORQUE_MAPPINGS: tuple[str, ...] = ("jacobian-transpose", "inverse-dynamics")
SWING_CONTROLS: tuple[str, ...] = ("cartesian", "joint")
# How ConvexMPC solves its QP: "daqp" (condensed to the stance forces, dense, exact) or "osqp" (sparse, ADMM).
MPC_SOLVERS: tuple[str, ...] = ("daqp", "osqp")

# Duty factor of every gait (see "Tuning" in the module docstring).
_DUTY: float = 0.5
# The GaitParams fields left at None are the robot's (GaitParams.resolved).
_ROBOT_FIELDS: tuple[str, ...] = ("period_s", "swing_height_m", "body_height_m", "f_max_n", "raibert_max_m",
                                  "swing_kp", "swing_kd", "swing_kp_cartesian", "swing_kd_cartesian")


def gait_offsets(gait: str, robot: RobotParams) -> tuple[float, float, float, float]:
    """(4,) stance-start phase of each foot (the robot's leg order), fractions of the period: 0 for the
    group that touches down first (:func:`jumpcli.plan.motion.gait_groups`), 0.5 for the other; all 0 for a pronk."""
    from jumpcli.plan.motion import gait_groups

    first, _ = gait_groups(gait, robot.leg_front, robot.leg_left)
    return tuple(0.0 if f else 0.5 for f in first.tolist())  # type: ignore[return-value]

# MPC state x = [Theta (roll, pitch, yaw), p (3), w_world (3), v (3)]; control u = [f_FR..f_HL].
_NX: int = 12
_NU: int = 3 * N_FEET
_ROWS_PER_FOOT: int = 5
_SOLVED = frozenset({"solved", "solved inaccurate"})
_OSQP_INFTY = float(osqp.constant("OSQP_INFTY"))
# Damping of the swing legs' least-squares joint rates, m^2: negligible against J J^T (~0.01-0.04 m^2
# for a bent leg), decisive only near a straight leg.
_DLS_DAMPING = 1e-4



# --------------------------------------------------------------------------- parameters


def _fail(name: str, problem: str, value: Any) -> InputError:
    return InputError(f"gait params: {name}: {problem}, got {value!r}")


def _check_number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> float:
    return check_range(name, value, lo, hi, _fail, lo_open=lo_open, unit=unit)


def _check_speed(speed_mps: Any, top_speed_mps: float, name: str = "speed_mps") -> float:
    if isinstance(speed_mps, bool) or not isinstance(speed_mps, (int, float)) or not math.isfinite(speed_mps):
        raise InputError(f"{name}: expected a finite number of m/s, got {speed_mps!r}")
    # The speed ramp's smoothstep may end a rounding error above its target (1.2500000000000002).
    if not 0.0 <= speed_mps <= top_speed_mps + 1e-9:
        raise InputError(f"{name}: must be between 0 and {top_speed_mps:g} m/s, got {speed_mps!r}")
    return min(float(speed_mps), top_speed_mps)


@dataclass(frozen=True)
class GaitParams:
    """A gait and every gain of :class:`LocomotionController`; validated (InputError naming the field).

    Fields left at None are the robot's, by the rules of :class:`jumpcli.robots.params.RobotParams`
    (:meth:`resolved`, which :class:`LocomotionController` applies): the period, swing height, body
    height (the stand COM height), force bound, Raibert bound and swing gains.

    Attributes:
        gait: "pronk", "bound" or "trot".
        period_s: gait cycle, s (0.15-1.0); the robot's: ``1.43 sqrt(h_hip / g)``.
        duty: fraction of the cycle each foot is in stance (0.2-0.8).
        swing_height_m: apex of the swing foot above the higher of liftoff and touchdown, m.
        body_height_m: commanded COM height above the ground, m (within the robot's range).
        mu: friction coefficient the QP assumes (below the simulated ground's, on purpose).
        f_min_n, f_max_n: normal-force bounds of a stance foot, N.
        mpc_horizon: QP horizon, steps; with ``mpc_dt_s`` None each step is
            ``period_s / mpc_horizon`` (the horizon is one gait cycle).
        mpc_dt_s: QP step, s (None: see above).
        mpc_every_ticks: the QP is solved every this many control ticks (and whenever a
            foot's stance state changes); in between the last solution's first forces hold.
        q_weights: (12,) QP state weights on roll, pitch, yaw [1/rad^2], x, y, z [1/m^2],
            world angular velocity [s^2/rad^2], velocity [s^2/m^2].
        r_weight: QP weight on the deviation of each force from its static share, 1/N^2.
        raibert_gain_s: velocity feedback of the foot placement, m per m/s.
        raibert_max_m: bound on the foothold's offset from the neutral point (per axis), m.
        swing_control: how a swing foot follows its trajectory: "cartesian" (``J^T`` of a
            world-frame spring-damper on the foot, :attr:`swing_kp_cartesian`,
            :attr:`swing_kd_cartesian`) or "joint" (joint PD on the closed-form IK,
            :attr:`swing_kp`, :attr:`swing_kd`). Both add the bias torques.
        swing_kp, swing_kd: (3,) joint PD of a swing leg (abad, hip, knee), N m/rad, N m s/rad.
        swing_kp_cartesian, swing_kd_cartesian: (3,) world x, y, z gains of the Cartesian
            swing control, N/m and N s/m.
        position_error_max_m: the reference position (the integrated command) is kept this
            close to the measured one in x and y, m.
        early_touchdown_fraction: after this fraction of its swing, a foot that touches the
            ground switches to stance.
        late_touchdown_s: a scheduled stance foot without contact keeps reaching down at
            ``touchdown_probe_mps`` for at most this long, s, then counts as stance anyway.
        touchdown_probe_mps: downward speed of a late foot, m/s.
        torque_mapping: "jacobian-transpose" (``bias - J^T f``) or "inverse-dynamics"
            (:meth:`jumpcli.sim.simulation.Simulation.inverse_dynamics_torques`).
        mpc_solver: how the QP is solved (:class:`ConvexMPC`): "daqp" (exact, condensed onto the
            stance forces; the default) or "osqp" (the sparse QP by ADMM to ``osqp_eps``).
        osqp_eps: OSQP's absolute and relative tolerance.
        osqp_max_iter: OSQP's iteration cap per solve.
    """

    gait: str = "trot"
    period_s: float | None = None
    duty: float | None = None
    swing_height_m: float | None = None
    body_height_m: float | None = None
    mu: float = 0.4
    f_min_n: float = 0.0
    f_max_n: float | None = None
    mpc_horizon: int = 10
    mpc_dt_s: float | None = None
    mpc_every_ticks: int = 5
    q_weights: tuple[float, ...] = (1.0, 1.0, 10.0, 2.0, 2.0, 50.0, 0.0, 0.0, 0.3, 0.2, 0.2, 0.1)
    r_weight: float = 4e-6
    raibert_gain_s: float = 0.03
    raibert_max_m: float | None = None
    swing_control: str = "cartesian"
    swing_kp: tuple[float, ...] | None = None
    swing_kd: tuple[float, ...] | None = None
    swing_kp_cartesian: tuple[float, float, float] | None = None
    swing_kd_cartesian: tuple[float, float, float] | None = None
    position_error_max_m: float = 0.1
    early_touchdown_fraction: float = 0.5
    late_touchdown_s: float = 0.03
    touchdown_probe_mps: float = 0.5
    torque_mapping: str = "jacobian-transpose"
    mpc_solver: str = "daqp"
    osqp_eps: float = 1e-4
    osqp_max_iter: int = 400

    def __post_init__(self) -> None:
        put = lambda name, v: object.__setattr__(self, name, v)  # noqa: E731
        if not isinstance(self.gait, str) or self.gait not in GAITS:
            raise _fail("gait", f"unknown gait (known: {', '.join(GAITS)})", self.gait)
        if self.duty is None:
            put("duty", _DUTY)
        if self.period_s is not None:
            put("period_s", _check_number("period_s", self.period_s, 0.15, 1.0, unit="s"))
        put("duty", _check_number("duty", self.duty, 0.2, 0.8))
        if self.swing_height_m is not None:
            put("swing_height_m", _check_number("swing_height_m", self.swing_height_m, 0.0, 0.5, unit="m"))
        if self.body_height_m is not None:
            put("body_height_m", _check_number("body_height_m", self.body_height_m, 0.05, 2.0, unit="m"))
        put("mu", _check_number("mu", self.mu, 0.05, 3.0, lo_open=True))
        if self.f_max_n is not None:
            put("f_max_n", _check_number("f_max_n", self.f_max_n, 0.0, 1000.0, lo_open=True, unit="N"))
        put("f_min_n", _check_number("f_min_n", self.f_min_n, 0.0, 1000.0 if self.f_max_n is None else self.f_max_n,
                                     unit="N"))
        for name, lo, hi in (("mpc_horizon", 1, 40), ("mpc_every_ticks", 1, 50), ("osqp_max_iter", 10, 100000)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
                raise _fail(name, f"expected a whole number from {lo} to {hi}", value)
            put(name, int(value))
        if self.mpc_dt_s is not None:
            put("mpc_dt_s", _check_number("mpc_dt_s", self.mpc_dt_s, CTRL_DT_S, 0.1, unit="s"))
        try:
            q = tuple(float(v) for v in self.q_weights)
        except (TypeError, ValueError):
            raise _fail("q_weights", "expected 12 numbers", self.q_weights) from None
        if len(q) != _NX or not all(math.isfinite(v) and v >= 0.0 for v in q):
            raise _fail("q_weights", "expected 12 finite numbers >= 0", self.q_weights)
        put("q_weights", q)
        put("r_weight", _check_number("r_weight", self.r_weight, 0.0, 1.0, lo_open=True))
        put("raibert_gain_s", _check_number("raibert_gain_s", self.raibert_gain_s, 0.0, 1.0, unit="s"))
        if self.raibert_max_m is not None:
            put("raibert_max_m", _check_number("raibert_max_m", self.raibert_max_m, 0.0, 1.0, unit="m"))
        if self.swing_control not in SWING_CONTROLS:
            raise _fail("swing_control", f"unknown swing control (known: {', '.join(SWING_CONTROLS)})",
                        self.swing_control)
        for name, axes, sizes in (("swing_kp", "abduction, hip, knee", (3, 12)),
                                  ("swing_kd", "abduction, hip, knee", (3, 12)),
                                  ("swing_kp_cartesian", "x, y, z", (3,)), ("swing_kd_cartesian", "x, y, z", (3,))):
            value = getattr(self, name)
            if value is None:
                continue
            try:
                gains = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                raise _fail(name, f"expected 3 numbers ({axes})", value) from None
            if len(gains) not in sizes or not all(math.isfinite(v) and 0.0 <= v <= 20000.0 for v in gains):
                raise _fail(name, f"expected 3 numbers ({axes}) from 0 to 20000", value)
            put(name, gains)
        put("position_error_max_m", _check_number("position_error_max_m", self.position_error_max_m, 0.0, 1.0))
        put("early_touchdown_fraction",
            _check_number("early_touchdown_fraction", self.early_touchdown_fraction, 0.0, 1.0))
        put("late_touchdown_s", _check_number("late_touchdown_s", self.late_touchdown_s, 0.0, 0.5, unit="s"))
        put("touchdown_probe_mps", _check_number("touchdown_probe_mps", self.touchdown_probe_mps, 0.0, 5.0))
        if self.torque_mapping not in TORQUE_MAPPINGS:
            raise _fail("torque_mapping", f"unknown mapping (known: {', '.join(TORQUE_MAPPINGS)})",
                        self.torque_mapping)
        if self.mpc_solver not in MPC_SOLVERS:
            raise _fail("mpc_solver", f"unknown solver (known: {', '.join(MPC_SOLVERS)})", self.mpc_solver)
        put("osqp_eps", _check_number("osqp_eps", self.osqp_eps, 0.0, 1.0, lo_open=True))

    def resolved(self, robot: RobotParams) -> "GaitParams":
        """These parameters with every field left at None set by ``robot``'s rules; InputError when the body
        height is outside the robot's range (:attr:`jumpcli.robots.params.RobotParams.gait_body_height_range_m`)."""
        flight_kp, flight_kd = robot.flight_gains
        cart_kp, cart_kd = robot.swing_cartesian_gains
        rules = {"period_s": robot.gait_period_s, "swing_height_m": robot.gait_swing_height_m,
                 "body_height_m": robot.com_height_stand_m, "f_max_n": robot.gait_f_max_n,
                 "raibert_max_m": robot.raibert_max_m, "swing_kp": flight_kp, "swing_kd": flight_kd,
                 "swing_kp_cartesian": cart_kp, "swing_kd_cartesian": cart_kd}
        out = dataclasses.replace(self, **{k: v for k, v in rules.items() if getattr(self, k) is None})
        lo, hi = robot.gait_body_height_range_m
        _check_number("body_height_m", out.body_height_m, lo, hi, unit="m")
        return out

    @property
    def is_resolved(self) -> bool:
        return all(getattr(self, name) is not None for name in _ROBOT_FIELDS)

    @property
    def stance_s(self) -> float:
        """Stance duration of each foot, s."""
        return self.duty * self.period_s

    @property
    def swing_s(self) -> float:
        """Swing duration of each foot, s."""
        return (1.0 - self.duty) * self.period_s

    @property
    def mpc_step_s(self) -> float:
        """QP step, s."""
        return self.mpc_dt_s if self.mpc_dt_s is not None else self.period_s / self.mpc_horizon

    def as_dict(self) -> dict[str, Any]:
        return {f.name: (list(getattr(self, f.name)) if isinstance(getattr(self, f.name), tuple)
                         else getattr(self, f.name)) for f in fields(self)}


def speed_ramp(t_s: float, start_s: float, ramp_s: float, speed_mps: float) -> float:
    """Commanded speed at ``t_s``: 0 before ``start_s``, then a smoothstep to ``speed_mps`` over ``ramp_s``, m/s.

    The smoothstep ``3 s^2 - 2 s^3`` starts and ends with zero acceleration, so the command
    never jerks the trunk.
    """
    if ramp_s <= 0.0:
        return speed_mps if t_s >= start_s else 0.0
    s = min(max((t_s - start_s) / ramp_s, 0.0), 1.0)
    return speed_mps * s * s * (3.0 - 2.0 * s)


# --------------------------------------------------------------------------- gait clock


@dataclass(frozen=True, eq=False)
class GaitPhase:
    """Where the gait clock is at one instant.

    Attributes:
        t_s: the time asked about, s (the controller's clock, e.g. simulation time).
        walking: False before the gait starts (:meth:`LocomotionController.reset`'s
            ``gait_start_s``): all feet stand.
        cycle_index: whole cycles completed since the gait started (-1 before it starts).
        cycle_phase: fraction of the current cycle done, in [0, 1) (0 before the start).
        scheduled_stance: (4,) bool, feet the clock puts in stance now (all before the start).
        foot_phase: (4,) fraction of its current stance or swing each foot has done, in [0, 1).
        time_to_next_cycle_s: time until the next cycle starts, s (before the start: until
            the gait starts).
    """

    t_s: float
    walking: bool
    cycle_index: int
    cycle_phase: float
    scheduled_stance: np.ndarray
    foot_phase: np.ndarray
    time_to_next_cycle_s: float

    @property
    def next_cycle_start_s(self) -> float:
        """When the next cycle starts (the first after the gait start, before it), s."""
        return self.t_s + self.time_to_next_cycle_s


# --------------------------------------------------------------------------- the QP


@dataclass(frozen=True, eq=False)
class MPCSolution:
    """One solve of :class:`ConvexMPC`.

    Attributes:
        forces_world_n: (N, 4, 3) ground forces ON the robot per step and foot, world, N;
            exactly inside the constraints (the solver's residue clipped), zero in swing.
        states: (N, 12) predicted states x_1..x_N (see :class:`ConvexMPC`).
        status: "solved" or "daqp exit flag N" (DAQP), OSQP's status string (OSQP).
        ok: False when the solver gave no usable answer (forces are then the static shares).
        iterations: DAQP's active-set or OSQP's ADMM iterations.
        solve_us: wall time of the solve, microseconds.
    """

    forces_world_n: np.ndarray
    states: np.ndarray
    status: str
    ok: bool
    iterations: int
    solve_us: float


def _hat(v: np.ndarray) -> np.ndarray:
    """(..., 3, 3) skew matrices of (..., 3) vectors: hat(a) b = a x b."""
    v = np.asarray(v, dtype=float)
    if v.shape == (3,):           # one vector (every tick): its entries written out, the same numbers
        x, y, z = v.tolist()
        return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """(3,) roll, pitch, yaw of a body-to-world rotation ``R = Rz(yaw) Ry(pitch) Rx(roll)``, rad."""
    (r00, _, _), (r10, _, _), (r20, r21, r22) = np.asarray(R, dtype=float).reshape(3, 3).tolist()
    return np.array([math.atan2(r21, r22), -math.asin(min(max(r20, -1.0), 1.0)), math.atan2(r10, r00)])


class ConvexMPC:
    """Short-horizon force QP on the single-rigid-body model (the "convex MPC" of Di Carlo et al. 2018).

    State ``x = [Theta, p, w, v]`` (12): roll, pitch, yaw (ZYX, rad), COM position (world, m),
    angular velocity (world, rad/s), COM velocity (world, m/s). Control ``u`` (12): the four
    feet's ground forces, world, N. Continuous model, linear for a given yaw and lever arms:

        Theta' = Rz(yaw)^T w        (roll, pitch small)
        p'     = v
        w'     = I_w^-1 sum_i r_i x f_i,   I_w = R I_body R^T at the current attitude
        v'     = sum_i f_i / m + g

    With the forces held over a step ``dt`` (zero-order hold), ``w`` and ``v`` change
    linearly within it, so the trapezoid rule is exact for ``Theta`` and ``p``:

        Theta_{k+1} = Theta_k + dt/2 Rz^T (w_k + w_{k+1}),   p_{k+1} = p_k + dt/2 (v_k + v_{k+1})
        w_{k+1} = w_k + dt I_w^-1 sum_i r_i,k x f_i,k,       v_{k+1} = v_k + dt (sum_i f_i,k / m + g)

    (the same as the matrix exponential of this nilpotent system, but far sparser than its
    dense ``B``: only the ``w`` rows couple every force).

    QP over ``z = [x_1..x_N, u_0..u_{N-1}]`` (sparse form: the dynamics are equality rows):

        minimise   sum_k (x_k - xr_k)^T Q (x_k - xr_k) + r |u_k - u_ref,k|^2
        subject to the dynamics above, x_0 measured,
                   |f_x|, |f_y| <= mu f_z,  f_min <= f_z <= f_max   (stance)
                   f = 0                                            (swing)

    ``u_ref,k`` is each stance foot's static share ``m g / n_stance,k`` vertically: the
    regulariser then costs nothing for a robot standing still, whose forces sum to its
    weight. Forces are QP variables in units of ``m g / 4`` (see ``force_scale_n``).

    Solved two ways (``solver``):

    - ``"daqp"`` (the default): condensed. The dynamics are explicit (``w`` and ``v`` first,
      then ``Theta`` and ``p`` from them), so ``x_{k+1} = A x_k + B_k u_k + c`` with
      ``A = I + E`` (``E``: ``Theta <- dt Rz^T w``, ``p <- dt v``; ``E^2 = 0``, so
      ``A^j = I + j E``). The states are then ``X = X_free + G U`` with ``X_free`` the
      forces-off response of ``x_0`` and, for the force of step ``j`` on ``x_{k+1}`` (k >= j),
      ``G = B_j + (k - j) E B_j``: its ``w``, ``v`` rows ``B_j``'s, its ``Theta``, ``p`` rows
      ``dt (k - j + 1/2)`` times ``Rz^T`` of the ``w`` rows and the ``v`` rows. Only the forces
      of feet in stance at a step are variables (the others are 0), so the QP is
      ``min 1/2 U^T H U + f^T U``, ``H = 2 (G^T Q G + r I)``, ``f = 2 G^T Q (X_free - X_ref) - 2 r u_ref``,
      over ``3 n`` forces for ``n`` stance foot-steps (a trot: about 20, 60 variables) with
      ``f_z`` bounds and 4 pyramid rows each, solved exactly by DAQP's dual active set
      (:func:`jumpcli.control.takeoff.dense_qp_solve`) from a cold start: the same optimum as
      the sparse QP's (to DAQP's rounding), not OSQP's approximation of it. ``G`` is never formed:
      each variable's column is a lag of its step times a 3-vector (``Rz^T`` of its ``w`` change, the
      ``w`` change, ``e_axis`` for ``p`` and ``v``), so ``G^T Q G`` is the lags' (N, N) Gram tables, made
      once, times 3-vector products (:func:`jumpcli.control.kernels.gait_qp_data`, compiled): the same
      H and f as the (12 N, 3 n) Gram product, summed in another order (forces 1e-11 N apart).
    - ``"osqp"``: the sparse form above. The sparsity pattern is fixed, so a solve updates
      values and bounds only and OSQP warm-starts from the previous solution; it is set up
      on the first solve (its scaling is then computed from real data). Size at N = 10: 240
      variables, 320 rows; measured about 30 ADMM iterations and 0.6 ms a solve (0.2 ms of it
      OSQP's refactorisation after the matrix update). At ``eps`` 1e-4 its first forces were
      0.6 N (median) and up to 13 N from the exact optimum on a running jump's run-up.

    Args:
        mass_kg: robot mass.
        inertia_body_kgm2: (3, 3) SRB inertia about the COM, body frame.
        horizon: N steps.
        dt_s: step, s.
        q_weights: (12,) diagonal of Q.
        r_weight: r, 1/N^2.
        mu, f_min_n, f_max_n: friction coefficient and normal-force bounds (N).
        eps, max_iter: OSQP tolerances and iteration cap (``solver`` "osqp").
        solver: "daqp" or "osqp" (:data:`MPC_SOLVERS`).
    """

    def __init__(self, mass_kg: float, inertia_body_kgm2: np.ndarray, horizon: int, dt_s: float,
                 q_weights: tuple[float, ...], r_weight: float, mu: float, f_min_n: float, f_max_n: float,
                 *, eps: float = 1e-4, max_iter: int = 400, solver: str = "daqp") -> None:
        if solver not in MPC_SOLVERS:
            raise InputError(f"ConvexMPC: solver: expected one of {', '.join(MPC_SOLVERS)}, got {solver!r}")
        self.solver = solver
        self.mass_kg = float(mass_kg)
        self.inertia_body = np.asarray(inertia_body_kgm2, dtype=float).reshape(3, 3)
        self.N = N = int(horizon)
        self.dt = dt = float(dt_s)
        self.mu, self.f_min_n, self.f_max_n = float(mu), float(f_min_n), float(f_max_n)
        self.r_weight = float(r_weight)
        self.Q = np.asarray(q_weights, dtype=float).reshape(_NX)
        self.eps, self.max_iter = float(eps), int(max_iter)
        self.n_var = N * (_NX + _NU)
        self.n_eq = N * _NX
        self.n_con = self.n_eq + N * N_FEET * _ROWS_PER_FOOT
        # Forces enter the QP in units of a foot's static share (m g / 4, about 22 N) so that
        # their entries and the states' are of one order: with forces in N the force block of
        # P is 1e-6 of the state block's and ADMM needed 2-3 times the iterations.
        self.force_scale_n = self.mass_kg * GRAVITY_MPS2 / N_FEET
        self._P_diag = np.concatenate([np.tile(2.0 * self.Q, N),
                                       np.full(N * _NU, 2.0 * self.r_weight * self.force_scale_n ** 2)])
        if solver == "osqp":          # the sparse QP's pattern (a few ms to build): only where it is solved
            self._build_pattern()
        # Constant parts of the bounds: equality right-hand sides after the first step
        # (gravity on v), and the pyramid rows.
        self._l = np.zeros(self.n_con)
        self._u = np.zeros(self.n_con)
        eq = np.zeros((N, _NX))
        eq[:, 11] = -GRAVITY_MPS2 * dt
        self._eq_rhs = eq.ravel()
        lo = np.zeros((N, N_FEET, _ROWS_PER_FOOT))
        hi = np.zeros((N, N_FEET, _ROWS_PER_FOOT))
        lo[..., 0], lo[..., 2] = -_OSQP_INFTY, -_OSQP_INFTY
        hi[..., 1], hi[..., 3] = _OSQP_INFTY, _OSQP_INFTY
        self._ineq_l = lo.reshape(-1, _ROWS_PER_FOOT)
        self._ineq_u = hi.reshape(-1, _ROWS_PER_FOOT)
        self._fz_lo = self.f_min_n / self.force_scale_n
        self._fz_hi = self.f_max_n / self.force_scale_n
        self._solver: osqp.OSQP | None = None
        self._ext: Any = None         # the calls each solve makes on it (jumpcli.control.takeoff.osqp_calls)
        self._zero_x = np.zeros(self.n_var)
        self._zero_y = np.zeros(self.n_con)
        self._build_condensed()

    # ---- the fixed sparsity pattern

    def _build_pattern(self) -> None:
        N, dt, mu = self.N, self.dt, self.mu
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        vals: list[np.ndarray] = []
        count = [0]

        def add(r: Any, c: Any, v: Any) -> np.ndarray:
            """Append entries (broadcast r, c, v); returns their positions in the COO list."""
            r, c = np.broadcast_arrays(np.asarray(r), np.asarray(c))
            start = count[0]
            rows.append(r.ravel())
            cols.append(c.ravel())
            vals.append(np.broadcast_to(np.asarray(v, dtype=float), r.shape).ravel().copy())
            count[0] += r.size
            return np.arange(start, start + r.size).reshape(r.shape)

        def x_col(k: int) -> int:     # x_k, k = 1..N
            return (k - 1) * _NX

        def u_col(k: int) -> int:     # u_k, k = 0..N-1
            return N * _NX + k * _NU

        i3 = np.arange(3)
        r3, c3 = np.meshgrid(i3, i3, indexing="ij")
        r_w, c_u = np.meshgrid(np.arange(3), np.arange(_NU), indexing="ij")
        self._idx_yaw = []            # COO positions of the -dt/2 Rz^T blocks (3, 3) each
        self._idx_Bw = np.zeros((N, 3, _NU), dtype=np.int64)
        for k in range(N):
            r0 = k * _NX
            add(r0 + np.arange(_NX), x_col(k + 1) + np.arange(_NX), 1.0)         # + x_{k+1}
            self._idx_yaw.append(add(r0 + r3, x_col(k + 1) + 6 + c3, 0.0))        # Theta <- w_{k+1}
            add(r0 + 3 + i3, x_col(k + 1) + 9 + i3, -0.5 * dt)                    # p <- v_{k+1}
            if k >= 1:
                add(r0 + np.arange(_NX), x_col(k) + np.arange(_NX), -1.0)         # - x_k
                self._idx_yaw.append(add(r0 + r3, x_col(k) + 6 + c3, 0.0))        # Theta <- w_k
                add(r0 + 3 + i3, x_col(k) + 9 + i3, -0.5 * dt)                    # p <- v_k
            self._idx_Bw[k] = add(r0 + 6 + r_w, u_col(k) + c_u, 0.0)              # w <- forces
            add(r0 + 9 + np.tile(i3, N_FEET), u_col(k) + np.arange(_NU),
                -dt * self.force_scale_n / self.mass_kg)                          # v <- forces
        self._idx_yaw = np.stack(self._idx_yaw)
        block = np.array([[1.0, 0.0, -mu], [1.0, 0.0, mu], [0.0, 1.0, -mu], [0.0, 1.0, mu], [0.0, 0.0, 1.0]])
        rb, cb = np.nonzero(block)
        for k in range(N):
            for i in range(N_FEET):
                r0 = self.n_eq + (k * N_FEET + i) * _ROWS_PER_FOOT
                add(r0 + rb, u_col(k) + 3 * i + cb, block[rb, cb])
        r_all, c_all, v_all = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
        # A CSC matrix whose data are the COO positions: its data order maps COO values to OSQP's.
        tag = sparse.csc_matrix((np.arange(1, len(r_all) + 1, dtype=float), (r_all, c_all)),
                                shape=(self.n_con, self.n_var))
        tag.sort_indices()
        self._csc_indices, self._csc_indptr = tag.indices.copy(), tag.indptr.copy()
        self._perm = tag.data.astype(np.int64) - 1
        if len(self._perm) != len(r_all):  # pragma: no cover - duplicates would be summed
            raise SolverError("ConvexMPC: duplicate entries in the constraint pattern")
        self._values = v_all

    def _build_condensed(self) -> None:
        """The condensed form's constant tables (see the class docstring)."""
        N, dt = self.N, self.dt
        k = np.arange(N)[:, None]
        j = np.arange(N)[None, :]
        # (N, N) [k, j]: the factor of step j's force in x_{k+1}'s Theta and p rows (dt (k - j + 1/2)), and in
        # its w and v rows (1), for k >= j; 0 before.
        self._lag_pos = np.where(k >= j, dt * (k - j + 0.5), 0.0)
        self._lag_vel = np.where(k >= j, 1.0, 0.0)
        # (N, N) [i, j]: sum_k lag[k, i] lag[k, j], the steps' shares of G^T Q G (kernels.gait_qp_data).
        self._gram_pos = self._lag_pos.T @ self._lag_pos
        self._gram_vel = self._lag_vel.T @ self._lag_vel
        self._v_per_force = dt * self.force_scale_n / self.mass_kg
        self._rows_by_n: dict[int, tuple[np.ndarray, ...]] = {}
        self._by_pattern: dict[bytes, tuple[Any, ...]] = {}
        from jumpcli.control import kernels

        self._kernels = kernels
        # The kernels' outputs, written in place each solve (copied out where a solution keeps them).
        self._x_free = np.empty((N, _NX))
        self._forces_out = np.empty((N, N_FEET, 3))
        self._states_out = np.empty((N, _NX))

    def _pattern(self, stance: np.ndarray) -> tuple[Any, ...]:
        """What the condensed QP takes from a stance pattern (N, 4) alone, made once per pattern: the stance
        foot-steps (step, foot indices), their number n, u_ref (N, 4, 3) and its part of f, and the kernels'
        work arrays for n (H, f, per variable w change and its yaw rotation)."""
        key = stance.tobytes()
        got = self._by_pattern.get(key)
        if got is None:
            if len(self._by_pattern) >= 1024:          # a gait repeats a few dozen; anything else: start over
                self._by_pattern.clear()
            N, s = self.N, self.force_scale_n
            steps, feet = np.nonzero(stance)
            n = len(steps)
            n_st = np.maximum(stance.sum(axis=1, keepdims=True), 1)
            u_ref = np.zeros((N, N_FEET, 3))
            u_ref[..., 2] = np.where(stance, self.mass_kg * GRAVITY_MPS2 / n_st, 0.0)
            f_ref = (2.0 * self.r_weight * s) * u_ref[steps, feet].ravel()
            work = (np.empty((3 * n, 3 * n)), np.empty(3 * n), np.empty((3 * n, 3)), np.empty((3 * n, 3)))
            got = self._by_pattern[key] = (steps.astype(np.int64), feet.astype(np.int64), n, _frozen(u_ref),
                                           f_ref, work)
        return got

    def _condensed_rows(self, n: int) -> tuple[np.ndarray, ...]:
        """For ``n`` stance foot-steps: DAQP's rows (4 n pyramid rows on the 3 n forces), upper and lower bounds
        (the 3 n variables' first: f_z's bounds, f_x and f_y free; then the rows'), row flags; made once per n
        and shared by every QP of the same friction and force bounds in the process (:data:`_CONDENSED_ROWS`)."""
        rows = self._rows_by_n.get(n)
        if rows is None:
            key = (n, self.mu, self._fz_lo, self._fz_hi)
            rows = _CONDENSED_ROWS.get(key)
            if rows is None:
                if len(_CONDENSED_ROWS) >= 4096:          # a few dozen per robot and gait; anything else: start over
                    _CONDENSED_ROWS.clear()
                mu, free = self.mu, _OSQP_INFTY
                block = np.array([[1.0, 0.0, -mu], [1.0, 0.0, mu], [0.0, 1.0, -mu], [0.0, 1.0, mu]])
                A = np.kron(np.eye(n), block)
                upper = np.concatenate([np.tile([free, free, self._fz_hi], n), np.tile([0.0, free, 0.0, free], n)])
                lower = np.concatenate([np.tile([-free, -free, self._fz_lo], n),
                                        np.tile([-free, 0.0, -free, 0.0], n)])
                rows = _CONDENSED_ROWS[key] = (A, upper, lower, np.zeros(7 * n, dtype=np.int32))
            self._rows_by_n[n] = rows
        return rows

    # ---- one solve

    def solve(self, x0: np.ndarray, R_world_body: np.ndarray, x_ref: np.ndarray, lever_world_m: np.ndarray,
              stance: np.ndarray) -> MPCSolution:
        """Forces over the horizon for the measured state ``x0``.

        Args:
            x0: (12,) measured state [roll, pitch, yaw, p, w_world, v].
            R_world_body: (3, 3) current trunk attitude (for the world inertia).
            x_ref: (N, 12) reference states x_1..x_N (yaw already unwrapped near ``x0``'s).
            lever_world_m: (N, 4, 3) foot position minus COM position per step, world, m.
            stance: (N, 4) bool, feet allowed to push at each step.

        Raises:
            SolverError: OSQP could not be set up.
        """
        t0 = time.perf_counter()
        N, dt, m, s = self.N, self.dt, self.mass_kg, self.force_scale_n
        x0 = np.asarray(x0, dtype=float).reshape(_NX)
        x_ref = np.asarray(x_ref, dtype=float).reshape(N, _NX)
        stance = np.asarray(stance, dtype=bool).reshape(N, N_FEET)
        R = np.asarray(R_world_body, dtype=float).reshape(3, 3)
        if self.solver == "daqp":
            lever = np.ascontiguousarray(lever_world_m, dtype=float).reshape(N, N_FEET, 3)
            return self._solve_condensed(x0, R, x_ref, lever, stance, t0)
        Rzt = _rot_z(float(x0[2])).T
        inv_I = np.linalg.inv(R @ self.inertia_body @ R.T)
        # w rows of B: dt I_w^-1 hat(r_i,k), per step (3, 12).
        Bw = (dt * s) * (inv_I @ _hat(np.asarray(lever_world_m, dtype=float).reshape(N, N_FEET, 3)))
        vals = self._values
        vals[self._idx_yaw] = (-0.5 * dt) * Rzt
        vals[self._idx_Bw] = -np.swapaxes(Bw, 1, 2).reshape(N, 3, _NU)
        Ax = vals[self._perm]
        # Bounds: the dynamics' right-hand sides (x_0 enters the first step's), the force rows.
        eq = self._eq_rhs.copy()
        eq[0:3] += x0[0:3] + 0.5 * dt * (Rzt @ x0[6:9])
        eq[3:6] += x0[3:6] + 0.5 * dt * x0[9:12]
        eq[6:12] += x0[6:12]
        ne = self.n_eq
        self._l[:ne] = eq
        self._u[:ne] = eq
        st = stance.ravel()
        lo, hi = self._ineq_l, self._ineq_u
        lo[:, 4] = np.where(st, self._fz_lo, 0.0)
        hi[:, 4] = np.where(st, self._fz_hi, 0.0)
        self._l[ne:] = lo.ravel()
        self._u[ne:] = hi.ravel()
        # Cost: states toward x_ref, forces toward the static share of the weight.
        n_st = np.maximum(stance.sum(axis=1, keepdims=True), 1)
        u_ref = np.zeros((N, N_FEET, 3))
        u_ref[..., 2] = np.where(stance, m * GRAVITY_MPS2 / n_st, 0.0)
        q = np.concatenate([(-2.0 * self.Q * x_ref).ravel(), (-2.0 * self.r_weight * s * u_ref).ravel()])
        with OsqpOutputToStderr():
            if self._solver is None:
                self._setup(Ax, q)
            else:
                # osqp.OSQP.update's calls on its extension (bounds clipped at OSQP's infinity, the vectors, then
                # the matrix), without the wrapper's bookkeeping for derivatives: the same data, the same solve.
                self._ext.update_data_vec(q, np.maximum(self._l, -_OSQP_INFTY), np.minimum(self._u, _OSQP_INFTY))
                self._ext.update_data_mat(None, None, Ax, None)
            ext = self._ext
            ext.solve()
            status, iters = str(ext.info.status), int(ext.info.iter)
            if status not in _SOLVED:
                # A far warm start can stall ADMM; one cold retry (as the VBOC does).
                ext.warm_start(self._zero_x, self._zero_y)
                ext.solve()
                status = str(ext.info.status)
                iters += int(ext.info.iter)
            x = ext.solution.x
        ok = status in _SOLVED and x is not None and bool(np.all(np.isfinite(x)))
        if ok:
            z = np.asarray(x, dtype=float)
            forces = self.clip_to_constraints(s * z[N * _NX:].reshape(N, N_FEET, 3), stance)
            states = z[:N * _NX].reshape(N, _NX).copy()
        else:
            forces = u_ref
            states = np.tile(x0, (N, 1))
        return MPCSolution(forces_world_n=forces, states=states, status=status, ok=ok, iterations=iters,
                           solve_us=(time.perf_counter() - t0) * 1e6)

    def _solve_condensed(self, x0: np.ndarray, R: np.ndarray, x_ref: np.ndarray, lever: np.ndarray,
                         stance: np.ndarray, t0: float) -> MPCSolution:
        """:meth:`solve` by the condensed QP and DAQP (see the class docstring): its data and the answer's
        unpacking compiled (:func:`jumpcli.control.kernels.gait_qp_data`, ``gait_qp_answer``)."""
        N, s = self.N, self.force_scale_n
        steps, feet, n, u_ref, f_ref, (H, f, bw, cw) = self._pattern(stance)
        kn = self._kernels
        x_free = self._x_free
        ok = kn.gait_qp_data(x0, R, self.inertia_body, np.ascontiguousarray(x_ref), lever, steps, feet, self.dt,
                             GRAVITY_MPS2, s, self._v_per_force, self.Q, self.r_weight, self._gram_pos,
                             self._gram_vel, self._lag_pos, self._lag_vel, f_ref, x_free, bw, cw, H, f)
        if not ok:
            return MPCSolution(forces_world_n=u_ref.copy(), states=np.tile(x0, (N, 1)),
                               status="non-finite QP data", ok=False, iterations=0,
                               solve_us=(time.perf_counter() - t0) * 1e6)
        if n == 0:
            return MPCSolution(forces_world_n=np.zeros((N, N_FEET, 3)), states=x_free.copy(), status="solved",
                               ok=True, iterations=0, solve_us=(time.perf_counter() - t0) * 1e6)
        A, upper, lower, sense = self._condensed_rows(n)
        x, flag, iters = dense_qp_solve(H, f, A, upper, lower, sense)
        # All finite (a finite sum of squares says so at once; else each entry is looked at: it may overflow).
        if flag < 1 or not (math.isfinite(x.dot(x)) or bool(np.isfinite(x).all())):
            return MPCSolution(forces_world_n=u_ref.copy(), states=np.tile(x0, (N, 1)),
                               status=f"daqp exit flag {flag}", ok=False, iterations=iters,
                               solve_us=(time.perf_counter() - t0) * 1e6)
        forces, states = self._forces_out, self._states_out
        kn.gait_qp_answer(x, steps, feet, s, self._v_per_force, self._lag_pos, self._lag_vel, bw, cw, self.mu,
                          self.f_min_n, self.f_max_n, x_free, forces, states)
        sol = object.__new__(MPCSolution)      # the frozen dataclass without its __init__'s per-field setattr
        sol.__dict__.update(forces_world_n=forces.copy(), states=states.copy(), status="solved", ok=True,
                            iterations=iters, solve_us=(time.perf_counter() - t0) * 1e6)
        return sol

    def _setup(self, Ax: np.ndarray, q: np.ndarray) -> None:
        P = sparse.diags(self._P_diag, format="csc")
        A = sparse.csc_matrix((Ax, self._csc_indices, self._csc_indptr), shape=(self.n_con, self.n_var))
        self._solver = osqp.OSQP()
        try:
            self._solver.setup(P, q, A, self._l.copy(), self._u.copy(), eps_abs=self.eps, eps_rel=self.eps,
                               max_iter=self.max_iter, polishing=False, verbose=False, warm_starting=True,
                               adaptive_rho=True, check_termination=10)
        except (osqp.OSQPException, ValueError) as exc:  # pragma: no cover - defensive
            raise SolverError(f"locomotion QP: OSQP setup failed: {exc}") from exc
        self._ext = osqp_calls(self._solver)

    def clip_to_constraints(self, forces: np.ndarray, stance: np.ndarray) -> np.ndarray:
        """(..., 4, 3) forces moved exactly into the constraints: f_z into its bounds, then the pyramid; 0 in swing.

        OSQP meets the constraints only to its tolerance; this removes the residue.
        """
        f = np.array(forces, dtype=float)
        # np.clip's formula (minimum of maximum) without its wrapper, which costs twice the arithmetic here.
        fz = np.minimum(np.maximum(f[..., 2], self.f_min_n), self.f_max_n)
        lim = self.mu * fz
        f[..., 0] = np.minimum(np.maximum(f[..., 0], -lim), lim)
        f[..., 1] = np.minimum(np.maximum(f[..., 1], -lim), lim)
        f[..., 2] = fz
        return np.where(np.asarray(stance, dtype=bool)[..., None], f, 0.0)

    def reset(self) -> None:
        """Forget the warm start and OSQP's adapted rho: the next solve sets the QP up afresh.

        After a reset the same sequence of problems gives bit-identical answers.
        """
        self._solver = None


# --------------------------------------------------------------------------- the controller


# ConvexMPC._condensed_rows' tables by (stance foot-steps, mu, f_z bounds in force units): constant, made once per
# process (np.kron of a 240 x 180 block matrix and the bounds took ~0.4 ms each, some 16 per controller, and a running
# jump makes two controllers). Writable, as DAQP's wrapper takes only writable buffers; it writes none of them (a
# bound's run checked each array before and after all 220 solves).
_CONDENSED_ROWS: dict[tuple[int, float, float, float], tuple[np.ndarray, ...]] = {}


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class TickInfo:
    """What the controller did at its last tick (for logging and tests).

    Attributes:
        phase: the gait clock.
        stance: (4,) bool, feet treated as stance (pushing) this tick.
        forces_world_n: (4, 3) commanded ground forces on stance feet, world, N.
        foot_targets_world_m: (4, 3) swing feet's desired contact points, world, m
            (stance feet: their measured positions).
        touchdown_world_m: (4, 3) planned touchdown point of each foot's current or next swing, m.
        v_cmd_mps: the forward speed command, m/s.
        mpc_solved: True when the QP was solved this tick.
        mpc_ok: the last solve's success.
        mpc_iterations: the last solve's ADMM iterations.
        saturated_joints: joints clipped at their torque limit this tick.
    """

    phase: GaitPhase
    stance: np.ndarray
    forces_world_n: np.ndarray
    foot_targets_world_m: np.ndarray
    touchdown_world_m: np.ndarray
    v_cmd_mps: float
    mpc_solved: bool
    mpc_ok: bool
    mpc_iterations: int
    saturated_joints: int


class LocomotionController:
    """Pronk, bound or trot at a commanded forward speed (see the module docstring).

    Args:
        robot: lumped SRB parameters (mass, inertia, neutral footholds).
        gait: the gait and its gains.
        sim: the simulation whose legs it drives: Jacobians, bias torques, IK and torque
            limits come from its public methods (the legs' kinematics, not the state: the
            state comes in through :meth:`command`).

    Usage: ``reset(gait_start_s=...)`` then ``command(t, sim.state(), v_cmd)`` every control
    tick, with ``t`` increasing by :data:`CTRL_DT_S`; apply the torques with ``sim.step`` (which clips
    them at the motor limits). The forward direction is the trunk's heading at the first tick.

    Phase query (for a jump trigger): :meth:`phase` is the clock at any time (scheduled
    stance, time to the next cycle start); ``last.stance`` the feet actually pushing at the
    last tick (the clock corrected by contact).
    """

    def __init__(self, robot: RobotParams, gait: GaitParams, sim: Simulation) -> None:
        if not isinstance(gait, GaitParams):
            raise InputError(f"gait params: expected GaitParams, got {type(gait).__name__}")
        self.robot = robot
        gait = gait.resolved(robot)
        self.gait = gait
        self.sim = sim
        self.top_speed_mps = robot.top_speed_mps
        self.mpc = ConvexMPC(robot.mass_kg, robot.inertia_body_kgm2, gait.mpc_horizon, gait.mpc_step_s,
                             gait.q_weights, gait.r_weight, gait.mu, gait.f_min_n, gait.f_max_n,
                             eps=gait.osqp_eps, max_iter=gait.osqp_max_iter, solver=gait.mpc_solver)
        offsets = gait_offsets(gait.gait, robot)
        self._offsets_list = [float(o) for o in offsets]
        self._offsets = np.array(self._offsets_list)
        # Neutral footholds: the stand pose's contact points relative to the COM, body xy.
        self._neutral_xy = [(float(x), float(y)) for x, y in np.asarray(robot.foot_pos_stand_body_m)[:, :2]]
        kp, kd = np.asarray(gait.swing_kp, dtype=float), np.asarray(gait.swing_kd, dtype=float)
        self._kp = np.tile(kp, N_FEET) if kp.shape == (3,) else kp
        self._kd = np.tile(kd, N_FEET) if kd.shape == (3,) else kd
        self._kp_cart = np.asarray(gait.swing_kp_cartesian, dtype=float)
        self._kd_cart = np.asarray(gait.swing_kd_cartesian, dtype=float)
        from jumpcli.control import kernels

        self._kernels = kernels
        self._compiled_legs = gait.torque_mapping == "jacobian-transpose" and gait.swing_control == "cartesian"
        # kernels.gait_feet's constants, by name (GaitParams' fields and properties).
        self._feet_numbers = np.array([getattr(gait, name) for name in kernels.FEET_NUMBERS], dtype=float)
        # What kernels.gait_tick_torques reads of the simulation: views of MuJoCo's data, current after every step
        # (the feet's Jacobian tables, the joints' bias torques, the free joint's velocities (the first three the
        # trunk's world linear velocity) and the trunk's position).
        tables = sim.foot_jacobian_tables()
        self._leg_tables = (tables.cdof, tables.subtree_com, tables.geom_xpos, tables.foot_geom, tables.foot_root,
                            tables.foot_radius_m, tables.leg_dofs)
        self._joint_bias = sim.joint_bias_view()
        self._trunk_vel, self._trunk_pos = sim.trunk_motion_views()
        # Scratch of kernels.gait_tick_feet that no tick keeps (its kept outputs are new arrays each tick).
        self._phase_out, self._theta, self._late, self._vel_des = (np.empty(4), np.empty(3),
                                                                   np.empty(N_FEET, dtype=bool), np.empty((N_FEET, 3)))
        self._v_ref = np.empty(2)
        # And its QP's set-up (state, reference, schedule, lever arms): scratch, read by the solve alone.
        N = self.mpc.N
        self._qp_inputs = (np.empty(_NX), np.empty((N, _NX)), np.empty((N, N_FEET), dtype=bool),
                           np.empty((N, N_FEET, 3)))
        # (12,) bool per stance pattern (4 flags): the joints of the feet in stance.
        self._stance_joints = {key: _frozen(np.repeat(np.array(key), 3)) for key in _stance_patterns()}
        self.last: TickInfo | None = None
        self.reset()

    # ---- clock

    def reset(self, gait_start_s: float = 0.0) -> None:
        """Forget everything carried between ticks; the gait's first cycle starts at ``gait_start_s``.

        Before ``gait_start_s`` the robot stands on all four feet (balanced by the same QP).
        """
        if not (isinstance(gait_start_s, (int, float)) and math.isfinite(gait_start_s)):
            raise InputError(f"gait_start_s: expected a finite number of s, got {gait_start_s!r}")
        self._gait_start = float(gait_start_s)
        self._tick = 0
        # Carried between ticks (kernels.gait_tick_feet updates the first four and the reference position in place).
        self._prev_sched = np.ones(N_FEET, dtype=bool)           # the clock's stance of the last tick
        self._latched = np.zeros(N_FEET, dtype=bool)             # stance confirmed for the current stance
        self._stance_start_t = np.full(N_FEET, -math.inf)        # when each foot's scheduled stance began, s
        self._swing_start = np.zeros((N_FEET, 3))                 # liftoff contact points, world, m
        self._carried = (self._prev_sched, self._latched, self._stance_start_t, self._swing_start)
        self._prev_stance_arr = _frozen(np.ones(N_FEET, dtype=bool))
        self._p_des = np.zeros(2)                                  # the reference position x, y, world, m
        # The clock's numbers for kernels.gait_tick_feet: the gait's start, s, period, s, duty; and its QP's: the
        # initial heading, rad (set at the first tick), the commanded body height, m, the QP's step, s.
        self._clock_numbers = np.array([self._gait_start, self.gait.period_s, self.gait.duty])
        self._mpc_numbers = np.array([0.0, self.gait.body_height_m, self.mpc.dt])
        self._yaw_des: float | None = None
        self._heading = (1.0, 0.0)
        self._neutral_world = np.zeros((N_FEET, 2))
        self._forces = np.zeros((N_FEET, 3))
        self._mpc_ok = True
        self._mpc_iters = 0
        self.last_solution: MPCSolution | None = None
        self.mpc.reset()
        self.last = None

    def phase(self, t_s: float) -> GaitPhase:
        """The gait clock at ``t_s`` (see :class:`GaitPhase`)."""
        return self._clock(float(t_s))

    def _clock(self, t: float) -> GaitPhase:
        """:meth:`phase` at ``t`` (a float)."""
        g = self.gait
        rel = (t - self._gait_start) / g.period_s
        if rel < 0.0:
            return GaitPhase(t_s=t, walking=False, cycle_index=-1, cycle_phase=0.0,
                             scheduled_stance=_frozen(np.ones(N_FEET, dtype=bool)),
                             foot_phase=_frozen(np.zeros(N_FEET)), time_to_next_cycle_s=-rel * g.period_s)
        # A hair of slack so that t = start + k T lands in cycle k despite rounding.
        index = int(math.floor(rel + 1e-9))
        ph = min(max(rel - index, 0.0), 1.0 - 1e-12)
        stance, frac = self._foot_schedule(ph)
        return GaitPhase(t_s=t, walking=True, cycle_index=index, cycle_phase=ph,
                         scheduled_stance=_frozen(np.array(stance)), foot_phase=_frozen(np.array(frac)),
                         time_to_next_cycle_s=(1.0 - ph) * g.period_s)

    def _foot_schedule(self, cycle_phase: float) -> tuple[list[bool], list[float]]:
        """Per foot: scheduled stance, and the fraction done of its current stance or swing (plain floats)."""
        duty = self.gait.duty
        stance, frac = [], []
        for off in self._offsets_list:
            local = (cycle_phase - off) % 1.0
            if local < duty:
                stance.append(True)
                frac.append(local / duty)
            else:
                stance.append(False)
                frac.append((local - duty) / (1.0 - duty))
        return stance, frac

    # ---- one tick

    def command(self, t_s: float, ms: MeasuredState, v_cmd_mps: float) -> np.ndarray:
        """(12,) joint torques, N m, as commanded (not clipped: the caller clips them at the motor limits, as
        it does every phase's, and so records the clipping), for the state ``ms`` at time ``t_s``;
        :attr:`last` says how many joints the limits clip.

        Args:
            t_s: controller time, s (the gait clock's time base), advancing by :data:`CTRL_DT_S`.
            ms: the measured state (world frame; see :class:`jumpcli.sim.simulation.MeasuredState`).
            v_cmd_mps: forward speed command along the initial heading, 0 to the robot's top speed.

        Raises:
            InputError: ``v_cmd_mps`` out of range.
        """
        v_cmd = _check_speed(v_cmd_mps, self.top_speed_mps, "v_cmd_mps")
        g, sim, kn = self.gait, self.sim, self._kernels
        t = float(t_s)
        R = ms.R_world_body
        p = ms.com_pos_world_m
        v = ms.com_vel_world_mps
        w_world = R @ ms.omega_body_radps
        feet = ms.foot_pos_world_m
        if self._yaw_des is None:
            # First tick: the heading and the position now are the reference's origin.
            self._yaw_des = float(euler_zyx(R)[2])
            self._mpc_numbers[0] = self._yaw_des
            self._p_des[:] = p[:2]
            self._swing_start[:] = feet
            self._heading = (math.cos(self._yaw_des), math.sin(self._yaw_des))
            c, s = self._heading
            self._neutral_world = np.array([(c * x - s * y, s * x + c * y) for x, y in self._neutral_xy])
        vx_ref, vy_ref = v_cmd * self._heading[0], v_cmd * self._heading[1]    # world, m/s
        v_ref = self._v_ref
        v_ref[0], v_ref[1] = vx_ref, vy_ref

        # ---- one compiled call (kernels.gait_tick_feet): the clock; the attitude's roll, pitch, yaw; the reference
        # position (the integrated command, kept within position_error_max_m of the measured one, so that a robot
        # held back catches up, but never by a large jump); the feet: stance or swing per foot (the clock, corrected
        # by the measured contact), the touchdown point of every foot's current or next swing (Raibert with
        # velocity feedback), the swing targets (smoothstep in xy, up and down in z, world frame); and, every
        # mpc_every_ticks ticks and at once when a foot's stance state changes, the QP's set-up. Its reference:
        # level, the initial heading (unwrapped near the yaw now), the integrated position, the commanded height
        # above the ground the feet lifted from, the commanded velocity. Its schedule: the clock's at the middle of
        # each step (the phase not clamped, as phase() does below 1), the first step's the stance now. Its lever
        # arms: a foot in stance now stays where it is until the schedule lifts it; its next stance (or a swinging
        # foot's) is at the planned touchdown, any later one a stride further; measured from the COM the reference
        # predicts at each step's middle.
        sched, frac = np.empty(N_FEET, dtype=bool), np.empty(N_FEET)
        stance_arr, touchdown_arr, targets_arr = np.empty(N_FEET, dtype=bool), np.empty((N_FEET, 3)), np.empty((N_FEET, 3))
        theta, vel_des, phase_out = self._theta, self._vel_des, self._phase_out
        x0, x_ref, mpc_sched, lever = self._qp_inputs
        due = self._tick % g.mpc_every_ticks == 0 or self.last is None
        solved = kn.gait_tick_feet(t, self._clock_numbers, self._offsets, R, p, v, w_world, v_ref,
                                   g.position_error_max_m, CTRL_DT_S, self._p_des, self._feet_numbers, ms.foot_contact,
                                   self._prev_stance_arr, feet, self._neutral_world, self._carried, sched, frac,
                                   phase_out, theta, stance_arr, self._late, touchdown_arr, targets_arr, vel_des, due,
                                   self._mpc_numbers, x0, x_ref, mpc_sched, lever)
        walking, index, cycle_phase, to_next = phase_out.tolist()
        ph = object.__new__(GaitPhase)       # the frozen dataclass without its __init__'s per-field setattr
        ph.__dict__.update(t_s=t, walking=walking == 1.0, cycle_index=int(index), cycle_phase=cycle_phase,
                           scheduled_stance=_frozen(sched), foot_phase=_frozen(frac), time_to_next_cycle_s=to_next)
        if solved:
            # The QP of this tick; its first forces are kept until the next. (Its inputs are the arrays solve()'s
            # conversions make: the condensed QP's solve is called on them as they are.)
            mpc = self.mpc
            sol = (mpc._solve_condensed(x0, R, x_ref, lever, mpc_sched, time.perf_counter()) if mpc.solver == "daqp"
                   else mpc.solve(x0, R, x_ref, lever, mpc_sched))
            self._forces = sol.forces_world_n[0]
            self._mpc_ok = sol.ok
            self._mpc_iters = sol.iterations
            self.last_solution = sol
        if g.torque_mapping == "jacobian-transpose" and (self._compiled_legs or stance_arr.all()):
            # The legs in one compiled call: their Jacobians from MuJoCo's data, the forces, the torques, the count
            # of those the limits clip (clamp_torques' count, not its copy).
            forces, tau = np.empty((N_FEET, 3)), np.empty(N_JOINTS)
            n_sat = kn.gait_tick_torques(self._leg_tables, self._joint_bias, self._forces, stance_arr, feet,
                                         self._trunk_vel, self._trunk_pos, w_world, ms.joint_vel_radps, targets_arr,
                                         vel_des, self._kp_cart, self._kd_cart, sim.torque_limit_nm, forces, tau)
        else:
            stance = stance_arr.tolist()
            forces = self._forces if all(stance) else np.where(stance_arr[:, None], self._forces, 0.0)
            tau = self._torques(ms, stance, stance_arr, forces, targets_arr, vel_des, w_world)
            n_sat = kn.saturated_joints(tau, sim.torque_limit_nm)
        if n_sat < 0:
            sim.clamp_torques(tau)       # raises SimulationError: a non-finite torque
        self._prev_stance_arr = _frozen(stance_arr)
        self._tick += 1
        info = object.__new__(TickInfo)
        info.__dict__.update(phase=ph, stance=self._prev_stance_arr, forces_world_n=_frozen(forces),
                             foot_targets_world_m=_frozen(targets_arr), touchdown_world_m=_frozen(touchdown_arr),
                             v_cmd_mps=v_cmd, mpc_solved=bool(solved), mpc_ok=self._mpc_ok,
                             mpc_iterations=self._mpc_iters, saturated_joints=n_sat)
        self.last = info
        return tau

    def _torques(self, ms: MeasuredState, stance: list[bool], stance_arr: np.ndarray, forces: np.ndarray,
                 targets: np.ndarray, vel_des: np.ndarray, w_world: np.ndarray) -> np.ndarray:
        """(12,) torques, unclamped: stance legs push with ``-f``, swing legs follow their targets.

        ``stance`` (4 flags) and ``stance_arr`` (its (4,) array) say which feet are down; ``vel_des`` is (4, 3).
        :meth:`command` takes the default mapping and swing control ("jacobian-transpose", "cartesian"), and
        "jacobian-transpose" with every foot down, to one compiled call instead
        (:func:`jumpcli.control.kernels.gait_tick_torques`, the formulas below written out).
        Stance: ``bias - J^T f`` per leg, or whole-body inverse dynamics with the stance
        forces (its swing-leg rows, computed for zero joint acceleration, are replaced below).
        Swing, "cartesian": ``bias + J^T (Kp (p_des - p) + Kd (v_des - v))`` with the foot's
        world velocity (trunk motion included). Swing, "joint": joint PD on the closed-form
        IK of the target at the current trunk pose, with the joint rates that move the foot
        at ``vel_des`` in the world once the trunk's own motion at the foot is removed
        (damped least squares, so a near-straight leg is never asked for huge rates), plus
        the bias torques (the leg's own weight).
        """
        sim, g = self.sim, self.gait
        bias = sim.gravity_coriolis_torques()
        all_stance = all(stance)
        # (4, 3, 3): each foot's Jacobian with respect to its own leg's joints, world frame.
        legs = sim.leg_jacobians_world()
        if g.torque_mapping == "inverse-dynamics":
            tau = _inverse_dynamics_map()(sim, forces, stance_arr)
        else:
            tau = bias - np.einsum("kij,ki->kj", legs, forces).reshape(N_JOINTS)
        if all_stance:
            return tau
        feet = ms.foot_pos_world_m
        # The trunk's velocity at the feet (a view of the free joint's world linear velocity: read, not kept).
        v_points = sim.data.qvel[0:3] + (feet - sim.data.xpos[sim.trunk_body_id]) @ _hat(w_world).T
        legs_t = legs.transpose(0, 2, 1)
        if g.swing_control == "cartesian":
            # J^T of a world-frame spring-damper on the foot (its world velocity includes the trunk's).
            v_feet = v_points + (legs @ ms.joint_vel_radps.reshape(N_FEET, 3, 1))[..., 0]
            force = self._kp_cart * (targets - feet) + self._kd_cart * (vel_des - v_feet)
            pd = bias + (legs_t @ force[..., None]).reshape(N_JOINTS)
        else:
            q_des, _ = sim.leg_inverse_kinematics(targets)
            err = (vel_des - v_points)[..., None]
            jjt = legs @ legs_t + _DLS_DAMPING * np.eye(3)
            qd_des = (legs_t @ np.linalg.solve(jjt, err)).reshape(N_JOINTS)
            pd = bias + self._kp * (q_des - ms.joint_pos_rad) + self._kd * (qd_des - ms.joint_vel_radps)
        return np.where(self._stance_joints[tuple(stance)], tau, pd)


def _stance_patterns() -> list[tuple[bool, ...]]:
    """Every combination of 4 stance flags (16)."""
    return [tuple(bool(n >> k & 1) for k in range(N_FEET)) for n in range(2 ** N_FEET)]


# --------------------------------------------------------------------------- a run


@dataclass(frozen=True, eq=False)
class GaitRun:
    """Per-tick record of :func:`run_gait` (T ticks at :data:`CTRL_DT_S`); arrays are read-only.

    Attributes:
        gait: the gait params used.
        speed_mps: the target speed.
        gait_start_s: when the gait's first cycle started (simulation time), s.
        ramp_s: duration of the speed ramp after the gait start, s.
        t_s: (T,) simulation time at each tick, s.
        com_pos_m: (T, 3) COM position, world, m.
        com_vel_mps: (T, 3) COM velocity, world, m/s.
        R_world_body: (T, 3, 3) trunk attitude.
        foot_contact: (T, 4) bool, measured foot contact.
        stance: (T, 4) bool, feet the controller treated as stance.
        scheduled_stance: (T, 4) bool, feet the gait clock put in stance.
        cycle_phase: (T,) gait clock phase in [0, 1) (0 before the gait starts).
        trunk_contact: (T,) bool, a robot geom other than a foot touching the ground.
        v_cmd_mps: (T,) forward speed command, m/s.
        tick_time_us: (T,) wall time of the controller's command(), microseconds.
        mpc_solved: (T,) bool, the QP was solved at this tick.
        mpc_failed: (T,) bool, the last QP solve at this tick had failed.
        saturated_joints: (T,) joints at their torque limit.
        status: "ok", "fell" (trunk tilt over 60 deg or trunk contact) or "diverged".
        message: why, when not "ok".
        wall_time_s: wall time of the whole loop (controller and physics), s.
    """

    gait: GaitParams
    speed_mps: float
    gait_start_s: float
    ramp_s: float
    t_s: np.ndarray
    com_pos_m: np.ndarray
    com_vel_mps: np.ndarray
    R_world_body: np.ndarray
    foot_contact: np.ndarray
    stance: np.ndarray
    scheduled_stance: np.ndarray
    cycle_phase: np.ndarray
    trunk_contact: np.ndarray
    v_cmd_mps: np.ndarray
    tick_time_us: np.ndarray
    mpc_solved: np.ndarray
    mpc_failed: np.ndarray
    saturated_joints: np.ndarray
    status: str
    message: str
    wall_time_s: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                value.setflags(write=False)

    @property
    def duration_s(self) -> float:
        return float(len(self.t_s) * CTRL_DT_S)

    @property
    def real_time_factor(self) -> float:
        """Simulated time over wall time (> 1: faster than real time)."""
        return self.duration_s / self.wall_time_s if self.wall_time_s > 0 else math.inf

    @property
    def tilt_deg(self) -> np.ndarray:
        """(T,) angle between the trunk's z axis and the world's, deg."""
        return np.degrees(np.arccos(np.clip(self.R_world_body[:, 2, 2], -1.0, 1.0)))

    def cycle_speeds(self, from_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Forward (world x) COM speed averaged over each complete gait cycle, m/s.

        Cycles follow the gait clock: cycle j spans ``gait_start + j T`` to ``+ (j + 1) T``;
        those starting at or after ``from_s`` (default: the end of the ramp) and ending
        within the record count. The average is the displacement over the cycle divided by T.

        Returns:
            (start times (C,), s; mean speeds (C,), m/s).
        """
        T = self.gait.period_s
        start = self.gait_start_s + self.ramp_s if from_s is None else float(from_s)
        j0 = max(int(math.ceil((start - self.gait_start_s) / T - 1e-9)), 0)
        starts, speeds = [], []
        t0 = float(self.t_s[0])
        j = j0
        while True:
            a = self.gait_start_s + j * T
            b = a + T
            ia = int(round((a - t0) / CTRL_DT_S))
            ib = int(round((b - t0) / CTRL_DT_S))
            if ib >= len(self.t_s):
                break
            starts.append(a)
            speeds.append((self.com_pos_m[ib, 0] - self.com_pos_m[ia, 0]) / (self.t_s[ib] - self.t_s[ia]))
            j += 1
        return np.array(starts), np.array(speeds)

    def summary(self, from_s: float | None = None) -> dict[str, Any]:
        """Speed tracking, attitude and height after ``from_s`` (default: the end of the ramp), as plain numbers."""
        start = self.gait_start_s + self.ramp_s if from_s is None else float(from_s)
        sel = self.t_s >= start
        _, speeds = self.cycle_speeds(start)
        dev = np.abs(speeds - self.speed_mps) if len(speeds) else np.array([np.nan])
        return {
            "gait": self.gait.gait, "speed_mps": self.speed_mps, "status": self.status,
            "cycles": int(len(speeds)),
            "cycle_speed_mean_mps": float(np.mean(speeds)) if len(speeds) else math.nan,
            "cycle_speed_max_dev_mps": float(np.max(dev)),
            "cycle_speed_max_dev_pct": float(100.0 * np.max(dev) / self.speed_mps) if self.speed_mps > 0 else math.nan,
            "tilt_max_deg": float(np.max(self.tilt_deg[sel])) if sel.any() else math.nan,
            "height_min_m": float(np.min(self.com_pos_m[sel, 2])) if sel.any() else math.nan,
            "height_max_m": float(np.max(self.com_pos_m[sel, 2])) if sel.any() else math.nan,
            "lateral_drift_m": float(np.max(np.abs(self.com_pos_m[:, 1] - self.com_pos_m[0, 1]))),
            "trunk_contact": bool(self.trunk_contact.any()),
            "tick_median_us": float(np.median(self.tick_time_us)),
            "tick_p99_us": float(np.percentile(self.tick_time_us, 99)),
            "mpc_failures": int(self.mpc_failed.sum()),
            "saturated_tick_fraction": float(np.mean(self.saturated_joints > 0)),
            "real_time_factor": self.real_time_factor,
        }


def run_gait(sim: Simulation, gait: "str | GaitParams", speed_mps: float, duration_s: float, *,
             ramp_s: float = 1.5, stand_s: float = 0.3, robot: RobotParams | None = None,
             from_stand: bool = True) -> GaitRun:
    """Walk ``sim``'s robot: stand ``stand_s``, start the gait, ramp the speed to ``speed_mps`` over ``ramp_s``, hold.

    Args:
        sim: the simulation (flat ground); reset to the stand pose first when ``from_stand``.
        gait: a gait name ("pronk", "bound", "trot") or full :class:`GaitParams`.
        speed_mps: target forward speed, 0 to the robot's top speed.
        duration_s: simulated time from the start, s (0 < duration <= 60).
        ramp_s: the speed ramp's duration after the gait starts, s (>= 0).
        stand_s: standing (balanced by the same controller) before the gait starts, s (>= 0).
        robot: SRB parameters (default: the simulated robot's, :func:`jumpcli.sim.measure.robot_params`).
        from_stand: reset ``sim`` to its stand pose first; else start from its current state.

    Returns:
        The per-tick record; it stops early with status "fell" when the trunk tilts over
        60 deg or touches the ground, "diverged" when MuJoCo blows up.

    Raises:
        InputError: an unknown gait, a speed or duration out of range.
    """
    params = gait if isinstance(gait, GaitParams) else GaitParams(gait=gait)
    if robot is None:
        from jumpcli.sim.measure import robot_params

        robot = robot_params(sim.robot)
    speed = _check_speed(speed_mps, robot.top_speed_mps)
    for name, value, lo, hi in (("duration_s", duration_s, 0.0, 60.0), ("ramp_s", ramp_s, 0.0, 30.0),
                                ("stand_s", stand_s, 0.0, 30.0)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or not lo <= value <= hi or (name == "duration_s" and value == 0.0):
            raise InputError(f"{name}: must be a number of s in {'(' if name == 'duration_s' else '['}"
                             f"{lo:g}, {hi:g}], got {value!r}")
    ms = sim.reset_to_stand() if from_stand else sim.state()
    t0 = ms.time_s
    ctl = LocomotionController(robot, params, sim)
    gait_start = t0 + stand_s
    ctl.reset(gait_start_s=gait_start)
    n = int(round(duration_s / CTRL_DT_S))
    rec: dict[str, np.ndarray] = {
        "t_s": np.zeros(n), "com_pos_m": np.zeros((n, 3)), "com_vel_mps": np.zeros((n, 3)),
        "R_world_body": np.zeros((n, 3, 3)), "foot_contact": np.zeros((n, N_FEET), dtype=bool),
        "stance": np.zeros((n, N_FEET), dtype=bool), "scheduled_stance": np.zeros((n, N_FEET), dtype=bool),
        "cycle_phase": np.zeros(n), "trunk_contact": np.zeros(n, dtype=bool),
        "v_cmd_mps": np.zeros(n), "tick_time_us": np.zeros(n), "mpc_solved": np.zeros(n, dtype=bool),
        "mpc_failed": np.zeros(n, dtype=bool), "saturated_joints": np.zeros(n, dtype=np.int16),
    }
    status, message = "ok", ""
    cos_fall = math.cos(math.radians(60.0))
    i = 0
    wall0 = time.perf_counter()
    try:
        for i in range(n):
            ms = sim.state()
            t = t0 + i * CTRL_DT_S
            v_cmd = speed_ramp(t, gait_start, ramp_s, speed)
            c0 = time.perf_counter()
            tau = ctl.command(t, ms, v_cmd)
            rec["tick_time_us"][i] = (time.perf_counter() - c0) * 1e6
            info = ctl.last
            rec["t_s"][i] = ms.time_s
            rec["com_pos_m"][i] = ms.com_pos_world_m
            rec["com_vel_mps"][i] = ms.com_vel_world_mps
            rec["R_world_body"][i] = ms.R_world_body
            rec["foot_contact"][i] = ms.foot_contact
            rec["stance"][i] = info.stance
            rec["scheduled_stance"][i] = info.phase.scheduled_stance
            rec["cycle_phase"][i] = info.phase.cycle_phase
            rec["trunk_contact"][i] = ms.trunk_contact
            rec["v_cmd_mps"][i] = v_cmd
            rec["mpc_solved"][i] = info.mpc_solved
            rec["mpc_failed"][i] = not info.mpc_ok
            rec["saturated_joints"][i] = info.saturated_joints
            if ms.trunk_contact or ms.R_world_body[2, 2] < cos_fall:
                status = "fell"
                message = (f"a robot geom other than a foot (trunk, thigh, shank) touched the ground at "
                           f"t = {ms.time_s:.3f} s" if ms.trunk_contact
                           else f"trunk tilted over 60 deg at t = {ms.time_s:.3f} s")
                i += 1
                break
            sim.step(tau)
        else:
            i = n
    except SimulationError as exc:
        status, message = "diverged", str(exc)
    wall = time.perf_counter() - wall0
    return GaitRun(gait=ctl.gait, speed_mps=speed, gait_start_s=gait_start, ramp_s=float(ramp_s),
                   wall_time_s=wall, status=status, message=message,
                   **{k: v[:i].copy() for k, v in rec.items()})
