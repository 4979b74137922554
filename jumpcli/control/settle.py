"""Settle: the robot placed in the plan's initial pose and held there until it is still (docs/method.md section 3).

The experiment's set-up before a static jump, not the robot's control: it ends when the simulated
robot is still, whatever the controllers see.
"""

from __future__ import annotations

import math

import numpy as np

from jumpcli.constants import GRAVITY_MPS2, N_FEET
from jumpcli.control.phase import Observation, PhaseEnd
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan.planner import Plan
from jumpcli.sim.simulation import MeasuredState, Simulation

__all__ = ["SettlePhase", "equilibrium_forces"]


def equilibrium_forces(state: MeasuredState, weight_n: float) -> np.ndarray:
    """(4, 3) vertical forces carrying ``weight_n`` with no moment about the COM (minimum norm)."""
    rel = state.foot_pos_world_m - state.com_pos_world_m
    rows = np.vstack([np.ones(N_FEET), rel[:, 1], rel[:, 0]])
    fz = np.linalg.lstsq(rows, [weight_n, 0.0, 0.0], rcond=None)[0]
    forces = np.zeros((N_FEET, 3))
    forces[:, 2] = fz
    return forces


_STILL = PhaseEnd("still")     # the settle's usual end (made once: the test runs in the takeoff's first tick)


class SettlePhase:
    """Hold the plan's initial pose until the robot is still (a :class:`jumpcli.control.phase.Phase`).

    On construction the robot is placed in the plan's initial pose (whole-body COM at the plan's
    initial COM, trunk at its initial rotation, feet on their planned footholds:
    :meth:`jumpcli.sim.simulation.Simulation.place`). Torques: joint PD (``settle`` gains) about
    that pose plus the static feed-forward torques that carry the robot's weight (whole-body inverse
    dynamics with :func:`equilibrium_forces`). Over after ``settle_min_s`` once the simulated COM
    speed is under ``still_speed_mps`` and the trunk's rate under ``still_omega_radps``, or at
    ``settle_max_s`` (with a note).

    Raises:
        SimulationError: the robot cannot be placed in that pose (a foot out of reach).
    """

    def __init__(self, sim: Simulation, plan: Plan, tuning: TrackTuning) -> None:
        tr = plan.tracking
        self.sim = sim
        self.tuning = tuning
        self.min_ticks = int(round(tuning.settle_min_s / tr.ctrl_dt_s))
        self.max_ticks = int(round(tuning.settle_max_s / tr.ctrl_dt_s))
        self.kp, self.kd = tuning.gains("settle")
        placed, self.q_placed = sim.place(tr.com_pos_m[0], tr.R[0], plan.reference.feet0_world_m)
        self.tau_hold = sim.inverse_dynamics_torques(equilibrium_forces(placed, sim.mass_kg * GRAVITY_MPS2),
                                                     np.ones(N_FEET, dtype=bool))
        self.start_tick = 0

    def start(self, tick: int) -> None:
        self.start_tick = tick

    def over(self, tick: int, obs: Observation) -> PhaseEnd | None:
        """Still (judged on the simulated state, not ``obs``: this is the set-up), or out of time."""
        n = tick - self.start_tick
        if n < self.min_ticks:
            return None
        ms = self.sim.state()
        t = self.tuning
        # np.linalg.norm's own arithmetic for a float vector (sqrt of x.dot(x): the same numbers) without its
        # Python-level checks, ~20 us a call with cold caches: the test that ends the settle runs in the takeoff's
        # first tick, whose time it is part of.
        vel, omega = ms.com_vel_world_mps, ms.omega_body_radps
        still = (math.sqrt(vel.dot(vel)) < t.still_speed_mps and math.sqrt(omega.dot(omega)) < t.still_omega_radps)
        if still:
            return _STILL
        if n >= self.max_ticks:
            return PhaseEnd("settle_max_s", note="settle: not still at settle_max_s")
        return None

    def may_end_at(self, tick: int) -> bool:
        """Whether :meth:`over` may end the phase at ``tick`` (from ``settle_min_s`` on)."""
        return tick - self.start_tick >= self.min_ticks

    def torques(self, tick: int, obs: Observation) -> np.ndarray:
        return self.tau_hold + self.sim.joint_pd(self.q_placed, self.kp, self.kd)
