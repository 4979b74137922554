"""Closed-loop tracking of a plan on the simulated Mini Cheetah (issue 3, method.md sections 3-5).

One rollout, at the 500 Hz control rate (torques held for the physics substeps in between),
runs four phases. Every transition after settling is read from contact, not the clock;
a maximum duration guards each phase.

1. **settle**: the robot is placed in the plan's initial pose (whole-body COM at the plan's
   initial COM, trunk at its initial rotation, feet on their planned footholds: closed-form
   leg IK, the trunk shifted until the COM is right) and held by joint PD plus the static
   feed-forward torques that carry its weight, until it is still (or :attr:`TrackTuning.settle_max_s`).
2. **takeoff** (the plan's t = 0 is its first tick): the controller (:data:`CONTROLLERS`) reads
   the state through :class:`StateChannel` (the one place where delay and noise enter) and
   returns ground forces; :data:`TORQUE_MAPPINGS` turns them into joint torques for the feet
   both planned and measured in stance; any other leg follows joint PD toward its planned
   foothold (after the plan's end: toward the flight pose). Torques are clipped at the motor
   limits and counted. Ends at **liftoff**: the first tick with no foot in contact (or, as a
   guard, :attr:`TrackTuning.takeoff_overrun_s` after the plan's end).
3. **flight**: joint PD to the flight pose (see :func:`_flight_pose`), until **touchdown**:
   the first foot contact after liftoff while the COM comes down.
4. **landing**: stiffer, better damped joint PD to the stand pose, for
   :attr:`TrackTuning.landing_s` (at least :data:`jumpcli.metrics.SETTLED_AFTER_S`, so a
   fall is seen).

The only external force ever applied is the optional push (:class:`TrackOptions`), a
disturbance on the trunk. Mass and friction changes act on the simulated robot and scene
only; the plan and the controller keep the nominal model. A simulation that diverges ends
the rollout with status "diverged" instead of raising.

Entry point: :func:`run_track`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from jumpcli import so3
from jumpcli.constants import CTRL_DT_S, GRAVITY_MPS2, N_FEET, N_JOINTS
from jumpcli.controllers import Controller, ForceCommand, OpenLoopController, TrackingState, VBOCController
from jumpcli.errors import InputError, SimulationError
from jumpcli.linearize import N_STATE
from jumpcli.metrics import SETTLED_AFTER_S
from jumpcli.planner import Plan
from jumpcli.rollout import PHASE_FLIGHT, PHASE_LANDING, PHASE_SETTLE, PHASE_TAKEOFF, Rollout, score
from jumpcli.simulator import MeasuredState, RobotVariant, Simulation
from jumpcli.terrain import Terrain

__all__ = [
    "CONTROLLERS",
    "TORQUE_MAPPINGS",
    "StateChannel",
    "StateNoise",
    "TrackOptions",
    "TrackTuning",
    "observe",
    "run_track",
]

# Controller registry: CLI name -> factory taking the plan. A new controller is one entry here.
CONTROLLERS: dict[str, Callable[[Plan], Controller]] = {
    "vboc": VBOCController,
    "open-loop": OpenLoopController,
}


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
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _bad(name, "expected a finite number", value)
    if value < lo or (lo_open and value == lo) or value > hi:
        lo_s = f"> {lo:g}" if lo_open else f">= {lo:g}"
        raise _bad(name, f"must be {lo_s} and <= {hi:g}{' ' + unit if unit else ''}", value)
    return float(value)


@dataclass(frozen=True)
class TrackOptions:
    """Everything a user may vary in a rollout; validated on construction (InputError naming the option).

    Attributes:
        controller: a key of :data:`CONTROLLERS` ("vboc", "open-loop").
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
        if self.controller not in CONTROLLERS:
            raise _bad("controller", f"unknown controller (known: {', '.join(CONTROLLERS)})", self.controller)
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


