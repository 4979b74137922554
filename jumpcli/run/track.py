"""Closed-loop tracking of a plan on the simulated robot (issue 3, docs/method.md sections 3-5): the tracking loop.

One rollout, at the 500 Hz control rate (torques held for the physics substeps in between),
runs a sequence of phases, each a controller of its own with one interface
(:class:`jumpcli.control.phase.Phase`: ``start``, ``over``, ``torques``). The loop here
(:func:`_run_phases`) reads the state every tick through the rollout's one
:class:`StateChannel` (the one place where delay and noise enter), asks the current phase
whether it is over (and moves to the next), records, asks it for the torques, clips them at
the motor limits, applies the optional push and steps. Every phase after settling controls
from, and switches on, the state seen; the rollout records the simulator's true state, which
the metrics score. Joint-space terms (joint PD, Jacobians, bias and inverse-dynamics torques)
read the joint encoders and the simulator's configuration directly, as motor loops do.

1. **settle** (:class:`jumpcli.control.settle.SettlePhase`): the robot placed in the plan's
   initial pose and held until it is still (or :attr:`TrackTuning.settle_max_s`).
2. **takeoff** (:class:`jumpcli.control.takeoff_phase.TakeoffPhase`; the plan's t = 0 is its
   first tick): the force controller (:data:`CONTROLLERS`, or a plugin's) and a force-to-torque
   mapping (:data:`TORQUE_MAPPINGS`), the swing legs, until **liftoff** (or, as a guard,
   :attr:`TrackTuning.takeoff_overrun_s` after the plan's end). The angular velocity the
   controller sees is the whole robot's (angular momentum over composite inertia,
   :meth:`Simulation.centroidal_angular_velocity_body`), and its attitude the whole robot's,
   integrated from the start of takeoff (:class:`_WholeRobotAttitude`): the single rigid body's,
   the one the flight keeps; the trunk alone spins about twice as fast as the whole robot while
   the feet are planted and the legs lag.
3. **flight** (:class:`jumpcli.control.flight.FlightPhase`): joint PD to the flight pose (legs
   pulled in, tucked over higher ground, then the landing pose for the attitude predicted at
   touchdown, with a capture step), until **touchdown**: the first foot contact after liftoff
   while the COM comes down.
4. **landing** (:class:`jumpcli.control.landing.LandingPhase`), for :attr:`TrackTuning.landing_s`
   (at least :data:`jumpcli.constants.SETTLED_AFTER_S`, so a fall is seen): the feet in contact
   carry a balance wrench, the others reach down for the ground. Every controller shares
   flight and landing.

The only external force ever applied is the optional push (:class:`TrackOptions`), a
disturbance on the trunk. Mass and friction changes act on the simulated robot and scene
only; the plan and the controller keep the nominal model. A simulation that diverges ends
the rollout with status "diverged" instead of raising.

Entry points: :func:`run_track` (settle, then the jump); :func:`track_from` (phases 2-4 on a
simulation already running, from its current tick: the running jumps of :mod:`jumpcli.run.running`
hand over to it at the start of the takeoff cycle). Both run the same loop and the same phases.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from jumpcli.constants import CHARGE_CLOCKS, CTRL_DT_S, N_FEET, N_JOINTS
from jumpcli.control.flight import FlightPhase
from jumpcli.control.landing import LandingPhase
from jumpcli.control.phase import TRACKING_READS, Observation, Phase
from jumpcli.control.replan import ReplanningVBOC, ReplanSettings, prepare_replanning
from jumpcli.control.settle import SettlePhase
from jumpcli.control.takeoff import Controller, OpenLoopController, QPSettings, TrackingState, VBOCController
from jumpcli.control.takeoff_phase import TORQUE_MAPPINGS, TakeoffPhase, TakeoffTick
from jumpcli.control.tuning import TrackTuning
from jumpcli.errors import ControllerError, InputError, SimulationError, check_range
from jumpcli.plan import so3
from jumpcli.plan.linearize import N_STATE
from jumpcli.plan.planner import Plan
from jumpcli.plan.terrain import Terrain
from jumpcli.robots.params import RobotParams
from jumpcli.run.estimate import ComEstimator, DelayPredictor
from jumpcli.run.rollout import PHASE_FLIGHT, PHASE_LANDING, PHASE_SETTLE, PHASE_TAKEOFF, Rollout, score
from jumpcli.sim.measure import robot_params
from jumpcli.sim.scene import RobotVariant
from jumpcli.sim.simulation import ContactForceSnapshot, MeasuredState, Simulation, contact_forces_from_snapshots

__all__ = [
    "CONTROLLERS",
    "TORQUE_MAPPINGS",
    "Observation",
    "StateChannel",
    "StateNoise",
    "TrackOptions",
    "TrackTuning",
    "jump_ticks",
    "landing_region",
    "make_controller",
    "prepare_controller",
    "replan_records",
    "observe",
    "run_track",
    "simulation_for",
    "state_channel",
    "track_from",
]

def _vboc(plan: Plan, options: "TrackOptions") -> Controller:
    return VBOCController(plan)


def _open_loop(plan: Plan, options: "TrackOptions") -> Controller:
    return OpenLoopController(plan)


def _vboc_daqp(plan: Plan, options: "TrackOptions") -> Controller:
    return VBOCController(plan, settings=QPSettings(solver="daqp"))


def _vboc_replan(plan: Plan, options: "TrackOptions") -> Controller:
    return ReplanningVBOC(plan, options.replan_settings)


# Controller registry: CLI name -> factory taking the plan and the track options (a controller's settings).
# A new controller is one entry here; a controller of another package needs none (jumpcli.control.plugins:
# an entry point or package.module:Name).
CONTROLLERS: dict[str, Callable[[Plan, "TrackOptions"], Controller]] = {
    "vboc": _vboc,
    "open-loop": _open_loop,
    "vboc-replan": _vboc_replan,
    "vboc-daqp": _vboc_daqp,
}


def prepare_controller(name: str, plan: Plan, options: "TrackOptions") -> None:
    """Build now what the controller ``name`` caches across plans of ``plan``'s structure (``vboc-replan``:
    the NLPs of its replans, :func:`jumpcli.control.replan.prepare_replanning`), as a robot would before it
    sets off: a running jump, whose controller is made (and charged) at its trigger, calls it first."""
    if name == "vboc-replan":
        prepare_replanning(plan, options.replan_settings)


def make_controller(name: str, plan: Plan, options: "TrackOptions | None" = None) -> Controller:
    """The takeoff controller ``name`` for ``plan``: a built-in (:data:`CONTROLLERS`, its settings from
    ``options``, default :class:`TrackOptions`'), or a plugin's (:func:`jumpcli.control.plugins.plugin_controller`:
    an entry point or ``package.module:Name``, each call checked).

    Raises:
        ControllerError: a plugin name that names nothing usable, or whose factory failed.
    """
    if name in CONTROLLERS:
        return CONTROLLERS[name](plan, TrackOptions() if options is None else options)
    from jumpcli.control.plugins import plugin_controller

    return plugin_controller(name, plan, tuple(CONTROLLERS))


# --------------------------------------------------------------------------- options


def _bad(option: str, problem: str, value: Any) -> InputError:
    return InputError(f"track option {option}: {problem}, got {value!r}")


# A noise's standard deviation, if not 0, is at least this (in its unit: m, rad, m/s, rad/s): below it the
# noise is under the rounding of the state it perturbs, and its variance (below 1e-308 from 1e-154 on)
# underflows to 0, which left the COM filter's innovation covariance singular (--noise-com-pos-m 1e-300).
NOISE_STD_MIN: float = 1e-12


def _number(name: str, value: Any, lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> float:
    return check_range(name, value, lo, hi, _bad, lo_open=lo_open, unit=unit)


@dataclass(frozen=True)
class TrackOptions:
    """Everything a user may vary in a rollout; validated on construction (InputError naming the option).

    Attributes:
        controller: a key of :data:`CONTROLLERS` ("vboc", "open-loop", "vboc-replan"), or a plugin's controller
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
        replan_rate_hz, replan_latency_s, replan_clock: ``vboc-replan``'s replans per second of takeoff
            (at most 500; 0, the default: each as soon as the one before is ready), the latency added to each one's charged time (s, 0-10) and the time charged
            ("cpu", "wall" or "none"; :class:`jumpcli.control.replan.ReplanSettings`).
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
    replan_rate_hz: float = 0.0
    replan_latency_s: float = 0.0
    replan_clock: str = "cpu"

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
            std = _number(name, getattr(self, name), 0.0, hi)
            if 0.0 < std < NOISE_STD_MIN:
                raise _bad(name, f"expected 0 (no noise) or at least {NOISE_STD_MIN:g}", std)
            set_(name, std)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise _bad("seed", "expected a whole number >= 0", self.seed)
        set_("seed", int(self.seed))
        set_("replan_rate_hz", _number("replan_rate_hz", self.replan_rate_hz, 0.0, 500.0, unit="Hz"))
        set_("replan_latency_s", _number("replan_latency_s", self.replan_latency_s, 0.0, 10.0, unit="s"))
        if self.replan_clock not in CHARGE_CLOCKS:
            raise _bad("replan_clock", f"expected one of {', '.join(CHARGE_CLOCKS)}", self.replan_clock)

    @property
    def push_vector_n(self) -> np.ndarray:
        """(3,) the push force, world frame, N."""
        return self.push_force_n * np.asarray(self.push_direction)

    @property
    def replan_settings(self) -> ReplanSettings:
        return ReplanSettings(rate_hz=self.replan_rate_hz, latency_s=self.replan_latency_s, clock=self.replan_clock)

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
    if noise is None or noise.is_zero:
        return _exact_observation(measured, omega_body_radps, R_world_body)
    omega = measured.omega_body_radps if omega_body_radps is None else np.asarray(omega_body_radps, dtype=float)
    R_seen = measured.R_world_body if R_world_body is None else np.asarray(R_world_body, dtype=float)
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


def _exact_observation(measured: MeasuredState, omega_body_radps: np.ndarray | None,
                       R_world_body: np.ndarray | None, frozen: bool = False) -> Observation:
    """:func:`observe` without noise, every control tick: the measured state's arrays (frozen already) shared, the
    angular velocity and attitude given checked and frozen as copies (``frozen``: shared, as the tracking loop's
    tick makes them: read-only float arrays of their shapes, made for this tick); the frozen dataclasses built
    without their ``__init__``'s per-field ``setattr``."""
    if omega_body_radps is None:
        given, omega = (("R_world_body",) if R_world_body is not None else ()), measured.omega_body_radps
    else:
        given, omega = _GIVEN[R_world_body is not None], omega_body_radps
    if frozen:
        given = ()
    tracking = TrackingState._of_frozen(
        given, com_pos_world_m=measured.com_pos_world_m,
        R_world_body=measured.R_world_body if R_world_body is None else R_world_body,
        com_vel_world_mps=measured.com_vel_world_mps, omega_body_radps=omega,
        foot_pos_world_m=measured.foot_pos_world_m, foot_contact=measured.foot_contact,
        joint_pos_rad=measured.joint_pos_rad, R_world_trunk=measured.R_world_body)
    obs = object.__new__(Observation)
    obs.__dict__.update(state=measured, tracking=tracking)
    return obs


# The fields observe() copies when the whole robot's angular velocity is given, without / with its attitude.
_GIVEN: tuple[tuple[str, ...], tuple[str, ...]] = (("omega_body_radps",), ("R_world_body", "omega_body_radps"))


class StateChannel:
    """The controllers' view of the state: :func:`observe` behind a delay of ``delay_ticks`` ticks.

    One channel per rollout, created once and read by every phase (settle, run-up, takeoff,
    flight, landing, gait): call it with the state measured at each control tick; it answers
    the :class:`Observation` of ``delay_ticks`` ticks earlier (the oldest one while fewer have
    been seen), with the joint angles and velocities of now. Asked again at the same
    simulation time (a phase handing over to the next within one tick) it answers the same,
    drawing no new noise.

    With an ``estimator`` (:class:`jumpcli.run.estimate.ComEstimator`) the COM position and velocity
    are its estimate, formed as the observations come (before the delay); with a ``predictor``
    (:class:`jumpcli.run.estimate.DelayPredictor`) the delayed observation is carried forward to now
    once it knows the forces of every tick of the delay. Both learn the commanded ground forces from
    :meth:`commanded`, which the loop calls after each tick's torques.
    """

    def __init__(self, delay_ticks: int = 0, noise: StateNoise | None = None,
                 rng: np.random.Generator | None = None, estimator: ComEstimator | None = None,
                 predictor: DelayPredictor | None = None) -> None:
        self.delay_ticks = int(delay_ticks)
        self.noise = noise
        self.rng = rng
        self.estimator = estimator
        if predictor is not None and predictor.delay_ticks != self.delay_ticks:
            raise ValueError(f"StateChannel: the predictor's delay {predictor.delay_ticks} is not the channel's "
                             f"{self.delay_ticks}")
        self.predictor = predictor
        self._buffer: deque[Observation] = deque(maxlen=self.delay_ticks + 1)
        self._last: tuple[float, Observation] | None = None
        # Neither noise nor an estimator nor a delay: the observation is the measured state's (the common rollout).
        self._exact = (noise is None or noise.is_zero) and estimator is None and self.delay_ticks == 0

    def commanded(self, foot_forces_world_n: np.ndarray | None) -> None:
        """The ground forces (4, 3), world, N, the torques of this tick ask for (a phase's
        ``foot_forces_world_n``; None: unknown), the estimator's model up to the next tick."""
        if self.estimator is not None:
            self.estimator.command(None if foot_forces_world_n is None else foot_forces_world_n.sum(axis=0))
        if self.predictor is not None:
            self.predictor.command(foot_forces_world_n)

    def __call__(self, measured: MeasuredState, omega_body_radps: np.ndarray | None = None,
                 R_world_body: np.ndarray | None = None, frozen: bool = False) -> Observation:
        """The observation of ``measured`` (see the class docstring), with the whole robot's angular velocity
        (3,) and attitude (3, 3) if given; ``frozen``: they are read-only arrays made for this tick, shared
        rather than copied."""
        last = self._last
        if last is not None and last[0] == measured.time_s:
            return last[1]
        if self._exact:
            seen = _exact_observation(measured, omega_body_radps, R_world_body, frozen)
            self._last = (measured.time_s, seen)
            return seen
        obs = observe(measured, self.noise, self.rng, omega_body_radps, R_world_body)
        if self.estimator is not None:
            # The estimate runs on the sensors' stream as it comes; the delay is that of its output.
            p, v = self.estimator.update(obs.state.com_pos_world_m, obs.state.com_vel_world_mps)
            obs = Observation(state=dataclasses.replace(obs.state, com_pos_world_m=p, com_vel_world_mps=v),
                              tracking=dataclasses.replace(obs.tracking, com_pos_world_m=p, com_vel_world_mps=v))
        self._buffer.append(obs)
        seen = self._buffer[0]
        if self.delay_ticks > 0:
            state, tracking = seen.state, seen.tracking
            if self.predictor is not None and self.predictor.ready:
                p, v, R, w, Rt, wt = self.predictor.predict(
                    state.com_pos_world_m, state.com_vel_world_mps, tracking.R_world_body, tracking.omega_body_radps,
                    state.R_world_body, state.omega_body_radps, state.foot_pos_world_m)
                tracking = dataclasses.replace(tracking, com_pos_world_m=p, com_vel_world_mps=v, R_world_body=R,
                                               omega_body_radps=w, R_world_trunk=Rt)
                state = dataclasses.replace(state, com_pos_world_m=p, com_vel_world_mps=v, R_world_body=Rt,
                                            omega_body_radps=wt)
            seen = Observation(state=dataclasses.replace(state, joint_pos_rad=measured.joint_pos_rad,
                                                         joint_vel_radps=measured.joint_vel_radps),
                               tracking=tracking)
        self._last = (measured.time_s, seen)
        return seen


def state_channel(options: TrackOptions, robot: RobotParams, tuning: TrackTuning, dt_s: float) -> StateChannel:
    """The rollout's one :class:`StateChannel`: ``options``' delay and noise (seeded by ``options.seed``); when
    there is noise on the COM position or velocity, the estimate of them the controllers see
    (:class:`jumpcli.run.estimate.ComEstimator`: ``robot``'s nominal mass, ``tuning.estimate_accel_std_mps2``);
    with a delay, the delayed state carried to now (:class:`jumpcli.run.estimate.DelayPredictor`: ``robot``'s
    nominal mass and inertia)."""
    noise = options.noise
    estimator = predictor = None
    if noise.com_pos_m > 0.0 or noise.com_vel_mps > 0.0:
        estimator = ComEstimator(dt_s, robot.mass_kg, noise.com_pos_m, noise.com_vel_mps,
                                 tuning.estimate_accel_std_mps2)
    if options.state_delay_ticks > 0:
        predictor = DelayPredictor(options.state_delay_ticks, dt_s, robot.mass_kg, robot.inertia_body_kgm2)
    return StateChannel(options.state_delay_ticks, noise, np.random.default_rng(options.seed), estimator, predictor)


# --------------------------------------------------------------------------- the rollout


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
        self._contact_snapshots: list[ContactForceSnapshot] = [None] * capacity    # per tick, for forces_measured_n
        # Per tick the measured state itself (its arrays are frozen copies, made for it) and the phase code:
        # their rows are written into the arrays all at once in arrays(), not field by field every tick.
        self._states: list[MeasuredState | None] = [None] * capacity
        self._phases: list[int] = [0] * capacity
        self._clamp: Callable[..., int] | None = None      # jumpcli.control.kernels.record_clamped, at the first tick
        # The arrays every tick writes, bound once (a dict lookup each is most of a small write's cost).
        self._capacity = capacity
        self._t, self._qpos, self._qvel = self.a["t_s"], self.a["qpos"], self.a["qvel"]
        self._torque_rows = (self.a["push_force_n"], self.a["tau_cmd_nm"], self.a["tau_applied_nm"],
                             self.a["saturated_joints"])
        self._takeoff_rows = tuple(self.a[name] for name in (
            "tick_time_us", "forces_planned_n", "forces_cmd_n", "error_state", "R_control_world_body", "qp_failed",
            "qp_iterations", "orientation_error_deg"))

    def state(self, sim: Simulation, ms: MeasuredState, phase: int) -> int:
        i = self.n
        if i >= self._capacity:
            raise SimulationError("rollout exceeded its preallocated length")  # pragma: no cover - guard
        a = self.a
        self._t[i] = ms.time_s              # written now: a running jump's trigger reads the times so far
        self._phases[i] = phase
        self._states[i] = ms                # the state's rows (and the contact flags) go in at arrays()
        sim.copy_generalised_state(self._qpos[i], self._qvel[i])
        if ms.trunk_contact:                # any robot geom but a foot (body_contact, the simulator's name)
            a["trunk_contact"][i] = "trunk" in sim.terrain_contact_bodies()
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

    def stepped(self, sim: Simulation) -> None:
        """After the step of the last tick recorded (``sim.step(..., contact_snapshot=True)``): its contact forces,
        the ones its torques made in its first physics step, as MuJoCo's data (made forces for every tick at once in
        :meth:`arrays`). A tick without a step after it (the last of a run-up cut short) records none."""
        self._contact_snapshots[self.n - 1] = sim.step_contact_snapshot()

    def record_torques(self, sim: Simulation, i: int, tau_cmd_nm: np.ndarray, push_force_n: np.ndarray) -> np.ndarray:
        """Record tick ``i``'s push and commanded torques; return them clipped to the motor limits (recorded too:
        the returned row is the record's), in one compiled call (:func:`jumpcli.control.kernels.record_clamped`)."""
        tau = np.asarray(tau_cmd_nm, dtype=float).reshape(N_JOINTS)
        if self._clamp is None:
            # Imported here: numba is the tracking path's alone.
            from jumpcli.control.kernels import record_clamped

            self._clamp = record_clamped
        rows = self._torque_rows
        if self._clamp(tau, sim.torque_limit_nm, np.asarray(push_force_n, dtype=float).reshape(3), i, *rows) < 0:
            sim.clamp_torques(tau)          # raises the simulator's SimulationError for the non-finite torque
        return rows[2][i]

    def takeoff(self, i: int, tick: TakeoffTick, ms: MeasuredState, tick_time_us: float) -> None:
        """Record tick ``i``'s force command (the takeoff's), its tick time, and the attitude error of the
        simulated trunk ``ms`` from the plan's."""
        times, planned, commanded, error, R_control, failed, iterations, orientation = self._takeoff_rows
        cmd = tick.command
        times[i] = tick_time_us
        planned[i] = cmd.planned_forces_world_n
        commanded[i] = cmd.forces_world_n
        error[i] = cmd.error_state
        R_control[i] = tick.R_control_world_body
        failed[i] = cmd.qp_failed
        iterations[i] = cmd.qp_iterations
        orientation[i] = math.degrees(float(so3.angle(tick.R_planned_world_body.T @ ms.R_world_body)))

    def arrays(self) -> dict[str, Any]:
        """The per-tick arrays recorded so far, and ``strike_labels``."""
        n = self.n
        a = self.a
        a["forces_measured_n"][:n] = contact_forces_from_snapshots(self._contact_snapshots[:n])
        a["phase"][:n] = self._phases[:n]
        states = self._states[:n]
        for key, name in _STATE_ROWS if n else ():      # (numpy cannot take an empty list into (0, 3) rows)
            a[key][:n] = [getattr(ms, name) for ms in states]
        a["body_contact"][:n] = [ms.trunk_contact for ms in states]
        out: dict[str, Any] = {k: v[:n].copy() for k, v in a.items()}
        out["strike_labels"] = tuple(self.strike_labels)
        return out


# The recorder's arrays filled from each tick's MeasuredState: (array, state field).
_STATE_ROWS: tuple[tuple[str, str], ...] = (
    ("foot_contact", "foot_contact"), ("com_pos_m", "com_pos_world_m"), ("com_vel_mps", "com_vel_world_mps"),
    ("R_world_body", "R_world_body"), ("omega_body_radps", "omega_body_radps"), ("feet_m", "foot_pos_world_m"))


@dataclass
class _Phases:
    """What the rollout file and a running jump need of the phases' events (tick indices), and their notes."""

    takeoff_start: int = -1
    touchdown: int | None = None
    liftoff_after: int | None = None   # first tick a liftoff may be seen (the takeoff's liftoff gate opened)
    notes: list[str] = field(default_factory=list)


class _WholeRobotAttitude:
    """The whole robot's attitude, integrated from its average angular velocity from the trunk's attitude
    at the start of takeoff: the single rigid body's, which the plan's rotation is about.

    With the feet planted the trunk turns ahead of the robot as a whole (the legs lag, then catch up
    in flight), so tracking the trunk's own attitude over-rotates it. Before :meth:`anchor` (and
    without the whole robot's angular velocity, ``TrackTuning.centroidal_omega`` off) there is no
    estimate: the controllers see the trunk's attitude, which it equals on the anchoring tick.
    """

    def __init__(self, dt_s: float) -> None:
        # The step's rotation exp(omega dt) by one compiled call into a scratch matrix (so3.exp's float arithmetic:
        # the same numbers; its numpy-level calls cost ~1.5 us a tick), imported here: numba is the tracking path's.
        from jumpcli.control.kernels import centroidal_omega, centroidal_omega_attitude, exp_scaled_into

        self.dt_s = dt_s
        self.R_world_body: np.ndarray | None = None
        self._omega_prev = np.zeros(3)
        self._exp_scaled_into = exp_scaled_into
        self._omega = centroidal_omega
        self._omega_attitude = centroidal_omega_attitude
        self._step = np.empty((3, 3))
        # Called once here, so that a process's first call (numba loading the machine code: milliseconds) is not
        # a takeoff tick's.
        exp_scaled_into(self._omega_prev, float(dt_s), self._step)

    def warm(self, inputs: tuple[np.ndarray, ...]) -> None:
        """Call :meth:`tick`'s kernels once on a simulation's :meth:`Simulation.centroidal_inputs` (after a forward
        pass), on read-only arrays as the tick passes them, the answers dropped: a process's first call loads their
        machine code (milliseconds), which is then no takeoff tick's."""
        frozen = np.eye(3)
        frozen.flags.writeable = False
        omega = self._omega(*inputs)
        omega.flags.writeable = False
        self._omega_attitude(*inputs, frozen, omega, self.dt_s)

    def tick(self, inputs: tuple[np.ndarray, ...], advance: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """This tick's whole-robot angular velocity (3,) body frame, rad/s (from ``inputs``, a simulation's
        :meth:`Simulation.centroidal_inputs` right after its ``state()``: its
        :meth:`~Simulation.centroidal_angular_velocity_body`, the same numbers), and, if ``advance``, the
        attitude stepped as :meth:`advance` steps it (None before the anchor), without ``advance`` None: one
        compiled call (:func:`jumpcli.control.kernels.centroidal_omega_attitude`), read-only arrays made for
        this tick."""
        R_prev = self.R_world_body
        if advance and R_prev is not None:
            omega, R, finite = self._omega_attitude(*inputs, R_prev, self._omega_prev, self.dt_s)
            if not finite:
                R = R_prev.dot(so3.exp(self._omega_prev * self.dt_s))     # not finite: numpy's
            omega.flags.writeable = False
            R.flags.writeable = False
            self.R_world_body, self._omega_prev = R, omega
            return omega, R
        omega = self._omega(*inputs)
        omega.flags.writeable = False
        return omega, R_prev if advance else None

    def anchor(self, R_trunk_world_body: np.ndarray, omega_body_radps: np.ndarray | None) -> None:
        """Start at the trunk's attitude with this tick's whole-robot angular velocity (body frame, rad/s)."""
        if omega_body_radps is not None:
            # Read-only, as every later estimate is: tick()'s kernel then has one signature (numba compiles one
            # per array type: a writeable copy here made the anchor's next tick load a second one).
            self.R_world_body = R_trunk_world_body.copy()
            self.R_world_body.flags.writeable = False
            self._omega_prev = omega_body_radps

    def advance(self, omega_body_radps: np.ndarray | None) -> np.ndarray | None:
        """(3, 3) the estimate at this tick (one control period on from the last), or None before the anchor."""
        if self.R_world_body is not None and omega_body_radps is not None:
            step = self._step
            if not self._exp_scaled_into(self._omega_prev, self.dt_s, step):
                step = so3.exp(self._omega_prev * self.dt_s)        # not finite: numpy's
            # ndarray.dot: the same dgemm as @ (bit for bit), without the matmul ufunc's dispatch; a new array,
            # so the scratch step is free again.
            self.R_world_body = self.R_world_body.dot(step)
            self._omega_prev = omega_body_radps
        return self.R_world_body


def jump_ticks(plan: Plan, tuning: TrackTuning, landing_s: float | None = None) -> int:
    """The most control ticks :func:`track_from` records (takeoff with its overrun, flight, landing)."""
    dt = plan.tracking.ctrl_dt_s
    plan_T = float(plan.tracking.t_s[-1])
    landing = tuning.landing_s if landing_s is None else landing_s
    return (int(round((plan_T + tuning.takeoff_overrun_s) / dt)) + int(round(tuning.flight_max_s / dt))
            + int(round(landing / dt)) + 4)


def _run_phases(sim: Simulation, phases: Sequence[tuple[int, Phase]], rec: _Recorder, ph: _Phases,
                channel: StateChannel, tuning: TrackTuning, options: TrackOptions, dt_s: float) -> tuple[str, str]:
    """The tracking loop: ``phases`` ((rollout phase code, :class:`jumpcli.control.phase.Phase`), in order) on ``sim``.

    Every control tick: read the state, through ``channel``; ask the current phase whether it is
    over (the next one then starts at this tick and is asked in turn); record; ask the phase for
    its torques; record them, clip them at the motor limits and step, with the push of
    ``options`` (timed from the start of takeoff) on the trunk. The takeoff's start, the landing's
    (the touchdown), the first tick a liftoff may be seen (in the record's own contacts: the
    scoring's window) and the phases' notes go into ``ph``. Ends when the last phase, or one that
    ends the rollout, is over.

    Returns:
        (status, message): "ok" and "", "diverged" and MuJoCo's complaint, or "controller_failed" and
        what a plugin's controller did (:class:`jumpcli.errors.ControllerError`).
    """
    takeoff = next((p for code, p in phases if code == PHASE_TAKEOFF), None)
    assert isinstance(takeoff, TakeoffPhase)
    attitude = _WholeRobotAttitude(dt_s)
    centroidal_inputs = sim.centroidal_inputs()
    if tuning.centroidal_omega:
        attitude.warm(centroidal_inputs)
    push = options.push_vector_n
    has_push = bool(push.any())
    push_on = int(round(options.push_start_s / dt_s))
    push_off = push_on + int(round(options.push_duration_s / dt_s))
    no_push = np.zeros(3)
    pushing = True          # whether the trunk force last set may be non-zero (set at the first tick)

    def begin(index: int, i: int, ms: MeasuredState, omega_c: np.ndarray | None) -> tuple[int, Phase]:
        nonlocal reads, prepare_next
        code, phase = phases[index]
        phase.start(i)
        reads = getattr(phase, "tracking_reads", TRACKING_READS)
        # A phase that says when it may end (the settle's may_end_at) before one that can warm its first tick.
        prepare_next = (getattr(phases[index + 1][1], "prepare", None)
                        if index + 1 < len(phases) and hasattr(phase, "may_end_at") else None)
        if code == PHASE_TAKEOFF:
            ph.takeoff_start = i
            attitude.anchor(ms.R_world_body, omega_c)
        elif code == PHASE_LANDING:
            ph.touchdown = i
        return code, phase

    k = -1                  # the current phase: phases[k]
    prepare_next: Callable[[Observation], None] | None = None   # the next phase's prepare, called by begin()
    # The whole robot's angular velocity and attitude of the tick: those the phase current at its start reads
    # (its tracking_reads), or, under a state delay, always (the delayed state is carried to now through them).
    reads = TRACKING_READS
    every_tick = channel.delay_ticks > 0
    # Whether the channel learns the commanded forces (an estimator or a predictor): else they are not asked for.
    learns_commands = channel.estimator is not None or channel.predictor is not None
    try:
        while True:
            ms = sim.state()
            t0 = time.perf_counter()
            if tuning.centroidal_omega and (every_tick or "omega" in reads):
                # The whole robot's angular velocity (centroidal_angular_velocity_body's numbers) and attitude in
                # one compiled call, shared by the observation (~5 us a tick less than three numpy-level steps).
                omega_c, R_seen = attitude.tick(centroidal_inputs, every_tick or "attitude" in reads)
                obs = channel(ms, omega_c, R_seen, True)
            else:
                omega_c = None
                obs = channel(ms, None, attitude.advance(None) if every_tick or "attitude" in reads else None)
            i = rec.n
            if k < 0:
                k = 0
                first_prepare = getattr(phases[0][1], "prepare", None)
                if first_prepare is not None:
                    # A first phase that can warm its first tick (track_from's takeoff, a running jump's: no settle
                    # before it to do it in) is warmed on this tick's state as run_track's is, untimed.
                    t_warm = time.perf_counter()
                    first_prepare(obs)
                    t0 += time.perf_counter() - t_warm
                code, phase = begin(k, i, ms, omega_c)
            # ---- the phase of this tick: the current one until it is over (its own test, on the state as the
            # controllers see it), then the next one, from this tick, asked in turn
            while True:
                if code == PHASE_TAKEOFF and ph.liftoff_after is None and takeoff.liftoff_gate_open(i, ms.foot_contact):
                    ph.liftoff_after = i     # the scoring's window: the record's own contacts
                end = phase.over(i, obs)
                if end is None:
                    break
                if end.note:
                    ph.notes.append(end.note)
                if end.ends_rollout or k + 1 == len(phases):
                    return "ok", ""
                k += 1
                code, phase = begin(k, i, ms, omega_c)
            t_seen = time.perf_counter()
            rec.state(sim, ms, code)
            t_rec = time.perf_counter()
            tau = phase.torques(i, obs)
            if prepare_next is not None and phase.may_end_at(i + 1):
                # The next tick may start the next phase: its first tick's code and data warmed now, untimed; and
                # the whole robot's angular velocity and attitude kernels of its first two ticks (cold after the
                # settle's ticks, which read neither, the takeoff's second tick cost ~12 us more).
                prepare_next(obs)
                if tuning.centroidal_omega:
                    attitude.warm(centroidal_inputs)
            if learns_commands:
                channel.commanded(getattr(phase, "foot_forces_world_n", None))
            if code == PHASE_TAKEOFF:
                # The tick's time: state in (observation, the phase's tests) to torques out, the record's
                # writing left out (the metrics' definition).
                rec.takeoff(i, takeoff.last, ms, (time.perf_counter() - t_rec + t_seen - t0) * 1e6)
                takeoff.after_tick(i, obs)
            # ---- the push (a disturbance) and the step
            pushed = has_push and ph.takeoff_start >= 0 and push_on <= i - ph.takeoff_start < push_off
            f_push = push if pushed else no_push
            applied = rec.record_torques(sim, i, tau, f_push)
            if pushed or pushing:       # the force held stays until changed: set only when it may change
                sim.set_trunk_force(f_push)
                pushing = pushed
            sim.step(applied, clamped=True, contact_snapshot=True)
            rec.stepped(sim)
    except ControllerError as exc:  # a plugin controller raised or answered nonsense: the rollout ends here
        rec.n = max(rec.n - 1, 0)   # the tick it failed in did not complete
        return "controller_failed", str(exc)
    except SimulationError as exc:
        rec.n = max(rec.n - 1, 0)   # the tick that blew up did not complete
        return "diverged", str(exc)


def _jump_phases(sim: Simulation, plan: Plan, controller: Controller, options: TrackOptions, tuning: TrackTuning,
                 robot: RobotParams, landing_ticks: int, gait_ready: Callable[[MeasuredState], bool] | None = None,
                 gait_after_ticks: int = 0) -> list[tuple[int, Phase]]:
    """The jump's phases: takeoff (``controller``, ``options.torque_mapping``), flight, landing."""
    flight = FlightPhase(sim, plan, robot, tuning)
    takeoff = TakeoffPhase(sim, plan, controller, tuning, TORQUE_MAPPINGS[options.torque_mapping], flight.retraction,
                           robot, handover=flight.use_plan)
    landing = LandingPhase(sim, plan, robot, tuning, landing_ticks, gait_ready, gait_after_ticks)
    return [(PHASE_TAKEOFF, takeoff), (PHASE_FLIGHT, flight), (PHASE_LANDING, landing)]


def track_from(sim: Simulation, plan: Plan, controller: Controller, options: TrackOptions, tuning: TrackTuning,
               rec: _Recorder, ph: _Phases, channel: StateChannel, *, landing_s: float | None = None,
               robot: RobotParams | None = None, gait_ready: Callable[[MeasuredState], bool] | None = None,
               gait_after_s: float = 0.0) -> tuple[str, str]:
    """Phases 2-4 (takeoff, flight, landing) of ``plan`` on ``sim`` as it is now.

    The current tick is the plan's t = 0, whatever state the robot is in: at rest after
    :func:`run_track`'s settle, or moving, at the start of a running jump's takeoff cycle
    (:mod:`jumpcli.run.running`). Records every tick into ``rec`` and the phase events into
    ``ph`` (``ph.takeoff_start`` is set here); the push of ``options`` is timed from the
    start of takeoff. A plan with feet in swing during takeoff (a running takeoff) moves
    them by :class:`jumpcli.control.takeoff_phase.TakeoffSwing` and lifts off only after its
    last planned touchdown. The landing lasts ``landing_s`` (default ``tuning.landing_s``), or,
    given ``gait_ready``, ends at the first tick from ``gait_after_s`` after touchdown on at
    which ``gait_ready(state seen)`` says so: a running jump's gait takes over from there.

    Returns:
        (status, message): see :func:`_run_phases`.
    """
    dt = plan.tracking.ctrl_dt_s
    robot = robot or robot_params(plan.spec.robot)   # the controller's nominal model, whatever options.robot_variant does
    tuning = tuning.resolved(robot)
    landing_ticks = int(round((tuning.landing_s if landing_s is None else landing_s) / dt))
    phases = _jump_phases(sim, plan, controller, options, tuning, robot, landing_ticks, gait_ready,
                          int(round(gait_after_s / dt)))
    return _run_phases(sim, phases, rec, ph, channel, tuning, options, dt)


def run_track(plan: Plan, options: TrackOptions = TrackOptions(), *, tuning: TrackTuning = TrackTuning(),
              plan_path: str | None = None) -> Rollout:
    """Simulate ``plan`` closed-loop in MuJoCo with ``options.controller`` and score it.

    The rollout's phases: settle (:class:`jumpcli.control.settle.SettlePhase`), then the jump
    (:func:`track_from`'s takeoff, flight and landing).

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
    robot = robot_params(spec.robot)
    tuning = tuning.resolved(robot)
    controller = make_controller(options.controller, plan, options)
    channel = state_channel(options, robot, tuning, dt)

    capacity = int(round(tuning.settle_max_s / dt)) + jump_ticks(plan, tuning) + 8
    rec = _Recorder(capacity, sim.model.nq, sim.model.nv)
    settle = SettlePhase(sim, plan, tuning)
    phases = [(PHASE_SETTLE, settle), *_jump_phases(sim, plan, controller, options, tuning, robot,
                                                      int(round(tuning.landing_s / dt)))]
    ph = _Phases()
    wall0 = time.perf_counter()
    status, message = _run_phases(sim, phases, rec, ph, channel, tuning, options, dt)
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
        replans=replan_records(controller), liftoff_after=ph.liftoff_after, **rec.arrays())
    fields["metrics"] = score(fields, status, wall)
    return Rollout(**fields)


def replan_records(controller: Controller) -> list[dict[str, Any]] | None:
    """The rollout's record of a replanning controller's replans (:class:`jumpcli.control.replan.ReplanRecord`
    as dicts), None for a controller that does not replan."""
    replans = getattr(controller, "replans", None) if isinstance(controller, ReplanningVBOC) else None
    return None if replans is None else [r.as_dict() for r in replans]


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
