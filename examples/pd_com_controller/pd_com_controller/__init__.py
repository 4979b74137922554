"""A PD-on-COM takeoff controller for jumpcli, in a package of its own (jumpcli's README, "Your own controller").

Every 2 ms tick of the takeoff: the plan's ground forces (feed-forward) plus the forces that
realise a corrective wrench on the whole robot,

    dF_world = m (Kp (p_d - p) + Kd (v_d - v))                           [N]
    dtau_world = R I (Kr log(R^T R_d) + Kw (w_d - w))                   [N m]

(p, v: COM position and velocity, world frame; R: body-to-world rotation; w: body angular
velocity; ``_d``: the plan's at this tick), shared among the feet in stance by the
least-norm solution of ``sum_i df_i = dF``, ``sum_i r_i x df_i = dtau`` (``r_i``: foot minus COM,
damped so that a near-singular stance stays bounded), then each foot's force clipped into its
friction pyramid ``|f_x|, |f_y| <= mu f_z`` and ``0 <= f_z <= f_max``. It makes the jumps of
``jumpcli batch smoke`` and lands them, less precisely than VBOC: its gains are the same for
every axis and every motion, where VBOC's come from the Riccati equation of the plan.

The factory is the class: ``PDComController(plan)``; jumpcli calls ``reset()`` at the start of
each takeoff and ``command(t_s, state)`` every tick.
"""

from __future__ import annotations

import math

import numpy as np

from jumpcli.plan import so3
from jumpcli.control.takeoff import ForceCommand, TrackingState
from jumpcli.plan.linearize import error_state
from jumpcli.plan.planner import Plan
from jumpcli.sim.measure import mini_cheetah

__all__ = ["PDComController"]
__version__ = "0.1.0"


class PDComController:
    """The plan's forces plus a PD wrench on COM position and attitude (see the module docstring).

    Args:
        plan: the plan to track (its 500 Hz samples ``plan.tracking``, its friction and force bound).
        kp_per_s2, kd_per_s: COM gains, per unit mass [1/s^2], [1/s].
        kr_per_s2, kw_per_s: attitude gains, per unit inertia [1/s^2], [1/s].
        damping: regularisation of the wrench-to-forces least squares [m^2].
    """

    name = "pd-com"

    def __init__(self, plan: Plan, kp_per_s2: float = 60.0, kd_per_s: float = 12.0, kr_per_s2: float = 60.0,
                 kw_per_s: float = 10.0, damping: float = 1e-3) -> None:
        self.plan = plan
        self.tracking = plan.tracking
        robot = mini_cheetah()
        self.mass_kg = float(robot.mass_kg)
        self.inertia_body_kgm2 = np.asarray(robot.inertia_body_kgm2, dtype=float)
        self.mu = float(plan.spec.physics.mu)
        self.f_max_n = float(plan.spec.physics.f_max_n)
        self.gains = (kp_per_s2, kd_per_s, kr_per_s2, kw_per_s)
        self.damping = damping
        self._last = len(self.tracking.t_s) - 1

    def reset(self) -> None:
        """Nothing is carried from tick to tick."""

    def _sample(self, t_s: float) -> int:
        return min(max(int(math.floor(t_s / self.tracking.ctrl_dt_s + 0.5)), 0), self._last)

    def command(self, t_s: float, state: TrackingState) -> ForceCommand:
        """Ground forces on the robot, world frame (4, 3) [N], for the feet planned and measured in stance."""
        tr = self.tracking
        k = self._sample(t_s)
        kp, kd, kr, kw = self.gains
        p, R, v, w = state.com_pos_world_m, state.R_world_body, state.com_vel_world_mps, state.omega_body_radps
        d_force = self.mass_kg * (kp * (tr.com_pos_m[k] - p) + kd * (tr.com_vel_mps[k] - v))
        rot_err = so3.log(R.T @ tr.R[k])
        d_torque = R @ (self.inertia_body_kgm2 @ (kr * rot_err + kw * (tr.omega_body_radps[k] - w)))
        stance = tr.contact[k] & state.foot_contact
        f_plan = tr.forces_n[k]
        forces = np.zeros((4, 3))
        idx = np.flatnonzero(stance)
        if idx.size:
            # Wrench map of the stance feet: (6, 3 n) [I ...; hat(r_i) ...].
            r = state.foot_pos_world_m[idx] - p
            A = np.vstack([np.hstack([np.eye(3)] * idx.size), np.hstack([so3.hat(ri) for ri in r])])
            wrench = np.concatenate([d_force, d_torque])
            df = A.T @ np.linalg.solve(A @ A.T + self.damping * np.eye(6), wrench)
            forces[idx] = f_plan[idx] + df.reshape(idx.size, 3)
            for i in idx:
                fz = min(max(forces[i, 2], 0.0), self.f_max_n)
                lim = self.mu * fz
                forces[i] = (min(max(forces[i, 0], -lim), lim), min(max(forces[i, 1], -lim), lim), fz)
        s = error_state(p, R, v, w, state.foot_pos_world_m, tr.com_pos_m[k], tr.R[k], tr.com_vel_mps[k],
                        tr.omega_body_radps[k], tr.feet_m[k])
        return ForceCommand(forces_world_n=forces, planned_forces_world_n=np.array(f_plan, dtype=float),
                            qp_status="none", qp_failed=False, qp_iterations=0, error_state=s)
