"""Closed-loop tracking of a plan on the simulated robot (issue 3, docs/method.md sections 3-5).

One rollout, at the 500 Hz control rate (torques held for the physics substeps in between),
runs four phases. Every transition after settling is read from contact, not the clock;
a maximum duration guards each phase. Every phase after settling controls from, and
switches on, the state seen through one :class:`StateChannel` per rollout (delay and noise
enter there); the rollout records the simulator's true state, which the metrics score.
Joint-space terms (joint PD, Jacobians, bias and inverse-dynamics torques) read the joint
encoders and the simulator's configuration directly, as motor loops do.

1. **settle**: the robot is placed in the plan's initial pose (whole-body COM at the plan's
   initial COM, trunk at its initial rotation, feet on their planned footholds: closed-form
   leg IK, the trunk shifted until the COM is right) and held by joint PD plus the static
   feed-forward torques that carry its weight, until it is still (or :attr:`TrackTuning.settle_max_s`).
2. **takeoff** (the plan's t = 0 is its first tick): the controller (:data:`CONTROLLERS`) reads
   the state through :class:`StateChannel` (the one place where delay and noise enter) and
   returns ground forces; :data:`TORQUE_MAPPINGS` turns them into joint torques for the feet
   both planned and measured in stance; any other leg follows joint PD toward its planned
   foothold. The angular velocity the controller sees is the whole robot's (angular
   momentum over composite inertia, :meth:`Simulation.centroidal_angular_velocity_body`):
   the single rigid body's, the one the flight keeps; the trunk alone spins about twice as
   fast as the whole robot while the feet are planted and the legs lag. After the plan's end
   a leg still down goes limp; the others pull their feet in. Torques are clipped at the
   motor limits and counted. Ends at **liftoff**: the first tick with no foot in contact (or,
   as a guard, :attr:`TrackTuning.takeoff_overrun_s` after the plan's end).
3. **flight**: joint PD to the flight pose (see :func:`_flight_pose`: tucked mid-flip, then
   feet under the hips for the attitude predicted at touchdown, with a Raibert step), until
   **touchdown**: the first foot contact after liftoff while the COM comes down.
4. **landing**, for :attr:`TrackTuning.landing_s` (at least
   :data:`jumpcli.run.metrics.SETTLED_AFTER_S`, so a fall is seen): the feet in contact carry a
   balance wrench (:class:`_LandingBalance`: a soft spring-damper on the COM height, braking
   of the horizontal velocity, the trunk levelled), the others reach down for the ground
   (:func:`_reach_ground_pose`). Both controllers share flight and landing.

The only external force ever applied is the optional push (:class:`TrackOptions`), a
disturbance on the trunk. Mass and friction changes act on the simulated robot and scene
only; the plan and the controller keep the nominal model. A simulation that diverges ends
the rollout with status "diverged" instead of raising.

Entry points: :func:`run_track` (settle, then the jump); :func:`track_from` (phases 2-4 on a
simulation already running, from its current tick: the running jumps of :mod:`jumpcli.run.running`
hand over to it at the start of the takeoff cycle). A plan with feet in swing during
takeoff (a running takeoff: trot, bound, pronk) moves them along arcs to their planned
footholds and lifts off only after its last planned touchdown; a static plan has none, and
for it the two entry points are one code path.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.optimize import nnls

from jumpcli.plan import so3
from jumpcli.constants import CTRL_DT_S, GRAVITY_MPS2, N_FEET, N_JOINTS
from jumpcli.control.takeoff import Controller, ForceCommand, OpenLoopController, TrackingState, VBOCController
from jumpcli.errors import ControllerError, InputError, SimulationError, check_range
from jumpcli.plan.linearize import N_STATE
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan.planner import Plan
from jumpcli.robots.params import RobotParams
from jumpcli.sim.measure import robot_params
from jumpcli.run.rollout import PHASE_FLIGHT, PHASE_LANDING, PHASE_SETTLE, PHASE_TAKEOFF, Rollout, score
from jumpcli.sim.simulation import MeasuredState, Simulation
from jumpcli.sim.scene import RobotVariant
from jumpcli.plan.terrain import Terrain

__all__ = [
    "CONTROLLERS",
    "TORQUE_MAPPINGS",
    "StateChannel",
    "StateNoise",
    "TrackOptions",
    "TrackTuning",
    "jump_ticks",
    "landing_region",
    "make_controller",
    "observe",
    "run_track",
    "simulation_for",
    "track_from",
]

# Controller registry: CLI name -> factory taking the plan. A new controller is one entry here; a
# controller of another package needs none (jumpcli.control.plugins: an entry point or package.module:Name).
CONTROLLERS: dict[str, Callable[[Plan], Controller]] = {
    "vboc": VBOCController,
    "open-loop": OpenLoopController,
}


def make_controller(name: str, plan: Plan) -> Controller:
    """The takeoff controller ``name`` for ``plan``: a built-in (:data:`CONTROLLERS`), or a plugin's
    (:func:`jumpcli.control.plugins.plugin_controller`: an entry point or ``package.module:Name``, each call checked).

    Raises:
        ControllerError: a plugin name that names nothing usable, or whose factory failed.
    """
    if name in CONTROLLERS:
        return CONTROLLERS[name](plan)
    from jumpcli.control.plugins import plugin_controller

    return plugin_controller(name, plan, tuple(CONTROLLERS))


# --------------------------------------------------------------------------- force to torque


def _torques_inverse_dynamics(sim: Simulation, forces_world_n: np.ndarray, stance: np.ndarray) -> np.ndarray:
    """Whole-body inverse dynamics with the commanded contact forces (legs' own dynamics paid for)."""
    return sim.inverse_dynamics_torques(forces_world_n, stance)


def _torques_jacobian_transpose(sim: Simulation, forces_world_n: np.ndarray, stance: np.ndarray) -> np.ndarray:
    """``tau = bias - sum_i J_i^T f_i`` over stance feet (leg gravity and Coriolis compensated)."""
    f = np.where(np.asarray(stance, dtype=bool)[:, None], forces_world_n, 0.0)
    return sim.gravity_coriolis_torques() - np.einsum("kij,ki->j", sim.foot_jacobians_world(), f)


# Force-to-torque mapping registry: name -> f(sim, forces (4, 3) world N, stance (4,)) -> (12,) N m.
TORQUE_MAPPINGS: dict[str, Callable[[Simulation, np.ndarray, np.ndarray], np.ndarray]] = {
    "inverse-dynamics": _torques_inverse_dynamics,
    "jacobian-transpose": _torques_jacobian_transpose,
}


# --------------------------------------------------------------------------- options


def _bad(option: str, problem: str, value: Any) -> InputError:
    return InputError(f"track option {option}: {problem}, got {value!r}")


def _number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> float:
    return check_range(name, value, lo, hi, _bad, lo_open=lo_open, unit=unit)


@dataclass(frozen=True)
class TrackOptions:
    """Everything a user may vary in a rollout; validated on construction (InputError naming the option).

    Attributes:
        controller: a key of :data:`CONTROLLERS` ("vboc", "open-loop"), or a plugin's controller
            (:mod:`jumpcli.control.plugins`: an entry point name or ``package.module:Name``).
        torque_mapping: a key of :data:`TORQUE_MAPPINGS`.
        push_force_n: magnitude of a push on the trunk, N (0: none; at most 1000).
        push_direction: (3,) its direction, world frame (normalised here; any non-zero vector).
        push_start_s: when it starts, s after the start of takeoff (>= 0).
        push_duration_s: how long it lasts, s (> 0 when there is a push).
        payload_kg: extra mass welded to the trunk, kg (0-30).
        mass_scale, inertia_scale: factors on every body's mass and (on top) inertia (0.1-10).
        friction_mu: ground friction; None: the motion's ``physics.mu``.
        state_delay_ticks: the controller sees the state this many control ticks late (0-50).
        noise_*: standard deviations of white Gaussian noise on the observed COM position (m),
            trunk rotation (rad, a random rotation vector), COM velocity (m/s), body angular
            velocity (rad/s) and foot positions (m); 0: none.
        seed: seeds the noise (every random draw of a rollout).
    """

    controller: str = "vboc"
    torque_mapping: str = "inverse-dynamics"
    push_force_n: float = 0.0
    push_direction: tuple[float, float, float] = (0.0, 1.0, 0.0)
    push_start_s: float = 0.1
    push_duration_s: float = 0.05
    payload_kg: float = 0.0
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    friction_mu: float | None = None
    state_delay_ticks: int = 0
    noise_com_pos_m: float = 0.0
    noise_rot_rad: float = 0.0
    noise_com_vel_mps: float = 0.0
    noise_omega_radps: float = 0.0
    noise_foot_pos_m: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.controller, str):
            raise _bad("controller", "expected a controller name", self.controller)
        if self.controller not in CONTROLLERS:
            from jumpcli.control.plugins import plugin_problem

            problem = plugin_problem(self.controller, tuple(CONTROLLERS))
            if problem is not None:
                raise _bad("controller", problem, self.controller)
        if self.torque_mapping not in TORQUE_MAPPINGS:
            raise _bad("torque_mapping", f"unknown mapping (known: {', '.join(TORQUE_MAPPINGS)})",
                       self.torque_mapping)
        set_ = lambda name, v: object.__setattr__(self, name, v)  # noqa: E731
        set_("push_force_n", _number("push_force_n", self.push_force_n, 0.0, 1000.0, unit="N"))
        try:
            direction = np.array(self.push_direction, dtype=float).reshape(3)
        except (TypeError, ValueError):
            raise _bad("push_direction", "expected three numbers", self.push_direction) from None
        norm = float(np.linalg.norm(direction))
        if not (np.all(np.isfinite(direction)) and norm > 1e-9):
            raise _bad("push_direction", "expected a finite, non-zero vector", self.push_direction)
        set_("push_direction", tuple(float(x) for x in direction / norm))
        set_("push_start_s", _number("push_start_s", self.push_start_s, 0.0, 10.0, unit="s"))
        set_("push_duration_s", _number("push_duration_s", self.push_duration_s, 0.0, 10.0, unit="s"))
        if self.push_force_n > 0.0 and self.push_duration_s == 0.0:
            raise _bad("push_duration_s", "must be > 0 s for a push", self.push_duration_s)
        set_("payload_kg", _number("payload_kg", self.payload_kg, 0.0, 30.0, unit="kg"))
        set_("mass_scale", _number("mass_scale", self.mass_scale, 0.1, 10.0))
        set_("inertia_scale", _number("inertia_scale", self.inertia_scale, 0.1, 10.0))
        if self.friction_mu is not None:
            set_("friction_mu", _number("friction_mu", self.friction_mu, 0.0, 10.0, lo_open=True))
        delay = self.state_delay_ticks
        if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or not 0 <= delay <= 50:
            raise _bad("state_delay_ticks", "expected a whole number of ticks from 0 to 50", delay)
        set_("state_delay_ticks", int(delay))
        for name, hi in (("noise_com_pos_m", 0.1), ("noise_rot_rad", 0.5), ("noise_com_vel_mps", 1.0),
                         ("noise_omega_radps", 5.0), ("noise_foot_pos_m", 0.1)):
            set_(name, _number(name, getattr(self, name), 0.0, hi))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise _bad("seed", "expected a whole number >= 0", self.seed)
        set_("seed", int(self.seed))

    @property
    def push_vector_n(self) -> np.ndarray:
        """(3,) the push force, world frame, N."""
        return self.push_force_n * np.asarray(self.push_direction)

    @property
    def robot_variant(self) -> RobotVariant:
        return RobotVariant(mass_scale=self.mass_scale, inertia_scale=self.inertia_scale, payload_kg=self.payload_kg)

    @property
    def noise(self) -> "StateNoise":
        return StateNoise(com_pos_m=self.noise_com_pos_m, rot_rad=self.noise_rot_rad,
                          com_vel_mps=self.noise_com_vel_mps, omega_radps=self.noise_omega_radps,
                          foot_pos_m=self.noise_foot_pos_m)

    def as_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["push_direction"] = list(self.push_direction)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "TrackOptions":
        """Options back from :meth:`as_dict` (e.g. a rollout file's header)."""
        kwargs = dict(d)
        kwargs["push_direction"] = tuple(kwargs.get("push_direction", (0.0, 1.0, 0.0)))
        return cls(**kwargs)


