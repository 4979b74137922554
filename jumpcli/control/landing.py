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
from scipy.optimize import nnls

from jumpcli.constants import GRAVITY_MPS2, N_FEET
from jumpcli.control.flight import landing_ground_z_m
from jumpcli.control.phase import Observation, PhaseEnd
from jumpcli.control.tuning import TrackTuning
from jumpcli.plan import so3
from jumpcli.plan.planner import Plan
from jumpcli.plan.terrain import Terrain
from jumpcli.robots.params import RobotParams
from jumpcli.sim.simulation import MeasuredState, Simulation

__all__ = ["LandingBalance", "LandingPhase", "reach_ground_pose"]


def reach_ground_pose(sim: Simulation, ms: MeasuredState, robot: RobotParams, tuning: TrackTuning,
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


def _nnls_c_core() -> Callable[[np.ndarray, np.ndarray, int], tuple[np.ndarray, float, int]] | None:
    """scipy's NNLS (Lawson and Hanson's active set) in its C core, to be called without the public wrapper's
    argument checks and decorators, which cost as much as the solve on the landing's 22 x 16 problem: the same
    routine, the same answer bit for bit (tests/test_landing.py). Found by its name in the scipy versions that
    have it (1.16 on: scipy PR 22524) and taken if it answers a small problem as the public function does;
    else None (the public function is used)."""
    try:
        from scipy.optimize._slsqplib import nnls as core
        A, b = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), np.array([2.0, 1.0, -1.0])
        x, _, _ = core(A, b, 6)
        return core if np.array_equal(x, nnls(A, b, maxiter=6)[0]) else None
    except Exception:  # pragma: no cover - another scipy: its private names may differ
        return None


_nnls_core = _nnls_c_core()


