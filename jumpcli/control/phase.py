"""The interface every phase of a rollout has: settle, takeoff, flight, landing (docs/method.md sections 3-5).

A rollout is a sequence of phases (:func:`jumpcli.run.track.run_track`: settle, takeoff, flight,
landing; a running jump's :func:`jumpcli.run.track.track_from`: takeoff, flight, landing). The
tracking loop (:mod:`jumpcli.run.track`) reads the state once per 500 Hz control tick, through the
run's one :class:`jumpcli.run.track.StateChannel` (where delay and noise enter), and hands the
:class:`Observation` to the current phase:

- ``start(tick)`` when the phase begins (``tick``: the rollout's tick index, 0 at its first tick);
- ``over(tick, obs)`` every tick, before its torques: None while the phase goes on, else a
  :class:`PhaseEnd` saying why it is over. The next phase then starts at the same tick and is asked
  in turn (a liftoff seen at tick i is the flight's first tick);
- ``torques(tick, obs)`` -> (12,) joint torques, N m, leg-major in the robot file's leg order
  (clipped at the motor limits by the loop, which records and steps);
- optionally ``foot_forces_world_n``: after ``torques``, the ground forces on the robot (4, 3), world,
  N, per foot, that they ask for (takeoff: its stance feet's commanded forces; flight: zero; landing:
  its balance forces), or None (unknown, e.g. settling). The loop hands them to the channel: the model
  of the COM state estimate under observation noise (:mod:`jumpcli.run.estimate`);
- optionally ``tracking_reads``: which of the whole robot's quantities in ``obs.tracking`` the phase reads,
  a subset of :data:`TRACKING_READS` (absent: all). Without a state delay the loop makes only those for the
  tick of a phase (they cost some 8 us a tick); with one, every tick's, which the delayed state is carried
  to now through.

Each phase holds what it needs (the simulation for Jacobians, inverse kinematics and joint PD: the
joint-space terms read the joint encoders and the simulator's configuration directly, as motor loops
do; the plan; the tuning), and its own state between ticks.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from jumpcli.control.takeoff import TrackingState
from jumpcli.sim.simulation import MeasuredState

__all__ = ["TRACKING_READS", "Observation", "Phase", "PhaseEnd", "smoothstep"]

# What a phase may read of Observation.tracking beyond the measured state: the whole robot's angular velocity
# ("omega": Simulation.centroidal_angular_velocity_body) and its attitude integrated from it ("attitude").
TRACKING_READS: tuple[str, ...] = ("omega", "attitude")


@dataclass(frozen=True, eq=False)
class Observation:
    """What the controllers see of the robot at one control tick (:func:`jumpcli.run.track.observe`).

    Attributes:
        state: the :class:`jumpcli.sim.simulation.MeasuredState` as the flight, landing and gait
            controllers and the phase logic read it: the estimated part (COM position and
            velocity, trunk rotation and body angular velocity, foot contact points, foot and
            trunk contact flags, and its ``time_s``) delayed and noisy; the joint angles and
            velocities current (the joint encoders feed the motor loops directly, no
            estimator in between).
        tracking: the takeoff controller's :class:`jumpcli.control.takeoff.TrackingState` of the
            same estimate, its angular velocity the whole robot's when one was given
            (``omega_body_radps`` of :func:`jumpcli.run.track.observe`), else the trunk's.
    """

    state: MeasuredState
    tracking: TrackingState


@dataclass(frozen=True)
class PhaseEnd:
    """Why a phase is over (:meth:`Phase.over`).

    Attributes:
        reason: what ended it, e.g. ``"liftoff"``, ``"touchdown"`` (the names are each phase's own).
        note: a line for the rollout's status message when the end is not the expected one
            (a guard's timeout); "" otherwise.
        ends_rollout: no phase follows, whatever the sequence says (a flight that never lands).
    """

    reason: str
    note: str = ""
    ends_rollout: bool = False


class Phase(Protocol):
    """One phase of a rollout (see the module docstring)."""

    def start(self, tick: int) -> None:
        """The phase begins at rollout tick ``tick``."""
        ...

    def over(self, tick: int, obs: Observation) -> PhaseEnd | None:
        """Whether the phase is over at ``tick`` (asked before its torques), and why."""
        ...

    def torques(self, tick: int, obs: Observation) -> np.ndarray:
        """(12,) joint torques of this tick, N m (before the motor limits)."""
        ...


def smoothstep(s: float) -> float:
    """``3 s^2 - 2 s^3`` of ``s`` clipped to [0, 1]: 0 to 1 with zero slope at both ends."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)
