"""Landing: from touchdown on, the feet down carry a balance wrench, the others reach for the ground
(docs/method.md section 5, "Landing").

The same for every takeoff controller. Over after ``landing_s`` (at least
:data:`jumpcli.constants.SETTLED_AFTER_S`, so that a fall is seen), or, in a running jump, as soon as
the gait may take over.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from jumpcli.constants import GRAVITY_MPS2, N_FEET, N_JOINTS
from jumpcli.control.flight import landing_ground_z_m, planned_landing_steps_m
from jumpcli.control.phase import Observation, PhaseEnd
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan import so3
from jumpcli.plan.planner import Plan
from jumpcli.plan.terrain import Terrain
from jumpcli.robots.params import RobotParams
from jumpcli.sim.simulation import MeasuredState, Simulation

__all__ = ["LandingBalance", "LandingPhase", "reach_ground_pose"]


def reach_ground_pose(sim: Simulation, ms: MeasuredState, robot: RobotParams, tuning: TrackTuning,
                      terrain: Terrain, landing_ground_z: float,
                      steps_world_m: np.ndarray | None = None) -> np.ndarray:
    """(12,) joint targets after touchdown for the legs not in contact: each foot reaches for the ground.

    The target is the world point under the foot's stand position at the trunk's heading
    (the trunk's pitch and roll taken out), moved by its step ``steps_world_m`` (4, 2), world xy (the plan's steps
    onto the landing patch, :func:`jumpcli.control.flight.planned_landing_steps_m`; None: none),
    ``landing_reach_depth_m`` below the terrain there (``landing_ground_z`` over a gap), so that the foot comes down
    and finds support.
    """
    R = ms.R_world_body
    R_yaw = so3.exp(np.array([0.0, 0.0, math.atan2(R[1, 0], R[0, 0])]))
    hips = ms.com_pos_world_m + robot.hip_pos_body_m @ R.T
    feet = hips + ((robot.foot_pos_stand_body_m - robot.hip_pos_body_m) * [1.0, 1.0, 0.0]) @ R_yaw.T
    if steps_world_m is not None:
        feet[:, :2] += steps_world_m
    for k in range(N_FEET):
        z = terrain.height_m(float(feet[k, 0]), float(feet[k, 1]))
        feet[k, 2] = (z if math.isfinite(z) else landing_ground_z) - tuning.landing_reach_depth_m
    q, _ = sim.leg_inverse_kinematics(feet)
    return q


def _pyramid_basis(mu: float) -> np.ndarray:
    """(3, 4) edges of the friction pyramid |f_x| + |f_y| <= mu f_z (columns); non-negative mixes stay inside."""
    return np.array([[mu, -mu, 0.0, 0.0], [0.0, 0.0, mu, -mu], [1.0, 1.0, 1.0, 1.0]])


class LandingBalance:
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
        self._inertia = np.ascontiguousarray(self.inertia, dtype=float).reshape(3, 3)
        # The compiled tick (imported here: numba is the tracking path's alone) and its numbers.
        from jumpcli.control import kernels

        self._kernels = kernels
        numbers = dict(mass_kg=self.m, gravity_mps2=GRAVITY_MPS2, com_height_m=self.com_height)
        self._gains = np.array([numbers[name] if name in numbers else getattr(tuning, name)
                                for name in kernels.LANDING_GAINS], dtype=float)
        self._no_level_error = np.full(3, np.nan)
        # Per n the pyramid edges the last fit with n feet down used: the next tick's first guess (the NNLS's
        # answer is unique; the guess saves its active-set iterations).
        self._passive = [np.zeros(4 * n, dtype=bool) for n in range(N_FEET + 1)]
        self._systems: dict[int, np.ndarray] = {}
        # Per n the right-hand side: the wrench (6, written each tick) over the regulariser rows' zeros.
        self._rhs = [np.zeros(6 + 4 * n) for n in range(N_FEET + 1)]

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
        n = int(np.count_nonzero(stance))
        if n == 0:
            return np.zeros((N_FEET, 3))
        # One compiled call (jumpcli.control.kernels.landing_forces): the PD law, the wrench, the lever arms
        # into the system's moment rows, the NNLS and the forces. (Only the landing and what follows it read
        # these forces: rounding here moves no touchdown.)
        A, b = self._system(n), self._rhs[n]
        out = np.empty((N_FEET, 3))
        k = self._kernels
        args = (ms.com_pos_world_m, ms.com_vel_world_mps, ms.R_world_body, ms.omega_body_radps, ms.foot_pos_world_m,
                stance, self._inertia, self.basis, self._gains, A, b, 50 * 4 * n, self._passive[n])
        status = k.landing_forces(*args, self._no_level_error, out)
        if status == k.NO_LOG:          # a trunk rotation far from one: numpy's log of the levelling error
            status = k.landing_forces(*args, so3.log(k.level_error_rows(ms.R_world_body)), out)
        if status == k.OK:
            return out
        if status == k.NNLS_MAXITER:
            raise RuntimeError("landing balance: the NNLS reached its maximum number of iterations")
        raise ValueError(f"landing balance: non-finite wrench or lever arms at t = {ms.time_s:.4f} s")


class LandingPhase:
    """Touchdown on (a :class:`jumpcli.control.phase.Phase`).

    Torques: the legs whose feet are seen down carry :class:`LandingBalance`'s forces (``-J^T f``
    plus their own gravity and Coriolis torques and ``landing_stance_kd`` joint damping); the
    others follow joint PD (``flight`` gains) to :func:`reach_ground_pose`.

    Over after ``duration_ticks`` control ticks; or, given ``gait_ready`` (a running jump), at the
    first tick from ``gait_after_ticks`` after touchdown on at which ``gait_ready(state seen)`` says
    the gait may take over.
    """

    # It reads nothing of the tracking view (jumpcli.control.phase): the measured state alone.
    tracking_reads: tuple[str, ...] = ()

    def __init__(self, sim: Simulation, plan: Plan, robot: RobotParams, tuning: TrackTuning, duration_ticks: int,
                 gait_ready: Callable[[MeasuredState], bool] | None = None, gait_after_ticks: int = 0) -> None:
        self.sim, self.robot, self.tuning = sim, robot, tuning
        self.terrain = plan.spec.terrain
        self.balance = LandingBalance(robot, tuning, plan.spec.physics.mu)
        self.landing_ground_z = landing_ground_z_m(plan)
        self.landing_steps_world_m = planned_landing_steps_m(plan, robot)
        self.kp, self.kd = tuning.gains("flight")
        self.duration_ticks = duration_ticks
        self.gait_ready = gait_ready
        self.gait_after_ticks = gait_after_ticks
        self.start_tick = -1
        # -J^T f in one compiled call (jumpcli.control.kernels.foot_forces_joint_torques: MuJoCo's arithmetic of
        # sim.foot_forces_joint_torques, bit for bit, without four mj_applyFT calls through Python).
        from jumpcli.control import kernels

        tables = sim.foot_jacobian_tables()
        self._joint_torques_of = kernels.foot_forces_joint_torques
        self._jacobian_tables = (tables.cdof, tables.subtree_com, tables.geom_xpos, tables.foot_geom,
                                 tables.foot_root, tables.foot_radius_m, tables.leg_dofs)
        self._stance_torques, self._ok = kernels.landing_stance_torques, kernels.OK
        self._joint_bias = sim.joint_bias_view()
        self._jtf = np.empty(N_JOINTS)
        # The ground forces (4, 3) the last torques ask for (jumpcli.control.phase.Phase): the balance forces.
        self.foot_forces_world_n: np.ndarray | None = None

    def start(self, tick: int) -> None:
        self.start_tick = tick

    def over(self, tick: int, obs: Observation) -> PhaseEnd | None:
        n = tick - self.start_tick
        if n >= self.duration_ticks:
            return PhaseEnd("landing_s")
        if self.gait_ready is not None and n >= self.gait_after_ticks and self.gait_ready(obs.state):
            return PhaseEnd("gait_ready")
        return None

    def torques(self, tick: int, obs: Observation) -> np.ndarray:
        sim, seen = self.sim, obs.state
        stance = seen.foot_contact
        # Feet still in the air reach for the ground (none: the reach is not worked out); feet down carry the
        # balance wrench.
        down = stance.tolist()
        if not all(down):
            q_reach = reach_ground_pose(sim, seen, self.robot, self.tuning, self.terrain, self.landing_ground_z,
                                        self.landing_steps_world_m)
            tau = sim.joint_pd(q_reach, self.kp, self.kd)
            if not any(down):
                self.foot_forces_world_n = np.zeros((N_FEET, 3))
                return tau
        # The balance forces, -J^T f, the legs' own bias torques and the damping in one compiled call
        # (jumpcli.control.kernels.landing_stance_torques); where the balance's kernel does not answer (a log or a
        # failure it leaves to numpy or to an error), its own path.
        b = self.balance
        n = int(np.count_nonzero(stance))
        f = np.empty((N_FEET, 3))
        tau_stance = np.empty(N_JOINTS)
        status = self._stance_torques(seen.com_pos_world_m, seen.com_vel_world_mps, seen.R_world_body,
                                      seen.omega_body_radps, seen.foot_pos_world_m, stance, b._inertia, b.basis,
                                      b._gains, b._system(n), b._rhs[n], 50 * 4 * n, b._passive[n], b._no_level_error,
                                      f, self._jacobian_tables, self._joint_bias, seen.joint_vel_radps,
                                      self.tuning.landing_stance_kd, self._jtf, tau_stance)
        if status != self._ok:
            f = b.forces(seen, stance)
            tau_stance = sim.gravity_coriolis_torques()
            jtf = np.empty(N_JOINTS)
            self._joint_torques_of(*self._jacobian_tables, f, jtf)
            tau_stance -= jtf
            tau_stance -= self.tuning.landing_stance_kd * seen.joint_vel_radps
        self.foot_forces_world_n = f
        return tau_stance if all(down) else np.where(np.repeat(stance, 3), tau_stance, tau)