@dataclass(frozen=True)
class TrackTuning:
    """Gains and phase limits of the rollout (not user options; recorded in the rollout file).

    Joint PD gains are per joint (abad, hip, knee), N m/rad and N m s/rad. Durations in s.

    Attributes:
        settle_kp, settle_kd: holding the initial pose (with static feed-forward torques).
        settle_min_s, settle_max_s: settling lasts at least / at most this long; in between it
            ends once the COM speed is under ``still_speed_mps`` and the trunk's rate under
            ``still_omega_radps``.
        swing_kp, swing_kd: a takeoff leg not in stance, toward its planned foothold.
        flight_kp, flight_kd: toward the flight pose.
        flight_leg_extension_m: the flight pose is the stand pose with each foot this much
            further from the trunk along its -z (longer legs to absorb the touchdown).
        landing_kp, landing_kd: toward the stand pose after touchdown.
        takeoff_overrun_s: the takeoff phase gives up this long after the plan's end (the
            plan's last sample is held meanwhile).
        flight_max_s: the longest flight before the rollout stops waiting for touchdown.
        landing_s: how long the landing phase runs (>= SETTLED_AFTER_S).
    """

    settle_kp: tuple[float, float, float] = (80.0, 80.0, 80.0)
    settle_kd: tuple[float, float, float] = (2.0, 2.0, 2.0)
    settle_min_s: float = 0.5
    settle_max_s: float = 1.5
    still_speed_mps: float = 2e-3
    still_omega_radps: float = 1e-2
    swing_kp: tuple[float, float, float] = (40.0, 40.0, 40.0)
    swing_kd: tuple[float, float, float] = (1.0, 1.0, 1.0)
    flight_kp: tuple[float, float, float] = (40.0, 40.0, 40.0)
    flight_kd: tuple[float, float, float] = (1.0, 1.0, 1.0)
    flight_leg_extension_m: float = 0.02
    retract_length_m: float = 0.2
    retract_s: float = 0.06
    flight_level_tilt_deg: float = 45.0
    flight_tuck_height_m: float = 0.22
    flight_edge_tuck_height_m: float = 0.16
    landing_step_s: float = 0.08
    landing_com_height_m: float = 0.31
    landing_blend_s: float = 0.3
    landing_kp: tuple[float, float, float] = (80.0, 80.0, 80.0)
    landing_kd: tuple[float, float, float] = (3.0, 3.0, 3.0)
    takeoff_overrun_s: float = 0.06
    flight_max_s: float = 1.5
    landing_s: float = 1.2

    def __post_init__(self) -> None:
        if self.landing_s < SETTLED_AFTER_S:
            raise ValueError(f"landing_s must be >= {SETTLED_AFTER_S} s")

    def gains(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(12,) kp and kd of ``name`` ("settle", "swing", "flight", "landing"), leg-major."""
        kp = np.tile(np.asarray(getattr(self, f"{name}_kp"), dtype=float), N_FEET)
        kd = np.tile(np.asarray(getattr(self, f"{name}_kd"), dtype=float), N_FEET)
        return kp, kd

    def as_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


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
        return not any(dataclasses.astuple(self))


def observe(measured: MeasuredState, noise: StateNoise | None = None,
            rng: np.random.Generator | None = None) -> TrackingState:
    """What the controller sees of the simulator's state: the one function between the two.

    The whole-robot COM position and velocity, the trunk rotation and body-frame angular
    velocity, the foot contact points and contact flags, optionally with white Gaussian
    noise (``noise`` with ``rng``; the rotation noise is ``R exp(n)``). An estimator would
    go here.
    """
    if noise is None or noise.is_zero:
        return TrackingState(com_pos_world_m=measured.com_pos_world_m, R_world_body=measured.R_world_body,
                             com_vel_world_mps=measured.com_vel_world_mps, omega_body_radps=measured.omega_body_radps,
                             foot_pos_world_m=measured.foot_pos_world_m, foot_contact=measured.foot_contact)
    if rng is None:
        raise ValueError("observe: noise needs a random generator")
    return TrackingState(
        com_pos_world_m=measured.com_pos_world_m + noise.com_pos_m * rng.normal(size=3),
        R_world_body=measured.R_world_body @ so3.exp(noise.rot_rad * rng.normal(size=3)),
        com_vel_world_mps=measured.com_vel_world_mps + noise.com_vel_mps * rng.normal(size=3),
        omega_body_radps=measured.omega_body_radps + noise.omega_radps * rng.normal(size=3),
        foot_pos_world_m=measured.foot_pos_world_m + noise.foot_pos_m * rng.normal(size=(N_FEET, 3)),
        foot_contact=measured.foot_contact)


class StateChannel:
    """The controller's view of the state: :func:`observe` behind a delay of ``delay_ticks`` ticks.

    Call it once per control tick with the state measured then; it answers the observation
    of ``delay_ticks`` ticks earlier (the oldest one while fewer have been seen).
    """

    def __init__(self, delay_ticks: int = 0, noise: StateNoise | None = None,
                 rng: np.random.Generator | None = None) -> None:
        self.delay_ticks = int(delay_ticks)
        self.noise = noise
        self.rng = rng
        self._buffer: deque[TrackingState] = deque(maxlen=self.delay_ticks + 1)

    def __call__(self, measured: MeasuredState) -> TrackingState:
        self._buffer.append(observe(measured, self.noise, self.rng))
        return self._buffer[0]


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
               tuning: TrackTuning) -> np.ndarray:
    """(12,) joint targets after the plan's liftoff time: the legs of then, pulled in to ``retract_length_m``."""
    if not q_end_ref:
        ph.plan_end = i
        q_end_ref.append(sim.leg_retracted(ms.joint_pos_rad, tuning.retract_length_m))
    return q_end_ref[0]


def _flight_pose(sim: Simulation, ms: MeasuredState, q_flight: np.ndarray, stand_centres: np.ndarray,
                 tuning: TrackTuning, terrain: Terrain, landing_ground_z: float) -> np.ndarray:
    """(12,) joint targets in flight: legs tucked on the way up, reaching for the ground on the way down.

    While the trunk is tilted more than ``flight_level_tilt_deg`` (mid-flip) the legs hold the
    body-frame flight pose ``q_flight``. Closer to upright each foot aims at a world point
    under its hip (the stand pose's xy), levelled below the COM whatever the trunk's residual
    pitch and roll, so that all feet meet the ground together: ``flight_tuck_height_m`` below
    the COM while rising (clear of the ground and of edges), ``landing_com_height_m`` below it
    while falling, then also ahead of the hip by ``landing_step_s`` times the COM's horizontal
    velocity (Raibert's foot placement: the stance that follows brakes the robot). A foot over
    ground higher than the landing spot (``landing_ground_z``, e.g. the platform a spin
    leaves) stays tucked.
    """
    R = ms.R_world_body
    if R[2, 2] < math.cos(math.radians(tuning.flight_level_tilt_deg)):
        return q_flight
    trunk = sim.data.xpos[sim.trunk_body_id]
    feet = trunk + (stand_centres * [1.0, 1.0, 0.0]) @ R.T
    v = ms.com_vel_world_mps
    if v[2] > 0.0:
        feet[:, 2] = ms.com_pos_world_m[2] - tuning.flight_tuck_height_m
    else:
        feet[:, :2] += tuning.landing_step_s * v[:2]
        feet[:, 2] = ms.com_pos_world_m[2] - tuning.landing_com_height_m
        # Over higher ground than the landing spot (the platform a jump leaves): stay tucked.
        for k in range(N_FEET):
            if terrain.height_m(float(feet[k, 0]), float(feet[k, 1])) > landing_ground_z + 0.01:
                feet[k, 2] = ms.com_pos_world_m[2] - tuning.flight_edge_tuck_height_m
    q, _ = sim.leg_inverse_kinematics(feet)
    return q


def plan_com_height_stand_m(plan: Plan) -> float:
    """The standing COM height the plan's landing target assumes (target z minus the terrain there)."""
    target = plan.reference.target_com_world_m
    ground = plan.spec.terrain.height_m(float(target[0]), float(target[1]))
    return float(target[2] - ground) if math.isfinite(ground) else float(target[2])


class _Recorder:
    """Preallocated per-tick arrays of a rollout (see :class:`jumpcli.rollout.Rollout`)."""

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
            "com_pos_m": np.zeros((capacity, 3)), "com_vel_mps": np.zeros((capacity, 3)),
            "R_world_body": np.zeros((capacity, 3, 3)), "omega_body_radps": np.zeros((capacity, 3)),
            "feet_m": np.zeros((capacity, N_FEET, 3)), "push_force_n": np.zeros((capacity, 3)),
            "error_state": np.full((capacity, N_STATE), nan), "orientation_error_deg": np.full(capacity, nan),
            "qp_failed": np.zeros(capacity, dtype=bool), "qp_iterations": np.zeros(capacity, dtype=np.int32),
            "tick_time_us": np.full(capacity, nan),
        }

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
        a["body_contact"][i] = ms.trunk_contact
        a["com_pos_m"][i] = ms.com_pos_world_m
        a["com_vel_mps"][i] = ms.com_vel_world_mps
        a["R_world_body"][i] = ms.R_world_body
        a["omega_body_radps"][i] = ms.omega_body_radps
        a["feet_m"][i] = ms.foot_pos_world_m
        self.n += 1
        return i

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: v[:self.n].copy() for k, v in self.a.items()}