def nonnegative_least_squares(A: np.ndarray, b: np.ndarray, maxiter: int) -> np.ndarray:
    """(n,) the x >= 0 minimising ``|A x - b|`` (``A``: (m, n) C-ordered float64, ``b``: (m,), both finite):
    :func:`scipy.optimize.nnls`'s answer, through its C core where scipy has it.

    Raises:
        RuntimeError: ``maxiter`` iterations did not converge (as :func:`scipy.optimize.nnls`).
    """
    if _nnls_core is None:  # pragma: no cover - scipy < 1.16
        return nnls(A, b, maxiter=maxiter)[0]
    x, _, info = _nnls_core(A, b, maxiter)
    if info == 3:
        raise RuntimeError("Maximum number of iterations reached.")
    return x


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
        self._basis_rows = self.basis.tolist()
        self._inertia_rows = np.asarray(self.inertia, dtype=float).reshape(3, 3).tolist()
        self._systems: dict[int, np.ndarray] = {}
        self._moment_rows: dict[int, np.ndarray] = {}     # per n: the moment rows of _system(n), one flat view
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
            self._moment_rows[n] = A[3:6].reshape(-1)        # C-ordered rows 3-5: a view
        return A

    def forces(self, ms: MeasuredState, stance: np.ndarray) -> np.ndarray:
        """(4, 3) ground forces on the robot, world frame, N (zero for feet not in stance)."""
        t = self.t
        on = stance.tolist()
        idx = [k for k in range(N_FEET) if on[k]]
        n = len(idx)
        if n == 0:
            return np.zeros((N_FEET, 3))
        # Plain float arithmetic on the 3-vectors and 3 x 3 matrices: each numpy call on them costs more
        # than its arithmetic. (Only the landing and what follows it read these forces: rounding here moves
        # no touchdown.)
        cx, cy, cz = ms.com_pos_world_m.tolist()
        vx, vy, vz = ms.com_vel_world_mps.tolist()
        all_feet = ms.foot_pos_world_m.tolist()
        feet = [all_feet[k] for k in idx]
        # The feet's centroid as sum / n, summed foot by foot.
        sx, sy, sz = feet[0]
        for px, py, pz in feet[1:]:
            sx, sy, sz = sx + px, sy + py, sz + pz
        gain_xy = t.landing_kp_xy if n >= 3 else 0.0
        ax = gain_xy * (sx / n - cx) - t.landing_kd_xy * vx
        ay = gain_xy * (sy / n - cy) - t.landing_kd_xy * vy
        z_des = sz / n + self.com_height
        az = min(t.landing_kp_z * (z_des - cz) - t.landing_kd_z * vz, t.landing_accel_max_mps2)
        # The trunk levelled at its heading: the rotation error R^T R_des, R_des the yaw of R alone.
        R = ms.R_world_body.tolist()
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R
        yaw = math.atan2(r10, r00)
        c, s = math.cos(yaw), math.sin(yaw)
        err_rows = [[r00 * c + r10 * s, r10 * c - r00 * s, r20], [r01 * c + r11 * s, r11 * c - r01 * s, r21],
                    [r02 * c + r12 * s, r12 * c - r02 * s, r22]]
        err = so3.log_rows(err_rows)
        ex, ey, ez = so3.log(np.array(err_rows)).tolist() if err is None else err
        wx, wy, wz = ms.omega_body_radps.tolist()
        kp, kd = t.landing_kp_rot, t.landing_kd_rot
        alx, aly, alz = kp * ex - kd * wx, kp * ey - kd * wy, kp * ez - kd * wz
        (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = self._inertia_rows
        bx, by, bz = (i00 * alx + i01 * aly + i02 * alz, i10 * alx + i11 * aly + i12 * alz,
                      i20 * alx + i21 * aly + i22 * alz)
        m, g = self.m, GRAVITY_MPS2
        w = t.landing_torque_weight
        tx = w * (r00 * bx + r01 * by + r02 * bz)
        ty = w * (r10 * bx + r11 * by + r12 * bz)
        tz = w * (r20 * bx + r21 * by + r22 * bz)
        # Rows: the force (3), the weighted moment about the COM (3), the regulariser (4n).
        A = self._system(n)
        # Moment of each pyramid edge e of foot k, (p_k - c) x e, weighted, foot-major (the four edges written
        # out: a comprehension per foot and axis cost more than its arithmetic).
        (ex0, ex1, ex2, ex3), (ey0, ey1, ey2, ey3), (ez0, ez1, ez2, ez3) = self._basis_rows
        mx: list[float] = []
        my: list[float] = []
        mz: list[float] = []
        for px, py, pz in feet:
            rx, ry, rz = px - cx, py - cy, pz - cz
            mx += (w * (ry * ez0 - rz * ey0), w * (ry * ez1 - rz * ey1), w * (ry * ez2 - rz * ey2),
                   w * (ry * ez3 - rz * ey3))
            my += (w * (rz * ex0 - rx * ez0), w * (rz * ex1 - rx * ez1), w * (rz * ex2 - rx * ez2),
                   w * (rz * ex3 - rx * ez3))
            mz += (w * (rx * ey0 - ry * ex0), w * (rx * ey1 - ry * ex1), w * (rx * ey2 - ry * ex2),
                   w * (rx * ey3 - ry * ex3))
        rhs = [m * ax, m * ay, m * (az + g), tx, ty, tz]
        if not math.isfinite(sum(rhs) + sum(mx) + sum(my) + sum(mz)):  # scipy's check, cheaper
            raise ValueError(f"landing balance: non-finite wrench or lever arms at t = {ms.time_s:.4f} s")
        moments, b = self._moment_rows[n], self._rhs[n]
        moments[:] = mx + my + mz
        b[:6] = rhs
        lam = nonnegative_least_squares(A, b, 50 * 4 * n).tolist()
        # Each foot's force, its pyramid's edges mixed (basis @ lam: the x edges +-mu, the y edges +-mu, all 1 in z).
        mu = ex0                                # the pyramid edges (+-mu, 0, 1), (0, +-mu, 1): basis row 0
        f_max = t.landing_force_max_n
        out = [[0.0, 0.0, 0.0] for _ in range(N_FEET)]
        for j, k in enumerate(idx):
            l0, l1, l2, l3 = lam[4 * j:4 * j + 4]
            fx, fy, fz = mu * l0 - mu * l1, mu * l2 - mu * l3, l0 + l1 + l2 + l3
            if fz > f_max:                      # the normal force capped, the force scaled along
                scale = f_max / max(fz, 1e-9)
                fx, fy, fz = fx * scale, fy * scale, fz * scale
            out[k] = [fx, fy, fz]
        return np.array(out)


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
        self.kp, self.kd = tuning.gains("flight")
        self.duration_ticks = duration_ticks
        self.gait_ready = gait_ready
        self.gait_after_ticks = gait_after_ticks
        self.start_tick = -1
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
            q_reach = reach_ground_pose(sim, seen, self.robot, self.tuning, self.terrain, self.landing_ground_z)
            tau = sim.joint_pd(q_reach, self.kp, self.kd)
            if not any(down):
                self.foot_forces_world_n = np.zeros((N_FEET, 3))
                return tau
        f = self.balance.forces(seen, stance)
        self.foot_forces_world_n = f
        # -J^T f, and the legs' own bias torques.
        tau_stance = sim.gravity_coriolis_torques()
        tau_stance -= sim.foot_forces_joint_torques(f)
        tau_stance -= self.tuning.landing_stance_kd * seen.joint_vel_radps
        return tau_stance if all(down) else np.where(np.repeat(stance, 3), tau_stance, tau)
