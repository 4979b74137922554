"""The takeoff trajectory optimisation (method.md sec. 1, paper eq. 4-9), CasADi + IPOPT.

Decision variables: the SRB states X_1..X_{N-1} (X_0 is the measured initial
state), the ground forces of the feet that are down in each interval, and the
foothold (x, y) of every stance phase that starts after t = 0 (a foot already
down at t = 0 stays where it is). Each foothold lies on one flat patch of the
terrain (:meth:`jumpcli.terrain.Terrain.foothold_region`), so its height is a
constant and the NLP stays smooth.

Constraints: forward-Euler SRB dynamics; leg reach ``|p_i - p_hip,i(x)| <= l_max``
at both ends of each stance interval; the friction pyramid ``|f_x|, |f_y| <= mu f_z``
and ``0 <= f_z <= f_max``; no force in swing (no variable at all). The cost is the
paper's terminal-dominated quadratic tracking of the reference.

The problem is built once per structure (horizon, schedule, Euler sequence,
weights) and cached, so repeated solves (benchmarks, batch sweeps, replanning)
pay only the solve. ``build_time_ms`` and ``solve_time_ms`` are reported apart.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from jumpcli.constants import GRAVITY_MPS2, N_FEET
from jumpcli.errors import SolverError
from jumpcli.euler import rotation_sym
from jumpcli.motion import CostWeights, MotionSpec
from jumpcli.reference import Reference
from jumpcli.robot import RobotParams
from jumpcli.srb import STATE_DIM, srb_dynamics_sym

# Forces are optimised in units of a quarter of the robot's weight, so every
# variable is O(1) and IPOPT's scaling is sane.
_IPOPT_OPTIONS: dict = {
    "ipopt.print_level": 0,
    "ipopt.sb": "yes",
    "print_time": False,
    "ipopt.tol": 1e-6,
    "ipopt.acceptable_tol": 1e-4,
    "ipopt.linear_solver": "mumps",
}

SOLVERS: tuple[str, ...] = ("ipopt",)
DEFAULT_MAX_ITER: int = 300

# The SRB model has no lower bound on leg length, so a plan could fold the legs
# flat to gain stroke. A folded Mini Cheetah leg (knee at its limit) is ~9 cm
# hip-to-foot and cannot push from there; keep the hips at least this high.
MIN_HIP_HEIGHT_M: float = 0.15
# The liftoff state must reach the touchdown height: keeps sqrt() in the landing term smooth.
_MIN_FLIGHT_DISC: float = 0.05


@dataclass(frozen=True)
class StanceSegment:
    """One stance phase of one foot: intervals ``[k_start, k_end)``; ``fixed`` if down at t = 0."""

    foot: int
    k_start: int
    k_end: int
    fixed: bool


@dataclass(frozen=True, eq=False)
class TrajOptSolution:
    """The optimised takeoff.

    Attributes:
        X: (N, 12) SRB states at the knots (world p, v; Euler Theta; body w).
        forces_world_n: (K, 4, 3) ground forces per interval, zero in swing.
        feet_world_m: (K, 4, 3) foot positions per interval (the stance foothold; the
            reference under-hip point while in swing).
        status: IPOPT's return status; success: whether it converged.
        iterations, solve_time_ms (the solver call alone), build_time_ms (building the
        NLP and solver in this process; 0 when the cached one was reused), objective.
    """

    X: np.ndarray
    forces_world_n: np.ndarray
    feet_world_m: np.ndarray
    status: str
    success: bool
    iterations: int
    solve_time_ms: float
    build_time_ms: float
    objective: float
    solver: str


def stance_segments(contacts: np.ndarray) -> tuple[StanceSegment, ...]:
    """Split a (K, 4) bool schedule into per-foot stance phases."""
    segs: list[StanceSegment] = []
    K = contacts.shape[0]
    for i in range(contacts.shape[1]):
        k = 0
        while k < K:
            if contacts[k, i]:
                start = k
                while k < K and contacts[k, i]:
                    k += 1
                segs.append(StanceSegment(foot=i, k_start=start, k_end=k, fixed=start == 0))
            else:
                k += 1
    return tuple(segs)


class _Problem:
    """A built NLP for one structure, and the maps from its vector w to named quantities."""

    def __init__(self, K: int, dt: float, contacts_bytes: bytes, seq: str, weights: CostWeights,
                 robot: RobotParams, solver: str, max_iter: int) -> None:
        t0 = time.perf_counter()
        contacts = np.frombuffer(contacts_bytes, dtype=bool).reshape(K, N_FEET)
        self.K, self.dt, self.contacts, self.seq = K, dt, contacts, seq
        self.segments = stance_segments(contacts)
        N = K + 1
        self.f_scale = robot.weight_n / N_FEET
        nx = STATE_DIM

        # Parameters.
        x0 = ca.SX.sym("x0", nx)
        x_ref = ca.SX.sym("x_ref", nx, N)
        f_ref = ca.SX.sym("f_ref", 3 * N_FEET, K)
        seg_pos = ca.SX.sym("seg_pos", 3, len(self.segments))  # fixed: full position; free: ref xy + patch z
        mu = ca.SX.sym("mu")
        target = ca.SX.sym("target", 3)
        theta_total = ca.SX.sym("theta_total")
        axis = ca.SX.sym("axis", 3)
        p = ca.vertcat(x0, ca.vec(x_ref), ca.vec(f_ref), ca.vec(seg_pos), mu, target, theta_total, axis)

        # Variables, stage-ordered: [u_0, x_1, u_1, x_2, ...] with footholds first.
        w: list[ca.SX] = []
        self.var_index: dict[tuple, slice] = {}

        def new(key: tuple, n: int) -> ca.SX:
            v = ca.SX.sym("_".join(map(str, key)), n)
            start = sum(int(x.numel()) for x in w)
            self.var_index[key] = slice(start, start + n)
            w.append(v)
            return v

        foot_pos: dict[int, ca.SX] = {}
        for s_idx, seg in enumerate(self.segments):
            if seg.fixed:
                foot_pos[s_idx] = seg_pos[:, s_idx]
            else:
                xy = new(("foot", s_idx), 2)
                foot_pos[s_idx] = ca.vertcat(xy, seg_pos[2, s_idx])
        seg_of = {}
        for s_idx, seg in enumerate(self.segments):
            for k in range(seg.k_start, seg.k_end):
                seg_of[(k, seg.foot)] = s_idx

        X = [x0]
        F: list[list[ca.SX | None]] = []
        g: list[ca.SX] = []
        self.g_kind: list[str] = []
        J = 0
        Wx = np.repeat([weights.pos, weights.rot, weights.vel, weights.omega], 3)
        Wn = np.repeat([weights.terminal_pos, weights.terminal_rot, weights.terminal_vel, weights.terminal_omega], 3)
        hips = [ca.DM(robot.hip_pos_body_m[i]) for i in range(N_FEET)]
        self.hip_z_body = robot.hip_pos_body_m[:, 2].copy()
        l_max_sq = [float(robot.leg_reach_max_m[i]) ** 2 for i in range(N_FEET)]
        reach_done: set[tuple[int, int]] = set()

        def add_g(expr: ca.SX, kind: str) -> None:
            g.append(expr)
            self.g_kind.extend([kind] * int(expr.numel()))

        for k in range(K):
            feet_k = ca.SX.zeros(3 * N_FEET)
            forces_k = ca.SX.zeros(3 * N_FEET)
            row: list[ca.SX | None] = []
            for i in range(N_FEET):
                if contacts[k, i]:
                    fv = new(("f", k, i), 3)
                    forces_k[3 * i: 3 * i + 3] = self.f_scale * fv
                    feet_k[3 * i: 3 * i + 3] = foot_pos[seg_of[(k, i)]]
                    row.append(fv)
                    # Friction pyramid, linear in the force.
                    add_g(ca.vertcat(fv[0] - mu * fv[2], -fv[0] - mu * fv[2],
                                     fv[1] - mu * fv[2], -fv[1] - mu * fv[2]), "friction")
                    du = self.f_scale * fv - f_ref[3 * i: 3 * i + 3, k]
                    J += weights.force * ca.sumsqr(du)
                else:
                    row.append(None)
            F.append(row)
            xk1 = new(("x", k + 1), nx)
            add_g(xk1 - X[k] - dt * srb_dynamics_sym(X[k], feet_k, forces_k, robot.mass_kg,
                                                     robot.inertia_body_kgm2, seq), "dynamics")
            X.append(xk1)
            for i in range(N_FEET):
                if not contacts[k, i]:
                    continue
                for kn in (k, k + 1):
                    if (kn, i) in reach_done:
                        continue
                    reach_done.add((kn, i))
                    R = rotation_sym(X[kn][3:6], seq)
                    d = foot_pos[seg_of[(k, i)]] - X[kn][0:3] - R @ hips[i]
                    add_g(ca.sumsqr(d) - l_max_sq[i], "reach")
            dx = xk1 - x_ref[:, k + 1]
            Wk = Wn if k + 1 == K else Wx
            J += ca.sum1(ca.DM(Wk) * dx * dx)
        for s_idx, seg in enumerate(self.segments):
            if not seg.fixed:
                J += weights.foot * ca.sumsqr(foot_pos[s_idx][0:2] - seg_pos[0:2, s_idx])
        # Beyond the paper: also score where the liftoff state lands. The ballistic
        # flight from X_N is closed-form, so the optimiser may trade liftoff height
        # against speed (the legs' reach rarely allows the reference's height) and
        # still land on the target with the asked-for rotation.
        xN = X[K]
        disc = xN[8] ** 2 + 2.0 * GRAVITY_MPS2 * (xN[2] - target[2])
        add_g(_MIN_FLIGHT_DISC - disc, "flight")
        flight_s = (xN[8] + ca.sqrt(disc)) / GRAVITY_MPS2
        landing_xy = xN[0:2] + xN[6:8] * flight_s
        angle = dt * sum(ca.dot(X[k][9:12], axis) for k in range(K)) + ca.dot(xN[9:12], axis) * flight_s
        J += weights.landing_pos * ca.sumsqr(landing_xy - target[0:2]) + weights.landing_rot * (angle - theta_total) ** 2

        self.F = F
        wv = ca.vertcat(*w)
        gv = ca.vertcat(*g)
        self.n_w = int(wv.numel())
        self.g_kind_arr = np.array(self.g_kind)
        nlp = {"x": wv, "p": p, "f": J, "g": gv}
        self.solver_name = solver
        self.solver = ca.nlpsol("takeoff", solver, nlp, solver_options(solver, max_iter))
        self.lbg = np.where(self.g_kind_arr == "dynamics", 0.0, -np.inf)
        self.ubg = np.zeros(len(self.g_kind))
        self.build_time_ms = (time.perf_counter() - t0) * 1e3
        self.calls = 0

    def solve(self, ref: Reference, spec: MotionSpec) -> TrajOptSolution:
        K, N = self.K, self.K + 1
        seg_pos = np.zeros((3, len(self.segments)))
        lbx = np.full(self.n_w, -np.inf)
        ubx = np.full(self.n_w, np.inf)
        w0 = np.zeros(self.n_w)
        for s_idx, seg in enumerate(self.segments):
            if seg.fixed:
                seg_pos[:, s_idx] = ref.feet0_world_m[seg.foot]
            else:
                mid = (seg.k_start + seg.k_end - 1) // 2
                fx, fy, _ = ref.feet_ref_world_m[mid, seg.foot]
                z, lo, hi = spec.terrain.foothold_region(float(fx), float(fy))
                seg_pos[:, s_idx] = (fx, fy, z)
                sl = self.var_index[("foot", s_idx)]
                lbx[sl], ubx[sl] = lo, hi
                w0[sl] = (fx, fy)
        fz_max = spec.physics.f_max_n / self.f_scale
        z_floor = float(np.min(ref.feet0_world_m[:, 2])) + MIN_HIP_HEIGHT_M - float(np.mean(self.hip_z_body))
        for k in range(K):
            sl = self.var_index[("x", k + 1)]
            w0[sl] = ref.x_ref[k + 1]
            lbx[sl.start + 2] = z_floor
            for i in range(N_FEET):
                key = ("f", k, i)
                if key in self.var_index:
                    sl = self.var_index[key]
                    w0[sl] = ref.f_ref_world_n[k, i] / self.f_scale
                    lbx[sl.start + 2], ubx[sl.start + 2] = 0.0, fz_max
        # CasADi's vec() stacks columns: a (12, N) parameter is the (N, 12) array row by row.
        p = np.concatenate([ref.x0, ref.x_ref.reshape(-1), ref.f_ref_world_n.reshape(-1),
                            seg_pos.reshape(-1, order="F"), [spec.physics.mu], ref.target_com_world_m,
                            [ref.angle_total_rad], ref.axis_body])
        t0 = time.perf_counter()
        sol = self.solver(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg)
        solve_ms = (time.perf_counter() - t0) * 1e3
        stats = self.solver.stats()
        wopt = np.asarray(sol["x"]).ravel()
        X = np.empty((N, STATE_DIM))
        X[0] = ref.x0
        forces = np.zeros((K, N_FEET, 3))
        feet = ref.feet_ref_world_m.copy()
        for k in range(K):
            X[k + 1] = wopt[self.var_index[("x", k + 1)]]
            for i in range(N_FEET):
                key = ("f", k, i)
                if key in self.var_index:
                    forces[k, i] = self.f_scale * wopt[self.var_index[key]]
        for s_idx, seg in enumerate(self.segments):
            pos = seg_pos[:, s_idx].copy()
            if not seg.fixed:
                pos[0:2] = wopt[self.var_index[("foot", s_idx)]]
            feet[seg.k_start:seg.k_end, seg.foot] = pos
        build_ms = self.build_time_ms if self.calls == 0 else 0.0
        self.calls += 1
        return TrajOptSolution(
            X=X, forces_world_n=forces, feet_world_m=feet, status=str(stats.get("return_status", "")),
            success=bool(stats.get("success", False)), iterations=int(stats.get("iter_count", -1)),
            solve_time_ms=solve_ms, build_time_ms=build_ms, objective=float(sol["f"]), solver=self.solver_name,
        )


def solver_options(solver: str, max_iter: int) -> dict:
    """CasADi nlpsol options for ``solver`` with an iteration cap."""
    if solver == "ipopt":
        opts = dict(_IPOPT_OPTIONS)
        opts["ipopt.max_iter"] = max_iter
        return opts
    raise SolverError(f"solver: unknown NLP solver {solver!r} (available: {', '.join(SOLVERS)})")


@lru_cache(maxsize=32)
def _problem(K: int, dt: float, contacts_bytes: bytes, seq: str, weights: CostWeights,
             robot: RobotParams, solver: str, max_iter: int) -> _Problem:
    return _Problem(K, dt, contacts_bytes, seq, weights, robot, solver, max_iter)


def solve_takeoff(spec: MotionSpec, ref: Reference, robot: RobotParams, solver: str = "ipopt",
                  max_iter: int = DEFAULT_MAX_ITER) -> TrajOptSolution:
    """Optimise the takeoff of ``spec`` about ``ref``; reuses the built NLP for the same structure."""
    prob = _problem(spec.takeoff.intervals, spec.takeoff.dt_s, ref.contacts.astype(bool).tobytes(),
                    ref.euler_seq, spec.weights, robot, solver, max_iter)
    return prob.solve(ref, spec)


def clear_cache() -> None:
    """Forget built problems (the next solve pays the build again, as in a fresh process)."""
    _problem.cache_clear()


def is_finite_solution(sol: TrajOptSolution) -> bool:
    return bool(np.all(np.isfinite(sol.X)) and np.all(np.isfinite(sol.forces_world_n)) and math.isfinite(sol.objective))