# --------------------------------------------------------------------------- observation


@dataclass(frozen=True)
class StateNoise:
    """Standard deviations of the observation noise (see :class:`TrackOptions`); all zero: exact."""

    com_pos_m: float = 0.0
    rot_rad: float = 0.0
    com_vel_mps: float = 0.0
    omega_radps: float = 0.0
    foot_pos_m: float = 0.0

    @property
    def is_zero(self) -> bool:
        return not (self.com_pos_m or self.rot_rad or self.com_vel_mps or self.omega_radps or self.foot_pos_m)


@dataclass(frozen=True, eq=False)
class Observation:
    """What the controllers see of the robot at one control tick (:func:`observe`, :class:`StateChannel`).

    Attributes:
        state: the :class:`jumpcli.sim.simulation.MeasuredState` as the flight, landing and gait
            controllers and the phase logic read it: the estimated part (COM position and
            velocity, trunk rotation and body angular velocity, foot contact points, foot and
            trunk contact flags, and its ``time_s``) delayed and noisy; the joint angles and
            velocities current (the joint encoders feed the motor loops directly, no
            estimator in between).
        tracking: the takeoff controller's :class:`jumpcli.control.takeoff.TrackingState` of the
            same estimate, its angular velocity the whole robot's when one was given
            (``omega_body_radps`` of :func:`observe`), else the trunk's.
    """

    state: MeasuredState
    tracking: TrackingState


def observe(measured: MeasuredState, noise: StateNoise | None = None,
            rng: np.random.Generator | None = None, omega_body_radps: np.ndarray | None = None,
            R_world_body: np.ndarray | None = None) -> Observation:
    """What the controllers see of the simulator's state: the one function between the two.

    The whole-robot COM position and velocity, the trunk rotation and angular velocity (and
    for the takeoff controller ``omega_body_radps`` if given, e.g. the whole robot's average
    one, and ``R_world_body`` if given, e.g. the whole robot's attitude integrated from it),
    the foot contact points and contact flags, optionally with white Gaussian noise
    (``noise`` with ``rng``; the rotation noise is ``R exp(n)``; one draw per quantity, the
    same in both views). An estimator would go here.
    """
    omega = measured.omega_body_radps if omega_body_radps is None else np.asarray(omega_body_radps, dtype=float)
    R_seen = measured.R_world_body if R_world_body is None else np.asarray(R_world_body, dtype=float)
    if noise is None or noise.is_zero:
        return Observation(state=measured, tracking=TrackingState(
            com_pos_world_m=measured.com_pos_world_m, R_world_body=R_seen,
            com_vel_world_mps=measured.com_vel_world_mps, omega_body_radps=omega,
            foot_pos_world_m=measured.foot_pos_world_m, foot_contact=measured.foot_contact,
            joint_pos_rad=measured.joint_pos_rad, R_world_trunk=measured.R_world_body))
    if rng is None:
        raise ValueError("observe: noise needs a random generator")
    com = measured.com_pos_world_m + noise.com_pos_m * rng.normal(size=3)
    R_noise = so3.exp(noise.rot_rad * rng.normal(size=3))
    R = measured.R_world_body @ R_noise
    vel = measured.com_vel_world_mps + noise.com_vel_mps * rng.normal(size=3)
    d_omega = noise.omega_radps * rng.normal(size=3)
    feet = measured.foot_pos_world_m + noise.foot_pos_m * rng.normal(size=(N_FEET, 3))
    state = dataclasses.replace(measured, com_pos_world_m=com, R_world_body=R, com_vel_world_mps=vel,
                                omega_body_radps=measured.omega_body_radps + d_omega, foot_pos_world_m=feet)
    return Observation(state=state, tracking=TrackingState(
        com_pos_world_m=com, R_world_body=R_seen @ R_noise, com_vel_world_mps=vel, omega_body_radps=omega + d_omega,
        foot_pos_world_m=feet, foot_contact=measured.foot_contact, joint_pos_rad=measured.joint_pos_rad,
        R_world_trunk=R))