@dataclass
class _Phases:
    """Mutable phase bookkeeping of one rollout (tick indices)."""

    phase: int = PHASE_SETTLE
    takeoff_start: int = -1
    liftoff: int | None = None
    touchdown: int | None = None
    flight_start: int = -1
    plan_end: int = 1 << 30     # first tick at or after the plan's liftoff time
    notes: list[str] = field(default_factory=list)


def run_track(plan: Plan, options: TrackOptions = TrackOptions(), *, tuning: TrackTuning = TrackTuning(),
              plan_path: str | None = None) -> Rollout:
    """Simulate ``plan`` closed-loop in MuJoCo with ``options.controller`` and score it.

    Args:
        plan: the plan to track (its spec gives the terrain and the friction).
        options: controller, disturbances, model changes, delay, noise, seed.
        tuning: gains and phase limits (defaults are the tuned ones).
        plan_path: the plan file's path, recorded in the rollout (optional).

    Returns:
        The :class:`jumpcli.rollout.Rollout`, with ``status`` "diverged" if MuJoCo blew up.

    Raises:
        InputError: bad options; SimulationError: the scene cannot be built or the robot
        cannot be placed in the plan's initial pose.
    """
    if not isinstance(options, TrackOptions):
        raise InputError(f"track options must be TrackOptions, got {type(options).__name__}")
    spec = plan.spec
    tr = plan.tracking
    ref = plan.reference
    dt = tr.ctrl_dt_s
    if abs(dt - CTRL_DT_S) > 1e-12:
        raise InputError(f"{spec.source}: the plan's control period {dt} s is not {CTRL_DT_S} s")
    friction = spec.physics.mu if options.friction_mu is None else options.friction_mu
    sim = Simulation(spec.terrain, friction_mu=friction, ctrl_dt_s=dt, robot=options.robot_variant)
    controller = CONTROLLERS[options.controller](plan)
    to_torques = TORQUE_MAPPINGS[options.torque_mapping]
    rng = np.random.default_rng(options.seed)
    channel = StateChannel(options.state_delay_ticks, options.noise, rng)

    plan_T = float(tr.t_s[-1])
    last_k = len(tr.t_s) - 1
    settle_min = int(round(tuning.settle_min_s / dt))
    settle_max = int(round(tuning.settle_max_s / dt))
    takeoff_max = int(round((plan_T + tuning.takeoff_overrun_s) / dt))
    flight_max = int(round(tuning.flight_max_s / dt))
    landing_ticks = int(round(tuning.landing_s / dt))
    retract_ticks = int(round(tuning.retract_s / dt))
    capacity = settle_max + takeoff_max + flight_max + landing_ticks + 8
    rec = _Recorder(capacity, sim.model.nq, sim.model.nv)

    kp_settle, kd_settle = tuning.gains("settle")
    kp_swing, kd_swing = tuning.gains("swing")
    kp_flight, kd_flight = tuning.gains("flight")
    kp_land, kd_land = tuning.gains("landing")
    q_stand = sim.stand_joint_pos_rad
    stand_centres = sim.leg_forward_kinematics_body(q_stand)
    q_flight, _ = sim.leg_inverse_kinematics_body(stand_centres - [0.0, 0.0, tuning.flight_leg_extension_m])
    landing_ground_z = float(ref.target_com_world_m[2]) - plan_com_height_stand_m(plan)
    push = options.push_vector_n
    push_on = int(round(options.push_start_s / dt))
    push_off = push_on + int(round(options.push_duration_s / dt))

    # Settle: the plan's initial pose, held by PD around it plus the weight-carrying torques.
    placed, q_placed = sim.place(tr.com_pos_m[0], tr.R[0], ref.feet0_world_m)
    tau_hold = sim.inverse_dynamics_torques(_equilibrium_forces(placed, sim.mass_kg * GRAVITY_MPS2),
                                            np.ones(N_FEET, dtype=bool))
    ph = _Phases()
    q_touchdown: np.ndarray | None = None
    q_end_ref: list[np.ndarray] = []     # joint angles at the plan's end, set once
    status, message = "ok", ""
    wall0 = time.perf_counter()
    try:
        while True:
            ms = sim.state()
            i = rec.n
            # ---- phase transitions, from contact (the durations only guard)
            if ph.phase == PHASE_SETTLE and i >= settle_min:
                still = (np.linalg.norm(ms.com_vel_world_mps) < tuning.still_speed_mps
                         and np.linalg.norm(ms.omega_body_radps) < tuning.still_omega_radps)
                if still or i >= settle_max:
                    if not still:
                        ph.notes.append("settle: not still at settle_max_s")
                    ph.phase, ph.takeoff_start = PHASE_TAKEOFF, i
                    controller.reset()
            if ph.phase == PHASE_TAKEOFF:
                if not ms.foot_contact.any():
                    ph.phase, ph.liftoff, ph.flight_start = PHASE_FLIGHT, i, i
                elif i - ph.takeoff_start > takeoff_max:
                    ph.phase, ph.flight_start = PHASE_FLIGHT, i
                    ph.notes.append("takeoff: no liftoff by the end of the plan + takeoff_overrun_s")
            if ph.phase == PHASE_FLIGHT:
                if ph.liftoff is None and not ms.foot_contact.any():
                    ph.liftoff = i
                elif ph.liftoff is not None and ms.foot_contact.any() and ms.com_vel_world_mps[2] < 0.0:
                    ph.phase, ph.touchdown = PHASE_LANDING, i
                elif i - ph.flight_start > flight_max:
                    ph.notes.append("flight: no touchdown within flight_max_s")
                    break
            if ph.phase == PHASE_LANDING and i - ph.touchdown >= landing_ticks:
                break

            rec.state(sim, ms, ph.phase)
            a = rec.a
            # ---- torques of this tick
            if ph.phase == PHASE_SETTLE:
                channel(ms)
                tau = tau_hold + sim.joint_pd(q_placed, kp_settle, kd_settle)
            elif ph.phase == PHASE_TAKEOFF:
                t_plan = (i - ph.takeoff_start) * dt
                k = min(max(int(math.floor(t_plan / dt + 0.5)), 0), last_k)
                t0 = time.perf_counter()
                seen = channel(ms)
                cmd: ForceCommand = controller.command(t_plan, seen)
                if k < last_k:
                    stance = tr.contact[k] & seen.foot_contact
                    tau = to_torques(sim, cmd.forces_world_n, stance)
                    if not stance.all():
                        q_swing, _ = sim.leg_inverse_kinematics(tr.feet_m[k])
                        swing = np.repeat(~stance, 3)
                        pd = sim.gravity_coriolis_torques() + sim.joint_pd(q_swing, kp_swing, kd_swing)
                        tau = np.where(swing, pd, tau)
                else:
                    # The plan has lifted off: stop pushing. A leg still down goes limp (only its
                    # own weight and inertia compensated) so that the ground neither pushes nor
                    # drags it; a leg that is up pulls its foot in along its line.
                    pd = sim.joint_pd(_retracted(sim, ms, ph, i, q_end_ref, tuning), kp_flight, kd_flight)
                    tau = np.where(np.repeat(ms.foot_contact, 3), sim.gravity_coriolis_torques(), pd)
                a["tick_time_us"][i] = (time.perf_counter() - t0) * 1e6
                a["forces_planned_n"][i] = cmd.planned_forces_world_n
                a["forces_cmd_n"][i] = cmd.forces_world_n
                a["error_state"][i] = cmd.error_state
                a["qp_failed"][i] = cmd.qp_failed
                a["qp_iterations"][i] = cmd.qp_iterations
                a["orientation_error_deg"][i] = math.degrees(float(so3.angle(tr.R[k].T @ ms.R_world_body)))
            elif ph.phase == PHASE_FLIGHT:
                channel(ms)
                if i - ph.plan_end < retract_ticks:
                    q_air = _retracted(sim, ms, ph, i, q_end_ref, tuning)
                else:
                    q_air = _flight_pose(sim, ms, q_flight, stand_centres, tuning, spec.terrain, landing_ground_z)
                tau = sim.joint_pd(q_air, kp_flight, kd_flight)
            else:
                channel(ms)
                if q_touchdown is None:
                    q_touchdown = ms.joint_pos_rad.copy()
                w = min((i - ph.touchdown) * dt / tuning.landing_blend_s, 1.0) if tuning.landing_blend_s > 0 else 1.0
                tau = sim.joint_pd((1.0 - w) * q_touchdown + w * q_stand, kp_land, kd_land)

            # ---- the push (a disturbance) and the step
            t_rel = i - ph.takeoff_start if ph.takeoff_start >= 0 else -1
            f_push = push if (push.any() and push_on <= t_rel < push_off) else np.zeros(3)
            a["push_force_n"][i] = f_push
            a["tau_cmd_nm"][i] = tau
            applied, _ = sim.clamp_torques(tau)
            a["tau_applied_nm"][i] = applied
            a["saturated_joints"][i] = int(np.count_nonzero(applied != tau))
            sim.set_trunk_force(f_push)
            sim.step(applied)
    except SimulationError as exc:
        status, message = "diverged", str(exc)
        rec.n = max(rec.n - 1, 0)   # the tick that blew up did not complete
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
        final_qpos=sim.qpos, final_qvel=sim.qvel, wall_time_s=wall,
        **rec.arrays())
    fields["metrics"] = score(fields, status, wall)
    return Rollout(**fields)