class StateChannel:
    """The controllers' view of the state: :func:`observe` behind a delay of ``delay_ticks`` ticks.

    One channel per rollout, created once and read by every phase (settle, run-up, takeoff,
    flight, landing, gait): call it with the state measured at each control tick; it answers
    the :class:`Observation` of ``delay_ticks`` ticks earlier (the oldest one while fewer have
    been seen), with the joint angles and velocities of now. Asked again at the same
    simulation time (a phase handing over to the next within one tick) it answers the same,
    drawing no new noise.
    """

    def __init__(self, delay_ticks: int = 0, noise: StateNoise | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.delay_ticks = int(delay_ticks)
        self.noise = noise
        self.rng = rng
        self._buffer: deque[Observation] = deque(maxlen=self.delay_ticks + 1)
        self._last: tuple[float, Observation] | None = None

    def __call__(self, measured: MeasuredState, omega_body_radps: np.ndarray | None = None,
                 R_world_body: np.ndarray | None = None) -> Observation:
        if self._last is not None and self._last[0] == measured.time_s:
            return self._last[1]
        self._buffer.append(observe(measured, self.noise, self.rng, omega_body_radps, R_world_body))
        seen = self._buffer[0]
        if self.delay_ticks > 0:
            seen = Observation(state=dataclasses.replace(seen.state, joint_pos_rad=measured.joint_pos_rad,
                                                         joint_vel_radps=measured.joint_vel_radps),
                               tracking=seen.tracking)
        self._last = (measured.time_s, seen)
        return seen


# --------------------------------------------------------------------------- the rollout


def _equilibrium_forces(state: MeasuredState, weight_n: float) -> np.ndarray:
    """(4, 3) vertical forces carrying ``weight_n`` with no moment about the COM (minimum norm)."""
    rel = state.foot_pos_world_m - state.com_pos_world_m
    rows = np.vstack([np.ones(N_FEET), rel[:, 1], rel[:, 0]])
    fz = np.linalg.lstsq(rows, [weight_n, 0.0, 0.0], rcond=None)[0]
    forces = np.zeros((N_FEET, 3))
    forces[:, 2] = fz
    return forces


def _retracted(sim: Simulation, ms: MeasuredState, ph: "_Phases", i: int, q_end_ref: list,
               tuning: TrackTuning, q_tucked: np.ndarray | None = None) -> np.ndarray:
    """(12,) joint targets after the plan's liftoff time: the legs of then, pulled in to ``retract_length_m``;
    or, for a flight that tucks, the tucked flight pose ``q_tucked`` straight away (one swing, not two)."""
    if not q_end_ref:
        ph.plan_end = i
        q_end_ref.append(sim.leg_retracted(ms.joint_pos_rad, tuning.retract_length_m) if q_tucked is None
                         else np.asarray(q_tucked, dtype=float))
    return q_end_ref[0]


def _predict_touchdown_s(ms: MeasuredState, drop_m: float) -> float:
    """Time, s, until the COM comes down to ``drop_m`` below where it is now (ballistic; negative ``drop_m``:
    a height above it, reached on the way down after the apex); 0 if it never gets there or is past it."""
    vz = float(ms.com_vel_world_mps[2])
    disc = vz * vz + 2.0 * GRAVITY_MPS2 * drop_m
    if disc < 0.0:
        return 0.0
    return max((vz + math.sqrt(disc)) / GRAVITY_MPS2, 0.0)


def _com_in_trunk_now(sim: Simulation, ms: MeasuredState, robot: RobotParams) -> np.ndarray:
    """(3,) the whole robot's COM in the trunk frame (trunk origin) at the measured leg pose, m.

    The feet's trunk-frame centres (forward kinematics of the measured joint angles) less their
    COM-relative positions rotated into the trunk frame, averaged over the feet. Legs swung
    sideways or forward carry the COM with them (a quarter of the mass is in the legs): landing
    feet placed about the stand pose's COM offset would be off by that shift, and by its
    height once the trunk is tilted.
    """
    centres_world = ms.foot_pos_world_m + [0.0, 0.0, robot.foot_radius_m]
    rel_trunk = (centres_world - ms.com_pos_world_m) @ ms.R_world_body
    return np.mean(sim.leg_forward_kinematics_body(ms.joint_pos_rad) - rel_trunk, axis=0)


def _landing_feet_trunk(ms: MeasuredState, R_td: np.ndarray, robot: RobotParams, tuning: TrackTuning,
                        landing_height: float, t_td: float, com_in_trunk_m: np.ndarray) -> np.ndarray:
    """(4, 3) foot sphere centres in the trunk frame for a touchdown with the trunk at ``R_td``.

    ``com_in_trunk_m`` (3,): where the whole robot's COM is in the trunk frame now
    (:func:`_com_in_trunk_now`), the point the feet are placed about.

    The feet go in the legs' frame F (the touchdown attitude with ``flight_level_fraction`` of
    its tilt taken out): under the hips (the stand pose's xy) at ``landing_height`` below the
    COM along F's -z, shifted by the capture step ``landing_capture_gain * v_xy * sqrt(h / g)``
    of the COM's horizontal velocity at touchdown (the linear inverted pendulum's capture
    point at that height: where a foot stops the COM over it), each leg no longer than
    ``landing_leg_length_m`` (a straight leg meets the ground stiffly): a foot beyond it is
    raised, and its step shortened, onto that sphere.
    """
    v = ms.com_vel_world_mps
    yaw = math.atan2(R_td[1, 0], R_td[0, 0])
    R_yaw = so3.exp(np.array([0.0, 0.0, yaw]))
    F = R_yaw @ so3.exp((1.0 - tuning.flight_level_fraction) * so3.log(R_yaw.T @ R_td))
    M = F.T @ R_td                                   # trunk-frame coordinates -> F coordinates
    hips = robot.hip_pos_body_m @ M.T
    feet = (robot.foot_pos_stand_body_m * [1.0, 1.0, 0.0]) @ M.T
    feet[:, 2] = -landing_height
    capture_s = tuning.landing_capture_gain * math.sqrt(landing_height / GRAVITY_MPS2)
    feet[:, :2] += capture_s * (F.T @ v)[:2]
    cap = tuning.landing_leg_length_m
    rel = feet - hips
    horiz = np.hypot(rel[:, 0], rel[:, 1])
    horiz_max = math.sqrt(max(cap * cap - landing_height ** 2, 0.0))
    shrink = np.minimum(1.0, horiz_max / np.maximum(horiz, 1e-9))
    rel[:, :2] *= shrink[:, None]
    rel[:, 2] = np.maximum(rel[:, 2], -np.sqrt(np.maximum(cap * cap - np.sum(rel[:, :2] ** 2, axis=1), 0.0)))
    feet = hips + rel
    return (feet + [0.0, 0.0, robot.foot_radius_m]) @ M + com_in_trunk_m


def _flight_pose(sim: Simulation, ms: MeasuredState, omega_c_body: np.ndarray, q_neutral: np.ndarray,
                 robot: RobotParams, tuning: TrackTuning, terrain: Terrain, landing_ground_z: float,
                 landing_height: float, flight_time_s: float) -> np.ndarray:
    """(12,) joint targets in flight: from the neutral pose into the landing pose for the touchdown it sees coming.

    The legs leave ``q_neutral`` (the stand pose, the single rigid body the plan's rotation
    assumes; pulled in if the flight crosses higher ground, :func:`crosses_higher_ground`) and
    blend, smoothly in joint space, into the landing pose (:func:`_landing_feet_trunk`) for the
    attitude predicted at touchdown (ballistic COM down to ``landing_height`` over
    ``landing_ground_z``; the trunk turning rigidly at the whole robot's angular velocity
    ``omega_c_body`` until then), arriving once ``flight_arrive_fraction`` of the planned
    flight ``flight_time_s`` (s) has passed and holding it, re-levelled every tick, from then on. A foot over ground higher than the landing spot (a hurdle, the
    platform a jump leaves), or over it within ``flight_edge_lookahead_s`` of the COM's travel,
    is pulled in to a leg length of ``flight_edge_tuck_height_m``.
    """
    R = ms.R_world_body
    com = ms.com_pos_world_m
    t_td = _predict_touchdown_s(ms, float(com[2] - landing_ground_z - landing_height))
    # Into the landing pose by mid-flight (planned): every leg move turns the trunk by its reaction,
    # and only a move that is over well before touchdown leaves the ticks after it to re-level the
    # feet for the attitude it caused (a lateral capture step rolls the trunk by tens of degrees).
    s = _smoothstep((1.0 - t_td / max(flight_time_s, 1e-3)) / tuning.flight_arrive_fraction)
    if s <= 0.0:
        q = np.array(q_neutral, dtype=float)
    else:
        R_td = R @ so3.exp(np.asarray(omega_c_body, dtype=float) * t_td)
        q_land, _ = sim.leg_inverse_kinematics_body(_landing_feet_trunk(ms, R_td, robot, tuning, landing_height, t_td,
                                                                      _com_in_trunk_now(sim, ms, robot)))
        q = (1.0 - s) * np.asarray(q_neutral, dtype=float) + s * q_land
    # A foot over ground higher than the landing spot (a hurdle, the platform the jump leaves), or
    # about to be (the COM's travel in flight_edge_lookahead_s), is pulled in to clear it.
    feet = ms.foot_pos_world_m[:, :2]
    ahead = feet + tuning.flight_edge_lookahead_s * ms.com_vel_world_mps[:2]
    high = [k for k in range(N_FEET)
            if max(terrain.height_m(float(feet[k, 0]), float(feet[k, 1])),
                   terrain.height_m(float(ahead[k, 0]), float(ahead[k, 1]))) > landing_ground_z + 0.01]
    if high:
        tucked = sim.leg_retracted(q, tuning.flight_edge_tuck_height_m)
        for k in high:
            q[3 * k:3 * k + 3] = tucked[3 * k:3 * k + 3]
    return q


def _reach_ground_pose(sim: Simulation, ms: MeasuredState, robot: RobotParams, tuning: TrackTuning,
                       terrain: Terrain, landing_ground_z: float) -> np.ndarray:
    """(12,) joint targets after touchdown for the legs not in contact: each foot reaches for the ground.

    The target is the world point under the foot's stand position at the trunk's heading
    (the trunk's pitch and roll taken out), ``landing_reach_depth_m`` below the terrain there
    (``landing_ground_z`` over a gap), so that the foot comes down and finds support.
    """
    R = ms.R_world_body
    R_yaw = so3.exp(np.array([0.0, 0.0, math.atan2(R[1, 0], R[0, 0])]))
    hips = ms.com_pos_world_m + robot.hip_pos_body_m @ R.T
    feet = hips + ((robot.foot_pos_stand_body_m - robot.hip_pos_body_m) * [1.0, 1.0, 0.0]) @ R_yaw.T
    for k in range(N_FEET):
        z = terrain.height_m(float(feet[k, 0]), float(feet[k, 1]))
        feet[k, 2] = (z if math.isfinite(z) else landing_ground_z) - tuning.landing_reach_depth_m
    q, _ = sim.leg_inverse_kinematics(feet)
    return q


def _pyramid_basis(mu: float) -> np.ndarray:
    """(3, 4) edges of the friction pyramid |f_x| + |f_y| <= mu f_z (columns); non-negative mixes stay inside."""
    return np.array([[mu, -mu, 0.0, 0.0], [0.0, 0.0, mu, -mu], [1.0, 1.0, 1.0, 1.0]])


class _LandingBalance:
    """Landing and standing: a COM and trunk acceleration asked of the ground forces of the stance feet.

    Every tick a PD law gives the COM acceleration (its height ``com_height`` above the
    stance feet, the horizontal velocity braked, the COM drawn to the feet's centroid once
    three are down) and the trunk's angular acceleration (level at its current heading, its
    rate damped). The wrench ``m (a - g)``, ``I alpha`` (nominal SRB model) is shared among
    the stance feet by non-negative least squares over the edges of each foot's friction
    pyramid (regularised: the forces spread; inside friction by construction), each foot's
    normal force capped at ``landing_force_max_n``. The stance legs realise their forces by
    ``-J^T f`` plus their own gravity and Coriolis torques: a virtual spring-damper between
    the trunk and the ground, soft enough that a hard touchdown is taken over the legs'
    stroke, not by a stiff leg (a straight leg at 2.6 m/s put 500 N on one foot).
    """

    def __init__(self, robot: RobotParams, tuning: TrackTuning, mu: float) -> None:
        self.m = robot.mass_kg
        self.inertia = robot.inertia_body_kgm2
        self.com_height = robot.com_height_stand_m
        self.t = tuning
        self.basis = _pyramid_basis(tuning.landing_friction_fraction * mu)
        self._systems: dict[int, np.ndarray] = {}

    def _system(self, n: int) -> np.ndarray:
        """The (6 + 4n, 4n) least-squares matrix for n stance feet; its force and regulariser rows are constant."""
        A = self._systems.get(n)
        if A is None:
            A = np.zeros((6 + 4 * n, 4 * n))
            A[:3] = np.tile(self.basis, n)
            A[6:] = math.sqrt(self.t.landing_force_reg) * np.eye(4 * n)
            self._systems[n] = A
        return A

    def forces(self, ms: MeasuredState, stance: np.ndarray) -> np.ndarray:
        """(4, 3) ground forces on the robot, world frame, N (zero for feet not in stance)."""
        t = self.t
        idx = np.flatnonzero(stance)
        out = np.zeros((N_FEET, 3))
        if idx.size == 0:
            return out
        c, v = ms.com_pos_world_m, ms.com_vel_world_mps
        feet = ms.foot_pos_world_m[idx]
        a = np.empty(3)
        gain_xy = t.landing_kp_xy if idx.size >= 3 else 0.0
        a[:2] = gain_xy * (feet[:, :2].mean(axis=0) - c[:2]) - t.landing_kd_xy * v[:2]
        z_des = float(feet[:, 2].mean()) + self.com_height
        a[2] = min(t.landing_kp_z * (z_des - c[2]) - t.landing_kd_z * v[2], t.landing_accel_max_mps2)
        R = ms.R_world_body
        R_des = so3.exp(np.array([0.0, 0.0, math.atan2(R[1, 0], R[0, 0])]))
        alpha_body = t.landing_kp_rot * so3.log(R.T @ R_des) - t.landing_kd_rot * ms.omega_body_radps
        force = self.m * (a + [0.0, 0.0, GRAVITY_MPS2])
        torque = R @ (self.inertia @ alpha_body)
        n = idx.size
        # Rows: the force (3), the weighted moment about the COM (3), the regulariser (4n).
        A = self._system(n)
        # Moment of each pyramid edge e of foot k, (p_k - c) x e, all feet and edges at once
        # (written out: np.cross costs more than the whole NNLS at this size).
        r = feet - c
        rx, ry, rz = r[:, 0:1], r[:, 1:2], r[:, 2:3]                               # (n, 1)
        ex, ey, ez = self.basis                                                    # (4,) each
        w = t.landing_torque_weight
        A[3] = (w * (ry * ez - rz * ey)).ravel()
        A[4] = (w * (rz * ex - rx * ez)).ravel()
        A[5] = (w * (rx * ey - ry * ex)).ravel()
        b = np.zeros(6 + 4 * n)
        b[:3] = force
        b[3:6] = t.landing_torque_weight * torque
        lam, _ = nnls(A, b, maxiter=50 * 4 * n)
        f = (self.basis @ lam.reshape(n, 4).T).T
        fz = f[:, 2]
        f *= np.where(fz > t.landing_force_max_n, t.landing_force_max_n / np.maximum(fz, 1e-9), 1.0)[:, None]
        out[idx] = f
        return out


def crosses_higher_ground(plan: Plan) -> bool:
    """Whether the plan's predicted flight passes over terrain higher than the ground it leaves or lands on
    (a hurdle, the platform it leaves or lands on): then the legs fly tucked."""
    from jumpcli.plan.choices import higher_boxes_crossed

    pr, terrain = plan.prediction, plan.spec.terrain
    z_land = float(plan.reference.target_com_world_m[2]) - plan_com_height_stand_m(plan)
    x0, y0 = (float(v) for v in plan.X[0, :2])
    z_lo = terrain.height_m(x0, y0)
    ground = min(z_land, z_lo) if math.isfinite(z_lo) else z_land
    return bool(higher_boxes_crossed(terrain, pr.liftoff_com_pos_m, pr.touchdown_com_pos_m, ground))


def plan_com_height_stand_m(plan: Plan) -> float:
    """The standing COM height the plan's landing target assumes (target z minus the terrain there)."""
    target = plan.reference.target_com_world_m
    ground = plan.spec.terrain.height_m(float(target[0]), float(target[1]))
    return float(target[2] - ground) if math.isfinite(ground) else float(target[2])


class _Recorder:
    """Preallocated per-tick arrays of a rollout (see :class:`jumpcli.run.rollout.Rollout`)."""

    def __init__(self, capacity: int, nq: int, nv: int) -> None:
        nan = np.nan
        self.n = 0
        self.a: dict[str, np.ndarray] = {
            "t_s": np.zeros(capacity), "phase": np.zeros(capacity, dtype=np.int8),
            "qpos": np.zeros((capacity, nq)), "qvel": np.zeros((capacity, nv)),
            "tau_cmd_nm": np.zeros((capacity, N_JOINTS)), "tau_applied_nm": np.zeros((capacity, N_JOINTS)),
            "saturated_joints": np.zeros(capacity, dtype=np.int16),
            "forces_planned_n": np.zeros((capacity, N_FEET, 3)), "forces_cmd_n": np.zeros((capacity, N_FEET, 3)),
            "forces_measured_n": np.zeros((capacity, N_FEET, 3)),
            "foot_contact": np.zeros((capacity, N_FEET), dtype=bool), "body_contact": np.zeros(capacity, dtype=bool),
            "trunk_contact": np.zeros(capacity, dtype=bool),
            "com_pos_m": np.zeros((capacity, 3)), "com_vel_mps": np.zeros((capacity, 3)),
            "R_world_body": np.zeros((capacity, 3, 3)), "omega_body_radps": np.zeros((capacity, 3)),
            "feet_m": np.zeros((capacity, N_FEET, 3)), "push_force_n": np.zeros((capacity, 3)),
            "error_state": np.full((capacity, N_STATE), nan), "orientation_error_deg": np.full(capacity, nan),
            "R_control_world_body": np.full((capacity, 3, 3), nan),
            "qp_failed": np.zeros(capacity, dtype=bool), "qp_iterations": np.zeros(capacity, dtype=np.int32),
            "tick_time_us": np.full(capacity, nan),
            "strike": np.full(capacity, -1, dtype=np.int16), "strike_pos_m": np.zeros((capacity, 3)),
        }
        self.strike_labels: list[str] = []      # "<part> struck <obstacle>", indexed by a["strike"]

    def state(self, sim: Simulation, ms: MeasuredState, phase: int) -> int:
        i = self.n
        if i >= len(self.a["t_s"]):
            raise SimulationError("rollout exceeded its preallocated length")  # pragma: no cover - guard
        a = self.a
        a["t_s"][i] = ms.time_s
        a["phase"][i] = phase
        a["qpos"][i] = sim.data.qpos
        a["qvel"][i] = sim.data.qvel
        a["forces_measured_n"][i] = sim.contact_forces_world()
        a["foot_contact"][i] = ms.foot_contact
        a["body_contact"][i] = ms.trunk_contact      # any robot geom but a foot (simulator's name)
        a["trunk_contact"][i] = ms.trunk_contact and "trunk" in sim.terrain_contact_bodies()
        a["com_pos_m"][i] = ms.com_pos_world_m
        a["com_vel_mps"][i] = ms.com_vel_world_mps
        a["R_world_body"][i] = ms.R_world_body
        a["omega_body_radps"][i] = ms.omega_body_radps
        a["feet_m"][i] = ms.foot_pos_world_m
        strikes = sim.obstacle_strikes()
        if strikes:
            first = strikes[0]
            label = f"{first.part} struck {first.obstacle}"
            if label not in self.strike_labels:
                self.strike_labels.append(label)
            a["strike"][i] = self.strike_labels.index(label)
            a["strike_pos_m"][i] = first.pos_world_m
        self.n += 1
        return i

    def record_torques(self, sim: Simulation, i: int, tau_cmd_nm: np.ndarray, push_force_n: np.ndarray) -> np.ndarray:
        """Record tick ``i``'s push and commanded torques; return them clipped to the motor limits (recorded too)."""
        a = self.a
        a["push_force_n"][i] = push_force_n
        a["tau_cmd_nm"][i] = tau_cmd_nm
        applied, n_saturated = sim.clamp_torques(tau_cmd_nm)
        a["tau_applied_nm"][i] = applied
        a["saturated_joints"][i] = n_saturated
        return applied

    def arrays(self) -> dict[str, Any]:
        """The per-tick arrays recorded so far, and ``strike_labels``."""
        out: dict[str, Any] = {k: v[:self.n].copy() for k, v in self.a.items()}
        out["strike_labels"] = tuple(self.strike_labels)
        return out


@dataclass
class _Phases:
    """Mutable phase bookkeeping of one rollout (tick indices)."""

    phase: int = PHASE_SETTLE
    takeoff_start: int = -1
    liftoff: int | None = None
    touchdown: int | None = None
    flight_start: int = -1
    plan_end: int = 1 << 30     # first tick at or after the plan's liftoff time
    liftoff_after: int | None = None   # first tick a liftoff may be seen (a running takeoff's last touchdown)
    notes: list[str] = field(default_factory=list)


def jump_ticks(plan: Plan, tuning: TrackTuning, landing_s: float | None = None) -> int:
    """The most control ticks :func:`track_from` records (takeoff with its overrun, flight, landing)."""
    dt = plan.tracking.ctrl_dt_s
    plan_T = float(plan.tracking.t_s[-1])
    landing = tuning.landing_s if landing_s is None else landing_s
    return (int(round((plan_T + tuning.takeoff_overrun_s) / dt)) + int(round(tuning.flight_max_s / dt))
            + int(round(landing / dt)) + 4)


def _smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


class _TakeoffSwing:
    """The takeoff legs that are not pushing, in a plan with feet in swing (a running takeoff; a static one has none).

    A foot planned in swing that the plan puts down again later follows an arc from where
    it lifted (measured at the first tick of its swing) to its planned foothold, arriving at
    the planned touchdown: smoothstep in x and y, a ``takeoff_swing_height_m`` bump in z.
    A foot planned down but not in contact yet (late) reaches ``takeoff_swing_probe_m``
    below its foothold. Both by a world-frame spring-damper on the foot (``J^T`` of
    ``takeoff_swing_kp``, ``takeoff_swing_kd``, the arc's velocity fed forward) plus the
    leg's own gravity and Coriolis torques: a leg has 0.2 s to swing ~0.3 m, which joint PD
    at the static swing gains does not follow. A foot the plan does not put down again pulls
    its leg in (``retract_length_m``) under joint PD and holds it.
    """

    def __init__(self, plan: Plan, tuning: TrackTuning) -> None:
        tr = plan.tracking
        c = np.asarray(tr.contact, dtype=bool)
        self.tr, self.tuning = tr, tuning
        self.any = bool((~c).any())
        M = len(tr.t_s)
        # Per sample and foot in swing: the sample of its next planned touchdown (-1: none).
        nxt = np.full((M, N_FEET), -1, dtype=np.int64)
        for i in range(N_FEET):
            upcoming = -1
            for k in range(M - 1, -1, -1):
                if c[k, i] and (k == 0 or not c[k - 1, i]):
                    upcoming = k
                nxt[k, i] = upcoming if not c[k, i] else -1
        self.next_td = nxt
        self.kp = np.asarray(tuning.takeoff_swing_kp, dtype=float)
        self.kd = np.asarray(tuning.takeoff_swing_kd, dtype=float)
        self._start: dict[int, tuple[int, np.ndarray]] = {}     # foot -> (lift sample, lift point)
        self._retract: dict[int, np.ndarray] = {}

    def reset(self) -> None:
        self._start.clear()
        self._retract.clear()

    def torques(self, sim: Simulation, ms: MeasuredState, k: int, swing: np.ndarray, kp_joint: np.ndarray,
                kd_joint: np.ndarray) -> np.ndarray:
        """(12,) torques for the legs in ``swing`` (4,) at plan sample ``k`` (the other legs' entries are 0)."""
        t = self.tuning
        tr = self.tr
        dt = tr.ctrl_dt_s
        bias = sim.gravity_coriolis_torques()
        tau = np.zeros(N_JOINTS)
        jac = sim.foot_jacobians_world()
        qvel = sim.qvel
        R = ms.R_world_body
        w_world = R @ qvel[3:6]
        trunk = sim.data.xpos[sim.trunk_body_id]
        q_joint = ms.joint_pos_rad
        for i in np.flatnonzero(swing):
            cols = slice(3 * i, 3 * i + 3)
            if tr.contact[k, i]:
                # Planned down, not in contact yet: reach for the foothold.
                target = tr.feet_m[k, i] - [0.0, 0.0, t.takeoff_swing_probe_m]
                vel = np.zeros(3)
            else:
                k_td = int(self.next_td[k, i])
                if i not in self._start or self._start[i][0] > k:
                    self._start[i] = (k, ms.foot_pos_world_m[i].copy())
                k0, p0 = self._start[i]
                if k_td < 0:
                    if i not in self._retract:
                        self._retract[i] = sim.leg_retracted(q_joint, t.retract_length_m)[cols]
                    tau[cols] = bias[cols] + (kp_joint[cols] * (self._retract[i] - q_joint[cols])
                                              - kd_joint[cols] * ms.joint_vel_radps[cols])
                    continue
                p1 = tr.feet_m[k_td, i]
                span = max(k_td - k0, 1) * dt
                s = min((k - k0) * dt / span, 1.0)
                b, db = _smoothstep(s), 6.0 * s * (1.0 - s) / span
                bump, dbump = math.sin(math.pi * s), math.pi * math.cos(math.pi * s) / span
                target = p0 + (p1 - p0) * b + np.array([0.0, 0.0, t.takeoff_swing_height_m * bump])
                vel = (p1 - p0) * db + np.array([0.0, 0.0, t.takeoff_swing_height_m * dbump])
                if s >= 1.0:
                    target = p1 - [0.0, 0.0, t.takeoff_swing_probe_m]
                    vel = np.zeros(3)
            J = jac[i][:, cols]
            p = ms.foot_pos_world_m[i]
            v_foot = qvel[0:3] + np.cross(w_world, p - trunk) + J @ ms.joint_vel_radps[cols]
            force = self.kp * (target - p) + self.kd * (vel - v_foot)
            tau[cols] = bias[cols] + J.T @ force
        return tau


# A running takeoff's last stance group may touch down this much before its planned time.
_EARLY_TOUCHDOWN_S: float = 0.05


def _last_touchdown_sample(plan: Plan) -> int:
    """The plan sample of its last planned touchdown (0 when every stance starts at t = 0, a static takeoff)."""
    c = np.asarray(plan.tracking.contact, dtype=bool)
    starts = c[1:] & ~c[:-1]
    rows = np.flatnonzero(starts.any(axis=1))
    return int(rows[-1]) + 1 if rows.size else 0


def track_from(sim: Simulation, plan: Plan, controller: Controller, options: TrackOptions, tuning: TrackTuning,
               rec: "_Recorder", ph: "_Phases", channel: StateChannel, *, landing_s: float | None = None,
               robot: RobotParams | None = None,
               end_landing: Callable[[int, MeasuredState], bool] | None = None) -> tuple[str, str]:
    """Phases 2-4 (takeoff, flight, landing) of ``plan`` on ``sim`` as it is now.

    The current tick is the plan's t = 0, whatever state the robot is in: at rest after
    :func:`run_track`'s settle, or moving, at the start of a running jump's takeoff cycle
    (:mod:`jumpcli.run.running`). Records every tick into ``rec`` and the phase events into
    ``ph`` (``ph.takeoff_start`` is set here); the push of ``options`` is timed from the
    start of takeoff. A plan with feet in swing during takeoff (a running takeoff) moves
    them by :class:`_TakeoffSwing` and lifts off only after its last planned touchdown.
    The landing lasts ``landing_s`` (default ``tuning.landing_s``), or until
    ``end_landing(i, state)`` (asked at every landing tick ``i`` before it is recorded)
    says so: a running jump's gait takes over from there.

    Returns:
        (status, message): "ok" and "", "diverged" and MuJoCo's complaint, or "controller_failed" and
        what a plugin's controller did (:class:`jumpcli.errors.ControllerError`).
    """
    spec = plan.spec
    tr = plan.tracking
    ref = plan.reference
    dt = tr.ctrl_dt_s
    robot = robot or robot_params(spec.robot)   # the controller's nominal model, whatever options.robot_variant does
    tuning = tuning.resolved(robot)
    to_torques = TORQUE_MAPPINGS[options.torque_mapping]
    plan_T = float(tr.t_s[-1])
    last_k = len(tr.t_s) - 1
    takeoff_max = int(round((plan_T + tuning.takeoff_overrun_s) / dt))
    flight_max = int(round(tuning.flight_max_s / dt))
    landing_ticks = int(round((tuning.landing_s if landing_s is None else landing_s) / dt))
    retract_ticks = int(round(tuning.retract_s / dt))
    k_liftoff_from = _last_touchdown_sample(plan)
    # The feet of the plan's last touchdown: liftoff is looked for once one of them is down
    # (or the plan has ended): before, a running takeoff may be between two stance groups.
    last_group = (np.asarray(tr.contact[k_liftoff_from], dtype=bool)
                  & ~np.asarray(tr.contact[max(k_liftoff_from - 1, 0)], dtype=bool)) if k_liftoff_from > 0 else None
    swing_plan = _TakeoffSwing(plan, tuning)
    early_ticks = int(round(_EARLY_TOUCHDOWN_S / dt))
    # A takeoff that lands its last group of feet lifts off no earlier than halfway through their stance:
    # a foot bouncing off the ground at that touchdown (a pronk's) is not the liftoff.
    k_liftoff_gate = k_liftoff_from + (last_k - k_liftoff_from) // 2

    kp_swing, kd_swing = tuning.gains("swing")
    kp_flight, kd_flight = tuning.gains("flight")
    balance = _LandingBalance(robot, tuning, spec.physics.mu)
    # The flight's pose: the stand pose (the rigid body the plan's rotation is about), pulled in when the
    # flight crosses ground higher than the landing spot (a hurdle, the platform it leaves).
    q_neutral = np.array(sim.stand_joint_pos_rad, dtype=float)
    q_tucked = None
    if crosses_higher_ground(plan):
        q_neutral = q_tucked = sim.leg_retracted(q_neutral, tuning.flight_edge_tuck_height_m)
    landing_ground_z = float(ref.target_com_world_m[2]) - plan_com_height_stand_m(plan)
    landing_height = (plan_com_height_stand_m(plan) if tuning.landing_com_height_m is None
                      else tuning.landing_com_height_m)
    push = options.push_vector_n
    push_on = int(round(options.push_start_s / dt))
    push_off = push_on + int(round(options.push_duration_s / dt))

    ph.phase, ph.takeoff_start = PHASE_TAKEOFF, rec.n
    controller.reset()
    swing_plan.reset()
    q_end_ref: list[np.ndarray] = []     # joint angles at the plan's end, set once
    seen_last_down: int | None = None    # the controller saw the plan's last touchdown (it may lift off)
    # The whole robot's attitude, integrated from its average angular velocity from the trunk's
    # attitude at the start of takeoff: the single rigid body's, which the plan's rotation is
    # about. With the feet planted the trunk turns ahead of the robot as a whole (the legs lag,
    # then catch up in flight), so tracking the trunk's own attitude over-rotates it.
    R_whole: np.ndarray | None = None
    omega_prev = np.zeros(3)
    try:
        while True:
            ms = sim.state()
            t0 = time.perf_counter()
            omega_c = sim.centroidal_angular_velocity_body() if tuning.centroidal_omega else None
            if omega_c is not None:
                R_whole = ms.R_world_body.copy() if R_whole is None else R_whole @ so3.exp(omega_prev * dt)
                omega_prev = omega_c
            obs = channel(ms, omega_c, R_whole)
            seen = obs.state                 # what every phase's control and transitions read
            i = rec.n
            # ---- phase transitions, from contact as the controller sees it (the durations only guard)
            if ph.phase == PHASE_TAKEOFF:
                k_now = i - ph.takeoff_start
                if ph.liftoff_after is None and (last_group is None or k_now > last_k or (
                        k_now >= max(k_liftoff_from - early_ticks, k_liftoff_gate)
                        and (ms.foot_contact & last_group).any())):
                    ph.liftoff_after = i     # the scoring's window (the record's own contacts)
                if seen_last_down is None and (last_group is None or k_now > last_k or (
                        k_now >= max(k_liftoff_from - early_ticks, k_liftoff_gate)
                        and (seen.foot_contact & last_group).any())):
                    seen_last_down = i
                if not seen.foot_contact.any() and seen_last_down is not None:
                    ph.phase, ph.liftoff, ph.flight_start = PHASE_FLIGHT, i, i
                elif k_now > takeoff_max:
                    ph.phase, ph.flight_start = PHASE_FLIGHT, i
                    ph.notes.append("takeoff: no liftoff by the end of the plan + takeoff_overrun_s")
            if ph.phase == PHASE_FLIGHT:
                if ph.liftoff is None and not seen.foot_contact.any():
                    ph.liftoff = i
                elif ph.liftoff is not None and seen.foot_contact.any() and seen.com_vel_world_mps[2] < 0.0:
                    ph.phase, ph.touchdown = PHASE_LANDING, i
                elif i - ph.flight_start > flight_max:
                    ph.notes.append("flight: no touchdown within flight_max_s")
                    break
            if ph.phase == PHASE_LANDING and (i - ph.touchdown >= landing_ticks
                                              or (end_landing is not None and end_landing(i, seen))):
                break

            rec.state(sim, ms, ph.phase)
            a = rec.a
            # ---- torques of this tick
            if ph.phase == PHASE_TAKEOFF:
                t_plan = (i - ph.takeoff_start) * dt
                k = min(max(int(math.floor(t_plan / dt + 0.5)), 0), last_k)
                view = obs.tracking
                if swing_plan.any:
                    # A running takeoff: a foot not pushing (planned in swing, or not down yet)
                    # is on its way to its planned foothold; the controller's error model keeps
                    # feet put (dp_i' = 0), so it sees the foot there rather than a foothold
                    # error it cannot act on.
                    down = tr.contact[k] & view.foot_contact
                    if not down.all():
                        view = dataclasses.replace(view, foot_pos_world_m=np.where(
                            down[:, None], view.foot_pos_world_m, tr.feet_m[k]))
                cmd: ForceCommand = controller.command(t_plan, view)
                if k < last_k:
                    stance = tr.contact[k] & seen.foot_contact
                    tau = to_torques(sim, cmd.forces_world_n, stance)
                    if not stance.all():
                        swing = np.repeat(~stance, 3)
                        if swing_plan.any:
                            pd = swing_plan.torques(sim, seen, k, ~stance, kp_flight, kd_flight)
                        else:
                            q_swing, _ = sim.leg_inverse_kinematics(tr.feet_m[k])
                            pd = sim.gravity_coriolis_torques() + sim.joint_pd(q_swing, kp_swing, kd_swing)
                        tau = np.where(swing, pd, tau)
                else:
                    # The plan has lifted off: stop pushing. A leg still down goes limp (only its
                    # own weight and inertia compensated) so that the ground neither pushes nor
                    # drags it; a leg that is up pulls its foot in along its line.
                    pd = sim.joint_pd(_retracted(sim, seen, ph, i, q_end_ref, tuning, q_tucked), kp_flight,
                                      kd_flight)
                    tau = np.where(np.repeat(seen.foot_contact, 3), sim.gravity_coriolis_torques(), pd)
                a["tick_time_us"][i] = (time.perf_counter() - t0) * 1e6
                a["forces_planned_n"][i] = cmd.planned_forces_world_n
                a["forces_cmd_n"][i] = cmd.forces_world_n
                a["error_state"][i] = cmd.error_state
                a["R_control_world_body"][i] = view.R_world_body
                a["qp_failed"][i] = cmd.qp_failed
                a["qp_iterations"][i] = cmd.qp_iterations
                a["orientation_error_deg"][i] = math.degrees(float(so3.angle(tr.R[k].T @ ms.R_world_body)))
            elif ph.phase == PHASE_FLIGHT:
                if i - ph.plan_end < retract_ticks:
                    q_air = _retracted(sim, seen, ph, i, q_end_ref, tuning, q_tucked)
                else:
                    q_air = _flight_pose(sim, seen, obs.tracking.omega_body_radps, q_neutral, robot, tuning,
                                         spec.terrain, landing_ground_z, landing_height,
                                         float(plan.prediction.flight_time_s))
                tau = sim.joint_pd(q_air, kp_flight, kd_flight)
            else:
                # Feet still in the air reach for the ground; feet down carry the balance wrench.
                q_reach = _reach_ground_pose(sim, seen, robot, tuning, spec.terrain, landing_ground_z)
                tau = sim.joint_pd(q_reach, kp_flight, kd_flight)
                stance = seen.foot_contact
                if stance.any():
                    f = balance.forces(seen, stance)
                    tau_stance = (sim.gravity_coriolis_torques()
                                  - np.einsum("kij,ki->j", sim.foot_jacobians_world(), f)
                                  - tuning.landing_stance_kd * seen.joint_vel_radps)
                    tau = np.where(np.repeat(stance, 3), tau_stance, tau)

            # ---- the push (a disturbance) and the step
            t_rel = i - ph.takeoff_start
            f_push = push if (push.any() and push_on <= t_rel < push_off) else np.zeros(3)
            applied = rec.record_torques(sim, i, tau, f_push)
            sim.set_trunk_force(f_push)
            sim.step(applied)
    except ControllerError as exc:  # a plugin controller raised or answered nonsense: the rollout ends here
        rec.n = max(rec.n - 1, 0)   # the tick it failed in did not complete
        return "controller_failed", str(exc)
    except SimulationError as exc:
        rec.n = max(rec.n - 1, 0)   # the tick that blew up did not complete
        return "diverged", str(exc)
    return "ok", ""


def run_track(plan: Plan, options: TrackOptions = TrackOptions(), *, tuning: TrackTuning = TrackTuning(),
              plan_path: str | None = None) -> Rollout:
    """Simulate ``plan`` closed-loop in MuJoCo with ``options.controller`` and score it.

    Args:
        plan: the plan to track (its spec gives the terrain and the friction).
        options: controller, disturbances, model changes, delay, noise, seed.
        tuning: gains and phase limits (defaults are the tuned ones).
        plan_path: the plan file's path, recorded in the rollout (optional).

    Returns:
        The :class:`jumpcli.run.rollout.Rollout`, with ``status`` "diverged" if MuJoCo blew up,
        "controller_failed" if a plugin's controller raised or returned an unusable command.

    Raises:
        InputError: bad options; SimulationError: the scene cannot be built or the robot
        cannot be placed in the plan's initial pose; ControllerError (a SimulationError): a plugin
        controller's factory failed.
    """
    if not isinstance(options, TrackOptions):
        raise InputError(f"track options must be TrackOptions, got {type(options).__name__}")
    spec = plan.spec
    tr = plan.tracking
    ref = plan.reference
    dt = tr.ctrl_dt_s
    if abs(dt - CTRL_DT_S) > 1e-12:
        raise InputError(f"{spec.source}: the plan's control period {dt} s is not {CTRL_DT_S} s")
    sim, effective = simulation_for(spec, options, dt)
    tuning = tuning.resolved(robot_params(spec.robot))
    controller = make_controller(options.controller, plan)
    rng = np.random.default_rng(options.seed)
    channel = StateChannel(options.state_delay_ticks, options.noise, rng)

    settle_min = int(round(tuning.settle_min_s / dt))
    settle_max = int(round(tuning.settle_max_s / dt))
    capacity = settle_max + jump_ticks(plan, tuning) + 8
    rec = _Recorder(capacity, sim.model.nq, sim.model.nv)
    kp_settle, kd_settle = tuning.gains("settle")

    # Settle: the plan's initial pose, held by PD around it plus the weight-carrying torques.
    placed, q_placed = sim.place(tr.com_pos_m[0], tr.R[0], ref.feet0_world_m)
    tau_hold = sim.inverse_dynamics_torques(_equilibrium_forces(placed, sim.mass_kg * GRAVITY_MPS2),
                                            np.ones(N_FEET, dtype=bool))
    ph = _Phases()
    status, message = "ok", ""
    no_push = np.zeros(3)
    wall0 = time.perf_counter()
    try:
        while True:
            ms = sim.state()
            omega_seen = sim.centroidal_angular_velocity_body() if tuning.centroidal_omega else None
            i = rec.n
            # Settling is the experiment's set-up, not the robot's control: it ends when the
            # simulated robot is still. The channel still sees every tick (its delay line fills).
            if i >= settle_min:
                still = (np.linalg.norm(ms.com_vel_world_mps) < tuning.still_speed_mps
                         and np.linalg.norm(ms.omega_body_radps) < tuning.still_omega_radps)
                if still or i >= settle_max:
                    if not still:
                        ph.notes.append("settle: not still at settle_max_s")
                    break
            rec.state(sim, ms, PHASE_SETTLE)
            channel(ms, omega_seen)
            tau = tau_hold + sim.joint_pd(q_placed, kp_settle, kd_settle)
            applied = rec.record_torques(sim, i, tau, no_push)
            sim.set_trunk_force(no_push)
            sim.step(applied)
    except SimulationError as exc:
        status, message = "diverged", str(exc)
        rec.n = max(rec.n - 1, 0)   # the tick that blew up did not complete
    if status == "ok":
        status, message = track_from(sim, plan, controller, options, tuning, rec, ph, channel)
    wall = time.perf_counter() - wall0
    if ph.takeoff_start < 0:
        ph.takeoff_start = rec.n
    if ph.notes and not message:
        message = "; ".join(ph.notes)

    fields: dict[str, Any] = dict(
        motion=spec.name, motion_source=spec.source, motion_sha256=spec.sha256, motion_text=spec.text,
        plan_path=None if plan_path is None else str(plan_path), controller=options.controller,
        options=options.as_dict(), tuning=tuning.as_dict(), status=status, status_message=message,
        scene_mjcf=sim.scene_xml, ctrl_dt_s=dt, n_substeps=sim.n_substeps, takeoff_start=ph.takeoff_start,
        target_landing_m=np.asarray(ref.target_com_world_m, dtype=float).copy(),
        start_com_m=np.asarray(tr.com_pos_m[0], dtype=float).copy(),
        planned_liftoff_vel_mps=np.asarray(plan.prediction.liftoff_com_vel_mps, dtype=float).copy(),
        planned_liftoff_time_s=float(plan.prediction.liftoff_time_s),
        final_qpos=sim.qpos, final_qvel=sim.qvel, wall_time_s=wall, effective=effective,
        landing_region=landing_region(spec.terrain, ref.target_com_world_m), robot=spec.robot.record(),
        **rec.arrays())
    fields["metrics"] = score(fields, status, wall)
    return Rollout(**fields)


def simulation_for(spec: Any, options: TrackOptions, ctrl_dt_s: float) -> tuple[Simulation, dict[str, Any]]:
    """The simulated scene of the motion ``spec`` under ``options``, and the values it really uses.

    Returns:
        (simulation, effective): ``effective`` is the rollout file's record of them:
        ``friction_mu`` (the ground's), ``friction_source`` (``"motion physics.mu"`` or
        ``"track option friction_mu"``), ``robot_mass_kg`` (the simulated robot's, payload and
        mass scale included), and the robot (``robot``: its name and MJCF hash).
    """
    from_options = options.friction_mu is not None
    friction = float(options.friction_mu if from_options else spec.physics.mu)
    sim = Simulation(spec.terrain, friction_mu=friction, ctrl_dt_s=ctrl_dt_s, robot=spec.robot,
                     variant=options.robot_variant)
    return sim, {"friction_mu": friction,
                 "friction_source": "track option friction_mu" if from_options else "motion physics.mu",
                 "robot_mass_kg": sim.mass_kg}


def landing_region(terrain: Terrain, target_com_world_m: np.ndarray) -> dict[str, Any] | None:
    """The landing surface a rollout must touch down on: the flat patch holding the target's xy.

    :meth:`jumpcli.plan.terrain.SupportPatch.as_dict`, or None when that patch is unbounded (flat
    ground: anywhere will do) or there is no ground under the target.
    """
    try:
        patch = terrain.support_patch(float(target_com_world_m[0]), float(target_com_world_m[1]))
    except ValueError:
        return None
    return patch.as_dict() if patch.bounded else None
